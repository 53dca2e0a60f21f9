"""
Offline simulation of unloading trials: one trial, or many in one parallel call.

A trial starts from the exact static bite (``equilibrium.static_state``), holds it for
``static_s``, releases at t = 0, and runs until the lower bar (free jaw: the mandible) reaches
the travel distance, then ``after_impact_s`` more with the bar on its end stop (device only).
Output rows come every ``dt_s`` (the paper's 0.1 ms), each from ``n_sub`` internal steps.

One internal step per row is the default: the paper integrated "with time steps of 0.1 ms",
and the L-stable Radau IIA step of 0.1 ms stays within 2e-4 of a solve_ivp Radau solution at
rtol 1e-10 in impact velocity and within 4e-4 Fstart in Foutput over the 48 conditions (two
internal steps: 6e-5 and 5e-5; every claim of ``reproduce`` moves by less than 0.3 %).
"""

from __future__ import annotations

import dataclasses
import os
import time

import numba
import numpy as np

from . import layout as L
from ._jit import njit, njit_parallel
from .conditions import Condition
from .equilibrium import static_state
from .integrator import (SPLIT_LEVELS, IntegrationError, Status, advance, hermite_crossing,
                         invalidate, record, workspace)
from .parameters import INDEX, defaults

DT_S = 1e-4
# internal Radau steps per 0.1 ms output row: the model's default (see above).  Every n_sub
# and *_N_SUB in the package means this count; they differ by what they integrate (the rig:
# rig.config.RIG_N_SUB, the synthesized recordings: diagnosis.synth.SYNTH_N_SUB, the
# finder's predictions: diagnosis.predict.PREDICT_N_SUB)
N_SUB = 1
RELEASE_LEVEL = 2   # the first step after the release as 2**RELEASE_LEVEL sub-steps
# the hold is integrated only in a kernel with a state hook (``model.state_hook`` compiles a
# copy of ``_run`` with this True): without one the static bite is an exact equilibrium
_INTEGRATE_HOLD = False


@njit
def _run(p, aux, y, dt, n_sub, n_static, after_impact_s, t_max_s, out, summary):
    """Integrate one trial into ``out``; summary = (rows, t_impact, v_impact, ok)."""
    n = y.shape[0]
    free_jaw = (int(aux[L.FLAGS]) & L.FREE_JAW) != 0
    i_pos = L.MANDIBLE_POSITION if free_jaw else L.LOWER_BAR_POSITION
    i_vel = L.MANDIBLE_VELOCITY if free_jaw else L.LOWER_BAR_VELOCITY
    travel = aux[L.TRAVEL]
    y_new = np.empty(n)
    ws = workspace(n)
    h = dt / n_sub
    max_rows = out.shape[0]
    t0 = -n_static * dt
    aux[L.RELEASED] = 0.0
    record(t0, y, p, aux, ws, out[0])
    row = 1
    t_impact = np.nan
    v_impact = np.nan
    t_end = t_max_s
    ok = 1.0
    k = 0
    while row < max_rows:
        t_k = t0 + k * dt
        if k == n_static:
            aux[L.RELEASED] = 1.0
            invalidate(ws)
        if k < n_static and not _INTEGRATE_HOLD:
            # the static bite is an exact equilibrium: nothing moves until the release
            k += 1
            record(t0 + k * dt, y, p, aux, ws, out[row])
            row += 1
            continue
        for s in range(n_sub):
            ts = t_k + s * h
            # the release switches the device on: its first 0.1 ms in four sub-steps, which
            # the Newton iterations of one full step would not survive
            first = RELEASE_LEVEL if (k == n_static and s == 0) else 0
            if not advance(ts, y, h, p, aux, y_new, ws, first):
                ok = 0.0
                break
            if aux[L.RELEASED] > 0.5 and np.isnan(t_impact) and y_new[i_pos] >= travel:
                # crossing inside the sub-step: cubic Hermite in position, linear in velocity
                x0, x1, v0, v1 = y[i_pos], y_new[i_pos], y[i_vel], y_new[i_vel]
                s_ = hermite_crossing(x0, x1, v0, v1, h, travel)
                t_impact = ts + s_ * h
                v_impact = v0 + s_ * (v1 - v0)
                t_end = min(t_max_s, t_impact + (0.0 if free_jaw else after_impact_s))
            y[:] = y_new
        if ok == 0.0:
            break
        k += 1
        t_next = t0 + k * dt
        record(t_next, y, p, aux, ws, out[row])
        row += 1
        if t_next >= t_end - 1e-12:
            break
    summary[0] = row
    summary[1] = t_impact
    summary[2] = v_impact
    summary[3] = ok


