"""
ROS 2 node that records rig topics from DDS into an MCAP file laid out as rosbag2 writes it.

The `rig` records its own nodes in-process (``nodes.publishing``); this node is the
standalone `recorder`, for nodes running in other processes.  Subscriptions are reliable,
keep-all, and take each message as the CDR bytes it arrived in (``raw=True``), as rosbag2
records.  Under rclpy's Python executors a callback drains everything its subscription
holds (``drain``): they take one message per subscription per wait, while the device
publishes ten per block.  Topics are subscribed by their node-relative names, so
``-r __ns:=/rig2`` records that rig; the bag names them as every rig bag does.

log_time and publish_time are the simulated time of the message (its header stamp; for
messages without a header the latest simulated time seen), as ``rosbag2 record
--use-sim-time`` gives.  SIGINT and SIGTERM stop the spin between callbacks; ``close()``
writes the summary, so the file is always complete.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from ..recording import format as fmt
from ..recording import messages as msgs
from ..recording.mcap_writer import McapBagWriter, RecordingError
from ..recording.metadata import rig_metadata, software_version  # noqa: F401  (re-export)
from ..rig import config as rc
from ..rig.config import ConfigError
from . import messages as mm
from .stop_flag import StopFlag
from .publishing import BagSink


def recorder_metadata(config: rc.RigConfig, params, run_id: int = 0) -> dict:
    """Return the bag's 'jaw_rig' metadata record of a rig run with ``config``."""
    return rig_metadata(config.condition(), config.cli_values(), params, run_id)


def open_bag(config: rc.RigConfig, params=None, path: str | None = None, run_id: int = 0,
             chunk_span_ns: int | None = 1_000_000, overwrite: bool | None = None
             ) -> McapBagWriter:
    """Open the run's bag with its metadata (raises RecordingError with one sentence)."""
    path = path or config.bag_path or fmt.default_bag_path(config.condition())
    writer = McapBagWriter(path, overwrite=config.overwrite if overwrite is None else overwrite,
                           chunk_span_ns=chunk_span_ns)
    writer.add_metadata(fmt.METADATA_RIG, recorder_metadata(config, params, run_id))
    return writer


class RecorderNode(Node):
    """Record the configured topics into one MCAP file until closed."""

    def __init__(self, config: rc.RigConfig | None = None, params=None, path: str | None = None,
                 name: str = 'recorder', drain: bool = True, **kwargs):
        super().__init__(name, **kwargs)
        self.config = config if config is not None else mm.config_from_node(self, params)
        self.writer = open_bag(self.config, params, path)
        self.path = self.writer.path
        unknown = [t for t in self.config.topics if t not in msgs.TOPIC_TYPES]
        for topic in unknown:
            self.get_logger().warn(f'{topic}: not a rig topic, not recorded')
        self.sink = BagSink(self.writer, [t for t in self.config.topics if t not in unknown])
        self.received = self.sink.counts
        self._drain = drain
        self._subs = {}
        for topic in self.received:
            self._subscribe(fmt.BY_TOPIC[topic], msgs.TOPIC_TYPES[topic])

    def _subscribe(self, channel: fmt.Channel, msg_type) -> None:
        topic = channel.topic
        stamped = msgs.stamped_first(msg_type)
        holder = {}

        def record(data: bytes) -> None:
            t = msgs.cdr_stamp_ns(data) if stamped else None
            self.sink.write(topic, data, t)
            if channel.latched:
                self.sink.condition_metadata(deserialize_message(data, msg_type))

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

        holder['sub'] = self.create_subscription(msg_type, channel.ros_name, callback,
                                                 mm.qos_of(channel), raw=True)
        self._subs[topic] = holder['sub']

    def subscribed(self) -> bool:
        """Tell whether every recorded topic has a publisher matched to it."""
        for topic, sub in self._subs.items():
            if (self.count_publishers(fmt.BY_TOPIC[topic].ros_name) < 1
                    or sub.get_publisher_count() < 1):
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


def main(args=None, stop=None):
    """Record the rig's topics until SIGINT/SIGTERM (``stop``: the flag they set)."""
    with rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO):
        stop = StopFlag() if stop is None else stop
        if stop:            # stopped while starting: no file begun
            return 0
        try:
            node = RecorderNode()
        except (ConfigError, RecordingError) as error:
            print(f'recorder: {error}', file=sys.stderr)
            return 2
        try:
            while not stop:
                rclpy.spin_once(node, timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        finally:
            node.close()
            node.destroy_node()
    return 0


if __name__ == '__main__':
    from jaw_sim_pkg.nodes.entry import run_main
    sys.exit(run_main(main))
