"""``auv-etc report``: numbers against bags of known contents and against the engine,
damaged bags from a recorder killed with SIGKILL, bad input; always through a real
subprocess of ``.venv/bin/auv-etc``."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import bagfactory as bf
from rosproc import REPO

AUV_ETC = str(Path(sys.executable).with_name('auv-etc'))


def report(*args, timeout=120):
    """Run ``auv-etc report ARGS``: (returncode, stdout, stderr)."""
    proc = subprocess.run([AUV_ETC, 'report', *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)
    return proc.returncode, proc.stdout, proc.stderr


def report_json(*args, **kw) -> dict:
    rc, out, err = report(*args, '--json', **kw)
    assert rc == 0, err
    assert 'Traceback' not in err
    return json.loads(out)


def assert_clean_failure(rc, out, err, *needles):
    assert rc == 2, (rc, out, err)
    assert 'Traceback' not in err and 'Traceback' not in out
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]


def _close(a, b, tol=1e-9):
    """Deep equality of JSON values, floats within tol (relative/absolute)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (a, b)
        for k in a:
            _close(a[k], b[k], tol)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), (a, b)
        for x, y in zip(a, b):
            _close(x, y, tol)
    elif isinstance(a, float) or isinstance(b, float):
        assert a is not None and b is not None, (a, b)
        assert math.isclose(a, b, rel_tol=tol, abs_tol=tol), (a, b)
    else:
        assert a == b, (a, b)


# --------------------------------------------------------------------- known contents

@pytest.fixture(scope='module')
def known_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('known') / 'bag'
    spec = bf.write_bag(path, bf.Spec(dt=0.1, duration=6.0, tau_u_every=3, tau_r_every=4,
                                      broadcast_every=5))
    return path, spec


def test_counts_bytes_cost_and_events_of_a_known_bag(known_bag):
    path, spec = known_bag
    d = report_json(path)
    expected = bf.expected_counts(spec)
    assert {t: v['messages'] for t, v in d['bag']['topics'].items()} == expected
    # bytes: what an independent reader (rosbags) says each payload is
    from rosbags.highlevel import AnyReader

    sizes = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            sizes[conn.topic] = sizes.get(conn.topic, 0) + len(raw)
    assert {t: v['bytes'] for t, v in d['bag']['topics'].items()} == sizes
    assert d['bag']['complete'] is True and d['bag']['damage'] is None
    assert d['bag']['messages'] == sum(expected.values())
    assert d['bag']['duration'] == pytest.approx(spec.duration)

    n = spec.steps
    broadcasts = spec.events(spec.broadcast_every)
    c = d['communication_cost']
    assert c['messages'] == len(broadcasts) == expected['/formation/leader_velocity']
    assert c['bytes'] == sizes['/formation/leader_velocity']
    assert c['baseline_messages'] == n + 1
    assert c['saved_fraction'] == pytest.approx(1 - len(broadcasts) / (n + 1))
    assert c['published_by_broadcaster'] == len(broadcasts)
    # a broadcast sampled at k is visible at k + 1: the last status counts those <= N - 1
    received = len([k for k in broadcasts if k <= n - 1])
    assert c['received_by_follower'] == {f: received for f in spec.followers}
    assert c['min_interval'] == c['max_interval'] == pytest.approx(spec.broadcast_every * spec.dt)

    for v in spec.vehicles:
        for ch, every in (('tau_u', spec.tau_u_every), ('tau_r', spec.tau_r_every)):
            s = d['actuator_events'][v][ch]
            ks = spec.events(every)
            assert s['count'] == len(ks)
            assert s['min_interval'] == s['max_interval'] == s['median_interval'] == \
                pytest.approx(every * spec.dt)
            assert s['mean_interval'] == pytest.approx(every * spec.dt)
            assert s['last_time'] == pytest.approx(ks[-1] * spec.dt)
            assert s['first_time'] == 0.0
    # no scenario.json beside a bag from elsewhere: bag numbers, no run summary, a note
    assert 'vehicles' not in d
    assert any('scenario' in note for note in d['notes'])


def test_text_report_of_a_known_bag(known_bag):
    path, spec = known_bag
    rc, out, err = report(path)
    assert rc == 0, err
    assert 'complete' in out.splitlines()[0]
    assert '/formation/leader_velocity' in out
    assert 'saved' in out and 'follower_1 received' in out
    assert 'leader tau_u' in out


