"""
The SIMD kernel's numbers do not depend on which process compiled it (``_jit.compiled_by_child``).

Measured 2026-12-22: with a cold numba cache, the process that compiled the SIMD kernel for
itself gave 191 242 of 443 548 output values different (by up to 9e-10) from every later
process, which loads it from the cache, and ran about 2 x slower; a borderline finder set
changed its verdict between the two.  Now the first process has a child compile the kernel
into the cache and loads it from there like every other process.  The child compiles into an
empty folder of its own, so the code does not depend on what the cache held before, and each
checkout (numba keeps a folder per source path) gets its own child: a second checkout that
shares the cache computes the same numbers.
"""

import os
import shutil
import subprocess
import sys
import warnings

import pathlib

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
print(hashlib.sha256(data.tobytes()).hexdigest(), bool(simd._run.stats.cache_misses),
      simd.__file__)
'''


def _batch(cache_home, checkout=None):
    env = {**os.environ, 'XDG_CACHE_HOME': str(cache_home)}
    env.pop(_jit.CHILD_ENV, None)
    env.pop(_jit.CACHE_DIR_ENV, None)
    if checkout is not None:
        env['PYTHONPATH'] = os.pathsep.join([str(checkout), env.get('PYTHONPATH', '')])
    r = subprocess.run([sys.executable, '-c', BATCH], capture_output=True, text=True, env=env,
                       timeout=1100)
    assert r.returncode == 0, r.stderr[-2000:]
    digest, compiled_here, source = r.stdout.split()
    return digest, compiled_here == 'True', source


def test_every_process_and_checkout_on_one_cache_computes_the_same(tmp_path):
    """A cold cache: the first process, a later one, and one in another checkout agree."""
    cache = tmp_path / 'cache'
    first, first_compiled, _ = _batch(cache)
    second, second_compiled, _ = _batch(cache)
    assert first == second
    assert not first_compiled and not second_compiled     # both ran the cached kernel
    assert len(list(cache.glob('jaw_sim_pkg/numba/*/model_*/simd_run.ready'))) == 1
    assert not list(cache.glob('jaw_sim_pkg/numba/*/.simd_run-child-*'))   # cleaned up
    # the same sources at another path: the cache folder keyed by their hash is shared,
    # numba's folder inside it is not (the marker of the first checkout does not cover it)
    other = tmp_path / 'checkout'
    shutil.copytree(pathlib.Path(_jit.__file__).parents[1], other / 'jaw_sim_pkg',
                    ignore=shutil.ignore_patterns('__pycache__'))
    third, third_compiled, source = _batch(cache, other)
    assert source.startswith(str(other)), source
    assert third == first and not third_compiled
    assert len(list(cache.glob('jaw_sim_pkg/numba/*/model_*/simd_run.ready'))) == 2


def test_a_child_that_fails_leaves_no_marker_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(tmp_path))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match=r'failed \(no compiler here\)'):
        assert not _jit.compiled_by_child('probe', 'raise SystemExit("no compiler here")',
                                          __file__)
    assert not _jit.marker('probe', __file__).exists()
    assert not list(tmp_path.glob('.probe-child-*'))      # its private folder is gone


def test_a_cache_folder_that_cannot_be_written_is_said_once_and_not_fatal(tmp_path, monkeypatch):
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(blocker / 'numba'))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match='cannot be used'):
        assert not _jit.compiled_by_child('probe', 'pass', __file__)


def test_a_marker_is_trusted_and_the_child_compiles_for_itself(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(tmp_path))
    monkeypatch.delenv(_jit.CHILD_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        ready = _jit.marker('probe', __file__)
        # compiles: a child that writes one file into its own folder, which is installed
        write = ('import os, pathlib; pathlib.Path(os.environ["%s"], "sub", "f.nbi")'
                 '.parent.mkdir(); pathlib.Path(os.environ["%s"], "sub", "f.nbi")'
                 '.write_text("x")' % (_jit.CACHE_DIR_ENV, _jit.CACHE_DIR_ENV))
        assert _jit.compiled_by_child('probe', write, __file__)
        assert ready.read_text().strip() == write and ready.parent.parent == tmp_path
        assert (tmp_path / 'sub' / 'f.nbi').read_text() == 'x'
        assert _jit.compiled_by_child('probe', 'raise SystemExit(1)', __file__)   # marker
        monkeypatch.setenv(_jit.CHILD_ENV, 'probe')
        ready.unlink()
        assert _jit.compiled_by_child('probe', 'raise SystemExit(1)', __file__)   # the child
    assert not ready.exists()
