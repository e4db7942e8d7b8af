"""The stability-margin report of designed gain schedules (``lvctl margins --report DIR``).

:func:`write_margin_report` writes, into one folder,

* ``margin_report.json``: for machines (requirements, one row per slice and channel,
  worst margins, the verdict per law, the vehicle's config hash, package versions and
  the loop configuration);
* ``margin_report.md`` with its PNG figures beside it;
* ``margin_report.html``: the same content as ONE self-contained file (the figures
  embedded as base64 ``data:`` URIs, inline CSS, no external reference).

Content: the verdict per law, the requirement table (requirement, worst achieved value
and where, pass/fail), the per-slice pass/fail table per channel, the margins versus
flight time with the requirement lines, Bode and Nyquist diagrams at lift-off (first
slice), Ma = 1, max q and burnout (last slice), the closed-loop pole maps, the
scheduled gains, and a short description of the loop and of the margin definitions.
With two laws (``pid`` and ``uir``) everything is shown side by side / overlaid.
"""

from __future__ import annotations

import base64
import datetime as _dt
import json
import math
import platform
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.design.loops import open_loop
from launchctl.design.synthesis import DesignResult, margin_rows, worst_margins
from launchctl.errors import ConfigError
from launchctl.flight.control import LOOPS
from launchctl.io import json_safe
from launchctl.laws import get_law, law_names
from launchctl.outputs.html import REPORT_CSS as _CSS
from launchctl.outputs.html import escape as _h
from launchctl.outputs.html import html_table as _html_table
from launchctl.outputs.html import md_escape
from launchctl.outputs.html import md_table as _md_table

__all__ = ["REPORT_FILES", "write_margin_report", "verdict_text", "failures"]

REPORT_FILES = ("margin_report.json", "margin_report.md", "margin_report.html")


class _LawTable(Mapping[str, Any]):
    """A read-only view of one attribute of every registered control law, by law name."""

    def __init__(self, attr: str) -> None:
        self._attr = attr

    def __getitem__(self, law: str) -> Any:
        if law not in law_names():
            raise KeyError(law)
        v = getattr(get_law(law), self._attr)
        return dict(v) if isinstance(v, dict) else v

    def __iter__(self) -> Any:
        return iter(law_names())

    def __len__(self) -> int:
        return len(law_names())


#: The registered laws' report titles ("PID", "UIR", ...) and plot styles (matplotlib keywords).
LAW_NAMES: Mapping[str, str] = _LawTable("title")
LAW_STYLES: Mapping[str, dict[str, Any]] = _LawTable("plot_style")
CHANNEL_NAMES = {"x": "x (Phi)", "y": "y (Theta)", "z": "z (Psi, roll)"}
CHANNEL_STYLES = {"x": {"color": "tab:blue", "lw": 2.2}, "y": {"color": "tab:orange", "lw": 1.2, "ls": "--"},
                  "z": {"color": "tab:green", "lw": 1.3}}
#: Plotting grids (rad/s) of the Bode and Nyquist diagrams.
BODE_OMEGA = np.logspace(-2, 3, 1500)
NYQUIST_OMEGA = np.logspace(-4, 3.5, 6000)


@dataclass(frozen=True)
class _Req:
    key: str  # key of MarginRequirements.check
    attr: str  # LoopMargins attribute (SI / dB / deg)
    short: str
    label: str
    unit: str  # display unit
    req_attr: str  # MarginRequirements attribute
    scale: float  # display value = scale * attribute value
    fmt: str
    fname: str  # figure file stem


REQS = (
    _Req("gain_margin_lower", "gain_margin_lower_dB", "GM lo", "lower gain margin", "dB",
         "gain_margin_min_dB", 1.0, ".1f", "margin_gm_lower"),
    _Req("gain_margin_upper", "gain_margin_upper_dB", "GM up", "upper gain margin", "dB",
         "gain_margin_min_dB", 1.0, ".1f", "margin_gm_upper"),
    _Req("phase_margin", "phase_margin_deg", "PM", "phase margin", "deg",
         "phase_margin_min_deg", 1.0, ".1f", "margin_pm"),
    _Req("delay_margin", "delay_margin_s", "DM", "delay margin", "ms",
         "delay_margin_min_s", 1000.0, ".0f", "margin_dm"),
    _Req("disk_margin", "disk_margin_alpha", "alpha", "disk margin alpha", "-",
         "disk_alpha_min", 1.0, ".2f", "margin_disk"),
)
CHECK_LABELS = {r.key: r.label for r in REQS} | {
    "closed_loop_stable": "nominal closed loop stable",
    "nyquist_consistent": "Nyquist count consistent with the closed-loop poles",
}


