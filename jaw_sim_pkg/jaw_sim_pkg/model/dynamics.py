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


@njit_inline
def closer_recruitment(t_rel, p, aux):
    """Return the closers' recruitment [1]: the paper's, less a reflex's or deactivation's."""
    r_c = aux[L.CLOSER_RECRUITMENT]
    if p[_RFX_D] != 0.0 and t_rel > p[_RFX_L]:
        r_c *= 1.0 - p[_RFX_D] * (1.0 - math.exp(-(t_rel - p[_RFX_L]) / p[_RFX_T]))
    if p[_DEA_D] != 0.0 and t_rel > 0.0:
        r_c *= 1.0 - p[_DEA_D] * (1.0 - math.exp(-t_rel / p[_DEA_T]))
    return r_c


@njit_inline
def sheet(l_muscle, v_muscle, l_fibre, v_fibre, l_rest, fmax, p):
    """
    One muscle's tendinous sheet: (length [m], lengthening velocity [m/s], force [N]).

    The sheet takes the muscle's length ``l_muscle`` (velocity ``v_muscle``) less its fibres'.
    """
    l_sheet = l_muscle - l_fibre
    v_sheet = v_muscle - v_fibre
    return l_sheet, v_sheet, tendinous_sheet.force(l_sheet, v_sheet, l_rest, p[_T_EPS],
                                                   p[_T_SHAPE], fmax, p[_T_DAMP], p[_T_LIN])


@njit_inline
def output_force(d, vm, xb, vb, bite_lost, p, aux):
    """Foutput [N], the bite force in the tooth suspension; 0 once the free jaw lost its bite."""
    if bite_lost:
        return 0.0
    return tooth_suspension.force(aux[L.SUSPENSION_PRECOMPRESSION] + d - xb, p[_K_TS], vm - vb,
                                  p[_TS_C])


@njit_inline
def apply_state_hook(t, y, p, aux, flags, rigid, closer, opener, f_out, r_c, r_o, tmp):
    """
    Call a plug-in's state hook: (force on the mandible, on the bar [N], r_c, r_o) after it.

    ``closer`` and ``opener`` are each muscle's (sheet length, its velocity, sheet force); a
    rigid closer sheet's force is its fibres' (at the recruitment before the hook).
    """
    lt_c, ltd_c, ft_c, lf_c, vf_c = closer
    lt_o, ltd_o, ft_o = opener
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
    return ho[0], ho[1], r_c * ho[2], r_o * ho[3]


@njit_inline
def resistance_or_hold(t, xb, vb, f_out, bar_free, p, aux, out5):
    """Fresistance [N], components in ``out5``; held, the solenoid takes what the bite gives."""
    if bar_free:
        return resistance(t, xb, vb, p, aux, out5)
    out5[0] = f_out
    out5[1] = 0.0
    out5[2] = 0.0
    out5[3] = 0.0
    out5[4] = 0.0
    return f_out


@njit_inline
def accelerations(y, rigid, bar_free, ft_c, ff_c, ft_o, ff_o, f_out, f_ext, f_res, f_bar, p, dy):
    """
    Write the state derivative into ``dy`` from the forces [N]; return the mandible's [m/s2].

    ``ft`` are the sheet forces, ``ff`` the fibre forces; a rigid closer sheet moves the
    closers' internal mass with the mandible.
    """
    vm = y[L.MANDIBLE_VELOCITY]
    if rigid:
        a_m = (ft_c - ft_o - f_out - f_ext) / (p[_M_MAND] + p[_C_M])
        dy[L.CLOSER_FIBRE_LENGTH] = -vm
        dy[L.CLOSER_FIBRE_VELOCITY] = -a_m
    else:
        a_m = (ft_c - ft_o - f_out - f_ext) / p[_M_MAND]
        dy[L.CLOSER_FIBRE_LENGTH] = y[L.CLOSER_FIBRE_VELOCITY]
        dy[L.CLOSER_FIBRE_VELOCITY] = (ft_c - ff_c) / p[_C_M]
    dy[L.MANDIBLE_POSITION] = vm
    dy[L.MANDIBLE_VELOCITY] = a_m
    if bar_free:
        dy[L.LOWER_BAR_POSITION] = y[L.LOWER_BAR_VELOCITY]
        dy[L.LOWER_BAR_VELOCITY] = (f_out - f_res - f_bar) / p[_M_BAR]
    else:
        dy[L.LOWER_BAR_POSITION] = 0.0
        dy[L.LOWER_BAR_VELOCITY] = 0.0
    dy[L.OPENER_FIBRE_LENGTH] = y[L.OPENER_FIBRE_VELOCITY]
    dy[L.OPENER_FIBRE_VELOCITY] = (ft_o - ff_o) / p[_O_M]
    return a_m


