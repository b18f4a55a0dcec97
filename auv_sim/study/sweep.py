"""``auv-etc sweep``: run a study into a table.

::

    auv-etc sweep SCENARIO [--set K=V ...] [--grid K=V1,V2,...] [--random K=LOW:HIGH[:SCALE]]
                  [--samples S] [--seed N] [--baseline periodic] --out DIR
                  [--workers N | --dask ADDRESS|local] [--engine NAME] [--batch-size N]
                  [--csv] [--plot] [--quiet]
    auv-etc sweep --study FILE --out DIR ...

Everything is checked before a run starts (exit 2 naming the key and value): the options,
the scenario, the first point's scenario (an unknown key in ``--grid`` fails here), and,
when ``DIR`` already holds a study, that it is the same study on the same resolved scenario.
Then the design point (``point = -1``) and every point not yet in ``DIR``'s table run, and
with ``--baseline periodic`` the periodic baseline of each (:mod:`auv_sim.study.baseline`).
Ctrl-C keeps every finished batch; the same command resumes. Exit codes: 0 done (failed runs
are rows, counted on stderr), 2 invalid input, 130 interrupted.
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures.process import BrokenProcessPool
import time
from collections import deque
from pathlib import Path

import yaml

from auv_sim.scenario import AuvEtcError, ScenarioError, scenario_to_dict
from auv_sim.study import baseline as bl
from auv_sim.study.runner import (POINT, EngineError, Task, batch_size_for, engine_batch_size,
                                  engine_ref, make_executor)
from auv_sim.study.spec import (BASELINES, BaseTree, Study, StudyError, design_point,
                                dump_study, generate_points, load_study, study_from_args)
from auv_sim.study.table import SCENARIO_FILE, STUDY_FILE, StudyTable

PROG = 'auv-etc sweep'
EXIT_OK, EXIT_USAGE, EXIT_INTERRUPTED = 0, 2, 130


class Prepared:
    """A checked study, ready to run into its directory."""

    def __init__(self, study: Study, out, *, base: BaseTree, tasks: list[Task],
                 scenario_yaml: str):
        self.study = study
        self.out = Path(out)
        self.base = base
        self.tasks = tasks
        self.scenario_yaml = scenario_yaml


def prepare(study: Study, out) -> Prepared:
    """Check a study against its scenario and its directory before anything runs.

    Raises
    ------
    StudyError, ScenarioError
        Invalid scenario or first point; ``out`` holds a different study or was made from a
        scenario that resolves differently now.
    """
    out = Path(out)
    base = BaseTree.of(study)
    points = [design_point()] + generate_points(study)
    design = base.scenario([], label='design point')
    if len(points) > 1:
        first = points[1]
        try:
            base.scenario(first.overrides(), label='sweep point 0')
        except ScenarioError as err:
            raise StudyError(f'the first point ({", ".join(first.overrides())}) is invalid: '
                             f'{err}') from err
    scenario_yaml = yaml.safe_dump(scenario_to_dict(design), sort_keys=False,
                                   default_flow_style=None)
    if out.exists() and not out.is_dir():
        raise StudyError(f'--out {out}: exists and is not a directory')
    saved = out / STUDY_FILE
    if saved.is_file():
        old = load_study(saved)
        if old.to_dict() != _saved_form(study):
            raise StudyError(f'--out {out}: holds a different study ({saved}); use another '
                             'directory, or rerun that study with --study ' + str(saved))
        old_scenario = (out / SCENARIO_FILE).read_text(encoding='utf-8') if (
            out / SCENARIO_FILE).is_file() else None
        if old_scenario is not None and old_scenario != scenario_yaml:
            raise StudyError(f'--out {out}: its scenario ({out / SCENARIO_FILE}) differs from '
                             f'what {study.scenario} resolves to now; use another directory')
    tasks = [Task(point=p.index, variant=POINT, sample=p.sample, values=p.values,
                  overrides=tuple(p.overrides())) for p in points]
    return Prepared(study, out, base=base, tasks=tasks, scenario_yaml=scenario_yaml)


def _saved_form(study: Study) -> dict:
    # what study.yaml holds once written and read back (the scenario path made absolute)
    return yaml.safe_load(dump_study(study))


class _Bar:
    """Runs done, rate and time left on stderr (tqdm), or nothing with ``quiet``."""

    def __init__(self, *, total: int, done: int, quiet: bool):
        self.bar = None
        if not quiet:
            from tqdm import tqdm

            tty = sys.stderr.isatty()
            self.bar = tqdm(total=total, initial=done, unit='run', file=sys.stderr,
                            dynamic_ncols=True, mininterval=0.5 if tty else 5.0,
                            smoothing=0.1, desc='sweep')

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def shrink(self, n: int) -> None:
        if self.bar is not None and n:
            self.bar.total -= n
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_study(prepared: Prepared, *, workers: int | None = None, dask: str | None = None,
              engine: str = 'auto', batch_size: int | None = None, csv: bool = False,
              quiet: bool = False) -> dict:
    """Run what is missing of a prepared study into its directory.

    Parameters
    ----------
    workers : int, optional
        Local processes (default all cores; 1 runs in this process) or, with ``dask``,
        the workers of a local cluster.
    dask : str, optional
        Scheduler address, or ``'local'``.
    engine : str
        :data:`auv_sim.study.runner.ENGINES` name, ``'auto'`` or ``'module:function'``.
    batch_size : int, optional
        Runs per batch (default: the engine's, fewer when the study is small).

    Returns
    -------
    dict
        ``runs`` (this call), ``total`` (rows in the table), ``failed`` (rows with an error,
        by type), ``seconds``.

    Raises
    ------
    KeyboardInterrupt
        After terminating the workers; every finished batch is on disk.
    """
    study, out = prepared.study, prepared.out
    ref = engine_ref(engine)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / STUDY_FILE).is_file():
        (out / SCENARIO_FILE).write_text(prepared.scenario_yaml, encoding='utf-8')
        (out / STUDY_FILE).write_text(dump_study(study), encoding='utf-8')
    table = StudyTable(out)
    done = table.done()
    by_key = {t.key: t for t in prepared.tasks}
    todo = deque(t for t in prepared.tasks if t.key not in done)
    baseline = study.baseline == 'periodic'
    if baseline:
        # points that ran before an interruption but whose baseline did not
        have_base = {p for p, v in done if v == bl.PERIODIC}
        stored = table.read(columns=bl.needed_columns)
        if stored is not None:
            for row in stored.to_pylist():
                key = (row['point'], row['variant'])
                if row['variant'] == POINT and row['point'] not in have_base and key in by_key:
                    task = bl.baseline_task(by_key[key], row)
                    if task is not None:
                        todo.append(task)
    already = len(done)
    # baselines still to come when every missing point gets one
    total = already + len(todo) + (sum(1 for t in todo if t.variant == POINT) if baseline
                                   else 0)
    start = time.monotonic()
    runs = 0
    if not todo:
        table.compact(csv=csv)
        return _result(table, runs, start)
    executor = make_executor(workers=workers, dask=dask)
    size = batch_size or batch_size_for(max(len(todo), 1), executor.workers,
                                        engine_batch_size(ref))
    in_flight = 0
    max_in_flight = 2 * executor.workers
    bar = _Bar(total=total, done=already, quiet=quiet)
    aborted = True
    try:
        while todo or in_flight:
            while todo and in_flight < max_in_flight:
                batch = [todo.popleft() for _ in range(min(size, len(todo)))]
                executor.submit(None, prepared.base, batch, ref)
                in_flight += 1
            _key, rows = executor.next_done()
            in_flight -= 1
            table.write_part(rows)
            runs += len(rows)
            bar.update(len(rows))
            if baseline:
                new = []
                for row in rows:
                    if row['variant'] != POINT:
                        continue
                    task = bl.baseline_task(by_key[(row['point'], POINT)], row)
                    if task is None:
                        bar.shrink(1)
                    else:
                        new.append(task)
                # the baselines go first: they complete points (a resume has less to redo)
                todo.extendleft(reversed(new))
        aborted = False
    finally:
        bar.close()
        executor.close(abort=aborted)
    table.compact(csv=csv)
    return _result(table, runs, start)


def _result(table: StudyTable, runs: int, start: float) -> dict:
    t = table.read(columns=lambda names: [c for c in ('point', 'variant', 'error_type')
                                          if c in names])
    failed: dict = {}
    total = 0
    if t is not None:
        total = t.num_rows
        for e in t.column('error_type').to_pylist():
            if e is not None:
                failed[e] = failed.get(e, 0) + 1
    return {'runs': runs, 'total': total, 'failed': failed,
            'seconds': time.monotonic() - start}


# ----------------------------------------------------------------------------- CLI

def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f'{text!r}: must be an integer >= 1')
    return n


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f'{text!r}: must be an integer >= 0')
    return n


def parser() -> argparse.ArgumentParser:
    """The command line of ``auv-etc sweep``."""
    p = argparse.ArgumentParser(
        prog=PROG, description='Run a design study: a sweep over scenario keys into a tidy '
        'table (Parquet), resumable, on local processes or a Dask cluster.')
    p.add_argument('scenario', nargs='?', metavar='SCENARIO',
                   help='preset name or scenario YAML file (or give --study FILE)')
    p.add_argument('--study', metavar='FILE',
                   help='a YAML study file (the study.yaml a study directory holds)')
    p.add_argument('--set', dest='sets', action='append', default=[], metavar='KEY=VALUE',
                   help='fixed override for every run (repeatable; values are YAML)')
    p.add_argument('--grid', action='append', default=[], metavar='KEY=V1,V2,...',
                   help='grid axis; the values are read as the YAML list [V1,V2,...], '
                   'e.g. communication_trigger.A.0=0.005,0.01 or '
                   'communication_trigger.B=[0.005,0.005,0.005],[0.01,0.01,0.01]')
    p.add_argument('--random', action='append', default=[], metavar='KEY=LOW:HIGH[:SCALE]',
                   help='random axis, SCALE uniform (default), log or int; needs --samples')
    p.add_argument('--samples', type=_positive_int, metavar='S',
                   help='draws of the random axes (crossed with every grid combination)')
    p.add_argument('--seed', type=_seed, default=0, metavar='N',
                   help='seed of the random draws (default 0)')
    p.add_argument('--baseline', choices=BASELINES,
                   help='add the periodic run at the same message and actuator-update '
                   'budget for every event-triggered run')
    p.add_argument('--name', default='', help='name of the study (saved in study.yaml)')
    p.add_argument('--out', required=True, metavar='DIR',
                   help='study directory: table.parquet, study.yaml, parts while running; '
                   'an existing one of the same study is resumed')
    p.add_argument('--dask', metavar='ADDRESS',
                       help="Dask scheduler address, or 'local' for a LocalCluster of "
                       '--workers processes')
    p.add_argument('--workers', type=_positive_int, metavar='N',
                   help='local worker processes (default: all cores; 1: in this process)')
    p.add_argument('--engine', default='auto',
                   help="engine: scalar, batch, auto (batch when installed) or "
                   "'module:function' (default auto)")
    p.add_argument('--batch-size', type=_positive_int, metavar='N',
                   help="runs per batch (default: the engine's)")
    p.add_argument('--csv', action='store_true', help='also write table.csv')
    p.add_argument('--plot', action='store_true',
                   help='write the Pareto figures into DIR/plots when done')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def _study(args) -> Study:
    if args.study:
        mixed = [flag for flag, given in (
            ('SCENARIO', args.scenario), ('--set', args.sets), ('--grid', args.grid),
            ('--random', args.random), ('--samples', args.samples is not None),
            ('--seed', args.seed != 0), ('--baseline', args.baseline),
            ('--name', args.name)) if given]
        if mixed:
            raise StudyError(f'--study {args.study} defines the study: {mixed[0]} cannot be '
                             'given with it')
        return load_study(args.study)
    if not args.scenario:
        raise StudyError('give a SCENARIO (preset or file) or --study FILE')
    return study_from_args(scenario=args.scenario, sets=args.sets, grid=args.grid,
                           random=args.random, samples=args.samples, seed=args.seed,
                           baseline=args.baseline, name=args.name)


def main(argv: list[str] | None = None) -> int:
    """``auv-etc sweep`` (module docstring). Returns the exit code."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as err:
        return EXIT_USAGE if err.code not in (0, None) else EXIT_OK
    try:
        study = _study(args)
        prepared = prepare(study, args.out)
        engine_ref(args.engine)
    except (StudyError, EngineError) as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    except ScenarioError as err:
        print(f'{PROG}: invalid scenario: {err}', file=sys.stderr)
        return EXIT_USAGE
    n = len(prepared.tasks)
    print(f'{PROG}: {n - 1} points + the design point'
          + (', each with its periodic baseline' if study.baseline else '') + f' -> {args.out}',
          file=sys.stderr)
    try:
        result = run_study(prepared, workers=args.workers, dask=args.dask, engine=args.engine,
                           batch_size=args.batch_size, csv=args.csv, quiet=args.quiet)
    except KeyboardInterrupt:
        done = len(StudyTable(args.out).done())
        print(f'{PROG}: interrupted; {done} runs are saved in {args.out}: the same command '
              'resumes', file=sys.stderr)
        return EXIT_INTERRUPTED
    except (AuvEtcError, OSError, BrokenProcessPool) as err:
        # OSError covers a lost Dask scheduler; BrokenProcessPool a worker killed (memory)
        print(f'{PROG}: error: {err or type(err).__name__}; the finished runs are saved in '
              f'{args.out}: the same command resumes', file=sys.stderr)
        return 1
    failed = ', '.join(f'{n} {kind}' for kind, n in sorted(result['failed'].items()))
    print(f"{PROG}: {result['runs']} runs in {result['seconds']:.1f} s; "
          f"{result['total']} rows in {Path(args.out) / 'table.parquet'}"
          + (f'; failed: {failed} (rows with error_type)' if failed else ''), file=sys.stderr)
    if args.plot:
        from auv_sim.study.plots import plot_study

        for path in plot_study(args.out):
            print(f'plot: {path}')
    return EXIT_OK
