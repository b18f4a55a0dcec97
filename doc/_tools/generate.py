"""Write the reference pages generated from the code into ``doc/_generated/``.

Each generator module of this folder has ``render() -> dict[str, str]``: file name (in
``_generated/``) to its MyST text. A page is rewritten only when its text changed, so an
incremental ``make docs`` rebuilds only what the code changed. Run by ``conf.py`` when the
builder starts; ``python doc/_tools/generate.py OUT`` writes them by hand.
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

#: The generator modules, in the order they run.
GENERATORS = ('cli_reference', 'scenario_reference', 'node_reference')


def render_all() -> dict[str, str]:
    """Every generated page: file name -> text."""
    pages: dict[str, str] = {}
    for name in GENERATORS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:
                raise
            continue  # a generator not written yet
        for file, text in module.render().items():
            if file in pages:
                raise ValueError(f'{name}: {file} is generated twice')
            pages[file] = text
    return pages


def checkout(srcdir: str | Path) -> Path:
    """The package's folder (the one with package.xml): the parent of ``doc/`` in a plain
    build; under rosdoc2, which builds a copy of ``doc/`` elsewhere, the folder the code is
    imported from (rosdoc2.yaml's ``python_source`` puts it on ``sys.path``)."""
    import auv_sim

    for folder in (Path(srcdir).resolve().parent, Path(auv_sim.__file__).resolve().parents[1]):
        if (folder / 'package.xml').is_file():
            return folder
    raise FileNotFoundError(f'no package.xml above {srcdir} or beside {auv_sim.__file__}')


def write_all(out: str | Path, srcdir: str | Path | None = None) -> list[Path]:
    """Write every generated page into ``out`` (and the package's CHANGELOG.rst, which the
    changelog page includes: a relative include would break in rosdoc2's copy of
    ``doc/``); returns the files that changed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pages = render_all()
    root = checkout(out.parent if srcdir is None else srcdir)
    pages['CHANGELOG.rst'] = (root / 'CHANGELOG.rst').read_text()
    changed = []
    for file, text in pages.items():
        path = out / file
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
            changed.append(path)
    return changed


if __name__ == '__main__':
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    for path in write_all(sys.argv[1] if len(sys.argv) > 1 else
                          Path(__file__).resolve().parents[1] / '_generated'):
        print(path)
