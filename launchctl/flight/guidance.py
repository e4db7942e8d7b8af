"""Gravity-turn guidance in the Y-Z plane, the burnout target, and the targeting routine.

The reference is a vertical rise, a cosine pitch-over to a kick angle, a blend onto
the air-relative velocity direction (a gravity turn: alpha -> 0), and, above the
sensible atmosphere (dynamic pressure back below ``q_exo_Pa`` after max-q), a pitch
bias ramped in to shape the burnout flight-path angle where alpha costs no load.
Roll (psi) is held at zero; the pitch angle from the vertical toward +Y is ``-phi``.
The compiled law is :func:`launchctl.core.fcs.guidance_ref` (code 1).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.core import fcs
from launchctl.core.model import mass_properties
from launchctl.errors import ConfigError, TargetingError
from launchctl.flight.sim import GuidanceKernel, SimResult, simulate
from launchctl.vehicle.config import Vehicle, check_number, load_vehicle
from launchctl.vehicle.packing import pack_params


@dataclass(frozen=True)
class GravityTurn:
    """Gravity-turn pitch program (angles rad, times s, pressure Pa).

    After the pitch-over the body follows the inertial velocity direction (the gravity
    turn proper) plus a fraction (k_lr, 0 to 1) of the air-relative direction's offset
    from it: ``pitch_load_relief`` in the pitch plane (default 0: the turn's shape stays
    the nominal one) and ``crossrange_load_relief`` out of it (default 0.5): k_lr = 1 zeroes
    alpha in the air mass but lets the wind steer the turn (the thrust then
    accelerates the vehicle along the wind's direction: an unstable coupling, like the
    gravity turn itself), k_lr = 0 takes the wind entirely as alpha; 0.5 halves the
    wind's q*alpha while the cross-range feedback (``crossrange_omega_rad_s``, tilt
    limited to ``crossrange_tilt_limit_rad``) keeps the out-of-plane drift bounded.
    Without wind both directions coincide. ``crossrange_integral_rad_per_m_s`` (``k_i``,
    default 0: off) adds a tilt proportional to the time integral of the cross-range
    position, ``tilt = -(2 w v_x + w^2 x)/a_T - k_i int(x)``: a type-2 loop whose steady drift
    under a constant tilt error (the attitude sensor's misalignment, which the estimator
    cannot observe) is zero instead of ``a_T eps / w^2``, and stays zero as the thrust
    acceleration a_T grows (the integral holds a tilt); its equivalent integral frequency
    is ``k_i a_T / w^2``. ``crossrange_schedule_t_s`` and ``crossrange_schedule_omega_rad_s``
    (default empty: the constant ``crossrange_omega_rad_s``) schedule the steering frequency
    along the flight, linear in time between at most 8 rows, end values held; the first
    row's frequency must be ``crossrange_omega_rad_s`` (the value the flight starts with).
    The joint design raises it late in the flight, where the attitude loop is fast enough
    to keep the bandwidth separation (:mod:`launchctl.design.system`).

    Closed-loop terminal guidance (``terminal_*``; off unless ``terminal_gain`` > 0, turned
    on with :meth:`with_terminal_guidance`): from the dynamic pressure falling below
    ``terminal_q_Pa`` after max q, a predictor-corrector nulls the predicted burnout
    altitude and flight-path-angle errors (docs/guidance_and_control.md, Sec. 2b). Its
    fields: ``terminal_gain`` (blend weight, [0, 1]), ``terminal_altitude_m`` and
    ``terminal_fpa_rad`` (the target, above the horizontal), the flight computer's
    constants ``terminal_structure_mass_kg`` (nominal burnout mass), ``terminal_propellant_kg``
    (loaded at liftoff) and ``terminal_earth_radius_m``, the phase and shaping parameters
    ``terminal_q_Pa``, ``terminal_ramp_s``, ``terminal_freeze_s`` (open loop in the last
    seconds), ``terminal_max_correction_rad`` and ``terminal_q_limit_Pa`` (the correction's
    limit, reduced in denser air), ``terminal_predictor_steps``, ``terminal_filter_s`` (the
    thrust estimate's fading memory), ``terminal_bias_start_s`` (the nominal flight's bias
    start) and the calibration table ``terminal_calibration_*`` (the predictor's own
    errors along the targeted nominal flight).
    """

    t_kick_s: float = 30.0
    kick_rad: float = math.radians(1.5)
    pitchover_s: float = 10.0
    blend_s: float = 15.0
    q_exo_Pa: float = 500.0
    bias_rad: float = 0.0
    bias_ramp_s: float = 20.0
    crossrange_omega_rad_s: float = 0.2
    crossrange_tilt_limit_rad: float = math.radians(2.0)
    crossrange_load_relief: float = 0.5
    pitch_load_relief: float = 0.0
    crossrange_integral_rad_per_m_s: float = 0.0
    crossrange_schedule_t_s: tuple[float, ...] = ()
    crossrange_schedule_omega_rad_s: tuple[float, ...] = ()
    path_gain: float = 0.0
    nominal_path_t_s: tuple[float, ...] = ()
    nominal_path_angle_rad: tuple[float, ...] = ()
    # closed-loop terminal guidance (off by default; see with_terminal_guidance and
    # docs/guidance_and_control.md, Sec. 2b)
    terminal_gain: float = 0.0
    terminal_altitude_m: float = 120_000.0
    terminal_fpa_rad: float = math.radians(20.0)
    terminal_structure_mass_kg: float = 0.0
    terminal_propellant_kg: float = 0.0
    terminal_earth_radius_m: float = 6_378_137.0
    terminal_q_Pa: float = 8000.0
    terminal_bias_start_s: float = 0.0
    terminal_ramp_s: float = 20.0
    terminal_freeze_s: float = 8.0
    terminal_max_correction_rad: float = 0.35
    terminal_predictor_steps: float = 16.0
    terminal_filter_s: float = 5.0
    terminal_q_limit_Pa: float = 2000.0
    terminal_calibration_t_s: tuple[float, ...] = ()
    terminal_calibration_alt_m: tuple[float, ...] = ()
    terminal_calibration_fpa_rad: tuple[float, ...] = ()
    config_hash: str = field(default="", compare=False)  # the vehicle it was targeted on (provenance)
    design_hash: str = field(default="", compare=False)  # ... and its design sections (Vehicle.design_hash)

    def __post_init__(self) -> None:
        for k, rule in (("t_kick_s", "pos"), ("pitchover_s", "pos"), ("blend_s", "pos"),
                        ("q_exo_Pa", "pos"), ("bias_ramp_s", "pos"),
                        ("crossrange_omega_rad_s", "nonneg"), ("crossrange_tilt_limit_rad", "nonneg")):
            check_number(f"guidance.{k}", getattr(self, k), rule)
        check_number("guidance.kick_rad", self.kick_rad, "any")
        check_number("guidance.bias_rad", self.bias_rad, "any")
        if not -0.5 < self.kick_rad < 0.5:
            raise ConfigError(f"guidance.kick_rad must be inside (-0.5, 0.5) rad, got {self.kick_rad}")
        check_number("guidance.path_gain", self.path_gain, "nonneg")
        check_number("guidance.crossrange_integral_rad_per_m_s", self.crossrange_integral_rad_per_m_s, "nonneg")
        if not self.crossrange_integral_rad_per_m_s < 1e-2:
            raise ConfigError("guidance.crossrange_integral_rad_per_m_s must be < 0.01 rad per m s (the cross-range "
                              "loop s^3 + 2 w s^2 + w^2 s + k_i a_T is stable only for k_i a_T < 2 w^3), got "
                              f"{self.crossrange_integral_rad_per_m_s}")
        self._check_crossrange_schedule()
        if len(self.nominal_path_t_s) != len(self.nominal_path_angle_rad):
            raise ConfigError("guidance.nominal_path_t_s and nominal_path_angle_rad must have the same length")
        if len(self.nominal_path_t_s) > 1 and not np.all(np.diff(self.nominal_path_t_s) > 0):
            raise ConfigError("guidance.nominal_path_t_s must be strictly increasing in time")
        for k in ("crossrange_load_relief", "pitch_load_relief"):
            check_number(f"guidance.{k}", getattr(self, k), "nonneg")
            if getattr(self, k) > 1.0:
                raise ConfigError(f"guidance.{k} must be in [0, 1], got {getattr(self, k)}")
        if not -0.8 < self.bias_rad < 0.8:
            raise ConfigError(f"guidance.bias_rad must be inside (-0.8, 0.8) rad, got {self.bias_rad}")
        self._check_terminal()

    def _check_crossrange_schedule(self) -> None:
        """Validate the cross-range steering schedule (ConfigError naming the field and the rule)."""
        ts, ws = self.crossrange_schedule_t_s, self.crossrange_schedule_omega_rad_s
        if len(ts) != len(ws):
            raise ConfigError("guidance.crossrange_schedule_t_s and crossrange_schedule_omega_rad_s must have the "
                              f"same length, got {len(ts)} and {len(ws)}")
        if len(ts) > fcs.GT_XR_MAX:
            raise ConfigError(f"guidance.crossrange_schedule_t_s must have at most {fcs.GT_XR_MAX} rows, got {len(ts)}")
        for i, v in enumerate(ts):
            check_number(f"guidance.crossrange_schedule_t_s[{i}]", v, "nonneg")
        for i, v in enumerate(ws):
            check_number(f"guidance.crossrange_schedule_omega_rad_s[{i}]", v, "nonneg")
        if len(ts) > 1 and not np.all(np.diff(ts) > 0):
            raise ConfigError("guidance.crossrange_schedule_t_s must be strictly increasing in time")
        if ws and ws[0] != self.crossrange_omega_rad_s:
            raise ConfigError("guidance.crossrange_schedule_omega_rad_s[0] must equal guidance.crossrange_omega_rad_s "
                              f"(the frequency the flight starts with), got {ws[0]} and {self.crossrange_omega_rad_s}")

    def crossrange_omega_at(self, t_s: float) -> float:
        """The cross-range steering frequency at ``t_s`` (rad/s; the schedule, or the constant).

        Parameters
        ----------
        t_s : float
            Flight time, s.

        Returns
        -------
        float
            The frequency the compiled guidance uses at that time, rad/s.
        """
        return float(fcs.crossrange_omega(self.kernel().gparams, float(t_s)))

    def _check_terminal(self) -> None:
        """Validate the terminal-guidance fields (ConfigError naming the field and the rule)."""
        g = check_number("guidance.terminal_gain", self.terminal_gain, "nonneg")
        if g > 1.0:
            raise ConfigError(f"guidance.terminal_gain must be in [0, 1] (0: off, 1: full terminal law), got {g}")
        for k, rule in (("terminal_altitude_m", "pos"), ("terminal_fpa_rad", "any"),
                        ("terminal_structure_mass_kg", "nonneg"), ("terminal_propellant_kg", "nonneg"),
                        ("terminal_earth_radius_m", "pos"), ("terminal_ramp_s", "pos"),
                        ("terminal_q_Pa", "pos"), ("terminal_bias_start_s", "nonneg"),
                        ("terminal_freeze_s", "nonneg"), ("terminal_max_correction_rad", "pos"),
                        ("terminal_predictor_steps", "pos"), ("terminal_filter_s", "pos"),
                        ("terminal_q_limit_Pa", "nonneg")):
            check_number(f"guidance.{k}", getattr(self, k), rule)
        if not self.terminal_altitude_m < 1.0e7:
            raise ConfigError(f"guidance.terminal_altitude_m must be < 1e7 m, got {self.terminal_altitude_m}")
        if not 0.0 < self.terminal_fpa_rad < 0.5 * math.pi:
            raise ConfigError(f"guidance.terminal_fpa_rad must be inside (0, pi/2) rad (above the horizontal), "
                              f"got {self.terminal_fpa_rad}")
        if not 1.0e5 <= self.terminal_earth_radius_m <= 1.0e8:
            raise ConfigError(f"guidance.terminal_earth_radius_m must be in [1e5, 1e8] m, got {self.terminal_earth_radius_m}")
        if not self.terminal_max_correction_rad <= 0.5:
            raise ConfigError(f"guidance.terminal_max_correction_rad must be in (0, 0.5] rad, "
                              f"got {self.terminal_max_correction_rad}")
        for k, hi in (("terminal_ramp_s", 300.0), ("terminal_freeze_s", 120.0), ("terminal_filter_s", 120.0)):
            if not getattr(self, k) <= hi:
                raise ConfigError(f"guidance.{k} must be <= {hi:g} s, got {getattr(self, k)}")
        cal = (self.terminal_calibration_t_s, self.terminal_calibration_alt_m, self.terminal_calibration_fpa_rad)
        if not len(cal[0]) == len(cal[1]) == len(cal[2]):
            raise ConfigError("guidance.terminal_calibration_t_s, terminal_calibration_alt_m and "
                              "terminal_calibration_fpa_rad must have the same length")
        if len(cal[0]) == 1:
            raise ConfigError("guidance.terminal_calibration_t_s needs 0 or >= 2 rows")
        if len(cal[0]) > 1 and not np.all(np.diff(cal[0]) > 0):
            raise ConfigError("guidance.terminal_calibration_t_s must be strictly increasing in time")
        for k, col in zip(("terminal_calibration_t_s", "terminal_calibration_alt_m", "terminal_calibration_fpa_rad"),
                          cal, strict=True):
            for i, v in enumerate(col):
                check_number(f"guidance.{k}[{i}]", v, "any")
        n = self.terminal_predictor_steps
        if not (float(n).is_integer() and 2 <= n <= 400):
            raise ConfigError(f"guidance.terminal_predictor_steps must be an integer in [2, 400], got {n}")
        if g > 0.0:
            for k in ("terminal_structure_mass_kg", "terminal_propellant_kg"):
                if not getattr(self, k) > 0.0:
                    raise ConfigError(f"guidance.terminal_gain > 0 needs guidance.{k} > 0 (the flight computer's "
                                      f"nominal value; see GravityTurn.with_terminal_guidance), got {getattr(self, k)}")
            if len(self.nominal_path_t_s) < 2:
                raise ConfigError("guidance.terminal_gain > 0 needs the nominal path table "
                                  "(guidance.nominal_path_t_s, >= 2 rows: the targeted flight's pitch program)")

    @property
    def transient_end_s(self) -> float:
        """End of the pitch-over and blend onto the velocity, s."""
        return self.t_kick_s + self.pitchover_s + self.blend_s

    def kernel(self) -> GuidanceKernel:
        """The program packed for the compiled guidance (:func:`launchctl.core.fcs.guidance_ref`).

        Returns
        -------
        GuidanceKernel
            Code :data:`launchctl.core.fcs.GUID_GRAVITY_TURN` and its ``gparams``: the
            :data:`launchctl.core.fcs.GT_PREFIX` fixed values (with the cross-range schedule),
            then the nominal path table when the path feedback or the terminal guidance is
            on, then the terminal block when it is on.
        """
        g = np.zeros(fcs.GT_XR_N)
        g[fcs.GT_T_KICK_S], g[fcs.GT_KICK_RAD] = self.t_kick_s, self.kick_rad
        g[fcs.GT_PITCHOVER_S], g[fcs.GT_BLEND_S] = self.pitchover_s, self.blend_s
        g[fcs.GT_Q_EXO_PA], g[fcs.GT_BIAS_RAD], g[fcs.GT_BIAS_RAMP_S] = self.q_exo_Pa, self.bias_rad, self.bias_ramp_s
        g[fcs.GT_S_BIAS_START_S], g[fcs.GT_S_QBAR_MAX_PA] = math.nan, 0.0  # the guidance's state
        g[fcs.GT_XR_OMEGA_RAD_S], g[fcs.GT_XR_TILT_LIMIT_RAD] = self.crossrange_omega_rad_s, self.crossrange_tilt_limit_rad
        g[fcs.GT_STEP_T_S] = math.inf  # no reference step (GT_STEP_T_S + 1..3 stay 0)
        g[fcs.GT_XR_LOAD_RELIEF], g[fcs.GT_PITCH_LOAD_RELIEF] = self.crossrange_load_relief, self.pitch_load_relief
        g[fcs.GT_XI_GAIN], g[fcs.GT_XI], g[fcs.GT_XI_T] = self.crossrange_integral_rad_per_m_s, 0.0, math.nan
        xr = np.zeros(1 + 2 * fcs.GT_XR_MAX)
        n = len(self.crossrange_schedule_t_s)
        xr[0] = n
        xr[1:1 + n] = self.crossrange_schedule_t_s
        xr[1 + fcs.GT_XR_MAX:1 + fcs.GT_XR_MAX + n] = self.crossrange_schedule_omega_rad_s
        g = np.concatenate((g, xr))
        assert g.shape[0] == fcs.GT_PREFIX
        if (self.path_gain > 0 or self.terminal_gain > 0) and len(self.nominal_path_t_s) >= 2:
            g = np.concatenate((g, [self.path_gain, float(len(self.nominal_path_t_s))],
                                self.nominal_path_t_s, self.nominal_path_angle_rad))
        if self.terminal_gain > 0:
            # the terminal block after the path table (fcs.TERM_LEN values; the last seven
            # are the loop's state: start and freeze times, frozen a and b, thrust filter)
            g = np.concatenate((g, [self.terminal_gain, self.terminal_altitude_m, self.terminal_fpa_rad,
                                    self.terminal_structure_mass_kg, self.terminal_propellant_kg,
                                    self.terminal_earth_radius_m, self.terminal_ramp_s, self.terminal_freeze_s,
                                    self.terminal_max_correction_rad, self.terminal_predictor_steps,
                                    self.terminal_q_Pa, self.terminal_bias_start_s, self.terminal_filter_s,
                                    self.terminal_q_limit_Pa, math.nan, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0,
                                    0.0, 0.0, float(len(self.terminal_calibration_t_s))],
                                self.terminal_calibration_t_s, self.terminal_calibration_alt_m,
                                self.terminal_calibration_fpa_rad))
        return GuidanceKernel(fcs.GUID_GRAVITY_TURN, g)

    @property
    def terminal_guidance(self) -> bool:
        """True when the closed-loop terminal guidance is on (``terminal_gain > 0``)."""
        return self.terminal_gain > 0.0

    def with_terminal_guidance(self, vehicle: Vehicle | None = None, target: BurnoutTarget | None = None,
                               gain: float = 1.0, controller: str = "pid", gains: Any = None,
                               calibrate: bool = True, **fields: Any) -> GravityTurn:
        """This program with the closed-loop terminal guidance on.

        The flight computer's constants come from the *nominal* vehicle (the one the
        program was targeted on), never from a dispersed one: the loaded propellant
        (fuel + oxidizer at liftoff, measured on the pad), the structural (burnout) mass
        of the mass budget and the planet radius (gravity model). ``target`` (default
        :class:`BurnoutTarget`) gives the burnout altitude and flight-path angle to null.
        ``gain`` is the blend weight of the terminal law (1: full; 0: off); other
        ``terminal_*`` fields may be given by keyword (without the prefix or with it).
        The program must carry the nominal path table (as :func:`target_gravity_turn`
        writes it). Unless given, ``terminal_bias_start_s`` (the time the nominal flight
        starts its exo-atmospheric bias, which the term's nominal pitch program uses) is
        measured by flying this program, term off, on ``vehicle`` with ``controller``.
        With ``calibrate`` (default) the predictor's own errors along that nominal flight
        become the calibration table (``terminal_calibration_*``, every 2 s): the term then
        nulls the burnout errors *relative to the targeted nominal*, and on the nominal
        vehicle it has nothing to correct.

        Parameters
        ----------
        vehicle : Vehicle, optional
            The nominal vehicle (default: the built-in one).
        target : BurnoutTarget, optional
            The burnout altitude and flight-path angle to null (default :class:`BurnoutTarget`).
        gain : float, default 1.0
            ``terminal_gain``, in [0, 1].
        controller : str, default "pid"
            The attitude law of the nominal flight (:func:`fly_nominal`).
        gains : GainSchedule, optional
            Its gains (default :func:`default_gains`).
        calibrate : bool, default True
            Measure the calibration table on the nominal flight.
        **fields
            Other ``terminal_*`` fields, with or without the prefix.

        Returns
        -------
        GravityTurn
            A copy of this program with the terminal fields set.

        Raises
        ------
        ConfigError
            A keyword that is not a terminal field, or invalid terminal fields.
        """
        veh = vehicle if vehicle is not None else load_vehicle()
        tgt = target if target is not None else BurnoutTarget()
        kw: dict[str, Any] = {
            "terminal_gain": float(gain), "terminal_altitude_m": float(tgt.altitude_m),
            "terminal_fpa_rad": math.radians(tgt.flight_path_angle_deg),
            "terminal_structure_mass_kg": float(veh.mass.structure_mass_kg),
            "terminal_propellant_kg": float(veh.mass.fuel_mass_kg + veh.mass.oxidizer_mass_kg),
            "terminal_earth_radius_m": float(veh.environment.earth_radius_m)}
        for k, v in fields.items():
            name = k if k.startswith("terminal_") else f"terminal_{k}"
            if name not in self.__dataclass_fields__:
                raise ConfigError(f"guidance.{name} is not a terminal-guidance field")
            kw[name] = v
        r_nom = None
        if "terminal_bias_start_s" not in kw or calibrate:
            r_nom = fly_nominal(replace(self, terminal_gain=0.0), veh, controller, gains)
        if "terminal_bias_start_s" not in kw and r_nom is not None:
            tb = float(r_nom.meta["gparams_end"][7])
            kw["terminal_bias_start_s"] = tb if math.isfinite(tb) else 1.0e4  # no bias: never
        if calibrate:
            kw.update(terminal_calibration_t_s=(), terminal_calibration_alt_m=(), terminal_calibration_fpa_rad=())
        out = replace(self, **kw)
        if calibrate and out.terminal_gain > 0 and r_nom is not None:
            cal = _terminal_calibration(out, r_nom)
            out = replace(out, terminal_calibration_t_s=cal["terminal_calibration_t_s"],
                          terminal_calibration_alt_m=cal["terminal_calibration_alt_m"],
                          terminal_calibration_fpa_rad=cal["terminal_calibration_fpa_rad"])
        return out

    def with_nominal_path(self, r: SimResult, gain: float = 1.5, every_s: float = 1.0) -> GravityTurn:
        """This program with path feedback on the inertial path angle of the flight ``r``.

        Parameters
        ----------
        r : SimResult
            The nominal flight whose path angle ``atan2(v_y, v_z)`` (from the vertical, earth
            frame E) becomes the table ``gamma_nom(t)``.
        gain : float, default 1.5
            ``path_gain``, the path feedback's gain (rad per rad of path-angle error).
        every_s : float, default 1.0
            Spacing of the table's rows, s (from 0 to the flight's last record).

        Returns
        -------
        GravityTurn
            A copy with ``path_gain``, ``nominal_path_t_s`` and ``nominal_path_angle_rad`` set.
        """
        keep = np.concatenate(([True], np.diff(r.t) > 1e-9))
        t = r.t[keep]
        tt = np.arange(0.0, t[-1], every_s)
        gam = np.interp(tt, t, np.arctan2(r.v_E[keep, 1], r.v_E[keep, 2]))
        return replace(self, path_gain=float(gain), nominal_path_t_s=tuple(float(v) for v in tt),
                       nominal_path_angle_rad=tuple(float(v) for v in gam))

    def with_step(self, t_s: float, step_rad: tuple[float, float, float]) -> GuidanceKernel:
        """This program with a reference step (psi, theta, phi) added from ``t_s`` on.

        Parameters
        ----------
        t_s : float
            Time the step starts, s.
        step_rad : (psi, theta, phi)
            Step added to the reference angles, rad.

        Returns
        -------
        GuidanceKernel
            The program's compiled guidance with the step.
        """
        k = self.kernel()
        g = k.gparams.copy()
        g[11] = t_s
        g[12:15] = step_rad
        return GuidanceKernel(k.guid_code, g)

    def to_dict(self) -> dict[str, Any]:
        """The program's fields as plain data (the ``gravity_turn`` table of its file).

        Returns
        -------
        dict of str to object
            Every field but ``config_hash`` and ``design_hash``, the tables as lists.
        """
        d = asdict(self)
        d.pop("config_hash")
        d.pop("design_hash")
        d["nominal_path_t_s"] = list(self.nominal_path_t_s)
        d["nominal_path_angle_rad"] = list(self.nominal_path_angle_rad)
        for k in ("terminal_calibration_t_s", "terminal_calibration_alt_m", "terminal_calibration_fpa_rad",
                  "crossrange_schedule_t_s", "crossrange_schedule_omega_rad_s"):
            d[k] = list(getattr(self, k))
        return d

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write the pitch program as JSON (atomically).

        Parameters
        ----------
        path : str or pathlib.Path
            The file written (replaced if it exists).
        extra : dict, optional
            Top-level keys added to the document (they override the written ones).
        """
        from launchctl.io import atomic_write_text
        from launchctl.provenance import record

        doc: dict[str, Any] = {"kind": "launchctl.pitch_program", "version": 1, "gravity_turn": self.to_dict(),
                               **record()}
        if self.config_hash:
            doc["config_hash"] = self.config_hash
        if self.design_hash:
            doc["design_hash"] = self.design_hash
        if extra:
            doc.update(extra)
        atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")

    #: Most rows a table of a pitch program file may hold (a targeted program's nominal path
    #: has one row a second, ~200): bounds what a hostile file can make the flight load.
    MAX_TABLE_ROWS = 100_000

    @classmethod
    def load(cls, path: str | Path) -> GravityTurn:
        """Read a pitch program written by :meth:`save`.

        The file must be a regular file of at most :data:`launchctl.io.MAX_JSON_ARTIFACT_BYTES`
        (16 MiB) holding one JSON object with every required key, finite numbers and tables
        of at most :attr:`MAX_TABLE_ROWS` rows; any problem is a ConfigError naming the file.

        Parameters
        ----------
        path : str or pathlib.Path
            The pitch program file.

        Returns
        -------
        GravityTurn
            The checked program (with the file's configuration and design hashes).
        """
        from launchctl.io import MAX_JSON_ARTIFACT_BYTES, read_json

        doc = read_json(path, "pitch program", MAX_JSON_ARTIFACT_BYTES)
        try:
            return cls._from_doc(doc, path)
        except ConfigError as exc:
            if str(path) in exc.message:
                raise
            raise ConfigError(f"pitch program {str(path)!r}: {exc.message}") from None

    @classmethod
    def from_dict(cls, doc: Any, where: str = "pitch program") -> GravityTurn:
        """A pitch program from its JSON form (as :meth:`save` writes it; a campaign store
        embeds it so); every problem is a ConfigError naming ``where``.

        Parameters
        ----------
        doc : object
            The parsed document (``kind``, ``gravity_turn``, optional hashes).
        where : str, default "pitch program"
            Name of the source in an error message.

        Returns
        -------
        GravityTurn
            The checked program.
        """
        if not isinstance(doc, dict):
            raise ConfigError(f"{where}: a pitch program must be a JSON object")
        try:
            return cls._from_doc(doc, where)
        except ConfigError as exc:
            if where in exc.message:
                raise
            raise ConfigError(f"{where}: {exc.message}") from None

    @classmethod
    def _from_doc(cls, doc: dict[str, Any], path: str | Path) -> GravityTurn:
        if doc.get("kind") != "launchctl.pitch_program" or not isinstance(doc.get("gravity_turn"), dict):
            raise ConfigError(f"{path}: not a launchctl pitch program (kind must be launchctl.pitch_program)")
        g = doc["gravity_turn"]
        known = {f for f in cls.__dataclass_fields__} - {"config_hash", "design_hash"}
        for k in g:
            if k not in known:
                raise ConfigError(f"guidance.{k} is not a known key (known: {', '.join(sorted(known))})")
        for k in known:
            # the terminal-guidance keys are newer than version-1 files: optional (default: off)
            if k not in g and not (k.startswith("terminal_") or k.startswith("crossrange_schedule_")
                                   or k == "crossrange_integral_rad_per_m_s"):
                raise ConfigError(f"guidance.{k} is missing")
        vals: dict[str, Any] = {}
        for k in known:
            if k not in g:
                continue
            v = g[k]
            if k.startswith(("nominal_path", "terminal_calibration", "crossrange_schedule_")):
                if not isinstance(v, list):
                    raise ConfigError(f"guidance.{k} must be a list of numbers")
                if len(v) > cls.MAX_TABLE_ROWS:
                    raise ConfigError(f"guidance.{k} must have at most {cls.MAX_TABLE_ROWS} rows, got {len(v)}")
                vals[k] = tuple(check_number(f"guidance.{k}[{i}]", x, "any") for i, x in enumerate(v))
            else:
                vals[k] = check_number(f"guidance.{k}", v, "any")
        ch, dh = doc.get("config_hash"), doc.get("design_hash")
        return cls(**vals, config_hash=ch if isinstance(ch, str) else "", design_hash=dh if isinstance(dh, str) else "")


