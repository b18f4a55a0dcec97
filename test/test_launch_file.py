"""``launch/formation_etc.launch.py`` without a ROS install (launch is not on PyPI), and
the plan it translates (:mod:`auv_sim.graph.launch_plan`).

The file is loaded with stand-in ``launch`` / ``launch_ros`` modules that only record the
actions it constructs. Their class names, import paths and constructor signatures are
those of the jazzy sources (ros2/launch 3.4.3, ros2/launch_ros 0.26.6):
``launch/launch/launch_description.py``, ``launch/launch/actions/{declare_launch_argument,
opaque_function,set_environment_variable,unset_environment_variable,emit_event,
register_event_handler}.py``, ``launch/launch/event_handlers/on_process_exit.py``,
``launch/launch/events/shutdown.py``, ``launch/launch/substitutions/launch_configuration.py``,
``launch/launch/actions/execute_process.py`` + ``execute_local.py`` (the keyword arguments a
Node forwards) and ``launch_ros/launch_ros/actions/node.py``; a wrong name or keyword fails
here as it would under ``ros2 launch``.

The end of a run is then played with the real node processes, as launch runs them
(``execute_local.py``): every node a child process started from the recorded Node and
environment actions, the plant's OnProcessExit handler called with its exit code; on
Shutdown every process still running gets SIGINT, in reverse start order (``__on_shutdown``
-> ``_shutdown_process``; see ``_run_as_launch_does``), SIGTERM after its ``sigterm_timeout`` and SIGKILL
``sigkill_timeout`` (5 s) later (``__get_shutdown_timer_actions``).
"""
from __future__ import annotations

import fcntl
import importlib.util
import inspect
import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

from rosproc import REPO, group_members

LAUNCH_FILE = REPO / 'launch' / 'formation_etc.launch.py'


# --------------------------------------------------------------------- stand-in modules

class _Recorded:
    """An action or event: keeps the arguments it was built with."""

    def __repr__(self):
        return f'{type(self).__name__}({self.__dict__})'


class LaunchDescription(_Recorded):
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument(_Recorded):
    def __init__(self, name, *, default_value=None, description=None, choices=None,
                 **kwargs):
        self.name, self.default_value = name, default_value


class OpaqueFunction(_Recorded):
    def __init__(self, *, function, args=None, kwargs=None, **left_over_kwargs):
        self.function, self.args, self.kwargs = function, list(args or []), dict(kwargs or {})


class SetEnvironmentVariable(_Recorded):
    def __init__(self, name, value, **kwargs):
        self.name, self.value = name, value


class UnsetEnvironmentVariable(_Recorded):
    def __init__(self, name, **kwargs):
        self.name = name


class EmitEvent(_Recorded):
    def __init__(self, *, event, **kwargs):
        self.event = event


class RegisterEventHandler(_Recorded):
    def __init__(self, event_handler, **kwargs):
        self.event_handler = event_handler


class OnProcessExit(_Recorded):
    def __init__(self, *, target_action=None, on_exit, **kwargs):
        self.target_action, self.on_exit = target_action, on_exit


class Shutdown(_Recorded):
    def __init__(self, *, reason='reason not given', due_to_sigint=False):
        self.reason, self.due_to_sigint = reason, due_to_sigint


class LaunchConfiguration(_Recorded):
    def __init__(self, variable_name, *, default=None):
        self.variable_name, self.default = variable_name, default

    def perform(self, context):
        # launch_configuration.py: the configuration, else the default, else an error
        if self.variable_name not in context.launch_configurations:
            if self.default is None:
                raise KeyError(f"launch configuration '{self.variable_name}' does not exist")
            return str(self.default)
        return context.launch_configurations[self.variable_name]


#: keyword arguments ExecuteProcess / ExecuteLocal take (execute_process.py,
#: execute_local.py), which launch_ros' Node forwards through **kwargs
_EXECUTE_KWARGS = {'prefix', 'name', 'cwd', 'env', 'additional_env', 'shell',
                   'sigterm_timeout', 'sigkill_timeout', 'emulate_tty', 'output',
                   'output_format', 'cached_output', 'log_cmd', 'on_exit', 'respawn',
                   'respawn_delay', 'respawn_max_retries'}


