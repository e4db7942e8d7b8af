"""Bending-filter design on the frozen-time flexible models (issue 17).

The filters (:class:`launchctl.flight.bending_filter.BendingFilter`) sit on the three nozzle
commands of the flight computer. Per tilt channel (x, y) and slice they are a low-pass
section at ``a`` times the first bending frequency with damping ``zeta``, and notches at
the second and third bending frequencies; the roll channel (z) has none (a differential
deflection of the two nozzles puts no net lateral force on the structure).

**Criterion** (the usual one of launcher programs, e.g. NASA SP-8016 "Effects of
structural flexibility on spacecraft control systems", 1969, and the numbers of issue 17),
checked on the flown loop broken at each tilt channel's nozzle command, every other loop
closed, with the bending frequencies dispersed by ``1 - d``, 1 and ``1 + d``
(``d`` = 20 %):

* the **first mode phase-stabilized**: the closed loop stable at every dispersion, and
  wherever the loop gain crosses 0 dB within the mode's band (+-15 % around the dispersed
  frequency) its phase at least :attr:`BendingFilterRule.phase_margin_deg` (30 deg) away
  from -180 deg;
* the **higher modes gain-stabilized**: the loop gain at most
  ``-BendingFilterRule.gain_margin_dB`` (-6 dB) over their bands;
* the **rigid-body requirements** (:class:`launchctl.design.requirements.MarginRequirements`)
  met on the rigid flown loop with the filters in it, at the two tilt nozzle commands.

**Design** (:func:`design_bending_filters`): at every ``design_every``-th slice, each
candidate of the rule's family (low-pass ratio x damping) is checked; the passing
candidate with the largest rigid-body score (the smallest of the rigid margins over their
requirements) is kept, or, if none passes, the candidate with the fewest failed criteria
(then the best score), flagged. The schedule interpolates the kept candidates' frequencies
between the design slices; the result is then checked at every slice
(:func:`check_bending_filters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from launchctl.design.flown import FlownLoopConfig, build_flown_loop, flown_slice_margins
from launchctl.design.margins import siso_frequency_response
from launchctl.design.requirements import MarginRequirements
from launchctl.errors import ConfigError
from launchctl.flight.bending_filter import BendingFilter

__all__ = ["BendingFilterRule", "FilterCheck", "check_bending_filters", "check_slice", "design_bending_filters",
           "mode_frequencies", "structural_report"]

#: The tilt channels and their nozzle-command break points.
TILT = (("x", "xi_cmd", 0), ("y", "zeta_cmd", 1))


@dataclass(frozen=True)
class BendingFilterRule:
    """The filter family, the criterion and the design's sampling (SI, rad/s)."""

    lowpass_ratios: tuple[float, ...] = (0.6, 0.7, 0.8, 1.0)
    lowpass_zetas: tuple[float, ...] = (0.5, 0.7, 1.0, 1.3)
    notch_zeta_zero: float = 0.05
    notch_zeta_pole: float = 0.5
    dispersion: float = 0.2
    band: float = 0.15
    gain_margin_dB: float = 6.0
    phase_margin_deg: float = 30.0
    design_every: int = 2
    n_band: int = 400

    def __post_init__(self) -> None:
        for k in ("notch_zeta_zero", "notch_zeta_pole", "dispersion", "band", "gain_margin_dB", "phase_margin_deg"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"bending filter rule: {k} must be a finite number >= 0, got {v!r}")
        if not self.notch_zeta_zero < self.notch_zeta_pole:
            raise ConfigError("bending filter rule: notch_zeta_zero must be < notch_zeta_pole (a notch)")
        if not self.lowpass_ratios or not self.lowpass_zetas or min(self.lowpass_ratios) <= 0 \
                or min(self.lowpass_zetas) <= 0:
            raise ConfigError("bending filter rule: lowpass_ratios and lowpass_zetas must be numbers > 0")
        if self.design_every < 1 or self.n_band < 10:
            raise ConfigError("bending filter rule: design_every must be >= 1 and n_band >= 10")

    def candidates(self) -> list[tuple[float, float]]:
        """``(low-pass ratio, damping)`` pairs, in a fixed order.

        Returns
        -------
        list of (float, float)
            Every ``(a, zeta)`` of ``lowpass_ratios`` x ``lowpass_zetas``, ratio-major.
        """
        return [(a, z) for a in self.lowpass_ratios for z in self.lowpass_zetas]


