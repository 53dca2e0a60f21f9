"""
Right-hand side of the jaw system: mandible, lower bar, and two muscles with internal masses.

One degree of freedom along the line of action (closing positive) plus the intramuscular
movement of each muscle's internal mass between its fibres and its tendinous sheet:

    m_internal dv_fibre/dt = F_tendon - F_fibre              (each muscle)
    m_mandible a_mandible  = F_closers - F_openers - F_output (F_closers/openers: sheet forces)
    m_lower_bar a_bar      = F_output - F_resistance          (after release; held before)

F_output is the force in the tooth suspension, so F_output = Fclosers - Fopeners - m a, as the
paper defines it.  ``evaluate`` fills the derivative and every recorded channel at once, so the
integrator, the rig and the analysis read the same numbers.
"""

import math

import numpy as np

from . import device, fibre, layout as L, tendinous_sheet, tooth_suspension
from ._jit import njit, njit_inline
from .parameters import INDEX

# parameter slots as compile-time constants
_FL_A, _FL_B, _FL_S = INDEX['fl_a'], INDEX['fl_b'], INDEX['fl_s']
_FV_A, _FV_R = INDEX['fv_eccentric_asymptote'], INDEX['fv_eccentric_slope_ratio']
_PE_L, _PE_K, _PE_S = (INDEX['passive_slack_length'], INDEX['passive_stiffness'],
                       INDEX['passive_scale'])
_T_EPS, _T_SHAPE, _T_DAMP = (INDEX['tendon_strain_at_fmax'], INDEX['tendon_shape'],
                             INDEX['tendon_damping'])
_T_LIN = INDEX['tendon_linear_fraction']
_C_FMAX, _C_LOPT, _C_LTS, _C_M = (INDEX['closer_fmax'], INDEX['closer_optimal_fibre_length'],
                                  INDEX['closer_tendon_rest_length'],
                                  INDEX['closer_internal_mass'])
_O_FMAX, _O_LOPT, _O_LTS, _O_M = (INDEX['opener_fmax'], INDEX['opener_optimal_fibre_length'],
                                  INDEX['opener_tendon_rest_length'],
                                  INDEX['opener_internal_mass'])
_M_MAND, _M_BAR = INDEX['mandible_mass'], INDEX['lower_bar_mass']
_K_TS = INDEX['tooth_suspension_stiffness']
_D_OFF, _D_TAU = INDEX['device_offset_force'], INDEX['device_magnet_time_constant']
_D_GAP = INDEX['device_magnet_gap']
_D_VA, _D_VF, _D_VT = (INDEX['device_vibration_amplitude'], INDEX['device_vibration_frequency'],
                       INDEX['device_vibration_time_constant'])
_D_EK, _D_ED = INDEX['device_end_stiffness'], INDEX['device_end_damping']
# candidate mechanisms (zero = off: the paper's model)
_HYOID = INDEX['hyoid_follow_fraction']
_FD, _FE = INDEX['force_depression'], INDEX['force_enhancement']
_SRS_K, _SRS_X = INDEX['short_range_stiffness'], INDEX['short_range_extent']
_RFX_D, _RFX_L, _RFX_T = (INDEX['reflex_depth'], INDEX['reflex_latency'],
                          INDEX['reflex_time_constant'])
_DEA_D, _DEA_T = INDEX['deactivation_depth'], INDEX['deactivation_time_constant']
_SPREAD = INDEX['sarcomere_length_spread']
_TS_C = INDEX['tooth_suspension_damping']

# a plug-in's state hook: off in this module's kernel; ``model.state_hook`` compiles a copy of
# ``evaluate_into`` with these globals replaced (numba freezes globals at compile time, so the
# plain kernel keeps no trace of the hook, and the hooked one calls it directly)
_STATE_HOOK = False
_HOOK_M, _HOOK_N_M, _HOOK_OUT, _HOOK_Q = L.N_AUX, 9, L.N_AUX + 9, L.N_AUX + 13


@njit
def _state_hook(t_s, y, m, q, out):
    """Stand-in for a plug-in's state hook (never called: ``_STATE_HOOK`` is False)."""


