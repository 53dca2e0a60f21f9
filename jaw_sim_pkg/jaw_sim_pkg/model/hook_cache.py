"""
The on-disk cache of a hooked kernel (``state_hook.kernels``): keyed by what the hook does.

numba's own cache key is (signature, codegen, sha256 of the function's bytecode and closure
cells): it does not see globals.  Every hooked copy of ``simulate._run`` has the same
qualname and bytecode and differs only in the hook frozen in as a global, so numba's
``cache=True`` on the copies would load one hook's kernel for another (a silent wrong
answer).  ``HookedCache`` is numba's ``FunctionCache`` with a ``fingerprint`` of the
compiled function added to its index key.

``fingerprint(disp)`` is a sha256 over the numba dispatcher ``disp`` and everything its
compiled code can depend on, walked from its Python function:

* code objects: bytecode, constants (nested code objects recursively), names, argument
  counts and flags (not the file name or line numbers);
* the function's defaults, closure cells, and the value of every global its code names
  (``co_names``, nested code included) and of every such name on a module it reads
  (``L.N_AUX``), recursively;
* other numba dispatchers it calls (the ``combine``d hook's hooks, every kernel function
  the hooked copies call, in any file): their options and their functions, as above;
* numbers and strings by value, numpy arrays and scalars by dtype, shape and bytes, tuples
  (named ones with their field names) and enums item by item; numpy, numba and standard
  library modules, functions and classes by name (with numba's, numpy's and Python's
  versions in the header).

So the key changes with the hook's code or numbers and with every kernel function the
copies compile in (dynamics, integrator, simulate and what they call; their bytecode and
constants stand for their source): a kernel edit invalidates the hooked caches.  (The cache
folder itself is also keyed by the hash of the model's sources, ``_jit``.)  Globals are
read when the kernel is built, as numba reads them when it compiles; a module global
changed at run time after a function that reads it compiled is not seen (nor by numba's
own caches).  Anything else a global refers to, a plain Python function (object mode, as
``state_hook.python_hook``'s) and code that names ``objmode`` cannot be fingerprinted
safely: ``fingerprint`` raises ``Unfingerprintable`` and ``attach`` leaves that kernel
compiled in memory only (once per process, as before).

Two things numba's cache does not do for such copies, done here: the hook-specific
functions are renamed with the fingerprint (``attach``: numba links a loaded library's
callees by name, and the names would otherwise repeat across hooks), and a plug-in's
functions, from a file numba cannot import by module name, get their globals back on
loading (``_rebuild_env``).  Loading needs no compile of the other copies: the cached
library of ``_run`` holds the code of everything it calls.
"""

from __future__ import annotations

import builtins
import enum
import hashlib
import pickle
import platform
import sys
import types
import warnings

import numba
from numba.core import caching, dispatcher, environment, utils
import numpy as np

FORMAT = 1      # the fingerprint's own version: raise it when the walk changes

# modules (and their objects) fingerprinted by name: their behaviour is their version's
_LIBRARIES = frozenset({'numpy', 'numba', 'builtins'}) | frozenset(sys.stdlib_module_names)
_SCALARS = (type(None), bool, int, str, bytes)


class Unfingerprintable(Exception):
    """A kernel refers to an object whose behaviour a fingerprint cannot capture."""


def is_library(module_name) -> bool:
    """Tell whether a module is numpy, numba or the standard library (fingerprinted by name)."""
    return isinstance(module_name, str) and module_name.partition('.')[0] in _LIBRARIES


def names(code) -> frozenset:
    """All names ``code`` and its nested code objects read (globals and attributes)."""
    out = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= names(c)
    return frozenset(out)