@njit_parallel
def _run_batch(P, AUX, Y, dt, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM, ORDER):
    for i in numba.prange(ORDER.shape[0]):
        b = ORDER[i]
        _run(P[b], AUX[b], Y[b], dt, n_sub, n_static, after_impact_s, t_max_s, OUT[b], SUM[b])


def _round_robin(n_trials: int, n_threads: int) -> np.ndarray:
    """
    Return the trial order that deals trials to the threads' contiguous chunks in turn.

    prange gives each thread one contiguous chunk; in a condition grid the cost drifts with
    the index (lower forces and longer travels run longer), so contiguous chunks are uneven
    while dealt ones are not.
    """
    return np.concatenate([np.arange(k, n_trials, n_threads) for k in range(n_threads)])


@dataclasses.dataclass
class SimulatedTrial:
    """One simulated trial: the recorded channels and its summary numbers (SI units)."""

    condition: Condition
    # rows x layout.CHANNELS; from ``simulate_batch`` a view of the batch's output array
    # (the trials' rows never overlap)
    data: np.ndarray
    impact_time_s: float
    impact_velocity_m_s: float
    converged: bool
    recruitment: tuple          # (closer, opener) constant recruitment
    step_s: float = float('nan')   # the integrator's internal step, dt_s / n_sub [s]

    @property
    def status(self) -> Status:
        """Return how the integration ended (the kernels' ``integrator.Status``)."""
        return Status.OK if self.converged else Status.NOT_CONVERGED

    def check(self) -> SimulatedTrial:
        """Return the trial, or raise IntegrationError naming when, with which step and where."""
        if self.status != Status.OK:
            raise IntegrationError(
                f'integration failed to converge after t = {self.t[-1]:.7g} s in condition '
                f'{self.condition.label} (internal step h = {self.step_s:g} s, split down to '
                f'{self.step_s / 2 ** SPLIT_LEVELS:g} s): {self.status.name}')
        return self

    def __getitem__(self, channel: str) -> np.ndarray:
        return self.data[:, L.CH[channel]]

    @property
    def t(self) -> np.ndarray:
        return self.data[:, 0]

    def at(self, channel: str, t_s: float) -> float:
        """Channel value interpolated at time ``t_s`` (s from release)."""
        return float(np.interp(t_s, self.t, self[channel]))

    def value_at_impact(self, channel: str) -> float:
        return self.at(channel, self.impact_time_s)


def _n_rows(static_s, t_max_s, dt):
    return int(round(static_s / dt)) + int(np.ceil(t_max_s / dt)) + 2


KERNELS = ('scalar', 'simd')     # simd: model.simd, all trials of a batch in SIMD lanes
KERNEL_ENV = 'JAW_SIM_KERNEL'   # the default kernel when ``kernel`` is not given
_SIMD_UNKNOWN = [INDEX['tendon_linear_fraction'], INDEX['device_magnet_gap']]


def resolve_kernel(kernel=None, default: str = 'scalar') -> str:
    """Return ``kernel``, else JAW_SIM_KERNEL, else ``default``; ValueError naming a bad one."""
    k = os.environ.get(KERNEL_ENV) or default if kernel is None else kernel
    if k not in KERNELS:
        src = f'{KERNEL_ENV}={k!r}' if kernel is None else f'kernel={k!r}'
        raise ValueError(f'{src} is not a kernel; allowed: {", ".join(KERNELS)}')
    return k


