"""
Refits of the model to a recording set: the baseline, and the baseline plus mechanisms.

Residuals are the condition means of the recordings minus the model, each in units of the
condition's noise floor (standard error of the mean over trials, estimated from the
trial-to-trial spread), for the force and position signals, every 0.5 ms from the release to
just after the impact (before the release the force is the subject's, an input: see
``predict``).

The baseline is broader than the paper's seven tuned parameters (``BASELINE``):

* ``subject``: the seven tuned parameters within the paper's bounds, plus the parameters the
  paper took from measurements it did not give (tendon rest lengths, tooth-suspension
  stiffness), each with a Gaussian prior around the registry's value;
* ``calibration``: the device and sensor constants a lab characterises before the subject
  bites (Foffset, the magnet's decay, the vibration, the end stop, the lower bar's and the
  mandible's effective masses, the strain gauge's bandwidth, gain and offset, the position
  sensor's delay).  A recording set that declares them (``ConditionData.calibration``, from
  the rig's metadata or from calibration trials) fixes them; otherwise they are nuisance
  parameters with priors.

Priors enter the least-squares problem as extra residuals ``(x - centre) / sd`` (in log10
units for scale parameters), so every fit is a maximum a posteriori fit and every candidate
nests the baseline.  Fits work in [0, 1] coordinates mapped linearly or logarithmically onto
the bounds.  Model evaluations that fail (a condition the model cannot hold, an integration
that does not converge) are counted in ``FitResult.n_failed`` and get residuals of 1e3.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from scipy.optimize import least_squares

from ..model.calibration_trial import simulate_calibration
from ..model.conditions import ConditionError
from ..model.parameters import INDEX, REGISTRY, defaults
from .dataset import ConditionData, velocity
from .optimize import DEFAULT_BUDGET, least_squares_lm, least_squares_lm_many
from ..mechanisms.hooks import DRAWS, DRAWS_SEED, apply_sensors, in_calibration, is_stochastic
from .predict import (PREDICT_N_SUB, Prediction, as_list, cocontraction_name, holds, predict,
                      predict_many, release_name, sensor_view)

FIT_SIGNALS = ('force_n', 'position_m')
DECIMATE = 5                # every 5th sample (0.5 ms at 10 kHz)
SE_FLOOR = {'force_n': 0.05, 'position_m': 0.5e-6, 'velocity_m_s': 0.002}
FIT_FROM_S = 0.0            # residuals from the release on
# Internal Radau steps per sample: the prediction's (``predict.PREDICT_N_SUB``); the coarse start
# (``staged_start``), which only has to land in the right basin, takes one.
FIT_N_SUB = PREDICT_N_SUB
COARSE_N_SUB = 1
FAILED_RESIDUAL = 1e3
DIFF_STEP = 1e-3            # forward-difference step in [0, 1] coordinates (scipy's rel. step)


@dataclasses.dataclass(frozen=True)
class FreeParameter:
    """One parameter a refit frees: bounds, mapping, prior (SI units, as the registry)."""

    name: str
    role: str                       # 'subject' | 'calibration' | a mechanism's name
    lower: float
    upper: float
    log: bool = False               # fitted in log10 (scale parameters spanning decades)
    prior_sd: float | None = None   # in the fitted units (log10 if ``log``); None: flat
    start: float | None = None      # where a fit starts (None: the registry's value)

    def to_unit(self, x: float) -> float:
        """Return the [0, 1] coordinate of the value ``x``."""
        if self.log:
            return (math.log10(x) - math.log10(self.lower)) / (
                math.log10(self.upper) - math.log10(self.lower))
        return (x - self.lower) / (self.upper - self.lower)

    def from_unit(self, u: float) -> float:
        """Return the value at the [0, 1] coordinate ``u``."""
        if self.log:
            lo, hi = math.log10(self.lower), math.log10(self.upper)
            return 10.0 ** (lo + u * (hi - lo))
        return self.lower + u * (self.upper - self.lower)

    def prior_residual(self, x: float, centre: float) -> float | None:
        """(x - centre) / sd in the fitted units, or None without a prior."""
        if self.prior_sd is None:
            return None
        if self.log:
            return (math.log10(x) - math.log10(max(centre, self.lower))) / self.prior_sd
        return (x - centre) / self.prior_sd


def _reg(name, role, *, log=False, prior_sd=None, rel_bounds=None, prior_rel=None,
         start=None):
    p = REGISTRY[name]
    lo, hi = p.lower, p.upper
    if rel_bounds is not None:      # a paper-fixed value freed around itself
        lo, hi = p.value * (1.0 - rel_bounds), p.value * (1.0 + rel_bounds)
    if prior_rel is not None:       # a relative SD: log10(1 + rel) in log units
        prior_sd = math.log10(1.0 + prior_rel) if log else prior_rel * p.value
    return FreeParameter(name, role, lo, hi, log, prior_sd, start)


# the paper's seven tuned parameters (Table A4A), flat within the paper's bounds
PAPER_TUNED = ('passive_stiffness', 'passive_scale', 'tendon_strain_at_fmax', 'tendon_shape',
               'closer_type2_fraction', 'opener_type2_fraction', 'opener_force')
BASELINE_FREE = PAPER_TUNED       # kept for callers of the first finder

BASELINE = tuple(
    [_reg(n, 'subject') for n in PAPER_TUNED] + [
        # measured in the paper's sources (cadaver data), not tuned: a subject differs
        _reg('closer_tendon_rest_length', 'subject', log=True, prior_rel=0.25),
        _reg('opener_tendon_rest_length', 'subject', log=True, prior_rel=0.25),
        _reg('tooth_suspension_stiffness', 'subject', log=True, prior_rel=0.5),
        # the device and its sensors
        _reg('device_offset_force', 'calibration', prior_sd=2.0),
        _reg('device_magnet_time_constant', 'calibration', log=True, prior_sd=0.5),
        _reg('device_vibration_amplitude', 'calibration', prior_sd=0.05),
        _reg('device_vibration_frequency', 'calibration', log=True, prior_sd=0.2),
        _reg('device_vibration_time_constant', 'calibration', log=True, prior_sd=0.3),
        _reg('device_end_stiffness', 'calibration', log=True, prior_sd=0.5),
        _reg('device_end_damping', 'calibration', prior_sd=3.0),
        _reg('lower_bar_mass', 'calibration', rel_bounds=0.25, prior_rel=0.05),
        _reg('mandible_mass', 'calibration', rel_bounds=0.25, prior_rel=0.05),
        # started off zero: the exact discretization exp(-dt/tau) is flat at tau = 0
        _reg('strain_gauge_time_constant', 'calibration', prior_sd=2e-4, start=1e-4),
        _reg('position_sensor_delay', 'calibration', prior_sd=2e-4),
        _reg('strain_gauge_gain', 'calibration', prior_sd=0.02),
        _reg('strain_gauge_offset', 'calibration', prior_sd=0.5),
    ])


# The device's vibration and the magnet's decay shape the force trace as a sum of damped
# sines: a local fit started at the registry's frequency locks onto the nearest of many
# minima.  A fit that starts from the registry first evaluates this grid (one model run a
# point, no fitting) and starts from its best point.
GRID_START = {'device_vibration_frequency': (100.0, 140.0, 180.0, 250.0, 330.0, 450.0, 650.0),
              'device_magnet_time_constant': (1.1e-4, 3e-4, 1e-3),
              'device_vibration_time_constant': (1.5e-3, 4e-3, 1e-2)}


# A subject's cocontraction varies from trial to trial (it is not recorded), so the mean of
# a condition's few repeats has its own Fopeners.  One fitted Fopeners cannot follow that,
# and other parameters bend to mimic it: on noise-free synthetic data with 0.15 N of trial-
# to-trial cocontraction (4 trials a condition) a hidden short-range stiffness of 98.25 was
# refitted to 93.1 from the truth, and stays at the truth with a condition's own offset.
# Assumed: a trial's cocontraction within 0.25 N (1 sd; 5 % of the paper's 5.1 N) of the
# subject's, so the mean of a condition's n trials within 0.25 / sqrt(n); at most 2 N.  A
# scalar a condition also mimics any effect whose size differs between conditions, so the
# offsets are freed in the final refit of a diagnosis only (``explain.with_cocontraction``),
# not in the selection: there they took up a hidden activation dynamics (its BIC gain 65 ->
# 3 with a 0.5 N prior, 10 with this one).  Each offset moves one condition only, so its
# Jacobian columns cost one evaluation for all conditions (``Problem.fd_jacobian``).
COCONTRACTION_TRIAL_SD_N = 0.25
COCONTRACTION_BOUND_N = 2.0


def condition_free(data: list[ConditionData]) -> tuple[FreeParameter, ...]:
    """Return the conditions' cocontraction offsets [N] (subject trials only, not fixtures)."""
    return tuple(FreeParameter(cocontraction_name(cd), 'condition', -COCONTRACTION_BOUND_N,
                               COCONTRACTION_BOUND_N,
                               prior_sd=COCONTRACTION_TRIAL_SD_N / np.sqrt(max(cd.n, 1)))
                 for cd in data if cd.fixture is None)


