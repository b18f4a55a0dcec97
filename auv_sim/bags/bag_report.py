"""One bag's report, without ROS (no rclpy import): its numbers and its run record.

- :func:`bag_numbers`: the ``bag``, ``communication_cost`` and ``actuator_events``
  sections (message counts and bytes, inter-event statistics of the actuator updates and
  of the leader-velocity broadcasts, what the broadcaster and the followers counted);
- :func:`delivery_latencies`: the ``acoustic_deliveries`` section (per follower, arrival
  minus sample time of each delivery), :func:`log_time_is_publication`;
- :func:`build_report`: all of it for one bag (one pass over it), with the run summary of
  :func:`auv_sim.results.summary.summarize` when the bag holds a run record (the recovered
  part of a damaged bag included): a :class:`BagReport`.

The command ``auv-etc report`` (:mod:`auv_sim.bags.report`) prints it; two bags side by
side: :mod:`auv_sim.bags.compare`.
"""
from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from auv_sim.bags import cdr
from auv_sim.bags.bag import LOG_TIME_METADATA, LOG_TIME_PUBLICATION, BagError, open_bag
from auv_sim.validation import AuvEtcError

LEADER_VELOCITY = '/formation/leader_velocity'
#: thruster topic suffix -> actuator channel (doc/explanation/design.md)
THRUSTERS = {'surge_force': 'tau_u', 'yaw_moment': 'tau_r'}
_THRUSTER_RE = re.compile(r'^/(?P<v>[^/]+)/thruster/(?P<ch>surge_force|yaw_moment)$')
_GUIDANCE_RE = re.compile(r'^/sim/(?P<f>[^/]+)_guidance/status$')
BROADCASTER_STATUS = '/sim/leader_broadcaster/status'
_ACOUSTIC_RE = re.compile(r'^/(?P<f>[^/]+)/acoustic/leader_velocity$')

#: The type of every topic doc/explanation/design.md defines, by pattern. A bag that has
#: one of these topics with another type is not one of ours (exit 2 rather than a wrong
#: decode).
KNOWN_TYPES = [
    (re.compile(r'^/clock$'), 'rosgraph_msgs/msg/Clock'),
    (re.compile(r'^/[^/]+/odom$'), 'nav_msgs/msg/Odometry'),
    (re.compile(r'^/[^/]+/sonar/leader_pose$'), 'geometry_msgs/msg/PoseStamped'),
    (re.compile(r'^/[^/]+/thruster/(surge_force|yaw_moment)$'), 'geometry_msgs/msg/WrenchStamped'),
    (re.compile(r'^/formation/leader_velocity$'), 'geometry_msgs/msg/TwistStamped'),
    (_ACOUSTIC_RE, 'geometry_msgs/msg/TwistStamped'),
    (re.compile(r'^/[^/]+/reference$'), 'trajectory_msgs/msg/MultiDOFJointTrajectory'),
    (re.compile(r'^/sim/[^/]+/status$'), 'sensor_msgs/msg/JointState'),
]


class ReportError(AuvEtcError):
    """The bag cannot be reported on (message names the file and the reason)."""


@dataclass
class BagReport:
    """Everything a report says about one bag."""

    path: Path
    data: dict  # the JSON object
    record: object = None  # RunRecord, when the bag holds what one needs
    record_error: str | None = None
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- numbers

def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def interval_stats(times_ns: np.ndarray) -> dict:
    """count, min/mean/median/max inter-event interval (s) and last time (s) of stamps."""
    t = np.sort(np.asarray(times_ns, dtype=np.int64))
    out = {'count': int(t.size), 'min_interval': None, 'mean_interval': None,
           'median_interval': None, 'max_interval': None,
           'first_time': _f(round(t[0] / 1e9, 9)) if t.size else None,
           'last_time': _f(round(t[-1] / 1e9, 9)) if t.size else None}
    if t.size >= 2:
        gaps = np.diff(t) / 1e9
        out.update(min_interval=_f(round(gaps.min(), 9)), mean_interval=_f(gaps.mean()),
                   median_interval=_f(round(float(np.median(gaps)), 9)),
                   max_interval=_f(round(gaps.max(), 9)))
    return out