class Node(_Recorded):
    def __init__(self, *, executable, package=None, name=None, namespace=None,
                 exec_name=None, parameters=None, remappings=None, ros_arguments=None,
                 arguments=None, **kwargs):
        unknown = set(kwargs) - _EXECUTE_KWARGS
        if unknown:
            raise TypeError(f'Node: unexpected keyword arguments {sorted(unknown)}')
        if parameters is not None and not isinstance(parameters, list):
            raise TypeError('Node: parameters must be a list')   # ensure_argument_type
        self.executable, self.package, self.name = executable, package, name
        self.parameters, self.kwargs = parameters, kwargs

    def cmd(self) -> list[str]:
        """The command node.py builds (executable from the package; here the console
        script of this venv, what ``<prefix>/lib/auv_etc/<exe>`` is in a colcon install)."""
        cmd = [str(Path(sys.executable).with_name(self.executable)), '--ros-args',
               '-r', f'__node:={self.name}']
        for p in self.parameters:
            cmd += ['--params-file', p]
        return cmd


def _stand_in_modules() -> dict[str, types.ModuleType]:
    mods = {}

    def module(name, **items):
        m = types.ModuleType(name)
        m.__dict__.update(items)
        mods[name] = m
        return m

    module('launch', LaunchDescription=LaunchDescription)
    module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument,
           OpaqueFunction=OpaqueFunction, SetEnvironmentVariable=SetEnvironmentVariable,
           UnsetEnvironmentVariable=UnsetEnvironmentVariable, EmitEvent=EmitEvent,
           RegisterEventHandler=RegisterEventHandler)
    module('launch.event_handlers', OnProcessExit=OnProcessExit)
    module('launch.events', Shutdown=Shutdown)
    module('launch.substitutions', LaunchConfiguration=LaunchConfiguration)
    module('launch_ros')
    module('launch_ros.actions', Node=Node)
    return mods


class Context:
    """What the launch file reads of a LaunchContext: launch_configurations, is_shutdown."""

    def __init__(self, configurations):
        self.launch_configurations = dict(configurations)
        self.is_shutdown = False


def load_launch(monkeypatch, launch_file=LAUNCH_FILE, **arguments):
    """generate_launch_description() of the file, its OpaqueFunction run in a context
    holding the declared defaults overridden by ``arguments`` (``ros2 launch ... k:=v``).
    Returns (description, actions of the OpaqueFunction, context)."""
    for name, mod in _stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(Path(launch_file).stem.replace('.', '_'),
                                                  launch_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription)
    declared = {a.name: a.default_value for a in description.entities
                if isinstance(a, DeclareLaunchArgument)}
    unknown = set(arguments) - set(declared)
    assert not unknown, f'not declared by the launch file: {unknown}'
    context = Context({**declared, **arguments})
    opaque = [a for a in description.entities if isinstance(a, OpaqueFunction)]
    assert len(opaque) == 1
    actions = opaque[0].function(context, *opaque[0].args, **opaque[0].kwargs)
    return description, actions, context


def _lock_held(domain_id: int) -> bool:
    from auv_sim.graph import ros_env

    with open(ros_env._LOCK_DIR / f'{domain_id}.lock', 'w') as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def _split(actions):
    nodes = [a for a in actions if isinstance(a, Node)]
    handlers = [a for a in actions if isinstance(a, RegisterEventHandler)]
    env = {a.name: a.value for a in actions if isinstance(a, SetEnvironmentVariable)}
    unset = [a.name for a in actions if isinstance(a, UnsetEnvironmentVariable)]
    return nodes, handlers, env, unset


# --------------------------------------------------------------------- structure

