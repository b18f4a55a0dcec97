"""The ROS 2 nodes page (``nodes.md``), read from the code.

Nothing here constructs a node: the node modules are imported (rclpy is there) and read.

- **Executables**: setup.py's ``node_scripts`` (:func:`cli_reference.node_executables`);
  :data:`WHAT` says what each is.
- **Topics**: :func:`auv_sim.graph_plan.topic_plan` of the presets :data:`SCENARIOS`,
  which together have every topic of the plan; each topic's name pattern, type, publisher
  and readers come from there. :data:`TOPIC_NOTES` (when it is published, what it carries)
  and :data:`READ_CONDITIONS` (a reader that reads it only in some graphs) must name
  exactly the topics and the conditional reads the plan has.
- **QoS**: the profile objects themselves: :data:`auv_sim.graph.lockstep_node.QOS`, the
  recorder's ``QoSProfile(...)`` call (read from its source), the replay's recorded
  profiles; every ``create_publisher`` / ``create_subscription`` of the node modules must
  use one of :data:`QOS_EXPRESSIONS`.
- **Frames**: the ``frame_id`` / ``child_frame_id`` the node modules give the
  :mod:`auv_sim.bags.cdr` encoders they build (and the ``header.frame_id`` they assign).
- **Parameters**: the ``declare_parameter`` calls of each node module, of its node classes
  and of their base classes (an AST scan); :data:`MEANINGS` must describe exactly those
  (:func:`check_meanings`), and every parameter ``auv-etc run`` passes must be declared.

Any disagreement raises :class:`NodeReferenceError` naming the node and what is missing,
so the page cannot drift from the code.
"""
from __future__ import annotations

import ast
import functools
import importlib
import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path

#: Presets whose graphs together have every topic of the plan: one vehicle, the ideal link,
#: the acoustic link, the sea (sensor noise, current) and the navigation filter.
SCENARIOS = ('track_etc', 'formation_etc', 'formation_etc_acoustic', 'formation_etc_sea',
             'formation_etc_sea_compensated')
#: The preset whose ``auv-etc run`` parameters are shown (it has every lockstep node).
RUN_SCENARIO = 'formation_etc_acoustic'
#: Packages whose classes are this project's (base classes are followed into them).
OWN_PACKAGES = ('auv_sim', 'auv_control', 'auv_formation')

WHAT = {
    'plant': (
        'Owns simulated time and drives the lockstep: it integrates every vehicle (RK4, the '
        "engine's `auv_sim.model.Plant`) and publishes the sensors of each step k, each "
        "follower's odometry and sonar first, then the leader's odometry, then `/clock`. It "
        'then waits for the status of step k of every controller and of the broadcaster, and '
        'for as many thruster commands as those statuses count, applies the last command per '
        'channel (saturated, zero-order hold) and integrates step k + 1. After step N it '
        'waits until the recorder has acknowledged everything it sent and exits 0: its exit '
        'ends the run.'),
    'controller': (
        'One per vehicle: the control law of chapter 4 and the actuator trigger of that '
        'vehicle. It acts on step k once it has its odometry of step k (a follower also its '
        "guidance's reference of step k; the leader's and a single AUV's reference comes from "
        'the scenario), publishes a thruster command only on that channel\'s trigger event, '
        "then its status. With a navigation filter it first publishes the filter's estimate, "
        "which its vehicle's broadcaster or guidance reads instead of the odometry."),
    'leader_broadcaster': (
        "Formations only: the communication trigger (124)-(126) on the leader's measured "
        'velocity. It runs every step and publishes the leader velocity only when the trigger '
        'fires (every step without a trigger: the baseline cost); the cumulative '
        '`broadcasts` count of its status lets a reader tell a late broadcast from none.'),
    'follower_guidance': (
        'One per follower: its slot, the LOS (or integral-LOS) heading and the virtual '
        "structure, from its own odometry, the sonar's leader pose and the leader velocity "
        'it last received (on the ideal link with one step of latency; on an acoustic link '
        'the newest sample delivered so far, (0, 0, 0) before the first). It publishes the '
        'reference its controller tracks, then its status.'),
    'acoustic_channel': (
        'Only when `channel.kind` is not `ideal`: the acoustic modem link between the '
        "broadcaster and the followers (the engine's `AcousticLink`, seeded with "
        '`channel.seed`): propagation between true positions, loss, range and queueing. It '
        'publishes each broadcast at the step it reaches a follower, stamped with its sample '
        'step, then its status of cumulative counts; a guidance node acts on step k once it '
        'has that status and as many deliveries as it counts.'),
    'recorder': (
        'Writes every topic of the run, raw, into a rosbag2 bag (MCAP, zstd chunks, '
        'metadata.yaml version 9); a message\'s log time is the simulated step it was '
        'published at. It is started first and announces itself on `/sim/recorder/status` '
        '(`step` = -1) once every subscription has matched; with progress topics it then '
        'reports the last step it has in the bag there. On SIGINT or SIGTERM it drains what '
        'is still in flight and closes the bag; `kill -9` leaves a bag that '
        '`auv-etc report` still reads.'),
    'replay': (
        '[`auv-etc replay`](cli.md#auv-etc-replay) as a ROS node: it republishes a '
        'recorded bag on its recorded topics, with the recorded types, QoS and timing, as '
        'the recorded CDR bytes. It takes the options of `auv-etc replay`, then the '
        'standard `--ros-args`; it declares no parameter.'),
    'discovery_server': (
        "Fast DDS's discovery server of a large run: `auv-etc run --discovery auto` starts "
        'it above {server_above} processes (and `ros2 launch` does too), first, with the '
        'server profile on 127.0.0.1; every other node is its client. It has no topic of '
        'its own, user data never goes through it, and it stops last: once told to stop it '
        'waits until no other node is left, for `linger` s at most. `auv-etc run` also gives '
        'it `-p run:=<run folder>`, a parameter it does not declare: it only names the run '
        'on the command line.'),
}

