"""The worked design study of the how-to guide on studies: the communication thresholds of
Fig. 19.

Usage: ``python bench/study_fig19.py [--out DIR] [--samples N] [--write-doc] [--figure PNG]``.

Runs ``auv-etc sweep`` on formation_etc with the six thresholds A, B of the joint trigger
(124)-(126) drawn log-uniform over a tenth to ten times the thesis's values, each run with
its periodic baseline at equal cost, then reads the table with pandas and prints the
paragraph with its figures; ``--write-doc`` replaces the block between the ``study``
markers of doc/howto/studies.md and copies the Pareto figure to
doc/figures/fig19_pareto.png, ``--figure PNG`` copies it to PNG instead. Every number is
computed here, never typed. The block shows the sweep as a console command, with the
``% test:`` line that lets the documentation's command test run it small.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from doc_block import DOC, FIGURES, write_block  # bench/, beside this script

#: The page that shows the study, and its figure.
PAGE = DOC / 'howto' / 'studies.md'
FIGURE = FIGURES / 'fig19_pareto.png'
#: What the documentation's command test appends to the sweep: 22 runs of 20 s.
TEST_ARGS = '--set duration=20 --samples 10'

#: The thesis's thresholds (config/thesis.yaml): A = (0.01, 0.005, 0.005),
#: B = (0.005, 0.005, 0.005).
THESIS = {'A.0': 0.01, 'A.1': 0.005, 'A.2': 0.005, 'B.0': 0.005, 'B.1': 0.005, 'B.2': 0.005}
ERR = ['formation.follower_1.mean_error_m_after_150s',
       'formation.follower_2.mean_error_m_after_150s']
MSGS = 'communication.leader_velocity.messages'


def command(out: Path, samples: int) -> list[str]:
    argv = ['auv-etc', 'sweep', 'formation_etc']
    for key, value in THESIS.items():
        argv += ['--random', f'communication_trigger.{key}={value / 10:g}:{value * 10:g}:log']
    return argv + ['--samples', str(samples), '--seed', '1', '--baseline', 'periodic',
                   '--out', str(out), '--plot']


def figures(table: pd.DataFrame) -> dict:
    t = table.assign(err=table[ERR].mean(axis=1), msgs=table[MSGS])
    et = t[t.variant == 'point'].set_index('point')
    pe = t[t.variant == 'periodic'].set_index('point')
    both = et[['msgs', 'err']].join(pe[['msgs', 'err']].add_suffix('_periodic'))
    front, best = [], float('inf')
    for msgs, err in sorted(zip(et.msgs, et.err)):
        if err < best:
            best = err
            front.append((int(msgs), err))
    last = 'communication.leader_velocity.last_time'
    best = et.nsmallest(30, 'err')
    params = [c for c in et.columns if c.startswith('param.')]
    swept = et[et.index >= 0]            # point -1: the design point, nothing swept
    corr = max(abs(float(np.corrcoef(np.log(swept[c]), swept.err)[0, 1])) for c in params)
    return {
        'runs': len(t), 'failed': int(t.error_type.notna().sum()),
        'best_last': (float(best[last].min()), float(best[last].max())),
        'corr': corr,
        'last_all': (float(et[last].min()), float(et[last].max())),
        'msgs_min': int(et.msgs.min()), 'msgs_max': int(et.msgs.max()),
        'design': (int(et.loc[-1, 'msgs']), float(et.loc[-1, 'err'])),
        'design_periodic': (int(pe.loc[-1, 'msgs']), float(pe.loc[-1, 'err'])),
        'periodic_err': (float(pe.err.min()), float(pe.err.max())),
        'et_err': (float(et.err.min()), float(et.err.max())),
        'better': float((both.err < both.err_periodic).mean()),
        'same_count': float((both.msgs == both.msgs_periodic).mean()),
        'front': front,
    }


def paragraph(f: dict, argv: list[str], seconds: float) -> str:
    randoms = [' '.join(argv[i:i + 2]) for i in range(3, len(argv), 2)
               if argv[i] == '--random']
    rest = ' '.join(argv[3 + 2 * len(randoms):])
    cmd = ' \\\n    '.join(['$ ' + ' '.join(argv[:3])] + randoms + [rest])
    dm, de = f['design']
    pm, pe = f['design_periodic']
    front = ', '.join(f'{m} ({e:.4f} m)' for m, e in f['front'])
    return f'''% test: {TEST_ARGS}
```console
{cmd}
```

{f['runs']} runs ({f['failed']} failed) in {seconds:.0f} s on this 2-core machine, progress bar
included; {100 * f['same_count']:.0f} % of the periodic baselines send exactly as many
messages as their event-triggered run.

![Pareto front of broadcasts vs formation error](../figures/{FIGURE.name})

- The event-triggered runs send {f['msgs_min']} to {f['msgs_max']} broadcasts in 400 s; their mean formation
  error after 150 s (both followers) spans {f['et_err'][0]:.4f} to {f['et_err'][1]:.4f} m. Pareto front
  (broadcasts, error): {front}.
- The periodic baselines give {f['periodic_err'][0]:.4f} to {f['periodic_err'][1]:.4f} m at every budget from
  {f['msgs_min']} to {f['msgs_max']} messages: after the transient the leader's velocity hardly changes, so
  once the followers have a fresh one the error no longer depends on how often it comes.
- The event-triggered runs stop broadcasting when the leader settles (last broadcast
  between {f['last_all'][0]:.0f} s and {f['last_all'][1]:.0f} s) and then hold that sample for the rest of the run.
  Their error after 150 s is set by *which* sample they hold, not by their budget: the 30
  best all sent their last broadcast between {f['best_last'][0]:.1f} s and {f['best_last'][1]:.1f} s, and no threshold
  predicts the error (|correlation| of its logarithm with the error at most {f['corr']:.2f}).
  {100 * f['better']:.0f} % of them beat their own periodic baseline, through the sample they happen to hold.
- The thesis's design point sends {dm} broadcasts for {de:.4f} m; the periodic trigger at its
  budget ({pm} messages) reaches {pe:.4f} m. On the steady formation error the joint trigger
  buys nothing over periodic sampling; what it saves is the messages themselves in steady
  state (none after the transient), and the same budget spent periodically does as well.'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=Path('studies/fig19'))
    ap.add_argument('--samples', type=int, default=1000)
    ap.add_argument('--write-doc', action='store_true',
                    help='replace the study block of doc/howto/studies.md and its figure')
    ap.add_argument('--figure', type=Path, metavar='PNG',
                    help=f'copy the Pareto figure here (default with --write-doc: {FIGURE})')
    args = ap.parse_args(argv)
    cmd = command(args.out, args.samples)
    exe = str(Path(sys.executable).parent / 'auv-etc')
    t0 = time.perf_counter()
    subprocess.run([exe, *cmd[1:]], check=True)
    seconds = time.perf_counter() - t0
    f = figures(pd.read_parquet(args.out / 'table.parquet'))
    text = paragraph(f, cmd, seconds)
    print(text)
    figure = args.figure or (FIGURE if args.write_doc else None)
    if figure:
        shutil.copyfile(args.out / 'plots' / 'pareto_communication.png', figure)
    if args.write_doc:
        write_block(text, 'study', PAGE)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
