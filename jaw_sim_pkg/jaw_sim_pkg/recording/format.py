"""
The rig's recording format, defined once: channels, event codes, time base, metadata names.

Every topic is a ``Channel`` (like rosbag2_py's ``TopicMetadata``): its name in the bag, its
message type, the frame id its messages carry and whether it is latched.  On the ROS graph
the nodes use ``Channel.ros_name``, the name without its leading '/', so that a namespace
(``--ros-args -r __ns:=/rig2``) moves every topic and service of a rig; the recorder writes
the bag under ``Channel.topic`` whatever the namespace, so every bag reads alike.

Nothing here imports rclpy: analysis and synth read and write bags without ROS.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import math
import os
import time

from .. import model
from ..model.parameters import INDEX
from ..model.parameters import defaults

NS_PER_SAMPLE = 100_000        # 0.1 ms: rig sample n is stamped exactly n * 100000 ns
METADATA_RIG = 'jaw_rig'       # the recorder's record: version, parameter hash, config_json
METADATA_EXPERIMENT = 'jaw_experiment'   # the `experiment` executable's record per bag
METADATA_TRIAL_CONDITION = 'trial_condition_{}'   # one per trial, 1-based
METADATA_CALIBRATION = 'jaw_calibration'   # a calibration trial's fixture (no subject)


@dataclasses.dataclass(frozen=True)
class Channel:
    """One recorded topic: bag name, message type, frame id of its header, latched or not."""

    topic: str
    type: str
    frame_id: str = ''
    latched: bool = False     # transient-local, keep-last 1: late joiners get the last one

    @property
    def ros_name(self) -> str:
        """Return the node-relative name on the ROS graph (a namespace applies to it)."""
        return self.topic.lstrip('/')


def message_class(full_type: str):
    """Return the generated message class of 'pkg/msg/Type' (ImportError if not installed)."""
    pkg, kind, name = full_type.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


CLOCK = Channel('/clock', 'rosgraph_msgs/msg/Clock')
JAW_STATE = Channel('/jaw/state', 'jaw_interfaces/msg/JawState', 'jaw')
BAR_STATE_BLOCK = Channel('/rig/bar_state_block', 'jaw_interfaces/msg/BarStateBlock')
RESISTANCE_BLOCK = Channel('/rig/resistance_block', 'jaw_interfaces/msg/ResistanceBlock')
RESISTANCE = Channel('/device/resistance', 'jaw_interfaces/msg/DeviceResistance',
                     'unloading_device')
STRAIN_GAUGE = Channel('/sensors/strain_gauge', 'jaw_interfaces/msg/StrainGaugeForce',
                       'strain_gauge')
POSITION = Channel('/sensors/lower_bar_position', 'jaw_interfaces/msg/LowerBarPosition',
                   'lower_bar_position_sensor')
EVENTS = Channel('/rig/events', 'jaw_interfaces/msg/TrialEvent', 'rig')
# every sensor sample at the full rate, one message per lockstep block (SensorBlock)
SENSOR_BLOCK = Channel('/rig/sensor_block', 'jaw_interfaces/msg/SensorBlock', 'unloading_device')
TRIAL_CONDITION = Channel('/rig/trial_condition', 'jaw_interfaces/msg/TrialCondition',
                          latched=True)
# each running rig announces itself here (latched): a second rig on the same names refuses
RIG_RUN = Channel('/rig/run', 'jaw_interfaces/msg/RigRun', latched=True)

CHANNELS = (SENSOR_BLOCK, STRAIN_GAUGE, POSITION, RESISTANCE, JAW_STATE, EVENTS,
            TRIAL_CONDITION, CLOCK, BAR_STATE_BLOCK, RESISTANCE_BLOCK)
BY_TOPIC = {c.topic: c for c in CHANNELS + (RIG_RUN,)}
DEFAULT_TOPICS = tuple(c.topic for c in CHANNELS)
# the samples and events an analysis needs in a bag: the per-sample sensor topics, or
# (newer bags, full rate) the sensor blocks
MEASUREMENT = (STRAIN_GAUGE, POSITION, EVENTS)
MEASUREMENT_BLOCKS = (SENSOR_BLOCK, EVENTS)
RESISTANCE_FIELDS = ('f_resistance_n', 'f_offset_n', 'f_magnet_n', 'f_vibration_n', 'f_end_n')

# services, node-relative like the topics
SERVICE_ARM = 'device/arm_solenoid'
SERVICE_RELEASE = 'device/release_solenoid'
SERVICE_START_TRIAL = 'rig/start_trial'


class EventKind(enum.IntEnum):
    """TrialEvent.event values."""

    LOADING = 0
    ARMED = 1
    RELEASED = 2
    IMPACT = 3
    TRIAL_DONE = 4


EVENT_NAMES = tuple(k.name for k in EventKind)
# the events a killed recorder must never lose: the writer flushes the file at each
FLUSH_TOPICS = frozenset((EVENTS.topic, TRIAL_CONDITION.topic))


def tuned_opener_force_n() -> float:
    """Return the registry's Fopeners [N], used by a condition without its own."""
    return float(defaults()[INDEX['opener_force']])


