"""
The `summary` executable: what one rig bag says about its trials, read from the MCAP alone.

    summary bags/20261213T101500_F100_MO33.5_TD3.7.mcap     (no argument: the newest bag)

Prints per trial: the peak force of the hold, the release time, the time from release to
zero force and the lower bar's travel then (searched up to the impact only: after it the
force rebounds from the end stop), the impact velocity and the end-stop peak; then the
messages per topic.  The bag is read with ``recording.mcap_scan``: a file that is not a
usable bag gives one line and exit 2, a killed bag is read with a one-line warning.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import math
import os
import sys
import warnings

import numpy as np

from .recording import format as fmt
from .recording.decode import decode
from .recording.mcap_scan import BagError, TruncatedBagWarning, scan
from .recording.samples import sensor_samples

NS_PER_SAMPLE = fmt.NS_PER_SAMPLE
ZERO_FORCE_FRACTION = 0.01   # "zero force": the bite fell below 1 % of its value at release
TOPIC_GAUGE = fmt.STRAIN_GAUGE.topic
TOPIC_POSITION = fmt.POSITION.topic
TOPIC_EVENTS = fmt.EVENTS.topic
EVENT_NAMES = fmt.EVENT_NAMES
_COUNTED = (fmt.SENSOR_BLOCK, fmt.STRAIN_GAUGE, fmt.POSITION, fmt.RESISTANCE, fmt.JAW_STATE,
            fmt.EVENTS)


@dataclasses.dataclass
class BagData:
    """The rig topics of one bag as arrays (SI; sample = simulated time / 0.1 ms)."""

    counts: dict
    gauge_sample: np.ndarray     # simulated sample (0.1 ms step) of each strain-gauge sample
    gauge_index: np.ndarray      # its sample_index (running counter); all samples, from the
    #                              sensor blocks where the bag has them
    force_n: np.ndarray
    position_sample: np.ndarray
    position_index: np.ndarray
    position_m: np.ndarray
    events: list                 # (event name, trial, sample_index, value, detail, by_service)
    metadata: dict
    sequences: dict              # topic -> per-message sample_index where the type has one
    profile: str
    truncated: bool = False
    lost: str = ''


def _sample(stamp) -> int:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // NS_PER_SAMPLE


def read_bag(path: str) -> BagData:
    """Decode the sensor and event topics of a rig bag (raises BagError for a bad file)."""
    sc = scan(path)
    if not set(sc.channels) & set(fmt.BY_TOPIC):
        raise BagError(f'{path}: not a rig bag: none of its topics '
                       f'({", ".join(sorted(sc.channels)[:4])}) is a rig topic')
    topics = decode(sc, [c.topic for c in _COUNTED])
    events = sorted(((EVENT_NAMES[m.event] if m.event < len(EVENT_NAMES) else str(m.event),
                      m.trial_index, m.sample_index, m.value, m.detail, m.by_service)
                     for _, m in topics.get(TOPIC_EVENTS, [])),
                    key=lambda e: (e[2], EVENT_NAMES.index(e[0]) if e[0] in EVENT_NAMES else 9))
    seqs = {t: np.sort(np.array([m.sample_index for _, m in v], np.int64))
            for t, v in topics.items() if v and hasattr(v[0][1], 'sample_index')}
    s = sensor_samples(topics)
    if s is None:
        e = np.zeros(0, np.int64)
        return BagData(sc.counts(), e, e, e * 1.0, e, e, e * 1.0, events, sc.metadata, seqs,
                       sc.profile, sc.truncated, sc.lost)
    if s.source == fmt.SENSOR_BLOCK.topic:
        seqs[s.source] = np.sort(s.counter)
    o = np.argsort(s.counter, kind='stable')
    return BagData(sc.counts(), s.step[o], s.counter[o], s.force_n[o], s.step[o], s.counter[o],
                   s.position_m[o], events, sc.metadata, seqs, sc.profile, sc.truncated,
                   sc.lost)


@dataclasses.dataclass
class TrialSummary:
    """One released trial: forces [N], times [s], travel [m], velocity [m/s]."""

    trial: int
    peak_force_n: float              # the hold: LOADING to the release
    release_time_s: float
    force_at_release_n: float
    release_to_zero_force_s: float   # NaN when the force stays above zero until the impact
    travel_at_zero_force_m: float
    impact_velocity_m_s: float
    end_stop_peak_n: float           # impact to TRIAL_DONE: the bar on its end stop


def _first(bag: BagData, name: str, trial: int, default):
    hits = [e for e in bag.events if e[0] == name and e[1] == trial]
    return hits[0] if hits else default


def _peak(bag: BagData, lo: int, hi: int) -> float:
    m = (bag.gauge_sample >= lo) & (bag.gauge_sample <= hi)
    return float(np.max(bag.force_n[m])) if m.any() else math.nan


def summarize(bag: BagData) -> list[TrialSummary]:
    """One TrialSummary per released trial in the bag."""
    out = []
    big = np.iinfo(np.int64).max
    for name, trial, n_rel, f_rel, _, _ in bag.events:
        if name != 'RELEASED':
            continue
        n_end = _first(bag, 'TRIAL_DONE', trial, (0, 0, big))[2]
        n_start = _first(bag, 'LOADING', trial, (0, 0, 0))[2]
        impact = _first(bag, 'IMPACT', trial, None)
        n_imp = impact[2] if impact is not None else n_end
        # the zero-force search ends at the impact: after it the end stop pushes back
        after = (bag.gauge_sample >= n_rel) & (bag.gauge_sample <= n_imp)
        zero = np.nonzero(after & (bag.force_n <= ZERO_FORCE_FRACTION * f_rel))[0]
        t_zero = x_zero = math.nan
        if zero.size:
            n_zero = int(bag.gauge_sample[zero[0]])
            t_zero = (n_zero - n_rel) * NS_PER_SAMPLE * 1e-9
            k = np.searchsorted(bag.position_sample, n_zero)
            if k < bag.position_sample.size and bag.position_sample[k] == n_zero:
                x_zero = float(bag.position_m[k])
        out.append(TrialSummary(
            trial, _peak(bag, n_start, n_rel), n_rel * NS_PER_SAMPLE * 1e-9, f_rel, t_zero,
            x_zero, impact[3] if impact is not None else math.nan,
            _peak(bag, n_imp, n_end) if impact is not None else math.nan))
    return out


def _ms(value_s: float, note: str) -> str:
    return f'{value_s * 1e3:9.3f} ms' if math.isfinite(value_s) else f'      n/a    ({note})'


def report(path: str, bag: BagData | None = None) -> str:
    """Return the summary text of one bag."""
    bag = read_bag(path) if bag is None else bag
    lines = [f'bag: {path} (profile {bag.profile!r})']
    if bag.truncated:
        lines.append(f'  truncated (recorder killed): {bag.lost}; `recover {path}` completes it')
    rig = bag.metadata.get(fmt.METADATA_RIG, {})
    if rig:
        lines.append(f'condition {rig.get("condition", "?")}, parameter hash '
                     f'{rig.get("parameter_hash", "?")}, {rig.get("software_version", "?")}')
    trials = summarize(bag)
    if not trials:
        lines.append('no released trial in this bag')
    for s in trials:
        lines += [
            f'trial {s.trial}:',
            f'  peak force of the hold        {s.peak_force_n:9.3f} N',
            f'  release time                  {s.release_time_s:9.4f} s '
            f'(force at release {s.force_at_release_n:.3f} N)',
            f'  release to zero force         '
            f'{_ms(s.release_to_zero_force_s, "not below 1 % before the impact")}'
            + (f' (zero force: < {ZERO_FORCE_FRACTION:.0%} of the force at release)'
               if math.isfinite(s.release_to_zero_force_s) else ''),
            f'  travel at zero force          {s.travel_at_zero_force_m * 1e3:9.4f} mm',
            f'  impact velocity               {s.impact_velocity_m_s:9.4f} m/s',
            f'  end-stop peak (after impact)  {s.end_stop_peak_n:9.3f} N',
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
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', TruncatedBagWarning)
            text = report(path)
    except BagError as error:
        print(f'summary: {error}', file=sys.stderr)
        return 2
    for w in caught:
        if issubclass(w.category, TruncatedBagWarning):
            print(f'summary: warning: {w.message}', file=sys.stderr)
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:       # `summary bag | head`: the reader has all it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == '__main__':
    sys.exit(main())
