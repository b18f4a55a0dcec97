"""``<node>: ros__parameters:`` files of a scenario's graph (:mod:`auv_sim.graph_plan`).

The scenario travels as one string parameter (``scenario``) that the node turns back into a
:class:`~auv_sim.scenario.schema.Scenario` (:func:`scenario_parameter`): the JSON text
``auv-etc run`` writes into the params files, or, for a node started by hand, a preset name
or the path of a scenario file (``-p scenario:=track_etc``, ``-p
scenario:=config/track_etc.yaml``). JSON text cannot be given with ``-p`` on the command
line: rcl reads a ``-p`` value as YAML, and a mapping is no parameter value it accepts
("Couldn't parse parameter override rule"); a params file takes it as a string.
"""
from __future__ import annotations

import json
from pathlib import Path

import yaml

from auv_sim.graph_plan import GraphNode, graph_nodes, topic_plan
from auv_sim.scenario import AuvEtcError, Scenario


class GraphConfigError(AuvEtcError):
    """A node was started with parameters that do not describe a graph of this package."""


def scenario_parameter(text: str, node: str) -> Scenario:
    """The scenario a node's ``scenario`` parameter names.

    Parameters
    ----------
    text : str
        JSON text of a scenario tree (what :func:`scenario_json` writes; it starts with
        ``{``), a preset name (``auv-etc list``) or the path of a YAML or JSON scenario file.
    node : str
        The node's name, for the error message.

    Raises
    ------
    GraphConfigError
        Empty, JSON that does not parse, or a tree, preset or file that is no valid
        scenario: one line naming the node, the parameter and the value (the cause of a
        scenario error keeps its file, key and value).
    """
    from auv_sim.scenario import load_scenario, scenario_from_dict

    shown = text if len(text) <= 80 else text[:77] + '...'
    if not text.strip():
        raise GraphConfigError(
            f'node {node}: parameter scenario is empty: give a preset name (auv-etc list), '
            'the path of a scenario file, or the JSON text auv-etc run writes')
    try:
        if text.lstrip().startswith('{'):
            try:
                tree = json.loads(text)
            except json.JSONDecodeError as err:
                raise GraphConfigError(
                    f'node {node}: parameter scenario={shown!r}: not JSON ({err})') from err
            return scenario_from_dict(tree)
        return load_scenario(text)
    except GraphConfigError:
        raise
    except AuvEtcError as err:
        raise GraphConfigError(f'node {node}: parameter scenario={shown!r}: {err}') from err


def scenario_json(scenario: Scenario) -> str:
    """The scenario as the nodes' ``scenario`` parameter carries it: the complete tree of
    :func:`~auv_sim.scenario.load.scenario_to_dict` as JSON, keys sorted."""
    from auv_sim.scenario import scenario_to_dict

    return json.dumps(scenario_to_dict(scenario), sort_keys=True)


def node_parameters(scenario: Scenario, node: GraphNode, recording: bool = True,
                    extra: dict | None = None) -> dict:
    """``{node.name: {'ros__parameters': {...}}}`` for one node."""
    params: dict = {}
    if node.role == 'recorder':
        plan = topic_plan(scenario, recording=True)
        params['topics'] = [t.name for t in plan.values()]
        params['types'] = [t.type for t in plan.values()]
    else:
        params['scenario'] = scenario_json(scenario)
        params['recording'] = bool(recording)
        if node.vehicle:
            params['vehicle'] = node.vehicle
    if extra:
        params.update(extra)
    return {node.name: {'ros__parameters': params}}


def write_params_files(scenario: Scenario, directory: Path, recording: bool = True,
                       extra: dict[str, dict] | None = None) -> dict[str, Path]:
    """One ``<node>.params.yaml`` per node in ``directory``; returns node name -> path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = {}
    for node in graph_nodes(scenario, recording):
        data = node_parameters(scenario, node, recording, (extra or {}).get(node.name))
        path = directory / f'{node.name}.params.yaml'
        path.write_text(yaml.safe_dump(data, sort_keys=False, width=1 << 20))
        out[node.name] = path
    return out
