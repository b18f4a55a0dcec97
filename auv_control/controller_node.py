"""Controller node, one per vehicle: chapter-4 control + actuator trigger of that vehicle.

Acts on step k when it has ``/<v>/odom`` of step k (and, for a follower, ``/<v>/reference``
of step k; the leader's / single AUV's reference comes from the scenario, computed inside
:class:`~auv_control.controller.VehicleController`). Publishes
``/<v>/thruster/surge_force`` (``wrench.force.x`` = tau1 held) and
``/<v>/thruster/yaw_moment`` (``wrench.torque.z`` = tau2 held), geometry_msgs/WrenchStamped
in frame ``<v>/base_link``, only on that channel's trigger events, then its status
``/sim/<v>_controller/status`` (layout :data:`auv_sim.ros_params.CONTROLLER_STATUS`).

Parameters: ``scenario``, ``recording``, ``vehicle``.
"""
from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_control.controller import VehicleController
from auv_control.reference import Reference
from auv_sim import ros_params
from auv_sim.lockstep_node import LockstepNode, run_node, stamp_of, step_of
from auv_sim.measurement import yaw_from_quaternion


class ControllerNode(LockstepNode):
    role = 'controller'

    def __init__(self, node_name: str = 'controller', vehicle: str | None = None,
                 **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        if vehicle is not None:
            self.vehicle = vehicle
            self.plan_name = ros_params.plan_node_name(self.role, vehicle)
        v = self.vehicle
        names = [x.name for x in self.scenario.vehicles]
        if v not in names:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter vehicle={v!r} is not one of {names}')
        self.controller = VehicleController(self.scenario, v)
        self.is_follower = self.controller.vehicle.is_follower
        self.surge_pub = self.plan_pub(f'/{v}/thruster/surge_force', WrenchStamped)
        self.yaw_pub = self.plan_pub(f'/{v}/thruster/yaw_moment', WrenchStamped)
        self.surge_msg = WrenchStamped()
        self.surge_msg.header.frame_id = f'{v}/base_link'
        self.yaw_msg = WrenchStamped()
        self.yaw_msg.header.frame_id = f'{v}/base_link'
        self.make_status(ros_params.CONTROLLER_STATUS)
        self.odom = {}
        self.refs = {}
        self.k = 0
        self.plan_sub(f'/{v}/odom', Odometry, self._odom_cb)
        if self.is_follower:
            self.plan_sub(f'/{v}/reference', MultiDOFJointTrajectory, self._ref_cb)

    def _odom_cb(self, msg) -> None:
        k = step_of(msg.header.stamp, self.dt_ns)
        p = msg.pose.pose
        t = msg.twist.twist
        o = p.orientation
        self.odom[k] = (p.position.x, p.position.y, yaw_from_quaternion(o.z, o.w),
                        t.linear.x, t.linear.y, t.angular.z)
        self.poll()

    def _ref_cb(self, msg) -> None:
        k = step_of(msg.header.stamp, self.dt_ns)
        pt = msg.points[0]
        tr = pt.transforms[0]
        vel = pt.velocities[0]
        acc = pt.accelerations[0]
        q = tr.rotation
        self.refs[k] = Reference(tr.translation.x, tr.translation.y,
                                 yaw_from_quaternion(q.z, q.w),
                                 vel.linear.x, vel.linear.y, vel.angular.z,
                                 acc.linear.x, acc.linear.y, acc.angular.z)
        self.poll()

    def poll(self) -> None:
        if not self.announced:
            super().poll()
            return
        k = self.k
        if self.finished or k not in self.odom:
            return
        if self.is_follower:
            if k not in self.refs:
                return
            ref = self.refs.pop(k)
        else:
            ref = None
        meas = self.odom.pop(k)
        out = self.controller.step(k, meas, ref)
        held = out.tau_held
        ev_u, ev_r = out.events
        if ev_u:
            m = self.surge_msg
            stamp_of(k, self.dt_ns, m.header.stamp)
            m.wrench.force.x = held[0]
            self.surge_pub.publish(m)
        if ev_r:
            m = self.yaw_msg
            stamp_of(k, self.dt_ns, m.header.stamp)
            m.wrench.torque.z = held[1]
            self.yaw_pub.publish(m)
        tc = out.tau_continuous
        e = out.error
        rp = out.reference_pose
        n_u, n_r = out.event_counts
        self.publish_status(k, (tc[0], tc[1], held[0], held[1], e[0], e[1], e[2],
                                rp[0], rp[1], rp[2], float(ev_u), float(ev_r),
                                float(n_u), float(n_r)))
        self.k = k + 1
        if k >= self.n_steps:
            self.finish()


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
