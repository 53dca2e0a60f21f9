"""
How two rigs on one machine find each other: the measurements behind the rig's 4 s look.

    source ros2_ws/env.sh && python bench/rig_discovery.py [--looks N] [--pairs N] [--busy]

- ``--looks N``: two rigs held in LOADING (namespaces / and /rig2); then N fresh processes,
  one after another, each set up as ``trigger`` is (``nodes/discovery.py``), record when each
  rig's release service first shows on their graph.  Prints the first and second sighting
  and the gap between them: what ``trigger``'s minimum look (``MIN_LOOK_S``) must cover.
- ``--pairs N``: N times, two rigs started together on the same names; counts how the pairs
  end.  Designed: exactly one runs (exit 0) and the later refuses (exit 2) naming the run.
- ``--busy``: one core kept busy meanwhile (the loaded CI machine).

Its rigs run on loopback in a ROS domain of their own, taken as the tests take theirs
(``rig_realtime.ros_env``), so a rig or test elsewhere on the machine is neither seen nor
disturbed.  A measurement, not a test: minutes per run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter

from rig_realtime import ros_env

RIG = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig']

# one look, in a fresh process: the trigger's DDS set-up, then the graph every 50 ms
_LOOK = """
import sys, time
from jaw_sim_pkg.nodes.discovery import use_loopback_udp
use_loopback_udp()
import rclpy
from jaw_sim_pkg.nodes.trigger import rig_namespaces
t0 = time.monotonic()
rclpy.init()
node = rclpy.create_node('discovery_look')
first = {}
while time.monotonic() - t0 < float(sys.argv[1]) and len(first) < 2:
    rclpy.spin_once(node, timeout_sec=0.05)
    for ns in rig_namespaces(node):
        first.setdefault(ns, time.monotonic() - t0)
print(' '.join(f'{ns}={t:.3f}' for ns, t in sorted(first.items())))
"""


def _held_rig(folder: str, ns: str, env: dict) -> subprocess.Popen:
    """A rig that loads and then holds until armed (no auto trigger); ready when it says so."""
    bag = os.path.join(folder, (ns.strip('/') or 'root') + '.mcap')
    proc = subprocess.Popen(RIG + ['--ros-args', '-r', f'__ns:={ns}', '-p', f'bag_path:={bag}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env)
    for line in proc.stderr:
        if 'LOADING trial 1' in line:
            return proc
    raise SystemExit(f'rig_discovery: the rig in {ns} exited before loading')


def looks(n: int, env: dict, timeout_s: float = 15.0) -> None:
    with tempfile.TemporaryDirectory() as folder:
        rigs = [_held_rig(folder, ns, env) for ns in ('/', '/rig2')]
        try:
            firsts, seconds, missed = [], [], 0
            for _ in range(n):
                out = subprocess.run([sys.executable, '-c', _LOOK, str(timeout_s)], env=env,
                                     capture_output=True, text=True, timeout=timeout_s + 60)
                seen = sorted(float(kv.split('=')[1]) for kv in out.stdout.split())
                if len(seen) < 2:
                    missed += 1
                    continue
                firsts.append(seen[0])
                seconds.append(seen[1])
        finally:
            for r in rigs:
                r.kill()
                r.wait()
    gaps = [b - a for a, b in zip(firsts, seconds)]
    print(f'looks: {n}; both rigs seen within {timeout_s:g} s: {n - missed}')
    if gaps:
        for name, xs in (('first rig seen, s', firsts), ('second rig seen, s', seconds),
                         ('second after first, s', gaps)):
            print(f'  {name:22s} median {statistics.median(xs):.2f}  max {max(xs):.2f}')
        for cut in (1.0, 2.5, 3.5, 4.0):
            print(f'  second more than {cut:.1f} s after the first: '
                  f'{sum(g > cut for g in gaps)} of {len(gaps)}')


def pairs(n: int, env: dict) -> None:
    outcomes = Counter()
    for _ in range(n):
        with tempfile.TemporaryDirectory() as folder:
            procs = [subprocess.Popen(RIG + ['--ros-args', '-p', 'auto_trigger:=true', '-p',
                                             'realtime:=false', '-p',
                                             f'bag_path:={folder}/r{i}.mcap'],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, env=env) for i in (1, 2)]
            ends = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
        codes = tuple(sorted(c for c, _ in ends))
        named = all('another rig runs on these topics: run ' in err
                    for c, err in ends if c == 2)
        outcomes[(codes, named)] += 1
    print(f'pairs started together: {n}')
    for (codes, named), k in sorted(outcomes.items()):
        what = {(0, 2): 'one ran, the other refused', (0, 0): 'both ran',
                (2, 2): 'both refused'}.get(codes, f'exit codes {codes}')
        print(f'  {what}{"" if named else " (a refusal did not name the run)"}: {k}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--looks', type=int, default=0)
    ap.add_argument('--pairs', type=int, default=0)
    ap.add_argument('--busy', action='store_true', help='keep one core busy meanwhile')
    args = ap.parse_args(argv)
    if not (args.looks or args.pairs):
        ap.error('give --looks N and/or --pairs N')
    env = ros_env()
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if args.busy else None
    t0 = time.monotonic()
    try:
        if args.looks:
            looks(args.looks, env)
        if args.pairs:
            pairs(args.pairs, env)
    finally:
        if busy is not None:
            busy.kill()
    print(f'({time.monotonic() - t0:.0f} s{", one core busy" if busy else ""})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
