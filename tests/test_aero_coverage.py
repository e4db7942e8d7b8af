"""The aerodynamic table must cover the flight (issue 18): a flight that leaves the table's
Mach range (where the model holds its end values) carries an ``aero_extrapolated`` event
and fails the verification requirement ``aero_table_covers_flight``, reported with its value
and limit. And the margin report's Markdown escapes the vehicle name."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from launchctl.apps.cli import main
from launchctl.flight.guidance import BurnoutTarget
from launchctl.flight.sim import aero_extrapolation, simulate
from launchctl.vehicle.config import DEFAULT_VEHICLE, load_vehicle, replace
from launchctl.verify.verification import (
    VerificationRequirements,
    aero_table_covers,
    failed_rows,
    format_row,
    requirement_rows,
)

DATA = DEFAULT_VEHICLE.parent
HEADER = "mach,CL_alpha_per_rad,CD0,cop_station_m,cop_shape_b"


def _truncated(folder: Path, machs=(0.0, 0.1, 0.2, 0.3)) -> Path:
    """The built-in vehicle with a table of 4 rows over ``machs`` (subsonic values)."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = [f"{m:g},2.00,0.300,28.50,-0.30" for m in machs]
    (folder / "aero_trunc.csv").write_text("\n".join([HEADER, *rows]) + "\n")
    p = folder / "trunc.toml"
    p.write_text('base = "builtin:angara12"\n[vehicle]\nname = "truncated table"\n[aero]\ntable = "aero_trunc.csv"\n')
    return p


def test_aero_extrapolation_of_a_mach_history():
    t = np.arange(6.0)
    tab = np.array([0.0, 0.1, 0.2, 0.3])
    assert aero_extrapolation(t, np.array([0.0, 0.1, 0.2, 0.3, 0.3, 0.25]), tab) is None
    ex = aero_extrapolation(t, np.array([0.0, 0.1, 0.2, 0.5, 2.0, 0.2]), tab)
    assert ex == {"mach_min": 0.0, "mach_max": 2.0, "table_mach_min": 0.0, "table_mach_max": 0.3,
                  "outside_mach_ranges": [[0.3, 2.0]], "first_time_s": 3.0, "time_outside_s": 2.0}
    ex = aero_extrapolation(t, np.array([0.0, 0.6, 1.0, 1.0, 1.0, 1.0]), np.array([0.5, 1.0, 2.0, 3.0]))
    assert ex["outside_mach_ranges"] == [[0.0, 0.5]] and ex["first_time_s"] == 0.0


def test_flight_beyond_a_table_truncated_at_mach_0_3(tmp_path):
    veh = load_vehicle(_truncated(tmp_path))
    r = simulate(veh, until=60.0)
    ex = r.events["aero_extrapolated"]
    assert ex["table_mach_min"] == 0.0 and ex["table_mach_max"] == 0.3
    assert ex["mach_max"] > 0.3 and ex["outside_mach_ranges"] == [[0.3, ex["mach_max"]]]
    assert 20.0 < ex["first_time_s"] < 60.0  # Mach 0.3 is passed at about 40 s
    # the built-in table (Mach 0 to 30) covers the same flight: no event
    assert "aero_extrapolated" not in simulate(load_vehicle(), until=60.0).events


def test_table_starting_above_mach_0(tmp_path):
    veh = load_vehicle(_truncated(tmp_path, machs=(0.5, 1.0, 10.0, 30.0)))
    ex = simulate(veh, until=30.0).events["aero_extrapolated"]
    assert ex["outside_mach_ranges"] == [[0.0, 0.5]]


def _metrics(lo, hi, tlo, thi):
    return {"min_mach": lo, "max_mach": hi, "aero_table_mach_min": tlo, "aero_table_mach_max": thi}


@pytest.mark.parametrize(("m", "ok"), [(_metrics(0.0, 13.8, 0.0, 30.0), True), (_metrics(0.0, 13.8, 0.0, 0.3), False),
                                       (_metrics(0.0, 13.8, 0.5, 30.0), False), (_metrics(0.0, None, 0.0, 30.0), False),
                                       ({}, False)])
