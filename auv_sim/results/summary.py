"""Summaries of a run: the numbers ``auv-etc sim --json`` prints, and a readable table.

Everything here takes a :class:`auv_sim.results.record.RunRecord` only, so the in-process engine,
the ROS graph and a replayed bag give the same keys. The JSON layout::

    {"scenario": str, "dt": float, "duration": float, "steps": int,
     "vehicles": {name: {"final_error": [e_x, e_y, e_psi],          # m, m, rad, (49)
                         "final_distance_m": float,                  # |p - p_d| at t_N
                         "max_abs_tau": [tau1, tau2],                # held command, unsaturated
                         "max_abs_tau_continuous": [tau1, tau2],     # controller output
                         "saturated_fraction": [f1, f2],             # null if limits unknown
                         "actuator_updates": {"tau_u": {"count", "max_interval",
                                                        "min_interval", "last_time"},
                                              "tau_r": {...}},       # only with actuator ETC
                         "chattering_after_150s": {"window_s", "sign_changes",
                                                   "sign_changes_per_min",
                                                   "total_variation"}}},
     "formation": {follower: {"final_error_m", "mean_error_m_after_150s",
                              "max_error_m_after_150s", "broadcasts_received",
                              "slot_demand": {"max_speed_mps", "reachable_speed_mps",
                                              "max_turn_rate_radps",
                                              "reachable_turn_rate_radps",
                                              "steps_over_limits",
                                              "time_over_limits_s"}}},  # formations
     "communication": {"leader_velocity": {"messages", "max_interval", "min_interval",
                                           "last_time", "triggered", "bytes"},
                       "channel": {...}},    # only with a non-ideal channel (below)
     "warnings": [str, ...]}                 # a follower's slot beyond its limits

``chattering_after_150s`` and ``slot_demand`` are defined in :mod:`auv_sim.results.health`
(``null`` values: no settled step; ``slot_demand`` null: the record has no scenario, or
the formation stops at a goal, where the slots are fixed stations).

``communication.channel`` (acoustic link, :func:`channel_summary`): ``kind``, ``modem``,
``bit_rate`` (bit/s), ``air_time_s`` per frame, ``message_bytes`` (encoded broadcast),
``offered`` (by the trigger), ``sent``, ``superseded`` (replaced in the queue of one),
``queued`` (waiting at the end), per follower ``delivered``, ``lost``, ``lost_range``,
``in_flight``; ``payload_bytes``, ``air_time_bytes`` (frames x frame size),
``busy_fraction`` (time on air / duration), per follower ``held_age_s`` {``mean``, ``max``}
(age t_k - t_sample of the velocity held, over the steps from its first delivery on), and
``overloaded`` with ``message`` when the trigger offered more than the channel carried.

Intervals are in s between consecutive events (``null`` with fewer than two events).
"""
from __future__ import annotations

import math

import numpy as np

from auv_sim.results import health
from auv_sim.results.record import CHANNELS, RunRecord

#: Start of the averaging window of ``mean_error_m_after_150s`` (s), and of the settled
#: window of ``chattering_after_150s`` (:data:`auv_sim.results.health.SETTLE_TIME`).
FORMATION_SETTLE_TIME = health.SETTLE_TIME


def record_limits(record: RunRecord) -> tuple[float, float] | None:
    """Actuator limits (``|tau1|``, ``|tau2|``) of a run, from ``record.meta``, if recorded.

    Looks at ``meta['limits']`` (a mapping with ``surge_force_limit`` and
    ``yaw_moment_limit``, as the engine and ``record_from_bag`` write it) and then at
    ``meta['scenario']['limits']`` (the scenario tree).

    Returns
    -------
    tuple of float or None
    """
    meta = record.meta or {}
    candidates = [meta.get('limits')]
    tree = meta.get('scenario')
    if isinstance(tree, dict):
        candidates.append(tree.get('limits'))
    for lim in candidates:
        if isinstance(lim, dict):
            try:
                return float(lim['surge_force_limit']), float(lim['yaw_moment_limit'])
            except (KeyError, TypeError, ValueError):
                continue
    return None


