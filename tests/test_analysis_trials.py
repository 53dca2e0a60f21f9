"""
Readers: a folder of experiment bags -> trials, tidy tables and arrays aligned to the release.

The bag set is the Fig. 5 protocol (8 conditions) x 1 virtual subject x 2 repeats, written by
``experiment --via offline`` with a fast force build-up (the release state is the same static
bite whatever the ramp).  Each trial's IMPACT event carries the velocity the rig computed
from the exact state: the truth the estimate from the noisy position is checked against.
"""

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaw_sim_pkg.analysis import bags, trials as T
from jaw_sim_pkg.tools import experiment

ARGS = ['--conditions', 'fig5', '--subjects', '1', '--repeats', '2', '--seed', '5',
        '--rig-param', 'ramp_rate=5000', '--quiet']


@pytest.fixture(scope='module')
def bagset(tmp_path_factory):
    """The small Fig. 5 set (shared with the other modules through the session's temp)."""
    out = tmp_path_factory.getbasetemp() / 'fig5_set'
    assert experiment.main(['--out', str(out)] + ARGS) == 0
    return out


@pytest.fixture(scope='module')
def loaded(bagset):
    return T.load(bagset)


def test_folder_gives_one_table_with_conditions_subjects_repeats(bagset, loaded):
    table = T.trial_table(loaded)
    assert len(table) == 16 == len(list(bagset.glob('*.mcap')))
    assert sorted(table['label'].unique()) == sorted(
        c.label for c in experiment.parse_conditions('fig5'))
    assert table.groupby('label').size().eq(2).all()
    assert set(table['subject']) == {'S01'} and set(table['repeat']) == {1, 2}
    for _, row in table.iterrows():
        # the file name, the condition message and the experiment metadata agree
        assert row['file'] == f"{row['label']}_S01_R{row['repeat']}.mcap"
        assert row['fstart_n'] == float(row['label'].split('_')[0][1:])
        assert math.isnan(row['opener_force_n'])           # the model's tuned Fopeners
    assert table['complete'].all() and not table['truncated'].any()
    # the auto-trigger released at the first gauge sample at or above Fstart
    assert np.all(np.abs(table['force_at_release_n'] / table['fstart_n'] - 1) < 0.01)


def test_arrays_are_aligned_to_the_release(loaded):
    t = np.arange(-2e-3, 10e-3, 1e-4)
    x = T.aligned(loaded, 'position_m', t)
    f = T.aligned(loaded, 'force_n', t)
    assert x.shape == f.shape == (16, t.size)
    before = t < 0
    assert np.all(np.abs(x[:, before]) < 1e-5)            # the solenoid holds the bar
    last_ms = (t < 0) & (t >= -1e-3)
    for i, tr in enumerate(loaded):
        # the bite ramps at 5000 N/s up to Fstart: at most 5 N below it in the last ms
        assert np.all(np.abs(f[i, last_ms] - tr.condition.fstart_n) < 6.0)
        rel = tr.event('RELEASED')
        assert rel['t_s'] == 0.0 and rel['sample'] == tr.sensors.loc[
            tr.sensors['t_s'] == 0.0, 'sample'].item()
    # the bar moves at once after the release
    assert np.all(x[:, t > 3e-3].max(axis=1) > 1e-4)
    # outside a trial: NaN, not an extrapolation
    late = T.aligned(loaded[:1], 'force_n', np.array([10.0]))
    assert np.isnan(late).all()


def test_sample_tables_carry_keys_and_condition(loaded):
    s = T.sample_table(loaded)
    assert len(s) == sum(len(tr.sensors) for tr in loaded)
    for col in ('file', 'subject', 'repeat', 'label', 'fstart_n', 'mouth_opening_m',
                'travel_m', 't_s', 'force_n', 'position_m', 'velocity_m_s', 'f_resistance_n',
                'f_end_n', 'solenoid_holding'):
        assert col in s.columns, col
    # the device holds the bar exactly until the release
    assert (s.loc[s['t_s'] < 0, 'solenoid_holding']).all()
    assert not (s.loc[s['t_s'] > 0, 'solenoid_holding']).any()
    j = T.sample_table(loaded, 'jaw')
    assert {'closer_active_force_n', 'opener_fibre_length_m', 'lower_bar_position_m',
            'label', 't_s'} <= set(j.columns)
    # /jaw/state at 1 kHz, the sensors at 10 kHz
    assert 0.08 < len(j) / len(s) < 0.12
    with pytest.raises(ValueError):
        T.sample_table(loaded, 'nothing')


