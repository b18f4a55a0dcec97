"""The free-running plant's commands held from their arrival, and its latency figures,
against closed forms and cases computed by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_sim.free_running import FreeRunningError, LatencyStats, ZohSchedule
from auv_sim.model import Plant, VehicleParams

DT = 0.01
DT_NS = 10_000_000
A = 0.2                    # surge damping of the hand case, 1/s


def _plant(**states):
    params = VehicleParams(a=A, b=0.5, c=1.3, d=0.4, kappa=0.1, tau1_max=10.0,
                           tau2_max=10.0)
    return Plant(params, states, DT)


def _surge_closed_form(t, t_on, tau1):
    """u and x of a vehicle at rest, heading 0, that gets tau1 from t_on: with v = r = 0
    the surge equation of (40) is u' = -a u + tau1, so u = tau1/a (1 - e^{-a s}) and
    x = tau1/a (s - (1 - e^{-a s})/a), s = t - t_on."""
    s = np.maximum(np.asarray(t) - t_on, 0.0)
    u = tau1 / A * (1.0 - np.exp(-A * s))
    x = tau1 / A * (s - (1.0 - np.exp(-A * s)) / A)
    return u, x


@pytest.mark.parametrize('arrival_ms', [0.0, 3.5, 9.9, 10.0, 27.25])
def test_a_command_is_held_from_its_arrival(arrival_ms):
    """A surge command that arrives 3.5 ms into a step acts for that step's last 6.5 ms:
    u and x after 2 s are the closed form's with the command switched on at 3.5 ms (to
    RK4's accuracy), and not the ones with it on from the step's start or its end."""
    tau1 = 0.5
    plant = _plant(auv=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    zoh = ZohSchedule(plant, DT_NS)
    zoh.command('auv', 0, tau1, int(arrival_ms * 1e6))
    for _ in range(200):
        zoh.step()
    u, x = _surge_closed_form(2.0, arrival_ms / 1e3, tau1)
    x_got, _, psi, u_got, v_got, r_got = plant.state('auv')
    np.testing.assert_allclose([x_got, u_got], [x, u], rtol=0, atol=1e-9)
    assert (psi, v_got, r_got) == (0.0, 0.0, 0.0)
    # a command taken at the step's start instead would be off by ~ tau1 * 3.5 ms in u
    early_u, _ = _surge_closed_form(2.0, math.floor(arrival_ms / 10) / 1e2, tau1)
    if arrival_ms % 10:
        assert abs(u_got - early_u) > 1e-4
    assert zoh.t_ns == 200 * DT_NS and plant.k == 200


def test_commands_due_at_the_step_start_make_it_the_lockstep_step_bit_for_bit():
    """Held from t_k (arrived at t_k, or due before): Plant.step of the same commands."""
    start = {'leader': (0.0, 0.0, 0.3, 1.0, 0.1, 0.02),
             'follower_1': (-5.0, 3.0, -0.2, 0.8, -0.05, 0.0)}
    ours, theirs = _plant(**start), _plant(**start)
    zoh = ZohSchedule(ours, DT_NS)
    commands = [(0.4, -0.1), (0.9, 0.05), (-0.3, 0.2)]
    for k, (t1, t2) in enumerate(commands):
        zoh.command('leader', 0, t1, k * DT_NS)
        zoh.command('leader', 1, t2, k * DT_NS - 1)     # late in the count: held from t_k
        zoh.command('follower_1', 1, -t2, k * DT_NS)
        zoh.step(current=(0.2, 1.0))
        theirs.step({'leader': (t1, t2), 'follower_1': (0.0, -t2)}, current=(0.2, 1.0))
        assert ours.states == theirs.states


def test_a_command_after_the_step_waits_and_same_time_commands_keep_their_order():
    plant = _plant(auv=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    zoh = ZohSchedule(plant, DT_NS)
    zoh.command('auv', 0, 0.7, 15_000_000)
    zoh.step()
    assert zoh.held['auv'] == [0.0, 0.0] and plant.state('auv') == (0.0,) * 6
    zoh.command('auv', 0, 0.1, 15_000_000)              # same arrival, given later: wins
    zoh.step()
    assert zoh.held['auv'] == [0.1, 0.0]
    with pytest.raises(FreeRunningError, match='channel'):
        zoh.command('auv', 2, 0.0, 0)
    with pytest.raises(FreeRunningError, match='dt_ns'):
        ZohSchedule(plant, 0.01)


def test_latency_quantiles_by_hand():
    """100 latencies 1, 2, ..., 100 ms in 1 ms bins: p50 = 50 ms, p99 = 99 ms (the upper
    edges of their bins), max 100 ms; 40 of them above a 60 ms step."""
    stats = LatencyStats(0.060, resolution=1e-3, limit=0.5)
    for ms in range(100, 0, -1):
        stats.add(ms / 1e3 - 1e-6)          # inside bin ms - 1, its upper edge ms
    s = stats.summary()
    assert s['count'] == 100 and s['late'] == 40
    np.testing.assert_allclose([s['p50'], s['p99'], s['max'], s['min']],
                               [0.050, 0.099, 0.1 - 1e-6, 0.001 - 1e-6], rtol=1e-12)


def test_a_sample_with_several_late_commands_counts_once():
    """Six commands of each of three samples, the second sample's all late and one of the
    third's: 7 late commands, 2 late samples."""
    stats = LatencyStats(0.010)
    for k, latencies in enumerate(([0.002] * 6, [0.015] * 6, [0.003] * 5 + [0.012])):
        for latency in latencies:
            stats.add(latency, k * DT_NS)
    s = stats.summary()
    assert (s['count'], s['late'], s['late_samples']) == (18, 7, 2)


def test_latency_beyond_the_limit_and_below_zero():
    stats = LatencyStats(0.01, resolution=1e-3, limit=0.01)
    for value in (-0.002, 0.004, 3.0):
        stats.add(value)
    assert len(stats.bins) == 11                 # bounded whatever is added
    assert stats.bins[0] == 1 and stats.bins[4] == 1 and stats.bins[-1] == 1
    assert stats.quantile(1.0) == 3.0 and stats.min == -0.002 and stats.late == 1
    assert LatencyStats(0.01).summary()['p99'] is None
    with pytest.raises(FreeRunningError, match='late_after'):
        LatencyStats(0.0)
    with pytest.raises(FreeRunningError, match='quantile'):
        stats.quantile(1.5)
