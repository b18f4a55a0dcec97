"""Running a study's points: tasks in batches, an engine per batch, rows back.

Engine interface (what a batched engine plugs in as)
----------------------------------------------------
An engine is a function ``run_batch(scenarios) -> list[dict]``: for each
:class:`auv_sim.scenario.schema.Scenario` of the list, in order, the run's summary in the layout of
:func:`auv_sim.results.summary.summarize`, or ``{'error': {'type': str, 'message': str}}`` for a
run that failed. An engine may also raise for the whole batch: the batch is then rerun one
scenario at a time, so the failure becomes the row of the scenario that caused it. It is
named by ``'module:function'`` (importable on every worker) or by a name of
:data:`ENGINES`; ``'auto'`` (:func:`run_auto`) takes the batched engine
(:mod:`auv_sim.batch`, ``run_batch``) when it is installed, for the scenarios it models,
and the scalar one for the rest (and everything when it is not installed).
``run_batch.batch_size`` (optional) is the batch size the engine wants.

Only the rows (flat dicts of numbers and strings, :func:`flatten`) leave a worker: no time
series is kept beyond the run that made it.

Executors: :class:`InProcess` (``--workers 1``), :class:`LocalPool` (``--workers N``
spawned processes) and :class:`DaskPool` (``--dask ADDRESS`` or ``--dask local``).
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.util
import io
import math
import multiprocessing
import os
import queue
import signal
import sys
import warnings
from dataclasses import dataclass

from auv_sim.validation import AuvEtcError
from auv_sim.study.spec import DESIGN_POINT, BaseTree

#: Engines by name: ``'module:function'``.
ENGINES = {
    'scalar': 'auv_sim.study.runner:run_scalar',
    'batch': 'auv_sim.batch:run_batch',
    'auto': 'auv_sim.study.runner:run_auto',
}
#: Batch size of an engine that does not say (``run_batch.batch_size``).
DEFAULT_BATCH = 64
#: Columns every row has before the swept values and the metrics.
ID_COLUMNS = ('point', 'variant', 'design', 'sample')
#: Variant of the run a point defines, and of its periodic baseline.
POINT, PERIODIC = 'point', 'periodic'


class EngineError(AuvEtcError):
    """The engine named cannot be imported or is not callable."""


# ----------------------------------------------------------------------------- engines

def run_scalar(scenarios) -> list[dict]:
    """The scalar in-process engine (:func:`auv_sim.engine.run.run_scenario`) as a batch engine.

    Parameters
    ----------
    scenarios : sequence of Scenario

    Returns
    -------
    list of dict
        Summary per scenario, or ``{'error': {'type', 'message'}}`` (a diverged run, a
        record too large, a numeric failure).
    """
    from auv_sim.engine import run_scenario
    from auv_sim.results.summary import summarize

    out = []
    for scenario in scenarios:
        try:
            # the engine's prints are of no use to a study's table
            with contextlib.redirect_stdout(io.StringIO()):
                record = run_scenario(scenario)
            out.append(summarize(record))
        except Exception as err:  # noqa: BLE001 - any failure of one run is that run's row
            out.append(error_result(err))
    return out


run_scalar.batch_size = 16


def run_auto(scenarios) -> list[dict]:
    """The batched engine for the scenarios it models (``auv_sim.batch.check_supported``:
    today every scenario the loader accepts), the scalar one for any other, in order.
    """
    from auv_sim import batch

    out: list = [None] * len(scenarios)
    fast, slow = [], []
    for i, scenario in enumerate(scenarios):
        try:
            batch.check_supported(scenario, index=i)
            fast.append(i)
        except batch.BatchUnsupported:
            slow.append(i)
    for engine, index in ((batch.run_batch, fast), (run_scalar, slow)):
        for i, result in zip(index, _call_engine(engine, [scenarios[i] for i in index])):
            out[i] = result
    return out


def error_result(err: BaseException) -> dict:
    """The result of a run that failed with ``err``: its error's type and message, the row
    the study's table keeps for it."""
    return {'error': {'type': type(err).__name__, 'message': str(err)}}


