"""
A ROS domain for one test run that nobody else on the machine holds.

Two guards, both needed:

- a lock: ``flock`` on ``/tmp/jaw_ros_domain_<N>.lock``, held by the pytest process for the
  whole run (the kernel drops it when the process ends, even on a crash), so two test runs
  never take the same domain;
- a probe: a domain whose first DDS participant port (Fast DDS: 7410 + 250 N on loopback) is
  bound is in use by something that takes no lock (a rig, a demo, a run with a domain given by
  hand), so it is passed over.

``JAW_TEST_ROS_DOMAIN_ID`` names the domain instead; it is still locked, and a domain another
run holds is refused.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket

DOMAIN_ID_RANGE = range(1, 102)   # Fast DDS port mapping allows 0..101 on Linux; 0 is default
LOCK_DIR = '/tmp'


class DomainError(RuntimeError):
    """No ROS domain could be taken for this run."""


def lock_path(domain_id: int) -> str:
    """Return the lock file of ``domain_id``."""
    return os.path.join(LOCK_DIR, f'jaw_ros_domain_{domain_id}.lock')


def participant_port(domain_id: int) -> int:
    """Return the unicast metatraffic port of a domain's first participant (Fast DDS)."""
    return 7410 + 250 * domain_id


def port_in_use(port: int) -> bool:
    """Return True when a UDP socket on this machine is bound to ``port`` (loopback only)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(('127.0.0.1', port))
    except OSError as error:
        return error.errno == errno.EADDRINUSE
    finally:
        s.close()
    return False


def try_lock(domain_id: int):
    """Return an open file holding the domain's lock, or None when another process holds it."""
    # read-only with mode 0666: a lock file another user created can still be locked
    fd = os.open(lock_path(domain_id), os.O_RDONLY | os.O_CREAT, 0o666)
    try:
        os.fchmod(fd, 0o666)      # past the umask; fails harmlessly on another user's file
    except OSError:
        pass
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return os.fdopen(fd, 'rb')


def take(given: str | None = None, start: int | None = None):
    """
    Take a domain: return (domain_id, lock file); keep the file open for as long as the run.

    ``given`` is JAW_TEST_ROS_DOMAIN_ID's text (None: choose one); ``start`` is the domain
    the search starts at (default: one from the process id, so concurrent runs rarely probe
    the same domains first).
    """
    if given is not None:
        try:
            domain_id = int(given)
        except ValueError:
            raise DomainError(f'JAW_TEST_ROS_DOMAIN_ID={given!r} is not an integer in '
                              f'{DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1}') from None
        if domain_id not in DOMAIN_ID_RANGE:
            raise DomainError(f'JAW_TEST_ROS_DOMAIN_ID={domain_id} is outside '
                              f'{DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1}')
        held = try_lock(domain_id)
        if held is None:
            raise DomainError(f'JAW_TEST_ROS_DOMAIN_ID={domain_id} is held by another test run '
                              f'({lock_path(domain_id)}); give another domain or none')
        return domain_id, held
    ids = list(DOMAIN_ID_RANGE)
    k = (os.getpid() if start is None else start - ids[0]) % len(ids)
    for domain_id in ids[k:] + ids[:k]:
        held = try_lock(domain_id)
        if held is None:
            continue
        if port_in_use(participant_port(domain_id)):
            held.close()
            continue
        return domain_id, held
    raise DomainError(f'every ROS domain {DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1} is '
                      'held by another test run or in use; wait for one to end')
