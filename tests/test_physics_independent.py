"""
The model's physics against numbers computed by hand or by a second method.

Nothing here calls the model's curves to make the expected value: Otten's force-length is
evaluated from the paper's formula with plain ``math``, balances are taken between recorded
channels, momentum and energy by quadrature of the recorded forces, the natural frequency
from sqrt(k/m) of the registry's values (read, not typed: the fit may move them), and the
damping test from the sheet's velocity times the change of the damping coefficient.
"""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import quad, trapezoid
from scipy.optimize import OptimizeWarning, curve_fit

from jaw_sim_pkg.model import Condition, simulate, simulate_batch
from jaw_sim_pkg.model.parameters import INDEX, REGISTRY, defaults, make

REF = Condition(100.0, 0.0335, 0.0037)      # Fig. 7 / Fig. 8: 100 N, MO 33.5 mm, TD 3.7 mm
# the paper's masses, typed from its text (fitted values are read from the registry instead)
MANDIBLE_KG = 0.230     # "The effective mass of the mandible ... was calculated to be 0.230 kg"
LOWER_BAR_KG = 1.40     # "The effective mass of the lower bar at the bite point was 1.40 kg"


def _value(name):
    return REGISTRY[name].value


def _otten(l_norm, a=2.46, b=0.545, s=0.216):
    """Otten's active force-length from the paper's text (a, b, s of Table A1)."""
    return math.exp(-abs((l_norm ** b - 1.0) / s) ** a)


def _static_row(trial):
    return int(np.searchsorted(trial.t, -1e-4))     # the last sample before the release


@pytest.fixture(scope='module')
def ref():
    return simulate(REF)


def test_static_bite_balances_forces_and_moments(ref):
    i = _static_row(ref)
    at = {ch: ref[ch][i] for ch in ('f_output_n', 'closer_tendon_force_n',
                                    'opener_tendon_force_n', 'closer_active_force_n',
                                    'closer_passive_force_n', 'opener_active_force_n',
                                    'opener_passive_force_n', 'closer_fibre_length_m')}
    # the bite the subject holds
    assert at['f_output_n'] == pytest.approx(100.0, abs=1e-9)
    # force (moment about the condyles, reduced to the canines by d_i / d_b) balance of the
    # resting mandible: Foutput = Fclosers - Fopeners (the paper's Fig. 7 numbers balance the
    # same way: 84 + 19 - 5 = 98 N)
    assert at['f_output_n'] == pytest.approx(
        at['closer_tendon_force_n'] - at['opener_tendon_force_n'], abs=1e-9)
    # each sheet carries its fibres' force (the internal mass at rest)
    assert at['closer_tendon_force_n'] == pytest.approx(
        at['closer_active_force_n'] + at['closer_passive_force_n'], abs=1e-9)
    assert at['opener_tendon_force_n'] == pytest.approx(
        at['opener_active_force_n'] + at['opener_passive_force_n'], abs=1e-9)
    # the cocontracting openers pull with the tuned Fopeners
    assert at['opener_tendon_force_n'] == pytest.approx(_value('opener_force'), abs=1e-9)
    # the closer fibres stand at the paper's 1.22 x 75.6 mm
    assert at['closer_fibre_length_m'] == pytest.approx(1.22 * 75.6e-3, rel=1e-12)
    # recruitment by hand: R = (Fclosers - Fpassive) / (Fb1max f_l(1.22)), f_l(1.22) by hand
    r_hand = ((100.0 + _value('opener_force') - at['closer_passive_force_n'])
              / (622.0 * _otten(1.22)))
    assert ref.recruitment[0] == pytest.approx(r_hand, rel=1e-9)