def test_foreign_bag_with_an_unknown_type_on_a_foreign_topic_is_counted(tmp_path):
    """Plain rosbag2 bags from elsewhere: topics this project does not define are counted,
    never decoded, whatever their type."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / 'foreign'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/lidar/points_custom', 'acme_msgs/msg/Blob',
                                msgdef='uint8[] data', rihs01='RIHS01_' + '0' * 64)
        odom = w.add_connection('/leader/odom', 'nav_msgs/msg/Odometry', typestore=bf.TS)
        spec = bf.Spec()
        for k in range(7):
            w.write(conn, k * 10**8, b'\x00\x01\x00\x00' + bytes(4 + k))
            w.write(odom, k * 10**8, bytes(bf.TS.serialize_cdr(bf.odom(spec, 'leader', k),
                                                               'nav_msgs/msg/Odometry')))
    d = report_json(path)
    assert d['bag']['topics']['/lidar/points_custom'] == {
        'type': 'acme_msgs/msg/Blob', 'messages': 7, 'bytes': sum(8 + k for k in range(7))}
    assert d['bag']['topics']['/leader/odom']['messages'] == 7
    assert d['communication_cost'] is None and d['actuator_events'] == {}


# --------------------------------------------------------------------- against the engine

def _launcher_run(tmp_path, name, *sets):
    out = tmp_path / name
    args = [AUV_ETC, 'run', 'formation_etc', '--out', str(out), '--json', '--quiet']
    for s in sets:
        args += ['--set', s]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads(proc.stdout)


ENGINE_SETS = ('duration=6', 'actuator_trigger.kind=relative')


@pytest.fixture(scope='module')
def graph_run(tmp_path_factory):
    """A real graph run (launcher, one process per node) with both triggers on."""
    return _launcher_run(tmp_path_factory.mktemp('graph'), 'etc', *ENGINE_SETS)


def sim_json(*sets) -> dict:
    """``auv-etc sim formation_etc --set ... --json``: the in-process engine's summary."""
    args = [AUV_ETC, 'sim', 'formation_etc', '--json']
    for s in sets:
        args += ['--set', s]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_report_equals_the_engine_for_the_same_scenario(graph_run):
    run_dir, _ = graph_run
    d = report_json(run_dir / 'bag')
    engine = sim_json(*ENGINE_SETS)
    assert set(engine) <= set(d)
    # the one value only a bag knows: serialized bytes on the link (the engine says null)
    assert engine['communication']['leader_velocity'].pop('bytes') is None
    assert d['communication']['leader_velocity'].pop('bytes') == \
        d['communication_cost']['bytes'] > 0
    for key in engine:
        _close(engine[key], d[key], tol=1e-6)
    # the bag's own numbers agree with the engine's event bookkeeping
    for v, entry in engine['vehicles'].items():
        for ch, st in entry['actuator_updates'].items():
            got = d['actuator_events'][v][ch]
            assert got['count'] == st['count']
            _close(st['max_interval'], got['max_interval'], 1e-9)
            _close(st['min_interval'], got['min_interval'], 1e-9)
            _close(st['last_time'], got['last_time'], 1e-9)
    lv = engine['communication']['leader_velocity']
    c = d['communication_cost']
    assert c['messages'] == lv['messages'] == c['published_by_broadcaster']
    assert c['received_by_follower'] == {f: e['broadcasts_received']
                                         for f, e in engine['formation'].items()}
    assert c['baseline_messages'] == engine['steps'] + 1
    assert d['bag']['complete'] and not d['notes']


def test_plots_from_the_bag_alone(graph_run, tmp_path):
    run_dir, _ = graph_run
    rc, out, err = report(run_dir / 'bag', '--plots', tmp_path / 'figs')
    assert rc == 0, err
    names = sorted(p.name for p in (tmp_path / 'figs').glob('*.png'))
    for expected in ('trajectory.png', 'errors.png', 'communication.png',
                     'inputs_leader.png', 'events_follower_1.png'):
        assert expected in names
    assert all((tmp_path / 'figs' / n).stat().st_size > 10_000 for n in names)


