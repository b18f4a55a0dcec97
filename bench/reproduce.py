"""Print the reproduction table (Markdown) of the four thesis rows of NOTES.md.

Usage: ``python bench/reproduce.py [--dt DT ...]`` (default 0.01). Every number in the
"ours" column is computed here by the in-process engine, never typed.
"""
from __future__ import annotations

import argparse

import numpy as np

from auv_sim.engine import run_scenario
from auv_sim.scenario import load_scenario


def _longest(steps, dt):
    return float(np.diff(steps).max() * dt) if len(steps) > 1 else float('nan')


def rows(dt: float) -> list[tuple[str, str, str]]:
    over = [f'dt={dt!r}']
    out = []
    st = run_scenario(load_scenario('stabilize_etc', over)).vehicles['auv'].events
    out.append(('stabilization ETC (Fig. 11): tau_u / tau_r updates', '5181 / 6129',
                f'{len(st["tau_u"])} / {len(st["tau_r"])}'))
    tr = run_scenario(load_scenario('track_etc', over)).vehicles['auv'].events
    out.append(('tracking ETC (Fig. 12): tau_u / tau_r updates', '774 / 454',
                f'{len(tr["tau_u"])} / {len(tr["tau_r"])}'))
    out.append(('tracking ETC (Fig. 12): longest tau_r interval', '12.79 s',
                f'{_longest(tr["tau_r"], dt):.2f} s'))
    fm = run_scenario(load_scenario('formation_etc', over)).formation.broadcast_steps
    out.append(('formation communication ETC (Fig. 19): broadcasts / last / longest interval',
                '436 / ~107 s / 55.98 s',
                f'{len(fm)} / {fm[-1] * dt:.2f} s / {_longest(fm, dt):.2f} s'))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--dt', type=float, nargs='+', default=[0.01])
    args = ap.parse_args()
    print('| thesis row | thesis | ours | dt (s) |')
    print('|---|---|---|---|')
    for dt in args.dt:
        for what, thesis, ours in rows(dt):
            print(f'| {what} | {thesis} | {ours} | {dt:g} |')


if __name__ == '__main__':
    main()
