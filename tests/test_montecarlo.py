"""The dispersed Monte Carlo: `lvctl montecarlo run/report/replay`, reproducibility of the
campaign across serial / process-pool / Dask execution, replay of a run alone, bad input,
the failure-driver statistics, and (slow) the 1,000-run campaigns of both controllers."""

from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from launchctl.apps.cli import main
from launchctl.campaign import CampaignStore
from launchctl.errors import ConfigError
from launchctl.outputs.montecarlo_report import (
    _Runs,
    campaign_digest,
    campaign_failures,
    failure_drivers,
    replay_summary,
    write_mc_report,
)
from launchctl.vehicle.config import DEFAULT_VEHICLE, load_vehicle
from launchctl.verify.montecarlo import MARGIN_NAMES
from launchctl.verify.replay import replay_stored_run

SEED = 11
N_RUNS = 6
REQUIREMENTS = ("attitude_error_max", "attitude_error_rms", "alpha", "qalpha", "lift", "nozzle_saturation",
                "out_of_plane", "burnout_target", "completed", "aero_table_covers_flight")


def _run(store: Path, *extra: str, runs: int = N_RUNS) -> int:
    return main(["montecarlo", "run", "--runs", str(runs), "--store", str(store), "--seed", str(SEED), "--quiet",
                 *extra])


def _records(store: Path) -> list:
    with CampaignStore.open(store) as st:
        return list(st.runs(histories=True))


def _digest(path: Path) -> str:
    wal = path.with_name(path.name + "-wal")
    assert not wal.exists() or wal.stat().st_size == 0
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy_store(src: Path, dst: Path) -> Path:
    shutil.copyfile(src, dst)
    return dst


@pytest.fixture(scope="module")
def pool_store(tmp_path_factory) -> Path:
    """The small campaign, through the CLI, on 2 worker processes."""
    store = tmp_path_factory.mktemp("mc") / "pool.db"
    assert _run(store, "--workers", "2") == 0
    return store


