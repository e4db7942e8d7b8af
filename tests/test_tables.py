"""Numbers and tables of the terminal (issue 15): three significant figures, units in the headers.

:mod:`launchctl.tables` against hand-written expectations, and the tables of ``lvctl verify``
and ``lvctl linearize`` as a user reads them (headers with units, never cut; numbers to 3
significant figures); the ``--json`` outputs keep every figure.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest

from launchctl.apps.cli import main
from launchctl.tables import (
    Column,
    Table,
    complex_text,
    digits_for,
    key_value_text,
    pair,
    sig,
    sig_vs,
    signed,
    unit_of_key,
    with_unit,
)
from launchctl.verify.verification import RequirementRow, format_row


@pytest.mark.parametrize(("value", "text"), [
    (1.0014, "1.00"),  # a ratio: never "1"
    (0.098374, "0.0984"),
    (123456.0, "123000"),  # plain up to 1e6: the zeros are place holders
    (999999.0, "1.00e+06"),  # the rounded value decides the notation
    (1234567.0, "1.23e+06"),
    (0.001, "0.00100"),
    (0.00099996, "0.00100"),
    (0.000123, "1.23e-04"),
    (999.96, "1000"),
    (-2.5, "-2.50"),
    (-0.0984, "-0.0984"),
    (30.0, "30.0"),
    (0.0, "0"),
    (-0.0, "0"),
    (1.7e-17, "1.70e-17"),
    (-4.2e7, "-4.20e+07"),
    (math.nan, "nan"),
    (math.inf, "inf"),
    (-math.inf, "-inf"),
    (None, "n/a"),
    (12313, "12313"),  # a count is printed whole
    (0, "0"),
    (-7, "-7"),
    (True, "True"),
    ("done", "done"),
])
def test_sig(value, text):
    assert sig(value) == text


def test_sig_digits_trim_and_numpy():
    np = pytest.importorskip("numpy")
    assert sig(155.6712, 5) == "155.67" and sig(120.0, 5) == "120.00" and sig(120.0, 5, trim=True) == "120"
    assert sig(0.001, trim=True) == "0.001" and sig(6.0, trim=True) == "6" and sig(1e-4, trim=True) == "1e-04"
    assert sig(np.float64(0.098374)) == "0.0984" and sig(np.float32(0.5)) == "0.500" and sig(np.int64(42)) == "42"
    assert signed(0.15) == "+0.150" and signed(-25.0) == "-25.0" and signed(0.0) == "0" and signed(None) == "n/a"
    assert complex_text(0.1496, 0.1123) == "+0.150+0.112j" and complex_text(0.15, -0.1123) == "+0.150-0.112j"
    assert complex_text(-25.0, 1e-12) == "-25.0"


def test_pair_separates_a_failing_value_from_its_limit():
    assert pair(12.034, 10.0) == ("12.0", "10")
    assert pair(60.0004, 60.0) == ("60.0004", "60")  # 3 s.f. would read 60.0 < 60
    assert pair(59.996, 60.0) == ("59.996", "60")
    assert pair(7.2195, 7.21934) == ("7.220", "7.219")  # a computed limit gets the same figures
    assert pair(5.0, 5.0) == ("5.00", "5")  # equal: nothing to separate
    assert pair(None, 5.0) == ("n/a", "5") and pair(0.45, 0.3) == ("0.450", "0.3")
    assert sig_vs(1.0014, 1.0) == "1.001" and sig_vs(0.98996, 0.99) == "0.98996" and sig_vs(0.951, 0.99) == "0.951"


def test_format_row_shows_value_and_limit_apart():
    row = RequirementRow("phase_margin at xi_cmd", 59.99612, 60.0, "deg", False, ">=", "at t = 83.0 s")
    assert format_row(row, "default margin requirements") == \
        "FAIL phase_margin at xi_cmd: 59.996 deg < 60 deg at t = 83.0 s (default margin requirements)"
    row = RequirementRow("alpha", 1.08327, 2.0, "deg", True)
    assert format_row(row, "nominal set") == "ok alpha: 1.08 deg <= 2 deg (nominal set)"
    row = RequirementRow("lift", None, 5.0, "kN", False)
    assert format_row(row, "nominal set") == "FAIL lift: n/a kN > 5 kN (nominal set)"
    row = RequirementRow("out_of_plane", 33277.4, 30000.0, "m", False)
    assert format_row(row, "s") == "FAIL out_of_plane: 33300 m > 30000 m (s)"
    row = RequirementRow("completed", "status impact", "done (burnout reached)", "", False, "==")
    assert format_row(row, "s") == "FAIL completed: status impact, required done (burnout reached) (s)"


def test_units_of_keys():
    assert [unit_of_key(k) for k in ("max_alpha_deg", "max_qalpha_Pa_deg", "max_lift_N", "max_abs_x_m",
                                     "t_final_s", "max_dynamic_pressure_Pa", "gain_margin_lower_dB",
                                     "final_speed_mps", "crossover_rad_s", "rms_error_p_degps", "status", "seed",
                                     "m", "disk_margin_alpha")] == \
        ["deg", "Pa deg", "N", "m", "s", "Pa", "dB", "m/s", "rad/s", "deg/s", "", "", "", ""]
    assert with_unit(1.08327, "deg") == "1.08 deg" and with_unit(None, "deg") == "n/a"
    assert with_unit(3, "") == "3" and with_unit("done", "s") == "done"
    # the burnout quantities keep the figures of their tolerance (1 km, 0.2 deg): a metre, 0.01 deg
    assert digits_for(155670.2, 1.0) == 6 and digits_for(21.3, 1.0) == 3 and digits_for(None, 1.0) == 3
    assert key_value_text("burnout_altitude_m", 120003.4) == "120003 m"
    assert key_value_text("achieved_flight_path_angle_deg", 20.0123) == "20.01 deg"
    assert key_value_text("max_altitude_m", 21.3499) == "21.3 m" and key_value_text("max_lift_N", 56741.0) == "56700 N"
    assert key_value_text("status", "done") == "done" and key_value_text("apogee_m", None) == "n/a"
    assert key_value_text("flights", 12) == "12" and key_value_text("v", {"a": 1}) == "{'a': 1}"


def test_table_header_is_never_cut_and_names_its_unit():
    t = Table([Column("run"), Column("max angle error", "deg"), Column("burnout altitude", "km", digits=5),
               Column("verdict")], indent="  ")
    t.add_row(["pid/estimated", 0.098374, 120.00123, "PASS"])
    t.add_line("estimation error RMS [deg]: psi 0.00525")
    t.add_row(["uir/truth", None, 1.5, "FAIL: alpha"])
    lines = t.render().splitlines()
    assert lines[0] == "  run            max angle error [deg]  burnout altitude [km]  verdict"
    assert lines[1] == "  pid/estimated                 0.0984                 120.00  PASS"
    assert lines[2] == "                 estimation error RMS [deg]: psi 0.00525"
    assert lines[3] == "  uir/truth                        n/a                 1.5000  FAIL: alpha"
    # right-aligned numbers: each number ends under its header's end
    end = lines[0].index("[deg]") + len("[deg]")
    assert lines[1][:end].endswith("0.0984") and lines[3][:end].endswith("n/a")
    long = Table([("a very long column name that stays whole", "kPa deg")]).add_row([1.0]).render()
    assert long.splitlines()[0] == "a very long column name that stays whole [kPa deg]"
    with pytest.raises(ValueError):
        Table(["a", "b"]).add_row([1])


def test_the_import_is_light():
    """No numpy (nor any package module) behind ``import launchctl.tables``: the simulate
    command's start-up pays nothing for it."""
    code = "import sys, launchctl.tables; print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'launchctl')))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert json.loads(res.stdout.replace("'", '"')) == ["launchctl", "launchctl.tables"]


