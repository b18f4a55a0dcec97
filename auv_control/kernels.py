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

from auv_sim.model import rk4_plant_step_with_current, saturate

# module-level names: a call skips the attribute lookup (~20 ns; ~5 % of a run)
_cos, _sin, _tanh, _sqrt, _exp = math.cos, math.sin, math.tanh, math.sqrt, math.exp
_atan2 = math.atan2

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

    The thesis's (59) has omega_g = 1 rad/s (``gains.omega_g``, issue 17: a slower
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
    # errors (49) in the body frame, psi_e wrapped (NOTES item 7); (51), (53)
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
    and the water-frame reference (:func:`water_reference`) both step their sway with it.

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


# Current compensation (auv_control.current_observer): the observer's Kalman filter and
# the reference as the water sees it. ``obs`` is (u, v, c_x, c_y) followed by the 10
# entries of the symmetric 4 x 4 covariance P, row by row on and above the diagonal:
# (P00, P01, P02, P03, P11, P12, P13, P22, P23, P33).

def observer_prior(initial_std: float) -> tuple:
    """The observer's state before the first measurement: velocity unknown (variance
    1e4 m^2/s^2: the first update takes the measurement), current 0 with the variance
    initial_std^2 per component."""
    c0 = initial_std * initial_std
    return (0.0, 0.0, 0.0, 0.0, 1e4, 0.0, 0.0, 0.0, 1e4, 0.0, 0.0, c0, 0.0, c0)


def observer_update(obs, u_m: float, v_m: float, R: float) -> tuple:
    """Kalman measurement update with the odometry's (u, v): y = H s + n, H = [I2 0],
    n ~ N(0, R I2). With S = H P H^T + R I2 (2 x 2, inverted in closed form),
    K = P H^T S^-1, s+ = s + K (y - H s), P+ = P - K S K^T = P - P H^T S^-1 H P.

    Parameters
    ----------
    obs : tuple of 14 float
        Predicted state and covariance (see above).
    u_m, v_m : float
        Measured surge and sway over ground, m/s.
    R : float
        Measurement variance of u and v, m^2/s^2.

    Returns
    -------
    tuple of 14 float
        Updated state and covariance.
    """
    s0, s1, s2, s3, P00, P01, P02, P03, P11, P12, P13, P22, P23, P33 = obs
    S00 = P00 + R
    S11 = P11 + R
    det = S00 * S11 - P01 * P01
    i00, i01, i11 = S11 / det, -P01 / det, S00 / det
    e0, e1 = u_m - s0, v_m - s1
    # K row i = (P_i0, P_i1) S^-1
    K00, K01 = P00 * i00 + P01 * i01, P00 * i01 + P01 * i11
    K10, K11 = P01 * i00 + P11 * i01, P01 * i01 + P11 * i11
    K20, K21 = P02 * i00 + P12 * i01, P02 * i01 + P12 * i11
    K30, K31 = P03 * i00 + P13 * i01, P03 * i01 + P13 * i11
    return (s0 + K00 * e0 + K01 * e1, s1 + K10 * e0 + K11 * e1,
            s2 + K20 * e0 + K21 * e1, s3 + K30 * e0 + K31 * e1,
            P00 - (K00 * P00 + K01 * P01), P01 - (K00 * P01 + K01 * P11),
            P02 - (K00 * P02 + K01 * P12), P03 - (K00 * P03 + K01 * P13),
            P11 - (K10 * P01 + K11 * P11), P12 - (K10 * P02 + K11 * P12),
            P13 - (K10 * P03 + K11 * P13), P22 - (K20 * P02 + K21 * P12),
            P23 - (K20 * P03 + K21 * P13), P33 - (K30 * P03 + K31 * P13))


