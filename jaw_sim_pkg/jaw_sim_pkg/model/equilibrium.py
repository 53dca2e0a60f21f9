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

import dataclasses
import math

import numpy as np

from . import fibre, layout as L, tendinous_sheet, tooth_suspension
from ._jit import njit
from .conditions import FSTART_RANGE_N, Condition, ConditionError
from .parameters import INDEX


# parameter slots of each muscle: (tendon rest length, Fmax, optimal fibre length, type-2
# fraction) for the closer (row 0) and the opener (row 1)
_MUSCLE_SLOTS = np.array([[INDEX[f'{m}_tendon_rest_length'], INDEX[f'{m}_fmax'],
                           INDEX[f'{m}_optimal_fibre_length'], INDEX[f'{m}_type2_fraction']]
                          for m in ('closer', 'opener')], dtype=np.int64)
_T_EPS, _T_SHAPE = INDEX['tendon_strain_at_fmax'], INDEX['tendon_shape']
_T_LIN = INDEX['tendon_linear_fraction']
_FL_A, _FL_B, _FL_S, _SPREAD = (INDEX['fl_a'], INDEX['fl_b'], INDEX['fl_s'],
                                INDEX['sarcomere_length_spread'])
_PE_L, _PE_K, _PE_S = (INDEX['passive_slack_length'], INDEX['passive_stiffness'],
                       INDEX['passive_scale'])
_K_SLOW, _K_FAST, _V_SLOW, _V_FAST = (INDEX['k_slow'], INDEX['k_fast'], INDEX['vmax_slow'],
                                      INDEX['vmax_fast'])
_V_FLOOR = INDEX['vmax_recruitment_floor']
_F_REF, _F_OP = INDEX['reference_bite_force'], INDEX['opener_force']
_K_TS = INDEX['tooth_suspension_stiffness']
_C_NORM_REF, _O_NORM_REF = (INDEX['closer_norm_fibre_length_ref'],
                            INDEX['opener_norm_fibre_length_ref'])
_MO_REF = INDEX['reference_mouth_opening']
# outcome codes of _static_core
_OK, _NO_FIBRE, _BEYOND_CAPACITY, _PASSIVE_EXCEEDS = 0, 1, 2, 3


@njit
def _contact_core(p, mouth_opening_m):
    f_ref = p[_F_REF]
    f_op = p[_F_OP]
    d0 = f_ref / p[_K_TS]   # the suspension's pre-compression at the reference bite
    lc_ref = (p[_C_NORM_REF] * p[_MUSCLE_SLOTS[0, 2]] + d0
              + tendinous_sheet.length_at_force(f_ref + f_op, p[_MUSCLE_SLOTS[0, 0]], p[_T_EPS],
                                                p[_T_SHAPE], p[_MUSCLE_SLOTS[0, 1]], p[_T_LIN]))
    lo_ref = (p[_O_NORM_REF] * p[_MUSCLE_SLOTS[1, 2]] - d0
              + tendinous_sheet.length_at_force(f_op, p[_MUSCLE_SLOTS[1, 0]], p[_T_EPS],
                                                p[_T_SHAPE], p[_MUSCLE_SLOTS[1, 1]], p[_T_LIN]))
    dmo = mouth_opening_m - p[_MO_REF]
    return lc_ref + dmo, lo_ref - dmo


def contact_muscle_lengths(p: np.ndarray, mouth_opening_m: float) -> tuple[float, float]:
    """Closer and opener muscle lengths [m] with the teeth just touching at this opening."""
    return _contact_core(np.ascontiguousarray(p, dtype=np.float64), float(mouth_opening_m))


