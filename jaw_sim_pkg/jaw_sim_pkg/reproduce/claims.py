"""
The paper's reported numbers (claims R1-R24) and the model's value for each.

Every model value is computed here from simulations; nothing is typed in.  Two groups:

* ``fit``: what the paper's own model gave in its device trials (R1-R7: the Fig. 7 and 8
  text), which the reconstruction of the ``paper`` parameter set may use;
* ``held_out``: the experiments' 100 N unloading of the abstract (R9), the free-jaw results,
  the ablations, the sensitivity ranking and the statements added in v2 (R9-R15, R17-R24),
  which no fit of the ``paper`` set sees.

R9 left the fit group in v2.1: "~12 ms ... 4.5 mm" is a result of the experiments ("in
unloading experiments ... This occurs at an initial bite force of 100 N after ~12 ms"), in a
condition the paper does not state (its device travels at most 3.7 mm), and at MO 33.5 mm it
contradicts the paper's own model, whose Foutput is still 9 N at the end of the 3.7 mm Fig. 7
trial ("drops from 98 to 9 N within 13 ms"), so it cannot be zero at 12 ms after 4.5 mm.
Fitted to, it pulled the eccentric asymptote onto its bound.

The device trials run on past the bar's first contact with its rubber-capped end stop
(v2.2), as the paper's trial does (Fig. 4B has Fend): the 13 ms readings no longer take a
frozen last sample where their window reaches past the contact, and R20/R21 ("At the end of
the movement, the length of the tendinous sheet increases again") read the movement until the
rest has stopped the bar, where the jaw decelerates; v2.1 stopped at the first contact, so no
deceleration could be seen.  Readings "at the end of the movement" that the paper ties to the
travel (R3f, R4c, R5, R6, R19, R22) stay at the first contact.

Tolerances follow how precisely the paper states each number (``stated``): 10 % of the
value, but never less than half a unit of its last stated digit (a value given as "4 N" is
any of 3.5-4.5 N); a note says so where that is more than 20 %.  Inputs of the model (the
paper's Fopeners, its tuned results) are not claims: they are in the parameter table.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import Condition, simulate_batch
from ..model.parameters import INDEX, defaults

MM = 1e-3
T_FIG7_S = 0.013      # "the bite force (Foutput) drops from 98 to 9 N within 13 ms"
# the fit group: the paper's model's own numbers of Fig. 7 and 8 (R9, the experiments', is
# held out; see the module doc)
FIT_IDS = ('R1', 'R2', 'R3', 'R4', 'R5', 'R6', 'R7')


@dataclasses.dataclass
class Claim:
    """One reported number of the paper beside the model's value."""

    id: str
    claim: str
    paper: float
    model: float
    unit: str
    tolerance: float          # absolute, in ``unit`` (0 for a pure inequality)
    note: str = ''
    ends: tuple = ()          # a range claim: ((paper_lo, model_lo, tol_lo), (hi, ...)): each end
    relation: str = '~'       # '~' within tolerance; '<=' / '>=' against paper; 'in' an interval
    interval: tuple = ()      # for 'in': (lo, hi); the model must lie in [lo - tol, hi + tol]
    band: tuple = ()          # (lo, hi) of the model value over the posterior (5-95 %)

    @property
    def group(self) -> str:
        return 'fit' if self.id.rstrip('abcdef') in FIT_IDS else 'held_out'

    @property
    def passed(self) -> bool:
        m, tol = self.model, self.tolerance
        if not np.isfinite(m):
            return False
        if self.relation == '<=':
            return bool(m <= self.paper + tol)
        if self.relation == '>=':
            return bool(m >= self.paper - tol)
        if self.relation == 'in':
            return bool(self.interval[0] - tol <= m <= self.interval[1] + tol)
        if self.ends:
            return bool(all(np.isfinite(me) and abs(me - pe) <= te for pe, me, te in self.ends))
        return bool(abs(m - self.paper) <= tol)

    def as_dict(self) -> dict:
        """Return the JSON object of ``reproduce --json``."""
        def num(x):
            return None if not np.isfinite(x) else round(float(x), 6)
        d = {'id': self.id, 'group': self.group, 'claim': self.claim, 'paper': self.paper,
             'model': num(self.model), 'unit': self.unit, 'relation': self.relation,
             'tolerance': self.tolerance, 'pass': self.passed, 'note': self.note}
        if self.ends:
            d['ends'] = [{'paper': pe, 'model': num(me), 'tolerance': te}
                         for pe, me, te in self.ends]
        if self.interval:
            d['interval'] = list(self.interval)
        if self.band:
            d['band'] = [num(b) for b in self.band]
        return d

    @property
    def paper_text(self) -> str:
        """Return the paper's value as the table shows it (with its relation or range)."""
        if self.ends:
            return f'{self.ends[0][0]:g}-{self.ends[1][0]:g}'
        if self.interval:
            return f'{self.interval[0]:g}-{self.interval[1]:g}'
        return {'~': '', '<=': '<= ', '>=': '>= '}[self.relation] + f'{self.paper:g}'