#: When each topic is published and what it carries, by name pattern.
TOPIC_NOTES = {
    '/clock': ('every step', 'the simulated time t_k of step k'),
    '/<vehicle>/odom': (
        'every step',
        'pose x, y and the yaw quaternion in `world`, body twist u, v, r; with '
        '`sensor_noise` on, what the sensors measure'),
    '/<follower>/sonar/leader_pose': (
        'every step',
        "the leader's pose as the follower's sonar sees it (free: no acoustic message)"),
    '/<vehicle>/ground_truth': (
        'every step, with `sensor_noise` on',
        "the true state, in the odometry's layout (the odometry then carries the measured "
        'one)'),
    '/sim/current': (
        'every step, with a `current`',
        "in linear x, y the ocean current's world velocity over [t_k, t_k+1)"),
    '/sim/markers': (
        'every `markers_period` s',
        "each vehicle's true pose as an arrow with its name and each follower's true slot "
        'as a sphere, for viewers (Foxglove, RViz); nothing reads it back'),
    '/<vehicle>/thruster/surge_force': (
        'on surge actuator events', 'in `wrench.force.x` tau1 held (unsaturated)'),
    '/<vehicle>/thruster/yaw_moment': (
        'on yaw actuator events', 'in `wrench.torque.z` tau2 held (unsaturated)'),
    '/<vehicle>/navigation': (
        'every step, with a `navigation_filter`',
        "the navigation filter's estimate, in the odometry's layout"),
    '/formation/leader_velocity': (
        'on communication events',
        'u_l, v_l, r_l in linear.x, linear.y, angular.z, stamped with the sample step: '
        'the communication cost of a design is the count of these'),
    '/<follower>/acoustic/leader_velocity': (
        'at each delivery\'s arrival step',
        'the broadcast as the follower received it (quantised), stamp = its sample step; '
        'the bag logs it at its arrival step'),
    '/<follower>/reference': (
        'every step',
        'one point: transform (x_d, y_d, yaw psi_d), velocity (u_d, v_d, r_d), '
        'acceleration (udot_d, vdot_d, rdot_d)'),
    '/sim/<vehicle>_controller/status': (
        'every step, and once as step -1 when matched', 'its step and diagnostics ([Status layouts](#status-layouts))'),
    '/sim/leader_broadcaster/status': (
        'every step, and once as step -1 when matched', 'its step and diagnostics ([Status layouts](#status-layouts))'),
    '/sim/<follower>_guidance/status': (
        'every step, and once as step -1 when matched', 'its step and diagnostics ([Status layouts](#status-layouts))'),
    '/sim/acoustic_channel/status': (
        'every step, and once as step -1 when matched', 'its step and diagnostics ([Status layouts](#status-layouts))'),
    '/sim/recorder/status': (
        'once ready (step -1), then every `status_period` s',
        '`step`, the last step every progress topic has reached in the bag, and '
        '`topics`; not recorded'),
}

#: Readers that read a topic only in some graphs: (node, topic) -> when.
READ_CONDITIONS = {
    ('leader_broadcaster', '/<vehicle>/odom'): 'without a navigation filter',
    ('follower_guidance', '/<vehicle>/odom'): 'without a navigation filter',
    ('acoustic_channel', '/<vehicle>/odom'): 'with `sensor_noise` off',
    ('follower_guidance', '/formation/leader_velocity'): 'on the ideal link',
    ('follower_guidance', '/sim/leader_broadcaster/status'): 'on the ideal link',
    ('plant', '/sim/recorder/status'): 'with `recorder_max_lag` > 0',
}

#: The profiles of free mode (:mod:`auv_sim.graph.free_node`); only the executables whose
#: node class is ``free_capable`` use them.
FREE_PROFILES = ('free: odometry', 'free: held', 'free: stream')

#: The QoS argument of every ``create_publisher`` / ``create_subscription`` of the node
#: modules: module -> source expression -> profile name (:func:`qos_profiles`).
QOS_EXPRESSIONS = {
    'auv_sim.graph.lockstep_node': {
        'QOS': 'graph',
        'free_node.history_depth(self, free_qos or free_node.STREAM_QOS)': FREE_PROFILES,
        'free_node.reader_qos(self, free_qos or free_node.STREAM_QOS)': FREE_PROFILES},
    'auv_control.controller_node': {'free_node.HELD_QOS': ('free: held',)},
    'auv_sim.graph.plant_node': {'QOS': 'graph'},
    'auv_sim.graph.recorder_node': {'self.qos': 'recorder'},
    'auv_sim.graph.replay_node': {'to_rclpy_qos(topic.qos)': 'replay',
                                  'to_rclpy_qos(playlist.clock_qos)': 'replay /clock'},
}

#: Which encoder of :mod:`auv_sim.bags.cdr` writes each message type (None: no header;
#: ``'header.frame_id'``: the node assigns the frame to the message itself).
ENCODER_OF = {
    'nav_msgs/msg/Odometry': 'OdometryEncoder',
    'geometry_msgs/msg/PoseStamped': 'PoseStampedEncoder',
    'geometry_msgs/msg/WrenchStamped': 'Vector6StampedEncoder',
    'geometry_msgs/msg/TwistStamped': 'Vector6StampedEncoder',
    'sensor_msgs/msg/JointState': 'JointStateEncoder',
    'trajectory_msgs/msg/MultiDOFJointTrajectory': 'ReferenceEncoder',
    'visualization_msgs/msg/MarkerArray': 'header.frame_id',
    'rosgraph_msgs/msg/Clock': None,
}

#: Messages a node builds as message objects without giving their header a frame.
BUILT_WITHOUT_FRAME = {('recorder', 'sensor_msgs/msg/JointState')}

_LOCKSTEP = {
    'scenario': (
        "The run's scenario: a preset name (`-p scenario:=track_etc`), the path of a "
        'scenario file (`-p scenario:=config/track_etc.yaml`), or the JSON text of '
        '`scenario_to_dict` that `auv-etc run` writes into the params files (rcl cannot read '
        'JSON text given with `-p`: use a params file for it). Required: a node started '
        'without it, or with a preset, file or text that is no valid scenario, stops with '
        'exit 2 and one line naming the parameter and the value.'),
    'recording': (
        'A recorder is part of the graph: every publisher also waits for its subscription '
        'before the node announces itself. `false` for a graph without one.'),
    'vehicle': (
        'The vehicle the node serves: any vehicle for `controller`, a follower for '
        '`follower_guidance` (exit 2 when it is not one); the other nodes ignore it.'),
    'mode': (
        '`lockstep` (default): the step protocol of this package\'s graph, bit for bit the '
        'engine; `free`: acts on each message it receives at the time of its header stamp, '
        'on any plant ({{doc}}`/howto/own_vehicle`); the plant, the controller, the follower '
        'guidance and the leader broadcaster have it, the acoustic channel stops with exit '
        '2. In free mode '
        'every scenario key the node reads is also a parameter of its dotted name '
        '(`gains.k_u`, `actuator_trigger.C`, `offset`, ...; gains and thresholds settable '
        'while it runs).'),
    'scheduling': (
        "Linux scheduling policy of the node's process, every thread: one of {policies}. "
        '`batch` (SCHED_BATCH) keeps a node woken by a message from preempting the one still '
        'publishing its step; no privileges needed.'),
    'recorder_exclude_regex': (
        "The recorder's `exclude_regex` (`auv-etc run --exclude-topics`): on the topics it "
        "matches this node's publishers do not wait for the recorder's subscription."),
    'history_depth': (
        'Free mode: the KEEP_LAST depth of its writers (0, default: each profile\'s own). '
        'Depth is not part of QoS matching; `auv-etc run --free` gives 1000, so that a '
        'recorder that falls behind for a moment still gets every sample.'),
    'lossless_inputs': (
        'Free mode: `true` makes its readers reliable and `history_depth` deep: every '
        'sample is acted on, none dropped for a newer one (`auv-etc run --free`, whose plant '
        'publishes reliably). Default `false`: the odometry best effort, newest first, as a '
        'vehicle wants it.'),
    'announce': (
        'Free mode: publish a status of step -1 once every topic of its plan matched '
        '(`auv-etc run --free`: the plant waits for every announcement before step 0). '
        'Default `false`.'),
}

