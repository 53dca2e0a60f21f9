"""
The jaw system's right-hand side for many trials at once: one SIMD lane per trial.

The same equations as ``dynamics.evaluate_into``, in the same order of operations, written
as a loop over lanes whose body has no branches (selects only) and no calls (``vecmath``'s exp,
log, pow and sin are inlined), so that LLVM turns it into AVX2/AVX-512 code.  Inputs and
outputs are structure-of-arrays: row = quantity, column = lane.

Two variants, chosen per call by the caller (``general``):

* the paper's model (every mechanism parameter zero in every lane, no time tables): the
  mechanisms are not computed at all;
* general: every mechanism and the plug-in time tables (``layout.TABLE_*``) are computed in
  every lane and selected where a lane's parameter is non-zero, exactly as the scalar kernel
  skips them; the tables' lookups are gathers.

Per-lane constants are copied once per batch into ``constants`` (``N_CONST`` rows, see
``CONST_PARAMS``, ``CONST_AUX``) and gathered per call into a packed buffer: loads from
one contiguous buffer are what lets LLVM prove that the loop's stores do not alias them.
"""

import math

import numpy as np

from . import layout as L
from . import vecmath as vm
from ._jit import njit, njit_inline
from .parameters import INDEX

# parameters the rhs reads, then auxiliary slots; their rows in the constant buffer
CONST_PARAMS = (
    'fl_a', 'fl_b', 'fl_s', 'fv_eccentric_asymptote', 'fv_eccentric_slope_ratio',
    'passive_slack_length', 'passive_stiffness', 'passive_scale', 'tendon_strain_at_fmax',
    'tendon_shape', 'tendon_damping', 'closer_fmax', 'closer_optimal_fibre_length',
    'closer_tendon_rest_length', 'closer_internal_mass', 'opener_fmax',
    'opener_optimal_fibre_length', 'opener_tendon_rest_length', 'opener_internal_mass',
    'mandible_mass', 'lower_bar_mass', 'tooth_suspension_stiffness', 'device_offset_force',
    'device_magnet_time_constant', 'device_vibration_amplitude', 'device_vibration_frequency',
    'device_vibration_time_constant', 'device_end_stiffness', 'device_end_damping',
    # candidate mechanisms (zero in the paper's model)
    'hyoid_follow_fraction', 'force_depression', 'force_enhancement', 'short_range_stiffness',
    'short_range_extent', 'reflex_depth', 'reflex_latency', 'reflex_time_constant',
    'deactivation_depth', 'deactivation_time_constant', 'sarcomere_length_spread',
    'tooth_suspension_damping',
)
# the mechanisms' switches: any of them non-zero in a lane needs the general variant (the
# hyoid and the suspension damping are arithmetic the paper's variant does anyway)
SWITCHES = ('force_depression', 'force_enhancement', 'short_range_stiffness', 'reflex_depth',
            'deactivation_depth', 'sarcomere_length_spread')
CONST_AUX = (
    L.FSTART, L.TRAVEL, L.FLAGS, L.RELEASED, L.CLOSER_MTU_STATIC, L.OPENER_MTU_STATIC,
    L.CLOSER_RECRUITMENT, L.OPENER_RECRUITMENT, L.SUSPENSION_PRECOMPRESSION, L.CLOSER_VMAX,
    L.OPENER_VMAX, L.CLOSER_K, L.OPENER_K, L.RESISTANCE_MODE, L.RES_F0, L.RES_DFDX, L.RES_DFDV,
    L.RES_DFDT, L.RES_X0, L.RES_V0, L.RES_T0, L.T_RELEASE, L.CLOSER_TENDON_RIGID_LENGTH,
    L.CLOSER_FIBRE_STATIC, L.OPENER_FIBRE_STATIC, L.HAS_TABLES, L.TABLE_DT_S,
)
PARAM_SLOTS = np.array([INDEX[n] for n in CONST_PARAMS], dtype=np.int64)
AUX_SLOTS = np.array(CONST_AUX, dtype=np.int64)
N_CONST = len(CONST_PARAMS) + len(CONST_AUX) + 1   # + exp(tendon_shape) - 1, per lane

