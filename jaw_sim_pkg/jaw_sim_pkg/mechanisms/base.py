"""
The interface of a candidate mechanism: physics the paper's model left out.

A mechanism is a model extension with parameters, bounds, a physiological range, a
plain-language description and a literature pointer.  It acts on the simulation in one or
both of two ways:

* ``apply`` sets slots of the parameter vector (the built-in mechanisms: every slot of kind
  'mechanism' in ``model.parameters`` is zero in the paper's model);
* ``tables`` returns time tables from the release on (an external force on the mandible, in
  N, opening positive; multipliers of the closer and opener recruitment), which the kernel
  interpolates.  This is the simplest hook for plug-in mechanisms written by users.

Plug-ins may also see the model state (``state_hook``, compiled into the kernel, acting in the
hold too), transform the recorded signals (``sensor``) and vary per trial (``hook_values``);
``hooks`` checks and runs them.

A plug-in is a Python file that defines a subclass of ``Mechanism`` (or a module-level
``MECHANISM`` instance); ``load_plugin(path)`` imports it.
"""

from __future__ import annotations

import abc
import dataclasses
import importlib.util
import math
import pathlib
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from ..model import Condition, layout as L
from ..model.parameters import INDEX, REGISTRY, defaults


@dataclasses.dataclass(frozen=True)
class MechanismParameter:
    """One parameter of a mechanism (SI units)."""

    name: str                       # a registry slot for built-ins, any name for plug-ins
    unit: str
    lower: float                    # fitting bounds
    upper: float
    physiological: tuple            # (low, high): the range synthesis draws magnitudes from
    description: str = ''

    def at_magnitude(self, magnitude: float) -> float:
        """Value at a fraction ``magnitude`` (0..1) of the physiological range."""
        lo, hi = self.physiological
        return lo + float(magnitude) * (hi - lo)


