"""The IP sockets of a process tree, read from /proc (Linux), for tests that check what a
command listens on.

A process's sockets are the ``socket:[INODE]`` links in ``/proc/<pid>/fd``; the tables
``/proc/<pid>/net/{tcp,tcp6,udp,udp6}`` (of that process's network namespace) give each
inode's local and remote address and state. Addresses there are hex: an IPv4 address is
the 32-bit word as the kernel holds it (network byte order) printed as a host-order
number, so on a little-endian machine ``0100007F`` is 127.0.0.1; an IPv6 address is four
such words. Ports are plain big-endian hex.

:func:`watch` runs a command and polls its process tree (its descendants and every process
of its session, which catches a double-forked daemon) until it ends, collecting every
socket seen. Polling can miss a socket that lives less than the poll interval; the listeners
checked here live as long as their process.

No rclpy import here.
"""
from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

#: The socket tables read, by protocol name.
TABLES = ('tcp', 'tcp6', 'udp', 'udp6')
#: TCP states of include/net/tcp_states.h (UDP sockets show 07 unconnected, 01 connected).
TCP_STATES = {1: 'ESTABLISHED', 2: 'SYN_SENT', 3: 'SYN_RECV', 4: 'FIN_WAIT1', 5: 'FIN_WAIT2',
              6: 'TIME_WAIT', 7: 'CLOSE', 8: 'CLOSE_WAIT', 9: 'LAST_ACK', 10: 'LISTEN',
              11: 'CLOSING', 12: 'NEW_SYN_RECV'}


def decode_address(text: str) -> str:
    """``'0100007F'`` -> ``'127.0.0.1'`` (on a little-endian host), 32 hex digits -> IPv6."""
    words = [bytes.fromhex(text[i:i + 8]) for i in range(0, len(text), 8)]
    if sys.byteorder == 'little':
        words = [w[::-1] for w in words]
    raw = b''.join(words)
    return str(ipaddress.ip_address(raw))


@dataclass(frozen=True)
class Socket:
    """One IP socket as /proc shows it."""
    proto: str          # 'tcp', 'tcp6', 'udp' or 'udp6'
    address: str        # local address
    port: int           # local port
    remote: str
    remote_port: int
    state: str          # TCP_STATES name
    inode: int

    @property
    def receiving(self) -> bool:
        """A TCP listener, or any bound UDP socket (it takes datagrams on its port)."""
        return self.state == 'LISTEN' if self.proto.startswith('tcp') else True

    @property
    def loopback(self) -> bool:
        """Bound to a loopback address: 127.0.0.0/8, ::1 or ::ffff:127.x.x.x."""
        ip = ipaddress.ip_address(self.address)
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
            ip = ip.ipv4_mapped
        return ip.is_loopback

    @property
    def wildcard(self) -> bool:
        """Bound to every interface: 0.0.0.0 or ::."""
        return ipaddress.ip_address(self.address).is_unspecified

    @property
    def multicast(self) -> bool:
        return ipaddress.ip_address(self.address).is_multicast

    def __str__(self) -> str:
        host = f'[{self.address}]' if ':' in self.address else self.address
        text = f'{self.proto} {host}:{self.port} {self.state}'
        if self.remote_port:
            peer = f'[{self.remote}]' if ':' in self.remote else self.remote
            text += f' -> {peer}:{self.remote_port}'
        return text


def read_table(path: str | Path, proto: str) -> dict[int, Socket]:
    """inode -> :class:`Socket` of one /proc/net table (missing table: empty)."""
    try:
        lines = Path(path).read_text().splitlines()[1:]
    except OSError:
        return {}
    out = {}
    for line in lines:
        f = line.split()
        local, remote = f[1].split(':'), f[2].split(':')
        inode = int(f[9])
        if inode == 0:       # TIME_WAIT and other orphans belong to no process
            continue
        out[inode] = Socket(proto, decode_address(local[0]), int(local[1], 16),
                            decode_address(remote[0]), int(remote[1], 16),
                            TCP_STATES.get(int(f[3], 16), f[3]), inode)
    return out


