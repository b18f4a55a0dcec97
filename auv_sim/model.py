"""Plant model of the underactuated AUV in the horizontal plane, (38) and (40).

State ``x = (x, y, psi, u, v, r)``: world position (m), heading (rad, unwrapped), body
surge u (m/s), sway v (m/s), yaw rate r (rad/s). Input ``tau = (tau1, tau2)``: the
normalized surge force ``tau1 = tau_u / m11`` (m/s^2) and yaw moment
``tau2 = tau_r / m33`` (rad/s^2) of (40); there is no sway input (underactuated).

The per-step code (:func:`rk4_plant_step`, :class:`Plant`) is written in scalar Python
(``math`` and tuples) because the engine calls it 3 x 40 000 times per formation run; the
numpy-shaped :func:`plant_dynamics` and the generic :func:`rk4_step` are the readable
reference the fast path is tested against.

Current conventions: world frame as the plant's (``xdot = u cos psi - v sin psi``); the
current's speed ``V_c >= 0`` (m/s) and direction ``beta_c`` (rad), where the water flows
**to**, world frame: ``v_c^n = V_c (cos beta_c, sin beta_c)`` and, body frame,
``nu_c = (V_c cos(beta_c - psi), V_c sin(beta_c - psi), 0)`` (Fossen 2011, sec. 8.3).

The plant in a current: how it enters the thesis's 3-DOF model (38)/(40)
-------------------------------------------------------------------------
Fossen (2011, Handbook of Marine Craft Hydrodynamics and Motion Control, ch. 6 and
sec. 8.3) writes the manoeuvring model with a current as::

    M_RB nu_dot + M_A nu_r_dot + C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r = tau,
    eta_dot = R(psi) nu,            nu_r = nu - nu_c,

rigid-body terms in the velocity over ground nu, hydrodynamic ones (added mass, its
Coriolis part, damping) in the velocity through the water nu_r. For a current that is
constant in the world frame and irrotational, nu_c still changes in the body frame as the
vehicle turns: ``nu_c_dot = (r v_c, -r u_c, 0)``, and then (his Property 8.1)
``M_RB nu_dot + C_RB(nu) nu = M_RB nu_r_dot + C_RB(nu_r) nu_r`` (it asks for a C_RB
independent of the linear velocity; in 3-DOF with x_g = 0 both of Fossen's
parametrizations give the same vector C_RB(nu) nu for every nu, so it holds). The whole
kinetic equation becomes the current-free one in nu_r. The thesis's coefficients mix
rigid-body and added-mass parts (m11 = m - X_udot, m22 = m - Y_vdot, m33 = I_z - N_rdot;
d_ii linear), so the normalized model (40) with current reads, exactly::

    u_r_dot = v_r r / c - a u_r + tau1
    v_r_dot = -c u_r r - b v_r
    r_dot   = kappa u_r v_r - d r + tau2
    x_dot, y_dot = R(psi) (u, v) = R(psi) (u_r, v_r) + v_c^n,     psi_dot = r

Term by term:

- **take nu_r**: the damping terms ``a u`` (d11/m11) and ``b v`` (d22/m22) (D(nu_r) nu_r);
  the Coriolis-centripetal terms ``v r / c`` in surge, ``c u r`` in sway and the Munk moment
  ``kappa u v`` in yaw (C(nu_r) nu_r of the total mass: the added-mass part is in nu_r
  by itself, and the rigid-body part obeys ``C_RB(nu) nu = C_RB(nu_r) nu_r - M_RB
  nu_c_dot``, whose last term cancels against ``M_RB nu_dot = M_RB nu_r_dot + M_RB
  nu_c_dot``); the accelerations on the left are those of nu_r;
- **keep nu**: the kinematics (38) ``eta_dot = R(psi) nu`` (position over ground), the
  yaw damping ``d r`` and the input terms tau1, tau2 (r_r = r for an irrotational current,
  and the thrust does not depend on the velocity in this model).

Written in the plant's state nu (what the engine integrates and the odometry measures, as
a DVL in bottom lock would: velocity over ground), with ``nu_dot = nu_r_dot + nu_c_dot``::

    u_dot = (v - v_c) r / c - a (u - u_c) + tau1 + r v_c
    v_dot = -c (u - u_c) r - b (v - v_c) - r u_c
    r_dot = kappa (u - u_c)(v - v_c) - d r + tau2

:func:`model_rhs_with_current` computes exactly this by calling
:func:`plant_dynamics` on the relative state and adding the current's terms;
with nu_c = 0 it is that function bit for bit. Equivalently (Galilean invariance), in
coordinates moving with the water (``p' = p - v_c^n t``, nu_r) the plant *is* (38)/(40)
without current, so :func:`rk4_plant_step_with_current` advances one step with the model's
own unchanged fast :func:`rk4_plant_step`: state to water frame, step, back.

Nothing in the current-free equations changes (both the right-hand side and the fast
RK4 step are reused through the relative state): ``Plant.step`` (which the plant node
calls) takes an optional ``current=(V_c, beta_c)`` and then calls
:func:`rk4_plant_step_with_current` instead of ``rk4_plant_step``. With ``kind: none``
neither is called, so the ideal output does not change. The current's own configuration
and time series are :mod:`auv_sim.sea.current`'s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from auv_sim.validation import AuvEtcError

State = tuple[float, float, float, float, float, float]


class ModelError(AuvEtcError):
    """Invalid plant parameters (non-finite, non-positive where the physics needs it)."""


@dataclass(frozen=True)
class VehicleParams:
    """Normalized coefficients of (40) and the actuator limits.

    Attributes
    ----------
    a : float
        Surge damping d11/m11 (1/s).
    b : float
        Sway damping d22/m22 (1/s).
    c : float
        Mass ratio m11/m22 (-).
    d : float
        Yaw damping d33/m33 (1/s).
    kappa : float
        (m11 - m22)/m33 (1/m^2 in normalized units).
    tau1_max, tau2_max : float
        Saturation limits of abs(tau1) (m/s^2) and abs(tau2) (rad/s^2).
    """

    a: float
    b: float
    c: float
    d: float
    kappa: float
    tau1_max: float = math.inf
    tau2_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ('a', 'b', 'c', 'd', 'kappa'):
            if not math.isfinite(getattr(self, name)):
                raise ModelError(f'model.{name} must be finite, got {getattr(self, name)!r}')
        for name in ('b', 'c'):
            # rho = c / b and the division by c in (72) need both strictly positive.
            if getattr(self, name) <= 0.0:
                raise ModelError(f'model.{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('tau1_max', 'tau2_max'):
            value = getattr(self, name)
            if math.isnan(value) or value < 0.0:
                raise ModelError(f'limits: {name} must be >= 0, got {value!r}')

    @property
    def rho(self) -> float:
        """rho = c / b (s), the choice that cancels the v_e term of (70) (1 - b*rho/c = 0)."""
        return self.c / self.b

    @classmethod
    def from_normalized(cls, a: float, b: float, c: float, d: float, kappa: float,
                        limits: Sequence[float] | object | None = None) -> 'VehicleParams':
        """Build from the normalized coefficients of (40).

        Parameters
        ----------
        a, b, c, d, kappa : float
            Coefficients of (40).
        limits : (tau1_max, tau2_max), LimitsConfig or None
            Actuator limits; None means unsaturated.
        """
        t1, t2 = _limits_tuple(limits)
        return cls(float(a), float(b), float(c), float(d), float(kappa), t1, t2)

    @classmethod
    def from_physical(cls, m11: float, m22: float, m33: float, d11: float, d22: float,
                      d33: float, limits: Sequence[float] | object | None = None
                      ) -> 'VehicleParams':
        """Build from masses (kg, kg m^2) and linear dampings (kg/s, kg m^2/s) of (39).

        ``a = d11/m11, b = d22/m22, c = m11/m22, d = d33/m33, kappa = (m11 - m22)/m33``
        (the definitions under (40); thesis note 1: the thesis's printed masses do not give
        its own c and d, see :func:`physical_disagreement`).
        """
        n = normalized_from_physical(m11, m22, m33, d11, d22, d33)
        return cls.from_normalized(limits=limits, **n)

    @classmethod
    def from_scenario(cls, scenario) -> 'VehicleParams':
        """The plant's parameters of a :class:`auv_sim.scenario.schema.Scenario` (all vehicles
        share them): ``plant_model`` when the scenario gives one (model mismatch), else
        ``model``. The controllers read ``scenario.model`` themselves."""
        m = getattr(scenario, 'plant_model', None) or scenario.model
        return cls.from_normalized(m.a, m.b, m.c, m.d, m.kappa, scenario.limits)


def _limits_tuple(limits) -> tuple[float, float]:
    if limits is None:
        return math.inf, math.inf
    if hasattr(limits, 'surge_force_limit'):
        return float(limits.surge_force_limit), float(limits.yaw_moment_limit)
    try:
        t1, t2 = limits
    except (TypeError, ValueError) as err:
        raise ModelError(f'limits must be (tau1_max, tau2_max), got {limits!r}') from err
    return float(t1), float(t2)


def normalized_from_physical(m11: float, m22: float, m33: float, d11: float, d22: float,
                             d33: float) -> dict[str, float]:
    """Normalized coefficients ``{a, b, c, d, kappa}`` from physical masses and dampings."""
    values = dict(m11=m11, m22=m22, m33=m33, d11=d11, d22=d22, d33=d33)
    for name, value in values.items():
        try:
            value = float(value)
        except (TypeError, ValueError) as err:
            raise ModelError(f'model.{name} must be a number, got {value!r}') from err
        if not math.isfinite(value) or (name.startswith('m') and value <= 0.0):
            raise ModelError(f'model.{name} must be finite (masses > 0), got {value!r}')
        values[name] = value
    m11, m22, m33 = values['m11'], values['m22'], values['m33']
    return dict(a=values['d11'] / m11, b=values['d22'] / m22, c=m11 / m22,
                d=values['d33'] / m33, kappa=(m11 - m22) / m33)


def physical_disagreement(normalized: dict | object, physical: dict, rtol: float = 0.01
                          ) -> list[str]:
    """Where physical masses/dampings disagree with given normalized coefficients.

    Parameters
    ----------
    normalized : mapping or object with attributes a, b, c, d, kappa
        The normalized coefficients (e.g. a ``ModelConfig``).
    physical : mapping
        ``m11, m22, m33, d11, d22, d33``.
    rtol : float
        Relative tolerance; the thesis prints 3 significant digits, so 1 % by default.

    Returns
    -------
    list of str
        One human-readable line per disagreeing coefficient, empty when they agree. With
        the thesis's printed values it names c (0.694 vs 0.604) and d (1.0 vs 0.126).
    """
    derived = normalized_from_physical(**{k: physical[k] for k in
                                          ('m11', 'm22', 'm33', 'd11', 'd22', 'd33')})
    out = []
    for name, value in derived.items():
        given = normalized[name] if isinstance(normalized, dict) else getattr(normalized, name)
        given = float(given)
        if abs(value - given) > rtol * max(abs(given), abs(value)):
            out.append(f'model.{name} = {given:g} but the physical masses/dampings give '
                       f'{value:.4g}')
    return out


def saturate(value: float, limit: float) -> float:
    """Clip ``value`` to ``[-limit, limit]`` (scalar; limit >= 0, inf means none)."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