class Mechanism(abc.ABC):
    """A candidate mechanism.  Subclasses set the class attributes and may override hooks."""

    name: str = ''
    kind: str = 'physiology'   # 'physiology' | 'model-form' | 'calibration' (see KINDS)
    summary: str = ''          # what the model left out, in one sentence
    description: str = ''      # plain-language physiology
    literature: str = ''
    parameters: tuple = ()     # MechanismParameter, the first is the effect's size
    # registry slots set alongside (e.g. a time constant); read-only, never shared mutably
    fixed: Mapping[str, float] = MappingProxyType({})
    # True: the parameters are registry slots the mechanism sets (the library's mechanisms);
    # a plug-in parameter named like a registry slot is refused unless this says so
    sets_registry: bool = False

    def __init_subclass__(cls, **kwargs):
        """Check every concrete subclass when it is defined, the library's included."""
        super().__init_subclass__(**kwargs)
        cls.fixed = MappingProxyType(dict(cls.fixed))     # read-only, one per class
        if cls.__dict__.get('name') or cls.__dict__.get('parameters'):
            check_class(cls)

    def null_values(self, params: np.ndarray) -> dict | None:
        """
        Values at which this mechanism changes nothing in ``params``, or None if unknown.

        A mechanism of registry slots is null at the slots' values in ``params`` (for the
        library's physiological mechanisms: zero, their "off"); a fit started there nests the
        model it extends exactly.
        """
        out = {}
        for q in self.parameters:
            if q.name not in INDEX:
                return None
            out[q.name] = float(np.clip(params[INDEX[q.name]], q.lower, q.upper))
        return out

    def defaults(self) -> dict:
        """Parameter values to start a fit from: the middle of the physiological range."""
        return {p.name: p.at_magnitude(0.5) for p in self.parameters}

    def values_at_magnitude(self, magnitude: float) -> dict:
        """Hidden values for synthesis: the size parameter at ``magnitude``, others mid-range."""
        vals = self.defaults()
        first = self.parameters[0]
        vals[first.name] = first.at_magnitude(magnitude)
        return vals

    def apply(self, params: np.ndarray, values: dict) -> np.ndarray:
        """Return a copy of ``params`` with this mechanism switched on at ``values``."""
        out = np.array(params, dtype=np.float64, copy=True)
        for name, v in {**self.fixed, **values}.items():
            if name in INDEX:
                out[..., INDEX[name]] = v
        return out

    def tables(self, values: dict, condition, t_s: np.ndarray):
        """
        Return time tables from the release (``t_s``), or None.

        A dict with any of force_n, closer_gain, opener_gain; None when the mechanism acts
        through ``apply`` only.
        """
        return None

    # --- hooks that see the state, the sensors and the trial (contracts: examples/README.md)
    # state_hook(t_s, y, m, q, out): forces and recruitment multipliers from the model state,
    # during the hold and after the release (model.state_hook); a plain function (module level
    # or staticmethod), compiled with numba when the mechanism is loaded
    state_hook = None
    state_outputs: tuple = ()        # what state_hook writes: names of model.state_hook.OUTPUTS
    compile_state_hook: bool = True  # False: run state_hook as plain Python (10-100x slower)
    # per-trial randomness: True, the finder predicts the mechanism as the mean of
    # ``hooks.DRAWS`` trials drawn with seeded generators; False, from one call with trial
    # and rng None; None (default), True if ``hook_values`` or ``sensor`` draws from its rng
    stochastic: bool | None = None
    # the sensors record the calibration trials too (the bar released with no subject), so
    # ``sensor`` transforms them as well, with the fixture's condition (its preload as
    # ``fstart_n``, the reference mouth opening, its travel); False for a hook that stands
    # for something the subject does to the recording
    sensor_in_calibration: bool = True

    def hook_values(self, values: dict, condition, trial=None, rng=None):
        """
        Return the numbers ``state_hook`` reads as ``q`` (a 1-D float array).

        Default: the parameter values in declaration order.  ``trial`` (the trial's index) and
        ``rng`` (a numpy Generator seeded for that trial and this mechanism) are given in
        synthesis, and in the finder's draws of a stochastic mechanism (``stochastic``); a
        mechanism that is not is predicted from one call with both None (return the mean
        behaviour there).
        """
        return np.array([values[q.name] for q in self.parameters], dtype=np.float64)

    def sensor(self, values: dict, condition, t_s, force_n, position_m, trial=None, rng=None):
        """
        Return what the sensors report of the recorded signals, or None (ideal).

        ``t_s`` [s from release], ``force_n`` [N] and ``position_m`` [m] are one trial's
        samples after the device's own sensor model; return a dict with ``force_n`` and/or
        ``position_m`` (same shape).  ``trial`` and ``rng`` as in ``hook_values``.
        """
        return None

    def describe(self) -> str:
        pars = ', '.join(f'{p.name} [{p.lower:g}-{p.upper:g} {p.unit}]' for p in self.parameters)
        return f'{self.name}: {self.summary} Parameters: {pars}. Literature: {self.literature}'


# what a candidate stands for in a report: a physiological effect the paper left out, another
# constitutive law than the paper's (model-form), or a device or sensor constant (calibration)
KINDS = ('physiology', 'model-form', 'calibration')

TABLE_DT_S = 5e-4   # s between plug-in table entries (TABLE_LEN of them: 80 ms)


def table_times() -> np.ndarray:
    """Return the times [s from release] at which plug-in tables are sampled."""
    return np.arange(L.TABLE_LEN) * TABLE_DT_S


def fill_tables(aux: np.ndarray, tables: dict) -> None:
    """Write a mechanism's tables into a trial's auxiliary vector (layout.TABLE_*)."""
    n = L.TABLE_LEN
    aux[L.HAS_TABLES] = 1.0
    aux[L.TABLE_DT_S] = TABLE_DT_S
    for key, start, default in TABLE_KEYS:
        vals = tables.get(key)
        aux[start:start + n] = default if vals is None else np.broadcast_to(vals, (n,))