def observer_predict(obs, psi: float, r: float, tau1_held: float, tau1_max: float,
                     a: float, b: float, c: float, dt: float, q_nu: float,
                     q_c: float) -> tuple:
    """Kalman prediction over [t_k, t_{k+1}) of the surge and sway over ground and the
    world current, the model (40) in a current (:mod:`auv_sim.model`) linear in
    s = (u, v, c_x, c_y) once psi, r and tau1 are held at step k's::

        u_dot = -a u + (r / c) v + tau1 + a u_c + r (1 - 1/c) v_c
        v_dot = -c r u - b v + (c - 1) r u_c + b v_c
        (u_c, v_c) = R(psi)^T (c_x, c_y),   c_dot = w (a random walk)

    i.e. s_dot = A s + (tau1, 0, 0, 0) with A's last two rows zero, stepped by Euler:
    F = I + dt A, s- = F s + dt (tau1, 0, 0, 0), P- = F P F^T + Q,
    Q = dt diag(q_nu, q_nu, q_c, q_c).

    Parameters
    ----------
    obs : tuple of 14 float
        Updated state and covariance at step k.
    psi, r : float
        Measured heading (rad) and turn rate (rad/s) at step k.
    tau1_held, tau1_max : float
        The held surge command and its limit, m/s^2: the plant applies
        sat(tau1_held) over the step, and so does the model here.
    a, b, c : float
        The controller's model coefficients of (40).
    dt : float
        Step, s.
    q_nu : float
        Spectral density of the velocity model's noise, (m/s^2)^2 s.
    q_c : float
        Spectral density of the current's random walk, (m/s)^2 / s.

    Returns
    -------
    tuple of 14 float
        Predicted state and covariance at step k + 1.
    """
    s0, s1, s2, s3, P00, P01, P02, P03, P11, P12, P13, P22, P23, P33 = obs
    tau1 = (tau1_max if tau1_held > tau1_max
            else (-tau1_max if tau1_held < -tau1_max else tau1_held))
    cp, sp = _cos(psi), _sin(psi)
    kr = r * (1.0 - 1.0 / c)
    cr = (c - 1.0) * r
    # the two non-zero rows of A
    a00, a01, a02, a03 = -a, r / c, a * cp - kr * sp, a * sp + kr * cp
    a10, a11, a12, a13 = -c * r, -b, cr * cp - b * sp, cr * sp + b * cp
    # M = A P (its two non-zero rows)
    m00 = a00 * P00 + a01 * P01 + a02 * P02 + a03 * P03
    m01 = a00 * P01 + a01 * P11 + a02 * P12 + a03 * P13
    m02 = a00 * P02 + a01 * P12 + a02 * P22 + a03 * P23
    m03 = a00 * P03 + a01 * P13 + a02 * P23 + a03 * P33
    m10 = a10 * P00 + a11 * P01 + a12 * P02 + a13 * P03
    m11 = a10 * P01 + a11 * P11 + a12 * P12 + a13 * P13
    m12 = a10 * P02 + a11 * P12 + a12 * P22 + a13 * P23
    m13 = a10 * P03 + a11 * P13 + a12 * P23 + a13 * P33
    # F P F^T = P + dt (M + M^T) + dt^2 M A^T, M and M A^T non-zero in rows 0 and 1 only
    n00 = m00 * a00 + m01 * a01 + m02 * a02 + m03 * a03
    n01 = m00 * a10 + m01 * a11 + m02 * a12 + m03 * a13
    n11 = m10 * a10 + m11 * a11 + m12 * a12 + m13 * a13
    dt2 = dt * dt
    qv, qc = q_nu * dt, q_c * dt
    return (s0 + dt * (a00 * s0 + a01 * s1 + a02 * s2 + a03 * s3 + tau1),
            s1 + dt * (a10 * s0 + a11 * s1 + a12 * s2 + a13 * s3),
            s2, s3,
            P00 + dt * (m00 + m00) + dt2 * n00 + qv,
            P01 + dt * (m01 + m10) + dt2 * n01,
            P02 + dt * m02,
            P03 + dt * m03,
            P11 + dt * (m11 + m11) + dt2 * n11 + qv,
            P12 + dt * m12,
            P13 + dt * m13,
            P22 + qc, P23, P33 + qc)


def water_state(state, c_x: float, c_y: float) -> tuple:
    """The measured state with its velocity through the water: (u, v) less the current
    in the body frame, (u_c, v_c) = R(psi)^T (c_x, c_y) (:func:`auv_sim.model.body_velocity`
    of the same current); positions, psi and r unchanged."""
    X, Y, psi, u, v, r = state
    cp, sp = _cos(psi), _sin(psi)
    return (X, Y, psi, u - (cp * c_x + sp * c_y), v - (-sp * c_x + cp * c_y), r)