def _terminal_calibration(program: GravityTurn, r: SimResult, every_s: float = 2.0) -> dict[str, tuple[float, ...]]:
    """The terminal predictor's uncorrected burnout errors along the nominal flight ``r``.

    Replays the compiled guidance (with the term on) over the flight's records, which are
    the flight-computer ticks, and samples its telemetry (the predicted altitude and
    flight-path-angle errors) every ``every_s`` between the terminal start and the freeze.
    """
    gk = program.kernel()
    g = np.array(gk.gparams, dtype=float)
    t0 = fcs.terminal_offset(g)
    ref = np.zeros(6)
    u = np.zeros(9)
    ts: list[float] = []
    eh: list[float] = []
    eg: list[float] = []
    next_t = -math.inf
    for i in range(r.t.shape[0]):
        fcs.guidance_ref(gk.guid_code, g, float(r.t[i]), r.x[i], r.aux[i], u, ref)
        if math.isnan(g[t0 + fcs.T_TS]) or r.t[i] < next_t:
            continue
        if ts and r.t[i] <= ts[-1] + 1e-9:
            continue
        ts.append(float(r.t[i]))
        eh.append(float(g[t0 + fcs.T_EH]))
        eg.append(float(g[t0 + fcs.T_EG]))
        next_t = float(r.t[i]) + every_s
        if not math.isnan(g[t0 + fcs.T_TF]):
            break  # frozen: no more predictions
    if len(ts) < 2:
        return {"terminal_calibration_t_s": (), "terminal_calibration_alt_m": (), "terminal_calibration_fpa_rad": ()}
    return {"terminal_calibration_t_s": tuple(ts), "terminal_calibration_alt_m": tuple(eh),
            "terminal_calibration_fpa_rad": tuple(eg)}


