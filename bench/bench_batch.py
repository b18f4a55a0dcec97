"""Throughput of the batched engine (auv_sim.batch) and of the scalar engine, same run.

Usage: ``python bench/bench_batch.py [--runs N] [--scalar-runs M] [--workers W]``

Runs are formation_etc-sized (3 vehicles, 400 s, dt = 0.01, 40 000 steps) with both
triggers on (actuator (97) ``relative``, communication (124) ``joint``), at random sweep
points (thresholds C, D, A, B and the followers' initial positions vary), as
``auv-etc sweep`` makes them. Printed: runs/s of each engine on one core and in W
processes, their ratio, the JIT compile time (cold, into an empty cache, and loading the
cache), and the largest |state difference| between the two engines on the runs both made.
Target: >= 50 runs/s on this 2-core machine. Then the same for formation_etc_sea
(acoustic link at 80 bps with 10 % loss, current, 5 % model mismatch, noisy odometry and
sonar; channel and noise seeds vary per run), in one process. Takes about two minutes.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def scenarios(n: int, seed: int, preset: str = 'formation_etc'):
    from auv_sim.scenario import load_scenario

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        sea = ([f'channel.seed={seed * 1000 + i}', f'sensor_noise.seed={seed * 1000 + i}']
               if preset == 'formation_etc_sea' else [])
        C, D = rng.uniform(0.05, 0.2, 2), rng.uniform(0.001, 0.01, 2)
        A, B = rng.uniform(0.005, 0.02, 3), rng.uniform(0.002, 0.01, 3)
        x, y = rng.uniform(5.0, 15.0, 2)
        out.append(load_scenario(preset, sea + [
            'actuator_trigger.kind=relative',
            f'actuator_trigger.C=[{C[0]:.6f},{C[1]:.6f}]',
            f'actuator_trigger.D=[{D[0]:.6f},{D[1]:.6f}]',
            f'communication_trigger.A=[{A[0]:.6f},{A[1]:.6f},{A[2]:.6f}]',
            f'communication_trigger.B=[{B[0]:.6f},{B[1]:.6f},{B[2]:.6f}]',
            f'vehicles.follower_1.initial_state=[{x:.6f},{y:.6f},0.7,0.0,0.0,0.0]']))
    return out


def _batch_job(args):
    """One worker's share: (seconds, runs) of run_batch after its warm-up."""
    n, seed, *preset = args
    from auv_sim.batch import compile_batch, run_batch

    compile_batch()
    scs = scenarios(n, seed, *preset)
    run_batch(scs[:1])                      # reference table, first call
    t0, c0 = time.perf_counter(), time.process_time()
    run_batch(scs)
    return time.perf_counter() - t0, n, time.process_time() - c0


def _scalar_job(args):
    n, seed, *preset = args
    from auv_sim.engine import run_scenario

    scs = scenarios(n, seed, *preset)
    t0, c0 = time.perf_counter(), time.process_time()
    for sc in scs:
        run_scenario(sc)
    return time.perf_counter() - t0, n, time.process_time() - c0


def _parallel(job, workers: int, n_each: int) -> float:
    """Runs/s of ``workers`` processes doing ``n_each`` runs each, from the moment the
    slowest started timing to its end (wall: max of their timed sections)."""
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        list(pool.map(_noop, range(workers)))          # processes up
        res = list(pool.map(job, [(n_each, 100 + i) for i in range(workers)]))
    return sum(r[1] for r in res) / max(r[0] for r in res)


def _noop(_):
    return None


def compile_times() -> tuple[float, float]:
    """(cold, cached) seconds of ``compile_batch()`` in fresh processes with an empty and
    then a filled numba cache (NUMBA_CACHE_DIR)."""
    code = ('import time; t0 = time.perf_counter(); from auv_sim.batch import '
            'compile_batch, run_batch; from auv_sim.scenario import load_scenario; '
            'compile_batch(); run_batch([load_scenario("formation_etc", ["duration=0.1"])]);'
            ' print(time.perf_counter() - t0)')
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            p = subprocess.run([sys.executable, '-c', code], env=env, check=True,
                               capture_output=True, text=True)
            out.append(float(p.stdout.split()[-1]))
    return out[0], out[1]


def agreement(n: int, preset: str = 'formation_etc') -> float:
    """Largest |final state difference| batch vs scalar over n sweep points (400 s)."""
    from auv_sim.batch import run_batch
    from auv_sim.engine import run_scenario

    scs = scenarios(n, 7, preset)
    res = run_batch(scs, final_states=True)
    worst = 0.0
    for sc, r in zip(scs, res):
        rec = run_scenario(sc)
        for name, v in rec.vehicles.items():
            worst = max(worst, float(np.max(np.abs(np.subtract(r['final_state'][name],
                                                               v.state[-1])))))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=128, help='batch runs per process')
    ap.add_argument('--scalar-runs', type=int, default=3, help='scalar runs per process')
    ap.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    cold, cached = compile_times()
    print(f'JIT compile: {cold:.1f} s cold (empty cache), {cached:.2f} s from the cache '
          f'(import + load + one 10-step run)')
    from auv_sim.batch import compile_batch
    compile_batch()
    load = os.getloadavg()[0]
    t, n, c = _batch_job((args.runs, 1))
    b1, b1c = n / t, n / c
    t, n, c = _scalar_job((args.scalar_runs, 1))
    s1, s1c = n / t, n / c
    bw = _parallel(_batch_job, args.workers, args.runs)
    sw = _parallel(_scalar_job, args.workers, args.scalar_runs)
    print('formation_etc, 3 vehicles, 400 s, dt 0.01, both triggers, random sweep points; '
          f'load average {load:.1f} on {os.cpu_count()} cores at the start')
    print(f'| engine | 1 process, runs/s wall | 1 process, runs per CPU-second | '
          f'{args.workers} processes, runs/s wall |')
    print('|---|---|---|---|')
    print(f'| batch (numba) | {b1:.1f} | {b1c:.1f} | {bw:.1f} |')
    print(f'| scalar (Python) | {s1:.2f} | {s1c:.2f} | {sw:.2f} |')
    print(f'| ratio | {b1 / s1:.0f}x | {b1c / s1c:.0f}x | {bw / sw:.0f}x |')
    print(f'batch: {1e3 / b1c:.1f} CPU-ms a run; goal >= 50 runs/s on this machine: '
          f'{"met" if bw >= 50 else "NOT met"} ({bw:.1f} runs/s wall with '
          f'{args.workers} processes; other load on the machine counts against it)')
    print(f'agreement (4 runs of 400 s): max |state_batch - state_scalar| = '
          f'{agreement(4):.3g}')
    sea = 'formation_etc_sea'
    t, n, c = _batch_job((args.runs // 4, 2, sea))
    b1, b1c = n / t, n / c
    t, n, c = _scalar_job((args.scalar_runs, 2, sea))
    s1, s1c = n / t, n / c
    print(f'{sea} (acoustic 80 bps, current, mismatch, noise), 1 process: batch '
          f'{b1:.1f} runs/s wall ({b1c:.1f} per CPU-second), scalar {s1:.2f} ({s1c:.2f}); '
          f'ratio {b1 / s1:.0f}x ({b1c / s1c:.0f}x per CPU-second); agreement (2 runs): '
          f'max |state difference| = {agreement(2, sea):.3g}')


if __name__ == '__main__':
    main()