_K = {n: i for i, n in enumerate(CONST_PARAMS)}
_FL_A, _FL_B, _FL_S = _K['fl_a'], _K['fl_b'], _K['fl_s']
_FV_A, _FV_R = _K['fv_eccentric_asymptote'], _K['fv_eccentric_slope_ratio']
_PE_L, _PE_K, _PE_S = _K['passive_slack_length'], _K['passive_stiffness'], _K['passive_scale']
_T_EPS, _T_SHAPE, _T_DAMP = _K['tendon_strain_at_fmax'], _K['tendon_shape'], _K['tendon_damping']
_C_FMAX, _C_LOPT, _C_LTS, _C_M = (_K['closer_fmax'], _K['closer_optimal_fibre_length'],
                                  _K['closer_tendon_rest_length'], _K['closer_internal_mass'])
_O_FMAX, _O_LOPT, _O_LTS, _O_M = (_K['opener_fmax'], _K['opener_optimal_fibre_length'],
                                  _K['opener_tendon_rest_length'], _K['opener_internal_mass'])
_M_MAND, _M_BAR = _K['mandible_mass'], _K['lower_bar_mass']
_K_TS = _K['tooth_suspension_stiffness']
_D_OFF, _D_TAU = _K['device_offset_force'], _K['device_magnet_time_constant']
_D_VA, _D_VF, _D_VT = (_K['device_vibration_amplitude'], _K['device_vibration_frequency'],
                       _K['device_vibration_time_constant'])
_D_EK, _D_ED = _K['device_end_stiffness'], _K['device_end_damping']
_HYOID, _FD, _FE = _K['hyoid_follow_fraction'], _K['force_depression'], _K['force_enhancement']
_SRS_K, _SRS_X = _K['short_range_stiffness'], _K['short_range_extent']
_RFX_D, _RFX_L, _RFX_T = _K['reflex_depth'], _K['reflex_latency'], _K['reflex_time_constant']
_DEA_D, _DEA_T = _K['deactivation_depth'], _K['deactivation_time_constant']
_SPREAD, _TS_C = _K['sarcomere_length_spread'], _K['tooth_suspension_damping']
_A0 = len(CONST_PARAMS)
_A = {slot: _A0 + i for i, slot in enumerate(CONST_AUX)}
_X_FSTART, _X_TRAVEL, _X_FLAGS, _X_RELEASED = (_A[L.FSTART], _A[L.TRAVEL], _A[L.FLAGS],
                                               _A[L.RELEASED])
_X_CMTU, _X_OMTU = _A[L.CLOSER_MTU_STATIC], _A[L.OPENER_MTU_STATIC]
_X_CR, _X_OR = _A[L.CLOSER_RECRUITMENT], _A[L.OPENER_RECRUITMENT]
_X_PRE = _A[L.SUSPENSION_PRECOMPRESSION]
_X_CVMAX, _X_OVMAX, _X_CK, _X_OK = (_A[L.CLOSER_VMAX], _A[L.OPENER_VMAX], _A[L.CLOSER_K],
                                    _A[L.OPENER_K])
_X_MODE, _X_F0, _X_DFDX, _X_DFDV, _X_DFDT = (_A[L.RESISTANCE_MODE], _A[L.RES_F0],
                                             _A[L.RES_DFDX], _A[L.RES_DFDV], _A[L.RES_DFDT])
_X_X0, _X_V0, _X_T0, _X_TREL = _A[L.RES_X0], _A[L.RES_V0], _A[L.RES_T0], _A[L.T_RELEASE]
_X_RIGID = _A[L.CLOSER_TENDON_RIGID_LENGTH]
_X_CFS, _X_OFS = _A[L.CLOSER_FIBRE_STATIC], _A[L.OPENER_FIBRE_STATIC]
_X_HAS_TAB, _X_TAB_DT = _A[L.HAS_TABLES], _A[L.TABLE_DT_S]
_X_DEN = N_CONST - 1        # exp(tendon_shape) - 1 (libm, as the scalar sheet computes it)
RELEASED_ROW = _X_RELEASED

