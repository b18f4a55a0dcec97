"""The RunRecord of a run's steps 0..k_end from the recorder's arrays and the stages' lists."""
from __future__ import annotations

import numpy as np

from auv_sim.results.record import (CHANNELS, FollowerLink, FormationRecord, RunRecord,
                                    VehicleRecord, recorded_steps,
                                    slot_behind_true_leader, slot_from_pose)
from auv_sim.scenario import scenario_to_dict
from auv_sim.sea.channel import channel_record


def assemble_record(scenario, stages, recorder, k_end: int) -> RunRecord:
    """The record of steps 0..k_end (k_end < N: a diverged run's, arrays cut to the rows
    filled).

    Parameters
    ----------
    scenario : auv_sim.scenario.Scenario
    stages : auv_sim.engine.stages.Stages
        After the run: the controllers' and the broadcaster's events, the channel's lists,
        the current's rows, the sensors.
    recorder : auv_sim.engine.recorder.Recorder
        After the run: its arrays (``recorder.filled`` rows).
    k_end : int
        The last step computed.
    """
    N, dt, every = scenario.steps, scenario.dt, scenario.record_every
    arrays = (recorder.state, recorder.pose, recorder.out, recorder.used)
    if k_end < N:
        rows = recorder.filled
        arrays = ([a[:rows] for a in arrays[0]], [a[:rows] for a in arrays[1]],
                  [a[:rows] for a in arrays[2]], arrays[3][:rows])
    steps = recorded_steps(k_end, every)
    t = steps * dt if every > 1 else np.arange(k_end + 1, dtype=float) * dt
    upto = _upto(k_end, N)
    vehicles = {n: _vehicle_record(n, ctrl, t, steps, every, upto, arrays[0][i],
                                   arrays[1][i], arrays[2][i])
                for i, (n, ctrl) in enumerate(zip(stages.names, stages.controllers))}
    formation = None
    if stages.broadcaster is not None:
        formation = _formation_record(scenario, stages, k_end, steps, upto, *arrays)
    current = None
    if stages.ocean is not None:
        current = np.array(stages.current_rows, dtype=float).reshape(-1, 2)[steps]
    return RunRecord(scenario=scenario.name, dt=dt, duration=k_end * dt if k_end < N
                     else scenario.duration, vehicles=vehicles, formation=formation,
                     meta=_meta(scenario, stages, k_end), record_every=every,
                     step_stats=recorder.stats, current=current)


def _upto(k_end: int, N: int):
    """Event steps (a list) as an int array cut to steps <= k_end."""
    def upto(events):
        ev = np.asarray(events, dtype=int)
        return ev if k_end == N else ev[ev <= k_end]
    return upto


def _vehicle_record(name, ctrl, t, steps, every, upto, state, pose, out) -> VehicleRecord:
    """One vehicle's rows; ``out``: the controller's flat output per row, shape (rows, 9)."""
    trig = ctrl.trigger
    if every > 1 and not trig.is_event_triggered and trig.kind == 'continuous':
        events = {ch: steps.astype(int) for ch in CHANNELS}
    else:
        events = {ch: upto(trig.event_steps(j)) for j, ch in enumerate(CHANNELS)}
    return VehicleRecord(
        name=name, t=t, state=state, reference=pose,
        error=np.ascontiguousarray(out[:, 6:9]),
        tau_continuous=np.ascontiguousarray(out[:, 0:2]),
        tau_held=np.ascontiguousarray(out[:, 2:4]),
        events=events,
        actuator_trigger=trig.is_event_triggered)


def _formation_record(scenario, stages, k_end, steps, upto, state, pose, out, used
                      ) -> FormationRecord:
    """The broadcasts and every follower's link: slot, leader velocity used, receptions."""
    def slot_of(j):
        # noisy sensors: the true slot (the guidance's own is the follower's reference)
        if slot_behind_true_leader(scenario):
            return slot_from_pose(state[0], scenario.followers[j].offset)
        return np.ascontiguousarray(pose[j + 1][:, 0:2])

    broadcaster = stages.broadcaster
    bsteps = upto(broadcaster.trigger.event_steps(0))
    channel_counts = None
    links = {}
    if stages.link is None:
        for j, f in enumerate(stages.followers):
            links[f] = FollowerLink(
                slot=slot_of(j), leader_velocity_used=used.copy(),
                received_steps=upto(np.asarray(stages.received, dtype=int)))
    else:
        row_steps = steps if scenario.record_every > 1 else np.arange(k_end + 1)
        for j, f in enumerate(stages.followers):
            dl = np.array([d for d in stages.deliveries[f] if d[0] <= k_end],
                          dtype=int).reshape(-1, 2)
            changes = stages.held_changes[f]
            ch_steps = np.array([c[0] for c in changes], dtype=int)
            values = np.array([(0.0, 0.0, 0.0)] + [c[1] for c in changes], dtype=float)
            links[f] = FollowerLink(
                slot=slot_of(j),
                leader_velocity_used=values[np.searchsorted(ch_steps, row_steps,
                                                            side='right')],
                received_steps=np.ascontiguousarray(dl[:, 1]),
                delivery_steps=np.ascontiguousarray(dl[:, 0]))
        channel_counts = channel_record(stages.link.config,
                                        stages.link.counters(k_end * scenario.dt))
    return FormationRecord(
        channel=channel_counts,
        broadcast_steps=bsteps,
        broadcast_values=np.array(stages.broadcast_values[:bsteps.size],
                                  dtype=float).reshape(-1, 3),
        communication_trigger=broadcaster.trigger.is_event_triggered,
        followers=links)


def _meta(scenario, stages, k_end: int) -> dict:
    """The record's ``meta``: engine, steps, limits, the scenario; with the sea's extras."""
    meta = {'engine': 'in-process', 'steps': k_end,
            'limits': {'surge_force_limit': float(scenario.limits.surge_force_limit),
                       'yaw_moment_limit': float(scenario.limits.yaw_moment_limit)},
            'scenario': scenario_to_dict(scenario), 'source': scenario.source}
    if scenario.record_every > 1:
        meta['record_every'] = scenario.record_every
    if stages.sensors is not None:
        meta['sonar_dropouts'] = {f: stages.sensors[i].sonar_dropouts
                                  for i, f in enumerate(stages.followers, start=1)}
    if scenario.reference.goal is not None:
        meta['goal'] = [float(g) for g in scenario.reference.goal]
    return meta