def _import_engine(ref: str):
    module_name, sep, attr = ref.partition(':')
    if not sep or not module_name or not attr:
        raise EngineError(f'engine {ref!r}: expected a name ({", ".join(ENGINES)}, auto) '
                          "or 'module:function'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise EngineError(f'engine {ref!r}: cannot import {module_name}: {err}') from err
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise EngineError(f'engine {ref!r}: {module_name} has no function {attr!r}')
    return fn


def engine_ref(name: str) -> str:
    """``'module:function'`` of an engine name (``scalar``, ``batch``, ``auto``, or a
    reference already), checked to import here."""
    if name == 'auto':
        try:
            _import_engine(ENGINES['batch'])
            return ENGINES['auto']
        except EngineError:
            return ENGINES['scalar']
    ref = ENGINES.get(name, name)
    _import_engine(ref)
    return ref


def engine_batch_size(ref: str) -> int:
    """How many runs the engine ``ref`` takes in one call (its ``batch_size``, else
    :data:`DEFAULT_BATCH`; ``auto``: the batched engine's)."""
    fn = _import_engine(ref)
    if fn is run_auto:
        fn = _import_engine(ENGINES['batch'])
    size = getattr(fn, 'batch_size', DEFAULT_BATCH)
    return max(1, int(size))


def _call_engine(fn, scenarios) -> list[dict]:
    if not scenarios:
        return []
    try:
        results = list(fn(scenarios))
        if len(results) != len(scenarios):
            raise EngineError(f'engine returned {len(results)} results for '
                              f'{len(scenarios)} scenarios')
        return results
    except Exception as err:  # noqa: BLE001 - isolate the run that failed
        if len(scenarios) == 1:
            return [error_result(err)]
        return [_call_engine(fn, [s])[0] for s in scenarios]


# ----------------------------------------------------------------------------- rows

def flatten(tree, prefix: str = '') -> dict:
    """Nested dicts and lists -> ``{dotted key: scalar}`` (list items ``key.0``, ``key.1``),
    so every field a summary has becomes a column without code naming it."""
    out: dict = {}
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.update(flatten(v, f'{prefix}.{k}' if prefix else str(k)))
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            out.update(flatten(v, f'{prefix}.{i}' if prefix else str(i)))
    else:
        out[prefix] = tree
    return out


@dataclass(frozen=True)
class Task:
    """One run: the point it belongs to, its variant, the swept values (the ``param.``
    columns) and every override applied (swept values, then the baseline's)."""

    point: int
    variant: str
    sample: int | None
    values: tuple
    overrides: tuple
    extra: tuple = ()             # (column, value) pairs the row carries (baseline periods)

    @property
    def key(self) -> tuple[int, str]:
        return (self.point, self.variant)


def _row_head(task: Task) -> dict:
    row = {'point': task.point, 'variant': task.variant, 'design': task.point == DESIGN_POINT,
           'sample': task.sample}
    for key, value in task.values:
        row.update(flatten(value, f'param.{key}'))
    row.update(dict(task.extra))
    row.update({'error_type': None, 'error': None, 'warnings': None})
    return row


def run_tasks(base: BaseTree, tasks, engine: str) -> list[dict]:
    """Build the tasks' scenarios, run them through the engine, return one row per task.

    A point whose scenario is invalid is a row with ``error_type`` ``ScenarioError``; a
    failed run one with the engine's error. Warnings of the scenario's validation and the
    summary's ``warnings`` (a follower's slot demand beyond its limits) go to the row's
    ``warnings``, joined by ``'; '`` (None: none).
    """
    fn = _import_engine(engine)
    rows = [_row_head(t) for t in tasks]
    scenarios, index = [], []
    for i, task in enumerate(tasks):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            try:
                scenario = base.scenario(task.overrides, label=f'sweep point {task.point}')
            except AuvEtcError as err:
                rows[i].update(error_type=type(err).__name__, error=str(err))
                continue
        if caught:
            rows[i]['warnings'] = '; '.join(str(w.message) for w in caught)
        rows[i]['trigger.actuator'] = scenario.actuator_trigger.kind
        rows[i]['trigger.communication'] = (scenario.communication_trigger.kind
                                            if scenario.is_formation else None)
        scenarios.append(scenario)
        index.append(i)
    for i, scenario, result in zip(index, scenarios, _call_engine(fn, scenarios)):
        if 'error' in result and isinstance(result['error'], dict):
            rows[i].update(error_type=str(result['error'].get('type')),
                           error=str(result['error'].get('message')))
        else:
            result = dict(result)
            # the run's own warnings (a follower's slot beyond its limits) join the
            # scenario's in the one column, a line each
            lines = [w for w in (rows[i]['warnings'],) if w] + list(result.pop('warnings', ()))
            rows[i].update(flatten(result))
            rows[i]['warnings'] = '; '.join(lines) if lines else None
            _fill_link_bytes(rows[i], scenario)
    return rows


#: Columns of the leader-velocity link's message count and bytes.
LINK_MESSAGES = 'communication.leader_velocity.messages'
LINK_BYTES = 'communication.leader_velocity.bytes'


def _fill_link_bytes(row: dict, scenario) -> None:
    """The link's bytes as the graph's bag counts them (an engine knows only the count):
    messages x the CDR size of one ``TwistStamped`` with the leader's frame id, which does
    not depend on the values (84 bytes for ``leader/base_link``)."""
    if row.get(LINK_BYTES) is not None or row.get(LINK_MESSAGES) is None:
        return
    from auv_sim.bags import cdr

    size = len(cdr.Vector6StampedEncoder(f'{scenario.leader.name}/base_link').pack(
        0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    row[LINK_BYTES] = int(row[LINK_MESSAGES]) * size


# ----------------------------------------------------------------------------- executors

class InProcess:
    """Batches run here, one at a time, in submission order (``--workers 1``)."""

    workers = 1

    def __init__(self):
        self._queue: list = []

    def submit(self, key, base, tasks, engine) -> None:
        self._queue.append((key, base, tasks, engine))

    def next_done(self):
        key, base, tasks, engine = self._queue.pop(0)
        return key, run_tasks(base, tasks, engine)

    def close(self, *, abort: bool = False) -> None:
        self._queue.clear()


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: the parent decides (writes what finished,
    # then terminates the pool), a worker must not die half-way through a batch on its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool:
    """Batches on ``workers`` spawned processes (a fresh interpreter each: no state forked
    from the parent, the same on every platform). A worker that dies (killed, out of
    memory) ends the study with :class:`concurrent.futures.process.BrokenProcessPool`
    instead of a wait for a batch that never comes."""

    def __init__(self, workers: int):
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self._pool = ProcessPoolExecutor(workers, initializer=_ignore_sigint,
                                         mp_context=multiprocessing.get_context('spawn'))
        self._done: queue.Queue = queue.Queue()

    def submit(self, key, base, tasks, engine) -> None:
        future = self._pool.submit(run_tasks, base, tasks, engine)
        future.add_done_callback(lambda f: self._done.put((key, f)))

    def next_done(self):
        while True:
            try:
                key, future = self._done.get(timeout=0.2)
                break
            except queue.Empty:
                continue
        return key, future.result()

    def close(self, *, abort: bool = False) -> None:
        if not abort:
            self._pool.shutdown(wait=True)
            return
        # Ctrl-C: the workers ignore SIGINT and would finish their batch first; the
        # parent has what finished, the rest is redone on resume
        processes = list((getattr(self._pool, '_processes', None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.terminate()
        for proc in processes:
            proc.join(timeout=5)


class DaskPool:
    """Batches on a Dask distributed cluster: ``address`` of a running scheduler, or
    ``'local'`` for a :class:`distributed.LocalCluster` of ``workers`` single-threaded
    processes. Workers need only this package installed (``run_tasks`` travels by name).

    The local cluster's scheduler, nannies, workers and dashboard listen on 127.0.0.1 only,
    and the dashboard's URL is printed once on stderr (``dashboard_link``). A scheduler given
    by address is the user's own: nothing about it changes."""

    #: Where the local cluster listens: Dask's dashboard has no authentication, so it must not
    #: be reachable from the network unless the user runs a scheduler of their own there.
    LOCAL_HOST = '127.0.0.1'

    def __init__(self, address: str, *, workers: int, processes: bool = True):
        from distributed import Client, LocalCluster, as_completed

        self._cluster = None
        if address == 'local':
            # host= sets the scheduler's, nannies' and workers' listeners (and the workers'
            # HTTP servers, which take their worker's host). The dashboard needs its own host:
            # ':PORT' alone means 0.0.0.0 to distributed. Port 0: any free one, as a fixed
            # 8787 may be taken (by another study's dashboard).
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                         processes=processes, host=self.LOCAL_HOST,
                                         dashboard_address=f'{self.LOCAL_HOST}:0',
                                         worker_dashboard_address=None)
            self._client = Client(self._cluster)
            link = self._cluster.dashboard_link
            if link:
                print(f'auv-etc sweep: Dask dashboard: {link}' + (
                    '' if importlib.util.find_spec('bokeh') else
                    ' (its plots need bokeh: pip install bokeh)'), file=sys.stderr, flush=True)
        else:
            self._client = Client(address)
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._completed = as_completed()
        self._keys: dict = {}

    def submit(self, key, base, tasks, engine) -> None:
        future = self._client.submit(run_tasks, base, tasks, engine, pure=False)
        self._keys[future.key] = key
        self._completed.add(future)

    def next_done(self):
        future = next(self._completed)
        rows = future.result()
        return self._keys.pop(future.key), rows

    def close(self, *, abort: bool = False) -> None:
        if abort:
            for future in list(self._completed.futures):
                future.cancel()
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def make_executor(*, workers: int | None = None, dask: str | None = None):
    """The executor for ``--workers`` / ``--dask`` (``workers`` default: all cores)."""
    n = workers or available_cores()
    if dask:
        return DaskPool(dask, workers=n)
    if n == 1:
        return InProcess()
    return LocalPool(n)


def batch_size_for(n_tasks: int, workers: int, engine_size: int) -> int:
    """Batches of at most the engine's size, at least ~4 per worker so that the workers
    stay busy to the end and the table grows steadily."""
    return max(1, min(engine_size, math.ceil(n_tasks / (4 * max(1, workers)))))
