"""
A plug-in's state hook compiled into the scalar kernel: forces and recruitment from the state.

The hook is a function with this fixed signature, compiled with numba (nopython mode):

    hook(t_s, y, m, q, out) -> None

* ``t_s`` float, s from the release: negative during the hold (the hold is integrated when a
  hook is present, so what the hook does there becomes the held state at the release);
* ``y`` the state, ``layout`` order (read only): mandible position and velocity, lower-bar
  position and velocity, closer fibre length and velocity, opener fibre length and velocity
  (m, m/s; positions from the static bite, positive closing; fibres lengthening positive);
* ``m`` the muscles, ``M_SLOTS`` order (read only): closer sheet length [m], its lengthening
  velocity [m/s], the closers' force [N] (in the sheet), the same three for the openers, the
  bite force in the tooth suspension [N], and the closer and opener fibre lengths of the
  static bite [m] (the reference of a stretch);
* ``q`` float64 array: the mechanism's own numbers (``Mechanism.hook_values``: by default its
  parameter values in declaration order; per trial in synthesis);
* ``out`` 4 floats to write (``OUTPUTS`` order), arriving at their defaults (0, 0, 1, 1): a
  force on the mandible [N] and one on the lower bar [N], both opening positive (against the
  closing movement, like Fresistance; the bar's is ignored while the solenoid holds it), and
  multipliers of the closers' and openers' recruitment [1].

How: ``dynamics.evaluate_into`` has the hook's call behind a global switch that is off, and
``simulate._run`` skips the hold behind another.  ``kernels(hook)`` compiles copies of the
kernel's functions with the switches on and the hook in place of the stand-in (numba freezes
globals when it compiles), so the plain kernel is untouched (bit-identical, as fast) and the
hooked one calls the hook directly, as cheap as a built-in law.  The copies compile once per
hook (some 10 s) and are cached on disk (``hook_cache``: numba's cache keyed also by a
fingerprint of the hook and the kernel), so a later process loads them (some 0.03 s; measured
on the hinge example: 10.1-10.4 s to the first hooked trial in the first process, 0.02-0.03
s in the next).  A hook that cannot be fingerprinted (object mode, an unknown global) or that
reaches numba functions through a module or a container compiles in memory, once per hook and
process.  The SIMD kernel has no hooks: a batch with one runs on this scalar kernel.
"""

from __future__ import annotations

import importlib
import types
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from . import dynamics, hook_cache, integrator, layout as L

# the module (the package's ``simulate`` is the function of that name)
simulate = importlib.import_module(__package__ + '.simulate')

M_SLOTS = ('closer_sheet_length_m', 'closer_sheet_velocity_m_s', 'closer_force_n',
           'opener_sheet_length_m', 'opener_sheet_velocity_m_s', 'opener_force_n',
           'bite_force_n', 'closer_fibre_static_m', 'opener_fibre_static_m')
OUTPUTS = ('mandible_force_n', 'bar_force_n', 'closer_gain', 'opener_gain')
OUTPUT_DEFAULTS = (0.0, 0.0, 1.0, 1.0)
assert len(M_SLOTS) == dynamics._HOOK_N_M and dynamics._HOOK_OUT == L.N_AUX + len(M_SLOTS)
assert dynamics._HOOK_Q == dynamics._HOOK_OUT + len(OUTPUTS)


def aux_size(n_q: int) -> int:
    """Length of a hooked trial's auxiliary vector: layout's, the hook's scratch, its q."""
    return dynamics._HOOK_Q + n_q


def set_q(aux: np.ndarray, q) -> None:
    """Write a trial's hook numbers into the tail of its (hooked) auxiliary vector."""
    aux[dynamics._HOOK_Q:] = q


def _copy(disp, glb: dict, suffix: str = '_hooked', closure=None):
    """Return a fresh numba function of ``disp``'s Python body with the globals ``glb``."""
    py = disp.py_func
    fn = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__,
                            py.__closure__ if closure is None else closure)
    fn.__kwdefaults__ = py.__kwdefaults__
    fn.__qualname__ = py.__qualname__ + suffix
    fn.__doc__ = py.__doc__
    opts = {k: v for k, v in disp.targetoptions.items() if k not in ('cache', 'nopython')}
    return numba.njit(**opts)(fn)


class _Unowned(Exception):
    """The hook reaches a numba function its copy cannot point to a copy of."""


def _own(disp, copies: list, memo: dict):
    """
    Return a copy of the hook ``disp`` calling copies of the numba functions it calls.

    The kernel's copies and these are renamed with the fingerprint when the kernel is
    cached (``hook_cache.attach``): a name in a cached library then names one behaviour.
    Raises _Unowned for a numba function reached through a module or a container.
    """
    if id(disp) in memo:
        return memo[id(disp)]
    py = disp.py_func
    names = hook_cache.names(py.__code__)
    glb = dict(py.__globals__)
    cells = tuple(types.CellType() for _ in py.__closure__ or ())
    memo[id(disp)] = new = _copy(disp, glb, '', cells or None)
    copies.append(new)
    for cell, old in zip(cells, py.__closure__ or ()):
        try:
            cell.cell_contents = _owned(old.cell_contents, names, copies, memo)
        except ValueError:          # an empty cell stays empty
            pass
    for name in names & glb.keys():
        glb[name] = _owned(glb[name], names, copies, memo)
    return new


