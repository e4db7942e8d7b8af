"""One requirements file for every command (issue 15): ``--requirements FILE`` on design,
margins, verify and montecarlo run, each taking its own table."""

from __future__ import annotations

import json
import tomllib

import pytest
from cli_run import run_cli

from launchctl.apps.requirements import DEFAULT_REQUIREMENTS, load_requirements, requirements_toml
from launchctl.design.requirements import MarginRequirements
from launchctl.errors import ConfigError
from launchctl.verify.verification import VerificationRequirements


def test_the_shipped_file_is_the_built_in_sets():
    """``launchctl/data/requirements/requirements.toml`` equals the built-in sets (the
    dataclasses' defaults and :meth:`VerificationRequirements.dispersed`), key for key."""
    s = load_requirements(DEFAULT_REQUIREMENTS)
    assert s.margins == MarginRequirements()
    assert s.nominal == VerificationRequirements()
    assert s.dispersed == VerificationRequirements.dispersed()
    assert DEFAULT_REQUIREMENTS.read_text() == requirements_toml()
    doc = tomllib.loads(DEFAULT_REQUIREMENTS.read_text())
    assert set(doc) == {"margins", "verification"} and set(doc["verification"]) == {"nominal", "dispersed"}


def test_a_partial_file_keeps_the_other_defaults(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text("[margins]\ngain_margin_min_dB = 8.0\n[verification.dispersed]\nmax_alpha_deg = 7.5\n")
    s = load_requirements(f)
    assert s.margins.gain_margin_min_dB == 8.0 and s.margins.phase_margin_min_deg == 30.0
    assert s.nominal == VerificationRequirements()
    assert s.dispersed.max_alpha_deg == 7.5 and s.dispersed.max_lift_N == 150_000.0
    assert s.source == str(f)


@pytest.mark.parametrize("text, fragment", [
    ("[margin]\n", "[margin] is not a known table"),
    ("[verification.wind]\n", "[verification.wind] is not a known table"),
    ("[margins]\ngain_margin_dB = 6\n", "requirements.gain_margin_dB is not a known key"),
    ("[margins]\ngain_margin_min_dB = 60\n", "must be in dB (<= 40)"),
    ("[verification.nominal]\nmax_alpha_deg = -1\n", "verification.nominal.max_alpha_deg must be > 0"),
    ("[verification.dispersed]\nmax_lift = 1\n", "verification.dispersed.max_lift is not a known key"),
    ("[margins\n", "is not valid TOML"),
])
def test_bad_files_are_one_line_naming_the_file_and_key(tmp_path, text, fragment):
    f = tmp_path / "r.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_requirements(f)
    msg = str(ei.value)
    assert fragment in msg and str(f) in msg and "\n" not in msg, msg


def test_a_margin_json_file_is_still_read(tmp_path):
    f = tmp_path / "r.json"
    f.write_text(json.dumps({"gain_margin_min_dB": 7.0}))
    assert load_requirements(f).margins.gain_margin_min_dB == 7.0


def test_verify_fails_on_the_files_nominal_set_and_names_it(tmp_path, capsys):
    """A tight nominal set (attitude error <= 0.001 deg) fails the shipped design's flight:
    exit 1, the FAIL line names the requirement, its value, its limit and the file."""
    f = tmp_path / "tight.toml"
    f.write_text("[verification.nominal]\nmax_angle_error_deg = 0.001\n")
    rc, out, err = run_cli(capsys, ["verify", "--controller", "pid", "--requirements", str(f), "--json"])
    assert rc == 1, err
    doc = json.loads(out)
    assert doc["requirements"]["max_angle_error_deg"] == 0.001 and doc["requirement_set"] == "custom"
    bad = doc["failed_requirements"]
    assert bad and all(f"custom set of requirements file {f}" in b for b in bad), bad
    assert any(b.startswith("FAIL attitude_error_max: ") and "deg > 0.001 deg" in b for b in bad), bad


def test_montecarlo_flies_the_files_dispersed_set(tmp_path, capsys):
    f = tmp_path / "r.toml"
    f.write_text("[verification.dispersed]\nmax_alpha_deg = 0.01\n")  # tighter than any windy flight
    rc, out, err = run_cli(capsys, ["montecarlo", "run", "--runs", "1", "--store", str(tmp_path / "s.db"),
                                    "--requirements", str(f), "--quiet", "--json"])
    assert rc == 1, err
    doc = json.loads(out)
    assert any("alpha" in line for line in doc["failed_requirements"]), doc["failed_requirements"]
    from launchctl.campaign import CampaignStore

    with CampaignStore.open(tmp_path / "s.db") as st:
        assert st.config["requirements"]["max_alpha_deg"] == 0.01


def test_a_bad_requirements_file_is_refused_before_computing(tmp_path, capsys, monkeypatch):
    import launchctl.linear.linearize as lin

    monkeypatch.setattr(lin, "linearize_path", lambda *a, **k: (_ for _ in ()).throw(AssertionError("computed")))
    f = tmp_path / "r.toml"
    f.write_text("[margins]\nphase_margin_min_deg = 1.0\n")
    gains = str(DEFAULT_REQUIREMENTS.parents[1] / "gains_pid_default.json")
    for argv in (["design", "--controller", "pid", "--out", str(tmp_path / "g.json")], ["margins", "--gains", gains],
                 ["verify", "--controller", "pid"]):
        rc, _, err = run_cli(capsys, [*argv, "--requirements", str(f)])
        assert rc == 2 and err.count("\n") == 1 and "requirements.phase_margin_min_deg" in err, (argv, err)
