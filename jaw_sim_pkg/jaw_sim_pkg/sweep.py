"""
Sweeps of seeded tasks on dask distributed, a local cluster of processes, or serially.

A sweep is a list of ``Task`` (an id, an importable function, its keyword arguments).  Each
task's result is written to ``OUT_DIR/<id>.pkl`` atomically (a temporary file renamed), so:

* results are identical to a serial run: a task's randomness comes from its own arguments
  (pass the seed there), and before each task numpy's and Python's global generators are
  seeded from the task id, so no result depends on which worker ran it or what ran before;
* a worker lost mid-sweep loses nothing: dask reschedules the tasks it held on the other
  workers (``distributed.scheduler.allowed-failures``, 3 by default), and a task that ends
  twice writes the same file twice; the folder holds each task once, and no partial file;
* a sweep run again skips the tasks whose result is already in the folder (resume).

API::

    from jaw_sim_pkg import sweep
    parser = argparse.ArgumentParser()
    sweep.add_scheduler_argument(parser)          # --scheduler ADDRESS|local|none, --workers N
    args = parser.parse_args()
    tasks = [sweep.Task(f'set-{s:04d}', run_set, {'seed': s, 'magnitude': 0.5})
             for s in range(20)]
    results = sweep.run(tasks, 'out/power', scheduler=args.scheduler, workers=args.workers)
    results['set-0003']                            # what run_set(seed=3, magnitude=0.5) returned

``scheduler``: ``local`` (default) starts a ``distributed.LocalCluster`` of ``workers``
processes (one thread each) on 127.0.0.1 for the sweep; ``none`` runs the tasks one after
the other in this process (for debugging: tracebacks as usual); anything else is the
address of a running scheduler (``tcp://HOST:8786``), see the README, "Sweeps on Dask".
Progress: ``progress(done, total, task_id)`` after each completed task (default: one line
on stderr).  The function of a task must be importable on the workers (a module function
of an installed package, not a lambda).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import pathlib
import pickle
import random
import re
import sys
import tempfile
from typing import Any, Callable, Mapping

import numpy as np

SUFFIX = '.pkl'
LOCAL = 'local'
SERIAL = 'none'
_ID = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]*\Z')


class SweepError(ValueError):
    """A sweep that cannot run as asked (a bad task list or scheduler argument)."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One unit of a sweep: ``fn(**kwargs)``, its result stored under ``task_id``."""

    task_id: str
    fn: Callable[..., Any]
    kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def add_scheduler_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--scheduler ADDRESS|local|none`` and ``--workers N`` to ``parser``."""
    parser.add_argument(
        '--scheduler', default=LOCAL, metavar='ADDRESS',
        help='dask scheduler to run the sweep on: the address of a running scheduler '
             '(tcp://HOST:8786), "local" (default: a LocalCluster of processes on this '
             'machine) or "none" (serially in this process)')
    parser.add_argument(
        '--workers', type=_positive_int, default=os.cpu_count() or 1, metavar='N',
        help='worker processes of the local cluster (default: one per core)')


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f'--workers {text!r}: a positive integer is allowed')
    return n


def task_seed(task_id: str) -> int:
    """Return the seed of numpy's and Python's global generators for this task (32 bit)."""
    return int.from_bytes(hashlib.sha256(task_id.encode()).digest()[:4], 'little')


def result_path(out_dir, task_id: str) -> pathlib.Path:
    """Return where the result of ``task_id`` is stored in ``out_dir``."""
    return pathlib.Path(out_dir) / f'{task_id}{SUFFIX}'


def execute(fn, kwargs, task_id):
    """Run one task with the global generators seeded from its id (what a worker runs)."""
    seed = task_seed(task_id)
    np.random.seed(seed)
    random.seed(seed)
    return fn(**kwargs)


def _write(out_dir: pathlib.Path, task_id: str, result) -> None:
    """Write one result atomically: a temporary file in the folder, then renamed."""
    fd, tmp = tempfile.mkstemp(prefix=f'.{task_id}.', suffix='.tmp', dir=out_dir)
    try:
        with os.fdopen(fd, 'wb') as f:
            pickle.dump(result, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, result_path(out_dir, task_id))
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def load(out_dir, task_id: str):
    """Return the stored result of ``task_id``."""
    with open(result_path(out_dir, task_id), 'rb') as f:
        return pickle.load(f)


def _check(tasks) -> None:
    seen = set()
    for t in tasks:
        if not isinstance(t.task_id, str) or not _ID.match(t.task_id):
            raise SweepError(f'task id {t.task_id!r} is not allowed: letters, digits, "_", '
                             f'"." and "-", starting with a letter or digit')
        if t.task_id in seen:
            raise SweepError(f'task id {t.task_id!r} appears twice; each id must be unique')
        seen.add(t.task_id)


def _say(done: int, total: int, task_id: str) -> None:
    print(f'sweep: {done}/{total} tasks done ({task_id})', file=sys.stderr, flush=True)


def run(tasks, out_dir, *, scheduler: str = LOCAL, workers: int | None = None,
        progress: Callable[[int, int, str], None] | None = _say) -> dict:
    """
    Run ``tasks`` (not already in ``out_dir``), write each result there, return all results.

    Returns {task_id: result} in the order of ``tasks``, read back from ``out_dir`` (so
    results of an earlier, interrupted run of the same sweep are included).
    """
    tasks = list(tasks)
    _check(tasks)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob('.*.tmp'):        # left by a process killed while writing
        stale.unlink(missing_ok=True)
    todo = [t for t in tasks if not result_path(out, t.task_id).exists()]
    total = len(tasks)
    done = total - len(todo)
    report = progress or (lambda *a: None)

    def finished(task_id):
        nonlocal done
        done += 1
        report(done, total, task_id)

    if todo and scheduler == SERIAL:
        for t in todo:
            _write(out, t.task_id, execute(t.fn, t.kwargs, t.task_id))
            finished(t.task_id)
    elif todo:
        _run_dask(todo, out, scheduler, workers, finished)
    return {t.task_id: load(out, t.task_id) for t in tasks}


def _run_dask(todo, out, scheduler, workers, on_done) -> None:
    import distributed

    if scheduler == LOCAL:
        n = workers or os.cpu_count() or 1
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           host='127.0.0.1', dashboard_address=None)
        client = distributed.Client(cluster)
    else:
        cluster = None
        try:
            client = distributed.Client(scheduler, timeout='20s')
        except (OSError, TimeoutError, ValueError) as e:
            raise SweepError(f'--scheduler {scheduler!r}: no dask scheduler answers there '
                             f'({e}); give tcp://HOST:PORT of a running scheduler, '
                             f'"{LOCAL}" or "{SERIAL}"') from None
    try:
        futures = {client.submit(execute, t.fn, dict(t.kwargs), t.task_id,
                                 key=f'sweep-{t.task_id}', pure=False): t.task_id
                   for t in todo}
        for fut in distributed.as_completed(futures):
            tid = futures[fut]
            _write(out, tid, fut.result())
            fut.release()
            on_done(tid)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
