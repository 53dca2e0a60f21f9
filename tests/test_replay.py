"""
`replay`: a bag's messages back on their topics, at the recorded pace, as `ros2 bag play`.

The replay runs as the installed executable in its own process; the rig's recorder node
records it in this process.  The recording holds the same messages (every field, bit for
bit; the CDR padding at the end of a payload may differ), in the same order per topic, with
the same stamps.
"""

import signal
import subprocess
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from jaw_interfaces.msg import TrialEvent
from jaw_sim_pkg.analysis import bags
from jaw_sim_pkg.nodes import messages as mm
from jaw_sim_pkg.nodes.recorder_node import RecorderNode
from jaw_sim_pkg.nodes.replay_node import qos_of, schedule
from jaw_sim_pkg.rig.config import RigConfig
from jaw_sim_pkg.tools import experiment

ARGS = ['--conditions', 'fig5', '--subjects', '1', '--repeats', '2', '--seed', '5',
        '--rig-param', 'ramp_rate=5000', '--quiet']
STAMPED = (bags.TOPIC_FORCE, bags.TOPIC_POSITION, bags.TOPIC_EVENTS, bags.TOPIC_RESISTANCE,
           bags.TOPIC_JAW_STATE)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """One bag of the small Fig. 5 set (the set is shared through the session's temp)."""
    out = tmp_path_factory.getbasetemp() / 'fig5_set'
    assert experiment.main(['--out', str(out)] + ARGS) == 0
    return out / 'F40_MO24.5_TD3.7_S01_R1.mcap'


def _raw(topic, t_ns, seq=0):
    return bags.RawMessage(topic, t_ns, t_ns, seq, b'%d' % seq)


def test_schedule_paces_offsets_and_keeps_ties_in_order():
    msgs = [_raw('/a', 1_000_000_000), _raw('/b', 1_000_000_000, 1),
            _raw('/a', 1_500_000_000, 2), _raw('/b', 1_200_000_000, 3)]
    plan = schedule(msgs)
    assert [m.sequence for _, m in plan] == [0, 1, 3, 2]     # by log time, ties as recorded
    assert [t for t, _ in plan] == pytest.approx([0.0, 0.0, 0.2, 0.5])
    # a topic keeps its recorded order: an earlier stamp recorded later plays at once
    events = [_raw('/e', 100_000, 0), _raw('/e', 0, 1), _raw('/f', 50_000, 2)]
    assert [m.sequence for _, m in schedule(events)] == [2, 0, 1]
    assert [t for t, _ in schedule(msgs, rate=2.0)] == pytest.approx([0.0, 0.0, 0.1, 0.25])
    late = schedule(msgs, start_offset_s=0.1)
    assert [m.sequence for _, m in late] == [3, 2]
    assert [t for t, _ in late] == pytest.approx([0.1, 0.4])
    assert schedule(msgs, start_offset_s=1.0) == []
    with pytest.raises(ValueError):
        schedule(msgs, rate=0.0)


def test_qos_follows_the_recorded_profiles(bag):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy
    sc = bags.scan(bag)
    latched = qos_of(sc.channels[bags.TOPIC_CONDITION].metadata)
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 1
    sensor = qos_of(sc.channels[bags.TOPIC_FORCE].metadata)
    assert sensor.history == HistoryPolicy.KEEP_ALL
    assert sensor.durability == DurabilityPolicy.VOLATILE


class _Recording:
    """The rig's recorder node (and an event listener) spun in a thread of this process."""

    def __init__(self, path, topics):
        self.context = Context()
        rclpy.init(context=self.context)
        cfg = RigConfig.from_values({'topics': list(topics), 'bag_path': str(path)})
        self.recorder = RecorderNode(cfg, path=str(path), context=self.context)
        self.listener = rclpy.create_node('event_listener', context=self.context)
        self.arrivals = []
        self.listener.create_subscription(TrialEvent, bags.TOPIC_EVENTS,
                                          lambda m: self.arrivals.append(time.monotonic()),
                                          mm.RELIABLE_ALL)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.recorder)
        self.executor.add_node(self.listener)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_for(self, counts, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while any(self.recorder.received.get(t, 0) < n for t, n in counts.items()):
            if time.monotonic() > deadline:
                raise AssertionError(f'recorded {self.recorder.received}, expected {counts}')
            time.sleep(0.02)

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=10)
        self.recorder.close()
        self.recorder.destroy_node()
        self.listener.destroy_node()
        self.context.try_shutdown()


