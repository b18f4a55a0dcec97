"""The follower guidance's equations (112)-(116), (122) and integral LOS, written once as
scalar kernels.

Plain Python on floats and tuples, like :mod:`auv_control.kernels` (read its docstring):
:class:`auv_formation.guidance.FollowerGuidance` (scalar engine, guidance node) calls these
functions as Python, :mod:`auv_sim.batch` compiles the same functions with numba. The
equations are documented in :mod:`auv_formation.guidance`.
"""
from __future__ import annotations

import math

from auv_control.kernels import virtual_sway

# module-level names: a call skips the attribute lookup (~20 ns; ~5 % of a run)
_cos, _sin, _atan, _atan2 = math.cos, math.sin, math.atan, math.atan2
_sqrt = math.sqrt


def slot_errors(xl: float, yl: float, pl: float, xf: float, yf: float, Lx: float,
                Ly: float) -> tuple:
    """Slot (112) and LOS errors (113)/(114) of one follower.

    Parameters
    ----------
    xl, yl, pl : float
        Leader pose (m, m, rad) as the sonar sees it.
    xf, yf : float
        Follower position, m.
    Lx, Ly : float
        Offset in the leader frame, m.

    Returns
    -------
    (x_fd, y_fd, e_x, e_y) : tuple of 4 float
        Slot (world frame, m) and the follower's position error in the leader frame, m.
    """
    cl, sl = _cos(pl), _sin(pl)
    x_fd = xl + cl * Lx - sl * Ly
    y_fd = yl + sl * Lx + cl * Ly
    dx, dy = xf - xl, yf - yl
    e_x = cl * dx + sl * dy - Lx
    e_y = -sl * dx + cl * dy - Ly
    return x_fd, y_fd, e_x, e_y


def los_delta(e_x: float, e_y: float, k_D1: float, k_D2: float) -> float:
    """The look-ahead distance (116): Delta = k_D1 + k_D2 sgn(e_x - e_y) (sgn(0) = 0), m."""
    diff = e_x - e_y
    sgn = 1.0 if diff > 0.0 else (-1.0 if diff < 0.0 else 0.0)
    return k_D1 + k_D2 * sgn


def slot_and_los(xl: float, yl: float, pl: float, xf: float, yf: float, Lx: float,
                 Ly: float, k_D1: float, k_D2: float) -> tuple:
    """Slot (112) and LOS heading (113)-(116) of one follower.

    Parameters
    ----------
    xl, yl, pl : float
        Leader pose (m, m, rad) as the sonar sees it.
    xf, yf : float
        Follower position, m.
    Lx, Ly : float
        Offset in the leader frame, m.
    k_D1, k_D2 : float
        LOS gains of (116), k_D1 > k_D2 >= 0, m.

    Returns
    -------
    (x_fd, y_fd, psi_fd, e_x, e_y) : tuple of 5 float
        Slot (m), desired heading (rad), LOS errors (114) in the leader frame (m).
    """
    x_fd, y_fd, e_x, e_y = slot_errors(xl, yl, pl, xf, yf, Lx, Ly)
    return x_fd, y_fd, pl - _atan(e_y / los_delta(e_x, e_y, k_D1, k_D2)), e_x, e_y


def ilos_rate(e_y: float, y_int: float, sigma: float, delta: float) -> float:
    """The integral state's rate of integral LOS.

    Parameters
    ----------
    e_y : float
        Cross-track error (114), m.
    y_int : float
        Integral state, s.
    sigma : float
        Integral gain, m/s.
    delta : float
        Look-ahead distance (116), m.

    Returns
    -------
    float
        ``Delta e_y / ((e_y + sigma y_int)^2 + Delta^2)``, dimensionless (s/s).
    """
    z = e_y + sigma * y_int
    return delta * e_y / (z * z + delta * delta)


