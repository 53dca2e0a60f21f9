"""
The rig as ROS 2 processes: end-to-end bag, bad parameters, wrong-state service calls.

(a) `rig -p initial_force:=100` in a subprocess, armed by the `trigger` executable from
    another process; the bag read back with mcap_ros2 equals lockstep.run_offline.
(c) bad parameters: one sentence on stderr, exit code 2, no traceback.
(d) wrong-state service calls: accepted=false with the reason.
Plus: SIGTERM closes the bag properly.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message

from jaw_interfaces.msg import StrainGaugeForce
from jaw_interfaces.srv import ArmSolenoid, ReleaseSolenoid, StartTrial
from jaw_sim_pkg import model
from jaw_sim_pkg.model.parameters import parameter_hash
from jaw_sim_pkg.nodes.device_node import DeviceNode
from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls
from jaw_sim_pkg.summary import read_bag, summarize

RIG_TIMEOUT_S = 90.0
SERVICE_TIMEOUT_S = 15.0


# The modules behind the `rig` and `trigger` console scripts (setup.py EXECUTABLES), run with
# this interpreter: the same code, without the scripts' lookup of the package metadata.
RIG = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig']
TRIGGER = [sys.executable, '-m', 'jaw_sim_pkg.nodes.trigger']


def test_executables_are_installed():
    """`source ros2_ws/env.sh` puts the console scripts of setup.py's EXECUTABLES on PATH."""
    for name in ('rig', 'trigger', 'summary', 'jaw_simulator', 'unloading_device', 'recorder'):
        assert shutil.which(name), f'{name} is not on PATH (is ros2_ws/env.sh sourced?)'


def _run_rig(*params, **popen):
    args = RIG + ['--ros-args'] + [a for p in params for a in ('-p', p)]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **popen)


# --- (a) end to end -----------------------------------------------------------------------
@pytest.fixture(scope='module')
def triggered_bag(tmp_path_factory):
    bag = str(tmp_path_factory.mktemp('bags') / 'trial.mcap')
    # per-sample topics at the full rate too, so that they can be checked against the blocks
    rig = _run_rig('initial_force:=100', 'realtime:=false', f'bag_path:={bag}',
                   'display_rate_hz:=10000')
    try:
        arm = subprocess.run(TRIGGER + ['--timeout', str(SERVICE_TIMEOUT_S), 'arm',
                                        '--threshold', '100'],
                             capture_output=True, text=True, timeout=RIG_TIMEOUT_S)
        if arm.returncode != 0:      # the rig would hold for ever: stop it now
            rig.send_signal(signal.SIGTERM)
        out, err = rig.communicate(timeout=RIG_TIMEOUT_S)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.communicate()
    return bag, rig.returncode, out, err, arm


def test_trigger_arm_is_accepted(triggered_bag):
    _, _, _, _, arm = triggered_bag
    assert arm.returncode == 0, arm.stdout + arm.stderr
    assert arm.stdout.startswith('accepted: armed')


def test_rig_exits_cleanly_after_the_trial(triggered_bag):
    _, rc_, _, err, _ = triggered_bag
    assert rc_ == 0, err
    assert 'Traceback' not in err
    assert 'bag closed' in err


def test_bag_topics_counts_and_contiguous_samples(triggered_bag):
    bag = read_bag(triggered_bag[0])
    assert bag.profile == 'ros2'
    assert set(bag.counts) == set(fmt.DEFAULT_TOPICS)
    n = bag.counts[fmt.STRAIN_GAUGE.topic]
    assert n > 1000
    assert bag.counts[fmt.POSITION.topic] == bag.counts[fmt.RESISTANCE.topic] == n
    assert bag.counts[fmt.EVENTS.topic] == 5
    assert bag.counts[fmt.TRIAL_CONDITION.topic] == 1
    assert bag.counts[fmt.JAW_STATE.topic] == (n + 9) // 10          # 1 kHz of 10 kHz
    assert (bag.counts[fmt.BAR_STATE_BLOCK.topic] == bag.counts[fmt.RESISTANCE_BLOCK.topic]
            == bag.counts[fmt.CLOCK.topic])
    # no loss: every counter 0..n-1 once, every 0.1 ms sample once
    for topic in (fmt.STRAIN_GAUGE.topic, fmt.POSITION.topic, fmt.RESISTANCE.topic,
                  fmt.JAW_STATE.topic):
        seq = bag.sequences[topic]
        assert np.array_equal(seq, np.arange(len(seq))), topic
    assert np.array_equal(bag.gauge_sample, np.arange(n))
    assert np.array_equal(bag.position_sample, np.arange(n))


