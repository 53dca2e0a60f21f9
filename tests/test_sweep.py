"""Sweeps on dask distributed: identical to serial, and complete after a worker is killed."""

import argparse
import os
import pathlib
import signal
import sys
import time

import cloudpickle
import numpy as np
import pytest

from jaw_sim_pkg import model, sweep

# the workers unpickle this module's task functions by value (tests/ is not on their path)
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
