"""A scenario as a ROS 2 graph, for machines with a real ROS 2 Jazzy install.

    ros2 launch auv_etc formation_etc.launch.py [scenario:=<preset or file>]
        [set:='duration=20 dt=0.01'] [out:=<run folder>]
        [localhost_only:=false] [domain_id:=N]

Starts the executables ``auv-etc run`` starts, one process each, with the same
parameters, in a run folder (``runs/<name>-<stamp>/``: bag/, params/, scenario.json).
DDS stays on this host (the project's Fast DDS profile) on a free leased domain unless
``localhost_only:=false`` / ``domain_id:=N``. The launch ends by itself when the plant
has done its last step (every node is stopped, the recorder closes the bag; exit 0); a
node that fails ends it with exit 1. ``auv-etc report <run folder>`` summarises the run.

What is started, with which parameters and environment, and what ends the launch is
decided by :func:`auv_sim.graph.launch_plan.make_plan`; this file only turns it into actions.
"""
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler, SetEnvironmentVariable,
                            UnsetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    'scenario': ('formation_etc', 'preset name or scenario file'),
    'set': ('', "overrides, as auv-etc run --set: 'duration=20 dt=0.01'"),
    'out': ('', 'run folder (default runs/<scenario>-<stamp>)'),
    'localhost_only': ('true', "false: keep the environment's DDS settings"),
    'domain_id': ('', 'ROS_DOMAIN_ID (default: a free one, leased for the launch)'),
}


def _exit_handler(plan, name):
    def on_exit(event, context):
        verdict = plan.on_exit(name, event.returncode, shutting_down=context.is_shutdown)
        if verdict is None:
            return None
        reason, due_to_sigint = verdict
        return [EmitEvent(event=Shutdown(reason=reason, due_to_sigint=due_to_sigint))]
    return on_exit


#: The free-running launch's arguments on top (formation_free.launch.py).
FREE_ARGUMENTS = {
    'rate': ('1.0', "the plant's real-time factor (sim time, /clock)"),
    'params_file': ('', 'a params YAML (<node>: ros__parameters:) over the scenario; '
                        'default: config/ros/formation_free.params.yaml of the package'),
}


def _graph(context, free=False):
    from pathlib import Path

    from auv_sim.graph.launch_plan import make_plan

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    extra_files = []
    if free:
        extra_files = [arg('params_file') or str(
            Path(__file__).resolve().parents[1] / 'config' / 'ros' / 'formation_free.params.yaml')]
    plan = make_plan(arg('scenario'), overrides=arg('set'), out=arg('out'),
                     localhost_only=arg('localhost_only'), domain_id=arg('domain_id'),
                     free='true' if free else 'false', rate=arg('rate') if free else '1.0')
    actions = [SetEnvironmentVariable(k, v) for k, v in plan.set_env.items()]
    actions += [UnsetEnvironmentVariable(k) for k in plan.unset_env]
    for n in plan.nodes:
        extra = {'additional_env': dict(n.additional_env)} if n.additional_env else {}
        node = Node(package='auv_etc', executable=n.executable, name=n.name,
                    parameters=[str(n.params_file), *extra_files], output='screen',
                    sigterm_timeout=str(n.sigterm_timeout), **extra)
        # the handlers hold the plan, and with it the domain lease, until the launch ends
        actions += [node, RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=_exit_handler(plan, n.name)))]
    return actions


def launch_description(*, free=False):
    """The launch of the graph: lockstep, or free-running (formation_free.launch.py)."""
    arguments = {**ARGUMENTS, **(FREE_ARGUMENTS if free else {})}
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in arguments.items()]
        + [OpaqueFunction(function=_graph, kwargs={'free': free})])


def generate_launch_description():
    return launch_description()
