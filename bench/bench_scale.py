"""Cost against the number of followers N: the engine, the batched engine, the
composed and the multi-process ROS 2 graph, with memory and bag size.

Usage: ``python bench/bench_scale.py [--n 2 5 10 20 50] [--duration 10] [--skip-graph]
[--multi-max 50] [--figure doc/figures/scale.png] [--json FILE] [--from-json FILE]``.

Every formation is formation_10's (both ETCs on) with ``formation.shape`` a 4 m grid of
N followers in rows of at most 10. Per N it prints:

- engine: wall seconds per simulated second (``run_scenario`` in this process, best of 3);
- batch: runs per second of the compiled batched engine (8 runs of the scenario, compile
  excluded) and the peak memory the call adds (tracemalloc of its arrays);
- composed / multi-process graph (``auv-etc run --json``): real-time factor over the
  steps, start-up time, the peak of the run's processes' summed proportional set size
  (PSS, sampled every 0.2 s from /proc), bag size per simulated second, and the CPU per
  step of each kind of node as ``auv-etc run`` reports it.

Figures are of one sitting on this machine (2 cores): compare ratios within a run, not
against another day's numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
AUV_ETC = Path(sys.executable).parent / 'auv-etc'


def shape(n: int) -> list[str]:
    return [f'formation.shape={{kind: grid, followers: {n}, spacing: 4.0, '
            f'columns: {min(n, 10)}, scatter: 0.5, seed: 0}}']


def engine_cost(n: int, duration: float) -> float:
    from auv_sim.engine import run_scenario
    from auv_sim.scenario import load_scenario

    sc = load_scenario('formation_10', shape(n) + [f'duration={duration}'])
    best = float('inf')
    for _ in range(3):
        t0 = time.perf_counter()
        run_scenario(sc, memory_check=False)
        best = min(best, time.perf_counter() - t0)
    return best / duration


def batch_cost(n: int, duration: float, runs: int = 8) -> tuple[float, float]:
    from auv_sim.batch import run_batch
    from auv_sim.scenario import load_scenario

    scs = [load_scenario('formation_10', shape(n) + [f'duration={duration}',
                                                   f'communication_trigger.A.0={a}'])
           for a in [0.005 + 0.002 * i for i in range(runs)]]
    run_batch(scs[:1])                                  # compile (cached on disk)
    tracemalloc.start()
    t0 = time.perf_counter()
    run_batch(scs)
    wall = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return runs / wall, peak / 2**20


def _rss_of_run(run_dir: str) -> int:
    """Proportional set size (bytes; /proc/PID/smaps_rollup's Pss: a page shared by n
    processes counts 1/n in each, so shared libraries and the shared-memory segments are
    not counted once per process) of every process whose command line names
    ``run_dir``."""
    total = 0
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            with open(f'/proc/{entry.name}/cmdline', 'rb') as f:
                if run_dir.encode() not in f.read():
                    continue
            with open(f'/proc/{entry.name}/smaps_rollup') as f:
                for line in f:
                    if line.startswith('Pss:'):
                        total += int(line.split()[1]) * 1024
                        break
        except OSError:
            continue
    return total


def graph_cost(n: int, duration: float, composed: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix='auv_scale_') as tmp:
        out = Path(tmp) / 'run'
        argv = [str(AUV_ETC), 'run', 'formation_10', '--json', '--out', str(out),
                '--set', f'duration={duration}'] + [x for s in shape(n) for x in ('--set', s)]
        if composed:
            argv.append('--composed')
        peak = [0]
        done = threading.Event()

        def sample():
            while not done.wait(0.2):
                peak[0] = max(peak[0], _rss_of_run(str(out)))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        t0 = time.perf_counter()
        p = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
        wall = time.perf_counter() - t0
        done.set()
        sampler.join()
        if p.returncode != 0:
            return {'error': p.stderr.strip().splitlines()[-1:] or [f'exit {p.returncode}'],
                    'wall_s': wall}
        g = json.loads(p.stdout)['graph']
        lv = g.get('leader_velocity_counts') or {}
        return {'rtf': g['real_time_factor'], 'startup_s': g['startup_s'], 'wall_s': wall,
                'discovery': g.get('discovery'),
                'rss_mib': peak[0] / 2**20, 'bag_mib_per_s': g['bag_bytes'] / 2**20 / duration,
                'cpu_per_step_us': g.get('cpu_per_step_us'),
                # published = in bag = received by every follower
                'lossless': bool(lv) and lv['published'] == lv['in_bag'] and all(
                    v == lv['published'] for v in lv['received'].values())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--n', type=int, nargs='+', default=[2, 5, 10, 20, 50])
    ap.add_argument('--duration', type=float, default=10.0, help='simulated s per run')
    ap.add_argument('--skip-graph', action='store_true')
    ap.add_argument('--multi-max', type=int, default=50,
                    help='largest N run multi-process (default 50; 50 followers take about '
                         '4 minutes for 10 simulated s on 2 cores)')
    ap.add_argument('--figure', type=Path)
    ap.add_argument('--json', type=Path)
    ap.add_argument('--from-json', type=Path, help='print and draw the rows of a --json file')
    args = ap.parse_args(argv)
    rows = json.loads(args.from_json.read_text()) if args.from_json else []
    for n in [] if args.from_json else args.n:
        r = {'n': n, 'engine_s_per_s': engine_cost(n, args.duration)}
        r['batch_runs_per_s'], r['batch_mib'] = batch_cost(n, args.duration)
        if not args.skip_graph:
            r['composed'] = graph_cost(n, args.duration, True)
            if n <= args.multi_max:
                r['multi'] = graph_cost(n, args.duration, False)
        rows.append(r)
        print(json.dumps(r), file=sys.stderr)
    print('| N | engine [s per sim s] | batch [runs/s] | batch memory [MiB] | composed RTF | '
          'multi-process RTF | multi start-up [s] | multi memory (PSS) [MiB] | '
          'bag [MiB per sim s] | '
          'nothing lost | discovery |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        c, m = r.get('composed', {}), r.get('multi', {})

        def f(d, k, fmt):
            return fmt.format(d[k]) if d.get(k) is not None else d.get('error', ['-'])[0]
        print(f"| {r['n']} | {r['engine_s_per_s']:.3f} | {r['batch_runs_per_s']:.1f} | "
              f"{r['batch_mib']:.1f} | {f(c, 'rtf', '{:.2f}x')} | {f(m, 'rtf', '{:.2f}x')} | "
              f"{f(m, 'startup_s', '{:.1f}')} | {f(m, 'rss_mib', '{:.0f}')} | "
              f"{f(m, 'bag_mib_per_s', '{:.2f}')} | "
              f"{'yes' if m.get('lossless') else ('-' if not m else 'NO')} | "
              f"{m.get('discovery') or '-'} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.figure:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        ns = [r['n'] for r in rows]
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].loglog(ns, [r['engine_s_per_s'] for r in rows], 'o-', label='engine')
        ax[0].loglog(ns, [1.0 / r['batch_runs_per_s'] / args.duration for r in rows], 's-',
                     label='batched engine (per run)')
        for key, label in (('composed', 'composed graph'), ('multi', 'multi-process graph')):
            pts = [(r['n'], 1.0 / r[key]['rtf']) for r in rows
                   if r.get(key, {}).get('rtf')]
            if pts:
                ax[0].loglog(*zip(*pts), '^-', label=label)
        ax[0].axhline(1.0, color='k', lw=0.8, ls=':')
        ax[0].set_xticks(ns, [str(n) for n in ns])
        ax[0].minorticks_off()
        ax[0].set_xlabel('followers N')
        ax[0].set_ylabel('wall s per simulated s')
        ax[0].legend(fontsize=8)
        pts = [(r['n'], r['multi']['rss_mib']) for r in rows if r.get('multi', {}).get('rss_mib')]
        if pts:
            ax[1].plot(*zip(*pts), 'o-', label='multi-process graph, memory MiB (sum of PSS)')
        pts = [(r['n'], 100 * r['multi']['bag_mib_per_s']) for r in rows
               if r.get('multi', {}).get('bag_mib_per_s')]
        if pts:
            ax[1].plot(*zip(*pts), 's-', label='bag, MiB per 100 simulated s')
        ax[1].set_xlabel('followers N')
        ax[1].legend(fontsize=8)
        fig.suptitle('Cost against the number of followers (formation_10 grid, both ETCs)')
        fig.tight_layout()
        fig.savefig(args.figure, dpi=110)
        print(f'figure: {args.figure}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
