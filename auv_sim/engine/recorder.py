"""The run's rows: kept per step, turned into arrays block by block, decimated.

Every step k leaves one row: the true states x_k, every vehicle's reference and controller
output, the leader velocity the followers used (:meth:`Recorder.row`, references to what
the stages returned, nothing copied). Every :data:`BLOCK` steps the rows become arrays
(:meth:`Recorder.flush`) while they are still in the cache: converting all of them at the
end reads ~10^6 tuples scattered over the heap, 3x slower. The same pass finds the first
non-finite state. With ``record_every = n > 1`` a block goes through scratch arrays: the
statistics (:class:`auv_sim.results.summary.StepStats`) see every step, the arrays keep
every n-th step's row and the final step's.
"""
from __future__ import annotations

import math
from itertools import chain
from operator import itemgetter

import numpy as np

from auv_sim.results import health
from auv_sim.results.record import recorded_steps, slot_behind_true_leader, slot_from_pose
from auv_sim.results.summary import StepStats
from auv_sim.scenario import scenario_to_dict

#: Steps converted to arrays at a time.
BLOCK = 128
#: Floats per row and vehicle: state, reference, controller output.
_STATE, _OUT = 6, 9
_POSE = itemgetter(0, 1, 2)       # a reference's x, y, psi
_FIRST = itemgetter(0)           # the first follower's


