scenario: stabilize_etc
description: Point stabilization with actuator ETC (97), C = 0.1, D = 0.003 (thesis Fig. 11)
base: stabilize.yaml              # the file beside this one
actuator_trigger:
  kind: relative                  # (97) with the thesis's C, D (thesis.yaml)