def test_block_and_per_sample_topics_hold_the_same_samples(triggered_bag):
    from jaw_sim_pkg.analysis import bags
    from jaw_sim_pkg.recording import samples
    topics = bags.decode(bags.scan(triggered_bag[0]))
    blocks = samples.from_blocks([m for _, m in topics['/rig/sensor_block']])
    single = samples.from_per_sample([m for _, m in topics[fmt.STRAIN_GAUGE.topic]],
                                     [m for _, m in topics[fmt.POSITION.topic]],
                                     [m for _, m in topics[fmt.RESISTANCE.topic]])
    assert len(blocks) == len(single) > 1000
    for name in ('step', 'counter', 'force_n', 'bridge_mv_v', 'position_m', 'holding',
                 'resistance'):
        assert np.array_equal(getattr(blocks, name), getattr(single, name)), name
    # one block message per lockstep block that holds a sample
    assert len(topics['/rig/sensor_block']) == len(topics[fmt.BAR_STATE_BLOCK.topic])


def test_release_on_first_sample_at_threshold(triggered_bag):
    bag = read_bag(triggered_bag[0])
    ev = {e[0]: e for e in bag.events}
    names = [e[0] for e in bag.events]
    # the arm may come before the trial starts (it then holds for the trial) or during it
    assert sorted(names[:2]) == ['ARMED', 'LOADING']
    assert names[2:] == ['RELEASED', 'IMPACT', 'TRIAL_DONE']
    armed, released = ev['ARMED'], ev['RELEASED']
    assert armed[5] is True and armed[3] == 100.0 and released[5] is False
    f = bag.force_n
    n_rel = released[2]
    # force before the release (the last 1 ms: held, or the end of the ramp when the arm
    # came during the loading): within 1 % of 100 N
    before = f[max(0, n_rel - 10):n_rel]
    assert np.all(np.abs(before - 100.0) <= 1.0)
    # the first sample after arming at or above the threshold (within a few ulps) released
    later = np.nonzero(f[armed[2] + 1:] >= 100.0 * (1 - 1e-12))[0]
    assert n_rel == armed[2] + 1 + later[0]
    assert f[n_rel] == pytest.approx(released[3])


def test_bag_trace_equals_offline_lockstep(triggered_bag):
    bag = read_bag(triggered_bag[0])
    meta = bag.metadata['jaw_rig']
    config = rc.RigConfig.from_values(json.loads(meta['config_json']))
    events = [ls.Event(ls.EventKind[e[0]], e[1], e[2], e[3], e[4], e[5]) for e in bag.events]
    run = ls.run_offline(config, commands=ls.commands_from_events(events))
    assert (sorted((e.sample, e.kind) for e in run.events)
            == sorted((e.sample, e.kind) for e in events))
    assert len(run.force_n) == len(bag.force_n)
    scale_f = np.max(np.abs(run.force_n))
    scale_x = np.max(np.abs(run.position_m))
    assert np.max(np.abs(bag.force_n - run.force_n)) <= 1e-9 * scale_f
    assert np.max(np.abs(bag.position_m - run.position_m)) <= 1e-9 * scale_x
    s = summarize(bag)[0]
    assert s.impact_velocity_m_s == pytest.approx(run.events_of(ls.EventKind.IMPACT)[0].value)


def test_bag_is_rosbag2_mcap(triggered_bag):
    from mcap.reader import make_reader
    with open(triggered_bag[0], 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        # the rig's 1 ms crash-safe chunks: lz4 (rosbag2's other chunk compression)
        assert summary.chunk_indexes and all(c.compression == 'lz4'
                                             for c in summary.chunk_indexes)
        assert all(c.message_index_offsets for c in summary.chunk_indexes)   # indexed
        schemas = {s.name: s for s in summary.schemas.values()}
        gauge = schemas['jaw_interfaces/msg/StrainGaugeForce']
        assert gauge.encoding == 'ros2msg'
        text = gauge.data.decode()
        sep = '\n' + '=' * 80 + '\n'
        assert sep + 'MSG: std_msgs/Header\n' in text
        assert sep + 'MSG: builtin_interfaces/Time\n' in text
        assert all(c.message_encoding == 'cdr' for c in summary.channels.values())
        meta = {m.name: m for m in reader.iter_metadata()}
        rig_meta = meta['jaw_rig'].metadata
        assert rig_meta['parameter_hash'] == parameter_hash(model.defaults())
        assert rig_meta['software_version'].startswith('jaw_sim_pkg')
        assert rig_meta['condition'] == 'F100_MO33.5_TD3.7'
        assert 'trial_condition_1' in meta
        for _, channel, message in reader.iter_messages(topics=[fmt.STRAIN_GAUGE.topic]):
            # CDR as rclpy writes it; compared after decoding because Fast CDR leaves the
            # alignment padding bytes uninitialized (they differ between processes)
            msg = deserialize_message(message.data, StrainGaugeForce)
            again = serialize_message(msg)
            assert len(again) == len(message.data)
            assert deserialize_message(again, StrainGaugeForce) == msg
            assert message.log_time == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            break


# --- (c) bad parameters ------------------------------------------------------------------
@pytest.mark.parametrize('param, words', [
    ('initial_force:=700', ['initial_force = 700 N', 'closers', 'allowed range']),
    ('mouth_opening:=50', ['mouth_opening = 50 mm', 'allowed range 20-38 mm']),
    ('sample_rate_hz:=3000', ['sample_rate_hz = 3000 Hz', '10000/k']),
    ('auto_trigger:=maybe', ['auto_trigger', 'not a boolean']),
])
def test_bad_parameter_one_sentence_exit_2(param, words):
    p = _run_rig(param, 'bag_path:=none')
    out, err = p.communicate(timeout=RIG_TIMEOUT_S)
    assert p.returncode == 2, err
    assert 'Traceback' not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0]