# the lane loop's one workspace: a flat array of rows of CAP lanes (state and time, lane's
# trial, constants, derivatives, recorded channels, plug-in table values).  One array with
# rows a compile-time constant apart is what lets LLVM see that a lane's stores never meet
# another lane's loads (offsets differ by multiples of CAP), so it vectorizes without
# run-time alias checks; a call with more lanes runs in chunks of CAP
CAP = 64
W_Y = 0                         # N_STATE rows of state, then t, then the lane's trial
W_C = W_Y + L.N_STATE + 2       # N_CONST rows
W_DY = W_C + N_CONST            # N_STATE rows
W_OBS = W_DY + L.N_STATE        # N_CHANNELS rows
W_TAB = W_OBS + L.N_CHANNELS    # 3 rows: external force, closer gain, opener gain
W_FL = W_TAB + 3                # 2 rows: closer and opener active force-length factor
W_ROWS = W_FL + 2

# Gauss-Hermite nodes and weights of fibre.active_force_length_spread
_GH_X0, _GH_X1, _GH_X2, _GH_X3, _GH_X4 = (-2.8569700138728056, -1.3556261799742659, 0.0,
                                          1.3556261799742659, 2.8569700138728056)
_GH_W0, _GH_W1, _GH_W2, _GH_W3, _GH_W4 = (0.011257411327720691, 0.22207592200561266,
                                          0.5333333333333333, 0.22207592200561266,
                                          0.011257411327720691)


def constants(P, AUX):
    """Return the per-lane constant buffer (N_CONST x n_lanes) of parameter and aux vectors."""
    nb = P.shape[0]
    c = np.empty((N_CONST, nb))
    c[:_A0] = P[:, PARAM_SLOTS].T
    c[_A0:_X_DEN] = AUX[:, AUX_SLOTS].T
    c[_X_DEN] = np.array([math.exp(s) - 1.0 for s in P[:, INDEX['tendon_shape']]])
    return c


def needs_general(P, AUX) -> np.ndarray:
    """Which lanes (trials) use a mechanism or the time tables (the general variant): bools."""
    mech = P[:, [INDEX[n] for n in SWITCHES]]
    return np.any(mech != 0.0, axis=1) | (AUX[:, L.HAS_TABLES] > 0.5)


@njit_inline
def _afl(ln, a, b, s):
    """fibre.active_force_length, branch-free."""
    v = vm.exp(-vm.pow(abs((vm.pow(ln, b) - 1.0) / s), a))
    return 0.0 if ln <= 0.0 else v


@njit_inline
def _afl_spread(ln, a, b, s, spread):
    """fibre.active_force_length_spread, branch-free (the plain curve where spread = 0)."""
    f = _GH_W0 * _afl(ln * (1.0 + spread * _GH_X0), a, b, s)
    f += _GH_W1 * _afl(ln * (1.0 + spread * _GH_X1), a, b, s)
    f += _GH_W2 * _afl(ln * (1.0 + spread * _GH_X2), a, b, s)
    f += _GH_W3 * _afl(ln * (1.0 + spread * _GH_X3), a, b, s)
    f += _GH_W4 * _afl(ln * (1.0 + spread * _GH_X4), a, b, s)
    return _afl(ln, a, b, s) if spread == 0.0 else f


@njit
def _fv(u, k, ecc_a, ecc_r):
    """fibre.force_velocity, branch-free."""
    conc = 0.0 if u >= 1.0 else (1.0 - u) / (1.0 + u / k)
    c = ecc_r * (1.0 + 1.0 / k) / (ecc_a - 1.0)
    ecc = ecc_a - (ecc_a - 1.0) / (1.0 - c * u)
    return conc if u >= 0.0 else ecc


@njit
def _passive(ln, slack, stiffness, scale):
    """fibre.passive_force, branch-free."""
    v = scale * (vm.exp(stiffness * (ln - slack)) - 1.0)
    return 0.0 if ln <= slack else v


