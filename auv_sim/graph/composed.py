"""Every node of a run in one process, on one executor (``auv-etc run --composed``).

    python -m auv_sim.graph.composed [--free] --ros-args --params-file plant.params.yaml ...

With ``--free`` (``auv-etc run --free --composed``) the process holds the computing
nodes whose params files it is given (controllers, broadcaster, guidance, channel), in
free mode, on one :class:`~auv_sim.graph.free_node.FreeSpinner`; the plant, which keeps
real time on its own clock, and the recorder run as processes of their own.

The params files are the ones the launcher writes for the separate processes (one
``<node>: ros__parameters:`` section each); every node is created with its own name, so
each picks its own section. One :class:`~auv_sim.graph.lockstep_node.FastSpinner` serves all
subscriptions of all nodes. When the plant has done step N, every node flushes (waits for
the recorder's acknowledgements), the recorder drains what is still queued and closes the
bag. The DDS traffic is the same as between processes (rclpy has no intra-process path);
what composition saves is the context switches and the per-process Python overhead.
"""
from __future__ import annotations

import sys
import time

import rclpy
import rclpy.signals
from rclpy.executors import ExternalShutdownException


def _computing_node(role: str, name: str):
    """The node of a computing ``role`` (controller, broadcaster, guidance, channel)."""
    from auv_control.controller_node import ControllerNode
    from auv_formation.broadcaster_node import BroadcasterNode
    from auv_formation.guidance_node import GuidanceNode
    from auv_sim.graph.acoustic_channel_node import AcousticChannelNode

    return {'controller': ControllerNode, 'broadcaster': BroadcasterNode,
            'guidance': GuidanceNode, 'channel': AcousticChannelNode}[role](name)


def build_nodes(node_args):
    """Create every node whose section the params files hold; plant last."""
    from auv_sim import graph_plan
    from auv_sim.graph.plant_node import PlantNode
    from auv_sim.graph.recorder_node import Recorder

    # The plant knows the scenario once it is built; build it first to learn the graph.
    plant = PlantNode('plant')
    nodes = []
    recorder = None
    for node in graph_plan.graph_nodes(plant.scenario, recording=plant.recording):
        if node.role == 'recorder':
            recorder = Recorder()
            nodes.append(recorder)
        elif node.role != 'plant':
            nodes.append(_computing_node(node.role, node.name))
    nodes.append(plant)
    return plant, recorder, nodes


def params_sections(argv) -> dict[str, dict]:
    """Node name -> its ``ros__parameters`` for every ``--params-file`` of ``argv``."""
    import yaml

    out = {}
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            with open(argv[i + 1]) as f:
                for name, section in (yaml.safe_load(f) or {}).items():
                    out[name.lstrip('/')] = section.get('ros__parameters', {})
    return out


def build_free_nodes(argv):
    """The computing nodes whose sections the params files hold, in the graph's order."""
    from auv_sim import graph_plan
    from auv_sim.graph.ros_params import GraphConfigError, scenario_parameter

    sections = params_sections(argv)
    if not sections:
        raise GraphConfigError('composed --free: no --params-file given')
    first = next(iter(sections))
    scenario = scenario_parameter(sections[first].get('scenario', ''), first)
    wanted = [n for n in graph_plan.graph_nodes(scenario, recording=True)
              if n.name in sections]
    unknown = set(sections) - {n.name for n in wanted}
    if unknown or any(n.role in ('plant', 'recorder') for n in wanted):
        raise GraphConfigError(f'composed --free: computing nodes only, got '
                               f'{sorted(sections)}')
    return [_computing_node(n.role, n.name) for n in wanted]


def main_free(args) -> int:
    """The computing nodes of a free run in this one process (``auv-etc run --free
    --composed``), until SIGINT or the launcher's end
    (:func:`auv_sim.graph.lockstep_node.run_nodes`, as each node's executable)."""
    from auv_sim.graph.lockstep_node import run_nodes

    return run_nodes(lambda: build_free_nodes(args), args)


def main(args=None) -> int:
    """Every node of the run in this one process on one executor (``auv-etc run
    --composed``); returns the exit code as the nodes' executables would."""
    from auv_sim.graph.lockstep_node import FastSpinner, StopRequested, startup_poll

    from auv_sim.graph import lifeline

    if args is not None and '--free' in args[:args.index('--ros-args')
                                              if '--ros-args' in args else len(args)]:
        return main_free(args)

    StopRequested.install()
    launcher = lifeline.install()
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes = []
    recorder = None
    code = 0
    try:
        plant, recorder, nodes = build_nodes(args)
        for node in nodes:
            # one process wakes for them all: no share of the graph's wake-ups to keep
            # small (each node sized its own look for one process per node)
            node.startup_poll = startup_poll(1)
        if recorder is not None:
            # the spinner calls poll() and reads announced/finished on every node
            recorder.poll = lambda: None
            recorder.announced = True
            recorder.finished = False
            # never woken for the recorder's own messages while the steps run: every
            # wake-up of the others drains its subscriptions too
            recorder.wait_for = lambda: []
        FastSpinner(nodes, until=lambda: plant.finished, launcher=launcher).spin()
        for node in nodes:
            if node is not recorder and getattr(node, 'steps_done', False):
                node.flush()
        if recorder is not None:
            # drain: take what is queued until nothing came for 0.3 s
            quiet = time.perf_counter()
            last = recorder.bag.message_count

            def drained():
                nonlocal quiet, last
                now = time.perf_counter()
                if recorder.bag.message_count != last:
                    last, quiet = recorder.bag.message_count, now
                return now - quiet > 0.3
            recorder.wait_for = lambda: None
            FastSpinner([recorder], until=drained).spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        if recorder is not None:
            recorder.close_bag()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    from auv_sim.graph.lockstep_node import exit_process

    exit_process(main(sys.argv))
