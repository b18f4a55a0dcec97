"""The ROS 2 graph (real processes, own leased domain per run) against the in-process engine.

Every preset runs shortened (``duration=10``) through ``auv-etc run``; the full length
(400 s, 40 001 steps) is ``bench/full_length.py``'s. Graph and engine must give equal trigger and
broadcast counts (the very same event steps) and final states within 1e-6; the number of
leader-velocity messages must be the same as published, as received by each follower and
as found in the bag; two runs at once must each give what one gives alone.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.bags.bag_record import record_from_bag  # noqa: E402
from auv_sim.engine import run_scenario  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402

PRESETS = ['stabilize', 'track', 'stabilize_etc', 'track_etc', 'formation', 'formation_etc',
           'stabilize_smooth_etc', 'formation_stabilize',     # issue 17
           'formation_10']                                     # issue 19: 23 processes
SHORT = 'duration=10'
TOL = 1e-6


def compare(scenario, bag_dir: Path) -> None:
    """Graph (read from the bag) == engine: events, broadcasts, final states."""
    engine = run_scenario(scenario)
    graph = record_from_bag(bag_dir)
    assert graph.steps == engine.steps
    for name, ev in engine.vehicles.items():
        gv = graph.vehicles[name]
        assert gv.state.shape == ev.state.shape
        for ch in ev.events:
            np.testing.assert_array_equal(gv.events[ch], ev.events[ch],
                                          err_msg=f'{name} {ch} event steps')
        np.testing.assert_allclose(gv.state[-1], ev.state[-1], rtol=0, atol=TOL,
                                   err_msg=f'{name} final state')
        # the whole run, not just the end
        np.testing.assert_allclose(gv.state, ev.state, rtol=0, atol=TOL)
        np.testing.assert_allclose(gv.tau_held, ev.tau_held, rtol=0, atol=TOL)
    if engine.formation is not None:
        ef, gf = engine.formation, graph.formation
        np.testing.assert_array_equal(gf.broadcast_steps, ef.broadcast_steps)
        np.testing.assert_array_equal(gf.broadcast_values, ef.broadcast_values)
        for f, link in ef.followers.items():
            np.testing.assert_array_equal(gf.followers[f].received_steps, link.received_steps)
            np.testing.assert_allclose(gf.followers[f].leader_velocity_used,
                                       link.leader_velocity_used, rtol=0, atol=0)
        counts = graph.meta['leader_velocity_counts']
        published = len(ef.broadcast_steps)
        assert counts['published'] == counts['in_bag'] == published
        assert counts['received'] == {f: published for f in ef.followers}


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Runs shared by the tests of this module: name -> (summary JSON, run folder)."""
    cache = {}

    def get(name, *overrides, composed=False, extra=()):
        key = (name, overrides, composed, tuple(extra))
        if key not in cache:
            out = tmp_path_factory.mktemp(name) / 'run'
            extra = (['--composed'] if composed else []) + list(extra)
            cache[key] = (graphrun.run(name, out, *overrides, extra=extra), out)
        return cache[key]
    return get


@pytest.mark.parametrize('preset', PRESETS)
def test_graph_matches_engine(runs, preset):
    summary, out = runs(preset, SHORT)
    scenario = load_scenario(preset, [SHORT])
    compare(scenario, out / 'bag')
    graph = summary['graph']
    assert Path(graph['bag']).is_dir() and graph['bag_bytes'] > 0
    assert (out / 'bag' / 'metadata.yaml').is_file()
    for node in ('plant', 'recorder'):
        assert (out / 'logs' / f'{node}.log').is_file()
    # every lockstep node under SCHED_BATCH, the recorder under SCHED_IDLE
    logs = {p.stem: p.read_text() for p in (out / 'logs').glob('*.log')}
    for node, text in logs.items():
        policy = 'idle' if node == 'recorder' else 'batch'
        assert f'scheduling: {policy} (every thread)' in text, node
    # the summary printed from the bag is the engine's summary
    from auv_sim.results.summary import summarize

    engine_summary = summarize(run_scenario(scenario))
    flat_engine, flat_graph = _flat(engine_summary), _flat(summary)
    for key, value in flat_engine.items():
        if 'saturated_fraction' in key or key.endswith('.bytes'):
            continue   # limits / serialized bytes: only the graph record knows them
        assert flat_graph[key] == pytest.approx(value, abs=TOL, nan_ok=True), key


def test_graph_with_a_discovery_server_matches_engine(runs):
    """Issue 19.2: the nodes as clients of the run's discovery server (what ``auto``
    takes above 32 processes) give the engine's run, and the server goes with the run."""
    summary, out = runs('formation_10', SHORT, extra=['--discovery', 'server'])
    compare(load_scenario('formation_10', [SHORT]), out / 'bag')
    assert summary['graph']['leader_velocity_counts']['received'].keys() == {
        f'follower_{i}' for i in range(1, 11)}
    log = (out / 'logs' / 'discovery_server.log').read_text()
    assert 'discovery server up' in log
    assert (out / 'fastdds_localhost_server.xml').is_file()
    assert (out / 'fastdds_localhost_client.xml').is_file()
    # the server's command line names no run: its environment does (its profile)
    assert _environ_mentioning(str(out)) == []


