"""
The one way a bag becomes trials (no ROS): windows, condition, subject, repeat, samples.

A trial is its release, with the samples after the previous trial's end up to its own end.
A trial of a rig bag runs from its LOADING (after the previous TRIAL_DONE) through the hold,
the RELEASED event and the flight to its TRIAL_DONE.  Its window is therefore (the last
TRIAL_DONE before its release, its own TRIAL_DONE]; a trial cut off by the end of the bag
(recorder stopped or killed) runs to the last sample and is not ``complete``.  Its condition
is the last /rig/trial_condition message logged up to its release, else the bag's
``trial_condition_<i>`` metadata record, else its ``jaw_rig`` record (``condition_of``).

Every reader (``analysis.bags.read_trials`` for the mismatch finder, ``analysis.trials.load``
for the tables) takes its trials from ``records``, so both see the same windows, samples,
conditions (opener force included), subjects and repeats.  ``TrialRecord`` is the one class
of a recorded trial, from a bag or synthesized.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..model import Condition
from . import format as fmt
from .mcap_scan import BagError
from .metadata import calibration_from_metadata, fixture_from_metadata
from .samples import SensorSamples, sensor_samples

if TYPE_CHECKING:
    import pandas as pd  # annotations only: a synthesized trial needs no pandas

MIN_SAMPLES = 10       # a window with fewer sensor samples is no trial (cut at its release)


@dataclasses.dataclass(frozen=True)
class TrialWindow:
    """One trial's place in a bag, in 0.1 ms steps."""

    trial: int           # the rig's trial_index
    order: int           # 1-based position among the bag's releases
    n_release: int       # step of its RELEASED event
    n_from: int          # samples after this step belong to it (exclusive; -1: from the start)
    n_to: int            # ... up to and including this step
    complete: bool       # it reached TRIAL_DONE in the bag

    @property
    def t_release_s(self) -> float:
        """Return the simulated time of the release in the bag [s]."""
        return self.n_release * fmt.NS_PER_SAMPLE * 1e-9

    def holds(self, steps: np.ndarray) -> np.ndarray:
        """Return which of the samples at ``steps`` belong to this trial (bool mask)."""
        steps = np.asarray(steps)
        return (steps > self.n_from) & (steps <= self.n_to)

    def times_s(self, steps: np.ndarray) -> np.ndarray:
        """Return the times [s] from this trial's release of the samples at ``steps``."""
        return (np.asarray(steps) - self.n_release) * fmt.NS_PER_SAMPLE * 1e-9


@dataclasses.dataclass
class TrialRecord:
    """
    One recorded trial (SI units), t = 0 at the release: from a bag, or synthesized.

    The arrays are what the mismatch finder fits (``diagnosis.dataset.group``).  A trial read
    from a bag also has its ``window`` there and its ``metadata``; ``analysis.trials.load``
    adds the bag's tables of it (``sensors``, ``events``, ``jaw``).
    """

    condition: Condition
    t_s: np.ndarray
    force_n: np.ndarray            # strain-gauge bite force
    position_m: np.ndarray         # lower-bar position sensor, positive = closing
    subject: str = ''
    repeat: int = 0
    source: str = ''               # the bag's path ('' for a trial not read from one)
    calibration: dict = dataclasses.field(default_factory=dict)  # registry slot -> value
    fixture: object = None     # model.calibration_trial.Fixture: a calibration trial, no subject
    window: TrialWindow | None = None   # its place in the bag it was read from
    metadata: dict = dataclasses.field(default_factory=dict)   # the jaw_experiment record
    truncated: bool = False        # the bag was cut (recorder killed)
    sensors: pd.DataFrame | None = None   # t_s, sample, force_n, bridge_signal_mv_per_v,
    #                                       position_m, velocity_m_s (smoothed), Fresistance
    events: pd.DataFrame | None = None    # event, t_s, sample, value, detail, by_service
    jaw: pd.DataFrame | None = None       # /jaw/state fields with t_s, when recorded

    @property
    def trial(self) -> int:
        """Return the rig's trial_index (1 = first trial of the bag; 0: not from a bag)."""
        return self.window.trial if self.window is not None else 0

    @property
    def t_release_s(self) -> float:
        """Return the simulated time of the release in the bag [s] (0: not from a bag)."""
        return self.window.t_release_s if self.window is not None else 0.0

    @property
    def complete(self) -> bool:
        """Tell whether the trial reached TRIAL_DONE in its bag (a synthesized one has)."""
        return self.window.complete if self.window is not None else True

    def event(self, name: str) -> dict | None:
        """Return the first event ``name`` (e.g. 'IMPACT') of this trial as a dict, or None."""
        if self.events is None:
            return None
        rows = self.events[self.events['event'] == name]
        return None if rows.empty else rows.iloc[0].to_dict()


