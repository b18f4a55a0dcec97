"""Chapter-4 controller (57)-(62), (72) with its actuator trigger (97).

Per control step k (design.md step 4), for one vehicle:

1. errors (49) in the body frame, psi_e wrapped to (-pi, pi] (NOTES item 7); velocity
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
   - (g, gdot): one classical RK4 step of the linear (59) with u_d held.
   h(0) = 1, g(0) = 1, every other state 0.

The controller sees only measured values (psi from the odometry quaternion).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from auv_control.reference import Reference, ScheduledReference
from auv_control.trigger import actuator_trigger_from_config
from auv_sim.scenario import AuvEtcError

_PI = math.pi
_TWO_PI = 2.0 * math.pi


class ControllerError(AuvEtcError):
    """Invalid controller set-up or call."""


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi], rad."""
    if -_PI < angle <= _PI:
        return angle
    return angle - _TWO_PI * math.ceil((angle - _PI) / _TWO_PI)


def body_errors(state, x_d: float, y_d: float, psi_d: float) -> tuple[float, float, float]:
    """Errors (49): (x_e, y_e) = R(psi)^T (p - p_d) (m), psi_e = wrap(psi - psi_d) (rad)."""
    cp, sp = math.cos(state[2]), math.sin(state[2])
    dx, dy = state[0] - x_d, state[1] - y_d
    return cp * dx + sp * dy, -sp * dx + cp * dy, wrap_angle(state[2] - psi_d)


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
    """

    def __init__(self, scenario, vehicle_name: str) -> None:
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
        self.reference = (None if self.vehicle.is_follower
                          else ScheduledReference.from_scenario(scenario))
        self.trigger = actuator_trigger_from_config(scenario.actuator_trigger, self.dt)
        self.aux = AuxState()
        self._init_discretization()
        self._k_next = 0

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
        """Exact ZOH discretization of the delta filter (57): x' = A x + B w,
        A = [[0, 1], [-C^2, -2C]], B = [0, 1]."""
        C, T = self.C_delta, self.dt
        if C > 0.0:
            e = math.exp(-C * T)
            self._phi = (e * (1.0 + C * T), e * T, -e * C * C * T, e * (1.0 - C * T))
            self._gam = ((1.0 - e * (1.0 + C * T)) / (C * C), T * e)
        else:                                  # C = 0: a double integrator
            self._phi = (1.0, T, 0.0, 1.0)
            self._gam = (0.5 * T * T, T)
        self._h_rd = None
        self._h_factor = 1.0
        # Constants of the fast path, unpacked once per step. The expressions equal those
        # of control_law (2.0 * C_delta, C_delta * C_delta, rho / c, 1.0 - a * rho).
        self._consts = (self.rho, self.c, self.a, self.rho / self.c, 1.0 - self.a * self.rho,
                        2.0 * C, C * C, self.k_delta, self.kappa, self.d, self.k_r, self.k_u,
                        self.k_g, self.dt) + self._phi + self._gam

    def control_law(self, state, ref: Reference, aux: AuxState
                    ) -> tuple[float, float, float, float, float, float]:
        """Continuous law (62), (72) at one instant (a readable, side-effect-free twin of
        the fast path in :meth:`step`; tests check they agree).

        Returns
        -------
        tau1, tau2, x_e, y_e, psi_e, z2 : float
        """
        X, Y, P, U, V, R = state
        x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, _vdot_d, rdot_d = ref
        delta, deltadot, h, g, _gdot = aux
        x_e, y_e, psi_e = body_errors(state, x_d, y_d, psi_d)
        u_e = U - u_d
        rho, c, a = self.rho, self.c, self.a
        z1 = x_e + rho * u_e
        z2 = y_e + rho / c * (V - v_d)
        C_delta = self.C_delta
        deltaddot = (self.k_delta * h * math.tanh((g + u_d) * z2)
                     - 2.0 * C_delta * deltadot - C_delta * C_delta * delta)    # (57)
        psibar_e = psi_e + delta                                                # (60)
        rbar_e = R - r_d + deltadot                                             # (61)
        tau2 = (-self.kappa * U * V + rdot_d - deltaddot + self.d * (r_d - deltadot)
                - self.k_r * math.tanh(rbar_e + psibar_e))                      # (62)
        f1 = u_d * (1.0 - math.cos(delta)) + v_d * math.sin(delta)              # (71)
        tau1 = (udot_d + a * u_d + (-r_d + deltadot) / c * v_d
                - (f1 + (1.0 - a * rho) * u_e) / rho - self.k_u * math.tanh(z1))  # (72)
        return tau1, tau2, x_e, y_e, psi_e, z2

    def step_raw(self, k: int, state, ref) -> tuple:
        """:meth:`step` returning a flat tuple ``(tau1, tau2, tau1_hat, tau2_hat, event_u,
        event_r, x_e, y_e, psi_e)`` (the engine's fast path; same arithmetic)."""
        if k != self._k_next:
            raise ControllerError(f'{self.name}: expected step {self._k_next}, got {k}')
        cos, sin, tanh = math.cos, math.sin, math.tanh
        X, Y, P, U, V, R = state
        x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, _vdot_d, rdot_d = ref
        delta, deltadot, h, g, gdot = (self._delta, self._deltadot, self._h, self._g,
                                       self._gdot)
        (rho, c, a, rho_c, one_m_arho, C2, CC, k_delta, kappa, d, k_r, k_u, k_g, dt,
         p00, p01, p10, p11, g0, g1) = self._consts
        # errors (49), psi_e wrapped; (51), (53)
        cp, sp = cos(P), sin(P)
        dx, dy = X - x_d, Y - y_d
        x_e = cp * dx + sp * dy
        y_e = -sp * dx + cp * dy
        psi_e = P - psi_d
        if not (-_PI < psi_e <= _PI):
            psi_e = psi_e - _TWO_PI * math.ceil((psi_e - _PI) / _TWO_PI)
        u_e = U - u_d
        z1 = x_e + rho * u_e
        z2 = y_e + rho_c * (V - v_d)
        w = k_delta * h * tanh((g + u_d) * z2)                           # forcing of (57)
        deltaddot = w - C2 * deltadot - CC * delta
        psibar_e = psi_e + delta
        rbar_e = R - r_d + deltadot
        tau2 = (-kappa * U * V + rdot_d - deltaddot + d * (r_d - deltadot)
                - k_r * tanh(rbar_e + psibar_e))
        f1 = u_d * (1.0 - cos(delta)) + v_d * sin(delta)
        tau1 = (udot_d + a * u_d + (-r_d + deltadot) / c * v_d
                - (f1 + one_m_arho * u_e) / rho - k_u * tanh(z1))
        # actuator trigger (97)
        h1, h2, f1_, f2_ = self.trigger.update2(k, tau1, tau2)
        # auxiliary states -> k + 1 (ZOH of w, z2, u_d, r_d)
        self._delta = p00 * delta + p01 * deltadot + g0 * w
        self._deltadot = p10 * delta + p11 * deltadot + g1 * w
        if r_d != self._h_rd:
            self._h_rd = r_d
            self._h_factor = math.exp(-self.k_h * r_d * r_d * self.dt)
        self._h = h * self._h_factor
        lam = k_g * u_d * u_d
        hs = 0.5 * dt
        # RK4 of gdd = -lam gd - g (59)
        a1, b1 = gdot, -lam * gdot - g
        ga, qa = g + hs * a1, gdot + hs * b1
        a2, b2 = qa, -lam * qa - ga
        ga, qa = g + hs * a2, gdot + hs * b2
        a3, b3 = qa, -lam * qa - ga
        ga, qa = g + dt * a3, gdot + dt * b3
        a4, b4 = qa, -lam * qa - ga
        s6 = dt / 6.0
        self._g = g + s6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        self._gdot = gdot + s6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        self._k_next = k + 1
        return tau1, tau2, h1, h2, f1_, f2_, x_e, y_e, psi_e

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
