"""``auv-etc run`` with real processes, a clean run and its faults: a node or the recorder
killed mid-run, SIGINT / SIGTERM to the launcher, bad input. In every case: the right exit
code, the bag complete with its metadata (recoverable when the recorder was killed), no
process of the run left behind. The runs go both directly and through ``ros2 run``
(``--via-ros2-run``, the stand-in of :mod:`ros2run_standin` over a colcon workspace, the
node a child of the ``ros2`` process as with the real one)."""
from __future__ import annotations

import json
import os
import re
import signal
import sys
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402
import ros2run_standin  # noqa: E402

from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.graph.ros_env import remove_dead_shm_segments  # noqa: E402

AUV_ETC = str(Path(sys.executable).with_name('auv-etc'))


class Launch:
    """How the launcher starts the nodes: ``direct`` or ``via-ros2-run``."""

    def __init__(self, how: str, tmp_path: Path, workspace=None) -> None:
        self.how = how
        self.via = how == 'via-ros2-run'
        self.extra = ['--via-ros2-run'] if self.via else []
        self.environ = None
        self.calls = tmp_path / 'ros2_calls.log'
        if self.via:
            ws, bindir = workspace
            self.environ = ros2run_standin.workspace_env(ws, bindir, graphrun.env())
            self.environ['ROS2_STANDIN_LOG'] = str(self.calls)
            self.lib = ws / 'install' / 'auv_etc' / 'lib' / 'auv_etc'

    def start(self, out: Path, *overrides: str, extra=()):
        return graphrun.start('formation_etc', out, *overrides,
                              extra=self.extra + list(extra), environ=self.environ)


@pytest.fixture(scope='module')
def ros2_workspace(tmp_path_factory):
    """A colcon workspace with this package (built once for the module) and the folder
    of the stand-in ``ros2``."""
    if not ros2run_standin.COLCON.exists():
        pytest.skip('colcon-common-extensions not installed (pip install -e .[test])')
    tmp = tmp_path_factory.mktemp('ros2ws')
    ws, _ = ros2run_standin.colcon_build(tmp)
    return ws, tmp / 'bin'


def make_launch(request, how: str, tmp_path: Path) -> Launch:
    workspace = request.getfixturevalue('ros2_workspace') if how == 'via-ros2-run' else None
    return Launch(how, tmp_path, workspace)


@pytest.fixture(params=['direct', 'via-ros2-run'])
def launch(request, tmp_path):
    return make_launch(request, request.param, tmp_path)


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


def node_pid(out: Path, node: str, via: bool = False) -> int:
    """The node's own process (under ros2 run the child of the ``ros2`` process)."""
    pid, wrapper = graphrun.node_process(out, node)
    assert (wrapper is not None) == via, (node, pid, wrapper)
    if via:
        cmd = Path(f'/proc/{wrapper}/cmdline').read_bytes().split(b'\0')
        assert cmd[1].endswith(b'/ros2') and cmd[2:4] == [b'run', b'auv_etc'], cmd
    return pid


def check_bag_and_no_orphans(out: Path, proc) -> None:
    with open_bag(out / 'bag') as bag:
        assert bag.has_metadata and bag.complete, bag.describe()
        counts = bag.counts()
        assert counts.get('/clock', 0) > 0
    time.sleep(0.5)
    assert graphrun.processes_mentioning(str(out)) == []
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)


def test_clean_run_complete_bag_no_orphans(tmp_path, launch):
    from auv_sim import graph_plan
    from auv_sim.scenario import load_scenario

    out = tmp_path / 'run'
    proc = launch.start(out, 'duration=5')
    try:
        summary = graphrun.finish(proc, timeout=300)
    finally:
        graphrun.kill(proc, out)
    assert summary['graph']['topic_counts']['/leader/odom'] == 501
    with open_bag(out / 'bag') as bag:
        assert bag.counts()['/follower_2/odom'] == 501
    check_bag_and_no_orphans(out, proc)
    if launch.via:
        # every node went through ros2 run, to the colcon-installed executable
        nodes = graph_plan.graph_nodes(load_scenario('formation_etc'), recording=True)
        assert sorted(launch.calls.read_text().split()) == sorted(
            str(launch.lib / n.executable) for n in nodes)


