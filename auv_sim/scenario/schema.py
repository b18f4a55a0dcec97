"""The scenario's schema: the frozen dataclasses every part of the project reads (the
contract). Loading (:mod:`auv_sim.scenario.files`) and validation
(:mod:`auv_sim.scenario.sections`) fill them; the layout of the YAML is the package's
docstring (:mod:`auv_sim.scenario`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from auv_sim.sea.channel import ChannelConfig
from auv_sim.sea.current import CurrentConfig
from auv_sim.sea.sensors import SensorNoiseConfig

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
    """``limits:``, the input bounds: ``|tau1| <= surge_force_limit`` (m/s^2) and
    ``|tau2| <= yaw_moment_limit`` (rad/s^2); the plant saturates the held commands at them."""

    surge_force_limit: float
    yaw_moment_limit: float


@dataclass(frozen=True)
class GainsConfig:
    """``gains:``, the chapter-4 controller's gains: k_r of the yaw law (60)-(62), k_u of the
    surge law (72), k_delta and C_delta of the excitation filter (57), k_h of (58), k_g and
    omega_g (rad/s) of (59)."""

    k_r: float
    k_u: float
    k_delta: float
    C_delta: float
    k_h: float
    k_g: float
    omega_g: float = 1.0            # rad/s, natural frequency of (59) (1 in the thesis)


@dataclass(frozen=True)
class ReferenceConfig:
    """``reference:``, the leader's (or the single AUV's) reference (48): ``trajectory``
    (from ``start`` = (x_d, y_d, psi_d), the (u_d, r_d) of each of the ``segments``
    (t_end, u_d, r_d) until its t_end) or ``goal`` (a fixed pose (x, y, psi): point
    stabilization)."""

    kind: str                                        # 'trajectory' | 'goal'
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    segments: tuple[tuple[float, float, float], ...] = ()  # (t_end, u_d, r_d)
    goal: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class VehicleConfig:
    """One entry of ``vehicles:``: its name (``auv``, ``leader``, ``follower_<n>``), its
    initial state (x, y, psi, u, v, r) and, for a follower, its offset L = (L_x, L_y) in the
    leader frame (m)."""

    name: str
    initial_state: tuple[float, float, float, float, float, float]
    offset: tuple[float, float] | None = None      # followers: (L_x, L_y) in the leader frame, m

    @property
    def is_follower(self) -> bool:
        """Whether the vehicle is a follower (named ``follower_<n>``)."""
        return self.name.startswith('follower_')


@dataclass(frozen=True)
class ActuatorTriggerConfig:
    """``actuator_trigger:``, when each input is re-sent (:mod:`auv_control.trigger`):
    ``continuous``, ``relative`` (97) with the thresholds C, D of (tau_u, tau_r),
    ``dynamic`` (Girard's rule on (97): theta s, decay 1/s, eta0) or ``periodic``
    (``period`` s); ``min_interval`` (s) is the least time between two events of a channel."""

    kind: str = 'continuous'             # 'continuous' | 'relative' | 'dynamic' | 'periodic'
    C: tuple[float, float] = (0.1, 0.1)
    D: tuple[float, float] = (0.003, 0.003)
    period: float = 0.1
    min_interval: float = 0.0
    # kind dynamic (Girard, auv_control.trigger.DynamicTrigger): theta s (> 0), decay 1/s
    # (>= 0), eta0 (>= 0)
    theta: float = 1.0
    decay: float = 1.0
    eta0: float = 0.0


@dataclass(frozen=True)
class CommunicationTriggerConfig:
    """``communication_trigger:``, when the leader broadcasts its velocity: ``continuous``,
    ``joint`` (124)-(126) with the thresholds A, B of (u, v, r), ``dynamic`` (the joint rule
    with Girard's variable) or ``periodic`` (``period`` s); ``min_interval`` (s) between two
    broadcasts; ``signal``, what is sampled (:data:`SIGNALS`)."""

    kind: str = 'continuous'                # 'continuous' | 'joint' | 'dynamic' | 'periodic'
    A: tuple[float, float, float] = (0.01, 0.005, 0.005)
    B: tuple[float, float, float] = (0.005, 0.005, 0.005)
    period: float = 1.0
    min_interval: float = 0.0
    signal: str = 'measured'                         # SIGNALS
    # kind dynamic (the joint rule, auv_control.trigger.JointDynamicTrigger)
    theta: float = 1.0
    decay: float = 1.0
    eta0: float = 0.0


#: ``communication_trigger.signal``: what the trigger samples and the link carries, the
#: leader's measured (u, v, r) (the thesis's) or the velocity of its reference (48),
#: (u_d, v_d, r_d) (:class:`auv_formation.broadcaster.LeaderBroadcaster`).
SIGNALS = ('measured', 'reference')


@dataclass(frozen=True)
class LosConfig:
    """``formation.los``: the LOS look-ahead distance of (116),
    Delta = k_D1 + k_D2 sgn(e_x - e_y), m."""

    k_D1: float = 3.0
    k_D2: float = 1.0


@dataclass(frozen=True)
class IlosConfig:
    """``formation.ilos``: the integral gain of integral LOS (``formation.guidance: ilos``,
    :func:`auv_formation.kernels.ilos_heading`).

    sigma is in m/s (sigma y_int is a distance, y_int a time); 0 gives the thesis's LOS.
    The default, 0.05 m/s, is the best of 0.02-0.5 m/s on formation_etc in calm water and
    in 0.2 m/s currents (constant from four directions, Gauss-Markov) with the thesis's
    switching Delta (116); it keeps the papers' sigma < U - V_c for currents up to
    0.95 m/s at the formation's 1 m/s, and is over-damped in the linearized loop (damping
    ratio sqrt(U / sigma) / 2 = 2.2). :mod:`auv_formation.guidance` has the figures.
    """

    sigma: float = 0.05


#: ``formation.guidance``: the thesis's LOS heading and virtual-structure speeds
#: (113)-(122), the slot as a full reference (:func:`auv_formation.kernels.slot_reference`),
#: or integral LOS with the virtual-structure speeds
#: (:func:`auv_formation.kernels.ilos_heading`).
GUIDANCE_KINDS = ('los', 'slot', 'ilos')


#: ``current_compensation.kind``: the thesis's laws (none) or a current observer with
#: tracking in the water frame (:mod:`auv_control.current_observer`).
COMPENSATION_KINDS = ('none', 'observer')
#: ``current_compensation.vehicles``: whose controllers compensate.
COMPENSATED_VEHICLES = ('leader', 'followers', 'all')


@dataclass(frozen=True)
class CurrentCompensationConfig:
    """``current_compensation:``, the current observer of :mod:`auv_control.current_observer`.

    kind: COMPENSATION_KINDS; vehicles: COMPENSATED_VEHICLES (``leader`` is the single
    AUV outside a formation); velocity_noise: the sigma of the odometry's u and v the
    filter assumes, m/s (> 0); acceleration_noise: the velocity model's noise, m/s^2 per
    sqrt(Hz) (>= 0); current_walk: the current's random walk, m/s per sqrt(s) (> 0);
    initial_std: the sigma of each current component before the first measurement, m/s
    (> 0); min_speed: below this speed through the water the reference keeps its heading,
    m/s (> 0).
    """

    kind: str = 'none'
    vehicles: str = 'leader'
    velocity_noise: float = 0.01
    acceleration_noise: float = 0.01
    current_walk: float = 0.01
    initial_std: float = 0.5
    min_speed: float = 0.05

    def applies_to(self, index: int, is_follower: bool) -> bool:
        """Whether vehicle ``index`` (scenario order, 0 the leader) compensates."""
        if self.kind == 'none':
            return False
        if self.vehicles == 'all':
            return True
        return is_follower if self.vehicles == 'followers' else index == 0


#: ``navigation_filter.kind``: none (the odometry as measured) or an extended Kalman filter
#: per vehicle (:mod:`auv_control.navigation`).
FILTER_KINDS = ('none', 'ekf')
#: ``navigation_filter.broadcast_age``: from when the followers' tracker of the leader
#: takes a broadcast's velocity, its arrival (the thesis's held value) or its sample time
#: (the tracker re-run since, :func:`auv_control.estimator_kernels.tracker_replay`).
BROADCAST_AGES = ('arrival', 'sample')
#: The default random walk of the tracked leader's drift, m/s per sqrt(s), by what the link
#: samples (``communication_trigger.signal``): the reference's velocity is not the leader's
#: motion over ground (in a current its heading crabs, so the drift swings by 0.3 m/s round
#: formation_etc_sea's circle), the measured one is, and a drift free to move lets the
#: sonar's noise through (twice the followers' actuator updates on
#: formation_etc_sea_compensated at 0.001).
DRIFT_WALK = {'measured': 1e-4, 'reference': 0.01}


@dataclass(frozen=True)
class FreeConfig:
    """``free:``, the sampling of the free-running graph (``auv-etc run --free``): the
    plant publishes odometry at ``odometry_rate`` and the followers' sonar at
    ``sonar_rate`` (Hz; None: every step, 1/dt). Each is 1/(n dt) for a whole n >= 1 (a
    sample on every n-th step of the plant's integration). Lockstep runs and the engine
    sample every step and ignore it."""

    odometry_rate: float | None = None
    sonar_rate: float | None = None

    def every(self, dt: float) -> tuple[int, int]:
        """Steps between two odometry samples and between two sonar fixes."""
        return tuple(1 if rate is None else int(round(1.0 / (rate * dt)))
                     for rate in (self.odometry_rate, self.sonar_rate))


@dataclass(frozen=True)
class NavigationFilterConfig:
    """``navigation_filter:``, the extended Kalman filter of :mod:`auv_control.navigation`.

    kind: FILTER_KINDS; odometry: the sigmas the filter assumes for the odometry's
    (x m, y m, psi rad, u m/s, v m/s, r rad/s) (a channel left out: the sensor noise's
    sigma, or 1e-3 where that is 0); acceleration_noise: the velocity model's noise on
    (u, v, r), m/s^2 and rad/s^2 per sqrt(Hz) (>= 0); current_walk: the current's random
    walk, m/s per sqrt(s) (>= 0); initial_std: the current's sigma before the first
    measurement, m/s (> 0). A follower also tracks the leader's pose from its sonar
    (:func:`auv_control.estimator_kernels.tracker_update`): sonar: the sigmas it assumes for
    (x m, y m, psi rad) (a channel left out: the sensor noise's, or 1e-3);
    leader_process: how fast the leader may leave the last broadcast's motion, position
    m per sqrt(s), heading rad per sqrt(s) and the drift of its motion over ground from the
    broadcast's, m/s per sqrt(s) (> 0; the drift's sigma before the first sample is
    initial_std); broadcast_age: BROADCAST_AGES, whether the tracker takes a broadcast's
    velocity from its arrival or from its sample time (its time tag), re-running itself
    over the broadcast's age.
    """

    kind: str = 'none'
    odometry: tuple[float, float, float, float, float, float] = (1e-3,) * 6
    acceleration_noise: tuple[float, float, float] = (0.003, 0.003, 0.0003)
    current_walk: float = 1e-3
    initial_std: float = 0.5
    sonar: tuple[float, float, float] = (1e-3,) * 3
    leader_process: tuple[float, float, float] = (0.01, 0.0005, DRIFT_WALK['measured'])
    broadcast_age: str = 'arrival'


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, what :func:`~auv_sim.scenario.load.load_scenario` returns and
    every part of the project reads (the engines, the nodes, the studies).

    A field per section of a scenario file (:mod:`auv_sim.scenario` gives the YAML
    layout); ``formation.los``, ``formation.guidance`` and ``formation.ilos`` are ``los``,
    ``guidance`` and ``ilos``; ``name`` is ``scenario:``; ``raw`` is the validated YAML
    tree.
    """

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
    guidance: str = 'los'                            # formation.guidance: GUIDANCE_KINDS
    ilos: IlosConfig = IlosConfig()                  # formation.ilos (guidance: ilos)
    description: str = ''
    source: str = ''                                 # file the scenario came from
    record_every: int = 1                            # engine keeps every n-th row (and N)
    channel: object = field(default_factory=ChannelConfig)  # ChannelConfig
    current: object = field(default_factory=CurrentConfig)  # CurrentConfig
    #: The plant's coefficients when they differ from ``model`` (the controllers' nominal
    #: ones); None: the plant is ``model``.
    plant_model: ModelConfig | None = None
    sensor_noise: object = field(default_factory=SensorNoiseConfig)
    current_compensation: CurrentCompensationConfig = CurrentCompensationConfig()
    navigation_filter: NavigationFilterConfig = NavigationFilterConfig()
    #: s of simulated time between two /sim/markers of the graph's plant (0: none); the
    #: engine draws none
    markers_period: float = 0.5
    free: 'FreeConfig' = field(default_factory=lambda: FreeConfig())
    raw: dict = field(default_factory=dict, compare=False, repr=False)  # validated YAML tree

    @property
    def steps(self) -> int:
        """Number of integration steps N = round(duration / dt)."""
        return int(round(self.duration / self.dt))

    @property
    def is_formation(self) -> bool:
        """Whether the scenario has followers."""
        return any(v.is_follower for v in self.vehicles)

    @property
    def formation_goal(self) -> tuple[float, float, float] | None:
        """The pose (x m, y m, psi rad) a formation stops at: the leader's goal
        (``reference.kind: goal``) when it has followers, else None. Each follower's slot
        is then its station there, ``goal + R(psi_g) L`` (:mod:`auv_formation.guidance`),
        known from the mission as its offset is."""
        if self.reference.kind != 'goal' or not self.is_formation:
            return None
        return tuple(float(x) for x in self.reference.goal)

    @property
    def leader(self) -> VehicleConfig:
        """The leader (formations) or the single AUV."""
        return self.vehicles[0]

    @property
    def followers(self) -> tuple[VehicleConfig, ...]:
        """The followers, in the order of ``vehicles``."""
        return tuple(v for v in self.vehicles if v.is_follower)


class ScenarioWarning(UserWarning):
    """A scenario is valid but suspicious (e.g. both model forms given and they disagree)."""
