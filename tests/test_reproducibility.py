"""Same inputs and seed: the same bits, across processes and across save/load of every
file format; and every output records what made it (configuration hash, seed, package
versions) where the package writes such a record.

Checks:

* two ``lvctl simulate --json --disturbances all --seed 3 --until 30`` processes (with
  different ``PYTHONHASHSEED``) print identical bytes, equal to ``main()`` in this
  process; another seed prints something else;
* the SHA-256 of every array of a seeded disturbed run (t, x, aux, cmd, ref) is the same
  in a subprocess and here, and two runs here are bit-identical; a verification flight
  (estimator and sensor noise in the loop) repeats bit for bit;
* save/load: gains JSON, pitch program JSON, linear path ``.npz`` (read back with
  ``np.load(..., allow_pickle=False)``; the file is byte-identical when saved an hour
  later), Rerun ``.rrd`` (float64 scalars exact, the 3D
  scene float32 exact), the campaign store (float32 histories, metrics JSON) all give
  back exactly what was written; JSON files re-saved are byte-identical;
* records: ``SimResult.seed`` / ``config_hash``, the CLI JSON, the shipped gains and
  pitch program files, the linear path meta, the ``.rrd`` meta and the campaign table.

Outputs that lacked a record were strict xfails (now fixed): package versions in
the gains file, the pitch program file, the linear path and the ``lvctl simulate --json``
output.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import launchctl
from launchctl.flight.control import load_gains, save_gains
from launchctl.flight.guidance import GravityTurn, default_program
from launchctl.flight.sim import simulate
from launchctl.linear.linearize import LinearPath, linearize_path
from launchctl.vehicle.config import DATA_DIR, load_vehicle
from launchctl.verify.verification import default_schedule

HELPERS = Path(__file__).parent / "_helpers"
SIM_ARGS = ["simulate", "--json", "--disturbances", "all", "--seed", "3", "--until", "30"]


def _lvctl() -> list[str]:
    exe = Path(sys.executable).parent / "lvctl"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "launchctl"]


def _run(cmd: list[str], hashseed: str, cwd: Path) -> str:
    env = dict(os.environ, PYTHONHASHSEED=hashseed)
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout


def _load_helper(name: str):
    spec = importlib.util.spec_from_file_location(name, HELPERS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


@pytest.fixture(scope="module")
def cli_outputs(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("cli")
    return [_run(_lvctl() + SIM_ARGS, seed, cwd) for seed in ("1", "2")]


# ------------------------------------------------------------------ across processes
def test_cli_simulate_identical_across_processes(cli_outputs, capsys):
    a, b = cli_outputs
    assert a == b
    from launchctl.apps.cli import main

    assert main(SIM_ARGS) == 0
    assert capsys.readouterr().out == a  # and the same in this process
    doc = json.loads(a)
    assert doc["seed"] == 3 and doc["disturbances"] == "aero,thrust,nozzle,wind"


def test_cli_simulate_other_seed_differs(cli_outputs, capsys):
    from launchctl.apps.cli import main

    argv = list(SIM_ARGS)
    argv[argv.index("3")] = "4"
    assert main(argv) == 0
    assert capsys.readouterr().out != cli_outputs[0]


def test_arrays_bit_identical_across_processes(tmp_path):
    d = _load_helper("sim_digest")
    out = _run([sys.executable, str(HELPERS / "sim_digest.py"), "3", "30"], "3", tmp_path)
    assert json.loads(out) == d.digest(3, 30.0)


def test_same_seed_same_bits_in_process():
    a = simulate(disturbances="all", seed=9, until=20.0)
    b = simulate(disturbances="all", seed=9, until=20.0)
    c = simulate(disturbances="all", seed=10, until=20.0)
    for k in ("t", "x", "aux", "cmd", "ref"):
        assert getattr(a, k).tobytes() == getattr(b, k).tobytes(), k
    assert a.x.tobytes() != c.x.tobytes()


def test_verification_flight_repeats_bit_for_bit():
    from launchctl.verify.verification import verify_run

    a = verify_run("pid", seed=3, until=20.0)
    b = verify_run("pid", seed=3, until=20.0)
    assert a.result.x.tobytes() == b.result.x.tobytes()
    for k in a.estimate:
        assert np.asarray(a.estimate[k]).tobytes() == np.asarray(b.estimate[k]).tobytes(), k
    assert a.metrics == b.metrics


# ------------------------------------------------------------------ save / load
def test_gains_json_roundtrip_exact(tmp_path):
    s = default_schedule("pid")
    save_gains(s, tmp_path / "a.json", extra={"config_hash": "x"})
    s2 = load_gains(tmp_path / "a.json")
    assert s2.t_s.tobytes() == s.t_s.tobytes() and s2.gains.tobytes() == s.gains.tobytes()
    # the file's top-level config_hash (here the caller's "x") is the schedule's provenance
    assert s2.law == s.law and s2.meta["config_hash"] == "x"
    assert {k: v for k, v in s2.meta.items() if k != "config_hash"} == {k: v for k, v in s.meta.items()
                                                                         if k != "config_hash"}
    save_gains(s2, tmp_path / "b.json", extra={"config_hash": "x"})
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    # the shipped file reloads to itself too
    shipped = load_gains(DATA_DIR / "gains_uir_default.json")
    save_gains(shipped, tmp_path / "c.json")
    assert load_gains(tmp_path / "c.json").gains.tobytes() == shipped.gains.tobytes()


def test_pitch_program_roundtrip_exact(tmp_path):
    g = default_program()
    g.save(tmp_path / "a.json")
    g2 = GravityTurn.load(tmp_path / "a.json")
    assert g2 == g
    assert np.array(g2.nominal_path_angle_rad).tobytes() == np.array(g.nominal_path_angle_rad).tobytes()
    g2.save(tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert g2.kernel().gparams.tobytes() == g.kernel().gparams.tobytes()


@pytest.fixture(scope="module")
def lin_path(veh):
    return linearize_path(veh, [5.0, 60.0])


def test_linear_path_npz_roundtrip_exact(lin_path, tmp_path):
    p = tmp_path / "path.npz"
    lin_path.save(p)
    with np.load(p, allow_pickle=False) as z:  # plain arrays only: no object arrays
        assert all(z[k].dtype != object for k in z.files)
    back = LinearPath.load(p)
    assert len(back.slices) == len(lin_path.slices)
    for a, b in zip(lin_path.slices, back.slices, strict=True):
        for k in ("A", "B", "C", "D", "x0", "u0"):
            assert getattr(a, k).tobytes() == getattr(b, k).tobytes(), k
        assert json.dumps(a.data, sort_keys=True) == json.dumps(b.data, sort_keys=True)
    strip = {k: v for k, v in back.meta.items() if k not in ("software_versions", "command")}  # added by save
    assert strip == json.loads(json.dumps(lin_path.meta))
    # linearizing again gives the same bits
    again = linearize_path(load_vehicle(), [60.0])
    assert again.slices[0].A.tobytes() == lin_path.slices[1].A.tobytes()


def test_linear_path_npz_bytes_reproducible(lin_path, tmp_path, monkeypatch):
    """np.savez writes its zip members with the fixed 1980 date: a later save is byte-identical."""
    lin_path.save(tmp_path / "a.npz")
    real = time.time
    monkeypatch.setattr(time, "time", lambda: real() + 3600.0)  # saved an hour later
    lin_path.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


@pytest.fixture(scope="module")
def rrd_run(tmp_path_factory):
    from launchctl.outputs.rerun_log import write_rrd

    r = simulate(disturbances="all", seed=3, until=10.0)
    p = tmp_path_factory.mktemp("rrd") / "run.rrd"
    write_rrd(p, r, extra_meta={"purpose": "reproducibility"})
    return r, p


def test_rrd_read_back_exact(rrd_run):
    from launchctl.outputs.rerun_log import read_rrd_components, read_rrd_scalars, scene_indices

    r, p = rrd_run
    sc = read_rrd_scalars(p)
    t_ns = np.round(r.t * 1e9).astype(np.int64)
    for i, a in enumerate(("psi", "theta", "phi")):
        e = sc[f"attitude/{a}_deg"]
        assert np.array_equal(e["t"], t_ns / 1e9)
        assert e["values"][:, 0].tobytes() == np.degrees(r.euler[:, i]).tobytes()  # float64, exact
        assert e["values"][:, 1].tobytes() == np.degrees(r.ref[:, i]).tobytes()
    assert sc["rates/body_degps"]["values"].tobytes() == np.degrees(r.x[:, 10:13]).tobytes()
    assert sc["trajectory/position_km"]["values"].tobytes() == (r.x[:, 0:3] / 1e3).tobytes()
    assert sc["mass/mass_kg"]["values"][:, 0].tobytes() == r["mass_kg"].tobytes()
    idx = scene_indices(r.t)
    tr = read_rrd_components(p, "world/vehicle")["Transform3D:translation"]["values"]
    tr = np.asarray(tr, dtype=np.float32).reshape(-1, 3)
    assert tr.tobytes() == r.x[idx, 0:3].astype(np.float32).tobytes()  # float32 where stored


def test_rrd_records_seed_config_hash_and_versions(rrd_run, veh):
    from launchctl.outputs.rerun_log import read_rrd_meta

    r, p = rrd_run
    m = read_rrd_meta(p)
    assert m["seed"] == 3 and m["config_hash"] == veh.config_hash() == r.config_hash
    assert m["disturbances"] == r.disturbances and m["until"] == r.until
    assert m["versions"]["launchctl"] == launchctl.__version__
    assert m["versions"]["numpy"] == np.__version__ and "python" in m["versions"]
    assert m["extra"] == {"purpose": "reproducibility"}


def test_campaign_store_roundtrip_and_record(tmp_path):
    from launchctl.campaign.store import CampaignStore, RunRecord, config_hash, run_seed

    cfg = {"name": "repro", "vehicle_hash": load_vehicle().config_hash(), "x": [1.5, 2.5]}
    p = tmp_path / "c.db"
    t = np.linspace(0.0, 1.0, 101)
    y = np.column_stack([np.sin(t), np.cos(t)]) / 3.0
    rec = RunRecord.from_result(0, run_seed(42, 0), {"status": "ok", "metrics": {"a": 1 / 3, "n": float("nan")},
                                                     "passes": {"p": True}, "histories": {"h": (t, y)}})
    with CampaignStore.create(p, cfg, 42, 5) as st:
        st.write_run(0, rec)
    with CampaignStore.open(p) as st:
        assert st.config_hash == config_hash(cfg) and st.config == cfg
        assert st.campaign_seed == 42 and st.n_runs == 5
        sv = st.software_versions
        assert sv["launchctl"] == launchctl.__version__ and sv["numpy"] == np.__version__ and sv["python"]
        back = st.get(0)
        assert back == rec
        th, yh = back.histories["h"]
        assert th.tobytes() == t.astype("<f4").tobytes() and yh.tobytes() == y.astype("<f4").tobytes()
        assert back.seed_sequence().generate_state(4).tobytes() == run_seed(42, 0).generate_state(4).tobytes()


# ------------------------------------------------------------------ records
def test_simresult_records_seed_and_config_hash(veh):
    r = simulate(veh, disturbances="all", seed=3, until=1.0)
    assert r.seed == 3 and r.config_hash == veh.config_hash() and r.disturbances == "aero,thrust,nozzle,wind"
    assert r.meta["vehicle"] == veh.name and r.until == "1"


def test_cli_json_records_seed_and_config_hash(cli_outputs, veh):
    doc = json.loads(cli_outputs[0])
    assert doc["seed"] == 3 and doc["config_hash"] == veh.config_hash()


def test_shipped_files_record_the_current_vehicle_hash(veh):
    for name in ("gains_pid_default.json", "gains_uir_default.json", "pitch_program_default.json"):
        doc = json.loads((DATA_DIR / name).read_text())
        assert doc.get("config_hash") == veh.config_hash(), name
        assert doc.get("design_hash") == veh.design_hash(), name  # what launchctl.apps.workspace checks


def test_linear_path_records_config_hash(lin_path, veh, tmp_path):
    lin_path.save(tmp_path / "p.npz")
    assert LinearPath.load(tmp_path / "p.npz").meta["config_hash"] == veh.config_hash()


def _has_versions(doc: dict) -> bool:
    blob = json.dumps({k: v for k, v in doc.items() if k not in ("version",)}, default=str)
    return launchctl.__version__ in blob and any(k in doc for k in ("versions", "software_versions"))


def test_gains_file_records_versions(tmp_path):
    save_gains(default_schedule("pid"), tmp_path / "g.json")
    doc = json.loads((tmp_path / "g.json").read_text())
    assert "config_hash" in doc and _has_versions(doc)


def test_pitch_program_file_records_versions(tmp_path):
    default_program().save(tmp_path / "p.json")
    doc = json.loads((tmp_path / "p.json").read_text())
    assert "config_hash" in doc and _has_versions(doc)


def test_linear_path_records_versions(lin_path, tmp_path):
    lin_path.save(tmp_path / "p.npz")
    assert _has_versions(LinearPath.load(tmp_path / "p.npz").meta)


def test_cli_json_records_versions(cli_outputs):
    assert _has_versions(json.loads(cli_outputs[0]))