def test_compare_two_runs(graph_run, tmp_path):
    run_dir, _ = graph_run
    base_dir, _ = _launcher_run(tmp_path, 'continuous', 'duration=6',
                                'communication_trigger.kind=continuous')
    rc, out, err = report(base_dir / 'bag', '--compare', run_dir / 'bag', '--plots',
                          tmp_path / 'cmp')
    assert rc == 0, err
    assert 'saved by B' in out and 'error paid' in out
    # the other way round, B (the every-step baseline) costs more than A
    rc, out, err = report(run_dir / 'bag', '--compare', base_dir / 'bag')
    assert rc == 0, err
    assert '% more in B' in out and 'saved by B' not in out.split('actuator updates')[0]
    fig = tmp_path / 'cmp' / 'compare.png'
    assert fig.stat().st_size > 20_000
    d = report_json(base_dir / 'bag', '--compare', run_dir / 'bag')
    cmp = d['comparison']['communication']
    assert cmp['messages'] == [601, d['b']['communication_cost']['messages']]
    assert cmp['messages_saved'] == 601 - cmp['messages'][1] > 0
    for v, u in d['comparison']['actuator_updates'].items():
        assert u['updates'][0] == 2 * 601 > u['updates'][1]
    for f in ('follower_1', 'follower_2'):
        row = d['comparison']['formation'][f]
        assert row['final_error_m_paid'] == pytest.approx(
            row['final_error_m'][1] - row['final_error_m'][0])


def test_the_run_folder_is_reported_as_its_bag(graph_run, tmp_path):
    """``auv-etc report`` takes the folder ``auv-etc run`` printed as well as its bag/,
    for the first run and for ``--compare``."""
    run_dir, _ = graph_run
    by_folder = report_json(run_dir)
    assert by_folder == report_json(run_dir / 'bag')
    assert by_folder['bag']['path'] == str(run_dir / 'bag') and not by_folder['notes']
    d = report_json(run_dir, '--compare', run_dir)
    assert d['comparison']['communication']['messages'] == [
        by_folder['communication_cost']['messages']] * 2
    (tmp_path / 'odd').mkdir()
    (tmp_path / 'odd' / 'scenario.json').write_text('{}')
    assert_clean_failure(*report(run_dir, '--compare', tmp_path / 'odd'),
                         str(tmp_path / 'odd'), 'neither a bag', 'nor a run folder')


def test_the_bag_alone_carries_its_scenario(graph_run, tmp_path):
    """The recorder stored the run's scenario in the bag (MCAP metadata auv_etc/scenario):
    the bag copied anywhere, without scenario.json, gives the same summary, and the bag's
    own scenario wins over a scenario.json that says something else."""
    import shutil

    from auv_sim.bags.bag import open_bag
    from auv_sim.scenario import load_scenario, scenario_to_dict

    run_dir, _ = graph_run
    with open_bag(run_dir / 'bag') as bag:
        stored = json.loads(bag.mcap_metadata('auv_etc')['scenario'])
    assert stored == json.loads((run_dir / 'scenario.json').read_text())
    alone = tmp_path / 'elsewhere' / 'copy'
    shutil.copytree(run_dir / 'bag', alone)
    expected = report_json(run_dir)
    got = report_json(alone)
    assert not got['notes']
    for key in ('steps', 'vehicles', 'formation', 'communication'):
        assert got[key] == expected[key], key
    other = load_scenario('formation_etc', ['duration=2'])
    (alone.parent / 'scenario.json').write_text(json.dumps(scenario_to_dict(other)))
    assert report_json(alone)['steps'] == expected['steps'] == 600


def test_older_bags_fall_back_to_scenario_json(tmp_path):
    """A bag without the metadata record (written before it existed): scenario.json of the
    run folder; without one, the counts and a note saying what is missing (exit 0)."""
    from auv_sim.scenario import load_scenario, scenario_to_dict

    scenario = load_scenario('formation_etc', ['duration=1'])
    run = tmp_path / 'run'
    bf.write_fast_run_bag(run / 'bag', scenario)
    (run / 'scenario.json').write_text(json.dumps(scenario_to_dict(scenario)))
    d = report_json(run)
    assert d['steps'] == 100 and not d['notes']
    (run / 'scenario.json').unlink()
    d = report_json(run)
    assert 'steps' not in d and d['bag']['topics']['/leader/odom']['messages'] == 101
    assert any('holds no scenario and there is no scenario.json' in n for n in d['notes'])


def test_a_400_s_bag_is_summarised_in_a_few_seconds(tmp_path):
    from auv_sim.scenario import load_scenario

    scenario = load_scenario('formation_etc')
    assert scenario.duration == 400.0
    counts = bf.write_fast_run_bag(tmp_path / 'bag', scenario)
    start = time.monotonic()
    d = report_json(tmp_path / 'bag', '--scenario', 'formation_etc')
    elapsed = time.monotonic() - start
    assert {t: v['messages'] for t, v in d['bag']['topics'].items()} == counts
    assert d['steps'] == 40000 and d['communication']['leader_velocity']['messages'] == 1601
    # a few seconds on an idle machine (about 4.5 s here); generous for a shared CI box
    assert elapsed < 20.0, elapsed