# ----------------------------------------------------------------------------- helpers
def _fmt(v: float, fmt: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "unstable"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return format(v, fmt)


def _unit(u: str) -> str:
    """" unit" for display, nothing for dimensionless."""
    return "" if u in ("", "-") else f" {u}"


def _num(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("launchctl", "control", "numpy", "scipy", "matplotlib", "slycot"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _check_results(path: Any, results: Mapping[str, DesignResult]) -> None:
    if not isinstance(results, Mapping) or not results:
        raise ConfigError(f"results must map control laws ({', '.join(law_names())}) to a DesignResult")
    n = len(path.slices)
    if n == 0:
        raise ConfigError("the linear path has no slices")
    for law, res in results.items():
        if law not in LAW_NAMES:
            raise ConfigError(f"results: unknown law {law!r} (known: {', '.join(law_names())})")
        if not isinstance(res, DesignResult):
            raise ConfigError(f"results[{law!r}] must be a DesignResult, got {type(res).__name__}")
        if res.schedule.law != law:
            raise ConfigError(f"results[{law!r}] holds a {res.schedule.law!r} gain schedule")
        for i in range(n):
            for lp in LOOPS:
                if (i, lp) not in res.margins or (i, lp) not in res.passes:
                    raise ConfigError(f"results[{law!r}] has no margins for slice {i} "
                                      f"(t = {path.slices[i].data['t_s']:g} s), channel {lp}: "
                                      "was it analysed on this linear path?")


def operating_points(path: Any) -> list[tuple[str, int]]:
    """(label, slice index) of lift-off (first slice), Ma = 1, max q and burnout (last).

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path (each slice's ``mach`` and ``dynamic_pressure_Pa``).

    Returns
    -------
    list of (str, int)
        The points in that order; Ma = 1 only when the path crosses it; points on the same
        slice are merged into one label (``"max q = burnout (last slice)"``).
    """
    mach = np.array([s.data["mach"] for s in path.slices], dtype=float)
    qbar = np.array([s.data["dynamic_pressure_Pa"] for s in path.slices], dtype=float)
    pts = [("lift-off (first slice)", 0)]
    if mach.min() <= 1.0 <= mach.max():
        pts.append(("Ma = 1", int(np.argmin(np.abs(mach - 1.0)))))
    pts.append(("max q", int(np.argmax(qbar))))
    pts.append(("burnout (last slice)", len(path.slices) - 1))
    out: list[tuple[str, int]] = []
    for lab, i in pts:
        for k, (l0, j) in enumerate(out):
            if j == i:
                out[k] = (f"{l0} = {lab}", j)
                break
        else:
            out.append((lab, i))
    return out


def _runs(idx: Sequence[int]) -> list[tuple[int, int]]:
    """Contiguous runs of sorted integers as (first, last)."""
    out: list[tuple[int, int]] = []
    for i in sorted(idx):
        if out and i == out[-1][1] + 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return out


def failures(path: Any, res: DesignResult) -> dict[str, dict[str, list[int]]]:
    """Failing slices per check and channel: ``{check: {loop: [slice, ...]}}``.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path the result was analysed on (not read).
    res : DesignResult
        The analysed design (its ``passes`` per slice and loop).

    Returns
    -------
    dict of str to dict of str to list of int
        Only the checks and loops that fail somewhere, the slices in increasing order.
    """
    out: dict[str, dict[str, list[int]]] = {}
    for (i, lp), ps in sorted(res.passes.items()):
        for k, ok in ps.items():
            if not ok:
                out.setdefault(k, {}).setdefault(lp, []).append(i)
    return out


def _where_runs(path: Any, by_loop: Mapping[str, list[int]]) -> str:
    groups: dict[tuple[tuple[int, int], ...], list[str]] = {}
    for lp in LOOPS:
        if lp in by_loop:
            groups.setdefault(tuple(_runs(by_loop[lp])), []).append(lp)
    parts = []
    for runs, lps in groups.items():
        spans = []
        for a, b in runs:
            ta, tb = path.slices[a].data["t_s"], path.slices[b].data["t_s"]
            spans.append(f"t = {ta:.2f} s (slice {a})" if a == b else
                         f"t = {ta:.2f}-{tb:.2f} s (slices {a}-{b})")
        parts.append(f"channel{'s' if len(lps) > 1 else ''} {', '.join(lps)} at {', '.join(spans)}")
    return "; ".join(parts)


def _req_text(res: DesignResult, key: str) -> str:
    r = {q.key: q for q in REQS}.get(key)
    if r is None:
        return CHECK_LABELS.get(key, key)
    v = getattr(res.requirements, r.req_attr) * r.scale
    return f"{r.label} >= {v:g}{_unit(r.unit)}"


def verdict_text(path: Any, res: DesignResult, law: str) -> str:
    """One line: "PID: all requirements met at all 51 slices x 3 channels", or what fails where.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path the result was analysed on (slice times for the failures).
    res : DesignResult
        The analysed design.
    law : str
        The law's registered name (its display name leads the line).

    Returns
    -------
    str
        The verdict line.
    """
    n = len(path.slices)
    name = LAW_NAMES.get(law, law.upper())
    if res.all_pass:
        return f"{name}: all requirements met at all {n} slices x {len(LOOPS)} channels"
    nf = sum(1 for ps in res.passes.values() if not all(ps.values()))
    fl = failures(path, res)
    parts = [f"{_req_text(res, k)} fails in {_where_runs(path, fl[k])}" for k in CHECK_LABELS if k in fl]
    return (f"{name}: requirements NOT met at {nf} of {n * len(LOOPS)} slice-channels "
            f"({n} slices x {len(LOOPS)} channels): " + "; ".join(parts))


def _where(path: Any, i: int, lp: str) -> dict[str, Any]:
    d = path.slices[i].data
    return {"slice": i, "t_s": float(d["t_s"]), "loop": lp, "mach": float(d["mach"]),
            "dynamic_pressure_Pa": float(d["dynamic_pressure_Pa"])}


def requirement_table(path: Any, res: DesignResult) -> list[dict[str, Any]]:
    """Per requirement: required value, worst achieved value (display unit), where, pass.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path the result was analysed on.
    res : DesignResult
        The analysed design (margins, passes and requirements).

    Returns
    -------
    list of dict
        One row per margin requirement, then closed-loop stability and Nyquist consistency:
        ``requirement``, ``label``, ``unit``, ``required_min``, ``worst`` (None: unstable),
        ``worst_text``, ``where`` (slice, time, loop, Mach, dynamic pressure), ``n_fail``, ``pass``.
    """
    rows = []
    n = len(path.slices)
    for r in REQS:
        best: tuple[float, int, str] | None = None
        for i in range(n):
            for lp in LOOPS:
                m = res.margins[i, lp]
                v = float(getattr(m, r.attr))
                if math.isnan(v) or not m.closed_loop_stable:
                    v = -math.inf  # no margin at all: the worst case
                if best is None or v < best[0]:
                    best = (v, i, lp)
        assert best is not None
        v, i, lp = best
        n_fail = sum(1 for ps in res.passes.values() if not ps[r.key])
        rows.append({"requirement": r.key, "label": r.label, "unit": r.unit,
                     "required_min": getattr(res.requirements, r.req_attr) * r.scale,
                     "worst": _num(v * r.scale) if math.isfinite(v) else (None if v < 0 else math.inf),
                     "worst_text": "unstable" if v == -math.inf else _fmt(v * r.scale, r.fmt),
                     "where": _where(path, i, lp), "n_fail": n_fail, "pass": n_fail == 0})
    for key in ("closed_loop_stable", "nyquist_consistent"):
        bad = [(i, lp) for (i, lp), ps in sorted(res.passes.items()) if not ps[key]]
        rows.append({"requirement": key, "label": CHECK_LABELS[key], "unit": "-", "required_min": None,
                     "worst": None, "worst_text": f"{len(bad)} of {n * len(LOOPS)} fail" if bad else "all",
                     "where": _where(path, *bad[0]) if bad else None, "n_fail": len(bad),
                     "pass": not bad})
    return rows


def _coverage_notes(path: Any, law: str, res: DesignResult) -> list[str]:
    t = res.schedule.t_s
    t0, t1 = float(path.slices[0].data["t_s"]), float(path.slices[-1].data["t_s"])
    notes = []
    if t.size > 1 and (t[0] > t0 + 1e-6 or t[-1] < t1 - 1e-6):
        notes.append(f"{LAW_NAMES[law]}: the gain schedule covers t = {t[0]:g}-{t[-1]:g} s but the "
                     f"linear path spans {t0:g}-{t1:g} s; slices outside the schedule were analysed "
                     "with its end gains held")
    return notes


_json_safe = json_safe  # one sanitizer for every JSON output (launchctl.io)


# ----------------------------------------------------------------------------- figures
def _marks(path: Any) -> dict[str, float]:
    """Time markers of the figures: the inner operating points ("Ma = 1", "Max q")."""
    out: dict[str, float] = {}
    for lab, i in operating_points(path)[1:-1]:
        name = lab.split(" (")[0]
        out[name[:1].upper() + name[1:]] = float(path.slices[i].data["t_s"])
    return out


def _margin_figures(path: Any, results: Mapping[str, DesignResult]) -> dict[str, Any]:
    from launchctl.outputs import plots

    t = np.array([s.data["t_s"] for s in path.slices], dtype=float)
    first = next(iter(results.values()))
    figs = {}
    for r in REQS:
        series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        styles: dict[str, dict[str, Any]] = {}
        for law, res in results.items():
            for lp in LOOPS:
                v = np.array([float(getattr(res.margins[i, lp], r.attr)) for i in range(len(t))]) * r.scale
                lab = f"{LAW_NAMES[law]} {CHANNEL_NAMES[lp]}"
                series[lab] = (t, v)
                st = {"color": plots.CHANNEL_COLORS[lp], "lw": 1.6 if lp == "x" else 1.1}
                st.update(LAW_STYLES[law])
                if lp == "y":
                    st["ls"] = get_law(law).plot_ls_alt
                styles[lab] = st
        req = getattr(first.requirements, r.req_attr) * r.scale
        laws = " and ".join(LAW_NAMES[k] for k in results)
        figs[r.fname] = plots.plot_margins_vs_time(
            series, quantity=r.label, unit=r.unit, requirement=req, styles=styles, marks=_marks(path),
            title=f"{r.label[0].upper() + r.label[1:]} vs flight time, {laws}, every channel "
                  f"(requirement >= {req:g}{_unit(r.unit)})")
    return figs


def _freqresp(L: Any, w: np.ndarray) -> np.ndarray:
    """``L(j w)`` of a SISO state space on a grid: one batched LU solve per frequency."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if A.shape[0] == 0:
        return np.full(w.shape, complex(D[0, 0]))
    M = 1j * w[:, None, None] * np.eye(A.shape[0])[None] - A[None]
    with np.errstate(all="ignore"):
        x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size, *B.shape)))
    return (C[None] @ x)[:, 0, 0] + D[0, 0]


def _eval(L: Any, w: float) -> complex:
    return complex(_freqresp(L, np.array([w]))[0])


def _loop_curves(path: Any, res: DesignResult, law: str, i: int, omega: np.ndarray,
                 short: bool = False) -> list[Any]:
    from launchctl.outputs.plots import LoopCurve

    sl = path.slices[i]
    g = res.schedule.at(sl.data["t_s"])
    curves = []
    for j, lp in enumerate(LOOPS):
        L = open_loop(sl, lp, law, g[j], res.loop_config)
        m = res.margins[i, lp]
        w = np.unique(np.concatenate((omega, [x for x in (*m.gain_crossovers_rad_s, *m.phase_crossovers_rad_s)
                                              if 0 < x < math.inf])))
        resp = _freqresp(L, w)
        gcs = [(wc, _eval(L, wc)) for wc in m.gain_crossovers_rad_s if 0 < wc < math.inf]
        pcs = [(wp, _eval(L, wp)) for wp in m.phase_crossovers_rad_s if 0 < wp < math.inf]
        lab = CHANNEL_NAMES[lp] if short else f"{CHANNEL_NAMES[lp]}: {_margin_summary(m)}"
        # poles at s = 0: integrators (a repeated one is split by the eigenvalue solver to ~1e-5)
        n0 = int(np.sum(np.abs(np.asarray(L.poles())) < 1e-4))
        curves.append(LoopCurve(lab, w, resp, gcs, pcs, dict(CHANNEL_STYLES[lp]), origin_poles=n0))
    return curves


def _margin_summary(m: Any) -> str:
    return (f"GM lo {_fmt(m.gain_margin_lower_dB, '.1f')} / up {_fmt(m.gain_margin_upper_dB, '.1f')} dB, "
            f"PM {_fmt(m.phase_margin_deg, '.1f')} deg at {_fmt(m.crossover_rad_s, '.2f')} rad/s")


def _op_title(path: Any, lab: str, i: int) -> str:
    d = path.slices[i].data
    return (f"{lab}: t = {d['t_s']:.2f} s, Ma {d['mach']:.2f}, q = {d['dynamic_pressure_Pa'] / 1e3:.1f} kPa")


def _frequency_figures(path: Any, results: Mapping[str, DesignResult]) -> dict[str, Any]:
    from launchctl.outputs import plots

    ops = operating_points(path)
    figs = {}
    for law, res in results.items():
        bode, nyq = [], []
        for lab, i in ops:
            title = _op_title(path, lab, i)
            notes = []
            for lp in LOOPS:
                m = res.margins[i, lp]
                z = m.nyquist_encirclements + m.open_loop_unstable_poles
                notes.append(f"{lp}: P = {m.open_loop_unstable_poles}, N = {m.nyquist_encirclements:d} "
                             f"-> Z = {z} ({'stable' if m.closed_loop_stable else 'UNSTABLE'}); "
                             f"{_margin_summary(m)}")
            bode.append(plots.LoopPanel(title, _loop_curves(path, res, law, i, BODE_OMEGA)))
            nyq.append(plots.LoopPanel(title, _loop_curves(path, res, law, i, NYQUIST_OMEGA, short=True),
                                       "\n".join(notes)))
        cfg = res.loop_config
        what = (f"{LAW_NAMES[law]} open loop L = D C G at the plant input (delay {cfg.delay_s * 1e3:g} ms, "
                f"Pade order {cfg.pade_order})")
        figs[f"bode_{law}"] = plots.plot_bode(bode, title=f"Bode diagrams: {what}", omega_lim=(1e-2, 1e3))
        figs[f"nyquist_{law}"] = plots.plot_nyquist(
            nyq, title=f"Nyquist diagrams (zoom around -1): {what}.\nFull contour: w > 0 solid, w < 0 dashed; "
                       "N = clockwise encirclements of -1, P = unstable open-loop poles")
        figs[f"nyquistfull_{law}"] = plots.plot_nyquist(
            nyq, compressed=True,
            title=f"Whole Nyquist curves, magnitude compressed to radius log2(1 + |L|) (angles, the unit circle "
                  f"and -1 unchanged):\n{what}; count the encirclements of -1 here")
    return figs


def _pole_figure(path: Any, results: Mapping[str, DesignResult]) -> Any:
    from launchctl.outputs import plots

    groups = []
    for law, res in results.items():
        for lp in LOOPS:
            ts, ps = [], []
            for i, sl in enumerate(path.slices):
                p = np.asarray(res.margins[i, lp].closed_loop_poles, dtype=complex)
                ps.append(p)
                ts.append(np.full(p.size, float(sl.data["t_s"])))
            groups.append((f"{LAW_NAMES[law]}, channel {CHANNEL_NAMES[lp]}", np.concatenate(ts), np.concatenate(ps)))
    return plots.plot_pole_map(
        groups, ncols=3, xlim=(-3.0, 0.5), ylim=(-2.0, 2.0),
        title="Closed-loop poles of every slice (colour: flight time; one ring per slice, the earliest largest, so "
              "slices at the same place nest),\ndominant region; servo, rate-filter and delay (Pade) poles lie left "
              "of the window")


def _gain_figures(path: Any, results: Mapping[str, DesignResult]) -> dict[str, Any]:
    from launchctl.outputs import plots

    figs = {}
    for law, res in results.items():
        s = res.schedule
        names, units = get_law(law).param_names, get_law(law).param_units
        raw = res.info.get("raw_gains")
        raw = np.asarray(raw) if raw is not None and np.shape(raw) == s.gains.shape else None
        extras: dict[int, list[tuple[str, np.ndarray, np.ndarray, dict[str, Any]]]] = {}
        kb = res.info.get("k_bound")
        if kb is not None and "k" in names and np.shape(kb) == (3, s.t_s.size):  # UIR's switching-gain bound
            extras[names.index("k")] = [(f"channel {lp}: k bound (reaching condition)", s.t_s, np.asarray(kb)[j],
                          {"color": plots.CHANNEL_COLORS[lp], "ls": "--", "lw": 0.9}) for j, lp in enumerate(LOOPS)]
            k_max = s.meta.get("k_max")
            if k_max is not None:
                extras[names.index("k")].append((f"limit of k: {k_max:g} rad (nozzle authority)", s.t_s,
                                                 np.full(s.t_s.size, k_max),
                                  {"color": plots.REQUIREMENT_COLOR, "ls": "-", "lw": 1.4}))
        figs[f"gains_{law}"] = plots.plot_gain_schedule(
            s.t_s, s.gains, names, units, raw=raw, extras=extras, marks=_marks(path),
            title=f"{LAW_NAMES[law]} gain schedule vs flight time (linear interpolation between knots)")
    return figs


# ----------------------------------------------------------------------------- text
def _loop_text(results: Mapping[str, DesignResult], vehicle: Any) -> list[tuple[str, str]]:
    """(heading, paragraph) pairs describing the loop and the margin definitions."""
    cfgs = {(r.loop_config.delay_s, r.loop_config.pade_order) for r in results.values()}
    delay = "; ".join(f"{d * 1e3:g} ms (Pade order {o})" for d, o in sorted(cfgs))
    try:
        w_a = f"{float(vehicle.nozzle.servo_bandwidth_rad_s):g} rad/s"
    except AttributeError:
        w_a = "w_a"
    first = next(iter(results.values())).requirements
    a = first.disk_alpha_min
    lo, hi = (1 - a / 2) / (1 + a / 2), (1 + a / 2) / (1 - a / 2)
    out = [
        ("Loop", "Each channel is analysed on its own (loop-at-a-time), with the loop broken at the plant "
                 "input (the channel's nozzle command u, rad) and negative unity feedback: "
                 "L(s) = D(s) C(s) G(s). Channels: x (Phi) and y (Theta) are the two tilt channels, "
                 "driven by the nozzle angles xi and zeta; z (Psi) is roll, driven by the differential "
                 "nozzle angle zeta_diff. Margins are computed at every slice of the linear path with the "
                 "scheduled gains at the slice time."),
        ("Plant G", "The frozen-time linearization of the 6DoF model along the nominal gravity turn "
                    "(launchctl.linear.linearize): the channel's attitude angle and body rate, the velocity "
                    "states (normal-force and path coupling; tilt channels only) and the nozzle servo "
                    f"(first-order lag, bandwidth {w_a}). In the atmosphere the aerodynamic moment "
                    "(M_alpha > 0, centre of pressure ahead of the centre of mass) makes the tilt "
                    "channels open-loop unstable, with a real pole near sqrt(M_alpha); roll has no "
                    "aerodynamic moment."),
        ("Delay D", f"Flight-computer delay {delay}: zero-order hold of the 100 Hz computer (half a "
                    "period), one period of computation and command latency, and sensor latency."),
        ("Law C", "PID: u = (kp + ki/s) e + kd/(tf s + 1) (omega_ref - omega), e = attitude error, "
                  "omega = body rate (rate feedback through a first-order filter tf). "
                  "UIR (conditional-integrator sliding mode): inside its boundary layer |s| < mu the law "
                  "is the linear u = (k/mu) [(k0 + k1) e + k0 k1 int(e) + de/dt], a PID without rate "
                  "filter; outside it u saturates at k. The margins describe the boundary-layer "
                  "(linear) behaviour."),
        ("Lower and upper gain margin", "The open loop is unstable (aerodynamics) or conditionally "
                                        "stable (integrator on a rigid body), so k L is closed-loop "
                                        "stable only for k in an interval (k_lo, k_hi) around 1. "
                                        "Lower GM = -20 log10(k_lo) dB: how much the loop gain may "
                                        "DROP before the vehicle diverges (too little control "
                                        "authority against the aerodynamic moment). Upper GM = "
                                        "20 log10(k_hi) dB: how much it may RISE (servo, delay and "
                                        "rate-filter lag). Both are read at the phase crossovers, "
                                        "where L(jw) is real and negative (L = -1/k)."),
        ("Phase and delay margin", "Phase margin: at the gain crossovers |L(jw)| = 1, the smallest "
                                   "phase change that puts L on -1. Delay margin: the smallest extra "
                                   "pure time delay that destabilises the loop, min over the gain "
                                   "crossovers of (phase lag to -180 deg) / w_c."),
        ("Disk margin alpha", "Balanced disk margin alpha = 1 / max_w |S(jw) - 1/2|, S = 1/(1 + L): the "
                              "loop stays stable for any simultaneous gain and phase perturbation in "
                              "the disk, i.e. gain factors in [(1 - alpha/2)/(1 + alpha/2), "
                              "(1 + alpha/2)/(1 - alpha/2)] together with phase changes up to "
                              f"+-2 atan(alpha/2). alpha = {a:g} gives [{lo:.2f}, {hi:.2f}] "
                              f"(+-{20 * math.log10(hi):.1f} dB) with +-{math.degrees(2 * math.atan(a / 2)):.1f} deg."),
        ("Nyquist check", "Z = N + P: N net clockwise encirclements of -1 by L(jw), w from -inf to +inf "
                          "(contour indented to the right of imaginary-axis poles), P open-loop poles "
                          "with Re p > 0. Closed-loop stable iff Z = 0; the count is checked against "
                          "the closed-loop eigenvalues (the 'Nyquist consistent' requirement)."),
    ]
    return out


# ----------------------------------------------------------------------------- HTML / MD
def _slice_cells(path: Any, res: DesignResult, i: int) -> list[tuple[str, bool | None]]:
    cells: list[tuple[str, bool | None]] = []
    for lp in LOOPS:
        m = res.margins[i, lp]
        ps = res.passes[i, lp]
        for r in REQS:
            v = float(getattr(m, r.attr)) * r.scale
            cells.append(("unstable" if not m.closed_loop_stable else _fmt(v, r.fmt), bool(ps[r.key])))
        ok = bool(ps["closed_loop_stable"] and ps["nyquist_consistent"])
        cells.append((f"{m.nyquist_encirclements:d}/{m.open_loop_unstable_poles}", ok))
    return cells


def _slice_header(res: DesignResult) -> list[str]:
    hdr = []
    for lp in LOOPS:
        for r in REQS:
            req = getattr(res.requirements, r.req_attr) * r.scale
            hdr.append(f"{lp}: {r.short} >= {req:g}{_unit(r.unit)}")
        hdr.append(f"{lp}: N/P stable")
    return hdr


def _req_rows(path: Any, results: Mapping[str, DesignResult]) -> tuple[list[str], list[list[tuple[str, bool | None]]]]:
    tables = {law: requirement_table(path, res) for law, res in results.items()}
    hdr = ["requirement", "required"]
    for law in results:
        hdr += [f"{LAW_NAMES[law]}: worst", f"{LAW_NAMES[law]}: where", f"{LAW_NAMES[law]}: result"]
    rows = []
    first = next(iter(tables.values()))
    for k, row0 in enumerate(first):
        req = "-" if row0["required_min"] is None else f">= {row0['required_min']:g}{_unit(row0['unit'])}"
        cells: list[tuple[str, bool | None]] = [(row0["label"], None), (req, None)]
        for law in results:
            row = tables[law][k]
            w = row["where"]
            where = "-" if w is None else (f"t = {w['t_s']:.2f} s (slice {w['slice']}), Ma {w['mach']:.2f}, "
                                           f"q = {w['dynamic_pressure_Pa'] / 1e3:.1f} kPa, channel {w['loop']}")
            unit = "" if row["unit"] == "-" or row["worst_text"] in ("unstable", "all") or "fail" in row["worst_text"] \
                else f" {row['unit']}"
            res_txt = "pass" if row["pass"] else f"FAIL at {row['n_fail']} of {len(path.slices) * len(LOOPS)}"
            cells += [(row["worst_text"] + unit, None), (where, None), (res_txt, bool(row["pass"]))]
        rows.append(cells)
    return hdr, rows


def _slice_table(path: Any, res: DesignResult) -> tuple[list[str], list[list[tuple[str, bool | None]]]]:
    hdr = ["slice", "t [s]", "Mach", "q [kPa]", *_slice_header(res), "all"]
    rows = []
    for i, sl in enumerate(path.slices):
        d = sl.data
        cells: list[tuple[str, bool | None]] = [(str(i), None), (f"{d['t_s']:.2f}", None), (f"{d['mach']:.2f}", None),
                                                (f"{d['dynamic_pressure_Pa'] / 1e3:.2f}", None)]
        cells += _slice_cells(path, res, i)
        ok = all(all(res.passes[i, lp].values()) for lp in LOOPS)
        cells.append(("pass" if ok else "FAIL", ok))
        rows.append(cells)
    return hdr, rows


_CAPTIONS = {
    "margin_gm_lower": "Lower gain margin (allowed loop-gain reduction) vs flight time; smallest where the "
                       "aerodynamic instability is strongest (max q). Red dashed: the requirement.",
    "margin_gm_upper": "Upper gain margin (allowed loop-gain increase) vs flight time. Red dashed: the requirement.",
    "margin_pm": "Phase margin vs flight time. Red dashed: the requirement.",
    "margin_dm": "Delay margin (extra pure delay the loop tolerates, on top of the modelled flight-computer "
                 "delay) vs flight time. Red dashed: the requirement.",
    "margin_disk": "Balanced disk margin alpha vs flight time. Red dashed: the requirement.",
    "poles": "Closed-loop poles of every slice and channel (feedback(L, 1)), coloured by flight time; the "
             "red-shaded half plane is unstable.",
}


_FLOWN_CAPTIONS = {
    "flown_gain_margin_lower_dB": "Lower gain margin at each nozzle command of the loop that flies (guidance and "
                                  "every other loop closed), PID solid, UIR dashed; dotted: the attitude loop alone "
                                  "(x and y coincide there).",
    "flown_disk_margin_alpha": "Disk margin alpha at each nozzle command of the loop that flies; dotted: the "
                               "attitude loop alone.",
    "flown_delay_margin_s": "Delay margin at each nozzle command of the loop that flies; dotted: the attitude loop "
                            "alone (which carries its 20 ms design delay).",
    "flown_separation": "Bandwidth separation per slice: the attitude crossover (loop broken at the nozzle "
                        "command) over the guidance crossover (loop broken at the guidance's angle output), every "
                        "other loop closed, per tilt channel and law; the design rule asks for at least 5 "
                        "(triangles: the guidance loop has no crossover there).",
    "confirmation": "Nonlinear confirmation: the critical loop-gain factors (left, dB; filled below 1, open above 1) "
                    "and the critical extra delay (right, ms) found by 6DoF flights, against the flown-loop "
                    "prediction at the same slice and nozzle command. Grey: +-1 dB and +-15 %.",
}


#: Captions of the per-law figures by name prefix (:func:`_caption`), after the law's name.
_LAW_CAPTIONS = {
    "flown_requirements_": (", the loop that flies: each requirement (lower and upper gain margin >= 6 dB, phase "
                            "margin >= 30 deg, delay margin >= 100 ms, disk alpha >= 0.5; red dashed) at every slice "
                            "and break point, every other loop closed. Colour: channel (x blue, y orange, z green); "
                            "solid: nozzle command, dashed: sensed angle, dotted: sensed rate, dash-dot: guidance "
                            "output. Red circles: failures; triangles: infinite margins."),
    "bending_modes_": (": the worst loop gain of each bending mode in its band (+-15 % around its frequency, the "
                       "frequencies dispersed +-20 %) at the tilt nozzle commands along the flight, without (dashed) "
                       "and with (solid) the bending filters; the dotted line is the gain-stabilization limit (modes 2 "
                       "and 3). The first mode is phase-stabilized (its gain stays above 0 dB)."),
    "bending_bode_": (": Bode diagram of the flexible flown loop at zeta_cmd at max q, every other loop closed: the "
                      "slosh near 4-5 rad/s, the bending modes near 20, 60 and 110 rad/s, without and with the bending "
                      "filters."),
}


def _caption(name: str) -> str:
    if name in _CAPTIONS:
        return _CAPTIONS[name]
    if name in _FLOWN_CAPTIONS:
        return _FLOWN_CAPTIONS[name]
    for prefix, text in _LAW_CAPTIONS.items():
        if name.startswith(prefix):
            return LAW_NAMES.get(name.rsplit("_", 1)[1], name) + text
    if "_" not in name:
        return name
    kind, law = name.split("_", 1)
    ln = LAW_NAMES.get(law, law)
    return {
        "bode": f"{ln}: Bode diagrams of the open loop at the four operating points, every channel. Circles: "
                "gain crossovers (phase margin); crosses: phase crossovers (gain margins, read as the distance "
                "of |L| from 0 dB there).",
        "nyquist": f"{ln}: Nyquist diagrams zoomed around -1 (red plus). Crosses on the negative real axis are "
                   "the phase crossovers at -1/k: left of -1 the lower gain margin, right of -1 the upper one. "
                   "The curve leaves the window towards |L| -> inf as w -> 0 (integrators).",
        "nyquistfull": f"{ln}: the same Nyquist curves whole, with the magnitude compressed logarithmically "
                       "(radius log2(1 + |L|)); the map keeps angles, the unit circle and -1, hence the "
                       "encirclement count N. The large arcs closing the contour at infinity (indentation "
                       "around the poles at s = 0) are not drawn.",
        "gains": f"{ln}: scheduled gains vs flight time (what is flown and analysed); a parameter that is "
                 "constant along the flight has no panel, its value is stated under the figure's title.",
    }.get(kind, name)


# ----------------------------------------------------------------------------- flown loop
FLOWN_NOZZLE_POINTS = ("xi_cmd", "zeta_cmd", "zeta_diff")
POINT_CHANNEL = {"xi_cmd": "x", "zeta_cmd": "y", "zeta_diff": "z"}
FLOWN_FIGS = (("gain_margin_lower_dB", "lower gain margin", "dB", "gain_margin_min_dB", 1.0),
              ("disk_margin_alpha", "disk margin alpha", "-", "disk_alpha_min", 1.0),
              ("delay_margin_s", "delay margin", "ms", "delay_margin_min_s", 1000.0))


#: The requirement panels of the flown-loop grid: (margin attribute, label, unit,
#: requirement attribute, scale).
FLOWN_REQ_PANELS = (("gain_margin_lower_dB", "lower gain margin", "dB", "gain_margin_min_dB", 1.0),
                    ("gain_margin_upper_dB", "upper gain margin", "dB", "gain_margin_min_dB", 1.0),
                    ("phase_margin_deg", "phase margin", "deg", "phase_margin_min_deg", 1.0),
                    ("delay_margin_s", "delay margin", "ms", "delay_margin_min_s", 1000.0),
                    ("disk_margin_alpha", "disk margin alpha", "-", "disk_alpha_min", 1.0))
#: Upper edge of each panel (the guidance loops' margins run far above; lines leave the top).
_FLOWN_REQ_YMAX = {"gain_margin_lower_dB": 40.0, "gain_margin_upper_dB": 50.0, "phase_margin_deg": 120.0,
                   "delay_margin_s": 1000.0, "disk_margin_alpha": 2.0}
#: Line style of each break-point family in the requirement grid.
_POINT_STYLE = {"input": "-", "angle": "--", "rate": ":", "guidance": "-."}


def flown_figure_names(laws: Sequence[str], flown: bool, confirmation: bool) -> list[str]:
    """Stems of the PNG files of the flown-loop and confirmation pages of a report.

    Parameters
    ----------
    laws : sequence of str
        The laws with a flown-loop analysis.
    flown : bool
        The report has the flown-loop pages.
    confirmation : bool
        The report has the nonlinear confirmation figure.

    Returns
    -------
    list of str
        ``flown_<margin>`` per :data:`FLOWN_FIGS`, ``flown_requirements_<law>`` per law and
        ``flown_separation`` (with ``flown``), then ``confirmation``.
    """
    names = [f"flown_{k}" for k, *_ in FLOWN_FIGS] if flown else []
    if flown:
        names += [f"flown_requirements_{law}" for law in laws] + ["flown_separation"]
    if confirmation:
        names.append("confirmation")
    return names


def _point_family(point: str) -> tuple[str, str]:
    """(family, channel) of a break point, for the grid's styles."""
    from launchctl.design.flown import ALL_POINTS, BREAK_POINTS

    side, i = ALL_POINTS[point]
    if side == "input":
        return "input", "xyz"[i]
    if side == "guidance":
        return "guidance", {"psi_ref": "z", "theta_ref": "y", "phi_ref": "x"}[point]
    # outputs: psi, theta, phi, p, q, r -> channels z, y, x, x, y, z
    ch = {"psi_meas": "z", "theta_meas": "y", "phi_meas": "x", "p_meas": "x", "q_meas": "y", "r_meas": "z"}[point]
    assert point in BREAK_POINTS
    return ("angle" if point.endswith(("psi_meas", "theta_meas", "phi_meas")) else "rate"), ch


def _flown_requirement_figures(path: Any, flown: Mapping[str, Any]) -> dict[str, Any]:
    """Per law: every requirement against time at every break point analysed (one panel each),
    and the bandwidth separation of the guidance loops per channel and law."""
    from launchctl.design.flown import BANDWIDTH_SEPARATION
    from launchctl.outputs import plots

    figs: dict[str, Any] = {}
    for law, fa in flown.items():
        t = fa.t_s
        styles: dict[str, dict[str, Any]] = {}
        panels = []
        for key, label, unit, req_attr, scale in FLOWN_REQ_PANELS:
            series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
            for pt in fa.points:
                fam, ch = _point_family(pt)
                v = np.array([float(getattr(sm.siso[pt], key)) for sm in fa.slices]) * scale
                if not np.any(np.isfinite(v)) and key != "delay_margin_s" and pt.startswith("psi_ref"):
                    continue  # no roll guidance feedback: every margin infinite
                lab = plots.readable(pt)
                series[lab] = (t, v)
                styles[lab] = {"color": plots.CHANNEL_COLORS[ch], "ls": _POINT_STYLE[fam], "lw": 1.3, "marker": ""}
            ylab = label + (" (clipped at 1 s)" if key == "delay_margin_s" else "")
            panels.append(plots.MarginPanel(ylab, unit, series, getattr(fa.requirements, req_attr) * scale,
                                            ylim=(0.0, _FLOWN_REQ_YMAX[key])))
        verdict = "every requirement met" if fa.all_pass else f"{len(fa.failures())} slice/break-point failures"
        figs[f"flown_requirements_{law}"] = plots.plot_margin_grid(
            panels, styles=styles, marks=_marks(path), ncols=2,
            title=f"{LAW_NAMES[law]}, the loop that flies: every margin at every break point and slice ({verdict})")
    series = {}
    styles = {}
    for law, fa in flown.items():
        sep = fa.separation()["channels"]
        for ch, d in sep.items():
            lab = (f"{LAW_NAMES[law]}, {CHANNEL_NAMES[ch]}: {plots.readable(d['attitude_point'])} / "
                   f"{plots.readable(d['guidance_point'])}")
            series[lab] = (np.array([r["t_s"] for r in d["rows"]]),
                           np.array([math.inf if r["ratio"] is None else r["ratio"] for r in d["rows"]]))
            styles[lab] = {"color": plots.CHANNEL_COLORS[ch], "ls": LAW_STYLES[law]["ls"], "lw": 1.6}
    if series:
        figs["flown_separation"] = plots.plot_margins_vs_time(
            series, quantity="attitude crossover / guidance crossover", unit="-",
            requirement=BANDWIDTH_SEPARATION, styles=styles, marks=_marks(path),
            title="Bandwidth separation of the guidance loops from the attitude loops (rule: at least "
                  f"{BANDWIDTH_SEPARATION:g} at every slice)")
    else:
        fig, axes = plots.new_figure(1, 1, title="Bandwidth separation")
        ax = np.atleast_1d(axes).ravel()[0]
        ax.axis("off")  # no empty axes: a note saying why there is no curve
        ax.text(0.5, 0.5, "The guidance break points were not analysed\n(no guidance loop in these results: "
                "nothing to separate from)", ha="center", va="center", transform=ax.transAxes)
        figs["flown_separation"] = fig
    return figs


def _flown_figures(path: Any, results: Mapping[str, DesignResult], flown: Mapping[str, Any]) -> dict[str, Any]:
    """Flown-loop margins at the nozzle commands against time, beside the attitude loop alone."""
    from launchctl.outputs import plots

    figs = {}
    for key, label, unit, req_attr, scale in FLOWN_FIGS:
        series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        styles: dict[str, dict[str, Any]] = {}
        for law, fa in flown.items():
            t = fa.t_s
            for pt in FLOWN_NOZZLE_POINTS:
                lp = POINT_CHANNEL[pt]
                v = np.array([float(getattr(s.siso[pt], key)) if pt in s.siso else math.nan
                              for s in fa.slices]) * scale
                lab = f"{LAW_NAMES[law]} flown, {plots.readable(pt)} ({CHANNEL_NAMES[lp]})"
                series[lab] = (t, v)
                st = {"color": plots.CHANNEL_COLORS[lp], "lw": 2.0, "marker": "."}
                st["ls"] = LAW_STYLES[law]["ls"]
                styles[lab] = st
            res = results.get(law)
            if res is not None:
                for lp in ("x", "y"):
                    ta = np.array([sl.data["t_s"] for sl in path.slices])
                    v = np.array([float(getattr(res.margins[i, lp], key)) for i in range(len(ta))]) * scale
                    lab = f"{LAW_NAMES[law]} attitude loop alone, {CHANNEL_NAMES[lp]}"
                    series[lab] = (ta, v)
                    styles[lab] = {"color": plots.CHANNEL_COLORS[lp], "lw": 0.9, "ls": ":", "marker": ""}
        first = next(iter(flown.values()))
        req = getattr(first.requirements, req_attr) * scale
        figs[f"flown_{key}"] = plots.plot_margins_vs_time(
            series, quantity=label, unit=unit, requirement=req, styles=styles, marks=_marks(path),
            title=f"{label[0].upper() + label[1:]} at each nozzle command: the loop that flies (solid, "
                  f"dashed) and the attitude loop alone (dotted)")
    return figs


def _flown_worst_rows(flown: Mapping[str, Any], results: Mapping[str, DesignResult],
                      path: Any) -> tuple[list[str], list[list[tuple[str, bool | None]]]]:
    first = next(iter(flown.values()))
    req = first.requirements
    lim = {"gain_margin_lower_dB": req.gain_margin_min_dB, "gain_margin_upper_dB": req.gain_margin_min_dB,
           "phase_margin_deg": req.phase_margin_min_deg, "delay_margin_s": req.delay_margin_min_s,
           "disk_margin_alpha": req.disk_alpha_min}
    keys = (("gain_margin_lower_dB", "GM lo", "dB", 1.0, ".2f"), ("gain_margin_upper_dB", "GM up", "dB", 1.0, ".1f"),
            ("phase_margin_deg", "PM", "deg", 1.0, ".1f"), ("delay_margin_s", "DM", "ms", 1000.0, ".0f"),
            ("disk_margin_alpha", "disk alpha", "-", 1.0, ".3f"))
    hdr = ["law", "break point"] + [f"{lab} >= {lim[k] * sc:g}{_unit(u)} (worst, at t)" for k, lab, u, sc, _ in keys]
    rows: list[list[tuple[str, bool | None]]] = []
    for law, fa in flown.items():
        w = fa.worst()
        for pt in fa.points:
            cells: list[tuple[str, bool | None]] = [(LAW_NAMES[law], None), (pt, None)]
            for k, _, _, sc, fmt in keys:
                v = w[pt][k]
                if v.get("infinite"):
                    cells.append(("inf", True))
                elif v["value"] is None:
                    cells.append(("unstable", False))
                else:
                    cells.append((f"{format(v['value'] * sc, fmt)} at {v['t_s']:.1f} s", v["value"] >= lim[k]))
            rows.append(cells)
        res = results.get(law)
        if res is not None:
            wa = worst_margins(path, res)
            cells = [(LAW_NAMES[law], None), ("attitude loop alone (old view)", None)]
            for k, _, _, sc, fmt in keys:
                v = wa[k]
                if v["value"] is None:
                    cells.append(("unstable", False))
                else:
                    cells.append((f"{format(v['value'] * sc, fmt)} at {v['t_s']:.1f} s, {v['loop']}",
                                  v["value"] >= lim[k]))
            rows.append(cells)
    return hdr, rows


def _flown_pole_rows(flown: Mapping[str, Any], path: Any) -> tuple[list[str], list[list[tuple[str, bool | None]]]]:
    hdr = ["law", "slice", "least-damped closed-loop mode", "simultaneous disk alpha, input / output",
           "unstable modes (altitude frozen)", "unstable modes (altitude free)",
           "unstable or drifting (pole at 0) with the reference frozen; how many the guidance holds"]
    rows: list[list[tuple[str, bool | None]]] = []
    from launchctl.design.flown import least_damped

    ops = operating_points(path)
    for law, fa in flown.items():
        for lab, i in ops:
            s = fa.slices[i]
            ld = least_damped(s.poles)
            ldt = "-" if ld is None else f"{ld['freq_rad_s']:.3f} rad/s, damping {ld['damping']:.3f}"
            mi = "-" if s.mimo_input is None else f"{s.mimo_input.alpha:.3f}"
            mo = "-" if s.mimo_output is None else f"{s.mimo_output.alpha:.3f}"
            uf = s.pole_info.get("unfrozen", {}).get("unstable", [])
            uft = "; ".join(f"{u['real_rad_s']:+.4f} rad/s (doubles in {u['time_to_double_s']:.0f} s; "
                            f"{', '.join(u['dominant_states'])}; not held by the guidance)" for u in uf) or "none"
            un = s.pole_info["unstable"]
            unt = "; ".join(f"{u['real_rad_s']:+.4f} rad/s" for u in un) or "none"
            wo = s.pole_info.get("unstable_without_guidance", []) + s.pole_info.get("neutral_without_guidance", [])
            hgt = (f"{len(wo)} without the guidance ("
                   + "; ".join(f"{u['real_rad_s']:+.4f} rad/s: {', '.join(u['dominant_states'])}" for u in wo)
                   + f"); {s.pole_info.get('n_held_by_guidance', 0)} held by it") if wo else "none"
            rows.append([(LAW_NAMES[law], None), (f"{lab} t = {s.t_s:.2f} s", None),
                         (ldt, None if ld is None else ld["damping"] >= 0.1), (f"{mi} / {mo}", None),
                         (unt, not un), (uft, None), (hgt, None)])
    return hdr, rows


def _confirmation_rows(pred: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[tuple[str, bool | None]]]]:
    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    hdr = ["t s", "law", "channel", "k_lo predicted", "k_lo flown", "error dB (<= 1)", "k_hi predicted",
           "k_hi flown", "error dB (<= 1)", "delay predicted ms", "delay flown ms", "error % (<= 15)"]
    rows = []
    for r in pred:
        de = r["d_crit_error_rel"]
        rows.append([(f"{r['t_s']:.2f}", None), (LAW_NAMES.get(r["law"], r["law"]), None), (r["channel"], None),
                     (f(r["k_lo_predicted"], ".3f"), None), (f(r["k_lo_flown"], ".3f"), None),
                     (f(r["k_lo_error_dB"], "+.2f"), r["k_lo_ok"]),
                     (f(r["k_hi_predicted"], ".2f"), None), (f(r["k_hi_flown"], ".2f"), None),
                     (f(r["k_hi_error_dB"], "+.2f"), r["k_hi_ok"]),
                     (f(None if r["d_crit_predicted_s"] is None else 1e3 * r["d_crit_predicted_s"], ".0f"), None),
                     (f(None if r["d_crit_flown_s"] is None else 1e3 * r["d_crit_flown_s"], ".0f"), None),
                     (f(None if de is None else 100 * de, "+.1f"), r["d_crit_ok"])])
    return hdr, rows


def _confirmation_figure(pred: Sequence[Mapping[str, Any]]) -> Any:
    from launchctl.outputs import plots

    return plots.plot_predicted_vs_flown(pred)



def _build_documents(path: Any, results: Mapping[str, DesignResult], vehicle: Any, title: str,
                     figs: Mapping[str, bytes], doc: Mapping[str, Any], flown: Mapping[str, Any] | None = None,
                     pred: Sequence[Mapping[str, Any]] | None = None) -> tuple[str, str]:
    """The HTML and the Markdown of the margin report (:func:`write_margin_report`): its
    sections in order, each a heading and its blocks, rendered twice."""
    # (heading, blocks); block = ("p", text) | ("table", ...) | ("fig", name)
    sections: list[tuple[str, list[Any]]] = [("Verdict", _verdict_blocks(path, results, vehicle, doc, flown))]
    if flown:
        sections += _flown_sections(path, results, flown)
    if doc.get("bending"):
        sections.append(("Slosh and bending", _bending_blocks(doc["bending"])))
    if pred:
        hdr_c, rows_c = _confirmation_rows(pred)
        sections.append(("Nonlinear confirmation", [
            ("p", "The 6DoF flies each slice with the guidance active, a loop-gain factor or an extra delay "
                  "inserted at the channel's nozzle command, excited by a small body-rate pulse; the growth "
                  "rate of the response is bisected for the critical gains below and above 1 and the critical "
                  "extra delay. Predicted: the flown-loop margins at the same break point and slice."),
            ("table", hdr_c, rows_c, 3), ("fig", "confirmation")]))
    sections += _attitude_sections(path, results, vehicle, flown)
    return _render_documents(title, sections, figs)


def _verdict_blocks(path: Any, results: Mapping[str, DesignResult], vehicle: Any, doc: Mapping[str, Any],
                    flown: Mapping[str, Any] | None) -> list[Any]:
    """The blocks of the report's first section: the verdicts (the flown loop's first), the
    vehicle, the path and the provenance, and the notes."""
    laws = list(results)
    n = len(path.slices)
    verdicts = []
    if flown:
        verdicts += [("verdict", doc["flown"][law]["verdict"], flown[law].all_pass) for law in flown]
    verdicts += [("verdict", ("Attitude loop alone (each channel broken alone, reference held): "
                              if flown else "") + doc["laws"][law]["verdict"], results[law].all_pass) for law in laws]
    ops = operating_points(path)
    vname = str(getattr(vehicle, "name", "?"))
    intro = (f"Vehicle: {vname} (config hash {doc['config_hash']}). "
             f"Linear path: {n} slices from t = {path.slices[0].data['t_s']:.2f} s to "
             f"{path.slices[-1].data['t_s']:.2f} s; operating points shown in the frequency plots: "
             + ", ".join(f"{lab} t = {path.slices[i].data['t_s']:.2f} s" for lab, i in ops) + ". "
             f"Generated {doc['created_utc']} with launchctl {doc['versions'].get('launchctl')}, "
             f"python-control {doc['versions'].get('control')}.")
    # the Markdown twin of the intro: the vehicle name (user text) escaped for Markdown and HTML
    intro_md = intro.replace(f"Vehicle: {vname} (", f"Vehicle: {md_escape(vname)} (", 1)
    return [*verdicts, ("p", intro, intro_md)] + [("p", "Note: " + s) for s in doc["notes"]]


def _flown_sections(path: Any, results: Mapping[str, DesignResult],
                    flown: Mapping[str, Any]) -> list[tuple[str, list[Any]]]:
    """The report's sections of the loop that flies: its margins and its eigenvalues."""
    first = next(iter(flown.values()))
    hdr_f, rows_f = _flown_worst_rows(flown, results, path)
    out: list[tuple[str, list[Any]]] = [("The loop that flies", [
        ("p", "The flight control system as flown, one linear model per slice: the full 15-state plant "
              "(translational states included), the guidance linearized about the nominal by differencing "
              "the compiled guidance step (path feedback, cross-range steering, load relief, the reference "
              "rate), the body-axis attitude error, the laws as the flight computer runs them, the servos "
              f"and a {first.config.delay_s * 1e3:.0f} ms Pade model of the flight computer's hold and "
              "latency. Each break point is opened alone with every other loop closed: the nozzle commands "
              "(plant input) and the sensed angles and rates (plant output; the guidance keeps reading the "
              "navigation state). The altitude is frozen at the slice, like the mass; margins are checked "
              "against closed-loop eigenvalues (2 % inside stable, 2 % outside unstable). The last row per "
              "law is the attitude loop alone, the old single-channel view, for comparison."),
        ("table", hdr_f, rows_f, 2)] + [("fig", f"flown_{k}") for k, *_ in FLOWN_FIGS]
        + [("fig", f"flown_requirements_{law}") for law in flown] + [("fig", "flown_separation")])]
    hdr_p, rows_p = _flown_pole_rows(flown, path)
    out.append(("Closed-loop eigenvalues of the whole system", [
        ("p", "At the operating points: the least-damped oscillatory mode of the whole closed loop, the "
              "simultaneous (multiloop) disk margins at the plant input and output, and the unstable modes "
              "with the altitude frozen (the margin model) and free (the slow altitude-density-thrust path "
              "mode, which no loop acts on). The JSON has every eigenvalue of every slice."),
        ("table", hdr_p, rows_p, 2)]))
    return out


def _attitude_sections(path: Any, results: Mapping[str, DesignResult], vehicle: Any,
                       flown: Mapping[str, Any] | None) -> list[tuple[str, list[Any]]]:
    """The report's sections of the attitude loop alone: requirements, definitions, margins
    along the flight, pass/fail per slice, frequency diagrams, poles and gain schedules."""
    laws = list(results)
    hdr, rows = _req_rows(path, results)
    sections: list[tuple[str, list[Any]]] = [
        ("Requirements", [("p", "Every requirement applies at every slice and in every channel; "
                                "'worst' is the smallest value over the flight, 'where' its slice "
                                "and channel."), ("table", hdr, rows, 2)])]
    pre = "Attitude loop alone: " if flown else ""
    sections.append((pre + "the loop and the margin definitions", [("dl", _loop_text(results, vehicle))]))
    sections.append((pre + "margins versus flight time", [("fig", r.fname) for r in REQS]))
    blocks: list[Any] = []
    for law in laws:
        hdr, rows = _slice_table(path, results[law])
        blocks.append(("h3", f"{LAW_NAMES[law]}"))
        blocks.append(("p", "Rows: slices (flight time, Mach, dynamic pressure); columns: channel x margin, "
                            "with the requirement in the header (green: met, red: not met). 'N/P stable': "
                            "Nyquist encirclements N (clockwise) / unstable open-loop poles P, green when the "
                            "closed loop is stable and the count agrees with the eigenvalues. 'unstable': the "
                            "nominal closed loop is unstable, so the margin does not exist."))
        blocks.append(("table", hdr, rows, 1))
    sections.append(("Pass/fail per slice and channel", blocks))
    sections.append(("Bode and Nyquist diagrams", [("fig", f"{k}_{law}") for law in laws
                                                    for k in ("bode", "nyquist", "nyquistfull")]))
    sections.append(("Closed-loop poles", [("fig", "poles")]))
    sections.append(("Gain schedules", [("fig", f"gains_{law}") for law in laws]))
    return sections


def _render_documents(title: str, sections: Sequence[tuple[str, list[Any]]],
                      figs: Mapping[str, bytes]) -> tuple[str, str]:
    """The report's ``sections`` as one self-contained HTML page and its Markdown twin."""
    hp = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
          f"<title>{_h(title)}</title>", f"<style>{_CSS}</style></head><body>", f"<h1>{_h(title)}</h1>"]
    mp = [f"# {title}", ""]
    for heading, blks in sections:
        anchor = heading.lower().replace(" ", "-").replace("/", "")
        hp.append(f'<h2 id="{_h(anchor)}">{_h(heading)}</h2>')
        mp += [f"## {heading}", ""]
        for b in blks:
            _render_block(b, figs, hp, mp)
    hp.append('<p class="small">Machine-readable twin: margin_report.json (same folder).</p>')
    hp.append("</body></html>")
    mp.append("Machine-readable twin: `margin_report.json` (same folder).")
    return "\n".join(hp) + "\n", "\n".join(mp) + "\n"


def _render_block(b: Any, figs: Mapping[str, bytes], hp: list[str], mp: list[str]) -> None:
    """Append one block of a section to the HTML lines ``hp`` and the Markdown lines ``mp``
    (a figure missing from ``figs`` is left out)."""
    kind = b[0]
    if kind == "verdict":
        ok = b[2]
        hp.append(f'<div class="verdict {"ok" if ok else "fail"}">{_h(b[1])}</div>')
        mp += [f"**{b[1]}**", ""]
    elif kind == "p":
        hp.append(f"<p>{_h(b[1])}</p>")
        mp += [b[2] if len(b) > 2 else b[1], ""]
    elif kind == "h3":
        hp.append(f"<h3>{_h(b[1])}</h3>")
        mp += [f"### {b[1]}", ""]
    elif kind == "dl":
        hp.append("<dl>" + "".join(f"<dt>{_h(k)}</dt><dd>{_h(v)}</dd>" for k, v in b[1]) + "</dl>")
        mp += [f"- **{k}.** {v}" for k, v in b[1]] + [""]
    elif kind == "table":
        hp.append(_html_table(b[1], b[2], b[3]))
        mp += [_md_table(b[1], b[2]), ""]
    elif kind == "fig":
        name = b[1]
        if name not in figs:
            return
        cap = _caption(name)
        data = base64.b64encode(figs[name]).decode("ascii")
        hp.append(f'<figure><img alt="{_h(name)}" src="data:image/png;base64,{data}">'
                  f"<figcaption>{_h(cap)}</figcaption></figure>")
        mp += [f"![{name}]({name}.png)", "", f"*{cap}*", ""]


# ----------------------------------------------------------------------------- entry point
def report_owned_names() -> set[str]:
    """Every file name a margin report can write (any laws, flown, confirmation and bending
    pages): what a new report replaces in its folder; anything else there is kept.

    Returns
    -------
    set of str
        The PNG file names of every registered law and :data:`REPORT_FILES`.
    """
    from launchctl.laws import law_names

    laws = list(law_names())
    names = flown_figure_names(laws, True, True) + figure_names(laws)
    names += [f"bending_{kind}_{law}" for law in laws for kind in ("modes", "bode")]
    return {f"{n}.png" for n in names} | set(REPORT_FILES)


def figure_names(laws: Sequence[str]) -> list[str]:
    """Stems of the PNG files of a report on ``laws`` (the order they are drawn).

    Parameters
    ----------
    laws : sequence of str
        The laws of the report.

    Returns
    -------
    list of str
        The margin-versus-time figures, then per law ``bode``, ``nyquist``, ``nyquistfull``,
        then ``poles`` and per law ``gains``.
    """
    names = [r.fname for r in REQS]
    names += [f"{k}_{law}" for law in laws for k in ("bode", "nyquist", "nyquistfull")]
    names.append("poles")
    names += [f"gains_{law}" for law in laws]
    return names


def write_margin_report(out_dir: str | Path, path: Any, results: Mapping[str, DesignResult], vehicle: Any = None,
                        *, force: bool = False, title: str | None = None,
                        flown: Mapping[str, Any] | None = None, confirmation: Any = None,
                        bending: Mapping[str, Any] | None = None) -> dict[str, str]:
    """Write the margin report of one or two designed schedules into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Folder of the report (created if missing). Existing report files in it are not
        overwritten unless ``force`` (:class:`~launchctl.errors.ConfigError` naming the
        file); nothing is written when one of them exists.
    path : launchctl.linear.linearize.LinearPath
        The linear models the results were analysed on.
    results : dict
        ``{"pid": DesignResult, "uir": DesignResult}`` (one or both), e.g. from
        :func:`~launchctl.design.synthesis.design_pid` or
        :func:`~launchctl.design.synthesis.analyse`.
    vehicle : launchctl.vehicle.config.Vehicle, optional
        For the config hash and the servo bandwidth (default: the built-in vehicle).
    force : bool, default False
        Replace existing report files in ``out_dir``.
    title : str, optional
        Report title.
    flown : dict, optional
        ``{"pid": FlownAnalysis, ...}`` (:func:`launchctl.design.flown.analyse_flown`): the
        margins of the loop that flies, shown first and giving the verdict.
    confirmation : ConfirmationResult, optional
        Nonlinear confirmation flights (:func:`launchctl.design.confirm.confirm_margins`),
        shown against the flown-loop prediction.
    bending : dict, optional
        ``{law: page}`` of :func:`launchctl.design.bending.structural_report`: the slosh
        and bending modes, the stabilization criterion per slice and mode, with and without
        the bending filters, and the Bode plot at max q with the modes visible.

    Returns
    -------
    dict
        Paths (str) of ``"html"``, ``"md"``, ``"json"``, the folder ``"dir"`` and each
        figure ``"png:<name>"``.
    """
    if vehicle is None:
        from launchctl.vehicle.config import load_vehicle

        vehicle = load_vehicle()
    _check_results(path, results)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"report folder {str(out)!r} exists and is not a folder")
    laws = [k for k in law_names() if k in results]
    results = {k: results[k] for k in laws}
    title = title or f"Attitude-control stability margins: {' vs '.join(LAW_NAMES[k] for k in laws)}"

    # ---- refuse to overwrite before drawing or writing anything
    files = {"json": out / REPORT_FILES[0], "md": out / REPORT_FILES[1], "html": out / REPORT_FILES[2]}
    flown, pred, bending, fig_names = _report_contents(laws, flown, confirmation, bending)
    pngs = {name: out / f"{name}.png" for name in fig_names}
    if not force:
        _refuse_overwrite([*files.values(), *pngs.values()])

    png = _draw_figures(path, results, flown, pred, bending)
    assert set(png) == set(pngs), (sorted(png), sorted(pngs))
    doc = _report_doc(path, results, vehicle, title, list(png), flown, confirmation, pred, bending)
    text_json = json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n"
    text_html, text_md = _build_documents(path, results, vehicle, title, png, doc, flown, pred)

    # ---- write: the folder is built beside its target and swapped in whole (a kill leaves
    # the old report or the new one, never a mix); other files in it are carried over
    from launchctl.io import publish_folder

    def build(tmp: Path) -> None:
        for name in pngs:
            (tmp / f"{name}.png").write_bytes(png[name])
        (tmp / REPORT_FILES[0]).write_text(text_json, encoding="utf-8")
        (tmp / REPORT_FILES[1]).write_text(text_md, encoding="utf-8")
        (tmp / REPORT_FILES[2]).write_text(text_html, encoding="utf-8")

    publish_folder(build, out, owned=report_owned_names(), parents=True)
    ret = {k: str(p) for k, p in files.items()}
    ret["dir"] = str(out)
    ret.update({f"png:{name}": str(p) for name, p in pngs.items()})
    return ret