def mode_frequencies(vehicle: Any, t_s: float) -> np.ndarray:
    """The open-loop bending frequencies (rad/s) at ``t_s`` from the vehicle's table.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (its structural table, :func:`launchctl.vehicle.structure.structural_table`).
    t_s : float
        Flight time, s (the table is interpolated linearly, end values held).

    Returns
    -------
    numpy.ndarray (n_modes,)
        Frequency of each bending mode, rad/s.
    """
    from launchctl.vehicle.structure import structural_table

    tab = structural_table(vehicle)
    return np.array([np.interp(t_s, tab.t_s, tab.mode_omega_rad_s[:, j]) for j in range(tab.n_modes)])


def _sections(w: np.ndarray, a: float, z: float, rule: BendingFilterRule) -> np.ndarray:
    """(3, 3, 4): per channel the low-pass and the two notches (tilt channels only)."""
    sec = np.zeros((3, 3, 4))
    for ch in (0, 1):
        sec[ch, 0] = (0.0, 0.0, a * w[0], z)
        for k in (1, 2):
            if k < w.size:
                sec[ch, k] = (w[k], rule.notch_zeta_zero, w[k], rule.notch_zeta_pole)
    return sec


def _dispersed(A: np.ndarray, names: list[str], w: np.ndarray, mode: int, scale: float) -> np.ndarray:
    """``A`` with bending mode ``mode``'s frequency (both planes) scaled by ``scale``."""
    A = A.copy()
    for pl in "xy":
        nm = f"eta_{pl}{mode + 1}"
        if nm in names:
            k, r = names.index(nm), names.index(f"{nm}_rate")
            A[r, k] -= (scale * scale - 1.0) * w[mode] ** 2
    return A


