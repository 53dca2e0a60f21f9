"""
`experiment`: the protocol's bags and index; the ROS rig and the offline path agree; resume.

Trials use a fast force build-up (``ramp_rate=5000``) so that each takes well under a second
offline; the release is the same static bite whatever the ramp.
"""

import csv
import json
import os
import subprocess

import numpy as np
import pytest

from jaw_sim_pkg.analysis import bags, trials as T
from jaw_sim_pkg.diagnosis.synth import SUBJECT_SPREAD
from jaw_sim_pkg.model.parameters import INDEX, defaults
from jaw_sim_pkg.tools import experiment as E

FAST = ['--rig-param', 'ramp_rate=5000', '--quiet']
PAIR = ['--conditions', 'F40_MO24.5_TD1.1,F100_MO33.5_TD3.7', '--subjects', '1',
        '--repeats', '1', '--seed', '9']


def _index(out):
    with open(out / 'index.csv', newline='') as f:
        return list(csv.DictReader(f))


def test_rig_and_offline_give_identical_messages(tmp_path):
    off, rig = tmp_path / 'offline', tmp_path / 'rig'
    assert E.main(['--out', str(off), '--via', 'offline'] + PAIR + FAST) == 0
    assert E.main(['--out', str(rig), '--via', 'rig'] + PAIR + FAST) == 0
    names = sorted(p.name for p in off.glob('*.mcap'))
    assert names == sorted(p.name for p in rig.glob('*.mcap'))
    assert names == ['F100_MO33.5_TD3.7_S01_R1.mcap', 'F40_MO24.5_TD1.1_S01_R1.mcap']
    for name in names:
        a, b = bags.payloads(off / name), bags.payloads(rig / name)
        assert set(a) == set(b) == set(E._topics())
        for topic in a:
            # every message, field by field, with its log time, in recording order
            assert a[topic] == b[topic], (name, topic)
        ma, mb = bags.scan(off / name).metadata, bags.scan(rig / name).metadata
        # the recorder's metadata, but for the folder each bag went to
        ca, cb = (json.loads(m['jaw_rig'].pop('config_json')) for m in (ma, mb))
        assert ca.pop('bag_path') == str(off / name) and cb.pop('bag_path') == str(rig / name)
        assert ca == cb
        assert ma['jaw_rig'] == mb['jaw_rig']
        assert {k: v for k, v in ma['jaw_experiment'].items() if k != 'via'} == {
            k: v for k, v in mb['jaw_experiment'].items() if k != 'via'}
    rows = {r['file']: r for r in _index(rig)}
    for name in names:
        assert rows[name]['via'] == 'rig'
        assert rows[name]['sha256'] == E.sha256(rig / name)
        assert int(rows[name]['messages']) == sum(bags.scan(rig / name).counts().values())


