"""auv_sim.graph.ros_env: the scheduling policies a node's process can take (real threads);
the shared-memory segments of dead DDS processes removed (real participants)."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap

import pytest

from auv_sim.graph.ros_env import (SCHEDULING_POLICIES, SHM_DIR, remove_dead_shm_segments,
                                   set_process_scheduling)

pytestmark = pytest.mark.skipif(not hasattr(os, 'SCHED_BATCH'), reason='Linux policies')


@pytest.mark.parametrize('kind,policy', [('batch', 'SCHED_BATCH'), ('idle', 'SCHED_IDLE'),
                                         ('normal', 'SCHED_OTHER')])
def test_every_thread_and_later_ones_take_the_policy(kind, policy):
    # in a child: the policy of this process cannot be undone without privileges
    code = textwrap.dedent(f'''
        import os, threading
        from auv_sim.graph.ros_env import set_process_scheduling
        gate = threading.Event()
        early = threading.Thread(target=gate.wait)
        early.start()
        assert set_process_scheduling({kind!r}) == []
        late = threading.Thread(target=gate.wait)
        late.start()
        tasks = os.listdir('/proc/self/task')
        policies = {{os.sched_getscheduler(int(t)) for t in tasks}}
        gate.set()      # counted before: the threads may end as soon as the gate opens
        print(sorted(policies) == [os.{policy}], len(tasks))
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[0] == 'True'
    assert int(out[1]) >= 3      # main, early and late threads were all checked


def test_unknown_policy_is_refused():
    with pytest.raises(ValueError, match="'fifo'"):
        set_process_scheduling('fifo')
    assert SCHEDULING_POLICIES == ('normal', 'batch', 'idle')


_SEGMENT = re.compile(r'fastrtps_[0-9a-z]{16}')


def _segments() -> set[str]:
    return {name for name in os.listdir(SHM_DIR) if _SEGMENT.fullmatch(name)}


def _participant(rosprocs, name: str):
    proc = rosprocs.python(name, 'test/ros_publisher.py', '--count', '0', '--wait-subs', '0',
                           '--linger', '60')
    proc.wait_for_log('publishers matched', 30)
    return proc


@pytest.mark.skipif(not SHM_DIR.is_dir(), reason='no /dev/shm')
def test_dead_participants_segments_are_removed_live_ones_kept(rosprocs):
    """Real Fast DDS participants: one killed with SIGKILL leaves its segments in RAM (Fast
    DDS never frees them); they are removed, once old enough, and a live one's are kept."""
    before = _segments()
    live = _participant(rosprocs, 'live')
    live_segments = _segments() - before
    doomed = _participant(rosprocs, 'doomed')
    doomed_segments = _segments() - before - live_segments
    assert live_segments and doomed_segments
    doomed.send_signal(signal.SIGKILL)
    doomed.wait(10)
    assert doomed_segments <= _segments()                 # what Fast DDS leaves behind
    assert remove_dead_shm_segments(min_age=600.0) == (0, 0)   # too young to be touched
    assert doomed_segments <= _segments()
    removed, freed = remove_dead_shm_segments(min_age=0.0)
    assert removed >= len(doomed_segments) and freed >= 4 * 2**20 * len(doomed_segments)
    left = _segments()
    assert not doomed_segments & left
    assert live_segments <= left and live.alive()
    for name in live_segments:                            # and their lock files
        assert (SHM_DIR / f'{name}_el').exists()


# -- discovery: SIMPLE or a discovery server, sized for the run --------------------------

import xml.etree.ElementTree as ET                      # noqa: E402

from auv_sim.graph.ros_env import (DISCOVERY_SERVER_ABOVE,  # noqa: E402
                                   DISCOVERY_SERVER_PREFIX, PROFILE_PEERS_RANGE,
                                   discovery_for, discovery_server_port, fastdds_profile,
                                   peers_range, ros_environment)

_NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def _rtps(path):
    root = ET.parse(path).getroot()
    return root.find('f:profiles/f:participant/f:rtps', _NS), root


@pytest.mark.parametrize('participants,mode,expected', [
    (9, 'auto', 'simple'), (DISCOVERY_SERVER_ABOVE, 'auto', 'simple'),
    (DISCOVERY_SERVER_ABOVE + 1, 'auto', 'server'), (105, 'auto', 'server'),
    (105, 'simple', 'simple'), (3, 'server', 'server')])
def test_discovery_mode_for_the_run(participants, mode, expected):
    assert discovery_for(participants, mode) == expected


def test_unknown_discovery_mode_is_refused():
    with pytest.raises(ValueError, match="'multicast'"):
        discovery_for(10, 'multicast')


