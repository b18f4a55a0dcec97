"""The package layout against its map (doc/explanation/design.md, "Layout" and
"Dependencies"):

- every import between the project's parts, at module level or inside a function, and
  every module a string names for ``importlib`` (``auv-etc``'s subcommands), is an arrow of
  the dependency diagram, and every arrow of the diagram is a real import: the diagram
  cannot go stale;
- the diagram has no circle, and neither have the modules (imports inside functions
  included);
- sizes a reader can take in: no module over :data:`MODULE_LINES` lines and no function
  over :data:`FUNCTION_LINES` lines unless its docstring says why (a paragraph starting
  ``Size:``), and at most :data:`TOP_LEVEL_MODULES` modules at the top level of
  ``auv_sim``.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('auv_sim', 'auv_control', 'auv_formation')
DESIGN = REPO / 'doc' / 'explanation' / 'design.md'
MODULE_LINES = 600
FUNCTION_LINES = 120
TOP_LEVEL_MODULES = 12
#: The parts of the diagram: the first pattern a module's dotted name matches names its
#: part (``auv_control.controller_node`` is a node, so the ROS runtime's); ``p`` matches
#: ``p`` and ``p.*``, ``p*`` every name that starts with ``p`` (``auv_sim.batch_loop``).
PARTS = (
    ('ros runtime', ('auv_sim.graph', 'auv_control.controller_node',
                     'auv_formation.broadcaster_node', 'auv_formation.guidance_node')),
    ('auv_sim.validation', ('auv_sim.validation',)),
    ('auv_sim.paths', ('auv_sim.paths',)),
    ('auv_sim.model', ('auv_sim.model',)),
    ('auv_sim.measurement', ('auv_sim.measurement',)),
    ('auv_sim.free_running', ('auv_sim.free_running',)),
    ('auv_sim.sea', ('auv_sim.sea',)),
    ('auv_sim.scenario', ('auv_sim.scenario',)),
    ('auv_sim.graph_plan', ('auv_sim.graph_plan',)),
    ('auv_sim.results', ('auv_sim.results',)),
    ('auv_sim.engine', ('auv_sim.engine*',)),
    ('auv_sim.batch', ('auv_sim.batch*',)),
    ('auv_sim.bags', ('auv_sim.bags',)),
    ('auv_sim.study', ('auv_sim.study',)),
    ('auv_sim.cli', ('auv_sim.cli',)),
    ('auv_control', ('auv_control',)),
    ('auv_formation', ('auv_formation',)),
    ('auv_sim', ('auv_sim',)),
)


def module_files() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob('*.py')):
            parts = path.relative_to(REPO).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            out[name] = path
    return out


def part_of(module: str) -> str:
    for part, patterns in PARTS:
        for p in patterns:
            if (module.startswith(p[:-1]) if p.endswith('*') else
                    module == p or module.startswith(p + '.')):
                return part
    raise AssertionError(f'module {module} belongs to no part of the diagram (PARTS)')


def imports_of(path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules ``path`` imports (anywhere in it) or names for importlib."""
    tree = ast.parse(path.read_text())
    out = set()

    def resolve(name: str) -> None:
        # 'pkg.mod.attr' -> the longest prefix that is a module of the project
        parts = name.split('.')
        for i in range(len(parts), 0, -1):
            cand = '.'.join(parts[:i])
            if cand in modules:
                out.add(cand)
                return

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                resolve(alias.name)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                resolve(f'{node.module}.{alias.name}')
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and re.fullmatch(r'(auv_sim|auv_control|auv_formation)(\.\w+)+', node.value)
              and node.value in modules):
            out.add(node.value)
    return out


def module_graph() -> dict[str, set[str]]:
    modules = module_files()
    graph = {}
    for name, path in modules.items():
        deps = imports_of(path, modules) - {name}
        # a package's own __init__ is imported with any of its modules: not an edge
        graph[name] = {d for d in deps if not name.startswith(d + '.')}
    return graph


def diagram_edges() -> set[tuple[str, str]]:
    """The arrows ``A -> B`` ("A imports from B") of the graphviz ``digraph`` after the
    "Dependencies" heading of doc/explanation/design.md, by the parts' labels
    (``model [label="auv_sim.model"];``)."""
    text = DESIGN.read_text()
    section = text[text.index('## Dependencies'):]
    block = re.search(r'```\{graphviz\}\n.*?digraph\s+\w*\s*\{(.*?)\}\s*```', section, re.S)
    assert block, f'{DESIGN}: no graphviz digraph under "## Dependencies"'
    names = dict(re.findall(r'^\s*(\w+)\s*\[label="([^"]+)"\]', block[1], re.M))
    edges = set()
    for a, b in re.findall(r'^\s*(\w+)\s*->\s*(\w+)', block[1], re.M):
        edges.add((names.get(a, a), names.get(b, b)))
    return edges


def real_edges() -> set[tuple[str, str]]:
    out = set()
    for mod, deps in module_graph().items():
        for dep in deps:
            a, b = part_of(mod), part_of(dep)
            if a != b and b != 'auv_sim':
                out.add((a, b))
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_diagram_is_the_real_imports():
    real, drawn = real_edges(), diagram_edges()
    assert not real - drawn, f'imports the diagram lacks: {sorted(real - drawn)}'
    assert not drawn - real, f'arrows of the diagram no import makes: {sorted(drawn - real)}'


def test_no_circle_in_the_diagram_nor_between_modules():
    parts: dict[str, set[str]] = {}
    for a, b in diagram_edges():
        parts.setdefault(a, set()).add(b)
    assert _cycles(parts) == []
    assert _cycles(module_graph()) == []


def _reasoned(doc: str | None) -> bool:
    return bool(doc) and re.search(r'^\s*Size:', doc, re.M) is not None


def test_module_and_function_sizes():
    big = []
    for name, path in module_files().items():
        text = path.read_text()
        tree = ast.parse(text)
        if len(text.splitlines()) > MODULE_LINES and not _reasoned(ast.get_docstring(tree)):
            big.append(f'{name}: {len(text.splitlines())} lines')
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > FUNCTION_LINES and not _reasoned(ast.get_docstring(node)):
                    big.append(f'{name}.{node.name}: {n} lines')
    assert not big, big


def test_auv_sim_top_level():
    top = sorted(p.name for p in (REPO / 'auv_sim').glob('*.py'))
    assert len(top) <= TOP_LEVEL_MODULES, top


@pytest.mark.parametrize('path', ['README.md', 'doc/explanation/design.md'])
def test_the_maps_name_only_real_modules(path):
    """Every ``auv_sim/...py`` path, or package folder, the README and the design page
    name exists."""
    text = (REPO / path).read_text()
    missing = sorted({p for p in re.findall(r'\b((?:auv_sim|auv_control|auv_formation)'
                                             r'(?:/\w+)+(?:\.py|/))', text)
                      if not (REPO / p).exists()})
    assert not missing, f'{path} names paths that do not exist: {missing}'