def stated(value: float, decimals: int) -> float:
    """Tolerance of a number the paper states with ``decimals`` decimals (see module doc)."""
    return max(0.1 * abs(value), 0.5 * 10.0 ** (-decimals))


def _wide(value, tol):
    """Return the note part for a tolerance above 20 % (half a unit of the last digit)."""
    if tol > 0.2 * abs(value) + 1e-12:
        return f'tolerance +-{tol:g}: the paper states {value:g} to its last digit'
    return ''


# conditions simulated for the claims
REF = Condition(100.0, 0.0335, 0.0037)
REF_40 = Condition(40.0, 0.0335, 0.0037)
R9_COND = Condition(100.0, 0.0335, 0.008)
MO_GRID_100 = [Condition(100.0, mo, 0.0037) for mo in (0.0245, 0.0275, 0.0305, 0.0335)]
FREE_FORCES = (40.0, 100.0, 200.0)
FREE_TRAVELS_MM = (2.0, 4.0, 6.0, 8.0)
FREE_MAX_TRAVEL_M = 0.0085
FREE_T_MAX_S = 0.3        # a free jaw that stops before 8.5 mm is followed this long
DEVICE_T_MAX_S = 0.08
# how long the device trials run past the bar's first contact (see the module doc: the paper's
# trial includes Fend, "After unloading, Fresistance rapidly declines, its profile being the
# sum of Foffset, Fmagnet, Fvibration, and Fend"); 10 ms: the rig's default (``rig.config``)
DEVICE_AFTER_IMPACT_S = 0.010
FREE_VARIANTS = {
    'baseline': {},
    'no_active_force_length': {'ablation': 'no_active_force_length'},
    'no_force_velocity': {'ablation': 'no_force_velocity'},
    'rigid_closer_tendon': {'ablation': 'rigid_closer_tendon'},
    'opener_20n': {'opener_force_n': 20.0},
}
FREE_TITLES = {'baseline': 'the model', 'no_active_force_length': 'no active force-length',
               'no_force_velocity': 'no force-velocity', 'rigid_closer_tendon':
               'rigid closer tendinous sheet', 'opener_20n': 'Fopeners 20 N'}


def device_conditions() -> list[Condition]:
    """Return the device trials the claims read (Fig. 7, 8, the 100 N unloading)."""
    return [REF, REF_40, R9_COND] + [c for c in MO_GRID_100 if c != REF]


def free_conditions() -> list[Condition]:
    """Return the free-jaw trials of Fig. 9 (every variant at 40, 100, 200 N)."""
    return [Condition(f, 0.0335, FREE_MAX_TRAVEL_M, free_jaw=True, **kw)
            for kw in FREE_VARIANTS.values() for f in FREE_FORCES]


def claim_conditions() -> list[Condition]:
    """Return every condition the claims need (device trials first)."""
    return device_conditions() + free_conditions()


def simulate_claims(params) -> list:
    """Simulate ``claim_conditions()`` (free jaws followed until they stop or reach 8.5 mm)."""
    dev = simulate_batch(device_conditions(), params, t_max_s=DEVICE_T_MAX_S,
                         after_impact_s=DEVICE_AFTER_IMPACT_S)
    free = simulate_batch(free_conditions(), params, t_max_s=FREE_T_MAX_S, after_impact_s=0.0)
    return dev + free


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