# table key, first aux slot, value where a table is not given
TABLE_KEYS = (('force_n', L.TABLE_FORCE, 0.0), ('closer_gain', L.TABLE_CLOSER_GAIN, 1.0),
              ('opener_gain', L.TABLE_OPENER_GAIN, 1.0))


class PluginError(ValueError):
    """A mechanism that cannot be used; the message names it, the field and the problem."""


def check_class(cls) -> None:
    """Raise PluginError for a mechanism class that breaks the contract (static checks)."""
    who = f'mechanism {getattr(cls, "name", "") or cls.__name__}'
    if not isinstance(cls.name, str) or not cls.name.isidentifier():
        raise PluginError(f'{who}: name must be an identifier (got {cls.name!r})')
    if cls.kind not in KINDS:
        raise PluginError(f'{who}: kind {cls.kind!r} is not one of {", ".join(KINDS)}')
    pars = cls.parameters
    if not isinstance(pars, tuple) or not pars or not all(
            isinstance(q, MechanismParameter) for q in pars):
        raise PluginError(f'{who}: parameters must be a non-empty tuple of MechanismParameter')
    names = [q.name for q in pars]
    if len(set(names)) != len(names):
        raise PluginError(f'{who}: parameter names repeat ({", ".join(names)})')
    for q in pars:
        at = f'{who}, parameter {q.name}'
        if not (math.isfinite(q.lower) and math.isfinite(q.upper) and q.lower < q.upper):
            raise PluginError(f'{at}: bounds [{q.lower:g}, {q.upper:g}] are inverted, empty or '
                              'not finite; lower < upper is required')
        lo, hi = q.physiological
        if not (q.lower <= lo <= hi <= q.upper):
            raise PluginError(f'{at}: physiological range ({lo:g}, {hi:g}) must lie inside the '
                              f'bounds [{q.lower:g}, {q.upper:g}] with low <= high')
        if q.name in INDEX:
            if not cls.sets_registry:
                raise PluginError(f'{at}: the name is a model parameter (registry slot) and '
                                  'would overwrite it; rename it, or declare sets_registry = '
                                  'True if the mechanism means to set that slot')
            reg = REGISTRY[q.name]
            if cls.__module__.startswith(__name__.rsplit('.', 1)[0]) and (
                    q.lower, q.upper) != (reg.lower, reg.upper):
                raise PluginError(f'{at}: bounds [{q.lower:g}, {q.upper:g}] differ from the '
                                  f'registry slot\'s [{reg.lower:g}, {reg.upper:g}]; use '
                                  'registry_parameter')
    for k in cls.fixed:
        if k not in INDEX:
            raise PluginError(f'{who}: fixed names {k!r}, which is no registry slot')
    from .hooks import check_hook_class     # local: hooks imports this module
    check_hook_class(cls, who)


def registry_parameter(name: str, physiological: tuple,
                       description: str = '') -> MechanismParameter:
    """
    Return a mechanism parameter that is the registry slot ``name``.

    Its unit and fitting bounds are the slot's (``model.parameters.REGISTRY``, never typed
    again); ``physiological`` (low, high) is the range synthesis draws from, inside them, and
    ``description`` defaults to the slot's.  The library's mechanisms declare their parameters
    this way (with ``sets_registry = True``); a plug-in may too.
    """
    reg = REGISTRY.get(name)
    if reg is None:
        raise PluginError(f'registry_parameter: {name!r} is no registry slot (see '
                          'jaw_sim_pkg/model/parameters.py)')
    return MechanismParameter(name, reg.unit, reg.lower, reg.upper, physiological,
                              description or reg.description)


