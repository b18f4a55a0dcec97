"""Every command the README, the tutorials and the how-to guides show is run, as a reader
would type it, and every Python example they include is a real file that runs.

The convention the pages follow (doc/howto and doc/tutorials; a reference or explanation
page that shows a command follows it too):

- a command is a ``$ `` line of a ```` ```console ```` block (a trailing `` \\`` continues it);
  the lines after it, up to the next ``$ ``, are its shown output, and each of them must
  appear in what the command really prints (so the pages cannot show numbers the code no
  longer gives; ``...`` in a shown line elides any text, such as an installation path),
  unless the block is marked ``% test: any output``;
- a command shown failing on purpose ends with ``# exits N``; every other one must exit 0;
- ``% test: ARGS`` on the line before a block appends ARGS (``--set duration=20``) to every
  ``auv-etc sim|run|sweep`` command of the block, to keep a long run short;
- ``% test: skip REASON`` skips the block: only for what needs a ROS 2 installation this
  machine cannot have (``ros2 launch``, ``colcon``); the reason must say so.

Each page's commands run in order in a fresh folder holding links to the checkout's
``config/``, ``launch/``, ``bench/``, ``doc/`` and ``.venv/``, with the venv first on PATH,
on a ROS_DOMAIN_ID leased for the page: a page that sets ``ROS_DOMAIN_ID=N`` for nodes it
starts by hand has its N replaced by the lease (``auv-etc run`` leases its own).
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from auv_sim.graph.ros_env import lease_domain

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'doc'
#: The pages whose commands a reader types: every page of the site (the tutorials and
#: how-to guides must have some; a reference page may show a few). The README's quickstart
#: is the first-run tutorial's commands (test_the_readme_quickstart_is_the_first_run), run
#: there.
PAGES = sorted(str(p.relative_to(REPO)) for p in DOC.glob('*/*.md')
               if p.name != 'index.md' and p.parent.name != '_generated')
TASK_PARTS = ('tutorials', 'howto')
LINKED = ('config', 'launch', 'bench', 'doc', '.venv')
SHORTENED = re.compile(r'^auv-etc\s+(sim|run|sweep)\b')
EXITS = re.compile(r'\s+#\s*exits\s+(\d+)\s*$')
DOMAIN = re.compile(r'\bROS_DOMAIN_ID=\d+')
SKIP_NEEDS = re.compile(r'ROS 2|ros2 launch|colcon', re.I)
COMMAND_TIMEOUT = 600


@dataclass
class Command:
    line: str                    # as shown, without '$ ' and the '# exits' comment
    exit_code: int = 0
    output: list[str] = field(default_factory=list)


@dataclass
class Block:
    page: str
    lineno: int
    directives: list[str]
    commands: list[Command]

    @property
    def skip(self) -> str | None:
        for d in self.directives:
            if d.startswith('skip'):
                return d[4:].strip()
        return None

    @property
    def any_output(self) -> bool:
        return 'any output' in self.directives

    @property
    def extra_args(self) -> str:
        return ' '.join(d for d in self.directives
                        if not d.startswith('skip') and d != 'any output')


def parse_commands(body: str) -> list[Command]:
    """The ``$ `` commands of a console block's body, continuations joined, with their
    shown output and expected exit code."""
    commands: list[Command] = []
    lines = body.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('$ '):
            text = line[2:]
            while text.endswith('\\') and i + 1 < len(lines):
                i += 1
                text = text[:-1].rstrip() + ' ' + lines[i].strip()
            code = 0
            m = EXITS.search(text)
            if m:
                code, text = int(m[1]), text[:m.start()]
            commands.append(Command(text.strip(), code))
        elif line.strip() and commands:
            commands[-1].output.append(line.rstrip())
        i += 1
    return commands


def console_blocks(page: str, text: str | None = None) -> list[Block]:
    """Every ```` ```console ```` block of ``page`` with the ``% test:`` lines before it."""
    text = (REPO / page).read_text() if text is None else text
    lines = text.splitlines()
    blocks = []
    i = 0
    while i < len(lines):
        if lines[i].strip() == '```console':
            start, j = i, i + 1
            while j < len(lines) and lines[j].strip() != '```':
                j += 1
            directives = []
            k = start - 1
            while k >= 0 and lines[k].startswith('% test:'):
                directives.insert(0, lines[k][len('% test:'):].strip())
                k -= 1
            blocks.append(Block(page, start + 1, directives,
                                parse_commands('\n'.join(lines[start + 1:j]))))
            i = j
        i += 1
    return blocks


def shown_pattern(line: str) -> re.Pattern:
    """A shown output line as the lines it stands for: ``...`` elides any text (a path
    that depends on where the package is installed, a time)."""
    return re.compile('.*'.join(re.escape(part) for part in line.strip().split('...')))


def shortened(command: str, extra: str) -> str:
    if extra and SHORTENED.match(command):
        return f'{command} {extra}'
    return command


def reader_folder(tmp_path: Path) -> Path:
    for name in LINKED:
        if (REPO / name).exists():
            (tmp_path / name).symlink_to(REPO / name)
    return tmp_path


def reader_env() -> dict[str, str]:
    env = dict(os.environ)
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    env['MPLBACKEND'] = 'Agg'
    env.pop('PYTHONPATH', None)
    return env


