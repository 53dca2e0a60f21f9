"""Ablations switch off exactly what they name."""

import numpy as np
import pytest

from jaw_sim_pkg.model import Condition, simulate
from jaw_sim_pkg.model.parameters import INDEX, defaults

BASE = Condition(100.0, 0.0335, 0.006, free_jaw=True)


def _moving(tr):
    return tr.t > 0


def test_no_force_velocity_makes_active_force_the_isometric_one():
    tr = simulate(Condition(100.0, 0.0335, 0.006, free_jaw=True, ablation='no_force_velocity'))
    m = _moving(tr)
    assert np.max(np.abs(tr['closer_fibre_velocity_m_s'][m])) > 0.1
    np.testing.assert_allclose(tr['closer_active_force_n'][m],
                               tr['closer_isometric_active_force_n'][m], rtol=1e-12)
    base = simulate(BASE)
    assert not np.allclose(base['closer_active_force_n'][_moving(base)][:50],
                           base['closer_isometric_active_force_n'][_moving(base)][:50])


def test_no_active_force_length_makes_isometric_force_constant():
    p = defaults()
    tr = simulate(Condition(100.0, 0.0335, 0.006, free_jaw=True,
                            ablation='no_active_force_length'), p)
    r = tr.recruitment[0]
    np.testing.assert_allclose(tr['closer_isometric_active_force_n'],
                               r * p[INDEX['closer_fmax']], rtol=1e-12)
    # the passive force is untouched: same static passive force as the baseline
    base = simulate(BASE, p)
    assert tr['closer_passive_force_n'][0] == pytest.approx(base['closer_passive_force_n'][0])


def test_rigid_closer_tendon_keeps_sheet_length():
    tr = simulate(Condition(100.0, 0.0335, 0.006, free_jaw=True, ablation='rigid_closer_tendon'))
    assert np.ptp(tr['closer_tendon_length_m']) == 0.0
    # the fibres then take the whole length change of the muscle
    m = tr.t >= 0
    dl_fibre = tr['closer_fibre_length_m'][m][0] - tr['closer_fibre_length_m'][m][-1]
    assert dl_fibre == pytest.approx(tr['mandible_position_m'][m][-1], rel=1e-9)
    # the opener sheet still stretches
    assert np.ptp(tr['opener_tendon_length_m']) > 0


def test_free_jaw_removes_the_device():
    tr = simulate(BASE)
    m = tr.t > 0
    assert np.all(tr['f_output_n'][m] == 0.0)
    assert np.all(tr['f_resistance_n'][m] == 0.0)
    assert np.all(tr['lower_bar_position_m'] == 0.0)
    assert tr.impact_time_s > 0 and tr.impact_velocity_m_s > 0.1


def test_device_trial_moves_the_lower_bar_to_the_end_stop():
    tr = simulate(Condition(100.0, 0.0335, 0.0037), after_impact_s=0.01)
    assert tr['lower_bar_position_m'].max() >= 0.0037
    assert tr['f_end_n'].max() > 10.0                  # the rubber cap stops the bar
    assert tr['lower_bar_position_m'].max() < 0.0037 + 0.5e-3