@dataclass
class FilterCheck:
    """The criterion at one slice for one law: figures and pass/fail (``failed`` names)."""

    t_s: float
    mode_gain_dB: dict[str, list[float]]           # channel -> worst gain per mode over the dispersions
    mode1_phase_distance_deg: dict[str, float]     # channel -> smallest distance from -180 at 0 dB crossings
    closed_loop_stable: bool
    rigid: dict[str, dict[str, float]]              # channel -> rigid margins with the filters
    failed: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failed

    def score(self, req: MarginRequirements) -> float:
        """The smallest rigid margin over its requirement (>= 1: every one met).

        Parameters
        ----------
        req : MarginRequirements
            The requirements the rigid margins are divided by.

        Returns
        -------
        float
            ``min`` over the tilt channels and the five margins (gains, phase, delay, disk)
            of margin / requirement; a non-finite ratio counts as 0, and 0 when there is no
            rigid margin.
        """
        vals = []
        for m in self.rigid.values():
            vals += [m["gain_margin_lower_dB"] / req.gain_margin_min_dB, m["gain_margin_upper_dB"] / req.gain_margin_min_dB,
                     m["phase_margin_deg"] / req.phase_margin_min_deg, m["delay_margin_s"] / req.delay_margin_min_s,
                     m["disk_margin_alpha"] / req.disk_alpha_min]
        vals = [v if math.isfinite(v) else 0.0 for v in vals]
        return float(min(vals)) if vals else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The check as a JSON-ready dictionary.

        Returns
        -------
        dict
            The fields (``t_s``, ``mode_gain_dB``, ``mode1_phase_distance_deg``,
            ``closed_loop_stable``, ``rigid``, ``failed``) and ``ok``.
        """
        return {"t_s": self.t_s, "mode_gain_dB": self.mode_gain_dB,
                "mode1_phase_distance_deg": self.mode1_phase_distance_deg,
                "closed_loop_stable": self.closed_loop_stable, "rigid": self.rigid, "failed": list(self.failed),
                "ok": self.ok}


def check_slice(flex_slice: Any, rigid_slice: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig,
                vehicle: Any, rule: BendingFilterRule | None = None,
                req: MarginRequirements | None = None) -> FilterCheck:
    """The criterion of the module docstring at one slice (``cfg.bending_filter`` in the loop).

    Parameters
    ----------
    flex_slice, rigid_slice : launchctl.linear.linearize.LinearSlice
        The same time on the flexible path (slosh and bending states) and on the rigid one.
    law : str
        A registered law (``pid``, ``uir``, ...).
    g : numpy.ndarray (3, 4)
        The law's gains per loop at the slice time (``GainSchedule.at``).
    cfg : FlownLoopConfig
        Timing of the flown loop, with the filters to check in ``cfg.bending_filter``.
    vehicle : launchctl.vehicle.config.Vehicle
        The flexible vehicle (its mode table gives the nominal bending frequencies).
    rule : BendingFilterRule, optional
        The criterion's dispersion, bands and margins (default :class:`BendingFilterRule`).
    req : MarginRequirements, optional
        The rigid-body requirements (default :class:`MarginRequirements`).

    Returns
    -------
    FilterCheck
        Worst gain per mode (dB) and mode-1 phase distance (deg) per tilt channel, closed-loop
        stability over the dispersions, the rigid margins, and the failed criteria.
    """
    rule = rule or BendingFilterRule()
    req = req or MarginRequirements()
    t = float(flex_slice.data["t_s"])
    w = mode_frequencies(vehicle, t)
    fl = build_flown_loop(flex_slice, law, g, cfg)
    names = list(fl.state_names)
    failed: list[str] = []
    stable = True
    for sc in (1.0 - rule.dispersion, 1.0, 1.0 + rule.dispersion):
        a_cl = fl.a_closed
        for k in range(w.size):
            a_cl = _dispersed(a_cl, names, w, k, sc)
        if np.linalg.eigvals(a_cl).real.max() >= 0.0:
            stable = False
    if not stable:
        failed.append("closed loop unstable with the modes dispersed")
    gains: dict[str, list[float]] = {}
    phase: dict[str, float] = {}
    for ch, point, _ in TILT:
        L = fl.loop(point)
        A, B, C, D = (np.asarray(L.A), np.asarray(L.B), np.asarray(L.C), float(np.asarray(L.D)[0, 0]))
        gains[ch] = []
        dist = math.inf
        for k in range(w.size):
            worst = -math.inf
            for sc in (1.0 - rule.dispersion, 1.0, 1.0 + rule.dispersion):
                om = np.linspace((1 - rule.band) * sc * w[k], (1 + rule.band) * sc * w[k], rule.n_band)
                h = siso_frequency_response(_dispersed(A, names, w, k, sc), B, C, D, om)
                mag = np.abs(h)
                worst = max(worst, 20.0 * math.log10(max(float(mag.max()), 1e-300)))  # 0: no authority
                if k == 0:
                    up = np.nonzero(np.diff(np.sign(mag - 1.0)) != 0)[0]
                    for i in up:
                        ph = math.degrees(float(np.angle(h[i])))
                        dist = min(dist, abs(((ph + 180.0) + 180.0) % 360.0 - 180.0))
            gains[ch].append(worst)
            if k >= 1 and worst > -rule.gain_margin_dB:
                failed.append(f"{ch}: mode {k + 1} at {worst:+.1f} dB (gain-stabilized needs <= {-rule.gain_margin_dB:g})")
        phase[ch] = dist
        if dist < rule.phase_margin_deg:
            failed.append(f"{ch}: mode 1 phase {dist:.1f} deg from -180 (phase-stabilized needs >= "
                          f"{rule.phase_margin_deg:g})")
    sm = flown_slice_margins(rigid_slice, law, g, cfg, points=("xi_cmd", "zeta_cmd"), mimo=False, mode_study=False)
    rigid: dict[str, dict[str, float]] = {}
    for ch, point, _ in TILT:
        m = sm.siso[point]
        rigid[ch] = {"gain_margin_lower_dB": float(m.gain_margin_lower_dB),
                     "gain_margin_upper_dB": float(m.gain_margin_upper_dB),
                     "phase_margin_deg": float(m.phase_margin_deg), "delay_margin_s": float(m.delay_margin_s),
                     "disk_margin_alpha": float(m.disk_margin_alpha)}
        c = req.check(m)
        c.pop("nyquist_consistent", None)
        failed += [f"{ch}: rigid {k}" for k, v in c.items() if not v]
    return FilterCheck(t, gains, phase, stable, rigid, failed)


def _filter_from(times: list[float], params: list[tuple[float, float]], vehicle: Any,
                 rule: BendingFilterRule, meta: dict[str, Any]) -> BendingFilter:
    secs = np.array([_sections(mode_frequencies(vehicle, t), a, z, rule) for t, (a, z) in zip(times, params,
                                                                                                strict=True)])
    return BendingFilter(np.array(times), secs, meta)


def design_bending_filters(flex_path: Any, rigid_path: Any, schedule: Any, law: str, vehicle: Any, *,
                           rule: BendingFilterRule | None = None, req: MarginRequirements | None = None,
                           cfg: FlownLoopConfig | None = None) -> tuple[BendingFilter, list[dict[str, Any]]]:
    """Design the bending filters of ``law``'s schedule (module docstring).

    Parameters
    ----------
    flex_path, rigid_path : launchctl.linear.linearize.LinearPath
        The flexible and the rigid linear paths, with the same slice times.
    schedule : launchctl.flight.control.GainSchedule
        The law's gain schedule (taken at each slice time).
    law : str
        The law's registered name.
    vehicle : launchctl.vehicle.config.Vehicle
        The flexible vehicle (its mode table gives the filter frequencies).
    rule : BendingFilterRule, optional
        Filter family, criterion and design sampling (default :class:`BendingFilterRule`).
    req : MarginRequirements, optional
        The rigid-body requirements (default :class:`MarginRequirements`).
    cfg : FlownLoopConfig, optional
        Timing of the flown loop (default :meth:`FlownLoopConfig.from_vehicle`); its
        ``bending_filter`` is replaced by each candidate.

    Returns
    -------
    (BendingFilter, rows)
        The schedule, and per design slice the chosen candidate with its check
        (``t_s``, ``lowpass_ratio``, ``lowpass_zeta``, ``check``: :meth:`FilterCheck.to_dict`).

    Raises
    ------
    ConfigError
        When the two paths have different slices or slice times.
    """
    rule = rule or BendingFilterRule()
    req = req or MarginRequirements()
    base = cfg or FlownLoopConfig.from_vehicle(vehicle)
    if len(flex_path.slices) != len(rigid_path.slices):
        raise ConfigError("the flexible and the rigid paths must have the same slices")
    n = len(flex_path.slices)
    idx = sorted(set(list(range(0, n, rule.design_every)) + [n - 1]))
    chosen = {i: _design_at(flex_path, rigid_path, i, schedule, law, vehicle, rule, req, base) for i in idx}
    # one refinement: a slice between design slices that fails the interpolated filter is
    # designed on its own
    bf = _filter_from([chosen[i]["t_s"] for i in idx], [chosen[i]["params"] for i in idx], vehicle, rule, {})
    for i in range(n):
        if i in chosen:
            continue
        fs, rs = flex_path.slices[i], rigid_path.slices[i]
        t = float(fs.data["t_s"])
        if not check_slice(fs, rs, law, schedule.at(t), replace(base, bending_filter=bf), vehicle, rule, req).ok:
            chosen[i] = _design_at(flex_path, rigid_path, i, schedule, law, vehicle, rule, req, base)
    order = sorted(chosen)
    meta = {"law": law, "rule": {k: getattr(rule, k) for k in ("notch_zeta_zero", "notch_zeta_pole", "dispersion",
                                                             "band", "gain_margin_dB", "phase_margin_deg")},
            **vehicle.hashes(), "design_slices_t_s": [chosen[i]["t_s"] for i in order]}
    rows = [{"t_s": chosen[i]["t_s"], "lowpass_ratio": chosen[i]["params"][0], "lowpass_zeta": chosen[i]["params"][1],
             "check": chosen[i]["check"].to_dict()} for i in order]
    return _filter_from([chosen[i]["t_s"] for i in order], [chosen[i]["params"] for i in order], vehicle, rule,
                        meta), rows


def _design_at(flex_path: Any, rigid_path: Any, i: int, schedule: Any, law: str, vehicle: Any,
               rule: BendingFilterRule, req: MarginRequirements, base: FlownLoopConfig) -> dict[str, Any]:
    """The best candidate of the rule's family at slice ``i`` (module docstring)."""
    fs, rs = flex_path.slices[i], rigid_path.slices[i]
    t = float(fs.data["t_s"])
    if abs(float(rs.data["t_s"]) - t) > 1e-6:
        raise ConfigError(f"slice {i}: the flexible and rigid paths differ in time ({t:g}, {rs.data['t_s']:g} s)")
    g = schedule.at(t)
    best = None
    for a, z in rule.candidates():
        bf = _filter_from([t], [(a, z)], vehicle, rule, {})
        chk = check_slice(fs, rs, law, g, replace(base, bending_filter=bf), vehicle, rule, req)
        key = (len(chk.failed), -chk.score(req))
        if best is None or key < best[0]:
            best = (key, (a, z), chk)
    assert best is not None
    return {"t_s": t, "params": best[1], "check": best[2]}


