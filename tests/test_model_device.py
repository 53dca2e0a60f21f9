"""The device's Fmagnet: the remnant pull decays in time and falls with the gap the bar opens."""

import numpy as np
import pytest

from jaw_sim_pkg.model import device
from jaw_sim_pkg.model.parameters import INDEX, set_values
from jaw_sim_pkg.rig.device_model import DeviceParams, ResistanceModel

FSTART, OFFSET, TAU, TRAVEL = 100.0, 2.0, 1e-3, 3.7e-3


def _magnet(t_s, x_m, gap_m):
    out = np.empty(5)
    device.components(t_s, x_m, 0.0, FSTART, TRAVEL, OFFSET, TAU, gap_m, 0.0, 250.0, 3e-3,
                      1e8, 3.0, out)
    return out


def test_fresistance_is_continuous_at_the_release_whatever_the_gap():
    for gap in (0.0, 2e-4, 1e-3):
        assert _magnet(0.0, 0.0, gap)[0] == pytest.approx(FSTART)


def test_the_pull_falls_to_a_quarter_when_the_bar_has_opened_one_gap():
    # (1 + x/gap)^-2 at x = gap is 1/4; at t = tau the remnant field is down to 1/e
    f0 = FSTART - OFFSET
    assert _magnet(0.0, 5e-4, 5e-4)[2] == pytest.approx(f0 / 4.0)
    assert _magnet(TAU, 5e-4, 5e-4)[2] == pytest.approx(f0 / 4.0 / np.e)
    # gap 0 is the earlier law: a decay in time only
    assert _magnet(TAU, 5e-4, 0.0)[2] == pytest.approx(f0 / np.e)


def test_the_rig_linearization_carries_the_gradient_of_the_pull():
    p = set_values('paper')
    gap = p[INDEX['device_magnet_gap']]
    assert gap > 0.0
    dp = DeviceParams.from_vector(p)
    assert dp.magnet_gap_m == gap
    model = ResistanceModel(dp, FSTART, TRAVEL)
    x = 2e-4
    lin = model.linearize(0.0, x, 0.0, 1e-4)
    f0 = (FSTART - p[INDEX['device_offset_force']]) * np.exp(-5e-5 / p[INDEX[
        'device_magnet_time_constant']])
    d_dx = -2.0 * f0 / gap * (1.0 + x / gap) ** -3      # d/dx of f0 (1 + x/gap)^-2
    assert lin.dfdx_n_m == pytest.approx(d_dx, rel=1e-3)
