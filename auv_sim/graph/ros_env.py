"""Environment for every ROS 2 process this project starts: localhost-only DDS, own domain.

No rclpy import: the launcher and tests build child environments with this before any
process starts.
"""
from __future__ import annotations

import fcntl
import os
import random
import re
import time
from pathlib import Path

from auv_sim.paths import config_dir

#: Domain ids handed out automatically (0 is the ROS default; stay clear of it).
AUTO_DOMAIN_RANGE = range(101, 230)
_LOCK_DIR = Path(os.environ.get('AUV_ETC_DOMAIN_LOCK_DIR', '/tmp/auv_etc_domains'))


#: How the participants of a run find each other.
#: ``simple``: SIMPLE discovery (RTPS 8.5), every participant announcing itself to every
#: other; ``server``: Fast DDS's discovery server, one participant (the run's
#: ``discovery_server`` node) that every other tells of itself and that relays to each
#: only what it needs; ``auto``: :func:`discovery_for` of the run's size.
DISCOVERY_MODES = ('auto', 'simple', 'server')
#: ``auto`` takes the discovery server above this many participants. SIMPLE discovery
#: costs every participant a message from every other for each of their endpoints, and
#: its start-up grows with the square of the processes (2.2 s at 8, 14.6 s at 44, 36.7 s
#: at 64 participants, and no start within 5 minutes at 104 on 2 CPUs: README, Large
#: formations); below this, SIMPLE starts as fast and lets any ROS tool of the same
#: domain join the run without settings of its own.
DISCOVERY_SERVER_ABOVE = 32
#: Node (and executable) name of the run's discovery server.
DISCOVERY_SERVER = 'discovery_server'
#: GUID prefix of the run's discovery server: Fast DDS's for server id 0, the one
#: ``ROS_DISCOVERY_SERVER`` and ``fastdds discovery -i 0`` use, so that a user's tool can
#: reach it with ``ROS_DISCOVERY_SERVER=127.0.0.1:<port>`` alone.
DISCOVERY_SERVER_PREFIX = '44.53.00.5f.45.50.52.4f.53.49.4d.41'
_NS = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'


def discovery_for(participants: int, mode: str = 'auto') -> str:
    """``simple`` or ``server`` for a run of ``participants`` DDS participants."""
    if mode not in DISCOVERY_MODES:
        raise ValueError(f'discovery {mode!r}: one of {", ".join(DISCOVERY_MODES)}')
    if mode != 'auto':
        return mode
    return 'server' if participants > DISCOVERY_SERVER_ABOVE else 'simple'


def run_participants(processes: int, discovery: str) -> int:
    """DDS participants of a run of ``processes`` node processes: one each, and the
    discovery server's."""
    return processes + (discovery == 'server')


def node_role(discovery: str) -> str:
    """The profile role (:func:`fastdds_profile`) of a run's nodes: clients of its
    discovery server, or SIMPLE."""
    return 'client' if discovery == 'server' else 'simple'


def discovery_server_port(domain_id: int) -> int:
    """UDP port on 127.0.0.1 of the discovery server of a run in ``domain_id``.

    A discovery server knows no domains (clients reach it by address alone), so the port
    tells runs apart: the domain's own RTPS port block (7400 + 250 d), at offset 2, which
    the RTPS port mapping (offsets 0, 1, 10 + 2 i, 11 + 2 i) leaves free.
    """
    return 7400 + 250 * int(domain_id) + 2


