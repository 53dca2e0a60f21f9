"""
The finder and sweep tasks hold BLAS to one thread (``jaw_sim_pkg.blas_threads``), so their
answers do not depend on the core count: a dask worker (started with OPENBLAS_NUM_THREADS=1)
and a serial run, or ``diagnose DIR`` on a 2-core and a 64-core machine, round alike."""

import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_info

from jaw_sim_pkg import sweep
from jaw_sim_pkg.diagnosis import explain

# J^T J and J^T r of a Jacobian of the finder's shape (20 000 residuals x 25 parameters)
_PRODUCT = """
import hashlib, sys
import numpy as np
from jaw_sim_pkg.blas_threads import one_blas_thread
rng = np.random.default_rng(0)
jac, r = rng.normal(size=(20000, 25)), rng.normal(size=20000)
def digest():
    return hashlib.sha256((jac.T @ jac).tobytes() + (jac.T @ r).tobytes()).hexdigest()
if sys.argv[1] == 'held':
    with one_blas_thread():
        print(digest())
else:
    print(digest())
"""


def _digest(blas_threads: int, held: bool) -> str:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(blas_threads))
    out = subprocess.run([sys.executable, '-c', _PRODUCT, 'held' if held else 'free'],
                         env=env, capture_output=True, text=True, timeout=60, check=True)
    return out.stdout.strip()


def _blas_threads() -> list[int]:
    return [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']


def test_a_two_thread_process_held_to_one_blas_thread_rounds_as_a_one_thread_process():
    one = _digest(1, held=False)
    two = _digest(2, held=False)
    if one == two:
        pytest.skip('this BLAS rounds the product alike on 1 and 2 threads (fewer than 2 '
                    'cores?): nothing for the hold to remove here')
    assert _digest(2, held=True) == one


def test_diagnose_runs_on_one_blas_thread_and_gives_the_threads_back(monkeypatch):
    seen = []
    monkeypatch.setattr(explain, '_diagnose', lambda *a: seen.append(_blas_threads()))
    before = _blas_threads()
    explain.diagnose([])
    assert seen and all(n == 1 for n in seen[0]), seen
    assert _blas_threads() == before


def test_a_sweep_task_runs_on_one_blas_thread_serially_as_on_a_worker():
    result = sweep.execute(_blas_threads, {}, 'task-0001')
    assert result and all(n == 1 for n in result), result
