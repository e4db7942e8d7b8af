"""Progress of the joint design on stderr (issue 15: every step longer than about 2 s shows
its count, rate and time left): the phases of :func:`launchctl.design.system.design_to_fixed_point`
(each round's attitude laws, guidance search and final check) through
:class:`launchctl.progress.Phases`, and the design unchanged by them.

The small design is the plug-in test's: three slices (40 s, max q at 86.31 s, 115 s) of the
built-in flight, both built-in laws, a few seconds in all."""

from __future__ import annotations

import io
import re
import sys
import warnings
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from cli_run import run_cli

from launchctl.design import system as S
from launchctl.flight.guidance import default_program
from launchctl.linear.linearize import linearize_path
from launchctl.progress import Phases
from launchctl.vehicle.config import load_vehicle

TIMES = [40.0, 86.31, 115.0]


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


@pytest.fixture(scope="module")
def small_path(veh):
    return linearize_path(veh, TIMES, program=default_program())


def _design(veh, path, **kw: Any) -> S.FlightControlDesign:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return S.design_flight_control(veh, path, default_program(), **kw)


def _fingerprint(d: S.FlightControlDesign, *, search: bool = True) -> dict[str, Any]:
    """Everything the design returns but its timings, as bytes and plain data. ``search=False``
    leaves out the search table's per-law slice counts (in parallel they depend on which
    worker's job ends first, with or without progress: :func:`launchctl.design.system._check_candidate`)."""
    summ = d.summary()
    summ.pop("timings_s")
    if not search:
        summ["search"] = sorted({(r["channel"], r["value"]) for r in summ["search"]})
    out: dict[str, Any] = {"summary": summ, "program": d.program, "reused": d.reused_margins}
    for law, res in d.attitude.items():
        out[f"sched_{law}"] = (res.schedule.t_s.tobytes(), np.asarray(res.schedule.gains).tobytes())
        out[f"alone_{law}"] = sorted((k, tuple(sorted(v.items()))) for k, v in res.passes.items())
    for law, fa in d.flown.items():
        out[f"flown_{law}"] = [(p, repr(sm.siso[p]), repr(sm.verified.get(p)))
                               for sm in fa.slices for p in sorted(sm.siso)]
        out[f"poles_{law}"] = [np.asarray(sm.poles).tobytes() for sm in fa.slices]
    for k, sl in enumerate(d.path.slices):
        out[f"path_{k}"] = tuple(np.asarray(getattr(sl, m)).tobytes() for m in ("A", "B", "C", "D"))
    return out


