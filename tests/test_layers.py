"""The layers hold: every import of ours, read with ``ast`` (lazy and type-only ones too), goes down the
layer table of docs/ARCHITECTURE.md, and no module depends on itself through others."""

from __future__ import annotations

import ast
from pathlib import Path

import llmhrc

ROOT = Path(llmhrc.__file__).resolve().parent
# a package (or a top-level module) → what of ours it may import, besides itself
LAYERS: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "torch_compat": frozenset(),
    "media": frozenset({"core"}),
    "dmp": frozenset({"core"}),
    "skills": frozenset({"core", "dmp"}),
    "perception": frozenset({"core", "torch_compat"}),
    "planner": frozenset({"core", "dmp", "skills", "torch_compat"}),
    "robot": frozenset({"core"}),
    "teleop": frozenset({"core", "robot"}),
    "runtime": frozenset({"core", "dmp", "skills", "perception", "planner", "robot", "teleop", "media"}),
    "ui": frozenset({"core", "dmp", "skills", "perception", "planner", "robot", "teleop", "media", "runtime"}),
    "evaluation": frozenset(
        {"core", "dmp", "skills", "perception", "planner", "robot", "teleop", "media", "runtime", "torch_compat"}
    ),
    "doctor": frozenset({"core", "perception", "planner", "robot", "skills"}),
}
LAYERS["cli"] = frozenset(LAYERS) - {"cli"}


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts).removesuffix(".__init__")] = f
    return out


MODULES = _modules()


def _module_of(name: str) -> str:
    """The module of ours that ``name`` (a module, or a name inside one) is in."""
    while name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module of ours) for every import in the file, wherever it stands."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("llmhrc"):
            out += [(node.lineno, _module_of(f"{node.module}.{a.name}")) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(node.lineno, _module_of(a.name)) for a in node.names if a.name.startswith("llmhrc.")]
    return out


def _layer(module: str) -> str:
    return module.split(".")[1] if "." in module else ""


GRAPH = {m: {t for _, t in _imports(f) if t != m and not m.startswith(t + ".")} for m, f in MODULES.items()}


def test_every_module_is_in_a_layer_of_the_table():
    assert {_layer(m) for m in MODULES if m != "llmhrc"} <= set(LAYERS)


def test_no_import_goes_against_the_layer_table():
    wrong = []
    for module, path in MODULES.items():
        here = _layer(module)
        for line, target in _imports(path):
            there = _layer(target)
            if there and there != here and there not in LAYERS.get(here, frozenset()):
                wrong.append(f"{path.relative_to(ROOT.parent)}:{line} ({here}) imports {target} ({there})")
    assert not wrong, "\n".join(wrong)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_depends_on_itself_through_others():
    assert _cycles(GRAPH) == []