#: What each declared parameter means: executable -> parameter -> text (``{name}`` fields
#: are filled from the code, :func:`_context`).
MEANINGS = {
    'plant': dict(_LOCKSTEP, **{
        'progress_file': (
            'Path of a JSON file the plant rewrites (every 0.5 s of wall time at most, and '
            'at the end) with the step, the number of steps, dt and its wall times; '
            '`auv-etc run` reads its progress line and its stall detection from it. Empty: '
            'none.'),
        'rate': (
            'Free mode: the real-time factor the plant integrates at, > 0 (default 1): its '
            'clock runs `rate` times the wall\'s, and it publishes `/clock` every step.'),
        'start_delay': (
            'Free mode: seconds it waits, once ready, before step 0 (default 0).'),
        'wait_for_peers': (
            'Free mode: step 0 waits until its topics matched their planned peers and every '
            'node announced itself (`announce`); `auv-etc run --free` sets it. Default '
            '`false`: it starts at once, a simulator that needs no one.'),
        'recorder_max_lag': (
            'Steps the plant may run ahead of the recorder, 0..{qos_depth_1} (0: no bound): '
            'step k + 1 goes out only once `/sim/recorder/status` says the recorder has step '
            'k + 1 - `recorder_max_lag` in the bag, so that a starved recorder slows the run '
            'down instead of losing messages (every writer keeps the last {qos_depth} '
            'samples of its topic for retransmission).'),
    }),
    'controller': dict(_LOCKSTEP, **{
        'time_zero': (
            'Free mode: the stamp (s) that is time zero of the scenario\'s reference '
            'schedule; < 0 (default): the first odometry\'s stamp. Earlier stamps are '
            'dropped.'),
        'wrench_topic': (
            'Free mode: also publish both held inputs as one body wrench (WrenchStamped, '
            '`force.x`, `torque.z`) on every event of either channel on this topic, as a '
            'thruster allocator takes it (uuv_simulator\'s `thruster_manager/input_stamped`). '
            'Empty (default): none.'),
        'wrench_scale': (
            'Free mode: [m11 kg, m33 kg m^2] the wrench multiplies the inputs by: the law\'s '
            'inputs are per unit mass and inertia (m/s^2, rad/s^2).'),
    }),
    'leader_broadcaster': dict(_LOCKSTEP, **{
        'time_zero': (
            'Free mode: the stamp (s) that is time zero of the scenario\'s reference '
            'schedule; < 0 (default): the first stamp. Earlier stamps are '
            'dropped.'),
    }),
    'follower_guidance': dict(_LOCKSTEP, **{
        'time_zero': (
            'Free mode: the stamp (s) that is time zero of the scenario\'s reference '
            'schedule; < 0 (default): the first stamp. Earlier stamps are '
            'dropped.'),
    }),
    'acoustic_channel': dict(_LOCKSTEP, **{
        'time_zero': (
            'Free mode: the stamp (s) that is time zero; < 0 (default): the first '
            'stamp. Earlier stamps are dropped.'),
    }),
    'recorder': {
        'topics': 'Absolute names of the topics to record.',
        'types': (
            'Their types, in the same order (`nav_msgs/msg/Odometry`). Empty: each type is '
            'taken from the graph once a publisher of the topic appears.'),
        'output': 'Bag directory to create (it must not exist, or be empty). Empty: `bag_<unix time>`.',
        'scenario': (
            "The run's scenario as JSON, written into the bag's `auv_etc` metadata record as "
            'soon as the bag opens, so that every bag, even one recovered after a kill, says '
            'which run it holds (`auv-etc report` then needs no `--scenario`).'),
        'exclude_regex': (
            'Topics whose name this regular expression matches anywhere (`re.search`, as '
            '`ros2 bag record --exclude-regex`) are left out: the node does not subscribe to '
            'them (`auv-etc run --exclude-topics`).'),
        'qos_depth': (
            'KEEP_LAST depth of its subscriptions. Depth is not part of QoS matching; a deep '
            'queue keeps every message while the recorder is behind.'),
        'min_publishers': 'Ready once every subscription has matched at least this many publishers.',
        'status_subscribers': '... and its status publisher at least this many subscriptions.',
        'drain_quiet': (
            'On SIGINT or SIGTERM: keep taking messages until none came for this many '
            'seconds (or every publisher has left and a pass found nothing more), then close '
            'the bag.'),
        'drain_max': 'The longest drain, seconds.',
        'chunk_size': 'MCAP chunk size, bytes (zstd; message indexes stay on).',
        'executor': (
            '`poll`: every `poll_period` s take everything queued, then sleep (the recorder '
            'is not on the lockstep\'s critical path, and sleeping spares the thread '
            'wake-ups an executor needs per message); `events` (rclpy\'s EventsExecutor) or '
            '`single` (SingleThreadedExecutor) wake on every message.'),
        'poll_period': 'Seconds between two passes of the `poll` executor.',
        'log_time': (
            '`stamp` (default): each message is logged at its publication step (the '
            'lockstep graph); `receive`: at the time it was received on the node\'s ROS '
            'clock, as rosbag2 logs (`auv-etc run --free`, sim time from the plant\'s '
            '`/clock`); the bag\'s `auv_etc` metadata says which.'),
        'progress_topics': (
            'Topics published once every step, stamped `k * dt`. With them (and `dt` > 0) '
            'the recorder publishes on `/sim/recorder/status`, every `status_period` s, the '
            'last step every one of them has reached in the bag: the plant\'s '
            '`recorder_max_lag` reads it.'),
        'dt': 'The step, seconds (for `progress_topics` and `publication_counters`; 0: none).',
        'status_period': 'Seconds between two progress statuses.',
        'publication_counters': (
            '`<topic> <status topic> <index>` each: a topic stamped with the time of its '
            'data rather than of its publication (an acoustic delivery), and the status '
            'whose `position[index]` counts its messages published up to each step; the '
            'recorder logs the n-th message at the first step that counts n.'),
        'scheduling': (
            'One of {policies}: `idle` runs the whole process under SCHED_IDLE, on the CPU '
            'time the lockstep leaves (safe only with the progress status and '
            '`recorder_max_lag`, as `auv-etc run` gives both); `batch`: SCHED_BATCH.'),
    },
    'discovery_server': {
        'linger': (
            'Once told to stop (SIGINT, SIGTERM, SIGHUP, or its launcher gone), wait this many '
            'seconds at most for every other node to leave, so that the recorder\'s drain '
            'never runs without it.'),
    },
}