def test_condition_bands_are_mean_and_sd_over_repeats(loaded):
    # two repeats with known sensor traces: 10 + 1 N/ms t over 5 ms and 14 + 1 N/ms t over
    # 3 ms only; the band is 12 + t, SD |14 - 10| / sqrt(2), n = 2 where both cover, else the
    # one trial's value with n = 1 and no SD
    def repeat(offset_n, t_end_s):
        t = np.arange(0.0, t_end_s + 1e-9, 1e-4)
        return dataclasses.replace(loaded[0], sensors=pd.DataFrame(
            {'t_s': t, 'force_n': offset_n + 1e3 * t, 'position_m': 1e-3 * t}))

    t = np.arange(0.0, 5e-3 + 1e-9, 5e-4)
    bands = T.condition_bands([repeat(10.0, 5e-3), repeat(14.0, 3e-3)], ['force_n'], t)
    both = t <= 3e-3 + 1e-12
    assert bands['label'].eq(loaded[0].condition.label).all()
    assert np.allclose(bands['mean'][both], 12.0 + 1e3 * t[both])
    assert np.allclose(bands['sd'][both], 2.0 * np.sqrt(2.0))
    assert bands['n'][both].eq(2).all()
    assert np.allclose(bands['mean'][~both], 10.0 + 1e3 * t[~both])
    assert bands['sd'][~both].isna().all() and bands['n'][~both].eq(1).all()


def test_impact_velocity_from_the_noisy_position_meets_the_rigs_exact_value(loaded):
    table = T.trial_table(loaded)
    truth = table['impact_velocity_rig_m_s']
    est, sd = table['impact_velocity_m_s'], table['impact_velocity_m_s_sd']
    assert truth.notna().all() and (sd > 0).all() and (sd < 0.02).all()
    # within 3 SDs plus the window's documented bias of 3 mm/s
    assert np.all(np.abs(est - truth) < 3 * sd + 3e-3)
    assert np.all(np.abs(table['impact_time_s'] - table['impact_time_rig_s']) < 2e-4)
    # plain differencing overestimates
    assert (table['plain_impact_velocity_m_s'] - truth).mean() > 0.02
    # zero force, when reached, comes before the impact, at a travel short of the travel
    # distance; at 100 N and the long travel the bite reaches zero before the end stop
    zero = table['time_to_zero_force_s']
    assert np.all(zero[zero.notna()] <= table['impact_time_s'][zero.notna()])
    assert np.all(table['travel_at_zero_force_m'][zero.notna()]
                  < table['travel_m'][zero.notna()])
    assert zero[(table['travel_m'] > 3e-3) & (table['fstart_n'] > 90)].notna().all()
    assert np.all(table['time_to_90pct_s'] < table['time_to_50pct_s'])


def test_read_trials_matches_load(bagset, loaded):
    records = bags.read_trials(bagset)
    assert len(records) == len(loaded)
    by_source = {r.source: r for r in records}
    for tr in loaded:
        r = by_source[str(tr.source)]
        assert r.condition.fstart_n == tr.condition.fstart_n
        assert np.array_equal(r.force_n, tr.force_n)
        assert np.allclose(r.t_s, tr.t_s, atol=1e-12)
        rec = tr        # one class: a loaded trial is the finder's TrialRecord
        assert rec.subject == 'S01' and rec.repeat == tr.repeat


BLOCK_ROS = r'''
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in {'rclpy', 'jaw_interfaces', 'std_msgs', 'builtin_interfaces',
                                  'rosidl_runtime_py', 'rosgraph_msgs', 'rcl_interfaces'}:
            raise ImportError(f'{name} is blocked: the readers must not need ROS')
sys.meta_path.insert(0, Block())
import json
from jaw_sim_pkg.analysis import trials as T
tr = T.load(sys.argv[1])
table = T.trial_table(tr)
print(json.dumps({'n': len(tr), 'ros': [m for m in sys.modules if m.startswith('rclpy')],
                  'v': float(table['impact_velocity_m_s'].mean())}))
'''


def test_readers_run_without_ros(bagset):
    env = dict(os.environ)
    one = sorted(bagset.glob('*.mcap'))[0]
    r = subprocess.run([sys.executable, '-c', BLOCK_ROS, str(one)], capture_output=True,
                       text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out['n'] == 1 and out['ros'] == [] and 0.1 < out['v'] < 1.0
