"""Plant node: owns simulated time, integrates every vehicle, drives the lockstep.

Publishes, at each step k (stamp ``k * dt_ns``): ``/clock``; ``/<v>/odom``
(nav_msgs/Odometry, frame ``world``, child ``<v>/base_link``, pose x, y and yaw quaternion,
body twist u, v, r); ``/<f>/sonar/leader_pose`` (geometry_msgs/PoseStamped, the leader's
pose, frame ``world``). Then waits for the status of step k of every computing node and
for as many thruster commands as the controllers' statuses count, applies the last command
per channel (saturated, zero-order hold) and integrates one RK4 step (the core's
:class:`~auv_sim.model.Plant`). After the statuses of step N it waits until every
subscriber (the recorder) has acknowledged what it sent, writes its timing, and exits.

Parameters: ``scenario``, ``recording`` (see :class:`~auv_sim.lockstep_node.LockstepNode`),
``progress_file`` (path; the launcher reads simulated step and wall time from it).
"""
from __future__ import annotations

import json
import os
import time

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from auv_sim import cdr, ros_params
from auv_sim.lockstep_node import LockstepNode, run_node, stamp_of
from auv_sim.measurement import quaternion_from_yaw
from auv_sim.model import Plant

STALL_REPORT = 5.0   # s without progress before the plant logs what it is waiting for


