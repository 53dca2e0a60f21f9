"""
The finder's BIC: the noise variance profiled, never below the floor the trials measure.

Residuals are in units of the condition means' standard errors, so chi2 / N = 1 is a model at
the noise.  Above it the misfit is noise of the model's own (s^2 = chi2 / N, the relative
form); below it the noise is known (s^2 = 1), so a mechanism that only fits the last
noise-sized wiggles gains its chi-square drop / correlation, not n ln of a ratio of small
numbers.
"""

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis.refit import FitResult

N_RES = 400
CORR = 4
N = N_RES / CORR


def _fit(chi2, n_free=10):
    return FitResult(np.zeros(1), [], {}, chi2, 0.0, N_RES, n_free, [], 0, {})


def test_above_the_floor_a_gain_is_the_relative_one():
    a, b = _fit(4000.0), _fit(2000.0, 11)
    assert a.bic() - b.bic() == pytest.approx(N * np.log(2.0) - np.log(N))


def test_below_the_floor_a_gain_is_the_known_noise_one():
    # chi2 / N = 0.69 -> 0.57: the relative form would credit N ln(0.69 / 0.57) = 19.1
    a, b = _fit(0.69 * N_RES), _fit(0.57 * N_RES, 11)
    assert a.bic() - b.bic() == pytest.approx((0.69 - 0.57) * N_RES / CORR - np.log(N))
    assert a.bic() - b.bic() < N * np.log(0.69 / 0.57) - np.log(N) - 5.0


@pytest.mark.parametrize('eps', [1e-6, 1e-3])
def test_the_two_forms_meet_in_value_and_slope_at_the_floor(eps):
    lo, mid, hi = (_fit(N_RES * (1 + d)).bic() for d in (-eps, 0.0, eps))
    slope = N / N_RES
    assert hi - mid == pytest.approx(slope * eps * N_RES, rel=2 * eps)
    assert mid - lo == pytest.approx(slope * eps * N_RES, rel=2 * eps)


def test_priors_count_as_misfit():
    with_prior = FitResult(np.zeros(1), [], {}, 300.0, 150.0, N_RES, 10, [], 0, {})
    assert with_prior.bic() == pytest.approx(_fit(450.0).bic())
