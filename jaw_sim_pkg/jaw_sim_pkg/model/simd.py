"""
Trial-parallel kernel: the batch integration of ``simulate_batch`` with one SIMD lane per trial.

The scalar kernel (``integrator``, ``dynamics``, ``simulate._run``) integrates one trial at a
time, so its right-hand side is a chain of scalar exp and pow calls.  Here all trials of a
batch advance together, output row by output row, and every right-hand side evaluation is
one call of ``simd_rhs.lane`` over all trials that need it at that moment (their states
packed side by side), which LLVM vectorizes.  The algorithm per trial is the scalar one,
decision by decision, so the two agree to rounding (``tests/test_model_simd.py``: 1e-9):

1. the static bite is recorded until the release, which all trials of a batch share (t = 0);
2. per output row, each trial's ``advance`` (sub-step levels where Newton fails) and each
   ``radau_step`` (Jacobian reuse, two attempts) run as per-trial state with masks: the
   trials of a round are those still unfinished, and each round evaluates the stage
   right-hand sides of all of them in one vector call;
3. the Jacobians a round needs (per trial, when its reuse test says so) are formed together:
   9 right-hand sides per trial in one vector call; the LU factors and the Newton solves are
   per trial (``integrator._lu_factor``, ``_lu_solve``: the reference's own code);
4. impact and end of trial per trial; finished trials leave the vector;
5. a batch is split by variant (fast or general right-hand side) and dealt to numba's threads,
   one vector per thread (``run_batch``).  A trial's lanes never see another trial's numbers
   and every vector call is padded to whole vectors (``_VECTOR``), so a trial's result is
   bitwise the same whatever batch, order or thread count it runs in.

Exp, pow and sin are ``vecmath``'s (within 2 ulp of libm), not SVML: see ``vecmath`` for
why.  Fastmath here is limited to contraction, reciprocals and signed zeros (no "no-nan":
the kernel tests for nan).  Select it with ``simulate_batch(..., kernel='simd')`` or
``JAW_SIM_KERNEL=simd``.
"""

from __future__ import annotations

import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from . import layout as L
from . import simd_rhs as R
from ._jit import CHILD_ENV, compiled_by_child, njit, njit_inline
from .integrator import (_A11, _A12, _A21, _A22, _C1, _C2, _DIVERGENCE_RATE, _NEWTON_ATOL,
                         _NEWTON_MAXITER, _NEWTON_RTOL, _P11, _P12, _P21, _P22,
                         _REFRESH_ITERATIONS, _SCALE, _STALE_RATE, SPLIT_LEVELS, _lu_solve,
                         _newton_matrix, hermite_crossing)
from .simulate import RELEASE_LEVEL, simulate_batch

# vectorization wants these: contraction to FMA, reciprocals, no signed-zero care; not
# 'nnan'/'ninf' (the Newton test and the impact test read nan)
_FASTMATH = {'contract', 'arcp', 'nsz'}
vjit = numba.njit(cache=True, nogil=True, error_model='numpy', fastmath=_FASTMATH)

N = L.N_STATE
N2 = 2 * N
# LLVM runs the lane loop (``simd_rhs.lanes``) a whole vector at a time (zmm registers, 8
# doubles, on this AVX-512 machine; 4 on AVX2) and the lanes past the last whole vector in a
# scalar remainder whose rounding differs in the last bits: the same trial in two orders of
# one batch came out 3e-10 N apart.  Every call is padded to a multiple of 8 lanes with copies
# of its last lane (their results are dropped), so that a trial's result does not depend on
# which trials share its batch (``tests/test_model_simd.py`` fails without the padding), as in
# the scalar kernel.
_VECTOR = 8
# a thread's share of a batch (``run_batch``): fewer trials than this run on one thread
_MIN_THREAD_TRIALS = 2
_LEVELS = SPLIT_LEVELS + 1   # advance: up to 2**SPLIT_LEVELS sub-steps, as integrator's


