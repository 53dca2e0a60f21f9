"""
The hooked kernel's on-disk cache (issue 12: a plug-in costs no more than a built-in).

Every hooked copy of the kernel has the same bytecode; only the hook frozen in as a global
differs, which numba's own cache key does not see.  The cache is keyed by a fingerprint of
the hook and the kernel: hooks that differ only in a global constant get other entries
(and other results), a second process loads the kernel without compiling it, and the
loaded kernel computes what the compiled one did, bit for bit.

Two hooked compiles in all (some 15 s each), each in a fresh interpreter whose hooked cache
is a temporary folder (``numba.config.CACHE_DIR`` set after the import, so the plain
kernels still load from the user's cache).
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest

from jaw_sim_pkg.model import fibre, hook_cache, integrator, state_hook

HOOK = '''
GAIN = {gain}


def hook(t_s, y, m, q, out):
    """A force on the mandible [N], opening: GAIN q[0] after the release."""
    if t_s > 0.0:
        out[0] = GAIN * q[0]
'''

# one process (argv: hooked cache folder, tag of the saved trials, hook files): import the
# hook files as a plug-in is (not importable by name), run one hooked trial per file, report
# numba's cache counters and save the trials.  numba names machine code by module, qualname
# and a per-process counter; with the plain kernel compiled first, the counter restarts at
# the same number for each file, so the second process's first hook (module hook_0, like
# the first process's) gets the names the cached kernel's functions have: the worst case
# for linking a loaded kernel.
CHILD = '''
import importlib.util, itertools, json, sys
import numba, numpy as np
from numba.core.bytecode import FunctionIdentity
from jaw_sim_pkg.model import Condition, state_hook
from jaw_sim_pkg.model.simulate import simulate_batch
numba.config.CACHE_DIR = sys.argv[1]          # the hooked cache only (plain ones are bound)
COND = Condition(100.0, 0.0335, 0.0037)
simulate_batch([COND], n_sub=2, kernel='scalar')   # the kernel's own functions, compiled
report = []
for path in sys.argv[3:]:
    spec = importlib.util.spec_from_file_location('hook_' + str(len(report)), path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    hook = numba.njit(nogil=True, error_model='numpy')(mod.hook)
    FunctionIdentity._unique_ids = itertools.count(10 ** 6)
    tr = simulate_batch([COND], n_sub=2, state_hook=hook, hook_q=np.array([[3.0]]))[0]
    run = state_hook.kernels(hook)[0]
    g_int = run.py_func.__globals__['advance'].py_func.__globals__
    g_dyn = g_int['evaluate_into'].py_func.__globals__
    copies = ([g_dyn[n] for n in state_hook._DYNAMICS]
              + [g_int[n] for n in state_hook._INTEGRATOR])
    np.save(path + '.' + sys.argv[2] + '.npy', tr.data)
    report.append(dict(hits=sum(run.stats.cache_hits.values()),
                       misses=sum(run.stats.cache_misses.values()),
                       cache_path=run.stats.cache_path,
                       copies_compiled=sum(len(c.overloads) for c in copies),
                       n_copies=len(copies)))
print(json.dumps(report))
'''


def _module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope='module')
def hooks(tmp_path_factory):
    """Three hook files: gain 1.0, gain 2.0, and gain 1.0 again at another path."""
    d = tmp_path_factory.mktemp('hooks')
    paths = {}
    for name, gain in (('one', 1.0), ('two', 2.0), ('one_again', 1.0)):
        paths[name] = d / f'{name}.py'
        paths[name].write_text(HOOK.format(gain=gain))
    return paths


def _jitted(path, name):
    return numba.njit(nogil=True, error_model='numpy')(_module(path, name).hook)


def _kernel(hook):
    """The hooked ``_run`` for ``hook``, built afresh (not compiled: nothing is called)."""
    state_hook._KERNELS.pop(id(hook), None)
    return state_hook.kernels(hook)[0]


def test_hooks_that_differ_only_in_a_global_constant_have_other_cache_entries(hooks):
    one, two = _jitted(hooks['one'], 'h_one'), _jitted(hooks['two'], 'h_two')
    again = _jitted(hooks['one_again'], 'h_again')
    assert one.py_func.__code__.co_code == two.py_func.__code__.co_code
    k_one, k_two, k_again = _kernel(one), _kernel(two), _kernel(again)
    # numba's own key sees the same function: the same code, no closure
    assert k_one.py_func.__code__ is k_two.py_func.__code__ and k_one.py_func.__closure__ is None
    assert all(hook_cache.is_cached(k) for k in (k_one, k_two, k_again))
    fp = {name: hook_cache.fingerprint(k)
          for name, k in (('one', k_one), ('two', k_two), ('again', k_again))}
    assert fp['one'] != fp['two']
    assert fp['one'] == fp['again']          # the same behaviour, wherever its file is
    sig = (numba.float64,)
    codegen = k_one.targetctx.codegen()
    assert k_one._cache._index_key(sig, codegen) != k_two._cache._index_key(sig, codegen)
    assert k_one._cache._cache_file._index_path != k_two._cache._cache_file._index_path


def test_the_fingerprint_follows_module_attributes_closures_and_combined_hooks(tmp_path):
    cfg = tmp_path / 'cfg.py'
    cfg.write_text('GAIN = 1.0\n')
    mod = _module(cfg, 'hook_cfg')

    def via_module(t_s, y, m, q, out):
        out[0] = mod.GAIN * q[0]

    def closure(gain):
        def hook(t_s, y, m, q, out):
            out[0] = gain * q[0]
        return numba.njit(hook)

    def fp(hook):
        return hook_cache.fingerprint(numba.njit(hook) if not hasattr(hook, 'py_func')
                                      else hook)

    before = fp(via_module)
    mod.GAIN = 2.0
    assert fp(via_module) != before
    assert fp(closure(1.0)) != fp(closure(2.0))
    a, b = closure(1.0), closure(2.0)
    assert fp(state_hook.combine([a, b], (1, 1))) != fp(state_hook.combine([a, a], (1, 1)))
    assert fp(state_hook.combine([a, b], (1, 1))) != fp(state_hook.combine([a, b], (2, 0)))


def test_the_fingerprint_follows_the_kernel_the_hook_is_compiled_into(hooks, monkeypatch):
    """A copied kernel function's global and a callee's (in fibre.py) change the key."""
    base = hook_cache.fingerprint(_kernel(_jitted(hooks['one'], 'h_k0')))
    assert hook_cache.fingerprint(_kernel(_jitted(hooks['one'], 'h_k1'))) == base
    monkeypatch.setattr(integrator, '_NEWTON_MAXITER', integrator._NEWTON_MAXITER + 1)
    assert hook_cache.fingerprint(_kernel(_jitted(hooks['one'], 'h_k2'))) != base
    monkeypatch.undo()
    monkeypatch.setattr(fibre, '_GH_X', tuple(1.01 * x for x in fibre._GH_X))
    assert hook_cache.fingerprint(_kernel(_jitted(hooks['one'], 'h_k3'))) != base


def test_a_hook_that_cannot_be_fingerprinted_compiles_in_memory_only():
    py = state_hook.python_hook(lambda t_s, y, m, q, out: None)
    assert not hook_cache.is_cached(_kernel(py))
    with pytest.raises(hook_cache.Unfingerprintable, match='object mode'):
        hook_cache.fingerprint(py)
    table = {'gain': 1.0}

    def unknown(t_s, y, m, q, out):
        out[0] = table['gain']

    h = numba.njit(unknown)
    assert 'table: an object of unknown behaviour' in hook_cache.attach(_kernel(h))
    assert not hook_cache.is_cached(_kernel(h))


def _child(cache_dir, tag, *paths):
    env = dict(os.environ, PYTHONHASHSEED='0')      # the same compile order in each process
    out = subprocess.run([sys.executable, '-c', textwrap.dedent(CHILD), str(cache_dir), tag,
                          *map(str, paths)], capture_output=True, text=True, timeout=110,
                         env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _trial(path, tag):
    return np.load(f'{path}.{tag}.npy')


@pytest.fixture(scope='module')
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('numba_hooked')


@pytest.fixture(scope='module')
def first(hooks, cache_dir):
    """A fresh process with an empty hooked cache: gain 1.0 (compiled, saved)."""
    return _child(cache_dir, 'first', hooks['one'])


@pytest.fixture(scope='module')
def second(first, hooks, cache_dir):
    """A second fresh process: gain 2.0 (a new entry), then gain 1.0 (the first's)."""
    return _child(cache_dir, 'second', hooks['two'], hooks['one'])


def test_the_first_process_compiles_the_hooked_kernel_and_saves_it(first, cache_dir):
    (one,) = first
    assert (one['hits'], one['misses']) == (0, 1)
    assert one['cache_path'].startswith(str(cache_dir))
    assert one['n_copies'] == 8 and one['copies_compiled'] > 0    # (inlined ones are not)
    saved = sorted(p.name for p in cache_dir.rglob('*_run_hooked*.nbi'))
    assert len(saved) == 1, saved


def test_a_second_process_loads_it_and_a_hook_with_another_constant_does_not(
        second, hooks, cache_dir):
    two, one = second
    # gain 2.0 has the same bytecode as the cached gain 1.0: it must not load its kernel
    assert (two['hits'], two['misses']) == (0, 1)
    # gain 1.0 loads, and none of the kernel's copies compiles
    assert (one['hits'], one['misses']) == (1, 0)
    assert one['n_copies'] == 8 and one['copies_compiled'] == 0
    assert len(list(cache_dir.rglob('*_run_hooked*.nbi'))) == 2
    # twice the opening force on the mandible: a slower closure, a later impact (more rows)
    a, b = _trial(hooks['one'], 'second'), _trial(hooks['two'], 'second')
    assert b.shape[0] > a.shape[0]


def test_the_loaded_kernel_computes_what_the_compiled_one_did_bit_for_bit(
        first, second, hooks):
    """The first process's trial (compiled in memory) and the second's (loaded)."""
    compiled, loaded = _trial(hooks['one'], 'first'), _trial(hooks['one'], 'second')
    assert np.array_equal(compiled, loaded)