def _check_known_types(bag) -> None:
    for name, info in bag.topics.items():
        for pattern, expected in KNOWN_TYPES:
            if pattern.match(name) and info.msgtype and info.msgtype != expected:
                raise ReportError(
                    f'{bag.path}: topic {name} has message type {info.msgtype!r}; this '
                    f'project defines it as {expected}: not an auv_etc bag topic, cannot '
                    f'decode it')


def _status_field(bag, topic: str, data, name: str):
    """One named value of a JointState status message (None if absent)."""
    try:
        msg = bag.decoder(topic)(data)
    except BagError as err:
        raise ReportError(f'{bag.path}: {err}') from err
    except Exception as err:  # noqa: BLE001 - corrupt payload inside a readable chunk
        raise ReportError(f'{bag.path}: cannot decode the last message of {topic}: {err}') from err
    names = list(msg.name)
    if name not in names:
        return None
    i = names.index(name)
    return float(msg.position[i]) if i < len(msg.position) else None


def _scan_topics(bag) -> list[str]:
    """The topics the bag-level numbers need: thruster and leader-velocity log times, the
    last guidance/broadcaster status."""
    return [t for t in bag.topics if _THRUSTER_RE.match(t) or _GUIDANCE_RE.match(t)
            or t in (LEADER_VELOCITY, BROADCASTER_STATUS)]


def _scan(read, topics, stamped: bool = False) -> tuple[dict, dict]:
    """Per topic the times of its messages, ns: their log times, or with ``stamped`` (a
    bag logged at receive time) their header stamps, which :func:`scan_decoders` decoded
    (an int, or the first element of a tuple)."""
    rows, last = read

    def at(log_ns, decoded):
        if not stamped or decoded is None:
            return log_ns
        return decoded if isinstance(decoded, int) else decoded[0]
    times = {t: np.asarray([at(*row) for row in rows[t]], dtype=np.int64)
             for t in topics if t in rows}
    return times, {t: last[t] for t in times if t.startswith('/sim/') and t in last}


def scan_decoders(bag) -> dict:
    """Decoders of the topics :func:`bag_numbers` scans: none (log times suffice), or in
    a bag logged at receive time the header stamp of each thruster command and broadcast
    (when it happened)."""
    from auv_sim.bags.bag_record import log_time_is_receive

    stamped = log_time_is_receive(bag)
    return {t: cdr.stamp_ns if stamped and not t.startswith('/sim/') else None
            for t in _scan_topics(bag)}


