"""Exact static equilibrium before unloading, and the bad conditions it rejects."""

import numpy as np
import pytest

from jaw_sim_pkg.model import Condition, ConditionError, layout as L, simulate, static_state
from jaw_sim_pkg.model.dynamics import evaluate
from jaw_sim_pkg.model.parameters import INDEX, defaults

CONDITIONS = [Condition(f, mo, 0.0037) for f in (40.0, 100.0) for mo in (0.0245, 0.0335)]


@pytest.mark.parametrize('cond', CONDITIONS, ids=lambda c: c.label)
def test_static_bite_is_an_exact_equilibrium(cond):
    p = defaults()
    y, aux = static_state(p, cond)
    dy = np.empty(L.N_STATE)
    obs = np.empty(L.N_CHANNELS)
    evaluate(-1e-3, y, p, aux, dy, obs)
    assert np.max(np.abs(dy[[1, 3, 5, 7]])) < 1e-8      # zero accelerations
    assert np.max(np.abs(dy[[0, 2, 4, 6]])) == 0.0     # nothing moves
    assert obs[L.CH['f_output_n']] == pytest.approx(cond.fstart_n, rel=1e-12)
    f_op = p[INDEX['opener_force']]
    assert obs[L.CH['closer_tendon_force_n']] - obs[L.CH['opener_tendon_force_n']] == \
        pytest.approx(cond.fstart_n, rel=1e-12)
    assert obs[L.CH['opener_tendon_force_n']] == pytest.approx(f_op, rel=1e-12)
    assert 0 < aux[L.CLOSER_RECRUITMENT] < 1 and 0 < aux[L.OPENER_RECRUITMENT] < 1


def test_no_start_up_transient_when_the_static_bite_is_integrated():
    # integrate the held bite itself (as the rig does) for 10 ms: nothing may drift
    from jaw_sim_pkg.model.integrator import step_block
    p = defaults()
    for cond in CONDITIONS:
        y, aux = static_state(p, cond)
        y0 = y.copy()
        out = np.empty((100, L.N_CHANNELS))
        step_block(-0.01, y, 1e-4, 100, 2, p, aux, out)
        assert np.ptp(out[:, L.CH['f_output_n']]) < 1e-9 * cond.fstart_n
        assert np.max(np.abs(y - y0)) < 1e-12
    # and the offline simulation's hold shows the bite force exactly
    tr = simulate(Condition(), static_s=0.005)
    hold = tr.t < 0
    assert hold.sum() >= 50
    assert np.all(tr['f_output_n'][hold] == pytest.approx(100.0, rel=1e-12))


def test_reference_geometry_reproduces_the_papers_fibre_lengths():
    p = defaults()
    for mo, closer, opener in ((0.0335, 1.22, 0.71), (0.0245, 1.10, 0.91)):
        y, _ = static_state(p, Condition(100.0, mo, 0.0037))
        assert y[L.CLOSER_FIBRE_LENGTH] / p[INDEX['closer_optimal_fibre_length']] == \
            pytest.approx(closer, abs=0.005)
        assert y[L.OPENER_FIBRE_LENGTH] / p[INDEX['opener_optimal_fibre_length']] == \
            pytest.approx(opener, abs=0.005)


def test_tooth_suspension_precompression_moves_the_muscles():
    # a bigger bite compresses the suspension more: the mandible sits further closed
    p = defaults()
    _, a40 = static_state(p, Condition(40.0))
    _, a100 = static_state(p, Condition(100.0))
    dk = (100.0 - 40.0) / p[INDEX['tooth_suspension_stiffness']]
    assert a40[L.CLOSER_MTU_STATIC] - a100[L.CLOSER_MTU_STATIC] == pytest.approx(dk, rel=1e-9)


def test_force_beyond_closer_capacity_is_rejected_with_a_sentence():
    with pytest.raises(ConditionError, match=r'initial force = .* is beyond what the closers can '
                                             r'give at mouth opening 33.5 mm \(at most'):
        static_state(defaults(), Condition(550.0, 0.0335, 0.0037))


@pytest.mark.parametrize('kw, what', [({'mouth_opening_m': 0.05}, 'mouth opening = 50 mm'),
                                      ({'travel_m': 0.0}, 'travel distance = 0 mm'),
                                      ({'fstart_n': -5.0}, 'initial force'),
                                      ({'ablation': 'no_tendon'}, 'ablation')])
def test_out_of_range_conditions_name_the_value(kw, what):
    with pytest.raises(ConditionError, match=what):
        Condition(**kw).validate()
