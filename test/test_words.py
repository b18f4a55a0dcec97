"""Words for users: nothing a user reads names the issue that built it.

The history of a feature belongs in CHANGELOG.rst and git; the code, the presets, the bench
scripts, the launch file and the documentation say what the thing is or does. These tests
scan every user-facing file with one regex (checked first on planted mentions, so that it
can fail) and run the real ``auv-etc list``, whose lines are the presets' descriptions.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'auv-etc'
if not EXE.exists():
    EXE = ROOT / '.venv' / 'bin' / 'auv-etc'

#: "issue 17", "Issue 18.3", "(issues 10 and 11)", "issue #19", "issue-17", and the
#: wordings that point at an issue without its number ("this issue", "the issue's goal").
ISSUE = re.compile(r"\bissues?\s*[-#]?\s*\d"
                   r"|\b(?:this|that|these|the)\s+issues?\b(?!\s+(?:of|with|in)\b)"
                   r"|\bissue's\b", re.IGNORECASE)

#: Folders whose every text file a user may read (code, docstrings, presets, scripts).
TREES = ('auv_sim', 'auv_control', 'auv_formation', 'config', 'bench', 'launch')
#: The documentation's sources (not its build outputs).
DOC_SUFFIXES = {'.md', '.rst', '.py'}
DOC_SKIP = {'_build', '_generated', 'generated'}
FILES = ('README.md', 'setup.py', 'package.xml')


def issue_mentions(path: Path) -> list[tuple[int, str]]:
    """(line number, line) of every mention of an issue in the text file ``path``."""
    text = path.read_text(encoding='utf-8')
    return [(n, line.strip()) for n, line in enumerate(text.splitlines(), 1)
            if ISSUE.search(line)]


def _is_text(path: Path) -> bool:
    head = path.read_bytes()[:8192]
    if b'\0' in head:
        return False
    try:
        head.decode('utf-8')
    except UnicodeDecodeError as e:        # a multi-byte character cut at 8192 is text
        return e.start >= len(head) - 3
    return True


def user_facing_files() -> list[Path]:
    out = [ROOT / f for f in FILES if (ROOT / f).exists()]
    for tree in TREES:
        out += [p for p in (ROOT / tree).rglob('*')
                if p.is_file() and '__pycache__' not in p.parts and _is_text(p)]
    doc = ROOT / 'doc'
    out += [p for p in doc.rglob('*')
            if p.is_file() and p.suffix in DOC_SUFFIXES
            and not DOC_SKIP.intersection(p.relative_to(doc).parts)]
    return sorted(out)


@pytest.mark.parametrize('line', [
    'Formations by shape (issue 19, point 1).',
    '"""Issue 18.3: Girard\'s dynamic triggering."""',
    '# the layout of issue 16 on',
    'both ETCs on (Issues 10 and 11)',
    'see issue #7',
    'fixed in issue-12',
    "chattering after 200 s, the window of the issue's goal",
    'what this issue asked for',
])
def test_a_planted_mention_is_found(tmp_path, line):
    f = tmp_path / 'planted.py'
    f.write_text(f'"""A module."""\nx = 1\n{line}\ny = 2\n', encoding='utf-8')
    assert issue_mentions(f) == [(3, line.strip())]


@pytest.mark.parametrize('line', [
    'a tissue 3 mm thick',                 # "issue" inside a word
    'issued 3 times',                      # another word
    'the issue of a command at step 5',    # the noun's ordinary sense
    'NOTES item 7: psi_e wrapped',
])
def test_ordinary_words_are_not_mentions(tmp_path, line):
    f = tmp_path / 'clean.md'
    f.write_text(line + '\n', encoding='utf-8')
    assert issue_mentions(f) == []


def test_the_scan_covers_every_user_facing_tree():
    files = user_facing_files()
    rel = {p.relative_to(ROOT).as_posix() for p in files}
    for must in ('auv_sim/engine/__init__.py', 'auv_control/kernels.py',
                 'auv_formation/guidance.py', 'config/formation_50.yaml',
                 'bench/study_specs/formation_etc_static.yaml',
                 'launch/formation_etc.launch.py', 'doc/conf.py', 'doc/index.rst',
                 'setup.py', 'package.xml', 'README.md'):
        assert must in rel, must
    assert not any(p.startswith(('doc/_build/', 'doc/_generated/', 'doc/reference/generated/'))
                   for p in rel)
    # every tracked source file of the trees is read (a glob gone wrong would scan nothing)
    tracked = subprocess.run(['git', 'ls-files', '--', *TREES], capture_output=True, text=True,
                             cwd=ROOT, check=True).stdout.split()
    sources = {t for t in tracked if t.endswith(('.py', '.yaml', '.xml'))}
    assert len(sources) > 100 and sources <= rel, sorted(sources - rel)


def test_no_user_facing_file_mentions_an_issue():
    found = [f'{p.relative_to(ROOT)}:{n}: {line}'
             for p in user_facing_files() for n, line in issue_mentions(p)]
    assert not found, 'issue numbers in user-facing files:\n' + '\n'.join(found)


def test_auv_etc_list_mentions_no_issue():
    p = subprocess.run([str(EXE), 'list'], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) >= 10 and any(line.startswith('formation_50 ') for line in lines)
    bad = [line for line in lines if ISSUE.search(line)]
    assert not bad, bad


@pytest.mark.filterwarnings('ignore::DeprecationWarning')  # catkin_pkg's docutils calls
def test_the_changelog_reads_as_catkin_and_bloom_read_it():
    """CHANGELOG.rst parses with catkin_pkg (what catkin_prepare_release and bloom use), and
    its newest version is package.xml's, with a date."""
    changelog = pytest.importorskip('catkin_pkg.changelog')
    package = pytest.importorskip('catkin_pkg.package')
    path = ROOT / 'CHANGELOG.rst'
    lines = path.read_text(encoding='utf-8').splitlines()
    assert lines[1] == 'Changelog for package auv_etc' and set(lines[0]) == {'^'}
    versions = [(v, d) for v, d, _ in
                changelog.get_changelog_from_path(str(path), 'auv_etc').foreach_version()]
    version = package.parse_package(str(ROOT / 'package.xml')).version
    assert versions and versions[0][0] == version and versions[0][1] is not None
