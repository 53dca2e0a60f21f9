"""
Trials of rig bags as tidy pandas tables and as arrays aligned to the release.

``load(path)`` reads one bag or a folder of bags into ``recording.trials.TrialRecord``
objects, split as ``bags.read_trials`` splits them; every trial carries its condition
(Fstart, mouth opening, travel distance), its virtual subject and
repeat (from the ``jaw_experiment`` metadata the ``experiment`` executable writes), its
sensor samples (strain-gauge force, lower-bar position and, when recorded, the device's
Fresistance components) and, when recorded, the jaw's internal state (/jaw/state), all with
t = 0 at the release.  ``trial_table``, ``sample_table`` and ``aligned`` turn a list of
trials into one table or one array for a whole folder.  Nothing here needs ROS.
"""

from __future__ import annotations

import math
import pathlib
import warnings

import numpy as np
import pandas as pd

from ..model import Condition
from ..recording import format as fmt
from ..recording.samples import SensorSamples, sensor_samples
from ..recording.trials import TrialRecord, TrialWindow, records
from . import bags as B
from . import measures as M

EXPERIMENT_METADATA = fmt.METADATA_EXPERIMENT   # record of the `experiment` executable
NS_PER_SAMPLE = fmt.NS_PER_SAMPLE                # sample n of the rig is at n * 0.1 ms
_RESISTANCE_FIELDS = fmt.RESISTANCE_FIELDS
_JAW_SKIP = ('header', 'sample_index')
TOPICS = B.NEEDED + (B.TOPIC_SENSOR_BLOCK, B.TOPIC_CONDITION, B.TOPIC_RESISTANCE,
                     B.TOPIC_JAW_STATE)
CONDITION_COLUMNS = ('label', 'fstart_n', 'mouth_opening_m', 'travel_m', 'opener_force_n',
                     'free_jaw')
KEY_COLUMNS = ('file', 'trial', 'subject', 'repeat')


def measures_of(tr: TrialRecord) -> dict:
    """Return a trial's derived measures with uncertainty (see ``measures.trial_measures``)."""
    rel = tr.event('RELEASED')
    return M.trial_measures(tr.t_s, tr.force_n, tr.position_m, tr.condition.travel_m,
                            None if rel is None else rel['value'])


def _sample(msg) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // NS_PER_SAMPLE


def _sensor_frame(s: SensorSamples) -> pd.DataFrame:
    df = pd.DataFrame({'sample': s.step, 'force_n': s.force_n,
                       'bridge_signal_mv_per_v': s.bridge_mv_v, 'position_m': s.position_m})
    if s.resistance is not None:
        df['solenoid_holding'] = s.holding
        for k, f in enumerate(fmt.RESISTANCE_FIELDS):
            df[f] = s.resistance[:, k]
    return df.sort_values('sample', kind='stable').reset_index(drop=True)


def _jaw_frame(raw: dict) -> pd.DataFrame | None:
    msgs = raw['topics'].get(B.TOPIC_JAW_STATE)
    if not msgs:
        return None
    first = msgs[0][1]
    fields = [f for f in first.__slots__ if f not in _JAW_SKIP] if hasattr(
        first, '__slots__') else [f for f in vars(first) if f not in _JAW_SKIP]
    data = {'sample': [_sample(m) for _, m in msgs]}
    for f in fields:
        data[f] = [getattr(m, f) for _, m in msgs]
    return pd.DataFrame(data)


def _event_frame(raw: dict) -> pd.DataFrame:
    ev = raw['topics'][B.TOPIC_EVENTS]
    return pd.DataFrame({
        'event': [B.EVENT_NAMES[m.event] if m.event < len(B.EVENT_NAMES) else str(m.event)
                  for _, m in ev],
        'trial': [int(m.trial_index) for _, m in ev],
        'sample': [int(m.sample_index) for _, m in ev],
        'value': [float(m.value) for _, m in ev],
        'detail': [m.detail for _, m in ev],
        'by_service': [bool(m.by_service) for _, m in ev]})


def _within(table: pd.DataFrame, w: TrialWindow) -> pd.DataFrame:
    """Return the rows of ``table`` (a 'sample' column) in trial window ``w``, with t_s."""
    out = table[w.holds(table['sample'].to_numpy())].copy()
    out.insert(0, 't_s', w.times_s(out['sample'].to_numpy()))
    return out.reset_index(drop=True)


def load_bag(path, jaw_state: bool = True) -> list[TrialRecord]:
    """Every trial with a release in one bag, with its tables (BagError when it has none)."""
    path = pathlib.Path(path)
    topics = TOPICS if jaw_state else tuple(t for t in TOPICS if t != B.TOPIC_JAW_STATE)
    raw = B.read_raw(path, topics=topics)
    B.missing_topics(path, raw)
    samples = sensor_samples(raw['topics'])      # full rate: the blocks, else per sample
    trials = records(path, raw['topics'], raw['metadata'], raw['truncated'], samples)
    if not trials:
        raise B.BagError(f'{path}: no trial with samples around its release')
    sensors = _sensor_frame(samples)
    jaw = _jaw_frame(raw) if jaw_state else None
    events = _event_frame(raw)
    for tr in trials:
        w = tr.window
        tr.sensors = _within(sensors, w)
        tr.sensors['velocity_m_s'] = M.smooth_velocity(tr.sensors['t_s'].to_numpy(),
                                                       tr.sensors['position_m'].to_numpy())
        ev = events[events['trial'] == w.trial].copy()
        ev.insert(1, 't_s', w.times_s(ev['sample'].to_numpy()))
        tr.events = ev.reset_index(drop=True)
        tr.jaw = None if jaw is None else _within(jaw, w)
    return trials


