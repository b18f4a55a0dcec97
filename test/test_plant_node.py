"""Plant and lockstep-node parameters, with the real node processes: bad values stop the
node before it does anything, with exit code 2 and a message naming the parameter."""
from __future__ import annotations

import pytest

from auv_sim.graph import ros_params
from auv_sim.scenario import load_scenario


@pytest.fixture
def params_dir(tmp_path):
    scenario = load_scenario('formation_etc', ['duration=1'])
    return ros_params.write_params_files(scenario, tmp_path / 'params')


@pytest.mark.parametrize('node,module,override,needle', [
    ('plant', 'auv_sim.graph.plant_node', 'recorder_max_lag:=1000', 'recorder_max_lag=1000'),
    ('plant', 'auv_sim.graph.plant_node', 'recorder_max_lag:=-1', 'recorder_max_lag=-1'),
    ('plant', 'auv_sim.graph.plant_node', 'scheduling:=fifo', "scheduling='fifo'"),
    ('leader_controller', 'auv_control.controller_node', 'scheduling:=realtime',
     "scheduling='realtime'"),
])
def test_bad_parameter_exits_2_naming_it(rosprocs, params_dir, node, module, override,
                                         needle):
    proc = rosprocs.python(node, module, '--ros-args', '-r', f'__node:={node}',
                           '--params-file', str(params_dir[node]), '-p', override)
    assert proc.wait(60) == 2, proc.tail()
    assert needle in proc.log(), proc.tail()


def test_recorder_refuses_an_unknown_scheduling(rosprocs, tmp_path):
    proc = rosprocs.python('recorder', 'auv_sim.graph.recorder_node', '--ros-args',
                           '-p', 'topics:=["/a"]', '-p', f'output:={tmp_path / "bag"}',
                           '-p', 'scheduling:=fifo')
    assert proc.wait(60) == 2, proc.tail()
    assert "scheduling='fifo'" in proc.log(), proc.tail()
