"""Corrupted artifacts and campaign-store integrity (issue 18, a hostile user's files).

Every damaged file must end in a :class:`launchctl.errors.ConfigError` whose message names
the file and the rule broken (the slice and matrix, the key, or the run and field): never
a traceback from numpy, sqlite3 or json, never a hang, never a huge allocation.

A. Linear path files (``LinearPath.load`` / ``save``), gains files (``load_gains``) and
   pitch programs (``GravityTurn.load``): non-finite values, wrong shapes, missing keys,
   headers claiming huge arrays, oversized and non-regular files.
B. Campaign stores (``CampaignStore.open`` and its readers, ``summarize``, ``replay_run``,
   ``run_campaign(resume=True)`` and ``lvctl montecarlo report/replay/run --resume``): a
   malformed page, bad JSON, a bad seed, a damaged history blob, a damaged campaign row or
   schema; and the single-writer lock.

Each artifact is built valid and small in ``tmp_path``, then damaged.
"""

from __future__ import annotations

import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from launchctl.campaign import (
    CampaignStore,
    RunRecord,
    replay_run,
    run_campaign,
    run_seed,
    summarize,
)
from launchctl.campaign.store import StoreLock
from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule, load_gains, save_gains
from launchctl.flight.guidance import GravityTurn
from launchctl.linear.linearize import PATH_SHAPES, REQUIRED_DATA, LinearPath, linearize_path

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


# ====================================================================== A. linear paths
@pytest.fixture(scope="module")
def lin_file(tmp_path_factory):
    """A valid two-slice linear path file (with the flight-computer linearization)."""
    p = tmp_path_factory.mktemp("lin") / "good.npz"
    linearize_path(times=[20.0, 60.0]).save(p)
    return p


