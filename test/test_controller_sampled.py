"""The free-running controller driver (VehicleController.step_at): the lockstep law at the
stamps of the odometry, the states ahead stepped with the measured dt."""
import math

import numpy as np
import pytest

from auv_control.controller import ControllerError, VehicleController
from auv_sim.measurement import measure
from auv_sim.model import Plant
from auv_sim.scenario import load_scenario

OPTIONS = {
    'relative': [],
    'dynamic': ['actuator_trigger.kind=dynamic', 'actuator_trigger.theta=0.05'],
    'min_interval': ['actuator_trigger.min_interval=0.25'],
    'periodic': ['actuator_trigger.kind=periodic', 'actuator_trigger.period=0.35'],
    'observer': ['current_compensation.kind=observer'],
    'ekf': ['navigation_filter.kind=ekf'],
    'ekf_observer': ['navigation_filter.kind=ekf', 'current_compensation.kind=observer'],
}


def _scenario(base, option, steps=600):
    return load_scenario(base, [*OPTIONS[option], f'duration={steps * 0.01}'])


def _lockstep(sc, steps):
    """The controller on the step grid, in closed loop with the plant: per step the
    measurement and the output."""
    plant = Plant.from_scenario(sc)
    ctrl = VehicleController(sc, 'auv')
    rows = []
    for k in range(steps):
        meas = measure(plant.state('auv'))
        state = ctrl.navigate(k, meas)
        out = ctrl.step(k, state)
        rows.append((meas, out))
        plant.step({'auv': out.tau_held})
    return rows


def _sampled(sc, rows, stamps, retime_ahead=False):
    ctrl = VehicleController(sc, 'auv', sampled=True)
    outs = []
    for i, ((meas, _), t_ns) in enumerate(zip(rows, stamps)):
        state = ctrl.navigate_at(t_ns, meas)
        if retime_ahead and i + 1 < len(stamps):
            # the dt ahead told in advance: no redo is ever needed
            ctrl.retime((stamps[i + 1] - t_ns) / 1e9)
        outs.append(ctrl.step_at(t_ns, state))
    return ctrl, outs


@pytest.mark.parametrize('base', ['track_etc', 'stabilize_etc'])
@pytest.mark.parametrize('option', list(OPTIONS))
def test_on_the_grid_equals_lockstep_bit_for_bit(base, option):
    steps = 600
    sc = _scenario(base, option, steps)
    rows = _lockstep(sc, steps)
    dt_ns = round(sc.dt * 1e9)
    _, outs = _sampled(sc, rows, [k * dt_ns for k in range(steps)])
    assert [o for o in outs] == [r[1] for r in rows]
    assert sum(o.events[0] for o in outs) > 3          # the trigger did work


@pytest.mark.parametrize('option', list(OPTIONS))
def test_a_steady_other_rate_is_the_controller_of_that_dt(option):
    # stabilization: the goal reference does not depend on the step grid, so samples
    # every 30 ms on a 10 ms scenario are exactly the lockstep controller with dt = 0.03
    steps = 300
    sc30 = load_scenario('stabilize_etc', [*OPTIONS[option], 'dt=0.03',
                                           f'duration={steps * 0.03}'])
    rows = _lockstep(sc30, steps)
    sc10 = load_scenario('stabilize_etc', [*OPTIONS[option], f'duration={steps * 0.03}'])
    ctrl, outs = _sampled(sc10, rows, [k * 30_000_000 for k in range(steps)])
    assert outs == [r[1] for r in rows]


@pytest.mark.parametrize('option', list(OPTIONS))
@pytest.mark.parametrize('base', ['track_etc', 'stabilize_etc'])
def test_jittered_stamps_redo_the_step_ahead_exactly(base, option):
    # the redo (rewind, replayed decision, measured dt) against a controller told each dt
    # ahead, which never redoes: equal bit for bit
    steps = 400
    sc = _scenario(base, option, steps)
    rows = _lockstep(sc, steps)
    rng = np.random.default_rng(7)
    gaps = rng.integers(4_000_000, 31_000_000, steps)      # 4 to 31 ms, none on a grid
    stamps = [int(s) for s in np.cumsum(gaps) - gaps[0]]
    _, redone = _sampled(sc, rows, stamps)
    told, ahead = _sampled(sc, rows, stamps, retime_ahead=True)
    assert redone == ahead
    for a, b in zip(redone, ahead):
        assert a == b


