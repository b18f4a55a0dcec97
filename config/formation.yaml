scenario: formation
description: Leader-follower formation of three AUVs, continuous control and communication (thesis Figs. 16-17)
# model, limits, gains, triggers, LOS: the thesis's (thesis.yaml, the implicit base)
dt: 0.01                          # s, control and integration step
duration: 400.0                   # s
reference:                        # virtual AUV (48) from the origin, heading 0
  kind: trajectory
  start: [0.0, 0.0, 0.0]          # x_d, y_d, psi_d at t = 0
  segments:                       # [t_end (s), u_d (m/s), r_d (rad/s)]
    - [100.0, 1.0, 0.0]           # straight line
    - [400.0, 1.0, 0.02]          # circle of radius 50 m
vehicles:
  leader:
    initial_state: [15.0, 15.0, 0.7, 0.0, 0.0, 0.0]   # x, y, psi, u, v, r (at rest)
  follower_1:
    initial_state: [10.0, 10.0, 0.7, 0.0, 0.0, 0.0]
    offset: [-5.0, -5.0]                              # L1 in the leader frame, m
  follower_2:
    initial_state: [20.0, 20.0, 0.7, 0.0, 0.0, 0.0]
    offset: [-5.0, 5.0]                               # L2 in the leader frame, m
