"""``auv-etc report BAG [--json] [--plots DIR] [--compare OTHER_BAG]``: a run from its bag.

No ROS is started (no rclpy import). What is reported:

- the bag: complete or not (a killed recorder leaves no summary, footer or metadata.yaml:
  every message up to the damage is recovered and counted), per-topic message counts and
  payload bytes (from the MCAP summary and the project's metadata record when present);
- communication cost: messages and bytes on ``/formation/leader_velocity``, against the
  every-step baseline, with the count the broadcaster says it published and what each
  follower says it received (last status of ``/sim/<f>_guidance/status``);
- actuator updates per vehicle and channel (``/<v>/thruster/surge_force`` = tau_u,
  ``/<v>/thruster/yaw_moment`` = tau_r) with inter-event statistics from the log times
  (simulated stamps);
- acoustic deliveries (``/<f>/acoustic/leader_velocity``): per follower the latency of
  each delivery, log time (the step it reached the follower) minus header stamp (its
  sample time), from the bag alone. A bag recorded before log time meant publication
  (its ``auv_etc`` metadata has no ``log_time``) logged each delivery at its sample time;
  the report says so and takes the arrival steps from the acoustic channel's status
  counts instead;
- the summary ``auv-etc sim`` prints (same JSON keys: tracking and formation errors, ...),
  from :func:`auv_sim.bags.bag_record.record_from_bag` + :func:`auv_sim.results.summary.summarize`,
  when the bag holds the topics a run record needs.

``--plots DIR`` draws the figures of :func:`auv_sim.results.plots.plot_all` from the bag alone;
``--animate FILE`` writes the film of the formation (:func:`auv_sim.results.animate.animate`,
``.gif`` or ``.mp4``), with progress on stderr;
``--compare OTHER`` puts two runs side by side (cost saved, error paid), as a table and,
with ``--plots DIR``, the figure ``DIR/compare.png``.

JSON (``--json``): the ``auv-etc sim`` keys plus ``bag``, ``communication_cost``,
``actuator_events``, ``acoustic_deliveries`` (acoustic link only) and ``notes``; with
``--compare``: ``{"a": ..., "b": ..., "comparison": ...}``.

Where it is: the numbers and the run record of one bag in :mod:`auv_sim.bags.bag_report`
(:func:`.build_report`), the comparison of two in :mod:`auv_sim.bags.compare`; here the
text of one report (:func:`format_report`) and the command (:func:`main`). The names of
both modules the command uses are importable from here too.

Exit codes: 0 done, 2 invalid input (not a bag, empty directory, no readable message,
unknown message type on a topic this project defines, a figure's topics missing).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# the report of one bag and the comparison of two: part of this module's API too
from auv_sim.bags.bag_report import (BROADCASTER_STATUS, KNOWN_TYPES, LEADER_VELOCITY,
                                     THRUSTERS, BagReport, ReportError, bag_numbers,
                                     build_report, delivery_latencies, interval_stats,
                                     log_time_is_publication)
from auv_sim.bags.compare import compare, format_compare, plot_compare
from auv_sim.validation import AuvEtcError
# one cell format and one grid for every table of ours (compact at any magnitude)
from auv_sim.results.summary import format_grid as _grid, format_number as _num

__all__ = ['BROADCASTER_STATUS', 'EXIT_FAIL', 'EXIT_OK', 'EXIT_USAGE', 'KNOWN_TYPES',
           'LEADER_VELOCITY', 'THRUSTERS', 'BagReport', 'ReportError', 'bag_numbers',
           'build_parser', 'build_report', 'compare', 'delivery_latencies', 'format_compare',
           'format_report', 'interval_stats', 'log_time_is_publication', 'main',
           'plot_compare']

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2


# --------------------------------------------------------------------------- text

def format_report(rep: BagReport) -> str:
    """The report ``rep`` as ``auv-etc report`` prints it: the bag, its topics, the
    communication cost and the run's summary table."""
    d = rep.data
    b = d['bag']
    state = 'complete' if b['complete'] else 'INCOMPLETE (recovered up to the damage)'
    lines = [f"bag {b['path']}: {state}, {b['messages']} messages, {b['bytes']} payload "
             f"bytes, {b['size_on_disk'] / 1e6:.2f} MB on disk, "
             f"{_num(b.get('duration'))} s"]
    if not b['complete']:
        lines.append(f"  damage: {b['damage']}")
    lines.append('')
    rows = [[name, t['type'], str(t['messages']), '-' if t['bytes'] is None else str(t['bytes'])]
            for name, t in b['topics'].items()]
    lines += _grid(['topic', 'type', 'messages', 'bytes'], rows)
    c = d.get('communication_cost')
    if c:
        lines += ['', f'communication cost: {LEADER_VELOCITY}']
        rows = [['recorded', _num(c['messages']), _num(c['bytes']),
                 _num(c.get('min_interval')), _num(c.get('mean_interval')),
                 _num(c.get('max_interval'))]]
        lines += _grid(['link', 'messages', 'bytes', 'min gap [s]', 'mean gap [s]',
                        'max gap [s]'], rows)
        extra = []
        if c.get('baseline_messages'):
            extra.append(f"every-step baseline {c['baseline_messages']} messages, saved "
                         f"{100 * (c['saved_fraction'] or 0):.1f} %")
        if c.get('published_by_broadcaster') is not None:
            extra.append(f"broadcaster published {c['published_by_broadcaster']}")
        for f, n in c.get('received_by_follower', {}).items():
            extra.append(f'{f} received {n}')
        if extra:
            lines.append('  ' + '; '.join(extra))
    a = d.get('actuator_events')
    if a:
        lines += ['', 'actuator updates (messages on /<vehicle>/thruster/*)']
        rows = []
        for v, chans in a.items():
            for ch, s in chans.items():
                rows.append([f'{v} {ch}', _num(s['count']), _num(s['min_interval']),
                             _num(s['mean_interval']), _num(s['median_interval']),
                             _num(s['max_interval'])])
        lines += _grid(['channel', 'updates', 'min gap [s]', 'mean gap [s]',
                        'median gap [s]', 'max gap [s]'], rows)
    ad = d.get('acoustic_deliveries')
    if ad:
        lines += ['', 'acoustic deliveries (/<follower>/acoustic/leader_velocity): latency = '
                  'arrival - sample time']
        rows = [[f, _num(e['deliveries']), _num(e['latency_s']['mean']),
                 _num(e['latency_s']['min']), _num(e['latency_s']['max']), e['source'] or '-']
                for f, e in ad.items()]
        lines += _grid(['follower', 'deliveries', 'mean [s]', 'min [s]', 'max [s]', 'from'],
                       rows)
    if 'vehicles' in d:
        from auv_sim.results.summary import format_table

        lines += ['', format_table(d)]
    for note in rep.notes:
        lines.append(f'note: {note}')
    return '\n'.join(lines)


