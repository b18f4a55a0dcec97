"""Chapter-4 controller (57)-(62), (72) with its actuator trigger (97).

Per control step k (doc/explanation/design.md, step 4), for one vehicle:

1. errors (49) in the body frame, psi_e wrapped to (-pi, pi] (thesis note 7); velocity
   errors (51); z1 = x_e + rho u_e, z2 = y_e + (rho/c) v_e (53), rho = c/b;
2. excitation (57): deltaddot = k_delta h tanh((g + u_d) z2) - 2 C_delta deltadot
   - C_delta^2 delta, from the auxiliary states at step k;
3. yaw law (60)-(62): psibar_e = psi_e + delta, rbar_e = r - r_d + deltadot,
   tau2 = -kappa u v + rdot_d - deltaddot + d (r_d - deltadot) - k_r tanh(rbar_e + psibar_e)
   (with this tau2 the yaw error obeys (63) with the gain k_r on the tanh);
4. surge law (72): tau1 = udot_d + a u_d + ((-r_d + deltadot)/c) v_d
   - (f1(delta) + (1 - a rho) u_e)/rho - k_u tanh(z1), f1 = u_d (1 - cos delta) + v_d sin delta;
5. the actuator trigger decides per channel whether the held command is re-sampled
   (continuous: always; the held command is unsaturated, the plant saturates it);
6. the auxiliary states of (57)-(59) advance to step k + 1, with every sampled input
   held over [t_k, t_{k+1}) (zero-order hold, as the plant's input is):

   - (delta, deltadot): the forcing w_k = k_delta h_k tanh((g_k + u_d) z2_k) is held and
     the linear filter (57) (double pole at -C_delta) is discretized exactly;
   - h: exact, h_{k+1} = h_k exp(-k_h r_d^2 dt) (58);
   - (g, gdot): exact, (g, gdot)_{k+1} = e^{A dt} (g, gdot)_k with
     A = [[0, 1], [-omega_g^2, -k_g u_d^2]] (59) and u_d held (omega_g = 1 rad/s in the
     thesis; ``gains.omega_g``, a slower excitation for a smoother stabilization)
     (:func:`auv_control.kernels.g_transition`): stable for any u_d, where one RK4 step
     diverged once k_g u_d^2 dt passed ~2.8 (a far follower's slot speed).

   h(0) = 1, g(0) = 1, every other state 0.

The controller sees only measured values (psi from the odometry quaternion). The
arithmetic of steps 1-4 and 6 is :func:`auv_control.kernels.control_step`, the one copy
the scalar engine, the nodes and the batched engine (:mod:`auv_sim.batch`) all run.
"""
from __future__ import annotations

from typing import NamedTuple

from auv_control.kernels import (control_step, controller_constants, dynamic_constants,
                                 dynamic_eta, g_transition, h_decay)
from auv_control.kernels import wrap_angle  # noqa: F401  (part of this module's API)
from auv_control.current_observer import CurrentObserver
from auv_control.navigation import NavigationFilter
from auv_control.reference import Reference, ScheduledReference
from auv_control.trigger import TriggerError, actuator_trigger_from_config, take_thresholds
from auv_sim.validation import AuvEtcError


class ControllerError(AuvEtcError):
    """Invalid controller set-up or call."""


class AuxState(NamedTuple):
    """Auxiliary states of (57)-(59): delta (rad), deltadot (rad/s), h (-), g (-), gdot (1/s)."""

    delta: float = 0.0
    deltadot: float = 0.0
    h: float = 1.0
    g: float = 1.0
    gdot: float = 0.0


