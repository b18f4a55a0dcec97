"""Plant node: owns simulated time, integrates every vehicle, drives the lockstep.

Publishes, at each step k (stamp ``k * dt_ns``): ``/clock``; ``/<v>/odom``
(nav_msgs/Odometry, frame ``world``, child ``<v>/base_link``, pose x, y and yaw quaternion,
body twist u, v, r); ``/<f>/sonar/leader_pose`` (geometry_msgs/PoseStamped, the leader's
pose, frame ``world``). With ``sensor_noise:`` on, odometry and sonar carry what the
sensors measure (the engine's :class:`auv_sim.sea.sensors.SensorNoise` streams per vehicle)
and ``/<v>/ground_truth`` (Odometry, same layout) every vehicle's true state; with a
``current:``, ``/sim/current`` (TwistStamped, frame ``world``: linear x, y = the current's
world velocity held over [t_k, t_{k+1})), drawn at step k as the engine draws it.
Then waits for the status of step k of every controller and of
the broadcaster (a follower controller's status implies its guidance acted) and
for as many thruster commands as the controllers' statuses count, applies the last command
per channel (saturated, zero-order hold) and integrates one RK4 step (the core's
:class:`~auv_sim.model.Plant`). After the statuses of step N it waits until every
subscriber (the recorder) has acknowledged what it sent, writes its timing, and exits.

Parameters: ``scenario``, ``recording`` (see :class:`~auv_sim.graph.lockstep_node.LockstepNode`),
``progress_file`` (path; the launcher reads simulated step and wall time from it),
``recorder_max_lag`` (int, steps, 0 = off): publish step k + 1 only once the recorder's
progress status (``/sim/recorder/status``) says it has step k + 1 - ``recorder_max_lag``,
so that a starved recorder slows the run down instead of losing messages (every writer
keeps the last ``QOS_DEPTH`` = 1000 samples of its topic for retransmission).

Free mode (``mode: free``): no lockstep. The plant integrates on its own clock, ``rate``
times real time (a tick a step on the steady clock, ``/clock`` every step), holds each
command from its arrival (:class:`~auv_sim.free_running.ZohSchedule`), publishes the
odometry and the sonar at ``free.odometry_rate`` / ``free.sonar_rate`` of the scenario,
and measures each command's latency, its arrival on the plant's clock less its stamp
(:class:`~auv_sim.free_running.LatencyStats`, in the final progress). With
``wait_for_peers`` step 0 waits until its topics matched and every other node announced
itself; ``start_delay`` s later it starts. After step N it waits for its last
acknowledgements and exits, as in lockstep.
"""
from __future__ import annotations

import json
import math
import os
import time
from typing import NoReturn

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from auv_sim.bags import cdr

from auv_sim.graph import ros_params

from auv_sim import graph_plan
from auv_sim.sea.current import OceanCurrent
from auv_sim.graph.lockstep_node import QOS, LockstepNode, run_node, stamp_of
from auv_sim.measurement import quaternion_from_yaw
from auv_sim.model import Plant, world_velocity
from auv_sim.graph.recorder_node import STATUS_TOPIC as RECORDER_STATUS_TOPIC
from auv_sim.sea.sensors import SensorNoise
from auv_sim.free_running import LatencyStats, ZohSchedule
from auv_sim.graph.markers import MarkerBuilder

STALL_REPORT = 5.0   # s without progress before the plant logs what it is waiting for


