"""The report of a dispersed Monte Carlo campaign (``lvctl montecarlo report STORE --out DIR``).

:func:`write_mc_report` reads a campaign store written by
:func:`launchctl.campaign.run_campaign` with :func:`launchctl.verify.montecarlo.run_one` and
writes, into one folder,

* ``mc_report.html``: ONE self-contained file (figures embedded as base64 ``data:``
  URIs, inline CSS, no external reference);
* ``mc_report.json``: the same numbers for machines;
* the figures as PNG files beside them.

Content: the dispersion table of the campaign (as stored in its configuration, with the
mean and standard deviation actually drawn); per requirement the pass fraction with its
one-sided Clopper-Pearson 95 % lower bound and its standing against the reliability goal
(:data:`GOAL`); the percentile envelopes (1/5/50/95/99 %) of the stored time histories
and the histograms of the key metrics, with the requirement lines; the burnout
dispersion (altitude against flight-path angle) with the target box; the worst runs with
their seeds and the command that replays each alone; for every requirement that fails
in some run, the parameters that drive the failures (:func:`failure_drivers`) and where
to act; and, if given, the worst margins of the dispersed linear models
(:func:`launchctl.verify.montecarlo.frequency_mc`) and the tornado charts of the margins
(:func:`launchctl.verify.montecarlo.tornado`).

Failure drivers
---------------
For a requirement failed by ``k`` of ``n`` runs (``0 < k < n``), each drawn parameter
``x`` (every component, plus ``|x|`` for signed draws, the norm of 3-component draws, and
the wind peak's tailwind / crosswind components through the drawn azimuth) is compared
between failing and passing runs: ``shift = (mean_fail - mean_pass) / std(x)`` (in units
of the draw's standard deviation over all runs) and the point-biserial correlation
``r = shift * sqrt(k (n - k)) / n`` of ``x`` with the failure indicator, with its
two-sided p-value (t test, n - 2 degrees of freedom). Parameters are ranked by ``|r|``,
keeping each parameter's strongest feature only; a driver whose p-value is above
``0.05 / (number of parameters)`` (Bonferroni) is flagged as possibly chance.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from launchctl.campaign import (
    CampaignStore,
    percentile_envelopes,
    summarize,
    zero_failure_runs,
)
from launchctl.campaign.stats import clopper_pearson_lower
from launchctl.errors import ConfigError
from launchctl.io import inf_as_text, json_walk
from launchctl.vehicle.dispersions import PARAMETERS, parse_dispersions, table_rows
from launchctl.verify.replay import StoredRunReplay, open_store

__all__ = [
    "CONFIDENCE",
    "GOAL",
    "REPORT_FILES",
    "campaign_digest",
    "campaign_failures",
    "campaign_inputs",
    "failure_drivers",
    "failure_lines",
    "load_runs",
    "replay_summary",
    "report_paths",
    "requirement_failures",
    "requirement_limits",
    "write_mc_report",
]

REPORT_FILES = ("mc_report.json", "mc_report.html")
#: Reliability goal per requirement: the pass probability the report checks the
#: 95 % lower bound against.
GOAL = 0.99
#: Confidence of the lower bounds.
CONFIDENCE = 0.95
PERCENTILES = (1.0, 5.0, 50.0, 95.0, 99.0)
N_WORST = 10
N_DRIVERS = 3
QBAR_AERO_KPA = 1.0  # alpha and lift count while q > 1 kPa (launchctl.flight.metrics)
FIG_ENVELOPES = "mc_envelopes"
FIG_HISTOGRAMS = "mc_histograms"
FIG_BURNOUT = "mc_burnout"
FIG_DRIVERS = "mc_drivers"
FIG_FREQUENCY = "mc_frequency_margins"
REQUIREMENT_ORDER = ("attitude_error_max", "attitude_error_rms", "alpha", "qalpha", "lift",
                     "nozzle_saturation", "out_of_plane", "burnout_target", "completed", "aero_table_covers_flight")

# margin name -> (label, unit, MarginRequirements attribute)
MARGINS = {
    "gain_margin_lower_dB": ("lower gain margin", "dB", "gain_margin_min_dB"),
    "gain_margin_upper_dB": ("upper gain margin", "dB", "gain_margin_min_dB"),
    "phase_margin_deg": ("phase margin", "deg", "phase_margin_min_deg"),
    "delay_margin_s": ("delay margin", "s", "delay_margin_min_s"),
    "disk_margin_alpha": ("disk margin alpha", "-", "disk_alpha_min"),
}

# where to act when a requirement fails (the design tools of the project)
ADVICE = {
    "attitude_error_max": "Tracking: redesign the schedule with tighter margin requirements (`lvctl design "
                          "--controller LAW --requirements FILE`, e.g. a larger phase and delay margin for less "
                          "overshoot), check it with `lvctl margins --gains GAINS`, and re-run the campaign with "
                          "`--gains`; if a sensor parameter leads, the estimator / sensor tuning is the lever, "
                          "not the gains.",
    "attitude_error_rms": "Tracking: as for the maximum error, a redesign with `lvctl design --requirements FILE` "
                          "(higher bandwidth or margins) and `lvctl margins`; sensor noise or bias among the "
                          "drivers points to the estimator instead.",
    "alpha": "Aerodynamic load: the wind makes alpha; the attitude gains cannot remove it without steering into "
             "the wind. Raise the guidance's load relief (`pitch_load_relief`, `crossrange_load_relief` of the "
             "pitch program JSON, 0 to 1; pass it with `--program`) or re-target the program with `lvctl target`.",
    "qalpha": "Structural load indicator: more load relief in the guidance (`pitch_load_relief` / "
              "`crossrange_load_relief` of the pitch program, `--program`), which trades alpha for path "
              "dispersion; a re-targeted program (`lvctl target`) if the performance parameters lead.",
    "lift": "Aerodynamic load: as for alpha, the guidance's load relief (`pitch_load_relief`, "
            "`crossrange_load_relief` of the pitch program, `--program`) is the lever, not the attitude gains.",
    "nozzle_saturation": "Control authority: a schedule with less gain at the peaks (`lvctl design` with a "
                         "larger upper gain margin / lower bandwidth), more load relief to lower the trim "
                         "deflection, or a tighter hardware tolerance if a misalignment leads.",
    "out_of_plane": "Cross-range drift: the guidance's cross-range feedback (`crossrange_omega_rad_s`, "
                    "`crossrange_tilt_limit_rad` of the pitch program) and `crossrange_load_relief` (less relief: "
                    "less drift with the wind, more alpha); pass the program with `--program`.",
    "burnout_target": "Trajectory: the first stage flies its program open loop in the path; path feedback "
                      "(`path_gain` of the pitch program) or a re-targeted program (`lvctl target`) absorbs "
                      "performance dispersions, attitude-sensor misalignment moves the burnout point through the "
                      "turn.",
    "completed": "The flight did not complete: replay the run alone (command in the worst-run table, "
                 "`--rrd F` for a recording) to see why it stopped.",
    "aero_table_covers_flight": "Model data: the flight left the Mach range of the vehicle's aerodynamic table "
                                "(`aero.table`), where its end values are held; extend the table to Mach 0 and "
                                "beyond the largest Mach flown.",
}


# ----------------------------------------------------------------------------- helpers
def _pct(x: float | None, digits: int = 2) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{100.0 * x:.{digits}f} %"


def _num(v: Any) -> float:
    """A metric as a float (None, strings, booleans: NaN)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return math.nan
    return float(v)


def _safe(obj: Any) -> Any:
    """JSON data: numpy to Python, +-inf to the strings "inf"/"-inf", NaN to None."""
    return json_walk(obj, inf_as_text, mappings=Mapping)


def _fmt(v: float, fmt: str = ".4g") -> str:
    if v is None or not isinstance(v, int | float):
        return "n/a"
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf (unstable)"
    return format(v, fmt)


def campaign_inputs(config: Mapping[str, Any]) -> tuple[Any, Any, Any, list[str]]:
    """``(vehicle, schedule, program, notes)`` of a campaign configuration: the copies
    embedded in the store (:func:`launchctl.verify.montecarlo.campaign_inputs`), never a file
    at a stored path; ``program`` is the built-in one when the campaign flew it.

    Parameters
    ----------
    config : mapping
        The store's configuration (``launchctl.verify.montecarlo`` kind).

    Returns
    -------
    vehicle : launchctl.vehicle.config.Vehicle
        The nominal vehicle.
    schedule : launchctl.flight.control.GainSchedule
        The gains flown.
    program : launchctl.flight.guidance.GravityTurn
        The pitch program flown.
    notes : list of str
        Notes for the report (empty here).
    """
    from launchctl.flight.guidance import default_program
    from launchctl.verify.montecarlo import campaign_inputs as built

    inp = built(config)
    return inp.vehicle, inp.schedule, inp.program or default_program(), []


# ----------------------------------------------------------------------------- requirements
@dataclass(frozen=True)
class _Limit:
    name: str
    label: str
    text: str  # "<= 0.5 deg (max over psi, theta, phi, after t = 55 s)"

    def ratio(self, m: Mapping[str, Any], passes: Mapping[str, bool], lim: Mapping[str, float]) -> float:
        """metric / limit (> 1: fails), inf for a missing value."""
        n = self.name
        if n in ("completed", "aero_table_covers_flight"):  # a yes/no requirement (no store before it has it)
            return 0.0 if passes.get(n, n != "completed") else math.inf
        if n == "burnout_target":
            a = _num(m.get("burnout_altitude_m"))
            g = _num(m.get("burnout_flight_path_angle_deg"))
            v = max(abs(a - lim["target_altitude_m"]) / lim["burnout_altitude_tol_m"],
                    abs(g - lim["target_fpa_deg"]) / lim["burnout_fpa_tol_deg"])
        else:
            metric, key = {"attitude_error_max": ("max_angle_error_deg", "max_angle_error_deg"),
                           "attitude_error_rms": ("rms_angle_error_deg", "rms_angle_error_deg"),
                           "alpha": ("max_alpha_deg", "max_alpha_deg"),
                           "qalpha": ("max_qalpha_Pa_deg", "max_qalpha_Pa_deg"),
                           "lift": ("max_lift_N", "max_lift_N"),
                           "nozzle_saturation": ("max_nozzle_angle_deg", "nozzle_limit_deg"),
                           "out_of_plane": ("max_abs_x_m", "max_abs_x_m")}[n]
            v = _num(m.get(metric)) / lim[key]
            if n == "nozzle_saturation" and _num(m.get("saturation_fraction")) > 0:
                v = max(v, 1.0 / lim["max_nozzle_fraction"])
        return v if math.isfinite(v) else math.inf


