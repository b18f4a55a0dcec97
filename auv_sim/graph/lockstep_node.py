"""Runtime shared by the graph's nodes: QoS, step stamps, startup matching, a fast spinner.

The lockstep protocol (doc/explanation/lockstep.md) lives in the nodes; this module gives them

- :data:`QOS`: RELIABLE, VOLATILE, KEEP_LAST 1000 for every topic of the run;
- :func:`stamp_of` / :func:`step_of`: step k <-> header stamp ``k * dt_ns`` ns;
- :class:`LockstepNode`: a ``Node`` that reads the scenario parameters, creates its
  publishers and subscriptions from the topic plan (:mod:`auv_sim.graph.ros_params`), and
  announces itself (status ``step = -1``) once every one of them has matched the planned
  number of peers;
- :class:`FastSpinner`: an executor loop over one reusable rcl wait set. It takes every
  ready message and calls the subscription's callback directly; no tasks, no generators.
  ``rclpy.spin`` works with these nodes too (callbacks are ordinary), only slower. The
  composed mode spins all nodes of a run on one FastSpinner.
"""
from __future__ import annotations

import dataclasses
import os
import re
import signal
import sys
import time
from typing import NoReturn

import rclpy
import rclpy.duration
import rclpy.signals
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerGuardCondition

from sensor_msgs.msg import JointState

from auv_sim.bags import cdr

from auv_sim.graph import free_node, lifeline, ros_params

from auv_sim import graph_plan
from auv_sim.graph.ros_env import SCHEDULING_POLICIES, set_process_scheduling
from auv_sim.scenario import AuvEtcError

#: The QoS of every topic of the graph: reliable, volatile, keep last
#: :data:`~auv_sim.graph_plan.QOS_DEPTH`.
QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=graph_plan.QOS_DEPTH,
)

#: How long a finished node waits for its last messages to be acknowledged, s.
ACK_TIMEOUT = 10.0
#: Until it has announced itself, a node wakes every STARTUP_POLL s to look at its
#: matching, in a graph of up to STARTUP_POLL_PROCESSES processes; in a larger one
#: proportionally less often (:func:`startup_poll`), so that the graph's wake-ups stay
#: about 1000 a second: at 10 ms, 104 processes (50 followers) woke 10,400 times a
#: second, each counting its matches, and took the CPU their discovery needed (300
#: runnable threads, no participant discovered in 5 minutes).
STARTUP_POLL = 0.01
STARTUP_POLL_PROCESSES = 10


def startup_poll(processes: int) -> float:
    """Seconds between two looks at its matching for a node of a graph of
    ``processes`` processes that has not announced itself yet."""
    return STARTUP_POLL * max(1.0, processes / STARTUP_POLL_PROCESSES)


