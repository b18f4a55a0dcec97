"""Follower guidance: slot (112), LOS heading (113)-(116) or integral LOS, virtual
structure (122).

For follower i with offset L = (L_x, L_y) in the leader's body frame, at step k:

- slot (112)/(117), thesis note 3: ``p_fd = p_l + R(psi_l) L`` (world frame, m);
- LOS errors (113)/(114): ``(e_x, e_y) = R(psi_l)^T (p_f - p_l) - L``, the follower's
  position error in the leader frame (m);
- LOS heading (115)/(116): ``psi_fd = psi_l - atan(e_y / Delta)``,
  ``Delta = k_D1 + k_D2 sgn(e_x - e_y)`` (sgn(0) = 0), which needs k_D1 > k_D2 >= 0;
- virtual structure (122), thesis note 4: ``u_fd = sqrt(u_l^2 + v_l^2 + r_l^2 |L|^2 - v_fd^2)``
  (radicand clipped at 0), ``r_fd = r_l``, ``vdot_fd = -c u_fd r_fd - b v_fd``.

(u_l, v_l, r_l) is the last broadcast the follower has received (doc/explanation/design.md,
step 3); it is piecewise constant, so the guidance treats it as held over each step. The
desired sway v_fd is the guidance's own state (v_fd(0) = 0), advanced to step k + 1 by one
RK4 step of
``vdot_fd = -c r_l sqrt(S - v_fd^2) - b v_fd`` with ``S = u_l^2 + v_l^2 + r_l^2 |L|^2`` held.

Accelerations handed to the controller (deterministic from the guidance state, no
numerical differentiation): ``rdot_fd = 0`` (r_l held), ``vdot_fd`` from (122), and
``udot_fd = d/dt sqrt(S - v_fd^2) = -v_fd vdot_fd / u_fd`` with S held (0 when u_fd = 0).
The jumps of u_fd at broadcast instants are not differentiated.

``formation.guidance: slot`` replaces the LOS heading and the virtual
structure by the slot as a full reference (:func:`auv_formation.kernels.slot_reference`):
a virtual AUV at the slot, heading along the slot's course less its drift angle, with the
speeds of (122) for the rigid slot's exact speed and r_fd = r_l, so that a formation whose
leader stops (and says so) is point-stabilized.

A formation that stops at a goal (the leader's ``reference.kind: goal``;
:attr:`auv_sim.scenario.schema.Scenario.formation_goal`) has its slots at the goal: every
guidance takes the goal (x_g, y_g, psi_g) for the leader's pose and (0, 0, 0) for its
velocity, so that the slot is the follower's station ``p_g + R(psi_g) L``, fixed, and the
follower stabilizes to it instead of chasing the leader, whose point stabilization swings
its heading (0.42 rad peak to peak on formation_stabilize, 2.9 m at a slot 7.1 m off).
The broadcast is received and reported, not used.

``formation.guidance: ilos`` replaces the LOS heading (115) by integral LOS (ILOS;
:func:`auv_formation.kernels.ilos_heading`), the slot and the virtual-structure speeds
(122) staying as in LOS:

- ``psi_fd = psi_l - atan((e_y + sigma y_int) / Delta)``, Delta of (116);
- ``y_int' = Delta e_y / ((e_y + sigma y_int)^2 + Delta^2)``, y_int(0) = 0, advanced to
  step k + 1 by one RK4 step with e_y and Delta held;
- sigma >= 0 (m/s; ``formation.ilos.sigma``): y_int is in s, sigma y_int in m. The
  denominator is the law's own anti-windup: y_int integrates slowly while the follower is
  far off its line. sigma = 0 is (115) to the last bit.

Borhaug, Pavlov and Pettersen, "Integral LOS control for path following of underactuated
marine surface vessels in the presence of constant ocean currents", Proc. 47th IEEE CDC,
2008, pp. 4984-4991; the same law in Caharija et al., "Integral line-of-sight guidance and
control of underactuated marine vehicles: theory, simulations, and experiments", IEEE
Trans. Control Systems Technology 24(5), 2016, pp. 1623-1642. What was checked: both
equations above, with sigma > 0 and Delta > 0 the law's only stated requirements, as
Pettersen's encyclopedia entry "Underactuated marine control systems" (Encyclopedia of
Systems and Control, Springer) prints them, citing Borhaug et al. (2008); the same two
equations in Fossen's MSS toolbox (``ILOSpsi``, after Borhaug et al. 2008). What could not
be checked here (neither paper's full text was at hand): the explicit gain bounds of
Caharija et al.'s theorem, of the form 0 < sigma < U_rd - V_max with a lower bound on
Delta in terms of U_rd + V_max + sigma and of the sway dynamics (U_rd the relative surge
speed, V_max the current's speed bound), quoted here from memory, not from the paper. The
paper's analysis is path following of one fixed straight line with a heading autopilot;
here the line is the slot's, it moves and turns with the leader, and the follower's
controller tracks the whole slot reference (position too), so its guarantees do not carry
over.

The closed-form steady state (a test checks it): on a straight line with speed U through
the water along the heading and a current V_y across the line (``|V_y| < U``), the cross-track
rate U sin(psi - gamma) + V_y vanishes at e_y = 0 with tan(psi - gamma) =
-sigma y_int / Delta, so ``sigma y_int -> Delta V_y / sqrt(U^2 - V_y^2)``: the heading
crabs into the current and e_y -> 0, where LOS keeps e_y = Delta V_y / sqrt(U^2 - V_y^2).
Linearized about it (k_D2 = 0), e_y'' + (U / Delta) e_y' + (U sigma / Delta^2) e_y = 0:
damping ratio sqrt(U / sigma) / 2, critical at sigma = U / 4.

The switching Delta of (116) and the integral do not mix well: where e_x - e_y changes
sign Delta jumps between k_D1 - k_D2 and k_D1 + k_D2, and with a crab angle
atan(sigma y_int / Delta) held by the integral, psi_fd jumps with it. On formation_etc in
a 0.2 m/s current towards pi/2 follower_1 then has bursts of error (up to 1.1 m at sigma = 0.25 m/s,
where its mean error after 150 s is 0.30 m against LOS's 0.20 m); with k_D2 = 0 (a constant
Delta, the papers') the same runs are smooth and the error falls as sigma grows up to
0.5 m/s. Hence the default sigma = 0.05 m/s (:class:`auv_sim.scenario.schema.IlosConfig`): with
the thesis's k_D1 = 3 m, k_D2 = 1 m it gave the lowest mean error after 150 s summed over
both followers and six seas (calm, 0.2 m/s constant currents towards 0, pi/4, pi/2, pi,
a Gauss-Markov current): 1.80 m against LOS's 2.94 m, the largest error after 150 s
0.36 m against 0.49 m. Most of that gain is there in calm water too (0.21 and 0.28 m with
LOS, 0.12 and 0.16 m with ILOS): the integral also takes out the offset LOS keeps on the
formation's circle, not only a current's.

The arithmetic is :mod:`auv_formation.kernels` (one copy: scalar engine, node and batched
engine).
"""
from __future__ import annotations