class Recorder:
    """Rows of one run and the arrays they become.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
    controllers : list of VehicleController
        Per vehicle: a decimated run drops the events of a channel that fires at every
        step at the rows it does not keep.

    Attributes
    ----------
    state, pose, out : list of ndarray
        Per vehicle, shape (rows, 6), (rows, 3) (the reference's x, y, psi) and (rows, 9)
        (:meth:`.Stages.control`'s output); ``rows`` = the steps kept.
    used : ndarray
        The leader velocity the first follower used (formation only). Shape (rows, 3).
    filled : int
        Rows of the arrays filled so far.
    non_finite : (int, int) or None
        (vehicle index, step) of the first non-finite state a flush found.
    stats : StepStats or None
        Decimated runs: the statistics over every step.
    """

    def __init__(self, scenario, controllers) -> None:
        self.N = scenario.steps
        self.dt = scenario.dt
        self.every = every = scenario.record_every
        self.formation = scenario.is_formation
        self.offsets = [f.offset for f in scenario.followers]
        self.true_slot = slot_behind_true_leader(scenario)
        self.names = [v.name for v in scenario.vehicles]
        self.followers = [v.name for v in scenario.followers]
        nv = len(self.names)
        self._x = [None] * BLOCK
        self._refs = [None] * BLOCK
        self._outs = [None] * BLOCK
        self._used = [None] * BLOCK
        n_keep = recorded_steps(self.N, every).size
        self.state, self.pose, self.out, self.used = _arrays(n_keep, nv)
        self.filled = 0
        self.non_finite = None
        self.stats = None
        self._every_step_events = []
        if every > 1:
            limits = (float(scenario.limits.surge_force_limit),
                      float(scenario.limits.yaw_moment_limit))
            demand = None
            if self.followers:
                demand = health.demand_setup(scenario_to_dict(scenario), self.followers)
            self.stats = StepStats(vehicles=self.names, followers=self.followers,
                                   limits=limits, demand=demand)
            self._block = _arrays(BLOCK, nv)
            # a channel without a trigger fires at every step: a decimated run keeps those
            # events at the recorded rows only (their lists would grow with N)
            self._every_step_events = [
                c.trigger.events for c in controllers
                if not c.trigger.is_event_triggered and c.trigger.kind == 'continuous']

    def row(self, j: int, x, refs, outs, visible) -> None:
        """Step ``k0 + j``'s row (what :class:`.Stages` returned for it)."""
        self._x[j] = x
        self._refs[j] = refs
        self._outs[j] = outs
        self._used[j] = visible

    def flush(self, k0: int, k1: int, last: int, states=()) -> int:
        """Rows of steps k0..k1-1 into the arrays.

        Parameters
        ----------
        k0, k1 : int
            The block's steps.
        last : int
            The final step of the run (N, or the step before a failing one).
        states : iterable of tuple of 6 float
            The plant's states after the block: a non-finite component stays non-finite
            (x_{k+1} = x_k + increment), so only a non-finite sum here (or ``last < N``)
            costs a look at every row (a finite sum of huge components only costs the
            closer look).

        Returns
        -------
        int
            k1, or the step after the first non-finite state (then :attr:`non_finite`).
        """
        m = k1 - k0
        if self.every == 1:
            dst, r0 = (self.state, self.pose, self.out, self.used), k0
        else:
            dst, r0 = self._block, 0
        self._convert(dst, r0, m)
        if last < self.N or (self.non_finite is None
                             and not math.isfinite(sum(map(sum, states)))):
            bad = self._first_non_finite(dst[0], r0, k0, m)
            if bad is not None and bad[1] < k1:
                k1, last = bad[1] + 1, bad[1]
        if self.every == 1:
            self.filled = k1
        else:
            self._keep_every_nth(k0, k1, last)
        return k1

    def _convert(self, dst, r0: int, m: int) -> None:
        """The block's first m rows into ``dst[r0:r0 + m]``, vehicle by vehicle (the rows
        transposed by ``zip``, in C)."""
        rows = zip(zip(*self._x[:m]), zip(*self._refs[:m]), zip(*self._outs[:m]))
        for i, (states, refs, outs) in enumerate(rows):
            _fill(dst[0][i], states, r0, m, _STATE)
            _fill(dst[1][i], map(_POSE, refs), r0, m, 3)
            _fill(dst[2][i], outs, r0, m, _OUT)
        if self.formation:
            # the first follower's (the acoustic link's per follower: from held_changes)
            _fill(dst[3], map(_FIRST, self._used[:m]), r0, m, 3)

    def _first_non_finite(self, states, r0: int, k0: int, m: int):
        """(vehicle index, step) of the earliest non-finite state among the m rows of
        ``states[i][r0:]`` (k0 the first row's step), lowest index first; None."""
        for i, s in enumerate(states):
            fin = np.isfinite(s[r0:r0 + m]).all(axis=1)
            if not fin.all():
                j = int(np.argmin(fin))
                if self.non_finite is None or k0 + j < self.non_finite[1]:
                    self.non_finite = (i, k0 + j)
        return self.non_finite

    def _keep_every_nth(self, k0: int, k1: int, last: int) -> None:
        """Decimated: statistics over steps k0..k1-1, then the rows of every n-th step
        (and of ``last`` when it is among them) from the scratch arrays."""
        m = k1 - k0
        bs, bp, bo, bu = self._block
        names = self.names
        if self.true_slot:
            # noisy sensors: to the true slot, as the record's (FollowerLink.slot)
            slots = [slot_from_pose(bs[0][:m], off) for off in self.offsets]
        else:
            slots = [bp[i][:m, :2] for i in range(1, len(names))]
        self.stats.add(t=np.arange(k0, k1, dtype=float) * self.dt,
                       tau_held={n: bo[i][:m, 2:4] for i, n in enumerate(names)},
                       tau_continuous={n: bo[i][:m, 0:2] for i, n in enumerate(names)},
                       distance={f: np.hypot(*(bs[i][:m, :2] - slot).T) for i, (f, slot)
                                 in enumerate(zip(self.followers, slots), start=1)},
                       leader_velocity=bs[0][:m, 3:6] if self.followers else None)
        rows = list(range(-k0 % self.every, m, self.every))
        if last < k1 and last % self.every:
            rows.append(last - k0)
        d0, d1 = self.filled, self.filled + len(rows)
        for i in range(len(names)):
            self.state[i][d0:d1] = bs[i][rows]
            self.pose[i][d0:d1] = bp[i][rows]
            self.out[i][d0:d1] = bo[i][rows]
        if self.formation:
            self.used[d0:d1] = bu[rows]
        self.filled = d1
        for events in self._every_step_events:
            events[0].clear()
            events[1].clear()

    def keep_block_end(self) -> None:
        """Decimated: the previous block's last step (still in the scratch arrays) ends
        the record (a run whose next block failed at its first step)."""
        d = self.filled
        bs, bp, bo, bu = self._block
        for i in range(len(self.names)):
            self.state[i][d] = bs[i][BLOCK - 1]
            self.pose[i][d] = bp[i][BLOCK - 1]
            self.out[i][d] = bo[i][BLOCK - 1]
        if self.formation:
            self.used[d] = bu[BLOCK - 1]
        self.filled = d + 1


def _arrays(rows: int, nv: int) -> tuple[list, list, list, np.ndarray]:
    """Empty (state, pose, out) arrays per vehicle and the used velocity, ``rows`` rows."""
    return ([np.empty((rows, _STATE)) for _ in range(nv)],
            [np.empty((rows, 3)) for _ in range(nv)],
            [np.empty((rows, _OUT)) for _ in range(nv)],
            np.empty((rows, 3)))


def _fill(out: np.ndarray, rows, r0: int, m: int, width: int) -> None:
    """``out[r0:r0 + m] =`` m rows of ``width`` floats each (an iterable of sequences)."""
    out[r0:r0 + m] = np.fromiter(chain.from_iterable(rows), dtype=float,
                                 count=m * width).reshape(m, width)