# A mechanism acting while the bite is held (``hooks.acts_in_hold``: a tremor, a drift of the
# drive) pushes the mandible then, and the strain gauge reads the push as bite: a condition's
# held line is the muscles' bite plus the mean push of its trials, and the release takes the
# push away.  The finder releases a condition from its held line plus a release offset
# ``eps_c``, a random effect with the prior the mechanism itself implies:
#
#     eps_c ~ N(-push_c, s_c^2),   s_c^2 = floor^2 + sd_push_c^2 (1 / n_c + 1 / K)
#
# where push_c and sd_push_c are the mean and spread over the prediction's K draws of the hold
# push the model's own held line shows (``Prediction.held_push_n``), n_c the condition's
# trials (the data's mean push differs from the expectation by sd / sqrt(n_c), the draws'
# by sd / sqrt(K)) and floor the held line's own precision.  A deterministic push (sd 0) is
# then subtracted: the model is released from the muscles' bite that its held line implies.
# A random one (a tremor's phase) leaves each condition's bite uncertain by as much as the
# mechanism says, and no more: at zero amplitude the offsets are pinned at 0.
#
# The offsets are integrated out, not counted as parameters (Laplace's approximation of the
# marginal likelihood): the BIC does not charge them, and the prior rows carry their Occam
# factor, sum_c log((1 + s_c^2 g_c) / (1 + floor^2 g_c)), g_c the condition's sum of squared
# residual sensitivities to its release force (noise units per N).  The row is zero for a
# deterministic push, so such a mechanism is judged as one without the hold.
RELEASE_BOUND_N = 10.0
RELEASE_SD_FLOOR_N = 0.01   # the held line's level: 0.05 N noise over 5 ms of 2-9 trials
RELEASE_SENSITIVITY_STEP_N = 0.1


def release_free(data: list[ConditionData], mechanisms) -> tuple[FreeParameter, ...]:
    """Return the conditions' release offsets [N] if a mechanism acts in the hold, else ()."""
    if not holds(mechanisms):
        return ()
    return tuple(FreeParameter(release_name(cd), 'release', -RELEASE_BOUND_N, RELEASE_BOUND_N)
                 for cd in data if cd.fixture is None)


