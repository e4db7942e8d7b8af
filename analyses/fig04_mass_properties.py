"""Paper Fig. 4 -- mass, inertia and CG position vs time.

Paper's result reproduced: the instantaneous mass and the moment of inertia about
the long axis (J_zz) fall linearly to their final values at burnout (constant
propellant flow) and stay there; the transverse moment of inertia (J_s, about ox and
oy) and the CG position are not linear, because they depend on the distances of the
draining propellant masses to a moving CG. These depend on time only.

Linearity is measured over the burn as the largest deviation from the least-squares
straight line, in percent of the quantity's range. Figure: ``fig04_mass_properties.png``.
Run: ``python analyses/fig04_mass_properties.py --out DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.sim import simulate
from launchctl.outputs import plots

NAME = "fig04_mass_properties"
SIGNALS = (("mass_kg", 1e-3, "t"), ("J_zz_kgm2", 1e-3, "10^3 kg m^2"),
           ("J_s_kgm2", 1e-6, "10^6 kg m^2"), ("cg_m", 1.0, "m"))


def nonlinearity_percent(t: np.ndarray, y: np.ndarray) -> float:
    """max |y - least-squares line| over the samples, in % of (max y - min y)."""
    a, b = np.polyfit(t, y, 1)
    rng = float(np.ptp(y))
    return float(100.0 * np.max(np.abs(y - (a * t + b))) / rng) if rng > 0 else 0.0


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly past burnout, draw the figure into ``out_dir``, return the measured numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = simulate(disturbances="none", seed=seed, until=300.0, output_rate_hz=5.0 if small else 20.0)
    t_bo = r.events["burnout_time_s"]
    fig = plots.plot_time_histories({"mass properties (time only)": r}, list(SIGNALS), ncols=2,
                                    title="Fig. 4: mass, inertia and CG position",
                                    events={"burnout": t_bo})
    pngs = [plots.save_figure(fig, out / "fig04_mass_properties.png")]
    burn = r.t < t_bo - 1e-6
    res: dict[str, Any] = {"figure": "Fig. 4",
                           "paper_claim": "mass and J_zz linear in time; J_s and CG not",
                           "burnout_time_s": t_bo}
    for name, _, _ in SIGNALS:
        y = r[name]
        res[f"{name}_nonlinearity_percent"] = nonlinearity_percent(r.t[burn], y[burn])
        res[f"{name}_initial"] = float(y[0])
        res[f"{name}_at_burnout"] = float(y[burn][-1])
        res[f"{name}_final"] = float(y[-1])
        post = r.t > t_bo + 1e-6
        res[f"{name}_change_after_burnout"] = float(np.ptp(y[post])) if post.any() else 0.0
    res["pngs"] = [str(p) for p in pngs]
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
