"""Every writer of launchctl writes a temporary file in the target's folder and renames it
over the target, so a reader or a crash sees the old version or the new one, never half.

Two kinds of test:

* spy / fault injection (in this process): ``os.replace`` (and ``os.link`` for the
  campaign store) is wrapped; at the moment of the rename the temporary file must be in
  the same folder, hidden, hold the complete new content, and the target must still be
  the old version; when the rename fails the target is byte-identical to the old version
  and no temporary file is left behind. Writers: ``atomic_write_bytes``, ``save_gains``,
  ``GravityTurn.save``, ``LinearPath.save``, ``write_rrd``, ``write_margin_report``
  (every file of the report) and ``CampaignStore.create``.
* SIGKILL (a subprocess, ``tests/_helpers/kill_writer.py``, rewrites one target in a
  loop with two alternating versions over a good version 0): first it is killed while
  stalled just before the rename (temporary file complete): the target must still be
  version 0, byte for byte; then it is killed at random moments, several times: after
  each kill the target must load and be exactly one of the complete versions.
  Temporary files may remain (they show the kill came mid-write).
  For the SQLite campaign store a process writing runs is killed; the store must open,
  pass ``PRAGMA integrity_check`` and hold only complete runs (every run row with all its
  histories, bit for bit, and no orphan history rows), and the next process resumes it.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from launchctl.campaign.store import CampaignStore
from launchctl.flight.control import GainSchedule, load_gains, save_gains
from launchctl.flight.guidance import GravityTurn
from launchctl.io import atomic_write_bytes
from launchctl.linear.linearize import LinearPath
from launchctl.vehicle.config import load_vehicle

REPO = Path(__file__).resolve().parents[1]
HELPER = Path(__file__).parent / "_helpers" / "kill_writer.py"
_spec = importlib.util.spec_from_file_location("kill_writer", HELPER)
kw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(kw)  # type: ignore[union-attr]


def _temps(folder: Path, target: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(f".{target.name}.")]


# ============================================================== spy / fault injection
class _ReplaceSpy:
    """Wraps ``os.replace``: checks each rename with ``check(src, dst)`` first."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, check, fail: bool = False) -> None:
        self.real = os.replace
        self.calls: list[tuple[Path, Path]] = []
        self.check = check
        self.fail = fail
        monkeypatch.setattr(os, "replace", self)

    def __call__(self, src, dst, *a, **k):
        s, d = Path(os.fspath(src)), Path(os.fspath(dst))
        self.calls.append((s, d))
        assert s.resolve().parent == d.resolve().parent, "temporary file not in the target's folder"
        assert s.name.startswith(f".{d.name}."), f"temporary file {s.name} is not a hidden sibling of {d.name}"
        self.check(s, d)
        if self.fail:
            raise OSError(5, "injected rename failure")
        return self.real(src, dst, *a, **k)


def _small_schedule(scale: float) -> GainSchedule:
    return GainSchedule.constant([[scale, 0.1 * scale, 0.2 * scale, 0.02]] * 3)


@pytest.fixture(scope="module")
def sim_result():
    return kw.sim_result()


def _writers(sim_result):
    """name -> (write(version, path), load(path) -> comparable, expected(version))."""
    from launchctl.outputs.rerun_log import read_rrd_meta, write_rrd

    def rrd_write(v, p):
        write_rrd(p, sim_result, extra_meta={"v": v}, scene_rate_hz=1.0, blueprint=False)

    return {
        "atomic_write_bytes": (lambda v, p: atomic_write_bytes(p, kw.payload(v, 200_000)),
                               lambda p: Path(p).read_bytes(), lambda v: kw.payload(v, 200_000)),
        "save_gains": (lambda v, p: save_gains(_small_schedule(v + 1.0), p),
                       lambda p: load_gains(p).gains.tolist(), lambda v: _small_schedule(v + 1.0).gains.tolist()),
        "GravityTurn.save": (lambda v, p: GravityTurn(kick_rad=0.01 * (v + 1)).save(p),
                             lambda p: GravityTurn.load(p), lambda v: GravityTurn(kick_rad=0.01 * (v + 1))),
        "LinearPath.save": (lambda v, p: kw.linear_path(v).save(p),
                            lambda p: {k: x for k, x in LinearPath.load(p).meta.items() if k not in ("software_versions", "command")},
                            lambda v: kw.linear_path(v).meta),
        "write_rrd": (rrd_write, lambda p: read_rrd_meta(p)["extra"], lambda v: {"v": v}),
    }