# ------------------------------------------------------------------------------ the CLI
NUM3 = r"(?:-?(?:[1-9]\d{2,}|[1-9]\d\.\d|[1-9]\.\d\d|0\.0*[1-9]\d\d)|0|n/a|-?[1-9]\.\d\de[+-]\d\d)"


def _run(capsys, argv):
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_verify_table_has_units_and_three_significant_figures(capsys):
    rc, out, _ = _run(capsys, ["verify", "--controller", "pid"])
    assert rc == 0, out
    lines = out.splitlines()
    head = next(ln for ln in lines if ln.startswith("run "))
    for h in ("max angle error [deg]", "rms angle error [deg]", "max alpha [deg]", "max q*alpha [kPa deg]",
              "max lift [kN]", "max nozzle [deg]", "max |X| [m]", "burnout altitude [km]", "burnout FPA [deg]",
              "error index", "wall [s]", "verdict"):
        assert h in head, head
    assert "max_angle_erro" not in out
    rows = [ln for ln in lines if ln.startswith(("pid/estimated", "pid/truth"))]
    assert len(rows) == 2
    for ln in rows:
        cells = ln.split()
        assert cells[-1] == "PASS"
        nums = cells[1:-1]
        assert len(nums) == 11, ln
        for j, c in enumerate(nums):
            if j == 7:  # burnout altitude: 10 m resolution
                assert re.fullmatch(r"\d{3}\.\d\d", c), c
            elif j == 8:  # flight-path angle: 4 s.f.
                assert re.fullmatch(r"\d\d\.\d\d", c), c
            else:
                assert re.fullmatch(NUM3, c), (c, ln)
    est = next(ln for ln in lines if "estimation error RMS [deg]" in ln)
    assert re.search(rf"psi {NUM3}, theta {NUM3}, phi {NUM3}$", est), est
    assert "VERIFICATION PASSED" in out


