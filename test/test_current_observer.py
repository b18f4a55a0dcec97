"""The current observer and the water-frame tracking (auv_control.current_observer).

Kernels against matrix algebra written from their docstrings (the Kalman filter's update
and prediction), hand cases of the water reference, the filter's consistency on data drawn
from its own model (NEES within its chi-square bounds), and the issue-18 goal in the
engine: in a 0.2 m/s current from any direction, constant or Gauss-Markov, the leader
ends within 0.5 m of its reference and the followers hold their slots within 0.1 m of
the current-free run.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auv_control.current_observer import CurrentObserver
from auv_control.estimator_kernels import (observer_predict, observer_prior,
                                           observer_update, water_reference, water_state)
from auv_control.kernels import virtual_sway
from auv_sim.engine import run_scenario
from auv_sim.engine.stages import Stages
from auv_sim.results.summary import summarize
from auv_sim.scenario import load_scenario
from auv_sim.scenario.schema import CurrentCompensationConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_cli import EXE  # noqa: E402

A, B, C = 0.179, 0.561, 0.604          # the thesis's a, b, c


def _matrix(obs):
    """(s (4,), P (4, 4)) of a 14-tuple observer state."""
    p = obs[4:]
    P = np.array([[p[0], p[1], p[2], p[3]], [p[1], p[4], p[5], p[6]],
                  [p[2], p[5], p[7], p[8]], [p[3], p[6], p[8], p[9]]])
    return np.array(obs[:4]), P


def _tuple(s, P):
    return tuple(s) + tuple(P[i, j] for i in range(4) for j in range(i, 4))


def _A(psi, r, a=A, b=B, c=C):
    """A of observer_predict's docstring, from the model (40) in a current."""
    cp, sp = math.cos(psi), math.sin(psi)
    Rt = np.array([[cp, sp], [-sp, cp]])                    # (u_c, v_c) = R^T (c_x, c_y)
    Bc = np.array([[a, r * (1 - 1 / c)], [(c - 1) * r, b]])  # d(u_dot, v_dot)/d(u_c, v_c)
    out = np.zeros((4, 4))
    out[:2, :2] = [[-a, r / c], [-c * r, -b]]
    out[:2, 2:] = Bc @ Rt
    return out


def _random_obs(gen):
    L = gen.normal(size=(4, 4))
    return _tuple(gen.normal(size=4), L @ L.T + 0.1 * np.eye(4))


def test_the_update_is_the_kalman_update():
    gen = np.random.default_rng(1)
    for _ in range(20):
        obs = _random_obs(gen)
        y, R = gen.normal(size=2), float(gen.uniform(0.01, 1.0))
        s, P = _matrix(obs)
        H = np.hstack([np.eye(2), np.zeros((2, 2))])
        S = H @ P @ H.T + R * np.eye(2)
        K = P @ H.T @ np.linalg.inv(S)
        s1, P1 = _matrix(observer_update(obs, y[0], y[1], R))
        np.testing.assert_allclose(s1, s + K @ (y - H @ s), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P1, P - K @ S @ K.T, rtol=1e-12, atol=1e-12)


def test_the_update_by_hand():
    # P = diag(1, 1, 0.25, 0.25), cross terms P02 = 0.1: S = 1 + R on each axis
    obs = (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0, 0.25, 0.0, 0.25)
    out = observer_update(obs, 0.5, -0.2, 1.0)
    # K = P H^T / 2: u += 0.5 * 0.5, v += 0.5 * -0.2, c_x += 0.05 * 0.5
    np.testing.assert_allclose(out[:4], (0.25, -0.1, 0.025, 0.0), rtol=0, atol=1e-15)
    # P - P H^T H P / 2: P00 = 0.5, P02 = 0.05, P22 = 0.25 - 0.01 / 2, P11 = 0.5
    np.testing.assert_allclose(out[4:], (0.5, 0.0, 0.05, 0.0, 0.5, 0.0, 0.0, 0.245, 0.0,
                                         0.25), rtol=0, atol=1e-15)


@pytest.mark.parametrize('psi,r,tau1,tau1_max', [(0.3, 0.02, 1.0, 6.0),
                                                 (-2.0, -0.4, 7.5, 6.0),
                                                 (3.1, 0.0, -9.0, 6.0)])
