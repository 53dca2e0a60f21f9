"""
The mismatch finder on concealed-effect sets: identify, stay quiet on null sets, say
'unexplained' for physics it does not know; and its command-line contract."""

import json
import pathlib
import subprocess

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY, load_plugin

# each diagnosis refits nine models: minutes, not the suite's default 120 s per test
pytestmark = pytest.mark.timeout(900)

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLUGIN = ROOT / 'examples' / 'tongue_pressure.py'
UNKNOWN = ROOT / 'tests' / 'plugins' / 'contact_pulse.py'
# small but discriminating: two forces x two openings, long travel; 2 subjects x 2 repeats
PROTOCOL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                    travels_m=(0.0037,), subjects=2, repeats=2)
MAGNITUDE = 0.8      # upper half of the physiological range (the target band)


def _diagnose(mechanism, seed=11, plugin=None, extra=()):
    trials, answer = synthesize(mechanism, seed, MAGNITUDE, PROTOCOL, plugin)
    return explain.diagnose(group(trials), list(LIBRARY.values()) + list(extra)), answer


PHYSIOLOGY = [n for n, m in LIBRARY.items() if m.kind == 'physiology']
# Identified on this small protocol at magnitude 0.8.  The others (force history,
# short-range stiffness, activation dynamics, sarcomere spread) are, at this size and with
# 2 subjects x 2 repeats in 4 conditions, absorbed by the paper's seven tuned parameters once
# the baseline refit converges: the first finder named force history here only because its
# baseline stopped after about seven trust-region iterations (at a budget of 400 evaluations
# instead of 60 it answers `match` too, delta BIC -1).  For those the contract is weaker and
# still strict: never a confident wrong name (tests below).
IDENTIFIED = ['hyoid_mobility', 'unloading_reflex', 'viscoelastic_suspension']
ABSORBED = [n for n in PHYSIOLOGY if n not in IDENTIFIED]


@pytest.mark.parametrize('name', ABSORBED)
def test_an_effect_the_baseline_absorbs_gets_no_wrong_name(name):
    d, answer = _diagnose(name)
    named = [c.mechanism.name for c in d.accepted]
    assert set(named) <= {name}, (name, named)


@pytest.mark.parametrize('name', IDENTIFIED)
def test_each_library_mechanism_is_identified_when_concealed(name):
    d, answer = _diagnose(name)
    assert d.verdict == 'missing_physics', (d.verdict, d.location)
    assert d.chosen.mechanism.name == name
    # the chosen refit removes the located misfit: window residual within 1.5 x noise floor
    assert d.chosen.window_rms <= 1.5 * d.chosen.window_floor
    assert d.chosen.delta_bic >= explain.MIN_DELTA_BIC
    assert d.chosen.cv_gain > explain.MIN_CV_GAIN      # it predicts held-out conditions


def test_hidden_sensor_dynamics_are_calibrated_not_named():
    """A calibration-kind effect is a nuisance parameter of the baseline, recovered there."""
    d, answer = _diagnose('sensor_dynamics')
    assert d.verdict == 'match', (d.verdict, [c.mechanism.name for c in d.accepted])
    hidden = answer['hidden_parameters']['strain_gauge_time_constant']
    fitted = d.baseline.value_of('strain_gauge_time_constant')
    assert fitted == pytest.approx(hidden, rel=0.2)


def test_two_candidates_explaining_a_misfit_equally_well_name_neither():
    """The margin rule: a best candidate within MIN_MARGIN_BIC of a rival is not named."""
    def cand(name, d_bic, accepted=True):
        return explain.Candidate(LIBRARY[name], None, 1.0, 1.0, d_bic, accepted)
    clear = [cand('force_history', 60.0), cand('sarcomere_spread', 60.0 - 10.5)]
    close = [cand('force_history', 60.0), cand('sarcomere_spread', 55.0, accepted=False)]
    assert explain.choose(clear).mechanism.name == 'force_history'
    assert explain.choose(close) is None
    assert explain.choose([cand('force_history', 60.0, accepted=False)]) is None


def test_a_rival_stretched_to_its_bound_lets_the_best_join_provisionally():
    """A stretched rival is never named and mimics what else is missing: the search goes on."""
    def cand(name, d_bic, accepted=True, at_bound=()):
        return explain.Candidate(LIBRARY[name], None, 1.0, 1.0, d_bic, accepted,
                                 at_bound=list(at_bound))
    best = cand('unloading_reflex', 171.8)
    stretched = cand('activation_dynamics', 237.6, accepted=False,
                     at_bound=['deactivation_depth'])
    assert explain.choose([best, stretched]) is best and best.provisional
    # beside a rival that is not stretched, the margin rule still holds
    best = cand('unloading_reflex', 171.8)
    plain = cand('hyoid_mobility', 165.0, accepted=False)
    assert explain.choose([best, stretched, plain]) is None and not best.provisional


def test_null_set_gives_match():
    d, _ = _diagnose('none', seed=5)
    assert d.verdict == 'match'
    assert d.location is None and d.chosen is None


def test_unknown_plugin_physics_is_unexplained_in_the_right_window():
    plugin = load_plugin(UNKNOWN)
    d, answer = _diagnose('contact_pulse', plugin=plugin)
    assert answer['mechanism'] == 'contact_pulse'
    assert d.verdict == 'unexplained', [(c.mechanism.name, c.delta_bic) for c in d.candidates]
    assert d.chosen is None
    # the pulse is centred 7 ms after the release (SD 0.8 ms): the window must cover it
    assert d.location.t_start_s <= 0.0075 and d.location.t_end_s >= 0.0065
    assert d.location.t_start_s >= 0.002
    assert 'R^2' in d.description