@njit
def _sheet(length, velocity, rest, eps, shape, fmax, damping, den):
    """tendinous_sheet.force with den = exp(shape) - 1, branch-free."""
    x = (length / rest - 1.0) / eps
    f_el = fmax * (vm.exp(shape * x) - 1.0) / den
    f_el = 0.0 if x <= 0.0 else f_el
    f = f_el + damping * velocity
    f = f if f > 0.0 else 0.0
    return 0.0 if length <= rest else f


@njit
def _table(aux, start, t_rel, dt_tab, b):
    """dynamics.table_value for lane b (a gather)."""
    x = t_rel / dt_tab
    xs = x if x > 0.0 else 0.0
    xs = xs if xs < L.TABLE_LEN - 1.0 else L.TABLE_LEN - 1.0
    i = int(xs)
    i2 = i + 1 if i + 1 < L.TABLE_LEN else L.TABLE_LEN - 1
    w = x - i
    v = aux[start + i, b] * (1.0 - w) + aux[start + i2, b] * w
    v = aux[start, b] if x <= 0.0 else v
    return aux[start + L.TABLE_LEN - 1, b] if i >= L.TABLE_LEN - 1 else v


@njit_inline
def _fibre(general, lf, vf, l_static, r, vmax, k, fmax, l_opt, flags, fl_a, fl_b, fl_s, fv_a,
           fv_r, pe_l, pe_k, pe_s, fl_general, fd, fe, srs_k, srs_x):
    """
    dynamics.fibre_force for one lane: (total, active, passive, isometric active).

    Scalars only: an array handed to an inlined function costs a reference count per lane,
    which keeps LLVM from vectorizing the loop.  The general variant takes the force-length
    factor from ``general_inputs`` (``fl_general``).
    """
    ln = lf / l_opt
    if general:
        fl = fl_general
    else:
        fl = _afl(ln, fl_a, fl_b, fl_s)
    fl = 1.0 if (flags & L.NO_ACTIVE_FORCE_LENGTH) else fl
    fv = _fv(-vf / vmax, k, fv_a, fv_r)
    fv = 1.0 if (flags & L.NO_FORCE_VELOCITY) else fv
    iso = r * fmax * fl
    active = iso * fv
    if general:
        dl = (lf - l_static) / l_opt
        dep = 1.0 + fd * dl
        dep = dep if dep > 0.0 else 0.0
        active = active * dep if (fd != 0.0 and dl < 0.0) else active
        active = active * (1.0 + fe * dl) if (fe != 0.0 and dl > 0.0) else active
        ad = abs(dl)
        x = ad if ad <= srs_x else srs_x * vm.exp(-(ad - srs_x) / srs_x)
        srs = active + r * fmax * srs_k * math.copysign(x, dl)
        srs = 0.0 if srs < 0.0 else srs
        active = srs if srs_k != 0.0 else active
    passive = fmax * _passive(ln, pe_l, pe_k, pe_s)
    return active + passive, active, passive, iso