def test_released_jaw_keeps_geometry_hooke_and_momentum(ref):
    t = ref.t
    m = (t >= 0.0) & (t <= ref.impact_time_s)
    x_m, x_b = ref['mandible_position_m'], ref['lower_bar_position_m']
    i = _static_row(ref)
    # geometry: with lengths magnified by d_b/d_i the closers shorten 1:1 with the canines'
    # travel and the openers lengthen 1:1
    closer = ref['closer_fibre_length_m'] + ref['closer_tendon_length_m']
    opener = ref['opener_fibre_length_m'] + ref['opener_tendon_length_m']
    assert np.allclose(closer[m] - closer[i], -x_m[m], atol=1e-12)
    assert np.allclose(opener[m] - opener[i], x_m[m], atol=1e-12)
    # the suspension is a Hooke spring of the registry's stiffness between the two bodies,
    # pre-compressed by the 100 N bite; the teeth cannot pull
    k = _value('tooth_suspension_stiffness')
    compression = 100.0 / k + x_m[m] - x_b[m]
    f_out = ref['f_output_n'][m]
    touching = compression > 0.0
    assert np.allclose(f_out[touching], k * compression[touching], atol=1e-6)
    assert np.all(f_out[~touching] == 0.0)
    # momentum: each body's velocity change is the impulse of its recorded forces / its mass
    # (trapezoid over the 0.1 ms rows: a second method beside the Radau stages)
    on_mandible = (ref['closer_tendon_force_n'] - ref['opener_tendon_force_n']
                   - ref['f_output_n'])
    on_bar = ref['f_output_n'] - ref['f_resistance_n']
    for v, force, mass in ((ref['mandible_velocity_m_s'], on_mandible, MANDIBLE_KG),
                           (ref['lower_bar_velocity_m_s'], on_bar, LOWER_BAR_KG)):
        dv = v[m][-1] - v[m][0]
        assert dv > 0.3       # the jaw really moved (0.33 m/s at the impact)
        assert trapezoid(force[m], t[m]) / mass == pytest.approx(dv, rel=5e-3)


def test_free_jaw_impact_velocity_is_below_the_closers_energy_bound():
    # Energy available to the free mandible over the travel x: the closer fibres' work,
    # at most (R Fmax f_l(l) + Fpassive(l0)) over a shortening of at most x (passive force
    # grows with length, so its static value bounds it), plus the energy the sheet holds at
    # the release, at most Fstatic x stretch (its curve is convex).  The openers only take
    # energy.  So 1/2 m v^2 <= W, for every ablation of Fig. 9.
    conds = [Condition(f, 0.0335, 0.008, free_jaw=True, ablation=a)
             for f in (40.0, 100.0, 200.0)
             for a in (None, 'no_force_velocity', 'rigid_closer_tendon')]
    trials = simulate_batch(conds)
    fmax, l_opt = _value('closer_fmax'), _value('closer_optimal_fibre_length')
    ratio = {}
    for c, tr in zip(conds, trials):
        i = _static_row(tr)
        assert np.all(tr['closer_fibre_velocity_m_s'][tr.t > 0] <= 0.0)   # fibres shorten
        r = tr.recruitment[0]
        l0 = tr['closer_fibre_length_m'][i]
        work = quad(lambda x: r * fmax * _otten(x / l_opt), l0 - c.travel_m, l0)[0]
        work += tr['closer_passive_force_n'][i] * c.travel_m
        stretch = tr['closer_tendon_length_m'][i] - _value('closer_tendon_rest_length')
        work += tr['closer_tendon_force_n'][i] * stretch
        v_bound = math.sqrt(2.0 * work / MANDIBLE_KG)
        ratio[c.label] = tr.impact_velocity_m_s / v_bound
    assert all(0.0 < x <= 1.0 for x in ratio.values()), ratio
    # the bound is no formality: without force-velocity the jaw gets 63-69 % of it (in
    # velocity), with it 22-24 %: force-velocity is what limits the impact (the paper's point)
    for f in (40, 100, 200):
        assert ratio[f'F{f}_MO33.5_TD8_free_no_force_velocity'] > 0.5
        assert ratio[f'F{f}_MO33.5_TD8_free'] < 0.3