@njit_inline
def fibre_force(l_fibre, v_fibre, l_static, recruitment, vmax, k, fmax, l_opt, p, flags, out3):
    """
    Fibre force [N] = active + passive; ``out3`` gets (active, passive, isometric active).

    ``l_static`` is the fibre length of the static bite, the reference of the history- and
    short-range mechanisms (all off in the paper's model).
    """
    ln = l_fibre / l_opt
    if flags & L.NO_ACTIVE_FORCE_LENGTH:
        fl = 1.0
    else:
        fl = fibre.active_force_length_spread(ln, p[_FL_A], p[_FL_B], p[_FL_S], p[_SPREAD])
    if flags & L.NO_FORCE_VELOCITY:
        fv = 1.0
    else:
        fv = fibre.force_velocity(-v_fibre / vmax, k, p[_FV_A], p[_FV_R])
    iso = recruitment * fmax * fl
    active = iso * fv
    dl = (l_fibre - l_static) / l_opt       # stretch (+) or shortening (-) since the bite
    if p[_FD] != 0.0 and dl < 0.0:
        active *= max(0.0, 1.0 + p[_FD] * dl)
    if p[_FE] != 0.0 and dl > 0.0:
        active *= 1.0 + p[_FE] * dl
    if p[_SRS_K] != 0.0:
        # attached cross-bridges: elastic up to the extent, then detaching
        x_c = p[_SRS_X]
        ad = abs(dl)
        x = ad if ad <= x_c else x_c * math.exp(-(ad - x_c) / x_c)
        active += recruitment * fmax * p[_SRS_K] * math.copysign(x, dl)
        if active < 0.0:
            active = 0.0
    passive = fmax * fibre.passive_force(ln, p[_PE_L], p[_PE_K], p[_PE_S])
    out3[0] = active
    out3[1] = passive
    out3[2] = iso
    return active + passive


@njit_inline
def resistance(t, x_bar, v_bar, p, aux, out5):
    """Fresistance and its components [N] at simulated time ``t`` (exact or linearized)."""
    t_rel = t - aux[L.T_RELEASE]
    if aux[L.RESISTANCE_MODE] > 0.5:
        # the rig's block coupling: the device node's linearization over this block
        f = (aux[L.RES_F0] + aux[L.RES_DFDX] * (x_bar - aux[L.RES_X0])
             + aux[L.RES_DFDV] * (v_bar - aux[L.RES_V0])
             + aux[L.RES_DFDT] * (t_rel - aux[L.RES_T0]))
        out5[0] = f
        out5[1] = math.nan
        out5[2] = math.nan
        out5[3] = math.nan
        out5[4] = math.nan
        return f
    device.components(t_rel, x_bar, v_bar, aux[L.FSTART], aux[L.TRAVEL], p[_D_OFF], p[_D_TAU],
                      p[_D_GAP], p[_D_VA], p[_D_VF], p[_D_VT], p[_D_EK], p[_D_ED], out5)
    return out5[0]


@njit
def table_value(aux, start, t_rel):
    """Linear interpolation in one of the plug-in time tables (layout.TABLE_*)."""
    x = t_rel / aux[L.TABLE_DT_S]
    if x <= 0.0:
        return aux[start]
    i = int(x)
    if i >= L.TABLE_LEN - 1:
        return aux[start + L.TABLE_LEN - 1]
    w = x - i
    return aux[start + i] * (1.0 - w) + aux[start + i + 1] * w


@njit
def evaluate(t, y, p, aux, dy, obs):
    """Fill the state derivative ``dy`` and the recorded channels ``obs`` (layout.CHANNELS)."""
    evaluate_into(t, y, p, aux, dy, obs, np.empty(5))


