"""Print the reproduction table (Markdown) of the four rows the thesis reports numbers for.

Usage: ``python bench/reproduce.py [--dt DT ...] [--write-doc]`` (default 0.01).
Every number in the "ours" column is computed here by the in-process engine, never typed;
``--write-doc`` replaces the block between the ``reproduce`` markers of
doc/reference/reproduction.md (``make reproduce`` runs it at dt = 0.01, 0.005, 0.02 s).
"""
from __future__ import annotations

import argparse

import numpy as np

from auv_sim.engine import run_scenario
from auv_sim.scenario import load_scenario

from doc_block import DOC, write_block  # bench/, beside this script

#: The page that shows the table.
PAGE = DOC / 'reference' / 'reproduction.md'


def _longest(steps, dt):
    return float(np.diff(steps).max() * dt) if len(steps) > 1 else float('nan')


def _dev(ours: float, thesis: float) -> str:
    return f'{100.0 * (ours - thesis) / thesis:+.0f} %'


def rows(dt: float) -> list[tuple[str, str, str, str]]:
    """(row, thesis, ours, deviation) for the four thesis rows at step ``dt``."""
    over = [f'dt={dt!r}']
    out = []
    st = run_scenario(load_scenario('stabilize_etc', over)).vehicles['auv'].events
    nu, nr = len(st['tau_u']), len(st['tau_r'])
    out.append(('stabilization ETC (Fig. 11): tau_u / tau_r updates', '5181 / 6129',
                f'{nu} / {nr}', f'{_dev(nu, 5181)} / {_dev(nr, 6129)}'))
    tr = run_scenario(load_scenario('track_etc', over)).vehicles['auv'].events
    nu, nr = len(tr['tau_u']), len(tr['tau_r'])
    out.append(('tracking ETC (Fig. 12): tau_u / tau_r updates', '774 / 454',
                f'{nu} / {nr}', f'{_dev(nu, 774)} / {_dev(nr, 454)}'))
    longest = _longest(tr['tau_r'], dt)
    out.append(('tracking ETC (Fig. 12): longest tau_r interval', '12.79 s',
                f'{longest:.2f} s', _dev(longest, 12.79)))
    fm = run_scenario(load_scenario('formation_etc', over)).formation.broadcast_steps
    last, longest = fm[-1] * dt, _longest(fm, dt)
    out.append(('formation communication ETC (Fig. 19): broadcasts / last / longest interval',
                '436 / ~107 s / 55.98 s',
                f'{len(fm)} / {last:.2f} s / {longest:.2f} s',
                f'{_dev(len(fm), 436)} / {_dev(last, 107)} / {_dev(longest, 55.98)}'))
    return out


def table(dts) -> str:
    lines = ['| thesis row | thesis | ours | deviation | dt (s) |', '|---|---|---|---|---|']
    for dt in dts:
        for what, thesis, ours, dev in rows(dt):
            lines.append(f'| {what} | {thesis} | {ours} | {dev} | {dt:g} |')
    return '\n'.join(lines)


def write_doc(text: str) -> None:
    write_block(text, 'reproduce', PAGE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--dt', type=float, nargs='+', default=[0.01])
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the reproduction block of doc/reference/reproduction.md')
    args = ap.parse_args()
    text = table(args.dt)
    print(text)
    if args.write_doc:
        write_doc(text)


if __name__ == '__main__':
    main()