def requirement_limits(config: Mapping[str, Any], max_deflection_rad: float,
                       transient_end_s: float) -> tuple[dict[str, _Limit], dict[str, float]]:
    """The requirements of a campaign: label and limit text per name, and the numbers.

    Parameters
    ----------
    config : mapping
        The store's configuration (its ``requirements`` table).
    max_deflection_rad : float
        The vehicle's nozzle limit, rad.
    transient_end_s : float
        Time after which the attitude errors count (the program's pitch-over end), s.

    Returns
    -------
    limits : dict of str to _Limit
        Label and limit text of each requirement, by name.
    numbers : dict of str to float
        The configuration's requirement values, the burnout target (``target_altitude_m``,
        ``target_fpa_deg``), ``nozzle_limit_deg``, ``nozzle_max_deg`` and ``transient_end_s``.
    """
    from launchctl.flight.guidance import BurnoutTarget

    r = dict(config["requirements"])
    tgt = BurnoutTarget()
    lim_deg = math.degrees(max_deflection_rad)
    nums = {**{k: float(v) for k, v in r.items()}, "target_altitude_m": tgt.altitude_m,
            "target_fpa_deg": tgt.flight_path_angle_deg, "nozzle_limit_deg": r["max_nozzle_fraction"] * lim_deg,
            "nozzle_max_deg": lim_deg, "transient_end_s": float(transient_end_s)}
    t0 = f"after t = {transient_end_s:g} s"
    lims = {
        "attitude_error_max": _Limit("attitude_error_max", "attitude error, max",
                                     f"<= {r['max_angle_error_deg']:g} deg per Euler angle ({t0})"),
        "attitude_error_rms": _Limit("attitude_error_rms", "attitude error, RMS",
                                     f"<= {r['rms_angle_error_deg']:g} deg per Euler angle ({t0})"),
        "alpha": _Limit("alpha", "angle of attack", f"<= {r['max_alpha_deg']:g} deg while q > 1 kPa"),
        "qalpha": _Limit("qalpha", "q alpha", f"<= {r['max_qalpha_Pa_deg']:,.0f} Pa deg over the flight"),
        "lift": _Limit("lift", "lift", f"<= {r['max_lift_N'] / 1e3:g} kN while q > 1 kPa"),
        "nozzle_saturation": _Limit("nozzle_saturation", "nozzle angle",
                                    f"<= {100 * r['max_nozzle_fraction']:g} % of the {lim_deg:.3g} deg limit "
                                    f"({nums['nozzle_limit_deg']:.3g} deg), never at the limit"),
        "out_of_plane": _Limit("out_of_plane", "out-of-plane drift |X|", f"<= {r['max_abs_x_m']:g} m"),
        "burnout_target": _Limit("burnout_target", "burnout state",
                                 f"altitude {tgt.altitude_m / 1e3:g} +- {r['burnout_altitude_tol_m'] / 1e3:g} km "
                                 f"and flight-path angle {tgt.flight_path_angle_deg:g} +- "
                                 f"{r['burnout_fpa_tol_deg']:g} deg"),
        "completed": _Limit("completed", "flight completed", "the flight reaches burnout"),
        "aero_table_covers_flight": _Limit("aero_table_covers_flight", "aero table coverage",
                                           "the flight's Mach range within the aerodynamic table's"),
    }
    return lims, nums


# ----------------------------------------------------------------------------- the runs
@dataclass
class _Runs:
    """The runs of a store in memory (no histories): what every section is computed from."""

    index: np.ndarray
    seeds: list[dict[str, Any]]
    status: list[str]
    metrics: list[dict[str, Any]]
    passes: list[dict[str, bool]]
    wall_s: np.ndarray
    finished: list[str]

    def __len__(self) -> int:
        return int(self.index.size)

    def column(self, name: str) -> np.ndarray:
        return np.array([_num(m.get(name)) for m in self.metrics], dtype=float)

    def failed(self, req: str) -> np.ndarray:
        """True where run i failed ``req`` (missing counts as failed, as in the summary)."""
        return np.array([not p.get(req, False) for p in self.passes], dtype=bool)

    def draw_names(self) -> list[str]:
        names: dict[str, None] = {}
        for m in self.metrics:
            for k in m:
                if k.startswith("draw."):
                    names.setdefault(k[5:], None)
        return list(names)


def load_runs(store: CampaignStore) -> _Runs:
    """Every run of ``store`` (metrics, passes, seeds; no histories), in index order.

    Parameters
    ----------
    store : CampaignStore
        An open campaign store.

    Returns
    -------
    _Runs
        Index, seed, status, metrics, passes, wall time (s) and finish time of each run.
    """
    idx: list[int] = []
    seeds: list[dict[str, Any]] = []
    status: list[str] = []
    metrics: list[dict[str, Any]] = []
    passes: list[dict[str, bool]] = []
    wall: list[float] = []
    fin: list[str] = []
    for rec in store.runs():
        idx.append(rec.index)
        seeds.append(rec.seed)
        status.append(rec.status)
        metrics.append(rec.metrics)
        passes.append(rec.passes)
        wall.append(rec.wall_s)
        fin.append(rec.finished_utc)
    return _Runs(np.array(idx, dtype=int), seeds, status, metrics, passes, np.array(wall, dtype=float), fin)


def _requirement_names(runs: _Runs) -> list[str]:
    names: dict[str, None] = {}
    for p in runs.passes:
        for k in p:
            names.setdefault(k, None)
    return sorted(names, key=lambda k: (REQUIREMENT_ORDER.index(k) if k in REQUIREMENT_ORDER else 99, k))


def _requirement_stats(runs: _Runs, names: Sequence[str], lims: Mapping[str, _Limit]) -> dict[str, dict[str, Any]]:
    n = len(runs)
    out: dict[str, dict[str, Any]] = {}
    for k in [*names, "(all requirements)"]:
        if k == "(all requirements)":
            ok = np.array([bool(p) and all(p.get(r, False) for r in names) for p in runs.passes], dtype=bool)
        else:
            ok = ~runs.failed(k)
        s = int(ok.sum())
        lb = clopper_pearson_lower(s, n, CONFIDENCE) if n else 0.0
        frac = s / n if n else math.nan
        if lb >= GOAL:
            standing = "shown"
            text = f"shown: the pass probability is at least {_pct(GOAL)} at {_pct(CONFIDENCE, 0)} confidence"
        elif frac >= GOAL:
            need = zero_failure_runs(GOAL, CONFIDENCE)
            standing = "not shown"
            text = (f"consistent with {_pct(GOAL)} but not shown at {_pct(CONFIDENCE, 0)} confidence (0 failures "
                    f"in {need:,} runs would show it)")
        else:
            standing = "not met"
            text = f"NOT met: {_pct(frac)} of the runs pass, below the {_pct(GOAL)} goal"
        lim = lims.get(k)
        out[k] = {"label": lim.label if lim else k, "limit": lim.text if lim else "every requirement",
                  "passes": s, "failures": n - s, "n": n, "fraction": frac, "lower_bound": lb,
                  "confidence": CONFIDENCE, "goal": GOAL, "standing": standing, "standing_text": text,
                  "sentence": (f"{k}: {s:,} of {n:,} runs pass ({_pct(frac)}); the pass probability is at least "
                               f"{_pct(lb)} at {_pct(CONFIDENCE, 0)} confidence (Clopper-Pearson lower bound)"),
                  "failed_runs": [int(i) for i in runs.index[~ok][:50]]}
    return out


def _worst_runs(runs: _Runs, lims: Mapping[str, _Limit], nums: Mapping[str, float], store_path: str,
                n_worst: int = N_WORST) -> list[dict[str, Any]]:
    """The runs with the largest requirement ratio (metric / limit; > 1 fails)."""
    rows = []
    for j in range(len(runs)):
        m = runs.metrics[j]
        ratios = {k: lim.ratio(m, runs.passes[j], nums) for k, lim in lims.items()}
        key = max(ratios, key=lambda k: ratios[k])
        rows.append((ratios[key], -int(runs.index[j]), j, key, ratios))
    rows.sort(reverse=True)
    out = []
    for ratio, _, j, key, ratios in rows[:n_worst]:
        i = int(runs.index[j])
        out.append({"index": i, "worst_ratio": ratio, "worst_requirement": key,
                    "failed": sorted((k for k, v in runs.passes[j].items() if not v),
                                     key=lambda k: REQUIREMENT_ORDER.index(k) if k in REQUIREMENT_ORDER else 99),
                    "status": runs.status[j], "seed": runs.seeds[j],
                    "noise_seed": runs.metrics[j].get("noise_seed"),
                    "ratios": ratios,
                    "metrics": {k: runs.metrics[j].get(k) for k in ("max_angle_error_deg", "rms_angle_error_deg",
                                                                    "max_alpha_deg", "max_qalpha_Pa_deg",
                                                                    "max_lift_N", "max_nozzle_angle_deg",
                                                                    "max_abs_x_m", "burnout_altitude_m",
                                                                    "burnout_flight_path_angle_deg")},
                    "replay": f"lvctl montecarlo replay {shlex.quote(store_path)} --run {i}"})
    return out


