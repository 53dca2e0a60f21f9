"""
The rig's messages, defined once: lockstep records <-> jaw_interfaces messages and values.

Every writer of a rig message builds it here: the device and simulator nodes, the offline
bag (``recording.offline``) and the synthesized bags (``diagnosis.bag_writer``).  Each
message has two spellings that carry the same numbers: a ROS message object
(``*_msg``), and its fields as one flat tuple in .msg order (``*_values``) that
``recording.cdr.Encoder`` packs into the same CDR bytes without building the object
(tests/test_recording_cdr.py checks every pair against rclpy).  The conversions are exact
(float64 in, float64 out), so the ROS rig and ``rig.lockstep.run_offline`` see the same
numbers.  Topic names, frame ids and the condition's rule for the opener force come from
``recording.format``.  No rclpy here: the generated message classes only.
"""

from __future__ import annotations

import array
import math
import struct

import numpy as np
from builtin_interfaces.msg import Time
from jaw_interfaces.msg import (BarStateBlock, DeviceResistance, JawState, LowerBarPosition,
                                ResistanceBlock, SensorBlock, StrainGaugeForce, TrialCondition,
                                TrialEvent)

from .. import model
from ..model import layout as L
from ..rig.config import DT_S
from ..rig.jaw_simulator import Linearization
from ..rig.lockstep import BarBlock, Command, Event, EventKind, ResistanceReply
from . import format as fmt
from .cdr import _fields

NS_PER_SAMPLE = fmt.NS_PER_SAMPLE
_STAMP = struct.Struct('<iI')      # builtin_interfaces/Time in little-endian CDR
_STAMP_BE = struct.Struct('>iI')   # ... and big-endian


message_class = fmt.message_class
# each rig topic's message class, from its channel's type (recording.format)
TOPIC_TYPES = {ch.topic: message_class(ch.type) for ch in fmt.CHANNELS}


# --- time ------------------------------------------------------------------------------------
def stamp_of_sample(n: int) -> Time:
    """Return the header stamp of sample ``n`` (n * 0.1 ms)."""
    ns = int(n) * NS_PER_SAMPLE
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample_of_stamp(stamp) -> int:
    """Return the sample index of a header stamp."""
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // NS_PER_SAMPLE


def stamp_values(n: int) -> tuple[int, int]:
    """Return (sec, nanosec) of sample ``n``'s stamp."""
    return divmod(int(n) * NS_PER_SAMPLE, 1_000_000_000)


def stamped_first(msg_type) -> bool:
    """Tell whether a type's CDR payload starts with a time stamp (a Header or a Time first)."""
    first = next(iter(msg_type.get_fields_and_field_types().values()))
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


def cdr_stamp_ns(data: bytes) -> int:
    """Return the stamp [ns] a CDR payload of a ``stamped_first`` type starts with."""
    # after the 4-byte encapsulation header, whose 2nd byte says the byte order
    sec, nsec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def _doubles(a) -> array.array:
    # array.array: rclpy takes it without checking each element
    return array.array('d', np.ascontiguousarray(a, dtype=np.float64).tobytes())


def _stamped(m, n: int, frame_id: str):
    m.header.stamp = stamp_of_sample(n)
    m.header.frame_id = frame_id
    return m


# --- the lockstep: BarStateBlock, ResistanceBlock --------------------------------------------
def bar_block_to_msg(b: BarBlock, run_id: int = 0) -> BarStateBlock:
    """Return the BarStateBlock of ``b``."""
    m = BarStateBlock()
    m.run_id = run_id
    m.block_index = b.block_index
    m.t_start_s = (b.first_sample - 1) * DT_S
    m.dt_s = DT_S
    m.steps = b.steps
    m.lower_bar_position_m = _doubles(b.x_m)
    m.lower_bar_velocity_m_s = _doubles(b.v_m_s)
    m.f_output_n = _doubles(b.f_n)
    m.first_sample_index = b.first_sample
    m.trial_index = b.trial_index
    m.mandible_position_m = _doubles(b.xm_m)
    m.mandible_velocity_m_s = _doubles(b.vm_m_s)
    m.subject_phase = b.phase.tobytes()
    return m


