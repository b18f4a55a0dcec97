"""Two runs side by side, from their bags (``auv-etc report A --compare B``): what run B
saves in communication and actuation and pays in error, relative to run A.

:func:`compare` (the ``comparison`` JSON object), :func:`format_compare` (its table) and
:func:`plot_compare` (the figure ``compare.png``), from two :class:`.BagReport` of
:func:`auv_sim.bags.bag_report.build_report`. No rclpy import.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from auv_sim.bags.bag_report import BagReport, _f
# one cell format and one grid for every table of ours (compact at any magnitude)
from auv_sim.results.summary import format_grid as _grid, format_number as _num


def _total_updates(d: dict) -> dict:
    return {v: sum(s['count'] for s in chans.values())
            for v, chans in (d.get('actuator_events') or {}).items()}


def compare(a: BagReport, b: BagReport) -> dict:
    """What run b saves in communication/actuation and pays in error, relative to run a."""
    da, db = a.data, b.data
    out: dict = {'a': str(a.path), 'b': str(b.path)}
    ca, cb = da.get('communication_cost') or {}, db.get('communication_cost') or {}
    if ca or cb:
        ma, mb = ca.get('messages'), cb.get('messages')
        ba, bb = ca.get('bytes'), cb.get('bytes')
        out['communication'] = {
            'messages': [ma, mb], 'bytes': [ba, bb],
            'messages_saved': (ma - mb) if ma is not None and mb is not None else None,
            'messages_saved_fraction': _f(1 - mb / ma) if ma and mb is not None else None,
            'bytes_saved': (ba - bb) if ba is not None and bb is not None else None,
        }
    ua, ub = _total_updates(da), _total_updates(db)
    out['actuator_updates'] = {
        v: {'updates': [ua.get(v), ub.get(v)],
            'saved_fraction': _f(1 - ub[v] / ua[v]) if ua.get(v) and v in ub else None}
        for v in sorted(set(ua) | set(ub))}
    fa, fb = da.get('formation') or {}, db.get('formation') or {}
    out['formation'] = {}
    for f in sorted(set(fa) | set(fb)):
        row = {}
        for key in ('final_error_m', 'mean_error_m_after_150s', 'max_error_m_after_150s'):
            x, y = (fa.get(f) or {}).get(key), (fb.get(f) or {}).get(key)
            row[key] = [x, y]
            row[key + '_paid'] = _f(y - x) if x is not None and y is not None else None
        out['formation'][f] = row
    va, vb = da.get('vehicles') or {}, db.get('vehicles') or {}
    out['tracking'] = {}
    for v in sorted(set(va) | set(vb)):
        x = (va.get(v) or {}).get('final_distance_m')
        y = (vb.get(v) or {}).get('final_distance_m')
        out['tracking'][v] = {'final_distance_m': [x, y],
                              'paid': _f(y - x) if x is not None and y is not None else None}
    return out


def _cost_note(fraction) -> str:
    """Text for B's cost relative to A: ``fraction`` = 1 - B/A."""
    if fraction is None:
        return '-'
    if fraction >= 0:
        return f'{100 * fraction:.1f} % saved by B'
    return f'{-100 * fraction:.1f} % more in B'


def _error_note(paid) -> str:
    """Text for B's error minus A's."""
    if paid is None:
        return '-'
    return 'error paid by B' if paid > 0 else ('no change' if paid == 0 else
                                               'less error in B')


def format_compare(cmp: dict) -> str:
    """The comparison ``cmp`` of :func:`compare` as the table ``auv-etc report A --compare
    B`` prints: A is the baseline, each column B - A."""
    lines = [f"compare  A = {cmp['a']}  (baseline)", f"         B = {cmp['b']}",
             '         B - A: cost saved by B is negative, error paid by B positive', '']
    rows = []
    c = cmp.get('communication')
    if c:
        ma, mb = c['messages']
        ba, bb = c['bytes']
        rows.append(['leader_velocity messages', _num(ma), _num(mb),
                     _num(None if c['messages_saved'] is None else -c['messages_saved'],
                          signed=True),
                     _cost_note(c['messages_saved_fraction'])])
        rows.append(['leader_velocity bytes', _num(ba), _num(bb),
                     _num(None if c['bytes_saved'] is None else -c['bytes_saved'],
                          signed=True),
                     _cost_note(_f(1 - bb / ba) if ba and bb is not None else None)])
    for v, u in cmp['actuator_updates'].items():
        a_, b_ = u['updates']
        rows.append([f'{v} actuator updates', _num(a_), _num(b_),
                     _num(b_ - a_, signed=True) if a_ is not None and b_ is not None else '-',
                     _cost_note(u['saved_fraction'])])
    for f, row in cmp['formation'].items():
        for key, label in (('mean_error_m_after_150s', 'mean formation error t>=150s [m]'),
                           ('final_error_m', 'final formation error [m]')):
            x, y = row[key]
            paid = row[key + '_paid']
            rows.append([f'{f} {label}', _num(x), _num(y),
                         _num(paid, signed=True), _error_note(paid)])
    for v, row in cmp['tracking'].items():
        x, y = row['final_distance_m']
        rows.append([f'{v} final distance to reference [m]', _num(x), _num(y),
                     _num(row['paid'], signed=True), _error_note(row['paid'])])
    lines += _grid(['quantity', 'A', 'B', 'B - A', ''], rows)
    return '\n'.join(lines)


