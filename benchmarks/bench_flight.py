"""Closed-loop flights: the compiled laws (issue 3) and the sensed verification run (issue 6).

Each: 240 s, every disturbance on, best of N after a warm-up, on one core.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from bench_sim import best_of, one_core

from launchctl.apps.recordings import record_verification
from launchctl.flight.control import make_controller
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import simulate
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import default_schedule


def bench_closed_loop(repeats: int = 5) -> dict[str, Any]:
    """PID and UIR (compiled, 100 Hz) on the gravity turn, truth feedback, 240 s."""
    veh = load_vehicle()
    prog = default_program()
    out: dict[str, Any] = {"benchmark": "closed_loop", "repeats": repeats}
    with one_core() as cpu:
        out["cpu"] = cpu
        for law in ("pid", "uir"):
            ctrl = make_controller(law, default_schedule(law), veh.nozzle.max_deflection_rad)
            best, walls, r = best_of(lambda c=ctrl: simulate(veh, controller=c, guidance=prog,
                                                             disturbances="all", seed=1), repeats)
            out[law] = {"wall_s": best, "wall_s_all": walls, "sim_seconds": r.t_final_s,
                        "status": r.status, "target_s": 0.25}
    return out


def bench_verification(repeats: int = 3) -> dict[str, Any]:
    """The sensed verification run (gyros + attitude sensor + MEKF + law) with the .rrd."""
    out: dict[str, Any] = {"benchmark": "verification", "repeats": repeats}
    with one_core() as cpu, tempfile.TemporaryDirectory() as d:
        out["cpu"] = cpu
        for law in ("pid", "uir"):
            walls = []
            for k in range(repeats + 1):
                t0 = time.perf_counter()
                run = record_verification(Path(d) / f"v{k}.rrd", law, seed=1)
                walls.append(time.perf_counter() - t0)
            walls = walls[1:]  # the first is the warm-up
            out[law] = {"wall_s": min(walls), "wall_s_all": walls, "all_pass": run.all_pass,
                        "rrd_MB": (Path(d) / f"v{repeats}.rrd").stat().st_size / 1e6, "target_s": 1.5}
    return out


BENCHMARKS = [bench_closed_loop, bench_verification]

if __name__ == "__main__":
    import json

    for b in BENCHMARKS:
        print(json.dumps(b(), indent=1, default=str))
