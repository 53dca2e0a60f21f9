"""Sweeps on dask distributed: identical to serial, and complete after a worker is killed."""

import argparse
import csv
import os
import pathlib
import signal
import sys
import time

import cloudpickle
import numpy as np
import pytest

from jaw_sim_pkg import model, sweep

# the workers get this module's task functions by value (tests/ is not on a worker's path)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def noisy_trial(seed, fstart_n, hold_s=0.0):
    """A task as a sweep runs them: a simulated trial plus seeded sensor noise."""
    time.sleep(hold_s)
    trial = model.simulate(model.Condition(fstart_n), t_max_s=0.03, after_impact_s=0.0)
    rng = np.random.default_rng(seed)
    force = trial['f_output_n'] + rng.normal(0.0, 0.5, trial.data.shape[0])
    # the global generator too: the sweep seeds it per task, not per worker
    return {'force_n': force, 'impact_velocity_m_s': trial.impact_velocity_m_s,
            'global_draw': float(np.random.random())}


def _tasks(n, hold_s=0.0):
    return [sweep.Task(f'trial-{s:02d}', noisy_trial,
                       {'seed': s, 'fstart_n': 60.0 + 10.0 * (s % 5), 'hold_s': hold_s})
            for s in range(n)]


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k]['force_n'], b[k]['force_n'])
        assert a[k]['impact_velocity_m_s'] == b[k]['impact_velocity_m_s']
        assert a[k]['global_draw'] == b[k]['global_draw']


def _files(out):
    return sorted(p.name for p in pathlib.Path(out).iterdir())


@pytest.mark.timeout(300)
def test_local_cluster_bit_identical_to_serial(tmp_path):
    tasks = _tasks(6)
    seen = []
    serial = sweep.run(tasks, tmp_path / 'serial', scheduler='none',
                       progress=lambda d, n, tid: seen.append((d, n, tid)))
    assert [d for d, _, _ in seen] == list(range(1, 7)) and seen[-1][1] == 6
    # the noise differs between tasks: a sweep that reused one seed would fail here
    assert len({r['global_draw'] for r in serial.values()}) == 6
    done = []
    parallel = sweep.run(tasks, tmp_path / 'dask', scheduler='local', workers=2,
                         progress=lambda d, n, tid: done.append(tid))
    _same(serial, parallel)
    assert sorted(done) == sorted(t.task_id for t in tasks)
    assert _files(tmp_path / 'dask') == [f'{t.task_id}.pkl' for t in tasks]
    # a second run finds everything done and runs nothing
    again = []
    sweep.run(tasks, tmp_path / 'dask', scheduler='local', workers=2,
              progress=lambda d, n, tid: again.append(tid))
    assert again == []


def _kill_one_worker(dask_worker):
    """Runs on a worker (client.run): SIGKILL this worker process a moment later."""
    import threading
    pid = os.getpid()
    threading.Timer(0.3, lambda: os.kill(pid, signal.SIGKILL)).start()
    return pid


@pytest.mark.timeout(300)
def test_killed_worker_leaves_the_sweep_complete(tmp_path):
    distributed = pytest.importorskip('distributed')
    tasks = _tasks(8, hold_s=0.4)
    serial = sweep.run(tasks, tmp_path / 'serial', scheduler='none', progress=None)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', dashboard_address=None)
    try:
        killed = []

        def progress(done, total, task_id):
            if done == 1:       # mid-sweep: one task done, the others running or queued
                client = distributed.Client(cluster.scheduler_address)
                first = sorted(client.scheduler_info()['workers'])[0]
                killed.append(client.run(_kill_one_worker, workers=[first]))
                client.close()
        result = sweep.run(tasks, tmp_path / 'dask', scheduler=cluster.scheduler_address,
                           progress=progress)
    finally:
        cluster.close()
    assert killed, 'no worker was killed'
    _same(serial, result)
    assert _files(tmp_path / 'dask') == [f'{t.task_id}.pkl' for t in tasks]


def test_bad_input_is_one_clear_error(tmp_path):
    with pytest.raises(sweep.SweepError, match="task id 'a b' is not allowed"):
        sweep.run([sweep.Task('a b', noisy_trial)], tmp_path, scheduler='none')
    with pytest.raises(sweep.SweepError, match='appears twice'):
        sweep.run(_tasks(1) * 2, tmp_path, scheduler='none')
    parser = argparse.ArgumentParser()
    sweep.add_scheduler_argument(parser)
    args = parser.parse_args(['--scheduler', 'tcp://127.0.0.1:8786', '--workers', '3'])
    assert (args.scheduler, args.workers) == ('tcp://127.0.0.1:8786', 3)
    assert parser.parse_args([]).scheduler == 'local'
    with pytest.raises(SystemExit):
        parser.parse_args(['--workers', '0'])


