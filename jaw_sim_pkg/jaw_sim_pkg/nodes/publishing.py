"""
Publishers of the rig: counted, and recorded in-process at the moment they publish.

A ``RigPublisher`` hands each message first to the rig's ``BagSink`` (when the rig records
that topic) and then to DDS.  The bag therefore holds exactly what this rig published, in
the order it published it, whatever else runs on the same topics; nothing is in flight
between publisher and bag when a signal or a SIGKILL arrives; and the recorder's counts
are the publishers' counts.  External subscribers (a standalone ``recorder``, ``trigger``,
monitoring tools) get every message over DDS as before.
"""

from __future__ import annotations

import time

from rclpy.serialization import serialize_message

from ..recording import format as fmt
from ..recording import messages as msgs
from ..recording.cdr import Encoder
from ..recording.mcap_writer import McapBagWriter
from . import messages as mm

_SECOND_NS = 1_000_000_000


def stamp_ns(msg) -> int | None:
    """Return the simulated time of a message [ns]: header stamp, Clock time, or None."""
    stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
    if stamp is None:
        stamp = getattr(msg, 'clock', None)
    if stamp is None:
        return None
    return stamp.sec * _SECOND_NS + stamp.nanosec


class BagSink:
    """
    Write messages to one MCAP bag as the recorder does (log time = simulated time).

    Unstamped messages (the trial condition, the lockstep replies) take the latest
    simulated time seen, as ``rosbag2 record --use-sim-time`` gives.
    """

    def __init__(self, writer: McapBagWriter, topics):
        self.writer = writer
        self.topics = frozenset(topics)
        self.counts = {}
        self.sim_time_ns = 0
        for topic in topics:
            if topic in msgs.TOPIC_TYPES:
                ch = fmt.BY_TOPIC[topic]
                writer.add_topic(topic, ch.type, latched=ch.latched)
                self.counts[topic] = 0

    def record(self, topic: str, msg) -> None:
        """Serialize and write ``msg`` (the publishers call this)."""
        if topic in self.counts:
            self.write(topic, serialize_message(msg), stamp_ns(msg))
            if topic == fmt.TRIAL_CONDITION.topic:
                self.condition_metadata(msg)

    def write(self, topic: str, data: bytes, t_ns: int | None) -> None:
        """Write serialized ``data`` stamped ``t_ns`` (None: the latest simulated time)."""
        if t_ns is None:
            t_ns = self.sim_time_ns
        elif t_ns > self.sim_time_ns:
            self.sim_time_ns = t_ns
        self.writer.write(topic, data, t_ns, t_ns)
        self.counts[topic] += 1

    def condition_metadata(self, c) -> None:
        """Write the trial_condition_<i> metadata record of the i-th TrialCondition."""
        i = self.counts[fmt.TRIAL_CONDITION.topic]
        self.writer.add_metadata(fmt.METADATA_TRIAL_CONDITION.format(i), msgs.condition_record(c))


class RigPublisher:
    """A publisher on one rig channel that counts its messages and records them first."""

    # how often [wall s] the matched subscriptions are counted again: counting costs more
    # than packing a message, and a subscriber that joins a volatile topic misses the
    # messages before it anyway
    MATCH_EVERY_S = 0.02

    def __init__(self, node, channel: fmt.Channel, sink: BagSink | None = None):
        self.channel = channel
        self.topic = channel.topic
        self.count = 0
        self._sink = sink if sink is not None and channel.topic in sink.counts else None
        self._pub = node.create_publisher(msgs.TOPIC_TYPES[channel.topic], channel.ros_name,
                                          mm.qos_of(channel))
        self._encoder = Encoder.of(channel.type)
        self._matched = 0
        self._matched_at = -float('inf')

    def _send(self) -> bool:
        """Tell whether DDS should get the message (latched: always, for late joiners)."""
        if self.channel.latched:
            return True
        now = time.monotonic()
        if now - self._matched_at > self.MATCH_EVERY_S:
            self._matched = self._pub.get_subscription_count()
            self._matched_at = now
        return self._matched > 0

    def publish(self, msg) -> None:
        """
        Record ``msg`` (so a crash right after cannot lose it), then send it.

        A message no subscriber is matched to is not handed to DDS, which would only
        serialize it for nobody.
        """
        if self._sink is not None:
            self._sink.record(self.topic, msg)
        if self._send():
            self._pub.publish(msg)
        self.count += 1

    def publish_values(self, values, t_ns: int | None = None) -> None:
        """
        Publish the message of flattened field ``values`` (``recording.cdr``), stamped ``t_ns``.

        ``t_ns`` is the simulated time the bag logs it at (None: the latest one, for the
        unstamped lockstep messages).  Recorded first, then sent, as ``publish``.
        """
        send = self._send()
        if self._sink is not None or send:      # nobody to take it: not even packed
            data = self._encoder.encode(values)
            if self._sink is not None:
                self._sink.write(self.topic, data, t_ns)
            if send:
                self._pub.publish(data)
        self.count += 1

    def get_subscription_count(self) -> int:
        """Count the matched subscriptions on the ROS graph."""
        return self._pub.get_subscription_count()