# ----------------------------------------------------------------------------- drivers
def _features(runs: _Runs, table: Mapping[str, Any]) -> list[tuple[str, str, str, np.ndarray]]:
    """``(group, label, unit, values)`` of every drawn parameter and its derived features."""
    out: list[tuple[str, str, str, np.ndarray]] = []
    names = runs.draw_names()
    base: dict[str, list[str]] = {}
    for k in names:
        base.setdefault(k.split("[")[0], []).append(k)
    for p, comps in base.items():
        unit = PARAMETERS[p][0] if p in PARAMETERS else "?"
        dist = table[p].distribution if p in table else "normal"
        cols = [runs.column(f"draw.{c}") for c in comps]
        for c, v in zip(comps, cols, strict=True):
            out.append((p, c, unit, v))
            if dist != "halfnormal" and p != "wind_azimuth":
                out.append((p, f"|{c}|", unit, np.abs(v)))
        if len(cols) > 1:
            out.append((p, f"|{p}| (norm of the {len(cols)} draws)", unit, np.sqrt(sum(v * v for v in cols))))
    if "wind_azimuth" in base and "wind_peak" in base:
        az = runs.column("draw.wind_azimuth")
        pk = np.abs(runs.column("draw.wind_peak"))
        out.append(("wind (peak x direction)", "tailwind component of the wind peak (peak x cos azimuth)", "m/s",
                    pk * np.cos(az)))
        out.append(("wind (peak x direction)", "crosswind magnitude of the wind peak (peak x |sin azimuth|)",
                    "m/s", pk * np.abs(np.sin(az))))
        out.append(("wind (peak x direction)", "crosswind toward +X (peak x sin azimuth)", "m/s", pk * np.sin(az)))
    return out


def failure_drivers(runs: _Runs, req: str, table: Mapping[str, Any], top: int = N_DRIVERS) -> dict[str, Any]:
    """The drawn parameters most associated with failing ``req`` (see the module docstring).

    Parameters
    ----------
    runs : _Runs
        The campaign's runs (:func:`load_runs`), their ``draw.*`` metrics.
    req : str
        The requirement's name.
    table : mapping
        The campaign's dispersions by parameter name (their ``distribution``).
    top : int, default N_DRIVERS
        Entries kept in ``top``.

    Returns
    -------
    dict
        ``{"requirement", "failures", "n", "ranked": [...all groups...], "top": [...],
        "bonferroni_p"}``; each entry has ``parameter`` (group), ``feature``, ``unit``,
        ``mean_fail``, ``mean_pass``, ``std``, ``shift_sigma``, ``r``, ``p_value``,
        ``significant``. ``ranked`` and ``top`` are empty (and ``bonferroni_p`` missing)
        when no run or every run fails.
    """
    from scipy.stats import t as student_t

    fail = runs.failed(req)
    n = len(runs)
    k = int(fail.sum())
    res: dict[str, Any] = {"requirement": req, "failures": k, "n": n, "ranked": [], "top": []}
    if k == 0 or k == n:
        return res
    best: dict[str, dict[str, Any]] = {}
    feats = _features(runs, table)
    groups = {g for g, *_ in feats}
    alpha = 0.05 / max(1, len(groups))
    res["bonferroni_p"] = alpha
    for group, label, unit, v in feats:
        ok = np.isfinite(v)
        if ok.sum() < 3:
            continue
        vv, ff = v[ok], fail[ok]
        kk, nn = int(ff.sum()), int(ff.size)
        if kk == 0 or kk == nn:
            continue
        sd = float(np.std(vv))
        if not sd > 0:
            continue
        mf, mp = float(vv[ff].mean()), float(vv[~ff].mean())
        shift = (mf - mp) / sd
        r = float(np.clip(shift * math.sqrt(kk * (nn - kk)) / nn, -1.0, 1.0))
        if abs(r) >= 1.0:
            pval = 0.0
        else:
            tstat = r * math.sqrt((nn - 2) / (1.0 - r * r)) if nn > 2 else 0.0
            pval = float(2.0 * student_t.sf(abs(tstat), max(1, nn - 2)))
        row = {"parameter": group, "feature": label, "unit": unit, "mean_fail": mf, "mean_pass": mp,
               "std": sd, "shift_sigma": shift, "r": r, "p_value": pval, "significant": pval <= alpha}
        if group not in best or abs(r) > abs(best[group]["r"]):
            best[group] = row
    ranked = sorted(best.values(), key=lambda d: -abs(d["r"]))
    res["ranked"] = ranked
    res["top"] = ranked[:top]
    return res


def _driver_sentence(d: Mapping[str, Any]) -> str:
    direction = "larger" if d["shift_sigma"] > 0 else "smaller"
    s = (f"{d['feature']}: {abs(d['shift_sigma']):.2f} sigma {direction} in the failing runs (mean "
         f"{d['mean_fail']:.4g} vs {d['mean_pass']:.4g} {d['unit']}), r = {d['r']:+.2f}, p = {d['p_value']:.2g}")
    if not d["significant"]:
        s += " (not significant after the Bonferroni correction: possibly chance)"
    return s


# ----------------------------------------------------------------------------- figures
def _envelope_panels(store: CampaignStore, nums: Mapping[str, float], rate_hz: float) -> tuple[list[Any], dict[str, Any]]:
    from launchctl.outputs.plots import EnvelopePanel

    have = set(store.history_names())
    need = ("attitude_error_deg", "alpha_deg", "qalpha_kPa_deg", "nozzle_angle_deg")
    if not all(h in have for h in need):
        return [], {}
    t_end = max(float(t[-1]) for _, t, _ in store.histories("attitude_error_deg"))
    dt = 1.0 / rate_hz if rate_hz > 0 else 1.0
    grid = np.arange(0.0, t_end + 1e-9, dt)

    def gated_alpha() -> Any:
        for (_, t, a), (_, _t2, qa) in zip(store.histories("alpha_deg"), store.histories("qalpha_kPa_deg"),
                                           strict=True):
            a = a.astype(float)
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(np.abs(a) > 1e-9, qa.astype(float) / a, np.nan)
            yield t, np.where(q > QBAR_AERO_KPA, a, np.nan)

    envs = {
        "attitude_error_deg": percentile_envelopes(grid, ((t, y) for _, t, y in store.histories("attitude_error_deg")),
                                                   PERCENTILES),
        "alpha_deg": percentile_envelopes(grid, gated_alpha(), PERCENTILES),
        "qalpha_kPa_deg": percentile_envelopes(grid, ((t, y) for _, t, y in store.histories("qalpha_kPa_deg")),
                                               PERCENTILES),
        "nozzle_angle_deg": percentile_envelopes(grid, ((t, y) for _, t, y in store.histories("nozzle_angle_deg")),
                                                 PERCENTILES),
    }
    panels = [
        EnvelopePanel("attitude error (norm of the three Euler-angle errors)", "attitude error", "deg",
                      grid, PERCENTILES, envs["attitude_error_deg"].values, envs["attitude_error_deg"].count,
                      requirement=nums["max_angle_error_deg"],
                      requirement_label=f"requirement <= {nums['max_angle_error_deg']:g} deg per angle "
                                        f"(after t = {nums['transient_end_s']:g} s)",
                      requirement_from_s=nums["transient_end_s"],
                      note="the norm is >= each angle's error: above the line is not necessarily a failure"),
        EnvelopePanel("angle of attack while q > 1 kPa", "angle of attack alpha", "deg",
                      grid, PERCENTILES, envs["alpha_deg"].values, envs["alpha_deg"].count,
                      requirement=nums["max_alpha_deg"],
                      requirement_label=f"requirement <= {nums['max_alpha_deg']:g} deg",
                      note="samples at q <= 1 kPa left out: alpha at low airspeed is no load"),
        EnvelopePanel("q alpha (dynamic pressure x angle of attack)", "q alpha", "kPa deg",
                      grid, PERCENTILES, envs["qalpha_kPa_deg"].values, envs["qalpha_kPa_deg"].count,
                      requirement=nums["max_qalpha_Pa_deg"] / 1e3,
                      requirement_label=f"requirement <= {nums['max_qalpha_Pa_deg'] / 1e3:g} kPa deg"),
        EnvelopePanel("largest nozzle angle", "nozzle angle (largest of xi, zeta_L, zeta_R)", "deg",
                      grid, PERCENTILES, envs["nozzle_angle_deg"].values, envs["nozzle_angle_deg"].count,
                      requirement=nums["nozzle_limit_deg"],
                      requirement_label=f"requirement <= {nums['nozzle_limit_deg']:.3g} deg "
                                        f"({100 * nums['max_nozzle_fraction']:g} % of the limit)",
                      extra_lines=[(nums["nozzle_max_deg"], f"limit {nums['nozzle_max_deg']:.3g} deg")],
                      log=True, ylim=(1e-3, 2.0 * nums["nozzle_max_deg"]), note="logarithmic scale"),
    ]
    summary = {name: {"t_s": e.t.tolist(), "percentiles": list(e.percentiles),
                      "values": np.round(e.values, 6).tolist(), "count": e.count.tolist()}
               for name, e in envs.items()}
    return panels, summary


