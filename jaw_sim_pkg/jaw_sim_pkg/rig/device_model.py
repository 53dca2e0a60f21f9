"""
The unloading device: solenoid state machine, threshold trigger, Fresistance, sensors.

Solenoid: IDLE (no trial) -> HOLDING (trial running, bar latched) -> ARMED (a release
threshold is set) -> RELEASED (bar free) -> ON_END_STOP (bar reached its rubber rest) -> IDLE
after TRIAL_DONE.  The threshold trigger looks at the strain-gauge force samples, i.e. at what
the real rig's electronics see: the first sample at or above the threshold releases, at that
sample.

Fresistance after the release comes from the exact device model (``model.device.components``);
for the jaw simulator it is linearized over each lockstep block by finite differences of that
same function, so the simulator never needs the device's parameters.

Sensors (all seeded; with noise off every sensor is exact, so the readings equal the model):
* strain gauge: first-order low-pass of the bite force (the bridge amplifier), calibration
  gain and offset, white noise; the bridge signal is the calibrated reading times the
  calibration sensitivity;
* lower-bar position sensor: white noise, then quantization to its resolution.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ..model import device as model_device
from ..model._jit import njit
from ..model.parameters import INDEX
from .config import DT_S, SensorConfig
from .jaw_simulator import Linearization

# calibration of the strain-gauge bridge: a 500 N cell with 2 mV/V full scale
GAUGE_SENSITIVITY_MV_PER_V_PER_N = 2.0 / 500.0

# a force sample counts as "at the threshold" within this relative tolerance: the static bite
# at Fstart reads back k * (Fstart / k) from the tooth suspension, which can be one ulp short
THRESHOLD_RELATIVE_TOLERANCE = 1e-12

# finite-difference steps of the linearization (m, m/s): far below the mm travel and m/s
# velocities, far above the roundoff of the device model's terms
FD_DX_M = 1e-8
FD_DV_M_S = 1e-6


class Solenoid(enum.IntEnum):
    """State of the solenoid that holds the lower bar."""

    IDLE = 0
    HOLDING = 1
    ARMED = 2
    RELEASED = 3
    ON_END_STOP = 4


class CommandRejected(Exception):
    """A command that the solenoid's state does not allow; the message says why."""


class ThresholdOutOfRange(CommandRejected):
    """A release threshold that can never trigger (not positive, or above the bite)."""


@dataclasses.dataclass(frozen=True)
class DeviceParams:
    """The device's parameters (SI), taken from the model's parameter vector."""

    offset_n: float
    magnet_tau_s: float
    magnet_gap_m: float
    vib_amplitude: float
    vib_frequency_hz: float
    vib_tau_s: float
    end_stiffness: float
    end_damping: float

    @staticmethod
    def from_vector(p: np.ndarray) -> 'DeviceParams':
        return DeviceParams(float(p[INDEX['device_offset_force']]),
                            float(p[INDEX['device_magnet_time_constant']]),
                            float(p[INDEX['device_magnet_gap']]),
                            float(p[INDEX['device_vibration_amplitude']]),
                            float(p[INDEX['device_vibration_frequency']]),
                            float(p[INDEX['device_vibration_time_constant']]),
                            float(p[INDEX['device_end_stiffness']]),
                            float(p[INDEX['device_end_damping']]))


class ResistanceModel:
    """Exact Fresistance components of the released bar, and their block linearization."""

    def __init__(self, dp: DeviceParams, f_start_n: float, travel_m: float):
        self.dp = dp
        self.f_start_n = float(f_start_n)    # bite force at the release: Fmagnet(0) matches it
        self.travel_m = float(travel_m)
        self._out = np.empty(5)

    def components(self, t_rel_s: float, x_m: float, v_m_s: float) -> np.ndarray:
        """(Fresistance, Foffset, Fmagnet, Fvibration, Fend) [N]: a fresh array."""
        d = self.dp
        model_device.components(t_rel_s, x_m, v_m_s, self.f_start_n, self.travel_m, d.offset_n,
                                d.magnet_tau_s, d.magnet_gap_m, d.vib_amplitude,
                                d.vib_frequency_hz, d.vib_tau_s, d.end_stiffness, d.end_damping,
                                self._out)
        return self._out.copy()

    def total(self, t_rel_s: float, x_m: float, v_m_s: float) -> float:
        return float(self.components(t_rel_s, x_m, v_m_s)[0])

    def linearize(self, t_rel_s: float, x_m: float, v_m_s: float, block_s: float) -> Linearization:
        """
        Linearization of Fresistance over a block of ``block_s`` that starts at (t_rel, x, v).

        Time: the magnet's remnant field and the vibration are known functions of time, but
        they change within one 0.1 ms step (the remnant field's time constant is of that
        order), so no tangent or secant follows them.  The block gets instead the
        least-squares line over the block (Gauss-Legendre moments of the exact components):
        it carries the exact impulse and first moment of the force into the bar's momentum
        and position, which is what the integrator makes of it.

        Position and velocity: central differences about the bar's predicted position at
        mid-block, x + v block/2 (they matter only on the end stop, where Fend grows with the
        penetration to the power 1.5: centring the tangent on the block halves the error).
        """
        d = self.dp
        mean, dfdx, dfdv, slope, x_ref, t_mid = _linearize(
            t_rel_s, x_m, v_m_s, block_s, self.f_start_n, self.travel_m, d.offset_n,
            d.magnet_tau_s, d.magnet_gap_m, d.vib_amplitude, d.vib_frequency_hz, d.vib_tau_s,
            d.end_stiffness, d.end_damping, _GL_NODE_ARRAY, _GL_WEIGHT_ARRAY, self._out)
        return Linearization(mean, dfdx, dfdv, slope, x_ref, v_m_s, t_mid)