def stamp_of(k: int, dt_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of step k's stamp ``k * dt_ns`` ns."""
    return divmod(k * dt_ns, 1_000_000_000)


def step_of(sec: int, nsec: int, dt_ns: int) -> int:
    """Step index of a stamp written by :func:`stamp_of`."""
    return (sec * 1_000_000_000 + nsec + dt_ns // 2) // dt_ns


class LockstepNode(Node):
    """Base of the plant, controller, broadcaster and guidance nodes.

    Parameters (``ros__parameters``, from :func:`auv_sim.graph.ros_params.node_parameters`):
    ``scenario`` (the JSON text of the scenario tree, a preset name or a scenario file's
    path: :func:`auv_sim.graph.ros_params.scenario_parameter`), ``recording`` (bool: a
    recorder is part of the graph, so every publisher also waits for it), ``vehicle``
    (controller, guidance),
    ``scheduling`` (``normal`` | ``batch`` | ``idle``: Linux policy of the node's process,
    applied by :func:`run_node`; the launcher gives ``batch``, see
    :func:`auv_sim.graph.ros_env.set_process_scheduling`), ``recorder_exclude_regex`` (the
    recorder's ``exclude_regex``: its publishers do not wait for the recorder there).
    """

    #: Role in the topic plan; subclasses set it.
    role = ''
    #: Whether the role has a free-running driver (``mode: free``).
    free_capable = False

    def __init__(self, default_name: str, **kwargs) -> None:
        super().__init__(default_name, **kwargs)
        self.declare_parameter('scenario', '')
        self.declare_parameter('recording', True)
        self.declare_parameter('vehicle', '')
        self.declare_parameter('scheduling', 'normal')
        self.mode = self.declare_parameter('mode', 'lockstep').value
        if self.mode not in free_node.MODES:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter mode={self.mode!r}: one of '
                f'{", ".join(free_node.MODES)}')
        self.free = self.mode == 'free'
        # free mode's own, declared in both modes so that every node lists them alike
        depth = self.declare_parameter('history_depth', 0).value
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter history_depth={depth!r}: a whole '
                f'number >= 0 (0: each profile\'s own depth)')
        lossless = self.declare_parameter('lossless_inputs', False).value
        if not isinstance(lossless, bool):
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter lossless_inputs={lossless!r}: true '
                f'or false')
        announce = self.declare_parameter('announce', False).value
        if self.free and not self.free_capable:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter mode=\'free\': this node runs in lockstep '
                f'only (free mode: plant, controller, follower_guidance, leader_broadcaster, '
                f'acoustic_channel)')
        self.scenario = ros_params.scenario_parameter(self.get_parameter('scenario').value,
                                                      self.get_name())
        self.recording = bool(self.get_parameter('recording').value)
        self.vehicle = self.get_parameter('vehicle').value
        self.scheduling = self.get_parameter('scheduling').value
        if self.scheduling not in SCHEDULING_POLICIES:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter scheduling={self.scheduling!r}: one of '
                f'{", ".join(SCHEDULING_POLICIES)}')
        self.dt_ns = graph_plan.dt_ns(self.scenario)
        self.n_steps = self.scenario.steps
        self.plan_name = graph_plan.plan_node_name(self.role, self.vehicle)
        self._plan = graph_plan.topic_plan(self.scenario, self.recording, free=self.free)
        self.startup_poll = startup_poll(
            len(graph_plan.graph_nodes(self.scenario, self.recording)))
        # the recorder does not subscribe to topics it excludes: expect one peer less there
        excluded = self.declare_parameter('recorder_exclude_regex', '').value
        if excluded:
            rx = re.compile(excluded)
            self._plan = {t: dataclasses.replace(spec, subscribers=tuple(
                s for s in spec.subscribers if s != 'recorder'))
                if rx.search(t) else spec for t, spec in self._plan.items()}
        self._pubs = []       # (publisher, expected subscriptions)
        self._subs = []       # (subscription, expected publishers)
        self.announced = False
        self.steps_done = False   # acted on step N
        self.finished = False     # wants its spinner to stop (the plant, after step N)
        self.status_pub = None
        self._status_msg = None
        if self.free:
            # no steps to finish: stopping it is its normal end (exit 0, last
            # acknowledgements awaited as after step N)
            self.announced = self.steps_done = True
            # with announce (auv-etc run --free): a status of step -1 once every topic
            # of its plan matched, which the plant waits for before step 0
            if announce:
                self._announce_timer = self.create_timer(STARTUP_POLL, self._free_announce)
                self._announce_since = time.perf_counter()

    def _free_announce(self) -> None:
        if self.status_pub is None or not self.matched():
            if self._announce_since is not None and \
                    time.perf_counter() - self._announce_since > 5.0:
                self._announce_since = None
                self.get_logger().warn('not announced yet: still waiting for '
                                       + '; '.join(self.unmatched()))
            return
        self._announce_timer.cancel()
        self.destroy_timer(self._announce_timer)
        self.on_matched()

    def bind_vehicle(self, vehicle: str | None, allowed) -> str:
        """The vehicle this node serves: ``vehicle`` when given (composed mode), else the
        ``vehicle`` parameter; it must be one of ``allowed`` (names)."""
        if vehicle is not None:
            self.vehicle = vehicle
            self.plan_name = graph_plan.plan_node_name(self.role, vehicle)
        allowed = list(allowed)
        if self.vehicle not in allowed:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter vehicle={self.vehicle!r} is not one of '
                f'{allowed}')
        return self.vehicle

    def step_done(self, k: int) -> None:
        """Step k acted on: wait for k + 1 next, or finish after step N."""
        self.k = k + 1
        if k >= self.n_steps:
            self.finish()

    # -- entities --------------------------------------------------------------
    def plan_pub(self, topic: str, msg_type, free_qos=None):
        """The publisher of ``topic`` (lockstep: as the topic plan has it; free: with
        ``free_qos``, default :data:`auv_sim.graph.free_node.STREAM_QOS`)."""
        if self.free:
            pub = self.create_publisher(msg_type, topic, free_node.history_depth(
                self, free_qos or free_node.STREAM_QOS))
            self._pubs.append((pub, self._planned(topic, 'publisher')))
            return pub
        spec = self._plan[topic]
        if spec.publisher != self.plan_name:
            raise ros_params.GraphConfigError(f'{self.plan_name} does not publish {topic}')
        pub = self.create_publisher(msg_type, topic, QOS)
        self._pubs.append((pub, len(spec.subscribers)))
        return pub

    def plan_sub(self, topic: str, msg_type, callback, free_qos=None):
        """Raw subscription: ``callback(serialized bytes)`` (decode with auv_sim.bags.cdr);
        free: with ``free_qos`` (default :data:`auv_sim.graph.free_node.STREAM_QOS`)."""
        if self.free:
            sub = self.create_subscription(msg_type, topic, callback, free_node.reader_qos(
                self, free_qos or free_node.STREAM_QOS), raw=True)
            self._subs.append((sub, self._planned(topic, 'subscriber')))
            return sub
        spec = self._plan[topic]
        if self.plan_name not in spec.subscribers:
            raise ros_params.GraphConfigError(f'{self.plan_name} does not subscribe {topic}')
        sub = self.create_subscription(msg_type, topic, callback, QOS, raw=True)
        self._subs.append((sub, 1))
        return sub

    def _planned(self, topic: str, end: str) -> int:
        """Free mode: the peers the topic plan gives this node's ``end`` of ``topic``
        (subscriptions of its publisher, publishers of its subscription), or 0 for a
        topic of no plan (a remapped one, the optional wrench): what :meth:`matched`
        waits for when a free node is asked to wait for its peers (the plant of
        ``auv-etc run --free``)."""
        spec = self._plan.get(topic)
        if spec is None:
            return 0
        if end == 'publisher':
            return len(spec.subscribers) if spec.publisher == self.plan_name else 0
        return 1 if self.plan_name in spec.subscribers else 0

    def make_status(self, names) -> None:
        """Status publisher ``/sim/<node>/status`` with the layout ``names``."""
        self.status_pub = self.plan_pub(graph_plan.status_topic(self.plan_name), JointState)
        self._status_enc = cdr.JointStateEncoder(names)
        self._status_len = len(names)

    def publish_status(self, k: int, values, stamp=None) -> None:
        """Publish the status of step k; ``values`` follow the layout after ``step``;
        ``stamp`` (sec, nanosec): free mode's, the sample's (lockstep: ``k * dt``)."""
        sec, nsec = stamp if stamp is not None else stamp_of(max(k, 0), self.dt_ns)
        self.status_pub.publish(self._status_enc.pack(sec, nsec, (float(k), *values)))

    # -- startup -----------------------------------------------------------------
    def matched(self) -> bool:
        for pub, expected in self._pubs:
            if pub.get_subscription_count() < expected:
                return False
        for sub, expected in self._subs:
            if sub.get_publisher_count() < expected:
                return False
        return True

    def unmatched(self) -> list[str]:
        out = []
        for pub, expected in self._pubs:
            n = pub.get_subscription_count()
            if n < expected:
                out.append(f'{pub.topic_name}: {n}/{expected} subscriptions')
        for sub, expected in self._subs:
            n = sub.get_publisher_count()
            if n < expected:
                out.append(f'{sub.topic_name}: {n}/{expected} publishers')
        return out

    def poll(self) -> None:
        """Called by the spinner on every wake-up and timeout (and by the callbacks): until
        matched, announce when matched; then
        :meth:`~auv_sim.graph.lockstep_node.LockstepNode.act` until step N is done."""
        if not self.announced:
            if self.matched():
                self.announced = True
                self.on_matched()
            return
        if not self.steps_done:
            self.act()

    def act(self) -> None:
        """Act on step ``self.k`` if everything it needs has arrived (subclasses)."""

    def wait_for(self):
        """The subscriptions the spinner sleeps on until one has a message; None: all.

        A node that lacks several inputs of its step names the one that comes last (e.g. a
        follower controller its reference, which its guidance sends after the plant sent
        the odometry): it is then woken once a step instead of once per input. Every
        subscription is still drained on every wake-up, so nothing is missed, and what it
        names must be something it still lacks, so the wait always ends.
        """
        return None

    def on_matched(self) -> None:
        """Default: announce with a status of step -1 (layout filled with zeros)."""
        self.publish_status(-1, [0.0] * (self._status_len - 1))
        self.get_logger().info(f'matched; announced step -1 (looked every '
                               f'{1e3 * self.startup_poll:.0f} ms)')

    def finish(self) -> None:
        """Step N done. Nodes other than the plant keep running until stopped, so that
        they still acknowledge the plant and answer late peers; see :meth:`flush`."""
        self.steps_done = True

    def flush(self, timeout: float = ACK_TIMEOUT) -> bool:
        """Wait until every matched subscriber (the recorder) acknowledged every message
        this node published, ``timeout`` s at most in all (:func:`wait_for_acknowledgements`).
        True when all did; else a warning names the topics that were not."""
        left = wait_for_acknowledgements([pub for pub, _ in self._pubs], timeout)
        if left:
            self.get_logger().warn(f'not every message was acknowledged within {timeout:g} s: '
                                   + ', '.join(left))
        return not left


