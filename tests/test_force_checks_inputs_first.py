"""Inputs are validated before anything is destroyed (issue 18, "Inputs validated before
anything is destroyed").

``montecarlo run --force`` over an existing store with a bad input (a gains file of the
wrong law, a file that is not a gains file, a bad pitch program, a bad vehicle file or
``--set``) must reject the input (exit 2, one stderr line naming it) and leave the old store
byte for byte as it was; before the fix the store was replaced by an empty one first.
``study --out S --force`` with a bad vehicle must not delete anything in S (before: its
``margins/``, ``verification/`` and ``montecarlo/`` were deleted first).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sqlite3
from pathlib import Path

import pytest
from cli_run import run_cli as _cli

from launchctl.apps.cli import main
from launchctl.errors import ConfigError
from launchctl.vehicle.config import DEFAULT_VEHICLE

DATA = DEFAULT_VEHICLE.parent




def _bad_input(rc: int, err: str, contains: str) -> None:
    assert rc == 2, (rc, err)
    assert contains in err, err
    assert err.strip().count("\n") == 0 and "Traceback" not in err, err


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _runs(path: Path) -> int:
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    finally:
        con.close()


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def old_store(tmp_path_factory) -> Path:
    """A real two-run campaign store (built-in vehicle, PID)."""
    path = tmp_path_factory.mktemp("old_store") / "old.db"
    assert main(["montecarlo", "run", "--runs", "2", "--store", str(path), "--quiet", "--json"]) in (0, 1)
    assert _runs(path) == 2
    return path


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("bad_inputs")
    shutil.copyfile(DATA / "aero_angara12.csv", d / "aero_angara12.csv")
    text = DEFAULT_VEHICLE.read_text(encoding="utf-8")
    bad_vehicle = d / "bad_vehicle.toml"
    assert "thrust_sl_N = " in text
    lines = [("thrust_sl_N = -1.0" if ln.strip().startswith("thrust_sl_N =") else ln) for ln in text.splitlines()]
    bad_vehicle.write_text("\n".join(lines) + "\n", encoding="utf-8")
    not_gains = d / "not_gains.json"
    not_gains.write_text(json.dumps({"kind": "something else", "t_s": [0, 1]}), encoding="utf-8")
    bad_program = d / "bad_program.json"
    bad_program.write_text("{ this is not json", encoding="utf-8")
    return {"vehicle": str(bad_vehicle), "gains": str(not_gains), "program": str(bad_program)}


@pytest.mark.parametrize("case", ["wrong_law_gains", "not_gains", "bad_program", "bad_vehicle", "missing_vehicle",
                                  "bad_set"])
def test_montecarlo_force_rejects_bad_input_before_replacing_the_store(case, old_store, bad_files, tmp_path,
                                                                        capsys):
    store = tmp_path / "store.db"
    shutil.copyfile(old_store, store)
    before = _digest(store)
    extra, expect = {
        "wrong_law_gains": (["--controller", "pid", "--gains", str(DATA / "gains_uir_default.json")],
                            "needs a 'pid' gain schedule, got 'uir'"),
        "not_gains": (["--gains", bad_files["gains"]], "not_gains.json"),
        "bad_program": (["--program", bad_files["program"]], "bad_program.json"),
        "bad_vehicle": (["--vehicle", bad_files["vehicle"]], "engine.thrust_sl_N must be > 0"),
        "missing_vehicle": (["--vehicle", str(tmp_path / "nope.toml")], "nope.toml"),
        "bad_set": (["--set", "mass.structure_cg_m=-3"], "mass.structure_cg_m must be > 0"),
    }[case]
    rc, out, err = _cli(capsys, ["montecarlo", "run", "--runs", "4", "--store", str(store), "--force",
                                 "--quiet", *extra])
    _bad_input(rc, err, expect)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store.db"], "a file was left beside the store"
    assert _digest(store) == before, "the old store was changed"
    assert _runs(store) == 2


def test_montecarlo_force_with_good_input_still_replaces_the_store(old_store, tmp_path, capsys):
    store = tmp_path / "store.db"
    shutil.copyfile(old_store, store)
    rc, out, err = _cli(capsys, ["montecarlo", "run", "--runs", "1", "--seed", "7", "--store", str(store),
                                 "--force", "--quiet", "--json"])
    assert rc in (0, 1), err
    doc = json.loads(out)
    assert doc["summary"]["n_runs"] == 1 and doc["summary"]["campaign_seed"] == 7
    assert _runs(store) == 1


def _old_study(folder: Path) -> dict[str, bytes]:
    for sub in ("margins", "verification", "montecarlo", "design"):
        (folder / sub).mkdir(parents=True)
        (folder / sub / f"{sub}.json").write_text(json.dumps({"old": sub}), encoding="utf-8")
    (folder / "montecarlo" / "campaign_pid.sqlite").write_bytes(b"old store bytes")
    (folder / "index.html").write_text("<p>old study</p>", encoding="utf-8")
    (folder / "summary.json").write_text("{}", encoding="utf-8")
    return _tree(folder)


@pytest.mark.parametrize("case", ["bad_vehicle", "missing_vehicle", "bad_set"])
def test_study_force_with_a_bad_vehicle_deletes_nothing(case, bad_files, tmp_path, capsys):
    out = tmp_path / "S"
    before = _old_study(out)
    extra, expect = {"bad_vehicle": (["--vehicle", bad_files["vehicle"]], "engine.thrust_sl_N must be > 0"),
                     "missing_vehicle": (["--vehicle", str(tmp_path / "nope.toml")], "nope.toml"),
                     "bad_set": (["--set", "engine.thrust_sl_N=-5"], "engine.thrust_sl_N must be > 0")}[case]
    rc, _, err = _cli(capsys, ["study", "--out", str(out), "--force", "--quiet", *extra])
    _bad_input(rc, err, expect)
    assert _tree(out) == before, "the old study folder was changed"


def test_run_study_checks_every_input_before_deleting(bad_files, tmp_path):
    from launchctl.apps.study import run_study

    out = tmp_path / "S"
    before = _old_study(out)
    with pytest.raises(ConfigError, match="engine.thrust_sl_N must be > 0"):
        run_study(out, vehicle_path=bad_files["vehicle"], force=True, quiet=True)
    for kw, match in (({"mc_runs": 0}, "mc_runs must be an integer >= 1, got 0"),
                      ({"workers": 2.5}, "workers must be an integer >= 1, got 2.5"),
                      ({"seed": -1}, "seed must be an integer >= 0, got -1")):
        with pytest.raises(ConfigError, match=match):
            run_study(out, force=True, quiet=True, **kw)
    assert _tree(out) == before


def test_study_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "S"
    f.write_text("not a folder", encoding="utf-8")
    rc, _, err = _cli(capsys, ["study", "--out", str(f), "--force", "--quiet"])
    _bad_input(rc, err, "exists and is not a folder")
    assert f.read_text(encoding="utf-8") == "not a folder"
