"""The package's layout rules, checked on its source: no import cycles, no upward imports.

Imports are read with ``ast`` from every module of ``src/adrswarm``, including imports inside
functions (a lazy import still ties two modules together), but not those under
``if TYPE_CHECKING:`` (read by type checkers only, never run). ``from package import name`` counts
as an import of ``package.name`` when that is a module, else of ``package``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"
PACKAGE = SRC / "adrswarm"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _drop_type_checking_blocks(tree: ast.Module) -> None:
    """Empty every ``if TYPE_CHECKING:`` block of ``tree`` (in place)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            node.body = [ast.Pass()]


def _imports(name: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    _drop_type_checking_blocks(tree)
    is_package = path.name == "__init__.py"
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names if alias.name.startswith("adrswarm"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if not module.startswith("adrswarm"):
                continue
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                out.add(sub if sub in MODULES else module)
    out.discard(name)
    return {m for m in out if m in MODULES}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def _importers_of(prefix: str) -> set[str]:
    return {m for m, deps in GRAPH.items() if any(d == prefix or d.startswith(prefix + ".") for d in deps)}


#: module (or package prefix) -> the adrswarm modules it may import, by prefix
LOWER_LAYERS = {
    "adrswarm.options": ("adrswarm.options",),
    "adrswarm.numerics": (),
    "adrswarm.probe": (),
    "adrswarm._jit": (),
    "adrswarm.tables": (),
    "adrswarm.expression": ("adrswarm.tables",),
    "adrswarm.interpreter": ("adrswarm._jit", "adrswarm.expression"),
    "adrswarm.neighbors": ("adrswarm._jit",),
    "adrswarm.micro.random": ("adrswarm._jit",),
    "adrswarm.rates": ("adrswarm._jit", "adrswarm.expression", "adrswarm.interpreter", "adrswarm.tables"),
    "adrswarm.environment.arrays": (),
    "adrswarm.environment.compiled": ("adrswarm._jit", "adrswarm.environment.arrays"),
}
#: the numba modules: arrays and scalars only, never the friendly API
COMPILED = (
    "adrswarm.micro.compiled",
    "adrswarm.macro.sph.compiled",
    "adrswarm.macro.fv.compiled",
    "adrswarm.environment.compiled",
)
KERNEL_DEPENDENCIES = (
    "adrswarm._jit",
    "adrswarm.numerics",
    "adrswarm.expression",
    "adrswarm.interpreter",
    "adrswarm.neighbors",
    "adrswarm.micro.random",
    "adrswarm.rates",
    "adrswarm.tables",
    "adrswarm.environment.arrays",
    "adrswarm.environment.compiled",
)


def _allowed(dep: str, prefixes) -> bool:
    return any(dep == p or dep.startswith(p + ".") for p in prefixes)


@pytest.mark.parametrize("layer", sorted(LOWER_LAYERS))
def test_lower_layers_import_nothing_above_them(layer):
    members = [m for m in GRAPH if m == layer or m.startswith(layer + ".")]
    assert members, layer
    bad = {m: sorted(d for d in GRAPH[m] if not _allowed(d, LOWER_LAYERS[layer])) for m in members}
    assert not any(bad.values()), bad


@pytest.mark.parametrize("module", COMPILED)
def test_compiled_code_never_imports_the_api(module):
    assert not [d for d in GRAPH[module] if not _allowed(d, KERNEL_DEPENDENCIES)]


def test_scenario_imports_no_model():
    models = (
        "adrswarm.micro",
        "adrswarm.macro",
        "adrswarm.wellmixed",
        "adrswarm.simulate",
        "adrswarm.design",
        "adrswarm.policy",
        "adrswarm.cli",
        "adrswarm.result",
    )
    package = [m for m in GRAPH if _allowed(m, ("adrswarm.scenario",))]
    assert len(package) > 1, package
    assert not [d for m in package for d in GRAPH[m] if _allowed(d, models)]


def test_only_the_command_line_imports_cli_and_click():
    # ``python -m adrswarm`` is the command line too
    assert {m for m in _importers_of("adrswarm.cli") if not m.startswith("adrswarm.cli")} == {"adrswarm.__main__"}
    uses_click = {m for m, p in MODULES.items() if "import click" in p.read_text()}
    assert {m for m in uses_click if not m.startswith("adrswarm.cli")} == set()


#: The layers of the package, lowest first: a module imports only modules of its own layer (the
#: cycle test keeps those apart) or of a lower one, never upward. A new top-level module or
#: package is added to the layer it belongs to.
LAYERS = (
    (
        "_version",
        "_jit",
        "atomic",
        "geometry",
        "info",
        "numerics",
        "probe",
        "progress",
        "neighbors",
        "options",
        "tables",
        "environment",
    ),
    ("expression",),
    ("interpreter", "motion", "network"),
    ("rates", "encounter"),
    ("scenario",),
    ("scenarios", "result"),
    ("micro", "macro", "wellmixed", "compare", "metrics", "policy", "robot"),
    ("resources", "flight_state"),
    ("simulate",),
    ("design", "adjoint"),  # gradients of design objectives, used by design's optimal control
    ("plot", "warmup"),
    ("app", "reproduce"),
    ("adrswarm",),  # the package's own __init__: the public API
    ("cli",),
    ("__main__",),
)
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_every_module_has_a_layer():
    assert {_top(m) for m in GRAPH} - set(RANK) == set()


def _upward(graph) -> list[str]:
    return sorted(f"{m} -> {d}" for m, deps in graph.items() for d in deps if RANK[_top(d)] > RANK[_top(m)])


def test_no_module_imports_from_a_higher_layer():
    # the checker sees the one upward import the package had (simulate used design's flight state)
    assert _upward({"adrswarm.simulate": {"adrswarm.design.flight_state"}}) == [
        "adrswarm.simulate -> adrswarm.design.flight_state"
    ]
    assert _upward(GRAPH) == []


def test_the_r_e_flag_is_declared_once():
    declared = [m for m, p in MODULES.items() if '"--r-e"' in p.read_text()]
    assert declared == ["adrswarm.cli.args"], declared
