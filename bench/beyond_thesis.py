"""Beyond the thesis: its laws against this project's options, task by task.

Usage: ``python bench/beyond_thesis.py [--write-doc] [--figure PNG]``.

Every number is computed here by the in-process engine from the presets and ``--set``-style
overrides, never typed; ``--write-doc`` replaces the block between the ``beyond``
markers of doc/reference/results.md, ``--figure`` draws the stopping formation
(``formation_stabilize`` with the thesis's excitation and with its own; the guide
doc/howto/at_sea.md shows it as doc/figures/beyond_formation_stop.png). The options compared:

- ``gains.omega_g`` (with ``C_delta``, ``k_delta``): the slower excitation of
  ``stabilize_smooth_etc``;
- formation_stabilize's excitation (omega_g 0.5, C_delta 1, k_delta 3.5), which every
  vehicle of a stopping formation needs to reach its station;
- ``formation.guidance: slot``: the slot as a full reference;
- ``communication_trigger.signal: reference``: the link carries the leader's reference
  velocity.

Columns: broadcasts on the leader-velocity link; actuator updates of every vehicle (tau_u +
tau_r, k = 0 included) in all and after 200 s; the error (a single AUV: final position
and heading error to its goal or reference; a formation: each follower's distance to its
slot (112), final and mean after 150 s); chattering after 200 s, once a stabilization has settled
(sign changes a minute of tau1 / tau2 and total variation of tau_hat1 / tau_hat2, the
summary's definitions in auv_sim.results.health, worst vehicle).
"""
from __future__ import annotations

import argparse

import numpy as np

from auv_sim.engine import run_scenario
from auv_sim.results import kernels
from auv_sim.scenario import load_scenario

from doc_block import DOC, write_block  # bench/, beside this script

#: The page that shows the table.
PAGE = DOC / 'reference' / 'results.md'

SMOOTH = ['gains.omega_g=0.5', 'gains.C_delta=1.5', 'gains.k_delta=2.5']
#: formation_stabilize's excitation, and the thesis's (thesis.yaml) to compare with
STATION_GAINS = ['gains.omega_g=0.5', 'gains.C_delta=1.0', 'gains.k_delta=3.5']
THESIS_GAINS = ['gains.omega_g=1.0', 'gains.C_delta=2.0', 'gains.k_delta=1.8']
SLOT_REF = ['formation.guidance=slot', 'communication_trigger.signal=reference']
STOP = ['reference={kind: goal, goal: [30, 20, 0.5], segments: null}']
CHATTER_FROM = 200.0        # s: a stabilization has settled by then (its excitation goes on)

#: (task, setting, preset, overrides); the first of a task is the thesis's law.
CASES = [
    ('tracking', 'thesis', 'track_etc', []),
    ('tracking', 'omega_g 0.5 (smooth gains)', 'track_etc', SMOOTH),
    ('stabilization', 'thesis', 'stabilize_etc', []),
    ('stabilization', 'stabilize_smooth_etc', 'stabilize_smooth_etc', []),
    ('stabilization', "formation_stabilize's gains", 'stabilize_etc', STATION_GAINS),
    ('formation tracking', 'thesis (LOS, measured)', 'formation_etc', []),
    ('formation tracking', 'LOS, reference signal', 'formation_etc',
     ['communication_trigger.signal=reference']),
    ('formation tracking', 'slot, reference signal', 'formation_etc', SLOT_REF),
    ('formation tracking', 'slot, measured signal', 'formation_etc',
     ['formation.guidance=slot']),
    ('formation tracking at sea', 'thesis (LOS, measured)', 'formation_etc_sea', []),
    ('formation tracking at sea', 'LOS, reference signal', 'formation_etc_sea',
     ['communication_trigger.signal=reference']),
    ('formation tracking at sea', 'slot, reference signal', 'formation_etc_sea', SLOT_REF),
    ('formation stabilization', "LOS, measured, the thesis's gains", 'formation_etc',
     STOP + ['actuator_trigger.kind=relative']),
    ('formation stabilization', "formation_stabilize with the thesis's gains",
     'formation_stabilize', THESIS_GAINS),
    ('formation stabilization', 'formation_stabilize + smooth gains', 'formation_stabilize',
     SMOOTH),
    ('formation stabilization', 'formation_stabilize, LOS', 'formation_stabilize',
     ['formation.guidance=los']),
    ('formation stabilization', 'formation_stabilize (slot, reference)',
     'formation_stabilize', []),
]


