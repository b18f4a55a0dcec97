"""Girard's dynamic triggering against the thesis's static rules.

Usage: ``python bench/study_dynamic.py [--out DIR] [--write-doc] [--figure PNG]``.

Runs the four studies of ``bench/study_specs/`` (formation_etc and formation_etc_sea, each
with the static rules (97) and (124)-(126) and with the dynamic ones), every run with its
periodic baseline at equal cost, on the same 40 draws of the ten thresholds (a tenth to ten
times the thesis's); the dynamic studies cross them with theta = 0.1, 1, 10 s on each
trigger (decay 1/s, eta0 0). The comparison takes the dynamic runs with the same theta on
both triggers (40 runs a theta, as many as the static rule: no front is denser than
another) and also compares run by run on the same thresholds. ``--write-doc`` replaces the
block between the ``dynamic`` markers of doc/howto/studies.md and draws its figure,
doc/figures/dynamic_pareto.png; ``--figure PNG`` draws the figure into PNG instead. Every
number is computed here, never typed. An existing study directory is resumed (nothing
reruns).
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from doc_block import DOC, FIGURES, write_block  # bench/, beside this script

#: The page that shows the comparison, and its figure.
PAGE = DOC / 'howto' / 'studies.md'
FIGURE = FIGURES / 'dynamic_pareto.png'

SPECS = Path(__file__).resolve().parent / 'study_specs'
SCENARIOS = ('formation_etc', 'formation_etc_sea')
THETAS = (0.1, 1.0, 10.0)
MSGS = 'communication.leader_velocity.messages'
_ERR = re.compile(r'formation\.[^.]+\.mean_error_m_after_150s$')
_UPD = re.compile(r'vehicles\.[^.]+\.actuator_updates\.[^.]+\.count$')
THR = [f'param.actuator_trigger.{k}' for k in ('C.0', 'C.1', 'D.0', 'D.1')] + \
    [f'param.communication_trigger.{k}.{i}' for k in 'AB' for i in range(3)]


def run_studies(out: Path) -> float:
    exe = str(Path(sys.executable).parent / 'auv-etc')
    t0 = time.perf_counter()
    for sc in SCENARIOS:
        for rule in ('static', 'dynamic'):
            subprocess.run([exe, 'sweep', '--study', str(SPECS / f'{sc}_{rule}.yaml'),
                            '--out', str(out / f'{sc}_{rule}'), '--quiet'], check=True)
    return time.perf_counter() - t0


def load(out: Path, sc: str, rule: str) -> pd.DataFrame:
    t = pd.read_parquet(out / f'{sc}_{rule}' / 'table.parquet')
    t = t[t.error_type.isna()].copy()
    t['err'] = t[[c for c in t.columns if _ERR.match(c)]].mean(axis=1)
    t['upd'] = t[[c for c in t.columns if _UPD.match(c)]].sum(axis=1)
    t['msgs'] = t[MSGS]
    return t


def front(x, y) -> list[tuple[int, float]]:
    pts, best = [], np.inf
    for xi, yi in sorted(zip(np.asarray(x), np.asarray(y))):
        if yi < best:
            best = yi
            pts.append((int(xi), float(yi)))
    return pts


def groups(out: Path, sc: str) -> dict:
    """name -> (event-triggered runs, periodic runs) of one scenario, swept points only."""
    st, dy = load(out, sc, 'static'), load(out, sc, 'dynamic')
    st, dy = st[st.point >= 0], dy[dy.point >= 0]
    g = {'static': (st[st.variant == 'point'], st[st.variant == 'periodic'])}
    for th in THETAS:
        sel = dy[(dy['param.actuator_trigger.theta'] == th)
                 & (dy['param.communication_trigger.theta'] == th)]
        g[f'dynamic, theta = {th:g} s'] = (sel[sel.variant == 'point'],
                                          sel[sel.variant == 'periodic'])
    g['periodic (all)'] = (pd.concat([v[1] for v in g.values()]), None)
    return g


def paired(static: pd.DataFrame, dyn: pd.DataFrame) -> dict:
    """Run by run on the same thresholds: the dynamic run's cost as a fraction of the static
    one's, its error minus the static one's (medians), and how often it has both less."""
    cols = ['msgs', 'upd', 'err']
    j = static.set_index(THR)[cols].join(
        dyn.set_index(THR)[cols].rename(columns=lambda c: c + '_d'), how='inner')
    return {'n': len(j), 'msgs': float((j.msgs_d / j.msgs).median()),
            'upd': float((j.upd_d / j.upd).median()),
            'derr': float((j.err_d - j.err).median()),
            'dominates': float(((j.msgs_d <= j.msgs) & (j.upd_d <= j.upd)
                                & (j.err_d <= j.err)).mean())}


def figure(out: Path, path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11.5, 8.0))
    colors = {'static': 'k', 'periodic (all)': 'tab:gray'}
    for c, th in zip(('tab:red', 'tab:blue', 'tab:green'), THETAS):
        colors[f'dynamic, theta = {th:g} s'] = c
    for r, sc in enumerate(SCENARIOS):
        for c, (cost, label) in enumerate((('msgs', 'broadcasts offered in 400 s'),
                                           ('upd', 'actuator updates, all vehicles'))):
            ax = axes[r, c]
            for name, (et, _) in groups(out, sc).items():
                col = colors[name]
                ls = '--' if name.startswith('periodic') else '-'
                ax.scatter(et[cost], et.err, s=6, color=col, alpha=0.35)
                f = front(et[cost], et.err)
                ax.step([p[0] for p in f], [p[1] for p in f], where='post', color=col,
                        ls=ls, label=name)
            ax.set_xscale('log')
            ax.set_xlabel(label)
            ax.set_ylabel('mean formation error after 150 s, m')
            ax.set_title(sc)
            lo = min(min(g[0].err) for g in groups(out, sc).values())
            ax.set_ylim(lo - 0.005, lo + 0.12)
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle('Pareto fronts: static rules (97), (124)-(126) vs Girard\'s dynamic rule '
                 '(40 threshold draws each)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(out: Path) -> dict:
    res = {}
    for sc in SCENARIOS:
        g = groups(out, sc)
        st = g['static'][0]
        rows = {}
        for name, (et, _) in g.items():
            fm, fu = front(et.msgs, et.err), front(et.upd, et.err)
            rows[name] = {'fewest_msgs': fm[0], 'best_err_msgs': fm[-1],
                          'fewest_upd': fu[0], 'best_err_upd': fu[-1],
                          'paired': paired(st, et) if name.startswith('dynamic') else None}
        res[sc] = rows
    return res


def paragraph(res: dict, seconds: float, runs: int) -> str:
    lines = [f'{runs} runs in {seconds:.0f} s on this 2-core machine '
             '(`python bench/study_dynamic.py --write-doc`; the four study files are '
             '`bench/study_specs/*.yaml`).', '',
             '![Pareto fronts of the static and the dynamic rules]'
             f'(../figures/{FIGURE.name})', '',
             '| scenario | rule | fewest broadcasts on the front (error) | lowest error '
             '(broadcasts) | fewest actuator updates on the front (error) | same thresholds: '
             'broadcasts, updates vs static (median) | error vs static (median) | '
             'fewer of both and no larger error |', '|---|---|---|---|---|---|---|---|']
    for sc, rows in res.items():
        for name, r in rows.items():
            p = r['paired']
            pair = (f"{100 * p['msgs']:.0f} %, {100 * p['upd']:.0f} %",
                    f"{1000 * p['derr']:+.1f} mm", f"{100 * p['dominates']:.0f} %") \
                if p else ('-', '-', '-')
            lines.append(
                f"| {sc} | {name} | {r['fewest_msgs'][0]} ({r['fewest_msgs'][1]:.4f} m) | "
                f"{r['best_err_msgs'][1]:.4f} m ({r['best_err_msgs'][0]}) | "
                f"{r['fewest_upd'][0]} ({r['fewest_upd'][1]:.4f} m) | {pair[0]} | {pair[1]} | "
                f"{pair[2]} |")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=Path('studies/dynamic'))
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the dynamic block of doc/howto/studies.md and its figure')
    ap.add_argument('--figure', type=Path, metavar='PNG',
                    help=f'draw the figure here (default with --write-doc: {FIGURE})')
    args = ap.parse_args(argv)
    seconds = run_studies(args.out)
    runs = sum(len(pd.read_parquet(args.out / f'{sc}_{r}' / 'table.parquet'))
               for sc in SCENARIOS for r in ('static', 'dynamic'))
    res = summary(args.out)
    path = args.figure or (FIGURE if args.write_doc else None)
    if path:
        figure(args.out, path)
    text = paragraph(res, seconds, runs)
    print(text)
    if args.write_doc:
        write_block(text, 'dynamic', PAGE)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
