"""
The mismatch finder on recordings it did not make (issue 11), each family in a small form.

Recordings from the rig's lockstep (`experiment`) and from a variant truth model, sets with a
subject still ramping at the release, several effects at once, an effect local to a few
conditions, physics outside the library: what the finder must say, and that on noise-free
data the truth is its optimum.
"""

import dataclasses
import json
import pathlib
import subprocess

import numpy as np
import pytest

from jaw_sim_pkg.analysis.bags import read_trials
from jaw_sim_pkg.diagnosis import explain, refit
from jaw_sim_pkg.diagnosis import variants as V
from jaw_sim_pkg.diagnosis.dataset import calibration_from_metadata, group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY, load_plugin
from jaw_sim_pkg.model import tendinous_sheet
from jaw_sim_pkg.model.parameters import defaults

pytestmark = pytest.mark.timeout(1500)

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)
PHYSIOLOGY = {m.name for m in LIBRARY.values() if m.kind == 'physiology'}


def _diagnose(mechanism, seed, magnitude=0.8, protocol=SMALL, plugin=None, variants=None):
    trials, answer = synthesize(mechanism, seed, magnitude, protocol, plugin, variants)
    return explain.diagnose(group(trials)), answer


def test_truth_is_the_optimum_on_noise_free_data():
    """No bias between synth and the finder's prediction: step, filters, initial state."""
    proto = dataclasses.replace(SMALL, subjects=1, noise=False, subject_spread=False,
                                calibration_repeats=0)
    mech = LIBRARY['unloading_reflex']
    trials, answer = synthesize(mech.name, 3, 0.6, proto)
    data = group(trials)
    hidden = answer['hidden_parameters']
    prob = refit.Problem(data, [mech], defaults())
    r = prob.residuals(prob.start_unit(hidden))[:prob.n_data]
    # everywhere within half a noise floor (the floors: 0.05 N, 0.5 um)
    assert np.max(np.abs(r)) < 0.5, np.max(np.abs(r))
    # a refit started at the truth stays there
    f = refit.fit(data, mech, start=defaults(), values=hidden, budget=4)
    assert f.values['reflex_depth'] == pytest.approx(hidden['reflex_depth'], rel=0.01)
    assert f.values['reflex_latency'] == pytest.approx(hidden['reflex_latency'], rel=0.01)


def test_a_subject_still_ramping_at_the_release_is_a_match():
    """The held state comes from the data: the rig's auto-trigger releases during the ramp."""
    d, _ = _diagnose('none', 21, protocol=dataclasses.replace(SMALL, ramp_n_s=500.0))
    assert d.verdict == 'match', (d.verdict, d.location)
    assert all(cd.hold_line[1] == pytest.approx(500.0, rel=0.1) for cd in d.data)


