"""
The `trigger` executable: the experimenter's hand on the unloading device.

    trigger arm --threshold 100     arm the solenoid: release at the first force sample >= 100 N
    trigger release                 release the lower bar now
    trigger start [--initial-force N --mouth-opening MM --travel-distance MM]
    trigger --rig /rig2 release     the rig in namespace /rig2 (when several rigs answer)

It first finds the rigs that answer (their release services on the graph); with more than
one it refuses unless told which with ``--rig NS``.  A release carries the time it was
asked, so the device refuses it if a new trial has begun in the meantime.  Prints the
device's answer; exit code 0 when accepted, 1 when not accepted (the reason is printed),
2 for a bad command line or a threshold the subject cannot reach, 3 when no rig answers.
ROS arguments go after --ros-args as usual.
"""

from __future__ import annotations

import time

INVOKED_UNIX_NS = time.time_ns()   # before the slow imports: when the experimenter asked

import argparse  # noqa: E402
import sys  # noqa: E402

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402

from jaw_interfaces.srv import ArmSolenoid, ReleaseSolenoid, StartTrial  # noqa: E402

from ..recording import format as fmt  # noqa: E402
from . import messages as mm  # noqa: E402
from .discovery import DISCOVERY_S, use_loopback_udp  # noqa: E402

