"""run_scenario: the step loop of doc/explanation/design.md over the stages, block by block."""
from __future__ import annotations

from typing import Callable

from auv_sim.engine.assemble import assemble_record
from auv_sim.engine.divergence import (NUMERIC_ERRORS, Divergence, culprit, diverged,
                                       end_after_failure, step_0_failed)
from auv_sim.engine.memory import check_memory
from auv_sim.engine.recorder import BLOCK, Recorder
from auv_sim.engine.stages import Stages
from auv_sim.results.record import RunRecord

#: How often (in steps) the progress callback is called.
PROGRESS_EVERY = 500


def run_scenario(scenario, *, progress: Callable[[int, int], None] | None = None,
                 memory_check: bool = True) -> RunRecord:
    """Run one scenario in-process.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
        ``scenario.record_every = n`` keeps the rows of every n-th step and of step N;
        the summary's statistics still see every step (``RunRecord.step_stats``).
    progress : callable(k, N), optional
        Called every :data:`PROGRESS_EVERY` steps and at k = N.
    memory_check : bool
        Refuse (:func:`.check_memory`) a run whose record would not fit.

    Returns
    -------
    RunRecord
        N // n + 1 rows per vehicle (one more when n does not divide N).

    Raises
    ------
    RecordTooLarge
        Before anything is allocated.
    Diverged
        A state became non-finite; carries the record up to that step.
    """
    if memory_check:
        check_memory(scenario)
    stages = Stages(scenario)
    recorder = Recorder(scenario, stages.controllers)
    k_end, where = run_steps(stages, recorder, progress)
    record = assemble_record(scenario, stages, recorder, k_end)
    if k_end < scenario.steps:
        raise diverged(stages.names, scenario.dt, k_end, where, record)
    return record


def run_steps(stages: Stages, recorder: Recorder,
              progress: Callable[[int, int], None] | None = None
              ) -> tuple[int, Divergence | None]:
    """Steps k = 0..N, each the design's five stages, recorded block by block.

    Returns
    -------
    k_end : int
        The last step recorded: N, or the one before the run diverged.
    where : Divergence or None
        Where it diverged.

    Raises
    ------
    Diverged
        Step 0 failed (nothing to record).
    """
    N = stages.N
    measure, navigate = stages.measure, stages.navigate
    navigating = stages.navigating
    broadcast, guide = stages.broadcast, stages.guide
    control, integrate, row = stages.control, stages.integrate, recorder.row
    k = k0 = 0
    for k0 in range(0, N + 1, BLOCK):
        k1 = min(k0 + BLOCK, N + 1)
        try:
            for j, k in enumerate(range(k0, k1)):
                x, measured, sonar = measure(k)                        # 1.
                if navigating:
                    measured = navigate(k, measured)                   # 1b.
                visible = broadcast(k, x, measured[0])                 # 2.
                refs = guide(k, measured, sonar, visible)              # 3.
                outs = control(k, measured, refs)                      # 4.
                row(j, x, refs, outs, visible)
                if k < N:
                    integrate(outs)                                    # 5.
                if progress is not None and (k % PROGRESS_EVERY == 0 or k == N):
                    progress(k, N)
        except NUMERIC_ERRORS as err:
            return _failed(stages, recorder, k0, k, err)
        if recorder.flush(k0, k1, N, stages.states) < k1:
            return recorder.non_finite[1], Divergence(*recorder.non_finite)
    stages.finish()
    return N, None


def _failed(stages: Stages, recorder: Recorder, k0: int, k: int, err: Exception
            ) -> tuple[int, Divergence]:
    """:func:`run_steps`' answer when step k's arithmetic raised ``err`` part-way."""
    k_end = end_after_failure(recorder, k0, k)
    if recorder.non_finite is not None:
        where = Divergence(*recorder.non_finite)
    else:
        where = culprit(stages.states, k, err)
    if k_end < 0:
        raise step_0_failed(stages.names, where, err) from err
    return k_end, where