# --- the three callers: experiment, the reconstruction's restarts, bench/finder_power.py ----
EXPERIMENT = ['--conditions', 'F40_MO24.5_TD1.1,F100_MO33.5_TD3.7', '--subjects', '2',
              '--repeats', '1', '--seed', '3', '--rig-param', 'ramp_rate=5000', '--quiet']


def _experiment_folder(out):
    """Every bag's messages (decoded, with log times) and metadata; index rows; protocol."""
    from jaw_sim_pkg.analysis import bags
    out = pathlib.Path(out)
    with open(out / 'index.csv', newline='') as f:
        # the SHA-256 differs between any two runs, serial too: rclpy leaves the CDR
        # alignment padding of a message uninitialized; the decoded messages are compared
        index = [{k: v for k, v in row.items() if k != 'sha256'} for row in csv.DictReader(f)]
    return ({p.name: (bags.payloads(p), bags.scan(p).metadata) for p in sorted(out.glob('*'))
             if p.suffix == '.mcap'}, index, (out / 'experiment.json').read_text(),
            sorted(p.name for p in out.iterdir()))


@pytest.mark.timeout(300)
def test_experiment_on_two_workers_equals_serial(tmp_path):
    from jaw_sim_pkg.tools import experiment as E
    out = tmp_path / 'exp'
    # the same folder for both (the bags' metadata name their path), one after the other
    assert E.main(['--out', str(out), '--scheduler', 'none'] + EXPERIMENT) == 0
    serial = _experiment_folder(out)
    out.rename(tmp_path / 'serial')
    assert E.main(['--out', str(out), '--workers', '2'] + EXPERIMENT) == 0
    parallel = _experiment_folder(out)
    assert serial[3] == parallel[3] == sorted(
        ['experiment.json', 'index.csv', 'F40_MO24.5_TD1.1_S01_R1.mcap',
         'F40_MO24.5_TD1.1_S02_R1.mcap', 'F100_MO33.5_TD3.7_S01_R1.mcap',
         'F100_MO33.5_TD3.7_S02_R1.mcap'])
    for name in serial[0]:
        # every message, field by field, with its log time, in recording order
        assert serial[0][name] == parallel[0][name], name
    assert serial[1:] == parallel[1:]
    assert len(serial[1]) == 4
    # the two subjects differ (the seeds travel with the tasks)
    assert serial[0]['F40_MO24.5_TD1.1_S01_R1.mcap'] != serial[0]['F40_MO24.5_TD1.1_S02_R1.mcap']


@pytest.mark.timeout(300)
def test_reconstruction_restarts_on_two_workers_equal_serial():
    from jaw_sim_pkg.fitting import reconstruct
    serial = reconstruct.fit('paper', maxfev=30, seed=4, restarts=2, verbose=False,
                             scheduler='none')
    parallel = reconstruct.fit('paper', maxfev=30, seed=4, restarts=2, verbose=False,
                               scheduler='local', workers=2)
    np.testing.assert_array_equal(serial[0], parallel[0])
    assert serial[1:] == parallel[1:]
    # all three rounds ran: the start, then 10 evaluations or so each
    assert serial[2] > 25