def _histogram_panels(runs: _Runs, nums: Mapping[str, float]) -> list[Any]:
    from launchctl.outputs.plots import HistogramPanel

    tgt_a = nums["target_altitude_m"] / 1e3
    tol_a = nums["burnout_altitude_tol_m"] / 1e3
    tgt_g, tol_g = nums["target_fpa_deg"], nums["burnout_fpa_tol_deg"]
    spec = [
        ("max attitude error (worst Euler angle)", "max attitude error", "deg", "max_angle_error_deg", 1.0,
         [(nums["max_angle_error_deg"], f"requirement {nums['max_angle_error_deg']:g} deg")], "attitude_error_max"),
        ("RMS attitude error (worst Euler angle)", "RMS attitude error", "deg", "rms_angle_error_deg", 1.0,
         [(nums["rms_angle_error_deg"], f"requirement {nums['rms_angle_error_deg']:g} deg")], "attitude_error_rms"),
        ("max angle of attack (q > 1 kPa)", "max alpha", "deg", "max_alpha_deg", 1.0,
         [(nums["max_alpha_deg"], f"requirement {nums['max_alpha_deg']:g} deg")], "alpha"),
        ("max q alpha", "max q alpha", "kPa deg", "max_qalpha_Pa_deg", 1e-3,
         [(nums["max_qalpha_Pa_deg"] / 1e3, f"requirement {nums['max_qalpha_Pa_deg'] / 1e3:g} kPa deg")], "qalpha"),
        ("max lift (q > 1 kPa)", "max lift", "kN", "max_lift_N", 1e-3,
         [(nums["max_lift_N"] / 1e3, f"requirement {nums['max_lift_N'] / 1e3:g} kN")], "lift"),
        ("max nozzle angle", "max nozzle angle", "deg", "max_nozzle_angle_deg", 1.0,
         [(nums["nozzle_limit_deg"], f"requirement {nums['nozzle_limit_deg']:.3g} deg")], "nozzle_saturation"),
        ("max out-of-plane drift |X|", "max |X|", "m", "max_abs_x_m", 1.0,
         [(nums["max_abs_x_m"], f"requirement {nums['max_abs_x_m']:g} m")], "out_of_plane"),
        ("burnout altitude", "burnout altitude", "km", "burnout_altitude_m", 1e-3,
         [(tgt_a - tol_a, f"target {tgt_a:g} +- {tol_a:g} km"), (tgt_a + tol_a, "")], "burnout_target"),
        ("burnout flight-path angle", "burnout flight-path angle", "deg", "burnout_flight_path_angle_deg", 1.0,
         [(tgt_g - tol_g, f"target {tgt_g:g} +- {tol_g:g} deg"), (tgt_g + tol_g, "")], "burnout_target"),
    ]
    panels = []
    for title, q, unit, metric, scale, lines, req in spec:
        lines = [(v, lab or "_") for v, lab in lines]
        panels.append(HistogramPanel(title, q, unit, runs.column(metric) * scale, lines=lines,
                                     fail=runs.failed(req)))
    return panels


def _frequency_figures(frequency: Mapping[str, Any], mreq: Any) -> Any:
    from launchctl.outputs.plots import HistogramPanel, plot_metric_histograms

    panels = []
    for k, (label, unit, attr) in MARGINS.items():
        vals = np.array([float(r["worst"][k]["value"]) for r in frequency["runs"] if r.get("worst")], dtype=float)
        req = float(getattr(mreq, attr))
        shown = np.where(np.isfinite(vals), vals, np.nan)
        panels.append(HistogramPanel(f"worst {label} over the flight, per dispersed model", label, unit, shown,
                                     lines=[(req, f"requirement >= {req:g} {unit}".replace(" -", ""))],
                                     fail=~(vals >= req), bins=20))
    return plot_metric_histograms(panels, title=f"Frequency-domain Monte Carlo: {len(frequency['runs'])} dispersed "
                                                f"linear models, {str(frequency.get('law', '')).upper()} schedule")


def _tornado_figures(tornado: Mapping[str, Any], mreq: Any) -> dict[str, Any]:
    from launchctl.outputs.plots import plot_tornado

    figs = {}
    for k, (label, unit, attr) in MARGINS.items():
        rows = []
        for r in tornado["rows"]:
            lab = f"{r['name']} (+-{r['scale']:g} {r['unit']})"
            if r["name"] == "wind_peak":
                lab = f"wind_peak {r['scale']:g} m/s (tailwind | headwind)"
            rows.append((lab, float(r["minus"][k]), float(r["plus"][k])))
        figs[f"tornado_{k}"] = plot_tornado(float(tornado["nominal"][k]), rows, quantity=f"worst {label}", unit=unit,
                                            requirement=float(getattr(mreq, attr)),
                                            title=f"Tornado: worst {label} over the flight, one parameter at a "
                                                  f"time at -3 / +3 sigma ({str(tornado.get('law', '')).upper()})")
    return figs


# ----------------------------------------------------------------------------- HTML
#: Cell status of a value that is not shown / not computed: neutral grey, never a failure.
NOT_SHOWN = "na"
#: Texts of cells that hold no value (not computed): shown neutral whatever their status.
_NO_VALUE_TEXTS = ("n/a", "not shown", "not computed")
_NA_CSS = "td.na{background:#e6e6e6;color:#444}.verdict.na{background:#ececec;border:1px solid #888}"


def _cell_class(text: str, ok: bool | str | None) -> str | None:
    """The CSS class of a table cell: ``ok``, ``fail``, ``na`` (not shown / not computed,
    grey) or None (no colour)."""
    if ok is None:
        return None
    if ok == NOT_SHOWN or str(text).strip().lower() in _NO_VALUE_TEXTS:
        return "na"
    return "ok" if ok else "fail"


def pass_fraction_rows(stats: Mapping[str, Mapping[str, Any]],
                       names: Sequence[str]) -> list[list[tuple[str, bool | str | None]]]:
    """The cells of the pass-fraction table, ``(text, status)`` per requirement and for
    all of them together. A requirement met in every run whose goal is not shown (too
    few runs) is no failure: its lower-bound and standing cells are :data:`NOT_SHOWN`
    (grey), not red. The first cell is the requirement's label with its key in
    parentheses (``attitude error, max (attitude_error_max)``).

    Parameters
    ----------
    stats : mapping
        Per requirement name and ``"(all requirements)"``: its pass statistics (``label``,
        ``limit``, ``passes``, ``failures``, ``n``, ``fraction``, ``lower_bound``, ``standing``).
    names : sequence of str
        The requirements, in table order.

    Returns
    -------
    list of list of (str, bool or str or None)
        Per row: requirement, limit, passes, failures, runs, pass fraction, lower bound and
        standing; status True green, False red, :data:`NOT_SHOWN` grey, None plain.
    """
    rows: list[list[tuple[str, bool | str | None]]] = []
    states: dict[str, bool | str] = {"shown": True, "not shown": NOT_SHOWN}
    for k in [*names, "(all requirements)"]:
        s = stats[k]
        shown = states.get(s["standing"], False)
        lb: bool | str = True if s["lower_bound"] >= GOAL else (NOT_SHOWN if shown == NOT_SHOWN else False)
        name = k if s.get("label", k) == k else f"{s['label']} ({k})"  # readable, and the key to grep
        rows.append([(name, None), (s["limit"], None), (f"{s['passes']:,}", None), (f"{s['failures']:,}", None),
                     (f"{s['n']:,}", None), (_pct(s["fraction"]), s["failures"] == 0),
                     (_pct(s["lower_bound"]), lb), (s["standing"], shown)])
    return rows


def verdict_state(stats: Mapping[str, Mapping[str, Any]], names: Sequence[str]) -> bool | str:
    """The colour of the verdict box, in agreement with the pass-fraction cells it
    summarises: False (red) when a requirement failed in some run, :data:`NOT_SHOWN`
    (grey) when none failed but the goal is not shown for every requirement, True
    (green) when it is shown for every one.

    Parameters
    ----------
    stats : mapping
        Pass statistics per requirement name (``failures``, ``standing``).
    names : sequence of str
        The requirements summarised.

    Returns
    -------
    bool or str
        False, :data:`NOT_SHOWN` or True.
    """
    if any(stats[k]["failures"] > 0 for k in names):
        return False
    return True if all(stats[k]["standing"] == "shown" for k in names) else NOT_SHOWN


def _table(hdr: Sequence[str], rows: Sequence[Sequence[tuple[str, bool | str | None]]], n_left: int = 1,
           table_id: str | None = None) -> str:
    """An HTML table of ``(text, status)`` cells: True green, False red, None plain, and
    :data:`NOT_SHOWN` (or a cell without a value, "n/a") neutral grey."""
    from launchctl.outputs.html import escape as _h

    idt = f' id="{_h(table_id)}"' if table_id else ""
    out = [f'<div class="scroll"><table{idt}><thead><tr>']
    left = ' class="l"'
    out += [f"<th{left if k < n_left else ''}>{_h(x)}</th>" for k, x in enumerate(hdr)]
    out.append("</tr></thead><tbody>")
    for row in rows:
        cells = []
        for k, (v, ok) in enumerate(row):
            cls = [c for c in (_cell_class(v, ok), "l" if k < n_left else None) if c]
            attr = f' class="{" ".join(cls)}"' if cls else ""
            cells.append(f"<td{attr}>{_h(v)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _html(doc: Mapping[str, Any], sections: Sequence[tuple[str, list[Any]]], figs: Mapping[str, bytes]) -> str:
    import base64

    from launchctl.outputs.html import REPORT_CSS as _CSS
    from launchctl.outputs.html import escape as _h

    hp = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
          f"<title>{_h(doc['title'])}</title>", f"<style>{_CSS}\ncode{{background:#f3f3f3;padding:0 .2em}}{_NA_CSS}</style>",
          "</head><body>", f"<h1>{_h(doc['title'])}</h1>"]
    for heading, blocks in sections:
        anchor = "".join(c if c.isalnum() else "-" for c in heading.lower()).strip("-")
        hp.append(f'<h2 id="{_h(anchor)}">{_h(heading)}</h2>')
        for b in blocks:
            kind = b[0]
            if kind == "verdict":
                cls = "na" if b[2] == NOT_SHOWN else ("ok" if b[2] else "fail")
                hp.append(f'<div class="verdict {cls}">{_h(b[1])}</div>')
            elif kind == "p":
                hp.append(f"<p>{_h(b[1])}</p>")
            elif kind == "code":
                hp.append(f"<p><code>{_h(b[1])}</code></p>")
            elif kind == "h3":
                hp.append(f"<h3>{_h(b[1])}</h3>")
            elif kind == "ul":
                hp.append("<ul>" + "".join(f"<li>{_h(x)}</li>" for x in b[1]) + "</ul>")
            elif kind == "table":
                hp.append(_table(b[1], b[2], b[3], b[4] if len(b) > 4 else None))
            elif kind == "fig":
                name, cap = b[1], b[2]
                if name not in figs:
                    continue
                data = base64.b64encode(figs[name]).decode("ascii")
                hp.append(f'<figure><img alt="{_h(name)}" src="data:image/png;base64,{data}">'
                          f"<figcaption>{_h(cap)}</figcaption></figure>")
    hp.append('<p class="small">Machine-readable twin: mc_report.json (same folder).</p>')
    hp.append("</body></html>")
    return "\n".join(hp) + "\n"


