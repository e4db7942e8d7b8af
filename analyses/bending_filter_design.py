"""Bending filters designed on the flexible models and confirmed in the nonlinear 6DoF (issue 17).

The built-in vehicle with slosh and three bending modes per plane, flown by the shipped
rigid-body schedules (PID and UIR). For each law:

1. the flexible and the rigid linear paths at the same slices (the rigid path's times);
2. the closed loop without bending filter: its largest real part per slice (unstable:
   the rigid-body loops feed the first mode back through the gyro at 36 m);
3. the filters designed by :func:`launchctl.design.bending.design_bending_filters` and
   the criterion checked at every slice (:func:`launchctl.design.bending.check_bending_filters`):
   first mode phase-stabilized (closed loop stable with the modes at 0.8, 1 and 1.2 of
   their frequencies, 0-dB crossings at least 30 deg from -180), modes 2 and 3
   gain-stabilized (<= -6 dB), the rigid-body requirements met with the filters in the
   loop;
4. the nonlinear flight, every disturbance on, with and without the filters.

Writes ``bending_filter_<law>.json`` (the filter schedule ``lvctl`` can fly),
``summary.json`` and the figures ``bending_mode_gains.png`` (the modes' worst loop gain
along the flight, with and without filters) and ``bending_bode_max_q.png``.
Run: ``python analyses/bending_filter_design.py --out DIR`` (``--small``: every fifth
slice).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.design import flown as F
from launchctl.design.bending import check_bending_filters, design_bending_filters
from launchctl.flight.control import make_controller
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import simulate
from launchctl.linear.linearize import LinearPath, linearize_path
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import default_schedule

NAME = "bending_filter_design"
LAWS = ("pid", "uir")
FLEXIBLE = ("flex.enabled=true", "slosh.enabled=true")


def nonlinear_flight(vehicle: Any, law: str, bending_filter: Any, seed: int = 1) -> dict[str, Any]:
    """The flexible vehicle's whole flight, every disturbance on, with or without filters."""
    ctrl = make_controller(law, default_schedule(law), vehicle.nozzle.max_deflection_rad)
    if bending_filter is not None:
        ctrl.add_bending_filter(bending_filter)
    r = simulate(vehicle, controller=ctrl, guidance=default_program(), disturbances="all", seed=seed)
    after = r.t > 20.0
    err = np.degrees(np.max(np.abs(r.euler[after, 1:] - r.ref[after, 1:3]))) if after.any() else math.nan
    return {"status": r.status, "message": r.message, "t_final_s": r.t_final_s,
            "max_attitude_error_after_20s_deg": float(err),
            "max_modal_amplitude": float(np.max(np.abs(r.x[:, 24:30]))),
            "max_slosh_angle_deg": float(np.degrees(np.max(np.abs(r.x[:, 16:20]))))}


