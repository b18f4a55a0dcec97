"""The viewers' markers (``/sim/markers``) and the Foxglove layout in doc/figures/ (issue 19.5).

One 10 s formation_etc_acoustic graph run with markers (the default, every 0.5 s) and one
without (``markers_period=0``), and a full-length single-vehicle run (the recorder's
progress must not stall on them): the markers are in the bag at the planned steps, each
vehicle's arrow at its true pose and each slot at the true slot; every topic the layout
names is in the bag; and the two runs' records are the same bit for bit (the markers
move nothing else).
"""
from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim import graph_plan  # noqa: E402
from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.bags.bag_record import record_from_bag  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402

LAYOUT = Path(__file__).resolve().parents[1] / 'doc' / 'figures' / 'foxglove_layout.json'
RUN = ('duration=10',)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp('markers')
    graphrun.run('formation_etc_acoustic', base / 'with', *RUN)
    graphrun.run('formation_etc_acoustic', base / 'without', *RUN, 'markers_period=0')
    return base / 'with', base / 'without'


def layout_topics(layout: dict) -> set[str]:
    """Every topic the layout names: the 3D panels' topics, the plots' message paths'."""
    out = set()
    for panel, cfg in layout['configById'].items():
        out |= set(cfg.get('topics', {}))
        for p in cfg.get('paths', []):
            out.add(re.match(r'(/[^.]+)', p['value'])[1])
    return out


def test_markers_at_their_steps_with_the_true_poses(runs):
    sc = load_scenario('formation_etc_acoustic', list(RUN))
    every = graph_plan.markers_every(sc)
    assert every == 50
    record = record_from_bag(runs[0] / 'bag')
    with open_bag(runs[0] / 'bag') as bag:
        decode = bag.decoder(graph_plan.MARKERS_TOPIC)
        raw = list(bag.messages(graph_plan.MARKERS_TOPIC))
        msgs = [decode(d) for _, _, d in raw]
    assert len(msgs) == sc.steps // every + 1                   # steps 0, 50, ..., 1000
    # logged at their step, as every message of the bag (the array has no header: its
    # first marker's stamp)
    assert [t for _, t, _ in raw] == [j * every * graph_plan.dt_ns(sc) for j in range(len(raw))]
    names = [v.name for v in sc.vehicles]
    for j, msg in enumerate(msgs):
        k = j * every
        stamp = msg.markers[0].header.stamp
        assert stamp.sec * 10**9 + stamp.nanosec == k * graph_plan.dt_ns(sc)
        arrows = {m.id: m for m in msg.markers if m.ns == 'vehicles'}
        slots = {m.id: m for m in msg.markers if m.ns == 'slots'}
        assert {m.header.frame_id for m in msg.markers} == {'world'}
        for i, n in enumerate(names):
            x, y, psi = record.vehicles[n].state[k, :3]
            a = arrows[i].pose
            assert (a.position.x, a.position.y) == (x, y)
            yaw = 2 * math.atan2(a.orientation.z, a.orientation.w)
            assert math.remainder(yaw - psi, 2 * math.pi) == pytest.approx(0, abs=1e-12)
            if n in record.formation.followers:
                np.testing.assert_allclose(
                    (slots[i].pose.position.x, slots[i].pose.position.y),
                    record.formation.followers[n].slot[k], rtol=0, atol=1e-9)


def test_every_topic_of_the_foxglove_layout_is_in_our_bag(runs):
    layout = json.loads(LAYOUT.read_text())
    topics = layout_topics(layout)
    assert graph_plan.MARKERS_TOPIC in topics and len(topics) >= 6
    with open_bag(runs[0] / 'bag') as bag:
        missing = topics - set(bag.topics)
    assert not missing, missing


def test_the_markers_move_nothing_else(runs):
    with_, without = (record_from_bag(r / 'bag') for r in runs)
    with open_bag(runs[1] / 'bag') as bag:
        assert graph_plan.MARKERS_TOPIC not in bag.topics
    with open_bag(runs[0] / 'bag') as a, open_bag(runs[1] / 'bag') as b:
        counts = {t: n for t, n in a.counts().items() if t != graph_plan.MARKERS_TOPIC}
        assert counts == b.counts()
    for name, v in with_.vehicles.items():
        w = without.vehicles[name]
        for field in ('state', 'reference', 'tau_held', 'tau_continuous', 'error'):
            np.testing.assert_array_equal(getattr(v, field), getattr(w, field), err_msg=name)
    np.testing.assert_array_equal(with_.formation.broadcast_steps,
                                  without.formation.broadcast_steps)
    for f, link in with_.formation.followers.items():
        np.testing.assert_array_equal(link.delivery_steps,
                                      without.formation.followers[f].delivery_steps)


def test_a_bad_markers_period_exits_2_naming_the_key():
    import subprocess

    p = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc', '--set',
                        'markers_period=-1'], capture_output=True, text=True,
                       env=graphrun.env(), cwd=str(graphrun.REPO))
    assert p.returncode == 2 and 'markers_period' in p.stderr, p.stderr


def test_a_run_of_one_vehicle_with_markers_goes_to_its_end(tmp_path):
    # the recorder reports its progress by the stamps of the topics of every step; the
    # markers' (an array: no header of its own) once read their sequence length as a
    # stamp and stalled a one-vehicle run at step 700 (recorder "at step 200")
    summary = graphrun.run('stabilize', tmp_path / 'run', 'duration=30')
    assert summary['graph']['real_time_factor'] > 0
    with open_bag(tmp_path / 'run' / 'bag') as bag:
        assert bag.counts()[graph_plan.MARKERS_TOPIC] == 3000 // 50 + 1
