"""DDS isolation: every socket of a node binds loopback; leased domains do not hear each other.

Processes are started with the project environment only (rosproc -> ros_environment).
"""
from __future__ import annotations

import json
import os
import signal
import socket
from pathlib import Path

import ros_publisher as rp
from auv_sim.bags.bag import open_bag
from rosproc import ProcessGroup

TOPICS = list(rp.TOPICS)


def _hex_addr(hexaddr: str, family: int) -> str:
    """/proc/net/udp{,6} local address (hex, host byte order words) -> text."""
    raw = bytes.fromhex(hexaddr)
    if family == socket.AF_INET:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def process_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of every UDP/TCP socket the process holds open.

    Socket inodes come from /proc/<pid>/fd (``socket:[inode]``); addresses from the
    namespace tables /proc/<pid>/net/{udp,udp6,tcp,tcp6}, matched by inode.
    """
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    found = []
    for proto, family in (('udp', socket.AF_INET), ('udp6', socket.AF_INET6),
                          ('tcp', socket.AF_INET), ('tcp6', socket.AF_INET6)):
        try:
            lines = Path(f'/proc/{pid}/net/{proto}').read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9 and fields[9] in inodes:
                addr, port = fields[1].split(':')
                found.append((proto, _hex_addr(addr, family), int(port, 16)))
    return found


def test_proc_address_parser():
    assert _hex_addr('0100007F', socket.AF_INET) == '127.0.0.1'
    assert _hex_addr('00000000', socket.AF_INET) == '0.0.0.0'
    assert _hex_addr('0000000000000000FFFF00000100007F', socket.AF_INET6) == '::ffff:127.0.0.1'
    assert _hex_addr('00000000000000000000000001000000', socket.AF_INET6) == '::1'


def _pair(group: ProcessGroup, out: Path, count: int):
    rec = group.python('recorder', 'auv_sim.graph.recorder_node', '--ros-args',
                       '-p', f'topics:={json.dumps(TOPICS)}',
                       '-p', f'types:={json.dumps([rp.TOPICS[t] for t in TOPICS])}',
                       '-p', f'output:={out}')
    pub = group.python('publisher', 'test/ros_publisher.py', '--count', str(count),
                       '--rate', '1000')
    return rec, pub


def test_every_socket_binds_loopback(rosprocs, tmp_path):
    rec, pub = _pair(rosprocs, tmp_path / 'bag', 200)
    rec.wait_for_log('recorder ready', 30)
    pub.wait_for_log('published 200 steps', 60)
    for proc in (rec, pub):
        sockets = process_sockets(proc.pid)
        udp4 = [s for s in sockets if s[0] == 'udp']
        assert udp4, f'{proc.name}: no UDPv4 socket at all? {sockets}'
        bad = [s for s in sockets if s[1] not in ('127.0.0.1', '::1', '::ffff:127.0.0.1')]
        assert not bad, f'{proc.name} binds non-loopback addresses: {bad}'
        env = Path(f'/proc/{proc.pid}/environ').read_bytes().split(b'\0')
        assert f'ROS_DOMAIN_ID={rosprocs.domain_id}'.encode() in env
        assert any(e.startswith(b'FASTRTPS_DEFAULT_PROFILES_FILE=') and
                   e.endswith(b'fastdds_localhost.xml') for e in env)
    assert rosprocs.domain_id != 0
    assert rec.stop(signal.SIGINT, timeout=30) == 0


def test_two_leased_domains_do_not_hear_each_other(rosprocs, tmp_path):
    other = ProcessGroup(tmp_path / 'logs_b')
    try:
        assert other.domain_id != rosprocs.domain_id
        rec_a, pub_a = _pair(rosprocs, tmp_path / 'bag_a', 300)
        rec_b, pub_b = _pair(other, tmp_path / 'bag_b', 170)
        for rec, pub, n in ((rec_a, pub_a, 300), (rec_b, pub_b, 170)):
            rec.wait_for_log('recorder ready', 30)
            pub.wait_for_log(f'published {n} steps', 60)
        for rec in (rec_a, rec_b):
            assert rec.stop(signal.SIGINT, timeout=30) == 0, rec.tail()
        with open_bag(tmp_path / 'bag_a') as bag:
            assert bag.counts() == rp.expected_counts(300)
        with open_bag(tmp_path / 'bag_b') as bag:
            assert bag.counts() == rp.expected_counts(170)
    finally:
        other.cleanup()