import math
from array import array
from typing import NamedTuple

from auv_control.estimator_kernels import (TRK_HS, TRK_SIZE, tracker_predict, tracker_prior,
                                           tracker_record, tracker_replay, tracker_update,
                                           tracker_velocity)
from auv_control.reference import Reference
from auv_formation.kernels import (ilos_heading, slot_and_los, slot_reference,
                                   virtual_structure)
from auv_sim.validation import AuvEtcError


class GuidanceError(AuvEtcError):
    """Invalid follower set-up."""


def tracker_history(scenario) -> int:
    """Steps the followers' leader tracker keeps for the broadcast's age
    (:func:`auv_control.estimator_kernels.tracker_replay`): as far back as a broadcast's
    sample time can be known, the ideal link's one step (and the step now), an acoustic
    link's time tag's span (``2**time_tag_bits * time_tag_resolution``, 25.6 s by
    default), at most the run's; 0 without the navigation filter, with
    ``navigation_filter.broadcast_age: arrival`` (the default: a broadcast is taken from
    its arrival), or over a link whose frames carry no time tag (their age is not known)."""
    nf = scenario.navigation_filter
    if nf.kind == 'none' or nf.broadcast_age == 'arrival' or not scenario.is_formation:
        return 0
    channel = scenario.channel
    if channel.kind == 'ideal':
        return 2
    enc = channel.encoding
    if enc.time_tag_bits == 0:
        return 0
    span = (2 ** enc.time_tag_bits) * enc.time_tag_resolution
    return min(math.ceil(span / scenario.dt), scenario.steps) + 2


