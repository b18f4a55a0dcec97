"""Batched engine: many scenarios in one compiled loop, metrics only.

:func:`run_batch` runs a list of scenarios and returns, per scenario, the numbers of
:func:`auv_sim.results.summary.summarize` of the run the in-process engine
(:func:`auv_sim.engine.run.run_scenario`) would make of it, without any time series (a study
of 10^5 runs holds 10^5 small dicts), optionally with the event steps and final states.

Three modules, by concern: this one (the API, the calls, the results, compiling);
:mod:`auv_sim.batch_pack` (scenarios into the loop's arrays); :mod:`auv_sim.batch_loop`
(the compiled loop, one function a stage of doc/explanation/design.md's step: measure, broadcast and
link, guide, control and record, integrate).

How it stays the engine: the loop follows the engine's step order and its stages call
the very functions the engine and the ROS nodes call, compiled with numba:

- :func:`auv_control.kernels.control_step` and the trigger rules of
  :mod:`auv_control.kernels`;
- :func:`auv_formation.kernels.slot_and_los`,
  :func:`~auv_formation.kernels.ilos_heading`, :func:`~auv_formation.kernels.slot_reference`
  and :func:`~auv_formation.kernels.virtual_structure`;
- :func:`auv_sim.model.saturate` and :func:`auv_sim.model.rk4_plant_step`;
- :func:`auv_sim.measurement.roundtrip_yaw`;
- the summary's per-step equations of the chattering and the slot demand,
  :mod:`auv_sim.results.kernels` (the scalar summary applies them to a record's rows).

Every constant comes from the scalar objects themselves (:class:`.VehicleController`,
the triggers, :class:`.FollowerGuidance`, :class:`.VehicleParams`), and the leader's
reference is :meth:`.ScheduledReference.at_raw` tabulated once per distinct reference. numba
compiles with ``fastmath`` off (no reassociation, no FMA contraction) and calls the same
libm, so the states are the scalar engine's to the last bit and the event steps identical
(``test/test_batch.py`` checks every preset and random sweep points).

The compiled loop is cached on disk (numba ``cache=True``) with a freshness stamp that
covers every source file it compiles in (not only the loop's, numba's default), so an
edit of a kernel recompiles instead of running stale code. It compiles with numba's
pipeline plus copy propagation (``_pipeline``): the stages are inlined, and their
arrays must be the loop's own variables, not counted copies. First use in a fresh tree compiles
for a few seconds; later processes load the cache. The ROS nodes never import this
module (they run the kernels as Python).

Speed (``bench/bench_batch.py``): about 23-29 ms of one core a formation_etc-sized run
(3 vehicles, 40 000 steps, both triggers), some 40 times the scalar engine; the loop is
bound by the libm calls (sin, cos, tanh, atan, atan2: ~66 a step) that bit-exactness
forbids to vectorize or share. formation_etc_acoustic: about 34 ms a run (43x the scalar
engine), formation_etc_sea (acoustic link, current, mismatch, noisy sensors) about 83 ms
(36x): the noise makes the triggers fire at almost every step, and every vehicle-step draws
its sensors' normals.

The sea: ``plant_model``, ``current:`` (the plant steps with
:func:`auv_sim.model.rk4_plant_step_with_current`; a gauss_markov current's (V_c, beta_c)
from :func:`~auv_sim.sea.current.gauss_markov_update` and the draws of :class:`.OceanCurrent`'s
own generator) and ``sensor_noise:`` (every vehicle's odometry and every follower's sonar
drawn from the streams of :meth:`.SensorNoise.for_vehicle`, applied with
:func:`auv_sim.sea.sensors.perturb` and :func:`~auv_sim.sea.sensors.sonar_lost`). The compiled loop
draws from those very numpy Generators, step by step (numba's ``Generator`` support gives
numpy's numbers): no table of draws, so a run's memory does not grow with its steps.

The acoustic channel (``channel.kind: acoustic``): the link's timing, half-duplex queue
of one and losses are :mod:`auv_sim.sea.channel`'s own plain functions (``link_offer``,
``link_advance``, ``link_resolve``: those :class:`.AcousticLink` calls), compiled, on the
run's flat state; the loss uniforms those of ``default_rng(channel.seed)`` in frame order
(``draws_per_frame`` a frame), the quantisation ``dccl_index``/``dccl_value``. A run's
summary has the channel block of :func:`auv_sim.results.summary.channel_summary` itself (on the
link's counters through ``ch_link.link_counters``).

Refused (:class:`.BatchUnsupported`, raised before anything runs): any scenario field the
batch does not know (:data:`SUPPORTED_FIELDS`) that is not at its default, and trigger
kinds it does not know. Today every field of a scenario is modelled.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import sys
import threading
from typing import Sequence

# imported here, not on first use: without numba, importing this module fails, which is
# how a caller (auv_sim.study.runner's 'auto' engine) tells that the batch is not there
import numba
import numpy as np
from numba.extending import register_jitable

from auv_control import estimator_kernels as est_kernels
from auv_control import kernels as ctrl_kernels
from auv_formation import kernels as guid_kernels
from auv_sim import batch_loop as loop
from auv_sim import batch_pack as pack
from auv_sim import measurement, model
from auv_sim.batch_pack import BatchUnsupported
from auv_sim.sea import current, sensors
from auv_sim.sea.channel import encoding as ch_encoding
from auv_sim.sea.channel import kernels as link_kernels
from auv_sim.sea.channel import link as ch_link
from auv_sim.results import health
from auv_sim.results import kernels as res_kernels
from auv_sim.results.record import CHANNELS
from auv_sim.scenario import Scenario, ScenarioError, scenario_to_dict
from auv_sim.results.summary import FORMATION_SETTLE_TIME, event_stats

__all__ = ['BatchUnsupported', 'check_supported', 'compile_batch', 'run_batch',
           'SUPPORTED_FIELDS']

#: Scenario fields the batch models; any other field must be at its default.
SUPPORTED_FIELDS = frozenset({
    'name', 'dt', 'duration', 'model', 'limits', 'gains', 'reference', 'vehicles',
    'actuator_trigger', 'communication_trigger', 'los', 'description', 'source',
    'record_every', 'plant_model', 'raw', 'current', 'sensor_noise', 'channel', 'guidance',
    'current_compensation', 'navigation_filter', 'ilos'})

#: Runs per compiled call (bounds the per-call arrays; the event flags of
#: ``keep_events`` take (vehicles x 2 + 1) x (N + 1) bytes a run).
CHUNK = 256


#: The shared kernels the loop's stages call (each one, and every kernel it calls).
_KERNELS = (ctrl_kernels.wrap_angle, ctrl_kernels.h_decay, ctrl_kernels.g_transition,
            ctrl_kernels.control_step, ctrl_kernels.relative_fires,
            ctrl_kernels.joint_fires, ctrl_kernels.periodic_fires,
            ctrl_kernels.dynamic_slack, ctrl_kernels.dynamic_fires,
            ctrl_kernels.dynamic_eta, ctrl_kernels.joint_dynamic_fires,
            ctrl_kernels.virtual_sway, est_kernels.observer_prior,
            est_kernels.observer_update, est_kernels.observer_predict,
            est_kernels.water_state, est_kernels.water_reference,
            est_kernels.kalman_channel, est_kernels.nav_prior, est_kernels.nav_update,
            est_kernels.nav_jacobian,
            est_kernels.nav_mean, est_kernels.nav_covariance, est_kernels.tracker_prior,
            est_kernels.tracker_update,
            est_kernels.tracker_predict, est_kernels.tracker_velocity,
            est_kernels.tracker_record, est_kernels.tracker_replay,
            guid_kernels.slot_errors, guid_kernels.los_delta, guid_kernels.slot_and_los,
            guid_kernels.ilos_rate, guid_kernels.ilos_heading,
            guid_kernels.virtual_structure, guid_kernels.slot_reference, model.saturate,
            model.rk4_plant_step, model.body_velocity, model.world_velocity,
            model.rk4_plant_step_with_current,
            measurement.quaternion_from_yaw, measurement.yaw_from_quaternion,
            measurement.roundtrip_yaw, measurement.measure, current.gauss_markov_update,
            current.gauss_markov_current, sensors.perturb, sensors.sonar_lost,
            link_kernels.link_range, link_kernels.link_start, link_kernels.link_advance,
            link_kernels.link_offer, link_kernels.link_resolve,
            link_kernels.link_in_flight, link_kernels.link_busy_time,
            ch_encoding.dccl_index, ch_encoding.dccl_value, res_kernels.reachable,
            res_kernels.slot_speed_sq, res_kernels.demand_over, res_kernels.sign_change,
            res_kernels.variation)

#: Modules whose functions or constants the compiled loop contains: their sources make the
#: cache's freshness stamp. This module too: it packs the rows whose layout the loop reads.
_COMPILED_SOURCES = (sys.modules[__name__], loop, ctrl_kernels, est_kernels, guid_kernels,
                     model,
                     measurement, current, sensors, ch_encoding, link_kernels, res_kernels)
_COMPILED = None
_COMPILE_LOCK = threading.Lock()


def _sources_stamp() -> str:
    h = hashlib.sha256()
    for mod in _COMPILED_SOURCES:
        with open(mod.__file__, 'rb') as fh:
            h.update(fh.read())
    return h.hexdigest()


def _cached_dispatcher(py_func, **options):
    """``numba.njit(cache=True)`` whose cache is stale when any of
    :data:`_COMPILED_SOURCES` changes (numba's own stamp covers ``py_func``'s file only:
    an edited kernel would load the old machine code)."""
    disp = numba.njit(**options)(py_func)
    try:
        from numba.core import caching

        class _Stamped:
            def get_source_stamp(self):
                return _sources_stamp()

        locators = [type('Stamped' + cls.__name__, (_Stamped, cls), {})
                    for cls in (caching.UserProvidedCacheLocator,
                                caching.InTreeCacheLocator, caching.UserWideCacheLocator)]

        class _Impl(caching.CompileResultCacheImpl):
            _locator_classes = locators

        class _Cache(caching.FunctionCache):
            _impl_class = _Impl

        disp._cache = _Cache(py_func)
    except (ImportError, AttributeError, RuntimeError, OSError):
        pass            # no (trustworthy) cache: compile in every process
    return disp


def _pipeline():
    """numba's nopython pipeline, plus copy propagation once the stages are inlined.

    Inlining a stage binds each of its parameters to a copy of the caller's variable,
    and numba counts the references of every copy of an array (two atomic updates a
    stage and step: the loop ran at half speed). ``numba.core.ir_utils.simplify`` (copy
    propagation and dead-code elimination, what numba runs before its own parallel
    transforms) replaces the copies by the loop's variables. It renames variables only:
    the arithmetic, and so every bit of the result, is that of the stages as written.

    Returns
    -------
    type
        A ``numba.core.compiler.CompilerBase`` subclass, for ``pipeline_class``.
    """
    from numba.core import ir_utils
    from numba.core.compiler import CompilerBase, DefaultPassBuilder
    from numba.core.compiler_machinery import FunctionPass, register_pass
    from numba.core.typed_passes import InlineOverloads

    @register_pass(mutates_CFG=True, analysis_only=False)
    class CopyPropagation(FunctionPass):
        _name = 'auv_batch_copy_propagation'

        def __init__(self):
            FunctionPass.__init__(self)

        def run_pass(self, state):
            ir_utils.simplify(state.func_ir, state.typemap, state.calltypes, state.metadata)
            return True

    class Pipeline(CompilerBase):
        def define_pipelines(self):
            pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
            pm.add_pass_after(CopyPropagation, InlineOverloads)
            pm.finalize()
            return [pm]

    return Pipeline


def compile_batch():
    """Compile (or load from the cache) the batched loop; returns the compiled function.

    Called by :func:`run_batch` on first use; call it up front to take the compile time
    (a few seconds, once per source version) out of a timed section.
    """
    global _COMPILED
    with _COMPILE_LOCK:                    # a Dask worker may run batches in threads
        if _COMPILED is None:
            # the shared kernels become callable from compiled code (they stay plain
            # Python functions for every other caller); auv_sim.batch_loop registered
            # its stages on import
            for fn in _KERNELS:
                register_jitable(fn)
            sim = _cached_dispatcher(loop.simulate, error_model='numpy',
                                     pipeline_class=_pipeline())
            # compile (or load) now, under the lock, with the types run_batch passes
            _warm_up(sim)
            _COMPILED = sim
    return _COMPILED


def _warm_up(sim) -> None:
    """Compile ``sim`` for the argument types :func:`run_batch` passes (no run)."""
    sim(np.zeros((0, loop.NI), np.int64), np.zeros((0, loop.NF)), np.zeros((0, 1, 6)),
        np.zeros((0, 1, loop.NG)), np.zeros((1, 1, 9)), pack.generators([]),
        np.zeros((0, 1), np.int64), np.zeros((0, 0)), 0.0, False,
        *pack.outputs(0, 1, 0, False), *pack.link_outputs(0, 1, 0, 0))


def check_supported(sc: Scenario, *, index: int = 0) -> None:
    """Raise :class:`.BatchUnsupported` when the batch cannot run ``sc`` exactly as the
    scalar engine would (a caller may then run it with the scalar engine instead).

    Parameters
    ----------
    sc : Scenario
    index : int
        Its position in the caller's list, for the message.
    """
    where = f'scenario {index} ({sc.name!r}, {sc.source or "no file"})'
    for fld in dataclasses.fields(sc):
        if fld.name in SUPPORTED_FIELDS:
            continue
        if fld.default is not dataclasses.MISSING:
            default = fld.default
        elif fld.default_factory is not dataclasses.MISSING:
            default = fld.default_factory()
        else:
            default = None
        value = getattr(sc, fld.name)
        if value != default:
            raise BatchUnsupported(
                f'{where}: key {fld.name!r} = {value!r}: the batched engine does not model '
                f'it yet (run it with auv_sim.engine.run_scenario or auv-etc sim)')
    for name, kinds in (('actuator_trigger', loop.ACT_KINDS),
                        ('communication_trigger', loop.COM_KINDS)):
        kind = getattr(sc, name).kind
        if kind not in kinds:
            raise BatchUnsupported(f'{where}: key {name}.kind = {kind!r}: must be one of '
                                   f'{sorted(kinds)}')
    if sc.vehicles[0].is_follower or (len(sc.vehicles) > 1 and not all(
            v.is_follower for v in sc.vehicles[1:])):
        raise BatchUnsupported(f'{where}: key vehicles: the first vehicle leads, every other '
                               f'one must be a follower_<i>, got '
                               f'{[v.name for v in sc.vehicles]}')


def run_batch(scenarios: Sequence[Scenario], *, keep_events: bool = False,
              final_states: bool = False, chunk: int = CHUNK) -> list[dict]:
    """Run scenarios with the batched engine; per scenario, its summary.

    Parameters
    ----------
    scenarios : sequence of auv_sim.scenario.Scenario
        Any mix of presets, vehicle counts, durations and steps; each is run as
        :func:`auv_sim.engine.run.run_scenario` would run it (any channel, current, plant
        model and sensor noise; see :class:`.BatchUnsupported` for what is refused).
    keep_events : bool
        Also return the event steps (``events``, ``broadcast_steps``); costs
        (vehicles x 2 + 1) x (N + 1) bytes a run while its chunk runs.
    final_states : bool
        Also return ``final_state``.
    chunk : int
        Runs per compiled call.

    Returns
    -------
    list of dict, one per scenario, in order
        The layout of :func:`auv_sim.results.summary.summarize` (``scenario``, ``dt``,
        ``duration``, ``steps``, ``vehicles`` {name: ``final_error`` [m, m, rad],
        ``final_distance_m``, ``max_abs_tau``, ``max_abs_tau_continuous``,
        ``saturated_fraction``, ``actuator_updates`` (event-triggered actuators:
        {``tau_u``/``tau_r``: ``count``, ``max_interval``, ``min_interval``, ``last_time``
        (s)}, ``chattering_after_150s``)}, ``formation`` {follower: ``final_error_m``,
        ``mean_error_m_after_150s``, ``max_error_m_after_150s``, ``broadcasts_received``,
        ``slot_demand``}, ``warnings``, ``communication``
        {``leader_velocity``: ``messages``, intervals (s), ``last_time``, ``triggered``,
        ``bytes`` (None), on an acoustic link ``channel`` (the block of
        :func:`auv_sim.results.summary.channel_summary`, exactly)}), the same numbers (counts and
        intervals exactly, the chattering, the slot demand and the warnings too; the mean
        is summed in another order: equal to about 1e-13 relative), plus on request:

        - ``final_state`` (``final_states``): {name: [x, y, psi, u, v, r]} at step N;
        - ``events`` (``keep_events``): {name: {channel: int array of steps}} (every
          vehicle, continuous ones too) and ``broadcast_steps`` (formations); on an
          acoustic link also ``deliveries`` {follower: {``delivery_steps``,
          ``sample_steps``}} (``FollowerLink.delivery_steps`` and ``received_steps``).

        A run that diverged is ``{'error': {'type': 'Diverged', 'message': ...},
        'diverged': {'vehicle', 'step', 'time'}}`` (the first step with a non-finite
        state, as :class:`auv_sim.engine.divergence.Diverged` has it), and no other metrics: the
        layout :mod:`auv_sim.study.runner` expects of an engine.

    Raises
    ------
    BatchUnsupported
        Before anything runs, naming the scenario and the key.
    """
    scenarios = list(scenarios)
    for i, sc in enumerate(scenarios):
        if not isinstance(sc, Scenario):
            raise ScenarioError(f'run_batch: scenario {i} is a {type(sc).__name__}, '
                                f'not a Scenario')
        check_supported(sc, index=i)
    if not scenarios:
        return []
    if not (isinstance(chunk, int) and chunk >= 1):
        raise ScenarioError(f'run_batch: chunk must be an int >= 1, got {chunk!r}')
    sim = compile_batch()
    # runs that share a reference share its table
    groups: dict = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(pack.reference_key(sc), []).append(i)
    results: list = [None] * len(scenarios)
    settle = FORMATION_SETTLE_TIME - 1e-9
    for members in groups.values():
        table = pack.reference_table(scenarios[members[0]])
        for idx in _calls(scenarios, members, chunk):
            batch = [scenarios[i] for i in idx]
            ints, flts, x0, guid, gens, fmap, u_tab, outs, louts = pack.pack_call(
                batch, keep_events)
            o_ev, o_com, o_sat, o_f, o_late, o_div, ev_flags, bc_flags = outs
            sim(ints, flts, x0, guid, table, gens, fmap, u_tab, settle, bool(keep_events),
                *outs, *louts)
            del gens, u_tab
            for j, i in enumerate(idx):
                results[i] = _result(scenarios[i], j, o_ev, o_com, o_sat, o_f, o_late,
                                     o_div, ev_flags if keep_events else None, bc_flags,
                                     final_states, louts, int(ints[j, loop.I_AROW]))
    return results


#: Doubles the acoustic links' tables of one compiled call may take (32 MB; a 400 s run
#: at 80 bps needs about 1,000, one whose frames are as short as a step 10 x (N + 1)).
TABLE_BUDGET = 1 << 22


def _calls(scenarios, members, chunk):
    """The runs ``members`` in calls of at most ``chunk`` runs whose tables fit
    :data:`TABLE_BUDGET` (a run over it alone)."""
    call, used = [], 0
    for i in members:
        need = pack.table_doubles(scenarios[i])
        if call and (len(call) >= chunk or used + need > TABLE_BUDGET):
            yield call
            call, used = [], 0
        call.append(i)
        used += need
    if call:
        yield call


#: Runs per call the study runner should hand :func:`run_batch` (its progress granularity:
#: about 2 s of one core).
run_batch.batch_size = 64


def _stats(o, dt: float) -> dict:
    """event_stats' dict from (count, last, min gap, max gap)."""
    count, last, gmin, gmax = (int(x) for x in o)
    # three steps with the same last step and extreme gaps give event_stats' very numbers
    steps = ([last - gmax - gmin, last - gmax, last] if count >= 2 else [last] * count)
    out = event_stats(np.array(steps, dtype=np.int64), dt)
    out['count'] = count
    return out


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _result(sc, j, o_ev, o_com, o_sat, o_f, o_late, o_div, ev_flags, bc_flags,
            final_states, louts, arow) -> dict:
    dt = float(sc.dt)
    names = [v.name for v in sc.vehicles]
    followers = [v.name for v in sc.followers]
    N = sc.steps
    k_bad, i_bad = int(o_div[j, 0]), int(o_div[j, 1])
    if k_bad >= 0:
        return {'error': {'type': 'Diverged', 'message':
                          f'the run diverged: vehicle {names[i_bad]!r}: its state became '
                          f'non-finite at step {k_bad} (t = {k_bad * dt:g} s)'},
                'diverged': {'vehicle': names[i_bad], 'step': k_bad, 'time': k_bad * dt}}
    out: dict = {'scenario': sc.name, 'dt': dt, 'duration': float(sc.duration), 'steps': N}
    of = o_f[j]
    rows = np.float64(N + 1)
    act_event = sc.actuator_trigger.kind != 'continuous'
    out['vehicles'] = {}
    states = {}
    for i, n in enumerate(names):
        x = of[i, loop.O_X:loop.O_X + 6]
        entry = {
            'final_error': [_f(v) for v in of[i, loop.O_EX:loop.O_EP + 1]],
            'final_distance_m': _f(np.hypot(x[0] - of[i, loop.O_XD], x[1] - of[i, loop.O_YD])),
            'max_abs_tau': [_f(of[i, loop.O_MT1]), _f(of[i, loop.O_MT2])],
            'max_abs_tau_continuous': [_f(of[i, loop.O_MC1]), _f(of[i, loop.O_MC2])],
            'saturated_fraction': [_f(o_sat[j, i, 0] / rows), _f(o_sat[j, i, 1] / rows)],
        }
        if act_event:
            entry['actuator_updates'] = {ch: _stats(o_ev[j, 2 * i + c], dt)
                                         for c, ch in enumerate(CHANNELS)}
        entry['chattering_after_150s'] = health.chattering_entry(
            int(o_late[j]), [int(of[i, loop.O_SC]), int(of[i, loop.O_SC + 1])],
            [of[i, loop.O_TV], of[i, loop.O_TV + 1]], dt)
        out['vehicles'][n] = entry
        states[n] = [float(v) for v in x]
    acoustic = pack.is_acoustic(sc)
    o_dl, o_ndl, o_link, o_lcnt, o_lfl, o_busy = louts
    # per follower on an acoustic link: (delivery steps, sample steps)
    dl = {n: (o_dl[arow, i, :o_ndl[j, i], 0].copy(), o_dl[arow, i, :o_ndl[j, i], 1].copy())
          for i, n in enumerate(followers, start=1)} if acoustic else None
    if followers:
        late = int(o_late[j])
        # the reachable values as the summary takes them (the loop's are the same floats)
        tree = scenario_to_dict(sc)
        demand = health.demand_setup(tree, followers)
        out['formation'] = {}
        for i, n in enumerate(followers, start=1):
            x = of[i, loop.O_X:loop.O_X + 6]
            out['formation'][n] = {
                'final_error_m': _f(np.hypot(x[0] - of[i, loop.O_SX], x[1] - of[i, loop.O_SY])),
                'mean_error_m_after_150s': _f(of[i, loop.O_LSUM] / late) if late else None,
                'max_error_m_after_150s': _f(of[i, loop.O_LMAX]) if late else None,
                'broadcasts_received': int(dl[n][0].size if acoustic else o_com[j, 4]),
                'slot_demand': None if demand is None else health.slot_demand_entry(
                    int(of[i, loop.O_DN]), of[i, loop.O_DS2], of[i, loop.O_DR], demand[1], dt),
            }
        link = _stats(o_com[j, :4], dt)
        out['communication'] = {'leader_velocity': {
            'messages': link['count'], 'max_interval': link['max_interval'],
            'min_interval': link['min_interval'], 'last_time': link['last_time'],
            'triggered': sc.communication_trigger.kind != 'continuous', 'bytes': None}}
        if acoustic:
            out['communication']['channel'] = _channel_summary(sc, j, dl, louts)
    out['warnings'] = health.demand_warnings(out.get('formation', {}))
    if final_states:
        out['final_state'] = states
    if ev_flags is not None:
        out['events'] = {n: {ch: np.flatnonzero(ev_flags[j, i, c, :N + 1])
                             for c, ch in enumerate(CHANNELS)} for i, n in enumerate(names)}
        if followers:
            out['broadcast_steps'] = np.flatnonzero(bc_flags[j, :N + 1])
        if acoustic:
            out['deliveries'] = {n: {'delivery_steps': d, 'sample_steps': s}
                                 for n, (d, s) in dl.items()}
    return out


def _channel_summary(sc, j, dl, louts) -> dict:
    """``communication.channel`` of the run: the link's counters through
    :func:`auv_sim.sea.channel.link.link_counters` and
    :func:`~auv_sim.sea.channel.link.channel_record`, then
    :func:`auv_sim.results.summary.channel_summary` itself on what it reads of a record."""
    from types import SimpleNamespace

    from auv_sim.results.summary import channel_summary

    _, _, o_link, o_lcnt, o_lfl, o_busy = louts
    names = sorted(v.name for v in sc.followers)
    counters = ch_link.link_counters(sc.channel, names, o_link[j], o_lcnt[j],
                                     o_lfl[j, :len(names)], float(o_busy[j]))
    links = {n: SimpleNamespace(delivery_steps=d, received_steps=s)
             for n, (d, s) in dl.items()}
    record = SimpleNamespace(
        formation=SimpleNamespace(channel=ch_link.channel_record(sc.channel, counters),
                                  followers=links),
        duration=float(sc.duration), steps=sc.steps, dt=float(sc.dt))
    return channel_summary(record)
