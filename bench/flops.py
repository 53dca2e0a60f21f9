"""
Baseline (c): the flop limit, i.e. rhs flops x rhs evaluations at the machine's rate.

Three parts:

* ``RHS_COST``: the cost of one evaluation of ``model.dynamics.rhs`` on the paper's model
  path, counted by hand from the source (table below);
* ``count_evaluations``: a counting run of the very same integration (``simulate._run``
  and the integrator's containers from their pure-Python bodies, ``model.interpreted``)
  with a counting wrapper around the compiled rhs (``integrator.f``) and output rows
  (``integrator.record``); it is checked to give the same impact velocities as the
  compiled run;
* ``machine_rates``: the single-core rate of this machine for multiply/add (a BLAS dot
  product, and a numba multiply-add loop without SIMD reductions) and the time per call of
  exp, pow and sin in a numba loop.

The limit then is ``evaluations x (flops / rate + exps t_exp + pows t_pow + sins t_sin)``
(the "strict" variant counts each exp, pow and sin as ``TRANSCENDENTAL_FLOPS`` flops at the
flop rate instead of its measured libm time): only the right-hand side, nothing of the
integrator's own work (its 16 x 16 LU per new Jacobian and the Newton updates,
``LINEAR_ALGEBRA_FLOPS`` below, are reported apart).

Flop count of one rhs evaluation (``dynamics.evaluate``), counted from the source: +, -, *,
/ count 1 each; negation, abs, comparisons, loads and stores count 0; exp, pow (``**``) and
sin are counted apart.  Paper's model: every mechanism parameter 0, no ablation, no tables.

==========================================  ============  ============
part                                         released      held
==========================================  ============  ============
evaluate itself: t_rel 1 (released only),    26            23
muscle lengths and velocities 9,
suspension 6, mandible 4, internal masses
2 + 2, lower bar 2 (released only)
closer fibre: ln 1, force-length 2 (+2 pow   19 + 2 exp    19 + 2 exp
+1 exp), u 1, force-velocity concentric 4,   + 2 pow       + 2 pow
iso/active 3, dl 2, passive 5 (+1 exp),
sum 1
opener fibre: as the closer, but eccentric   21 + 1 exp    15 + 1 exp
force-velocity 10 and below the passive      + 2 pow       + 2 pow
slack length (passive 1: Fmax x 0)
two tendinous sheets: strain 3, elastic 5    20 + 4 exp    20 + 4 exp
(+2 exp), damping 2; each
device (released only): t_rel 1, magnet 3    15 + 2 exp    0
(+1 exp), vibration 7 (+1 exp, +1 sin),      + 1 sin
end-stop penetration 1, sum 3
==========================================  ============  ============

Released: 101 flops + 9 exp + 4 pow + 1 sin; held (static phase): 77 flops + 7 exp + 4 pow.
While held the fibres do not move, so both force-velocity factors take the concentric branch
at u = 0.  The end-stop contact (pen > 0: 6 flops, 1 pow) is not reached before the impact
and is not counted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import os
import subprocess
import sys
import time

import numba
import numpy as np

from jaw_sim_pkg.model import layout as L
from jaw_sim_pkg.model.interpreted import interpreted
from jaw_sim_pkg.model.equilibrium import static_state
from jaw_sim_pkg.model.parameters import defaults

# the module, not the function ``model.simulate`` that the package exports under its name
sim_mod = importlib.import_module('jaw_sim_pkg.model.simulate')


@dataclasses.dataclass(frozen=True)
class Cost:
    """Operations of one rhs evaluation."""

    flops: int
    exp: int
    pow: int
    sin: int


RHS_COST = {'released': Cost(101, 9, 4, 1), 'held': Cost(77, 7, 4, 0)}
TRANSCENDENTAL_FLOPS = 20   # a vectorized polynomial exp/pow/sin, for the strict limit
# integrator work that is *not* rhs: LU of the 16 x 16 Newton matrix (2/3 n^3) and forming it
# (4 x 64 products), once per new Jacobian, and per Newton iteration two triangular solves
# (2 n^2) plus the residual (6 per stage component); reported, not part of the limit
LINEAR_ALGEBRA_FLOPS = {'per_lu': int(2 * 16 ** 3 / 3) + 4 * 64, 'per_newton': 2 * 16 ** 2 + 96}


# --- counting run -----------------------------------------------------------------------------
@dataclasses.dataclass
class Counts:
    """Evaluations counted in one run of trials."""

    rhs_released: int = 0
    rhs_held: int = 0
    evaluate_released: int = 0  # output rows (each an rhs plus the recorded channels)
    evaluate_held: int = 0
    radau_steps: int = 0
    newton_iterations: int = 0
    jacobians: int = 0
    impact_velocities_m_s: tuple = ()

    @property
    def rhs(self) -> int:
        return self.rhs_released + self.rhs_held

    def add(self, other: 'Counts') -> 'Counts':
        a, b = dataclasses.asdict(self), dataclasses.asdict(other)
        return Counts(**{k: a[k] + b[k] for k in a})


@contextlib.contextmanager
def _counting(counts: Counts):
    """Run the kernel from its Python bodies (``model.interpreted``) around a counting rhs."""
    n_jac = [0, 0]          # Jacobians, and the rhs evaluations they took

    def f(f_c):
        def counted(t, y, p, aux, dy, obs, tmp):
            if aux[L.RELEASED] > 0.5:
                counts.rhs_released += 1
            else:
                counts.rhs_held += 1
            f_c(t, y, p, aux, dy, obs, tmp)
        return counted

    def record(record_c):
        def counted(t, y, p, aux, ws, obs):
            if aux[L.RELEASED] > 0.5:
                counts.evaluate_released += 1
            else:
                counts.evaluate_held += 1
            record_c(t, y, p, aux, ws, obs)
        return counted

    def jacobian(jac_py):
        def counted(t, y, p, aux, ws):
            n_jac[0] += 1
            before = counts.rhs
            jac_py(t, y, p, aux, ws)
            n_jac[1] += counts.rhs - before
        return counted

    def radau_step(step_py):
        def counted(t, y, h, p, aux, y_new, ws):
            counts.radau_steps += 1
            before, jac_before = counts.rhs, n_jac[1]
            ok = step_py(t, y, h, p, aux, y_new, ws)
            # 2 rhs per Newton iteration; the rest were the Jacobians'
            counts.newton_iterations += (counts.rhs - before - (n_jac[1] - jac_before)) // 2
            return ok
        return counted

    try:
        with interpreted({'f': f, 'record': record, 'jacobian': jacobian,
                          'radau_step': radau_step}):
            yield counts
    finally:
        counts.jacobians += n_jac[0]


def count_evaluations(conditions, params=None, *, static_s=0.005, after_impact_s=0.0,
                      t_max_s=0.2) -> Counts:
    """
    Count rhs evaluations of ``model.simulate_batch(conditions, ...)`` trial by trial.

    Same setup as ``simulate_batch`` (static state, rows, output step, internal steps); the
    compiled ``_run`` is replaced by its Python body for the duration of the call.
    """
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    total = Counts()
    n_static = int(round(static_s / sim_mod.DT_S))
    rows = sim_mod._n_rows(static_s, t_max_s, sim_mod.DT_S)
    for cond in conditions:
        y, aux = static_state(p, cond)
        out = np.full((rows, L.N_CHANNELS), np.nan)
        summary = np.zeros(4)
        one = Counts()
        with _counting(one):
            sim_mod._run.py_func(p, aux, y, sim_mod.DT_S, sim_mod.N_SUB, n_static,
                                 after_impact_s, t_max_s, out, summary)
        one.impact_velocities_m_s = (float(summary[2]),)
        total = total.add(one)
    return total


def limit_s(counts: Counts, rates: dict, transcendental_flops: float | None = None) -> float:
    """
    Return the time [s] the counted rhs evaluations take at the measured rates.

    exp, pow and sin take their measured time per call (this machine's libm, as numba calls
    it), or, with ``transcendental_flops``, count as that many flops each at the flop rate
    (what a vectorized polynomial implementation would cost; numpy here has none faster).
    """
    total = 0.0
    # an output row is one rhs evaluation too (the recorded channels are only stores)
    for phase, n in (('released', counts.rhs_released + counts.evaluate_released),
                     ('held', counts.rhs_held + counts.evaluate_held)):
        c = RHS_COST[phase]
        if transcendental_flops is None:
            per = (c.flops / rates['flop_per_s'] + c.exp * rates['exp_s']
                   + c.pow * rates['pow_s'] + c.sin * rates['sin_s'])
        else:
            per = (c.flops + transcendental_flops * (c.exp + c.pow + c.sin)) / rates['flop_per_s']
        total += n * per
    return total


# --- machine rates ----------------------------------------------------------------------------
@numba.njit(cache=True)
def _muladd(x, a, b, reps):
    """Apply x <- x a + b (2 flops) ``reps`` times to every element of ``x``."""
    for _ in range(reps):
        for i in range(x.shape[0]):
            x[i] = x[i] * a + b


@numba.njit(cache=True)
def _exp_loop(x, out):
    for i in range(x.shape[0]):
        out[i] = np.exp(x[i])


@numba.njit(cache=True)
def _pow_loop(x, out):
    for i in range(x.shape[0]):
        out[i] = x[i] ** 0.545


@numba.njit(cache=True)
def _sin_loop(x, out):
    for i in range(x.shape[0]):
        out[i] = np.sin(x[i])


def _best_of(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _dot_rate_single_thread(repeats=7) -> float:
    """Flop/s of a BLAS matrix product on one thread (run in a child process)."""
    code = ('import time, numpy as np\n'
            'a = np.random.default_rng(0).random((200, 200)); b = a.copy(); c = a @ b\n'
            'best = 1e9\n'
            f'for _ in range({repeats}):\n'
            '    t = time.perf_counter()\n'
            '    for _ in range(20): c = a @ b\n'
            '    best = min(best, time.perf_counter() - t)\n'
            'print(20 * 2 * 200 ** 3 / best)\n')
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1', MKL_NUM_THREADS='1')
    out = subprocess.run([sys.executable, '-c', code], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip())


def machine_rates(repeats=7) -> dict:
    """
    Measure this machine's single-core rates (the best of ``repeats``, i.e. least disturbed).

    ``flop_per_s`` is the faster of the BLAS product (SIMD, fused multiply-add) and the
    numba multiply-add loop; ``scalar_flop_per_s`` is one dependent multiply-add chain, the
    rate of scalar code like the rhs; ``*_s`` are seconds per call of exp, pow and sin.
    """
    x = np.random.default_rng(0).random(2048)
    reps = 2000
    _muladd(x.copy(), 0.999, 1e-3, 1)
    muladd_rate = 2 * reps * x.size / _best_of(lambda: _muladd(x, 0.999, 1e-3, reps), repeats)
    one = np.ones(1)
    n_chain = 2_000_000
    scalar_rate = 2 * n_chain / _best_of(lambda: _muladd(one, 0.999, 1e-3, n_chain), repeats)
    dot_rate = _dot_rate_single_thread(repeats)
    out = np.empty_like(x)
    y = np.random.default_rng(1).uniform(-5.0, 5.0, 200_000)
    outy = np.empty_like(y)
    z = np.abs(y) + 0.1
    _exp_loop(y[:2], outy[:2])
    _pow_loop(z[:2], outy[:2])
    _sin_loop(y[:2], outy[:2])
    del out
    return {
        'dot_flop_per_s': dot_rate, 'muladd_flop_per_s': muladd_rate,
        'flop_per_s': max(dot_rate, muladd_rate), 'scalar_flop_per_s': scalar_rate,
        'exp_s': _best_of(lambda: _exp_loop(y, outy), repeats) / y.size,
        'pow_s': _best_of(lambda: _pow_loop(z, outy), repeats) / y.size,
        'sin_s': _best_of(lambda: _sin_loop(y, outy), repeats) / y.size,
    }
