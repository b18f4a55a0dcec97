"""The five stages of a step k (doc/explanation/design.md), on the core objects the ROS nodes use.

=============  ==========================  ==============================================
stage          :class:`Stages` method      shared with (node)
=============  ==========================  ==============================================
1 measurement  :meth:`Stages.measure`      :func:`auv_sim.measurement.roundtrip_yaw`,
                                           :class:`auv_sim.sea.sensors.SensorNoise`,
                                           :class:`auv_sim.sea.current.OceanCurrent`
                                           (plant node; the controller node decodes the
                                           same quaternion)
2 broadcaster  :meth:`Stages.broadcast`    :meth:`.LeaderBroadcaster.step` (broadcaster
                                           node), :class:`.AcousticLink` (acoustic
                                           channel node)
3 guidance     :meth:`Stages.guide`        :meth:`.FollowerGuidance.step_raw` (guidance
                                           node, through ``step``),
                                           :func:`auv_sim.measurement.roundtrip_yaw`; the
                                           leader's ``Reference.at_raw`` (its controller
                                           node's ``step`` computes the same)
4 controller   :meth:`Stages.control`      :meth:`.VehicleController.step_raw` (controller
                                           node, through ``step``)
5 plant        :meth:`Stages.integrate`    :meth:`auv_sim.model.Plant.step`'s arithmetic
                                           (plant node): ``saturate``,
                                           ``rk4_plant_step[_with_current]``
=============  ==========================  ==============================================

Within a stage the vehicles go in scenario order (leader first). Each vehicle's objects
are its own (its controller, guidance, trigger, sensor streams), so the order across
vehicles changes no value; it decides only which of two failing calls of one step raises
first.
"""
from __future__ import annotations

import numpy as np

from auv_control.controller import VehicleController
from auv_formation.broadcaster import LeaderBroadcaster
from auv_formation.guidance import FollowerGuidance
from auv_sim.measurement import roundtrip_yaw
from auv_sim.model import (Plant, rk4_plant_step, rk4_plant_step_with_current, saturate,
                            world_velocity)
from auv_sim.sea.channel import AcousticLink
from auv_sim.sea.current import OceanCurrent
from auv_sim.sea.sensors import SensorNoise

#: Leader velocity (u, v, r) the followers use before the first broadcast reaches them.
AT_REST = (0.0, 0.0, 0.0)


