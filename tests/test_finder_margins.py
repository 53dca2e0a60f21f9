"""
The finder's margin rule end to end: a mechanism is named only when its BIC beats every
rival's by ``explain.MIN_MARGIN_BIC`` (10).

The set hides an opening force that builds up after the release (one parameter: its size).
Two plug-in candidates both reproduce it exactly: ``OpeningForce`` with that one parameter,
and a twin with the same effect plus ``k`` parameters that do not act (an over-parametrized
rival).  Both refits reach the same chi-square, so the BIC gains differ by k ln(n) alone (n:
the residuals counted as N/4 independent samples), a controlled amount:

- k = 2: the twins are 6.4 BIC apart (6-8): neither may be named;
- k = 4: 12.7 apart: the one-parameter mechanism is named.

Only the verdict and the named mechanism are asserted (through ``diagnose``), so the test
holds for any finder that keeps the rule.
"""

import math

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis import refit as refit_module
from jaw_sim_pkg.diagnosis.refit import (FIT_SIGNALS, Problem, fit, fit_many, fit_mask,
                                         idle_parameters)
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter

pytestmark = pytest.mark.timeout(600)

# three conditions, short travel, 2 subjects x 2 repeats, no calibration trials: the fit's
# residuals (from the release, every 0.5 ms, force and position) counted as N/4 give n = 24
PROTOCOL = Protocol(fstarts_n=(40.0, 70.0, 100.0), mouth_openings_m=(0.0335,),
                    travels_m=(0.0011,), subjects=2, repeats=2, calibration_repeats=0)
BUDGET = 60           # trust-region iterations per refit: every refit converges


class OpeningForce(Mechanism):
    name = 'opening_force'
    summary = 'An opening force on the mandible builds up after the release (tau 5 ms).'
    parameters = (MechanismParameter('opening_force_n', 'N', 0.0, 10.0, (2.0, 5.0)),)

    def tables(self, values, condition, t_s):
        return {'force_n': values['opening_force_n'] * (1.0 - np.exp(-t_s / 5e-3))}


def _twin(k):
    """The same effect with ``k`` more parameters that do not act."""
    idle = tuple(MechanismParameter(f'idle_{i}', '1', 0.0, 1.0, (0.2, 0.8)) for i in range(k))
    return type(f'OpeningForceWith{k}Idle', (OpeningForce,),
                {'name': f'opening_force_{k}_idle',
                 'parameters': OpeningForce.parameters + idle})()


@pytest.fixture(scope='module')
def data():
    trials, _ = synthesize('opening_force', 3, 0.8, PROTOCOL, OpeningForce())
    return group(trials)


def _bic_gap(data, k):
    n = sum(int(fit_mask(cd).sum()) for cd in data) * len(FIT_SIGNALS) / 4
    return k * math.log(n)


def test_twins_6_to_8_bic_apart_name_neither(data):
    assert 6.0 <= _bic_gap(data, 2) <= 8.0          # the set is what the test says
    d = explain.diagnose(data, [OpeningForce(), _twin(2)], budget=BUDGET)
    assert d.verdict == 'unexplained', [(c.mechanism.name, c.delta_bic) for c in d.candidates]
    assert d.chosen is None


def test_twins_12_or_more_bic_apart_name_the_better(data):
    assert _bic_gap(data, 4) >= 12.0
    d = explain.diagnose(data, [_twin(4), OpeningForce()], budget=BUDGET)
    assert d.verdict == 'missing_physics', [(c.mechanism.name, c.delta_bic)
                                            for c in d.candidates]
    assert d.chosen.mechanism.name == 'opening_force'


def test_idle_parameters_from_the_start_jacobian_as_from_their_probes(data):
    """A computed Jacobian column saves the probe of an acting parameter, never an idle one's."""
    prob = Problem(data, [_twin(2)])
    u0 = prob.start_unit()
    acting = [i for i, f in enumerate(prob.free) if f.name == 'opening_force_n']
    mech = [i for i, f in enumerate(prob.free) if f.role == 'opening_force_2_idle']
    probed = idle_parameters(prob, u0)
    fresh = Problem(data, [_twin(2)])      # its own cache of model runs
    columns = dict(zip(mech, fresh.fd_jacobian(u0, mech).T))
    runs = len(fresh._cache)
    assert idle_parameters(fresh, u0, columns) == probed
    # the two idle parameters are probed (their columns are zero), the acting one is not
    assert len(fresh._cache) - runs == 2
    assert sorted(probed) == sorted(set(mech) - set(acting)) and len(probed) == 2


def test_fits_from_several_starts_in_lockstep_are_the_fits_from_each_alone(data, monkeypatch):
    """``refit.fit_many``: each start's FitResult bitwise ``fit``'s, the steps batched."""
    mech = [OpeningForce()]
    starts = [(None, {'opening_force_n': v}) for v in (0.5, 3.0, 8.0)]
    kw = dict(budget=8, final_jacobian=False, max_refresh=0)
    alone = [fit(data, mech, start=s, values=v, **kw) for s, v in starts]
    sizes = []
    real = refit_module.predict_many

    def counting(data_, points, *a, **k):
        sizes.append(len(points))
        return real(data_, points, *a, **k)
    monkeypatch.setattr(refit_module, 'predict_many', counting)
    together = fit_many(data, mech, starts, **kw)
    for one, other in zip(alone, together):
        assert np.array_equal(one.unit_x, other.unit_x) and one.chi2 == other.chi2
        assert one.prior_chi2 == other.prior_chi2 and np.array_equal(one.jac, other.jac)
    # the three starts' steps in one batch each (the larger ones: their start Jacobians)
    assert sizes.count(3) >= 2, sizes