def bag_numbers(bag, read=None) -> dict:
    """``bag``, ``communication_cost`` and ``actuator_events`` sections of a report;
    ``read``: what :func:`auv_sim.bags.bag_record.read_topics` gave for (at least)
    ``_scan_topics`` (default: read here)."""
    topics = bag.topic_bytes()
    facts = {
        'path': str(bag.path),
        'complete': bool(bag.complete),
        'damage': bag.damage,
        'messages': int(bag.message_count),
        'bytes': int(sum(b or 0 for b in topics.values())),
        'size_on_disk': int(sum(p.stat().st_size for p in bag.files if p.exists())),
        'start_time': _f(bag.start_ns / 1e9) if bag.start_ns is not None else None,
        'end_time': _f(bag.end_ns / 1e9) if bag.end_ns is not None else None,
        'topics': {name: {'type': info.msgtype, 'messages': int(info.count),
                          'bytes': None if info.bytes is None else int(info.bytes)}
                   for name, info in sorted(bag.topics.items())},
    }
    if bag.start_ns is not None and bag.end_ns is not None:
        facts['duration'] = _f((bag.end_ns - bag.start_ns) / 1e9)
    from auv_sim.bags.bag_record import log_time_is_receive

    if read is None:
        read = _read(bag, scan_decoders(bag))
    times, last = _scan(read, _scan_topics(bag), stamped=log_time_is_receive(bag))

    actuators: dict = {}
    for topic in sorted(times):
        m = _THRUSTER_RE.match(topic)
        if not m:
            continue
        stats = interval_stats(times[topic])
        stats['bytes'] = bag.topics[topic].bytes
        stats['topic'] = topic
        actuators.setdefault(m['v'], {})[THRUSTERS[m['ch']]] = stats

    comm = None
    if LEADER_VELOCITY in bag.topics:
        info = bag.topics[LEADER_VELOCITY]
        stats = interval_stats(times.get(LEADER_VELOCITY, np.zeros(0, np.int64)))
        comm = {'topic': LEADER_VELOCITY, 'messages': int(info.count),
                'bytes': None if info.bytes is None else int(info.bytes),
                'bytes_per_message': (_f(info.bytes / info.count)
                                      if info.count and info.bytes is not None else None),
                **{k: v for k, v in stats.items() if k != 'count'}}
        published = None
        if BROADCASTER_STATUS in last:
            value = _status_field(bag, BROADCASTER_STATUS, last[BROADCASTER_STATUS][1],
                                  'broadcasts')
            published = None if value is None else int(round(value))
            step = _status_field(bag, BROADCASTER_STATUS, last[BROADCASTER_STATUS][1], 'step')
            if step is not None and step >= 0:
                comm['baseline_messages'] = int(round(step)) + 1
        comm['published_by_broadcaster'] = published
        received = {}
        for topic in sorted(last):
            g = _GUIDANCE_RE.match(topic)
            if g:
                value = _status_field(bag, topic, last[topic][1], 'broadcasts_received')
                received[g['f']] = None if value is None else int(round(value))
        comm['received_by_follower'] = received
        if 'baseline_messages' not in comm and '/clock' in bag.topics:
            comm['baseline_messages'] = int(bag.topics['/clock'].count)
        base = comm.get('baseline_messages')
        comm['saved_fraction'] = _f(1.0 - info.count / base) if base else None
    return {'bag': facts, 'communication_cost': comm, 'actuator_events': actuators}


def log_time_is_publication(bag) -> bool:
    """The bag's log times are the steps its messages were published at (recorded with
    :data:`auv_sim.bags.bag.LOG_TIME_METADATA`); False: a bag of before, whose log times
    are header stamps."""
    name, key = LOG_TIME_METADATA
    return bag.mcap_metadata(name).get(key) == LOG_TIME_PUBLICATION


def _latency_stats(latency) -> dict:
    lat = np.asarray(latency, dtype=float)
    return {'mean': _f(lat.mean()) if lat.size else None,
            'min': _f(lat.min()) if lat.size else None,
            'max': _f(lat.max()) if lat.size else None}