def _stat(pid: int) -> tuple[int, int] | None:
    """(ppid, session) of a live process, None for a gone or zombie one."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rfind(')') + 2:].split()     # comm may hold spaces and ')'
    if fields[0] in 'ZX':
        return None
    return int(fields[1]), int(fields[3])


def describe(pid: int, width: int = 110) -> str:
    """``'pid 123 (parent 120): python -m auv_sim.graph.plant_node ...'`` (the command
    line, cut), so that a failure names the process and where it sits in the tree."""
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        cmd = ' '.join(a.decode(errors='replace') for a in argv if a) or '?'   # '': a zombie
    except OSError:
        cmd = '?'
    st = _stat(pid)
    parent = f' (parent {st[0]})' if st else ''
    return f'pid {pid}{parent}: {cmd[:width] + ("..." if len(cmd) > width else "")}'


def process_tree(root: int | None, *, session: int | None = None) -> list[int]:
    """``root`` and its live descendants, and with ``session`` every live process of that
    session (a command started with ``start_new_session=True`` leads the session of its
    own pid; a daemon that double-forked is no descendant any more, but stays in it).
    Once root is reaped its pid may be reused: pass None then, and the session alone
    (the kernel does not reuse a pid that is still some process's session id)."""
    stats = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None:
                stats[int(entry)] = st
    children: dict[int, list[int]] = {}
    for pid, (ppid, _sid) in stats.items():
        children.setdefault(ppid, []).append(pid)
    tree, todo = set(), [] if root is None else [root]
    while todo:
        pid = todo.pop()
        if pid in tree:
            continue
        tree.add(pid)
        todo.extend(children.get(pid, ()))
    if session is not None:
        tree |= {pid for pid, (_p, sid) in stats.items() if sid == session}
    return sorted(p for p in tree if p in stats)


def socket_inodes(pid: int) -> set[int]:
    out = set()
    try:
        names = os.listdir(f'/proc/{pid}/fd')
    except OSError:
        return out
    for name in names:
        try:
            link = os.readlink(f'/proc/{pid}/fd/{name}')
        except OSError:
            continue
        if link.startswith('socket:['):
            out.add(int(link[8:-1]))
    return out


def sockets_of(pids) -> dict[Socket, set[int]]:
    """Every IP socket held by ``pids`` -> the pids holding it (a socket inherited over
    fork is held by several)."""
    tables: dict[str, dict[int, Socket]] = {}     # network namespace -> inode -> socket
    out: dict[Socket, set[int]] = {}
    for pid in pids:
        inodes = socket_inodes(pid)
        if not inodes:
            continue
        try:
            netns = os.readlink(f'/proc/{pid}/ns/net')
        except OSError:
            continue
        if netns not in tables:
            tables[netns] = {}
            for proto in TABLES:
                tables[netns].update(read_table(f'/proc/{pid}/net/{proto}', proto))
        for inode in inodes:
            sock = tables[netns].get(inode)
            if sock is not None:
                out.setdefault(sock, set()).add(pid)
    return out


@dataclass
class Watched:
    """What :func:`watch` saw: the command's exit code and output, every socket seen with
    the processes that held it, every process seen (as it last ran), and the
    processes of the command's session still alive when it exited (killed then)."""
    pid: int
    returncode: int
    stdout: str
    stderr: str
    sockets: dict[Socket, set[int]] = field(default_factory=dict)
    processes: dict[int, str] = field(default_factory=dict)
    left_behind: list[int] = field(default_factory=list)
    seconds: float = 0.0

    def receiving(self) -> list[Socket]:
        return sorted((s for s in self.sockets if s.receiving),
                      key=lambda s: (s.proto, s.address, s.port))

    def report(self, socks) -> str:
        """One line per socket with the processes holding it, for a failure message."""
        lines = []
        for s in socks:
            owners = '; '.join(self.processes.get(p, f'pid {p}') for p in sorted(self.sockets[s]))
            lines.append(f'  {s}  held by {owners}')
        return '\n'.join(lines)


def watch(argv, *, env=None, cwd=None, timeout: float = 300, interval: float = 0.1,
          log_dir: Path | None = None) -> Watched:
    """Run ``argv`` in a session of its own and poll its process tree's sockets every
    ``interval`` s until it exits (killed with its session after ``timeout`` s, then
    TimeoutError). stdout/stderr go to files (``log_dir``, default a temporary folder) so
    that a chatty command cannot block on a full pipe."""
    import tempfile

    folder = Path(log_dir or tempfile.mkdtemp(prefix='sockets-'))
    folder.mkdir(parents=True, exist_ok=True)
    out_path, err_path = folder / 'stdout.txt', folder / 'stderr.txt'
    t0 = time.monotonic()
    with open(out_path, 'wb') as out, open(err_path, 'wb') as err:
        proc = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                env=env, cwd=cwd, start_new_session=True)
    seen: dict[Socket, set[int]] = {}
    processes: dict[int, str] = {}
    left: list[int] = []
    try:
        while True:
            done = proc.poll() is not None      # then one last look at whatever is left
            pids = process_tree(None if done else proc.pid, session=proc.pid)
            for pid in pids:
                # again each time: a child is first seen between its fork and its exec,
                # under its parent's command line
                text = describe(pid)
                if pid not in processes or not text.endswith(': ?'):
                    processes[pid] = text
            for sock, owners in sockets_of(pids).items():
                seen.setdefault(sock, set()).update(owners)
            if done:
                left = pids
                break
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f'{argv} still running after {timeout} s')
            time.sleep(interval)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for pid in process_tree(None, session=proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return Watched(proc.pid, proc.returncode, out_path.read_text(errors='replace'),
                   err_path.read_text(errors='replace'), seen, processes, left,
                   time.monotonic() - t0)
