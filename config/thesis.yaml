# The thesis's values for every section that does not depend on the experiment: every
# scenario file sits on this one implicitly (under its last base), so a file leaves out
# what it takes from the thesis. Not a runnable scenario (no `scenario:` key, no dt,
# duration, reference or vehicles): `auv-etc list` does not list it.
model:                            # normalized coefficients (40), thesis section 4.4
  a: 0.179
  b: 0.561
  c: 0.604                        # rho = c/b = 1.07665 (thesis note 1: not m11/m22 = 0.694)
  d: 0.126
  kappa: -8.32e-4
  # ... or physical masses (kg, kg m^2) and dampings (kg/s), e.g. Do, Jiang & Pan (2002):
  # m11: 120.0e3, m22: 172.9e3, m33: 636.0e5, d11: 215.0e2, d22: 97.0e3, d33: 8.02e6
  # (a file giving only one form replaces the inherited model; both forms disagreeing:
  # a warning, the normalized form wins)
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
actuator_trigger:                 # (97): resend tau_i when |tau_i - tau_hat_i| >= C_i |tau_hat_i| + D_i
  kind: continuous
  C: [0.1, 0.1]                   # tau_u, tau_r
  D: [0.003, 0.003]
  period: 0.1                     # s (kind periodic only; not in the thesis)
  min_interval: 0.0               # s, Zeno guard (0: one sample)
communication_trigger:            # (124)-(126) joint trigger on the leader's (u, v, r)
  kind: continuous
  A: [0.01, 0.005, 0.005]         # A_u, A_v, A_r
  B: [0.005, 0.005, 0.005]        # B_u, B_v, B_r
  period: 1.0                     # s (kind periodic only; not in the thesis)
  min_interval: 0.0               # s
formation:
  los: {k_D1: 3.0, k_D2: 1.0}     # (116) Delta = k_D1 + k_D2 sgn(e_x - e_y), m (not in the thesis)
