"""Bending and slosh frequencies along the nominal flight (issue 17).

The built-in vehicle's bending modes (:func:`launchctl.vehicle.structure.bending_along_flight`) and
slosh pendulums (:func:`launchctl.vehicle.structure.structural_table`) along the gravity turn
flown by the shipped PID schedule: the slosh frequency is ``sqrt(f_ax / L)`` with the
flight's axial specific force ``f_ax`` (``specific_force_z_B``). Prints the table of
``docs/flex.md`` and draws ``structure_along_flight.png`` (frequencies against time, with
the servo bandwidth). Run: ``python analyses/structure_along_flight.py --out DIR``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.control import make_controller
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import simulate
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.structure import bending_along_flight, structural_table
from launchctl.verify.verification import default_schedule

NAME = "structure_along_flight"
TIMES_S = (0.0, 30.0, 60.0, 82.8, 86.3, 120.0, 180.0, 235.0)


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly the nominal gravity turn, tabulate the modes and slosh along it, draw the figure."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    veh = load_vehicle()
    ctrl = make_controller("pid", default_schedule("pid"), veh.nozzle.max_deflection_rad)
    r = simulate(veh, controller=ctrl, guidance=default_program(), output_rate_hz=10.0 if small else 100.0)
    tab = structural_table(veh)
    b = bending_along_flight(veh, tab.t_s)
    f_ax = np.interp(tab.t_s, r.t, r["specific_force_z_B"])
    w_slosh = np.sqrt(np.clip(f_ax, 0.0, None)[:, None] / tab.slosh_length_m)
    rows = []
    bt = bending_along_flight(veh, TIMES_S)
    for i, t in enumerate(TIMES_S):
        fa = float(np.interp(t, r.t, r["specific_force_z_B"]))
        m_k = [float(np.interp(t, tab.t_s, tab.slosh_mass_kg[:, k])) for k in range(2)]
        l_k = [float(np.interp(t, tab.t_s, tab.slosh_length_m[:, k])) for k in range(2)]
        rows.append({"t_s": t, "bending_hz": (bt["omega_rad_s"][i] / (2 * math.pi)).tolist(),
                     "slope_imu_mode1": float(bt["slope_imu"][i, 0]), "f_axial_mps2": fa,
                     "slosh_mass_kg": m_k, "slosh_length_m": l_k,
                     "slosh_omega_rad_s": [math.sqrt(fa / v) for v in l_k]})
    from launchctl.outputs import plots

    fig, axes = plots.new_figure(1, 1, figsize=(7.5, 4.4))
    ax = axes[0, 0]
    for j in range(b["omega_rad_s"].shape[1]):
        ax.semilogy(tab.t_s, b["omega_rad_s"][:, j], label=f"bending mode {j + 1}")
    for k, nm in enumerate(("oxidizer", "fuel")):
        live = tab.slosh_mass_kg[:, k] > 0
        ax.semilogy(tab.t_s[live], w_slosh[live, k], "--", label=f"slosh, {nm} tank")
    ax.axhline(veh.nozzle.servo_bandwidth_rad_s, color="0.4", ls=":", label="servo bandwidth")
    ax.set_xlabel(plots.axis_label("time", "s"))
    ax.set_ylabel(plots.axis_label("frequency", "rad/s"))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Bending and slosh along the nominal flight (built-in vehicle, flex and slosh on)", fontsize=10)
    png = plots.save_figure(fig, out / "structure_along_flight.png")
    res: dict[str, Any] = {"rows": rows, "flight_status": r.status, "pngs": [str(png)]}
    res["table_md"] = table(res)
    _common.write_summary(out, res)
    return res


def table(res: dict[str, Any]) -> str:
    """The rows of :func:`run` as the Markdown table of ``docs/flex.md``."""
    lines = ["| t (s) | f1, f2, f3 (Hz) | mode-1 slope at the IMU (rad per unit) | f_ax (m/s^2) | oxidizer slosh: "
             "m (kg), L (m), omega (rad/s) | fuel slosh: m (kg), L (m), omega (rad/s) |",
             "|---|---|---|---|---|---|"]
    for r in res["rows"]:
        sl = [f"{r['slosh_mass_kg'][k]:.0f}, {r['slosh_length_m'][k]:.3f}, {r['slosh_omega_rad_s'][k]:.2f}"
              for k in range(2)]
        f = ", ".join(f"{v:.2f}" for v in r["bending_hz"])
        lines.append(f"| {r['t_s']:g} | {f} | {r['slope_imu_mode1']:.2e} | {r['f_axial_mps2']:.1f} | {sl[0]} | {sl[1]} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
