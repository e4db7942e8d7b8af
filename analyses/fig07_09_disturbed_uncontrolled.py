"""Paper Figs. 7-9 -- vertical launch with every disturbance on and no control.

Paper's result reproduced: from the perfect vertical, the perturbations (lift, drag
and CoP uncertainty, thrust fluctuation, nozzle vibration) are enough to break the
stability of the open-loop vehicle: its apogee, drag and Mach history change
dramatically from the undisturbed case (Fig. 7 against Fig. 3), the nozzle positions
jitter and the two thrusts fluctuate (Fig. 8), and the trajectory with its velocity,
body and lift vectors departs from the vertical and tumbles (Fig. 9); the vehicle is
unstable even from vertical. The full run repeats the flight for a few more seeds
to show that the divergence does not depend on the noise draw.

Figures: ``fig07_altitude_drag_mach.png``, ``fig07b_attitude_alpha.png``,
``fig08_nozzles_thrust.png``, ``fig09_trajectory_vectors_3d.png`` and
``fig09b_trajectory_vectors_yz.png``.
Run: ``python analyses/fig07_09_disturbed_uncontrolled.py --out DIR [--seed S]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.metrics import flight_metrics
from launchctl.flight.sim import SimResult, simulate
from launchctl.outputs import plots

NAME = "fig07_09_disturbed_uncontrolled"
EXTRA_SEEDS = 3


def _first(t: np.ndarray, cond: np.ndarray) -> float | None:
    i = np.flatnonzero(cond)
    return float(t[i[0]]) if i.size else None


def case_numbers(r: SimResult) -> dict[str, Any]:
    """Divergence measures of one disturbed open-loop vertical flight."""
    alpha = np.degrees(r["alpha_rad"])
    moving = r["airspeed_mps"] > 1.0
    tilt = np.degrees(np.arccos(np.clip(plots.body_axis_E(r)[:, 2], -1.0, 1.0)))
    m = flight_metrics(r)
    return {
        "seed": r.seed, "status": r.status, "message": r.message, "t_final_s": r.t_final_s,
        "apogee_m": r.events["apogee_m"], "apogee_time_s": r.events["apogee_time_s"],
        "impact_time_s": r.events["impact_time_s"],
        "max_alpha_deg": float(alpha[moving].max()) if moving.any() else 0.0,
        "time_alpha_above_10deg_s": _first(r.t, moving & (alpha > 10.0)),
        "max_tilt_from_vertical_deg": float(tilt.max()),
        "time_tilt_above_10deg_s": _first(r.t, tilt > 10.0),
        "max_abs_x_m": m["max_abs_x_m"], "max_abs_y_m": m["max_abs_y_m"],
        "max_drag_N": float(r["drag_N"].max()),
        "max_mach": float(r["mach"].max()),
    }


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly the disturbed vertical case to impact, draw the figures, return the numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rate = 10.0 if small else 50.0
    r = simulate(euler0_rad=(0.0, 0.0, 0.0), disturbances="all", seed=seed, until="impact",
                 output_rate_hz=rate)
    ref = simulate(disturbances="none", until="apogee", output_rate_hz=5.0)
    key = f"disturbed, seed {seed}"
    ev = {"apogee": r.events["apogee_time_s"]}
    pngs = []
    fig = plots.plot_time_histories(
        {key: r}, [("z_E", 1e-3, "km"), ("drag_N", 1e-3, "kN"), ("mach", 1.0, "-")],
        title="Fig. 7: vertical launch, disturbances on, no control", events=ev)
    pngs.append(plots.save_figure(fig, out / "fig07_altitude_drag_mach.png"))
    fig = plots.plot_time_histories(
        {key: r}, [("alpha_rad", plots.RAD2DEG, "deg"),
                   (lambda s: plots.unwrapped_euler_deg(s)[:, 2], 1.0, "deg", "Phi (unwrapped)"),
                   (lambda s: plots.unwrapped_euler_deg(s)[:, 1], 1.0, "deg", "Theta (unwrapped)"),
                   ("x_E", 1.0, "m"), ("y_E", 1.0, "m")],
        title="Disturbed vertical launch: attitude departs from the vertical", events=ev)
    pngs.append(plots.save_figure(fig, out / "fig07b_attitude_alpha.png"))
    fig = plots.plot_time_histories(
        {key: r}, [("xi_act_rad", plots.RAD2DEG, "deg"), ("zeta_L_act_rad", plots.RAD2DEG, "deg"),
                   ("zeta_R_act_rad", plots.RAD2DEG, "deg"), ("thrust_L_N", 1e-3, "kN"),
                   ("thrust_R_N", 1e-3, "kN"), ("thrust_N", 1e-3, "kN")],
        title="Fig. 8: nozzle positions (with vibration) and thrust, no control", ncols=2)
    pngs.append(plots.save_figure(fig, out / "fig08_nozzles_thrust.png"))
    t_show = min(r.t[-1], (r.events["apogee_time_s"] if math.isfinite(r.events["apogee_time_s"])
                           else r.t[-1]) + 5.0)
    rw = plots.time_window(r, 0.0, t_show)
    fig = plots.plot_trajectory_vectors(rw, every_s=2.0, plane="3d",
                                        title=f"Fig. 9: trajectory, disturbed, no control (t <= {t_show:.0f} s)")
    pngs.append(plots.save_figure(fig, out / "fig09_trajectory_vectors_3d.png"))
    fig = plots.plot_trajectory_vectors(rw, every_s=2.0, plane="yz",
                                        title=f"Fig. 9 (Y-Z projection), disturbed, no control (t <= {t_show:.0f} s)")
    pngs.append(plots.save_figure(fig, out / "fig09b_trajectory_vectors_yz.png"))

    res: dict[str, Any] = {
        "figure": "Figs. 7-9",
        "paper_claim": "with disturbances on and no control the vehicle is unstable even "
                       "from the vertical",
        "undisturbed_apogee_m": ref.events["apogee_m"],
    }
    res.update(case_numbers(r))
    tl, tr = r["thrust_L_N"], r["thrust_R_N"]
    burning = (tl + tr) > 0
    # the two engines differ only through their independent fluctuations
    res["thrust_L_minus_R_rms_percent"] = (
        float(100 * np.sqrt(np.mean((tl - tr)[burning] ** 2)) / np.mean(0.5 * (tl + tr)[burning]))
        if burning.any() else 0.0)
    res["max_nozzle_vibration_deg"] = float(np.degrees(np.abs(
        np.column_stack([r["xi_act_rad"], r["zeta_L_act_rad"], r["zeta_R_act_rad"]])).max()))
    if not small:
        seeds = {}
        for s in range(seed + 1, seed + 1 + EXTRA_SEEDS):
            rs = simulate(disturbances="all", seed=s, until="impact", output_rate_hz=10.0)
            seeds[str(s)] = case_numbers(rs)
        res["other_seeds"] = seeds
        res["all_seeds_diverge"] = res["max_alpha_deg"] > 10.0 and all(
            c["max_alpha_deg"] > 10.0 for c in seeds.values())
    res["pngs"] = [str(p) for p in pngs]
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
