"""
The velocity estimate's smoothing window, pinned by signals no cubic differentiates exactly.

Both velocity estimates (``analysis.measures.smooth_velocity`` for the figures and the trial
tables, ``diagnosis.dataset.velocity`` for the finder) are documented as a cubic
Savitzky-Golay derivative over about 1 ms: 11 samples at the rig's 10 kHz.  A polynomial
signal cannot pin that (any window differentiates a cubic exactly), so the signals here are
the release's velocity step response and a sine at the movement's bandwidth, and the
reference is a second method: a least-squares cubic (numpy.polyfit) over each 11-sample
window, differentiated at its centre.  A window of 9 or 13 samples changes the error by 19 %
(the step) or a factor of 2 (the sine); 10 ms by far more.
"""

import numpy as np
import pytest

from jaw_sim_pkg.analysis import measures
from jaw_sim_pkg.diagnosis import dataset

DT_S = 1e-4                 # the rig's 10 kHz sensors
DOCUMENTED_SAMPLES = 11     # "Savitzky-Golay, cubic, ~1 ms" at 10 kHz (README, docstrings)
T_S = np.arange(-5e-3, 20e-3 + DT_S / 2, DT_S)


def _step_response(v_m_s=0.3, tau_s=2e-3):
    """Position and velocity of a bar whose velocity rises as 1 - exp(-t/tau) at t = 0."""
    t = np.maximum(T_S, 0.0)
    x = v_m_s * (t - tau_s * (1.0 - np.exp(-t / tau_s)))
    return x, v_m_s * (1.0 - np.exp(-t / tau_s))


def _sine(freq_hz=100.0, amp_m=2e-3):
    w = 2 * np.pi * freq_hz
    return amp_m * np.sin(w * T_S), amp_m * w * np.cos(w * T_S)


def _local_cubic_slope(x, n):
    """Derivative at each window's centre of the least-squares cubic over n samples."""
    h = n // 2
    out = np.full_like(x, np.nan)
    tau = (np.arange(n) - h) * DT_S
    for i in range(h, len(x) - h):
        out[i] = np.polyfit(tau, x[i - h:i + h + 1], 3)[-2]
    return out


ESTIMATES = {'measures.smooth_velocity': lambda x: measures.smooth_velocity(T_S, x),
             'dataset.velocity': lambda x: dataset.velocity(x, DT_S)}


@pytest.mark.parametrize('estimate', sorted(ESTIMATES))
@pytest.mark.parametrize('signal', [_step_response, _sine])
def test_velocity_is_the_documented_window_cubic(estimate, signal):
    x, v_true = signal()
    got = ESTIMATES[estimate](x)
    h = DOCUMENTED_SAMPLES // 2 + 1    # where every window compared here fits
    inner = slice(h, len(x) - h)
    ref = _local_cubic_slope(x, DOCUMENTED_SAMPLES)
    # the same estimate as the second method, sample by sample, with a window-dependent error
    err_ref = np.max(np.abs(ref[inner] - v_true[inner]))
    err_got = np.max(np.abs(got[inner] - v_true[inner]))
    assert err_got == pytest.approx(err_ref, rel=1e-6)
    assert np.max(np.abs(got[inner] - ref[inner])) < 1e-6 * err_ref + 1e-12
    # and the window matters for this signal: 9 or 13 samples give an error 15 % or more off
    for n in (DOCUMENTED_SAMPLES - 2, DOCUMENTED_SAMPLES + 2):
        other = _local_cubic_slope(x, n)
        err_other = np.max(np.abs(other[inner] - v_true[inner]))
        assert abs(err_other / err_ref - 1.0) > 0.15, n


def test_velocity_error_at_the_release_is_a_few_mm_per_s():
    # the release puts a kink in the velocity (the acceleration jumps from 0 to V/tau =
    # 150 m/s^2); over +-0.5 ms the cubic rounds it off by 6.2 mm/s (2 % of 0.3 m/s), a 2 ms
    # window by 12 mm/s: the documented window keeps the peak velocity within 8 mm/s
    x, v_true = _step_response()
    for estimate in ESTIMATES.values():
        err = np.max(np.abs(estimate(x) - v_true)[5:-5])
        assert 4e-3 < err < 8e-3
