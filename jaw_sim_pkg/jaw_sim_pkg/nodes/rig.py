"""
The `rig` executable: simulator, device and recorder nodes in one process.

    rig --ros-args -p initial_force:=100 -p auto_trigger:=true -p realtime:=false

The parameters are validated before any node starts: a bad value prints one sentence on
stderr and exits with code 2.  One SingleThreadedExecutor spins all three nodes, so every
callback runs in one fixed order and the service calls land between two blocks; the
lockstep (not the executor) decides every number.  After `trials` trials the rig waits until
the recorder holds every message the nodes published, closes the bag and exits 0.
SIGINT/SIGTERM end it early, with the bag closed properly.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from ..rig.config import ConfigError
from . import messages as mm
from .device_node import DeviceNode
from .recorder_node import RecorderNode
from .simulator_node import SimulatorNode

DRAIN_TIMEOUT_S = 10.0


def _executor():
    """
    Return rclpy's C++ EventsExecutor where there is one, else the SingleThreadedExecutor.

    Both run every callback in one thread, one at a time.  The events executor hands each
    message to its callback as it arrives; the Python executor rebuilds a wait set for every
    spin (~0.3 ms here), which at 30 000 sensor messages per simulated second costs more
    than everything else the rig does.
    """
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:
        return SingleThreadedExecutor()


def _config(args):
    """Read and validate the rig parameters from the command line (raises ConfigError)."""
    node = Node('rig')
    try:
        return mm.config_from_node(node)
    finally:
        node.destroy_node()


def main(args=None):
    try:
        rclpy.init(args=args)
    except Exception as error:  # a malformed --ros-args line: say so, no traceback
        print(f'rig: the command line is not valid ROS arguments ({error}).'.replace('\n', ' '),
              file=sys.stderr)
        return 2
    nodes = []
    recorder = live = None
    try:
        try:
            config = _config(args)
            if config.live_view:    # Foxglove live view (nodes/live_view.py); port taken: exit 2
                from .live_view import LiveViewNode
                live = LiveViewNode(config.live_view_port)
        except ConfigError as error:
            print(f'rig: {error}', file=sys.stderr)
            return 2
        executor = _executor()
        if config.bag_path.lower() != 'none':
            recorder = RecorderNode(config, drain=isinstance(executor, SingleThreadedExecutor))
            nodes.append(recorder)
        device = DeviceNode(config)
        simulator = SimulatorNode(config, ready=recorder.subscribed if recorder else None)
        nodes += [device, simulator]
        if live is not None:
            nodes.append(live)
        for node in nodes:
            executor.add_node(node)
        if recorder is not None:
            simulator.get_logger().info(f'recording to {recorder.path}')
        while rclpy.ok() and not simulator.finished:
            executor.spin_once(timeout_sec=0.1)
        if recorder is not None:
            _drain(executor, recorder, (simulator, device))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT/SIGTERM shut the context down from the signal handler, possibly while a
        # callback publishes: that publish fails, and it is the shutdown, not an error
        if rclpy.ok():
            raise
    finally:
        if recorder is not None:
            recorder.close()
        if live is not None:
            live.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _drain(executor, recorder, publishers) -> None:
    """Spin until the recorder got every message the nodes published (or a timeout)."""
    expected = {}
    for node in publishers:
        for topic, n in node.published.items():
            if topic in recorder.received:
                expected[topic] = n
    deadline = time.monotonic() + DRAIN_TIMEOUT_S
    while rclpy.ok() and time.monotonic() < deadline:
        if all(recorder.received[t] >= n for t, n in expected.items()):
            return
        executor.spin_once(timeout_sec=0.05)
    missing = {t: n - recorder.received[t] for t, n in expected.items()
               if recorder.received[t] < n}
    recorder.get_logger().error(f'messages not recorded after {DRAIN_TIMEOUT_S:g} s: {missing}')


if __name__ == '__main__':
    sys.exit(main())