def wait_for_acknowledgements(publishers, timeout: float) -> list[str]:
    """Wait until every reliable subscriber matched to each of ``publishers`` acknowledged
    every message, ``timeout`` s at most for them all; returns the topics that were not.

    One deadline for all: a reader whose process is gone without saying so (killed, or its
    participant's last announcement lost) stays matched for good, as the lease is infinite
    (config/fastdds_localhost.xml), and a timeout per publisher then added up: a guidance
    node with two such publishers waited 2 x 10 s after SIGINT, as long as launch gives a
    node before it sends SIGTERM (STOP_TIMEOUT)."""
    deadline = time.monotonic() + timeout
    left = []
    for pub in publishers:
        wait = rclpy.duration.Duration(seconds=max(0.0, deadline - time.monotonic()))
        if not pub.wait_for_all_acked(wait):
            left.append(pub.topic_name)
    return left


class StopRequested:
    """SIGINT / SIGTERM / SIGHUP set a flag that the spinner checks (at least every
    100 ms); so does the launcher's death (:class:`auv_sim.graph.lifeline.LauncherWatch`).

    rclpy's own handlers would shut the context down at once, and a publisher of a shut
    down context cannot wait for its last acknowledgements any more; so the nodes of this
    package install these instead (``rclpy.init(signal_handler_options=NO)``). SIGHUP is
    what a node gets when its parent dies (:mod:`auv_sim.graph.lifeline`).
    """

    flag = False
    signum = 0

    @classmethod
    def install(cls) -> None:
        def handler(signum, _frame):
            cls.flag = True
            cls.signum = signum
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, handler)


