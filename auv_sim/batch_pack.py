"""The batched engine's packing: scenarios into the compiled loop's arrays.

:func:`pack_call` turns the scenarios of one compiled call into the arguments of
:func:`auv_sim.batch_loop.simulate`: each run's parameter rows (:func:`pack_run`, every
constant taken from the scalar objects: :class:`.VehicleController`, the triggers,
:class:`.FollowerGuidance`, :class:`.VehicleParams`), the scalar engine's own generators
(:func:`sea_generators`), the acoustic links' loss uniforms and the output arrays
(:func:`outputs`, :func:`link_outputs`). The leader's reference is
:meth:`.ScheduledReference.at_raw` tabulated once per distinct reference
(:func:`reference_table`). :mod:`auv_sim.batch` runs the calls and reads the outputs.
"""
from __future__ import annotations

import numba
import numpy as np

from auv_control.controller import VehicleController
from auv_control.reference import ScheduledReference
from auv_formation.guidance import FollowerGuidance, tracker_history
from auv_control.current_observer import CurrentObserver
from auv_sim import batch_loop as loop
from auv_sim.model import VehicleParams
from auv_sim.scenario import Scenario, ScenarioError
from auv_sim.sea import sensors
from auv_sim.sea.channel import kernels as link_kernels
from auv_sim.sea.current import OceanCurrent

__all__ = ['BatchUnsupported', 'pack_call', 'pack_run', 'reference_key', 'reference_table',
           'table_doubles', 'is_acoustic', 'outputs', 'link_outputs', 'generators']


def pack_call(batch: list, keep: bool) -> tuple:
    """The arguments of :func:`auv_sim.batch_loop.simulate` for the runs ``batch``, but
    the reference table and the settle time.

    Parameters
    ----------
    batch : list of Scenario
        The runs of one call (one reference table: :func:`reference_key` equal).
    keep : bool
        Whether the event flags get a column a step.

    Returns
    -------
    tuple
        (ints (R, NI), flts (R, NF), x0 (R, V, 6), guid (R, V, NG), gens (typed list),
        fmap (R, V), u_tab (n_acoustic, n_u), outputs, link outputs), V the most
        vehicles of a run.
    """
    V = max(len(sc.vehicles) for sc in batch)
    N = max(sc.steps for sc in batch)
    packed = [pack_run(sc, V, 0) for sc in batch]
    ints = np.stack([p[0] for p in packed])
    flts = np.stack([p[1] for p in packed])
    x0 = np.stack([p[2] for p in packed])
    guid = np.stack([p[3] for p in packed])
    gens = []
    for j, sc in enumerate(batch):
        cur, noise = sea_generators(sc)
        ints[j, loop.I_CROW] = len(gens)
        ints[j, loop.I_NROW] = len(gens) + len(cur)
        gens += cur + noise
    # the acoustic links: followers in name order (the link's), loss uniforms of
    # default_rng(channel.seed) as AcousticLink draws them (w a frame, in order)
    fmap = np.zeros((len(batch), V), np.int64)
    acoustic = [j for j, sc in enumerate(batch) if is_acoustic(sc)]
    cap = max((int(ints[j, loop.I_LCAP]) for j in acoustic), default=0)
    u_tab = np.zeros((len(acoustic), max(
        (cap * loss_draws(batch[j]) for j in acoustic), default=0)))
    for arow, j in enumerate(acoustic):
        sc = batch[j]
        ints[j, loop.I_AROW] = arow
        names = [v.name for v in sc.vehicles]
        for sj, fname in enumerate(sorted(names[1:])):
            fmap[j, sj] = names.index(fname)
        n_u = int(ints[j, loop.I_LCAP]) * loss_draws(sc)
        u_tab[arow, :n_u] = np.random.default_rng(sc.channel.seed).random(n_u)
    return (ints, flts, x0, guid, generators(gens), fmap, u_tab,
            outputs(len(batch), V, N, keep), link_outputs(len(batch), V, len(acoustic), cap))


class BatchUnsupported(ScenarioError):
    """A scenario uses something the batched engine does not model (bad input: exit 2)."""


def outputs(n: int, V: int, N: int, keep: bool) -> tuple:
    """The output arrays of :func:`auv_sim.batch_loop.simulate` for n runs (initial
    values)."""
    o_ev = np.zeros((n, 2 * V, 4), np.int64)       # row 2 i + j: vehicle i, channel j
    o_ev[:, :, 1:] = -1                    # (count, last, min gap, max gap)
    o_com = np.zeros((n, 5), np.int64)
    o_com[:, 1:4] = -1
    o_sat = np.zeros((n, V, 2), np.int64)
    o_f = np.zeros((n, V, loop.NO))
    o_f[:, :, loop.O_LMAX] = -np.inf
    o_late = np.zeros(n, np.int64)
    o_div = np.full((n, 2), -1, np.int64)
    # without keep, no steps: the loop still takes each run's (empty) row
    ev_flags = np.zeros((n, V, 2, N + 1 if keep else 0), np.uint8)
    bc_flags = np.zeros((n, N + 1 if keep else 0), np.uint8)
    return o_ev, o_com, o_sat, o_f, o_late, o_div, ev_flags, bc_flags


