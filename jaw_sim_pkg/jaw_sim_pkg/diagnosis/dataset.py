"""
Recordings as the finder sees them: trials grouped by condition, aligned to the release.

A trial is what the rig records: the strain-gauge force and the lower-bar position sensor at
a fixed sample rate, with t = 0 at the release.  Conditions group the repeats (all subjects
and repeats of one Fstart / mouth opening / travel); their mean and its standard error over
trials are what the model is fitted to.

The held state before the release is taken from the data, not from the nominal condition: a
subject who is still building up the bite when the solenoid releases (the rig's auto-trigger
releases on the first sample at the threshold, during the ramp), or whose bite wavers, is
released at the force the strain gauge shows just before the release.  ``hold_line`` is the
least-squares line of the condition's pre-release force over ``HOLD_FIT_S``, ending
``HOLD_GUARD_S`` before the release (the last samples before a threshold trigger are biased low
by the trigger itself, the release sample high); its value at t = 0 is the release force.
The cocontraction force (Fopeners) is never taken from a recording: a lab does not know it, so
it stays a fitted parameter of the subject.

Calibration trials (the lower bar released against a known spring, no subject:
``model.calibration_trial``) are grouped by their fixture and carry it (``fixture``); the
finder fits the device and sensor constants to them before it looks at the subject.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.signal import savgol_filter

from ..model import Condition
# one recorded trial is recording.trials.TrialRecord; the calibration records of a bag's
# metadata are read in recording.metadata (the finder's names for both stay here)
from ..recording.metadata import calibration_from_metadata, fixture_from_metadata  # noqa: F401
from ..recording.trials import TrialRecord

SMOOTH_WINDOW_S = 1.1e-3   # Savitzky-Golay window of the velocity estimate
PRE_S = 3e-3               # static hold kept before the release
POST_IMPACT_S = 3e-3       # kept after the impact
HOLD_FIT_S = 5e-3          # pre-release force fitted by a line (the held bite) ...
HOLD_GUARD_S = 1e-3        # ... up to this long before the release


def velocity(position_m: np.ndarray, dt_s: float) -> np.ndarray:
    """
    Smoothing differentiator (Savitzky-Golay, cubic, ~1 ms) of a position signal [m/s].

    Plain differencing of a noisy position overestimates the peak velocity (the paper's
    Discussion); data and model go through the same filter so they compare alike.
    """
    n = int(round(SMOOTH_WINDOW_S / dt_s)) | 1
    n = max(n, 5)
    if position_m.shape[-1] < n:
        return np.gradient(position_m, dt_s, axis=-1)
    return savgol_filter(position_m, n, 3, deriv=1, delta=dt_s, axis=-1, mode='interp')


@dataclasses.dataclass
class ConditionData:
    """All trials of one condition on a common time grid, with mean and standard error."""

    condition: Condition
    t_s: np.ndarray                 # common grid, s from release
    force_n: np.ndarray             # trials x samples
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    impact_s: float                 # release to the (mean) first contact with the end stop
    hold_line: tuple = (0.0, 0.0)   # (force at release [N], slope [N/s]) of the held bite
    calibration: dict = dataclasses.field(default_factory=dict)
    fixture: object = None          # set for the calibration trials of one fixture
    # constants measured by calibration trials: name -> (value, sd) in SI, a prior of the
    # subject's fit (refit.Problem), tighter than the registry's nuisance prior
    calibration_prior: dict = dataclasses.field(default_factory=dict)
    subjects: tuple = ()            # each trial's subject label (the bootstrap's clusters)

    @property
    def release_force_n(self) -> float:
        """Strain-gauge force at the release [N] as the held bite shows it (``hold_line``)."""
        return float(self.hold_line[0])

    def hold_force(self, t_s: np.ndarray) -> np.ndarray:
        """Return the held bite's force line [N] at times ``t_s`` (s from release, before it)."""
        return self.hold_line[0] + self.hold_line[1] * np.asarray(t_s)

    @property
    def n(self) -> int:
        return self.force_n.shape[0]

    def mean(self, signal: str) -> np.ndarray:
        return getattr(self, signal).mean(axis=0)

    def stderr(self, signal: str) -> np.ndarray:
        x = getattr(self, signal)
        return x.std(axis=0, ddof=1) / np.sqrt(x.shape[0])

    def spread(self, signal: str) -> np.ndarray:
        return getattr(self, signal).std(axis=0, ddof=1)


SIGNALS = ('force_n', 'position_m', 'velocity_m_s')
SIGNAL_WORDS = {'force_n': 'force', 'position_m': 'position', 'velocity_m_s': 'velocity'}


