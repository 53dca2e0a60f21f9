"""
Fixed-step two-stage Radau IIA (order 3, L-stable) for the stiff jaw system.

Why implicit: the force-velocity slope acting on a 20 g internal mass gives time constants
of a few microseconds, which explicit schemes must resolve.  Radau IIA damps those modes at
any step and keeps third-order accuracy on the slow motion, so the output step of 0.1 ms
needs only a couple of internal steps.

The stage equations are solved by simplified Newton iterations, as in Hairer and Wanner's
RADAU5: the finite-difference Jacobian and the LU factors of the Newton matrix are kept from
step to step and formed again only when the iterations converge slowly or fail, and each step
starts from the previous step's collocation polynomial extrapolated.  Only the convergence
speed depends on how fresh the Jacobian is; every step is solved to the same tolerance.  A
step that does not converge even with a fresh Jacobian (a contact switching on, say) is redone
as smaller steps.  The scratch arrays and this reuse state live in a workspace, one per trial.
"""

import enum
from collections import namedtuple

import numpy as np

from ._jit import njit, njit_inline
from . import layout as L
from .dynamics import evaluate_into


class Status(enum.IntEnum):
    """How an integration ended; the compiled kernels return its value (numba: an int)."""

    OK = 0
    NOT_CONVERGED = 1     # Newton did not converge, even with the step split 64 times


_OK, _NOT_CONVERGED = int(Status.OK), int(Status.NOT_CONVERGED)
# a step whose Newton iterations fail is split in 2, 4, ... 2**SPLIT_LEVELS sub-steps
SPLIT_LEVELS = 6


class IntegrationError(RuntimeError):
    """An integration that stopped; the message says when (t), with which step (h), and why."""


# Radau IIA, 2 stages
_A11, _A12, _A21, _A22 = 5.0 / 12.0, -1.0 / 12.0, 3.0 / 4.0, 1.0 / 4.0
_C1, _C2 = 1.0 / 3.0, 1.0

# Newton tolerances per state component (m, m/s)
_SCALE = np.array([1e-3, 1e-1, 1e-3, 1e-1, 1e-3, 1e-1, 1e-3, 1e-1])
# Newton stops when the error left is below ATOL x scale + RTOL x |stage increment| in every
# component: relative to the step's own change while the jaw moves (1e-6 of it, some 1000
# times below the step's truncation error), absolute near rest, where a held bite must not
# drift on the Newton residual
_NEWTON_ATOL = 1e-11
_NEWTON_RTOL = 1e-6
_NEWTON_MAXITER = 12


@njit
def _lu_factor(a, piv):
    n = a.shape[0]
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        piv[k] = m
        if m != k:
            for j in range(n):
                a[k, j], a[m, j] = a[m, j], a[k, j]
        if a[k, k] == 0.0:
            return False
        for i in range(k + 1, n):
            a[i, k] /= a[k, k]
            f = a[i, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]
    return True


