"""Paper Figs. 5 and 6 -- launch from a tilted attitude, no disturbances, no control.

Paper's result reproduced: started with Phi = 1 deg off the vertical, the open-loop
vehicle diverges (its CoP is ahead of its CG): the tilt grows, the angle of attack
builds up and the body vector spins around after a few hundred metres downrange;
the lift arrows show the right direction (opposing the cross-flow); the motion stays
in the Y-Z plane (no motion along OX). Other initial Phi values (0.5 and 2 deg)
diverge the same way; the phase portraits (Phi vs dPhi/dt) show that the vertical
is an unstable equilibrium.

Figures: ``fig05_trajectory_vectors.png`` (Y-Z trajectory with velocity, body and
lift arrows, Phi0 = 1 deg), ``fig06_attitude.png``, ``fig06_trajectories.png``,
``fig06_position.png`` (X, Y, Z vs time), ``fig06_phase_portraits.png`` (up to the
first half-turn) and ``fig06b_phase_portraits_full.png``.
Run: ``python analyses/fig05_06_tilted_divergence.py --out DIR``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.sim import SimResult, simulate
from launchctl.outputs import plots

NAME = "fig05_06_tilted_divergence"
MAIN_PHI0_DEG = 1.0
EXTRA_PHI0_DEG = (0.5, 2.0)


def _first(t: np.ndarray, cond: np.ndarray) -> float | None:
    i = np.flatnonzero(cond)
    return float(t[i[0]]) if i.size else None


def case_numbers(r: SimResult) -> dict[str, Any]:
    """The divergence measures of one open-loop tilted run."""
    alpha = np.degrees(r["alpha_rad"])
    tilt = np.degrees(np.arccos(np.clip(plots.body_axis_E(r)[:, 2], -1.0, 1.0)))  # from vertical
    e = plots.unwrapped_euler_deg(r)
    i30 = np.flatnonzero(alpha > 30.0)
    i90 = np.flatnonzero(tilt > 90.0)
    return {
        "status": r.status, "message": r.message, "t_final_s": r.t_final_s,
        "apogee_m": r.events["apogee_m"], "apogee_time_s": r.events["apogee_time_s"],
        "max_alpha_deg": float(alpha.max()),
        "time_alpha_above_30deg_s": _first(r.t, alpha > 30.0),
        "downrange_alpha_above_30deg_m": float(r["y_E"][i30[0]]) if i30.size else None,
        "time_body_past_horizontal_s": _first(r.t, tilt > 90.0),
        "downrange_body_past_horizontal_m": float(r["y_E"][i90[0]]) if i90.size else None,
        "altitude_body_past_horizontal_m": float(r["z_E"][i90[0]]) if i90.size else None,
        "phi_total_rotation_deg": float(np.ptp(e[:, 2])),
        "max_abs_psi_deg": float(np.abs(e[:, 0]).max()),
        "max_abs_theta_deg": float(np.abs(e[:, 1]).max()),
        "max_abs_x_m": float(np.abs(r["x_E"]).max()),
        "max_abs_vx_mps": float(np.abs(r["vx_E"]).max()),
        "max_y_m": float(r["y_E"].max()),
        "max_z_m": float(r["z_E"].max()),
    }


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly the tilted cases to ground impact, draw the figures, return the measured numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rate = 10.0 if small else 50.0
    cases: dict[str, SimResult] = {}
    for phi0 in (MAIN_PHI0_DEG, *EXTRA_PHI0_DEG):
        cases[f"Phi0 = {phi0:g} deg"] = simulate(
            euler0_rad=(0.0, 0.0, math.radians(phi0)), disturbances="none", seed=seed,
            until="impact", output_rate_hz=rate)
    main_key = f"Phi0 = {MAIN_PHI0_DEG:g} deg"
    rm = cases[main_key]
    pngs = []
    # Fig. 5: the first part of the flight, where the vectors can be read
    nb = case_numbers(rm)
    t_show = min(rm.t[-1], (nb["time_body_past_horizontal_s"] or rm.t[-1]) + 12.0)
    fig = plots.plot_trajectory_vectors(
        plots.time_window(rm, 0.0, t_show), every_s=2.0, plane="yz",
        title=f"Fig. 5: trajectory from {main_key}, no control (t <= {t_show:.0f} s)")
    pngs.append(plots.save_figure(fig, out / "fig05_trajectory_vectors.png"))
    fig = plots.plot_attitude(cases, title="Fig. 6: attitude from tilted launches, no control",
                              reference=False)
    pngs.append(plots.save_figure(fig, out / "fig06_attitude.png"))
    fig = plots.plot_xy(cases, ("y_E", 1e-3, "km"), [("z_E", 1e-3, "km")],
                        title="Fig. 6: trajectories in the Y-Z plane", figsize=(7.5, 5.0))
    pngs.append(plots.save_figure(fig, out / "fig06_trajectories.png"))
    fig = plots.plot_time_histories(
        cases, [("x_E", 1e3, "mm"), ("y_E", 1e-3, "km"), ("z_E", 1e-3, "km"),
                ("alpha_rad", plots.RAD2DEG, "deg")],
        title="Tilted launches: position (no motion along OX) and angle of attack", ncols=2)
    pngs.append(plots.save_figure(fig, out / "fig06_position.png"))
    fig = plots.plot_phase_portraits(cases, angles=("phi",), until_abs_deg=180.0,
                                     title="Fig. 6: phase portraits of Phi, no control")
    pngs.append(plots.save_figure(fig, out / "fig06_phase_portraits.png"))
    fig = plots.plot_phase_portraits(cases, angles=("phi",),
                                     title="Phi phase portraits, whole flight (body spins)")
    pngs.append(plots.save_figure(fig, out / "fig06b_phase_portraits_full.png"))

    res: dict[str, Any] = {
        "figure": "Figs. 5-6",
        "paper_claim": "Phi0 = 1 deg diverges, body vector spins around after ~500 m "
                       "downrange, no motion in OX; other Phi0 diverge too",
        "main_case": main_key,
        "cases": {k: case_numbers(r) for k, r in cases.items()},
    }
    res.update({k: v for k, v in res["cases"][main_key].items()})
    res["all_cases_diverge"] = all(c["max_alpha_deg"] > 30.0 for c in res["cases"].values())
    res["max_abs_x_m_all_cases"] = max(c["max_abs_x_m"] for c in res["cases"].values())
    res["pngs"] = [str(p) for p in pngs]
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
