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

from typing import Callable

import numpy as np

from auv_control.controller import VehicleController
from auv_formation.broadcaster import LeaderBroadcaster
from auv_formation.guidance import FollowerGuidance
from auv_sim.measurement import roundtrip_yaw
from auv_sim.model import Plant
from auv_sim.record import CHANNELS, FollowerLink, FormationRecord, RunRecord, VehicleRecord

#: How often (in steps) the progress callback is called.
PROGRESS_EVERY = 500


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
    leader = scenario.leader.name
    followers = [v.name for v in scenario.followers]
    plant = Plant.from_scenario(scenario)
    controllers = [VehicleController(scenario, n) for n in names]
    ctrl_leader = controllers[0]
    ctrl_followers = controllers[1:]
    formation = scenario.is_formation
    broadcaster = LeaderBroadcaster(scenario) if formation else None
    guidances = [FollowerGuidance(scenario, f) for f in followers]

    nv = len(names)
    rec_state = [[] for _ in range(nv)]
    rec_ref = [[] for _ in range(nv)]
    rec_err = [[] for _ in range(nv)]
    rec_tc = [[] for _ in range(nv)]
    rec_th = [[] for _ in range(nv)]
    nf = len(followers)
    rec_slot = [[] for _ in range(nf)]
    rec_used = [[] for _ in range(nf)]
    received = []                 # step of each broadcast as received (same for every follower)
    broadcast_values = []

    visible = (0.0, 0.0, 0.0)     # leader velocity the followers can use at this step
    states = plant.states
    tau_hat = {}
    order = list(zip(names, controllers))
    follower_pairs = list(zip(range(1, nv), ctrl_followers, guidances))
    rt = roundtrip_yaw
    for k in range(N + 1):
        # 1. measurement (odometry carries psi as a quaternion)
        meas = []
        for n in names:
            s = states[n]
            meas.append((s[0], s[1], rt(s[2]), s[3], s[4], s[5]))
        for i, n in enumerate(names):
            rec_state[i].append(states[n])
        if formation:
            ml = meas[0]
            # 2. broadcaster: sampled now, visible from k + 1
            sent = broadcaster.step(k, ml)
            sonar = (ml[0], ml[1], ml[2])
            # 3. guidance, 4. follower controllers
            for j, (i, ctrl, guid) in enumerate(follower_pairs):
                g = guid.step(k, meas[i], sonar, visible)
                rec_slot[j].append(g.slot)
                rec_used[j].append(visible)
                ref = g.reference
                ref = ref._replace(psi_d=rt(ref.psi_d))
                out = ctrl.step(k, meas[i], ref)
                tau_hat[names[i]] = out.tau_held
                rec_ref[i].append(out.reference_pose)
                rec_err[i].append(out.error)
                rec_tc[i].append(out.tau_continuous)
                rec_th[i].append(out.tau_held)
            if sent is not None:
                broadcast_values.append(sent)
                if k < N:
                    received.append(k)
                visible = sent
        out = ctrl_leader.step(k, meas[0])
        tau_hat[leader] = out.tau_held
        rec_ref[0].append(out.reference_pose)
        rec_err[0].append(out.error)
        rec_tc[0].append(out.tau_continuous)
        rec_th[0].append(out.tau_held)
        # 5. plant
        if k < N:
            plant.step(tau_hat)
        if progress is not None and (k % PROGRESS_EVERY == 0 or k == N):
            progress(k, N)

    t = np.arange(N + 1, dtype=float) * dt
    vehicles = {}
    for i, (n, ctrl) in enumerate(order):
        trig = ctrl.trigger
        vehicles[n] = VehicleRecord(
            name=n, t=t,
            state=np.array(rec_state[i], dtype=float),
            reference=np.array(rec_ref[i], dtype=float),
            error=np.array(rec_err[i], dtype=float),
            tau_continuous=np.array(rec_tc[i], dtype=float),
            tau_held=np.array(rec_th[i], dtype=float),
            events={ch: trig.event_steps(j) for j, ch in enumerate(CHANNELS)},
            actuator_trigger=trig.is_event_triggered)
    formation_record = None
    if formation:
        links = {f: FollowerLink(slot=np.array(rec_slot[j], dtype=float),
                                 leader_velocity_used=np.array(rec_used[j], dtype=float),
                                 received_steps=np.asarray(received, dtype=int))
                 for j, f in enumerate(followers)}
        formation_record = FormationRecord(
            broadcast_steps=broadcaster.trigger.event_steps(0),
            broadcast_values=np.array(broadcast_values, dtype=float).reshape(-1, 3),
            communication_trigger=broadcaster.trigger.is_event_triggered,
            followers=links)
    return RunRecord(scenario=scenario.name, dt=dt, duration=scenario.duration,
                     vehicles=vehicles, formation=formation_record,
                     meta={'engine': 'in-process', 'steps': N})
