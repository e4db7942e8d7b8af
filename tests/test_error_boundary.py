"""One error boundary (issue 18): every failure of every command exits 2 with exactly one
stderr line naming the file or the option and the cause, never a traceback; an unexpected
error says "internal error" and points to ``--debug``, which shows the traceback; Ctrl-C
exits 130 with one line saying what was kept and how to resume.

File-system faults are real where the test can make them (a path through a regular file, a
read-only folder when not running as root) and stand-ins elsewhere (``os.fsync`` raising
ENOSPC, ``tempfile.mkstemp`` raising EROFS, SQLite raising "database or disk is full").
Every case is called in-process through :func:`launchctl.apps.cli.main`.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sqlite3
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import pytest

import launchctl.apps.cli
from launchctl.apps.cli import main


def _cli(capsys, argv):
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own usage errors
        rc = int(e.code) if e.code is not None else 0
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line(rc, err, *fragments, status=2):
    """Exit ``status``, exactly one stderr line starting ``lvctl:``, no traceback, each fragment in it."""
    assert rc == status, (rc, err)
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lvctl: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------ file-system faults
def test_output_under_a_read_only_folder(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: chmod does not make a folder read-only (the stand-in tests cover it)")
        rc, _, err = _cli(capsys, ["linearize", "--times", "5", "--out", str(ro / "p.npz")])
        _one_line(rc, err, str(ro / "p.npz"), "Permission denied")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_read_only_file_system_stand_in(capsys, tmp_path, monkeypatch):
    """EROFS when the temporary output file is created (a read-only mount)."""
    def erofs(*a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", erofs)
    rc, _, err = _cli(capsys, ["linearize", "--times", "5", "--out", str(tmp_path / "p.npz")])
    _one_line(rc, err, str(tmp_path / "p.npz"), "Read-only file system")
    assert list(tmp_path.iterdir()) == []


def test_full_file_system_stand_in(capsys, tmp_path, monkeypatch):
    """ENOSPC on the write itself (no file name in the OSError): the line names the file,
    the old file is intact and no temporary file is left."""
    target = tmp_path / "p.npz"
    target.write_bytes(b"old")

    def enospc(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", enospc)
    rc, _, err = _cli(capsys, ["linearize", "--times", "5", "--out", str(target), "--force"])
    _one_line(rc, err, str(target), "No space left on device", "ENOSPC")
    assert target.read_bytes() == b"old" and _leftovers(tmp_path) == []


def test_out_inside_a_regular_file(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    rc, _, err = _cli(capsys, ["linearize", "--times", "5", "--out", str(f / "p.npz")])
    _one_line(rc, err, "ConfigError", str(f), "is not a folder")
    # a folder made through a regular file: the OSError itself (NotADirectoryError) names it
    rc, _, err = _cli(capsys, ["verify", "--rrd", str(f / "sub")])
    _one_line(rc, err, str(f / "sub"), "Not a directory", "NotADirectoryError")
    assert f.read_text() == "x"


def test_out_is_an_existing_folder_or_study_out_a_file(capsys, tmp_path):
    d = tmp_path / "adir"
    d.mkdir()
    rc, _, err = _cli(capsys, ["linearize", "--times", "5", "--out", str(d), "--force"])
    _one_line(rc, err, "ConfigError", str(d), "is a folder")
    f = tmp_path / "afile"
    f.write_text("x")
    rc, _, err = _cli(capsys, ["study", "--out", str(f), "--quiet"])
    _one_line(rc, err, "ConfigError", str(f), "not a folder")
    assert f.read_text() == "x" and list(d.iterdir()) == []


def test_sqlite_error_names_the_store(capsys, tmp_path, monkeypatch):
    """A store write that SQLite refuses (full disk, read-only, locked) names the store."""
    import launchctl.campaign.runner as R
    import launchctl.verify.montecarlo as MC

    monkeypatch.setattr(MC, "run_one", _fake_run)

    def full(self, *a, **k):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(R.CampaignStore, "write_run", full)
    store = tmp_path / "s.db"
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "2", "--store", str(store), "--quiet"])
    _one_line(rc, err, f"campaign store {str(store)!r}", "database or disk is full", "sqlite3.OperationalError")


@pytest.mark.parametrize(("exc", "fragments"), [
    (MemoryError(), ("out of memory (MemoryError) in lvctl simulate", "--vehicle")),
    (json.JSONDecodeError("Expecting value", "x", 0), ("not valid JSON", "JSONDecodeError", "--vehicle")),
    (zipfile.BadZipFile("File is not a zip file"), ("corrupt or truncated .npz", "BadZipFile")),
    (IsADirectoryError(errno.EISDIR, "Is a directory", "/tmp/x"), ("'/tmp/x': Is a directory", "EISDIR")),
    (PermissionError(errno.EACCES, "Permission denied", "/tmp/y"), ("'/tmp/y': Permission denied", "EACCES")),
    (sqlite3.DatabaseError("file is not a database"), ("file is not a database", "sqlite3.DatabaseError")),
], ids=["memory", "json", "npz", "isadir", "permission", "sqlite"])
def test_every_error_class_is_one_line(capsys, monkeypatch, tmp_path, exc, fragments):
    def raises(a):
        raise exc

    monkeypatch.setattr(launchctl.apps.cli, "_cmd_simulate", raises)
    rc, _, err = _cli(capsys, ["simulate", "--until", "1", "--vehicle", str(tmp_path / "v.toml")])
    _one_line(rc, err, *fragments)


def test_internal_error_points_to_debug(capsys, monkeypatch):
    def broken(a):
        return {}["no such key"]

    monkeypatch.setattr(launchctl.apps.cli, "_cmd_simulate", broken)
    rc, _, err = _cli(capsys, ["simulate", "--until", "1"])
    _one_line(rc, err, "internal error (KeyError", "in lvctl simulate", "--debug")
    for argv in (["--debug", "simulate", "--until", "1"], ["simulate", "--until", "1", "--debug"]):
        rc, _, err = _cli(capsys, argv)
        assert rc == 2 and "Traceback (most recent call last)" in err and "in broken" in err, err
        last = err.strip().splitlines()[-1]
        assert last.startswith("lvctl: internal error (KeyError"), last


# ------------------------------------------------------------------ Ctrl-C in a campaign
_INTERRUPT_AT: list[int] = []


def _fake_run(index, seed_seq, config):
    """A fast stand-in of launchctl.verify.montecarlo.run_one (a record of the campaign's shape);
    raises KeyboardInterrupt at the indices in _INTERRUPT_AT (Ctrl-C during that run)."""
    if index in _INTERRUPT_AT:
        raise KeyboardInterrupt
    from launchctl.flight.guidance import BurnoutTarget
    from launchctl.verify.montecarlo import SUMMARY_KEYS
    from launchctl.verify.verification import VerificationRequirements

    req = VerificationRequirements.from_dict(config["requirements"])
    passes = {k: True for k in req.check({}, BurnoutTarget(), 0.14)}
    metrics = {k: 0.0 for k in SUMMARY_KEYS}
    metrics.update(status="done", noise_seed=index)
    return {"status": "done", "metrics": metrics, "passes": passes, "histories": {}}


def test_ctrl_c_in_a_campaign_is_130_with_the_resume_command(capsys, tmp_path, monkeypatch):
    import shlex

    import launchctl.verify.montecarlo as MC
    from launchctl.campaign import CampaignStore

    monkeypatch.setattr(MC, "run_one", _fake_run)
    _INTERRUPT_AT[:] = [2]
    try:
        store = tmp_path / "mc.sqlite"
        argv = ["montecarlo", "run", "--runs", "5", "--store", str(store), "--quiet", "--seed", "3"]
        rc, _, err = _cli(capsys, argv)
        line = _one_line(rc, err, "interrupted (Ctrl-C)", str(store), "keeps 2 of the 5 runs", "--resume",
                         status=130)
        with CampaignStore.open(store) as st:  # the integrity check of a damaged store would refuse it
            assert sorted(r.index for r in st.runs()) == [0, 1]
        resume = shlex.split(line.split("resume with: ", 1)[1])
        assert resume[0] == "lvctl" and resume[-1] == "--resume" and resume[1:-1] == argv
        _INTERRUPT_AT[:] = []
        rc, out, err = _cli(capsys, resume[1:])
        assert rc in (0, 1) and "5/5 runs" in out and "skipped 2 already stored" in out, (rc, out, err)
        with CampaignStore.open(store) as st:
            assert sorted(r.index for r in st.runs()) == [0, 1, 2, 3, 4]
        # --force is dropped from the resume command (it would delete the kept runs)
        _INTERRUPT_AT[:] = [1]
        rc, _, err = _cli(capsys, [*argv, "--force"])
        line = _one_line(rc, err, "keeps 1 of the 5 runs", status=130)
        assert "--force" not in line and line.endswith("--resume")
    finally:
        _INTERRUPT_AT[:] = []


def test_ctrl_c_before_the_store_exists(capsys, tmp_path, monkeypatch):
    import launchctl.verify.montecarlo as MC

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(MC, "campaign_config", interrupted)
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "5", "--store", str(tmp_path / "s.db")])
    _one_line(rc, err, "before the campaign store was created; nothing was written", status=130)


# ------------------------------------------------------------------ Dask schedulers that do not answer
def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class _SilentServer:
    """Accepts connections and sends nothing (an HTTP server waiting for its request)."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        try:
            while True:
                c, _ = self.sock.accept()
                self.conns.append(c)
        except OSError:
            pass

    def close(self) -> None:
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.mark.parametrize("kind", ["closed", "http", "inproc", "ucx", "tls"])
def test_dask_scheduler_that_does_not_answer(capsys, tmp_path, kind):
    pytest.importorskip("distributed")
    server = _SilentServer() if kind == "http" else None
    try:
        addr = {"closed": f"tcp://127.0.0.1:{_closed_port()}", "http": f"tcp://127.0.0.1:{server.port if server else 0}",
                "inproc": "inproc://10.0.0.1/1/1", "ucx": "ucx://127.0.0.1:1",
                "tls": f"tls://127.0.0.1:{_closed_port()}"}[kind]
        store = tmp_path / "s.db"
        t0 = time.perf_counter()
        rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "1", "--store", str(store), "--scheduler", addr])
        took = time.perf_counter() - t0
        _one_line(rc, err, "ConfigError", addr, "--scheduler", {"closed": "cannot connect", "http": "no Dask handshake",
                                                                "inproc": "no scheduler listens",
                                                                "ucx": "needs UCX", "tls": "TLS configuration"}[kind])
        assert not store.exists()
        assert took < 8.0, took  # not distributed's 10 s connect timeout plus its 20 s close at exit
    finally:
        if server is not None:
            server.close()