def free_end(trial) -> tuple:
    """
    Return how a free-jaw run ended: (farthest travel [m], 'reached' | 'stopped' | 'moving').

    'reached': the jaw got to FREE_MAX_TRAVEL_M; 'stopped': it came to rest before (its
    velocity at the end of the run is zero or negative); 'moving': still closing at
    FREE_T_MAX_S.
    """
    x = trial['mandible_position_m']
    far = float(np.max(x))
    if far >= FREE_MAX_TRAVEL_M - 1e-9:
        return far, 'reached'
    return far, ('stopped' if trial['mandible_velocity_m_s'][-1] <= 1e-4 else 'moving')


def velocity_profile(trial, travels_m) -> np.ndarray:
    """Mandible velocity at each travel of ``travels_m`` (nan beyond where the jaw got)."""
    return np.array([_velocity_at_travel(trial, x) for x in travels_m])


def suspension_period_s(p) -> float:
    """
    Return the period [s] of the mandible / lower-bar mode through the tooth suspension.

    Two masses on the "stiff spring, simulating the suspension of the dental elements":
    omega^2 = k (1/massm + 1/masslb).  Foutput rings at this mode after the release.
    """
    k = p[INDEX['tooth_suspension_stiffness']]
    inv_m = 1.0 / p[INDEX['mandible_mass']] + 1.0 / p[INDEX['lower_bar_mass']]
    return float(2.0 * np.pi / np.sqrt(k * inv_m))


def period_mean(trial, channel, t_s, period_s) -> float:
    """Mean of a channel over one period centred at ``t_s`` (the ringing averages out)."""
    tt = t_s + period_s * ((np.arange(40) + 0.5) / 40 - 0.5)     # midpoint rule
    return float(np.mean(np.interp(tt, trial.t, trial[channel])))


def _release_row(trial):
    return int(np.argmin(np.abs(trial.t)))


class _Table:
    """Collects the claims in order."""

    def __init__(self):
        self.rows: list[Claim] = []

    def value(self, id_, text, paper, decimals, model, unit, note='', tol=None):
        wide = ''
        if tol is None:       # an explicit tolerance carries its reason in ``note``
            tol = stated(paper, decimals)
            wide = _wide(paper, tol)
        note = '; '.join(x for x in (note, wide) if x)
        self.rows.append(Claim(id_, text, paper, float(model), unit, tol, note))

    def bound(self, id_, text, paper, relation, model, unit, note='', tol=0.0):
        self.rows.append(Claim(id_, text, paper, float(model), unit, tol, note,
                               relation=relation))

    def range(self, id_, text, lo, hi, decimals, model_lo, model_hi, unit, note='', tol=None):
        # an explicit tolerance (each end) carries its reason in ``note``
        ends = ((lo, float(model_lo), stated(lo, decimals) if tol is None else tol),
                (hi, float(model_hi), stated(hi, decimals) if tol is None else tol))
        self.rows.append(Claim(id_, text, 0.5 * (lo + hi), 0.5 * (model_lo + model_hi), unit,
                               max(e[2] for e in ends), note, ends))

    def within(self, id_, text, lo, hi, tol, model, unit, note=''):
        self.rows.append(Claim(id_, text, 0.5 * (lo + hi), float(model), unit, tol, note,
                               relation='in', interval=(lo, hi)))


def compute(params=None, trials=None) -> list[Claim]:
    """Simulate what the claims need and return one Claim per id (R15 is in report.py)."""
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    conds = claim_conditions()
    if trials is None:
        trials = simulate_claims(p)
    by = dict(zip([c.label for c in conds], trials))
    tab = _Table()
    _device_claims(tab, p, by)
    _free_claims(tab, p, by)
    return tab.rows


def _static(tr, ch):
    """Return a channel's value in the static bite (the release row)."""
    return tr[ch][_release_row(tr)]


