"""The ROS 2 graph of a scenario, as plain data: nodes, topics, types, expected matches,
status layouts (doc/explanation/design.md, "ROS 2 graph", in code).

Pure Python (no rclpy, no ROS runtime): the runtime (:mod:`auv_sim.graph`) starts the graph
by it and the bag tools (:mod:`auv_sim.bags`) read bags by it, so one scenario file drives
the engine, the graph and the analysis.

- :func:`graph_nodes`: every node of the run (name, executable, role, vehicle);
- :func:`topic_plan`: every topic with its type, its publisher and its subscribers (the
  recorder included when recording), which gives each node the number of peers to wait
  for before step 0;
- the parameters files of the nodes are :mod:`auv_sim.graph.ros_params`.
"""
from __future__ import annotations

from dataclasses import dataclass

from auv_sim.scenario import Scenario

#: History depth (KEEP_LAST) of every topic of the graph, readers and writers.
QOS_DEPTH = 1000

ODOM = 'nav_msgs/msg/Odometry'
POSE = 'geometry_msgs/msg/PoseStamped'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
TWIST = 'geometry_msgs/msg/TwistStamped'
TRAJ = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
STATUS = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'

LEADER_VELOCITY_TOPIC = '/formation/leader_velocity'
#: The ocean current the plant steps with (``current:``): TwistStamped, frame ``world``,
#: linear x, y = its world velocity over [t_k, t_{k+1}), published by the plant every step.
CURRENT_TOPIC = '/sim/current'
#: Viewers' markers (``markers_period`` > 0): visualization_msgs/MarkerArray in frame
#: ``world``, published by the plant every ``markers_period`` s of simulated time.
MARKERS_TOPIC = '/sim/markers'
MARKERS = 'visualization_msgs/msg/MarkerArray'
#: Node of the acoustic link (``channel.kind: acoustic``) and its status topic.
CHANNEL_NODE = 'acoustic_channel'

#: Fields of a controller's status, in order (the JointState's positions).
CONTROLLER_STATUS = ('step', 'tau_u_continuous', 'tau_r_continuous', 'tau_u_held', 'tau_r_held',
                     'x_e', 'y_e', 'psi_e', 'x_d', 'y_d', 'psi_d', 'tau_u_event', 'tau_r_event',
                     'tau_u_events', 'tau_r_events')
#: Fields of the leader broadcaster's status, in order.
BROADCASTER_STATUS = ('step', 'event', 'broadcasts', 'u_hat', 'v_hat', 'r_hat')
#: Head of the acoustic channel's status; :func:`channel_status` adds the followers' fields.
CHANNEL_STATUS_HEAD = ('step', 'offered', 'sent', 'superseded', 'queued', 'busy_time')
#: Per-follower fields of the channel's status (cumulative counts).
CHANNEL_STATUS_FOLLOWER = ('delivered', 'lost', 'lost_range', 'in_flight')
#: Fields of a follower guidance node's status, in order.
GUIDANCE_STATUS = ('step', 'broadcasts_received', 'u_l_hat', 'v_l_hat', 'r_l_hat', 'x_slot',
                   'y_slot', 'x_fd', 'y_fd', 'psi_fd', 'u_fd', 'v_fd', 'r_fd')


@dataclass(frozen=True)
class GraphNode:
    """A node of the run's graph: its ROS name, the executable that runs it, its role and
    its vehicle (where it has one)."""

    name: str          # ROS node name (also the key of its params file)
    executable: str    # console script / ros2 run executable
    role: str          # plant | controller | broadcaster | guidance | recorder
    vehicle: str = ''


@dataclass(frozen=True)
class TopicSpec:
    """A topic of the run's graph: name, message type, the node that publishes it and those
    that subscribe."""

    name: str
    type: str
    publisher: str
    subscribers: tuple[str, ...]
    #: None: every message is stamped with the step it is published at. Else the message's
    #: stamp is the time of its data, not of its publication (an acoustic delivery: its
    #: sample step), and ``(status topic, field)`` of the publisher's status counts the
    #: messages published up to each step (cumulative): the n-th was published at the
    #: first step whose count reaches n. The recorder logs each message at that step.
    counted_by: tuple[str, str] | None = None


def acoustic(scenario: Scenario) -> bool:
    """The leader's link is an acoustic channel (a node of its own between the
    broadcaster and the followers)."""
    return scenario.is_formation and scenario.channel.kind != 'ideal'


def acoustic_topic(follower: str) -> str:
    """What ``follower`` received over the acoustic link, published at its arrival step."""
    return f'/{follower}/acoustic/leader_velocity'


def channel_status(scenario: Scenario) -> tuple[str, ...]:
    """Layout of ``/sim/acoustic_channel/status``: :data:`CHANNEL_STATUS_HEAD`, then
    ``<f>.<field>`` of :data:`CHANNEL_STATUS_FOLLOWER` per follower in name order (the
    link's order)."""
    names = sorted(f.name for f in scenario.followers)
    return CHANNEL_STATUS_HEAD + tuple(f'{f}.{field}' for f in names
                                       for field in CHANNEL_STATUS_FOLLOWER)