class TableGuidance:
    """Reference Euler angles versus time (linear interpolation; rates from the slopes)."""

    def __init__(self, t_s: np.ndarray, euler_rad: np.ndarray) -> None:
        t = np.asarray(t_s, dtype=float)
        e = np.asarray(euler_rad, dtype=float)
        if t.ndim != 1 or t.size < 2 or e.shape != (t.size, 3):
            raise ConfigError("table guidance needs t (n >= 2) and euler (n, 3)")
        if not np.all(np.diff(t) > 0):
            raise ConfigError("table guidance: t must be strictly increasing")
        self.t_s, self.euler_rad = t, e

    def kernel(self) -> GuidanceKernel:
        """The table packed for the compiled guidance.

        Returns
        -------
        GuidanceKernel
            Code :data:`launchctl.core.fcs.GUID_TABLE` and ``gparams = [n, t (n), psi (n),
            theta (n), phi (n)]`` (s, rad).
        """
        return GuidanceKernel(fcs.GUID_TABLE, np.concatenate(([float(self.t_s.size)], self.t_s,
                                                                self.euler_rad.T.reshape(-1))))

    def with_step(self, t_s: float, step_rad: tuple[float, float, float]) -> GuidanceKernel:
        """This table with a reference step (psi, theta, phi) added from ``t_s`` on.

        Parameters
        ----------
        t_s, step_rad
            As in :meth:`GravityTurn.with_step`.

        Returns
        -------
        GuidanceKernel
            The table's compiled guidance with ``[t_s, step_rad]`` appended.
        """
        k = self.kernel()
        return GuidanceKernel(k.guid_code, np.concatenate((k.gparams, [t_s, *step_rad])))

    @classmethod
    def from_result(cls, r: SimResult) -> TableGuidance:
        """The reference a run flew, as a table (guidance frozen in time).

        Parameters
        ----------
        r : SimResult
            The run (its recorded reference angles; repeated times are dropped).

        Returns
        -------
        TableGuidance
            The reference (psi, theta, phi) at the run's record times.
        """
        keep = np.concatenate(([True], np.diff(r.t) > 1e-9))
        return cls(r.t[keep], r.ref[keep, :3])


