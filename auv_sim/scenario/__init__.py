"""Scenario configuration: one validated, typed object for the core, the engine and the graph.

Only the dataclasses are fixed here (the contract); loading and validation fill them.
A file says only what differs from its base: ``base:`` names a preset or a file (relative
to the including file's folder), the file is deep-merged over it (mappings key by key, so
``vehicles`` by name; lists and scalars replaced whole; ``null`` removes an inherited key),
bases chain, and every chain ends on ``config/thesis.yaml`` (:data:`.THESIS_BASE`: the
thesis's model, limits, gains, triggers and LOS constants). ``scenario`` and
``description`` are not inherited. ``--set`` overrides apply to the merged tree. Every key
keeps its origin (file, base file or ``--set``) for the error messages.
Complete YAML layout (``auv-etc show NAME`` prints one)::

    scenario: formation_etc          # name (default: the file's stem)
    description: ...                 # free text, optional
    base: formation                  # optional: preset name or path of a YAML file
    dt: 0.01                         # control and integration step, s (> 0)
    duration: 400.0                  # s (>= dt)
    record_every: 1                  # in-process engine: keep every n-th step's row (and N)
    model:                           # normalized coefficients (38)/(40) ...
      a: 0.179
      b: 0.561
      c: 0.604
      d: 0.126
      kappa: -8.32e-4
      # ... or physical: m11, m22, m33, d11, d22, d33 (a warning when both disagree)
    limits: {surge_force_limit: 6.0, yaw_moment_limit: 3.0}   # |tau1|, |tau2| bounds
    gains: {k_r: 0.5, k_u: 5.0, k_delta: 1.8, C_delta: 2.0, k_h: 50.0, k_g: 2.0}
    reference:                       # the leader's (or single AUV's) reference
      kind: trajectory               # trajectory | goal
      start: [0.0, 0.0, 0.0]         # x_d, y_d, psi_d at t = 0 (trajectory)
      segments: [[100.0, 1.0, 0.0], [400.0, 1.0, 0.02]]   # [t_end, u_d, r_d]
      goal: [0.5, 0.5, 0.2]          # x, y, psi (goal)
    vehicles:                        # auv | leader, follower_1, follower_2, ...
      leader: {initial_state: [15, 15, 0.7, 0, 0, 0]}
      follower_1: {initial_state: [10, 10, 0.7, 0, 0, 0], offset: [-5, -5]}
    actuator_trigger:                # (97) per channel, or periodic, or continuous
      kind: relative                 # continuous | relative | periodic
      C: [0.1, 0.1]
      D: [0.003, 0.003]
      period: 0.1                    # s (periodic)
      min_interval: 0.0              # s, Zeno guard (0: one sample)
    communication_trigger:           # formations only: (124)-(126) joint trigger
      kind: joint                    # continuous | joint | periodic
      A: [0.01, 0.005, 0.005]        # u, v, r
      B: [0.005, 0.005, 0.005]
      period: 1.0
      min_interval: 0.0
    formation:
      los: {k_D1: 3.0, k_D2: 1.0}    # (116) Delta = k_D1 + k_D2 * sgn(e_x - e_y), m
      guidance: los                  # los (the thesis's) | slot | ilos (integral LOS)
      ilos: {sigma: 0.05}            # ilos: integral gain, m/s (>= 0; 0: the LOS heading)
    channel:                         # leader-velocity link (auv_sim.sea.channel): ideal | acoustic
      kind: ideal                    # ideal: next step, exact, lossless (the thesis's link)
      modem: micromodem_rate0        # acoustic: preset of bit_rate, frame_bytes, preamble
      loss: {model: bernoulli, p: 0.1}
      seed: 0                        # the run's one generator of the channel's draws
    current:                         # ocean current in the plant only (auv_sim.sea.current)
      kind: none                     # none | constant | gauss_markov
      speed: 0.2                     # V_c, m/s (mean for gauss_markov)
      direction: 1.5708              # beta_c, rad: where the water flows to, world frame
    plant_model:                     # the plant's own coefficients (model mismatch); null: model
      a: 0.19                        # any of a, b, c, d, kappa (the others: model's) ...
      # ... or all of m11, m22, m33, d11, d22, d33; and/or scale: 1.05 (every coefficient)
      # or scale: {a: 1.05, d: 0.9} (factors applied last). The controllers keep model:.
    sensor_noise:                    # seeded Gaussian sensor noise (auv_sim.sea.sensors)
      odometry: {x: 0.1, y: 0.1, psi: 0.01, u: 0.02, v: 0.02, r: 0.002}   # sigmas
      sonar: {x: 0.5, y: 0.5, psi: 0.02, dropout: 0.05}   # the followers' sonar of the leader
      seed: 0


Modules: :mod:`~auv_sim.scenario.schema` (the dataclasses), :mod:`~auv_sim.scenario.files`
(YAML, presets, overrides, bases and merge), :mod:`~auv_sim.scenario.sections` (validation,
section by section), :mod:`~auv_sim.scenario.load` (:func:`.load_scenario`,
:func:`.scenario_from_dict`, :func:`.scenario_to_dict`). Everything a caller needs is here.
"""
from __future__ import annotations

from auv_sim.scenario.files import (THESIS_BASE, apply_override, load_yaml, preset_names,
                                    resolve_preset)
from auv_sim.scenario.load import (MergedTree, load_scenario, scenario_from_dict,
                                   scenario_to_dict)
from auv_sim.scenario.schema import (ActuatorTriggerConfig, CommunicationTriggerConfig,
                                     GainsConfig, IlosConfig, LimitsConfig, LosConfig,
                                     ModelConfig, ReferenceConfig, Scenario,
                                     ScenarioWarning, VehicleConfig)
from auv_sim.scenario.sections import MODEL_RTOL, model_from_physical
from auv_sim.validation import AuvEtcError, ScenarioError, key_context

__all__ = ['THESIS_BASE', 'MODEL_RTOL', 'ActuatorTriggerConfig', 'AuvEtcError',
           'CommunicationTriggerConfig', 'GainsConfig', 'IlosConfig', 'LimitsConfig',
           'LosConfig', 'MergedTree', 'ModelConfig', 'ReferenceConfig', 'Scenario',
           'ScenarioError', 'ScenarioWarning', 'VehicleConfig', 'apply_override',
           'key_context', 'load_scenario', 'load_yaml', 'model_from_physical',
           'preset_names', 'resolve_preset', 'scenario_from_dict', 'scenario_to_dict']
