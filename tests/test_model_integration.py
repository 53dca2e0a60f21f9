"""The fixed-step Radau integrator: step-halving convergence and agreement with solve_ivp."""

import numpy as np
import pytest

from jaw_sim_pkg.model import Condition, simulate, simulate_batch
from jaw_sim_pkg.model.reference import channels_at, simulate_reference
from jaw_sim_pkg.model.simulate import N_SUB

CASES = [Condition(100.0, 0.0335, 0.0037), Condition(100.0, 0.0245, 0.0037),
         Condition(40.0, 0.0335, 0.0011), Condition(100.0, 0.0335, 0.008, free_jaw=True)]


@pytest.mark.parametrize('cond', CASES, ids=lambda c: c.label)
def test_halving_the_internal_step_changes_impact_velocity_below_0p1_percent(cond):
    v = [simulate(cond, n_sub=n).impact_velocity_m_s for n in (N_SUB, 2 * N_SUB)]
    assert np.isfinite(v).all()
    assert abs(v[1] - v[0]) / abs(v[1]) < 1e-3


@pytest.mark.parametrize('cond', CASES, ids=lambda c: c.label)
def test_agrees_with_solve_ivp_radau(cond):
    tr = simulate(cond)
    t_imp, v_imp, sol, aux = simulate_reference(cond, method='Radau', rtol=1e-8)
    assert tr.impact_time_s == pytest.approx(t_imp, rel=1e-3)
    assert tr.impact_velocity_m_s == pytest.approx(v_imp, rel=1e-3)
    m = (tr.t > 0) & (tr.t < t_imp)
    ref = channels_at(sol, aux, None, tr.t[m])
    # force trace within 0.1 % of the initial force everywhere in the movement
    err = np.max(np.abs(ref[:, 1] - tr.data[m, 1])) / cond.fstart_n
    assert err < 1e-3
    err_bar = np.max(np.abs(ref[:, 9] - tr.data[m, 9])) / cond.travel_m
    assert err_bar < 1e-3


def test_batch_equals_single_trials():
    conds = CASES[:3]
    batch = simulate_batch(conds)
    for c, b in zip(conds, batch):
        s = simulate(c)
        assert np.array_equal(s.data, b.data)
        assert s.impact_velocity_m_s == b.impact_velocity_m_s


def test_batch_accepts_one_parameter_set_per_trial():
    from jaw_sim_pkg.model.parameters import INDEX, defaults
    p = np.repeat(defaults()[None], 2, axis=0)
    p[1, INDEX['lower_bar_mass']] *= 2.0
    a, b = simulate_batch([Condition()] * 2, p)
    # a heavier lower bar is slower at impact
    assert b.impact_velocity_m_s < a.impact_velocity_m_s


def test_steps_the_newton_must_subdivide_agree_with_solve_ivp():
    # a closer deactivation at F40 / MO 24.5 makes Newton subdivide steps after the release:
    # the sub-steps must restart from the right state and rhs (they once reused a stale f0)
    from jaw_sim_pkg.model.parameters import INDEX, defaults
    p = defaults()
    p[INDEX['deactivation_depth']] = 0.3
    p[INDEX['deactivation_time_constant']] = 0.01
    cond = Condition(40.0, 0.0245, 0.0011)
    tr = simulate(cond, p)
    t_imp, v_imp, _, _ = simulate_reference(cond, p, method='Radau', rtol=1e-8)
    assert tr.converged
    assert tr.impact_velocity_m_s == pytest.approx(v_imp, rel=1e-3)


def test_a_step_that_does_not_converge_is_reported_with_its_time_and_step():
    # the integrator's kernel returns a status; step_block raises with t and h in Python
    from jaw_sim_pkg.model import defaults, layout as L, static_state
    from jaw_sim_pkg.model.integrator import IntegrationError, Status, _step_block, step_block
    p = defaults()
    y, aux = static_state(p, CASES[0])
    aux[L.RELEASED] = 1.0      # the device released: the jaw moves
    out = np.empty((3, L.N_CHANNELS))
    assert step_block(0.0, y.copy(), 1e-4, 3, 2, p, aux, out) == pytest.approx(3e-4)
    # a 1 s step: Newton fails even on 64 sub-steps of 15.6 ms
    status, t, done = _step_block(0.0, y.copy(), 1.0, 3, 1, p, aux, out)
    assert Status(status) == Status.NOT_CONVERGED and t == 0.0 and done == 0
    with pytest.raises(IntegrationError, match=r'at t = 0 s in trial X \(output step 1 of 3, '
                       r'internal step h = 1 s, split down to 0\.015625 s\): NOT_CONVERGED'):
        step_block(0.0, y.copy(), 1.0, 3, 1, p, aux, out, ' in trial X')
