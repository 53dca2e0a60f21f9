"""
Variant truth models for synthesis: recordings from a model that is *structurally* not ours.

A real rig and a real subject differ from the registry's model in constants nobody tuned and in
constitutive laws: another tendon law, a damped tooth suspension, other device and end-stop
constants, another Vmax-recruitment relation, tendon rest lengths or masses off by some per
cent, another strain-gauge amplifier.  ``synth --variant NAME[=VALUE]`` hides one or more of
them; the finder must then answer ``match`` (its calibration and model-form candidates absorb
the difference, never a physiological name) or find a hidden effect on top of it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..model.parameters import INDEX


@dataclasses.dataclass(frozen=True)
class Variant:
    """One structural difference of the truth model, at a value (its size)."""

    name: str
    default: float
    unit: str
    lower: float
    upper: float
    description: str
    change: Callable     # (params, value) -> None, in place


def _set(slot, scale=False):
    def change(p, v):
        p[INDEX[slot]] = p[INDEX[slot]] * v if scale else v
    return change


def _scale(*slots, power=1.0):
    def change(p, v):
        for s in slots:
            p[INDEX[s]] *= (1.0 + v) ** power
    return change


def _device(p, f):
    p[INDEX['device_offset_force']] *= f
    p[INDEX['device_magnet_time_constant']] *= f
    p[INDEX['device_vibration_amplitude']] *= f
    p[INDEX['device_vibration_frequency']] /= f ** 0.5
    p[INDEX['device_vibration_time_constant']] *= f


def _end_stop(p, f):
    p[INDEX['device_end_stiffness']] *= f
    p[INDEX['device_end_damping']] /= f ** 0.5


def _gauge(p, hz):
    p[INDEX['strain_gauge_time_constant']] = 1.0 / (2.0 * np.pi * hz)


VARIANTS = {v.name: v for v in (
    Variant('tendon_law', 0.5, '1', 0.0, 1.0, 'share of a linear term in the tendinous sheets\' '
            'force-strain law (the paper: 0, exponential toe)', _set('tendon_linear_fraction')),
    Variant('suspension_damping', 150.0, 'N s/m', 0.0, 400.0, 'viscous damping of the tooth '
            'suspension (the paper: a pure spring)', _set('tooth_suspension_damping')),
    Variant('device_constants', 1.6, 'factor', 0.3, 3.0, 'Foffset, the magnet\'s decay time, '
            'the vibration\'s amplitude and decay times this factor, its frequency over its '
            'square root', _device),
    Variant('end_stop', 0.3, 'factor', 0.01, 10.0, 'end-stop stiffness times this factor, its '
            'damping over its square root', _end_stop),
    Variant('vmax_recruitment', 0.7, '1', 0.05, 1.0, 'the floor of the Vmax-recruitment '
            'relation', _set('vmax_recruitment_floor')),
    Variant('eccentric', 1.4, 'Fisometric', 1.1, 1.8, 'the eccentric force asymptote',
            _set('fv_eccentric_asymptote')),
    Variant('tendon_rest_lengths', 0.2, 'relative', -0.3, 0.3, 'both tendinous sheets\' rest '
            'lengths times 1 + this', _scale('closer_tendon_rest_length',
                                             'opener_tendon_rest_length')),
    Variant('masses', 0.1, 'relative', -0.2, 0.2, 'the mandible\'s and the lower bar\'s effective '
            'masses times 1 + this', _scale('mandible_mass', 'lower_bar_mass')),
    Variant('gauge_bandwidth', 1500.0, 'Hz', 100.0, 1e5, 'a first-order strain-gauge '
            'amplifier of this bandwidth (the paper: ideal)', _gauge),
)}

# issue 11's independent implementation of the paper differed from this model in all of these
# at once (its device and suspension set to this registry's values took most of its misfit)
INDEPENDENT_IMPLEMENTATION = ('tendon_law', 'suspension_damping', 'device_constants',
                              'end_stop', 'tendon_rest_lengths')


class VariantError(ValueError):
    """A --variant that does not exist or whose value is outside its range."""


def parse(texts) -> dict:
    """``['tendon_law', 'masses=-0.1']`` -> {name: value} (defaults where no value is given)."""
    out = {}
    for text in texts or ():
        for item in (s.strip() for s in str(text).split(',') if s.strip()):
            name, _, value = item.partition('=')
            if name not in VARIANTS:
                raise VariantError(f'variant {name!r} is unknown; known: {", ".join(VARIANTS)}')
            v = VARIANTS[name]
            try:
                x = float(value) if value else v.default
            except ValueError:
                raise VariantError(f'variant {name}: {value!r} is not a number') from None
            if not v.lower <= x <= v.upper:
                raise VariantError(f'variant {name} = {x:g} {v.unit} is outside its range '
                                   f'[{v.lower:g}, {v.upper:g}]')
            out[name] = x
    return out


def apply(params: np.ndarray, variants: dict) -> np.ndarray:
    """Return a copy of ``params`` with every variant ({name: value}) applied."""
    p = np.array(params, dtype=np.float64, copy=True)
    for name, value in variants.items():
        VARIANTS[name].change(p, value)
    return p