def test_linearize_table_has_units_and_three_significant_figures(capsys):
    rc, out, _ = _run(capsys, ["linearize", "--times", "30,60"])
    assert rc == 0
    lines = out.splitlines()
    assert lines[0].split("  ")[0] == "t [s]"
    for h in ("Mach", "qbar [Pa]", "unstable aero pole [rad/s]", "M_alpha [1/s^2]", "M_delta [1/s^2]",
              "trim residual", "open-loop poles, |p| > 1e-6 [rad/s]"):
        assert h in lines[0], lines[0]
    assert len(lines) == 3
    for ln, t in zip(lines[1:], ("30.0", "60.0"), strict=True):
        cells = ln.split()
        assert cells[0] == t
        for c in cells[1:7]:
            assert re.fullmatch(NUM3, c) or re.fullmatch(r"\d\.\d\de-\d\d", c), (c, ln)
        for pole in cells[7:]:
            assert re.fullmatch(rf"[+-]{NUM3}(?:[+-]{NUM3}j)?", pole), (pole, ln)
    # the JSON keeps every figure
    rc, out, _ = _run(capsys, ["linearize", "--times", "30", "--json"])
    s = json.loads(out)["slices"][0]
    assert s["t_s"] == 30.0 and sig(s["mach"]) in lines[1] and len(repr(s["dynamic_pressure_Pa"])) > 6


def test_key_value_printout_has_units(capsys):
    rc, out, _ = _run(capsys, ["simulate", "--until", "5"])
    assert rc == 0
    assert re.search(r"^status\s+done$", out, re.M)
    assert re.search(r"^t_final_s\s+5\.00 s$", out, re.M), out
    assert re.search(rf"^max_dynamic_pressure_Pa\s+{NUM3} Pa$", out, re.M), out
    assert re.search(rf"^final_speed_mps\s+{NUM3} m/s$", out, re.M), out
    assert re.search(r"^burnout_time_s\s+n/a$", out, re.M), out
    assert re.search(r"^seed\s+0$", out, re.M), out
    rc, out, _ = _run(capsys, ["simulate", "--until", "5", "--json"])
    m = json.loads(out)
    assert m["burnout_time_s"] is None and isinstance(m["final_speed_mps"], float)
