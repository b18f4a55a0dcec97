"""Follower guidance node, one per follower: slot, LOS (or integral-LOS) heading, virtual
structure; or the slot reference (:class:`auv_formation.guidance.FollowerGuidance`).

Inputs: ``/<f>/odom`` (own measured state), ``/<f>/sonar/leader_pose`` (leader pose, free,
every step), ``/formation/leader_velocity`` (broadcasts, event-triggered) and the
broadcaster's status ``/sim/leader_broadcaster/status`` (its cumulative broadcast count).

Acts on step k when it has odometry k, sonar k, and, for k >= 1, the broadcaster's status
of step k - 1 together with as many broadcasts as that status counts: the last of those
(sampled at a step <= k - 1) is the leader velocity used at k (doc/explanation/design.md: one-sample
latency; (0, 0, 0) before the first). At the last step N it also waits for the
broadcaster's status N and every broadcast it counts, so that its final status tells how
many broadcasts it received in all (equal to the number published).

With an acoustic channel (``channel.kind`` not ``ideal``) the leader velocity comes from
the :mod:`~auv_sim.graph.acoustic_channel_node` instead: ``/<f>/acoustic/leader_velocity``
(what reached this follower, stamp = sample step) and the channel's status
``/sim/acoustic_channel/status`` (this follower's cumulative deliveries). The node acts on
step k when it has the channel's status of step k and as many deliveries as it counts; it
holds the newest sample delivered so far (the engine's rule), (0, 0, 0) before the first.

Outputs: ``/<f>/reference`` (trajectory_msgs/MultiDOFJointTrajectory, one point:
transform (x_fd, y_fd, yaw psi_fd), velocity (u_fd, v_fd, r_fd), acceleration
(udot_fd, vdot_fd, rdot_fd), frame ``world``) and ``/sim/<f>_guidance/status`` (layout
:data:`auv_sim.graph_plan.GUIDANCE_STATUS`).

Free mode (``mode: free``): acts on each odometry (or navigation estimate) of its
follower, at its stamp, with the latest sonar fix and the latest broadcast received
(``/formation/leader_velocity``, transient local: a late joiner gets the value in force);
the reference carries the odometry's stamp. With an acoustic channel it takes each
delivery as it arrives (the newest sample wins).

Parameters: ``scenario``, ``recording``, ``vehicle`` (the follower), ``mode``; free: the
scenario keys it uses (:mod:`auv_sim.graph.scenario_params`).
"""
from __future__ import annotations

from typing import NoReturn

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auv_formation.guidance import FollowerGuidance
from auv_sim.bags import cdr
from auv_sim import graph_plan
from auv_sim.graph import free_node, scenario_params
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of
from auv_sim.measurement import (heading_from_quaternion, quaternion_from_yaw,
                                 yaw_from_quaternion)


