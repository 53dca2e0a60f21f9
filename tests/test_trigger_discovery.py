"""
How ``trigger`` finds the rigs: its DDS set-up (nodes/discovery.py) and its look (find_rig).

- Under LOCALHOST with Fast DDS and no profile of the user's, the process takes the project's
  loopback-UDP profile; any other setting of the user's is left as it is.
- A participant under the profile maps no Fast DDS shared-memory port, where one under rmw's
  LOCALHOST default does (so the test fails if the profile stops taking effect), and the two
  discover each other.
- On a simulated clock: a rig discovered one announcement period after the first is not
  missed; a single rig is taken after the minimum look; a named rig at once.
"""

import os
import subprocess
import sys
import textwrap

import pytest

from jaw_sim_pkg.nodes import discovery

LOCALHOST = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_localhost_with_fast_dds_takes_the_loopback_udp_profile():
    env = dict(LOCALHOST)
    assert discovery.use_loopback_udp(env)
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == str(discovery.PROFILE)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert discovery.PROFILE.is_file()
    text = discovery.PROFILE.read_text()
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in text
    assert '<type>UDPv4</type>' in text and 'SHM' not in text
    assert text.count('<address>127.0.0.1</address>') == 3   # discovery, peers, user data


@pytest.mark.parametrize('user', [
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
    {},                                                        # unset: rcl's default, not ours
    {**LOCALHOST, 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
    {**LOCALHOST, 'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/my_profile.xml'},
    {**LOCALHOST, 'ROS_STATIC_PEERS': '10.0.0.2'},
])
def test_every_other_setting_of_the_user_is_left_alone(user):
    env = dict(user)
    assert not discovery.use_loopback_udp(env)
    assert env == user


_PARTICIPANT = textwrap.dedent("""
    import sys, time, rclpy
    from jaw_sim_pkg.nodes.discovery import use_loopback_udp
    name, profile, other = sys.argv[1], sys.argv[2] == '1', sys.argv[3]
    if profile:
        assert use_loopback_udp()
    rclpy.init()
    node = rclpy.create_node(name)
    seen, end = False, time.monotonic() + 60
    while time.monotonic() < end and not seen:
        rclpy.spin_once(node, timeout_sec=0.1)
        seen = other in [n for n, _ in node.get_node_names_and_namespaces()]
    end = time.monotonic() + 3          # stay a while, for the other one to see this one
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    shm = sorted({ln.split()[-1] for ln in open('/proc/self/maps') if 'fastdds_port' in ln})
    print(int(seen), len(shm))
""")


def test_a_profiled_participant_has_no_shared_memory_and_meets_a_default_one():
    env = {**os.environ, **LOCALHOST}
    env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    procs = [subprocess.Popen([sys.executable, '-c', _PARTICIPANT, name, profile, other],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
             for name, profile, other in (('profiled', '1', 'default'),
                                          ('default', '0', 'profiled'))]
    out = [p.communicate(timeout=120) for p in procs]
    for p, (stdout, stderr) in zip(procs, out):
        assert p.returncode == 0, stderr
    (seen_p, shm_p), (seen_d, shm_d) = [tuple(map(int, o.split())) for o, _ in out]
    assert shm_p == 0, 'the profiled participant maps a shared-memory port'
    assert shm_d > 0, 'rmw LOCALHOST default has no shared memory: the test shows nothing'
    assert seen_p and seen_d, 'the two participants did not discover each other'


# --- trigger's look for rigs (nodes/trigger.find_rig) on a simulated clock ----------------
class _Graph:
    """A node whose graph shows each rig from its discovery time on (simulated seconds)."""

    def __init__(self, clock, appear):
        self.clock, self.appear = clock, appear

    def get_service_names_and_types(self):
        return [(ns.rstrip('/') + '/device/release_solenoid',
                 ['jaw_interfaces/srv/ReleaseSolenoid'])
                for ns, t in self.appear.items() if self.clock[0] >= t]

    def get_node_names_and_namespaces(self):
        return [('unloading_device', ns) for ns, t in self.appear.items()
                if self.clock[0] >= t]


def _look(monkeypatch, appear, wanted=None, timeout_s=10.0):
    from jaw_sim_pkg.nodes import trigger
    clock = [0.0]

    def spin_once(node, timeout_sec):
        clock[0] += timeout_sec
    monkeypatch.setattr(trigger.time, 'monotonic', lambda: clock[0])
    monkeypatch.setattr(trigger.rclpy, 'spin_once', spin_once)
    return trigger.find_rig(_Graph(clock, appear), wanted, timeout_s), clock[0]


def test_a_rig_discovered_one_announcement_period_after_the_first_is_not_missed(monkeypatch):
    # measured: the second of two rigs came up to 3.1 s after the first; looking 2.5 s after
    # the first one (the old rule) commanded it alone
    (ns, why, code), _ = _look(monkeypatch, {'/': 0.2, '/rig2': 3.4})
    assert (ns, code) == (None, 2) and '2 rigs answer' in why


def test_one_rig_is_taken_after_the_minimum_look_and_a_named_one_at_once(monkeypatch):
    from jaw_sim_pkg.nodes import trigger
    (ns, why, code), t = _look(monkeypatch, {'/': 0.2})
    assert (ns, why, code) == ('/', None, 0)
    assert trigger.MIN_LOOK_S <= t < trigger.MIN_LOOK_S + 0.2
    assert trigger.MIN_LOOK_S > discovery.ANNOUNCE_S
    (ns, why, code), t = _look(monkeypatch, {'/': 0.2, '/rig2': 0.5}, wanted='/rig2')
    assert (ns, code) == ('/rig2', 0) and t < 0.6
    (ns, why, code), t = _look(monkeypatch, {'/': 0.2}, wanted='/rig2', timeout_s=2.0)
    assert code == 3 and 'rigs answering: /' in why and t >= 2.0
