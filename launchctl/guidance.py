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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .config import Vehicle, check_number, load_vehicle
from .core import fcs
from .core.model import mass_properties, pack_params
from .errors import ConfigError, TargetingError
from .sim import GuidanceKernel, SimResult, simulate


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
    Without wind both directions coincide.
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
    path_gain: float = 0.0
    nominal_path_t_s: tuple[float, ...] = ()
    nominal_path_angle_rad: tuple[float, ...] = ()
    config_hash: str = field(default="", compare=False)  # the vehicle it was targeted on (provenance)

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

    @property
    def transient_end_s(self) -> float:
        """End of the pitch-over and blend onto the velocity, s."""
        return self.t_kick_s + self.pitchover_s + self.blend_s

    def kernel(self) -> GuidanceKernel:
        g = np.array([self.t_kick_s, self.kick_rad, self.pitchover_s, self.blend_s,
                      self.q_exo_Pa, self.bias_rad, self.bias_ramp_s, math.nan, 0.0,
                      self.crossrange_omega_rad_s, self.crossrange_tilt_limit_rad,
                      math.inf, 0.0, 0.0, 0.0, self.crossrange_load_relief, self.pitch_load_relief])
        if self.path_gain > 0 and len(self.nominal_path_t_s) >= 2:
            g = np.concatenate((g, [self.path_gain, float(len(self.nominal_path_t_s))],
                                self.nominal_path_t_s, self.nominal_path_angle_rad))
        return GuidanceKernel(fcs.GUID_GRAVITY_TURN, g)

    def with_nominal_path(self, r: SimResult, gain: float = 1.5, every_s: float = 1.0) -> GravityTurn:
        """This program with path feedback on the inertial path angle of the flight ``r``."""
        keep = np.concatenate(([True], np.diff(r.t) > 1e-9))
        t = r.t[keep]
        tt = np.arange(0.0, t[-1], every_s)
        gam = np.interp(tt, t, np.arctan2(r.x[keep, 4], r.x[keep, 5]))
        return replace(self, path_gain=float(gain), nominal_path_t_s=tuple(float(v) for v in tt),
                       nominal_path_angle_rad=tuple(float(v) for v in gam))

    def with_step(self, t_s: float, step_rad: tuple[float, float, float]) -> GuidanceKernel:
        """This program with a reference step (psi, theta, phi) added from ``t_s`` on."""
        k = self.kernel()
        g = k.gparams.copy()
        g[11] = t_s
        g[12:15] = step_rad
        return GuidanceKernel(k.guid_code, g)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("config_hash")
        d["nominal_path_t_s"] = list(self.nominal_path_t_s)
        d["nominal_path_angle_rad"] = list(self.nominal_path_angle_rad)
        return d

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write the pitch program as JSON (atomically)."""
        from .io import atomic_write_text
        from .provenance import record

        doc: dict[str, Any] = {"kind": "launchctl.pitch_program", "version": 1, "gravity_turn": self.to_dict(),
                               **record()}
        if self.config_hash:
            doc["config_hash"] = self.config_hash
        if extra:
            doc.update(extra)
        atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> GravityTurn:
        """Read a pitch program written by :meth:`save`."""
        from .io import read_json

        doc = read_json(path, "pitch program")
        if doc.get("kind") != "launchctl.pitch_program" or not isinstance(doc.get("gravity_turn"), dict):
            raise ConfigError(f"{path}: not a launchctl pitch program (kind must be launchctl.pitch_program)")
        g = doc["gravity_turn"]
        known = {f for f in cls.__dataclass_fields__} - {"config_hash"}
        for k in g:
            if k not in known:
                raise ConfigError(f"guidance.{k} is not a known key (known: {', '.join(sorted(known))})")
        for k in known:
            if k not in g:
                raise ConfigError(f"guidance.{k} is missing")
        vals: dict[str, Any] = {}
        for k in known:
            v = g[k]
            if k.startswith("nominal_path"):
                if not isinstance(v, list):
                    raise ConfigError(f"guidance.{k} must be a list of numbers")
                vals[k] = tuple(check_number(f"guidance.{k}[{i}]", x, "any") for i, x in enumerate(v))
            else:
                vals[k] = check_number(f"guidance.{k}", v, "any")
        ch = doc.get("config_hash")
        return cls(**vals, config_hash=ch if isinstance(ch, str) else "")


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
        return GuidanceKernel(fcs.GUID_TABLE, np.concatenate(([float(self.t_s.size)], self.t_s,
                                                                self.euler_rad.T.reshape(-1))))

    def with_step(self, t_s: float, step_rad: tuple[float, float, float]) -> GuidanceKernel:
        """This table with a reference step (psi, theta, phi) added from ``t_s`` on."""
        k = self.kernel()
        return GuidanceKernel(k.guid_code, np.concatenate((k.gparams, [t_s, *step_rad])))

    @classmethod
    def from_result(cls, r: SimResult) -> TableGuidance:
        """The reference a run flew, as a table (guidance frozen in time)."""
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
        check_number("target.altitude_m", self.altitude_m, "pos")
        check_number("target.flight_path_angle_deg", self.flight_path_angle_deg, "any")
        check_number("target.altitude_tol_m", self.altitude_tol_m, "pos")
        check_number("target.fpa_tol_deg", self.fpa_tol_deg, "pos")
        if not 0.0 < self.flight_path_angle_deg < 90.0:
            raise ConfigError(f"target.flight_path_angle_deg must be inside (0, 90) deg, got {self.flight_path_angle_deg}")


def burnout_state(r: SimResult) -> dict[str, float]:
    """Altitude, speeds and flight-path angle (above the horizontal) at the end of a run."""
    v = r.x[-1, 3:6]
    vh = math.hypot(v[0], v[1])
    return {"altitude_m": float(r.x[-1, 2]), "speed_mps": float(np.linalg.norm(v)),
            "horizontal_speed_mps": vh, "vertical_speed_mps": float(v[2]),
            "flight_path_angle_deg": math.degrees(math.atan2(v[2], vh)),
            "downrange_m": float(r.x[-1, 1])}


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
    layer (:func:`launchctl.control.uir_from_pid`) with ``k`` = the nozzle limit.
    """
    from .control import GainSchedule, uir_from_pid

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
            if law == "pid":
                g[lp, :, i] = (kp, ki, kd, tf_s)
            else:
                g[lp, :, i] = uir_from_pid(kp, ki, kd, veh.nozzle.max_deflection_rad)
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
        return {"program": self.program.to_dict(), "target": asdict(self.target),
                "achieved": self.achieved, "converged": self.converged,
                "iterations": self.iterations}


