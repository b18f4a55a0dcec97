"""The navigation filter (auv_control.navigation) and the followers' tracker of the leader.

The kernels against matrix algebra written from their docstrings, the Jacobian against
finite differences of the plant's own right-hand side, the filter's consistency (NEES
within its chi-square bounds) on seeded runs of the model it assumes, and the issue-18
goal on formation_etc_sea with the actuator trigger on.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auv_control.controller import ControllerError, VehicleController
from auv_control.estimator_kernels import (NAV_SIZE, nav_covariance, nav_jacobian,
                                           nav_mean, nav_prior, nav_update, tracker_predict,
                                           tracker_prior, tracker_update)
from auv_control.kernels import wrap_angle
from auv_control.navigation import NavigationFilter
from auv_sim.model import (VehicleParams, model_rhs_with_current,
                           rk4_plant_step_with_current)
from auv_sim.scenario import load_scenario
from auv_sim.scenario.schema import ModelConfig, NavigationFilterConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_cli import EXE  # noqa: E402

MODEL = ModelConfig(a=0.179, b=0.561, c=0.604, d=0.126, kappa=-8.32e-4)
COEFFS = (MODEL.a, MODEL.b, MODEL.c, MODEL.d, MODEL.kappa)
PARAMS = VehicleParams.from_normalized(*COEFFS, (6.0, 3.0))


def _buffer(s, P):
    nav = [0.0] * NAV_SIZE
    nav[:8] = list(s)
    nav[8:72] = list(np.asarray(P).ravel())
    return nav


def _s_P(nav):
    return np.array(nav[:8]), np.array(nav[8:72]).reshape(8, 8)


def _random(gen):
    L = gen.normal(size=(8, 8))
    s = gen.normal(size=8) * [5, 5, 1, 1, 0.3, 0.1, 0.2, 0.2]
    s[2] = 0.5
    return s, L @ L.T / 8 + 0.05 * np.eye(8)


@pytest.mark.parametrize('m', range(6))
def test_one_channel_update_is_the_kalman_update(m):
    gen = np.random.default_rng(m)
    s, P = _random(gen)
    nav = _buffer(s, P)
    y, R = float(s[m] + gen.normal()), 0.04
    nav_update(nav, 0, m, y, R)
    H = np.zeros((1, 8))
    H[0, m] = 1.0
    S = H @ P @ H.T + R
    K = (P @ H.T / S).ravel()
    e = y - s[m]
    s1, P1 = _s_P(nav)
    expected = s + K * e
    np.testing.assert_allclose(s1, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P1, P - np.outer(K, K) * S, rtol=1e-12, atol=1e-12)


def test_the_heading_innovation_is_wrapped():
    nav = [0.0] * NAV_SIZE
    nav_prior(nav, 0, 0.5)
    nav[2] = 3.1
    nav[8 + 2 * 9] = 1.0                   # P_psi = 1
    nav_update(nav, 0, 2, -3.1, 1.0)       # 0.083 rad away across the cut, not 6.2
    assert nav[2] == pytest.approx(wrap_angle(3.1 + 0.5 * wrap_angle(-3.1 - 3.1)))
    assert abs(nav[2]) > 3.1


def test_the_jacobian_is_the_models():
    # F = I + dt A, A = d f / d s by central differences of the plant's own right-hand
    # side in a current (the current as a state: f's (c_x, c_y) rows are 0)
    gen = np.random.default_rng(3)
    dt = 0.01
    for _ in range(5):
        s, _ = _random(gen)
        tau = (0.7, -0.2)

        def f(z):
            V, beta = math.hypot(z[6], z[7]), math.atan2(z[7], z[6])
            return np.r_[model_rhs_with_current(0.0, z[:6], tau, PARAMS, (V, beta)), 0, 0]

        A = np.empty((8, 8))
        for j in range(8):
            h = 1e-6 * max(1.0, abs(s[j]))
            e = np.zeros(8)
            e[j] = h
            A[:, j] = (f(s + e) - f(s - e)) / (2 * h)
        nav = _buffer(s, np.eye(8))
        nav_jacobian(nav, 0, *COEFFS, dt)
        F = np.array(nav[72:136]).reshape(8, 8)
        np.testing.assert_allclose(F, np.eye(8) + dt * A, rtol=0, atol=1e-9)


def test_the_covariance_prediction_is_F_P_Ft_plus_Q():
    gen = np.random.default_rng(4)
    s, P = _random(gen)
    nav = _buffer(s, P)
    nav_jacobian(nav, 0, *COEFFS, 0.01)
    F = np.array(nav[72:136]).reshape(8, 8)
    q = (1e-3, 2e-3, 3e-4, 1e-5)
    nav_covariance(nav, 0, 0.01, *q)
    Q = 0.01 * np.diag([0, 0, 0, q[0], q[1], q[2], q[3], q[3]])
    np.testing.assert_allclose(_s_P(nav)[1], F @ P @ F.T + Q, rtol=1e-12, atol=1e-14)


def test_the_mean_prediction_is_the_plants_step():
    s = np.array([1.0, 2.0, 0.4, 1.0, -0.05, 0.02, 0.1, -0.15])
    nav = _buffer(s, np.eye(8))
    nav_mean(nav, 0, 9.0, -1.0, 6.0, 3.0, *COEFFS, 0.01)       # tau1 saturates at 6
    # the current as (V_c, beta_c) = (sqrt(c_x^2 + c_y^2), atan2(c_y, c_x))
    x = rk4_plant_step_with_current(tuple(s[:6].tolist()), 6.0, -1.0, 0.01, *COEFFS,
                                    math.sqrt(0.1 * 0.1 + 0.15 * 0.15),
                                    math.atan2(-0.15, 0.1))
    assert tuple(nav[:6]) == x and tuple(nav[6:8]) == (0.1, -0.15)


def _tracker(s, P):
    from auv_control.estimator_kernels import TRK_P, TRK_SIZE

    trk = [0.0] * TRK_SIZE
    trk[:5] = list(s)
    trk[TRK_P:TRK_P + 25] = P.ravel().tolist()
    return trk


def _unpack(trk):
    from auv_control.estimator_kernels import TRK_P

    return np.array(trk[:5]), np.array(trk[TRK_P:TRK_P + 25]).reshape(5, 5)


def test_the_tracker_is_a_kalman_filter():
    gen = np.random.default_rng(5)
    L = gen.normal(size=(5, 5))
    P = L @ L.T + 0.1 * np.eye(5)
    s = np.array([3.0, -2.0, 0.8, 0.05, -0.1])
    # update: the joint update with R diagonal, the sonar seeing (x, y, psi)
    trk = _tracker(s, P)
    y = np.array([3.2, -2.1, 0.75])
    H = np.eye(5)[:3]
    R = np.diag([0.25, 0.16, 0.0004])
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    tracker_update(trk, 0, *y, 0.25, 0.16, 0.0004)
    s1, P1 = _unpack(trk)
    np.testing.assert_allclose(s1, s + K @ (y - H @ s), rtol=1e-12)
    np.testing.assert_allclose(P1, P - K @ H @ P, rtol=1e-10, atol=1e-13)
    # prediction: Euler of the kinematics plus the drift, F P F^T + Q
    trk = _tracker(s, P)
    u, v, r, dt, q_xy, q_psi, q_b = 1.0, 0.1, 0.02, 0.01, 1e-4, 1e-6, 1e-5
    tracker_predict(trk, 0, u, v, r, dt, q_xy, q_psi, q_b)
    s2, P2 = _unpack(trk)
    c, sn = math.cos(0.8), math.sin(0.8)
    F = np.eye(5)
    F[0, 2], F[1, 2] = -dt * (u * sn + v * c), dt * (u * c - v * sn)
    F[0, 3] = F[1, 4] = dt
    np.testing.assert_allclose(
        s2, s + dt * np.array([u * c - v * sn + 0.05, u * sn + v * c - 0.1, r, 0, 0]),
        rtol=1e-14)
    np.testing.assert_allclose(P2, F @ P @ F.T + dt * np.diag([q_xy, q_xy, q_psi, q_b, q_b]),
                               rtol=1e-12)
    prior = [1.0] * len(trk)
    tracker_prior(prior, 0, 0.5)
    s0, P0 = _unpack(prior)
    assert s0.tolist() == [0.0] * 5
    np.testing.assert_array_equal(P0, np.diag([1e4, 1e4, 1e4, 0.25, 0.25]))


def test_the_tracker_takes_out_a_constant_drift():
    """A leader at 1 m/s along its heading 0 that drifts 0.2 m/s across it (its heading
    crabbed, or a current), seen by an exact sonar every 0.05 s. The tracker's drift
    converges to (0, 0.2) m/s, and the velocity it hands the guidance is the motion over
    ground in the leader's frame, (1, 0.2, 0) (tracker_velocity), and the predicted pose
    is where the leader is at the next step."""
    from auv_control.estimator_kernels import tracker_velocity

    dt, R = 0.05, 1e-6
    trk = [0.0] * len(_tracker(np.zeros(5), np.eye(5)))
    tracker_prior(trk, 0, 0.5)
    for k in range(4000):                           # 200 s
        t = k * dt
        tracker_update(trk, 0, 1.0 * t, 0.2 * t, 0.0, R, R, R)
        tracker_predict(trk, 0, 1.0, 0.0, 0.0, dt, 1e-4, 2.5e-7, 1e-4)
    np.testing.assert_allclose(trk[3:5], (0.0, 0.2), atol=1e-6)
    np.testing.assert_allclose(tracker_velocity(trk, 0, 1.0, 0.0, 0.0), (1.0, 0.2, 0.0),
                               atol=1e-6)
    # the predicted pose is where the leader is at the next step, to the micrometre
    np.testing.assert_allclose(trk[:2], (1.0 * 4000 * dt, 0.2 * 4000 * dt), atol=1e-6)


def _tracked(steps, switch, *, replay_at=None, H=50, dt=0.1, R=1e12):
    """A tracker over ``steps`` steps of a sonar that sees the leader at rest at the
    origin, heading 0, predicted with u = 1 m/s until step ``switch`` and 2 m/s from it;
    with ``replay_at``: u = 2 is only known at step replay_at, as sampled at ``switch``
    (kept in a history of H steps, replayed then). Returns (tracker, history, steps
    replayed)."""
    from auv_control.estimator_kernels import TRK_HS, tracker_record, tracker_replay

    trk = [0.0] * len(_tracker(np.zeros(5), np.eye(5)))
    tracker_prior(trk, 0, 0.5)
    hist, replayed = [0.0] * (H * TRK_HS), None
    for k in range(steps):
        if replay_at is not None and k == replay_at:
            replayed = tracker_replay(trk, 0, hist, 0, H, k, switch, 2.0, 0.0, 0.0,
                                      R, R, R, 1e-4, 1e-6, 1e-6)
        tracker_record(hist, 0, H, k, trk, 0, k, 0.0, 0.0, 0.0, dt)
        tracker_update(trk, 0, 0.0, 0.0, 0.0, R, R, R)
        known = k >= (switch if replay_at is None else replay_at)
        tracker_predict(trk, 0, 2.0 if known else 1.0, 0.0, 0.0, dt, 1e-4, 1e-6, 1e-6)
    return trk, hist, replayed


def test_a_replay_over_the_broadcast_s_age_is_the_tracker_that_knew_it_at_its_sample():
    """A velocity sampled at step 10 that arrives at step 30 (2 s at dt = 0.1 s): re-run
    from step 10, the tracker is bit for bit the one that took it at step 10, and
    differs from the one that took it at its arrival. By hand, with a sonar so poor
    (R = 1e12 m^2) that its updates move nothing: x gains dt (2 - 1) a step over the 20
    steps of the age, 2 m."""
    known, _, _ = _tracked(40, 10)
    late, _, _ = _tracked(40, 30)
    replayed, _, n = _tracked(40, 10, replay_at=30)
    assert n == 20
    assert replayed[:30] == known[:30]
    assert replayed[:30] != late[:30]
    np.testing.assert_allclose(replayed[0] - late[0], 20 * 0.1 * (2.0 - 1.0), rtol=1e-6)


def test_a_replay_keeps_the_newest_h_minus_1_steps_and_none_after_the_sample():
    from auv_control.estimator_kernels import tracker_replay

    # a sample older than the history: replayed from the oldest step it can hold (H - 1)
    _, _, n = _tracked(40, 5, replay_at=30, H=10)
    assert n == 9
    # a sample at or after the newest kept step's time: nothing to re-run but that step
    trk, hist, _ = _tracked(30, 29)
    before = list(trk)
    assert tracker_replay(trk, 0, hist, 0, 50, 30, 30, 2.0, 0.0, 0.0,
                          1.0, 1.0, 1.0, 1e-4, 1e-6, 1e-6) == 0
    assert trk == before


@pytest.mark.parametrize('age, H', [('arrival', 0), ('sample', 2)])
def test_the_history_the_tracker_keeps(age, H):
    from auv_formation.guidance import tracker_history

    ekf = ['navigation_filter.kind=ekf', f'navigation_filter.broadcast_age={age}']
    assert tracker_history(load_scenario('formation_etc', ekf)) == H
    # an acoustic link: its time tag's span, 2^8 x 0.1 s at dt = 0.01 s, and two
    sea = load_scenario('formation_etc_sea', ekf)
    assert tracker_history(sea) == (0 if age == 'arrival' else 2560 + 2)
    assert tracker_history(load_scenario('formation_etc_sea', ekf + [
        'channel.encoding.time_tag_bits=0'])) == 0
    assert tracker_history(load_scenario('formation_etc_sea', [
        f'navigation_filter.broadcast_age={age}'])) == 0


def _chi2_bounds(n: int, z: float = 2.576) -> tuple[float, float]:
    """Two-sided 99 % bounds of a chi-square with n degrees of freedom (Wilson-Hilferty)."""
    h = 2.0 / (9.0 * n)
    return n * (1 - h - z * math.sqrt(h)) ** 3, n * (1 - h + z * math.sqrt(h)) ** 3


def test_the_filter_is_consistent_on_the_model_it_assumes():
    # M seeded runs of the plant the filter assumes (its coefficients, a constant
    # current, random-walk accelerations of the filter's densities on u, v, r, white
    # odometry noise of its sigmas): sum over runs of the NEES ~ chi-square(8 M)
    M, steps, dt = 30, 600, 0.01
    sig = (0.1, 0.1, 0.01, 0.02, 0.02, 0.002)
    acc = (0.01, 0.01, 0.001)
    cfg = NavigationFilterConfig(kind='ekf', odometry=sig, acceleration_noise=acc,
                                 current_walk=1e-4, initial_std=0.3)
    gen = np.random.default_rng(11)
    low, high = _chi2_bounds(8 * M)
    nees = {300: 0.0, 600: 0.0}
    for _ in range(M):
        nf = NavigationFilter(cfg, MODEL, (6.0, 3.0), dt)
        c = gen.normal(size=2) * 0.3
        x = np.array([0.0, 0.0, 0.3, 1.0, 0.0, 0.01])
        for k in range(steps + 1):
            y = x + gen.normal(size=6) * sig
            y[2] = wrap_angle(y[2])
            est = nf.update(tuple(y))
            if k in nees:
                e = np.r_[np.array(est) - x, np.array(nf.current) - c]
                e[2] = wrap_angle(e[2])
                nees[k] += e @ np.linalg.solve(np.array(nf.covariance), e)
            tau = (0.179, 0.0)                      # holds about 1 m/s
            nf.predict(*tau)
            x = np.array(rk4_plant_step_with_current(
                tuple(x), *tau, dt, *COEFFS, math.hypot(*c), math.atan2(c[1], c[0])))
            x[3:6] += gen.normal(size=3) * np.sqrt(np.array(acc) ** 2 * dt)
            c = c + gen.normal(size=2) * math.sqrt(1e-8 * dt)
    for k, total in nees.items():
        assert low <= total <= high, (k, total / M)


def test_step_before_navigate_is_refused():
    sc = load_scenario('track', ['navigation_filter.kind=ekf'])
    ctrl = VehicleController(sc, 'auv')
    with pytest.raises(ControllerError, match='navigate'):
        ctrl.step(0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    est = ctrl.navigate(0, (0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(est, (0.1, 0.2, 0.3, 0, 0, 0), atol=1e-5)
    ctrl.step(0, est)
    with pytest.raises(ControllerError, match='navigate expected step 1'):
        ctrl.navigate(2, est)


def test_filter_off_changes_nothing():
    sc = load_scenario('formation_etc', ['duration=20'])
    assert sc.navigation_filter.kind == 'none'
    ctrl = VehicleController(sc, 'leader')
    assert ctrl.navigation is None and ctrl.navigate(0, (1.0,) * 6) == (1.0,) * 6


# ---------------------------------------------------------------- the goal at sea

def _costs(*runs):
    """Per (preset, overrides): broadcasts, every vehicle's actuator updates, every
    follower's mean error after 150 s, on the batched engine (the in-process engine's to
    the last bit, test_batch)."""
    from auv_sim.batch import run_batch

    out = []
    for s in run_batch([load_scenario(p, list(o)) for p, o in runs]):
        updates = {n: sum(c['count'] for c in v['actuator_updates'].values())
                   for n, v in s['vehicles'].items()}
        errors = {f: v['mean_error_m_after_150s'] for f, v in s['formation'].items()}
        out.append((s['communication']['leader_velocity']['messages'], updates, errors))
    return out


def test_formation_etc_sea_compensated_meets_the_noise_goal():
    # with the actuator trigger on: offers and every vehicle's updates at most twice the
    # noise-free run's, formation errors no larger than formation_etc_sea's without the
    # filter (the same triggers)
    ideal, raw, remedied = _costs(('formation_etc', ['actuator_trigger.kind=relative']),
                                  ('formation_etc_sea', ['actuator_trigger.kind=relative']),
                                  ('formation_etc_sea_compensated', []))
    assert remedied[0] <= 2 * ideal[0] < raw[0]
    for name, n in remedied[1].items():
        assert n <= 2 * ideal[1][name] < raw[1][name], name
    for f, err in remedied[2].items():
        assert err <= raw[2][f], f


@pytest.mark.parametrize('setting,key', [
    ('navigation_filter.kind=ukf', 'navigation_filter.kind'),
    ('navigation_filter.odometry.u=0', 'navigation_filter.odometry.u'),
    ('navigation_filter.odometry.w=0.1', 'navigation_filter.odometry'),
    ('navigation_filter.acceleration_noise.r=-1', 'navigation_filter.acceleration_noise.r'),
    ('navigation_filter.sonar.psi=0', 'navigation_filter.sonar.psi'),
    ('navigation_filter.leader_process.heading=0', 'navigation_filter.leader_process.heading'),
    ('navigation_filter.gain=2', 'navigation_filter'),
])
def test_bad_keys_exit_2_naming_the_key(setting, key):
    p = subprocess.run([str(EXE), 'sim', 'formation_etc', '--set', setting],
                       capture_output=True, text=True)
    assert p.returncode == 2 and key in p.stderr, p.stderr


def test_the_filter_takes_the_sensor_noise_sigmas_unless_told():
    sc = load_scenario('formation_etc_sea_compensated', ['navigation_filter.odometry.x=0.3'])
    assert sc.navigation_filter.odometry == (0.3, 0.1, 0.01, 0.02, 0.02, 0.002)
    assert sc.navigation_filter.sonar == (0.5, 0.5, 0.02)
    assert load_scenario('formation_etc', ['navigation_filter.kind=ekf']
                         ).navigation_filter.odometry == (1e-3,) * 6
