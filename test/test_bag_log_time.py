"""Bags keep cause before effect: every message is logged at the simulated time it was
published (its step), and a delivery of the acoustic link, stamped with its sample time,
sits at its arrival step.

One run of formation_etc_acoustic through separate processes (the acoustic_channel node
publishes each delivery at its arrival step; the recorder takes its log time from the
channel status's cumulative count), checked against the arrival computed here by hand
from the modem's frame schedule and the vehicles' positions in the bag; the report's
latencies against the engine's; a bag of before (log time = stamp) reported as such; and
an external subscriber of ``auv-etc replay --clock`` receiving each delivery at its arrival
in simulated time.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim import graph_plan  # noqa: E402
from auv_sim.bags import cdr  # noqa: E402
from auv_sim.bags.bag import (AUV_ETC_METADATA, LOG_TIME_METADATA, BagWriter,  # noqa: E402
                              open_bag)
from auv_sim.bags.report import build_report  # noqa: E402
from auv_sim.sea.channel import transmissions  # noqa: E402
from auv_sim.engine import run_scenario  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402

OVERRIDES = ('duration=30',)
FOLLOWERS = ('follower_1', 'follower_2')


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('logtime') / 'run'
    summary = graphrun.run('formation_etc_acoustic', out, *OVERRIDES)
    return out, summary, load_scenario('formation_etc_acoustic', list(OVERRIDES))


def _messages(bag_dir, topics=None) -> dict:
    """topic -> [(log time ns, CDR)] in file order."""
    out: dict = {}
    with open_bag(bag_dir) as bag:
        for topic, log_ns, data in bag.messages(topics):
            out.setdefault(topic, []).append((log_ns, bytes(data)))
    return out


def _step(data, dt_ns: int) -> int:
    return (cdr.stamp_ns(data) + dt_ns // 2) // dt_ns


def _positions(msgs, topic, dt_ns: int) -> dict[int, tuple[float, float]]:
    """step -> (x, y) of an odometry topic."""
    return {_step(data, dt_ns): cdr.decode_odometry(data)[2:4] for _, data in msgs[topic]}


def hand_arrival_steps(scenario, msgs) -> dict[str, list[int]]:
    """Per follower, the arrival step of each frame the modem sent: the first step k at or
    after the end of its transmission with k dt >= end + range / 1500 m/s + 0.3 s, the
    range from the leader's position at the sample step (frozen at send time) to the
    follower's at step k. Losses are not decided here: the bag's deliveries are matched
    to their frames by sample step."""
    ch = scenario.channel
    assert (ch.sound_speed, ch.processing_delay) == (1500.0, 0.3)
    dt, dt_ns = scenario.dt, graph_plan.dt_ns(scenario)
    offers = [_step(d, dt_ns) for _, d in msgs[graph_plan.LEADER_VELOCITY_TOPIC]]
    frames = transmissions(ch, offers, list(FOLLOWERS), k_end=scenario.steps, dt=dt)
    leader = _positions(msgs, '/leader/odom', dt_ns)
    out = {}
    for f in FOLLOWERS:
        pos = _positions(msgs, f'/{f}/odom', dt_ns)
        arrivals = {}
        for fr in frames:
            xl, yl = leader[fr.sample_step]
            for k in range(math.ceil(fr.end / dt - 1e-9), scenario.steps + 1):
                xf, yf = pos[k]
                if k * dt + 1e-9 >= fr.end + math.hypot(xl - xf, yl - yf) / 1500.0 + 0.3:
                    arrivals[fr.sample_step] = k
                    break
        out[f] = arrivals
    return out


def test_each_delivery_is_logged_at_its_arrival_step_computed_by_hand(run):
    out, _, scenario = run
    msgs = _messages(out / 'bag')
    hand = hand_arrival_steps(scenario, msgs)
    dt_ns = graph_plan.dt_ns(scenario)
    for f in FOLLOWERS:
        got = msgs[graph_plan.acoustic_topic(f)]
        assert len(got) >= 5, f
        for log_ns, data in got:
            sample = _step(data, dt_ns)
            assert log_ns == hand[f][sample] * dt_ns, (f, sample)
            # at least 32 bytes at 80 bps (3.2 s) + 0.3 s after the sample (more when the
            # broadcast waited in the modem's queue)
            assert (log_ns - sample * dt_ns) / 1e9 >= 3.5
    # every other topic is published at the step of its stamp
    for topic, items in msgs.items():
        if topic.endswith('/acoustic/leader_velocity'):
            continue
        if topic == graph_plan.MARKERS_TOPIC:
            # an array with no header: its first marker's stamp, after the 4-byte length
            stamps = [int.from_bytes(data[8:12], 'little', signed=True) * 10**9
                      + int.from_bytes(data[12:16], 'little') for _, data in items]
        else:
            stamps = [cdr.stamp_ns(data) for _, data in items]
        assert [log for log, _ in items] == stamps, topic
    with open_bag(out / 'bag') as bag:
        name, key = LOG_TIME_METADATA
        assert bag.mcap_metadata(name)[key] == 'publication step'


def test_report_latencies_from_the_bag_alone_equal_the_engines(run):
    out, summary, scenario = run
    rep = build_report(out / 'bag')
    engine = run_scenario(scenario)
    for f in FOLLOWERS:
        link = engine.formation.followers[f]
        want = (link.delivery_steps - link.received_steps) * scenario.dt
        got = rep.data['acoustic_deliveries'][f]
        assert got['source'] == 'log time - stamp'
        assert got['deliveries'] == len(want)
        np.testing.assert_allclose(got['latencies_s'], want, rtol=0, atol=1e-9)
        # the held age at an arrival is that delivery's latency: the summary's held ages
        assert got['latency_s']['max'] <= summary['communication']['channel'][
            'held_age_s'][f]['max'] + 1e-9
    assert rep.data['communication']['channel'] == summary['communication']['channel']
    assert not [n for n in rep.notes if 'acoustic' in n]


def test_a_bag_of_before_says_its_log_times_are_sample_times(run, tmp_path):
    """The same bag written as the recorder did before (every log time = stamp, no
    ``log_time`` in the metadata): the report says so, and takes the latencies from the
    channel's status counts instead of computing zeros."""
    out, _, _ = run
    old = tmp_path / 'old'
    with open_bag(out / 'bag') as bag:
        meta = bag.mcap_metadata(AUV_ETC_METADATA)
        topics = {name: info.msgtype for name, info in bag.topics.items()}
        with BagWriter(old) as w:
            w.add_metadata(AUV_ETC_METADATA, {'scenario': meta['scenario']})
            cids = {name: w.add_topic(name, t) for name, t in topics.items()}
            for topic, _, data in bag.messages():
                w.write(cids[topic], cdr.stamp_ns(data), bytes(data))
    new, before = build_report(out / 'bag'), build_report(old)
    note = [n for n in before.notes if 'log times of the acoustic deliveries' in n]
    assert len(note) == 1 and 'sample times' in note[0] and 'status counts' in note[0]
    for f in FOLLOWERS:
        b = before.data['acoustic_deliveries'][f]
        assert b['source'] == 'acoustic channel status counts'
        assert b['latencies_s'] == new.data['acoustic_deliveries'][f]['latencies_s']
        assert min(b['latencies_s']) > 3.0