# ----------------------------------------------------------------------------- entry points
def report_paths(out_dir: str | Path, *, frequency: bool = False, tornado: bool = False) -> dict[str, Path]:
    """The files :func:`write_mc_report` writes into ``out_dir`` (key -> path).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The report folder.
    frequency : bool, default False
        The report has the frequency-domain margins figure.
    tornado : bool, default False
        The report has the tornado charts (one per margin).

    Returns
    -------
    dict of str to pathlib.Path
        ``"json"``, ``"html"`` and ``"png:<name>"`` per figure.
    """
    out = Path(out_dir)
    names = [FIG_ENVELOPES, FIG_HISTOGRAMS, FIG_BURNOUT, FIG_DRIVERS]
    if frequency:
        names.append(FIG_FREQUENCY)
    if tornado:
        names += [f"tornado_{k}" for k in MARGINS]
    paths = {"json": out / REPORT_FILES[0], "html": out / REPORT_FILES[1]}
    paths.update({f"png:{n}": out / f"{n}.png" for n in names})
    return paths


def check_report_target(out_dir: str | Path, *, force: bool = False, frequency: bool = False,
                        tornado: bool = False) -> None:
    """ConfigError if the report cannot be written there (a file in the way, or existing
    report files without ``force``); nothing is written.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The report folder.
    force : bool, default False
        Existing report files may be replaced.
    frequency, tornado : bool, default False
        The report's optional figures (see :func:`report_paths`).

    Raises
    ------
    ConfigError
        ``out_dir`` is a file, or (without ``force``) a report file exists.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"report folder {str(out)!r} exists and is not a folder")
    if not force:
        for p in report_paths(out, frequency=frequency, tornado=tornado).values():
            if p.exists():
                raise ConfigError(f"{str(p)!r} exists; pass --force (force=True in Python) to overwrite the report")


def _check_frequency(frequency: Any) -> None:
    if not isinstance(frequency, Mapping) or not isinstance(frequency.get("runs"), list) or \
            not isinstance(frequency.get("worst"), Mapping) or not frequency["runs"]:
        raise ConfigError("frequency must be the result of launchctl.verify.montecarlo.frequency_mc (keys runs, worst)")
    for k in MARGINS:
        if k not in frequency["worst"]:
            raise ConfigError(f"frequency['worst'] lacks the margin {k!r}")


def _check_tornado(tornado: Any) -> None:
    if not isinstance(tornado, Mapping) or not isinstance(tornado.get("rows"), list) or \
            not isinstance(tornado.get("nominal"), Mapping):
        raise ConfigError("tornado must be the result of launchctl.verify.montecarlo.tornado (keys nominal, rows)")
    for k in MARGINS:
        if k not in tornado["nominal"]:
            raise ConfigError(f"tornado['nominal'] lacks the margin {k!r}")


def _timing(runs: _Runs) -> dict[str, Any]:
    out: dict[str, Any] = {"run_wall_s_total": float(runs.wall_s.sum()) if len(runs) else 0.0,
                           "run_wall_s_mean": float(runs.wall_s.mean()) if len(runs) else None}
    try:
        ts = sorted(_dt.datetime.fromisoformat(f.replace("Z", "+00:00")) for f in runs.finished if f)
    except ValueError:
        ts = []
    if len(ts) >= 2:
        span = (ts[-1] - ts[0]).total_seconds()
        out["finished_span_s"] = span
        out["throughput_runs_per_s"] = (len(ts) - 1) / span if span > 0 else None
    return out


def requirement_failures(config: Mapping[str, Any], runs: _Runs, max_deflection_rad: float) -> dict[str, Any]:
    """The failed requirements of a campaign, as the terminal names them.

    Parameters
    ----------
    config : mapping
        The store's configuration (its ``requirements`` table).
    runs : _Runs
        The runs (:func:`load_runs`).
    max_deflection_rad : float
        The vehicle's nozzle limit, rad.

    Returns
    -------
    dict
        ``{"set": "dispersed" | "nominal" | "custom", "label": "dispersed set",
        "requirements": {...}, "n": runs, "n_failed": runs failing some requirement,
        "failed": [...]}`` with one entry per failed row of
        :func:`launchctl.verify.verification.requirement_rows` (name, value, limit, unit,
        relation): the worst run's value (largest value / limit; a missing value or a stopped
        flight is the worst), the run's index (``run``), the number of runs failing that
        row (``failures``) and ``n``.
    """
    from launchctl.verify.verification import (
        VerificationRequirements,
        requirement_rows,
        requirement_set_name,
    )

    req = VerificationRequirements.from_dict(dict(config["requirements"]))
    name = requirement_set_name(req)
    worst: dict[str, list[Any]] = {}  # row name -> [ratio, row, run index, count]
    n_failed = 0
    for j in range(len(runs)):
        rows = requirement_rows(runs.metrics[j], req, max_deflection_rad, passes=runs.passes[j])
        bad = [r for r in rows if not r.passed]
        if bad or not all(runs.passes[j].values()):
            n_failed += 1
        for r in bad:
            if isinstance(r.value, int | float) and isinstance(r.limit, int | float) and r.limit > 0:
                ratio = float(r.value) / float(r.limit)
            else:
                ratio = math.inf
            w = worst.get(r.name)
            if w is None:
                worst[r.name] = [ratio, r, int(runs.index[j]), 1]
            else:
                w[3] += 1
                if ratio > w[0]:
                    w[0], w[1], w[2] = ratio, r, int(runs.index[j])
    failed = [{"name": r.name, "value": r.value, "limit": r.limit, "unit": r.unit, "relation": r.relation,
               "run": i, "failures": k, "n": len(runs)} for _, r, i, k in worst.values()]
    return {"set": name, "label": f"{name} set", "requirements": asdict(req), "n": len(runs), "n_failed": n_failed,
            "failed": failed}


def failure_lines(fails: Mapping[str, Any]) -> list[str]:
    """``FAIL alpha: 12.3 deg > 10 deg in run 7 (worst of 3 of 16 runs failing) (dispersed set)``
    per failed requirement of :func:`requirement_failures`, or one ``PASS`` line.

    Parameters
    ----------
    fails : mapping
        The result of :func:`requirement_failures`.

    Returns
    -------
    list of str
        The terminal lines.
    """
    from launchctl.verify.verification import RequirementRow, format_row

    if not fails["failed"]:
        if fails["n"] == 1:
            return [f"PASS: every requirement met ({fails['label']})"]
        return [f"PASS: every requirement met in all {fails['n']:,} runs ({fails['label']})"]
    out = []
    for f in fails["failed"]:
        k, n = f["failures"], f["n"]
        if n == 1:
            where = f"in run {f['run']}"
        elif k > 1:
            where = f"in run {f['run']} (worst of {k:,} of {n:,} runs failing)"
        else:
            where = f"in run {f['run']} (1 of {n:,} runs failing)"
        out.append(format_row(RequirementRow(f["name"], f["value"], f["limit"], f["unit"], False, f["relation"],
                                             where), fails["label"]))
    return out


def campaign_failures(store_path: str | Path) -> dict[str, Any]:
    """:func:`requirement_failures` of a campaign store.

    Parameters
    ----------
    store_path : str or pathlib.Path
        A Monte Carlo campaign store (only read).

    Returns
    -------
    dict
        See :func:`requirement_failures` (the nozzle limit of the stored vehicle, or of the
        built-in one when the stored inputs cannot be loaded).
    """
    with open_store(store_path) as st:
        cfg = st.config
        runs = load_runs(st)
    veh, _, _, _ = _inputs_or_builtin(cfg)
    return requirement_failures(cfg, runs, veh.nozzle.max_deflection_rad)


def campaign_digest(store_path: str | Path, *, n_worst: int = 5) -> dict[str, Any]:
    """What ``lvctl montecarlo run`` prints after the engine's summary: the worst runs by
    requirement ratio (with seeds and replay commands) and the top driver of each
    requirement that fails in some run.

    Parameters
    ----------
    store_path : str or pathlib.Path
        A Monte Carlo campaign store (only read).
    n_worst : int, default 5
        Worst runs listed.

    Returns
    -------
    dict
        ``requirements`` (pass statistics per requirement), ``worst`` (the worst runs, with
        replay commands), ``drivers`` (top driver per partly failed requirement),
        ``timing``, ``notes`` and ``failures`` (:func:`requirement_failures`).
    """
    with open_store(store_path) as st:
        cfg = st.config
        runs = load_runs(st)
        table = {d.name: d for d in parse_dispersions(cfg.get("dispersions", {}))}
    veh, _, prog, notes = _inputs_or_builtin(cfg)
    lims, nums = requirement_limits(cfg, veh.nozzle.max_deflection_rad, prog.transient_end_s)
    stats = _requirement_stats(runs, _requirement_names(runs), lims)
    drivers = {}
    for k, s in stats.items():
        if k != "(all requirements)" and 0 < s["failures"] < s["n"]:
            d = failure_drivers(runs, k, table, top=1)
            if d["top"]:
                drivers[k] = d["top"][0]
    return {"requirements": stats, "worst": _worst_runs(runs, lims, nums, str(store_path), n_worst),
            "drivers": drivers, "timing": _timing(runs), "notes": notes,
            "failures": requirement_failures(cfg, runs, veh.nozzle.max_deflection_rad)}


def _inputs_or_builtin(cfg: Mapping[str, Any]) -> tuple[Any, Any, Any, list[str]]:
    try:
        return campaign_inputs(cfg)
    except ConfigError as exc:
        from launchctl.flight.guidance import default_program
        from launchctl.vehicle.config import load_vehicle

        return (load_vehicle(), None, default_program(),
                [f"the campaign's inputs cannot be loaded now ({exc.message}); the nozzle limit and the "
                 "pitch-over time of the built-in vehicle and program are used for the requirement lines"])


@dataclass
class _Campaign:
    """What the report reads from a campaign store (read once; the store is closed after)."""

    cfg: dict[str, Any]
    runs: _Runs
    summary: Any  # launchctl.campaign.CampaignSummary
    disp: tuple[Any, ...]  # the dispersion table, in the order of PARAMETERS
    table: dict[str, Any]  # the dispersions by name
    veh: Any
    notes: list[str]
    lims: dict[str, _Limit]
    nums: dict[str, float]
    env_panels: list[Any]
    env_data: dict[str, Any]
    meta: dict[str, Any]


def _read_campaign(store_path: str | Path, store_label: str | None) -> _Campaign:
    """Read the runs, the configuration and the envelopes of a store for the report."""
    st = open_store(store_path)
    try:
        cfg = st.config
        runs = load_runs(st)
        if not len(runs):
            raise ConfigError(f"campaign store {str(store_path)!r} holds no finished run yet")
        summary = summarize(st)
        order = list(PARAMETERS)  # the stored JSON sorts the names: back to the table's order
        disp = tuple(sorted(parse_dispersions(cfg.get("dispersions", {})),
                            key=lambda d: order.index(d.name) if d.name in order else len(order)))
        table = {d.name: d for d in disp}
        veh, _sched, prog, notes = _inputs_or_builtin(cfg)
        lims, nums = requirement_limits(cfg, veh.nozzle.max_deflection_rad, prog.transient_end_s)
        env_panels, env_data = _envelope_panels(st, nums, float(cfg.get("history_rate_hz", 1.0)))
        meta: dict[str, Any] = {"name": st.name, "store": store_label or str(st.path), "config_hash": st.config_hash,
                "campaign_seed": st.campaign_seed, "n_runs": st.n_runs, "n_done": len(runs), "created": st.created,
                "software_versions": st.software_versions, "seeding": st.seeding}
    finally:
        st.close()
    if not env_panels:
        notes.append("the store holds no time histories (campaign run without them): no envelopes")
    return _Campaign(cfg, runs, summary, disp, table, veh, notes, lims, nums, env_panels, env_data, meta)


def _dispersion_rows(runs: _Runs, disp: Sequence[Any]) -> list[dict[str, Any]]:
    """The rows of the dispersion table, with the mean and standard deviation actually drawn."""
    rows = table_rows(SimpleNamespace(dispersions=disp))
    for row in rows:
        comps = [c for c in runs.draw_names() if c.split("[")[0] == row["name"]]
        vals = np.concatenate([runs.column(f"draw.{c}") for c in comps]) if comps else np.zeros(0)
        vals = vals[np.isfinite(vals)]
        row["drawn_mean"] = float(vals.mean()) if vals.size else None
        row["drawn_std"] = float(vals.std()) if vals.size else None
        row["components"] = len(comps)
    return rows


def _report_figures(c: _Campaign, law: str, req_names: Sequence[str], drivers: Mapping[str, Any],
                    frequency: Mapping[str, Any] | None, tornado: Mapping[str, Any] | None,
                    mreq: Any) -> dict[str, Any]:
    """The figures of the report by name (envelopes, histograms, burnout, drivers, margins)."""
    from launchctl.outputs import plots

    runs, nums = c.runs, c.nums
    n = len(runs)
    alt_km = runs.column("burnout_altitude_m") / 1e3
    fpa = runs.column("burnout_flight_path_angle_deg")
    ok_all = np.array([bool(p) and all(p.values()) for p in runs.passes], dtype=bool)
    figures: dict[str, Any] = {}
    if c.env_panels:
        figures[FIG_ENVELOPES] = plots.plot_percentile_envelopes(
            c.env_panels, n_runs=n, title=f"Percentile envelopes over {n:,} dispersed flights ({law.upper()})")
    figures[FIG_HISTOGRAMS] = plots.plot_metric_histograms(
        _histogram_panels(runs, nums), title=f"Key metrics of {n:,} dispersed flights ({law.upper()}): red = the "
                                             "runs failing that panel's requirement")
    figures[FIG_BURNOUT] = plots.plot_burnout_dispersion(
        alt_km, fpa, ~runs.failed("burnout_target") if "burnout_target" in req_names else ok_all,
        target_altitude_km=nums["target_altitude_m"] / 1e3, target_fpa_deg=nums["target_fpa_deg"],
        tol_altitude_km=nums["burnout_altitude_tol_m"] / 1e3, tol_fpa_deg=nums["burnout_fpa_tol_deg"],
        inner_box=(1.0, 0.2), labels=("burnout requirement met", "burnout requirement failed"),
        title=f"Burnout dispersion of {n:,} flights ({law.upper()})")
    figures[FIG_DRIVERS] = plots.plot_driver_bars(
        {k: [(d["feature"], d["r"]) for d in v["ranked"][:8]] for k, v in drivers.items()},
        quantity="point-biserial correlation of the draw with failure r", unit="-",
        title="Failure drivers: the 8 parameters most associated with each failing requirement")
    if frequency is not None:
        figures[FIG_FREQUENCY] = _frequency_figures(frequency, mreq)
    if tornado is not None:
        figures.update(_tornado_figures(tornado, mreq))
    return figures


def _verdict(stats: Mapping[str, Mapping[str, Any]], req_names: Sequence[str], drivers: Mapping[str, Any],
             n: int) -> str:
    """The verdict sentence: every requirement met, or which fail and their top drivers."""
    all_stats = stats["(all requirements)"]
    verdict_ok = all(stats[k]["standing"] == "shown" for k in req_names)
    failing = [k for k in req_names if stats[k]["failures"] > 0]
    if not failing:
        verdict = (f"All {len(req_names)} requirements met in all {n:,} runs; every pass probability is at least "
                   f"{_pct(all_stats['lower_bound'])} at {_pct(CONFIDENCE, 0)} confidence.")
        if not verdict_ok:
            verdict += (f" The {_pct(GOAL, 0)} goal is not shown for every requirement (0 failures in "
                        f"{zero_failure_runs(GOAL, CONFIDENCE):,} runs would show it).")
    else:
        parts = []
        for k in failing:
            s = stats[k]
            top = drivers.get(k, {}).get("top") or []
            drv = f"; top driver {top[0]['parameter']} ({top[0]['feature']}, r = {top[0]['r']:+.2f})" if top else ""
            if s["failures"] == n:
                drv = "; it fails in every run, so no parameter can be singled out: the requirement or the nominal " \
                      "design is off"
            parts.append(f"{k} fails in {s['failures']:,} of {n:,} runs (pass {_pct(s['fraction'])}, lower bound "
                         f"{_pct(s['lower_bound'])}){drv}")
        verdict = (f"{all_stats['passes']:,} of {n:,} runs ({_pct(all_stats['fraction'])}) meet every requirement "
                   f"(lower bound {_pct(all_stats['lower_bound'])} at {_pct(CONFIDENCE, 0)} confidence). Failing: "
                   + "; ".join(parts) + ".")
    return verdict


def _report_doc(c: _Campaign, law: str, req_names: Sequence[str], stats: dict[str, dict[str, Any]],
                drivers: dict[str, Any], worst: list[dict[str, Any]], rows: list[dict[str, Any]],
                png: Mapping[str, bytes]) -> dict[str, Any]:
    """The report's data (``mc_report.json``), without the frequency and tornado results."""
    runs = c.runs
    n = len(runs)
    verdict = _verdict(stats, req_names, drivers, n)
    verdict_ok = all(stats[k]["standing"] == "shown" for k in req_names)
    title = f"Monte Carlo verification: {law.upper()}, {n:,} dispersed flights"
    return {
        "kind": "launchctl.mc_report", "version": 1, "title": title,
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "campaign": c.meta, "law": law, "config": c.cfg, "goal": GOAL, "confidence": CONFIDENCE,
        "verdict": verdict, "all_shown": verdict_ok, "status_counts": c.summary.status_counts,
        "requirements": stats, "dispersions": rows, "drivers": drivers, "worst": worst,
        "limits": c.nums, "timing": _timing(runs),
        "zero_failure_runs": {f"{r:g}": zero_failure_runs(r, CONFIDENCE) for r in (0.95, 0.99, 0.999)},
        "metrics": {k: _describe(runs.column(k)) for k in ("max_angle_error_deg", "rms_angle_error_deg",
                                                           "max_alpha_deg", "max_qalpha_Pa_deg", "max_lift_N",
                                                           "max_nozzle_angle_deg", "max_abs_x_m",
                                                           "burnout_altitude_m", "burnout_flight_path_angle_deg",
                                                           "burnout_speed_mps", "error_index")},
        "envelopes": c.env_data, "frequency": None, "tornado": None, "notes": c.notes,
        "failures": requirement_failures(c.cfg, runs, c.veh.nozzle.max_deflection_rad),
        "figures": [f"{k}.png" for k in png],
    }


