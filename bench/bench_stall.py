"""A node of the graph stopped (SIGSTOP) for seconds mid-run, then continued (SIGCONT):
how many runs still complete, for each kind of node.

Usage: ``python bench/bench_stall.py [--runs-recorder 20] [--runs 5] [--busy 2]
[--kinds recorder,plant,...] [--stop 6] [--set duration=20] [--fastdds-warnings]
[--keep DIR]``.

Each run is ``auv-etc run`` of formation_etc (formation_etc_acoustic for the acoustic
channel node) with ``--set duration=20``; at step 500 (``--at``) the node is stopped for
``--stop`` s (what a debugger, Ctrl-Z, swapping or a starved machine does) and then
continued. A run completes when the launcher exits 0, the bag is complete, every step is
in it, and the summary from the bag equals the engine's (``auv_sim.engine.run_scenario``).
``--busy N`` runs N busy-loop processes meanwhile (the machine's other load).
``--fastdds-warnings`` has every node log Fast DDS's warnings (its log verbosity set to
Warning through a ``sitecustomize`` on PYTHONPATH); a failed run then prints the
shared-memory transport's lines. Target: 20 of 20 for the recorder, 5 of 5 for
every other kind, with and without ``--busy 2``. Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: kind -> (scenario, node name)
KINDS = {
    'recorder': ('formation_etc', 'recorder'),
    'plant': ('formation_etc', 'plant'),
    'controller': ('formation_etc', 'follower_1_controller'),
    'broadcaster': ('formation_etc', 'leader_broadcaster'),
    'guidance': ('formation_etc', 'follower_2_guidance'),
    'channel': ('formation_etc_acoustic', 'acoustic_channel'),
}

_SITECUSTOMIZE = '''\
import ctypes, glob, os, sys
for _p in glob.glob(os.path.join(sys.prefix, 'lib', 'libfastrtps.so.2*')):
    ctypes.CDLL(_p)._ZN8eprosima7fastdds3dds3Log12SetVerbosityENS2_4KindE(1)  # Warning
    break
'''


def _env(extra_pythonpath: str | None) -> dict:
    env = dict(os.environ)
    paths = [str(REPO)] + ([extra_pythonpath] if extra_pythonpath else [])
    env['PYTHONPATH'] = os.pathsep.join(paths + [p for p in env.get('PYTHONPATH', '')
                                                 .split(os.pathsep) if p])
    return env


def _step(out: Path) -> int:
    try:
        prog = json.loads((out / 'progress.json').read_text())
    except (OSError, ValueError):
        return -1
    return prog.get('step', -1) if prog.get('started') else -1


def _node_pid(out: Path, node: str) -> int | None:
    """The node's process: the one whose command line names its params file."""
    needle = str(out / 'params' / f'{node}.params.yaml').encode()
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if needle in (entry / 'cmdline').read_bytes():
                return int(entry.name)
    return None


def _kill_run(proc: subprocess.Popen, out: Path) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    needle = str(out).encode()
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, ProcessLookupError):
                if needle in (entry / 'cmdline').read_bytes():
                    os.kill(int(entry.name), signal.SIGKILL)


def summary_differences(summary: dict, engine_summary: dict, tol: float = 1e-6) -> list[str]:
    """Keys where the graph's summary differs from the engine's (limits and serialized
    bytes, which only the graph's record knows, left out)."""
    from auv_sim.study.runner import flatten

    graph, engine = flatten(summary), flatten(engine_summary)
    bad = []
    for key, want in engine.items():
        if 'saturated_fraction' in key or key.endswith('.bytes'):
            continue
        got = graph.get(key)
        if isinstance(want, float) and isinstance(got, (int, float)):
            if not (math.isnan(want) and math.isnan(got)) and abs(got - want) > tol:
                bad.append(key)
        elif got != want:
            bad.append(key)
    return bad


def check_run(out: Path, scenario_name: str, overrides, summary: dict,
              engine_cache: dict) -> str | None:
    """Why the finished run is not complete and equal to the engine, or None."""
    from auv_sim.bags.bag import open_bag
    from auv_sim.engine import run_scenario
    from auv_sim.scenario import load_scenario
    from auv_sim.results.summary import summarize

    scenario = load_scenario(scenario_name, list(overrides))
    with open_bag(out / 'bag') as bag:
        if not (bag.has_metadata and bag.complete):
            return 'bag not complete'
        clock = bag.counts().get('/clock', 0)
    if clock != scenario.steps + 1:
        return f'bag has {clock} /clock messages, want {scenario.steps + 1}'
    key = (scenario_name, tuple(overrides))
    if key not in engine_cache:
        engine_cache[key] = summarize(run_scenario(scenario))
    bad = summary_differences(summary, engine_cache[key])
    return f'summary differs from the engine at {bad[:4]}' if bad else None


