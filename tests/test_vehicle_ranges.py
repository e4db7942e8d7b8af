"""Range rules for every vehicle key, and paths named in vehicle files (issue 18).

* Every key of :data:`launchctl.vehicle.config.RANGES` refuses 1e300 and -1e300 with one
  ``ConfigError`` naming the key and the rule; the aerodynamic table's columns have their
  ranges (``cop_shape_b`` in [-2, 2]); ``vehicle.name`` is one printable line.
* ``aero.table`` must resolve inside the folder of the file naming it (symbolic links
  followed) unless ``--allow-outside-paths``; a file that is not a table is refused without
  echoing its content.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_run import run_cli as _cli

from launchctl.errors import ConfigError
from launchctl.vehicle.config import (
    ALLOW_OUTSIDE_PATHS_ENV,
    DEFAULT_VEHICLE,
    RANGES,
    load_vehicle,
    range_text,
    replace,
)

DATA = DEFAULT_VEHICLE.parent
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(autouse=True)
def _no_outside_paths(monkeypatch):
    monkeypatch.delenv(ALLOW_OUTSIDE_PATHS_ENV, raising=False)


# ------------------------------------------------------------------ ranges
@pytest.mark.parametrize("key", sorted(RANGES))
@pytest.mark.parametrize("value", ["1e300", "-1e300"])
def test_absurd_value_of_every_key_is_refused(key, value):
    with pytest.raises(ConfigError) as ei:
        load_vehicle(overrides=[f"{key}={value}"])
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"ConfigError: {key} must be "), msg
    lo, hi, why = RANGES[key]
    if value == "1e300" or (lo is not None and lo < 0):
        assert range_text(lo, hi) in msg and why in msg, msg
    else:  # the key's sign rule comes first
        assert "must be > 0, got" in msg or "must be >= 0, got" in msg, msg
    assert msg.endswith(f"got {float(value)!r}"), msg


def test_the_shipped_vehicles_are_inside_every_range():
    for veh in (load_vehicle(), *(load_vehicle(p) for p in sorted(EXAMPLES.glob("*.toml")))):
        for key, (lo, hi, _) in RANGES.items():
            sec, name = key.split(".")
            v = getattr(getattr(veh, sec), name)  # every section, the switched-off ones too
            assert (lo is None or v >= lo) and (hi is None or v <= hi), (veh.name, key, v)


def test_nozzle_misalignment_a_few_degrees_at_most(capsys):
    ok = load_vehicle(overrides=["adjust.nozzle_misalignment_xi_rad=0.05"])  # the bound itself loads
    assert ok.adjust.nozzle_misalignment_xi_rad == 0.05
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--set", "adjust.nozzle_misalignment_zeta_L_rad=0.06"])
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err == ("lvctl: ConfigError: adjust.nozzle_misalignment_zeta_L_rad must be in [-0.05, 0.05] (about 3 deg: "
                   "a misalignment is a fraction of a degree), got 0.06\n")


def test_replace_checks_the_range_too():
    veh = load_vehicle()
    with pytest.raises(ConfigError, match=r"wind\.peak_speed_mps must be <= 200"):
        replace(veh.wind, peak_speed_mps=1e300)


def test_a_draw_beyond_a_range_is_an_invalid_draw():
    """A dispersion may draw beyond a key's range: the draw is refused like a file value
    (the campaign records it as an invalid_draw run, tests/test_invalid_draw.py)."""
    import numpy as np

    from launchctl.vehicle.dispersions import apply

    veh = load_vehicle()
    with pytest.raises(ConfigError, match="adjust.nozzle_misalignment_xi_rad must be in"):
        apply(veh, {"nozzle_misalignment": np.array([0.2, 0.0, 0.0])})


def test_cop_shift_keeps_the_cop_on_the_vehicle():
    with pytest.raises(ConfigError, match=r"adjust.cop_shift_m must keep the CoP on the vehicle"):
        load_vehicle(overrides=["adjust.cop_shift_m=15"])  # 29 + 15 m > 41 m
    assert load_vehicle(overrides=["adjust.cop_shift_m=-5"]).adjust.cop_shift_m == -5


@pytest.mark.parametrize(("name", "fragment"), [
    ('"a\\nb"', "one line of printable characters"),
    ('"tab\\there"', "one line of printable characters"),
    (f'"{"x" * 201}"', "at most 200 characters, got 201"),
])
def test_vehicle_name_is_one_printable_line(name, fragment):
    with pytest.raises(ConfigError, match="vehicle.name must be") as ei:
        load_vehicle(overrides=[f"vehicle.name={name}"])
    assert fragment in str(ei.value)


def _table_vehicle(tmp_path: Path, cell: str, col: int = 4) -> Path:
    lines = (DATA / "aero_angara12.csv").read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("0.40,"))
    cells = lines[i].split(",")
    cells[col] = cell
    lines[i] = ",".join(cells)
    (tmp_path / "t.csv").write_text("\n".join(lines) + "\n")
    v = tmp_path / "v.toml"
    v.write_text('base = "builtin:angara12"\n[aero]\ntable = "t.csv"\n')
    return v


@pytest.mark.parametrize(("cell", "ok"), [("1e300", False), ("-1e300", False), ("-2.5", False), ("2.01", False),
                                          ("-2", True), ("2", True), ("0", True)])
def test_cop_shape_b_in_its_documented_range(tmp_path, cell, ok):
    v = _table_vehicle(tmp_path, cell)
    if ok:
        assert load_vehicle(v).aero.table.cop_shape_b[1] == float(cell)
        return
    with pytest.raises(ConfigError) as ei:
        load_vehicle(v)
    msg = str(ei.value)
    assert "aero.table: column cop_shape_b must be in [-2, 2]" in msg and f"got {float(cell)!r} in row 2" in msg, msg


# ------------------------------------------------------------------ paths named in a vehicle file
def _variant(folder: Path, table: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "v.toml"
    p.write_text(f'base = "builtin:angara12"\n[aero]\ntable = "{table}"\n')
    return p


@pytest.mark.parametrize("table", ["/etc/passwd", "../../../../../../../../etc/hostname", "../outside.csv"])
def test_aero_table_outside_the_folder_is_refused(tmp_path, capsys, table):
    shutil.copyfile(DATA / "aero_angara12.csv", tmp_path / "outside.csv")
    v = _variant(tmp_path / "veh", table)
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(v)])
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"aero.table = {table!r} in {str(v)!r} is outside the folder of that file" in err
    assert "--allow-outside-paths" in err


def test_symlink_out_of_the_folder_is_refused(tmp_path):
    shutil.copyfile(DATA / "aero_angara12.csv", tmp_path / "real.csv")
    v = _variant(tmp_path / "veh", "link.csv")
    (tmp_path / "veh" / "link.csv").symlink_to(tmp_path / "real.csv")
    with pytest.raises(ConfigError, match="is outside the folder"):
        load_vehicle(v)


def test_table_in_a_subfolder_and_the_examples_load(tmp_path):
    (tmp_path / "veh" / "aero").mkdir(parents=True)
    shutil.copyfile(DATA / "aero_angara12.csv", tmp_path / "veh" / "aero" / "t.csv")
    assert load_vehicle(_variant(tmp_path / "veh", "aero/t.csv")).aero.table.mach[-1] == 30.0
    assert load_vehicle(EXAMPLES / "vacuum.toml").aero.table.cd0.max() == 0.0


def test_allow_outside_paths(tmp_path, capsys, monkeypatch):
    v = _variant(tmp_path / "veh", str(DATA / "aero_angara12.csv"))
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(v)])
    assert rc == 2 and "is outside the folder" in err
    for argv in (["--allow-outside-paths", "simulate", "--until", "1", "--vehicle", str(v)],
                 ["simulate", "--until", "1", "--vehicle", str(v), "--allow-outside-paths"]):
        rc, out, err = _cli(capsys, argv)
        assert rc == 0, err
    import os

    assert ALLOW_OUTSIDE_PATHS_ENV not in os.environ  # main puts it back as it was


def test_a_file_that_is_not_a_table_is_not_echoed(tmp_path, capsys):
    """aero.table = /etc/passwd (allowed out of the folder) echoed its first line; now the
    message names the header expected and where the file differs, nothing of its text."""
    secret = "qzuser:x:0:0:Qz7-secret-looking first line"
    (tmp_path / "veh").mkdir()
    (tmp_path / "veh" / "passwd").write_text(secret + "\nqzsecond:line\n")
    v = _variant(tmp_path / "veh", "passwd")
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(v)])
    assert rc == 2 and err.count("\n") == 1
    assert "header must be mach,CL_alpha_per_rad,CD0,cop_station_m,cop_shape_b" in err, err
    assert "it has 1 columns, not 5" in err
    for word in ("qzuser", "Qz7", "x:0:0", "qzsecond"):
        assert word not in err, err
    passwd = Path("/etc/passwd")
    if passwd.is_file():
        first = passwd.read_text(errors="replace").splitlines()[0]
        rc, _, err = _cli(capsys, ["--allow-outside-paths", "simulate", "--until", "1", "--vehicle",
                                   str(_variant(tmp_path / "v2", "/etc/passwd"))])
        assert rc == 2 and "header must be" in err and first not in err and ":x:0:0:" not in err, err


def test_a_bad_cell_is_not_echoed(tmp_path):
    v = _table_vehicle(tmp_path, "hunter2-secret", col=2)
    with pytest.raises(ConfigError) as ei:
        load_vehicle(v)
    assert "column CD0 row 2 must be a number" in str(ei.value) and "hunter2" not in str(ei.value)
    assert math.isfinite(load_vehicle().aero.table.cd0[0])


# ------------------------------------------------------------------ base = paths (issue 18)
@pytest.mark.parametrize("ref", ["../outside.toml", "/etc/hostname", "sub/../../outside.toml"])
def test_base_outside_the_folder_is_refused(tmp_path, capsys, ref):
    """A ``base =`` path follows the rule of ``aero.table``: it must resolve inside the folder of
    the file that names it (a file from elsewhere cannot make lvctl read ../../secret.toml)."""
    (tmp_path / "outside.toml").write_text('base = "builtin:angara12"\n')
    (tmp_path / "veh" / "sub").mkdir(parents=True)
    v = tmp_path / "veh" / "v.toml"
    v.write_text(f'base = "{ref}"\n[vehicle]\nname = "variant"\n')
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(v)])
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"base = {ref!r} in {str(v)!r} is outside the folder of that file" in err, err
    assert "--allow-outside-paths" in err


def test_base_symlinked_out_is_refused_and_allowed_with_the_flag(tmp_path, capsys):
    (tmp_path / "real.toml").write_text('base = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n')
    (tmp_path / "veh").mkdir()
    (tmp_path / "veh" / "link.toml").symlink_to(tmp_path / "real.toml")
    v = tmp_path / "veh" / "v.toml"
    v.write_text('base = "link.toml"\n[vehicle]\nname = "variant"\n')
    with pytest.raises(ConfigError, match=r"base = 'link.toml' .* is outside the folder"):
        load_vehicle(v)
    rc, out, err = _cli(capsys, ["--allow-outside-paths", "simulate", "--until", "1", "--vehicle", str(v)])
    assert rc == 0, err


def test_base_inside_the_folder_and_builtin_bases_load(tmp_path):
    (tmp_path / "veh" / "bases").mkdir(parents=True)
    (tmp_path / "veh" / "bases" / "b.toml").write_text('base = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n')
    v = tmp_path / "veh" / "v.toml"
    v.write_text('base = "bases/b.toml"\n[vehicle]\nname = "variant"\n')
    assert load_vehicle(v).engine.thrust_sl_N == 2.0e6
    assert load_vehicle(EXAMPLES / "thrust_plus5.toml").name  # "builtin:" bases are never a path


# ------------------------------------------------------------------ an inline aero table
def test_inline_aero_table_equals_the_csv_and_keeps_its_rules():
    """``aero.table`` may be the columns themselves (as a campaign store embeds its vehicle):
    the vehicle rebuilt from :meth:`Vehicle.to_dict` has the same configuration hash, and the
    CSV's rules hold for the inline form."""
    from launchctl.vehicle.config import vehicle_from_dict

    veh = load_vehicle()
    again = vehicle_from_dict(veh.to_dict(), Path("/nonexistent"), source="<embedded>")
    assert again.config_hash() == veh.config_hash()
    assert np.array_equal(again.aero.table.cop_station_m, veh.aero.table.cop_station_m)
    bad = veh.to_dict()
    bad["aero"]["table"]["cop_shape_b"][2] = 5.0
    with pytest.raises(ConfigError, match=r"aero.table: column cop_shape_b must be in \[-2, 2\].*got 5.0 in row 3"):
        vehicle_from_dict(bad, Path("."))
    bad = veh.to_dict()
    bad["aero"]["table"]["mach"].pop()
    with pytest.raises(ConfigError, match=r"aero.table.CL_alpha_per_rad has \d+ rows, mach has \d+"):
        vehicle_from_dict(bad, Path("."))
    bad = veh.to_dict()
    bad["aero"]["table"]["CD0"][0] = "x"
    with pytest.raises(ConfigError, match="aero.table.CD0 must hold numbers only"):
        vehicle_from_dict(bad, Path("."))
    bad = veh.to_dict()
    bad["aero"]["table"]["extra"] = [1.0]
    with pytest.raises(ConfigError, match="aero.table.extra is not a known column"):
        vehicle_from_dict(bad, Path("."))


