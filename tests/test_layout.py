"""The package's structure: no import cycles, bounded module and class sizes, a small top
level, and library code that raises only the library's exceptions."""

from __future__ import annotations

import ast
import builtins
import importlib
import pkgutil
from pathlib import Path

import pytest

import fjr_pin as fp
from fjr_pin import exceptions

PKG = Path(fp.__file__).parent
MODULES = {
    (".".join(p.relative_to(PKG.parent).with_suffix("").parts)).removesuffix(".__init__"): p
    for p in PKG.rglob("*.py")
}
#: Builtins that protocols require (abstract methods, attribute lookup, ``python -m``).
PROTOCOL_RAISES = {
    "NotImplementedError", "AttributeError", "SystemExit", "StopIteration", "KeyboardInterrupt",
}


def _runtime_imports(path: Path, module: str) -> set[str]:
    """Modules of fjr_pin that ``module`` imports at run time (any depth, TYPE_CHECKING aside)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(sub) for sub in ast.walk(node))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            names = [target, *(f"{target}.{a.name}" for a in node.names)]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out.update(n for n in names if n in MODULES and n not in (module, "fjr_pin"))
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_cycle_finder_finds_a_planted_cycle() -> None:
    """The checker itself can fail: a → b → c → a is reported, a DAG is not."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_import_cycles() -> None:
    """No two modules of fjr_pin import each other, directly or through others."""
    graph = {m: _runtime_imports(p, m) for m, p in MODULES.items()}
    assert _cycles(graph) == []


def test_every_module_imports() -> None:
    """Each module imports on its own (no hidden order dependence)."""
    for info in pkgutil.walk_packages([str(PKG)], prefix="fjr_pin."):
        if info.name.startswith("fjr_pin._urdf"):
            continue
        importlib.import_module(info.name)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_and_class_sizes(module: str) -> None:
    """No module above 800 lines and no class above 450 lines."""
    src = MODULES[module].read_text(encoding="utf-8")
    assert src.count("\n") <= 800, f"{module} has {src.count(chr(10))} lines"
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.ClassDef):
            size = (node.end_lineno or node.lineno) - node.lineno + 1
            assert size <= 450, f"class {module}.{node.name} has {size} lines"


def _private_imports(path: Path, module: str) -> list[str]:
    """``from fjr_pin.x import _name`` of ``module`` from another fjr_pin module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        target = node.module or ""
        if node.level:
            parts = package.split(".")
            base = ".".join(parts[: len(parts) - node.level + 1])
            target = f"{base}.{node.module}" if node.module else base
        if not target.startswith("fjr_pin") or target == module:
            continue
        out += [f"{target}.{a.name}" for a in node.names
                if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_private_import_finder_finds_a_planted_one(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("from fjr_pin.sim.result import _Hidden, Public\nfrom . import _x\n")
    assert _private_imports(src, "fjr_pin.sim.m") == ["fjr_pin.sim.result._Hidden",
                                                      "fjr_pin.sim._x"]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_private_imports_across_modules(module: str) -> None:
    """A module uses another's public names only: a split that needs the other half's
    private names needs an interface."""
    assert _private_imports(MODULES[module], module) == []


def test_top_level_is_the_pipeline() -> None:
    """The top level lists about 25 pipeline names; every listed name exists."""
    assert 20 <= len(fp.__all__) <= 32
    for name in fp.__all__:
        assert getattr(fp, name) is not None
    for name in exceptions.__all__:  # still reachable as fp.<Error>
        assert getattr(fp, name) is getattr(exceptions, name)
    with pytest.raises(AttributeError):
        fp.NoSuchThing  # noqa: B018


def test_exceptions_subclass_a_builtin() -> None:
    """Every library exception is an FjrPinError and also a builtin exception."""
    builtin_errors = tuple(
        v for v in vars(builtins).values() if isinstance(v, type) and issubclass(v, Exception)
    )
    for name in exceptions.__all__:
        cls = getattr(exceptions, name)
        assert issubclass(cls, exceptions.FjrPinError)
        if cls is not exceptions.FjrPinError:
            assert any(b is not Exception and issubclass(cls, b) for b in builtin_errors), name


@pytest.mark.parametrize("module", sorted(MODULES))
def test_library_raises_only_its_exceptions(module: str) -> None:
    """``raise SomeBuiltinError(...)`` does not appear in library code (protocol ones aside)."""
    builtin_errors = {
        k for k, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, BaseException)
    }
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(exc, ast.Name) and exc.id in builtin_errors - PROTOCOL_RAISES:
                bad.append(f"line {node.lineno}: raise {exc.id}")
    assert bad == []
