"""A campaign store embeds every input it flies (issue 18, "nothing mixed"; issue 15, portable
outputs).

The store's configuration holds the resolved vehicle (aero table inline), the gain
schedule, the pitch program and the bending filters, each file input with the SHA-256 of
its bytes. So:

- ``--resume`` after an input file was edited in place is refused, exit 2, one line naming
  the file that changed (before this, the store silently mixed two inputs);
- ``replay`` and ``report`` fly and read the embedded copies: a store copied elsewhere, its
  input files gone, replays bit for bit, and a crafted store's paths are never opened;
- a store of an older launchctl (paths only) is refused with a clear line.
"""

from __future__ import annotations

import json
import shutil
import sqlite3

import pytest
from cli_run import run_cli

from launchctl.campaign.store import CampaignStore, canonical_json, config_hash
from launchctl.errors import ConfigError
from launchctl.flight.control import save_gains
from launchctl.flight.guidance import default_program
from launchctl.vehicle.config import DEFAULT_VEHICLE
from launchctl.verify.montecarlo import (
    CONFIG_VERSION,
    campaign_config,
    campaign_inputs,
    changed_inputs,
)
from launchctl.verify.verification import default_schedule

BASE = ["montecarlo", "run", "--store", "s.db", "--workers", "1", "--quiet", "--seed", "3"]


@pytest.fixture
def inputs(tmp_path, monkeypatch):
    """A folder with a vehicle file, a gains file and a pitch program (the built-in ones)."""
    monkeypatch.chdir(tmp_path)
    shutil.copy(DEFAULT_VEHICLE, tmp_path / "veh.toml")
    shutil.copy(DEFAULT_VEHICLE.parent / "aero_angara12.csv", tmp_path / "aero_angara12.csv")
    save_gains(default_schedule("pid"), tmp_path / "gains.json")
    default_program().save(tmp_path / "program.json")
    return tmp_path


def _argv(n: int, *extra: str) -> list[str]:
    return [*BASE, "--runs", str(n), "--vehicle", "veh.toml", "--gains", "gains.json", "--program", "program.json",
            *extra]


def _one_line_error(rc: int, err: str) -> str:
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, (rc, err)
    return err


def test_config_embeds_every_input_with_its_digest(inputs):
    cfg = campaign_config("pid", vehicle_path=str(inputs / "veh.toml"), gains_path=str(inputs / "gains.json"),
                          program_path=str(inputs / "program.json"))
    assert cfg["version"] == CONFIG_VERSION == 2
    assert set(cfg["inputs"]) == {"vehicle", "dispersion_order", "gains", "program"}
    assert cfg["inputs"]["gains"] == json.loads((inputs / "gains.json").read_text())
    assert cfg["inputs"]["program"] == json.loads((inputs / "program.json").read_text())
    import hashlib

    assert cfg["input_sha256"]["gains"] == hashlib.sha256((inputs / "gains.json").read_bytes()).hexdigest()
    # what a store keeps (canonical JSON) builds the same inputs as the files
    stored = json.loads(canonical_json(cfg))
    built = campaign_inputs(stored)
    assert built.vehicle.config_hash() == cfg["vehicle_hash"]
    assert [d.name for d in built.vehicle.dispersions] == cfg["inputs"]["dispersion_order"]  # the draw order
    assert built.schedule.law == "pid" and built.program is not None


@pytest.mark.parametrize("edit, fragment", [
    ("gains.json", "gains file '{d}/gains.json' changed since the campaign began (sha256 "),
    ("program.json", "pitch program '{d}/program.json' changed since the campaign began (sha256 "),
    ("veh.toml", "the vehicle {d}/veh.toml hashes to "),
])
def test_resume_after_an_input_was_edited_in_place_is_refused(inputs, capsys, edit, fragment):
    """The case of issue 18: a campaign stopped part way (here: 2 of the 3 runs it will have),
    one input edited in place, then ``--resume``: refused, naming the file, the store unchanged."""
    rc, out, err = run_cli(capsys, _argv(2))
    assert rc == 0, err
    before = (inputs / "s.db").read_bytes()
    f = inputs / edit
    if edit == "veh.toml":
        f.write_text(f.read_text().replace("structure_mass_kg = ", "structure_mass_kg = 1", 1))
    else:
        doc = json.loads(f.read_text())
        doc["edited"] = True  # an extra key: still a valid file, but another input
        f.write_text(json.dumps(doc))
    rc, out, err = run_cli(capsys, _argv(3, "--resume"))
    err = _one_line_error(rc, err)
    assert "belongs to another configuration" in err and fragment.format(d=inputs) in err, err
    assert (inputs / "s.db").read_bytes() == before  # nothing was run into the store
    with CampaignStore.open(inputs / "s.db") as st:
        assert st.n_runs == 2 and st.verify() == 2


def test_resume_with_the_same_inputs_extends(inputs, capsys):
    rc, _, err = run_cli(capsys, _argv(2))
    assert rc == 0, err
    rc, _, err = run_cli(capsys, _argv(3, "--resume"))
    assert rc in (0, 1), err  # 1: a run failed a requirement; the campaign itself went on
    with CampaignStore.open(inputs / "s.db") as st:
        assert st.n_runs == 3 and st.verify() == 3


def test_a_moved_store_replays_bit_for_bit_without_its_input_files(inputs, capsys, tmp_path_factory):
    """Copy the store elsewhere and delete every input it was run with: the replay flies the
    embedded copies and is identical; the report is written."""
    rc, _, err = run_cli(capsys, _argv(2))
    assert rc == 0, err
    moved = tmp_path_factory.mktemp("moved")
    shutil.copy(inputs / "s.db", moved / "campaign.sqlite")
    for name in ("veh.toml", "aero_angara12.csv", "gains.json", "program.json", "s.db"):
        (inputs / name).unlink()
    rc, out, err = run_cli(capsys, ["montecarlo", "replay", str(moved / "campaign.sqlite"), "--run", "1"])
    assert rc == 0 and "IDENTICAL to the stored run" in out, (out, err)
    rc, out, err = run_cli(capsys, ["montecarlo", "report", str(moved / "campaign.sqlite"), "--out",
                                    str(moved / "report")])
    assert rc in (0, 1) and (moved / "report" / "mc_report.json").exists(), err
    assert "cannot be loaded now" not in (moved / "report" / "mc_report.json").read_text()


def _rewrite_config(store, edit) -> None:
    """Edit the stored configuration and re-seal its hash (a crafted store that passes the
    integrity check)."""
    conn = sqlite3.connect(store)
    cfg = json.loads(conn.execute("SELECT config FROM campaign").fetchone()[0])
    edit(cfg)
    conn.execute("UPDATE campaign SET config = ?, config_hash = ?", (canonical_json(cfg), config_hash(cfg)))
    conn.commit()
    conn.close()


def test_stored_paths_are_never_opened(inputs, capsys):
    """A crafted store naming /etc/passwd and a FIFO as its inputs: replay flies the embedded
    copies and never opens them (a FIFO opened for reading would block the test forever)."""
    import os

    rc, _, err = run_cli(capsys, _argv(1))
    assert rc == 0, err
    os.mkfifo(inputs / "fifo")

    def edit(cfg):
        cfg["gains_path"] = "/etc/passwd"
        cfg["program_path"] = str(inputs / "fifo")
        cfg["vehicle_path"] = str(inputs / "fifo")

    _rewrite_config(inputs / "s.db", edit)
    rc, out, err = run_cli(capsys, ["montecarlo", "replay", "s.db", "--run", "0"])
    assert rc == 0 and "IDENTICAL" in out, (out, err)
    assert "root:" not in out + err


@pytest.mark.parametrize("edit, fragment", [
    (lambda c: c.update(version=1), "configuration version 1 does not embed its inputs"),
    (lambda c: c.pop("inputs"), "configuration version 2 does not embed its inputs"),
    (lambda c: c["inputs"].pop("gains"), "gains_path and inputs.gains must be given together"),
    (lambda c: c["inputs"]["gains"].update(law="uir"), "gains"),
    (lambda c: c.update(vehicle_hash="0" * 16), "the embedded vehicle hashes to"),
    (lambda c: c["inputs"]["vehicle"]["engine"].update(thrust_sl_N=-1.0), "engine.thrust_sl_N must be > 0"),
    (lambda c: c["inputs"]["dispersion_order"].pop(), "inputs.dispersion_order must list the names"),
])
def test_a_damaged_or_old_configuration_is_one_line(inputs, capsys, edit, fragment):
    rc, _, err = run_cli(capsys, _argv(1))
    assert rc == 0, err
    _rewrite_config(inputs / "s.db", edit)
    for argv in (["montecarlo", "replay", "s.db", "--run", "0"], _argv(1, "--resume")):
        rc, out, err = run_cli(capsys, argv)
        err = _one_line_error(rc, err)
        if argv[1] == "replay":
            assert fragment in err, err
        else:  # the resume compares first: the stored configuration is not this one
            assert "belongs to another configuration" in err, err


def test_changed_inputs_words():
    a = {"version": 2, "law": "pid", "gains_path": "/g.json", "input_sha256": {"gains": "a" * 64},
         "vehicle_hash": "v1", "history_rate_hz": 1.0}
    assert changed_inputs(a, a) == []
    b = {**a, "input_sha256": {"gains": "b" * 64}, "history_rate_hz": 2.0}
    assert changed_inputs(a, b) == ["gains file '/g.json' changed since the campaign began (sha256 aaaaaaaaaaaa -> "
                                    "bbbbbbbbbbbb)", "history_rate_hz: the campaign's 1.0, now 2.0"]
    c = {**a, "gains_path": None, "input_sha256": {}}
    assert changed_inputs(a, c) == ["gains file: the campaign used /g.json, now none"]
    assert "older launchctl" in changed_inputs({**a, "version": 1}, a)[0]
    with pytest.raises(ConfigError, match="does not embed its inputs"):
        campaign_inputs({**a, "version": 1})


def test_path_labels_are_recorded_and_checked(inputs):
    """``lvctl study`` records the paths from its folder (it builds the folder elsewhere and
    swaps it in): the labels replace the paths in the record, the inputs are still read
    from the real files."""
    cfg = campaign_config("pid", gains_path=str(inputs / "gains.json"),
                          path_labels={"gains_path": "montecarlo/gains_pid.json"})
    assert cfg["gains_path"] == "montecarlo/gains_pid.json"
    assert cfg["inputs"]["gains"] == json.loads((inputs / "gains.json").read_text())
    with pytest.raises(ConfigError, match="path_labels: 'program_path' is not a path of this campaign"):
        campaign_config("pid", gains_path=str(inputs / "gains.json"), path_labels={"program_path": "p.json"})
