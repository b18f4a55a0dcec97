"""Recorder node: every configured topic, raw, into a rosbag2/MCAP bag (:mod:`auv_sim.bags.bag`).

Parameters (``--ros-args -p name:=value`` or ``--params-file``):

``topics`` (string[])
    Absolute topic names to record.
``types`` (string[], optional)
    Their types, same order (``nav_msgs/msg/Odometry``). When empty, each type is taken
    from the graph once a publisher of the topic appears.
``output`` (string)
    Bag directory to create (must not exist, or be empty). Default ``bag_<unix time>``.
``scenario`` (string, optional)
    The run's scenario as ``scenario_to_dict`` JSON (the launcher and the launch file pass
    it): written into the bag as the MCAP Metadata record ``auv_etc`` (key ``scenario``)
    as soon as the bag is opened, before the first chunk, so that every bag, even one
    recovered after a kill, says which run it holds (``auv-etc report`` needs no
    ``--scenario``).
``exclude_regex`` (string, optional)
    Topics whose name this regular expression matches anywhere (``re.search``, as
    ``ros2 bag record --exclude-regex`` applies ``std::regex_search``) are left out: the
    node does not subscribe to them.
``qos_depth`` (int, 1000)
    KEEP_LAST depth of the RELIABLE, VOLATILE subscriptions (doc/explanation/design.md).
``min_publishers`` (int, 1)
    Ready when every subscription has matched at least this many publishers.
``status_subscribers`` (int, 0)
    ... and the status publisher has matched at least this many subscriptions.
``drain_quiet`` (double, 0.5) / ``drain_max`` (double, 10.0)
    On SIGINT/SIGTERM: keep taking messages until none arrived for ``drain_quiet`` s
    (at most ``drain_max`` s), or until every publisher has left and a pass over the
    queues found nothing more (the launcher's clean stop), then close the bag.
``chunk_size`` (int, 4 MiB)
    MCAP chunking (zstd at mcap's level 3: on a 400 s formation_etc bag, 211 MB of
    records, 23.1 MB of chunks for 0.4 s of CPU; level 6 saved 2.3 MB for 0.8 s more).
    Message indexes stay on (see :class:`auv_sim.bags.bag.BagWriter`).
``executor`` (string, ``poll``)
    ``poll`` (default): every ``poll_period`` s take everything queued on every
    subscription, then sleep; the recorder is not on the lockstep's critical path, and
    sleeping instead of waiting on a wait set spares the ~20 thread wake-ups a step that
    an executor needs (one per message). ``events`` (rclpy's C++ EventsExecutor) or
    ``single`` (rclpy's SingleThreadedExecutor) wake on every message.
``poll_period`` (double, 0.005)
    s, for ``executor: poll``. Messages wait in the subscriptions' queues meanwhile
    (depth ``qos_depth``: the launcher gives 100000, i.e. many seconds of a run).
``progress_topics`` (string[], optional) / ``dt`` (double, s, 0) / ``status_period``
    (double, 0.01 s)
    Topics published once every step with stamps ``k * dt``. When given (and ``dt`` > 0),
    the recorder publishes its progress on ``/sim/recorder/status`` every
    ``status_period`` s (``poll`` executor): ``step`` = the last step that every one of
    them has reached in the bag. The plant uses it to stay at most a bounded number of
    steps ahead of the recorder (``recorder_max_lag``), so that no writer's KEEP_LAST
    history ever moves past a sample the recorder has not taken.
``scheduling`` (string, ``normal``)
    ``idle``: the whole process (every DDS thread) runs under SCHED_IDLE, i.e. on the CPU
    time the lockstep leaves; its reception threads then wake once for several messages
    instead of once each. Safe only with the progress status above (the launcher sets
    both). ``batch``: SCHED_BATCH (:func:`auv_sim.graph.ros_env.set_process_scheduling`).

Readiness (the start rule of doc/explanation/lockstep.md): once every subscription exists
and has matched ``min_publishers`` publishers (and the status publisher ``status_subscribers``
subscriptions), the node publishes one ``sensor_msgs/JointState`` on
``/sim/recorder/status`` with ``name = [step, topics]``, ``position = [-1, n_topics]``,
and logs ``recorder ready``. The launcher waits for either. Progress statuses have the
same layout with ``step`` >= 0 (header stamp ``step * dt``).

``publication_counters`` (string[], optional)
    ``'<topic> <status topic> <index>'`` each: a topic whose header stamp is the time of its
    data rather than of its publication (an acoustic delivery, stamped with its sample
    step), and the publisher's status whose ``position[index]`` counts the topic's
    messages published up to each step (:func:`auv_sim.graph_plan.publication_counters`).

Log time = the simulated time at which a message was published (its step), as rosbag2's
is the time it was received. A topic published every step, or at its events, is stamped
with that step: its header stamp, read straight from the raw CDR (bytes 4..11:
``Header.stamp`` or ``Clock.clock``), is its log time. A topic of ``publication_counters``
keeps its stamp (what the message means) and is logged at the step its publisher's status
first counts it (:class:`auv_sim.graph.publication_steps.PublicationSteps`), so that the
bag keeps cause before effect: a delivery sits at its arrival, not at its sample time 3.5 s
earlier. With ``scenario`` the bag's ``auv_etc`` metadata says so (``log_time: publication
step``, :data:`auv_sim.bags.bag.LOG_TIME_METADATA`); bags recorded before lack the key,
and their log times are header stamps. The offered QoS and RIHS01 type hash of each topic
come from ``get_publishers_info_by_topic`` when the first message of the topic is written
(or at close for topics that got none).

SIGINT/SIGTERM/SIGHUP, or the death of the launcher that started it
(:mod:`auv_sim.graph.lifeline`): rclpy's own signal handlers are off (they would shut the
context down before the drain); ours set a flag, the spin loop drains and the bag is closed
with its summary and metadata.yaml. A second signal skips the drain (one within a second of
the first does not: one Ctrl-C under ``ros2 launch`` without a tty delivers two).
``kill -9`` leaves a bag without summary or metadata; every closed chunk is on disk and
:func:`auv_sim.bags.bag.open_bag` recovers it. The signal flag and the ``poll`` executor:
:mod:`auv_sim.graph.recorder_spin`.
"""
from __future__ import annotations

