"""
The sensor samples of a decoded bag as arrays, from the block topic or the per-sample ones.

Rig bags carry every sensor sample in ``/rig/sensor_block`` (one SensorBlock per lockstep
block) and, at the display rate, on the per-sample topics; older bags and synthesized ones
only on the per-sample topics.  ``sensor_samples`` reads whichever holds the full rate, so
every reader (analysis, finder, summary) sees the same samples.  No ROS needed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import format as fmt


@dataclasses.dataclass
class SensorSamples:
    """Sensor samples in recording order (SI); ``step`` is the global 0.1 ms step."""

    step: np.ndarray              # int64: sample time / 0.1 ms
    counter: np.ndarray           # int64: the sensors' running sample_index
    force_n: np.ndarray
    bridge_mv_v: np.ndarray
    position_m: np.ndarray
    holding: np.ndarray | None    # bool, when the device's resistance was recorded
    resistance: np.ndarray | None  # n x 5 (fmt.RESISTANCE_FIELDS)
    source: str                   # the topic the samples came from

    def __len__(self) -> int:
        return len(self.step)


def _step(stamp) -> int:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // fmt.NS_PER_SAMPLE


def from_blocks(blocks) -> SensorSamples:
    """Concatenate decoded SensorBlock messages."""
    blocks = [m for m in blocks if len(m.force_n)]
    if not blocks:
        e = np.zeros(0)
        return SensorSamples(e.astype(np.int64), e.astype(np.int64), e, e, e, None, None,
                             fmt.SENSOR_BLOCK.topic)
    cat = np.concatenate
    step = cat([m.first_step + m.step_stride * np.arange(len(m.force_n), dtype=np.int64)
                for m in blocks])
    counter = cat([m.first_sample_index + np.arange(len(m.force_n), dtype=np.int64)
                   for m in blocks])
    res = np.column_stack([cat([np.asarray(getattr(m, f), float) for m in blocks])
                           for f in fmt.RESISTANCE_FIELDS])
    return SensorSamples(step.astype(np.int64), counter.astype(np.int64),
                         cat([np.asarray(m.force_n, float) for m in blocks]),
                         cat([np.asarray(m.bridge_signal_mv_per_v, float) for m in blocks]),
                         cat([np.asarray(m.position_m, float) for m in blocks]),
                         cat([np.asarray(m.solenoid_holding, bool) for m in blocks]), res,
                         fmt.SENSOR_BLOCK.topic)


def from_per_sample(gauge, position, resistance=None) -> SensorSamples:
    """Join decoded StrainGaugeForce / LowerBarPosition (/ DeviceResistance) by sample."""
    g_step = np.fromiter((_step(m.header.stamp) for m in gauge), np.int64, len(gauge))
    x_step = np.fromiter((_step(m.header.stamp) for m in position), np.int64, len(position))
    # both sensors sample together; a truncated bag may hold one more of either
    _, gi, xi = np.intersect1d(g_step, x_step, assume_unique=False, return_indices=True)
    order = np.argsort(gi, kind='stable')
    gi, xi = gi[order], xi[order]
    holding = res = None
    if resistance:
        r_step = {_step(m.header.stamp): m for m in resistance}
        rows = [r_step.get(int(s)) for s in g_step[gi]]   # None: cut off in a killed bag
        holding = np.array([r is not None and bool(r.solenoid_holding) for r in rows])
        res = np.array([[getattr(r, f) if r is not None else np.nan
                         for f in fmt.RESISTANCE_FIELDS] for r in rows], float).reshape(-1, 5)
    return SensorSamples(g_step[gi], np.array([gauge[i].sample_index for i in gi], np.int64),
                         np.array([gauge[i].force_n for i in gi], float),
                         np.array([gauge[i].bridge_signal_mv_per_v for i in gi], float),
                         np.array([position[i].position_m for i in xi], float), holding, res,
                         fmt.STRAIN_GAUGE.topic)


def sensor_samples(topics: dict) -> SensorSamples | None:
    """
    Return the full-rate samples of a decoded bag (topic -> [(t, msg)]); None without any.

    The block topic when the bag has it, else the per-sample topics.
    """
    blocks = topics.get(fmt.SENSOR_BLOCK.topic)
    if blocks:
        return from_blocks([m for _, m in blocks])
    g, x = topics.get(fmt.STRAIN_GAUGE.topic), topics.get(fmt.POSITION.topic)
    if not g or not x:
        return None
    r = topics.get(fmt.RESISTANCE.topic)
    return from_per_sample([m for _, m in g], [m for _, m in x],
                           [m for _, m in r] if r else None)