def _refuse_overwrite(paths: Sequence[Path]) -> None:
    """ConfigError naming the first of the report's files ``paths`` that exists."""
    for p in paths:
        if p.exists():
            raise ConfigError(f"{str(p)!r} exists; pass --force (force=True in Python) to overwrite the report")


def _report_contents(laws: list[str], flown: Mapping[str, Any] | None, confirmation: Any,
                     bending: Mapping[str, Any] | None) -> tuple[dict[str, Any] | None, list[dict[str, Any]],
                                                                dict[str, Any] | None, list[str]]:
    """What the margin report of ``laws`` shows: the flown analyses and bending pages of those
    laws (None: none), the confirmation-versus-prediction rows and the figure names."""
    flown = {k: flown[k] for k in laws if flown and flown.get(k) is not None} or None
    pred: list[dict[str, Any]] = []
    if confirmation is not None and flown:
        from launchctl.design.flown import prediction_table

        for fa in flown.values():
            pred += prediction_table(fa, confirmation)
    bending = {k: bending[k] for k in laws if bending and bending.get(k) is not None} or None
    fig_names = flown_figure_names(list(flown) if flown else laws, bool(flown), bool(pred)) + figure_names(laws)
    if bending:
        fig_names += [f"bending_{kind}_{law}" for law in bending for kind in ("modes", "bode")]
    return flown, pred, bending, fig_names


