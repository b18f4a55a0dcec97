"""Run record: the time series of one run, from the engine or read back from a bag.

Summaries and plots take only a :class:`RunRecord`, so every front end (``auv-etc sim``,
``auv-etc run``, ``auv-etc report``) reports the same numbers. All arrays are float64 and
indexed by control step ``k = 0..N`` (``N + 1`` rows) unless said otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Actuator channels, in the order of the columns of ``tau_*`` arrays.
CHANNELS = ('tau_u', 'tau_r')


@dataclass
class VehicleRecord:
    """One vehicle's time series.

    Attributes
    ----------
    name : str
        ``auv``, ``leader``, ``follower_1``, ...
    t : ndarray, shape (N+1,)
        Step times t_k in s.
    state : ndarray, shape (N+1, 6)
        Plant state (x, y, psi, u, v, r) at t_k; psi unwrapped as the plant holds it.
    reference : ndarray, shape (N+1, 3)
        Desired pose (x_d, y_d, psi_d) the controller tracks at t_k (m, m, rad).
    error : ndarray, shape (N+1, 3)
        Body-frame errors (x_e, y_e, psi_e) of (49), psi_e wrapped to (-pi, pi].
    tau_continuous : ndarray, shape (N+1, 2)
        Controller output (tau1, tau2) before the trigger and before saturation.
    tau_held : ndarray, shape (N+1, 2)
        Held command tau_hat after the trigger at step k (before saturation); the plant
        applies ``sat(tau_held[k])`` over [t_k, t_{k+1}).
    events : dict of str to ndarray
        Per channel (``tau_u``, ``tau_r``): the step indices k at which the actuator
        command was re-sampled (published), k = 0 included.
    actuator_trigger : bool
        Whether an actuator trigger rule was on (else every step is an event).
    """

    name: str
    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    tau_continuous: np.ndarray
    tau_held: np.ndarray
    events: dict[str, np.ndarray]
    actuator_trigger: bool = False


@dataclass
class FollowerLink:
    """What one follower's guidance saw and computed.

    Attributes
    ----------
    slot : ndarray, shape (N+1, 2)
        Desired follower position (112) at t_k (m): leader position plus the rotated offset.
    leader_velocity_used : ndarray, shape (N+1, 3)
        (u_l_hat, v_l_hat, r_l_hat) the guidance used at step k.
    received_steps : ndarray of int, shape (M,)
        Step index at which each broadcast was sampled, as received by this follower.
    """

    slot: np.ndarray
    leader_velocity_used: np.ndarray
    received_steps: np.ndarray


@dataclass
class FormationRecord:
    """Leader-velocity link of a formation run.

    Attributes
    ----------
    broadcast_steps : ndarray of int, shape (M,)
        Steps at which the leader broadcaster published its velocity (k = 0 included).
    broadcast_values : ndarray, shape (M, 3)
        (u_l, v_l, r_l) sent at each broadcast.
    broadcast_bytes : int or None
        Serialized size on the link in bytes, where known (bags).
    communication_trigger : bool
        Whether the communication trigger was on (else every step is a broadcast).
    followers : dict of str to FollowerLink
    """

    broadcast_steps: np.ndarray
    broadcast_values: np.ndarray
    communication_trigger: bool
    followers: dict[str, FollowerLink]
    broadcast_bytes: int | None = None


@dataclass
class RunRecord:
    """A whole run: scenario name, step, vehicles, and the formation link if any."""

    scenario: str
    dt: float
    duration: float
    vehicles: dict[str, VehicleRecord]
    formation: FormationRecord | None = None
    meta: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of integration steps N."""
        return int(round(self.duration / self.dt))