class NodeReferenceError(RuntimeError):
    """The code and this generator disagree (names the node and what is missing)."""


# -- the executables and their modules --------------------------------------------------------

def executables() -> dict[str, str]:
    """setup.py's node executables: name -> ``module:function``."""
    from cli_reference import node_executables

    return node_executables()


@functools.lru_cache(maxsize=None)
def _parsed(module_name: str):
    module = importlib.import_module(module_name)
    return module, ast.parse(inspect.getsource(module))


def _class_def(module_name: str, name: str) -> ast.ClassDef:
    for node in _parsed(module_name)[1].body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return node
    raise NodeReferenceError(f'{module_name}: no class {name}')


@dataclass(frozen=True)
class Scope:
    """Code of one executable that may declare parameters or create entities."""

    module: str
    name: str            # class name, or the function's name
    node: ast.AST


def scopes(executable: str) -> list[Scope]:
    """The node classes of the executable's module with their base classes (own packages,
    method resolution order, each once), then the module's functions."""
    from rclpy.node import Node

    module_name = executables()[executable].split(':')[0]
    module, tree = _parsed(module_name)
    out, seen = [], set()
    for item in tree.body:
        if isinstance(item, ast.ClassDef):
            cls = getattr(module, item.name)
            if not (isinstance(cls, type) and issubclass(cls, Node)):
                continue
            for base in cls.__mro__:
                key = (base.__module__, base.__name__)
                if base.__module__.split('.')[0] not in OWN_PACKAGES or key in seen:
                    continue
                seen.add(key)
                out.append(Scope(base.__module__, base.__name__,
                                 _class_def(base.__module__, base.__name__)))
    for item in tree.body:
        if isinstance(item, ast.FunctionDef):
            out.append(Scope(module_name, f'{item.name}()', item))
    return out


def _calls(node: ast.AST, attr: str):
    for call in ast.walk(node):
        if isinstance(call, ast.Call):
            func = call.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name == attr:
                yield call


_READABLE = (ast.Constant, ast.Name, ast.Attribute, ast.BinOp, ast.UnaryOp, ast.List,
             ast.Tuple, ast.operator, ast.unaryop, ast.Load)


def _value(expr: ast.AST, module_name: str):
    """A default written as a literal or from the module's constants (``LINGER``,
    ``4 * 2**20``); nothing is called."""
    try:
        return ast.literal_eval(expr)
    except ValueError:
        pass
    if not all(isinstance(n, _READABLE) for n in ast.walk(expr)):
        raise NodeReferenceError(f'{module_name}: cannot read the default '
                                 f'{ast.unparse(expr)!r} without running code')
    module = _parsed(module_name)[0]
    return eval(compile(ast.Expression(expr), module_name, 'eval'),  # noqa: S307
                {'__builtins__': {}}, vars(module))


# -- parameters -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Declared:
    name: str
    default: object
    scope: str           # where it is declared: class name or function

    @property
    def type(self) -> str:
        return _ros_type(self.default)


def _ros_type(value) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)) and value:
        return _ros_type(value[0]) + '[]'
    raise NodeReferenceError(f'no ROS parameter type for the default {value!r}')


def declared_parameters(executable: str) -> dict[str, Declared]:
    """Every ``declare_parameter(name, default)`` of the executable's code, in order."""
    out: dict[str, Declared] = {}
    for scope in scopes(executable):
        for call in _calls(scope.node, 'declare_parameter'):
            if not call.args or not isinstance(call.args[0], ast.Constant):
                raise NodeReferenceError(f'node {executable}: {scope.name} declares a '
                                         f'parameter whose name is not a literal: '
                                         f'{ast.unparse(call)}')
            name = call.args[0].value
            if len(call.args) > 1:
                default = _value(call.args[1], scope.module)
            else:
                default = next((_value(k.value, scope.module) for k in call.keywords
                                if k.arg == 'value'), None)
            out.setdefault(name, Declared(name, default, scope.name))
    return out


def check_meanings(declared, meanings=None) -> None:
    """Every declared parameter has a meaning and every meaning a declared parameter.

    Parameters
    ----------
    declared : mapping
        Executable -> the names of the parameters its code declares.
    meanings : mapping, optional
        Executable -> parameter -> text (default :data:`MEANINGS`).

    Raises
    ------
    NodeReferenceError
        Naming the node and the parameter.
    """
    meanings = MEANINGS if meanings is None else meanings
    for node, names in declared.items():
        names = list(names)
        described = meanings.get(node, {})
        for name in names:
            if name not in described:
                raise NodeReferenceError(
                    f'node {node}: parameter {name!r} is declared in the code but has no '
                    f'meaning in node_reference.MEANINGS[{node!r}]')
        for name in described:
            if name not in names:
                raise NodeReferenceError(
                    f'node {node}: node_reference.MEANINGS describes parameter {name!r}, '
                    'which the code does not declare')
    for node in meanings:
        if node not in declared:
            raise NodeReferenceError(f'node {node}: node_reference.MEANINGS describes a '
                                     'node that is not an executable of the package')


def _context() -> dict:
    """The figures the texts quote, from the code."""
    from auv_sim import graph_plan
    from auv_sim.graph.ros_env import DISCOVERY_SERVER_ABOVE, SCHEDULING_POLICIES

    return {'policies': ', '.join(f'`{p}`' for p in SCHEDULING_POLICIES),
            'qos_depth': graph_plan.QOS_DEPTH, 'qos_depth_1': graph_plan.QOS_DEPTH - 1,
            'server_above': DISCOVERY_SERVER_ABOVE}


