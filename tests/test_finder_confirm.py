"""
A provisional acceptance is confirmed only by a final model that leaves nothing located.

``explain.confirmed``: the provisional candidate's own window must come to the noise, and
``locate`` must find no misfit anywhere else in the final model.  End to end: a hidden opener
stretch reflex (a plug-in, not in the library) was named a short-range stiffness by its own
window while the final model left chi2 / N = 30 (``bench/finder_power.py`` family f, set
6006); it must not be named.
"""

import dataclasses
import pathlib
import types

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain, locate
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.predict import predict
from jaw_sim_pkg.diagnosis.refit import noise_scale
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY, load_plugin
from jaw_sim_pkg.model.parameters import defaults

pytestmark = pytest.mark.timeout(900)

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)


def _candidate(loc):
    return explain.Candidate(LIBRARY['short_range_stiffness'], None, np.nan, np.nan, 20.0, True,
                             loc, provisional=True)


def test_a_located_misfit_elsewhere_leaves_a_provisional_candidate_unconfirmed():
    """Its window at the noise confirms it only if nothing else stands out."""
    # noise-free, all subjects the registry's: the registry's model is the data (its noise
    # floors are refit.SE_FLOOR's)
    proto = dataclasses.replace(SMALL, noise=False, subject_spread=False, calibration_repeats=0)
    data = group(synthesize('none', 3, 0.5, proto)[0])
    exact = predict(data, defaults())
    assert locate.locate(data, exact) is None
    window = locate.Location('force_n', 0.010, 0.015, [cd.condition.label for cd in data], '',
                             0.0)
    c = _candidate(window)
    assert explain.confirmed(data, types.SimpleNamespace(prediction=exact), c)
    # the position 20 noise floors off in 2-6 ms: the candidate's window is untouched
    bumped = []
    for cd, pr in zip(data, exact):
        m = (cd.t_s >= 0.002) & (cd.t_s <= 0.006)
        x = pr.position_m + np.where(m, 20.0 * noise_scale(cd, 'position_m'), 0.0)
        bumped.append(dataclasses.replace(pr, position_m=x))
    assert locate.locate(data, bumped) is not None
    w, fl = locate.window_rms(data, bumped, window)
    assert w <= explain.WINDOW_FACTOR * fl
    assert not explain.confirmed(data, types.SimpleNamespace(prediction=bumped), c)


def test_a_stretch_reflex_outside_the_library_is_not_named_a_short_range_stiffness():
    """bench/finder_power.py family f, set 6006: the library alone, no confident name."""
    plugin = load_plugin(ROOT / 'examples' / 'opener_stretch_reflex.py')
    trials, _ = synthesize([plugin.name], 6006, [0.6417214947765919], SMALL, plugin)
    d = explain.diagnose(group(trials))
    named = [c.mechanism.name for c in d.accepted]
    assert d.verdict == 'unexplained', (d.verdict, named)
    assert 'short_range_stiffness' in d.look_alikes


def test_an_accepted_mechanism_is_not_named_while_the_final_model_leaves_a_located_misfit():
    """
    A hidden reflex, and a bump in one condition's position that no candidate can make.

    The reflex alone is named (its set as synthesized); with the bump, at 2-4 ms in one
    condition, far from the reflex's window, the final model leaves it located: nothing is
    named, the reflex is listed as a look-alike (``explain.polished_final``).
    """
    from jaw_sim_pkg.diagnosis.synth import POSITION_NOISE_M
    trials, _ = synthesize(['unloading_reflex'], 3, [0.8], SMALL)
    clean = explain.diagnose(group(trials))
    assert clean.verdict == 'missing_physics' and clean.remaining is None
    assert [c.mechanism.name for c in clean.accepted] == ['unloading_reflex']
    target = sorted({t.condition.label for t in trials if t.fixture is None})[0]
    bumped = []
    for t in trials:
        if t.fixture is None and t.condition.label == target:
            m = (t.t_s >= 0.002) & (t.t_s <= 0.004)
            t = dataclasses.replace(t, position_m=t.position_m + np.where(
                m, 4.0 * POSITION_NOISE_M, 0.0))
        bumped.append(t)
    d = explain.diagnose(group(bumped))
    assert d.verdict == 'unexplained' and not d.accepted, (d.verdict, d.accepted)
    assert 'unloading_reflex' in d.look_alikes and d.partial == ['unloading_reflex']
    assert d.location is not None and target in d.location.conditions
    from jaw_sim_pkg.diagnosis import report
    rep = report.as_dict(d)
    assert rep['partial'] == ['unloading_reflex'] and 'is partial' in rep['explanation']
