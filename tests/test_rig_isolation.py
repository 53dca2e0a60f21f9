"""
A rig you can trust (issue 14): isolation, crash-safe recording, clean stops, bad input.

- Two rigs started together in the default environment: the later refuses with one line
  naming the earlier, which runs; its bag is exactly its own run's (equal to the in-process
  lockstep driven by the bag's own events and configuration).
- An earlier rig heard only during the run stops the rig: exit 2, one line naming it, and
  the bag of what it recorded kept, closed and complete.
- Two rigs in two namespaces run side by side; ``trigger`` refuses to guess between them
  and commands the one named with ``--rig``.
- SIGKILL at the release, 5 times: the RELEASED event is in the bag, at most 2 ms of signal
  is missing, and ``recover`` makes a complete MCAP of it.
- SIGINT at the release, 5 times: no traceback, exit 0, a complete bag with RELEASED and
  true statistics.
- SIGINT or SIGTERM while the rig starts (its flag is up before rclpy loads: nodes.entry)
  or after its bag closed: exit 0, no traceback; no file when no trial ran.
- Bad input: one line on stderr, exit 2, no file written.

No timing assertions: every wait has a generous timeout for a loaded 2-core machine.
"""

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest
import rclpy
from mcap.reader import make_reader
from rclpy.context import Context

from jaw_sim_pkg.analysis import bags
from jaw_sim_pkg.nodes import messages as mm
from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.recording.recover import recover
from jaw_sim_pkg.recording.samples import sensor_samples
from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls
from jaw_sim_pkg.summary import read_bag

RIG = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig']
TRIGGER = [sys.executable, '-m', 'jaw_sim_pkg.nodes.trigger']
TIMEOUT_S = 180.0
STEPS_PER_2_MS = 20


class Rig:
    """A rig subprocess whose stderr lines are collected by a thread."""

    def __init__(self, *params, ns=None, env=None):
        args = RIG + ['--ros-args'] + (['-r', f'__ns:={ns}'] if ns else [])
        args += [a for p in params for a in ('-p', p)]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, env=env)
        self.lines = []
        self._q = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)
            self._q.put(line)
        self._q.put(None)

    def wait_for(self, text, timeout_s=TIMEOUT_S):
        """Block until a stderr line contains ``text``; return it (fail on exit/timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                pytest.fail(f'rig exited before "{text}":\n{self.stderr}')
            if text in line:
                return line
        pytest.fail(f'no "{text}" within {timeout_s:g} s:\n{self.stderr}')

    def finish(self, timeout_s=TIMEOUT_S):
        try:
            self.proc.wait(timeout=timeout_s)
        finally:
            self.kill()
        self._reader.join(timeout=10)
        return self.proc.returncode

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    @property
    def stderr(self):
        return ''.join(self.lines)


def _lines(text):
    return [ln for ln in text.splitlines() if ln.strip()]


def _state(*rigs):
    """The rigs' exit codes (None: running) and stderr, for a failure message."""
    return ''.join(f'\n--- rig {i}: exit {r.proc.poll()}\n{r.stderr}' for i, r in enumerate(rigs))


