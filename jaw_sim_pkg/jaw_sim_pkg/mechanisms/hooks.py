"""
The plug-in hooks that see the state, the sensors and the trial: checked, compiled, combined.

``synth`` and the finder's prediction call the same two functions, so a hidden effect and its
fitted model are one computation:

* ``batch_state_hook``: the mechanisms' state hooks as one compiled hook plus each trial's
  numbers ``q`` (``Mechanism.hook_values``), for ``model.simulate_batch``;
* ``apply_sensors``: the mechanisms' ``sensor`` transformations of a trial's recorded force
  and position, after the device's own sensor model and before the noise.

Per-trial randomness: in synthesis each mechanism's hooks get a numpy Generator seeded by
(set seed, trial index, mechanism position, hook).  The finder predicts condition means: a
mechanism without randomness once per condition with ``trial`` and ``rng`` None; a stochastic
one (``is_stochastic``: declared, or seen drawing from its generator) as the mean of ``DRAWS``
trials per condition, drawn through these same functions with generators of the fixed seed
``DRAWS_SEED`` (common random numbers: the same draws at every evaluation of a fit, so its
chi-square stays a smooth function of the parameters).
Every output is checked (shape, NaN, infinity, exceptions) with one-line ``PluginError``s.
"""

from __future__ import annotations

import inspect

import numba
import numpy as np

from ..model import layout as L
from ..model import state_hook as kernel_hook
from ..model.conditions import Condition
from ..model.equilibrium import static_state
from ..model.parameters import defaults
from ..model.dynamics import evaluate
from .base import Mechanism, PluginError

_STATE, _SENSOR = 0, 1      # which hook a per-trial generator is for
SENSOR_KEYS = ('force_n', 'position_m')
# The finder's draws of a stochastic mechanism: trials per condition, and the seed of their
# generators.  Cost against bias, measured on physiological_tremor.py at 2.5 N (examples/
# README.md): the mean of K draws scatters about the expectation by the trials' spread over
# sqrt(K), and a condition costs K trials.
DRAWS = 16
DRAWS_SEED = 20261220


def raw_state_hook(mech):
    """Return the mechanism's state hook as written (a function or numba dispatcher), or None."""
    fn = inspect.getattr_static(type(mech), 'state_hook', None)
    return fn.__func__ if isinstance(fn, staticmethod) else fn


def has_sensor(mech) -> bool:
    return getattr(type(mech), 'sensor', None) is not _base_sensor()


def in_calibration(mech) -> bool:
    """Tell whether the mechanism's ``sensor`` also acts on calibration trials."""
    return has_sensor(mech) and bool(getattr(mech, 'sensor_in_calibration', True))


def _base_sensor():
    return Mechanism.sensor


def check_hook_class(cls, who: str) -> None:
    """Check the hook attributes statically (called by ``base.check_class``)."""
    if cls.stochastic not in (None, True, False):
        raise PluginError(f'{who}: stochastic must be True, False or None (detected), not '
                          f'{cls.stochastic!r}')
    if not isinstance(getattr(cls, 'sensor_in_calibration', True), bool):
        raise PluginError(f'{who}: sensor_in_calibration must be True or False, not '
                          f'{cls.sensor_in_calibration!r}')
    fn = inspect.getattr_static(cls, 'state_hook', None)
    fn = fn.__func__ if isinstance(fn, staticmethod) else fn
    outs = cls.state_outputs
    if not isinstance(outs, tuple) or not all(isinstance(o, str) for o in outs):
        raise PluginError(f'{who}: state_outputs must be a tuple of names')
    for o in outs:
        if o not in kernel_hook.OUTPUTS:
            raise PluginError(f'{who}: state_outputs names the unknown output {o!r}; known: '
                              f'{", ".join(kernel_hook.OUTPUTS)}')
    if fn is None:
        if outs:
            raise PluginError(f'{who}: state_outputs is set but there is no state_hook')
        return
    if not callable(fn):
        raise PluginError(f'{who}: state_hook must be a function hook(t_s, y, m, q, out)')
    if not outs:
        raise PluginError(f'{who}: state_hook needs state_outputs, the names of the outputs it '
                          f'writes (of {", ".join(kernel_hook.OUTPUTS)})')


_COMPILED: dict = {}


def compiled_state_hook(mech, who: str = ''):
    """Return the mechanism's state hook ready for the kernel (compiled once per class)."""
    fn = raw_state_hook(mech)
    if fn is None:
        return None
    cls = type(mech)
    if cls not in _COMPILED:
        if isinstance(fn, numba.core.dispatcher.Dispatcher):
            _COMPILED[cls] = fn
        elif mech.compile_state_hook:
            _COMPILED[cls] = numba.njit(nogil=True, error_model='numpy')(fn)
        else:
            _COMPILED[cls] = kernel_hook.python_hook(fn)
    return _COMPILED[cls]