def test_the_requirement_and_its_rows(m, ok):
    req = VerificationRequirements()
    assert req.check(m, BurnoutTarget(), 0.14)["aero_table_covers_flight"] is ok
    assert aero_table_covers(m) is ok
    rows = [r for r in requirement_rows(m, req, 0.14) if r.name.startswith("aero_table_covers_flight")]
    assert all(r.passed for r in rows) is ok


def test_old_stores_without_the_requirement_get_no_row():
    req = VerificationRequirements()
    passes = {k: True for k in req.check({}, BurnoutTarget(), 0.14) if k != "aero_table_covers_flight"}
    rows = requirement_rows({}, req, 0.14, passes=passes)
    assert not any(r.name.startswith("aero_table_covers_flight") for r in rows)


def test_verify_fails_on_a_truncated_table(capsys, tmp_path):
    """`lvctl verify` on the table truncated at Mach 0.3: exit 1 and the FAIL line with the
    largest Mach flown (about 13.8) against the table's 0.3."""
    v = _truncated(tmp_path)
    capsys.readouterr()
    # the shipped gains and program were made for the whole table: flown off-design on purpose
    rc = main(["verify", "--controller", "pid", "--vehicle", str(v), "--json", "--allow-vehicle-mismatch"])
    out, err = capsys.readouterr()
    assert rc == 1, err
    assert "warning: the built-in pitch program was targeted on vehicle design configuration" in err
    import json

    doc = json.loads(out)
    bad = [ln for ln in doc["failed_requirements"] if ln.startswith("FAIL aero_table_covers_flight")]
    assert len(bad) == 2, doc["failed_requirements"]  # estimated and truth feedback
    for ln in bad:
        m = re.match(r"FAIL aero_table_covers_flight \(largest Mach\): ([\d.]+) > 0\.3 \(the aero table spans Mach 0 "
                     r"to 0\.3; its end values are held outside\) \(nominal set\) \[pid/(estimated|truth)\]$", ln)
        assert m and 10 < float(m.group(1)) < 20, ln
    assert all(r["passes"]["aero_table_covers_flight"] is False for r in doc["runs"])


def test_shipped_vehicle_covers_its_flight():
    from launchctl.verify.verification import verify_run

    run = verify_run("pid", feedback="truth")
    assert run.passes["aero_table_covers_flight"] is True and "aero_extrapolated" not in run.result.events
    assert run.metrics["min_mach"] == 0.0 and 10 < run.metrics["max_mach"] < 30.0
    line = format_row(next(r for r in run.rows(VerificationRequirements(), 0.14)
                           if r.name.startswith("aero_table_covers_flight")), "nominal set")
    assert line.startswith("ok aero_table_covers_flight (largest Mach): ") and "<= 30 " in line
    assert not [r for r in failed_rows(run.rows(VerificationRequirements(), 0.14))
                if r.name.startswith("aero_table_covers_flight")]


# ------------------------------------------------------------------ the margin report's Markdown
def test_margin_report_markdown_escapes_the_vehicle_name(tmp_path):
    from launchctl.design.synthesis import analyse
    from launchctl.linear.linearize import linearize_path
    from launchctl.outputs.margin_report import md_escape, write_margin_report
    from launchctl.verify.verification import default_schedule

    name = '<script>alert("x")</script> *bold* [link](http://x) & co'
    veh = replace(load_vehicle(), name=name)
    path = linearize_path(load_vehicle(), [60.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyse(path, default_schedule("pid"))
    rep = write_margin_report(tmp_path / "r", path, {"pid": res}, veh)
    md = Path(rep["md"]).read_text()
    html = Path(rep["html"]).read_text()
    assert "<script>" not in md and "<script>" not in html
    assert f"Vehicle: {md_escape(name)} (config hash" in md
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; \\*bold\\* \\[link\\](http://x) &amp; co" in md
    assert "Vehicle: &lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;" in html
    assert md_escape("a\nb\t c") == "a b c"
