"""
Explain a misfit: forward selection of candidate mechanisms, then backward elimination.

1. *Baseline*: the model refitted with its subject and calibration parameters (``refit``).
2. *Detection*: ``locate`` finds a misfit that stands out of the noise (pooled over conditions,
   or local to a few); a misfit spread too thinly for that is found by likelihood, a candidate
   whose refit lowers the BIC by ``MIN_DELTA_BIC`` or more.
3. *Forward selection*, round by round on the current model (the baseline, then the baseline
   plus what was accepted): every remaining candidate is *screened* by a short joint fit
   (``SCREEN_BUDGET`` steps, everything free) from the current optimum, on its Jacobian
   (Broyden-updated, never recomputed), from the mechanism's null values (so a screened
   candidate never ends worse than the model it extends) and a grid of magnitudes; the best
   ``TOP_K`` (in the first round, and in later ones while the current model leaves a located
   misfit: ``top_k_round``), and every one with a positive screened gain, are refitted in full
   from there, to convergence. A refitted candidate is *accepted* when (a) its BIC gain reaches
   ``MIN_DELTA_BIC``, (b) the residual where its refit improved the fit (``locate.footprint``)
   comes within ``WINDOW_FACTOR`` of the noise floor there, and (c) it predicts held-out
   conditions better than the current model (leave-one-condition-out, linearized: ``cv_gain`` >
   ``MIN_CV_GAIN``), and (d) none of its sizes sits at its upper fitting bound
   (``at_upper_bound``). Where (b) fails but the refit removes most of the misfit in its window
   (another effect may act there too), it is accepted *provisionally*: confirmed only if the
   final model brings that window to the noise, else nothing is named. The best accepted
   candidate joins the model only if it beats every rival by ``MIN_MARGIN_BIC`` (a BIC
   difference of 10 is "very strong" evidence, Kass and Raftery 1995); otherwise its look-
   alikes are listed and selection stops.  Rivals stretched to a bound do not stop it: the
   best then joins provisionally (``choose``).  A provisional acceptance is confirmed only if the
   final model also leaves no located misfit anywhere (``confirmed``), and nothing is named
   at all while the final model leaves one (``polished_final``).
4. *Backward elimination*: with two or more accepted, each is dropped in turn and the rest
   refitted; one whose removal costs less than ``MIN_DELTA_BIC`` goes.

A misfit left when nothing more is accepted is ``unexplained`` (with a data-driven
description of its residual): never a confident wrong name.  Candidates of kind
``calibration`` are not candidates here: their parameters are in the baseline already.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from ..blas_threads import one_blas_thread
from ..mechanisms import LIBRARY, Mechanism
from . import instrument
from . import locate as loc_mod
from . import uncertainty
from .dataset import ConditionData
from .refit import (DEFAULT_BUDGET, FIT_SIGNALS, FitResult, Problem, at_upper_bound,
                    condition_free, fit, fit_many, fit_mask, noise_scale, residual_vector,
                    start_vector)

WINDOW_FACTOR = 1.5
MIN_DELTA_BIC = 10.0
MIN_MARGIN_BIC = 10.0
MIN_CV_GAIN = 0.0
CORRELATION = 4            # residuals per independent sample (as FitResult.bic)
TOP_K = 4                  # refitted in full whatever their screened gain (``top_k_round``)
MIN_SCREENED_GAIN = 0.0    # ... and every candidate whose screened BIC gain is above this
MAX_EFFECTS = 3
SCREEN_BUDGET = 8          # optimizer steps per screening start
SCREEN_MAGNITUDES = (0.1, 0.5, 0.9)
REGISTRY_MAGNITUDES = (0.5,)   # ... and from the registry's subject (``screen``)
LOCO_DAMPING = 0.01        # Marquardt damping of the leave-one-condition-out steps
PROVISIONAL_SHARE = 0.5    # window RMS after / before for a provisional acceptance
CALIBRATION_TRIALS = 'calibration trials'   # ``Diagnosis.detected_by``: located in them


class Verdict(enum.StrEnum):
    """What the finder concludes about the model against the recordings (the report's word)."""

    MATCH = 'match'                        # no misfit beyond the noise
    MISSING_PHYSICS = 'missing_physics'    # a misfit, explained by the accepted mechanisms
    UNEXPLAINED = 'unexplained'            # a misfit no candidate removes unambiguously


@dataclasses.dataclass
class Candidate:
    """One candidate mechanism judged in one round of the selection."""

    mechanism: Mechanism
    fit: FitResult | None
    window_rms: float
    window_floor: float
    delta_bic: float          # current model's BIC - candidate's BIC (positive: better)
    accepted: bool
    location: loc_mod.Location | None = None   # the window it was judged on
    cv_gain: float = float('nan')               # held-out chi-square gain / CORRELATION
    screened_delta_bic: float = float('nan')
    round: int = 1
    refitted: bool = True
    provisional: bool = False   # accepted before its window came to the noise (see judge)
    at_bound: list = dataclasses.field(default_factory=list)   # sizes at their upper bound
    screen_start: str = ''      # the screening start the refit began from (``Screen.start``)


@dataclasses.dataclass
class Diagnosis:
    """What the finder concluded, with everything the report shows."""

    verdict: Verdict
    baseline: FitResult
    location: loc_mod.Location | None
    candidates: list          # the first round's candidates, best first
    chosen: Candidate | None  # the first accepted (the report's ``mechanism``)
    data: list
    description: str = ''     # data-driven residual description when unexplained
    detected_by: str = ''     # 'locator' (z-map) or 'likelihood' (a candidate's BIC gain)
    accepted: list = dataclasses.field(default_factory=list)   # Candidates, in order
    final: FitResult | None = None     # the model with everything accepted
    rounds: list = dataclasses.field(default_factory=list)     # candidates per round
    remaining: loc_mod.Location | None = None   # misfit left after the final model
    look_alikes: list = dataclasses.field(default_factory=list)
    removed: list = dataclasses.field(default_factory=list)    # dropped by elimination
    calibration: FitResult | None = None   # the device fitted to calibration trials
    calibration_stage: object = None       # ``instrument.CalibrationStage`` (None: no trials)
    partial: list = dataclasses.field(default_factory=list)   # accepted, not named: a misfit
    # was left located beside them (``polished_final``)


@dataclasses.dataclass
class Screen:
    """A candidate's screening: its gain, and the short fit the full refit starts from."""

    mechanism: Mechanism
    delta_bic: float
    fit: FitResult     # the screening's short fit (its Jacobian starts the refit)
    start: str = ''    # the start it came from: 'null', 'current@MAG' or 'registry@MAG'

    @property
    def start_unit(self) -> np.ndarray:
        """Return where the full refit starts, in [0, 1] coordinates."""
        return self.fit.unit_x

    @property
    def values(self) -> dict:
        """Return the mechanism values the screening reached."""
        return self.fit.values


def candidates_of(mechanisms) -> list[Mechanism]:
    """Return the candidates: mechanisms not of kind calibration (those are in the baseline)."""
    return [m for m in mechanisms if getattr(m, 'kind', 'physiology') != 'calibration']


def base_free(current: FitResult):
    """Return the subject, calibration (and condition) parameters ``current`` frees."""
    return tuple(f for f in current.free if f.role in ('subject', 'calibration', 'condition'))


def screen(data, current: FitResult, mech: Mechanism) -> Screen:
    """
    Screen ``mech``: a short joint fit with everything the current model fits, from its optimum.

    The optimizer (``optimize.least_squares_lm``) starts from the current model's Jacobian
    (only the candidate's columns are new) and never recomputes it, so a screening costs about
    a dozen model runs a start; the starts run in lockstep (``refit.fit_many``: each step of
    all of them one batch of the kernel, each start's fit bitwise as alone).  The starts: the
    mechanism's null values (the current optimum itself, so a screened candidate never ends
    worse than the model it extends), and its
    physiological range at low, middle and high magnitude (``SCREEN_MAGNITUDES``), where a
    parameter idle at the null (a time constant of a zero force) acts.  A grid, because a
    size's chi-square is not one valley: a hidden short-range stiffness of 98 was reached from
    20 (magnitude 0.1) and from 98, but from 50 or 70 the baseline parameters' fit slid to a
    stiffness near 0.

    And from the registry's subject (the centre of the subject's priors, the calibration
    trials' device) at ``REGISTRY_MAGNITUDES``: a large missing effect bends the current
    model's subject parameters to absorb it, and from there its mechanism may not be reached
    at all.  A hidden short-range stiffness of 98 left a baseline at chi2 31 992: from the
    baseline's subject the screening's starts ended at 33 900 or worse, from the registry's
    at mid-range at 540 (and whether the baseline's subject was close enough to reach it
    depended on floating-point noise in where the baseline's budget ran out).
    """
    mechs = current.mechanisms + [mech]
    base = base_free(current)
    starts = []
    null = mech.null_values(current.params)
    if null is not None:
        starts.append(('null', current.params, {**current.values, **null}))
    registry = start_vector(data)
    for label, params, mags in (('current', current.params, SCREEN_MAGNITUDES),
                                ('registry', registry, REGISTRY_MAGNITUDES)):
        for mag in mags:
            prob = Problem(data, mechs, params, base)
            _, vals = prob.unpack(prob.start_unit(current.values, magnitude=mag))
            starts.append((f'{label}@{mag:g}', params, {**current.values, **vals}))
    # the starts run in lockstep, each step of all of them one batch of the kernel
    fits = fit_many(data, mechs, [(params, values) for _, params, values in starts],
                    budget=SCREEN_BUDGET, free=base, reuse=current, final_jacobian=False,
                    max_refresh=0)
    best, best_label = None, ''
    for (label, _, _), f in zip(starts, fits):
        if best is None or f.chi2 + f.prior_chi2 < best.chi2 + best.prior_chi2:
            best, best_label = f, label
    return Screen(mech, float(current.bic() - best.bic()), best, best_label)


def loco_chi2(f: FitResult) -> float:
    """
    Leave-one-condition-out chi-square of a fit, linearized about its optimum.

    For each condition c: the Gauss-Newton step of the fit to all other conditions (their
    Jacobian rows and residuals), and the residual it predicts for c.  nan without a Jacobian.
    """
    if f.jac is None or f.blocks is None:
        return float('nan')
    r_data = np.concatenate(f.blocks)
    n_data = r_data.size
    if f.jac.shape[0] < n_data:
        return float('nan')
    prior = f.prior_r if f.prior_r is not None else np.zeros(0)
    if f.jac.shape[0] != n_data + prior.size:
        return float('nan')
    r = np.concatenate([r_data, prior])
    jac = f.jac
    h = jac.T @ jac
    g = jac.T @ r
    # a parameter only the left-out condition constrains would move without limit: a
    # Marquardt damping of the held-out step and the [0, 1] box of the coordinates keep it
    # within what the data can say
    ridge = np.diag(LOCO_DAMPING * np.diag(h) + 1e-12 * np.trace(h) / h.shape[0])
    total, i0 = 0.0, 0
    for b in f.blocks:
        rows = slice(i0, i0 + b.size)
        i0 += b.size
        jc = jac[rows]
        h_c = h - jc.T @ jc + ridge
        g_c = g - jc.T @ r[rows]
        step = _bounded(f.unit_x, -np.linalg.solve(h_c, g_c))
        pred = r[rows] + jc @ step
        total += float(pred @ pred)
    return total


def _bounded(u, step):
    """Cut a Gauss-Newton step back onto the [0, 1] box of the fit's coordinates."""
    return np.clip(u + step, 0.0, 1.0) - u


def judge(data, current: FitResult, cand_fit: FitResult, mech, round_, cv_current,
          screened) -> Candidate:
    """Judge a refitted candidate: BIC gain, footprint window, held-out gain, acceptance."""
    d = current.bic() - cand_fit.bic()
    where = loc_mod.footprint(data, current.prediction, cand_fit.prediction)
    if where is None:
        w, fl = np.nan, np.nan
    else:
        w, fl = loc_mod.window_rms(data, cand_fit.prediction, where)
    cv = (cv_current - loco_chi2(cand_fit)) / CORRELATION
    evidence = (where is not None and d >= MIN_DELTA_BIC and np.isfinite(cv)
                and cv > MIN_CV_GAIN)
    stretched = at_upper_bound(cand_fit, mech)
    ok = evidence and w <= WINDOW_FACTOR * fl and not stretched
    c = Candidate(mech, cand_fit, w, fl, d, bool(ok), where, float(cv), screened, round_,
                  at_bound=stretched)
    if evidence and not ok and not stretched:
        # another effect may act in the same window: accepted provisionally if it removes
        # most of the misfit there, and confirmed only if the final model brings the window
        # to the noise (``diagnose``)
        w0, _ = loc_mod.window_rms(data, current.prediction, where)
        c.provisional = bool(w <= PROVISIONAL_SHARE * w0)
        c.accepted = c.provisional
    return c


def polish(data, current: FitResult, budget) -> FitResult:
    """
    Refit the current model from its own optimum with the same budget (kept if better).

    A candidate's full refit also goes on optimizing the current model's parameters; without
    this, what a budget-stopped fit still had to gain would be credited to the candidate.
    """
    f = fit(data, current.mechanisms, start=current.params, budget=budget,
            free=base_free(current), values=current.values, reuse=current)
    return f if f.bic() < current.bic() and f.jac is not None else current


def refit_candidate(data, current: FitResult, s: Screen, budget) -> FitResult:
    """
    Refit a screened candidate in full, from its screening's optimum and Jacobian.

    The screening's two starts (the null values and mid-range) already chose the basin; the
    refit runs the optimizer to convergence or ``budget`` steps from there.  It never ends
    worse than its start, and the screening never ends worse than the current model, so a
    refitted candidate nests the model it extends.
    """
    return fit(data, current.mechanisms + [s.mechanism], start=current.params, budget=budget,
               free=base_free(current), start_unit=s.start_unit,
               reuse=s.fit)


def top_k_round(data, current: FitResult, round_: int) -> bool:
    """
    Tell whether the round refits its best ``TOP_K`` screened candidates whatever their gain.

    In the first round always: the baseline may misfit badly, its linearization with it, and
    four candidates that screened at -4.6 to -3.3 ended at +15.6 to +28.8 once refitted
    (power benchmark, 2026-12-21; one of them the set's name).  In a later round only while
    the current model still leaves a located misfit (``locate``): there the same net caught
    nothing in 72 refits of 36 sets (the best ended at +4.5, below ``MIN_DELTA_BIC``), at a
    third of the round's time; candidates that screen positive are refitted in every round.
    """
    return round_ == 1 or loc_mod.locate(data, current.prediction) is not None


def select_round(data, current: FitResult, remaining, budget, round_, progress=None):
    """Screen every remaining candidate, refit the promising ones in full; best first."""
    screens = []
    for m in remaining:
        screens.append(screen(data, current, m))
        if progress:
            progress(m.name)
    screens.sort(key=lambda s: -s.delta_bic)
    cv_current = loco_chi2(current)
    top_k = TOP_K if top_k_round(data, current, round_) else 0
    out = []
    for k, s in enumerate(screens):
        # the screening ranks, it does not judge: a large effect's linearization can
        # understate its gain several-fold, so every candidate with any screened gain is
        # refitted in full before names and margins are decided
        if k < top_k or s.delta_bic > MIN_SCREENED_GAIN:
            f = refit_candidate(data, current, s, budget)
            out.append(judge(data, current, f, s.mechanism, round_, cv_current, s.delta_bic))
        else:
            out.append(Candidate(s.mechanism, None, np.nan, np.nan, s.delta_bic, False, None,
                                 float('nan'), s.delta_bic, round_, refitted=False))
        out[-1].screen_start = s.start
    out.sort(key=lambda c: (not c.accepted, -c.delta_bic))
    return out


def choose(cands: list[Candidate]) -> Candidate | None:
    """
    Return the best accepted candidate if it beats all others by MIN_MARGIN_BIC, else None.

    Rivals stretched to an upper bound (``at_upper_bound``) are the exception: they are never
    named, and they gain by mimicking what else is missing, so they do not stop the search.
    The best accepted candidate then joins the model *provisionally*: the final model must
    bring its window to the noise and leave no located misfit (``confirmed``), or nothing is
    named.  An independent implementation (five variants at once, ``bench/finder_power.py``
    family g) with a hidden reflex: in round 2 the reflex gained 171.8 with its window at
    1.43 x the floor, an activation dynamics stretched to its deactivation bound 237.6, and
    the search stopped with the misfit of the missing tendon law unexplained.
    """
    if not cands or not cands[0].accepted:
        return None
    best = cands[0]
    close = [c for c in cands[1:] if best.delta_bic - c.delta_bic < MIN_MARGIN_BIC]
    if not close:
        return best
    if all(c.at_bound for c in close) and not best.at_bound:
        best.provisional = True
        return best
    return None


def look_alikes(cands: list[Candidate]) -> list[str]:
    """Names of the candidates within MIN_MARGIN_BIC of the best accepted one."""
    acc = [c for c in cands if c.accepted]
    if not acc:
        return []
    top = acc[0].delta_bic
    return [c.mechanism.name for c in cands
            if c.delta_bic >= MIN_DELTA_BIC and top - c.delta_bic < MIN_MARGIN_BIC]


def confirmed(data, final: FitResult, c: Candidate) -> bool:
    """
    Tell whether the final model confirms a provisional candidate.

    It must bring the candidate's window to the noise, and leave no misfit that stands out
    of the noise anywhere else (``locate`` finds none).  A provisional acceptance assumes
    another effect acts in its window; a final model that still leaves a located misfit has
    not found it, and the provisional one may be a look-alike of what is missing: an opener
    stretch reflex (a plug-in, not in the library) was named a short-range stiffness, its
    window at 0.86 x the floor, while the final model left chi2 / N = 30 and a located
    misfit (``bench/finder_power.py``, family f, set 6006).  Every correctly named set of
    the benchmark's families a, b and d left none (chi2 / N 0.43-0.69).
    """
    w, fl = loc_mod.window_rms(data, final.prediction, c.location)
    c.window_rms, c.window_floor = w, fl
    return bool(w <= WINDOW_FACTOR * fl) and loc_mod.locate(data, final.prediction) is None


def eliminate(data, current: FitResult, accepted: list, budget) -> tuple:
    """Backward elimination: drop an accepted mechanism whose removal costs < MIN_DELTA_BIC."""
    removed = []
    changed = True
    while changed and len(accepted) >= 2:
        changed = False
        for c in list(accepted):
            rest = [m for m in current.mechanisms if m is not c.mechanism]
            keep = {k: v for k, v in current.values.items()
                    if k not in {q.name for q in c.mechanism.parameters}}
            f = fit(data, rest, start=current.params, budget=budget, free=base_free(current),
                    values=keep, reuse=current)
            if f.bic() - current.bic() < MIN_DELTA_BIC:
                accepted.remove(c)
                removed.append(c.mechanism.name)
                current = f
                changed = True
                break
    return current, accepted, removed


def calibrate_first(data, budget, candidates=()):
    """
    Split off calibration trials, fit the device to them, centre the subject's priors there.

    Returns (subject conditions, ``instrument.CalibrationStage`` or None).  The subject
    conditions get the calibrated constants with their SDs (``ConditionData.
    calibration_prior``), and a sensor effect's among ``candidates`` that the calibration
    trials call for (``instrument.stage``): the subject's fit starts from them and is held to
    them by priors of that width.
    """
    cal = [cd for cd in data if cd.fixture is not None]
    subject = [cd for cd in data if cd.fixture is None]
    if not subject:
        raise ValueError('the recordings hold calibration trials only: no subject to diagnose')
    if not cal:
        return subject, None
    st = instrument.stage(cal, candidates, budget, MIN_DELTA_BIC, WINDOW_FACTOR, MIN_MARGIN_BIC)
    prior = st.prior()
    return [dataclasses.replace(cd, calibration_prior=prior) for cd in subject], st


def instrument_candidate(st, fit_: FitResult) -> Candidate:
    """Return the sensor effect the calibration trials called for, accepted (round 0)."""
    c = st.chosen
    return Candidate(c.mechanism, fit_, c.window_rms, c.window_floor, c.delta_bic, True,
                     st.location, round=0, screen_start=CALIBRATION_TRIALS)


def diagnose(data: list[ConditionData], mechanisms=None, budget=DEFAULT_BUDGET,
             progress=None, max_effects: int = MAX_EFFECTS) -> Diagnosis:
    """
    Locate, explain and model the mismatch between the model and ``data``.

    BLAS runs on one thread meanwhile (``blas_threads``): the answer must not depend on the
    core count, and a multi-threaded product rounds otherwise.
    """
    with one_blas_thread():
        return _diagnose(data, mechanisms, budget, progress, max_effects)


def _diagnose(data, mechanisms, budget, progress, max_effects) -> Diagnosis:
    """Calibration, selection, the final offsets' refit and the intervals (``diagnose``)."""
    mechanisms = list(LIBRARY.values()) if mechanisms is None else list(mechanisms)
    pool = candidates_of(mechanisms)
    data, st = calibrate_first(data, budget, pool)
    if progress and st is not None:
        progress('calibration')
    d = _select(data, [m for m in pool if st is None or m is not st.mechanism], budget,
                progress, max_effects, st)
    d.calibration = None if st is None else st.fit
    d.calibration_stage = st
    if st is not None and st.unexplained:
        d = calibration_unexplained(d, st)
    if d.accepted:
        d.final = with_cocontraction(data, d.final, budget)
    # the reported intervals: trials and subjects are the independent units, not samples
    for c in d.accepted:
        c.fit = uncertainty.with_bootstrap(data, c.fit)
    d.final = uncertainty.with_bootstrap(data, d.final)
    d.baseline = uncertainty.with_bootstrap(data, d.baseline)
    return d


def with_cocontraction(data, f: FitResult, budget) -> FitResult:
    """
    Refit the final model with each condition's cocontraction offset (``refit.condition_free``).

    The sizes it reports are this fit's.  A condition's mean over its few repeats has its own
    cocontraction, which one fitted Fopeners cannot follow, so a mechanism's size bends to
    mimic it (a short-range stiffness of 98.25 refitted to 92.0 from the truth, noise-free).
    The selection does not free the offsets: a scalar a condition also mimics any effect
    whose size differs between conditions, and took up a hidden activation dynamics (its BIC
    gain 65 -> 10).  Kept only if better than ``f`` (it nests it, offsets at 0).
    """
    extra = condition_free(data)
    if not extra or f is None or any(g.role == 'condition' for g in f.free):
        return f
    g = fit(data, f.mechanisms, start=f.params, budget=budget, free=base_free(f) + extra,
            values=f.values)
    return g if g.chi2 + g.prior_chi2 < f.chi2 + f.prior_chi2 and g.jac is not None else f


def calibration_unexplained(d: Diagnosis, st) -> Diagnosis:
    """
    Return ``d`` unexplained: its calibration trials leave a misfit no sensor effect removes.

    Whatever the subject's selection found may stand for the instrument's error (it bends
    every subject parameter), so its names become look-alikes.
    """
    where = st.location
    names = [c.mechanism.name for c in d.accepted] + st.look_alikes()
    desc = ('The device and its sensors, fitted to the calibration trials alone (no subject), '
            'leave it: the instrument does something their model lacks.  Calibrate it, or '
            'give the sensor effect you suspect as a plug-in whose sensor hook acts on '
            'calibration trials')
    return dataclasses.replace(d, verdict=Verdict.UNEXPLAINED, location=where, chosen=None,
                               accepted=[], final=d.baseline, remaining=where,
                               description=desc, detected_by=CALIBRATION_TRIALS,
                               look_alikes=d.look_alikes + [n for n in names
                                                            if n not in d.look_alikes])


def located_in_calibration(d: Diagnosis) -> bool:
    """Tell whether the diagnosis's misfit was located in its calibration trials."""
    st = d.calibration_stage
    return d.detected_by == CALIBRATION_TRIALS and st is not None and st.misfit is not None


def calibration_view(d: Diagnosis) -> Diagnosis:
    """
    Return the diagnosis as its calibration trials show it (for the figures and the report).

    Their data, the device alone's fit as the baseline, the fit with the accepted sensor
    effect (if any) after it.
    """
    st = d.calibration_stage
    named = st.chosen is not None
    return dataclasses.replace(d, data=st.data, baseline=st.device, location=st.misfit,
                               candidates=[], accepted=d.accepted[:1] if named else [],
                               chosen=d.accepted[0] if named else None,
                               final=st.fit if named else None, detected_by='locator')


def polished_final(data, current: FitResult, budget) -> tuple:
    """
    Return (the final model polished, the misfit it still leaves located or None).

    Nothing is named while the final model leaves a misfit that ``locate`` finds: what its
    mechanisms explain is then partial, and one of them may be a look-alike of what is
    missing.  The rule that confirms provisional acceptances (``confirmed``) applies to every
    acceptance: under another compile of the SIMD kernel (rounding at 1e-10), the stretch
    reflex outside the library of ``test_finder_confirm`` (family f, set 6006) was named a
    short-range stiffness, accepted outright with its window at 1.46 x the floor, while the
    final model left chi2 / N = 30 and a misfit located at 1.3-2.5 ms.  None of the 26 sets
    named in the power runs of 2026-12-22 (families a-g) left a located misfit (chi2 / N
    0.43-0.76).  The model is polished first (another budget from its optimum): a fit stopped
    by its budget may leave what the converged one removes.
    """
    polished = polish(data, current, budget)
    return polished, loc_mod.locate(data, polished.prediction)


def _select(data, pool, budget, progress, max_effects, st=None) -> Diagnosis:
    """
    Baseline, detection, forward selection and elimination on the subject's conditions.

    A sensor effect the calibration trials called for (``st.mechanism``) is in every model,
    the baseline's included, from the values those trials gave; it is accepted first (round
    0) and never eliminated: the subject's recordings cannot see it apart from the subject.
    """
    sensing = [] if st is None or st.mechanism is None else [st.mechanism]
    baseline = fit(data, sensing or None, budget=budget,
                   values=st.fit.values if sensing else None)
    if progress:
        progress('baseline')
    location = loc_mod.locate(data, baseline.prediction)
    how = (CALIBRATION_TRIALS if sensing else 'locator' if location is not None
           else 'likelihood')
    current, rounds, alikes, partial = baseline, [], [], []
    accepted = [instrument_candidate(st, baseline)] if sensing else []
    while len(accepted) < max_effects:
        remaining = [m for m in pool if m not in current.mechanisms]
        if not remaining:
            break
        current = polish(data, current, budget)
        if not rounds:
            baseline = current
        cands = select_round(data, current, remaining, budget, len(rounds) + 1, progress)
        rounds.append(cands)
        best = choose(cands)
        if best is None:
            alikes = look_alikes(cands)
            break
        accepted.append(best)
        current = best.fit
    if sensing:
        accepted[0].fit = baseline
    current, selected, removed = eliminate(data, current, accepted[len(sensing):], budget)
    accepted = accepted[:len(sensing)] + selected
    unconfirmed = [c for c in accepted if c.provisional and not confirmed(data, current, c)]
    if unconfirmed:
        # the final model polished (another budget from its optimum, on its Jacobian) before
        # its windows are judged: a fit stopped by its budget leaves a window above the noise
        # that the converged one brings down (a hinge damping: 1.8 -> 1.2 x the floor)
        current = polish(data, current, budget)
        unconfirmed = [c for c in accepted if c.provisional and not confirmed(data, current, c)]
    if unconfirmed:
        # the final model leaves a provisionally accepted mechanism's window above the noise:
        # what it explains is partial, so nothing is named with confidence
        alikes = alikes or [c.mechanism.name for c in accepted[len(sensing):]]
        accepted, current = accepted[:len(sensing)], baseline
    first = rounds[0] if rounds else []
    remaining_loc = loc_mod.locate(data, current.prediction)
    if remaining_loc is not None and len(accepted) > len(sensing):
        current, remaining_loc = polished_final(data, current, budget)
        if remaining_loc is not None:
            # the final model leaves a misfit located beyond the noise: what the accepted
            # mechanisms explain is partial, and one may be a look-alike of what is missing,
            # so nothing is named with confidence (``polished_final``)
            partial = [c.mechanism.name for c in accepted[len(sensing):]]
            alikes = alikes + [n for n in partial if n not in alikes]
            accepted, current = accepted[:len(sensing)], baseline
            remaining_loc = loc_mod.locate(data, baseline.prediction) if sensing else None
    if accepted and remaining_loc is not None:
        # only the calibration trials' sensor effect is named; the subject's misfit is not
        desc = sparse_description(data, baseline, remaining_loc)
        return Diagnosis(Verdict.UNEXPLAINED, baseline, remaining_loc, first, None, data, desc,
                         'locator', accepted=accepted, final=current, rounds=rounds,
                         remaining=remaining_loc, look_alikes=alikes, removed=removed,
                         partial=partial)
    if accepted:
        return Diagnosis(Verdict.MISSING_PHYSICS, baseline, accepted[0].location, first,
                         accepted[0], data, detected_by=how, accepted=accepted, final=current,
                         rounds=rounds, remaining=remaining_loc, look_alikes=alikes,
                         removed=removed)
    if location is None:
        # nothing stands out of the noise; a candidate with a strong BIC gain still detects
        # a misfit, which then is unexplained (not accepted, or not unambiguous)
        strong = [c for c in first if c.delta_bic >= MIN_DELTA_BIC and c.location is not None]
        if not strong:
            return Diagnosis(Verdict.MATCH, baseline, None, first, None, data, final=baseline,
                             rounds=rounds)
        location = max(strong, key=lambda c: c.delta_bic).location
    desc = sparse_description(data, baseline, location)
    return Diagnosis(Verdict.UNEXPLAINED, baseline, location, first, None, data, desc, how,
                     final=baseline, rounds=rounds, remaining=location, look_alikes=alikes,
                     partial=partial)


def discrepancy(data, f: FitResult) -> dict:
    """RMS of the final residual per signal, in noise units (what no model term explains)."""
    out = {}
    for s in FIT_SIGNALS:
        z = np.concatenate([((cd.mean(s) - pr.signal(s)) / noise_scale(cd, s))[fit_mask(cd)]
                            for cd, pr in zip(data, f.prediction)])
        out[s] = float(np.sqrt(np.mean(z ** 2)))
    return out


STATE_TERMS = ('closer_fibre_velocity_m_s', 'opener_fibre_velocity_m_s', 'closer_fibre_length_m',
               'opener_fibre_length_m', 'lower_bar_velocity_m_s', 'lower_bar_position_m',
               'closer_active_force_n', 'opener_active_force_n')


def sparse_description(data, baseline: FitResult, location) -> str:
    """Sequentially thresholded least squares of the residual on model states (SINDy-style)."""
    rows, y = [], []
    for cd, pr in zip(data, baseline.prediction):
        if location.local and cd.condition.label not in location.conditions:
            continue
        tr = pr.trial
        m = (cd.t_s >= location.t_start_s) & (cd.t_s <= location.t_end_s)
        if not m.any():
            continue
        t = cd.t_s[m]
        feats = [np.interp(t, tr.t, tr[name]) for name in STATE_TERMS]
        feats.append(t)                              # time since release
        feats.append(np.maximum(t, 0.0) ** 2)
        rows.append(np.array(feats).T)
        y.append((cd.mean(location.signal) - pr.signal(location.signal))[m])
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


__all__ = ['Candidate', 'Diagnosis', 'choose', 'diagnose', 'residual_vector']