class ControlOutput(NamedTuple):
    """What one controller step produces (all plain floats/bools).

    Attributes
    ----------
    tau_continuous : (float, float)
        (tau1, tau2) of (72)/(62), unsaturated, m/s^2 and rad/s^2.
    tau_held : (float, float)
        Held command after the trigger (unsaturated); the plant applies sat() of it.
    events : (bool, bool)
        Whether tau_u / tau_r was re-sampled (published) at this step.
    event_counts : (int, int)
        Cumulative events per channel including this step.
    error : (float, float, float)
        (x_e, y_e, psi_e) of (49), m, m, rad (wrapped).
    reference_pose : (float, float, float)
        (x_d, y_d, psi_d) tracked at this step.
    """

    tau_continuous: tuple[float, float]
    tau_held: tuple[float, float]
    events: tuple[bool, bool]
    event_counts: tuple[int, int]
    error: tuple[float, float, float]
    reference_pose: tuple[float, float, float]


class VehicleController:
    """One vehicle's controller: control law, actuator trigger, auxiliary states.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
    vehicle_name : str
        ``auv``, ``leader`` (reference from the scenario's schedule or goal) or
        ``follower_<i>`` (reference passed to :meth:`step` by the guidance).
    sampled : bool
        Free-running: stepped by :meth:`navigate_at` / :meth:`step_at` at the stamps of
        the odometry, not by :meth:`navigate` / :meth:`step` on the step grid.
    """

    def __init__(self, scenario, vehicle_name: str, *, sampled: bool = False) -> None:
        names = [v.name for v in scenario.vehicles]
        if vehicle_name not in names:
            raise ControllerError(f'no vehicle {vehicle_name!r} in scenario '
                                  f'{scenario.name!r} (has {names})')
        self.name = vehicle_name
        self.vehicle = scenario.vehicles[names.index(vehicle_name)]
        self.dt = float(scenario.dt)
        m, gn = scenario.model, scenario.gains
        self.a, self.b, self.c, self.d, self.kappa = m.a, m.b, m.c, m.d, m.kappa
        if not (m.b > 0.0 and m.c > 0.0):
            raise ControllerError(f'model.b and model.c must be > 0, got {m.b!r}, {m.c!r}')
        self.rho = m.c / m.b
        self.k_r, self.k_u, self.k_delta = gn.k_r, gn.k_u, gn.k_delta
        self.C_delta, self.k_h, self.k_g = gn.C_delta, gn.k_h, gn.k_g
        self.omega_g = gn.omega_g
        self.reference = (None if self.vehicle.is_follower
                          else ScheduledReference.from_scenario(scenario))
        # sampled: the trigger's steps are nanoseconds (min_interval and a period in ns;
        # see step_at), its internal variable stepped with the measured dt
        self.sampled = bool(sampled)
        self.trigger = actuator_trigger_from_config(scenario.actuator_trigger,
                                                    1e-9 if sampled else self.dt)
        cc = scenario.current_compensation
        self.observer = (CurrentObserver(cc, m.a, m.b, m.c,
                                         scenario.limits.surge_force_limit, self.dt)
                         if cc.applies_to(names.index(vehicle_name),
                                          self.vehicle.is_follower) else None)
        self.navigation = (NavigationFilter(scenario.navigation_filter, m,
                                            (scenario.limits.surge_force_limit,
                                             scenario.limits.yaw_moment_limit), self.dt)
                           if scenario.navigation_filter.kind != 'none' else None)
        self._navigated = -1
        if self.navigation is not None or self.observer is not None:
            self.step_raw = self._step_estimating
        self.aux = AuxState()
        self._init_discretization()
        self._k_next = 0
        self._dt_ns = round(self.dt * 1e9)
        self._pending = None      # sampled: the last sample's redo inputs (step_at)
        if sampled:
            self.retime(self.dt)

    @property
    def event_counts(self) -> tuple[int, int]:
        return self.trigger.counts

    @property
    def aux(self) -> AuxState:
        """Auxiliary states at the next step to be computed."""
        return AuxState(self._delta, self._deltadot, self._h, self._g, self._gdot)

    @aux.setter
    def aux(self, value) -> None:
        self._delta, self._deltadot, self._h, self._g, self._gdot = (float(v) for v in value)

    def _init_discretization(self) -> None:
        # the constants of auv_control.kernels.control_step, including the exact ZOH
        # discretization of the delta filter (57)
        self._consts = controller_constants(self.a, self.b, self.c, self.d, self.kappa,
                                            self.k_r, self.k_u, self.k_delta, self.C_delta,
                                            self.k_g, self.dt)
        self._h_rd = None
        self._h_factor = 1.0
        self._g_ud = None
        self._g_phi = g_transition(self.k_g, self.omega_g, 0.0, self.dt)

    def control_law(self, state, ref: Reference, aux: AuxState
                    ) -> tuple[float, float, float, float, float, float]:
        """Continuous law (62), (72) at one instant, side-effect free
        (:func:`auv_control.kernels.control_step`).

        Returns
        -------
        tau1, tau2, x_e, y_e, psi_e, z2 : float
        """
        return control_step(tuple(state), tuple(ref), tuple(aux), 1.0,
                            (1.0, 0.0, 0.0, 1.0), self._consts)[:6]

    def step_raw(self, k: int, state, ref) -> tuple:
        """:meth:`step` returning a flat tuple ``(tau1, tau2, tau1_hat, tau2_hat, event_u,
        event_r, x_e, y_e, psi_e)`` (the engine's fast path). With the current observer or
        the navigation filter the instance's ``step_raw`` is ``_step_estimating``,
        which wraps this one."""
        if k != self._k_next:
            raise ControllerError(f'{self.name}: expected step {self._k_next}, got {k}')
        r_d = ref[5]
        if r_d != self._h_rd:
            self._h_rd = r_d
            self._h_factor = h_decay(self.k_h, r_d, self.dt)
        u_d = ref[3]
        if u_d != self._g_ud:
            self._g_ud = u_d
            self._g_phi = g_transition(self.k_g, self.omega_g, u_d, self.dt)
        (tau1, tau2, x_e, y_e, psi_e, _z2, self._delta, self._deltadot, self._h, self._g,
         self._gdot) = control_step(state, ref, (self._delta, self._deltadot, self._h,
                                                 self._g, self._gdot),
                                    self._h_factor, self._g_phi, self._consts)
        # actuator trigger (97)
        h1, h2, f1, f2 = self.trigger.update2(k, tau1, tau2)
        self._k_next = k + 1
        return tau1, tau2, h1, h2, f1, f2, x_e, y_e, psi_e

    def _step_estimating(self, k: int, state, ref) -> tuple:
        """:meth:`step_raw` with the estimators: the law gets the water frame's state and
        reference (current compensation: the observer updated with step k's (u, v), or
        the navigation filter's current), then the estimator predicts to k + 1 with the
        held commands."""
        nav, observer = self.navigation, self.observer
        if nav is not None and self._navigated != k:
            raise ControllerError(f'{self.name}: step {k} needs navigate({k}) first '
                                  f'(navigation filter on)')
        measured = state
        if observer is not None:
            state, ref = observer.compensate(state, ref,
                                             None if nav is None else nav.current)
        out = VehicleController.step_raw(self, k, state, ref)
        if nav is not None:
            nav.predict(out[2], out[3])
        else:
            observer.predict(measured, out[2])
        return out

    def navigate(self, k: int, measured_state) -> tuple:
        """Step k's state as this vehicle knows it: with the navigation filter on, its
        estimate after the update with the odometry of step k (call once per step, before
        :meth:`step`, whose ``measured_state`` it then is); else the odometry itself."""
        nav = self.navigation
        if nav is None:
            return measured_state
        if k != self._navigated + 1:
            raise ControllerError(f'{self.name}: navigate expected step '
                                  f'{self._navigated + 1}, got {k}')
        self._navigated = k
        return nav.update(measured_state)

    def step(self, k: int, measured_state, reference: Reference | None = None
             ) -> ControlOutput:
        """Control step k: law, trigger, then advance the auxiliary states to k + 1.

        Parameters
        ----------
        k : int
            Control step; must be 0, 1, 2, ... in order.
        measured_state : sequence of 6 float
            (x, y, psi, u, v, r) as measured (``auv_sim.measurement.measure``).
        reference : Reference, optional
            Required for followers (guidance output of step k, psi_d as received);
            leader / single AUV: computed from the scenario when omitted.
        """
        if reference is None:
            if self.reference is None:
                raise ControllerError(f'{self.name}: a follower needs the guidance '
                                      f'reference at every step')
            reference = self.reference.at(k)
        t1, t2, h1, h2, e1, e2, x_e, y_e, psi_e = self.step_raw(k, measured_state,
                                                                reference)
        return ControlOutput((t1, t2), (h1, h2), (e1, e2), self.trigger.counts,
                             (x_e, y_e, psi_e), (reference[0], reference[1], reference[2]))

    def retune(self, scenario) -> None:
        """Take the gains and the actuator trigger's thresholds of ``scenario`` from the
        next step on (a ``ros2 param set`` while running), keeping every state: the
        auxiliary states, the held commands, the trigger's last events and eta. The
        trigger's ``kind`` and the model stay (they need a new controller)."""
        gn = scenario.gains
        self.k_r, self.k_u, self.k_delta = gn.k_r, gn.k_u, gn.k_delta
        self.C_delta, self.k_h, self.k_g = gn.C_delta, gn.k_h, gn.k_g
        self.omega_g = gn.omega_g
        trig = self.trigger
        try:
            take_thresholds(trig, actuator_trigger_from_config(scenario.actuator_trigger,
                                                               trig.dt))
        except TriggerError as err:
            raise ControllerError(f'{self.name}: actuator_trigger: {err}') from err
        if self.sampled:
            self.retime(self.dt)
        else:
            self._consts = controller_constants(self.a, self.b, self.c, self.d, self.kappa,
                                                self.k_r, self.k_u, self.k_delta,
                                                self.C_delta, self.k_g, self.dt)
            self._h_rd = self._g_ud = None
            if hasattr(trig, 'eta'):
                trig.a, trig.b = dynamic_constants(trig.decay, self.dt)

    # -- the free-running driver ---------------------------------------------------
    #
    # A sample at t_k is acted on as step k is, by the same step_raw; what differs is the
    # step ahead. Every state the controller advances to t_{k+1} (the auxiliary states of
    # (57)-(59), the dynamic trigger's eta, the current observer's prediction and water
    # reference, the navigation filter's prediction) needs dt_k = t_{k+1} - t_k, which is
    # known only when the next sample arrives. So step_at advances with the last measured
    # dt (the scenario's dt for the first sample), and when the next sample's dt differs,
    # _redo rewinds those states and steps sample k again with the measured dt, replaying
    # its trigger decision (the commands are already out, and they do not depend on dt_k).
    # At a steady rate there is no redo; with stamps on the grid k * dt the results are the
    # lockstep controller's bit for bit (test_controller_sampled.py).

    def retime(self, dt: float) -> None:
        """Use ``dt`` (s) for the step ahead: every constant of the discretizations."""
        self.dt = dt
        self._consts = controller_constants(self.a, self.b, self.c, self.d, self.kappa,
                                            self.k_r, self.k_u, self.k_delta, self.C_delta,
                                            self.k_g, dt)
        self._h_rd = self._g_ud = None
        trig = self.trigger
        if hasattr(trig, 'eta'):
            trig.a, trig.b = dynamic_constants(trig.decay, dt)
        if self.observer is not None:
            self.observer.dt = dt
        if self.navigation is not None:
            self.navigation.dt = dt

    def _saved(self) -> tuple:
        obs = self.observer
        nav = self.navigation
        return (self.aux, getattr(self.trigger, 'eta', None),
                None if obs is None else (obs.obs, obs.v_w),
                None if nav is None else list(nav.nav))

    def _restore(self, saved) -> None:
        aux, eta, obs, nav = saved
        self.aux = aux
        if eta is not None:
            self.trigger.eta = eta
        if obs is not None:
            self.observer.obs, self.observer.v_w = obs
        if nav is not None:
            self.navigation.nav[:] = nav

    def advance_to(self, t_ns: int) -> None:
        """Before acting on the sample at ``t_ns``: the previous sample's step ahead, with
        the dt measured now (a redo when it is not the one it was stepped with)."""
        pending = self._pending
        if pending is None:
            return
        t_prev = pending[0]
        if t_ns <= t_prev:
            raise ControllerError(f'{self.name}: sample times must increase: {t_ns} ns '
                                  f'after {t_prev} ns')
        self._pending = None
        dt = (t_ns - t_prev) / 1e9     # correctly rounded: 30 ms is 0.03
        if dt != self.dt:
            self._redo(pending, dt)

    def _redo(self, pending, dt: float) -> None:
        t_prev, saved, state, ref, out = pending
        self._restore(saved)
        self.retime(dt)
        trigger = self.trigger
        self.trigger = _Replay(trigger, out)
        try:
            self._k_next = self._navigated = t_prev
            self.step_raw(t_prev, state, ref)
        finally:
            self.trigger = trigger

    def navigate_at(self, t_ns: int, measured_state) -> tuple:
        """:meth:`navigate` for the sample at ``t_ns`` ns since time zero (sampled)."""
        self.advance_to(t_ns)
        nav = self.navigation
        if nav is None:
            return measured_state
        self._navigated = t_ns
        return nav.update(measured_state)

    def step_at(self, t_ns: int, measured_state, reference=None) -> ControlOutput:
        """:meth:`step` for the sample at ``t_ns`` ns since time zero (sampled).

        Parameters
        ----------
        t_ns : int
            Sample time, ns, strictly increasing (a
            :class:`~auv_control.sample_clock.SampleClock` drops the stamps that are not). With the navigation filter on,
            :meth:`navigate_at` of the same ``t_ns`` comes first.
        measured_state : sequence of 6 float
            (x, y, psi, u, v, r) as measured at ``t_ns`` (the filter's estimate with the
            filter on).
        reference : sequence of 9 float, optional
            A follower's guidance output for this sample; the leader's and a single
            AUV's comes from the scenario at ``t_ns``
            (:meth:`auv_control.reference.ScheduledReference.at_time_ns`).
        """
        if not self.sampled:
            raise ControllerError(f'{self.name}: step_at needs VehicleController(..., '
                                  f'sampled=True)')
        self.advance_to(t_ns)
        if self.navigation is not None and self._navigated != t_ns:
            raise ControllerError(f'{self.name}: the sample at {t_ns} ns needs '
                                  f'navigate_at({t_ns}) first (navigation filter on)')
        if reference is None:
            if self.reference is None:
                raise ControllerError(f'{self.name}: a follower needs the guidance '
                                      f'reference at every sample')
            reference = self.reference.at_time_ns(t_ns, self._dt_ns)
        state = tuple(measured_state)
        reference = tuple(reference)
        saved = self._saved()
        self._k_next = t_ns
        out = self.step_raw(t_ns, state, reference)
        self._pending = (t_ns, saved, state, reference, out)
        t1, t2, h1, h2, e1, e2, x_e, y_e, psi_e = out
        return ControlOutput((t1, t2), (h1, h2), (e1, e2), self.trigger.counts,
                             (x_e, y_e, psi_e), (reference[0], reference[1], reference[2]))


class _Replay:
    """Stands in for the actuator trigger while :meth:`VehicleController._redo` steps a
    sample again: returns the decision the trigger took then and steps only its internal
    variable (dynamic rule) with the trigger's constants of the new dt."""

    def __init__(self, trigger, out) -> None:
        self.trigger = trigger
        self.out = out

    def update2(self, k, v0, v1):
        h1, h2, f1, f2 = self.out[2:6]
        trig = self.trigger
        if hasattr(trig, 'eta'):
            # eta_{k+1} from eta_k (restored) with the slack after the decision
            trig.eta = tuple(dynamic_eta(trig.eta[i], v, held, trig.C[i], trig.D[i],
                                         trig.a, trig.b)
                             for i, (v, held) in enumerate(((v0, h1), (v1, h2))))
        return h1, h2, f1, f2