@njit
def _lu_solve(lu, piv, b):
    n = lu.shape[0]
    for k in range(n):
        m = piv[k]
        if m != k:
            b[k], b[m] = b[m], b[k]
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= lu[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * b[j]
        b[i] = s / lu[i, i]


# One trial's scratch arrays and reuse state, by name (numba compiles a named tuple as a
# tuple: the names cost nothing at run time).  n = number of states.
Workspace = namedtuple('Workspace', (
    'jac',     # n x n: the rhs's finite-difference Jacobian
    'lu',      # 2n x 2n: LU factors of the Newton matrix (in place of the matrix)
    'piv',     # 2n: their row exchanges
    'z',       # 2n: stage increments (z1, z2), the next step's predictor after a step
    'y1',      # n: stage states y + z1, y + z2
    'y2',
    'f1',      # n: the rhs at the stages
    'f2',
    'g',       # 2n: Newton residual, then the Newton increment
    'f0',      # n: the rhs at the step's start (valid at time flags[_W_F0_AT])
    'yp',      # n: perturbed state and its rhs (the Jacobian's differences)
    'fp',
    'obs',     # recorded channels (layout.N_CHANNELS): the rhs's scratch
    'tmp',     # 5 floats: the rhs's scratch
    'ycur',    # n: the state between the sub-steps of ``advance``
    'flags',   # 5 floats, the reuse state: slots _W_JAC_OK ... _W_F0_AT below
))
# the reuse state's slots in Workspace.flags: Jacobian valid (1.0) or not, step size of the
# LU (nan: none), step size of the predictor in z (nan: none), the last step's Newton error
# factor eta = theta / (1 - theta), the time at which f0 holds the rhs of the current state
# (nan: none; see ``record``)
_W_JAC_OK, _W_LU_H, _W_PRED_H, _W_ETA, _W_F0_AT = 0, 1, 2, 3, 4
# form a new Jacobian for the next step when a step needed more iterations than this
_REFRESH_ITERATIONS = 4
# an iteration whose increment shrinks by less than this factor is taken as divergence
_DIVERGENCE_RATE = 0.9
# with a kept Jacobian, a rate above this means it is stale: form a new one and go on from
# the current iterate rather than iterate slowly
_STALE_RATE = 0.1


@njit
def workspace(n):
    """Return the ``Workspace`` of one trial's integration (allocated once, not per step)."""
    st = np.empty(5)
    st[_W_JAC_OK] = 0.0
    st[_W_LU_H] = np.nan
    st[_W_PRED_H] = np.nan
    st[_W_ETA] = 1.0
    st[_W_F0_AT] = np.nan
    return Workspace(np.empty((n, n)), np.empty((2 * n, 2 * n)),
                     np.empty(2 * n, dtype=np.int64), np.zeros(2 * n), np.empty(n),
                     np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n), np.empty(n),
                     np.empty(n), np.empty(n), np.empty(L.N_CHANNELS), np.empty(5),
                     np.empty(n), st)


@njit
def invalidate(ws):
    """Forget the Jacobian and the predictor (after the equations changed, e.g. the release)."""
    st = ws.flags
    st[_W_JAC_OK] = 0.0
    st[_W_LU_H] = np.nan
    st[_W_PRED_H] = np.nan
    st[_W_F0_AT] = np.nan


@njit_inline
def record(t, y, p, aux, ws, obs):
    """
    Evaluate the recorded channels at (t, y) into ``obs``, keeping the rhs as f0.

    A Jacobian formed at the next step's start (t, y) then needs no rhs of its own.
    """
    evaluate_into(t, y, p, aux, ws.f0, obs, ws.tmp)
    ws.flags[_W_F0_AT] = t


@njit_inline
def f(t, y, p, aux, dy, obs, tmp):
    """Right-hand side into ``dy`` with scratch ``obs`` and ``tmp``: the integrator's one call."""
    evaluate_into(t, y, p, aux, dy, obs, tmp)


@njit
def jacobian(t, y, p, aux, ws):
    """Forward-difference Jacobian of the rhs at (t, y) into the workspace; f(t, y) into f0."""
    jac, f0, yp, fp, obs, tmp = ws.jac, ws.f0, ws.yp, ws.fp, ws.obs, ws.tmp
    n = y.shape[0]
    if ws.flags[_W_F0_AT] != t:       # else ``record`` left f(t, y) there
        f(t, y, p, aux, f0, obs, tmp)
        # only ``record`` vouches for f0: at this time a sub-step of another level may stand
        # at another state
        ws.flags[_W_F0_AT] = np.nan
    for j in range(n):
        yp[j] = y[j]
    for j in range(n):
        dyj = 1.5e-8 * max(abs(y[j]), _SCALE[j])
        yp[j] = y[j] + dyj
        f(t, yp, p, aux, fp, obs, tmp)
        for i in range(n):
            jac[i, j] = (fp[i] - f0[i]) / dyj
        yp[j] = y[j]


@njit
def _newton_matrix(h, jac, m, piv):
    """Form I - h (A kron jac) into ``m`` and LU-factor it in place; False if singular."""
    n = jac.shape[0]
    for i in range(n):
        for j in range(n):
            m[i, j] = -h * _A11 * jac[i, j]
            m[i, n + j] = -h * _A12 * jac[i, j]
            m[n + i, j] = -h * _A21 * jac[i, j]
            m[n + i, n + j] = -h * _A22 * jac[i, j]
        m[i, i] += 1.0
        m[n + i, n + i] += 1.0
    return _lu_factor(m, piv)


