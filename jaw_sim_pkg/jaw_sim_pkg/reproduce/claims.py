"""
The paper's reported numbers (claims R1-R16) and the model's value for each.

Every model value is computed here from simulations; nothing is typed in.  Tolerances follow
the issue: +-10 % relative, +-2 N for forces, +-0.02 for normalized lengths.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import Condition, simulate_batch
from ..model.parameters import INDEX, defaults

MM = 1e-3


@dataclasses.dataclass
class Claim:
    id: str
    claim: str
    paper: float
    model: float
    unit: str
    tolerance: float          # absolute, in ``unit``
    note: str = ''
    ends: tuple = ()          # for a range claim: ((paper_lo, model_lo), (paper_hi, model_hi))

    @property
    def passed(self) -> bool:
        pairs = self.ends or ((self.paper, self.model),)
        return bool(all(np.isfinite(m) and abs(m - pp) <= self.tolerance for pp, m in pairs))

    def as_dict(self) -> dict:
        return {'id': self.id, 'claim': self.claim, 'paper': self.paper,
                'model': None if not np.isfinite(self.model) else round(float(self.model), 6),
                'unit': self.unit, 'tolerance': self.tolerance, 'pass': self.passed,
                'note': self.note}


def _rel(x):
    return abs(x) * 0.10


FORCE_TOL = 2.0
LENGTH_TOL = 0.02

# conditions simulated for the claims
REF = Condition(100.0, 0.0335, 0.0037)
REF_40 = Condition(40.0, 0.0335, 0.0037)
R9_COND = Condition(100.0, 0.0335, 0.008)
MO_GRID_100 = [Condition(100.0, mo, 0.0037) for mo in (0.0245, 0.0275, 0.0305, 0.0335)]
FREE_FORCES = (40.0, 100.0, 200.0)
FREE_TRAVELS_MM = (2.0, 4.0, 6.0, 8.0)
FREE_VARIANTS = {
    'baseline': {},
    'no_active_force_length': {'ablation': 'no_active_force_length'},
    'no_force_velocity': {'ablation': 'no_force_velocity'},
    'rigid_closer_tendon': {'ablation': 'rigid_closer_tendon'},
    'opener_20n': {'opener_force_n': 20.0},
}


def claim_conditions() -> list[Condition]:
    conds = [REF, REF_40, R9_COND] + [c for c in MO_GRID_100 if c != REF]
    for kw in FREE_VARIANTS.values():
        for f in FREE_FORCES:
            conds.append(Condition(f, 0.0335, 0.0085, free_jaw=True, **kw))
    return conds


def _velocity_at_travel(trial, travel_m):
    """Mandible velocity where it first reaches ``travel_m`` (nan if it never does)."""
    x = trial['mandible_position_m']
    v = trial['mandible_velocity_m_s']
    idx = np.nonzero(x >= travel_m)[0]
    if idx.size == 0 or idx[0] == 0:
        return float('nan')
    i = idx[0]
    s = (travel_m - x[i - 1]) / (x[i] - x[i - 1])
    return float(v[i - 1] + s * (v[i] - v[i - 1]))


def _release_row(trial):
    return int(np.argmin(np.abs(trial.t)))


def compute(params=None, trials=None) -> list[Claim]:
    """Simulate what the claims need and return one Claim per id."""
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    conds = claim_conditions()
    if trials is None:
        trials = simulate_batch(conds, p, t_max_s=0.08, after_impact_s=0.0)
    by = dict(zip([c.label for c in conds], trials))
    ref, ref40 = by[REF.label], by[REF_40.label]
    ref245 = by[MO_GRID_100[0].label]
    lopt_c = p[INDEX['closer_optimal_fibre_length']]
    lopt_o = p[INDEX['opener_optimal_fibre_length']]
    out: list[Claim] = []

    def add(id_, text, paper, model, unit, tol, note='', ends=()):
        out.append(Claim(id_, text, paper, float(model), unit, tol, note, ends))

    def static(tr, ch):
        return tr[ch][_release_row(tr)]

    def share(tr):
        act = static(tr, 'closer_active_force_n')
        return 100.0 * act / (act + static(tr, 'closer_passive_force_n'))

    add('R1a', 'active share of Fclosers before unloading, 100 N, MO 33.5 mm', 82.0, share(ref),
        '%', _rel(82.0))
    add('R1b', 'active share of Fclosers before unloading, 40 N, MO 33.5 mm', 52.0, share(ref40),
        '%', _rel(52.0))
    t_imp = ref.impact_time_s
    note_end = f'read at the end of the movement (impact at {t_imp * 1e3:.1f} ms; paper 13 ms)'
    add('R2', 'Foutput at the end of the movement, 100 N / MO 33.5 / TD 3.7 (from 98 N)', 9.0,
        ref.value_at_impact('f_output_n'), 'N', FORCE_TOL, note_end)
    add('R3a', 'closer active force before unloading, 100 N / MO 33.5', 84.0,
        static(ref, 'closer_active_force_n'), 'N', FORCE_TOL)
    add('R3b', 'closer active force at the end of the movement, 100 N / MO 33.5', 4.0,
        ref.value_at_impact('closer_active_force_n'), 'N', FORCE_TOL, note_end)
    add('R3c', 'closer passive force before unloading, 100 N / MO 33.5', 19.0,
        static(ref, 'closer_passive_force_n'), 'N', FORCE_TOL)
    add('R3d', 'closer passive force at the end of the movement, 100 N / MO 33.5', 15.0,
        ref.value_at_impact('closer_passive_force_n'), 'N', FORCE_TOL)
    add('R3e', 'closer active force before unloading, 100 N / MO 24.5', 97.0,
        static(ref245, 'closer_active_force_n'), 'N', FORCE_TOL)
    add('R3f', 'closer active force at the end of the movement, 100 N / MO 24.5', 9.0,
        ref245.value_at_impact('closer_active_force_n'), 'N', FORCE_TOL)
    add('R4a', 'opener active force before unloading, MO 33.5', 5.0,
        static(ref, 'opener_active_force_n'), 'N', FORCE_TOL)
    add('R4b', 'opener active force at the end of the movement, MO 33.5 (Fig. 7 reading: 12 N; '
        'the Fig. 8 text says 9 N)', 12.0, ref.value_at_impact('opener_active_force_n'), 'N',
        FORCE_TOL, 'Fig. 7 value taken; the Fig. 8 text (9 N) is 3 N lower')
    add('R4c', 'opener active force at the end of the movement, MO 24.5 (from 5 N)', 8.0,
        ref245.value_at_impact('opener_active_force_n'), 'N', FORCE_TOL)
    dlf = (static(ref, 'closer_fibre_length_m') - ref.value_at_impact('closer_fibre_length_m'))
    add('R5', 'closer fibre length change over the 3.7 mm muscle length change', 1.8, dlf / MM,
        'mm', _rel(1.8))
    add('R6a', 'closer normalized fibre length at the end, MO 33.5 (from 1.22)', 1.19,
        ref.value_at_impact('closer_fibre_length_m') / lopt_c, '1', LENGTH_TOL,
        f'start {static(ref, "closer_fibre_length_m") / lopt_c:.3f}')
    add('R6b', 'closer normalized fibre length at the end, MO 24.5 (from 1.10)', 1.08,
        ref245.value_at_impact('closer_fibre_length_m') / lopt_c, '1', LENGTH_TOL,
        f'start {static(ref245, "closer_fibre_length_m") / lopt_c:.3f}')
    add('R6c', 'opener normalized fibre length at the end, MO 33.5 (from 0.71)', 0.78,
        ref.value_at_impact('opener_fibre_length_m') / lopt_o, '1', LENGTH_TOL,
        f'start {static(ref, "opener_fibre_length_m") / lopt_o:.3f}')
    add('R6d', 'opener normalized fibre length at the end, MO 24.5 (from 0.91)', 0.98,
        ref245.value_at_impact('opener_fibre_length_m') / lopt_o, '1', LENGTH_TOL,
        f'start {static(ref245, "opener_fibre_length_m") / lopt_o:.3f}')
    rise_c, rise_o = [], []
    for c in MO_GRID_100:
        tr = by[c.label]
        rise_c.append(tr.value_at_impact('closer_isometric_active_force_n')
                      - static(tr, 'closer_isometric_active_force_n'))
        rise_o.append(tr.value_at_impact('opener_isometric_active_force_n')
                      - static(tr, 'opener_isometric_active_force_n'))
    for id_, muscle, rise, lo, hi in (('R7a', 'closer', rise_c, 1.2, 4.1),
                                      ('R7b', 'opener', rise_o, 0.1, 1.9)):
        add(id_, f'{muscle} isometric active force rise during the movement, 100 N / TD 3.7, '
            f'mid-range over the 4 openings (paper {lo:g}-{hi:g} N)', 0.5 * (lo + hi),
            0.5 * (min(rise) + max(rise)), 'N', FORCE_TOL,
            f'model range {min(rise):.2f}-{max(rise):.2f} N; both ends must be within tolerance',
            ((lo, min(rise)), (hi, max(rise))))
    add('R8', 'closer passive force at MO 33.5 (100 N bite)', 20.0,
        static(ref, 'closer_passive_force_n'), 'N', FORCE_TOL)

    free = {(name, f): by[Condition(f, 0.0335, 0.0085, free_jaw=True, **kw).label]
            for name, kw in FREE_VARIANTS.items() for f in FREE_FORCES}

    def v_free(name, f, td_mm):
        return _velocity_at_travel(free[(name, f)], td_mm * MM)

    # R9: device, 100 N, MO 33.5, the end stop out of the way: when Foutput first reaches zero
    tr = by[R9_COND.label]
    after = np.nonzero((tr.t > 0) & (tr['f_output_n'] <= 0.0))[0]
    t0 = tr.t[after[0]] if after.size else float('nan')
    x0 = tr['lower_bar_position_m'][after[0]] if after.size else float('nan')
    r9_note = ('read for the device at 100 N, MO 33.5 mm with the end stop beyond reach (TD 8 mm):'
               ' the moment Foutput first reaches zero; the bar then coasts at constant velocity')
    if after.size:
        i = after[0]
        v_later = np.interp(t0 + 0.003, tr.t, tr['lower_bar_velocity_m_s'])
        r9_note += (f' (velocity {tr["lower_bar_velocity_m_s"][i]:.3f} m/s then, {v_later:.3f} '
                    'm/s 3 ms later)')
    add('R9a', 'time from unloading until the bite force reaches zero, 100 N', 12.0, t0 * 1e3,
        'ms', _rel(12.0), r9_note)
    add('R9b', 'travel of the incisors when the bite force reaches zero, 100 N', 4.5, x0 / MM,
        'mm', _rel(4.5), r9_note)
    growth = max(100.0 * (v_free('baseline', f, 8.0) / v_free('baseline', f, 6.0) - 1.0)
                 for f in FREE_FORCES)
    add('R10', 'free jaw: growth of impact velocity from 6 to 8 mm travel, largest of '
        '40/100/200 N',
        0.0, growth, '%', 5.0, 'paper: "does not increase at distances of travel >4-6 mm"; '
        'tolerance 5 %')
    for id_, name, values in (('R11', 'no_active_force_length', (31.0, 13.0, 7.0)),
                              ('R12', 'no_force_velocity', (162.0, 194.0, 194.0)),
                              ('R13', 'rigid_closer_tendon', (-37.0, -63.0, -70.0))):
        for letter, f, paper in zip('abc', FREE_FORCES, values):
            change = 100.0 * (v_free(name, f, 8.0) / v_free('baseline', f, 8.0) - 1.0)
            add(f'{id_}{letter}', f'free jaw, 8 mm, {name.replace("_", " ")}: change of impact '
                f'velocity at {f:g} N', paper, change, '%', _rel(paper))
    add('R12d', 'free jaw, 8 mm, no force-velocity: impact velocity at 100 N', 2.7,
        v_free('no_force_velocity', 100.0, 8.0), 'm/s', _rel(2.7))
    add('R12e', 'free jaw, 8 mm, no force-velocity: impact velocity at 200 N', 3.9,
        v_free('no_force_velocity', 200.0, 8.0), 'm/s', _rel(3.9))
    r14 = 'read as the mandible velocity when it reaches that travel (nan: it never does)'
    for letter, f, td, paper in (('a', 40.0, 2.2, 0.03), ('b', 100.0, 4.4, 0.06),
                                 ('c', 200.0, 7.6, 0.16)):
        add(f'R14{letter}', f'free jaw, Fopeners 20 N, {f:g} N: velocity at {td:g} mm', paper,
            v_free('opener_20n', f, td), 'm/s', _rel(paper), r14)
    for id_, name, paper in (('R16a', 'tendon_strain_at_fmax', 0.05),
                             ('R16b', 'closer_type2_fraction', 0.12),
                             ('R16c', 'opener_type2_fraction', 0.83),
                             ('R16d', 'opener_force', 5.1)):
        add(id_, f'tuned value of {name}', paper, p[INDEX[name]],
            'N' if name == 'opener_force' else '1', _rel(paper))
    return out


def free_jaw_impact_velocities(params=None, trials=None) -> dict:
    """(variant, Fstart) -> impact velocities [m/s] at 2, 4, 6, 8 mm (for Fig. 9)."""
    p = defaults() if params is None else params
    conds = claim_conditions()
    if trials is None:
        trials = simulate_batch(conds, p, t_max_s=0.08, after_impact_s=0.0)
    by = dict(zip([c.label for c in conds], trials))
    res = {}
    for name, kw in FREE_VARIANTS.items():
        for f in FREE_FORCES:
            tr = by[Condition(f, 0.0335, 0.0085, free_jaw=True, **kw).label]
            res[(name, f)] = [_velocity_at_travel(tr, td * MM) for td in FREE_TRAVELS_MM]
    return res