def run_block(block: Block, cwd: Path, env: dict[str, str]) -> None:
    domain = env.get('ROS_DOMAIN_ID')
    for command in block.commands:
        if command.line in ('. .venv/bin/activate', 'source .venv/bin/activate'):
            # each command runs in a shell of its own, the venv already first on PATH
            assert (REPO / '.venv' / 'bin' / 'activate').exists()
            continue
        line = shortened(command.line, block.extra_args)
        if domain is not None:
            line = DOMAIN.sub(f'ROS_DOMAIN_ID={domain}', line)
        done = subprocess.run(['bash', '-c', line], cwd=cwd, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              timeout=COMMAND_TIMEOUT)
        where = f'{block.page}:{block.lineno}: $ {line}'
        assert done.returncode == command.exit_code, (
            f'{where}\nexited {done.returncode}, the page says {command.exit_code}:\n'
            f'{done.stdout[-3000:]}')
        if not block.any_output:
            printed = [l.strip() for l in done.stdout.splitlines()]
            missing = [l for l in command.output
                       if not any(shown_pattern(l).fullmatch(p) for p in printed)]
            assert not missing, (f'{where}\nthe page shows lines the command does not print:'
                                 f'\n{missing}\nit printed:\n{done.stdout[-3000:]}')


@pytest.mark.parametrize('page', PAGES)
def test_the_commands_of_the_page_run(page, tmp_path):
    blocks = console_blocks(page)
    if Path(page).parent.name in TASK_PARTS:
        assert any(b.commands for b in blocks), f'{page}: no command for the reader to type'
    cwd, env = reader_folder(tmp_path), reader_env()
    with lease_domain() as lease:
        env['ROS_DOMAIN_ID'] = str(lease.domain_id)
        for block in blocks:
            if block.skip is not None:
                assert SKIP_NEEDS.search(block.skip), (
                    f'{page}:{block.lineno}: a block may be skipped only for what needs a '
                    f'ROS 2 installation, not for: {block.skip!r}')
                continue
            run_block(block, cwd, env)


def test_the_readme_quickstart_is_the_first_run():
    readme = [c.line for b in console_blocks('README.md') for c in b.commands]
    tutorial = [c.line for b in console_blocks('doc/tutorials/first_run.md')
                for c in b.commands]
    assert readme, 'README.md: no quickstart'
    activate = [c for c in readme if c.endswith('.venv/bin/activate')]
    assert activate == readme[:1] and (REPO / '.venv/bin/activate').exists()
    missing = [c for c in readme[1:] if c not in tutorial]
    assert not missing, f'README.md shows commands the first-run tutorial does not run: {missing}'


LITERALINCLUDE = re.compile(r'```\{literalinclude\}\s+(\S+)')


def included_examples() -> list[Path]:
    found = set()
    for page in DOC.rglob('*.md'):
        for target in LITERALINCLUDE.findall(page.read_text()):
            found.add((page.parent / target).resolve())
    return sorted(found)


def test_every_included_example_is_a_file_of_doc_examples():
    examples = included_examples()
    assert examples, 'no literalinclude in the documentation'
    for path in examples:
        assert path.is_file(), path
        assert path.parent == (DOC / 'examples').resolve(), path


@pytest.mark.parametrize('example', [p.name for p in included_examples()
                                     if p.suffix == '.py'])
def test_every_python_example_runs(example, tmp_path):
    done = subprocess.run([sys.executable, str(DOC / 'examples' / example)],
                          cwd=reader_folder(tmp_path), env=reader_env(), text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          timeout=COMMAND_TIMEOUT)
    assert done.returncode == 0, done.stdout[-3000:]


# -- the parser itself, on hand-written pages --------------------------------------------------

PAGE = """\
% test: --set duration=5
```console
$ auv-etc sim track_etc \\
    --json
{"a": 1}
$ auv-etc sim nothing  # exits 2
auv-etc: error
```

% test: skip needs a ROS 2 installation (ros2 launch)
```console
$ ros2 launch auv_etc formation_etc.launch.py
```
"""


def test_console_blocks_are_parsed_as_the_convention_says():
    first, second = console_blocks('x.md', PAGE)
    assert first.lineno == 2 and first.extra_args == '--set duration=5'
    assert [c.line for c in first.commands] == ['auv-etc sim track_etc --json',
                                                'auv-etc sim nothing']
    assert [c.exit_code for c in first.commands] == [0, 2]
    assert first.commands[0].output == ['{"a": 1}']
    assert shortened(first.commands[0].line, first.extra_args) == (
        'auv-etc sim track_etc --json --set duration=5')
    assert shortened('python bench/reproduce.py', '--set duration=5') == (
        'python bench/reproduce.py')
    assert second.skip.startswith('needs a ROS 2') and SKIP_NEEDS.search(second.skip)


def test_a_page_showing_output_the_command_does_not_print_fails(tmp_path):
    block, = console_blocks('x.md', '```console\n$ echo 543 broadcasts\n544 broadcasts\n```\n')
    with pytest.raises(AssertionError, match='does not print'):
        run_block(block, tmp_path, reader_env())
    block, = console_blocks('x.md', '```console\n$ echo /a/b/config/x.yaml: 5.40 m\n'
                                    '.../config/x.yaml: 5.40 m\n```\n')
    run_block(block, tmp_path, reader_env())
    block, = console_blocks('x.md', '```console\n$ echo /a/b/config/x.yaml: 5.41 m\n'
                                    '.../config/x.yaml: 5.40 m\n```\n')
    with pytest.raises(AssertionError, match='does not print'):
        run_block(block, tmp_path, reader_env())
    block, = console_blocks('x.md', '```console\n$ ROS_DOMAIN_ID=171 bash -c '
                                    "'echo $ROS_DOMAIN_ID'\n7\n```\n")
    run_block(block, tmp_path, {**reader_env(), 'ROS_DOMAIN_ID': '7'})
    block, = console_blocks('x.md', '```console\n$ exit 3  # exits 2\n```\n')
    with pytest.raises(AssertionError, match='exited 3'):
        run_block(block, tmp_path, reader_env())
