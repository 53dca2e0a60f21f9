"""
The calibration stage: the device and its sensors fitted to the calibration trials first.

A lab characterises its device before the subject bites: the bar released against known
fixtures, with no subject (``model.calibration_trial``).  Those trials determine the device's
and the sensors' constants (``refit.calibrate``); the subject's fit starts from them and is
held to them by priors (``ConditionData.calibration_prior``).

What the calibration trials leave beyond the noise is the instrument's, not the subject's: no
muscle acts in them.  A sensor effect among the candidates (a mechanism whose ``sensor`` hook
also transforms calibration trials, ``hooks.in_calibration``) that removes it is accepted
here, on the calibration trials alone, and joins every model of the subject.  A misfit that
none removes leaves the recordings unexplained, whatever the subject's fit shows: a
miscalibrated instrument bends every subject parameter.  Before this stage, a strain-gauge
gain creeping up after the release (``examples/strain_gauge_drift.py``, 2.5 per s) moved the
recorded force by up to 7 N (23 noise sd), and the subject's passive and tendon parameters
absorbed it: ``match``, chi2 / N 0.52.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..mechanisms import Mechanism
from ..mechanisms.hooks import in_calibration
from . import locate as loc_mod
from .refit import FitResult, at_upper_bound, calibrate

# a sensor effect's fit on the calibration trials starts from these shares of its
# physiological range (a fit costs well under a second: three fixtures, no subject)
MAGNITUDES = (0.1, 0.5, 0.9)


@dataclasses.dataclass
class Trial:
    """One sensor effect fitted to the calibration trials."""

    mechanism: Mechanism
    fit: FitResult
    delta_bic: float              # the device alone's BIC - this fit's (positive: better)
    window_rms: float             # where this fit improves on the device alone (its footprint)
    window_floor: float
    leaves: loc_mod.Location | None   # the misfit this fit still leaves
    at_bound: list                # sizes at their upper bound
    accepted: bool = False


@dataclasses.dataclass
class CalibrationStage:
    """The calibration trials, what the device alone leaves in them, and what explains it."""

    data: list                           # the calibration conditions
    device: FitResult                    # the device and sensors alone, fitted to them
    misfit: loc_mod.Location | None      # what ``device`` leaves beyond the noise
    trials: list = dataclasses.field(default_factory=list)   # ``Trial`` per sensor effect
    chosen: Trial | None = None          # the sensor effect accepted (joins the subject's model)

    @property
    def fit(self) -> FitResult:
        """Return the calibration the subject's fit uses: with the accepted effect, if any."""
        return self.chosen.fit if self.chosen is not None else self.device

    @property
    def mechanism(self) -> Mechanism | None:
        """Return the accepted sensor effect, or None."""
        return self.chosen.mechanism if self.chosen is not None else None

    @property
    def unexplained(self) -> bool:
        """Tell whether the calibration trials leave a misfit that no sensor effect removes."""
        return self.misfit is not None and self.chosen is None

    @property
    def location(self) -> loc_mod.Location | None:
        """Return the misfit as a subject-stage location reads: its conditions marked."""
        if self.misfit is None:
            return None
        return dataclasses.replace(
            self.misfit, conditions=[f'calibration {c}' for c in self.misfit.conditions],
            signature=f'{self.misfit.signature}, in the calibration trials (no subject)')

    def prior(self) -> dict:
        """Return {name: (value, sd)}: what the subject's fit is held to (finite sds only)."""
        f = self.fit
        out = {q.name: (f.value_of(q.name), f.uncertainty.get(q.name, np.nan)) for q in f.free}
        return {k: v for k, v in out.items() if np.isfinite(v[1])}

    def look_alikes(self) -> list:
        """Return the sensor effects that explained the misfit as well as the chosen one."""
        return [t.mechanism.name for t in self.trials if t.accepted and t is not self.chosen]


def try_effect(cal: list, device: FitResult, mech: Mechanism, budget: int) -> Trial:
    """Fit ``mech`` with the device from each of ``MAGNITUDES`` (the best kept), and judge it."""
    f = min((calibrate(cal, budget, [mech], magnitude=g) for g in MAGNITUDES),
            key=lambda r: r.bic())
    where = loc_mod.footprint(cal, device.prediction, f.prediction)
    w, fl = (np.nan, np.nan) if where is None else loc_mod.window_rms(cal, f.prediction, where)
    return Trial(mech, f, device.bic() - f.bic(), w, fl, loc_mod.locate(cal, f.prediction),
                 at_upper_bound(f, mech))


def stage(cal: list, candidates, budget: int, min_delta_bic: float, window_factor: float,
          min_margin_bic: float) -> CalibrationStage:
    """
    Fit the device to the calibration trials ``cal``; explain what it leaves if it can.

    A sensor effect is accepted when its BIC gain reaches ``min_delta_bic``, its footprint's
    residual comes within ``window_factor`` of the noise floor, it leaves no misfit anywhere
    in the calibration trials, no size of it sits at its upper bound, and it beats every
    other such effect by ``min_margin_bic`` (else they are look-alikes: nothing is chosen, and
    the misfit stays unexplained).  The rules of the subject's selection, less its held-out
    test: three fixtures leave too few conditions to hold one out.
    """
    device = calibrate(cal, budget)
    out = CalibrationStage(cal, device, loc_mod.locate(cal, device.prediction))
    if out.misfit is None:
        return out
    for m in candidates:
        if not in_calibration(m):
            continue
        t = try_effect(cal, device, m, budget)
        t.accepted = (t.delta_bic >= min_delta_bic and np.isfinite(t.window_rms)
                      and t.window_rms <= window_factor * t.window_floor
                      and t.leaves is None and not t.at_bound)
        out.trials.append(t)
    ok = sorted((t for t in out.trials if t.accepted), key=lambda t: -t.delta_bic)
    if ok and (len(ok) == 1 or ok[0].delta_bic - ok[1].delta_bic >= min_margin_bic):
        out.chosen = ok[0]
    return out
