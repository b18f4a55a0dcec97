"""Leader broadcaster: the communication trigger (124)-(126) on the leader's velocity.

At step k the broadcaster sees the leader's measured (u, v, r) (odometry twist); when its
trigger fires (k = 0 always does) it returns the sampled tuple, which is what goes on
``/formation/leader_velocity``. The followers see it from step k + 1 on (doc/explanation/design.md).

``communication_trigger.signal: reference`` samples the velocity of the
leader's reference (48) instead, (u_d, v_d, r_d) of step k: what the leader means to do,
not what its controller is doing about its errors. The followers measure the leader's pose
by sonar anyway; from the link they need the formation's motion, and a reference is piecewise
smooth: the trigger fires when the plan changes (a goal: once, at k = 0), not at every
swing of a stabilizing leader's persistent excitation, whose yaw rate still swings by
0.15 rad/s after 300 s (no deadband can tell that from a 0.02 rad/s turn). What it gives
up: a leader that cannot follow its reference (a current, a mismatched model, saturation)
moves otherwise than it says; its pose still comes through the sonar.
"""
from __future__ import annotations

from auv_control.reference import ScheduledReference
from auv_control.trigger import communication_trigger_from_config


class LeaderBroadcaster:
    """Communication side of the leader.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
        Uses ``communication_trigger`` (continuous | joint | dynamic | periodic) and ``dt``.
    """

    def __init__(self, scenario) -> None:
        self.trigger = communication_trigger_from_config(scenario.communication_trigger,
                                                         scenario.dt)
        self.dt = float(scenario.dt)
        self.signal = scenario.communication_trigger.signal
        # the leader's reference: a ScheduledReference of its own, built from the same
        # scenario as the leader's controller's, so it gives the same values
        self._reference = (ScheduledReference.from_scenario(scenario).at_raw
                           if self.signal == 'reference' else None)

    @property
    def broadcasts(self) -> int:
        """Broadcasts so far (k = 0 included)."""
        return self.trigger.counts[0]

    @property
    def broadcast_steps(self) -> list[int]:
        return self.trigger.events[0]

    @property
    def held(self) -> tuple[float, float, float]:
        """Last broadcast value (u_hat, v_hat, r_hat)."""
        return self.trigger.held

    def step(self, k: int, leader_measured_state) -> tuple[float, float, float] | None:
        """Step k: returns (u, v, r) to broadcast, or None.

        Parameters
        ----------
        k : int
            Control step, strictly increasing.
        leader_measured_state : sequence of 6 float
            (x, y, psi, u, v, r); only the body velocities are used (``signal:
            measured``; ``reference`` samples the reference's (u_d, v_d, r_d) of step k).
        """
        s = leader_measured_state if self._reference is None else self._reference(k)
        held, fired = self.trigger.update(k, (s[3], s[4], s[5]))
        return held if fired[0] else None