def test_ctrl_c_of_the_terminal_with_workers(tmp_path):
    """A real Ctrl-C (SIGINT to the whole process group, as a terminal sends it) during a
    campaign on 2 worker processes: exit 130, one line (no traceback from the parent or the
    workers), the store intact with the runs it reports, no worker left running."""
    import signal
    import subprocess
    import sys

    from launchctl.campaign import CampaignStore

    store = tmp_path / "mc.sqlite"
    cmd = [sys.executable, "-m", "launchctl", "montecarlo", "run", "--runs", "40", "--store", str(store),
           "--workers", "2", "--quiet"]
    # the child starts with SIGINT at its default, as under a terminal: a test run started in
    # the background of a non-interactive shell inherits SIGINT ignored (POSIX), and Python
    # then installs no KeyboardInterrupt handler at all
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        t0 = time.time()
        n = 0
        while time.time() - t0 < 120 and n < 1:  # at least one run committed
            time.sleep(0.5)
            if store.exists():
                try:
                    con = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=0.5)
                    n = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                    con.close()
                except sqlite3.Error:
                    pass
        assert p.poll() is None, "the campaign ended before the interrupt"
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted (Ctrl-C)" in lines[0] and "--resume" in lines[0], err
    with CampaignStore.open(store) as st:
        kept = len(list(st.runs()))
    assert f"keeps {kept} of the 40 runs" in lines[0] and 1 <= kept < 40, (kept, lines[0])
    left: list[str] = []
    for _ in range(50):  # no process of the campaign's session runs on (zombies awaiting their reaper aside)
        ps = subprocess.run(["ps", "-o", "pid=,stat=", "-s", str(p.pid)], capture_output=True, text=True).stdout
        left = [ln for ln in ps.splitlines() if ln.split() and not ln.split()[1].startswith("Z")]
        if not left:
            break
        time.sleep(0.1)
    assert left == [], left


