"""
Screening reaches a hidden effect whose chi-square is not one valley in its size.

A short-range stiffness of 98 (magnitude 0.78) hidden in the small protocol: refitted from its
true values it lowers the BIC by about 490, but a joint fit started at 50 or 70 slides to a
stiffness near 0 (the baseline's parameters absorb the first steps), so a screening from the
null values and mid-range alone gained nothing and the set came out ``unexplained``.  The
screening's grid of magnitudes (``explain.SCREEN_MAGNITUDES``) reaches it from 20.
"""

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.refit import DEFAULT_BUDGET, fit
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