def fastdds_profile(participants: int = 0, directory: Path | None = None, *,
                    role: str = 'simple', server_port: int | None = None,
                    address: str | None = None, server_address: str | None = None) -> Path:
    """The project's localhost-only Fast DDS profile, sized for a run of ``participants``.

    ``role`` ``simple`` (SIMPLE discovery): discovery goes by unicast to 127.0.0.1 only,
    and a participant announces itself to the metatraffic ports of participant ids
    0 .. maxInitialPeersRange - 1 alone: two participants above that range never hear
    each other (SIMPLE discovery relays nothing), so a run of more participants than the
    static file's range (:data:`PROFILE_PEERS_RANGE`) gets a copy of it in ``directory``
    whose range is :func:`peers_range` of the run, with as many port tries
    (``mutation_tries``, default 100: the 101st participant on the host found no port).
    Its initial announcements grow with the range (30 to each port), so the static file
    keeps the small one for the runs it covers.

    ``role`` ``client`` or ``server`` (a run with a discovery server, on 127.0.0.1 at
    ``server_port``): a copy in ``directory`` with the same transports and QoS whose
    participant is a ``CLIENT`` of that server (no initial peers: it announces itself to
    the server alone, which relays the others to it), or the ``SERVER`` itself, listening
    for metatraffic on that address only. User data still goes directly between the
    participants (shared memory or loopback UDP).

    Across hosts (a graph split over machines): ``address``, this host's own IPv4 address
    on the network the hosts share, and ``server_address``, the server's (the server's
    ``address`` itself when not given). The participant then also sends and listens on
    ``address`` (its UDP transport takes it besides 127.0.0.1, never every interface),
    its metatraffic goes there (the server's on ``server_address:server_port``), and a
    client finds the server there. Only named addresses are listened on: without
    ``address`` every profile stays on loopback.
    """
    static = config_dir() / 'fastdds_localhost.xml'
    if role not in ('simple', 'client', 'server'):
        raise ValueError(f'profile role {role!r}: simple, client or server')
    if address is None and server_address is not None:
        raise ValueError(f'server_address {server_address!r} needs this host\'s address')
    if address is not None:
        if role == 'simple':
            raise ValueError(f'address {address!r}: across hosts the participants need a '
                             'discovery server (role client or server)')
        address = host_address(address, 'address')
        server_address = host_address(server_address or address, 'server_address')
        if role == 'server' and server_address != address:
            raise ValueError(f'server_address {server_address!r}: a server listens on its '
                             f'own address {address!r}')
    need = peers_range(participants)
    if role == 'simple' and need <= PROFILE_PEERS_RANGE:
        return static
    if directory is None:
        raise ValueError(f'{participants} participants need a profile of their own: '
                         'give the directory to write it to')
    text = static.read_text()
    old = f'<maxInitialPeersRange>{PROFILE_PEERS_RANGE}</maxInitialPeersRange>'
    if old not in text:
        raise RuntimeError(f'{static}: no {old}')
    text = text.replace(old, f'<maxInitialPeersRange>{need}</maxInitialPeersRange>')
    # A participant takes the lowest free ports of the domain by trying participant ids
    # one after the other, mutation_tries of them (default 100): beyond 100 participants
    # on the host the last ones got no metatraffic port at all ("Could not create the
    # specified receiver resource ... Applied mutation until ...") and were never
    # discovered (a 50-follower run's plant among them).
    text = text.replace('<builtin>', f'<builtin>\n          <mutation_tries>{need}'
                        '</mutation_tries>', 1)
    text = _with_heartbeat(text, heartbeat_period_ns(participants))
    if role == 'simple':
        out = Path(directory) / f'fastdds_localhost_{need}.xml'
    else:
        if server_port is None:
            raise ValueError(f'profile role {role!r} needs the server_port')
        if address is None:
            text = _with_discovery_server(text, role, server_port)
            out = Path(directory) / f'fastdds_localhost_{role}.xml'
        else:
            text = _with_discovery_server(text, role, server_port, server_address, address)
            out = Path(directory) / f'fastdds_{role}_{address}.xml'
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return out


