"""The study folder is built beside its target and swapped in whole (issue 18).

``run_study`` runs its steps into a sibling folder and exchanges it with the target when
every step is done. These tests replace the steps (``_build_study``) by stand-ins that
write part of a study and then fail, or write a small one, so that the folder logic is
checked in seconds; the whole study is the README's main job (``make demo``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import launchctl.apps.study as S
from launchctl.errors import ConfigError


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(q.relative_to(folder)): q.read_bytes() for q in sorted(folder.rglob("*")) if q.is_file()}


@pytest.fixture
def old_study(tmp_path):
    out = tmp_path / "study"
    (out / "margins").mkdir(parents=True)
    (out / "margins" / "margin_report.html").write_text("old report")
    (out / "summary.json").write_text('{"old": true}')
    (out / "montecarlo").mkdir()
    (out / "montecarlo" / "campaign_pid.sqlite").write_bytes(b"old store")
    (out / "my_notes.txt").write_text("the reviewer's notes")
    return out


def test_a_study_that_fails_part_way_leaves_the_old_folder(old_study, monkeypatch):
    def failing(out, *a, **k):
        (out / "margins").mkdir()
        (out / "margins" / "margin_report.html").write_text("new report")
        (out / "summary.json").write_text('{"new": true}')
        raise ConfigError("step 5 failed")  # e.g. a full disk, or Ctrl-C (KeyboardInterrupt) here

    before = _snapshot(old_study)
    monkeypatch.setattr(S, "_build_study", failing)
    with pytest.raises(ConfigError, match="step 5 failed"):
        S.run_study(old_study, force=True, mc_runs=2, quiet=True)
    assert _snapshot(old_study) == before
    assert sorted(q.name for q in old_study.parent.iterdir()) == ["study"]  # no leftover sibling
    monkeypatch.setattr(S, "_build_study", lambda out, *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        S.run_study(old_study, force=True, mc_runs=2, quiet=True)
    assert _snapshot(old_study) == before


def test_a_finished_study_replaces_its_entries_and_keeps_other_files(old_study, monkeypatch):
    def small(out, *a, **k):
        (out / "margins").mkdir()
        (out / "margins" / "margin_report.html").write_text("new report")
        (out / "summary.json").write_text('{"new": true}')
        return {"new": True}

    monkeypatch.setattr(S, "_build_study", small)
    assert S.run_study(old_study, force=True, mc_runs=2, quiet=True) == {"new": True}
    snap = _snapshot(old_study)
    # the study writes the vehicle and requirements it used (a workspace for --study DIR)
    assert snap.pop("vehicle.toml").startswith(b"# The vehicle of this study")
    assert snap.pop("requirements.toml").startswith(b"# launchctl requirements file")
    assert snap == {"margins/margin_report.html": b"new report", "summary.json": b'{"new": true}',
                    "my_notes.txt": b"the reviewer's notes"}  # the old montecarlo/ is gone
    assert sorted(q.name for q in old_study.parent.iterdir()) == ["study"]


def test_a_new_study_folder_and_its_parents_are_created(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "_build_study", lambda out, *a, **k: (out / "summary.json").write_text("{}") and {})
    S.run_study(tmp_path / "a" / "b" / "study", mc_runs=2, quiet=True)
    assert (tmp_path / "a" / "b" / "study" / "summary.json").read_text() == "{}"


def test_relative_paths():
    assert S._relative(Path("/x/s"), "/x/s/montecarlo/c.sqlite") == "montecarlo/c.sqlite"
    assert S._relative(Path("/x/s"), "/elsewhere/v.toml") == "/elsewhere/v.toml"
    assert S._relative(Path("/x/s"), None) is None


@pytest.mark.slow  # about 3 minutes: a whole study with 2-run campaigns (`make test-slow`)
def test_a_copied_study_replays_bit_for_bit(tmp_path, monkeypatch, capsys):
    """Issue 15: a study copied to another folder (the original deleted) replays a Monte
    Carlo run bit for bit, and every path its summary records is there in the copy."""
    import json
    import shutil

    from cli_run import run_cli

    rc, _, err = run_cli(capsys, ["study", "--out", str(tmp_path / "s"), "--mc-runs", "2", "--quiet"])
    assert rc == 0, err
    shutil.copytree(tmp_path / "s", tmp_path / "moved")
    shutil.rmtree(tmp_path / "s")
    monkeypatch.chdir(tmp_path / "moved")
    summary = json.loads(Path("summary.json").read_text())
    for r in summary["verification"].values():
        assert Path(r["rrd"]).is_file(), r["rrd"]  # relative to the study folder
    for law, m in summary["montecarlo"].items():
        assert Path(m["store"]).is_file() and Path(m["report"]).is_file()
        rc, out, err = run_cli(capsys, ["montecarlo", "replay", m["store"], "--run", "1"])
        assert rc in (0, 1) and "IDENTICAL to the stored run" in out, (law, out, err)
    html = Path(summary["montecarlo"]["pid"]["report"]).read_text()
    assert "lvctl montecarlo replay montecarlo/campaign_pid.sqlite --run" in html
    assert str(tmp_path / "s") not in html


def test_the_study_takes_a_requirements_file(tmp_path, monkeypatch, capsys):
    """``lvctl study --requirements FILE`` hands the file's three sets to the study's steps
    (here a stand-in records them); a bad file is refused before the folder is touched."""
    from cli_run import run_cli

    seen = {}

    def record(out, veh, vehicle_path, mc_runs, workers, seed, quiet, vehicle_set, reqs=None, **kw):
        seen["reqs"] = reqs
        (out / "summary.json").write_text("{}")
        return {"all_pass": True, "verdicts": []}

    monkeypatch.setattr(S, "_build_study", record)
    monkeypatch.setattr(S, "print_summary", lambda s: None)
    f = tmp_path / "r.toml"
    f.write_text("[margins]\ngain_margin_min_dB = 7.0\n[verification.nominal]\nmax_alpha_deg = 1.5\n"
                 "[verification.dispersed]\nmax_lift_N = 120000.0\n")
    rc, _, err = run_cli(capsys, ["study", "--out", str(tmp_path / "s"), "--requirements", str(f), "--quiet"])
    assert rc == 0, err
    r = seen["reqs"]
    assert (r.margins.gain_margin_min_dB, r.nominal.max_alpha_deg, r.dispersed.max_lift_N) == (7.0, 1.5, 120000.0)
    assert r.source == str(f)
    before = _snapshot(tmp_path / "s")
    f.write_text("[margins]\ngain_margin_min_dB = 70\n")
    rc, _, err = run_cli(capsys, ["study", "--out", str(tmp_path / "s"), "--force", "--requirements", str(f)])
    assert rc == 2 and err.count("\n") == 1 and "gain_margin_min_dB must be in dB" in err, err
    assert _snapshot(tmp_path / "s") == before


def test_the_folders_own_vehicle_and_requirements_are_the_studys(tmp_path, monkeypatch):
    """A workspace: the folder's vehicle.toml and requirements.toml are used when none is given,
    and a file the user put there is kept as it is; a study writes the ones it used otherwise."""
    from launchctl.vehicle.config import load_vehicle

    seen = {}

    def record(out, veh, vehicle_path, mc_runs, workers, seed, quiet, vehicle_set, reqs=None, **kw):
        seen.update(veh=veh, reqs=reqs, label=kw.get("vehicle_label"))
        (out / "summary.json").write_text("{}")
        return {}

    monkeypatch.setattr(S, "_build_study", record)
    s = tmp_path / "s"
    s.mkdir()
    mine = '# my vehicle\nbase = "builtin:angara12"\n[engine]\nthrust_sl_N = 2.0e6\n'
    (s / "vehicle.toml").write_text(mine)
    (s / "requirements.toml").write_text("[verification.nominal]\nmax_alpha_deg = 1.5\n")
    S.run_study(s, mc_runs=2, quiet=True)  # a folder holding only its inputs needs no --force
    assert seen["veh"].engine.thrust_sl_N == 2.0e6 and seen["label"] == "vehicle.toml"
    assert seen["reqs"].nominal.max_alpha_deg == 1.5
    assert (s / "vehicle.toml").read_text() == mine  # the user's file, untouched
    # a new folder: the study writes the vehicle it flew (the --set items applied)
    t = tmp_path / "t"
    S.run_study(t, mc_runs=2, quiet=True, vehicle_set=("engine.thrust_sl_N=1.95e6",))
    assert load_vehicle(t / "vehicle.toml").config_hash() == seen["veh"].config_hash()
    assert load_vehicle(t / "vehicle.toml").engine.thrust_sl_N == 1.95e6
    # a study's own vehicle.toml is rewritten with new --set items; a user's is not
    S.run_study(t, mc_runs=2, quiet=True, force=True, vehicle_set=("engine.thrust_sl_N=1.96e6",))
    assert load_vehicle(t / "vehicle.toml").engine.thrust_sl_N == 1.96e6
    S.run_study(s, mc_runs=2, quiet=True, force=True, vehicle_set=("engine.thrust_sl_N=1.96e6",))
    assert seen["veh"].engine.thrust_sl_N == 1.96e6 and (s / "vehicle.toml").read_text() == mine