@pytest.mark.parametrize('address, words', [
    ('tcp//nowhere', 'is not allowed'),
    ('tcp://127.0.0.1:9', 'no dask scheduler answers there'),
])
def test_bad_scheduler_gives_one_line_and_exit_2(address, words, tmp_path, capsys):
    from jaw_sim_pkg.fitting import reconstruct
    from jaw_sim_pkg.tools import experiment as E
    out = tmp_path / 'exp'
    assert E.main(['--out', str(out), '--scheduler', address] + EXPERIMENT) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and words in err and 'Traceback' not in err
    assert not out.exists()
    fit_out = tmp_path / 'fit.json'
    assert reconstruct.main(['--maxfev', '3', '--restarts', '1', '--out', str(fit_out),
                             '--scheduler', address]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and words in err and not fit_out.exists()


def test_finder_power_refuses_a_bad_scheduler(tmp_path):
    import subprocess
    bench = pathlib.Path(__file__).resolve().parents[1] / 'bench' / 'finder_power.py'
    r = subprocess.run([sys.executable, str(bench), '--families', 'a', '--seeds', '1',
                        '--items', '1', '--out', str(tmp_path / 'f.json'),
                        '--scheduler', 'tcp//nowhere'], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.count('\n') == 1 and 'is not allowed' in r.stderr, r.stderr
    assert not (tmp_path / 'f.json').exists()


@pytest.mark.timeout(300)
def test_experiment_with_a_worker_killed_records_every_trial_once(tmp_path, monkeypatch):
    distributed = pytest.importorskip('distributed')
    from jaw_sim_pkg.tools import experiment as E
    out = tmp_path / 'exp'
    argv = ['--out', str(out), '--conditions', 'F40_MO24.5_TD1.1,F100_MO33.5_TD3.7',
            '--subjects', '4', '--repeats', '1', '--seed', '3', '--rig-param',
            'ramp_rate=5000', '--quiet']
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', dashboard_address=None)
    killed, save = [], E.BagStore.save

    def save_then_kill(self, task_id, result):
        save(self, task_id, result)
        if not killed:          # mid-sweep: one trial stored, the others running or queued
            client = distributed.Client(cluster.scheduler_address)
            first = sorted(client.scheduler_info()['workers'])[0]
            killed.append(client.run(_kill_one_worker, workers=[first]))
            client.close()
    monkeypatch.setattr(E.BagStore, 'save', save_then_kill)
    try:
        assert E.main(argv + ['--scheduler', cluster.scheduler_address]) == 0
    finally:
        cluster.close()
    assert killed, 'no worker was killed'
    names = sorted(p.name for p in E.plan(E.parse_conditions(
        'F40_MO24.5_TD1.1,F100_MO33.5_TD3.7'), 4, 1, 3))
    assert len(names) == 8
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted(names + ['experiment.json', 'index.csv'])
    with open(out / 'index.csv', newline='') as f:
        rows = [r['file'] for r in csv.DictReader(f)]
    assert sorted(rows) == names
    for name in names:
        assert E._complete(out / name) is not None, name


def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.timeout(300)
def test_the_readme_commands_scheduler_and_workers(tmp_path):
    """`dask scheduler` and `dask worker ADDRESS --nworkers 2 --nthreads 1`, as the README."""
    import subprocess
    distributed = pytest.importorskip('distributed')
    dask = str(pathlib.Path(sys.executable).parent / 'dask')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    logs = open(tmp_path / 'dask.log', 'w')
    procs = [subprocess.Popen([dask, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--dashboard-address', ':0'], stdout=logs, stderr=logs)]
    try:
        procs.append(subprocess.Popen([dask, 'worker', address, '--nworkers', '2',
                                       '--nthreads', '1', '--no-dashboard'],
                                      stdout=logs, stderr=logs))
        client = distributed.Client(address, timeout=60)
        client.wait_for_workers(2, timeout=120)
        assert len(client.scheduler_info()['workers']) == 2
        client.close()
        tasks = _tasks(4)
        serial = sweep.run(tasks, tmp_path / 'serial', scheduler='none', progress=None)
        remote = sweep.run(tasks, tmp_path / 'remote', scheduler=address, progress=None)
        _same(serial, remote)
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=60)
        logs.close()


_SCRIPT_IMPORTING_NUMBA = '''
import os, sys
import numba                  # at the top, as bench/finder_power.py (via jaw_sim_pkg) does:
from jaw_sim_pkg import sweep  # a spawned worker re-imports this script before its env


def compile_after_launch(k):
    threads = numba.get_num_threads()    # launches numba's threads

    @numba.njit
    def fresh(x):                        # a compile in the worker after the launch
        return x + k
    return threads, fresh(1)


if __name__ == '__main__':
    tasks = [sweep.Task(f'c{k}', compile_after_launch, {'k': k}) for k in range(2)]
    out = sweep.run(tasks, sys.argv[1], scheduler='local', workers=2, progress=None)
    print(sorted(out.values()))
'''


def test_a_local_worker_compiles_after_numba_launched_its_threads(tmp_path):
    """
    A spawned worker of a script that imports numba at the top can still compile, with
    numba's threads shared out (cores // workers).  With NUMBA_NUM_THREADS set in the
    workers' environment (dask applies it after the start) the compile failed: "Cannot set
    NUMBA_NUM_THREADS to a different value once the threads have been launched".
    """
    import subprocess
    script = tmp_path / 'compile_in_worker.py'
    script.write_text(_SCRIPT_IMPORTING_NUMBA)
    r = subprocess.run([sys.executable, str(script), str(tmp_path / 'out')],
                       capture_output=True, text=True, timeout=110)
    assert r.returncode == 0, r.stderr[-3000:]
    threads = max(1, (os.cpu_count() or 1) // 2)
    assert r.stdout.strip() == str([(threads, 1), (threads, 2)]), r.stdout
