"""
The `rig` executable: simulator, device and their recording in one process.

    rig --ros-args -p initial_force:=100 -p auto_trigger:=true -p realtime:=false
    rig --ros-args -r __ns:=/rig2 -p bag_path:=bags/rig2.mcap      (a second rig beside one)

Contract:

1. The parameters are validated before anything starts: a bad value, an existing
   ``bag_path`` (without ``overwrite:=true``) or a path that cannot be written prints one
   sentence on stderr and exits 2, leaving no file behind.
2. The rig announces its run (random ``run_id``) on ``rig/run`` and listens ``SETTLE_S`` for
   other rigs on the same names.  If an earlier one is there, it refuses (exit 2) with one
   line that names it and says how to separate the two: a namespace or a ROS domain.  One
   heard only during the run stops it the same way, its bag kept.
3. One executor spins both nodes; every lockstep message carries the run id, and messages
   of another run are dropped and counted.  The nodes' publishers write each message to the
   bag as they publish it (``nodes.publishing``), so the bag is exactly this run's.
4. SIGINT/SIGTERM set a flag; the rig stops between two callbacks and closes the bag with
   everything published until then, with true statistics; exit 0.  Through ``nodes.entry``
   (the ``rig`` script) the flag is up before this module loads, and a signal after the run
   is ignored: at either end a signal gives exit 0 and no traceback.  A SIGKILL loses at most
   the open 1 ms chunk, never an event (``recover BAG`` completes such a file).
"""

from __future__ import annotations

import os
import random
import socket
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from jaw_interfaces.msg import RigRun

from ..recording import format as fmt
from ..recording.mcap_writer import RecordingError
from ..rig.config import ConfigError
from ..rig.lockstep import warm_up
from . import messages as mm
from .stop_flag import StopFlag
from .device_node import DeviceNode
from .discovery import DISCOVERY_S
from .publishing import BagSink
from .recorder_node import open_bag
from .simulator_node import SimulatorNode

SETTLE_S = DISCOVERY_S   # time for DDS discovery to show another rig before this one starts
ANNOUNCEMENT_GRACE_S = DISCOVERY_S   # more time for the announcement of a simulator seen
#                          (one announcement period and a margin: discovery.py)
MIN_SPIN_S = 0.3   # of which at least this is spent taking the other rigs' announcements
HAND_OVER_S = 0.01  # wall s of lockstep exchanges between two looks at services and timers


def make_executor(context=None):
    """
    Return rclpy's C++ EventsExecutor where there is one, else the SingleThreadedExecutor.

    Both run every callback in one thread, one at a time.  The events executor hands each
    message to its callback as it arrives; the Python executor rebuilds a wait set for every
    spin (~0.3 ms here), which at 30 000 sensor messages per simulated second costs more
    than everything else the rig does.
    """
    try:    # not in every rclpy release
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        return SingleThreadedExecutor(context=context)