def _f(x) -> float | None:
    """JSON-safe float: ``None`` for NaN/inf."""
    x = float(x)
    return x if math.isfinite(x) else None


def event_stats(steps: np.ndarray, dt: float) -> dict:
    """Count and inter-event intervals of a list of event step indices.

    Parameters
    ----------
    steps : array of int
        Step indices k of the events (k = 0 included), increasing.
    dt : float
        Step, s.

    Returns
    -------
    dict
        ``count``, ``max_interval``, ``min_interval``, ``last_time`` (s; ``None`` when
        undefined).
    """
    steps = np.asarray(steps, dtype=np.int64)
    out = {'count': int(steps.size), 'max_interval': None, 'min_interval': None,
           'last_time': None}
    if steps.size:
        out['last_time'] = _f(round(steps[-1] * dt, 10))
    if steps.size >= 2:
        gaps = np.diff(steps) * dt
        out['max_interval'] = _f(round(gaps.max(), 10))
        out['min_interval'] = _f(round(gaps.min(), 10))
    return out


class StepStats:
    """The summary's statistics over every step, accumulated block by block.

    A decimated engine run (``record_every > 1``) keeps only some rows, so it feeds every
    step through :meth:`add` as it goes and stores the result in ``RunRecord.step_stats``;
    for a record that holds every step, :func:`summarize` makes one from the rows (a single
    :meth:`add`, so its numbers are those of plain ``max``/``mean`` over the arrays).

    Parameters
    ----------
    vehicles : sequence of str
    followers : sequence of str
    limits : tuple of float or None
        (``|tau1|``, ``|tau2|``) for the saturated fraction.
    demand : tuple or None
        :func:`auv_sim.results.health.demand_setup` (the followers' offsets and the
        reachable speed and turn rate) for the slot demand; None: not known.
    """

    def __init__(self, *, vehicles, followers=(), limits=None, demand=None):
        self.limits = limits
        self.rows = 0
        self.max_abs_tau = {n: np.zeros(2) for n in vehicles}
        self.max_abs_tau_continuous = {n: np.zeros(2) for n in vehicles}
        self.saturated = {n: np.zeros(2, dtype=np.int64) for n in vehicles}
        self.late_sum = {f: 0.0 for f in followers}
        self.late_max = {f: -math.inf for f in followers}
        self.late_count = 0
        # settled steps (every run, not only formations) and each vehicle's chattering
        # (health.fold_chatter); each follower's slot demand (health.fold_demand)
        self.settled_rows = 0
        self.chatter = {n: [np.zeros(2, dtype=np.int64), np.zeros(2), None]
                        for n in vehicles}
        self.demand = demand
        self.slot_demand = {f: [0, 0.0, 0.0] for f in followers} if demand else {}

    def add(self, *, t, tau_held, tau_continuous, distance=None,
            leader_velocity=None) -> None:
        """Fold in consecutive steps.

        Parameters
        ----------
        t : ndarray, shape (m,)
            Step times, s.
        tau_held, tau_continuous : dict of str to ndarray, shape (m, 2)
            Per vehicle.
        distance : dict of str to ndarray, shape (m,), optional
            Per follower, distance to its slot (m).
        leader_velocity : ndarray, shape (m, 3), optional
            The leader's true (u, v, r) (m/s, m/s, rad/s), for the slot demand.
        """
        self.rows += len(t)
        settled = np.asarray(t) >= FORMATION_SETTLE_TIME - 1e-9
        n_settled = int(settled.sum())
        if n_settled:
            self.settled_rows += n_settled
            for n, held in tau_held.items():
                health.fold_chatter(self.chatter[n], np.asarray(tau_continuous[n])[settled],
                                    np.asarray(held)[settled])
        if self.slot_demand and leader_velocity is not None:
            offsets, reach = self.demand
            lv = np.asarray(leader_velocity, float)
            for f, acc in self.slot_demand.items():
                health.fold_demand(acc, lv, offsets[f], reach)
        for n, held in tau_held.items():
            held = np.abs(held)
            np.maximum(self.max_abs_tau[n], held.max(axis=0), out=self.max_abs_tau[n])
            np.maximum(self.max_abs_tau_continuous[n],
                       np.abs(tau_continuous[n]).max(axis=0),
                       out=self.max_abs_tau_continuous[n])
            if self.limits is not None:
                self.saturated[n] += (held > np.asarray(self.limits)).sum(axis=0)
        if distance and n_settled:
            self.late_count += n_settled
            for f, dist in distance.items():
                d = dist[settled]
                self.late_sum[f] += d.sum()
                self.late_max[f] = max(self.late_max[f], d.max())

    @classmethod
    def from_record(cls, record: RunRecord) -> 'StepStats':
        """The statistics of a record that holds every step, over its rows."""
        fm = record.formation
        followers = list(fm.followers) if fm is not None else []
        stats = cls(vehicles=list(record.vehicles), followers=followers,
                    limits=record_limits(record),
                    demand=health.demand_setup((record.meta or {}).get('scenario'),
                                               followers) if followers else None)
        first = next(iter(record.vehicles.values()))
        leader = [v for n, v in record.vehicles.items() if n not in followers][:1]
        stats.add(t=first.t,
                  tau_held={n: np.asarray(v.tau_held, float)
                            for n, v in record.vehicles.items()},
                  tau_continuous={n: np.asarray(v.tau_continuous, float)
                                  for n, v in record.vehicles.items()},
                  distance={f: _slot_distance(record, f) for f in followers},
                  leader_velocity=(np.asarray(leader[0].state, float)[:, 3:6]
                                   if leader and followers else None))
        return stats


