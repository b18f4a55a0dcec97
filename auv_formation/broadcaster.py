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
from auv_control.kernels import dynamic_constants, dynamic_eta
from auv_control.trigger import communication_trigger_from_config, take_thresholds
from auv_sim.validation import AuvEtcError


class LeaderBroadcaster:
    """Communication side of the leader.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
        Uses ``communication_trigger`` (continuous | joint | dynamic | periodic) and ``dt``.
    """

    def __init__(self, scenario, *, sampled: bool = False) -> None:
        # sampled (free-running): the trigger's steps are nanoseconds, as the actuator
        # trigger's in auv_control.controller.VehicleController
        self.sampled = bool(sampled)
        self.trigger = communication_trigger_from_config(scenario.communication_trigger,
                                                         1e-9 if sampled else scenario.dt)
        self.dt = float(scenario.dt)
        self.signal = scenario.communication_trigger.signal
        # the leader's reference: a ScheduledReference of its own, built from the same
        # scenario as the leader's controller's, so it gives the same values
        self._schedule = (ScheduledReference.from_scenario(scenario)
                          if self.signal == 'reference' else None)
        self._reference = None if self._schedule is None else self._schedule.at_raw
        self._dt_ns = round(self.dt * 1e9)
        self._pending = None
        if sampled:
            self.retime(self.dt)

    def retime(self, dt: float) -> None:
        """Use ``dt`` (s) for the step ahead."""
        self.dt = dt
        trig = self.trigger
        if hasattr(trig, 'eta'):
            trig.a, trig.b = dynamic_constants(trig.decay, dt)

    def retune(self, scenario) -> None:
        """Take the communication trigger's thresholds of ``scenario`` from the next step
        on (a ``ros2 param set`` while running), keeping its held value, events and eta."""
        trig = self.trigger
        take_thresholds(trig, communication_trigger_from_config(
            scenario.communication_trigger, trig.dt))
        self.retime(self.dt)

    def advance_to(self, t_ns: int) -> None:
        """Before the sample at ``t_ns``: the dynamic trigger's eta stepped again from the
        saved one when the dt measured now is not the one it was stepped with."""
        pending = self._pending
        if pending is None:
            return
        t_prev, eta, values = pending
        if t_ns <= t_prev:
            raise AuvEtcError(f'broadcaster: sample times must increase: {t_ns} ns '
                              f'after {t_prev} ns')
        self._pending = None
        dt = (t_ns - t_prev) / 1e9
        if dt != self.dt:
            self.retime(dt)
            trig = self.trigger
            if eta is not None:
                trig.eta = tuple(dynamic_eta(eta[i], values[i], trig.held[i], trig.C[i],
                                             trig.D[i], trig.a, trig.b)
                                 for i in range(len(values)))

    def step_at(self, t_ns: int, leader_measured_state):
        """:meth:`step` for the sample at ``t_ns`` ns since time zero (free-running): the
        dynamic trigger's eta is stepped with the measured dt (the last one, then again
        from the saved eta when the next sample's dt differs: :meth:`advance_to`)."""
        if not self.sampled:
            raise AuvEtcError('step_at needs LeaderBroadcaster(..., sampled=True)')
        self.advance_to(t_ns)
        trig = self.trigger
        s = (leader_measured_state if self._schedule is None
             else self._schedule.at_time_ns(t_ns, self._dt_ns))
        values = (s[3], s[4], s[5])
        self._pending = (t_ns, getattr(trig, 'eta', None), values)
        held, fired = trig.update(t_ns, values)
        return held if fired[0] else None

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