def _draw_figures(path: Any, results: Mapping[str, DesignResult], flown: Mapping[str, Any] | None,
                  pred: Sequence[Mapping[str, Any]], bending: Mapping[str, Any] | None) -> dict[str, bytes]:
    """Every figure of the margin report, drawn and encoded as PNG, by name (in report order)."""
    from launchctl.outputs import plots

    figures: dict[str, Any] = {}
    if flown:
        figures.update(_flown_figures(path, results, flown))
        figures.update(_flown_requirement_figures(path, flown))
    if pred:
        figures["confirmation"] = _confirmation_figure(pred)
    figures.update(_margin_figures(path, results))
    figures.update(_frequency_figures(path, results))
    figures["poles"] = _pole_figure(path, results)
    figures.update(_gain_figures(path, results))
    if bending:
        figures.update(_bending_figures(bending))
    return {name: plots.figure_png_bytes(fig) for name, fig in figures.items()}


def _report_doc(path: Any, results: Mapping[str, DesignResult], vehicle: Any, title: str, png_names: list[str],
                flown: Mapping[str, Any] | None, confirmation: Any, pred: list[dict[str, Any]],
                bending: Mapping[str, Any] | None) -> dict[str, Any]:
    """The margin report's JSON document (before :func:`_json_safe`)."""
    laws = list(results)
    notes: list[str] = []
    for law, res in results.items():
        notes += _coverage_notes(path, law, res)
    path_hash = (path.meta or {}).get("config_hash")
    cfg_hash = vehicle.config_hash()
    if path_hash is not None and path_hash != cfg_hash:
        notes.append(f"the linear path was made for vehicle config {path_hash}, the report's vehicle is {cfg_hash}")
    first = results[laws[0]]
    doc: dict[str, Any] = {
        "kind": "launchctl.margin_report", "version": 1, "title": title,
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "config_hash": cfg_hash, "path_config_hash": path_hash, "vehicle": getattr(vehicle, "name", None),
        "versions": _versions(),
        "command": __import__("launchctl.provenance", fromlist=["command"]).command(),
        "requirements": first.requirements.to_dict(),
        "loop_config": {"delay_s": first.loop_config.delay_s, "pade_order": first.loop_config.pade_order},
        "n_slices": len(path.slices), "channels": list(LOOPS),
        "operating_points": [{"label": lab, **_where(path, i, "-")} for lab, i in operating_points(path)],
        "verdict": {}, "all_pass": {}, "laws": {}, "notes": notes,
        "figures": [f"{name}.png" for name in png_names],
    }
    for law, res in results.items():
        doc["laws"][law] = _law_doc(path, law, res)
        doc["verdict"][law] = doc["laws"][law]["verdict"]
        doc["all_pass"][law] = res.all_pass
    if flown:
        doc["flown"] = {law: _flown_doc(law, fa) for law, fa in flown.items()}
        doc["verdict_from"] = "flown"
    if confirmation is not None:
        doc["confirmation"] = confirmation.to_dict()
        doc["confirmation_vs_prediction"] = pred
    if bending:
        doc["bending"] = {law: {k: v for k, v in pg.items() if k != "bode"} | {"bode_t_s": pg["bode"]["t_s"]}
                          for law, pg in bending.items()}
    return doc