import json
import re
import signal
import struct
import sys
import time
from typing import NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from auv_sim.bags import cdr
from auv_sim.bags.bag import (LOG_TIME_METADATA, LOG_TIME_PUBLICATION, LOG_TIME_RECEIVE,
                              SCENARIO_METADATA, BagError, BagWriter, QosProfile, normalize_type)
from auv_sim.graph import lifeline
from auv_sim.graph.lockstep_node import BAD_PARAMETERS, exit_process, init_ros, log_scheduling
# the log times of counted topics: part of this module's API too
from auv_sim.graph.publication_steps import PublicationSteps, parse_publication_counters
from auv_sim.graph.recorder_spin import Stop, make_executor
from auv_sim.graph.ros_env import SCHEDULING_POLICIES, set_process_scheduling

STATUS_TOPIC = '/sim/recorder/status'
_STAMP = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
#: Where the stamp is (bytes into the CDR, after the 4-byte encapsulation) when not at 4:
#: an array of stamped messages, at its first element's header.
_STAMP_OFFSET = {'visualization_msgs/msg/MarkerArray': 8}


def _import_type(msgtype: str):
    pkg, sub, name = normalize_type(msgtype).split('/')
    try:
        module = __import__(f'{pkg}.{sub}', fromlist=[name])
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise BagError(f'unknown message type {msgtype!r}: no Python module for it') from err


def _duration(value) -> tuple[int, int]:
    ns = int(getattr(value, 'nanoseconds', value))
    return ns // 1_000_000_000, ns % 1_000_000_000


