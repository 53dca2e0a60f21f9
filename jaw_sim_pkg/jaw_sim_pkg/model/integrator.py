"""
Fixed-step two-stage Radau IIA (order 3, L-stable) for the stiff jaw system.

Why implicit: the force-velocity slope acting on a 20 g internal mass gives time constants
of a few microseconds, which explicit schemes must resolve.  Radau IIA damps those modes at
any step and keeps third-order accuracy on the slow motion, so the output step of 0.1 ms
needs only a couple of internal steps.  Newton iterations use a finite-difference Jacobian
formed once per step; a step that does not converge (a contact switching on, say) is redone
as smaller steps.
"""

import numpy as np

from ._jit import njit
from .dynamics import evaluate, rhs

# Radau IIA, 2 stages
_A11, _A12, _A21, _A22 = 5.0 / 12.0, -1.0 / 12.0, 3.0 / 4.0, 1.0 / 4.0
_C1, _C2 = 1.0 / 3.0, 1.0

# Newton tolerances per state component (m, m/s)
_SCALE = np.array([1e-3, 1e-1, 1e-3, 1e-1, 1e-3, 1e-1, 1e-3, 1e-1])
_NEWTON_TOL = 1e-10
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


@njit
def jacobian(t, y, p, aux, f0, jac):
    """Forward-difference Jacobian of ``rhs`` at (t, y)."""
    n = y.shape[0]
    yp = y.copy()
    fp = np.empty(n)
    for j in range(n):
        dyj = 1.5e-8 * max(abs(y[j]), _SCALE[j])
        yp[j] = y[j] + dyj
        rhs(t, yp, p, aux, fp)
        for i in range(n):
            jac[i, j] = (fp[i] - f0[i]) / dyj
        yp[j] = y[j]


@njit
def radau_step(t, y, h, p, aux, y_new):
    """One Radau IIA step of size ``h`` from (t, y) into ``y_new``; False if Newton failed."""
    n = y.shape[0]
    f0 = np.empty(n)
    rhs(t, y, p, aux, f0)
    jac = np.empty((n, n))
    jacobian(t, y, p, aux, f0, jac)
    m = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for j in range(n):
            m[i, j] = -h * _A11 * jac[i, j]
            m[i, n + j] = -h * _A12 * jac[i, j]
            m[n + i, j] = -h * _A21 * jac[i, j]
            m[n + i, n + j] = -h * _A22 * jac[i, j]
        m[i, i] += 1.0
        m[n + i, n + i] += 1.0
    piv = np.empty(2 * n, dtype=np.int64)
    if not _lu_factor(m, piv):
        return False
    # initial guess from the explicit slope
    z = np.empty(2 * n)
    for i in range(n):
        z[i] = _C1 * h * f0[i]
        z[n + i] = _C2 * h * f0[i]
    y1 = np.empty(n)
    y2 = np.empty(n)
    f1 = np.empty(n)
    f2 = np.empty(n)
    g = np.empty(2 * n)
    for _ in range(_NEWTON_MAXITER):
        for i in range(n):
            y1[i] = y[i] + z[i]
            y2[i] = y[i] + z[n + i]
        rhs(t + _C1 * h, y1, p, aux, f1)
        rhs(t + _C2 * h, y2, p, aux, f2)
        for i in range(n):
            g[i] = -(z[i] - h * (_A11 * f1[i] + _A12 * f2[i]))
            g[n + i] = -(z[n + i] - h * (_A21 * f1[i] + _A22 * f2[i]))
        _lu_solve(m, piv, g)
        err = 0.0
        for i in range(2 * n):
            z[i] += g[i]
            e = abs(g[i]) / _SCALE[i % n]
            if e > err:
                err = e
        if err < _NEWTON_TOL:
            for i in range(n):
                y_new[i] = y[i] + z[n + i]
            return True
    return False


@njit
def advance(t, y, h, p, aux, y_new):
    """Advance by ``h``, splitting into up to 64 sub-steps where Newton does not converge."""
    for level in range(7):
        k = 1 << level
        hk = h / k
        ycur = y.copy()
        ok = True
        for i in range(k):
            if not radau_step(t + i * hk, ycur, hk, p, aux, y_new):
                ok = False
                break
            ycur[:] = y_new
        if ok:
            return True
    return False


@njit
def step_block(t, y, dt, n_steps, n_sub, p, aux, out):
    """
    Advance ``n_steps`` output steps of ``dt`` (each as ``n_sub`` internal steps).

    Writes the channels after each output step into ``out[i]``; updates ``y`` in place and
    returns the final time.  The rig's simulator node calls this once per block.
    """
    y_new = np.empty(y.shape[0])
    dy = np.empty(y.shape[0])
    h = dt / n_sub
    for i in range(n_steps):
        for s in range(n_sub):
            if not advance(t, y, h, p, aux, y_new):
                raise RuntimeError('integration failed to converge')
            y[:] = y_new
            t = t + h
        evaluate(t, y, p, aux, dy, out[i])
    return t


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