# ------------------------------------------------------------------ dispersion widths
@pytest.mark.parametrize("item, fragment", [
    ("dispersions.cg_station.sigma3=100.5", "dispersions.cg_station.sigma3 must be <= 100 m"),
    ("dispersions.wind_peak.sigma3=1e300", "dispersions.wind_peak.sigma3 must be <= 200 m/s"),
    ("dispersions.nozzle_misalignment.sigma3=0.06", "dispersions.nozzle_misalignment.sigma3 must be <= 0.05 rad"),
    ("dispersions.initial_attitude.sigma3=7", "dispersions.initial_attitude.sigma3 must be <= 6.28319 rad (one turn)"),
    ("dispersions.wind_azimuth.half_width=7", "dispersions.wind_azimuth.half_width must be <= 6.28319 rad"),
    ("dispersions.turbulence.sigma3=51", "dispersions.turbulence.sigma3 must be <= 50 m/s"),
    ("dispersions.thrust_level.sigma3=1.0", "dispersions.thrust_level.sigma3 must be < 1 (a fraction)"),
])
def test_every_dispersion_width_has_an_upper_bound(item, fragment, capsys):
    """Every width of the dispersion table has a rule (issue 18, "range rules for every key"):
    fractions below 1, the others at most :data:`launchctl.vehicle.dispersions.MAX_WIDTH`."""
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--set", item])
    assert rc == 2 and err.count("\n") == 1 and fragment in err, err


def test_every_parameter_has_a_width_rule_and_the_shipped_tables_keep_them():
    from launchctl.vehicle.dispersions import MAX_WIDTH, PARAMETERS

    for name, (unit, _, _) in PARAMETERS.items():
        assert (unit == "fraction") != (name in MAX_WIDTH), name  # one rule or the other, exactly
    for f in [DEFAULT_VEHICLE, *sorted(EXAMPLES.glob("*.toml"))]:
        for d in load_vehicle(f).dispersions:  # (loading applies the rules)
            assert d.scale < 1.0 if d.unit == "fraction" else d.scale <= MAX_WIDTH[d.name][0]