class _Walker:
    """One fingerprint: a sha256 fed with length-prefixed tokens along a walk."""

    def __init__(self):
        self._hash = hashlib.sha256()
        self._seen = {}      # id -> its number in the walk (a revisit is a reference)
        self._alive = []     # keep walked objects alive, so their ids stay theirs
        self._where = []     # the global names leading to the object being walked

    def digest(self) -> str:
        return self._hash.hexdigest()

    def put(self, *parts) -> None:
        for part in parts:
            b = part if isinstance(part, bytes) else repr(part).encode()
            self._hash.update(len(b).to_bytes(8, 'little') + b)

    def _revisit(self, key) -> bool:
        if key in self._seen:
            self.put('ref', self._seen[key])
            return True
        self._seen[key] = len(self._seen)
        return False

    def _refuse(self, obj, why: str):
        where = '.'.join(self._where) or '?'
        raise Unfingerprintable(f'{where}: {why} ({type(obj).__module__}.'
                                f'{type(obj).__qualname__})')

    def add(self, obj, names=frozenset()) -> None:
        """Feed ``obj``; ``names``: what the code that refers to it reads (for a module)."""
        if isinstance(obj, enum.Enum):
            self.put('enum', type(obj).__module__, type(obj).__qualname__, obj.name)
            self.add(obj.value)
        elif type(obj) in _SCALARS:
            self.put('scalar', type(obj).__name__, obj)
        elif type(obj) is float:
            self.put('float', obj.hex())
        elif type(obj) is complex:
            self.put('complex', obj.real.hex(), obj.imag.hex())
        elif isinstance(obj, np.ndarray):
            self.put('array', obj.dtype.descr, obj.shape, obj.strides,
                     obj.flags.c_contiguous, obj.flags.f_contiguous, obj.tobytes(order='A'))
        elif isinstance(obj, np.generic):
            self.put('npscalar', obj.dtype.descr, obj.tobytes())
        elif isinstance(obj, (tuple, list)):
            self._sequence(obj)
        elif isinstance(obj, (frozenset, set)):
            if not all(type(x) in _SCALARS + (float, complex) for x in obj):
                self._refuse(obj, 'a set of objects other than numbers and strings')
            self.put('set', type(obj).__name__, sorted(repr(x) for x in obj))
        elif isinstance(obj, types.ModuleType):
            self._module(obj, names)
        elif isinstance(obj, dispatcher.Dispatcher):
            self._dispatcher(obj)
        elif isinstance(obj, types.CodeType):
            self._code(obj)
        elif isinstance(obj, numba.core.types.Type):
            self.put('numba_type', str(obj))
        elif isinstance(obj, type):
            self._class(obj)
        elif isinstance(obj, (types.FunctionType, types.BuiltinFunctionType, np.ufunc)):
            if not is_library(getattr(obj, '__module__', None)):
                self._refuse(obj, 'a plain Python function (object mode)')
            self.put('library', obj.__module__, getattr(obj, '__qualname__', obj.__name__))
        else:
            self._refuse(obj, 'an object of unknown behaviour')

    def _named(self, kind, name: str, value, names) -> None:
        """Feed ``value`` reached by ``name`` (tagged ``kind`` unless None), for refusals."""
        if kind is not None:
            self.put(kind, name)
        self._where.append(name)
        self.add(value, names)
        self._where.pop()

    def _sequence(self, obj) -> None:
        cls = type(obj)
        self.put('sequence', cls.__module__, cls.__qualname__, getattr(cls, '_fields', ()),
                 len(obj))
        for x in obj:
            self.add(x)

    def _class(self, cls) -> None:
        if is_library(cls.__module__):
            self.put('library', cls.__module__, cls.__qualname__)
        elif issubclass(cls, enum.Enum):
            self.put('enum_class', cls.__module__, cls.__qualname__)
            for member in cls:
                self.add(member)
        elif issubclass(cls, tuple) and hasattr(cls, '_fields'):
            self.put('namedtuple', cls.__module__, cls.__qualname__, cls._fields)
            self.add(tuple(cls._field_defaults.items()))
        else:
            self._refuse(cls, 'a class')

    def _module(self, mod, names) -> None:
        if is_library(mod.__name__):
            self.put('library_module', mod.__name__)
            return
        if self._revisit((id(mod), names)):
            return
        self._alive.append(mod)
        self.put('module', mod.__name__)
        attrs = vars(mod)
        for name in sorted(names):
            if name in attrs:
                self._named('attribute', name, attrs[name], names)

    def _dispatcher(self, disp) -> None:
        if self._revisit(id(disp)):
            return
        self._alive.append(disp)
        opts = sorted((k, v) for k, v in disp.targetoptions.items() if k != 'cache')
        self.put('dispatcher', type(disp).__qualname__, opts, sorted(disp.locals.items()))
        self._function(disp.py_func)

    def _code(self, code) -> None:
        self.put('code', code.co_code, code.co_argcount, code.co_posonlyargcount,
                 code.co_kwonlyargcount, code.co_flags, code.co_names, code.co_varnames,
                 code.co_freevars, code.co_cellvars, getattr(code, 'co_exceptiontable', b''),
                 len(code.co_consts))
        for c in code.co_consts:
            self.add(c)

    def _function(self, fn) -> None:
        code = fn.__code__
        read = names(code)
        if 'objmode' in read:
            self._refuse(fn, 'object mode code')
        self.put('function', fn.__name__)
        self._code(code)
        self.add(fn.__defaults__)
        self.add(tuple(sorted((fn.__kwdefaults__ or {}).items())))
        for name, cell in zip(code.co_freevars, fn.__closure__ or ()):
            try:
                value = cell.cell_contents
            except ValueError:          # an empty cell
                self.put('empty_cell')
            else:
                self._named(None, name, value, read)
        glb = fn.__globals__
        for name in sorted(read):
            if name in glb:
                self._named('global', name, glb[name], read)
            elif hasattr(builtins, name):
                self.put('builtin', name)


