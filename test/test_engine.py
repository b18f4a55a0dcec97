"""In-process engine: doc/explanation/design.md semantics and the reproduction of the
thesis's numbers."""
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


def test_tracking_etc_longest_tau_r_interval_is_on_the_circle(runs):
    sc, rec = runs('track_etc')
    ev = rec.vehicles['auv'].events['tau_r']
    i = int(np.argmax(intervals(ev, sc.dt)))
    assert ev[i] * sc.dt > 100.0                    # "in the process of circular tracking"


@pytest.mark.xfail(strict=True, reason=(
    'the longest tau_r interval is 16.88 s at dt 0.01 (+32 %), 14.1-16.9 s over dt '
    '0.005-0.02; with RK4 of (59) it was 12.9 s at dt 0.01 and 12.9-16.3 s over the same '
    'steps: the figure hangs on the last bit of any earlier event, not on how well (59) '
    'is integrated (issue 17: (59) is now stepped exactly)'))
def test_tracking_etc_longest_tau_r_interval_on_the_circle(runs):
    sc, rec = runs('track_etc')
    gaps = intervals(rec.vehicles['auv'].events['tau_r'], sc.dt)
    assert abs(gaps.max() - 12.79) <= TOL * 12.79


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


# -- record decimation (issue 8, point 4) ------------------------------------------------

def _assert_same_summary(got: dict, want: dict, path: str = '') -> None:
    """Counts and flags exactly, floats to the last few bits (the decimated run sums the
    late formation error block by block instead of over one array)."""
    assert type(got) is type(want), path
    if isinstance(want, dict):
        assert got.keys() == want.keys(), path
        for k in want:
            _assert_same_summary(got[k], want[k], f'{path}.{k}')
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_same_summary(g, w, f'{path}[{i}]')
    elif isinstance(want, float):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, err_msg=path)
    else:
        assert got == want, path


@pytest.mark.parametrize('preset', ['track_etc', 'formation_etc'])
@pytest.mark.parametrize('every', [3, 128, 1000])
def test_decimated_run_has_the_full_summary_and_the_kept_rows(preset, every):
    from auv_sim.results.summary import summarize

    # 200 s: the formation's window t >= 150 s is there; 20000 steps, not a multiple of 3
    full = run_scenario(load_scenario(preset, ['duration=200']))
    dec = run_scenario(load_scenario(preset, ['duration=200', f'record_every={every}']))
    assert full.step_stats is None and dec.step_stats is not None
    _assert_same_summary(summarize(dec), summarize(full))
    steps = dec.row_steps
    want = np.unique(np.r_[np.arange(0, 20001, every), 20000])
    np.testing.assert_array_equal(steps, want)
    for name, v in dec.vehicles.items():
        fv = full.vehicles[name]
        np.testing.assert_array_equal(v.t, fv.t[steps])
        for field in ('state', 'reference', 'error', 'tau_continuous', 'tau_held'):
            np.testing.assert_array_equal(getattr(v, field), getattr(fv, field)[steps])
        for ch in v.events:
            # event-triggered: every event kept; without a trigger (an event at every step)
            # the events of the kept rows
            want_events = fv.events[ch] if v.actuator_trigger else steps
            np.testing.assert_array_equal(v.events[ch], want_events)
    if full.formation is not None:
        np.testing.assert_array_equal(dec.formation.broadcast_steps,
                                      full.formation.broadcast_steps)
        for f, link in dec.formation.followers.items():
            np.testing.assert_array_equal(link.slot, full.formation.followers[f].slot[steps])


def test_record_every_one_is_the_plain_run():
    sc = load_scenario('formation_etc', ['duration=20'])
    a = run_scenario(sc)
    b = run_scenario(load_scenario('formation_etc', ['duration=20', 'record_every=1']))
    assert a.vehicles['leader'].t.size == 2001 and a.record_every == 1
    for n in a.vehicles:
        np.testing.assert_array_equal(a.vehicles[n].state, b.vehicles[n].state)


# VmHWM, not ru_maxrss: getrusage(2) keeps ru_maxrss across execve (the forked pytest's)
_RSS = '''
import sys
from auv_sim.engine import estimate_run_bytes, run_scenario
from auv_sim.scenario import load_scenario
from auv_sim.results.summary import summarize
def status(key):
    text = open('/proc/self/status').read()
    return int(text.split(key + ':')[1].split()[0]) * 1024
sc = load_scenario(sys.argv[1], sys.argv[2:])
before = status('VmHWM')
summarize(run_scenario(sc))
print(status('VmHWM') - before, estimate_run_bytes(sc))
'''


