"""
The interface of a candidate mechanism: physics the paper's model left out.

A mechanism is a model extension with parameters, bounds, a physiological range, a
plain-language description and a literature pointer.  It acts on the simulation in one or
both of two ways:

* ``apply`` sets slots of the parameter vector (the built-in mechanisms: every slot of kind
  'mechanism' in ``model.parameters`` is zero in the paper's model);
* ``tables`` returns time tables from the release on (an external force on the mandible, in
  N, opening positive; multipliers of the closer and opener recruitment), which the kernel
  interpolates.  This is the hook for plug-in mechanisms written by users.

A plug-in is a Python file that defines a subclass of ``Mechanism`` (or a module-level
``MECHANISM`` instance); ``load_plugin(path)`` imports it.
"""

from __future__ import annotations

import abc
import dataclasses
import importlib.util
import pathlib

import numpy as np

from ..model import layout as L
from ..model.parameters import INDEX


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
    summary: str = ''          # what the model left out, in one sentence
    description: str = ''      # plain-language physiology
    literature: str = ''
    parameters: tuple = ()     # MechanismParameter, the first is the effect's size
    fixed: dict = {}           # registry slots set alongside (e.g. a time constant)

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

    def describe(self) -> str:
        pars = ', '.join(f'{p.name} [{p.lower:g}-{p.upper:g} {p.unit}]' for p in self.parameters)
        return f'{self.name}: {self.summary} Parameters: {pars}. Literature: {self.literature}'


TABLE_DT_S = 5e-4   # s between plug-in table entries (TABLE_LEN of them: 80 ms)


def table_times() -> np.ndarray:
    """Return the times [s from release] at which plug-in tables are sampled."""
    return np.arange(L.TABLE_LEN) * TABLE_DT_S


def fill_tables(aux: np.ndarray, tables: dict) -> None:
    """Write a mechanism's tables into a trial's auxiliary vector (layout.TABLE_*)."""
    n = L.TABLE_LEN
    aux[L.HAS_TABLES] = 1.0
    aux[L.TABLE_DT_S] = TABLE_DT_S
    for key, start, default in (('force_n', L.TABLE_FORCE, 0.0),
                                ('closer_gain', L.TABLE_CLOSER_GAIN, 1.0),
                                ('opener_gain', L.TABLE_OPENER_GAIN, 1.0)):
        vals = tables.get(key)
        aux[start:start + n] = default if vals is None else np.broadcast_to(vals, (n,))


class PluginError(ValueError):
    """A plug-in mechanism file that cannot be used."""


def load_plugin(path) -> Mechanism:
    """Import a user-written mechanism from a Python file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise PluginError(f'mechanism file {path} does not exist')
    spec = importlib.util.spec_from_file_location(f'jaw_plugin_{path.stem}', path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # a user's file: report, never crash with its traceback
        raise PluginError(f'mechanism file {path} failed to import: {type(e).__name__}: {e}')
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
    return mech