def bar_block_values(b: BarBlock, run_id: int = 0) -> tuple:
    """Return the BarStateBlock field values of ``b`` (as ``bar_block_to_msg``)."""
    return (b.block_index, (b.first_sample - 1) * DT_S, DT_S, b.steps, b.x_m, b.v_m_s, b.f_n,
            b.first_sample, b.trial_index, b.xm_m, b.vm_m_s, b.phase.tobytes(), run_id)


def bar_block_from_msg(m: BarStateBlock) -> BarBlock:
    """Return the BarBlock of a received BarStateBlock."""
    return BarBlock(int(m.block_index), int(m.first_sample_index), int(m.trial_index),
                    np.asarray(m.lower_bar_position_m, dtype=np.float64),
                    np.asarray(m.lower_bar_velocity_m_s, dtype=np.float64),
                    np.asarray(m.f_output_n, dtype=np.float64),
                    np.asarray(m.mandible_position_m, dtype=np.float64),
                    np.asarray(m.mandible_velocity_m_s, dtype=np.float64),
                    np.frombuffer(bytes(m.subject_phase), dtype=np.uint8).copy())


def reply_to_msg(r: ResistanceReply, first_sample: int, run_id: int = 0) -> ResistanceBlock:
    """Return the ResistanceBlock of ``r``, whose block starts at ``first_sample``."""
    m = ResistanceBlock()
    m.run_id = run_id
    m.block_index = r.block_index
    m.t_start_s = (first_sample - 1) * DT_S
    lin = r.lin
    m.f_resistance_n = lin.f0_n
    m.df_dx_n_per_m = lin.dfdx_n_m
    m.df_dv_n_s_per_m = lin.dfdv_n_s_m
    m.x_ref_m = lin.x0_m
    m.v_ref_m_s = lin.v0_m_s
    m.solenoid_holding = r.holding
    m.first_sample_index = first_sample
    m.steps = r.steps
    m.df_dt_n_per_s = lin.dfdt_n_s
    m.t_ref_s = lin.t0_s
    m.rollback_sample_index = r.rollback_sample
    m.command = int(r.command)
    m.trial_index = r.trial_index
    if r.condition is not None:          # only with START_TRIAL
        m.condition = condition_to_msg(r.condition)
    return m


def reply_values(r: ResistanceReply, first_sample: int, run_id: int = 0) -> tuple:
    """Return the ResistanceBlock field values of ``r`` (as ``reply_to_msg``)."""
    lin = r.lin
    return (r.block_index, (first_sample - 1) * DT_S, lin.f0_n, lin.dfdx_n_m, lin.dfdv_n_s_m,
            lin.x0_m, lin.v0_m_s, r.holding, first_sample, r.steps, lin.dfdt_n_s, lin.t0_s,
            r.rollback_sample, int(r.command), r.trial_index) + condition_values(r.condition) \
        + (run_id,)


def reply_from_msg(m: ResistanceBlock) -> ResistanceReply:
    """Return the ResistanceReply of a received ResistanceBlock."""
    cond = None
    if m.command == Command.START_TRIAL:
        cond = fmt.condition_from_fields(m.condition)
    lin = Linearization(m.f_resistance_n, m.df_dx_n_per_m, m.df_dv_n_s_per_m, m.df_dt_n_per_s,
                        m.x_ref_m, m.v_ref_m_s, m.t_ref_s)
    return ResistanceReply(int(m.block_index), int(m.steps), bool(m.solenoid_holding), lin,
                           int(m.rollback_sample_index), Command(m.command),
                           int(m.trial_index), cond)


# --- the trial condition ---------------------------------------------------------------------
# TrialCondition's fields in .msg order (what condition_values packs)
CONDITION_FIELDS = tuple(name for _, name in _fields('jaw_interfaces', 'TrialCondition'))
# the keys of a bag's trial_condition_<i> metadata record, in the order it is written
CONDITION_RECORD_KEYS = ('label', 'initial_force_n', 'mouth_opening_m', 'travel_distance_m',
                         'opener_force_n', 'opener_force_pinned', 'free_jaw')


