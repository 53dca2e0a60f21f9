"""
Model predictions of the recorded signals, through the sensors and filters of the data.

Each condition is simulated from the state the recordings show at the release: the static
bite at the release force of the data's held bite (``ConditionData.hold_line``, read through
the strain gauge's calibration), so a subject released during the ramp is released at the
force the ramp had reached.  Before the release the predicted force *is* that held bite (the
subject's force is the experiment's input, not the model's output); from the release on it
is the model's.  Several mechanisms may act at once: parameter slots are set in turn, table
forces add and recruitment multipliers multiply.  A mechanism with per-trial randomness is
predicted as its expectation over trials, the mean of a fixed set of seeded draws
(``predict_many``).

A subject's cocontraction (Fopeners) varies from trial to trial, so a condition's mean over
its few repeats has its own: ``values`` may hold a cocontraction offset per condition
(``cocontraction_name``), added to the registry's ``opener_force`` for that condition's
trials, as a trial's own Fopeners is in synthesis.

A mechanism whose state hook acts while the bite is held (``hooks.acts_in_hold``: a tremor)
moves the force the strain gauge reads in the hold away from the muscles' bite the trial is
released from.  ``values`` then holds a release offset per condition (``release_name``,
fitted by ``refit``): the condition is released from its held line plus the offset, and each
``Prediction`` carries the hold push the model's own held line shows (``held_push_n``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..mechanisms.base import Mechanism, check_tables, fill_tables, table_times
from ..mechanisms.hooks import (DRAWS, DRAWS_SEED, acts_in_hold, apply_sensors,
                                batch_state_hook, check_hooked_trials, is_stochastic)
from ..model import SimulatedTrial, sensors, simulate_batch
from ..model.conditions import FSTART_RANGE_N
from ..model.parameters import INDEX, REGISTRY
from ..model.simulate import resolve_kernel
from .dataset import POST_IMPACT_S, PRE_S, SIGNALS, ConditionData, held_line, velocity

_GAIN, _OFFSET = INDEX['strain_gauge_gain'], INDEX['strain_gauge_offset']
_TAU, _DELAY = INDEX['strain_gauge_time_constant'], INDEX['position_sensor_delay']
_F_OPENER = INDEX['opener_force']
_F_OPENER_RANGE = (REGISTRY['opener_force'].lower, REGISTRY['opener_force'].upper)
COCONTRACTION_PREFIX = 'cocontraction_offset@'
RELEASE_PREFIX = 'release_offset@'
CONDITION_PREFIXES = (COCONTRACTION_PREFIX, RELEASE_PREFIX)


@dataclasses.dataclass(frozen=True)
class Prediction:
    """
    One condition's predicted recordings on its grid (``ConditionData.t_s``), in SI units.

    The signals are what the sensors of the data would record (strain-gauge force through its
    gain, offset and time constant; lower-bar position through its delay and the plug-ins'
    sensor hooks), the mean over the condition's draws where a mechanism is stochastic.
    """

    force_n: np.ndarray       # strain-gauge force [N]
    position_m: np.ndarray    # lower-bar position [m]
    trial: SimulatedTrial | None   # the first draw's states (explain's residual regression)
    velocity_m_s: np.ndarray | None = None   # lower-bar velocity [m/s], when asked for
    # with a mechanism acting in the hold: the model's held line at the release minus the
    # static bite it was started from (true force [N]), the mean over the draws and their sd
    held_push_n: float | None = None
    held_push_sd_n: float | None = None

    def signal(self, name: str) -> np.ndarray:
        """Return the signal ``name`` (one of ``dataset.SIGNALS``), as ``ConditionData.mean``."""
        if name not in SIGNALS:
            raise KeyError(f'no predicted signal {name!r}: one of {", ".join(SIGNALS)}')
        out = getattr(self, name)
        if out is None:
            raise KeyError(f'{name!r} was not predicted: ask predict() for it in signals=')
        return out


def cocontraction_name(cd: ConditionData) -> str:
    """Return the name of a condition's cocontraction offset [N] in a prediction's values."""
    return COCONTRACTION_PREFIX + cd.condition.label


def release_name(cd: ConditionData) -> str:
    """Return the name of a condition's release offset [N] in a prediction's values."""
    return RELEASE_PREFIX + cd.condition.label


def mechanism_values(values: dict | None) -> dict:
    """Return ``values`` without the conditions' offsets (the mechanisms' own values)."""
    return {k: v for k, v in (values or {}).items() if not k.startswith(CONDITION_PREFIXES)}


def holds(mechanisms) -> bool:
    """Tell whether any of the mechanisms acts while the bite is held (``acts_in_hold``)."""
    return any(acts_in_hold(m) for m in as_list(mechanisms))


def cocontraction_offsets(data: list[ConditionData], values: dict | None) -> np.ndarray:
    """Return each condition's cocontraction offset [N] (0 where ``values`` has none)."""
    v = values or {}
    return np.array([float(v.get(cocontraction_name(cd), 0.0)) for cd in data])


