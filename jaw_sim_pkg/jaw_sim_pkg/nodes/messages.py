"""
Shared by the rig's nodes: QoS, topic types, rig parameters, and rig <-> message records.

The conversions are exact (float64 in, float64 out), so the ROS rig and
``rig.lockstep.run_offline`` see the same numbers.  Topic names, frame ids and the
condition's rule for the opener force come from ``recording.format``.
"""

from __future__ import annotations

import array
import importlib
import math
import signal
import sys

import numpy as np
import rclpy
import yaml
from builtin_interfaces.msg import Time
from jaw_interfaces.msg import (BarStateBlock, JawState, ResistanceBlock, SensorBlock,
                                TrialCondition, TrialEvent)
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import model
from ..model import layout as L
from ..recording import format as fmt
from ..recording.cdr import _fields
from ..rig import config as rc
from ..rig.config import DT_S
from ..rig.jaw_simulator import Linearization
from ..rig.lockstep import BarBlock, Command, Event, EventKind, ResistanceReply

# Every rig topic: reliable, keep-all.  No sample may be dropped: the lockstep and the bag
# (contiguous sample indices) rely on it.
RELIABLE_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE, depth=0)
# The trial condition is state: late joiners get the current one.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_of(channel: fmt.Channel) -> QoSProfile:
    """Return the QoS every node uses for ``channel``."""
    return LATCHED if channel.latched else RELIABLE_ALL


def message_class(full_type: str):
    """Return the generated message class of 'pkg/msg/Type'."""
    pkg, kind, name = full_type.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


# each rig topic's message class, from its channel's type (recording.format)
TOPIC_TYPES = {ch.topic: message_class(ch.type) for ch in fmt.CHANNELS}

NS_PER_SAMPLE = fmt.NS_PER_SAMPLE


# --- parameters ----------------------------------------------------------------------------
def declare_rig_parameters(node) -> dict:
    """
    Declare every rig parameter on ``node`` (any type accepted) and return name -> value.

    Dynamic typing because ``-p initial_force:=100`` arrives as an INTEGER; the types and
    ranges are checked by rig.config, which can say in one sentence what is wrong.
    """
    values = {}
    for spec in rc.SPECS:
        param = node.declare_parameter(
            spec.name, spec.default,
            ParameterDescriptor(description=spec.description, dynamic_typing=True))
        values[spec.name] = _plain(param.value)
    return values


def unknown_overrides(node) -> list:
    """Parameter names given with -p that no rig parameter (nor use_sim_time) answers to."""
    known = set(rc.SPEC) | {'use_sim_time', 'start_type_description_service'}
    return sorted(set(node._parameter_overrides) - known)


def _plain(value):
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return list(value)
    return value


def cli_parameter_overrides(argv, node_name: str) -> dict:
    """
    Name -> value of the ``-p name:=value`` items of a command line, the last one winning.

    rcl keeps a value per YAML type, so after ``--params-file`` with ``sample_rate_hz:
    10000`` a ``-p sample_rate_hz:=5000.0`` of the other numeric type is silently lost;
    reading the command line again makes every ``-p`` take effect, of either type.
    """
    out, in_ros = {}, False
    argv = list(sys.argv if argv is None else argv)
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(argv):
            name, sep, text = argv[i + 1].partition(':=')
            if not sep:
                continue
            scope, _, name = name.rpartition(':')
            if scope not in ('', '*', node_name):
                continue
            try:
                out[name] = yaml.safe_load(text)
            except yaml.YAMLError:
                out[name] = text
    return out


def config_from_node(node, params=None, argv=None) -> rc.RigConfig:
    """
    Declare the rig parameters on a node and validate them (raises ConfigError).

    ``argv``: the command line the node's context was made from (None: sys.argv), whose
    ``-p`` items override what rcl reports (see ``cli_parameter_overrides``).
    """
    values = declare_rig_parameters(node)
    unknown = unknown_overrides(node)
    if unknown:
        raise rc.ConfigError(f'unknown parameter {unknown[0]}; known parameters: '
                             f'{", ".join(rc.SPEC)}.')
    for name, value in cli_parameter_overrides(argv, node.get_name()).items():
        if name in values:
            values[name] = _plain(value)
    return rc.RigConfig.from_values(values, params)


