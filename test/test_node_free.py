"""A node in free mode configured the ROS way: the scenario keys it uses are declared
parameters of their dotted names, readable and settable through the parameter services
(what ``ros2 param`` calls) while it runs; bad values are refused with the validators'
reason, at start (exit 2, one line) and at run time (the set fails, the node goes on).

Real processes: the installed executables on a leased ROS_DOMAIN_ID; the client is
rclpy's parameter client, the one ros2cli's ``ros2 param`` is built on.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from auv_sim.graph.scenario_params import role_parameters, runtime_settable
from auv_sim.scenario import load_scenario

BIN = Path(sys.executable).parent


def test_the_controller_declares_every_key_it_reads():
    names = role_parameters(load_scenario('formation_etc'), 'controller', 'leader')
    for name in ('gains.k_u', 'actuator_trigger.C', 'actuator_trigger.D', 'model.a',
                 'limits.surge_force_limit', 'navigation_filter.odometry.x', 'dt'):
        assert name in names
    assert 'reference.segments' not in names          # a list of lists: no ROS value
    assert runtime_settable('gains.k_u') and runtime_settable('actuator_trigger.C')
    assert not runtime_settable('model.a') and not runtime_settable('actuator_trigger.kind')


@pytest.fixture
def client(rosprocs, monkeypatch):
    import rclpy
    from rclpy.parameter_client import AsyncParameterClient

    # for this test alone: a domain left in the environment after its lease is gone
    # would be taken for the process's own by the launch tests' environment changes
    monkeypatch.setenv('ROS_DOMAIN_ID', str(rosprocs.domain_id))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=rosprocs.domain_id)
    node = rclpy.create_node('param_test_client', context=context)

    def call(target, method, *args):
        cli = AsyncParameterClient(node, target)
        assert cli.wait_for_services(timeout_sec=30.0), f'{target}: no parameter services'
        future = getattr(cli, method)(*args)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(node)
        ex.spin_until_future_complete(future, timeout_sec=30.0)
        ex.remove_node(node)
        assert future.done(), f'{target}.{method}: no answer'
        return future.result()

    yield call
    node.destroy_node()
    rclpy.shutdown(context=context)


def test_param_get_set_at_run_time(rosprocs, client):
    from rclpy.parameter import Parameter, parameter_value_to_python

    ctrl = rosprocs.start('controller', [
        str(BIN / 'controller'), '--ros-args', '-r', '__node:=auv_controller',
        '-p', 'scenario:=track_etc', '-p', 'vehicle:=auv', '-p', 'mode:=free',
        '-p', 'gains.k_u:=4'])
    listed = client('auv_controller', 'list_parameters', [], 10).result.names
    for name in ('gains.k_u', 'actuator_trigger.C', 'model.a', 'mode', 'scenario'):
        assert name in listed
    got = client('auv_controller', 'get_parameters', ['gains.k_u', 'actuator_trigger.C'])
    k_u, C = (parameter_value_to_python(v) for v in got.values)
    assert k_u == 4 and list(C) == [0.1, 0.1]       # -p over the preset; the preset

    def set_(name, value):
        res = client('auv_controller', 'set_parameters', [Parameter(name, value=value)])
        return res.results[0]

    ok = set_('gains.k_u', 6.5)
    assert ok.successful, ok.reason
    assert parameter_value_to_python(client('auv_controller', 'get_parameters',
                                            ['gains.k_u']).values[0]) == 6.5
    ctrl.wait_for_log('parameter gains.k_u: 4.0 -> 6.5 (from the next sample)', 10)
    bad = set_('gains.k_u', -1.0)
    assert not bad.successful and 'gains.k_u' in bad.reason and '-1.0' in bad.reason
    fixed = set_('model.a', 0.2)
    assert not fixed.successful and 'restart' in fixed.reason
    assert set_('actuator_trigger.C', [0.2, 0.2]).successful
    assert ctrl.alive(), ctrl.tail()
    assert ctrl.stop() == 0, ctrl.tail()


@pytest.mark.parametrize('args, words', [
    (['-p', 'gains.k_u:=-2.0'], ['gains.k_u', '-2.0']),
    (['-p', 'actuator_trigger.C:=[0.1]'], ['actuator_trigger.C']),
    (['-p', 'mode:=fast'], ["mode='fast'", 'lockstep, free']),
    (['-p', 'wrench_scale:=[1.0]'], ['wrench_scale']),
])
def test_bad_free_parameters_exit_2_naming_them(rosprocs, args, words):
    proc = rosprocs.start('controller', [
        str(BIN / 'controller'), '--ros-args', '-p', 'scenario:=track_etc',
        '-p', 'vehicle:=auv', '-p', 'mode:=free', *args])
    code = proc.wait(60)
    log = proc.log()
    assert code == 2, log
    assert 'Traceback' not in log, log
    line, = [l for l in log.splitlines() if l.startswith('error:')]
    for w in words:
        assert w in line, line