class Stages:
    """One scenario's vehicles and their core objects, stepped one stage at a time.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario

    Attributes
    ----------
    names : list of str
        Every vehicle, scenario order (the leader or single AUV first).
    followers : list of str
    plant : auv_sim.model.Plant
        Its parameters; its states are x_0 until :meth:`finish` gives it x_N.
    states : list of tuple of float
        The true states x_k per vehicle (x m, y m, psi rad, u m/s, v m/s, r rad/s).
    controllers : list of VehicleController
        Per vehicle, scenario order.
    broadcaster : LeaderBroadcaster or None
        None unless a formation.
    link : AcousticLink or None
        The acoustic channel (None: the ideal one, one step of latency).
    sensors : list of SensorNoise or None
        Per vehicle with ``sensor_noise:`` on.
    ocean : OceanCurrent or None
    broadcast_values : list of (float, float, float)
        Every broadcast (u, v, r) sampled, m/s and rad/s.
    received : list of int
        Ideal channel: the sample step of every broadcast the followers receive.
    deliveries : dict[str, list[tuple[int, int]]]
        Acoustic channel, per follower: (delivery step, sample step) of every delivery.
    held_changes : dict[str, list[tuple[int, tuple]]]
        Acoustic channel, per follower: the steps at which the velocity it holds changed
        (a newer sample arrived) and the value held from then on.
    current_rows : list of (float, float)
        World velocity (c_x, c_y) of the current of every step drawn, m/s.
    """

    def __init__(self, scenario) -> None:
        self.N = scenario.steps
        self.dt = scenario.dt
        self.names = [v.name for v in scenario.vehicles]
        self.followers = [v.name for v in scenario.followers]
        self.plant = Plant.from_scenario(scenario)
        p = self.plant.params
        self.states = [self.plant.states[n] for n in self.names]
        self._coeffs = (self.plant.dt, p.a, p.b, p.c, p.d, p.kappa)
        self._limits = (p.tau1_max, p.tau2_max)
        self.controllers = [VehicleController(scenario, n) for n in self.names]
        self._control_steps = [c.step_raw for c in self.controllers]
        #: Whether the vehicles filter their odometry (stage 1b, :meth:`navigate`).
        self.navigating = scenario.navigation_filter.kind != 'none'
        self._navigate = ([c.navigate for c in self.controllers] if self.navigating
                          else None)
        self._leader_reference = self.controllers[0].reference.at_raw
        formation = scenario.is_formation
        self.broadcaster = LeaderBroadcaster(scenario) if formation else None
        self._guide_steps = [FollowerGuidance(scenario, f).step_raw for f in self.followers]
        self._guide_index = list(enumerate(self._guide_steps, start=1))
        nf = len(self.followers)
        self.broadcast_values = []
        self.received = []
        self._visible = [AT_REST] * nf
        #: per follower, the sample step of the velocity it holds (-1: none yet), and that
        #: of the velocity visible at the coming step over the ideal link
        self.visible_samples = [-1] * nf
        self._sent_samples = [-1] * nf
        self.link = (AcousticLink(scenario.channel, self.followers,
                                  rng=np.random.default_rng(scenario.channel.seed))
                     if formation and scenario.channel.kind != 'ideal' else None)
        self.deliveries = {f: [] for f in self.followers}
        self.held_changes = {f: [] for f in self.followers}
        self._held_sample = [-1] * nf
        self.ocean = (OceanCurrent(scenario.current, self.dt)
                      if scenario.current.kind != 'none' else None)
        self.current = None           # (V_c, beta_c) of this step; None: no current
        self.current_rows = []
        self.sensors = ([SensorNoise.for_vehicle(scenario.sensor_noise, i)
                         for i in range(len(self.names))]
                        if scenario.sensor_noise.enabled else None)

    def measure(self, k: int) -> tuple[list, list, list]:
        """Stage 1: what every vehicle's odometry and each follower's sonar carry at k.

        Psi goes through the odometry quaternion and back; with ``sensor_noise:`` vehicle
        i's odometry adds its own stream's noise first, and each follower's sonar sees the
        leader's true pose through its own (dropouts hold the last pose). With
        ``current:`` the current of step k is drawn here, as the plant node draws it when
        it publishes step k (the one of step N is drawn and recorded, not used).

        Parameters
        ----------
        k : int
            Step (only the current's order depends on it: one draw per call).

        Returns
        -------
        x : list of tuple of 6 float
            True states x_k per vehicle (x m, y m, psi rad, u m/s, v m/s, r rad/s); the
            list :attr:`states` is (:meth:`integrate` makes a new one).
        measured : list of tuple of 6 float
            Per vehicle, psi in (-pi, pi].
        sonar : list of tuple of 3 float
            Per follower: the leader's pose (x m, y m, psi rad) it measures.
        """
        x = self.states
        if self.ocean is not None:
            self.current = self.ocean.step()
            self.current_rows.append(world_velocity(*self.current))
        if self.sensors is None:
            # auv_sim.measurement.measure, spelled out: a call per vehicle and step costs
            # ~1 % of a run
            rt = roundtrip_yaw
            measured = [(s[0], s[1], rt(s[2]), s[3], s[4], s[5]) for s in x]
            return x, measured, [measured[0][:3]] * len(self.followers)
        measured = [_odometry(s, n) for s, n in zip(x, self.sensors)]
        leader = x[0][:3]
        sonar = [_sonar(leader, n) for n in self.sensors[1:]]
        return x, measured, sonar

    def navigate(self, k: int, measured) -> list:
        """Stage 1b (``navigation_filter:``): every vehicle's estimate after its filter's
        update with the odometry of step k (:meth:`.VehicleController.navigate`, which its
        controller node runs); the list ``measured`` itself when the filter is off."""
        if self._navigate is None:
            return measured
        return [nav(k, m) for nav, m in zip(self._navigate, measured)]

    def broadcast(self, k: int, x, leader_measured) -> list | None:
        """Stage 2: the communication trigger on the leader's measured (u, v, r).

        Ideal channel: a broadcast sampled at k becomes visible at k + 1. Acoustic: it is
        offered to the link with the leader's true (x, y), the link is stepped with every
        follower's true (x, y), and each follower holds the newest sample delivered.

        Parameters
        ----------
        k : int
        x : list of tuple of 6 float
            True states x_k per vehicle.
        leader_measured : tuple of 6 float

        Returns
        -------
        list of tuple of 3 float or None
            Per follower, the leader velocity (u m/s, v m/s, r rad/s) it may use at k
            (a new list whenever a value changes: rows keep the list of their step);
            None without a formation.
        """
        if self.broadcaster is None:
            return None
        sent = self.broadcaster.step(k, leader_measured)
        if self.link is not None:
            return self._through_link(k, x, sent)
        visible = self._visible
        self.visible_samples = self._sent_samples
        if sent is not None:
            self.broadcast_values.append(sent)
            if k < self.N:
                self.received.append(k)
            self._visible = [sent] * len(self.followers)
            self._sent_samples = [k] * len(self.followers)
        return visible

    def _through_link(self, k: int, x, sent) -> list:
        """:meth:`broadcast` over the acoustic link: offer, step, hold what arrived."""
        t_k = k * self.dt
        link = self.link
        if sent is not None:
            self.broadcast_values.append(sent)
            # the true position: the sound leaves from where the leader is
            link.offer(k, t_k, sent, (x[0][0], x[0][1]))
        held = self._visible
        positions = {f: (s[0], s[1]) for f, s in zip(self.followers, x[1:])}
        for d in link.step(k, t_k, positions):
            f = d.follower
            fi = self.followers.index(f)
            self.deliveries[f].append((k, d.sample_step))
            if d.sample_step > self._held_sample[fi]:
                if held is self._visible:
                    held = list(held)
                self._held_sample[fi] = d.sample_step
                held[fi] = tuple(d.velocity.tolist())
                self.held_changes[f].append((k, held[fi]))
        self._visible = held
        self.visible_samples = self._held_sample
        return held

    def guide(self, k: int, measured, sonar, visible) -> list:
        """Stage 3: every follower's guidance (then its v_fd advances to k + 1), and the
        reference every vehicle tracks at k.

        Parameters
        ----------
        k : int
        measured : list of tuple of 6 float
            Per vehicle (the followers' own measured states are used).
        sonar : list of tuple of 3 float
            Per follower, the leader's measured pose.
        visible : list of tuple of 3 float or None
            Per follower, the last broadcast it may use (its sample step in
            ``visible_samples``, set by :meth:`broadcast`: what a tracker that takes a
            broadcast from its sample time re-runs from).

        Returns
        -------
        list of tuple of 9 float
            Per vehicle (x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, vdot_d, rdot_d): the
            leader's (or single AUV's) from the scenario's schedule or goal (its
            ``Reference.at_raw``, what its controller would compute itself), then each
            follower's guidance output as its controller receives it over
            ``/<f>/reference``: psi_fd round-tripped through the quaternion; its
            (x_fd, y_fd) is the slot (112).
        """
        rt = roundtrip_yaw
        refs = [self._leader_reference(k)]
        samples = self.visible_samples
        for i, step in self._guide_index:
            r = step(k, measured[i], sonar[i - 1], visible[i - 1], samples[i - 1])
            refs.append((r[0], r[1], rt(r[2]), r[3], r[4], r[5], r[6], r[7], r[8]))
        return refs

    def control(self, k: int, measured, refs) -> list:
        """Stage 4: every vehicle's controller (law, actuator trigger, auxiliary states
        advanced to k + 1).

        Parameters
        ----------
        k : int
        measured : list of tuple of 6 float
            Per vehicle.
        refs : list of tuple of 9 float
            Per vehicle, from :meth:`guide`.

        Returns
        -------
        list of tuple of 9 float
            Per vehicle, :meth:`.VehicleController.step_raw`: (tau1, tau2, tau1_hat,
            tau2_hat, event_u, event_r, x_e, y_e, psi_e).
        """
        return [step(k, m, r) for step, m, r in zip(self._control_steps, measured, refs)]

    def integrate(self, outs) -> None:
        """Stage 5: x_k -> x_{k+1}, one RK4 step per vehicle holding sat(tau_hat_k) (and
        the current of step k) over [t_k, t_{k+1}): the arithmetic of :meth:`.Plant.step`
        (the plant node's), on :attr:`states` (:meth:`finish` hands them to the plant).

        Parameters
        ----------
        outs : list of tuple of 9 float
            Per vehicle, from :meth:`control` (the held command is fields 2 and 3).
        """
        # a new list: the row of step k keeps x_k; stepped in place, so that a vehicle
        # whose step raised leaves the others' x_{k+1} for the culprit's search
        states = self.states = list(self.states)
        dt, a, b, c, d, kappa = self._coeffs
        t1m, t2m = self._limits
        if self.current is None:
            for i, o in enumerate(outs):
                states[i] = rk4_plant_step(states[i], saturate(o[2], t1m),
                                           saturate(o[3], t2m), dt, a, b, c, d, kappa)
        else:
            V_c, beta_c = self.current
            for i, o in enumerate(outs):
                states[i] = rk4_plant_step_with_current(
                    states[i], saturate(o[2], t1m), saturate(o[3], t2m), dt, a, b, c, d,
                    kappa, V_c, beta_c)

    def finish(self) -> None:
        """After step N: the plant holds x_N (:meth:`integrate` steps a local list)."""
        for n, x in zip(self.names, self.states):
            self.plant.states[n] = x
        self.plant.k += self.N


def _odometry(state, sensors: SensorNoise) -> tuple:
    """One vehicle's noisy odometry: the noise added to the true state, then psi through
    the quaternion (the plant node publishes the noisy heading)."""
    s = state
    (x, y, psi), (u, v, r) = sensors.odometry((s[0], s[1], s[2]), (s[3], s[4], s[5]))
    return (x, y, roundtrip_yaw(psi), u, v, r)


def _sonar(leader_pose, sensors: SensorNoise) -> tuple:
    """One follower's noisy sonar of the leader's true pose, psi through the quaternion."""
    x, y, psi = sensors.sonar(leader_pose)
    return (x, y, roundtrip_yaw(psi))
