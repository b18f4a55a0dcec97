"""The summary's per-step equations of feasibility and chattering, written once.

Plain Python on floats like :mod:`auv_control.kernels` (read its docstring), with one more
rule: only arithmetic, comparisons, ``abs`` and ``|`` (no ``math``, no branches in the
per-step functions), so that the very same function takes numpy arrays too. Two callers:

- :class:`auv_sim.results.summary.StepStats` calls them on a record's columns (numpy,
  element by element: IEEE arithmetic, the same result as a scalar call);
- :mod:`auv_sim.batch` compiles them with numba (``register_jitable``) into the batched
  loop's record stage, one step at a time.

Both then give the same numbers to the last bit (``test/test_batch.py``): every
operation here is correctly rounded, and what the callers fold them into (counts,
maxima, a sum taken in step order) does not depend on how it is grouped.

Feasibility. A follower's slot (112) ``p_l + R(psi_l) L`` moves with
the leader as a rigid body: its velocity in the leader frame is
``v_l + r_l x L = (u_l - r_l L_y, v_l + r_l L_x)`` and it turns with the leader at
``r_l``. Under saturated inputs the plant (40) reaches at most the steady surge at the
force limit (``u_dot = v r / c - a u + tau1`` with v = r = 0: ``u = tau1_max / a``) and
the steady yaw rate at the moment limit (``r_dot = kappa u v - d r + tau2`` with u v = 0:
``r = tau2_max / d``).

Chattering: a sign change of an input between consecutive steps,
``(tau_{k-1} < 0) != (tau_k < 0)`` (0 counts as positive), and its variation
``|tau_k - tau_{k-1}|``.
"""
from __future__ import annotations

import math


def reachable(a: float, d: float, tau1_max: float, tau2_max: float) -> tuple:
    """The surge speed (m/s) and yaw rate (rad/s) the plant (40) reaches in steady state
    at its input limits: ``(tau1_max / a, tau2_max / d)``; ``inf`` where the damping
    is not positive (no steady state bounds it)."""
    u_max = tau1_max / a if a > 0.0 else math.inf
    r_max = tau2_max / d if d > 0.0 else math.inf
    return u_max, r_max


def slot_speed_sq(u_l, v_l, r_l, Lx, Ly):
    """Squared speed of the slot (112) of offset (Lx, Ly) m behind a leader moving at
    (u_l, v_l) m/s, turning at r_l rad/s: ``|v_l + r_l x L|^2``, m^2/s^2."""
    sx = u_l - r_l * Ly
    sy = v_l + r_l * Lx
    return sx * sx + sy * sy


def demand_over(speed_sq, r_l, u_max, r_max):
    """Whether the slot's demand exceeds what the vehicle reaches: its speed (given
    squared) over ``u_max`` or its turn rate ``|r_l|`` over ``r_max``."""
    return (speed_sq > u_max * u_max) | (abs(r_l) > r_max)


def sign_change(prev, value):
    """Whether an input changed sign from one step to the next (0 counts as positive)."""
    return (prev < 0.0) != (value < 0.0)


def variation(prev, value):
    """The input's variation from one step to the next, ``|value - prev|``."""
    return abs(value - prev)