def _frequency_summary(frequency: Mapping[str, Any], campaign_seed: Any, mreq: Any,
                       notes: list[str]) -> tuple[dict[str, Any], list[list[tuple[str, bool | None]]]]:
    """The frequency-domain results for the report: its JSON entry and the rows of its table.

    The models that could not be analysed, or fail a check other than the five margins,
    are added to ``notes``.
    """
    freq_rows: list[list[tuple[str, bool | None]]] = []
    same = frequency.get("seed") == campaign_seed
    fw = {}
    for k, (label, unit, attr) in MARGINS.items():
        w = frequency["worst"][k]
        req = float(getattr(mreq, attr))
        v = float(w["value"])
        ok = v >= req
        fw[k] = {**w, "requirement": req, "pass": ok, "label": label, "unit": unit}
        freq_rows.append([(label, None), (f">= {req:g} {unit}".replace(" -", ""), None), (_fmt(v), ok),
                          (str(w["run"]), None), ("-" if w["t_s"] is None else f"{float(w['t_s']):.2f}", None),
                          (str(w["loop"]), None),
                          ("pass" if ok else "FAIL", ok)])
    # models failing only a check that is not one of the five margins (closed-loop
    # stability by the eigenvalues, or the Nyquist count against them)
    other = [int(r["index"]) for r in frequency["runs"] if not r["all_pass"] and r.get("worst")
             and all(float(r["worst"][k]["value"]) >= float(getattr(mreq, a)) for k, (_l, _u, a) in MARGINS.items())]
    failed = [r for r in frequency["runs"] if not r.get("worst")]
    if failed:
        notes.append(f"{len(failed)} of {len(frequency['runs'])} dispersed linear models could not be analysed "
                     f"and count as failing: " + "; ".join(f"model {r['index']}: {r.get('status')} "
                                                          f"({r.get('message', '')})" for r in failed[:3])
                     + (" ..." if len(failed) > 3 else ""))
    if other:
        notes.append(f"{len(other)} of {len(frequency['runs'])} dispersed linear models (model(s) "
                     f"{', '.join(map(str, other[:10]))}) meet every margin requirement but fail another check of "
                     "the analysis (the nominal closed-loop stability or the consistency of the Nyquist count "
                     "with the closed-loop poles); the frequency-domain pass fraction counts them as failing")
    entry = {"law": frequency.get("law"), "other_check_failures": other, "n": len(frequency["runs"]), "seed": frequency.get("seed"),
             "times_s": frequency.get("times_s"), "pass_fraction": frequency.get("pass_fraction"),
             "worst": fw, "same_draws_as_runs": same,
             "status_counts": frequency.get("status_counts"),
             "runs": [{"index": r["index"], "all_pass": r["all_pass"], "worst": r["worst"],
                       "status": r.get("status", "ok"), "message": r.get("message")}
                      for r in frequency["runs"]]}
    return entry, freq_rows