def plant_dynamics(t: float, x, u, params: VehicleParams) -> np.ndarray:
    """Right-hand side of (38)/(40), python-control shaped ``f(t, x, u, params)``.

    Parameters
    ----------
    t : float
        Time in s (the plant is time invariant; kept for the solver signature).
    x : array_like, shape (6,)
        State (x m, y m, psi rad, u m/s, v m/s, r rad/s).
    u : array_like, shape (2,)
        Input (tau1 m/s^2, tau2 rad/s^2), applied as given (saturate before if needed).
    params : VehicleParams

    Returns
    -------
    ndarray, shape (6,)
        ``(xdot, ydot, psidot, udot, vdot, rdot)``.
    """
    _, _, psi, su, sv, sr = (float(s) for s in x)
    tau1, tau2 = float(u[0]), float(u[1])
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        su * cp - sv * sp,
        su * sp + sv * cp,
        sr,
        sv * sr / params.c - params.a * su + tau1,
        -params.c * su * sr - params.b * sv,
        params.kappa * su * sv - params.d * sr + tau2,
    ])


def rk4_step(f: Callable, t: float, x, u, dt: float, params) -> np.ndarray:
    """One classical Runge-Kutta step of ``f(t, x, u, params)`` with ``u`` held (ZOH).

    Parameters
    ----------
    f : callable
        ``f(t, x, u, params) -> dx/dt`` (array_like, same shape as x).
    t : float
        Step start time, s.
    x : array_like, shape (n,)
    u : array_like
        Input held over ``[t, t + dt)``.
    dt : float
        Step, s.

    Returns
    -------
    ndarray, shape (n,)
        State at ``t + dt``.
    """
    x = np.asarray(x, dtype=float)
    k1 = np.asarray(f(t, x, u, params), dtype=float)
    k2 = np.asarray(f(t + dt / 2, x + dt / 2 * k1, u, params), dtype=float)
    k3 = np.asarray(f(t + dt / 2, x + dt / 2 * k2, u, params), dtype=float)
    k4 = np.asarray(f(t + dt, x + dt * k3, u, params), dtype=float)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_plant_step(x: State, tau1: float, tau2: float, dt: float, a: float, b: float,
                   c: float, d: float, kappa: float) -> State:
    """Fast scalar RK4 step of (38)/(40) with (tau1, tau2) held; same maths as
    ``rk4_step(plant_dynamics, ...)`` (tested), inlined for speed.

    Parameters
    ----------
    x : tuple of 6 float
        State at t_k.
    tau1, tau2 : float
        Applied (already saturated) inputs, m/s^2 and rad/s^2.
    dt : float
        Step, s.
    a, b, c, d, kappa : float
        Coefficients of (40).

    Returns
    -------
    tuple of 6 float
        State at t_k + dt.
    """
    cos, sin = math.cos, math.sin
    X, Y, P, U, V, R = x
    h2 = 0.5 * dt
    ic = 1.0 / c
    # stage 1
    cp, sp = cos(P), sin(P)
    k1x = U * cp - V * sp
    k1y = U * sp + V * cp
    k1p = R
    k1u = V * R * ic - a * U + tau1
    k1v = -c * U * R - b * V
    k1r = kappa * U * V - d * R + tau2
    # stage 2
    p2 = P + h2 * k1p
    u2 = U + h2 * k1u
    v2 = V + h2 * k1v
    r2 = R + h2 * k1r
    cp, sp = cos(p2), sin(p2)
    k2x = u2 * cp - v2 * sp
    k2y = u2 * sp + v2 * cp
    k2p = r2
    k2u = v2 * r2 * ic - a * u2 + tau1
    k2v = -c * u2 * r2 - b * v2
    k2r = kappa * u2 * v2 - d * r2 + tau2
    # stage 3
    p3 = P + h2 * k2p
    u3 = U + h2 * k2u
    v3 = V + h2 * k2v
    r3 = R + h2 * k2r
    cp, sp = cos(p3), sin(p3)
    k3x = u3 * cp - v3 * sp
    k3y = u3 * sp + v3 * cp
    k3p = r3
    k3u = v3 * r3 * ic - a * u3 + tau1
    k3v = -c * u3 * r3 - b * v3
    k3r = kappa * u3 * v3 - d * r3 + tau2
    # stage 4
    p4 = P + dt * k3p
    u4 = U + dt * k3u
    v4 = V + dt * k3v
    r4 = R + dt * k3r
    cp, sp = cos(p4), sin(p4)
    k4x = u4 * cp - v4 * sp
    k4y = u4 * sp + v4 * cp
    k4p = r4
    k4u = v4 * r4 * ic - a * u4 + tau1
    k4v = -c * u4 * r4 - b * v4
    k4r = kappa * u4 * v4 - d * r4 + tau2
    s = dt / 6.0
    return (X + s * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            Y + s * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
            P + s * (k1p + 2.0 * k2p + 2.0 * k3p + k4p),
            U + s * (k1u + 2.0 * k2u + 2.0 * k3u + k4u),
            V + s * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
            R + s * (k1r + 2.0 * k2r + 2.0 * k3r + k4r))


