"""Slosh and bending (issue 17): the flexible closed-loop flight and the bending model.

Same conventions as :mod:`bench_sim`: best of N timed runs after a warm-up, one core.

Benchmarks
----------
bench_flex_flight
    A 240 s closed-loop flight (compiled PID, truth feedback, the default pitch program,
    every disturbance on) with two slosh tanks and three bending modes per plane, at the
    vehicle's ``flex.step_s`` (0.0025 s) and at 0.005 s; and the rigid flight beside it.
    Target: 0.15 s.
bench_bending_model
    The vehicle's bending modes along the whole flight (:func:`launchctl.vehicle.structure.
    bending_along_flight`, 121 times of the table, 40 elements). Target: 1 s.
"""

from __future__ import annotations

from typing import Any

from bench_sim import best_of, one_core

from launchctl.flight.control import make_controller
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import simulate
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.structure import bending_along_flight
from launchctl.verify.verification import default_schedule


def bench_flex_flight(repeats: int = 5) -> dict[str, Any]:
    """240 s, PID, every disturbance on: rigid, and with slosh and bending at two steps."""
    veh = load_vehicle()
    prog = default_program()
    ctrl = make_controller("pid", default_schedule("pid"), veh.nozzle.max_deflection_rad)
    out: dict[str, Any] = {"benchmark": "flex_flight", "repeats": repeats, "target_s": 0.15}
    cases = {"rigid": {}, "slosh_flex_step_0.0025": {"slosh": True, "flex": True},
             "slosh_flex_step_0.005": {"slosh": True, "flex": True, "step_s": 0.005}}
    with one_core() as cpu:
        out["cpu"] = cpu
        for name, kw in cases.items():
            best, walls, r = best_of(lambda kw=kw: simulate(veh, controller=ctrl, guidance=prog,
                                                            disturbances="all", seed=1, **kw), repeats)
            out[name] = {"wall_s": best, "wall_s_all": walls, "sim_seconds": r.t_final_s,
                         "status": r.status, "step_s": r.meta["step_s"]}
    return out


def bench_bending_model(repeats: int = 5) -> dict[str, Any]:
    """The bending modes at every row of the vehicle's mode table (121 beams)."""
    veh = load_vehicle()
    with one_core() as cpu:
        best, walls, b = best_of(lambda: bending_along_flight(veh), repeats)
    return {"benchmark": "bending_model", "cpu": cpu, "wall_s": best, "wall_s_all": walls,
            "beams": int(b["t_s"].shape[0]), "elements": veh.flex.n_elements, "target_s": 1.0}


BENCHMARKS = [bench_flex_flight, bench_bending_model]

if __name__ == "__main__":
    import json

    for fn in BENCHMARKS:
        print(json.dumps(fn(), indent=1, default=str), flush=True)