def test_killed_node_stops_the_run_and_is_named(tmp_path, launch):
    out = tmp_path / 'run'
    proc = launch.start(out, 'duration=20')
    try:
        wait_for_steps(out, proc, 300)
        os.kill(node_pid(out, 'follower_1_controller', launch.via), signal.SIGKILL)
        killed_at = time.monotonic()
        _, err = proc.communicate(timeout=90)
        noticed = time.monotonic() - killed_at
    finally:
        graphrun.kill(proc, out)
    assert proc.returncode == 1, err
    assert 'node follower_1_controller exited with' in err
    if launch.via:
        # ros2 exits with sys.exit(-9) and says so on its stdout (the node's log)
        assert 'exited with code 247 (ros2 run: the node was killed by signal 9, SIGKILL)' \
            in err
        assert '[ros2run]: Killed' in err
    else:
        assert 'exited with code -9' in err
    assert 'last lines of' in err
    assert noticed < 60
    check_bag_and_no_orphans(out, proc)
    # the killed node's shared-memory segment (RAM) did not outlive the run: the launcher
    # removed it, or a live peer's Fast DDS did first (it sometimes does while the run
    # stops; not when every participant dies at once). No bytes: a lock file that Fast
    # DDS is removing just then (the segment gone already) may still be counted.
    assert remove_dead_shm_segments(min_age=0.0)[1] == 0


