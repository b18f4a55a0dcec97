"""In-process engine: design.md semantics and the reproduction of the thesis's numbers."""
import numpy as np
import pytest

from auv_sim.engine import run_scenario
from auv_sim.measurement import measure
from auv_sim.scenario import load_scenario

#: NOTES.md "Results the thesis reports"; our counts must land within 30 % at dt = 0.01 s.
TOL = 0.30


@pytest.fixture(scope='module')
def runs():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = (load_scenario(name), run_scenario(load_scenario(name)))
        return cache[name]
    return get


def intervals(steps, dt):
    return np.diff(np.asarray(steps)) * dt


@pytest.mark.parametrize('channel,thesis', [('tau_u', 5181), ('tau_r', 6129)])
def test_stabilization_etc_counts(runs, channel, thesis):
    sc, rec = runs('stabilize_etc')
    assert sc.dt == 0.01
    n = len(rec.vehicles['auv'].events[channel])
    assert abs(n - thesis) <= TOL * thesis, f'{channel}: {n} vs thesis {thesis}'


@pytest.mark.parametrize('channel,thesis', [
    ('tau_u', 774),
    # Why -35 %: tau_r events are set by the initial transient (0-50 s: ~150 of ~294; the
    # circle gives ~6 per 25 s and the longest interval 12.9 s vs the thesis's 12.79 s), and
    # the transient depends on the reference start, which the thesis never states: starts
    # (0,0,0) / (0,0,0.7) / (15,15,0) / (-10,0,0) give 294 / 300 / 314 / 389 at dt 0.01.
    # Ruled out (no effect or wrong direction/magnitude): saturation before the trigger
    # (the tracking commands never reach the limits), m33 * tau2 in the trigger (D -> 0:
    # ~1660), relative threshold on |tau| instead of |tau_hat| (302), strict '>' (294),
    # one-sided Delta as (97) prints it (60), an rdot_d impulse at the 100 s switch (285),
    # psi wrapping (|psi - psi_d| <= 0.7 throughout), the auxiliary-state discretization
    # (counts flat in dt: 292 / 294 / 282 at 0.005 / 0.01 / 0.02).
    pytest.param('tau_r', 454, marks=pytest.mark.xfail(
        strict=True, reason='we count ~290 tau_r updates at every dt in 0.005-0.02 s '
                            '(-35 %); depends on the unstated reference start (see comment)')),
])
def test_tracking_etc_counts(runs, channel, thesis):
    sc, rec = runs('track_etc')
    n = len(rec.vehicles['auv'].events[channel])
    assert abs(n - thesis) <= TOL * thesis, f'{channel}: {n} vs thesis {thesis}'


def test_tracking_etc_longest_tau_r_interval_on_the_circle(runs):
    sc, rec = runs('track_etc')
    ev = rec.vehicles['auv'].events['tau_r']
    gaps = intervals(ev, sc.dt)
    i = int(np.argmax(gaps))
    assert abs(gaps[i] - 12.79) <= TOL * 12.79
    assert ev[i] * sc.dt > 100.0                    # "in the process of circular tracking"


def test_formation_etc_broadcasts(runs):
    sc, rec = runs('formation_etc')
    steps = rec.formation.broadcast_steps
    assert abs(len(steps) - 436) <= TOL * 436, len(steps)
    assert abs(steps[-1] * sc.dt - 107.0) <= TOL * 107.0
    assert abs(intervals(steps, sc.dt).max() - 55.98) <= TOL * 55.98


def test_tracking_converges(runs):
    sc, rec = runs('track')
    err = rec.vehicles['auv'].error[-1]
    assert np.all(np.abs(err[:2]) < 0.05) and abs(err[2]) < 0.05, err


@pytest.mark.parametrize('name', ['formation', 'formation_etc'])
def test_formation_leader_converges_and_followers_hold_slots(runs, name):
    sc, rec = runs(name)
    assert np.hypot(*rec.vehicles['leader'].error[-1, :2]) < 0.05
    for f, link in rec.formation.followers.items():
        v = rec.vehicles[f]
        dist = np.hypot(*(v.state[:, :2] - link.slot).T)
        assert dist[v.t > 150.0].max() < 1.0, f      # bounded small region (Fig. 17)


