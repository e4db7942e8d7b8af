"""The hostile-user census of issue 18: every class of fault it lists, tried again through
the ``lvctl`` command line in a fresh process, with what each gets now.

Each case prepares its files in a scratch folder, runs one command (``python -m launchctl``)
and records the exit status, the number of stderr lines, whether a traceback was printed,
the first stderr line, the time it took, and whether the files it must not touch are
byte for byte unchanged. ``run()`` returns the rows; ``python scripts/fault_census.py``
prints them as a Markdown table (the closing note of issue 18 quotes it).

The expected ending of a case is exit 2 with one stderr line naming the file or option and
the cause, except where the issue asks for another one: 130 for Ctrl-C; 1 (a verdict, not
an error) for a flight that fails a requirement or a campaign whose invalid draws fail;
0 for a replay that flies the copy embedded in the store.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "launchctl" / "data"


@dataclass
class Case:
    group: str
    name: str
    argv: list[str]
    expect: int = 2
    prepare: Callable[[Path], None] | None = None
    keep: tuple[str, ...] = ()  # files (relative to the scratch folder) that must not change
    sigint_after_s: float | None = None
    must_contain: str = ""
    usage: bool = False  # an argparse usage error is the expected ending
    cleanup: Callable[[Path], None] | None = None


def _lvctl(argv: list[str], cwd: Path, timeout: float = 300.0, sigint_after_s: float | None = None
           ) -> tuple[int, str, str, float]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    # SIGINT at its default in the child, as under a terminal (a census started in the
    # background inherits it ignored, and Python then installs no KeyboardInterrupt handler)
    p = subprocess.Popen([sys.executable, "-m", "launchctl", *argv], cwd=cwd, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    if sigint_after_s is not None:
        time.sleep(sigint_after_s)
        p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err, time.perf_counter() - t0


def _snapshot(root: Path, names: tuple[str, ...]) -> dict[str, bytes | None]:
    snap: dict[str, bytes | None] = {}
    for n in names:
        q = root / n
        if q.is_dir():
            for f in sorted(q.rglob("*")):
                if f.is_file():
                    snap[str(f.relative_to(root))] = f.read_bytes()
        else:
            snap[n] = q.read_bytes() if q.exists() else None
    return snap


# ----------------------------------------------------------------------------- preparations
def _campaign(d: Path, n: int = 2) -> None:
    """A finished 2-run campaign with its inputs in files (the built-in ones)."""
    from launchctl.flight.control import save_gains
    from launchctl.flight.guidance import default_program
    from launchctl.verify.verification import default_schedule

    save_gains(default_schedule("pid"), d / "gains.json")
    save_gains(default_schedule("uir"), d / "gains_uir.json")
    default_program().save(d / "program.json")
    rc, _, err, _ = _lvctl(["montecarlo", "run", "--runs", str(n), "--store", "s.db", "--gains", "gains.json",
                            "--program", "program.json", "--quiet", "--workers", "1"], d)
    if rc != 0:
        raise RuntimeError(f"the campaign to damage did not run: {err}")


def _edit_gains(d: Path) -> None:
    _campaign(d)
    doc = json.loads((d / "gains.json").read_text())
    doc["edited"] = True
    (d / "gains.json").write_text(json.dumps(doc))


def _sql(statement: str) -> Callable[[Path], None]:
    def prep(d: Path) -> None:
        _campaign(d)
        c = sqlite3.connect(d / "s.db")
        c.execute(statement)
        c.commit()
        c.close()
    return prep


def _corrupt_page(d: Path) -> None:
    """The b-tree page header of the runs table overwritten (as a torn write would)."""
    _campaign(d)
    c = sqlite3.connect(d / "s.db")
    root = c.execute("SELECT rootpage FROM sqlite_master WHERE name = 'runs'").fetchone()[0]
    size = c.execute("PRAGMA page_size").fetchone()[0]
    c.close()
    raw = bytearray((d / "s.db").read_bytes())
    off = (root - 1) * size + (100 if root == 1 else 0)
    raw[off:off + 64] = b"\x55" * 64
    (d / "s.db").write_bytes(bytes(raw))


def _gains(d: Path) -> None:
    from launchctl.flight.control import save_gains
    from launchctl.verify.verification import default_schedule

    save_gains(default_schedule("pid"), d / "gains.json")


def _linear_path(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def prep(d: Path) -> None:
        import io

        _gains(d)

        import numpy as np

        from launchctl.linear.linearize import linearize_path

        linearize_path(times=[60.0]).save(d / "good.npz")
        with np.load(d / "good.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        edit(arrays)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        (d / "bad.npz").write_bytes(buf.getvalue())
    return prep


def _nan_A(a: dict[str, Any]) -> None:
    A = a["s0_A"].copy()
    A[3, 4] = float("nan")
    a["s0_A"] = A


def _wrong_C(a: dict[str, Any]) -> None:
    a["s0_C"] = a["s0_C"][:, :-1].copy()


def _no_t(a: dict[str, Any]) -> None:
    import numpy as np

    doc = json.loads(bytes(a["meta_json"]).decode())
    del doc["data"][0]["t_s"]
    a["meta_json"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)


def _huge_header(d: Path) -> None:
    _linear_path(lambda a: None)(d)
    import zipfile

    with zipfile.ZipFile(d / "good.npz") as z, zipfile.ZipFile(d / "bad.npz", "w") as out:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "s0_A.npy":
                hl = int.from_bytes(data[8:10], "little")
                head = data[10:10 + hl].decode("latin1").replace(str((15, 15)), "(1000000, 1000000)")
                head = head.ljust(hl - 1) + "\n"
                data = data[:10] + head.encode("latin1") + data[10 + hl:]
            out.writestr(info, data)


def _vehicle_with(text: str) -> Callable[[Path], None]:
    def prep(d: Path) -> None:
        (d / "v.toml").write_text('base = "builtin:angara12"\n' + text)
    return prep


def _truncated_table(d: Path) -> None:
    lines = (DATA / "aero_angara12.csv").read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#") or ln.startswith("mach")]
    rows = [ln for ln in lines if ln and not ln.startswith("#") and not ln.startswith("mach")]
    first = rows[0].split(",")
    keep = [",".join([f"{m:.2f}", *first[1:]]) for m in (0.0, 0.1, 0.2, 0.3)]  # four rows, to Mach 0.3
    (d / "t.csv").write_text("\n".join(head + keep) + "\n")
    (d / "v.toml").write_text('base = "builtin:angara12"\n[vehicle]\nname = "table to Mach 0.3"\n'
                              '[aero]\ntable = "t.csv"\n')


def _mount(options: str) -> Callable[[Path], None]:
    """A small tmpfs at ``d/fs`` (``ro``: read-only; ``size=64k``: full after 64 KiB), where
    mounting is allowed (root); else a folder without write permission (for ``ro``)."""
    def prep(d: Path) -> None:
        (d / "fs").mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d / "fs")], capture_output=True)
        if r.returncode != 0:
            if "ro" not in options.split(","):
                raise RuntimeError(f"cannot mount a tmpfs here ({r.stderr.decode().strip()}): this case needs root")
            os.chmod(d / "fs", 0o555)
    return prep


def _umount(d: Path) -> None:
    subprocess.run(["umount", str(d / "fs")], capture_output=True)


def _existing_report(d: Path) -> None:
    _campaign(d)
    (d / "rep").mkdir()
    (d / "rep" / "mine.txt").write_text("mine")


def cases() -> list[Case]:
    big = "1000000000000"
    return [
        # 1. data mixed or lost
        Case("1 mixed or lost", "resume after the gains file was edited in place",
             ["montecarlo", "run", "--runs", "3", "--store", "s.db", "--gains", "gains.json", "--program",
              "program.json", "--resume", "--quiet"], prepare=_edit_gains, keep=("s.db",),
             must_contain="changed since the campaign began"),
        Case("1 mixed or lost", "--force over a store with a gains file of the wrong law",
             ["montecarlo", "run", "--runs", "2", "--store", "s.db", "--gains", "gains_uir.json", "--force",
              "--quiet"], prepare=_campaign, keep=("s.db",), must_contain="gains_uir.json"),
        Case("1 mixed or lost", "study --out S --force --vehicle BAD",
             ["study", "--out", "S", "--force", "--vehicle", "bad.toml", "--quiet"],
             prepare=lambda d: ((d / "S").mkdir(), (d / "S" / "summary.json").write_text("{}"),
                                (d / "bad.toml").write_text('base = "builtin:angara12"\n[engine]\nthrust_sl_N = -1\n')),
             keep=("S",), must_contain="engine.thrust_sl_N must be > 0"),
        Case("1 mixed or lost", "resume of a store with a corrupted page",
             ["montecarlo", "run", "--runs", "2", "--store", "s.db", "--gains", "gains.json", "--program",
              "program.json", "--resume", "--quiet"], prepare=_corrupt_page, keep=("s.db",)),
        Case("1 mixed or lost", "resume of a store with a corrupted history blob",
             ["montecarlo", "run", "--runs", "2", "--store", "s.db", "--gains", "gains.json", "--program",
              "program.json", "--resume", "--quiet"],
             prepare=_sql("UPDATE histories SET y = zeroblob(length(y)) WHERE run_index = 1"), keep=("s.db",)),
        Case("1 mixed or lost", "replay after the store's gains file was deleted (flies the embedded copy)",
             ["montecarlo", "replay", "s.db", "--run", "1"], expect=0,
             prepare=lambda d: (_campaign(d), (d / "gains.json").unlink()), must_contain=""),
        # 2. corrupted artifacts
        Case("2 corrupted artifacts", "a linear path with NaN in A", ["margins", "--path", "bad.npz", "--gains", "gains.json"],
             prepare=_linear_path(_nan_A), must_contain="must be finite"),
        Case("2 corrupted artifacts", "a linear path with a C matrix of the wrong shape",
             ["margins", "--path", "bad.npz", "--gains", "gains.json"], prepare=_linear_path(_wrong_C),
             must_contain="bad.npz"),
        Case("2 corrupted artifacts", "a linear path without t_s", ["margins", "--path", "bad.npz", "--gains", "gains.json"],
             prepare=_linear_path(_no_t), must_contain="t_s"),
        Case("2 corrupted artifacts", "an npy header claiming 10^12 elements",
             ["margins", "--path", "bad.npz", "--gains", "gains.json"], prepare=_huge_header, must_contain="bad.npz"),
        Case("2 corrupted artifacts", "a store with bad JSON in a field (report)",
             ["montecarlo", "report", "s.db", "--out", "rep"],
             prepare=_sql("UPDATE runs SET metrics = '{bad' WHERE run_index = 0"), keep=("s.db",)),
        Case("2 corrupted artifacts", "a store with a bad seed record (replay)",
             ["montecarlo", "replay", "s.db", "--run", "0"],
             prepare=_sql("UPDATE runs SET seed_entropy = 'x' WHERE run_index = 0"), keep=("s.db",)),
        # 3. file-system faults
        Case("3 file system", "design --out on a read-only file system",
             ["design", "--out", "fs/d", "--controller", "pid"], prepare=_mount("ro,size=1m"), cleanup=_umount),
        Case("3 file system", "design --out on a full file system (8 KiB tmpfs)",
             ["design", "--out", "fs/d", "--controller", "pid"], prepare=_mount("size=8k"), cleanup=_umount),
        Case("3 file system", "the campaign store on a full file system (64 KiB tmpfs)",
             ["montecarlo", "run", "--runs", "4", "--store", "fs/s.db", "--workers", "1", "--quiet"],
             prepare=_mount("size=64k"), cleanup=_umount),
        Case("3 file system", "verify --rrd on a full file system (64 KiB tmpfs)",
             ["verify", "--controller", "pid", "--rrd", "fs/v.rrd"], prepare=_mount("size=64k"), cleanup=_umount),
        Case("3 file system", "montecarlo report on a read-only file system",
             ["montecarlo", "report", "s.db", "--out", "fs/rep"],
             prepare=lambda d: (_campaign(d), _mount("ro,size=1m")(d)), cleanup=_umount),
        Case("3 file system", "verify --rrd file/sub", ["verify", "--rrd", "f/sub.rrd"],
             prepare=lambda d: (d / "f").write_text("a file")),
        Case("3 file system", "study --out EXISTING_FILE", ["study", "--out", "f", "--quiet"],
             prepare=lambda d: (d / "f").write_text("a file"), keep=("f",)),
        Case("3 file system", "--vehicle /dev/zero", ["simulate", "--vehicle", "/dev/zero", "--until", "1"]),
        Case("3 file system", "aero.table = /dev/zero", ["--allow-outside-paths", "simulate", "--vehicle", "v.toml",
                                                           "--until", "1"],
             prepare=_vehicle_with('[aero]\ntable = "/dev/zero"\n')),
        Case("3 file system", "--gains-pid /dev/zero", ["verify", "--controller", "pid", "--gains-pid", "/dev/zero"],
             must_contain="/dev/zero"),
        Case("3 file system", "montecarlo report --force into a folder with the user's files",
             ["montecarlo", "report", "s.db", "--out", "rep", "--force"], expect=0, prepare=_existing_report,
             keep=("rep/mine.txt",)),
        # 4. sizes
        Case("4 sizes", "--runs 10^12", ["montecarlo", "run", "--runs", big, "--store", "s.db"],
             keep=("s.db",)),
        Case("4 sizes", "--runs 1e20", ["montecarlo", "run", "--runs", "1e20", "--store", "s.db"], keep=("s.db",),
             usage=True),
        Case("4 sizes", "--workers 1e10", ["montecarlo", "run", "--workers", "1e10", "--store", "s.db"],
             keep=("s.db",), usage=True),
        Case("4 sizes", "replay --run 1e20", ["montecarlo", "replay", "s.db", "--run", "1e20"], usage=True),
        Case("4 sizes", "simulation.t_max_s = 1e7", ["simulate", "--until", "impact", "--set",
                                                      "simulation.t_max_s=1e7"]),
        # 5. signals
        Case("5 signals", "Ctrl-C during montecarlo run", ["montecarlo", "run", "--runs", "50", "--store", "s.db",
                                                           "--workers", "2", "--quiet"], expect=130,
             sigint_after_s=12.0, must_contain="resume"),
        # 6. campaign semantics
        Case("6 campaign semantics", "a CG draw beyond the vehicle (an invalid draw; the campaign goes on)",
             ["montecarlo", "run", "--runs", "3", "--store", "s.db", "--quiet", "--set",
              "dispersions.cg_station.sigma3=100"], expect=1),
        Case("6 campaign semantics", "a CG width beyond any vehicle (3-sigma 300 m)",
             ["montecarlo", "run", "--runs", "3", "--store", "s.db", "--quiet", "--set",
              "dispersions.cg_station.sigma3=300"], must_contain="must be <= 100 m"),
        Case("6 campaign semantics", "--history-rate-hz 1e-300", ["montecarlo", "run", "--runs", "1", "--store",
                                                                  "s.db", "--history-rate-hz", "1e-300"]),
        # 7. accepted silently before
        Case("7 accepted silently", "an aero table ending at Mach 0.3 (verify fails on it)",
             ["verify", "--vehicle", "v.toml", "--controller", "pid"], expect=1, prepare=_truncated_table),
        Case("7 accepted silently", "cop_shape_b = 1e300", ["simulate", "--until", "1", "--vehicle", "v.toml"],
             prepare=lambda d: (shutil.copy(DATA / "aero_angara12.csv", d / "t.csv"),
                                (d / "t.csv").write_text((d / "t.csv").read_text().replace(",-0.30\n", ",1e300\n", 1)),
                                (d / "v.toml").write_text('base = "builtin:angara12"\n[aero]\ntable = "t.csv"\n'))),
        Case("7 accepted silently", "a nozzle misalignment of 1e300 rad",
             ["simulate", "--until", "1", "--set", "adjust.nozzle_misalignment_xi_rad=1e300"]),
        # 8. Dask
        Case("8 Dask", "a scheduler address where nothing answers", ["montecarlo", "run", "--runs", "2", "--store",
                                                                      "s.db", "--scheduler", "tcp://127.0.0.1:9"]),
        Case("8 Dask", "an HTTP port (a dashboard) given as the scheduler",
             ["montecarlo", "run", "--runs", "2", "--store", "s.db", "--scheduler", "tcp://127.0.0.1:{port}"],
             prepare=_http_server, cleanup=_stop_http),
        Case("8 Dask", "tls:// to a closed port", ["montecarlo", "run", "--runs", "2", "--store", "s.db",
                                                   "--scheduler", "tls://127.0.0.1:9"]),
        Case("8 Dask", "an inproc:// address", ["montecarlo", "run", "--runs", "2", "--store", "s.db",
                                                "--scheduler", "inproc://x"]),
        Case("8 Dask", "a ucx:// address", ["montecarlo", "run", "--runs", "2", "--store", "s.db",
                                            "--scheduler", "ucx://127.0.0.1:9"]),
        # 9. information leak and trust
        Case("9 trust", "aero.table = /etc/passwd", ["simulate", "--until", "1", "--vehicle", "v.toml"],
             prepare=_vehicle_with('[aero]\ntable = "/etc/passwd"\n'), must_contain="outside the folder"),
        Case("9 trust", "base = ../outside.toml", ["simulate", "--until", "1", "--vehicle", "sub/v.toml"],
             prepare=lambda d: ((d / "sub").mkdir(), (d / "outside.toml").write_text('base = "builtin:angara12"\n'),
                                (d / "sub" / "v.toml").write_text('base = "../outside.toml"\n')),
             must_contain="outside the folder"),
        Case("9 trust", "a crafted store naming /etc/passwd as its gains (replay flies the embedded copy)",
             ["montecarlo", "replay", "s.db", "--run", "0"], expect=0, prepare=_crafted_paths),
    ]


_HTTP: dict[str, Any] = {}


def _http_server(d: Path) -> None:
    """An HTTP server on a free port (what a Dask dashboard port answers with)."""
    import http.server
    import threading

    srv = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    _HTTP["server"] = srv
    (d / ".port").write_text(str(srv.server_address[1]))


def _stop_http(d: Path) -> None:
    srv = _HTTP.pop("server", None)
    if srv is not None:
        srv.shutdown()


def _crafted_paths(d: Path) -> None:
    from launchctl.campaign.store import canonical_json, config_hash

    _campaign(d, 1)
    c = sqlite3.connect(d / "s.db")
    cfg = json.loads(c.execute("SELECT config FROM campaign").fetchone()[0])
    cfg["gains_path"] = "/etc/passwd"
    cfg["program_path"] = "/etc/shadow"
    c.execute("UPDATE campaign SET config = ?, config_hash = ?", (canonical_json(cfg), config_hash(cfg)))
    c.commit()
    c.close()


def run(only: str | None = None) -> list[dict[str, Any]]:
    """Run every case (or those whose name contains ``only``); one row per case."""
    rows = []
    for case in cases():
        if only and only not in case.name:
            continue
        with tempfile.TemporaryDirectory(prefix="census.") as tmp:
            d = Path(tmp)
            if case.prepare is not None:
                case.prepare(d)
            before = _snapshot(d, case.keep)
            argv = list(case.argv)
            if (d / ".port").exists():
                argv = [a.replace("{port}", (d / ".port").read_text()) for a in argv]
            try:
                rc, out, err, wall = _lvctl(argv, d, sigint_after_s=case.sigint_after_s)
            finally:
                if case.cleanup is not None:
                    case.cleanup(d)
            after = _snapshot(d, case.keep)
            lines = [ln for ln in err.splitlines() if ln.strip()]
            said = [ln for ln in out.splitlines() if "FAIL" in ln or "IDENTICAL" in ln or "PASS" in ln]
            first = lines[0] if lines else (said[0] if said else (out.splitlines()[-1] if out.strip() else ""))
            os.chmod(d, 0o755)
            for q in d.rglob("*"):
                if q.is_dir():
                    os.chmod(q, 0o755)
        ok = (rc == case.expect and "Traceback" not in err and before == after
              and (case.expect not in (2, 130) or len(lines) == 1)
              and (not case.must_contain or case.must_contain in err)
              and (case.usage or "lvctl: error:" not in err))  # a usage error is a census mistake
        rows.append({"group": case.group, "case": case.name, "command": "lvctl " + " ".join(case.argv),
                     "exit": rc, "expected": case.expect, "stderr_lines": len(lines),
                     "traceback": "Traceback" in err, "files_kept": before == after, "wall_s": round(wall, 2),
                     "first_line": first[:220], "ok": ok})
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    head = "| class | case | exit (expected) | stderr lines | files kept | s | what it gets |\n|---|---|---|---|---|---|---|\n"
    body = "".join(f"| {r['group']} | {r['case']} | {r['exit']} ({r['expected']}){'' if r['ok'] else ' **MISS**'} | "
                   f"{r['stderr_lines']} | {'yes' if r['files_kept'] else 'NO'} | {r['wall_s']:.1f} | "
                   f"`{r['first_line'].replace('|', '/')}` |\n" for r in rows)
    return head + body


if __name__ == "__main__":
    res = run(sys.argv[1] if len(sys.argv) > 1 else None)
    print(markdown(res))
    print(f"{sum(r['ok'] for r in res)} of {len(res)} cases end as expected")
    sys.exit(0 if all(r["ok"] for r in res) else 1)
