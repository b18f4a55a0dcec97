"""Time the in-process engine on every preset: wall seconds and real-time factor.

Usage: ``python bench/bench_engine.py [PRESET ...] [--repeat N]`` (best of N, default 3).
Target: formation_etc (3 vehicles, 400 s, dt 0.01) at >= 500x real time.
"""
from __future__ import annotations

import argparse
import time

from auv_sim.engine import run_scenario
from auv_sim.scenario import load_scenario

PRESETS = ('stabilize', 'track', 'stabilize_etc', 'track_etc', 'formation', 'formation_etc')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('presets', nargs='*', default=list(PRESETS))
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args()
    print(f'| preset | vehicles | steps | wall s (best of {args.repeat}) | real-time factor |')
    print('|---|---|---|---|---|')
    for name in args.presets:
        sc = load_scenario(name)
        best = float('inf')
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run_scenario(sc)
            best = min(best, time.perf_counter() - t0)
        print(f'| {name} | {len(sc.vehicles)} | {sc.steps} | {best:.3f} | '
              f'{sc.duration / best:.0f}x |')


if __name__ == '__main__':
    main()
