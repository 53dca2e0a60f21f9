"""
Test-session environment: DDS confined to loopback and a per-run ROS domain.

Set here, before any test creates an rclpy context, for the whole pytest process and every
process a test starts:

- ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST always (no DDS packet leaves loopback).
- ROS_DOMAIN_ID = $JAW_TEST_ROS_DOMAIN_ID when given (``make test`` sets it per run),
  else 1 + (pid % 101), so two test runs on one machine do not see each other.

Nothing is skipped: if the ROS 2 workspace is not on the path the run stops with a message
that says how to set it up.
"""

import os

import pytest

DOMAIN_ID_RANGE = range(1, 102)   # Fast DDS port mapping allows 0..101 on Linux; 0 is default


def _per_run_domain_id():
    given = os.environ.get('JAW_TEST_ROS_DOMAIN_ID')
    if given is None:
        return 1 + os.getpid() % 101
    try:
        domain_id = int(given)
    except ValueError:
        raise pytest.UsageError(
            f'JAW_TEST_ROS_DOMAIN_ID={given!r} is not an integer in 1..101') from None
    if domain_id not in DOMAIN_ID_RANGE:
        raise pytest.UsageError(f'JAW_TEST_ROS_DOMAIN_ID={domain_id} is outside 1..101')
    return domain_id


def pytest_configure(config):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(_per_run_domain_id())
    try:
        import jaw_interfaces.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError as error:
        raise pytest.UsageError(
            f'the ROS 2 workspace is not on the path ({error}); run `make test`, or '
            '`make bootstrap && source ros2_ws/env.sh` before calling pytest') from None


def pytest_report_header(config):
    return (f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} "
            f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}")


@pytest.fixture(scope='session', autouse=True)
def ros_test_environment():
    """Check, for every test, that the loopback/domain settings are still in force."""
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
    assert int(os.environ['ROS_DOMAIN_ID']) in DOMAIN_ID_RANGE
    yield