def test_first_natural_frequency_is_sqrt_k_over_the_reduced_mass():
    # After the release the mandible and the lower bar ride on the tooth suspension: a
    # two-mass spring, f = sqrt(k (1/m_mandible + 1/m_bar)) / 2 pi with the registry's fitted
    # stiffness and the paper's masses (322 Hz).  The sheets pull on the mandible in parallel:
    # they can only raise it, by little (measured: +1.0 %).  The device's own vibration is
    # switched off so only the free mode rings.
    tr = simulate(REF, make(device_vibration_amplitude=0.0))
    m = (tr.t > 0.0) & (tr.t < 0.009)
    t, f = tr.t[m], tr['f_output_n'][m]
    k = _value('tooth_suspension_stiffness')
    f_hand = math.sqrt(k * (1 / MANDIBLE_KG + 1 / LOWER_BAR_KG)) / (2 * math.pi)
    # frequency from the data: a start from the zero crossings, then a damped sine on a cubic
    detrended = f - np.polyval(np.polyfit(t, f, 3), t)
    crossings = t[np.nonzero(np.diff(np.sign(detrended)))[0]]
    w0 = math.pi / np.mean(np.diff(crossings))

    def ring(t, c0, c1, c2, c3, amp, tau, w, phase):
        return (c0 + c1 * t + c2 * t ** 2 + c3 * t ** 3
                + amp * np.exp(-t / tau) * np.sin(w * t + phase))

    best = None
    for phase in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        with warnings.catch_warnings():
            # a start far off may end without a covariance: only the cost is compared
            warnings.simplefilter('ignore', OptimizeWarning)
            try:
                popt, _ = curve_fit(ring, t, f, p0=[100, -1e4, 0, 0, 10, 5e-3, w0, phase],
                                    maxfev=20000)
            except RuntimeError:
                continue
        cost = float(np.sum((ring(t, *popt) - f) ** 2))
        if best is None or cost < best[0]:
            best = (cost, popt)
    f_fit = abs(best[1][6]) / (2 * math.pi)
    assert 0.0 <= f_fit / f_hand - 1.0 < 0.02
    # and not the mandible alone on a held bar (sqrt(k/m_mandible): 7 % lower)
    f_held = math.sqrt(k / MANDIBLE_KG) / (2 * math.pi)
    assert abs(f_fit / f_held - 1.0) > 0.05


def test_doubling_the_sheet_damping_moves_the_force_trace_as_stated():
    # The paper's sheet damping is 5 N s/m; doubling it adds 5 N s/m x the sheet's velocity
    # to the sheet force.  The registry's value is the baseline: if it were not the paper's
    # 5, the doubled run would not differ as stated.
    base = defaults()
    doubled = base.copy()
    doubled[INDEX['tendon_damping']] = 2 * 5.0
    a, b = simulate_batch([REF, REF], np.array([base, doubled]))
    n = min(len(a.t), len(b.t))
    m = (a.t[:n] > 0.0) & (a.t[:n] < a.impact_time_s)
    t = a.t[:n][m]
    v_sheet = a['closer_tendon_velocity_m_s'][:n][m]
    d_sheet = b['closer_tendon_force_n'][:n][m] - a['closer_tendon_force_n'][:n][m]
    d_out = b['f_output_n'][:n][m] - a['f_output_n'][:n][m]
    # first 2 ms, before the changed force has moved the jaw much: dF = 5 N s/m x v_sheet
    early = (t > 5e-4) & (t < 2e-3)
    assert np.allclose(d_sheet[early], 5.0 * v_sheet[early], rtol=0.2, atol=0.01)
    # over the movement: Foutput moves by 0.5-2 N at most (measured 0.97 N), RMS 0.2-1 N
    assert 0.5 < np.max(np.abs(d_out)) < 2.0
    assert 0.2 < np.sqrt(np.mean(d_out ** 2)) < 1.0
    # a more damped sheet takes energy: the impact is slower, by 0.2-2 % (measured 0.6 %)
    assert 0.002 < 1 - b.impact_velocity_m_s / a.impact_velocity_m_s < 0.02