class FastSpinner:
    """One rcl wait set over every subscription of the given nodes.

    It sleeps on the subscriptions each node's ``wait_for()`` names (all of them for a
    node without it or before it has announced itself); on each wake-up it drains every
    subscription of every node (``take_message`` until empty), calling the callbacks,
    then calls ``node.poll()``. (Draining them all is cheaper than asking rcl which
    have a message: an empty take costs 0.4 us, a zero-timeout wait over 4 subscriptions
    86 us and over 256 180 us; measured in one process.) Stops when every node is
    ``finished`` (or ``until()`` is true), on SIGINT (raises KeyboardInterrupt, like
    ``rclpy.spin``), when the ``launcher`` watch says the launcher is gone (the same), or
    when the context shuts down (ExternalShutdownException).
    """

    def __init__(self, nodes, context=None, until=None, launcher=None) -> None:
        self.nodes = list(nodes)
        self.context = context if context is not None else self.nodes[0].context
        self.until = until
        self.launcher = launcher

    def spin(self) -> None:
        subs = [sub for node in self.nodes for sub in node.subscriptions]
        takes = [(sub.handle.take_message, sub.msg_type, sub.raw, sub.callback)
                 for sub in subs]
        sigint = SignalHandlerGuardCondition(context=self.context)
        try:
            wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, self.context.handle)
            nodes = self.nodes
            every = [(node, [sub.handle for sub in node.subscriptions],
                      getattr(node, 'wait_for', None)) for node in nodes]
            context = self.context
            add = wait_set.add_subscription
            done = self._done
            launcher_gone = self.launcher.gone if self.launcher is not None else bool
            startup_ns = int(1e9 * min(getattr(n, 'startup_poll', STARTUP_POLL)
                                       for n in nodes))
            while True:
                if done():
                    return
                wait_set.clear_entities()
                announced = True
                for node, handles, wait_for in every:
                    chosen = wait_for() if wait_for is not None and node.announced else None
                    if chosen is None:
                        for handle in handles:
                            add(handle)
                    else:
                        for sub in chosen:
                            add(sub.handle)
                    announced = announced and node.announced
                wait_set.add_guard_condition(sigint.handle)
                wait_set.wait(100_000_000 if announced else startup_ns)
                if StopRequested.flag:
                    raise KeyboardInterrupt
                if launcher_gone():
                    StopRequested.flag = True
                    raise KeyboardInterrupt
                if not context.ok():
                    raise ExternalShutdownException()
                for take, msg_type, raw, callback in takes:
                    while True:
                        got = take(msg_type, raw)
                        if got is None:
                            break
                        callback(got[0])
                for node in nodes:
                    node.poll()
        finally:
            sigint.destroy()

    def _done(self) -> bool:
        if self.until is not None:
            return self.until()
        return all(getattr(n, 'finished', False) for n in self.nodes)


