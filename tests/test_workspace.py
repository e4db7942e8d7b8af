"""Study folders as workspaces (``--study DIR``) and the vehicle check of every input file.

The check's rule (launchctl.apps.workspace.check_made_for): a file records the hashes of the
vehicle it was made for; the design hash (the vehicle without its name, winds,
disturbances and dispersions) must be this vehicle's, else the command stops with one
line naming the file and the command that makes it again; ``--allow-vehicle-mismatch``
turns the refusal into a warning. The cheap commands are run here; the whole chain is
tests/test_readme_tour.py.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from launchctl.apps.cli import main
from launchctl.apps.workspace import check_made_for
from launchctl.errors import ConfigError
from launchctl.vehicle.config import load_vehicle, vehicle_toml

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "launchctl" / "data"
PLUS5 = ROOT / "examples" / "thrust_plus5.toml"


def _cli(capsys, argv):
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------- the hashes
def test_the_design_hash_ignores_the_environment_and_the_dispersions_only():
    base = load_vehicle()
    same = ("wind.peak_speed_mps=20.0", "disturbances.lift_fraction=0.2", "dispersions.cd0.sigma3=0.2",
            'vehicle.name="renamed"', "sensors.attitude_noise_deg=0.05", "simulation.output_rate_hz=10.0",
            "simulation.t_max_s=2000.0", "slosh.enabled=true", "flex.enabled=true")
    for s in same:
        v = load_vehicle(None, [s])
        assert v.design_hash() == base.design_hash(), s
        assert v.config_hash() != base.config_hash(), s
    differ = ("engine.thrust_sl_N=2.0e6", "mass.structure_mass_kg=40000.0", "nozzle.servo_bandwidth_rad_s=20.0",
              "sensors.attitude_latency_s=0.03", "simulation.step_s=0.005", "aero.drag_alpha_k1=1.3")
    hashes = {load_vehicle(None, [s]).design_hash() for s in differ}
    assert len(hashes) == len(differ) and base.design_hash() not in hashes


def test_check_made_for_prefers_the_design_hash_and_falls_back_on_the_configuration():
    veh = {"config_hash": "c" * 16, "design_hash": "d" * 16}
    ok = check_made_for({"config_hash": "x" * 16, "design_hash": "d" * 16}, veh, "f", "made for", "redo", False)
    assert ok is None  # a windy variant: same design
    with pytest.raises(ConfigError, match=r"^ConfigError: f was made for vehicle design configuration e{16}, not this "
                                          r"vehicle's d{16}: redo, or pass --allow-vehicle-mismatch"):
        check_made_for({"config_hash": "c" * 16, "design_hash": "e" * 16}, veh, "f", "made for", "redo", False)
    # an older file records the whole configuration only
    with pytest.raises(ConfigError, match=r"vehicle configuration x{16}, not this vehicle's c{16}"):
        check_made_for({"config_hash": "x" * 16}, veh, "f", "made for", "redo", False)
    assert check_made_for({"config_hash": "c" * 16}, veh, "f", "made for", "redo", False) is None
    assert check_made_for({}, veh, "f", "made for", "redo", False) is None  # hand-written: nothing to check
    w = check_made_for({"design_hash": "e" * 16}, veh, "f", "made for", "redo", True)
    assert w is not None and w.startswith("warning: f was made for") and "--allow-vehicle-mismatch" in w


@pytest.mark.parametrize("sets", [(), ("slosh.enabled=true", "flex.enabled=true"), ("wind.peak_speed_mps=25.0",)])
def test_vehicle_toml_round_trips_the_vehicle(tmp_path, sets):
    v = load_vehicle(None, list(sets))
    p = tmp_path / "v.toml"
    p.write_text(vehicle_toml(v, "a copy"))
    w = load_vehicle(p)
    assert w.config_hash() == v.config_hash() and w.design_hash() == v.design_hash()
    assert [d.name for d in w.dispersions] == [d.name for d in v.dispersions]  # the draws' order
    assert p.read_text().startswith("# a copy\n")


def test_vehicle_toml_of_a_vacuum_variant(tmp_path):
    v = load_vehicle(ROOT / "examples" / "vacuum.toml")
    p = tmp_path / "v.toml"
    p.write_text(vehicle_toml(v))
    assert load_vehicle(p).config_hash() == v.config_hash()


def test_shipped_files_record_the_design_hash():
    veh = load_vehicle()
    for name in ("gains_pid_default.json", "gains_uir_default.json", "pitch_program_default.json"):
        assert json.loads((DATA / name).read_text())["design_hash"] == veh.design_hash(), name


# ----------------------------------------------------------------- the check, per command
def test_builtin_files_with_another_vehicle_are_refused_by_name(tmp_path, capsys):
    """The issue's case: 5 % more thrust flew the built-in program and gains without a word."""
    cases = {
        "simulate": ["simulate", "--scenario", "gravity-turn", "--vehicle", PLUS5],
        "linearize": ["linearize", "--vehicle", PLUS5, "--times", "30"],
        "verify": ["verify", "--controller", "pid", "--vehicle", PLUS5],
        "montecarlo run": ["montecarlo", "run", "--runs", "2", "--store", tmp_path / "s.sqlite", "--vehicle", PLUS5],
    }
    for name, argv in cases.items():
        rc, out, err = _cli(capsys, argv)
        assert rc == 2, (name, rc, err)
        assert len(err.strip().splitlines()) == 1, (name, err)
        assert "the built-in pitch program was targeted on vehicle design configuration" in err, (name, err)
        assert "run `lvctl target --vehicle" in err and "--allow-vehicle-mismatch" in err, (name, err)
    assert not (tmp_path / "s.sqlite").exists()  # refused before the store was made


