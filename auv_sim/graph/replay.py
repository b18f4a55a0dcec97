"""``auv-etc replay BAG [options]``: republish a recorded bag on its original topics.

Argument parsing, bag loading and the playback plan live here (no rclpy import); the node
that publishes, and the entry point (``main``), is :mod:`auv_sim.graph.replay_node`, which
reads the bag and sets the ROS environment through this module before any ROS context
starts, so bad input fails with exit code 2 and no ROS start.

Behaviour follows ``ros2 bag play``:

- every message goes out on its recorded topic with its recorded type, as the recorded CDR
  bytes (contents unchanged), with the recorded QoS when every recorded publisher offered
  the same reliability/durability (history and depth kept too), else the project default
  (RELIABLE, VOLATILE, KEEP_LAST 1000);
- timing: messages in log-time order (the recorder's log time is the simulated header
  stamp); message i leaves at ``t_wall0 + (log_i - t_start) / rate``;
- ``--clock [HZ]`` (40 Hz when no value is given) publishes ``rosgraph_msgs/Clock`` with the
  playback time at HZ (wall), and the recorded ``/clock`` is then not republished;
- ``--start-offset S`` starts S seconds (bag time) after the bag's first message,
  ``--playback-duration S`` plays S seconds of bag time, ``--loop`` starts over at the end;
- ``--wait-for-subscribers N`` holds the first message until N subscriptions (summed over
  the played topics) have matched, so that the first messages are not lost;
- the ROS_DOMAIN_ID of the environment, or ``--domain-id N``; the project's localhost-only
  Fast DDS profile unless ``--no-localhost-only``.

Exit codes: 0 done, 1 runtime failure (e.g. subscribers never came), 2 invalid input (not a
bag, nothing readable, unknown topic or type, bad option), 130 interrupted.
"""
from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field
from pathlib import Path

from auv_sim.bags.bag import BagError, QosProfile, open_bag
from auv_sim.validation import AuvEtcError

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: ``--clock`` without a value, as ``ros2 bag play``.
DEFAULT_CLOCK_HZ = 40.0
CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


class ReplayError(AuvEtcError):
    """Replay cannot start: bad option, unreadable bag, unknown topic or message type."""


@dataclass
class ReplayOptions:
    """What ``auv-etc replay`` was asked to do: its command line's options, one field each."""

    bag: Path
    rate: float = 1.0
    clock_hz: float | None = None
    topics: list[str] | None = None
    exclude_topics: list[str] = field(default_factory=list)
    start_offset: float = 0.0
    playback_duration: float | None = None
    loop: bool = False
    wait_for_subscribers: int = 0
    wait_timeout: float = 30.0
    domain_id: int | None = None
    localhost_only: bool = True
    progress: bool = True
    ros_args: list[str] = field(default_factory=list)


@dataclass
class PlayTopic:
    """One topic to publish: recorded name, type and the QoS to offer."""

    name: str
    msgtype: str
    qos: QosProfile
    count: int = 0


