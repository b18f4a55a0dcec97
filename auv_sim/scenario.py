"""Scenario configuration: one validated, typed object for the core, the engine and the graph.

Only the dataclasses are fixed here (the contract); loading and validation fill them.
YAML layout of a scenario file (``config/<name>.yaml``)::

    scenario: formation_etc          # name
    description: ...                 # free text, optional
    dt: 0.01                         # control and integration step, s (> 0)
    duration: 400.0                  # s (>= dt)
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
"""
from __future__ import annotations

from dataclasses import dataclass, field


class AuvEtcError(Exception):
    """Base class of every error this project raises on purpose."""


class ScenarioError(AuvEtcError):
    """A scenario file or override is invalid; the message names file, key and value."""


@dataclass(frozen=True)
class ModelConfig:
    """Normalized plant coefficients of (38)/(40)."""

    a: float
    b: float
    c: float
    d: float
    kappa: float


@dataclass(frozen=True)
class LimitsConfig:
    surge_force_limit: float
    yaw_moment_limit: float


@dataclass(frozen=True)
class GainsConfig:
    k_r: float
    k_u: float
    k_delta: float
    C_delta: float
    k_h: float
    k_g: float


@dataclass(frozen=True)
class ReferenceConfig:
    kind: str                                        # 'trajectory' | 'goal'
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    segments: tuple[tuple[float, float, float], ...] = ()  # (t_end, u_d, r_d)
    goal: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class VehicleConfig:
    name: str
    initial_state: tuple[float, float, float, float, float, float]
    offset: tuple[float, float] | None = None      # followers: (L_x, L_y) in the leader frame, m

    @property
    def is_follower(self) -> bool:
        return self.name.startswith('follower_')


@dataclass(frozen=True)
class ActuatorTriggerConfig:
    kind: str = 'continuous'                         # 'continuous' | 'relative' | 'periodic'
    C: tuple[float, float] = (0.1, 0.1)
    D: tuple[float, float] = (0.003, 0.003)
    period: float = 0.1
    min_interval: float = 0.0


@dataclass(frozen=True)
class CommunicationTriggerConfig:
    kind: str = 'continuous'                         # 'continuous' | 'joint' | 'periodic'
    A: tuple[float, float, float] = (0.01, 0.005, 0.005)
    B: tuple[float, float, float] = (0.005, 0.005, 0.005)
    period: float = 1.0
    min_interval: float = 0.0


@dataclass(frozen=True)
class LosConfig:
    k_D1: float = 3.0
    k_D2: float = 1.0


@dataclass(frozen=True)
class Scenario:
    name: str
    dt: float
    duration: float
    model: ModelConfig
    limits: LimitsConfig
    gains: GainsConfig
    reference: ReferenceConfig
    vehicles: tuple[VehicleConfig, ...]
    actuator_trigger: ActuatorTriggerConfig = ActuatorTriggerConfig()
    communication_trigger: CommunicationTriggerConfig = CommunicationTriggerConfig()
    los: LosConfig = LosConfig()
    description: str = ''
    source: str = ''                                 # file the scenario came from
    raw: dict = field(default_factory=dict, compare=False, repr=False)  # validated YAML tree

    @property
    def steps(self) -> int:
        """Number of integration steps N = round(duration / dt)."""
        return int(round(self.duration / self.dt))

    @property
    def is_formation(self) -> bool:
        return any(v.is_follower for v in self.vehicles)

    @property
    def leader(self) -> VehicleConfig:
        """The leader (formations) or the single AUV."""
        return self.vehicles[0]

    @property
    def followers(self) -> tuple[VehicleConfig, ...]:
        return tuple(v for v in self.vehicles if v.is_follower)


def load_scenario(name_or_path: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Load a preset (``config/<name>.yaml``) or a path, apply ``key.path=value`` overrides,
    validate, and return the typed scenario. Raises :class:`ScenarioError`."""
    raise NotImplementedError