def ground_truth_topic(vehicle: str) -> str:
    """``/<v>/ground_truth``: the true state (Odometry, odom's layout) the plant publishes
    beside the measured odometry when the sensors are noisy."""
    return f'/{vehicle}/ground_truth'


def truth_topic(scenario: Scenario, vehicle: str) -> str:
    """The topic that carries ``vehicle``'s true state: its odometry, unless the sensors
    are noisy (``sensor_noise:``), when the plant also publishes ``/<v>/ground_truth``
    (same layout). The acoustic channel propagates sound between true positions."""
    noise = getattr(scenario, 'sensor_noise', None)
    if noise is not None and getattr(noise, 'enabled', False):
        return f'/{vehicle}/ground_truth'
    return f'/{vehicle}/odom'


def publication_counters(scenario: Scenario, recording: bool = True
                         ) -> dict[str, tuple[str, int]]:
    """Topics whose stamp is not their publication step (:attr:`TopicSpec.counted_by`):
    topic -> (status topic, index in its ``position`` array of the cumulative count)."""
    plan = topic_plan(scenario, recording)
    out = {}
    for name, spec in plan.items():
        if spec.counted_by is not None:
            status, field = spec.counted_by
            out[name] = (status, status_layout(scenario, status).index(field))
    return out


def status_layout(scenario: Scenario, topic: str) -> tuple[str, ...]:
    """The ``name`` layout of a node's status topic ``/sim/<node>/status``."""
    if topic == status_topic(CHANNEL_NODE):
        return channel_status(scenario)
    if topic == status_topic('leader_broadcaster'):
        return BROADCASTER_STATUS
    if topic.endswith('_guidance/status'):
        return GUIDANCE_STATUS
    if topic.endswith('_controller/status'):
        return CONTROLLER_STATUS
    raise KeyError(f'{topic}: not a status topic of this graph')


def dt_ns(scenario: Scenario) -> int:
    """The step in integer nanoseconds, as the nodes stamp their messages."""
    return int(round(scenario.dt * 1e9))


def plan_node_name(role: str, vehicle: str = '') -> str:
    """The ROS node name of a node of ``role`` (for ``vehicle`` where it has one):
    ``<v>_controller``, ``<f>_guidance``, ``leader_broadcaster``, ``acoustic_channel``,
    else the role itself (``plant``, ``recorder``)."""
    if role == 'controller':
        return f'{vehicle}_controller'
    if role == 'guidance':
        return f'{vehicle}_guidance'
    if role == 'broadcaster':
        return 'leader_broadcaster'
    if role == 'channel':
        return CHANNEL_NODE
    return role


def status_topic(node_name: str) -> str:
    """The lockstep status topic of node ``node_name``: ``/sim/<node>/status``."""
    return f'/sim/{node_name}/status'


def graph_nodes(scenario: Scenario, recording: bool = True) -> list[GraphNode]:
    """Nodes in start order: recorder first (so it is there when the others match)."""
    nodes = []
    if recording:
        nodes.append(GraphNode('recorder', 'recorder', 'recorder'))
    for v in scenario.vehicles:
        nodes.append(GraphNode(plan_node_name('controller', v.name), 'controller',
                               'controller', v.name))
    if scenario.is_formation:
        nodes.append(GraphNode('leader_broadcaster', 'leader_broadcaster', 'broadcaster',
                               scenario.leader.name))
        if acoustic(scenario):
            nodes.append(GraphNode(CHANNEL_NODE, CHANNEL_NODE, 'channel'))
        for f in scenario.followers:
            nodes.append(GraphNode(plan_node_name('guidance', f.name), 'follower_guidance',
                                   'guidance', f.name))
    nodes.append(GraphNode('plant', 'plant', 'plant'))
    return nodes


def navigation_topic(vehicle: str) -> str:
    """``/<v>/navigation``: the vehicle's navigation filter estimate (nav_msgs/Odometry),
    published by its controller node (``navigation_filter:`` on)."""
    return f'/{vehicle}/navigation'


def state_topic(scenario: Scenario, vehicle: str) -> str:
    """Where the vehicle's broadcaster and guidance read its own state: its navigation
    filter's estimate when the filter is on, else its odometry."""
    if scenario.navigation_filter.kind != 'none':
        return navigation_topic(vehicle)
    return f'/{vehicle}/odom'


def markers_every(scenario: Scenario) -> int:
    """Steps between two ``/sim/markers`` (0: none): ``markers_period / dt``, at least 1."""
    period = scenario.markers_period
    return max(1, int(round(period / scenario.dt))) if period > 0 else 0