def opener_force_n(cond: model.Condition, params=None) -> float:
    """Return the opener force [N] a trial of ``cond`` runs with under ``params``."""
    if cond.opener_force_n is not None:
        return float(cond.opener_force_n)
    p = defaults() if params is None else params
    return float(p[INDEX['opener_force']])


def condition_fields(cond: model.Condition, params=None) -> dict:
    """
    Return the TrialCondition fields (SI) of ``cond``: true opener force, and if it is set.

    ``opener_force_pinned`` tells a condition that sets the opener force from one that
    leaves it to the subject (the model's Fopeners under ``params``, given for reference).
    """
    return {'initial_force_n': float(cond.fstart_n),
            'mouth_opening_m': float(cond.mouth_opening_m),
            'travel_distance_m': float(cond.travel_m),
            'opener_force_n': opener_force_n(cond, params),
            'opener_force_pinned': cond.opener_force_n is not None,
            'free_jaw': bool(cond.free_jaw), 'label': cond.label}


def _flag(value) -> bool:
    return value.lower() == 'true' if isinstance(value, str) else bool(value)


def condition_from_fields(f) -> model.Condition:
    """
    Return the Condition of TrialCondition fields (a message, or a metadata dict of strings).

    The one rule for the opener force: it belongs to the condition only when pinned;
    otherwise it is the subject's own (None), so that a refit of ``opener_force`` moves it.
    Bags written before the ``opener_force_pinned`` field count the registry's tuned value,
    0 or an empty field as not pinned.
    """
    get = (f.get if isinstance(f, dict) else lambda k, d=None: getattr(f, k, d))
    try:
        opener = float(get('opener_force_n') or 0.0)
    except ValueError:
        opener = 0.0
    pinned = get('opener_force_pinned', None)
    if pinned is None:
        pinned = opener != tuned_opener_force_n()
    if not _flag(pinned) or not math.isfinite(opener) or opener <= 0.0:
        opener = None
    return model.Condition(float(get('initial_force_n')), float(get('mouth_opening_m')),
                           float(get('travel_distance_m')), opener,
                           _flag(get('free_jaw', False)))


def default_bag_path(cond: model.Condition, directory: str = 'bags', now: float | None = None):
    """bags/<timestamp>_<condition label>.mcap (local time); _2, _3 ... if that one exists."""
    stamp = time.strftime('%Y%m%dT%H%M%S', time.localtime(time.time() if now is None else now))
    base = f'{directory}/{stamp}_{cond.label}'
    path, k = f'{base}.mcap', 1
    while os.path.exists(path):
        k += 1
        path = f'{base}_{k}.mcap'
    return path