def _trigger(*args):
    return subprocess.run(TRIGGER + list(args), capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def assert_own_run(path):
    """The bag holds exactly one run: equal to the lockstep replayed from its own events."""
    bag = read_bag(path)                       # every sample, from the sensor blocks
    n = len(bag.gauge_sample)
    assert bag.counts[fmt.SENSOR_BLOCK.topic] > 0
    assert np.array_equal(bag.gauge_sample, np.arange(n)), 'gaps or foreign samples'
    assert np.array_equal(bag.sequences[fmt.SENSOR_BLOCK.topic], np.arange(n))
    config = rc.RigConfig.from_values(json.loads(bag.metadata['jaw_rig']['config_json']))
    events = [ls.Event(ls.EventKind[e[0]], e[1], e[2], e[3], e[4], e[5]) for e in bag.events]
    run = ls.run_offline(config, commands=ls.commands_from_events(events))
    assert (sorted((e.sample, e.kind) for e in run.events)
            == sorted((e.sample, e.kind) for e in events))
    assert len(run.force_n) == n
    assert np.max(np.abs(bag.force_n - run.force_n)) <= 1e-9 * np.max(np.abs(run.force_n))
    return bag


# --- isolation ----------------------------------------------------------------------------
def test_two_rigs_started_together_do_not_mix(tmp_path):
    paths = [str(tmp_path / f'rig{i}.mcap') for i in (1, 2)]
    rigs = [Rig('auto_trigger:=true', 'realtime:=false', f'bag_path:={p}') for p in paths]
    codes = [r.finish() for r in rigs]
    for r, code in zip(rigs, codes):
        assert 'Traceback' not in r.stderr
    # each hears the other's announcement within the look: the later one refuses, the
    # earlier runs (both ran when a rig's own announcement hid the other's)
    assert sorted(codes) == [0, 2], _state(*rigs)
    for r, code, path in zip(rigs, codes, paths):
        if code == 2:        # refused: one line naming the other rig and the ways out
            lines = _lines(r.stderr)
            assert len(lines) == 1, r.stderr
            assert 'another rig' in lines[0] and 'run ' in lines[0]
            assert '__ns:=' in lines[0] and 'ROS_DOMAIN_ID' in lines[0]
            assert not os.path.exists(path), 'a refused rig left a file'
        else:
            bag = assert_own_run(path)
            assert [e[0] for e in bag.events].count('RELEASED') == 1


def test_an_earlier_rig_heard_during_the_run_stops_it_and_keeps_its_bag(tmp_path):
    """
    A rig heard only after this one began (discovery healed late) that began earlier: this
    rig stops, keeps the bag of what it recorded (closed, readable), and says why in one line.
    """
    from jaw_interfaces.msg import RigRun
    path = str(tmp_path / 'kept.mcap')
    rig = Rig(f'bag_path:={path}')                   # holds in LOADING until armed
    context = Context()
    rclpy.init(context=context)
    try:
        rig.wait_for('LOADING trial 1')
        node = rclpy.create_node('late_rig', context=context)
        pub = node.create_publisher(RigRun, fmt.RIG_RUN.ros_name, mm.LATCHED)
        pub.publish(RigRun(run_id=0x0123456789abcdef, pid=1, host='elsewhere',
                           created_unix_ns=time.time_ns() - 3600 * 10**9,
                           fully_qualified_namespace='/', bag_path='bags/first.mcap'))
        code = rig.finish()
        node.destroy_node()
    finally:
        rig.kill()
        context.try_shutdown()
    assert code == 2, rig.stderr
    assert 'Traceback' not in rig.stderr
    last = _lines(rig.stderr)[-1]
    assert last.startswith('rig: another rig runs on these topics: run 0123456789abcdef')
    assert 'bags/first.mcap' in last and '__ns:=' in last and 'ROS_DOMAIN_ID' in last
    assert 'bag closed' in rig.stderr
    with warnings.catch_warnings():
        warnings.simplefilter('error', bags.TruncatedBagWarning)
        sc = bags.scan(path)                         # complete, statistics true
    assert sc.counts()[fmt.SENSOR_BLOCK.topic] > 0
    bag = read_bag(path)
    assert [e[0] for e in bag.events] == ['LOADING'], bag.events   # held: never released
    assert np.array_equal(bag.gauge_sample, np.arange(len(bag.gauge_sample)))


def test_namespaced_rigs_and_trigger_rig(tmp_path):
    a_path, b_path = str(tmp_path / 'root.mcap'), str(tmp_path / 'rig2.mcap')
    a = Rig(f'bag_path:={a_path}')                       # holds until armed
    b = Rig(f'bag_path:={b_path}', ns='/rig2')
    try:
        for r in (a, b):
            r.wait_for('LOADING trial 1')
        both = _trigger('--timeout', '60', 'arm', '--threshold', '100')
        assert both.returncode == 2, both.stderr
        assert _lines(both.stderr) == [_lines(both.stderr)[0]]
        assert '2 rigs answer' in both.stderr and '/rig2' in both.stderr
        assert '--rig' in both.stderr
        far = _trigger('--timeout', '60', '--rig', '/rig2', 'arm', '--threshold', '1e9')
        assert far.returncode == 2, far.stderr + far.stdout + _state(a, b)
        assert len(_lines(far.stderr)) == 1 and 'reachable thresholds: 0-100' in far.stderr
        ok = _trigger('--timeout', '60', '--rig', '/rig2', 'arm', '--threshold', '100')
        assert ok.returncode == 0, ok.stderr + ok.stdout + _state(a, b)
        assert b.finish() == 0, b.stderr
        ok = _trigger('--timeout', '60', '--rig', '/', 'arm', '--threshold', '100')
        assert ok.returncode == 0, ok.stderr + ok.stdout
        assert a.finish() == 0, a.stderr
    finally:
        a.kill()
        b.kill()
    for path in (a_path, b_path):
        bag = assert_own_run(path)
        assert [e[0] for e in bag.events].count('RELEASED') == 1


def test_the_rig_node_keeps_the_run_parameters(tmp_path):
    """
    The rig reads its parameters on its first node, ``rig``, and keeps it for the run: one
    DDS participant for the whole run (a throwaway parameter node took the participant down
    with it, and that destruction hung once in ~6 starts under load, in Fast DDS).
    """
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    rig = Rig(f'bag_path:={tmp_path / "held.mcap"}', 'initial_force:=80.0', ns='/probe')
    context = Context()
    rclpy.init(context=context)
    try:
        rig.wait_for('LOADING trial 1')
        node = rclpy.create_node('parameter_probe', context=context)
        client = node.create_client(GetParameters, '/probe/rig/get_parameters')
        assert client.wait_for_service(timeout_sec=60), rig.stderr
        future = client.call_async(GetParameters.Request(names=['initial_force', 'trials']))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=60)
        force, trials = future.result().values
        assert (force.double_value, trials.integer_value) == (80.0, 1)
        assert rig.proc.poll() is None, rig.stderr
    finally:
        rig.kill()
        rclpy.shutdown(context=context)


