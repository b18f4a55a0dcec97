"""A bag of ``auv-etc run`` read back into a :class:`~auv_sim.results.record.RunRecord`.

No rclpy: reads with :func:`auv_sim.bags.bag.open_bag` and decodes the few fixed-layout
messages it needs with ``struct`` (CDR, little or big endian), about ten times faster than
a generic deserializer on the ~10^5 messages of a formation run.

What comes from where (the topic table of doc/explanation/design.md):

- ``state``: ``/<v>/odom`` (x, y, yaw of the quaternion, unwrapped, u, v, r), or
  ``/<v>/ground_truth`` when the sensors are noisy (the record's state is the true one);
- ``current`` (``current:``): linear x, y of ``/sim/current``, the current's world velocity;
- ``reference``, ``error``, ``tau_continuous``, ``tau_held``:
  ``/sim/<v>_controller/status``;
- ``events``: the stamps of the messages on ``/<v>/thruster/surge_force`` and
  ``/<v>/thruster/yaw_moment`` (one message per actuator update);
- formation: broadcasts = the messages on ``/formation/leader_velocity``; per follower
  slot, leader velocity used and broadcasts received from ``/sim/<f>_guidance/status``;
- acoustic channel: per follower the deliveries on ``/<f>/acoustic/leader_velocity``
  (stamp = sample step) and their arrival steps from the cumulative counts of
  ``/sim/acoustic_channel/status``, whose last status gives ``FormationRecord.channel``.

``meta['leader_velocity_counts']`` holds the number of broadcasts as published (the
broadcaster's last status), as received (each guidance node's last status) and as found in
the bag; ``meta['topic_counts']`` every topic's message count.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from auv_sim.bags import cdr

from auv_sim import graph_plan
from auv_sim.results.record import (CHANNELS, FollowerLink, FormationRecord, RunRecord,
                                    VehicleRecord, slot_behind_true_leader,
                                    slot_from_pose)
from auv_sim.validation import AuvEtcError

SCENARIO_FILE = 'scenario.json'
#: The bag's folder inside a run folder of ``auv-etc run`` (beside params/, logs/,
#: scenario.json).
RUN_BAG = 'bag'


class BagRecordError(AuvEtcError):
    """The bag lacks what a run record needs (topic missing, steps missing)."""


# -- where the bag and its scenario are --------------------------------------------------
def locate_bag(path) -> Path:
    """The bag a user names: a bag (a directory with metadata.yaml or .mcap files, or a
    ``.mcap`` file) or the run folder ``auv-etc run`` printed (its ``bag/``).

    A missing path, a file or an empty directory is returned as it is (
    :func:`auv_sim.bags.bag.open_bag` says what is wrong with it).

    Raises
    ------
    BagError
        A directory that is neither a bag nor a run folder.
    """
    from auv_sim.bags.bag import BagError

    path = Path(path)
    if not path.is_dir():
        return path
    entries = list(path.iterdir())
    if not entries or (path / 'metadata.yaml').is_file() or any(
            p.suffix == '.mcap' and p.is_file() for p in entries):
        return path
    if (path / RUN_BAG).is_dir():
        return path / RUN_BAG
    raise BagError(f'{path}: neither a bag (no metadata.yaml, no .mcap file) nor a run folder '
                   f'of auv-etc run (no {RUN_BAG}/ in it)')


def bag_scenario(bag):
    """The run's scenario as the bag itself holds it (MCAP metadata record
    :data:`auv_sim.bags.bag.SCENARIO_METADATA`), else ``scenario.json`` in the bag's folder
    or its run folder (bags recorded before the record existed); ``None`` when neither is
    there.

    Parameters
    ----------
    bag : auv_sim.bags.bag.Bag
        An open bag (a recovered one has the record too: it is written before the first
        chunk).

    Raises
    ------
    BagRecordError
        The stored scenario does not parse (names the bag or file).
    """
    from auv_sim.bags.bag import SCENARIO_METADATA
    from auv_sim.scenario import scenario_from_dict

    name, key = SCENARIO_METADATA
    text = bag.mcap_metadata(name).get(key)
    where = f'{bag.path} (MCAP metadata {name!r} key {key!r})'
    if text is None:
        folder = bag.path if bag.path.is_dir() else bag.path.parent
        for candidate in (folder / SCENARIO_FILE, folder.parent / SCENARIO_FILE):
            if candidate.is_file():
                where = str(candidate)
                try:
                    text = candidate.read_text()
                except OSError as err:
                    raise BagRecordError(f'{candidate}: unreadable scenario ({err})') from err
                break
        else:
            return None
    try:
        return scenario_from_dict(json.loads(text), source=where)
    except ValueError as err:
        raise BagRecordError(f'{where}: unreadable scenario ({err})') from err
    except AuvEtcError as err:
        raise BagRecordError(f'{where}: {err}') from err


# -- record ---------------------------------------------------------------------------


def read_topics(bag, decoders) -> tuple[dict[str, list], dict[str, tuple[int, bytes]]]:
    """One pass over ``bag`` for every topic of ``decoders`` it has (every chunk holds every
    topic, so each pass decompresses the whole bag): ``rows[topic]``, the ``(log time ns,
    decode(CDR))`` of its messages in file order (``decode`` None: None), and
    ``last[topic]``, ``(log time ns, CDR)`` of its message with the latest log time.
    Decoding while reading keeps only what the caller needs in memory."""
    rows = {t: [] for t in decoders if t in bag.topics}
    last: dict[str, tuple[int, bytes]] = {}
    for topic, log_ns, data in bag.messages(list(rows)) if rows else ():
        decode = decoders[topic]
        rows[topic].append((log_ns, None if decode is None else decode(data)))
        if topic not in last or log_ns >= last[topic][0]:
            last[topic] = (log_ns, data)
    return rows, last


def _odometry():
    """-> (stamp ns, x, y, qz, qw, u, v, r) of an Odometry."""
    decode = cdr.odometry_decoder()

    def odometry(data):
        sec, nsec, x, y, _z, _qx, _qy, qz, qw, u, v, _w, _p, _q, r = decode(data)
        return sec * 1_000_000_000 + nsec, x, y, qz, qw, u, v, r
    return odometry


def _positions():
    """-> the position array of a JointState status."""
    decode = cdr.joint_state_position_decoder()
    return lambda data: decode(data)[2:]


def twist_decoder():
    """-> (stamp ns, u, v, r) of a TwistStamped."""
    decode = cdr.vector6_stamped_decoder()

    def twist(data):
        sec, nsec, lx, ly, _lz, _ax, _ay, az = decode(data)
        return sec * 1_000_000_000 + nsec, lx, ly, az
    return twist


def record_decoders(scenario) -> dict:
    """``{topic: decode}`` of what :func:`record_from_bag` reads for ``scenario`` (one
    decoder per topic: each learns its topic's layout)."""
    out = {}
    for t in graph_plan.topic_plan(scenario, recording=True):
        if t.endswith('/odom') or t.endswith('/ground_truth'):
            out[t] = _odometry()
        elif '/thruster/' in t:
            out[t] = cdr.stamp_ns
        elif t.startswith('/sim/') and t.endswith('/status') and t != '/sim/recorder/status':
            out[t] = _positions()
        elif (t in (graph_plan.LEADER_VELOCITY_TOPIC, graph_plan.CURRENT_TOPIC)
              or t.endswith('/acoustic/leader_velocity')):
            out[t] = twist_decoder()
    return out


def _missing(topic, out, what, path, fill=False):
    """Raise when a step has no row; ``fill`` (a free-running bag, whose samples need not
    come every step, :data:`~auv_sim.bags.bag.LOG_TIME_RECEIVE`): a step without a row
    holds the row before it (what was in force then), and only a missing first row
    raises."""
    if fill and out and out[0] is not None:
        held = out[0]
        for k, row in enumerate(out):
            if row is None:
                out[k] = held
            else:
                held = row
        return
    missing = [k for k, row in enumerate(out) if row is None]
    if missing:
        raise BagRecordError(f'{path}: {topic}: {len(missing)} of {len(out)} steps missing '
                             f'(first: step {missing[0]}) for {what}')


def _rows(rows, path, topic, n_rows, dt_ns, what, fill=False):
    """Decoded ``(stamp, *fields)`` of ``topic`` -> fields indexed by step 0..n_rows-1."""
    out = [None] * n_rows
    for _, (t, *rest) in rows.get(topic, ()):
        k = (t + dt_ns // 2) // dt_ns
        if 0 <= k < n_rows:
            out[k] = rest
    _missing(topic, out, what, path, fill)
    return out


def _status_rows(rows, path, topic, n_rows, what, fill=False):
    out = [None] * n_rows
    last = None
    for _, pos in rows.get(topic, ()):
        k = int(pos[0])
        if 0 <= k < n_rows:
            out[k] = pos
            last = pos
    _missing(topic, out, what, path, fill)
    return out, last


def _stamps(rows, topic, dt_ns) -> list[int]:
    return [(t + dt_ns // 2) // dt_ns for _, t in rows.get(topic, ())]


def _check_topics(bag, topics) -> None:
    missing = [t for t in topics if t not in bag.topics]
    if missing:
        raise BagRecordError(f'{bag.path}: topics missing from the bag: {", ".join(missing)}')


def _channel_counts(scenario, last, layout) -> dict:
    """``FormationRecord.channel`` from the channel node's last status ``last`` (positions,
    layout ``layout``): the engine's :func:`auv_sim.sea.channel.link.channel_record`."""
    from auv_sim.sea.channel import ChannelCounters, channel_record

    at = dict(zip(layout, (float(x) for x in last)))
    names = sorted(f.name for f in scenario.followers)
    per = {field: {f: int(at[f'{f}.{field}']) for f in names}
           for field in graph_plan.CHANNEL_STATUS_FOLLOWER}
    return channel_record(scenario.channel, ChannelCounters.of(
        scenario.channel, offered=int(at['offered']), sent=int(at['sent']),
        superseded=int(at['superseded']), queued=int(at['queued']), **per,
        busy_time=at['busy_time']))


def _vehicle_state(scenario, msgs, path, v, fill=False) -> np.ndarray:
    """x, y, yaw (unwrapped, from the quaternion, in the initial yaw's turn), u, v, r of
    vehicle ``v`` by step, from its odometry (its ground truth with noisy sensors)."""
    # x, y, qz, qw, u, v, r
    odom = np.array(_rows(msgs, path, graph_plan.truth_topic(scenario, v.name),
                          scenario.steps + 1, graph_plan.dt_ns(scenario), f'{v.name} state',
                          fill),
                    dtype=float)
    psi = np.arctan2(2.0 * (odom[:, 3] * odom[:, 2]), 1.0 - 2.0 * (odom[:, 2] ** 2))
    psi = np.unwrap(psi)
    psi0 = float(v.initial_state[2])
    psi += 2.0 * math.pi * round((psi0 - psi[0]) / (2.0 * math.pi))
    return np.column_stack([odom[:, 0], odom[:, 1], psi, odom[:, 4], odom[:, 5], odom[:, 6]])


def _actuator_events(bag, msgs, name: str, n: int, dt_ns: int) -> dict:
    """``VehicleRecord.events`` of vehicle ``name``: per channel the steps of its thruster
    messages (one per actuator update)."""
    events = {}
    for ch, suffix in zip(CHANNELS, ('surge_force', 'yaw_moment')):
        topic = f'/{name}/thruster/{suffix}'
        # steps 0..n only: read with a scenario cut short (the recovered part of a
        # damaged bag), later commands may already be in the bag
        events[ch] = np.asarray([k for k in _stamps(msgs, topic, dt_ns) if k <= n]
                                if topic in bag.topics else [], dtype=int)
    return events


def _vehicle_records(scenario, bag, msgs, path, fill=False) -> dict[str, VehicleRecord]:
    """Per vehicle: its state, its controller's status (reference, error, continuous and
    held commands) and its actuator updates."""
    from auv_control.trigger import actuator_trigger_from_config

    dt, dt_ns, n = scenario.dt, graph_plan.dt_ns(scenario), scenario.steps
    n_rows = n + 1
    actuator_triggered = actuator_trigger_from_config(scenario.actuator_trigger,
                                                      dt).is_event_triggered
    t = np.arange(n_rows, dtype=float) * dt
    vehicles = {}
    for v in scenario.vehicles:
        state = _vehicle_state(scenario, msgs, path, v, fill)
        ctrl = graph_plan.plan_node_name('controller', v.name)
        status, _ = _status_rows(msgs, path, graph_plan.status_topic(ctrl), n_rows,
                                 f'{v.name} controller', fill)
        st = np.array(status, dtype=float)
        vehicles[v.name] = VehicleRecord(
            name=v.name, t=t, state=state, reference=st[:, 8:11], error=st[:, 5:8],
            tau_continuous=st[:, 1:3], tau_held=st[:, 3:5],
            events=_actuator_events(bag, msgs, v.name, n, dt_ns),
            actuator_trigger=actuator_triggered)
    return vehicles


def _broadcasts(bag, msgs, n: int, dt_ns: int) -> tuple[list[int], list[tuple]]:
    """Steps (0..n) and values (u, v, r) of the messages on the leader-velocity topic."""
    lv = graph_plan.LEADER_VELOCITY_TOPIC
    steps, values = [], []
    if lv in bag.topics:
        for _, (ts, lx, ly, az) in msgs[lv]:
            k = (ts + dt_ns // 2) // dt_ns
            if k <= n:
                steps.append(k)
                values.append((lx, ly, az))
    return steps, values


def _channel_status(scenario, msgs, path, n_rows: int):
    """The acoustic channel node's status (``/sim/acoustic_channel/status``): by step (an
    array), the last one, and its layout (:func:`auv_sim.graph_plan.channel_status`)."""
    status, last = _status_rows(msgs, path, graph_plan.status_topic(graph_plan.CHANNEL_NODE),
                                n_rows, 'acoustic channel')
    return np.array(status, dtype=float), last, graph_plan.channel_status(scenario)


def _acoustic_link(msgs, follower: str, slot, gs, delivered, got: int,
                   dt_ns: int) -> FollowerLink:
    """``follower``'s link through the acoustic channel: the sample steps of its ``got``
    deliveries on ``/<f>/acoustic/leader_velocity`` (their stamps) and the steps they
    arrived at (``delivered``: the channel's cumulative delivery count by step)."""
    # the i-th delivery arrived at the first step whose count reaches i
    count = delivered.astype(np.int64)
    topic = graph_plan.acoustic_topic(follower)
    samples = np.asarray([(r[0] + dt_ns // 2) // dt_ns for _, r in
                          msgs.get(topic, ())], dtype=int)[:got]
    return FollowerLink(slot=slot, leader_velocity_used=gs[:, 2:5], received_steps=samples,
                        delivery_steps=np.searchsorted(count, np.arange(1, got + 1)))


def _formation_record(scenario, bag, msgs, path, vehicles,
                      fill=False) -> tuple[FormationRecord, dict]:
    """The formation's record (broadcasts; per follower its slot, the leader velocity it
    used and what it received, through the acoustic channel when there is one) and
    ``meta['leader_velocity_counts']``."""
    from auv_control.trigger import communication_trigger_from_config

    dt, dt_ns, n = scenario.dt, graph_plan.dt_ns(scenario), scenario.steps
    n_rows = n + 1
    lv = graph_plan.LEADER_VELOCITY_TOPIC
    steps, values = _broadcasts(bag, msgs, n, dt_ns)
    _, bstat = _status_rows(msgs, path, graph_plan.status_topic('leader_broadcaster'),
                            n_rows, 'broadcaster', fill)
    followers = {}
    received = {}
    sea = graph_plan.acoustic(scenario)
    if sea:
        cs, clast, layout = _channel_status(scenario, msgs, path, n_rows)
    for f in scenario.followers:
        g = graph_plan.plan_node_name('guidance', f.name)
        gst, last = _status_rows(msgs, path, graph_plan.status_topic(g), n_rows, g, fill)
        gs = np.array(gst, dtype=float)
        # noisy sensors: the true slot, from the leader's true state (as the engine)
        slot = (slot_from_pose(vehicles[scenario.leader.name].state, f.offset)
                if slot_behind_true_leader(scenario) else gs[:, 5:7])
        got = int(last[1])
        received[f.name] = got
        if sea:
            followers[f.name] = _acoustic_link(
                msgs, f.name, slot, gs, cs[:, layout.index(f'{f.name}.delivered')], got, dt_ns)
            continue
        followers[f.name] = FollowerLink(
            slot=slot, leader_velocity_used=gs[:, 2:5],
            received_steps=np.asarray([s for s in steps[:got] if s < n], dtype=int))
    topic_bytes = bag.topic_bytes().get(lv)
    channel = _channel_counts(scenario, clast, layout) if sea else None
    formation = FormationRecord(
        channel=channel,
        broadcast_steps=np.asarray(steps, dtype=int),
        broadcast_values=np.array(values, dtype=float).reshape(-1, 3),
        communication_trigger=communication_trigger_from_config(
            scenario.communication_trigger, dt).is_event_triggered,
        followers=followers, broadcast_bytes=topic_bytes)
    counts_meta = {'published': int(bstat[2]), 'in_bag': len(steps), 'received': received}
    return formation, counts_meta


def log_time_is_receive(bag) -> bool:
    """The bag's log times are receive times (a free-running graph's,
    :data:`auv_sim.bags.bag.LOG_TIME_RECEIVE`): its events' times are their stamps, and
    its samples need not come every step."""
    from auv_sim.bags.bag import LOG_TIME_METADATA, LOG_TIME_RECEIVE

    name, key = LOG_TIME_METADATA
    return bag.mcap_metadata(name).get(key) == LOG_TIME_RECEIVE


def record_from_bag(path, scenario=None, *, rows=None) -> RunRecord:
    """Read a bag of ``auv-etc run`` into a RunRecord (same keys as the engine's).

    Parameters
    ----------
    path : str or Path
        The bag (directory or ``.mcap``) or the run folder holding it (:func:`locate_bag`).
    scenario : Scenario, optional
        The scenario of the run; default: the one stored in the bag (:func:`bag_scenario`).
    rows : dict, optional
        The rows :func:`read_topics` gave for (at least) :func:`record_decoders`, when the
        caller read the bag already; default: read here, in one pass.
    """
    from auv_sim.bags.bag import open_bag
    from auv_sim.scenario import scenario_to_dict

    path = locate_bag(path)
    with open_bag(path) as bag:
        if scenario is None:
            scenario = bag_scenario(bag)
        if scenario is None:
            raise BagRecordError(f'{path}: the bag holds no scenario and there is no '
                                 f'{SCENARIO_FILE} beside it; pass the scenario')
        dt = scenario.dt
        dt_ns = graph_plan.dt_ns(scenario)
        n = scenario.steps
        plan = graph_plan.topic_plan(scenario, recording=True)
        # the markers are for viewers (and may be excluded from a recording)
        _check_topics(bag, [t for t in plan if (t.endswith('/odom') or '/sim/' in t)
                            and t != graph_plan.MARKERS_TOPIC])
        msgs = rows if rows is not None else read_topics(bag, record_decoders(scenario))[0]
        # a free-running graph's bag: samples need not come every step
        fill = log_time_is_receive(bag)
        vehicles = _vehicle_records(scenario, bag, msgs, path, fill)
        formation = None
        counts_meta = None
        if scenario.is_formation:
            formation, counts_meta = _formation_record(scenario, bag, msgs, path, vehicles,
                                                       fill)
        current = None
        if scenario.current.kind != 'none':
            current = np.array(_rows(msgs, path, graph_plan.CURRENT_TOPIC, n + 1, dt_ns,
                                     'ocean current', fill), dtype=float)[:, :2]
        topic_counts = bag.counts()
        complete = bag.complete
    meta = {'engine': 'ros2-graph', 'steps': n, 'bag': str(path), 'free_running': fill,
            'bag_complete': complete, 'topic_counts': topic_counts,
            'limits': {'surge_force_limit': float(scenario.limits.surge_force_limit),
                       'yaw_moment_limit': float(scenario.limits.yaw_moment_limit)},
            'scenario': scenario_to_dict(scenario), 'source': scenario.source}
    if scenario.reference.goal is not None:
        meta['goal'] = list(scenario.reference.goal)
    if counts_meta is not None:
        meta['leader_velocity_counts'] = counts_meta
    return RunRecord(scenario=scenario.name, dt=dt, duration=scenario.duration,
                     vehicles=vehicles, formation=formation, meta=meta, current=current)