def _law_doc(path: Any, law: str, res: DesignResult) -> dict[str, Any]:
    """One law's part of the report's JSON (the attitude loop alone)."""
    s = res.schedule
    names, units = get_law(law).param_names, get_law(law).param_units
    return {
        "verdict": verdict_text(path, res, law), "all_pass": res.all_pass,
        "n_fail": sum(1 for ps in res.passes.values() if not all(ps.values())),
        "requirements": res.requirements.to_dict(),
        "loop_config": {"delay_s": res.loop_config.delay_s, "pade_order": res.loop_config.pade_order},
        "requirement_table": requirement_table(path, res),
        "worst_margins": worst_margins(path, res),
        "failures": failures(path, res),
        "rows": margin_rows(path, res),
        "schedule": {"t_s": s.t_s, "params": dict(zip(names, units, strict=True)),
                     "loops": {lp: {names[k]: s.gains[j, k] for k in range(4)} for j, lp in enumerate(LOOPS)}},
    }


def _flown_doc(law: str, fa: Any) -> dict[str, Any]:
    """One law's flown-loop analysis in the report's JSON, with its verdict."""
    d = fa.to_dict()
    nf = len(d["failures"])
    d["verdict"] = (f"{LAW_NAMES[law]}, the loop that flies: "
                    + ("every requirement met at every slice and break point" if fa.all_pass else
                       f"requirements NOT met at {nf} slice/break-point pairs; worst lower gain margin "
                       + ", ".join(f"{p} {d['worst'][p]['gain_margin_lower_dB']['value']:.2f} dB at "
                                   f"{d['worst'][p]['gain_margin_lower_dB']['t_s']:.1f} s"
                                   for p in FLOWN_NOZZLE_POINTS if p in d["worst"]
                                   and d["worst"][p]["gain_margin_lower_dB"]["value"] is not None)))
    return d