def run_parameters() -> dict[str, dict]:
    """What ``auv-etc run`` passes each executable (its params files: ``node_parameters``
    with the launch plan's ``graph_parameters``, multi-process), for :data:`RUN_SCENARIO`;
    ``<run>`` stands for the run folder."""
    from auv_sim import graph_plan
    from auv_sim.graph import ros_params
    from auv_sim.graph.launch_plan import graph_parameters
    from auv_sim.scenario import load_scenario

    sc = load_scenario(RUN_SCENARIO)
    extra = graph_parameters(sc, bag_dir=Path('<run>/bag'),
                             progress_file=Path('<run>/progress.json'))
    out: dict[str, dict] = {}
    for node in graph_plan.graph_nodes(sc, recording=True):
        params = ros_params.node_parameters(sc, node, True, extra.get(node.name))
        out.setdefault(node.executable, params[node.name]['ros__parameters'])
    return out


# -- topics ---------------------------------------------------------------------------------

def _vehicle_kind(scenario, vehicle) -> str:
    if vehicle.is_follower:
        return 'follower'
    if scenario.is_formation and vehicle.name == scenario.leader.name:
        return 'leader'
    return 'vehicle'


def generic_pattern(scenario, topic: str) -> tuple[str, set[str]]:
    """``topic`` with every vehicle name as ``<vehicle>``, and the kinds of vehicles
    (leader, follower, vehicle) it named."""
    kinds = {v.name: _vehicle_kind(scenario, v) for v in scenario.vehicles}
    segments, named = topic.split('/'), set()
    for i, segment in enumerate(segments):
        for name, kind in kinds.items():
            for suffix in ('', '_controller', '_guidance'):
                if segment == name + suffix:
                    segments[i] = '<vehicle>' + suffix
                    named.add(kind)
    return '/'.join(segments), named


def display_pattern(generic: str, kinds: set[str]) -> str:
    """``<follower>`` when only followers have it, ``<leader>`` when only the leader."""
    if kinds == {'follower'}:
        return generic.replace('<vehicle>', '<follower>')
    if kinds == {'leader'}:
        return generic.replace('<vehicle>', '<leader>')
    return generic


@dataclass
class Topic:
    generic: str
    type: str
    publisher: str                      # executable
    kinds: set = field(default_factory=set)
    presets: set = field(default_factory=set)
    #: reader executable -> (vehicle kinds, presets) of its reads
    readers: dict = field(default_factory=dict)
    in_plan: bool = True

    @property
    def pattern(self) -> str:
        return display_pattern(self.generic, self.kinds)

    def reader_pattern(self, reader: str) -> str:
        return display_pattern(self.generic, self.readers[reader][0] or self.kinds)


def topics() -> tuple[dict[str, Topic], dict[str, set]]:
    """(generic pattern -> :class:`Topic` over :data:`SCENARIOS`, executable -> the presets
    it runs in); the plan's topics, then the recorder's status."""
    from auv_sim import graph_plan
    from auv_sim.graph import plant_node, recorder_node
    from auv_sim.scenario import load_scenario

    rows: dict[str, Topic] = {}
    runs_in: dict[str, set] = {}
    for preset in SCENARIOS:
        sc = load_scenario(preset)
        exe = {n.name: n.executable for n in graph_plan.graph_nodes(sc, recording=True)}
        for name in exe.values():
            runs_in.setdefault(name, set()).add(preset)
        for name, spec in graph_plan.topic_plan(sc, recording=True).items():
            generic, kinds = generic_pattern(sc, name)
            row = rows.setdefault(generic, Topic(generic, spec.type, exe[spec.publisher]))
            if (row.type, row.publisher) != (spec.type, exe[spec.publisher]):
                raise NodeReferenceError(
                    f'{generic}: {spec.type} from {exe[spec.publisher]} in {preset}, '
                    f'{row.type} from {row.publisher} elsewhere')
            row.kinds |= kinds
            row.presets.add(preset)
            for reader in spec.subscribers:
                # the vehicles this reader reads it of: the leader's odometry alone for
                # the broadcaster, every vehicle's for the acoustic channel
                entry = row.readers.setdefault(exe[reader], (set(), set()))
                entry[0].update(kinds)
                entry[1].add(preset)
    # The recorder's status is no topic of the plan: the recorder publishes it and the
    # plant reads it when it bounds its lead (recorder_max_lag)
    if plant_node.RECORDER_STATUS_TOPIC != recorder_node.STATUS_TOPIC:
        raise NodeReferenceError('plant: reads the recorder status on '
                                 f'{plant_node.RECORDER_STATUS_TOPIC}, the recorder '
                                 f'publishes {recorder_node.STATUS_TOPIC}')
    status = Topic(recorder_node.STATUS_TOPIC, graph_plan.STATUS, 'recorder',
                   presets=set(SCENARIOS), in_plan=False)
    status.readers['plant'] = (set(), set())
    rows[status.generic] = status
    return rows, runs_in


def conditional_reads(rows, runs_in) -> set[tuple[str, str]]:
    """(reader, topic pattern) of the reads that happen only in some of the graphs that
    have both the topic and the reader."""
    out = set()
    for row in rows.values():
        for reader, (_kinds, presets) in row.readers.items():
            if not row.in_plan:
                out.add((reader, row.pattern))
            elif presets != row.presets & runs_in.get(reader, set()):
                out.add((reader, row.pattern))
    return out


def _check_notes(rows, runs_in) -> None:
    patterns = {row.pattern for row in rows.values()}
    for pattern in patterns - set(TOPIC_NOTES):
        raise NodeReferenceError(f'topic {pattern}: in the plan, not in TOPIC_NOTES')
    for pattern in set(TOPIC_NOTES) - patterns:
        raise NodeReferenceError(f'topic {pattern}: in TOPIC_NOTES, not in the plan of '
                                 f'{", ".join(SCENARIOS)}')
    found = conditional_reads(rows, runs_in)
    for reader, pattern in found - set(READ_CONDITIONS):
        raise NodeReferenceError(f'node {reader}: reads {pattern} in some graphs only, '
                                 'and READ_CONDITIONS does not say when')
    for reader, pattern in set(READ_CONDITIONS) - found:
        raise NodeReferenceError(f'node {reader}: READ_CONDITIONS has a condition on '
                                 f'{pattern}, which it reads in every graph or not at all')


# -- QoS ------------------------------------------------------------------------------------

@dataclass
class Profile:
    name: str
    qos: object                    # rclpy QoSProfile
    source: str                    # where the code has it
    depth_note: str = ''