def simulate_batch(conditions, params=None, *, static_s=0.005, after_impact_s=0.010,
                   t_max_s=0.2, dt_s=DT_S, n_sub=N_SUB, aux_hooks=None,
                   kernel=None, state_hook=None, hook_q=None) -> list[SimulatedTrial]:
    """
    Simulate many trials in one parallel call.

    ``params`` is one parameter vector for all trials or an array (n_trials x n_params).
    ``aux_hooks``, one callable or None per trial, may edit a trial's auxiliary vector after
    the static equilibrium is set (the plug-in mechanisms' time tables).
    ``kernel`` 'scalar' (the reference) or 'simd' (``model.simd``, the same integration with
    one SIMD lane per trial); default: the environment variable JAW_SIM_KERNEL, else scalar.
    ``state_hook``: a compiled plug-in hook (``model.state_hook``), with ``hook_q`` its
    numbers per trial (n_trials x n); the hold is then integrated, and the batch runs on the
    scalar kernel whatever ``kernel`` says (the SIMD kernel has no hooks).
    Raises ConditionError (a ValueError) for a condition the model cannot hold.
    """
    kernel = resolve_kernel(kernel)
    conditions = list(conditions)
    nb = len(conditions)
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    P = np.array(np.broadcast_to(p, (nb, p.shape[-1])), dtype=np.float64)
    if state_hook is not None:
        from . import state_hook as hooked    # local: state_hook imports this module
        P = np.ascontiguousarray(P)     # one compiled layout for the hooked kernel
        Q = np.asarray(hook_q, dtype=np.float64).reshape(nb, -1)
        AUX = np.zeros((nb, hooked.aux_size(Q.shape[1])))
        for b in range(nb):
            hooked.set_q(AUX[b], Q[b])
    else:
        AUX = np.empty((nb, L.N_AUX))
    Y = np.empty((nb, L.N_STATE))
    for b, c in enumerate(conditions):
        Y[b], AUX[b, :L.N_AUX] = static_state(P[b], c)
        if aux_hooks is not None and aux_hooks[b] is not None:
            aux_hooks[b](AUX[b])
    n_static = int(round(static_s / dt_s))
    rows = _n_rows(static_s, t_max_s, dt_s)
    OUT = np.empty((nb, rows, L.N_CHANNELS))   # only the rows a trial writes are read
    SUM = np.zeros((nb, 4))
    recruit = AUX[:, [L.CLOSER_RECRUITMENT, L.OPENER_RECRUITMENT]].copy()
    run, run_batch = _run, _run_batch
    if state_hook is not None:
        kernel = 'scalar'
        run, run_batch = hooked.kernels(state_hook)
    if kernel == 'simd':
        from . import simd     # local: simd imports this module
        # laws the SIMD kernel does not have yet (the tendon's linear share, the magnet's
        # gap): the reference kernel computes the trials that use them
        scalar = np.any(P[:, _SIMD_UNKNOWN] != 0.0, axis=1)
        simd.run_batch(P, AUX, Y, dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM,
                       np.flatnonzero(~scalar))
        if scalar.any():
            idx = np.flatnonzero(scalar)
            _run_batch(P, AUX, Y, dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM,
                       idx[_round_robin(len(idx), numba.get_num_threads())])
    elif nb == 1:   # one trial: the parallel loop's thread start-up would cost more than it gives
        run(P[0], AUX[0], Y[0], dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT[0], SUM[0])
    elif run_batch is None:
        hooked.run_threads(run, P, AUX, Y, dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT,
                           SUM, _round_robin(nb, numba.get_num_threads()))
    else:
        run_batch(P, AUX, Y, dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM,
                  _round_robin(nb, numba.get_num_threads()))
    trials = []
    for b, c in enumerate(conditions):
        n = int(SUM[b, 0])
        # a view, not a copy: a copy of the rows into fresh pages costs some 150 us per trial
        # (bench/kernel_profile.py); the rows past n are never written, and their untouched
        # pages take no memory
        trials.append(SimulatedTrial(c, OUT[b, :n], float(SUM[b, 1]), float(SUM[b, 2]),
                                     bool(SUM[b, 3] > 0.5),
                                     (float(recruit[b, 0]), float(recruit[b, 1])),
                                     dt_s / n_sub))
    return trials


def simulate(condition: Condition, params=None, **kw) -> SimulatedTrial:
    """Simulate one trial (see ``simulate_batch`` for the keywords)."""
    return simulate_batch([condition], params, **kw)[0]


def warm_kernels() -> float:
    """
    Compile both kernels (or load them from numba's cache) with one short trial each.

    In a fresh checkout numba compiles the SIMD kernel on its first call, about a minute and
    more than two on a loaded machine: `make test` runs this before pytest, so that the
    compilation does not land inside the first test that simulates (each test has 120 s).
    It is also what the child runs that compiles the SIMD kernel into the cache
    (``simd._load_from_cache``).  Returns the wall seconds it took.
    """
    t0 = time.perf_counter()
    for kernel in ('scalar', 'simd'):
        simulate_batch([Condition(40.0, 0.0245, 0.0037)], defaults()[None, :], static_s=0.005,
                       t_max_s=0.05, after_impact_s=0.01, dt_s=1e-4, kernel=kernel)
    return time.perf_counter() - t0
