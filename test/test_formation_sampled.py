"""The free-running drivers of the follower guidance and the leader broadcaster
(FollowerGuidance.step_at, LeaderBroadcaster.step_at): on the step grid the lockstep ones
bit for bit; with jittered stamps, the redo equals the driver told each dt ahead (the
leader tracker's re-run over a broadcast's age too)."""
import numpy as np
import pytest

from auv_formation.broadcaster import LeaderBroadcaster
from auv_formation.guidance import FollowerGuidance
from auv_sim.engine.run import run_scenario
from auv_sim.measurement import measure, measure_pose
from auv_sim.scenario import load_scenario

OPTIONS = {
    'los': [],
    'ilos': ['formation.guidance=ilos'],
    'slot': ['formation.guidance=slot'],
    'tracker': ['navigation_filter.kind=ekf'],
    # the tracker re-run over each broadcast's age (its sample time is a step back)
    'sample age': ['navigation_filter.kind=ekf', 'navigation_filter.broadcast_age=sample'],
    'dynamic': ['communication_trigger.kind=dynamic', 'communication_trigger.theta=0.5'],
    'reference': ['communication_trigger.signal=reference'],
    'periodic': ['communication_trigger.kind=periodic'],
}
STEPS = 800


@pytest.fixture(scope='module', params=list(OPTIONS))
def run(request):
    sc = load_scenario('formation_etc', [*OPTIONS[request.param], f'duration={STEPS / 100}'])
    return sc, run_scenario(sc)


def _inputs(sc, rec):
    """Per step: the leader's measured state, follower_1's, the sonar pose."""
    lead = rec.vehicles['leader'].state
    fol = rec.vehicles['follower_1'].state
    return [(measure(lead[k]), measure(fol[k]), measure_pose(lead[k]))
            for k in range(STEPS)]


def _drive(sc, inputs, stamps=None, ahead=False):
    """Broadcaster and guidance over the inputs: lockstep (stamps None) or free."""
    free = stamps is not None
    b = LeaderBroadcaster(sc, sampled=free)
    g = FollowerGuidance(sc, 'follower_1', sampled=free)
    visible, sampled, out = (0.0, 0.0, 0.0), -1, []
    for k, (lead, own, sonar) in enumerate(inputs):
        if free:
            if ahead and k + 1 < len(stamps):
                # told the coming dt before the sample: never a redo
                dt = (stamps[k + 1] - stamps[k]) / 1e9
                b.advance_to(stamps[k])
                b.retime(dt)
                g.advance_to(stamps[k])
                g.dt = dt
            sent = b.step_at(stamps[k], lead)
            r = g.step_at(stamps[k], own, sonar, visible, sampled)
        else:
            sent = b.step(k, lead)
            r = g.step(k, own, sonar, visible, sampled)
        out.append((sent, r))
        if sent is not None:
            visible, sampled = sent, stamps[k] if free else k
    return b, g, out


def test_on_the_grid_equals_lockstep(run):
    sc, rec = run
    inputs = _inputs(sc, rec)
    _, _, lock = _drive(sc, inputs)
    b, _, free = _drive(sc, inputs, [k * 10_000_000 for k in range(STEPS)])
    assert free == lock
    # the reference signal is constant over these 8 s: its one broadcast at t = 0
    assert b.broadcasts > (0 if sc.communication_trigger.signal == 'reference' else 1)


def test_jittered_stamps_redo_exactly(run):
    sc, rec = run
    inputs = _inputs(sc, rec)
    rng = np.random.default_rng(3)
    gaps = rng.integers(3_000_000, 29_000_000, STEPS)
    stamps = [int(s) for s in np.cumsum(gaps) - gaps[0]]
    _, _, redone = _drive(sc, inputs, stamps)
    _, _, ahead = _drive(sc, inputs, stamps, ahead=True)
    assert redone[:-1] == ahead[:-1]