# --- crash-safe recording and clean stops -------------------------------------------------
def _release_sample(line):
    # '[INFO] [...] [unloading_device]: RELEASED trial 1 sample 1637: threshold ...'
    return int(line.split(' sample ')[1].split(':')[0])


@pytest.mark.parametrize('attempt', range(5))
def test_sigkill_at_release_keeps_the_event_and_all_but_2_ms(attempt, tmp_path):
    path = str(tmp_path / 'killed.mcap')
    rig = Rig('auto_trigger:=true', f'bag_path:={path}', f'seed:={attempt}')
    try:
        n_rel = _release_sample(rig.wait_for('RELEASED trial 1'))
        rig.proc.send_signal(signal.SIGKILL)
    finally:
        rig.finish()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', bags.TruncatedBagWarning)
        sc = bags.scan(path)
    events = bags.decode(sc, [fmt.EVENTS.topic])[fmt.EVENTS.topic]
    assert [m.sample_index for _, m in events if m.event == fmt.EventKind.RELEASED] == [n_rel]
    samples = sensor_samples(bags.decode(sc, [fmt.SENSOR_BLOCK.topic])).step
    assert np.array_equal(samples, np.arange(len(samples)))
    assert samples[-1] >= n_rel - STEPS_PER_2_MS
    # recover: a complete MCAP that summary-based readers take, with every message
    r = recover(path)
    assert r.messages == len(sc.messages)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(sc.messages)
        assert sum(1 for _ in reader.iter_messages()) == len(sc.messages)
    with warnings.catch_warnings():
        warnings.simplefilter('error', bags.TruncatedBagWarning)
        assert len(bags.scan(path).messages) == len(sc.messages)