def _members(src: Path) -> dict[str, np.ndarray]:
    with np.load(src, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _doc(arrays: dict[str, np.ndarray]) -> dict:
    return json.loads(bytes(arrays["meta_json"]).decode())


def _write_npz(dst: Path, arrays: dict[str, np.ndarray], doc: dict | None = None) -> Path:
    if doc is not None:
        arrays = dict(arrays, meta_json=np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    dst.write_bytes(buf.getvalue())
    return dst


def _load_error(p: Path) -> str:
    with pytest.raises(ConfigError) as info:
        LinearPath.load(p)
    msg = info.value.message
    assert f"linear path file {str(p)!r}" in msg, msg
    return msg


@pytest.mark.parametrize("member, index, value, expect", [
    ("s1_A", (3, 4), np.nan, "slice 1: matrix A must be finite (holds NaN or inf)"),
    ("s0_B", (0, 0), np.inf, "slice 0: matrix B must be finite (holds NaN or inf)"),
    ("s0_C", (2, 1), -np.inf, "slice 0: matrix C must be finite"),
    ("s1_x0", (5,), np.nan, "slice 1: matrix x0 must be finite"),
    ("s1_fc_err_ref", (0, 0), np.nan, "slice 1: flight-computer matrix err_ref must be finite"),
])
def test_linear_path_non_finite_matrix(lin_file, tmp_path, member, index, value, expect):
    """NaN/inf in A or B made `design` and `margins` hang: refused on load, slice and matrix named."""
    arrays = _members(lin_file)
    a = arrays[member].copy()
    a[index] = value
    arrays[member] = a
    msg = _load_error(_write_npz(tmp_path / "bad.npz", arrays))
    assert expect in msg, msg


@pytest.mark.parametrize("key", sorted(PATH_SHAPES))
def test_linear_path_wrong_shape_of_every_array(lin_file, tmp_path, key):
    """A C (or any other array) of the wrong shape was accepted: every array is checked
    against the named signals (LIN_STATES, LIN_INPUTS, LIN_OUTPUTS, FC_KEYS)."""
    arrays = _members(lin_file)
    want = PATH_SHAPES[key]
    bad = tuple(d + 1 if j == 0 else d for j, d in enumerate(want))
    arrays[f"s1_{key}"] = np.zeros(bad)
    msg = _load_error(_write_npz(tmp_path / "shape.npz", arrays))
    assert "slice 1" in msg and f"s1_{key} must have shape {want}, has {bad}" in msg, msg
    signals = {"A": "15 states dx_E..dzeta_R", "B": "9 inputs", "C": "10 outputs psi..airspeed", "D": "9 inputs",
               "x0": "16 full nominal states", "u0": "9 inputs", "fc_guid_x": "6 references", "fc_guid_w": "wind",
               "fc_err_meas": "6 measurements", "fc_err_ref": "6 errors", "fc_ref0": "6 references",
               "fc_guid_s": "guidance states"}
    assert signals[key] in msg, msg


def test_linear_path_wrong_dtype(lin_file, tmp_path):
    arrays = _members(lin_file)
    arrays["s0_A"] = np.full((15, 15), "x")
    msg = _load_error(_write_npz(tmp_path / "str.npz", arrays))
    assert "slice 0: s0_A must hold real numbers" in msg, msg


@pytest.mark.parametrize("key", sorted(REQUIRED_DATA))
def test_linear_path_missing_required_data_key(lin_file, tmp_path, key):
    """A missing t_s (or any required operating-point key) gave KeyError."""
    arrays = _members(lin_file)
    doc = _doc(arrays)
    del doc["data"][1][key]
    msg = _load_error(_write_npz(tmp_path / "nokey.npz", arrays, doc))
    assert f"slice 1: data.{key} must be a finite number, got None" in msg, msg


@pytest.mark.parametrize("drop, expect", [
    ("s1_D", "slice 1 is incomplete (s1_D missing)"),
    ("s0_fc_ref0", "slice 0: flight-computer linearization damaged (s0_fc_ref0 missing)"),
    ("meta_json", "not a launchctl linear path (meta_json missing)"),
])
def test_linear_path_missing_member(lin_file, tmp_path, drop, expect):
    arrays = _members(lin_file)
    del arrays[drop]
    msg = _load_error(_write_npz(tmp_path / "drop.npz", arrays))
    assert expect in msg, msg


@pytest.mark.parametrize("edit, expect", [
    (lambda d: d["data"][0].update(J_s_kgm2=0.0), "slice 0: data.J_s_kgm2 must be > 0, got 0.0"),
    (lambda d: d["data"][1].update(mach="fast"), "slice 1: data.mach must be a finite number, got 'fast'"),
    (lambda d: d["data"][1].update(dynamic_pressure_Pa=float("inf")), "slice 1: data.dynamic_pressure_Pa must be a finite"),
    (lambda d: d["data"][0].update(poles_real=[1.0]), "slice 0: data.poles_real must be a list of 15 numbers"),
    (lambda d: d["data"][1].update(t_s=d["data"][0]["t_s"]), "slice 1: t_s must increase from slice to slice"),
    (lambda d: d["data"].__setitem__(0, [1, 2]), "slice 0: its data record must be a table"),
    (lambda d: d.update(n=3), "n must be the number of slices"),
    (lambda d: d.update(n=10**9), "n must be the number of slices (1 to 10000)"),
    (lambda d: d.update(meta=[1]), "meta must be a table, got list"),
    (lambda d: d["meta"].update(nozzle={"servo_bandwidth_rad_s": [25.0]}),
     "meta.nozzle.servo_bandwidth_rad_s must be a finite number"),
    (lambda d: d["meta"].update(config_hash=7), "meta.config_hash must be a string"),
    (lambda d: d.update(outputs=["theta"]), "outputs must be psi, theta, phi"),
])
def test_linear_path_bad_data_and_meta(lin_file, tmp_path, edit, expect):
    arrays = _members(lin_file)
    doc = _doc(arrays)
    edit(doc)
    msg = _load_error(_write_npz(tmp_path / "data.npz", arrays, doc))
    assert expect in msg, msg


def _with_header(src: Path, dst: Path, member: str, shape: tuple[int, ...], descr: str) -> Path:
    """Copy ``src`` with ``member``'s .npy header claiming ``shape`` (and almost no data)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == member + ".npy":
                hdr = io.BytesIO()
                np.lib.format.write_array_header_1_0(hdr, {"descr": descr, "fortran_order": False, "shape": shape})
                data = hdr.getvalue() + b"\0" * 64
            zout.writestr(item, data)
    return dst


@pytest.mark.parametrize("member, shape, descr, expect", [
    ("s0_A", (10**6, 10**6), "<f8", "s0_A must have shape (15, 15), has (1000000, 1000000)"),
    ("s1_fc_guid_x", (10**12,), "<f8", "s1_fc_guid_x must have shape (6, 15), has (1000000000000,)"),
    ("meta_json", (10**12,), "|u1", "meta_json must be at most 64 MiB of uint8 text"),
    ("meta_json", (60_000_000,), "<U1000", "meta_json must be at most 64 MiB of uint8 text"),
])
def test_linear_path_huge_header_refused_before_allocation(lin_file, tmp_path, member, shape, descr, expect):
    """An npy header claiming 10^12 elements tried to allocate 7 TiB."""
    bad = _with_header(lin_file, tmp_path / "huge.npz", member, shape, descr)
    tracemalloc.start()
    try:
        msg = _load_error(bad)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert expect in msg, msg
    assert peak < 64 << 20, f"{peak / 2**20:.0f} MiB allocated while refusing the file"


def test_linear_path_oversized_and_special_files(lin_file, tmp_path):
    big = tmp_path / "big.npz"
    with open(big, "wb") as f:  # sparse: no disk used
        f.write(lin_file.read_bytes())
        f.truncate((64 << 20) + 1)
    assert "is larger than the 64 MiB limit" in _load_error(big)
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)  # reading it would block forever
    assert "is not a regular file" in _load_error(fifo)
    assert "is not a regular file" in _load_error(tmp_path)
    with pytest.raises(ConfigError, match="linear path file '/dev/zero' is not a regular file"):
        LinearPath.load("/dev/zero")
    assert "does not exist" in _load_error(tmp_path / "missing.npz")


def test_linear_path_save_refuses_what_load_would_refuse(lin_file, tmp_path):
    path = LinearPath.load(lin_file)
    path.slices[1].A[0, 0] = np.nan
    out = tmp_path / "out.npz"
    with pytest.raises(ConfigError, match=r"linear path file '.*out\.npz': slice 1: matrix A must be finite"):
        path.save(out)
    path.slices[1].A[0, 0] = 0.0
    path.slices[0].C = np.zeros((9, 15))
    with pytest.raises(ConfigError, match=r"slice 0: matrix C must have shape \(10, 15\), has \(9, 15\)"):
        path.save(out)
    assert not out.exists() and not list(tmp_path.iterdir())


# ---------------------------------------------------------------------- gains and programs
@pytest.fixture()
def gains_doc(tmp_path):
    t = np.array([0.0, 50.0, 100.0])
    p = tmp_path / "ok.json"
    save_gains(GainSchedule(t, np.ones((3, 4, t.size)), "pid"), p)
    return json.loads(p.read_text())


@pytest.mark.parametrize("edit, expect", [
    (lambda d: d["loops"]["x"]["kp"].__setitem__(1, float("nan")), "gains.x.kp[1] must be finite, got nan"),
    (lambda d: d["loops"]["y"]["kd"].__setitem__(0, float("inf")), "gains.y.kd[0] must be finite"),
    (lambda d: d.update(t_s=[0.0, float("nan"), 100.0]), "gains.t_s[1] must be finite"),
    (lambda d: d["loops"]["z"]["ki"].pop(), "gains.z.ki must be a list of 3 values (one per time in gains.t_s)"),
    (lambda d: d["loops"].pop("y"), "gains.loops.y is missing"),
    (lambda d: d["loops"]["x"].pop("tf"), "gains.x.tf is missing"),
    (lambda d: d.pop("t_s"), "gains.t_s must be a non-empty list"),
    (lambda d: d.update(t_s=[float(i) for i in range(100_001)]), "gains.t_s must hold at most 100000 times"),
])
def test_gains_file_damage(gains_doc, tmp_path, edit, expect):
    edit(gains_doc)
    p = tmp_path / "g.json"
    p.write_text(json.dumps(gains_doc))
    with pytest.raises(ConfigError) as info:
        load_gains(p)
    assert str(p) in info.value.message and expect in info.value.message, info.value.message


def test_gains_file_size_and_kind(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.write(b"{")
        f.truncate((16 << 20) + 1)
    with pytest.raises(ConfigError, match=r"gains file '.*big\.json' is larger than the 16 MiB limit"):
        load_gains(big)
    fifo = tmp_path / "g.json"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match=r"gains file '.*g\.json' is not a regular file"):
        load_gains(fifo)


@pytest.fixture()
def program_doc(tmp_path):
    p = tmp_path / "ok.json"
    GravityTurn(path_gain=1.0, nominal_path_t_s=(0.0, 1.0, 2.0), nominal_path_angle_rad=(0.0, 0.01, 0.02)).save(p)
    return json.loads(p.read_text())


@pytest.mark.parametrize("edit, expect", [
    (lambda d: d["gravity_turn"].update(kick_rad=float("nan")), "guidance.kick_rad must be finite, got nan"),
    (lambda d: d["gravity_turn"]["nominal_path_angle_rad"].__setitem__(1, float("inf")),
     "guidance.nominal_path_angle_rad[1] must be finite"),
    (lambda d: d["gravity_turn"].pop("t_kick_s"), "guidance.t_kick_s is missing"),
    (lambda d: d["gravity_turn"].update(blend_s="long"), "guidance.blend_s must be a number"),
    (lambda d: d["gravity_turn"]["nominal_path_t_s"].pop(),
     "guidance.nominal_path_t_s and nominal_path_angle_rad must have the same length"),
    (lambda d: d["gravity_turn"].update(nominal_path_t_s=[0.0] * 100_001),
     "guidance.nominal_path_t_s must have at most 100000 rows"),
    (lambda d: d.pop("gravity_turn"), "not a launchctl pitch program"),
])
def test_pitch_program_damage(program_doc, tmp_path, edit, expect):
    edit(program_doc)
    p = tmp_path / "prog.json"
    p.write_text(json.dumps(program_doc))
    with pytest.raises(ConfigError) as info:
        GravityTurn.load(p)
    assert str(p) in info.value.message and expect in info.value.message, info.value.message


def test_pitch_program_size_and_kind(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate((16 << 20) + 1)
    with pytest.raises(ConfigError, match=r"pitch program '.*big\.json' is larger than the 16 MiB limit"):
        GravityTurn.load(big)
    with pytest.raises(ConfigError, match="pitch program '/dev/zero' is not a regular file"):
        GravityTurn.load("/dev/zero")


# ====================================================================== B. campaign stores
SEED = 11
N_RUNS = 6
CONFIG = {"name": "corrupt-test", "limit": 2.0}


def fabricated_run(index: int, seed_seq: np.random.SeedSequence, config: dict) -> dict:
    """A trivial deterministic run function (picklable, replays exactly)."""
    rng = np.random.default_rng(seed_seq)
    x = float(rng.normal())
    t = np.linspace(0.0, 1.0, 25)
    return {"status": "ok" if abs(x) < 3 else "high", "metrics": {"x": x, "nan": float("nan"), "tag": f"r{index}"},
            "passes": {"small": abs(x) < config["limit"]},
            "histories": {"h": (t, x * t), "k": (t, np.column_stack([t, -t]))}}


def _store(path: Path, n_done: int = N_RUNS) -> Path:
    """A small store of N_RUNS runs with the first ``n_done`` written (complete by default)."""
    with CampaignStore.create(path, CONFIG, SEED, N_RUNS) as st:
        for i in range(n_done):
            ss = run_seed(SEED, i)
            st.write_run(i, RunRecord.from_result(i, ss, fabricated_run(i, ss, CONFIG)))
    assert not path.with_name(path.name + "-wal").exists()  # all in the main file
    return path


@pytest.fixture()
def store(tmp_path):
    return _store(tmp_path / "c.db")


def _sql(path: Path, statement: str, args: tuple = ()) -> None:
    con = sqlite3.connect(path)
    try:
        con.execute(statement, args)
        con.commit()
    finally:
        con.close()


def _every_reader_refuses(path: Path, expect: str) -> None:
    """open, summarize, replay_run and a resume: the same ConfigError naming the file."""
    readers = {
        "open": lambda: CampaignStore.open(path).close(),
        "summarize": lambda: summarize(path),
        "replay": lambda: replay_run(fabricated_run, path, 1),
        "resume": lambda: run_campaign(fabricated_run, CONFIG, n_runs=N_RUNS, campaign_seed=SEED,
                                       store_path=path, resume=True, quiet=True),
    }
    for name, read in readers.items():
        with pytest.raises(ConfigError) as info:
            read()
        msg = info.value.message
        assert msg.startswith(f"campaign store {str(path)!r} is damaged: "), (name, msg)
        assert expect in msg, (name, msg)
    assert not path.with_name(path.name + ".lock").exists()


def _page_of(path: Path, table: str) -> tuple[int, int]:
    con = sqlite3.connect(path)
    try:
        root = con.execute("SELECT rootpage FROM sqlite_master WHERE name = ?", (table,)).fetchone()[0]
        size = con.execute("PRAGMA page_size").fetchone()[0]
    finally:
        con.close()
    return (root - 1) * size, size


def test_store_intact_is_accepted(store):
    with CampaignStore.open(store) as st:
        assert st.verify() == N_RUNS
        assert st.get(2) == RunRecord.from_result(2, run_seed(SEED, 2), fabricated_run(2, run_seed(SEED, 2), CONFIG))
    with CampaignStore.open(store) as st:
        assert replay_run(fabricated_run, st, 3) == st.get(3)
    s = run_campaign(fabricated_run, CONFIG, n_runs=N_RUNS, campaign_seed=SEED, store_path=store,
                     resume=True, quiet=True)
    assert s.complete and s.n_new == 0


def test_store_malformed_page(store):
    """A malformed page gave sqlite3 tracebacks in report/replay and a 'complete' resume."""
    off, size = _page_of(store, "runs")
    raw = bytearray(store.read_bytes())
    raw[off:off + 64] = b"\x55" * 64  # the b-tree page header of the runs table
    store.write_bytes(bytes(raw))
    _every_reader_refuses(store, "SQLite: database disk image is malformed")


def test_store_truncated_file(store):
    raw = store.read_bytes()
    store.write_bytes(raw[: len(raw) // 2])
    _every_reader_refuses(store, "SQLite: database disk image is malformed")


@pytest.mark.parametrize("column, value, expect", [
    ("metrics", "{not json", "run 4: metrics is not valid JSON"),
    ("metrics", "[1, 2]", "run 4: metrics must be a JSON object, got list"),
    ("metrics", "[" * 100_000 + "]" * 100_000, "run 4: metrics is not valid JSON"),
    ("passes", '{"small": 1}', "run 4: passes['small'] must be true or false"),
    ("passes", "{oops", "run 4: passes is not valid JSON"),
    ("seed_entropy", "{", "run 4: seed_entropy is not valid JSON"),
    ("status", None, "run 4: status must be text, got bytes"),
])
def test_store_bad_json_field(store, column, value, expect):
    """Bad JSON in a field gave json tracebacks in report, replay and resume."""
    if value is None:
        _sql(store, "UPDATE runs SET status = x'00' WHERE run_index = 4")
    else:
        _sql(store, f"UPDATE runs SET {column} = ? WHERE run_index = 4", (value,))
    _every_reader_refuses(store, expect)
    # the readers of an already-open store name the record too (no json/int/reshape errors)
    with CampaignStore.open(store, verify=False) as st:
        with pytest.raises(ConfigError, match="run 4: "):
            st.get(4)
        with pytest.raises(ConfigError, match="run 4: "):
            list(st.runs())


@pytest.mark.parametrize("seed, expect", [
    ({"entropy": "x", "spawn_key": [2], "pool_size": 4}, "run 2: seed_entropy must be the campaign's seed of run 2"),
    ({"entropy": SEED, "spawn_key": [2], "pool_size": 10**9}, "run 2: seed_entropy must be the campaign's seed"),
    ({"entropy": SEED, "spawn_key": [3], "pool_size": 4}, "run 2: seed_entropy must be the campaign's seed"),
    ({"entropy": SEED}, "run 2: seed_entropy must hold entropy, spawn_key and pool_size"),
    ([SEED, 2], "run 2: seed_entropy must be a JSON object, got list"),
])
def test_store_bad_seed_record(store, seed, expect):
    """A bad seed record gave int()/SeedSequence tracebacks (or a 7-GiB pool) on replay."""
    _sql(store, "UPDATE runs SET seed_entropy = ? WHERE run_index = 2", (json.dumps(seed),))
    _every_reader_refuses(store, expect)


@pytest.mark.parametrize("statement, expect", [
    ("UPDATE campaign SET campaign_seed = 'abc'", "campaign: campaign_seed must be a decimal integer >= 0"),
    ("UPDATE campaign SET n_runs = 1000000000000", "campaign: n_runs must be an integer in [1, 100000000]"),
    ("UPDATE campaign SET config = '{\"name\": \"other\"}'", "campaign: config does not hash to config_hash"),
    ("UPDATE campaign SET config = '{oops'", "campaign: config is not valid JSON"),
    ("UPDATE campaign SET software_versions = '['", "campaign: software_versions is not valid JSON"),
    ("UPDATE campaign SET n_runs = 3", "a run row has run_index 3 (must be an integer in [0, 3))"),
    ("ALTER TABLE runs DROP COLUMN finished_utc", "schema: table runs must have the columns"),
    ("DROP TABLE histories", "schema: table histories is missing"),
])
def test_store_damaged_campaign_row_or_schema(store, statement, expect):
    _sql(store, statement)
    _every_reader_refuses(store, expect)


@pytest.mark.parametrize("statement, expect", [
    ("UPDATE histories SET y = x'0102' WHERE run_index = 3 AND name = 'h'",
     "run 3: history 'h': y holds 2 bytes, its header says 100 (shape [25] float32)"),
    ("UPDATE histories SET y_shape = '[1000000000000]' WHERE run_index = 3 AND name = 'h'",
     "run 3: history 'h': y_shape must be [25] or [25, K]"),
    ("UPDATE histories SET n = 10 WHERE run_index = 3 AND name = 'k'", "run 3: history 'k': y_shape must be [10]"),
    ("UPDATE histories SET dtype = '<f8' WHERE run_index = 3 AND name = 'k'", "run 3: history 'k': dtype must be '<f4'"),
    ("UPDATE histories SET t = 'text' WHERE run_index = 3 AND name = 'h'", "run 3: history 'h': t and y must be blobs"),
    ("UPDATE histories SET run_index = 5 WHERE run_index = 3 AND name = 'h'",
     "run 3: its histories ('k') differ from what was written (SHA-256 digest mismatch)"),
    ("DELETE FROM runs WHERE run_index = 3", "a history 'h' belongs to run 3, which is not in the store"),
])
def test_store_damaged_history_record(tmp_path, statement, expect):
    store = _store(tmp_path / "c.db", n_done=5)  # run 5 not written
    _sql(store, statement)
    _every_reader_refuses(store, expect)


def test_store_corrupted_history_blob_bytes(store):
    """A history blob damaged in the file (same length) let --resume report the campaign
    complete, exit 0: the digest of the run's histories catches it."""
    con = sqlite3.connect(store)
    blob = con.execute("SELECT y FROM histories WHERE run_index = 4 AND name = 'h'").fetchone()[0]
    con.close()
    raw = bytearray(store.read_bytes())
    at = raw.find(blob)
    assert at > 0 and raw.find(blob, at + 1) < 0
    raw[at + 9] ^= 0x40
    store.write_bytes(bytes(raw))
    _every_reader_refuses(store, "run 4: its histories ('h', 'k') differ from what was written "
                                 "(SHA-256 digest mismatch)")


def _cli(capsys, argv: list[str]) -> tuple[int, str]:
    from launchctl.apps.cli import main

    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


def test_cli_report_replay_resume_refuse_a_damaged_store(tmp_path, capsys):
    """`lvctl montecarlo report/replay/run --resume` on damaged stores: exit 2, one line naming
    the store and the record (was a traceback, or for resume exit 0 "complete")."""
    from launchctl.verify.montecarlo import campaign_config

    cfg = campaign_config("pid")
    p = tmp_path / "mc.db"
    with CampaignStore.create(p, cfg, 1, 3) as st:
        for i in range(3):
            ss = run_seed(1, i)
            st.write_run(i, RunRecord.from_result(i, ss, fabricated_run(i, ss, {"limit": 2.0})))
    _sql(p, "UPDATE histories SET y = x'00' WHERE run_index = 1 AND name = 'h'")
    expect = f"campaign store {str(p)!r} is damaged: run 1: history 'h': y holds 1 bytes"
    for argv in (["montecarlo", "report", str(p), "--out", str(tmp_path / "rep")],
                 ["montecarlo", "replay", str(p), "--run", "0"],
                 ["montecarlo", "run", "--store", str(p), "--runs", "3", "--seed", "1", "--resume", "--quiet"]):
        rc, err = _cli(capsys, argv)
        assert rc == 2 and err.startswith("lvctl: ") and err.count("\n") == 1, (argv, rc, err)
        assert expect in err and "Traceback" not in err, (argv, err)
    assert not (tmp_path / "rep").exists()


# ---------------------------------------------------------------------- single writer
def test_second_writer_in_this_process_is_refused(store):
    with StoreLock(store) as lock:
        assert lock.path.read_text().strip() == str(os.getpid())
        for kw in ({"resume": True}, {"force": True}):
            with pytest.raises(ConfigError, match=rf"campaign store {str(store)!r} is being written by another "
                                                  rf"campaign \(pid {os.getpid()}, lock file"):
                run_campaign(fabricated_run, CONFIG, n_runs=N_RUNS, campaign_seed=SEED, store_path=store,
                             quiet=True, **kw)
    assert not lock.path.exists()  # released and removed
    with CampaignStore.open(store) as st:
        assert st.verify() == N_RUNS  # the refused writers changed nothing


def test_second_writer_process_is_refused_and_a_dead_writers_lock_is_taken_over(tmp_path):
    """A campaign writing a store holds its lock; a second campaign gets a clear refusal
    naming the writer's pid; after the writer is SIGKILLed the lock is free again."""
    sys.path.insert(0, str(TESTS))
    try:
        import _campaign_dummy as dummy
    finally:
        sys.path.remove(str(TESTS))
    dummy_run = dummy.dummy_run
    cfg = dict(dummy.CONFIG, sleep_s=0.05)
    store = tmp_path / "busy.db"
    code = (f"import sys; sys.path.insert(0, {str(TESTS)!r}); import _campaign_dummy as d; "
            f"d.main({str(store)!r}, 2000, 5, 1, {json.dumps(cfg)!r})")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=str(REPO), env=env, stderr=subprocess.PIPE)
    try:
        t_end = time.monotonic() + 40.0
        while True:  # until the writer has stored a run (it holds the lock from before the store exists)
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < t_end, "the campaign did not start in time"
            try:
                with CampaignStore.open(store, verify=False) as st:
                    if len(st):
                        break
            except ConfigError:
                pass
            time.sleep(0.05)
        with pytest.raises(ConfigError, match=rf"is being written by another campaign \(pid {proc.pid}, lock file"):
            run_campaign(dummy_run, cfg, n_runs=2000, campaign_seed=5, store_path=store, resume=True, quiet=True)
        with pytest.raises(ConfigError, match=rf"\(pid {proc.pid}, "):
            run_campaign(dummy_run, cfg, n_runs=10, campaign_seed=5, store_path=store, force=True, quiet=True)
        with CampaignStore.open(store) as st:  # a reader is not refused, and sees a consistent store
            assert st.verify() >= 1
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the writer dies holding the lock
        proc.wait(timeout=10)
        proc.stderr.close()
    lock = StoreLock(store)
    assert lock.path.exists()  # a stale file, but no stale lock
    lock.acquire()
    assert lock.path.read_text().strip() == str(os.getpid())
    lock.release()
    with CampaignStore.open(store) as st:
        assert 1 <= st.verify() < 2000