# ---------------------------------------------------------------- a real small tmpfs
@pytest.fixture
def small_tmpfs(tmp_path):
    """A 64 KiB tmpfs at ``tmp_path/fs`` (mounting needs root: skipped elsewhere, where the
    stand-ins above cover the same paths)."""
    import subprocess

    fs = tmp_path / "fs"
    fs.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(fs)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield fs
    finally:
        subprocess.run(["umount", str(fs)], capture_output=True)


def test_a_real_full_file_system(capsys, small_tmpfs):
    """ENOSPC from a real 64 KiB file system: a linear path (a few hundred kB) and a campaign
    store end with one line naming the file and the cause, and leave no partial file; an old
    file that fits stays as it was."""
    target = small_tmpfs / "p.npz"
    target.write_bytes(b"old")
    rc, _, err = _cli(capsys, ["linearize", "--out", str(target), "--force"])  # 50 slices
    _one_line(rc, err, str(target), "No space left on device")
    assert target.read_bytes() == b"old" and _leftovers(small_tmpfs) == []
    store = small_tmpfs / "s.db"
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "3", "--store", str(store), "--workers", "1", "--quiet"])
    _one_line(rc, err, f"campaign store {str(store)!r}", "disk is full")  # (SQLite's words for ENOSPC)
    if store.exists():  # what was committed before the disk filled is a whole, checkable store
        from launchctl.campaign import CampaignStore

        with CampaignStore.open(store) as st:
            assert st.verify() < 3


def test_a_recording_on_a_real_full_file_system(capsys, small_tmpfs):
    """A recording on a full disk: one line naming the recording and the cause, no temporary
    file left, and none of Rerun's own log lines on stderr. (Rerun's file sink, which
    launchctl no longer uses, deadlocked here in 2 of 3 tries: the recording is built in
    memory and written as every output is.)"""
    target = small_tmpfs / "recordings"  # verify --rrd names a folder
    rc, _, err = _cli(capsys, ["verify", "--controller", "pid", "--rrd", str(target)])
    _one_line(rc, err, str(target / "verify_pid_estimated_seed1.rrd"), "No space left on device")
    assert "internal error" not in err and "ERROR" not in err
    assert [q for q in small_tmpfs.rglob("*") if q.is_file()] == []  # no partial recording
