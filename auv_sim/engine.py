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
    # one flat row per vehicle and step: state(6) ref pose(3) error(3) tau_c(2) tau_held(2)
    rows = [[] for _ in range(nv)]
    nf = len(followers)
    rec_slot = [[] for _ in range(nf)]
    rec_used = [[] for _ in range(nf)]
    received = []                 # step of each broadcast as received (same for every follower)
    broadcast_values = []

    visible = (0.0, 0.0, 0.0)     # leader velocity the followers can use at this step
    states = plant.states
    tau_hat = {}
    follower_pairs = [(i, names[i], ctrl, guid, rows[i], rec_slot[i - 1], rec_used[i - 1])
                      for i, ctrl, guid in zip(range(1, nv), ctrl_followers, guidances)]
    leader_ref = ctrl_leader.reference
    leader_rows = rows[0]
    rt = roundtrip_yaw
    step_leader = ctrl_leader.step_raw
    plant_step = plant.step
    for k in range(N + 1):
        # 1. measurement (odometry carries psi as a quaternion)
        meas = []
        for n in names:
            s = states[n]
            meas.append((s[0], s[1], rt(s[2]), s[3], s[4], s[5]))
        if formation:
            ml = meas[0]
            # 2. broadcaster: sampled now, visible from k + 1
            sent = broadcaster.step(k, ml)
            sonar = (ml[0], ml[1], ml[2])
            # 3. guidance, 4. follower controllers (reference psi_d as the topic carries it)
            for i, n, ctrl, guid, row, slot_rows, used_rows in follower_pairs:
                mi = meas[i]
                g = guid.step(k, mi, sonar, visible)
                slot_rows.append(g.slot)
                used_rows.append(visible)
                r = g.reference
                ref = (r[0], r[1], rt(r[2])) + r[3:]     # Reference fields, as a plain tuple
                o = ctrl.step_raw(k, mi, ref)
                tau_hat[n] = (o[2], o[3])
                row.append(states[n] + (ref[0], ref[1], ref[2], o[6], o[7], o[8],
                                        o[0], o[1], o[2], o[3]))
            if sent is not None:
                broadcast_values.append(sent)
                if k < N:
                    received.append(k)
                visible = sent
        # 4. leader / single AUV controller, reference from the scenario
        ref = leader_ref.at(k)
        o = step_leader(k, meas[0], ref)
        tau_hat[leader] = (o[2], o[3])
        leader_rows.append(states[leader] + (ref[0], ref[1], ref[2], o[6], o[7], o[8],
                                             o[0], o[1], o[2], o[3]))
        # 5. plant
        if k < N:
            plant_step(tau_hat)
        if progress is not None and (k % PROGRESS_EVERY == 0 or k == N):
            progress(k, N)

    t = np.arange(N + 1, dtype=float) * dt
    vehicles = {}
    for i, (n, ctrl) in enumerate(zip(names, controllers)):
        trig = ctrl.trigger
        m = np.array(rows[i], dtype=float)
        vehicles[n] = VehicleRecord(
            name=n, t=t, state=m[:, 0:6], reference=m[:, 6:9], error=m[:, 9:12],
            tau_continuous=m[:, 12:14], tau_held=m[:, 14:16],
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
