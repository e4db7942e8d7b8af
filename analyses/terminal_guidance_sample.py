"""Closed-loop terminal guidance on a small dispersed sample: burnout within 1 km / 0.2 deg?

Draws ``n`` dispersed vehicles from the vehicle file's ``[dispersions]`` table exactly as a
Monte Carlo campaign does (``launchctl.verify.montecarlo.run_one``: per-run ``SeedSequence``
children for the draw and the noise seed, :func:`launchctl.vehicle.dispersions.draw` /
:func:`~launchctl.vehicle.dispersions.apply`, initial attitude and rate offsets, every disturbance
on) and flies each twice with the same draw and noise: the shipped pitch program with the
terminal guidance off, and the same program with it on
(:meth:`launchctl.flight.guidance.GravityTurn.with_terminal_guidance` on the nominal vehicle).
The attitude loops fly on truth feedback (``feedback="truth"``, for speed; the estimator
does not enter the guidance). Reports, per setting, the fraction of runs whose burnout is
within ``altitude_tol_m`` and ``fpa_tol_deg`` of the target, the error statistics, and the
fraction passing the dispersed verification requirements
(:meth:`launchctl.verify.verification.VerificationRequirements.dispersed`).

``python analyses/terminal_guidance_sample.py --n 100`` (about 1 s per run and setting).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np


def run(n: int = 100, seed: int = 2026, law: str = "pid", altitude_tol_m: float = 1000.0,
        fpa_tol_deg: float = 0.2, verbose: bool = False) -> dict[str, Any]:
    """Fly ``n`` dispersed runs with the terminal guidance off and on; return the statistics."""
    from launchctl.flight.guidance import BurnoutTarget, default_program
    from launchctl.vehicle.config import load_vehicle
    from launchctl.vehicle.dispersions import apply, draw
    from launchctl.verify.montecarlo import run_seed_children
    from launchctl.verify.verification import VerificationRequirements, default_schedule, verify_run

    veh = load_vehicle()
    tgt = BurnoutTarget()
    sched = default_schedule(law)
    req = VerificationRequirements.dispersed()
    shipped = default_program()
    # the shipped program has the term on (since the joint design); "off" is the same
    # program with it switched off
    from dataclasses import replace

    off = replace(shipped, terminal_gain=0.0)
    on = shipped if shipped.terminal_guidance else off.with_terminal_guidance(veh, tgt)
    rows: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(n)):
        s_disp, s_noise = run_seed_children(ss)
        d = draw(veh, np.random.default_rng(s_disp))
        vd, init = apply(veh, d)
        noise_seed = int(s_noise.generate_state(1)[0] & 0x7FFFFFFF)
        row: dict[str, Any] = {"index": i, "thrust_level": float(d["thrust_level"][0]),
                               "propellant_flow": float(d["propellant_flow"][0]),
                               "structural_mass": float(d["structural_mass"][0]), "cd0": float(d["cd0"][0])}
        for name, prog in (("off", off), ("on", on)):
            vr = verify_run(law, vehicle=vd, schedule=sched, program=prog, seed=noise_seed, feedback="truth",
                            requirements=req, euler0_rad=init["euler0_rad"], omega0_B_rad_s=init["omega0_B_rad_s"])
            m = vr.metrics
            dh = float(m["burnout_altitude_m"]) - tgt.altitude_m
            dg = float(m["burnout_flight_path_angle_deg"]) - tgt.flight_path_angle_deg
            row[name] = {"status": vr.result.status, "d_altitude_m": dh, "d_fpa_deg": dg,
                         "within": bool(vr.result.success and abs(dh) <= altitude_tol_m and abs(dg) <= fpa_tol_deg),
                         "dispersed_requirements_pass": vr.all_pass,
                         "failed": [k for k, ok in vr.passes.items() if not ok],
                         "max_alpha_deg": float(m["max_alpha_deg"]), "max_lift_N": float(m["max_lift_N"]), "max_qalpha_Pa_deg": float(m["max_qalpha_Pa_deg"])}
        rows.append(row)
        if verbose:
            print(f"{i:4d} off {row['off']['d_altitude_m']:9.0f} m {row['off']['d_fpa_deg']:7.3f} deg | "
                  f"on {row['on']['d_altitude_m']:9.0f} m {row['on']['d_fpa_deg']:7.3f} deg "
                  f"{'ok' if row['on']['within'] else 'MISS'} {row['on']['failed']}", flush=True)

    def stats(name: str) -> dict[str, Any]:
        h = np.array([r[name]["d_altitude_m"] for r in rows])
        g = np.array([r[name]["d_fpa_deg"] for r in rows])
        return {"fraction_within": float(np.mean([r[name]["within"] for r in rows])) if rows else math.nan,
                "fraction_dispersed_requirements_pass":
                    float(np.mean([r[name]["dispersed_requirements_pass"] for r in rows])) if rows else math.nan,
                "altitude_error_m": {"mean": float(np.mean(h)), "std": float(np.std(h)),
                                     "max_abs": float(np.max(np.abs(h)))} if rows else {},
                "fpa_error_deg": {"mean": float(np.mean(g)), "std": float(np.std(g)),
                                  "max_abs": float(np.max(np.abs(g)))} if rows else {},
                "max_alpha_deg": float(max(r[name]["max_alpha_deg"] for r in rows)) if rows else math.nan,
                "max_lift_N": float(max(r[name]["max_lift_N"] for r in rows)) if rows else math.nan,
                "max_qalpha_Pa_deg": float(max(r[name]["max_qalpha_Pa_deg"] for r in rows)) if rows else math.nan,
                "misses": [r["index"] for r in rows if not r[name]["within"]]}

    return {"n": n, "seed": seed, "law": law, "feedback": "truth", "altitude_tol_m": altitude_tol_m,
            "fpa_tol_deg": fpa_tol_deg, "off": stats("off"), "on": stats("on"), "runs": rows,
            "wall_s": time.perf_counter() - t_start}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--law", default="pid", choices=("pid", "uir"))
    ap.add_argument("--json", default=None, help="write the whole result here")
    a = ap.parse_args()
    res = run(a.n, a.seed, a.law, verbose=True)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=1, default=float)
    short = {k: v for k, v in res.items() if k != "runs"}
    json.dump(short, sys.stdout, indent=1, default=float)
    print()
