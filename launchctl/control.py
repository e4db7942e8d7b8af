"""Attitude control laws: PID and UIR, with gains fixed or scheduled in time.

Each law is a small object with explicit state (``state``), a ``step`` method for use
and testing from Python, and a ``kernel()`` that packs it for the compiled simulator
loop (:mod:`launchctl.core.fcs`, which holds the arithmetic: one implementation).

Loops (the paper's wiring, on body-axis errors, see :mod:`launchctl.core.fcs`):
loop 0 (x, Phi) -> xi, loop 1 (y, Theta) -> zeta, loop 2 (z, Psi) -> zeta_diff.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .core import fcs
from .errors import ConfigError
from .sim import Kernel

LOOPS = ("x", "y", "z")  # x: Phi -> xi, y: Theta -> zeta, z: Psi -> zeta_diff
PID_PARAMS = ("kp", "ki", "kd", "tf")
PID_UNITS = ("rad/rad", "rad/(rad s)", "rad/(rad/s)", "s")
UIR_PARAMS = ("k0", "k1", "k", "mu")
UIR_UNITS = ("1/s", "1/s", "rad", "rad/s")


@dataclass(frozen=True, eq=False)
class GainSchedule:
    """Gains per loop versus flight time, interpolated linearly (end values held).

    Attributes
    ----------
    t_s : numpy.ndarray (n,)
        Strictly increasing times, s.
    gains : numpy.ndarray (3, 4, n)
        ``gains[loop, param, i]``, the law's four parameters per loop (PID: kp, ki, kd,
        tf; UIR: k0, k1, k, mu).
    law : str
        ``pid`` or ``uir``.
    """

    t_s: np.ndarray
    gains: np.ndarray
    law: str = "pid"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.law not in ("pid", "uir"):
            raise ConfigError(f"gains.law must be 'pid' or 'uir', got {self.law!r}")
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        g = np.asarray(self.gains, dtype=float)
        if t.size < 1 or not np.all(np.isfinite(t)):
            raise ConfigError("gains.t_s must hold at least one finite time")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            i = int(np.argmin(np.diff(t)))
            raise ConfigError(f"gains.t_s must be strictly increasing in time, t[{i + 1}] = {t[i + 1]} <= t[{i}] = {t[i]}")
        if g.shape != (3, 4, t.size):
            raise ConfigError(f"gains.gains must have shape (3 loops, 4 params, {t.size} times), got {g.shape}")
        names = PID_PARAMS if self.law == "pid" else UIR_PARAMS
        for lp in range(3):
            for k in range(4):
                v = g[lp, k]
                key = f"gains.{LOOPS[lp]}.{names[k]}"
                if not np.all(np.isfinite(v)):
                    raise ConfigError(f"{key} must be finite")
                if self.law == "pid" and np.any(v < 0):
                    raise ConfigError(f"{key} must be >= 0, got {v.min():g}")
                if self.law == "uir" and np.any(v <= 0):
                    raise ConfigError(f"{key} must be > 0, got {v.min():g}")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "gains", g)

    @classmethod
    def constant(cls, per_loop: Sequence[Sequence[float]], law: str = "pid") -> GainSchedule:
        """Fixed gains: ``per_loop[loop] = (p0, p1, p2, p3)``."""
        g = np.asarray(per_loop, dtype=float)
        if g.shape != (3, 4):
            raise ConfigError(f"gains must be 3 loops x 4 params, got shape {g.shape}")
        return cls(np.array([0.0]), g[:, :, None].copy(), law)

    def at(self, t: float) -> np.ndarray:
        """Gains (3, 4) at time t."""
        out = np.empty((3, 4))
        for lp in range(3):
            for k in range(4):
                out[lp, k] = np.interp(t, self.t_s, self.gains[lp, k])
        return out

    def pack(self, u_max: float) -> np.ndarray:
        """The ``cparams`` array of :mod:`launchctl.core.fcs`."""
        n = self.t_s.size
        return np.concatenate(([float(n), float(u_max)], self.t_s, self.gains.reshape(-1)))


class _Law:
    code = fcs.FCS_HOLD
    law = ""
    n_state = 1

    def __init__(self, schedule: GainSchedule, u_max_rad: float) -> None:
        if schedule.law != self.law:
            raise ConfigError(f"a {type(self).__name__} needs a '{self.law}' gain schedule, got '{schedule.law}'")
        if not (isinstance(u_max_rad, int | float) and math.isfinite(u_max_rad) and u_max_rad > 0):
            raise ConfigError(f"u_max_rad must be > 0, got {u_max_rad!r}")
        self.schedule = schedule
        self.u_max_rad = float(u_max_rad)
        self._cparams = schedule.pack(self.u_max_rad)
        self.state = np.zeros(self.n_state)

    def reset(self) -> None:
        """Zero the internal state."""
        self.state[:] = 0.0

    def step(self, t: float, meas: Sequence[float], ref: Sequence[float], dt: float) -> np.ndarray:
        """One update from Python: nozzle commands (xi_cmd, zeta_cmd, zeta_diff), rad.

        Parameters
        ----------
        t : float
            Time, s.
        meas, ref : 6 floats
            (psi, theta, phi, p, q, r) measured and (psi, theta, phi, dpsi, dtheta, dphi)
            reference, rad and rad/s.
        dt : float
            Flight-computer period, s.
        """
        cmd = np.zeros(3)
        fcs.fcs_step(self.code, self._cparams, self.state, float(t), float(dt),
                     np.asarray(meas, dtype=float), np.asarray(ref, dtype=float), cmd)
        return cmd

    def kernel(self) -> Kernel:
        """Pack for the simulator (its state starts from a copy of ``state``)."""
        return Kernel(self.code, self._cparams.copy(), self.state.copy(), self.law)


class PIDController(_Law):
    """PID on body-axis attitude errors with filtered rate feedback and anti-windup.

    ``u = kp e + ki int(e) + kd LPF_tf(omega_ref - omega)``, limited to ``u_max_rad``;
    the integrator is clamped (not updated) while the output is saturated in the
    direction of the error. Parameters per loop: kp (rad/rad), ki (rad/(rad s)),
    kd (rad/(rad/s)), tf (s).
    """

    code = fcs.FCS_PID
    law = "pid"
    n_state = 7


class UIRController(_Law):
    """UIR: the conditional-integrator sliding-mode regulator (Seshagiri & Khalil 2005).

    ``s = k0 sigma + k1 e + de``, ``u = k sat(s/mu)``,
    ``dsigma/dt = -k0 sigma + mu sat(s/mu)``. Parameters per loop: k0 (1/s), k1 (1/s),
    k (rad), mu (rad/s).
    """

    code = fcs.FCS_UIR
    law = "uir"
    n_state = 3


def uir_from_pid(kp: float, ki: float, kd: float, k: float) -> tuple[float, float, float, float]:
    """UIR parameters whose boundary-layer law equals a PID (no derivative filter).

    Inside ``|s| < mu`` the UIR is ``(k/mu)[(k0 + k1) e + k0 k1 int(e) + de]``, so
    ``k/mu = kd``, ``k0 + k1 = kp/kd``, ``k0 k1 = ki/kd``: k0 and k1 are the roots of
    ``z^2 - (kp/kd) z + ki/kd``. They must be real: ``kp^2 >= 4 ki kd``.

    Returns
    -------
    (k0, k1, k, mu)
    """
    if kd <= 0 or kp <= 0 or ki <= 0 or k <= 0:
        raise ConfigError("uir_from_pid needs kp, ki, kd, k > 0")
    a = kp / kd
    b = ki / kd
    disc = a * a - 4.0 * b
    if disc < 0:
        raise ConfigError(f"uir_from_pid: kp^2 must be >= 4 ki kd for real surface roots, got {kp**2:g} < {4 * ki * kd:g}")
    r = math.sqrt(disc)
    k0 = 0.5 * (a - r)
    k1 = 0.5 * (a + r)
    return k0, k1, k, k / kd


def make_controller(name: str, schedule: GainSchedule, u_max_rad: float) -> _Law:
    """``pid`` or ``uir`` controller from a schedule."""
    if name == "pid":
        return PIDController(schedule, u_max_rad)
    if name == "uir":
        return UIRController(schedule, u_max_rad)
    raise ConfigError(f"controller must be 'pid' or 'uir', got {name!r}")


GAINS_KIND = "launchctl.gains"


def save_gains(schedule: GainSchedule, path, extra: dict | None = None) -> None:
    """Write a gain schedule as JSON (atomically); ``extra`` adds provenance keys."""
    import json

    from .io import atomic_write_text

    names = PID_PARAMS if schedule.law == "pid" else UIR_PARAMS
    units = PID_UNITS if schedule.law == "pid" else UIR_UNITS
    from .provenance import record

    doc = {"kind": GAINS_KIND, "version": 1, "law": schedule.law, **record(),
           "t_s": schedule.t_s.tolist(),
           "units": dict(zip(names, units, strict=True)),
           "loops": {LOOPS[lp]: {names[k]: schedule.gains[lp, k].tolist() for k in range(4)}
                     for lp in range(3)}}
    if schedule.meta:
        # the configuration hash is written once, at the top level (where load_gains reads it)
        doc["meta"] = {k: v for k, v in schedule.meta.items() if k != "config_hash"}
        if schedule.meta.get("config_hash"):
            doc["config_hash"] = schedule.meta["config_hash"]
    if extra:
        doc.update(extra)
    atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


#: Most times a gain schedule may hold (a designed schedule has ~50; the bound keeps a
#: hostile file from allocating more than ~10 MB of gains).
MAX_GAIN_TIMES = 100_000


def load_gains(path) -> GainSchedule:
    """Read a gains file written by :func:`save_gains`; every problem is a ConfigError.

    The file must be a regular file of at most :data:`launchctl.io.MAX_JSON_ARTIFACT_BYTES`
    (16 MiB) holding one JSON object; the message of every error names the file.
    """
    from .io import MAX_JSON_ARTIFACT_BYTES, read_json

    doc = read_json(path, "gains file", MAX_JSON_ARTIFACT_BYTES)
    try:
        return gains_from_dict(doc, str(path))
    except ConfigError as exc:
        if str(path) in exc.message:
            raise
        raise ConfigError(f"gains file {str(path)!r}: {exc.message}") from None


def gains_from_dict(doc: dict, where: str = "gains") -> GainSchedule:
    """Validate and build a :class:`GainSchedule` from its JSON form."""
    import json

    if doc.get("kind") != GAINS_KIND:
        raise ConfigError(f"{where}: kind must be {GAINS_KIND!r}, got {doc.get('kind')!r}")
    law = doc.get("law")
    if law not in ("pid", "uir"):
        raise ConfigError(f"gains.law must be 'pid' or 'uir', got {law!r}")
    t = doc.get("t_s")
    if not isinstance(t, list) or not t:
        raise ConfigError("gains.t_s must be a non-empty list of times in s")
    if len(t) > MAX_GAIN_TIMES:
        raise ConfigError(f"gains.t_s must hold at most {MAX_GAIN_TIMES} times, got {len(t)}")
    from .config import check_number

    for i, v in enumerate(t):
        check_number(f"gains.t_s[{i}]", v, "any")
    loops = doc.get("loops")
    if not isinstance(loops, dict):
        raise ConfigError("gains.loops is missing (it must map x, y, z to their gains)")
    names = PID_PARAMS if law == "pid" else UIR_PARAMS
    units = doc.get("units")
    if units is not None:
        want = dict(zip(names, PID_UNITS if law == "pid" else UIR_UNITS, strict=True))
        if not isinstance(units, dict) or units != want:
            raise ConfigError(f"gains.units must be {want} (SI), got {units!r}")
    for k in loops:
        if k not in LOOPS:
            raise ConfigError(f"gains.loops.{k} is not a known loop (known: x, y, z)")
    g = np.empty((3, 4, len(t)))
    for lp, ln in enumerate(LOOPS):
        if ln not in loops:
            raise ConfigError(f"gains.loops.{ln} is missing")
        d = loops[ln]
        if not isinstance(d, dict):
            raise ConfigError(f"gains.loops.{ln} must be a table of {', '.join(names)}")
        for k in d:
            if k not in names:
                raise ConfigError(f"gains.loops.{ln}.{k} is not a known {law} gain (known: {', '.join(names)})")
        for k, nm in enumerate(names):
            key = f"gains.{ln}.{nm}"
            v = d.get(nm)
            if v is None:
                raise ConfigError(f"{key} is missing")
            if not isinstance(v, list) or len(v) != len(t):
                raise ConfigError(f"{key} must be a list of {len(t)} values (one per time in gains.t_s)")
            for i, x in enumerate(v):
                check_number(f"{key}[{i}]", x, "any")
            g[lp, k] = v
    meta = dict(doc.get("meta") or {}) if isinstance(doc.get("meta") or {}, dict) else {"meta": doc.get("meta")}
    if isinstance(doc.get("config_hash"), str):
        meta["config_hash"] = doc["config_hash"]  # the vehicle configuration it was designed for
    try:
        json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError):
        raise ConfigError("gains.meta must be plain JSON data without NaN or infinity") from None
    return GainSchedule(np.asarray(t, dtype=float), g, law, meta=meta if isinstance(meta, dict) else {"meta": meta})
