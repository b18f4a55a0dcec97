"""Free mode: the nodes as ordinary ROS 2 nodes on any plant, in real time or sim time.

In free mode (parameter ``mode: free``) a node needs no other node of this package and no
announcement: it acts on each message it receives, with the time of the message's header
stamp (:class:`auv_control.sample_clock.SampleClock`), and sends commands only on trigger
events. This module holds what the free driver of every role shares:

- the QoS of its topics (:data:`ODOMETRY_QOS`, :data:`HELD_QOS`, :data:`STREAM_QOS`),
  chosen so that a user's plain rclpy node with default QoS can talk to every one of them
  (doc/howto/own_vehicle.md says why each is what it is);
- :class:`FreeSpinner`: rclpy's executor (parameter services, ``/clock`` of
  ``use_sim_time``), stopped as the lockstep spinner is (signals, the launcher's death).

Pure logic stays in auv_control / auv_formation; this is glue.
"""
from __future__ import annotations

from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Odometry and sonar in: best effort, so that it matches best-effort and reliable
#: publishers alike (Stonefish's and the ros_gz bridge's odometry are reliable, sensor
#: drivers often best effort); keep last 5 as
#: rclpy's sensor-data profile: a node that fell behind acts on the newest samples.
ODOMETRY_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=5)

#: A held value out (a thruster command, the leader's broadcast): sent only on an event
#: and held until the next one, so a lost event would leave the actuator (the follower) on
#: a stale value for as long as the trigger stays quiet, and one who joins late would have
#: none. Reliable, transient local, keep last 1: every subscriber gets the value in force,
#: late joiners too, and a default-QoS (reliable, volatile) subscriber still matches.
HELD_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1)

#: Every other stream (a follower's reference, the navigation estimate, status): reliable,
#: volatile, keep last 10 (rclpy's default depth); matches a default-QoS peer either way.
STREAM_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=10)

#: The modes of the ``mode`` parameter.
MODES = ('lockstep', 'free')


def step_of(sample, dt_ns: int) -> int:
    """The step of the scenario's grid nearest a sample's time (its status's ``step``):
    the record of a free run holds each status at the step it was sampled at, whatever
    samples came before it or were dropped."""
    return (sample.t_ns + dt_ns // 2) // dt_ns


def sample_clock(node, dt: float, time_zero):
    """The node's :class:`~auv_control.sample_clock.SampleClock` of its first sample
    interval ``dt`` (s) and its ``time_zero`` parameter's value: s of the stamp that is
    time zero (-1, the default: the first stamp; ``auv-etc run --free`` gives 0, the
    plant's start, so that a node that missed the first samples keeps the run's time)."""
    from auv_control.sample_clock import SampleClock
    from auv_sim.graph.ros_params import GraphConfigError

    if isinstance(time_zero, bool) or not isinstance(time_zero, (int, float)) \
            or time_zero != time_zero:
        raise GraphConfigError(f'node {node.get_name()}: parameter time_zero={time_zero!r}: '
                               'a number of seconds (< 0: the first stamp)')
    return SampleClock(dt, time_zero=None if time_zero < 0 else round(time_zero * 1e9))


def reader_qos(node, profile: QoSProfile) -> QoSProfile:
    """A reader's ``profile``, or, with the node's ``lossless_inputs`` parameter true,
    reliable with the ``history_depth`` of its writers: every sample acted on, none
    dropped for a newer one (``auv-etc run --free``, whose plant publishes reliably and is
    compared with the engine). Default (false): the profile itself, the odometry best
    effort and the newest first, as a vehicle wants it."""
    if not node.get_parameter('lossless_inputs').value:
        return profile
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=profile.durability,
                      history=profile.history,
                      depth=max(profile.depth, node.get_parameter('history_depth').value))


def history_depth(node, profile: QoSProfile) -> QoSProfile:
    """A writer's ``profile`` with the depth of the node's ``history_depth`` parameter (0,
    default: the profile's own). Depth is not part of QoS matching; a recorded run
    (``auv-etc run --free``) deepens every writer's history so that a recorder that falls
    behind for a moment still gets every sample, every event included. Readers keep
    their profile's depth: a node that falls behind acts on the newest samples, not on a
    backlog."""
    depth = node.get_parameter('history_depth').value
    if depth == 0:
        return profile
    return QoSProfile(reliability=profile.reliability, durability=profile.durability,
                      history=profile.history, depth=depth)


class FreeSpinner:
    """rclpy's EventsExecutor over the nodes (its SingleThreadedExecutor where there is
    none), handed back control every 100 ms to look at the stop flag and the launcher
    (:class:`~auv_sim.graph.lockstep_node.StopRequested`, :mod:`auv_sim.graph.lifeline`)
    and at whether every node is ``finished``.

    Per message the EventsExecutor costs a fraction of the other's, which rebuilds its wait
    set on every ``spin_once``: in one free run of track_etc (20 s at 1x) the controller
    took 765 against 1386 us of CPU a step, the plant 575 against 1036 us, and the
    commands' p99 latency was 2.4 against 5.5 ms. Between two looks it runs
    ``spin_until_future_complete`` on a future nothing completes, so that it dispatches
    every callback in C++ for 100 ms at a time.
    """

    #: s between two looks at the stop flag, the launcher and the nodes.
    PERIOD = 0.1
    #: s it goes on dispatching once told to stop (SIGINT, the launcher's end of a run):
    #: what is in its queues already, the last odometry of a run included, is acted on
    #: and answered before the node goes (the plant has waited for every acknowledgement
    #: of its last step).
    DRAIN = 0.5

    def __init__(self, nodes, launcher=None, stop=None) -> None:
        self.nodes = list(nodes)
        self.launcher = launcher
        self.stop = stop

    def spin(self) -> None:
        from rclpy.task import Future

        from auv_sim.graph.recorder_spin import make_executor

        context = self.nodes[0].context
        executor = make_executor('events', context=context)
        for node in self.nodes:
            executor.add_node(node)
        never = Future()
        try:
            while True:
                executor.spin_until_future_complete(never, timeout_sec=self.PERIOD)
                if self.stop is not None and self.stop():
                    executor.spin_until_future_complete(never, timeout_sec=self.DRAIN)
                    raise KeyboardInterrupt
                if self.launcher is not None and self.launcher.gone():
                    raise KeyboardInterrupt
                if not context.ok():
                    raise ExternalShutdownException()
                if all(getattr(n, 'finished', False) for n in self.nodes):
                    return
        finally:
            for node in self.nodes:
                executor.remove_node(node)
            executor.shutdown(timeout_sec=0)

