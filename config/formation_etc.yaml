scenario: formation_etc
description: Formation with communication ETC (124)-(126) on the leader velocity link (thesis Figs. 18-19)
base: formation.yaml              # the file beside this one
communication_trigger:
  kind: joint                     # (124)-(126) with the thesis's A, B (thesis.yaml)
