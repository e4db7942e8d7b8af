"""Worker processes die with their parent (issue 18, "Workers die with their parent").

* The real command: ``lvctl montecarlo run --runs 40 --workers 2`` (forkserver pool) is
  SIGKILLed once both workers run; every process it started (the fork server, both workers,
  the resource tracker) must be gone within 5 s. Before the fix all four were still
  running 15 s later.
* Each start method (fork: the joint design's pool; forkserver: the campaign's and the
  confirmation's; spawn: the fallback where forkserver is missing) with launchctl's pool
  initializer (:func:`launchctl.design.blas.worker_init`), once with the kernel's
  parent-death signal and once with the portable watchdog thread alone, the workers busy in
  a GIL-holding loop when their owner is SIGKILLed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
LVCTL = Path(sys.executable).with_name("lvctl")

try:
    import psutil
except ImportError:  # pragma: no cover - psutil is usually installed
    psutil = None


def _proc_stat(pid: int) -> tuple[int, str, int] | None:
    """(ppid, state, start time) of a process from /proc, or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), fields[0], int(fields[19])


def _descendants(pid: int) -> list[tuple[int, object]]:
    """Every descendant of ``pid`` as (pid, identity); the identity tells a reused pid apart."""
    if psutil is not None:
        try:
            return [(c.pid, c) for c in psutil.Process(pid).children(recursive=True)]
        except psutil.NoSuchProcess:
            return []
    table = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (st := _proc_stat(int(d.name))) is not None:
            table[int(d.name)] = st
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c, (ppid, _, start) in table.items():
            if ppid == p:
                out.append((c, start))
                todo.append(c)
    return out


def _alive(pid: int, ident: object) -> bool:
    if psutil is not None:
        try:
            return ident.is_running() and ident.status() != psutil.STATUS_ZOMBIE  # type: ignore[attr-defined]
        except psutil.NoSuchProcess:
            return False
    st = _proc_stat(pid)
    return st is not None and st[2] == ident and st[1] not in ("Z", "X")


def _survivors_after_kill(proc: subprocess.Popen, procs: list[tuple[int, object]],
                          limit_s: float = 5.0) -> tuple[list[int], float]:
    """SIGKILL ``proc``; wait until none of ``procs`` is alive (at most ``limit_s``)."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        left = [p for p, ident in procs if _alive(p, ident)]
        if not left:
            return [], time.monotonic() - t0
        time.sleep(0.02)
    return [p for p, ident in procs if _alive(p, ident)], time.monotonic() - t0


def _cleanup(procs: list[tuple[int, object]]) -> None:
    for p, ident in procs:
        if _alive(p, ident):
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _workers_of(descendants: list[tuple[int, object]]) -> list[int]:
    """The pool workers: children of the fork server (its own parent is the owner)."""
    pids = {p for p, _ in descendants}
    out = []
    for p, _ in descendants:
        st = _proc_stat(p)
        if st is not None and st[0] in pids:
            out.append(p)
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_lvctl_montecarlo_run_ends_every_worker(tmp_path):
    assert LVCTL.exists(), LVCTL
    store = tmp_path / "s.db"
    proc = subprocess.Popen([str(LVCTL), "montecarlo", "run", "--runs", "40", "--workers", "2",
                             "--store", str(store), "--quiet"], cwd=str(tmp_path),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    procs: list[tuple[int, object]] = []
    try:
        t_end = time.monotonic() + 25.0
        while time.monotonic() < t_end:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else proc.returncode
            procs = _descendants(proc.pid)
            if len(_workers_of(procs)) >= 2:
                break
            time.sleep(0.05)
        else:
            raise AssertionError(f"the two workers did not start in time: {procs}")
        time.sleep(0.5)  # the workers are flying their first runs
        procs = _descendants(proc.pid)
        assert len(_workers_of(procs)) == 2 and len(procs) >= 3, procs  # + the fork server (+ tracker)
        left, waited = _survivors_after_kill(proc, procs)
        assert not left, f"still running {waited:.1f} s after the SIGKILL of lvctl: {left}"
        print(f"all {len(procs)} processes of lvctl gone {waited:.2f} s after its SIGKILL")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _cleanup(procs)
        if proc.stderr is not None:
            proc.stderr.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("prctl", [True, False], ids=["pdeathsig", "watchdog-only"])
@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_pool_workers_die_with_their_owner(method, prctl):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(TESTS), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, str(TESTS / "_lifeline_owner.py"), method, "1" if prctl else "0"],
                            cwd=str(REPO), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, text=True)
    procs: list[tuple[int, object]] = []
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line, proc.stderr.read() if proc.stderr else "no output"
        doc = json.loads(line)
        assert len(doc["workers"]) == 2 and sorted(doc["answered"]) == sorted(doc["workers"]), doc
        time.sleep(0.3)  # the workers are in their busy loops
        procs = _descendants(proc.pid)
        assert set(doc["workers"]) <= {p for p, _ in procs}, (doc, procs)
        left, waited = _survivors_after_kill(proc, procs, limit_s=5.0)
        assert not left, f"{method}: still running {waited:.1f} s after the owner's SIGKILL: {left}"
        # the watchdog thread wakes on the owner's sentinel at once; the kernel signal is immediate
        assert waited < 3.0, waited
        print(f"{method}/{'pdeathsig' if prctl else 'watchdog only'}: {len(procs)} processes gone {waited:.2f} s "
              "after the owner's SIGKILL")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _cleanup(procs)
        for f in (proc.stdout, proc.stderr):
            if f is not None:
                f.close()
