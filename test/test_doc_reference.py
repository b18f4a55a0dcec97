"""The reference pages generated from the code (doc/_tools/cli_reference.py and
node_reference.py): each page against the code it documents, read another way.

The command line: every option of every real parser, as ``auv-etc ... --help`` prints it
through the console script's own dispatch, is on cli.md with its help, default and
choices, and the exit codes and the one-JSON-object output are those the commands give.
The nodes: every topic of every preset's plan is on nodes.md with its type, under its
publisher and its readers; the QoS stated is the profile objects'; the parameters, their
types and defaults, and the frames are those of the nodes as rclpy builds them (in a child
process, with the project's ROS environment).
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'doc' / '_tools'))

import cli_reference  # noqa: E402
import node_reference  # noqa: E402

from auv_sim import cli, graph_plan  # noqa: E402
from auv_sim.scenario import load_scenario, preset_names  # noqa: E402


@pytest.fixture(scope='module')
def cli_page() -> str:
    return cli_reference.render()['cli.md']


@pytest.fixture(scope='module')
def nodes_page() -> str:
    return node_reference.render()['nodes.md']


def sections(page: str, level: str = '###') -> dict[str, str]:
    """Heading -> its text, up to the next heading of the same level or above."""
    out, name, lines = {}, None, []
    for line in page.splitlines():
        if re.match(r'#{1,%d} ' % len(level), line):
            if name is not None:
                out[name] = '\n'.join(lines)
            name, lines = (line[len(level) + 1:] if line.startswith(level + ' ')
                           else None), []
        elif name is not None:
            lines.append(line)
    if name is not None:
        out[name] = '\n'.join(lines)
    return out


def plain(text: str) -> str:
    """MyST text without its escapes, whitespace collapsed."""
    return ' '.join(re.sub(r'\\(.)', r'\1', text).split())


@pytest.mark.parametrize('module, page', [(cli_reference, 'cli.md'),
                                          (node_reference, 'nodes.md')])
def test_render_returns_its_page(module, page):
    pages = module.render()
    assert list(pages) == [page]
    assert pages[page].startswith('## ') and pages[page].endswith('\n')


# -- the command line -----------------------------------------------------------------------

def help_text(argv, capsys) -> str:
    code = cli.main([*argv, '--help'])
    out = capsys.readouterr().out
    assert code == 0, argv
    return out


def parse_help(text: str):
    """(subcommands, positionals, option flags) of an argparse help text."""
    section, subcommands, positionals, flags = None, [], [], []
    for line in text.splitlines():
        if line and not line.startswith(' '):
            section = line[:-1] if line.endswith(':') else None
            continue
        head = line[2:].split('  ')[0] if line.startswith('  ') else ''
        if section == 'positional arguments':
            if re.match(r'^ {4}\S', line):
                subcommands.append(line.split()[0])
            elif re.match(r'^ {2}\S', line):
                positionals.append(line.split()[0])
        elif section == 'options' and re.match(r'^ {2}-', line):
            flags += [part.split()[0] for part in head.strip().split(', ')]
    return subcommands, positionals, flags


def command_paths(capsys) -> list[tuple[str, ...]]:
    """Every command, found by reading the help each one prints."""
    paths, todo = [], [()]
    while todo:
        path = todo.pop(0)
        paths.append(path)
        subcommands, _, _ = parse_help(help_text(path, capsys))
        todo += [path + (name,) for name in subcommands]
    return paths


def test_every_option_the_commands_print_in_their_help_is_on_the_page(cli_page, capsys):
    pages = sections(cli_page)
    paths = command_paths(capsys)
    assert {p[0] for p in paths if p} == {'sim', 'show', 'list', *cli.DELEGATED}
    assert ('study', 'plot') in paths
    for path in paths:
        name = ' '.join(('auv-etc',) + path)
        assert name in pages, name
        subcommands, positionals, flags = parse_help(help_text(path, capsys))
        section = pages[name]
        for sub in subcommands:
            assert f'[`{sub}`](#{cli_reference._anchor(name + " " + sub)})' in section
        for positional in positionals:
            assert re.search(r'^`\[?%s\b' % re.escape(positional), section, re.M), \
                (name, positional)
        assert flags, name
        for flag in flags:
            assert re.search(r'^`[^`]*%s\b' % re.escape(flag), section, re.M), (name, flag)


def real_parsers():
    """The parser objects, each from its own module."""
    from auv_sim.bags import report
    from auv_sim.graph import launcher, replay
    from auv_sim.study import sweep

    top = cli._parser()
    sub = next(a for a in top._actions if a.__class__.__name__ == '_SubParsersAction')
    return {'auv-etc': top, 'auv-etc sim': sub.choices['sim'],
            'auv-etc show': sub.choices['show'], 'auv-etc list': sub.choices['list'],
            'auv-etc run': launcher._parser(), 'auv-etc replay': replay.build_parser(),
            'auv-etc report': report.build_parser(), 'auv-etc sweep': sweep.parser()}


@pytest.mark.parametrize('command', list(real_parsers()))
def test_each_argument_is_documented_with_its_help_default_and_choices(cli_page, command):
    parser = real_parsers()[command]
    lines = sections(cli_page)[command].splitlines()
    assert parser.format_usage().split()[1:3] == plain(
        '\n'.join(lines[lines.index('```text') + 1:lines.index('```')])).split()[1:3]
    documented = 0
    for action in parser._actions:
        if action.__class__.__name__ == '_SubParsersAction':
            documented += 1
            assert re.search(r'^`%s \.\.\.`$' % action.metavar, '\n'.join(lines), re.M)
            continue
        first = action.option_strings[0] if action.option_strings else (
            action.metavar or action.dest)
        term = next(i for i, line in enumerate(lines)
                    if line.startswith('`') and re.search(
                        r'[`\[ ]%s\b' % re.escape(first), line))
        body = plain(lines[term + 1])
        assert body.startswith(': ')
        if action.help:
            assert ' '.join(action.help.split()) in body, (command, first)
        for choice in action.choices or ():
            assert f'`{choice}`' in body
        default = action.default
        if (action.nargs != 0 and default is not None and default is not False
                and default not in ('', [])):
            assert f'Default: `{default}`' in body, (command, first)
        else:
            assert 'Default:' not in body, (command, first)
        documented += 1
    assert documented == sum(1 for line in lines if line.startswith(': '))


EXIT_CASES = [
    (['list'], 0),
    (['sim', 'no_such_preset'], 2),
    (['show', 'track_etc', '--set', 'dt=-1'], 2),
    (['run', 'no_such_preset'], 2),
    (['replay', '/nonexistent/bag'], 2),
    (['report', '/nonexistent/bag'], 2),
    (['sweep', 'track_etc'], 2),                  # --out is required
    (['study', 'plot', '/nonexistent/study'], 2),
]


@pytest.mark.parametrize('argv, code', EXIT_CASES, ids=[' '.join(a) for a, _ in EXIT_CASES])
def test_exit_codes_are_those_the_commands_return(cli_page, argv, code, capsys):
    assert cli.main(list(argv)) == code
    capsys.readouterr()
    table = sections(cli_page, '##')['Exit codes']
    row = next(line for line in table.splitlines() if line.startswith(f'| {code} |'))
    assert f'`auv-etc {argv[0]}`' in row


def test_json_prints_one_object_as_the_page_says(cli_page, capsys):
    output = sections(cli_page, '##')['Output']
    listed = re.findall(r'\[`(auv-etc [a-z]+)`\]', output)
    with_json = [' '.join(('auv-etc',) + p) for p in command_paths(capsys)
                 if '--json' in parse_help(help_text(p, capsys))[2]]
    assert listed == with_json and 'auv-etc sim' in listed
    assert cli.main(['sim', 'track_etc', '--set', 'duration=1', '--json']) == 0
    out = capsys.readouterr().out
    assert json.loads(out)['scenario'] == 'track_etc' and out.count('\n') == 1


def test_node_executables_are_named_and_sent_to_the_nodes_page(cli_page):
    from importlib import metadata

    scripts = {ep.name for ep in metadata.distribution('auv_etc').entry_points
               if ep.group == 'console_scripts'} - {'auv-etc'}
    text = sections(cli_page, '##')['Node executables']
    assert set(re.findall(r'`([a-z_]+)`', text.split(':')[0])) == scripts
    assert '(nodes.md)' in text


def test_a_delegated_command_without_a_parser_stops_the_build(monkeypatch):
    parsers = dict(cli_reference.DELEGATED_PARSERS)
    del parsers['report']
    monkeypatch.setattr(cli_reference, 'DELEGATED_PARSERS', parsers)
    with pytest.raises(cli_reference.ReferenceError, match='report'):
        cli_reference.render()


def test_a_parser_of_another_command_stops_the_build(monkeypatch):
    parsers = dict(cli_reference.DELEGATED_PARSERS, sweep='auv_sim.bags.report:build_parser')
    monkeypatch.setattr(cli_reference, 'DELEGATED_PARSERS', parsers)
    with pytest.raises(cli_reference.ReferenceError, match="auv-etc sweep.*'auv-etc report'"):
        cli_reference.render()


# -- the nodes: topics ----------------------------------------------------------------------

def candidates(scenario, topic: str) -> set[str]:
    """The names a topic can have on the page: each vehicle's name as <vehicle>, or as
    <follower> / <leader> for a follower / the leader."""
    out = {topic}
    for v in scenario.vehicles:
        kinds = ['<vehicle>', '<follower>' if v.is_follower else '<leader>']
        for kind in kinds:
            pattern = re.compile(r'(?<=/)%s(?=/|_controller/|_guidance/)' % re.escape(v.name))
            if pattern.search(topic):
                out.add(pattern.sub(kind, topic))
    return out - ({topic} if len(out) > 1 else set())


def entry(text: str, names: set[str]) -> str | None:
    """The body of the definition-list entry whose term is one of ``names``."""
    lines = text.splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.strip('`') in names and line.startswith('`'):
            return lines[i + 1]
    return None


@pytest.mark.parametrize('preset', preset_names())
def test_every_topic_of_a_preset_is_on_the_page_under_its_nodes(nodes_page, preset):
    sc = load_scenario(preset)
    exe = {n.name: n.executable for n in graph_plan.graph_nodes(sc, recording=True)}
    topics = sections(nodes_page, '##')['Topics']
    nodes = sections(nodes_page)
    for name, spec in graph_plan.topic_plan(sc, recording=True).items():
        names = candidates(sc, name)
        body = entry(topics, names)
        assert body is not None and body.startswith(f': `{spec.type}`'), (name, names)
        assert f'Published by `{exe[spec.publisher]}`' in body
        published = nodes[exe[spec.publisher]].split('Subscribes:')[0]
        assert entry(published, names).startswith(f': `{spec.type}`'), name
        for reader in spec.subscribers:
            section = nodes[exe[reader]]
            read = section.split('Subscribes:')[1].split('Parameters:')[0]
            assert entry(read, names).startswith(
                f': `{spec.type}` from `{exe[spec.publisher]}`'), (name, reader)


def test_the_page_has_no_topic_the_plans_lack(nodes_page):
    named = set()
    for preset in preset_names():
        sc = load_scenario(preset)
        for name in graph_plan.topic_plan(sc, recording=True):
            named |= candidates(sc, name)
    from auv_sim.graph.recorder_node import STATUS_TOPIC

    named.add(STATUS_TOPIC)
    topics = sections(nodes_page, '##')['Topics']
    terms = re.findall(r'^`([^`]+)`$', topics, re.M)
    assert terms and set(terms) <= named


# -- the nodes: QoS -------------------------------------------------------------------------

def qos_rows(page: str) -> dict[str, dict[str, str]]:
    table = [line for line in sections(page, '##')['QoS profiles'].splitlines()
             if line.startswith('|')]
    header = [c.strip() for c in table[0].strip('|').split('|')]
    rows = {}
    for line in table[2:]:
        cells = [c.strip() for c in line.strip('|').split('|')]
        rows[cells[0]] = dict(zip(header[1:], cells[1:]))
    return rows


def stated(qos) -> dict[str, str]:
    return {'reliability': qos.reliability.name, 'durability': qos.durability.name,
            'history': qos.history.name, 'depth': str(qos.depth),
            'liveliness': qos.liveliness.name}


def test_the_graph_qos_is_the_lockstep_nodes_profile(nodes_page):
    from auv_sim.graph.lockstep_node import QOS

    row = qos_rows(nodes_page)['graph']
    for attribute, value in stated(QOS).items():
        assert row[attribute] == value, attribute
    assert QOS.depth == graph_plan.QOS_DEPTH
    for duration in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        column = duration.replace('_', ' ')
        if column in row:
            assert row[column] == f'{getattr(QOS, duration).nanoseconds / 1e9:g} s'
        else:
            assert getattr(QOS, duration).nanoseconds == 0
    plant = sections(nodes_page)['plant']
    assert '[graph](#qos-profiles)' in plant and '[recorder]' not in plant


def test_the_replay_qos_is_its_default_profile(nodes_page):
    from auv_sim.bags.bag import QosProfile
    from auv_sim.graph.replay_node import to_rclpy_qos

    rows = qos_rows(nodes_page)
    assert rows['replay'] == {k: v for k, v in rows['replay'].items()}
    for attribute, value in stated(to_rclpy_qos(QosProfile())).items():
        assert rows['replay'][attribute] == value
    assert rows['replay /clock']['depth'] == '100'


def test_a_qos_the_page_does_not_describe_stops_the_build(monkeypatch):
    expressions = dict(node_reference.QOS_EXPRESSIONS)
    del expressions['auv_sim.graph.recorder_node']
    monkeypatch.setattr(node_reference, 'QOS_EXPRESSIONS', expressions)
    with pytest.raises(node_reference.NodeReferenceError, match="node recorder.*'self.qos'"):
        node_reference.render()


# -- the nodes: parameters ------------------------------------------------------------------

def test_every_declared_parameter_has_a_meaning():
    declared = {exe: list(node_reference.declared_parameters(exe))
                for exe in node_reference.executables()}
    node_reference.check_meanings(declared)
    assert 'recorder_max_lag' in declared['plant'] and 'linger' in declared['discovery_server']
    assert declared['replay'] == []


def test_a_declared_parameter_without_a_meaning_is_refused():
    declared = {exe: list(node_reference.MEANINGS.get(exe, {}))
                for exe in node_reference.executables()}
    declared['controller'].append('gain_schedule')
    with pytest.raises(node_reference.NodeReferenceError,
                       match="node controller: parameter 'gain_schedule' is declared"):
        node_reference.check_meanings(declared)


def test_a_meaning_of_an_undeclared_parameter_is_refused():
    declared = {exe: list(node_reference.MEANINGS.get(exe, {}))
                for exe in node_reference.executables()}
    declared['recorder'].remove('drain_max')
    with pytest.raises(node_reference.NodeReferenceError,
                       match="node recorder: .* parameter 'drain_max', which the code"):
        node_reference.check_meanings(declared)


def test_render_names_the_node_and_the_parameter_without_a_meaning(monkeypatch):
    meanings = {exe: dict(texts) for exe, texts in node_reference.MEANINGS.items()}
    del meanings['plant']['progress_file']
    monkeypatch.setattr(node_reference, 'MEANINGS', meanings)
    with pytest.raises(node_reference.NodeReferenceError,
                       match="node plant: parameter 'progress_file'"):
        node_reference.render()


@pytest.mark.parametrize('table, key', [
    ('TOPIC_NOTES', '/sim/current'),
    ('READ_CONDITIONS', ('acoustic_channel', '/<vehicle>/odom')),
])
def test_a_topic_or_a_conditional_read_left_out_stops_the_build(monkeypatch, table, key):
    entries = dict(getattr(node_reference, table))
    del entries[key]
    monkeypatch.setattr(node_reference, table, entries)
    with pytest.raises(node_reference.NodeReferenceError, match=re.escape(key[-1])):
        node_reference.render()


def test_every_parameter_auv_etc_run_passes_is_declared():
    run = node_reference.run_parameters()
    for exe, given in run.items():
        assert set(given) <= set(node_reference.declared_parameters(exe)), exe
    assert run['plant']['recorder_max_lag'] > 0 and run['recorder']['scheduling'] == 'idle'


# -- the nodes as rclpy builds them ---------------------------------------------------------

#: Builds one node of each kind in one rclpy context with only the parameters each needs
#: (so every other one has its default) and prints, per executable, its parameters (value,
#: type), the frames of the encoders it made, its markers' frames and the recorder's QoS.
BUILD_NODES = r'''
import json, sys
import rclpy
from rclpy.parameter import Parameter
from auv_sim.bags import cdr

made = []
init = cdr.Encoder.__init__
def record(self, typename, paths, given=()):
    given = dict(given)
    made.append([type(self).__name__, given.get('header.frame_id'),
                 given.get('child_frame_id')])
    init(self, typename, paths, given)
cdr.Encoder.__init__ = record

from auv_control.controller_node import ControllerNode
from auv_formation.broadcaster_node import BroadcasterNode
from auv_formation.guidance_node import GuidanceNode
from auv_sim.graph.acoustic_channel_node import AcousticChannelNode
from auv_sim.graph.plant_node import PlantNode
from auv_sim.graph.recorder_node import Recorder
from auv_sim.graph.ros_params import scenario_json
from auv_sim.scenario import load_scenario

preset, recorder_params = sys.argv[1], sys.argv[2]
sc = load_scenario(preset)
rclpy.init(args=['--ros-args', '--params-file', recorder_params])
text = Parameter('scenario', value=scenario_json(sc))
follower = sc.followers[0].name
builds = [
    ('plant', None, lambda: PlantNode('plant', parameter_overrides=[text])),
    ('controller', sc.leader.name, lambda: ControllerNode(
        'leader_controller', parameter_overrides=[
            text, Parameter('vehicle', value=sc.leader.name)])),
    ('controller', follower, lambda: ControllerNode(
        'f_controller', parameter_overrides=[text, Parameter('vehicle', value=follower)])),
    ('leader_broadcaster', None, lambda: BroadcasterNode(parameter_overrides=[text])),
    ('follower_guidance', follower, lambda: GuidanceNode(
        parameter_overrides=[text, Parameter('vehicle', value=follower)])),
    ('acoustic_channel', None, lambda: AcousticChannelNode(parameter_overrides=[text])),
    ('recorder', None, Recorder),
]
out = {}
for exe, vehicle, build in builds:
    del made[:]
    node = build()
    entry = out.setdefault(exe, {'parameters': {}, 'encoders': [], 'vehicles': []})
    for name, parameter in node._parameters.items():
        entry['parameters'][name] = [parameter.value, parameter.type_.name]
    entry['encoders'] += made
    entry['vehicles'].append(vehicle)
    if exe == 'plant':
        built = node.markers.build(0, 0, node.plant.states)
        entry['markers'] = sorted({m.header.frame_id for m in built.markers})
    if exe == 'recorder':
        q = node.qos
        out['recorder_qos'] = {'reliability': q.reliability.name,
                               'durability': q.durability.name, 'history': q.history.name,
                               'depth': str(q.depth), 'liveliness': q.liveliness.name}
print(json.dumps(out))
rclpy.try_shutdown()
'''

#: The preset the nodes are built for: a navigation filter, a current, sensor noise and an
#: acoustic link, so that every encoder of every node is made.
BUILT_PRESET = 'formation_etc_sea_compensated'
#: Parameters rclpy declares on every node by itself.
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}


@pytest.fixture(scope='module')
def built(tmp_path_factory):
    from auv_sim.graph.ros_env import lease_domain, ros_environment

    folder = tmp_path_factory.mktemp('nodes')
    params = folder / 'recorder.params.yaml'
    params.write_text('recorder:\n  ros__parameters:\n    topics: [/clock]\n')
    lease = lease_domain()
    env = ros_environment(lease.domain_id)
    env['PYTHONPATH'] = str(REPO)
    done = subprocess.run([sys.executable, '-c', BUILD_NODES, BUILT_PRESET, str(params)],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


ROS_TYPES = {'STRING': 'string', 'BOOL': 'bool', 'INTEGER': 'integer', 'DOUBLE': 'double',
             'STRING_ARRAY': 'string[]', 'DOUBLE_ARRAY': 'double[]'}


def default_text(value) -> str:
    if value in ('', [''], []):
        return 'default empty'
    if isinstance(value, bool):
        return f'default `{str(value).lower()}`'
    return f'default `{value}`'


@pytest.mark.parametrize('exe', ['plant', 'controller', 'leader_broadcaster',
                                 'follower_guidance', 'acoustic_channel', 'recorder'])
def test_parameters_are_those_the_node_declares_with_their_types_and_defaults(
        built, nodes_page, exe):
    runtime = {k: v for k, v in built[exe]['parameters'].items() if k not in RCLPY_OWN}
    assert set(runtime) == set(node_reference.declared_parameters(exe))
    section = sections(nodes_page)[exe].split('Parameters:')[1]
    given = {'scenario', 'vehicle', 'topics'}
    for name, (value, kind) in runtime.items():
        term = next(line for line in section.splitlines() if line.startswith(f'`{name}` ('))
        assert f'({ROS_TYPES[kind]}, ' in term, (exe, name)
        if name not in given:
            assert default_text(value) in term, (exe, name, value)


def expand(frame: list, vehicles: list[str], leader: str) -> set[tuple]:
    out = set()
    for vehicle in vehicles:
        out.add(tuple(None if f is None else f.replace('<leader>', leader)
                      .replace('<vehicle>', vehicle) for f in frame))
    return out


@pytest.mark.parametrize('exe', ['plant', 'controller', 'leader_broadcaster',
                                 'follower_guidance', 'acoustic_channel'])
def test_frames_are_those_of_the_encoders_the_node_makes(built, exe):
    """Each message type the node publishes: the frames the page gives it are the frames
    of the encoders of that type the node made, every vehicle's."""
    sc = load_scenario(BUILT_PRESET)
    node = built[exe]
    vehicles = [v for v in node['vehicles'] if v] or [v.name for v in sc.vehicles]
    exe_of = {n.name: n.executable for n in graph_plan.graph_nodes(sc)}
    types = {spec.type for spec in graph_plan.topic_plan(sc).values()
             if exe_of[spec.publisher] == exe}
    assert types
    for msgtype in types:
        encoder = node_reference.ENCODER_OF[msgtype]
        frame = node_reference.frame_of(exe, msgtype)
        if encoder is None:
            assert frame is None
            continue
        if encoder == 'header.frame_id':
            assert [f for (f,) in [frame]] == node['markers']
            continue
        made = {tuple(e[1:]) for e in node['encoders'] if e[0] == encoder}
        padded = list(frame) + [None] * (2 - len(frame))
        assert made == expand(padded, vehicles, sc.leader.name), (exe, msgtype)


def test_the_recorder_qos_is_the_recorders_profile(built, nodes_page):
    row = qos_rows(nodes_page)['recorder']
    assert {k: row[k] for k in built['recorder_qos']} == built['recorder_qos']
