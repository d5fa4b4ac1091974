"""The package layout is the architecture (docs/architecture.md): each folder of ``purevfh/`` is
one layer, and a module imports only from its own folder or from a layer below it. The graph
is derived from the source (every ``import``, at any nesting level, so a lazy import inside a
function counts like one at the top), so a new upward edge or cycle fails here, named.

Also held here: no function outside the compiled kernels is over 100 lines, and no module uses
another module's private (``_``-prefixed) name."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "purevfh"

#: The layers, lowest first. ``purevfh/__init__.py`` (the version) sits below all of them.
LAYERS = ("model", "worlds", "sim", "kernels", "engine", "store", "recording", "study",
          "report", "cli")

#: Private names of the standard library and NamedTuple's API that code may use on objects.
STD_PRIVATE = {"_fields", "_asdict", "_replace", "_make", "_exit", "_field_defaults"}

MAX_FUNCTION_LINES = 100


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under ``root`` (a package directory)."""
    out = {}
    for p in root.rglob("*.py"):
        parts = list(p.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _target(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = package[:len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the modules of the same package it imports (``from a import b`` names module
    ``a.b`` when that is a module, else ``a``)."""
    mods = modules(root)
    top = root.name
    graph: dict[str, set[str]] = {}
    for m, p in mods.items():
        out = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom):
                tgt = _target(m, p, node)
                if tgt == top or tgt.startswith(top + "."):
                    for a in node.names:
                        sub = f"{tgt}.{a.name}"
                        out.add(sub if sub in mods else tgt)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name.split(".")[0] == top)
        graph[m] = {t for t in out if t in mods and t != m}
    return graph


def layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def upward_edges(graph: dict[str, set[str]], layers=LAYERS) -> list[str]:
    """Imports from a module into a higher layer (or out of the root module)."""
    rank = {name: i for i, name in enumerate(layers)}
    rank[""] = -1
    bad = []
    for m, targets in graph.items():
        for t in targets:
            a, b = layer_of(m), layer_of(t)
            if a != b and rank.get(b, len(layers)) >= rank.get(a, len(layers)):
                bad.append(f"{m} -> {t}")
    return sorted(bad)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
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


def package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for m, targets in graph.items():
        out.setdefault(layer_of(m), set()).update(
            layer_of(t) for t in targets if layer_of(t) != layer_of(m))
    return out


def test_every_folder_is_a_layer():
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert folders == set(LAYERS)
    loose = sorted(p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py")
    assert loose == [], f"modules outside the layer folders: {loose}"


def test_imports_only_go_down_and_nothing_is_a_cycle():
    graph = import_graph(PACKAGE)
    assert upward_edges(graph) == []
    assert cycles(graph) == []
    assert cycles(package_graph(graph)) == []


def test_the_engines_share_only_the_model():
    # the reference imports neither the kernels nor the engine switch; the interface that both
    # engines return imports no other purevfh module
    graph = import_graph(PACKAGE)
    for m, targets in graph.items():
        if layer_of(m) == "sim":
            assert not {t for t in targets if layer_of(t) in ("kernels", "engine")}, m
    assert graph["purevfh.model.interface"] == set()


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root / "pkg"


def test_the_checks_find_a_planted_upward_edge_and_cycle(tmp_path):
    # the oracle: a three-module package with one edge up (model -> engine, lazily inside a
    # function) and so a cycle model.a -> engine.b -> model.a
    pkg = _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/model/__init__.py": "",
        "pkg/model/a.py": "def f():\n    from ..engine import b\n",
        "pkg/engine/__init__.py": "",
        "pkg/engine/b.py": "from pkg.model.a import f\n",
        "pkg/engine/c.py": "from . import b\n",
    })
    graph = import_graph(pkg)
    assert graph["pkg.model.a"] == {"pkg.engine.b"}
    assert graph["pkg.engine.c"] == {"pkg.engine.b"}
    assert upward_edges(graph, ("model", "engine")) == ["pkg.model.a -> pkg.engine.b"]
    assert cycles(graph) == [["pkg.engine.b", "pkg.model.a"]]
    assert cycles(package_graph(graph)) == [["engine", "model"]]


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    out = []
    for m, p in sorted(modules(root).items()):
        if layer_of(m) == "kernels":  # compiled loops are written flat on purpose (README)
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append(f"{m}.{node.name}: {n} lines")
    return out


def test_no_function_outside_the_kernels_is_over_100_lines():
    assert long_functions(PACKAGE) == []


def private_uses(root: Path) -> list[str]:
    """Uses of another module's ``_name``: imported by name, or read off an imported module."""
    mods = modules(root)
    out = []
    for m, p in sorted(mods.items()):
        tree = ast.parse(p.read_text())
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                tgt = _target(m, p, node)
                if tgt.split(".")[0] != root.name:
                    continue
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        out.append(f"{m}: {tgt}.{a.name}")
                    if f"{tgt}.{a.name}" in mods:
                        aliases[a.asname or a.name] = f"{tgt}.{a.name}"
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__") and node.attr not in STD_PRIVATE
                    and isinstance(node.value, ast.Name) and node.value.id in aliases):
                out.append(f"{m}: {aliases[node.value.id]}.{node.attr}")
    return out


def test_no_module_uses_another_modules_private_names():
    assert private_uses(PACKAGE) == []


def test_the_style_checks_find_planted_faults(tmp_path):
    pkg = _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/model/__init__.py": "",
        "pkg/model/a.py": "def _hidden():\n    pass\n\n\ndef long():\n" + "    x = 1\n" * 100,
        "pkg/model/b.py": "from . import a\nfrom .a import _hidden\n\na._hidden()\n",
    })
    assert long_functions(pkg) == ["pkg.model.a.long: 101 lines"]
    assert private_uses(pkg) == ["pkg.model.b: pkg.model.a._hidden",
                                 "pkg.model.b: pkg.model.a._hidden"]
