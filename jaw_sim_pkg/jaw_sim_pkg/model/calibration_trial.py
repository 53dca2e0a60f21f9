"""
Calibration trials of the unloading device: the lower bar released against a known spring.

Before a subject bites, a lab characterises its device: a calibration fixture (a preloaded
spring of known stiffness with a known end mass) presses on the lower bar through the strain
gauge, in place of the jaw.  The solenoid holds the bar at the spring's preload, releases at
it, and the bar and the fixture's mass run under the spring force minus Fresistance to the end
stop:

    (m_bar + m_fixture) a = F_spring(x) - Fresistance(t, x, v),  F_spring = max(F0 - k x, 0)

Fresistance is the device model's own (``device.components``), so the trial measures Foffset,
the magnet's decay and gap dependence, the vibration and the end stop with no muscle in the
way; the strain gauge reads F_spring.  Integrated with classical Runge-Kutta at a quarter of
the 0.1 ms sample (the end stop's contact is the stiffest part: a few kHz).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import device
from ._jit import njit
from .parameters import INDEX

_OFF, _TAU, _GAP = (INDEX['device_offset_force'], INDEX['device_magnet_time_constant'],
                    INDEX['device_magnet_gap'])
_VA, _VF, _VT = (INDEX['device_vibration_amplitude'], INDEX['device_vibration_frequency'],
                 INDEX['device_vibration_time_constant'])
_EK, _ED, _M_BAR = (INDEX['device_end_stiffness'], INDEX['device_end_damping'],
                    INDEX['lower_bar_mass'])


@dataclasses.dataclass(frozen=True)
class Fixture:
    """A calibration load (SI units): preload, spring stiffness, end mass, free travel."""

    preload_n: float = 60.0
    stiffness_n_m: float = 5.0e3
    mass_kg: float = 0.5
    travel_m: float = 0.0037

    @property
    def label(self) -> str:
        """Return a file-name-safe label, e.g. CAL_F60_K5000_M0.5_TD3.7."""
        return (f'CAL_F{self.preload_n:g}_K{self.stiffness_n_m:g}_M{self.mass_kg:g}'
                f'_TD{self.travel_m * 1e3:g}')


@njit
def _accel(t, x, v, p, f0, k, m, travel, out5):
    f_spring = f0 - k * x
    if f_spring < 0.0:
        f_spring = 0.0
    device.components(t, x, v, f0, travel, p[_OFF], p[_TAU], p[_GAP], p[_VA], p[_VF], p[_VT],
                      p[_EK], p[_ED], out5)
    return (f_spring - out5[0]) / (p[_M_BAR] + m), f_spring


@njit
def _run(p, f0, k, m, travel, dt, n_static, n_rows, n_sub, out):
    """Fill ``out`` (rows x 3: t, spring force [N], bar position [m])."""
    tmp = np.empty(5)
    x = 0.0
    v = 0.0
    h = dt / n_sub
    for i in range(n_rows):
        t = (i - n_static) * dt
        if i > n_static:
            for s in range(n_sub):
                ts = t - dt + s * h
                a1, _ = _accel(ts, x, v, p, f0, k, m, travel, tmp)
                a2, _ = _accel(ts + 0.5 * h, x + 0.5 * h * v, v + 0.5 * h * a1, p, f0, k, m,
                               travel, tmp)
                a3, _ = _accel(ts + 0.5 * h, x + 0.5 * h * (v + 0.5 * h * a1),
                               v + 0.5 * h * a2, p, f0, k, m, travel, tmp)
                a4, _ = _accel(ts + h, x + h * (v + 0.5 * h * a2), v + h * a3, p, f0, k, m,
                               travel, tmp)
                x, v = (x + h * v + h * h / 6.0 * (a1 + a2 + a3),
                        v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))
        f_spring = f0 - k * x if i > n_static else f0
        out[i, 0] = t
        out[i, 1] = f_spring if f_spring > 0.0 else 0.0
        out[i, 2] = x


def simulate_calibration(fixture: Fixture, params: np.ndarray, *, static_s: float = 0.01,
                         t_max_s: float = 0.04, dt_s: float = 1e-4, n_sub: int = 4):
    """
    Return (t [s from release], spring force [N], bar position [m]) of one calibration trial.

    The bar is held for ``static_s`` (the gauge reads the preload), released at t = 0 and
    followed for ``t_max_s``.
    """
    n_static = int(round(static_s / dt_s))
    n_rows = n_static + int(round(t_max_s / dt_s)) + 1
    out = np.empty((n_rows, 3))
    _run(np.ascontiguousarray(params, dtype=np.float64), float(fixture.preload_n),
         float(fixture.stiffness_n_m), float(fixture.mass_kg), float(fixture.travel_m),
         float(dt_s), n_static, n_rows, int(n_sub), out)
    return out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy()


# the fixtures of a calibration session: two preloads, two springs (synth and the finder)
DEFAULT_FIXTURES = (Fixture(40.0, 3.0e3, 0.5), Fixture(100.0, 8.0e3, 0.5),
                    Fixture(70.0, 5.0e3, 1.0))