class PlantNode(LockstepNode):
    role = 'plant'
    free_capable = True

    def __init__(self, node_name: str = 'plant', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('progress_file', '')
        self.progress_file = self.get_parameter('progress_file').value
        self.declare_parameter('recorder_max_lag', 0)
        # free mode's own, declared in both modes so that the node lists them alike
        self._free_declared = (self.declare_parameter('rate', 1.0).value,
                               self.declare_parameter('start_delay', 0.0).value,
                               self.declare_parameter('wait_for_peers', False).value)
        self.recorder_max_lag = int(self.get_parameter('recorder_max_lag').value)
        if not 0 <= self.recorder_max_lag < graph_plan.QOS_DEPTH:
            raise ros_params.GraphConfigError(
                f'node {self.get_name()}: parameter recorder_max_lag='
                f'{self.recorder_max_lag} must be in 0..{graph_plan.QOS_DEPTH - 1}')
        sc = self.scenario
        self.plant = Plant.from_scenario(sc)
        self.names = [v.name for v in sc.vehicles]
        leader = sc.leader.name
        self.leader = leader

        self.clock_pub = self.plan_pub('/clock', Clock)
        self.clock_enc = cdr.ClockEncoder()
        # Publishing order of a step: what starts the longest chain first. A follower's
        # step runs guidance -> controller, the leader's controller alone, so each
        # follower's odometry and sonar go out before the leader's odometry, /clock last.
        odom = {}
        for name in self.names:
            pub = self.plan_pub(f'/{name}/odom', Odometry)
            odom[name] = (pub, cdr.OdometryEncoder('world', f'{name}/base_link'))
        sonar = {}
        for f in sc.followers:
            sonar[f.name] = self.plan_pub(f'/{f.name}/sonar/leader_pose', PoseStamped)
        self.sonar_enc = cdr.PoseStampedEncoder('world')
        order = [f.name for f in sc.followers] + [n for n in self.names if n not in sonar]
        self.publish_order = [(name, *odom[name], sonar.get(name)) for name in order]
        # The sea: the current the plant steps with (drawn at each published step, as the
        # engine draws it), the sensors' own streams, the true state beside the measured
        self.ocean = OceanCurrent(sc.current, sc.dt) if sc.current.kind != 'none' else None
        self.current = None             # (V_c, beta_c) of the step published last
        if self.ocean is not None:
            self.current_pub = self.plan_pub(graph_plan.CURRENT_TOPIC, TwistStamped)
            self.current_enc = cdr.Vector6StampedEncoder('world')
        self.noisy = sc.sensor_noise.enabled
        if self.noisy:
            index = {n: i for i, n in enumerate(self.names)}
            self.noisy_order = [
                (name, pub, enc, sonar_pub,
                 self.plan_pub(graph_plan.ground_truth_topic(name), Odometry),
                 SensorNoise.for_vehicle(sc.sensor_noise, index[name]))
                for name, pub, enc, sonar_pub in self.publish_order]

        # /sim/markers (visualization_msgs/MarkerArray) every markers_period s of
        # simulated time: for viewers (Foxglove, RViz); nothing reads it back
        self.markers_every = graph_plan.markers_every(sc)
        if self.markers_every:
            from visualization_msgs.msg import MarkerArray

            self.markers_pub = self.plan_pub(graph_plan.MARKERS_TOPIC, MarkerArray)
            self.markers = MarkerBuilder(sc)
        self.k = -1                     # step published last (-1: not started)
        self.t_start = None             # wall time of step 0
        self.t_end = None
        self.t_created = time.perf_counter()
        self._last_progress = 0.0
        self._last_advance = time.perf_counter()
        self._stall_logged = False
        # Commands: per vehicle, [received surge, received yaw], last values.
        self.received = {n: [0, 0] for n in self.names}
        self.held = {n: [0.0, 0.0] for n in self.names}
        self.odometry_every = self.sonar_every = 1
        if self.free:
            self._init_free()
            self.write_progress()
            return
        for name in self.names:
            self.plan_sub(f'/{name}/thruster/surge_force', WrenchStamped,
                          self._thruster_cb(name, 0))
            self.plan_sub(f'/{name}/thruster/yaw_moment', WrenchStamped,
                          self._thruster_cb(name, 1))
        # Statuses: last step seen per awaited node; controllers' event counts.
        self.last_step = {}
        self.counts = {}   # vehicle -> [tau_u_events, tau_r_events] of the last status
        # What to sleep on while a step's statuses are missing, the longest chain first:
        # the followers' controllers (after their guidance), then the others.
        self._status_waits = []
        for v in sorted(sc.vehicles, key=lambda v: not v.is_follower):
            node = graph_plan.plan_node_name('controller', v.name)
            self.last_step[node] = -2
            self.counts[v.name] = [0, 0]
            sub = self.plan_sub(graph_plan.status_topic(node), JointState,
                                self._controller_status_cb(node, v.name))
            self._status_waits.append((node, sub, v.is_follower))
        # The guidance nodes' and the channel's statuses are read for their announcement
        # alone (graph_plan.topic_plan says why). The subscriptions stay, at the cost of a
        # status a step each: with them destroyed as step 0 went out (each destruction
        # announced to every participant), one formation_50 run of seven stalled at
        # step 0 (with 100 ms heartbeats), the plant's messages of that step reaching
        # few of its readers.
        self._announcing = {}
        self._announced_nodes = set()
        for node in graph_plan.announce_only(sc):
            self._announcing[node] = self.plan_sub(graph_plan.status_topic(node),
                                                   JointState, self._announced_cb(node))
        if sc.is_formation:
            node = 'leader_broadcaster'
            self.last_step[node] = -2
            sub = self.plan_sub(graph_plan.status_topic(node), JointState,
                                self._status_cb(node))
            self._status_waits.append((node, sub, False))
        self.recorder_step = -1         # last step the recorder has in the bag
        self.recorder_sub = None
        if self.recording and self.recorder_max_lag:
            self.recorder_sub = self.create_subscription(
                JointState, RECORDER_STATUS_TOPIC, self._recorder_status_cb, QOS, raw=True)
            self._recorder_decode = cdr.joint_state_position_decoder()
            self._subs.append((self.recorder_sub, 1))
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

    def _recorder_status_cb(self, data):
        self.recorder_step = int(self._recorder_decode(data)[2])

    def _announced_cb(self, node):
        announced = self._announced_nodes
        decode = cdr.joint_state_position_decoder()

        def cb(data):
            # a status a step comes on from step 0 on: only the first is looked at
            if node not in announced and int(decode(data)[2]) == -1:
                announced.add(node)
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
            return len(self._announced_nodes) == len(self._announcing)
        for name in self.names:
            r, c = self.received[name], self.counts[name]
            if r[0] != c[0] or r[1] != c[1]:
                return False
        return True

    def wait_for(self):
        """The missing statuses of this step, the followers' controllers' alone while any
        of those is missing; all subscriptions (the commands) once every status is in."""
        k = self.k
        if k < 0:
            return None
        last_step = self.last_step
        missing = [(sub, first) for node, sub, first in self._status_waits
                   if last_step[node] != k]
        if not missing:
            if self._recorder_behind(k + 1):
                return [self.recorder_sub]
            return None
        return [sub for sub, first in missing if first] or [sub for sub, _ in missing]

    def _recorder_behind(self, k: int) -> bool:
        """Step k would put the plant more than ``recorder_max_lag`` steps ahead of the
        recorder."""
        return self.recorder_sub is not None and k - self.recorder_step > self.recorder_max_lag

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
            self._last_advance = time.perf_counter()   # the stall report: from step 0 on
            self._stall_logged = False
            self.t_start = time.perf_counter()
            self.publish_step(0)
            return
        n = self.n_steps
        advanced = False
        while self._step_done(self.k):
            if self.k >= n:
                self.t_end = time.perf_counter()
                self.get_logger().info(f'step {n} done; waiting for acknowledgements')
                self.finish()
                self.flush()
                self.finished = True
                self.write_progress(final=True)
                self.get_logger().info('finished')
                return
            if self._recorder_behind(self.k + 1):
                break
            held = self.held
            self.plant.step({name: (h[0], h[1]) for name, h in held.items()},
                            current=self.current)
            self.publish_step(self.k + 1)
            advanced = True
        now = time.perf_counter()
        if advanced:
            self._last_advance = now
            self._stall_logged = False
            if now - self._last_progress > 0.5:
                self._last_progress = now
                self.write_progress()
        else:
            self._maybe_report_stall()

    def publish_step(self, k: int) -> None:
        self.k = k
        sec, nsec = stamp_of(k, self.dt_ns)
        states = self.plant.states
        if self.markers_every and k % self.markers_every == 0:
            self.markers_pub.publish(self.markers.build(sec, nsec, states))
        if self.ocean is not None:
            self.current = self.ocean.step()
            cx, cy = world_velocity(*self.current)
            self.current_pub.publish(self.current_enc.pack(sec, nsec, cx, cy, 0.0, 0.0, 0.0,
                                                           0.0))
        # free mode samples at free.odometry_rate / free.sonar_rate (lockstep: every step)
        odometry = k % self.odometry_every == 0
        fix = k % self.sonar_every == 0
        if self.noisy:
            self._publish_measured(sec, nsec, states, odometry, fix)
            self.clock_pub.publish(self.clock_enc.pack(sec, nsec))
            return
        sonar = None
        if self.free and fix:
            # a free guidance acts on its odometry with the latest fix it has: the fix of
            # the same step goes out first (in lockstep each waits for both)
            xl, yl, psil = states[self.leader][:3]
            qz, qw = quaternion_from_yaw(psil)
            sonar = self.sonar_enc.pack(sec, nsec, xl, yl, qz, qw)
            for _name, _pub, _enc, sonar_pub in self.publish_order:
                if sonar_pub is not None:
                    sonar_pub.publish(sonar)
            fix = False
        for name, pub, enc, sonar_pub in self.publish_order:
            if odometry:
                x, y, psi, u, v, r = states[name]
                qz, qw = quaternion_from_yaw(psi)
                pub.publish(enc.pack(sec, nsec, x, y, qz, qw, u, v, r))
            if sonar_pub is not None and fix:
                if sonar is None:
                    xl, yl, psil = states[self.leader][:3]
                    qz, qw = quaternion_from_yaw(psil)
                    sonar = self.sonar_enc.pack(sec, nsec, xl, yl, qz, qw)
                sonar_pub.publish(sonar)
        self.clock_pub.publish(self.clock_enc.pack(sec, nsec))

    def _publish_measured(self, sec: int, nsec: int, states, odometry: bool = True,
                          fix: bool = True) -> None:
        """Step k's sensors with noise: per vehicle the true state on ground_truth, the
        measured one on odom (one odometry draw), a follower's sonar of the leader's true
        pose (one sonar draw, held when dropped); free mode: the odometry and its truth
        when ``odometry``, the sonar when ``fix``."""
        leader = states[self.leader][:3]
        for name, pub, enc, sonar_pub, truth_pub, sensors in self.noisy_order:
            measured = None
            if odometry:
                x, y, psi, u, v, r = states[name]
                qz, qw = quaternion_from_yaw(psi)
                truth_pub.publish(enc.pack(sec, nsec, x, y, qz, qw, u, v, r))
                (x, y, psi), (u, v, r) = sensors.odometry((x, y, psi), (u, v, r))
                qz, qw = quaternion_from_yaw(psi)
                measured = enc.pack(sec, nsec, x, y, qz, qw, u, v, r)
                if not self.free:
                    pub.publish(measured)
            if sonar_pub is not None and fix:
                xl, yl, psil = sensors.sonar(leader)
                qz, qw = quaternion_from_yaw(psil)
                sonar_pub.publish(self.sonar_enc.pack(sec, nsec, xl, yl, qz, qw))
            if measured is not None and self.free:     # after its fix, as above
                pub.publish(measured)

    # -- free driver ----------------------------------------------------------------
    def _init_free(self) -> None:
        """Free mode: the plant integrates on its own clock, ``rate`` times real time,
        applies each command from its arrival and measures its latency."""
        sc = self.scenario
        name = self.get_name()
        self.rate = self._free_declared[0]
        if isinstance(self.rate, bool) or not isinstance(self.rate, (int, float)) \
                or not math.isfinite(self.rate) or self.rate <= 0:
            raise ros_params.GraphConfigError(f'node {name}: parameter rate={self.rate!r}: '
                                              'a real-time factor > 0')
        self.rate = float(self.rate)
        self.start_delay = self._free_declared[1]
        if isinstance(self.start_delay, bool) or not isinstance(self.start_delay, (int, float)) \
                or not 0 <= self.start_delay < math.inf:
            raise ros_params.GraphConfigError(f'node {name}: parameter start_delay='
                                              f'{self.start_delay!r}: seconds >= 0')
        self.wait_for_peers = bool(self._free_declared[2])
        # with wait_for_peers, step 0 also waits for every other node's announcement
        # (its own topics matched, auv-etc run --free gives them announce: true)
        self._announcing = {}
        self._announced_nodes = set()
        if self.wait_for_peers:
            for node in graph_plan.graph_nodes(sc, self.recording):
                if node.role not in ('plant', 'recorder'):
                    self._announcing[node.name] = self.plan_sub(
                        graph_plan.status_topic(node.name), JointState,
                        self._announced_cb(node.name))
        self.odometry_every, self.sonar_every = sc.free.every(sc.dt)
        self.zoh = ZohSchedule(self.plant, self.dt_ns)
        self.latency = LatencyStats(sc.dt)
        self._wall0 = None
        self._ready_at = None
        for v in self.names:
            for channel, suffix in enumerate(('surge_force', 'yaw_moment')):
                self.plan_sub(f'/{v}/thruster/{suffix}', WrenchStamped,
                              self._free_thruster_cb(v, channel))
        # a tick a step, on the steady clock: the plant is the run's time source
        self.timer = self.create_timer(sc.dt / self.rate, self.free_poll,
                                       clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'free-running at {self.rate:g}x real time; odometry every '
            f'{self.odometry_every} step(s), sonar every {self.sonar_every}')

    def _sim_ns(self, now: float) -> int:
        """The plant's clock (ns of simulated time) at wall time ``now``."""
        return int((now - self._wall0) * self.rate * 1e9) if self._wall0 is not None else 0

    def _free_thruster_cb(self, name: str, channel: int):
        decode = cdr.vector6_stamped_decoder()
        field = 2 if channel == 0 else 7         # wrench.force.x, wrench.torque.z
        zoh, latency, received = self.zoh, self.latency, self.received[name]

        def cb(data):
            arrival = self._sim_ns(time.perf_counter())
            fields = decode(data)
            zoh.command(name, channel, fields[field], arrival)
            stamp = fields[0] * 1_000_000_000 + fields[1]
            latency.add((arrival - stamp) / 1e9, stamp)
            received[channel] += 1
        return cb

    def free_poll(self) -> None:
        """The tick of the plant's timer (a step's period on the steady clock): every step
        that is due integrated (commands held from their arrival) and published; at the
        start, step 0 once the peers matched (``wait_for_peers``) and ``start_delay`` s
        passed, at a tick, which is the plant's time zero; after step N, the end. A step
        is due at the tick nearest its time: the ticks keep the phase of the first,
        and a tick that comes a little early must not leave its step to the next."""
        if self.finished:
            return
        now = time.perf_counter()
        if self.k < 0:
            if self.wait_for_peers and not (
                    self.matched() and len(self._announced_nodes) == len(self._announcing)):
                self._maybe_report_stall()
                return
            if self._ready_at is None:
                self._ready_at = now
                self.get_logger().info('publishers and subscriptions matched' + (
                    '; every node announced' if self._announcing else ''))
            if now - self._ready_at < self.start_delay:
                return
            self._wall0 = self.t_start = now
            self.publish_step(0)
            # the announcements are in: their statuses are the recorder's from now on
            for sub in self._announcing.values():
                self.destroy_subscription(sub)
            self._subs = [(s, n) for s, n in self._subs
                          if s not in self._announcing.values()]
            return
        n, dt_ns = self.n_steps, self.dt_ns
        due = self._sim_ns(now) + dt_ns // 2
        while self.k < n and (self.k + 1) * dt_ns <= due:
            self.zoh.step(current=self.current)
            self.publish_step(self.k + 1)
        if self.k >= n:
            self.t_end = time.perf_counter()
            lat = self.latency.summary()
            self.get_logger().info(
                f'step {n} done: {lat["count"]} commands, latency p50 {_ms(lat["p50"])} '
                f'p99 {_ms(lat["p99"])} max {_ms(lat["max"])}, {lat["late"]} later than '
                f'dt; waiting for acknowledgements')
            self.flush()
            self.finished = True
            self.write_progress(final=True)
            self.get_logger().info('finished')
        elif now - self._last_progress > 0.5:
            self._last_progress = now
            self.write_progress()

    # -- reporting ------------------------------------------------------------------
    def _maybe_report_stall(self) -> None:
        now = time.perf_counter()
        if now - self._last_advance < STALL_REPORT or self._stall_logged:
            return
        self._stall_logged = True
        if self.free:       # before step 0: its topics, the others' announcements
            what = '; '.join(self.unmatched() + [
                f'{node} to announce itself' for node in self._announcing
                if node not in self._announced_nodes])
        elif not self.announced:
            what = '; '.join(self.unmatched())
        else:
            k = self.k
            parts = [f'{node} at {step}' for node, step in self.last_step.items()
                     if step != k]
            if k < 0:
                parts += [f'{node} to announce itself' for node in self._announcing
                          if node not in self._announced_nodes]
            parts += [f'{v} commands {self.received[v]} of {self.counts[v]}'
                      for v in self.names if self.received[v] != self.counts[v]]
            if self._recorder_behind(k + 1):
                parts.append(f'the recorder (at step {self.recorder_step})')
            what = ', '.join(parts)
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
            if self.free:
                data['latency'] = self.latency.summary()
                data['rate'] = self.rate
        tmp = self.progress_file + '.tmp'
        with open(tmp, 'w') as fh:
            json.dump(data, fh)
        os.replace(tmp, self.progress_file)


def _ms(seconds) -> str:
    return 'n/a' if seconds is None else f'{1e3 * seconds:.1f} ms'


def main(args=None) -> NoReturn:
    """The ``plant`` executable (``ros2 run auv_etc plant``): the plant node, which steps
    every vehicle and paces the run, until the run ends
    (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