def _device_claims(tab, p, by):
    """R1-R4 (the muscles' forces before and after unloading), then R5-R7, R9, R17-R22."""
    ref, ref40 = by[REF.label], by[REF_40.label]
    ref245 = by[MO_GRID_100[0].label]
    period = suspension_period_s(p)

    def at13(ch):
        return period_mean(ref, ch, T_FIG7_S, period)

    def share(tr):
        act = _static(tr, 'closer_active_force_n')
        return 100.0 * act / (act + _static(tr, 'closer_passive_force_n'))

    t_imp = ref.impact_time_s
    n13 = (f'mean over 13 ms +- half a period of the {1.0 / period:.0f} Hz mandible/bar '
           f'ringing (the end of the paper\'s Fig. 7 trial; model impact {t_imp * 1e3:.1f} ms)')
    nimp = 'read at the model\'s impact (the end of the movement)'
    tab.value('R1a', 'active share of Fclosers before unloading, 100 N, MO 33.5 mm', 82.0, 0,
              share(ref), '%')
    tab.value('R1b', 'active share of Fclosers before unloading, 40 N, MO 33.5 mm', 52.0, 0,
              share(ref40), '%')
    tab.value('R2', 'Foutput at the end of the Fig. 7 trial ("drops from 98 to 9 N within '
              '13 ms"), 100 N / MO 33.5 / TD 3.7', 9.0, 0, at13('f_output_n'), 'N', n13)
    tab.value('R3a', 'closer active force before unloading, 100 N / MO 33.5', 84.0, 0,
              _static(ref, 'closer_active_force_n'), 'N')
    tab.value('R3b', 'closer active force at the end of the Fig. 7 trial, 100 N / MO 33.5', 4.0,
              0, at13('closer_active_force_n'), 'N', n13)
    tab.value('R3c', 'closer passive force before unloading, 100 N / MO 33.5 ("~20 N" in the '
              'appendix)', 19.0, 0, _static(ref, 'closer_passive_force_n'), 'N')
    tab.value('R3d', 'closer passive force at the end of the Fig. 7 trial, 100 N / MO 33.5',
              15.0, 0, at13('closer_passive_force_n'), 'N', n13)
    tab.value('R3e', 'closer active force before unloading, 100 N / MO 24.5', 97.0, 0,
              _static(ref245, 'closer_active_force_n'), 'N')
    tab.value('R3f', 'closer active force at the end of the movement, 100 N / MO 24.5', 9.0, 0,
              ref245.value_at_impact('closer_active_force_n'), 'N', nimp)
    tab.within('R4b', 'opener active force at the end of the Fig. 7 trial, MO 33.5 (from 5 N): '
               'the Fig. 7 text says 12 N, the Fig. 8 text 9 N', 9.0, 12.0, 0.5,
               at13('opener_active_force_n'), 'N',
               n13 + '; the paper gives two values for one number: either is met (+-0.5 N, '
               'stated to the newton)')
    tab.value('R4c', 'opener active force at the end of the movement, MO 24.5 (from 5 N)', 8.0,
              0, ref245.value_at_impact('opener_active_force_n'), 'N', nimp)
    _fibre_claims(tab, p, by, nimp)
    _r9(tab, by[R9_COND.label], period)
    _fig7_shape(tab, p, ref, ref245)


