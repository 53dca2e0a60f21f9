"""
Screening reaches a hidden effect whose chi-square is not one valley in its size.

A short-range stiffness of 98 (magnitude 0.78) hidden in the small protocol: refitted from its
true values it lowers the BIC by about 490, but a joint fit started at 50 or 70 slides to a
stiffness near 0 (the baseline's parameters absorb the first steps), so a screening from the
null values and mid-range alone gained nothing and the set came out ``unexplained``.  The
screening's grid of magnitudes (``explain.SCREEN_MAGNITUDES``) reaches it from 20.  Whether it
did depended on where the baseline's budget ran out (its subject parameters bent to absorb
the stiffness); the start from the registry's subject at mid-range
(``explain.REGISTRY_MAGNITUDES``) reaches it from any such baseline.
"""

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.refit import DEFAULT_BUDGET, Problem, fit, start_vector
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY

SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)


@pytest.fixture(scope='module')
def hidden_stiffness():
    trials, answer = synthesize(['short_range_stiffness'], 1002, [0.78], SMALL)
    data, _ = explain.calibrate_first(group(trials), DEFAULT_BUDGET)
    base = explain.polish(data, fit(data, None, budget=DEFAULT_BUDGET), DEFAULT_BUDGET)
    return data, base, answer['mechanisms'][0]['values']


def test_the_screening_grid_reaches_a_hidden_short_range_stiffness(hidden_stiffness):
    data, base, truth = hidden_stiffness
    s = explain.screen(data, base, LIBRARY['short_range_stiffness'])
    assert s.delta_bic >= explain.MIN_DELTA_BIC
    # ... and the full refit from there ends in the truth's basin, not at a stiffness near 0
    f = explain.refit_candidate(data, base, s, DEFAULT_BUDGET)
    assert f.values['short_range_stiffness'] == pytest.approx(
        truth['short_range_stiffness'], rel=0.2)
    assert base.bic() - f.bic() > 10 * explain.MIN_DELTA_BIC


def test_a_screening_never_ends_worse_than_the_model_it_extends(hidden_stiffness):
    data, base, _ = hidden_stiffness
    for name in ('sarcomere_spread', 'hyoid_mobility'):
        m = LIBRARY[name]
        s = explain.screen(data, base, m)
        # at worst its null values: the same chi-square, charged for the new parameters
        penalty = len(m.parameters) * np.log(base.n_residuals / explain.CORRELATION)
        assert s.delta_bic >= -penalty - 1e-6


def test_the_registry_start_reaches_the_stiffness_a_bent_subject_does_not(hidden_stiffness):
    data, base, truth = hidden_stiffness
    m = LIBRARY['short_range_stiffness']
    free = explain.base_free(base)
    registry = start_vector(data)
    prob = Problem(data, [m], registry, free)
    _, vals = prob.unpack(prob.start_unit(base.values, magnitude=0.5))
    f = fit(data, [m], start=registry, budget=explain.SCREEN_BUDGET, free=free,
            values={**base.values, **vals}, reuse=base, final_jacobian=False, max_refresh=0)
    # a screening's few steps from there remove nine tenths of the baseline's misfit
    assert f.chi2 < 0.1 * base.chi2, (f.chi2, base.chi2)
    # ... and the screening has that start among its own
    s = explain.screen(data, base, m)
    assert s.fit.chi2 + s.fit.prior_chi2 <= f.chi2 + f.prior_chi2 + 1e-9
