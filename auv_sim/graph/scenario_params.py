"""The scenario keys a node uses, as ROS parameters of their dotted names.

A node started by hand (``ros2 run auv_etc controller``) on a user's own simulator or
vehicle is configured the ROS way: every scenario key its role reads is also a declared
parameter named by the key (``gains.k_u``, ``actuator_trigger.C``,
``communication_trigger.A``, ``formation.los.k_D1``; the vehicle's ``offset`` for
``vehicles.<name>.offset``), with the scenario's value as its default. So

- ``ros2 param list`` / ``get`` show what the node runs with;
- ``-p gains.k_u:=4.0`` or a params YAML (``<node>: ros__parameters:``) overrides the
  scenario named by the ``scenario`` parameter;
- ``ros2 param set`` changes a gain or a trigger threshold while the node runs
  (:data:`RUNTIME`): the change is validated as a scenario edit and applied from the next
  sample; other keys (the model, dt, a trigger's ``kind``) need a restart, and a set is
  refused with that reason.

Every value is checked by the scenario's own validators (one validation, the one the
scenario files get): a bad value ends the node with exit 2 and one line naming the
parameter and the value. Parameters are declared with dynamic typing, so ``-p
gains.k_u:=4`` (an integer) is the number it means.

Only keys a ROS parameter can hold are declared: numbers, strings, booleans and flat lists
of numbers; a trajectory's segments (a list of lists) stay in the scenario.
"""
from __future__ import annotations

import array
import copy
import math

from auv_sim.graph.ros_params import GraphConfigError
from auv_sim.scenario import AuvEtcError, Scenario
from auv_sim.scenario.load import scenario_from_dict, scenario_to_dict

#: The sections each role reads; ``offset`` is the vehicle's own ``vehicles.<v>.offset``.
ROLE_KEYS = {
    'controller': ('dt', 'model', 'limits', 'gains', 'actuator_trigger',
                   'current_compensation', 'navigation_filter', 'reference'),
    'guidance': ('dt', 'model', 'formation', 'navigation_filter.sonar',
                 'navigation_filter.leader_process', 'navigation_filter.broadcast_age',
                 'communication_trigger.signal',
                 'offset'),
    'broadcaster': ('dt', 'model', 'communication_trigger', 'reference'),
}

#: Keys that may change while a node runs (``ros2 param set``): gains and thresholds.
RUNTIME = ('gains.', 'actuator_trigger.C', 'actuator_trigger.D',
           'actuator_trigger.theta', 'actuator_trigger.decay', 'actuator_trigger.min_interval',
           'actuator_trigger.period', 'communication_trigger.A', 'communication_trigger.B',
           'communication_trigger.theta', 'communication_trigger.decay',
           'communication_trigger.min_interval', 'communication_trigger.period',
           'formation.los.', 'formation.ilos.', 'offset')


def _ros_value(value):
    """The value as a ROS parameter holds it, or None when it cannot hold it."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list) and value:
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
        if all(isinstance(v, str) for v in value):
            return list(value)
    return None


def _plain(value):
    """A parameter's value as the scenario tree holds it (rclpy gives arrays)."""
    if isinstance(value, (array.array, tuple, list)):
        return list(value)
    return value


def _leaves(tree, prefix: str):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, f'{prefix}.{key}' if prefix else key)
    else:
        yield prefix, tree


def _tree_path(name: str, vehicle: str) -> list[str]:
    return ['vehicles', vehicle, 'offset'] if name == 'offset' else name.split('.')


def role_parameters(scenario: Scenario, role: str, vehicle: str = '') -> dict:
    """``{dotted name: value}`` of the keys ``role`` reads, as ROS parameter values."""
    tree = scenario_to_dict(scenario)
    out = {}
    for section in ROLE_KEYS[role]:
        if section == 'offset':
            entry = tree['vehicles'].get(vehicle, {})
            if entry.get('offset') is not None:
                out['offset'] = [float(v) for v in entry['offset']]
            continue
        node = tree
        for part in section.split('.'):
            node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            continue
        for name, value in _leaves(node, section):
            value = _ros_value(value)
            if value is not None:
                out[name] = value
    return out


def with_values(scenario: Scenario, values: dict, vehicle: str, source: str) -> Scenario:
    """The scenario with ``values`` (dotted name -> value) in place, validated.

    Raises
    ------
    GraphConfigError
        A value the scenario validators refuse: the message names ``source``, the
        parameter and the value, and the validators' reason.
    """
    tree = copy.deepcopy(scenario_to_dict(scenario))
    for name, value in values.items():
        node = tree
        path = _tree_path(name, vehicle)
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = list(value) if isinstance(value, (list, tuple)) else value
    try:
        return scenario_from_dict(tree, source=scenario.source)
    except AuvEtcError as err:
        shown = ', '.join(f'{n}={v!r}' for n, v in values.items())
        raise GraphConfigError(f'{source}: parameter {shown}: {err}') from err


def runtime_settable(name: str) -> bool:
    """Whether the key ``name`` may change while a node runs."""
    return any(name == p or (p.endswith('.') and name.startswith(p)) for p in RUNTIME)


def declare(node, scenario: Scenario, role: str, vehicle: str = '') -> Scenario:
    """Declare the role's keys on ``node`` (defaults: the scenario's values) and return
    the scenario with what ``-p`` or a params file gave in place (validated).

    Raises
    ------
    GraphConfigError
        A given value the validators refuse (exit 2 in the node).
    """
    from rcl_interfaces.msg import ParameterDescriptor

    defaults = role_parameters(scenario, role, vehicle)
    given = {}
    for name, default in defaults.items():
        descriptor = ParameterDescriptor(
            dynamic_typing=True,
            description=f'scenario key {name}' + ('' if runtime_settable(name)
                                                  else ' (restart to change)'))
        value = _plain(node.declare_parameter(name, default, descriptor).value)
        if value != default:
            given[name] = value
    if not given:
        return scenario
    return with_values(scenario, given, vehicle, f'node {node.get_name()}')


class RuntimeParameters:
    """``ros2 param set`` of the role's keys while the node runs.

    Registered on the node after :func:`declare`; each set is validated as a scenario
    edit (:func:`with_values`) and refused, with the validators' reason, when bad or when
    the key needs a restart. An accepted one is logged (``/rosout``, which the recorder
    keeps) and left in ``pending``, for the node to apply at its next sample.
    """

    def __init__(self, node, scenario: Scenario, role: str, vehicle: str = '') -> None:
        self.node = node
        self.scenario = scenario
        self.role = role
        self.vehicle = vehicle
        self.names = frozenset(role_parameters(scenario, role, vehicle))
        self.pending: Scenario | None = None
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        changes = {p.name: _plain(p.value) for p in params if p.name in self.names}
        if not changes:
            return SetParametersResult(successful=True)
        fixed = [n for n in changes if not runtime_settable(n)]
        if fixed:
            return SetParametersResult(successful=False, reason=(
                f'{", ".join(fixed)} cannot change while the node runs: restart it with '
                f'the new value'))
        base = self.pending or self.scenario
        try:
            new = with_values(base, changes, self.vehicle, f'node {self.node.get_name()}')
        except GraphConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        old = role_parameters(base, self.role, self.vehicle)
        for name, value in changes.items():
            self.node.get_logger().info(f'parameter {name}: {old.get(name)!r} -> {value!r} '
                                        f'(from the next sample)')
        self.pending = new
        return SetParametersResult(successful=True)

    def take(self) -> Scenario | None:
        """The accepted new scenario, once (None when nothing changed)."""
        new, self.pending = self.pending, None
        if new is not None:
            self.scenario = new
        return new
