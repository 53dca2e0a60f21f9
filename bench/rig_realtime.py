"""
Real-time factor of the rig: simulated seconds per wall second for one full trial.

One trial at 10 kHz (initial_force 100 N, auto_trigger, realtime:=false): ramp, release,
flight, end stop, 10 ms after impact.  Measured three ways, each from the moment the first
block goes out to the last trial's end (process start-up and JIT loading excluded: the rig
loads its compiled physics before it starts, ``rig.lockstep.warm_up``):

* rig + bag:   the `rig` executable as shipped (both nodes, recording their MCAP bag);
* rig, no bag: the same with bag_path:=none (what the recorder costs);
* lockstep:    rig.lockstep.run_offline, the same blocks without ROS (what ROS costs).

Goal (issue 14): rig + bag RTF >= 5, against the lockstep measured in the same run.

``--soak S``: the rig runs trial after trial for S wall seconds (realtime:=false), is stopped
by SIGINT, and its bag is checked: messages published on the recorded topics = messages in
the bag, every sensor sample once (0 gaps, 0 duplicates), every trial with its RELEASED.
``--soak-simulated S``: the same for as many trials as cover S simulated seconds, the rig
ending by itself (600 = the issue's 10-minute soak).  Not a test.

The rigs run on loopback DDS in a ROS domain of their own (``ros_env``).

    python bench/rig_realtime.py [--initial-force 100] [--ramp-rate 500] [--repeat 1]
    python bench/rig_realtime.py --soak 600
    python bench/rig_realtime.py --soak-simulated 600
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages

from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls

_STAMP = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] \[(\w+)\]: (.*)$')
_HELD = []     # the lock file of the ROS domain this process took (kept open)


def ros_env() -> dict:
    """
    The environment of a rig this bench starts: loopback DDS and a ROS domain of its own.

    A ROS_DOMAIN_ID given (by bench/run.sh, which takes one with the tests' lock, or by
    hand) is used; otherwise one is taken as the tests take theirs (tests/ros_domain.py: a
    flock per domain, held while this process runs, and domains in use passed over).
    """
    domain = os.environ.get('ROS_DOMAIN_ID')
    if not domain:
        if not _HELD:
            sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / 'tests'))
            import ros_domain  # local: tests/ is on sys.path only now, when no domain is set
            _HELD.append(ros_domain.take())
        domain = str(_HELD[0][0])
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=domain)


def _rig_once(params: list[str]) -> tuple[float, float, int]:
    """(simulated s, wall s, messages recorded) of one rig process."""
    env = ros_env()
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
            mm = re.search(r'bag closed: .* \((\d+) messages', line)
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
        mm = re.search(r'bag closed: .* \((\d+) messages', text)
        if mm:
            messages = int(mm.group(1))
    if None in (t_start, t_end, sample_end):
        raise RuntimeError('could not find start/end in the rig log:\n' + proc.stderr[-2000:])
    return sample_end * rc.DT_S, t_end - t_start, messages


SOAK_PARAMS = ('auto_trigger:=true', 'realtime:=false', 'ramp_rate:=5000')


def trial_length_s() -> float:
    """Simulated seconds one soak trial adds (from the lockstep: two trials less one)."""
    values = {'auto_trigger': True, 'realtime': False, 'ramp_rate': 5000.0}
    one = ls.run_offline(rc.RigConfig.from_values(dict(values, trials=1)))
    two = ls.run_offline(rc.RigConfig.from_values(dict(values, trials=2)))
    return float(two.jaw_sample[-1] - one.jaw_sample[-1]) * rc.DT_S


def soak(duration_s: float, bag: str, simulated_s: float | None = None) -> dict:
    """
    Run the rig, then check its bag: sent = recorded = in the bag, 0 gaps, 0 duplicates.

    ``simulated_s`` None: the rig runs trial after trial for ``duration_s`` wall seconds and
    is stopped by SIGINT.  Otherwise it runs as many trials as cover ``simulated_s`` of
    simulated time and ends by itself (``duration_s`` is then only a time limit).
    """
    trials = 1_000_000 if simulated_s is None else math.ceil(simulated_s / trial_length_s())
    args = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig', '--ros-args']
    for p in SOAK_PARAMS + (f'trials:={trials}', f'bag_path:={bag}', 'overwrite:=true'):
        args += ['-p', p]
    # stderr to a file: a pipe nobody reads during the soak would fill and stall the rig
    t0 = time.monotonic()
    with tempfile.TemporaryFile('w+') as log:
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=log, text=True,
                                env=ros_env())
        try:
            proc.wait(timeout=duration_s)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=300)
        wall_s = time.monotonic() - t0
        log.seek(0)
        err = log.read()
    m = re.search(r'bag closed: .* \((\d+) messages; (\d+) published', err)
    if proc.returncode != 0 or m is None:
        raise RuntimeError(f'soak rig failed ({proc.returncode}): {err[-2000:]}')
    return dict(check_bag(bag), wall_s=round(wall_s, 1), recorded=int(m.group(1)),
                published=int(m.group(2)), trials_asked=trials)


def check_bag(bag: str) -> dict:
    """Messages in the bag, sensor samples, gaps and duplicates, events, simulated time."""
    # the bag's own summary (statistics), then only the sensor blocks and events, decoded
    # one at a time: a 10-minute soak holds millions of messages
    with open(bag, 'rb') as f:
        stats = make_reader(f).get_summary().statistics
    firsts, lengths, events = [], [], []
    with open(bag, 'rb') as f:
        for item in read_ros2_messages(f, topics=[fmt.SENSOR_BLOCK.topic, fmt.EVENTS.topic]):
            msg = item.ros_msg
            if item.channel.topic == fmt.EVENTS.topic:
                events.append(msg.event)
            else:
                firsts.append(msg.first_sample_index)
                lengths.append(len(msg.force_n))
    firsts, lengths = np.array(firsts, np.int64), np.array(lengths, np.int64)
    order = np.argsort(firsts, kind='stable')
    firsts, lengths = firsts[order], lengths[order]
    follows = firsts[1:] - (firsts[:-1] + lengths[:-1])     # 0: contiguous counters
    return {'simulated_s': round(stats.message_end_time * 1e-9, 3),
            'in_bag': int(stats.message_count), 'samples': int(lengths.sum()),
            'gaps': int(np.count_nonzero(follows > 0)),
            'duplicates': int(np.count_nonzero(follows < 0)),
            'trials': events.count(fmt.EventKind.LOADING),
            'released': events.count(fmt.EventKind.RELEASED),
            'done': events.count(fmt.EventKind.TRIAL_DONE)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--initial-force', type=float, default=100.0)
    ap.add_argument('--ramp-rate', type=float, default=500.0)
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--soak', type=float, default=0.0, metavar='S',
                    help='instead: run the rig S wall seconds and check its bag')
    ap.add_argument('--soak-simulated', type=float, default=0.0, metavar='S',
                    help='instead: run the rig for S simulated seconds (trial after trial, '
                         'at most 4 h wall) and check its bag')
    opts = ap.parse_args(argv)
    if opts.soak > 0 or opts.soak_simulated > 0:
        with tempfile.TemporaryDirectory() as tmp:
            r = (soak(opts.soak, f'{tmp}/soak.mcap') if opts.soak > 0 else
                 soak(4 * 3600.0, f'{tmp}/soak.mcap', opts.soak_simulated))
        print(' '.join(f'{k}={v}' for k, v in r.items()))
        ok = (r['recorded'] == r['published'] == r['in_bag'] and r['gaps'] == 0
              and r['duplicates'] == 0 and r['released'] >= r['done']
              and (opts.soak > 0 or r['done'] == r['trials_asked']))
        print('soak:', 'ok' if ok else 'FAILED')
        return 0 if ok else 1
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
    base = {i: rows[i + 2][1] / rows[i + 2][2] for i in range(0, len(rows), 3)}
    for i in range(0, len(rows), 3):
        rtf = [r[1] / r[2] for r in rows[i:i + 2]]
        print(f'ratio to the lockstep of the same run: rig + bag {rtf[0] / base[i]:.2f}, '
              f'no bag {rtf[1] / base[i]:.2f} (target: rig + bag RTF >= 5)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