def world_velocity(V_c: float, beta_c: float) -> tuple[float, float]:
    """The current's world-frame velocity ``v_c^n = V_c (cos beta_c, sin beta_c)``, m/s."""
    return V_c * math.cos(beta_c), V_c * math.sin(beta_c)


def body_velocity(V_c: float, beta_c: float, psi: float) -> tuple[float, float, float]:
    """The current in the body frame of a vehicle of heading psi (irrotational current).

    Parameters
    ----------
    V_c : float
        Speed, m/s.
    beta_c : float
        Direction the water flows to, rad, world frame.
    psi : float
        Heading, rad.

    Returns
    -------
    (u_c, v_c, r_c) : tuple of 3 float
        ``(V_c cos(beta_c - psi), V_c sin(beta_c - psi), 0)``, m/s, m/s, rad/s.
    """
    rel = beta_c - psi
    return V_c * math.cos(rel), V_c * math.sin(rel), 0.0


def model_rhs_with_current(t: float, x, u, params: VehicleParams,
                           current: tuple[float, float]) -> np.ndarray:
    """Right-hand side of (38)/(40) with an irrotational current, ``f(t, x, u, params)``
    shaped like :func:`plant_dynamics` plus the current.

    The current is passed in the world frame, not as nu_c, because nu_c depends on the
    heading, which changes within a solver step; nu_c is evaluated at this x's psi.

    Parameters
    ----------
    t : float
        Time, s (unused; solver signature).
    x : array_like, shape (6,)
        State over ground (x m, y m, psi rad, u m/s, v m/s, r rad/s).
    u : array_like, shape (2,)
        Input (tau1 m/s^2, tau2 rad/s^2), applied as given.
    params : VehicleParams
        The plant's coefficients.
    current : (V_c, beta_c)
        Speed (m/s) and direction the water flows to (rad, world frame), constant.

    Returns
    -------
    ndarray, shape (6,)
        ``(xdot, ydot, psidot, udot, vdot, rdot)``: the model's own right-hand side at the
        relative state ``(x, y, psi, u - u_c, v - v_c, r)``, plus ``v_c^n`` in the position
        rows and ``nu_c_dot = (r v_c, -r u_c)`` in the surge and sway rows. With a zero
        current it equals ``plant_dynamics(t, x, u, params)`` bit for bit.
    """
    X, Y, psi, su, sv, sr = (float(s) for s in x)
    V_c, beta_c = float(current[0]), float(current[1])
    u_c, v_c, _ = body_velocity(V_c, beta_c, psi)
    out = plant_dynamics(t, (X, Y, psi, su - u_c, sv - v_c, sr), u, params)
    cx, cy = world_velocity(V_c, beta_c)
    out[0] += cx
    out[1] += cy
    out[3] += sr * v_c
    out[4] -= sr * u_c
    return out


