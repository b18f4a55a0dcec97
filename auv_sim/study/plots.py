"""Figures of a study: Pareto fronts, the event-triggered points against the periodic
baseline at equal cost, the design point marked (``auv-etc study plot DIR``,
``auv-etc sweep --plot``).

``pareto_communication.png``
    Broadcasts of the leader velocity over the run (messages, the thesis's count of
    transmissions) against the formation error: the distance follower to slot (112), m,
    averaged over t >= 150 s (after the transient, ``mean_error_m_after_150s``) and over
    the followers. A study of runs shorter than 150 s has no such mean: the final distance
    is plotted instead, and the axis says so.
``pareto_actuation.png``
    Actuator updates (tau_u and tau_r events, k = 0 included, summed over the vehicles)
    against the tracking error ``|p - p_d|`` at the end of the run, m, averaged over the
    vehicles.

In both: event-triggered runs (``variant == 'point'``) as dots with their Pareto front
(no other run has both fewer events and a smaller error), the periodic baselines
(``variant == 'periodic'``) likewise with their front, dashed (where a study sweeps more than
the budget, e.g. both triggers, several periodic runs share a cost: the front is the best
periodic curve), the design point
(``point == -1``, the scenario as given: for a preset the thesis's values) as a star and
its baseline as a cross. Failed runs are left out.
"""
from __future__ import annotations

import argparse
import re
import sys
import warnings
from pathlib import Path

import numpy as np

from auv_sim.study.runner import PERIODIC, POINT
from auv_sim.study.spec import DESIGN_POINT
from auv_sim.study.table import read_table

_DPI = 120
_FORMATION_MEAN = re.compile(r'formation\.[^.]+\.mean_error_m_after_150s$')
_FORMATION_FINAL = re.compile(r'formation\.[^.]+\.final_error_m$')
_UPDATES = re.compile(r'vehicles\.[^.]+\.actuator_updates\.[^.]+\.count$')
_TRACKING = re.compile(r'vehicles\.[^.]+\.final_distance_m$')
MESSAGES = 'communication.leader_velocity.messages'


def _pyplot():
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    return plt


def _mean_of(df, pattern) -> np.ndarray | None:
    cols = [c for c in df.columns if pattern.match(c)]
    if not cols:
        return None
    values = df[cols].astype(float).to_numpy()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)     # a row of NaN: mean NaN
        return np.nanmean(values, axis=1)


def _sum_of(df, pattern) -> np.ndarray | None:
    cols = [c for c in df.columns if pattern.match(c)]
    if not cols:
        return None
    values = df[cols].astype(float).to_numpy()
    return np.where(np.isnan(values).all(axis=1), np.nan, np.nansum(values, axis=1))


def pareto_front(x, y) -> np.ndarray:
    """Indices of the non-dominated points (minimizing x and y), in increasing x.

    Parameters
    ----------
    x, y : array_like, shape (n,)
        NaN entries are ignored.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    order = ok[np.lexsort((y[ok], x[ok]))]
    front, best = [], np.inf
    for i in order:
        if y[i] < best:
            front.append(i)
            best = y[i]
    return np.asarray(front, dtype=np.int64)


def _figure(df, x, y, *, xlabel: str, ylabel: str, title: str, path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    ok = df['error_type'].isna().to_numpy() & np.isfinite(x) & np.isfinite(y)
    variant = df['variant'].to_numpy()
    design = (df['point'] == DESIGN_POINT).to_numpy()
    et = ok & (variant == POINT)
    per = ok & (variant == PERIODIC)
    if et.any():
        ax.scatter(x[et & ~design], y[et & ~design], s=14, color='tab:blue', alpha=0.6,
                   label='event-triggered runs')
        idx = np.flatnonzero(et)
        front = idx[pareto_front(x[et], y[et])]
        ax.step(x[front], y[front], where='post', color='tab:blue', lw=1.5,
                label='event-triggered Pareto front')
    if per.any():
        ax.scatter(x[per & ~design], y[per & ~design], s=14, color='tab:orange', alpha=0.6,
                   label='periodic runs at equal cost')
        idx = np.flatnonzero(per)
        front = idx[pareto_front(x[per], y[per])]
        ax.step(x[front], y[front], where='post', color='tab:orange', lw=1.5, ls='--',
                label='periodic Pareto front')
    for mask, marker, label in ((et & design, '*', 'design point (event-triggered)'),
                                (per & design, 'X', 'design point, periodic baseline')):
        if mask.any():
            ax.scatter(x[mask], y[mask], marker=marker, s=180, color='tab:red',
                       edgecolor='k', zorder=5, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if et.any() or per.any():
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no successful runs with these metrics', ha='center',
                transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def plot_study(directory, out=None) -> list[Path]:
    """Write the study's figures (module docstring) into ``out`` (default
    ``DIRECTORY/plots``).

    Returns
    -------
    list of Path
        The PNG files written; a figure whose metrics the table lacks (no formation, no
        actuator trigger) is skipped.
    """
    df = read_table(directory)
    out = Path(out) if out is not None else Path(directory) / 'plots'
    out.mkdir(parents=True, exist_ok=True)
    name = Path(directory).name
    files = []
    formation = _mean_of(df, _FORMATION_MEAN)
    label = 'mean formation error after 150 s [m]'
    if formation is None or not np.isfinite(formation).any():
        formation = _mean_of(df, _FORMATION_FINAL)
        label = 'final formation error [m] (runs shorter than 150 s)'
    if MESSAGES in df.columns and formation is not None:
        files.append(_figure(
            df, df[MESSAGES].astype(float).to_numpy(), formation,
            xlabel='leader-velocity broadcasts over the run [messages]', ylabel=label,
            title=f'{name}: communication vs formation accuracy',
            path=out / 'pareto_communication.png'))
    updates = _sum_of(df, _UPDATES)
    tracking = _mean_of(df, _TRACKING)
    if updates is not None and tracking is not None:
        files.append(_figure(
            df, updates, tracking,
            xlabel='actuator updates over the run, all vehicles and channels [updates]',
            ylabel='final tracking error |p - p_d|, mean over vehicles [m]',
            title=f'{name}: actuation vs tracking accuracy',
            path=out / 'pareto_actuation.png'))
    return files


def main(argv: list[str] | None = None) -> int:
    """``auv-etc study plot DIR [--out PLOTDIR]``. Returns the exit code."""
    p = argparse.ArgumentParser(prog='auv-etc study', description='Work with a study '
                                'directory (made by auv-etc sweep).')
    sub = p.add_subparsers(dest='command', metavar='COMMAND', required=True)
    plot = sub.add_parser('plot', help='write the Pareto figures of a study')
    plot.add_argument('directory', metavar='DIR')
    plot.add_argument('--out', metavar='PLOTDIR', help='default DIR/plots')
    try:
        args = p.parse_args(argv)
    except SystemExit as err:
        return 2 if err.code not in (0, None) else 0
    try:
        files = plot_study(args.directory, args.out)
    except FileNotFoundError as err:
        print(f'auv-etc study plot: error: {err}', file=sys.stderr)
        return 2
    for path in files:
        print(f'plot: {path}')
    if not files:
        print(f'auv-etc study plot: {args.directory}: the table has neither communication '
              'nor actuator-update metrics to plot', file=sys.stderr)
    return 0
