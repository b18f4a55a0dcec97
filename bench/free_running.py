"""The free-running graph (``auv-etc run --free``) against the engine and lockstep.

Usage: ``python bench/free_running.py [--quick] [--sampling | --large] [--write-doc]``

Runs, each through ``auv-etc run --json`` on a leased domain, one after the other:

1. formation_etc (400 s) free at 1x and at 4x: each follower's mean slot error after
   150 s against the engine's, broadcasts and actuator updates against the engine's,
   published = in bag = received by each follower, the commands later than one step
   (latency > dt) as a share of the steps;
2. ``--large``: formation_50, 60 s, free at 1x with ``free.odometry_rate: 20`` (and the
   sonar at 20 Hz), a process per node and ``--composed`` (the plant, the recorder, and
   the other 101 nodes in one process): nothing lost, p99 latency, ``graph.cpu_cores``
   (the ``free-large`` block);
3. the highest rate (of 1, 2, 4, 8, 16) at which formation_etc and formation_10 keep the
   late commands within 1 % of the steps (100 s runs), a process per node and composed;
4. formation_etc in lockstep, for its real-time factor and its bit-for-bit record;
5. ``--sampling``: formation_etc (200 s) free at 2x with the odometry and sonar at 50,
   20 and 10 Hz (the rates of real navigation) against 100 Hz: the slot errors and the
   actuator updates (the ``sampling`` block of the page).

Prints a table; ``--write-doc`` also puts it into doc/reference/speed.md (the
``free-running`` block). ``--quick``: 60 s runs instead of 400 / 100 s (a smoke run, not
the figures). The machine is shared and drifts: the figures are one run's.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from doc_block import DOC, write_block  # noqa: E402

#: The share of the steps allowed to have a command later than one step.
LATE_BOUND = 0.01
RATES = (1, 2, 4, 8, 16)


def run(scenario: str, out: Path, overrides=(), extra=()) -> dict:
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', scenario, '--out', str(out),
            '--json', '--quiet', *extra]
    for o in overrides:
        argv += ['--set', o]
    print('$', ' '.join(argv[2:]), file=sys.stderr, flush=True)
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        return {'failed': proc.stderr.strip().splitlines()[-1] if proc.stderr else
                f'exit {proc.returncode}'}
    return json.loads(proc.stdout)


def engine(scenario: str, overrides=()) -> dict:
    from auv_sim.engine.run import run_scenario
    from auv_sim.results.summary import summarize
    from auv_sim.scenario import load_scenario

    return summarize(run_scenario(load_scenario(scenario, list(overrides))))


def _updates(summary: dict, topic_counts: dict | None = None) -> int:
    """Actuator updates of every vehicle: thruster messages in the bag (graph) or the
    engine's event counts."""
    if topic_counts is not None:
        return sum(n for t, n in topic_counts.items() if '/thruster/' in t)
    return sum(int(x['count']) for v in summary['vehicles'].values()
               for x in (v.get('actuator_updates') or {}).values())


def late_share(got: dict, steps: int) -> float | None:
    lat = got.get('graph', {}).get('latency_s') or {}
    return None if not lat else lat['late_samples'] / steps


def row(name: str, got: dict, eng: dict | None, steps: int, samples: int | None = None
        ) -> dict:
    """One run's figures; ``samples``: odometry samples per vehicle (default ``steps``,
    a sample every step), what the share of late samples is of."""
    if 'failed' in got:
        return {'case': name, 'failed': got['failed']}
    g = got['graph']
    lat = g.get('latency_s') or {}
    counts = g.get('leader_velocity_counts') or {}
    out = {'case': name, 'rate': g.get('rate'), 'achieved': g.get('rate_achieved')
           or g.get('real_time_factor'), 'cpu_cores': g.get('cpu_cores'),
           'p50_ms': None if lat.get('p50') is None else 1e3 * lat['p50'],
           'p99_ms': None if lat.get('p99') is None else 1e3 * lat['p99'],
           'max_ms': None if lat.get('max') is None else 1e3 * lat['max'],
           'late_pct': None if not lat else 100 * lat['late_samples'] / (samples or steps),
           'broadcasts': counts.get('published'),
           'lossless': bool(counts) and counts.get('in_bag') == counts.get('published')
           and all(r == counts.get('published') for r in counts.get('received', {}).values()),
           'updates': _updates(got, g.get('topic_counts'))}
    if 'formation' in got:
        errors = {f: v['mean_error_m_after_150s'] for f, v in got['formation'].items()}
        if any(e is not None for e in errors.values()):      # runs of 150 s or more
            out['errors'] = errors
    if eng is not None:
        out['engine_broadcasts'] = eng['communication']['leader_velocity']['messages']
        # a continuous actuator updates every step: steps + 1 per channel and vehicle
        out['engine_updates'] = _updates(eng) or 2 * len(eng['vehicles']) * (steps + 1)
        out['engine_errors'] = {f: v['mean_error_m_after_150s']
                                for f, v in eng['formation'].items()}
    return out


