"""Leader broadcaster node: the communication trigger (124)-(126) on the acoustic link.

Acts on step k when it has ``/<leader>/odom`` of step k: runs
:class:`~auv_formation.broadcaster.LeaderBroadcaster` on the measured (u, v, r) and, only
when the trigger fires (every step without the trigger: the baseline cost), publishes
``/formation/leader_velocity`` (geometry_msgs/TwistStamped, frame ``<leader>/base_link``,
``linear.x`` = u_l, ``linear.y`` = v_l, ``angular.z`` = r_l, stamp = sampling step). Then
its status ``/sim/leader_broadcaster/status`` (layout
:data:`auv_sim.graph_plan.BROADCASTER_STATUS`); the guidance nodes use its cumulative
``broadcasts`` count to tell a late broadcast from none.

Parameters: ``scenario``, ``recording``.
"""
from __future__ import annotations

from typing import NoReturn

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry

from auv_formation.broadcaster import LeaderBroadcaster
from auv_sim.bags import cdr
from auv_sim.graph import ros_params
from auv_sim import graph_plan
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of


class BroadcasterNode(LockstepNode):
    role = 'broadcaster'

    def __init__(self, node_name: str = 'leader_broadcaster', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        sc = self.scenario
        if not sc.is_formation:
            raise ros_params.GraphConfigError(
                f'scenario {sc.name!r} has no followers: nothing to broadcast')
        leader = sc.leader.name
        self.broadcaster = LeaderBroadcaster(sc)
        self.pub = self.plan_pub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped)
        self.enc = cdr.Vector6StampedEncoder(f'{leader}/base_link')
        self._odom_decode = cdr.odometry_decoder()
        self.make_status(graph_plan.BROADCASTER_STATUS)
        self.odom = {}
        self.k = 0
        # the leader's odometry, or its navigation filter's estimate
        self.plan_sub(graph_plan.state_topic(sc, leader), Odometry, self._odom_cb)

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
        if sent is not None:
            sec, nsec = stamp_of(k, self.dt_ns)
            self.pub.publish(self.enc.pack(sec, nsec, sent[0], sent[1], 0.0,
                                           0.0, 0.0, sent[2]))
        h = self.broadcaster.held
        self.publish_status(k, (1.0 if sent is not None else 0.0,
                                float(self.broadcaster.broadcasts), h[0], h[1], h[2]))
        self.step_done(k)


def main(args=None) -> NoReturn:
    """The ``leader_broadcaster`` executable (``ros2 run auv_etc leader_broadcaster``): the
    leader's broadcaster node, until the run ends
    (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(BroadcasterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