def hook_values(mech, values: dict, condition, trial=None, rng=None, who: str = ''):
    """Return the mechanism's hook values checked: a 1-D finite float array."""
    who = who or f'mechanism {mech.name}'
    try:
        q = mech.hook_values(values, condition, trial, rng)
    except Exception as e:  # a user's code: report it, never its traceback
        raise PluginError(f'{who}: hook_values raised {type(e).__name__}: {e} (condition '
                          f'{condition.label})') from None
    try:
        q = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        raise PluginError(f'{who}: hook_values must return numbers (a 1-D array)') from None
    if q.ndim != 1:
        raise PluginError(f'{who}: hook_values returned shape {q.shape}; it must be 1-D')
    if not np.all(np.isfinite(q)):
        raise PluginError(f'{who}: hook_values returned NaN or infinite values (condition '
                          f'{condition.label})')
    return q


def _draws_from(call) -> bool:
    """Return whether ``call(rng)`` draws from the generator it is given."""
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    call(rng)
    return rng.bit_generator.state != before


def is_stochastic(mech, values: dict, condition) -> bool:
    """
    Return whether the finder predicts ``mech`` as the mean of ``DRAWS`` trials.

    ``Mechanism.stochastic`` True or False decides; None (the default): True if its
    ``hook_values`` or ``sensor`` draws from the trial generator it is given (one checked call
    each, at ``values`` and ``condition``).
    """
    declared = getattr(mech, 'stochastic', None)
    if declared is not None:
        return bool(declared)
    if raw_state_hook(mech) is not None and _draws_from(
            lambda g: hook_values(mech, values, condition, 0, g)):
        return True
    if has_sensor(mech):
        t = np.arange(-30, 400) * 1e-4
        f, x = np.full(t.size, float(condition.fstart_n)), np.clip(t, 0.0, None) * 0.2
        return _draws_from(lambda g: check_sensor(mech, values, condition, t, f, x, 0, g))
    return False


def trial_rng(seed, trial, position: int, which: int):
    """Return the Generator of one mechanism's hook in one trial of a set (None: the finder)."""
    if seed is None or trial is None:
        return None
    return np.random.default_rng([int(seed), int(trial), position, which])


_COMBINED: dict = {}


def batch_state_hook(mechs, values: dict, conditions, seed=None):
    """
    Return (hook, q) for ``simulate_batch``, or (None, None) when no mechanism has one.

    ``seed``: the set's seed in synthesis (trial i is the i-th condition, per-trial
    generators); None in the finder (condition means: trial and rng None).
    """
    hooked = [(k, m) for k, m in enumerate(mechs) if raw_state_hook(m) is not None]
    if not hooked:
        return None, None
    rows = []
    for i, c in enumerate(conditions):
        trial = None if seed is None else i
        rows.append([hook_values(m, values, c, trial, trial_rng(seed, trial, k, _STATE))
                     for k, m in hooked])
    sizes = tuple(q.size for q in rows[0])
    for r, c in zip(rows, conditions):
        got = tuple(q.size for q in r)
        if got != sizes:
            m = hooked[[a != b for a, b in zip(got, sizes)].index(True)][1]
            raise PluginError(f'mechanism {m.name}: hook_values returned {got} numbers for '
                              f'condition {c.label} but {sizes} for {conditions[0].label}; '
                              'it must return as many for every trial')
    fns = tuple(compiled_state_hook(m) for _, m in hooked)
    key = (tuple(id(f) for f in fns), sizes)
    if key not in _COMBINED:
        _COMBINED[key] = (fns, kernel_hook.combine(fns, sizes))
    q = np.array([np.concatenate(r) if r else np.zeros(0) for r in rows])
    return _COMBINED[key][1], q


def check_hooked_trials(mechs, trials, converged: bool = False) -> None:
    """
    Raise PluginError when a trial integrated with state hooks holds NaN or infinite values.

    The probe calls see a few states only; this checks every state a fit or a set reached
    (the plain kernel's channels are finite, so a non-finite one comes from a hook).
    ``converged``: also refuse a trial whose integration failed (synthesis: a NaN output
    stops the Newton iterations before it reaches a recorded row).
    """
    names = [m.name for m in mechs if raw_state_hook(m) is not None]
    if not names:
        return
    who = ', '.join(names)
    for tr in trials:
        if not np.all(np.isfinite(tr.data)):
            raise PluginError(f'mechanism {who}: state_hook made the simulation NaN or '
                              f'infinite (condition {tr.condition.label}); its outputs must be '
                              'finite at every state')
        if converged and not tr.converged:
            raise PluginError(f'mechanism {who}: the simulation with its state_hook failed to '
                              f'converge at {tr.t[-1] * 1e3:.1f} ms (condition '
                              f'{tr.condition.label}); are its outputs finite and bounded at '
                              'every state?')


