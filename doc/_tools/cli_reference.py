"""The command-line reference (``cli.md``), walked from the argparse parsers themselves.

``auv-etc`` is :func:`auv_sim.cli._parser`; the subcommands of ``auv_sim.cli.DELEGATED`` are
parsed by their own modules, whose parsers are listed in :data:`DELEGATED_PARSERS`. Every
positional, option and subparser of those objects is rendered (flags, metavar, default,
choices, help), so the page cannot drift from the code: a subcommand added to ``DELEGATED``
without a parser here, or a parser whose ``prog`` is not its command, stops the build.
"""
from __future__ import annotations

import argparse
import ast
import functools
import importlib
import inspect
from unittest import mock

#: Usage lines are wrapped at this width whatever the terminal of the build.
USAGE_WIDTH = 88

#: The parser of each delegated subcommand: ``module:function`` returning it, or
#: ``module:main`` for a module that builds its parser inside ``main`` (it is caught as
#: ``main`` is about to parse, see :func:`_parser_built_by`).
DELEGATED_PARSERS = {
    'run': 'auv_sim.graph.launcher:_parser',
    'replay': 'auv_sim.graph.replay:build_parser',
    'report': 'auv_sim.bags.report:build_parser',
    'sweep': 'auv_sim.study.sweep:parser',
    'study': 'auv_sim.study.plots:main',
}

#: What each exit code means, by the name the modules give it (``EXIT_*``).
EXIT_MEANINGS = {
    0: 'success',
    1: 'runtime failure: a node died, the run stalled, a diverged run, an unreadable '
       'file; the message on stderr names it',
    2: 'invalid input: scenario, override, option, file or suffix; the message names the '
       'file, the key and the value, and nothing has run',
    129: 'the terminal hung up (SIGHUP): stopped like Ctrl-C, the rest of the output in '
         'the run folder\'s launcher.log',
    130: 'interrupted (Ctrl-C, SIGINT or SIGTERM); what was finished is kept',
}


class ReferenceError(RuntimeError):
    """The parsers and this generator disagree (names the command)."""


def _parser_built_by(main) -> argparse.ArgumentParser:
    """The parser ``main([])`` builds, taken as it is about to parse (nothing runs)."""
    class Built(Exception):
        pass

    def capture(self, args=None, namespace=None):
        raise Built(self)

    with mock.patch.object(argparse.ArgumentParser, 'parse_args', capture):
        try:
            main([])
        except Built as built:
            return built.args[0]
    raise ReferenceError(f'{main.__module__}.main parsed nothing')


def _delegated_parser(command: str) -> argparse.ArgumentParser:
    module_name, function = DELEGATED_PARSERS[command].split(':')
    target = getattr(importlib.import_module(module_name), function)
    parser = _parser_built_by(target) if function == 'main' else target()
    if parser.prog != f'auv-etc {command}':
        raise ReferenceError(f'auv-etc {command}: {DELEGATED_PARSERS[command]} builds the '
                             f'parser of {parser.prog!r}')
    return parser


