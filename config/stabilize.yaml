scenario: stabilize
description: Point stabilization of one AUV to (0.5 m, 0.5 m, 0.2 rad), continuous control (thesis Figs. 8-10)
dt: 0.01                          # s, control and integration step
duration: 400.0                   # s
model:                            # normalized coefficients (40), thesis section 4.4
  a: 0.179
  b: 0.561
  c: 0.604                        # rho = c/b = 1.07665 (NOTES item 1: not m11/m22 = 0.694)
  d: 0.126
  kappa: -8.32e-4
  # ... or physical masses (kg, kg m^2) and dampings (kg/s), e.g. Do, Jiang & Pan (2002):
  # m11: 120.0e3, m22: 172.9e3, m33: 636.0e5, d11: 215.0e2, d22: 97.0e3, d33: 8.02e6
  # (both forms given and disagreeing: a warning, the normalized form wins)
limits:                           # |tau1| <= 6, |tau2| <= 3
  surge_force_limit: 6.0
  yaw_moment_limit: 3.0
gains:                            # same for every vehicle
  k_r: 0.5
  k_u: 5.0
  k_delta: 1.8
  C_delta: 2.0
  k_h: 50.0
  k_g: 2.0
reference:                        # point stabilization, u_d = r_d = 0
  kind: goal
  goal: [0.5, 0.5, 0.2]           # x (m), y (m), psi (rad)
vehicles:
  auv:
    initial_state: [15.0, 15.0, 0.7, 0.0, 0.0, 0.0]   # x, y, psi, u, v, r (at rest)
actuator_trigger:                 # (97): resend tau_i when |tau_i - tau_hat_i| >= C_i |tau_hat_i| + D_i
  kind: continuous
  C: [0.1, 0.1]                   # tau_u, tau_r
  D: [0.003, 0.003]
  period: 0.1                     # s (kind periodic only)
  min_interval: 0.0               # s, Zeno guard (0: one sample)
