"""Controller node, one per vehicle: chapter-4 control + actuator trigger of that vehicle.

Acts on step k when it has ``/<v>/odom`` of step k (and, for a follower, ``/<v>/reference``
of step k; the leader's / single AUV's reference comes from the scenario, computed inside
:class:`~auv_control.controller.VehicleController`). Publishes
``/<v>/thruster/surge_force`` (``wrench.force.x`` = tau1 held) and
``/<v>/thruster/yaw_moment`` (``wrench.torque.z`` = tau2 held), geometry_msgs/WrenchStamped
in frame ``<v>/base_link``, only on that channel's trigger events, then its status
``/sim/<v>_controller/status`` (layout :data:`auv_sim.graph_plan.CONTROLLER_STATUS`).

Parameters: ``scenario``, ``recording``, ``vehicle``.
"""
from __future__ import annotations

from typing import NoReturn

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_control.controller import VehicleController
from auv_control.reference import Reference
from auv_sim.bags import cdr
from auv_sim import graph_plan
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of
from auv_sim.measurement import quaternion_from_yaw, yaw_from_quaternion


class ControllerNode(LockstepNode):
    role = 'controller'

    def __init__(self, node_name: str = 'controller', vehicle: str | None = None,
                 **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        v = self.bind_vehicle(vehicle, (x.name for x in self.scenario.vehicles))
        self.controller = VehicleController(self.scenario, v)
        self.is_follower = self.controller.vehicle.is_follower
        self.surge_pub = self.plan_pub(f'/{v}/thruster/surge_force', WrenchStamped)
        self.yaw_pub = self.plan_pub(f'/{v}/thruster/yaw_moment', WrenchStamped)
        self.wrench_enc = cdr.Vector6StampedEncoder(f'{v}/base_link')
        self._odom_decode = cdr.odometry_decoder()
        self._ref_decode = cdr.reference_decoder()
        self.make_status(graph_plan.CONTROLLER_STATUS)
        self.nav_pub = None
        if self.controller.navigation is not None:
            # the estimate of step k, for this vehicle's guidance or broadcaster, before
            # the law (which, for a follower, waits for the guidance's reference)
            self.nav_pub = self.plan_pub(graph_plan.navigation_topic(v), Odometry)
            self.nav_enc = cdr.OdometryEncoder('world', f'{v}/base_link')
        self.navigated = {}
        self.odom = {}
        self.refs = {}
        self.k = 0
        self.odom_sub = self.plan_sub(f'/{v}/odom', Odometry, self._odom_cb)
        if self.is_follower:
            self.ref_sub = self.plan_sub(f'/{v}/reference', MultiDOFJointTrajectory,
                                         self._ref_cb)

    def _odom_cb(self, data) -> None:
        sec, nsec, x, y, _z, _qx, _qy, qz, qw, u, v, _w, _p, _q, r = self._odom_decode(data)
        self.odom[step_of(sec, nsec, self.dt_ns)] = (x, y, yaw_from_quaternion(qz, qw),
                                                      u, v, r)
        self.poll()

    def _ref_cb(self, data) -> None:
        (sec, nsec, x, y, _z, _qx, _qy, qz, qw, _nv, u, v, _vz, _vx, _vy, r,
         _na, udot, vdot, _az, _ax, _ay, rdot) = self._ref_decode(data)
        self.refs[step_of(sec, nsec, self.dt_ns)] = Reference(
            x, y, yaw_from_quaternion(qz, qw), u, v, r, udot, vdot, rdot)
        self.poll()

    def _navigate(self, k: int) -> None:
        """The navigation filter's update with odometry k, published (filter on)."""
        est = self.controller.navigate(k, self.odom.pop(k))
        self.navigated[k] = est
        sec, nsec = stamp_of(k, self.dt_ns)
        qz, qw = quaternion_from_yaw(est[2])
        self.nav_pub.publish(self.nav_enc.pack(sec, nsec, est[0], est[1], qz, qw, est[3],
                                               est[4], est[5]))

    def wait_for(self):
        # a follower's reference of step k comes after the plant's odometry of step k;
        # with the navigation filter, the odometry first (the estimate goes out first)
        k = self.k
        have_state = k in (self.navigated if self.nav_pub is not None else self.odom)
        if not have_state:
            return [self.odom_sub]
        if self.is_follower and k not in self.refs:
            return [self.ref_sub]
        return None

    def act(self) -> None:
        k = self.k
        if self.nav_pub is not None:
            if k not in self.navigated:
                if k not in self.odom:
                    return
                self._navigate(k)
        elif k not in self.odom:
            return
        if self.is_follower:
            if k not in self.refs:
                return
            ref = self.refs.pop(k)
        else:
            ref = None
        meas = self.navigated.pop(k) if self.nav_pub is not None else self.odom.pop(k)
        out = self.controller.step(k, meas, ref)
        held = out.tau_held
        ev_u, ev_r = out.events
        if ev_u or ev_r:
            sec, nsec = stamp_of(k, self.dt_ns)
            if ev_u:
                self.surge_pub.publish(self.wrench_enc.pack(sec, nsec, held[0], 0.0, 0.0,
                                                            0.0, 0.0, 0.0))
            if ev_r:
                self.yaw_pub.publish(self.wrench_enc.pack(sec, nsec, 0.0, 0.0, 0.0,
                                                          0.0, 0.0, held[1]))
        tc = out.tau_continuous
        e = out.error
        rp = out.reference_pose
        n_u, n_r = out.event_counts
        self.publish_status(k, (tc[0], tc[1], held[0], held[1], e[0], e[1], e[2],
                                rp[0], rp[1], rp[2], float(ev_u), float(ev_r),
                                float(n_u), float(n_r)))
        self.step_done(k)


def main(args=None) -> NoReturn:
    """The ``controller`` executable (``ros2 run auv_etc controller``): one vehicle's
    controller node, until the run ends (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
