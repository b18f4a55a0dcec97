"""Nothing a command of this package starts takes connections or datagrams from beyond
loopback unless the user names an address: the sockets of every process of ``auv-etc
sweep --dask local``, ``auv-etc run`` (simple discovery and with a discovery server) and
``auv-etc replay``, read from /proc while the command runs (test/sockets.py), are bound to
127.0.0.1 or ::1.

"Receiving" is a TCP listener or any bound UDP socket. Fast DDS, with the project's
localhost-only profile (config/fastdds_localhost.xml), opens only UDP sockets bound to
127.0.0.1 (the participant's two well-known unicast ports, a reader's port from 7000 up,
a sending socket on an ephemeral port), none on 0.0.0.0 and no multicast one; so the ROS
commands are held to the same bound as the sweep.
"""
from __future__ import annotations

import ipaddress
import os
import re
import socket
import sys
import textwrap
from pathlib import Path

import pytest

import graphrun
import sockets
from rosproc import wait_for
from auv_sim.graph.ros_env import discovery_server_port, lease_domain

pytestmark = pytest.mark.skipif(not Path('/proc/self/net/tcp').exists(),
                                reason='reads the socket tables of /proc (Linux)')

AUV_ETC = str(Path(sys.executable).with_name('auv-etc'))


def assert_loopback_only(watched: sockets.Watched, what: str) -> list[sockets.Socket]:
    """Every receiving socket seen is on loopback; returns them (the caller checks that
    there were some, so that the check did look at something)."""
    assert watched.returncode == 0, f'{what} exited {watched.returncode}:\n{watched.stderr[-3000:]}'
    receiving = watched.receiving()
    beyond = [s for s in receiving if not s.loopback]
    assert not beyond, (f'{what}: receiving beyond loopback:\n{watched.report(beyond)}\n'
                        f'every receiving socket:\n{watched.report(receiving)}')
    return receiving


def holders(watched: sockets.Watched, socks) -> set[int]:
    return {pid for s in socks for pid in watched.sockets[s]}


def held_by(watched: sockets.Watched, socks, text: str) -> list[sockets.Socket]:
    """The sockets held by a process whose command line contains ``text``."""
    return [s for s in socks if any(text in watched.processes.get(p, '')
                                    for p in watched.sockets[s])]


# ----------------------------------------------------------------------------- the helper

def test_decode_address_reads_the_kernels_hex_back():
    """/proc prints each 32-bit word of an address as a host-order number."""
    for address in ('127.0.0.1', '10.1.2.3', '192.168.200.7'):
        word = int.from_bytes(socket.inet_pton(socket.AF_INET, address), sys.byteorder)
        assert sockets.decode_address(f'{word:08X}') == address
    for address in ('::1', '2001:db8::1:2', '::ffff:127.0.0.1', 'fe80::abcd:ef01:2345:6789'):
        raw = socket.inet_pton(socket.AF_INET6, address)
        words = ''.join(f'{int.from_bytes(raw[i:i + 4], sys.byteorder):08X}'
                        for i in range(0, 16, 4))
        assert sockets.decode_address(words) == str(ipaddress.ip_address(address))


def _ipv6_loopback_works() -> bool:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
            s.bind(('::1', 0))
        return True
    except OSError:
        return False