@pytest.mark.parametrize('attempt', range(5))
def test_sigint_at_release_closes_a_true_bag(attempt, tmp_path):
    path = str(tmp_path / 'stopped.mcap')
    rig = Rig('auto_trigger:=true', f'bag_path:={path}', f'seed:={attempt}')
    try:
        n_rel = _release_sample(rig.wait_for('RELEASED trial 1'))
        rig.proc.send_signal(signal.SIGINT)
        code = rig.finish()
    finally:
        rig.kill()
    assert code == 0, rig.stderr
    assert 'Traceback' not in rig.stderr and 'Exception' not in rig.stderr
    assert 'stopped: SIGINT' in rig.stderr or 'bag closed' in rig.stderr
    with warnings.catch_warnings():
        warnings.simplefilter('error', bags.TruncatedBagWarning)
        sc = bags.scan(path)          # also checks the statistics against the chunks
    with open(path, 'rb') as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_count == len(sc.messages)
    counts = sc.counts()
    assert all(stats.channel_message_counts[sc.channels[t].id] == n for t, n in counts.items())
    bag = read_bag(path)
    assert [e[2] for e in bag.events if e[0] == 'RELEASED'] == [n_rel]
    assert np.array_equal(bag.gauge_sample, np.arange(len(bag.gauge_sample)))
    assert bag.gauge_sample[-1] >= n_rel


# --- a signal while the rig starts or ends -----------------------------------------------
ENTRY_RIG = [sys.executable, '-m', 'jaw_sim_pkg.nodes.entry', 'rig']   # what `rig` runs


def _catches(pid: int, sig: signal.Signals) -> bool:
    """Whether process ``pid`` has a handler of its own for ``sig`` (/proc SigCgt)."""
    try:
        with open(f'/proc/{pid}/status') as f:
            mask = next(int(ln.split()[1], 16) for ln in f if ln.startswith('SigCgt:'))
    except (FileNotFoundError, ProcessLookupError):
        return False
    return bool(mask >> (sig - 1) & 1)