def _sections_campaign(c: _Campaign, doc: Mapping[str, Any], req_names: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """The sections "Verdict", "The campaign", "Dispersions" and "Pass fractions"."""
    meta, stats, timing, law, n = c.meta, doc["requirements"], doc["timing"], doc["law"], len(c.runs)
    sections: list[tuple[str, list[Any]]] = []
    sections.append(("Verdict", [("verdict", doc["verdict"], verdict_state(stats, req_names)),
                                 ("p", f"Goal per requirement: pass probability >= {_pct(GOAL)}, shown when the "
                                       f"one-sided Clopper-Pearson lower bound at {_pct(CONFIDENCE, 0)} confidence "
                                       "reaches it.")]
                     + [("p", "Note: " + s) for s in c.notes]))
    thr = timing.get("throughput_runs_per_s")
    camp = [f"Store {meta['store']} (campaign {meta['name']!r}, config hash {meta['config_hash'][:16]}), "
            f"controller {law.upper()}, campaign seed {meta['campaign_seed']}, {n:,} of {meta['n_runs']:,} runs, "
            f"created {meta['created']}.",
            f"Each run: the 240 s verification flight of `lvctl verify` (sensors and estimator in the loop, every "
            f"disturbance on) on a vehicle dispersed by one draw of the table below; run i's seed is "
            f"SeedSequence({meta['campaign_seed']}, spawn_key=(i,)), its child 0 draws the dispersions and child 1 "
            "seeds the plant and sensor noise.",
            f"Status of the runs: {', '.join(f'{k} {v:,}' for k, v in c.summary.status_counts.items())}. Mean run "
            f"time {_fmt(timing['run_wall_s_mean'], '.2f')} s"
            + (f"; the runs finished at about {thr:.2f} runs/s (from their finish times)" if thr else "") + ".",
            f"Software: launchctl {meta['software_versions'].get('launchctl')}, numpy "
            f"{meta['software_versions'].get('numpy')}, scipy {meta['software_versions'].get('scipy')}, python "
            f"{meta['software_versions'].get('python')}."]
    sections.append(("The campaign", [("p", s) for s in camp]))
    sections.append(_section_dispersions(doc["dispersions"], c.table))
    ph = ["requirement", "limit", "passed", "failed", "runs", "pass fraction", "95 % lower bound",
          f"goal {_pct(GOAL, 0)}"]
    prow = pass_fraction_rows(stats, req_names)
    zf = doc["zero_failure_runs"]
    sections.append(("Pass fractions", [
        ("p", "Per requirement: the runs that met it, the pass fraction and the one-sided Clopper-Pearson lower "
              f"bound on the pass probability at {_pct(CONFIDENCE, 0)} confidence (a run missing a requirement "
              "counts as failing it)."),
        ("table", ph, prow, 2, "pass-fractions"),
        ("ul", [s["sentence"] + "; " + s["standing_text"] + "." for s in stats.values()]),
        ("p", f"For scale (success-run theorem): 0 failures in {zf['0.95']:,} runs would show 95 %, in "
              f"{zf['0.99']:,} runs 99 %, and in {zf['0.999']:,} runs 99.9 % at 95 % confidence; this campaign's "
              f"{n:,} runs without a failure would show {_pct(clopper_pearson_lower(n, n, CONFIDENCE))}."),
    ]))
    return sections


def _section_dispersions(rows: Sequence[Mapping[str, Any]], table: Mapping[str, Any]) -> tuple[str, list[Any]]:
    """The section "Dispersions": the table with the drawn and the expected spread."""
    dh = ["parameter", "distribution", "3-sigma / half-width", "unit", "acts on", "drawn mean", "drawn std",
          "expected std"]
    drows = []
    for r in rows:
        dsp = table[r["name"]]
        exp_sd = dsp.scale / 3.0 if dsp.distribution == "normal" else (
            dsp.scale / 3.0 * math.sqrt(1 - 2 / math.pi) if dsp.distribution == "halfnormal"
            else dsp.scale / math.sqrt(3))
        drows.append([(r["name"], None), (r["distribution"], None), (f"{r['scale']:g} ({r['scale_kind']})", None),
                      (r["unit"], None), (r["acts_on"], None), (_fmt(r["drawn_mean"], ".3g"), None),
                      (_fmt(r["drawn_std"], ".3g"), None), (f"{exp_sd:.3g}", None)])
    return ("Dispersions", [("p", "The dispersion table of the campaign (from its configuration, i.e. the "
                                  "vehicle file's [dispersions] when it was run). A fraction multiplies "
                                  "the nominal by (1 + d), a length or angle adds d. 'drawn mean/std': "
                                  "over the runs (and components); 'expected std': of the distribution."),
                            ("table", dh, drows, 5, "dispersion-table")])


def _section_drivers(stats: Mapping[str, Mapping[str, Any]], req_names: Sequence[str],
                     drivers: Mapping[str, Mapping[str, Any]], n: int) -> tuple[str, list[Any]]:
    """The section "What drives the failures": per failing requirement, its drivers and where to act."""
    blocks: list[Any] = []
    always = [k for k in req_names if stats[k]["failures"] == n]
    if not drivers and not always:
        blocks.append(("p", "No requirement failed in any run: there is nothing to attribute."))
    for k in always:
        blocks.append(("h3", f"{k}: fails in every run"))
        blocks.append(("p", f"{k} fails in all {n:,} runs, the nominal-like ones included: no dispersion drives it, "
                            "the requirement or the nominal design does. " + ADVICE.get(k, "")))
    for k, d in drivers.items():
        blocks.append(("h3", f"{k}: {d['failures']:,} failing runs of {d['n']:,}"))
        blocks.append(("ul", [_driver_sentence(x) for x in d["top"]]))
        hdr = ["parameter", "strongest feature", "mean (failing)", "mean (passing)", "shift [sigma]", "r", "p"]
        trows = [[(x["parameter"], None), (x["feature"], None), (f"{x['mean_fail']:.4g} {x['unit']}", None),
                  (f"{x['mean_pass']:.4g} {x['unit']}", None), (f"{x['shift_sigma']:+.2f}", None),
                  (f"{x['r']:+.3f}", None), (f"{x['p_value']:.2g}", x["significant"] or None)]
                 for x in d["ranked"][:8]]
        blocks.append(("table", hdr, trows, 2, f"drivers-{k}"))
        top = d["top"][0]["parameter"] if d["top"] else "?"
        blocks.append(("p", f"Where to act (top driver {top}): {ADVICE.get(k, 'see the design tools (lvctl design).')}"))
    if drivers:
        blocks.append(("fig", FIG_DRIVERS, "Point-biserial correlation of each draw (its strongest feature) with "
                                           "failing the requirement; |r| ranks the drivers. Red: larger values go "
                                           "with failure; blue: smaller ones."))
    return ("What drives the failures", [
        ("p", "For each failing requirement: the drawn parameters ranked by their association with failure (the "
              "shift of the draw's mean between failing and passing runs in units of its standard deviation, the "
              "point-biserial correlation r and its p-value; each parameter's strongest of: the draw, |draw|, the "
              "norm of 3-component draws, the wind peak's tailwind / crosswind components). Association is not "
              "causation: the tornado chart and single-parameter runs confirm a driver."), *blocks])


def _sections_flights(cfg: Mapping[str, Any], worst: Sequence[Mapping[str, Any]]) -> list[tuple[str, list[Any]]]:
    """The sections of the flights: envelopes, key metrics, burnout dispersion and the worst runs."""
    sections: list[tuple[str, list[Any]]] = []
    sections.append(("Time-history envelopes", [
        ("fig", FIG_ENVELOPES, "Percentile envelopes across the runs at every second of flight: shaded 1-99 % and "
                               "5-95 %, line: median, thin: 99 %. Red dashed: the requirements (attitude after the "
                               "pitch-over transient; alpha counted while q > 1 kPa). The histories are stored at "
                               f"{float(cfg.get('history_rate_hz', 1.0)):g} Hz: a peak between two samples is in the "
                               "per-run metrics (taken at the simulation's output rate) but not in the envelopes.")]))
    sections.append(("Key metrics", [
        ("fig", FIG_HISTOGRAMS, "Histograms of the per-run metrics; red dashed: the requirement (the burnout "
                                "panels: the edges of the target box); red bars: runs failing that panel's "
                                "requirement.")]))
    sections.append(("Burnout dispersion", [
        ("fig", FIG_BURNOUT, "Burnout altitude against flight-path angle, one point per run; red dashed box: the "
                             "requirement; dotted: the guidance's own targeting tolerance (nominal flight).")]))
    wh = ["run", "worst ratio", "at", "failed", "status", "seed (entropy, spawn_key)", "noise seed", "replay alone"]
    wrows = [[(str(w["index"]), None), (_fmt(w["worst_ratio"], ".3g"), w["worst_ratio"] <= 1.0),
              (w["worst_requirement"], None), (", ".join(w["failed"]) or "-", not w["failed"]),
              (w["status"], None), (f"{w['seed']['entropy']}, {w['seed']['spawn_key']}", None),
              (str(w["noise_seed"]), None), (w["replay"], None)] for w in worst]
    sections.append(("Worst runs", [
        ("p", "Ranked by the worst requirement ratio (metric / limit over all requirements; > 1 fails). Each run "
              "replays alone from its stored seed; the replay command re-runs it and checks that the result is "
              "identical to the stored one (add --rrd FILE.rrd for a Rerun recording)."),
        ("table", wh, wrows, 1, "worst-runs"),
        ("p", "In Python: launchctl.campaign.replay_run(launchctl.verify.montecarlo.run_one, STORE, index) or "
              "run_one(index, numpy.random.SeedSequence(entropy, spawn_key=(index,)), store.config).")]))
    return sections


def _section_frequency(fd: Mapping[str, Any], law: str,
                       freq_rows: list[list[tuple[str, bool | None]]]) -> tuple[str, list[Any]]:
    """The section "Frequency-domain Monte Carlo" from the report's ``frequency`` entry."""
    fb: list[Any] = [("p", f"{fd['n']} dispersed linear models (each draw re-trimmed and re-linearized along its "
                           f"own nominal flight at {len(fd['times_s'] or [])} slices, t = "
                           f"{', '.join(f'{t:g}' for t in (fd['times_s'] or []))} s), analysed with the nominal "
                           f"{law.upper()} schedule; {_pct(fd['pass_fraction'])} of the models meet every margin "
                           "requirement everywhere."
                           + (" Model k has the dispersion draws of nonlinear run k (same seed)." if fd[
                               "same_draws_as_runs"] else ""))]
    fb.append(("table", ["margin", "requirement", "worst", "model", "slice t [s]", "loop", "result"], freq_rows, 1,
               "frequency-worst"))
    fb.append(("fig", FIG_FREQUENCY, "Per dispersed model, the worst value of each margin over the slices and "
                                     "loops; red dashed: the requirement; red bars: models below it."))
    return ("Frequency-domain Monte Carlo", fb)


def _section_tornado() -> tuple[str, list[Any]]:
    """The section "Tornado charts of the margins"."""
    tb: list[Any] = [("p", "Each parameter alone at its -3 sigma and +3 sigma value (the wind peak at 3 sigma as "
                           "a tailwind and a headwind), all others nominal; bars: the worst margin over the "
                           "flight from the nominal (black) to each value. Parameters without effect on a frozen-"
                           "time linear model (turbulence, gust, sensors, initial conditions, azimuth) are left "
                           "out.")]
    for k, (label, _u, _a) in MARGINS.items():
        tb.append(("fig", f"tornado_{k}", f"Tornado chart of the worst {label}; red dashed: the requirement."))
    return ("Tornado charts of the margins", tb)


def _report_sections(c: _Campaign, doc: Mapping[str, Any], req_names: Sequence[str],
                     freq_rows: list[list[tuple[str, bool | None]]]) -> list[tuple[str, list[Any]]]:
    """Every section of the HTML report, in order; the frequency-domain and tornado
    sections when the report's data has them."""
    sections = _sections_campaign(c, doc, req_names)
    sections.append(_section_drivers(doc["requirements"], req_names, doc["drivers"], len(c.runs)))
    sections.extend(_sections_flights(c.cfg, doc["worst"]))
    if doc["frequency"] is not None:
        sections.append(_section_frequency(doc["frequency"], doc["law"], freq_rows))
    if doc["tornado"] is not None:
        sections.append(_section_tornado())
    return sections


def _publish_report(out: Path, paths: Mapping[str, Path], png: Mapping[str, bytes], text_json: str,
                    text_html: str) -> None:
    """Write the report folder: built beside its target and swapped in whole (a kill leaves
    the old report or the new one, never a mix); other files in it are carried over."""
    from launchctl.io import publish_folder

    def build(tmp: Path) -> None:
        for key, p in paths.items():
            if key.startswith("png:"):
                (tmp / p.name).write_bytes(png[key[4:]])
        (tmp / REPORT_FILES[0]).write_text(text_json, encoding="utf-8")
        (tmp / REPORT_FILES[1]).write_text(text_html, encoding="utf-8")

    owned = {p.name for p in report_paths(out, frequency=True, tornado=True).values()}
    publish_folder(build, out, owned=owned, parents=True)


def write_mc_report(store_path: str | Path, out_dir: str | Path, *, force: bool = False,
                    frequency: Mapping[str, Any] | None = None,
                    tornado: Mapping[str, Any] | None = None, store_label: str | None = None) -> dict[str, str]:
    """Write the Monte Carlo report of a campaign store into ``out_dir``.

    Parameters
    ----------
    store_path : str or Path
        A campaign store of :func:`launchctl.verify.montecarlo.run_one` (its configuration kind
        is ``launchctl.verify.montecarlo``); it is only read.
    out_dir : str or Path
        Folder of the report (created if missing). Existing report files are not
        overwritten unless ``force`` (ConfigError naming the file; nothing written).
    force : bool, default False
        Replace existing report files.
    frequency : dict, optional
        :func:`launchctl.verify.montecarlo.frequency_mc` result: the worst margins over the
        dispersed linear models and their histograms.
    tornado : dict, optional
        :func:`launchctl.verify.montecarlo.tornado` result: one tornado chart per margin.
    store_label : str, optional
        How the report names the store, in its metadata and its replay commands (default:
        ``store_path`` as given; ``lvctl study`` gives the path from the study folder).

    Returns
    -------
    dict
        Paths (str) of ``"html"``, ``"json"``, the folder ``"dir"`` and each figure
        ``"png:<name>"``.
    """
    from launchctl.design.requirements import MarginRequirements
    from launchctl.outputs import plots

    if frequency is not None:
        _check_frequency(frequency)
    if tornado is not None:
        _check_tornado(tornado)
    check_report_target(out_dir, force=force, frequency=frequency is not None, tornado=tornado is not None)
    out = Path(out_dir)
    c = _read_campaign(store_path, store_label)
    runs = c.runs
    n = len(runs)
    law = str(c.cfg.get("law", "?"))
    req_names = _requirement_names(runs)
    stats = _requirement_stats(runs, req_names, c.lims)
    # cross-check against the engine's own summary (same store)
    for k in req_names:
        if c.summary.requirements[k].passes != stats[k]["passes"]:  # pragma: no cover - a bug guard
            raise AssertionError(f"pass count of {k} differs from the engine summary")
    worst = _worst_runs(runs, c.lims, c.nums, store_label or str(store_path))
    drivers = {k: failure_drivers(runs, k, c.table) for k in req_names if 0 < stats[k]["failures"] < n}
    rows = _dispersion_rows(runs, c.disp)
    if n != c.meta["n_runs"]:
        c.notes.append(f"the campaign is incomplete: {n} of {c.meta['n_runs']} runs are in the store (resume it with "
                       "`lvctl montecarlo run ... --resume`); the statistics are over the finished runs")
    mreq = MarginRequirements()

    figures = _report_figures(c, law, req_names, drivers, frequency, tornado, mreq)
    png = {name: plots.figure_png_bytes(fig) for name, fig in figures.items()}
    paths = report_paths(out, frequency=frequency is not None, tornado=tornado is not None)
    paths = {k: p for k, p in paths.items() if not k.startswith("png:") or k[4:] in png}

    doc = _report_doc(c, law, req_names, stats, drivers, worst, rows, png)
    freq_rows: list[list[tuple[str, bool | None]]] = []
    if frequency is not None:
        doc["frequency"], freq_rows = _frequency_summary(frequency, c.meta["campaign_seed"], mreq, c.notes)
    if tornado is not None:
        doc["tornado"] = dict(tornado)
    text_json = json.dumps(_safe(doc), indent=1, allow_nan=False) + "\n"

    sections = _report_sections(c, doc, req_names, freq_rows)
    _publish_report(out, paths, png, text_json, _html(doc, sections, png))
    ret = {k: str(p) for k, p in paths.items()}
    ret["dir"] = str(out)
    return ret


def _describe(v: np.ndarray) -> dict[str, Any]:
    f = v[np.isfinite(v)]
    if not f.size:
        return {"n": 0}
    p = np.percentile(f, [1, 5, 50, 95, 99])
    return {"n": int(f.size), "missing": int(v.size - f.size), "mean": float(f.mean()), "std": float(f.std()),
            "min": float(f.min()), "max": float(f.max()),
            **{f"p{int(q)}": float(x) for q, x in zip((1, 5, 50, 95, 99), p, strict=True)}}


# ----------------------------------------------------------------------------- replay
def replay_summary(rp: StoredRunReplay, rrd: str | Path | None = None) -> dict[str, Any]:
    """What ``lvctl montecarlo replay`` prints of a replayed run (:func:`launchctl.verify.replay.replay_stored_run`).

    Parameters
    ----------
    rp : StoredRunReplay
        The stored run flown again.
    rrd : str or pathlib.Path, optional
        The Rerun recording the caller wrote of ``rp.recording`` (None: none).

    Returns
    -------
    dict
        ``index``, ``identical``, ``differences``, ``status``, ``passes``, ``failed``, ``metrics``,
        ``seed``, ``wall_s``, ``failures`` (:func:`requirement_failures` of the replayed run)
        and ``rrd``; with a recording also ``rrd_flight_identical``.
    """
    rec, cfg = rp.replayed, rp.config
    one = _Runs(np.array([rp.index]), [rec.seed], [rec.status], [rec.metrics], [rec.passes], np.array([rec.wall_s]),
                [""])
    veh = _inputs_or_builtin(cfg)[0]
    out: dict[str, Any] = {"index": rp.index, "identical": rp.identical, "differences": rp.differences,
                           "status": rec.status, "passes": rec.passes, "failed": rec.failed,
                           "metrics": rec.metrics, "seed": rec.seed, "wall_s": rec.wall_s, "rrd": None,
                           "failures": requirement_failures(cfg, one, veh.nozzle.max_deflection_rad)}
    if rrd is not None:
        out["rrd"] = str(rrd)
        out["rrd_flight_identical"] = rp.recording_identical
    return out