# the stage polynomial through (0, 0), (c1, z1), (1, z2), evaluated at 1 + c1 and 1 + c2 = 2,
# minus z2: the next step's starting increments, z_next = P z  (Lagrange weights)
_P11 = (1.0 + _C1) * _C1 / (_C1 * (_C1 - 1.0))             # z1 -> z1_next
_P12 = (1.0 + _C1) * (1.0 + _C1 - _C1) / (1.0 - _C1) - 1.0  # z2 -> z1_next
_P21 = 2.0 * 1.0 / (_C1 * (_C1 - 1.0))                     # z1 -> z2_next
_P22 = 2.0 * (2.0 - _C1) / (1.0 - _C1) - 1.0               # z2 -> z2_next


@njit_inline
def _solve_collocation(t, y, h, p, aux, ws, fresh, eta):
    """
    Simplified Newton iterations on the stage equations, from the increments in ``ws.z``.

    The Newton matrix's LU factors are in ``ws.lu``; ``fresh`` says whether its Jacobian was
    formed at this step; ``eta`` is the error factor the previous step left.  Returns
    (converged, iters, eta, slow): ``slow`` when a kept Jacobian converged too slowly (stale,
    the iterate in ``ws.z`` is worth going on from), else a failure is a divergence.
    """
    m, piv, z, y1, y2, f1, f2, g = ws.lu, ws.piv, ws.z, ws.y1, ws.y2, ws.f1, ws.f2, ws.g
    obs, tmp = ws.obs, ws.tmp
    n = y.shape[0]
    converged = False
    slow = False
    prev = np.inf
    iters = 0
    for _ in range(_NEWTON_MAXITER):
        iters += 1
        for i in range(n):
            y1[i] = y[i] + z[i]
            y2[i] = y[i] + z[n + i]
        f(t + _C1 * h, y1, p, aux, f1, obs, tmp)
        f(t + _C2 * h, y2, p, aux, f2, obs, tmp)
        for i in range(n):
            g[i] = -(z[i] - h * (_A11 * f1[i] + _A12 * f2[i]))
            g[n + i] = -(z[n + i] - h * (_A21 * f1[i] + _A22 * f2[i]))
        _lu_solve(m, piv, g)
        err = 0.0
        for i in range(2 * n):
            z[i] += g[i]
            e = abs(g[i]) / (_NEWTON_ATOL * _SCALE[i % n] + _NEWTON_RTOL * abs(z[i]))
            # not (e <= err): a NaN increment makes err NaN (caught below); with
            # e > err it was skipped and a NaN step could pass as converged
            if not e <= err:
                err = e
        if not np.isfinite(err):
            break
        if iters > 1:
            theta = err / prev
            if theta > _DIVERGENCE_RATE:
                break
            if not fresh and theta > _STALE_RATE:
                slow = True
                break
            eta = theta / (1.0 - theta)
        if (iters > 1 and eta * err < 1.0) or err < 1e-3:
            converged = True
            break
        prev = err
    return converged, iters, eta, slow


@njit
def radau_step(t, y, h, p, aux, y_new, ws):
    """One Radau IIA step of size ``h`` from (t, y) into ``y_new``; False if Newton failed."""
    m, piv, z, f0 = ws.lu, ws.piv, ws.z, ws.f0
    st = ws.flags
    n = y.shape[0]
    for _attempt in range(2):
        fresh = st[_W_JAC_OK] == 0.0
        if fresh:
            jacobian(t, y, p, aux, ws)
            st[_W_JAC_OK] = 1.0
            st[_W_LU_H] = np.nan
        if st[_W_LU_H] != h:
            if not _newton_matrix(h, ws.jac, m, piv):
                st[_W_JAC_OK] = 0.0
                st[_W_PRED_H] = np.nan
                return False
            st[_W_LU_H] = h
        if st[_W_PRED_H] != h:
            if fresh:
                # no history: start from the explicit slope
                for i in range(n):
                    z[i] = _C1 * h * f0[i]
                    z[n + i] = _C2 * h * f0[i]
            else:
                for i in range(2 * n):
                    z[i] = 0.0
        # stop when the error left, estimated from the contraction rate theta as
        # eta |increment| with eta = theta / (1 - theta), is below the tolerance (RADAU5's test)
        eta = max(st[_W_ETA], 1e-16) ** 0.8
        converged, iters, eta, slow = _solve_collocation(t, y, h, p, aux, ws, fresh, eta)
        if converged:
            for i in range(n):
                y_new[i] = y[i] + z[n + i]
            # extrapolate the stage polynomial: the next step's first guess
            for i in range(n):
                z1, z2 = z[i], z[n + i]
                z[i] = _P11 * z1 + _P12 * z2
                z[n + i] = _P21 * z1 + _P22 * z2
            st[_W_PRED_H] = h
            st[_W_ETA] = eta
            if iters > _REFRESH_ITERATIONS:
                st[_W_JAC_OK] = 0.0
            return True
        if not slow:
            st[_W_PRED_H] = np.nan      # diverged: start the retry afresh
        if fresh:
            break
        st[_W_JAC_OK] = 0.0        # stale Jacobian: once more with a fresh one
    st[_W_JAC_OK] = 0.0
    return False