def rk4_plant_step_with_current(x, tau1: float, tau2: float, dt: float, a: float,
                                b: float, c: float, d: float, kappa: float, V_c: float,
                                beta_c: float) -> tuple[float, ...]:
    """One RK4 step of the plant in a constant current, through the model's own fast step.

    In coordinates moving with the water, ``(x - c_x t, y - c_y t, psi, u_r, v_r, r)``,
    the plant is exactly (38)/(40) without current; so: to the water frame at t_k
    (``nu_r = nu - nu_c(psi_k)``), one :func:`rk4_plant_step`, back at
    t_k + dt (position + ``v_c^n dt``, ``nu = nu_r + nu_c(psi_{k+1})``). It is a 4th-order
    step of :func:`model_rhs_with_current` (not the same rounding as RK4 applied to it),
    and with a zero current it returns ``rk4_plant_step``'s numbers bit for bit.

    Parameters
    ----------
    x : tuple of 6 float
        State over ground at t_k.
    tau1, tau2 : float
        Applied (saturated) inputs, m/s^2, rad/s^2, held over the step.
    dt : float
        Step, s.
    a, b, c, d, kappa : float
        The plant's coefficients of (40).
    V_c, beta_c : float
        The current held over the step (m/s; rad, direction it flows to, world frame).

    Returns
    -------
    tuple of 6 float
        State over ground at t_k + dt.
    """
    X, Y, P, U, V, R = x
    u_c, v_c, _ = body_velocity(V_c, beta_c, P)
    Xr, Yr, Pr, Ur, Vr, Rr = rk4_plant_step((X, Y, P, U - u_c, V - v_c, R), tau1, tau2, dt,
                                            a, b, c, d, kappa)
    cx, cy = world_velocity(V_c, beta_c)
    u_c1, v_c1, _ = body_velocity(V_c, beta_c, Pr)
    return (Xr + cx * dt, Yr + cy * dt, Pr, Ur + u_c1, Vr + v_c1, Rr)


