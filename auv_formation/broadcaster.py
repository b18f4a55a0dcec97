"""Leader broadcaster: the communication trigger (124)-(126) on the leader's velocity.

At step k the broadcaster sees the leader's measured (u, v, r) (odometry twist); when its
trigger fires (k = 0 always does) it returns the sampled tuple, which is what goes on
``/formation/leader_velocity``. The followers see it from step k + 1 on (design.md).
"""
from __future__ import annotations

from auv_control.trigger import communication_trigger_from_config


class LeaderBroadcaster:
    """Communication side of the leader.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
        Uses ``communication_trigger`` (continuous | joint | periodic) and ``dt``.
    """

    def __init__(self, scenario) -> None:
        self.trigger = communication_trigger_from_config(scenario.communication_trigger,
                                                         scenario.dt)
        self.dt = float(scenario.dt)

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
            (x, y, psi, u, v, r); only the body velocities are used.
        """
        s = leader_measured_state
        held, fired = self.trigger.update(k, (s[3], s[4], s[5]))
        return held if fired[0] else None
