"""A run that diverged: which vehicle, which step, and what was computed up to it.

Two ways to find it: a flush of the rows finds a non-finite state x_k
(:meth:`auv_sim.engine.recorder.Recorder.flush`), or step k's arithmetic raises part-way
(``math.sin(inf)``, ``math.ceil(nan)``, float ``**`` overflow: :data:`NUMERIC_ERRORS`). Either
way the record keeps the steps computed in full and :class:`Diverged` carries it.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auv_sim.results.record import RunRecord
from auv_sim.scenario import AuvEtcError

#: Errors the scalar maths raises on non-finite or huge values (math.sin(inf),
#: math.ceil(nan), float ** overflow).
NUMERIC_ERRORS = (ValueError, OverflowError, ZeroDivisionError)


class Diverged(AuvEtcError):
    """A vehicle's state became non-finite.

    Attributes
    ----------
    vehicle : str
    step : int
        First step k whose state x_k is non-finite (or the step whose arithmetic failed).
    time : float
        t_k, s.
    record : RunRecord or None
        What was computed: steps 0..k when a block's check found the non-finite state x_k,
        0..k-1 when step k's arithmetic failed part-way (its last row, the final one, is
        kept also when decimated); None when step 0 failed.
    """

    def __init__(self, message: str, *, vehicle: str, step: int, time: float,
                 record: RunRecord):
        super().__init__(message)
        self.vehicle, self.step, self.time, self.record = vehicle, step, time, record


class Divergence(NamedTuple):
    """Where a run diverged.

    Attributes
    ----------
    vehicle : int
        Index in ``scenario.vehicles``.
    step : int
    error : Exception or None
        The arithmetic's error when the culprit's state was still finite.
    state : tuple of float or None
        The culprit's state to show; None: its record's last row (a non-finite x_k).
    """

    vehicle: int
    step: int
    error: Exception | None = None
    state: tuple | None = None


def end_after_failure(recorder, k0: int, k: int) -> int:
    """The record's last step when step k (of the block from k0) failed part-way: rows
    k0..k-1 are complete (flushed here; one of them may be non-finite), step k's are not.

    Returns
    -------
    int
        k_end (-1: step 0 failed, nothing to record).
    """
    if k0 < k:
        return recorder.flush(k0, k, k - 1) - 1
    if recorder.every > 1 and k0 > 0 and (k - 1) % recorder.every:
        recorder.keep_block_end()
    return k - 1


def culprit(states, k: int, err: Exception) -> Divergence:
    """The vehicle whose state (x_k, or x_{k+1} where the plant had stepped it already)
    is non-finite, else the one with the largest component (``err`` then says why)."""
    size = [max((abs(x) if x == x else math.inf) for x in s) for s in states]
    i = int(np.argmax(size))
    finite = math.isfinite(size[i])
    return Divergence(i, k, err if finite else None, states[i])


def step_0_failed(names, where: Divergence, err: Exception) -> Diverged:
    """The Diverged of a run whose step 0 failed (no record)."""
    name = names[where.vehicle]
    return Diverged(f'the run diverged: vehicle {name!r}: arithmetic failed ({err}) at '
                    f'step 0 (t = 0 s)', vehicle=name, step=0, time=0.0, record=None)


def diverged(names, dt: float, k_end: int, where: Divergence, record: RunRecord
             ) -> Diverged:
    """The Diverged of a run that computed steps 0..k_end, with its record."""
    name, k = names[where.vehicle], where.step
    what = (f'arithmetic failed ({where.error})' if where.error is not None else
            'its state became non-finite')
    x = record.vehicles[name].state[-1] if where.state is None else where.state
    shown = ' (x, y, psi, u, v, r = ' + ', '.join(f'{v:.4g}' for v in x) + ')'
    return Diverged(f'the run diverged: vehicle {name!r}: {what} at step {k} '
                    f'(t = {k * dt:g} s){shown}; steps 0..{k_end} were computed',
                    vehicle=name, step=k, time=k * dt, record=record)
