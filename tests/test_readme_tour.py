"""The README's short tour, run as written, chains (issue 15).

Every line of the tour's shell block is run in a fresh folder: ``lvctl ...`` in this
process (``launchctl.apps.cli.main``), ``cp`` with its source taken from the checkout as the
README is read there. Each step's product must be the next step's input: the linear
path is linearized on the targeted program, the campaign flies the designed gains and
program byte for byte, the replay finds the campaign's store, the second verification
reads the requirements file copied into the folder. Then the vehicle is changed: a study
folder with its own ``vehicle.toml`` gives results for that vehicle, and every command
that would use files made for the other vehicle refuses in one line naming the file and
the command that makes it again.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shlex
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from launchctl.apps.cli import main
from launchctl.linear.linearize import LinearPath
from launchctl.vehicle.config import load_vehicle

ROOT = Path(__file__).resolve().parents[1]


def tour_lines() -> list[str]:
    """The command lines of the README's first ``sh`` block after "## A short tour"."""
    text = (ROOT / "README.md").read_text()
    block = text[text.index("## A short tour"):]
    block = block[block.index("```sh\n") + 6:]
    block = block[:block.index("```")]
    lines = []
    for ln in block.splitlines():
        ln = ln.strip()
        if not ln or ln.startswith("#"):
            continue
        cut = ln.find("  #")
        lines.append((ln[:cut] if cut >= 0 else ln).strip())
    return lines


def run_line(line: str, capsys=None) -> tuple[int, str, str]:
    """Run one tour line here: ``lvctl ...`` through :func:`launchctl.apps.cli.main`, ``cp`` with
    shutil (its source from the checkout when it is not in the current folder)."""
    argv = shlex.split(line)
    if argv[0] == "cp":
        src = Path(argv[1]) if Path(argv[1]).exists() else ROOT / argv[1]
        shutil.copy(src, argv[2])
        return 0, "", ""
    assert argv[0] == "lvctl", f"the tour runs lvctl and cp only, got {line!r}"
    if capsys is not None:
        capsys.readouterr()
        rc = main(argv[1:])
        out, err = capsys.readouterr()
        return rc, out, err
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = main(argv[1:])
    return rc, o.getvalue(), e.getvalue()


def _stored_config(store: Path) -> dict:
    from launchctl.campaign.store import CampaignStore

    with CampaignStore.open(store) as st:
        return st.config


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    """The tour run once, in a fresh folder: {line: (rc, stdout, stderr, seconds)}."""
    folder = tmp_path_factory.mktemp("tour")
    here = os.getcwd()
    os.chdir(folder)
    done: dict[str, tuple[int, str, str, float]] = {}
    try:
        for line in tour_lines():
            t = time.perf_counter()
            rc, out, err = run_line(line)
            done[line] = (rc, out, err, time.perf_counter() - t)
    finally:
        os.chdir(here)
    return folder, done


def test_the_tour_has_the_chained_steps():
    cmds = [" ".join(shlex.split(ln)[:2]) for ln in tour_lines()]
    for step in ("lvctl target", "lvctl linearize", "lvctl design", "lvctl margins", "lvctl verify",
                 "lvctl montecarlo"):
        assert step in cmds, step


def test_every_step_of_the_tour_runs_and_meets_its_requirements(tour):
    _, done = tour
    for line, (rc, out, err, secs) in done.items():
        # 0: every requirement met; the built-in vehicle's tour has no failure to show
        assert rc == 0, f"{line!r} exited {rc} after {secs:.1f} s:\n{out[-2000:]}\n{err[-2000:]}"


