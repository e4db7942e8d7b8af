"""Numpydoc check of every public function and method of the package.

A function is public when its name, its class's name and every part of its module path
(but ``__init__.py``) do not start with ``_``. Each must have a docstring that numpydoc's own
parser (``numpydoc.docscrape.NumpyDocString``) reads without a warning, with

* a ``Parameters`` section naming every parameter (but ``self`` and ``cls``; ``*args`` and
  ``**kwargs`` by either spelling), and no parameter the function does not have;
* a ``Returns`` (or ``Yields``) section when the return annotation is not ``None``.

Properties are exempt (numpydoc documents them as attributes); so are ``__init__`` and the
other dunder methods (the class docstring documents the constructor). The functions are found
by reading the source with ``ast``, so a numba-compiled function is checked like any other.

``python scripts/docstring_check.py [PATH ...]`` prints one line per finding (``file:line:
name: problem``) and exits 1 when there is one; ``tests/test_docstrings.py`` runs it on the
whole package.
"""

from __future__ import annotations

import ast
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

from numpydoc.docscrape import NumpyDocString

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "launchctl"


def _public_module(path: Path) -> bool:
    rel = path.relative_to(PACKAGE.parent)
    return not any(p.startswith("_") and p != "__init__.py" for p in rel.parts)


def _is_property(fn: ast.FunctionDef) -> bool:
    for d in fn.decorator_list:
        name = d.id if isinstance(d, ast.Name) else d.attr if isinstance(d, ast.Attribute) else ""
        if name in ("property", "cached_property", "setter", "deleter"):
            return True
    return False


def public_functions(path: Path) -> Iterator[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """``(qualified name, node)`` of each public function and method of one module file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not node.name.startswith("_"):
            yield node.name, node
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for m in node.body:
                if isinstance(m, ast.FunctionDef | ast.AsyncFunctionDef) and not m.name.startswith("_") \
                        and not _is_property(m):
                    yield f"{node.name}.{m.name}", m


def _parameters(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]
    if a.vararg:
        names.append("*" + a.vararg.arg)
    if a.kwarg:
        names.append("**" + a.kwarg.arg)
    return names


def _returns_value(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    r = fn.returns
    if r is None:
        return False
    if isinstance(r, ast.Constant) and r.value in (None, "None"):
        return False
    return not (isinstance(r, ast.Name) and r.id in ("None", "NoReturn", "Never"))


def problems(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    """What is missing or wrong in one function's docstring (empty when it is complete)."""
    doc = ast.get_docstring(fn)
    if not doc:
        return ["no docstring"]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        try:
            parsed = NumpyDocString(doc)
        except Exception as exc:  # numpydoc raises ValueError on a malformed section
            return [f"numpydoc cannot parse it: {exc}".splitlines()[0]]
    out = [f"numpydoc: {w.message}".splitlines()[0] for w in rec]
    want = _parameters(fn)
    documented: list[str] = []
    for p in parsed["Parameters"]:
        documented += [n.strip() for n in p.name.split(",") if n.strip()]
    bare = {n.lstrip("*") for n in documented}
    missing = [n for n in want if n not in documented and n.lstrip("*") not in bare]
    extra = [n for n in documented if n.lstrip("*") not in {w.lstrip("*") for w in want}]
    if want and not parsed["Parameters"]:
        out.append("no Parameters section")
    elif missing:
        out.append(f"Parameters does not document {', '.join(missing)}")
    if extra:
        out.append(f"Parameters documents {', '.join(extra)}, which it does not have")
    if _returns_value(fn) and not (parsed["Returns"] or parsed["Yields"]):
        out.append("no Returns section")
    return out


def findings(paths: list[Path]) -> list[str]:
    """One ``file:line: name: problem`` line per finding under ``paths`` (files or folders)."""
    files: list[Path] = []
    for p in paths:
        p = p.resolve()
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    out = []
    for f in files:
        if not _public_module(f):
            continue
        for name, fn in public_functions(f):
            for prob in problems(fn):
                out.append(f"{f.relative_to(ROOT)}:{fn.lineno}: {name}: {prob}")
    return out


if __name__ == "__main__":
    found = findings([Path(a) for a in sys.argv[1:]] or [PACKAGE])
    print("\n".join(found))
    print(f"{len(found)} finding(s)", file=sys.stderr)
    sys.exit(1 if found else 0)
