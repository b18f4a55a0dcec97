"""Faults of ``auv-etc run`` with real processes: a node killed mid-run, SIGINT / SIGTERM to
the launcher, bad input. In every case: the right exit code, the bag readable with its
metadata, no process of the run left behind."""
from __future__ import annotations

import json
import os
import signal
import sys
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim.bag import open_bag  # noqa: E402


def wait_for_steps(out: Path, proc, steps: int, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            prog = json.loads((out / 'progress.json').read_text())
        except (OSError, ValueError):
            prog = {}
        if prog.get('started') and prog.get('step', 0) >= steps:
            return
        if proc.poll() is not None:
            raise AssertionError(f'launcher exited early ({proc.returncode}):\n'
                                 f'{proc.stderr.read()[-3000:]}')
        time.sleep(0.1)
    raise AssertionError(f'run did not reach step {steps} in {timeout} s')


def node_pid(out: Path, node: str) -> int:
    params = str(out / 'params' / f'{node}.params.yaml')
    pids = graphrun.processes_mentioning(params)
    assert len(pids) == 1, (node, pids)
    return pids[0]


def check_bag_and_no_orphans(out: Path, proc) -> None:
    with open_bag(out / 'bag') as bag:
        assert bag.has_metadata and bag.complete, bag.describe()
        counts = bag.counts()
        assert counts.get('/clock', 0) > 0
    time.sleep(0.5)
    assert graphrun.processes_mentioning(str(out)) == []
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)


def test_killed_node_stops_the_run_and_is_named(tmp_path):
    out = tmp_path / 'run'
    proc = graphrun.start('formation_etc', out)
    try:
        wait_for_steps(out, proc, 300)
        os.kill(node_pid(out, 'follower_1_controller'), signal.SIGKILL)
        killed_at = time.monotonic()
        _, err = proc.communicate(timeout=90)
        noticed = time.monotonic() - killed_at
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode not in (0, 130), err
    assert 'follower_1_controller' in err
    assert 'exited with code -9' in err
    assert 'last lines of' in err
    assert noticed < 60
    check_bag_and_no_orphans(out, proc)


def _progress_step(out: Path) -> int:
    return json.loads((out / 'progress.json').read_text())['step']


def test_stalled_recorder_holds_the_plant_back_and_loses_nothing(tmp_path):
    """The recorder frozen (SIGSTOP) for 6 s mid-run: the plant stops within
    RECORDER_MAX_LAG steps of what the recorder has, says why in its log, and goes on
    when the recorder does; the bag has every message and the run equals the engine."""
    from auv_sim.bag_record import record_from_bag
    from auv_sim.engine import run_scenario
    from auv_sim.launcher import RECORDER_MAX_LAG
    from auv_sim.scenario import load_scenario

    out = tmp_path / 'run'
    overrides = ('duration=40',)
    proc = graphrun.start('formation_etc', out, *overrides)
    recorder = None
    try:
        wait_for_steps(out, proc, 500)
        recorder = node_pid(out, 'recorder')
        os.kill(recorder, signal.SIGSTOP)
        time.sleep(2.0)
        held = _progress_step(out)
        time.sleep(4.0)
        assert _progress_step(out) == held, 'the plant went on without the recorder'
        os.kill(recorder, signal.SIGCONT)
        recorder = None
        summary = graphrun.finish(proc, timeout=300)
    finally:
        if recorder is not None:
            os.kill(recorder, signal.SIGCONT)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    plant_log = (out / 'logs' / 'plant.log').read_text()
    assert 'the recorder (at step' in plant_log
    waited_at = int(plant_log.split('the recorder (at step ')[1].split(')')[0])
    stalled_at = int(plant_log.split('still waiting for')[0].rsplit('step ', 1)[1].split(':')[0])
    assert 0 < stalled_at - waited_at <= RECORDER_MAX_LAG + 1
    scenario = load_scenario('formation_etc', list(overrides))
    counts = summary['graph']['topic_counts']
    assert counts['/clock'] == scenario.steps + 1
    assert counts['/sim/follower_2_controller/status'] == scenario.steps + 2   # + step -1
    graph, engine = record_from_bag(out / 'bag'), run_scenario(scenario)
    for name, ev in engine.vehicles.items():
        np.testing.assert_allclose(graph.vehicles[name].state, ev.state, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(graph.formation.broadcast_steps,
                                  engine.formation.broadcast_steps)


@pytest.mark.parametrize('mode', ['auto', 'none'])
def test_cpu_placement_of_every_thread_of_every_node(tmp_path, mode):
    """--cpu-placement auto pins every thread of each node process (rclpy's and the DDS
    ones, started after the pinning) as cpu_placement says; none leaves them alone."""
    from auv_sim import ros_params
    from auv_sim.launcher import cpu_placement
    from auv_sim.scenario import load_scenario

    out = tmp_path / 'run'
    proc = graphrun.start('formation_etc', out, 'duration=20',
                          extra=['--cpu-placement', mode])
    nodes = ros_params.graph_nodes(load_scenario('formation_etc'), recording=True)
    allowed = os.sched_getaffinity(0)
    want = cpu_placement(nodes, allowed) if mode == 'auto' else {}
    try:
        wait_for_steps(out, proc, 200)
        seen = {}
        for node in nodes:
            pid = node_pid(out, node.name)
            seen[node.name] = {frozenset(os.sched_getaffinity(int(tid)))
                               for tid in os.listdir(f'/proc/{pid}/task')}
        summary = graphrun.finish(proc, timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    for node in nodes:
        expected = frozenset(want.get(node.name, allowed))
        assert seen[node.name] == {expected}, node.name
    assert summary['graph']['cpu_placement'] == {k: list(v) for k, v in want.items()}


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_to_launcher_exits_130(tmp_path, sig):
    out = tmp_path / 'run'
    proc = graphrun.start('formation_etc', out)
    try:
        wait_for_steps(out, proc, 200)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert 'interrupted' in err
    check_bag_and_no_orphans(out, proc)


@pytest.mark.parametrize('overrides', [['dt=-1'], ['vehicles.leader.initial_state=[1,2]'],
                                       ['no_such_key=3']])
def test_bad_input_fails_before_any_process_starts(tmp_path, overrides):
    out = tmp_path / 'run'
    argv = graphrun.launcher_argv('formation_etc', out, *overrides)
    import subprocess

    result = subprocess.run(argv, capture_output=True, text=True, env=graphrun.env(),
                            cwd=str(graphrun.REPO), timeout=60)
    assert result.returncode == 2, result.stderr
    assert 'invalid scenario' in result.stderr
    assert not (out / 'logs').exists() and not (out / 'bag').exists()


def test_unknown_scenario_exits_2(tmp_path):
    import subprocess

    result = subprocess.run(graphrun.launcher_argv('no_such_preset', tmp_path / 'run'),
                            capture_output=True, text=True, env=graphrun.env(),
                            cwd=str(graphrun.REPO), timeout=60)
    assert result.returncode == 2, result.stderr
    assert not (tmp_path / 'run').exists()


def test_relative_run_folder_from_another_cwd(tmp_path):
    """`make run` uses the default relative ``runs/`` folder: the nodes (started with the
    run folder as their cwd) must still find their params files and write the bag."""
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', 'track_etc', '--set', 'duration=1',
            '--json', '--quiet']
    proc = subprocess.run(argv, cwd=str(tmp_path), env=graphrun.env(), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    bag = Path(summary['graph']['bag'])
    assert bag.is_absolute() and bag.is_relative_to(tmp_path / 'runs')
    assert open_bag(bag).counts()['/auv/odom'] == 101
