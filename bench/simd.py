"""
Issue 15 bench rows: the SIMD batch against the scalar batch, solve_ivp and both flop limits.

    source ros2_ws/env.sh && python bench/simd.py [--repeats N] [--ivp-conditions K]

All numbers come from one run on this machine and are reported as ratios (on a shared
machine absolute times move with the load; the ratios measured in the same run much less).
Rows, all on the 48 conditions of ``model.experiment_grid()`` with ``after_impact_s=0``:

1. the scalar batch (``simulate_batch(kernel='scalar')``) on 1 thread and on all threads;
2. the SIMD batch (``kernel='simd'``: one lane per trial) on 1 thread and on all threads
   (the trials dealt to the threads, one vector each);
3. solve_ivp RK45 on the Python rhs (``ivp_baseline``), on K conditions, scaled to 48;
4. the flop limit of the counted rhs evaluations (``flops``), libm-charged and strict.

Before timing, the SIMD trials are checked against the scalar ones (impact velocity and
rows); a mismatch beyond 1e-9 exits with 1.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from jaw_sim_pkg import model  # noqa: E402

import flops  # noqa: E402
import ivp_baseline  # noqa: E402

AGREE = 1e-9


def median_s(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls, after one call (compile or load)."""
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--repeats', type=int, default=7)
    ap.add_argument('--ivp-conditions', type=int, default=4)
    args = ap.parse_args(argv)
    grid = model.experiment_grid()
    p = model.defaults()

    def batch(kernel):
        return model.simulate_batch(grid, after_impact_s=0.0, kernel=kernel)

    ref, vec = batch('scalar'), batch('simd')
    worst = max(abs(b.impact_velocity_m_s / a.impact_velocity_m_s - 1.0)
                for a, b in zip(ref, vec))
    if worst > AGREE or any(a.data.shape != b.data.shape for a, b in zip(ref, vec)):
        print(f'SIMD and scalar batches disagree: impact velocity {worst:.2e}')
        return 1

    numba.set_num_threads(1)
    scalar1 = median_s(lambda: batch('scalar'), args.repeats)
    simd1 = median_s(lambda: batch('simd'), args.repeats)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    scalar_all = median_s(lambda: batch('scalar'), args.repeats)
    simd_all = median_s(lambda: batch('simd'), args.repeats)

    k = max(1, min(args.ivp_conditions, len(grid)))
    idx = np.linspace(0, len(grid) - 1, k).round().astype(int)
    t0 = time.perf_counter()
    for i in idx:
        ivp_baseline.simulate_ivp(grid[i], p)
    ivp = (time.perf_counter() - t0) * len(grid) / k

    counts = flops.count_evaluations([grid[i] for i in idx], p)
    rates = flops.machine_rates()
    scale = len(grid) / k
    lim = flops.limit_s(counts, rates) * scale
    strict = flops.limit_s(counts, rates, flops.TRANSCENDENTAL_FLOPS) * scale

    rows = [('scalar batch, 1 thread', scalar1), (f'scalar batch, {numba.get_num_threads()} '
                                                  f'threads', scalar_all),
            ('SIMD batch, 1 thread', simd1),
            (f'SIMD batch, {numba.get_num_threads()} threads', simd_all),
            (f'solve_ivp RK45 ({k} conditions x {scale:g})', ivp),
            ('flop limit, libm-charged (1 thread)', lim),
            (f'flop limit, strict ({flops.TRANSCENDENTAL_FLOPS} flops per exp/pow/sin)', strict)]
    print(f'48-condition batch, one run, median of {args.repeats} '
          f'(SIMD vs scalar impact velocity: {worst:.1e})')
    print('| row | time | SIMD batch is ... |')
    print('|---|---|---|')
    for label, t in rows:
        r = t / simd1
        rel = f'{r:.3g}x faster' if r >= 1.0 else f'{1.0 / r:.3g}x slower'
        rel = '-' if label == 'SIMD batch, 1 thread' else rel
        print(f'| {label} | {t * 1e3:.3g} ms | {rel} |')
    print(f'SIMD on {numba.get_num_threads()} threads against 1: {simd1 / simd_all:.3g}x; '
          f'against the scalar batch on as many: {scalar_all / simd_all:.3g}x')
    print(f'targets (issue 15): within 3x of the strict limit: {simd1 / strict:.3g}x '
          f'({"met" if simd1 <= 3 * strict else "not met"}); at least 500x solve_ivp: '
          f'{ivp / simd1:.3g}x ({"met" if ivp >= 500 * simd1 else "not met"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
