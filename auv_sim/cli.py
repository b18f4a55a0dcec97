"""``auv-etc``: the command-line front end.

Subcommands
-----------
``sim SCENARIO [--set k=v ...] [--json] [--plots DIR] [--out FILE] [--record-every N]``
    Run a scenario in-process (:func:`auv_sim.engine.run.run_scenario`), print the summary table
    (or exactly one JSON object with ``--json``), optionally write PNG figures and the full
    time series (``.npz`` or ``.csv``). A run too large for the memory is refused (exit 2);
    a diverged run (non-finite state) is summarized and written up to that step, exit 1.
``list``
    The scenario presets.
``show SCENARIO [--set k=v ...]``
    The validated, complete scenario as YAML (what a run would use).
``run``, ``replay``, ``report``
    The ROS 2 graph, bag replay and bag report: dispatched to ``auv_sim.graph.launcher``,
    ``auv_sim.graph.replay_node`` and ``auv_sim.bags.report`` (``main(argv) -> int``).
``sweep``, ``study plot``
    Design studies and their figures: ``auv_sim.study.sweep`` and ``auv_sim.study.plots``.

Exit codes: 0 success, 1 runtime failure, 2 invalid input (scenario, override, option).
Progress and warnings go to stderr; with ``--json`` stdout carries the JSON object only.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import sys
import warnings

from auv_sim.validation import AuvEtcError, ScenarioError

PROG = 'auv-etc'
#: Subcommands implemented elsewhere: name -> module with ``main(argv) -> int``.
DELEGATED = {
    'run': ('auv_sim.graph.launcher', 'run a scenario as a ROS 2 graph and record a bag'),
    'replay': ('auv_sim.graph.replay_node', 'replay a recorded bag'),
    'report': ('auv_sim.bags.report', 'summarize (and plot) a recorded bag'),
    'sweep': ('auv_sim.study.sweep', 'run a design study (sweep) into a table'),
    'study': ('auv_sim.study.plots', 'work with a study directory (study plot DIR)'),
}
EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2

from auv_sim.results.progress import Progress  # noqa: E402  (part of this module's API)


def _warning_to_stderr(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(f'{PROG}: warning: {message}\n')


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f'{text!r}: must be an integer >= 1')
    return n


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description='Event-triggered control of underactuated AUVs and AUV '
        'formations (thesis reproduction, ROS 2 Jazzy).')
    sub = p.add_subparsers(dest='command', metavar='COMMAND', required=True)
    sim = sub.add_parser('sim', help='run a scenario in-process and summarize it',
                         description='Run a scenario in-process (deterministic engine).')
    sim.add_argument('scenario', metavar='SCENARIO',
                     help='preset name (see "auv-etc list") or path to a scenario YAML file')
    sim.add_argument('--set', dest='overrides', action='append', default=[],
                     metavar='KEY=VALUE',
                     help='override a field, e.g. dt=0.005, actuator_trigger.C=[0.2,0.2], '
                     'vehicles.follower_1.offset=[-4,-4] (repeatable; values are YAML)')
    sim.add_argument('--json', action='store_true',
                     help='print exactly one JSON object on stdout instead of the table')
    sim.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    sim.add_argument('--animate', metavar='FILE',
                     help='write an animation of the run (.gif, or .mp4 with ffmpeg)')
    sim.add_argument('--out', metavar='FILE',
                     help='save the full time series (.npz, or .csv)')
    sim.add_argument('--record-every', type=_positive_int, metavar='N',
                     help='keep the time series of every N-th step and of the last one '
                     '(overrides the scenario key record_every); the summary still covers '
                     'every step. A run whose record would not fit in half of the available '
                     'memory is refused (exit 2) with the N that would fit')
    show = sub.add_parser('show', help='print the validated scenario as YAML')
    show.add_argument('scenario', metavar='SCENARIO')
    show.add_argument('--set', dest='overrides', action='append', default=[],
                      metavar='KEY=VALUE')
    sub.add_parser('list', help='list the scenario presets')
    for name, (_module, text) in DELEGATED.items():
        sub.add_parser(name, help=text, add_help=False)
    return p


def _delegate(name: str, argv: list[str]) -> int:
    module_name = DELEGATED[name][0]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:
            print(f'{PROG} {name}: not available in this installation ({module_name} is '
                  'missing)', file=sys.stderr)
            return EXIT_FAIL
        print(f'{PROG} {name}: cannot import {module_name}: {err}', file=sys.stderr)
        return EXIT_FAIL
    code = module.main(argv)
    return EXIT_OK if code is None else int(code)


def _sim(args) -> int:
    from auv_sim.results.export import SUFFIXES
    from auv_sim.scenario import load_scenario

    if args.animate is not None and not args.animate.lower().endswith(('.gif', '.mp4')):
        print(f'{PROG} sim: --animate {args.animate}: an animation is a .gif or an .mp4 '
              'file', file=sys.stderr)
        return EXIT_USAGE
    if args.out is not None and not args.out.lower().endswith(SUFFIXES):
        print(f'{PROG} sim: --out {args.out}: unsupported suffix (use .npz or .csv)',
              file=sys.stderr)
        return EXIT_USAGE
    overrides = list(args.overrides)
    if args.record_every is not None:
        overrides.append(f'record_every={args.record_every}')
    scenario = load_scenario(args.scenario, overrides)
    from auv_sim.engine import Diverged, RecordTooLarge, run_scenario

    progress = Progress(f'{scenario.name} ({scenario.duration:g} s, dt = {scenario.dt:g} s)')
    failure = None
    try:
        # Keep stdout for the result: anything the engine prints goes to stderr.
        with contextlib.redirect_stdout(sys.stderr):
            record = run_scenario(scenario, progress=progress)
    except RecordTooLarge as err:
        print(f'{PROG} sim: {err}', file=sys.stderr)
        return EXIT_USAGE
    except Diverged as err:
        # what was computed so far is still summarized and written
        if err.record is None:
            raise
        failure, record = err, err.record
    progress.finish()
    from auv_sim.results.summary import format_table, summarize

    summary = summarize(record)
    files: dict = {}
    if args.plots:
        from auv_sim.results.plots import plot_all

        with contextlib.redirect_stdout(sys.stderr):
            files['plots'] = [str(p) for p in plot_all(record, args.plots)]
    if args.animate:
        from auv_sim.results.animate import AnimationError, animate

        try:
            files['animation'] = str(animate(record, args.animate,
                                             progress=Progress(f'animation {args.animate}')))
        except AnimationError as err:
            print(f'{PROG} sim: {err}', file=sys.stderr)
            return EXIT_USAGE
    if args.out:
        from auv_sim.results.export import save_timeseries

        files['out'] = str(save_timeseries(record, args.out, summary))
    if args.json:
        payload = dict(summary)
        if files:
            payload['files'] = files
        if failure is not None:
            payload['error'] = {'diverged': str(failure), 'vehicle': failure.vehicle,
                                'step': failure.step, 'time': failure.time}
        sys.stdout.write(json.dumps(payload, allow_nan=False) + '\n')
    else:
        if failure is not None:
            print(f'(steps 0..{record.steps} of the run, up to where it diverged)')
        print(format_table(summary))
        for path in files.get('plots', []):
            print(f'plot: {path}')
        if 'animation' in files:
            print(f'animation: {files["animation"]}')
        if 'out' in files:
            print(f'time series: {files["out"]}')
    if failure is not None:
        print(f'{PROG} sim: error: {failure}', file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK


def _show(args) -> int:
    import yaml

    from auv_sim.scenario import load_scenario, scenario_to_dict

    scenario = load_scenario(args.scenario, args.overrides)
    sys.stdout.write(f'# {scenario.source}\n')
    sys.stdout.write(yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False,
                                    default_flow_style=None))
    return EXIT_OK


def _list() -> int:
    from auv_sim.scenario import load_scenario, preset_names

    for name in preset_names():
        try:
            description = load_scenario(name).description
        except ScenarioError as err:
            description = f'(invalid: {err})'
        print(f'{name:16s} {description}')
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``auv-etc`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 1 runtime failure, 2 invalid input.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DELEGATED:
        return _delegate(argv[0], argv[1:])
    try:
        args = _parser().parse_args(argv)
    except SystemExit as err:  # argparse: --help (0) or a usage error (2)
        return EXIT_USAGE if err.code is None else int(err.code) if isinstance(
            err.code, int) else EXIT_USAGE
    with warnings.catch_warnings():
        warnings.showwarning = _warning_to_stderr
        warnings.simplefilter('default')
        try:
            if args.command == 'sim':
                return _sim(args)
            if args.command == 'show':
                return _show(args)
            if args.command == 'list':
                return _list()
        except ScenarioError as err:
            print(f'{PROG}: invalid scenario: {err}', file=sys.stderr)
            return EXIT_USAGE
        except AuvEtcError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_FAIL
        except OSError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_FAIL
        except KeyboardInterrupt:
            print(f'{PROG}: interrupted', file=sys.stderr)
            return 130
    return EXIT_USAGE  # pragma: no cover - argparse requires a command


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
