"""Paper Figs. 10-14 -- gravity turn under PID and under UIR, every disturbance on.

Paper's result reproduced: both control laws fly the gravity-turn maneuver with all
disturbances on, and there is no substantial difference between them. The attitude
reference is tracked so closely that reference and response cannot be told apart on
the plot, and the PID and UIR attitude histories overlap (Fig. 10, left); the nozzle
deflections stay small, a little larger through transonic speed (Fig. 10, right);
position and velocity are essentially the same for both laws, the out-of-plane (OX)
deviation staying under 30 cm (Fig. 11); the error index (integral of the root of the
summed squared angle errors) grows a little around the transonic passage and the PID
ends slightly better than the UIR (Fig. 12); lift stays small (under 5 kN) and the
angle of attack is only large where the air is too thin to matter (Fig. 14).
Where we differ from the paper, on purpose: its gravity turn missed its own burnout
requirement (about 25 km low, 250 m/s slow); our targeted pitch program meets its
:class:`~launchctl.flight.guidance.BurnoutTarget` (altitude and flight-path angle) even with
the disturbances on (Fig. 13).

Both flights use the same seed, so they see the same noise draw; the full run (not
``small``) also compares the two laws' error index on a few more seeds.
Figures: ``fig10_attitude_nozzles.png``, ``fig10b_pid_minus_uir.png``,
``fig11_position_velocity.png``, ``fig12_angle_errors.png``, ``fig12b_error_index.png``,
``fig13_burnout_vs_target.png``, ``fig14_drag_lift_alpha.png``.
Run: ``python analyses/fig10_14_pid_vs_uir.py --out DIR [--seed S]``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.flight.control import make_controller
from launchctl.flight.guidance import BurnoutTarget, default_gains, default_program
from launchctl.flight.metrics import error_index_history, flight_metrics
from launchctl.flight.sim import SimResult, simulate
from launchctl.outputs import plots
from launchctl.vehicle.config import load_vehicle

NAME = "fig10_14_pid_vs_uir"
LAWS = ("pid", "uir")
ANGLES = ("psi", "theta", "phi")
EXTRA_SEEDS = 5


def fly(law: str, *, seed: int, output_rate_hz: float) -> SimResult:
    """The disturbed closed-loop gravity turn to burnout under ``law``."""
    veh = load_vehicle()
    ctrl = make_controller(law, default_gains(veh, law=law), veh.nozzle.max_deflection_rad)
    return simulate(veh, controller=ctrl, guidance=default_program(), disturbances="all",
                    seed=seed, until="burnout", output_rate_hz=output_rate_hz)


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _on_grid(r: SimResult, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    return y if len(r.t) == len(t) and np.allclose(r.t, t) else np.interp(t, r.t, y)


def law_numbers(r: SimResult, target: BurnoutTarget) -> dict[str, Any]:
    """The flight metrics of one controlled flight plus the measures behind Figs. 10-14."""
    m = {k: v for k, v in flight_metrics(r).items() if not isinstance(v, str)}
    t = r.t
    mach = r["mach"]
    after = t >= r.meta.get("transient_end_s", 0.0)
    noz = np.degrees(np.abs(r.x[:, 13:16])).max(axis=1)  # servo positions (no vibration)
    i_mmax = int(np.argmax(mach))
    up = t <= t[i_mmax]
    trans = after & up & (mach >= 0.8) & (mach <= 1.2)
    other = after & ~trans
    alpha = np.degrees(r["alpha_rad"])
    moving = r["airspeed_mps"] > 1.0
    i_a = int(np.argmax(np.where(moving, alpha, -np.inf)))
    ei = error_index_history(r)
    rate = np.gradient(ei, t) if len(t) > 1 else np.zeros_like(ei)
    m.update({
        "max_servo_deflection_transonic_deg": float(noz[trans].max()) if trans.any() else None,
        "max_servo_deflection_elsewhere_deg": float(noz[other].max()) if other.any() else None,
        "mean_error_index_rate_transonic_deg": float(rate[trans].mean()) if trans.any() else None,
        "mean_error_index_rate_elsewhere_deg": float(rate[other].mean()) if other.any() else None,
        "time_of_max_alpha_s": float(t[i_a]),
        "dynamic_pressure_at_max_alpha_Pa": float(r["dynamic_pressure_Pa"][i_a]),
        "burnout_altitude_error_m": m["burnout_altitude_m"] - target.altitude_m,
        "burnout_fpa_error_deg": m["burnout_flight_path_angle_deg"] - target.flight_path_angle_deg,
    })
    m["meets_burnout_target"] = bool(abs(m["burnout_altitude_error_m"]) <= target.altitude_tol_m
                                     and abs(m["burnout_fpa_error_deg"]) <= target.fpa_tol_deg)
    return m


def compare(rp: SimResult, ru: SimResult) -> dict[str, Any]:
    """max over time of |PID - UIR| for the attitude, nozzles, position and speed."""
    t = rp.t
    out: dict[str, Any] = {}
    ep, eu = np.degrees(rp.euler), np.degrees(ru.euler)
    for i, a in enumerate(ANGLES):
        out[f"max_abs_diff_{a}_deg"] = float(np.abs(_wrap_deg(ep[:, i] - _on_grid(ru, t, eu[:, i]))).max())
    out["max_abs_diff_attitude_deg"] = max(out[f"max_abs_diff_{a}_deg"] for a in ANGLES)
    for sig in ("xi", "zeta_L", "zeta_R"):
        d = np.degrees(np.abs(rp[sig] - _on_grid(ru, t, ru[sig])))
        out[f"max_abs_diff_{sig}_deg"] = float(d.max())
    for sig, unit in (("x_E", "m"), ("y_E", "m"), ("z_E", "m"), ("vy_E", "mps"), ("vz_E", "mps")):
        out[f"max_abs_diff_{sig}_{unit}"] = float(np.abs(rp[sig] - _on_grid(ru, t, ru[sig])).max())
    return out


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0) -> dict[str, Any]:
    """Fly PID and UIR (same seed), draw Figs. 10-14, return the measured numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rate = 10.0 if small else 100.0
    rs = {law.upper(): fly(law, seed=seed, output_rate_hz=rate) for law in LAWS}
    rp, ru = rs["PID"], rs["UIR"]
    target = BurnoutTarget()
    fm = flight_metrics(rp)
    ev = {"Ma = 1": fm["mach1_time_s"], "Max q": fm["time_of_max_dynamic_pressure_s"]}
    pngs = []

    fig = plots.plot_attitude_and_nozzles(
        rs, marks=ev, title=f"Fig. 10: attitude and thrust vectoring, gravity turn, "
                            f"all disturbances (seed {seed})")
    pngs.append(plots.save_figure(fig, out / "fig10_attitude_nozzles.png"))

    def diff(i: int):
        return lambda r: _wrap_deg(np.degrees(r.euler[:, i]) - _on_grid(ru, r.t, np.degrees(ru.euler[:, i])))

    fig = plots.plot_time_histories(
        {"PID - UIR": rp}, [(diff(0), 1.0, "deg", "Psi difference PID - UIR"),
                            (diff(1), 1.0, "deg", "Theta difference PID - UIR"),
                            (diff(2), 1.0, "deg", "Phi difference PID - UIR")],
        title="Fig. 10 (detail): attitude difference between the two laws", events=ev)
    pngs.append(plots.save_figure(fig, out / "fig10b_pid_minus_uir.png"))

    fig = plots.plot_time_histories(
        rs, [("x_E", 100.0, "cm"), ("vx_E", 1.0, "m/s"), ("y_E", 1e-3, "km"),
             ("vy_E", 1.0, "m/s"), ("z_E", 1e-3, "km"), ("vz_E", 1.0, "m/s")],
        ncols=2, styles={"UIR": {"ls": "--"}},
        title="Fig. 11: position (left) and velocity (right), PID and UIR")
    pngs.append(plots.save_figure(fig, out / "fig11_position_velocity.png"))

    fig = plots.plot_angle_errors(rs, after_s=rp.meta.get("transient_end_s"),
                                  title="Fig. 12: attitude errors (reference - actual)")
    pngs.append(plots.save_figure(fig, out / "fig12_angle_errors.png"))
    fig = plots.plot_error_index(rs, marks=ev, title="Fig. 12: error index, PID and UIR")
    pngs.append(plots.save_figure(fig, out / "fig12b_error_index.png"))

    fig = plots.plot_burnout_vs_target(
        rs, target, title=f"Fig. 13: burnout state vs target ({target.altitude_m / 1e3:g} km, "
                          f"{target.flight_path_angle_deg:g} deg)")
    pngs.append(plots.save_figure(fig, out / "fig13_burnout_vs_target.png"))

    fig = plots.plot_time_histories(
        rs, [("drag_N", 1e-3, "kN"), ("lift_N", 1.0, "N"), ("alpha_rad", plots.RAD2DEG, "deg"),
             ("dynamic_pressure_Pa", 1e-3, "kPa")],
        ncols=2, events=ev, styles={"UIR": {"ls": "--"}},
        title="Fig. 14: drag, lift and angle of attack, PID and UIR")
    pngs.append(plots.save_figure(fig, out / "fig14_drag_lift_alpha.png"))

    res: dict[str, Any] = {
        "figure": "Figs. 10-14",
        "paper_claim": "PID and UIR both track the reference; indistinguishable attitude; "
                       "OX deviation < 30 cm; lift < 5 kN; PID slightly better error index",
        "seed": seed,
        "target": {"altitude_m": target.altitude_m,
                   "flight_path_angle_deg": target.flight_path_angle_deg,
                   "altitude_tol_m": target.altitude_tol_m, "fpa_tol_deg": target.fpa_tol_deg},
        "pid": law_numbers(rp, target),
        "uir": law_numbers(ru, target),
        "pid_vs_uir": compare(rp, ru),
    }
    res["pid_vs_uir"]["error_index_pid_minus_uir_deg_s"] = (
        res["pid"]["error_index_deg_s"] - res["uir"]["error_index_deg_s"])
    res["pid_vs_uir"]["pid_error_index_lower"] = bool(
        res["pid"]["error_index_deg_s"] < res["uir"]["error_index_deg_s"])
    if not small:
        # is "PID a little better" a property of the laws or of one noise draw?
        rows = {}
        for s in range(seed + 1, seed + 1 + EXTRA_SEEDS):
            fp, fu = (flight_metrics(fly(law, seed=s, output_rate_hz=20.0)) for law in LAWS)
            rows[str(s)] = {"pid_error_index_deg_s": fp["error_index_deg_s"],
                            "uir_error_index_deg_s": fu["error_index_deg_s"],
                            "pid_max_angle_error_deg": fp["max_angle_error_deg"],
                            "uir_max_angle_error_deg": fu["max_angle_error_deg"]}
        res["other_seeds"] = rows
        res["pid_vs_uir"]["pid_lower_error_index_fraction_other_seeds"] = float(np.mean(
            [v["pid_error_index_deg_s"] < v["uir_error_index_deg_s"] for v in rows.values()]))
    res["pngs"] = [str(p) for p in pngs]
    _common.write_summary(out, res)
    return res


def main(argv: list[str] | None = None) -> None:
    _common.main(run, NAME, __doc__, argv)


if __name__ == "__main__":
    main()
