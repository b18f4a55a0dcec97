"""Real-time factor of the ROS 2 graph on formation_etc (400 s, dt 0.01, 3 vehicles,
recording on): multi-process (default), composed (one process), and the in-process engine.

Usage: ``python bench/bench_graph.py [--set duration=100] [--skip-composed]``.
Goal (issue 3): multi-process >= 10x real time (400 s in <= 40 s), bag <= 30 MB.
The real-time factor counts step 0 .. N (the plant's own timing); startup (process start,
discovery, matching) and shutdown (flush, bag close) are reported apart.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def graph(overrides, composed: bool, out: Path) -> dict:
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc', '--json', '--quiet',
            '--out', str(out)]
    for o in overrides:
        argv += ['--set', o]
    if composed:
        argv.append('--composed')
    t0 = time.perf_counter()
    res = subprocess.run(argv, capture_output=True, text=True, cwd=str(REPO))
    if res.returncode != 0:
        raise SystemExit(f'auv-etc run failed ({res.returncode}):\n{res.stderr[-3000:]}')
    g = json.loads(res.stdout)['graph']
    g['total_s'] = time.perf_counter() - t0
    return g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--set', dest='overrides', action='append', default=[])
    ap.add_argument('--skip-composed', action='store_true')
    args = ap.parse_args()
    from auv_sim.engine import run_scenario
    from auv_sim.scenario import load_scenario

    sc = load_scenario('formation_etc', args.overrides)
    t0 = time.perf_counter()
    run_scenario(sc)
    engine_s = time.perf_counter() - t0
    rows = [('engine (in-process)', engine_s, sc.duration / engine_s, None, None, None)]
    with tempfile.TemporaryDirectory() as tmp:
        modes = [('graph, multi-process', False)]
        if not args.skip_composed:
            modes.append(('graph, composed', True))
        for label, composed in modes:
            g = graph(args.overrides, composed, Path(tmp) / label.replace(' ', '_'))
            rows.append((label, g['steps_wall_s'], g['real_time_factor'], g['startup_s'],
                         g['total_s'], g['bag_bytes']))
    print(f'formation_etc: {sc.duration:g} s, dt = {sc.dt:g} s, {sc.steps + 1} steps, '
          f'{len(sc.vehicles)} vehicles, recording on')
    print('| run | steps wall s | real-time factor | startup s | total s | bag MB |')
    print('|---|---|---|---|---|---|')
    for label, wall, rtf, startup, total, size in rows:
        f = (lambda v, fmt: '-' if v is None else format(v, fmt))
        print(f'| {label} | {wall:.1f} | {rtf:.1f}x | {f(startup, ".1f")} | '
              f'{f(total, ".1f")} | {f(None if size is None else size / 1e6, ".1f")} |')


if __name__ == '__main__':
    main()
