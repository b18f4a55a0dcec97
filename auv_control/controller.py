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
6. the auxiliary states (delta, deltadot, h, g, gdot) of (57)-(59) advance to step k + 1
   by one RK4 step with z2, u_d and r_d held at their step-k values (zero-order hold, the
   same hold the plant's input gets). h(0) = 1, g(0) = 1, every other state 0.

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
        self._k_next = 0

    @property
    def event_counts(self) -> tuple[int, int]:
        return self.trigger.counts

    def control_law(self, state, ref: Reference, aux: AuxState
                    ) -> tuple[float, float, float, float, float, float]:
        """Continuous law (62), (72) at one instant.

        Returns
        -------
        tau1, tau2, x_e, y_e, psi_e, z2 : float
        """
        X, Y, P, U, V, R = state
        x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, _vdot_d, rdot_d = ref
        delta, deltadot, h, g, _gdot = aux
        cp, sp = math.cos(P), math.sin(P)
        dx, dy = X - x_d, Y - y_d
        x_e = cp * dx + sp * dy
        y_e = -sp * dx + cp * dy
        psi_e = P - psi_d
        if not (-_PI < psi_e <= _PI):
            psi_e = psi_e - _TWO_PI * math.ceil((psi_e - _PI) / _TWO_PI)
        u_e = U - u_d
        rho, c = self.rho, self.c
        z1 = x_e + rho * u_e
        z2 = y_e + rho / c * (V - v_d)
        C_delta = self.C_delta
        deltaddot = (self.k_delta * h * math.tanh((g + u_d) * z2)
                     - 2.0 * C_delta * deltadot - C_delta * C_delta * delta)
        psibar_e = psi_e + delta
        rbar_e = R - r_d + deltadot
        tau2 = (-self.kappa * U * V + rdot_d - deltaddot + self.d * (r_d - deltadot)
                - self.k_r * math.tanh(rbar_e + psibar_e))
        f1 = u_d * (1.0 - math.cos(delta)) + v_d * math.sin(delta)
        a = self.a
        tau1 = (udot_d + a * u_d + (-r_d + deltadot) / c * v_d
                - (f1 + (1.0 - a * rho) * u_e) / rho - self.k_u * math.tanh(z1))
        return tau1, tau2, x_e, y_e, psi_e, z2

    def advance_aux(self, aux: AuxState, z2: float, u_d: float, r_d: float) -> AuxState:
        """RK4 step of (57)-(59) over dt with z2, u_d, r_d held."""
        dt = self.dt
        h2 = 0.5 * dt
        kd, C, Cs = self.k_delta, self.C_delta, self.C_delta * self.C_delta
        lam_h = self.k_h * r_d * r_d          # hdot = -lam_h h            (58)
        lam_g = self.k_g * u_d * u_d          # gddot = -lam_g gdot - g    (59)
        tanh = math.tanh
        d0, e0, h0, g0, q0 = aux               # e = deltadot, q = gdot

        def deriv(d, e, h, g, q):
            return (e, kd * h * tanh((g + u_d) * z2) - 2.0 * C * e - Cs * d,
                    -lam_h * h, q, -lam_g * q - g)

        k1 = deriv(d0, e0, h0, g0, q0)
        k2 = deriv(d0 + h2 * k1[0], e0 + h2 * k1[1], h0 + h2 * k1[2], g0 + h2 * k1[3],
                   q0 + h2 * k1[4])
        k3 = deriv(d0 + h2 * k2[0], e0 + h2 * k2[1], h0 + h2 * k2[2], g0 + h2 * k2[3],
                   q0 + h2 * k2[4])
        k4 = deriv(d0 + dt * k3[0], e0 + dt * k3[1], h0 + dt * k3[2], g0 + dt * k3[3],
                   q0 + dt * k3[4])
        s = dt / 6.0
        return AuxState(d0 + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                        e0 + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
                        h0 + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
                        g0 + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
                        q0 + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]))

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
        if k != self._k_next:
            raise ControllerError(f'{self.name}: expected step {self._k_next}, got {k}')
        if reference is None:
            if self.reference is None:
                raise ControllerError(f'{self.name}: a follower needs the guidance '
                                      f'reference at every step')
            reference = self.reference.at(k)
        tau1, tau2, x_e, y_e, psi_e, z2 = self.control_law(measured_state, reference,
                                                           self.aux)
        held, fired = self.trigger.update(k, (tau1, tau2))
        self.aux = self.advance_aux(self.aux, z2, reference[3], reference[5])
        self._k_next = k + 1
        return ControlOutput((tau1, tau2), held, fired, self.trigger.counts,
                             (x_e, y_e, psi_e), (reference[0], reference[1], reference[2]))
