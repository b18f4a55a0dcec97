# Girard's dynamic rule against the thesis's static one on formation_etc,
# bench/study_dynamic.py runs the four files (formation_etc, formation_etc_sea x static,
# dynamic) and draws doc/figures/dynamic_pareto.png. The random axes are the same in all four
# (same keys, order, samples and seed): every rule runs on the same threshold draws.
study: formation_etc_static
scenario: formation_etc
set: {actuator_trigger.kind: relative, communication_trigger.kind: joint}
random:                   # a tenth to ten times the thesis's thresholds (config/thesis.yaml)
  actuator_trigger.C.0: [0.01, 1.0, log]
  actuator_trigger.C.1: [0.01, 1.0, log]
  actuator_trigger.D.0: [0.0003, 0.03, log]
  actuator_trigger.D.1: [0.0003, 0.03, log]
  communication_trigger.A.0: [0.001, 0.1, log]
  communication_trigger.A.1: [0.0005, 0.05, log]
  communication_trigger.A.2: [0.0005, 0.05, log]
  communication_trigger.B.0: [0.0005, 0.05, log]
  communication_trigger.B.1: [0.0005, 0.05, log]
  communication_trigger.B.2: [0.0005, 0.05, log]
samples: 40
seed: 1
baseline: periodic
