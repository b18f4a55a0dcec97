scenario: stabilize
description: Point stabilization of one AUV to (0.5 m, 0.5 m, 0.2 rad), continuous control (thesis Figs. 8-10)
# model, limits, gains, triggers: the thesis's (thesis.yaml, the implicit base)
dt: 0.01                          # s, control and integration step
duration: 400.0                   # s
reference:                        # point stabilization, u_d = r_d = 0
  kind: goal
  goal: [0.5, 0.5, 0.2]           # x (m), y (m), psi (rad)
vehicles:
  auv:
    initial_state: [15.0, 15.0, 0.7, 0.0, 0.0, 0.0]   # x, y, psi, u, v, r (at rest)
