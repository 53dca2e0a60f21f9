"""
Test-session environment: DDS confined to loopback and a per-run ROS domain.

Set here, before any test creates an rclpy context, for the whole pytest process and every
process a test starts:

- ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST always (no DDS packet leaves loopback).
- ROS_DOMAIN_ID = a domain this run holds for its whole length (``ros_domain.take``: a lock
  file per domain plus a probe of its DDS port), so two test runs on one machine never share
  one; $JAW_TEST_ROS_DOMAIN_ID names it instead (still locked: a held one is refused).

Nothing is skipped: if the ROS 2 workspace is not on the path the run stops with a message
that says how to set it up.
"""

import os

import pytest

from ros_domain import DOMAIN_ID_RANGE, DomainError, take

_DOMAIN_LOCK = []   # the open lock file of this run's domain, held until the run ends


def pytest_configure(config):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        domain_id, held = take(os.environ.get('JAW_TEST_ROS_DOMAIN_ID'))
    except DomainError as error:
        raise pytest.UsageError(str(error)) from None
    _DOMAIN_LOCK.append(held)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    try:
        import jaw_interfaces.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError as error:
        raise pytest.UsageError(
            f'the ROS 2 workspace is not on the path ({error}); run `make test`, or '
            '`make bootstrap && source ros2_ws/env.sh` before calling pytest') from None


def pytest_unconfigure(config):
    while _DOMAIN_LOCK:
        _DOMAIN_LOCK.pop().close()


def pytest_report_header(config):
    return (f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} "
            f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}")


@pytest.fixture(scope='session', autouse=True)
def ros_test_environment():
    """Check, for every test, that the loopback/domain settings are still in force."""
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
    assert int(os.environ['ROS_DOMAIN_ID']) in DOMAIN_ID_RANGE
    yield
