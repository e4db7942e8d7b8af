"""Nonlinear verification: the scheduled laws flown on noisy sensing, checked against
documented requirements, beside the same run on truth feedback; and the linear
prediction of a reference step against the nonlinear response.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule, load_gains, make_controller
from launchctl.flight.flight_computer import EstimatingFlightComputer
from launchctl.flight.guidance import BurnoutTarget, GravityTurn, default_program
from launchctl.flight.metrics import flight_metrics
from launchctl.flight.sim import SimResult, simulate
from launchctl.laws import get_law
from launchctl.vehicle.config import Vehicle, check_number, load_vehicle

DATA = Path(__file__).resolve().parents[1] / "data"


def default_schedule(law: str) -> GainSchedule:
    """The shipped designed schedule of ``law`` (``lvctl design`` output on the built-in
    vehicle; the tests re-run the design and check the shipped file against it).

    Parameters
    ----------
    law : str
        A registered control law.

    Returns
    -------
    GainSchedule
        The schedule read from ``data/gains_<law>_default.json``.

    Raises
    ------
    ConfigError
        For an unknown law, or a law without a shipped schedule.
    """
    get_law(law)  # a ConfigError naming the registered laws
    f = DATA / f"gains_{law}_default.json"
    if not f.is_file():
        raise ConfigError(f"the {law} law has no shipped gain schedule: give it one (--gains, schedule=...)")
    return load_gains(f)


@dataclass(frozen=True)
class VerificationRequirements:
    """Requirements of a nonlinear verification run (angles deg, lengths m, pressures Pa).

    * attitude error (reference minus true Euler angles, after the pitch-over
      transient): max <= 0.5 deg and RMS <= 0.1 deg per angle (issue 3 / paper: the
      reference and the response cannot be told apart on a plot);
    * alpha <= 2 deg while the dynamic pressure is above 1 kPa (paper: alpha peaks
      near 1.5 deg only where the air is too thin to matter);
    * q*alpha <= 25,000 Pa deg over the flight: a structural load indicator, well
      below the 100-170 kPa deg envelopes of large launchers, set low because this
      vehicle's design point is a zero-alpha turn;
    * lift <= 5 kN while q > 1 kPa (paper);
    * no nozzle at its limit, and the largest nozzle angle <= 80 % of the limit;
    * out-of-plane drift |X| <= 0.3 m over the flight (paper: under 30 cm);
    * burnout within 1 km of the target altitude and 0.2 deg of its flight-path angle
      (the targeting tolerance). The shipped program closes the loop on the burnout
      state (the terminal guidance of :mod:`launchctl.core.fcs`, from the dynamic
      pressure falling below 8 kPa after max q): thrust, flow, mass and drag dispersions
      and a constant attitude error no longer move the burnout by kilometres (without it
      a 1 % thrust error gave 4.2 km and 0.31 deg). A program without the terminal
      guidance can miss this by 10 km under the dispersions.
    """

    max_angle_error_deg: float = 0.5
    rms_angle_error_deg: float = 0.1
    max_alpha_deg: float = 2.0
    max_qalpha_Pa_deg: float = 25_000.0
    max_lift_N: float = 5_000.0
    max_nozzle_fraction: float = 0.8
    max_abs_x_m: float = 0.3
    burnout_altitude_tol_m: float = 1_000.0
    burnout_fpa_tol_deg: float = 0.2

    @classmethod
    def from_dict(cls, d: Any) -> VerificationRequirements:
        """Validated construction from plain data (unknown keys: ConfigError).

        Parameters
        ----------
        d : dict
            Field name to value (positive numbers, in the units of the names); missing
            fields take the defaults (the nominal set).

        Returns
        -------
        VerificationRequirements
            The requirement set.

        Raises
        ------
        ConfigError
            When ``d`` is not a dict, has an unknown key, or a value that is not > 0.
        """
        if not isinstance(d, dict):
            raise ConfigError("verification requirements must be a table")
        known = set(cls.__dataclass_fields__)
        for k in d:
            if k not in known:
                raise ConfigError(f"verification.{k} is not a known key (known: {', '.join(sorted(known))})")
        return cls(**{k: check_number(f"verification.{k}", v, "pos") for k, v in d.items()})

    @classmethod
    def dispersed(cls) -> VerificationRequirements:
        """The requirement set of dispersed (Monte Carlo) flights with winds.

        The default set above is the paper's still-air result; in the wind environment
        of the dispersion table (steady winds to 30 m/s 3-sigma, shear, gusts,
        turbulence) the loads and the drift are set by the wind, not by the control:

        * attitude error max <= 2 deg, RMS <= 0.5 deg (gust and turbulence transients);
        * alpha <= 10 deg while q > 1 kPa (at low speed a few m/s of ground wind is
          several degrees; q*alpha below bounds the load);
        * q*alpha <= 150,000 Pa deg (the 3,000-5,000 psf deg class of structural
          envelopes of large launchers, 144-240 kPa deg, at its lower end);
        * lift (normal force) <= 150 kN while q > 1 kPa;
        * nozzles never at their limit and <= 80 % of it;
        * out-of-plane drift |X| <= 1 km (the upper stage's guidance takes it out);
        * burnout within 1 km / 0.2 deg of the target (as the default set: the terminal
          guidance closes the loop on it; the design issue's floor for 99 % of runs).

        Returns
        -------
        VerificationRequirements
            The dispersed set.
        """
        return cls(max_angle_error_deg=2.0, rms_angle_error_deg=0.5, max_alpha_deg=10.0,
                   max_qalpha_Pa_deg=150_000.0, max_lift_N=150_000.0, max_nozzle_fraction=0.8,
                   max_abs_x_m=1000.0, burnout_altitude_tol_m=1_000.0, burnout_fpa_tol_deg=0.2)

    def __post_init__(self) -> None:
        for f in self.__dataclass_fields__:
            check_number(f"verification.{f}", getattr(self, f), "pos")
        if self.max_nozzle_fraction > 1:
            raise ConfigError(f"verification.max_nozzle_fraction must be <= 1, got {self.max_nozzle_fraction}")

    def check(self, m: dict[str, Any], target: BurnoutTarget, max_deflection_rad: float) -> dict[str, bool]:
        """Pass (True) or fail of each requirement for the metrics ``m`` of a flight.

        A metric that is missing, None (a diverged run's non-finite value), NaN or not a
        number fails its requirement; it never raises.

        Parameters
        ----------
        m : dict
            Flight metrics (:func:`launchctl.flight.metrics.flight_metrics`, per-angle
            attitude errors included).
        target : BurnoutTarget
            The burnout altitude (m) and flight-path angle (deg) aimed at.
        max_deflection_rad : float
            The nozzle deflection limit, rad.

        Returns
        -------
        dict of str to bool
            ``attitude_error_max``, ``attitude_error_rms``, ``alpha``, ``qalpha``, ``lift``,
            ``nozzle_saturation``, ``out_of_plane``, ``burnout_target``, ``completed`` and
            ``aero_table_covers_flight``.
        """
        ang = ("psi", "theta", "phi")

        def le(key: str, limit: float) -> bool:
            v = _metric(m, key)
            return v is not None and v <= limit

        def near(key: str, target_value: float, tol: float) -> bool:
            v = _metric(m, key)
            return v is not None and abs(v - target_value) <= tol

        return {
            "attitude_error_max": all(le(f"max_angle_error_{a}_deg", self.max_angle_error_deg) for a in ang),
            "attitude_error_rms": all(le(f"rms_angle_error_{a}_deg", self.rms_angle_error_deg) for a in ang),
            "alpha": le("max_alpha_deg", self.max_alpha_deg),
            "qalpha": le("max_qalpha_Pa_deg", self.max_qalpha_Pa_deg),
            "lift": le("max_lift_N", self.max_lift_N),
            "nozzle_saturation": _metric(m, "saturation_fraction") == 0.0
            and le("max_nozzle_angle_deg", self.max_nozzle_fraction * math.degrees(max_deflection_rad)),
            "out_of_plane": le("max_abs_x_m", self.max_abs_x_m),
            "burnout_target": near("burnout_altitude_m", target.altitude_m, self.burnout_altitude_tol_m)
            and near("burnout_flight_path_angle_deg", target.flight_path_angle_deg, self.burnout_fpa_tol_deg),
            "completed": isinstance(m.get("success"), bool | np.bool_) and bool(m.get("success")),
            "aero_table_covers_flight": aero_table_covers(m),
        }


#: Tolerance of :func:`aero_table_covers` on Mach (a flight starting at rest is at Mach 0 exactly).
AERO_MACH_TOL = 1e-9


def aero_table_covers(m: Any) -> bool:
    """The requirement ``aero_table_covers_flight``: the flight's Mach range (metrics
    ``min_mach``, ``max_mach``) lies within the aerodynamic table's (``aero_table_mach_min``,
    ``aero_table_mach_max``). Outside it the model holds the table's end values, so the
    flight's aerodynamics there are not data (the result carries an ``aero_extrapolated``
    event, :func:`launchctl.flight.sim.aero_extrapolation`). A missing metric fails.

    Parameters
    ----------
    m : dict
        Flight metrics (or a campaign run's stored metrics).

    Returns
    -------
    bool
        Whether the flight's Mach range is inside the table's (to :data:`AERO_MACH_TOL`).
    """
    lo, hi, tlo, thi = (_metric(m, k) for k in ("min_mach", "max_mach", "aero_table_mach_min", "aero_table_mach_max"))
    if lo is None or hi is None or tlo is None or thi is None:
        return False
    return lo >= tlo - AERO_MACH_TOL and hi <= thi + AERO_MACH_TOL


# ------------------------------------------------------------------ verdict rows
class RequirementRow(NamedTuple):
    """One requirement of a verdict, as the terminal prints it.

    ``value`` and ``limit`` are in ``unit`` (display units: lift in kN, q*alpha in
    kPa deg); the requirement is ``value <relation> limit``. ``value`` is None when the
    metric is missing (a run that stopped before it could be measured), a string for a
    status. ``where`` says where the value was found (a time, a break point, a run).
    """

    name: str
    value: float | str | None
    limit: float | str
    unit: str
    passed: bool
    relation: str = "<="
    where: str = ""


_NEGATION = {"<=": ">", ">=": "<", "==": "!=", "<": ">=", ">": "<="}


def _fmt_value(v: Any, digits: int = 3) -> str:
    """A value of a verdict line: three significant figures (:func:`launchctl.tables.sig`),
    ``n/a`` for a missing one, a status string as it is."""
    from launchctl.tables import sig

    return sig(v, digits)


def format_row(row: RequirementRow, applied: str) -> str:
    """``FAIL alpha: 12.0 deg > 10 deg (dispersed set)`` (``applied``: the set's label in the
    parenthesis); a passing row reads ``ok alpha: 1.08 deg <= 2 deg (nominal set)``.

    The value has three significant figures and the limit is shown as written (``10``,
    ``0.001``); both get more figures when three would make a value look equal to its
    limit (``FAIL phase_margin: 59.996 deg < 60 deg``, not ``60.0 deg < 60 deg``:
    :func:`launchctl.tables.pair`).

    Parameters
    ----------
    row : RequirementRow
        The requirement row.
    applied : str
        The label of the requirement set, shown in the parenthesis.

    Returns
    -------
    str
        One line; a failing row shows the negated relation (a status value reads
        ``value, required limit``).
    """
    from launchctl.tables import pair

    unit = f" {row.unit}" if row.unit else ""
    rel = row.relation if row.passed else _NEGATION.get(row.relation, "vs")
    where = f" {row.where}" if row.where else ""
    head = "ok" if row.passed else "FAIL"
    if isinstance(row.value, str) or isinstance(row.limit, str):
        return f"{head} {row.name}: {_fmt_value(row.value)}, required {_fmt_value(row.limit)}{where} ({applied})"
    value, limit = pair(row.value, row.limit)
    return f"{head} {row.name}: {value}{unit} {rel} {limit}{unit}{where} ({applied})"


#: The columns of :func:`run_table`: summary key, readable name, unit, scale from the key's
#: SI unit, significant figures (the burnout columns carry what their tolerance needs:
#: 10 m of altitude, 0.01 deg of flight-path angle).
RUN_TABLE_COLUMNS: tuple[tuple[str, str, str, float, int], ...] = (
    ("max_angle_error_deg", "max angle error", "deg", 1.0, 3),
    ("rms_angle_error_deg", "rms angle error", "deg", 1.0, 3),
    ("max_alpha_deg", "max alpha", "deg", 1.0, 3),
    ("max_qalpha_Pa_deg", "max q*alpha", "kPa deg", 1e-3, 3),
    ("max_lift_N", "max lift", "kN", 1e-3, 3),
    ("max_nozzle_angle_deg", "max nozzle", "deg", 1.0, 3),
    ("max_abs_x_m", "max |X|", "m", 1.0, 3),
    ("burnout_altitude_m", "burnout altitude", "km", 1e-3, 5),
    ("burnout_flight_path_angle_deg", "burnout FPA", "deg", 1.0, 4),
    ("error_index", "error index", "", 1.0, 3),
    ("wall_s", "wall", "s", 1.0, 3),
)


def run_table(runs: list[VerificationRun]) -> str:
    """The terminal table of ``lvctl verify``: one row per run (law/feedback), the metrics
    with their units (lift in kN and q*alpha in kPa deg, as the requirement lines), the
    verdict last; under an estimated run, the estimation errors.

    Parameters
    ----------
    runs : list of VerificationRun
        The runs, one row each, in order.

    Returns
    -------
    str
        The rendered table (columns :data:`RUN_TABLE_COLUMNS`).
    """
    from launchctl.tables import Column, Table, sig

    t = Table([Column("run"), *(Column(name, unit, digits) for _, name, unit, _, digits in RUN_TABLE_COLUMNS),
               Column("verdict")])
    for r in runs:
        s = r.summary()
        cells: list[Any] = [f"{r.law}/{r.feedback}"]
        for k, _, _, scale, _ in RUN_TABLE_COLUMNS:
            v = s.get(k)
            cells.append(v * scale if isinstance(v, int | float) and not isinstance(v, bool) else None)
        cells.append("PASS" if r.all_pass else "FAIL: " + ",".join(k for k, v in r.passes.items() if not v))
        t.add_row(cells)
        if "estimator" in s:
            e = s["estimator"]
            t.add_line(f"estimation error RMS [deg]: psi {sig(e['rms_error_psi_deg'])}, theta "
                       f"{sig(e['rms_error_theta_deg'])}, phi {sig(e['rms_error_phi_deg'])}")
    return t.render()


def requirement_set_name(req: VerificationRequirements) -> str:
    """``nominal`` (the default, still-air set), ``dispersed`` (:meth:`VerificationRequirements.dispersed`,
    the Monte Carlo's) or ``custom`` (any other values).

    Parameters
    ----------
    req : VerificationRequirements
        The requirement set.

    Returns
    -------
    str
        ``nominal``, ``dispersed`` or ``custom``.
    """
    if req == VerificationRequirements():
        return "nominal"
    if req == VerificationRequirements.dispersed():
        return "dispersed"
    return "custom"


def describe_requirements(req: VerificationRequirements, max_deflection_rad: float | None = None,
                          target: BurnoutTarget | None = None) -> str:
    """One line: the set's name and its limits.

    Parameters
    ----------
    req : VerificationRequirements
        The requirement set.
    max_deflection_rad : float, optional
        The nozzle deflection limit, rad; when given the nozzle limit is also shown in deg.
    target : BurnoutTarget, optional
        The burnout target (default :class:`BurnoutTarget`).

    Returns
    -------
    str
        ``requirement set: <name> (...)`` with every limit in display units.
    """
    tgt = target or BurnoutTarget()
    noz = (f"{100 * req.max_nozzle_fraction:g} % of the limit"
           + (f" ({req.max_nozzle_fraction * math.degrees(max_deflection_rad):.3g} deg)"
              if max_deflection_rad is not None else ""))
    return (f"requirement set: {requirement_set_name(req)} (attitude error <= {req.max_angle_error_deg:g} deg max, "
            f"<= {req.rms_angle_error_deg:g} deg RMS; alpha <= {req.max_alpha_deg:g} deg; q*alpha <= "
            f"{req.max_qalpha_Pa_deg / 1e3:g} kPa deg; lift <= {req.max_lift_N / 1e3:g} kN; nozzle <= {noz}; "
            f"|X| <= {req.max_abs_x_m:g} m; burnout {tgt.altitude_m / 1e3:g} +- {req.burnout_altitude_tol_m / 1e3:g} km, "
            f"{tgt.flight_path_angle_deg:g} +- {req.burnout_fpa_tol_deg:g} deg)")


def _metric(m: Any, k: str) -> float | None:
    v = m.get(k)
    if v is None or isinstance(v, bool):
        return None
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def requirement_rows(metrics: Any, requirements: VerificationRequirements, max_deflection_rad: float, *,
                     passes: Any = None, target: BurnoutTarget | None = None) -> list[RequirementRow]:
    """The rows (name, value, limit, unit, passed, ...) of a verification verdict.

    One row per key of :meth:`VerificationRequirements.check`, in its order, compared as
    the check compares (in SI; the row shows lift in kN and q*alpha in kPa deg);
    ``burnout_target`` gives two rows (altitude and flight-path angle error) and
    ``nozzle_saturation`` a second one when a nozzle sat at its limit. A missing metric
    fails its row.

    Parameters
    ----------
    metrics : dict
        A :func:`launchctl.flight.metrics.flight_metrics` dict or a campaign run's stored
        metrics (the aggregate keys ``max_angle_error_deg`` etc.).
    requirements : VerificationRequirements
        The requirement set.
    max_deflection_rad : float
        The nozzle deflection limit, rad.
    passes : dict of str to bool, optional
        The check's own dict; when given, it overrides ``passed`` of a requirement it fails
        whose rows all pass (the check is authoritative), so that the rows never say less
        than the verdict. A store made before ``aero_table_covers_flight`` (no such key)
        gets no aero rows.
    target : BurnoutTarget, optional
        The burnout target (default :class:`BurnoutTarget`).

    Returns
    -------
    list of RequirementRow
        The rows, in the check's order, then ``completed`` and the aero-table rows.
    """
    req = requirements
    tgt = target or BurnoutTarget()

    def le(name: str, key: str, lim: float, unit: str, scale: float = 1.0) -> RequirementRow:
        v = _metric(metrics, key)
        return RequirementRow(name, None if v is None else v * scale, lim * scale, unit, v is not None and v <= lim)

    rows = [le("attitude_error_max", "max_angle_error_deg", req.max_angle_error_deg, "deg"),
            le("attitude_error_rms", "rms_angle_error_deg", req.rms_angle_error_deg, "deg"),
            le("alpha", "max_alpha_deg", req.max_alpha_deg, "deg"),
            le("qalpha", "max_qalpha_Pa_deg", req.max_qalpha_Pa_deg, "kPa deg", 1e-3),
            le("lift", "max_lift_N", req.max_lift_N, "kN", 1e-3),
            le("nozzle_saturation", "max_nozzle_angle_deg", req.max_nozzle_fraction * math.degrees(max_deflection_rad),
               "deg")]
    sat = _metric(metrics, "saturation_fraction")
    if sat is None or sat > 0:
        rows.append(RequirementRow("nozzle_saturation (time at the limit)", None if sat is None else 100 * sat, 0.0,
                                   "% of the flight", False))
    rows.append(le("out_of_plane", "max_abs_x_m", req.max_abs_x_m, "m"))
    alt = _metric(metrics, "burnout_altitude_m")
    fpa = _metric(metrics, "burnout_flight_path_angle_deg")
    da = None if alt is None else abs(alt - tgt.altitude_m)
    dg = None if fpa is None else abs(fpa - tgt.flight_path_angle_deg)
    rows.append(RequirementRow("burnout_target (altitude error)", None if da is None else da / 1e3,
                               req.burnout_altitude_tol_m / 1e3, "km", da is not None and da <= req.burnout_altitude_tol_m,
                               where="" if alt is None else f"(burnout at {alt / 1e3:.3f} km, target "
                                                            f"{tgt.altitude_m / 1e3:g} km)"))
    rows.append(RequirementRow("burnout_target (flight-path angle error)", dg, req.burnout_fpa_tol_deg, "deg",
                               dg is not None and dg <= req.burnout_fpa_tol_deg,
                               where="" if fpa is None else f"(burnout at {fpa:.3f} deg, target "
                                                            f"{tgt.flight_path_angle_deg:g} deg)"))
    status = metrics.get("status")
    done = bool(metrics["success"]) if "success" in metrics else status == "done"
    rows.append(RequirementRow("completed", "done" if done else f"status {status}", "done (burnout reached)", "",
                               done, "=="))
    if passes is None or "aero_table_covers_flight" in passes:  # (not in the stores made before it)
        rows += aero_rows(metrics)
    if passes is not None:
        for key, ok in dict(passes).items():
            mine = [i for i, r in enumerate(rows) if r.name.split(" (")[0] == key]
            if not ok and mine and all(rows[i].passed for i in mine):
                rows[mine[0]] = rows[mine[0]]._replace(passed=False)
    return rows


def aero_rows(metrics: Any) -> list[RequirementRow]:
    """The rows of ``aero_table_covers_flight``: the flight's largest Mach against the
    table's last one, and (only when it fails) its smallest against the table's first.

    Parameters
    ----------
    metrics : dict
        Flight metrics (``min_mach``, ``max_mach``, ``aero_table_mach_min``,
        ``aero_table_mach_max``).

    Returns
    -------
    list of RequirementRow
        One or two rows (Mach is dimensionless: no unit).
    """
    lo, hi, tlo, thi = (_metric(metrics, k) for k in ("min_mach", "max_mach", "aero_table_mach_min",
                                                      "aero_table_mach_max"))
    span = "" if tlo is None or thi is None else f"(the aero table spans Mach {tlo:g} to {thi:g}; its end values are " \
                                                  "held outside)"
    rows = [RequirementRow("aero_table_covers_flight (largest Mach)", hi, "n/a" if thi is None else thi, "",
                           hi is not None and thi is not None and hi <= thi + AERO_MACH_TOL, "<=", span)]
    if not (lo is not None and tlo is not None and lo >= tlo - AERO_MACH_TOL):
        rows.append(RequirementRow("aero_table_covers_flight (smallest Mach)", lo, "n/a" if tlo is None else tlo, "",
                                   False, ">=", span))
    return rows


def target_rows(target: BurnoutTarget, achieved: dict[str, float]) -> list[RequirementRow]:
    """The burnout state reached by a targeted program against its target and tolerances.

    Parameters
    ----------
    target : BurnoutTarget
        The target and its tolerances (``altitude_tol_m``, ``fpa_tol_deg``).
    achieved : dict of str to float
        The burnout state reached: ``altitude_m`` and ``flight_path_angle_deg`` (a missing
        or non-finite value fails its row).

    Returns
    -------
    list of RequirementRow
        The altitude error (km) and the flight-path angle error (deg) rows.
    """
    alt = _metric(achieved, "altitude_m")
    fpa = _metric(achieved, "flight_path_angle_deg")
    rows = []
    if alt is None:
        rows.append(RequirementRow("burnout altitude error", None, target.altitude_tol_m / 1e3, "km", False))
    else:
        da = abs(alt - target.altitude_m)
        rows.append(RequirementRow("burnout altitude error", da / 1e3, target.altitude_tol_m / 1e3, "km",
                                   da <= target.altitude_tol_m,
                                   where=f"(reached {alt / 1e3:.3f} km, target {target.altitude_m / 1e3:g} km)"))
    if fpa is None:
        rows.append(RequirementRow("burnout flight-path angle error", None, target.fpa_tol_deg, "deg", False))
    else:
        dg = abs(fpa - target.flight_path_angle_deg)
        rows.append(RequirementRow("burnout flight-path angle error", dg, target.fpa_tol_deg, "deg",
                                   dg <= target.fpa_tol_deg,
                                   where=f"(reached {fpa:.3f} deg, target {target.flight_path_angle_deg:g} deg)"))
    return rows


def failed_rows(rows: list[RequirementRow]) -> list[RequirementRow]:
    """The rows that fail.

    Parameters
    ----------
    rows : list of RequirementRow
        Verdict rows.

    Returns
    -------
    list of RequirementRow
        Those with ``passed`` False, in order.
    """
    return [r for r in rows if not r.passed]


# margins: requirement key of MarginRequirements.check -> (LoopMargins attribute, unit, limit attribute)
MARGIN_CHECKS = {"gain_margin_lower": ("gain_margin_lower_dB", "dB", "gain_margin_min_dB"),
                 "gain_margin_upper": ("gain_margin_upper_dB", "dB", "gain_margin_min_dB"),
                 "phase_margin": ("phase_margin_deg", "deg", "phase_margin_min_deg"),
                 "delay_margin": ("delay_margin_s", "s", "delay_margin_min_s"),
                 "disk_margin": ("disk_margin_alpha", "", "disk_alpha_min")}


def margin_set_label(requirements: Any, path: str | Path | None = None) -> str:
    """The label of a margin requirement set: ``requirements file F``, ``default margin
    requirements`` or ``custom margin requirements``.

    Parameters
    ----------
    requirements : MarginRequirements
        The margin requirement set.
    path : str or Path, optional
        The file it was read from, if any (then the label names it).

    Returns
    -------
    str
        The label.
    """
    from launchctl.design.requirements import MarginRequirements

    if path is not None:
        return f"requirements file {path}"
    return "default margin requirements" if requirements == MarginRequirements() else "custom margin requirements"


def flown_margin_rows(fa: Any) -> list[RequirementRow]:
    """The FAILED rows of a flown-loop analysis (:class:`launchctl.design.flown.FlownAnalysis`):
    per break point and requirement, the worst value over the failing slices (with where and
    how many), and per tilt channel analysed with its guidance point, the bandwidth
    separation when it is not met. Empty when every requirement is met.

    Parameters
    ----------
    fa : launchctl.design.flown.FlownAnalysis
        The flown-loop analysis.

    Returns
    -------
    list of RequirementRow
        The failing rows (margins in dB, deg, s or dimensionless), each with where it is.
    """
    req = fa.requirements
    rows: list[RequirementRow] = []
    for p in fa.points:
        worst: dict[str, list[Any]] = {}  # key -> [value, t_s, n_failing_slices]
        for i, sl in enumerate(fa.slices):
            for k, ok in fa.check(i, p).items():
                if ok:
                    continue
                v = None
                if k in MARGIN_CHECKS:
                    x = float(getattr(sl.siso[p], MARGIN_CHECKS[k][0]))
                    v = x if math.isfinite(x) else None
                w = worst.get(k)
                if w is None:
                    worst[k] = [v, sl.t_s, 1]
                else:
                    w[2] += 1
                    if w[0] is not None and (v is None or v < w[0]):  # None (unstable) is the worst
                        w[0], w[1] = v, sl.t_s
        for k, (v, t, n) in worst.items():
            where = f"at t = {t:.1f} s" + (f" (worst of {n} failing slices)" if n > 1 else "")
            if k in MARGIN_CHECKS:
                _, unit, lattr = MARGIN_CHECKS[k]
                lim = float(getattr(req, lattr))
                if v is None:
                    rows.append(RequirementRow(f"{k} at {p}", "closed loop unstable", f">= {lim:g} {unit}".rstrip(),
                                               "", False, ">=", where))
                else:
                    rows.append(RequirementRow(f"{k} at {p}", v, lim, unit, False, ">=", where))
            elif k == "closed_loop_stable":
                rows.append(RequirementRow(f"{k} at {p}", "unstable", "stable", "", False, "==", where))
            else:
                rows.append(RequirementRow(f"{k} at {p}", "not confirmed", "confirmed", "", False, "==", where))
    sep = fa.separation()
    for ch, d in sep["channels"].items():
        if not d["all_ok"]:
            w = d["worst"]
            rows.append(RequirementRow(f"bandwidth_separation channel {ch}", w["ratio"], float(sep["required_ratio"]),
                                       "", False, ">=", f"(attitude / guidance crossover) at t = {w['t_s']:.1f} s"))
    return rows


def joint_design_failures(d: Any, label: str) -> list[str]:
    """FAIL lines of a joint design (:class:`launchctl.design.system.FlightControlDesign`): the
    flown-loop requirements of each law (``label``: the margin set) and the design rule's
    bandwidth separation.

    Parameters
    ----------
    d : launchctl.design.system.FlightControlDesign
        The joint design.
    label : str
        The label of the margin requirement set (:func:`margin_set_label`).

    Returns
    -------
    list of str
        :func:`format_row` lines, each tagged with its law (``[PID]``); the bandwidth
        separation lines (per law and channel: the worst failing slice and how many fail)
        only when the design's separation rule is not met. Empty when all pass.
    """
    out: list[str] = []
    for law, fa in d.flown.items():
        rows = flown_margin_rows(fa) if not fa.all_pass else []
        out += [format_row(r, label) + f" [{law.upper()}]" for r in rows if not r.name.startswith("bandwidth")]
    if not d.separation_ok():
        ratio = d.rule.separation_ratio
        for law, fa in d.flown.items():
            for ch, c in fa.separation()["channels"].items():
                bad = [r for r in c["rows"] if r["ratio"] is not None and r["ratio"] < ratio]
                if bad:
                    w = min(bad, key=lambda r: r["ratio"])
                    out.append(format_row(RequirementRow(
                        f"bandwidth_separation channel {ch}", w["ratio"], ratio, "", False, ">=",
                        f"(attitude / guidance crossover) at t = {w['t_s']:.1f} s, {len(bad)} slices failing"),
                        "the design rule's separation ratio") + f" [{law.upper()}]")
    return out


def alone_margin_rows(worst: dict[str, dict[str, Any]], requirements: Any) -> list[RequirementRow]:
    """The rows of the attitude-loop-alone view from :func:`launchctl.design.synthesis.worst_margins`.

    Parameters
    ----------
    worst : dict
        :func:`launchctl.design.synthesis.worst_margins` (margin key to ``value``, ``unit``,
        ``t_s``, ``loop``; ``value`` None: closed loop unstable).
    requirements : MarginRequirements
        The margin requirements.

    Returns
    -------
    list of RequirementRow
        One ``>=`` row per margin with a requirement (gain margins, phase, delay, disk).
    """
    lim = {"gain_margin_lower_dB": requirements.gain_margin_min_dB, "gain_margin_upper_dB": requirements.gain_margin_min_dB,
           "phase_margin_deg": requirements.phase_margin_min_deg, "delay_margin_s": requirements.delay_margin_min_s,
           "disk_margin_alpha": requirements.disk_alpha_min}
    rows = []
    for k, w in worst.items():
        if k not in lim:
            continue
        where = f"at t = {w['t_s']:.1f} s, loop {w['loop']}"
        unit = "" if w.get("unit") in (None, "-") else w["unit"]
        if w["value"] is None:
            rows.append(RequirementRow(k, "closed loop unstable", f">= {lim[k]:g} {unit}".rstrip(), "", False, ">=",
                                       where))
        else:
            rows.append(RequirementRow(k, float(w["value"]), float(lim[k]), unit, float(w["value"]) >= lim[k], ">=",
                                       where))
    return rows


#: Readable names of the margins of :func:`alone_worst_table`.
_MARGIN_NAMES = {"gain_margin_lower_dB": "gain margin lower", "gain_margin_upper_dB": "gain margin upper",
                 "phase_margin_deg": "phase margin", "delay_margin_s": "delay margin",
                 "disk_margin_alpha": "disk margin alpha"}


def alone_worst_table(worst: dict[str, dict[str, Any]], requirements: Any) -> str:
    """The worst margins of the attitude-loop-alone view (:func:`launchctl.design.synthesis.worst_margins`)
    as a text table: per margin (its unit in its name) the worst value over the flight against its
    requirement, the slice time and the loop where it is.

    Parameters
    ----------
    worst : dict
        :func:`launchctl.design.synthesis.worst_margins`.
    requirements : MarginRequirements
        The margin requirements.

    Returns
    -------
    str
        The rendered table with a legend line (``!``: below the requirement).
    """
    from launchctl.tables import Column, Table, pair, sig

    rows = {r.name: r for r in alone_margin_rows(worst, requirements)}
    t = Table([Column("margin"), Column("worst", align=">"), Column("required", align=">"), Column("at", "s"),
               Column("loop")], indent="  ")
    for k, w in worst.items():
        unit = "" if w.get("unit") in (None, "-") else w["unit"]
        name = _MARGIN_NAMES.get(k, k) + (f" [{unit}]" if unit else "")
        row = rows.get(k)
        if row is None:  # not a requirement
            value, req = sig(w["value"]) + "  ", ""
        elif w["value"] is None:  # closed loop unstable: the row's limit is a text
            value, req = "unstable !", str(row.limit).removesuffix(f" {unit}") if unit else str(row.limit)
        else:
            v, lim_text = pair(float(w["value"]), row.limit)
            value, req = v + ("  " if row.passed else " !"), f">= {lim_text}"
        t.add_row([name, value, req, w["t_s"], w["loop"]])
    return t.render() + "\n  (!: below the requirement; at: the slice time of the worst value)"


@dataclass
class VerificationRun:
    """One verification flight: result, metrics, pass/fail, estimator statistics."""

    law: str
    feedback: str
    result: SimResult
    metrics: dict[str, Any]
    passes: dict[str, bool]
    estimate: dict[str, np.ndarray] | None = None
    wall_s: float = 0.0
    #: the Rerun recording written of this run by its caller, or None
    rrd: str | None = None
    #: the plant and sensor noise seed the run was flown with
    seed: int = 1

    @property
    def all_pass(self) -> bool:
        return all(self.passes.values())

    def rows(self, requirements: VerificationRequirements, max_deflection_rad: float) -> list[RequirementRow]:
        """The verdict rows of this run against ``requirements`` (:func:`requirement_rows`).

        Parameters
        ----------
        requirements, max_deflection_rad
            As in :func:`requirement_rows`.

        Returns
        -------
        list of RequirementRow
            The rows, consistent with this run's ``passes``.
        """
        return requirement_rows(self.metrics, requirements, max_deflection_rad, passes=self.passes)

    def summary(self) -> dict[str, Any]:
        """Plain data of the run for reports.

        Returns
        -------
        dict
            ``law``, ``feedback``, ``all_pass``, ``passes``, ``wall_s`` (s), ``rrd``, the
            main metrics (status, burnout state, attitude errors, loads, nozzle, seed,
            ``config_hash``; None when missing) and, for an estimated run,
            ``estimator`` (:func:`estimator_stats`).
        """
        keep = ("status", "message", "burnout_altitude_m", "burnout_speed_mps", "burnout_flight_path_angle_deg",
                "burnout_horizontal_speed_mps", "error_index", "max_angle_error_deg", "rms_angle_error_deg",
                "max_abs_x_m", "max_lift_N", "max_alpha_deg", "max_qalpha_Pa_deg", "max_nozzle_angle_deg",
                "saturation_fraction", "seed", "config_hash")
        out: dict[str, Any] = {"law": self.law, "feedback": self.feedback, "all_pass": self.all_pass,
                               "passes": self.passes, "wall_s": self.wall_s, "rrd": self.rrd}
        out.update({k: self.metrics.get(k) for k in keep})
        if self.estimate is not None and len(self.estimate["t"]):
            out["estimator"] = estimator_stats(self.result, self.estimate)
        return out


def estimator_stats(r: SimResult, est: dict[str, np.ndarray]) -> dict[str, Any]:
    """Estimation error RMS per Euler angle (deg) and body rate (deg/s), against the truth.

    Parameters
    ----------
    r : SimResult
        The flight (the truth).
    est : dict of str to numpy.ndarray
        The estimate history: ``t`` (n,) s, ``euler`` (n, 3) rad, ``rates`` (n, 3) rad/s,
        optionally ``nees`` (n,); each sample is compared with the nearest output sample.

    Returns
    -------
    dict
        ``rms_error_<psi|theta|phi>_deg``, ``rms_error_<p|q|r>_degps`` and, with NEES
        samples, ``nees_mean``.
    """
    te = np.interp(est["t"], r.t, np.arange(len(r.t)))
    idx = np.clip(np.round(te).astype(int), 0, len(r.t) - 1)
    e = est["euler"] - r.euler[idx]
    e = (e + np.pi) % (2 * np.pi) - np.pi
    w = est["rates"] - r.omega_B[idx]
    out = {f"rms_error_{a}_deg": float(np.degrees(np.sqrt(np.mean(e[:, i] ** 2))))
           for i, a in enumerate(("psi", "theta", "phi"))}
    out.update({f"rms_error_{a}_degps": float(np.degrees(np.sqrt(np.mean(w[:, i] ** 2))))
                for i, a in enumerate(("p", "q", "r"))})
    if len(est.get("nees", [])):
        out["nees_mean"] = float(np.mean(est["nees"]))
    return out


def rrd_name(law: str, feedback: str, seed: int) -> str:
    """The file name of a verification run's Rerun recording, the one scheme of
    ``lvctl verify --rrd DIR`` and ``lvctl study`` (``verification/``):
    ``verify_<law>_<feedback>_seed<seed>.rrd``, e.g. ``verify_pid_estimated_seed1.rrd``.

    Parameters
    ----------
    law : str
        The control law.
    feedback : str
        ``estimated`` or ``truth``.
    seed : int
        The run's noise seed.

    Returns
    -------
    str
        The file name (no folder).
    """
    return f"verify_{law}_{feedback}_seed{int(seed)}.rrd"


def verify_run(law: str, *, vehicle: Vehicle | None = None, schedule: GainSchedule | None = None,
               program: GravityTurn | None = None, seed: int = 1, feedback: str = "estimated",
               disturbances: str = "all", target: BurnoutTarget | None = None,
               requirements: VerificationRequirements | None = None,
               diagnostics: bool = False, bending_filter: Any = None, **sim_kwargs: Any) -> VerificationRun:
    """Fly one verification run (the targeted gravity turn, every disturbance on).

    The run writes nothing: its caller writes the recording
    (:func:`launchctl.apps.recordings.record_verification` flies and writes in one call).

    Parameters
    ----------
    law : str
        The registered control law.
    vehicle : Vehicle, optional
        The vehicle (default: the built-in one).
    schedule : GainSchedule, optional
        The gain schedule (default :func:`default_schedule`).
    program : GravityTurn, optional
        The pitch program (default: the built-in one).
    seed : int, optional
        Plant and sensor noise seed (default 1).
    feedback : str, optional
        ``estimated`` (default: the law on the estimating flight computer, sensors and
        filter) or ``truth`` (the law on the true state).
    disturbances : str, optional
        Which disturbances the simulator applies: ``all`` (default), ``none`` or a comma
        list of kinds (:func:`launchctl.flight.sim.simulate`).
    target : BurnoutTarget, optional
        The burnout target checked (default :class:`BurnoutTarget`).
    requirements : VerificationRequirements, optional
        The requirement set (default: the nominal set).
    diagnostics : bool, optional
        With estimated feedback, keep the flight computer's raw sensor samples and the
        filter's errors with their 3-sigma bounds in ``estimate`` (records only: the flight
        is the same); a Rerun recording wants them.
    bending_filter : BendingFilter, optional
        The law's bending filters (:class:`launchctl.flight.bending_filter.BendingFilter`,
        issue 17), or None; they need a compiled law.
    **sim_kwargs
        Further keywords of :func:`launchctl.flight.sim.simulate` (e.g. ``euler0_rad``,
        ``omega0_B_rad_s``).

    Returns
    -------
    VerificationRun
        The flight, its metrics, the requirement verdicts, the estimate history (None for
        truth feedback), the wall time and the seed.

    Raises
    ------
    ConfigError
        For a bad ``feedback``, or bending filters on a law without compiled code.
    """
    veh = vehicle if vehicle is not None else load_vehicle()
    sched = schedule if schedule is not None else default_schedule(law)
    prog = program if program is not None else default_program()
    req = requirements or VerificationRequirements()
    tgt = target or BurnoutTarget()
    if feedback not in ("estimated", "truth"):
        raise ConfigError(f"feedback must be 'estimated' or 'truth', got {feedback!r}")
    ctrl = make_controller(law, sched, veh.nozzle.max_deflection_rad)
    if bending_filter is not None:
        if not hasattr(ctrl, "add_bending_filter"):
            raise ConfigError(f"bending filters need a compiled control law; {law!r} has none")
        ctrl.add_bending_filter(bending_filter)
    fc = EstimatingFlightComputer(veh, ctrl, seed, diagnostics=diagnostics) if feedback == "estimated" else ctrl
    t0 = time.perf_counter()
    r = simulate(veh, controller=fc, guidance=prog, disturbances=disturbances, seed=seed, **sim_kwargs)
    est = fc.estimate_history() if isinstance(fc, EstimatingFlightComputer) else None
    wall = time.perf_counter() - t0
    m = flight_metrics(r)
    return VerificationRun(law, feedback, r, m, req.check(m, tgt, veh.nozzle.max_deflection_rad), est, wall, None,
                           seed=int(seed))


# ------------------------------------------------------------------ step comparison
def step_metrics(t: np.ndarray, y: np.ndarray, band: float = 0.05) -> dict[str, float]:
    """Overshoot (%) and settling time (s, into +-band of the final value) of a unit step.

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Times, s, from the step.
    y : numpy.ndarray (n,)
        The response.
    band : float, optional
        Settling band, a fraction of the final value (default 0.05).

    Returns
    -------
    dict of str to float
        ``overshoot_pct`` (nan for a final value 0), ``settling_time_s`` (time of the first
        sample after the last one outside the band; nan when the last sample is outside)
        and ``final`` (the mean of the last 5 % of the samples, at least 3).
    """
    final = float(np.mean(y[-max(3, len(y) // 20):]))
    peak = float(np.max(y))
    over = max(0.0, (peak - final) / final * 100.0) if final != 0 else math.nan
    outside = np.nonzero(np.abs(y - final) > band * abs(final))[0]
    ts = float(t[outside[-1] + 1] - t[0]) if len(outside) and outside[-1] + 1 < len(t) else (0.0 if not len(outside) else math.nan)
    return {"overshoot_pct": over, "settling_time_s": ts, "final": final}


def step_comparison(law: str, t_step_s: float, *, vehicle: Vehicle | None = None,
                    schedule: GainSchedule | None = None, program: GravityTurn | None = None,
                    amplitude_deg: float = 0.5, window_s: float = 8.0, path: Any = None) -> dict[str, Any]:
    """A reference step in the Phi (x) loop at ``t_step_s``: nonlinear against linear.

    Nonlinear: the nominal closed-loop flight (truth feedback, no disturbances) flown
    on its own recorded reference (the guidance frozen in time, so that the velocity
    following does not move the reference), with and without a ``amplitude_deg`` step
    on the phi reference; their difference, divided by the amplitude, is the step
    response. Linear: the closed loop of the
    slice nearest ``t_step_s`` (:func:`launchctl.design.loops.closed_loop_attitude`)
    with the simulator's actual loop delay (half the flight-computer period, its
    zero-order hold). Both are measured by :func:`step_metrics`.

    Parameters
    ----------
    law : str
        The registered control law.
    t_step_s : float
        Flight time of the step, s.
    vehicle, schedule, program
        As in :func:`verify_run`.
    amplitude_deg : float, optional
        Step on the phi reference, deg (default 0.5).
    window_s : float, optional
        Response window, s (default 8; cut 0.01 s before burnout).
    path : launchctl.linear.linearize.LinearPath, optional
        A linear path to take the slice from (default: linearized at ``t_step_s``).

    Returns
    -------
    dict
        ``law``, ``t_step_s``, ``slice_t_s``, ``mach``, ``amplitude_deg``, ``nonlinear``
        and ``linear`` (:func:`step_metrics`), ``overshoot_rel_diff``, ``settling_rel_diff``,
        and the normalized responses ``t`` (s from the step), ``y_nonlinear``, ``y_linear``.
    """
    import control as ct

    from launchctl.design.loops import LoopConfig, closed_loop_attitude
    from launchctl.linear.linearize import linearize_path

    veh = vehicle if vehicle is not None else load_vehicle()
    sched = schedule if schedule is not None else default_schedule(law)
    prog = program if program is not None else default_program()
    ctrl = make_controller(law, sched, veh.nozzle.max_deflection_rad)
    amp = math.radians(amplitude_deg)
    t_end = min(t_step_s + window_s, veh.burn_time_s - 0.01)
    from launchctl.flight.guidance import TableGuidance

    nominal = simulate(veh, controller=ctrl, guidance=prog, until=t_end)
    table = TableGuidance.from_result(nominal)  # the guidance frozen in time: an attitude-loop test
    base = simulate(veh, controller=ctrl, guidance=table, until=t_end)
    step = simulate(veh, controller=ctrl, guidance=table.with_step(t_step_s, (0.0, 0.0, amp)), until=t_end)
    w = base.t >= t_step_s - 1e-9
    tn = base.t[w] - t_step_s
    yn = (step.euler[w, 2] - base.euler[w, 2]) / amp
    lp = path if path is not None else linearize_path(veh, [t_step_s], program=prog)
    sl = lp.nearest(t_step_s)
    cfg = LoopConfig(delay_s=0.5 / veh.simulation.controller_rate_hz, pade_order=2)
    T = closed_loop_attitude(sl, "x", law, sched.at(sl.data["t_s"])[0], cfg)
    resp = ct.step_response(T, T=tn)
    yl = np.asarray(resp.outputs).reshape(-1)
    mn = step_metrics(tn, yn)
    ml = step_metrics(tn, yl)

    def rel(a: float, b: float) -> float:
        return abs(a - b) / max(abs(b), 1e-9)

    return {"law": law, "t_step_s": t_step_s, "slice_t_s": sl.data["t_s"], "mach": sl.data["mach"],
            "amplitude_deg": amplitude_deg, "nonlinear": mn, "linear": ml,
            "overshoot_rel_diff": rel(mn["overshoot_pct"], ml["overshoot_pct"]),
            "settling_rel_diff": rel(mn["settling_time_s"], ml["settling_time_s"]),
            "t": tn, "y_nonlinear": yn, "y_linear": yl}


def step_times(vehicle: Vehicle | None = None, program: GravityTurn | None = None) -> dict[str, float]:
    """Liftoff, Ma = 1, maximum dynamic pressure and burnout times for the step tests.

    "Liftoff" is 5 s (the first slice: the vehicle must be moving), "burnout" 230 s
    (the step needs a window before the end of the burn).

    Parameters
    ----------
    vehicle : Vehicle, optional
        The vehicle of the nominal flight (default: the built-in one).
    program : GravityTurn, optional
        The pitch program (default: the built-in one).

    Returns
    -------
    dict of str to float
        ``liftoff``, ``mach1``, ``max_q`` and ``burnout``, s (rounded to 0.01 s).
    """
    from launchctl.flight.guidance import fly_nominal
    from launchctl.flight.metrics import flight_metrics as fm

    r = fly_nominal(program if program is not None else default_program(), vehicle)
    m = fm(r)
    return {"liftoff": 5.0, "mach1": round(float(m["mach1_time_s"]), 2),
            "max_q": round(float(m["time_of_max_dynamic_pressure_s"]), 2), "burnout": 230.0}


@dataclass
class VerificationReport:
    runs: list[VerificationRun] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    requirements: VerificationRequirements = field(default_factory=VerificationRequirements)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data.

        Returns
        -------
        dict
            The provenance record (:func:`launchctl.provenance.record`), ``requirements``,
            ``runs`` (:meth:`VerificationRun.summary` each), ``steps`` (without the response
            arrays) and ``all_pass`` (every estimated-feedback run passes).
        """
        from launchctl.provenance import record

        return {**record(), "requirements": asdict(self.requirements),
                "runs": [r.summary() for r in self.runs],
                "steps": [{k: v for k, v in s.items() if k not in ("t", "y_nonlinear", "y_linear")}
                          for s in self.steps],
                "all_pass": all(r.all_pass for r in self.runs if r.feedback == "estimated")}