# --- time ------------------------------------------------------------------------------------
def stamp_of_sample(n: int) -> Time:
    ns = int(n) * NS_PER_SAMPLE
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample_of_stamp(stamp) -> int:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // NS_PER_SAMPLE


# --- lockstep records <-> messages ---------------------------------------------------------
def _doubles(a) -> array.array:
    return array.array('d', np.ascontiguousarray(a, dtype=np.float64).tobytes())


def bar_block_to_msg(b: BarBlock, run_id: int = 0) -> BarStateBlock:
    m = BarStateBlock()
    m.run_id = run_id
    m.block_index = b.block_index
    m.t_start_s = (b.first_sample - 1) * DT_S
    m.dt_s = DT_S
    m.steps = b.steps
    # array.array: rclpy takes it without checking each element
    m.lower_bar_position_m = _doubles(b.x_m)
    m.lower_bar_velocity_m_s = _doubles(b.v_m_s)
    m.f_output_n = _doubles(b.f_n)
    m.first_sample_index = b.first_sample
    m.trial_index = b.trial_index
    m.mandible_position_m = _doubles(b.xm_m)
    m.mandible_velocity_m_s = _doubles(b.vm_m_s)
    m.subject_phase = b.phase.tobytes()
    return m


def bar_block_from_msg(m: BarStateBlock) -> BarBlock:
    return BarBlock(int(m.block_index), int(m.first_sample_index), int(m.trial_index),
                    np.asarray(m.lower_bar_position_m, dtype=np.float64),
                    np.asarray(m.lower_bar_velocity_m_s, dtype=np.float64),
                    np.asarray(m.f_output_n, dtype=np.float64),
                    np.asarray(m.mandible_position_m, dtype=np.float64),
                    np.asarray(m.mandible_velocity_m_s, dtype=np.float64),
                    np.frombuffer(bytes(m.subject_phase), dtype=np.uint8).copy())


def condition_to_msg(c: model.Condition | None, p=None) -> TrialCondition:
    """Return the TrialCondition of ``c``, true opener force under parameters ``p``."""
    if c is None:
        return TrialCondition()
    return TrialCondition(**fmt.condition_fields(c, p))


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


def reply_to_msg(r: ResistanceReply, first_sample: int, run_id: int = 0) -> ResistanceBlock:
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


def reply_from_msg(m: ResistanceBlock) -> ResistanceReply:
    cond = None
    if m.command == Command.START_TRIAL:
        cond = fmt.condition_from_fields(m.condition)
    lin = Linearization(m.f_resistance_n, m.df_dx_n_per_m, m.df_dv_n_s_per_m, m.df_dt_n_per_s,
                        m.x_ref_m, m.v_ref_m_s, m.t_ref_s)
    return ResistanceReply(int(m.block_index), int(m.steps), bool(m.solenoid_holding), lin,
                           int(m.rollback_sample_index), Command(m.command),
                           int(m.trial_index), cond)


def event_to_msg(e: Event) -> TrialEvent:
    m = TrialEvent()
    m.header.stamp = stamp_of_sample(e.sample)
    m.header.frame_id = fmt.EVENTS.frame_id
    m.event = int(e.kind)
    m.trial_index = e.trial_index
    m.value = e.value if math.isfinite(e.value) else float('nan')
    m.detail = e.detail
    m.sample_index = e.sample
    m.by_service = e.by_service
    return m


def event_from_msg(m: TrialEvent) -> Event:
    return Event(EventKind(m.event), int(m.trial_index), int(m.sample_index), float(m.value),
                 m.detail, bool(m.by_service))