def test_the_tests_own_sockets_are_listed_with_their_addresses():
    opened = []
    try:
        def bind(family, kind, host):
            s = socket.socket(family, kind)
            opened.append(s)
            if family == socket.AF_INET6:
                s.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            s.bind((host, 0))
            if kind == socket.SOCK_STREAM:
                s.listen()
            return s

        wanted = {('tcp', '127.0.0.1'): bind(socket.AF_INET, socket.SOCK_STREAM, '127.0.0.1'),
                  ('tcp', '0.0.0.0'): bind(socket.AF_INET, socket.SOCK_STREAM, '0.0.0.0'),
                  ('udp', '127.0.0.1'): bind(socket.AF_INET, socket.SOCK_DGRAM, '127.0.0.1'),
                  ('udp', '0.0.0.0'): bind(socket.AF_INET, socket.SOCK_DGRAM, '0.0.0.0')}
        if _ipv6_loopback_works():
            wanted[('tcp6', '::1')] = bind(socket.AF_INET6, socket.SOCK_STREAM, '::1')
            wanted[('udp6', '::')] = bind(socket.AF_INET6, socket.SOCK_DGRAM, '::')
        listener = wanted[('tcp', '127.0.0.1')]
        client = socket.create_connection(listener.getsockname())
        opened.append(client)

        found = sockets.sockets_of([os.getpid()])
        by_port = {(s.proto, s.port): s for s in found}
        for (proto, address), s in wanted.items():
            got = by_port[(proto, s.getsockname()[1])]
            assert got.address == address and got.receiving, got
            assert got.loopback == (address in ('127.0.0.1', '::1')), got
            assert got.wildcard == (address in ('0.0.0.0', '::')), got
            assert found[got] == {os.getpid()}
        outgoing = by_port[('tcp', client.getsockname()[1])]
        assert outgoing.state == 'ESTABLISHED' and not outgoing.receiving
        assert (outgoing.remote, outgoing.remote_port) == listener.getsockname()
    finally:
        for s in opened:
            s.close()


DAEMON = textwrap.dedent('''
    import os, socket, sys, time
    ready, up = os.pipe()
    if os.fork():                    # the command: exits once the daemon is up for a while
        os.wait()
        os.read(ready, 1)
        time.sleep(1.0)
        sys.exit(0)
    if os.fork():                    # the middle process exits: the daemon is orphaned
        os._exit(0)
    u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    u.bind(('0.0.0.0', 0))
    t = socket.socket()
    t.bind(('127.0.0.1', 0))
    t.listen()
    print('daemon', os.getpid(), u.getsockname()[1], t.getsockname()[1], flush=True)
    os.write(up, b'!')
    time.sleep(60)
''')


def test_a_commands_orphaned_daemon_is_watched_named_and_ended(tmp_path):
    """The daemon is no descendant of the command any more (its parent exited), but stays
    in the command's session: its sockets are found and attributed to it, and it is
    killed when the command ends."""
    w = sockets.watch([sys.executable, '-c', DAEMON], timeout=60, log_dir=tmp_path)
    assert w.returncode == 0, w.stderr
    _, pid, udp_port, tcp_port = w.stdout.split()
    pid, udp_port, tcp_port = int(pid), int(udp_port), int(tcp_port)
    socks = {(s.proto, s.port): s for s in w.sockets if pid in w.sockets[s]}
    assert socks[('udp', udp_port)].wildcard
    assert socks[('tcp', tcp_port)].loopback and socks[('tcp', tcp_port)].receiving
    assert re.match(rf'pid {pid} \(parent \d+\): {re.escape(sys.executable)} -c',
                    w.processes[pid])
    assert f'udp 0.0.0.0:{udp_port} CLOSE  held by pid {pid} (parent ' in w.report(
        [socks[('udp', udp_port)]])
    assert w.left_behind == [pid]
    wait_for(lambda: sockets._stat(pid) is None, 10, what=f'daemon {pid} to end')


# ----------------------------------------------------------------------------- commands

def test_sweep_on_a_local_dask_cluster_listens_on_loopback_and_prints_its_dashboard(tmp_path):
    argv = [AUV_ETC, 'sweep', 'formation_etc', '--set', 'duration=10',
            '--grid', 'communication_trigger.A.0=0.005,0.02', '--out', str(tmp_path / 'study'),
            '--dask', 'local', '--workers', '2', '--engine', 'scalar', '--quiet']
    w = sockets.watch(argv, env=graphrun.env(), cwd=str(tmp_path), timeout=300,
                      log_dir=tmp_path / 'logs')
    receiving = assert_loopback_only(w, 'auv-etc sweep --dask local')
    listeners = [s for s in receiving if s.proto.startswith('tcp')]
    # the scheduler and dashboard in the sweep's process, a listener in each worker process
    assert len(holders(w, listeners)) >= 3, w.report(listeners)
    links = re.findall(r'Dask dashboard: (\S+)', w.stderr)
    assert len(links) == 1, w.stderr
    url = re.fullmatch(r'http://127\.0\.0\.1:(\d+)/status', links[0])
    assert url, links
    dashboard = [s for s in listeners if s.port == int(url.group(1))]
    assert [s.address for s in dashboard] == ['127.0.0.1'], w.report(listeners)
    assert w.sockets[dashboard[0]] == {w.pid}, w.report(dashboard)     # the scheduler's


