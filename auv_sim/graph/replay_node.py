"""rclpy glue of ``auv-etc replay``: publishers with the recorded types and QoS, the timed
publishing loop, ``/clock``, the progress line.

The plan (which bytes, on which topic, at which bag time) comes from
:func:`auv_sim.graph.replay.load_playlist`; this module only publishes it. Messages are sent as
the recorded CDR bytes (``Publisher.publish(bytes)``), so what arrives is byte-for-byte
what was recorded. Console script ``replay`` (setup.py) is :func:`main`, which takes the
same options as ``auv-etc replay`` plus the standard ``--ros-args``.
"""
from __future__ import annotations

import importlib
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from auv_sim.bags.bag import INFINITE, QosProfile as BagQos
from auv_sim.graph.replay import (CLOCK_TOPIC, CLOCK_TYPE, EXIT_FAIL, EXIT_INTERRUPTED,
                                  EXIT_OK, EXIT_USAGE, Playlist, ReplayError, ReplayOptions,
                                  configure_environment, load_playlist, parse_options)

_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}
_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}
_LIVELINESS = {'automatic': LivelinessPolicy.AUTOMATIC,
               'manual_by_topic': LivelinessPolicy.MANUAL_BY_TOPIC}


def message_class(msgtype: str):
    """``pkg/msg/Name`` -> the Python message class; ReplayError when it is not installed."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ReplayError(f'not a ROS message type name: {msgtype!r}')
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise ReplayError(
            f'message type {msgtype} is not available in this environment (package {pkg} '
            f'not installed); leave its topic out with --exclude-topics') from err


def _duration(pair) -> Duration:
    sec, nsec = pair
    if (sec, nsec) == INFINITE or (sec, nsec) == (0, 0):
        return Duration()  # unspecified: rmw default (infinite)
    return Duration(seconds=sec, nanoseconds=nsec)


def to_rclpy_qos(qos: BagQos) -> QoSProfile:
    """A recorded (rosbag2 v9) profile as an rclpy QoSProfile."""
    history = _HISTORY.get(qos.history, HistoryPolicy.KEEP_LAST)
    depth = qos.depth if qos.depth > 0 else 1000
    profile = QoSProfile(
        history=history, depth=depth,
        reliability=_RELIABILITY.get(qos.reliability, ReliabilityPolicy.RELIABLE),
        durability=_DURABILITY.get(qos.durability, DurabilityPolicy.VOLATILE),
        liveliness=_LIVELINESS.get(qos.liveliness, LivelinessPolicy.AUTOMATIC),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)
    profile.deadline = _duration(qos.deadline)
    profile.lifespan = _duration(qos.lifespan)
    profile.liveliness_lease_duration = _duration(qos.liveliness_lease_duration)
    return profile


class Progress:
    """One progress line on stderr (carriage return on a terminal, else a line per 2 s)."""

    def __init__(self, enabled: bool, total_s: float, stream=None) -> None:
        self.enabled = enabled
        self.total_s = total_s
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.every = 0.25 if self.tty else 2.0
        self.last = 0.0

    def update(self, bag_s: float, sent: int, total: int, loop: int, force=False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        pct = 100.0 * bag_s / self.total_s if self.total_s > 0 else 100.0
        text = (f'[replay] bag time {bag_s:9.3f} / {self.total_s:.3f} s ({pct:5.1f} %)  '
                f'{sent}/{total} messages' + (f'  loop {loop}' if loop > 1 else ''))
        self.stream.write(('\r' + text) if self.tty else text + '\n')
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write('\n')
            self.stream.flush()


class ReplayNode(Node):
    """Publishers for the playlist's topics (and /clock)."""

    def __init__(self, playlist: Playlist, opts: ReplayOptions, classes: dict) -> None:
        super().__init__('replay')
        self.playlist = playlist
        self.opts = opts
        self.pubs = {}
        for name, topic in playlist.topics.items():
            self.pubs[name] = self.create_publisher(classes[name], name,
                                                    to_rclpy_qos(topic.qos))
        self.clock_pub = None
        if opts.clock_hz is not None:
            from rosgraph_msgs.msg import Clock

            self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC,
                                                   to_rclpy_qos(playlist.clock_qos))

    def matched(self) -> int:
        pubs = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])
        return sum(p.get_subscription_count() for p in pubs)

    def wait_for_subscribers(self, n: int, timeout: float) -> None:
        if n <= 0:
            return
        deadline = time.monotonic() + timeout
        while self.matched() < n:
            if not rclpy.ok(context=self.context):
                raise KeyboardInterrupt
            if time.monotonic() > deadline:
                raise TimeoutError(f'only {self.matched()} of {n} subscriptions matched on '
                                   f'the played topics after {timeout:g} s')
            time.sleep(0.02)
        self.get_logger().info(f'{self.matched()} subscriptions matched; playing')

    def publish_clock(self, bag_ns: int) -> None:
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock

        msg = Clock()
        msg.clock = Time(sec=bag_ns // 1_000_000_000, nanosec=bag_ns % 1_000_000_000)
        self.clock_pub.publish(msg)

    def play_once(self, progress: Progress, loop: int) -> int:
        """Publish every message at its time; returns the number sent."""
        pl, rate = self.playlist, self.opts.rate
        msgs = pl.messages
        clock_period = 1.0 / self.opts.clock_hz if self.clock_pub else None
        wall0 = time.monotonic()
        next_clock = wall0 if clock_period else float('inf')
        j = 0
        sent = 0
        end_wall = wall0 + (pl.end_ns - pl.start_ns) / 1e9 / rate
        pubs = self.pubs
        while True:
            if j < len(msgs):
                log_ns, topic, data = msgs[j]
                next_msg = wall0 + (log_ns - pl.start_ns) / 1e9 / rate
            else:
                next_msg = float('inf')
                if not clock_period or next_clock > end_wall:
                    break
            target = min(next_msg, next_clock)
            now = time.monotonic()
            if target > now:
                time.sleep(min(target - now, 0.1))
                if not rclpy.ok(context=self.context):
                    raise KeyboardInterrupt
                continue
            if next_clock <= next_msg:
                bag_ns = pl.start_ns + int(round((next_clock - wall0) * rate * 1e9))
                self.publish_clock(min(bag_ns, pl.end_ns))
                next_clock += clock_period
            else:
                pubs[topic].publish(data)
                sent += 1
                j += 1
            progress.update((time.monotonic() - wall0) * rate, sent, len(msgs), loop)
        progress.update(pl.duration_s, sent, len(msgs), loop, force=True)
        return sent

    def flush(self, timeout: float = 5.0) -> None:
        """Wait until reliable subscribers acknowledged everything, ``timeout`` s at most in
        all (best effort)."""
        from auv_sim.graph.lockstep_node import wait_for_acknowledgements

        try:
            wait_for_acknowledgements(
                list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else []),
                timeout)
        except Exception:  # noqa: BLE001 - not supported by every rmw
            pass