def sensor_block_msg(steps, counters, force_n, bridge_mv_v, position_m, holding,
                     resistance, stride: int, msg: SensorBlock | None = None) -> SensorBlock:
    """
    Return the SensorBlock of one block's samples (``msg`` refilled when given).

    ``steps``: global step of each sample (evenly ``stride`` apart); ``resistance``: n x 5.
    """
    m = SensorBlock() if msg is None else msg
    m.header.stamp = stamp_of_sample(steps[0])
    m.header.frame_id = fmt.SENSOR_BLOCK.frame_id
    m.first_sample_index = int(counters[0])
    m.first_step = int(steps[0])
    m.step_stride = int(stride)
    m.force_n = array.array('d', force_n)
    m.bridge_signal_mv_per_v = array.array('d', bridge_mv_v)
    m.position_m = array.array('d', position_m)   # (lists of floats: no per-element check)
    m.solenoid_holding = [bool(h) for h in holding]
    cols = np.asarray(resistance, dtype=np.float64).reshape(-1, 5).T
    (m.f_resistance_n, m.f_offset_n, m.f_magnet_n, m.f_vibration_n,
     m.f_end_n) = (_doubles(c) for c in cols)
    return m


# --- the same records as flattened field values (recording.cdr encodes them) -------------
# The rig publishes its high-rate messages as CDR bytes packed from these tuples: the field
# order is the .msg order (tests/test_recording_format.py checks each against rclpy).
def stamp_values(n: int) -> tuple[int, int]:
    """Return (sec, nanosec) of sample ``n``'s stamp."""
    return divmod(int(n) * NS_PER_SAMPLE, 1_000_000_000)


def bar_block_values(b: BarBlock, run_id: int = 0) -> tuple:
    """Return the BarStateBlock field values of ``b`` (as ``bar_block_to_msg``)."""
    return (b.block_index, (b.first_sample - 1) * DT_S, DT_S, b.steps, b.x_m, b.v_m_s, b.f_n,
            b.first_sample, b.trial_index, b.xm_m, b.vm_m_s, b.phase.tobytes(), run_id)


_NO_CONDITION = (0.0, 0.0, 0.0, 0.0, False, '', False)


def reply_values(r: ResistanceReply, first_sample: int, run_id: int = 0) -> tuple:
    """Return the ResistanceBlock field values of ``r`` (as ``reply_to_msg``)."""
    lin = r.lin
    if r.condition is None:
        cond = _NO_CONDITION
    else:
        f = fmt.condition_fields(r.condition)
        cond = (f['initial_force_n'], f['mouth_opening_m'], f['travel_distance_m'],
                f['opener_force_n'], f['free_jaw'], f['label'], f['opener_force_pinned'])
    return (r.block_index, (first_sample - 1) * DT_S, lin.f0_n, lin.dfdx_n_m, lin.dfdv_n_s_m,
            lin.x0_m, lin.v0_m_s, r.holding, first_sample, r.steps, lin.dfdt_n_s, lin.t0_s,
            r.rollback_sample, int(r.command), r.trial_index) + cond + (run_id,)


def sensor_block_values(steps, counters, force_n, bridge_mv_v, position_m, holding,
                        resistance, stride: int) -> tuple:
    """Return the SensorBlock field values (as ``sensor_block_msg``)."""
    cols = np.asarray(resistance, dtype=np.float64).reshape(-1, 5).T
    return (stamp_values(steps[0]) + (fmt.SENSOR_BLOCK.frame_id, int(counters[0]),
                                      int(steps[0]), int(stride), force_n, bridge_mv_v,
                                      position_m, np.asarray(holding, dtype=bool))
            + tuple(cols))