def check_bending_filters(flex_path: Any, rigid_path: Any, schedule: Any, law: str, vehicle: Any,
                          bending_filter: BendingFilter | None, *, rule: BendingFilterRule | None = None,
                          req: MarginRequirements | None = None,
                          cfg: FlownLoopConfig | None = None) -> list[FilterCheck]:
    """:func:`check_slice` at every slice with ``bending_filter`` (None: no filter).

    Parameters
    ----------
    flex_path, rigid_path : launchctl.linear.linearize.LinearPath
        The flexible and the rigid linear paths, slice by slice at the same times.
    schedule : launchctl.flight.control.GainSchedule
        The law's gain schedule.
    law : str
        The law's registered name.
    vehicle : launchctl.vehicle.config.Vehicle
        The flexible vehicle.
    bending_filter : BendingFilter or None
        The filters to check; None checks the loop without filters.
    rule : BendingFilterRule, optional
        The criterion (default :class:`BendingFilterRule`).
    req : MarginRequirements, optional
        The rigid-body requirements (default :class:`MarginRequirements`).
    cfg : FlownLoopConfig, optional
        Timing of the flown loop (default :meth:`FlownLoopConfig.from_vehicle`).

    Returns
    -------
    list of FilterCheck
        One per slice, in order.
    """
    base = replace(cfg or FlownLoopConfig.from_vehicle(vehicle), bending_filter=bending_filter)
    return [check_slice(fs, rs, law, schedule.at(float(fs.data["t_s"])), base, vehicle, rule, req)
            for fs, rs in zip(flex_path.slices, rigid_path.slices, strict=True)]



