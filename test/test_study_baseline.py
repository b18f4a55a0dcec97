"""auv_sim.study.baseline: the periodic run at the event-triggered run's budget."""
import pytest

from auv_sim.study.baseline import baseline_periods, baseline_task
from auv_sim.study.runner import ENGINES, Task, run_tasks
from auv_sim.study.spec import BaseTree, study_from_args

COUNTS = {'vehicles.leader.actuator_updates.tau_u.count': 100,
          'vehicles.leader.actuator_updates.tau_r.count': 50,
          'vehicles.follower_1.actuator_updates.tau_u.count': 200,
          'vehicles.follower_1.actuator_updates.tau_r.count': 150,
          'vehicles.follower_2.actuator_updates.tau_u.count': 80,
          'vehicles.follower_2.actuator_updates.tau_r.count': 20}


def test_periods_by_hand():
    row = {'error_type': None, 'duration': 400.0, 'trigger.communication': 'joint',
           'trigger.actuator': 'relative', 'communication.leader_velocity.messages': 250,
           **COUNTS}
    # 250 broadcasts over [0, 400 s]: 249 gaps; 600 updates over 6 channels: 100 each
    assert baseline_periods(row) == {'communication': 400 / 249, 'actuator': 400 / 99}
    assert baseline_periods({**row, 'trigger.actuator': 'continuous'}) == {
        'communication': 400 / 249}
    assert baseline_periods({**row, 'trigger.communication': 'periodic'}) == {
        'actuator': 400 / 99}
    # one message: the sample at k = 0 only
    assert baseline_periods({**row, 'communication.leader_velocity.messages': 1,
                             'trigger.actuator': 'continuous'}) == {'communication': 800.0}
    assert baseline_periods({**row, 'error_type': 'Diverged'}) == {}
    assert baseline_periods({**row, 'trigger.communication': 'continuous',
                             'trigger.actuator': 'continuous'}) == {}


def _point(overrides):
    return Task(point=0, variant='point', sample=None, values=(), overrides=tuple(overrides))


@pytest.mark.parametrize('sets, both', [
    (['duration=20', 'actuator_trigger.kind=relative'], True),
    (['duration=20'], False),                    # formation_etc: actuators continuous
])
def test_the_baseline_run_is_periodic_at_the_budget(sets, both):
    base = BaseTree.of(study_from_args(scenario='formation_etc', sets=sets))
    point = _point(['communication_trigger.A.0=0.02'])
    (et,) = run_tasks(base, [point], ENGINES['scalar'])
    messages = et['communication.leader_velocity.messages']
    task = baseline_task(point, et)
    (row,) = run_tasks(base, [task], ENGINES['scalar'])
    assert row['variant'] == 'periodic' and row['error_type'] is None
    assert row['trigger.communication'] == 'periodic'
    assert row['baseline.communication_period'] == 20.0 / (messages - 1)
    # exactly the event-triggered run's budget, at t_j = j T / (M - 1)
    assert row['communication.leader_velocity.messages'] == messages
    assert row['communication.leader_velocity.last_time'] == pytest.approx(20.0)
    if both:
        counts = [et[c] for c in et if c.endswith('.count') and 'actuator_updates' in c]
        assert len(counts) == 6
        mean = sum(counts) / 6
        assert row['baseline.actuator_period'] == 20.0 / (mean - 1)
        assert row['trigger.actuator'] == 'periodic'
        channels = [c for c in row if c.endswith('.count') and 'actuator_updates' in c]
        assert len(channels) == 6
        for c in channels:
            assert row[c] == int(mean), c      # floor of the mean: the total within 5
    else:
        assert row['baseline.actuator_period'] is None
        assert row['trigger.actuator'] == 'continuous'
        assert not any('actuator_updates' in c for c in row)


def test_the_baseline_keeps_the_point_and_drops_the_zeno_guard():
    point = Task(point=3, variant='point', sample=1, values=(('dt', 0.02),),
                 overrides=('dt=0.02', 'communication_trigger.min_interval=0.5'))
    row = {'error_type': None, 'duration': 10.0, 'trigger.communication': 'joint',
           'trigger.actuator': 'continuous', 'communication.leader_velocity.messages': 8}
    task = baseline_task(point, row)
    assert (task.point, task.variant, task.sample, task.values) == (3, 'periodic', 1,
                                                                    (('dt', 0.02),))
    # after the point's own overrides, so they win over a swept kind or guard
    assert task.overrides == ('dt=0.02', 'communication_trigger.min_interval=0.5',
                              'communication_trigger.kind="periodic"',
                              f'communication_trigger.period={10 / 7!r}',
                              'communication_trigger.min_interval=0.0')
    assert dict(task.extra) == {'baseline.communication_period': 10 / 7,
                                'baseline.actuator_period': None}
    assert baseline_task(point, {**row, 'error_type': 'Diverged'}) is None