@pytest.mark.parametrize('preset,composed,discovery,participants', [
    ('formation_etc', False, 'simple', 8), ('formation_10', False, 'simple', 24),
    ('formation_50', False, 'server', 105), ('formation_50', True, 'simple', 1)])
def test_auto_discovery_takes_the_server_above_32_processes(tmp_path, preset, composed,
                                                            discovery, participants):
    from auv_sim.graph.launcher import GraphRun

    run = GraphRun(load_scenario(preset, ['duration=0.1']), tmp_path, 130,
                   composed=composed)
    assert run.discovery == discovery
    assert run.participants == participants      # composed: one process, one participant
    if composed:
        # free and composed: the plant, the recorder and the rest
        free = GraphRun(load_scenario(preset, ['duration=0.1']), tmp_path / 'free', 130,
                        composed=True, free=True)
        assert (free.discovery, free.participants) == ('simple', 3)


def _environ_mentioning(text: str) -> list[int]:
    """PIDs (not zombies) whose environment mentions ``text``."""
    pids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and entry.name != str(os.getpid()):
            try:
                if (text.encode() in (entry / 'environ').read_bytes()
                        and graphrun.stat_fields(entry.name)[0] != b'Z'):
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


#: Issue 18.3: Girard's dynamic rule on both triggers (the nodes build it from the scenario
#: dict: theta, decay and eta0 must cross it), min_interval and eta0 > 0 included.
DYNAMIC = ('actuator_trigger.kind=dynamic', 'actuator_trigger.theta=0.2',
           'actuator_trigger.decay=0.5', 'actuator_trigger.eta0=0.001',
           'communication_trigger.kind=dynamic', 'communication_trigger.theta=0.3',
           'communication_trigger.decay=2.0', 'communication_trigger.min_interval=0.05')


def test_graph_matches_engine_with_the_dynamic_triggers(runs):
    summary, out = runs('formation_etc', SHORT, *DYNAMIC)
    scenario = load_scenario('formation_etc', [SHORT, *DYNAMIC])
    compare(scenario, out / 'bag')
    static = run_scenario(load_scenario('formation_etc',
                                        [SHORT, 'actuator_trigger.kind=relative']))
    # the dynamic rule is really in use: other event steps than the static rules'
    assert len(summary['graph']['leader_velocity_counts']['received']) == 2
    dyn = run_scenario(scenario)
    assert dyn.formation.broadcast_steps.size != static.formation.broadcast_steps.size
    assert dyn.vehicles['leader'].events['tau_u'].size != \
        static.vehicles['leader'].events['tau_u'].size


def _flat(tree, prefix=''):
    out = {}
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.update(_flat(v, f'{prefix}.{k}'))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out.update(_flat(v, f'{prefix}[{i}]'))
    else:
        out[prefix] = tree
    return out


def test_bag_counts_are_the_message_counts(runs):
    summary, out = runs('formation_etc', SHORT)
    scenario = load_scenario('formation_etc', [SHORT])
    n = scenario.steps + 1
    with open_bag(out / 'bag') as bag:
        assert bag.complete
        counts = bag.counts()
        for v in ('leader', 'follower_1', 'follower_2'):
            assert counts[f'/{v}/odom'] == n
            assert counts[f'/sim/{v}_controller/status'] == n + 1     # + the step -1 hello
        assert counts['/clock'] == n
        lv = summary['graph']['leader_velocity_counts']
        assert counts['/formation/leader_velocity'] == lv['published'] == lv['in_bag']
        assert set(lv['received'].values()) == {lv['published']}
        for topic in counts:
            assert bag.topics[topic].offered_qos_profiles, topic
            assert bag.topics[topic].type_hash.startswith('RIHS01_'), topic


def test_recorded_bag_passes_the_libraries_own_readers(runs):
    """The recorder's bag through mcap's reader with CRC validation (every chunk and the
    summary) and through rosbags' AnyReader with every message decoded."""
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from rosbags.highlevel import AnyReader

    from auv_sim.bags.bag import typestore

    _, out = runs('formation_etc', SHORT)
    with open_bag(out / 'bag') as bag:
        counts = bag.counts()
    mcap_file = next((out / 'bag').glob('*.mcap'))
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(counts.values())
        seen = {}
        for _, channel, _ in reader.iter_messages(log_time_order=False):
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    assert seen == {t: n for t, n in counts.items() if n}
    with open(mcap_file, 'rb') as f:       # the whole file, record by record, CRCs checked
        records = sum(1 for _ in StreamReader(f, validate_crcs=True).records)
    assert records > sum(counts.values())
    with AnyReader([out / 'bag'], default_typestore=typestore()) as reader:
        decoded = {}
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            decoded[conn.topic] = decoded.get(conn.topic, 0) + 1
        assert {c.topic: c.msgcount for c in reader.connections} == counts
    assert decoded == {t: n for t, n in counts.items() if n}


