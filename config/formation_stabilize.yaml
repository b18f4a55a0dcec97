scenario: formation_stabilize
description: Formation whose leader stabilizes to a goal, both ETCs on; followers take their slot as a full reference and the link carries the leader's reference velocity
base: formation_etc.yaml          # the file beside this one: vehicles, offsets, the joint trigger
reference:                        # the leader stops at a goal (point stabilization)
  kind: goal
  goal: [30.0, 20.0, 0.5]         # x (m), y (m), psi (rad)
  segments: null
actuator_trigger:
  kind: relative                  # (97) with the thesis's C, D (thesis.yaml)
communication_trigger:
  signal: reference               # the leader's (u_d, v_d, r_d): (0, 0, 0) for a goal
formation:
  guidance: slot                  # the slot as a full reference (auv_formation.kernels.slot_reference)
