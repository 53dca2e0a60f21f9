"""
Honest intervals of a refit: a linearized cluster bootstrap over subjects.

The refit's own 1-sigma (``refit.uncertainty``, from the Jacobian) treats every residual sample
as independent.  They are not: a trial's trace is one draw (its noise is band-limited, its
subject's parameters differ from the next subject's), so samples of one trace, and trials of
one subject across conditions, move together.  The independent units are the subjects: the
cluster bootstrap resamples them with replacement, each with all its trials in every condition
(one subject bites in all of them).  Resampling the trials within a drawn subject as well would
count the trial-to-trial variance twice: it is in each subject's mean already (Davison and
Hinkley 1997, sec. 3.8).  The condition means change; the fit's answer
to that change is the Gauss-Newton step at its optimum (the Jacobian is the fit's own), so a
resample costs a matrix product, not a refit ("one-step" bootstrap, Davison and Hinkley 1997,
sec. 6.2).  With S subjects the resampled between-subject variance is (S - 1) / S of the
sample's; the deviations are scaled by sqrt(S / (S - 1)) to undo that.  Recordings without
subject labels (or of one subject) resample trials per condition instead.

With few independent units the bootstrap's variance has few degrees of freedom (two subjects:
one), and an interval of one such sd covers the truth far less often than 68 %: 50 % for two
subjects, as the benchmark's 46 % showed.  The reported sd is therefore the half-width of the
Student-t interval of U - 1 degrees of freedom at 68.3 % for U units (x 1.84 for two
subjects, 1.32 for three, 1.07 for nine): the few-clusters correction of Cameron and Miller
(2015, J. Human Resources 50:317, sec. VI.C).

A bias (a model-form error the fit absorbs) widens no interval; the discrepancy and the window
residuals of the report say how far the final model is from the data.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats

from .refit import FIT_SIGNALS, FitResult, fit_mask, noise_scale

N_BOOTSTRAP = 400
SEED = 20261218
ONE_SIGMA = float(stats.norm.cdf(1.0))      # 0.8413: the upper end of a 68.3 % interval
METHOD = ('linearized cluster bootstrap over subjects: subjects resampled with replacement, '
          'each with all its trials in every condition; the fit\'s answer to a resample is its '
          'Gauss-Newton step at the optimum; {n} resamples; deviations scaled by sqrt(S/(S-1)) '
          'for S subjects. Without subject labels (or with one subject): trials resampled per '
          'condition. The sd given is the half-width of the 68.3 % Student-t interval of '
          'U - 1 degrees of freedom for U resampled units (subjects, or trials), and never '
          'less than the curvature\'s (Jacobian) sd at the measured noise floor.')


def t_factor(dof: int) -> float:
    """Return the 68.3 % Student-t half-width of ``dof`` degrees of freedom, in its sd."""
    return float(stats.t.ppf(ONE_SIGMA, max(int(dof), 1)))


def _clusters(cd) -> list[np.ndarray]:
    """Trial indices of a condition per subject label (one cluster per trial when unlabeled)."""
    labels = list(getattr(cd, 'subjects', ()) or ())
    if len(labels) != cd.n or len(set(labels)) < 2:
        return [np.array([i]) for i in range(cd.n)]
    out: dict = {}
    for i, s in enumerate(labels):
        out.setdefault(s, []).append(i)
    return [np.array(v) for _, v in sorted(out.items())]


def resampled_residual_shifts(data, n_boot: int, rng) -> tuple[np.ndarray, float, int]:
    """
    Return the data residuals' change per resample, the variance correction and the units.

    The first is n_boot x n_data (noise units, the fit's samples); the second U / (U - 1);
    the third U, the independent units resampled (subjects, or trials per condition).
    """
    subject_sets = [sorted(set(getattr(cd, 'subjects', ()) or ())) for cd in data]
    labels = sorted({s for ss in subject_sets for s in ss})
    hierarchical = len(labels) >= 2 and all(
        len(getattr(cd, 'subjects', ()) or ()) == cd.n for cd in data)
    n_units = len(labels) if hierarchical else min(cd.n for cd in data)
    factor = n_units / max(n_units - 1, 1)
    by = [{s: np.flatnonzero(np.asarray(cd.subjects) == s) for s in labels}
          if hierarchical else None for cd in data]
    shifts = []
    for _ in range(n_boot):
        drawn = rng.choice(len(labels), size=len(labels), replace=True) if hierarchical else None
        parts = []
        for cd, own_of in zip(data, by):
            m = fit_mask(cd)
            if hierarchical:
                idx = [own_of[labels[k]] for k in drawn if own_of[labels[k]].size]
                idx = np.concatenate(idx) if idx else rng.integers(0, cd.n, cd.n)
            else:
                idx = rng.integers(0, cd.n, cd.n)
            for s in FIT_SIGNALS:
                x = getattr(cd, s)
                d_mean = x[idx].mean(axis=0) - x.mean(axis=0)
                parts.append((d_mean / noise_scale(cd, s))[m])
        shifts.append(np.concatenate(parts))
    return np.array(shifts), factor, n_units


def bootstrap_sd(data, f: FitResult, n_boot: int = N_BOOTSTRAP, seed: int = SEED) -> dict:
    """
    1-sigma of every free parameter of ``f`` (SI units): the cluster bootstrap's, t-corrected.

    Returns {} when the fit has no Jacobian (nothing to linearize about).
    """
    if f.jac is None or f.unit_x is None:
        return {}
    rng = np.random.default_rng(seed)
    shifts, factor, n_units = resampled_residual_shifts(data, n_boot, rng)
    n_data = shifts.shape[1]
    if f.jac.shape[0] < n_data:
        return {}
    # the data residual moves by the shift, the prior rows do not: the step solves
    # min |r + dr + J du| in the least-squares sense
    rhs = np.zeros((f.jac.shape[0], n_boot))
    rhs[:n_data] = shifts.T
    du = -np.linalg.lstsq(f.jac, rhs, rcond=None)[0]       # n_free x n_boot
    sd_u = np.sqrt(factor) * du.std(axis=1, ddof=1) * t_factor(n_units - 1)
    out = {}
    for p, ui, s in zip(f.free, f.unit_x, sd_u):
        h = 1e-6
        lo, hi = max(ui - h, 0.0), min(ui + h, 1.0)
        dx = (p.from_unit(hi) - p.from_unit(lo)) / (hi - lo)
        out[p.name] = float(abs(dx) * s)
    return out


def with_bootstrap(data, f: FitResult | None, n_boot: int = N_BOOTSTRAP) -> FitResult | None:
    """
    Return ``f`` with its uncertainty the larger of the bootstrap's and the curvature's.

    With two subjects the bootstrap's sd has one degree of freedom: when the two happen to
    agree it comes out near zero (a hyoid follow fraction +- 0.0017, 9 of those from the
    truth, where the curvature says +- 0.056).  The noise alone bounds the interval from
    below: the curvature's sd (``refit.uncertainty``, at the measured noise floor) is the
    floor, as Angrist and Pischke (2009, sec. 8.2.3) take the larger of the conventional and
    the cluster-robust standard error when the clusters are few.
    """
    if f is None:
        return None
    sd = bootstrap_sd(data, f, n_boot)
    if not sd:
        return f
    floor = f.uncertainty or {}
    sd = {k: max([x for x in (v, floor.get(k, np.nan)) if np.isfinite(x)], default=v)
          for k, v in sd.items()}
    return dataclasses.replace(f, uncertainty={**f.uncertainty, **sd})


def method(n_boot: int = N_BOOTSTRAP) -> str:
    """Return the report's ``uncertainty_method``."""
    return METHOD.format(n=n_boot)
