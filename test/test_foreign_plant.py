"""The free-running controller node on a plant that is not ours (test/foreign_plant.py: a
plain rclpy node, its own RK4 of (38)/(40), default QoS), at 2x real time with /clock and
use_sim_time: the tracking error and the event counts come out close to the engine's.

Real processes: the installed ``controller`` executable and the foreign plant, on a leased
ROS_DOMAIN_ID.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from auv_control.reference import ScheduledReference
from auv_sim.engine.run import run_scenario
from auv_sim.scenario import load_scenario

HERE = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
DURATION = 50.0
#: The window the errors are compared over: converged, s.
SETTLED = 35.0


def _errors(states, scenario):
    ref = ScheduledReference.from_scenario(scenario)
    dt_ns = round(scenario.dt * 1e9)
    out = []
    for k, s in enumerate(states):
        r = ref.at_time_ns(k * dt_ns, dt_ns)
        out.append(np.hypot(s[0] - r[0], s[1] - r[1]))
    return np.asarray(out)


@pytest.mark.parametrize('preset', ['track_etc'])
def test_foreign_plant_at_2x_tracks_as_the_engine(rosprocs, tmp_path, preset):
    sc = load_scenario(preset, [f'duration={DURATION}'])
    m, lim = sc.model, sc.limits
    ctrl = rosprocs.start('controller', [
        str(BIN / 'controller'), '--ros-args', '-p', f'scenario:={preset}',
        '-p', 'vehicle:=auv', '-p', 'mode:=free', '-p', 'use_sim_time:=true',
        # the reference starts at the plant's t = 0, as the engine's does; by default it
        # would start at the first sample the controller takes, and one lost to discovery
        # shifts the whole reference by a step (0.08 s late: 0.09 m of mean error)
        '-p', 'time_zero:=0.0'])
    out = tmp_path / 'plant.json'
    plant = rosprocs.python('foreign_plant', str(HERE / 'foreign_plant.py'),
                            '--duration', str(DURATION), '--rate', '2', '--dt', str(sc.dt),
                            '--model', *map(str, (m.a, m.b, m.c, m.d, m.kappa)),
                            '--limits', str(lim.surge_force_limit), str(lim.yaw_moment_limit),
                            '--initial', *map(str, sc.vehicles[0].initial_state),
                            '--out', str(out))
    assert plant.wait(DURATION / 2 + 60) == 0, plant.tail()
    assert ctrl.alive(), ctrl.tail()
    assert ctrl.stop() == 0, ctrl.tail()
    run = json.loads(out.read_text())
    engine = run_scenario(sc).vehicles['auv']
    e_free = _errors(run['states'], sc)
    e_engine = np.hypot(engine.error[:, 0], engine.error[:, 1])
    # the mean position error once converged, and the final one (the transient from 21 m
    # runs at saturation, where one late command moves the trajectory by tenths of a metre)
    settled = round(SETTLED / sc.dt)
    np.testing.assert_allclose(e_free[settled:].mean(), e_engine[settled:].mean(),
                               atol=0.05)
    np.testing.assert_allclose(e_free[-1], e_engine[-1], atol=0.05)
    counts = [sum(1 for c in run['received'] if c[0] == ch) for ch in (0, 1)]
    for got, want in zip(counts, (len(engine.events['tau_u']), len(engine.events['tau_r']))):
        assert abs(got - want) <= 0.2 * want, (counts, want)
    # each command answers an odometry stamp of the plant's, on the plant's step grid
    dt_ns = round(sc.dt * 1e9)
    assert all(stamp % dt_ns == 0 for _, stamp, _, _ in run['received'])
