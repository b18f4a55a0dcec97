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


def fastdds_profile(participants: int = 0, directory: Path | None = None) -> Path:
    """The project's localhost-only Fast DDS profile, sized for a run of ``participants``.

    Discovery goes by unicast to 127.0.0.1 only, and a participant announces itself to the
    metatraffic ports of participant ids 0 .. maxInitialPeersRange - 1 alone: two
    participants above that range never hear each other (SIMPLE discovery relays
    nothing), so a run of more participants than the static file's range
    (:data:`PROFILE_PEERS_RANGE`) gets a copy of it in ``directory`` whose range is
    :func:`peers_range` of the run. Its initial announcements grow with the range (30 to
    each port), so the static file keeps the small one for the runs it covers.
    """
    static = config_dir() / 'fastdds_localhost.xml'
    need = peers_range(participants)
    if need <= PROFILE_PEERS_RANGE:
        return static
    if directory is None:
        raise ValueError(f'{participants} participants need a profile of their own: '
                         'give the directory to write it to')
    text = static.read_text()
    old = f'<maxInitialPeersRange>{PROFILE_PEERS_RANGE}</maxInitialPeersRange>'
    if old not in text:
        raise RuntimeError(f'{static}: no {old}')
    out = Path(directory) / f'fastdds_localhost_{need}.xml'
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text.replace(old, f'<maxInitialPeersRange>{need}</maxInitialPeersRange>'))
    return out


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


def ros_environment(domain_id: int, base: dict | None = None, *, participants: int = 0,
                    profile_dir: Path | None = None) -> dict:
    """Child-process environment: the localhost-only profile (:func:`fastdds_profile`
    for ``participants``, written into ``profile_dir`` when the static one is too small)
    and the given domain."""
    env = dict(os.environ if base is None else base)
    profile = str(fastdds_profile(participants, profile_dir))
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = profile
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('ROS_STATIC_PEERS', None)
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