@vjit
def _eval_packed(general, with_obs, m, ys, c, aux, dy, obs, w):
    """
    Evaluate m packed lanes: ys (state, t, trial) in, dy (and obs) out.

    ``c`` holds every trial's constants, gathered here by the trial in row N + 1 of ys.

    Runs in chunks of ``simd_rhs.CAP`` lanes through the flat workspace ``w`` (the SIMD loop),
    each padded to whole vectors (``_VECTOR``).
    """
    cap = R.CAP
    sub = np.empty(cap, dtype=np.int64)
    for j0 in range(0, m, cap):
        n = min(cap, m - j0)
        n_pad = min(cap, (n + _VECTOR - 1) // _VECTOR * _VECTOR)
        for r in range(N + 2):
            for j in range(n_pad):
                w[(R.W_Y + r) * cap + j] = ys[r, j0 + min(j, n - 1)]
        for j in range(n_pad):      # the lanes' trials, for the constants' gather below
            sub[j] = int(ys[N + 1, j0 + min(j, n - 1)])
        for r in range(R.N_CONST):
            for j in range(n_pad):
                w[(R.W_C + r) * cap + j] = c[r, sub[j]]
        if general:
            R.general_inputs(n_pad, w, aux)
            R.lanes(True, n_pad, w)
        else:
            R.lanes(False, n_pad, w)
        for r in range(N):
            for j in range(n):
                dy[r, j0 + j] = w[(R.W_DY + r) * cap + j]
        if with_obs:
            for r in range(L.N_CHANNELS):
                for j in range(n):
                    obs[r, j0 + j] = w[(R.W_OBS + r) * cap + j]


@njit
def _record(general, t, alive, n_alive, Y, C, AUX, F0, F0_AT, OUT, row, trial_of, ys, dy, obs,
            w):
    """Record the channels of every alive lane at (t, Y) into OUT[:, row]; f0 as integrator."""
    for j in range(n_alive):
        b = alive[j]
        for i in range(N):
            ys[i, j] = Y[i, b]
        ys[N, j] = t
        ys[N + 1, j] = b
    _eval_packed(general, True, n_alive, ys, C, AUX, dy, obs, w)
    for j in range(n_alive):
        b = alive[j]
        for i in range(N):
            F0[i, b] = dy[i, j]
        F0_AT[b] = t
        for ch in range(L.N_CHANNELS):
            OUT[trial_of[b], row, ch] = obs[ch, j]


@njit
def _jacobians(general, lanes, m, TB, YC, C, AUX, F0, F0_AT, JAC, ys, dy, obs, w):
    """integrator.jacobian for the lanes ``lanes[:m]``: 9 rhs per lane in at most two calls."""
    # f0 where ``record`` did not leave it (a sub-step, or a retry)
    k = 0
    for j in range(m):
        b = lanes[j]
        if F0_AT[b] != TB[b]:
            for i in range(N):
                ys[i, k] = YC[i, b]
            ys[N, k] = TB[b]
            ys[N + 1, k] = b
            k += 1
    if k > 0:
        _eval_packed(general, False, k, ys, C, AUX, dy, obs, w)
        for q in range(k):
            b = int(ys[N + 1, q])
            for i in range(N):
                F0[i, b] = dy[i, q]
            F0_AT[b] = np.nan
    # the N forward differences of all lanes side by side
    for col in range(N):
        for j in range(m):
            b = lanes[j]
            q = col * m + j
            for i in range(N):
                ys[i, q] = YC[i, b]
            ys[col, q] = YC[col, b] + 1.5e-8 * max(abs(YC[col, b]), _SCALE[col])
            ys[N, q] = TB[b]
            ys[N + 1, q] = b
    _eval_packed(general, False, N * m, ys, C, AUX, dy, obs, w)
    for col in range(N):
        for j in range(m):
            b = lanes[j]
            q = col * m + j
            dyj = 1.5e-8 * max(abs(YC[col, b]), _SCALE[col])
            for i in range(N):
                JAC[b, i, col] = (dy[i, q] - F0[i, b]) / dyj


@njit
def _stages(general, lanes, m, TB, HB, YC, Z, C, AUX, ys, dy, obs, w):
    """Both stage right-hand sides of the lanes ``lanes[:m]`` (stage 1 at q = j, 2 at m + j)."""
    for j in range(m):
        b = lanes[j]
        for i in range(N):
            ys[i, j] = YC[i, b] + Z[i, b]
            ys[i, m + j] = YC[i, b] + Z[N + i, b]
        ys[N, j] = TB[b] + _C1 * HB[b]
        ys[N, m + j] = TB[b] + _C2 * HB[b]
        ys[N + 1, j] = b
        ys[N + 1, m + j] = b
    _eval_packed(general, False, 2 * m, ys, C, AUX, dy, obs, w)


@njit
def _permute(piv, G, b):
    """Apply the row exchanges of ``integrator._lu_solve`` to lane b's right-hand side G[:, b]."""
    for k in range(N2):
        m = piv[k]
        if m != k:
            G[k, b], G[m, b] = G[m, b], G[k, b]


@njit
def _solve_all(LUS, G):
    """
    Finish ``integrator._lu_solve`` (after ``_permute``) for every lane at once.

    The same operations in the same order per lane as the scalar solve, with the lane loop
    innermost over contiguous rows, so that it runs as SIMD.
    """
    nb = G.shape[1]
    for i in range(N2):
        for k in range(i):
            for b in range(nb):
                G[i, b] -= LUS[i, k, b] * G[k, b]
    for i in range(N2 - 1, -1, -1):
        for k in range(i + 1, N2):
            for b in range(nb):
                G[i, b] -= LUS[i, k, b] * G[k, b]
        for b in range(nb):
            G[i, b] = G[i, b] / LUS[i, i, b]


@njit_inline
def _iterate_on(j, b, fresh, G, Z, prev, eta, iters, conv, slow):
    """
    Add lane b's Newton increment (G[:, b]) to Z and test it; True while the lane iterates on.

    ``j`` is its position in ``lanes``; ``conv[j]`` and ``slow[j]`` as in the scalar step.
    """
    iters[j] += 1
    err = 0.0
    for i in range(N2):
        Z[i, b] += G[i, b]
        e = abs(G[i, b]) / (_NEWTON_ATOL * _SCALE[i % N] + _NEWTON_RTOL * abs(Z[i, b]))
        # not (e <= err): a NaN increment makes err NaN (caught below); with
        # e > err it was skipped and a NaN step could pass as converged
        if not e <= err:
            err = e
    if not np.isfinite(err):
        return False
    if iters[j] > 1:
        theta = err / prev[j]
        if theta > _DIVERGENCE_RATE:
            return False
        if not fresh and theta > _STALE_RATE:
            slow[j] = True
            return False
        eta[j] = theta / (1.0 - theta)
    if (iters[j] > 1 and eta[j] * err < 1.0) or err < 1e-3:
        conv[j] = True
        return False
    prev[j] = err
    return True


@njit
def _newton(general, lanes, m, fresh, TB, HB, YC, Z, ST_ETA, C, AUX, LU, LUS, PIV, G, ys, dy,
            obs, w, conv, slow, iters, eta_out):
    """
    Run the simplified Newton iterations of ``radau_step`` for the lanes ``lanes[:m]``.

    Each lane iterates until it converges, diverges or is found stale, as in the scalar
    step; a round evaluates the stage right-hand sides of the lanes still iterating.
    """
    run = np.empty(m, dtype=np.int64)
    prev = np.empty(m)
    eta = np.empty(m)
    for j in range(m):
        b = lanes[j]
        eta[j] = max(ST_ETA[b], 1e-16) ** 0.8
        conv[j] = False
        slow[j] = False
        prev[j] = np.inf
        iters[j] = 0
    act = np.empty(m, dtype=np.int64)       # positions (into lanes) still iterating
    n_act = m
    for j in range(m):
        act[j] = j
    sub = np.empty(m, dtype=np.int64)
    g1 = np.empty(N2)
    for _ in range(_NEWTON_MAXITER):
        if n_act == 0:
            break
        for q in range(n_act):
            sub[q] = lanes[act[q]]
        _stages(general, sub, n_act, TB, HB, YC, Z, C, AUX, ys, dy, obs, w)
        wide = 4 * n_act >= G.shape[1]      # enough lanes for one solve across all of them
        if wide:
            G[:, :] = 0.0                   # lanes not iterating solve zeros (no subnormals)
        for q in range(n_act):
            b = sub[q]
            h = HB[b]
            for i in range(N):
                G[i, b] = -(Z[i, b] - h * (_A11 * dy[i, q] + _A12 * dy[i, n_act + q]))
                G[N + i, b] = -(Z[N + i, b] - h * (_A21 * dy[i, q] + _A22 * dy[i, n_act + q]))
            if wide:
                _permute(PIV[b], G, b)
            else:
                for i in range(N2):
                    g1[i] = G[i, b]
                _lu_solve(LU[b], PIV[b], g1)
                for i in range(N2):
                    G[i, b] = g1[i]
        if wide:
            _solve_all(LUS, G)
        n_next = 0
        for q in range(n_act):
            j = act[q]
            if _iterate_on(j, sub[q], fresh[j], G, Z, prev, eta, iters, conv, slow):
                run[n_next] = j
                n_next += 1
        for q in range(n_next):
            act[q] = run[q]
        n_act = n_next
    for j in range(m):
        eta_out[j] = eta[j]


@njit_inline
def _start(b, h, fresh, ST, F0, JAC, LU, LUS, PIV, Z):
    """
    Lane b's Newton matrix for a step ``h`` (also lane-innermost in LUS) and first guess in Z.

    As ``integrator.radau_step`` before its iterations; False if the matrix is singular.
    """
    if ST[b, 1] != h:
        if not _newton_matrix(h, JAC[b], LU[b], PIV[b]):
            ST[b, 0] = 0.0
            ST[b, 2] = np.nan
            return False
        ST[b, 1] = h
        for i in range(N2):
            for k in range(N2):
                LUS[i, k, b] = LU[b, i, k]
    if ST[b, 2] != h:
        if fresh:
            for i in range(N):
                Z[i, b] = _C1 * h * F0[i, b]
                Z[N + i, b] = _C2 * h * F0[i, b]
        else:
            for i in range(N2):
                Z[i, b] = 0.0
    return True


@njit_inline
def _accept(b, h, eta, iters, ST, YC, YN, Z):
    """Lane b's converged step into YN, the next step's predictor into Z, its reuse state."""
    for i in range(N):
        YN[i, b] = YC[i, b] + Z[N + i, b]
    for i in range(N):
        z1, z2 = Z[i, b], Z[N + i, b]
        Z[i, b] = _P11 * z1 + _P12 * z2
        Z[N + i, b] = _P21 * z1 + _P22 * z2
    ST[b, 2] = h
    ST[b, 3] = eta
    if iters > _REFRESH_ITERATIONS:
        ST[b, 0] = 0.0


@njit
def _radau(general, lanes, m, TB, HB, YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS, PIV, G, C,
           AUX, ys, dy, obs, w, ok):
    """``integrator.radau_step`` for the lanes ``lanes[:m]``; ok[j] as its return value."""
    # ST columns: integrator's workspace flags (_W_JAC_OK, _W_LU_H, _W_PRED_H, _W_ETA)
    pend = np.empty(m, dtype=np.int64)
    n_pend = m
    for j in range(m):
        pend[j] = lanes[j]
    pos = np.empty(m, dtype=np.int64)        # lane -> its index j in ``lanes``
    for j in range(m):
        pos[j] = j
        ok[j] = False
    fresh = np.empty(m, dtype=np.bool_)
    conv = np.empty(m, dtype=np.bool_)
    slow = np.empty(m, dtype=np.bool_)
    iters = np.empty(m, dtype=np.int64)
    eta = np.empty(m)
    fl = np.empty(m, dtype=np.int64)
    ppos = np.empty(m, dtype=np.int64)
    for j in range(m):
        ppos[j] = j
    for _attempt in range(2):
        if n_pend == 0:
            break
        n_f = 0
        for q in range(n_pend):
            b = pend[q]
            fresh[q] = ST[b, 0] == 0.0
            if fresh[q]:
                fl[n_f] = b
                n_f += 1
        if n_f > 0:
            _jacobians(general, fl, n_f, TB, YC, C, AUX, F0, F0_AT, JAC, ys, dy, obs, w)
            for q in range(n_f):
                ST[fl[q], 0] = 1.0
                ST[fl[q], 1] = np.nan
        keep = 0
        for q in range(n_pend):
            b = pend[q]
            if not _start(b, HB[b], fresh[q], ST, F0, JAC, LU, LUS, PIV, Z):
                continue        # a singular Newton matrix: ok stays False
            pend[keep] = b
            fresh[keep] = fresh[q]
            ppos[keep] = ppos[q]
            keep += 1
        n_pend = keep
        _newton(general, pend, n_pend, fresh, TB, HB, YC, Z, ST[:, 3], C, AUX, LU, LUS, PIV, G,
                ys, dy, obs, w, conv, slow, iters, eta)
        keep = 0
        for q in range(n_pend):
            b = pend[q]
            if conv[q]:
                _accept(b, HB[b], eta[q], iters[q], ST, YC, YN, Z)
                ok[ppos[q]] = True
                continue
            if not slow[q]:
                ST[b, 2] = np.nan
            ST[b, 0] = 0.0
            if fresh[q]:
                continue            # failed with a fresh Jacobian: ok stays False
            pend[keep] = b
            ppos[keep] = ppos[q]
            keep += 1
        n_pend = keep
    for q in range(n_pend):
        ST[pend[q], 0] = 0.0


@njit
def _advance(general, lanes, m, t, h, first_level, Y, YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS,
             PIV, G, C, AUX, TB, HB, ys, dy, obs, w, ok_out):
    """``integrator.advance`` for the lanes ``lanes[:m]``, each with its own sub-step level."""
    level = np.empty(m, dtype=np.int64)
    sub = np.empty(m, dtype=np.int64)
    pend = np.empty(m, dtype=np.int64)      # indices j into lanes
    cur = np.empty(m, dtype=np.int64)
    okr = np.empty(m, dtype=np.bool_)
    for j in range(m):
        b = lanes[j]
        level[j] = first_level
        sub[j] = 0
        pend[j] = j
        ok_out[j] = False
        for i in range(N):
            YC[i, b] = Y[i, b]
    n_pend = m
    while n_pend > 0:
        for q in range(n_pend):
            j = pend[q]
            b = lanes[j]
            hk = h / (1 << level[j])
            HB[b] = hk
            TB[b] = t + sub[j] * hk
            cur[q] = b
        _radau(general, cur, n_pend, TB, HB, YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS, PIV, G,
               C, AUX, ys, dy, obs, w, okr)
        keep = 0
        for q in range(n_pend):
            j = pend[q]
            b = lanes[j]
            if okr[q]:
                for i in range(N):
                    YC[i, b] = YN[i, b]
                sub[j] += 1
                if sub[j] == (1 << level[j]):
                    ok_out[j] = True
                    continue
            else:
                level[j] += 1
                if level[j] == _LEVELS:
                    continue
                sub[j] = 0
                for i in range(N):
                    YC[i, b] = Y[i, b]
            pend[keep] = j
            keep += 1
        n_pend = keep


@njit
def _workspace(nb):
    """
    Allocate the lanes' scratch and reuse state (``integrator.Workspace``, a column per lane).

    Returns (YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS, PIV, G, TB, HB, ys, dy, obs, w).
    """
    YC = np.empty((N, nb))
    YN = np.empty((N, nb))
    Z = np.zeros((N2, nb))
    ST = np.empty((nb, 4))
    F0 = np.empty((N, nb))
    F0_AT = np.full(nb, np.nan)
    JAC = np.empty((nb, N, N))
    LU = np.empty((nb, N2, N2))
    LUS = np.zeros((N2, N2, nb))        # the same factors, lane innermost (``_solve_all``)
    for b in range(nb):
        for i in range(N2):
            LUS[i, i, b] = 1.0
    PIV = np.empty((nb, N2), dtype=np.int64)
    G = np.zeros((N2, nb))
    TB = np.empty(nb)
    HB = np.empty(nb)
    cap = N * nb + 1            # the widest call: a Jacobian of every lane
    ys = np.empty((N + 2, cap))
    dy = np.empty((N, cap))
    obs = np.empty((L.N_CHANNELS, cap))
    w = np.zeros(R.W_ROWS * R.CAP)
    return YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS, PIV, G, TB, HB, ys, dy, obs, w


@njit
def _start_trials(C, AUX, ST, SUM, t_max_s):
    """
    Every lane held, with no Jacobian, no impact yet and converged so far (in SUM).

    Returns (t_end, i_pos, i_vel, free_jaw): each trial's end [s] until its impact, the state
    slots whose crossing of the travel is the impact, and whether the jaw is free.
    """
    nb = ST.shape[0]
    for b in range(nb):
        ST[b, 0] = 0.0
        ST[b, 1] = np.nan
        ST[b, 2] = np.nan
        ST[b, 3] = 1.0
        SUM[b, 1] = np.nan
        SUM[b, 2] = np.nan
        SUM[b, 3] = 1.0
    t_end = np.full(nb, t_max_s)
    i_pos = np.empty(nb, dtype=np.int64)
    i_vel = np.empty(nb, dtype=np.int64)
    free_jaw = np.empty(nb, dtype=np.bool_)
    for b in range(nb):
        free_jaw[b] = (int(AUX[L.FLAGS, b]) & L.FREE_JAW) != 0
        i_pos[b] = L.MANDIBLE_POSITION if free_jaw[b] else L.LOWER_BAR_POSITION
        i_vel[b] = L.MANDIBLE_VELOCITY if free_jaw[b] else L.LOWER_BAR_VELOCITY
        AUX[L.RELEASED, b] = 0.0
        C[R.RELEASED_ROW, b] = 0.0
    return t_end, i_pos, i_vel, free_jaw


@njit_inline
def _release(C, AUX, ST, F0_AT):
    """Release every lane: the solenoid lets go, the equations change (``invalidate``)."""
    for b in range(ST.shape[0]):
        AUX[L.RELEASED, b] = 1.0
        C[R.RELEASED_ROW, b] = 1.0
        ST[b, 0] = 0.0
        ST[b, 1] = np.nan
        ST[b, 2] = np.nan
        F0_AT[b] = np.nan


@njit_inline
def _impact(b, ts, h, i_pos, i_vel, Y, YN, AUX, SUM):
    """Lane b's impact within the step (ts, ts + h): its time [s] and velocity [m/s] in SUM."""
    x0, x1 = Y[i_pos, b], YN[i_pos, b]
    v0, v1 = Y[i_vel, b], YN[i_vel, b]
    s_ = hermite_crossing(x0, x1, v0, v1, h, AUX[L.TRAVEL, b])
    SUM[b, 1] = ts + s_ * h
    SUM[b, 2] = v0 + s_ * (v1 - v0)


@njit
def _run(general, C, AUX, Y0, trial_of, dt, n_sub, n_static, release_level, after_impact_s,
         t_max_s, OUT, SUM):
    """
    Integrate the trials ``trial_of`` of a batch together, one lane each.

    C, AUX, Y0 and SUM hold those trials only (lane b is trial ``trial_of[b]``); OUT is the
    batch's, its rows filled as ``simulate._run`` fills them per trial.
    """
    nb = Y0.shape[0]
    Y = np.ascontiguousarray(Y0.T)
    YC, YN, Z, ST, F0, F0_AT, JAC, LU, LUS, PIV, G, TB, HB, ys, dy, obs, w = _workspace(nb)
    alive = np.arange(nb)
    ok_step = np.empty(nb, dtype=np.bool_)
    t_end, i_pos, i_vel, free_jaw = _start_trials(C, AUX, ST, SUM, t_max_s)
    h = dt / n_sub
    max_rows = OUT.shape[1]
    t0 = -n_static * dt
    n_alive = nb
    _record(general, t0, alive, n_alive, Y, C, AUX, F0, F0_AT, OUT, 0, trial_of, ys, dy, obs,
            w)
    row = 1
    k = 0
    while row < max_rows and n_alive > 0:
        t_k = t0 + k * dt
        if k == n_static:
            _release(C, AUX, ST, F0_AT)
        if k < n_static:
            k += 1
            _record(general, t0 + k * dt, alive, n_alive, Y, C, AUX, F0, F0_AT, OUT, row,
                    trial_of, ys, dy, obs, w)
            row += 1
            continue
        for s in range(n_sub):
            ts = t_k + s * h
            first = release_level if (k == n_static and s == 0) else 0
            _advance(general, alive, n_alive, ts, h, first, Y, YC, YN, Z, ST, F0, F0_AT, JAC,
                     LU, LUS, PIV, G, C, AUX, TB, HB, ys, dy, obs, w, ok_step)
            keep = 0
            for j in range(n_alive):
                b = alive[j]
                if not ok_step[j]:
                    SUM[b, 3] = 0.0
                    SUM[b, 0] = row
                    continue
                if AUX[L.RELEASED, b] > 0.5 and np.isnan(SUM[b, 1]) \
                        and YN[i_pos[b], b] >= AUX[L.TRAVEL, b]:
                    _impact(b, ts, h, i_pos[b], i_vel[b], Y, YN, AUX, SUM)
                    t_end[b] = min(t_max_s, SUM[b, 1] + (0.0 if free_jaw[b] else after_impact_s))
                for i in range(N):
                    Y[i, b] = YN[i, b]
                alive[keep] = b
                keep += 1
            n_alive = keep
        k += 1
        t_next = t0 + k * dt
        _record(general, t_next, alive, n_alive, Y, C, AUX, F0, F0_AT, OUT, row, trial_of,
                ys, dy, obs, w)
        row += 1
        keep = 0
        for j in range(n_alive):
            b = alive[j]
            if t_next >= t_end[b] - 1e-12:
                SUM[b, 0] = row
                continue
            alive[keep] = b
            keep += 1
        n_alive = keep
    for j in range(n_alive):
        SUM[alive[j], 0] = row


def run_batch(P, AUX, Y, dt_s, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM,
              trials=None):
    """
    Fill OUT and SUM as ``simulate._run_batch`` does for ``trials`` (default: all), in lanes.

    The trials that need the general variant (``simd_rhs.needs_general``) and those that do
    not run apart, each group dealt to numba's threads (``numba.get_num_threads()``) in
    turn, one vector per thread: a trial's lanes see only its own numbers, so the result is
    the same for any split, thread count or batch.
    """
    _load_from_cache()
    trials = np.arange(P.shape[0]) if trials is None else np.asarray(trials, dtype=np.int64)
    general = R.needs_general(P[trials], AUX[trials])
    n_threads = max(1, numba.get_num_threads())
    parts = []
    for variant in (False, True):
        group = trials[general == variant]
        k = max(1, min(n_threads, len(group) // _MIN_THREAD_TRIALS))
        # contiguous copies: a strided index array would compile a second _run
        parts += [(variant, np.ascontiguousarray(group[i::k]))
                  for i in range(min(k, len(group)))]

    def one(part):
        variant, idx = part
        C = R.constants(P[idx], AUX[idx])
        AUXT = np.ascontiguousarray(AUX[idx].T)
        SUML = np.zeros((len(idx), SUM.shape[1]))
        _run(variant, C, AUXT, Y[idx], idx, dt_s, n_sub, n_static, RELEASE_LEVEL,
             after_impact_s, t_max_s, OUT, SUML)
        AUX[idx, L.RELEASED] = AUXT[L.RELEASED]
        SUM[idx] = SUML

    if len(parts) <= 1:
        for part in parts:
            one(part)
    else:       # _run drops the GIL; each part writes only its own trials' rows
        with ThreadPoolExecutor(min(n_threads, len(parts))) as pool:
            list(pool.map(one, parts))
    _warn_if_compiled_here()


# the compiled kernel comes from numba's cache, put there by a child process: the code a
# process compiles for itself runs slower and rounds otherwise (``_jit.compiled_by_child``)
_CACHE_STATEMENT = 'from jaw_sim_pkg.model.simulate import warm_kernels; warm_kernels()'
_CACHE_STATE = {'asked': False, 'checked': False}


def _load_from_cache() -> None:
    """Before the first batch of the process: have ``_run`` in the cache (once)."""
    if not _CACHE_STATE['asked']:
        _CACHE_STATE['asked'] = True
        compiled_by_child('simd_run', _CACHE_STATEMENT, __file__)


def _warn_if_compiled_here() -> None:
    """After the first batch: say if ``_run`` was compiled in this process after all."""
    if _CACHE_STATE['checked']:
        return
    _CACHE_STATE['checked'] = True      # one signature: compiled, if at all, in the first
    if os.environ.get(CHILD_ENV) or numba.config.DISABLE_JIT or not _run.stats.cache_misses:
        return
    warnings.warn('the SIMD kernel was compiled in this process, not loaded from numba\'s '
                  f'cache ({numba.config.CACHE_DIR}): it runs slower, and its results may '
                  'differ in the last digits (about 1e-9) from a run that loads it',
                  RuntimeWarning, stacklevel=3)


def simulate_batch_simd(conditions, params=None, **kw):
    """``simulate.simulate_batch`` with this kernel (same keywords, the same trials)."""
    return simulate_batch(conditions, params, kernel='simd', **kw)