def condition_to_msg(c: model.Condition | None, p=None) -> TrialCondition:
    """Return the TrialCondition of ``c``, true opener force under parameters ``p``."""
    if c is None:
        return TrialCondition()
    return TrialCondition(**fmt.condition_fields(c, p))


def condition_values(c: model.Condition | None, p=None) -> tuple:
    """Return the TrialCondition field values of ``c`` (as ``condition_to_msg``)."""
    if c is None:
        return _NO_CONDITION
    m = condition_to_msg(c, p)
    return tuple(getattr(m, k) for k in CONDITION_FIELDS)


_NO_CONDITION = tuple(getattr(TrialCondition(), k) for k in CONDITION_FIELDS)


def condition_record(m: TrialCondition) -> dict:
    """Return the bag's trial_condition_<i> metadata record of a TrialCondition."""
    return {k: getattr(m, k) for k in CONDITION_RECORD_KEYS}


def condition_from_msg(m: TrialCondition, default: model.Condition) -> model.Condition:
    """Turn a TrialCondition request into a Condition (fields <= 0: configured value)."""
    def pick(value, fallback):
        return float(value) if value > 0.0 else fallback
    tuned = fmt.tuned_opener_force_n()
    opener = pick(m.opener_force_n, default.opener_force_n)
    return model.Condition(
        fstart_n=pick(m.initial_force_n, default.fstart_n),
        mouth_opening_m=pick(m.mouth_opening_m, default.mouth_opening_m),
        travel_m=pick(m.travel_distance_m, default.travel_m),
        opener_force_n=None if opener is None or opener == tuned else opener,
        free_jaw=bool(m.free_jaw) or default.free_jaw)


# --- trial events ----------------------------------------------------------------------------
def event_to_msg(e: Event) -> TrialEvent:
    """Return the TrialEvent of ``e`` (a value that is not finite: NaN)."""
    m = _stamped(TrialEvent(), e.sample, fmt.EVENTS.frame_id)
    m.event = int(e.kind)
    m.trial_index = e.trial_index
    m.value = e.value if math.isfinite(e.value) else float('nan')
    m.detail = e.detail
    m.sample_index = e.sample
    m.by_service = e.by_service
    return m


def event_from_msg(m: TrialEvent) -> Event:
    """Return the Event of a TrialEvent."""
    return Event(EventKind(m.event), int(m.trial_index), int(m.sample_index), float(m.value),
                 m.detail, bool(m.by_service))


# --- sensor samples: one per message, and one block of them ----------------------------------
def gauge_values(n: int, counter: int, force_n: float, bridge_mv_v: float) -> tuple:
    """Return the StrainGaugeForce field values of sample ``n`` (sensor count ``counter``)."""
    return stamp_values(n) + (fmt.STRAIN_GAUGE.frame_id, counter, force_n, bridge_mv_v)


def gauge_msg(n: int, counter: int, force_n: float, bridge_mv_v: float) -> StrainGaugeForce:
    """Return the StrainGaugeForce of sample ``n`` (as ``gauge_values``)."""
    m = _stamped(StrainGaugeForce(), n, fmt.STRAIN_GAUGE.frame_id)
    m.sample_index = int(counter)
    m.force_n = float(force_n)
    m.bridge_signal_mv_per_v = float(bridge_mv_v)
    return m


def position_values(n: int, counter: int, position_m: float) -> tuple:
    """Return the LowerBarPosition field values of sample ``n``."""
    return stamp_values(n) + (fmt.POSITION.frame_id, counter, position_m)


def position_msg(n: int, counter: int, position_m: float) -> LowerBarPosition:
    """Return the LowerBarPosition of sample ``n`` (as ``position_values``)."""
    m = _stamped(LowerBarPosition(), n, fmt.POSITION.frame_id)
    m.sample_index = int(counter)
    m.position_m = float(position_m)
    return m