def link_outputs(n: int, V: int, n_acoustic: int, cap: int) -> tuple:
    """The acoustic link's output arrays of :func:`~auv_sim.batch_loop.simulate` (n runs,
    n_acoustic of them on an acoustic link that sends at most cap frames)."""
    return (np.zeros((n_acoustic, V, cap, 2), np.int64), np.zeros((n, V), np.int64),
            np.zeros((n, link_kernels.LI_SIZE), np.int64), np.zeros((n, 3 * V), np.int64),
            np.zeros((n, V), np.int64), np.zeros(n))


def is_acoustic(sc: Scenario) -> bool:
    """Whether the run's leader velocity goes through the acoustic link (a formation)."""
    return sc.channel.kind != 'ideal' and len(sc.vehicles) > 1


def frame_bound(sc: Scenario) -> int:
    """At most how many frames the link of sc can send: one per offer (N + 1), and their
    starts are air_time apart (to TIME_EPS) within [0, t_N]; a margin of 3 for rounding and
    the compiled loop's check (two starts a step)."""
    air = sc.channel.air_time - link_kernels.TIME_EPS
    bound = sc.steps + 1
    if air > 0:
        bound = min(bound, int(sc.steps * float(sc.dt) / air) + 1)
    return bound + 3


def loss_draws(sc: Scenario) -> int:
    """Loss uniforms the link of sc draws a frame (``draws_per_frame``)."""
    return link_kernels.draws_per_frame(link_kernels.LOSS_CODES[sc.channel.loss.model],
                                   len(sc.followers))


def generators(gens) -> 'numba.typed.List':
    """A typed list of numpy Generators, as the compiled loop takes them."""
    out = numba.typed.List.empty_list(numba.typeof(np.random.default_rng(0)))
    for g in gens:
        out.append(g)
    return out


def sea_generators(sc: Scenario) -> tuple[list, list]:
    """The scalar engine's own generators of a run: the gauss_markov current's
    (:class:`.OceanCurrent`) and, per vehicle, its odometry and sonar streams
    (:meth:`.SensorNoise.for_vehicle`), fresh."""
    cur = [OceanCurrent(sc.current, sc.dt).rng] if sc.current.kind == 'gauss_markov' else []
    noise = []
    if sc.sensor_noise.enabled:
        for i in range(len(sc.vehicles)):
            sn = sensors.SensorNoise.for_vehicle(sc.sensor_noise, i)
            noise += [sn.rng, sn.sonar_rng]
    return cur, noise


def table_doubles(sc: Scenario) -> int:
    """Doubles (or int64) of the tables a run needs: the acoustic link's loss draws and
    deliveries (at most one a frame and follower)."""
    n = 0
    if is_acoustic(sc):
        n += frame_bound(sc) * (loss_draws(sc) + 2 * len(sc.vehicles))
    return n


def reference_key(sc: Scenario) -> tuple:
    """What makes two runs' reference tables the same."""
    # what ScheduledReference.from_scenario reads, and the steps tabulated
    return (sc.reference, float(sc.dt), float(sc.model.b), float(sc.model.c), sc.steps)


#: Reference tables kept (a worker's batches of one study share one).
_TABLES_KEPT = 4
_TABLES: dict = {}


def reference_table(sc: Scenario) -> np.ndarray:
    """The leader's (single AUV's) reference of every step, (1, N + 1, 9): the
    controller's own :meth:`.ScheduledReference.at_raw`, once per distinct reference."""
    key = reference_key(sc)
    try:
        table = _TABLES.get(key)
    except TypeError:                       # an unhashable config: no cache
        key, table = None, None
    if table is None:
        ref = ScheduledReference.from_scenario(sc)
        table = np.array([tuple(ref.at_raw(k)) for k in range(sc.steps + 1)],
                         dtype=float)[None]
        if key is not None:
            if len(_TABLES) >= _TABLES_KEPT:
                _TABLES.pop(next(iter(_TABLES)))
            _TABLES[key] = table
    return table


