"""
How the project's processes find each other over DDS: how long a look lasts, trigger's UDP.

How long.  A participant that missed another's first reply learns of it with that one's next
announcement, every ``ANNOUNCE_S`` (Fast DDS's default; rmw keeps it).  Measured with two rigs
held in LOADING and a core busy: a trigger saw the second rig up to 3.1 s after the first (7
of 80 looks more than 2.5 s after it), at most 3.5 s after its start; a trigger that looked
2.5 s after the first rig armed the one it saw.  So every look that must not miss a rig (the
trigger's without ``--rig``, a starting rig's for an earlier one) lasts ``DISCOVERY_S``.

Loopback UDP, why.  Under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps gives each
participant Fast DDS's shared-memory transport besides UDP, set in code over any XML profile.
Once in CI a ``trigger --rig /rig2`` did not see /rig2 for 60 s while the other rig answered,
and so did 1 of 33 such calls here (20 s each, the set-up above); with this profile, 0 of 58.
That is suggestive rather than proof.  The suspected cause is the shared-memory ports, named
after the participant id: each ``trigger`` takes the id, hence the port, of the one that just
exited, and a rig that keeps writing into the old port is never heard.  Over UDP a rig's
announcements reach every new trigger.

Loopback UDP, what.  A client under LOCALHOST takes ``data/loopback_udp.xml`` instead: the
same unicast discovery through 127.0.0.1 for up to 32 participants and no multicast, over UDP
only.  The rigs keep rmw's default and reach such a client over UDP.  A user's own
``FASTDDS_DEFAULT_PROFILES_FILE``, another discovery range or another RMW is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path

ANNOUNCE_S = 3.0                  # s between a participant's announcements (Fast DDS default)
DISCOVERY_S = ANNOUNCE_S + 1.0    # s a look lasts that must not miss a participant
PROFILE = Path(__file__).with_name('data') / 'loopback_udp.xml'
FASTRTPS_RMWS = ('', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')   # '' = the default


def use_loopback_udp(environ=os.environ) -> bool:
    """
    Before ``rclpy.init``: make this process's participant loopback UDP only; tell if it did.

    Only under LOCALHOST with Fast DDS and no profile of the user's.  The range becomes
    SYSTEM_DEFAULT so that rmw_fastrtps applies the profile instead of its own transports;
    the profile keeps discovery on 127.0.0.1 as LOCALHOST does.
    """
    if environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() != 'LOCALHOST':
        return False
    if environ.get('RMW_IMPLEMENTATION', '').strip() not in FASTRTPS_RMWS:
        return False
    if any(environ.get(f'{dds}_DEFAULT_PROFILES_FILE') for dds in ('FASTDDS', 'FASTRTPS')):
        return False
    if environ.get('ROS_STATIC_PEERS', '').strip():   # peers beyond 127.0.0.1: rmw's way
        return False
    environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(PROFILE)
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    return True