def _slot_distance(record: RunRecord, follower: str) -> np.ndarray:
    """Distance follower to its slot (112) at every row, m."""
    v = record.vehicles[follower]
    slot = record.formation.followers[follower].slot
    return np.hypot(*(np.asarray(v.state, float)[:, :2] - np.asarray(slot, float)).T)


def summarize(record: RunRecord) -> dict:
    """The summary of a run as a JSON-ready dict (layout in the module docstring).

    Parameters
    ----------
    record : RunRecord
        Counts, intervals, maxima, the saturated fraction and the late formation error
        cover every step: from ``record.step_stats`` when the run was decimated, else from
        the rows. Final values come from the last row (always the final step).

    Returns
    -------
    dict
        Plain Python types only (``json.dumps`` works without a custom encoder).
    """
    limits = record_limits(record)
    stats = record.step_stats
    if stats is None:
        stats = StepStats.from_record(record)
    out: dict = {
        'scenario': record.scenario,
        'dt': float(record.dt),
        'duration': float(record.duration),
        'steps': int(record.steps),
        'vehicles': {},
    }
    for name, v in record.vehicles.items():
        pos_err = np.asarray(v.state, float)[-1, :2] - np.asarray(v.reference, float)[-1, :2]
        entry = {
            'final_error': [_f(x) for x in np.asarray(v.error, float)[-1]],
            'final_distance_m': _f(np.hypot(*pos_err)),
            'max_abs_tau': [_f(x) for x in stats.max_abs_tau[name]],
            'max_abs_tau_continuous': [_f(x) for x in stats.max_abs_tau_continuous[name]],
            'saturated_fraction': None,
        }
        if limits is not None and stats.limits is not None:
            entry['saturated_fraction'] = [
                _f(stats.saturated[name][i] / np.float64(stats.rows)) for i in range(2)]
        if v.actuator_trigger:
            entry['actuator_updates'] = {
                ch: event_stats(v.events.get(ch, np.zeros(0, int)), record.dt)
                for ch in CHANNELS}
        changes, variation, _ = stats.chatter[name]
        entry['chattering_after_150s'] = health.chattering_entry(
            stats.settled_rows, changes, variation, record.dt)
        out['vehicles'][name] = entry
    if record.formation is not None:
        fm = record.formation
        out['formation'] = {}
        for name, link in fm.followers.items():
            late = stats.late_count > 0
            out['formation'][name] = {
                'final_error_m': _f(_slot_distance(record, name)[-1]),
                'mean_error_m_after_150s':
                    _f(stats.late_sum[name] / stats.late_count) if late else None,
                'max_error_m_after_150s': _f(stats.late_max[name]) if late else None,
                'broadcasts_received': int(np.asarray(link.received_steps).size),
                'slot_demand': (health.slot_demand_entry(*stats.slot_demand[name],
                                                         stats.demand[1], record.dt)
                                if name in stats.slot_demand else None),
            }
        link_stats = event_stats(fm.broadcast_steps, record.dt)
        out['communication'] = {'leader_velocity': {
            'messages': link_stats['count'],
            'max_interval': link_stats['max_interval'],
            'min_interval': link_stats['min_interval'],
            'last_time': link_stats['last_time'],
            'triggered': bool(fm.communication_trigger),
            'bytes': None if fm.broadcast_bytes is None else int(fm.broadcast_bytes),
        }}
        if fm.channel is not None:
            out['communication']['channel'] = channel_summary(record)
    out['warnings'] = health.demand_warnings(out.get('formation', {}))
    return out