def host_address(text: str, what: str = 'address') -> str:
    """``text`` as a host's unicast IPv4 address; ValueError naming ``what`` otherwise
    (0.0.0.0 would be every interface, which is never what a profile means)."""
    import ipaddress

    try:
        ip = ipaddress.IPv4Address(str(text).strip())
    except ValueError:
        raise ValueError(f'{what} {text!r}: not an IPv4 address') from None
    if ip.is_unspecified or ip.is_multicast or ip == ipaddress.IPv4Address('255.255.255.255'):
        raise ValueError(f'{what} {text!r}: not one host\'s address')
    return str(ip)


def _with_discovery_server(text: str, role: str, port: int, server_address: str = '127.0.0.1',
                           address: str | None = None) -> str:
    """The profile ``text`` with its default participant made a discovery ``client`` of,
    or the ``server`` at, ``server_address``:``port``; with ``address`` (this host's), its
    UDP transport on that address as well as loopback and its metatraffic there alone."""
    import xml.etree.ElementTree as ET

    ET.register_namespace('', _NS)

    def q(tag):
        return f'{{{_NS}}}{tag}'

    def locator(host=server_address, at=port):
        at = '' if at is None else f'<port>{at}</port>'
        return ET.fromstring(f'<locator xmlns="{_NS}"><udpv4><address>{host}</address>'
                             f'{at}</udpv4></locator>')

    root = ET.fromstring(text)
    if address is not None:
        for allowed in root.iter(q('interfaceWhiteList')):
            ET.SubElement(allowed, q('address')).text = address
    rtps = root.find(f'{q("profiles")}/{q("participant")}/{q("rtps")}')
    builtin = rtps.find(q('builtin'))
    config = builtin.find(q('discovery_config'))
    protocol = ET.Element(q('discoveryProtocol'))
    protocol.text = role.upper()
    config.insert(0, protocol)
    peers = builtin.find(q('initialPeersList'))
    if peers is not None:
        builtin.remove(peers)
    unicast = builtin.find(q('metatrafficUnicastLocatorList'))
    if role == 'server' or address is not None:
        for child in list(unicast):
            unicast.remove(child)
        # a server at its port; a client on a port of its own, where the server (on
        # another host, so never at 127.0.0.1) reaches it
        unicast.append(locator() if role == 'server' else locator(address, None))
    if role == 'server':
        prefix = ET.Element(q('prefix'))
        prefix.text = DISCOVERY_SERVER_PREFIX
        rtps.insert(0, prefix)
    else:
        servers = ET.SubElement(config, q('discoveryServersList'))
        server = ET.SubElement(servers, q('RemoteServer'), prefix=DISCOVERY_SERVER_PREFIX)
        ET.SubElement(server, q('metatrafficUnicastLocatorList')).append(locator())
    where = f'{server_address}:{port}' + ('' if address is None else f', this host {address}')
    head = ('<?xml version="1.0" encoding="UTF-8" ?>\n<!-- Written by auv_etc for one run: '
            f'config/fastdds_localhost.xml as a discovery {role} ({where}); '
            'see auv_sim/graph/ros_env.py fastdds_profile. -->\n')
    return head + ET.tostring(root, encoding='unicode') + '\n'


#: heartbeatPeriod of config/fastdds_localhost.xml's writers, ns (its comment says why
#: 100 ms), for runs of up to HEARTBEAT_PARTICIPANTS participants; nackSupressionDuration
#: is half of it.
HEARTBEAT_PERIOD_NS = 100_000_000
HEARTBEAT_PARTICIPANTS = 10