# ------------------------------------------------------------------ slosh and bending (issue 17)
def _worst_mode_gains(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """(n_slices, n_modes) worst loop gain of each mode over the tilt channels, dB."""
    out = []
    for r in rows:
        c = r[key]
        out.append([max(c["mode_gain_dB"][ch][k] for ch in c["mode_gain_dB"]) for k in range(len(r["modes_rad_s"]))])
    return np.array(out, dtype=float)


def _bending_figures(bending: Mapping[str, Any]) -> dict[str, Any]:
    from launchctl.outputs import plots

    figs: dict[str, Any] = {}
    for law, pg in bending.items():
        rows = pg["rows"]
        t = np.array([r["t_s"] for r in rows])
        fig, axes = plots.new_figure(1, 1, figsize=(7.5, 4.2))
        ax = axes[0, 0]
        g0 = _worst_mode_gains(rows, "unfiltered")
        for k in range(g0.shape[1]):
            ax.plot(t, g0[:, k], "--", color=plots.COLORS[k], label=f"mode {k + 1}, no filter")
            if pg.get("filter") is not None:
                ax.plot(t, _worst_mode_gains(rows, "filtered")[:, k], "-", color=plots.COLORS[k],
                        label=f"mode {k + 1}, bending filter")
        ax.axhline(-pg["criterion"]["gain_margin_dB"], color="0.3", ls=":", label="gain-stabilized limit")
        ax.set_xlabel(plots.axis_label("time", "s"))
        ax.set_ylabel(plots.axis_label("worst loop gain in the mode's band", "dB"))
        ax.set_title(f"{LAW_NAMES[law]}: bending modes at the tilt nozzle commands "
                     f"(frequencies +-{100 * pg['criterion']['dispersion']:.0f} %)", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        figs[f"bending_modes_{law}"] = fig
        b = pg["bode"]
        fig, axes = plots.new_figure(2, 1, figsize=(7.5, 6.0), sharex=True)
        for name, label in (("no_filter", "no filter"), ("filter", "bending filter")):
            if name not in b:
                continue
            h = np.asarray(b[name])
            axes[0, 0].semilogx(b["omega_rad_s"], 20 * np.log10(np.maximum(np.abs(h), 1e-300)), label=label)
            axes[1, 0].semilogx(b["omega_rad_s"], np.degrees(np.unwrap(np.angle(h))), label=label)
        axes[0, 0].axhline(0.0, color="0.4", lw=0.8)
        axes[0, 0].set_ylabel(plots.axis_label("loop gain", "dB"))
        axes[1, 0].set_ylabel(plots.axis_label("phase", "deg"))
        axes[1, 0].set_xlabel(plots.axis_label("frequency", "rad/s"))
        axes[0, 0].set_title(f"{LAW_NAMES[law]} flown loop broken at the nozzle command zeta, max q "
                             f"(t = {b['t_s']:.1f} s), "
                             "slosh and bending on", fontsize=10)
        for a in axes[:, 0]:
            a.grid(True, which="both", alpha=0.3)
            a.legend(fontsize=8)
        figs[f"bending_bode_{law}"] = fig
    return figs


def _bending_blocks(pages: Mapping[str, Any]) -> list[Any]:
    first = next(iter(pages.values()))
    cr = first["criterion"]
    blocks: list[Any] = [("p", (
        "The vehicle file's slosh and bending switched on (docs/flex.md), linearized at the slices above; "
        "the flown loop broken at each tilt channel's nozzle command, every other loop closed, with the bending "
        f"frequencies at {1 - cr['dispersion']:g}, 1 and {1 + cr['dispersion']:g} times their values. "
        "Criterion (NASA SP-8016 style): the first mode phase-stabilized (the closed loop stable at every "
        f"dispersion, 0-dB crossings at least {cr['phase_margin_deg']:g} deg from -180 deg), the higher modes "
        f"gain-stabilized (at most -{cr['gain_margin_dB']:g} dB over their bands), the rigid-body requirements "
        "met with the bending filters in the loop. Gains are the worst over the two tilt channels and the "
        "dispersions."))]
    for law, pg in pages.items():
        have_f = pg.get("filter") is not None
        verdict = (f"{LAW_NAMES[law]}: without bending filters {pg['n_pass_unfiltered']} of {len(pg['rows'])} "
                   "slices meet the criterion" + (f"; with the bending filters {pg['n_pass']} of {len(pg['rows'])}"
                                                 if have_f else " (no bending filter given: --bending-filter)"))
        blocks.append(("verdict", verdict, bool(have_f and pg["n_pass"] == len(pg["rows"]))))
        hdr = ["t (s)", "bending (rad/s)", "mode 1/2/3 gain, no filter (dB)", "stable, no filter"]
        if have_f:
            hdr += ["mode 1/2/3 gain, filtered (dB)", "mode 1 phase distance (deg)", "rigid PM / DM with filter",
                    "filtered"]
        rows = []
        for r in pg["rows"]:
            u = r["unfiltered"]
            gu = [max(u["mode_gain_dB"][ch][k] for ch in u["mode_gain_dB"]) for k in range(len(r["modes_rad_s"]))]
            row: list[tuple[str, bool | None]] = [
                (f"{r['t_s']:.1f}", None), (" / ".join(f"{w:.0f}" for w in r["modes_rad_s"]), None),
                (" / ".join(f"{g:+.1f}" for g in gu), None),
                ("yes" if u["closed_loop_stable"] else "NO", bool(u["closed_loop_stable"]))]
            if have_f:
                f = r["filtered"]
                gf = [max(f["mode_gain_dB"][ch][k] for ch in f["mode_gain_dB"]) for k in range(len(r["modes_rad_s"]))]
                ph = min(f["mode1_phase_distance_deg"].values())
                pm = min(f["rigid"][ch]["phase_margin_deg"] for ch in f["rigid"])
                dm = min(f["rigid"][ch]["delay_margin_s"] for ch in f["rigid"])
                row += [(" / ".join(f"{g:+.1f}" for g in gf), None), (f"{ph:.1f}", None),
                        (f"{pm:.1f} deg / {dm:.3f} s", None),
                        ("pass" if f["ok"] else "FAIL: " + "; ".join(f["failed"]), bool(f["ok"]))]
            rows.append(row)
        blocks.append(("table", hdr, rows, 1))
        blocks += [("fig", f"bending_modes_{law}"), ("fig", f"bending_bode_{law}")]
    return blocks
