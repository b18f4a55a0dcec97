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

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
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


class FreeSpinner:
    """rclpy's single-threaded executor over the nodes, woken at least every 100 ms to
    look at the stop flag and the launcher
    (:class:`~auv_sim.graph.lockstep_node.StopRequested`, :mod:`auv_sim.graph.lifeline`).

    A node with a schedule of its own (the free-running plant) says how long the spinner
    may wait (``free_timeout()``, s) and is called (``free_poll()``) after every wake-up:
    it is woken at its next step's time to the operating system's sleep, not to a timer's
    phase.
    """

    def __init__(self, nodes, launcher=None, stop=None) -> None:
        self.nodes = list(nodes)
        self.launcher = launcher
        self.stop = stop

    def spin(self) -> None:
        executor = SingleThreadedExecutor(context=self.nodes[0].context)
        for node in self.nodes:
            executor.add_node(node)
        context = self.nodes[0].context
        try:
            timeouts = [n.free_timeout for n in self.nodes if hasattr(n, 'free_timeout')]
            polls = [n.free_poll for n in self.nodes if hasattr(n, 'free_poll')]
            while True:
                executor.spin_once(timeout_sec=min([0.1] + [t() for t in timeouts]))
                for poll in polls:
                    poll()
                if self.stop is not None and self.stop():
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