class GuidanceNode(LockstepNode):
    role = 'guidance'
    free_capable = True

    def __init__(self, node_name: str = 'follower_guidance', vehicle: str | None = None,
                 **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        f = self.bind_vehicle(vehicle, (v.name for v in self.scenario.followers))
        # free mode's own, declared in both modes so that the node lists it alike
        self._time_zero = self.declare_parameter('time_zero', -1.0).value
        if self.free:
            self.scenario = scenario_params.declare(self, self.scenario, self.role, f)
        self.guidance = FollowerGuidance(self.scenario, f, sampled=self.free)
        self.ref_pub = self.plan_pub(f'/{f}/reference', MultiDOFJointTrajectory)
        self.ref_enc = cdr.ReferenceEncoder(f, 'world')
        self._odom_decode = cdr.odometry_decoder()
        self._sonar_decode = cdr.pose_stamped_decoder()
        self._twist_decode = cdr.vector6_stamped_decoder()
        self._status_decode = cdr.joint_state_position_decoder()
        self.make_status(graph_plan.GUIDANCE_STATUS)
        self.odom = {}
        self.sonar = {}
        self.bcounts = {}         # broadcaster step -> cumulative broadcasts
        # (sample step, (u, v, r)) in the order received (ideal: = sampling order)
        self.broadcasts = []
        self.k = 0
        if self.free:
            self._init_free(f)
            return
        # its odometry, or its navigation filter's estimate
        self.odom_sub = self.plan_sub(graph_plan.state_topic(self.scenario, f), Odometry,
                                      self._odom_cb)
        self.sonar_sub = self.plan_sub(f'/{f}/sonar/leader_pose', PoseStamped,
                                       self._sonar_cb)
        self.acoustic = graph_plan.acoustic(self.scenario)
        if self.acoustic:
            # deliveries up to step k are known at k (no one-step latency of their own)
            self.lag = 0
            self.held = (-1, (0.0, 0.0, 0.0))    # (sample step, velocity) held
            self.n_used = 0                       # deliveries folded into ``held``
            layout = graph_plan.channel_status(self.scenario)
            self._count_at = 2 + layout.index(f'{f}.delivered')
            self.plan_sub(graph_plan.acoustic_topic(f), TwistStamped, self._delivery_cb)
            self.plan_sub(graph_plan.status_topic(graph_plan.CHANNEL_NODE), JointState,
                          self._bstatus_cb)
        else:
            self.lag = 1
            self._count_at = 4                    # the broadcaster's 'broadcasts'
            self.plan_sub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped,
                          self._broadcast_cb)
            self.plan_sub(graph_plan.status_topic('leader_broadcaster'), JointState,
                          self._bstatus_cb)

    # -- free driver -------------------------------------------------------------
    def _init_free(self, f: str) -> None:
        self.clock = free_node.sample_clock(self, self.scenario.dt, self._time_zero)
        self.runtime = scenario_params.RuntimeParameters(self, self.scenario, self.role, f)
        self.sonar_latest = None
        self.visible = (0.0, 0.0, 0.0)
        self.visible_stamp = -1     # its header stamp, ns (-1: none yet)
        self.received = 0
        self.without_sonar = 0
        self._first = None          # (sample, odometry) that came before any fix
        qos = free_node.ODOMETRY_QOS
        self.plan_sub(graph_plan.state_topic(self.scenario, f), Odometry,
                      self._free_odom_cb, qos)
        self.plan_sub(f'/{f}/sonar/leader_pose', PoseStamped, self._free_sonar_cb, qos)
        if graph_plan.acoustic(self.scenario):
            # what reached this follower over the modem, as it arrives
            self.plan_sub(graph_plan.acoustic_topic(f), TwistStamped,
                          self._free_delivery_cb, free_node.HELD_QOS)
        else:
            self.plan_sub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped,
                          self._free_broadcast_cb, free_node.HELD_QOS)

    def _free_delivery_cb(self, data) -> None:
        d = self._twist_decode(data)
        self.received += 1
        ns = d[0] * 1_000_000_000 + d[1]
        if ns > self.visible_stamp:    # the newest sample wins, as in lockstep
            self.visible = (d[2], d[3], d[7])
            self.visible_stamp = ns

    def _free_sonar_cb(self, data) -> None:
        _sec, _nsec, x, y, _z, qx, qy, qz, qw = self._sonar_decode(data)
        self.sonar_latest = (x, y, heading_from_quaternion(qx, qy, qz, qw))
        if self._first is not None:
            sample, d = self._first
            self._first = None
            self._act_free(sample, d)

    def _free_broadcast_cb(self, data) -> None:
        d = self._twist_decode(data)
        self.visible = (d[2], d[3], d[7])
        self.visible_stamp = d[0] * 1_000_000_000 + d[1]
        self.received += 1

    def _free_odom_cb(self, data) -> None:
        d = self._odom_decode(data)
        sec, nsec = d[0], d[1]
        sample = self.clock.accept_stamp(sec, nsec)
        if sample is None:
            return
        if self.sonar_latest is None:
            # no fix of the leader yet: nothing to guide by (the controller waits too);
            # the newest such sample is acted on when the first fix comes
            if self._first is not None:
                self.without_sonar += 1
            self._first = (sample, d)
            return
        self._act_free(sample, d)

    def _act_free(self, sample, d) -> None:
        sec, nsec = d[0], d[1]
        new = self.runtime.take()
        if new is not None:
            self.guidance.advance_to(sample.t_ns)
            self.guidance.retune(new)
        visible = self.visible
        # the broadcast's sample time on the guidance's clock (its stamp is the leader
        # odometry's it answers)
        zero = self.clock.time_zero_ns
        t_s = None if self.visible_stamp < 0 or zero is None \
            else self.visible_stamp - zero
        g = self.guidance.step_at(sample.t_ns, (d[2], d[3]), self.sonar_latest, visible,
                                  t_s)
        self._publish(g, (sec, nsec), free_node.step_of(sample, self.dt_ns),
                      float(self.received), visible)

    # -- lockstep driver ---------------------------------------------------------
    def _odom_cb(self, data) -> None:
        d = self._odom_decode(data)
        self.odom[step_of(d[0], d[1], self.dt_ns)] = (d[2], d[3])
        self.poll()

    def _sonar_cb(self, data) -> None:
        sec, nsec, x, y, _z, _qx, _qy, qz, qw = self._sonar_decode(data)
        self.sonar[step_of(sec, nsec, self.dt_ns)] = (x, y, yaw_from_quaternion(qz, qw))
        self.poll()

    def _broadcast_cb(self, data) -> None:
        d = self._twist_decode(data)
        self.broadcasts.append((step_of(d[0], d[1], self.dt_ns), (d[2], d[3], d[7])))
        self.poll()

    def _delivery_cb(self, data) -> None:
        d = self._twist_decode(data)
        self.broadcasts.append((step_of(d[0], d[1], self.dt_ns), (d[2], d[3], d[7])))
        self.poll()

    def _bstatus_cb(self, data) -> None:
        p = self._status_decode(data)
        self.bcounts[int(p[2])] = int(p[self._count_at])
        self.poll()

    def _visible(self, count: int):
        """(sample step, leader velocity) used with ``count`` broadcasts (ideal) or
        deliveries (acoustic) in; (-1, (0, 0, 0)) before the first."""
        if not self.acoustic:
            return self.broadcasts[count - 1] if count else (-1, (0.0, 0.0, 0.0))
        # the newest sample wins (a delivery may, in principle, overtake another)
        held = self.held
        for sample, value in self.broadcasts[self.n_used:count]:
            if sample > held[0]:
                held = (sample, value)
        self.held, self.n_used = held, count
        return held

    def wait_for(self):
        # the plant sends this follower's odometry, then its sonar; the broadcaster's
        # status of step k - 1 has (nearly always) come long before
        k = self.k
        if k not in self.sonar:
            return [self.sonar_sub]
        if k not in self.odom:
            return [self.odom_sub]
        return None

    def act(self) -> None:
        k = self.k
        if k not in self.odom or k not in self.sonar:
            return
        bcounts = self.bcounts
        lag = self.lag
        if k >= lag:
            visible_count = bcounts.get(k - lag)
            if visible_count is None or len(self.broadcasts) < visible_count:
                return
        else:
            visible_count = 0
        final = k >= self.n_steps
        received = visible_count
        if final:
            received = bcounts.get(k)
            if received is None or len(self.broadcasts) < received:
                return
        sampled, visible = self._visible(visible_count)
        own = self.odom.pop(k)
        sonar = self.sonar.pop(k)
        bcounts.pop(k - 1 - lag, None)
        g = self.guidance.step(k, own, sonar, visible, sampled)
        self._publish(g, stamp_of(k, self.dt_ns), k, float(received), visible)
        self.step_done(k)

    def _publish(self, g, header, k: int, received: float, visible) -> None:
        """The reference of one step and its status, stamped ``header`` (sec, nanosec)."""
        r = g.reference
        sec, nsec = header
        qz, qw = quaternion_from_yaw(r.psi_d)
        self.ref_pub.publish(self.ref_enc.pack(sec, nsec, r.x_d, r.y_d, qz, qw, r.u_d, r.v_d,
                                               r.r_d, r.udot_d, r.vdot_d, r.rdot_d))
        self.publish_status(k, (received, visible[0], visible[1], visible[2],
                                g.slot[0], g.slot[1], r.x_d, r.y_d, r.psi_d,
                                r.u_d, r.v_d, r.r_d), header)


def main(args=None) -> NoReturn:
    """The ``follower_guidance`` executable (``ros2 run auv_etc follower_guidance``): one
    follower's guidance node, until the run ends
    (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(GuidanceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
