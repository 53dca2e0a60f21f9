"""The scalar kernel from its Python bodies (``model.interpreted``): the same run, all seen."""

import importlib

import numpy as np
import pytest

from jaw_sim_pkg.model import Condition, defaults, integrator, layout as L
from jaw_sim_pkg.model.equilibrium import static_state
from jaw_sim_pkg.model.interpreted import CONTAINERS, LEAVES, interpreted

sim = importlib.import_module('jaw_sim_pkg.model.simulate')
ARGS = dict(static_s=0.002, after_impact_s=0.002, t_max_s=0.03)


def _trial(run):
    p = defaults()
    y, aux = static_state(p, Condition(100.0, 0.0335, 0.0037))
    rows = sim._n_rows(ARGS['static_s'], ARGS['t_max_s'], sim.DT_S)
    out = np.full((rows, L.N_CHANNELS), np.nan)
    summary = np.zeros(4)
    run(p, aux, y, sim.DT_S, sim.N_SUB, int(round(ARGS['static_s'] / sim.DT_S)),
        ARGS['after_impact_s'], ARGS['t_max_s'], out, summary)
    return out, summary


def _counter(calls, name):
    def wrap(piece):
        def counted(*a):
            calls[name] += 1
            return piece(*a)
        return counted
    return wrap


def test_the_interpreted_run_is_the_compiled_run_with_every_piece_seen():
    compiled_out, compiled_summary = _trial(sim._run)
    calls = dict.fromkeys(CONTAINERS + LEAVES, 0)
    with interpreted({k: _counter(calls, k) for k in calls}):
        out, summary = _trial(sim._run.py_func)
    np.testing.assert_array_equal(out, compiled_out)
    np.testing.assert_array_equal(summary, compiled_summary)
    # every piece is reached through the module (a compiled caller would hide its callees)
    assert all(n > 0 for n in calls.values()), calls
    assert calls['_lu_solve'] >= calls['radau_step'] >= calls['_newton_matrix']
    assert calls['record'] == np.count_nonzero(np.isfinite(out[:, 0]))


def test_everything_is_restored_also_after_an_exception():
    before = {k: getattr(integrator, k) for k in CONTAINERS + LEAVES}
    before_sim = (sim.record, sim.advance)
    with pytest.raises(RuntimeError, match='inside'):
        with interpreted({'f': lambda piece: piece}):
            assert integrator.radau_step is before['radau_step'].py_func
            raise RuntimeError('inside')
    assert all(getattr(integrator, k) is v for k, v in before.items())
    assert (sim.record, sim.advance) == before_sim


def test_a_piece_that_does_not_exist_is_refused_by_name():
    with pytest.raises(ValueError, match='not a kernel piece: rhs'):
        with interpreted({'rhs': lambda piece: piece}):
            pass
