"""
Explain a misfit: refit every candidate mechanism and choose the one that removes it.

Detection has two routes.  ``locate`` finds a misfit that stands out of the noise in a time
window of many conditions; a misfit spread too thinly for that is found by likelihood: a
candidate whose refit lowers the BIC of the whole fit by ``MIN_DELTA_BIC`` or more (residuals
in noise units, counted as N/4 independent samples, so a mechanism's extra parameters must
pay for themselves).  Every candidate is refitted (same optimizer, same budget, same start as
the baseline refit).  A candidate is accepted when (1) its BIC gain reaches ``MIN_DELTA_BIC``
and (2) its refit brings the residual in the located window (``locate``'s, or else where its
own refit improved the fit, ``locate.footprint``) to within ``WINDOW_FACTOR`` times the noise
floor there.  The best accepted candidate is named only when it beats every other candidate
by ``MIN_MARGIN_BIC`` (a BIC difference of 10 is "very strong" evidence, Kass and Raftery
1995); otherwise, or when nothing is accepted, a detected misfit is ``unexplained`` and the
residual is described by sparse regression on model states: never a confident wrong name.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..mechanisms import LIBRARY, Mechanism
from . import locate as loc_mod
from .dataset import ConditionData
from .refit import DEFAULT_BUDGET, FitResult, fit

WINDOW_FACTOR = 1.5
MIN_DELTA_BIC = 10.0
MIN_MARGIN_BIC = 10.0


@dataclasses.dataclass
class Candidate:
    mechanism: Mechanism
    fit: FitResult
    window_rms: float
    window_floor: float
    delta_bic: float          # baseline BIC - candidate BIC (positive: better)
    accepted: bool
    location: loc_mod.Location | None = None   # the window it was judged on


@dataclasses.dataclass
class Diagnosis:
    verdict: str              # match | missing_physics | unexplained
    baseline: FitResult
    location: loc_mod.Location | None
    candidates: list
    chosen: Candidate | None
    data: list
    description: str = ''     # data-driven residual description when unexplained
    detected_by: str = ''     # 'locator' (z-map) or 'likelihood' (a candidate's BIC gain)


def rank(data, baseline, location, mechanisms, budget, progress=None) -> list[Candidate]:
    """Refit every candidate; judge each on ``location`` (or, if None, on its footprint)."""
    out = []
    b_bic = baseline.bic()
    for mech in mechanisms:
        f = fit(data, mech, start=baseline.params, budget=budget)
        d = b_bic - f.bic()
        where = location if location is not None else \
            loc_mod.footprint(data, baseline.prediction, f.prediction)
        if where is None:
            w, fl = np.nan, np.nan
        else:
            w, fl = loc_mod.window_rms(data, f.prediction, where)
        ok = where is not None and d >= MIN_DELTA_BIC and w <= WINDOW_FACTOR * fl
        out.append(Candidate(mech, f, w, fl, d, bool(ok), where))
        if progress:
            progress(mech.name)
    out.sort(key=lambda c: (not c.accepted, -c.delta_bic))
    return out


def choose(cands: list[Candidate]) -> Candidate | None:
    """Return the best accepted candidate if it beats all others by MIN_MARGIN_BIC, else None."""
    if not cands or not cands[0].accepted:
        return None
    best = cands[0]
    rivals = [c.delta_bic for c in cands[1:]]
    if rivals and best.delta_bic - max(rivals) < MIN_MARGIN_BIC:
        return None
    return best


def diagnose(data: list[ConditionData], mechanisms=None, budget=DEFAULT_BUDGET,
             progress=None) -> Diagnosis:
    mechanisms = list(LIBRARY.values()) if mechanisms is None else list(mechanisms)
    baseline = fit(data, None, budget=budget)
    if progress:
        progress('baseline')
    location = loc_mod.locate(data, baseline.prediction)
    how = 'locator' if location is not None else 'likelihood'
    cands = rank(data, baseline, location, mechanisms, budget, progress)
    chosen = choose(cands)
    if chosen is not None:
        return Diagnosis('missing_physics', baseline, chosen.location, cands, chosen, data,
                         detected_by=how)
    if location is None:
        # nothing stands out of the noise; a candidate with a strong BIC gain still detects
        # a misfit, which then is unexplained (not accepted, or not unambiguous)
        strong = [c for c in cands if c.delta_bic >= MIN_DELTA_BIC and c.location is not None]
        if not strong:
            return Diagnosis('match', baseline, None, cands, None, data)
        location = max(strong, key=lambda c: c.delta_bic).location
    desc = sparse_description(data, baseline, location)
    return Diagnosis('unexplained', baseline, location, cands, None, data, desc, how)


STATE_TERMS = ('closer_fibre_velocity_m_s', 'opener_fibre_velocity_m_s', 'closer_fibre_length_m',
               'opener_fibre_length_m', 'lower_bar_velocity_m_s', 'lower_bar_position_m',
               'closer_active_force_n', 'opener_active_force_n')


def sparse_description(data, baseline: FitResult, location) -> str:
    """Sequentially thresholded least squares of the residual on model states (SINDy-style)."""
    rows, y = [], []
    for cd, pr in zip(data, baseline.prediction):
        tr = pr['trial']
        m = (cd.t_s >= location.t_start_s) & (cd.t_s <= location.t_end_s)
        if not m.any():
            continue
        t = cd.t_s[m]
        feats = [np.interp(t, tr.t, tr[name]) for name in STATE_TERMS]
        feats.append(t)                              # time since release
        feats.append(np.maximum(t, 0.0) ** 2)
        rows.append(np.array(feats).T)
        y.append((cd.mean(location.signal) - pr[location.signal])[m])
    if not rows:
        return 'no samples in the located window'
    X = np.vstack(rows)
    y = np.concatenate(y)
    names = list(STATE_TERMS) + ['time_since_release_s', 'time_since_release_s^2']
    scale = X.std(axis=0)
    scale[scale == 0] = 1.0
    Xs = (X - X.mean(axis=0)) / scale
    yc = y - y.mean()
    coef = np.linalg.lstsq(Xs, yc, rcond=None)[0]
    for _ in range(10):
        thr = 0.15 * np.max(np.abs(coef))
        keep = np.abs(coef) >= thr
        coef = np.zeros_like(coef)
        if keep.any():
            coef[keep] = np.linalg.lstsq(Xs[:, keep], yc, rcond=None)[0]
    pred = Xs @ coef
    r2 = 1.0 - np.sum((yc - pred) ** 2) / max(np.sum(yc ** 2), 1e-300)
    order = np.argsort(-np.abs(coef))
    terms = [f'{coef[i]:+.3g} x std({names[i]})' for i in order if coef[i] != 0][:3]
    unit = {'force_n': 'N', 'position_m': 'm', 'velocity_m_s': 'm/s'}[location.signal]
    return (f'residual {loc_mod.SIGNAL_WORDS[location.signal]} [{unit}] ~ '
            + ' '.join(terms) + f' (R^2 = {r2:.2f}, {len(y)} samples in the window)')
