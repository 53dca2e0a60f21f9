"""
The `replay` executable: play a rig bag's messages on their topics, as `ros2 bag play` does.

    replay bags/F100_MO33.5_TD3.7_S01_R1.mcap
    replay BAG --rate 0.1 --start-offset 0.15 --topics /sensors/strain_gauge /rig/events
    replay BAG --loop                               # until Ctrl-C

Messages go out in the order of their recorded (log) times, each topic in its recorded
order, at the recorded pace times ``--rate``, each as the CDR bytes the recorder stored (no
decode/encode round trip), with the QoS the bag's channels record (the trial condition
latched).  ``--start-offset`` skips the
first seconds of the bag.  ``--wait-for-subscribers`` holds the start until every played
topic has a subscriber (reliable, volatile publishers deliver nothing to a subscriber that
is not there yet).  Before it exits the replay waits until reliable subscribers acknowledged
every message.  A subscriber too slow for a keep-all publisher makes the replay wait (it
retries the publish) rather than drop; a message it still cannot send within
``ACK_TIMEOUT_S`` is counted and reported as dropped.  When the replay falls behind the
recorded pace by more than ``BEHIND_S`` it says so once, and the final line gives the
largest lag.  Topics are published by their node-relative names, so ``-r __ns:=/rig2``
plays into that namespace.

A bag that cannot be played (missing, empty, corrupt, or without the asked topics) gives one
line on stderr and exit code 2; a truncated bag is played up to its last complete message
after a warning.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import rclpy
import yaml
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..analysis import bags
from ..recording import format as fmt
from .messages import split_ros_args

ACK_TIMEOUT_S = 10.0
BEHIND_S = 0.1         # lag behind the recorded pace that is worth a warning


def schedule(messages, rate: float = 1.0, start_offset_s: float = 0.0):
    """
    Return (seconds after the start, message) for one pass.

    ``messages``: analysis.bags.RawMessage in recording (file) order.  They play in the order
    of their log times, except that a topic never changes its recorded order: a message
    stamped before the one recorded ahead of it on its topic (the rig's ARMED event, stamped
    at the sample before its trial's LOADING) plays right after that one.  The first message
    at or after the bag's start plus ``start_offset_s`` plays at 0; ties keep file order.
    """
    if rate <= 0.0:
        raise ValueError(f'rate = {rate:g} must be > 0')
    latest: dict = {}
    keyed = []
    for m in messages:
        latest[m.topic] = max(latest.get(m.topic, m.log_time_ns), m.log_time_ns)
        keyed.append((latest[m.topic], m))
    keyed.sort(key=lambda km: km[0])          # stable: ties keep file order
    if not keyed:
        return []
    t0 = keyed[0][0] + int(round(start_offset_s * 1e9))
    return [((k - t0) * 1e-9 / rate, m) for k, m in keyed if k >= t0]


def qos_of(channel_metadata: dict):
    """Return the QoS the bag recorded for a channel (rosbag2's offered_qos_profiles)."""
    text = channel_metadata.get('offered_qos_profiles', '')
    try:
        profiles = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        profiles = None
    p = profiles[0] if isinstance(profiles, list) and profiles else {}
    history = str(p.get('history', 'keep_all')).lower()
    depth = int(p.get('depth', 0) or 0)
    reliable = str(p.get('reliability', 'reliable')).lower() != 'best_effort'
    latched = str(p.get('durability', 'volatile')).lower() == 'transient_local'
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if history == 'keep_last' else HistoryPolicy.KEEP_ALL,
        depth=max(depth, 1) if history == 'keep_last' else 0,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def _parser() -> argparse.ArgumentParser:
    first, examples = __doc__.strip().split('\n\n')[:2]
    p = argparse.ArgumentParser(prog='replay', description=f'{first}\n\n{examples}',
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', help='MCAP bag to play')
    p.add_argument('--rate', '-r', type=float, default=1.0,
                   help='playback speed factor (default %(default)s = recorded pace)')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='start S seconds into the bag (default 0)')
    p.add_argument('--loop', '-l', action='store_true', help='play again and again')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds for a subscriber on every played topic')
    p.add_argument('--delay', type=float, default=0.0, metavar='S',
                   help='sleep S seconds after creating the publishers')
    p.add_argument('--quiet', '-q', action='store_true', help='no summary line')
    return p


def _fail(text: str) -> int:
    print(f'replay: {text}', file=sys.stderr)
    return 2


def main(args=None):
    """Play a bag (see the module docstring)."""
    argv, ros_args = split_ros_args(sys.argv[1:] if args is None else args)
    try:
        opts = _parser().parse_args(argv)
    except SystemExit as exc:
        return 2 if exc.code else 0
    if opts.rate <= 0.0:
        return _fail(f'--rate {opts.rate:g}: must be > 0')
    if opts.start_offset < 0.0:
        return _fail(f'--start-offset {opts.start_offset:g}: must be >= 0')
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', bags.TruncatedBagWarning)
            sc = bags.scan(opts.bag)
        for w in caught:
            print(f'replay: warning: {w.message}', file=sys.stderr)
    except bags.BagError as error:
        return _fail(str(error))
    topics = list(sc.channels) if opts.topics is None else opts.topics
    unknown = [t for t in topics if t not in sc.channels]
    foreign = [t for t in topics if t in sc.channels
               and sc.channels[t].message_encoding != 'cdr']
    if foreign:
        ch = sc.channels[foreign[0]]
        return _fail(f'{opts.bag}: topic {foreign[0]} holds {ch.message_encoding!r} messages; '
                     'replay plays ROS 2 bags (cdr messages), such as the rig records')
    if unknown:
        return _fail(f'{opts.bag}: no topic {", ".join(unknown)} in the bag; it holds '
                     f'{", ".join(sc.channels)}')
    messages = [m for m in sc.messages if m.topic in set(topics)]
    if not messages:
        return _fail(f'{opts.bag}: no message on {", ".join(topics)}')
    try:
        types = {t: fmt.message_class(sc.channels[t].type) for t in topics}
    except (ImportError, AttributeError, ValueError) as error:
        return _fail(f'{opts.bag}: a message type is not available here ({error}); source '
                     'ros2_ws/env.sh')
    plan = schedule(messages, opts.rate, opts.start_offset)
    if not plan:
        return _fail(f'{opts.bag}: --start-offset {opts.start_offset:g} s is beyond the end '
                     'of the bag')
    return _play(opts, sc, topics, types, plan, ros_args)


def _play(opts, sc, topics, types, plan, ros_args) -> int:
    try:
        ros = rclpy.init(args=['replay'] + ros_args)
    except Exception as error:  # noqa: BLE001  a malformed --ros-args line
        return _fail(f'the command line is not valid ROS arguments ({error})'.replace('\n', ' '))
    with ros:                   # ros2/examples: the context ends with the block
        node = rclpy.create_node('replay')
        rounds = 0
        lag = _Lag()
        pubs = {}
        try:
            pubs = {t: _TopicPlayer(node.create_publisher(types[t], t.lstrip('/'),
                                                          qos_of(sc.channels[t].metadata)))
                    for t in topics}
            deadline = time.monotonic() + opts.wait_for_subscribers
            while (opts.wait_for_subscribers > 0 and time.monotonic() < deadline
                   and not all(p.pub.get_subscription_count() > 0 for p in pubs.values())):
                time.sleep(0.01)
            if opts.delay > 0:
                time.sleep(opts.delay)
            while True:
                rounds += 1
                start = time.monotonic()
                for t_rel, m in plan:
                    wait = start + t_rel - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                    elif -wait > lag.worst_s:
                        lag.behind(-wait, t_rel)
                    pubs[m.topic].play(m.data, rclpy.ok)
                if not opts.loop:
                    break
            for p in pubs.values():
                p.pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            node.destroy_node()
    played = sum(p.count for p in pubs.values())
    dropped = sum(p.dropped for p in pubs.values())
    if not opts.quiet or dropped:
        lost = f', {dropped} DROPPED (a subscriber too slow)' if dropped else ''
        print(f'replay: {played} messages on {len(topics)} topics from {opts.bag} '
              f'({rounds} pass{"es" if rounds != 1 else ""}, rate {opts.rate:g}, largest lag '
              f'{lag.worst_s * 1e3:.0f} ms{lost})', file=sys.stderr)
    return 1 if dropped else 0


class _Lag:
    """The largest lag behind the recorded pace; says so once when it passes BEHIND_S."""

    def __init__(self):
        self.worst_s = 0.0
        self._told = False

    def behind(self, lag_s: float, t_rel: float) -> None:
        self.worst_s = lag_s
        if lag_s > BEHIND_S and not self._told:
            self._told = True
            print(f'replay: warning: falling behind the recorded pace: {lag_s * 1e3:.0f} ms '
                  f'late at {t_rel:.3f} s of the bag (try a lower --rate)', file=sys.stderr)


class _TopicPlayer:
    """The publisher of one played topic, counting what it played and what it dropped."""

    def __init__(self, pub):
        self.pub = pub
        self.count = 0          # messages played
        self.dropped = 0        # messages a too slow subscriber kept from going out

    def play(self, data: bytes, ok) -> None:
        """Publish serialized ``data`` (see ``_publish``) and count it."""
        if _publish(self.pub, data, ok):
            self.count += 1
        else:
            self.dropped += 1


def _publish(pub, data: bytes, ok) -> bool:
    """Publish, waiting while a slow reliable subscriber keeps the history full (``ok()``)."""
    deadline = time.monotonic() + ACK_TIMEOUT_S
    while True:
        try:
            pub.publish(data)
            return True
        except Exception:  # noqa: BLE001  rclpy's RCLError "cannot publish data": history full
            if not ok():      # the context is gone (a signal): stop, do not wait
                raise KeyboardInterrupt from None
            if time.monotonic() > deadline:
                return False
            time.sleep(0.001)


if __name__ == '__main__':
    sys.exit(main())
