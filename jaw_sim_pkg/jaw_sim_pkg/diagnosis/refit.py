"""
Refits of the model to a recording set: the baseline, and the baseline plus one mechanism.

Residuals are the condition means of the recordings minus the model, each in units of the
condition's noise floor (standard error of the mean over trials, estimated from the
trial-to-trial spread), for the force and position signals, every 0.5 ms from the hold to
just after the impact.  Baseline and candidates get the same optimizer (trust-region least
squares) with the same evaluation budget, starting from the same baseline values.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

from ..mechanisms.base import Mechanism
from ..model.conditions import ConditionError
from ..model.parameters import INDEX, REGISTRY, defaults
from .dataset import ConditionData
from .predict import predict

BASELINE_FREE = ('passive_stiffness', 'passive_scale', 'tendon_strain_at_fmax', 'tendon_shape',
                 'closer_type2_fraction', 'opener_type2_fraction', 'opener_force')
FIT_SIGNALS = ('force_n', 'position_m')
DECIMATE = 5                # every 5th sample (0.5 ms at 10 kHz)
SE_FLOOR = {'force_n': 0.05, 'position_m': 0.5e-6, 'velocity_m_s': 0.002}
DEFAULT_BUDGET = 60         # model evaluations per fit (each: all conditions in one batch)


def noise_scale(cd: ConditionData, signal: str) -> np.ndarray:
    """Return the standard error of the condition mean per sample, floored (the noise floor)."""
    return np.maximum(cd.stderr(signal), SE_FLOOR[signal])


@dataclasses.dataclass
class FitResult:
    params: np.ndarray
    mechanism: Mechanism | None
    values: dict
    chi2: float
    n_residuals: int
    n_free: int
    prediction: list
    nfev: int
    uncertainty: dict

    def bic(self, correlation: int = 4) -> float:
        """BIC with the residuals counted as N / correlation independent samples."""
        n = self.n_residuals / correlation
        return n * np.log(self.chi2 / self.n_residuals) + self.n_free * np.log(n)


def residual_vector(data, prediction) -> np.ndarray:
    parts = []
    for cd, pr in zip(data, prediction):
        for s in FIT_SIGNALS:
            r = (cd.mean(s) - pr[s]) / noise_scale(cd, s)
            parts.append(r[::DECIMATE])
    return np.concatenate(parts)


def fit(data: list[ConditionData], mechanism: Mechanism | None = None, start=None,
        budget: int = DEFAULT_BUDGET, free=BASELINE_FREE) -> FitResult:
    """Least-squares refit of the baseline parameters (and the mechanism's) to ``data``."""
    base = defaults() if start is None else np.asarray(start, dtype=np.float64).copy()
    mech_pars = list(mechanism.parameters) if mechanism is not None else []
    lo = np.array([REGISTRY[n].lower for n in free] + [m.lower for m in mech_pars])
    hi = np.array([REGISTRY[n].upper for n in free] + [m.upper for m in mech_pars])
    x0 = np.array([base[INDEX[n]] for n in free]
                  + [m.at_magnitude(0.5) for m in mech_pars])
    u0 = np.clip((x0 - lo) / (hi - lo), 0.02, 0.98)
    n_base = len(free)

    def unpack(u):
        x = lo + u * (hi - lo)
        p = base.copy()
        p[[INDEX[n] for n in free]] = x[:n_base]
        vals = {m.name: float(v) for m, v in zip(mech_pars, x[n_base:])}
        return p, vals

    cache = {}

    def fun(u):
        key = u.tobytes()
        if key not in cache:
            p, vals = unpack(u)
            try:
                cache[key] = residual_vector(data, predict(data, p, mechanism, vals,
                                                           signals=FIT_SIGNALS))
            except (ConditionError, RuntimeError):
                cache[key] = np.full(_n_res(data), 1e3)
        return cache[key]

    res = least_squares(fun, u0, bounds=(0.0, 1.0), method='trf', diff_step=1e-3,
                        max_nfev=max(2, budget // (len(u0) + 1)), x_scale=1.0)
    p, vals = unpack(res.x)
    prediction = predict(data, p, mechanism, vals)
    r = residual_vector(data, prediction)
    chi2 = float(r @ r)
    unc = _uncertainty(res, lo, hi, free, mech_pars, chi2, r.size)
    return FitResult(p, mechanism, vals, chi2, r.size, len(u0), prediction, res.nfev, unc)


def _n_res(data):
    return sum(len(cd.t_s[::DECIMATE]) for cd in data) * len(FIT_SIGNALS)


def _uncertainty(res, lo, hi, free, mech_pars, chi2, n):
    """1-sigma from the Jacobian at the optimum, scaled by the reduced chi-square."""
    names = list(free) + [m.name for m in mech_pars]
    try:
        jtj = res.jac.T @ res.jac
        cov = np.linalg.pinv(jtj) * max(chi2 / max(n - len(names), 1), 1.0)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None)) * (hi - lo)
    except (np.linalg.LinAlgError, ValueError):
        sd = np.full(len(names), np.nan)
    return {nm: float(s) for nm, s in zip(names, sd)}