def offered_qos(profile) -> QosProfile:
    """rclpy QoSProfile (as publishers offer it) -> rosbag2 v9 profile."""
    def name(policy):
        return policy.name.lower() if hasattr(policy, 'name') else str(policy).lower()

    return QosProfile(
        history=name(profile.history), depth=int(profile.depth),
        reliability=name(profile.reliability), durability=name(profile.durability),
        deadline=_duration(profile.deadline), lifespan=_duration(profile.lifespan),
        liveliness=name(profile.liveliness),
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class Recorder(Node):
    """Raw subscriptions on the configured topics, written to one bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        topics = self.declare_parameter('topics', ['']).value
        types = self.declare_parameter('types', ['']).value
        output = self.declare_parameter('output', '').value
        scenario = self.declare_parameter('scenario', '').value
        self.qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.declare_parameter('qos_depth', 1000).value,
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.min_publishers = self.declare_parameter('min_publishers', 1).value
        self.status_subscribers = self.declare_parameter('status_subscribers', 0).value
        self.drain_quiet = self.declare_parameter('drain_quiet', 0.5).value
        self.drain_max = self.declare_parameter('drain_max', 10.0).value
        chunk_size = self.declare_parameter('chunk_size', 4 * 2**20).value
        self.executor_kind = self.declare_parameter('executor', 'poll').value
        self.poll_period = float(self.declare_parameter('poll_period', 0.005).value)
        progress = [t for t in self.declare_parameter('progress_topics', ['']).value if t]
        self.dt_ns = round(float(self.declare_parameter('dt', 0.0).value) * 1e9)
        self.status_period = float(self.declare_parameter('status_period', 0.01).value)
        counters = parse_publication_counters(
            self.declare_parameter('publication_counters', ['']).value)
        self.scheduling = self.declare_parameter('scheduling', 'normal').value
        self.log_time = self.declare_parameter('log_time', 'stamp').value
        if self.log_time not in ('stamp', 'receive'):
            raise BagError(f'recorder: parameter log_time={self.log_time!r}: stamp (the '
                           'lockstep graph: the publication step) or receive (free mode: '
                           'the time it was received, on the ROS clock)')
        if self.log_time == 'receive' and (counters or progress):
            raise BagError('recorder: log_time receive takes no publication_counters and no '
                           'progress_topics (lockstep only)')
        if self.scheduling not in SCHEDULING_POLICIES:
            raise BagError(f'recorder: parameter scheduling={self.scheduling!r}: one of '
                           f'{", ".join(SCHEDULING_POLICIES)}')
        self.topics = [t for t in topics if t]
        if not self.topics:
            raise BagError('recorder: parameter "topics" is empty')
        bad = [t for t in self.topics if not t.startswith('/')]
        if bad:
            raise BagError(f'recorder: topics must be absolute names: {bad}')
        types = [t for t in types if t]
        if types and len(types) != len(self.topics):
            raise BagError(f'recorder: {len(types)} types for {len(self.topics)} topics')
        exclude = self.declare_parameter('exclude_regex', '').value
        if exclude:
            try:
                rx = re.compile(exclude)
            except re.error as err:
                raise BagError(f'recorder: exclude_regex {exclude!r}: {err}') from err
            keep = [i for i, t in enumerate(self.topics) if not rx.search(t)]
            types = [types[i] for i in keep] if types else types
            self.topics = [self.topics[i] for i in keep]
            if not self.topics:
                raise BagError(f'recorder: exclude_regex {exclude!r} leaves no topic')
        self.types: dict[str, str] = {}
        for topic, msgtype in zip(self.topics, types):
            self.types[topic] = normalize_type(msgtype)
        unknown = [t for t in progress if t not in self.topics]
        if unknown:
            raise BagError(f'recorder: progress_topics not among the topics: {unknown}')
        unknown = [t for t, (status, _) in counters.items()
                   if t in self.topics and status not in self.topics]
        if unknown:
            raise BagError(f'recorder: publication_counters: the status topics of {unknown} '
                           'are not recorded')
        if counters and self.dt_ns <= 0:
            raise BagError('recorder: publication_counters need the step, parameter dt > 0')
        # topic -> PublicationSteps; status topic -> [(index, PublicationSteps)]
        self.publication = {}
        self.counting = {}
        for topic, (status, index) in counters.items():
            if topic in self.topics:
                steps = PublicationSteps(topic, self._writer_for(topic))
                self.publication[topic] = steps
                self.counting.setdefault(status, []).append((index, steps))
        # last stamp (ns) written per progress topic; the step reached is their minimum
        self.progress_stamps = dict.fromkeys(progress, -1) if self.dt_ns > 0 else {}
        self.progress_step = -1
        self._next_status = 0.0
        if scenario:
            try:
                if not isinstance(json.loads(scenario), dict):
                    raise ValueError('not a JSON object')
            except ValueError as err:
                raise BagError(f'recorder: parameter scenario: not the JSON of a scenario '
                               f'({err})') from err
        output = output or f'bag_{int(time.time())}'
        self.bag = BagWriter(output, chunk_size=chunk_size)
        if scenario:
            name, key = SCENARIO_METADATA
            self.bag.add_metadata(name, {key: scenario, LOG_TIME_METADATA[1]: (
                LOG_TIME_PUBLICATION if self.log_time == 'stamp' else LOG_TIME_RECEIVE)})
        self._cids: dict[str, int] = {}
        self.subs = {}
        self.last_message = time.monotonic()
        self.ready = False
        self.status_pub = None
        from sensor_msgs.msg import JointState

        self._joint_state = JointState
        self.status_pub = self.create_publisher(JointState, STATUS_TOPIC, self.qos)
        for topic in self.topics:
            if topic in self.types:
                self._subscribe(topic)
        self.timer = self.create_timer(0.05, self._tick)
        self.get_logger().info(f'recording {len(self.topics)} topics to {self.bag.path}')

    # -- subscriptions ------------------------------------------------------------------
    def _subscribe(self, topic: str) -> None:
        msg_class = _import_type(self.types[topic])
        self.subs[topic] = self.create_subscription(
            msg_class, topic, self._callback_for(topic), self.qos, raw=True)

    def _writer_for(self, topic: str):
        """``write(data, log_time_ns)`` of one topic into the bag."""
        def write_at(data, log_time: int) -> None:
            cid = self._cids.get(topic)
            if cid is None:
                cid = self._add_channel(topic)
            self.bag.write(cid, log_time, data)
        return write_at

    def _callback_for(self, topic: str):
        steps = self.publication.get(topic)
        if steps is not None:
            return steps.message
        callback = self._stamped_callback(topic)
        counting = self.counting.get(topic)
        if counting is not None:
            decode = cdr.joint_state_position_decoder()
            base = callback

            def callback(data: bytes) -> int:
                stamp = base(data)
                position = decode(data)
                for index, counted in counting:
                    counted.status(stamp, int(position[2 + index]))
                return stamp
        if topic not in self.progress_stamps:
            return callback
        progress = self.progress_stamps

        def progress_callback(data: bytes) -> None:
            progress[topic] = callback(data)

        return progress_callback

    def _stamped_callback(self, topic: str):
        """Write each message at its header stamp (= its publication step); returns it.
        A message with no header of its own (visualization_msgs/MarkerArray) is written at
        its first element's (the plant stamps every marker of a step alike): its header
        follows the sequence's 4-byte length."""
        write = self.bag.write
        little = _STAMP.unpack_from
        big = _STAMP_BE.unpack_from
        cids = self._cids
        node = self
        at = _STAMP_OFFSET.get(self.types[topic], 4)
        if self.log_time == 'receive':
            now = self.get_clock().now

            def received(data: bytes) -> int:
                cid = cids.get(topic)
                if cid is None:
                    cid = node._add_channel(topic)
                write(cid, now().nanoseconds, data)
                sec, nsec = (little if data[1] & 1 else big)(data, at)
                return sec * 1_000_000_000 + nsec
            return received

        def callback(data: bytes) -> int:
            cid = cids.get(topic)
            if cid is None:
                cid = node._add_channel(topic)
            sec, nsec = (little if data[1] & 1 else big)(data, at)
            stamp = sec * 1_000_000_000 + nsec
            write(cid, stamp, data)
            return stamp

        return callback

    def publish_progress(self) -> None:
        """Status with the last step that every progress topic has reached (if it moved
        on; at most every ``status_period`` s)."""
        if not self.ready or not self.progress_stamps:
            return
        now = time.monotonic()
        if now < self._next_status:
            return
        self._next_status = now + self.status_period
        stamp = min(self.progress_stamps.values())
        if stamp < 0:
            return
        step = (stamp + self.dt_ns // 2) // self.dt_ns
        if step == self.progress_step:
            return
        self.progress_step = step
        msg = self._joint_state()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.name = ['step', 'topics']
        msg.position = [float(step), float(len(self.topics))]
        self.status_pub.publish(msg)

    def _add_channel(self, topic: str) -> int:
        """Add the topic to the bag with its publishers' offered QoS and type hash."""
        infos = [i for i in self.get_publishers_info_by_topic(topic)
                 if normalize_type(i.topic_type) == self.types[topic]]
        qos = []
        for info in infos:
            profile = offered_qos(info.qos_profile)
            if profile not in qos:
                qos.append(profile)
        type_hash = None
        for info in infos:
            h = info.topic_type_hash
            if getattr(h, 'version', -1) == 1:
                type_hash = str(h)
                break
        cid = self.bag.add_topic(topic, self.types[topic], offered_qos_profiles=qos,
                                 type_hash=type_hash)
        self._cids[topic] = cid
        return cid

    def writers_gone(self) -> bool:
        """No subscription has a matched publisher (any more)."""
        return all(s.get_publisher_count() == 0 for s in self.subs.values())

    def _tick(self) -> None:
        if len(self.subs) < len(self.topics):
            graph = dict(self.get_topic_names_and_types())
            for topic in self.topics:
                if topic not in self.subs and graph.get(topic):
                    self.types[topic] = normalize_type(graph[topic][0])
                    self._subscribe(topic)
        if self.ready or len(self.subs) < len(self.topics):
            return
        if any(s.get_publisher_count() < self.min_publishers for s in self.subs.values()):
            return
        if self.status_pub.get_subscription_count() < self.status_subscribers:
            return
        self.ready = True
        msg = self._joint_state()
        msg.name = ['step', 'topics']
        msg.position = [-1.0, float(len(self.topics))]
        self.status_pub.publish(msg)
        self.get_logger().info('recorder ready: %d topics subscribed and matched'
                               % len(self.topics))

    # -- end ----------------------------------------------------------------------------
    def close_bag(self) -> None:
        """Add topics that never got a message, write summary and metadata.yaml."""
        for steps in self.publication.values():
            late = steps.flush(self.dt_ns)
            if late:
                self.get_logger().warning(
                    f'{steps.topic}: {late} message(s) that no status counted (the run '
                    'ended first) logged at the earliest step they can have been published')
        for topic in self.topics:
            if topic not in self._cids and topic in self.types:
                try:
                    self._add_channel(topic)
                except Exception as err:  # noqa: BLE001 - graph gone: defaults
                    self.get_logger().warning(f'{topic}: publisher info unavailable ({err})')
                    self._cids[topic] = self.bag.add_topic(topic, self.types[topic])
        self.bag.close()
        counts = self.bag.counts()
        self.get_logger().info(
            f'bag closed: {self.bag.path} ({sum(counts.values())} messages on '
            f'{len(counts)} topics)')


def main(args=None) -> NoReturn:
    """The ``recorder`` executable: records the run into its bag until SIGINT, SIGTERM,
    SIGHUP or the launcher's death, then drains what is still queued and closes the bag."""
    stop = Stop()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, stop)
    launcher = lifeline.install()
    init_ros(args)
    node = None
    code = 0
    try:
        node = Recorder()
        log_scheduling(node, set_process_scheduling(node.scheduling))
        executor = make_executor(node.executor_kind, node)
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if launcher.gone():
                node.get_logger().warning(f'the launcher (pid {launcher.pid}) is gone: '
                                          'closing the bag with what it has')
                stop(signal.SIGHUP, None)
        if stop.count == 1:
            # drain what is in flight, until quiet
            # (quiet = the bag's message count unchanged; no clock read per message),
            # or until a pass that began with every writer gone took nothing: no more can
            # come (a clean stop: the other nodes exited once we had acknowledged all)
            node.last_message = time.monotonic()
            seen = node.bag.message_count
            deadline = time.monotonic() + node.drain_max
            while (rclpy.ok() and stop.count == 1 and time.monotonic() < deadline
                   and time.monotonic() - node.last_message < node.drain_quiet):
                writers_gone = node.writers_gone()
                executor.spin_once(timeout_sec=0.05)
                count = node.bag.message_count
                if count != seen:
                    seen = count
                    node.last_message = time.monotonic()
                elif writers_gone:
                    break
        if stop.count > 1:
            node.get_logger().warning('second signal: drain skipped')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as err:
        print(f'recorder: {err}', file=sys.stderr)
        code = 2
    except BAD_PARAMETERS as err:
        print(f'error: {type(err).__name__}: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            try:
                node.close_bag()
            except BagError as err:
                print(f'recorder: {err}', file=sys.stderr)
                code = code or 1
            node.destroy_node()
        rclpy.try_shutdown()
    exit_process(code)


if __name__ == '__main__':
    sys.exit(main())