def heartbeat_period_ns(participants: int) -> int:
    """The writers' heartbeat period for a run of ``participants``: 100 ms up to 10,
    proportionally longer above. It goes into the profiles :func:`fastdds_profile` writes;
    a run the static profile covers (up to 16 participants) keeps that file's 100 ms.

    Every reliable writer heartbeats each of its readers once a period, of wall time, and
    each reader answers with an ACKNACK: writers and readers grow with the run, and so
    does what each of those messages costs to send (Fast DDS 2.14.5's shared-memory
    transport walks every port its process has opened on every send,
    SharedMemTransport::cleanup_output_ports from send()), while the steps slow down. At
    50 followers (105 participants) with 100 ms the DDS event threads took 30 % of the
    machine and cleanup_output_ports alone 12 % (a profile of the whole machine), and a
    step cost 2.2 ms of CPU in a controller; with 1 s, 0.6 ms, and the run went 3.3 times
    faster (formation_50, 301 steps in 15.9 s against 51.8 s). What the short period is
    for, a sample lost on a port overflow asked for again while the writer still holds it
    (KEEP_LAST 1000, a sample a step), stays covered, since the steps slow down with the
    run faster than the period grows: 1000 steps last about 1.3 s of wall time at 2
    followers (100 ms), 5 s at 10 (240 ms) and over 60 s at 50 (1.05 s).
    """
    return int(HEARTBEAT_PERIOD_NS * max(1.0, participants / HEARTBEAT_PARTICIPANTS))


def _duration_xml(ns: int) -> str:
    return f'<sec>{ns // 1_000_000_000}</sec>\n          <nanosec>{ns % 1_000_000_000}</nanosec>'


