"""
The `summary` executable: what one rig bag says about its trials, read from the MCAP alone.

    summary bags/20261213T101500_F100_MO33.5_TD3.7.mcap     (no argument: the newest bag)

Reads the file with mcap_ros2.reader (so the bag is checked to be readable as rosbag2 writes
it) and prints per trial: peak force, release time, time from release to zero force, travel
of the lower bar at zero force, impact velocity; then the messages per topic.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import math
import os
import sys

import numpy as np

NS_PER_SAMPLE = 100_000
ZERO_FORCE_FRACTION = 0.01   # "zero force": the bite fell below 1 % of its value at release
TOPIC_GAUGE = '/sensors/strain_gauge'
TOPIC_POSITION = '/sensors/lower_bar_position'
TOPIC_EVENTS = '/rig/events'
EVENT_NAMES = ('LOADING', 'ARMED', 'RELEASED', 'IMPACT', 'TRIAL_DONE')


@dataclasses.dataclass
class BagData:
    """The rig topics of one bag as arrays (SI; sample = simulated time / 0.1 ms)."""

    counts: dict
    gauge_sample: np.ndarray     # simulated sample of each strain-gauge message (from stamp)
    gauge_index: np.ndarray      # its sample_index field (running counter)
    force_n: np.ndarray
    position_sample: np.ndarray
    position_index: np.ndarray
    position_m: np.ndarray
    events: list                 # (event name, trial, sample_index, value, detail, by_service)
    metadata: dict
    sequences: dict              # topic -> per-message sample_index where the type has one
    profile: str


def _sample(stamp) -> int:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // NS_PER_SAMPLE


def read_bag(path: str) -> BagData:
    """Decode every message of a rig bag with mcap_ros2 (the reader of rosbag2 MCAP files)."""
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    counts = collections.Counter()
    g_s, g_i, g_f, p_s, p_i, p_x, events = [], [], [], [], [], [], []
    seqs = collections.defaultdict(list)
    metadata = {}
    with open(path, 'rb') as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
    with open(path, 'rb') as f:
        for item in read_ros2_messages(f, log_time_order=False):
            topic, msg = item.channel.topic, item.ros_msg
            counts[topic] += 1
            if hasattr(msg, 'sample_index'):
                seqs[topic].append(msg.sample_index)
            if topic == TOPIC_GAUGE:
                g_s.append(_sample(msg.header.stamp))
                g_i.append(msg.sample_index)
                g_f.append(msg.force_n)
            elif topic == TOPIC_POSITION:
                p_s.append(_sample(msg.header.stamp))
                p_i.append(msg.sample_index)
                p_x.append(msg.position_m)
            elif topic == TOPIC_EVENTS:
                events.append((EVENT_NAMES[msg.event], msg.trial_index, msg.sample_index,
                               msg.value, msg.detail, msg.by_service))
    order_g = np.argsort(np.array(g_i, dtype=np.int64), kind='stable')
    order_p = np.argsort(np.array(p_i, dtype=np.int64), kind='stable')
    events.sort(key=lambda e: (e[2], EVENT_NAMES.index(e[0])))
    return BagData(dict(counts), np.array(g_s, np.int64)[order_g],
                   np.array(g_i, np.int64)[order_g], np.array(g_f)[order_g],
                   np.array(p_s, np.int64)[order_p], np.array(p_i, np.int64)[order_p],
                   np.array(p_x)[order_p], events, metadata,
                   {t: np.sort(np.array(v, np.int64)) for t, v in seqs.items()}, profile)


@dataclasses.dataclass
class TrialSummary:
    trial: int
    peak_force_n: float
    release_time_s: float
    force_at_release_n: float
    release_to_zero_force_s: float
    travel_at_zero_force_m: float
    impact_velocity_m_s: float


def summarize(bag: BagData) -> list[TrialSummary]:
    """One TrialSummary per released trial in the bag."""
    out = []
    for name, trial, n_rel, f_rel, _, _ in bag.events:
        if name != 'RELEASED':
            continue
        done = [e[2] for e in bag.events if e[0] == 'TRIAL_DONE' and e[1] == trial]
        n_end = done[0] if done else np.iinfo(np.int64).max
        start = [e[2] for e in bag.events if e[0] == 'LOADING' and e[1] == trial]
        n_start = start[0] if start else 0
        in_trial = (bag.gauge_sample >= n_start) & (bag.gauge_sample <= n_end)
        peak = float(np.max(bag.force_n[in_trial])) if in_trial.any() else math.nan
        after = (bag.gauge_sample >= n_rel) & (bag.gauge_sample <= n_end)
        level = ZERO_FORCE_FRACTION * f_rel
        zero = np.nonzero(after & (bag.force_n <= level))[0]
        t_zero = x_zero = math.nan
        if zero.size:
            n_zero = int(bag.gauge_sample[zero[0]])
            t_zero = (n_zero - n_rel) * NS_PER_SAMPLE * 1e-9
            k = np.searchsorted(bag.position_sample, n_zero)
            if k < bag.position_sample.size and bag.position_sample[k] == n_zero:
                x_zero = float(bag.position_m[k])
        impact = [e[3] for e in bag.events if e[0] == 'IMPACT' and e[1] == trial]
        out.append(TrialSummary(trial, peak, n_rel * NS_PER_SAMPLE * 1e-9, f_rel, t_zero, x_zero,
                                impact[0] if impact else math.nan))
    return out


def report(path: str) -> str:
    bag = read_bag(path)
    lines = [f'bag: {path} (profile {bag.profile!r})']
    rig = bag.metadata.get('jaw_rig', {})
    if rig:
        lines.append(f'condition {rig.get("condition", "?")}, parameter hash '
                     f'{rig.get("parameter_hash", "?")}, {rig.get("software_version", "?")}')
    trials = summarize(bag)
    if not trials:
        lines.append('no released trial in this bag')
    for s in trials:
        lines += [
            f'trial {s.trial}:',
            f'  peak force                    {s.peak_force_n:9.3f} N',
            f'  release time                  {s.release_time_s:9.4f} s '
            f'(force at release {s.force_at_release_n:.3f} N)',
            f'  release to zero force         {s.release_to_zero_force_s * 1e3:9.3f} ms '
            f'(zero force: < {ZERO_FORCE_FRACTION:.0%} of the force at release)',
            f'  travel at zero force          {s.travel_at_zero_force_m * 1e3:9.4f} mm',
            f'  impact velocity               {s.impact_velocity_m_s:9.4f} m/s',
        ]
    lines.append('messages per topic:')
    for topic in sorted(bag.counts):
        lines.append(f'  {topic:32s} {bag.counts[topic]:7d}')
    return '\n'.join(lines)


def main(args=None):
    p = argparse.ArgumentParser(prog='summary', description=__doc__.split('\n\n')[0])
    p.add_argument('bag', nargs='?', help='MCAP file (default: the newest bags/*.mcap)')
    opts = p.parse_args(args)
    path = opts.bag
    if path is None:
        bags = sorted(glob.glob('bags/*.mcap'), key=os.path.getmtime)
        if not bags:
            print('summary: no bag given and none in bags/', file=sys.stderr)
            return 2
        path = bags[-1]
    if not os.path.isfile(path):
        print(f'summary: {path} is not a file', file=sys.stderr)
        return 2
    print(report(path))
    return 0


if __name__ == '__main__':
    sys.exit(main())