@njit
def general_inputs(m, w, aux):
    """
    Put the general variant's inputs of lanes 0..m-1 into the workspace, for ``lanes``.

    The plug-in table values into the W_TAB rows (gathers, not SIMD), and the force-length
    factor with the sarcomere spread into the W_FL rows (its own SIMD loop: five curves per
    muscle, compiled once here rather than in every variant of ``lanes``).
    """
    for j in range(m):
        cj = W_C * CAP + j
        flags = int(w[cj + CAP * _X_FLAGS])
        d = w[(W_Y + L.MANDIBLE_POSITION) * CAP + j]
        rigid_lf = w[cj + CAP * _X_CMTU] - d - w[cj + CAP * _X_RIGID]
        lf_c = (rigid_lf if (flags & L.RIGID_CLOSER_TENDON) != 0
                else w[(W_Y + L.CLOSER_FIBRE_LENGTH) * CAP + j])
        lf_o = w[(W_Y + L.OPENER_FIBRE_LENGTH) * CAP + j]
        a, b, s, spread = (w[cj + CAP * _FL_A], w[cj + CAP * _FL_B], w[cj + CAP * _FL_S],
                           w[cj + CAP * _SPREAD])
        w[W_FL * CAP + j] = _afl_spread(lf_c / w[cj + CAP * _C_LOPT], a, b, s, spread)
        w[(W_FL + 1) * CAP + j] = _afl_spread(lf_o / w[cj + CAP * _O_LOPT], a, b, s, spread)
    for j in range(m):
        b = int(w[(W_Y + L.N_STATE + 1) * CAP + j])
        released = w[(W_C + _X_RELEASED) * CAP + j] > 0.5
        t_rel = w[(W_Y + L.N_STATE) * CAP + j] - w[(W_C + _X_TREL) * CAP + j]
        tab = w[(W_C + _X_HAS_TAB) * CAP + j] > 0.5 and released
        dtab = w[(W_C + _X_TAB_DT) * CAP + j] if tab else 1.0
        w[W_TAB * CAP + j] = _table(aux, L.TABLE_FORCE, t_rel, dtab, b)
        w[(W_TAB + 1) * CAP + j] = _table(aux, L.TABLE_CLOSER_GAIN, t_rel, dtab, b)
        w[(W_TAB + 2) * CAP + j] = _table(aux, L.TABLE_OPENER_GAIN, t_rel, dtab, b)


