"""The margin-floor flights (``analyses/margin_floor_flights.py``).

Requirement: the 6DoF with every disturbance on stays controlled (attitude error below
1 deg after the pitch-over) with the loop gain cut by 6 dB, raised by 6 dB, or with
100 ms of extra delay, in each tilt channel (loops x and y), for both laws.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

from launchctl.errors import ConfigError

ANALYSES = Path(__file__).resolve().parents[1] / "analyses"


def _load() -> ModuleType:
    path = ANALYSES / "margin_floor_flights.py"
    spec = importlib.util.spec_from_file_location("analyses_margin_floor_flights", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up while the class is built
    spec.loader.exec_module(mod)
    return mod


mff = _load()
ANGLES = ("psi", "theta", "phi")


@pytest.fixture(scope="module")
def small():
    return mff.run(laws=("pid",), channels=("x",), cases=("delay_100ms",))


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def test_small_run_rows_are_complete_and_sane(small):
    assert [(r["law"], r["channel"], r["case"]) for r in small.rows] == [("pid", None, "nominal"),
                                                                           ("pid", "x", "delay_100ms")]
    nom, row = small.row("pid", None, "nominal"), small.row("pid", "x", "delay_100ms")
    assert row["gain"] == 1.0 and row["extra_delay_s"] == pytest.approx(0.100) and row["t_on_s"] == 0.0
    assert nom["t_on_s"] is None and nom["extra_delay_s"] == 0.0
    for r in (nom, row):
        assert r["status"] == "done" and r["controlled"]
        assert r["errors_after_s"] == pytest.approx(55.0)  # the shipped program's transient_end_s
        for k in ([f"max_attitude_error_{a}_deg" for a in ANGLES] + [f"rms_attitude_error_{a}_deg" for a in ANGLES]
                  + ["max_alpha_deg", "max_nozzle_fraction", "burnout_altitude_error_m", "burnout_fpa_error_deg",
                     "wall_s"]):
            assert _finite(r[k]), (k, r[k])
        for a in ANGLES:
            assert 0 < r[f"rms_attitude_error_{a}_deg"] <= r[f"max_attitude_error_{a}_deg"] < 1.0
        assert r["max_attitude_error_deg"] == max(r[f"max_attitude_error_{a}_deg"] for a in ANGLES)
        assert 0 < r["max_alpha_deg"] < 5.0
        assert 0 < r["max_nozzle_fraction"] < 0.8
        assert abs(r["burnout_altitude_error_m"]) < 10_000.0 and abs(r["burnout_fpa_error_deg"]) < 3.0
        assert r["pass"] and r["attitude_ok"]
    # the extra delay changes the flight, but not beyond the requirement
    assert row["max_attitude_error_phi_deg"] != nom["max_attitude_error_phi_deg"]
    assert small.all_pass and not small.failures
    d = small.to_dict()
    doc = json.loads(json.dumps(d, allow_nan=False))
    assert doc["all_pass"] is True and len(doc["rows"]) == 2
    assert doc["meta"]["t_on_s"] == 0.0 and doc["meta"]["feedback"] == "estimated"
    assert doc["meta"]["disturbances"] == "all"
    text = small.table()
    assert len(text.splitlines()) == 4 and "delay_100ms" in text and "all flights pass" in text


def test_a_bad_insertion_fails_the_check():
    """A loop gain of 0.05 (-26 dB) in the out-of-plane loop, far below any margin."""
    r = mff.fly_one("pid", "y", gain=0.05, case="bad")
    assert r["gain"] == 0.05 and r["channel"] == "y"
    assert not r["pass"], r
    assert r["status"] != "done" or r["max_attitude_error_deg"] >= 1.0, r
    res = mff.MarginFloorResult([r])
    assert not res.all_pass and res.failures == [r] and "FAIL" in res.table()


def test_cli_writes_the_json(tmp_path, capsys):
    out = tmp_path / "mff.json"
    rc = mff.main(["--laws", "uir", "--channels", "y", "--cases", "gain_+6dB", "--out", str(out), "--json"])
    doc = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == doc
    assert rc == (0 if doc["all_pass"] else 1)
    assert [(r["law"], r["channel"], r["case"]) for r in doc["rows"]] == [("uir", None, "nominal"),
                                                                           ("uir", "y", "gain_+6dB")]
    assert doc["rows"][1]["gain"] == pytest.approx(10 ** (6 / 20))
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]


@pytest.mark.parametrize("kwargs, names", [
    ({"laws": ("pid", "lqr")}, ("laws", "'lqr'", "pid, uir")),
    ({"channels": ("x", "w")}, ("channels", "'w'", "x, y, z")),
    ({"cases": ("gain_-3dB",)}, ("cases", "'gain_-3dB'", "gain_-6dB, gain_+6dB, delay_100ms")),
    ({"laws": ()}, ("laws", "pid, uir")),
    ({"workers": 0}, ("workers",)),
    ({"insertion_from": "burnout"}, ("insertion_from", "liftoff, pitch_over_end")),
    ({"gains": {"pid": "x"}}, ("gains",)),
])
def test_bad_input_names_the_argument_and_the_allowed_values(kwargs, names):
    with pytest.raises(ConfigError) as ei:
        mff.run(**kwargs)
    for n in names:
        assert n in str(ei.value), (n, str(ei.value))


def test_bad_cli_input_exits_2(capsys):
    assert mff.main(["--laws", "pid,foo"]) == 2
    assert "laws" in capsys.readouterr().err


def test_margin_floor_flights_shipped_design():
    """The requirement itself, on the shipped gains and program: all 12 flights
    (2 laws x 2 channels x 3 cases) stay controlled with max attitude error < 1 deg."""
    res = mff.run(workers=2)
    flights = [r for r in res.rows if r["case"] != "nominal"]
    assert len(flights) == 12
    assert {(r["law"], r["channel"], r["case"]) for r in flights} == {
        (lw, ch, c) for lw in ("pid", "uir") for ch in ("x", "y") for c in mff.CASES}
    bad = [r for r in res.rows if not (r["status"] == "done" and r["max_attitude_error_deg"] < 1.0)]
    msg = "\n".join(f"{r['law']} {r['channel'] or '-'} {r['case']}: status {r['status']}, max attitude error "
                    f"{r['max_attitude_error_deg']:.3f} deg" for r in bad)
    assert not bad, f"margin-floor requirement missed by {len(bad)} of {len(res.rows)} flights:\n{msg}\n\n{res.table()}"
    assert res.all_pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
