"""
The SIMD kernel against the scalar one on small batches (the cost of padding to 8 lanes).

    source ros2_ws/env.sh && python bench/simd_small_batches.py [--repeats N]

On 1 thread, for the first n conditions of ``model.experiment_grid()`` (n = 1, 2, 3, 4, 8,
16, 48), the median time of ``simulate_batch`` on each kernel and their ratio, all from one
run (ratios move less with the machine's load than the times).  The README's table of
SIMD / scalar per batch size comes from this script.
"""

from __future__ import annotations

import argparse

import numba

from jaw_sim_pkg import model

from simd import median_s  # bench/simd.py (this script's folder is first on sys.path)

SIZES = (1, 2, 3, 4, 8, 16, 48)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--repeats', type=int, default=7)
    args = ap.parse_args(argv)
    grid = model.experiment_grid()
    numba.set_num_threads(1)
    print('| n | scalar (ms) | SIMD (ms) | SIMD / scalar |')
    print('|---|---|---|---|')
    for n in SIZES:
        conds = grid[:n]
        times = [median_s(lambda k=kernel: model.simulate_batch(conds, after_impact_s=0.0,
                                                                kernel=k), args.repeats)
                 for kernel in ('scalar', 'simd')]
        print(f'| {n} | {times[0] * 1e3:.2f} | {times[1] * 1e3:.2f} | '
              f'{times[1] / times[0]:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