# --- JawState from the model's channels ----------------------------------------------------
_JAW_FIELDS = (
    ('f_output_n', 'f_output_n'),
    ('closer_active_force_n', 'closer_active_force_n'),
    ('closer_passive_force_n', 'closer_passive_force_n'),
    ('closer_tendon_force_n', 'closer_tendon_force_n'),
    ('closer_fibre_length_m', 'closer_fibre_length_m'),
    ('closer_fibre_velocity_m_s', 'closer_fibre_velocity_m_s'),
    ('closer_tendon_length_m', 'closer_tendon_length_m'),
    ('closer_tendon_velocity_m_s', 'closer_tendon_velocity_m_s'),
    ('opener_active_force_n', 'opener_active_force_n'),
    ('opener_passive_force_n', 'opener_passive_force_n'),
    ('opener_tendon_force_n', 'opener_tendon_force_n'),
    ('opener_fibre_length_m', 'opener_fibre_length_m'),
    ('opener_fibre_velocity_m_s', 'opener_fibre_velocity_m_s'),
    ('opener_tendon_length_m', 'opener_tendon_length_m'),
    ('opener_tendon_velocity_m_s', 'opener_tendon_velocity_m_s'),
    ('mandible_position_m', 'mandible_position_m'),
    ('mandible_velocity_m_s', 'mandible_velocity_m_s'),
    ('lower_bar_position_m', 'lower_bar_position_m'),
    ('lower_bar_velocity_m_s', 'lower_bar_velocity_m_s'),
)
_JAW_SLOTS = tuple((field, L.CH[ch]) for field, ch in _JAW_FIELDS)


def jaw_state_msg(n: int, counter: int, row: np.ndarray, recruitment) -> JawState:
    m = JawState()
    m.header.stamp = stamp_of_sample(n)
    m.header.frame_id = fmt.JAW_STATE.frame_id
    m.sample_index = counter
    values = row.tolist()
    for field, i in _JAW_SLOTS:
        setattr(m, field, values[i])
    m.closer_recruitment = float(recruitment[0])
    m.opener_recruitment = float(recruitment[1])
    return m


# JawState's numbers in .msg order, as indices into a model row followed by the two
# recruitments (the field names are the layout's channel names)
_JAW_NUMBERS = [name for _, name in _fields('jaw_interfaces', 'JawState')[2:]]
_RECRUITMENT = {'closer_recruitment': L.N_CHANNELS, 'opener_recruitment': L.N_CHANNELS + 1}
_JAW_ORDER = np.array([_RECRUITMENT[n] if n in _RECRUITMENT else L.CH[n] for n in _JAW_NUMBERS])


def jaw_state_values(n: int, counter: int, row: np.ndarray, recruitment) -> tuple:
    """Return the JawState field values (as ``jaw_state_msg``)."""
    numbers = np.concatenate((row, recruitment))[_JAW_ORDER].tolist()
    return stamp_values(n) + (fmt.JAW_STATE.frame_id, counter, *numbers)


# --- entry points ----------------------------------------------------------------------------
def split_ros_args(argv):
    """Return (own arguments, ['--ros-args', ...]) of a command line."""
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def spin_until_finished(make_node, prog: str, args=None) -> int:
    """
    Run one node alone until it is finished (ros2/examples style ``main``).

    A configuration error: one line on stderr, exit code 2.  SIGINT/SIGTERM end the spin
    between two callbacks (``StopFlag``), without a traceback.
    """
    with rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO):
        stop = StopFlag()
        try:
            node = make_node()
        except rc.ConfigError as error:
            print(f'{prog}: {error}', file=sys.stderr)
            return 2
        try:
            while not stop and not node.finished:
                rclpy.spin_once(node, timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        finally:
            node.destroy_node()
    return 0


class StopFlag:
    """
    SIGINT and SIGTERM set this flag, nothing else: the spin loop stops between callbacks.

    rclpy's own handlers shut the context down from inside the signal, while a callback may
    be publishing, which is what gave tracebacks and half-written chunks.
    """

    def __init__(self):
        self.signal = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._set)

    def _set(self, signum, frame) -> None:
        self.signal = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return self.signal is not None