# --------------------------------------------------------------------------- CLI

def build_parser() -> argparse.ArgumentParser:
    """The command line of ``auv-etc report``."""
    p = argparse.ArgumentParser(prog='auv-etc report',
                                description='Summarise a recorded bag without starting ROS.')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file, or the run '
                   'folder auv-etc run printed')
    p.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    p.add_argument('--plots', type=Path, metavar='DIR', help='write the figures into DIR')
    p.add_argument('--animate', type=Path, metavar='FILE',
                   help='write an animation of the formation (.gif, or .mp4 with ffmpeg)')
    p.add_argument('--compare', type=Path, metavar='OTHER_BAG',
                   help='second run (bag or run folder) to put side by side (B; the '
                   'first is A)')
    p.add_argument('--scenario', metavar='NAME|FILE',
                   help='scenario of the run(s), for bags that hold none')
    return p


def _plots(rep: BagReport, out_dir: Path) -> list[Path]:
    if rep.record is None:
        raise ReportError(f'{rep.path}: cannot draw the figures: {rep.record_error}')
    from auv_sim.results.plots import plot_all

    try:
        return plot_all(rep.record, out_dir)
    except OSError as err:
        raise ReportError(f'cannot write figures into {out_dir}: {err}') from err


def _animate(rep: BagReport, path: Path) -> Path:
    if rep.record is None:
        raise ReportError(f'{rep.path}: cannot animate: {rep.record_error}')
    from auv_sim.results.progress import Progress
    from auv_sim.results.animate import AnimationError, animate

    try:
        return animate(rep.record, path, progress=Progress(f'animation {path.name}'))
    except (AnimationError, OSError) as err:
        raise ReportError(str(err)) from err


def main(argv: list[str] | None = None) -> int:
    """``auv-etc report``: read the bag, print its report (or JSON), write the figures;
    returns the exit code (0; 2 for bad input or a file that is not a readable bag)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        ns = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        scenario = None
        if ns.scenario is not None:
            from auv_sim.scenario import load_scenario

            try:
                scenario = load_scenario(ns.scenario)
            except AuvEtcError as err:
                raise ReportError(str(err)) from err
        if ns.animate is not None and ns.animate.suffix.lower() not in ('.gif', '.mp4'):
            raise ReportError(f'--animate {ns.animate}: an animation is a .gif or an .mp4 '
                              'file')
        rep = build_report(ns.bag, scenario)
        other = build_report(ns.compare, scenario) if ns.compare is not None else None
        written = []
        if ns.animate is not None:
            written.append(_animate(rep, ns.animate))
        if ns.plots is not None:
            written += _plots(rep, ns.plots / 'a' if other else ns.plots)
        cmp = None
        if other is not None:
            if ns.plots is not None:
                written += _plots(other, ns.plots / 'b')
            cmp = compare(rep, other)
            if ns.plots is not None:
                written.append(plot_compare(rep, other, cmp, ns.plots / 'compare.png'))
    except ReportError as err:
        print(f'auv-etc report: {err}', file=sys.stderr)
        return EXIT_USAGE
    for r in [rep] + ([other] if other else []):
        for note in r.notes:
            print(f'auv-etc report: {r.path}: {note}', file=sys.stderr)
    if ns.json:
        obj = rep.data if other is None else {'a': rep.data, 'b': other.data,
                                              'comparison': cmp}
        if written:
            obj = dict(obj, figures=[str(p) for p in written])
        print(json.dumps(obj, indent=2, allow_nan=False))
    else:
        if other is None:
            print(format_report(rep))
        else:
            print(format_report(rep))
            print()
            print(format_report(other))
            print()
            print(format_compare(cmp))
        for p in written:
            print(f'figure: {p}')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
