"""Speed and size of the Rerun recording (a benchmark, not a test: figures only).

Benchmarks
----------
bench_rerun
    :func:`launchctl.outputs.rerun_log.write_rrd` for the 240 s closed-loop flight (PID, default
    pitch program, every disturbance on, 100 Hz output: 24,002 samples), best of 3 after
    a warm-up write (which also imports rerun), plus the read-back time and the import
    time of rerun in a fresh process.

Run alone with ``python benchmarks/bench_rerun.py`` (prints JSON), or through
``benchmarks/run_all.py`` once ``bench_rerun`` is listed in its ``BENCH_MODULES``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
REPO = BENCH_DIR.parent
for _p in (str(REPO), str(BENCH_DIR)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_sim import best_of, one_core  # noqa: E402  (sets the one-thread pools too)

TARGETS = {"write_s_max": 1.0, "file_mb_max": 20.0}


def _closed_loop_run() -> Any:
    from launchctl.flight.control import make_controller
    from launchctl.flight.guidance import default_gains, default_program
    from launchctl.flight.sim import simulate

    return simulate(controller=make_controller("pid", default_gains(law="pid"), 0.14),
                    guidance=default_program(), disturbances="all", seed=1)


def _import_time_s(repeats: int = 3) -> float:
    """Wall time of ``import rerun`` in a fresh interpreter (best of ``repeats``)."""
    code = "import time; t = time.perf_counter(); import rerun; print(time.perf_counter() - t)"
    out = []
    for _ in range(repeats):
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120, check=True)
        out.append(float(proc.stdout.strip().splitlines()[-1]))
    return min(out)


def bench_rerun(repeats: int = 3) -> dict[str, Any]:
    """``write_rrd`` of the 240 s closed-loop flight: wall time (best of ``repeats``) and size."""
    from launchctl.outputs import rerun_log

    r = _closed_loop_run()
    with tempfile.TemporaryDirectory(prefix="bench-rerun-") as tmp:
        path = Path(tmp) / "flight.rrd"
        with one_core() as cpu:
            best, walls, info = best_of(lambda: rerun_log.write_rrd(path, r), repeats)
            t0 = time.perf_counter()
            scalars = rerun_log.read_rrd_scalars(path)
            read_s = time.perf_counter() - t0
        size = path.stat().st_size
        n_values = sum(v["values"].size for v in scalars.values())
    mb = size / 1e6
    return {
        "benchmark": "rerun",
        "cpu": cpu,
        "repeats": repeats,
        "run": "simulate(controller=pid, guidance=default_program(), disturbances='all', seed=1)",
        "status": r.status,
        "n_samples": int(r.t.size),
        "n_scene_samples": info["n_scene"],
        "scene_rate_hz": info["scene_rate_hz"],
        "n_entities": len(info["entities"]),
        "n_scalar_entities": len(scalars),
        "n_scalar_values": int(n_values),
        "write_wall_s": best,
        "write_wall_s_all": walls,
        "file_bytes": size,
        "file_mb": mb,
        "read_back_wall_s": read_s,
        "rerun_import_s": _import_time_s(),
        "write_target_max_s": TARGETS["write_s_max"],
        "write_meets_target": best <= TARGETS["write_s_max"],
        "size_target_max_mb": TARGETS["file_mb_max"],
        "size_meets_target": mb <= TARGETS["file_mb_max"],
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [bench_rerun]


if __name__ == "__main__":
    for fn in BENCHMARKS:
        print(json.dumps(fn(), indent=2))