def test_the_prediction_is_euler_of_the_model_in_a_current(psi, r, tau1, tau1_max):
    gen = np.random.default_rng(2)
    obs = _random_obs(gen)
    dt, q_nu, q_c = 0.01, 1e-3, 1e-4
    s, P = _matrix(obs)
    F = np.eye(4) + dt * _A(psi, r)
    u = np.array([max(-tau1_max, min(tau1_max, tau1)), 0, 0, 0])   # the plant's sat()
    Q = dt * np.diag([q_nu, q_nu, q_c, q_c])
    s1, P1 = _matrix(observer_predict(obs, psi, r, tau1, tau1_max, A, B, C, dt, q_nu, q_c))
    np.testing.assert_allclose(s1, F @ s + dt * u, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(P1, F @ P @ F.T + Q, rtol=1e-12, atol=1e-13)


def test_the_model_is_the_plants_in_a_current():
    # A s + (tau1, 0) is the plant's (u_dot, v_dot) of auv_sim.model in a current
    from auv_sim.model import VehicleParams, model_rhs_with_current
    params = VehicleParams.from_normalized(A, B, C, 0.126, -8.32e-4, (6.0, 3.0))
    x = (1.0, 2.0, 0.7, 1.1, -0.2, 0.05)
    V_c, beta = 0.3, 2.0
    f = model_rhs_with_current(0.0, x, (0.4, 0.0), params, (V_c, beta))
    s = np.array([x[3], x[4], V_c * math.cos(beta), V_c * math.sin(beta)])
    np.testing.assert_allclose((_A(x[2], x[5]) @ s)[:2] + (0.4, 0.0), f[3:5], rtol=1e-12)


def _chi2_bounds(n: int, z: float = 2.576) -> tuple[float, float]:
    """Two-sided 99 % bounds of a chi-square with n degrees of freedom (Wilson-Hilferty)."""
    h = 2.0 / (9.0 * n)
    return n * (1 - h - z * math.sqrt(h)) ** 3, n * (1 - h + z * math.sqrt(h)) ** 3


def test_the_filter_is_consistent_on_its_own_model():
    # M seeded runs of the linear-Gaussian system the filter assumes (turning at r, its
    # heading psi advancing, process noise Q, measurement noise R): the normalized
    # estimation error squared averaged over the runs, M * NEES ~ chi-square(4 M)
    M, steps, dt = 60, 1500, 0.01
    q_nu, q_c, sigma = 1e-2, 1e-4, 0.02
    gen = np.random.default_rng(7)
    low, high = _chi2_bounds(4 * M)
    nees = {500: [], 1500: []}
    for _ in range(M):
        s = np.array([1.0, 0.0, 0.0, 0.0]) + gen.normal(size=4) * [0.1, 0.1, 0.5, 0.5]
        obs = observer_prior(0.5)
        obs = obs[:4] + (0.01, 0.0, 0.0, 0.0, 0.01) + obs[9:]   # velocity prior sigma 0.1
        obs = (1.0, 0.0) + obs[2:]
        psi, r = 0.0, 0.05
        for k in range(1, steps + 1):
            tau1 = 0.2
            F = np.eye(4) + dt * _A(psi, r)
            s = F @ s + dt * np.array([tau1, 0, 0, 0]) + gen.normal(size=4) * np.sqrt(
                dt * np.array([q_nu, q_nu, q_c, q_c]))
            obs = observer_predict(obs, psi, r, tau1, 6.0, A, B, C, dt, q_nu, q_c)
            psi += r * dt
            y = s[:2] + gen.normal(size=2) * sigma
            obs = observer_update(obs, y[0], y[1], sigma * sigma)
            if k in nees:
                e, P = _matrix(obs)
                e = e - s
                nees[k].append(e @ np.linalg.solve(P, e))
    for k, values in nees.items():
        assert low <= sum(values) <= high, (k, sum(values) / M)


def test_a_constant_current_is_estimated_without_bias():
    # the real plant (RK4 in a current), the leader tracking its reference: the estimate
    # converges to the true current (integral action: no steady bias)
    sc = load_scenario('track', ['duration=120',
                                 'current={kind: constant, speed: 0.2, direction: 2.5}',
                                 'current_compensation={kind: observer}'])
    st = Stages(sc)
    for k in range(sc.steps + 1):
        _, measured, _ = st.measure(k)
        outs = st.control(k, measured, [st._leader_reference(k)])
        if k < sc.steps:
            st.integrate(outs)
    np.testing.assert_allclose(st.controllers[0].observer.current,
                               (0.2 * math.cos(2.5), 0.2 * math.sin(2.5)), rtol=0,
                               atol=2e-3)


def test_water_state_by_hand():
    # heading pi/2, current (0.1, 0.2): in the body frame (0.2, -0.1)
    out = water_state((1.0, 2.0, math.pi / 2, 1.0, 0.5, 0.03), 0.1, 0.2)
    np.testing.assert_allclose(out, (1.0, 2.0, math.pi / 2, 0.8, 0.6, 0.03), atol=1e-15)


@pytest.mark.parametrize('U,c_y', [(1.0, 0.2), (1.5, -0.4), (0.5, 0.3)])
def test_water_reference_crabs_into_a_cross_current(U, c_y):
    # a straight reference along x at U, current c_y across: the water sees it at
    # (U, -c_y), so with its sway settled (v_w = 0 on a straight line) the heading is
    # atan2(-c_y, U) and the speed through the water sqrt(U^2 + c_y^2)
    ref = (3.0, 4.0, 0.0, U, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = water_reference(ref, 0.0, c_y, 0.0, 0.05, B, C, 0.01)
    np.testing.assert_allclose(out, (3.0, 4.0, math.atan2(-c_y, U), math.hypot(U, c_y),
                                     0.0, 0.0, 0.0, 0.0, 0.0, 0.0), atol=1e-15)


def test_water_reference_without_current_follows_the_reference_speed_and_turn():
    # a circle at (u_d, r_d) with the sway of (48) settled, no current: the water
    # reference moves at the same speed and turns at the same rate (chi_dot = r_d)
    u_d, r_d = 1.0, 0.02
    v_d = -C * u_d * r_d / B                                      # (48) at rest
    vdot = 0.0
    ref = (0.0, 0.0, 0.4, u_d, v_d, r_d, 0.0, vdot, 0.0)
    out = water_reference(ref, 0.0, 0.0, v_d, 0.05, B, C, 0.01)
    S = u_d * u_d + v_d * v_d
    assert out[5] == pytest.approx(r_d, rel=1e-12)               # chi_dot
    assert out[3] == pytest.approx(math.sqrt(S - v_d * v_d), rel=1e-12)
    # heading: course less drift, atan2(v_d, u_d) is the reference's own drift angle
    course = 0.4 + math.atan2(v_d, u_d)
    assert out[2] == pytest.approx(course - math.atan2(v_d, out[3]), abs=1e-12)
    assert out[9] == virtual_sway(S, r_d, v_d, B, C, 0.01)[3]


def test_water_reference_below_min_speed_keeps_the_pose():
    # a goal (at rest) in a current weaker than min_speed: the pose and psi_d, no velocity
    ref = (5.0, -1.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert water_reference(ref, 0.01, 0.02, 0.3, 0.05, B, C, 0.01) == (
        5.0, -1.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # stronger than min_speed: station keeping heads into the current
    out = water_reference(ref, 0.1, 0.2, 0.0, 0.05, B, C, 0.01)
    assert out[2] == pytest.approx(math.atan2(-0.2, -0.1)) and out[3] > 0


def test_the_observer_uses_the_saturated_input():
    cfg = CurrentCompensationConfig(kind='observer')
    one = CurrentObserver(cfg, A, B, C, 6.0, 0.01)
    two = CurrentObserver(cfg, A, B, C, 6.0, 0.01)
    state = (0.0, 0.0, 0.3, 1.0, 0.1, 0.02)
    ref = (0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for obs in (one, two):
        obs.compensate(state, ref)
    one.predict(state, 6.0)
    two.predict(state, 60.0)
    assert one.obs == two.obs


# ---------------------------------------------------------------- the goal in the engine

CURRENTS = [f'current={{kind: constant, speed: 0.2, direction: {d!r}}}'
            for d in (0.0, math.pi / 4, math.pi / 2, math.pi, 3 * math.pi / 2)] + [
    'current={kind: gauss_markov, speed: 0.2, direction: 0.7, speed_time_constant: 600, '
    'direction_time_constant: 1200, speed_std: 0.05, direction_std: 0.3, seed: 7}']


def _figures(overrides):
    sc = load_scenario('formation_etc', overrides)
    rec = run_scenario(sc)
    s = summarize(rec)
    lead = rec.vehicles['leader']
    d = np.hypot(*(lead.state[:, :2] - lead.reference[:, :2]).T)
    slots = {f: s['formation'][f]['mean_error_m_after_150s'] for f in ('follower_1',
                                                                         'follower_2')}
    return d[-1], d[lead.t >= 150].mean(), slots


@pytest.fixture(scope='module')
def current_free():
    return _figures([])


@pytest.mark.parametrize('current', CURRENTS)
def test_the_leader_holds_its_reference_in_a_current(current, current_free):
    final, mean, slots = _figures([current, 'current_compensation.kind=observer'])
    assert final <= 0.5 and mean <= 0.5
    for f, err in slots.items():
        assert err <= current_free[2][f] + 0.1, f
    # and without the compensation the thesis's law drifts metres off (the 9.8 m)
    if 'constant' in current and 'direction: 1.57' in current:
        assert _figures([current])[0] > 5.0


def test_bad_keys_exit_2_naming_the_key():
    for setting, key in (('current_compensation.kind=kalman', 'current_compensation.kind'),
                         ('current_compensation.velocity_noise=0', 'velocity_noise'),
                         ('current_compensation.gain=1', 'current_compensation')):
        p = subprocess.run([str(EXE), 'sim', 'formation_etc',
                            '--set', setting], capture_output=True, text=True)
        assert p.returncode == 2 and key in p.stderr, (setting, p.stderr)
    p = subprocess.run([str(EXE), 'sim', 'track', '--set',
                        'current_compensation={kind: observer, vehicles: all}'],
                       capture_output=True, text=True)
    assert p.returncode == 2 and 'current_compensation.vehicles' in p.stderr
