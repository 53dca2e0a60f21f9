"""
Trials of rig bags as tidy pandas tables and as arrays aligned to the release.

``load(path)`` reads one bag or a folder of bags into ``RecordedTrial`` objects; every trial
carries its condition (Fstart, mouth opening, travel distance), its virtual subject and
repeat (from the ``jaw_experiment`` metadata the ``experiment`` executable writes), its
sensor samples (strain-gauge force, lower-bar position and, when recorded, the device's
Fresistance components) and, when recorded, the jaw's internal state (/jaw/state), all with
t = 0 at the release.  ``trial_table``, ``sample_table`` and ``aligned`` turn a list of
trials into one table or one array for a whole folder.  Nothing here needs ROS.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import warnings

import numpy as np
import pandas as pd

from ..model import Condition
from ..recording import format as fmt
from ..recording.samples import sensor_samples
from ..recording.trials import split as split_trials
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


@dataclasses.dataclass
class RecordedTrial:
    """One unloading trial of a bag, t = 0 at the release (SI)."""

    source: pathlib.Path
    trial: int                 # trial_index of the rig (1 = first trial of the bag)
    condition: Condition
    subject: str
    repeat: int
    t_release_s: float         # simulated time of the release in the bag
    sensors: pd.DataFrame      # t_s, sample, force_n, bridge_signal_mv_per_v, position_m,
    #                            velocity_m_s (smoothed), Fresistance components if recorded
    events: pd.DataFrame       # event, t_s, sample, value, detail, by_service
    jaw: pd.DataFrame | None   # /jaw/state fields with t_s, or None when not recorded
    metadata: dict             # the bag's jaw_experiment record (empty without one)
    complete: bool             # the trial reached TRIAL_DONE in the bag
    truncated: bool            # the bag was cut (recorder killed)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times from the release [s]."""
        return self.sensors['t_s'].to_numpy()

    @property
    def force_n(self) -> np.ndarray:
        """Strain-gauge bite force [N]."""
        return self.sensors['force_n'].to_numpy()

    @property
    def position_m(self) -> np.ndarray:
        """Lower-bar position sensor [m], positive = closing."""
        return self.sensors['position_m'].to_numpy()

    def event(self, name: str) -> dict | None:
        """Return the first event ``name`` (e.g. 'IMPACT') of this trial as a dict, or None."""
        rows = self.events[self.events['event'] == name]
        return None if rows.empty else rows.iloc[0].to_dict()

    def measures(self) -> dict:
        """Return the derived measures with uncertainty (see ``measures.trial_measures``)."""
        rel = self.event('RELEASED')
        return M.trial_measures(self.t_s, self.force_n, self.position_m,
                                self.condition.travel_m,
                                None if rel is None else rel['value'])

    def record(self):
        """Return this trial as the mismatch finder's diagnosis.dataset.TrialRecord."""
        from ..diagnosis.dataset import TrialRecord    # here: diagnosis imports analysis
        return TrialRecord(self.condition, self.t_s, self.force_n, self.position_m,
                           self.subject, self.repeat, str(self.source))


def _sample(msg) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // NS_PER_SAMPLE


def _condition(msg, meta: dict, trial: int) -> Condition:
    """Return the trial's condition: its TrialCondition message, else the bag's metadata."""
    if msg is not None:
        return fmt.condition_from_fields(msg)
    for name in (fmt.METADATA_TRIAL_CONDITION.format(trial), fmt.METADATA_RIG):
        m = meta.get(name)
        if m is None:
            continue
        try:
            return fmt.condition_from_fields(m)
        except (KeyError, TypeError, ValueError):
            continue
    raise B.BagError('no trial condition: neither a /rig/trial_condition message nor '
                     'metadata with the condition')


def _sensor_frame(raw: dict) -> pd.DataFrame:
    s = sensor_samples(raw['topics'])      # full rate: the blocks, else per sample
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


def load_bag(path, jaw_state: bool = True) -> list[RecordedTrial]:
    """Every trial with a release in one bag (BagError when it has none)."""
    path = pathlib.Path(path)
    topics = TOPICS if jaw_state else tuple(t for t in TOPICS if t != B.TOPIC_JAW_STATE)
    raw = B.read_raw(path, topics=topics)
    B.missing_topics(path, raw)
    sensors = _sensor_frame(raw)
    jaw = _jaw_frame(raw) if jaw_state else None
    events = _event_frame(raw)
    conds = raw['topics'].get(B.TOPIC_CONDITION, [])
    meta = raw['metadata']
    exp = dict(meta.get(EXPERIMENT_METADATA, {}))
    windows = split_trials(
        zip([fmt.EVENT_NAMES.index(e) if e in fmt.EVENT_NAMES else -1 for e in events['event']],
            events['trial'], events['sample']),
        int(sensors['sample'].max()) if len(sensors) else 0)
    if not windows:
        raise B.BagError(f'{path}: no RELEASED event on {B.TOPIC_EVENTS}: no unloading to '
                         'analyse')
    trials = []
    for w in windows:
        k, order, n_rel, n_from, n_to, complete = (w.trial, w.order, w.n_release, w.n_from,
                                                   w.n_to, w.complete)
        t_rel = n_rel * NS_PER_SAMPLE * 1e-9
        c_msg = next((m for t, m in reversed(conds) if t <= t_rel + 1e-12), None)
        try:
            cond = _condition(c_msg, meta, k)
        except B.BagError as error:
            raise B.BagError(f'{path}: {error}') from None
        s = sensors[(sensors['sample'] > n_from) & (sensors['sample'] <= n_to)].copy()
        if len(s) < 10:
            continue
        s.insert(0, 't_s', (s['sample'].to_numpy() - n_rel) * NS_PER_SAMPLE * 1e-9)
        s['velocity_m_s'] = M.smooth_velocity(s['t_s'].to_numpy(), s['position_m'].to_numpy())
        s = s.reset_index(drop=True)
        ev = events[events['trial'] == k].copy()
        ev.insert(1, 't_s', (ev['sample'].to_numpy() - n_rel) * NS_PER_SAMPLE * 1e-9)
        j = None
        if jaw is not None:
            j = jaw[(jaw['sample'] > n_from) & (jaw['sample'] <= n_to)].copy()
            j.insert(0, 't_s', (j['sample'].to_numpy() - n_rel) * NS_PER_SAMPLE * 1e-9)
            j = j.reset_index(drop=True)
        subject = exp.get('subject', meta.get('jaw_rig', {}).get('subject', ''))
        try:
            repeat = int(exp['repeat']) if len(windows) == 1 and 'repeat' in exp else order
        except ValueError:
            repeat = order
        trials.append(RecordedTrial(path, k, cond, subject, repeat, t_rel, s,
                                    ev.reset_index(drop=True), j, exp, complete,
                                    raw['truncated']))
    if not trials:
        raise B.BagError(f'{path}: no trial with samples around its release')
    return trials


def load(path, jaw_state: bool = True) -> list[RecordedTrial]:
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


def _key_row(tr: RecordedTrial) -> dict:
    return {'file': tr.source.name, 'trial': tr.trial, 'subject': tr.subject,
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
            for name, est in tr.measures().items():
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