def as_list(mechanisms) -> list[Mechanism]:
    """None, one mechanism or a sequence of them, as a list."""
    if mechanisms is None:
        return []
    if isinstance(mechanisms, Mechanism):
        return [mechanisms]
    return [m for m in mechanisms if m is not None]


def combined_tables(mechanisms: Sequence[Mechanism], values: dict, condition, t_s):
    """Return several mechanisms' tables as one (forces add, gains multiply), or None."""
    out = {}
    for m in mechanisms:
        # checked on every call, not only when loaded: NaN at other values or conditions is
        # refused with the mechanism's and the key's name (mechanisms.base.PluginError)
        tb = check_tables(m, values, condition, t_s)
        if tb is None:
            continue
        for key, v in tb.items():
            if key == 'force_n':
                out[key] = out.get(key, 0.0) + v
            else:
                out[key] = out.get(key, 1.0) * v
    return out or None


def mechanism_hooks(mechanisms, values: dict | None, conditions):
    """Per-trial aux hooks carrying the mechanisms' time tables (None where there are none)."""
    mechs = as_list(mechanisms)
    if not mechs:
        return None
    t = table_times()
    hooks = []
    for c in conditions:
        tables = combined_tables(mechs, values or {}, c, t)
        hooks.append(None if tables is None else (lambda aux, tb=tables: fill_tables(aux, tb)))
    return hooks if any(h is not None for h in hooks) else None


def apply_all(params: np.ndarray, mechanisms, values: dict | None) -> np.ndarray:
    """Return the parameter vector with every mechanism switched on at ``values``."""
    p = np.asarray(params, dtype=np.float64)
    for m in as_list(mechanisms):
        p = m.apply(p, {k: v for k, v in (values or {}).items()
                        if k in {q.name for q in m.parameters}})
    return p


def sensor_view(t_s, force_true, position_true, params, dt_s):
    """Return what the strain gauge and the position sensor report of the true signals."""
    f = sensors.first_order_lag(force_true, dt_s, params[_TAU])
    f = params[_GAIN] * f + params[_OFFSET]
    x = sensors.delay(position_true, dt_s, params[_DELAY])
    return f, x


def true_force(measured_n, params) -> float:
    """Return the bite force [N] a strain-gauge reading stands for (calibration inverted)."""
    return (measured_n - params[_OFFSET]) / params[_GAIN]


# Internal Radau steps per 0.1 ms sample.  Two: with one (the model's default), the step's
# discretization error in the fast force decay reaches about 2 noise floors of a recording
# set against a converged solution and biases every estimate; two stay within a third of a
# floor (measured on noise-free synthetic sets; tests/test_finder_world.py).
PREDICT_N_SUB = 2
# The finder's kernel unless JAW_SIM_KERNEL names one: the SIMD kernel.  It agrees with the
# scalar reference to 1e-11 on every library mechanism, its trials do not depend on their
# batch (the shared runs below rely on it), and it gave the scalar kernel's answers on all 17
# sets of the power benchmark's families a, b and d in less time (README, speed section).  A
# baseline that fits badly (chi-square 2e5 on a hidden contact pulse) can amplify 1e-11 into
# another located window; JAW_SIM_KERNEL=scalar gives the reference kernel's verdicts.
KERNEL = 'simd'
# integrate this long past each trial's own impact: the recordings' window plus a margin for
# a model whose impact comes earlier than the data's (beyond it the last value holds)
AFTER_IMPACT_S = POST_IMPACT_S + 3e-3
# the hold synthesis integrates before the release (with a state hook), and the finder's draws
# of a stochastic mechanism too: a random hold effect starts as it did in the data
SYNTH_HOLD_S = 0.01


