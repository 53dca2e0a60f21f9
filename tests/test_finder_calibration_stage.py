"""
The calibration stage (``diagnosis.instrument``): the device fitted to its calibration trials
first, and what it leaves there explained by a sensor effect or left unexplained.

The sensors record the calibration trials too, so a sensor hook acts on them in synthesis and
in the finder's prediction alike.  A strain-gauge gain that creeps after the release is
absorbed by the subject's parameters (``match`` without calibration trials) but stands out in
trials with no subject: ``unexplained`` without its file, named with it, its size recovered.
"""

import dataclasses

import numpy as np
import pytest

import _cli as cli
from jaw_sim_pkg.diagnosis import explain, instrument, report
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.optimize import DEFAULT_BUDGET
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY, load_plugin
from jaw_sim_pkg.mechanisms.hooks import in_calibration

pytestmark = pytest.mark.timeout(900)

SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)
NOISE_FREE = dataclasses.replace(SMALL, subjects=1, noise=False, subject_spread=False,
                                 calibration_repeats=2)


def _drift():
    return load_plugin(cli.ROOT / 'examples' / 'strain_gauge_drift.py')


def _twin(mech, name='gauge_drift_twin', in_calibration=True):
    """The same sensor law under another name (a look-alike), or one that spares calibration."""
    return type('Twin', (type(mech),), {'name': name,
                                        'sensor_in_calibration': in_calibration})()


def _split(trials):
    cal = [t for t in trials if t.fixture is not None]
    return cal, [t for t in trials if t.fixture is None]


def _key(t):
    return (t.condition.label, t.fixture is not None, repr(t.fixture), t.subject, t.repeat)


def test_the_sensors_record_the_calibration_trials_too():
    """A sensor hook scales the calibration trials' force as the subject's; one may opt out."""
    mech = _drift()
    null, _ = synthesize('none', 2, 0.5, NOISE_FREE)
    for m, on_calibration in ((mech, True), (_twin(mech, in_calibration=False), False)):
        trials, ans = synthesize(m.name, 2, 0.5, NOISE_FREE, m)
        rate = ans['hidden_parameters']['gauge_drift_per_s']
        assert len(_split(trials)[0]) == 6 and in_calibration(m) == on_calibration
        for a, b in zip(sorted(trials, key=_key), sorted(null, key=_key)):
            assert _key(a) == _key(b) and np.array_equal(a.position_m, b.position_m)
            scaled = a.fixture is None or on_calibration
            gain = 1.0 + rate * np.clip(a.t_s, 0.0, None) if scaled else 1.0
            assert np.allclose(a.force_n, b.force_n * gain, rtol=1e-12, atol=1e-12)
            if a.fixture is not None and on_calibration:
                assert np.max(np.abs(a.force_n - b.force_n)) > 1.0      # newtons, not noise


def test_the_prediction_of_calibration_trials_applies_the_sensor_hook_as_synthesis():
    """Noise-free: the device at the truth with the effect at its hidden value is the data."""
    from jaw_sim_pkg.diagnosis.refit import residual_vector, predict_calibration
    from jaw_sim_pkg.model.parameters import defaults
    mech = _drift()
    trials, ans = synthesize(mech.name, 4, 0.8, NOISE_FREE, mech)
    cal = [cd for cd in group(trials) if cd.fixture is not None]
    at = residual_vector(cal, predict_calibration(cal, defaults(), [mech],
                                                  ans['hidden_parameters']))
    off = residual_vector(cal, predict_calibration(cal, defaults(), [mech],
                                                   {'gauge_drift_per_s': 0.0}))
    worst_at, worst_off = np.max(np.abs(at)), np.max(np.abs(off))
    assert worst_at < 0.5 and worst_off > 5.0, (worst_at, worst_off)


def test_a_set_without_a_sensor_effect_leaves_no_misfit_in_its_calibration_trials():
    trials, _ = synthesize('unloading_reflex', 3, 0.8, SMALL)
    cal = [cd for cd in group(trials) if cd.fixture is not None]
    st = instrument.stage(cal, [_drift()], DEFAULT_BUDGET, explain.MIN_DELTA_BIC,
                          explain.WINDOW_FACTOR, explain.MIN_MARGIN_BIC)
    assert st.misfit is None and not st.trials and st.chosen is None and not st.unexplained
    assert st.fit is st.device
    assert 'gauge_drift_per_s' not in st.prior() and 'device_offset_force' in st.prior()


@pytest.fixture(scope='module')
def drift_set():
    mech = _drift()
    trials, ans = synthesize(mech.name, 5, 0.8, SMALL, mech)
    return mech, group(trials), ans['hidden_parameters']['gauge_drift_per_s']