# ----------------------------------------------------------------------- (a) CLI campaign + report
def test_cli_campaign_and_report(pool_store, tmp_path, capsys):
    with CampaignStore.open(pool_store) as st:
        assert len(st) == N_RUNS and st.config["law"] == "pid" and st.campaign_seed == SEED
        assert set(st.history_names()) == {"attitude_error_deg", "alpha_deg", "qalpha_kPa_deg", "nozzle_angle_deg"}
        rec = st.get(0)
        assert set(rec.passes) == set(REQUIREMENTS)
        assert any(k.startswith("draw.") for k in rec.metrics) and "noise_seed" in rec.metrics
    # a resume of the complete store runs nothing and prints the summary
    capsys.readouterr()
    assert _run(pool_store, "--workers", "2", "--resume") == 0
    out = capsys.readouterr().out
    assert "ran 0 new run(s) (skipped 6 already stored)" in out
    assert "lower 95%" in out and "VERDICT" in out and "worst runs" in out
    assert f"lvctl montecarlo replay {pool_store} --run" in out and '"spawn_key"' in out
    for k in REQUIREMENTS:
        assert re.search(rf"^{k}\s+\d+\s+{N_RUNS}\s", out, re.M), k

    rep = tmp_path / "report"
    assert main(["montecarlo", "report", str(pool_store), "--out", str(rep), "--frequency-runs", "2"]) == 0
    html = (rep / "mc_report.html").read_text(encoding="utf-8")
    doc = json.loads((rep / "mc_report.json").read_text(encoding="utf-8"))
    # self-contained: every image embedded, no external reference
    assert "<img" in html
    assert all(src.startswith("data:image/png;base64,") for src in re.findall(r'src="([^"]*)"', html))
    assert not re.search(r"(href|src)=\"(https?:|//|file:)", html) and "<link" not in html and "<script" not in html
    # the pass-fraction table, one row per requirement, and the bound sentence
    table = html[html.index('<table id="pass-fractions">'):]
    table = table[:table.index("</table>")]
    for k in (*REQUIREMENTS, "(all requirements)"):  # the key alone, or "label (key)"
        assert f">{k}<" in table or f" ({k})<" in table, k
    assert ">angle of attack (alpha)<" in table  # the readable label leads where it differs
    assert "95 % lower bound" in table
    assert "the pass probability is at least" in html and "2,995 runs" in html
    assert doc["kind"] == "launchctl.mc_report" and doc["campaign"]["n_done"] == N_RUNS
    for k in REQUIREMENTS:
        r = doc["requirements"][k]
        assert r["n"] == N_RUNS and 0.0 <= r["lower_bound"] <= r["fraction"] <= 1.0
    # the sections and figures
    for heading in ("Dispersions", "Pass fractions", "What drives the failures", "Time-history envelopes",
                    "Key metrics", "Burnout dispersion", "Worst runs", "Frequency-domain Monte Carlo"):
        assert f">{heading}</h2>" in html, heading
    assert '<table id="dispersion-table">' in html and "cop_station" in html and "3-sigma" in html
    for name in ("mc_envelopes", "mc_histograms", "mc_burnout", "mc_drivers", "mc_frequency_margins"):
        assert (rep / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(doc["dispersions"]) == len(load_vehicle().dispersions)
    assert doc["frequency"]["n"] == 2 and doc["frequency"]["same_draws_as_runs"]
    assert set(doc["frequency"]["worst"]) == set(MARGIN_NAMES)
    assert len(doc["worst"]) == N_RUNS and all("replay" in w for w in doc["worst"])
    env = doc["envelopes"]["qalpha_kPa_deg"]
    assert env["percentiles"] == [1.0, 5.0, 50.0, 95.0, 99.0] and max(env["count"]) == N_RUNS
    # an existing report is not overwritten without --force (exit 2, files untouched)
    before = (rep / "mc_report.json").read_bytes()
    assert main(["montecarlo", "report", str(pool_store), "--out", str(rep)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (rep / "mc_report.json").read_bytes() == before


def test_report_with_frequency_and_tornado_results(pool_store, tmp_path):
    """The frequency-domain sections render from frequency_mc / tornado shaped results."""
    nominal = {"gain_margin_lower_dB": 8.0, "gain_margin_upper_dB": 20.0, "phase_margin_deg": 45.0,
               "delay_margin_s": 0.3, "disk_margin_alpha": 0.7}
    worst = {k: {"value": v * 0.9, "t_s": 86.3, "loop": "y"} for k, v in nominal.items()}
    freq = {"law": "pid", "n": 3, "seed": SEED, "times_s": [5.0, 86.3], "pass_fraction": 2 / 3,
            "runs": [{"index": i, "worst": worst, "all_pass": i != 1, "draws": {}} for i in range(3)],
            "worst": {k: {"value": v["value"] if k != "gain_margin_lower_dB" else 5.0, "run": 1, "t_s": 86.3,
                          "loop": "y"} for k, v in worst.items()}}
    torn = {"law": "pid", "times_s": [5.0, 86.3], "nominal": nominal,
            "rows": [{"name": "cop_station", "unit": "m", "scale": 0.5,
                      "minus": {k: v * 1.1 for k, v in nominal.items()},
                      "plus": {k: v * 0.8 for k, v in nominal.items()}},
                     {"name": "wind_peak", "unit": "m/s", "scale": 30.0,
                      "minus": dict(nominal), "plus": {**nominal, "gain_margin_upper_dB": float("inf")}}]}
    paths = write_mc_report(pool_store, tmp_path / "r", frequency=freq, tornado=torn)
    html = Path(paths["html"]).read_text(encoding="utf-8")
    assert ">Tornado charts of the margins</h2>" in html and '<table id="frequency-worst">' in html
    seg = html[html.index('<table id="frequency-worst">'):]
    assert "FAIL" in seg[:seg.index("</table>")]  # the 5 dB lower gain margin is below 6 dB
    for k in MARGIN_NAMES:
        assert Path(paths[f"png:tornado_{k}"]).is_file()
    doc = json.loads(Path(paths["json"]).read_text(encoding="utf-8"))
    assert doc["tornado"]["rows"][1]["plus"]["gain_margin_upper_dB"] == "inf"
    with pytest.raises(ConfigError, match="frequency_mc"):
        write_mc_report(pool_store, tmp_path / "r2", frequency={"runs": []})
    # a model that could not be analysed (an invalid draw) is a note and counts as failing
    freq["runs"].append({"index": 3, "status": "invalid_draw", "message": "invalid draw: mass.structure_cg_m must "
                         "be > 0, got -3", "worst": None, "all_pass": False, "draws": {}})
    paths = write_mc_report(pool_store, tmp_path / "r3", frequency=freq)
    doc = json.loads(Path(paths["json"]).read_text(encoding="utf-8"))
    assert any(n.startswith("1 of 4 dispersed linear models could not be analysed") and "model 3: invalid_draw"
               in n for n in doc["notes"]), doc["notes"]
    assert doc["frequency"]["runs"][3]["status"] == "invalid_draw"


# ----------------------------------------------------------------------- (b) reproducibility
def test_serial_pool_and_dask_identical(pool_store, tmp_path):
    serial = tmp_path / "serial.db"
    assert _run(serial, "--workers", "1") == 0
    ref = _records(pool_store)
    got = _records(serial)
    assert len(ref) == len(got) == N_RUNS
    assert got == ref  # status, metrics, passes, seeds; histories bit for bit
    assert [r.metrics for r in got] == [r.metrics for r in ref]
    with CampaignStore.open(serial) as a, CampaignStore.open(pool_store) as b:
        assert a.config_hash == b.config_hash

    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as cluster:
        dask = tmp_path / "dask.db"
        assert _run(dask, "--scheduler", cluster.scheduler_address, runs=3) == 0
    got = _records(dask)
    assert len(got) == 3 and got == ref[:3]


# ----------------------------------------------------------------------- (c) replay
def test_replay_of_the_worst_run_is_identical(pool_store, tmp_path, capsys):
    dig = campaign_digest(pool_store)
    worst = dig["worst"][0]
    i = worst["index"]
    with CampaignStore.open(pool_store) as st:
        stored = st.get(i)
    res = replay_summary(replay_stored_run(pool_store, i))
    assert res["identical"] and not res["differences"]
    assert json.dumps(res["metrics"], sort_keys=True) == json.dumps(stored.metrics, sort_keys=True)
    assert res["passes"] == stored.passes and res["seed"] == stored.seed == worst["seed"]
    # the command the report prints, with a Rerun recording
    rrd = tmp_path / "worst.rrd"
    capsys.readouterr()
    assert main(["montecarlo", "replay", str(pool_store), "--run", str(i), "--rrd", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert "IDENTICAL" in out and "WARNING" not in out
    assert rrd.stat().st_size > 0
    # a tampered store is caught: exit 1 and the difference named
    bad = _copy_store(pool_store, tmp_path / "tampered.db")
    con = sqlite3.connect(bad)
    m = dict(stored.metrics)
    m["max_alpha_deg"] = m["max_alpha_deg"] + 1e-9
    con.execute("UPDATE runs SET metrics = ? WHERE run_index = ?", (json.dumps(m), i))
    con.commit()
    con.close()
    assert main(["montecarlo", "replay", str(bad), "--run", str(i), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert not doc["identical"] and any("max_alpha_deg" in d for d in doc["differences"])


# ----------------------------------------------------------------------- (d) bad input
def _vehicle_copy(tmp_path: Path, dispersion_line: str, replace: str | None = None) -> Path:
    src = DEFAULT_VEHICLE.read_text(encoding="utf-8")
    shutil.copyfile(DEFAULT_VEHICLE.parent / "aero_angara12.csv", tmp_path / "aero_angara12.csv")
    if replace is not None:
        lines = [dispersion_line if ln.startswith(replace + " = ") else ln for ln in src.splitlines()]
        assert dispersion_line in lines
        text = "\n".join(lines) + "\n"
    else:
        text = src.rstrip("\n") + "\n" + dispersion_line + "\n"
    p = tmp_path / "vehicle.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_negative_sigma_is_a_config_error(tmp_path, capsys):
    p = _vehicle_copy(tmp_path, 'cd0 = { distribution = "normal", sigma3 = -0.1, unit = "fraction" }', "cd0")
    with pytest.raises(ConfigError, match=r"dispersions\.cd0"):
        load_vehicle(p)
    store = tmp_path / "s.db"
    assert _run(store, "--vehicle", str(p), runs=2) == 2
    err = capsys.readouterr().err
    assert "dispersions.cd0" in err and err.count("\n") == 1
    assert not store.exists()


def test_unknown_parameter_is_a_config_error(tmp_path, capsys):
    p = _vehicle_copy(tmp_path, 'fuel_slosh = { distribution = "normal", sigma3 = 0.1, unit = "fraction" }')
    with pytest.raises(ConfigError, match=r"dispersions\.fuel_slosh"):
        load_vehicle(p)
    assert _run(tmp_path / "s.db", "--vehicle", str(p), runs=2) == 2
    assert "fuel_slosh" in capsys.readouterr().err


def test_resume_with_another_configuration_leaves_the_store_alone(pool_store, tmp_path, capsys):
    store = _copy_store(pool_store, tmp_path / "copy.db")
    before = _digest(store)
    files = sorted(q.name for q in tmp_path.iterdir())
    capsys.readouterr()
    for extra, runs, msg in ((("--controller", "uir"), N_RUNS, "another configuration"),
                             (("--history-rate-hz", "2"), N_RUNS, "another configuration"),
                             (("--seed", "12"), N_RUNS, "campaign_seed"),
                             ((), N_RUNS - 1, "n_runs")):  # a campaign extends, never shrinks
        args = ["montecarlo", "run", "--runs", str(runs), "--store", str(store), "--quiet", "--resume"]
        if "--seed" not in extra:
            args += ["--seed", str(SEED)]
        assert main([*args, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
        assert _digest(store) == before
    # an existing store without --resume / --force
    assert _run(store) == 2
    assert "already exists" in capsys.readouterr().err
    assert _digest(store) == before
    assert sorted(q.name for q in tmp_path.iterdir()) == files


def test_bad_arguments(pool_store, tmp_path, capsys):
    assert _run(tmp_path / "a.db", runs=0) == 2
    assert "--runs must be in [1, 1000000], got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        _run(tmp_path / "b.db", "--workers", "2", "--scheduler", "tcp://localhost:8786")
    assert e.value.code == 2
    assert _run(tmp_path / "c.db", "--scheduler", "localhost") == 2
    assert "scheduler_address" in capsys.readouterr().err
    assert main(["montecarlo", "replay", str(pool_store), "--run", "99"]) == 2
    assert "run 99 is not in the store" in capsys.readouterr().err
    assert main(["montecarlo", "report", str(tmp_path / "missing.db"), "--out", str(tmp_path / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err
    other = tmp_path / "other.db"
    CampaignStore.create(other, {"kind": "something.else"}, 1, 1).close()
    assert main(["montecarlo", "report", str(other), "--out", str(tmp_path / "r")]) == 2
    assert "not a launchctl.montecarlo campaign store" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    assert main(["montecarlo"]) == 2


# ----------------------------------------------------------------------- the driver statistics
def test_failure_drivers_find_the_planted_cause():
    rng = np.random.default_rng(3)
    n = 400
    x = rng.standard_normal(n)  # the cause
    y = rng.standard_normal(n)  # noise
    az = rng.uniform(-np.pi, np.pi, n)
    peak = np.abs(rng.standard_normal(n)) * 10
    metrics = [{"draw.cop_station": float(a), "draw.cd0": float(b), "draw.wind_azimuth": float(c),
                "draw.wind_peak": float(d)} for a, b, c, d in zip(x, y, az, peak, strict=True)]
    fail_x = x > 1.0
    fail_cross = peak * np.abs(np.sin(az)) > 10.0  # only the crosswind matters
    passes = [{"lift": not bool(f), "out_of_plane": not bool(g)} for f, g in zip(fail_x, fail_cross, strict=True)]
    runs = _Runs(np.arange(n), [{}] * n, ["done"] * n, metrics, passes, np.zeros(n), [""] * n)
    table = {d.name: d for d in load_vehicle().dispersions}
    d = failure_drivers(runs, "lift", table)
    top = d["top"][0]
    assert d["failures"] == int(fail_x.sum())
    assert top["parameter"] == "cop_station" and top["feature"] == "cop_station"
    assert top["shift_sigma"] > 1.5 and top["r"] > 0.5 and top["significant"]
    noise = next(r for r in d["ranked"] if r["parameter"] == "cd0")
    assert abs(noise["r"]) < 0.15
    d = failure_drivers(runs, "out_of_plane", table)
    assert d["top"][0]["parameter"] == "wind (peak x direction)"
    assert "crosswind magnitude" in d["top"][0]["feature"]


# ----------------------------------------------------------------------- (e) the full campaigns
@pytest.mark.slow
@pytest.mark.parametrize("law", ["pid", "uir"])
def test_thousand_run_campaign(law, tmp_path):
    store = tmp_path / f"{law}.db"
    rc = main(["montecarlo", "run", "--runs", "1000", "--controller", law, "--workers", "2", "--store", str(store),
               "--seed", "2024", "--quiet"])
    # exit 0 when every run meets every requirement, 1 when a run fails one (docs/cli.md, "Exit status")
    assert rc == (1 if campaign_failures(store)["n_failed"] else 0)
    rep = tmp_path / "report"
    rc = main(["montecarlo", "report", str(store), "--out", str(rep), "--frequency-runs", "20", "--tornado"])
    html = (rep / "mc_report.html").read_text(encoding="utf-8")
    doc = json.loads((rep / "mc_report.json").read_text(encoding="utf-8"))
    # the report: 1 also when a dispersed linear model fails its margins
    assert rc == (1 if doc["failures"]["n_failed"] or not all(r["all_pass"] for r in doc["frequency"]["runs"]) else 0)
    assert doc["campaign"]["n_done"] == 1000
    # the report states the bound reached, for every requirement and for all together
    for k, r in doc["requirements"].items():
        assert r["n"] == 1000
        lb = f"{100 * r['lower_bound']:.2f} %"
        assert f"the pass probability is at least {lb}" in html, k
    allr = doc["requirements"]["(all requirements)"]
    if allr["fraction"] >= 0.99:
        return
    # otherwise: every requirement below 99 % is named, with its top driver
    for k, r in doc["requirements"].items():
        if k == "(all requirements)" or r["fraction"] >= 0.99:
            continue
        assert k in doc["verdict"]
        if 0 < r["failures"] < r["n"]:
            top = doc["drivers"][k]["top"][0]
            assert f"top driver {top['parameter']}" in doc["verdict"]
            section = html[html.index(f"<h3>{k}: "):]
            assert top["feature"] in section[:5000] and "Where to act" in section[:20000]


def test_frequency_mc_on_the_loop_that_flies():
    """The frequency-domain Monte Carlo analyses the flown loop by default (the design issue:
    worst flown-loop margins over dispersed linear models): the worst rows name break
    points, and a dispersed model of the shipped design keeps every requirement at these
    slices (its nominal worst lower gain margin is 6.6 dB, phi_meas)."""
    from launchctl.design.flown import BREAK_POINTS
    from launchctl.verify.montecarlo import frequency_mc

    times = [60.0, 86.31, 120.0]
    res = frequency_mc("pid", 2, 7, times=times)
    assert res["view"] == "flown" and res["n"] == 2 and len(res["runs"]) == 2
    for k, w in res["worst"].items():
        assert w["loop"] in BREAK_POINTS, (k, w)
        assert w["t_s"] in [pytest.approx(t, abs=0.02) for t in times]
    assert res["worst"]["gain_margin_lower_dB"]["value"] > 3.0
    assert 0.0 <= res["pass_fraction"] <= 1.0
    alone = frequency_mc("pid", 1, 7, times=times, view="alone")
    assert alone["view"] == "alone" and alone["worst"]["gain_margin_lower_dB"]["loop"] in ("x", "y", "z")
    with pytest.raises(ConfigError, match="view must be one of flown, alone"):
        frequency_mc("pid", 1, 7, times=times, view="both")
