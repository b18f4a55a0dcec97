"""In-process engine: runs a whole scenario deterministically, following docs/design.md.

Step k = 0..N (N = scenario.steps, t_k = k dt), in this order:

1. measurement: every vehicle's plant state x_k through :func:`auv_sim.measurement.measure`
   (psi round-tripped through the odometry quaternion); the followers' sonar sees the
   leader's measured pose;
2. leader broadcaster: communication trigger on the leader's measured (u, v, r); a
   broadcast sampled at k becomes visible to the followers at k + 1 (before the first one
   arrives they use (0, 0, 0));
3. follower guidance: slot, LOS, virtual structure from the sonar pose at k, the last
   broadcast visible at k and the follower's own measured state; its reference's psi_d is
   round-tripped through the quaternion the ``/<f>/reference`` topic carries;
4. controller of every vehicle (law, actuator trigger, auxiliary states -> k + 1);
5. plant: one RK4 step per vehicle holding sat(tau_hat_k) over [t_k, t_{k+1}); not at k = N.

The engine calls the very same core objects as the ROS nodes do, so the graph reproduces
it to the last bit.
"""
from __future__ import annotations

from itertools import chain
from operator import itemgetter
from typing import Callable

import numpy as np

from auv_control.controller import VehicleController
from auv_formation.broadcaster import LeaderBroadcaster
from auv_formation.guidance import FollowerGuidance
from auv_sim.measurement import roundtrip_yaw
from auv_sim.model import Plant, rk4_plant_step
from auv_sim.record import CHANNELS, FollowerLink, FormationRecord, RunRecord, VehicleRecord
from auv_sim.scenario import scenario_to_dict

#: How often (in steps) the progress callback is called.
PROGRESS_EVERY = 500
#: Steps converted to arrays at a time.
BLOCK = 128


