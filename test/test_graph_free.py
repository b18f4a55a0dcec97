"""``auv-etc run --free``: the formation free-running, every node a process of its own,
against the engine.

Real processes on a leased ROS_DOMAIN_ID: the plant on its own clock at RATE times real
time, each node acting on each message it receives, the recorder logging receive time.
What is checked against the in-process engine on the same scenario: each follower's
mean slot error after 150 s within 0.05 m, broadcasts within 15 %, every broadcast
published is in the bag and was received by each follower, the odometry stamped on the
step grid and the commands with the odometry they answer; the latency figures the run
reports are the plant's (count = commands in the bag); the record of a run sampled at
20 Hz, composed (three processes); a gain set with the parameter services while the run
goes is logged, and the bag holds the log line; bad combinations are refused before
anything starts (exit 2).

The 1 % bound on late commands, the 1x runs and formation_50 are measured by
``bench/free_running.py`` (timing on a shared 2-core machine is not a test's to assert).
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import graphrun
from test_node_free import client  # noqa: F401 - the parameter-services fixture

#: The free formation's run: 170 s (the error is averaged over 150..170 s) at 3x, which
#: this 2-core machine keeps up with (formation_etc takes 0.3 cores at 1x; at 4x, 0.9
#: cores and 0.6 % of the steps late: bench/free_running.py measures it).
DURATION, RATE = 170, 3.0


def _engine(scenario: str, *overrides: str) -> dict:
    from auv_sim.engine.run import run_scenario
    from auv_sim.results.summary import summarize
    from auv_sim.scenario import load_scenario

    return summarize(run_scenario(load_scenario(scenario, list(overrides))))


@pytest.fixture(scope='module')
def free_formation(tmp_path_factory):
    out = tmp_path_factory.mktemp('free') / 'run'
    summary = graphrun.run('formation_etc', out, f'duration={DURATION}',
                           extra=['--free', '--rate', str(RATE)], timeout=900)
    return out, summary, _engine('formation_etc', f'duration={DURATION}')


def test_the_free_formation_holds_the_engine_figures(free_formation):
    _, got, engine = free_formation
    for f, want in engine['formation'].items():
        have = got['formation'][f]
        assert abs(have['mean_error_m_after_150s'] - want['mean_error_m_after_150s']) \
            <= 0.05, (f, have['mean_error_m_after_150s'], want['mean_error_m_after_150s'])
    broadcasts = engine['communication']['leader_velocity']['messages']
    counts = got['graph']['leader_velocity_counts']
    assert abs(counts['published'] - broadcasts) <= 0.15 * broadcasts, (counts, broadcasts)
    assert counts['in_bag'] == counts['published']
    assert counts['received'] == {f: counts['published'] for f in engine['formation']}


def test_the_run_reports_its_mode_rate_latency_and_cores(free_formation):
    out, got, _ = free_formation
    g = got['graph']
    assert g['mode'] == 'free' and g['rate'] == RATE
    assert 0.5 * RATE < g['rate_achieved'] <= 1.01 * RATE
    lat = g['latency_s']
    commands = sum(n for topic, n in g['topic_counts'].items() if '/thruster/' in topic)
    # the plant counts what came up to its last step; the answers to that step's odometry
    # (one a channel and vehicle) come after it, into the bag alone
    assert commands - 2 * 3 <= lat['count'] <= commands
    assert 0 <= lat['late_samples'] <= lat['late'] <= lat['count']
    assert lat['min'] <= lat['p50'] <= lat['p99'] <= lat['max']
    assert 0 < g['cpu_cores'] < 2.5


def test_the_bag_logs_receive_time_and_keeps_the_stamps(free_formation):
    from auv_sim.bags import cdr
    from auv_sim.bags.bag import LOG_TIME_METADATA, LOG_TIME_RECEIVE, open_bag

    out, _, _ = free_formation
    with open_bag(out / 'bag') as bag:
        assert bag.mcap_metadata(LOG_TIME_METADATA[0])[LOG_TIME_METADATA[1]] \
            == LOG_TIME_RECEIVE
        odom = [(log, cdr.stamp_ns(data)) for _, log, data in bag.messages(['/leader/odom'])]
        commands = [cdr.stamp_ns(data) for _, _, data in
                    bag.messages(['/follower_1/thruster/surge_force'])]
        assert '/rosout' in bag.topics
    stamps = np.array([s for _, s in odom])
    np.testing.assert_array_equal(stamps, np.arange(DURATION * 100 + 1) * 10_000_000)
    logs = np.array([log for log, _ in odom])
    # received on the recorder's clock (the plant's /clock): after the stamp, in order
    assert np.all(logs >= stamps - 10_000_000) and np.all(np.diff(logs) >= 0)
    # each command carries the stamp of the odometry it answers: a step's
    assert commands and all(s % 10_000_000 == 0 for s in commands)


def test_a_run_sampled_at_20_hz_composed(tmp_path):
    """Sampled at 20 Hz, and composed: the plant and the recorder processes of their
    own, every other node in one."""
    got = graphrun.run('formation_etc', tmp_path / 'run', 'duration=20',
                       'free.odometry_rate=20', 'free.sonar_rate=20',
                       extra=['--free', '--composed', '--rate', '2'], timeout=600)
    assert got['graph']['composed'] and got['graph']['mode'] == 'free'
    assert sorted(p.name for p in (tmp_path / 'run' / 'logs').iterdir()) == [
        'composed.log', 'plant.log', 'recorder.log']
    lv = got['graph']['leader_velocity_counts']
    assert lv['published'] > 0 and lv['in_bag'] == lv['published']
    assert lv['received'] == {f: lv['published'] for f in ('follower_1', 'follower_2')}
    counts = got['graph']['topic_counts']
    assert counts['/leader/odom'] == 20 * 20 + 1
    assert counts['/follower_1/sonar/leader_pose'] == 20 * 20 + 1
    # its announcement (step -1), then one a sample
    assert counts['/sim/follower_1_controller/status'] == 1 + 20 * 20 + 1
    # a continuous actuator: one update per sample, every 5th step
    assert counts['/leader/thruster/surge_force'] == 20 * 20 + 1
    assert got['vehicles']['leader']['final_distance_m'] < 10.0


def test_a_gain_set_while_the_run_goes_is_logged_in_the_bag(rosprocs, client, tmp_path):
    from auv_sim.bags.bag import open_bag
    from rclpy.parameter import Parameter

    out = tmp_path / 'run'
    # 30 s at 3x: the set lands a few seconds in, while the run goes
    proc = graphrun.start('track_etc', out, 'duration=30', extra=[
        '--free', '--rate', '3', '--domain-id', str(rosprocs.domain_id)])
    try:
        result = client('auv_controller', 'set_parameters',
                        [Parameter('gains.k_u', value=4.5)]).results[0]
        assert result.successful, result.reason
        got = graphrun.finish(proc, timeout=300)
    finally:
        if proc.poll() is None:
            graphrun.kill(proc, out)
    assert got['graph']['mode'] == 'free'
    with open_bag(out / 'bag') as bag:
        decode = bag.decoder('/rosout')
        lines = [decode(data).msg for _, _, data in bag.messages(['/rosout'])]
    assert any('parameter gains.k_u: 5.0 -> 4.5 (from the next sample)' in line
               for line in lines), lines[-20:]


@pytest.mark.parametrize('args, words', [
    (['--rate', '2'], ['--rate', 'needs --free']),
    (['--free', '--rate', '0'], ['--rate', '> 0']),
    (['--free', '--set', 'free.odometry_rate=30'], ['free.odometry_rate', '1/(n dt)']),
    # a follower's filter needs its reference between two samples: refused, not a crash
    (['--free', '--set', 'navigation_filter.kind=ekf'],
     ['navigation_filter.kind=ekf', 'not free-running yet']),
])
def test_bad_free_runs_exit_2_before_anything_starts(tmp_path, args, words):
    proc = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc',
                           '--out', str(tmp_path / 'run'), *args], capture_output=True,
                          text=True, env=graphrun.env(), timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    for word in words:
        assert word in proc.stderr, proc.stderr
    assert not (tmp_path / 'run' / 'bag').exists()
