"""What ``auv-etc run`` prints at the end of a run (:mod:`auv_sim.graph.launcher`): the
summary of the record read back from the bag, with the graph's own figures (bag, timing,
CPU per step, free mode's rate, latency and cores, the leader velocity's counts), as a
table or one JSON object (``--json``), and the figures (``--plots``)."""
from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

from auv_sim.graph.launch_plan import free_figures
from auv_sim.graph.processes import cpu_per_step

#: The exit code of a run that ended well (``auv_sim.graph.launcher.EXIT_OK``).
EXIT_OK = 0


def _bag_size(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).rglob('*') if p.is_file())


def report(args, scenario, run, wall: float) -> int:
    """Print what a finished run holds (``--json``: one object) and return exit 0."""
    from auv_sim.bags.bag_record import record_from_bag
    from auv_sim.results.summary import format_table, summarize

    record = record_from_bag(run.bag_dir, scenario=scenario)
    summary = summarize(record)
    steps_wall = run.timing.get('wall_step0_to_end_s') or None
    graph = {
        'bag': str(run.bag_dir),
        'bag_bytes': _bag_size(run.bag_dir),
        'domain_id': run.domain_id,
        'composed': run.composed,
        'discovery': run.discovery,
        'cpu_placement': {c.name: list(c.cpus) for c in run.children if c.cpus},
        'wall_s': wall,
        'startup_s': run.timing.get('startup_s'),
        'steps_wall_s': steps_wall,
        'real_time_factor': scenario.duration / steps_wall if steps_wall else None,
        'cpu_per_step_us': cpu_per_step(run.timing.get('cpu_s'),
                                         run.timing.get('cpu_at_start'),
                                         scenario.steps - run.timing.get('step_at_start', 0)),
        'mode': 'free' if run.free else 'lockstep',
        'leader_velocity_counts': record.meta.get('leader_velocity_counts'),
        'topic_counts': record.meta.get('topic_counts'),
        'logs': str(run.log_dir),
    }
    if run.free:
        # rate achieved: the run's real-time factor, simulated over the steps' wall time
        graph.update(free_figures(run.timing, steps_wall, rate=run.rate),
                     rate_achieved=graph['real_time_factor'])
    files = {}
    if args.plots:
        from auv_sim.results.plots import plot_all

        with contextlib.redirect_stdout(sys.stderr):
            files['plots'] = [str(p) for p in plot_all(record, args.plots)]
    if args.json:
        payload = dict(summary)
        payload['graph'] = graph
        if files:
            payload['files'] = files
        sys.stdout.write(json.dumps(payload, allow_nan=False, default=_jsonable) + '\n')
    else:
        print(format_table(summary))
        print(f'bag: {graph["bag"]} ({graph["bag_bytes"] / 2**20:.2f} MiB)')
        lv = graph['leader_velocity_counts']
        if lv:
            print('leader velocity messages: published {published}, in bag {in_bag}, '
                  'received {received}'.format(**lv))
        cpu = graph['cpu_per_step_us']
        if cpu:
            print('CPU per step: ' + ', '.join(
                f'{kind} {c["mean"]:.0f} us' + (f' (x{c["nodes"]})' if c['nodes'] > 1 else '')
                for kind, c in cpu.items()))
        lat = graph.get('latency_s')
        if lat and lat.get('p50') is not None:
            print(f'free-running at {run.rate:g}x asked, {graph["rate_achieved"]:.2f}x '
                  f'achieved; command latency p50 {1e3 * lat["p50"]:.1f} ms, p99 '
                  f'{1e3 * lat["p99"]:.1f} ms, max {1e3 * lat["max"]:.1f} ms; '
                  f'{lat["late"]} of {lat["count"]} later than dt ({lat["late_samples"]} '
                  f'of {scenario.steps + 1} steps); '
                  f'{graph["cpu_cores"]:.2f} cores')
        rtf = graph['real_time_factor']
        if rtf:
            print(f'graph: {scenario.steps + 1} steps in {steps_wall:.1f} s '
                  f'({rtf:.1f}x real time), {wall:.1f} s in all')
        for path in files.get('plots', []):
            print(f'plot: {path}')
    return EXIT_OK


def _jsonable(value):
    if isinstance(value, float) and value != value:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)
