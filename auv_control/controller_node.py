"""Controller node, one per vehicle: chapter-4 control + actuator trigger of that vehicle.

Publishes ``/<v>/thruster/surge_force`` (``wrench.force.x`` = tau1 held) and
``/<v>/thruster/yaw_moment`` (``wrench.torque.z`` = tau2 held), geometry_msgs/WrenchStamped
in frame ``<v>/base_link``, only on that channel's trigger events, then its status
``/sim/<v>_controller/status`` (layout :data:`auv_sim.graph_plan.CONTROLLER_STATUS`).
One node class, two drivers (parameter ``mode``):

- **lockstep** (default): acts on step k when it has ``/<v>/odom`` of step k (and, for a
  follower, ``/<v>/reference`` of step k); the leader's / single AUV's reference comes
  from the scenario (:class:`~auv_control.controller.VehicleController`).
- **free**: acts on each ``/<v>/odom`` it receives, at the time of its header stamp
  (:class:`~auv_control.sample_clock.SampleClock`; a follower on the odometry and the
  reference of the same stamp, which its guidance sends), and stamps each command with the
  stamp of the odometry it answers
  (:meth:`~auv_control.controller.VehicleController.step_at`). The scenario keys it uses
  are ROS parameters of their dotted names (:mod:`auv_sim.graph.scenario_params`); gains and thresholds can be set while it runs.
  With ``wrench_topic`` set it also publishes both held inputs as one body wrench on
  every event of either channel, scaled by ``wrench_scale`` ([m11 kg, m33 kg m^2]: the
  law's inputs are per unit mass and inertia), as a thruster allocator takes it.

Parameters: ``scenario``, ``recording``, ``vehicle``, ``mode``; free: ``time_zero``,
``wrench_topic``, ``wrench_scale`` and the scenario keys.
"""
from __future__ import annotations

from typing import NoReturn

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_control.controller import VehicleController
from auv_control.reference import Reference
from auv_control.sample_clock import stamp_ns
from auv_sim.bags import cdr
from auv_sim import graph_plan
from auv_sim.graph import free_node, scenario_params
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of
from auv_sim.graph.ros_params import GraphConfigError
from auv_sim.measurement import (heading_from_quaternion, quaternion_from_yaw,
                                 yaw_from_quaternion)

#: Samples a free follower keeps while it waits for their references (with
#: ``lossless_inputs``, its ``history_depth``: a guidance that lags at the start, as on a
#: loaded machine, must not cost samples the record needs).
FREE_PENDING = 16