def finder_kernel() -> str:
    """Return the kernel the finder integrates with: JAW_SIM_KERNEL if set, else KERNEL."""
    return resolve_kernel(default=KERNEL)


def release_conditions(data: list[ConditionData], params, values: dict | None = None) -> list:
    """
    Each condition at the true bite force its recordings were released at.

    That is the held line's, plus the condition's release offset where ``values`` has one
    (a mechanism acting in the hold: the muscles' bite is not what the gauge read).
    """
    lo, hi = FSTART_RANGE_N
    v = values or {}
    out = []
    for cd in data:
        f = true_force(cd.release_force_n, params) + float(v.get(release_name(cd), 0.0))
        f = float(np.clip(f, lo, hi))
        out.append(dataclasses.replace(cd.condition, fstart_n=f))
    return out


def predict(data: list[ConditionData], params: np.ndarray, mechanism=None,
            values: dict | None = None, signals=SIGNALS,
            n_sub: int = PREDICT_N_SUB) -> list[Prediction]:
    """
    Model the recorded signals on each condition's grid (a ``Prediction`` per condition).

    ``mechanism`` is None, one mechanism or a sequence (acting together); ``values`` holds
    all their parameters.  ``signals`` limits the work to what the caller reads (the fit's
    inner loop needs no velocity, whose smoothing costs a fifth of a prediction).  Each trial
    is integrated to ``AFTER_IMPACT_S`` past its own impact.
    """
    return predict_many(data, [(params, values)], mechanism, signals, n_sub)[0]


def trial_draws(mechanisms, values: dict | None, data: list[ConditionData]) -> int:
    """Return the trials per condition a prediction averages: ``DRAWS`` if stochastic, else 1."""
    if any(is_stochastic(m, values or {}, data[0].condition) for m in mechanisms):
        return DRAWS
    return 1


def predict_many(data: list[ConditionData], points, mechanism=None, signals=SIGNALS,
                 n_sub: int = PREDICT_N_SUB) -> list[list[Prediction]]:
    """
    ``predict`` at several parameter points in one batch of the kernel (one list per point).

    ``points``: (registry vector, mechanism values) pairs.  A finite-difference Jacobian
    evaluates all its columns in one call: the batch fills the kernel's SIMD lanes and
    threads, where one point's dozen conditions leave most of them idle.

    A stochastic mechanism (``hooks.is_stochastic``) is predicted as the expectation over
    trials: each condition is the mean of ``hooks.DRAWS`` trials, draw ``i`` of condition ``c``
    being trial ``c * DRAWS + i`` of synthesis's hooks with the generators of
    ``hooks.DRAWS_SEED`` (the same draws at every point), held ``SYNTH_HOLD_S`` as in
    synthesis.  Without one, one trial per condition (trial and rng None), held 5 ms.
    """
    mechs = as_list(mechanism)
    t_max = max(cd.t_s[-1] for cd in data) + 1e-3
    dt = float(data[0].t_s[1] - data[0].t_s[0])
    k = trial_draws(mechs, mechanism_values(points[0][1]), data)
    seed = None if k == 1 else DRAWS_SEED
    ps = [apply_all(params, mechs, mechanism_values(all_values)) for params, all_values in points]
    vals = [all_values for _, all_values in points]
    in_hold = holds(mechs)
    run = (data, tuple(mechs), k, n_sub)
    source = kernel_twins(ps, vals)
    unique = sorted(set(source))
    # the last runs: a Jacobian at the point a step has just evaluated shares it
    runs = {j: _RECENT_RUNS.find(*run, ps[j], vals[j]) for j in unique}
    todo = [j for j in unique if runs[j] is None]
    if todo:
        trials = _run_points(data, [ps[j] for j in todo], [vals[j] for j in todo], mechs, k,
                             seed, t_max, n_sub, in_hold)
        n = len(data) * k
        runs.update({j: trials[b * n:(b + 1) * n] for b, j in enumerate(todo)})
        # not k draws (k times the memory), nor a Jacobian's batch (its columns are not
        # evaluated again)
        if k == 1 and len(todo) <= _RecentRuns.BATCH:
            for j in todo:
                _RECENT_RUNS.remember(*run, ps[j], vals[j], runs[j])
    return [[_condition_row(cd, runs[source[j]][c * k:(c + 1) * k], p, mechs,
                            mechanism_values(vals[j]), dt, signals, c * k, seed, in_hold)
             for c, cd in enumerate(data)] for j, p in enumerate(ps)]