# the channels of one muscle, from its active force on (layout.CHANNELS); the openers' the same
_MUSCLE_CHANNELS = ('active_force_n', 'passive_force_n', 'tendon_force_n', 'fibre_length_m',
                    'fibre_velocity_m_s', 'tendon_length_m', 'tendon_velocity_m_s',
                    'isometric_active_force_n')
_CLOSER_CH, _OPENER_CH = L.CH['closer_active_force_n'], L.CH['opener_active_force_n']
assert all(L.CHANNELS[_CLOSER_CH + i] == 'closer_' + c
           and L.CHANNELS[_OPENER_CH + i] == 'opener_' + c for i, c in enumerate(_MUSCLE_CHANNELS))


@njit_inline
def record_muscle(obs, first, fibre3, ft, lf, vf, lt, ltd):
    """One muscle's 8 channels from ``obs[first]`` on; ``fibre3`` as ``fibre_force`` left it."""
    obs[first] = fibre3[0]
    obs[first + 1] = fibre3[1]
    obs[first + 2] = ft
    obs[first + 3] = lf
    obs[first + 4] = vf
    obs[first + 5] = lt
    obs[first + 6] = ltd
    obs[first + 7] = fibre3[2]


@njit_inline
def record_jaw(obs, t, y, f_out, f_res, device5, a_m, released, r_c, r_o):
    """Record the channels of the jaw, the device and the recruitment (all but the muscles')."""
    obs[0] = t
    obs[1] = f_out
    obs[2] = f_res
    obs[3] = device5[1]
    obs[4] = device5[2]
    obs[5] = device5[3]
    obs[6] = device5[4]
    obs[7] = y[L.MANDIBLE_POSITION]
    obs[8] = y[L.MANDIBLE_VELOCITY]
    obs[9] = y[L.LOWER_BAR_POSITION]
    obs[10] = y[L.LOWER_BAR_VELOCITY]
    obs[27] = a_m
    obs[28] = 1.0 if released else 0.0
    obs[29] = r_c
    obs[30] = r_o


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
    bar_free = released and not free_jaw
    d = y[L.MANDIBLE_POSITION]
    vm = y[L.MANDIBLE_VELOCITY]
    t_rel = t - aux[L.T_RELEASE] if released else 0.0

    r_c = closer_recruitment(t_rel, p, aux)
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
        lt_c, ltd_c, ft_c = sheet(lc_mtu, -vm, lf_c, vf_c, p[_C_LTS], p[_C_FMAX], p)
    # openers: lengthen 1:1 with closing, less what the hyoid (their origin) follows
    follow = 1.0 - p[_HYOID]
    lf_o = y[L.OPENER_FIBRE_LENGTH]
    vf_o = y[L.OPENER_FIBRE_VELOCITY]
    lt_o, ltd_o, ft_o = sheet(aux[L.OPENER_MTU_STATIC] + follow * d, follow * vm, lf_o, vf_o,
                              p[_O_LTS], p[_O_FMAX], p)

    xb = y[L.LOWER_BAR_POSITION]
    vb = y[L.LOWER_BAR_VELOCITY]
    f_out = output_force(d, vm, xb, vb, free_jaw and released, p, aux)
    f_bar = 0.0
    if _STATE_HOOK:     # compiled in only when a hooked kernel is built (``model.state_hook``)
        f_hook, f_bar, r_c, r_o = apply_state_hook(t, y, p, aux, flags, rigid,
                                                   (lt_c, ltd_c, ft_c, lf_c, vf_c),
                                                   (lt_o, ltd_o, ft_o), f_out, r_c, r_o, tmp)
        f_ext += f_hook

    ff_c = fibre_force(lf_c, vf_c, aux[L.CLOSER_FIBRE_STATIC], r_c, aux[L.CLOSER_VMAX],
                       aux[L.CLOSER_K], p[_C_FMAX], p[_C_LOPT], p, flags, tmp)
    if rigid:
        ft_c = ff_c
    record_muscle(obs, _CLOSER_CH, tmp, ft_c, lf_c, vf_c, lt_c, ltd_c)
    ff_o = fibre_force(lf_o, vf_o, aux[L.OPENER_FIBRE_STATIC], r_o, aux[L.OPENER_VMAX],
                       aux[L.OPENER_K], p[_O_FMAX], p[_O_LOPT], p, flags, tmp)
    record_muscle(obs, _OPENER_CH, tmp, ft_o, lf_o, vf_o, lt_o, ltd_o)

    f_res = resistance_or_hold(t, xb, vb, f_out, bar_free, p, aux, tmp)
    a_m = accelerations(y, rigid, bar_free, ft_c, ff_c, ft_o, ff_o, f_out, f_ext, f_res, f_bar,
                        p, dy)
    record_jaw(obs, t, y, f_out, f_res, tmp, a_m, released, r_c, r_o)


@njit
def rhs(t, y, p, aux, dy):
    """State derivative only (for the integrators)."""
    obs = np.empty(L.N_CHANNELS)
    evaluate(t, y, p, aux, dy, obs)