def held_age(delivery_steps, received_steps, n_steps: int, dt: float
             ) -> tuple[float | None, float | None]:
    """Mean and max age (s) of the velocity a follower holds, over steps k from its first
    delivery to N: ``(k - s(k)) dt`` with s(k) the newest sample step delivered by k.

    Parameters
    ----------
    delivery_steps, received_steps : array of int, shape (M,)
        Arrival step and sample step of each delivery, in arrival order.
    n_steps : int
        N.
    dt : float
        s.
    """
    arrive = np.asarray(delivery_steps, dtype=np.int64)
    if arrive.size == 0:
        return None, None
    newest = np.maximum.accumulate(np.asarray(received_steps, dtype=np.int64))
    k = np.arange(arrive[0], n_steps + 1, dtype=np.int64)
    age = (k - newest[np.searchsorted(arrive, k, side='right') - 1]) * dt
    return _f(age.mean()), _f(age.max())


def channel_summary(record: RunRecord) -> dict:
    """``communication.channel`` of the summary (layout in the module docstring)."""
    fm = record.formation
    c = fm.channel
    out = {k: c[k] for k in ('kind', 'modem', 'bit_rate')}
    out['air_time_s'] = c['air_time']
    out['message_bytes'] = c['message_bytes']
    for k in ('offered', 'sent', 'superseded', 'queued'):
        out[k] = int(c[k])
    for k in ('delivered', 'lost', 'lost_range', 'in_flight'):
        out[k] = {f: int(n) for f, n in c[k].items()}
    out['payload_bytes'] = int(c['payload_bytes'])
    out['air_time_bytes'] = int(c['air_time_bytes'])
    out['busy_fraction'] = _f(c['busy_time'] / record.duration) if record.duration else None
    ages = {}
    for name, link in fm.followers.items():
        mean, mx = (None, None) if link.delivery_steps is None else held_age(
            link.delivery_steps, link.received_steps, record.steps, record.dt)
        ages[name] = {'mean': mean, 'max': mx}
    out['held_age_s'] = ages
    out['overloaded'] = out['superseded'] > 0
    out['message'] = (
        f"the trigger offered {out['offered']} broadcasts, the channel sent {out['sent']}: "
        f"{out['superseded']} were superseded in the modem's queue (one frame takes "
        f"{c['air_time']:g} s on air)" if out['overloaded'] else None)
    return out


