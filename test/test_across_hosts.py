"""A ROS 2 graph split over two hosts: two network namespaces joined by a veth pair
(test/netns.py), a discovery server on host A's address, a talker on A and a listener on
B, clients of it through the across-hosts profiles of auv_sim.graph.ros_env.

Real processes: the project's ``discovery_server`` node, and two plain rclpy nodes
written here (std_msgs/String, default QoS), never the project's node classes. What is
checked: every message arrives, in order; the data crossed the veth (B's end received
it); and every UDP socket in each namespace is bound to that host's veth address or to
loopback, never to every interface.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import netns
from auv_sim.graph.ros_env import discovery_server_port, lease_domain, ros_environment

REPO = Path(__file__).resolve().parents[1]
#: Messages the talker sends, and the padding of each (bytes): 200 kB in all, several
#: times what discovery sends over the pair (about 40 kB), so that B's received bytes
#: tell whether the data itself crossed it (larger than the 1500-byte MTU, each message
#: also goes as IP fragments).
MESSAGES = 50
PADDING = 4000

pytestmark = pytest.mark.skipif(netns.available() is not None,
                                reason=str(netns.available()))

TALKER = textwrap.dedent('''
    import sys, time
    import rclpy
    from std_msgs.msg import String
    count, SIZE = int(sys.argv[1]), int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('talker')
    pub = node.create_publisher(String, 'chatter', 10)
    # default QoS is volatile: a message before the match would be lost to the listener
    while pub.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    print('matched', flush=True)
    for i in range(count):
        pub.publish(String(data=f'hello {i} ' + 'x' * SIZE))
        rclpy.spin_once(node, timeout_sec=0.02)
    print('sent', count, flush=True)
    try:
        while rclpy.ok():          # keep the writer for repairs until stopped
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
''')

LISTENER = textwrap.dedent('''
    import sys
    import rclpy
    from std_msgs.msg import String
    count = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('listener')
    got = []
    def take(msg):
        got.append(msg.data)
        print('got', msg.data.split()[1], len(msg.data), flush=True)
    node.create_subscription(String, 'chatter', take, 10)
    print('listening', flush=True)
    try:
        while len(got) < count:
            rclpy.spin_once(node, timeout_sec=0.1)
        # stay until stopped: sockets are read while both ends live
        print('all received', flush=True)
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
''')


def _log(proc) -> str:
    try:
        return proc.log_path.read_text(errors='replace')
    except OSError:
        return ''


def _wait_log(proc, text: str, timeout: float, others=()) -> None:
    deadline = time.monotonic() + timeout
    while text not in _log(proc):
        if proc.poll() is not None or time.monotonic() > deadline:
            logs = '\n'.join(f'--- {p.args[3:6]} ---\n{_log(p)[-2000:]}'
                             for p in (proc, *others))
            raise AssertionError(f'no {text!r} (exit {proc.poll()}):\n{logs}')
        time.sleep(0.05)


def _env(domain: int, profile_dir: Path, role: str, address: str, server: str) -> dict:
    env = ros_environment(domain, profile_dir=profile_dir / role / address, role=role,
                          address=address, server_address=server)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    return env


def test_a_graph_split_over_two_hosts_loses_nothing(tmp_path):
    before = netns.namespaces()
    with lease_domain() as lease, netns.two_hosts(tmp_path / 'logs') as (a, b):
        domain = lease.domain_id
        port = discovery_server_port(domain)
        server = a.start('discovery_server', [
            sys.executable, '-m', 'auv_sim.graph.discovery_server_node',
            '--ros-args', '-p', 'linger:=0.0'],
            env=_env(domain, tmp_path, 'server', a.address, a.address), cwd=REPO)
        _wait_log(server, 'discovery server up', 60)
        listener = b.start('listener', [sys.executable, '-c', LISTENER, str(MESSAGES)],
                           env=_env(domain, tmp_path, 'client', b.address, a.address))
        talker = a.start('talker', [sys.executable, '-c', TALKER, str(MESSAGES), str(PADDING)],
                         env=_env(domain, tmp_path, 'client', a.address, a.address))
        rx_before = b.rx_bytes()
        procs = (server, talker, listener)
        _wait_log(listener, 'all received', 90, procs)
        _wait_log(talker, f'sent {MESSAGES}', 10, procs)
        received = [line.split()[1:] for line in _log(listener).splitlines()
                    if line.startswith('got ')]
        assert received == [[str(i), str(len(f'hello {i} ') + PADDING)]
                            for i in range(MESSAGES)]
        # B's end took at least the messages' payload: the data went over the pair, not
        # through shared memory (the namespaces share /dev/shm; Fast DDS takes them for
        # two hosts, as their interfaces differ)
        assert b.rx_bytes() - rx_before > MESSAGES * PADDING

        # every process is still alive, so every socket it opened is still open
        assert all(p.poll() is None for p in procs), [_log(p)[-500:] for p in procs]
        for host in (a, b):
            sockets = host.sockets('udp')
            stray = [s for s in sockets if s[0] not in (host.address, '127.0.0.1')]
            assert not stray, f'{host.netns}: bound beyond {host.address} and loopback: {stray}'
            # each host sends and receives on its veth address
            assert sum(s[0] == host.address for s in sockets) >= 2, (host.netns, sockets)
            for proto in ('udp6', 'tcp', 'tcp6'):
                assert host.sockets(proto) == [], (host.netns, proto)
        assert (a.address, port) in a.sockets()               # the server where clients look
        assert not [s for s in b.sockets() if s[1] == port]
    assert netns.namespaces() == before


def test_the_namespaces_go_on_an_exception():
    before = netns.namespaces()
    with pytest.raises(ZeroDivisionError):
        with netns.two_hosts() as (a, b):
            sleeper = a.start('sleeper', ['sleep', '600'])
            assert {a.netns, b.netns} <= netns.namespaces()
            assert b.address in b.run('ip', '-br', 'addr')
            assert a.run('ip', 'route').strip().startswith(a.address.rsplit('.', 1)[0])
            assert 'default' not in a.run('ip', 'route') + b.run('ip', 'route')
            1 / 0
    assert netns.namespaces() == before
    assert sleeper.poll() is not None                        # killed with its namespace
    links = subprocess.run(['ip', '-br', 'link'], capture_output=True, text=True).stdout
    assert a.interface not in links and b.interface not in links


_INTERRUPTED = textwrap.dedent('''
    import sys, time
    sys.path.insert(0, 'test')
    import netns
    with netns.two_hosts() as (a, b):
        sleeper = a.start('sleeper', ['sleep', '600'])
        print(a.netns, b.netns, sleeper.pid, flush=True)
        time.sleep(600)
''')


def _gone(pid: int, timeout: float = 5.0) -> bool:
    """The process has ended (a zombie left for its new parent to reap counts as ended:
    an orphan's reaper may be slow, or absent in a container)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            stat = Path(f'/proc/{pid}/stat').read_text()
        except OSError:
            return True
        if stat[stat.rfind(')') + 2] in 'ZX':
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def test_the_namespaces_go_on_ctrl_c():
    """SIGINT (KeyboardInterrupt in the with-block): processes and namespaces gone."""
    import signal

    before = netns.namespaces()
    child = subprocess.Popen([sys.executable, '-c', _INTERRUPTED], cwd=REPO, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        names = child.stdout.readline().split()
        assert len(names) == 3, child.stderr.read()
        assert set(names[:2]) <= netns.namespaces()
        child.send_signal(signal.SIGINT)
        assert child.wait(30) != 0
        assert 'KeyboardInterrupt' in child.stderr.read()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert netns.namespaces() == before
    assert _gone(int(names[2]))                              # the sleeper was killed


def test_the_namespaces_of_a_killed_test_are_removed_by_the_next():
    before = netns.namespaces()
    child = subprocess.Popen([sys.executable, '-c', _INTERRUPTED], cwd=REPO, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    names = child.stdout.readline().split()
    child.kill()                                             # no finally runs
    child.wait()
    try:
        assert set(names[:2]) <= netns.namespaces()
        assert not _gone(int(names[2]), timeout=0)           # its sleeper lives on in A
    finally:
        gone = netns.remove_stale()
    assert set(names[:2]) <= set(gone)
    assert netns.namespaces() == before
    assert _gone(int(names[2]))
