"""What one message between two processes costs on this machine: the floor under the graph.

Two processes with the project's localhost-only Fast DDS profile on a leased domain, the
same QoS, raw CDR and wait-set loop as the graph's nodes: ``ping`` publishes a
sensor_msgs/JointState (the status layout of a controller), ``echo`` sends it back, and
ping waits for it before the next one, like the lockstep. Prints the wall time of a
round trip (two hops) and the CPU time both processes spend on it, for the default
scheduling and for SCHED_BATCH (what the launcher gives the nodes).

Usage: ``python bench/bench_dds_hop.py [--round-trips 5000]``.

A step of formation_etc needs a chain of three hops (plant -> guidance -> controller ->
plant), 20 messages and 42 deliveries; compare its CPU time per step
(``bench/bench_graph.py``) with 42 x the CPU time of one hop here.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _loop(role: str, round_trips: int, scheduling: str) -> None:
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from sensor_msgs.msg import JointState

    from auv_sim.bags import cdr

    from auv_sim import graph_plan
    from auv_sim.graph.lockstep_node import QOS
    from auv_sim.graph.ros_env import set_process_scheduling

    rclpy.init()
    node = rclpy.create_node(f'hop_{role}')
    set_process_scheduling(scheduling)
    out_topic, in_topic = ('/hop/ping', '/hop/pong') if role == 'ping' else ('/hop/pong',
                                                                              '/hop/ping')
    pub = node.create_publisher(JointState, out_topic, QOS)
    sub = node.create_subscription(JointState, in_topic, lambda _m: None, QOS, raw=True)
    wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
    take = sub.handle.take_message
    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
        time.sleep(0.01)
    time.sleep(0.2)
    enc = cdr.JointStateEncoder(graph_plan.CONTROLLER_STATUS)
    values = [0.0] * len(graph_plan.CONTROLLER_STATUS)
    t0 = c0 = None
    for k in range(round_trips + 100):
        if k == 100:     # warm-up done
            t0, c0 = time.perf_counter(), os.times()
        if role == 'ping':
            values[0] = float(k)
            pub.publish(enc.pack(*divmod(k, 1000), values))
        while True:
            got = take(JointState, True)
            if got is not None:
                break
            wait_set.clear_entities()
            wait_set.add_subscription(sub.handle)
            wait_set.wait(1_000_000_000)
        if role == 'echo':
            pub.publish(got[0])
    wall = time.perf_counter() - t0
    cpu = sum(os.times()[:2]) - sum(c0[:2])
    print(f'{wall} {cpu}', flush=True)
    pub.wait_for_all_acked()


def _measure(round_trips: int, scheduling: str, env: dict) -> tuple[float, float]:
    """(wall s, CPU s of both processes) of ``round_trips`` round trips after warm-up."""
    argv = [sys.executable, __file__, '--round-trips', str(round_trips), '--scheduling',
            scheduling, '--role']
    echo = subprocess.Popen(argv + ['echo'], env=env, stdout=subprocess.PIPE, text=True)
    try:
        ping = subprocess.run(argv + ['ping'], env=env, capture_output=True, text=True,
                              check=True, timeout=600)
        echo_out, _ = echo.communicate(timeout=60)
    finally:
        if echo.poll() is None:
            echo.kill()
    wall, ping_cpu = (float(v) for v in ping.stdout.split()[-2:])
    _, echo_cpu = (float(v) for v in echo_out.split()[-2:])
    return wall, ping_cpu + echo_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--round-trips', type=int, default=5000)
    ap.add_argument('--role', choices=('ping', 'echo'), help=argparse.SUPPRESS)
    ap.add_argument('--scheduling', default='normal', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        _loop(args.role, args.round_trips, args.scheduling)
        return
    from auv_sim.graph.ros_env import lease_domain, ros_environment

    with lease_domain() as lease:
        env = ros_environment(lease.domain_id)
        env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])
        print(f'two processes, {args.round_trips} round trips of a JointState '
              '(controller status layout), localhost-only Fast DDS profile')
        print('| scheduling | round trip us | one hop us | CPU us per hop (both processes) |')
        print('|---|---|---|---|')
        for scheduling in ('normal', 'batch'):
            wall, cpu = _measure(args.round_trips, scheduling, env)
            hops = 2 * args.round_trips
            print(f'| {scheduling} | {1e6 * wall / args.round_trips:.0f} | '
                  f'{1e6 * wall / hops:.0f} | {1e6 * cpu / hops:.0f} |')


if __name__ == '__main__':
    main()
