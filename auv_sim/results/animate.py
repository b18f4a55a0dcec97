"""An animation of a run: the formation as it moves, GIF or MP4.

:func:`animate` takes only a :class:`auv_sim.results.record.RunRecord` (of the engine, or
read from a bag by :func:`auv_sim.bags.bag_record.record_from_bag`) and draws, frame by
frame:

- every vehicle as an oriented hull (a pointed outline along its heading, drawn to scale
  or at least :data:`MIN_HULL` of the view, so that a 50-vehicle grid stays readable);
- its wake: the path of the last ``wake`` seconds;
- each follower's slot (112), and a line from the follower to it;
- the leader's reference;
- broadcasts: a follower's hull flashes (a ring) for :data:`FLASH_S` of simulated time
  after a leader-velocity message reaches it (the ideal link: the step after its sample;
  the acoustic link: its delivery step);
- the simulated time, and the broadcasts so far.

The view follows the formation (a square around every vehicle and slot of the frame,
with a margin). Frames are taken every ``speed / fps`` simulated seconds, so that the film
plays ``speed`` times faster than the run. ``.gif`` is written with Pillow (comes with
matplotlib); ``.mp4`` needs ffmpeg on the PATH (the error says so before any frame is
drawn). ``progress(i, n)`` is called after every frame.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Callable

import numpy as np

from auv_sim.results.record import RunRecord
from auv_sim.validation import AuvEtcError

#: The hull outline in its body frame, units of the hull length (bow at +x).
HULL = np.array([[0.5, 0.0], [0.2, 0.12], [-0.5, 0.12], [-0.5, -0.12], [0.2, -0.12]])
#: Hull length as a fraction of the view's width, at least (the vehicles are ~10 m long
#: in the thesis's normalization; a 200 m view would make them dots).
MIN_HULL = 0.035
#: A broadcast's flash, simulated s.
FLASH_S = 2.0


class AnimationError(AuvEtcError):
    """Cannot write the animation (bad file type, no ffmpeg for MP4, empty record)."""


def frame_steps(record: RunRecord, *, fps: float, speed: float) -> np.ndarray:
    """Row indices of the frames: the row nearest each multiple of ``speed / fps`` simulated
    s, and the last row."""
    t = np.asarray(next(iter(record.vehicles.values())).t, float)
    if t.size == 0:
        raise AnimationError('the record has no rows')
    every = speed / fps
    times = np.arange(t[0], t[-1], every)
    # the row nearest each frame time: arange's 0.6000000000000001 would otherwise take
    # the row after 0.6
    rows = np.searchsorted(t, times)
    if t.size > 1:
        rows = np.clip(rows, 1, t.size - 1)
        nearer_before = times - t[rows - 1] <= t[rows] - times
        rows = np.where(nearer_before, rows - 1, rows)
    rows = np.unique(rows)
    if rows.size == 0 or rows[-1] != t.size - 1:
        rows = np.append(rows, t.size - 1)
    return rows


def arrival_times(record: RunRecord) -> dict[str, np.ndarray]:
    """Per follower, the simulated times at which a leader-velocity message reached it."""
    out = {}
    if record.formation is None:
        return out
    for f, link in record.formation.followers.items():
        steps = (np.asarray(link.delivery_steps) if link.delivery_steps is not None
                 else np.asarray(link.received_steps) + 1)
        out[f] = steps * record.dt
    return out


def hull_outline(x: float, y: float, psi: float, length: float) -> np.ndarray:
    """The hull polygon (5, 2) at pose (x, y, psi), ``length`` m long."""
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s], [s, c]])
    return HULL * length @ R.T + (x, y)


def animate(record: RunRecord, path, *, fps: float = 10.0, speed: float = 20.0,
            wake: float = 30.0, progress: Callable[[int, int], None] | None = None
            ) -> Path:
    """Write the animation of ``record`` to ``path`` (.gif or .mp4).

    Parameters
    ----------
    record : RunRecord
    path : str or Path
        Output file; its suffix chooses the format.
    fps : float
        Frames per second of the film.
    speed : float
        Simulated seconds per second of film.
    wake : float
        Seconds of path drawn behind each vehicle.
    progress : callable(i, n), optional

    Returns
    -------
    Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ('.gif', '.mp4'):
        raise AnimationError(f'{path}: an animation is a .gif or an .mp4 file')
    if suffix == '.mp4' and shutil.which('ffmpeg') is None:
        raise AnimationError(f'{path}: MP4 needs ffmpeg on the PATH (none found); '
                             'write a .gif instead')
    if not (fps > 0 and speed > 0 and wake >= 0):
        raise AnimationError(f'fps, speed must be > 0 and wake >= 0, got {fps}, {speed}, '
                             f'{wake}')
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.patches import Circle, Polygon

    rows = frame_steps(record, fps=fps, speed=speed)
    names = list(record.vehicles)
    followers = list(record.formation.followers) if record.formation else []
    t = np.asarray(record.vehicles[names[0]].t, float)
    states = {n: np.asarray(v.state, float) for n, v in record.vehicles.items()}
    slots = {f: np.asarray(record.formation.followers[f].slot, float) for f in followers}
    refs = {n: np.asarray(v.reference, float) for n, v in record.vehicles.items()}
    arrivals = arrival_times(record)
    broadcasts = (np.asarray(record.formation.broadcast_steps) * record.dt
                  if record.formation is not None else np.array([]))
    cycle = plt.rcParams['axes.prop_cycle'].by_key()['color']
    color = {n: ('k' if i == 0 and followers else cycle[i % len(cycle)])
             for i, n in enumerate(names)}
    wake_rows = max(1, int(round(wake / (t[1] - t[0])))) if t.size > 1 else 1

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    hulls = {n: ax.add_patch(Polygon(np.zeros((5, 2)), closed=True, fc=color[n],
                                     ec='k', lw=0.5, zorder=4)) for n in names}
    wakes = {n: ax.plot([], [], '-', color=color[n], lw=0.8, alpha=0.6)[0] for n in names}
    rings = {f: ax.add_patch(Circle((0, 0), 1.0, fill=False, ec='tab:red', lw=1.5,
                                    zorder=5, visible=False)) for f in followers}
    slot_marks = ax.plot([], [], 'x', color='tab:gray', ms=5, zorder=3,
                         label='slots')[0] if followers else None
    links = {f: ax.plot([], [], ':', color='tab:gray', lw=0.7)[0] for f in followers}
    lead = names[0]
    ref_mark = ax.plot([], [], '+', color='tab:green', ms=9, mew=1.5, zorder=3,
                       label=f'{lead} reference')[0]
    text = ax.text(0.02, 0.98, '', transform=ax.transAxes, va='top', family='monospace',
                   fontsize=8)
    if followers:
        ax.plot([], [], 'o', mfc='none', mec='tab:red', mew=1.5,
                label=f'leader velocity received (last {FLASH_S:g} s)')
    ax.legend(loc='lower right', fontsize=7)
    ax.set_title(f'{record.scenario}', fontsize=10)

    def draw(i):
        r = rows[i]
        now = t[r]
        pts = [states[n][r, :2] for n in names] + [slots[f][r] for f in followers]
        pts = np.array(pts + [refs[lead][r, :2]])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre, half = (lo + hi) / 2, max(10.0, 0.6 * float((hi - lo).max()))
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        length = max(MIN_HULL * 2 * half, 1.0)
        for n in names:
            x, y, psi = states[n][r, :3]
            hulls[n].set_xy(hull_outline(x, y, psi, length))
            w = states[n][max(0, r - wake_rows):r + 1]
            wakes[n].set_data(w[:, 0], w[:, 1])
        for f in followers:
            a = arrivals.get(f, np.array([]))
            recent = a[(a <= now) & (a > now - FLASH_S)]
            rings[f].set_visible(recent.size > 0)
            rings[f].center = tuple(states[f][r, :2])
            rings[f].set_radius(0.9 * length)
            links[f].set_data([states[f][r, 0], slots[f][r, 0]],
                              [states[f][r, 1], slots[f][r, 1]])
        if slot_marks is not None:
            s = np.array([slots[f][r] for f in followers])
            slot_marks.set_data(s[:, 0], s[:, 1])
        ref_mark.set_data([refs[lead][r, 0]], [refs[lead][r, 1]])
        sent = int(np.count_nonzero(broadcasts <= now))
        text.set_text(f't = {now:7.1f} s' + (f'\nbroadcasts {sent}' if followers else ''))
        if progress is not None:
            progress(i + 1, len(rows))
        return []

    anim = animation.FuncAnimation(fig, draw, frames=len(rows), blit=False)
    writer = (animation.PillowWriter(fps=fps) if suffix == '.gif'
              else animation.FFMpegWriter(fps=fps))
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(path), writer=writer, dpi=80)
    plt.close(fig)
    return path