def test_a_gains_file_of_another_vehicle_is_refused_naming_it(tmp_path, capsys):
    doc = json.loads((DATA / "gains_pid_default.json").read_text())
    doc["design_hash"] = "0123456789abcdef"
    g = tmp_path / "g.json"
    g.write_text(json.dumps(doc))
    prog = DATA / "pitch_program_default.json"
    for argv in (["verify", "--controller", "pid", "--gains-pid", g],
                 ["simulate", "--scenario", "gravity-turn", "--gains", g],
                 ["margins", "--gains", g, "--program", prog],
                 ["target", "--gains", g, "--out", tmp_path / "p.json"],
                 ["montecarlo", "run", "--runs", "2", "--gains", g, "--store", tmp_path / "s.sqlite"]):
        rc, out, err = _cli(capsys, argv)
        flag = "--gains-pid" if "--gains-pid" in argv else "--gains"
        assert rc == 2 and f"{flag} {g} was designed for vehicle design configuration 0123456789abcdef" in err, \
            (argv[0], err)
        assert "run `lvctl design" in err, err
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "s.sqlite").exists()


def test_a_windy_variant_flies_the_shipped_files_and_the_override_warns(capsys):
    rc, out, err = _cli(capsys, ["simulate", "--scenario", "gravity-turn", "--set", "wind.peak_speed_mps=10.0",
                                 "--until", "20"])
    assert rc == 0 and "warning" not in err, err
    rc, out, err = _cli(capsys, ["simulate", "--scenario", "gravity-turn", "--vehicle", PLUS5, "--until", "20",
                                 "--allow-vehicle-mismatch"])
    assert rc == 0, err
    assert "warning: the built-in pitch program was targeted on vehicle design configuration" in err


# -------------------------------------------------------------------------- --study DIR
def test_study_inputs_come_from_the_folder_and_explicit_files_override(tmp_path, capsys):
    s = tmp_path / "s"
    s.mkdir()
    shutil.copy(DATA / "pitch_program_default.json", s / "pitch_program.json")
    rc, out, err = _cli(capsys, ["linearize", "--study", s, "--times", "30,60", "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["out"] == str(s / "linear_path.npz") and (s / "linear_path.npz").is_file()
    # a second run does not replace it without --force
    rc, out, err = _cli(capsys, ["linearize", "--study", s, "--times", "30"])
    assert rc == 2 and "linear_path.npz exists; pass --force" in err, err
    # an explicit --out wins over the folder
    rc, out, err = _cli(capsys, ["linearize", "--study", s, "--times", "30", "--out", tmp_path / "mine.npz"])
    assert rc == 0 and (tmp_path / "mine.npz").is_file()


def test_a_missing_study_input_names_the_command_that_makes_it(tmp_path, capsys):
    s = tmp_path / "s"
    s.mkdir()
    for argv, msg in ((["linearize", "--study", s], f"--study {s} has no pitch_program.json: make it with "
                                                    f"`lvctl target --study {s}`"),
                      (["margins", "--study", s], f"--study {s} has no gains_pid.json: make it with "
                                                  f"`lvctl design --study {s}`"),
                      (["montecarlo", "report", "--study", s, "--controller", "uir"],
                       f"--study {s} has no montecarlo/campaign_uir.sqlite: make it with `lvctl montecarlo run "
                       f"--study {s} --controller uir --runs N`"),
                      (["verify", "--study", tmp_path / "nope"], "does not exist: make it with `lvctl study")):
        rc, out, err = _cli(capsys, argv)
        assert rc == 2 and msg in err, (argv, err)


def test_commands_need_an_output_or_a_study(capsys):
    for argv, msg in ((["target"], "lvctl target needs --out (or --study DIR)"),
                      (["margins"], "lvctl margins needs --gains (or --study DIR)"),
                      (["montecarlo", "replay", "--run", "0"],
                       "lvctl montecarlo replay needs the campaign store FILE (or --study DIR)")):
        rc, out, err = _cli(capsys, argv)
        assert rc == 2 and msg in err, (argv, err)


def test_controller_and_gains_must_agree(capsys):
    rc, out, err = _cli(capsys, ["margins", "--gains", DATA / "gains_pid_default.json", "--controller", "uir"])
    assert rc == 2 and "--controller uir does not match --gains" in err, err


def test_the_study_vehicle_file_is_the_default_vehicle(tmp_path, capsys):
    s = tmp_path / "s"
    s.mkdir()
    shutil.copy(PLUS5, s / "vehicle.toml")
    shutil.copy(DATA / "pitch_program_default.json", s / "pitch_program.json")
    # the built-in program was made for the built-in vehicle: refused with the folder's vehicle
    rc, out, err = _cli(capsys, ["linearize", "--study", s, "--times", "30"])
    assert rc == 2 and f"{s / 'pitch_program.json'} (from --study {s}) was targeted on vehicle design " \
                       "configuration" in err, err
    assert f"lvctl target --study {s}" in err