def delivery_latencies(bag, rows, record=None, notes=None) -> dict:
    """``acoustic_deliveries``: per follower, the latency (s) of each delivery on
    ``/<f>/acoustic/leader_velocity``: the step it reached the follower minus its sample
    time. From the log times when they are publication steps
    (:func:`log_time_is_publication`), checked against ``record``'s arrival steps (the
    channel's status counts) when given; in a bag of before, from ``record`` alone (its
    log times are the sample times: zero latency), with a note saying so. ``rows``:
    :func:`auv_sim.bags.bag_record.read_topics` rows of the delivery topics."""
    notes = [] if notes is None else notes
    publication = log_time_is_publication(bag)
    out = {}
    for topic in sorted(bag.topics):
        m = _ACOUSTIC_RE.match(topic)
        if not m:
            continue
        f = m['f']
        items = rows.get(topic, [])
        stamps = np.asarray([r[0] for _, r in items], dtype=np.int64)
        link = None
        if record is not None and record.formation is not None:
            link = record.formation.followers.get(f)
        from_status = None
        if link is not None and link.delivery_steps is not None:
            n = min(len(link.delivery_steps), len(link.received_steps))
            from_status = (np.asarray(link.delivery_steps[:n]) -
                           np.asarray(link.received_steps[:n])) * record.dt
        entry = {'topic': topic, 'deliveries': int(len(items))}
        if publication:
            logs = np.asarray([log for log, _ in items], dtype=np.int64)
            latency = (logs - stamps) / 1e9
            entry['source'] = 'log time - stamp'
            if from_status is not None:
                n = min(len(from_status), len(latency))
                disagree = int(np.sum(np.abs(from_status[:n] - latency[:n]) > 1e-9))
                if disagree or len(from_status) != len(latency):
                    notes.append(f'{topic}: log times of {disagree} deliveries (of '
                                 f'{len(latency)}; {len(from_status)} counted by the '
                                 'acoustic channel status) disagree with its status counts')
        elif from_status is not None:
            latency = from_status
            entry['source'] = 'acoustic channel status counts'
        else:
            latency = None
            entry['source'] = None
        if latency is None:
            entry.update(latency_s=_latency_stats([]), latencies_s=None)
        else:
            entry.update(latency_s=_latency_stats(latency),
                         latencies_s=[_f(x) for x in np.round(latency, 9).tolist()])
        out[f] = entry
    if out and not publication:
        how = ('taken from the acoustic channel\'s status counts instead'
               if all(e['source'] for e in out.values()) else
               'not computed (no run record to take the arrival steps from)')
        notes.append('log times of the acoustic deliveries are their sample times (bag '
                     'recorded before log time = publication step: no "log_time" in its '
                     f'auv_etc metadata); latencies {how}')
    return out


# --------------------------------------------------------------------------- record

def _read(bag, decoders) -> tuple[dict, dict]:
    from auv_sim.bags.bag_record import read_topics

    try:
        return read_topics(bag, decoders)
    except BagError as err:
        raise ReportError(f'{bag.path}: {err}') from err


def _every_step_topics(bag, scenario) -> list[str]:
    every_step = [f'/{v.name}/odom' for v in scenario.vehicles]
    return every_step + [t for t in bag.topics if t.startswith('/sim/')
                         and t.endswith('/status') and t != '/sim/recorder/status']


