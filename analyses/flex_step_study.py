"""Integration-step study with slosh and bending on (issue 17).

The same flight is flown at halving RK4 steps and compared with the finest: the vertical
ascent, open loop, every disturbance on (the thrust and nozzle fluctuations excite the
bending modes, the lateral motion the slosh), frozen nothing, over the first 60 s (the
open-loop vehicle diverges slowly in attitude after that, which is not what a step study
is about). The error of each signal is its largest difference from the finest run over
the window, in units of that run's peak. The modes are the stiff part: the third mode is
16 Hz at lift-off (27 Hz at burnout), so the step sets ``omega h`` for it.

Measured (``python analyses/flex_step_study.py --out DIR``), the vehicle file's
``flex.step_s`` = 0.0025 s: mode 1 error 7e-6, mode 2 4e-4, mode 3 6e-3, slosh 4e-6 of
their peaks against a 0.000625 s run; at 0.005 s mode 3 is off by 9 %, at 0.01 s by 62 %.
Each halving divides the errors by about 16 (RK4's fourth order). Figure:
``flex_step_study.png``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.sim import simulate
from launchctl.vehicle.config import load_vehicle

NAME = "flex_step_study"
SIGNALS = ("eta_x1", "eta_y1", "eta_x2", "eta_x3", "slosh_ox_x", "slosh_fu_y", "theta_rad", "phi_rad")


def run(out_dir: str | Path, *, small: bool = False, seed: int = 3) -> dict[str, Any]:
    """Fly the step ladder, draw the error against the step, return the errors."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    veh = load_vehicle()
    steps = (0.005, 0.0025, 0.00125) if small else (0.01, 0.005, 0.0025, 0.00125, 0.000625)
    until = 20.0 if small else 60.0
    runs, walls = {}, {}
    for h in steps:
        t0 = time.perf_counter()
        runs[h] = simulate(veh, disturbances="all", seed=seed, until=until, slosh=True, flex=True, step_s=h,
                           output_rate_hz=100.0)
        walls[h] = time.perf_counter() - t0
    ref = runs[steps[-1]]
    errors: dict[str, dict[str, float]] = {}
    for h in steps[:-1]:
        r = runs[h]
        errors[f"{h:g}"] = {nm: float(np.max(np.abs(r[nm] - ref[nm])) / max(float(np.max(np.abs(ref[nm]))), 1e-300))
                            for nm in SIGNALS}
    from launchctl.outputs import plots

    fig = plots.plot_step_study(errors, title=f"Step study, slosh and bending on "
                                f"(against {steps[-1]:g} s, {until:g} s of flight)")
    png = plots.save_figure(fig, out / "flex_step_study.png")
    res: dict[str, Any] = {"reference_step_s": steps[-1], "window_s": until, "errors_rel_peak": errors,
                           "wall_s": {f"{h:g}": w for h, w in walls.items()},
                           "peaks": {nm: float(np.max(np.abs(ref[nm]))) for nm in SIGNALS},
                           "vehicle_step_s": veh.flex.step_s, "pngs": [str(png)]}
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