def test_plugin_given_to_diagnose_is_identified():
    plugin = load_plugin(PLUGIN)
    d, answer = _diagnose('tongue_pressure', plugin=plugin, extra=(plugin,))
    assert d.verdict == 'missing_physics' and d.chosen.mechanism.name == 'tongue_pressure'
    hidden = answer['hidden_parameters']['tongue_force_n']
    assert d.chosen.fit.values['tongue_force_n'] == pytest.approx(hidden, rel=0.25)


def _run(*args, timeout=600):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def test_synth_writes_blind_bags_and_the_key_beside_the_folder(tmp_path):
    sets = {}
    for mech in ('hyoid_mobility', 'none'):
        out = tmp_path / f'set_{mech}'
        r = _run('synth', '--mechanism', mech, '--seed', '3', '--out', str(out),
                 '--subjects', '1', '--repeats', '2', '--magnitude', '0.7')
        assert r.returncode == 0, r.stderr
        key = tmp_path / f'set_{mech}.answer.json'
        assert json.loads(key.read_text())['mechanism'] == (None if mech == 'none' else mech)
        assert not list(out.glob('*.json'))
        sets[mech] = sorted(p.name for p in out.iterdir())
        for p in out.iterdir():
            blob = p.read_bytes()
            for word in (b'hyoid', b'mechanism', b'answer'):
                assert word not in blob
    assert sets['hyoid_mobility'] == sets['none']       # same names, same number of files


def test_diagnose_lists_the_library_name_first():
    r = _run('diagnose', '--list-mechanisms', '--mechanism-file', str(PLUGIN))
    assert r.returncode == 0
    names = [line.split('\t')[0] for line in r.stdout.strip().splitlines()]
    assert names == list(LIBRARY) + ['tongue_pressure']


@pytest.mark.parametrize('content, expect', [(b'', 'empty file'),
                                             (b'not a bag at all', 'not an MCAP file')])
def test_corrupt_input_gives_one_clear_error(tmp_path, content, expect):
    bad = tmp_path / 'bags'
    bad.mkdir()
    (bad / 'trial_0001.mcap').write_bytes(content)
    r = _run('diagnose', str(bad), '--json', str(tmp_path / 'r.json'))
    assert r.returncode == 2
    assert expect in r.stderr and 'trial_0001.mcap' in r.stderr
    assert 'Traceback' not in r.stderr


def test_missing_folder_and_bad_plugin_give_one_clear_error(tmp_path):
    r = _run('diagnose', str(tmp_path / 'nowhere'))
    assert r.returncode == 2 and 'no such bag or folder' in r.stderr
    bad = tmp_path / 'bad_plugin.py'
    bad.write_text('raise RuntimeError("boom")\n')
    r = _run('diagnose', '--list-mechanisms', '--mechanism-file', str(bad))
    assert r.returncode == 2 and 'failed to import' in r.stderr and 'Traceback' not in r.stderr
    r = _run('synth', '--mechanism', 'no_such', '--seed', '1', '--out', str(tmp_path / 'x'))
    assert r.returncode == 2 and "mechanism 'no_such' is unknown" in r.stderr


def test_report_json_has_the_contract_keys(tmp_path):
    out = tmp_path / 'set'
    r = _run('synth', '--mechanism', 'viscoelastic_suspension', '--seed', '2', '--out', str(out),
             '--subjects', '2', '--repeats', '2', '--magnitude', '0.8', '--grid', 'small')
    assert r.returncode == 0, r.stderr
    rep_path = tmp_path / 'report.json'
    r = _run('diagnose', str(out), '--json', str(rep_path), '--out-dir', str(tmp_path / 'rep'),
             '--no-progress')
    assert r.returncode == 0, r.stderr
    rep = json.loads(rep_path.read_text())
    assert rep['verdict'] == 'missing_physics' and rep['mechanism'] == 'viscoelastic_suspension'
    assert rep['fit']['window_rms_after'] < rep['fit']['window_rms_before']
    assert set(rep) >= {'verdict', 'mechanism', 'explanation', 'located', 'fit', 'parameters'}
    assert set(rep['fit']) >= {'rms_before', 'rms_after', 'noise_floor'}
    assert set(rep) >= {'mechanisms', 'discrepancy', 'calibration', 'look_alikes', 'rounds'}
    assert rep['mechanisms'][0]['name'] == rep['mechanism']
    assert rep['mechanisms'][0]['kind'] == 'model-form'
    assert set(rep['mechanisms'][0]) >= {'name', 'kind', 'located', 'values', 'delta_bic',
                                         'cv_gain'}
    assert set(rep['discrepancy']) == {'force', 'position'}
    assert all(v['source'].startswith(('fitted', 'recordings', 'calibration trials')) for v in
               rep['calibration'].values())
    if rep['verdict'] != 'match':
        assert set(rep['located']) >= {'signal', 't_start_ms', 't_end_ms', 'conditions'}
    for png in ('overlay.png', 'residual_map.png'):
        assert (tmp_path / 'rep' / png).read_bytes()[:4] == b'\x89PNG'
    assert np.isfinite(rep['fit']['rms_before'])
