"""The controller's and the triggers' equations, written once as scalar kernels.

Every function here is plain Python on floats, ints and tuples (no objects, no numpy, no
``**``, no exceptions), so that the very same function serves three callers:

- :class:`auv_control.controller.VehicleController` and the trigger classes of
  :mod:`auv_control.trigger` call it as Python (the scalar engine and the ROS nodes: no
  compilation at a node's start);
- :mod:`auv_sim.batch` compiles it with numba (``register_jitable``) for the batched
  engine. numba evaluates the same expressions in the same order with the same libm
  (``fastmath`` off, no FMA contraction), so the compiled results are the Python ones to
  the last bit (``test/test_batch.py`` checks it).

Keep it that way: a change here changes the scalar engine, the graph and the batch alike.
The equations are documented in :mod:`auv_control.controller` and
:mod:`auv_control.trigger`.
"""
from __future__ import annotations

import math

# module-level names: a call skips the attribute lookup (~20 ns; ~5 % of a run)
_cos, _sin, _tanh, _sqrt, _exp = math.cos, math.sin, math.tanh, math.sqrt, math.exp

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi], rad."""
    if -_PI < angle <= _PI:
        return angle
    return angle - _TWO_PI * math.ceil((angle - _PI) / _TWO_PI)


def delta_filter(C: float, T: float) -> tuple:
    """Exact ZOH discretization of the delta filter (57): x' = A x + B w with
    A = [[0, 1], [-C^2, -2C]], B = [0, 1], step T (s).

    Returns
    -------
    (phi00, phi01, phi10, phi11, gam0, gam1) : tuple of 6 float
        x_{k+1} = Phi x_k + Gamma w_k.
    """
    if C > 0.0:
        e = math.exp(-C * T)
        return (e * (1.0 + C * T), e * T, -e * C * C * T, e * (1.0 - C * T),
                (1.0 - e * (1.0 + C * T)) / (C * C), T * e)
    return (1.0, T, 0.0, 1.0, 0.5 * T * T, T)          # C = 0: a double integrator


def controller_constants(a: float, b: float, c: float, d: float, kappa: float, k_r: float,
                         k_u: float, k_delta: float, C_delta: float, k_g: float,
                         dt: float) -> tuple:
    """The constants :func:`control_step` unpacks, computed once per vehicle.

    Parameters
    ----------
    a, b, c, d, kappa : float
        Plant coefficients of (40) (b, c > 0).
    k_r, k_u, k_delta, C_delta, k_g : float
        Gains of (57)-(62), (72).
    dt : float
        Control step, s.

    Returns
    -------
    tuple of 20 float
        (rho, c, a, rho/c, 1 - a rho, 2 C_delta, C_delta^2, k_delta, kappa, d, k_r, k_u,
        k_g, dt) followed by :func:`delta_filter` of (C_delta, dt); rho = c / b.
    """
    rho = c / b
    return (rho, c, a, rho / c, 1.0 - a * rho, 2.0 * C_delta, C_delta * C_delta, k_delta,
            kappa, d, k_r, k_u, k_g, dt) + delta_filter(C_delta, dt)


def h_decay(k_h: float, r_d: float, dt: float) -> float:
    """Factor of the exact step of (58): h_{k+1} = h_k exp(-k_h r_d^2 dt)."""
    return math.exp(-k_h * r_d * r_d * dt)


#: Above this mu T the overdamped transition of (59) is taken from its eigenvalues (no
#: cancellation left: e^{s2 T} / e^{s1 T} = e^{-2 mu T} <= e^{-1}); below it from cosh and
#: sinh (no overflow possible: lam < 2 sqrt(omega_g^2 + (0.5 / T)^2)).
_G_EIGEN_FORM = 0.5


def g_transition(k_g: float, omega_g: float, u_d: float, dt: float) -> tuple:
    """Exact step of (59), g'' = -k_g u_d^2 g' - omega_g^2 g, with u_d held over the step.

    The thesis's (59) has omega_g = 1 rad/s (``gains.omega_g``; a slower
    excitation is the smooth-stabilization option). (59) is linear with u_d held:
    x = (g, g') obeys x' = A x, A = [[0, 1], [-w2, -lam]], w2 = omega_g^2,
    lam = k_g u_d^2, so x_{k+1} = e^{A dt} x_k exactly, for every lam: unconditionally
    stable (lam >= 0: the energy w2 g^2 + g'^2 never grows), unlike one RK4 step, which
    diverges once lam dt exceeds about 2.8 (a slot 177 m off a turning leader moves at
    ~36 m/s: lam dt ~ 26). With alpha = -lam / 2,
    e^{A T} = e^{alpha T} (I f(T) + (A - alpha I) s(T)):

    - lam^2 / 4 <= w2 (under- or critically damped), omega = sqrt(w2 - lam^2 / 4):
      f = cos(omega T), s = sin(omega T) / omega (-> T as omega -> 0: critical damping);
    - lam^2 / 4 > w2, mu = sqrt(lam^2 / 4 - w2): f = cosh(mu T), s = sinh(mu T) / mu
      while mu T < 0.5; beyond, the same matrix from the eigenvalues
      s1 = -w2 / (lam / 2 + mu) (written so, it keeps its digits when lam is large) and
      s2 = -(lam / 2 + mu): e^{A T} = (e^{s1 T} (A - s2 I) - e^{s2 T} (A - s1 I)) / (s1 - s2).

    Parameters
    ----------
    k_g : float
        Gain of (59), s^2/m^2.
    omega_g : float
        Natural frequency of (59), rad/s (1 in the thesis).
    u_d : float
        Desired surge held over the step, m/s.
    dt : float
        Step, s.

    Returns
    -------
    (phi00, phi01, phi10, phi11) : tuple of 4 float
        (g, g')_{k+1} = Phi (g, g')_k.
    """
    lam = k_g * u_d * u_d
    w2 = omega_g * omega_g
    half = 0.5 * lam
    disc = half * half - w2
    if disc <= 0.0:
        omega = _sqrt(-disc)
        x = omega * dt
        f = _cos(x)
        s = _sin(x) / omega if x > 1e-8 else dt
        e = _exp(-half * dt)
        return (e * (f + half * s), e * s, -w2 * (e * s), e * (f - half * s))
    mu = _sqrt(disc)
    if mu * dt < _G_EIGEN_FORM:
        x = mu * dt
        e = _exp(-half * dt)
        f = math.cosh(x)
        s = math.sinh(x) / mu
        return (e * (f + half * s), e * s, -w2 * (e * s), e * (f - half * s))
    s1 = -w2 / (half + mu)
    s2 = -(half + mu)
    e1, e2 = _exp(s1 * dt), _exp(s2 * dt)
    D = s1 - s2
    return ((s1 * e2 - s2 * e1) / D, (e1 - e2) / D, w2 * ((e2 - e1) / D),
            (s1 * e1 - s2 * e2) / D)


def control_step(state, ref, aux, h_factor: float, g_phi, p) -> tuple:
    """One step of the chapter-4 law (49)-(62), (72) and of the auxiliary states (57)-(59).

    Parameters
    ----------
    state : tuple of 6 float
        Measured (x, y, psi, u, v, r) at step k.
    ref : tuple of 9 float
        Reference (x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, vdot_d, rdot_d) at step k.
    aux : tuple of 5 float
        (delta, deltadot, h, g, gdot) at step k.
    h_factor : float
        :func:`h_decay` of r_d (callers cache it while r_d does not change).
    g_phi : tuple of 4 float
        :func:`g_transition` of u_d (callers cache it while u_d does not change).
    p : tuple
        :func:`controller_constants`.

    Returns
    -------
    tuple of 11 float
        (tau1, tau2, x_e, y_e, psi_e, z2, delta, deltadot, h, g, gdot): the unsaturated
        law (72)/(62) (m/s^2, rad/s^2), the errors (49) (m, m, rad, psi_e wrapped), z2
        of (53) (m) and the auxiliary states at step k + 1, every sampled input held over
        [t_k, t_{k+1}).
    """
    X, Y, P, U, V, R = state
    x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, _vdot_d, rdot_d = ref
    delta, deltadot, h, g, gdot = aux
    (rho, c, a, rho_c, one_m_arho, C2, CC, k_delta, kappa, d, k_r, k_u, k_g, dt,
     p00, p01, p10, p11, g0, g1) = p
    # errors (49) in the body frame, psi_e wrapped (thesis note 7); (51), (53)
    cp, sp = _cos(P), _sin(P)
    dx, dy = X - x_d, Y - y_d
    x_e = cp * dx + sp * dy
    y_e = -sp * dx + cp * dy
    psi_e = P - psi_d
    if not (-_PI < psi_e <= _PI):
        psi_e = wrap_angle(psi_e)
    u_e = U - u_d
    z1 = x_e + rho * u_e
    z2 = y_e + rho_c * (V - v_d)
    w = k_delta * h * _tanh((g + u_d) * z2)                    # forcing of (57)
    deltaddot = w - C2 * deltadot - CC * delta                      # (57)
    psibar_e = psi_e + delta                                        # (60)
    rbar_e = R - r_d + deltadot                                     # (61)
    tau2 = (-kappa * U * V + rdot_d - deltaddot + d * (r_d - deltadot)
            - k_r * _tanh(rbar_e + psibar_e))                   # (62)
    f1 = u_d * (1.0 - _cos(delta)) + v_d * _sin(delta)      # (71)
    tau1 = (udot_d + a * u_d + (-r_d + deltadot) / c * v_d
            - (f1 + one_m_arho * u_e) / rho - k_u * _tanh(z1))  # (72)
    # auxiliary states -> k + 1, each exactly with its input held over the step: (57)
    # with w, (58) with r_d, (59) with u_d
    q00, q01, q10, q11 = g_phi
    return (tau1, tau2, x_e, y_e, psi_e, z2,
            p00 * delta + p01 * deltadot + g0 * w,
            p10 * delta + p11 * deltadot + g1 * w,
            h * h_factor,
            q00 * g + q01 * gdot,
            q10 * g + q11 * gdot)



def virtual_sway(S: float, r: float, v: float, b: float, c: float, dt: float) -> tuple:
    """The sway of a virtual AUV (48) that moves at the speed sqrt(S) and turns at r.

    Its surge is what the speed leaves, u = sqrt(S - v^2) (radicand clipped at 0), its sway
    obeys (48), vdot = -c u r - b v, and udot = -v vdot / u with S held (0 when u = 0).
    The guidance's virtual structure (122) (:func:`auv_formation.kernels.virtual_structure`)
    and the water-frame reference (:func:`.water_reference`) both step their sway with it.

    Parameters
    ----------
    S : float
        Squared speed, m^2/s^2, held over the step.
    r : float
        Turn rate, rad/s, held over the step.
    v : float
        Sway at step k, m/s.
    b, c : float
        Model coefficients of (40).
    dt : float
        Step, s.

    Returns
    -------
    (u, vdot, udot, v_next) : tuple of 4 float
        m/s, m/s^2, m/s^2, and v at step k + 1 by one RK4 step.
    """
    q = S - v * v
    u = _sqrt(q) if q > 0.0 else 0.0
    vdot = -c * u * r - b * v
    udot = -v * vdot / u if u > 0.0 else 0.0
    h2 = 0.5 * dt
    k1 = vdot
    w = v + h2 * k1
    q = S - w * w
    k2 = -c * (_sqrt(q) if q > 0.0 else 0.0) * r - b * w
    w = v + h2 * k2
    q = S - w * w
    k3 = -c * (_sqrt(q) if q > 0.0 else 0.0) * r - b * w
    w = v + dt * k3
    q = S - w * w
    k4 = -c * (_sqrt(q) if q > 0.0 else 0.0) * r - b * w
    return u, vdot, udot, v + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# Triggers. ``last`` is the step of the channel's last event, -1 before the first one.

def relative_fires(k: int, last: int, value: float, held: float, C: float, D: float,
                   min_steps: int) -> bool:
    """Rule (97) for one channel at step k: fires when
    ``abs(value - held) >= C abs(held) + D`` (at equality too); the first step always
    fires (t_{i,0} = 0) and none fires before ``min_steps`` steps since the last event."""
    if last < 0:
        return True
    if k - last < min_steps:
        return False
    return abs(value - held) >= C * abs(held) + D


def joint_fires(k: int, last: int, values, held, A, B, min_steps: int) -> bool:
    """Rule (124)-(126) at step k: the test of :func:`relative_fires` with (A_i, B_i) on
    every channel, ``last`` the joint last event; any channel firing re-samples all."""
    for i in range(len(values)):
        if relative_fires(k, last, values[i], held[i], A[i], B[i], min_steps):
            return True
    return False


def dynamic_constants(decay: float, dt: float) -> tuple:
    """(a, b) of the exact step of Girard's internal variable over one control step,
    ``eta' = -decay eta + slack`` with the slack held over the step:
    ``eta_{k+1} = a eta_k + b slack_k``, a = exp(-decay dt), b = (1 - a) / decay
    (decay = 0: a = 1, b = dt)."""
    if decay > 0.0:
        a = math.exp(-decay * dt)
        return (a, (1.0 - a) / decay)
    return (1.0, dt)


def dynamic_slack(value: float, held: float, C: float, D: float) -> float:
    """The static rule's margin on one channel, ``C abs(held) + D - abs(value - held)``:
    (97) (or (124)-(126) with A, B) fires exactly when it is <= 0."""
    return C * abs(held) + D - abs(value - held)


def dynamic_fires(k: int, last: int, eta: float, value: float, held: float, C: float,
                  D: float, theta: float, min_steps: int) -> bool:
    """Girard's dynamic rule on one channel at step k: fires when
    ``eta + theta * slack <= 0`` (slack of :func:`dynamic_slack`, eta the internal variable
    at t_k); the first step always fires and none before ``min_steps`` steps since the last
    event, as in :func:`relative_fires`."""
    if last < 0:
        return True
    if k - last < min_steps:
        return False
    return eta + theta * dynamic_slack(value, held, C, D) <= 0.0


def dynamic_eta(eta: float, value: float, held: float, C: float, D: float, a: float,
                b: float) -> float:
    """eta_{k+1} from eta_k: the exact step (a, b of :func:`dynamic_constants`) with the
    slack of step k after its decision (``held`` the value held over [t_k, t_{k+1}))."""
    return a * eta + b * dynamic_slack(value, held, C, D)


def joint_dynamic_fires(k: int, last: int, eta, values, held, A, B, theta: float,
                        min_steps: int) -> bool:
    """The dynamic joint rule at step k: :func:`dynamic_fires` on every channel i with its
    own eta_i and (A_i, B_i), ``last`` the joint last event; any channel firing re-samples
    all."""
    for i in range(len(values)):
        if dynamic_fires(k, last, eta[i], values[i], held[i], A[i], B[i], theta, min_steps):
            return True
    return False


#: A period within this many steps of a whole number of steps is that number (0.1 s / 0.01 s
#: is 10.000000000000002 in floating point).
PERIOD_SNAP = 1e-9


def periodic_period_steps(period: float, dt: float, min_steps: int) -> float:
    """The sampling period of a periodic trigger in steps (may be fractional), at least one
    step and at least ``min_steps``."""
    p = period / dt
    whole = round(p)
    if abs(p - whole) <= PERIOD_SNAP * max(1.0, p):
        p = float(whole)
    return max(1.0, p, float(min_steps))


def periodic_fires(k: int, count: int, period_steps: float) -> bool:
    """Time-triggered sampling at t_j = j * period: the sample j (``count`` = j samples taken
    so far) at the first step at or after ``j * period_steps``. A whole number of steps
    gives every ``period_steps``-th step; a fractional one keeps the mean period exact, so
    that a run of N steps takes ``floor(N / period_steps) + 1`` samples."""
    return k >= math.ceil(count * period_steps - PERIOD_SNAP)