def stall_run(kind: str, out: Path, *, overrides, at: int, stop: float, env: dict,
              engine_cache: dict, timeout: float = 300) -> tuple[bool, str, float]:
    """One run with the node of ``kind`` stopped ``stop`` s at step ``at``: (completed,
    reason or '', wall s)."""
    scenario_name, node = KINDS[kind]
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', scenario_name, '--out', str(out),
            '--json', '--quiet']
    for o in overrides:
        argv += ['--set', o]
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=str(REPO), start_new_session=True)
    pid = None
    try:
        deadline = time.monotonic() + 120
        while _step(out) < at:
            if proc.poll() is not None:
                tail = [ln for ln in proc.stderr.read().splitlines() if ln.strip()][-1:]
                return False, (f'launcher exited {proc.returncode} before step {at}: '
                               f'{" ".join(tail)[:160]}'), 0.0
            if time.monotonic() > deadline:
                return False, f'step {at} not reached in 120 s', 0.0
            time.sleep(0.02)
        pid = _node_pid(out, node)
        if pid is None:
            return False, f'no process for {node}', 0.0
        os.kill(pid, signal.SIGSTOP)
        time.sleep(stop)
        os.kill(pid, signal.SIGCONT)
        pid = None
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False, f'launcher still running {timeout} s after SIGCONT', 0.0
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            last = [ln for ln in stderr.splitlines() if ln.strip()]
            why = next((ln for ln in last if 'no progress' in ln or 'exited with' in ln),
                       last[-1] if last else '')
            return False, f'exit {proc.returncode}: {why.strip()[:160]}', wall
        why = check_run(out, scenario_name, overrides, json.loads(stdout), engine_cache)
        return why is None, why or '', wall
    finally:
        if pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
        _kill_run(proc, out)


def shm_lines(out: Path, limit: int = 6) -> list[str]:
    """The shared-memory transport's warnings in the run's node logs (--fastdds-warnings)."""
    lines = []
    for log in sorted((out / 'logs').glob('*.log')):
        for ln in log.read_text(errors='replace').splitlines():
            if 'RTPS_TRANSPORT_SHM' in ln or 'RTPS_MSG_OUT' in ln:
                clean = re.sub(r'\x1b\[[0-9;]*m', '', ln)
                lines.append(f'{log.stem}: {clean[24:200]}')
    return lines[:limit] + ([f'... {len(lines) - limit} more'] if len(lines) > limit else [])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--kinds', default=','.join(KINDS),
                    help=f'comma-separated, of {", ".join(KINDS)} (default: all)')
    ap.add_argument('--runs-recorder', type=int, default=20, help='runs for the recorder')
    ap.add_argument('--runs', type=int, default=5, help='runs for every other kind')
    ap.add_argument('--stop', type=float, default=6.0, help='seconds stopped (default 6)')
    ap.add_argument('--at', type=int, default=500, help='step of the SIGSTOP (default 500)')
    ap.add_argument('--set', dest='overrides', action='append', default=None,
                    help='scenario override (default duration=20)')
    ap.add_argument('--busy', type=int, default=0, help='busy-loop processes meanwhile')
    ap.add_argument('--fastdds-warnings', action='store_true',
                    help="nodes log Fast DDS's warnings; failed runs show the SHM ones")
    ap.add_argument('--keep', type=Path, default=None,
                    help='keep the folders of failed runs under this directory')
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(',') if k.strip()]
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        ap.error(f'unknown kinds {unknown}')
    overrides = args.overrides or ['duration=20']

    def _stop(signum, _frame):
        raise KeyboardInterrupt(f'signal {signum}')
    signal.signal(signal.SIGTERM, _stop)     # a stopped bench still kills its runs

    tmp = Path(tempfile.mkdtemp(prefix='bench_stall_'))
    extra = None
    if args.fastdds_warnings:
        (tmp / 'site').mkdir()
        (tmp / 'site' / 'sitecustomize.py').write_text(_SITECUSTOMIZE)
        extra = str(tmp / 'site')
    env = _env(extra)
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.busy)]
    print(f'stall {args.stop:g} s at step {args.at}, {" ".join(overrides)}, '
          f'{args.busy} busy loops, {os.cpu_count()} CPUs', flush=True)
    results = {}
    engine_cache: dict = {}
    try:
        for kind in kinds:
            runs = args.runs_recorder if kind == 'recorder' else args.runs
            done, reasons, walls = 0, [], []
            for i in range(runs):
                out = tmp / f'{kind}_{i}'
                ok, why, wall = stall_run(kind, out, overrides=overrides, at=args.at,
                                          stop=args.stop, env=env, engine_cache=engine_cache)
                if ok:
                    done += 1
                    walls.append(wall)
                    shutil.rmtree(out, ignore_errors=True)
                else:
                    reasons.append(why)
                    print(f'  {kind} run {i + 1}: FAILED: {why}', flush=True)
                    if args.fastdds_warnings:
                        for ln in shm_lines(out):
                            print(f'      {ln}', flush=True)
                    if args.keep and out.exists():
                        args.keep.mkdir(parents=True, exist_ok=True)
                        shutil.move(str(out), str(args.keep / f'{kind}_{i}_{os.getpid()}'))
                    else:
                        shutil.rmtree(out, ignore_errors=True)
            results[kind] = (done, runs, reasons)
            mean = f', {sum(walls) / len(walls):.1f} s a run' if walls else ''
            print(f'{kind:12s} ({KINDS[kind][1]}): {done}/{runs} completed{mean}', flush=True)
    finally:
        for b in busy:
            b.kill()
            b.wait()
        shutil.rmtree(tmp, ignore_errors=True)
    print('summary: ' + ', '.join(f'{k} {d}/{n}' for k, (d, n, _) in results.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