def run(out_dir: str | Path, *, small: bool = False, seed: int = 1, laws: tuple[str, ...] = LAWS) -> dict[str, Any]:
    """Design and check the filters of ``laws``, fly them, draw the figures."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    vr = load_vehicle()
    vf = load_vehicle(overrides=list(FLEXIBLE))
    prog = default_program()
    t0 = time.perf_counter()
    rp = linearize_path(vr, program=prog)
    if small:
        rp = LinearPath(rp.slices[::5] + ([rp.slices[-1]] if (len(rp.slices) - 1) % 5 else []), meta=rp.meta)
    fp = linearize_path(vf, times=[float(t) for t in rp.times], program=prog)
    res: dict[str, Any] = {"slices": len(rp.slices), "paths_s": time.perf_counter() - t0, "laws": {}}
    cfg = F.FlownLoopConfig.from_vehicle(vf)
    curves: dict[str, Any] = {}
    for law in laws:
        sched = default_schedule(law)
        unfiltered = [float(np.linalg.eigvals(F.build_flown_loop(s, law, sched.at(float(s.data["t_s"])), cfg)
                                              .a_closed).real.max()) for s in fp.slices]
        t1 = time.perf_counter()
        bf, rows = design_bending_filters(fp, rp, sched, law, vf)
        design_s = time.perf_counter() - t1
        checks = check_bending_filters(fp, rp, sched, law, vf, bf)
        none = check_bending_filters(fp, rp, sched, law, vf, None)
        bf.save(out / f"bending_filter_{law}.json")
        flights = {"without": nonlinear_flight(vf, law, None, seed), "with": nonlinear_flight(vf, law, bf, seed)}
        res["laws"][law] = {
            "design_s": design_s, "design_rows": rows,
            "unfiltered_max_real_part_1_s": unfiltered,
            "slices_passing": int(sum(c.ok for c in checks)), "slices_total": len(checks),
            "failed": [{"t_s": c.t_s, "failed": c.failed} for c in checks if not c.ok],
            "worst_mode_gain_dB": {f"mode{k + 1}": float(max(max(c.mode_gain_dB[ch][k] for ch in "xy") for c in checks))
                                   for k in range(3)},
            "min_mode1_phase_distance_deg": float(min(min(c.mode1_phase_distance_deg.values()) for c in checks)),
            "rigid_worst": {q: float(min(min(c.rigid[ch][q] for ch in "xy") for c in checks))
                            for q in ("gain_margin_lower_dB", "gain_margin_upper_dB", "phase_margin_deg",
                                      "delay_margin_s", "disk_margin_alpha")},
            "flights": flights, "filter_file": str(out / f"bending_filter_{law}.json"),
        }
        curves[law] = (np.array([c.t_s for c in checks]),
                       np.array([[max(c.mode_gain_dB[ch][k] for ch in "xy") for k in range(3)] for c in checks]),
                       np.array([[max(c.mode_gain_dB[ch][k] for ch in "xy") for k in range(3)] for c in none]))
    res["pngs"] = [str(p) for p in _figures(out, curves, fp, rp, vf, laws)]
    _common.write_summary(out, res)
    return res


def _figures(out: Path, curves: dict[str, Any], fp: Any, rp: Any, vf: Any, laws: tuple[str, ...]) -> list[Path]:
    from launchctl.flight.bending_filter import BendingFilter
    from launchctl.outputs import plots

    fig, axes = plots.new_figure(1, len(laws), figsize=(6.0 * len(laws), 4.2))
    for j, law in enumerate(laws):
        ax = axes[0, j]
        t, g_f, g_n = curves[law]
        for k in range(3):
            ax.plot(t, g_n[:, k], "--", color=plots.COLORS[k], label=f"mode {k + 1}, no filter")
            ax.plot(t, g_f[:, k], "-", color=plots.COLORS[k], label=f"mode {k + 1}, filtered")
        ax.axhline(-6.0, color="0.3", ls=":", label="gain-stabilized: -6 dB")
        ax.set_xlabel(plots.axis_label("time", "s"))
        ax.set_ylabel(plots.axis_label("worst loop gain in the mode's band (+-20 % frequency)", "dB"))
        ax.set_title(f"{law.upper()}: bending modes at the nozzle command", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    p1 = plots.save_figure(fig, out / "bending_mode_gains.png")
    # the loop at max q, with and without the filter (the first law)
    i = int(np.argmax([s.data["dynamic_pressure_Pa"] for s in fp.slices]))
    law = laws[0]
    sl = fp.slices[i]
    t = float(sl.data["t_s"])
    g = default_schedule(law).at(t)
    bf = BendingFilter.load(out / f"bending_filter_{law}.json")
    om = np.logspace(-1, 2.5, 3000)
    fig, axes = plots.new_figure(2, 1, figsize=(7.5, 6.0), sharex=True)
    for name, cfg in (("no filter", F.FlownLoopConfig.from_vehicle(vf)),
                      ("bending filter", replace(F.FlownLoopConfig.from_vehicle(vf), bending_filter=bf))):
        L = F.build_flown_loop(sl, law, g, cfg).loop("zeta_cmd")
        A, B, C, D = (np.asarray(L.A), np.asarray(L.B), np.asarray(L.C), np.asarray(L.D))
        h = np.array([(C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D)[0, 0] for w in om])
        axes[0, 0].semilogx(om, 20 * np.log10(np.abs(h)), label=name)
        axes[1, 0].semilogx(om, np.degrees(np.unwrap(np.angle(h))), label=name)
    axes[0, 0].axhline(0.0, color="0.4", lw=0.8)
    axes[0, 0].set_ylabel(plots.axis_label("loop gain", "dB"))
    axes[1, 0].set_ylabel(plots.axis_label("phase", "deg"))
    axes[1, 0].set_xlabel(plots.axis_label("frequency", "rad/s"))
    axes[0, 0].set_title(f"{law.upper()} flown loop broken at the nozzle command zeta, max q (t = {t:.1f} s), "
                         "slosh and bending on", fontsize=10)
    for ax in axes[:, 0]:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    p2 = plots.save_figure(fig, out / "bending_bode_max_q.png")
    return [p1, p2]


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