def release_sensitivity(data: list[ConditionData]) -> np.ndarray:
    """
    Each condition's g_c: its fitted residuals' sum of squared sensitivities to the release.

    Noise units per N, by a forward difference of ``RELEASE_SENSITIVITY_STEP_N`` at the
    registry (with the data's calibration, no mechanism); it depends little on the
    parameters.  Cached on the conditions.
    """
    key = 'release_sensitivity'
    if not all(key in cd.__dict__.get('_cache', {}) for cd in data):
        p = start_vector(data)
        h = RELEASE_SENSITIVITY_STEP_N
        step = {release_name(cd): h for cd in data}
        pr0, pr1 = predict_many(data, [(p, {}), (p, step)], signals=FIT_SIGNALS)
        for cd, b0, b1 in zip(data, residual_blocks(data, pr0), residual_blocks(data, pr1)):
            cd.__dict__.setdefault('_cache', {})[key] = float(np.sum(((b1 - b0) / h) ** 2))
    return np.array([cd.__dict__['_cache'][key] for cd in data])


def baseline_free(data: list[ConditionData]) -> tuple[FreeParameter, ...]:
    """Return the baseline's free parameters for ``data`` (its calibration fixes some)."""
    fixed = data[0].calibration if data else {}
    return tuple(f for f in BASELINE if f.name not in fixed)


def start_vector(data: list[ConditionData], start=None) -> np.ndarray:
    """Registry values (or ``start``) with the recordings' calibration applied."""
    p = defaults() if start is None else np.asarray(start, dtype=np.float64).copy()
    for name, v in (data[0].calibration if data else {}).items():
        p[INDEX[name]] = v
    if start is None:
        for name, (v, _) in (data[0].calibration_prior if data else {}).items():
            if name in INDEX:       # not a sensor effect's parameter (``mechanism_free``)
                p[INDEX[name]] = v
    return p


# a calibration trial's SD is the curvature's, of another fixture than the jaw: widened so
# the subject's recordings can still correct a constant it determined poorly (a vibration
# frequency a spring barely excites) without being bent by one it determined well
CALIBRATION_PRIOR_WIDTH = 3.0


def with_calibration_priors(free, data) -> tuple:
    """Return the free parameters with calibration trials' results as their priors."""
    cal = data[0].calibration_prior if data else {}
    out = []
    for f in free:
        if f.name in cal:
            v, sd = cal[f.name]
            sd = CALIBRATION_PRIOR_WIDTH * max(float(sd), 1e-12)
            if f.log:
                sd = sd / (max(v, f.lower) * math.log(10.0))
            if f.prior_sd is not None:
                sd = min(sd, f.prior_sd)
            f = dataclasses.replace(f, prior_sd=sd, start=None)
        out.append(f)
    return tuple(out)


def mechanism_free(mechanisms, data=None) -> list[FreeParameter]:
    """
    Free parameters of mechanisms: their bounds, flat priors.

    A sensor effect the calibration trials determined (its values in the ``data``'s
    ``calibration_prior``) is held to them as the device's constants are
    (``with_calibration_priors``); a registry slot a mechanism sets is not one of those.
    """
    free = [FreeParameter(q.name, m.name, q.lower, q.upper)
            for m in as_list(mechanisms) for q in m.parameters]
    if not data:
        return free
    held = {f.name: f for f in with_calibration_priors(
        [f for f in free if f.name not in INDEX], data)}
    return [held.get(f.name, f) for f in free]


# The trial-to-trial variance is pooled over this window before it scales the residuals: from
# a few repeats the per-sample estimate has few degrees of freedom (4 trials: 3), and its
# t-distributed outliers would stand out as misfits of one condition
SE_POOL_S = 1e-3


