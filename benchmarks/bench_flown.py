"""Speed benchmarks of the flown-loop analysis and its nonlinear confirmation (figures only).

Same conventions as :mod:`bench_sim` (best of N after a warm-up, garbage collector off
while timing, one BLAS/numba thread). The linear path of the default vehicle (50 slices,
with the flight-computer linearization) is built once, untimed.

Benchmarks
----------
bench_flown_margins
    :func:`launchctl.design.flown.analyse_flown` of the shipped PID and UIR schedules on the
    whole path, every break point (3 nozzle commands, 6 sensed angles and rates: loop gain
    margins both sides, phase, delay and disk margins, each checked by eigenvalues), the
    simultaneous disk margins at the plant input and output, and the closed-loop
    eigenvalues (frozen and free altitude). One core. Target <= 5 s for both laws.
bench_confirmation
    :func:`launchctl.design.confirm.confirm_margins` with its defaults: both laws, the 4
    default slices, channels x and y, k_lo, k_hi and the critical delay, 2 worker
    processes. Target <= 60 s on 2 cores.

Run: ``python benchmarks/bench_flown.py`` (or through ``benchmarks/run_all.py``).
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent
for _p in (str(BENCH_DIR.parent), str(BENCH_DIR)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_sim import best_of, one_core  # noqa: E402

from launchctl.design.flown import FlownLoopConfig, analyse_flown  # noqa: E402
from launchctl.flight.control import load_gains  # noqa: E402
from launchctl.flight.guidance import default_program  # noqa: E402
from launchctl.linear.linearize import linearize_path  # noqa: E402
from launchctl.vehicle.config import load_vehicle  # noqa: E402

DATA = BENCH_DIR.parent / "launchctl" / "data"
TARGETS = {"flown_margins_s_max": 5.0, "confirmation_s_max": 60.0}
_CACHE: dict[str, Any] = {}


def _inputs() -> tuple[Any, dict[str, Any]]:
    if "path" not in _CACHE:
        _CACHE["path"] = linearize_path(load_vehicle(), program=default_program())
        _CACHE["gains"] = {law: load_gains(DATA / f"gains_{law}_default.json") for law in ("pid", "uir")}
    return _CACHE["path"], _CACHE["gains"]


def bench_flown_margins(repeats: int = 3) -> dict[str, Any]:
    """Flown-loop margins of both laws, 50 slices, every break point, one core."""
    path, gains = _inputs()
    cfg = FlownLoopConfig.from_vehicle(load_vehicle())

    def run() -> dict[str, Any]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return {law: analyse_flown(path, g, cfg=cfg) for law, g in gains.items()}

    with one_core() as cpu:
        best, walls, res = best_of(run, repeats)
    worst = {law: {p: round(fa.worst()[p]["gain_margin_lower_dB"]["value"] or float("nan"), 3)
                   for p in ("xi_cmd", "zeta_cmd", "zeta_diff")} for law, fa in res.items()}
    return {
        "benchmark": "flown_margins", "cpu": cpu, "repeats": repeats, "slices": len(path.slices),
        "break_points": 9, "wall_s": best, "wall_s_all": walls,
        "ms_per_slice_per_law": best / (2 * len(path.slices)) * 1e3,
        "worst_lower_gm_dB": worst,
        "target_max_s": TARGETS["flown_margins_s_max"], "meets_target": best <= TARGETS["flown_margins_s_max"],
    }


def bench_confirmation(repeats: int = 1) -> dict[str, Any]:
    """The default nonlinear confirmation on 2 worker processes."""
    from launchctl.design.confirm import confirm_margins

    path, gains = _inputs()
    walls = []
    res = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = confirm_margins(laws=("pid", "uir"), channels=("x", "y"), gains=gains, workers=2, path=path)
        walls.append(time.perf_counter() - t0)
    assert res is not None
    best = min(walls)
    return {
        "benchmark": "confirmation", "workers": 2, "repeats": repeats, "wall_s": best, "wall_s_all": walls,
        "rows": len(res.rows), "flights": sum(r.n_flights for r in res.rows),
        "target_max_s": TARGETS["confirmation_s_max"], "meets_target": best <= TARGETS["confirmation_s_max"],
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [bench_flown_margins, bench_confirmation]

if __name__ == "__main__":
    for fn in BENCHMARKS:
        print(json.dumps(fn(), indent=1, default=str))