_GL_NODES, _GL_WEIGHTS = (tuple(a) for a in np.polynomial.legendre.leggauss(8))
_GL_NODE_ARRAY, _GL_WEIGHT_ARRAY = np.array(_GL_NODES), np.array(_GL_WEIGHTS)


class NormalStream:
    """
    A seeded generator's standard normal draws, taken one or a block at a time.

    Drawn ahead in batches (``Generator.standard_normal(size)`` gives the same numbers, in
    the same order, as that many ``normal()`` calls), so the compiled sensor block can take
    its draws from an array; the i-th draw is the same however they are taken.
    """

    BATCH = 4096

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.buffer = np.empty(0)
        self.at = 0

    def ensure(self, k: int) -> None:
        """Have at least ``k`` draws ready from ``at`` on."""
        if self.at + k > len(self.buffer):
            self.buffer = np.concatenate((self.buffer[self.at:],
                                          self.rng.standard_normal(max(k, self.BATCH))))
            self.at = 0

    def normal(self) -> float:
        """Return the next draw."""
        self.ensure(1)
        z = float(self.buffer[self.at])
        self.at += 1
        return z


class StrainGauge:
    """Strain gauge in the upper bar: low-pass, calibration gain/offset, noise (seeded)."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator, dt_s: float = DT_S):
        self.cfg = cfg
        self.rng = rng
        self.noise = NormalStream(rng)
        self.alpha = (1.0 - math.exp(-2.0 * math.pi * cfg.gauge_bandwidth_hz * dt_s)
                      if cfg.enabled else 1.0)
        self.state = None

    def step(self, force_n: float) -> None:
        """Advance the amplifier by one integration step of the true force (filter at 10 kHz)."""
        if self.state is None or not self.cfg.enabled:
            self.state = force_n
        else:
            self.state += self.alpha * (force_n - self.state)

    def read(self) -> tuple[float, float]:
        """(calibrated force [N], bridge signal [mV/V]) of a sample now."""
        if not self.cfg.enabled:
            f = self.state
        else:
            c = self.cfg
            z = self.noise.normal()
            f = c.gauge_gain * self.state + c.gauge_offset_n + c.gauge_noise_n * z
        return f, f * GAUGE_SENSITIVITY_MV_PER_V_PER_N


class PositionSensor:
    """Lower-bar displacement sensor: noise and resolution quantization (seeded)."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.noise = NormalStream(rng)

    def read(self, x_m: float) -> float:
        if not self.cfg.enabled:
            return x_m
        x = x_m + self.cfg.position_noise_m * self.noise.normal()
        q = self.cfg.position_resolution_m
        return round(x / q) * q if q > 0.0 else x


@dataclasses.dataclass
class SolenoidMachine:
    """The solenoid's states and the commands that move between them."""

    state: Solenoid = Solenoid.IDLE
    threshold_n: float = math.nan

    def arm(self, threshold_n: float) -> str:
        if not (math.isfinite(threshold_n) and threshold_n > 0.0):
            raise ThresholdOutOfRange(f'threshold_n = {threshold_n:g} N must be a positive '
                                      'number')
        if self.state in (Solenoid.RELEASED, Solenoid.ON_END_STOP):
            raise CommandRejected(f'the solenoid has already released the lower bar (state '
                                  f'{self.state.name}); arm again after TRIAL_DONE')
        if self.state == Solenoid.IDLE:
            raise CommandRejected('no trial is running (state IDLE); start a trial first')
        self.state = Solenoid.ARMED
        self.threshold_n = threshold_n
        return f'armed: releases at the first force sample >= {threshold_n:g} N'

    def check_release(self) -> str:
        if self.state in (Solenoid.RELEASED, Solenoid.ON_END_STOP):
            raise CommandRejected(f'the lower bar is already released (state '
                                  f'{self.state.name})')
        if self.state == Solenoid.IDLE:
            raise CommandRejected('no trial is running (state IDLE); nothing to release')
        return 'released: the solenoid lets go of the lower bar now'

    def triggers(self, force_n: float) -> bool:
        return (self.state == Solenoid.ARMED
                and force_n >= self.threshold_n * (1.0 - THRESHOLD_RELATIVE_TOLERANCE))


