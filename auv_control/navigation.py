"""Navigation filter: an extended Kalman filter per vehicle before its triggers.

With noisy odometry the thesis's triggers measure the noise: formation_etc_sea's
communication trigger offers 37,535 broadcasts in 40,001 steps, and with the actuator
trigger on every vehicle re-sends its inputs at about 95 % of the steps (README "At sea").
``navigation_filter: {kind: ekf}`` gives each vehicle the estimator AUVs run: an extended
Kalman filter (Kalman 1960; the extended filter and the marine navigation model as in
Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, Wiley 2011, ch. 11)
on the 3-DOF model (38)/(40) in a current, with the inputs the vehicle holds and its noisy
odometry. Its estimate replaces the odometry for everything the vehicle computes: the
controller's law, the current compensation (its current is a state of the filter), the
actuator trigger, the follower's guidance (its own position) and the leader's
communication trigger (its velocity).

State s = (x, y, psi, u, v, r, c_x, c_y): pose and velocity over ground, the world
current (a random walk). Per step k:

1. **update** with the odometry of step k, channel after channel
   (:func:`auv_control.estimator_kernels.nav_update`; with R diagonal the sequential updates are
   the joint one; psi's innovation wrapped);
2. the estimate goes to the guidance, the broadcaster and the controller;
3. **predict** to k + 1 after the actuator trigger: the mean by the plant's own RK4 step
   in the estimated current with the controller's coefficients and the held commands,
   saturated (:func:`~auv_control.estimator_kernels.nav_mean`); the covariance by
   F = I + dt df/ds at the updated state (:func:`~auv_control.estimator_kernels.nav_jacobian`),
   P = F P F^T + Q (:func:`~auv_control.estimator_kernels.nav_covariance`).

The filter runs in the vehicle's controller node, which publishes the estimate as
``/<v>/navigation`` (nav_msgs/Odometry) before it waits for its reference; the guidance
and broadcaster nodes read that instead of ``/<v>/odom``. No randomness: the filter is a
deterministic function of the odometry, so a seeded run repeats exactly.

The followers' sonar of the leader is not filtered here (each follower's guidance takes
it as measured).
"""
from __future__ import annotations

from auv_control.estimator_kernels import (NAV_SIZE, nav_covariance, nav_jacobian, nav_mean, nav_prior,
                                 nav_update)


class NavigationFilter:
    """One vehicle's extended Kalman filter.

    Parameters
    ----------
    config : auv_sim.scenario.schema.NavigationFilterConfig
    model : auv_sim.scenario.schema.ModelConfig
        The controller's nominal coefficients.
    limits : (float, float)
        tau1_max, tau2_max (the plant saturates the held commands with them).
    dt : float
        Step, s.
    """

    def __init__(self, config, model, limits, dt: float) -> None:
        self.R = tuple(float(s) ** 2 for s in config.odometry)
        self.q = tuple(float(s) ** 2 for s in config.acceleration_noise) + (
            float(config.current_walk) ** 2,)
        self.coeffs = (float(model.a), float(model.b), float(model.c), float(model.d),
                       float(model.kappa))
        self.limits = (float(limits[0]), float(limits[1]))
        self.dt = float(dt)
        self.nav = [0.0] * NAV_SIZE
        nav_prior(self.nav, 0, float(config.initial_std))

    @property
    def state(self) -> tuple:
        """The estimate (x, y, psi, u, v, r) (after :meth:`update`: at step k)."""
        return tuple(self.nav[:6])

    @property
    def current(self) -> tuple[float, float]:
        """The estimated world current (c_x, c_y), m/s."""
        return self.nav[6], self.nav[7]

    @property
    def covariance(self) -> list[list[float]]:
        """P, 8 x 8."""
        return [self.nav[8 + 8 * i:16 + 8 * i] for i in range(8)]

    def update(self, measured) -> tuple:
        """Update with step k's odometry (x, y, psi, u, v, r); returns the estimate."""
        nav, R = self.nav, self.R
        for m in range(6):
            nav_update(nav, 0, m, measured[m], R[m])
        return tuple(nav[:6])

    def predict(self, tau1_held: float, tau2_held: float) -> None:
        """Predict to step k + 1 with the commands held over [t_k, t_{k+1})."""
        a, b, c, d, kappa = self.coeffs
        nav, dt = self.nav, self.dt
        nav_jacobian(nav, 0, a, b, c, d, kappa, dt)
        nav_mean(nav, 0, tau1_held, tau2_held, self.limits[0], self.limits[1], a, b, c, d,
                 kappa, dt)
        nav_covariance(nav, 0, dt, *self.q[:3], self.q[3])
