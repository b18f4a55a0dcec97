"""Two hosts on one machine for tests: two network namespaces joined by a veth pair.

:func:`two_hosts` makes namespaces ``auvetc-<pid>-<n>-a`` and ``-b`` (unique per process
and per use), a veth pair with one end in each, addresses of a private /30 of its own
(``10.231.<n>.1`` in A, ``.2`` in B) and loopback up in each. The addresses exist only
inside those namespaces: no default route, no NAT, no bridge, nothing reaches the
machine's own interfaces or leaves it. On exit (normal, an exception, KeyboardInterrupt)
every process started in them is killed and the namespaces are deleted (deleting a
namespace deletes the veth ends in it); those of a test process killed outright are
deleted by the next use (:func:`remove_stale`).

:meth:`Host.start` runs a command in a namespace (``ip netns exec NAME ...``) in a session
of its own, output to a log file; the process group is killed when the hosts go.

Needs root (``ip netns add``) and iproute2. No rclpy import.
"""
from __future__ import annotations

import itertools
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

#: The private range the pairs take their /30 from (10.231.0.0/16); one /30 per use.
SUBNET_PREFIX = '10.231'
_uses = itertools.count()


def available() -> str | None:
    """Why the namespaces cannot be made here, or None."""
    if shutil.which('ip') is None:
        return 'no ip command (iproute2)'
    if os.geteuid() != 0:
        return 'network namespaces need root'
    return None


def _ip(*args: str, netns: str | None = None) -> str:
    argv = ['ip'] + (['netns', 'exec', netns, 'ip'] if netns else []) + list(args)
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f'{" ".join(argv)}: exit {done.returncode}: {done.stderr.strip()}')
    return done.stdout


def namespaces() -> set[str]:
    """The names ``ip netns list`` shows."""
    return {line.split()[0] for line in _ip('netns', 'list').splitlines() if line.strip()}


@dataclass
class Host:
    """One namespace: its name, its veth interface and address, the processes it runs."""
    netns: str
    interface: str
    address: str
    log_dir: Path
    procs: list[subprocess.Popen] = field(default_factory=list)

    def argv(self, *argv: str) -> list[str]:
        return ['ip', 'netns', 'exec', self.netns, *argv]

    def run(self, *argv: str, timeout: float = 30) -> str:
        """Run a short command in the namespace; its stdout (RuntimeError on failure)."""
        done = subprocess.run(self.argv(*argv), capture_output=True, text=True,
                              timeout=timeout)
        if done.returncode != 0:
            raise RuntimeError(f'{self.netns}: {" ".join(argv)}: exit {done.returncode}: '
                               f'{done.stderr.strip()}')
        return done.stdout

    def start(self, name: str, argv: list[str], *, env: dict | None = None,
              cwd: str | Path | None = None) -> subprocess.Popen:
        """Start ``argv`` in the namespace, in a session of its own (so that its whole
        group can be signalled), stdout and stderr to ``<log_dir>/<name>.log``."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f'{name}.log', 'wb')
        try:
            proc = subprocess.Popen(self.argv(*argv), stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=env, cwd=cwd,
                                    start_new_session=True)
        finally:
            log.close()        # the child holds its own copy
        proc.log_path = self.log_dir / f'{name}.log'
        self.procs.append(proc)
        return proc

    def stop_all(self, grace: float = 5.0) -> None:
        """SIGINT every process group started here, SIGKILL what is left after ``grace``."""
        for proc in self.procs:
            _signal_group(proc, signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(grace)
            except subprocess.TimeoutExpired:
                pass
            _signal_group(proc, signal.SIGKILL)   # children of an exited leader too
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                pass

    def sockets(self, proto: str = 'udp') -> list[tuple[str, int]]:
        """(local address, port) of every socket of the namespace in its
        /proc/net/``proto`` table (udp, udp6, tcp, tcp6), read inside it: each namespace
        has tables of its own, so these are the sockets of its processes alone."""
        from sockets import decode_address

        rows = self.run('cat', f'/proc/net/{proto}').splitlines()[1:]
        out = []
        for row in rows:
            local = row.split()[1].split(':')
            out.append((decode_address(local[0]), int(local[1], 16)))
        return out

    def wait_up(self, timeout: float = 10.0) -> None:
        """Wait until the veth end is operationally up (both ends set up: carrier). A DDS
        participant made before that leaves the interface out for good (Fast DDS lists
        the interfaces once, at its start) and never reaches the other host."""
        deadline = time.monotonic() + timeout
        path = f'/sys/class/net/{self.interface}/operstate'
        while (state := self.run('cat', path).strip()) != 'up':
            if time.monotonic() > deadline:
                raise RuntimeError(f'{self.netns}: {self.interface} still {state} after '
                                   f'{timeout} s')
            time.sleep(0.02)

    def rx_bytes(self) -> int:
        """Bytes received on the namespace's veth end so far."""
        return int(self.run('cat', f'/sys/class/net/{self.interface}/statistics/rx_bytes'))


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


_OURS = re.compile(r'auvetc-(\d+)-\d+-[ab]')


def remove_stale() -> list[str]:
    """Delete the namespaces :func:`two_hosts` made in a process that is gone (killed
    with SIGKILL, which no ``finally`` survives), and kill what still runs in them;
    returns their names."""
    gone = []
    for name in sorted(namespaces()):
        match = _OURS.fullmatch(name)
        if match and not Path(f'/proc/{match.group(1)}').exists():
            for pid in _ip('netns', 'pids', name).split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except ProcessLookupError:
                    pass
            subprocess.run(['ip', 'netns', 'delete', name], capture_output=True)
            gone.append(name)
    return gone


@contextmanager
def two_hosts(log_dir: str | Path | None = None):
    """``(a, b)``: two :class:`Host` namespaces joined by a veth pair; everything made
    here (processes, namespaces, veth) is gone when the block is left, however."""
    remove_stale()
    use = next(_uses)
    pid = os.getpid()
    # one /30 per process and use, so that two test processes at once take different ones
    n = (pid * 7 + use) % 250 + 1
    stem = f'auvetc-{pid}-{use}'
    names = (f'{stem}-a', f'{stem}-b')
    ends = (f'auva{pid % 100000}{use}'[:15], f'auvb{pid % 100000}{use}'[:15])
    log = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='netns-'))
    hosts = tuple(Host(name, end, f'{SUBNET_PREFIX}.{n}.{i + 1}', log / name)
                  for i, (name, end) in enumerate(zip(names, ends)))
    made: list[str] = []
    try:
        for name in names:
            _ip('netns', 'add', name)
            made.append(name)
        # made inside A so that no end ever appears among the machine's own interfaces
        _ip('link', 'add', ends[0], 'type', 'veth', 'peer', 'name', ends[1], 'netns',
            names[1], netns=names[0])
        for host in hosts:
            _ip('link', 'set', 'lo', 'up', netns=host.netns)
            _ip('addr', 'add', f'{host.address}/30', 'dev', host.interface, netns=host.netns)
            _ip('link', 'set', host.interface, 'up', netns=host.netns)
        for host in hosts:
            host.wait_up()
        yield hosts
    finally:
        # the namespaces go even when stopping a process is interrupted
        try:
            for host in hosts:
                host.stop_all()
        finally:
            for name in made:
                subprocess.run(['ip', 'netns', 'delete', name], capture_output=True)