def _calls(value) -> bool:
    """Tell whether ``value`` is (or holds) a numba function or a module of user code."""
    if isinstance(value, (tuple, list)):
        return any(_calls(v) for v in value)
    return isinstance(value, numba.core.dispatcher.Dispatcher) or (
        isinstance(value, types.ModuleType) and not hook_cache.is_library(value.__name__))


def _owned(value, names, copies, memo):
    if isinstance(value, numba.core.dispatcher.Dispatcher):
        return _own(value, copies, memo)
    if isinstance(value, types.ModuleType):
        attrs = vars(value)
        if _calls(value) and any(_calls(attrs[n]) for n in names & attrs.keys()):
            raise _Unowned(value.__name__)
    elif _calls(value):
        raise _Unowned(type(value).__name__)
    return value


_KERNELS: dict = {}
_DYNAMICS = ('apply_state_hook', 'evaluate_into')
_INTEGRATOR = ('f', 'record', 'jacobian', '_solve_collocation', 'radau_step', 'advance')


def kernels(hook):
    """
    Return (run, None): ``simulate._run`` with ``hook`` compiled in.

    The same signature; the hold is integrated, not held.  Batches run it on threads
    (``run_threads``).  Cached on disk when ``hook_cache`` can fingerprint it (then the
    hook, the numba functions it calls and the kernel's copies are fresh copies renamed
    with the fingerprint), else compiled in memory.
    """
    key = id(hook)
    if key in _KERNELS and _KERNELS[key][0] is hook:
        return _KERNELS[key][1]
    copies = []
    try:
        own = _own(hook, copies, {})
    except _Unowned:        # in memory only, the hook as it is
        own, copies = hook, None
    g_dyn = dict(vars(dynamics), _STATE_HOOK=True, _state_hook=own)
    for name in _DYNAMICS:
        g_dyn[name] = _copy(getattr(dynamics, name), g_dyn)
    g_int = dict(vars(integrator), evaluate_into=g_dyn['evaluate_into'])
    for name in _INTEGRATOR:
        g_int[name] = _copy(getattr(integrator, name), g_int)
    g_sim = dict(vars(simulate), _INTEGRATE_HOLD=True, advance=g_int['advance'],
                 record=g_int['record'])
    run = g_sim['_run'] = _copy(simulate._run, g_sim)
    if copies is not None:
        copies += [g_dyn[n] for n in _DYNAMICS] + [g_int[n] for n in _INTEGRATOR] + [run]
        hook_cache.attach(run, copies)
    # no parallel copy of ``_run_batch`` (it would double the compile time): ``run_threads``
    out = (run, None)
    _KERNELS[key] = (hook, out)
    return out


def run_threads(run, P, AUX, Y, dt, n_sub, n_static, after_impact_s, t_max_s, OUT, SUM, order):
    """``simulate._run_batch`` with Python threads over the hooked ``run`` (it drops the GIL)."""
    n_threads = max(1, min(numba.get_num_threads(), len(order)))

    def one(b):
        run(P[b], AUX[b], Y[b], dt, n_sub, n_static, after_impact_s, t_max_s, OUT[b], SUM[b])

    with ThreadPoolExecutor(n_threads) as pool:
        list(pool.map(one, order))


def combine(hooks, sizes):
    """
    One hook of several (each reading its own slice of q): forces add, gains multiply.

    ``sizes``: how many numbers of q each hook reads, in order.
    """
    hooks = list(hooks)
    if len(hooks) == 1:
        return hooks[0]
    lines = ['def combined(t_s, y, m, q, out):']
    start = 0
    for k, (h, n) in enumerate(zip(hooks, sizes)):
        if k:
            lines += [f'    a{k} = out[0]', f'    b{k} = out[1]', f'    c{k} = out[2]',
                      f'    d{k} = out[3]', '    out[0] = 0.0', '    out[1] = 0.0',
                      '    out[2] = 1.0', '    out[3] = 1.0']
        lines.append(f'    h{k}(t_s, y, m, q[{start}:{start + n}], out)')
        if k:
            lines += [f'    out[0] += a{k}', f'    out[1] += b{k}', f'    out[2] *= c{k}',
                      f'    out[3] *= d{k}']
        start += n
    glb = {f'h{k}': h for k, h in enumerate(hooks)}
    exec('\n'.join(lines), glb)     # generated: numba needs each hook as its own global
    return numba.njit(nogil=True, error_model='numpy')(glb['combined'])


def python_hook(fn):
    """
    Wrap a plain Python (numpy) hook for the kernel: each call leaves compiled code.

    The fallback for a hook numba cannot compile; some 10-100 times slower per call than a
    compiled one (every right-hand side evaluation crosses into the interpreter).
    """
    glb = {'numba': numba, '_py': fn}
    exec('def hook(t_s, y, m, q, out):\n'
         '    with numba.objmode():\n'
         '        _py(t_s, y, m, q, out)\n', glb)
    return numba.njit(glb['hook'])