# --------------------------------------------------------------------- damaged bags

def _start_recorder(rosprocs, out, extra=()):
    import ros_publisher as rp

    topics = list(rp.TOPICS)
    args = ['--ros-args', '-p', f'topics:={json.dumps(topics)}',
            '-p', f'types:={json.dumps([rp.TOPICS[t] for t in topics])}',
            '-p', f'output:={out}', *extra]
    rec = rosprocs.python('recorder', 'auv_sim.graph.recorder_node', *args)
    rec.wait_for_log('recording', 30)
    return rec


def test_recorder_killed_mid_recording(rosprocs, tmp_path):
    """SIGKILL a real recorder while a publisher streams: the report recovers every
    message up to the damage, says so, still reports, exit 0."""
    import ros_publisher as rp

    out = tmp_path / 'bag'
    rec = _start_recorder(rosprocs, out, ['-p', 'chunk_size:=32768'])
    count = 20000
    pub = rosprocs.python('publisher', 'test/ros_publisher.py', '--count', str(count),
                          '--rate', '2000')
    rec.wait_for_log('recorder ready', 30)
    # kill in the middle of the stream
    time.sleep(3.0)
    assert pub.alive() and 'published' not in pub.log()
    rec.send_signal(signal.SIGKILL)
    rec.wait(10)
    pub.stop()
    assert not (out / 'metadata.yaml').exists()
    from auv_sim.bags.bag import open_bag

    with open_bag(out) as bag:
        recovered = bag.message_count
        counts = bag.counts()
    expected = rp.expected_counts(count)
    assert 0 < counts['/clock'] < count

    rc, text, err = report(out)
    assert rc == 0, err
    assert 'INCOMPLETE' in text.splitlines()[0]
    assert f'recovered {recovered} messages' in err
    d = report_json(out)
    assert d['bag']['complete'] is False and d['bag']['damage']
    assert d['bag']['messages'] == recovered
    for topic, n in counts.items():
        assert d['bag']['topics'][topic]['messages'] == n <= expected[topic]
    # the thruster topic is every third step of the prefix that was recorded
    s = d['actuator_events']['leader']['tau_u']
    assert s['count'] == counts['/leader/thruster/surge_force']
    assert s['min_interval'] == s['max_interval'] == pytest.approx(3 * rp.DT_NS / 1e9)
    assert any('INCOMPLETE' in note and str(recovered) in note for note in d['notes'])


def test_recorder_killed_in_a_graph_run_still_gives_the_summary(graph_run, tmp_path):
    """The recorded part of a real run, killed before its end, keeps the sim keys for the
    recovered steps, equal to the engine's run of that length."""
    import shutil

    run_dir, _ = graph_run
    # what a SIGKILL leaves of the same run: its messages, in the recorder's order, in
    # small chunks, the file cut in its data section (no summary, footer, metadata.yaml)
    from auv_sim.bags.bag import BagWriter, open_bag

    cut = tmp_path / 'run'
    cut.mkdir()
    shutil.copy(run_dir / 'scenario.json', cut / 'scenario.json')
    with open_bag(run_dir / 'bag') as bag, BagWriter(cut / 'full', chunk_size=65536) as w:
        ids = {name: w.add_topic(name, info.msgtype,
                                 offered_qos_profiles=info.offered_qos_profiles,
                                 type_hash=info.type_hash, msgdef=info.msgdef)
               for name, info in bag.topics.items()}
        for topic, t, data in bag.messages():
            w.write(ids[topic], t, data)
    (cut / 'bag').mkdir()
    raw = (cut / 'full' / 'full_0.mcap').read_bytes()
    (cut / 'bag' / 'bag_0.mcap').write_bytes(raw[: int(len(raw) * 0.6)])
    d = report_json(cut / 'bag')
    assert d['bag']['complete'] is False
    k_last = d['steps']
    assert 0 < k_last < 600
    assert any(f'steps 0..{k_last}' in note for note in d['notes'])
    engine = sim_json(*ENGINE_SETS, f'duration={k_last * 0.01:.2f}')
    _close(engine['vehicles'], d['vehicles'], tol=1e-6)