@dataclass(frozen=True)
class BurnoutTarget:
    """First-stage burnout target at the end of the burn (240 s).

    Default: altitude 120 km, flight-path angle 20 deg above the local horizontal.
    Two-stage-to-LEO ascents hand over to the upper stage above the sensible
    atmosphere (dynamic pressure < 100 Pa) with the velocity still climbing, typically
    15-30 deg above the horizon, so that the upper stage can flatten into a 200 km
    orbit; for this vehicle's long (240 s), low-thrust-to-weight (1.17) burn the
    matching cutoff altitude is 110-140 km (see docs/guidance_and_control.md for the reachable
    set of the pitch program). 120 km / 20 deg sits inside both.
    """

    altitude_m: float = 120_000.0
    flight_path_angle_deg: float = 20.0
    altitude_tol_m: float = 1000.0
    fpa_tol_deg: float = 0.2

    def __post_init__(self) -> None:
        for k, rule in (("altitude_m", "pos"), ("flight_path_angle_deg", "any"),
                        ("altitude_tol_m", "pos"), ("fpa_tol_deg", "pos")):
            check_number(f"target.{k}", getattr(self, k), rule)
        if not 0.0 < self.flight_path_angle_deg < 90.0:
            raise ConfigError(f"target.flight_path_angle_deg must be inside (0, 90) deg, got {self.flight_path_angle_deg}")


