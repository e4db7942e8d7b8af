"""The hostile-user census of issue 18 (``scripts/fault_census.py``), run as a test.

Every case runs ``lvctl`` in a fresh process on prepared files and must end as the issue
asks (exit 2 and one stderr line naming the file or option and the cause, 130 for
Ctrl-C, 1 for a verdict), with no traceback and the files it must not touch unchanged.
The default run takes the cheap cases; the whole census (about 4 minutes) is in the slow
set (``make test-slow``).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "fault_census", Path(__file__).resolve().parents[1] / "scripts" / "fault_census.py")
census = importlib.util.module_from_spec(_spec)
sys.modules["fault_census"] = census  # (its dataclasses look their module up there)
_spec.loader.exec_module(census)  # type: ignore[union-attr]

CHEAP = ("--runs 10^12", "--workers 1e10", "simulation.t_max_s = 1e7", "a nozzle misalignment of 1e300 rad",
         "aero.table = /etc/passwd", "base = ../outside.toml", "--vehicle /dev/zero", "study --out EXISTING_FILE")


@pytest.mark.parametrize("name", CHEAP)
def test_cheap_census_case(name):
    rows = census.run(only=name)
    assert len(rows) == 1, [r["case"] for r in rows]
    r = rows[0]
    assert r["ok"], r
    assert r["exit"] == 2 and r["stderr_lines"] == 1 and not r["traceback"] and r["files_kept"]


def test_census_cases_are_unique_and_cover_every_class():
    names = [c.name for c in census.cases()]
    assert len(names) == len(set(names))
    assert {c.group.split()[0] for c in census.cases()} == {str(i) for i in range(1, 10)}  # the 9 classes


@pytest.mark.slow  # about 4 minutes: the whole census (`make test-slow`)
def test_whole_census():
    rows = census.run()
    missed = [r for r in rows if not r["ok"]]
    assert not missed, census.markdown(missed)