@njit
def _static_core(p, fstart_n, f_op, d0, lc_mtu, lo_mtu, flags, state, aux, info):
    """
    Fill ``state`` and ``aux`` of the static bite; return an outcome code (_OK or an error).

    On an error ``info`` gets (muscle: 0 closer, 1 opener; capacity or passive force [N]).
    One compiled call: a call from Python into a numba kernel costs microseconds, and the
    rig solves this once per loading sample.
    """
    r_c = 0.0
    r_o = 0.0
    for k in range(2):
        i_rest, i_fmax, i_lopt = _MUSCLE_SLOTS[k, 0], _MUSCLE_SLOTS[k, 1], _MUSCLE_SLOTS[k, 2]
        force = fstart_n + f_op if k == 0 else f_op
        mtu = lc_mtu if k == 0 else lo_mtu
        l_sheet = tendinous_sheet.length_at_force(force, p[i_rest], p[_T_EPS], p[_T_SHAPE],
                                                  p[i_fmax], p[_T_LIN])
        l_fibre = mtu - l_sheet
        info[0] = k
        if l_fibre <= 0.0:
            return _NO_FIBRE
        ln = l_fibre / p[i_lopt]
        fl = 1.0 if flags & L.NO_ACTIVE_FORCE_LENGTH else fibre.active_force_length_spread(
            ln, p[_FL_A], p[_FL_B], p[_FL_S], p[_SPREAD])
        per_r = p[i_fmax] * fl
        f_pe = p[i_fmax] * fibre.passive_force(ln, p[_PE_L], p[_PE_K], p[_PE_S])
        r = (force - f_pe) / per_r if per_r > 0 else np.inf
        if r > 1.0:
            info[1] = per_r + f_pe - (f_op if k == 0 else 0.0)
            return _BEYOND_CAPACITY
        if r < 0.0:
            info[1] = f_pe
            return _PASSIVE_EXCEEDS
        if k == 0:
            r_c = r
            state[L.CLOSER_FIBRE_LENGTH] = l_fibre
            aux[L.CLOSER_FIBRE_STATIC] = l_fibre
            aux[L.CLOSER_TENDON_RIGID_LENGTH] = l_sheet
        else:
            r_o = r
            state[L.OPENER_FIBRE_LENGTH] = l_fibre
            aux[L.OPENER_FIBRE_STATIC] = l_fibre
    for k in range(2):
        i_lopt, i_frac = _MUSCLE_SLOTS[k, 2], _MUSCLE_SLOTS[k, 3]
        r = r_c if k == 0 else r_o
        i_k = L.CLOSER_K if k == 0 else L.OPENER_K
        i_v = L.CLOSER_VMAX if k == 0 else L.OPENER_VMAX
        aux[i_k] = fibre.interpolate_fibre_type(p[i_frac], p[_K_SLOW], p[_K_FAST])
        vmax_full = fibre.interpolate_fibre_type(p[i_frac], p[_V_SLOW], p[_V_FAST])
        aux[i_v] = fibre.vmax_of_recruitment(vmax_full * p[i_lopt], r, p[_V_FLOOR])
    aux[L.CLOSER_RECRUITMENT] = r_c
    aux[L.OPENER_RECRUITMENT] = r_o
    aux[L.OPENER_FORCE] = f_op
    aux[L.FLAGS] = float(flags)
    aux[L.CLOSER_MTU_STATIC] = lc_mtu
    aux[L.OPENER_MTU_STATIC] = lo_mtu
    aux[L.SUSPENSION_PRECOMPRESSION] = d0
    aux[L.T_RELEASE] = 0.0
    return _OK


def static_inputs(p: np.ndarray, cond: Condition) -> tuple[float, int]:
    """Return (opener force [N], model flags) a static bite of ``cond`` is solved with."""
    flags = 0 if cond.ablation is None else L.ABLATIONS[cond.ablation]
    if cond.free_jaw:
        flags |= L.FREE_JAW
    f_op = p[INDEX['opener_force']] if cond.opener_force_n is None else cond.opener_force_n
    return float(f_op), flags


