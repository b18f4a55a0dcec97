"""The follower guidance's equations (112)-(116), (122), written once as scalar kernels.

Plain Python on floats and tuples, like :mod:`auv_control.kernels` (read its docstring):
:class:`auv_formation.guidance.FollowerGuidance` (scalar engine, guidance node) calls these
functions as Python, :mod:`auv_sim.batch` compiles the same functions with numba. The
equations are documented in :mod:`auv_formation.guidance`.
"""
from __future__ import annotations

import math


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
    cl, sl = math.cos(pl), math.sin(pl)
    x_fd = xl + cl * Lx - sl * Ly
    y_fd = yl + sl * Lx + cl * Ly
    dx, dy = xf - xl, yf - yl
    e_x = cl * dx + sl * dy - Lx
    e_y = -sl * dx + cl * dy - Ly
    diff = e_x - e_y
    sgn = 1.0 if diff > 0.0 else (-1.0 if diff < 0.0 else 0.0)
    return x_fd, y_fd, pl - math.atan(e_y / (k_D1 + k_D2 * sgn)), e_x, e_y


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
        |L|^2, m^2.
    b, c : float
        Plant coefficients of (40).
    dt : float
        Step, s.

    Returns
    -------
    (u_fd, vdot_fd, udot_fd, v_fd_next) : tuple of 4 float
        u_fd = sqrt(S - v_fd^2) (radicand clipped at 0), S = u_l^2 + v_l^2 + r_l^2 |L|^2;
        vdot_fd = -c u_fd r_l - b v_fd; udot_fd = -v_fd vdot_fd / u_fd (0 when u_fd = 0);
        v_fd at step k + 1 by one RK4 step with S and r_l held.
    """
    S = u_l * u_l + v_l * v_l + r_l * r_l * L2
    q = S - v_fd * v_fd
    u_fd = math.sqrt(q) if q > 0.0 else 0.0
    vdot_fd = -c * u_fd * r_l - b * v_fd
    udot_fd = -v_fd * vdot_fd / u_fd if u_fd > 0.0 else 0.0
    h2 = 0.5 * dt
    k1 = vdot_fd
    v = v_fd + h2 * k1
    q = S - v * v
    k2 = -c * (math.sqrt(q) if q > 0.0 else 0.0) * r_l - b * v
    v = v_fd + h2 * k2
    q = S - v * v
    k3 = -c * (math.sqrt(q) if q > 0.0 else 0.0) * r_l - b * v
    v = v_fd + dt * k3
    q = S - v * v
    k4 = -c * (math.sqrt(q) if q > 0.0 else 0.0) * r_l - b * v
    return u_fd, vdot_fd, udot_fd, v_fd + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
