"""Scalar metrics of a run (what ``lvctl simulate --json`` prints)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from launchctl.flight.sim import SimResult

QBAR_AERO_PA = 1000.0  # "in the atmosphere": dynamic pressure above 1 kPa


def _f(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def flight_metrics(r: SimResult) -> dict[str, Any]:
    """Flight metrics of a result (times s, lengths m, angles deg, pressures Pa).

    ``max_alpha_deg`` is taken while the dynamic pressure is above 1 kPa (where alpha
    matters); ``max_alpha_any_deg`` over the whole run. ``mach1_time_s`` is the first
    upward crossing of Ma = 1 (linearly interpolated).

    Parameters
    ----------
    r : SimResult
        The flown run.

    Returns
    -------
    dict of str to object
        Status, events, dynamic pressure, Mach, alpha, position and speed metrics (the
        closed-loop ones of :func:`closed_loop_metrics` too when ``r.meta["closed_loop"]``,
        slosh and modal amplitudes when the state has them), the seed, disturbances and
        configuration hash; a non-finite float is None.
    """
    t = r.t
    qbar = r["dynamic_pressure_Pa"]
    mach = r["mach"]
    alpha = r["alpha_rad"]
    out: dict[str, Any] = {
        "status": r.status,
        "success": r.success,
        "message": r.message,
        "t_final_s": r.t_final_s,
        "burnout_time_s": _f(r.events["burnout_time_s"]),
        "apogee_m": _f(r.events["apogee_m"]),
        "apogee_time_s": _f(r.events["apogee_time_s"]),
        "impact_time_s": _f(r.events["impact_time_s"]),
    }
    i = int(np.argmax(qbar)) if len(qbar) else 0
    out["max_dynamic_pressure_Pa"] = float(qbar[i]) if len(qbar) else None
    out["time_of_max_dynamic_pressure_s"] = float(t[i]) if len(qbar) else None
    j = np.nonzero((mach[:-1] < 1.0) & (mach[1:] >= 1.0))[0]
    if len(j):
        k = int(j[0])
        f = (1.0 - mach[k]) / (mach[k + 1] - mach[k])
        out["mach1_time_s"] = float(t[k] + f * (t[k + 1] - t[k]))
    else:
        out["mach1_time_s"] = None
    fin = mach[np.isfinite(mach)]
    out["min_mach"] = float(fin.min()) if fin.size else None
    out["max_mach"] = float(fin.max()) if fin.size else None
    tab = r.meta.get("aero_table_mach_range")
    out["aero_table_mach_min"] = float(tab[0]) if tab is not None else None
    out["aero_table_mach_max"] = float(tab[1]) if tab is not None else None
    out["aero_extrapolated"] = "aero_extrapolated" in r.events
    air = qbar > QBAR_AERO_PA
    out["max_alpha_deg"] = float(np.degrees(alpha[air].max())) if air.any() else 0.0
    moving = r["airspeed_mps"] > 1.0
    out["max_alpha_any_deg"] = float(np.degrees(alpha[moving].max())) if moving.any() else 0.0
    out["max_abs_x_m"] = float(np.abs(r["x_E"]).max())
    out["max_abs_y_m"] = float(np.abs(r["y_E"]).max())
    out["max_altitude_m"] = float(r["z_E"].max())
    out["final_altitude_m"] = float(r["z_E"][-1])
    v = r.v_E[-1]
    out["final_speed_mps"] = float(np.linalg.norm(v))
    if r.meta.get("closed_loop"):
        out.update(closed_loop_metrics(r))
    if r.x.shape[1] > 16:  # slosh and bending (issue 17)
        out["max_slosh_angle_deg"] = float(np.degrees(np.abs(r.x[:, 16:20]).max()))
        out["max_modal_amplitude_m_kg05"] = float(np.abs(r.x[:, 24:30]).max())
    out["seed"] = r.seed
    out["disturbances"] = r.disturbances
    out["config_hash"] = r.config_hash
    # a diverged run's last record may hold inf or nan: report those as null
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


ANGLES = ("psi", "theta", "phi")


def angle_errors_rad(r: SimResult) -> np.ndarray:
    """Euler-angle errors reference minus actual, (n, 3) rad, wrapped to (-pi, pi].

    Parameters
    ----------
    r : SimResult
        The flown run (its ``ref`` and ``euler`` records).

    Returns
    -------
    numpy.ndarray (n, 3)
        Errors of (psi, theta, phi) at each record, rad.
    """
    e = r.ref[:, :3] - r.euler
    return (e + np.pi) % (2 * np.pi) - np.pi


def error_index_history(r: SimResult) -> np.ndarray:
    """The paper's error index: cumulative integral of sqrt(sum of squared angle errors), deg s.

    Parameters
    ----------
    r : SimResult
        The flown run.

    Returns
    -------
    numpy.ndarray (n,)
        The index at each record (trapezoidal rule, 0 at the first), deg s.
    """
    en = np.degrees(np.linalg.norm(angle_errors_rad(r), axis=1))
    out = np.zeros_like(en)
    if len(en) > 1:
        out[1:] = np.cumsum(0.5 * (en[1:] + en[:-1]) * np.diff(r.t))
    return out


def closed_loop_metrics(r: SimResult, settle_s: float | None = None,
                        max_deflection_rad: float | None = None) -> dict[str, Any]:
    """Metrics of a closed-loop flight (angles deg, forces N, pressures Pa).

    Errors are taken after the pitch-over transient (``settle_s``; default from the
    guidance in ``r.meta``: kick time + pitch-over + blend). Lift, alpha and q*alpha
    are taken while the dynamic pressure is above 1 kPa; saturation_fraction is the
    fraction of time any nozzle is within 0.1 % of its limit.

    Parameters
    ----------
    r : SimResult
        The closed-loop run.
    settle_s : float or None
        Time after which the angle errors count, s; None: ``r.meta["transient_end_s"]``
        (0 without it).
    max_deflection_rad : float or None
        Nozzle limit of the saturation fraction, rad; None: ``r.meta["max_deflection_rad"]``
        (no limit, fraction 0, without it).

    Returns
    -------
    dict of str to object
        ``burnout_*`` state (:func:`launchctl.flight.guidance.burnout_state`), the error index,
        maximum and RMS angle errors per angle and overall, lift, q*alpha, nozzle angle,
        saturation fraction and the transonic and subsonic RMS errors (None without records).
    """
    from launchctl.flight.guidance import burnout_state

    if settle_s is None:
        settle_s = float(r.meta.get("transient_end_s", 0.0))
    dmax = max_deflection_rad if max_deflection_rad is not None else float(r.meta.get("max_deflection_rad", np.inf))
    b = burnout_state(r)
    out: dict[str, Any] = {f"burnout_{k}": v for k, v in b.items()}
    err = np.degrees(angle_errors_rad(r))
    after = r.t >= settle_s
    ei = error_index_history(r)
    out["error_index_deg_s"] = float(ei[-1])
    out["error_index"] = float(ei[-1])
    for i, a in enumerate(ANGLES):
        e = err[after, i]
        out[f"max_angle_error_{a}_deg"] = float(np.abs(e).max()) if e.size else 0.0
        out[f"rms_angle_error_{a}_deg"] = float(np.sqrt(np.mean(e * e))) if e.size else 0.0
    out["max_angle_error_deg"] = max(out[f"max_angle_error_{a}_deg"] for a in ANGLES)
    out["rms_angle_error_deg"] = max(out[f"rms_angle_error_{a}_deg"] for a in ANGLES)
    out["errors_after_s"] = settle_s
    qbar = r["dynamic_pressure_Pa"]
    air = qbar > QBAR_AERO_PA
    out["max_lift_N"] = float(r["lift_N"][air].max()) if air.any() else 0.0
    qa = qbar * np.degrees(r["alpha_rad"])
    out["max_qalpha_Pa_deg"] = float(qa.max())
    noz = np.abs(r.nozzle_rad)
    out["max_nozzle_angle_deg"] = float(np.degrees(noz.max()))
    out["saturation_fraction"] = float(np.mean(np.any(noz >= 0.999 * dmax, axis=1))) if np.isfinite(dmax) else 0.0
    # transonic window (Ma 0.8-1.2) against the subsonic one after the transient
    mach = r["mach"]
    en = np.linalg.norm(err, axis=1)
    tw = after & (mach >= 0.8) & (mach <= 1.2) & (r.t < r.t[int(np.argmax(mach))] if len(mach) else True)
    sw = after & (mach < 0.8)
    out["rms_error_transonic_deg"] = float(np.sqrt(np.mean(en[tw] ** 2))) if tw.any() else None
    out["rms_error_subsonic_deg"] = float(np.sqrt(np.mean(en[sw] ** 2))) if sw.any() else None
    return out
