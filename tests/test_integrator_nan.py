"""
A NaN in a Newton increment is a failed step, never a converged one.

The convergence test took the largest scaled increment with ``e > err``, which is False for
NaN: a step whose increments were all NaN kept err = 0 and "converged", so a parameter that
turns the right-hand side NaN (here the end stop's damping, which acts only at contact) gave a
trial of NaN positions flagged as converged.  Now the trial stops there, flagged as failed,
with no NaN in what it returns (the finder counts such evaluations as failed).

The scalar kernel only: the SIMD kernel's end-stop force clips with ``f if f > 0 else 0``,
which maps a NaN force to 0, so this damping gives no NaN right-hand side there (the
convergence test is fixed in both kernels).
"""

import numpy as np
import pytest

from jaw_sim_pkg.model import Condition
from jaw_sim_pkg.model.parameters import INDEX, defaults
from jaw_sim_pkg.model.integrator import IntegrationError, Status
from jaw_sim_pkg.model.simulate import simulate_batch

CONDITION = Condition(40.0, 0.0245, 0.0037)


@pytest.mark.parametrize('kernel', ['scalar'])
def test_a_nan_right_hand_side_fails_the_trial(kernel):
    p = defaults().copy()
    p[INDEX['device_end_damping']] = np.nan
    tr, = simulate_batch([CONDITION], p[None, :], static_s=0.005, t_max_s=0.05,
                         after_impact_s=0.01, dt_s=1e-4, kernel=kernel)
    assert not tr.converged and tr.status is Status.NOT_CONVERGED
    assert np.all(np.isfinite(tr['lower_bar_position_m']))
    # checked, it says when, with which step and where
    with pytest.raises(IntegrationError, match=rf'after t = {tr.t[-1]:.7g} s in condition '
                       rf'{CONDITION.label} \(internal step h = 0.0001 s, split down to '
                       rf'1.5625e-06 s\): NOT_CONVERGED'):
        tr.check()
    # it ran up to the contact, where the damping first acts
    assert tr['lower_bar_position_m'][-1] > 0.9 * CONDITION.travel_m


@pytest.mark.parametrize('kernel', ['scalar', 'simd'])
def test_the_same_trial_with_a_finite_damping_converges(kernel):
    tr, = simulate_batch([CONDITION], defaults()[None, :], static_s=0.005, t_max_s=0.05,
                         after_impact_s=0.01, dt_s=1e-4, kernel=kernel)
    assert tr.converged and tr.check() is tr
    assert np.all(np.isfinite(tr['lower_bar_position_m']))