def log_scheduling(node, warnings) -> None:
    """Log what :func:`auv_sim.graph.ros_env.set_process_scheduling` did for ``node``."""
    for warning in warnings:
        node.get_logger().warning(warning)
    if node.scheduling != 'normal' and not warnings:
        node.get_logger().info(f'scheduling: {node.scheduling} (every thread)')


def exit_process(code: int) -> NoReturn:
    """End the node's process now with ``code``, once its participant is gone and
    (recorder) its bag closed.

    What the interpreter would still do is tear down rclpy, Fast DDS and numpy, with
    nothing left to save: about 0.35 s of CPU a process, 1.1 s of wall time when the six
    computing nodes of formation_etc exit at once on 2 cores (their last one gone 0.19 s
    after the plant's last step instead of 1.6 s). No shared-memory segment is left
    behind: the participant removed its own when it was deleted.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


#: What a node's construction raises on bad parameters: ours (a scenario, a vehicle), and
#: rclpy's (a ``-p`` value of another type than the declared one). Exit 2, one line.
BAD_PARAMETERS = (AuvEtcError, ParameterException)


def init_ros(args=None) -> None:
    """``rclpy.init`` without rclpy's signal handlers; a command line that rcl refuses (a
    ``-p`` value it cannot read as YAML, such as JSON text) ends the process with exit 2
    and one line, not a traceback."""
    try:
        rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except _rclpy.RCLError as exc:
        print(f'error: the ROS arguments: {exc}'.split(', at /')[0] + ' (rcl reads a -p '
              'value as YAML: JSON text, such as a scenario, goes in a params file)',
              file=sys.stderr, flush=True)
        exit_process(2)


def run_node(node_factory, args=None) -> NoReturn:
    """``main`` body shared by the node executables (the Jazzy node shape); ends the
    process (:func:`exit_process`) with :func:`run_nodes`'s code for the one node
    ``node_factory()`` makes."""
    exit_process(run_nodes(lambda: [node_factory()], args))


def run_nodes(build, args=None) -> int:
    """The nodes ``build()`` makes, in this process on one spinner (free mode's
    :class:`~auv_sim.graph.free_node.FreeSpinner`, else :class:`FastSpinner`); returns the
    exit code.

    Spins until every node is ``finished`` (the plant), SIGINT/SIGTERM/SIGHUP or the
    launcher's death (:mod:`auv_sim.graph.lifeline`); a node that has done step N then
    waits for its last acknowledgements (:meth:`LockstepNode.flush`) before it goes, so
    that stopping it never loses a message the recorder should get. Exit code 0; 130 when
    stopped before it finished its steps; 2 on bad parameters.
    """
    StopRequested.install()
    launcher = lifeline.install()
    init_ros(args)
    nodes = []
    code = 0
    try:
        nodes = list(build())
        log_scheduling(nodes[0], set_process_scheduling(nodes[0].scheduling))
        if nodes[0].free:
            free_node.FreeSpinner(nodes, launcher=launcher,
                                  stop=lambda: StopRequested.flag).spin()
        else:
            FastSpinner(nodes, launcher=launcher).spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        if nodes and launcher.gone(now=True):
            nodes[0].get_logger().warning(f'the launcher (pid {launcher.pid}) is gone: '
                                          'stopping')
        elif nodes and StopRequested.signum == lifeline.PARENT_DEATH_SIGNAL:
            nodes[0].get_logger().warning('SIGHUP (its parent process died, or the '
                                          'terminal hung up): stopping')
    except BAD_PARAMETERS as exc:
        print(f'error: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        code = 2
    finally:
        for node in nodes:
            if node.steps_done:
                node.flush()
            elif code == 0:
                code = 130
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def wall() -> float:
    """Wall-clock seconds (a monotonic clock) for the nodes' timing and start-up checks."""
    return time.perf_counter()