def highest_rate(scenario: str, tmp: Path, duration: float, dt: float = 0.01,
                 composed: bool = False) -> dict:
    steps = round(duration / dt)
    best, tried = None, []
    for rate in RATES:
        got = run(scenario, tmp / f'{scenario}-rate{rate}-{int(composed)}',
                  [f'duration={duration}'],
                  ['--free', '--rate', str(rate)] + (['--composed'] if composed else []))
        share = late_share(got, steps)
        achieved = got.get('graph', {}).get('rate_achieved')
        tried.append({'rate': rate, 'late_pct': None if share is None else 100 * share,
                      'achieved': achieved, 'failed': got.get('failed')})
        print(f'{scenario} at {rate}x: late {tried[-1]["late_pct"]} %, achieved {achieved}',
              file=sys.stderr, flush=True)
        if share is None or share > LATE_BOUND or achieved is None or achieved < 0.95 * rate:
            break
        best = rate
    return {'scenario': scenario + (' composed' if composed else ''), 'highest_rate': best,
            'tried': tried}


def _f(value, fmt='{:.2f}'):
    return '–' if value is None else fmt.format(value)


def table(rows: list[dict], rates: list[dict]) -> str:
    lines = ['| run | rate asked / achieved | mean error after 150 s, m (engine) | '
             'broadcasts (engine) | actuator updates (engine) | latency p50 / p99 / max, ms | '
             'steps with a command later than dt, % | lost | cores |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        if 'failed' in r:
            lines.append(f'| {r["case"]} | failed: {r["failed"]} |||||||')
            continue
        errors = ' / '.join(
            f'{_f(r["errors"][f], "{:.3f}")} ({_f(r["engine_errors"][f], "{:.3f}")})'
            if 'engine_errors' in r else _f(r['errors'][f], '{:.3f}')
            for f in sorted(r.get('errors', {}))) or '–'
        b = (f'{r["broadcasts"]} ({r["engine_broadcasts"]})' if 'engine_broadcasts' in r
             else _f(r['broadcasts'], '{}'))
        lines.append(
            f'| {r["case"]} | {_f(r["rate"], "{:g}")} / {_f(r["achieved"])} | {errors} | {b} '
            f'| {r["updates"]}' + (f' ({r["engine_updates"]})' if 'engine_updates' in r else '')
            + f' | {_f(r["p50_ms"], "{:.1f}")} / {_f(r["p99_ms"], "{:.1f}")} / '
            f'{_f(r["max_ms"], "{:.0f}")} | {_f(r["late_pct"])} | '
            f'{"none" if r["lossless"] else "see counts"} | {_f(r["cpu_cores"])} |')
    lines.append('')
    for r in rates:
        tried = ', '.join(f'{t["rate"]}x: ' + (f'{t["late_pct"]:.2f} % late, '
                                               f'{_f(t["achieved"])}x achieved'
                                               if t['late_pct'] is not None else
                                               f'failed ({t["failed"]})')
                          for t in r['tried'])
        lines.append(f'- {r["scenario"]}: highest rate with at most 1 % of the steps late: '
                     f'{_f(r["highest_rate"], "{}x")} ({tried}).')
    return '\n'.join(lines)


def sampling(tmp: Path, duration: float = 200, rate: float = 2.0) -> str:
    """formation_etc free at ``rate``, odometry and sonar at 100, 50, 20 and 10 Hz."""
    eng = engine('formation_etc', [f'duration={duration}'])
    lines = ['| odometry and sonar | mean error after 150 s, m (engine at 100 Hz) | '
             'broadcasts | samples with a command later than dt, % |', '|---|---|---|---|']
    for hz in (100, 50, 20, 10):
        over = [f'duration={duration}', f'free.odometry_rate={hz}', f'free.sonar_rate={hz}']
        got = run('formation_etc', tmp / f'hz{hz}', over, ['--free', '--rate', str(rate)])
        if 'failed' in got:
            lines.append(f'| {hz} Hz | failed: {got["failed"]} | | |')
            continue
        errors = ' / '.join(f'{got["formation"][f]["mean_error_m_after_150s"]:.3f} '
                            f'({eng["formation"][f]["mean_error_m_after_150s"]:.3f})'
                            for f in sorted(eng['formation']))
        samples = round(duration * hz)
        lines.append(f'| {hz} Hz | {errors} | '
                     f'{got["graph"]["leader_velocity_counts"]["published"]} | '
                     f'{100 * late_share(got, samples):.2f} |')
    return '\n'.join(lines)


def large(tmp: Path) -> list[dict]:
    """formation_50, 60 s, free at 1x with its odometry and sonar at 20 Hz: a process per
    node, then composed (the plant, the recorder and the other 101 nodes in one)."""
    f50 = ['duration=60', 'free.odometry_rate=20', 'free.sonar_rate=20']
    rows = []
    for composed in ((), ('--composed',)):
        name = 'formation_50 free 1x, 20 Hz, 60 s' + (', composed' if composed else '')
        rows.append(row(name, run('formation_50', tmp / f'f50{len(composed)}', f50,
                                  ['--free', *composed]), None, 6000, samples=1200))
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--quick', action='store_true', help='60 s runs (a smoke run)')
    p.add_argument('--sampling', action='store_true',
                   help='only the sampling runs (50, 20, 10 Hz odometry)')
    p.add_argument('--write-doc', action='store_true',
                   help='write the table into doc/reference/speed.md')
    p.add_argument('--large', action='store_true',
                   help='only formation_50 (a process per node, and composed)')
    args = p.parse_args()
    long, short = (60, 60) if args.quick else (400, 100)
    if args.large:
        with tempfile.TemporaryDirectory(prefix='free_running_') as tmp:
            rows = large(Path(tmp))
        print(json.dumps(rows, indent=1, default=str), file=sys.stderr)
        text = table(rows, [])
        print(text)
        if args.write_doc:
            write_block(text, 'free-large', DOC / 'reference' / 'speed.md')
        return 0
    if args.sampling:
        with tempfile.TemporaryDirectory(prefix='free_running_') as tmp:
            text = sampling(Path(tmp), *((60,) if args.quick else ()))
        print(text)
        if args.write_doc and not args.quick:
            write_block(text, 'free-sampling', DOC / 'reference' / 'speed.md')
        return 0
    rows, rates = [], []
    with tempfile.TemporaryDirectory(prefix='free_running_') as tmp:
        tmp = Path(tmp)
        over = [f'duration={long}']
        eng = engine('formation_etc', over)
        steps = round(long / 0.01)
        for rate in (1, 4):
            extra = ['--free'] + (['--rate', str(rate)] if rate != 1 else [])
            rows.append(row(f'formation_etc free {rate}x', run(
                'formation_etc', tmp / f'fe{rate}', over, extra), eng, steps))
        rows.append(row('formation_etc lockstep', run('formation_etc', tmp / 'lock', over),
                        eng, steps))
        for composed in (False, True):
            for scenario in ('formation_etc', 'formation_10'):
                rates.append(highest_rate(scenario, tmp, short, composed=composed))
    print(json.dumps({'rows': rows, 'rates': rates}, indent=1, default=str), file=sys.stderr)
    text = table(rows, rates)
    print(text)
    if args.write_doc and not args.quick:
        write_block(text, 'free-running', DOC / 'reference' / 'speed.md')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