class RunGuard(Node):
    """
    The rig's first node: its parameters, its announcement on rig/run, the other rigs heard.

    Made before any other node and kept to the end, so the process has one DDS participant
    for its whole run.  (A throwaway node that read the parameters first took the
    participant down with it; its destruction hung once in ~6 starts under load, inside
    Fast DDS's ``set_listener``, with discovery callbacks of the other rig in flight.)
    """

    def __init__(self, run_id: int, **kwargs):
        super().__init__('rig', **kwargs)
        self.own = RigRun(run_id=run_id, created_unix_ns=time.time_ns(), pid=os.getpid(),
                          host=socket.gethostname(),
                          fully_qualified_namespace=self.get_namespace(), bag_path='')
        self.others: dict[int, RigRun] = {}
        self._pub = self.create_publisher(RigRun, fmt.RIG_RUN.ros_name, mm.LATCHED)
        self.create_subscription(RigRun, fmt.RIG_RUN.ros_name, self._heard,
                                 mm.LATCHED_ALL_WRITERS)

    def config(self, argv):
        """Read and validate the rig parameters on this node (raises ConfigError)."""
        return mm.config_from_node(self, argv=argv)

    def announce(self, bag_path: str) -> None:
        """Publish this run (latched) on rig/run."""
        self.own.bag_path = bag_path
        self._pub.publish(self.own)

    def _heard(self, msg: RigRun) -> None:
        if msg.run_id != self.own.run_id:
            self.others[msg.run_id] = msg

    def earlier(self) -> RigRun | None:
        """Return the earliest rig heard that began before this one (None: there is none)."""
        mine = (self.own.created_unix_ns, self.own.run_id)
        earlier = [r for r in self.others.values() if (r.created_unix_ns, r.run_id) < mine]
        return min(earlier, key=lambda r: (r.created_unix_ns, r.run_id)) if earlier else None

    def conflict(self) -> str | None:
        """
        One sentence naming the rig this one must give way to (None when there is none).

        That is the earliest rig heard that began before this one or, when a jaw simulator
        already publishes on these names, the rig it belongs to: a rig heard, whichever began
        first (it passed its own look before this one), else the node alone.
        """
        r = self.earlier()
        node, topic = (None, '') if r is not None else self.other_simulator()
        if r is None and node is not None and self.others:
            r = min(self.others.values(), key=lambda o: (o.created_unix_ns, o.run_id))
        if r is not None:
            bag = f', recording {r.bag_path}' if r.bag_path else ''
            started = time.strftime('%H:%M:%S', time.localtime(r.created_unix_ns * 1e-9))
            who = (f'another rig runs on these topics: run {r.run_id:016x} (pid {r.pid} on '
                   f'{r.host}, namespace {r.fully_qualified_namespace}{bag}, started '
                   f'{started})')
        elif node is not None:
            who = f'another jaw simulator (node {node}) publishes on {topic}'
        else:
            return None
        ns = self.get_namespace().rstrip('/')
        return (f'{who}; give this rig its own namespace (--ros-args -r __ns:={ns}/rig2) or '
                f'ROS domain (ROS_DOMAIN_ID=<n> for both it and its trigger)')

    def other_simulator(self) -> tuple[str | None, str]:
        """Return the node publishing on this rig's bar-state topic (None: none), and the topic."""
        topic = self.resolve_topic_name(fmt.BAR_STATE_BLOCK.ros_name)
        pubs = self.get_publishers_info_by_topic(topic)
        if not pubs:
            return None, topic
        return pubs[0].node_namespace.rstrip('/') + '/' + pubs[0].node_name, topic

    def wait(self, executor, stop, settle_s: float = SETTLE_S,
             grace_s: float = ANNOUNCEMENT_GRACE_S) -> str | None:
        """
        Spin ``settle_s`` (discovery), then return ``conflict()``.

        A simulator seen on the graph before any rig's announcement has arrived gets up to
        ``grace_s`` more for that announcement: DDS reports a discovered endpoint before it
        has delivered the latched sample, and a rig started together with this one was
        refused that way (CI), with a refusal that named a node instead of the run and its
        bag.
        """
        def spin_until(deadline, done=lambda: False):
            while time.monotonic() < deadline and not stop and not done():
                executor.spin_once(timeout_sec=0.05)

        spin_until(time.monotonic() + settle_s)
        if not self.others and self.other_simulator()[0] is not None:
            spin_until(time.monotonic() + grace_s, lambda: bool(self.others))
        return self.conflict()