def test_experiment_set_with_nothing_hidden_is_a_match(tmp_path):
    out = tmp_path / 'exp'
    r = subprocess.run(['experiment', '--out', str(out), '--fstart', '40', '100',
                        '--mouth-opening', '24.5', '33.5', '--travel', '3.7', '--subjects', '2',
                        '--repeats', '2', '--seed', '4', '--quiet'],
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    data = group(read_trials(out))
    # the rig's recorder declares its sensors: they are calibration, not fitted
    assert data[0].calibration['strain_gauge_time_constant'] == pytest.approx(
        1.0 / (2.0 * np.pi * 2000.0))
    d = explain.diagnose(data)
    assert d.verdict == 'match', (d.verdict, d.location and d.location.as_dict(),
                                  [(c.mechanism.name, c.delta_bic) for c in d.candidates])


def test_calibration_from_metadata_reads_the_rigs_declared_sensors():
    cfg = {'noise': True, 'gauge_bandwidth': 1000.0, 'gauge_gain': 1.02, 'gauge_offset': -0.5}
    cal = calibration_from_metadata({'jaw_rig': {'config_json': json.dumps(cfg)}})
    assert cal['strain_gauge_time_constant'] == pytest.approx(1.0 / (2000.0 * np.pi))
    assert cal['strain_gauge_gain'] == 1.02 and cal['strain_gauge_offset'] == -0.5
    exact = calibration_from_metadata({'jaw_rig': {'config_json': '{"noise": false}'}})
    assert exact['strain_gauge_time_constant'] == 0.0
    assert calibration_from_metadata({'jaw_rig': {'config_json': 'not json'}}) == {}
    assert calibration_from_metadata({}) == {}


def test_a_variant_truth_model_plus_a_reflex_names_the_reflex():
    """Other device constants (a calibration difference) under a hidden unloading reflex."""
    d, answer = _diagnose('unloading_reflex', 11, variants={'device_constants': 1.6})
    names = [c.mechanism.name for c in d.accepted]
    assert d.verdict == 'missing_physics' and names[0] == 'unloading_reflex', (
        d.verdict, names, [(c.mechanism.name, c.delta_bic) for c in d.candidates])
    assert not (set(names) - {'unloading_reflex'}) & PHYSIOLOGY
    # the reflex leaves nothing located, so the later rounds refit only candidates that
    # screened positive (``explain.top_k_round``), not the best four whatever their gain
    assert d.remaining is None and len(d.rounds) >= 2
    assert all(c.refitted == (c.screened_delta_bic > explain.MIN_SCREENED_GAIN)
               for r in d.rounds[1:] for c in r), [
        [(c.mechanism.name, c.screened_delta_bic, c.refitted) for c in r] for r in d.rounds]
    cal = {f.name: d.final.value_of(f.name) for f in d.final.free if f.role == 'calibration'}
    truth = V.apply(defaults(), {'device_constants': 1.6})
    from jaw_sim_pkg.model.parameters import INDEX
    assert cal['device_offset_force'] == pytest.approx(truth[INDEX['device_offset_force']],
                                                       rel=0.1)


def test_an_independent_implementation_plus_a_reflex_names_the_reflex():
    """
    Five variants at once (issue 11's independent implementation) under a hidden reflex.

    In the reflex's round an activation dynamics stretched to its deactivation bound gained
    more (237.6 against 171.8); such a rival no longer stops the search (``explain.choose``),
    and the final model, with the reflex and the damped suspension, confirms both.
    """
    variants = {v: V.VARIANTS[v].default for v in V.INDEPENDENT_IMPLEMENTATION}
    d, _ = _diagnose('unloading_reflex', 8101, variants=variants)
    names = [c.mechanism.name for c in d.accepted]
    assert d.verdict == 'missing_physics' and 'unloading_reflex' in names, (
        d.verdict, names, d.look_alikes)
    assert not (set(names) - {'unloading_reflex'}) & PHYSIOLOGY
    assert d.remaining is None


@pytest.mark.parametrize('variant', ['tendon_law', 'masses'])
def test_variant_truth_models_get_no_physiological_name(variant):
    d, _ = _diagnose('none', 3, variants={variant: V.VARIANTS[variant].default})
    named = {c.mechanism.name for c in d.accepted}
    assert not named & PHYSIOLOGY, (variant, named)


def test_an_effect_local_to_some_conditions_is_located_there_and_after_it_acts():
    """An out-of-library opener reflex acting late and only at the wide opening."""
    plugin = load_plugin(ROOT / 'examples' / 'opener_late_reflex.py')
    d, answer = _diagnose(plugin.name, 5, plugin=plugin)
    latency = answer['hidden_parameters']['opener_reflex_latency_s']
    assert d.verdict != 'match'
    loc = d.location
    # located where it acts: after its latency, in its one condition of the four, worst first
    assert loc.t_end_s >= latency, loc.as_dict()
    assert loc.conditions[0] == 'F100_MO33.5_TD3.7', loc.as_dict()
    assert not {c.mechanism.name for c in d.accepted} & PHYSIOLOGY, d.verdict


def test_physics_outside_the_library_gets_no_confident_physiological_name():
    plugin = load_plugin(ROOT / 'examples' / 'closer_drive_drift.py')
    d, _ = _diagnose(plugin.name, 6, plugin=plugin)
    assert d.verdict != 'match'
    named = [c.mechanism.name for c in d.accepted]
    # the drift lowers the closers' force as a deactivation does: either unexplained or a
    # mechanism whose physics is that (activation dynamics), never another physiology
    assert set(named) <= {'activation_dynamics'}, named


def test_two_effects_at_once_are_both_named():
    d, answer = _diagnose('unloading_reflex,hyoid_mobility', 7, magnitude=0.8)
    names = [c.mechanism.name for c in d.accepted]
    assert set(names) == {'unloading_reflex', 'hyoid_mobility'}, (
        names, d.look_alikes, [[(c.mechanism.name, round(c.delta_bic, 1)) for c in r[:4]]
                               for r in d.rounds])


def test_tendon_toe_law_inverts_and_reaches_fmax_at_its_strain():
    rest, eps, shape, fmax = 0.1, 0.05, 5.0, 600.0
    for lam in (0.0, 0.3, 1.0):
        assert tendinous_sheet.elastic_force(rest * (1 + eps), rest, eps, shape, fmax,
                                             lam) == pytest.approx(fmax)
        for f in (0.5, 30.0, 300.0, 900.0):
            length = tendinous_sheet.length_at_force(f, rest, eps, shape, fmax, lam)
            assert tendinous_sheet.elastic_force(length, rest, eps, shape, fmax,
                                                 lam) == pytest.approx(f, rel=1e-10)
    # half linear: at half the strain, half-way between the linear and exponential laws
    x = 0.5
    expo = (np.exp(shape * x) - 1) / (np.exp(shape) - 1)
    assert tendinous_sheet.elastic_force(rest * (1 + x * eps), rest, eps, shape, fmax,
                                         0.5) == pytest.approx(fmax * 0.5 * (expo + x))


def test_synth_cli_hides_several_effects_and_a_variant_and_lists_them(tmp_path):
    out = tmp_path / 'set'
    r = subprocess.run(['synth', '--mechanism', 'unloading_reflex,hyoid_mobility', '--seed', '2',
                        '--out', str(out), '--magnitude', '0.7,0.4', '--variant', 'masses=0.05',
                        '--set', 'reflex_latency=0.015', '--subjects', '1', '--repeats', '2',
                        '--grid', 'small'], capture_output=True, text=True, timeout=600,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    key = json.loads((tmp_path / 'set.answer.json').read_text())
    assert [m['name'] for m in key['mechanisms']] == ['unloading_reflex', 'hyoid_mobility']
    assert [m['magnitude'] for m in key['mechanisms']] == [0.7, 0.4]
    assert key['hidden_parameters']['reflex_latency'] == 0.015
    assert key['variants'] == {'masses': 0.05}
    for bad, expect in ((['--variant', 'nope'], "variant 'nope' is unknown"),
                        (['--variant', 'masses=0.9'], 'outside its range'),
                        (['--set', 'nope=1'], 'not a parameter of the hidden mechanisms'),
                        (['--magnitude', '0.1,0.2,0.3'], '3 magnitudes for 2 mechanisms')):
        r = subprocess.run(['synth', '--mechanism', 'unloading_reflex,hyoid_mobility', '--seed',
                            '2', '--out', str(tmp_path / 'x'), *bad], capture_output=True,
                           text=True, timeout=120, cwd=ROOT)
        assert r.returncode == 2 and expect in r.stderr and 'Traceback' not in r.stderr, bad
