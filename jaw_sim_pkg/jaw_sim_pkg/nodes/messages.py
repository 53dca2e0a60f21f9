"""
Shared by the rig's nodes: QoS, run filter, rig parameters from the CLI, entry points.

The messages themselves (lockstep records <-> jaw_interfaces messages, and their CDR
values) are defined once in ``recording.messages``; topic names and frame ids in
``recording.format``.
"""

from __future__ import annotations

import sys

import rclpy
import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording import format as fmt
from ..rig import config as rc
from .stop_flag import StopFlag

# Every rig topic: reliable, keep-all.  No sample may be dropped: the lockstep and the bag
# (contiguous sample indices) rely on it.
RELIABLE_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE, depth=0)
# The trial condition is state: late joiners get the current one.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A reader of a latched topic that many writers publish on (every rig's rig/run): one keyless
# history of depth 1 keeps only the newest sample of all writers, so a rig's own announcement
# overwrote one received from an earlier rig before the first spin, and two rigs started
# together both ran.  Keep-all keeps each writer's latched sample until it is taken.
LATCHED_ALL_WRITERS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_of(channel: fmt.Channel) -> QoSProfile:
    """Return the QoS every node uses for ``channel``."""
    return LATCHED if channel.latched else RELIABLE_ALL


class RunFilter:
    """
    Pass the lockstep messages of this rig run; drop another run's, count them, warn once.

    Every lockstep message carries its rig's random ``run_id``, so a second rig on the same
    topics can never step this one.  ``run_id`` None (a standalone device): the run of the
    first message ``accepts`` is told to ``adopt`` (block 0) becomes this run.
    """

    def __init__(self, logger, what: str, run_id: int | None = None):
        self.run_id = run_id
        self.dropped = 0            # messages of other runs
        self._log, self._what = logger, what

    def accepts(self, run_id: int, adopt: bool = False) -> bool:
        """Tell whether a message of run ``run_id`` belongs to this run (else count it)."""
        if self.run_id is None and adopt:
            self.run_id = run_id
        if run_id == self.run_id:
            return True
        self.dropped += 1
        if self.dropped == 1:
            self._log.warn(f'dropping {self._what} of another rig run ({run_id:x}; this run '
                           f'is {self.run_id or 0:x})')
        return False


# --- parameters ----------------------------------------------------------------------------
def declare_rig_parameters(node) -> dict:
    """
    Declare every rig parameter on ``node`` (any type accepted) and return name -> value.

    Dynamic typing because ``-p initial_force:=100`` arrives as an INTEGER; the types and
    ranges are checked by rig.config, which can say in one sentence what is wrong.
    """
    values = {}
    for spec in rc.SPECS:
        param = node.declare_parameter(
            spec.name, spec.default,
            ParameterDescriptor(description=spec.description, dynamic_typing=True))
        values[spec.name] = _plain(param.value)
    return values


def unknown_overrides(node) -> list:
    """Parameter names given with -p that no rig parameter (nor use_sim_time) answers to."""
    known = set(rc.SPEC) | {'use_sim_time', 'start_type_description_service'}
    return sorted(set(node._parameter_overrides) - known)


def _plain(value):
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return list(value)
    return value


def cli_parameter_overrides(argv, node_name: str) -> dict:
    """
    Name -> value of the ``-p name:=value`` items of a command line, the last one winning.

    rcl keeps a value per YAML type, so after ``--params-file`` with ``sample_rate_hz:
    10000`` a ``-p sample_rate_hz:=5000.0`` of the other numeric type is silently lost;
    reading the command line again makes every ``-p`` take effect, of either type.
    """
    out, in_ros = {}, False
    argv = list(sys.argv if argv is None else argv)
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(argv):
            name, sep, text = argv[i + 1].partition(':=')
            if not sep:
                continue
            scope, _, name = name.rpartition(':')
            if scope not in ('', '*', node_name):
                continue
            try:
                out[name] = yaml.safe_load(text)
            except yaml.YAMLError:
                out[name] = text
    return out


def config_from_node(node, params=None, argv=None) -> rc.RigConfig:
    """
    Declare the rig parameters on a node and validate them (raises ConfigError).

    ``argv``: the command line the node's context was made from (None: sys.argv), whose
    ``-p`` items override what rcl reports (see ``cli_parameter_overrides``).
    """
    values = declare_rig_parameters(node)
    unknown = unknown_overrides(node)
    if unknown:
        raise rc.ConfigError(f'unknown parameter {unknown[0]}; known parameters: '
                             f'{", ".join(rc.SPEC)}.')
    for name, value in cli_parameter_overrides(argv, node.get_name()).items():
        if name in values:
            values[name] = _plain(value)
    return rc.RigConfig.from_values(values, params)


# --- entry points ----------------------------------------------------------------------------
def split_ros_args(argv):
    """Return (own arguments, ['--ros-args', ...]) of a command line."""
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def spin_until_finished(make_node, prog: str, args=None, stop: StopFlag | None = None) -> int:
    """
    Run one node alone until it is finished (ros2/examples style ``main``).

    A configuration error: one line on stderr, exit code 2.  SIGINT/SIGTERM end the spin
    between two callbacks (``stop``, else a ``StopFlag`` put up here), without a traceback.
    """
    with rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO):
        stop = StopFlag() if stop is None else stop
        if stop:            # stopped while starting: nothing begun, nothing to close
            return 0
        try:
            node = make_node()
        except rc.ConfigError as error:
            print(f'{prog}: {error}', file=sys.stderr)
            return 2
        try:
            while not stop and not node.finished:
                rclpy.spin_once(node, timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        finally:
            node.destroy_node()
    return 0