def pack_run(sc: Scenario, V: int, ref_index: int) -> tuple:
    """Parameter rows of one run, every constant taken from the scalar objects.

    Returns
    -------
    tuple
        (ints (NI,), flts (NF,), x0 (V, 6), guid (V, NG)): layouts ``I_*``, ``F_*``,
        ``NG`` of :mod:`auv_sim.batch_loop`; the generator rows and the acoustic row are
        :func:`pack_call`'s.
    """
    ctrls = [VehicleController(sc, v.name) for v in sc.vehicles]
    guids = [FollowerGuidance(sc, v.name) for v in sc.followers]
    params = VehicleParams.from_scenario(sc)
    act = ctrls[0].trigger
    ints = np.zeros(loop.NI, np.int64)
    flts = np.zeros(loop.NF)
    ints[loop.I_N], ints[loop.I_NV] = sc.steps, len(sc.vehicles)
    ints[loop.I_AK], ints[loop.I_AMIN] = loop.ACT_KINDS[act.kind], act.min_steps
    flts[loop.F_APER] = getattr(act, 'period_steps', 1.0)
    ints[loop.I_REF] = ref_index
    flts[loop.F_DT] = ctrls[0].dt
    flts[loop.F_A:loop.F_T2M + 1] = (params.a, params.b, params.c, params.d, params.kappa,
                             params.tau1_max, params.tau2_max)
    flts[loop.F_KH] = ctrls[0].k_h
    flts[loop.F_WG] = ctrls[0].omega_g
    flts[loop.F_PDT] = float(sc.dt)               # Plant.dt
    if act.kind in ('relative', 'dynamic'):
        flts[loop.F_AC:loop.F_AC + 4] = act.C + act.D
    if act.kind == 'dynamic':
        flts[loop.F_ADYN:loop.F_ADYN + 4] = (act.theta, act.a, act.b, act.eta0)
    consts = ctrls[0]._consts
    if any(c._consts != consts for c in ctrls):
        raise BatchUnsupported(f'{sc.name}: vehicles with different controller constants')
    flts[loop.F_CONSTS:loop.F_CONSTS + 20] = consts
    guid = np.zeros((V, loop.NG))
    if guids:
        from auv_formation.broadcaster import LeaderBroadcaster
        com = LeaderBroadcaster(sc).trigger
        ints[loop.I_CK], ints[loop.I_CMIN] = loop.COM_KINDS[com.kind], com.min_steps
        flts[loop.F_CPER] = getattr(com, 'period_steps', 1.0)
        if com.kind in ('joint', 'dynamic'):
            flts[loop.F_CA:loop.F_CA + 6] = com.C + com.D
        if com.kind == 'dynamic':
            flts[loop.F_CDYN:loop.F_CDYN + 4] = (com.theta, com.a, com.b, com.eta0)
        ints[loop.I_GUIDE] = loop.GUIDE_KINDS[guids[0].kind]
        ints[loop.I_CSIG] = loop.SIGNALS[sc.communication_trigger.signal]
        ints[loop.I_STATION] = sc.formation_goal is not None
        for i, g in enumerate(guids, start=1):
            guid[i] = (g.offset[0], g.offset[1], g.k_D1, g.k_D2, g.L2, g.b, g.c, g.dt,
                       g.sigma)
    nav = ctrls[0].navigation
    if nav is not None:
        nf = sc.navigation_filter
        ints[loop.I_NAV] = 1
        ints[loop.I_HIST] = tracker_history(sc)
        tr = guids[0] if guids else None
        flts[loop.F_NAV:loop.F_NAV + 22] = (
            nav.R + nav.q + (nf.initial_std,) + nav.coeffs
            + (tr._tracker_R + tr._tracker_q if tr is not None else (0.0,) * 6))
    if sc.current_compensation.kind != 'none':
        obs = CurrentObserver(sc.current_compensation, sc.model.a, sc.model.b, sc.model.c,
                              sc.limits.surge_force_limit, sc.dt)
        ints[loop.I_COMP] = loop.COMP_VEHICLES[sc.current_compensation.vehicles]
        flts[loop.F_OBS:loop.F_OBS + 10] = (obs.a, obs.b, obs.c, obs.tau1_max, obs.R,
                                            obs.q_nu, obs.q_c, obs.min_speed, obs.dt,
                                            sc.current_compensation.initial_std)
    if sc.current.kind == 'constant':
        ints[loop.I_CUR] = 1
        flts[loop.F_VC], flts[loop.F_BC] = OceanCurrent(sc.current, sc.dt).step()
    elif sc.current.kind == 'gauss_markov':
        ints[loop.I_CUR] = 2
        oc, cfg = OceanCurrent(sc.current, sc.dt), sc.current
        flts[loop.F_GM:loop.F_GM + 8] = (cfg.speed, cfg.direction, cfg.speed_std,
                                         cfg.direction_std, oc.a_speed, oc.a_direction,
                                         oc.q_speed, oc.q_direction)
    if is_acoustic(sc):
        ints[loop.I_CH] = 1
        ints[loop.I_LCAP] = frame_bound(sc)
        flts[loop.F_LC:loop.F_LC + link_kernels.LC_SIZE] = link_kernels.link_constants(sc.channel)
        flts[loop.F_ENC:loop.F_ENC + 9] = [x for fb in sc.channel.encoding.fields
                                   for x in (fb.min, fb.max, fb.resolution)]
    if sc.sensor_noise.enabled:
        ints[loop.I_NOISE] = 1
        noise = sensors.SensorNoise(sc.sensor_noise)
        flts[loop.F_ODO:loop.F_ODO + 6] = noise._odo
        flts[loop.F_SON:loop.F_SON + 3] = noise._son
        flts[loop.F_SON + 3] = noise._p
    x0 = np.zeros((V, 6))
    for i, v in enumerate(sc.vehicles):
        x0[i] = v.initial_state
    return ints, flts, x0, guid
