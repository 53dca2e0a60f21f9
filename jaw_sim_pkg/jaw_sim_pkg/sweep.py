"""
Sweeps of seeded tasks on dask distributed, a local cluster of processes, or serially.

The one engine of the project's sweeps (``experiment``, ``bench/finder_power.py``, the
reconstruction's restarts).  A sweep is a list of ``Task`` (an id, a function, its keyword
arguments).  Each task's result is stored under its id as soon as it completes, on the
client (so the output folder needs no file system shared with the workers), atomically (a
temporary file renamed), so:

* results are identical to a serial run: a task's randomness comes from its own arguments
  (pass the seed there), and before each task numpy's and Python's global generators are
  seeded from the task id, so no result depends on which worker ran it or what ran before;
* a worker lost mid-sweep loses nothing: dask reschedules the tasks it held on the other
  workers (``distributed.scheduler.allowed-failures``, 3 by default), the client stores each
  task once, when its first result arrives, and a kill never leaves a partial file;
* a sweep run again skips the tasks whose result is stored (resume).

API::

    from jaw_sim_pkg import sweep
    parser = argparse.ArgumentParser()
    sweep.add_scheduler_argument(parser)          # --scheduler ADDRESS|local|none, --workers N
    args = parser.parse_args()
    tasks = [sweep.Task(f'set-{s:04d}', run_set, {'seed': s, 'magnitude': 0.5})
             for s in range(20)]
    results = sweep.run(tasks, 'out/power', scheduler=args.scheduler, workers=args.workers)
    results['set-0003']                            # what run_set(seed=3, magnitude=0.5) returned

    with sweep.Engine(args.scheduler, args.workers) as engine:   # one cluster, several sweeps
        first = engine.run(tasks, 'out/a')
        ...

``scheduler``: ``local`` (default) starts a ``distributed.LocalCluster`` of ``workers``
processes (default 2, one thread each) on 127.0.0.1; ``none`` runs the tasks one after the
other in this process (for debugging: tracebacks as usual); anything else is the address of
a running scheduler (``tcp://HOST:8786``), see the README, "Sweeps on Dask".  A bad address
raises ``SweepError`` (one sentence; the executables print it and exit with 2).

Where results go: a folder (one ``<task id>.pkl`` each, ``PickleStore``) or any object with
``prepare()``, ``has(task_id)``, ``save(task_id, result)`` and ``load(task_id)`` (the
experiment's bags and index, ``tools/experiment.py``).  Progress: a tqdm bar of completed
tasks on stderr, or ``progress(done, total, task_id)`` after each completed task.  The
function of a task must be importable on the workers or defined in a module that the
client registers with ``cloudpickle.register_pickle_by_value`` (a script's functions in
``__main__`` travel by value anyway).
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
import uuid
from typing import Any, Callable, Mapping

import numpy as np
from tqdm import tqdm

from .blas_threads import one_blas_thread

SUFFIX = '.pkl'
LOCAL = 'local'
SERIAL = 'none'
DEFAULT_WORKERS = 2
CONNECT_TIMEOUT_S = 10.0
BAR = 'bar'                  # progress=BAR: a tqdm bar of completed tasks on stderr
_ID = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]*\Z')
# what distributed accepts as a scheduler address: [protocol://]host:port
_ADDRESS = re.compile(r'((tcp|tls|ws|wss|ucx|inproc)://)?(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9_.-]+)'
                      r':[0-9]{1,5}\Z')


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
        '--workers', type=_positive_int, default=DEFAULT_WORKERS, metavar='N',
        help=f'worker processes of the local cluster (default {DEFAULT_WORKERS})')


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f'--workers {text!r}: a positive integer is allowed')
    return n


def check_scheduler(scheduler: str) -> None:
    """Raise SweepError unless ``scheduler`` is local, none or a [tcp://]HOST:PORT address."""
    if scheduler in (LOCAL, SERIAL) or (isinstance(scheduler, str)
                                        and _ADDRESS.match(scheduler)):
        return
    raise SweepError(f'--scheduler {scheduler!r} is not allowed: give tcp://HOST:PORT of a '
                     f'running dask scheduler, "{LOCAL}" (a cluster on this machine) or '
                     f'"{SERIAL}" (serially)')


def task_seed(task_id: str) -> int:
    """Return the seed of numpy's and Python's global generators for this task (32 bit)."""
    return int.from_bytes(hashlib.sha256(task_id.encode()).digest()[:4], 'little')


def result_path(out_dir, task_id: str) -> pathlib.Path:
    """Return where the result of ``task_id`` is stored in ``out_dir``."""
    return pathlib.Path(out_dir) / f'{task_id}{SUFFIX}'


WORKER_THREADS_ENV = 'JAW_SWEEP_NUMBA_THREADS'   # numba threads per task on a local worker


def _limit_numba_threads() -> None:
    """
    On a local cluster's worker: numba's threads for this task, from ``WORKER_THREADS_ENV``.

    Not through NUMBA_NUM_THREADS: dask applies a worker's environment after the process
    has started, and a spawned worker re-imports the main script first, so numba has read
    its thread count by then; the variable changed under it made the next compile in the
    worker fail ("Cannot set NUMBA_NUM_THREADS ... once the threads have been launched").
    ``numba.set_num_threads`` holds for the calling thread, the one that runs the task.
    """
    threads = os.environ.get(WORKER_THREADS_ENV)
    if threads:
        import numba
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def execute(fn, kwargs, task_id):
    """
    Run one task with the global generators seeded from its id (what a worker runs).

    BLAS on one thread, as dask's workers have it, so the serial run's rounding is theirs.
    """
    _limit_numba_threads()
    seed = task_seed(task_id)
    np.random.seed(seed)
    random.seed(seed)
    with one_blas_thread():
        return fn(**kwargs)


def ship_by_value(module) -> None:
    """
    Let the workers run tasks defined in ``module`` though they cannot import it.

    For scripts outside the package (bench/): cloudpickle sends such a module's functions
    with their code instead of by name.  ``__main__`` travels by value anyway.
    """
    if module.__name__ == '__main__':
        return
    try:
        import cloudpickle      # local: it comes with dask, which a serial sweep lacks
    except ImportError:        # no dask here: only serial sweeps, nothing is pickled
        return
    cloudpickle.register_pickle_by_value(module)


def _pickled(task: Task) -> bytes:
    """Return the task's function and arguments, by cloudpickle (which honours ship_by_value)."""
    # distributed would try plain pickle first: by name, so a module shipped by value
    # would have to be importable on the workers after all
    import cloudpickle          # local: it comes with dask (see ship_by_value)
    return cloudpickle.dumps((task.fn, dict(task.kwargs)), protocol=pickle.HIGHEST_PROTOCOL)


def _execute_pickled(payload: bytes, task_id: str):
    """Run one task sent by ``_pickled`` (what a worker runs)."""
    fn, kwargs = pickle.loads(payload)
    return execute(fn, kwargs, task_id)


def write_atomic(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder, then renamed."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


class PickleStore:
    """A sweep's results as one pickle per task id in a folder."""

    def __init__(self, out_dir):
        self.out = pathlib.Path(out_dir)

    def prepare(self) -> None:
        """Create the folder; remove temporary files a kill left while writing."""
        self.out.mkdir(parents=True, exist_ok=True)
        for stale in self.out.glob('.*.tmp'):
            stale.unlink(missing_ok=True)

    def has(self, task_id: str) -> bool:
        """Return whether the result of ``task_id`` is stored."""
        return result_path(self.out, task_id).exists()

    def save(self, task_id: str, result) -> None:
        """Store one result atomically."""
        write_atomic(result_path(self.out, task_id),
                     pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))

    def load(self, task_id: str):
        """Return the stored result of ``task_id``."""
        return load(self.out, task_id)


def load(out_dir, task_id: str):
    """Return the stored result of ``task_id`` in the folder ``out_dir``."""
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


def say(done: int, total: int, task_id: str) -> None:
    """Progress as one line on stderr per completed task (``progress=sweep.say``)."""
    print(f'sweep: {done}/{total} tasks done ({task_id})', file=sys.stderr, flush=True)


class Engine:
    """
    Where the tasks run: a connected client (local cluster or scheduler) or this process.

    Use as a context manager; entering connects to a scheduler, so a bad address fails
    before any work; the local cluster starts with the first sweep that has tasks to run.
    ``run`` may be called several times.
    """

    def __init__(self, scheduler: str = LOCAL, workers: int | None = None):
        check_scheduler(scheduler)
        self.scheduler = scheduler
        self.workers = workers or DEFAULT_WORKERS
        self.client = None
        self.cluster = None

    def __enter__(self) -> 'Engine':
        if self.scheduler in (SERIAL, LOCAL):
            return self            # the local cluster starts when a sweep has work for it
        import distributed         # local: dask is heavy (~1 s), and serial sweeps need none
        try:
            self.client = distributed.Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as e:
            reason = str(e).split('\n')[0][:160] or type(e).__name__
            raise SweepError(f'--scheduler {self.scheduler!r}: no dask scheduler answers '
                             f'there ({reason}); give tcp://HOST:PORT of a running '
                             f'scheduler, "{LOCAL}" or "{SERIAL}"') from None
        return self

    def _start_local(self) -> None:
        import distributed         # local: heavy, see __enter__
        # the cores shared out: numba's threads per worker, so n workers do not
        # oversubscribe the machine (results do not depend on the thread count)
        threads = max(1, (os.cpu_count() or 1) // self.workers)
        self.cluster = distributed.LocalCluster(
            n_workers=self.workers, threads_per_worker=1, processes=True, host='127.0.0.1',
            dashboard_address=None,
            env={WORKER_THREADS_ENV: str(threads), 'OMP_NUM_THREADS': '1'})
        self.client = distributed.Client(self.cluster)

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def run(self, tasks, out, progress=BAR, desc: str = 'sweep') -> dict:
        """
        Run ``tasks`` not yet stored in ``out`` (a folder or a store), return all results.

        Returns {task_id: result} in the order of ``tasks``, read back from the store (so
        results of an earlier, interrupted run of the same sweep are included).
        """
        tasks = list(tasks)
        _check(tasks)
        store = out if hasattr(out, 'save') else PickleStore(out)
        store.prepare()
        todo = [t for t in tasks if not store.has(t.task_id)]
        total = len(tasks)
        done = total - len(todo)
        bar = None
        if progress == BAR:
            bar = tqdm(total=total, initial=done, unit='task', desc=desc, file=sys.stderr,
                       dynamic_ncols=True, disable=not todo)
            report = lambda d, n, tid: (bar.set_postfix_str(tid, refresh=False),  # noqa: E731
                                        bar.update(1))
        else:
            report = progress or (lambda *a: None)

        def finished(task_id, result):
            nonlocal done
            store.save(task_id, result)
            done += 1
            report(done, total, task_id)

        try:
            if todo and self.scheduler == LOCAL and self.client is None:
                self._start_local()
            if todo and self.client is None:
                for t in todo:
                    finished(t.task_id, execute(t.fn, t.kwargs, t.task_id))
            elif todo:
                self._run_dask(todo, finished)
        finally:
            if bar is not None:
                bar.close()
        return {t.task_id: store.load(t.task_id) for t in tasks}

    def _run_dask(self, todo, finished) -> None:
        import distributed         # local: heavy, see Engine.__enter__
        # keys unique to this run: two sweeps on one scheduler never share a task
        run_key = uuid.uuid4().hex[:12]
        futures = {self.client.submit(_execute_pickled, _pickled(t), t.task_id,
                                      key=f'sweep-{run_key}-{t.task_id}', pure=False): t.task_id
                   for t in todo}
        try:
            for fut in distributed.as_completed(futures):
                finished(futures[fut], fut.result())
                fut.release()
        finally:
            # an error stops the sweep: what is still queued is not left running
            self.client.cancel(list(futures))


def run(tasks, out, *, scheduler: str = LOCAL, workers: int | None = None,
        progress=BAR, desc: str = 'sweep') -> dict:
    """Run ``tasks`` on a new ``Engine(scheduler, workers)``; see ``Engine.run``."""
    with Engine(scheduler, workers) as engine:
        return engine.run(tasks, out, progress=progress, desc=desc)