def fingerprint(disp) -> str:
    """
    Return the sha256 (hex) of the numba dispatcher ``disp`` and all its code depends on.

    Raises Unfingerprintable (naming the global) for what cannot be fingerprinted safely.
    """
    w = _Walker()
    w.put('jaw_sim_pkg hooked kernel', FORMAT, numba.__version__, np.__version__,
          sys.version, platform.machine())
    w.add(disp)
    return w.digest()


def _rebuild_env(modname, consts, env_name):
    """
    Rebuild an environment as numba does, also for a function of a module it cannot import.

    A plug-in file's module is not importable by name: numba gives its functions the
    globals of its stand-in module ``<dynamic>`` when it compiles them, and so does this
    when it loads them (numba's own would fail to import ``<dynamic>``).
    """
    if modname != utils._dynamic_modname:
        return environment._rebuild_env(modname, consts, env_name)
    env = environment.lookup_environment(env_name)
    if env is None:
        env = environment.Environment(utils._dynamic_module.__dict__)
        env.consts[:] = consts
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
    return env


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if (module, name) == ('numba.core.environment', '_rebuild_env'):
            return _rebuild_env
        return super().find_class(module, name)


class _CacheFile(caching.IndexDataCacheFile):
    """numba's index and data files, loading plug-in functions' environments too."""

    def _load_data(self, name):
        with open(self._data_path(name), 'rb') as f:
            return _Unpickler(f).load()


class HookedCache(caching.FunctionCache):
    """
    numba's ``FunctionCache`` whose index key (and file name) holds ``fingerprint``.

    An entry that fails to load (a warning says why) is compiled again, as without a cache.
    """

    def __init__(self, py_func, fingerprint: str):
        self._fingerprint = fingerprint
        super().__init__(py_func)
        self._cache_file = _CacheFile(self._cache_path, self._impl.filename_base,
                                      self._impl.locator.get_source_stamp())

    def _index_key(self, sig, codegen):
        return super()._index_key(sig, codegen) + (self._fingerprint,)

    def _load_overload(self, sig, target_context):
        try:
            return super()._load_overload(sig, target_context)
        except Exception as e:  # a cache that cannot be read is a miss, never an error
            warnings.warn(f'hooked kernel not loaded from {self._cache_path} '
                          f'({type(e).__name__}: {e}); compiling it', numba.NumbaWarning)
            return None


def attach(disp, copies=()) -> str:
    """
    Give the dispatcher ``disp`` a ``HookedCache`` (as ``cache=True`` would numba's).

    ``copies``: the fresh numba functions compiled into ``disp`` whose names other
    kernels' share (``disp`` among them): each gets the fingerprint's first 16 hex digits
    appended to its qualname, before anything compiles.  numba names a function's machine
    code by module, qualname and a per-process counter, and links a cached library's
    callees by those names: without this, a kernel loaded in a process that compiled
    another hook's (same names, same counter) would run the other's code.  The cache files
    are named by ``disp``'s qualname, so each fingerprint has its own.

    Returns '' when it has one, else why not (it then compiles in memory only).
    """
    try:
        fp = fingerprint(disp)
    except Unfingerprintable as e:
        return str(e)
    for c in copies:
        c.py_func.__qualname__ = c.__qualname__ = f'{c.py_func.__qualname__}_{fp[:16]}'
    try:
        disp._cache = HookedCache(disp.py_func, fp)    # what Dispatcher.enable_caching sets
    except RuntimeError as e:                           # no writable cache folder
        return str(e)
    return ''


def is_cached(disp) -> bool:
    """Tell whether ``disp`` has a ``HookedCache`` (its compiled code is saved and loaded)."""
    return isinstance(getattr(disp, '_cache', None), HookedCache)