class GuidanceOutput(NamedTuple):
    """One guidance step.

    Attributes
    ----------
    reference : Reference
        Follower reference at step k (x_fd, y_fd = slot; psi_fd; u_fd, v_fd, r_fd; accels),
        before the quaternion round trip of psi_fd that the topic applies.
    slot : (float, float)
        Desired position (112), m.
    los_error : (float, float)
        (e_x, e_y) of (114), m.
    leader_velocity : (float, float, float)
        (u_l_hat, v_l_hat, r_l_hat) used, m/s, m/s, rad/s.
    """

    reference: Reference
    slot: tuple[float, float]
    los_error: tuple[float, float]
    leader_velocity: tuple[float, float, float]


def slot_position(leader_pose, offset) -> tuple[float, float]:
    """(112): leader position plus the offset rotated by the leader heading (m)."""
    xl, yl, pl = leader_pose
    return slot_and_los(xl, yl, pl, xl, yl, offset[0], offset[1], 1.0, 0.0)[:2]


def los_heading(leader_pose, follower_xy, offset, k_D1: float, k_D2: float
                ) -> tuple[float, float, float]:
    """(113)-(116): returns (psi_fd, e_x, e_y) (rad, m, m)."""
    xl, yl, pl = leader_pose
    return slot_and_los(xl, yl, pl, follower_xy[0], follower_xy[1], offset[0], offset[1],
                        k_D1, k_D2)[2:]


