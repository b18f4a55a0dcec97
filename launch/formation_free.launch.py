"""The formation free-running, for machines with a real ROS 2 Jazzy install.

    ros2 launch auv_etc formation_free.launch.py [scenario:=<preset or file>]
        [set:='duration=60'] [rate:=4.0] [params_file:=<params YAML>] [out:=<run folder>]
        [localhost_only:=false] [domain_id:=N]

What ``auv-etc run SCENARIO --free --rate R`` runs: every node ``mode: free``, the plant
at ``rate`` times real time publishing ``/clock``, the recorder logging receive time.
``params_file`` is a params YAML in ROS's format (``<node>: ros__parameters:``) given to
every node after its own file, so that its values win: the gains and trigger thresholds
of each node by their scenario keys' dotted names (``gains.k_u``,
``actuator_trigger.C``, ``communication_trigger.A``, ``formation.los.k_D1``, ...);
default: ``config/ros/formation_free.params.yaml`` of the package.

Everything else is ``formation_etc.launch.py``'s (:func:`launch_description` there).
"""
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    'auv_etc_formation_etc_launch', Path(__file__).with_name('formation_etc.launch.py'))
_lockstep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_lockstep)


def generate_launch_description():
    return _lockstep.launch_description(free=True)