WAIT_S = 10.0
DEVICE_NODE = 'unloading_device'    # the node that offers the rig's services
SETTLE_S = 2.5     # after the rigs seen last changed, time for more of them to appear
MIN_LOOK_S = DISCOVERY_S   # from the start: a rig that missed the first exchange shows up
#                            with its next announcement (discovery.py)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not value > 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text} must be a positive, finite number')
    return value


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad command line is one line on stderr (exit 2), not usage + error."""

    def error(self, message):
        self.exit(2, f'{self.prog}: {message} (see {self.prog.split()[0]} --help)\n')


def _parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog='trigger', description=__doc__.split('\n\n')[0])
    p.add_argument('--timeout', type=_positive, default=WAIT_S,
                   help='seconds to wait for the rig (> 0; default %(default)s)')
    p.add_argument('--rig', metavar='NS', default=None,
                   help='namespace of the rig to command, e.g. /rig2 (needed when several '
                        'rigs answer)')
    sub = p.add_subparsers(dest='command', required=True)
    arm = sub.add_parser('arm', help='arm the solenoid with a release threshold')
    arm.add_argument('--threshold', type=_positive, required=True,
                     help='release threshold (N, > 0)')
    sub.add_parser('release', help='release the lower bar now')
    start = sub.add_parser('start', help='start a trial (rig with autostart:=false)')
    start.add_argument('--initial-force', type=float, default=0.0, help='N (0: configured)')
    start.add_argument('--mouth-opening', type=float, default=0.0, help='mm (0: configured)')
    start.add_argument('--travel-distance', type=float, default=0.0, help='mm (0: configured)')
    start.add_argument('--opener-force', type=float, default=0.0, help='N (0: configured)')
    return p


def _namespace(ns: str) -> str:
    return '/' + ns.strip('/')


def rig_namespaces(node) -> list[str]:
    """Namespaces of the rigs whose release service is on the graph ('/' for the root)."""
    tail = '/' + fmt.SERVICE_RELEASE
    out = []
    for name, types in node.get_service_names_and_types():
        if name.endswith(tail) and 'jaw_interfaces/srv/ReleaseSolenoid' in types:
            out.append(name[:-len(tail)] or '/')
    return sorted(out)


def device_namespaces(node) -> list[str]:
    """Namespaces of the unloading-device nodes on the graph (their services may lag)."""
    return sorted(ns or '/' for name, ns in node.get_node_names_and_namespaces()
                  if name == DEVICE_NODE)


def find_rig(node, wanted: str | None, timeout_s: float):
    """
    Return (namespace, None, 0) of the one rig to command, else (None, reason, exit code).

    The rig named by ``wanted`` is taken as soon as it answers.  Otherwise waits up to
    ``timeout_s`` for a first rig, then until the rigs seen have not changed for
    ``SETTLE_S`` and at least ``MIN_LOOK_S`` have passed since the start (one announcement
    period of the rigs, and a margin): every rig seen (a release service, or a device node
    whose services are still being discovered) restarts that wait, and a device node
    without its service yet is waited for.  Discovery of a second rig can come one
    announcement period after the first; a shorter look would command the one it saw.
    """
    start = time.monotonic()
    deadline = start + timeout_s
    earliest = min(deadline, start + MIN_LOOK_S)
    found, settle, seen = [], None, None
    while time.monotonic() < deadline:
        found = rig_namespaces(node)
        if wanted is not None and wanted in found:
            return wanted, None, 0
        pending = sorted(set(device_namespaces(node)) - set(found))
        if found and (found, pending) != seen:
            seen = (found, pending)
            settle = min(deadline, max(earliest, time.monotonic() + SETTLE_S))
        if settle is not None and time.monotonic() >= settle and not pending:
            break
        rclpy.spin_once(node, timeout_sec=0.05)
    if wanted is not None:
        others = f' (rigs answering: {", ".join(found)})' if found else ''
        return None, (f'no rig in namespace {wanted} did answer within {timeout_s:g} s'
                      f'{others}'), 3
    if not found:
        return None, (f'service {fmt.SERVICE_RELEASE} did not answer within {timeout_s:g} s '
                      '(is the rig running, with the same ROS_DOMAIN_ID?)'), 3
    if len(found) > 1:
        return None, (f'{len(found)} rigs answer ({", ".join(found)}); say which with '
                      f'--rig NS, e.g. trigger --rig {found[-1]} ...'), 2
    return found[0], None, 0


def call(node, srv_type, name, request, timeout_s=WAIT_S):
    """Call a service once; return the response, or None when it does not appear."""
    client = node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        return future.result()
    finally:
        node.destroy_client(client)


def _request(opts):
    if opts.command == 'arm':
        return ArmSolenoid, fmt.SERVICE_ARM, ArmSolenoid.Request(threshold_n=opts.threshold)
    if opts.command == 'release':
        return ReleaseSolenoid, fmt.SERVICE_RELEASE, ReleaseSolenoid.Request(
            requested_unix_ns=INVOKED_UNIX_NS)
    req = StartTrial.Request()
    c = req.condition
    c.initial_force_n = opts.initial_force
    c.mouth_opening_m = opts.mouth_opening * 1e-3
    c.travel_distance_m = opts.travel_distance * 1e-3
    c.opener_force_n = opts.opener_force
    return StartTrial, fmt.SERVICE_START_TRIAL, req


def main(args=None):
    argv, ros_args = mm.split_ros_args(sys.argv[1:] if args is None else args)
    try:
        opts = _parser().parse_args(argv)
    except SystemExit as exc:
        return 2 if exc.code else 0
    srv, service, req = _request(opts)
    wanted = None if opts.rig is None else _namespace(opts.rig)
    use_loopback_udp()      # no shared-memory port of an earlier trigger (discovery.py)
    with rclpy.init(args=['trigger'] + ros_args):
        node = rclpy.create_node('trigger')
        try:
            ns, why, code = find_rig(node, wanted, opts.timeout)
            if ns is None:
                print(f'trigger: {why}', file=sys.stderr)
                return code
            name = ns.rstrip('/') + '/' + service
            response = call(node, srv, name, req, opts.timeout)
        except (KeyboardInterrupt, ExternalShutdownException):
            return 130
        finally:
            node.destroy_node()
    if response is None:
        print(f'trigger: service {name} did not answer within {opts.timeout:g} s '
              '(is the rig running, with the same ROS_DOMAIN_ID?)', file=sys.stderr)
        return 3
    if not response.accepted and getattr(response, 'out_of_range', False):
        print(f'trigger: not accepted: {response.message}', file=sys.stderr)
        return 2
    print(f'{"accepted" if response.accepted else "not accepted"}: {response.message}')
    return 0 if response.accepted else 1


if __name__ == '__main__':
    sys.exit(main())
