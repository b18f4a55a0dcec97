"""Desired trajectory (48): a virtual AUV driven by (u_d, r_d), sway by its own dynamics.

    xdot_d = u_d cos psi_d - v_d sin psi_d
    ydot_d = u_d sin psi_d + v_d cos psi_d
    psidot_d = r_d
    vdot_d = -c u_d r_d - b v_d

Discrete-time semantics: the reference at control step k (t_k = k dt) is the virtual AUV's
state after k classical RK4 steps of (48) from ``start`` (v_d(0) = 0), with (u_d, r_d)
held over [t_k, t_{k+1}) at the value of the segment active at t_k. Segment boundaries are
snapped to the step grid: segment j (``t_end_j``) is active for
``round(t_end_{j-1}/dt) <= k < round(t_end_j/dt)``; after the last segment its (u_d, r_d)
are kept. u_d, r_d are piecewise constant, so udot_d = rdot_d = 0 (the jump at a segment
boundary is not differentiated); vdot_d is (48) evaluated at step k.

A goal (point stabilization) is a fixed pose with every velocity zero.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from auv_sim.validation import AuvEtcError


class ReferenceConfigError(AuvEtcError):
    """Invalid reference configuration."""


class Reference(NamedTuple):
    """Desired pose, body velocities and accelerations at one step.

    x_d, y_d (m), psi_d (rad), u_d (m/s), v_d (m/s), r_d (rad/s), udot_d (m/s^2),
    vdot_d (m/s^2), rdot_d (rad/s^2).
    """

    x_d: float
    y_d: float
    psi_d: float
    u_d: float = 0.0
    v_d: float = 0.0
    r_d: float = 0.0
    udot_d: float = 0.0
    vdot_d: float = 0.0
    rdot_d: float = 0.0


def _rk4_reference(x, y, p, v, u_d, r_d, dt, b, c):
    """One RK4 step of (48) with (u_d, r_d) held; returns (x, y, psi, v)."""
    cos, sin = math.cos, math.sin
    h2 = 0.5 * dt
    k1x = u_d * cos(p) - v * sin(p)
    k1y = u_d * sin(p) + v * cos(p)
    k1p = r_d
    k1v = -c * u_d * r_d - b * v
    p2, v2 = p + h2 * k1p, v + h2 * k1v
    k2x = u_d * cos(p2) - v2 * sin(p2)
    k2y = u_d * sin(p2) + v2 * cos(p2)
    k2v = -c * u_d * r_d - b * v2
    v3 = v + h2 * k2v            # psi's slope is r_d at every stage, so p3 = p2
    k3x = u_d * cos(p2) - v3 * sin(p2)
    k3y = u_d * sin(p2) + v3 * cos(p2)
    k3v = -c * u_d * r_d - b * v3
    p4, v4 = p + dt * r_d, v + dt * k3v
    k4x = u_d * cos(p4) - v4 * sin(p4)
    k4y = u_d * sin(p4) + v4 * cos(p4)
    k4v = -c * u_d * r_d - b * v4
    s = dt / 6.0
    return (x + s * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            y + s * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
            p + dt * r_d,
            v + s * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))


class ScheduledReference:
    """The leader's (or single AUV's) reference, advanced deterministically per step.

    Parameters
    ----------
    config : auv_sim.scenario.ReferenceConfig
        ``kind`` 'trajectory' (start pose + (t_end, u_d, r_d) segments) or 'goal'.
    dt : float
        Control step, s.
    b, c : float
        Sway coefficients of (40) for the virtual AUV's v_d.

    Notes
    -----
    :meth:`at` is cheap when called with k, k+1, k+2, ... (the engine and the controller
    node do); asking for an earlier step replays from t = 0, so results never depend on
    the call history.
    """

    def __init__(self, config, dt: float, b: float, c: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ReferenceConfigError(f'dt must be finite and > 0, got {dt!r}')
        self.kind = config.kind
        self.dt = float(dt)
        self.b, self.c = float(b), float(c)
        if self.kind == 'goal':
            if config.goal is None:
                raise ReferenceConfigError('reference.goal is required when kind is goal')
            gx, gy, gp = (float(s) for s in config.goal)
            self._goal = Reference(gx, gy, gp)
        elif self.kind == 'trajectory':
            self._start = tuple(float(s) for s in config.start)
            bounds = []
            for seg in config.segments:
                t_end, u_d, r_d = (float(s) for s in seg)
                bounds.append((int(round(t_end / self.dt)), u_d, r_d))
            self._segments = tuple(bounds)
            self._reset()
        else:
            raise ReferenceConfigError(f'reference.kind must be trajectory or goal, '
                                  f'got {self.kind!r}')

    @classmethod
    def from_scenario(cls, scenario) -> 'ScheduledReference':
        return cls(scenario.reference, scenario.dt, scenario.model.b, scenario.model.c)

    def _reset(self) -> None:
        x, y, p = self._start
        self._k = 0
        self._state = (x, y, p, 0.0)
        self._seg = 0
        self._last_k, self._last_speeds = -1, (0.0, 0.0)

    def speeds(self, k: int) -> tuple[float, float]:
        """(u_d, r_d) held over [t_k, t_{k+1}) (m/s, rad/s): the first segment whose end is
        after step k, else the last. A cursor makes increasing k cheap."""
        segs = self._segments
        if not segs:
            return 0.0, 0.0
        i = self._seg
        if i and k < segs[i - 1][0]:
            i = 0
        n = len(segs)
        while i < n - 1 and k >= segs[i][0]:
            i += 1
        self._seg = i
        return segs[i][1], segs[i][2]

    def at(self, k: int) -> Reference:
        """Reference at control step k (k >= 0)."""
        if self.kind == 'goal':
            return self._goal
        return Reference(*self.at_raw(k))

    def at_time_ns(self, t_ns: int, dt_ns: int) -> tuple:
        """The reference at time ``t_ns`` ns as a plain 9-tuple (the free-running
        controller's: its samples need not fall on the step grid).

        On the grid (``t_ns = k dt_ns``) it is :meth:`at_raw` of step k, bit for bit;
        between t_k and t_{k+1} it is one RK4 step of (48) of length ``t - t_k`` from step
        k's state with step k's speeds, the same ``_rk4_reference`` the grid is
        stepped with (segments change on the grid, so the speeds are held over it).

        Parameters
        ----------
        t_ns : int
            Time since the run's time zero, ns (>= 0).
        dt_ns : int
            The control step in ns (``round(dt * 1e9)``).
        """
        if self.kind == 'goal':
            return self._goal
        k, rest = divmod(t_ns, dt_ns)
        ref = self.at_raw(k)
        if not rest:
            return ref
        x_d, y_d, psi_d, u_d, v_d, r_d = ref[:6]
        b, c = self.b, self.c
        x, y, p, v = _rk4_reference(x_d, y_d, psi_d, v_d, u_d, r_d, rest / 1e9, b, c)
        return (x, y, p, u_d, v, r_d, 0.0, -c * u_d * r_d - b * v, 0.0)

    def at_raw(self, k: int) -> tuple:
        """:meth:`at` as a plain 9-tuple in :class:`Reference`'s field order (the engine's
        fast path; same values)."""
        if self.kind == 'goal':
            return self._goal
        if k < 0:
            raise ReferenceConfigError(f'step must be >= 0, got {k}')
        if k < self._k:
            self._reset()
        b, c, dt = self.b, self.c, self.dt
        kk = self._k
        while kk < k:
            # the speeds of step kk were looked up when at(kk) was asked (the usual case)
            u_d, r_d = (self._last_speeds if kk == self._last_k else self.speeds(kk))
            x, y, p, v = self._state
            self._state = _rk4_reference(x, y, p, v, u_d, r_d, dt, b, c)
            kk += 1
            self._k = kk
        u_d, r_d = self.speeds(k)
        self._last_k, self._last_speeds = k, (u_d, r_d)
        x, y, p, v = self._state
        return (x, y, p, u_d, v, r_d, 0.0, -c * u_d * r_d - b * v, 0.0)
