"""The estimators' equations, written once as scalar kernels: the current observer and
the water-frame reference (:mod:`auv_control.current_observer`), the navigation filter
(:mod:`auv_control.navigation`) and the followers' tracker of the leader
(:class:`auv_formation.guidance.FollowerGuidance`).

Plain Python on floats, tuples and flat buffers, like :mod:`auv_control.kernels` (read
its docstring): the scalar engine and the nodes call these functions as Python, the
batched engine (:mod:`auv_sim.batch`) compiles the same functions with numba. A flat
buffer is a Python list in the scalar objects and a row of a run's array in the batch,
indexed alike, so that neither allocates nor makes a view at a step.
"""
from __future__ import annotations

import math

from auv_control.kernels import virtual_sway, wrap_angle
from auv_sim.model import rk4_plant_step_with_current, saturate

# module-level names: a call skips the attribute lookup
_cos, _sin, _sqrt, _atan2 = math.cos, math.sin, math.sqrt, math.atan2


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
    through the water at w: speed ``|w|``, sway v_w of its own (:func:`.virtual_sway` with
    ``S = |w|^2`` and r = chi_dot), heading psi_w = chi - atan2(v_w, u_w), r_w = chi_dot,
    ``udot_w = (d|w|^2/dt / 2 - v_w vdot_w) / u_w``, rdot_w = 0 (as the slot reference, the
    drift angle's own rate is left out). chi_dot and ``d|w|^2/dt`` come from the reference's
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


def kalman_channel(buf, o: int, n: int, p: int, t: int, m: int, e: float, R: float) -> None:
    """The scalar Kalman update of state m with the innovation e and the variance R, on a
    flat buffer from offset o: the state (n) first, its covariance P (n x n, row-major)
    from o + p, scratch for a column (n) from o + t. With the column p = P e_m (before
    the update), S = P_mm + R, K = p / S: s += K e, P -= p p^T / S. The navigation
    filter's (:func:`nav_update`) and the leader tracker's (:func:`tracker_update`)."""
    P = o + p
    S = buf[P + m * (n + 1)] + R
    for i in range(n):
        buf[o + t + i] = buf[P + i * n + m]
    for i in range(n):
        Ki = buf[o + t + i] / S
        buf[o + i] += Ki * e
        for j in range(n):
            buf[P + i * n + j] -= Ki * buf[o + t + j]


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
    e = y - nav[o + m]
    if m == 2:
        e = wrap_angle(e)
    kalman_channel(nav, o, NAV_N, NAV_P, NAV_T, m, e, R)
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
# a Kalman filter on the leader's (x_l, y_l, psi_l) and a ground drift (b_x, b_y), driven
# by the broadcast leader velocity, measured by the sonar. Per follower a flat buffer
# ``trk`` from offset ``o``, as the navigation filter's: the state s (5) = (x, y, psi, b_x,
# b_y), its covariance P (5 x 5, row-major), then scratch for the update's column (5).
TRK_N = 5
TRK_P = 5               # offset of P in a follower's buffer
TRK_T = 30              # of the scratch column
TRK_SIZE = 35


def tracker_prior(trk, o: int, drift_std: float) -> None:
    """Before the first sonar sample: the pose unknown (variance 1e4), the drift 0 with the
    variance drift_std^2 per component (m/s)."""
    for i in range(TRK_SIZE):
        trk[o + i] = 0.0
    for i in range(3):
        trk[o + TRK_P + i * 6] = 1e4
    v = drift_std * drift_std
    trk[o + TRK_P + 3 * 6] = v
    trk[o + TRK_P + 4 * 6] = v


def tracker_update(trk, o: int, x: float, y: float, psi: float, R_x: float, R_y: float,
                   R_psi: float) -> None:
    """Kalman update with one sonar sample (x, y, psi), channel after channel (R diagonal:
    the joint update), psi's innovation wrapped, then psi wrapped."""
    kalman_channel(trk, o, TRK_N, TRK_P, TRK_T, 0, x - trk[o], R_x)
    kalman_channel(trk, o, TRK_N, TRK_P, TRK_T, 1, y - trk[o + 1], R_y)
    kalman_channel(trk, o, TRK_N, TRK_P, TRK_T, 2, wrap_angle(psi - trk[o + 2]), R_psi)
    trk[o + 2] = wrap_angle(trk[o + 2])


def tracker_predict(trk, o: int, u: float, v: float, r: float, dt: float, q_xy: float,
                    q_psi: float, q_b: float) -> None:
    """Kalman prediction over one step with the leader velocity (u, v, r) held (the last
    broadcast) and the drift held: Euler of the kinematics (38) plus the drift,

        x += dt (u cos psi - v sin psi + b_x),  y += dt (u sin psi + v cos psi + b_y),
        psi += dt r,  b += 0 (a random walk),

    P = F P F^T + dt diag(q_xy, q_xy, q_psi, q_b, q_b), F = I + dt df/ds.

    The drift is what the leader's motion over ground has and the broadcast lacks: a
    current the leader does not cancel, or its heading crabbed into one while the
    broadcast says the reference's velocity (``communication_trigger.signal:
    reference``), a velocity in the reference's frame turned by the leader's heading.
    Without it a constant drift leaves the tracked pose a steady distance behind the
    sonar, the larger the smaller q_xy (1.5 m on formation_etc_sea with the reference
    signal); the drift state takes it out, the standard augmentation of a Kalman filter
    with a constant (slowly wandering) bias (B. Friedland, "Treatment of bias in
    recursive filtering", IEEE Trans. Automatic Control 14(4), 1969, pp. 359-367)."""
    x, y, psi, bx, by = trk[o], trk[o + 1], trk[o + 2], trk[o + 3], trk[o + 4]
    cp, sp = _cos(psi), _sin(psi)
    # F = I + E, E's only entries (0, 2) = f02, (0, 3) = dt, (1, 2) = f12, (1, 4) = dt:
    # F P F^T = P + E P + P E^T + E P E^T touches rows and columns 0 and 1 only, with
    # a_j = (E P)_0j = f02 P_2j + dt P_3j and b_j = (E P)_1j = f12 P_2j + dt P_4j
    f02 = -dt * (u * sp + v * cp)
    f12 = dt * (u * cp - v * sp)
    P = o + TRK_P
    a0 = f02 * trk[P + 10] + dt * trk[P + 15]
    a1 = f02 * trk[P + 11] + dt * trk[P + 16]
    a2 = f02 * trk[P + 12] + dt * trk[P + 17]
    a3 = f02 * trk[P + 13] + dt * trk[P + 18]
    a4 = f02 * trk[P + 14] + dt * trk[P + 19]
    b1 = f12 * trk[P + 11] + dt * trk[P + 21]
    b2 = f12 * trk[P + 12] + dt * trk[P + 22]
    b3 = f12 * trk[P + 13] + dt * trk[P + 23]
    b4 = f12 * trk[P + 14] + dt * trk[P + 24]
    # b0 = (E P)_10 = (P E^T)_01 (P symmetric)
    b0 = f12 * trk[P + 10] + dt * trk[P + 20]
    p00 = trk[P] + 2.0 * a0 + f02 * a2 + dt * a3 + q_xy * dt
    p01 = trk[P + 1] + a1 + b0 + f12 * a2 + dt * a4
    p11 = trk[P + 6] + 2.0 * b1 + f12 * b2 + dt * b4 + q_xy * dt
    trk[P], trk[P + 1], trk[P + 5], trk[P + 6] = p00, p01, p01, p11
    p02, p03, p04 = trk[P + 2] + a2, trk[P + 3] + a3, trk[P + 4] + a4
    p12, p13, p14 = trk[P + 7] + b2, trk[P + 8] + b3, trk[P + 9] + b4
    trk[P + 2], trk[P + 3], trk[P + 4] = p02, p03, p04
    trk[P + 10], trk[P + 15], trk[P + 20] = p02, p03, p04
    trk[P + 7], trk[P + 8], trk[P + 9] = p12, p13, p14
    trk[P + 11], trk[P + 16], trk[P + 21] = p12, p13, p14
    trk[P + 12] += q_psi * dt
    trk[P + 18] += q_b * dt
    trk[P + 24] += q_b * dt
    trk[o] = x + dt * (u * cp - v * sp + bx)
    trk[o + 1] = y + dt * (u * sp + v * cp + by)
    trk[o + 2] = wrap_angle(psi + dt * r)


def tracker_velocity(trk, o: int, u: float, v: float, r: float) -> tuple:
    """The leader's velocity over ground as the tracker sees it, in its body frame: the
    broadcast (u, v, r) plus the drift turned into the tracked heading's frame,
    (u, v) + R(psi)^T (b_x, b_y); r unchanged."""
    cp, sp = _cos(trk[o + 2]), _sin(trk[o + 2])
    bx, by = trk[o + 3], trk[o + 4]
    return u + cp * bx + sp * by, v - sp * bx + cp * by, r


# The tracker's history, for the broadcast's age: a broadcast carries the time its
# velocity was sampled (its time tag), and over an acoustic link it arrives seconds later.
# The tracker predicted the leader over those seconds with the velocity it held then; the
# new one is the leader's from its sample time on. So each step's tracker (before its
# update), the sonar sample it took and the step's dt are kept in a ring of H slots per
# follower, ``hist`` from offset ``h``, TRK_HS floats a slot: (time, x, y, psi, dt, then
# the tracker's state and covariance, TRK_T floats); and a delivery re-runs the filter
# from its sample time with the new velocity (:func:`tracker_replay`).
TRK_HS = 5 + TRK_T


def tracker_record(hist, h: int, H: int, n: int, trk, o: int, t: float, x: float, y: float,
                   psi: float, dt: float) -> None:
    """Keep step n (the n-th recorded, at time ``t`` in the caller's unit: the step, or
    ns) in slot n mod H: the sonar sample (x, y, psi) its update takes, the dt its
    prediction spans, and the tracker before the update."""
    b = h + (n % H) * TRK_HS
    hist[b] = t
    hist[b + 1] = x
    hist[b + 2] = y
    hist[b + 3] = psi
    hist[b + 4] = dt
    for i in range(TRK_T):
        hist[b + 5 + i] = trk[o + i]


def tracker_replay(trk, o: int, hist, h: int, H: int, n: int, t_s: float, u: float,
                   v: float, r: float, R_x: float, R_y: float, R_psi: float, q_xy: float,
                   q_psi: float, q_b: float) -> int:
    """Re-run the tracker from the first kept step at or after ``t_s`` (the sample time
    of a leader velocity (u, v, r) that has just arrived) to now, with that velocity
    instead of the one it held: each step's update with the sonar sample it took, then
    its prediction (:func:`tracker_update`, :func:`tracker_predict`), the corrected
    tracker written back into the slots for a later delivery. ``n`` steps are kept (the
    newest is step n - 1), and the H - 1 newest are replayed at most: the free-running
    driver redoes a step after the next sample has come (with its dt measured), and by
    then step n's slot, the oldest's, has been written (:meth:`.FollowerGuidance.step_at`);
    a sample older than those is replayed from the oldest. Returns the number of steps
    replayed (0: none kept at or after ``t_s``).

    This is the exact treatment of data that arrives late, the filter recalculated from
    the stored state at its time (T. D. Larsen, N. A. Andersen, O. Ravn, N. K. Poulsen,
    "Incorporation of time delayed measurements in a discrete-time Kalman filter",
    Proc. 37th IEEE CDC, 1998, pp. 3972-3977, the "recalculation" they start from); here
    what arrives late is the filter's input, the leader's velocity."""
    first = n - H + 1 if n >= H else 0
    j = n
    while j > first and hist[h + ((j - 1) % H) * TRK_HS] >= t_s:
        j -= 1
    if j == n:
        return 0
    b = h + (j % H) * TRK_HS
    for i in range(TRK_T):
        trk[o + i] = hist[b + 5 + i]
    for m in range(j, n):
        b = h + (m % H) * TRK_HS
        for i in range(TRK_T):
            hist[b + 5 + i] = trk[o + i]
        tracker_update(trk, o, hist[b + 1], hist[b + 2], hist[b + 3], R_x, R_y, R_psi)
        tracker_predict(trk, o, u, v, r, hist[b + 4], q_xy, q_psi, q_b)
    return n - j
