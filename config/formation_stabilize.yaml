scenario: formation_stabilize
description: Formation that stops at a goal, both ETCs on; each follower holds its station there (the goal plus its offset), with a stronger, slower excitation for the point stabilization; the link carries the leader's reference velocity
base: formation_etc.yaml          # the file beside this one: vehicles, offsets, the joint trigger
reference:                        # the leader stops at a goal (point stabilization)
  kind: goal
  goal: [30.0, 20.0, 0.5]         # x (m), y (m), psi (rad); each follower's station:
  segments: null                  # the goal plus R(psi) times its offset
actuator_trigger:
  kind: relative                  # (97) with the thesis's C, D (thesis.yaml)
communication_trigger:
  signal: reference               # the leader's (u_d, v_d, r_d): (0, 0, 0) for a goal
formation:
  guidance: slot                  # the slot as a full reference (auv_formation.kernels.slot_reference)
gains:                            # every vehicle stabilizes: the excitation (57)-(59) that
  omega_g: 0.5                    # converges fastest on this and other stopping formations
  C_delta: 1.0                    # (thesis: omega_g 1, C_delta 2, k_delta 1.8); the heading
  k_delta: 3.5                    # swings wider at rest (0.15 rad against 0.08)
