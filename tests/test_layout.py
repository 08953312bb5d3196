"""The code's layout: imports go one way, packages by concern, modules a reader can hold."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ioc", "forward")
MAX_LINES = 400


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules a module imports, at any depth of its code (lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from a.b import c` imports a.b, and a.b.c too when c is a module.
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        out.update(n for n in names if n in modules)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, modules) - {name} for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (a list of modules, first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_no_module_imports_itself_back_through_others() -> None:
    # The package __init__ files re-export lazily (PEP 562), so they are left out of the graph.
    graph = {m: {i for i in deps if i not in PACKAGES} for m, deps in _graph().items() if m not in PACKAGES}
    assert _cycle(graph) is None, f"import cycle: {' -> '.join(_cycle(graph))}"


def test_the_forward_problem_never_imports_the_inverse_one() -> None:
    offenders = {m: sorted(d for d in deps if d.split(".")[0] == "ioc")
                 for m, deps in _graph().items() if m.split(".")[0] == "forward"}
    assert not {m: d for m, d in offenders.items() if d}


# ioc's subpackages in import order: each may import those before it, never one after it.
LAYERS = ("ioc.osim", "ioc.mocap", "ioc.simulation", "ioc.estimators", "ioc.study", "ioc.outputs", "ioc.cli")


def _layer(module: str) -> int | None:
    return next((i for i, layer in enumerate(LAYERS) if module == layer or module.startswith(layer + ".")), None)


def test_ioc_imports_go_one_way_from_the_mocap_to_the_command_line() -> None:
    upward = sorted((m, d) for m, deps in _graph().items() for d in deps
                    if _layer(m) is not None and _layer(d) is not None and _layer(d) > _layer(m))
    assert not upward, upward


def test_the_public_api_is_listed_and_loads_without_the_solver_at_import() -> None:
    import subprocess
    import sys

    code = ("import sys, ioc, forward; heavy = 'crocoddyl' in sys.modules; "
            "[getattr(ioc, n) for n in ioc.__all__]; [getattr(forward, n) for n in forward.__all__]; "
            "print(heavy, len(ioc.__all__), len(forward.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "False" and int(out[1]) >= 10 and int(out[2]) >= 5, out


def test_ioc_is_split_into_packages_by_concern() -> None:
    subpackages = sorted(p.parent.name for p in (ROOT / "ioc").glob("*/__init__.py"))
    assert len(subpackages) >= 4, subpackages
    flat = sorted(p.name for p in (ROOT / "ioc").glob("*.py") if p.name != "__init__.py")
    assert len(flat) <= 6, f"ioc/ still holds {len(flat)} loose modules: {flat}"


@pytest.mark.parametrize("name", sorted(_modules()))
def test_a_module_stays_under_the_line_budget(name: str) -> None:
    lines = len(_modules()[name].read_text().splitlines())
    assert lines <= MAX_LINES, f"{name}: {lines} lines"


def test_the_wheel_carries_every_shipped_file() -> None:
    """data/, models/ and the docs reach a non-editable install: pyproject's package data covers every file."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapped, package_data = config["package-dir"], config["package-data"]
    assert set(package_data) <= set(config["packages"])
    shipped = set()
    for package, patterns in package_data.items():
        root = next(((ROOT / folder, package[len(name):].lstrip(".")) for name, folder in mapped.items()
                     if package == name or package.startswith(name + ".")), (ROOT, package))
        folder = root[0].joinpath(*root[1].split(".")) if root[1] else root[0]
        shipped |= {p for pattern in patterns for p in folder.glob(pattern) if p.is_file()}
    expected = {p for d in ("data", "models", "ioc/docs") for p in (ROOT / d).rglob("*") if p.is_file()}
    assert not expected - shipped, sorted(str(p.relative_to(ROOT)) for p in expected - shipped)


def test_every_package_reaches_the_wheel() -> None:
    """A subpackage missing from pyproject's list installs without its modules (the editable install hides it)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("forward", "ioc")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
