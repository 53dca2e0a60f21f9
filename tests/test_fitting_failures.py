"""
The reconstruction counts the evaluations that gave no number, and says which claims.

A parameter set the model cannot simulate costs ``FAILED_COST`` and a claim it cannot compute
``NAN_ERROR`` tolerances, as before; both are now counted in ``Failures`` (the fit's result,
its print-out and the data file; the posterior's document), so a fit that ran on failures
says so.
"""

import math

import numpy as np
import pytest

from jaw_sim_pkg.fitting import reconstruct as R
from jaw_sim_pkg.model.conditions import ConditionError
from jaw_sim_pkg.model.parameters import defaults
from jaw_sim_pkg.reproduce.claims import Claim


def _claims(model_r1):
    return [Claim('R1', 'a number', 10.0, model_r1, 'N', 1.0),
            Claim('R2a', 'another', 5.0, 5.5, 'N', 1.0),
            Claim('R9', 'held out', 1.0, math.nan, 'N', 1.0)]


def test_nan_claims_are_counted_with_their_ids(monkeypatch):
    monkeypatch.setattr(R.claims_mod, 'compute', lambda p: _claims(math.nan))
    failures = R.Failures()
    c = R.cost(defaults(), 'paper', failures)
    # the cost is what it was: NAN_ERROR tolerances for R1, 0.5 for R2a, R9 not an objective
    assert c == pytest.approx(R.NAN_ERROR ** 2 + 0.25)
    R.cost(defaults(), 'paper', failures)
    assert (failures.simulations, failures.nan_evaluations) == (0, 2)
    assert failures.nan_claims == {'R1': 2}
    assert 'R1 x2' in failures.text() and '2 evaluations' in failures.text()


@pytest.mark.parametrize('error', [RuntimeError('integration failed to converge'),
                                   ConditionError('travel_m = -1 is outside')])
def test_failed_simulations_are_counted_with_the_first_error(monkeypatch, error):
    def fail(p):
        raise error
    monkeypatch.setattr(R.claims_mod, 'compute', fail)
    failures = R.Failures()
    assert R.cost(defaults(), 'paper', failures) == R.FAILED_COST
    assert R.cost(defaults(), 'paper') == R.FAILED_COST     # not counted: no Failures given
    assert failures.simulations == 1 and str(error) in failures.first_error
    total = R.Failures(nan_evaluations=1, nan_claims={'R1': 1})
    total.add(failures)
    assert (total.simulations, total.nan_evaluations, total.first_error) == (
        1, 1, failures.first_error)


def test_the_fit_reports_its_failures(monkeypatch, capsys):
    calls = []

    def sometimes(p):
        calls.append(1)
        if len(calls) % 3 == 0:
            raise RuntimeError('integration failed to converge')
        return _claims(10.0 + float(np.sum(p)) * 1e-6)
    monkeypatch.setattr(R.claims_mod, 'compute', sometimes)
    result = R.fit('paper', maxfev=12, seed=0, restarts=1, scheduler='none')
    out = capsys.readouterr().out
    assert result.failures.simulations == len(calls) // 3 > 0
    assert result.evaluations == len(calls)
    assert f'{result.failures.simulations} failed simulations' in out.splitlines()[-1]