#: Magnitudes shown in fixed point by :func:`format_number`; scientific outside.
FIXED_RANGE = (1e-3, 1e5)
#: Widest cell :func:`format_number` makes: ``-1.234e+308``.
NUMBER_WIDTH = 11


def format_number(x, *, digits: int = 4, signed: bool = False) -> str:
    """A table cell for any number: compact at every magnitude.

    Parameters
    ----------
    x : int, float or None
        Integers (counts) are written whole below 10^9; floats with ``digits`` significant
        digits, fixed point for ``|x|`` in :data:`FIXED_RANGE` (trailing zeros dropped), else
        scientific; NaN and
        infinities as ``nan``, ``inf``, ``-inf``; ``None`` as ``-``.
    digits : int
        Significant digits of a float.
    signed : bool
        Write ``+`` before positive values (differences).

    Returns
    -------
    str
        At most :data:`NUMBER_WIDTH` characters (``digits = 4``).
    """
    if x is None:
        return '-'
    plus = '+' if signed else ''
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool) and abs(x) < 10 ** 9:
        return format(int(x), f'{plus}d')
    x = float(x)
    if math.isnan(x):
        return 'nan'
    if math.isinf(x):
        return ('-' if x < 0 else plus) + 'inf'
    m = abs(x)
    if m == 0.0:
        return format(x, f'{plus}.0f')
    low, high = FIXED_RANGE
    if low <= m < high:
        decimals = max(0, digits - 1 - math.floor(math.log10(m)))
        text = format(x, f'{plus}.{decimals}f')
        return text.rstrip('0').rstrip('.') if '.' in text else text
    return format(x, f'{plus}.{digits - 1}e')