def _fibre_claims(tab, p, by, nimp: str):
    """R5-R7: the fibres' length changes and the isometric force rise during the movement."""
    ref, ref245 = by[REF.label], by[MO_GRID_100[0].label]
    lopt_c = p[INDEX['closer_optimal_fibre_length']]
    lopt_o = p[INDEX['opener_optimal_fibre_length']]
    dlf = _static(ref, 'closer_fibre_length_m') - ref.value_at_impact('closer_fibre_length_m')
    tab.value('R5', 'closer fibre length change over the 3.7 mm muscle length change', 1.8, 1,
              dlf / MM, 'mm', nimp)
    for id_, tr, mus, lopt, lo, hi in (('R6a', ref, 'closer', lopt_c, 1.22, 1.19),
                                       ('R6b', ref245, 'closer', lopt_c, 1.10, 1.08),
                                       ('R6c', ref, 'opener', lopt_o, 0.71, 0.78),
                                       ('R6d', ref245, 'opener', lopt_o, 0.91, 0.98)):
        ch = f'{mus}_fibre_length_m'
        start, end = _static(tr, ch) / lopt, tr.value_at_impact(ch) / lopt
        mo = 33.5 if tr is ref else 24.5
        tab.value(id_, f'{mus} normalized fibre length change over the movement, MO {mo:g} '
                  f'({lo:.2f} to {hi:.2f})', round(hi - lo, 2), 2, end - start,
                  'optimal lengths',
                  f'model {start:.3f} to {end:.3f}; +-0.01: the difference of two numbers '
                  'stated to 0.01', tol=0.01)
    rise_c, rise_o = [], []
    for c in MO_GRID_100:
        tr = by[c.label]
        rise_c.append(tr.value_at_impact('closer_isometric_active_force_n')
                      - _static(tr, 'closer_isometric_active_force_n'))
        rise_o.append(tr.value_at_impact('opener_isometric_active_force_n')
                      - _static(tr, 'opener_isometric_active_force_n'))
    for id_, muscle, rise, lo, hi in (('R7a', 'closer', rise_c, 1.2, 4.1),
                                      ('R7b', 'opener', rise_o, 0.1, 1.9)):
        tab.range(id_, f'{muscle} isometric active force rise during the movement, 100 N / '
                  f'TD 3.7, range over the 4 openings (paper {lo:g}-{hi:g} N)', lo, hi, 1,
                  min(rise), max(rise), 'N',
                  f'model {min(rise):.2f}-{max(rise):.2f} N; each end within its stated '
                  'tolerance')


def _r9(tab, tr, period):
    """R9: when the mandible leaves the bar for good (Foutput zero for a full ringing period)."""
    t, f = tr.t, tr['f_output_n']
    n = max(1, int(round(period / (t[1] - t[0]))))
    zero = (t > 0) & (f <= 0.0)
    # cumulative count: zero over the n rows from i on
    c = np.concatenate([[0], np.cumsum(zero)])
    full = np.nonzero(c[n:] - c[:-n] == n)[0]
    t0 = t[full[0]] if full.size else float('nan')
    x0 = tr['lower_bar_position_m'][full[0]] if full.size else float('nan')
    note = ('device at 100 N, MO 33.5 mm, the end stop beyond reach (TD 8 mm): from when '
            'Foutput stays zero for a full period of the mandible/bar ringing (a trough of the '
            'ringing does not count); held out, and not reproducible from the text: the '
            'experiments\' number in a condition the paper does not state, which its own Fig. 7 '
            'values contradict at MO 33.5 mm (see the module doc)')
    tab.value('R9a', 'time from unloading until the bite force reaches zero, 100 N ("~12 ms")',
              12.0, 0, t0 * 1e3, 'ms', note)
    tab.value('R9b', 'travel of the incisors when the bite force reaches zero, 100 N', 4.5, 1,
              x0 / MM, 'mm', note)


def _reversal(t, length, sign):
    """
    Return (amount [m], duration [s]) by which ``length`` turns back before the end.

    ``sign`` = -1 for a length that first falls (closer sheet), +1 for one that first rises.
    """
    y = sign * (length - length[0])
    i = int(np.argmax(y))
    return float(y[i] - y[-1]), float(t[-1] - t[i])


def movement_end_s(trial) -> float:
    """
    Return when the device trial's movement ends [s]: the rubber rest has stopped the bar.

    The first time after the first contact (``impact_time_s``) that the bar's velocity is
    zero or negative; the end of the run if it never is (nan without a contact).
    """
    t_imp = trial.impact_time_s
    if not np.isfinite(t_imp):
        return float('nan')
    after = np.nonzero((trial.t > t_imp) & (trial['lower_bar_velocity_m_s'] <= 0.0))[0]
    return float(trial.t[after[0]] if after.size else trial.t[-1])