def test_the_server_port_is_no_participant_port_of_any_domain():
    # RTPS port mapping (PB 7400, DG 250, PG 2, d0 0, d1 10, d2 1, d3 11), ids 0..119
    used = set()
    for d in range(233):
        base = 7400 + 250 * d
        used |= {base, base + 1}
        used |= {base + 10 + 2 * i for i in range(120)} | {base + 11 + 2 * i
                                                           for i in range(120)}
    ports = [discovery_server_port(d) for d in range(233)]
    assert ports[0] == 7402 and ports[101] == 7400 + 25250 + 2
    assert len(set(ports)) == 233 and not used & set(ports) and max(ports) < 65536


def test_client_and_server_profiles(tmp_path):
    port = discovery_server_port(130)
    static, _ = _rtps(fastdds_profile())
    for role in ('client', 'server'):
        path = fastdds_profile(105, tmp_path, role=role, server_port=port)
        rtps, root = _rtps(path)
        builtin = rtps.find('f:builtin', _NS)
        config = builtin.find('f:discovery_config', _NS)
        assert config.find('f:discoveryProtocol', _NS).text == role.upper()
        # the same transports, no initial peers (a client tells the server alone)
        assert [t.text for t in rtps.findall('f:userTransports/f:transport_id', _NS)] == \
            [t.text for t in static.findall('f:userTransports/f:transport_id', _NS)]
        assert builtin.find('f:initialPeersList', _NS) is None
        assert builtin.find('f:mutation_tries', _NS).text == str(peers_range(105))
        assert root.find('f:profiles/f:data_writer', _NS) is not None   # QoS kept
        if role == 'server':
            assert rtps.find('f:prefix', _NS).text == DISCOVERY_SERVER_PREFIX
            locators = builtin.findall('f:metatrafficUnicastLocatorList/f:locator/f:udpv4',
                                       _NS)
        else:
            server = config.find('f:discoveryServersList/f:RemoteServer', _NS)
            assert server.get('prefix') == DISCOVERY_SERVER_PREFIX
            locators = server.findall('f:metatrafficUnicastLocatorList/f:locator/f:udpv4',
                                      _NS)
        assert [(u.find('f:address', _NS).text, u.find('f:port', _NS).text)
                for u in locators] == [('127.0.0.1', str(port))]


def test_a_large_simple_run_gets_as_many_port_tries_as_peers(tmp_path):
    assert fastdds_profile(PROFILE_PEERS_RANGE - 16) == fastdds_profile()   # the static one
    path = fastdds_profile(105, tmp_path)
    rtps, _ = _rtps(path)
    builtin = rtps.find('f:builtin', _NS)
    # Fast DDS's default 100 tries left the 101st participant of a host without a port
    assert builtin.find('f:mutation_tries', _NS).text == str(peers_range(105)) == '121'
    assert builtin.find('f:discovery_config/f:discoveryProtocol', _NS) is None


def test_the_environment_drops_the_users_discovery_servers(tmp_path):
    base = {'ROS_DISCOVERY_SERVER': '10.0.0.1:11811', 'ROS_SUPER_CLIENT': 'true'}
    env = ros_environment(130, base, participants=105, profile_dir=tmp_path, role='client')
    assert 'ROS_DISCOVERY_SERVER' not in env and 'ROS_SUPER_CLIENT' not in env
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(tmp_path /
                                                        'fastdds_localhost_client.xml')


def _writer_times(path):
    root = ET.parse(path).getroot()
    times = root.find('f:profiles/f:data_writer/f:times', _NS)

    def ns(tag):
        d = times.find(f'f:{tag}', _NS)
        return int(d.find('f:sec', _NS).text) * 10**9 + int(d.find('f:nanosec', _NS).text)
    return ns('heartbeatPeriod'), ns('nackSupressionDuration')


@pytest.mark.parametrize('participants,role,period_ms', [
    (8, 'simple', 100), (24, 'simple', 240), (44, 'client', 440), (105, 'client', 1050),
    (105, 'server', 1050), (105, 'simple', 1050)])
def test_the_heartbeat_period_grows_with_the_run(tmp_path, participants, role, period_ms):
    """100 ms for the static profile's runs (its comment), proportional to the
    participants above 10: at 50 followers the event threads' heartbeats and
    acknowledgements took 30 % of the machine (heartbeat_period_ns)."""
    from auv_sim.graph.ros_env import heartbeat_period_ns

    assert heartbeat_period_ns(participants) == period_ms * 1_000_000
    path = fastdds_profile(participants, tmp_path, role=role,
                           server_port=None if role == 'simple' else 7402)
    assert (path == fastdds_profile()) == (participants == 8)
    assert _writer_times(path) == (period_ms * 1_000_000, period_ms * 500_000)


# -- across hosts: a discovery server on a named address, clients on other hosts ---------

def _udp(locators):
    return [(u.find('f:address', _NS).text, getattr(u.find('f:port', _NS), 'text', None))
            for u in locators]


