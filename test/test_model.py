"""Plant (38)/(40), RK4, saturation, parameters from physical values."""
import math

import numpy as np
import pytest

from auv_sim.model import (ModelError, Plant, VehicleParams, normalized_from_physical,
                           physical_disagreement, plant_dynamics, rk4_plant_step, rk4_step,
                           saturate)
from auv_sim.scenario import AuvEtcError, ModelConfig

P = VehicleParams.from_normalized(0.179, 0.561, 0.604, 0.126, -8.32e-4, (6.0, 3.0))


def test_plant_dynamics_matches_equations():
    x = np.array([1.0, 2.0, 0.3, 0.8, -0.1, 0.05])
    tau = (0.5, -0.2)
    dx = plant_dynamics(0.0, x, tau, P)
    psi, u, v, r = 0.3, 0.8, -0.1, 0.05
    expected = [u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi),
                r, v * r / P.c - P.a * u + tau[0], -P.c * u * r - P.b * v,
                P.kappa * u * v - P.d * r + tau[1]]
    np.testing.assert_allclose(dx, expected, rtol=1e-15)


@pytest.mark.parametrize('x0,tau', [((15, 15, 0.7, 0, 0, 0), (4.0, -2.0)),
                                    ((0, 0, -3.0, 1.0, 0.2, 0.1), (0.0, 0.3))])
def test_fast_rk4_equals_reference_rk4(x0, tau):
    dt = 0.01
    ref = rk4_step(plant_dynamics, 0.0, x0, tau, dt, P)
    fast = rk4_plant_step(tuple(map(float, x0)), tau[0], tau[1], dt, P.a, P.b, P.c, P.d,
                          P.kappa)
    np.testing.assert_allclose(fast, ref, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize('tau1', [0.5, 1.0, -0.3])
def test_steady_surge_speed_is_tau1_over_a(tau1):
    # r = 0 stays 0 without yaw input and v = 0 stays 0: udot = -a u + tau1 -> u = tau1/a.
    plant = Plant(P, {'auv': (0, 0, 0.4, 0, 0, 0)}, 0.05)
    for _ in range(int(60.0 / P.a / 0.05)):          # ~60 time constants
        plant.step({'auv': (tau1, 0.0)})
    x = plant.state('auv')
    np.testing.assert_allclose(x[3], tau1 / P.a, rtol=1e-9)
    np.testing.assert_allclose(x[4:], 0.0, atol=1e-15)
    assert x[2] == 0.4


def test_plant_saturates_held_commands():
    dt = 0.01
    plant = Plant(P, {'a': (0, 0, 0, 0, 0, 0), 'b': (0, 0, 0, 0, 0, 0)}, dt)
    plant.step({'a': (100.0, -100.0), 'b': (6.0, -3.0)})
    np.testing.assert_array_equal(plant.state('a'), plant.state('b'))
    assert plant.applied((100.0, -100.0)) == (6.0, -3.0)


@pytest.mark.parametrize('value,limit,out', [(7.0, 6.0, 6.0), (-7.0, 6.0, -6.0),
                                             (5.0, 6.0, 5.0), (6.0, 6.0, 6.0),
                                             (1e9, math.inf, 1e9)])
def test_saturate(value, limit, out):
    assert saturate(value, limit) == out


def test_from_physical_definitions():
    n = normalized_from_physical(120e3, 172.9e3, 636e5, 215e2, 97e3, 8.02e6)
    np.testing.assert_allclose([n['a'], n['b'], n['d'], n['kappa']],
                               [0.179, 0.561, 0.126, -8.32e-4], rtol=5e-3)
    np.testing.assert_allclose(n['c'], 120 / 172.9)
    p = VehicleParams.from_physical(120e3, 172.9e3, 636e5, 215e2, 97e3, 8.02e6, (6, 3))
    assert p.tau1_max == 6.0 and p.c == pytest.approx(0.694, abs=1e-3)


def test_disagreement_reported_for_thesis_printed_values():
    printed = dict(m11=120e3, m22=172.9e3, m33=636e5, d11=215e2, d22=97e3, d33=636e5)
    msgs = physical_disagreement(ModelConfig(0.179, 0.561, 0.604, 0.126, -8.32e-4), printed)
    names = sorted(m.split()[0] for m in msgs)
    assert names == ['model.c', 'model.d']
    consistent = dict(printed, d33=0.126 * 636e5)
    n = normalized_from_physical(**consistent)
    assert physical_disagreement(n, consistent) == []


@pytest.mark.parametrize('kwargs', [dict(b=0.0), dict(c=-1.0), dict(a=math.nan)])
def test_invalid_params_raise_typed_error(kwargs):
    base = dict(a=0.179, b=0.561, c=0.604, d=0.126, kappa=-8.32e-4)
    base.update(kwargs)
    with pytest.raises(ModelError) as info:
        VehicleParams.from_normalized(**base)
    assert isinstance(info.value, AuvEtcError)


def test_invalid_dt_and_state():
    with pytest.raises(ModelError):
        Plant(P, {'auv': (0, 0, 0, 0, 0, 0)}, 0.0)
    with pytest.raises(ModelError):
        Plant(P, {'auv': (0, 0, 0, 0, math.inf, 0)}, 0.01)
