"""Speed benchmark of trim + linearization along the path (a benchmark, not a test).

Same conventions as :mod:`bench_sim`: best of N timed runs after a warm-up (which also
loads the numba cache), garbage collector off during each timed run, one CPU, one
thread per pool.

Benchmarks
----------
bench_linearize
    Trim and linearize 50 slices of the nominal gravity turn (the default slice times
    of :func:`launchctl.linear.linearize.default_times` without the last, 10 ms before the
    burnout slice), given the nominal flight; the nominal closed-loop flight itself
    (:func:`launchctl.flight.guidance.fly_nominal`), which ``linearize_path`` runs first, is
    timed separately.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent
REPO = BENCH_DIR.parent
for _p in (str(REPO), str(BENCH_DIR)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_sim import best_of, one_core  # noqa: E402

from launchctl.flight.guidance import default_program, fly_nominal  # noqa: E402
from launchctl.linear.linearize import default_times, linearize_at  # noqa: E402
from launchctl.vehicle.config import load_vehicle  # noqa: E402

N_SLICES = 50
TARGET_WALL_S_MAX = 1.0


def bench_linearize(repeats: int = 3) -> dict[str, Any]:
    """Trim + central-difference linearization of 50 slices; the nominal flight apart."""
    veh = load_vehicle()
    prog = default_program()
    with one_core() as cpu:
        fly_best, fly_walls, r = best_of(lambda: fly_nominal(prog, veh, "pid"), repeats)
        if not r.success:
            raise RuntimeError(f"nominal flight failed: {r.message}")
        times = default_times(r)[:N_SLICES]
        idx = [int(np.argmin(np.abs(r.t - t))) for t in times]
        points = [(float(r.t[i]), r.x[i].copy()) for i in idx]

        def run() -> list[Any]:
            return [linearize_at(veh, t, x) for t, x in points]

        best, walls, slices = best_of(run, repeats)
    if len(slices) != N_SLICES:
        raise RuntimeError(f"expected {N_SLICES} slices, got {len(slices)}")
    worst_trim = max(s.data["trim_residual"] for s in slices)
    return {
        "benchmark": "linearize",
        "cpu": cpu,
        "repeats": repeats,
        "slices": N_SLICES,
        "t_first_s": points[0][0],
        "t_last_s": points[-1][0],
        "wall_s": best,
        "wall_s_all": walls,
        "per_slice_ms": best / N_SLICES * 1e3,
        "eom_calls_per_slice": _count_eom_calls(points) / N_SLICES,
        "nominal_flight_s": fly_best,
        "nominal_flight_s_all": fly_walls,
        "wall_target_max_s": TARGET_WALL_S_MAX,
        "meets_target": best <= TARGET_WALL_S_MAX,
        "worst_trim_residual": worst_trim,
    }


def _count_eom_calls(points: list[tuple[float, np.ndarray]]) -> int:
    """Equations-of-motion calls of one pass (untimed: a counting wrapper around eom)."""
    from launchctl.core import model as M

    veh = load_vehicle()
    calls = [0]
    eom = M.eom

    def counting(*args: Any) -> None:
        calls[0] += 1
        eom(*args)

    M.eom = counting  # linearize calls M.eom through the module attribute
    try:
        for t, x in points:
            linearize_at(veh, t, x)
    finally:
        M.eom = eom
    return calls[0]


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [bench_linearize]


if __name__ == "__main__":
    print(json.dumps(bench_linearize(), indent=2))