def test_stand_ins_match_the_real_signatures():
    """The stand-ins' keyword-only / positional shape, as in the jazzy sources."""
    def kwonly(cls):
        return [p.name for p in inspect.signature(cls).parameters.values()
                if p.kind is p.KEYWORD_ONLY]
    assert kwonly(OnProcessExit) == ['target_action', 'on_exit']
    assert kwonly(EmitEvent) == ['event']
    assert kwonly(Shutdown) == ['reason', 'due_to_sigint']
    assert kwonly(OpaqueFunction) == ['function', 'args', 'kwargs']
    assert 'executable' in kwonly(Node) and 'parameters' in kwonly(Node)


def test_every_node_the_env_and_the_exit_handlers(monkeypatch, tmp_path):
    from auv_sim.graph import ros_params
    from auv_sim import graph_plan
    from auv_sim.graph.launcher import RECORDER_MAX_LAG, RECORDER_STOP_TIMEOUT, STOP_TIMEOUT
    from auv_sim.graph.ros_env import AUTO_DOMAIN_RANGE, fastdds_profile
    from auv_sim.scenario import load_scenario

    monkeypatch.setenv('ROS_LOCALHOST_ONLY', '1')      # ros_environment drops it
    run = tmp_path / 'run'
    description, actions, context = load_launch(monkeypatch, out=str(run),
                                                set='duration=2')
    nodes, handlers, env, unset = _split(actions)
    scenario = load_scenario('formation_etc', ['duration=2'])
    expected = graph_plan.graph_nodes(scenario, recording=True)
    assert [(n.name, n.executable) for n in nodes] == [(g.name, g.executable)
                                                       for g in expected]
    for n in nodes:
        assert n.package == 'auv_etc' and n.kwargs['output'] == 'screen'
        assert n.parameters == [str(run / 'params' / f'{n.name}.params.yaml')]
        assert Path(n.parameters[0]).is_file()
        assert float(n.kwargs['sigterm_timeout']) == (
            RECORDER_STOP_TIMEOUT if n.name == 'recorder' else STOP_TIMEOUT)
    # env: the localhost-only profile and a leased free domain, set before any node
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(fastdds_profile())
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == str(fastdds_profile())
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    domain = int(env['ROS_DOMAIN_ID'])
    assert domain in AUTO_DOMAIN_RANGE and _lock_held(domain)
    assert 'ROS_LOCALHOST_ONLY' in unset
    first_node = min(actions.index(n) for n in nodes)
    assert all(actions.index(a) < first_node for a in actions
               if isinstance(a, (SetEnvironmentVariable, UnsetEnvironmentVariable)))
    # one OnProcessExit per node, on that node
    assert [h.event_handler.target_action for h in handlers] == nodes
    # the parameters that keep the bag complete, and the scenario for its metadata
    import yaml

    def params(name):
        return yaml.safe_load((run / 'params' / f'{name}.params.yaml').read_text())[
            name]['ros__parameters']
    rec = params('recorder')
    assert json.loads(rec['scenario']) == json.loads(ros_params.scenario_json(scenario))
    assert rec['output'] == str(run / 'bag') and rec['dt'] == scenario.dt
    assert rec['progress_topics'] and all(t.startswith('/sim/') for t in rec['progress_topics'])
    assert params('plant')['recorder_max_lag'] == RECORDER_MAX_LAG
    assert json.loads((run / 'scenario.json').read_text())['duration'] == 2.0

    # the plant's handler: exit 0 -> Shutdown; the others' exits during that shutdown
    # are ignored, before it they are faults (ros2 launch exits 1 on the exception)
    from auv_sim.graph.launch_plan import LaunchFault

    by_name = {h.event_handler.target_action.name: h.event_handler.on_exit for h in handlers}
    emitted = by_name['plant'](types.SimpleNamespace(returncode=0), context)
    assert len(emitted) == 1 and isinstance(emitted[0], EmitEvent)
    assert isinstance(emitted[0].event, Shutdown) and not emitted[0].event.due_to_sigint
    assert 'plant finished step 200' in emitted[0].event.reason
    # Ctrl-C reaches every node of the terminal's group at once; one that exits before
    # launch handled its own SIGINT ends the launch as a SIGINT shutdown (no 2nd SIGINT)
    for code in (130, -signal.SIGINT):
        emitted = by_name['follower_1_controller'](types.SimpleNamespace(returncode=code),
                                                   context)
        assert emitted[0].event.due_to_sigint and 'stopped by SIGINT' in emitted[0].event.reason
    with pytest.raises(LaunchFault, match='node recorder exited with code 0 before plant'):
        by_name['recorder'](types.SimpleNamespace(returncode=0), context)
    with pytest.raises(LaunchFault, match='node plant exited with code 2'):
        by_name['plant'](types.SimpleNamespace(returncode=2), context)
    context.is_shutdown = True
    assert by_name['recorder'](types.SimpleNamespace(returncode=0), context) is None


