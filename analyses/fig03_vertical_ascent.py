"""Paper Fig. 3 -- vertical ascent, no disturbances, no control, up to apogee.

Paper's result reproduced: an undisturbed vertical ascent reaches an apogee of
"about 800 km"; the drag rises sharply around Ma = 1; the engine shuts down at
t = 240 s when the propellant is over, and from then on the speed, which had been
increasing, diminishes.

Figures: ``fig03_vertical_ascent.png`` (altitude, drag, speed and thrust vs time)
and ``fig03b_drag_vs_mach.png`` (drag and C_D vs Mach: the transonic drag rise).
Run: ``python analyses/fig03_vertical_ascent.py --out DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.metrics import flight_metrics
from launchctl.flight.sim import SimResult, simulate
from launchctl.outputs import plots

NAME = "fig03_vertical_ascent"


def _speed(r: SimResult) -> np.ndarray:
    return np.linalg.norm(r.x[:, 3:6], axis=1)


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly the case, draw the figures into ``out_dir``, return the measured numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = simulate(euler0_rad=(0.0, 0.0, 0.0), disturbances="none", seed=seed, until="apogee",
                 output_rate_hz=5.0 if small else 20.0)
    m = flight_metrics(r)
    t_bo = r.events["burnout_time_s"]
    speed = _speed(r)
    drag = r["drag_N"]
    thrust = r["thrust_N"]
    i_d = int(np.argmax(drag))
    i_v = int(np.argmax(speed))
    before = r.t < t_bo - 0.5
    after = r.t > t_bo + 0.5

    ev = {"Ma = 1": m["mach1_time_s"], "Burnout": t_bo, "Apogee": r.events["apogee_time_s"]}
    fig = plots.plot_time_histories(
        {"vertical, undisturbed, open loop": r},
        [("z_E", 1e-3, "km"), ("drag_N", 1e-3, "kN"),
         (_speed, 1.0, "m/s", "speed |V|"), ("thrust_N", 1e-3, "kN")],
        title="Fig. 3: vertical ascent without disturbances or control", ncols=2, events=ev)
    pngs = [plots.save_figure(fig, out / "fig03_vertical_ascent.png")]
    powered = plots.time_window(r, 0.0, t_bo)
    fig = plots.plot_xy({"vertical, undisturbed (powered ascent)": powered}, ("mach", 1.0, "-"),
                        [("drag_N", 1e-3, "kN"), ("CD", 1.0, "-")],
                        title="Fig. 3 (detail): transonic drag rise",
                        xlim=(0.0, 6.0), xmarks={"Ma = 1": 1.0})
    pngs.append(plots.save_figure(fig, out / "fig03b_drag_vs_mach.png"))

    cd, mach = powered["CD"], powered["mach"]
    i_cd = int(np.argmax(np.where(mach < 3.0, cd, -np.inf)))
    res: dict[str, Any] = {
        "figure": "Fig. 3",
        "paper_claim": "apogee about 800 km; drag rise near Ma = 1; engine shutdown at 240 s",
        "status": r.status,
        "apogee_m": r.events["apogee_m"],
        "apogee_km": r.events["apogee_m"] / 1e3,
        "apogee_time_s": r.events["apogee_time_s"],
        "burnout_time_s": t_bo,
        "thrust_before_burnout_N": float(thrust[before][-1]),
        "thrust_after_burnout_N": float(np.abs(thrust[after]).max()) if after.any() else None,
        "max_speed_mps": float(speed[i_v]),
        "time_of_max_speed_s": float(r.t[i_v]),
        "max_drag_N": float(drag[i_d]),
        "time_of_max_drag_s": float(r.t[i_d]),
        "mach_at_max_drag": float(r["mach"][i_d]),
        "mach1_time_s": m["mach1_time_s"],
        "cd_at_mach_0p5": float(np.interp(0.5, mach[mach < 1.0], cd[mach < 1.0])),
        "cd_peak": float(cd[i_cd]),
        "mach_at_cd_peak": float(mach[i_cd]),
        "max_dynamic_pressure_Pa": m["max_dynamic_pressure_Pa"],
        "max_abs_x_m": m["max_abs_x_m"],
        "max_abs_y_m": m["max_abs_y_m"],
        "pngs": [str(p) for p in pngs],
    }
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
