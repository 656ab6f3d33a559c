"""The import graph of gala_exp: no cycles and no upward imports (docs/design.md §2); nothing under bench/ imports
tests/.

Every ``import`` / ``from ... import`` in src/gala_exp is read with `ast` (absolute and relative, at module level and
inside functions and ``if TYPE_CHECKING`` blocks alike: each is a dependency a reader has to know about). A package's
``__init__.py`` is a module of its own (``gala_exp.models.probe``); ``from pkg import name`` points at ``pkg.name``
when that is a module, else at ``pkg``. Failures list every offending edge as ``file:line``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "gala_exp"


@dataclass(frozen=True)
class Edge:
    source: str  # importing module
    target: str  # imported module of the package
    path: Path
    line: int

    def where(self, root: Path) -> str:
        try:
            shown = self.path.relative_to(root.parent)
        except ValueError:
            shown = self.path
        return f"{shown}:{self.line}: {self.source} -> {self.target}"


@dataclass(frozen=True)
class Rule:
    """Modules under ``source`` must not import modules under any of ``forbidden`` (dotted prefixes) — except
    modules under ``allowed`` (e.g. a layer's own package when everything else of the project is forbidden)."""

    source: str
    forbidden: tuple[str, ...]
    why: str
    allowed: tuple[str, ...] = ()


def under(name: str, prefix: str) -> bool:
    """``name`` is the module ``prefix`` or inside it (``gala_exp.data`` covers ``gala_exp.data.x``, not
    ``gala_exp.database``)."""
    return name == prefix or name.startswith(prefix + ".")


def module_names(root: Path, package: str) -> dict[str, Path]:
    """{dotted module name: file} for every .py file of ``package`` under ``root`` (``__init__`` = the package)."""
    names = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def _resolve(name: str, modules: Mapping[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is a module of the package (None: outside it)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in modules:
            return candidate
    return None


def import_edges(root: Path, package: str) -> list[Edge]:
    """Every import of a module of ``package`` by a module of ``package``."""
    modules = module_names(root, package)
    edges = []
    for source, path in modules.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    # relative to the importing module's package (a package's __init__ is its own package)
                    base_parts = source.split(".") if is_package else source.split(".")[:-1]
                    base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                    base = ".".join(base_parts + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                           for alias in node.names]
            for target in dict.fromkeys(_resolve(name, modules) for name in targets):  # `import a, b` of one module
                if target is not None and target != source:
                    edges.append(Edge(source, target, path, node.lineno))
    return edges


def cycles(edges: Iterable[Edge]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted; sorted by first module."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:  # recursion depth = longest import chain, a few dozen at most
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def cycle_edges(edges: Sequence[Edge]) -> list[Edge]:
    """The edges inside import cycles."""
    component_of = {m: i for i, comp in enumerate(cycles(edges)) for m in comp}
    return [e for e in edges if e.source in component_of and component_of[e.source] == component_of.get(e.target)]


def violations(edges: Iterable[Edge], rules: Iterable[Rule]) -> list[tuple[Edge, Rule]]:
    """Edges that break a rule."""
    out = []
    for e in edges:
        for rule in rules:
            if under(e.source, rule.source) and any(under(e.target, f) for f in rule.forbidden) \
                    and not any(under(e.target, a) for a in rule.allowed):
                out.append((e, rule))
    return out


def _p(*names: str) -> tuple[str, ...]:
    return tuple(f"{PACKAGE}.{n}" if n else PACKAGE for n in names)


#: The layering of docs/design.md §2 (bottom to top): batch, contracts, geometry, resolvers <- embodiments, lerobot,
#: hands, processors <- prepare, data, synth, envs <- models <- sources, zoo, policies <- eval <- tasks.
RULES = (
    Rule(*_p("batch"), _p(""), "the batch contract sits below every package: it imports nothing of gala_exp"),
    Rule(*_p("contracts"), _p(""), "the GR-1 / GR00T contracts sit below every package: they import only each other",
         allowed=_p("contracts")),
    Rule(*_p("geometry"), _p(""), "geometry is pure tensors: it imports nothing of gala_exp but itself",
         allowed=_p("geometry")),
    Rule(*_p("moved"), _p(""), "the table of moved modules imports nothing of gala_exp (it finds them by name)"),
    Rule(*_p("resolvers"), _p(""), "the config resolver's table sits below every registry that adds keys to it"),
    Rule(*_p("embodiments"), _p(""), "embodiments import only geometry, the batch contract, the GR-1 layout and the "
         "config resolver's table", allowed=_p("embodiments", "geometry", "batch", "contracts", "resolvers")),
    Rule(*_p("lerobot"), _p(""), "the LeRobot format library imports only geometry and the batch contract",
         allowed=_p("lerobot", "geometry", "batch")),
    Rule(*_p("hands"), _p(""), "hand models (MANO, the keypoint fit) import only geometry and the embodiments' hand "
         "model", allowed=_p("hands", "geometry", "embodiments", "batch", "contracts", "resolvers")),
    Rule(*_p("prepare"), _p("data", "models", "eval", "tasks", "zoo", "policies", "envs", "synth"), "the release "
         "converters make what data reads from the releases: the LeRobot format, hand models and the contracts only"),
    Rule(*_p("processors"), _p(""), "the stage-2 processors sit below data, models and policies",
         allowed=_p("processors", "contracts", "batch")),
    Rule(*_p("envs"), _p(""), "envs import only embodiments, geometry and the contracts (and the simulator libraries)",
         allowed=_p("envs", "embodiments", "geometry", "contracts", "batch")),
    Rule(*_p("synth"), _p("eval", "tasks", "models", "data", "policies", "zoo"), "synth makes training data: no "
         "evaluation, task, model, training pipeline, policy or zoo code"),
    Rule(*_p("data"), _p("models", "eval", "tasks", "zoo", "policies", "envs"), "data sits below models, policies, "
         "evaluation, tasks and the zoo"),
    Rule(*_p("models"), _p("data", "tasks", "eval", "zoo", "synth", "envs", "policies", "lerobot"), "models import "
         "geometry, the batch contract and the processors, never data, tasks, eval or the zoo"),
    Rule(*_p("zoo"), _p("tasks", "eval", "train", "policies", "envs", "synth"), "the zoo is a leaf store: no task, "
         "evaluator, policy or training code"),
    Rule(*_p("policies"), _p("eval", "tasks"), "policies import neither eval nor tasks"),
    Rule(*_p("eval"), _p("tasks"), "eval never imports tasks"),
)


def _report(lines: Iterable[str]) -> str:
    return "\n  " + "\n  ".join(lines)


# ------------------------------------------------------------------------------------------------ the package
def test_the_import_graph_was_read():
    edges = import_edges(SRC, PACKAGE)
    modules = module_names(SRC, PACKAGE)
    assert f"{PACKAGE}.models.latent_action.geometry_variants" in modules and f"{PACKAGE}.batch" in modules
    # a known edge, so the checks below cannot pass on an empty graph
    assert any(e.source == f"{PACKAGE}.models.latent_action.geometry_variants" and e.target == f"{PACKAGE}.batch"
               for e in edges)


def test_no_import_cycles():
    edges = import_edges(SRC, PACKAGE)
    found = cycles(edges)
    assert not found, "import cycles " + "; ".join(" <-> ".join(c) for c in found) + ":" + _report(
        e.where(SRC) for e in cycle_edges(edges))


def test_no_upward_imports():
    bad = violations(import_edges(SRC, PACKAGE), RULES)
    assert not bad, "imports against the layering:" + _report(f"{e.where(SRC)}  ({rule.why})" for e, rule in bad)


# ------------------------------------------------------------------------------------------------ the checker itself
def _write(root: Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_checker_finds_cycles_and_violations_and_passes_allowed_edges(tmp_path):
    _write(tmp_path, {
        "toy/__init__.py": "",
        "toy/low/__init__.py": "from toy.low.a import f\n",
        "toy/low/a.py": "import os\n\ndef f():\n    from . import b  # inside a function, relative\n    return b\n",
        "toy/low/b.py": "from toy.low import a\n",
        "toy/high/__init__.py": "",
        "toy/high/c.py": "from ..low.a import f\nimport toy.low.b\n",
        "toy/high/d.py": "from toy.high import c\n",
        "toy/low/e.py": "if False:\n    from toy.high.d import x\n",
    })
    edges = import_edges(tmp_path, "toy")
    seen = {(e.source, e.target, e.line) for e in edges}
    assert ("toy.low.a", "toy.low.b", 4) in seen  # `from . import b` inside a function -> the module toy.low.b
    assert ("toy.low", "toy.low.a", 1) in seen  # a package __init__ is a module of its own
    assert ("toy.high.c", "toy.low.a", 1) in seen and ("toy.high.c", "toy.low.b", 2) in seen
    assert ("toy.high.d", "toy.high.c", 1) in seen  # `from pkg import module`
    assert not any(e.target == "os" for e in edges)  # outside the package

    assert cycles(edges) == [["toy.low.a", "toy.low.b"]]
    assert {(e.source, e.target) for e in cycle_edges(edges)} == {("toy.low.a", "toy.low.b"),
                                                                ("toy.low.b", "toy.low.a")}

    rules = [Rule("toy.low", ("toy.high",), "low below high"),
             Rule("toy.high", ("toy",), "high imports only itself", allowed=("toy.high",))]
    bad = {(e.source, e.target, r.why) for e, r in violations(edges, rules)}
    assert bad == {("toy.low.e", "toy.high.d", "low below high"),
                   ("toy.high.c", "toy.low.a", "high imports only itself"),
                   ("toy.high.c", "toy.low.b", "high imports only itself")}
    # allowed edges are not flagged: high -> high, low -> low
    assert not any(s == "toy.high.d" for s, _, _ in bad) and not any(s == "toy.low.b" for s, _, _ in bad)
    assert under("toy.low.a", "toy.low") and not under("toy.lower", "toy.low")


# ------------------------------------------------------------------------------------------------ bench/
def test_bench_imports_nothing_from_tests():
    bench = SRC.parent / "bench"
    bad = []
    for path in sorted(bench.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] in TEST_MODULES for n in names):
                bad.append(f"{path.relative_to(SRC.parent)}:{node.lineno}: imports {names}")
        if '"tests"' in path.read_text():
            bad.append(f"{path.relative_to(SRC.parent)}: names the tests/ folder (a sys.path entry?)")
    assert not bad, "bench/ imports test code:" + _report(bad)


#: what tests/ holds that bench could import: its top-level modules and folders
TEST_MODULES = {"tests", "gala_testing", "conftest", "fixtures"} | {
    p.stem for p in (SRC.parent / "tests").iterdir() if p.suffix == ".py" or p.is_dir()}