def test_index_protocol_and_resume(tmp_path):
    out = tmp_path / 'exp'

    def command(seed=4, repeats=2):
        return ['--out', str(out), '--conditions', 'F60_MO27.5_TD2.4', '--subjects', '2',
                '--repeats', str(repeats), '--seed', str(seed), '--rig-param', 'ramp_rate=5000']

    args = command()
    r = subprocess.run(['experiment'] + args, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert '4/4' in r.stderr                     # the progress bar
    rows = _index(out)
    assert [(x['subject'], x['repeat']) for x in rows] == [
        ('S01', '1'), ('S01', '2'), ('S02', '1'), ('S02', '2')]
    assert all(x['condition'] == 'F60_MO27.5_TD2.4' and x['via'] == 'offline' for x in rows)
    assert len({x['seed'] for x in rows}) == 4
    proto = json.loads((out / 'experiment.json').read_text())
    assert proto['subjects'] == 2 and proto['repeats'] == 2 and proto['seed'] == 4
    table = T.trial_table(T.load(out, jaw_state=False), measures=False)
    assert sorted(zip(table['subject'], table['repeat'])) == [('S01', 1), ('S01', 2),
                                                              ('S02', 1), ('S02', 2)]
    files = {x['file']: out / x['file'] for x in rows}
    before = {n: (p.stat().st_mtime_ns, E.sha256(p)) for n, p in files.items()}
    names = sorted(files)
    first = {n: bags.payloads(files[n]) for n in names[:2]}
    # a kill left: one bag lost, one cut short, and a half-written one
    files[names[0]].unlink()
    data = files[names[1]].read_bytes()
    files[names[1]].write_bytes(data[:len(data) // 3])
    (out / (names[2] + '.part')).write_bytes(b'\x89MCAP0\r\n')
    assert E.main(args + ['--quiet']) == 0
    after = {n: (p.stat().st_mtime_ns, E.sha256(p)) for n, p in files.items()}
    assert not list(out.glob('*.part'))
    for n in names[2:]:
        assert after[n] == before[n]              # complete and listed: not touched
    for n in names[:2]:
        # recorded again: the same messages (the bytes differ in CDR padding only)
        assert after[n][0] != before[n][0]
        assert bags.payloads(files[n]) == first[n]
    again = _index(out)
    assert [{k: v for k, v in r.items() if k != 'sha256'} for r in again] == [
        {k: v for k, v in r.items() if k != 'sha256'} for r in rows]
    assert all(r['sha256'] == E.sha256(out / r['file']) for r in again)
    # the same command once more: nothing to do
    mtimes = {n: p.stat().st_mtime_ns for n, p in files.items()}
    assert E.main(args + ['--quiet']) == 0
    assert {n: p.stat().st_mtime_ns for n, p in files.items()} == mtimes
    # another protocol in the same folder: refused, one line
    r = subprocess.run(['experiment'] + command(seed=5) + ['--quiet'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count('\n') == 1 and 'another protocol' in r.stderr
    assert 'seed 4 there, 5 now' in r.stderr
    # a third repeat extends the experiment: only the two new trials are recorded
    assert E.main(command(repeats=3) + ['--quiet']) == 0
    assert {n: p.stat().st_mtime_ns for n, p in files.items()} == mtimes
    assert len(_index(out)) == 6
    assert json.loads((out / 'experiment.json').read_text())['repeats'] == 3


def test_virtual_subjects_vary_physiologically():
    base = defaults()
    subjects = [E.subject_parameters(0, s) for s in range(1, 41)]
    assert np.array_equal(subjects[0], E.subject_parameters(0, 1))        # seeded
    assert not np.array_equal(subjects[0], E.subject_parameters(1, 1))
    varied = np.array([[p[INDEX[n]] / base[INDEX[n]] - 1 for n in SUBJECT_SPREAD]
                       for p in subjects])
    spread = np.array(list(SUBJECT_SPREAD.values()))
    # the relative spread of each varied parameter is its physiological SD
    assert np.all(np.abs(varied.std(axis=0) / spread - 1) < 0.4)
    others = [i for i in range(len(base)) if i not in {INDEX[n] for n in SUBJECT_SPREAD}]
    assert all(np.array_equal(p[others], base[others]) for p in subjects)
    # repeats differ in the cocontraction only
    plans = E.plan(E.parse_conditions('F40_MO24.5_TD1.1'), 1, 3, 0)
    reps = [E.trial_parameters(subjects[0], p) for p in plans]
    fo = INDEX['opener_force']
    assert len({r[fo] for r in reps}) == 3
    assert all(np.array_equal(np.delete(r, fo), np.delete(subjects[0], fo)) for r in reps)


def test_conditions_and_seeds():
    assert len(E.parse_conditions('all')) == 48
    assert len(E.parse_conditions(None, [40, 100], [24.5], [1.1, 2.4, 3.7])) == 6
    fig5 = E.parse_conditions('fig5')
    assert {c.label for c in fig5} == {f'F{f}_MO{mo}_TD{td}' for f in (40, 100)
                                       for mo in (24.5, 33.5) for td in (1.1, 3.7)}
    # a trial's seed depends on what it is, not on which other trials run with it
    a = {p.name: p.seed for p in E.plan(fig5, 2, 2, 0)}
    b = {p.name: p.seed for p in E.plan(fig5[3:5], 2, 2, 0)}
    assert all(a[n] == s for n, s in b.items())


@pytest.mark.parametrize('argv, words', [
    (['--conditions', 'F40_MO24.5'], 'is not a condition label'),
    (['--conditions', 'F700_MO24.5_TD1.1'], 'condition F700_MO24.5_TD1.1'),
    (['--rig-param', 'warp=9'], 'unknown rig parameter'),
    (['--rig-param', 'ramp_rate=1'], 'outside the allowed range'),
    (['--rig-param', 'seed=3'], 'set by the protocol'),
    (['--subjects', '0'], 'at least 1'),
])
def test_bad_arguments_give_one_line_and_exit_2(argv, words, tmp_path, capsys):
    assert E.main(['--out', str(tmp_path / 'x')] + argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and words in err and 'Traceback' not in err
    assert not os.path.exists(tmp_path / 'x' / 'index.csv')


def test_calibration_session_is_recorded_with_the_rigs_sensors_and_resumes(tmp_path):
    from jaw_sim_pkg.diagnosis.dataset import group
    from jaw_sim_pkg.model.calibration_trial import DEFAULT_FIXTURES
    out = tmp_path / 'exp'
    args = ['--out', str(out), '--calibration-repeats', '2', '--rig-param',
            'gauge_bandwidth=1500', '--conditions', 'F100_MO33.5_TD3.7', '--subjects', '1',
            '--repeats', '2', '--seed', '9'] + FAST
    assert E.main(args) == 0
    cal = sorted(out.glob('calibration_*.mcap'))
    assert len(cal) == 2 * len(DEFAULT_FIXTURES)
    digests = {p.name: E.sha256(p) for p in cal}
    data = group(bags.read_trials(out))
    fixtures = [cd for cd in data if cd.fixture is not None]
    assert {cd.fixture for cd in fixtures} == set(DEFAULT_FIXTURES)
    assert all(cd.n == 2 for cd in fixtures)
    # the session declares the rig's sensors, so the finder keeps them as calibration
    tau = 1.0 / (2.0 * np.pi * 1500.0)
    for cd in data:
        assert cd.calibration['strain_gauge_time_constant'] == pytest.approx(tau, rel=1e-12)
    # the spring's preload is what the gauge reads before the release (gain 1, offset 0)
    for cd in fixtures:
        held = cd.t_s < -1e-3
        assert cd.mean('force_n')[held].mean() == pytest.approx(cd.fixture.preload_n, abs=0.1)
    # a rerun keeps what is recorded, byte for byte
    assert E.main(args) == 0
    assert {p.name: E.sha256(p) for p in sorted(out.glob('calibration_*.mcap'))} == digests


def test_negative_calibration_repeats_are_refused(tmp_path, capsys):
    rc = E.main(['--out', str(tmp_path / 'x'), '--calibration-repeats', '-1'] + PAIR + FAST)
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--calibration-repeats -1' in err[0]