def burnout_state(r: SimResult) -> dict[str, float]:
    """Altitude, speeds and flight-path angle (above the horizontal) at the end of a run.

    Parameters
    ----------
    r : SimResult
        The run (its last record).

    Returns
    -------
    dict of str to float
        ``altitude_m``, ``speed_mps``, ``horizontal_speed_mps``, ``vertical_speed_mps``,
        ``flight_path_angle_deg`` and ``downrange_m`` (earth frame E, Z up, Y downrange).
    """
    v = r.v_E[-1]
    vh = math.hypot(v[0], v[1])
    return {"altitude_m": float(r.r_E[-1, 2]), "speed_mps": float(np.linalg.norm(v)),
            "horizontal_speed_mps": vh, "vertical_speed_mps": float(v[2]),
            "flight_path_angle_deg": math.degrees(math.atan2(v[2], vh)),
            "downrange_m": float(r.r_E[-1, 1])}


def default_gains(vehicle: Vehicle | None = None, law: str = "pid", n: int = 25,
                  omega_rad_s: float = 2.5, zeta: float = 0.7, p_int_rad_s: float = 0.5,
                  tf_s: float = 0.02):
    """Hand-tuned default schedule from a rigid-body model, no aerodynamics.

    Per loop, plant ``theta'' = M_delta u`` with ``M_delta = T z_cg / J_s`` (x, y loops)
    or ``T d_T / (4 J_zz)`` (z loop), T the mean of sea-level and vacuum thrust; gains
    place the closed loop at ``(s^2 + 2 zeta w s + w^2)(s + p)``:
    ``kd = (2 zeta w + p)/M_delta``, ``kp = (w^2 + 2 zeta w p)/M_delta``,
    ``ki = w^2 p / M_delta``. The design issue's tools (:mod:`launchctl.design`) replace
    this with loop shaping on the linear models. UIR: the same PID inside the boundary
    layer (:func:`launchctl.flight.control.uir_from_pid`) with ``k`` = the nozzle limit.

    Parameters
    ----------
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    law : str, default "pid"
        A registered law (:func:`launchctl.laws.get_law`); its ``from_pid`` turns each loop's
        PID into its parameters (PID: itself; UIR: the equivalent boundary-layer law).
    n : int, default 25
        Schedule times, evenly spaced from 0 to burnout.
    omega_rad_s : float, default 2.5
        Closed-loop natural frequency w, rad/s.
    zeta : float, default 0.7
        Closed-loop damping ratio.
    p_int_rad_s : float, default 0.5
        Real closed-loop pole p of the integral action, rad/s.
    tf_s : float, default 0.02
        PID derivative filter time constant, s.

    Returns
    -------
    GainSchedule
        Gains (3, 4, n) of ``law`` at the n times.
    """
    from launchctl.flight.control import GainSchedule
    from launchctl.laws import get_law

    rule = get_law(law)  # the law turns each loop's PID into its own parameters (ControlLaw.from_pid)
    veh = vehicle if vehicle is not None else load_vehicle()
    p = pack_params(veh)
    t = np.linspace(0.0, veh.burn_time_s, n)
    thrust = 0.5 * (veh.engine.thrust_sl_N + veh.engine.thrust_vac_N)
    g = np.empty((3, 4, n))
    for i, ti in enumerate(t):
        _, zcg, js, jzz, _, _ = mass_properties(float(ti), p)
        md = (thrust * zcg / js, thrust * zcg / js, thrust * veh.geometry.nozzle_separation_m / (4 * jzz))
        for lp in range(3):
            kd = (2 * zeta * omega_rad_s + p_int_rad_s) / md[lp]
            kp = (omega_rad_s**2 + 2 * zeta * omega_rad_s * p_int_rad_s) / md[lp]
            ki = omega_rad_s**2 * p_int_rad_s / md[lp]
            g[lp, :, i] = rule.from_pid(kp, ki, kd, tf_s, veh.nozzle.max_deflection_rad)
    return GainSchedule(t, g, law)