def check_sensor(mech, values, condition, t_s, force_n, position_m, trial=None, rng=None,
                 who: str = ''):
    """Return (force, position) after ``mech.sensor``, checked (PluginError otherwise)."""
    who = who or f'mechanism {mech.name}'
    try:
        out = mech.sensor(values, condition, t_s, force_n.copy(), position_m.copy(), trial, rng)
    except Exception as e:  # a user's code: report it, never its traceback
        raise PluginError(f'{who}: sensor raised {type(e).__name__}: {e} (condition '
                          f'{condition.label})') from None
    if out is None:
        return force_n, position_m
    if not isinstance(out, dict):
        raise PluginError(f'{who}: sensor must return a dict or None, not {type(out).__name__}')
    res = {'force_n': force_n, 'position_m': position_m}
    for key, v in out.items():
        if key not in SENSOR_KEYS:
            raise PluginError(f'{who}: sensor returned the unknown key {key!r}; known: '
                              f'{", ".join(SENSOR_KEYS)}')
        arr = np.asarray(v, dtype=np.float64)
        if arr.shape != np.shape(t_s):
            raise PluginError(f'{who}: sensor {key!r} has shape {arr.shape}; it must have one '
                              f'value per sample {np.shape(t_s)}')
        if not np.all(np.isfinite(arr)):
            raise PluginError(f'{who}: sensor {key!r} has NaN or infinite values (condition '
                              f'{condition.label})')
        res[key] = arr
    return res['force_n'], res['position_m']


def apply_sensors(mechs, values: dict, condition, t_s, force_n, position_m, trial=None,
                  seed=None):
    """Return a trial's (force, position) through every mechanism's ``sensor``, in order."""
    for k, m in enumerate(mechs):
        if has_sensor(m):
            force_n, position_m = check_sensor(m, values, condition, t_s, force_n, position_m,
                                               trial, trial_rng(seed, trial, k, _SENSOR))
    return force_n, position_m


# --- the probe call when loading ---------------------------------------------------------

def _probe_points(condition):
    """(t_s, y, m) at the static bite and in a moving state: what a hook is called with."""
    p = defaults()
    y0, aux = static_state(p, condition)
    moving = y0.copy()
    moving[L.MANDIBLE_POSITION] += 1e-3
    moving[L.LOWER_BAR_POSITION] += 1e-3
    moving[L.MANDIBLE_VELOCITY] = moving[L.LOWER_BAR_VELOCITY] = 0.3
    moving[L.OPENER_FIBRE_LENGTH] += 1e-3
    dy, obs = np.empty(L.N_STATE), np.empty(L.N_CHANNELS)
    out = []
    for t, y in ((-0.003, y0), (0.0, y0), (0.005, moving), (0.03, moving)):
        aux[L.RELEASED] = 1.0 if t > 0.0 else 0.0
        evaluate(t, y, p, aux, dy, obs)
        m = np.array([obs[L.CH[c]] for c in (
            'closer_tendon_length_m', 'closer_tendon_velocity_m_s', 'closer_tendon_force_n',
            'opener_tendon_length_m', 'opener_tendon_velocity_m_s', 'opener_tendon_force_n',
            'f_output_n')] + [aux[L.CLOSER_FIBRE_STATIC], aux[L.OPENER_FIBRE_STATIC]])
        out.append((t, y.copy(), m))
    return out


def _call_hook(fn, t, y, m, q, who, what):
    out = np.array(kernel_hook.OUTPUT_DEFAULTS)
    try:
        fn(t, y.copy(), m.copy(), q.copy(), out)
    except numba.core.errors.NumbaError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise PluginError(f'{who}: state_hook does not compile with numba ({first}); fix it, '
                          'or set compile_state_hook = False to run it as plain Python '
                          '(slower)') from None
    except Exception as e:  # a user's code: report it, never its traceback
        msg = str(e).strip().splitlines()[0] if str(e).strip() else ''
        raise PluginError(f'{who}: state_hook raised {type(e).__name__}: {msg} ({what})') \
            from None
    return out


