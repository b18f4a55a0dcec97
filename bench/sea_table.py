"""Print the table of formation_etc at sea (Markdown): the thesis's ideal link against
acoustic modems, packet loss, a current, trigger settings fitted to the modem, and the
remedies (current compensation, integral LOS, the navigation filter).

Usage: ``python bench/sea_table.py [--workers N] [--write-doc]``.
Every number is computed here by the in-process engine (full 400 s runs, the graph gives
the same to the last bit), never typed; ``--write-doc`` replaces the block between the
``sea`` markers of doc/reference/results.md.
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from auv_sim.engine import run_scenario
from auv_sim.scenario import load_scenario
from auv_sim.results.summary import summarize

from doc_block import DOC, write_block  # bench/, beside this script

#: The page that shows the table (the how-to guide doc/howto/at_sea.md reads it).
PAGE = DOC / 'reference' / 'results.md'

MICRO = ['channel.kind=acoustic', 'channel.modem=micromodem_rate0']
#: A 0.2 m/s current flowing to +y (beta_c = pi/2): across the first 100 s of the path.
CURRENT = ['current.kind=constant', 'current.speed=0.2', 'current.direction=1.5707963267948966']

COMPENSATED = ['current_compensation.kind=observer']
ILOS = ['formation.guidance=ilos']
RELATIVE = ['actuator_trigger.kind=relative']
FILTER = ['navigation_filter.kind=ekf']

#: (row label, preset, overrides)
CONDITIONS = [
    ('ideal link (the thesis)', 'formation_etc', []),
    ('acoustic 80 bps (Micro-Modem rate 0)', 'formation_etc', MICRO),
    ('acoustic 500 bps', 'formation_etc', ['channel.kind=acoustic', 'channel.modem=modem_500']),
    ('acoustic 5000 bps', 'formation_etc', ['channel.kind=acoustic',
                                            'channel.modem=modem_5000']),
    ('80 bps, 10 % loss (formation_etc_acoustic)', 'formation_etc_acoustic', []),
    ('80 bps, 30 % loss', 'formation_etc_acoustic', ['channel.loss.p=0.3']),
    ('ideal link, 0.2 m/s current', 'formation_etc', CURRENT),
    ('80 bps, 10 % loss, 0.2 m/s current', 'formation_etc_acoustic', CURRENT),
    ('formation_etc_sea (80 bps 10 %, current, mismatch, noise)', 'formation_etc_sea', []),
    ('formation_etc_sea, min_interval = 3.2 s', 'formation_etc_sea', [
        'communication_trigger.min_interval=3.2']),
    ('80 bps, min_interval = 3.2 s (one frame)', 'formation_etc', MICRO + [
        'communication_trigger.min_interval=3.2']),
    ('80 bps, 10 % loss, min_interval = 3.2 s', 'formation_etc_acoustic', [
        'communication_trigger.min_interval=3.2']),
    # the remedies: current compensation, integral LOS, the navigation filter
    ('ideal link, 0.2 m/s current, leader compensated', 'formation_etc',
     CURRENT + COMPENSATED),
    ('ideal link, 0.2 m/s current, leader compensated, integral LOS', 'formation_etc',
     CURRENT + COMPENSATED + ILOS),
    ('ideal sea, actuator trigger on (the reference for the filter)', 'formation_etc',
     RELATIVE),
    ('formation_etc_sea, actuator trigger on', 'formation_etc_sea', RELATIVE),
    ('formation_etc_sea, actuator trigger on, navigation filter', 'formation_etc_sea',
     RELATIVE + FILTER),
    ('formation_etc_sea, actuator trigger on, filter, leader compensated',
     'formation_etc_sea', RELATIVE + FILTER + COMPENSATED),
    ('formation_etc_sea_compensated (the above and integral LOS)',
     'formation_etc_sea_compensated', []),
]


def row(condition) -> dict:
    label, preset, overrides = condition
    scenario = load_scenario(preset, overrides)
    record = run_scenario(scenario)
    s = summarize(record)
    followers = list(record.formation.followers)
    ch = s['communication'].get('channel')
    lv = s['communication']['leader_velocity']
    lead = record.vehicles[scenario.leader.name]
    dist = np.hypot(*(lead.state[:, :2] - lead.reference[:, :2]).T)
    out = {'label': label, 'offered': lv['messages'],
           'leader': (float(dist[-1]), float(dist[lead.t >= 150.0].mean())),
           'sent': ch['sent'] if ch else lv['messages'],
           'delivered': [ch['delivered'][f] if ch else
                         s['formation'][f]['broadcasts_received'] for f in followers],
           'mean': [s['formation'][f]['mean_error_m_after_150s'] for f in followers],
           'max': [s['formation'][f]['max_error_m_after_150s'] for f in followers],
           'updates': [sum(len(v.events[c]) for c in v.events)
                       for v in record.vehicles.values()],
           'busy': ch['busy_fraction'] if ch else None,
           'age': [ch['held_age_s'][f]['mean'] for f in followers] if ch else None}
    return out


def table(rows) -> str:
    head = ('| condition | offered | sent | delivered (f1 / f2) | leader to its reference, '
            'final / mean after 150 s [m] | mean error after 150 s (f1 / f2) [m] | max error '
            'after 150 s (f1 / f2) [m] | mean held age (f1 / f2) [s] | modem busy | '
            'actuator updates (leader / f1 / f2) |')
    lines = [head, '|' + '---|' * 10]
    for r in rows:
        age = '-' if r['age'] is None else ' / '.join(f'{a:.2f}' for a in r['age'])
        busy = '-' if r['busy'] is None else f"{100 * r['busy']:.0f} %"
        lines.append(
            f"| {r['label']} | {r['offered']} | {r['sent']} | "
            f"{' / '.join(map(str, r['delivered']))} | "
            f"{' / '.join(f'{x:.3f}' for x in r['leader'])} | "
            f"{' / '.join(f'{x:.4f}' for x in r['mean'])} | "
            f"{' / '.join(f'{x:.4f}' for x in r['max'])} | {age} | {busy} | "
            f"{' / '.join(map(str, r['updates']))} |")
    return '\n'.join(lines)


def write_doc(text: str) -> None:
    write_block(text, 'sea', PAGE)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the sea block of doc/reference/results.md')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = []
        for i, r in enumerate(pool.map(row, CONDITIONS), 1):
            rows.append(r)
            print(f'[{i}/{len(CONDITIONS)}] {r["label"]} '
                  f'({time.perf_counter() - t0:.0f} s)', file=sys.stderr)
    text = table(rows)
    print(text)
    if args.write_doc:
        write_doc(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