class FollowerGuidance:
    """Guidance of one follower; holds the desired-sway state v_fd and, with
    ``guidance: ilos``, the integral state y_int (s).

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
    follower_name : str
        ``follower_<i>`` with an ``offset`` in the scenario.
    """

    def __init__(self, scenario, follower_name: str, *, sampled: bool = False) -> None:
        by_name = {v.name: v for v in scenario.vehicles}
        v = by_name.get(follower_name)
        if v is None or not v.is_follower:
            raise GuidanceError(f'{follower_name!r} is not a follower of scenario '
                                f'{scenario.name!r}')
        if v.offset is None:
            raise GuidanceError(f'vehicles.{follower_name}.offset is required')
        self.name = follower_name
        self.offset = (float(v.offset[0]), float(v.offset[1]))
        self.k_D1, self.k_D2 = float(scenario.los.k_D1), float(scenario.los.k_D2)
        if not (self.k_D2 >= 0.0 and self.k_D1 - self.k_D2 > 0.0):
            raise GuidanceError(f'los: need k_D1 > k_D2 >= 0 so that Delta > 0, got '
                                f'k_D1={self.k_D1!r}, k_D2={self.k_D2!r}')
        self.b, self.c = float(scenario.model.b), float(scenario.model.c)
        self.dt = float(scenario.dt)
        self.L2 = self.offset[0] ** 2 + self.offset[1] ** 2
        self.kind = scenario.guidance
        self.sigma = float(scenario.ilos.sigma)
        if not self.sigma >= 0.0 or self.sigma == float('inf'):
            raise GuidanceError(f'formation.ilos.sigma: need a finite sigma >= 0, got '
                                f'{self.sigma!r}')
        self.v_fd = 0.0
        #: the formation's goal (x, y, psi) when it stops at one: the slot is its station
        self.station = scenario.formation_goal
        nf = scenario.navigation_filter
        # navigation filter on: the leader's pose from a Kalman tracker of the sonar
        self.tracker = None
        if nf.kind != 'none':
            self.tracker = [0.0] * TRK_SIZE
            tracker_prior(self.tracker, 0, nf.initial_std)
        self._tracker_R = (nf.sonar[0] ** 2, nf.sonar[1] ** 2, nf.sonar[2] ** 2)
        self._tracker_q = tuple(q ** 2 for q in nf.leader_process)
        # the tracker's history for the broadcast's age: H steps, n kept so far, and the
        # sample time of the velocity it was last replayed with
        self._H = tracker_history(scenario)
        self._hist = array('d', bytes(8 * self._H * TRK_HS)) if self._H else None
        self._hn = 0
        self._velocity_sample = -1
        if self.tracker is None:
            self.step_raw = self._guide
        self.y_int = 0.0
        self._k_next = 0
        self.sampled = bool(sampled)
        self._pending = None

    def step(self, k: int, own_measured_state, leader_measured_pose,
             leader_velocity_hat=(0.0, 0.0, 0.0), leader_velocity_sample=None
             ) -> GuidanceOutput:
        """Guidance of step k, then v_fd (and y_int) advance to step k + 1.

        Parameters
        ----------
        k : int
            Control step, 0, 1, 2, ... in order.
        own_measured_state : sequence of >= 2 float
            Follower's measured state (only x, y are used), m.
        leader_measured_pose : (float, float, float)
            Leader (x, y, psi) from the sonar at step k.
        leader_velocity_hat : (float, float, float)
            Last received broadcast (u_l, v_l, r_l); (0, 0, 0) before the first.
        leader_velocity_sample : int, optional
            The step it was sampled at (its time tag; free-running: ns since time zero),
            -1 or None before the first. With the navigation filter, a newer one than the
            last re-runs the leader tracker from that step with it (:meth:`step_raw`).
        """
        r = self.step_raw(k, own_measured_state, leader_measured_pose, leader_velocity_hat,
                          leader_velocity_sample)
        ref = Reference(*r[:9])
        return GuidanceOutput(ref, (r[0], r[1]), (r[9], r[10]), r[11:14])

    def step_raw(self, k: int, own_measured_state, leader_measured_pose,
                 leader_velocity_hat=(0.0, 0.0, 0.0), leader_velocity_sample=None) -> tuple:
        """:meth:`step` returning one flat tuple (the engine's fast path):
        ``(x_fd, y_fd, psi_fd, u_fd, v_fd, r_fd, udot_fd, vdot_fd, rdot_fd, e_x, e_y, u_l,
        v_l, r_l)``; the first nine are the :class:`.Reference`, (x_fd, y_fd) the slot.
        With the navigation filter on, the leader's pose is the tracker's: updated with
        step k's sonar, then predicted to k + 1 with the leader velocity held over the
        step and the drift it estimates (:func:`.tracker_predict`); the guidance takes the
        broadcast plus that drift for the leader's velocity (:func:`.tracker_velocity`:
        its motion over ground, which the slot's is). The instance's ``step_raw`` is
        ``_guide`` itself without the filter, one call less a step.

        The broadcast's age: a velocity sampled at an earlier step than the one the tracker
        last took (``leader_velocity_sample``) is the leader's from that step on, where the
        tracker predicted with the velocity it held then. So the tracker keeps every
        step's state, sonar sample and dt back as far as a sample time can be known
        (:func:`tracker_history`), and re-runs them from the sample's step with the new
        velocity before this step's update (:func:`.tracker_replay`); over the ideal link
        that is the one step a broadcast takes."""
        trk = self.tracker
        hist = self._hist
        if hist is not None:
            if leader_velocity_sample is not None and \
                    leader_velocity_sample > self._velocity_sample:
                self._velocity_sample = leader_velocity_sample
                tracker_replay(trk, 0, hist, 0, self._H, self._hn, leader_velocity_sample,
                               leader_velocity_hat[0], leader_velocity_hat[1],
                               leader_velocity_hat[2], *self._tracker_R, *self._tracker_q)
            tracker_record(hist, 0, self._H, self._hn, trk, 0, k, leader_measured_pose[0],
                           leader_measured_pose[1], leader_measured_pose[2], self.dt)
            self._hn += 1
        tracker_update(trk, 0, leader_measured_pose[0], leader_measured_pose[1],
                       leader_measured_pose[2], *self._tracker_R)
        out = self._guide(k, own_measured_state, (trk[0], trk[1], trk[2]),
                          tracker_velocity(trk, 0, *leader_velocity_hat))
        u_l, v_l, r_l = leader_velocity_hat
        tracker_predict(trk, 0, u_l, v_l, r_l, self.dt, *self._tracker_q)
        return out

    def _guide(self, k: int, own_measured_state, leader_measured_pose,
               leader_velocity_hat=(0.0, 0.0, 0.0), leader_velocity_sample=None) -> tuple:
        """The guidance of step k from the leader pose given (``leader_velocity_sample``:
        :meth:`step_raw`'s, unused here)."""
        if k != self._k_next:
            raise GuidanceError(f'{self.name}: expected step {self._k_next}, got {k}')
        xl, yl, pl = leader_measured_pose
        u_l, v_l, r_l = leader_velocity_hat
        held = (u_l, v_l, r_l)
        if self.station is not None:
            # the slot of the formation at rest at its goal, whatever the leader does
            # on its way there: neither its sonar pose nor its broadcast
            xl, yl, pl = self.station
            u_l = v_l = r_l = 0.0
        Lx, Ly = self.offset
        if self.kind == 'slot':
            r = slot_reference(xl, yl, pl, own_measured_state[0], own_measured_state[1],
                               u_l, v_l, r_l, self.v_fd, Lx, Ly, self.b, self.c, self.dt,
                               self.k_D1)
            self.v_fd = r[11]
            self._k_next = k + 1
            return r[:11] + held
        if self.kind == 'ilos':
            x_fd, y_fd, psi_fd, e_x, e_y, self.y_int = ilos_heading(
                xl, yl, pl, own_measured_state[0], own_measured_state[1], Lx, Ly, self.k_D1,
                self.k_D2, self.sigma, self.y_int, self.dt)
        else:
            x_fd, y_fd, psi_fd, e_x, e_y = slot_and_los(
                xl, yl, pl, own_measured_state[0], own_measured_state[1], Lx, Ly, self.k_D1,
                self.k_D2)
        v_fd = self.v_fd
        u_fd, vdot_fd, udot_fd, self.v_fd = virtual_structure(u_l, v_l, r_l, v_fd, self.L2,
                                                              self.b, self.c, self.dt)
        self._k_next = k + 1
        return (x_fd, y_fd, psi_fd, u_fd, v_fd, r_l, udot_fd, vdot_fd, 0.0, e_x, e_y) + held

    def retune(self, scenario) -> None:
        """Take the LOS / ILOS constants and this follower's offset of ``scenario`` from the
        next step on (a ``ros2 param set`` while running), keeping v_fd, y_int and the
        tracker."""
        fresh = FollowerGuidance(scenario, self.name)
        if fresh.kind != self.kind:
            raise GuidanceError(f'{self.name}: formation.guidance cannot change while '
                                f'running ({self.kind} -> {fresh.kind})')
        self.offset, self.L2 = fresh.offset, fresh.L2
        self.k_D1, self.k_D2, self.sigma = fresh.k_D1, fresh.k_D2, fresh.sigma

    # -- the free-running driver (as VehicleController's: the states ahead, v_fd, y_int
    # and the leader tracker, are stepped with the last measured dt, and stepped again
    # from the saved ones when the next sample's dt differs)

    def advance_to(self, t_ns: int) -> None:
        """Before the sample at ``t_ns``: the previous sample's step ahead with the dt
        measured now."""
        pending = self._pending
        if pending is None:
            return
        t_prev, saved, args = pending
        if t_ns <= t_prev:
            raise GuidanceError(f'{self.name}: sample times must increase: {t_ns} ns '
                                f'after {t_prev} ns')
        self._pending = None
        dt = (t_ns - t_prev) / 1e9
        if dt != self.dt:
            self.v_fd, self.y_int, self.tracker, self._hn, self._velocity_sample = saved
            self.dt = dt
            self._k_next = t_prev
            self.step_raw(t_prev, *args)

    def step_at(self, t_ns: int, own_measured_state, leader_measured_pose,
                leader_velocity_hat=(0.0, 0.0, 0.0), leader_velocity_sample=None
                ) -> GuidanceOutput:
        """:meth:`step` for the sample at ``t_ns`` ns since time zero (free-running);
        ``leader_velocity_sample``: the broadcast's sample time, ns since time zero."""
        if not self.sampled:
            raise GuidanceError(f'{self.name}: step_at needs FollowerGuidance(..., '
                                f'sampled=True)')
        self.advance_to(t_ns)
        args = (tuple(own_measured_state), tuple(leader_measured_pose),
                tuple(leader_velocity_hat), leader_velocity_sample)
        # a replay's rewrite of the history is undone by running it again: it starts
        # from the kept state at the sample, which it does not change
        saved = (self.v_fd, self.y_int,
                 None if self.tracker is None else list(self.tracker), self._hn,
                 self._velocity_sample)
        self._k_next = t_ns
        r = self.step_raw(t_ns, *args)
        self._pending = (t_ns, saved, args)
        return GuidanceOutput(Reference(*r[:9]), (r[0], r[1]), (r[9], r[10]), r[11:14])