def _recorder_qos() -> Profile:
    """The recorder's ``self.qos = QoSProfile(...)``, read from its source: policies by
    name, the depth from its ``declare_parameter`` default."""
    import rclpy.qos

    module_name = 'auv_sim.graph.recorder_node'
    for assign in ast.walk(_class_def(module_name, 'Recorder')):
        if (isinstance(assign, ast.Assign) and ast.unparse(assign.targets[0]) == 'self.qos'
                and isinstance(assign.value, ast.Call)
                and ast.unparse(assign.value.func) == 'QoSProfile'):
            break
    else:
        raise NodeReferenceError('recorder: no self.qos = QoSProfile(...) in Recorder')
    kwargs, note = {}, ''
    for keyword in assign.value.keywords:
        expr = keyword.value
        declares = list(_calls(expr, 'declare_parameter'))
        if declares:
            name = declares[0].args[0].value
            kwargs[keyword.arg] = _value(declares[0].args[1], module_name)
            note = f'parameter `{name}`'
        elif isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name):
            kwargs[keyword.arg] = getattr(getattr(rclpy.qos, expr.value.id), expr.attr)
        else:
            kwargs[keyword.arg] = _value(expr, module_name)
    return Profile('recorder', rclpy.qos.QoSProfile(**kwargs),
                   'the `QoSProfile` of `Recorder`: its subscriptions and its status', note)


def qos_profiles() -> dict[str, Profile]:
    """The profiles the nodes use, by the name the page gives them."""
    from auv_sim.bags.bag import QosProfile
    from auv_sim.graph import free_node, lockstep_node, replay, replay_node

    clock = replay.Playlist.__dataclass_fields__['clock_qos'].default_factory()
    return {
        'graph': Profile('graph', lockstep_node.QOS,
                         '`auv_sim.graph.lockstep_node.QOS`: every topic of the plan, '
                         'both ends'),
        'recorder': _recorder_qos(),
        'replay': Profile('replay', replay_node.to_rclpy_qos(QosProfile()),
                          "a topic's recorded profile when every recorded publisher "
                          'offered the same reliability and durability, else this'),
        'replay /clock': Profile('replay /clock', replay_node.to_rclpy_qos(clock),
                                 '`replay --clock`, unless the bag has a recorded `/clock`'),
        'free: odometry': Profile('free: odometry', free_node.ODOMETRY_QOS,
                                  '`mode: free`: odometry, navigation estimate and sonar '
                                  'in (best effort matches every publisher)'),
        'free: held': Profile('free: held', free_node.HELD_QOS,
                              '`mode: free`: a held value, the thruster commands and the '
                              'leader broadcast, both ends ({doc}`/howto/own_vehicle`)'),
        'free: stream': Profile('free: stream', free_node.STREAM_QOS,
                                '`mode: free`: a follower\'s reference, the navigation '
                                'estimate and the status out'),
    }


def qos_uses(executable: str) -> set[str]:
    """The profiles the executable's entities are created with; every QoS argument must be
    one of :data:`QOS_EXPRESSIONS`."""
    from auv_sim.graph import lockstep_node

    used = set()
    for scope in scopes(executable):
        for attr, position in (('create_publisher', 2), ('create_subscription', 3)):
            for call in _calls(scope.node, attr):
                args = list(call.args) + [k.value for k in call.keywords
                                          if k.arg == 'qos_profile']
                expr = ast.unparse(args[position] if len(call.args) > position else args[-1])
                known = QOS_EXPRESSIONS.get(scope.module, {})
                if expr not in known:
                    raise NodeReferenceError(
                        f'node {executable}: {scope.module} {scope.name} calls {attr} with '
                        f'the QoS {expr!r}, which QOS_EXPRESSIONS does not describe')
                if expr == 'QOS' and vars(_parsed(scope.module)[0])['QOS'] \
                        is not lockstep_node.QOS:
                    raise NodeReferenceError(f'node {executable}: {scope.module}.QOS is not '
                                             'auv_sim.graph.lockstep_node.QOS')
                names = known[expr]
                used.update(names if isinstance(names, tuple) else (names,))
    if not _free_capable(executable):
        used -= set(FREE_PROFILES)
    return used


def _free_capable(executable: str) -> bool:
    """Whether the executable's node class has a free driver (``free_capable``)."""
    import importlib

    module_name, _func = executables()[executable].split(':')
    module = importlib.import_module(module_name)
    return any(getattr(obj, 'free_capable', False) for obj in vars(module).values()
               if isinstance(obj, type) and obj.__module__ == module_name)


def _duration(value) -> str:
    ns = getattr(value, 'nanoseconds', value)
    return 'default' if ns == 0 else f'{ns / 1e9:g} s'


#: The durations of a profile, shown in the table only when one is not the default.
QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def qos_settings(qos) -> dict[str, str]:
    """A profile's settings as the page states them, by attribute name."""
    settings = {'reliability': qos.reliability.name, 'durability': qos.durability.name,
                'history': qos.history.name, 'depth': str(qos.depth),
                'liveliness': qos.liveliness.name}
    settings.update({name: _duration(getattr(qos, name)) for name in QOS_DURATIONS})
    return settings


# -- frames ---------------------------------------------------------------------------------

def _frame_text(expr: ast.AST | str) -> str:
    if isinstance(expr, str):
        return expr
    if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
        return expr.value
    if isinstance(expr, ast.JoinedStr):
        parts = []
        for part in expr.values:
            if isinstance(part, ast.Constant):
                parts.append(part.value)
            else:
                parts.append('<leader>' if 'leader' in ast.unparse(part.value)
                             else '<vehicle>')
        return ''.join(parts)
    raise NodeReferenceError(f'cannot read the frame {ast.unparse(expr)!r}')


#: Modules beside its own whose code builds an executable's messages (the plant's
#: ``/sim/markers``, :mod:`auv_sim.graph.markers`).
FRAME_HELPERS = {'plant': ('auv_sim.graph.markers',)}


def frames(executable: str) -> dict[str, set[tuple]]:
    """Encoder class (or ``'header.frame_id'``) -> the (frame_id, child_frame_id) the
    executable's code gives it: its module and the modules of its base classes, whole,
    and its :data:`FRAME_HELPERS` (the plant's marker builder)."""
    from auv_sim.bags import cdr

    out: dict[str, set[tuple]] = {}
    modules = dict.fromkeys(scope.module for scope in scopes(executable))
    modules.update(dict.fromkeys(FRAME_HELPERS.get(executable, ())))
    for module_name in modules:
        for call in ast.walk(_parsed(module_name)[1]):
            if isinstance(call, ast.Call):
                func = call.func
                name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
                cls = getattr(cdr, name, None)
                if not (name.endswith('Encoder') and isinstance(cls, type)):
                    continue
                signature = inspect.signature(cls)
                bound = signature.bind(*call.args, **{k.arg: k.value for k in call.keywords})
                bound.apply_defaults()
                frame = tuple(_frame_text(bound.arguments[p])
                              for p in ('frame_id', 'child_frame_id') if p in bound.arguments)
                out.setdefault(name, set()).add(frame)
            elif (isinstance(call, ast.Assign) and isinstance(call.targets[0], ast.Attribute)
                  and ast.unparse(call.targets[0]).endswith('.header.frame_id')):
                out.setdefault('header.frame_id', set()).add((_frame_text(call.value),))
    return out


