"""
Sensor models of the recordings: what a strain gauge and a position sensor make of the truth.

Numpy (the lag's recursion compiled), used by the rig's device node (online, sample by
sample) and by synthesis and diagnosis (offline, on whole traces), so both see the same
sensors.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit


def first_order_lag(signal: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """
    First-order low-pass (time constant ``tau_s``) of a uniformly sampled signal.

    Discretized exactly for a signal held over each sample (zero-order hold), starting at
    rest at the first sample, so a signal constant before the release passes unchanged.
    """
    signal = np.asarray(signal, dtype=np.float64)
    if tau_s <= 0.0:
        return signal.copy()
    return _lag(np.ascontiguousarray(signal), float(np.exp(-dt_s / tau_s)))


@njit
def _lag(signal, a):
    """Run the recursion of ``first_order_lag`` (compiled: the finder filters ~1e5 traces)."""
    out = np.empty_like(signal)
    acc = signal[0]
    for i in range(signal.size):
        acc = a * acc + (1.0 - a) * signal[i]
        out[i] = acc
    return out


def delay(signal: np.ndarray, dt_s: float, delay_s: float) -> np.ndarray:
    """Pure delay by ``delay_s`` (linear interpolation; the first value is held before)."""
    signal = np.asarray(signal, dtype=np.float64)
    if delay_s <= 0.0:
        return signal.copy()
    t = np.arange(signal.size) * dt_s
    return np.interp(t - delay_s, t, signal)


def quantize(signal: np.ndarray, resolution: float) -> np.ndarray:
    """Round to the sensor's resolution (0: no quantization)."""
    if resolution <= 0.0:
        return np.asarray(signal, dtype=np.float64).copy()
    return np.round(np.asarray(signal) / resolution) * resolution
