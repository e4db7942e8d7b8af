"""Vehicle variants (issue 15, "Vehicle variants"): a vehicle file that names a base and
holds only the keys it changes, ``--set SECTION.KEY=VALUE`` on the command line, the
configuration hash of the merged vehicle, and zero aerodynamics for vacuum studies.

What is checked: a variant overriding the thrust loads with that thrust and every other
field equal to the base; tables merge key by key (and a dispersion row whose
distribution changes is replaced whole); a chain of bases with relative paths and a
base's own aero table; a cycle, an unknown key, a bad base are one-line
``ConfigError``s; the merged vehicle is validated like a full file (single-key and
cross-field rules, same message); ``--set`` through ``launchctl.apps.cli.main`` and the real
``lvctl`` changes the result, is offered by every command that takes ``--vehicle``, and a
bad one exits 2 with one line before anything is written; the hash of a variant equal
to its base is the base's (and the built-in program's), a changed key changes it; a
Monte Carlo store records the ``--set`` items and replays with them; zero ``CL_alpha``
and ``CD0`` (the table and the ``[adjust]`` scales) load and fly without NaN, negative
and non-finite values are still refused; the shipped ``examples/`` variants load; a
sweep from Python is still ``replace`` on the frozen dataclasses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_run import run_cli as _cli

from launchctl.apps.cli import build_parser, main
from launchctl.errors import ConfigError
from launchctl.vehicle.config import (
    ALLOW_OUTSIDE_PATHS_ENV,
    DEFAULT_VEHICLE,
    load_vehicle,
    parse_set,
    replace,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DATA = DEFAULT_VEHICLE.parent
BUILTIN_CSV = (DATA / "aero_angara12.csv").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def base():
    return load_vehicle()


def _write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def _error(fn, *fragments: str) -> str:
    """``fn()`` raises one ``ConfigError`` line holding every fragment; returns it."""
    with pytest.raises(ConfigError) as ei:
        fn()
    msg = str(ei.value)
    assert msg.startswith("ConfigError: ") and "\n" not in msg, msg
    for f in fragments:
        assert f in msg, (f, msg)
    return msg




def _sections_equal(a, b, skip: tuple[str, ...] = ()) -> None:
    da, db = a.to_dict(), b.to_dict()
    for sec in da:
        if sec in skip:
            continue
        assert da[sec] == db[sec], sec


# ------------------------------------------------------------------ variant files
def test_variant_overriding_thrust_keeps_every_other_field(tmp_path, base):
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n')
    v = load_vehicle(p)
    assert v.engine.thrust_sl_N == 2.0e6
    assert v.engine.thrust_vac_N == base.engine.thrust_vac_N  # the same table, key by key
    assert v.name == base.name
    _sections_equal(v, base, skip=("engine",))
    # every dataclass field of every other section, the aero arrays included
    for f in dataclasses.fields(v):
        if f.name in ("engine", "source", "aero"):
            continue
        assert getattr(v, f.name) == getattr(base, f.name), f.name
    for col in ("mach", "cl_alpha_per_rad", "cd0", "cop_station_m", "cop_shape_b"):
        assert np.array_equal(getattr(v.aero.table, col), getattr(base.aero.table, col))
    assert v.aero.drag_alpha_k1 == base.aero.drag_alpha_k1
    assert v.source == str(p)


def test_nested_tables_merge_key_by_key(tmp_path, base):
    p = _write(tmp_path, "v.toml", """
