"""
Kernel runs the finder's predictions share (diagnosis/predict.py).

Points that differ only in parameters the sensors read (``SENSOR_ONLY_SLOTS``: the strain
gauge's time constant, the position sensor's delay) integrate the same trials, so a Jacobian's
columns of those cost no model run: within one batch (``kernel_twins``) and against the last
runs (``_RECENT_RUNS``).  Sharing must never change a prediction: every test compares
bitwise against predictions made separately.
"""

from __future__ import annotations

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import predict
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY
from jaw_sim_pkg.model import conditions as mc
from jaw_sim_pkg.model import sensors, simulate_batch
from jaw_sim_pkg.model.parameters import INDEX, REGISTRY, defaults

SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245,), travels_m=(0.0037,),
                 subjects=1, repeats=2, calibration_repeats=0)
REFLEX = LIBRARY['unloading_reflex']
REFLEX_VALUES = {'reflex_depth': 0.5, 'reflex_latency': 0.011}


@pytest.fixture(scope='module')
def data():
    trials, _ = synthesize('unloading_reflex', 7, 0.5, SMALL)
    return [cd for cd in group(trials) if cd.fixture is None]


@pytest.fixture
def counted(monkeypatch):
    """Count the trials the predictions integrate."""
    n = {'trials': 0}
    original = predict.simulate_batch

    def counting(conds, *a, **kw):
        n['trials'] += len(conds)
        return original(conds, *a, **kw)

    monkeypatch.setattr(predict, 'simulate_batch', counting)
    return n


def _with(p, **slots):
    q = np.array(p, dtype=np.float64)
    for name, v in slots.items():
        q[INDEX[name]] = v
    return q


def _same(a: predict.Prediction, b: predict.Prediction) -> bool:
    return (np.array_equal(a.force_n, b.force_n) and np.array_equal(a.position_m, b.position_m)
            and np.array_equal(a.velocity_m_s, b.velocity_m_s))


def test_the_kernel_ignores_the_sensor_only_slots():
    # what the sharing rests on: both kernels, a library mechanism switched on
    p = REFLEX.apply(defaults(), REFLEX_VALUES)
    q = _with(p, strain_gauge_time_constant=4e-4, position_sensor_delay=3e-4)
    assert not np.array_equal(p, q)
    conds = [mc.Condition(100.0, 0.0245, 0.0037), mc.Condition(40.0, 0.0335, 0.0011)]
    for kernel in ('scalar', 'simd'):
        a = simulate_batch(conds, np.array([p, p]), kernel=kernel)
        b = simulate_batch(conds, np.array([q, q]), kernel=kernel)
        for x, y in zip(a, b):
            assert np.array_equal(x.data, y.data), kernel


def test_points_differing_in_sensor_slots_share_one_run_and_predict_as_apart(data, counted):
    p = defaults()
    points = [(p, REFLEX_VALUES),
              (_with(p, strain_gauge_time_constant=2e-4), REFLEX_VALUES),
              (_with(p, position_sensor_delay=1e-4), REFLEX_VALUES),
              (_with(p, strain_gauge_gain=1.01), REFLEX_VALUES),       # the release force moves
              (p, {**REFLEX_VALUES, 'reflex_depth': 0.6})]
    predict._RECENT_RUNS.__init__()
    together = predict.predict_many(data, points, REFLEX)
    assert counted['trials'] == 3 * len(data)          # points 0-2 share one run
    apart = [predict.predict(data, pp, REFLEX, vals) for pp, vals in points]
    for row_a, row_b in zip(together, apart):
        assert all(_same(a, b) for a, b in zip(row_a, row_b))
    # the sensor slots did act, through the sensors
    assert not np.array_equal(together[0][0].force_n, together[1][0].force_n)
    assert not np.array_equal(together[0][0].position_m, together[2][0].position_m)


def test_the_last_run_is_shared_only_by_its_own_data_and_mechanisms(data, counted):
    p = defaults()
    predict._RECENT_RUNS.__init__()
    first = predict.predict(data, p, REFLEX, REFLEX_VALUES)
    n_one = counted['trials']
    assert n_one == len(data)
    # a Jacobian's sensor columns at the point just evaluated: no model run
    cols = predict.predict_many(data, [(_with(p, strain_gauge_time_constant=3e-4),
                                        REFLEX_VALUES),
                                       (_with(p, position_sensor_delay=2e-4), REFLEX_VALUES)],
                                REFLEX)
    assert counted['trials'] == n_one
    assert _same(predict.predict(data, _with(p, strain_gauge_time_constant=3e-4), REFLEX,
                                 REFLEX_VALUES)[0], cols[0][0])
    # other data (a copy of the list), another mechanism, other values: integrated anew
    before = counted['trials']
    again = predict.predict(list(data), p, REFLEX, REFLEX_VALUES)
    assert counted['trials'] == before + len(data)
    assert all(_same(a, b) for a, b in zip(first, again))
    before = counted['trials']
    predict.predict(list(data), p, LIBRARY['hyoid_mobility'], {'hyoid_follow_fraction': 0.3})
    predict.predict(list(data), p, REFLEX, {**REFLEX_VALUES, 'reflex_latency': 0.012})
    assert counted['trials'] == before + 2 * len(data)


def test_kernel_twins_needs_equal_values_and_equal_kinetic_slots():
    p = defaults()
    v = {'reflex_depth': 0.5}
    ps = [p, _with(p, position_sensor_delay=1e-4), _with(p, opener_force=5.0), p, p]
    vals = [v, v, v, {'reflex_depth': 0.4}, {'reflex_depth': np.array([0.5, 0.5])}]
    assert REGISTRY['opener_force'].value != 5.0
    assert predict.kernel_twins(ps, vals) == [0, 0, 2, 3, 4]


def test_the_compiled_lag_is_the_recursion():
    rng = np.random.default_rng(3)
    for n, tau in ((1, 1e-4), (7, 3e-5), (900, 2e-4)):
        x = rng.normal(size=n) * 50.0
        a = np.exp(-1e-4 / tau)
        ref, acc = np.empty(n), x[0]
        for i in range(n):
            acc = a * acc + (1.0 - a) * x[i]
            ref[i] = acc
        assert np.array_equal(sensors.first_order_lag(x, 1e-4, tau), ref)
    # a step settles to 1 - exp(-t/tau) at the sample times (zero-order hold, exact)
    step = np.r_[0.0, np.ones(50)]
    y = sensors.first_order_lag(step, 1e-4, 2e-4)
    assert y[0] == 0.0 and y[10] == pytest.approx(1.0 - np.exp(-10 * 1e-4 / 2e-4), rel=1e-12)
