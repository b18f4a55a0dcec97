"""Replace a generated block of a documentation page: the text between two HTML-comment
markers, ``<!-- name:begin -->`` and ``<!-- name:end -->``.

The bench scripts that compute a table or a study write it this way into the page of
``doc/`` that shows it, so that no number on those pages is typed by hand.
"""
from __future__ import annotations

import re
from pathlib import Path

#: The documentation's source folder (Sphinx + MyST), beside bench/.
DOC = Path(__file__).resolve().parents[1] / 'doc'
#: Its figures, which the pages show as ``../figures/NAME``.
FIGURES = DOC / 'figures'


def write_block(text: str, name: str, page: Path) -> None:
    """Put ``text`` between ``<!-- name:begin -->`` and ``<!-- name:end -->`` of ``page``.

    Raises
    ------
    SystemExit
        The page has no such block (a page renamed, or its markers lost in an edit).
    """
    begin, end = f'<!-- {name}:begin -->', f'<!-- {name}:end -->'
    page = Path(page)
    body = page.read_text()
    pattern = re.compile(re.escape(begin) + '.*?' + re.escape(end), re.S)
    if not pattern.search(body):
        raise SystemExit(f'{page}: no {begin} ... {end} block')
    page.write_text(pattern.sub(lambda _m: f'{begin}\n{text}\n{end}', body))
