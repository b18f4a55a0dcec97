"""``launch/formation_free.launch.py`` and ``config/ros/formation_free.params.yaml``:
loaded with test_launch_file's stand-ins of launch / launch_ros (read from the jazzy
sources), then played as launch runs the nodes, real processes, to a complete bag.

What is checked: every node gets the run's params file and then the params YAML (the
later file wins in rcl); every key of the shipped YAML is a parameter its node declares
(rcl would ignore a misspelt one silently); a value of the YAML changes what the node
does (the broadcaster's thresholds ten times the preset's: fewer broadcasts in the
bag); the launch ends when the plant has done its last step, every node exits 0, the bag
is complete, logged at receive time, and holds ``/rosout``.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import test_launch_file as lf
from rosproc import REPO

FREE_LAUNCH = REPO / 'launch' / 'formation_free.launch.py'
PARAMS_YAML = REPO / 'config' / 'ros' / 'formation_free.params.yaml'
#: s of simulated time of the played runs, and the plant's real-time factor
DURATION, RATE = 10, 4.0


def test_every_node_gets_the_params_yaml_after_its_own_file(monkeypatch, tmp_path):
    _, actions, _ = lf.load_launch(monkeypatch, FREE_LAUNCH, out=str(tmp_path / 'run'),
                                   set='duration=2', rate='2.5')
    nodes, _, _, _ = lf._split(actions)
    assert nodes
    for n in nodes:
        assert n.parameters == [str(tmp_path / 'run' / 'params' / f'{n.name}.params.yaml'),
                                str(PARAMS_YAML)]
        own = yaml.safe_load(Path(n.parameters[0]).read_text())[n.name]['ros__parameters']
        if n.name == 'recorder':
            assert own['log_time'] == 'receive' and '/rosout' in own['topics']
        else:
            assert own['mode'] == 'free' and own['lossless_inputs'] is True
        if n.name == 'plant':
            assert own['rate'] == 2.5 and own['wait_for_peers'] is True


def test_the_params_yaml_names_declared_parameters_only():
    """Each key of each node of the shipped YAML is a parameter that node declares: a
    scenario key its role reads (auv_sim.graph.scenario_params.ROLE_KEYS)."""
    from auv_sim import graph_plan
    from auv_sim.graph import scenario_params
    from auv_sim.scenario import load_scenario

    scenario = load_scenario('formation_etc')
    roles = {n.name: n for n in graph_plan.graph_nodes(scenario, recording=True)}
    data = yaml.safe_load(PARAMS_YAML.read_text())
    assert data
    for node, entry in data.items():
        assert node in roles, f'{PARAMS_YAML.name}: {node} is no node of the graph'
        declared = scenario_params.role_parameters(scenario, roles[node].role,
                                                   roles[node].vehicle)
        for key, value in entry['ros__parameters'].items():
            assert key in declared, f'{node}: {key} is not a parameter it declares'
            assert value == declared[key], (
                f'{node}: {key} = {value!r}, the preset has {declared[key]!r}')


@pytest.mark.parametrize('bad, needle', [(('rate', '0'), 'rate'),
                                         (('rate', 'fast'), 'rate'),
                                         (('set', 'free.odometry_rate=30'), 'odometry_rate'),
                                         (('set', 'navigation_filter.kind=ekf'),
                                          'not free-running yet')])
def test_bad_arguments_fail_before_any_node(monkeypatch, tmp_path, bad, needle):
    from auv_sim.validation import AuvEtcError

    with pytest.raises(AuvEtcError, match=needle):
        lf.load_launch(monkeypatch, FREE_LAUNCH, out=str(tmp_path / 'run'),
                       **{bad[0]: bad[1]})


def _play(monkeypatch, tmp_path, name, params_file=''):
    run = tmp_path / name
    args = {'out': str(run), 'set': f'duration={DURATION}', 'rate': str(RATE)}
    if params_file:
        args['params_file'] = str(params_file)
    _, actions, context = lf.load_launch(monkeypatch, FREE_LAUNCH, **args)
    nodes, handlers, env, unset = lf._split(actions)
    codes, reason = lf._run_as_launch_does(nodes, handlers, env, unset, context,
                                           tmp_path / f'{name}-logs')
    assert codes == {n.name: 0 for n in nodes}, codes
    assert reason.startswith(f'plant finished step {DURATION * 100}')
    proc = subprocess.run([str(Path(sys.executable).with_name('auv-etc')), 'report',
                           str(run), '--json'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return run, json.loads(proc.stdout)


def test_the_free_launch_runs_to_a_complete_bag_and_the_yaml_acts(monkeypatch, tmp_path):
    from auv_sim.bags.bag import LOG_TIME_METADATA, LOG_TIME_RECEIVE, open_bag

    run, report = _play(monkeypatch, tmp_path, 'shipped')
    with open_bag(run / 'bag') as bag:
        assert bag.complete
        assert bag.mcap_metadata(LOG_TIME_METADATA[0])[LOG_TIME_METADATA[1]] \
            == LOG_TIME_RECEIVE
        counts = bag.counts()
    assert counts['/rosout'] > 0 and counts['/leader/odom'] == DURATION * 100 + 1
    coarse = yaml.safe_load(PARAMS_YAML.read_text())
    coarse['leader_broadcaster']['ros__parameters']['communication_trigger.A'] = [
        0.1, 0.05, 0.05]
    changed = tmp_path / 'coarse.params.yaml'
    changed.write_text(yaml.safe_dump(coarse))
    _, coarse_report = _play(monkeypatch, tmp_path, 'coarse', changed)

    def broadcasts(r):
        return r['communication_cost']['messages']
    assert 0 < broadcasts(coarse_report) < 0.7 * broadcasts(report), (
        broadcasts(coarse_report), broadcasts(report))