@dataclass
class Playlist:
    """What to play: topics and messages ``(log_ns, topic, cdr_bytes)`` in log-time order."""

    topics: dict[str, PlayTopic]
    messages: list[tuple[int, str, bytes]]
    start_ns: int  # playback time origin (bag start + offset)
    end_ns: int  # last bag time to play (inclusive)
    complete: bool
    note: str | None = None
    clock_qos: QosProfile = field(default_factory=lambda: QosProfile(depth=100))

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``auv-etc replay`` (and of the ``replay`` executable)."""
    p = argparse.ArgumentParser(
        prog='auv-etc replay',
        description='Republish a recorded bag (rosbag2 directory or .mcap) on its original '
                    'topics, types and QoS, keeping the recorded timing.')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file, or the run '
                   'folder auv-etc run printed')
    p.add_argument('-r', '--rate', type=float, default=1.0,
                   help='playback speed factor (default 1.0)')
    p.add_argument('--clock', nargs='?', type=float, const=DEFAULT_CLOCK_HZ, default=None,
                   metavar='HZ', help='publish /clock with the playback time at HZ '
                   f'(default {DEFAULT_CLOCK_HZ:g}); the recorded /clock is then not replayed')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('--exclude-topics', nargs='+', metavar='TOPIC', default=[],
                   help='do not play these topics')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='start S seconds (bag time) after the first message')
    p.add_argument('--playback-duration', type=float, default=None, metavar='S',
                   help='play S seconds of bag time')
    p.add_argument('-l', '--loop', action='store_true', help='start over at the end, until '
                   'interrupted')
    p.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                   help='wait until N subscriptions (summed over the played topics) have '
                   'matched before the first message')
    p.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                   help='give up (exit 1) when the subscribers have not come after S seconds')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID to publish on (default: the environment\'s)')
    p.add_argument('--no-localhost-only', dest='localhost_only', action='store_false',
                   help='do not apply the project\'s localhost-only Fast DDS profile')
    p.add_argument('--no-progress', dest='progress', action='store_false',
                   help='no progress line on stderr')
    return p


def parse_options(argv: list[str]) -> ReplayOptions:
    """Parse and check options (``--ros-args ...`` is passed through to rclpy)."""
    argv = list(argv)
    ros_args: list[str] = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        ros_args = argv[i:]
        argv = argv[:i]
    ns = build_parser().parse_args(argv)
    opts = ReplayOptions(
        bag=ns.bag, rate=ns.rate, clock_hz=ns.clock, topics=ns.topics,
        exclude_topics=list(ns.exclude_topics or []), start_offset=ns.start_offset,
        playback_duration=ns.playback_duration, loop=ns.loop,
        wait_for_subscribers=ns.wait_for_subscribers, wait_timeout=ns.wait_timeout,
        domain_id=ns.domain_id, localhost_only=ns.localhost_only, progress=ns.progress,
        ros_args=ros_args)
    checks = [
        (opts.rate > 0 and opts.rate == opts.rate and opts.rate != float('inf'),
         f'--rate must be a positive number, got {opts.rate}'),
        (opts.clock_hz is None or opts.clock_hz > 0, f'--clock must be > 0 Hz, got {opts.clock_hz}'),
        (opts.start_offset >= 0, f'--start-offset must be >= 0, got {opts.start_offset}'),
        (opts.playback_duration is None or opts.playback_duration > 0,
         f'--playback-duration must be > 0, got {opts.playback_duration}'),
        (opts.wait_for_subscribers >= 0,
         f'--wait-for-subscribers must be >= 0, got {opts.wait_for_subscribers}'),
        (opts.wait_timeout > 0, f'--wait-timeout must be > 0, got {opts.wait_timeout}'),
        (opts.domain_id is None or 0 <= opts.domain_id <= 232,
         f'--domain-id must be in 0..232, got {opts.domain_id}'),
    ]
    for ok, msg in checks:
        if not ok:
            raise ReplayError(msg)
    return opts


def offered_qos(profiles: list[QosProfile]) -> QosProfile:
    """The QoS to offer for a topic, from its recorded offers (rosbag2's rule).

    All recorded profiles equal in the policies that decide compatibility (reliability,
    durability, deadline, liveliness, lease): offer that profile (its history and depth
    kept, so a fast replay does not drop what the recording kept). Otherwise, or when
    nothing was recorded, the project default (RELIABLE, VOLATILE, KEEP_LAST 1000).
    """
    usable = [p for p in profiles if p.reliability in ('reliable', 'best_effort')
              and p.durability in ('volatile', 'transient_local')]
    if not usable:
        return QosProfile()
    key = lambda p: (p.reliability, p.durability, p.deadline, p.liveliness,  # noqa: E731
                     p.liveliness_lease_duration)
    if any(key(p) != key(usable[0]) for p in usable[1:]):
        return QosProfile()
    first = usable[0]
    if first.history not in ('keep_last', 'keep_all') or (first.history == 'keep_last'
                                                          and first.depth <= 0):
        first = QosProfile(reliability=first.reliability, durability=first.durability)
    return first


def load_playlist(opts: ReplayOptions) -> Playlist:
    """Read the bag (``opts.bag``: the bag or the run folder of ``auv-etc run`` holding
    it) and select what to play.

    Raises
    ------
    ReplayError
        Not a bag, nothing readable, unknown topics in ``--topics``, nothing left to play.
    """
    from auv_sim.bags.bag_record import locate_bag

    try:
        bag = open_bag(locate_bag(opts.bag))
    except BagError as err:
        raise ReplayError(str(err)) from err
    with bag:
        if not bag.topics or bag.message_count == 0:
            what = 'no readable message' if not bag.complete else 'no message'
            raise ReplayError(f'{opts.bag}: {what} in the bag, nothing to replay'
                              + (f' ({bag.damage})' if bag.damage else ''))
        names = set(bag.topics)
        wanted = set(names)
        if opts.topics is not None:
            unknown = sorted(set(opts.topics) - names)
            if unknown:
                raise ReplayError(f'{opts.bag}: no topic {", ".join(unknown)} in the bag '
                                  f'(has {", ".join(sorted(names))})')
            wanted = set(opts.topics)
        wanted -= set(opts.exclude_topics)
        if opts.clock_hz is not None:
            wanted.discard(CLOCK_TOPIC)
        wanted = {t for t in wanted if bag.topics[t].count > 0}
        if not wanted and opts.clock_hz is None:
            raise ReplayError(f'{opts.bag}: no message left to play after topic filters')
        bag_start = bag.start_ns
        messages: list[tuple[int, str, bytes]] = []
        if wanted:
            try:
                for topic, log_ns, data in bag.messages(sorted(wanted)):
                    messages.append((log_ns, topic, bytes(data)))
            except BagError as err:
                raise ReplayError(f'{opts.bag}: {err}') from err
        if bag_start is None:
            bag_start = min((m[0] for m in messages), default=0)
        # log-time order; file (arrival) order among equal stamps: a stable sort
        messages.sort(key=lambda m: m[0])
        if messages:
            bag_start = min(bag_start, messages[0][0])
        start_ns = bag_start + int(round(opts.start_offset * 1e9))
        end_ns = (max(bag.end_ns or 0, messages[-1][0] if messages else 0)
                  if opts.playback_duration is None
                  else start_ns + int(round(opts.playback_duration * 1e9)))
        messages = [m for m in messages if start_ns <= m[0] <= end_ns]
        if not messages and opts.clock_hz is None:
            raise ReplayError(f'{opts.bag}: no message between {opts.start_offset:g} s and '
                              f'the end of the playback window')
        topics = {}
        for name in sorted(wanted):
            info = bag.topics[name]
            topics[name] = PlayTopic(name, info.msgtype, offered_qos(info.offered_qos_profiles))
        for _, topic, _ in messages:
            topics[topic].count += 1
        clock_qos = QosProfile(depth=100)
        if CLOCK_TOPIC in bag.topics:
            recorded = offered_qos(bag.topics[CLOCK_TOPIC].offered_qos_profiles)
            clock_qos = recorded
        note = None
        if not bag.complete:
            note = (f'{bag.describe()}; playing the {len(messages)} messages that are '
                    f'readable')
        return Playlist(topics, messages, start_ns, end_ns, bag.complete, note, clock_qos)


def configure_environment(opts: ReplayOptions) -> int:
    """Set the ROS environment of this process before rclpy starts; returns the domain id."""
    if opts.domain_id is not None:
        domain = opts.domain_id
    else:
        raw = os.environ.get('ROS_DOMAIN_ID', '').strip() or '0'
        try:
            domain = int(raw)
        except ValueError as err:
            raise ReplayError(f'ROS_DOMAIN_ID={raw!r} is not an integer') from err
    if opts.localhost_only:
        from auv_sim.graph.ros_env import (FOREIGN_DISCOVERY_VARIABLES, PROFILE_VARIABLES,
                                           ros_environment)

        env = ros_environment(domain)
        for key in (*PROFILE_VARIABLES, 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                    'RMW_IMPLEMENTATION'):
            os.environ[key] = env[key]
        for key in FOREIGN_DISCOVERY_VARIABLES:
            os.environ.pop(key, None)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    return domain