def test_the_entry_puts_the_flag_up_before_the_node_module_loads(tmp_path, monkeypatch):
    from jaw_sim_pkg.nodes import entry
    from jaw_sim_pkg.nodes.stop_flag import StopFlag
    (tmp_path / 'fake_rig_node.py').write_text(
        'import signal\n'
        'AT_IMPORT = signal.getsignal(signal.SIGINT)\n'
        'def main(args=None, stop=None):\n'
        '    return 7 if stop is not None and not stop else 1\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(entry.NODES, 'fake', 'fake_rig_node')
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = entry.run('fake')
        after = {sig: signal.getsignal(sig) for sig in saved}
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
    import fake_rig_node
    assert isinstance(getattr(fake_rig_node.AT_IMPORT, '__self__', None), StopFlag)
    assert code == 7                                  # main got the flag, not yet set
    assert all(h == signal.SIG_IGN for h in after.values())   # and the end ignores both


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_rig_starts_stops_it_quietly(sig, tmp_path):
    """The flag is up before rclpy and numba load: a Ctrl-C then is no traceback, no file."""
    path = tmp_path / 'never.mcap'
    proc = subprocess.Popen(ENTRY_RIG + ['--ros-args', '-p', f'bag_path:={path}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not _catches(proc.pid, signal.SIGTERM) and proc.poll() is None:
            assert time.monotonic() < deadline, 'the rig never put its stop flag up'
            time.sleep(0.001)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert _lines(err) == [f'[rig] stopped ({sig.name}) before the run began: no bag written']
    assert not path.exists()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_after_the_bag_closed_leaves_exit_0(sig, tmp_path):
    """
    The interpreter's shutdown put the default action back: such a signal was a kill.

    The signal is sent every 20 ms from the bag's closing line to the exit, so some land in
    the shutdown (about half a second).
    """
    path = str(tmp_path / 'done.mcap')
    rig = Rig('auto_trigger:=true', 'realtime:=false', f'bag_path:={path}')
    try:
        rig.wait_for('bag closed')
        sent = 0
        while rig.proc.poll() is None:
            rig.proc.send_signal(sig)
            sent += 1
            time.sleep(0.02)
        code = rig.finish()
    finally:
        rig.kill()
    assert sent >= 1
    assert code == 0, rig.stderr
    assert 'Traceback' not in rig.stderr
    assert_own_run(path)


# --- bad input: one line, exit 2, nothing written ------------------------------------------
def _refused(params, path=None):
    p = subprocess.run(RIG + ['--ros-args'] + [a for x in params for a in ('-p', x)],
                       capture_output=True, text=True, timeout=TIMEOUT_S)
    assert p.returncode == 2, p.stderr
    assert 'Traceback' not in p.stderr
    lines = _lines(p.stderr)
    assert len(lines) == 1, p.stderr
    return lines[0]


def test_existing_bag_path_is_refused_unless_overwrite(tmp_path):
    path = tmp_path / 'kept.mcap'
    path.write_bytes(b'precious')
    line = _refused([f'bag_path:={path}'])
    assert str(path) in line and 'exists' in line and 'overwrite:=true' in line
    assert path.read_bytes() == b'precious'


def test_folder_and_unwritable_bag_paths_give_one_line(tmp_path):
    line = _refused([f'bag_path:={tmp_path}'])
    assert 'is a folder' in line
    line = _refused(['bag_path:=/proc/jaw_rig/trial.mcap'])
    assert '/proc/jaw_rig/trial.mcap' in line and 'cannot be written' in line
    assert not os.path.exists('/proc/jaw_rig')


@pytest.mark.parametrize('argv, words', [
    (['--timeout', '0', 'release'], ['--timeout', '0 must be a positive']),
    (['--timeout', '-1', 'release'], ['--timeout', '-1 must be a positive']),
    (['arm', '--threshold', '-5'], ['--threshold', '-5 must be a positive']),
])
def test_trigger_bad_command_line(argv, words):
    p = _trigger(*argv)
    assert p.returncode == 2
    lines = _lines(p.stderr)
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0]


def test_parameter_override_of_either_numeric_type_takes_effect(tmp_path):
    params = tmp_path / 'rig.yaml'
    # the wildcard form of config/rig.yaml: rcl then keeps the file's int beside the double
    params.write_text('/**:\n  ros__parameters:\n    sample_rate_hz: 10000\n    trials: 1\n')
    argv = ['rig', '--ros-args', '--params-file', str(params), '-p', 'sample_rate_hz:=5000.0',
            '-p', 'trials:=2.0']
    context = Context()
    rclpy.init(args=argv, context=context)
    try:
        node = rclpy.create_node('rig', context=context)
        config = mm.config_from_node(node, argv=argv)
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert config.sample_rate_hz == 5000.0
    assert config.trials == 2


def test_unreachable_threshold_and_stale_release_are_refused():
    config = rc.RigConfig.from_values({'initial_force': 80, 'realtime': False})
    dev = ls.DeviceEndpoint(config)
    sim = ls.SimulatorEndpoint(config)
    block = sim.first_block()
    for _ in range(2):
        reply, _ = dev.on_bar_state(block)
        _, block = sim.on_resistance(reply)
    with pytest.raises(ls.ThresholdOutOfRange, match=r'reachable thresholds: 0-80\.0 N'):
        dev.arm(1e9)
    assert dev.arm(80.0).startswith('armed')


def test_release_meant_for_an_earlier_trial_is_refused():
    from jaw_interfaces.srv import ReleaseSolenoid
    from jaw_sim_pkg.nodes.device_node import DeviceNode
    context = Context()
    rclpy.init(context=context)
    try:
        config = rc.RigConfig.from_values({'initial_force': 80, 'realtime': False})
        device = DeviceNode(config, context=context)
        sim = ls.SimulatorEndpoint(config)
        block = sim.first_block()
        for _ in range(2):
            reply, _ = device.endpoint.on_bar_state(block)
            _, block = sim.on_resistance(reply)
        device._trial_began_unix_ns = time.time_ns()     # as its LOADING sets it
        asked = device._trial_began_unix_ns - 3_000_000_000
        r = device._release(ReleaseSolenoid.Request(requested_unix_ns=asked),
                            ReleaseSolenoid.Response())
        assert r.accepted is False and 'meant for an earlier trial' in r.message
        r = device._release(ReleaseSolenoid.Request(requested_unix_ns=time.time_ns()),
                            ReleaseSolenoid.Response())
        assert r.accepted is True, r.message
        device.destroy_node()
    finally:
        context.try_shutdown()
