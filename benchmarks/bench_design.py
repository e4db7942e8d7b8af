"""Speed benchmarks of the control design tools (a benchmark, not a test: only figures).

Same conventions as :mod:`bench_sim` (best of N after a warm-up, garbage collector off
while timing, one CPU, one BLAS/numba thread). The linear path of the default vehicle
(every 5 s plus Ma = 1, max q and burnout: 51 slices) is built once, untimed.

Benchmarks
----------
bench_design_margins
    ``design_pid`` + ``design_uir`` on the whole path; each ends with ``analyse``, so the
    time includes every margin (lower/upper GM, PM, DM, disk margin, Nyquist count) of
    every slice and channel of the smoothed schedule. Target <= 10 s for both laws.
    ``analyse`` alone (margins of both designed schedules) is timed too.
bench_report
    ``write_margin_report`` for both laws (every figure drawn and encoded, JSON, Markdown
    and the self-contained HTML written). Target <= 30 s.
bench_joint_design
    ``design_flight_control`` (what ``lvctl design`` runs): both attitude schedules, the
    guidance gains by the bandwidth-separation rule (every candidate's flown-loop check),
    the load relief, and the final flown-loop check of both laws at every slice and break
    point; on 2 cores (the laws side by side, ``workers=2``) and on one. Target <= 10 s
    (the design issue).

Run: ``python benchmarks/bench_design.py`` (or through ``benchmarks/run_all.py``).
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent
for _p in (str(BENCH_DIR.parent), str(BENCH_DIR)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_sim import best_of, one_core  # noqa: E402

from launchctl.design.synthesis import analyse, design_pid, design_uir, worst_margins  # noqa: E402
from launchctl.linear.linearize import linearize_path  # noqa: E402
from launchctl.outputs.margin_report import write_margin_report  # noqa: E402
from launchctl.vehicle.config import load_vehicle  # noqa: E402

TARGETS = {"design_margins_s_max": 10.0, "report_s_max": 30.0, "joint_design_s_max": 10.0}

_CACHE: dict[str, Any] = {}


def _path() -> Any:
    if "path" not in _CACHE:
        _CACHE["path"] = linearize_path(load_vehicle())
    return _CACHE["path"]


def _design_both(path: Any) -> dict[str, Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"pid": design_pid(path), "uir": design_uir(path)}


def bench_design_margins(repeats: int = 3) -> dict[str, Any]:
    """Both designs with every margin, on the default 51-slice path."""
    path = _path()
    n = len(path.slices)
    with one_core() as cpu:
        best, walls, res = best_of(lambda: _design_both(path), repeats)
        per_law = {}
        for law, fn in (("pid", design_pid), ("uir", design_uir)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                b, w, _ = best_of(lambda fn=fn: fn(path), repeats, warmup=0)
            per_law[law] = {"wall_s": b, "wall_s_all": w}

        def margins_only() -> None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for r in res.values():
                    analyse(path, r.schedule, r.requirements, r.loop_config)

        a_best, a_walls, _ = best_of(margins_only, repeats, warmup=0)
    _CACHE["designs"] = res
    worst = {law: {k: {kk: v[kk] for kk in ("value", "unit", "t_s", "loop")}
                   for k, v in worst_margins(path, r).items()} for law, r in res.items()}
    return {
        "benchmark": "design_margins",
        "cpu": cpu,
        "repeats": repeats,
        "slices": n,
        "channels": 3,
        "loops_analysed_per_design": 3 * n,
        "wall_s": best,
        "wall_s_all": walls,
        "per_law": per_law,
        "analyse_both_wall_s": a_best,
        "analyse_both_wall_s_all": a_walls,
        "analyse_ms_per_loop": a_best / (2 * 3 * n) * 1e3,
        "all_pass": {law: r.all_pass for law, r in res.items()},
        "worst_margins": worst,
        "target_max_s": TARGETS["design_margins_s_max"],
        "meets_target": best <= TARGETS["design_margins_s_max"],
    }


def bench_report(repeats: int = 3) -> dict[str, Any]:
    """The margin report of both laws (figures, JSON, Markdown, self-contained HTML)."""
    path = _path()
    res = _CACHE.get("designs") or _design_both(path)
    veh = load_vehicle()
    with tempfile.TemporaryDirectory(prefix="lvctl-report-bench-") as tmp:
        out = Path(tmp) / "report"

        def run() -> dict[str, str]:
            return write_margin_report(out, path, res, veh, force=True)

        with one_core() as cpu:
            best, walls, files = best_of(run, repeats)
        sizes = {k: Path(v).stat().st_size for k, v in files.items() if k in ("html", "md", "json")}
        n_png = sum(1 for k in files if k.startswith("png:"))
        png_bytes = sum(Path(v).stat().st_size for k, v in files.items() if k.startswith("png:"))
    return {
        "benchmark": "report",
        "cpu": cpu,
        "repeats": repeats,
        "laws": list(res),
        "wall_s": best,
        "wall_s_all": walls,
        "figures": n_png,
        "png_bytes": png_bytes,
        "file_bytes": sizes,
        "target_max_s": TARGETS["report_s_max"],
        "meets_target": best <= TARGETS["report_s_max"],
    }


def bench_joint_design(repeats: int = 2) -> dict[str, Any]:
    """``design_flight_control`` on the shipped program's path, 2 workers and 1."""
    from launchctl.design.system import design_flight_control
    from launchctl.flight.guidance import default_program

    veh = load_vehicle()
    prog = default_program()
    path = linearize_path(veh, program=prog)
    out: dict[str, Any] = {"benchmark": "joint_design", "repeats": repeats, "slices": len(path.slices)}
    for workers in (2, 1):
        def run(w: int = workers) -> Any:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return design_flight_control(veh, path, prog, workers=w)

        if workers == 1:
            with one_core() as cpu:
                best, walls, d = best_of(run, repeats)
            out["cpu_1_worker"] = cpu
        else:
            best, walls, d = best_of(run, repeats)
        out[f"wall_s_{workers}_workers"] = best
        out[f"wall_s_all_{workers}_workers"] = walls
        out[f"timings_s_{workers}_workers"] = dict(d.timings_s)
    out.update({"all_pass": d.all_pass, "guidance_gains": d.guidance_gains(),
                "candidates_tried": len({(r["channel"], r["value"]) for r in d.search}),
                "target_max_s": TARGETS["joint_design_s_max"],
                "meets_target": out["wall_s_2_workers"] <= TARGETS["joint_design_s_max"]})
    out["wall_s"] = out["wall_s_2_workers"]
    return out


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [bench_design_margins, bench_report, bench_joint_design]


if __name__ == "__main__":
    for fn in BENCHMARKS:
        print(json.dumps(fn(), indent=1, default=str))
