"""
The conditions' cocontraction offsets (diagnosis/refit.py, ``condition_free``).

A subject's cocontraction (Fopeners) varies from trial to trial; a condition's mean over a few
repeats has its own.  One fitted Fopeners cannot follow that, and a mechanism's size bends to
mimic it.  With an offset per condition the truth is again (nearly) the optimum.  The finder
frees them in the final refit of a diagnosis (``explain.with_cocontraction``).
"""

from __future__ import annotations

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import refit
from jaw_sim_pkg.diagnosis import synth as synth_mod
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.predict import cocontraction_name
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize, vary_subject
from jaw_sim_pkg.mechanisms import LIBRARY
from jaw_sim_pkg.model.parameters import INDEX, REGISTRY, defaults

SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=1, repeats=2, noise=False,
                 calibration_repeats=0)
SEED = 1002
STIFFNESS = 'short_range_stiffness'


def _subject_vector(seed, protocol):
    """The one subject's registry vector: ``synthesize``'s first draws from its seed."""
    return vary_subject(defaults(), np.random.default_rng(seed))


@pytest.fixture(scope='module')
def stiffness_set():
    trials, answer = synthesize(STIFFNESS, SEED, 0.78, SMALL)
    return group(trials), answer['hidden_parameters']


def _refit_from_truth(data, hidden, offsets):
    free = refit.baseline_free(data) + (refit.condition_free(data) if offsets else ())
    return refit.fit(data, LIBRARY[STIFFNESS], start=_subject_vector(SEED, SMALL),
                     values=hidden, budget=40, free=free)


def test_with_offsets_the_truth_stays_the_optimum(stiffness_set):
    data, hidden = stiffness_set
    assert synth_mod.OPENER_FORCE_TRIAL_SD_N > 0     # the recordings' cocontraction varies
    f = _refit_from_truth(data, hidden, offsets=True)
    k = hidden[STIFFNESS]
    assert f.values[STIFFNESS] == pytest.approx(k, rel=0.02), (f.values[STIFFNESS], k)
    offsets = [f.values[cocontraction_name(cd)] for cd in data]
    # the offsets are the conditions' own cocontraction, a tenth of a newton or so
    assert max(abs(o) for o in offsets) < 0.5, offsets


def test_without_offsets_the_stiffness_bends(stiffness_set):
    data, hidden = stiffness_set
    f = _refit_from_truth(data, hidden, offsets=False)
    assert not any(n.startswith('cocontraction_offset') for n in f.values)
    assert abs(f.values[STIFFNESS] / hidden[STIFFNESS] - 1.0) > 0.03, f.values[STIFFNESS]


def test_offset_columns_are_the_single_column_differences(stiffness_set):
    """All offsets are stepped in one evaluation; each acts on its own condition only."""
    data, _ = stiffness_set
    prob = refit.Problem(data, None, free=refit.baseline_free(data) + refit.condition_free(data))
    u = prob.start_unit()
    jac = prob.fd_jacobian(u, np.arange(u.size))
    r0 = prob.residuals(u)
    offsets = [i for i, f in enumerate(prob.free) if f.role == 'condition']
    assert len(offsets) == len(data)
    for i in offsets:
        v = u.copy()
        v[i] += refit.DIFF_STEP
        col = (prob.residuals(v) - r0) / (v[i] - u[i])
        assert np.abs(col).max() > 0
        np.testing.assert_allclose(jac[:, i], col, rtol=0, atol=1e-9 * np.abs(col).max())


def test_a_condition_offset_moves_only_its_condition(stiffness_set):
    data, _ = stiffness_set
    p = defaults()
    base = refit.predict(data, p, None, {}, signals=refit.FIT_SIGNALS)
    moved = refit.predict(data, p, None, {cocontraction_name(data[0]): 0.3},
                          signals=refit.FIT_SIGNALS)
    assert np.abs(moved[0].force_n - base[0].force_n).max() > 0.01
    for a, b in zip(base[1:], moved[1:]):
        np.testing.assert_array_equal(a.force_n, b.force_n)
    # the same as the condition's trials at that Fopeners
    p2 = p.copy()
    p2[INDEX['opener_force']] += 0.3
    direct = refit.predict(data[:1], p2, None, {}, signals=refit.FIT_SIGNALS)
    np.testing.assert_allclose(direct[0].force_n, moved[0].force_n, rtol=0, atol=1e-9)


def test_only_an_offset_condition_s_fopeners_is_kept_in_the_registry_range(stiffness_set):
    # a mechanism may set Fopeners outside the registry's range (0.5-20 N); without an offset
    # the prediction uses it as set, with one the sum is clipped to the range
    data, _ = stiffness_set
    low = REGISTRY['opener_force'].lower
    p = defaults()
    p[INDEX['opener_force']] = 0.5 * low
    pr = refit.predict(data[:2], p, None, {cocontraction_name(data[0]): -0.1},
                       signals=refit.FIT_SIGNALS)
    at_low = p.copy()
    at_low[INDEX['opener_force']] = low
    clipped = refit.predict(data[:1], at_low, None, {}, signals=refit.FIT_SIGNALS)[0]
    np.testing.assert_array_equal(pr[0].force_n, clipped.force_n)
    low_1 = refit.predict(data[1:2], at_low, None, {}, signals=refit.FIT_SIGNALS)[0]
    r_set, r_low = pr[1].trial.recruitment[1], low_1.trial.recruitment[1]
    assert r_set == pytest.approx(0.5 * r_low, rel=1e-9), (r_set, r_low)