def probe_state_hook(mech, values, condition, who):
    """Call the state hook as Python and compiled at probe states; check what it writes."""
    fn = raw_state_hook(mech)
    if fn is None:
        return
    py = getattr(fn, 'py_func', fn)
    rng = np.random.default_rng(0)
    for trial, g in ((None, None), (0, rng)):
        q = hook_values(mech, values, condition, trial, g, who)
        for t, y, m in _probe_points(condition):
            what = f'probe call at t = {t * 1e3:g} ms, condition {condition.label}'
            out = _call_hook(py, t, y, m, q, who, what)
            for name, v, d in zip(kernel_hook.OUTPUTS, out, kernel_hook.OUTPUT_DEFAULTS):
                if not np.isfinite(v):
                    raise PluginError(f'{who}: state_hook output {name!r} is NaN or infinite '
                                      f'({what})')
                if name not in mech.state_outputs and v != d:
                    raise PluginError(f'{who}: state_hook wrote {name!r}, which state_outputs '
                                      f'does not declare ({", ".join(mech.state_outputs)})')
                if name.endswith('_gain') and v < 0.0:
                    raise PluginError(f'{who}: state_hook output {name!r} = {v:g} is '
                                      f'negative; a recruitment multiplier must be >= 0 ({what})')
            comp = _call_hook(compiled_state_hook(mech), t, y, m, q, who, what)
            if not np.allclose(comp, out, rtol=1e-9, atol=1e-12):
                raise PluginError(f'{who}: state_hook gives {comp.tolist()} compiled and '
                                  f'{out.tolist()} as Python ({what}); it must be the same '
                                  'function of its arguments')


def probe_sensor(mech, values, condition, who):
    """Call ``sensor`` once on a typical trial's signals and check what it returns."""
    if not has_sensor(mech):
        return
    t = np.arange(-30, 400) * 1e-4
    f = condition.fstart_n * np.exp(-np.maximum(t, 0.0) / 5e-3)
    x = np.clip(t, 0.0, None) * 0.2
    for trial, g in ((None, None), (0, np.random.default_rng(0))):
        check_sensor(mech, values, condition, t, f, x, trial, g, who)


def probe_hooks(mech, values, condition, who):
    """Make the probe calls of the state, per-trial and sensor hooks (``base.probe``)."""
    probe_state_hook(mech, values, condition, who)
    probe_sensor(mech, values, condition, who)


# --- does a state hook act while the bite is held? ---------------------------------------

# times before the release the hook is asked at [s]: the finder's and synthesis's holds
HOLD_PROBE_S = (-9.5e-3, -8e-3, -6e-3, -4e-3, -2e-3, -5e-4, -1e-4)
HOLD_PROBE_DRAWS = 4        # trial generators asked besides the mean behaviour (rng None)
# outputs that act while held: the bar's force does not (the solenoid holds the bar)
_HOLD_OUTPUTS = tuple(i for i, o in enumerate(kernel_hook.OUTPUTS) if o != 'bar_force_n')


def acts_in_hold(mech) -> bool:
    """
    Return whether the mechanism's state hook acts on the mandible or the muscles when held.

    Asked at mid-range values, at the static bite of a typical condition, at
    ``HOLD_PROBE_S`` with and without trial generators.  A hook that acts in the hold moves
    the bite the strain gauge reads before the release away from the muscles' bite the trial
    is released from: the finder then releases each condition from the muscles' bite that
    its held line implies (``refit.release_free``).  Cached on the instance, per
    ``hook_values`` (a test may replace it).
    """
    fn = raw_state_hook(mech)
    if fn is None:
        return False
    hv = mech.hook_values
    key = getattr(hv, '__func__', hv)
    cache = mech.__dict__.setdefault('_acts_in_hold', {})
    if key not in cache:
        py = getattr(fn, 'py_func', fn)
        cond = Condition(70.0, 0.0245, 0.0037)
        _, y, m = _probe_points(cond)[0]
        values = mech.defaults()
        qs = [hook_values(mech, values, cond)] + [
            hook_values(mech, values, cond, i, np.random.default_rng([DRAWS_SEED, i]))
            for i in range(HOLD_PROBE_DRAWS)]
        outs = (_call_hook(py, t, y, m, q, f'mechanism {mech.name}',
                           f'probe call at t = {t * 1e3:g} ms')
                for q in qs for t in HOLD_PROBE_S)
        cache[key] = any(out[i] != kernel_hook.OUTPUT_DEFAULTS[i]
                         for out in outs for i in _HOLD_OUTPUTS)
    return cache[key]