def test_replay_with_clock_delivers_at_the_arrival_time(run, rosprocs, tmp_path):
    """An external subscriber of ``auv-etc replay --clock`` receives each delivery when
    the replayed clock shows its arrival, not its sample time 3.5 s earlier."""
    out, _, scenario = run
    topics = [graph_plan.acoustic_topic(f) for f in FOLLOWERS]
    msgs = _messages(out / 'bag', topics)
    n = sum(len(v) for v in msgs.values())
    got_file = tmp_path / 'got.json'
    # idle: the replay's clock ticks at 200 Hz until it ends, so 3 s of silence is its end
    args = ['--out', str(got_file), '--timeout', '120', '--idle', '3']
    for t in topics:
        args += ['--topic', f'{t}=geometry_msgs/msg/TwistStamped']
    args += ['--topic', '/clock=rosgraph_msgs/msg/Clock']
    lis = rosprocs.python('listener', 'test/replay_listener.py', *args)
    lis.wait_for_log('listening', 30)
    rate, hz = 4.0, 200.0
    rp = rosprocs.start('replay', [str(Path(sys.executable).with_name('auv-etc')), 'replay',
                                   str(out / 'bag'), '--rate', str(rate), '--clock', str(hz),
                                   '--topics', *topics, '--wait-for-subscribers',
                                   str(len(topics) + 1), '--no-progress'])
    assert rp.wait(120) == 0, rp.tail()
    assert lis.wait(120) == 0, lis.tail()
    got = json.loads(got_file.read_text())['messages']
    clock = np.array([(recv, stamp) for topic, recv, stamp, _ in got if topic == '/clock'])
    deliveries = [(recv, stamp) for topic, recv, stamp, _ in got if topic != '/clock']
    assert len(deliveries) == n
    arrival = {}
    for t in topics:
        for log_ns, data in msgs[t]:
            arrival.setdefault(cdr.stamp_ns(data), []).append(log_ns / 1e9)
    for recv, stamp in deliveries:
        # simulated time on the replayed clock when it came (clock samples around it)
        sim = np.interp(recv, clock[:, 0], clock[:, 1] / 1e9)
        want = min(arrival[stamp], key=lambda a: abs(a - sim))
        assert abs(sim - want) < 0.2, (stamp / 1e9, sim, want)
        assert sim - stamp / 1e9 > 3.0


def test_only_the_acoustic_deliveries_are_stamped_other_than_their_step():
    """The topic plan names every topic whose stamp is not its publication step, with the
    status count the recorder logs it by; with the ideal link there is none."""
    sea = load_scenario('formation_etc_acoustic')
    layout = graph_plan.channel_status(sea)
    status = graph_plan.status_topic(graph_plan.CHANNEL_NODE)
    assert graph_plan.publication_counters(sea) == {
        graph_plan.acoustic_topic(f): (status, layout.index(f'{f}.delivered'))
        for f in FOLLOWERS}
    assert graph_plan.publication_counters(load_scenario('formation_etc')) == {}
