"""
The finder's report as a scientist reads it: units, noise-floor ratios, the verdict's meaning,
keys a later finder adds, and figures that show what the finder decided on.

The markdown tests render hand-made report dicts (no fit).  The figure tests run the finder
once on a small concealed set (4 conditions x 2 subjects x 2 repeats, two candidates).
"""

import copy
import pathlib

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis import explain, figures, predict, report
from jaw_sim_pkg.diagnosis import locate as loc_mod
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY

pytestmark = pytest.mark.timeout(600)

REP = {
    'verdict': 'missing_physics', 'mechanism': 'unloading_reflex', 'explanation': 'E.',
    'located': {'signal': 'force', 't_start_ms': 9.25, 't_end_ms': 13.0,
                'conditions': ['F100_MO33.5_TD3.7'], 'signature': 'force stays higher'},
    'detected_by': 'locator',
    'fit': {'signal': 'force', 'rms_before': 1.3, 'rms_after': 0.8, 'noise_floor': 1.07,
            'window_rms_before': 0.757, 'window_rms_after': 0.141, 'window_noise_floor': 0.319},
    'parameters': {'reflex_latency': {'value': 0.0112, 'sd': 6e-5}},
    'baseline_parameters': {'opener_force': {'value': 5.1, 'sd': 0.06}},
    'candidates': [
        {'mechanism': 'unloading_reflex', 'accepted': True, 'delta_bic': 471.3,
         'window_rms_after': 0.141, 'window_noise_floor': 0.319, 'values': {}},
        {'mechanism': 'sensor_dynamics', 'accepted': False, 'delta_bic': 2.1,
         'window_rms_after': 0.709, 'window_noise_floor': 0.319, 'values': {}},
        {'mechanism': 'viscoelastic_suspension', 'accepted': False, 'delta_bic': -514.5,
         'window_rms_after': 2.115, 'window_noise_floor': 0.319, 'values': {}}],
    'conditions': ['F100_MO33.5_TD3.7'] * 12, 'trials': 108,
}


def _table(md: str, header_start: str) -> list:
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i:]:
        if not line.startswith('|'):
            break
        rows.append([c.strip() for c in line.strip('|').split('|')])
    return rows


def test_fit_table_has_units_and_ratios_to_the_noise_floor():
    md = report.markdown(REP)
    head, _, overall, window = _table(md, '| force residual')
    assert all('[N]' in h for h in head[1:4])
    assert float(window[4]) == pytest.approx(0.757 / 0.319, abs=0.01)
    assert float(window[5]) == pytest.approx(0.141 / 0.319, abs=0.01)
    assert '9.25-13.0 ms' in window[0]
    # position is shown in mm: the JSON stays SI (m)
    rep = copy.deepcopy(REP)
    rep['fit'].update(signal='position', rms_before=2e-5, noise_floor=1e-5)
    head, _, overall, _ = _table(report.markdown(rep), '| position residual')
    assert '[mm]' in head[1] and float(overall[1]) == pytest.approx(0.02)
    assert float(overall[4]) == pytest.approx(2.0)


def test_candidate_rows_say_why_and_units_only_where_comparable():
    md = report.markdown(REP)
    rows = _table(md, '| mechanism | accepted')
    assert rows[0][3] == 'window residual after [N]'
    by = {r[0]: r for r in rows[2:]}
    assert by['unloading_reflex'][1] == 'yes'
    assert 'delta BIC < 10' in by['sensor_dynamics'][1]
    assert float(by['viscoelastic_suspension'][-1]) == pytest.approx(2.115 / 0.319, abs=0.01)
    assert 'A negative delta BIC' in md
    # found by likelihood, each candidate has its own window: only the ratio, no unit
    rep = copy.deepcopy(REP)
    rep['detected_by'] = 'likelihood'
    rep['candidates'] = [c for c in rep['candidates'] if c['delta_bic'] > 0]
    md = report.markdown(rep)
    head = _table(md, '| mechanism | accepted')[0]
    assert head == ['mechanism', 'accepted', 'delta BIC', 'window residual / floor']
    assert 'A negative delta BIC' not in md


def test_each_verdict_says_what_it_means_with_the_finder_s_thresholds():
    texts = {}
    assert {v.value for v in explain.Verdict} == {'missing_physics', 'unexplained', 'match'}
    for verdict in explain.Verdict:
        rep = copy.deepcopy(REP)
        rep['verdict'] = verdict
        if verdict != 'missing_physics':
            rep['mechanism'] = None
        md = report.markdown(rep)
        part = md.split('## What this verdict means', 1)[1].split('##', 1)[0]
        texts[verdict] = part
    assert 'adding **unloading_reflex**' in texts['missing_physics']
    assert 'lowers the BIC by 471' in texts['missing_physics']
    assert f'beats the next candidate by {471.3 - 2.1:.0f}' in texts['missing_physics']
    assert 'not as proof of the cause' in texts['missing_physics']
    assert f'{explain.WINDOW_FACTOR:g} times the noise floor' in texts['unexplained']
    assert f'beyond {loc_mod.Z_THRESHOLD:g} noise floors' in texts['match']
    assert '108 trials in 12 conditions' in texts['match']
    assert len(set(texts.values())) == len(explain.Verdict)


