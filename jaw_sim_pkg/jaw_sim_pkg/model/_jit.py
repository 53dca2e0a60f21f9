"""
The one place that decides how model kernels are compiled (numba, cached on disk).

numba's on-disk cache only notices changes to the file of the cached function itself, not
to the kernels it calls from other files.  The cache therefore lives in a folder keyed by a
hash of all this package's sources: any edit to any kernel gives a fresh cache.

A kernel whose results must not depend on the process that runs it is compiled by a child
process into an empty folder of its own and installed into that cache (``compiled_by_child``),
so that every process, in every checkout, runs code compiled the same way: on this numba
(0.68.1, llvmlite 0.50) the code a process compiles for itself is not the code it writes to
the cache, and code compiled beside an already warm cache can differ again (see there).
"""

import contextlib
import fcntl
import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import warnings

import numba
from numba.core.caching import UserProvidedCacheLocator

_HERE = pathlib.Path(__file__).parent
_KEY = hashlib.sha256(b''.join(p.read_bytes() for p in sorted(_HERE.glob('*.py')))).hexdigest()
_ROOT = pathlib.Path(os.environ.get('XDG_CACHE_HOME', pathlib.Path.home() / '.cache'))
# the child of ``compiled_by_child`` compiles into an empty folder of its own (this variable)
CACHE_DIR_ENV = 'JAW_SIM_NUMBA_CACHE_DIR'
numba.config.CACHE_DIR = (os.environ.get(CACHE_DIR_ENV)
                          or str(_ROOT / 'jaw_sim_pkg' / 'numba' / _KEY[:16]))

njit = numba.njit(cache=True, nogil=True, error_model='numpy')
njit_parallel = numba.njit(cache=True, nogil=True, parallel=True, error_model='numpy')
njit_inline = numba.njit(cache=True, nogil=True, error_model='numpy', inline='always')


# set in the child that ``compiled_by_child`` starts: it compiles in-process, for the cache
CHILD_ENV = 'JAW_SIM_COMPILING_FOR_CACHE'
CHILD_TIMEOUT_S = 1800


def marker(name: str, py_file) -> pathlib.Path:
    """
    Return the file that says ``name`` is compiled into the cache for ``py_file``'s folder.

    numba keeps the cache of each source folder, by its absolute path, in a folder of its
    own (``UserProvidedCacheLocator``): another checkout of the same sources shares the
    folder keyed by their hash but not numba's folder inside it, so the marker lives there.
    """
    sub = UserProvidedCacheLocator.get_suitable_cache_subpath(str(py_file))
    return pathlib.Path(numba.config.CACHE_DIR) / sub / f'{name}.ready'


def compiled_by_child(name: str, statement: str, py_file) -> bool:
    """
    Have a kernel in numba's cache, compiled by a child process if it is not there yet.

    Why: the SIMD kernel (``simd._run``) that a process compiled for itself ran about 2 x
    slower than the same kernel loaded from the cache by the next process (206 against 105
    ms for 144 trials), and, with its fastmath flags (contraction to FMA and reciprocals:
    each alone does it), gave other numbers: 191 242 of 443 548 output values differed, by
    up to 9e-10, enough to change the finder's verdict on a borderline set (a compound
    variant set: `unexplained` in the process that compiled, `missing_physics` in every
    later one).  Loaded from the cache, the numbers are the same in every process, whoever
    wrote the cache (2026-12-22).  So the first process to need the kernel has a child run
    ``statement`` (which compiles it, in the same environment) and then loads it.

    The child compiles into an empty folder of its own (``CACHE_DIR_ENV``), whose files are
    then installed into the cache, each replaced atomically: a kernel from a cache with
    another compile history gave other numbers again (the SIMD kernel of the cache written
    on 2026-12-22 at 01:44, for the same sources, turned a finder test's set into
    `missing_physics` with a wrong name; three cold compiles, one in another checkout, agree
    with each other and give `unexplained`; which history made the odd one was not found).
    A marker ``<name>.ready`` in numba's folder for ``py_file`` (``marker``) says the kernel
    is there; a lock file makes concurrent first processes wait for one child.

    Returns whether the kernel now comes from the cache; False (with a warning) when the
    child failed or the cache folder cannot be written, and the caller compiles in-process
    as before.  In the child itself, and with ``NUMBA_DISABLE_JIT``, returns True at once.
    """
    if os.environ.get(CHILD_ENV) or numba.config.DISABLE_JIT:
        return True
    folder = pathlib.Path(numba.config.CACHE_DIR)
    ready = marker(name, py_file)
    if ready.exists():
        return True
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _locked(folder / f'{name}.lock'):
            if ready.exists():        # another process's child compiled it meanwhile
                return True
            private = pathlib.Path(tempfile.mkdtemp(prefix=f'.{name}-child-', dir=folder))
            try:
                r = subprocess.run([sys.executable, '-c', statement], capture_output=True,
                                   text=True, timeout=CHILD_TIMEOUT_S,
                                   env={**os.environ, CHILD_ENV: name,
                                        CACHE_DIR_ENV: str(private)})
                if r.returncode != 0:
                    last = (r.stderr.strip().splitlines() or ['no output'])[-1]
                    warnings.warn(f'{name}: compiling into the cache in a child process '
                                  f'failed ({last}); compiled in this process instead',
                                  RuntimeWarning, stacklevel=2)
                    return False
                _install(private, folder)
            finally:
                shutil.rmtree(private, ignore_errors=True)
            ready.parent.mkdir(parents=True, exist_ok=True)
            ready.write_text(statement + '\n')
            return True
    except (OSError, subprocess.SubprocessError) as e:
        warnings.warn(f'{name}: numba\'s cache folder {folder} cannot be used ({e}); '
                      f'compiled in this process instead', RuntimeWarning, stacklevel=2)
        return False


def _install(private: pathlib.Path, folder: pathlib.Path) -> None:
    """Copy every file the child wrote into the cache, each replaced atomically."""
    for src in sorted(p for p in private.rglob('*') if p.is_file()):
        dest = folder / src.relative_to(private)
        dest.parent.mkdir(parents=True, exist_ok=True)
        part = dest.with_name(f'{dest.name}.{os.getpid()}.part')
        shutil.copyfile(src, part)
        os.replace(part, dest)


@contextlib.contextmanager
def _locked(path: pathlib.Path):
    """Hold an exclusive lock on ``path`` (created if missing) for the block."""
    with open(path, 'a') as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
