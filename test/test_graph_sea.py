"""The ROS 2 graph in a non-ideal sea (issue 10, points 2-4) against the in-process engine.

One 10 s formation_etc run with a Gauss-Markov current, a 5 % plant mismatch, noisy
odometry and sonar (with dropout) and an acoustic link (which must propagate between the
true positions, ``/<v>/ground_truth``, as the engine does): the graph (real processes,
read from its bag) must give the engine's record bit for bit (true states from
``/<v>/ground_truth``, commands, events, broadcasts, deliveries, the current from
``/sim/current``), and the odometry the plant published must be the true state plus
exactly the draws of the vehicle's own odometry stream.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402

from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.bags.bag_record import _odometry, read_topics, record_from_bag  # noqa: E402
from auv_sim.engine import run_scenario  # noqa: E402
from auv_sim.scenario import load_scenario  # noqa: E402
from auv_sim.sea.sensors import SensorNoise  # noqa: E402

SEA = ('duration=10',
       'current={kind: gauss_markov, speed: 0.2, direction: 1.0, speed_time_constant: 60, '
       'direction_time_constant: 120, speed_std: 0.05, direction_std: 0.2, seed: 5}',
       'plant_model.scale=1.05',
       'sensor_noise={odometry: {x: 0.1, y: 0.1, psi: 0.01, u: 0.02, v: 0.02, r: 0.002}, '
       'sonar: {x: 0.5, y: 0.5, psi: 0.02, dropout: 0.2}, seed: 3}',
       'channel={kind: acoustic, modem: modem_500, loss: {model: bernoulli, p: 0.1}, seed: 2}')


def test_graph_equals_engine_in_a_current_with_mismatch_and_noise(tmp_path):
    out = tmp_path / 'run'
    graphrun.run('formation_etc', out, *SEA)
    scenario = load_scenario('formation_etc', list(SEA))
    engine = run_scenario(scenario)
    graph = record_from_bag(out / 'bag')
    assert graph.steps == engine.steps == 1000
    for name, ev in engine.vehicles.items():
        gv = graph.vehicles[name]
        # x, y, u, v, r as the plant holds them; psi through the quaternion and unwrap
        np.testing.assert_array_equal(gv.state[:, [0, 1, 3, 4, 5]], ev.state[:, [0, 1, 3, 4, 5]],
                                      err_msg=f'{name} true state')
        np.testing.assert_allclose(gv.state[:, 2], ev.state[:, 2], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(gv.tau_held, ev.tau_held, err_msg=name)
        np.testing.assert_array_equal(gv.tau_continuous, ev.tau_continuous, err_msg=name)
        for ch in ev.events:
            np.testing.assert_array_equal(gv.events[ch], ev.events[ch], err_msg=f'{name} {ch}')
    ef, gf = engine.formation, graph.formation
    np.testing.assert_array_equal(gf.broadcast_steps, ef.broadcast_steps)
    np.testing.assert_array_equal(gf.broadcast_values, ef.broadcast_values)
    for f, link in ef.followers.items():
        np.testing.assert_array_equal(gf.followers[f].leader_velocity_used,
                                      link.leader_velocity_used)
        # the true slot, from the leader's psi (through the quaternion in the bag)
        np.testing.assert_allclose(gf.followers[f].slot, link.slot, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(graph.vehicles[f].reference, engine.vehicles[f].reference)
        np.testing.assert_array_equal(gf.followers[f].delivery_steps, link.delivery_steps)
        np.testing.assert_array_equal(gf.followers[f].received_steps, link.received_steps)
    assert gf.channel == ef.channel and ef.channel['delivered']['follower_1'] > 5
    assert engine.current.shape == (1001, 2)
    np.testing.assert_array_equal(graph.current, engine.current)
    # the sea did something: the current drifts, the sonar dropped samples
    assert 0.1 < np.hypot(*engine.current.T).min() and sum(engine.meta['sonar_dropouts'].values())

    # /<v>/odom = the true state + the vehicle's odometry stream, draw by draw
    with open_bag(out / 'bag') as bag:
        rows, _ = read_topics(bag, {f'/{n}/odom': _odometry() for n in engine.vehicles})
    for i, (name, ev) in enumerate(engine.vehicles.items()):
        sensors = SensorNoise.for_vehicle(scenario.sensor_noise, i)
        expected = np.array([sum(sensors.odometry(s[:3], s[3:]), ()) for s in
                             map(tuple, ev.state.tolist())])
        odom = np.array([r[1] for r in rows[f'/{name}/odom']])     # stamp, x, y, qz, qw, u..
        np.testing.assert_array_equal(odom[:, [1, 2, 5, 6, 7]], expected[:, [0, 1, 3, 4, 5]])
        assert np.abs(odom[:, 1] - ev.state[:, 0]).max() > 0.1     # noise of sigma 0.1 m


def test_graph_equals_engine_with_the_tracker_re_run_over_each_broadcast_s_age(tmp_path):
    # the guidance nodes take each delivery's sample step from its stamp and re-run their
    # tracker of the leader from it, as the engine does: the same run bit for bit
    overrides = NAVIGATED + ('navigation_filter.broadcast_age=sample',)
    out = tmp_path / 'run'
    graphrun.run('formation_etc_sea_compensated', out, *overrides)
    engine = run_scenario(load_scenario('formation_etc_sea_compensated', list(overrides)))
    assert_same_run(record_from_bag(out / 'bag'), engine)
    # it was re-run: a delivery came seconds after its sample, and the references are
    # not those of the tracker that takes each broadcast from its arrival
    link = engine.formation.followers['follower_1']
    assert len(link.delivery_steps) and (link.delivery_steps - link.received_steps).min() > 100
    arrival = run_scenario(load_scenario('formation_etc_sea_compensated', list(NAVIGATED)))
    assert not np.array_equal(arrival.vehicles['follower_1'].reference,
                              engine.vehicles['follower_1'].reference)


def assert_same_run(graph, engine) -> None:
    """The graph's record (from its bag) is the engine's bit for bit: true states (x, y,
    u, v, r; psi through the quaternion), references, held and continuous commands,
    events, broadcasts, the leader velocity each follower used."""
    assert graph.steps == engine.steps
    for name, ev in engine.vehicles.items():
        gv = graph.vehicles[name]
        np.testing.assert_array_equal(gv.state[:, [0, 1, 3, 4, 5]], ev.state[:, [0, 1, 3, 4, 5]],
                                      err_msg=f'{name} true state')
        np.testing.assert_allclose(gv.state[:, 2], ev.state[:, 2], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(gv.reference, ev.reference, err_msg=name)
        np.testing.assert_array_equal(gv.tau_held, ev.tau_held, err_msg=name)
        np.testing.assert_array_equal(gv.tau_continuous, ev.tau_continuous, err_msg=name)
        for ch in ev.events:
            np.testing.assert_array_equal(gv.events[ch], ev.events[ch], err_msg=f'{name} {ch}')
    np.testing.assert_array_equal(graph.formation.broadcast_steps,
                                  engine.formation.broadcast_steps)
    for f, link in engine.formation.followers.items():
        np.testing.assert_array_equal(graph.formation.followers[f].leader_velocity_used,
                                      link.leader_velocity_used)


COMPENSATED = ('duration=10', 'actuator_trigger.kind=relative',
               'current={kind: constant, speed: 0.2, direction: 1.5707963267948966}',
               'sensor_noise={odometry: {u: 0.02, v: 0.02}, seed: 4}',
               'current_compensation={kind: observer, vehicles: all}')


def test_graph_equals_engine_with_current_compensation(tmp_path):
    # the observer runs inside each controller node (VehicleController), not in the plant:
    # the graph's commands and states are the engine's bit for bit
    out = tmp_path / 'run'
    graphrun.run('formation_etc', out, *COMPENSATED)
    engine = run_scenario(load_scenario('formation_etc', list(COMPENSATED)))
    graph = record_from_bag(out / 'bag')
    assert graph.steps == engine.steps == 1000
    assert_same_run(graph, engine)


#: Integral LOS in a cross current with noisy sensors (the sonar's dropouts hold a pose the
#: integral keeps integrating on), the ideal link.
ILOS = ('duration=10', 'formation.guidance=ilos', 'formation.ilos.sigma=0.2',
        'current={kind: constant, speed: 0.2, direction: 1.5707963267948966}',
        'actuator_trigger.kind=relative',
        'sensor_noise={odometry: {x: 0.1, y: 0.1, psi: 0.01}, sonar: {x: 0.5, y: 0.5, '
        'psi: 0.02, dropout: 0.2}, seed: 6}')


def test_graph_equals_engine_with_integral_los(tmp_path):
    # the guidance node runs FollowerGuidance, y_int and all: the engine's record bit for
    # bit (references, commands, events, broadcasts)
    out = tmp_path / 'run'
    graphrun.run('formation_etc', out, *ILOS)
    scenario = load_scenario('formation_etc', list(ILOS))
    assert scenario.guidance == 'ilos'
    engine = run_scenario(scenario)
    graph = record_from_bag(out / 'bag')
    assert graph.steps == engine.steps == 1000
    assert_same_run(graph, engine)
    # and the heading is not LOS's: the integral moved it
    los = run_scenario(load_scenario('formation_etc', list(ILOS) + ['formation.ilos.sigma=0']))
    assert not np.array_equal(los.vehicles['follower_1'].reference[:, 2],
                              engine.vehicles['follower_1'].reference[:, 2])


#: formation_etc_sea_compensated: every vehicle's EKF in its controller node, the followers'
#: trackers of the leader and integral LOS in their guidance nodes, the leader's current
#: compensation, the actuator trigger, and the sea (acoustic link, current, mismatch, noise).
NAVIGATED = ('duration=10',)


def test_graph_equals_engine_with_the_navigation_filter(tmp_path):
    # the controller nodes publish /<v>/navigation before their law; the broadcaster
    # and the guidance nodes read it instead of the odometry: the engine's record bit
    # for bit, and the estimates in the bag are the engine's filters' own
    out = tmp_path / 'run'
    graphrun.run('formation_etc_sea_compensated', out, *NAVIGATED)
    scenario = load_scenario('formation_etc_sea_compensated', list(NAVIGATED))
    engine = run_scenario(scenario)
    graph = record_from_bag(out / 'bag')
    assert graph.steps == engine.steps == 1000
    assert_same_run(graph, engine)
    # /<v>/navigation carries the filter's estimates: replay the filters on the bag's
    # odometry and compare (x, y, u, v, r) bit for bit
    from auv_control.controller import VehicleController
    with open_bag(out / 'bag') as bag:
        topics = {f'/{n}/{t}': _odometry() for n in engine.vehicles
                  for t in ('odom', 'navigation')}
        rows, _ = read_topics(bag, topics)
    for name in engine.vehicles:
        ctrl = VehicleController(scenario, name)
        odom = [r[1] for r in rows[f'/{name}/odom']]
        nav = np.array([r[1] for r in rows[f'/{name}/navigation']])
        assert len(nav) == 1001
        held = graph.vehicles[name].tau_held
        est = []
        for k, o in enumerate(odom):
            from auv_sim.measurement import yaw_from_quaternion
            e = ctrl.navigate(k, (o[1], o[2], yaw_from_quaternion(o[3], o[4]), o[5], o[6],
                                  o[7]))
            est.append(e)
            ctrl.navigation.predict(*held[k])
        est = np.array(est)
        np.testing.assert_array_equal(nav[:, [1, 2, 5, 6, 7]], est[:, [0, 1, 3, 4, 5]])
        # and it filtered: the estimate is nearer the truth than the odometry
        truth = engine.vehicles[name].state
        raw = np.array(odom)[:, [1, 2]]
        assert (np.abs(est[200:, :2] - truth[200:, :2]).mean()
                < 0.5 * np.abs(raw[200:] - truth[200:, :2]).mean())