def test_opt_out_of_the_profile_and_the_leased_domain(monkeypatch, tmp_path):
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    _, actions, _ = load_launch(monkeypatch, out=str(tmp_path / 'run'),
                                localhost_only='false', domain_id='7')
    _, _, env, unset = _split(actions)
    assert env == {'ROS_DOMAIN_ID': '7'} and unset == []


@pytest.mark.parametrize('argument, value, needle', [
    ('localhost_only', 'maybe', "localhost_only:='maybe'"),
    ('domain_id', '300', "domain_id:='300': must be in 0..232"),
    ('domain_id', 'x', "domain_id:='x'"),
    ('scenario', 'no_such_preset', 'no_such_preset'),
])
def test_bad_arguments_fail_before_any_node(monkeypatch, tmp_path, argument, value, needle):
    from auv_sim.validation import AuvEtcError

    with pytest.raises(AuvEtcError, match=None) as err:
        load_launch(monkeypatch, out=str(tmp_path / 'run'), **{argument: value})
    assert needle in str(err.value)
    assert not (tmp_path / 'run' / 'bag').exists()


def test_environment_changes_turn_the_environment_into_ros_environment():
    from auv_sim.graph.launch_plan import environment_changes
    from auv_sim.graph.ros_env import ros_environment

    base = {'PATH': '/bin', 'ROS_LOCALHOST_ONLY': '1', 'ROS_STATIC_PEERS': 'h',
            'ROS_DOMAIN_ID': '0', 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    set_env, unset = environment_changes(123, localhost_only=True, base=base)
    result = {k: v for k, v in base.items() if k not in unset}
    result.update(set_env)
    assert result == ros_environment(123, base)
    assert unset == ['ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS'] and 'PATH' not in set_env


# --------------------------------------------------------------------- the end of a run

def _run_as_launch_does(nodes, handlers, env, unset, context, log_dir, timeout=180):
    """Start every node, wait for the first exit, call its OnProcessExit handler; on
    Shutdown: SIGINT to every running process in reverse start order, SIGTERM after its
    sigterm_timeout, SIGKILL 5 s later (execute_local.py). The order is launch's: each
    process's Shutdown handler was registered with ``appendleft``
    (``launch_context.py`` ``register_event_handler``) and ``launch_service.py``
    ``__process_event`` calls them front to back; the real launch queues each SIGINT as
    an event of its own (``__get_sigint_event``), about 10 s for formation_50's 104 on
    2 cores, where this sends them back to back. Returns (codes, reason)."""
    child_env = {k: v for k, v in os.environ.items() if k not in unset}
    child_env.update(env)
    child_env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO)] + [p for p in child_env.get('PYTHONPATH', '').split(os.pathsep) if p])
    log_dir.mkdir(parents=True, exist_ok=True)
    on_exit = {h.event_handler.target_action.name: h.event_handler.on_exit for h in handlers}
    procs = {}
    try:
        for n in nodes:
            with open(log_dir / f'{n.name}.log', 'wb') as log:
                procs[n.name] = subprocess.Popen(
                    n.cmd(), env=child_env, stdout=log, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + timeout
        first = None
        while first is None:
            assert time.monotonic() < deadline, 'no node exited within the timeout'
            first = next((name for name, p in procs.items() if p.poll() is not None), None)
            time.sleep(0.05)
        emitted = on_exit[first](types.SimpleNamespace(returncode=procs[first].returncode),
                                 context)
        assert emitted and isinstance(emitted[0].event, Shutdown), emitted
        context.is_shutdown = True
        running = [n for n in reversed(nodes) if procs[n.name].poll() is None]
        for n in running:
            procs[n.name].send_signal(signal.SIGINT)
        t0 = time.monotonic()
        escalated = []
        for n in running:
            term_at = t0 + float(n.kwargs['sigterm_timeout'])
            try:
                procs[n.name].wait(max(0.0, term_at - time.monotonic()))
            except subprocess.TimeoutExpired:
                escalated.append(n.name)
                procs[n.name].send_signal(signal.SIGTERM)
                try:
                    procs[n.name].wait(5.0)
                except subprocess.TimeoutExpired:
                    procs[n.name].kill()
                    procs[n.name].wait()
            assert on_exit[n.name](types.SimpleNamespace(returncode=procs[n.name].returncode),
                                   context) is None
        assert not escalated, f'needed SIGTERM: {escalated}\n' + '\n'.join(
            f'--- {name}.log:\n' + (log_dir / f'{name}.log').read_text(errors='replace')[-3000:]
            for name in escalated)
        return {name: p.returncode for name, p in procs.items()}, emitted[0].event.reason
    finally:
        for p in procs.values():
            left = group_members(p.pid)
            if p.poll() is None or left:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_the_launch_ends_when_the_plant_exits_and_the_bag_is_complete(monkeypatch, tmp_path):
    from auv_sim.bags.bag import open_bag

    run = tmp_path / 'run'
    _, actions, context = load_launch(monkeypatch, out=str(run), set='duration=3')
    nodes, handlers, env, unset = _split(actions)
    codes, reason = _run_as_launch_does(nodes, handlers, env, unset, context,
                                        tmp_path / 'logs')
    assert codes == {n.name: 0 for n in nodes}, codes
    assert reason.startswith('plant finished step 300')
    with open_bag(run / 'bag') as bag:
        assert bag.complete
        counts = bag.counts()
    # every step's topics (the markers come every markers_period)
    per_step = [t for t in counts if t.endswith('/odom') or (
        t.startswith('/sim/') and t not in ('/sim/recorder/status', '/sim/markers'))]
    assert per_step and all(counts[t] >= 301 for t in per_step), counts
    # the bag says which run it holds: summarised from the bag alone, no scenario.json
    (run / 'scenario.json').unlink()
    proc = subprocess.run([str(Path(sys.executable).with_name('auv-etc')), 'report',
                           str(run), '--json'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d['steps'] == 300 and d['bag']['complete'] and not d['notes'], d['notes']
    assert d['bag']['topics']['/leader/odom']['messages'] == 301


def test_a_large_graph_gets_the_discovery_server_first(monkeypatch, tmp_path):
    """Issue 19.2: above 32 processes the launch starts the run's discovery server first,
    with its own profile (additional_env), and every node is its client, as auv-etc run
    does."""
    from auv_sim.graph.launcher import RECORDER_STOP_TIMEOUT, STOP_TIMEOUT
    from auv_sim.graph.ros_env import discovery_server_port

    run = tmp_path / 'run'
    _, actions, _ = load_launch(monkeypatch, scenario='formation_50', out=str(run),
                                set='duration=0.1')
    nodes, handlers, env, _ = _split(actions)
    assert len(nodes) == 105 and nodes[0].name == nodes[0].executable == 'discovery_server'
    assert [h.event_handler.target_action for h in handlers] == nodes
    server, client = run / 'fastdds_localhost_server.xml', run / 'fastdds_localhost_client.xml'
    assert nodes[0].kwargs['additional_env'] == {
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(server),
        'FASTDDS_DEFAULT_PROFILES_FILE': str(server)}
    assert float(nodes[0].kwargs['sigterm_timeout']) == RECORDER_STOP_TIMEOUT + STOP_TIMEOUT
    assert all('additional_env' not in n.kwargs for n in nodes[1:])
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(client)
    port = str(discovery_server_port(int(env['ROS_DOMAIN_ID'])))
    assert f'<port>{port}</port>' in server.read_text()
    assert f'<port>{port}</port>' in client.read_text()
    assert Path(nodes[0].parameters[0]).is_file()