def run(playlist: Playlist, opts: ReplayOptions, domain_id: int) -> int:
    """Publish the playlist (the process environment is set already). Returns an exit code."""
    classes = {name: message_class(t.msgtype) for name, t in playlist.topics.items()}
    if opts.clock_hz is not None:
        message_class(CLOCK_TYPE)
    rclpy.init(args=['replay'] + list(opts.ros_args), domain_id=domain_id)
    node = None
    rc = EXIT_OK
    progress = Progress(opts.progress, playlist.duration_s)
    try:
        node = ReplayNode(playlist, opts, classes)
        log = node.get_logger()
        log.info(f'replaying {len(playlist.messages)} messages on {len(playlist.topics)} '
                 f'topics, {playlist.duration_s:.3f} s of bag time at rate {opts.rate:g} '
                 f'(ROS_DOMAIN_ID {domain_id})')
        node.wait_for_subscribers(opts.wait_for_subscribers, opts.wait_timeout)
        loop = 1
        while True:
            sent = node.play_once(progress, loop)
            if not opts.loop:
                break
            loop += 1
        node.flush()
        progress.close()
        log.info(f'replay done: {sent} messages')
    except TimeoutError as err:
        progress.close()
        print(f'auv-etc replay: {err}', file=sys.stderr)
        rc = EXIT_FAIL
    except (KeyboardInterrupt, ExternalShutdownException):
        progress.close()
        rc = EXIT_INTERRUPTED
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


def main(args: list[str] | None = None) -> int:
    """``auv-etc replay`` and the console script ``replay``: ``replay BAG [options]
    [--ros-args ...]``. Options, bag and environment first (exit 2 on bad input, before
    any ROS context), then the playback."""
    argv = sys.argv[1:] if args is None else list(args)
    try:
        opts = parse_options(argv)
    except SystemExit as exc:  # argparse: --help (0) or usage error (2)
        return int(exc.code or 0)
    except ReplayError as err:
        print(f'auv-etc replay: {err}', file=sys.stderr)
        return EXIT_USAGE
    try:
        playlist = load_playlist(opts)
        domain = configure_environment(opts)
        if playlist.note:
            print(f'auv-etc replay: {playlist.note}', file=sys.stderr)
        return run(playlist, opts, domain)
    except ReplayError as err:
        print(f'auv-etc replay: {err}', file=sys.stderr)
        return EXIT_USAGE


if __name__ == '__main__':
    sys.exit(main())