def ilos_heading(xl: float, yl: float, pl: float, xf: float, yf: float, Lx: float,
                 Ly: float, k_D1: float, k_D2: float, sigma: float, y_int: float,
                 dt: float) -> tuple:
    """Slot (112) and integral-LOS heading (``formation.guidance: ilos``) of one follower;
    the integral state advanced over the step.

    ``psi_fd = psi_l - atan((e_y + sigma y_int) / Delta)``, Delta of (116), and
    ``y_int' = Delta e_y / ((e_y + sigma y_int)^2 + Delta^2)``:
    :mod:`auv_formation.guidance` documents the law and its sources. y_int goes to step
    k + 1 by one RK4 step with e_y and Delta held (they are the step's measurements); with
    e_y = 0 it stays exactly where it is. sigma = 0 gives (115) to the last bit
    (``e_y + 0 * y_int`` is e_y). The step has a closed form, RK4's reference in the tests:
    z = e_y + sigma y_int solves ``z^3 / 3 + Delta^2 z = sigma Delta e_y t + C``, i.e.
    ``z = 2 Delta sinh(asinh(Q / (2 Delta^3)) / 3)`` with Q = z_k^3 + 3 Delta^2 z_k +
    3 sigma Delta e_y dt; RK4 is kept (as for v_fd) since it needs no division by sigma.

    Parameters
    ----------
    xl, yl, pl : float
        Leader pose (m, m, rad) as the sonar sees it.
    xf, yf : float
        Follower position, m.
    Lx, Ly : float
        Offset in the leader frame, m.
    k_D1, k_D2 : float
        LOS gains of (116), k_D1 > k_D2 >= 0, m.
    sigma : float
        Integral gain, m/s (>= 0).
    y_int : float
        Integral state at step k, s.
    dt : float
        Step, s.

    Returns
    -------
    (x_fd, y_fd, psi_fd, e_x, e_y, y_int_next) : tuple of 6 float
        Slot (m), desired heading (rad), errors (114) in the leader frame (m), and the
        integral state at step k + 1 (s).
    """
    x_fd, y_fd, e_x, e_y = slot_errors(xl, yl, pl, xf, yf, Lx, Ly)
    delta = los_delta(e_x, e_y, k_D1, k_D2)
    psi_fd = pl - _atan((e_y + sigma * y_int) / delta)
    k1 = ilos_rate(e_y, y_int, sigma, delta)
    k2 = ilos_rate(e_y, y_int + 0.5 * dt * k1, sigma, delta)
    k3 = ilos_rate(e_y, y_int + 0.5 * dt * k2, sigma, delta)
    k4 = ilos_rate(e_y, y_int + dt * k3, sigma, delta)
    return (x_fd, y_fd, psi_fd, e_x, e_y,
            y_int + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


def virtual_structure(u_l: float, v_l: float, r_l: float, v_fd: float, L2: float,
                      b: float, c: float, dt: float) -> tuple:
    """Desired speeds (122) from the broadcast leader velocity, and the step of v_fd.

    Parameters
    ----------
    u_l, v_l, r_l : float
        Leader velocity as last broadcast (m/s, m/s, rad/s), held over the step.
    v_fd : float
        Desired sway at step k, m/s.
    L2 : float
        ``|L|^2``, m^2.
    b, c : float
        Plant coefficients of (40).
    dt : float
        Step, s.

    Returns
    -------
    (u_fd, vdot_fd, udot_fd, v_fd_next) : tuple of 4 float
        u_fd = sqrt(S - v_fd^2) (radicand clipped at 0), ``S = u_l^2 + v_l^2 + r_l^2 |L|^2``;
        vdot_fd = -c u_fd r_l - b v_fd; udot_fd = -v_fd vdot_fd / u_fd (0 when u_fd = 0);
        v_fd at step k + 1 by one RK4 step with S and r_l held
        (:func:`auv_control.kernels.virtual_sway`, the sway of a virtual AUV (48) at the
        speed sqrt(S)).
    """
    return virtual_sway(u_l * u_l + v_l * v_l + r_l * r_l * L2, r_l, v_fd, b, c, dt)


#: Below this slot speed over ground (m/s) its course is undefined: no cross-track term.
SLOT_MIN_SPEED = 0.01


def slot_reference(xl: float, yl: float, pl: float, xf: float, yf: float, u_l: float,
                   v_l: float, r_l: float, v_fd: float, Lx: float, Ly: float, b: float,
                   c: float, dt: float, delta: float) -> tuple:
    """The slot as a full reference (``formation.guidance: slot``): a virtual AUV (48)
    that moves with the slot of a rigid formation.

    The slot's velocity in the leader frame is (u_s, v_s) = (u_l - r_l L_y, v_l + r_l L_x)
    (rigid body: v_l + r_l x L; (122) approximates its square, thesis note 4), its turn rate
    r_l. An AUV at the slot moves at that speed with the sway its own dynamics give:
    u_fd, v_fd and udot_fd, vdot_fd are (122)'s (:func:`virtual_structure` of the slot's
    own velocity, ``|L| = 0``: S = u_s^2 + v_s^2), r_fd = r_l, and its heading is the slot's
    course less the drift angle, and the lookahead-based steering law of path following
    turns it towards the line through the slot along its course:

        chi_s = psi_l + atan2(v_s, u_s),   psi_fd = chi_s - atan2(v_fd, u_fd) - atan(e / Delta),
        e = -(x_f - x_fd) sin chi_s + (y_f - y_fd) cos chi_s

    (e the follower's cross-track error off that line, m; Delta > 0 the look-ahead
    distance, m). Without the last term a follower put off the slot's line by a transient,
    a held broadcast that is not the leader's motion or a current has nothing to bring it
    back: the chapter-4 law corrects a lateral error only through its excitation, which
    decays while u_d != 0 (thesis note 5), and on formation_etc with the measured signal
    the followers stay 2 m aside. The steering law is Fossen's,
    ``chi_d = chi_p + atan(-e / Delta)`` (T. I. Fossen, *Handbook of Marine Craft
    Hydrodynamics and Motion Control*, Wiley 2011, sec. 10.3.2, "lookahead-based
    steering"; M. Breivik and T. I. Fossen, "Path following of straight lines and circles
    for marine surface vessels", Proc. 6th IFAC CAMS, 2004), the path here being the
    slot's line, which moves and turns with the leader. Below :data:`SLOT_MIN_SPEED` the
    course is undefined and the term is left out.
    When the leader stops and says so (u_l = v_l = r_l = 0), S = 0, v_fd decays to 0 and
    the reference is the slot's fixed pose with the leader's heading: the chapter-4
    controller's point stabilization, which LOS and the virtual structure (113)-(122)
    cannot give (thesis 6.2, item 2).

    Parameters
    ----------
    xl, yl, pl : float
        Leader pose (m, m, rad) as the sonar sees it.
    xf, yf : float
        Follower position, m (for its error (114) in the leader frame only).
    u_l, v_l, r_l : float
        Leader velocity as last broadcast (m/s, m/s, rad/s), held over the step.
    v_fd : float
        The reference's sway at step k, m/s.
    Lx, Ly : float
        Offset in the leader frame, m.
    b, c : float
        Plant coefficients of (40).
    dt : float
        Step, s.
    delta : float
        Look-ahead distance of the cross-track term, m (> 0; the scenario's
        ``formation.los.k_D1``).

    Returns
    -------
    tuple of 12 float
        (x_fd, y_fd, psi_fd, u_fd, v_fd, r_fd, udot_fd, vdot_fd, rdot_fd, e_x, e_y,
        v_fd at step k + 1).
    """
    x_fd, y_fd, _, e_x, e_y = slot_and_los(xl, yl, pl, xf, yf, Lx, Ly, 1.0, 0.0)
    u_s = u_l - r_l * Ly
    v_s = v_l + r_l * Lx
    # (122) with S = u_s^2 + v_s^2 exactly: the point followed is the slot itself (L2 = 0)
    u_fd, vdot_fd, udot_fd, v_next = virtual_structure(u_s, v_s, r_l, v_fd, 0.0, b, c, dt)
    chi = pl + _atan2(v_s, u_s)
    psi_fd = chi - _atan2(v_fd, u_fd)
    if u_s * u_s + v_s * v_s >= SLOT_MIN_SPEED * SLOT_MIN_SPEED:
        e = -_sin(chi) * (xf - x_fd) + _cos(chi) * (yf - y_fd)
        psi_fd -= _atan(e / delta)
    return (x_fd, y_fd, psi_fd, u_fd, v_fd, r_l, udot_fd, vdot_fd, 0.0, e_x, e_y, v_next)
