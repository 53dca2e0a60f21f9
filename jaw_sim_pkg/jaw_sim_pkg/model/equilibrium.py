"""
Exact static equilibrium before unloading, and the muscle geometry it fixes.

Geometry: each muscle's length changes 1:1 with travel along the single line of action.  The
reference bite (Fstart = 100 N at MO 33.5 mm, Fopeners as tuned) puts the closer fibres at
1.22 and the opener fibres at 0.71 optimal lengths; the muscle lengths at contact (teeth just
touching the bars) follow from that bite by adding the tendinous-sheet length and the
pre-compression of the tooth suspension.  Any other bite is then solved exactly: the sheet
length follows from its force, the fibre length from the muscle length, and the recruitment
by inverting the fibres' static force (active force-length plus passive force).
"""

from __future__ import annotations

import numpy as np

from . import fibre, layout as L, tendinous_sheet, tooth_suspension
from .conditions import Condition, ConditionError
from .parameters import INDEX as P


def _sheet_length(p, muscle, force_n):
    return tendinous_sheet.length_at_force(
        force_n, p[P[f'{muscle}_tendon_rest_length']], p[P['tendon_strain_at_fmax']],
        p[P['tendon_shape']], p[P[f'{muscle}_fmax']])


def _static_fibre_force_per_recruitment(p, muscle, l_fibre_m, flags):
    """Active force per unit recruitment and passive force [N] at rest at ``l_fibre_m``."""
    fmax = p[P[f'{muscle}_fmax']]
    ln = l_fibre_m / p[P[f'{muscle}_optimal_fibre_length']]
    fl = 1.0 if flags & L.NO_ACTIVE_FORCE_LENGTH else fibre.active_force_length_spread(
        ln, p[P['fl_a']], p[P['fl_b']], p[P['fl_s']], p[P['sarcomere_length_spread']])
    fpe = fmax * fibre.passive_force(ln, p[P['passive_slack_length']], p[P['passive_stiffness']],
                                     p[P['passive_scale']])
    return fmax * fl, fpe


def contact_muscle_lengths(p: np.ndarray, mouth_opening_m: float) -> tuple[float, float]:
    """Closer and opener muscle lengths [m] with the teeth just touching at this opening."""
    f_ref = p[P['reference_bite_force']]
    f_op = p[P['opener_force']]
    d0 = tooth_suspension.compression_at_force(f_ref, p[P['tooth_suspension_stiffness']])
    lc_ref = (p[P['closer_norm_fibre_length_ref']] * p[P['closer_optimal_fibre_length']]
              + _sheet_length(p, 'closer', f_ref + f_op) + d0)
    lo_ref = (p[P['opener_norm_fibre_length_ref']] * p[P['opener_optimal_fibre_length']]
              + _sheet_length(p, 'opener', f_op) - d0)
    dmo = mouth_opening_m - p[P['reference_mouth_opening']]
    return lc_ref + dmo, lo_ref - dmo


def static_state(p: np.ndarray, cond: Condition) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (state, aux) of the exact static bite for ``cond``.

    Raises ConditionError when the bite cannot be held: recruitment above 1 (beyond what the
    muscle can give at that opening) or below 0 (its passive force alone exceeds the force).
    """
    cond.validate()
    flags = 0 if cond.ablation is None else L.ABLATIONS[cond.ablation]
    if cond.free_jaw:
        flags |= L.FREE_JAW
    f_op = p[P['opener_force']] if cond.opener_force_n is None else cond.opener_force_n
    f_cl = cond.fstart_n + f_op
    d0 = tooth_suspension.compression_at_force(cond.fstart_n, p[P['tooth_suspension_stiffness']])
    lc_contact, lo_contact = contact_muscle_lengths(p, cond.mouth_opening_m)
    lc_mtu, lo_mtu = lc_contact - d0, lo_contact + d0

    state = np.zeros(L.N_STATE)
    aux = np.zeros(L.N_AUX)
    recruit = {}
    for muscle, mtu, force in (('closer', lc_mtu, f_cl), ('opener', lo_mtu, f_op)):
        l_sheet = _sheet_length(p, muscle, force)
        l_fibre = mtu - l_sheet
        if l_fibre <= 0.0:
            raise ConditionError(f'the {muscle} fibres would have no length at mouth opening '
                                 f'{cond.mouth_opening_m * 1e3:g} mm')
        per_r, f_pe = _static_fibre_force_per_recruitment(p, muscle, l_fibre, flags)
        r = (force - f_pe) / per_r if per_r > 0 else np.inf
        if r > 1.0:
            cap = per_r + f_pe - (f_op if muscle == 'closer' else 0.0)
            raise ConditionError(
                f'{"initial force" if muscle == "closer" else "opener force"} = {force:g} N '
                f'is beyond what the {muscle}s can give at mouth opening '
                f'{cond.mouth_opening_m * 1e3:g} mm (at most {cap:.1f} N)')
        if r < 0.0:
            raise ConditionError(
                f'the {muscle}s\' passive force alone ({f_pe:.1f} N) exceeds the {muscle} force '
                f'{force:g} N at mouth opening {cond.mouth_opening_m * 1e3:g} mm')
        recruit[muscle] = r
        idx = L.CLOSER_FIBRE_LENGTH if muscle == 'closer' else L.OPENER_FIBRE_LENGTH
        state[idx] = l_fibre
        aux[L.CLOSER_FIBRE_STATIC if muscle == 'closer' else L.OPENER_FIBRE_STATIC] = l_fibre
        if muscle == 'closer':
            aux[L.CLOSER_TENDON_RIGID_LENGTH] = l_sheet

    for muscle, i_k, i_v, i_r in (('closer', L.CLOSER_K, L.CLOSER_VMAX, L.CLOSER_RECRUITMENT),
                                  ('opener', L.OPENER_K, L.OPENER_VMAX, L.OPENER_RECRUITMENT)):
        frac2 = p[P[f'{muscle}_type2_fraction']]
        aux[i_k] = fibre.interpolate_fibre_type(frac2, p[P['k_slow']], p[P['k_fast']])
        vmax_full = fibre.interpolate_fibre_type(frac2, p[P['vmax_slow']], p[P['vmax_fast']])
        aux[i_v] = fibre.vmax_of_recruitment(
            vmax_full * p[P[f'{muscle}_optimal_fibre_length']], recruit[muscle],
            p[P['vmax_recruitment_floor']])
        aux[i_r] = recruit[muscle]

    aux[L.FSTART] = cond.fstart_n
    aux[L.MOUTH_OPENING] = cond.mouth_opening_m
    aux[L.TRAVEL] = cond.travel_m
    aux[L.OPENER_FORCE] = f_op
    aux[L.FLAGS] = float(flags)
    aux[L.CLOSER_MTU_STATIC] = lc_mtu
    aux[L.OPENER_MTU_STATIC] = lo_mtu
    aux[L.SUSPENSION_PRECOMPRESSION] = d0
    aux[L.T_RELEASE] = 0.0
    return state, aux


def closer_capacity_n(p: np.ndarray, mouth_opening_m: float) -> float:
    """Largest Fstart [N] the closers can hold at this opening (full recruitment)."""
    lo, hi = 0.0, 2000.0
    for _ in range(60):   # bisection: capacity is where recruitment reaches 1
        mid = 0.5 * (lo + hi)
        try:
            static_state(p, Condition(fstart_n=min(mid, 600.0), mouth_opening_m=mouth_opening_m))
            ok = mid <= 600.0
        except ConditionError:
            ok = False
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo
