"""The exit status of every ``lvctl`` command (docs/cli.md, "Exit status"):

0 every requirement met (or no verdict and done), 1 a requirement failed with the output
complete, 2 bad input or a run that could not be done, 130 Ctrl-C. Each failure case checks
that stdout names the failed requirement with its measured value, its limit and the
requirement set that applied (``FAIL alpha: 8.219 deg > 2 deg (nominal set)``).

Every case is called in-process through :func:`launchctl.apps.cli.main` with the smallest run
that exists (one linear slice, ``--controller pid``, one Monte Carlo run on one worker).
The failures are honest: a vehicle variant written to ``tmp_path`` (a copy of the
built-in ``angara12.toml`` with a changed value) or a stricter requirements file.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
from pathlib import Path

import pytest
from cli_run import run_cli as _cli

from launchctl.apps.cli import main
from launchctl.vehicle.config import DEFAULT_VEHICLE

DATA = DEFAULT_VEHICLE.parent
GAINS_PID = str(DATA / "gains_pid_default.json")
NUM = r"[-+]?\d[\d.e+-]*"


def _vehicle(folder: Path, name: str, replace: dict[str, str], drop: tuple[str, ...] = ()) -> str:
    """A copy of the built-in vehicle with the lines ``key = ...`` replaced (or dropped)."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(DATA / "aero_angara12.csv", folder / "aero_angara12.csv")
    lines = []
    hit = set()
    for ln in DEFAULT_VEHICLE.read_text(encoding="utf-8").splitlines():
        key = ln.split("=")[0].strip()
        if key in drop:
            hit.add(key)
            continue
        if key in replace and key not in hit:
            hit.add(key)
            ln = f"{key} = {replace[key]}"
        lines.append(ln)
    assert hit == set(replace) | set(drop), hit
    p = folder / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(p)




def _bad_input(rc: int, out: str, err: str, contains: str) -> None:
    assert rc == 2, (rc, out[-500:], err)
    assert contains in err and err.strip().count("\n") == 0 and "Traceback" not in err, err


def _write_json(folder: Path, name: str, doc: dict) -> str:
    p = folder / name
    p.write_text(json.dumps(doc), encoding="utf-8")
    return str(p)


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("exit_codes")


@pytest.fixture(scope="module")
def windy(work) -> str:
    """A steady 40 m/s crosswind at 11 km in the vehicle's [wind] (the verification flies it)."""
    return _vehicle(work / "windy", "windy.toml", {"peak_speed_mps": "40.0", "azimuth_rad": "1.5707963"})


@pytest.fixture(scope="module")
def gale(work) -> str:
    """A steady 60 m/s crosswind, not dispersed (its dispersion rows removed: every run flies it)."""
    return _vehicle(work / "gale", "gale.toml", {"peak_speed_mps": "60.0", "azimuth_rad": "1.5707963"},
                    drop=("wind_peak", "wind_azimuth"))


@pytest.fixture(scope="module")
def path_npz(work) -> str:
    """One linear slice at max q (83 s), through ``lvctl linearize``."""
    p = work / "path.npz"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["linearize", "--times", "83", "--out", str(p)]) == 0
    return str(p)


@pytest.fixture(scope="module")
def strict_margins(work) -> str:
    """Margin requirements with a 60 deg phase margin (the default: 30 deg)."""
    return _write_json(work, "strict.json", {"phase_margin_min_deg": 60.0})


def _campaign(work: Path, name: str, vehicle: str | None) -> tuple[str, int, str]:
    store = work / f"{name}.db"
    buf = io.StringIO()
    argv = ["montecarlo", "run", "--runs", "1", "--workers", "1", "--seed", "11", "--store", str(store), "--quiet"]
    with contextlib.redirect_stdout(buf):
        rc = main(argv + (["--vehicle", vehicle] if vehicle else []))
    return str(store), rc, buf.getvalue()


@pytest.fixture(scope="module")
def good_campaign(work):
    """One dispersed run of the built-in vehicle (seed 11, run 0: meets the dispersed set)."""
    return _campaign(work, "good", None)


@pytest.fixture(scope="module")
def gale_campaign(work, gale):
    """One dispersed run in the 60 m/s crosswind of ``gale``."""
    return _campaign(work, "gale", gale)


# ------------------------------------------------------------------------------ all commands
def test_no_command_and_no_action_are_usage_errors(capsys):
    rc, out, _ = _cli(capsys, [])
    assert rc == 2 and "usage: lvctl" in out
    rc, _, err = _cli(capsys, ["montecarlo"])
    assert rc == 2 and "montecarlo needs an action" in err
    rc, _, err = _cli(capsys, ["simulate", "--bogus"])
    assert rc == 2 and "unrecognized arguments" in err


def test_ctrl_c_is_130_and_an_internal_error_is_2(capsys, monkeypatch):
    """A KeyboardInterrupt in any command exits 130 with one line; an unexpected exception (a
    bug) exits 2, not 1 (which means "a requirement failed"), with one line saying "internal
    error"; ``--debug`` adds its traceback."""
    import launchctl.apps.cli

    def interrupted(a):
        raise KeyboardInterrupt

    monkeypatch.setattr(launchctl.apps.cli, "_cmd_simulate", interrupted)
    rc, _, err = _cli(capsys, ["simulate", "--until", "1"])
    assert rc == 130 and "interrupted (Ctrl-C)" in err and err.count("\n") == 1

    def broken(a):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(launchctl.apps.cli, "_cmd_simulate", broken)
    rc, _, err = _cli(capsys, ["simulate", "--until", "1"])
    assert rc == 2 and "Traceback" not in err and err.count("\n") == 1
    assert "internal error (ZeroDivisionError: boom)" in err and "--debug" in err
    rc, _, err = _cli(capsys, ["--debug", "simulate", "--until", "1"])
    assert rc == 2 and "Traceback" in err and "internal error (ZeroDivisionError: boom)" in err.strip().splitlines()[-1]


# ------------------------------------------------------------------------------ simulate
def test_simulate_reaching_the_stop_is_0(capsys):
    rc, out, _ = _cli(capsys, ["simulate", "--until", "5"])
    assert rc == 0 and re.search(r"^status\s+done$", out, re.M) and "FAIL" not in out


def test_simulate_a_flight_that_ends_early_is_1(capsys):
    """The vertical scenario has no controller: tilted 5 deg, the unstable vehicle falls over
    and hits the ground at 48.7 s, before the requested stop at 100 s."""
    rc, out, _ = _cli(capsys, ["simulate", "--euler0-deg", "0,5,0", "--until", "100"])
    assert rc == 1
    assert re.search(r"^status\s+impact$", out, re.M)  # the metrics are printed in full
    assert re.search(rf"^FAIL completed: status impact \(ground impact at t = {NUM} s\), required: reach 100 "
                     r"\(--until 100\)$", out, re.M), out


def test_simulate_bad_input_is_2(capsys):
    _bad_input(*_cli(capsys, ["simulate", "--until", "-1"]), "until must be a time > 0 s")


# ------------------------------------------------------------------------------ target
def test_target_reached_is_0(capsys, tmp_path):
    """A target the default program's start (kick 1.5 deg, no bias) already flies to: a
    dozen flights of targeting."""
    out_file = tmp_path / "program.json"
    rc, out, _ = _cli(capsys, ["target", "--altitude-km", "155.67", "--fpa-deg", "30.588", "--out", str(out_file)])
    assert rc == 0 and out_file.exists()
    assert "PASS: burnout within 1 km and 0.2 deg of the target (155.67 km, 30.588 deg)" in out


def test_target_out_of_reach_is_2(capsys, tmp_path):
    """A first stage whose sea-level thrust (1 MN) is below its weight (1.65 MN) never leaves
    the pad: no program reaches the target, none is written (the target has no exit 1: a
    solve either meets the tolerance or raises)."""
    weak = _vehicle(tmp_path, "weak.toml", {"thrust_sl_N": "1000000.0"})
    out_file = tmp_path / "program.json"
    _bad_input(*_cli(capsys, ["target", "--vehicle", weak, "--out", str(out_file)]), "is out of reach")
    assert not out_file.exists()
    out_file.write_text("{}")
    _bad_input(*_cli(capsys, ["target", "--out", str(out_file)]), "pass --force")


# ------------------------------------------------------------------------------ linearize
def test_linearize_is_0_and_bad_times_are_2(capsys, path_npz):
    assert Path(path_npz).stat().st_size > 0  # the fixture's `lvctl linearize` exited 0
    rc, out, _ = _cli(capsys, ["linearize", "--times", "83", "--json"])
    assert rc == 0 and len(json.loads(out)["slices"]) == 1
    _bad_input(*_cli(capsys, ["linearize", "--times", "5,-1"]), "--times must be finite times >= 0 s")


# ------------------------------------------------------------------------------ design
def test_design_meeting_the_requirements_is_0(capsys, path_npz, tmp_path):
    g = tmp_path / "gains.json"
    rc, out, _ = _cli(capsys, ["design", "--controller", "pid", "--out", str(g), "--path", path_npz])
    assert rc == 0 and g.exists()
    assert "PASS: every flown-loop requirement met at every slice and break point (default margin requirements)" in out


def test_design_failing_a_requirement_is_1(capsys, path_npz, strict_margins, tmp_path):
    """A 60 deg phase margin is out of reach of the PID rule at max q: the design is written
    and its flown loop fails it (theta_meas about 40 deg)."""
    g = tmp_path / "gains.json"
    rc, out, _ = _cli(capsys, ["design", "--controller", "pid", "--out", str(g), "--path", path_npz,
                               "--requirements", strict_margins])
    assert rc == 1 and json.loads(g.read_text())["all_pass"] is False
    assert re.search(rf"^FAIL phase_margin at theta_meas: {NUM} deg < 60 deg at t = 83.0 s "
                     rf"\(requirements file {re.escape(strict_margins)}\)$", out, re.M), out


def test_design_bad_input_is_2(capsys, path_npz, tmp_path):
    req = _write_json(tmp_path, "ms.json", {"delay_margin_min_s": 100})
    _bad_input(*_cli(capsys, ["design", "--controller", "pid", "--out", str(tmp_path / "g.json"), "--path", path_npz,
                              "--requirements", req]), "delay_margin_min_s must be in s")
    assert not (tmp_path / "g.json").exists()


def test_design_both_names_each_laws_failures(path_npz, strict_margins):
    """`lvctl design --controller both` (minutes: not flown here) prints the failures of its
    joint design through :func:`launchctl.verify.verification.joint_design_failures`: on the flown loop of the
    shipped PID schedule against the 60 deg phase margin file, one line per break point, tagged
    with the law."""
    from types import SimpleNamespace

    from launchctl.design.flown import FlownLoopConfig, analyse_flown
    from launchctl.design.requirements import MarginRequirements
    from launchctl.flight.control import load_gains
    from launchctl.linear.linearize import LinearPath
    from launchctl.vehicle.config import load_vehicle
    from launchctl.verify.verification import joint_design_failures, margin_set_label

    req = MarginRequirements.load(strict_margins)
    fa = analyse_flown(LinearPath.load(path_npz), load_gains(GAINS_PID), req,
                       FlownLoopConfig.from_vehicle(load_vehicle()), mimo=False)
    d = SimpleNamespace(flown={"pid": fa}, separation_ok=lambda: True)
    lines = joint_design_failures(d, margin_set_label(req, strict_margins))
    assert len(lines) >= 3 and all(ln.startswith("FAIL phase_margin at ") and ln.endswith(
        f"(requirements file {strict_margins}) [PID]") for ln in lines), lines
    assert any(re.match(rf"FAIL phase_margin at xi_cmd: {NUM} deg < 60 deg at t = 83.0 s ", ln) for ln in lines)


# ------------------------------------------------------------------------------ margins
def test_margins_met_is_0(capsys, path_npz):
    rc, out, _ = _cli(capsys, ["margins", "--gains", GAINS_PID, "--path", path_npz, "--view", "flown"])
    assert rc == 0 and "FAIL" not in out
    assert ("PASS: every requirement of the loop that flies met at every slice and break point "
            "(default margin requirements)") in out


def test_margins_failing_a_requirement_is_1(capsys, path_npz, strict_margins):
    """The shipped PID schedule has a 54.7 deg phase margin at the pitch nozzle command at
    max q: below the file's 60 deg."""
    rc, out, _ = _cli(capsys, ["margins", "--gains", GAINS_PID, "--path", path_npz, "--view", "flown",
                               "--requirements", strict_margins])
    assert rc == 1
    m = re.search(rf"^FAIL phase_margin at xi_cmd: ({NUM}) deg < 60 deg at t = 83.0 s "
                  rf"\(requirements file {re.escape(strict_margins)}\)$", out, re.M)
    assert m and 50 < float(m.group(1)) < 60, out
    rc, out, _ = _cli(capsys, ["margins", "--gains", GAINS_PID, "--path", path_npz, "--view", "flown", "--json",
                               "--requirements", strict_margins])
    doc = json.loads(out)
    assert rc == 1 and doc["all_pass"] is False and any("phase_margin at xi_cmd" in s for s in doc["failed_requirements"])