def load(path, jaw_state: bool = True) -> list[TrialRecord]:
    """Every trial of one bag or of every bag in a folder (in file order)."""
    out = []
    for f in B.bag_files(path):
        out.extend(load_bag(f, jaw_state=jaw_state))
    return out


def _condition_row(c: Condition) -> dict:
    return {'label': c.label, 'fstart_n': c.fstart_n, 'mouth_opening_m': c.mouth_opening_m,
            'travel_m': c.travel_m,
            'opener_force_n': math.nan if c.opener_force_n is None else c.opener_force_n,
            'free_jaw': c.free_jaw}


def _key_row(tr: TrialRecord) -> dict:
    return {'file': pathlib.Path(tr.source).name, 'trial': tr.trial, 'subject': tr.subject,
            'repeat': tr.repeat}


def trial_table(trials, measures: bool = True) -> pd.DataFrame:
    """
    Return one row per trial: keys, condition, rig events and the derived measures.

    A measure ``m`` comes with ``m_sd``, its standard uncertainty.  ``impact_velocity_rig_m_s``
    is what the rig's device computed from the exact state at the impact (the truth for a
    simulated trial; a real experiment has no such number).
    """
    rows = []
    for tr in trials:
        row = {**_key_row(tr), **_condition_row(tr.condition), 'path': str(tr.source),
               't_release_s': tr.t_release_s, 'samples': len(tr.sensors),
               'complete': tr.complete, 'truncated': tr.truncated}
        imp = tr.event('IMPACT')
        done = tr.event('TRIAL_DONE')
        row['impact_time_rig_s'] = imp['t_s'] if imp else math.nan
        row['impact_velocity_rig_m_s'] = imp['value'] if imp else math.nan
        row['peak_force_after_release_n'] = done['value'] if done else math.nan
        if measures:
            for name, est in measures_of(tr).items():
                row[name] = est.value
                if name not in M.NO_SD:
                    row[f'{name}_sd'] = est.sd
        rows.append(row)
    return pd.DataFrame(rows)


def sample_table(trials, what: str = 'sensors') -> pd.DataFrame:
    """
    Return the samples of every trial in one long table (one row per sample and trial).

    ``what``: 'sensors' (force, position, smoothed velocity, Fresistance) or 'jaw'
    (/jaw/state).  Each row carries the trial's keys and condition.
    """
    parts = []
    for tr in trials:
        df = tr.sensors if what == 'sensors' else tr.jaw
        if what not in ('sensors', 'jaw'):
            raise ValueError(f"what = {what!r}; allowed: 'sensors' or 'jaw'")
        if df is None:
            raise B.BagError(f'{tr.source}: no {B.TOPIC_JAW_STATE} recorded')
        df = df.copy()
        for k, v in {**_key_row(tr), **_condition_row(tr.condition)}.items():
            df[k] = v
        parts.append(df)
    if not parts:
        raise ValueError('no trials')
    out = pd.concat(parts, ignore_index=True)
    front = list(KEY_COLUMNS) + list(CONDITION_COLUMNS)
    return out[front + [c for c in out.columns if c not in front]]


def aligned(trials, column: str, t_s: np.ndarray, what: str = 'sensors') -> np.ndarray:
    """Return ``column`` of every trial on the grid ``t_s`` (trials x times; NaN outside)."""
    t_s = np.asarray(t_s, dtype=float)
    out = np.full((len(trials), len(t_s)), np.nan)
    for i, tr in enumerate(trials):
        df = tr.sensors if what == 'sensors' else tr.jaw
        if df is None or column not in df:
            raise KeyError(f'{tr.source}: no column {column!r} in its {what}')
        t, y = df['t_s'].to_numpy(), df[column].to_numpy(dtype=float)
        inside = (t_s >= t[0]) & (t_s <= t[-1])
        out[i, inside] = np.interp(t_s[inside], t, y)
    return out


def group_by_condition(trials) -> dict:
    """Condition label -> its trials, in the order of first appearance."""
    out: dict = {}
    for tr in trials:
        out.setdefault(tr.condition.label, []).append(tr)
    return out


def condition_bands(trials, columns, t_s) -> pd.DataFrame:
    """
    Return the mean and SD over the repeats of each condition, on a grid of times.

    Tidy: one row per condition, signal and time, with columns label, signal, t_s, mean, sd,
    n (the trials that cover that time).
    """
    rows = []
    for label, group in group_by_condition(trials).items():
        for col in ([columns] if isinstance(columns, str) else columns):
            a = aligned(group, col, t_s)
            n = np.sum(np.isfinite(a), axis=0)
            with warnings.catch_warnings():
                # a time no trial covers is NaN, as intended
                warnings.simplefilter('ignore', RuntimeWarning)
                mean = np.nanmean(a, axis=0)
                sd = np.nanstd(a, axis=0, ddof=1)
            sd[n < 2] = np.nan
            rows.append(pd.DataFrame({'label': label, 'signal': col, 't_s': t_s,
                                      'mean': mean, 'sd': sd, 'n': n}))
    return pd.concat(rows, ignore_index=True)