def test_events_and_min_interval_in_time():
    # min_interval 0.25 s holds between samples 40 ms apart: never two events of a channel
    # less than 0.25 s apart, and the first sample always fires
    sc = _scenario('track_etc', 'min_interval')
    rows = _lockstep(sc, 600)
    ctrl, outs = _sampled(sc, rows, [k * 40_000_000 for k in range(600)])
    assert outs[0].events == (True, True)
    for ch in (0, 1):
        t = ctrl.trigger.event_times(ch)
        assert len(t) > 2
        assert np.diff(t).min() >= 0.25 - 1e-12


def test_periodic_samples_at_the_period_in_time():
    sc = _scenario('track_etc', 'periodic')
    rows = _lockstep(sc, 200)
    stamps = [k * 23_000_000 for k in range(200)]    # 23 ms
    ctrl, _ = _sampled(sc, rows, stamps)
    # sample j at the first stamp at or after j * 0.35 s
    expected = [min(s for s in stamps if s >= j * 350_000_000)
                for j in range(math.floor(stamps[-1] / 350e6) + 1)]
    np.testing.assert_array_equal(ctrl.trigger.event_steps(0), expected)


def test_reference_between_grid_points_is_a_partial_rk4_step():
    sc = load_scenario('track_etc')
    ref = VehicleController(sc, 'auv', sampled=True).reference
    on = ref.at_time_ns(50_000_000, 10_000_000)
    assert on == ref.at_raw(5)
    mid = ref.at_time_ns(55_000_000, 10_000_000)
    nxt = ref.at_raw(6)
    # halfway, to the order of the RK4 step: between step 5 and step 6
    for i in (0, 1):
        assert min(on[i], nxt[i]) <= mid[i] <= max(on[i], nxt[i])
        np.testing.assert_allclose(mid[i], 0.5 * (on[i] + nxt[i]), atol=1e-5)


def test_times_must_increase_and_the_filter_comes_first():
    sc = _scenario('track_etc', 'relative')
    ctrl = VehicleController(sc, 'auv', sampled=True)
    ctrl.step_at(0, sc.vehicles[0].initial_state)
    with pytest.raises(ControllerError, match='must increase'):
        ctrl.step_at(0, sc.vehicles[0].initial_state)
    with pytest.raises(ControllerError, match='sampled=True'):
        VehicleController(sc, 'auv').step_at(0, sc.vehicles[0].initial_state)
    ekf = VehicleController(_scenario('track_etc', 'ekf'), 'auv', sampled=True)
    with pytest.raises(ControllerError, match='navigate_at'):
        ekf.step_at(0, sc.vehicles[0].initial_state)


@pytest.mark.parametrize('sampled', [False, True])
def test_retune_takes_the_new_gains_and_thresholds_and_keeps_the_states(sampled):
    sc = _scenario('track_etc', 'dynamic')
    new = load_scenario('track_etc', [*OPTIONS['dynamic'], 'gains.k_u=3.5',
                                      'gains.k_delta=1.2', 'actuator_trigger.C=[0.2, 0.05]',
                                      'actuator_trigger.theta=0.1'])
    rows = _lockstep(sc, 50)
    ctrl = VehicleController(sc, 'auv', sampled=sampled)
    for k, (meas, _) in enumerate(rows[:49]):
        (ctrl.step_at(k * 10_000_000, meas) if sampled else ctrl.step(k, meas))
    if sampled:
        ctrl.advance_to(49 * 10_000_000)
    aux, held, eta = ctrl.aux, ctrl.trigger.held, ctrl.trigger.eta
    ctrl.retune(new)
    assert (ctrl.aux, ctrl.trigger.held, ctrl.trigger.eta) == (aux, held, eta)
    fresh = VehicleController(new, 'auv')
    meas = rows[49][0]
    ref = ctrl.reference.at(49)
    assert ctrl.control_law(meas, ref, aux) == fresh.control_law(meas, ref, aux)
    assert (ctrl.trigger.C, ctrl.trigger.theta) == ((0.2, 0.05), 0.1)
    with pytest.raises(ControllerError, match='kind cannot change'):
        ctrl.retune(load_scenario('track_etc'))