class Plant:
    """Every vehicle's true state, stepped with held saturated commands over one dt.

    Parameters
    ----------
    params : VehicleParams
        Shared by all vehicles (the thesis's formation uses one vehicle type).
    initial_states : mapping of str to tuple of 6 float
        Vehicle name -> state at t = 0.
    dt : float
        Integration step, s.
    """

    def __init__(self, params: VehicleParams, initial_states: dict, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ModelError(f'dt must be finite and > 0, got {dt!r}')
        self.params = params
        self.dt = float(dt)
        self.states: dict[str, State] = {}
        for name, x in initial_states.items():
            x = tuple(float(s) for s in x)
            if len(x) != 6 or not all(math.isfinite(s) for s in x):
                raise ModelError(f'{name}: initial_state must be 6 finite numbers, got {x!r}')
            self.states[name] = x
        self._names = tuple(self.states)
        self.k = 0

    @classmethod
    def from_scenario(cls, scenario) -> 'Plant':
        return cls(VehicleParams.from_scenario(scenario),
                   {v.name: v.initial_state for v in scenario.vehicles}, scenario.dt)

    def state(self, name: str) -> State:
        """True state of one vehicle at the current step."""
        return self.states[name]

    def applied(self, tau_hat: tuple[float, float]) -> tuple[float, float]:
        """What the thrusters deliver for a held command: ``sat(tau_hat)``."""
        p = self.params
        return saturate(tau_hat[0], p.tau1_max), saturate(tau_hat[1], p.tau2_max)

    def step(self, tau_hat: dict, *, current: tuple[float, float] | None = None) -> None:
        """Integrate every vehicle from step k to k + 1 holding ``sat(tau_hat[name])``.

        Parameters
        ----------
        tau_hat : mapping of str to (tau1, tau2)
            Held (unsaturated) commands per vehicle; each is saturated here.
        current : (V_c, beta_c), optional
            Ocean current held over the step (m/s; rad, the direction it flows to):
            :func:`rk4_plant_step_with_current`. None: no current.
        """
        dt = self.dt
        advance = self.advance
        for name in self._names:
            advance(name, tau_hat[name], dt, current=current)
        self.k += 1

    def advance(self, name: str, tau_hat: tuple[float, float], dt: float, *,
                current: tuple[float, float] | None = None) -> None:
        """Integrate one vehicle over ``dt`` s holding ``sat(tau_hat)`` (one RK4 step), the
        step counter unchanged: :meth:`step` of each vehicle, and the pieces of a step
        between two command arrivals of the free-running plant
        (:class:`auv_sim.free_running.ZohSchedule`).

        Parameters
        ----------
        name : str
            The vehicle.
        tau_hat : (tau1, tau2)
            Held (unsaturated) command; saturated here.
        dt : float
            Length of the piece, s (> 0).
        current : (V_c, beta_c), optional
            As in :meth:`step`.
        """
        p = self.params
        t1 = saturate(tau_hat[0], p.tau1_max)
        t2 = saturate(tau_hat[1], p.tau2_max)
        states = self.states
        if current is not None:
            states[name] = rk4_plant_step_with_current(states[name], t1, t2, dt, p.a, p.b,
                                                       p.c, p.d, p.kappa, *current)
        else:
            states[name] = rk4_plant_step(states[name], t1, t2, dt, p.a, p.b, p.c, p.d,
                                          p.kappa)
