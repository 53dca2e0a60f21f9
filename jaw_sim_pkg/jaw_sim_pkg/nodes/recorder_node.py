"""
ROS 2 node that records rig topics into an MCAP file laid out as rosbag2 writes it.

Subscriptions are reliable with keep-all history and take each message as the CDR bytes it
arrived in (``raw=True``), which is what rosbag2 records: the same encoding as
``rclpy.serialization.serialize_message`` (tests/test_rig_ros.py decodes and re-serializes
them), without a decode/encode round trip per message, which at 30 000 messages per
simulated second would cost the recorder about as much again as everything else.  (Fast CDR
leaves alignment padding uninitialized either way, so two runs agree in every decoded value,
not in every byte.)  Under rclpy's Python executors a callback drains everything its
subscription holds (``drain``): they take one message per subscription per wait, while the
device publishes ten per block, and the backlog would stall the reliable publishers.  The
events executor (the rig's) delivers every message by itself, and draining there only costs
time.

log_time and publish_time are the simulated time of the message (its header stamp; for
messages without a header the latest simulated time seen), as ``rosbag2 record
--use-sim-time`` gives; the times in the rig's bags are therefore the same from run to
run.

Metadata records: 'jaw_rig' (software version, parameter hash, configuration, condition) at
the start and 'trial_condition_<i>' for each trial.  SIGINT and SIGTERM end the spin;
``close()`` in the ``finally`` writes the summary, so the file is always complete.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from .. import __version__, model
from ..model.parameters import parameter_hash
from ..rig import config as rc
from ..rig.config import ConfigError
from . import messages as mm
from .mcap_bag import McapBagWriter, type_name


_STAMP = struct.Struct('<iI')      # builtin_interfaces/Time in little-endian CDR
_STAMP_BE = struct.Struct('>iI')


def _stamped_first(msg_type) -> bool:
    """Tell whether the CDR payload starts with a time stamp (a Header or a Time first)."""
    first = next(iter(msg_type.get_fields_and_field_types().values()))
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


def software_version() -> str:
    """Package version plus the git commit of the source tree when there is one."""
    try:
        import pathlib
        here = pathlib.Path(__file__).resolve().parent
        rev = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=here,
                             capture_output=True, text=True, timeout=5)
        if rev.returncode == 0 and rev.stdout.strip():
            return f'jaw_sim_pkg {__version__} ({rev.stdout.strip()})'
    except (OSError, subprocess.SubprocessError):
        pass
    return f'jaw_sim_pkg {__version__}'


def recorder_metadata(config: rc.RigConfig, params) -> dict:
    """Return the bag's 'jaw_rig' metadata record (the ROS recorder and offline bags share it)."""
    p = model.defaults() if params is None else params
    cond = config.condition()
    return {
        'software_version': software_version(),
        'parameter_hash': parameter_hash(p),
        'condition': cond.label,
        'initial_force_n': cond.fstart_n, 'mouth_opening_m': cond.mouth_opening_m,
        'travel_distance_m': cond.travel_m,
        'opener_force_n': mm.condition_to_msg(cond, p).opener_force_n,
        'free_jaw': cond.free_jaw,
        # every rig parameter in CLI units: RigConfig.from_values(json.loads(...)) rebuilds
        # the configuration, e.g. to replay the bag with lockstep.run_offline
        'config_json': json.dumps(config.cli_values(), sort_keys=True),
    }


class RecorderNode(Node):
    """Record the configured topics into one MCAP file until closed."""

    def __init__(self, config: rc.RigConfig | None = None, params=None, path: str | None = None,
                 name: str = 'recorder', drain: bool = True, **kwargs):
        super().__init__(name, **kwargs)
        self.config = config if config is not None else mm.config_from_node(self, params)
        p = model.defaults() if params is None else params
        cond = self.config.condition()
        self.path = path or self.config.bag_path or rc.default_bag_path(cond)
        self.writer = McapBagWriter(self.path)
        self.writer.add_metadata('jaw_rig', recorder_metadata(self.config, p))
        self.received = {}
        self._drain = drain
        self._sim_time_ns = 0
        self._subs = {}
        for topic in self.config.topics:
            msg_type = mm.TOPIC_TYPES.get(topic)
            if msg_type is None:
                self.get_logger().warn(f'{topic}: not a rig topic, not recorded')
                continue
            self._subscribe(topic, msg_type)

    def _subscribe(self, topic, msg_type) -> None:
        full = type_name(msg_type)
        latched = topic == rc.TOPIC_TRIAL_CONDITION
        self.writer.add_topic(topic, full, latched=latched)
        self.received[topic] = 0
        stamped = _stamped_first(msg_type)
        qos = mm.LATCHED if latched else mm.RELIABLE_ALL
        holder = {}

        def record(data: bytes) -> None:
            if stamped:
                # after the 4-byte encapsulation header, whose 2nd byte says the byte order
                sec, nsec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
                t = sec * 1_000_000_000 + nsec
                if t > self._sim_time_ns:
                    self._sim_time_ns = t
            else:
                t = self._sim_time_ns
            self.writer.write(topic, data, t, t)
            self.received[topic] += 1
            if latched:
                self._trial_condition(deserialize_message(data, msg_type))

        def callback(data: bytes) -> None:
            if self.writer.closed:
                return
            record(data)
            if not self._drain:
                return
            sub = holder['sub']
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(msg_type, True)
                    if taken is None:
                        break
                    record(taken[0])

        holder['sub'] = self.create_subscription(msg_type, topic, callback, qos, raw=True)
        self._subs[topic] = holder['sub']

    def _trial_condition(self, c) -> None:
        self.writer.add_metadata(f'trial_condition_{self.received[rc.TOPIC_TRIAL_CONDITION]}', {
            'label': c.label, 'initial_force_n': c.initial_force_n,
            'mouth_opening_m': c.mouth_opening_m, 'travel_distance_m': c.travel_distance_m,
            'opener_force_n': c.opener_force_n, 'free_jaw': c.free_jaw})

    def subscribed(self) -> bool:
        """Tell whether every recorded topic has a publisher matched to it."""
        for topic, sub in self._subs.items():
            if self.count_publishers(topic) < 1 or sub.get_publisher_count() < 1:
                return False
        return True

    def close(self) -> None:
        """Write the summary section and close the file (safe to call twice)."""
        if not self.writer.closed:
            self.writer.close()
            text = f'bag closed: {self.path} ({sum(self.received.values())} messages)'
            if self.context.ok():
                self.get_logger().info(text)
            else:   # after SIGINT/SIGTERM the context is gone, and with it /rosout
                print(f'[recorder] {text}', file=sys.stderr)


def main(args=None):
    """Record the rig's topics until SIGINT/SIGTERM."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = RecorderNode()
        except ConfigError as error:
            print(f'recorder: {error}', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
