"""Numpydoc on every public function (issue 16 item 5), checked as python-control checks its
own: ``scripts/docstring_check.py`` parses each docstring with numpydoc's parser and compares
its Parameters with the signature. The first tests show the checker catches each fault."""

from __future__ import annotations

import ast
import importlib.util
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docstring_check", ROOT / "scripts" / "docstring_check.py")
dc = importlib.util.module_from_spec(_spec)
sys.modules["docstring_check"] = dc
_spec.loader.exec_module(dc)


def _problems(src: str) -> list[str]:
    fn = ast.parse(textwrap.dedent(src)).body[0]
    return dc.problems(fn)


GOOD = '''
def f(a: float, b: int = 1, *rest: float, c: str = "", **kw: float) -> float:
    """One line.

    Parameters
    ----------
    a, b : float, int
        Two numbers, m.
    *rest : float
        More.
    c : str
        A name.
    **kw : float
        Options.

    Returns
    -------
    float
        The sum, m.
    """
'''


def test_a_complete_docstring_has_no_finding():
    assert _problems(GOOD) == []


@pytest.mark.parametrize(("edit", "expected"), [
    (lambda s: s.replace("    c : str\n        A name.\n", ""), "Parameters does not document c"),
    (lambda s: s.replace("**kw : float", "**kwargs : float"), "Parameters documents **kwargs, which it does not have"),
    (lambda s: s.split("    Returns")[0] + '    """\n', "no Returns section"),
    (lambda s: s.split("    Parameters")[0] + '    """\n', "no Parameters section"),
    (lambda s: s.split('"""')[0] + "    pass\n", "no docstring"),
])
def test_the_checker_finds_each_fault(edit, expected):
    assert expected in _problems(edit(GOOD))


def test_a_function_without_parameters_or_value_needs_only_a_docstring():
    assert _problems('def g() -> None:\n    """Do it."""\n') == []
    assert _problems('def g(self) -> None:\n    """Do it."""\n') == []


def test_properties_and_private_names_are_not_checked(tmp_path):
    mod = tmp_path / "m.py"
    mod.write_text(textwrap.dedent('''
        class A:
            @property
            def x(self) -> float:
                return 1.0
            def _hidden(self, y):
                pass
        def _private(z):
            pass
        def shown(z):
            pass
    '''), encoding="utf-8")
    assert [n for n, _ in dc.public_functions(mod)] == ["shown"]


def test_every_public_function_of_the_package_has_numpydoc():
    """Issue 16 item 5: 0 findings over ``launchctl/`` (888 when the checker was written,
    over 583 public functions and methods)."""
    found = dc.findings([ROOT / "launchctl"])
    assert found == [], f"{len(found)} finding(s):\n" + "\n".join(found[:40])
    assert len([n for f in (ROOT / "launchctl").rglob("*.py") if dc._public_module(f)
                for n, _ in dc.public_functions(f)]) > 500  # the check saw the package