def test_two_sensor_effects_alike_leave_the_calibration_misfit_unexplained(drift_set):
    mech, data, _ = drift_set
    cal = [cd for cd in data if cd.fixture is not None]
    st = instrument.stage(cal, [mech, _twin(mech)], DEFAULT_BUDGET, explain.MIN_DELTA_BIC,
                          explain.WINDOW_FACTOR, explain.MIN_MARGIN_BIC)
    assert st.misfit is not None
    assert [t.accepted for t in st.trials] == [True, True]
    assert st.chosen is None and st.unexplained and st.fit is st.device
    alone = instrument.stage(cal, [mech], DEFAULT_BUDGET, explain.MIN_DELTA_BIC,
                             explain.WINDOW_FACTOR, explain.MIN_MARGIN_BIC)
    assert alone.chosen is not None and alone.chosen.delta_bic >= explain.MIN_DELTA_BIC
    assert alone.chosen.leaves is None and 'gauge_drift_per_s' in alone.prior()


def test_a_gauge_drift_is_unexplained_without_its_file_and_named_with_it(drift_set):
    """
    The calibration trials are what reveal it: without them the subject absorbs it (match).

    Blind (the library only): the misfit is located in the calibration trials and nothing is
    named.  With the file: named first (round 0), in every model, its size within 2 sd.
    """
    mech, data, truth = drift_set
    subject = [cd for cd in data if cd.fixture is None]
    assert explain.diagnose(subject).verdict == 'match'
    blind = explain.diagnose(data)
    assert blind.verdict == 'unexplained' and not blind.accepted
    assert blind.detected_by == explain.CALIBRATION_TRIALS
    assert all(c.startswith('calibration ') for c in blind.location.conditions)
    rep = report.as_dict(blind)
    assert rep['calibration_trials']['misfit'] is not None
    assert rep['calibration_trials']['chosen'] is None
    assert 'calibration trials' in report.markdown(rep)
    found = explain.diagnose(data, list(LIBRARY.values()) + [mech])
    assert found.verdict == 'missing_physics', found.verdict
    first = found.accepted[0]
    assert first.mechanism is mech and first.round == 0
    assert mech in found.final.mechanisms and mech in found.baseline.mechanisms
    size, sd = (found.final.values['gauge_drift_per_s'],
                found.final.uncertainty['gauge_drift_per_s'])
    assert 0.0 < sd < 0.25 * truth and abs(size - truth) < 2.0 * sd, (size, sd, truth)
    rep = report.as_dict(found)
    assert rep['calibration_trials']['chosen'] == mech.name
    assert rep['fit']['trials'] == 'calibration'
    assert rep['fit']['window_rms_after'] < explain.WINDOW_FACTOR * rep['fit'][
        'window_noise_floor'] < rep['fit']['window_rms_before']


def test_a_stochastic_sensor_hook_is_predicted_on_calibration_trials_as_its_mean():
    """A hook that needs its generator: the mean of DRAWS seeded calls, never rng None."""
    from jaw_sim_pkg.diagnosis.refit import predict_calibration
    from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter
    from jaw_sim_pkg.mechanisms.hooks import DRAWS, DRAWS_SEED, apply_sensors
    from jaw_sim_pkg.model.parameters import defaults

    class Hum(Mechanism):
        name = 'gauge_hum_test'
        kind = 'model-form'
        summary = 'A mains hum of random phase on the strain gauge.'
        parameters = (MechanismParameter('hum_n', 'N', 0.0, 5.0, (0.5, 2.0)),)

        def sensor(self, values, condition, t_s, force_n, position_m, trial=None, rng=None):
            phase = rng.uniform(0.0, 2.0 * np.pi)      # fails if called with rng None
            return {'force_n': force_n + values['hum_n'] * np.sin(2 * np.pi * 50 * t_s + phase)}

    hum = Hum()
    trials, _ = synthesize('none', 4, 0.5, NOISE_FREE)
    cal = [cd for cd in group(trials) if cd.fixture is not None]
    plain = predict_calibration(cal, defaults())
    got = predict_calibration(cal, defaults(), [hum], {'hum_n': 2.0})
    for cd, p, g in zip(cal, plain, got):
        t = cd.t_s
        draws = [apply_sensors([hum], {'hum_n': 2.0}, cd.condition, t, p.force_n, p.position_m,
                               trial=i, seed=DRAWS_SEED)[0] for i in range(DRAWS)]
        # the hook acts on the model's own grid before the interpolation: compare in the mean
        assert np.max(np.abs(g.force_n - np.mean(draws, axis=0))) < 0.05
        assert np.max(np.abs(g.force_n - p.force_n)) > 0.05       # it did act
        assert np.allclose(g.position_m, p.position_m, rtol=0.0, atol=1e-15)