def format_grid(headers: list[str], rows: list[list[str]]) -> list[str]:
    """Aligned plain-text table: first column left, the others right.

    Parameters
    ----------
    headers : list of str
    rows : list of list of str
        Cells, already formatted (:func:`format_number`).

    Returns
    -------
    list of str
        Header line, rule, one line per row.
    """
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(headers)]
    line = '  '.join(h.ljust(w) if i == 0 else h.rjust(w)
                     for i, (h, w) in enumerate(zip(headers, widths)))
    out = [line, '  '.join('-' * w for w in widths)]
    for r in rows:
        out.append('  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                             for i, (c, w) in enumerate(zip(r, widths))))
    return out


def _pct(x) -> str:
    return '-' if x is None else format_number(100 * x, digits=3)


def format_table(summary: dict) -> str:
    """A readable plain-text rendering of :func:`summarize`'s output.

    Parameters
    ----------
    summary : dict

    Returns
    -------
    str
        Several aligned tables (vehicles, actuator updates, formation, communication),
        no trailing newline.
    """
    lines = [f"scenario {summary['scenario']}: {summary['duration']:g} s at "
             f"dt = {summary['dt']:g} s ({summary.get('steps', '?')} steps)", '']
    rows = []
    for name, v in summary['vehicles'].items():
        e = v['final_error']
        sat = v.get('saturated_fraction')
        rows.append([name, *(format_number(x) for x in e),
                     *(format_number(x) for x in v['max_abs_tau']),
                     _pct(None if sat is None else sat[0]),
                     _pct(None if sat is None else sat[1])])
    lines += format_grid(['vehicle', 'x_e [m]', 'y_e [m]', 'psi_e [rad]', 'max|tau1|',
                         'max|tau2|', 'sat1 [%]', 'sat2 [%]'], rows)
    rows = []
    for name, v in summary['vehicles'].items():
        upd = v.get('actuator_updates')
        if not upd:
            continue
        for ch, st in upd.items():
            rows.append([f'{name} {ch}', format_number(st['count']),
                         format_number(st['min_interval']), format_number(st['max_interval']),
                         format_number(st['last_time'])])
    if rows:
        lines += ['', 'actuator updates (events at k = 0 included)']
        lines += format_grid(['channel', 'updates', 'min gap [s]', 'max gap [s]', 'last [s]'],
                             rows)
    lines += _chattering_table(summary)
    if 'formation' in summary:
        rows = [[name, format_number(f['final_error_m']),
                 format_number(f['mean_error_m_after_150s']),
                 format_number(f.get('max_error_m_after_150s'))]
                for name, f in summary['formation'].items()]
        lines += ['', 'formation: distance follower to its slot (112)']
        lines += format_grid(['follower', 'final [m]', 'mean t>=150s [m]', 'max t>=150s [m]'],
                             rows)
        lines += _slot_demand_table(summary['formation'])
    if 'communication' in summary:
        c = summary['communication']['leader_velocity']
        mode = 'event-triggered' if c.get('triggered') else 'every step'
        lines += ['', f'communication: /formation/leader_velocity ({mode})']
        lines += format_grid(['link', 'messages', 'min gap [s]', 'max gap [s]', 'last [s]'],
                             [['leader_velocity', format_number(c['messages']),
                               format_number(c.get('min_interval')),
                               format_number(c['max_interval']),
                               format_number(c['last_time'])]])
        ch = summary['communication'].get('channel')
        if ch is not None:
            lines += ['', f"channel: {ch['kind']} {ch.get('modem') or ''} "
                          f"({format_number(ch['bit_rate'])} bps, air time "
                          f"{format_number(ch['air_time_s'])} s, busy "
                          f"{_pct(ch['busy_fraction'])} %)"]
            lines += format_grid(
                ['follower', 'offered', 'sent', 'superseded', 'delivered', 'lost',
                 'mean age [s]', 'max age [s]'],
                [[f, format_number(ch['offered']), format_number(ch['sent']),
                  format_number(ch['superseded']), format_number(ch['delivered'][f]),
                  format_number(ch['lost'][f]), format_number(ch['held_age_s'][f]['mean']),
                  format_number(ch['held_age_s'][f]['max'])] for f in ch['delivered']])
            if ch.get('message'):
                lines.append(f"warning: {ch['message']}")
    warnings = summary.get('warnings') or []
    if warnings:
        lines.append('')
    lines += [f'warning: {w}' for w in warnings]
    return '\n'.join(lines)


def _chattering_table(summary: dict) -> list[str]:
    """The vehicles' ``chattering_after_150s`` as table lines (none before 150 s)."""
    rows = []
    for name, v in summary['vehicles'].items():
        ch = v.get('chattering_after_150s')
        if not ch or ch['window_s'] is None:
            continue
        rows.append([name, *(format_number(x) for x in ch['sign_changes_per_min']),
                     *(format_number(x) for x in ch['total_variation'])])
    if not rows:
        return []
    window = next(v['chattering_after_150s']['window_s'] for v in summary['vehicles'].values()
                  if (v.get('chattering_after_150s') or {}).get('window_s') is not None)
    return ['', f'chattering after {FORMATION_SETTLE_TIME:g} s ({format_number(window)} s): '
                f'sign changes of tau a minute, total variation of tau_hat'] + format_grid(
        ['vehicle', 'tau1 [1/min]', 'tau2 [1/min]', 'TV tau_hat1', 'TV tau_hat2'], rows)


def _slot_demand_table(formation: dict) -> list[str]:
    """The followers' ``slot_demand`` as table lines (none when not known)."""
    rows = [[name, format_number(d['max_speed_mps']), format_number(d['reachable_speed_mps']),
             format_number(d['max_turn_rate_radps']),
             format_number(d['reachable_turn_rate_radps']),
             format_number(d['time_over_limits_s'])]
            for name, f in formation.items() if (d := f.get('slot_demand'))]
    if not rows:
        return []
    return ['', 'slot demand (112): most the slot asks for vs what the vehicle reaches at its '
                'input limits'] + format_grid(
        ['follower', 'speed [m/s]', 'reachable', 'turn [rad/s]', 'reachable', 'over [s]'], rows)
