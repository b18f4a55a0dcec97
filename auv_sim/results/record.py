"""Run record: the time series of one run, from the engine or read back from a bag.

Summaries and plots take only a :class:`RunRecord`, so every front end (``auv-etc sim``,
``auv-etc run``, ``auv-etc report``) reports the same numbers. All arrays are float64 and
indexed by control step ``k = 0..N`` (``N + 1`` rows) unless said otherwise; a record
decimated with ``record_every = n > 1`` keeps the rows of steps ``0, n, 2n, ...`` and of the
final step ``N`` (:func:`recorded_steps`), while event step arrays stay complete and the
statistics over every step travel in ``RunRecord.step_stats``.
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
    t : ndarray
        Step times t_k in s. Shape (N+1,).
    state : ndarray
        Plant state (x, y, psi, u, v, r) at t_k; psi unwrapped as the plant holds it.
        Shape (N+1, 6).
    reference : ndarray
        Desired pose (x_d, y_d, psi_d) the controller tracks at t_k (m, m, rad). Shape (N+1, 3).
    error : ndarray
        Body-frame errors (x_e, y_e, psi_e) of (49), psi_e wrapped to (-pi, pi]. Shape (N+1, 3).
    tau_continuous : ndarray
        Controller output (tau1, tau2) before the trigger and before saturation. Shape (N+1, 2).
    tau_held : ndarray
        Held command tau_hat after the trigger at step k (before saturation); the plant
        applies ``sat(tau_held[k])`` over [t_k, t_{k+1}). Shape (N+1, 2).
    events : dict[str, ndarray]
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
    slot : ndarray
        Desired follower position (112) at t_k (m): leader position plus the rotated offset.
        With noisy sensors (``sensor_noise:``) the true slot, from the leader's true pose
        (:func:`slot_from_pose`), so that the formation error is the vehicles' own; the
        guidance's slot, from its noisy sonar, is then the follower's ``reference[:, :2]``.
        Shape (N+1, 2).
    leader_velocity_used : ndarray
        (u_l_hat, v_l_hat, r_l_hat) the guidance used at step k. Shape (N+1, 3).
    received_steps : ndarray of int
        Step index at which each broadcast was sampled, as received by this follower.
        Shape (M,).
    delivery_steps : ndarray of int or None
        Step at which each of those arrived (acoustic channel); None for the ideal link,
        where it is the sample step + 1. Shape (M,).
    """

    slot: np.ndarray
    leader_velocity_used: np.ndarray
    received_steps: np.ndarray
    delivery_steps: np.ndarray | None = None


@dataclass
class FormationRecord:
    """Leader-velocity link of a formation run.

    Attributes
    ----------
    broadcast_steps : ndarray of int
        Steps at which the leader broadcaster published its velocity (k = 0 included).
        Shape (M,).
    broadcast_values : ndarray
        (u_l, v_l, r_l) sent at each broadcast. Shape (M, 3).
    broadcast_bytes : int or None
        Serialized size on the link in bytes, where known (bags).
    communication_trigger : bool
        Whether the communication trigger was on (else every step is a broadcast).
    followers : dict[str, FollowerLink]
    channel : dict or None
        Counters of a non-ideal channel at the end of the run
        (:func:`auv_sim.sea.channel.link.channel_record`: offered, sent, superseded, queued, and per
        follower delivered, lost, lost_range, in_flight; payload_bytes, air_time_bytes,
        busy_time in s; the modem's figures); None for the ideal link.
    """

    broadcast_steps: np.ndarray
    broadcast_values: np.ndarray
    communication_trigger: bool
    followers: dict[str, FollowerLink]
    broadcast_bytes: int | None = None
    channel: dict | None = None


@dataclass
class RunRecord:
    """A whole run: scenario name, step, vehicles, and the formation link if any."""

    scenario: str
    dt: float
    duration: float
    vehicles: dict[str, VehicleRecord]
    formation: FormationRecord | None = None
    meta: dict = field(default_factory=dict)
    #: Rows kept: every ``record_every``-th step and the final one (:func:`recorded_steps`).
    record_every: int = 1
    #: Statistics over every step of a decimated run (:class:`auv_sim.results.summary.StepStats`);
    #: ``None``: the summary computes them from the rows (which are then every step).
    step_stats: object = None
    #: Ocean current (``current:``) at each row's step: its world-frame velocity
    #: ``(c_x, c_y) = V_c (cos beta_c, sin beta_c)`` (m/s), shape (rows, 2), held over
    #: [t_k, t_{k+1}) (the engine's, or ``/sim/current`` of a bag); None: no current.
    current: np.ndarray | None = None

    @property
    def steps(self) -> int:
        """Number of integration steps N."""
        return int(round(self.duration / self.dt))

    @property
    def row_steps(self) -> np.ndarray:
        """Step index k of every row of the time series, shape (rows,), int64."""
        return recorded_steps(self.steps, self.record_every)


