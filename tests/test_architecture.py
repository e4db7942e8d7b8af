"""The package's layering, checked on its source (issue 16; an import-linter equivalent).

Read with :mod:`ast`, no import executed:

* no import cycle among the package's modules at module level;
* no module imports another module's private name (``from x import _y``; dunders such as
  ``__version__`` are public by convention);
* the numerical core (``launchctl/core``) imports nothing of the package outside itself,
  and none of python-control, Rerun, matplotlib, filterpy or Dask, even inside a function;
* the control laws (``launchctl/laws``) import, at module level, only the core and the
  error types (the layers below them): their design rules and flight objects reach the
  layers above through function-local imports;
* no package module imports ``launchctl.cli`` or ``launchctl.study`` (the applications on
  top).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "launchctl"
ADAPTERS = ("control", "rerun", "matplotlib", "filterpy", "dask", "distributed")


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


MODULES = _modules()


def _target(mod: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    parts = mod.split(".")
    pkg = parts if MODULES[mod].name == "__init__.py" else parts[:-1]
    pkg = pkg[:len(pkg) - node.level + 1]
    return ".".join(pkg + ([node.module] if node.module else []))


def _imports(mod: str) -> list[tuple[str, list[str], bool]]:
    """``(target module, imported names, at module level)`` of every import in ``mod``."""
    tree = ast.parse(MODULES[mod].read_text(encoding="utf-8"))
    top = {id(n) for n in tree.body}
    # imports under "if TYPE_CHECKING:" at module level are annotations only
    typing_only = set()
    for n in tree.body:
        if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
            typing_only.update(id(m) for m in ast.walk(n))
    out = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom):
            out.append((_target(mod, node), [a.name for a in node.names], id(node) in top))
        elif isinstance(node, ast.Import):
            out.extend((a.name, [], id(node) in top) for a in node.names)
    return out


def _edges(mod: str) -> set[str]:
    """The package modules ``mod`` imports at module level."""
    out = set()
    for tgt, names, top in _imports(mod):
        if not top or not tgt.startswith("launchctl"):
            continue
        subs = {f"{tgt}.{n}" for n in names} & MODULES.keys()
        out |= subs if subs else {tgt}
    return out & MODULES.keys()


def test_the_scan_sees_the_package():
    assert {"launchctl.core.model", "launchctl.laws.base", "launchctl.design.flown", "launchctl.cli"} <= MODULES.keys()
    assert "launchctl.core.model" in _edges("launchctl.sim")


def test_no_import_cycle_at_module_level():
    graph = {m: _edges(m) for m in MODULES}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif not state.get(v):
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for m in sorted(MODULES):
        if not state.get(m):
            visit(m, [])
    assert not cycles, cycles


def test_no_private_name_imported_across_modules():
    bad = [(m, tgt, n) for m in MODULES for tgt, names, _ in _imports(m) if tgt.startswith("launchctl") and tgt != m
           for n in names if n.startswith("_") and not (n.startswith("__") and n.endswith("__"))]
    assert not bad, bad


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if m.startswith("launchctl.core")))
def test_the_core_imports_only_itself_and_no_adapter(mod):
    for tgt, _, _ in _imports(mod):
        if tgt.startswith("launchctl"):
            assert tgt.startswith("launchctl.core"), (mod, tgt)
        assert tgt.split(".")[0] not in ADAPTERS, (mod, tgt)


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if m.startswith("launchctl.laws")))
def test_the_laws_sit_on_the_core(mod):
    for tgt, _, top in _imports(mod):
        if top and tgt.startswith("launchctl"):
            assert tgt.startswith(("launchctl.core", "launchctl.laws", "launchctl.errors")), (mod, tgt)
        if top:
            assert tgt.split(".")[0] not in ADAPTERS, (mod, tgt)


def test_nothing_imports_the_applications():
    for m in MODULES:
        if m in ("launchctl.cli", "launchctl.study", "launchctl.__main__"):
            continue
        for tgt, names, _ in _imports(m):
            full = {tgt} | {f"{tgt}.{n}" for n in names}
            assert not full & {"launchctl.cli", "launchctl.study"}, (m, tgt)
