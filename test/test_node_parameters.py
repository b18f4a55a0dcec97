"""A node started by hand with a bad parameter stops with exit 2 and one line naming the
parameter and the value, never a traceback; the ``scenario`` parameter also takes a preset
name or a scenario file's path (auv_sim.graph.ros_params.scenario_parameter).

Real processes, the installed node executables, each on its own leased domain.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from auv_sim.graph.ros_params import GraphConfigError, scenario_json, scenario_parameter
from auv_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
BIN = Path(__import__('sys').executable).parent
#: The lockstep executables and a vehicle each serves in track_etc / formation_etc.
LOCKSTEP = [('plant', ''), ('controller', 'auv'), ('leader_broadcaster', 'leader'),
            ('follower_guidance', 'follower_1'), ('acoustic_channel', '')]


def run_bad(rosprocs, exe: str, *ros_args: str, timeout: float = 60.0) -> str:
    proc = rosprocs.start(exe, [str(BIN / exe), '--ros-args', *ros_args])
    code = proc.wait(timeout)
    log = proc.log()
    assert code == 2, f'{exe} exited {code}:\n{log}'
    assert 'Traceback' not in log, log
    return log


@pytest.mark.parametrize('exe, vehicle', LOCKSTEP)
def test_an_unknown_preset_is_named(rosprocs, exe, vehicle):
    args = ['-p', 'scenario:=no_such_preset'] + (['-p', f'vehicle:={vehicle}'] if vehicle else [])
    log = run_bad(rosprocs, exe, *args)
    line, = [l for l in log.splitlines() if l.startswith('error:')]
    assert "parameter scenario='no_such_preset'" in line
    assert 'no such scenario preset or file' in line


@pytest.mark.parametrize('value', ['config/track_etc.yaml', 'track_etc',
                                   str(REPO / 'config' / 'track_etc.yaml')])
def test_a_preset_or_a_file_is_read_then_the_vehicle_checked(rosprocs, value):
    """The scenario parses (a preset, a path relative to the node's folder, an absolute
    path): what stops the node is the next parameter, a vehicle track_etc does not have."""
    log = run_bad(rosprocs, 'controller', '-p', f'scenario:={value}', '-p', 'vehicle:=nobody')
    assert "parameter vehicle='nobody' is not one of ['auv']" in log


def test_json_text_on_the_command_line_is_refused_by_rcl_in_one_line(rosprocs):
    """rcl reads a -p value as YAML; a mapping is no parameter value (rcl's own error)."""
    log = run_bad(rosprocs, 'controller', '-p', 'scenario:={"dt": 0.01}', '-p',
                  'vehicle:=auv')
    line, = [l for l in log.splitlines() if l.startswith('error:')]
    assert "Couldn't parse parameter override rule" in line and 'params file' in line


@pytest.mark.parametrize('exe, args, words', [
    ('controller', ['-p', 'scenario:=track_etc', '-p', 'vehicle:=auv', '-p',
                    'recording:=maybe'], "parameter 'recording' to 'maybe'"),
    ('recorder', ['-p', 'qos_depth:=deep'], "parameter 'qos_depth' to 'deep'"),
    ('discovery_server', ['-p', 'linger:=abc'], "parameter 'linger' to 'abc'"),
])
def test_a_value_of_the_wrong_type_is_named(rosprocs, exe, args, words):
    """rclpy refuses a -p value of another type than the declared default's."""
    log = run_bad(rosprocs, exe, *args)
    line, = [l for l in log.splitlines() if l.startswith('error:')]
    assert 'InvalidParameterTypeException' in line and words in line


def test_a_command_line_rcl_refuses_ends_the_recorder_in_one_line(rosprocs):
    log = run_bad(rosprocs, 'recorder', '-p', 'topics:={x')
    line, = [l for l in log.splitlines() if l.startswith('error:')]
    assert "Couldn't parse parameter override rule: '-p topics:={x'" in line


def test_an_empty_scenario_is_named(rosprocs):
    log = run_bad(rosprocs, 'controller', '-p', 'vehicle:=auv')
    assert 'parameter scenario is empty' in log


# -- the parameter's forms, without ROS ----------------------------------------------------

def test_the_three_forms_give_one_scenario():
    by_name = load_scenario('track_etc')
    from_json = scenario_parameter(scenario_json(by_name), 'n')
    from_file = scenario_parameter(str(REPO / 'config' / 'track_etc.yaml'), 'n')
    assert scenario_json(from_json) == scenario_json(by_name) == scenario_json(from_file)


@pytest.mark.parametrize('text, words', [
    ('', 'parameter scenario is empty'),
    ('{"dt": ', "parameter scenario='{\"dt\": ': not JSON"),
    (json.dumps({'dt': 0.01}), 'parameter scenario='),
    ('nope', "parameter scenario='nope': 'nope': no such scenario preset or file"),
])
def test_bad_values_are_named(text, words):
    with pytest.raises(GraphConfigError, match='node n: ') as err:
        scenario_parameter(text, 'n')
    assert words in str(err.value)
