"""Trigger rules (97), (124)-(126), periodic, continuous, min interval."""
import numpy as np
import pytest

from auv_control.trigger import (ContinuousTrigger, JointTrigger, PeriodicTrigger,
                                 RelativeTrigger, TriggerError, actuator_trigger_from_config,
                                 communication_trigger_from_config)
from auv_sim.scenario import ActuatorTriggerConfig, AuvEtcError, CommunicationTriggerConfig


@pytest.mark.parametrize('held,C,D', [(1.0, 0.5, 0.25), (-2.0, 0.25, 0.5), (0.0, 0.1, 0.5)])
def test_relative_fires_exactly_at_threshold(held, C, D):
    thr = C * abs(held) + D                   # exactly representable for these values
    for sign in (1.0, -1.0):
        trig = RelativeTrigger([C], [D], 0.01)
        trig.update(0, [held])
        _, fired = trig.update(1, [held + sign * thr * (1 - 2 ** -20)])
        assert fired == (False,)
        h, fired = trig.update(2, [held + sign * thr])
        assert fired == (True,) and h == (held + sign * thr,)


def test_relative_channels_are_independent_and_first_step_fires():
    trig = RelativeTrigger([0.1, 0.1], [0.003, 0.003], 0.01, ('tau_u', 'tau_r'))
    held, fired = trig.update(0, [1.0, 2.0])
    assert fired == (True, True) and held == (1.0, 2.0)
    held, fired = trig.update(1, [1.2, 2.0])
    assert fired == (True, False) and held == (1.2, 2.0)
    assert trig.counts == (2, 1)
    np.testing.assert_array_equal(trig.event_steps('tau_u'), [0, 1])
    np.testing.assert_allclose(trig.event_times('tau_r'), [0.0])


def test_update2_matches_update():
    rng = np.random.default_rng(1)
    signal = np.cumsum(rng.normal(0, 0.02, size=(500, 2)), axis=0)
    a = RelativeTrigger([0.1, 0.1], [0.003, 0.003], 0.01, min_interval=0.03)
    b = RelativeTrigger([0.1, 0.1], [0.003, 0.003], 0.01, min_interval=0.03)
    for k, (v0, v1) in enumerate(signal):
        held, fired = a.update(k, [v0, v1])
        assert b.update2(k, v0, v1) == held + fired
    assert a.events == b.events and 10 < sum(a.counts) < 1000


def test_joint_resamples_all_channels():
    trig = JointTrigger([0.01, 0.005, 0.005], [0.005, 0.005, 0.005], 0.01)
    trig.update(0, [1.0, 0.0, 0.0])
    held, fired = trig.update(1, [1.0, 0.0, 0.004])
    assert fired == (False,) * 3
    held, fired = trig.update(2, [1.001, 0.001, 0.005])     # r reaches B_r exactly
    assert fired == (True,) * 3 and held == (1.001, 0.001, 0.005)
    assert trig.counts == (2, 2, 2)


def test_min_interval_blocks_early_events():
    trig = RelativeTrigger([0.0], [0.1], 0.01, min_interval=0.05)
    fired = [trig.update(k, [float(k)])[1][0] for k in range(12)]
    np.testing.assert_array_equal(np.flatnonzero(fired), [0, 5, 10])


def test_periodic_and_continuous():
    per = PeriodicTrigger(0.1, 0.01, 2)
    fired = [per.update(k, [k, -k])[1][0] for k in range(25)]
    np.testing.assert_array_equal(np.flatnonzero(fired), [0, 10, 20])
    assert per.held == (20.0, -20.0)
    cont = ContinuousTrigger(2, 0.01)
    for k in range(5):
        assert cont.update2(k, k * 1.0, 2.0) == (k * 1.0, 2.0, True, True)
    assert cont.counts == (5, 5) and not cont.is_event_triggered


def test_steps_must_increase():
    trig = RelativeTrigger([0.1], [0.0], 0.01)
    trig.update(3, [1.0])
    with pytest.raises(TriggerError):
        trig.update(3, [1.0])


@pytest.mark.parametrize('make', [
    lambda: RelativeTrigger([-0.1], [0.0], 0.01),
    lambda: RelativeTrigger([0.1, 0.1], [0.0], 0.01),
    lambda: PeriodicTrigger(0.0, 0.01, 2),
    lambda: RelativeTrigger([0.1], [0.1], 0.01, min_interval=-1.0),
    lambda: actuator_trigger_from_config(ActuatorTriggerConfig(kind='joint'), 0.01),
    lambda: communication_trigger_from_config(CommunicationTriggerConfig(kind='relative'), 0.01),
])
def test_bad_config_raises_typed_error(make):
    with pytest.raises(TriggerError) as info:
        make()
    assert isinstance(info.value, AuvEtcError)


@pytest.mark.parametrize('kind,cls', [('continuous', ContinuousTrigger),
                                      ('relative', RelativeTrigger),
                                      ('periodic', PeriodicTrigger)])
def test_factory(kind, cls):
    assert isinstance(actuator_trigger_from_config(ActuatorTriggerConfig(kind=kind), 0.01), cls)


@pytest.mark.parametrize('period, dt, n, expected', [
    (0.015, 0.01, 10, [0, 2, 3, 5, 6, 8, 9]),      # t_j = 0.015 j: first step at or after
    (0.1, 0.01, 25, [0, 10, 20]),                  # whole steps: every 10th (0.1/0.01 snapped)
    (0.004, 0.01, 4, [0, 1, 2, 3]),                # shorter than a step: every step
    (0.025, 0.01, 12, [0, 3, 5, 8, 10]),
])
def test_periodic_samples_at_multiples_of_the_period(period, dt, n, expected):
    per = PeriodicTrigger(period, dt, 1)
    fired = [per.update(k, [0.0])[1][0] for k in range(n)]
    np.testing.assert_array_equal(np.flatnonzero(fired), expected)


@pytest.mark.parametrize('messages', [2, 3, 436, 543, 1865, 40001])
def test_periodic_period_of_a_budget_gives_exactly_that_many_samples(messages):
    """T / (M - 1) over N = 40000 steps of 0.01 s takes M samples, k = 0 and N included."""
    per = PeriodicTrigger(400.0 / (messages - 1), 0.01, 1)
    for k in range(40001):
        per.update(k, [0.0])
    assert per.counts == (messages,)
    assert per.event_steps()[-1] == 40000