def _first_chunk_written(out: Path, proc, timeout: float = 120.0) -> None:
    """Until the recorder has written its first chunk (a 4 MiB chunk compresses to more
    than 100 kB), i.e. until a SIGKILL leaves something to recover."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        files = list((out / 'bag').glob('*.mcap'))
        if files and files[0].stat().st_size > 100_000:
            return
        if proc.poll() is not None:
            raise AssertionError(f'launcher exited early ({proc.returncode})')
        time.sleep(0.1)
    raise AssertionError('the recorder wrote no chunk')


def test_killed_recorder_stops_the_run_and_leaves_a_recoverable_bag(tmp_path, launch):
    out = tmp_path / 'run'
    proc = launch.start(out, 'duration=40')
    try:
        wait_for_steps(out, proc, 100)
        _first_chunk_written(out, proc)
        os.kill(node_pid(out, 'recorder', launch.via), signal.SIGKILL)
        _, err = proc.communicate(timeout=90)
    finally:
        graphrun.kill(proc, out)
    assert proc.returncode == 1, err
    assert 'node recorder exited with code ' + ('247' if launch.via else '-9') in err
    assert 'bag not finalized' in err
    assert not (out / 'bag' / 'metadata.yaml').exists()
    with open_bag(out / 'bag') as bag:
        assert not bag.complete and bag.recovered
        assert 0 < bag.counts()['/clock'] < 4001
    # what was recovered is a run of fewer steps, which report summarizes
    rep = subprocess.run([AUV_ETC, 'report', str(out), '--json'], capture_output=True,
                         text=True, timeout=120, cwd=str(graphrun.REPO))
    assert rep.returncode == 0, rep.stderr
    d = json.loads(rep.stdout)
    assert d['bag']['complete'] is False
    assert 0 < d['steps'] < 4000
    time.sleep(0.5)
    assert graphrun.processes_mentioning(str(out)) == []


def test_killed_ros2_wrapper_leaves_no_node_behind(request, tmp_path):
    """SIGTERM kills the ``ros2`` process (Python's default; ros2cli handles neither it nor
    SIGHUP) and not its node, which ros2run keeps as a child: the node gets SIGHUP from the
    kernel when its parent dies (its parent-death signal, auv_sim.graph.lifeline) and
    stops by itself; the launcher notices the wrapper's exit, stops the run and ends the
    group."""
    launch = make_launch(request, 'via-ros2-run', tmp_path)
    out = tmp_path / 'run'
    proc = launch.start(out, 'duration=20')
    try:
        wait_for_steps(out, proc, 300)
        node, wrapper = graphrun.node_process(out, 'follower_2_guidance')
        os.kill(wrapper, signal.SIGTERM)
        deadline = time.monotonic() + 10
        while node in graphrun.processes_mentioning(str(out)):
            assert time.monotonic() < deadline, 'the node outlived its wrapper by 10 s'
            time.sleep(0.01)
        _, err = proc.communicate(timeout=90)
    finally:
        graphrun.kill(proc, out)
    assert proc.returncode == 1, err
    assert 'node follower_2_guidance exited with code -15' in err
    log = (out / 'logs' / 'follower_2_guidance.log').read_text()
    assert 'SIGHUP (its parent process died, or the terminal hung up): stopping' in log, log
    check_bag_and_no_orphans(out, proc)


def _progress_step(out: Path) -> int:
    return json.loads((out / 'progress.json').read_text())['step']


#: What the plant logs while it holds for the recorder (plant_node._maybe_report_stall).
RECORDER_WAIT = 'the recorder (at step'


def test_stalled_recorder_holds_the_plant_back_and_loses_nothing(tmp_path):
    """The recorder frozen (SIGSTOP) for 6 s mid-run: the plant stops within
    RECORDER_MAX_LAG steps of what the recorder has, says why in its log, and goes on
    when the recorder does; the bag has every message and the run equals the engine.
    (Before the profile's healthy_check_timeout_ms, about 1 run in 10 ended with "no
    progress": see test_shm_stall.py.)"""
    from auv_sim.bags.bag_record import record_from_bag
    from auv_sim.engine import run_scenario
    from auv_sim.graph.launcher import RECORDER_MAX_LAG
    from auv_sim.scenario import load_scenario

    out = tmp_path / 'run'
    overrides = ('duration=20',)     # stopped at step 500, held by step 1001: 2000 suffice
    proc = graphrun.start('formation_etc', out, *overrides)
    recorder = None
    try:
        wait_for_steps(out, proc, 500)
        recorder = node_pid(out, 'recorder')
        os.kill(recorder, signal.SIGSTOP)
        stopped_at = _progress_step(out)
        # the plant runs on until it is RECORDER_MAX_LAG steps ahead (seconds on a loaded
        # machine), then holds, and says so in its log after STALL_REPORT s of holding
        plant_log = out / 'logs' / 'plant.log'
        deadline = time.monotonic() + 120
        while RECORDER_WAIT not in plant_log.read_text():
            assert time.monotonic() < deadline, 'the plant never said it waits'
            assert proc.poll() is None, 'the launcher ended while the recorder was stopped'
            time.sleep(0.2)
        # progress.json is written at most every 0.5 s while the plant advances, so it may
        # lag the plant by up to that (more on a loaded machine): the exact positions are
        # in the log, checked below; here only that the plant stopped advancing
        held = _progress_step(out)
        assert held >= stopped_at
        time.sleep(1.5)
        assert _progress_step(out) == held, 'the plant went on without the recorder'
        os.kill(recorder, signal.SIGCONT)
        recorder = None
        summary = graphrun.finish(proc, timeout=300)
    finally:
        if recorder is not None:
            os.kill(recorder, signal.SIGCONT)
        graphrun.kill(proc, out)
    plant_log = (out / 'logs' / 'plant.log').read_text()
    assert RECORDER_WAIT in plant_log
    stall = re.search(rf'step (\d+): still waiting for [^\n]*{re.escape(RECORDER_WAIT)} (\d+)\)',
                      plant_log)
    stalled_at, waited_at = int(stall[1]), int(stall[2])
    assert 0 < stalled_at - waited_at <= RECORDER_MAX_LAG + 1, 'the plant did not hold'
    assert stopped_at <= stalled_at and held <= stalled_at
    scenario = load_scenario('formation_etc', list(overrides))
    counts = summary['graph']['topic_counts']
    assert counts['/clock'] == scenario.steps + 1
    assert counts['/sim/follower_2_controller/status'] == scenario.steps + 2   # + step -1
    graph, engine = record_from_bag(out / 'bag'), run_scenario(scenario)
    for name, ev in engine.vehicles.items():
        np.testing.assert_allclose(graph.vehicles[name].state, ev.state, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(graph.formation.broadcast_steps,
                                  engine.formation.broadcast_steps)


#: A node of every other kind than the recorder, in the order they are stopped in
#: test_stalled_nodes_resume_and_the_run_equals_the_engine, each for STALL_S s.
STALLED_NODES = ['plant', 'follower_1_controller', 'leader_broadcaster', 'follower_2_guidance',
                 'acoustic_channel']
#: Longer than Fast DDS's default shared-memory health check needs to condemn a stopped
#: listener's port (a watchdog pass every 1 s, a 1 s timeout), with a margin: the stop
#: of test_shm_stall.py.
STALL_S = 4.0


def test_stalled_nodes_resume_and_the_run_equals_the_engine(tmp_path):
    """Each kind of node frozen (SIGSTOP) for STALL_S s mid-run (a debugger, Ctrl-Z,
    swapping), one after the other in one run of formation_etc_acoustic: the graph waits
    for it and goes on when it continues; exit 0, the bag complete with every step, the
    summary equal to the engine's. Before the profile's healthy_check_timeout_ms the
    node's shared-memory ports were condemned and regenerated during the stop
    (test_shm_stall.py), and a stream could be lost."""
    from auv_sim.engine import run_scenario
    from auv_sim.scenario import load_scenario
    from auv_sim.results.summary import summarize
    from auv_sim.study.runner import flatten

    scenario_name = 'formation_etc_acoustic'
    out = tmp_path / 'run'
    # the stops at steps 300, 600, ... land mid-run on a fast machine
    overrides = ('duration=20',)
    proc = graphrun.start(scenario_name, out, *overrides)
    pid = None
    try:
        for i, node in enumerate(STALLED_NODES):
            wait_for_steps(out, proc, 300 * (i + 1))
            pid = node_pid(out, node)
            os.kill(pid, signal.SIGSTOP)
            stopped_at = _progress_step(out)
            time.sleep(STALL_S)
            assert proc.poll() is None, f'the launcher ended while {node} was stopped'
            # nothing can advance the lockstep without the node: the plant holds (the
            # recorder and the plant's progress file may lag it by a step or so)
            assert _progress_step(out) <= stopped_at + 2, f'the graph went on without {node}'
            os.kill(pid, signal.SIGCONT)
            pid = None
        summary = graphrun.finish(proc, timeout=300)
    finally:
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        graphrun.kill(proc, out)
    scenario = load_scenario(scenario_name, list(overrides))
    with open_bag(out / 'bag') as bag:
        assert bag.has_metadata and bag.complete, bag.describe()
        assert bag.counts()['/clock'] == scenario.steps + 1
    flat_engine, flat_graph = flatten(summarize(run_scenario(scenario))), flatten(summary)
    for key, value in flat_engine.items():
        if 'saturated_fraction' in key or key.endswith('.bytes'):
            continue   # limits / serialized bytes: only the graph record knows them
        assert flat_graph[key] == pytest.approx(value, abs=1e-6, nan_ok=True), key


def test_a_node_stopped_past_the_stall_timeout_is_waited_for(tmp_path):
    """A node stopped longer than ``--stall-timeout`` (a debugger session): the launcher
    sees it stopped (state T) and waits, saying so, instead of ending the run; exit 0."""
    out = tmp_path / 'run'
    # long enough that the stop lands mid-run on a fast machine (duration=5, 500 steps,
    # could end between the step-200 check and the SIGSTOP: then nothing stalled)
    proc = graphrun.start('formation_etc', out, 'duration=40', extra=['--stall-timeout', '1'])
    pid = None
    try:
        wait_for_steps(out, proc, 200)
        pid = node_pid(out, 'follower_1_controller')
        os.kill(pid, signal.SIGSTOP)
        time.sleep(4.0)
        assert proc.poll() is None, 'the launcher gave up on a stopped node'
        held = json.loads((out / 'progress.json').read_text())['step']
        assert held < 4000, f'the run ended before the stop took hold (step {held})'
        os.kill(pid, signal.SIGCONT)
        pid = None
        stdout, err = proc.communicate(timeout=300)
    finally:
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        graphrun.kill(proc, out)
    assert proc.returncode == 0, err
    assert 'follower_1_controller stopped (SIGSTOP, Ctrl-Z or a debugger); waiting' in err
    assert json.loads(stdout)['graph']['topic_counts']['/clock'] == 4001


@pytest.mark.parametrize('value', ['0', '-3', 'nan'])
def test_bad_stall_timeout_exits_2(tmp_path, value):
    argv = graphrun.launcher_argv('formation_etc', tmp_path / 'run', extra=['--stall-timeout',
                                                                          value])
    p = subprocess.run(argv, capture_output=True, text=True, env=graphrun.env(), timeout=60)
    assert p.returncode == 2, p.stderr
    assert f'--stall-timeout must be > 0 s, got {value}' in p.stderr
    assert not (tmp_path / 'run').exists()


@pytest.mark.parametrize('mode,how', [('auto', 'direct'), ('none', 'direct'),
                                      ('auto', 'via-ros2-run')])
def test_cpu_placement_of_every_thread_of_every_node(request, tmp_path, mode, how):
    """--cpu-placement auto pins every thread of each node process (rclpy's and the DDS
    ones, started after the pinning; under ros2 run the node's, not the wrapper's) as
    cpu_placement says; none leaves them alone. The node's threads run under the
    scheduling policy it was given (batch; idle for the recorder)."""
    from auv_sim import graph_plan
    from auv_sim.graph.launcher import cpu_placement
    from auv_sim.scenario import load_scenario

    launch = make_launch(request, how, tmp_path)
    out = tmp_path / 'run'
    # 1000 steps: the threads are looked at from step 200 on, while every node still runs
    proc = launch.start(out, 'duration=10', extra=['--cpu-placement', mode])
    nodes = graph_plan.graph_nodes(load_scenario('formation_etc'), recording=True)
    allowed = os.sched_getaffinity(0)
    want = cpu_placement(nodes, allowed) if mode == 'auto' else {}
    try:
        wait_for_steps(out, proc, 200)
        seen, policies = {}, {}
        for node in nodes:
            pid = node_pid(out, node.name, launch.via)
            tids = [int(tid) for tid in os.listdir(f'/proc/{pid}/task')]
            assert len(tids) > 3, (node.name, tids)     # rclpy's and the DDS threads
            seen[node.name] = {frozenset(os.sched_getaffinity(tid)) for tid in tids}
            policies[node.name] = {os.sched_getscheduler(tid) for tid in tids}
        summary = graphrun.finish(proc, timeout=300)
    finally:
        graphrun.kill(proc, out)
    for node in nodes:
        expected = frozenset(want.get(node.name, allowed))
        assert seen[node.name] == {expected}, node.name
        policy = os.SCHED_IDLE if node.role == 'recorder' else os.SCHED_BATCH
        assert policies[node.name] == {policy}, node.name
    assert summary['graph']['cpu_placement'] == {k: list(v) for k, v in want.items()}


@pytest.mark.parametrize('sig,how', [(signal.SIGINT, 'direct'), (signal.SIGTERM, 'direct'),
                                     (signal.SIGINT, 'via-ros2-run')],
                         ids=['SIGINT-direct', 'SIGTERM-direct', 'SIGINT-via-ros2-run'])
def test_signal_to_launcher_exits_130(request, tmp_path, sig, how):
    """Ctrl-C (SIGINT, from a terminal to the launcher's process group, which holds no
    node) or SIGTERM: every node stops, the recorder with them, the bag complete."""
    launch = make_launch(request, how, tmp_path)
    out = tmp_path / 'run'
    proc = launch.start(out, 'duration=40')       # far from done at the signal
    try:
        wait_for_steps(out, proc, 200)
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=90)
    finally:
        graphrun.kill(proc, out)
    assert proc.returncode == 130, err
    assert 'interrupted' in err
    check_bag_and_no_orphans(out, proc)


def test_report_of_a_run_stopped_early_covers_the_steps_it_holds(tmp_path):
    """Ctrl-C a long run: the bag is complete but holds only the first steps; report
    summarizes those (the scenario cut to them) and says so."""
    out = tmp_path / 'run'
    proc = graphrun.start('formation_etc', out)           # 400 s: far from done when stopped
    try:
        wait_for_steps(out, proc, 200)
        os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=90)
    finally:
        graphrun.kill(proc, out)
    assert proc.returncode == 130
    rep = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'report', str(out), '--json'],
                         capture_output=True, text=True, env=graphrun.env(), timeout=120)
    assert rep.returncode == 0, rep.stderr
    data = json.loads(rep.stdout)
    assert data['bag']['complete'] is True
    assert 200 <= data['steps'] < 40000
    assert any(f'steps 0..{data["steps"]}' in n and 'before it was stopped' in n
               for n in data['notes']), data['notes']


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
