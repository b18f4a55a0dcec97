"""The free-running formation split over two hosts, as on real AUVs: two network
namespaces joined by a veth pair (test/netns.py), the run's discovery server, the plant,
the recorder and the leader's nodes on host A, each follower's controller and guidance on
host B, clients of the server through the across-hosts profiles
(:func:`auv_sim.graph.ros_env.ros_environment` with ``address`` / ``server_address``).

The node processes are the installed executables with the parameters ``auv-etc run
--free`` gives them (:func:`auv_sim.graph.launch_plan.graph_parameters`), started here
host by host. What is checked: the plant runs to its last step, every node exits 0,
nothing is lost (every odometry and status of every step in the bag, every broadcast
published received by each follower and in the bag), the data crossed the pair, and the
run's figures are the engine's within what timing allows.
"""
from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

import netns
from test_across_hosts import _env, _log, _wait_log

BIN = Path(sys.executable).parent
DURATION, RATE = 60, 2.0

pytestmark = pytest.mark.skipif(netns.available() is not None,
                                reason=str(netns.available()))


def _stop(procs, timeout=30.0):
    for proc in procs:
        netns._signal_group(proc, signal.SIGINT)
    for proc in procs:
        proc.wait(timeout)


def test_the_free_formation_split_over_two_hosts_loses_nothing(tmp_path):
    from auv_sim import graph_plan
    from auv_sim.bags.bag_record import record_from_bag
    from auv_sim.engine.run import run_scenario
    from auv_sim.graph import ros_params
    from auv_sim.graph.launch_plan import graph_parameters
    from auv_sim.graph.ros_env import lease_domain
    from auv_sim.results.summary import summarize
    from auv_sim.scenario import load_scenario

    scenario = load_scenario('formation_etc', [f'duration={DURATION}'])
    run_dir = tmp_path / 'run'
    extra = graph_parameters(scenario, bag_dir=run_dir / 'bag',
                             progress_file=run_dir / 'progress.json', free=True, rate=RATE)
    params = ros_params.write_params_files(scenario, run_dir / 'params', recording=True,
                                           extra=extra)
    nodes = graph_plan.graph_nodes(scenario, recording=True)
    before = netns.namespaces()
    with lease_domain() as lease, netns.two_hosts(tmp_path / 'logs') as (a, b):
        domain = lease.domain_id
        server = a.start('discovery_server', [
            str(BIN / 'discovery_server'), '--ros-args', '-p', 'linger:=0.0'],
            env=_env(domain, tmp_path, 'server', a.address, a.address))
        _wait_log(server, 'discovery server up', 60)
        procs = {}
        # the plant last: it waits for its peers anyway
        for node in sorted(nodes, key=lambda n: n.role == 'plant'):
            host = b if node.vehicle.startswith('follower') else a
            procs[node.name] = host.start(node.name, [
                str(BIN / node.executable), '--ros-args', '-r', f'__node:={node.name}',
                '--params-file', str(params[node.name])],
                env=_env(domain, tmp_path, 'client', host.address, a.address), cwd=run_dir)
        rx_before = b.rx_bytes()
        plant = procs['plant']
        try:
            code = plant.wait(DURATION / RATE + 240)
        finally:
            logs = {name: _log(p)[-1500:] for name, p in procs.items()}
        assert code == 0, logs
        assert b.rx_bytes() - rx_before > 1_000_000      # the followers' odometry and more
        computing = [p for name, p in procs.items() if name not in ('plant', 'recorder')]
        _stop(computing)
        _stop([procs['recorder']])
        _stop([server])
        codes = {name: p.returncode for name, p in procs.items()}
        assert codes == dict.fromkeys(procs, 0), (codes, logs)
    assert netns.namespaces() == before

    record = record_from_bag(run_dir / 'bag', scenario)
    counts = record.meta['topic_counts']
    steps = scenario.steps + 1
    every_step = [t for t in counts if t.endswith('/odom') or t.endswith('/sonar/leader_pose')
                  or (t.startswith('/sim/') and t.endswith('/status')
                      and t != '/sim/recorder/status')]
    assert len(every_step) == 3 + 2 + 6
    # a node's statuses: its announcement (step -1), then one a step
    assert {t: counts[t] for t in every_step} == {
        t: steps + t.startswith('/sim/') for t in every_step}
    lv = record.meta['leader_velocity_counts']
    assert lv['in_bag'] == lv['published'] > 0
    assert lv['received'] == {f.name: lv['published'] for f in scenario.followers}
    got, want = summarize(record), summarize(run_scenario(scenario))
    for f in want['formation']:
        assert abs(got['formation'][f]['final_error_m'] - want['formation'][f]['final_error_m']
                   ) <= 0.1, (f, got['formation'][f], want['formation'][f])
    broadcasts = want['communication']['leader_velocity']['messages']
    assert abs(lv['published'] - broadcasts) <= 0.15 * broadcasts