def _with_heartbeat(text: str, period_ns: int) -> str:
    """``text`` (the static profile) with the writers' heartbeatPeriod ``period_ns`` and
    their nackSupressionDuration half of it."""
    for tag, ns in (('heartbeatPeriod', period_ns), ('nackSupressionDuration', period_ns // 2)):
        pattern = re.compile(rf'(<{tag}>\s*)<sec>\d+</sec>\s*<nanosec>\d+</nanosec>')
        text, n = pattern.subn(lambda m: m.group(1) + _duration_xml(ns), text)
        if n != 1:
            raise RuntimeError(f'config/fastdds_localhost.xml: {n} <{tag}> durations, not 1')
    return text


#: maxInitialPeersRange of config/fastdds_localhost.xml.
PROFILE_PEERS_RANGE = 32
#: Participant ids beyond a run's own: a participant id is the lowest free one on the
#: host for the domain, so a user's ``ros2 topic echo`` or a replay joining the run, and
#: the ports a killed participant still holds, take ids after the run's.
PEERS_MARGIN = 16


def peers_range(participants: int) -> int:
    """maxInitialPeersRange for a run of ``participants`` DDS participants."""
    return participants + PEERS_MARGIN


class DomainLease:
    """A ROS_DOMAIN_ID held for this process's lifetime by an flock on a lock file.

    Two runs at once (tests in parallel, two users) never pick the same id; the lock goes
    away with the process even if it is killed.
    """

    def __init__(self, domain_id: int, handle) -> None:
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self) -> 'DomainLease':
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lease_domain(domain_id: int | None = None) -> DomainLease:
    """Pin ``domain_id`` (no lock) or pick a free one from :data:`AUTO_DOMAIN_RANGE`."""
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise ValueError(f'ROS_DOMAIN_ID must be in 0..232, got {domain_id}')
        return DomainLease(domain_id, None)
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = list(AUTO_DOMAIN_RANGE)
    random.shuffle(candidates)
    for candidate in candidates:
        handle = open(_LOCK_DIR / f'{candidate}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainLease(candidate, handle)
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {AUTO_DOMAIN_RANGE}')


#: The variables that name the Fast DDS profile (Fast DDS reads either).
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
#: A user's variables that would take a process off the run's localhost-only discovery:
#: ROS 2's own localhost switch (it would add an unrestricted UDP transport), static
#: peers, and the discovery servers Fast DDS turns a SIMPLE participant into a client of.
FOREIGN_DISCOVERY_VARIABLES = ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS',
                               'ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT')


def ros_environment(domain_id: int, base: dict | None = None, *, participants: int = 0,
                    profile_dir: Path | None = None, role: str = 'simple',
                    address: str | None = None, server_address: str | None = None) -> dict:
    """Child-process environment: the localhost-only profile (:func:`fastdds_profile`
    for ``participants`` and ``role``, written into ``profile_dir`` when the static one
    does not do) and the given domain. ``role`` ``client`` / ``server``: a run with a
    discovery server at :func:`discovery_server_port` of the domain, on 127.0.0.1 or,
    across hosts, at ``server_address`` with this host at ``address``."""
    env = dict(os.environ if base is None else base)
    port = discovery_server_port(domain_id) if role != 'simple' else None
    profile = str(fastdds_profile(participants, profile_dir, role=role, server_port=port,
                                  address=address, server_address=server_address))
    for key in PROFILE_VARIABLES:
        env[key] = profile
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    for key in FOREIGN_DISCOVERY_VARIABLES:
        env.pop(key, None)
    env['PYTHONUNBUFFERED'] = '1'
    return env


#: Linux scheduling policies a node can ask for (``scheduling`` parameter).
SCHEDULING_POLICIES = ('normal', 'batch', 'idle')


def set_process_scheduling(kind: str) -> list[str]:
    """Put every thread of this process (DDS threads included) under a policy.

    ``batch`` (SCHED_BATCH) is how the graph's nodes run: a woken node no longer preempts
    the one that woke it, so a node publishes all its messages of a step before the
    receivers run, instead of being switched out after each one. ``idle`` (SCHED_IDLE) is
    the recorder's: it runs on the CPU time the lockstep leaves. Neither needs privileges.
    Threads created later inherit the policy. Returns warnings (empty when all went well).
    """
    if kind not in SCHEDULING_POLICIES:
        raise ValueError(f'scheduling {kind!r}: one of {", ".join(SCHEDULING_POLICIES)}')
    if kind == 'normal':
        return []
    policy = getattr(os, 'SCHED_BATCH' if kind == 'batch' else 'SCHED_IDLE', None)
    if policy is None or not os.path.isdir('/proc/self/task'):
        return [f'scheduling {kind}: not available on this system; running normally']
    warnings = []
    param = os.sched_param(0)
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setscheduler(int(tid), policy, param)
        except OSError as err:
            warnings.append(f'scheduling {kind}: thread {tid}: {err}')
    return warnings


#: Where Fast DDS keeps its shared-memory segments on Linux.
SHM_DIR = Path('/dev/shm')
_SEGMENT_LOCK = re.compile(r'fastrtps_[0-9a-z]{16}_el')


def remove_dead_shm_segments(shm_dir: Path = SHM_DIR, *, min_age: float = 5.0
                             ) -> tuple[int, int]:
    """Remove the Fast DDS shared-memory segments whose owner process is dead; returns
    (segments removed, bytes freed).

    A participant deletes its segment (``fastrtps_<16 hex>``, 4 MiB with the project's
    profile, in RAM) when it is deleted. A process killed (SIGKILL, a crash) leaves it
    behind: a live peer's Fast DDS removes it some 4 s later, but when the peers are gone
    too (a run stopped right after the kill, a process group killed at once) it stays for
    good (495 had piled up here, 2.3 GB). Its owner holds an flock on the
    segment's ``_el`` file while it lives (the rule ``fastdds shm clean`` goes by), so a
    lock we can take marks a dead owner. Segments younger than ``min_age`` s are left
    alone: a participant that is starting may not have locked its file yet.
    """
    removed = freed = 0
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return 0, 0
    now = time.time()
    for name in names:
        if not _SEGMENT_LOCK.fullmatch(name):
            continue
        lock, segment = shm_dir / name, shm_dir / name[:-3]
        try:
            if now - lock.stat().st_mtime < min_age:
                continue
            with open(lock, 'ab') as handle:
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    continue            # held: the owner lives
                size = segment.stat().st_size if segment.exists() else 0
                segment.unlink(missing_ok=True)
                lock.unlink(missing_ok=True)
        except OSError:
            continue
        removed += 1
        freed += size
    return removed, freed
