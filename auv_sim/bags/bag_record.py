"""A bag of ``auv-etc run`` read back into a :class:`~auv_sim.record.RunRecord`.

No rclpy: reads with :func:`auv_sim.bags.bag.open_bag` and decodes the few fixed-layout
messages it needs with ``struct`` (CDR, little or big endian), about ten times faster than
a generic deserializer on the ~10^5 messages of a formation run.

What comes from where (design.md topic table):

- ``state``: ``/<v>/odom`` (x, y, yaw of the quaternion, unwrapped, u, v, r);
- ``reference``, ``error``, ``tau_continuous``, ``tau_held``:
  ``/sim/<v>_controller/status``;
- ``events``: the stamps of the messages on ``/<v>/thruster/surge_force`` and
  ``/<v>/thruster/yaw_moment`` (one message per actuator update);
- formation: broadcasts = the messages on ``/formation/leader_velocity``; per follower
  slot, leader velocity used and broadcasts received from ``/sim/<f>_guidance/status``.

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
from auv_sim.record import CHANNELS, FollowerLink, FormationRecord, RunRecord, VehicleRecord
from auv_sim.scenario import AuvEtcError

SCENARIO_FILE = 'scenario.json'
#: The bag's folder inside a run folder of ``auv-etc run`` (beside params/, logs/,
#: scenario.json).
RUN_BAG = 'bag'


class BagRecordError(AuvEtcError):
    """The bag lacks what a run record needs (topic missing, steps missing)."""


# -- CDR ------------------------------------------------------------------------------
def _stamped_ns(factory):
    """A cached-layout decoder of :mod:`auv_sim.bags.cdr` (a new one per topic: it learns that
    topic's layout) returning ``(sec, nsec, *fields)`` -> ``(stamp ns, *fields)``."""
    def decode_ns(data, decode=factory()):
        sec, nsec, *fields = decode(data)
        return (sec * 1_000_000_000 + nsec, *fields)
    return decode_ns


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
    :data:`auv_sim.bags.bag.SCENARIO_METADATA`), else ``scenario.json`` in the bag's folder or its run
    folder (bags recorded before the record existed); ``None`` when neither is there.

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