def _subparsers(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def commands() -> list[tuple[str, argparse.ArgumentParser]]:
    """(command, parser) of ``auv-etc`` and of every subcommand, depth first, in the
    order the parsers list them; a delegated subcommand by its own module's parser."""
    from auv_sim import cli

    missing = set(cli.DELEGATED) ^ set(DELEGATED_PARSERS)
    if missing:
        raise ReferenceError(f'auv_sim.cli.DELEGATED and DELEGATED_PARSERS differ on '
                             f'{sorted(missing)}')
    out = []

    def walk(name, parser, top):
        out.append((name, parser))
        sub = _subparsers(parser)
        if sub is None:
            return
        for child_name, child in sub.choices.items():
            if top and child_name in cli.DELEGATED:
                child = _delegated_parser(child_name)
            walk(f'{name} {child_name}', child, False)

    walk(cli.PROG, cli._parser(), True)
    return out


def _md(text: str) -> str:
    """Plain text for MyST: no emphasis, role, math, HTML or table cell from its
    characters."""
    for ch in '\\`*_[]<>$|#':
        text = text.replace(ch, '\\' + ch)
    return ' '.join(text.split())


def _anchor(command: str) -> str:
    """The anchor MyST gives the heading ``### command``."""
    return command.lower().replace(' ', '-')


def _formatter(parser):
    return functools.partial(parser.formatter_class, width=USAGE_WIDTH)(prog=parser.prog)


def usage(parser: argparse.ArgumentParser) -> str:
    """argparse's usage line, wrapped at :data:`USAGE_WIDTH`."""
    saved = parser.formatter_class
    parser.formatter_class = functools.partial(saved, width=USAGE_WIDTH)
    try:
        return parser.format_usage().strip()
    finally:
        parser.formatter_class = saved


def _shown_default(action) -> bool:
    if action.nargs == 0:            # a flag: its default is its absence
        return False
    default = action.default
    # by identity: 0 and 0.0 are defaults worth stating, and 0 == False
    if default is None or default is False or default is argparse.SUPPRESS:
        return False
    return not (isinstance(default, (str, list, tuple)) and len(default) == 0)


_TYPES = {int: 'integer', float: 'number'}


def argument_term(action, formatter) -> str:
    """The flags and the value (metavar, nargs) of an argument, as argparse writes them."""
    if not action.option_strings:
        return formatter._format_args(action, action.dest)
    flags = ', '.join(action.option_strings)
    if action.nargs == 0:
        return flags
    value = formatter._format_args(action, action.dest.upper())
    return f'{flags} {value}'


def argument_notes(action) -> list[str]:
    notes = []
    if (isinstance(action, argparse._AppendAction)
            and 'repeatable' not in (action.help or '').lower()):
        notes.append('Repeatable.')
    if action.option_strings and action.required:
        notes.append('Required.')
    kind = _TYPES.get(action.type)
    if kind is None and getattr(action.type, '__name__', '') == 'Path':
        kind = 'path'
    if kind:
        notes.append(f'Type: {kind}.')
    if action.choices is not None:
        notes.append('Choices: ' + ', '.join(f'`{c}`' for c in action.choices) + '.')
    if _shown_default(action):
        notes.append(f'Default: `{action.default}`.')
    if action.nargs == '?' and action.option_strings and action.const is not None:
        notes.append(f'Without a value: `{action.const}`.')
    return notes


def render_parser(command: str, parser: argparse.ArgumentParser) -> str:
    formatter = _formatter(parser)
    lines = [f'### {command}', '', '```text', usage(parser), '```', '']
    if parser.description:
        lines += [_md(parser.description), '']
    sub = _subparsers(parser)
    arguments = [a for a in parser._actions if not isinstance(a, argparse._SubParsersAction)]
    if sub is not None:
        lines += ['| command | what it does |', '| --- | --- |']
        helps = {choice.dest: choice.help for choice in sub._choices_actions}
        for name in sub.choices:
            lines.append(f'| [`{name}`](#{_anchor(command + " " + name)}) | '
                         f'{_md(helps.get(name) or "")} |')
        lines.append('')
    if arguments or sub is not None:
        lines += ['Arguments:', '']
    if sub is not None:
        metavar = sub.metavar or sub.dest
        lines += [f'`{formatter._format_args(sub, sub.dest)}`',
                  f': one of the commands above; `{command} {metavar} --help` prints its '
                  'arguments.', '']
    for action in arguments:
        help_text = _md(formatter._expand_help(action)) if action.help else ''
        if help_text and not help_text.endswith('.'):
            help_text += '.'
        body = ' '.join(filter(None, [help_text, *argument_notes(action)]))
        lines += [f'`{argument_term(action, formatter)}`', f': {body or "(no help)"}', '']
    return '\n'.join(lines)


def _returned_codes(module) -> set[int]:
    """The ``EXIT_*`` constants of ``module`` and the integers its ``main`` returns."""
    codes = {v for k, v in vars(module).items() if k.startswith('EXIT_')
             and isinstance(v, int)}
    tree = ast.parse(inspect.getsource(module))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == 'main':
            for ret in ast.walk(node):
                if isinstance(ret, ast.Return) and ret.value is not None:
                    for leaf in ast.walk(ret.value):
                        if isinstance(leaf, ast.Constant) and type(leaf.value) is int:
                            codes.add(leaf.value)
    return codes


def exit_codes() -> dict[int, list[str]]:
    """Exit code -> the commands that use it."""
    from auv_sim import cli

    modules = {f'{cli.PROG} {name}': module for name, (module, _) in cli.DELEGATED.items()}
    out: dict[int, list[str]] = {}
    for name, _parser in commands():
        parts = name.split()
        if len(parts) < 2:
            continue
        top = ' '.join(parts[:2])
        module = importlib.import_module(modules[top]) if top in modules else cli
        if len(parts) > 2:
            continue                 # a sub-subcommand exits through its command's main
        for code in sorted(_returned_codes(module)):
            if code not in EXIT_MEANINGS:
                raise ReferenceError(f'{name}: exit code {code} has no meaning in '
                                     'EXIT_MEANINGS')
            out.setdefault(code, []).append(name)
    return dict(sorted(out.items()))


def json_commands() -> list[str]:
    """The commands with ``--json``."""
    return [name for name, parser in commands()
            if any('--json' in a.option_strings for a in parser._actions)]


def node_executables() -> dict[str, str]:
    """setup.py's ``node_scripts``: executable -> ``module:function``.

    Read from the setup.py beside the ``auv_sim`` package (the source tree, as rosdoc2
    puts it on ``sys.path``), else from the installed distribution's console scripts."""
    from pathlib import Path

    import auv_sim

    setup_py = Path(auv_sim.__file__).resolve().parents[1] / 'setup.py'
    if setup_py.is_file():
        for node in ast.walk(ast.parse(setup_py.read_text())):
            if (isinstance(node, ast.Assign) and len(node.targets) == 1
                    and getattr(node.targets[0], 'id', '') == 'node_scripts'):
                return ast.literal_eval(node.value)
        raise ReferenceError(f'{setup_py}: no node_scripts')
    from importlib import metadata

    scripts = {ep.name: ep.value for ep in metadata.distribution('auv_etc').entry_points
               if ep.group == 'console_scripts'}
    scripts.pop('auv-etc', None)
    return scripts


def render() -> dict[str, str]:
    from auv_sim import cli
    from auv_sim.graph import replay, replay_node

    parts = ['## Commands', '']
    for name, parser in commands():
        parts += [render_parser(name, parser), '']
    replay_is_shared = (replay_node.parse_options is replay.parse_options
                        and cli.DELEGATED['replay'][0] == replay_node.__name__)
    scripts = node_executables()
    parts += ['## Exit codes', '', '| code | meaning | commands |', '| --- | --- | --- |']
    for code, names in exit_codes().items():
        parts.append(f'| {code} | {_md(EXIT_MEANINGS[code])} | '
                     + ', '.join(f'`{n}`' for n in names) + ' |')
    parts += ['', '## Output', '',
              'With `--json` ('
              + ', '.join(f'[`{n}`](#{_anchor(n)})' for n in json_commands())
              + ') stdout carries exactly one JSON object and nothing else; progress, '
              'warnings and errors go to stderr, so `auv-etc sim track_etc --json | jq .` '
              'always reads a whole object.', '',
              '## Node executables', '',
              'Besides `auv-etc` the package installs '
              + ', '.join(f'`{n}`' for n in sorted(scripts))
              + ': ROS 2 nodes, started as `ros2 run auv_etc <executable> --ros-args ...`, '
              'documented with their topics and parameters in [the nodes page](nodes.md).']
    if 'replay' in scripts and replay_is_shared:
        parts += ['', '`replay` takes the options of [`auv-etc replay`](#auv-etc-replay) '
                  '(the same parser), then the standard `--ros-args ...`: '
                  '`ros2 run auv_etc replay BAG --rate 2 --ros-args -r /clock:=/bag_clock`.']
    return {'cli.md': '\n'.join(parts).rstrip() + '\n'}