def slot_behind_true_leader(scenario) -> bool:
    """Whether a follower's slot in the record is the one behind the leader's true pose
    (:func:`slot_from_pose`) rather than the guidance's own: with noisy sensors the
    guidance's is behind the leader as the sonar sees it. A formation that stops at a goal
    (:attr:`~auv_sim.scenario.schema.Scenario.formation_goal`) has its slots at the goal,
    exact whatever the sensors say: the guidance's."""
    return bool(scenario.sensor_noise.enabled) and scenario.formation_goal is None


def slot_from_pose(pose, offset) -> np.ndarray:
    """The slot (112) of a follower behind leader poses: ``(x, y) + R(psi) (L_x, L_y)``.

    Parameters
    ----------
    pose : array_like, shape (n, >= 3)
        Leader rows (x m, y m, psi rad, ...).
    offset : (L_x, L_y)
        The follower's offset in the leader frame, m.

    Returns
    -------
    ndarray, shape (n, 2)
    """
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    lx, ly = offset
    return np.column_stack([pose[:, 0] + c * lx - s * ly, pose[:, 1] + s * lx + c * ly])


def recorded_steps(n_steps: int, record_every: int) -> np.ndarray:
    """Steps whose rows a run keeps: ``0, n, 2n, ...`` and the final step ``N``.

    Parameters
    ----------
    n_steps : int
        N (the rows are steps 0..N).
    record_every : int
        n >= 1.

    Returns
    -------
    ndarray of int64, shape (N // n + 1,) or one more when n does not divide N
    """
    kept = np.arange(0, n_steps + 1, record_every, dtype=np.int64)
    if kept[-1] != n_steps:
        kept = np.append(kept, np.int64(n_steps))
    return kept


#: Float64 columns per recorded row that :func:`auv_sim.engine.run.run_scenario` holds at its
#: peak, from the layout above: per vehicle the engine's state (6), reference pose (3) and
#: controller output (9) arrays, plus the record's copies of error (3), tau_continuous (2)
#: and tau_held (2); the time axis (1, shared); in formations the leader velocity used (3)
#: and per follower the slot copy (2) and its own leader_velocity_used copy (3).
_PER_VEHICLE, _SHARED, _FORMATION, _PER_FOLLOWER = 6 + 3 + 9 + 3 + 2 + 2, 1, 3, 2 + 3
#: Bytes the engine holds whatever the length: the block buffers and scratch arrays
#: (a few hundred kB, measured with tracemalloc).
_FIXED_BYTES = 1 << 20


#: Bytes per event a trigger holds while the run goes (list slot with over-allocation,
#: the step's int object shared by the channels, the int64 array at the end) and per
#: broadcast (its 3-tuple of floats and the step in the received list on top).
_EVENT_BYTES, _BROADCAST_BYTES = 9 + 8, 64 + 3 * 24 + 3 * 8 + 9 + 8


def estimate_record_bytes(*, n_steps: int, n_vehicles: int, n_followers: int = 0,
                          record_every: int = 1, actuator_events_per_step: float = 0.0,
                          broadcasts_per_step: float = 0.0) -> int:
    """Peak memory (bytes) the engine's record of a run takes, from the layout above.

    Parameters
    ----------
    n_steps : int
        N.
    n_vehicles : int
        Leader (or single AUV) and followers.
    n_followers : int
        Followers (0: no formation link).
    record_every : int
        Decimation n >= 1.
    actuator_events_per_step : float
        Events per step and channel of the actuator trigger that the run keeps (1 for a
        continuous trigger, 1/period steps for a periodic one; 0 for ETC, sparse by design).
    broadcasts_per_step : float
        The same for the leader's broadcasts (3 channels).

    Returns
    -------
    int
        ``8 * rows * columns + events + fixed``, with rows from :func:`recorded_steps`.
    """
    rows = n_steps // record_every + 1 + (n_steps % record_every != 0)
    columns = _SHARED + n_vehicles * _PER_VEHICLE
    if n_followers:
        # summarize() takes the follower-to-slot distances over the rows (hypot of 2 columns
        # and the boolean mask): about 3 more columns a follower while it runs
        columns += _FORMATION + n_followers * (_PER_FOLLOWER + 3)
    events = n_steps * (actuator_events_per_step * n_vehicles * (2 * _EVENT_BYTES + 32)
                        + broadcasts_per_step * (3 * _EVENT_BYTES + 32 + _BROADCAST_BYTES))
    return int(8 * rows * columns + events + _FIXED_BYTES)