# --- (d) wrong-state service calls --------------------------------------------------------
@pytest.fixture
def device_in_trial():
    """
    A DeviceNode driven into a running trial, its services served in a background
    thread, and a client node: (endpoint, call(srv_type, name, request))."""
    context = Context()
    rclpy.init(context=context)
    config = rc.RigConfig.from_values({'initial_force': 80, 'realtime': False})
    device = DeviceNode(config, context=context)
    client_node = rclpy.create_node('wrong_state_client', context=context)
    # two blocks of the lockstep, offline: sample 0 at rest -> the trial starts and loads
    sim = ls.SimulatorEndpoint(config)
    block = sim.first_block()
    for _ in range(2):
        reply, _ = device.endpoint.on_bar_state(block)
        _, block = sim.on_resistance(reply)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(device)
    executor.add_node(client_node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()

    def call(srv_type, name, request):
        client = client_node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=SERVICE_TIMEOUT_S), name
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(SERVICE_TIMEOUT_S), f'no answer from {name}'
        return future.result()

    try:
        yield device.endpoint, call
    finally:
        executor.shutdown()
        device.destroy_node()
        client_node.destroy_node()
        context.try_shutdown()
        thread.join(timeout=SERVICE_TIMEOUT_S)


def test_wrong_state_service_calls_are_refused(device_in_trial):
    endpoint, call = device_in_trial
    assert endpoint.solenoid.state.name == 'HOLDING'
    r = call(ArmSolenoid, fmt.SERVICE_ARM, ArmSolenoid.Request(threshold_n=-3.0))
    assert r.accepted is False and 'positive' in r.message
    r = call(StartTrial, fmt.SERVICE_START_TRIAL, StartTrial.Request())
    assert r.accepted is False and 'autostart' in r.message
    r = call(ReleaseSolenoid, fmt.SERVICE_RELEASE, ReleaseSolenoid.Request())
    assert r.accepted is True, r.message
    # now released: arming and releasing again are wrong-state calls
    r = call(ArmSolenoid, fmt.SERVICE_ARM, ArmSolenoid.Request(threshold_n=50.0))
    assert r.accepted is False and 'already released' in r.message
    r = call(ReleaseSolenoid, fmt.SERVICE_RELEASE, ReleaseSolenoid.Request())
    assert r.accepted is False and 'already released' in r.message


def test_trigger_release_without_a_rig_says_so():
    p = subprocess.run(TRIGGER + ['--timeout', '1', 'release'], capture_output=True, text=True,
                       timeout=RIG_TIMEOUT_S)
    assert p.returncode == 3 and 'did not answer' in p.stderr


# --- signals -----------------------------------------------------------------------------------
def test_sigterm_closes_the_bag(tmp_path):
    bag = str(tmp_path / 'interrupted.mcap')
    rig = _run_rig('initial_force:=100', f'bag_path:={bag}',    # realtime: holds for ever
                   'display_rate_hz:=10000')
    try:
        deadline = time.monotonic() + RIG_TIMEOUT_S
        while time.monotonic() < deadline:
            if os.path.exists(bag) and os.path.getsize(bag) > 400_000:
                break
            assert rig.poll() is None, rig.communicate()[1]
            time.sleep(0.2)
        rig.send_signal(signal.SIGTERM)
        _, err = rig.communicate(timeout=RIG_TIMEOUT_S)
    finally:
        if rig.poll() is None:
            rig.kill()
    assert rig.returncode == 0, err
    assert 'Traceback' not in err
    data = read_bag(bag)          # a complete file: summary, indexes, readable messages
    assert data.counts[fmt.STRAIN_GAUGE.topic] > 1000
    assert np.array_equal(data.sequences[fmt.STRAIN_GAUGE.topic],
                          np.arange(data.counts[fmt.STRAIN_GAUGE.topic]))