WRITERS = ("atomic_write_bytes", "save_gains", "GravityTurn.save", "LinearPath.save", "write_rrd")


@pytest.mark.parametrize("name", WRITERS)
def test_writer_renames_a_complete_temporary_file(name, sim_result, tmp_path, monkeypatch):
    write, load, expected = _writers(sim_result)[name]
    target = tmp_path / f"out_{name}.bin"
    write(0, target)
    old_bytes = target.read_bytes()

    def check(src: Path, dst: Path) -> None:
        assert load(src) == expected(1), "the temporary file is not the complete new version at the rename"
        assert dst.read_bytes() == old_bytes, "the target changed before the rename"

    spy = _ReplaceSpy(monkeypatch, check)
    write(1, target)
    assert [d.resolve() for _, d in spy.calls] == [target.resolve()]
    assert load(target) == expected(1)
    assert _temps(tmp_path, target) == []


@pytest.mark.parametrize("name", WRITERS)
def test_failed_rename_leaves_old_version_and_no_temporary(name, sim_result, tmp_path, monkeypatch):
    write, load, expected = _writers(sim_result)[name]
    target = tmp_path / f"out_{name}.bin"
    write(0, target)
    old_bytes = target.read_bytes()
    _ReplaceSpy(monkeypatch, lambda s, d: None, fail=True)
    with pytest.raises(OSError, match="injected"):
        write(1, target)
    assert target.read_bytes() == old_bytes
    assert _temps(tmp_path, target) == []


def test_atomic_write_bytes_fsyncs_before_rename(tmp_path, monkeypatch):
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append("replace"), real_replace(a, b))[1])
    atomic_write_bytes(tmp_path / "f", b"x" * 1000)
    assert events == ["fsync", "replace"]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(q.relative_to(folder)): q.read_bytes() for q in sorted(folder.rglob("*")) if q.is_file()}


