"""Each test run holds a ROS domain nobody else on the machine holds (tests/ros_domain.py)."""

import os
import pathlib
import socket
import subprocess
import sys

import pytest

import ros_domain

HERE = pathlib.Path(__file__).resolve().parent


def _take_in_another_process(*args):
    """Run ros_domain.take(*args) in a fresh Python; return (returncode, its output line)."""
    code = ('import sys, ros_domain\n'
            'try:\n'
            f'    d, held = ros_domain.take(*{args!r})\n'
            '    print(d)\n'
            'except ros_domain.DomainError as e:\n'
            '    print(e); sys.exit(3)\n')
    res = subprocess.run([sys.executable, '-c', code], cwd=HERE, capture_output=True,
                         text=True, timeout=60)
    return res.returncode, res.stdout.strip()


def test_this_run_holds_its_domain_and_another_run_gets_another():
    ours = int(os.environ['ROS_DOMAIN_ID'])
    # a second run starting its search at our domain passes over it
    rc, out = _take_in_another_process(None, ours)
    assert rc == 0 and int(out) != ours
    # and naming our domain by hand is refused with the reason
    rc, out = _take_in_another_process(str(ours))
    assert rc == 3 and f'JAW_TEST_ROS_DOMAIN_ID={ours} is held by another test run' in out


def test_a_lock_ends_with_its_process():
    rc, out = _take_in_another_process(None, 7)
    assert rc == 0
    # that process has ended, so its domain is free again
    domain_id, held = ros_domain.take(None, start=int(out))
    held.close()
    assert domain_id == int(out)


def test_a_domain_whose_dds_port_is_bound_is_passed_over():
    ours = int(os.environ['ROS_DOMAIN_ID'])
    start = ours % 100 + 1                    # the next domain after ours
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(('127.0.0.1', ros_domain.participant_port(start)))
    except OSError:
        pytest.fail(f'port {ros_domain.participant_port(start)} already in use')
    try:
        assert ros_domain.port_in_use(ros_domain.participant_port(start))
        domain_id, held = ros_domain.take(None, start=start)
        held.close()
        assert domain_id not in (start, ours)
    finally:
        s.close()


@pytest.mark.parametrize('given, message', [('x', "is not an integer in 1..101"),
                                            ('0', 'is outside 1..101'),
                                            ('102', 'is outside 1..101')])
def test_a_bad_domain_given_by_hand_is_named(given, message):
    with pytest.raises(ros_domain.DomainError, match=message):
        ros_domain.take(given)