def read_topics(bag, topics) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(log time ns, CDR bytes), ...]}`` of the ``topics`` the bag has, in one
    pass over it: every chunk holds every topic, so each pass costs a decompression of the
    whole bag (about half the time of reading a 400 s bag)."""
    out = {t: [] for t in topics if t in bag.topics}
    if out:
        for topic, log_ns, data in bag.messages(list(out)):
            out[topic].append((log_ns, data))
    return out


def record_topics(scenario) -> list[str]:
    """The topics :func:`record_from_bag` reads for ``scenario``."""
    plan = graph_plan.topic_plan(scenario, recording=True)
    return [t for t in plan if t.endswith('/odom') or '/thruster/' in t or '/sim/' in t
            or t == graph_plan.LEADER_VELOCITY_TOPIC]


def _missing(topic, out, what, path):
    missing = [k for k, row in enumerate(out) if row is None]
    if missing:
        raise BagRecordError(f'{path}: {topic}: {len(missing)} of {len(out)} steps missing '
                             f'(first: step {missing[0]}) for {what}')


def _rows(msgs, path, topic, factory, n_rows, dt_ns, what):
    """Decoded messages of ``topic`` indexed by step 0..n_rows-1 (status -1 skipped)."""
    out = [None] * n_rows
    decode = _stamped_ns(factory)
    for _, data in msgs.get(topic, ()):
        t, *rest = decode(data)
        k = (t + dt_ns // 2) // dt_ns
        if 0 <= k < n_rows:
            out[k] = rest
    _missing(topic, out, what, path)
    return out


def _status_rows(msgs, path, topic, n_rows, what):
    out = [None] * n_rows
    last = None
    decode = cdr.joint_state_position_decoder()
    for _, data in msgs.get(topic, ()):
        pos = decode(data)[2:]
        k = int(pos[0])
        if 0 <= k < n_rows:
            out[k] = pos
            last = pos
    _missing(topic, out, what, path)
    return out, last


def _stamps(msgs, topic, dt_ns) -> list[int]:
    return [(cdr.stamp_ns(data) + dt_ns // 2) // dt_ns for _, data in msgs.get(topic, ())]


def _check_topics(bag, topics) -> None:
    missing = [t for t in topics if t not in bag.topics]
    if missing:
        raise BagRecordError(f'{bag.path}: topics missing from the bag: {", ".join(missing)}')


def record_from_bag(path, scenario=None, *, messages=None) -> RunRecord:
    """Read a bag of ``auv-etc run`` into a RunRecord (same keys as the engine's).

    Parameters
    ----------
    path : str or Path
        The bag (directory or ``.mcap``) or the run folder holding it (:func:`locate_bag`).
    scenario : Scenario, optional
        The scenario of the run; default: the one stored in the bag (:func:`bag_scenario`).
    messages : dict, optional
        What :func:`read_topics` gave for (at least) :func:`record_topics`, when the caller
        read the bag already; default: read here, in one pass.
    """
    from auv_control.trigger import (actuator_trigger_from_config,
                                     communication_trigger_from_config)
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
        rows = n + 1
        plan = graph_plan.topic_plan(scenario, recording=True)
        _check_topics(bag, [t for t in plan if t.endswith('/odom') or '/sim/' in t])
        msgs = messages if messages is not None else read_topics(
            bag, record_topics(scenario))
        actuator_triggered = actuator_trigger_from_config(scenario.actuator_trigger,
                                                          dt).is_event_triggered
        t = np.arange(rows, dtype=float) * dt
        vehicles = {}
        for v in scenario.vehicles:
            # x, y, z, qx, qy, qz, qw, u, v, w, p, q, r
            odom = np.array(_rows(msgs, path, f'/{v.name}/odom', cdr.odometry_decoder, rows,
                                  dt_ns, f'{v.name} state'), dtype=float)
            psi = np.arctan2(2.0 * (odom[:, 6] * odom[:, 5]), 1.0 - 2.0 * (odom[:, 5] ** 2))
            psi = np.unwrap(psi)
            psi0 = float(v.initial_state[2])
            psi += 2.0 * math.pi * round((psi0 - psi[0]) / (2.0 * math.pi))
            state = np.column_stack([odom[:, 0], odom[:, 1], psi, odom[:, 7], odom[:, 8],
                                     odom[:, 12]])
            ctrl = graph_plan.plan_node_name('controller', v.name)
            status, _ = _status_rows(msgs, path, graph_plan.status_topic(ctrl), rows,
                                     f'{v.name} controller')
            st = np.array(status, dtype=float)
            events = {}
            for ch, topic in zip(CHANNELS, ('surge_force', 'yaw_moment')):
                name = f'/{v.name}/thruster/{topic}'
                # steps 0..n only: read with a scenario cut short (the recovered part of a
                # damaged bag), later commands may already be in the bag
                events[ch] = np.asarray([k for k in _stamps(msgs, name, dt_ns) if k <= n]
                                        if name in bag.topics else [], dtype=int)
            vehicles[v.name] = VehicleRecord(
                name=v.name, t=t, state=state, reference=st[:, 8:11], error=st[:, 5:8],
                tau_continuous=st[:, 1:3], tau_held=st[:, 3:5], events=events,
                actuator_trigger=actuator_triggered)
        formation = None
        counts_meta = None
        if scenario.is_formation:
            lv = graph_plan.LEADER_VELOCITY_TOPIC
            steps, values = [], []
            if lv in bag.topics:
                decode = _stamped_ns(cdr.vector6_stamped_decoder)
                for _, data in msgs[lv]:
                    ts, lx, ly, _lz, _ax, _ay, az = decode(data)
                    k = (ts + dt_ns // 2) // dt_ns
                    if k <= n:
                        steps.append(k)
                        values.append((lx, ly, az))
            _, bstat = _status_rows(msgs, path, graph_plan.status_topic('leader_broadcaster'), rows,
                                    'broadcaster')
            followers = {}
            received = {}
            for f in scenario.followers:
                g = graph_plan.plan_node_name('guidance', f.name)
                gst, last = _status_rows(msgs, path, graph_plan.status_topic(g), rows, g)
                gs = np.array(gst, dtype=float)
                got = int(last[1])
                received[f.name] = got
                followers[f.name] = FollowerLink(
                    slot=gs[:, 5:7], leader_velocity_used=gs[:, 2:5],
                    received_steps=np.asarray([s for s in steps[:got] if s < n], dtype=int))
            topic_bytes = bag.topic_bytes().get(lv)
            formation = FormationRecord(
                broadcast_steps=np.asarray(steps, dtype=int),
                broadcast_values=np.array(values, dtype=float).reshape(-1, 3),
                communication_trigger=communication_trigger_from_config(
                    scenario.communication_trigger, dt).is_event_triggered,
                followers=followers, broadcast_bytes=topic_bytes)
            counts_meta = {'published': int(bstat[2]), 'in_bag': len(steps),
                           'received': received}
        topic_counts = bag.counts()
        complete = bag.complete
    meta = {'engine': 'ros2-graph', 'steps': n, 'bag': str(path),
            'bag_complete': complete, 'topic_counts': topic_counts,
            'limits': {'surge_force_limit': float(scenario.limits.surge_force_limit),
                       'yaw_moment_limit': float(scenario.limits.yaw_moment_limit)},
            'scenario': scenario_to_dict(scenario), 'source': scenario.source}
    if scenario.reference.goal is not None:
        meta['goal'] = list(scenario.reference.goal)
    if counts_meta is not None:
        meta['leader_velocity_counts'] = counts_meta
    return RunRecord(scenario=scenario.name, dt=dt, duration=scenario.duration,
                     vehicles=vehicles, formation=formation, meta=meta)