def water_reference(ref, c_x: float, c_y: float, v_w: float, min_speed: float, b: float,
                    c: float, dt: float) -> tuple:
    """The reference as the water sees it, for tracking in a current (c_x, c_y).

    In coordinates moving with the water the plant is the current-free (40)
    (:mod:`auv_sim.model`), and the position error p - p_d is the same in both frames
    (both positions move by the same integral of the current). What changes is the
    velocity: the reference moves through the water at w = R(psi_d) (u_d, v_d) - c, and an
    underactuated AUV can only move at w by heading along w's course chi less its drift
    angle. So the reference handed to the chapter-4 law is a virtual AUV (48) moving
    through the water at w: speed |w|, sway v_w of its own (:func:`virtual_sway` with
    S = |w|^2 and r = chi_dot), heading psi_w = chi - atan2(v_w, u_w), r_w = chi_dot,
    udot_w = (d|w|^2/dt / 2 - v_w vdot_w) / u_w, rdot_w = 0 (as the slot reference, the
    drift angle's own rate is left out). chi_dot and d|w|^2/dt come from the reference's
    acceleration over ground, d/dt R(psi_d) nu_d = R(psi_d) (udot_d - r_d v_d,
    vdot_d + r_d u_d), with the current held.

    Below ``min_speed`` through the water the course is undefined: the reference keeps
    its pose and heading psi_d with every velocity 0, and v_w restarts at 0.

    Parameters
    ----------
    ref : tuple of 9 float
        (x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, vdot_d, rdot_d) over ground.
    c_x, c_y : float
        The current (estimate), world frame, m/s.
    v_w : float
        The water reference's sway at step k, m/s (0 at the start).
    min_speed : float
        m/s, > 0.
    b, c : float
        Model coefficients of (40).
    dt : float
        Step, s.

    Returns
    -------
    tuple of 10 float
        The water reference (9, positions unchanged) and v_w at step k + 1.
    """
    x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, vdot_d, _rdot_d = ref
    cp, sp = _cos(psi_d), _sin(psi_d)
    wx = cp * u_d - sp * v_d - c_x
    wy = sp * u_d + cp * v_d - c_y
    S = wx * wx + wy * wy
    if S < min_speed * min_speed:
        return (x_d, y_d, psi_d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    abx, aby = udot_d - r_d * v_d, vdot_d + r_d * u_d
    ax = cp * abx - sp * aby
    ay = sp * abx + cp * aby
    chi_dot = (wx * ay - wy * ax) / S
    u_w, vdot_w, udot_w, v_next = virtual_sway(S, chi_dot, v_w, b, c, dt)
    if u_w > 0.0:
        udot_w += (wx * ax + wy * ay) / u_w
    return (x_d, y_d, _atan2(wy, wx) - _atan2(v_w, u_w), u_w, v_w, chi_dot, udot_w,
            vdot_w, 0.0, v_next)



# Navigation filter (auv_control.navigation): an extended Kalman filter on the 3-DOF model
# in a current. Per vehicle a flat buffer ``nav`` from offset ``o``: the state s (8) =
# (x, y, psi, u, v, r, c_x, c_y), its covariance P (8 x 8, row-major), then scratch for
# the Jacobian F and F P (8 x 8 each). A Python list (scalar engine, node) or a row of the
# batch's flat array (numba): the same indexing, no views, no allocation.
NAV_N = 8
NAV_P = 8               # offset of P in a vehicle's buffer
NAV_F = 72              # of F
NAV_T = 136             # of F P
NAV_SIZE = 200


def nav_prior(nav, o: int, initial_std: float) -> None:
    """The filter before the first measurement: every state 0, the pose and velocity
    unknown (variance 1e4: the first update takes the odometry), the current with the
    variance initial_std^2 per component."""
    for i in range(NAV_SIZE):
        nav[o + i] = 0.0
    for i in range(6):
        nav[o + NAV_P + i * 9] = 1e4
    v = initial_std * initial_std
    nav[o + NAV_P + 6 * 9] = v
    nav[o + NAV_P + 7 * 9] = v


def nav_update(nav, o: int, m: int, y: float, R: float) -> None:
    """Kalman update with one odometry channel m (0..5: x, y, psi, u, v, r), measured y
    with variance R: with the column p = P e_m, S = P_mm + R, K = p / S,
    s += K (y - s_m) (psi's innovation wrapped to (-pi, pi], then psi wrapped), P -= p p^T / S.
    The six channels one after the other are the joint update with R diagonal."""
    P = o + NAV_P
    e = y - nav[o + m]
    if m == 2:
        e = wrap_angle(e)
    S = nav[P + m * 9] + R
    for i in range(NAV_N):
        nav[o + NAV_T + i] = nav[P + i * 8 + m]          # the column p (before the update)
    for i in range(NAV_N):
        Ki = nav[o + NAV_T + i] / S
        nav[o + i] += Ki * e
        for j in range(NAV_N):
            nav[P + i * 8 + j] -= Ki * nav[o + NAV_T + j]
    if m == 2:
        nav[o + 2] = wrap_angle(nav[o + 2])


def nav_jacobian(nav, o: int, a: float, b: float, c: float, d: float, kappa: float,
                 dt: float) -> None:
    """F = I + dt A into the buffer, A = df/ds of the model (40) in a current at s
    (auv_sim.model: kinematics with the velocity over ground; damping, Coriolis and Munk
    terms in the velocity through the water (u_r, v_r) = (u, v) - R(psi)^T c)."""
    F = o + NAV_F
    psi, u, v, r, cx, cy = nav[o + 2], nav[o + 3], nav[o + 4], nav[o + 5], nav[o + 6], nav[o + 7]
    cp, sp = _cos(psi), _sin(psi)
    uc = cp * cx + sp * cy
    vc = -sp * cx + cp * cy
    ur, vr = u - uc, v - vc
    k = 1.0 - 1.0 / c
    for i in range(64):
        nav[F + i] = 0.0
    A = (
        # x, y, psi
        (0, 2, -u * sp - v * cp), (0, 3, cp), (0, 4, -sp),
        (1, 2, u * cp - v * sp), (1, 3, sp), (1, 4, cp),
        (2, 5, 1.0),
        # u_dot = v r / c - a u + a u_c + k r v_c + tau1
        (3, 2, a * vc - k * r * uc), (3, 3, -a), (3, 4, r / c), (3, 5, v / c + k * vc),
        (3, 6, a * cp - k * r * sp), (3, 7, a * sp + k * r * cp),
        # v_dot = -c r u - b v + (c - 1) r u_c + b v_c
        (4, 2, (c - 1.0) * r * vc - b * uc), (4, 3, -c * r), (4, 4, -b),
        (4, 5, -c * u + (c - 1.0) * uc), (4, 6, (c - 1.0) * r * cp - b * sp),
        (4, 7, (c - 1.0) * r * sp + b * cp),
        # r_dot = kappa u_r v_r - d r + tau2
        (5, 2, kappa * (ur * uc - vr * vc)), (5, 3, kappa * vr), (5, 4, kappa * ur),
        (5, 5, -d), (5, 6, kappa * (ur * sp - vr * cp)), (5, 7, -kappa * (vr * sp + ur * cp)),
    )
    for i, j, val in A:
        nav[F + i * 8 + j] = dt * val
    for i in range(NAV_N):
        nav[F + i * 9] += 1.0


def nav_mean(nav, o: int, tau1_held: float, tau2_held: float, tau1_max: float,
             tau2_max: float, a: float, b: float, c: float, d: float, kappa: float,
             dt: float) -> None:
    """The state's prediction to t_{k+1}: the plant's own RK4 step in a current
    (:func:`auv_sim.model.rk4_plant_step_with_current`, the model's one copy) with the
    controller's coefficients, the held commands saturated as the plant saturates them
    and the estimated current held; psi wrapped."""
    t1 = saturate(tau1_held, tau1_max)
    t2 = saturate(tau2_held, tau2_max)
    cx, cy = nav[o + 6], nav[o + 7]
    x = rk4_plant_step_with_current(
        (nav[o], nav[o + 1], nav[o + 2], nav[o + 3], nav[o + 4], nav[o + 5]), t1, t2, dt,
        a, b, c, d, kappa, _sqrt(cx * cx + cy * cy), _atan2(cy, cx))
    nav[o], nav[o + 1], nav[o + 2] = x[0], x[1], wrap_angle(x[2])
    nav[o + 3], nav[o + 4], nav[o + 5] = x[3], x[4], x[5]


def nav_covariance(nav, o: int, dt: float, q_u: float, q_v: float, q_r: float,
                   q_c: float) -> None:
    """P = F P F^T + Q with the F of :func:`nav_jacobian`, Q = dt diag(0, 0, 0, q_u, q_v,
    q_r, q_c, q_c) (the velocity model's and the current's noise densities)."""
    P, F, T = o + NAV_P, o + NAV_F, o + NAV_T
    for i in range(NAV_N):                     # T = F P
        for j in range(NAV_N):
            acc = 0.0
            for m in range(NAV_N):
                acc += nav[F + i * 8 + m] * nav[P + m * 8 + j]
            nav[T + i * 8 + j] = acc
    for i in range(NAV_N):                     # P = T F^T, symmetric
        for j in range(i, NAV_N):
            acc = 0.0
            for m in range(NAV_N):
                acc += nav[T + i * 8 + m] * nav[F + j * 8 + m]
            nav[P + i * 8 + j] = acc
            nav[P + j * 8 + i] = acc
    nav[P + 27] += q_u * dt
    nav[P + 36] += q_v * dt
    nav[P + 45] += q_r * dt
    nav[P + 54] += q_c * dt
    nav[P + 63] += q_c * dt



# A follower's tracker of the leader's pose (auv_formation.guidance, navigation filter on):
# a Kalman filter on (x_l, y_l, psi_l) driven by the broadcast leader velocity, measured by
# the sonar. ``trk`` is (x, y, psi) and the 6 entries of its symmetric covariance
# (P00, P01, P02, P11, P12, P22).

def tracker_prior() -> tuple:
    """Before the first sonar sample: the pose unknown (variance 1e4)."""
    return (0.0, 0.0, 0.0, 1e4, 0.0, 0.0, 1e4, 0.0, 1e4)


def tracker_update(trk, x: float, y: float, psi: float, R_x: float, R_y: float,
                   R_psi: float) -> tuple:
    """Kalman update with one sonar sample (x, y, psi), channel after channel (R diagonal:
    the joint update), psi's innovation wrapped, then psi wrapped."""
    s = (trk[0], trk[1], trk[2])
    p00, p01, p02, p11, p12, p22 = trk[3], trk[4], trk[5], trk[6], trk[7], trk[8]
    # x
    S = p00 + R_x
    k0, k1, k2 = p00 / S, p01 / S, p02 / S
    e = x - s[0]
    s = (s[0] + k0 * e, s[1] + k1 * e, s[2] + k2 * e)
    p00, p01, p02, p11, p12, p22 = (p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02,
                                    p11 - k1 * p01, p12 - k1 * p02, p22 - k2 * p02)
    # y
    S = p11 + R_y
    k0, k1, k2 = p01 / S, p11 / S, p12 / S
    e = y - s[1]
    s = (s[0] + k0 * e, s[1] + k1 * e, s[2] + k2 * e)
    p00, p01, p02, p11, p12, p22 = (p00 - k0 * p01, p01 - k0 * p11, p02 - k0 * p12,
                                    p11 - k1 * p11, p12 - k1 * p12, p22 - k2 * p12)
    # psi
    S = p22 + R_psi
    k0, k1, k2 = p02 / S, p12 / S, p22 / S
    e = wrap_angle(psi - s[2])
    s = (s[0] + k0 * e, s[1] + k1 * e, wrap_angle(s[2] + k2 * e))
    return (s[0], s[1], s[2], p00 - k0 * p02, p01 - k0 * p12, p02 - k0 * p22,
            p11 - k1 * p12, p12 - k1 * p22, p22 - k2 * p22)


def tracker_predict(trk, u: float, v: float, r: float, dt: float, q_xy: float,
                    q_psi: float) -> tuple:
    """Kalman prediction over one step with the leader velocity (u, v, r) held (the last
    broadcast): Euler of the kinematics (38), x += dt (u cos psi - v sin psi),
    y += dt (u sin psi + v cos psi), psi += dt r; P = F P F^T + dt diag(q_xy, q_xy, q_psi)
    with F = I + dt d(kinematics)/d(x, y, psi) (a stale broadcast is what q covers)."""
    x, y, psi = trk[0], trk[1], trk[2]
    p00, p01, p02, p11, p12, p22 = trk[3], trk[4], trk[5], trk[6], trk[7], trk[8]
    cp, sp = _cos(psi), _sin(psi)
    f02 = -dt * (u * sp + v * cp)          # F = [[1, 0, f02], [0, 1, f12], [0, 0, 1]]
    f12 = dt * (u * cp - v * sp)
    return (x + dt * (u * cp - v * sp), y + dt * (u * sp + v * cp), wrap_angle(psi + dt * r),
            p00 + 2.0 * f02 * p02 + f02 * f02 * p22 + q_xy * dt,
            p01 + f02 * p12 + f12 * p02 + f02 * f12 * p22,
            p02 + f02 * p22,
            p11 + 2.0 * f12 * p12 + f12 * f12 * p22 + q_xy * dt,
            p12 + f12 * p22,
            p22 + q_psi * dt)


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