def frame_of(executable: str, msgtype: str) -> tuple | None:
    """(frame_id, [child_frame_id]) of the messages of ``msgtype`` the executable writes;
    None for a message without a header."""
    if msgtype not in ENCODER_OF:
        raise NodeReferenceError(f'{msgtype}: ENCODER_OF does not say how it is written')
    encoder = ENCODER_OF[msgtype]
    if encoder is None:
        return None
    found = frames(executable).get(encoder, set())
    if not found and (executable, msgtype) in BUILT_WITHOUT_FRAME:
        return ('',)                 # the header's default
    if not found:
        raise NodeReferenceError(f'node {executable}: writes {msgtype}, and its code builds '
                                 f'no {encoder} and assigns no header.frame_id')
    if len(found) > 1:
        raise NodeReferenceError(f'node {executable}: {msgtype} written with the frames '
                                 f'{sorted(found)}: which is which?')
    return next(iter(found))


def _frame_cell(frame, pattern: str = '') -> str:
    """The frames as a cell; ``<vehicle>`` named as in the topic's ``pattern``."""
    if frame is None:
        return '(no header)'
    for placeholder in ('<follower>', '<leader>'):
        if placeholder in pattern:
            frame = tuple(f.replace('<vehicle>', placeholder) for f in frame)
    text = f'`{frame[0]}`' if frame[0] else 'empty'
    if len(frame) > 1:
        text += f', child `{frame[1]}`'
    return text


# -- rendering ------------------------------------------------------------------------------

def _code(value) -> str:
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    if isinstance(value, str):
        return f'`{value}`' if value else 'empty'
    if isinstance(value, (list, tuple)):
        items = [v for v in value if v != '']
        return '`[' + ', '.join(repr(v) for v in items) + ']`' if items else 'empty'
    return f'`{value}`'


def _run_value(name: str, value) -> str:
    if name == 'scenario':
        return 'the scenario, as JSON'
    if name == 'vehicle':
        return "the node's vehicle"
    if isinstance(value, list):
        return f'{len(value)} entries for {RUN_SCENARIO}'
    return _code(value)


def render_status_layouts() -> list[str]:
    from auv_sim import graph_plan

    channel = graph_plan.CHANNEL_STATUS_HEAD + tuple(
        f'<follower>.{f}' for f in graph_plan.CHANNEL_STATUS_FOLLOWER)
    layouts = [
        (graph_plan.status_topic(graph_plan.plan_node_name('controller', '<vehicle>')),
         graph_plan.CONTROLLER_STATUS, 'the `*_events` are cumulative counts including '
         'this step; the errors are (49), psi_e wrapped'),
        (graph_plan.status_topic('leader_broadcaster'), graph_plan.BROADCASTER_STATUS,
         '`broadcasts` is cumulative'),
        (graph_plan.status_topic(graph_plan.plan_node_name('guidance', '<follower>')),
         graph_plan.GUIDANCE_STATUS, ''),
        (graph_plan.status_topic(graph_plan.CHANNEL_NODE), channel,
         'cumulative counts; the four `<follower>.*` fields repeat for every follower in '
         'name order'),
        (_recorder_status_topic(), _recorder_status_layout(), ''),
    ]
    lines = ['## Status layouts', '',
             'Every status is a `sensor_msgs/msg/JointState` whose `name[i]` labels '
             '`position[i]`, stamped with its step (`k * dt`); `step` = -1 is the '
             "node's announcement.", '']
    for topic, names, note in layouts:
        lines += [f'`{topic}`', ': `' + ', '.join(names) + '`' + (f'; {note}' if note
                                                                   else ''), '']
    return lines


def _recorder_status_topic() -> str:
    from auv_sim.graph import recorder_node

    return recorder_node.STATUS_TOPIC


def _recorder_status_layout() -> tuple[str, ...]:
    """The ``msg.name = [...]`` the recorder's status is given (one layout)."""
    layouts = set()
    for assign in ast.walk(_parsed('auv_sim.graph.recorder_node')[1]):
        if (isinstance(assign, ast.Assign) and ast.unparse(assign.targets[0]) == 'msg.name'):
            layouts.add(tuple(ast.literal_eval(assign.value)))
    if len(layouts) != 1:
        raise NodeReferenceError(f'recorder: status layouts {sorted(layouts)}')
    return layouts.pop()


def render_qos(profiles, users) -> list[str]:
    settings = {name: qos_settings(profile.qos) for name, profile in profiles.items()}
    columns = ['reliability', 'durability', 'history', 'depth', 'liveliness']
    columns += [d for d in QOS_DURATIONS if any(s[d] != 'default' for s in settings.values())]
    lines = ['## QoS profiles', '',
             'Read from the profile objects of the code. Depth is not part of QoS matching: '
             'any two of these match.', '',
             '| profile | ' + ' | '.join(c.replace('_', ' ') for c in columns) + ' |',
             '| --- |' + ' --- |' * len(columns)]
    for name, setting in settings.items():
        lines.append(f'| {name} | ' + ' | '.join(setting[c] for c in columns) + ' |')
    lines.append('')
    for name, profile in profiles.items():
        who = ', '.join(f'`{exe}`' for exe in users.get(name, ()))
        text = profile.source + (f'; depth: {profile.depth_note}' if profile.depth_note
                                 else '') + (f'. Used by {who}.' if who else '.')
        lines += [f'{name}', f': {text}', '']
    same = [d.replace('_', ' ') for d in QOS_DURATIONS if d not in columns]
    if same:
        lines += [', '.join(same).capitalize() + ': the middleware\'s default (infinite) in '
                  'every profile. `SYSTEM_DEFAULT` liveliness is `AUTOMATIC` in Fast DDS.', '']
    return lines


def _read_when(reader: str, row: Topic) -> str:
    when = TOPIC_NOTES[row.pattern][0]
    condition = READ_CONDITIONS.get((reader, row.pattern))
    return f'{when}; read {condition}' if condition else when