@pytest.fixture(scope="module")
def one_slice_result():
    from launchctl.design.synthesis import analyse
    from launchctl.linear.linearize import linearize_path
    from launchctl.verify.verification import default_schedule

    veh = load_vehicle()
    path = linearize_path(veh, [60.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyse(path, default_schedule("pid"))
    return veh, path, res


def test_margin_report_folder_is_swapped_in_whole(tmp_path, monkeypatch, one_slice_result):
    """The margin report folder is built beside its target and swapped in (issue 18: a kill
    during ``margins --report DIR --force`` left new PNGs beside the old JSON and HTML).
    A failure part way through writing leaves the old folder byte for byte; a finished
    report replaces every report file (a stale figure of the old report is gone) and keeps
    the user's own files; no temporary sibling remains either way."""
    from launchctl.outputs.margin_report import write_margin_report

    veh, path, res = one_slice_result
    out = tmp_path / "report"
    out.mkdir()
    for name in ("margin_report.json", "margin_report.md", "margin_report.html", "bending_modes_pid.png"):
        (out / name).write_bytes(b"old version\n")
    (out / "my_notes.txt").write_text("the reviewer's notes\n")
    (out / "extra").mkdir()
    (out / "extra" / "data.csv").write_text("1,2\n")
    before = _snapshot(out)
    real = Path.write_bytes
    calls = {"n": 0}

    def failing(self, data):  # the fourth file of the build fails (as a full disk would)
        calls["n"] += 1
        if calls["n"] == 4:
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", failing)
    with pytest.raises(Exception, match="No space left on device"):
        write_margin_report(out, path, {"pid": res}, veh, force=True)
    monkeypatch.setattr(Path, "write_bytes", real)
    assert _snapshot(out) == before  # the old folder, untouched
    assert sorted(q.name for q in tmp_path.iterdir()) == ["report"]  # no leftover sibling
    rep = write_margin_report(out, path, {"pid": res}, veh, force=True)
    after = _snapshot(out)
    assert after["my_notes.txt"] == b"the reviewer's notes\n" and after["extra/data.csv"] == b"1,2\n"
    assert "bending_modes_pid.png" not in after  # the old report's stale figure went with it
    written = {Path(p).name for k, p in rep.items() if k != "dir"}
    assert written | {"my_notes.txt", "extra/data.csv"} == set(after)
    assert json.loads(after["margin_report.json"])["config_hash"] == veh.config_hash()
    assert sorted(q.name for q in tmp_path.iterdir()) == ["report"]


PUBLISH_SLOWLY = """
import sys, time
from pathlib import Path
from launchctl.io import publish_folder

def build(tmp):
    for i in range(400):
        (tmp / f"fig{i:03d}.png").write_bytes(b"new" * 1000)
        if i == 5:
            Path(sys.argv[2]).write_text("writing")
        time.sleep(0.005)
    (tmp / "report.json").write_text("{}")

publish_folder(build, sys.argv[1], owned={f"fig{i:03d}.png" for i in range(400)} | {"report.json"})
"""


@pytest.mark.parametrize("when", ["while writing", "after the swap"])
def test_sigkill_while_a_folder_is_published(tmp_path, when):
    """SIGKILL of a process publishing a folder: the folder is the old one (killed while
    writing) or the new one (killed after), never a mix."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("old")
    (out / "fig000.png").write_bytes(b"old")
    flag = tmp_path / "flag"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", PUBLISH_SLOWLY, str(out), str(flag)], env=env)
    try:
        if when == "while writing":
            t_end = time.monotonic() + 60
            while not flag.exists():
                assert proc.poll() is None and time.monotonic() < t_end
                time.sleep(0.01)
            proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    snap = _snapshot(out)
    if when == "while writing":
        assert proc.returncode == -signal.SIGKILL
        assert snap == {"report.json": b"old", "fig000.png": b"old"}
    else:
        assert proc.returncode == 0
        assert len(snap) == 401 and snap["report.json"] == b"{}" and snap["fig000.png"] == b"new" * 1000
        assert sorted(q.name for q in tmp_path.iterdir()) == ["flag", "out"]


def test_campaign_store_created_complete_then_linked(tmp_path, monkeypatch):
    import sqlite3

    target = tmp_path / "c.db"
    linked: list[tuple[Path, Path]] = []
    real_link = os.link

    def link(src, dst, *a, **k):
        s, d = Path(src), Path(dst)
        assert s.parent == d.parent and s.name.startswith(f".{d.name}.")
        assert not d.exists()
        con = sqlite3.connect(f"file:{s}?mode=ro", uri=True)
        try:
            assert con.execute("SELECT COUNT(*) FROM campaign").fetchone()[0] == 1
        finally:
            con.close()
        linked.append((s, d))
        return real_link(src, dst, *a, **k)

    monkeypatch.setattr(os, "link", link)
    st = CampaignStore.create(target, {"name": "x"}, 1, 10)
    st.close()
    assert linked and not _temps(tmp_path, target)


# ============================================================== SIGKILL
def _spawn(mode: str, target: Path, stall: bool = False) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, str(HELPER), mode, str(target)] + (["stall"] if stall else []),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=target.parent)
    line = p.stdout.readline()  # type: ignore[union-attr]
    if line.strip() != b"started":
        p.kill()
        raise AssertionError(f"writer {mode} did not start: {line!r} {p.stderr.read()!r}")  # type: ignore[union-attr]
    if stall:
        line = p.stdout.readline()  # type: ignore[union-attr]
        assert line.strip() == b"stalled", (line, p.stderr.read())  # type: ignore[union-attr]
    return p


def _kill(p: subprocess.Popen) -> None:
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert p.returncode == -signal.SIGKILL, f"the writer ended by itself: {p.stderr.read()!r}"  # type: ignore[union-attr]


def _check_bytes(target: Path) -> int:
    data = target.read_bytes()
    assert data[:6] == b"LCKILL", "not a complete payload"
    v = int.from_bytes(data[6:8], "little")
    assert data == kw.payload(v), f"payload version {v} is partial or damaged"
    return v


def _check_gains(target: Path) -> int:
    s = load_gains(target)
    v = int(round(s.gains[0, 0, 0])) - 1
    ref = kw.schedule(v)
    assert np.array_equal(s.gains, ref.gains) and np.array_equal(s.t_s, ref.t_s)
    return v


def _check_program(target: Path) -> int:
    g = GravityTurn.load(target)
    v = int(round(g.kick_rad / 0.01)) - 1
    assert g == kw.program(v)
    return v


def _check_linpath(target: Path) -> int:
    lp = LinearPath.load(target)
    v = int(lp.meta["config_hash"].rsplit("-", 1)[1])
    ref = kw.linear_path(v)
    assert len(lp.slices) == len(ref.slices)
    for a, b in zip(lp.slices, ref.slices, strict=True):
        assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B) and a.data == b.data
    return v


def _check_rrd(target: Path, n: int) -> int:
    from launchctl.outputs.rerun_log import read_rrd_meta, read_rrd_scalars

    meta = read_rrd_meta(target)
    sc = read_rrd_scalars(target)
    assert sc["attitude/phi_deg"]["t"].size == n and sc["trajectory/position_km"]["values"].shape == (n, 3)
    return int(meta["extra"]["kill_version"])


KILLS = {  # mode: (number of kills, max delay after "started", s)
    "bytes": (6, 0.6),
    "gains": (3, 0.25),
    "program": (3, 0.25),
    "linpath": (3, 0.25),
    "rrd": (3, 1.0),
}


@pytest.mark.parametrize("mode", list(KILLS))
def test_sigkill_mid_write_leaves_a_complete_version(mode, tmp_path, sim_result):
    target = tmp_path / {"bytes": "blob.bin", "gains": "gains.json", "program": "prog.json",
                         "linpath": "path.npz", "rrd": "flight.rrd"}[mode]
    t_write = 0.0
    if mode == "bytes":
        t0 = time.perf_counter()
        atomic_write_bytes(target, kw.payload(0))
        t_write = time.perf_counter() - t0
        check = _check_bytes
    elif mode == "gains":
        save_gains(kw.schedule(0), target)
        check = _check_gains
    elif mode == "program":
        kw.program(0).save(target)
        check = _check_program
    elif mode == "linpath":
        kw.linear_path(0).save(target)
        check = _check_linpath
    else:
        from launchctl.outputs.rerun_log import write_rrd

        write_rrd(target, sim_result, extra_meta={"kill_version": 0})

        def check(p: Path) -> int:
            return _check_rrd(p, sim_result.t.size)
    assert check(target) == 0
    # a deterministic mid-write kill: temporary file complete, rename not yet done
    p = _spawn(mode, target, stall=True)
    _kill(p)
    assert check(target) == 0, "the old version changed before the rename"
    assert _temps(tmp_path, target), "the stalled writer left no temporary file"
    for q in _temps(tmp_path, target):
        q.unlink()
    n_kills, max_delay = KILLS[mode]
    max_delay = max(max_delay, 4.0 * t_write)  # a slow disk: leave time for whole writes too
    rng = random.Random(f"kill-{mode}")
    versions, mid_write = [], 0
    # bytes: keep killing (up to 12 times) until one kill has landed mid-write
    while len(versions) < n_kills or (mode == "bytes" and not (mid_write and set(versions) & {1, 2})
                                      and len(versions) < 12):
        before = set(_temps(tmp_path, target))
        p = _spawn(mode, target)
        time.sleep(rng.uniform(0.02, max_delay))
        _kill(p)
        versions.append(check(target))
        mid_write += bool(set(_temps(tmp_path, target)) - before)
        others = [q for q in tmp_path.iterdir() if q != target and not q.name.startswith(f".{target.name}.")]
        assert others == [], f"stray files next to the target: {others}"
    print(f"{mode}: versions after the kills {versions}, {mid_write}/{len(versions)} kills left a temporary file")
    for q in _temps(tmp_path, target):  # temporary files may remain after a kill: tidy up
        q.unlink()
    if mode == "bytes":
        assert mid_write >= 1, "no kill landed mid-write: the test did not exercise the atomicity"
        assert set(versions) & {1, 2}, "the writer never completed a write"


def test_sigkill_campaign_store_writer_keeps_only_complete_runs(tmp_path):
    target = tmp_path / "campaign.db"
    CampaignStore.create(target, kw.store_config(), kw.STORE_SEED, kw.STORE_RUNS).close()
    rng = random.Random("kill-store")
    counts = []
    for _ in range(4):
        p = _spawn("store", target)
        time.sleep(rng.uniform(0.05, 0.4))
        _kill(p)
        with CampaignStore.open(target) as st:
            assert st.integrity_ok()
            assert st.config_hash and st.campaign_seed == kw.STORE_SEED
            done = st.done_indices()
            assert done == set(range(len(done))), "runs are not a prefix: a run went missing"
            orphans = st.conn.execute(
                "SELECT COUNT(*) FROM histories WHERE run_index NOT IN (SELECT run_index FROM runs)").fetchone()[0]
            assert orphans == 0
            per_run = st.conn.execute(
                "SELECT COUNT(*) FROM runs r WHERE (SELECT COUNT(*) FROM histories h "
                "WHERE h.run_index = r.run_index) != ?", (len(kw.STORE_NAMES),)).fetchone()[0]
            assert per_run == 0, "a run row without all its histories"
            n = len(done)
            for i in sorted({0, n // 2, max(n - 1, 0)} & done):
                assert st.get(i, histories=True) == kw.store_record(i)
            counts.append(n)
    print(f"store: runs after each kill {counts}")
    assert counts == sorted(counts) and counts[-1] > counts[0] > 0
