# The combination matrix on formation_etc, calm water (the thesis's Figs. 18-19):
# every combination of the guidance, the current compensation, the navigation filter,
# the actuator trigger and the link's signal and trigger. bench/combinations.py runs the
# three files (doc/reference/combinations.md shows the tables and the heatmap);
# auv_sim.study.combinations has the factors and the rule.
study: combinations_formation_etc
scenario: formation_etc
grid:
  formation.guidance: [los, ilos, slot]
  current_compensation.kind: [none, observer]
  navigation_filter.kind: [none, ekf]
  actuator_trigger.kind: [relative, dynamic]
  communication_trigger.signal: [measured, reference]
  communication_trigger.kind: [joint, dynamic]     # joint: the static rule (124)-(126)
seed: 0
baseline: null