def test_leader_velocity_bytes_are_84_a_message(runs):
    # the CDR TwistStamped of the link (frame leader/base_link): what the study tool counts
    summary, _ = runs('formation_etc', SHORT)
    lv = summary['communication']['leader_velocity']
    assert lv['bytes'] == 84 * lv['messages'] and lv['messages'] > 1


def test_composed_matches_engine(runs):
    _, out = runs('formation_etc', SHORT, composed=True)
    compare(load_scenario('formation_etc', [SHORT]), out / 'bag')


def test_composed_formation_10_matches_engine_and_looks_at_its_matching_every_10_ms(runs):
    """24 nodes in one process: the engine's run; until matched the nodes look every
    10 ms (STARTUP_POLL), not every 24 ms as each of 24 processes would (it did)."""
    from auv_sim.graph.lockstep_node import STARTUP_POLL, startup_poll

    _, out = runs('formation_10', SHORT, composed=True)
    compare(load_scenario('formation_10', [SHORT]), out / 'bag')
    log = (out / 'logs' / 'composed.log').read_text()
    looks = re.findall(r'matched; announced step -1 \(looked every (\d+) ms\)', log)
    assert len(looks) == 22, log[-2000:]       # every node but the plant and the recorder
    assert set(looks) == {f'{1e3 * STARTUP_POLL:.0f}'}
    assert startup_poll(24) > STARTUP_POLL      # what a node would have taken by itself


def test_two_concurrent_runs_give_what_one_gives_alone(runs, tmp_path):
    alone, alone_dir = runs('formation_etc', SHORT)
    procs = [graphrun.start('formation_etc', tmp_path / f'run{i}', SHORT) for i in range(2)]
    results = [graphrun.finish(p) for p in procs]
    assert results[0]['graph']['domain_id'] != results[1]['graph']['domain_id']
    ref = record_from_bag(alone_dir / 'bag')
    with open_bag(alone_dir / 'bag') as bag:
        ref_counts = bag.counts()
    for i, result in enumerate(results):
        bag_dir = tmp_path / f'run{i}' / 'bag'
        with open_bag(bag_dir) as bag:
            assert bag.counts() == ref_counts
        rec = record_from_bag(bag_dir)
        for name, v in ref.vehicles.items():
            np.testing.assert_array_equal(rec.vehicles[name].state, v.state)
            for ch in v.events:
                np.testing.assert_array_equal(rec.vehicles[name].events[ch], v.events[ch])
        assert result['graph']['leader_velocity_counts'] == alone['graph'][
            'leader_velocity_counts']


def test_bag_read_with_a_shorter_scenario_gives_steps_0_to_n(runs):
    """What ``auv-etc report`` does with the recovered part of a damaged bag: the bag of a
    longer run, read with the scenario cut to n steps, gives the engine's record of n steps
    (commands and broadcasts of later steps in the bag are left out)."""
    import dataclasses

    _, out = runs('formation_etc', SHORT)
    cut = dataclasses.replace(load_scenario('formation_etc', [SHORT]), duration=3.0)
    engine = run_scenario(cut)
    graph = record_from_bag(out / 'bag', scenario=cut)
    assert graph.steps == engine.steps == 300
    for name, ev in engine.vehicles.items():
        for ch in ev.events:
            np.testing.assert_array_equal(graph.vehicles[name].events[ch], ev.events[ch])
        np.testing.assert_allclose(graph.vehicles[name].state, ev.state, rtol=0, atol=TOL)
    np.testing.assert_array_equal(graph.formation.broadcast_steps,
                                  engine.formation.broadcast_steps)
    np.testing.assert_array_equal(graph.formation.broadcast_values,
                                  engine.formation.broadcast_values)


#: follower_1 20 m off diagonally with a fifth of the surge force: its slot is infeasible
#: while the leader turns (test_batch, test_cli); 155 s: 5 s settled.
INFEASIBLE = ('duration=155', 'vehicles.follower_1.offset=[-20,20]',
              'limits.surge_force_limit=1')


def test_chattering_slot_demand_and_warnings_from_the_bag_are_the_engines(runs):
    # the graph's record (read from the bag) through the same summary: the chattering of
    # every vehicle, every follower's slot demand and the warnings, equal to the engine's
    # (not within a tolerance); auv-etc report of the bag says the same
    from auv_sim.bags.bag_report import build_report
    from auv_sim.results.summary import summarize

    summary, out = runs('formation_etc', *INFEASIBLE, composed=True)
    engine = summarize(run_scenario(load_scenario('formation_etc', list(INFEASIBLE))))
    assert [w.split(':')[0] for w in engine['warnings']] == ['follower_1']
    report = build_report(out).data
    for got in (summary, report):
        assert got['warnings'] == engine['warnings']
        for name, v in engine['vehicles'].items():
            assert v['chattering_after_150s']['window_s'] == 5.0
            assert got['vehicles'][name]['chattering_after_150s'] == \
                v['chattering_after_150s'], name
        for name, f in engine['formation'].items():
            assert got['formation'][name]['slot_demand'] == f['slot_demand'], name