def static_state(p: np.ndarray, cond: Condition) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (state, aux) of the exact static bite for ``cond``.

    Raises ConditionError when the bite cannot be held: recruitment above 1 (beyond what the
    muscle can give at that opening) or below 0 (its passive force alone exceeds the force).
    """
    cond.validate()
    f_op, flags = static_inputs(p, cond)
    d0 = tooth_suspension.compression_at_force(cond.fstart_n,
                                               p[INDEX['tooth_suspension_stiffness']])
    lc_contact, lo_contact = contact_muscle_lengths(p, cond.mouth_opening_m)
    state = np.zeros(L.N_STATE)
    aux = np.zeros(L.N_AUX)
    info = np.zeros(2)
    code = _static_core(np.ascontiguousarray(p, dtype=np.float64), float(cond.fstart_n),
                        float(f_op), d0, lc_contact - d0, lo_contact + d0, flags, state, aux,
                        info)
    if code != _OK:
        muscle = 'closer' if info[0] == 0 else 'opener'
        at = f'at mouth opening {cond.mouth_opening_m * 1e3:g} mm'
        force = cond.fstart_n + f_op if muscle == 'closer' else f_op
        if code == _NO_FIBRE:
            raise ConditionError(f'the {muscle} fibres would have no length {at}')
        if code == _BEYOND_CAPACITY:
            raise ConditionError(
                f'{"initial force" if muscle == "closer" else "opener force"} = {force:g} N '
                f'is beyond what the {muscle}s can give {at} (at most {info[1]:.1f} N)')
        raise ConditionError(
            f'the {muscle}s\' passive force alone ({info[1]:.1f} N) exceeds the {muscle} force '
            f'{force:g} N {at}')
    aux[L.FSTART] = cond.fstart_n
    aux[L.MOUTH_OPENING] = cond.mouth_opening_m
    aux[L.TRAVEL] = cond.travel_m
    return state, aux


def closer_capacity_n(p: np.ndarray, mouth_opening_m: float) -> float:
    """Largest Fstart [N] the closers can hold at this opening (full recruitment)."""
    f_max = FSTART_RANGE_N[1]
    lo, hi = 0.0, 2000.0
    for _ in range(60):   # bisection: capacity is where recruitment reaches 1
        mid = 0.5 * (lo + hi)
        try:
            static_state(p, Condition(fstart_n=min(mid, f_max), mouth_opening_m=mouth_opening_m))
            ok = mid <= f_max
        except ConditionError:
            ok = False
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


# --- which bite forces a subject can hold ---------------------------------------------------
def holdable(p: np.ndarray, cond: Condition) -> bool:
    """Tell whether ``cond``'s static bite exists (recruitment of both muscles in 0-1)."""
    try:
        static_state(p, cond)
        return True
    except ConditionError:
        return False


def lowest_holdable_force_n(p: np.ndarray, cond: Condition) -> float:
    """
    Smallest bite force [N] with the closers' recruitment >= 0 under ``cond``'s geometry.

    At wide openings the stretched closers press the teeth on the bars by their passive force
    alone; no static equilibrium exists below it (static_state says recruitment < 0).  The
    subject's ramp starts there, at zero recruitment.  ``inf`` when no force is holdable.
    """
    lo_f = FSTART_RANGE_N[0]
    if holdable(p, dataclasses.replace(cond, fstart_n=lo_f)):
        return lo_f
    lo, hi = lo_f, cond.fstart_n
    if not holdable(p, cond):
        # some force between the passive one and the capacity is holdable at most openings
        hi = closer_capacity_n(p, cond.mouth_opening_m)
        if not holdable(p, dataclasses.replace(cond, fstart_n=max(hi, lo_f))):
            return math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holdable(p, dataclasses.replace(cond, fstart_n=mid)) else (mid, hi)
    return hi


def highest_holdable_force_n(p: np.ndarray, cond: Condition) -> float:
    """Largest bite force [N] the closers can give under ``cond`` (full recruitment)."""
    if cond.opener_force_n is None:
        return closer_capacity_n(p, cond.mouth_opening_m)
    lo, hi = lowest_holdable_force_n(p, cond), FSTART_RANGE_N[1]
    if holdable(p, dataclasses.replace(cond, fstart_n=hi)):
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holdable(p, dataclasses.replace(cond, fstart_n=mid)) else (lo, mid)
    return lo
