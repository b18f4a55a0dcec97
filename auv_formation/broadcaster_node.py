"""Leader broadcaster node: the communication trigger (124)-(126) on the acoustic link.

Acts on step k when it has ``/<leader>/odom`` of step k: runs
:class:`~auv_formation.broadcaster.LeaderBroadcaster` on the measured (u, v, r) and, only
when the trigger fires (every step without the trigger: the baseline cost), publishes
``/formation/leader_velocity`` (geometry_msgs/TwistStamped, frame ``<leader>/base_link``,
``linear.x`` = u_l, ``linear.y`` = v_l, ``angular.z`` = r_l, stamp = sampling step). Then
its status ``/sim/leader_broadcaster/status`` (layout
:data:`auv_sim.graph_plan.BROADCASTER_STATUS`); the guidance nodes use its cumulative
``broadcasts`` count to tell a late broadcast from none.

Free mode (``mode: free``): acts on each leader odometry (or navigation estimate), at its
stamp; a broadcast carries the stamp of the odometry it samples and goes out reliable,
transient local, keep last 1 (a held value: a follower that joins late gets the one in
force).

Parameters: ``scenario``, ``recording``, ``mode``; free: the scenario keys it uses
(:mod:`auv_sim.graph.scenario_params`).
"""
from __future__ import annotations

from typing import NoReturn

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry

from auv_formation.broadcaster import LeaderBroadcaster
from auv_sim.bags import cdr
from auv_sim.graph import free_node, ros_params, scenario_params
from auv_sim import graph_plan
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of


class BroadcasterNode(LockstepNode):
    role = 'broadcaster'
    free_capable = True

    def __init__(self, node_name: str = 'leader_broadcaster', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        sc = self.scenario
        if not sc.is_formation:
            raise ros_params.GraphConfigError(
                f'scenario {sc.name!r} has no followers: nothing to broadcast')
        leader = sc.leader.name
        # free mode's own, declared in both modes so that the node lists it alike
        self._time_zero = self.declare_parameter('time_zero', -1.0).value
        if self.free:
            self.scenario = sc = scenario_params.declare(self, sc, self.role, leader)
        self.broadcaster = LeaderBroadcaster(sc, sampled=self.free)
        self.pub = self.plan_pub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped,
                                 free_node.HELD_QOS)
        self.enc = cdr.Vector6StampedEncoder(f'{leader}/base_link')
        self._odom_decode = cdr.odometry_decoder()
        self.make_status(graph_plan.BROADCASTER_STATUS)
        self.odom = {}
        self.k = 0
        if self.free:
            self.clock = free_node.sample_clock(self, sc.dt, self._time_zero)
            self.runtime = scenario_params.RuntimeParameters(self, sc, self.role, leader)
            self.plan_sub(graph_plan.state_topic(sc, leader), Odometry, self._free_odom_cb,
                          free_node.ODOMETRY_QOS)
            return
        # the leader's odometry, or its navigation filter's estimate
        self.plan_sub(graph_plan.state_topic(sc, leader), Odometry, self._odom_cb)

    def _free_odom_cb(self, data) -> None:
        sec, nsec, _x, _y, _z, _qx, _qy, _qz, _qw, u, v, _w, _p, _q, r = \
            self._odom_decode(data)
        sample = self.clock.accept_stamp(sec, nsec)
        if sample is None:
            return
        new = self.runtime.take()
        if new is not None:
            self.broadcaster.advance_to(sample.t_ns)
            self.broadcaster.retune(new)
        sent = self.broadcaster.step_at(sample.t_ns, (0.0, 0.0, 0.0, u, v, r))
        self._publish(sent, (sec, nsec), free_node.step_of(sample, self.dt_ns))

    def _odom_cb(self, data) -> None:
        sec, nsec, _x, _y, _z, _qx, _qy, _qz, _qw, u, v, _w, _p, _q, r = \
            self._odom_decode(data)
        self.odom[step_of(sec, nsec, self.dt_ns)] = (u, v, r)
        self.poll()

    def act(self) -> None:
        k = self.k
        if k not in self.odom:
            return
        u, v, r = self.odom.pop(k)
        sent = self.broadcaster.step(k, (0.0, 0.0, 0.0, u, v, r))
        self._publish(sent, stamp_of(k, self.dt_ns), k)
        self.step_done(k)

    def _publish(self, sent, header, k: int) -> None:
        """The broadcast of one step (on an event) and the status, stamped ``header``."""
        sec, nsec = header
        if sent is not None:
            self.pub.publish(self.enc.pack(sec, nsec, sent[0], sent[1], 0.0,
                                           0.0, 0.0, sent[2]))
        h = self.broadcaster.held
        self.publish_status(k, (1.0 if sent is not None else 0.0,
                                float(self.broadcaster.broadcasts), h[0], h[1], h[2]), header)


def main(args=None) -> NoReturn:
    """The ``leader_broadcaster`` executable (``ros2 run auv_etc leader_broadcaster``): the
    leader's broadcaster node, until the run ends
    (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(BroadcasterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
