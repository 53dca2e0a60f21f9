"""
Real-time factor of the rig: simulated seconds per wall second for one full trial.

One trial at 10 kHz (initial_force 100 N, auto_trigger, realtime:=false): ramp, release,
flight, end stop, 10 ms after impact.  Measured three ways, each from the moment the first
block goes out to the last trial's end (process start-up and JIT loading excluded):

* rig + bag:   the `rig` executable as shipped (three nodes, recorder writing MCAP);
* rig, no bag: the same with bag_path:=none (what the recorder costs);
* lockstep:    rig.lockstep.run_offline, the same blocks without ROS (what ROS costs).

Goal: >= 1 for the shipped rig.  Not a test.

    python bench/rig_realtime.py [--initial-force 100] [--ramp-rate 500] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls

_STAMP = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] \[(\w+)\]: (.*)$')


def _rig_once(params: list[str]) -> tuple[float, float, int]:
    """(simulated s, wall s, messages recorded) of one rig process."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', str(1 + os.getpid() % 101)))
    args = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig', '--ros-args']
    for p in params:
        args += ['-p', p]
    proc = subprocess.run(args, capture_output=True, text=True, env=env, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f'rig failed ({proc.returncode}): {proc.stderr[-2000:]}')
    t_start = t_end = None
    sample_end = None
    messages = 0
    for line in proc.stderr.splitlines():
        m = _STAMP.match(line)
        if m is None:
            mm = re.search(r'bag closed: .* \((\d+) messages\)', line)
            if mm:
                messages = int(mm.group(1))
            continue
        t, _, text = float(m.group(1)), m.group(2), m.group(3)
        if text.startswith('starting:'):
            t_start = t
        elif text.startswith('TRIAL_DONE'):
            sample_end = int(re.search(r'sample (\d+)', text).group(1))
        elif text.startswith('last trial done'):
            t_end = t
        mm = re.search(r'bag closed: .* \((\d+) messages\)', text)
        if mm:
            messages = int(mm.group(1))
    if None in (t_start, t_end, sample_end):
        raise RuntimeError('could not find start/end in the rig log:\n' + proc.stderr[-2000:])
    return sample_end * rc.DT_S, t_end - t_start, messages


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--initial-force', type=float, default=100.0)
    ap.add_argument('--ramp-rate', type=float, default=500.0)
    ap.add_argument('--repeat', type=int, default=1)
    opts = ap.parse_args(argv)
    common = [f'initial_force:={opts.initial_force}', 'auto_trigger:=true', 'realtime:=false',
              f'ramp_rate:={opts.ramp_rate}']
    cfg = rc.RigConfig.from_values({'initial_force': opts.initial_force, 'auto_trigger': True,
                                    'realtime': False, 'ramp_rate': opts.ramp_rate})
    ls.run_offline(cfg)                       # JIT and caches warm, as in a running rig
    print(f'one trial: {cfg.condition().label}, sensors {cfg.sample_rate_hz:g} Hz, '
          f'/jaw/state {cfg.state_rate_hz:g} Hz, ramp {opts.ramp_rate:g} N/s, '
          f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(opts.repeat):
            sim, wall, msgs = _rig_once(common + [f'bag_path:={tmp}/bench{i}.mcap'])
            rows.append(('rig + bag', sim, wall, msgs))
            sim, wall, _ = _rig_once(common + ['bag_path:=none'])
            rows.append(('rig, no bag', sim, wall, 0))
            t0 = time.perf_counter()
            run = ls.run_offline(cfg)
            wall = time.perf_counter() - t0
            rows.append(('lockstep', run.jaw_sample[-1] * rc.DT_S, wall, 0))
    print(f'{"":12s} {"simulated s":>11s} {"wall s":>8s} {"sim s / wall s":>15s} '
          f'{"messages/wall s":>16s}')
    for name, sim, wall, msgs in rows:
        rate = f'{msgs / wall:16.0f}' if msgs else f'{"":16s}'
        print(f'{name:12s} {sim:11.4f} {wall:8.3f} {sim / wall:15.3f} {rate}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