def topic_plan(scenario: Scenario, recording: bool = True, free: bool = False
               ) -> dict[str, TopicSpec]:
    """Every topic of the run: type, publisher, subscribers (recorder last); ``free``: of
    the free-running graph, the same topics, where no node reads the broadcaster's or
    the channel's status but the plant (for their announcement): a guidance node counts
    the broadcasts or deliveries it receives, the channel the broadcasts."""
    rec = ('recorder',) if recording else ()
    formation = scenario.is_formation
    leader = scenario.leader.name
    followers = [f.name for f in scenario.followers]
    guidances = tuple(plan_node_name('guidance', f) for f in followers)
    plan: dict[str, TopicSpec] = {}

    def add(name, type_, pub, subs, counted_by=None):
        plan[name] = TopicSpec(name, type_, pub, tuple(subs) + rec, counted_by)

    add('/clock', CLOCK, 'plant', ())
    sea = acoustic(scenario)
    for v in scenario.vehicles:
        # the vehicle's own state for its broadcaster (leader) and guidance (follower)
        readers = []
        if formation and v.name == leader:
            readers.append('leader_broadcaster')
        if v.name in followers:
            readers.append(plan_node_name('guidance', v.name))
        navigated = state_topic(scenario, v.name) != f'/{v.name}/odom'
        subs = [plan_node_name('controller', v.name)] + ([] if navigated else readers)
        if sea and truth_topic(scenario, v.name).endswith('/odom'):
            subs.append(CHANNEL_NODE)
        add(f'/{v.name}/odom', ODOM, 'plant', subs)
        if navigated:
            add(navigation_topic(v.name), ODOM, plan_node_name('controller', v.name),
                readers)
    for f in followers:
        add(f'/{f}/sonar/leader_pose', POSE, 'plant', [plan_node_name('guidance', f)])
    if scenario.sensor_noise.enabled:
        # the true state beside the measured: for the record (its state is the plant's)
        # and the acoustic channel (sound travels between true positions)
        for v in scenario.vehicles:
            add(ground_truth_topic(v.name), ODOM, 'plant', [CHANNEL_NODE] if sea else [])
    if scenario.current.kind != 'none':
        add(CURRENT_TOPIC, TWIST, 'plant', ())
    if markers_every(scenario):
        add(MARKERS_TOPIC, MARKERS, 'plant', ())
    for v in scenario.vehicles:
        ctrl = plan_node_name('controller', v.name)
        add(f'/{v.name}/thruster/surge_force', WRENCH, ctrl, ['plant'])
        add(f'/{v.name}/thruster/yaw_moment', WRENCH, ctrl, ['plant'])
    if formation and sea:
        add(LEADER_VELOCITY_TOPIC, TWIST, 'leader_broadcaster', [CHANNEL_NODE])
        for f in followers:
            # published at the arrival step, stamped with the sample step
            add(acoustic_topic(f), TWIST, CHANNEL_NODE, [plan_node_name('guidance', f)],
                counted_by=(status_topic(CHANNEL_NODE), f'{f}.delivered'))
    elif formation:
        add(LEADER_VELOCITY_TOPIC, TWIST, 'leader_broadcaster', guidances)
    if formation:
        for f in followers:
            add(f'/{f}/reference', TRAJ, plan_node_name('guidance', f),
                [plan_node_name('controller', f)])
    for v in scenario.vehicles:
        add(status_topic(plan_node_name('controller', v.name)), STATUS,
            plan_node_name('controller', v.name), ['plant'])
    if formation:
        add(status_topic('leader_broadcaster'), STATUS, 'leader_broadcaster',
            ('plant',) + (() if free else (CHANNEL_NODE,) if sea else guidances))
        # The plant reads the channel's and the guidance nodes' statuses only until each
        # has announced itself (step -1; announce_only): a node announces once all its
        # readers have matched their writers, and a guidance node whose readers had not
        # yet matched the plant's writers when step 0 went out never got that step's
        # odometry (a volatile reader), and the run stalled at step 1 (formation_50: the
        # plant had started on the controllers' and the broadcaster's announcements,
        # 3.4 s before follower_37_guidance's). From step 0 on a follower controller's
        # status of step k implies both: it acts on k only with its guidance's
        # reference of k, and the guidance only with the channel's deliveries up to k.
        if sea:
            # read by the guidance nodes (deliveries up to step k); free: by none
            add(status_topic(CHANNEL_NODE), STATUS, CHANNEL_NODE,
                (() if free else guidances) + ('plant',))
        for g in guidances:
            add(status_topic(g), STATUS, g, ['plant'])
    return plan


def announce_only(scenario: Scenario) -> list[str]:
    """The nodes whose statuses the plant reads for their announcement (step -1) alone
    (see :func:`topic_plan`)."""
    if not scenario.is_formation:
        return []
    nodes = [plan_node_name('guidance', f.name) for f in scenario.followers]
    return ([CHANNEL_NODE] if acoustic(scenario) else []) + nodes
