"""The acoustic channel in the ROS 2 graph (real processes, the ``acoustic_channel`` node)
against the in-process engine: every delivery at the same step with the same quantised
velocity, the same random losses, the same counters and summary, bit for bit.

The graph runs the broadcaster -> ``/formation/leader_velocity`` -> channel node ->
``/<f>/acoustic/leader_velocity`` -> guidance path; the engine the very same
:class:`auv_sim.sea.channel.AcousticLink` in-process. One short run per loss model (Bernoulli
through separate processes, Gilbert-Elliott composed in one), formation_etc_sea for 10 s;
the preset ``formation_etc_acoustic`` full length (400 s, composed) is
``bench/full_length.py``'s.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim import graph_plan  # noqa: E402
from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.bags.bag_record import record_from_bag  # noqa: E402
from auv_sim.engine import run_scenario  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402
from auv_sim.results.summary import summarize  # noqa: E402

BERNOULLI = ('duration=20', 'channel.kind=acoustic', 'channel.modem=modem_500',
             'channel.loss.model=bernoulli', 'channel.loss.p=0.2', 'channel.seed=3')
GILBERT = ('duration=15', 'channel.kind=acoustic', 'channel.modem=modem_5000',
           'channel.loss.model=gilbert_elliott', 'channel.loss.p_good_to_bad=0.2',
           'channel.loss.p_bad_to_good=0.3', 'channel.loss.loss_good=0.05',
           'channel.loss.loss_bad=0.8', 'channel.seed=11')
FOLLOWERS = ('follower_1', 'follower_2')


def compare(scenario, bag_dir: Path, summary: dict, *, lossy: bool = True) -> None:
    """Graph (the bag read back) == engine, exactly (psi through its quaternion: 1 ulp)."""
    engine = run_scenario(scenario)
    graph = record_from_bag(bag_dir)
    for name, ev in engine.vehicles.items():
        gv = graph.vehicles[name]
        for ch in ev.events:
            np.testing.assert_array_equal(gv.events[ch], ev.events[ch], err_msg=name)
        np.testing.assert_array_equal(gv.state[:, [0, 1, 3, 4, 5]], ev.state[:, [0, 1, 3, 4, 5]])
        np.testing.assert_allclose(gv.state[:, 2], ev.state[:, 2], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(gv.tau_held, ev.tau_held)
    ef, gf = engine.formation, graph.formation
    np.testing.assert_array_equal(gf.broadcast_steps, ef.broadcast_steps)
    np.testing.assert_array_equal(gf.broadcast_values, ef.broadcast_values)
    for f, link in ef.followers.items():
        g = gf.followers[f]
        np.testing.assert_array_equal(g.received_steps, link.received_steps, err_msg=f)
        np.testing.assert_array_equal(g.delivery_steps, link.delivery_steps, err_msg=f)
        np.testing.assert_array_equal(g.leader_velocity_used, link.leader_velocity_used)
    assert gf.channel == ef.channel
    assert summary['communication']['channel'] == summarize(engine)['communication']['channel']
    c = ef.channel
    # the trigger offers far more than the modem carries: the queue of one replaces them
    assert c['offered'] == c['sent'] + c['superseded'] + c['queued']
    assert c['superseded'] > 0 and summary['communication']['channel']['overloaded']
    for f in FOLLOWERS:
        assert c['delivered'][f] + c['lost'][f] + c['in_flight'][f] == c['sent']
        assert c['delivered'][f] > 0
        if lossy:
            assert c['lost'][f] > 0
    # what crossed each follower's acoustic topic is what the channel delivered to it
    with open_bag(bag_dir) as bag:
        counts = bag.counts()
    assert counts[graph_plan.LEADER_VELOCITY_TOPIC] == c['offered']
    for f in FOLLOWERS:
        assert counts[graph_plan.acoustic_topic(f)] == c['delivered'][f]
        assert graph.meta['leader_velocity_counts']['received'][f] == c['delivered'][f]


@pytest.mark.parametrize('overrides, composed', [(BERNOULLI, False), (GILBERT, True)],
                         ids=['bernoulli-processes', 'gilbert-elliott-composed'])
def test_graph_channel_matches_engine(tmp_path, overrides, composed):
    out = tmp_path / 'run'
    summary = graphrun.run('formation_etc', out, *overrides,
                           extra=['--composed'] if composed else [])
    compare(load_scenario('formation_etc', list(overrides)), out / 'bag', summary)
    logs = {p.stem for p in (out / 'logs').glob('*.log')}
    if not composed:
        assert graph_plan.CHANNEL_NODE in logs
        return
    # auv-etc report of the run folder: the channel block and its timeline figure
    import json
    import subprocess

    proc = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'report', str(out), '--json',
                           '--plots', str(tmp_path / 'plots')], capture_output=True,
                          text=True, timeout=300, env=graphrun.env())
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report['communication']['channel'] == summary['communication']['channel']
    assert (tmp_path / 'plots' / 'channel.png').stat().st_size > 10_000


def test_sea_preset_graph_matches_engine(tmp_path):
    # formation_etc_acoustic runs full length in bench/full_length.py
    out = tmp_path / 'run'
    summary = graphrun.run('formation_etc_sea', out, 'duration=10')
    compare(load_scenario('formation_etc_sea', ['duration=10']), out / 'bag', summary,
            lossy=False)


def test_acoustic_plan_puts_the_channel_between_broadcaster_and_followers():
    ideal = graph_plan.topic_plan(load_scenario('formation_etc'))
    sea = graph_plan.topic_plan(load_scenario('formation_etc', list(BERNOULLI)))
    lv = graph_plan.LEADER_VELOCITY_TOPIC
    assert ideal[lv].subscribers == ('follower_1_guidance', 'follower_2_guidance', 'recorder')
    assert sea[lv].subscribers == (graph_plan.CHANNEL_NODE, 'recorder')
    for f in FOLLOWERS:
        t = sea[graph_plan.acoustic_topic(f)]
        assert (t.publisher, t.subscribers) == (graph_plan.CHANNEL_NODE,
                                                (f'{f}_guidance', 'recorder'))
        assert graph_plan.acoustic_topic(f) not in ideal
        assert graph_plan.CHANNEL_NODE in sea[f'/{f}/odom'].subscribers
    status = sea[graph_plan.status_topic(graph_plan.CHANNEL_NODE)]
    assert status.subscribers == ('follower_1_guidance', 'follower_2_guidance', 'plant',
                                  'recorder')
    # the ideal link's graph is today's: no channel node, no extra topic
    assert set(sea) - set(ideal) == {graph_plan.status_topic(graph_plan.CHANNEL_NODE)} | {
        graph_plan.acoustic_topic(f) for f in FOLLOWERS}
    assert [n.name for n in graph_plan.graph_nodes(load_scenario('formation_etc'))] == [
        'recorder', 'leader_controller', 'follower_1_controller', 'follower_2_controller',
        'leader_broadcaster', 'follower_1_guidance', 'follower_2_guidance', 'plant']