def _run_points(data, ps, vals, mechs, k: int, seed, t_max: float, n_sub: int,
                in_hold: bool) -> list:
    """Integrate every condition at each point (``k`` draws each): the trials, point-major."""
    conds, hooks, hook_q, offsets = [], [], [], []
    for p, all_values in zip(ps, vals):
        values = mechanism_values(all_values)
        offsets.append(np.repeat(cocontraction_offsets(data, all_values), k))
        cs = release_conditions(data, p, all_values)
        hooks += [h for h in mechanism_hooks(mechs, values, cs) or [None] * len(cs)
                  for _ in range(k)]
        cs = [c for c in cs for _ in range(k)]
        conds += cs
        # plug-in state hooks: the condition means (no trial, no generator), or k draws each
        state_hook, q = batch_state_hook(mechs, values or {}, cs, seed=seed)
        hook_q.append(q)
    P = np.repeat(np.array(ps), len(data) * k, axis=0)
    # a condition's Fopeners stays inside the registry's range whatever its offset; where no
    # offset is set it is the point's own (a mechanism may set it outside that range)
    offset = np.concatenate(offsets)
    P[:, _F_OPENER] = np.where(offset != 0.0,
                               np.clip(P[:, _F_OPENER] + offset, *_F_OPENER_RANGE),
                               P[:, _F_OPENER])
    # a random or held effect starts as it did in the data: synthesis's hold
    hold_s = SYNTH_HOLD_S if k > 1 or in_hold else PRE_S + 2e-3
    trials = simulate_batch(conds, P, static_s=hold_s,
                            t_max_s=t_max, after_impact_s=AFTER_IMPACT_S, n_sub=n_sub,
                            aux_hooks=hooks if any(h is not None for h in hooks) else None,
                            kernel=finder_kernel(), state_hook=state_hook,
                            hook_q=None if state_hook is None else np.concatenate(hook_q))
    check_hooked_trials(mechs, trials)
    return trials


# Registry slots only the sensors read (``sensor_view``), never the kernel nor a mechanism's
# hooks: points that differ in these alone integrate the same trials.  A finite-difference
# Jacobian's columns of the strain gauge's time constant and the position sensor's delay
# then cost no model run (tests/test_finder_predict.py checks the kernel ignores them).
SENSOR_ONLY_SLOTS = (_TAU, _DELAY)


def kinetic_key(p: np.ndarray) -> np.ndarray:
    """Return ``p`` with the ``SENSOR_ONLY_SLOTS`` zeroed: what the kernel's run depends on."""
    q = np.array(p, dtype=np.float64)
    q[list(SENSOR_ONLY_SLOTS)] = 0.0
    return q


def kernel_twins(ps: list[np.ndarray], values: list[dict | None]) -> list[int]:
    """
    For each point, the first point whose kernel run it can share (itself if none).

    Two points share it when their mechanism values are equal and their parameter vectors
    (mechanisms applied) differ in ``SENSOR_ONLY_SLOTS`` alone.
    """
    keys = [kinetic_key(p) for p in ps]
    out, firsts = [], []
    for j, (q, v) in enumerate(zip(keys, values)):
        twin = next((i for i in firsts if _same_values(values[i], v)
                     and np.array_equal(keys[i], q)), None)
        if twin is None:
            firsts.append(j)
        out.append(j if twin is None else twin)
    return out


