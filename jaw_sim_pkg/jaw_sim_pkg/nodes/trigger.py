"""
The `trigger` executable: the experimenter's hand on the unloading device.

    trigger arm --threshold 100     arm the solenoid: release at the first force sample >= 100 N
    trigger release                 release the lower bar now
    trigger start [--initial-force N --mouth-opening MM --travel-distance MM]

Prints the device's answer; exit code 0 when accepted, 1 when not accepted (the reason is
printed), 2 for a bad command line, 3 when the service does not appear.  ROS arguments go
after --ros-args as usual.
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from jaw_interfaces.srv import ArmSolenoid, ReleaseSolenoid, StartTrial

from ..rig import config as rc
from . import messages as mm

WAIT_S = 10.0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='trigger', description=__doc__.split('\n\n')[0])
    p.add_argument('--timeout', type=float, default=WAIT_S,
                   help='seconds to wait for the service (default %(default)s)')
    sub = p.add_subparsers(dest='command', required=True)
    arm = sub.add_parser('arm', help='arm the solenoid with a release threshold')
    arm.add_argument('--threshold', type=float, required=True, help='release threshold (N)')
    sub.add_parser('release', help='release the lower bar now')
    start = sub.add_parser('start', help='start a trial (rig with autostart:=false)')
    start.add_argument('--initial-force', type=float, default=0.0, help='N (0: configured)')
    start.add_argument('--mouth-opening', type=float, default=0.0, help='mm (0: configured)')
    start.add_argument('--travel-distance', type=float, default=0.0, help='mm (0: configured)')
    start.add_argument('--opener-force', type=float, default=0.0, help='N (0: configured)')
    return p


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


def main(args=None):
    argv, ros_args = mm.split_ros_args(sys.argv[1:] if args is None else args)
    try:
        opts = _parser().parse_args(argv)
    except SystemExit as exc:
        return 2 if exc.code else 0
    if opts.command == 'arm':
        srv, name, req = ArmSolenoid, rc.SERVICE_ARM, ArmSolenoid.Request(
            threshold_n=opts.threshold)
    elif opts.command == 'release':
        srv, name, req = ReleaseSolenoid, rc.SERVICE_RELEASE, ReleaseSolenoid.Request()
    else:
        req = StartTrial.Request()
        c = req.condition
        c.initial_force_n = opts.initial_force
        c.mouth_opening_m = opts.mouth_opening * 1e-3
        c.travel_distance_m = opts.travel_distance * 1e-3
        c.opener_force_n = opts.opener_force
        srv, name = StartTrial, rc.SERVICE_START_TRIAL
    rclpy.init(args=['trigger'] + ros_args)
    node = rclpy.create_node('trigger')
    try:
        response = call(node, srv, name, req, opts.timeout)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if response is None:
        print(f'trigger: service {name} did not answer within {opts.timeout:g} s '
              '(is the rig running, with the same ROS_DOMAIN_ID?)', file=sys.stderr)
        return 3
    print(f'{"accepted" if response.accepted else "not accepted"}: {response.message}')
    return 0 if response.accepted else 1


if __name__ == '__main__':
    sys.exit(main())
