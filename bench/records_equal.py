"""Are the scalar engine's records of two commits identical to the last bit?

Usage: ``python bench/records_equal.py REV_A [REV_B] [--duration S]`` (REV_B: the work
tree's HEAD). Each revision is cloned into a temporary directory and runs every preset
(the sea's included), plus trigger variants (relative actuator trigger in a formation,
min intervals, periodic triggers, other thresholds), for S seconds (default 20; 400 for
the presets' full length) with ``auv_sim.engine.run_scenario``; then every array of the
records (states, references, errors, commands, event steps, broadcasts, slots, leader
velocity used, deliveries, current) and the summary JSON are compared byte for byte.
Exit 0 when all are equal, 1 otherwise (the differing arrays are listed).

``--new-keys-ok``: REV_B's summaries may have keys REV_A's have not (new figures); every
field REV_A has must still be byte-identical in REV_B (its JSON, with B's extra keys taken
out, equal to A's byte for byte), and the extra keys are listed.

This is how a refactoring of the equations (such as keeping one copy of them, in
auv_control.kernels and auv_formation.kernels) is shown not to change a single output.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SNAPSHOT = r'''
import json, sys, numpy as np
from auv_sim.engine import run_scenario
try:                        # auv_sim laid out by concern, and older revisions
    from auv_sim.results.summary import summarize
except ImportError:
    from auv_sim.summary import summarize
from auv_sim.scenario import load_scenario, preset_names
duration = sys.argv[2]
cases = [(p, []) for p in preset_names()] + [
    ('formation_etc', ['actuator_trigger.kind=relative']),
    ('formation_etc', ['actuator_trigger.kind=relative', 'actuator_trigger.min_interval=0.05',
                       'communication_trigger.min_interval=0.1']),
    ('formation', ['actuator_trigger.kind=periodic', 'communication_trigger.kind=periodic',
                   'communication_trigger.period=0.5']),
    ('track_etc', ['actuator_trigger.C=[0.05,0.2]', 'actuator_trigger.D=[0.01,0.001]']),
]
out = {}
for p, ov in cases:
    tag = p + ' ' + ' '.join(ov)
    rec = run_scenario(load_scenario(p, ov + ['duration=' + duration]))
    for n, v in rec.vehicles.items():
        for f in ('state', 'reference', 'error', 'tau_continuous', 'tau_held'):
            out[f'{tag}/{n}/{f}'] = getattr(v, f)
        for ch, e in v.events.items():
            out[f'{tag}/{n}/events/{ch}'] = e
    if rec.formation is not None:
        out[f'{tag}/broadcast_steps'] = rec.formation.broadcast_steps
        out[f'{tag}/broadcast_values'] = rec.formation.broadcast_values
        for f, link in rec.formation.followers.items():
            out[f'{tag}/{f}/leader_velocity_used'] = link.leader_velocity_used
            out[f'{tag}/{f}/slot'] = link.slot
            out[f'{tag}/{f}/received_steps'] = np.asarray(link.received_steps)
            if link.delivery_steps is not None:
                out[f'{tag}/{f}/delivery_steps'] = np.asarray(link.delivery_steps)
    if rec.current is not None:
        out[f'{tag}/current'] = rec.current
    summary = json.dumps(summarize(rec), sort_keys=True, default=str)
    out[f'{tag}/summary'] = np.frombuffer(summary.encode(), dtype=np.uint8)
np.savez(sys.argv[1], **out)
'''


def snapshot(rev: str, tmp: Path, duration: str) -> Path:
    src = tmp / rev.replace('/', '_')
    subprocess.run(['git', 'clone', '--quiet', str(ROOT), str(src)], check=True)
    subprocess.run(['git', '-C', str(src), 'checkout', '--quiet', rev], check=True)
    out = tmp / f'{src.name}.npz'
    subprocess.run([sys.executable, '-c', SNAPSHOT, str(out), duration], cwd=src,
                   env={'PYTHONPATH': str(src), 'PATH': '/usr/bin:/bin'}, check=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('rev_a')
    ap.add_argument('rev_b', nargs='?', default='HEAD')
    ap.add_argument('--duration', default='20')
    ap.add_argument('--new-keys-ok', action='store_true',
                    help="REV_B's summaries may add keys; A's fields must be identical")
    args = ap.parse_args()
    import numpy as np

    added: set = set()
    with tempfile.TemporaryDirectory() as tmp:
        a = np.load(snapshot(args.rev_a, Path(tmp), args.duration))
        b = np.load(snapshot(args.rev_b, Path(tmp), args.duration))
        keys = sorted(set(a.files) | set(b.files))
        differ = []
        for k in keys:
            if k not in a.files or k not in b.files:
                differ.append(k)
            elif args.new_keys_ok and k.endswith('/summary'):
                if _without_new_keys(a[k], b[k], added) != a[k].tobytes():
                    differ.append(k)
            elif a[k].shape != b[k].shape or a[k].tobytes() != b[k].tobytes():
                differ.append(k)
        values = sum(a[k].size for k in a.files)
    print(f'{args.rev_a} vs {args.rev_b}: {len(keys)} arrays, {values} values, '
          f'{len(differ)} differ')
    for k in differ:
        print('  differs:', k)
    for k in sorted(added):
        print('  new summary key:', k)
    return 1 if differ else 0


def _without_new_keys(a, b, added: set) -> bytes:
    """B's summary JSON without the keys A's has not (recorded in ``added``), re-encoded
    as the snapshot encodes it."""
    import json

    ta, tb = json.loads(a.tobytes()), json.loads(b.tobytes())

    def prune(x, y, path):
        if not (isinstance(x, dict) and isinstance(y, dict)):
            return y
        out = {}
        for key, value in y.items():
            if key in x:
                out[key] = prune(x[key], value, f'{path}.{key}')
            else:
                added.add(f'{path}.{key}'.lstrip('.'))
        return out

    return json.dumps(prune(ta, tb, ''), sort_keys=True, default=str).encode()


if __name__ == '__main__':
    sys.exit(main())
