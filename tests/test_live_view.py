"""
The Foxglove live view of a running rig (nodes/live_view.py), seen by a WebSocket client.

A client that speaks the Foxglove WebSocket protocol (JSON control messages, binary message
data: opcode 1, subscription id, log time, payload) connects to 127.0.0.1 only, subscribes
to every advertised channel and decodes what arrives with the channel's own ros2msg schema
(mcap_ros2's decoder, not rclpy).  The rig is armed by the `trigger` executable while the
client watches, so the release and impact events go out live.  With the view on, the bag is
still complete and equals ``lockstep.run_offline`` (determinism unchanged).
"""

import json
import pathlib
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import websocket
from mcap_ros2._dynamic import generate_dynamic

from jaw_sim_pkg.nodes import live_view as lv
from jaw_sim_pkg.nodes.mcap_bag import message_definition
from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls
from jaw_sim_pkg.summary import read_bag

RIG = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig']
TRIGGER = [sys.executable, '-m', 'jaw_sim_pkg.nodes.trigger']
TIMEOUT_S = 90.0
HOST = '127.0.0.1'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


class FoxgloveClient:
    """A minimal client of the Foxglove WebSocket protocol: subscribe to all, keep the data."""

    def __init__(self, port: int):
        self.ws = websocket.create_connection(
            f'ws://{HOST}:{port}', subprotocols=[lv.SUBPROTOCOL], timeout=TIMEOUT_S)
        self.channels = {}          # channel id -> advertised channel
        self.subscriptions = {}     # subscription id -> channel id
        self.messages = {}          # topic -> [(log_time_ns, payload)]
        self.server_info = None
        self._stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self._stop:
            try:
                op, data = self.ws.recv_data()
            except Exception:       # the rig stopped its server: connection closed
                return
            if op == websocket.ABNF.OPCODE_TEXT:
                self._control(json.loads(data))
            elif op == websocket.ABNF.OPCODE_BINARY and data[0] == 1:
                sub, log_time = struct.unpack_from('<IQ', data, 1)
                topic = self.channels[self.subscriptions[sub]]['topic']
                self.messages.setdefault(topic, []).append((log_time, bytes(data[13:])))

    def _control(self, msg):
        if msg['op'] == 'serverInfo':
            self.server_info = msg
        elif msg['op'] == 'advertise':
            new = []
            for ch in msg['channels']:
                self.channels[ch['id']] = ch
                sid = len(self.subscriptions) + 1
                self.subscriptions[sid] = ch['id']
                new.append({'id': sid, 'channelId': ch['id']})
            self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': new}))

    def wait_for(self, topic: str, n: int = 1, timeout_s: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if len(self.messages.get(topic, ())) >= n:
                return True
            time.sleep(0.05)
        return False

    def close(self):
        self._stop = True
        try:
            self.ws.close()
        except Exception:
            pass
        self.thread.join(timeout=5)


def _connect(port: int, proc) -> FoxgloveClient:
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        try:
            return FoxgloveClient(port)
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise
            time.sleep(0.2)


@pytest.fixture(scope='module')
def watched_trial(tmp_path_factory):
    """One 100 N trial with the live view on, watched by a client from hold to the end."""
    bag = str(tmp_path_factory.mktemp('live') / 'trial.mcap')
    port = _free_port()
    rig = subprocess.Popen(
        RIG + ['--ros-args', '-p', 'initial_force:=100', '-p', 'realtime:=false',
               '-p', f'bag_path:={bag}', '-p', 'live_view:=true', '-p', f'live_view_port:={port}'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = None
    try:
        client = _connect(port, rig)
        # the rig holds the bite until armed: the client sees the hold before the release
        held = client.wait_for(fmt.STRAIN_GAUGE.topic, 20)
        arm = subprocess.run(TRIGGER + ['--timeout', '45', 'arm', '--threshold', '100'],
                             capture_output=True, text=True, timeout=TIMEOUT_S)
        if arm.returncode != 0:
            rig.send_signal(signal.SIGTERM)
        out, err = rig.communicate(timeout=TIMEOUT_S)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.communicate()
        if client is not None:
            client.close()
    return {'bag': bag, 'client': client, 'held': held, 'arm': arm, 'rc': rig.returncode,
            'err': err, 'port': port}


def test_live_view_advertises_the_live_topics_with_the_bag_schemas(watched_trial):
    client = watched_trial['client']
    assert watched_trial['held'], watched_trial['err']
    assert f'ws://{HOST}:{watched_trial["port"]}' in watched_trial['err']
    by_topic = {ch['topic']: ch for ch in client.channels.values()}
    assert set(by_topic) == set(lv.LIVE_TOPICS)
    for topic, ch in by_topic.items():
        assert ch['encoding'] == 'cdr' and ch['schemaEncoding'] == 'ros2msg'
        assert ch['schema'] == message_definition(ch['schemaName'])


def test_every_channel_decodes_with_its_schema(watched_trial):
    client = watched_trial['client']
    by_topic = {ch['topic']: ch for ch in client.channels.values()}
    decoded = {}
    for topic in lv.LIVE_TOPICS:
        ch = by_topic[topic]
        assert client.messages.get(topic), f'no message on {topic}'
        decode = generate_dynamic(ch['schemaName'], ch['schema'])[ch['schemaName']]
        decoded[topic] = [decode(payload) for _, payload in client.messages[topic]]
    events = [m.event for m in decoded[fmt.EVENTS.topic]]
    assert events[-3:] == [2, 3, 4]          # RELEASED, IMPACT, TRIAL_DONE seen live
    released = decoded[fmt.EVENTS.topic][-3]
    t_release = released.sample_index * 100_000
    t = np.array([log for log, _ in client.messages[fmt.STRAIN_GAUGE.topic]])
    force = np.array([m.force_n for m in decoded[fmt.STRAIN_GAUGE.topic]])
    # the held bite up to the release is 100 N (the threshold); after it the force decays
    assert force[t < t_release][-1] == pytest.approx(100.0, abs=1.0)
    assert released.value == pytest.approx(100.0, abs=1.0)
    assert force[t > t_release + 10**7].min() < 10.0      # 10 ms later the bar has let go
    cond = decoded[fmt.TRIAL_CONDITION.topic][-1]
    assert cond.initial_force_n == 100.0 and cond.label == 'F100_MO33.5_TD3.7'
    # the log time is the message's simulated time stamp, in order
    for topic in (fmt.STRAIN_GAUGE.topic, fmt.JAW_STATE.topic):
        t = [log for log, _ in client.messages[topic]]
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in decoded[topic]]
        assert t == stamps and np.all(np.diff(t) > 0)


def test_streams_are_thinned_to_the_display_rate(watched_trial):
    client = watched_trial['client']
    by_topic = {ch['topic']: ch for ch in client.channels.values()}
    for topic in (fmt.STRAIN_GAUGE.topic, fmt.POSITION.topic, fmt.RESISTANCE.topic,
                  fmt.JAW_STATE.topic):
        ch = by_topic[topic]
        decode = generate_dynamic(ch['schemaName'], ch['schema'])[ch['schemaName']]
        idx = np.array([decode(p).sample_index for _, p in client.messages[topic]])
        stamps = np.array([t for t, _ in client.messages[topic]])
        # at most one message per 1 ms display period of simulated time
        assert np.all(np.diff(stamps // lv.DISPLAY_PERIOD_NS) >= 1), topic
        # 10 kHz sensors arrive as every 10th sample, the 1 kHz jaw state as every one
        step = 10 if topic != fmt.JAW_STATE.topic else 1
        assert np.median(np.diff(idx)) == step, topic


def test_recording_and_lockstep_unchanged_with_the_view_on(watched_trial):
    assert watched_trial['arm'].returncode == 0, watched_trial['arm'].stderr
    assert watched_trial['rc'] == 0, watched_trial['err']
    assert 'Traceback' not in watched_trial['err']
    bag = read_bag(watched_trial['bag'])
    n = len(bag.gauge_sample)              # full rate, from the sensor blocks
    assert np.array_equal(bag.gauge_sample, np.arange(n))            # nothing lost
    assert bag.counts[fmt.EVENTS.topic] == 5
    config = rc.RigConfig.from_values(json.loads(bag.metadata['jaw_rig']['config_json']))
    assert config.live_view
    events = [ls.Event(ls.EventKind[e[0]], e[1], e[2], e[3], e[4], e[5]) for e in bag.events]
    run = ls.run_offline(config, commands=ls.commands_from_events(events))
    assert (sorted((e.sample, e.kind) for e in run.events)
            == sorted((e.sample, e.kind) for e in events))
    assert len(run.force_n) == n
    assert np.max(np.abs(bag.force_n - run.force_n)) <= 1e-9 * np.max(np.abs(run.force_n))
    assert (np.max(np.abs(bag.position_m - run.position_m))
            <= 1e-9 * np.max(np.abs(run.position_m)))


def test_a_taken_port_is_one_sentence_and_exit_2():
    with socket.socket() as s:
        s.bind((HOST, 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(RIG + ['--ros-args', '-p', 'live_view:=true',
                                  '-p', f'live_view_port:={port}', '-p', 'bag_path:=none'],
                           capture_output=True, text=True, timeout=TIMEOUT_S)
    assert r.returncode == 2, r.stderr
    assert 'Traceback' not in r.stderr
    assert re.search(rf'live_view_port = {port}: .*choose another port', r.stderr)


def _paths(node):
    """Every FoxQL message path in a layout (the 'value' and 'topicPath' entries)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k in ('value', 'topicPath') and isinstance(v, str):
                yield v
            else:
                yield from _paths(v)
    elif isinstance(node, list):
        for v in node:
            yield from _paths(v)


def test_shipped_layout_is_the_generated_one_and_names_real_fields():
    shipped = pathlib.Path(__file__).resolve().parents[1] / 'jaw_sim_pkg' / 'config' / \
        lv.LAYOUT_FILE
    assert shipped.read_text() == lv.layout_json(), (
        'regenerate: python -m jaw_sim_pkg.nodes.live_view --layout ' + str(shipped))
    paths = list(_paths(json.loads(shipped.read_text())))
    assert len(paths) >= 7
    for path in paths:
        topic, _, field = path.partition('.')
        assert topic in lv.LIVE_TOPICS, path
        if field:
            msg_type = lv.msgs.TOPIC_TYPES[topic]
            assert field in msg_type.get_fields_and_field_types(), path
