"""Muscle-fibre and tendinous-sheet curves at known points, continuity and monotonicity."""


import numpy as np
import pytest

from jaw_sim_pkg.model import fibre, tendinous_sheet
from jaw_sim_pkg.model.parameters import REGISTRY

A, B, S = 2.46, 0.545, 0.216


def test_force_length_is_one_at_optimum_and_takes_hand_computed_values():
    # Otten's curve with the paper's a, b, s, evaluated by hand (not by the model) at the
    # paper's normalized lengths (Fig. 8: 0.71, 0.91 openers; 1.10, 1.22 closers) and at its
    # half-maximum points l = (1 -+ s ln(2)^(1/a))^(1/b) = 0.68534, 1.36774
    known = {1.0: 1.0, 0.71: 0.57293, 0.91: 0.97290, 1.10: 0.96849, 1.22: 0.81084,
             0.68534496: 0.5, 1.36773844: 0.5, 0.5: 0.08029, 1.5: 0.24784}
    for ln, expected in known.items():
        assert fibre.active_force_length(ln, A, B, S) == pytest.approx(expected, abs=1e-5), ln
    # the registry holds the paper's constants
    assert (REGISTRY['fl_a'].value, REGISTRY['fl_b'].value, REGISTRY['fl_s'].value) == (A, B, S)


def test_force_length_rises_then_falls():
    ln = np.linspace(0.5, 1.6, 200)
    f = np.array([fibre.active_force_length(x, A, B, S) for x in ln])
    i = int(np.argmax(f))
    assert ln[i] == pytest.approx(1.0, abs=0.01)
    assert np.all(np.diff(f[:i]) > 0) and np.all(np.diff(f[i + 1:]) < 0)


@pytest.mark.parametrize('k', [0.17, 0.25])
@pytest.mark.parametrize('ratio', [1.0, 4.0])
def test_force_velocity_known_points_and_continuity(k, ratio):
    asym = 1.8
    assert fibre.force_velocity(0.0, k, asym, ratio) == 1.0
    assert fibre.force_velocity(1.0, k, asym, ratio) == 0.0
    assert fibre.force_velocity(1.5, k, asym, ratio) == 0.0
    # Hill hyperbola at u = 0.5
    assert fibre.force_velocity(0.5, k, asym, ratio) == pytest.approx(0.5 / (1 + 0.5 / k))
    # continuity in value at v = 0, slope ratio as specified
    e = 1e-7
    left = fibre.force_velocity(-e, k, asym, ratio)
    right = fibre.force_velocity(e, k, asym, ratio)
    assert left == pytest.approx(1.0, abs=1e-5) and right == pytest.approx(1.0, abs=1e-5)
    slope_con = (1.0 - right) / e
    slope_ecc = (left - 1.0) / e
    assert slope_con == pytest.approx(1 + 1 / k, rel=1e-4)
    assert slope_ecc / slope_con == pytest.approx(ratio, rel=1e-4)
    # eccentric branch rises towards the asymptote, never beyond
    assert fibre.force_velocity(-1e3, k, asym, ratio) == pytest.approx(asym, abs=1e-2)
    u = np.linspace(-3, 1.2, 500)
    f = np.array([fibre.force_velocity(x, k, asym, ratio) for x in u])
    assert np.all(np.diff(f) <= 0) and np.all(f <= asym) and np.all(f >= 0)


def test_fibre_type_interpolation_and_vmax_recruitment():
    assert fibre.interpolate_fibre_type(0.12, 0.17, 0.25) == pytest.approx(0.1796)
    assert fibre.interpolate_fibre_type(0.83, 7.1, 18.3) == pytest.approx(16.396)
    assert fibre.vmax_of_recruitment(2.0, 1.0, 0.3) == pytest.approx(2.0)
    assert fibre.vmax_of_recruitment(2.0, 0.0, 0.3) == pytest.approx(0.6)


def test_passive_force_at_known_points():
    # zero up to the slack length; an exponential of rate k above it: F = scale exactly where
    # exp(k (l - slack)) = 2, i.e. at l = slack + ln 2 / k, and 10 scale where it is 11
    k, scale = 7.0, 0.01
    assert fibre.passive_force(0.9, 1.0, k, scale) == 0.0
    assert fibre.passive_force(1.0, 1.0, k, scale) == 0.0
    assert fibre.passive_force(1.0 + 0.6931471805599453 / k, 1.0, k, scale) == \
        pytest.approx(0.01, rel=1e-12)
    assert fibre.passive_force(1.0 + 2.3978952727983707 / k, 1.0, k, scale) == \
        pytest.approx(0.10, rel=1e-12)
    # the paper's number: the closers' passive force is 19 N before unloading at 100 N and
    # MO 33.5 mm, where the fibres stand at 1.22 optimal lengths (Results, Fig. 7; +-2 N, the
    # claims' force tolerance)
    f_pe = REGISTRY['closer_fmax'].value * fibre.passive_force(
        1.22, REGISTRY['passive_slack_length'].value, REGISTRY['passive_stiffness'].value,
        REGISTRY['passive_scale'].value)
    assert f_pe == pytest.approx(19.0, abs=2.0)


def test_tendinous_sheet_reaches_fmax_at_its_strain_and_inverts():
    eps = REGISTRY['tendon_strain_at_fmax'].value
    shape = REGISTRY['tendon_shape'].value
    rest, fmax = 0.1, 622.0
    assert tendinous_sheet.elastic_force(rest, rest, eps, shape, fmax) == 0.0
    assert tendinous_sheet.elastic_force(rest * (1 + eps), rest, eps, shape, fmax) == \
        pytest.approx(fmax, rel=1e-12)
    for f in (5.0, 105.1, 400.0):
        length = tendinous_sheet.length_at_force(f, rest, eps, shape, fmax)
        assert tendinous_sheet.elastic_force(length, rest, eps, shape, fmax) == \
            pytest.approx(f, rel=1e-10)
    # the sheet is slack below its rest length and never pushes, even when shortening fast
    assert tendinous_sheet.force(rest * 0.99, 0.0, rest, eps, shape, fmax, 5.0) == 0.0
    length = tendinous_sheet.length_at_force(1.0, rest, eps, shape, fmax)
    assert tendinous_sheet.force(length, -10.0, rest, eps, shape, fmax, 5.0) == 0.0
    # stiffness grows with strain (exponential toe)
    ls = rest * (1 + np.linspace(0.001, eps, 50))
    f = np.array([tendinous_sheet.elastic_force(x, rest, eps, shape, fmax) for x in ls])
    assert np.all(np.diff(np.diff(f)) > 0)