def split(events, last_step: int) -> list[TrialWindow]:
    """
    Return the trial windows of a bag's events, in release order.

    ``events``: (kind, trial_index, step) of every TrialEvent; ``last_step``: the bag's last
    sensor sample (the end of a trial without TRIAL_DONE).
    """
    events = [(int(k), int(t), int(n)) for k, t, n in events]
    done = [(t, n) for k, t, n in events if k == fmt.EventKind.TRIAL_DONE]
    releases = sorted((n, t) for k, t, n in events if k == fmt.EventKind.RELEASED)
    out = []
    for order, (n_rel, trial) in enumerate(releases, start=1):
        earlier = [n for _, n in done if n < n_rel]
        own = [n for t, n in done if t == trial and n >= n_rel]
        out.append(TrialWindow(trial, order, n_rel, max(earlier) if earlier else -1,
                               min(own) if own else int(last_step), bool(own)))
    return out


def condition_of(metadata: dict, message, trial: int) -> Condition:
    """
    Return a trial's condition: its TrialCondition message, else the bag's metadata.

    ``message``: the last /rig/trial_condition message up to the release, or None; then the
    ``trial_condition_<trial>`` record, then ``jaw_rig``.  Every source decodes through
    ``format.condition_from_fields``, the one rule for the opener force.
    """
    if message is not None:
        return fmt.condition_from_fields(message)
    for name in (fmt.METADATA_TRIAL_CONDITION.format(trial), fmt.METADATA_RIG):
        record = metadata.get(name)
        if record is None:
            continue
        try:
            return fmt.condition_from_fields(record)
        except (KeyError, TypeError, ValueError):
            continue
    raise BagError('no trial condition: neither a /rig/trial_condition message nor '
                   'metadata with the condition')


def subject_of(metadata: dict) -> str:
    """Return the bag's subject: the jaw_experiment record's, else jaw_rig's, else ''."""
    experiment = metadata.get(fmt.METADATA_EXPERIMENT, {})
    return experiment.get('subject', metadata.get(fmt.METADATA_RIG, {}).get('subject', ''))


def _repeat(metadata: dict, window: TrialWindow, n_windows: int) -> int:
    """Return the experiment's repeat for a bag of one trial, else the place in the bag."""
    experiment = metadata.get(fmt.METADATA_EXPERIMENT, {})
    if n_windows != 1 or 'repeat' not in experiment:
        return window.order
    try:
        return int(experiment['repeat'])
    except ValueError:
        return window.order


def _in_step_order(s: SensorSamples | None) -> tuple:
    if s is None or not len(s):
        e = np.zeros(0)
        return e.astype(np.int64), e, e
    order = np.argsort(s.step, kind='stable')
    return s.step[order], s.force_n[order], s.position_m[order]


def records(path, topics: dict, metadata: dict, truncated: bool = False,
            samples: SensorSamples | None = None) -> list[TrialRecord]:
    """
    Return every trial of one decoded bag with at least ``MIN_SAMPLES`` samples.

    ``topics``: topic -> [(log_time_s, message)] (``analysis.bags.read_raw``), with the
    events, the sensors and the trial condition; ``samples``: its ``sensor_samples`` when the
    caller has them already.  A BagError (naming ``path``) when the bag has no release or a
    trial has no condition.
    """
    s = sensor_samples(topics) if samples is None else samples
    step, force, position = _in_step_order(s)
    events = [m for _, m in topics.get(fmt.EVENTS.topic, [])]
    windows = split(((m.event, m.trial_index, m.sample_index) for m in events),
                    int(step.max()) if len(step) else 0)
    if not windows:
        raise BagError(f'{path}: no RELEASED event on {fmt.EVENTS.topic}: no unloading to '
                       'analyse')
    conditions = topics.get(fmt.TRIAL_CONDITION.topic, [])       # (log time, message)
    subject = subject_of(metadata)
    calibration = calibration_from_metadata(metadata)
    fixture = fixture_from_metadata(metadata)
    experiment = dict(metadata.get(fmt.METADATA_EXPERIMENT, {}))
    out = []
    for w in windows:
        message = next((m for t, m in reversed(conditions) if t <= w.t_release_s + 1e-12),
                       None)
        try:
            cond = condition_of(metadata, message, w.trial)
        except BagError as error:
            raise BagError(f'{path}: {error}') from None
        mine = w.holds(step)
        if mine.sum() < MIN_SAMPLES:
            continue
        out.append(TrialRecord(cond, w.times_s(step[mine]), force[mine], position[mine],
                               subject, _repeat(metadata, w, len(windows)), str(path),
                               dict(calibration), fixture, w, dict(experiment), truncated))
    return out