@njit
def evaluate_into(t, y, p, aux, dy, obs, tmp):
    """
    Do what ``evaluate`` does, with ``tmp`` (5 floats) as scratch.

    The integrator calls this form with scratch it allocated once per trial: an allocation
    per right-hand side would cost as much as the physics.
    """
    flags = int(aux[L.FLAGS])
    released = aux[L.RELEASED] > 0.5
    free_jaw = (flags & L.FREE_JAW) != 0
    rigid = (flags & L.RIGID_CLOSER_TENDON) != 0
    d = y[L.MANDIBLE_POSITION]
    vm = y[L.MANDIBLE_VELOCITY]
    xb = y[L.LOWER_BAR_POSITION]
    vb = y[L.LOWER_BAR_VELOCITY]
    t_rel = t - aux[L.T_RELEASE] if released else 0.0

    # closer recruitment: constant in the paper; reflex and deactivation mechanisms lower it
    r_c = aux[L.CLOSER_RECRUITMENT]
    if p[_RFX_D] != 0.0 and t_rel > p[_RFX_L]:
        r_c *= 1.0 - p[_RFX_D] * (1.0 - math.exp(-(t_rel - p[_RFX_L]) / p[_RFX_T]))
    if p[_DEA_D] != 0.0 and t_rel > 0.0:
        r_c *= 1.0 - p[_DEA_D] * (1.0 - math.exp(-t_rel / p[_DEA_T]))
    r_o = aux[L.OPENER_RECRUITMENT]
    f_ext = 0.0
    if aux[L.HAS_TABLES] > 0.5 and released:
        f_ext = table_value(aux, L.TABLE_FORCE, t_rel)
        r_c *= table_value(aux, L.TABLE_CLOSER_GAIN, t_rel)
        r_o *= table_value(aux, L.TABLE_OPENER_GAIN, t_rel)

    # closers: muscle length shortens 1:1 with closing
    lc_mtu = aux[L.CLOSER_MTU_STATIC] - d
    if rigid:
        lt_c = aux[L.CLOSER_TENDON_RIGID_LENGTH]
        lf_c = lc_mtu - lt_c
        vf_c = -vm
        ltd_c = 0.0
        ft_c = 0.0      # the fibres' force, below (it depends on the recruitment)
    else:
        lf_c = y[L.CLOSER_FIBRE_LENGTH]
        vf_c = y[L.CLOSER_FIBRE_VELOCITY]
        lt_c = lc_mtu - lf_c
        ltd_c = -vm - vf_c
        ft_c = tendinous_sheet.force(lt_c, ltd_c, p[_C_LTS], p[_T_EPS], p[_T_SHAPE], p[_C_FMAX],
                                     p[_T_DAMP], p[_T_LIN])

    # openers: lengthen 1:1 with closing, less what the hyoid (their origin) follows
    follow = 1.0 - p[_HYOID]
    lo_mtu = aux[L.OPENER_MTU_STATIC] + follow * d
    lf_o = y[L.OPENER_FIBRE_LENGTH]
    vf_o = y[L.OPENER_FIBRE_VELOCITY]
    lt_o = lo_mtu - lf_o
    ltd_o = follow * vm - vf_o
    ft_o = tendinous_sheet.force(lt_o, ltd_o, p[_O_LTS], p[_T_EPS], p[_T_SHAPE], p[_O_FMAX],
                                 p[_T_DAMP], p[_T_LIN])

    # bite force in the tooth suspension; the free jaw loses its bite at the release
    if free_jaw and released:
        f_out = 0.0
    else:
        f_out = tooth_suspension.force(aux[L.SUSPENSION_PRECOMPRESSION] + d - xb, p[_K_TS],
                                       vm - vb, p[_TS_C])

    f_bar = 0.0
    if _STATE_HOOK:
        # a plug-in's state hook (model.state_hook): it sees the state, the sheets and the
        # muscle forces, then adds forces and scales the recruitment (compiled in only when a
        # hooked kernel is built; this branch is gone from the plain kernel)
        hm = aux[_HOOK_M:_HOOK_M + _HOOK_N_M]
        if rigid:
            ft_c = fibre_force(lf_c, vf_c, aux[L.CLOSER_FIBRE_STATIC], r_c, aux[L.CLOSER_VMAX],
                               aux[L.CLOSER_K], p[_C_FMAX], p[_C_LOPT], p, flags, tmp)
        hm[0] = lt_c
        hm[1] = ltd_c
        hm[2] = ft_c
        hm[3] = lt_o
        hm[4] = ltd_o
        hm[5] = ft_o
        hm[6] = f_out
        hm[7] = aux[L.CLOSER_FIBRE_STATIC]
        hm[8] = aux[L.OPENER_FIBRE_STATIC]
        ho = aux[_HOOK_OUT:_HOOK_OUT + 4]
        ho[0] = 0.0
        ho[1] = 0.0
        ho[2] = 1.0
        ho[3] = 1.0
        _state_hook(t - aux[L.T_RELEASE], y, hm, aux[_HOOK_Q:], ho)
        f_ext += ho[0]
        f_bar = ho[1]
        r_c *= ho[2]
        r_o *= ho[3]

    ff_c = fibre_force(lf_c, vf_c, aux[L.CLOSER_FIBRE_STATIC], r_c, aux[L.CLOSER_VMAX],
                       aux[L.CLOSER_K], p[_C_FMAX], p[_C_LOPT], p, flags, tmp)
    act_c, pas_c, iso_c = tmp[0], tmp[1], tmp[2]
    if rigid:
        ft_c = ff_c
    ff_o = fibre_force(lf_o, vf_o, aux[L.OPENER_FIBRE_STATIC], r_o, aux[L.OPENER_VMAX],
                       aux[L.OPENER_K], p[_O_FMAX], p[_O_LOPT], p, flags, tmp)
    act_o, pas_o, iso_o = tmp[0], tmp[1], tmp[2]

    # resistance of the device
    if released and not free_jaw:
        f_res = resistance(t, xb, vb, p, aux, tmp)
    else:
        f_res = f_out   # held: the solenoid takes whatever the bite gives
        tmp[0] = f_res
        tmp[1] = 0.0
        tmp[2] = 0.0
        tmp[3] = 0.0
        tmp[4] = 0.0

    if rigid:
        a_m = (ft_c - ft_o - f_out - f_ext) / (p[_M_MAND] + p[_C_M])
        dy[L.CLOSER_FIBRE_LENGTH] = -vm
        dy[L.CLOSER_FIBRE_VELOCITY] = -a_m
    else:
        a_m = (ft_c - ft_o - f_out - f_ext) / p[_M_MAND]
        dy[L.CLOSER_FIBRE_LENGTH] = vf_c
        dy[L.CLOSER_FIBRE_VELOCITY] = (ft_c - ff_c) / p[_C_M]
    dy[L.MANDIBLE_POSITION] = vm
    dy[L.MANDIBLE_VELOCITY] = a_m
    if released and not free_jaw:
        dy[L.LOWER_BAR_POSITION] = vb
        dy[L.LOWER_BAR_VELOCITY] = (f_out - f_res - f_bar) / p[_M_BAR]
    else:
        dy[L.LOWER_BAR_POSITION] = 0.0
        dy[L.LOWER_BAR_VELOCITY] = 0.0
    dy[L.OPENER_FIBRE_LENGTH] = vf_o
    dy[L.OPENER_FIBRE_VELOCITY] = (ft_o - ff_o) / p[_O_M]

    obs[0] = t
    obs[1] = f_out
    obs[2] = f_res
    obs[3] = tmp[1]
    obs[4] = tmp[2]
    obs[5] = tmp[3]
    obs[6] = tmp[4]
    obs[7] = d
    obs[8] = vm
    obs[9] = xb
    obs[10] = vb
    obs[11] = act_c
    obs[12] = pas_c
    obs[13] = ft_c
    obs[14] = lf_c
    obs[15] = vf_c
    obs[16] = lt_c
    obs[17] = ltd_c
    obs[18] = iso_c
    obs[19] = act_o
    obs[20] = pas_o
    obs[21] = ft_o
    obs[22] = lf_o
    obs[23] = vf_o
    obs[24] = lt_o
    obs[25] = ltd_o
    obs[26] = iso_o
    obs[27] = a_m
    obs[28] = 1.0 if released else 0.0
    obs[29] = r_c
    obs[30] = r_o


@njit
def rhs(t, y, p, aux, dy):
    """State derivative only (for the integrators)."""
    obs = np.empty(L.N_CHANNELS)
    evaluate(t, y, p, aux, dy, obs)
