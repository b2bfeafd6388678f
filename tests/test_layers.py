"""The package's import layers: every import points down (or sideways within a layer), and none closes a circle.

Every module of ``dvrk_model`` is parsed with :mod:`ast` (not imported): module-level AND
function-level imports count (a circle through an import inside a function is still a circle);
imports under ``if TYPE_CHECKING:`` do not. Each module has a layer (:data:`LAYERS`, also in the
README's "Architecture" section); an import from a module to one of a higher layer fails, and so
does any cycle of the import graph (within a layer too). :data:`KNOWN_EDGES` (an allow-list of
exceptions) is empty: every module obeys the rule.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "dvrk_model"

#: layer of each module (prefix match on the dotted name below ``dvrk_model``; the longest prefix wins)
LAYERS: dict[str, int] = {
    # 0 foundation: input checks, SE(3) helpers, limits, I/O, report rows (numpy and stdlib only)
    "_validate": 0, "se3": 0, "_limits": 0, "_io": 0, "_parse": 0, "_report": 0, "_signals": 0, "_version": 0,
    # 1 the arm description (data): arms, bodies, actuation terms, inertials and parameter sets
    "arm": 1, "model": 1, "actuation": 1, "friction": 1, "links": 1,
    # 2 algorithms: DH kinematics on a tree, Newton–Euler and its regressor, the B, C, g partition
    "dh": 2, "newton_euler": 2, "dynamics": 2, "parameter_layout": 2,
    # 3 evaluators of the rigid-body terms (one registry) and the generated code they run
    "evaluators": 3, "backends": 3, "generated": 3,
    # 4 the model: PSM = an arm + an evaluator + actuation
    "psm": 4,
    # 5 applications: dVRK conventions, parameter files, URDF, MJCF/MuJoCo, check, identification,
    #   simulation, estimation, drawing, symbolic derivation and code generation, other robots, CLI plumbing
    "dvrk": 5, "params": 5, "urdf": 5, "_pin": 5, "check": 5, "mjcf": 5, "mujoco": 5, "simulate": 5,
    "estimate": 5, "draw": 5, "identify": 5, "codegen": 5, "symbolic": 5, "robots": 5, "dh_fit": 5,
    "compensation": 5, "sim_result": 5, "_build": 5,
    "_cli": 5,
    # 6 the package facade and the one entry point
    "__init__": 6, "__main__": 6,
}
LAYER_NAMES = ("foundation", "arm description", "algorithms", "evaluators", "model", "applications", "entry")

#: Known edges in modules that other branches are splitting (issue 18: codegen/symbolic by `simd`,
#: mjcf/simulate by `robot`); each is (importer, imported). The integrator empties this list at merge.
KNOWN_EDGES: set[tuple[str, str]] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules that module ``name`` imports anywhere (TYPE_CHECKING blocks excluded)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if name != "__init__" else []
    package = here if is_pkg else here[:-1]
    found: set[str] = set()

    def resolve(mod: str) -> str | None:
        while mod:
            if mod in modules:
                return mod
            mod = mod.rpartition(".")[0]
        return None

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "dvrk_model" or alias.name.startswith("dvrk_model."):
                    target = resolve(alias.name[len("dvrk_model."):]) if "." in alias.name else "__init__"
                    if target:
                        found.add(target)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else list(package)
                mod = ".".join(base + (node.module.split(".") if node.module else []))
            elif node.module and (node.module == "dvrk_model" or node.module.startswith("dvrk_model.")):
                mod = node.module[len("dvrk_model"):].lstrip(".")
            else:
                mod = None
            if mod is not None:
                for alias in node.names:                 # `from . import dvrk` imports the submodule
                    sub = f"{mod}.{alias.name}" if mod else alias.name
                    if sub in modules:
                        found.add(sub)
                    elif mod and resolve(mod):
                        found.add(resolve(mod))
                    elif not mod:
                        found.add("__init__")
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    found.discard(name)
    return found


def _layer(name: str) -> int:
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        key = ".".join(parts[:k])
        if key in LAYERS:
            return LAYERS[key]
    raise KeyError(name)


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _top(name: str) -> str:
    return name.split(".")[0]


def _known(a: str, b: str) -> bool:
    return (_top(a), _top(b)) in KNOWN_EDGES


def test_every_module_has_a_layer(graph):
    missing = [m for m in graph if not any(m == k or m.startswith(k + ".") for k in LAYERS)]
    assert not missing, f"modules without a layer in tests/test_layers.py LAYERS (and the README): {missing}"


def test_imports_point_down(graph):
    up = sorted((a, b, _layer(a), _layer(b)) for a, deps in graph.items() for b in deps
                if _layer(b) > _layer(a) and not _known(a, b))
    assert not up, "imports pointing up (importer, imported, their layers): " + "; ".join(
        f"{a} ({LAYER_NAMES[la]}) -> {b} ({LAYER_NAMES[lb]})" for a, b, la, lb in up)


def test_no_import_cycles(graph):
    edges = {a: {b for b in deps if not _known(a, b)} for a, deps in graph.items()}
    # Tarjan's strongly connected components: any component of more than one module is a circle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                strong(w)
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
                cycles.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles (function-level imports count): {cycles}"


def test_the_core_imports_numpy_only():
    """Layers 0–4 (foundation … PSM) import nothing outside the standard library and numpy at module level."""
    import sys

    allowed = set(sys.stdlib_module_names) | {"numpy", "dvrk_model", "tomli"}
    bad = []
    for name, path in _modules().items():
        if _layer(name) > 4 or name.startswith("evaluators.pinocchio") or name.startswith("generated"):
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:   # module level only: lazy extras are fine
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
            bad += [(name, m) for m in mods if m.split(".")[0] not in allowed]
    assert not bad, bad


def test_the_checker_sees_function_level_imports_and_skips_type_checking(tmp_path):
    pkg = {"a": tmp_path / "a.py", "b": tmp_path / "b.py"}
    pkg["a"].write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import b\n"
                        "def f():\n    from .b import g\n")
    assert _imports("a", pkg["a"], pkg) == {"b"}
    pkg["a"].write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import b\n")
    assert _imports("a", pkg["a"], pkg) == set()