def test_each_step_reads_the_previous_steps_output(tour):
    folder, done = tour
    w = folder / "work"
    prog = json.loads((w / "pitch_program.json").read_text())
    veh = load_vehicle()
    # the targeted program was designed over in place, and records the vehicle
    assert prog["config_hash"] == veh.config_hash() and prog["design_hash"] == veh.design_hash()
    assert "guidance_gains" in prog
    # the linear path in the folder is the design's, linearized on the folder's program
    path = LinearPath.load(w / "linear_path.npz")
    for k in ("kick_rad", "bias_rad", "t_kick_s"):
        assert path.meta["program"][k] == prog["gravity_turn"][k], k
    assert path.meta["config_hash"] == veh.config_hash()
    # the design's folder and the gains at the top of the study are the same files
    for law in ("pid", "uir"):
        assert (w / f"gains_{law}.json").read_bytes() == (w / "design" / f"gains_{law}.json").read_bytes()
    assert (w / "pitch_program.json").read_bytes() == (w / "design" / "program.json").read_bytes()
    # the margins, the verification and the campaign wrote into the folder
    assert (w / "margins" / "margin_report.html").is_file()
    uir_line = next(ln for ln in done if ln.startswith("lvctl margins"))
    assert "UIR schedule work/gains_uir.json" in done[uir_line][1]
    rrds = sorted(p.name for p in (w / "verification").glob("*.rrd"))
    assert rrds == sorted(f"verify_{law}_{fb}_seed1.rrd" for law in ("pid", "uir") for fb in ("estimated", "truth"))
    # the campaign flew the study's gains and program, as they are in the folder
    cfg = _stored_config(w / "montecarlo" / "campaign_pid.sqlite")
    assert cfg["inputs"]["gains"] == json.loads((w / "gains_pid.json").read_text())
    assert cfg["inputs"]["program"] == prog
    assert (w / "montecarlo" / "report_pid" / "mc_report.html").is_file()
    replay = next(ln for ln in done if "montecarlo replay" in ln)
    assert "IDENTICAL" in done[replay][1]


def test_the_copied_requirements_file_is_the_one_checked(tour):
    folder, done = tour
    last = [ln for ln in done if ln.startswith("lvctl verify")][-1]
    out = done[last][1]
    assert str(folder / "work" / "requirements.toml") in out or "work/requirements.toml" in out, out[-1500:]
    doc = json.loads((folder / "work" / "verification" / "verification.json").read_text())
    assert [r["law"] for r in doc["runs"]] == ["pid", "pid"]


def test_the_study_flight_uses_the_designed_gains(tour):
    _, done = tour
    line = next(ln for ln in done if ln.startswith("lvctl simulate --study"))
    rc, out, err, _ = done[line]
    assert rc == 0 and "warning" not in err
    assert "burnout" in out


# ------------------------------------------------------------------- another vehicle
def test_another_vehicle_gets_its_own_results_or_a_clear_refusal(tour, tmp_path, capsys, monkeypatch):
    folder, _ = tour
    monkeypatch.chdir(tmp_path)
    plus5 = ROOT / "examples" / "thrust_plus5.toml"
    other = load_vehicle(plus5)
    (tmp_path / "work2").mkdir()
    shutil.copy(plus5, tmp_path / "work2" / "vehicle.toml")
    # the folder's vehicle is the one every step flies
    rc, out, err = run_line("lvctl target --study work2", capsys)
    assert rc == 0, err
    prog = json.loads((tmp_path / "work2" / "pitch_program.json").read_text())
    assert prog["config_hash"] == other.config_hash() != load_vehicle().config_hash()
    rc, out, err = run_line("lvctl linearize --study work2 --times 30,60,90", capsys)
    assert rc == 0, err
    path = LinearPath.load(tmp_path / "work2" / "linear_path.npz")
    assert path.meta["config_hash"] == other.config_hash()
    assert np.isclose(path.meta["program"]["kick_rad"], prog["gravity_turn"]["kick_rad"], rtol=0, atol=0)
    # a step whose input is not there yet says which command makes it
    rc, out, err = run_line("lvctl verify --study work2", capsys)
    assert rc == 2 and "work2 has no gains_pid.json: make it with `lvctl design --study work2`" in err, err
    # files made for the built-in vehicle are refused with this one, naming the file
    w = folder / "work"
    rc, out, err = run_line(f"lvctl verify --study {w} --vehicle {plus5}", capsys)
    assert rc == 2 and f"{w / 'pitch_program.json'} (from --study {w}) was targeted on vehicle design " \
        "configuration" in err, err
    assert f"run `lvctl target --study {w} --vehicle {plus5} --force`" in err, err
    assert len(err.strip().splitlines()) == 1
    rc, out, err = run_line(f"lvctl verify --study {w} --vehicle {plus5} --program {w / 'pitch_program.json'} "
                            "--allow-vehicle-mismatch --controller pid --out v.json --rrd recs", capsys)
    assert rc in (0, 1) and f"warning: {w / 'gains_pid.json'} (from --study {w}) was designed for vehicle " \
        "design configuration" in err, err
    # ... and so are the built-in files
    rc, out, err = run_line(f"lvctl simulate --scenario gravity-turn --vehicle {plus5}", capsys)
    assert rc == 2 and "the built-in pitch program was targeted on vehicle design configuration" in err
    assert "lvctl target" in err, err