def test_margins_bad_input_is_2(capsys, path_npz):
    _bad_input(*_cli(capsys, ["margins", "--gains", GAINS_PID, "--path", path_npz, "--points", "xi_cmd,bogus"]),
               "unknown break point 'bogus'")


# ------------------------------------------------------------------------------ verify
def test_verify_passing_is_0(capsys):
    rc, out, _ = _cli(capsys, ["verify", "--controller", "pid"])
    assert rc == 0 and "FAIL" not in out
    assert out.startswith("requirement set: nominal (") and "alpha <= 2 deg" in out
    assert "VERIFICATION PASSED: every requirement of the nominal set met in all 2 runs" in out


def test_verify_failing_a_requirement_is_1(capsys, windy):
    """A 40 m/s crosswind gives about 8 deg of alpha and 57 kN of lift at max q: above the
    nominal (still-air) set's 2 deg and 5 kN (within the dispersed set's 10 deg, 150 kN)."""
    rc, out, _ = _cli(capsys, ["verify", "--controller", "pid", "--vehicle", windy])
    assert rc == 1
    for fb in ("estimated", "truth"):
        m = re.search(rf"^FAIL alpha: ({NUM}) deg > 2 deg \(nominal set\) \[pid/{fb}\]$", out, re.M)
        assert m and 2 < float(m.group(1)) < 10, out
        m = re.search(rf"^FAIL lift: ({NUM}) kN > 5 kN \(nominal set\) \[pid/{fb}\]$", out, re.M)
        assert m and 5 < float(m.group(1)) < 150, out
    assert "VERIFICATION FAILED: 2 of 2 runs fail a requirement of the nominal set" in out
    assert "dispersed set (alpha <= 10 deg, lift <= 150 kN)" in out


def test_verify_bad_input_is_2(capsys, tmp_path):
    _bad_input(*_cli(capsys, ["verify", "--vehicle", str(tmp_path / "missing.toml")]), "missing.toml")


# ------------------------------------------------------------------------------ study
def _cheap_study(monkeypatch):
    """The full study takes minutes (targeting, design, margins, four verification flights,
    two campaigns): ``run_study`` is replaced by one whose summary holds only step 5, its
    verification (one truth-feedback PID flight, built as run_study builds it), and the
    study's verdicts; the CLI's exit status and the printed summary are the real ones."""
    import launchctl.apps.study as S
    from launchctl.vehicle.config import load_vehicle
    from launchctl.verify.verification import VerificationReport, verify_run

    def run_study(out_dir, *, vehicle_path=None, **_kw):
        veh = load_vehicle(vehicle_path)
        vrep = VerificationReport()
        vrep.runs.append(verify_run("pid", vehicle=veh, feedback="truth"))
        s = {"vehicle": veh.name, "config_hash": veh.config_hash(), "seed": 1, "total_s": 0.0,
             "verification": S.verification_entries(vrep, veh),
             "verification_requirements": S.verification_set(vrep.requirements, veh)}
        s["verdicts"] = S.study_verdicts(s)
        s["all_pass"] = all(v["passed"] for v in s["verdicts"])
        return s

    monkeypatch.setattr(S, "run_study", run_study)


def test_study_passing_is_0(capsys, monkeypatch, tmp_path):
    _cheap_study(monkeypatch)
    rc, out, _ = _cli(capsys, ["study", "--out", str(tmp_path / "s"), "--quiet"])
    assert rc == 0 and "STUDY PASSED: all 1 verdicts pass" in out and "(nominal set)" in out


def test_study_failing_a_verdict_is_1(capsys, monkeypatch, tmp_path, windy):
    """The 40 m/s crosswind vehicle: the verification flight fails the nominal set's alpha
    (2 deg) and lift (5 kN) limits."""
    _cheap_study(monkeypatch)
    rc, out, _ = _cli(capsys, ["study", "--out", str(tmp_path / "s"), "--vehicle", windy, "--quiet"])
    assert rc == 1
    assert re.search(rf"^    FAIL alpha: {NUM} deg > 2 deg \(nominal set\)$", out, re.M), out
    assert re.search(rf"^    FAIL lift: {NUM} kN > 5 kN \(nominal set\)$", out, re.M), out
    assert "STUDY FAILED: 1 of 1 verdicts fail: verify pid/truth" in out