base = "builtin:angara12"
[wind]
peak_speed_mps = 25.0
[disturbances]
buffet_cn = 0.0
[dispersions]
cd0 = { sigma3 = 0.2 }                                                # only the sigma
wind_azimuth = { distribution = "normal", sigma3 = 0.5, unit = "rad" }   # another distribution: the row
""")
    v = load_vehicle(p)
    assert v.wind.peak_speed_mps == 25.0
    for f in dataclasses.fields(v.wind):
        if f.name != "peak_speed_mps":
            assert getattr(v.wind, f.name) == getattr(base.wind, f.name), f.name
    assert v.disturbances == dataclasses.replace(base.disturbances, buffet_cn=0.0)
    rows = {d.name: d for d in v.dispersions}
    b_rows = {d.name: d for d in base.dispersions}
    assert rows["cd0"] == dataclasses.replace(b_rows["cd0"], scale=0.2)
    assert (rows["wind_azimuth"].distribution, rows["wind_azimuth"].scale) == ("normal", 0.5)
    assert [d.name for d in v.dispersions] == [d.name for d in base.dispersions]  # the order kept
    for name in set(rows) - {"cd0", "wind_azimuth"}:
        assert rows[name] == b_rows[name], name
    _sections_equal(v, base, skip=("wind", "disturbances", "dispersions"))


def test_chain_of_bases_with_relative_paths(tmp_path, base, monkeypatch):
    # mid/stage.toml: a full copy of the built-in vehicle with its own (scaled) aero table
    mid = tmp_path / "mid"
    lines = BUILTIN_CSV.splitlines()
    header_at = next(i for i, ln in enumerate(lines) if ln.startswith("mach,"))
    rows = []
    for ln in lines[header_at + 1:]:
        c = ln.split(",")
        c[1] = f"{1.5 * float(c[1]):.6g}"
        rows.append(",".join(c))
    _write(mid, "aero_mid.csv", "\n".join(lines[:header_at + 1] + rows) + "\n")
    full = DEFAULT_VEHICLE.read_text(encoding="utf-8").replace('table = "aero_angara12.csv"', 'table = "aero_mid.csv"')
    _write(mid, "stage.toml", full)
    # mid/heavier.toml -> stage.toml (same folder); top/variant.toml -> ../mid/heavier.toml
    _write(mid, "heavier.toml", 'base = "stage.toml"\n[mass]\nstructure_mass_kg = 41000.0\n[engine]\nthrust_sl_N = 2.0e6\n')
    top = _write(tmp_path / "top", "variant.toml",
                 'base = "../mid/heavier.toml"\n[engine]\nthrust_vac_N = 2.2e6\n[vehicle]\nname = "chain"\n')
    # a base outside the folder of the file naming it is refused (issue 18) ...
    _error(lambda: load_vehicle(top), "base = '../mid/heavier.toml'", "outside the folder", "--allow-outside-paths")
    # ... unless --allow-outside-paths (its environment variable) is in force
    monkeypatch.setenv(ALLOW_OUTSIDE_PATHS_ENV, "1")
    v = load_vehicle(top)
    assert (v.mass.structure_mass_kg, v.engine.thrust_sl_N, v.engine.thrust_vac_N, v.name) == \
        (41000.0, 2.0e6, 2.2e6, "chain")
    assert Path(v.aero.table.source).resolve() == (mid / "aero_mid.csv").resolve()  # relative to the base
    assert np.allclose(v.aero.table.cl_alpha_per_rad, 1.5 * base.aero.table.cl_alpha_per_rad, rtol=1e-5)
    assert v.mass == dataclasses.replace(base.mass, structure_mass_kg=41000.0)
    # the top file's own aero.table is relative to the top file
    _write(tmp_path / "top", "aero_top.csv", BUILTIN_CSV)
    top2 = _write(tmp_path / "top", "variant2.toml", 'base = "../mid/heavier.toml"\n[aero]\ntable = "aero_top.csv"\n')
    assert np.array_equal(load_vehicle(top2).aero.table.cl_alpha_per_rad, base.aero.table.cl_alpha_per_rad)


def test_cycle_is_a_clear_error(tmp_path, capsys):
    _write(tmp_path, "a.toml", 'base = "b.toml"\n[engine]\nthrust_sl_N = 2.0e6\n')
    _write(tmp_path, "b.toml", 'base = "sub/../a.toml"\n')
    (tmp_path / "sub").mkdir()
    _error(lambda: load_vehicle(tmp_path / "a.toml"), "cycle", "a.toml -> ", "b.toml -> ")
    _write(tmp_path, "self.toml", 'base = "self.toml"\n')
    _error(lambda: load_vehicle(tmp_path / "self.toml"), "cycle", "self.toml")
    rc, out, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(tmp_path / "a.toml")])
    assert rc == 2 and err.count("\n") == 1 and "cycle" in err and "Traceback" not in err, err


@pytest.mark.parametrize(("text", "fragments"), [
    ('[engine]\nthrust_sl = 2.0e6\n', ("engine.thrust_sl is not a known key", "thrust_sl_N")),
    ('[engnie]\nthrust_sl_N = 2.0e6\n', ("[engnie] is not a known section",)),
    ('[vehicle]\nnickname = "x"\n', ("vehicle.nickname is not a known key",)),
    ('[dispersions]\ncd0 = { sigma = 0.2 }\n', ("dispersions.cd0.sigma is not a known key",)),
    ('[dispersions]\ndrag = { sigma3 = 0.2 }\n', ("dispersions.drag is not a known parameter",)),
], ids=["key", "section", "vehicle-key", "dispersion-field", "dispersion-name"])
def test_unknown_key_in_the_override_is_rejected(tmp_path, text, fragments):
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n' + text)
    _error(lambda: load_vehicle(p), *fragments)


@pytest.mark.parametrize(("text", "fragments"), [
    ('[engine]\nthrust_sl_N = -1\n', ("engine.thrust_sl_N must be > 0, got -1",)),
    ('[engine]\nthrust_sl_N = nan\n', ("engine.thrust_sl_N must be finite",)),
    ('[engine]\nthrust_sl_N = "big"\n', ("engine.thrust_sl_N must be a number",)),
    ('[engine]\nthrust_sl_N = 3.0e6\n', ("engine.thrust_vac_N must be >= engine.thrust_sl_N",)),
    ('[mass]\nfuel_mass_kg = 40000.0\n', ("mass.mixture_ratio must equal",)),
    ('[simulation]\nstep_s = 0.003\n', ("simulation.output_rate_hz",)),
    ('engine = 5\n', ("[engine] must be a table",)),
    ('[aero]\ntable = "nothere.csv"\n', ("aero.table", "nothere.csv", "does not exist")),
], ids=["rule", "nan", "type", "cross-field", "mixture", "rates", "not-a-table", "missing-csv"])
def test_merged_vehicle_is_validated_like_a_full_file(tmp_path, text, fragments):
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n' + text)
    _error(lambda: load_vehicle(p), *fragments)


@pytest.mark.parametrize(("text", "fragments"), [
    ('base = "builtin:saturn5"\n', ("builtin:saturn5", "not a built-in vehicle", "builtin:angara12")),
    ('base = "missing.toml"\n', ("base = 'missing.toml'", "missing.toml", "does not exist")),
    ('base = 3\n', ("base", "must be", "got 3")),
    ('base = ""\n', ("base", "must be")),
], ids=["unknown-builtin", "missing-file", "not-a-string", "empty"])
def test_bad_base(tmp_path, text, fragments):
    p = _write(tmp_path, "v.toml", text)
    _error(lambda: load_vehicle(p), *fragments)


def test_partial_file_without_base_is_still_incomplete(tmp_path):
    p = _write(tmp_path, "v.toml", '[engine]\nthrust_sl_N = 2.0e6\n')
    _error(lambda: load_vehicle(p), "is missing")


# ------------------------------------------------------------------ --set
def test_parse_set():
    assert parse_set("engine.thrust_sl_N=2.0e6") == (("engine", "thrust_sl_N"), 2.0e6)
    assert parse_set(' vehicle.name = "x y" ') == (("vehicle", "name"), "x y")
    assert parse_set("dispersions.cd0.sigma3=0.2") == (("dispersions", "cd0", "sigma3"), 0.2)
    assert parse_set('dispersions.cd0={distribution="uniform", half_width=0.1, unit="fraction"}')[1] == \
        {"distribution": "uniform", "half_width": 0.1, "unit": "fraction"}


def test_set_overrides_in_order(base):
    v = load_vehicle(None, ["engine.thrust_sl_N=1.9e6", "engine.thrust_sl_N=2.0e6", 'vehicle.name="t"',
                            "dispersions.cd0.sigma3=0.2"])
    assert (v.engine.thrust_sl_N, v.name) == (2.0e6, "t")
    assert {d.name: d.scale for d in v.dispersions}["cd0"] == 0.2
    _sections_equal(v, base, skip=("engine", "vehicle", "dispersions"))


def test_set_over_a_variant_file(tmp_path):
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n')
    v = load_vehicle(p, ["engine.thrust_vac_N=2.3e6"])
    assert (v.engine.thrust_sl_N, v.engine.thrust_vac_N) == (2.0e6, 2.3e6)
    _error(lambda: load_vehicle(p, ["engine.thrust_vac_N=1.9e6"]), "engine.thrust_vac_N must be >= engine.thrust_sl_N")


def _flight(capsys, *extra: str, until: str = "5") -> dict:
    rc, out, err = _cli(capsys, ["simulate", "--until", until, "--json", *extra])
    assert rc == 0, (out, err)
    return json.loads(out)


def test_set_through_the_cli_changes_the_result(capsys, base):
    ref = _flight(capsys)
    more = _flight(capsys, "--set", "engine.thrust_sl_N=2.0e6", "--set", "engine.thrust_vac_N=2.2e6")
    assert more["final_altitude_m"] > ref["final_altitude_m"] + 1.0
    assert ref["config_hash"] == base.config_hash()
    assert more["config_hash"] == load_vehicle(None, ["engine.thrust_sl_N=2.0e6",
                                                      "engine.thrust_vac_N=2.2e6"]).config_hash()
    assert more["config_hash"] != ref["config_hash"]


BAD_SETS = [
    (["engine.thrust_sl_N=-1"], "engine.thrust_sl_N must be > 0, got -1"),
    (["engine.thrust_sl_N=abc"], "--set engine.thrust_sl_N: 'abc' is not a TOML value"),
    (["engine.thrust_sl_N="], "--set engine.thrust_sl_N: '' is not a TOML value"),
    (["engine.thrust_sl_N=1 2"], "is not a TOML value"),
    (["engine.thrust_sl_N=nan"], "engine.thrust_sl_N must be finite"),
    (["engine.thrust_sl_N=true"], "engine.thrust_sl_N must be a number"),
    (["engine.thrust_sl_N=3.0e6"], "engine.thrust_vac_N must be >= engine.thrust_sl_N"),
    (["engine.thrust=1"], "engine.thrust is not a known key (known: thrust_sl_N, thrust_vac_N)"),
    (["engnie.thrust_sl_N=1"], "[engnie] is not a known section"),
    (["thrust_sl_N=1"], "must be SECTION.KEY=VALUE"),
    (["engine.thrust_sl_N"], "must be SECTION.KEY=VALUE"),
    (["engine.thrust_sl_N.x=1"], "is a value, not a table"),
    (["vehicle.name=rocket"], "--set vehicle.name: 'rocket' is not a TOML value (a quoted string"),
    (['vehicle.name=""'], "vehicle.name must be a non-empty string"),
    (["dispersions.drag.sigma3=0.1"], "dispersions.drag is not a known parameter"),
    (["dispersions.cd0.sigma3=1.5"], "dispersions.cd0.sigma3 must be < 1"),
    (["adjust.cd0_scale=-0.1"], "adjust.cd0_scale must be >= 0, got -0.1"),
    (["engine.thrust_sl_N=1\nengine.thrust_vac_N=1"], "must be one line"),
]


@pytest.mark.parametrize(("sets", "fragment"), BAD_SETS, ids=[b[0][0][:30] for b in BAD_SETS])
def test_bad_set_is_one_line_exit_2(capsys, sets, fragment):
    argv = ["simulate", "--until", "5"] + [x for s in sets for x in ("--set", s)]
    rc, out, err = _cli(capsys, argv)
    assert rc == 2, (rc, out, err)
    assert err.startswith("lvctl: ConfigError: ") and err.count("\n") == 1, err
    assert fragment in err and "Traceback" not in err, err
    assert out == ""


def test_bad_set_through_the_real_cli(tmp_path):
    out_dir = tmp_path / "study"
    r = subprocess.run([sys.executable, "-m", "launchctl", "study", "--out", str(out_dir), "--set",
                        "engine.thrust_sl_N=-1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r
    assert r.stderr == "lvctl: ConfigError: engine.thrust_sl_N must be > 0, got -1\n", r.stderr
    assert not out_dir.exists()  # refused before anything is written


def _subparsers(ap):
    for a in ap._actions:
        if a.__class__.__name__ == "_SubParsersAction":
            for name, p in a.choices.items():
                yield name, p
                for n2, p2 in _subparsers(p):
                    yield f"{name} {n2}", p2


def test_every_command_with_vehicle_takes_set(capsys, tmp_path):
    cmds = {name: p for name, p in _subparsers(build_parser())}
    with_vehicle = {n for n, p in cmds.items() if "--vehicle" in p._option_string_actions}
    assert {"simulate", "target", "linearize", "design", "margins", "verify", "study", "montecarlo run"} <= with_vehicle
    for name in cmds:
        assert ("--set" in cmds[name]._option_string_actions) == (name in with_vehicle), name
    # and on each, a bad --set is refused (exit 2, one line) before any output is made
    need = {"target": ["--out", str(tmp_path / "p.json")], "design": ["--out", str(tmp_path / "d")],
            "margins": ["--gains", str(DATA / "gains_pid_default.json")], "study": ["--out", str(tmp_path / "s")],
            "montecarlo run": ["--runs", "1", "--store", str(tmp_path / "mc.sqlite")],
            "linearize": ["--out", str(tmp_path / "l.npz")], "verify": ["--out", str(tmp_path / "v.json")],
            "bending-filter": ["--gains", str(DATA / "gains_pid_default.json"), "--out", str(tmp_path / "f.json")]}
    for name in sorted(with_vehicle):
        rc, out, err = _cli(capsys, [*name.split(), *need.get(name, []), "--set", "geometry.length_m=0"])
        assert rc == 2 and err == "lvctl: ConfigError: geometry.length_m must be > 0, got 0\n", (name, rc, err)
    assert list(tmp_path.iterdir()) == []


def test_set_is_listed_after_vehicle_in_the_help():
    sub = dict(_subparsers(build_parser()))
    for name in ("simulate", "design", "montecarlo run"):
        opts = [a.option_strings[0] for a in sub[name]._actions if a.option_strings]
        assert opts[opts.index("--vehicle") + 1] == "--set", (name, opts)


# ------------------------------------------------------------------ configuration hash
def test_hash_of_a_variant_equal_to_its_base(tmp_path, base):
    from launchctl.flight.guidance import default_program

    p = _write(tmp_path, "same.toml", 'base = "builtin:angara12"\n')
    assert load_vehicle(p).config_hash() == base.config_hash()
    # writing the base's own values changes nothing either
    p2 = _write(tmp_path, "same2.toml", f'base = "builtin:angara12"\n[engine]\nthrust_sl_N = {base.engine.thrust_sl_N}\n'
                                        f'[vehicle]\nname = "{base.name}"\n')
    assert load_vehicle(p2).config_hash() == base.config_hash()
    assert load_vehicle(None, [f"engine.thrust_sl_N={base.engine.thrust_sl_N}"]).config_hash() == base.config_hash()
    # so the built-in program (made for the built-in vehicle) is accepted for it
    assert default_program().config_hash == base.config_hash()


def test_hash_changes_with_a_changed_key(tmp_path, base, capsys):
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n')
    h = load_vehicle(p).config_hash()
    assert h != base.config_hash()
    assert h == replace(base, engine=replace(base.engine, thrust_sl_N=2.0e6)).config_hash()  # the merged vehicle's
    assert load_vehicle(None, ["engine.thrust_sl_N=2.0e6"]).config_hash() == h
    hashes = {load_vehicle(None, [s]).config_hash() for s in
              ("engine.thrust_sl_N=2.0e6", "wind.peak_speed_mps=1.0", "dispersions.cd0.sigma3=0.2",
               'vehicle.name="other"', "aero.drag_alpha_k1=1.3")}
    assert len(hashes) == 5 and base.config_hash() not in hashes
    # and the check of `design` sees it: the built-in program was made for another configuration
    rc, out, err = _cli(capsys, ["design", "--controller", "pid", "--out", str(tmp_path / "g.json"),
                                 "--vehicle", str(p)])
    assert rc == 2 and "the built-in pitch program was targeted on vehicle design configuration" in err, err
    # (the check compares design hashes: the configuration without the sections that do
    # not change a design, such as the winds and dispersions)
    assert load_vehicle(p).design_hash() in err and err.count("\n") == 1
    assert not (tmp_path / "g.json").exists()


def test_montecarlo_store_records_the_set_items(tmp_path):
    from launchctl.campaign import CampaignStore

    store = tmp_path / "mc.sqlite"
    sets = ["wind.peak_speed_mps=5.0", "dispersions.wind_peak.sigma3=3.0"]
    argv = ["montecarlo", "run", "--runs", "1", "--seed", "3", "--store", str(store), "--quiet", "--json"]
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv + [x for s in sets for x in ("--set", s)])
    assert rc in (0, 1)
    with CampaignStore.open(store) as st:
        cfg = st.config
    assert cfg["vehicle_set"] == sets
    assert cfg["vehicle_hash"] == load_vehicle(None, sets).config_hash() != load_vehicle().config_hash()
    assert cfg["dispersions"]["wind_peak"]["sigma3"] == 3.0
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["montecarlo", "replay", str(store), "--run", "0", "--json"])
    assert rc in (0, 1)
    assert json.loads(buf.getvalue())["identical"] is True


# ------------------------------------------------------------------ zero aerodynamics
def _zero_csv(cl: str = "0.0", cd: str = "0.0") -> str:
    return ("mach,CL_alpha_per_rad,CD0,cop_station_m,cop_shape_b\n"
            + "".join(f"{m},{cl},{cd},28.0,-0.3\n" for m in ("0.0", "1.0", "2.0", "5.0")))


def test_zero_aero_table_loads(tmp_path, base):
    _write(tmp_path, "zero.csv", _zero_csv())
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n[aero]\ntable = "zero.csv"\ndrag_alpha_k1 = 0\n')
    v = load_vehicle(p)
    assert not v.aero.table.cl_alpha_per_rad.any() and not v.aero.table.cd0.any()
    assert v.aero.drag_alpha_k1 == 0.0
    v2 = load_vehicle(None, ["adjust.cl_alpha_scale=0", "adjust.cd0_scale=0.0"])
    assert (v2.adjust.cl_alpha_scale, v2.adjust.cd0_scale) == (0.0, 0.0)
    replace(base.adjust, cl_alpha_scale=0.0)  # the Python path takes it too


@pytest.mark.parametrize(("cl", "cd", "fragments"), [
    ("-1e-9", "0.0", ("aero.table", "CL_alpha_per_rad", ">= 0")),
    ("0.0", "-0.1", ("aero.table", "CD0", ">= 0")),
    ("nan", "0.0", ("aero.table", "CL_alpha_per_rad", "finite")),
    ("0.0", "inf", ("aero.table", "CD0", "finite")),
], ids=["negative-cl", "negative-cd", "nan-cl", "inf-cd"])
def test_negative_or_non_finite_aero_still_rejected(tmp_path, cl, cd, fragments):
    _write(tmp_path, "bad.csv", _zero_csv(cl, cd))
    p = _write(tmp_path, "v.toml", 'base = "builtin:angara12"\n[aero]\ntable = "bad.csv"\n')
    _error(lambda: load_vehicle(p), *fragments)


@pytest.mark.parametrize("key", ["adjust.cl_alpha_scale", "adjust.cd0_scale"])
@pytest.mark.parametrize("value", ["-1", "-1e-300", "nan", "inf"])
def test_negative_or_non_finite_aero_scales_rejected(key, value):
    _error(lambda: load_vehicle(None, [f"{key}={value}"]), key)


def _finite(doc: dict) -> None:
    for k, v in doc.items():
        if isinstance(v, float):
            assert math.isfinite(v), (k, v)


def test_zero_aero_vehicle_flies_without_nan(capsys):
    from launchctl.flight.sim import simulate

    veh = EXAMPLES / "vacuum.toml"
    v = load_vehicle(veh)
    assert not v.aero.table.cl_alpha_per_rad.any() and not v.aero.table.cd0.any()
    r = simulate(v, until=20.0, disturbances="all", seed=2)
    assert r.status == "done" and np.all(np.isfinite(r.x))
    assert np.all(np.isfinite(r["alpha_rad"]))
    # the vertical ascent in vacuum: no drag, so higher than with the built-in aerodynamics
    noise = ("--disturbances", "all", "--seed", "2")
    vac = _flight(capsys, "--vehicle", str(veh), *noise, until="30")
    ref = _flight(capsys, *noise, until="30")
    _finite(vac)
    assert vac["final_altitude_m"] > ref["final_altitude_m"] + 1.0
    # the same with the scales of [adjust] at zero, from the command line
    scaled = _flight(capsys, "--set", "adjust.cl_alpha_scale=0", "--set", "adjust.cd0_scale=0",
                     "--set", "aero.drag_alpha_k1=0", "--set", "disturbances.buffet_cn=0", *noise, until="30")
    _finite(scaled)
    assert scaled["final_altitude_m"] == pytest.approx(vac["final_altitude_m"], rel=1e-9)


def test_zero_aero_gravity_turn_with_control_flies_without_nan():
    from launchctl.flight.control import make_controller
    from launchctl.flight.guidance import default_gains, default_program
    from launchctl.flight.sim import simulate

    v = load_vehicle(EXAMPLES / "vacuum.toml")
    ctrl = make_controller("pid", default_gains(v, "pid"), v.nozzle.max_deflection_rad)
    r = simulate(v, until=60.0, controller=ctrl, guidance=default_program(), disturbances="all", seed=3)
    assert r.status == "done" and np.all(np.isfinite(r.x))


# ------------------------------------------------------------------ examples, Python variants
@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_examples_load(path, base):
    v = load_vehicle(path)
    assert v.name != base.name and v.config_hash() != base.config_hash()


def test_thrust_example_is_the_worked_example(base):
    v = load_vehicle(EXAMPLES / "thrust_plus5.toml")
    assert v.engine.thrust_sl_N == pytest.approx(1.05 * base.engine.thrust_sl_N)
    assert v.engine.thrust_vac_N == pytest.approx(1.05 * base.engine.thrust_vac_N)
    _sections_equal(v, base, skip=("engine", "vehicle"))


def test_python_variants_stay_replace_on_frozen_dataclasses(base):
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.engine.thrust_sl_N = 1.0  # type: ignore[misc]
    v = replace(base, engine=replace(base.engine, thrust_sl_N=2.0e6))
    assert v.engine.thrust_sl_N == 2.0e6 and base.engine.thrust_sl_N != 2.0e6
    _error(lambda: replace(base.engine, thrust_sl_N=-1.0), "engine.thrust_sl_N must be > 0")