def test_damage_between_a_status_and_its_command_ends_the_recovered_steps_before_it(
        graph_run, tmp_path):
    """The cut can fall between a controller's status of step k and a command of k (the
    recorder writes them as they arrive): the bag then holds every per-step topic of k
    but not that command. Made here by hand: the messages of the run up to the last
    thruster command in its first 60 %, that command left out, as the bag of a run
    stopped there. The recovered steps end before its step, where the controllers' event
    counts are the commands in the bag, and equal the engine's run of that length."""
    import shutil

    from auv_sim.bags.bag import BagWriter, open_bag

    run_dir, _ = graph_run
    cut = tmp_path / 'run'
    cut.mkdir()
    shutil.copy(run_dir / 'scenario.json', cut / 'scenario.json')
    with open_bag(run_dir / 'bag') as bag:
        topics = dict(bag.topics)
        msgs = list(bag.messages())
    head = msgs[: int(len(msgs) * 0.6)]
    # the last step whose every per-step topic is in the head: what the recovery gave
    # before it checked the commands
    every_step = {t for t in topics if t.endswith('/odom') or (
        t.startswith('/sim/') and t.endswith('/status') and 'recorder' not in t)}
    last = {t: 0 for t in every_step}
    for topic, t, _ in head:
        if topic in every_step:
            last[topic] = max(last[topic], t)
    k_full = min(last.values()) // 10_000_000
    step = lambda t: (t + 5_000_000) // 10_000_000  # noqa: E731
    dropped = max(i for i, (topic, t, _) in enumerate(head)
                  if '/thruster/' in topic and step(t) <= k_full)
    k_dropped = step(head[dropped][1])
    assert 0 < k_dropped <= k_full
    with BagWriter(cut / 'bag', chunk_size=65536) as w:
        ids = {name: w.add_topic(name, info.msgtype,
                                 offered_qos_profiles=info.offered_qos_profiles,
                                 type_hash=info.type_hash, msgdef=info.msgdef)
               for name, info in topics.items()}
        for i, (topic, t, data) in enumerate(head):
            if i != dropped:
                w.write(ids[topic], t, data)
    # a whole bag of a run stopped early: the report's recovered path
    d = report_json(cut / 'bag')
    k_last = d['steps']
    assert 0 < k_last < k_dropped, (k_last, k_dropped)
    engine = sim_json(*ENGINE_SETS, f'duration={k_last * 0.01:.2f}')
    _close(engine['vehicles'], d['vehicles'], tol=1e-6)


def test_recorder_killed_before_any_chunk_was_written(rosprocs, tmp_path):
    """Killed right at the start: the file holds the MCAP header (mcap's Writer puts schemas
    and channels into the open chunk). Killed after 50 steps with a 4 MiB chunk still open:
    the same, nothing but the header on disk. Both: one clear line, exit 2."""
    out = tmp_path / 'bag'
    rec = _start_recorder(rosprocs, out)
    rec.send_signal(signal.SIGKILL)
    rec.wait(10)
    assert_clean_failure(*report(out), 'no readable message')

    out2 = tmp_path / 'bag2'
    rec = _start_recorder(rosprocs, out2)
    pub = rosprocs.python('publisher2', 'test/ros_publisher.py', '--count', '50')
    rec.wait_for_log('recorder ready', 30)
    pub.wait_for_log('published 50 steps', 30)
    time.sleep(0.5)
    rec.send_signal(signal.SIGKILL)
    rec.wait(10)
    pub.stop()
    assert next(out2.glob('*.mcap')).stat().st_size > 0
    assert_clean_failure(*report(out2), 'no readable message')


# --------------------------------------------------------------------- bad input

def test_not_a_bag(tmp_path):
    (tmp_path / 'notes.txt').write_text('hello\n')
    assert_clean_failure(*report(tmp_path / 'notes.txt'), 'not an MCAP file')


def test_empty_directory(tmp_path):
    (tmp_path / 'empty').mkdir()
    assert_clean_failure(*report(tmp_path / 'empty'), 'empty directory')


def test_directory_without_a_bag(tmp_path):
    (tmp_path / 'd').mkdir()
    (tmp_path / 'd' / 'readme.md').write_text('x')
    assert_clean_failure(*report(tmp_path / 'd'), str(tmp_path / 'd'), 'neither a bag',
                         'nor a run folder', 'no bag/')


def test_missing_path(tmp_path):
    assert_clean_failure(*report(tmp_path / 'nope'), 'no such file')


