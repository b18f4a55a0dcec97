"""Formations by shape: ``formation.shape`` generates the followers.

A 50-follower scenario in a few lines::

    formation:
      shape: {kind: wedge, followers: 50, spacing: 5.0}

generates ``follower_1`` ... ``follower_50``, each with its offset L = (L_x, L_y) in the
leader frame (m; x ahead of the leader, y to its side, the thesis's (112)) and an
initial state at its slot of the leader's initial pose, at rest with the leader's heading,
plus a seeded scatter. Explicit ``vehicles:`` entries win, key by key (a ``follower_3``
given with only an ``offset`` keeps its generated initial state). ``auv-etc show`` prints
the expanded vehicles (the scenario keeps no shape: what runs is the list).

Shapes (k = 1, 2, ... counts the followers in order, s = ``spacing``):

- ``wedge``: pairs behind the leader on the two arms of a V of half-angle ``angle``
  (rad, default pi/4): the pair k at (-k s cos(angle), -/+ k s sin(angle)), the right arm
  first. Two followers at s = 5 sqrt(2) are formation_etc's (-5, -5), (-5, 5).
- ``line``: abreast of the leader, pairs at (0, -/+ k s).
- ``column``: in trail, (-k s, 0).
- ``grid``: rows of ``columns`` (default ceil(sqrt(N))) behind the leader, row i at
  x = -i s, centred on the leader's track, s apart.
- ``circle``: on a circle about the leader, neighbours s apart along it
  (radius N s / (2 pi)), the first straight behind.

``scatter`` (m, default 0): the standard deviation of each follower's initial x and y
about its slot, drawn from ``numpy.random.default_rng(seed)`` (``seed``, default 0) in
follower order, so a scenario repeats exactly.
"""
from __future__ import annotations

import math

import numpy as np

from auv_sim.validation import MISSING, KeyContext, check_mapping, check_number

SHAPES = ('wedge', 'line', 'column', 'grid', 'circle')
SHAPE_KEYS = ('kind', 'followers', 'spacing', 'angle', 'columns', 'scatter', 'seed')


def shape_offsets(kind: str, n: int, spacing: float, *, angle: float = math.pi / 4,
                  columns: int | None = None) -> list[tuple[float, float]]:
    """The offsets (L_x, L_y) (m, leader frame) of ``n`` followers in a shape (module
    docstring), in follower order."""
    s = float(spacing)
    out = []
    if kind == 'wedge':
        ca, sa = math.cos(angle), math.sin(angle)
        for j in range(n):
            k, side = j // 2 + 1, (-1.0 if j % 2 == 0 else 1.0)
            out.append((-k * s * ca, side * k * s * sa))
    elif kind == 'line':
        for j in range(n):
            k, side = j // 2 + 1, (-1.0 if j % 2 == 0 else 1.0)
            out.append((0.0, side * k * s))
    elif kind == 'column':
        out = [(-(j + 1) * s, 0.0) for j in range(n)]
    elif kind == 'grid':
        cols = columns or math.ceil(math.sqrt(n))
        for j in range(n):
            row, col = j // cols + 1, j % cols
            out.append((-row * s, (col - (cols - 1) / 2.0) * s))
    elif kind == 'circle':
        radius = n * s / (2.0 * math.pi)
        for j in range(n):
            theta = math.pi + 2.0 * math.pi * j / n
            out.append((radius * math.cos(theta), radius * math.sin(theta)))
    else:
        raise ValueError(f'unknown shape {kind!r}')
    return out


def expand_shape(ctx: KeyContext, formation, vehicles):
    """``vehicles`` with the followers ``formation.shape`` generates merged under it
    (explicit entries win key by key); ``vehicles`` itself when there is no shape.

    Raises
    ------
    ScenarioError
        A bad shape key, naming it; a shape without a leader to place it about.
    """
    if not isinstance(formation, dict) or formation.get('shape') is None:
        return vehicles
    key = 'formation.shape'
    sh = check_mapping(ctx, key, formation['shape'], SHAPE_KEYS)
    kind = sh.get('kind', MISSING)
    if kind not in SHAPES:
        ctx.fail(f'{key}.kind', kind, f'must be one of {", ".join(SHAPES)}')
    n = sh.get('followers', MISSING)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        ctx.fail(f'{key}.followers', n, 'must be an integer >= 1')
    spacing = check_number(ctx, f'{key}.spacing', sh.get('spacing', MISSING), low=0.0,
                           low_open=True)
    angle = check_number(ctx, f'{key}.angle', sh.get('angle', math.pi / 4), low=0.0,
                         high=math.pi / 2)
    columns = sh.get('columns')
    if columns is not None and (isinstance(columns, bool) or not isinstance(columns, int)
                                or columns < 1):
        ctx.fail(f'{key}.columns', columns, 'must be an integer >= 1')
    scatter = check_number(ctx, f'{key}.scatter', sh.get('scatter', 0.0), low=0.0)
    seed = sh.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        ctx.fail(f'{key}.seed', seed, 'must be an integer >= 0')
    if not isinstance(vehicles, dict) or not isinstance(vehicles.get('leader'), dict):
        ctx.fail('vehicles.leader', MISSING, 'formation.shape places the followers about '
                 'the leader: give vehicles.leader its initial_state')
    leader = vehicles['leader'].get('initial_state', MISSING)
    if not isinstance(leader, (list, tuple)) or len(leader) < 3:
        ctx.fail('vehicles.leader.initial_state', leader, 'must be a list of 3 or 6 numbers')
    x0, y0, psi0 = (float(v) for v in leader[:3])
    c, s = math.cos(psi0), math.sin(psi0)
    draws = np.random.default_rng(seed).normal(0.0, 1.0, (n, 2)) * scatter
    out = {name: entry for name, entry in vehicles.items()
           if not str(name).startswith('follower_')}
    for j, (lx, ly) in enumerate(shape_offsets(kind, n, spacing, angle=angle,
                                               columns=columns)):
        name = f'follower_{j + 1}'
        gen = {'initial_state': [x0 + c * lx - s * ly + float(draws[j, 0]),
                                 y0 + s * lx + c * ly + float(draws[j, 1]),
                                 psi0, 0.0, 0.0, 0.0],
               'offset': [lx, ly]}
        given = vehicles.get(name)
        out[name] = {**gen, **given} if isinstance(given, dict) else gen
    for name, entry in vehicles.items():         # explicit followers beyond the shape's
        if str(name).startswith('follower_') and name not in out:
            out[name] = entry
    return out