@njit
def _linearize(t_rel_s, x_m, v_m_s, block_s, fstart_n, travel_m, offset_n, magnet_tau_s,
               magnet_gap_m, vib_amplitude, vib_frequency_hz, vib_tau_s, end_stiffness,
               end_damping, nodes, weights, out):
    """
    ``ResistanceModel.linearize``'s numbers: (mean, dF/dx, dF/dv, dF/dt, x_ref, t_mid).

    Compiled, because its twelve evaluations of the device model cost twelve calls into
    numba from Python (~10 us each), which made the device the rig's slowest part after
    the release.  The same operations in the same order as the Python it replaced.
    """
    args = (fstart_n, travel_m, offset_n, magnet_tau_s, magnet_gap_m, vib_amplitude,
            vib_frequency_hz, vib_tau_s, end_stiffness, end_damping)
    x_ref = x_m + 0.5 * v_m_s * block_s
    t_mid = t_rel_s + 0.5 * block_s
    mean = slope = 0.0
    for k in range(len(nodes)):
        model_device.components(t_mid + 0.5 * block_s * nodes[k], x_ref, v_m_s, *args, out)
        f = out[0]
        mean += 0.5 * weights[k] * f
        slope += 0.5 * weights[k] * f * nodes[k]
    slope *= 6.0 / block_s          # 12/T^3 * integral of f (t - t_mid) dt
    model_device.components(t_mid, x_ref + FD_DX_M, v_m_s, *args, out)
    f_hi = out[0]
    model_device.components(t_mid, x_ref - FD_DX_M, v_m_s, *args, out)
    dfdx = (f_hi - out[0]) / (2.0 * FD_DX_M)
    model_device.components(t_mid, x_ref, v_m_s + FD_DV_M_S, *args, out)
    f_hi = out[0]
    model_device.components(t_mid, x_ref, v_m_s - FD_DV_M_S, *args, out)
    dfdv = (f_hi - out[0]) / (2.0 * FD_DV_M_S)
    return mean, dfdx, dfdv, slope, x_ref, t_mid


# what sense_block stops at
SENSE_TO_END, SENSE_TO_TRIGGER, SENSE_TO_REST = 0, 1, 2


@njit
def sense_block(n0, decimation, f, x, phase, held_phases, rest_phase, stop, threshold_n,
                enabled, alpha, has_state, state, gain, offset_n, gauge_sd, zg, ig, pos_sd,
                resolution_m, zp, ip, has_last, measured, device_offset_n, out_n, out_force,
                out_bridge, out_position, out_resistance):
    """
    Run the sensors over the held samples n0 .. of a block, as the per-sample loop does.

    Per sample: the gauge's low-pass (``StrainGauge.step``), and at the sensor samples its
    reading and the position sensor's (draws ``zg[ig]``, ``zp[ip]``), into ``out_*`` with
    the held bar's resistance (the solenoid takes the bite).  Stops after the sample at
    which the device must act: ``stop`` SENSE_TO_TRIGGER, the first sensor sample of a held
    phase at the armed ``threshold_n``; SENSE_TO_REST, the first sample at rest.  Returns
    (samples taken, stopped, sensor samples written, gauge state, ig, ip, last measured).
    """
    m = 0
    lo = threshold_n * (1.0 - THRESHOLD_RELATIVE_TOLERANCE)
    for i in range(f.shape[0]):
        fi = f[i]
        if not has_state or not enabled:
            state = fi
            has_state = True
        else:
            state += alpha * (fi - state)
        sampled = (n0 + i) % decimation == 0
        if not has_last:
            measured = fi
        if sampled:
            if enabled:
                measured = gain * state + offset_n + gauge_sd * zg[ig]
                ig += 1
                xx = x[i] + pos_sd * zp[ip]
                ip += 1
                pos = np.rint(xx / resolution_m) * resolution_m if resolution_m > 0.0 else xx
            else:
                measured = state
                pos = x[i]
            out_n[m] = n0 + i
            out_force[m] = measured
            out_bridge[m] = measured * GAUGE_SENSITIVITY_MV_PER_V_PER_N
            out_position[m] = pos
            out_resistance[m, 0] = fi
            out_resistance[m, 1] = device_offset_n
            out_resistance[m, 2] = fi - device_offset_n
            out_resistance[m, 3] = 0.0
            out_resistance[m, 4] = 0.0
            m += 1
        has_last = True
        ph = phase[i]
        if stop == SENSE_TO_TRIGGER:
            if sampled and (ph == held_phases[0] or ph == held_phases[1]) and measured >= lo:
                return i + 1, True, m, state, ig, ip, measured
        elif stop == SENSE_TO_REST and ph == rest_phase:
            return i + 1, True, m, state, ig, ip, measured
    return f.shape[0], False, m, state, ig, ip, measured
