"""Two figures of a run beyond its errors: whether the followers' slots ask for more than
the vehicles can do (feasibility), and how much the inputs chatter once the run has
settled.

The equations of a step are :mod:`auv_sim.results.kernels` (shared with the batched
engine's loop); here they are folded over a record's rows, block by block, and turned into
the summary's entries. :class:`auv_sim.results.summary.StepStats` holds the accumulators
and :mod:`auv_sim.batch` builds the same entries from its loop's: both call
:func:`chattering_entry`, :func:`slot_demand_entry` and :func:`demand_warnings`, so a
number is computed one way only.

Definitions (README, "Command line"):

- **slot demand** of a follower at step k: the speed ``|v_l + r_l x L|`` (m/s) and turn
  rate ``|r_l|`` (rad/s) of its slot (112), from the leader's true velocity (u_l, v_l,
  r_l) at step k and the offset L; **reachable**: ``tau1_max / a`` (m/s) and
  ``tau2_max / d`` (rad/s), the steady surge and yaw rate of the plant (40) at its input
  limits (the plant's coefficients: ``plant_model`` when given, else ``model``); **time
  over its limits**: the steps where either demand exceeds its reachable value, x dt.
- **settled**: the steps with t_k >= :data:`SETTLE_TIME` (150 s), the window of the
  formation's ``mean_error_m_after_150s`` (the batched engine's ``settle``); **sign
  changes** of a continuous input (tau1, tau2: the law's output before the trigger and the
  saturation) between consecutive settled steps, per minute of the window
  ((settled steps - 1) dt); **total variation** of a held input (tau_hat1, tau_hat2,
  unsaturated): the sum of ``|tau_hat_k - tau_hat_{k-1}|`` over those pairs, in step order.
"""
from __future__ import annotations

import math

import numpy as np

from auv_sim.results import kernels

#: Start of the settled window (s): the summary's one settle time (the formation error
#: after 150 s too).
SETTLE_TIME = 150.0


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def demand_setup(tree, followers) -> tuple | None:
    """What the slot demand needs, from a scenario tree (``RunRecord.meta['scenario']``).

    Returns
    -------
    (offsets, (u_max, r_max)) or None
        ``offsets`` {follower: (L_x, L_y)} (m), the reachable speed (m/s) and turn rate
        (rad/s) of :func:`auv_sim.results.kernels.reachable`; None when the tree does not
        say (a record made without a scenario), and for a formation that stops at a goal:
        its slots are the stations there, which do not move, whatever the leader does
        (:attr:`auv_sim.scenario.schema.Scenario.formation_goal`).
    """
    if not isinstance(tree, dict) or (tree.get('reference') or {}).get('kind') == 'goal':
        return None
    try:
        m = tree.get('plant_model') or tree['model']
        lim = tree['limits']
        reach = kernels.reachable(float(m['a']), float(m['d']),
                                  float(lim['surge_force_limit']),
                                  float(lim['yaw_moment_limit']))
        offsets = {}
        for f in followers:
            off = tree['vehicles'][f]['offset']
            offsets[f] = (float(off[0]), float(off[1]))
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    return offsets, reach


def fold_demand(acc: list, leader_velocity: np.ndarray, offset, reach) -> None:
    """Fold rows into one follower's accumulator ``acc`` = [steps over, max squared
    speed, max turn rate]; ``leader_velocity`` (m, 3) the leader's true (u, v, r)."""
    u, v, r = leader_velocity[:, 0], leader_velocity[:, 1], leader_velocity[:, 2]
    s2 = kernels.slot_speed_sq(u, v, r, offset[0], offset[1])
    acc[0] += int(kernels.demand_over(s2, r, reach[0], reach[1]).sum())
    if s2.size:
        acc[1] = max(acc[1], float(s2.max()))
        acc[2] = max(acc[2], float(np.abs(r).max()))


def fold_chatter(acc: list, cont: np.ndarray, held: np.ndarray) -> None:
    """Fold consecutive settled rows of one vehicle into ``acc`` = [sign changes (2,)
    int64, total variation (2,), last row (tau, tau_hat) or None]; ``cont``, ``held``
    (m, 2) the continuous and held inputs."""
    if not len(cont):
        return
    if acc[2] is not None:
        cont = np.concatenate([acc[2][0][None], cont])
        held = np.concatenate([acc[2][1][None], held])
    if len(cont) >= 2:
        acc[0] += kernels.sign_change(cont[:-1], cont[1:]).sum(axis=0)
        steps = kernels.variation(held[:-1], held[1:])
        # accumulate, not sum: in step order, as the batched loop adds (sum is pairwise)
        acc[1] = np.add.accumulate(np.concatenate([acc[1][None], steps]), axis=0)[-1]
    acc[2] = (np.array(cont[-1], float), np.array(held[-1], float))


def chattering_entry(rows: int, changes, total_variation, dt: float) -> dict:
    """A vehicle's ``chattering_after_150s`` from its settled steps ``rows``, the sign
    changes of (tau1, tau2) and the total variation of (tau_hat1, tau_hat2) over them."""
    if rows < 2:
        return {'window_s': None, 'sign_changes': None, 'sign_changes_per_min': None,
                'total_variation': None}
    window = (rows - 1) * dt
    return {'window_s': _f(round(window, 10)),
            'sign_changes': [int(c) for c in changes],
            'sign_changes_per_min': [_f(int(c) * 60.0 / window) for c in changes],
            'total_variation': [_f(x) for x in total_variation]}


def slot_demand_entry(steps_over: int, max_speed_sq: float, max_turn: float, reach,
                      dt: float) -> dict:
    """A follower's ``slot_demand`` from its accumulators and the reachable values."""
    return {'max_speed_mps': _f(math.sqrt(max_speed_sq)),
            'reachable_speed_mps': _f(reach[0]),
            'max_turn_rate_radps': _f(max_turn),
            'reachable_turn_rate_radps': _f(reach[1]),
            'steps_over_limits': int(steps_over),
            'time_over_limits_s': _f(round(int(steps_over) * dt, 10))}


def _num(x: float) -> str:
    """Three significant digits (whole numbers from 1000 on)."""
    return format(x, '.3g') if abs(x) < 1e3 else format(x, '.0f')


def demand_warnings(formation: dict) -> list[str]:
    """The summary's ``warnings``: a line for each follower whose slot demands more than
    it can reach, naming it (empty when every demand is feasible)."""
    out = []
    for name, entry in formation.items():
        d = entry.get('slot_demand')
        if not d or not d['steps_over_limits']:
            continue
        parts = []
        u, u_max = d['max_speed_mps'], d['reachable_speed_mps']
        if u is not None and u_max is not None and u > u_max:
            parts.append(f'{_num(u)} m/s (reachable {_num(u_max)} m/s)')
        r, r_max = d['max_turn_rate_radps'], d['reachable_turn_rate_radps']
        if r is not None and r_max is not None and r > r_max:
            parts.append(f'{_num(r)} rad/s (reachable {_num(r_max)} rad/s)')
        what = ' and '.join(parts) or 'more than it can reach'
        out.append(f'{name}: its slot demands up to {what} for '
                   f'{d["time_over_limits_s"]:.1f} s')
    return out
