"""
The rig's look for other rigs (nodes/rig.py RunGuard) when discovery is half done.

DDS can show another rig's simulator on the graph before that rig's latched announcement on
rig/run has arrived (CI: of two rigs started together, the one refused named a node, not the
run).  In one process, with the announcement sent late by a timer:

- a simulator seen without an announcement waits for one, and the refusal then names the
  run (whether that rig began before or after this one: its simulator already runs);
- a simulator that no announcement ever comes for is named as a node, after the grace;
- an earlier rig's announcement taken before this rig announced its own is still heard at
  the first spin (a depth-1 reader kept only the newest of the two: both rigs ran);
- a later rig without a running simulator is no conflict (it is the one to give way), and
  this look does not wait the grace for it.
"""

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from jaw_interfaces.msg import BarStateBlock, RigRun
from jaw_sim_pkg.nodes import messages as mm
from jaw_sim_pkg.nodes.rig import RunGuard
from jaw_sim_pkg.recording import format as fmt

SETTLE_S, GRACE_S = 0.5, 3.0
OTHER_RUN = 0x0123456789abcdef


@pytest.fixture
def world():
    """A RunGuard under test and a second node that plays the other rig, one executor."""
    context = Context()
    rclpy.init(context=context)
    guard = RunGuard(0x11, context=context)
    other = rclpy.create_node('jaw_simulator', namespace='/', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(guard)
    executor.add_node(other)
    try:
        yield guard, other, executor
    finally:
        executor.shutdown()
        for node in (guard, other):
            node.destroy_node()
        context.try_shutdown()


def _announce_later(other, delay_s, created_unix_ns):
    """Publish the other rig's latched announcement ``delay_s`` from now, once."""
    pub = other.create_publisher(RigRun, fmt.RIG_RUN.ros_name, mm.LATCHED)
    msg = RigRun(run_id=OTHER_RUN, created_unix_ns=created_unix_ns, pid=4242, host='bench',
                 fully_qualified_namespace='/', bag_path='bags/other.mcap')
    timer = None

    def fire():
        pub.publish(msg)
        timer.cancel()
    timer = other.create_timer(delay_s, fire)


class _NoStop:
    """A stop flag never set (a StopFlag would take pytest's own SIGINT handler)."""

    signal = None

    def __bool__(self):
        return False


def _look(guard, executor):
    t0 = time.monotonic()
    why = guard.wait(executor, _NoStop(), settle_s=SETTLE_S, grace_s=GRACE_S)
    return why, time.monotonic() - t0


@pytest.mark.parametrize('began', ['before', 'after'])
def test_a_simulator_seen_before_its_announcement_is_named_by_its_run(world, began):
    guard, other, executor = world
    other.create_publisher(BarStateBlock, fmt.BAR_STATE_BLOCK.ros_name, 10)
    created = guard.own.created_unix_ns + (-1 if began == 'before' else 1) * 10**9
    _announce_later(other, SETTLE_S + 1.0, created)           # after the settle, in the grace
    why, took_s = _look(guard, executor)
    assert why is not None
    assert f'another rig runs on these topics: run {OTHER_RUN:016x}' in why, why
    assert 'bags/other.mcap' in why and '__ns:=/rig2' in why and 'ROS_DOMAIN_ID' in why
    assert took_s < SETTLE_S + GRACE_S, 'the look did not end when the announcement came'


def test_a_simulator_without_an_announcement_is_named_as_a_node_after_the_grace(world):
    guard, other, executor = world
    other.create_publisher(BarStateBlock, fmt.BAR_STATE_BLOCK.ros_name, 10)
    why, took_s = _look(guard, executor)
    assert why is not None and 'another jaw simulator (node /jaw_simulator)' in why, why
    assert '/rig/bar_state_block' in why
    assert took_s >= SETTLE_S + GRACE_S


def test_a_later_rig_without_a_running_simulator_is_no_conflict(world):
    guard, other, executor = world
    _announce_later(other, 0.1, guard.own.created_unix_ns + 10**9)
    why, took_s = _look(guard, executor)
    assert why is None
    assert guard.others and OTHER_RUN in guard.others        # it was heard, and let be
    assert took_s < SETTLE_S + GRACE_S


def test_an_earlier_rig_is_named_without_a_simulator(world):
    guard, other, executor = world
    _announce_later(other, 0.1, guard.own.created_unix_ns - 10**9)
    why, _ = _look(guard, executor)
    assert why is not None and f'run {OTHER_RUN:016x}' in why, why


def test_an_earlier_announcement_is_heard_though_this_rig_announced_after_it(world):
    guard, other, executor = world
    pub = other.create_publisher(RigRun, fmt.RIG_RUN.ros_name, mm.LATCHED)
    pub.publish(RigRun(run_id=OTHER_RUN, created_unix_ns=guard.own.created_unix_ns - 10**9,
                       pid=4242, host='bench', fully_qualified_namespace='/', bag_path=''))
    time.sleep(0.5)          # delivered into the guard's reader; nothing spins (warm-up)
    guard.announce('bags/mine.mcap')
    time.sleep(0.5)
    why, _ = _look(guard, executor)
    assert why is not None and f'run {OTHER_RUN:016x}' in why, (why, guard.others)