def _recovered_steps(bag, scenario, rows) -> int | None:
    """Last step k for which every per-step topic of the run is in the (damaged) bag, and
    every actuator command up to k: a command is published only on its event, so the
    damage can fall between a step's status and its command; each controller's status
    counts its events (``tau_u_events``, ``tau_r_events``), and k is the last step whose
    counts are the commands the bag holds up to it."""
    from bisect import bisect_right

    from auv_sim import graph_plan
    from auv_sim.bags.bag_record import _stamps

    every_step = _every_step_topics(bag, scenario)
    if any(t not in bag.topics or not rows.get(t) for t in every_step):
        return None
    dt_ns = graph_plan.dt_ns(scenario)
    last = [max(log_ns for log_ns, _ in rows[t]) for t in every_step]
    k = int(min(last) // dt_ns)
    counted = [graph_plan.CONTROLLER_STATUS.index(f) for f in ('tau_u_events',
                                                                'tau_r_events')]
    checks = []
    for v in scenario.vehicles:
        ctrl = graph_plan.status_topic(graph_plan.plan_node_name('controller', v.name))
        status = {int(pos[0]): pos for _, pos in rows.get(ctrl, ())}
        for suffix, idx in zip(('surge_force', 'yaw_moment'), counted):
            topic = f'/{v.name}/thruster/{suffix}'
            if topic in bag.topics:          # not left out of the recording
                steps = sorted(_stamps(rows, topic, dt_ns))
                checks.append((status, idx, steps))
    while k >= 0 and not all(k in status and bisect_right(steps, k) == int(status[k][idx])
                             for status, idx, steps in checks):
        k -= 1
    return k


def _record(path: Path, scenario, bag, notes: list, rows):
    """(RunRecord or None, reason when None). A damaged bag, or a complete one of a run
    stopped early (Ctrl-C), gives the record of the steps it holds (the scenario cut to
    them), with a note saying so."""
    from auv_sim.bags.bag_record import record_from_bag

    if scenario is None:
        return None, (f'{path}: the bag holds no scenario and there is no scenario.json '
                      f'beside it (bags of auv-etc run and of the launch file have one); '
                      f'pass --scenario NAME|FILE for the run summary')
    try:
        return record_from_bag(path, scenario=scenario, rows=rows), None
    except AuvEtcError as err:
        reason = str(err)
    except (KeyError, ValueError, IndexError, struct.error) as err:
        reason = f'bag does not hold a complete run record ({err.__class__.__name__}: {err})'
    import dataclasses

    try:
        k_last = _recovered_steps(bag, scenario, rows)
        if k_last is None or k_last < 1:
            return None, reason
        cut = dataclasses.replace(scenario, duration=k_last * scenario.dt)
        record = record_from_bag(path, scenario=cut, rows=rows)
    except (AuvEtcError, KeyError, ValueError, IndexError, struct.error):
        return None, reason
    part = 'recovered part' if not bag.complete else 'part recorded before it was stopped'
    notes.append(f'INCOMPLETE run: run summary covers the {part} of the run only: steps '
                 f'0..{k_last} of {scenario.steps} (t <= {k_last * scenario.dt:g} s of '
                 f'{scenario.duration:g} s)')
    record.meta['recovered_steps'] = k_last
    return record, None


def build_report(path, scenario=None) -> BagReport:
    """Open, check and summarise one bag. Raises :class:`ReportError`.

    ``path``: the bag or the run folder of ``auv-etc run`` holding it. ``scenario``: the
    run's Scenario, for a bag that holds none (and has no ``scenario.json`` beside it).
    """
    from auv_sim.bags.bag_record import (bag_scenario, locate_bag, record_decoders,
                                         twist_decoder)

    try:
        path = locate_bag(path)
        bag = open_bag(path)
    except BagError as err:
        raise ReportError(str(err)) from err
    with bag:
        scenario_error = None
        if scenario is None:
            try:
                scenario = bag_scenario(bag)
            except AuvEtcError as err:
                scenario_error = str(err)   # the reason there is no run summary
        if bag.message_count == 0:
            extra = f' ({bag.damage})' if bag.damage else ''
            raise ReportError(f'{path}: no readable message in the bag{extra}')
        _check_known_types(bag)
        # one pass over the bag for everything below (each pass decompresses all of it)
        decoders = scan_decoders(bag)
        decoders.update({t: twist_decoder() for t in bag.topics if _ACOUSTIC_RE.match(t)})
        if scenario is not None and not scenario_error:
            decoders.update(dict.fromkeys(_every_step_topics(bag, scenario)))
            decoders.update(record_decoders(scenario))
        read = _read(bag, decoders)
        numbers = bag_numbers(bag, read)
        notes = []
        if not bag.complete:
            notes.append(f'INCOMPLETE bag: recovered {bag.message_count} messages up to the '
                         f'damage ({bag.damage})')
        record, reason = ((None, scenario_error) if scenario_error else
                          _record(path, scenario, bag, notes, read[0]))
        deliveries = delivery_latencies(bag, read[0], record, notes)
    data: dict = {}
    if record is not None:
        from auv_sim.results.summary import summarize

        data.update(summarize(record))
    else:
        notes.append(f'no run summary: {reason}')
    data.update(numbers)
    if deliveries:
        data['acoustic_deliveries'] = deliveries
    data['notes'] = notes
    return BagReport(path, data, record, reason, notes)