def plot_compare(a: BagReport, b: BagReport, cmp: dict, path: Path) -> Path:
    """Bars of cost (messages, actuator updates) and error, A vs B; formation error over
    time when both bags hold run records."""
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    both_records = a.record is not None and b.record is not None and \
        a.record.formation is not None and b.record.formation is not None
    ncols = 3 if both_records else 2
    fig, axes = plt.subplots(1, ncols, figsize=(5.2 * ncols, 4.4))
    la, lb = _label(a), _label(b)
    # cost
    ax = axes[0]
    labels, va, vb = [], [], []
    c = cmp.get('communication')
    if c:
        labels.append('leader velocity\nmessages')
        va.append(c['messages'][0] or 0)
        vb.append(c['messages'][1] or 0)
    for v, u in cmp['actuator_updates'].items():
        labels.append(f'{v}\nactuator updates')
        va.append(u['updates'][0] or 0)
        vb.append(u['updates'][1] or 0)
    x = np.arange(len(labels))
    ax.bar(x - 0.2, va, 0.4, label=la)
    bars = ax.bar(x + 0.2, vb, 0.4, label=lb)
    for bar, n0, n1 in zip(bars, va, vb):
        if n0:
            ax.annotate(f'{100 * (n1 - n0) / n0:+.1f} %', (bar.get_x() + bar.get_width() / 2,
                        bar.get_height()), ha='center', va='bottom', fontsize=8)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel('messages')
    ax.set_yscale('log' if max(va + vb + [1]) > 50 * max(min(va + vb + [1]), 1) else 'linear')
    ax.set_title('cost (messages sent)')
    ax.legend(fontsize=8)
    # error
    ax = axes[1]
    labels, ea, eb = [], [], []
    for f, row in cmp['formation'].items():
        x_, y_ = row['mean_error_m_after_150s']
        if x_ is None or y_ is None:
            x_, y_ = row['final_error_m']
        labels.append(f'{f}\nformation')
        ea.append(x_ or 0.0)
        eb.append(y_ or 0.0)
    if not labels:  # no formation: the tracking error of each vehicle
        for v, row in cmp['tracking'].items():
            x_, y_ = row['final_distance_m']
            labels.append(f'{v}\nfinal tracking')
            ea.append(x_ or 0.0)
            eb.append(y_ or 0.0)
    x = np.arange(len(labels))
    ax.bar(x - 0.2, ea, 0.4, label=la)
    bars = ax.bar(x + 0.2, eb, 0.4, label=lb)
    for bar, e0, e1 in zip(bars, ea, eb):
        if e0:
            ax.annotate(f'{100 * (e1 - e0) / e0:+.1f} %', (bar.get_x() + bar.get_width() / 2,
                        bar.get_height()), ha='center', va='bottom', fontsize=8)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel('error [m]')
    ax.set_title('error paid (formation: mean t >= 150 s, else final)')
    ax.legend(fontsize=8)
    if both_records:
        ax = axes[2]
        for rep, style in ((a, '-'), (b, '--')):
            rec = rep.record
            for f, link in rec.formation.followers.items():
                v = rec.vehicles[f]
                dist = np.hypot(*(np.asarray(v.state)[:, :2] - np.asarray(link.slot)).T)
                ax.plot(v.t, dist, style, label=f'{_label(rep)} {f}')
        ax.set_xlabel('t [s]')
        ax.set_yscale('log')
        ax.set_ylabel('distance to slot [m]')
        ax.set_title('formation error over time')
        ax.legend(fontsize=7)
    fig.suptitle(f'A = {la}  vs  B = {lb}')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _label(rep: BagReport) -> str:
    name = rep.data.get('scenario')
    return str(name) if name else rep.path.name
