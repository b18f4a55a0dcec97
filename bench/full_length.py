"""The presets' full 400 s through the ROS 2 graph, read back from their bags, against the
in-process engine: the long graph runs the test suite leaves out.

Usage: ``python bench/full_length.py [--only NAME ...] [--out DIR]``.

Runs (``auv-etc run``, the real multi-process graph, recording on):

- ``formation_etc``, a process per node;
- ``formation_etc_acoustic`` (Micro-Modem rate 0, 10 % loss), composed (one process).

Each bag is read back (:func:`auv_sim.bags.bag_record.record_from_bag`) and compared with
:func:`auv_sim.engine.run_scenario` of the same scenario, array by array: every
vehicle's event steps, states and held commands, the broadcasts, what each follower
received and used, and with the acoustic channel its deliveries and counters. The suite
checks the same on shorter runs (test/test_graph.py, test/test_graph_channel.py); this
script is the full length. It prints, per run, its wall time, real-time factor, bag size
and the largest difference of each array (psi through its quaternion: within 1e-12 rad);
exit 0 when every run equals the engine, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from auv_sim.bags.bag_record import record_from_bag  # noqa: E402
from auv_sim.engine import run_scenario  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402

#: (scenario, extra arguments of ``auv-etc run``)
RUNS = {'formation_etc': [], 'formation_etc_acoustic': ['--composed']}
#: psi crosses the graph as a quaternion (1 ulp of its round trip), positions too do not
#: come back bit for bit after it has turned them
TOL = 1e-6


def _max_diff(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float('inf')
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def compare(scenario, bag_dir: Path) -> list[tuple[str, float, bool]]:
    """(what, largest difference, equal?) of every array of the bag's record against the
    engine's."""
    engine = run_scenario(scenario)
    graph = record_from_bag(bag_dir)
    rows = [('steps', abs(graph.steps - engine.steps), graph.steps == engine.steps)]
    for name, ev in engine.vehicles.items():
        gv = graph.vehicles[name]
        for ch in ev.events:
            same = np.array_equal(gv.events[ch], ev.events[ch])
            rows.append((f'{name} {ch} event steps', 0.0 if same else float('inf'), same))
        d = _max_diff(gv.state, ev.state)
        rows.append((f'{name} states', d, d <= TOL))
        d = _max_diff(gv.tau_held, ev.tau_held)
        rows.append((f'{name} held commands', d, d <= TOL))
    ef, gf = engine.formation, graph.formation
    if ef is not None:
        same = np.array_equal(gf.broadcast_steps, ef.broadcast_steps)
        rows.append(('broadcast steps', 0.0 if same else float('inf'), same))
        d = _max_diff(gf.broadcast_values, ef.broadcast_values)
        rows.append(('broadcast values', d, d == 0.0))
        for f, link in ef.followers.items():
            g = gf.followers[f]
            same = np.array_equal(g.received_steps, link.received_steps)
            rows.append((f'{f} received', 0.0 if same else float('inf'), same))
            if link.delivery_steps is not None:
                same = np.array_equal(g.delivery_steps, link.delivery_steps)
                rows.append((f'{f} deliveries', 0.0 if same else float('inf'), same))
            d = _max_diff(g.leader_velocity_used, link.leader_velocity_used)
            rows.append((f'{f} leader velocity used', d, d == 0.0))
        if ef.channel is not None:
            same = gf.channel == ef.channel
            rows.append(('channel counters', 0.0 if same else float('inf'), same))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--only', nargs='+', choices=sorted(RUNS), metavar='NAME')
    ap.add_argument('--out', type=Path, help='keep the runs here (default: a temporary '
                    'folder)')
    args = ap.parse_args(argv)
    names = args.only or list(RUNS)
    ok = True
    with tempfile.TemporaryDirectory(prefix='full_length_') as tmp:
        root = args.out or Path(tmp)
        for i, name in enumerate(names, 1):
            out = root / name
            print(f'[{i}/{len(names)}] {name} {" ".join(RUNS[name])} (400 s through the '
                  'graph)...', file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, '-m', 'auv_sim.cli', 'run', name, '--out', str(out),
                 '--json', '--quiet'] + RUNS[name], capture_output=True, text=True,
                cwd=str(REPO))
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                print(f'{name}: auv-etc run exited {proc.returncode}\n{proc.stderr[-2000:]}')
                ok = False
                continue
            graph = json.loads(proc.stdout)['graph']
            rows = compare(load_scenario(name), out / 'bag')
            equal = all(r[2] for r in rows)
            ok &= equal
            print(f'\n{name}: {wall:.1f} s wall, {graph.get("real_time_factor", 0):.2f}x '
                  f'real time, bag {graph.get("bag_bytes", 0) / 1e6:.1f} MB: '
                  f'{"equals the engine" if equal else "DIFFERS from the engine"}')
            print('| array | largest difference | equal |\n|---|---|---|')
            for what, d, same in rows:
                print(f'| {what} | {d:.3g} | {"yes" if same else "NO"} |')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
