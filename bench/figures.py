"""Regenerate every figure of the documentation (doc/figures/), each from the code.

Usage: ``python bench/figures.py [--only NAME ...] [--list] [--rerun-scale]`` (``make
figures``). Each figure comes from one producer: a run of ``auv-etc sim`` whose plot is
kept, or one of the bench/ scripts that computes a table and draws its figure. The large-
formation figure is redrawn from ``bench/scale.json`` (its measurements take hours of
multi-process runs); ``--rerun-scale`` measures them anew first. Progress goes to stderr.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIGURES = REPO / 'doc' / 'figures'
BENCH = REPO / 'bench'


@dataclass(frozen=True)
class SimPlot:
    """A figure ``auv-etc sim SCENARIO --plots`` draws, kept as ``doc/figures/NAME``."""

    scenario: str
    plot: str

    def make(self, target: Path) -> None:
        # one run a scenario, however many of its plots are kept
        if self.scenario not in _SIM_PLOTS:
            folder = Path(_TMP.name) / self.scenario
            _run([_exe('auv-etc'), 'sim', self.scenario, '--plots', str(folder)])
            _SIM_PLOTS[self.scenario] = folder
        shutil.copyfile(_SIM_PLOTS[self.scenario] / self.plot, target)


_TMP = tempfile.TemporaryDirectory()
_SIM_PLOTS: dict[str, Path] = {}


@dataclass(frozen=True)
class Script:
    """A bench/ script that writes the figure, given its arguments (``{target}`` is the
    figure's path)."""

    argv: tuple[str, ...]

    def make(self, target: Path) -> None:
        _run([sys.executable, str(BENCH / self.argv[0]),
              *(a.format(target=target) for a in self.argv[1:])])


#: doc/figures/ file -> its producer. Every PNG of doc/figures/ is here (test_figures).
PRODUCERS = {
    'quickstart_trajectory.png': SimPlot('formation_etc', 'trajectory.png'),
    'formation_etc_communication.png': SimPlot('formation_etc', 'communication.png'),
    'stabilize_etc_inputs.png': SimPlot('stabilize_etc', 'inputs_auv.png'),
    'beyond_formation_stop.png': Script(('beyond_thesis.py', '--figure', '{target}')),
    'fig19_pareto.png': Script(('study_fig19.py', '--figure', '{target}')),
    'dynamic_pareto.png': Script(('study_dynamic.py', '--figure', '{target}')),
    'combinations.png': Script(('combinations.py', '--figure', '{target}')),
    'scale.png': Script(('bench_scale.py', '--from-json', str(BENCH / 'scale.json'),
                         '--figure', '{target}')),
}


def _exe(name: str) -> str:
    return str(Path(sys.executable).parent / name)


def _run(argv: list[str]) -> None:
    subprocess.run(argv, check=True, cwd=REPO, stdout=subprocess.DEVNULL)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--only', nargs='+', metavar='NAME', choices=sorted(PRODUCERS),
                    help='regenerate these figures only')
    ap.add_argument('--list', action='store_true', help='list the figures and their producers')
    ap.add_argument('--rerun-scale', action='store_true',
                    help='measure bench/scale.json anew before drawing scale.png (hours)')
    ap.add_argument('--out', type=Path, default=FIGURES, help='folder (default doc/figures)')
    args = ap.parse_args(argv)
    if args.list:
        for name, producer in PRODUCERS.items():
            print(f'{name:32s} {producer}')
        return 0
    names = args.only or list(PRODUCERS)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.rerun_scale and 'scale.png' in names:
        print('bench_scale.py: measuring (hours)', file=sys.stderr, flush=True)
        _run([sys.executable, str(BENCH / 'bench_scale.py'), '--json',
              str(BENCH / 'scale.json')])
    for i, name in enumerate(names, start=1):
        t0 = time.perf_counter()
        print(f'figures: [{i}/{len(names)}] {name}', file=sys.stderr, flush=True)
        PRODUCERS[name].make(args.out / name)
        print(f'figures: [{i}/{len(names)}] {name} done in {time.perf_counter() - t0:.1f} s',
              file=sys.stderr, flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