def _allowed(root):
    """The addresses the UDP transport may use."""
    return [a.text for a in root.find('.//f:interfaceWhiteList', _NS)]


def test_a_server_on_an_address_and_a_client_on_another_host(tmp_path):
    port = discovery_server_port(140)
    server_path = fastdds_profile(0, tmp_path, role='server', server_port=port,
                                  address='10.231.7.1')
    client_path = fastdds_profile(0, tmp_path, role='client', server_port=port,
                                  address='10.231.7.2', server_address='10.231.7.1')
    assert server_path != client_path                     # two hosts, one folder
    rtps, root = _rtps(server_path)
    builtin = rtps.find('f:builtin', _NS)
    assert builtin.find('f:discovery_config/f:discoveryProtocol', _NS).text == 'SERVER'
    assert rtps.find('f:prefix', _NS).text == DISCOVERY_SERVER_PREFIX
    # it listens for metatraffic on its address alone, and sends on it and loopback
    assert _udp(builtin.findall('f:metatrafficUnicastLocatorList/f:locator/f:udpv4',
                                _NS)) == [('10.231.7.1', str(port))]
    assert _allowed(root) == ['127.0.0.1', '10.231.7.1']

    rtps, root = _rtps(client_path)
    builtin = rtps.find('f:builtin', _NS)
    config = builtin.find('f:discovery_config', _NS)
    assert config.find('f:discoveryProtocol', _NS).text == 'CLIENT'
    server = config.find('f:discoveryServersList/f:RemoteServer', _NS)
    assert server.get('prefix') == DISCOVERY_SERVER_PREFIX
    assert _udp(server.findall('f:metatrafficUnicastLocatorList/f:locator/f:udpv4',
                               _NS)) == [('10.231.7.1', str(port))]
    # the server reaches it on its own host's address (a port of Fast DDS's choosing),
    # never at 127.0.0.1, which is the server's own loopback
    assert _udp(builtin.findall('f:metatrafficUnicastLocatorList/f:locator/f:udpv4',
                                _NS)) == [('10.231.7.2', None)]
    assert _allowed(root) == ['127.0.0.1', '10.231.7.2']
    assert builtin.find('f:initialPeersList', _NS) is None
    assert [t.text for t in rtps.findall('f:userTransports/f:transport_id', _NS)] == \
        ['auv_etc_shm', 'auv_etc_udp_loopback']


def test_without_an_address_every_profile_stays_on_loopback(tmp_path):
    for role in ('client', 'server'):
        rtps, root = _rtps(fastdds_profile(0, tmp_path, role=role, server_port=7402))
        assert _allowed(root) == ['127.0.0.1']
        assert {a for a, _ in _udp(rtps.iter(f'{{{_NS["f"]}}}udpv4'))} == {'127.0.0.1'}
    assert _allowed(ET.parse(fastdds_profile()).getroot()) == ['127.0.0.1']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fastdds_localhost_client.xml',
                                                         'fastdds_localhost_server.xml']


def test_the_environment_of_a_client_on_another_host(tmp_path):
    env = ros_environment(140, {}, profile_dir=tmp_path, role='client',
                          address='10.231.7.2', server_address='10.231.7.1')
    path = tmp_path / 'fastdds_client_10.231.7.2.xml'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == env['FASTDDS_DEFAULT_PROFILES_FILE'] == \
        str(path)
    server = _rtps(path)[0].find('f:builtin/f:discovery_config/f:discoveryServersList/'
                                 'f:RemoteServer/f:metatrafficUnicastLocatorList/'
                                 'f:locator/f:udpv4', _NS)
    assert _udp([server]) == [('10.231.7.1', str(discovery_server_port(140)))]


@pytest.mark.parametrize('kwargs,message', [
    (dict(role='simple', address='10.231.7.2'), "address '10.231.7.2': across hosts"),
    (dict(role='client', server_address='10.231.7.1'), "server_address '10.231.7.1' needs"),
    (dict(role='server', address='10.231.7.1', server_address='10.231.7.9'),
     "server_address '10.231.7.9': a server listens on its own address '10.231.7.1'"),
    (dict(role='client', address='10.231.7.300'), "address '10.231.7.300': not an IPv4"),
    (dict(role='server', address='0.0.0.0'), "address '0.0.0.0': not one host's"),
    (dict(role='client', address='10.231.7.2', server_address='239.255.0.1'),
     "server_address '239.255.0.1': not one host's"),
])
def test_bad_addresses_are_refused_by_name(tmp_path, kwargs, message):
    with pytest.raises(ValueError) as err:
        fastdds_profile(0, tmp_path, server_port=7402, **kwargs)
    assert str(err.value).startswith(message)
    assert list(tmp_path.iterdir()) == []