def test_a_prediction_refuses_a_signal_it_does_not_hold_by_name():
    t = np.linspace(0.0, 1e-3, 11)
    pr = predict.Prediction(force_n=np.ones_like(t), position_m=np.zeros_like(t), trial=None)
    assert pr.signal('force_n') is pr.force_n
    with pytest.raises(KeyError, match="'velocity_m_s' was not predicted"):
        pr.signal('velocity_m_s')
    with pytest.raises(KeyError, match="no predicted signal 'force'.*force_n, position_m"):
        pr.signal('force')


def test_keys_a_later_finder_adds_are_rendered_not_dropped():
    rep = copy.deepcopy(REP)
    rep['mechanisms'] = [{'mechanism': 'unloading_reflex', 'delta_bic': 471.3},
                         {'mechanism': 'force_history', 'delta_bic': 55.0}]
    rep['discrepancy'] = {'rms_n': 0.42, 'kind': 'gaussian process'}
    rep['calibration'] = [{'seed': 1, 'identified': True}, {'seed': 2, 'identified': False}]
    md = report.markdown(rep)
    assert '**unloading_reflex** and **force_history**' in md
    rows = _table(md, '| mechanism | delta_bic')
    assert [r[0] for r in rows[2:]] == ['unloading_reflex', 'force_history']
    assert '## Discrepancy' in md and '| rms_n | 0.42 |' in md and 'gaussian process' in md
    assert '## Calibration' in md and '| 2 | False |' in md


@pytest.fixture(scope='module')
def diagnosed(tmp_path_factory):
    protocol = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                        travels_m=(0.0037,), subjects=2, repeats=2)
    trials, _ = synthesize('unloading_reflex', 4, 0.8, protocol)
    d = explain.diagnose(group(trials), [LIBRARY['unloading_reflex'], LIBRARY['sensor_dynamics']])
    out = tmp_path_factory.mktemp('report')
    rep = report.write(d, out / 'report.json', out)
    return d, rep, out


def test_report_links_its_figures_and_states_the_post_impact_residuals(diagnosed):
    d, rep, out = diagnosed
    md = (out / 'report.md').read_text()
    for png in ('overlay.png', 'residual_map.png'):
        assert f'[{png}]({png})' in md and f'![{png}]({png})' in md
        assert (out / png).read_bytes()[:4] == b'\x89PNG'
    assert 'After the impact' in md
    assert '## What this verdict means' in md


def test_figure_residual_is_the_locator_s_residual(diagnosed):
    """The residual rows and the map show the very number the finder thresholds."""
    d, _, _ = diagnosed
    signal = figures.signal_of(d)
    grid, z = loc_mod.z_maps(d.data, d.baseline.prediction)[signal]
    for i, cd in enumerate(d.data):
        zi = figures.smoothed_z(cd, d.baseline.prediction[i], signal)
        inside = (grid >= cd.t_s[0]) & (grid <= cd.t_s[-1])
        assert np.allclose(np.interp(grid[inside], cd.t_s, zi), z[i, inside], equal_nan=True)


def test_panels_show_conditions_whose_data_cover_the_window(diagnosed):
    d, _, _ = diagnosed
    show = figures.panel_conditions(d)
    assert 1 <= len(show) <= figures.MAX_PANELS
    if d.location is not None:
        assert all(d.data[i].t_s[-1] >= d.location.t_start_s for i in show)
        covering = [i for i, cd in enumerate(d.data) if cd.t_s[-1] >= d.location.t_end_s]
        # conditions that cover the whole window come first
        n = min(len(covering), len(show))
        assert set(show[:n]) <= set(covering)


def test_post_impact_stats_are_the_map_s_values(diagnosed):
    d, _, out = diagnosed
    _, stats = figures.residual_map(d, pathlib.Path(out) / 'again.png')
    grid, z = loc_mod.z_maps(d.data, d.baseline.prediction)[figures.signal_of(d)]
    post = [np.nanmax(np.abs(z[i][grid >= cd.impact_s])) for i, cd in enumerate(d.data)]
    s = stats['baseline refit']
    assert s['max_after_impact'] == pytest.approx(max(post))
    assert s['conditions_beyond_after_impact'] == sum(p > loc_mod.Z_THRESHOLD for p in post)


def test_parameter_tables_give_unit_default_and_meaning_from_the_registry():
    from jaw_sim_pkg.model.parameters import REGISTRY
    md = report.markdown(REP)
    rows = {r[0]: r for r in _table(md, '| parameter | refitted value')[2:]}
    assert rows['reflex_latency'][4] == 's'
    opener = REGISTRY['opener_force']
    row = [r for r in _table(md.split('baseline refit)', 1)[1], '| parameter')[2:]][0]
    assert row[0] == 'opener_force' and row[4] == opener.unit == 'N'
    assert float(row[3]) == pytest.approx(opener.value, rel=1e-3)
    assert row[5] == opener.description