def render_topics(rows, profile_of) -> list[str]:
    lines = ['## Topics', '',
             'Every topic of the plan (`auv_sim.graph_plan.topic_plan`) of the presets '
             + ', '.join(f'`{p}`' for p in SCENARIOS) + ', and the recorder\'s status. '
             '`<vehicle>` is any vehicle, `<follower>` a follower, `<leader>` the leader.', '']
    for row in rows.values():
        frame = frame_of(row.publisher, row.type)
        readers = ', '.join(
            f'`{r}`' + (f' ({READ_CONDITIONS[(r, row.pattern)]})'
                        if (r, row.pattern) in READ_CONDITIONS else '')
            for r in row.readers) or 'none'
        when, what = TOPIC_NOTES[row.pattern]
        frame = ('no header' if frame is None
                 else 'frame_id ' + _frame_cell(frame, row.pattern))
        lines += [f'`{row.pattern}`',
                  f': `{row.type}`, {frame}, QoS '
                  f'[{profile_of[row.publisher]}](#qos-profiles). Published by '
                  f'`{row.publisher}` {when}; read by {readers}. Carries {what}.', '']
    return lines


def _frames_and_qos(frame, pattern: str, profile: str) -> str:
    where = 'no header' if frame is None else 'frame_id ' + _frame_cell(frame, pattern)
    return f'{where}; QoS [{profile}](#qos-profiles).'


def _start_command(executable: str, node_name: str) -> list[str]:
    if executable == 'replay':
        return ['```sh', 'ros2 run auv_etc replay runs/<run>/ --clock --domain-id 42', '```']
    if executable == 'discovery_server':
        # its participant is the server: the profile names it so (ros_env.fastdds_profile)
        return ['```sh', 'FASTRTPS_DEFAULT_PROFILES_FILE=<run>/fastdds_localhost_server.xml \\',
                '    ros2 run auv_etc discovery_server --ros-args -r __node:=discovery_server '
                '-p linger:=0.0', '```']
    lines = ['```sh', f'ros2 run auv_etc {executable} --ros-args -r __node:={node_name} \\',
             f'    --params-file <run>/params/{node_name}.params.yaml']
    if executable == 'recorder':
        lines[-1] += ' \\'
        lines.append('    -p output:=by_hand/bag')
    return lines + ['```']


def _node_names() -> dict[str, str]:
    """Executable -> its node name in a graph (``<vehicle>`` for the vehicle's)."""
    from auv_sim import graph_plan
    from auv_sim.scenario import load_scenario

    out = {}
    for preset in SCENARIOS:
        sc = load_scenario(preset)
        kinds = {v.name: _vehicle_kind(sc, v) for v in sc.vehicles}
        for node in graph_plan.graph_nodes(sc, recording=True):
            name = node.name
            if node.vehicle:
                kind = kinds[node.vehicle]
                name = graph_plan.plan_node_name(node.role, f'<{kind}>')
            if node.executable == 'leader_broadcaster':
                name = node.name
            out.setdefault(node.executable, name)
    return out


def render_node(executable, rows, profile_of, declared, run_params, node_names,
                context) -> list[str]:
    lines = [f'### {executable}', '', WHAT[executable].format(**context), '']
    name = node_names.get(executable, executable)
    if executable in node_names:
        lines += [f'Node name `{name}`. Started by hand with the params file a run wrote '
                  '(`auv-etc run SCENARIO --out <run>` writes `<run>/params/`):', '']
    else:
        lines += ['Started by hand:', '']
    lines += _start_command(executable, name) + ['']
    published = [row for row in rows.values() if row.publisher == executable]
    read = [row for row in rows.values() if executable in row.readers]
    profile = profile_of.get(executable, '')
    if published:
        lines += ['Publishes:', '']
        for row in published:
            lines += [f'`{row.pattern}`',
                      f': `{row.type}`, {TOPIC_NOTES[row.pattern][0]}; '
                      + _frames_and_qos(frame_of(executable, row.type), row.pattern, profile),
                      '']
    if read:
        lines += ['Subscribes:', '']
        for row in read:
            pattern = row.reader_pattern(executable)
            lines += [f'`{pattern}`',
                      f': `{row.type}` from `{row.publisher}`, {_read_when(executable, row)}; '
                      + _frames_and_qos(frame_of(row.publisher, row.type), pattern, profile),
                      '']
    if executable == 'replay':
        from auv_sim.graph import replay

        lines += ['Publishes:', '', 'every topic of the bag',
                  ': its recorded type, frames and bytes, at its log time scaled by `--rate`; '
                  'QoS [replay](#qos-profiles).', '',
                  f'`{replay.CLOCK_TOPIC}`',
                  f': `{replay.CLOCK_TYPE}` with `--clock`, at HZ of wall time; no header; QoS '
                  '[replay /clock](#qos-profiles).', '']
    params = declared.get(executable, {})
    given = run_params.get(executable, {})
    if params:
        lines += ['Parameters:', '']
        for p in params.values():
            passed = (f'; `auv-etc run`: {_run_value(p.name, given[p.name])}'
                      if p.name in given else '')
            lines += [f'`{p.name}` ({p.type}, default {_code(p.default)}, declared by '
                      f'`{p.scope}`{passed})',
                      ': ' + MEANINGS[executable][p.name].format(**context), '']
    return lines


def render() -> dict[str, str]:
    exes = list(executables())
    for missing in set(exes) ^ set(WHAT):
        raise NodeReferenceError(f'node {missing}: in setup.py node_scripts or in '
                                 'node_reference.WHAT, not in both')
    declared = {exe: declared_parameters(exe) for exe in exes}
    check_meanings({exe: list(params) for exe, params in declared.items()})
    run_params = run_parameters()
    for exe, given in run_params.items():
        for name in given:
            if name not in declared[exe]:
                raise NodeReferenceError(f'node {exe}: auv-etc run passes parameter '
                                         f'{name!r}, which the node does not declare')
    rows, runs_in = topics()
    _check_notes(rows, runs_in)
    profiles = qos_profiles()
    users: dict[str, list[str]] = {}
    profile_of = {}
    for exe in exes:
        used = qos_uses(exe)
        for name in sorted(used):
            users.setdefault(name, []).append(exe)
        plain = used - {'replay', 'replay /clock'} - set(FREE_PROFILES)
        if len(plain) > 1:
            raise NodeReferenceError(f'node {exe}: its topics have the QoS profiles '
                                     f'{sorted(plain)}: which is which?')
        if plain:
            profile_of[exe] = plain.pop()
    for row in rows.values():
        for exe in (row.publisher, *row.readers):
            if exe not in profile_of:
                raise NodeReferenceError(f'node {exe}: has {row.pattern} but creates no '
                                         'entity with a QoS of QOS_EXPRESSIONS')
    context = _context()
    node_names = _node_names()
    lines = render_status_layouts() + render_qos(profiles, users)
    lines += render_topics(rows, profile_of)
    lines += ['## Executables', '']
    for exe in exes:
        lines += render_node(exe, rows, profile_of, declared, run_params, node_names,
                             context)
    return {'nodes.md': '\n'.join(lines).rstrip() + '\n'}


if __name__ == '__main__':
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.stdout.write(render()['nodes.md'])
