"""Tests of ``launchctl.vehicle.config``: the built-in vehicle equals paper Table 1, and every kind
of bad vehicle file is rejected with a ``ConfigError`` that names the key and the rule.

References: paper Table 1 ("based on Angara 1.2") as transcribed in
``/work/shared/spec/model-notes.md`` (Vehicle data), the model-notes disturbance defaults
and environment constants (g_SL = 9.80665 m/s^2, R_e = 6,378,137 m), and Eq. 11b
(k1 = 1.4, k2 = 2).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

import launchctl.vehicle.config as cfg
from launchctl.errors import ConfigError
from launchctl.vehicle.config import DEFAULT_VEHICLE, load_vehicle

PACKAGED_CSV = DEFAULT_VEHICLE.parent / "aero_angara12.csv"
TOML_TEXT = DEFAULT_VEHICLE.read_text(encoding="utf-8")
CSV_TEXT = PACKAGED_CSV.read_text(encoding="utf-8")


# ------------------------------------------------------------------ TOML text editing
def _section_span(lines: list[str], section: str) -> tuple[int, int]:
    """Line range [start, end) of ``[section]`` including its header."""
    start = None
    for i, ln in enumerate(lines):
        m = re.match(r"\s*\[([^\]]+)\]", ln)
        if m:
            if start is not None:
                return start, i
            if m.group(1).strip() == section:
                start = i
    if start is None:
        raise KeyError(section)
    return start, len(lines)


def set_key(text: str, section: str, key: str, literal: str | None) -> str:
    """Set ``key = literal`` in ``[section]`` (``literal=None`` deletes the key line)."""
    lines = text.splitlines()
    a, b = _section_span(lines, section)
    for i in range(a + 1, b):
        if re.match(rf"\s*{re.escape(key)}\s*=", lines[i]):
            if literal is None:
                del lines[i]
            else:
                lines[i] = f"{key} = {literal}"
            return "\n".join(lines) + "\n"
    if literal is None:
        raise KeyError(f"{section}.{key}")
    lines.insert(a + 1, f"{key} = {literal}")
    return "\n".join(lines) + "\n"


def drop_section(text: str, section: str) -> str:
    lines = text.splitlines()
    a, b = _section_span(lines, section)
    return "\n".join(lines[:a] + lines[b:]) + "\n"


def write_vehicle(tmp_path: Path, text: str | bytes, csv_text: str | bytes | None = CSV_TEXT) -> Path:
    """Write a vehicle file (and, unless None, the aero CSV beside it) to ``tmp_path``."""
    p = tmp_path / "vehicle.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    if csv_text is not None:
        c = tmp_path / "aero_angara12.csv"
        if isinstance(csv_text, bytes):
            c.write_bytes(csv_text)
        else:
            c.write_text(csv_text, encoding="utf-8")
    return p


def csv_rows() -> tuple[list[str], str, list[str]]:
    """(comment lines, header line, data lines) of the packaged CSV."""
    lines = CSV_TEXT.splitlines()
    comments = [ln for ln in lines if ln.lstrip().startswith("#")]
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    return comments, body[0], body[1:]


def make_csv(header: str | None = None, rows: list[str] | None = None) -> str:
    comments, h, data = csv_rows()
    return "\n".join(comments + [header if header is not None else h] + (rows if rows is not None else data)) + "\n"


def expect_error(path: Path, *fragments: str) -> ConfigError:
    with pytest.raises(ConfigError) as ei:
        load_vehicle(path)
    msg = str(ei.value)
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"
    return ei.value


# -------------------------------------------------------------------- Table 1 values
TABLE1 = [
    # (section, key, value from paper Table 1 / model-notes)
    ("mass", "structure_mass_kg", 39812.0),
    ("mass", "oxidizer_mass_kg", 92738.0),
    ("mass", "fuel_mass_kg", 35262.0),
    ("mass", "propellant_flow_kgps", 533.33),
    ("mass", "structure_cg_m", 24.73),
    ("mass", "fuel_cg_initial_m", 7.45),
    ("mass", "fuel_cg_final_m", 5.1),
    ("mass", "oxidizer_cg_initial_m", 18.5),
    ("mass", "oxidizer_cg_final_m", 10.0),
    ("mass", "mixture_ratio", 2.63),
    ("engine", "thrust_sl_N", 1922e3),
    ("engine", "thrust_vac_N", 2085e3),
    ("nozzle", "max_rate_rad_s", 0.56),
    ("nozzle", "max_deflection_rad", 0.14),
    ("geometry", "reference_area_m2", 10.75),
    ("geometry", "length_m", 41.0),
    ("geometry", "diameter_m", 3.0),
    ("geometry", "nozzle_separation_m", 2.0),
    # Eq. 11b as corrected in model-notes
    ("aero", "drag_alpha_k1", 1.4),
    ("aero", "drag_alpha_k2", 2.0),
    # model-notes disturbance defaults (one sigma)
    ("disturbances", "lift_fraction", 0.10),
    ("disturbances", "drag_fraction", 0.10),
    ("disturbances", "cop_fraction", 0.05),
    ("disturbances", "mach_spread", 0.2),
    ("disturbances", "thrust_fraction", 0.005),
    ("disturbances", "nozzle_vibration_rad", 0.001),
    # model-notes environment (Eq. 29)
    ("environment", "g_sl_mps2", 9.80665),
    ("environment", "earth_radius_m", 6378137.0),
]


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.mark.parametrize(("section", "key", "value"), TABLE1, ids=[f"{s}.{k}" for s, k, _ in TABLE1])
def test_builtin_vehicle_equals_table1(vehicle, section, key, value):
    assert getattr(getattr(vehicle, section), key) == value


def test_builtin_vehicle_derived_values(vehicle):
    # Table 1: (92,738 + 35,262) kg / 533.33 kg/s = 240.0015 s; model-notes "240.0 s".
    assert vehicle.burn_time_s == pytest.approx(240.0, abs=0.01)
    # O/F of the masses, 92738 / 35262 = 2.62997, matches the printed 2.63 to 0.01 %.
    assert vehicle.mass.oxidizer_mass_kg / vehicle.mass.fuel_mass_kg == pytest.approx(2.63, rel=1e-4)
    # Initial mass 39,812 + 92,738 + 35,262 = 167,812 kg (model-notes hand table).
    m = vehicle.mass
    assert m.structure_mass_kg + m.oxidizer_mass_kg + m.fuel_mass_kg == 167812.0
    assert vehicle.simulation.max_body_rate_rad_s == 10.0


def test_builtin_aero_table_shape(vehicle):
    # model-notes (after Hinson et al. 1969, NASA TN D-5378): the table covers Ma 0.4-4.63,
    # C_D0 about 0.3 subsonic, peak about 0.7-0.8 near Ma 1.1-1.2, about 0.3 by Ma 4.
    t = vehicle.aero.table
    assert t.mach[0] <= 0.4 and t.mach[-1] >= 4.63
    assert np.all(np.diff(t.mach) > 0)
    sub = t.cd0[t.mach <= 0.6]
    assert np.all(np.abs(sub - 0.3) <= 0.05)
    i = int(np.argmax(t.cd0))
    assert 1.05 <= t.mach[i] <= 1.25 and 0.7 <= t.cd0[i] <= 0.8
    assert abs(np.interp(4.0, t.mach, t.cd0) - 0.3) <= 0.05


def test_copied_vehicle_loads_with_same_hash(tmp_path, vehicle):
    # The hash is of the content, not the location.
    v2 = load_vehicle(write_vehicle(tmp_path, TOML_TEXT))
    assert v2.config_hash() == vehicle.config_hash()
    assert v2.to_dict() == vehicle.to_dict()


def test_absolute_aero_path(tmp_path, vehicle, monkeypatch):
    """A table outside the vehicle file's folder is refused unless --allow-outside-paths
    (its environment variable) is in force."""
    from launchctl.vehicle.config import ALLOW_OUTSIDE_PATHS_ENV

    text = set_key(TOML_TEXT, "aero", "table", f'"{PACKAGED_CSV.as_posix()}"')
    path = write_vehicle(tmp_path, text, csv_text=None)
    monkeypatch.delenv(ALLOW_OUTSIDE_PATHS_ENV, raising=False)
    expect_error(path, "aero.table", "outside the folder", "--allow-outside-paths")
    monkeypatch.setenv(ALLOW_OUTSIDE_PATHS_ENV, "1")
    v2 = load_vehicle(path)
    assert np.array_equal(v2.aero.table.cd0, vehicle.aero.table.cd0)


# ------------------------------------------------------------------- bad vehicle files
# (id, section, key, TOML literal, fragments the message must contain)
BAD_VALUES = [
    ("wrong-sign", "engine", "thrust_sl_N", "-1", ("engine.thrust_sl_N", "> 0")),
    ("wrong-sign-mass", "mass", "structure_mass_kg", "-39812.0", ("mass.structure_mass_kg", "> 0")),
    ("zero", "geometry", "reference_area_m2", "0", ("geometry.reference_area_m2", "> 0")),
    ("zero-float", "mass", "propellant_flow_kgps", "0.0", ("mass.propellant_flow_kgps", "> 0")),
    ("negative-nonneg", "aero", "drag_alpha_k1", "-0.1", ("aero.drag_alpha_k1", ">= 0")),
    ("frac-one", "disturbances", "lift_fraction", "1.0", ("disturbances.lift_fraction", "< 1")),
    ("frac-negative", "disturbances", "thrust_fraction", "-0.01", ("disturbances.thrust_fraction", ">= 0")),
    ("nan", "mass", "fuel_mass_kg", "nan", ("mass.fuel_mass_kg", "finite")),
    ("inf", "engine", "thrust_vac_N", "inf", ("engine.thrust_vac_N", "finite")),
    ("minus-inf", "nozzle", "max_rate_rad_s", "-inf", ("nozzle.max_rate_rad_s", "finite")),
    ("string", "mass", "oxidizer_mass_kg", '"92738.0"', ("mass.oxidizer_mass_kg", "must be a number", "str")),
    ("boolean", "nozzle", "max_deflection_rad", "true", ("nozzle.max_deflection_rad", "must be a number", "bool")),
    ("array", "geometry", "length_m", "[41.0]", ("geometry.length_m", "must be a number")),
    ("unknown-key", "engine", "thrust_mid_N", "2.0e6", ("engine.thrust_mid_N", "not a known key")),
    ("unknown-vehicle-key", "vehicle", "stages", "2", ("vehicle.stages", "not a known key")),
    ("empty-name", "vehicle", "name", '""', ("vehicle.name", "non-empty string")),
    ("aero-table-not-string", "aero", "table", "3", ("aero.table", "file name string")),
    ("missing-aero-csv", "aero", "table", '"no_such_table.csv"', ("aero.table", "no_such_table.csv", "does not exist")),
    # cross-field rules
    ("mixture-ratio", "mass", "mixture_ratio", "3.0",
     ("mass.mixture_ratio", "mass.oxidizer_mass_kg / mass.fuel_mass_kg", "1 %")),
    ("vac-below-sl", "engine", "thrust_vac_N", "1.9e6", ("engine.thrust_vac_N", ">= engine.thrust_sl_N")),
    ("rate-not-whole-steps", "simulation", "output_rate_hz", "33",
     ("simulation.output_rate_hz", "whole number", "simulation.step_s")),
    ("controller-rate-not-whole", "simulation", "controller_rate_hz", "30",
     ("simulation.controller_rate_hz", "whole number")),
    ("rate-above-step", "simulation", "output_rate_hz", "200", ("simulation.output_rate_hz", "<= 1/simulation.step_s")),
    ("noise-rate-not-whole", "disturbances", "sample_rate_hz", "33", ("disturbances.sample_rate_hz", "whole number")),
    ("cg-beyond-length", "mass", "structure_cg_m", "45.0", ("mass.structure_cg_m", "<= geometry.length_m")),
    ("tank-drains-up", "mass", "fuel_cg_final_m", "8.0", ("mass.fuel_cg_final_m", "<= mass.fuel_cg_initial_m")),
    ("deflection-too-big", "nozzle", "max_deflection_rad", "0.8", ("nozzle.max_deflection_rad", "< pi/4")),
    ("nozzles-outside-base", "geometry", "nozzle_separation_m", "3.5", ("geometry.nozzle_separation_m", "<= geometry.diameter_m")),
]


@pytest.mark.parametrize(("section", "key", "literal", "fragments"),
                         [b[1:] for b in BAD_VALUES], ids=[b[0] for b in BAD_VALUES])
def test_bad_value_is_rejected(tmp_path, section, key, literal, fragments):
    expect_error(write_vehicle(tmp_path, set_key(TOML_TEXT, section, key, literal)), *fragments)


@pytest.mark.parametrize(("section", "key"), [("engine", "thrust_vac_N"), ("mass", "mixture_ratio"),
                                              ("aero", "table"), ("simulation", "step_s")])
def test_missing_key(tmp_path, section, key):
    expect_error(write_vehicle(tmp_path, set_key(TOML_TEXT, section, key, None)), f"{section}.{key}", "is missing")


@pytest.mark.parametrize("section", ["vehicle", "nozzle", "environment", "aero"])
def test_missing_section(tmp_path, section):
    expect_error(write_vehicle(tmp_path, drop_section(TOML_TEXT, section)), f"[{section}]", "is missing")


def test_unknown_section(tmp_path):
    expect_error(write_vehicle(tmp_path, TOML_TEXT + "\n[second_stage]\nthrust_N = 1.0\n"),
                 "[second_stage]", "not a known section")


def test_section_that_is_not_a_table(tmp_path):
    text = "mass = 3.0\n" + drop_section(TOML_TEXT, "mass")
    expect_error(write_vehicle(tmp_path, text), "[mass]", "must be a table")


@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        # tomllib parses an empty file to {}: the first missing thing is reported
        pytest.param(b"", ("[vehicle] is missing",), id="empty"),
        pytest.param(b"\n   \n# only a comment\n", ("[vehicle] is missing",), id="whitespace"),
        # bytes 0x00-0xff: not UTF-8 (0x80 is a lone continuation byte)
        pytest.param(bytes(range(256)) * 4, ("vehicle.toml", "not UTF-8"), id="binary-garbage"),
        # valid UTF-8 but not TOML (NUL and control characters)
        pytest.param(b"\x00\x01\x02\x7f\x1b[0m" * 10, ("vehicle.toml", "not valid TOML"), id="binary-utf8"),
        pytest.param(b"this is = = not toml [[\n", ("vehicle.toml", "not valid TOML"), id="not-toml"),
        # Latin-1 e-acute in a comment of an otherwise valid file
        pytest.param(TOML_TEXT.replace("# launchctl", "# caf\u00e9 launchctl", 1).encode("latin-1"),
                     ("vehicle.toml", "not UTF-8"), id="latin1"),
    ],
)
def test_unreadable_vehicle_file(tmp_path, content, fragments):
    expect_error(write_vehicle(tmp_path, content), *fragments)


def test_vehicle_file_does_not_exist(tmp_path):
    p = tmp_path / "nope.toml"
    expect_error(p, "nope.toml", "does not exist")


def test_vehicle_path_is_a_directory(tmp_path):
    expect_error(tmp_path, "is not a regular file")  # a folder is refused before reading


# ----------------------------------------------------------------------- bad aero CSV
def _swap_first_rows(rows: list[str]) -> list[str]:
    r = list(rows)
    r[2], r[3] = r[3], r[2]
    return r


def _dup_mach(rows: list[str]) -> list[str]:
    r = list(rows)
    first = r[3].split(",")
    first[0] = r[2].split(",")[0]
    r[3] = ",".join(first)
    return r


def _set_cell(rows: list[str], i: int, j: int, value: str) -> list[str]:
    r = list(rows)
    cells = r[i].split(",")
    cells[j] = value
    r[i] = ",".join(cells)
    return r


_, _HEADER, _ROWS = csv_rows()
BAD_TABLES = [
    ("mach-decreasing", make_csv(rows=_swap_first_rows(_ROWS)), ("aero.table", "mach", "strictly increasing")),
    ("mach-repeated", make_csv(rows=_dup_mach(_ROWS)), ("aero.table", "mach", "strictly increasing")),
    ("nan-cell", make_csv(rows=_set_cell(_ROWS, 3, 2, "nan")), ("aero.table", "CD0", "finite")),
    ("inf-cell", make_csv(rows=_set_cell(_ROWS, 5, 1, "inf")), ("aero.table", "CL_alpha_per_rad", "finite")),
    ("text-cell", make_csv(rows=_set_cell(_ROWS, 1, 3, "abc")), ("aero.table", "cop_station_m", "must be a number")),
    ("negative-cd0", make_csv(rows=_set_cell(_ROWS, 4, 2, "-0.3")), ("aero.table", "CD0", ">= 0")),
    ("negative-cl-alpha", make_csv(rows=_set_cell(_ROWS, 4, 1, "-1e-9")), ("aero.table", "CL_alpha_per_rad", ">= 0")),
    ("zero-cop", make_csv(rows=_set_cell(_ROWS, 4, 3, "0")), ("aero.table", "cop_station_m", "> 0")),
    ("negative-mach", make_csv(rows=_set_cell(_ROWS, 0, 0, "-0.1")), ("aero.table", "mach", ">= 0")),
    ("wrong-header", make_csv(header=_HEADER.replace("CD0", "Cd_0")), ("aero.table", "header must be", "its column 3 is not CD0")),
    ("missing-column", make_csv(header=_HEADER.rsplit(",", 1)[0]), ("aero.table", "header must be", "4 columns, not 5")),
    ("cop-shape-huge", make_csv(rows=_set_cell(_ROWS, 2, 4, "1e300")), ("aero.table", "cop_shape_b", "in [-2, 2]")),
    ("cop-shape-negative", make_csv(rows=_set_cell(_ROWS, 2, 4, "-3")), ("aero.table", "cop_shape_b", "in [-2, 2]")),
    ("mach-huge", make_csv(rows=_ROWS[:-1] + ["1e300,2.00,0.250,29.00,-0.30"]), ("aero.table", "mach", "<= 100")),
    ("cl-alpha-huge", make_csv(rows=_set_cell(_ROWS, 4, 1, "1e300")), ("aero.table", "CL_alpha_per_rad", "<= 50")),
    ("cd0-huge", make_csv(rows=_set_cell(_ROWS, 4, 2, "1e300")), ("aero.table", "CD0", "<= 10")),
    ("short-row", make_csv(rows=[_ROWS[0].rsplit(",", 1)[0]] + _ROWS[1:]), ("aero.table", "row 1", "columns")),
    ("too-few-rows", make_csv(rows=_ROWS[:3]), ("aero.table", "at least 4 rows", "got 3")),
    ("header-only", make_csv(rows=[]), ("aero.table", "at least 4 rows", "got 0")),
    ("empty", "", ("aero.table", "no table")),
    ("comments-only", "# nothing here\n# at all\n", ("aero.table", "no table")),
    ("cop-beyond-length", make_csv(rows=_set_cell(_ROWS, 2, 3, "45.0")), ("aero.table", "cop_station_m", "geometry.length_m")),
]


@pytest.mark.parametrize(("csv_text", "fragments"), [b[1:] for b in BAD_TABLES], ids=[b[0] for b in BAD_TABLES])
def test_bad_aero_table(tmp_path, csv_text, fragments):
    expect_error(write_vehicle(tmp_path, TOML_TEXT, csv_text=csv_text), *fragments)


@pytest.mark.parametrize("content", [bytes(range(256)) * 4, CSV_TEXT.replace("# Aero", "# A\u00e9ro", 1).encode("latin-1")],
                         ids=["binary", "latin1"])
def test_aero_table_not_utf8(tmp_path, content):
    assert content != CSV_TEXT.encode()
    expect_error(write_vehicle(tmp_path, TOML_TEXT, csv_text=content), "aero.table", "UTF-8")


def test_missing_aero_csv_beside_file(tmp_path):
    # the vehicle file names a relative table that was not copied beside it
    expect_error(write_vehicle(tmp_path, TOML_TEXT, csv_text=None), "aero.table", "aero_angara12.csv", "does not exist")


def test_config_error_is_a_value_error(tmp_path):
    # callers may catch ValueError; the message is kept on .message too
    with pytest.raises(ValueError) as ei:
        load_vehicle(write_vehicle(tmp_path, set_key(TOML_TEXT, "engine", "thrust_sl_N", "-1")))
    assert isinstance(ei.value, ConfigError)
    assert "engine.thrust_sl_N" in ei.value.message


# ------------------------------------------------------------------ replace and freezing
@pytest.mark.parametrize(
    ("section", "changes", "fragments"),
    [
        ("engine", {"thrust_sl_N": -1.0}, ("thrust_sl_N", "> 0")),
        ("engine", {"thrust_vac_N": math.nan}, ("thrust_vac_N", "finite")),
        ("mass", {"fuel_mass_kg": "35262"}, ("fuel_mass_kg", "must be a number")),
        ("nozzle", {"max_rate_rad_s": True}, ("max_rate_rad_s", "must be a number")),
        ("disturbances", {"drag_fraction": 1.5}, ("drag_fraction", "< 1")),
        ("simulation", {"step_s": 0.0}, ("step_s", "> 0")),
    ],
)
def test_replace_revalidates(vehicle, section, changes, fragments):
    with pytest.raises(ConfigError) as ei:
        cfg.replace(getattr(vehicle, section), **changes)
    for f in fragments:
        assert f in str(ei.value)


def test_replace_engine_negative_thrust(vehicle):
    with pytest.raises(ConfigError, match=r"thrust_sl_N must be > 0"):
        cfg.replace(vehicle.engine, thrust_sl_N=-1.0)


def test_replace_vehicle_runs_cross_field_rules(vehicle):
    low_vac = cfg.replace(vehicle.engine, thrust_vac_N=1.0e6)  # per-field rule is fine
    with pytest.raises(ConfigError, match=r"engine\.thrust_vac_N must be >= engine\.thrust_sl_N"):
        cfg.replace(vehicle, engine=low_vac)
    bad_rate = cfg.replace(vehicle.simulation, output_rate_hz=33.0)
    with pytest.raises(ConfigError, match=r"simulation\.output_rate_hz"):
        cfg.replace(vehicle, simulation=bad_rate)


def test_replace_makes_a_new_object(vehicle):
    before = vehicle.to_dict()
    e2 = cfg.replace(vehicle.engine, thrust_sl_N=2.0e6)
    v2 = cfg.replace(vehicle, engine=e2)
    v3 = dataclasses.replace(vehicle, mass=dataclasses.replace(vehicle.mass, structure_mass_kg=40000.0))
    assert v2.engine.thrust_sl_N == 2.0e6 and v3.mass.structure_mass_kg == 40000.0
    assert vehicle.engine.thrust_sl_N == 1922e3 and vehicle.mass.structure_mass_kg == 39812.0
    assert vehicle.to_dict() == before
    assert v2.mass is vehicle.mass  # untouched sections are shared, which is safe because frozen


@pytest.mark.parametrize(("path", "value"), [
    ((), "name"), (("engine",), "thrust_sl_N"), (("mass",), "fuel_mass_kg"),
    (("simulation",), "step_s"), (("aero",), "drag_alpha_k1"), (("aero", "table"), "cd0"),
])
def test_vehicle_is_frozen(vehicle, path, value):
    obj = vehicle
    for p in path:
        obj = getattr(obj, p)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, value, 1.0)


def test_aero_table_arrays_are_read_only():
    v = load_vehicle()
    h = v.config_hash()
    with pytest.raises(ValueError):
        v.aero.table.cd0[0] = 9.0
    assert v.config_hash() == h


def test_config_hash(vehicle):
    h = vehicle.config_hash()
    assert re.fullmatch(r"[0-9a-f]{16}", h)
    assert load_vehicle().config_hash() == h  # stable across loads
    assert load_vehicle(DEFAULT_VEHICLE).config_hash() == h
    changed = [
        cfg.replace(vehicle, engine=cfg.replace(vehicle.engine, thrust_sl_N=1922001.0)),
        cfg.replace(vehicle, nozzle=cfg.replace(vehicle.nozzle, servo_bandwidth_rad_s=30.0)),
        dataclasses.replace(vehicle, name="another name"),
    ]
    hashes = {c.config_hash() for c in changed}
    assert h not in hashes and len(hashes) == len(changed)
    # and the original is unchanged by making the variants
    assert vehicle.config_hash() == h


def test_config_hash_sees_the_aero_table(tmp_path, vehicle):
    rows = _set_cell(_ROWS, 4, 2, "0.391")  # C_D0 at Ma 0.9: 0.390 -> 0.391
    v2 = load_vehicle(write_vehicle(tmp_path, TOML_TEXT, csv_text=make_csv(rows=rows)))
    assert v2.config_hash() != vehicle.config_hash()
