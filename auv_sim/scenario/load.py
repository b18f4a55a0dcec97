"""Load a scenario: from its file over its bases, or from a complete tree; and back."""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from auv_sim.scenario.files import _merged_tree, _override
from auv_sim.scenario.schema import Scenario
from auv_sim.scenario.sections import _NORMALIZED, _channel_to_dict, _validate
from auv_sim.validation import KeyContext

def scenario_from_dict(tree: dict, *, source: str = '',
                       _origins: dict[str, str] | None = None) -> Scenario:
    """Validate a complete scenario tree (the YAML layout of the module docstring) as it is:
    no ``base:``, no thesis defaults (:func:`load_scenario` merges those).

    Parameters
    ----------
    tree : dict
        Scenario tree; not modified.
    source : str
        Where it came from (file path), named in error messages and kept in
        ``Scenario.source``.

    Returns
    -------
    Scenario
        With ``raw`` set to the complete, normalized tree (:func:`scenario_to_dict`).

    Raises
    ------
    ScenarioError
        Unknown key, wrong type, non-finite or out-of-range value; the message names the
        source, the key and the value.
    """
    ctx = KeyContext(source, _origins)
    scenario = _validate(copy.deepcopy(tree), ctx, Path(source).stem if source else '')
    return replace(scenario, raw=scenario_to_dict(scenario))


def scenario_to_dict(scenario: Scenario) -> dict:
    """The complete tree of a scenario, in the YAML layout; plain lists, floats and strings.

    ``scenario_from_dict(scenario_to_dict(s), source=s.source) == s`` holds exactly. The
    model is written in its normalized form.
    """
    r = scenario.reference
    a = scenario.actuator_trigger
    c = scenario.communication_trigger
    vehicles = {}
    for v in scenario.vehicles:
        entry = {'initial_state': [float(x) for x in v.initial_state]}
        if v.offset is not None:
            entry['offset'] = [float(x) for x in v.offset]
        vehicles[v.name] = entry
    return {
        'scenario': scenario.name,
        'description': scenario.description,
        'dt': float(scenario.dt),
        'duration': float(scenario.duration),
        'record_every': int(scenario.record_every),
        'model': {k: float(getattr(scenario.model, k)) for k in _NORMALIZED},
        'limits': {'surge_force_limit': float(scenario.limits.surge_force_limit),
                   'yaw_moment_limit': float(scenario.limits.yaw_moment_limit)},
        'gains': {k: float(getattr(scenario.gains, k))
                  for k in ('k_r', 'k_u', 'k_delta', 'C_delta', 'k_h', 'k_g', 'omega_g')},
        'reference': {
            'kind': r.kind,
            'start': [float(x) for x in r.start],
            'segments': [[float(x) for x in seg] for seg in r.segments],
            'goal': None if r.goal is None else [float(x) for x in r.goal],
        },
        'vehicles': vehicles,
        'actuator_trigger': {'kind': a.kind, 'C': [float(x) for x in a.C],
                             'D': [float(x) for x in a.D], 'period': float(a.period),
                             'min_interval': float(a.min_interval),
                             'theta': float(a.theta), 'decay': float(a.decay),
                             'eta0': float(a.eta0)},
        'communication_trigger': {'kind': c.kind, 'A': [float(x) for x in c.A],
                                  'B': [float(x) for x in c.B], 'period': float(c.period),
                                  'min_interval': float(c.min_interval), 'signal': c.signal,
                                  'theta': float(c.theta), 'decay': float(c.decay),
                                  'eta0': float(c.eta0)},
        'formation': {'los': {'k_D1': float(scenario.los.k_D1),
                              'k_D2': float(scenario.los.k_D2)},
                      'guidance': scenario.guidance,
                      'ilos': {'sigma': float(scenario.ilos.sigma)}},
        'channel': _channel_to_dict(scenario.channel),
        'current': scenario.current.to_dict(),
        'plant_model': None if scenario.plant_model is None else
        {k: float(getattr(scenario.plant_model, k)) for k in _NORMALIZED},
        'sensor_noise': scenario.sensor_noise.to_dict(),
        'current_compensation': asdict(scenario.current_compensation),
        'navigation_filter': _filter_to_dict(scenario.navigation_filter),
        'markers_period': float(scenario.markers_period),
        'free': {'odometry_rate': scenario.free.odometry_rate,
                 'sonar_rate': scenario.free.sonar_rate},
    }


def _filter_to_dict(f) -> dict:
    return {'kind': f.kind,
            'odometry': dict(zip(('x', 'y', 'psi', 'u', 'v', 'r'), map(float, f.odometry))),
            'acceleration_noise': dict(zip(('u', 'v', 'r'),
                                           map(float, f.acceleration_noise))),
            'current_walk': float(f.current_walk), 'initial_std': float(f.initial_std),
            'sonar': dict(zip(('x', 'y', 'psi'), map(float, f.sonar))),
            'leader_process': dict(zip(('position', 'heading', 'drift'),
                                       map(float, f.leader_process))),
            'broadcast_age': f.broadcast_age}


def load_scenario(name_or_path: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Load a preset (``config/<name>.yaml``) or a path over its bases, apply overrides,
    validate.

    Parameters
    ----------
    name_or_path : str
        Preset name (see :func:`.preset_names`) or path to a YAML file.
    overrides : sequence of str
        ``key.path=value`` items (``dt=0.005``, ``vehicles.follower_1.offset=[-4,-4]``,
        ``actuator_trigger.C.0=0.2``), applied in order; values are parsed as YAML.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        File missing or unreadable, YAML syntax error, bad ``base:`` (not found, a cycle),
        bad override, or any validation failure; the message names the file (the base file
        or ``--set`` a bad value came from), the key and the value.
    """
    tree, source, origins = _merged_tree(name_or_path, overrides)
    return scenario_from_dict(tree, source=source, _origins=origins)


@dataclass(frozen=True)
class MergedTree:
    """A scenario file merged over its bases, not validated yet, with the origin of every
    key: what many scenarios that differ in a few keys start from (a sweep's points). It is
    plain data, so it can be shipped to another process or machine, which then needs
    neither the files nor to read them again."""

    tree: dict
    source: str
    origins: dict

    @classmethod
    def load(cls, name_or_path: str, overrides=()) -> 'MergedTree':
        """Merge a preset or file over its bases, with ``--set`` overrides applied.

        Raises
        ------
        ScenarioError
            As :func:`load_scenario` does, before validation.
        """
        return cls(*_merged_tree(name_or_path, overrides))

    def scenario(self, overrides=(), *, label: str = '--set') -> Scenario:
        """The validated scenario with ``overrides`` (``key=value``) applied; errors name
        ``label`` and the override a bad value came from."""
        tree = copy.deepcopy(self.tree)
        origins = dict(self.origins)
        _override(tree, origins, self.source, overrides, label)
        return scenario_from_dict(tree, source=self.source, _origins=origins)
