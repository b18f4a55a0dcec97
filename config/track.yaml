scenario: track
description: Trajectory tracking, straight line then circle, continuous control (thesis Figs. 8-9)
# model, limits, gains, triggers: the thesis's (thesis.yaml, the implicit base)
dt: 0.01                          # s, control and integration step
duration: 400.0                   # s
reference:                        # virtual AUV (48) from the origin, heading 0
  kind: trajectory
  start: [0.0, 0.0, 0.0]          # x_d, y_d, psi_d at t = 0
  segments:                       # [t_end (s), u_d (m/s), r_d (rad/s)]
    - [100.0, 1.0, 0.0]           # straight line
    - [400.0, 1.0, 0.02]          # circle of radius 50 m
vehicles:
  auv:
    initial_state: [15.0, 15.0, 0.7, 0.0, 0.0, 0.0]   # x, y, psi, u, v, r (at rest)