@pytest.mark.parametrize('overrides,low,high', [
    # the continuous controller keeps an event per step and channel: the costliest layout
    (['dt=0.002', 'duration=200'], 0.67, 1.5),
    # decimated: a few hundred kB of rows, the estimate's fixed MB dominates
    (['dt=0.002', 'duration=200', 'record_every=100'], 0.0, 4.0),
])
def test_memory_estimate_against_the_peak_rss_of_a_run(overrides, low, high):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', _RSS, 'track', *overrides],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    grown, estimate = map(int, out.split())
    assert low * estimate <= grown <= high * estimate, (grown, estimate)


def test_check_memory_refuses_and_names_a_record_every_that_fits():
    from auv_sim.engine import RecordTooLarge, check_memory, estimate_run_bytes

    sc = load_scenario('formation_etc', ['dt=0.001', 'duration=4000'])   # 4 M steps
    need = estimate_run_bytes(sc)
    assert check_memory(sc, available=2 * need) == need
    with pytest.raises(RecordTooLarge) as info:
        check_memory(sc, available=need)          # half of it is the budget
    text = str(info.value)
    assert '4000000 steps' in text and f'{need / 1e6:.0f} MB' in text
    n = int(text.split('--record-every ')[1].split()[0])
    assert estimate_run_bytes(sc, record_every=n) <= need / 2
    assert estimate_run_bytes(sc, record_every=n - 1) > need / 2 or n == 2


# -- diverged runs (issue 8, point 5) ------------------------------------------------------

def _step_by_hand(sc):
    """Single AUV stepped with the controller and the model directly: (states x_0..x_m,
    m), m the first step whose state is non-finite or whose arithmetic raised."""
    import math

    from auv_control.controller import VehicleController
    from auv_sim.model import Plant, rk4_plant_step

    ctrl = VehicleController(sc, 'auv')
    plant = Plant.from_scenario(sc)
    p = plant.params
    x = tuple(sc.vehicles[0].initial_state)
    states = []
    for k in range(sc.steps + 1):
        if not all(math.isfinite(c) for c in x):
            return states, k
        states.append(x)
        try:
            out = ctrl.step_raw(k, measure(x), ctrl.reference.at_raw(k))
            t1 = min(max(out[2], -p.tau1_max), p.tau1_max)
            t2 = min(max(out[3], -p.tau2_max), p.tau2_max)
            x = rk4_plant_step(x, t1, t2, plant.dt, p.a, p.b, p.c, p.d, p.kappa)
        except (ValueError, OverflowError):
            return states, k
    return states, None


@pytest.mark.parametrize('overrides,expected_step', [
    # tau1(0) = sat(1e308 * ...) = 1e308: the RK4 sum k1 + 2 k2 + 2 k3 + k4 of u overflows,
    # u_1 = inf: the state of step 1 is the first non-finite one
    (['gains.k_u=1e308', 'limits.surge_force_limit=1e308'], 1),
    # RK4 unstable at dt = 2 s (|R(-b dt)| > 1 for the sway damping b = 0.561)
    (['dt=2', 'duration=2000'], None),
])
def test_diverged_run_names_the_first_non_finite_step(overrides, expected_step):
    from auv_sim.engine import Diverged

    sc = load_scenario('track', overrides)
    states, step = _step_by_hand(sc)
    assert step is not None
    if expected_step is not None:
        assert step == expected_step
    with pytest.raises(Diverged) as info:
        run_scenario(sc)
    err = info.value
    assert (err.vehicle, err.step) == ('auv', step)
    assert err.time == pytest.approx(step * sc.dt)
    assert "vehicle 'auv'" in str(err) and f'at step {step} ' in str(err)
    rec = err.record.vehicles['auv']
    # what was computed so far: the finite rows, as stepped by hand
    np.testing.assert_array_equal(rec.state, np.array(states)[:len(rec.state)])
    assert len(rec.state) >= step


def test_diverged_decimated_run_ends_on_the_same_step():
    from auv_sim.engine import Diverged

    # the plant's RK4 step is unstable at dt = 1.6 s: a follower's state turns non-finite
    # at step 7 (the step's exact (59) is not what fails: dt = 0.3 s runs now)
    over = ['dt=1.6', 'duration=3000']
    errs = {}
    for every in (1, 7):
        with pytest.raises(Diverged) as info:
            run_scenario(load_scenario('formation_etc', over + [f'record_every={every}']))
        errs[every] = info.value
    a, b = errs[1], errs[7]
    assert (a.vehicle, a.step) == (b.vehicle, b.step)
    assert a.vehicle.startswith('follower_')
    for n, v in b.record.vehicles.items():
        np.testing.assert_array_equal(v.state[-1], a.record.vehicles[n].state[-1])
        np.testing.assert_array_equal(v.t[-1], a.record.vehicles[n].t[-1])
    assert b.record.row_steps[-1] == a.record.steps