@pytest.fixture(scope='module')
def domain():
    with lease_domain() as lease:
        yield lease.domain_id


@pytest.fixture(scope='module')
def run(tmp_path_factory, domain):
    """``auv-etc run track_etc`` watched: its folder and what the watch saw."""
    out = tmp_path_factory.mktemp('sockets') / 'run'
    w = sockets.watch([AUV_ETC, 'run', 'track_etc', '--set', 'duration=5', '--out', str(out),
                       '--domain-id', str(domain), '--quiet'], env=graphrun.env(),
                      timeout=300, log_dir=out.parent / 'logs-run')
    return out, w


def _ros_sockets(w: sockets.Watched, what: str, nodes=()) -> list[sockets.Socket]:
    receiving = assert_loopback_only(w, what)
    # Fast DDS opens UDP only, bound to the profile's 127.0.0.1; a wildcard or multicast
    # socket would mean the profile was not applied
    assert receiving and all(s.proto == 'udp' and s.address == '127.0.0.1'
                             for s in receiving), w.report(receiving)
    for node in nodes:
        assert held_by(w, receiving, node), f'no socket of {node}:\n{w.report(receiving)}'
    return receiving


def test_run_opens_udp_on_loopback_only(run):
    _out, w = run
    _ros_sockets(w, 'auv-etc run track_etc', nodes=('bin/plant', 'bin/controller',
                                                     'bin/recorder'))


def test_replay_opens_udp_on_loopback_only(run, domain, tmp_path):
    out, w = run
    assert w.returncode == 0, w.stderr[-3000:]
    replayed = sockets.watch([AUV_ETC, 'replay', str(out), '--domain-id', str(domain),
                              '--no-progress'], env=graphrun.env(), timeout=120,
                             log_dir=tmp_path)
    _ros_sockets(replayed, 'auv-etc replay', nodes=('replay',))


def test_discovery_server_run_opens_udp_on_loopback_only(domain, tmp_path):
    w = sockets.watch([AUV_ETC, 'run', 'track_etc', '--set', 'duration=5',
                       '--out', str(tmp_path / 'run'), '--domain-id', str(domain),
                       '--discovery', 'server', '--quiet'], env=graphrun.env(), timeout=300,
                      log_dir=tmp_path / 'logs')
    receiving = _ros_sockets(w, 'auv-etc run --discovery server',
                             nodes=('bin/discovery_server', 'bin/plant'))
    server = held_by(w, receiving, 'bin/discovery_server')
    assert discovery_server_port(domain) in {s.port for s in server}, w.report(server)


def test_free_run_opens_udp_on_loopback_only(domain, tmp_path):
    """``auv-etc run --free``: the free-running plant and nodes, the recorder on its
    events executor: UDP on 127.0.0.1 alone, as in lockstep."""
    w = sockets.watch([AUV_ETC, 'run', 'track_etc', '--set', 'duration=5', '--free',
                       '--rate', '2', '--out', str(tmp_path / 'run'), '--domain-id',
                       str(domain), '--quiet'], env=graphrun.env(), timeout=300,
                      log_dir=tmp_path / 'logs')
    assert w.returncode == 0, w.stderr[-3000:]
    _ros_sockets(w, 'auv-etc run --free', nodes=('bin/plant', 'bin/controller',
                                                  'bin/recorder'))