class PlantNode(LockstepNode):
    role = 'plant'

    def __init__(self, node_name: str = 'plant', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('progress_file', '')
        self.progress_file = self.get_parameter('progress_file').value
        sc = self.scenario
        self.plant = Plant.from_scenario(sc)
        self.names = [v.name for v in sc.vehicles]
        leader = sc.leader.name
        self.leader = leader

        self.clock_pub = self.plan_pub('/clock', Clock)
        self.clock_enc = cdr.ClockEncoder()
        self.odom = []
        for name in self.names:
            pub = self.plan_pub(f'/{name}/odom', Odometry)
            self.odom.append((name, pub, cdr.OdometryEncoder('world', f'{name}/base_link')))
        self.sonar = []
        for f in sc.followers:
            pub = self.plan_pub(f'/{f.name}/sonar/leader_pose', PoseStamped)
            self.sonar.append(pub)
        self.sonar_enc = cdr.PoseStampedEncoder('world')

        # Commands: per vehicle, [received surge, received yaw], last values.
        self.received = {n: [0, 0] for n in self.names}
        self.held = {n: [0.0, 0.0] for n in self.names}
        for name in self.names:
            self.plan_sub(f'/{name}/thruster/surge_force', WrenchStamped,
                          self._thruster_cb(name, 0))
            self.plan_sub(f'/{name}/thruster/yaw_moment', WrenchStamped,
                          self._thruster_cb(name, 1))
        # Statuses: last step seen per computing node; controllers' event counts.
        self.computing = [n for n in self._plan if n.startswith('/sim/')]
        self.last_step = {}
        self.counts = {}   # vehicle -> [tau_u_events, tau_r_events] of the last status
        for v in sc.vehicles:
            node = ros_params.plan_node_name('controller', v.name)
            self.last_step[node] = -2
            self.counts[v.name] = [0, 0]
            self.plan_sub(ros_params.status_topic(node), JointState,
                          self._controller_status_cb(node, v.name))
        if sc.is_formation:
            nodes = ['leader_broadcaster'] + [ros_params.plan_node_name('guidance', f.name)
                                               for f in sc.followers]
            for node in nodes:
                self.last_step[node] = -2
                self.plan_sub(ros_params.status_topic(node), JointState,
                              self._status_cb(node))
        self.k = -1                     # step published last (-1: not started)
        self.t_start = None             # wall time of step 0
        self.t_end = None
        self.t_created = time.perf_counter()
        self._last_progress = 0.0
        self._last_advance = time.perf_counter()
        self._stall_logged = False
        self.write_progress()

    # -- callbacks ----------------------------------------------------------------
    def _thruster_cb(self, name, channel):
        received = self.received[name]
        held = self.held[name]
        decode = cdr.vector6_stamped_decoder()
        if channel == 0:
            def cb(data):
                held[0] = decode(data)[2]        # wrench.force.x
                received[0] += 1
        else:
            def cb(data):
                held[1] = decode(data)[7]        # wrench.torque.z
                received[1] += 1
        return cb

    def _controller_status_cb(self, node, vehicle):
        counts = self.counts[vehicle]
        last_step = self.last_step
        decode = cdr.joint_state_position_decoder()

        def cb(data):
            p = decode(data)
            last_step[node] = int(p[2])
            counts[0] = int(p[15])
            counts[1] = int(p[16])
        return cb

    def _status_cb(self, node):
        last_step = self.last_step
        decode = cdr.joint_state_position_decoder()

        def cb(data):
            last_step[node] = int(decode(data)[2])
        return cb

    # -- lockstep -------------------------------------------------------------------
    def _step_done(self, k: int) -> bool:
        for step in self.last_step.values():
            if step != k:
                return False
        if k < 0:
            return True
        for name in self.names:
            r, c = self.received[name], self.counts[name]
            if r[0] != c[0] or r[1] != c[1]:
                return False
        return True

    def poll(self) -> None:
        if self.finished:
            return
        if self.k < 0:
            if not self.announced:
                if not self.matched():
                    self._maybe_report_stall()
                    return
                self.announced = True
                self.get_logger().info('publishers and subscriptions matched')
            if not self._step_done(-1):
                self._maybe_report_stall()
                return
            self.get_logger().info('every node announced; starting step 0')
            self.t_start = time.perf_counter()
            self.publish_step(0)
            return
        n = self.n_steps
        advanced = False
        while self._step_done(self.k):
            advanced = True
            if self.k >= n:
                self.t_end = time.perf_counter()
                self.get_logger().info(f'step {n} done; waiting for acknowledgements')
                self.finish()
                if not self.flush():
                    self.get_logger().warn('not every message was acknowledged in time')
                self.finished = True
                self.write_progress(final=True)
                self.get_logger().info('finished')
                return
            held = self.held
            self.plant.step({name: (h[0], h[1]) for name, h in held.items()})
            self.publish_step(self.k + 1)
        now = time.perf_counter()
        if advanced:
            self._last_advance = now
            if now - self._last_progress > 0.5:
                self._last_progress = now
                self.write_progress()
        else:
            self._maybe_report_stall()

    def publish_step(self, k: int) -> None:
        self.k = k
        sec, nsec = stamp_of(k, self.dt_ns)
        self.clock_pub.publish(self.clock_enc.pack(sec, nsec))
        states = self.plant.states
        for name, pub, enc in self.odom:
            x, y, psi, u, v, r = states[name]
            qz, qw = quaternion_from_yaw(psi)
            pub.publish(enc.pack(sec, nsec, x, y, qz, qw, u, v, r))
        if self.sonar:
            x, y, psi = states[self.leader][:3]
            qz, qw = quaternion_from_yaw(psi)
            data = self.sonar_enc.pack(sec, nsec, x, y, qz, qw)
            for pub in self.sonar:
                pub.publish(data)

    # -- reporting ------------------------------------------------------------------
    def _maybe_report_stall(self) -> None:
        now = time.perf_counter()
        if now - self._last_advance < STALL_REPORT or self._stall_logged:
            return
        self._stall_logged = True
        if not self.announced:
            what = '; '.join(self.unmatched())
        else:
            k = self.k
            what = ', '.join(f'{node} at {step}' for node, step in self.last_step.items()
                             if step != k)
            what += ' ' + ', '.join(
                f'{v} commands {self.received[v]} of {self.counts[v]}' for v in self.names
                if self.received[v] != self.counts[v])
        self.get_logger().warn(f'step {self.k}: still waiting for {what}')

    def write_progress(self, final: bool = False) -> None:
        if not self.progress_file:
            return
        now = time.perf_counter()
        data = {'step': max(self.k, 0) if self.t_start else -1, 'steps': self.n_steps,
                'dt': self.scenario.dt, 'started': self.t_start is not None,
                'wall_since_step0': (now - self.t_start) if self.t_start else 0.0,
                'finished': final}
        if final:
            data['wall_step0_to_end'] = self.t_end - self.t_start
            data['wall_startup'] = self.t_start - self.t_created
        tmp = self.progress_file + '.tmp'
        with open(tmp, 'w') as fh:
            json.dump(data, fh)
        os.replace(tmp, self.progress_file)


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