def structural_report(rigid_path: Any, vehicle: Any, schedule: Any, *, bending_filter: BendingFilter | None = None,
                      program: Any = None, rule: BendingFilterRule | None = None,
                      req: MarginRequirements | None = None) -> dict[str, Any]:
    """The bending and slosh page of the margin report for one law (a workflow: it
    linearizes and checks, :mod:`launchctl.outputs.margin_report` draws).

    The vehicle's ``[slosh]`` and ``[flex]`` are switched on, the flexible vehicle is
    linearized at the rigid path's slice times, and :func:`check_slice` runs at every slice
    without and with ``bending_filter``; the loop at the nozzle command ``zeta_cmd`` at
    max q is evaluated densely for the Bode figure.

    Parameters
    ----------
    rigid_path : launchctl.linear.linearize.LinearPath
        The rigid linear path (its slice times are linearized again on the flexible vehicle).
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (its slosh and flex switched on here).
    schedule : launchctl.flight.control.GainSchedule
        The law's gain schedule (its ``law`` names the law).
    bending_filter : BendingFilter, optional
        The filters to check besides the unfiltered loop (default: none).
    program : launchctl.flight.guidance.GravityTurn, optional
        The guidance program of the linearization (default: the built-in one).
    rule, req
        As in :func:`check_bending_filters`.

    Returns
    -------
    dict
        ``law``, ``filter`` (its dict or None), ``rows`` (per slice: the unfiltered and
        filtered checks' dicts, and ``modes_rad_s``: the bending frequencies, rad/s),
        ``n_pass`` (None without a filter), ``n_pass_unfiltered``, ``bode`` (``t_s``,
        ``omega_rad_s``, ``no_filter`` and ``filter`` complex arrays), ``criterion``
        (the rule's ``dispersion``, ``gain_margin_dB``, ``phase_margin_deg``, ``band``).
    """
    from launchctl.linear.linearize import linearize_path
    from launchctl.vehicle.config import replace as vreplace

    rule = rule or BendingFilterRule()
    req = req or MarginRequirements()
    vf = vreplace(vehicle, slosh=vreplace(vehicle.slosh, enabled=True), flex=vreplace(vehicle.flex, enabled=True))
    fp = linearize_path(vf, times=[float(s.data["t_s"]) for s in rigid_path.slices], program=program)
    law = schedule.law
    none = check_bending_filters(fp, rigid_path, schedule, law, vf, None, rule=rule, req=req)
    with_f = (check_bending_filters(fp, rigid_path, schedule, law, vf, bending_filter, rule=rule, req=req)
              if bending_filter is not None else None)
    i = int(np.argmax([float(s.data["dynamic_pressure_Pa"]) for s in fp.slices]))
    sl = fp.slices[i]
    t = float(sl.data["t_s"])
    om = np.logspace(-1, 2.5, 2000)
    base = FlownLoopConfig.from_vehicle(vf)
    bode: dict[str, Any] = {"t_s": t, "omega_rad_s": om}
    for name, bf in (("no_filter", None), ("filter", bending_filter)):
        if name == "filter" and bf is None:
            continue
        L = build_flown_loop(sl, law, schedule.at(t), replace(base, bending_filter=bf)).loop("zeta_cmd")
        bode[name] = siso_frequency_response(np.asarray(L.A), np.asarray(L.B), np.asarray(L.C),
                                             float(np.asarray(L.D)[0, 0]), om)
    rows = [{"t_s": c.t_s, "unfiltered": c.to_dict(), "filtered": w.to_dict() if w is not None else None,
             "modes_rad_s": mode_frequencies(vf, c.t_s).tolist()}
            for c, w in zip(none, with_f if with_f is not None else [None] * len(none), strict=True)]
    return {"law": law, "filter": bending_filter.to_dict() if bending_filter is not None else None,
            "rows": rows, "n_pass_unfiltered": int(sum(c.ok for c in none)),
            "n_pass": int(sum(c.ok for c in with_f)) if with_f is not None else None,
            "bode": bode, "criterion": {"dispersion": rule.dispersion, "gain_margin_dB": rule.gain_margin_dB,
                                        "phase_margin_deg": rule.phase_margin_deg, "band": rule.band}}
