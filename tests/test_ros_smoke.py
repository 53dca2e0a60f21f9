"""Smoke test: jaw_interfaces types over rclpy (topic and service) inside one process."""

import os
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from jaw_interfaces.msg import StrainGaugeForce
from jaw_interfaces.srv import ArmSolenoid

TIMEOUT_S = 10.0


def _wait_for(predicate, timeout_s=TIMEOUT_S, what='condition'):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
        time.sleep(0.01)


@pytest.fixture
def ros():
    """Two nodes in an own rclpy Context, spun by one executor in a background thread."""
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = [rclpy.create_node(name, context=context) for name in ('smoke_a', 'smoke_b')]
    for node in nodes:
        executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield context, nodes[0], nodes[1]
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
        thread.join(timeout=TIMEOUT_S)


def test_context_uses_per_run_domain(ros):
    context, _, _ = ros
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert context.get_domain_id() == int(os.environ['ROS_DOMAIN_ID'])


def test_strain_gauge_force_round_trip(ros):
    _, talker, listener = ros
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    received = []
    listener.create_subscription(StrainGaugeForce, 'smoke/strain_gauge_force',
                                 received.append, qos)
    publisher = talker.create_publisher(StrainGaugeForce, 'smoke/strain_gauge_force', qos)
    _wait_for(lambda: publisher.get_subscription_count() >= 1, what='subscriber matching')

    sent = StrainGaugeForce()
    sent.header.stamp.sec = 12
    sent.header.stamp.nanosec = 345_678_901
    sent.header.frame_id = 'upper_bar_gauge'
    sent.sample_index = 2**40 + 7
    sent.force_n = 99.875
    sent.bridge_signal_mv_per_v = -0.123456789
    publisher.publish(sent)
    _wait_for(lambda: received, what='the StrainGaugeForce message')

    got = received[0]
    assert got is not sent
    assert got.header.stamp.sec == 12
    assert got.header.stamp.nanosec == 345_678_901
    assert got.header.frame_id == 'upper_bar_gauge'
    assert got.sample_index == 2**40 + 7
    assert got.force_n == 99.875
    assert got.bridge_signal_mv_per_v == -0.123456789
    assert got == sent


def test_arm_solenoid_service(ros):
    _, server_node, client_node = ros

    def arm(request, response):
        response.accepted = request.threshold_n > 0.0
        response.message = (f'armed at {request.threshold_n:.1f} N' if response.accepted
                            else f'threshold_n={request.threshold_n} N must be positive')
        return response

    server_node.create_service(ArmSolenoid, 'smoke/arm_solenoid', arm)
    client = client_node.create_client(ArmSolenoid, 'smoke/arm_solenoid')
    assert client.wait_for_service(timeout_sec=TIMEOUT_S), 'service did not appear'

    def call(threshold_n):
        done = threading.Event()
        future = client.call_async(ArmSolenoid.Request(threshold_n=threshold_n))
        future.add_done_callback(lambda _: done.set())
        assert done.wait(TIMEOUT_S), f'no response to threshold_n={threshold_n}'
        return future.result()

    response = call(80.0)
    assert response.accepted is True
    assert response.message == 'armed at 80.0 N'

    response = call(-5.0)
    assert response.accepted is False
    assert response.message == 'threshold_n=-5.0 N must be positive'
