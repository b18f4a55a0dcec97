"""The README is read in five minutes and every link in it leads somewhere.

The Sphinx build (``make docs``, -W -n) checks the links between the documentation's pages;
the README is not part of the site (GitHub and PyPI show it), so its links are checked here:
each relative target exists and each ``#anchor`` is a heading of the target page, slugged
as GitHub and MyST (``myst_heading_anchors``) slug them.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
MAX_LINES = 150
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def slug(heading: str) -> str:
    """A heading's anchor: lower case, punctuation but ``-`` and ``_`` dropped, spaces to
    ``-`` (what GitHub and MyST's default slug function give for these headings)."""
    text = re.sub(r'[`*]', '', heading.strip().lower())
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def anchors(page: Path) -> set[str]:
    out, fenced = set(), False
    for line in page.read_text().splitlines():
        if line.startswith('```'):
            fenced = not fenced
        elif not fenced and re.match(r'#{1,6} ', line):
            out.add(slug(line.lstrip('#')))
    return out


def relative_links(text: str) -> list[str]:
    return [t for t in LINK.findall(text) if not re.match(r'[a-z]+:', t)]


def test_the_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_LINES, f'README.md has {len(lines)} lines (at most {MAX_LINES})'


def test_the_readme_says_where_the_keys_the_graph_and_one_node_are():
    text = README.read_text()
    targets = relative_links(text)
    assert 'doc/reference/scenario.md' in targets
    assert any(t.startswith('doc/howto/graph_and_launch.md') for t in targets)
    assert 'doc/howto/graph_and_launch.md#start-one-node-by-hand' in targets
    assert 'make docs' in text and 'make test' in text and 'make run' in text


@pytest.mark.parametrize('target', sorted(set(relative_links(README.read_text()))))
def test_every_relative_link_of_the_readme_resolves(target):
    path, _, anchor = target.partition('#')
    page = REPO / path if path else README
    assert page.exists(), f'README.md links to {path}, which does not exist'
    if anchor:
        assert anchor in anchors(page), (
            f'README.md links to {target}: {path} has no heading with anchor #{anchor}')


@pytest.mark.parametrize('heading, expected', [
    ('Start one node by hand', 'start-one-node-by-hand'),
    ('The ROS 2 graph: `auv-etc run`', 'the-ros-2-graph-auv-etc-run'),
    ('Design studies: `auv-etc sweep`', 'design-studies-auv-etc-sweep'),
])
def test_slug_as_github_and_myst_give_it(heading, expected):
    assert slug(heading) == expected


def test_a_dead_anchor_is_found(tmp_path):
    page = tmp_path / 'p.md'
    page.write_text('# Title\n\n```sh\n# not a heading\n```\n## Start one node by hand\n')
    assert anchors(page) == {'title', 'start-one-node-by-hand'}
    assert 'start-two-nodes' not in anchors(page)
