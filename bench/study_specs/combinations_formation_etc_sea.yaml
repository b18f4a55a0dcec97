# The combination matrix on formation_etc_sea, at sea (an acoustic link, a current,
# model mismatch, noisy sensors):
# every combination of the guidance, the current compensation, the navigation filter,
# the actuator trigger and the link's signal and trigger. bench/combinations.py runs the
# three files (doc/reference/combinations.md shows the tables and the heatmap);
# auv_sim.study.combinations has the factors and the rule.
study: combinations_formation_etc_sea
scenario: formation_etc_sea
grid:
  formation.guidance: [los, ilos, slot]
  current_compensation.kind: [none, observer]
  # whose controllers compensate: a factor with the observer only; the runs without it
  # that sweep this key are the same run twice (bench/combinations.py keeps one, checked)
  current_compensation.vehicles: [leader, all]
  navigation_filter.kind: [none, ekf]
  # from when the filter's followers take a broadcast: a factor with the filter only (the
  # runs without it that sweep this key are the same run twice, as above)
  navigation_filter.broadcast_age: [arrival, sample]
  actuator_trigger.kind: [relative, dynamic]
  communication_trigger.signal: [measured, reference]
  communication_trigger.kind: [joint, dynamic]     # joint: the static rule (124)-(126)
seed: 0
baseline: null