@njit
def advance(t, y, h, p, aux, y_new, ws, first_level=0):
    """
    Advance by ``h``, splitting into up to 64 sub-steps where Newton does not converge.

    ``first_level`` starts at 2**first_level sub-steps (where a switch of the equations is
    known, such as the release, and a full step would only fail first).
    """
    ycur = ws.ycur
    for level in range(first_level, SPLIT_LEVELS + 1):
        k = 1 << level
        hk = h / k
        for j in range(y.shape[0]):
            ycur[j] = y[j]
        ok = True
        for i in range(k):
            if not radau_step(t + i * hk, ycur, hk, p, aux, y_new, ws):
                ok = False
                break
            for j in range(y.shape[0]):
                ycur[j] = y_new[j]
        if ok:
            return True
    return False


@njit
def _step_block(t, y, dt, n_steps, n_sub, p, aux, out):
    """``step_block``'s kernel: (Status value, time reached, output steps done)."""
    n = y.shape[0]
    ws = workspace(n)
    y_new = np.empty(n)
    h = dt / n_sub
    for i in range(n_steps):
        for s in range(n_sub):
            if not advance(t, y, h, p, aux, y_new, ws):
                return _NOT_CONVERGED, t, i
            y[:] = y_new
            t = t + h
        record(t, y, p, aux, ws, out[i])
    return _OK, t, n_steps


def step_block(t, y, dt, n_steps, n_sub, p, aux, out, where: str = ''):
    """
    Advance ``n_steps`` output steps of ``dt`` (each as ``n_sub`` internal steps).

    Writes the channels after each output step into ``out[i]``; updates ``y`` in place and
    returns the final time.  The rig's simulator node calls this once per block (a fresh
    workspace each time: the block's device linearization is new).  Raises
    IntegrationError naming the time, the step and ``where`` (e.g. the trial) when a step
    does not converge.
    """
    status, t_end, done = _step_block(t, y, dt, n_steps, n_sub, p, aux, out)
    if status != Status.OK:
        h = dt / n_sub
        raise IntegrationError(
            f'integration failed to converge at t = {t_end:.7g} s{where} (output step '
            f'{done + 1} of {n_steps}, internal step h = {h:g} s, split down to '
            f'{h / 2 ** SPLIT_LEVELS:g} s): {Status(status).name}')
    return t_end


@njit
def hermite_crossing(x0, x1, v0, v1, h, level):
    """
    Return the fraction s in [0, 1] of a step where the cubic Hermite position crosses level.

    (x0, v0) and (x1, v1) are position and velocity at the step's ends, ``h`` its length;
    bisection to machine precision.  The offline simulation and the rig's device both time the
    impact on the end stop with it.
    """
    lo, hi = 0.0, 1.0
    for _ in range(50):
        s = 0.5 * (lo + hi)
        h00 = 2 * s ** 3 - 3 * s ** 2 + 1
        h10 = s ** 3 - 2 * s ** 2 + s
        h01 = -2 * s ** 3 + 3 * s ** 2
        h11 = s ** 3 - s ** 2
        if h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1 < level:
            lo = s
        else:
            hi = s
    return 0.5 * (lo + hi)
