"""
The SIMD kernel's numbers do not depend on which process compiled it (``_jit.compiled_by_child``).

Measured 2026-12-22: with a cold numba cache, the process that compiled the SIMD kernel for
itself gave 191 242 of 443 548 output values different (by up to 9e-10) from every later
process, which loads it from the cache, and ran about 2 x slower; a borderline finder set
changed its verdict between the two.  Now the first process has a child compile the kernel
into the cache and loads it from there like every other process.
"""

import os
import subprocess
import sys
import warnings

import numba
import pytest

from jaw_sim_pkg.model import _jit

pytestmark = pytest.mark.timeout(1200)

# one process: a batch of perturbed trials on the SIMD kernel; its digest, and whether this
# process compiled the kernel itself
BATCH = '''
import hashlib, numpy as np
from jaw_sim_pkg.model import simulate_batch, defaults, simd
from jaw_sim_pkg.model.conditions import experiment_grid
conds = list(experiment_grid())
P = np.tile(defaults(), (len(conds), 1))
P *= 1 + 0.01 * np.random.default_rng(1).standard_normal(P.shape)
out = simulate_batch(conds, P, t_max_s=0.05, kernel='simd')
data = np.concatenate([np.asarray(t.data).ravel() for t in out])
print(hashlib.sha256(data.tobytes()).hexdigest(), bool(simd._run.stats.cache_misses))
'''


def _batch(cache_home):
    env = {**os.environ, 'XDG_CACHE_HOME': str(cache_home)}
    env.pop(_jit.CHILD_ENV, None)
    r = subprocess.run([sys.executable, '-c', BATCH], capture_output=True, text=True, env=env,
                       timeout=1100)
    assert r.returncode == 0, r.stderr[-2000:]
    digest, compiled_here = r.stdout.split()
    return digest, compiled_here == 'True'


def test_the_first_process_on_a_cold_cache_computes_what_every_later_one_does(tmp_path):
    first, first_compiled = _batch(tmp_path)
    second, second_compiled = _batch(tmp_path)
    assert first == second
    assert not first_compiled and not second_compiled     # both ran the cached kernel
    assert list(tmp_path.glob('jaw_sim_pkg/numba/*/simd_run.ready'))


def test_a_child_that_fails_leaves_no_marker_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(tmp_path))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match=r'failed \(no compiler here\)'):
        assert not _jit.compiled_by_child('probe', 'raise SystemExit("no compiler here")')
    assert not (tmp_path / 'probe.ready').exists()


def test_a_cache_folder_that_cannot_be_written_is_said_once_and_not_fatal(tmp_path, monkeypatch):
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(blocker / 'numba'))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match='cannot be used'):
        assert not _jit.compiled_by_child('probe', 'pass')


def test_a_marker_is_trusted_and_the_child_compiles_for_itself(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(tmp_path))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert _jit.compiled_by_child('probe', 'pass')     # compiles: a child that does nothing
        assert (tmp_path / 'probe.ready').read_text().strip() == 'pass'
        assert _jit.compiled_by_child('probe', 'raise SystemExit(1)')   # marker: no child
        monkeypatch.setenv(_jit.CHILD_ENV, 'probe')
        (tmp_path / 'probe.ready').unlink()
        assert _jit.compiled_by_child('probe', 'raise SystemExit(1)')   # in the child: at once
    assert not (tmp_path / 'probe.ready').exists()