def condition_key(c: Condition, fixture=None) -> tuple:
    """Return what groups trials: the condition, and for calibration trials the fixture."""
    return (round(c.fstart_n, 6), round(c.mouth_opening_m, 7), round(c.travel_m, 7),
            c.free_jaw, fixture is not None, repr(fixture))


def fit_hold_line(trials: list[TrialRecord]) -> tuple[float, float]:
    """
    Return (force at release [N], slope [N/s]) of the trials' held bite before the release.

    One least-squares line through the pooled samples of [-HOLD_FIT_S - HOLD_GUARD_S,
    -HOLD_GUARD_S]; a trial with fewer samples there (a bag that starts at the release)
    contributes its first sample as a level.
    """
    return held_line([tr.t_s for tr in trials], [tr.force_n for tr in trials])


def held_line(times, forces) -> tuple[float, float]:
    """
    ``fit_hold_line`` of traces given as arrays: per trace its times [s] and force [N].

    The finder reads a model trial's held bite with it too (``predict``), so the model's
    held line and the data's are one measurement.
    """
    t_all, f_all = [], []
    for t_s, f_n in zip(times, forces):
        m = (t_s >= -HOLD_FIT_S - HOLD_GUARD_S) & (t_s <= -HOLD_GUARD_S)
        if m.sum() >= 3:
            t_all.append(t_s[m])
            f_all.append(f_n[m])
    if not t_all:
        return float(np.mean([f_n[0] for f_n in forces])), 0.0
    t, f = np.concatenate(t_all), np.concatenate(f_all)
    slope, level = np.polyfit(t, f, 1)
    return float(level), float(slope)


def _merged_calibration(trials: list[TrialRecord]) -> dict:
    """Return the calibration every trial agrees on (a slot that differs is left out)."""
    out = dict(trials[0].calibration)
    for tr in trials[1:]:
        for k in list(out):
            if tr.calibration.get(k) != out[k]:
                del out[k]
    return out


def group(trials: list[TrialRecord], dt_s: float = 1e-4) -> list[ConditionData]:
    """Group trials by condition onto a common grid from -PRE_S to impact + POST_IMPACT_S."""
    if not trials:
        raise ValueError('no trials to diagnose')
    by: dict[tuple, list[TrialRecord]] = {}
    for tr in trials:
        # the recorded cocontraction is the rig's secret, never the finder's input
        if tr.condition.opener_force_n is not None:
            tr = dataclasses.replace(tr, condition=dataclasses.replace(tr.condition,
                                                                       opener_force_n=None))
        by.setdefault(condition_key(tr.condition, tr.fixture), []).append(tr)
    calibration = _merged_calibration(trials)
    out = []
    for key in sorted(by):
        group_ = by[key]
        if len(group_) < 2:
            raise ValueError(f'condition {group_[0].condition.label} has {len(group_)} trial; '
                             'the noise estimate needs at least 2 repeats per condition')
        cond = group_[0].condition
        # impact: first sample where the position reaches the travel distance (per trial)
        impacts = []
        for tr in group_:
            hit = np.nonzero((tr.t_s > 0) & (tr.position_m >= cond.travel_m))[0]
            impacts.append(tr.t_s[hit[0]] if hit.size else tr.t_s[-1])
        impact = float(np.median(impacts))
        t_end = min(min(tr.t_s[-1] for tr in group_), impact + POST_IMPACT_S)
        t = np.arange(-PRE_S, t_end + 0.5 * dt_s, dt_s)
        f = np.array([np.interp(t, tr.t_s, tr.force_n) for tr in group_])
        x = np.array([np.interp(t, tr.t_s, tr.position_m) for tr in group_])
        out.append(ConditionData(cond, t, f, x, velocity(x, dt_s), impact, fit_hold_line(group_),
                                 calibration, group_[0].fixture,
                                 subjects=tuple(tr.subject for tr in group_)))
    return out


def phase_edges(cd: ConditionData, model_force=None) -> dict:
    """Return the phases of a trial [s]: static hold, force decay, coast, impact."""
    f = cd.mean('force_n') if model_force is None else model_force
    moving = cd.t_s >= 0
    low = np.nonzero(moving & (f <= 0.1 * cd.condition.fstart_n))[0]
    t_decay_end = cd.t_s[low[0]] if low.size else cd.impact_s
    t_decay_end = min(t_decay_end, cd.impact_s)
    return {'static hold': (cd.t_s[0], 0.0), 'force decay': (0.0, t_decay_end),
            'coast': (t_decay_end, cd.impact_s), 'impact': (cd.impact_s, cd.t_s[-1])}