def noise_scale(cd: ConditionData, signal: str) -> np.ndarray:
    """Return the standard error of the condition mean per sample, floored (the noise floor)."""
    key = ('noise_scale', signal)
    cache = cd.__dict__.setdefault('_cache', {})
    if key not in cache:
        var = cd.stderr(signal) ** 2
        dt = float(cd.t_s[1] - cd.t_s[0]) if cd.t_s.size > 1 else SE_POOL_S
        k = max(1, int(round(SE_POOL_S / dt)))
        if k > 1 and var.size > k:
            # a centred running mean, the ends padded with their edge values
            pad = np.pad(var, (k // 2, k - 1 - k // 2), mode='edge')
            var = np.convolve(pad, np.ones(k) / k, mode='valid')
        cache[key] = np.maximum(np.sqrt(var), SE_FLOOR[signal])
    return cache[key]


def fit_mask(cd: ConditionData) -> np.ndarray:
    """Return the samples of a condition that enter the fit (from the release, decimated)."""
    m = np.zeros(cd.t_s.size, dtype=bool)
    m[::DECIMATE] = True
    return m & (cd.t_s >= FIT_FROM_S - 1e-12)


def _fit_targets(cd: ConditionData):
    """Return a condition's fitted samples (mask) and, per fit signal, their mean and floor."""
    cache = cd.__dict__.setdefault('_cache', {})
    if 'fit_targets' not in cache:
        m = fit_mask(cd)
        cache['fit_targets'] = (m, tuple((cd.mean(s)[m], noise_scale(cd, s)[m])
                                         for s in FIT_SIGNALS))
    return cache['fit_targets']


def residual_blocks(data, prediction) -> list[np.ndarray]:
    """Noise-scaled residuals of each condition (both fit signals), as fitted."""
    out = []
    for cd, pr in zip(data, prediction):
        m, targets = _fit_targets(cd)
        out.append(np.concatenate([(mean - pr.signal(s)[m]) / scale
                                   for s, (mean, scale) in zip(FIT_SIGNALS, targets)]))
    return out


def residual_vector(data, prediction) -> np.ndarray:
    """All conditions' noise-scaled residuals in one vector."""
    return np.concatenate(residual_blocks(data, prediction))


def _n_res(data):
    return sum(int(fit_mask(cd).sum()) for cd in data) * len(FIT_SIGNALS)


@dataclasses.dataclass
class FitResult:
    """A refit: parameters, the mechanisms on, goodness of fit and its Jacobian."""

    params: np.ndarray              # registry vector (mechanism slots off; see ``values``)
    mechanisms: list
    values: dict                    # mechanism parameters
    chi2: float                     # data residuals only
    prior_chi2: float
    n_residuals: int
    n_free: int
    prediction: list
    nfev: int
    uncertainty: dict               # name -> 1-sigma (SI units)
    free: tuple = ()
    unit_x: np.ndarray | None = None   # the optimum in [0, 1] coordinates
    jac: np.ndarray | None = None      # d residual / d unit_x, data rows then prior rows
    blocks: list | None = None         # residuals per condition
    n_failed: int = 0
    prior_r: np.ndarray | None = None  # prior residuals at the optimum (the Jacobian's last rows)
    status: str = ''                   # why the optimizer stopped (``optimize.Status`` name)
    jac_fresh: bool = True             # False: ``jac`` is a Broyden update (a screening's)

    @property
    def mechanism(self):
        """Return the first of the fit's mechanisms (None for the baseline)."""
        return self.mechanisms[0] if self.mechanisms else None

    def bic(self, correlation: int = 4) -> float:
        """
        BIC with the residuals counted as N / correlation independent samples.

        The residuals are in units of the condition means' standard errors, and the noise
        variance s^2 in those units is profiled: s^2 = chi2 / N (the misfit of a model that
        does not reach the noise is noise of its own), but never below 1, the floor the
        trials' spread measures.  A fit that has reached the floor is then judged on its
        chi-square with the noise known; with s^2 free there, a spurious mechanism gained
        n ln(chi2 / chi2') from the last noise-sized wiggles (a sarcomere spread added to a
        converged short-range stiffness fit at chi2 / N = 0.69: 16.6 BIC free, 8.8 known).
        The two forms agree in value and slope at chi2 = N.
        """
        n = self.n_residuals / correlation
        x = (self.chi2 + self.prior_chi2) / self.n_residuals
        misfit = n * (np.log(x) + 1.0) if x >= 1.0 else n * x
        return misfit + self.n_free * np.log(n)

    def value_of(self, name: str) -> float:
        """Return a fitted value by name (mechanism values first, then the registry)."""
        if name in self.values:
            return float(self.values[name])
        return float(self.params[INDEX[name]])


AT_BOUND_UNIT = 1e-3       # within this share of the range of the upper bound: at it


def at_upper_bound(f: FitResult, mech) -> list[str]:
    """
    Names of ``mech``'s parameters the fit pushed onto their upper fitting bound.

    Every library bound lies beyond the physiological range (``MechanismParameter``), so a
    size at it is the mechanism stretched to mimic something else, as a reconstructed value
    at its bound is a structural misfit: a hidden tongue force, not in the library, was
    named sarcomere spread at its 0.2 bound (physiological 0.05-0.15).  Such a candidate is
    never named; it still counts as a rival.
    """
    if f.unit_x is None:
        return []
    names = {q.name for q in mech.parameters}
    return [fp.name for fp, u in zip(f.free, f.unit_x)
            if fp.name in names and u >= 1.0 - AT_BOUND_UNIT]


class Problem:
    """The least-squares problem of one refit: data, free parameters, priors, mechanisms."""

    def __init__(self, data, mechanisms=(), start=None, free=None, n_sub=FIT_N_SUB,
                 predictor=None):
        self.data = data
        self.n_sub = n_sub
        self.predict = predict if predictor is None else predictor
        self.mechanisms = as_list(mechanisms)
        self.base = start_vector(data, start)
        given = baseline_free(data) if free is None else free
        # the release offsets belong to the mechanisms: added here, never taken from ``free``
        given = tuple(f for f in given if f.role != 'release')
        self.free = tuple(with_calibration_priors(given, data)) + tuple(
            mechanism_free(self.mechanisms, data)) + release_free(data, self.mechanisms)
        # the release offsets: free index -> condition index (their prior rows follow the
        # static priors, in this order, then the row of their Occam factor)
        cond_of = {release_name(cd): c for c, cd in enumerate(data)}
        self.release = [(i, cond_of[f.name]) for i, f in enumerate(self.free)
                        if f.role == 'release']
        # priors are centred on the registry (or the calibration trials), never on the
        # start of a refit, so every refit of one set has the same posterior
        centre = start_vector(data)
        trials = data[0].calibration_prior if data else {}
        self.centre = np.array([centre[INDEX[f.name]] if f.name in INDEX and
                                f.role in ('subject', 'calibration') else
                                0.0 if f.role == 'condition' else
                                trials[f.name][0] if f.name in trials and f.name not in INDEX
                                else np.nan
                                for f in self.free])
        # the free parameters with a prior row, in order (priors() and the Jacobian's rows)
        self.with_prior = [i for i, (f, c) in enumerate(zip(self.free, self.centre))
                           if f.prior_sd is not None and np.isfinite(c)]
        self.n_data = _n_res(data)
        self.n_prior = len(self.with_prior) + (len(self.release) + 1 if self.release else 0)
        self._condition_rows = self._rows_of_conditions(data)
        self.n_failed = 0
        # a refit from another fit's optimum starts there, not at FreeParameter.start
        self.started = start is not None
        self._cache = {}

    def _rows_of_conditions(self, data) -> dict:
        """
        Free index of each condition's offset -> (its role, its condition's rows, prior row).

        The cocontraction offsets (role ``condition``) and the release offsets (``release``).
        """
        starts, i0 = {}, 0
        for cd in data:
            size = int(fit_mask(cd).sum()) * len(FIT_SIGNALS)
            starts[cocontraction_name(cd)] = starts[release_name(cd)] = slice(i0, i0 + size)
            i0 += size
        prior_row = {i: self.n_data + k for k, i in enumerate(self.with_prior)}
        first = self.n_data + len(self.with_prior)
        prior_row.update({i: first + k for k, (i, _) in enumerate(self.release)})
        return {i: (f.role, starts[f.name], prior_row.get(i)) for i, f in enumerate(self.free)
                if f.role in ('condition', 'release') and f.name in starts}

    def unpack(self, u):
        """(registry vector, mechanism values) at the [0, 1] coordinates ``u``."""
        p = self.base.copy()
        vals = {}
        for f, ui in zip(self.free, u):
            x = f.from_unit(float(ui))
            if f.role in ('subject', 'calibration'):
                p[INDEX[f.name]] = x
            else:
                vals[f.name] = x            # a mechanism's, or a condition's offset
        return p, vals

    def priors(self, u, prediction=None) -> np.ndarray:
        """
        Prior residuals: the free parameters' that have one, then the release offsets'.

        The release offsets' rows (``release_free``) need the ``prediction`` at ``u`` (its
        hold pushes); without one (a failed prediction) they are zero.
        """
        static = [self.free[i].prior_residual(self.free[i].from_unit(float(u[i])),
                                              self.centre[i]) for i in self.with_prior]
        if not self.release:
            return np.array(static)
        return np.concatenate([static, self._release_priors(u, prediction)])

    def _release_priors(self, u, prediction) -> np.ndarray:
        """Return the release offsets' rows (eps_c + push_c) / s_c, then their Occam factor's."""
        out = np.zeros(len(self.release) + 1)
        if prediction is None:
            return out
        g = release_sensitivity(self.data)
        occam = 0.0
        floor2 = RELEASE_SD_FLOOR_N ** 2
        for j, (i, c) in enumerate(self.release):
            pr, n = prediction[c], max(self.data[c].n, 1)
            push = pr.held_push_n or 0.0
            # a spread comes from the K = DRAWS draws of a stochastic prediction (one draw: 0)
            s2 = floor2 + (pr.held_push_sd_n or 0.0) ** 2 * (1.0 / n + 1.0 / DRAWS)
            out[j] = (self.free[i].from_unit(float(u[i])) + push) / math.sqrt(s2)
            occam += math.log((1.0 + s2 * g[c]) / (1.0 + floor2 * g[c]))
        out[-1] = math.sqrt(max(occam, 0.0))
        return out

    def _fit_prediction(self, p, vals) -> list[Prediction]:
        """Predict the fitted signals at registry vector ``p`` and values ``vals``."""
        return self.predict(self.data, p, self.mechanisms, vals, signals=FIT_SIGNALS,
                            n_sub=self.n_sub)

    def residuals(self, u) -> np.ndarray:
        """Return the data residuals, then the prior residuals, at ``u`` (cached)."""
        key = np.asarray(u).tobytes()
        if key not in self._cache:
            p, vals = self.unpack(u)
            pred = None
            try:
                pred = self._fit_prediction(p, vals)
                r = residual_vector(self.data, pred)
                if not np.all(np.isfinite(r)):
                    raise RuntimeError('non-finite prediction')
            except (ConditionError, RuntimeError, FloatingPointError):
                self.n_failed += 1
                r, pred = np.full(self.n_data, FAILED_RESIDUAL), None
            self._cache[key] = np.concatenate([r, self.priors(u, pred)])
        return self._cache[key]

    def residuals_many(self, us) -> list[np.ndarray]:
        """``residuals`` at several points, the uncached ones in one batch of the kernel."""
        return residuals_batch([(self, u) for u in us])

    def fd_jacobian(self, u, columns) -> np.ndarray:
        """
        Forward-difference Jacobian of ``residuals`` at ``u`` in the coordinates ``columns``.

        The steps are scipy's ``2-point`` ones for ``diff_step=DIFF_STEP`` on the [0, 1] box
        (backwards at the upper bound); all columns are evaluated in one batch of the kernel.
        """
        u = np.asarray(u, dtype=np.float64)
        r0 = self.residuals(u)
        columns = [int(i) for i in columns]
        grouped = [i for i in columns if i in self._condition_rows]
        points, steps = [], []
        for i in columns:
            if i in grouped:
                continue
            h = DIFF_STEP if u[i] + DIFF_STEP <= 1.0 else -DIFF_STEP
            v = u.copy()
            v[i] = u[i] + h
            points.append(v)
            steps.append(v[i] - u[i])
        # the conditions' offsets, each acting on its own condition only: those of one role
        # stepped at once, each column read from its condition's rows and its prior's row
        # (the release offsets' Occam row depends on them only through the hold pushes'
        # spread, which the bite hardly moves: left at zero)
        roles = sorted({self._condition_rows[i][0] for i in grouped})
        group_points = []
        for role in roles:
            v = u.copy()
            for i in grouped:
                if self._condition_rows[i][0] == role:
                    v[i] = u[i] + (DIFF_STEP if u[i] + DIFF_STEP <= 1.0 else -DIFF_STEP)
            group_points.append(v)
        rs = self.residuals_many(points + group_points)
        jac = np.zeros((r0.size, len(columns)))
        k = 0
        for j, i in enumerate(columns):
            if i in grouped:
                continue
            jac[:, j] = (rs[k] - r0) / steps[k]
            k += 1
        for role, v, r1 in zip(roles, group_points, rs[len(points):]):
            d = r1 - r0
            for j, i in enumerate(columns):
                if i in grouped and self._condition_rows[i][0] == role:
                    _, rows, prior_row = self._condition_rows[i]
                    h = v[i] - u[i]
                    jac[rows, j] = d[rows] / h
                    if prior_row is not None:
                        jac[prior_row, j] = d[prior_row] / h
        return jac

    def centred_release(self, u) -> np.ndarray:
        """
        Return ``u`` with release offsets left at 0 moved to their prior's centre, -push_c.

        One prediction at ``u``: a fit started from the held line with a push of a few N
        (offsets 0, prior rows of some 200 sd) needs a dozen steps just to subtract it.
        """
        u = np.array(u, dtype=np.float64)
        zero = [(i, c) for i, c in self.release if self.free[i].from_unit(float(u[i])) == 0.0]
        if not zero:
            return u
        try:
            pred = self._fit_prediction(*self.unpack(u))
        except (ConditionError, RuntimeError, FloatingPointError):
            return u
        for i, c in zip(*zip(*zero)):
            f = self.free[i]
            x = float(np.clip(-(pred[c].held_push_n or 0.0), f.lower, f.upper))
            u[i] = np.clip(f.to_unit(x), 1e-6, 1 - 1e-6)
        return u

    def start_unit(self, values: dict | None = None, magnitude: float = 0.5) -> np.ndarray:
        """[0, 1] start: the base vector, mechanisms at ``values`` or mid-range."""
        u = []
        for f in self.free:
            if f.role in ('subject', 'calibration'):
                x = self.base[INDEX[f.name]] if f.start is None or self.started else f.start
            elif f.role in ('condition', 'release'):
                x = (values or {}).get(f.name, 0.0)
            elif values and f.name in values:
                x = values[f.name]
            else:
                q = next(q for m in self.mechanisms for q in m.parameters if q.name == f.name)
                x = q.at_magnitude(magnitude)
            u.append(f.to_unit(float(np.clip(x, f.lower, f.upper))))
        return np.clip(np.array(u), 1e-6, 1 - 1e-6)

    def result(self, u, nfev, jac=None) -> FitResult:
        """Return the FitResult at ``u``: a full prediction, chi-square, uncertainty."""
        p, vals = self.unpack(u)
        prediction = self.predict(self.data, p, self.mechanisms, vals, n_sub=self.n_sub)
        blocks = residual_blocks(self.data, prediction)
        r = np.concatenate(blocks)
        chi2 = float(r @ r)
        pr = self.priors(u, prediction)
        unc = uncertainty(self.free, u, jac, chi2, r.size)
        # the release offsets are integrated out (``release_free``): not counted
        return FitResult(p, self.mechanisms, vals, chi2, float(pr @ pr), r.size,
                         len(self.free) - len(self.release), prediction, nfev, unc, self.free,
                         np.asarray(u), jac, blocks, self.n_failed, pr)


def residuals_batch(items) -> list[np.ndarray]:
    """
    ``Problem.residuals`` at (problem, u) pairs, the uncached ones in one batch of the kernel.

    The problems must share their data, mechanisms and step (several starts of one fit);
    each keeps its own cache and failure count, as if it had been asked alone.
    """
    keys = [np.asarray(u).tobytes() for _, u in items]
    todo = [i for i, ((prob, _), k) in enumerate(zip(items, keys)) if k not in prob._cache]
    first = items[0][0] if items else None
    if len(todo) > 1 and all(prob.predict is predict and prob.data is first.data
                             and prob.mechanisms == first.mechanisms
                             and prob.n_sub == first.n_sub for prob, _ in items):
        points = [items[i][0].unpack(items[i][1]) for i in todo]
        try:
            preds = predict_many(first.data, points, first.mechanisms, signals=FIT_SIGNALS,
                                 n_sub=first.n_sub)
        except (ConditionError, RuntimeError, FloatingPointError):
            preds = None    # one point fails the batch: each alone, failures counted
        if preds is not None:
            for i, pred in zip(todo, preds):
                prob, u = items[i]
                r = residual_vector(prob.data, pred)
                if np.all(np.isfinite(r)):
                    prob._cache[keys[i]] = np.concatenate([r, prob.priors(u, pred)])
    return [prob.residuals(u) for prob, u in items]


# what calibration trials measure: the device and its sensors, not the mandible
CALIBRATED = ('device_offset_force', 'device_magnet_time_constant', 'device_vibration_amplitude',
              'device_vibration_frequency', 'device_vibration_time_constant',
              'device_end_stiffness', 'device_end_damping', 'lower_bar_mass',
              'strain_gauge_time_constant', 'position_sensor_delay', 'strain_gauge_gain',
              'strain_gauge_offset')


def predict_calibration(data, params, mechanisms=None, values=None, signals=None, n_sub=4):
    """
    Predict calibration trials (``ConditionData.fixture``) through the sensors.

    Of ``mechanisms`` only the sensor hooks act (``hooks.in_calibration``: there is no
    subject), as in the subject's prediction: from one call with trial and rng None, or, for a
    stochastic one (``hooks.is_stochastic``), the mean of ``DRAWS`` calls with the generators
    of ``DRAWS_SEED`` (the same draws at every point).
    """
    sensing = [m for m in as_list(mechanisms) if in_calibration(m)]
    values = values or {}
    # asked once per call, at the first fixture, as ``predict.trial_draws`` asks
    stochastic = bool(data) and any(is_stochastic(m, values, data[0].condition)
                                    for m in sensing)
    out = []
    for cd in data:
        dt = float(cd.t_s[1] - cd.t_s[0])
        t, f_true, x_true = simulate_calibration(cd.fixture, params, static_s=0.005,
                                                 t_max_s=float(cd.t_s[-1]) + 1e-3, dt_s=dt,
                                                 n_sub=max(int(n_sub), 2))
        f_s, x_s = sensor_view(t, f_true, x_true, params, dt)
        if stochastic:
            draws = [apply_sensors(sensing, values, cd.condition, t, f_s, x_s, trial=i,
                                   seed=DRAWS_SEED) for i in range(DRAWS)]
            f_s = np.mean([f for f, _ in draws], axis=0)
            x_s = np.mean([x for _, x in draws], axis=0)
        else:
            f_s, x_s = apply_sensors(sensing, values, cd.condition, t, f_s, x_s)
        x_grid = np.interp(cd.t_s, t, x_s)
        out.append(Prediction(force_n=np.interp(cd.t_s, t, f_s), position_m=x_grid, trial=None,
                              velocity_m_s=velocity(x_grid, dt)))
    return out


def calibrate(cal_data: list[ConditionData], budget: int = DEFAULT_BUDGET, mechanisms=None,
              magnitude: float = 0.5) -> FitResult:
    """
    Fit the device and sensor constants to calibration trials (``CALIBRATED``).

    Coarse to fine as the subject's baseline, with the same priors; constants the recordings
    declare (``ConditionData.calibration``) stay fixed.  ``mechanisms``: sensor effects fitted
    with them (``predict_calibration``), started at ``magnitude`` of their physiological range.
    """
    declared = cal_data[0].calibration
    free = tuple(f for f in BASELINE if f.name in CALIBRATED and f.name not in declared)
    prob = Problem(cal_data, mechanisms, None, free, predictor=predict_calibration)
    u0 = staged_start(prob, prob.start_unit(magnitude=magnitude), budget)
    columns = np.arange(u0.size)
    res = least_squares_lm(prob.residuals, lambda u: prob.fd_jacobian(u, columns), u0,
                           max(2, budget))
    out = prob.result(res.x, res.nfev, res.jac)
    out.status = res.status.name
    return out


def _reused_jacobian(prob: Problem, u0, reuse: FitResult | None):
    """
    Return a start Jacobian from a related fit ``reuse`` (one this fit extends or reduces).

    Its columns where the free parameters are the same, new ones by finite differences at
    ``u0``.  None without a usable Jacobian (other rows: other priors).  The optimizer refreshes it
    when a step on it fails, so it only has to point the first steps the right way.
    Returns (Jacobian or None, indices of the columns computed at ``u0``).
    """
    if reuse is None or reuse.jac is None:
        return None, []
    if reuse.jac.shape[0] != prob.n_data + prob.n_prior:
        return None, []
    old = {f.name: i for i, f in enumerate(reuse.free)}
    jac = np.empty((reuse.jac.shape[0], len(prob.free)))
    new = []
    for i, f in enumerate(prob.free):
        if f.name in old:
            jac[:, i] = reuse.jac[:, old[f.name]]
        else:
            new.append(i)
    if new:
        jac[:, new] = prob.fd_jacobian(u0, np.array(new))
    return jac, new


def fit(data: list[ConditionData], mechanism=None, start=None, budget: int = DEFAULT_BUDGET,
        free=None, start_unit=None, values=None, reuse: FitResult | None = None,
        final_jacobian: bool = True, max_refresh: int | None = None) -> FitResult:
    """
    MAP refit of the baseline parameters (and the mechanisms') to ``data``.

    ``mechanism``: None, one mechanism or several, acting together.  ``start``: a registry
    vector to start from (default: the registry); ``start_unit`` overrides the start in [0, 1]
    coordinates (e.g. a screening's optimum); ``budget``: optimizer steps;
    ``reuse``: a related fit (one this extends or reduces), its Jacobian the start's;
    without ``final_jacobian`` (a screening) the result's Jacobian may be a Broyden update,
    good to start another fit from but not for intervals (``FitResult.jac_fresh``);
    ``max_refresh`` caps the optimizer's Jacobian refreshes (``optimize.least_squares_lm``).
    """
    run = _FitRun(data, mechanism, start, free, budget, start_unit, values, reuse)
    return run.finish(least_squares_lm(run.fun, run.jac, run.x0, max(2, budget),
                                       jac0=run.jac0, final_jacobian=final_jacobian,
                                       max_refresh=max_refresh))


def fit_many(data: list[ConditionData], mechanism, starts, budget: int = DEFAULT_BUDGET,
             free=None, reuse: FitResult | None = None, final_jacobian: bool = True,
             max_refresh: int | None = None) -> list[FitResult]:
    """
    ``fit`` from several starts, (registry vector, values) each, run in lockstep.

    Each step of every start is one point of a single batch of the kernel (a batch of five
    costs about 30 ms a point where one point alone costs 36-42 ms on two threads), and each
    fit's result is bitwise the one ``fit`` gives from that start alone.
    """
    runs = [_FitRun(data, mechanism, start, free, budget, None, values, reuse)
            for start, values in starts]

    def fun_many(asked):
        return residuals_batch([(runs[k].prob, runs[k].full(x)) for k, x in asked])

    results = least_squares_lm_many(
        [(r.x0, max(2, budget), dict(jac0=r.jac0, final_jacobian=final_jacobian,
                                     max_refresh=max_refresh)) for r in runs],
        fun_many, lambda k, x: runs[k].jac(x))
    return [r.finish(res) for r, res in zip(runs, results)]


class _FitRun:
    """One fit's problem, start and active coordinates, before and after its optimizer."""

    def __init__(self, data, mechanism, start, free, budget, start_unit, values, reuse):
        prob = Problem(data, mechanism, start, free)
        u0 = (prob.start_unit(values) if start_unit is None
              else np.clip(start_unit, 1e-6, 1 - 1e-6))
        if start is None and start_unit is None:
            u0 = staged_start(Problem(data, mechanism, start, free, COARSE_N_SUB), u0, budget)
        u0 = prob.centred_release(u0)
        j0, fresh = _reused_jacobian(prob, u0, reuse)
        idle = idle_parameters(prob, u0, {i: j0[:, i] for i in fresh})
        self.prob, self.u0 = prob, u0
        self.active = np.array([i for i in range(u0.size) if i not in idle], dtype=int)
        self.x0 = u0[self.active]
        self.jac0 = None if j0 is None else j0[:, self.active]

    def full(self, v) -> np.ndarray:
        """Return the full [0, 1] coordinates with the active ones at ``v``."""
        u = self.u0.copy()
        u[self.active] = v
        return u

    def fun(self, v) -> np.ndarray:
        """Return the residuals with the active coordinates at ``v``."""
        return self.prob.residuals(self.full(v))

    def jac(self, v) -> np.ndarray:
        """Return the finite-difference Jacobian in the active coordinates at ``v``."""
        return self.prob.fd_jacobian(self.full(v), self.active)

    def finish(self, res) -> FitResult:
        """Return the FitResult at the optimizer's end (never worse than the start)."""
        prob, u0 = self.prob, self.u0
        u = self.full(res.x)
        # a fit must never end worse than its start (the start nests what it extends)
        if float(res.fun @ res.fun) > float(prob.residuals(u0) @ prob.residuals(u0)):
            return prob.result(u0, res.nfev, None)
        jac = np.zeros((res.jac.shape[0], u0.size))
        jac[:, self.active] = res.jac
        out = prob.result(u, res.nfev, jac)
        out.status = res.status.name
        out.jac_fresh = res.jac_fresh
        return out


def idle_parameters(prob: Problem, u0: np.ndarray, columns: dict | None = None) -> list[int]:
    """
    Return the indices of mechanism parameters that change no residual at ``u0``.

    A parameter that does not act (a plug-in's unused one) leaves its Jacobian column zero;
    trust-region steps then stall.  It is held at its start; the BIC still charges it.
    ``columns``: finite-difference Jacobian columns at ``u0`` already computed, by index; a
    parameter whose column is not all zero acts, and needs no probe of its own (a screening
    start saves a model run per mechanism parameter).
    """
    r0 = prob.residuals(u0)
    out = []
    for i, f in enumerate(prob.free):
        if f.role in ('subject', 'calibration', 'condition', 'release'):
            continue
        if columns and i in columns and np.any(columns[i] != 0.0):
            continue
        u = u0.copy()
        u[i] = u[i] + 0.1 if u[i] < 0.85 else u[i] - 0.1
        if np.array_equal(prob.residuals(u), r0):
            out.append(i)
    return out


COARSE_SCALE = 3.0     # noise units where the coarse stage's robust loss turns linear
STAGED_BUDGET = 6      # trust-region iterations of the coarse stage (it only finds the basin)


def staged_start(prob: Problem, u0: np.ndarray, budget: int) -> np.ndarray:
    """
    Coarse to fine from the registry: fit with the oscillatory constants held, then grid them.

    A first local fit with the ``GRID_START`` parameters held at the registry's values brings
    the smooth ones (Foffset, the subject's forces) near their optimum, so the grid of the
    oscillatory ones is judged at the right offset, not against an error a hundred times
    their size.
    """
    if not any(f.name in GRID_START for f in prob.free):
        return u0
    # the conditions' offsets are small corrections of the optimum, not of the basin
    held = [i for i, f in enumerate(prob.free)
            if f.name in GRID_START or f.role in ('condition', 'release')]
    move = np.array([i for i in range(len(prob.free)) if i not in held])

    def fun(v):
        u = u0.copy()
        u[move] = v
        return prob.residuals(u)

    # a robust loss: far from the optimum the impact's force spike, misaligned in time,
    # carries most of the chi-square and would steer every parameter towards hiding it
    res = least_squares(fun, u0[move], jac='2-point',
                        bounds=(0.0, 1.0), method='trf', diff_step=DIFF_STEP,
                        max_nfev=STAGED_BUDGET, loss='soft_l1', f_scale=COARSE_SCALE)
    u1 = u0.copy()
    u1[move] = res.x
    return grid_start(prob, u1)


def grid_start(prob: Problem, u0: np.ndarray) -> np.ndarray:
    """Return the best point of ``GRID_START`` over the free parameters it names."""
    axes = [(i, f, GRID_START[f.name]) for i, f in enumerate(prob.free) if f.name in GRID_START]
    if not axes:
        return u0
    best_u, best_c = u0, float(prob.residuals(u0) @ prob.residuals(u0))
    for point in itertools.product(*[vals for _, _, vals in axes]):
        u = u0.copy()
        for (i, f, _), x in zip(axes, point):
            u[i] = np.clip(f.to_unit(float(np.clip(x, f.lower, f.upper))), 1e-6, 1 - 1e-6)
        r = prob.residuals(u)
        c = float(r @ r)
        if c < best_c:
            best_u, best_c = u, c
    return best_u


def uncertainty(free, u, jac, chi2, n) -> dict:
    """1-sigma from the Jacobian at the optimum, scaled by the reduced chi-square (SI units)."""
    names = [f.name for f in free]
    if jac is None:
        return {nm: float('nan') for nm in names}
    try:
        jtj = jac.T @ jac
        cov = np.linalg.pinv(jtj) * max(chi2 / max(n - len(names), 1), 1.0)
        sd_u = np.sqrt(np.clip(np.diag(cov), 0, None))
    except (np.linalg.LinAlgError, ValueError):
        return {nm: float('nan') for nm in names}
    out = {}
    for f, ui, s in zip(free, u, sd_u):
        # the derivative of the mapping turns an SD in [0, 1] units into SI
        h = 1e-6
        dx = (f.from_unit(min(ui + h, 1.0)) - f.from_unit(max(ui - h, 0.0))) / (
            min(ui + h, 1.0) - max(ui - h, 0.0))
        out[f.name] = float(abs(dx) * s)
    return out