class _Recorder:
    """A ``progress(phase, unit, done, total, note)`` that keeps every call."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, str, int, int | None, str]] = []

    def __call__(self, phase: str, unit: str, done: int, total: int | None = None, note: str = "") -> None:
        self.calls.append((phase, unit, int(done), total, note))

    def phases(self) -> list[str]:
        out: list[str] = []
        for c in self.calls:
            if not out or out[-1] != c[0]:
                out.append(c[0])
        return out


@pytest.mark.parametrize("workers", [1, 2])
def test_the_design_is_the_same_with_and_without_progress(veh, small_path, workers):
    """Bit for bit: schedules, guidance gains, flown margins, load relief, final path (and, in
    this process, the search table); the progress reports the three phases in order, each
    count never decreasing and reaching its total."""
    plain = _design(veh, small_path, workers=workers)
    rec = _Recorder()
    seen = _design(veh, small_path, workers=workers, progress=rec)
    assert _fingerprint(seen, search=workers == 1) == _fingerprint(plain, search=workers == 1)

    assert rec.phases() == ["attitude laws PID+UIR", "guidance search", "final check"]
    n = len(small_path.slices)
    for phase, unit, total in (("attitude laws PID+UIR", "slices", 2 * n), ("final check", "slices", 2 * n)):
        calls = [c for c in rec.calls if c[0] == phase]
        assert all(c[1] == unit and c[3] == total for c in calls), calls
        done = [c[2] for c in calls]
        assert done == sorted(done) and done[0] == 0 and done[-1] == total, done
    search = [c for c in rec.calls if c[0] == "guidance search"]
    assert all(c[1] == "slice checks" for c in search)
    assert all(c[3] is None for c in search[:-1]) and search[-1][2] == search[-1][3]  # open, then its end
    done = [c[2] for c in search]
    assert done == sorted(done)
    # every slice the search table counts was reported (the table keeps a row per law checked)
    assert search[-1][2] == sum(r["slices_checked"] for r in seen.search)
    notes = {c[4] for c in search}
    assert "crossrange_omega_rad_s 0.2" in notes and any(t.startswith("path_gain ") for t in notes), notes


def test_the_rounds_are_named_and_the_fixed_point_is_unchanged(veh, small_path, monkeypatch):
    """:func:`design_to_fixed_point` prefixes each phase with its round; the result is the same."""
    real = S.design_flight_control

    def one_round(*a: Any, **kw: Any) -> S.FlightControlDesign:
        return replace(real(*a, **kw), program=a[2])  # a fixed point at once: one round

    monkeypatch.setattr(S, "design_flight_control", one_round)
    plain = S.design_to_fixed_point(veh, default_program(), path=small_path, workers=1)
    rec = _Recorder()
    seen = S.design_to_fixed_point(veh, default_program(), path=small_path, workers=1, progress=rec)
    assert _fingerprint(seen) == _fingerprint(plain)
    assert rec.phases() == ["round 1 attitude laws PID+UIR", "round 1 guidance search", "round 1 final check"]


def test_phases_draw_one_line_set_per_phase_with_rate(monkeypatch):
    """Off a terminal, each phase's first and last lines (delay 0), the count and rate, the time
    left when the total is known, the note of an open phase; a new phase closes the last."""
    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    with Phases("design") as ph:
        for k in range(5):
            ph("round 1 attitude laws PID+UIR", "slices", k, 4)  # the fifth call: after its end, ignored
        for k in range(0, 30, 10):
            ph("round 1 guidance search", "slice checks", k, None, f"path_gain {k}")
        ph("round 1 guidance search", "slice checks", 30, 30, "path_gain 20")
        ph("round 1 final check", "slices", 0, 6)
        ph("round 1 final check", "slices", 3, 6)
    lines = buf.getvalue().splitlines()
    assert "design: round 1 attitude laws PID+UIR: 4/4 slices (100%)" in lines[1], lines
    assert re.search(r"slices \(100%\), [\d.]+ slices/s, 00:00 elapsed, 00:00 left$", lines[1]), lines
    assert any(re.search(r"^design: round 1 guidance search: 30 slice checks, [\d.]+ slice checks/s, "
                         r"00:00 elapsed, path_gain 20$", x) for x in lines), lines
    assert lines[-1].startswith("design: round 1 final check: 3/6 slices (50%)"), lines
    assert sum("attitude laws" in x for x in lines) == 2  # its first and last lines only


def test_phases_draw_nothing_for_a_fast_step_or_when_disabled(monkeypatch):
    monkeypatch.delenv("LAUNCHCTL_PROGRESS_DELAY_S", raising=False)  # the default 2 s delay
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    with Phases("design") as ph:
        for k in range(11):
            ph("round 1 final check", "slices", k, 10)
        ph("round 1 guidance search", "slice checks", 5, None, "path_gain 2")
    assert buf.getvalue() == ""
    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    with Phases("design", enabled=False) as ph:
        ph("round 1 final check", "slices", 10, 10)
    assert buf.getvalue() == ""


def test_a_law_without_progress_reports_its_steps_when_done(small_path, monkeypatch):
    """A plug-in law's ``design`` that takes no ``progress`` is designed without it."""

    class Plain:
        def design(self, path, req=None, loop_config=None, rule=None, *, servo_bandwidth_rad_s=None,
                   max_deflection_rad=None):
            return "designed"

    monkeypatch.setattr(S, "get_law", lambda name: Plain())
    seen: list[tuple[int, int]] = []
    assert S.design_law("plain", small_path, progress=lambda d, n: seen.append((d, n))) == "designed"
    assert seen == [(6, 6)]


def test_lvctl_design_shows_its_phases_on_a_redirected_stderr(capsys, monkeypatch, tmp_path, small_path):
    """``lvctl design`` (both laws) on the small path: the phases' lines, with their rates,
    on stderr; ``--json``: nothing but the JSON. With the default delay (2 s; off a terminal
    the first line comes after 5 s), the short phases (three slices' attitude laws and final
    check: well under a second) draw nothing."""
    p = tmp_path / "p.npz"
    small_path.save(p)
    # the small path's designed program is its own fixed point in one round only if the
    # ladders choose as on the full path: hold the rounds to the one design
    real = S.design_flight_control
    monkeypatch.setattr(S, "design_flight_control", lambda *a, **kw: replace(real(*a, **kw), program=a[2]))
    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    rc, out, err = run_cli(capsys, ["design", "--path", str(p), "--out", str(tmp_path / "d1")])
    assert rc in (0, 1), err  # (the verdict on three slices does not matter here)
    for pat in (r"design: round 1 attitude laws PID\+UIR: 6/6 slices \(100%\), [\d.]+ slices/s",
                r"design: round 1 guidance search: \d+ slice checks, [\d.]+ slice checks/s, \d\d:\d\d elapsed",
                r"design: round 1 final check: 6/6 slices \(100%\), [\d.]+ slices/s, .* left"):
        assert re.search(pat, err), (pat, err)
    rc, out, err = run_cli(capsys, ["design", "--path", str(p), "--out", str(tmp_path / "d2"), "--json"])
    assert "design:" not in err and "slices" not in err, err
    monkeypatch.delenv("LAUNCHCTL_PROGRESS_DELAY_S")
    rc, out, err = run_cli(capsys, ["design", "--path", str(p), "--out", str(tmp_path / "d3")])
    assert "attitude laws" not in err and "final check" not in err, err
    # the three designs wrote the same gains
    import json

    g = [json.loads((tmp_path / d / "gains_pid.json").read_text()) for d in ("d1", "d2", "d3")]
    for x in g:
        x.pop("command", None)
    assert g[0] == g[1] == g[2]