class _Run(NamedTuple):
    """One remembered kernel run (``_RecentRuns``): what it was run for, and its trials."""

    data: list
    data_ids: tuple
    mechs: tuple
    k: int
    n_sub: int
    p_key: np.ndarray
    values: dict
    trials: list


class _RecentRuns:
    """
    The trials of the last few kernel runs of single points or small batches, and their keys.

    A fit evaluates a step at one point, then (often) its Jacobian there: the Jacobian's
    sensor-only columns are that run again.  Fits run in lockstep (``refit.fit_many``)
    evaluate their steps as one small batch, and each then predicts its end point in full:
    that is a run of the last rounds.  The trials are the kernel's output, read only; at most
    ``CAPACITY`` points are kept, of batches of at most ``BATCH`` (a point's trials are
    ~10 MB, and a point of a batch holds its batch's output: some 100 MB in all).  Data and
    mechanisms are compared by identity (held here, so no id is reused).
    """

    CAPACITY = 10
    BATCH = 6

    def __init__(self):
        self.entries: list[_Run] = []      # oldest first

    def find(self, data, mechs, k, n_sub, p, values):
        """Return the remembered trials of the run ``p`` and ``values`` would integrate."""
        ids = tuple(map(id, data))
        key = None
        for e in reversed(self.entries):
            if not (data is e.data and ids == e.data_ids and len(mechs) == len(e.mechs)
                    and all(a is b for a, b in zip(mechs, e.mechs))
                    and (k, n_sub) == (e.k, e.n_sub) and _same_values(e.values, values)):
                continue
            key = kinetic_key(p) if key is None else key
            if np.array_equal(e.p_key, key):
                return e.trials
        return None

    def remember(self, data, mechs, k, n_sub, p, values, trials) -> None:
        """Keep the run of ``p``, dropping the oldest beyond ``CAPACITY``."""
        self.entries.append(_Run(data, tuple(map(id, data)), mechs, k, n_sub, kinetic_key(p),
                                 dict(values or {}), trials))
        del self.entries[:-self.CAPACITY]


_RECENT_RUNS = _RecentRuns()


def _same_values(a: dict | None, b: dict | None) -> bool:
    """Tell whether two points' values are equal (anything not comparable counts as unequal)."""
    a, b = a or {}, b or {}
    if a.keys() != b.keys():
        return False
    try:
        return all(bool(a[name] == b[name]) for name in a)
    except (TypeError, ValueError):
        return False


def _condition_row(cd: ConditionData, draws, p, mechs, values: dict, dt: float, signals,
                   first: int, seed, in_hold: bool) -> Prediction:
    """One condition's predicted signals on its grid: the mean over its draws (often one)."""
    force, position, pushes = [], [], []
    for i, tr in enumerate(draws):
        f_true = tr['f_output_n'].copy()
        held = tr.t < 0.0
        if in_hold:
            # the bite the model's strain gauge would read, as the data's is read
            pushes.append(held_line([tr.t[held]], [f_true[held]])[0] - f_true[0])
        # before the release the bite is the subject's (the data's held line), in true force
        f_true[held] = true_force(cd.hold_force(tr.t[held]), p)
        f_s, x_s = sensor_view(tr.t, f_true, tr['lower_bar_position_m'], p, dt)
        f_s, x_s = apply_sensors(mechs, values, cd.condition, tr.t, f_s, x_s,
                                 trial=None if seed is None else first + i, seed=seed)
        force.append(np.interp(cd.t_s, tr.t, f_s))
        position.append(np.interp(cd.t_s, tr.t, x_s))
    one = len(draws) == 1
    x_grid = position[0] if one else np.mean(position, axis=0)
    return Prediction(force_n=force[0] if one else np.mean(force, axis=0), position_m=x_grid,
                      trial=draws[0],
                      velocity_m_s=velocity(x_grid, dt) if 'velocity_m_s' in signals else None,
                      held_push_n=float(np.mean(pushes)) if pushes else None,
                      held_push_sd_n=float(np.std(pushes, ddof=1)) if len(pushes) > 1
                      else 0.0 if pushes else None)
