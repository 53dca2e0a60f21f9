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
hook and process (seconds; not cached on disk).  The SIMD kernel has no hooks: a batch with
one runs on this scalar kernel.
"""

from __future__ import annotations

import importlib
import types
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from . import dynamics, integrator, layout as L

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


def _copy(disp, glb: dict, **override):
    """Return a fresh numba function of ``disp``'s Python body with the globals ``glb``."""
    py = disp.py_func
    fn = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__, py.__closure__)
    fn.__qualname__ = py.__qualname__ + '_hooked'
    fn.__doc__ = py.__doc__
    opts = {k: v for k, v in disp.targetoptions.items() if k not in ('cache', 'nopython')}
    opts.update(override)
    return numba.njit(**opts)(fn)


_KERNELS: dict = {}


def kernels(hook):
    """
    Return (run, None): ``simulate._run`` with ``hook`` compiled in.

    The same signature; the hold is integrated, not held.  Batches run it on threads
    (``run_threads``).
    """
    key = id(hook)
    if key in _KERNELS and _KERNELS[key][0] is hook:
        return _KERNELS[key][1]
    g_dyn = dict(vars(dynamics), _STATE_HOOK=True, _state_hook=hook)
    for name in ('apply_state_hook', 'evaluate_into'):
        g_dyn[name] = _copy(getattr(dynamics, name), g_dyn)
    g_int = dict(vars(integrator), evaluate_into=g_dyn['evaluate_into'])
    for name in ('f', 'record', 'jacobian', '_solve_collocation', 'radau_step',
                 'advance'):
        g_int[name] = _copy(getattr(integrator, name), g_int)
    g_sim = dict(vars(simulate), _INTEGRATE_HOLD=True, advance=g_int['advance'],
                 record=g_int['record'])
    g_sim['_run'] = _copy(simulate._run, g_sim)
    # no parallel copy of ``_run_batch`` (it would double the compile time): ``run_threads``
    out = (g_sim['_run'], None)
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