class ControllerNode(LockstepNode):
    role = 'controller'
    free_capable = True

    def __init__(self, node_name: str = 'controller', vehicle: str | None = None,
                 **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        v = self.bind_vehicle(vehicle, (x.name for x in self.scenario.vehicles))
        # free mode's own, declared in both modes so that the node lists them alike
        self._free_params = (self.declare_parameter('time_zero', -1.0).value,
                             self.declare_parameter('wrench_topic', '').value,
                             list(self.declare_parameter('wrench_scale', [1.0, 1.0]).value))
        if self.free:
            self.scenario = scenario_params.declare(self, self.scenario, self.role, v)
        self.controller = VehicleController(self.scenario, v, sampled=self.free)
        self.is_follower = self.controller.vehicle.is_follower
        held = free_node.HELD_QOS
        self.surge_pub = self.plan_pub(f'/{v}/thruster/surge_force', WrenchStamped, held)
        self.yaw_pub = self.plan_pub(f'/{v}/thruster/yaw_moment', WrenchStamped, held)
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
        if self.free:
            self._init_free(v)
            return
        self.odom_sub = self.plan_sub(f'/{v}/odom', Odometry, self._odom_cb)
        if self.is_follower:
            self.ref_sub = self.plan_sub(f'/{v}/reference', MultiDOFJointTrajectory,
                                         self._ref_cb)

    # -- free driver -------------------------------------------------------------
    def _init_free(self, v: str) -> None:
        time_zero, topic, scale = self._free_params
        self.clock = free_node.sample_clock(self, self.scenario.dt, time_zero)
        name = self.get_name()
        if self.is_follower and self.controller.navigation is not None:
            from auv_sim.graph.launch_plan import FREE_FILTERED_FORMATION

            raise GraphConfigError(f'node {name}: mode free: ' + FREE_FILTERED_FORMATION.format(
                kind=self.scenario.navigation_filter.kind))
        if len(scale) != 2 or not all(s > 0.0 for s in scale):
            raise GraphConfigError(f'node {name}: parameter wrench_scale={scale!r}: two '
                                   f'numbers > 0 (m11 kg, m33 kg m^2)')
        self.wrench_scale = (float(scale[0]), float(scale[1]))
        self.wrench_pub = (self.create_publisher(WrenchStamped, topic, free_node.HELD_QOS)
                           if topic else None)
        self.runtime = scenario_params.RuntimeParameters(self, self.scenario, self.role, v)
        self.missed_references = 0
        self.trimmed = 0
        self.pending_limit = (max(FREE_PENDING, self.get_parameter('history_depth').value)
                              if self.get_parameter('lossless_inputs').value
                              else FREE_PENDING)
        self._acted_ns = -1
        self.odom_sub = self.plan_sub(f'/{v}/odom', Odometry, self._free_odom_cb,
                                      free_node.ODOMETRY_QOS)
        if self.is_follower:
            self.ref_sub = self.plan_sub(f'/{v}/reference', MultiDOFJointTrajectory,
                                         self._free_ref_cb)

    def _free_odom_cb(self, data) -> None:
        sec, nsec, x, y, _z, qx, qy, qz, qw, u, v, _w, _p, _q, r = self._odom_decode(data)
        sample = self.clock.accept_stamp(sec, nsec)
        if sample is None:
            return
        state = (x, y, heading_from_quaternion(qx, qy, qz, qw), u, v, r)
        new = self.runtime.take()
        if new is not None:
            self.controller.advance_to(sample.t_ns)
            self.controller.retune(new)
        if self.nav_pub is not None:
            state = self.controller.navigate_at(sample.t_ns, state)
            qz, qw = quaternion_from_yaw(state[2])
            self.nav_pub.publish(self.nav_enc.pack(sec, nsec, state[0], state[1], qz, qw,
                                                   state[3], state[4], state[5]))
        if not self.is_follower:
            self._act_free(sample, (sec, nsec), state, None)
            return
        stamp = sample.stamp_ns
        self.odom[stamp] = (sample, (sec, nsec), state)
        if stamp in self.refs:
            self._match(stamp)
        self._trim()

    def _free_ref_cb(self, data) -> None:
        (sec, nsec, x, y, _z, _qx, _qy, qz, qw, _nv, u, v, _vz, _vx, _vy, r,
         _na, udot, vdot, _az, _ax, _ay, rdot) = self._ref_decode(data)
        stamp = stamp_ns(sec, nsec)
        self.refs[stamp] = (x, y, yaw_from_quaternion(qz, qw), u, v, r, udot, vdot, rdot)
        if stamp in self.odom:
            self._match(stamp)
        self._trim()

    def _match(self, stamp: int) -> None:
        sample, header, state = self.odom.pop(stamp)
        ref = self.refs.pop(stamp)
        if sample.t_ns <= self._acted_ns:
            return
        # samples before this one that never got their reference are skipped: the
        # controller's states ahead go from the last acted sample to this one
        skipped = [s for s in self.odom if s < stamp]
        if skipped:
            self.missed_references += len(skipped)
            self.get_logger().warn(
                f'{len(skipped)} sample(s) without a reference skipped (stamps '
                f'{", ".join(f"{s / 1e9:.3f}" for s in skipped[:3])} s); '
                f'{self.missed_references} in all', throttle_duration_sec=5.0)
            for s in skipped:
                del self.odom[s]
        self._act_free(sample, header, state, ref)

    def _trim(self) -> None:
        for pending in (self.odom, self.refs):
            while len(pending) > self.pending_limit:
                del pending[min(pending)]
                self.trimmed += 1

    def _act_free(self, sample, header, state, ref) -> None:
        out = self.controller.step_at(sample.t_ns, state, ref)
        self._acted_ns = sample.t_ns
        self._publish(out, header, free_node.step_of(sample, self.dt_ns))

    # -- lockstep driver ---------------------------------------------------------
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
        self._publish(out, stamp_of(k, self.dt_ns), k)
        self.step_done(k)

    def _publish(self, out, header, k: int) -> None:
        """The commands of one step (on their events) and its status, stamped ``header``
        (sec, nanosec)."""
        held = out.tau_held
        ev_u, ev_r = out.events
        sec, nsec = header
        if ev_u:
            self.surge_pub.publish(self.wrench_enc.pack(sec, nsec, held[0], 0.0, 0.0,
                                                        0.0, 0.0, 0.0))
        if ev_r:
            self.yaw_pub.publish(self.wrench_enc.pack(sec, nsec, 0.0, 0.0, 0.0,
                                                      0.0, 0.0, held[1]))
        if (ev_u or ev_r) and self.free and self.wrench_pub is not None:
            m11, m33 = self.wrench_scale
            self.wrench_pub.publish(self.wrench_enc.pack(sec, nsec, m11 * held[0], 0.0,
                                                         0.0, 0.0, 0.0, m33 * held[1]))
        tc = out.tau_continuous
        e = out.error
        rp = out.reference_pose
        n_u, n_r = out.event_counts
        self.publish_status(k, (tc[0], tc[1], held[0], held[1], e[0], e[1], e[2],
                                rp[0], rp[1], rp[2], float(ev_u), float(ev_r),
                                float(n_u), float(n_r)), header)


def main(args=None) -> NoReturn:
    """The ``controller`` executable (``ros2 run auv_etc controller``): one vehicle's
    controller node, until the run ends (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
