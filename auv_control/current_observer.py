"""Current compensation: a current observer and tracking in the water frame.

The thesis's laws know no current: in a 0.2 m/s cross current formation_etc's leader ends
9.8 m from its reference (README "At sea"), because on the circle h of (58) has decayed and
nothing in (57)-(62), (72) acts on a steady cross-track error. ``current_compensation:
{kind: observer}`` gives the chosen vehicles' controllers two things, both from the
vehicle's own measurements and the controller's nominal model:

1. **A current observer**: a Kalman filter (Kalman, "A new approach to linear filtering
   and prediction problems", J. Basic Eng. 82, 1960) on the surge and sway over ground and
   the world-frame current, the current as a random-walk state, as marine navigation filters
   carry it (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, Wiley 2011:
   the current model of sec. 8.3, the Kalman filter with slowly varying bias states of
   ch. 11). State s = (u, v, c_x, c_y); with the measured psi and r and the surge input the
   plant applies (the held command, saturated) held over a step, the model (40) in a
   current is linear in s (:func:`auv_control.estimator_kernels.observer_predict` writes A);
   measurement: the odometry's (u, v) (over ground, as a DVL in bottom lock gives it).
   Per step k: update with (u_k, v_k) (:func:`~auv_control.estimator_kernels.observer_update`),
   compensate with the updated (c_x, c_y), then predict to k + 1 with the held tau1.
   The current's random walk is the integral action: a constant current is estimated
   without bias, and the filter's gain is the anti-windup, since it sees the input the
   plant actually applies, saturated.
2. **Tracking in the water frame** (Galilean invariance: in coordinates moving with the
   water the plant is the current-free (40)): the law (57)-(62), (72) gets the measured
   state with the velocity through the water, nu_r = nu - R(psi)^T c, and the reference as
   the water sees it (:func:`auv_control.estimator_kernels.water_reference`: same positions, moving
   through the water at R(psi_d) nu_d - c, heading along that course less its drift
   angle). With the true constant current the closed loop is the thesis's current-free
   one, tracking a reference an underactuated AUV can follow: it crabs into the current.

The thesis's laws stay the default (``kind: none``): with it no number changes. What the
compensation costs and where it loses (it also moves the current-free numbers a little:
the water reference is not the thesis's reference bit for bit) is measured in the README
"At sea" table. A goal reference (point stabilization) in a current becomes station
keeping heading into the current: an underactuated AUV cannot hold another heading there.
"""
from __future__ import annotations

from auv_control.estimator_kernels import (observer_predict, observer_prior, observer_update,
                                 water_reference, water_state)


class CurrentObserver:
    """One vehicle's current observer and water-frame transform.

    Parameters
    ----------
    config : auv_sim.scenario.schema.CurrentCompensationConfig
    a, b, c : float
        The controller's nominal model coefficients of (40).
    tau1_max : float
        The surge input limit, m/s^2 (the plant saturates the held command with it).
    dt : float
        Control step, s.
    """

    def __init__(self, config, a: float, b: float, c: float, tau1_max: float,
                 dt: float) -> None:
        self.a, self.b, self.c, self.dt = float(a), float(b), float(c), float(dt)
        self.tau1_max = float(tau1_max)
        self.R = float(config.velocity_noise) ** 2
        self.q_nu = float(config.acceleration_noise) ** 2
        self.q_c = float(config.current_walk) ** 2
        self.min_speed = float(config.min_speed)
        self.obs = observer_prior(float(config.initial_std))
        self.v_w = 0.0

    @property
    def current(self) -> tuple[float, float]:
        """The latest estimate of the world current (c_x, c_y), m/s."""
        return self.obs[2], self.obs[3]

    def compensate(self, state, ref, current=None) -> tuple[tuple, tuple]:
        """Update with step k's measurement; return (state, reference) for the law.

        Parameters
        ----------
        state : tuple of 6 float
            Measured (or estimated, with the navigation filter) (x, y, psi, u, v, r) at
            step k.
        ref : tuple of 9 float
            Reference over ground at step k.
        current : (float, float), optional
            The current (c_x, c_y) from elsewhere (the navigation filter, which then is
            the observer): this object's own filter is not used.

        Returns
        -------
        (tuple of 6 float, tuple of 9 float)
            The state with (u, v) through the water, the water reference.
        """
        if current is None:
            self.obs = obs = observer_update(self.obs, state[3], state[4], self.R)
            c_x, c_y = obs[2], obs[3]
        else:
            c_x, c_y = current
        w = water_reference(ref, c_x, c_y, self.v_w, self.min_speed, self.b, self.c,
                            self.dt)
        self.v_w = w[9]
        return water_state(state, c_x, c_y), w[:9]

    def predict(self, state, tau1_held: float) -> None:
        """Predict to step k + 1 with the held surge command (saturated as the plant
        saturates it) and step k's measured psi and r."""
        self.obs = observer_predict(self.obs, state[2], state[5], tau1_held,
                                    self.tau1_max, self.a, self.b, self.c, self.dt,
                                    self.q_nu, self.q_c)