def test_recording_a_replay_gives_the_same_messages_in_the_same_order(bag, tmp_path):
    original = bags.scan(bag)
    played = [bags.TOPIC_FORCE, bags.TOPIC_POSITION, bags.TOPIC_EVENTS, bags.TOPIC_CONDITION]
    rate = 0.1
    rec = _Recording(tmp_path / 'replayed.mcap', list(original.channels))
    try:
        r = subprocess.run(['replay', str(bag), '--rate', str(rate), '--topics', *played,
                            '--wait-for-subscribers', '15'],
                           capture_output=True, text=True, timeout=90)
        assert r.returncode == 0, r.stderr
        expected = {t: n for t, n in original.counts().items() if t in played}
        rec.wait_for(expected)
        time.sleep(0.2)            # nothing else may arrive
    finally:
        rec.close()
    counts = bags.scan(tmp_path / 'replayed.mcap').counts()
    want = bags.payloads(bag, played)
    have = bags.payloads(tmp_path / 'replayed.mcap')
    assert set(have) == set(played)
    assert all(counts[t] == 0 for t in original.channels if t not in played)
    for topic in played:
        assert [p for _, p in have[topic]] == [p for _, p in want[topic]], topic
        if topic in STAMPED:
            assert [t for t, _ in have[topic]] == [t for t, _ in want[topic]], topic
    # the recorded pace: the events span the trial's simulated time divided by the rate
    ev = [m.log_time_ns for m in original.messages if m.topic == bags.TOPIC_EVENTS]
    span_s = (max(ev) - min(ev)) * 1e-9 / rate
    assert len(rec.arrivals) == len(ev)
    assert rec.arrivals[-1] - rec.arrivals[0] == pytest.approx(span_s, abs=0.15)
    assert 'replay: ' in r.stderr and f'rate {rate:g}' in r.stderr


def test_loop_plays_again_until_interrupted(bag, tmp_path):
    n_events = bags.scan(bag).counts()[bags.TOPIC_EVENTS]
    rec = _Recording(tmp_path / 'loop.mcap', [bags.TOPIC_EVENTS])
    proc = subprocess.Popen(['replay', str(bag), '--loop', '--topics', bags.TOPIC_EVENTS,
                             '--rate', '2', '--wait-for-subscribers', '15'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        rec.wait_for({bags.TOPIC_EVENTS: 3 * n_events}, timeout_s=30)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        rec.close()
    assert proc.returncode == 0, err
    assert 'passes' in err and 'Traceback' not in err
    got = [p for _, p in bags.payloads(tmp_path / 'loop.mcap')[bags.TOPIC_EVENTS]]
    once = [p for _, p in bags.payloads(bag, [bags.TOPIC_EVENTS])[bags.TOPIC_EVENTS]]
    # every pass is the bag again, in order
    assert got[:3 * n_events] == once * 3


def test_publish_waits_for_a_slow_subscriber_and_counts_what_it_cannot_send(monkeypatch):
    """A full keep-all history (RCLError 'cannot publish data') is waited out, not a crash."""
    from jaw_sim_pkg.nodes import replay_node as R

    class Full:
        def __init__(self, refusals):
            self.refusals, self.sent = refusals, []

        def publish(self, data):
            if self.refusals:
                self.refusals -= 1
                raise RuntimeError('cannot publish data')
            self.sent.append(data)

    monkeypatch.setattr(R, 'ACK_TIMEOUT_S', 0.5)
    slow = Full(refusals=5)
    assert R._publish(slow, b'x', lambda: True) is True and slow.sent == [b'x']
    never = Full(refusals=10**9)
    assert R._publish(never, b'y', lambda: True) is False and never.sent == []
