"""The package's shape: layers import only downwards, no module imports itself through
others (function-level imports included), and functions stay short."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mmvs_drake"
#: The floors, lowest first: a module may import from its own floor or a lower one. The
#: top-level modules are the ground floor; the CLI (``experiments/cli.py``) is the top one,
#: which nothing imports.
LAYERS = (
    "",  # mmvs_drake.checks, mmvs_drake.commands, mmvs_drake.yaml_check
    "robot",
    "vision",
    "control",
    "scenarios",
    "experiments",
    "bridge",
    "campaigns",
    "benchmarks",
    "cli",
)
CLI = "mmvs_drake.experiments.cli"
MAX_FUNCTION_LINES = 60


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    parts = parts[:-1] if parts[-1] == "__init__" else parts
    return ".".join(("mmvs_drake", *parts))


def _layer(module: str) -> int | None:
    """The floor of a module of the package (None for other modules)."""
    if module == CLI:
        return LAYERS.index("cli")
    parts = module.split(".")
    if parts[0] != "mmvs_drake":
        return None
    if len(parts) == 2 and (PACKAGE / f"{parts[1]}.py").is_file():
        return LAYERS.index("")
    if len(parts) > 1 and parts[1] in LAYERS:
        return LAYERS.index(parts[1])
    return None


def _imports(tree: ast.AST) -> list[str]:
    """Every module an AST imports, at any depth (function-level imports too)."""
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            names += [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
    return names


def _graph() -> dict[str, set[str]]:
    """Module → the package's modules it imports (``from a import b`` counts as ``a.b``
    when ``b`` is a module)."""
    modules = {_module_name(p): p for p in _modules()}
    graph = {}
    for name, path in modules.items():
        found = {m for m in _imports(ast.parse(path.read_text())) if m in modules}
        graph[name] = found - {name}
    return graph


def test_every_package_and_module_has_a_floor():
    for path in _modules():
        name = _module_name(path)
        if name == "mmvs_drake":
            continue
        assert _layer(name) is not None, f"{name} is on no floor of LAYERS"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_import_from_a_higher_layer(path):
    own = _layer(_module_name(path))
    if own is None:
        return
    for name in _imports(ast.parse(path.read_text())):
        other = _layer(name)
        assert other is None or other <= own, (
            f"{_module_name(path)} ({LAYERS[own] or 'top-level'}) imports {name} ({LAYERS[other]})"
        )


def test_nothing_imports_the_cli():
    users = [name for name, imported in _graph().items() if CLI in imported]
    assert users == [], users


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (its modules in order), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for other in sorted(graph[node]):
            if state.get(other) == 1:
                return [*path[path.index(other) :], other]
            if other not in state and (found := visit(other)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_no_import_circle_even_through_function_level_imports():
    assert _cycle(_graph()) is None, " -> ".join(_cycle(_graph()))


def test_the_circle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize(
    "path",
    [p for p in _modules() if "benchmarks" not in p.parts],
    ids=lambda p: str(p.relative_to(PACKAGE)),
)
def test_no_function_is_longer_than_the_limit(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = node.end_lineno - node.lineno + 1
            assert lines <= MAX_FUNCTION_LINES, f"{path.name}:{node.lineno} {node.name}: {lines}"