@dataclass
class TargetingResult:
    """Outcome of :func:`target_gravity_turn`."""

    program: GravityTurn
    target: BurnoutTarget
    achieved: dict[str, float]
    converged: bool
    iterations: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON).

        Returns
        -------
        dict of str to object
            ``program`` (:meth:`GravityTurn.to_dict`), ``target``, ``achieved``, ``converged``
            and ``iterations``.
        """
        return {"program": self.program.to_dict(), "target": asdict(self.target),
                "achieved": self.achieved, "converged": self.converged,
                "iterations": self.iterations}


def fly_nominal(program: GravityTurn, vehicle: Vehicle | None = None, controller: str = "pid",
                gains=None, until: str | float = "burnout", **kw: Any) -> SimResult:
    """The nominal closed-loop flight (no disturbances) of a pitch program.

    Parameters
    ----------
    program : GravityTurn
        The pitch program flown.
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    controller : str, default "pid"
        The attitude law's registered name.
    gains : GainSchedule, optional
        Its gains (default :func:`default_gains` for ``controller``).
    until : str or float, default "burnout"
        The stop (see :func:`launchctl.flight.sim.simulate`).
    **kw
        Other keywords of :func:`launchctl.flight.sim.simulate`.

    Returns
    -------
    SimResult
        The flight.
    """
    from launchctl.flight.control import make_controller

    veh = vehicle if vehicle is not None else load_vehicle()
    sched = gains if gains is not None else default_gains(veh, controller)
    ctrl = make_controller(controller, sched, veh.nozzle.max_deflection_rad)
    return simulate(veh, controller=ctrl, guidance=program, until=until, **kw)


def target_gravity_turn(target: BurnoutTarget | None = None, vehicle: Vehicle | None = None,
                        controller: str = "pid", gains=None, start: GravityTurn | None = None,
                        max_iter: int = 40, path_gain: float = 1.5,
                        terminal_gain: float | None = None,
                        progress: Callable[[], Any] | None = None) -> TargetingResult:
    """Tune the kick angle and the exo-atmospheric bias so the nominal flight meets ``target``.

    A bounded trust-region least-squares solve (``scipy.optimize.least_squares``) on
    (kick_rad, bias_rad) of the burnout altitude and flight-path angle errors, each
    scaled by its tolerance; every evaluation is a full nominal closed-loop nonlinear
    flight and is recorded in ``iterations``. Success means both errors within their
    tolerances.

    Closed-loop terminal guidance (``terminal_gain`` > 0, or a ``start`` program with it
    on): the iterations fly with the terminal term off (they define the nominal program
    and its path table, which the term's predictor flies around); the returned program
    has the term on (``start``'s terminal fields, or :meth:`GravityTurn.with_terminal_guidance`
    on ``vehicle`` and ``target`` with this gain), and ``achieved`` is its flight.

    Parameters
    ----------
    target : BurnoutTarget, optional
        Default :class:`BurnoutTarget` (120 km, 20 deg).
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    controller, gains
        As in :func:`fly_nominal`.
    start : GravityTurn, optional
        The program whose other fields are kept and whose kick and bias start the solve
        (default :class:`GravityTurn`).
    max_iter : int, default 40
        The solve stops after ``3 max_iter`` evaluations.
    path_gain : float, default 1.5
        Path feedback gain of the returned program (:meth:`GravityTurn.with_nominal_path`).
    terminal_gain : float, optional
        Terminal guidance gain of the returned program (default: ``start``'s).
    progress : callable, optional
        Called with no argument after each flight of the solve (``lvctl target`` passes a
        progress bar's ``update``).

    Returns
    -------
    TargetingResult
        The targeted program (path table, vehicle hashes, terminal guidance if on), the
        target, the burnout state of its nominal flight, and the tries.

    Raises
    ------
    TargetingError
        When the iteration cannot meet the target (out of reach), with the tries.
    """
    from scipy.optimize import least_squares  # local: a simulation does not need scipy.optimize

    tgt = target if target is not None else BurnoutTarget()
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = start if start is not None else GravityTurn()
    term = prog.terminal_gain if terminal_gain is None else check_number("terminal_gain", terminal_gain, "nonneg")
    tried: list[dict[str, Any]] = []

    def evaluate(kick: float, bias: float) -> np.ndarray:
        r = fly_nominal(_open_loop_program(prog, float(kick), float(bias)), veh, controller, gains)
        if progress is not None:
            progress()
        if not r.success:
            tried.append({"kick_deg": math.degrees(kick), "bias_deg": math.degrees(bias),
                          "status": r.status})
            return np.array([np.nan, np.nan])
        b = burnout_state(r)
        tried.append({"kick_deg": math.degrees(kick), "bias_deg": math.degrees(bias),
                      "altitude_m": b["altitude_m"], "flight_path_angle_deg": b["flight_path_angle_deg"]})
        return np.array([b["altitude_m"], b["flight_path_angle_deg"]])

    goal = np.array([tgt.altitude_m, tgt.flight_path_angle_deg])
    scale = np.array([tgt.altitude_tol_m, tgt.fpa_tol_deg])
    lo = np.array([math.radians(0.2), -0.6])
    hi = np.array([math.radians(20.0), 0.6])
    z0 = np.clip(np.array([prog.kick_rad, prog.bias_rad]), lo + 1e-9, hi - 1e-9)

    def resid(z: np.ndarray) -> np.ndarray:
        y = evaluate(z[0], z[1])
        if not np.all(np.isfinite(y)):
            return np.array([1e3, 1e3])  # a failed flight: far from the goal
        return (y - goal) / scale

    sol = least_squares(resid, z0, bounds=(lo, hi), x_scale=np.array([0.01, 0.05]),
                        diff_step=np.array([1e-3, 1e-3]), xtol=1e-10, ftol=1e-10,
                        max_nfev=max_iter * 3)
    if not np.all(np.abs(sol.fun) <= 1.0):
        raise _out_of_reach(tgt, tried, goal, scale)
    pr = _targeted_program(prog, float(sol.x[0]), float(sol.x[1]), veh, controller, gains, path_gain,
                           term, tgt)
    return TargetingResult(pr, tgt, burnout_state(fly_nominal(pr, veh, controller, gains)), True, tried)


def _open_loop_program(prog: GravityTurn, kick: float, bias: float) -> GravityTurn:
    """``prog`` with this kick and bias, its path feedback and terminal guidance off (the
    program the targeting iterations fly)."""
    return replace(prog, kick_rad=kick, bias_rad=bias, path_gain=0.0,
                   nominal_path_t_s=(), nominal_path_angle_rad=(), terminal_gain=0.0)


def _targeted_program(prog: GravityTurn, kick: float, bias: float, veh: Vehicle, controller: str, gains: Any,
                      path_gain: float, term: float, tgt: BurnoutTarget) -> GravityTurn:
    """The program :func:`target_gravity_turn` returns for the solved kick and bias: the
    targeted flight's path as the path feedback's reference, the vehicle's hashes, and
    the terminal guidance with gain ``term`` when > 0 (``prog``'s own terminal fields if
    it has them on, else :meth:`GravityTurn.with_terminal_guidance`)."""
    pr = _open_loop_program(prog, kick, bias)
    r = fly_nominal(pr, veh, controller, gains)
    # the targeted flight's path becomes the reference of the path feedback
    pr = replace(pr.with_nominal_path(r, gain=path_gain), config_hash=veh.config_hash(), design_hash=veh.design_hash())
    if term > 0:
        pr = (replace(pr, terminal_gain=term) if prog.terminal_gain > 0
              else pr.with_terminal_guidance(veh, tgt, gain=term))
    return pr


def _out_of_reach(tgt: BurnoutTarget, tried: list[dict[str, Any]], goal: np.ndarray,
                  scale: np.ndarray) -> TargetingError:
    """The error of a target the solve did not meet, naming the closest flight of ``tried``
    (the sum of the two errors over their tolerances)."""
    best = min((t for t in tried if "altitude_m" in t),
               key=lambda t: abs(t["altitude_m"] - goal[0]) / scale[0] + abs(t["flight_path_angle_deg"] - goal[1]) / scale[1],
               default=None)
    return TargetingError(
        f"target altitude {tgt.altitude_m / 1000:.1f} km, flight-path angle "
        f"{tgt.flight_path_angle_deg:.2f} deg is out of reach of the pitch program "
        f"(kick in [0.2, 20] deg, bias in [-34, 34] deg) after {len(tried)} flights; closest: {best}",
        tried)


DEFAULT_PROGRAM = Path(__file__).resolve().parents[1] / "data" / "pitch_program_default.json"


def default_program() -> GravityTurn:
    """The built-in pitch program: the output of ``lvctl target`` for the default target
    on the built-in vehicle with the default PID schedule (re-checked by the tests).

    Returns
    -------
    GravityTurn
        The program of :data:`DEFAULT_PROGRAM`.
    """
    return GravityTurn.load(DEFAULT_PROGRAM)
