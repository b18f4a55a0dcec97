"""Real-time factor of the ROS 2 graph on formation_etc (400 s, dt 0.01, 3 vehicles,
recording on): multi-process (default), composed (one process), and the in-process engine.

Usage: ``python bench/bench_graph.py [--set duration=100] [--skip-composed]``.
Target: multi-process >= 10x real time (400 s in <= 40 s), bag <= 30 MB.
The real-time factor counts step 0 .. N (the plant's own timing); startup (process start,
discovery, matching) and shutdown (flush, bag close) are reported apart. For each graph run
it also prints where the time goes: the CPU time per step of every process of the run,
sampled from /proc between 1/4 and 3/4 of the steps.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _node_cpu(run_dir: Path) -> dict[str, float]:
    """CPU seconds (user + system) so far of every process of the run, by node name."""
    tick = os.sysconf('SC_CLK_TCK')
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
            stat = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        args = [a.decode(errors='replace') for a in argv]
        if not any(str(run_dir) in a for a in args):
            continue
        names = [a[len('__node:='):] for a in args if a.startswith('__node:=')]
        name = names[0] if names else ('composed' if 'auv_sim.graph.composed' in args else '')
        if name:
            out[name] = (int(stat[11]) + int(stat[12])) / tick
    return out


def _step(run_dir: Path) -> int:
    try:
        return json.loads((run_dir / 'progress.json').read_text()).get('step', -1)
    except (OSError, ValueError):
        return -1


def graph(overrides, composed: bool, out: Path, steps: int) -> dict:
    """One ``auv-etc run``; also the CPU time per step of each of its processes over the
    middle half of the steps (startup and shutdown left out)."""
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc', '--json', '--quiet',
            '--out', str(out)]
    for o in overrides:
        argv += ['--set', o]
    if composed:
        argv.append('--composed')
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=str(REPO))
    marks = []     # (step, wall, cpu by node) at 1/4 and 3/4 of the steps
    for target in (steps // 4, 3 * steps // 4):
        while proc.poll() is None and _step(out) < target:
            time.sleep(0.02)
        if proc.poll() is None:
            marks.append((_step(out), time.perf_counter(), _node_cpu(out)))
    stdout, stderr = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f'auv-etc run failed ({proc.returncode}):\n{stderr[-3000:]}')
    g = json.loads(stdout)['graph']
    g['total_s'] = time.perf_counter() - t0
    if len(marks) == 2 and marks[1][0] > marks[0][0]:
        (k0, w0, c0), (k1, w1, c1) = marks
        n = k1 - k0
        g['cpu_us_per_step'] = {name: 1e6 * (c1[name] - c0.get(name, 0.0)) / n
                                for name in c1}
        g['wall_us_per_step'] = 1e6 * (w1 - w0) / n
    return g


def _where_the_time_goes(label: str, g: dict) -> None:
    cpu = g.get('cpu_us_per_step')
    if not cpu:
        return
    total = sum(cpu.values())
    wall = g['wall_us_per_step']
    ncpu = os.cpu_count() or 1
    print(f'\n{label}: CPU time per step over the middle half of the run '
          f'(wall {wall:.0f} us a step; the processes kept {100 * total / wall / ncpu:.0f} % '
          f'of {ncpu} CPUs busy)')
    print('| process | CPU us/step | share |')
    print('|---|---|---|')
    for name, us in sorted(cpu.items(), key=lambda kv: -kv[1]):
        print(f'| {name} | {us:.0f} | {100 * us / total:.0f} % |')
    print(f'| all | {total:.0f} | 100 % |')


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
    details = []
    with tempfile.TemporaryDirectory() as tmp:
        modes = [('graph, multi-process', False)]
        if not args.skip_composed:
            modes.append(('graph, composed', True))
        for label, composed in modes:
            g = graph(args.overrides, composed, Path(tmp) / label.replace(' ', '_'),
                      sc.steps)
            rows.append((label, g['steps_wall_s'], g['real_time_factor'], g['startup_s'],
                         g['total_s'], g['bag_bytes']))
            details.append((label, g))
    print(f'formation_etc: {sc.duration:g} s, dt = {sc.dt:g} s, {sc.steps + 1} steps, '
          f'{len(sc.vehicles)} vehicles, recording on')
    print('| run | steps wall s | real-time factor | startup s | total s | bag MB |')
    print('|---|---|---|---|---|---|')
    for label, wall, rtf, startup, total, size in rows:
        f = (lambda v, fmt: '-' if v is None else format(v, fmt))
        print(f'| {label} | {wall:.1f} | {rtf:.1f}x | {f(startup, ".1f")} | '
              f'{f(total, ".1f")} | {f(None if size is None else size / 1e6, ".1f")} |')
    for label, g in details:
        _where_the_time_goes(label, g)


if __name__ == '__main__':
    main()
