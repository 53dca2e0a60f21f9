"""
Issue 15: the finder power run on 1 and 2 local workers, and its scale-out on paper.

    python bench/sweep_scaling.py [--families a,b,c,d,e,f] [--seeds 1] [--items 1]
                                  [--noop 200] [--out bench/out/sweep_scaling.md]

1. The same sets of ``bench/finder_power.py`` (its ``runs_of`` and ``run_one``) run as a
   sweep (``jaw_sim_pkg.sweep``) on a fresh ``LocalCluster`` of 1, then of 2 worker
   processes (each worker's numba threads: cores / workers).  Wall time of each sweep from
   its first submission to its last stored result, the cluster's start not included;
   scaling efficiency = T(1) / (2 T(2)).  The two sweeps' verdicts must agree (they are
   the same seeded tasks); the bench checks that.
2. ``--noop`` tasks that return at once, on the 2-worker cluster: the engine's own cost
   per task (scheduler round trip, result transfer, the client's atomic store).
3. On paper: sets per hour against workers, W / (t_set + t_engine) capped by the client's
   rate 1 / t_engine (it stores every result), from the per-set costs measured in 1 (the
   worker's own clock, ``run_one``'s ``seconds``).  An extrapolation, not a measurement:
   it assumes workers as fast as these and no other bottleneck (network, file system).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import finder_power  # noqa: E402

from jaw_sim_pkg import sweep  # noqa: E402


def noop(k):
    """A task that does nothing (the engine's own cost)."""
    return k


def timed_sweep(tasks, workers):
    """(wall s from first submission to last stored result, results) on a new LocalCluster."""
    with sweep.Engine(sweep.LOCAL, workers) as engine, tempfile.TemporaryDirectory() as tmp:
        engine._start_local()                  # the cluster's start is not timed
        engine.client.wait_for_workers(workers)
        t0 = time.perf_counter()
        out = engine.run(tasks, tmp, progress=None)
        return time.perf_counter() - t0, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--families', default='a,b,c,d,e,f')
    ap.add_argument('--seeds', type=int, default=1)
    ap.add_argument('--items', type=int, default=1)
    ap.add_argument('--noop', type=int, default=200, help='tasks of the engine-cost sweep')
    ap.add_argument('--out', default='bench/out/sweep_scaling.md')
    a = ap.parse_args(argv)
    sweep.ship_by_value(finder_power)
    sweep.ship_by_value(sys.modules[__name__])
    proto = finder_power.PROTOCOLS['small']
    specs = [r for f in a.families.split(',') for r in finder_power.runs_of(f, a.seeds, a.items)]
    tasks = [sweep.Task(finder_power.set_id(s, 'small'), finder_power.run_one,
                        {'spec': s, 'proto': proto}) for s in specs]
    load0 = os.getloadavg()
    print(f'sweep_scaling: {len(tasks)} sets ({a.families}, --seeds {a.seeds} --items '
          f'{a.items}); load {load0[0]:.1f}', flush=True)
    walls, results = {}, {}
    for w in (1, 2):
        walls[w], results[w] = timed_sweep(tasks, w)
        print(f'  {w} worker(s): {walls[w]:.0f} s', flush=True)
    same = all(results[1][k]['verdict'] == results[2][k]['verdict']
               and results[1][k]['named'] == results[2][k]['named'] for k in results[1])
    t_noop, _ = timed_sweep([sweep.Task(f'noop-{k:05d}', noop, {'k': k})
                             for k in range(a.noop)], 2)
    t_engine = t_noop / a.noop
    per_set = np.array([r['seconds'] for r in results[1].values()])
    t_set = float(np.mean(per_set))
    eff = walls[1] / (2 * walls[2])
    load1 = os.getloadavg()
    lines = [
        f'Measured {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, {os.cpu_count()} '
        f'cores, load {load0[0]:.1f} at the start, {load1[0]:.1f} at the end.', '',
        f'| finder power sweep, {len(tasks)} sets (small protocol) | wall | sets per hour |',
        '|---|---|---|',
        f'| 1 local worker ({os.cpu_count()} numba threads) | {walls[1]:.0f} s | '
        f'{3600 * len(tasks) / walls[1]:.0f} |',
        f'| 2 local workers (1 numba thread each) | {walls[2]:.0f} s | '
        f'{3600 * len(tasks) / walls[2]:.0f} |',
        '', f'Scaling efficiency T(1) / (2 T(2)): {eff:.2f}; verdicts of the two sweeps '
        f'{"identical" if same else "DIFFER"}.',
        f'Per set on the 1-worker sweep (worker clock): mean {t_set:.1f} s, min '
        f'{per_set.min():.1f} s, max {per_set.max():.1f} s.',
        f'Engine cost per task ({a.noop} no-op tasks, 2 workers): {1e3 * t_engine:.1f} ms.',
        '', '| workers (on paper) | sets per hour | 180-set power run |', '|---|---|---|']
    for w in (1, 2, 4, 8, 16, 32, 64, 128, 256):
        rate = min(w / (t_set + t_engine), 1.0 / t_engine)
        lines.append(f'| {w} | {3600 * rate:.0f} | {180 / rate / 60:.1f} min |')
    lines += ['', f'On paper: W / (t_set + t_engine), capped by the client storing one result '
              f'per t_engine ({3600 / t_engine:.0f} per hour); t_set = {t_set:.1f} s '
              'as measured above.']
    text = '\n'.join(lines)
    print(text)
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + '\n')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