def run_scenario(scenario, *, progress: Callable[[int, int], None] | None = None
                 ) -> RunRecord:
    """Run one scenario in-process.

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
    progress : callable(k, N), optional
        Called every :data:`PROGRESS_EVERY` steps and at k = N.

    Returns
    -------
    RunRecord
        N + 1 rows per vehicle (steps 0..N).
    """
    N = scenario.steps
    dt = scenario.dt
    names = [v.name for v in scenario.vehicles]
    followers = [v.name for v in scenario.followers]
    plant = Plant.from_scenario(scenario)
    controllers = [VehicleController(scenario, n) for n in names]
    formation = scenario.is_formation
    broadcaster = LeaderBroadcaster(scenario) if formation else None
    guidances = [FollowerGuidance(scenario, f) for f in followers]

    nv = len(names)
    n_rows = N + 1
    # Per vehicle and step, the objects the step produced anyway (no per-step tuple
    # building): the plant state x_k, the reference tracked (9 fields: Reference or the
    # follower's reference as received) and the controller's flat output
    # (tau1, tau2, tau1_hat, tau2_hat, event_u, event_r, x_e, y_e, psi_e).
    rec_state = [[None] * n_rows for _ in range(nv)]
    rec_ref = [[None] * n_rows for _ in range(nv)]
    rec_out = [[None] * n_rows for _ in range(nv)]
    rec_used = [None] * n_rows     # leader velocity visible at k (the same for every follower)
    received = []                 # step of each broadcast as received (same for every follower)
    broadcast_values = []

    # Plant: the arithmetic of Plant.step (saturate the held command, one RK4 step per
    # vehicle in scenario order) on a local list of states; written back at the end.
    p = plant.params
    a_, b_, c_, d_, kappa_ = p.a, p.b, p.c, p.d, p.kappa
    t1m, t2m = p.tau1_max, p.tau2_max
    pdt = plant.dt
    rk4 = rk4_plant_step
    states = [plant.states[n] for n in names]
    rt = roundtrip_yaw
    leader_at = controllers[0].reference.at_raw
    step_leader = controllers[0].step_raw
    rs0, rr0, ro0 = rec_state[0], rec_ref[0], rec_out[0]
    followers_loop = [(i, controllers[i].step_raw, guidances[i - 1].step_raw, rec_state[i],
                       rec_ref[i], rec_out[i]) for i in range(1, nv)]
    bstep = broadcaster.step if formation else None
    visible = (0.0, 0.0, 0.0)     # leader velocity the followers can use at this step
    vrange = range(nv)
    # Rows become arrays block by block while they are still in the cache (converting all
    # of them at the end reads ~10^6 tuples scattered over the heap: 3x slower).
    arr_state = [np.empty((n_rows, 6)) for _ in range(nv)]
    arr_pose = [np.empty((n_rows, 3)) for _ in range(nv)]
    arr_out = [np.empty((n_rows, 9)) for _ in range(nv)]
    arr_used = np.empty((n_rows, 3))
    pose = itemgetter(0, 1, 2)

    def to_arrays(k0: int, k1: int) -> None:
        # ... and are let go at once, also while in the cache.
        gone = [None] * (k1 - k0)
        for i in vrange:
            _fill(arr_state[i], rec_state[i], k0, k1, 6)
            _fill(arr_pose[i], map(pose, rec_ref[i][k0:k1]), k0, k1, 3)
            _fill(arr_out[i], rec_out[i], k0, k1, 9)
            rec_state[i][k0:k1] = rec_ref[i][k0:k1] = rec_out[i][k0:k1] = gone
        if formation:
            _fill(arr_used, rec_used, k0, k1, 3)
            rec_used[k0:k1] = gone

    for k in range(n_rows):
        # 1. measurement (odometry carries psi as a quaternion)
        s = states[0]
        ml = (s[0], s[1], rt(s[2]), s[3], s[4], s[5])
        rs0[k] = s
        if formation:
            # 2. broadcaster: sampled now, visible from k + 1
            sent = bstep(k, ml)
            sonar = (ml[0], ml[1], ml[2])
            rec_used[k] = visible
            # 3. guidance, 4. follower controllers (reference psi_d as the topic carries it)
            for i, ctrl_step, guid_step, rs, rr, ro in followers_loop:
                s = states[i]
                rs[k] = s
                mi = (s[0], s[1], rt(s[2]), s[3], s[4], s[5])
                r = guid_step(k, mi, sonar, visible)
                # the slot (112) is the reference's (x_fd, y_fd): read back from rec_ref
                ref = (r[0], r[1], rt(r[2]), r[3], r[4], r[5], r[6], r[7], r[8])
                rr[k] = ref
                ro[k] = ctrl_step(k, mi, ref)
            if sent is not None:
                broadcast_values.append(sent)
                if k < N:
                    received.append(k)
                visible = sent
        # 4. leader / single AUV controller, reference from the scenario
        ref = leader_at(k)
        rr0[k] = ref
        ro0[k] = step_leader(k, ml, ref)
        # 5. plant: sat(tau_hat_k) held over [t_k, t_{k+1})
        if k < N:
            for j in vrange:
                o = rec_out[j][k]
                t1, t2 = o[2], o[3]
                t1 = t1m if t1 > t1m else (-t1m if t1 < -t1m else t1)
                t2 = t2m if t2 > t2m else (-t2m if t2 < -t2m else t2)
                states[j] = rk4(states[j], t1, t2, pdt, a_, b_, c_, d_, kappa_)
            if k % BLOCK == BLOCK - 1:
                to_arrays(k + 1 - BLOCK, k + 1)
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(k, N)
        elif progress is not None:
            progress(k, N)
    for j, n in enumerate(names):
        plant.states[n] = states[j]
    plant.k += N

    to_arrays(N // BLOCK * BLOCK, n_rows)      # the rows after the last full block
    t = np.arange(n_rows, dtype=float) * dt
    refs = arr_pose
    vehicles = {}
    for i, (n, ctrl) in enumerate(zip(names, controllers)):
        trig = ctrl.trigger
        out = arr_out[i]
        vehicles[n] = VehicleRecord(
            name=n, t=t, state=arr_state[i],
            reference=refs[i],
            error=np.ascontiguousarray(out[:, 6:9]),
            tau_continuous=np.ascontiguousarray(out[:, 0:2]),
            tau_held=np.ascontiguousarray(out[:, 2:4]),
            events={ch: trig.event_steps(j) for j, ch in enumerate(CHANNELS)},
            actuator_trigger=trig.is_event_triggered)
    formation_record = None
    if formation:
        used = arr_used
        links = {f: FollowerLink(slot=np.ascontiguousarray(refs[j + 1][:, 0:2]),
                                 leader_velocity_used=used.copy(),
                                 received_steps=np.asarray(received, dtype=int))
                 for j, f in enumerate(followers)}
        formation_record = FormationRecord(
            broadcast_steps=broadcaster.trigger.event_steps(0),
            broadcast_values=np.array(broadcast_values, dtype=float).reshape(-1, 3),
            communication_trigger=broadcaster.trigger.is_event_triggered,
            followers=links)
    meta = {'engine': 'in-process', 'steps': N,
            'limits': {'surge_force_limit': float(scenario.limits.surge_force_limit),
                       'yaw_moment_limit': float(scenario.limits.yaw_moment_limit)},
            'scenario': scenario_to_dict(scenario), 'source': scenario.source}
    if scenario.reference.goal is not None:
        meta['goal'] = [float(g) for g in scenario.reference.goal]
    return RunRecord(scenario=scenario.name, dt=dt, duration=scenario.duration,
                     vehicles=vehicles, formation=formation_record, meta=meta)


def _fill(out: np.ndarray, rows, k0: int, k1: int, width: int) -> None:
    """``out[k0:k1] =`` rows k0..k1-1 of ``rows`` (a list, or an iterator over just those)."""
    if isinstance(rows, list):
        rows = rows[k0:k1]
    out[k0:k1] = np.fromiter(chain.from_iterable(rows), dtype=float,
                             count=(k1 - k0) * width).reshape(k1 - k0, width)
