"""formation_etc as a ROS 2 graph, for machines with a real ROS 2 Jazzy install.

    ros2 launch auv_etc formation_etc.launch.py [scenario:=<preset or file>]

Writes one params file per node from the scenario (auv_sim.ros_params), then starts the
same executables ``auv-etc run`` starts, one process each. The bag goes to
``formation_etc_bag`` in the current folder. ``auv-etc run formation_etc`` does the same
with progress, summary and fault handling; use this file when you want ``ros2 launch``.
Export the project's DDS profile first if you want traffic to stay on this host
(``auv_sim.ros_env``).
"""
import tempfile

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    from auv_sim import ros_params
    from auv_sim.scenario import load_scenario

    scenario = load_scenario(LaunchConfiguration('scenario').perform(context))
    plan = ros_params.topic_plan(scenario, recording=True)
    extra = {'recorder': {'output': LaunchConfiguration('bag').perform(context),
                          'types': [t.type for t in plan.values()]}}
    params = ros_params.write_params_files(scenario, tempfile.mkdtemp(prefix='auv_etc_'),
                                           recording=True, extra=extra)
    return [Node(package='auv_etc', executable=node.executable, name=node.name,
                 parameters=[str(params[node.name])], output='screen')
            for node in ros_params.graph_nodes(scenario, recording=True)]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='formation_etc'),
        DeclareLaunchArgument('bag', default_value='formation_etc_bag'),
        OpaqueFunction(function=_nodes),
    ])
