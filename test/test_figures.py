"""The figures of the documentation: each committed one has its producer in bench/figures.py,
every image a page shows is committed, and a producer really draws its figure."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIGURES = REPO / 'doc' / 'figures'
sys.path.insert(0, str(REPO / 'bench'))

import figures  # noqa: E402  (bench/figures.py)

IMAGE = re.compile(r'!\[[^\]]*\]\(([^)\s]+\.(?:png|gif|svg|jpg))\)')


def shown_images() -> set[Path]:
    out = set()
    for page in [REPO / 'README.md', *(REPO / 'doc').rglob('*.md')]:
        for target in IMAGE.findall(page.read_text()):
            out.add((page.parent / target).resolve())
    return out


def test_every_committed_figure_has_its_producer():
    committed = {p.name for p in FIGURES.glob('*.png')}
    assert committed == set(figures.PRODUCERS)


def test_every_image_a_page_shows_is_a_committed_figure():
    shown = shown_images()
    assert shown, 'no page shows a figure'
    for path in shown:
        assert path.parent == FIGURES.resolve(), f'{path}: not in doc/figures/'
        assert path.is_file(), f'{path}: shown by a page, not committed'


def test_a_producer_draws_its_figure(tmp_path):
    done = subprocess.run([sys.executable, str(REPO / 'bench' / 'figures.py'), '--only',
                           'stabilize_etc_inputs.png', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    png = tmp_path / 'stabilize_etc_inputs.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'figures: [1/1] stabilize_etc_inputs.png done' in done.stderr