class RigNodes:
    """The simulator and device of one run, recording into ``writer`` (None: no bag)."""

    def __init__(self, config, params=None, writer=None, run_id: int | None = None,
                 context=None, direct: bool = True):
        self.run_id = run_id or random.getrandbits(63) | 1
        self.writer = writer
        self.sink = BagSink(writer, config.topics) if writer is not None else None
        kw = {} if context is None else {'context': context}
        self.device = DeviceNode(config, params, sink=self.sink, run_id=self.run_id,
                                 direct=direct, **kw)
        self.simulator = SimulatorNode(config, params, sink=self.sink, run_id=self.run_id,
                                       direct=direct, **kw)
        self.nodes = (self.device, self.simulator)

    def run_until_recorded(self, executor, stop=None, timeout_s: float | None = None,
                           guard: RunGuard | None = None) -> str:
        """
        Spin until the last trial is done, ``stop`` is set, or another rig shows up.

        Returns why it ended: 'done', the signal's name, or the guard's conflict sentence.
        Every message published until then is already in the bag.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.simulator.finished:
            if stop:
                return stop.signal
            if guard is not None and guard.earlier() is not None:
                return guard.conflict()
            if deadline is not None and time.monotonic() > deadline:
                raise RuntimeError(f'the rig did not finish in {timeout_s:g} s')
            moved = self._hand_over()
            # services (trigger), pacing timers and DDS traffic between two blocks
            executor.spin_once(timeout_sec=0.0 if moved else 0.01)
        return 'done'

    def _hand_over(self, budget_s: float = HAND_OVER_S) -> bool:
        """
        Pass lockstep messages between the nodes in-process; tell if any moved.

        For at most ``budget_s`` of wall time, so that services, timers and a stop signal are
        looked at every few milliseconds.  Counted in wall time rather than in blocks: each
        look (``spin_once``) gives the CPU away, and on a loaded machine getting it back
        took milliseconds, which at a look every 20 blocks was half of the rig's time.
        """
        sim, dev = self.simulator, self.device
        moved = False
        end = time.monotonic() + budget_s
        while sim.outbox or dev.outbox:
            moved = True
            while sim.outbox:
                dev.take_block(sim.outbox.popleft())
            while dev.outbox:
                sim.take_reply(dev.outbox.popleft())
            if time.monotonic() > end:
                break
        return moved

    def close(self) -> None:
        """Close the bag (summary, statistics) and destroy the nodes."""
        if self.writer is not None:
            self.writer.close()
        for node in self.nodes:
            node.destroy_node()


def main(args=None, stop=None):
    """
    Run the rig (ros2/examples style).

    ``stop`` is the SIGINT/SIGTERM flag (``nodes.entry`` puts it up before this module is
    imported); without one, one is put up here.
    """
    argv = sys.argv if args is None else list(args)
    try:
        ros = rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # a malformed --ros-args line: say so, no traceback
        print(f'rig: the command line is not valid ROS arguments ({error}).'.replace('\n', ' '),
              file=sys.stderr)
        return 2
    with ros:                   # ros2/examples: the context ends with the block
        stop = StopFlag() if stop is None else stop
        try:
            return _run(argv, stop)
        except ExternalShutdownException:
            return 0


LIVE_VIEW_DRAIN_S = 1.0   # s the live view may still forward after the last block


def _run(argv, stop) -> int:
    guard = RunGuard(random.getrandbits(63) | 1)
    try:
        return _run_guarded(argv, stop, guard)
    finally:
        guard.destroy_node()


def _run_guarded(argv, stop, guard: RunGuard) -> int:
    try:
        config = guard.config(argv)
    except ConfigError as error:
        return _refuse(error)
    if stop:
        return _stopped_before_the_run(stop)
    executor = make_executor()
    run_id = guard.own.run_id
    record = config.bag_path.lower() != 'none'
    guard.announce(config.bag_path if record else '')
    executor.add_node(guard)
    # while DDS discovers the other rigs: load the compiled physics, so that the first
    # trial runs at full speed (counted in the settle time: discovery runs meanwhile)
    warm_s = warm_up()
    conflict = guard.wait(executor, stop, max(SETTLE_S - warm_s, MIN_SPIN_S))
    if conflict is not None:
        return _refuse(conflict)
    if stop:
        return _stopped_before_the_run(stop)
    try:
        writer, live = _open_outputs(config, run_id, record)
    except (RecordingError, ConfigError) as error:
        return _refuse(error)
    rig = RigNodes(config, writer=writer, run_id=run_id)
    why, n, sent = _spin(executor, rig, live, guard, stop)
    stopped = '' if why == 'done' else f' (stopped: {why})'
    if writer is not None:
        print(f'[rig] bag closed: {writer.path} ({n} messages; {sent} published on the '
              f'recorded topics){stopped}', file=sys.stderr)
    dropped = rig.simulator.runs.dropped + rig.device.runs.dropped
    if dropped:
        print(f'[rig] dropped {dropped} lockstep messages of other rig runs', file=sys.stderr)
    if why not in ('done', 'SIGINT', 'SIGTERM'):     # an earlier rig showed up
        return _refuse(why)
    return 0


def _stopped_before_the_run(stop) -> int:
    """Say that a signal came before the first trial (nothing recorded); return exit code 0."""
    print(f'[rig] stopped ({stop.signal}) before the run began: no bag written', file=sys.stderr)
    return 0


def _refuse(why) -> int:
    """Say why the rig cannot run (or stopped) in one line; return exit code 2."""
    print(f'rig: {why}', file=sys.stderr)
    return 2


def _open_outputs(config, run_id: int, record: bool):
    """Return the bag writer (None: no bag) and the live view (None: off)."""
    writer = open_bag(config, None, None, run_id) if record else None
    live = None
    if config.live_view:    # Foxglove live view (nodes/live_view.py); port taken: exit 2
        from .live_view import LiveViewNode     # local: it needs foxglove, only for the view
        try:
            live = LiveViewNode(config.live_view_port)
        except ConfigError:
            if writer is not None:
                writer.close()
            raise
    return writer, live


def _spin(executor, rig: RigNodes, live, guard, stop):
    """Run the trials to the end or the stop; return why, messages recorded and published."""
    log = rig.simulator.get_logger()
    try:
        if live is not None:
            executor.add_node(live)
        for node in rig.nodes:
            executor.add_node(node)
        if rig.writer is not None:
            log.info(f'recording to {rig.writer.path} (run {rig.run_id:016x})')
        why = rig.run_until_recorded(executor, stop, guard=guard)
    finally:
        n = sum(rig.sink.counts.values()) if rig.sink else 0
        sent = sum(c for node in rig.nodes for t, c in node.published.items()
                   if rig.sink and t in rig.sink.counts)
        if live is not None:
            # the view forwards what the last blocks published before it closes: a fast run
            # would otherwise end before IMPACT and TRIAL_DONE reach the viewer
            end = time.monotonic() + LIVE_VIEW_DRAIN_S
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.005)
        rig.close()
        if live is not None:
            live.close()
    return why, n, sent


if __name__ == '__main__':
    from jaw_sim_pkg.nodes.entry import run_main
    sys.exit(run_main(main))
