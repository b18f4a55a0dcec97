"""Replace a generated block of README.md: the text between two HTML-comment markers."""
from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / 'README.md'


def write_block(text: str, name: str, readme: Path = README) -> None:
    """Put ``text`` between ``<!-- name:begin -->`` and ``<!-- name:end -->`` of ``readme``.

    Raises
    ------
    SystemExit
        The README has no such block.
    """
    begin, end = f'<!-- {name}:begin -->', f'<!-- {name}:end -->'
    body = readme.read_text()
    pattern = re.compile(re.escape(begin) + '.*?' + re.escape(end), re.S)
    if not pattern.search(body):
        raise SystemExit(f'{readme}: no {begin} ... {end} block')
    readme.write_text(pattern.sub(lambda _m: f'{begin}\n{text}\n{end}', body))