def test_unknown_message_type_on_a_project_topic(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / 'odd'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/leader/odom', 'acme_msgs/msg/Odom', msgdef='float64 x',
                                rihs01='RIHS01_' + '1' * 64)
        w.write(conn, 0, b'\x00\x01\x00\x00' + bytes(8))
    assert_clean_failure(*report(path), '/leader/odom', 'acme_msgs/msg/Odom')


def test_plots_of_a_bag_without_the_topics_they_need(tmp_path):
    path = tmp_path / 'nostatus'
    bf.write_bag(path, bf.Spec(dt=0.01, duration=0.5, statuses=False))
    assert_clean_failure(*report(path, '--scenario', 'formation_etc', '--plots', tmp_path / 'f'),
                         'cannot draw the figures', 'missing')
    assert not list((tmp_path / 'f').glob('*.png')) if (tmp_path / 'f').exists() else True
    # without --plots the same bag still reports its counts
    d = report_json(path)
    assert d['bag']['topics']['/leader/odom']['messages'] == 51


def test_unknown_scenario_option(tmp_path, known_bag):
    path, _ = known_bag
    rc, out, err = report(path, '--scenario', 'no_such_preset')
    assert_clean_failure(rc, out, err, 'no_such_preset')


def test_report_does_not_start_ros(known_bag):
    """No rclpy import on the report path."""
    path, _ = known_bag
    code = ('import sys; from auv_sim.bags import report; rc = report.main([sys.argv[1], "--json"]);'
            'assert "rclpy" not in sys.modules, "rclpy imported"; sys.exit(rc)')
    proc = subprocess.run([sys.executable, '-c', code, str(path)], capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['bag']['complete'] is True


def test_numbers_match_interval_stats():
    from auv_sim.bags.report import interval_stats

    s = interval_stats(np.array([0, 10, 30, 60], dtype=np.int64) * 10**7)
    assert s['count'] == 4 and s['min_interval'] == 0.1 and s['max_interval'] == 0.3
    assert s['mean_interval'] == pytest.approx(0.2) and s['median_interval'] == 0.2
    assert interval_stats(np.zeros(0, np.int64))['last_time'] is None


def test_animation_from_the_bag_alone(graph_run, tmp_path):
    """Issue 19.5: ``auv-etc report BAG --animate FILE``, a frame per row of the film's
    steps of the record the bag gives."""
    from PIL import Image

    from auv_sim.bags.bag_record import record_from_bag
    from auv_sim.results.animate import frame_steps

    run_dir, _ = graph_run
    rc, _, err = report(run_dir / 'bag', '--animate', tmp_path / 'film.gif')
    assert rc == 0, err
    with Image.open(tmp_path / 'film.gif') as gif:
        assert gif.n_frames == len(frame_steps(record_from_bag(run_dir / 'bag'), fps=10.0,
                                               speed=20.0))
    rc, out, err = report(run_dir / 'bag', '--animate', tmp_path / 'film.avi')
    assert_clean_failure(rc, out, err, 'film.avi')


def test_the_run_gives_the_cpu_per_step_of_each_kind_of_node(graph_run, tmp_path):
    """Issue 19.3: ``auv-etc run`` gives (JSON) and prints (text) the CPU per step of each
    kind of node: the mean over its nodes of their CPU from step 0 to the last step."""
    import re

    _, summary = graph_run
    cpu = summary['graph']['cpu_per_step_us']
    steps = summary['steps']
    assert {k: c['nodes'] for k, c in cpu.items()} == {
        'recorder': 1, 'controller': 3, 'broadcaster': 1, 'guidance': 2, 'plant': 1}
    # per node and step, over the steps from the launcher's first sight of the run going
    # (a 0.1 s poll) to the last: one count of steps for every kind
    counted = {kind: 1e6 * c['total_s'] / c['nodes'] / c['mean'] for kind, c in cpu.items()}
    assert all(c['mean'] > 0 for c in cpu.values()), cpu
    n = round(counted['plant'])
    assert 0 < n <= steps
    for kind, m in counted.items():
        assert m == pytest.approx(n, abs=1e-6), kind
    proc = subprocess.run([AUV_ETC, 'run', 'formation_etc', '--set', 'duration=1',
                           '--out', str(tmp_path / 'run')], capture_output=True, text=True,
                          timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith('CPU per step: '))
    printed = dict(re.findall(r'(\w+) \d+ us(?: \(x(\d+)\))?', line))
    assert printed == {'recorder': '', 'controller': '3', 'broadcaster': '', 'guidance': '2',
                       'plant': ''}, line