def probe(mech: Mechanism, where: str = '') -> None:
    """
    Call a mechanism's hooks once at mid-range values and check what they return.

    Raises PluginError naming the mechanism, the hook and the problem: an exception inside a
    hook, an unknown table key, a table of the wrong shape, NaN or infinite values.
    """
    who = f'{where}mechanism {mech.name}'
    values = mech.defaults()
    try:
        p = mech.apply(defaults(), values)
    except Exception as e:  # a user's code: report it, never its traceback
        raise PluginError(f'{who}: apply raised {type(e).__name__}: {e}') from None
    if np.shape(p) != defaults().shape or not np.all(np.isfinite(p)):
        raise PluginError(f'{who}: apply must return a finite parameter vector of '
                          f'{defaults().size} values')
    cond = Condition(100.0, 0.0335, 0.0037)
    check_tables(mech, values, cond, table_times(), who)
    from .hooks import probe_hooks     # local: hooks imports this module
    probe_hooks(mech, values, cond, who)


def check_tables(mech: Mechanism, values: dict, condition, t_s, who: str = '') -> dict | None:
    """Return ``mech.tables(...)`` checked (PluginError naming the key and the problem)."""
    who = who or f'mechanism {mech.name}'
    try:
        tables = mech.tables(values, condition, t_s)
    except Exception as e:  # a user's code: report it, never its traceback
        raise PluginError(f'{who}: tables raised {type(e).__name__}: {e} (condition '
                          f'{condition.label})') from None
    if tables is None:
        return None
    if not isinstance(tables, dict):
        raise PluginError(f'{who}: tables must return a dict or None, not '
                          f'{type(tables).__name__}')
    known = [k for k, _, _ in TABLE_KEYS]
    out = {}
    for key, v in tables.items():
        if key not in known:
            raise PluginError(f'{who}: tables returned the unknown key {key!r}; known: '
                              f'{", ".join(known)}')
        arr = np.asarray(v, dtype=np.float64)
        try:
            arr = np.broadcast_to(arr, t_s.shape)
        except ValueError:
            raise PluginError(f'{who}: table {key!r} has shape {arr.shape}; it must be a '
                              f'scalar or one value per time ({t_s.size})') from None
        if not np.all(np.isfinite(arr)):
            raise PluginError(f'{who}: table {key!r} has NaN or infinite values (condition '
                              f'{condition.label})')
        out[key] = arr
    return out


def load_plugin(path, taken=()) -> Mechanism:
    """
    Import a user-written mechanism from a Python file, checked before any fit starts.

    ``taken``: names already in use (the library's are always taken).  Every problem is one
    PluginError that names the file, the mechanism and what is wrong.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise PluginError(f'mechanism file {path} does not exist')
    spec = importlib.util.spec_from_file_location(f'jaw_plugin_{path.stem}', path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except PluginError as e:   # the class broke the contract when it was defined
        raise PluginError(f'mechanism file {path}: {e}') from None
    except Exception as e:  # a user's file: report, never crash with its traceback
        raise PluginError(f'mechanism file {path} failed to import: {type(e).__name__}: '
                          f'{e}') from None
    mech = getattr(module, 'MECHANISM', None)
    if mech is None:
        classes = [v for v in vars(module).values() if isinstance(v, type)
                   and issubclass(v, Mechanism) and v is not Mechanism
                   and v.__module__ == module.__name__]
        if len(classes) != 1:
            raise PluginError(f'mechanism file {path} must define one Mechanism subclass or a '
                              f'MECHANISM instance (found {len(classes)} subclasses)')
        mech = classes[0]()
    if not isinstance(mech, Mechanism) or not mech.name or not mech.parameters:
        raise PluginError(f'mechanism file {path}: the mechanism needs a name and at least one '
                          'parameter')
    from . import LIBRARY     # local: the package imports this module first
    if mech.name in LIBRARY or mech.name in set(taken):
        raise PluginError(f'mechanism file {path}: the name {mech.name!r} is taken (by the '
                          f'{"library" if mech.name in LIBRARY else "plug-in given before"}); '
                          'choose another')
    probe(mech, f'mechanism file {path}: ')
    return mech