def _fig7_shape(tab, p, ref, ref245):
    """Add the Fig. 7/8 statements of v2 (held out: R17-R22)."""
    lopt_c = p[INDEX['closer_optimal_fibre_length']]
    lopt_o = p[INDEX['opener_optimal_fibre_length']]
    tab.bound('R17', 'duration of the Fig. 7 movement: release to impact ("within 13 ms")',
              13.0, '<=', ref.impact_time_s * 1e3, 'ms',
              '"within": an upper bound (v2.1; v2 also failed a movement shorter than 11.7 ms), '
              'with the rule\'s tolerance of a number stated to the millisecond',
              tol=stated(13.0, 0))
    acc = period_mean(ref, 'mandible_acceleration_m_s2', T_FIG7_S, suspension_period_s(p))
    decel = -p[INDEX['mandible_mass']] * acc
    tab.value('R18', 'force produced by the deceleration of the lower jaw at the end of the '
              'Fig. 7 trial (-massm accm)', 2.0, 0, decel, 'N',
              'read as R2 (13 ms, one ringing period)')
    m = (ref.t >= 0) & (ref.t <= ref.impact_time_s)
    t = ref.t[m]
    lt_c = ref['closer_tendon_length_m'][m]
    d_mtu = ref['mandible_position_m'][m]
    moved = t.size >= 2      # a jaw that never reaches the travel has no movement to read
    share = 100.0 * (lt_c[0] - lt_c[-1]) / d_mtu[-1] if moved else float('nan')
    tab.bound('R19', 'share of the closers\' muscle length change taken up by the tendinous '
              'sheet ("<= 52%"), at the end of the movement', 52.0, '<=', share, '%',
              'the paper\'s 1.8 mm of fibre shortening (R5, "1.8 mm (48%)") leaves 52 % of '
              '3.7 mm to the sheet; a number the paper states, so its tolerance is the rule\'s '
              '(10 %), as for R5 and R15c (v2 had 0, stricter than R5 on the same length)',
              tol=stated(52.0, 0))
    # R20/R21: "At the end of the movement, the length of the tendinous sheet increases again,
    # whereas the muscle fibers still shorten": read over the whole movement, until the rubber
    # rest has stopped the bar (the paper's trial has Fend, Fig. 4B; v2.1 stopped at the first
    # contact, before any deceleration by the rest)
    t_end = movement_end_s(ref)
    m = (ref.t >= 0) & (ref.t <= t_end)
    t = ref.t[m]
    moved = moved and t.size >= 2
    nan2 = (float('nan'), float('nan'))
    lt_c = ref['closer_tendon_length_m'][m]
    if moved:
        # "whereas the muscle fibers still shorten": the sheet's re-lengthening counts only
        # while the closer fibres shorten (their velocity < 0) after its shortest point
        turn = int(np.argmin(lt_c))
        stop = np.nonzero(ref['closer_fibre_velocity_m_s'][m][turn:] >= 0.0)[0]
        last = turn + int(stop[0]) if stop.size else t.size
        amt_c, dur_c = _reversal(t[:max(last, turn + 1)], lt_c[:max(last, turn + 1)], -1)
    else:
        amt_c, dur_c = nan2
    amt_o, dur_o = _reversal(t, ref['opener_tendon_length_m'][m], +1) if moved else nan2
    ends = (f'over the movement until the rubber rest has stopped the bar (release to '
            f'{t_end * 1e3:.1f} ms, first contact {ref.impact_time_s * 1e3:.1f} ms; v2.1 read '
            'only to the first contact)')
    tab.bound('R20', 'the closers\' tendinous sheet lengthens again at the end of the movement '
              'while the fibres still shorten (re-lengthening from its shortest)', 0.01, '>=',
              amt_c / MM, 'mm',
              f'paper: "the length of the tendinous sheet increases again, whereas the muscle '
              f'fibers still shorten"; at least 0.01 mm (10 um, so that a numerical wiggle does '
              f'not count), counted while the fibres shorten; lasts {dur_c * 1e3:.1f} ms; '
              + ends)
    tab.bound('R21a', 'the openers\' tendinous sheet turns back likewise ("a similar effect")',
              0.01, '>=', amt_o / MM, 'mm', 'at least 0.01 mm, as R20; ' + ends)
    tab.bound('R21b', '... and more briefly ("though more short lasting"): its duration over '
              'the closers\'', 1.0, '<=', dur_o / dur_c if dur_c > 0 else float('nan'), '1',
              f'opener {dur_o * 1e3:.1f} ms, closer {dur_c * 1e3:.1f} ms')
    rel = {}
    for mus, lopt in (('closer', lopt_c), ('opener', lopt_o)):
        ch = f'{mus}_fibre_length_m'
        rel[mus] = [100.0 * abs(tr.value_at_impact(ch) - tr[ch][_release_row(tr)]) / lopt
                    for tr in (ref, ref245)]
    tab.value('R22a', 'relative change in fibre length of the openers ("7%"), mean of MO 33.5 '
              'and 24.5', 7.0, 0, float(np.mean(rel['opener'])), '% of optimal length',
              f'MO 33.5: {rel["opener"][0]:.2f} %, MO 24.5: {rel["opener"][1]:.2f} %; +-1 '
              '%-point: the difference of the two-decimal lengths of R6c/d, as R22b', tol=1.0)
    lo, hi = sorted(rel['closer'])
    tab.range('R22b', 'relative change in fibre length of the closers ("2-3%") over MO 33.5 and '
              '24.5', 2.0, 3.0, 0, lo, hi, '% of optimal length',
              f'model {lo:.2f}-{hi:.2f} %; +-1 %-point each end: "2-3%" is the difference of '
              'the two-decimal normalized lengths of R6a/b (1.22 to 1.19, 1.10 to 1.08), which '
              'is known to +-0.01 = 1 % of the optimal length (R6\'s tolerance)', tol=1.0)