def test_study_bad_input_is_2(capsys, tmp_path):
    _bad_input(*_cli(capsys, ["study", "--out", str(tmp_path / "s"), "--mc-runs", "0"]), "--mc-runs must be in")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("x")
    _bad_input(*_cli(capsys, ["study", "--out", str(tmp_path / "full")]), "is not empty")


# ------------------------------------------------------------------------------ montecarlo run
def test_montecarlo_run_passing_is_0(good_campaign):
    _, rc, out = good_campaign
    assert rc == 0 and "FAIL" not in out
    assert "requirement set: dispersed (" in out and "alpha <= 10 deg" in out
    assert "VERDICT: every requirement met in all 1 runs" in out and "dispersed set)" in out


def test_montecarlo_run_failing_is_1(gale_campaign):
    """A 60 m/s steady crosswind: alpha about 12 deg, above the dispersed set's 10 deg."""
    _, rc, out = gale_campaign
    assert rc == 1
    m = re.search(rf"^FAIL alpha: ({NUM}) deg > 10 deg in run 0 \(dispersed set\)$", out, re.M)
    assert m and float(m.group(1)) > 10, out
    assert "VERDICT: 0 of 1 runs meet every requirement of the dispersed set" in out


def test_montecarlo_run_bad_input_is_2(capsys, tmp_path):
    _bad_input(*_cli(capsys, ["montecarlo", "run", "--runs", "0", "--store", str(tmp_path / "s.db")]),
               "--runs must be in [1, 1000000], got 0")


# ------------------------------------------------------------------------------ montecarlo report
def test_montecarlo_report_passing_is_0(capsys, good_campaign, tmp_path):
    rc, out, _ = _cli(capsys, ["montecarlo", "report", good_campaign[0], "--out", str(tmp_path / "r")])
    assert rc == 0 and "PASS: every requirement met (dispersed set)" in out and "FAIL" not in out


def test_montecarlo_report_failing_is_1(capsys, gale_campaign, tmp_path):
    """The 60 m/s crosswind run (alpha above 10 deg): the report is written, the verdict fails."""
    rc, out, _ = _cli(capsys, ["montecarlo", "report", gale_campaign[0], "--out", str(tmp_path / "r")])
    assert rc == 1 and (tmp_path / "r" / "mc_report.html").exists()
    assert re.search(rf"^FAIL alpha: {NUM} deg > 10 deg in run 0 \(dispersed set\)$", out, re.M), out
    doc = json.loads((tmp_path / "r" / "mc_report.json").read_text())
    assert doc["failures"]["set"] == "dispersed" and doc["failures"]["n_failed"] == 1


def test_montecarlo_report_bad_input_is_2(capsys, tmp_path):
    _bad_input(*_cli(capsys, ["montecarlo", "report", str(tmp_path / "missing.db"), "--out", str(tmp_path / "r")]),
               "does not exist")


# ------------------------------------------------------------------------------ montecarlo replay
def test_montecarlo_replay_passing_is_0(capsys, good_campaign):
    rc, out, _ = _cli(capsys, ["montecarlo", "replay", good_campaign[0], "--run", "0"])
    assert rc == 0 and "IDENTICAL" in out and "PASS: every requirement met (dispersed set)" in out


def test_montecarlo_replay_of_a_failing_run_is_1(capsys, gale_campaign):
    """The 60 m/s crosswind run replays bit for bit, and is still a flight above 10 deg of alpha."""
    rc, out, _ = _cli(capsys, ["montecarlo", "replay", gale_campaign[0], "--run", "0"])
    assert rc == 1 and "IDENTICAL" in out
    assert re.search(rf"^  FAIL alpha: {NUM} deg > 10 deg in run 0 \(dispersed set\)$", out, re.M), out


def test_montecarlo_replay_bad_input_is_2(capsys, good_campaign):
    _bad_input(*_cli(capsys, ["montecarlo", "replay", good_campaign[0], "--run", "5"]), "run 5 is not in the store")