def fly_nominal(program: GravityTurn, vehicle: Vehicle | None = None, controller: str = "pid",
                gains=None, until: str | float = "burnout", **kw: Any) -> SimResult:
    """The nominal closed-loop flight (no disturbances) of a pitch program."""
    from .control import make_controller

    veh = vehicle if vehicle is not None else load_vehicle()
    sched = gains if gains is not None else default_gains(veh, controller)
    ctrl = make_controller(controller, sched, veh.nozzle.max_deflection_rad)
    return simulate(veh, controller=ctrl, guidance=program, until=until, **kw)


def target_gravity_turn(target: BurnoutTarget | None = None, vehicle: Vehicle | None = None,
                        controller: str = "pid", gains=None, start: GravityTurn | None = None,
                        max_iter: int = 40, path_gain: float = 1.5) -> TargetingResult:
    """Tune the kick angle and the exo-atmospheric bias so the nominal flight meets ``target``.

    A bounded trust-region least-squares solve (``scipy.optimize.least_squares``) on
    (kick_rad, bias_rad) of the burnout altitude and flight-path angle errors, each
    scaled by its tolerance; every evaluation is a full nominal closed-loop nonlinear
    flight and is recorded in ``iterations``. Success means both errors within their
    tolerances.

    Raises
    ------
    TargetingError
        When the iteration cannot meet the target (out of reach), with the tries.
    """
    from scipy.optimize import least_squares  # local: a simulation does not need scipy.optimize

    tgt = target if target is not None else BurnoutTarget()
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = start if start is not None else GravityTurn()
    tried: list[dict[str, Any]] = []

    def evaluate(kick: float, bias: float) -> np.ndarray:
        pr = replace(prog, kick_rad=float(kick), bias_rad=float(bias), path_gain=0.0,
                     nominal_path_t_s=(), nominal_path_angle_rad=())
        r = fly_nominal(pr, veh, controller, gains)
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
    if np.all(np.abs(sol.fun) <= 1.0):
        pr = replace(prog, kick_rad=float(sol.x[0]), bias_rad=float(sol.x[1]), path_gain=0.0,
                     nominal_path_t_s=(), nominal_path_angle_rad=())
        r = fly_nominal(pr, veh, controller, gains)
        # the targeted flight's path becomes the reference of the path feedback
        pr = replace(pr.with_nominal_path(r, gain=path_gain), config_hash=veh.config_hash())
        return TargetingResult(pr, tgt, burnout_state(fly_nominal(pr, veh, controller, gains)), True, tried)
    best = min((t for t in tried if "altitude_m" in t),
               key=lambda t: abs(t["altitude_m"] - goal[0]) / scale[0] + abs(t["flight_path_angle_deg"] - goal[1]) / scale[1],
               default=None)
    raise TargetingError(
        f"target altitude {tgt.altitude_m / 1000:.1f} km, flight-path angle "
        f"{tgt.flight_path_angle_deg:.2f} deg is out of reach of the pitch program "
        f"(kick in [0.2, 20] deg, bias in [-34, 34] deg) after {len(tried)} flights; closest: {best}",
        tried)


DEFAULT_PROGRAM = Path(__file__).parent / "data" / "pitch_program_default.json"


def default_program() -> GravityTurn:
    """The built-in pitch program: the output of ``lvctl target`` for the default target
    on the built-in vehicle with the default PID schedule (re-checked by the tests)."""
    return GravityTurn.load(DEFAULT_PROGRAM)
