"""auv_sim.launcher pure parts: CPU placement by lane."""
from __future__ import annotations

import pytest

from auv_sim import ros_params
from auv_sim.launcher import cpu_placement
from auv_sim.scenario import load_scenario


def _nodes(preset):
    return ros_params.graph_nodes(load_scenario(preset), recording=True)


def test_two_cpus_formation_plant_lane_and_follower_lanes():
    got = cpu_placement(_nodes('formation_etc'), {1, 0})
    # the second follower's lane shares CPU 1: its guidance runs on the plant's CPU
    assert got == {'plant': (0,), 'leader_controller': (0,), 'leader_broadcaster': (0,),
                   'recorder': (0,),
                   'follower_1_guidance': (1,), 'follower_1_controller': (1,),
                   'follower_2_guidance': (0,), 'follower_2_controller': (1,)}


def test_more_cpus_one_per_follower_lane_then_the_recorder():
    got = cpu_placement(_nodes('formation_etc'), [4, 7, 9, 12])
    assert got['plant'] == got['leader_controller'] == got['leader_broadcaster'] == (4,)
    assert got['follower_1_guidance'] == got['follower_1_controller'] == (7,)
    assert got['follower_2_guidance'] == got['follower_2_controller'] == (9,)
    assert got['recorder'] == (12,)
    # three CPUs: no spare one, the recorder goes with the plant
    assert cpu_placement(_nodes('formation_etc'), [0, 1, 2])['recorder'] == (0,)


@pytest.mark.parametrize('preset', ['stabilize', 'track_etc'])
def test_single_vehicle_recorder_gets_the_other_cpu(preset):
    assert cpu_placement(_nodes(preset), [0, 1]) == {'plant': (0,), 'auv_controller': (0,),
                                                    'recorder': (1,)}


def test_one_cpu_pins_nothing():
    assert cpu_placement(_nodes('formation_etc'), [3]) == {}


def test_every_node_is_placed():
    nodes = _nodes('formation')
    assert set(cpu_placement(nodes, [0, 1])) == {n.name for n in nodes}