# -- issue 17: the options beyond the thesis, against the thesis's law (README "Beyond") ---
def _after(v, t0):
    """Sign changes of (tau1, tau2), actuator updates, after t0 (the summary's kernels)."""
    from auv_sim.results import kernels

    m = v.t >= t0 - 1e-9
    c = v.tau_continuous[m]
    changes = kernels.sign_change(c[:-1], c[1:]).sum(axis=0)
    updates = [int((np.asarray(v.events[ch]) * (v.t[1] - v.t[0]) >= t0 - 1e-9).sum())
               for ch in ('tau_u', 'tau_r')]
    return changes, np.array(updates)


def test_smooth_stabilization_halves_the_chattering_without_larger_errors(runs):
    """Issue 17, point 5's goal: after 200 s at most half the sign changes and half the
    updates of stabilize_etc, final position and heading errors no larger."""
    _, thesis = runs('stabilize_etc')
    _, smooth = runs('stabilize_smooth_etc')
    a, b = thesis.vehicles['auv'], smooth.vehicles['auv']
    (ca, ua), (cb, ub) = _after(a, 200.0), _after(b, 200.0)
    assert (cb <= ca / 2).all(), (cb, ca)
    assert (ub <= ua / 2).all(), (ub, ua)
    ea, eb = a.error[-1], b.error[-1]
    assert np.hypot(*eb[:2]) <= np.hypot(*ea[:2]) and abs(eb[2]) <= abs(ea[2])


def _slot_errors(rec):
    t = rec.vehicles['leader'].t
    out = []
    for f, link in rec.formation.followers.items():
        d = np.hypot(*(rec.vehicles[f].state[:, :2] - link.slot).T)
        out.append(d[t >= 150.0].mean())
    return np.array(out)


def test_slot_guidance_with_the_reference_signal_beats_los_on_formation_etc(runs):
    _, los = runs('formation_etc')
    slot = run_scenario(load_scenario('formation_etc', [
        'formation.guidance=slot', 'communication_trigger.signal=reference']))
    assert (_slot_errors(slot) < _slot_errors(los)).all()
    assert len(slot.formation.broadcast_steps) < len(los.formation.broadcast_steps) / 50


def test_formation_stabilize_holds_its_stations_within_0_3_m_on_one_broadcast(runs):
    from auv_sim.results.summary import summarize

    sc, rec = runs('formation_stabilize')
    assert rec.formation.broadcast_steps.tolist() == [0]
    s = summarize(rec)
    for f, entry in s['formation'].items():
        assert entry['final_error_m'] < 0.3 and entry['mean_error_m_after_150s'] < 0.3, f
    # the record's slot is the station, fixed: the goal plus the rotated offset; a fixed
    # slot demands nothing of its follower
    np.testing.assert_allclose(rec.formation.followers['follower_1'].slot[-1],
                               (28.009215, 13.214959), atol=1e-6)
    assert all(entry['slot_demand'] is None for entry in s['formation'].values())


def test_another_stopping_formation_holds_its_stations_within_0_3_m():
    """Three followers, another goal and other offsets and starts than the preset's."""
    from auv_sim.results.summary import summarize

    sc = load_scenario('formation_stabilize', [
        'reference.goal=[-20.0, 40.0, 2.0]',
        'vehicles.leader.initial_state=[0.0, 0.0, 1.0, 0, 0, 0]',
        'vehicles.follower_1={initial_state: [-5.0, -3.0, 1.2, 0, 0, 0], offset: [-6.0, 0.0]}',
        'vehicles.follower_2={initial_state: [4.0, -6.0, 0.5, 0, 0, 0], offset: [-4.0, -6.0]}',
        'vehicles.follower_3={initial_state: [-3.0, 5.0, 2.0, 0, 0, 0], offset: [-4.0, 6.0]}'])
    s = summarize(run_scenario(sc))
    assert len(s['formation']) == 3
    for f, entry in s['formation'].items():
        assert entry['final_error_m'] < 0.3 and entry['mean_error_m_after_150s'] < 0.3, f
    assert s['communication']['leader_velocity']['messages'] <= 600