@pytest.mark.parametrize('name', ['stabilize', 'track', 'stabilize_etc', 'track_etc',
                                  'formation', 'formation_etc'])
def test_commands_inside_limits(runs, name):
    sc, rec = runs(name)
    lim = np.array([sc.limits.surge_force_limit, sc.limits.yaw_moment_limit])
    for n, v in rec.vehicles.items():
        assert v.state.shape == (sc.steps + 1, 6)
        assert np.all(np.isfinite(v.state))
        if n.startswith('follower_'):
            # the followers' start far from their slots: tau1 may ask for more than 6 for
            # a moment; the plant saturates it, and it must not stay saturated
            sat = np.abs(v.tau_held) > lim
            assert sat.mean(axis=0).max() < 0.01, sat.mean(axis=0)
        else:
            assert np.all(np.abs(v.tau_held) <= lim), np.abs(v.tau_held).max(axis=0)


def test_design_semantics(runs):
    sc, rec = runs('formation_etc')
    N = sc.steps
    steps = rec.formation.broadcast_steps
    assert steps[0] == 0
    values = rec.formation.broadcast_values
    for f, link in rec.formation.followers.items():
        used = link.leader_velocity_used
        assert used.shape == (N + 1, 3)
        np.testing.assert_array_equal(used[0], 0.0)     # nothing received yet at k = 0
        for j in (0, 1, len(steps) - 1):
            k = steps[j]
            if k + 1 <= N:
                np.testing.assert_array_equal(used[k + 1], values[j])  # visible from k + 1
        np.testing.assert_array_equal(link.received_steps, steps[steps < N])
    # broadcast values are the leader's measured velocity at the sampled step
    leader = rec.vehicles['leader']
    np.testing.assert_array_equal(values, leader.state[steps, 3:6])
    # controllers: events at k = 0, every step without actuator ETC
    for v in rec.vehicles.values():
        for ev in v.events.values():
            assert ev[0] == 0 and len(ev) == N + 1


def test_held_commands_and_events_agree(runs):
    sc, rec = runs('track_etc')
    v = rec.vehicles['auv']
    for i, ch in enumerate(('tau_u', 'tau_r')):
        ev = v.events[ch]
        changed = np.zeros(sc.steps + 1, bool)
        changed[ev] = True
        np.testing.assert_array_equal(v.tau_held[ev, i], v.tau_continuous[ev, i])
        held_rows = ~changed
        held_rows[0] = False
        col = v.tau_held[:, i]
        np.testing.assert_array_equal(col[1:][held_rows[1:]], col[:-1][held_rows[1:]])


def test_deterministic_and_progress():
    sc = load_scenario('formation_etc', ['duration=5.0'])
    calls = []
    a = run_scenario(sc, progress=lambda k, n: calls.append((k, n)))
    b = run_scenario(sc)
    assert calls[0] == (0, 500) and calls[-1] == (500, 500)
    for n in a.vehicles:
        np.testing.assert_array_equal(a.vehicles[n].state, b.vehicles[n].state)
        np.testing.assert_array_equal(a.vehicles[n].tau_held, b.vehicles[n].tau_held)


def test_first_row_is_initial_state_and_measured_error():
    sc = load_scenario('stabilize', ['duration=0.02'])
    rec = run_scenario(sc)
    v = rec.vehicles['auv']
    assert v.state.shape == (3, 6)
    np.testing.assert_array_equal(v.state[0], sc.vehicles[0].initial_state)
    m = measure(v.state[0])
    gx, gy, gp = sc.reference.goal
    import math
    c, s = math.cos(m[2]), math.sin(m[2])
    np.testing.assert_allclose(v.error[0], [c * (m[0] - gx) + s * (m[1] - gy),
                                            -s * (m[0] - gx) + c * (m[1] - gy), m[2] - gp],
                               rtol=1e-14)