@njit_inline
def lanes(general, m, w):
    """
    Evaluate lanes 0..m-1 (m <= CAP) of the workspace ``w`` (see W_*).

    The general variant reads what ``general_inputs`` put into the W_TAB and W_FL rows.
    Derivatives into the W_DY rows, the recorded channels into the W_OBS rows (always: one
    variant fewer to compile costs less than the stores).
    """
    for j in range(m):
        yj = W_Y * CAP + j       # this lane's column in each block of rows
        cj = W_C * CAP + j
        dj = W_DY * CAP + j
        oj = W_OBS * CAP + j
        t = w[yj + CAP * L.N_STATE]
        flags = int(w[cj + CAP * _X_FLAGS])
        released = w[cj + CAP * _X_RELEASED] > 0.5
        free_jaw = (flags & L.FREE_JAW) != 0
        rigid = (flags & L.RIGID_CLOSER_TENDON) != 0
        d = w[yj + CAP * L.MANDIBLE_POSITION]
        vmd = w[yj + CAP * L.MANDIBLE_VELOCITY]
        xb = w[yj + CAP * L.LOWER_BAR_POSITION]
        vb = w[yj + CAP * L.LOWER_BAR_VELOCITY]
        t_rel = t - w[cj + CAP * _X_TREL] if released else 0.0
        fl_a, fl_b, fl_s = w[cj + CAP * _FL_A], w[cj + CAP * _FL_B], w[cj + CAP * _FL_S]
        fv_a, fv_r = w[cj + CAP * _FV_A], w[cj + CAP * _FV_R]
        pe_l, pe_k, pe_s = w[cj + CAP * _PE_L], w[cj + CAP * _PE_K], w[cj + CAP * _PE_S]
        fd, fe = w[cj + CAP * _FD], w[cj + CAP * _FE]
        srs_k, srs_x = w[cj + CAP * _SRS_K], w[cj + CAP * _SRS_X]
        fl_gen_c = w[W_FL * CAP + j] if general else 1.0
        fl_gen_o = w[(W_FL + 1) * CAP + j] if general else 1.0

        r_c = w[cj + CAP * _X_CR]
        r_o = w[cj + CAP * _X_OR]
        f_ext = 0.0
        if general:
            rd, rl, rt = w[cj + CAP * _RFX_D], w[cj + CAP * _RFX_L], w[cj + CAP * _RFX_T]
            g = r_c * (1.0 - rd * (1.0 - vm.exp(-(t_rel - rl) / rt)))
            r_c = g if (rd != 0.0 and t_rel > rl) else r_c
            dd, dt_ = w[cj + CAP * _DEA_D], w[cj + CAP * _DEA_T]
            g = r_c * (1.0 - dd * (1.0 - vm.exp(-t_rel / dt_)))
            r_c = g if (dd != 0.0 and t_rel > 0.0) else r_c
            tab = w[cj + CAP * _X_HAS_TAB] > 0.5 and released
            fx = w[W_TAB * CAP + j]
            gc = w[(W_TAB + 1) * CAP + j]
            go = w[(W_TAB + 2) * CAP + j]
            f_ext = fx if tab else 0.0
            r_c = r_c * gc if tab else r_c
            r_o = r_o * go if tab else r_o

        lc_mtu = w[cj + CAP * _X_CMTU] - d
        lt_rigid = w[cj + CAP * _X_RIGID]
        lf_c = lc_mtu - lt_rigid if rigid else w[yj + CAP * L.CLOSER_FIBRE_LENGTH]
        vf_c = -vmd if rigid else w[yj + CAP * L.CLOSER_FIBRE_VELOCITY]
        lt_c = lt_rigid if rigid else lc_mtu - lf_c
        ltd_c = 0.0 if rigid else -vmd - vf_c
        ff_c, act_c, pas_c, iso_c = _fibre(
            general, lf_c, vf_c, w[cj + CAP * _X_CFS], r_c, w[cj + CAP * _X_CVMAX],
            w[cj + CAP * _X_CK], w[cj + CAP * _C_FMAX], w[cj + CAP * _C_LOPT], flags,
            fl_a, fl_b, fl_s, fv_a, fv_r, pe_l, pe_k, pe_s, fl_gen_c, fd, fe, srs_k, srs_x)
        den = w[cj + CAP * _X_DEN]
        eps, shape, damp = w[cj + CAP * _T_EPS], w[cj + CAP * _T_SHAPE], w[cj + CAP * _T_DAMP]
        ft_c = _sheet(lt_c, ltd_c, w[cj + CAP * _C_LTS], eps, shape, w[cj + CAP * _C_FMAX],
                      damp, den)
        ft_c = ff_c if rigid else ft_c

        follow = 1.0 - w[cj + CAP * _HYOID]
        lo_mtu = w[cj + CAP * _X_OMTU] + follow * d
        lf_o = w[yj + CAP * L.OPENER_FIBRE_LENGTH]
        vf_o = w[yj + CAP * L.OPENER_FIBRE_VELOCITY]
        lt_o = lo_mtu - lf_o
        ltd_o = follow * vmd - vf_o
        ff_o, act_o, pas_o, iso_o = _fibre(
            general, lf_o, vf_o, w[cj + CAP * _X_OFS], r_o, w[cj + CAP * _X_OVMAX],
            w[cj + CAP * _X_OK], w[cj + CAP * _O_FMAX], w[cj + CAP * _O_LOPT], flags,
            fl_a, fl_b, fl_s, fv_a, fv_r, pe_l, pe_k, pe_s, fl_gen_o, fd, fe, srs_k, srs_x)
        ft_o = _sheet(lt_o, ltd_o, w[cj + CAP * _O_LTS], eps, shape, w[cj + CAP * _O_FMAX],
                      damp, den)

        comp = w[cj + CAP * _X_PRE] + d - xb
        f_ts = w[cj + CAP * _K_TS] * comp + w[cj + CAP * _TS_C] * (vmd - vb)
        f_ts = f_ts if f_ts > 0.0 else 0.0
        f_ts = 0.0 if comp <= 0.0 else f_ts
        f_out = 0.0 if (free_jaw and released) else f_ts

        # device.components at t_rel (exact) or the rig's linearization
        ts_ = t - w[cj + CAP * _X_TREL]
        ts_ = 0.0 if ts_ < 0.0 else ts_
        fstart = w[cj + CAP * _X_FSTART]
        f_offset = w[cj + CAP * _D_OFF]
        f_magnet = (fstart - f_offset) * vm.exp(-ts_ / w[cj + CAP * _D_TAU])
        f_vib = (w[cj + CAP * _D_VA] * fstart * vm.exp(-ts_ / w[cj + CAP * _D_VT])
                 * vm.sin(2.0 * math.pi * w[cj + CAP * _D_VF] * ts_))
        pen = xb - w[cj + CAP * _X_TRAVEL]
        f_end = w[cj + CAP * _D_EK] * vm.pow(pen, 1.5) * (1.0 + 1.5 * w[cj + CAP * _D_ED] * vb)
        f_end = f_end if f_end > 0.0 else 0.0
        f_end = f_end if pen > 0.0 else 0.0
        f_exact = f_offset + f_magnet + f_vib + f_end
        lin = w[cj + CAP * _X_MODE] > 0.5
        f_lin = (w[cj + CAP * _X_F0] + w[cj + CAP * _X_DFDX] * (xb - w[cj + CAP * _X_X0])
                 + w[cj + CAP * _X_DFDV] * (vb - w[cj + CAP * _X_V0])
                 + w[cj + CAP * _X_DFDT] * (t_rel - w[cj + CAP * _X_T0]))
        device_on = released and not free_jaw
        f_res = (f_lin if lin else f_exact) if device_on else f_out

        m_mand = w[cj + CAP * _M_MAND]
        a_m = (ft_c - ft_o - f_out - f_ext) / ((m_mand + w[cj + CAP * _C_M]) if rigid else m_mand)
        w[dj + CAP * L.CLOSER_FIBRE_LENGTH] = -vmd if rigid else vf_c
        w[dj + CAP * L.CLOSER_FIBRE_VELOCITY] = (-a_m if rigid
                                                 else (ft_c - ff_c) / w[cj + CAP * _C_M])
        w[dj + CAP * L.MANDIBLE_POSITION] = vmd
        w[dj + CAP * L.MANDIBLE_VELOCITY] = a_m
        w[dj + CAP * L.LOWER_BAR_POSITION] = vb if device_on else 0.0
        w[dj + CAP * L.LOWER_BAR_VELOCITY] = ((f_out - f_res) / w[cj + CAP * _M_BAR]
                                              if device_on else 0.0)
        w[dj + CAP * L.OPENER_FIBRE_LENGTH] = vf_o
        w[dj + CAP * L.OPENER_FIBRE_VELOCITY] = (ft_o - ff_o) / w[cj + CAP * _O_M]
        exact = device_on and not lin
        w[oj + CAP * 0] = t
        w[oj + CAP * 1] = f_out
        w[oj + CAP * 2] = f_res
        w[oj + CAP * 3] = (f_offset if exact else math.nan) if device_on else 0.0
        w[oj + CAP * 4] = (f_magnet if exact else math.nan) if device_on else 0.0
        w[oj + CAP * 5] = (f_vib if exact else math.nan) if device_on else 0.0
        w[oj + CAP * 6] = (f_end if exact else math.nan) if device_on else 0.0
        w[oj + CAP * 7] = d
        w[oj + CAP * 8] = vmd
        w[oj + CAP * 9] = xb
        w[oj + CAP * 10] = vb
        w[oj + CAP * 11] = act_c
        w[oj + CAP * 12] = pas_c
        w[oj + CAP * 13] = ft_c
        w[oj + CAP * 14] = lf_c
        w[oj + CAP * 15] = vf_c
        w[oj + CAP * 16] = lt_c
        w[oj + CAP * 17] = ltd_c
        w[oj + CAP * 18] = iso_c
        w[oj + CAP * 19] = act_o
        w[oj + CAP * 20] = pas_o
        w[oj + CAP * 21] = ft_o
        w[oj + CAP * 22] = lf_o
        w[oj + CAP * 23] = vf_o
        w[oj + CAP * 24] = lt_o
        w[oj + CAP * 25] = ltd_o
        w[oj + CAP * 26] = iso_o
        w[oj + CAP * 27] = a_m
        w[oj + CAP * 28] = 1.0 if released else 0.0
        w[oj + CAP * 29] = r_c
        w[oj + CAP * 30] = r_o