def chattering(v, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Sign changes a minute of (tau1, tau2) and total variation of (tau_hat1, tau_hat2)
    over the steps with t >= CHATTER_FROM (the kernels of the summary's figure)."""
    m = v.t >= CHATTER_FROM - 1e-9
    cont, held = v.tau_continuous[m], v.tau_held[m]
    window = (m.sum() - 1) * dt
    changes = kernels.sign_change(cont[:-1], cont[1:]).sum(axis=0)
    return changes * 60.0 / window, kernels.variation(held[:-1], held[1:]).sum(axis=0)


def measure(preset: str, overrides: list[str]) -> dict:
    sc = load_scenario(preset, overrides)
    rec = run_scenario(sc)
    out = {'broadcasts': None, 'updates': 0, 'updates_late': 0}
    per_min, tv = np.zeros(2), np.zeros(2)
    for v in rec.vehicles.values():
        for ch in ('tau_u', 'tau_r'):
            ev = np.asarray(v.events[ch])
            out['updates'] += ev.size
            out['updates_late'] += int((ev * sc.dt >= CHATTER_FROM - 1e-9).sum())
        s, t = chattering(v, sc.dt)
        per_min, tv = np.maximum(per_min, s), np.maximum(tv, t)
    out['chatter'] = f'{per_min[0]:.1f} / {per_min[1]:.1f}'
    out['tv'] = f'{tv[0]:.1f} / {tv[1]:.1f}'
    if rec.formation is None:
        v = next(iter(rec.vehicles.values()))
        e = v.error[-1]
        out['error'] = f'{np.hypot(e[0], e[1]):.3f} m, {abs(e[2]):.3f} rad'
    else:
        out['broadcasts'] = len(rec.formation.broadcast_steps)
        t = rec.vehicles['leader'].t
        cells = []
        for f, link in rec.formation.followers.items():
            d = np.hypot(*(rec.vehicles[f].state[:, :2] - link.slot).T)
            cells.append(f'{d[-1]:.2f} / {d[t >= 150.0].mean():.2f}')
        out['error'] = ', '.join(cells)
    out['record'] = rec
    return out


def table(results) -> str:
    lines = ['| task | setting | broadcasts | actuator updates (after 200 s) | error: final; '
             'formation: final / mean after 150 s per follower (m) | sign changes a '
             'minute tau1 / tau2 after 200 s | total variation tau_hat1 / tau_hat2 after '
             '200 s |', '|---|---|---|---|---|---|---|']
    for (task, setting, _, _), r in results:
        b = '-' if r['broadcasts'] is None else str(r['broadcasts'])
        lines.append(f"| {task} | {setting} | {b} | {r['updates']} ({r['updates_late']}) | "
                     f"{r['error']} | {r['chatter']} | {r['tv']} |")
    return '\n'.join(lines)


def figure(thesis, new, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), layout='constrained', sharex=True,
                             sharey=True)
    colors = {'leader': 'k', 'follower_1': 'tab:blue', 'follower_2': 'tab:red'}
    for ax, (title, rec) in zip(axes, (thesis, new)):
        for name, v in rec.vehicles.items():
            ax.plot(v.state[:, 0], v.state[:, 1], color=colors.get(name), lw=1.2,
                    label=name)
            ax.plot(*v.state[0, :2], 'o', mfc='none', color=colors.get(name))
            ax.plot(*v.state[-1, :2], 's', color=colors.get(name))
        late = rec.vehicles['leader'].t >= 150.0
        for f, link in rec.formation.followers.items():
            # each follower's station: the goal plus its rotated offset
            ax.plot(*link.slot[late].mean(axis=0), 'x', color='k', ms=9, mew=2, zorder=4,
                    label='stations' if f == 'follower_1' else None)
        ax.plot(30.0, 20.0, '*', color='k', ms=12, label='leader goal')
        n = len(rec.formation.broadcast_steps)
        ax.set_title(f"{title}: {n} broadcast{'s' if n != 1 else ''}", fontsize=10)
        ax.set_xlabel('x [m]')
        ax.set_aspect('equal', adjustable='box')
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('y [m]')
    axes[1].legend(fontsize=8, loc='upper left')
    fig.suptitle('A formation whose leader stops at (30 m, 20 m, 0.5 rad), 400 s, dt = 0.01 s')
    fig.savefig(path, dpi=110)
    print(f'wrote {path}')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the beyond block of doc/reference/results.md')
    ap.add_argument('--figure', metavar='PNG')
    args = ap.parse_args()
    results = []
    for i, case in enumerate(CASES, start=1):
        print(f'[{i}/{len(CASES)}] {case[0]}: {case[1]}', flush=True)
        results.append((case, measure(case[2], case[3])))
    text = table(results)
    print(text)
    if args.write_doc:
        write_block(text, 'beyond', PAGE)
    if args.figure:
        by_setting = {(c[0], c[1]): r['record'] for c, r in results}
        figure(("formation_stabilize with the thesis's excitation",
                by_setting[('formation stabilization',
                            "formation_stabilize with the thesis's gains")]),
               ('formation_stabilize: omega_g 0.5, C_delta 1, k_delta 3.5',
                by_setting[('formation stabilization',
                            'formation_stabilize (slot, reference)')]), args.figure)


if __name__ == '__main__':
    main()
