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
* no package module imports the applications on top (``launchctl/apps``);
* the folders are layers (:data:`LAYERS`): at module level a layer imports only the layers
  below it, and inside a function only through the documented seams (:data:`ALLOWED_UPWARD`);
* no function in the package is longer than 80 lines but the compiled hot loops named in
  :data:`LONG_FUNCTIONS`.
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
    assert {"launchctl.core.model", "launchctl.laws.base", "launchctl.design.flown", "launchctl.apps.cli"} <= MODULES.keys()
    assert "launchctl.core.model" in _edges("launchctl.flight.sim")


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
    """The applications (``launchctl/apps``: the command line, the study, the workspace and
    the requirements file) sit on top: no other module imports them (``__main__`` runs the
    command line)."""
    for m in MODULES:
        if m.startswith("launchctl.apps") or m == "launchctl.__main__":
            continue
        for tgt, names, _ in _imports(m):
            full = {tgt} | {f"{tgt}.{n}" for n in names}
            assert not any(f == "launchctl.apps" or f.startswith("launchctl.apps.") for f in full), (m, tgt)


# --- the layers of the folders (issue 16, item 4): an import-linter "layers" contract ----------

#: The package's layers, lowest first. A module's layer is its folder; the modules at the top of
#: the package (errors, io, provenance, lifeline, progress, tables) are the base every layer may use.
LAYERS = ("base", "core", "vehicle", "laws", "flight", "linear", "design", "campaign", "verify",
          "outputs", "apps")
#: Upward imports allowed inside a function, each with its reason. Nothing else may reach up.
ALLOWED_UPWARD = {
    # a control law's plug-in module sits on the core (its compiled step); its design rule and
    # its Python flight object are built on request, from the layers that use them
    ("laws", "flight"): "the law's flight object (ControlLaw.make_controller)",
    ("laws", "design"): "the law's design rule (ControlLaw.design)",
    # the python-control adapter wraps the flown loop of the design layer as named systems
    ("linear", "design"): "pcontrol.flown_loop_system and friends wrap design.flown",
    # the package's __main__ runs the command line
    ("base", "apps"): "python -m launchctl runs lvctl",
}


def _layer(mod: str) -> str:
    parts = mod.split(".")
    if len(parts) == 1 or (len(parts) == 2 and (ROOT / f"{parts[1]}.py").exists()):
        return "base"
    return parts[1]


def test_every_module_sits_in_a_known_layer():
    """Every folder of the package is a layer of :data:`LAYERS` (a new folder must be placed)."""
    unknown = sorted({_layer(m) for m in MODULES} - set(LAYERS))
    assert not unknown, f"folders that are not a layer of LAYERS: {unknown}"
    # the layers really are folders: the flight code is not at the top any more
    for mod, layer in (("launchctl.flight.sim", "flight"), ("launchctl.vehicle.config", "vehicle"),
                       ("launchctl.linear.linearize", "linear"),
                       ("launchctl.verify.verification", "verify"),
                       ("launchctl.outputs.plots", "outputs"), ("launchctl.apps.cli", "apps")):
        assert mod in MODULES and _layer(mod) == layer


def _upward_imports() -> list[tuple[str, str, str, bool]]:
    out = []
    for mod in MODULES:
        for target, _names, top in _imports(mod):
            if not target.startswith("launchctl"):
                continue
            a, b = _layer(mod), _layer(target)
            if LAYERS.index(b) > LAYERS.index(a):
                out.append((mod, target, f"{a} -> {b}", top))
    return out


def test_module_level_imports_only_reach_down():
    """At module level a layer imports only itself and the layers below it."""
    bad = [u for u in _upward_imports() if u[3] and (_layer(u[0]), _layer(u[1])) != ("base", "apps")]
    assert not bad, "module-level imports reaching up a layer:\n" + "\n".join(
        f"  {m} imports {t} ({arrow})" for m, t, arrow, _ in bad)


def test_function_level_imports_reach_up_only_where_documented():
    """Inside functions too, only the documented plug-in and adapter seams reach up."""
    bad = [u for u in _upward_imports() if (_layer(u[0]), _layer(u[1])) not in ALLOWED_UPWARD]
    assert not bad, "imports reaching up a layer outside ALLOWED_UPWARD:\n" + "\n".join(
        f"  {m} imports {t} ({arrow})" for m, t, arrow, _ in bad)


def test_the_contract_can_fail():
    """The scan sees a real upward import: laws -> design is one (documented) seam."""
    seams = {(_layer(m), _layer(t)) for m, t, _a, _top in _upward_imports()}
    assert ("laws", "design") in seams


#: The functions allowed over 80 lines, each with the measured reason. Splitting them into
#: small compiled functions cost speed that the issue's 10 % budget does not cover on the
#: inner loop (run_loop: +20 % on the open-loop flight, even with inline="always"; eom: +7 %
#: measured, kept whole while the flight benchmarks miss their targets).
LONG_FUNCTIONS = {("launchctl/core/integrator.py", "run_loop"), ("launchctl/core/model.py", "eom")}


#: The functions that fly or compute a result (workflows). Reports read results and draw:
#: no module of ``outputs/`` imports one (issue 16: the Monte Carlo report used to re-fly a
#: run for its replay; the replay is now :mod:`launchctl.verify.replay`).
WORKFLOWS = {
    "launchctl.flight.sim": {"simulate"},
    "launchctl.verify.verification": {"verify_run", "step_comparison"},
    "launchctl.verify.montecarlo": {"run_one", "dispersed_flight", "frequency_mc"},
    "launchctl.verify.replay": {"replay_stored_run"},
    "launchctl.campaign": {"replay_run", "run_campaign"},
    "launchctl.campaign.runner": {"replay_run", "run_campaign"},
    "launchctl.design.confirm": {"confirm_margins"},
    "launchctl.linear.linearize": {"linearize_path"},
}


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if m.startswith("launchctl.outputs")))
def test_reports_do_not_fly(mod):
    flying = [f"{tgt}.{n}" for tgt, names, _ in _imports(mod) for n in names if n in WORKFLOWS.get(tgt, ())]
    assert flying == [], f"{mod} imports workflows: {flying}"


def test_the_report_rule_can_fail():
    """The rule sees an import of a workflow (the check is not vacuous)."""
    src = "from launchctl.verify.verification import verify_run\n"
    node = ast.parse(src).body[0]
    assert node.names[0].name in WORKFLOWS[node.module]


def _docstring_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        return first.end_lineno - first.lineno + 1
    return 0


def test_no_function_longer_than_80_lines():
    """No function of the package is longer than 80 lines of code (``def`` to its last
    line, less its docstring: the numpydoc sections of issue 16 item 5 are documentation,
    not length) but the two compiled hot loops of :data:`LONG_FUNCTIONS`. (Before the
    docstrings were completed every function also met the rule with its docstring counted.)"""
    long = []
    for f in ROOT.rglob("*.py"):
        rel = str(f.relative_to(ROOT.parent))
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1 - _docstring_lines(node)
                if n > 80 and (rel, node.name) not in LONG_FUNCTIONS:
                    long.append(f"{rel}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "functions over 80 lines:\n  " + "\n  ".join(long)
    # the exemptions are still real (remove one when its function is split)
    for rel, name in LONG_FUNCTIONS:
        tree = ast.parse((ROOT.parent / rel).read_text(encoding="utf-8"))
        assert any(isinstance(n, ast.FunctionDef) and n.name == name for n in ast.walk(tree)), (rel, name)