def _free_claims(tab, p, by):
    free = {(name, f): by[Condition(f, 0.0335, FREE_MAX_TRAVEL_M, free_jaw=True, **kw).label]
            for name, kw in FREE_VARIANTS.items() for f in FREE_FORCES}

    def v_free(name, f, td_mm):
        return _velocity_at_travel(free[(name, f)], td_mm * MM)

    grid = np.arange(1.0, 8.01, 0.25)
    bars = np.array(FREE_TRAVELS_MM)
    plateau = ('read on Fig. 9A\'s bars (2, 4, 6, 8 mm), from which the paper states it: the '
               'first bar that reaches 95 % of the tallest')
    growth = []
    for letter, f in zip('abc', FREE_FORCES):
        tr = free[('baseline', f)]
        vb = velocity_profile(tr, bars * MM)
        first = float(bars[np.argmax(vb >= 0.95 * np.nanmax(vb))]) if np.isfinite(vb).all() \
            else float('nan')
        v = velocity_profile(tr, grid * MM)
        ok = np.isfinite(v)
        x95 = float(grid[ok][np.argmax(v[ok] >= 0.95 * np.nanmax(v))]) if ok.any() else np.nan
        tab.within(f'R10{letter}', f'free jaw, {f:g} N: the velocity stops rising at 4-6 mm '
                   'travel (Fig. 9A)', 4.0, 6.0, 0.0, first, 'mm',
                   f'{plateau} (v2.1; v2 read 95 % on a 0.25 mm grid, finer than the figure: '
                   f'here {x95:g} mm); bars {", ".join(f"{x:.3f}" for x in vb)} m/s')
        growth.append(100.0 * (v_free('baseline', f, 8.0) / v_free('baseline', f, 6.0) - 1.0))
    worst = int(np.nanargmax(np.abs(growth)))
    tab.value('R10d', 'free jaw: the velocity levels out beyond 6 mm (change from 6 to 8 mm, '
              'largest of 40/100/200 N, sign kept)', 0.0, 0, growth[worst], '%',
              f'at {FREE_FORCES[worst]:g} N; +-5 %: "does not increase" read as neither rising '
              'nor falling by more than 5 %', tol=5.0)
    for id_, name, values in (('R11', 'no_active_force_length', (31.0, 13.0, 7.0)),
                              ('R12', 'no_force_velocity', (162.0, 194.0, 194.0)),
                              ('R13', 'rigid_closer_tendon', (-37.0, -63.0, -70.0))):
        for letter, f, paper in zip('abc', FREE_FORCES, values):
            change = 100.0 * (v_free(name, f, 8.0) / v_free('baseline', f, 8.0) - 1.0)
            tab.value(f'{id_}{letter}', f'free jaw, 8 mm, {FREE_TITLES[name]}: change of '
                      f'impact velocity at {f:g} N', paper, 0, change, '%')
    tab.value('R12d', 'free jaw, 8 mm, no force-velocity: impact velocity at 100 N', 2.7, 1,
              v_free('no_force_velocity', 100.0, 8.0), 'm/s')
    tab.value('R12e', 'free jaw, 8 mm, no force-velocity: impact velocity at 200 N', 3.9, 1,
              v_free('no_force_velocity', 200.0, 8.0), 'm/s')
    _r14(tab, free)
    for letter, f in zip('ab', (100.0, 200.0)):
        ratio = (v_free('no_force_velocity', f, 8.0) / v_free('baseline', f, 8.0)) ** 2
        tab.value(f'R23{letter}', f'free jaw, 8 mm, {f:g} N: kinetic energy at impact without '
                  'force-velocity over with it ("8.6 times larger")', 8.6, 1, ratio, '1')
    for letter, f, paper in (('a', 100.0, 0.92), ('b', 200.0, 1.33)):
        nofv = 2.7 if f == 100.0 else 3.9
        tab.value(f'R24{letter}', f'free jaw, 8 mm: impact velocity of the model at {f:g} N',
                  paper, 2, v_free('baseline', f, 8.0), 'm/s',
                  f'implied by the paper: {nofv:g} m/s without force-velocity is an increase '
                  f'of 194 %, so {nofv:g} / 2.94 = {paper:g} m/s')


