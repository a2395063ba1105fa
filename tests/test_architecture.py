"""The import structure of evorew: dependencies point one way and nothing imports a CLI module.

Read from the source with ``ast`` (every ``import`` and ``from ... import``, at module level or
inside a function), so it holds for the lazy imports too. The parts of the library, lowest
first (a module may import its own part and the parts below it, never a part beside or above):

0. ``evorew`` (the package), ``io``, ``config``, ``versions``, ``reward``: the foundation
1. ``pour`` (the task) and ``ppo`` (the learner): they know nothing of each other
2. ``behaviour``: reads the episode records of ``pour``, runs the shipped policy to measure it
3. ``search``: composes task, learner and labeller; owns the run store
4. ``record``: reads the run store and the records (recordings, figures, report)
5. ``skills``: the skill library, from runs and recordings
6. ``pipeline``: what every run finishes with (label, record, report)
7. ``demo``: the embedded default, end to end; ``atlas``: the weight-conditioned skill atlas
8. the command line: ``evorew.cli`` and every ``<part>.cli`` module

Only ``evorew.cli`` imports a ``<part>.cli`` module, and no import circle exists.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "evorew"

RANKS = {
    "evorew": 0,
    "evorew.io": 0,
    "evorew.config": 0,
    "evorew.versions": 0,
    "evorew.reward": 0,
    "evorew.pour": 1,
    "evorew.ppo": 1,
    "evorew.behaviour": 2,
    "evorew.search": 3,
    "evorew.record": 4,
    "evorew.skills": 5,
    "evorew.pipeline": 6,
    "evorew.demo": 7,
    "evorew.atlas": 7,
    "evorew.cli": 8,
}
CLI = "cli"


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under the package folder ``root``."""
    out = {}
    for p in root.rglob("*.py"):
        parts = list(p.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the modules of the same package it imports (anywhere in its source).

    ``from a.b import c`` counts as importing ``a.b.c`` when that is a module, else ``a.b``;
    a name that is no module of the package resolves to its longest module prefix."""
    mods = modules(root)
    top = root.name

    def resolve(name: str) -> str:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                names = [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                if name == top or name.startswith(top + "."):
                    target = resolve(name)
                    if target and target != mod:
                        graph[mod].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The import circles: strongly connected sets of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def part(module: str, ranks: dict[str, int]) -> str:
    """The part of the library ``module`` belongs to (its longest prefix in ``ranks``); a
    ``<part>.cli`` module belongs to the command line."""
    if module.rpartition(".")[2] == CLI:
        return max(ranks, key=ranks.get)
    name = module
    while name not in ranks:
        if "." not in name:
            raise KeyError(f"{module} belongs to no part of the library: add it to RANKS")
        name = name.rpartition(".")[0]
    return name


def violations(graph: dict[str, set[str]], ranks: dict[str, int]) -> list[str]:
    """Imports that break the rules of the module docstring, one line each."""
    out = []
    top = max(ranks, key=ranks.get)
    for mod, targets in sorted(graph.items()):
        a = part(mod, ranks)
        for t in sorted(targets):
            b = part(t, ranks)
            if t.rpartition(".")[2] == CLI and mod != top:
                out.append(f"{mod} imports the command-line module {t} (only {top} may)")
            elif a != b and ranks[b] >= ranks[a]:
                way = "beside" if ranks[b] == ranks[a] else "above"
                out.append(f"{mod} ({a}) imports {t} ({b}), a part {way} it")
    return out


def _lines(items: Iterable[object]) -> str:
    return "\n".join(map(str, items))


def test_no_library_module_imports_a_cli_and_every_import_points_down():
    bad = violations(import_graph(ROOT), RANKS)
    assert not bad, "imports against the layering:\n" + _lines(bad)


def test_no_import_circle():
    found = [sorted(c) for c in cycles(import_graph(ROOT))]
    assert not found, "import circles:\n" + _lines(found)


def test_every_module_belongs_to_a_part():
    for mod in import_graph(ROOT):
        part(mod, RANKS)


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "evorew"
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_checks_find_a_circle_an_upward_import_and_a_cli_import(tmp_path):
    root = _package(
        tmp_path,
        {
            "__init__.py": "",
            "cli.py": "from evorew.search import cli\n",
            "pour/__init__.py": "",
            "pour/a.py": "def f():\n    from evorew.search import loop\n",  # upward, lazily
            "ppo/__init__.py": "",
            "ppo/b.py": "from ..pour import a\n",  # beside, relatively
            "search/__init__.py": "",
            "search/cli.py": "import evorew.search.loop\n",
            "search/loop.py": "from evorew.search.plan import x\nfrom evorew.search import cli\n",
            "search/plan.py": "from evorew.search import loop\n",
        },
    )
    graph = import_graph(root)
    assert graph["evorew.ppo.b"] == {"evorew.pour.a"}
    assert graph["evorew.search.loop"] == {"evorew.search.plan", "evorew.search.cli"}
    assert set(cycles(graph)) == {
        frozenset({"evorew.search.loop", "evorew.search.plan", "evorew.search.cli"})
    }
    bad = violations(graph, RANKS)
    assert bad == [
        "evorew.pour.a (evorew.pour) imports evorew.search.loop (evorew.search), a part above it",
        "evorew.ppo.b (evorew.ppo) imports evorew.pour.a (evorew.pour), a part beside it",
        "evorew.search.loop imports the command-line module evorew.search.cli (only evorew.cli "
        "may)",
    ]
    with pytest.raises(KeyError, match="add it to RANKS"):
        part("elsewhere.x", RANKS)
