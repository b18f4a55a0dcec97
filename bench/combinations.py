"""The combination matrix: every combination of the control options on three bases.

Usage: ``python bench/combinations.py [--out DIR] [--workers N] [--write-doc] [--figure PNG]``.

Runs the three grid studies ``bench/study_specs/combinations_<base>.yaml`` (formation_etc
in calm water, formation_etc_sea at sea, formation_stabilize with the leader stopping at a
goal) on the study runner's batched engine: the guidance (los, ilos, slot) x the current
compensation (none, the observer; at sea the observer on the leader or on every vehicle)
x the navigation filter (none, ekf) x the actuator trigger (relative, dynamic) x what the
link samples (measured, reference) x the link's trigger (joint, the thesis's static rule,
or dynamic); at sea the filter's followers take a broadcast from its arrival or from its
sample time (``navigation_filter.broadcast_age``). At sea the grid also sweeps
``current_compensation.vehicles`` without the observer and the broadcast's age without
the filter, where they change nothing: those points are other cells again, and are not
run (:func:`auv_sim.study.combinations.one_run_a_cell`; ``auv-etc sweep --study`` on the
file alone runs them, and :func:`~auv_sim.study.combinations.matrix` checks that they
agree).

Prints, per base, a table of the cells (the worst follower's mean distance to its slot
after 150 s, its final distance, the leader-velocity broadcasts, the class by the rule of
:mod:`auv_sim.study.combinations`, the run's warnings) and the wall time of the runs.
``--write-doc`` replaces the blocks ``combinations-summary`` and ``combinations-<base>``
of doc/reference/combinations.md and draws doc/figures/combinations.png; ``--figure PNG``
draws the heatmap into PNG instead. Every number is computed here, never typed. An
existing study directory is resumed (nothing reruns); the wall time reported is that of
the sessions that ran the runs (``DIR/timing.json``), the batched engine's compile (its
first use after an edit of a compiled source) done first and not counted.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from auv_sim.batch import compile_batch
from auv_sim.scenario import AuvEtcError
from auv_sim.study import combinations as cm
from auv_sim.study.spec import BaseTree, load_study
from auv_sim.study.sweep import prepare, run_study
from auv_sim.study.table import StudyTable, read_table

from doc_block import DOC, FIGURES, write_block  # bench/, beside this script

#: The page that shows the matrix, and its heatmap.
PAGE = DOC / 'reference' / 'combinations.md'
FIGURE = FIGURES / 'combinations.png'
SPECS = Path(__file__).resolve().parent / 'study_specs'
BASES = ('formation_etc', 'formation_etc_sea', 'formation_stabilize')
TIMING = 'timing.json'
FILTER = 'navigation_filter.kind'
#: Runs a batch.
BATCH = 4
#: The factors of a heatmap's rows and of its columns.
ROW_FACTORS = ('formation.guidance', 'current_compensation', 'navigation_filter')
COLUMN_FACTORS = ('actuator_trigger.kind', 'communication_trigger.signal',
                  'communication_trigger.kind')
#: Colour bins of the heatmap, m: the 0.35 and 0.5 m bounds are edges.
BINS = (0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.42, 0.5, 0.75, 1.0, 2.0, 5.0, 1e9)
#: The heatmap's column labels, shortened.
SHORT = {'relative': 'rel', 'dynamic': 'dyn', 'measured': 'meas', 'reference': 'ref'}


def spec_path(base: str) -> Path:
    return SPECS / f'combinations_{base}.yaml'


# ----------------------------------------------------------------------------- running

def run_studies(out: Path, *, workers: int | None = None) -> dict:
    """Run (or resume) the three studies into ``out/<base>``; returns base -> the runs made
    and their wall time (s) over every session (``out/timing.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / TIMING
    timing = json.loads(path.read_text()) if path.is_file() else {}
    for base in BASES:
        prepared = prepare(load_study(spec_path(base)), out / base)
        # the grid's points that repeat a cell (at sea: no observer, either vehicles; no
        # filter, either age) run once
        tasks = cm.one_run_a_cell(prepared.tasks, cm.setting_of(prepared.base.scenario([])))
        # the filter's runs first (each costs about four of the others), in small batches:
        # no worker is left with a long batch when the others are done
        prepared.tasks = sorted(tasks, key=lambda t: dict(t.values).get(FILTER) != 'ekf')
        fresh = not StudyTable(out / base).done()
        t0 = time.perf_counter()
        result = run_study(prepared, workers=workers, batch_size=BATCH, quiet=True)
        seconds = time.perf_counter() - t0
        if result['failed']:
            print(f'{base}: failed runs: {result["failed"]}')
        if result['runs']:
            old = {'runs': 0, 'seconds': 0.0} if fresh else timing.get(
                base, {'runs': 0, 'seconds': 0.0})
            timing[base] = {'runs': old['runs'] + result['runs'],
                            'seconds': old['seconds'] + seconds}
        print(f'{base}: {result["runs"]} runs in {seconds:.1f} s this session, '
              f'{result["total"]} rows')
    path.write_text(json.dumps(timing, indent=1))
    return timing


def matrices(out: Path) -> dict:
    """base -> :class:`auv_sim.study.combinations.Matrix` of its study's table."""
    res = {}
    for base in BASES:
        setting = cm.setting_of(BaseTree.of(load_study(spec_path(base))).scenario([]))
        rows = read_table(out / base).to_dict('records')
        res[base] = cm.matrix(rows, setting)
    return res


# ----------------------------------------------------------------------------- labels

def compensation(levels: dict) -> str:
    if levels['current_compensation.kind'] == 'none':
        return 'none'
    return f"observer: {levels.get(cm.VEHICLES, 'leader')}"


def filtering(levels: dict) -> str:
    if levels['navigation_filter.kind'] == 'none':
        return 'none'
    return 'ekf' if levels.get(cm.AGE, 'arrival') == 'arrival' else 'ekf: sample time'


def level(levels: dict, key: str) -> str:
    if key == 'current_compensation':
        return compensation(levels)
    return filtering(levels) if key == 'navigation_filter' else levels[key]


def _m(x) -> str:
    return '-' if x is None else f'{x:.3f}'


def _short_warning(text: str | None) -> str:
    """The warnings of a row, each cut at its first clause (the table's cell)."""
    if not text:
        return ''
    parts = [w.strip() for w in text.split(';') if w.strip()]
    seen = list(dict.fromkeys(p.split(':')[0].split(' (')[0] for p in parts))
    return ' / '.join(seen).replace('|', '/')


def base_table(base: str, m: cm.Matrix) -> str:
    """The Markdown table of one base's cells."""
    thesis = cm.thesis_cell(m.setting)
    lines = ['| guidance | compensation | filter | actuator trigger | link signal | '
             'link trigger | worst mean error after 150 s (m) | worst final error (m) | '
             'broadcasts | class | warnings |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in m.results:
        lv = r.levels
        status = r.status + ("; the thesis's law" if r.cell == thesis else '')
        lines.append(
            f"| {lv['formation.guidance']} | {compensation(lv)} | "
            f"{filtering(lv)} | {lv['actuator_trigger.kind']} | "
            f"{lv['communication_trigger.signal']} | {lv['communication_trigger.kind']} | "
            f"{_m(r.error)} | {_m(r.final_error)} | "
            f"{'-' if r.messages is None else r.messages} | {status} | "
            f"{_short_warning(r.warnings)} |")
    return '\n'.join(lines)


def bound_text(m: cm.Matrix) -> str:
    if m.setting == 'stop':
        return f'{m.bound:.3f} m (the absolute bound)'
    return (f'{m.bound:.3f} m = max({cm.ABSOLUTE_BOUNDS[m.setting]:g} m, '
            f'{1 + cm.RELATIVE_MARGIN:g} x {m.thesis_error:.3f} m)')


def summary_table(res: dict, timing: dict) -> str:
    lines = ['| base | setting | bound | cells | runs | holds | over the bound | failed | '
             'worst cell | its error (m) |', '|---|---|---|---|---|---|---|---|---|---|']
    for base, m in res.items():
        w = m.worst()
        worst = ', '.join(level(w.levels, k) for k in ROW_FACTORS + COLUMN_FACTORS) \
            if w else '-'
        lines.append(f"| {base} | {m.setting} | {bound_text(m)} | {len(m.results)} | "
                     f"{timing.get(base, {}).get('runs', '-')} | {m.count(cm.HOLDS)} | "
                     f"{m.count(cm.OVER)} | {m.count(cm.FAILED)} | {worst} | "
                     f"{_m(w.error if w else None)} |")
    return '\n'.join(lines)


def factor_table(res: dict) -> str:
    """Cells that hold of all cells, per level of each factor and base."""
    keys = ROW_FACTORS + COLUMN_FACTORS
    names = {'formation.guidance': 'guidance', 'current_compensation': 'compensation',
             'navigation_filter': 'filter', 'actuator_trigger.kind': 'actuator trigger',
             'communication_trigger.signal': 'link signal',
             'communication_trigger.kind': 'link trigger'}
    lines = ['| factor | level | ' + ' | '.join(res) + ' |',
             '|---|---|' + '---|' * len(res)]
    for key in keys:
        levels = list(dict.fromkeys(level(r.levels, key) for m in res.values()
                                    for r in m.results))
        for value in levels:
            counts = []
            for m in res.values():
                cells = [r for r in m.results if level(r.levels, key) == value]
                held = sum(1 for r in cells if r.status == cm.HOLDS)
                counts.append(f'{held} / {len(cells)}' if cells else '-')
            lines.append(f'| {names[key]} | {value} | ' + ' | '.join(counts) + ' |')
    return '\n'.join(lines)


def wall_time(timing: dict) -> tuple[int, float]:
    runs = sum(t['runs'] for t in timing.values())
    return runs, sum(t['seconds'] for t in timing.values())


def summary_text(res: dict, timing: dict) -> str:
    runs, seconds = wall_time(timing)
    cells = sum(len(m.results) for m in res.values())
    warned = {b: sum(1 for r in m.results if r.warnings) for b, m in res.items()}
    # over the bound and nothing says so: what auv_sim.results.option_warnings must cover
    silent = {b: sum(1 for r in m.results if r.status == cm.OVER and not r.warnings)
              for b, m in res.items()}
    return '\n'.join([
        f'{runs} runs ({cells} cells and {runs - cells} design points, the presets as '
        f'given) in {seconds:.1f} s of wall time on this 2-core machine, on the batched '
        'engine (`python bench/combinations.py --write-doc`).', '',
        summary_table(res, timing), '',
        'Cells with warnings: ' + ', '.join(f'{b} {n}' for b, n in warned.items()) + '.',
        'Cells over the bound without a warning: '
        + ', '.join(f'{b} {n}' for b, n in silent.items()) + '.', '',
        'Cells that hold, of the cells with each level of a factor:', '',
        factor_table(res), '',
        '![The combination matrix: the worst follower\'s mean error after 150 s of every '
        f'cell]({"../figures/" + FIGURE.name})'])


# ----------------------------------------------------------------------------- figure

def _axis_cells(setting: str, keys) -> list[tuple]:
    """The distinct level tuples of ``keys`` in grid order."""
    out: dict = {}
    for cell in cm.cells(setting):
        lv = dict(cell)
        out.setdefault(tuple(level(lv, k) for k in keys), None)
    return list(out)


def figure(res: dict, path: Path) -> None:
    """One heatmap panel per base: rows (guidance, compensation, filter), columns
    (actuator trigger, link signal, link trigger), colour and number the worst follower's
    mean error after 150 s; a black frame on a cell over its base's bound."""
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap

    n_bins = len(BINS) - 1
    ramp = plt.get_cmap('RdYlGn_r')
    colors = [ramp(0.04 + 0.92 * i / (n_bins - 1)) for i in range(n_bins)]
    cmap, norm = ListedColormap(colors), BoundaryNorm(BINS, n_bins)
    cmap.set_bad('0.6')
    heights = {b: len(_axis_cells(m.setting, ROW_FACTORS)) for b, m in res.items()}
    tallest = max(heights.values())
    fig = plt.figure(figsize=(18.0, 0.34 * tallest + 2.8))
    grid = fig.add_gridspec(tallest, len(res), left=0.105, right=0.935, top=0.83,
                            bottom=0.02, wspace=0.75)
    for i, (base, m) in enumerate(res.items()):
        rows = _axis_cells(m.setting, ROW_FACTORS)
        cols = _axis_cells(m.setting, COLUMN_FACTORS)
        ax = fig.add_subplot(grid[:len(rows), i])
        z = np.full((len(rows), len(cols)), np.nan)
        for r in m.results:
            lv = r.levels
            a = rows.index(tuple(level(lv, k) for k in ROW_FACTORS))
            b = cols.index(tuple(level(lv, k) for k in COLUMN_FACTORS))
            if r.error is not None:
                z[a, b] = r.error
            text = 'x' if r.error is None else (f'{r.error:.2f}' if r.error < 9.995
                                                else f'{r.error:.0f}')
            shade = 'white' if r.error is not None and (r.error < 0.1 or r.error > 2.0) \
                else 'black'
            ax.text(b, a, text, ha='center', va='center', fontsize=6.5, color=shade)
            if r.status == cm.OVER:
                ax.add_patch(plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, lw=1.4,
                                           ec='black'))
            if r.cell == cm.thesis_cell(m.setting):
                ax.add_patch(plt.Rectangle((b - 0.44, a - 0.44), 0.88, 0.88, fill=False,
                                           lw=1.0, ec='blue', ls='--'))
        image = ax.imshow(np.ma.masked_invalid(z), cmap=cmap, norm=norm, aspect='auto')
        ax.set_yticks(range(len(rows)), [' / '.join(r) for r in rows], fontsize=7)
        ax.set_xticks(range(len(cols)), ['\n'.join(SHORT.get(v, v) for v in c)
                                         for c in cols], fontsize=7)
        ax.xaxis.tick_top()
        ax.set_title(f'{base} ({m.setting}): bound {m.bound:.3f} m\n'
                     f'{m.count(cm.HOLDS)} of {len(m.results)} hold', fontsize=9, pad=44)
    cax = fig.add_axes([0.95, 0.2, 0.012, 0.6])
    bar = fig.colorbar(image, cax=cax, ticks=BINS[:-1] + (10.0,), extend='neither')
    bar.ax.set_yticklabels([f'{b:g}' for b in BINS[:-1]] + [''], fontsize=7)
    for edge in (0.35, 0.5):
        bar.ax.axhline(edge, color='black', lw=1.6)
    bar.set_label('worst follower\'s mean error after 150 s, m', fontsize=8)
    fig.suptitle('The combination matrix. Rows: guidance / compensation / filter; columns: '
                 'actuator trigger (rel, dyn) / link signal (meas, ref) / link trigger '
                 '(joint, dyn).\nBlack frame: over the bound; dashed blue: the thesis\'s '
                 'law; x: no figure.', fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=Path('studies/combinations'))
    ap.add_argument('--workers', type=int, default=None,
                    help='local worker processes (default: all cores)')
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the blocks of doc/reference/combinations.md and its figure')
    ap.add_argument('--figure', type=Path, metavar='PNG',
                    help=f'draw the heatmap here (default with --write-doc: {FIGURE})')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    compile_batch()          # once, here: the workers load it from the cache, untimed
    print(f'batched engine compiled or loaded in {time.perf_counter() - t0:.1f} s')
    t0 = time.perf_counter()
    try:
        timing = run_studies(args.out, workers=args.workers)
        session = time.perf_counter() - t0
        res = matrices(args.out)
    except AuvEtcError as err:
        print(f'combinations: error: {err}', file=sys.stderr)
        return 2
    for base, m in res.items():
        print(f'\n## {base} ({m.setting}): bound {bound_text(m)}\n')
        print(base_table(base, m))
    text = summary_text(res, timing)
    print('\n' + text)
    runs, seconds = wall_time(timing)
    print(f'\nwall time: {seconds:.1f} s for {runs} runs (this session: {session:.1f} s)')
    path = args.figure or (FIGURE if args.write_doc else None)
    if path:
        figure(res, path)
    if args.write_doc:
        write_block(text, 'combinations-summary', PAGE)
        for base, m in res.items():
            write_block(f'Bound: {bound_text(m)}.\n\n' + base_table(base, m),
                        f'combinations-{base}', PAGE)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