def _r14(tab, free):
    """Fopeners 20 N: the velocity after 2.2 mm (40 N) and its level above 4.4 / 7.6 mm."""
    tr40 = free[('opener_20n', 40.0)]
    far, how = free_end(tr40)
    note40 = {'reached': 'the jaw reaches 8.5 mm',
              'stopped': f'the jaw stops at {far / MM:.2f} mm',
              'moving': f'the jaw is at {far / MM:.2f} mm after {FREE_T_MAX_S * 1e3:.0f} ms, '
                        'still closing'}[how]
    v22 = _velocity_at_travel(tr40, 2.2 * MM)
    tab.value('R14a', 'free jaw, Fopeners 20 N, 40 N: velocity after 2.2 mm travel', 0.03, 2,
              v22, 'm/s', note40 + ('' if np.isfinite(v22) else '; it never gets to 2.2 mm'))
    for letters, f, td, paper in (('bd', 100.0, 4.4, 0.06), ('ce', 200.0, 7.6, 0.16)):
        grid = np.linspace(td, 8.0, 9) * MM
        v = velocity_profile(free[('opener_20n', f)], grid)
        level = float(np.mean(v))
        spread = float(100.0 * (np.max(v) - np.min(v)) / level) if np.all(np.isfinite(v)) \
            else float('nan')
        tab.value(f'R14{letters[0]}', f'free jaw, Fopeners 20 N, {f:g} N: level of the velocity '
                  f'above {td:g} mm travel', paper, 2, level, 'm/s',
                  f'mean over {td:g}-8 mm ({", ".join(f"{x:.3f}" for x in v[::4])} m/s at '
                  f'{td:g}, {0.5 * (td + 8):g}, 8 mm)'
                  + ('' if np.all(np.isfinite(v)) else '; the jaw never gets to 8 mm'))
        tab.bound(f'R14{letters[1]}', f'free jaw, Fopeners 20 N, {f:g} N: the velocity levels '
                  f'out above {td:g} mm (spread over {td:g}-8 mm, % of its level)', 20.0, '<=',
                  spread, '%', '"levelled out" read as within +-10 % of its level')


def free_jaw_impact_velocities(params=None, trials=None) -> dict:
    """(variant, Fstart) -> (impact velocities [m/s] at 2, 4, 6, 8 mm, ``free_end``)."""
    p = defaults() if params is None else params
    conds = claim_conditions()
    if trials is None:
        trials = simulate_claims(p)
    by = dict(zip([c.label for c in conds], trials))
    res = {}
    for name, kw in FREE_VARIANTS.items():
        for f in FREE_FORCES:
            tr = by[Condition(f, 0.0335, FREE_MAX_TRAVEL_M, free_jaw=True, **kw).label]
            res[(name, f)] = ([_velocity_at_travel(tr, td * MM) for td in FREE_TRAVELS_MM],
                              free_end(tr))
    return res
