"""``discovery_server``: the Fast DDS discovery server of a large run.

With SIMPLE discovery every participant announces itself and each of its endpoints to
every other, and a run's start-up grows with the square of its processes (104 of them,
50 followers, never started on 2 CPUs). A run above
:data:`auv_sim.graph.ros_env.DISCOVERY_SERVER_ABOVE` participants therefore starts this
node first: its participant is the run's discovery ``SERVER`` on 127.0.0.1 (its profile
from :func:`auv_sim.graph.ros_env.fastdds_profile` with ``role='server'``, at
:func:`~auv_sim.graph.ros_env.discovery_server_port` of the run's domain), every other
node a ``CLIENT`` of it that tells it of itself and learns from it only the participants
and the endpoints it has topics in common with (Fast DDS discovery server, "Discovery
Server v2"). User data never goes through it: matched writers and readers talk directly.

The node has no topic of its own; it lives while the run does and stops on SIGINT,
SIGTERM or SIGHUP, or when its launcher is gone (:mod:`auv_sim.graph.lifeline`), like
every node of the run, but last: it waits until no other node is left (parameter
``linger``, default :data:`LINGER` s, at most), so that the recorder's drain never runs
without it whoever signals the run (Ctrl-C reaches every process of the group at once;
``ros2 launch`` signals them one after the other, the server last as it started first).
``auv-etc run`` stops it after every other node and gives ``linger:=0``. Exit code 0
when stopped.
"""
from __future__ import annotations

import sys
import time
from typing import NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException

from auv_sim.graph import lifeline
from auv_sim.graph.lockstep_node import BAD_PARAMETERS, StopRequested, exit_process, init_ros

#: Seconds between two looks at the stop flag and the launcher.
POLL_PERIOD = 0.1
#: Seconds it waits, once told to stop, for the other nodes to go.
LINGER = 60.0


def _others(node) -> list[str]:
    """The other nodes of the graph the server still knows."""
    me = node.get_name()
    return [name for name in node.get_node_names() if name != me]


def main(args=None) -> NoReturn:
    """The ``discovery_server`` executable: Fast DDS's discovery server for a large run
    (its participant is the server); once told to stop it waits up to ``linger`` s
    (:data:`LINGER`) for the other nodes to go, then exits."""
    StopRequested.install()
    launcher = lifeline.install()
    init_ros(args)
    node = None
    code = 0
    try:
        # the participant (made with the context) is the server; the node adds nothing
        node = rclpy.create_node('discovery_server')
        linger = float(node.declare_parameter('linger', LINGER).value)
        node.get_logger().info('discovery server up')
        while not StopRequested.flag and not launcher.gone():
            rclpy.spin_once(node, timeout_sec=POLL_PERIOD)
        if launcher.gone(now=True):
            node.get_logger().warning(f'the launcher (pid {launcher.pid}) is gone: stopping')
        deadline = time.monotonic() + linger
        while _others(node) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=POLL_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BAD_PARAMETERS as err:
        print(f'error: {type(err).__name__}: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    exit_process(code)


if __name__ == '__main__':
    main()