def resistance_values(n: int, counter: int, holding: bool, components) -> tuple:
    """Return the DeviceResistance field values of sample ``n`` (5 components, N)."""
    return stamp_values(n) + (fmt.RESISTANCE.frame_id, counter, bool(holding),
                              *np.asarray(components, dtype=np.float64).tolist())


def resistance_msg(n: int, counter: int, holding: bool, components) -> DeviceResistance:
    """Return the DeviceResistance of sample ``n`` (as ``resistance_values``)."""
    m = _stamped(DeviceResistance(), n, fmt.RESISTANCE.frame_id)
    m.sample_index = int(counter)
    m.solenoid_holding = bool(holding)
    for field, value in zip(fmt.RESISTANCE_FIELDS,
                            np.asarray(components, dtype=np.float64).tolist()):
        setattr(m, field, value)
    return m


def sensor_block_msg(steps, counters, force_n, bridge_mv_v, position_m, holding,
                     resistance, stride: int, msg: SensorBlock | None = None) -> SensorBlock:
    """
    Return the SensorBlock of one block's samples (``msg`` refilled when given).

    ``steps``: global step of each sample (evenly ``stride`` apart); ``resistance``: n x 5.
    """
    m = _stamped(SensorBlock() if msg is None else msg, steps[0], fmt.SENSOR_BLOCK.frame_id)
    m.first_sample_index = int(counters[0])
    m.first_step = int(steps[0])
    m.step_stride = int(stride)
    m.force_n = array.array('d', force_n)
    m.bridge_signal_mv_per_v = array.array('d', bridge_mv_v)
    m.position_m = array.array('d', position_m)   # (lists of floats: no per-element check)
    m.solenoid_holding = [bool(h) for h in holding]
    cols = np.asarray(resistance, dtype=np.float64).reshape(-1, 5).T
    for field, col in zip(fmt.RESISTANCE_FIELDS, cols):
        setattr(m, field, _doubles(col))
    return m


def sensor_block_values(steps, counters, force_n, bridge_mv_v, position_m, holding,
                        resistance, stride: int) -> tuple:
    """Return the SensorBlock field values (as ``sensor_block_msg``)."""
    # the five components as contiguous rows: one copy, then each packs as it is
    cols = np.ascontiguousarray(np.asarray(resistance, dtype=np.float64).reshape(-1, 5).T)
    return (stamp_values(steps[0]) + (fmt.SENSOR_BLOCK.frame_id, int(counters[0]),
                                      int(steps[0]), int(stride), force_n, bridge_mv_v,
                                      position_m, np.asarray(holding, dtype=bool))
            + tuple(cols))


# --- JawState from the model's channels ------------------------------------------------------
# JawState's numbers in .msg order are model channels (the layout's names) and the two
# recruitments, which follow a model row in ``np.concatenate((row, recruitment))``
_JAW_NUMBERS = tuple(name for _, name in _fields('jaw_interfaces', 'JawState')[2:])
_RECRUITMENT = {'closer_recruitment': L.N_CHANNELS, 'opener_recruitment': L.N_CHANNELS + 1}
_JAW_ORDER = np.array([_RECRUITMENT[n] if n in _RECRUITMENT else L.CH[n] for n in _JAW_NUMBERS])


def jaw_state_msg(n: int, counter: int, row: np.ndarray, recruitment) -> JawState:
    """Return the JawState of sample ``n`` from a model row and the two recruitments."""
    m = _stamped(JawState(), n, fmt.JAW_STATE.frame_id)
    m.sample_index = counter
    numbers = np.concatenate((row, recruitment))[_JAW_ORDER].tolist()
    for field, value in zip(_JAW_NUMBERS, numbers):
        setattr(m, field, value)
    return m


def jaw_state_values(n: int, counter: int, row: np.ndarray, recruitment) -> tuple:
    """Return the JawState field values (as ``jaw_state_msg``)."""
    numbers = np.concatenate((row, recruitment))[_JAW_ORDER].tolist()
    return stamp_values(n) + (fmt.JAW_STATE.frame_id, counter, *numbers)
