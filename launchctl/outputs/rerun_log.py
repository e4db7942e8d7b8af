"""Rerun recordings of a flight: the one module of launchctl that talks to Rerun.

:func:`write_rrd` turns a :class:`launchctl.flight.sim.SimResult` (plus, optionally, a Kalman
filter's estimate and sensor samples) into a Rerun ``.rrd`` file that the Rerun viewer
opens with ``rerun flight.rrd``; :func:`read_rrd_scalars`, :func:`read_rrd_components`
and :func:`read_rrd_meta` read such a file back with Rerun's own reader
(``rerun.chunk.RrdReader``, pyarrow only, no pandas).

The file is written atomically: the recording is built in memory (Rerun's memory sink),
then written to a hidden temporary file in the target's folder, which is renamed over
the target (:func:`os.replace`) once it is complete and synced
(:func:`launchctl.io.atomic_write_bytes`). A run that fails halfway leaves any previous
version of the target untouched. (Rerun's own file sink is not used: with rerun-sdk 0.41
its ``save`` can deadlock when the disk is full.) A target whose folder does
not exist or cannot be written is a :class:`~launchctl.errors.ConfigError`, raised
before anything else is done.

Rerun is imported on first use only (it takes about half a second), so importing this
module costs nothing.

Timeline
--------
All time-varying data is on one *duration* timeline, ``flight_time`` (s since lift-off,
the simulator's ``t``; stored as integer nanoseconds). Time series are sent as whole
columns (``send_columns``), one chunk per entity, several series per entity (one (n, k)
batch); the 3D scene is downsampled to ``scene_rate_hz`` (default 10 Hz, always
including the first and last sample).

Precision and rate
------------------
Rerun's scalars are float64. The simulator's state and reference (``attitude/<angle>_deg``
``true`` and ``ref``, ``rates/body_degps``, ``trajectory/position_km``, ``mass/mass_kg``)
are stored exactly, bit for bit. Every other scalar series is rounded to float32
precision first (``f32`` below; a relative resolution of 6e-8, e.g. 5e-6 deg at 90 deg,
6e-12 rad on a 1e-4 rad filter error), which the file's compression stores in about 6
instead of 8 bytes per value.

Every series has one sample per sample of its time axis, except the slowly varying ones
(``slow`` below): those have the samples of :func:`slow_indices`, 10 Hz
(``SLOW_RATE_HZ``: the first sample of every 0.1 s, and the last) and all samples of any
0.1 s where the straight line between those misses one by more than a tolerance: 1e-4 of
the series' range (``SLOW_RANGE_TOL``) for the simulator's signals, 1 % of the 3-sigma
bound (``SLOW_SIGMA_TOL``) for the filter's bounds and the true gyro bias. So the line
the viewer draws is within that tolerance of every sample.

Entities (series names in brackets)
-----------------------------------
============================================  ======  ================================================
entity                                        unit    series / content
============================================  ======  ================================================
``attitude/psi_deg``                          deg     [true, ref] (+ est, f32), roll about the long axis
``attitude/theta_deg``                        deg     [true, ref] (+ est, f32), tilt
``attitude/phi_deg``                          deg     [true, ref] (+ est, f32), tilt
``errors/angle_deg``                          deg     [psi, theta, phi]: reference minus true, wrapped; f32
``errors/error_index_deg_s``                  deg s   [error_index] (the paper's cumulative index); f32, slow
``rates/body_degps``                          deg/s   [p, q, r] body rates
``nozzles/deflection_deg``                    deg     [xi_cmd, zeta_cmd, zeta_diff_cmd] (the held commands),
                                                      then [<nozzle>_demand, <nozzle>_servo, <nozzle>_actual]
                                                      for xi, zeta_L, zeta_R (``NOZZLE_SERIES``); f32
``aero/alpha_deg``                            deg     [alpha] angle of attack; f32
``aero/mach``                                 --      [mach]; f32, slow
``aero/dynamic_pressure_kPa``                 kPa     [q]; f32, slow
``forces/aero_kN``                            kN      [lift, drag]; f32
``forces/thrust_kN``                          kN      [total, left, right]; f32
``mass/mass_kg``                              kg      [mass]
``mass/cg_m``                                 m       [cg] station from the base; f32, slow
``mass/inertia_kgm2``                         kg m^2  [J_s, J_zz]; f32, slow
``trajectory/position_km``                    km      [x_E, y_E, z_E] (cross-range, downrange, altitude)
``structure/slosh_deg``                       deg     [ox_x, ox_y, fu_x, fu_y] slosh pendulum angles (with slosh or
                                                      bending on, issue 17); f32
``structure/modal``                           m kg^0.5  [eta_x1 .. eta_y3] bending modal coordinates (idem); f32
``estimate/euler_deg``                        deg     [psi, theta, phi] at the filter's times (if given); f32
``estimate/rates_degps``                      deg/s   [p, q, r] at the filter's times (if given); f32
``estimate/bias_degps``                       deg/s   [bx, by, bz] at the filter's times (if given); f32
``estimate/error_deg``                        deg     [psi, theta, phi] estimate minus true (if given); f32
``estimate/attitude_error/error_B_rad``       rad     [x, y, z] body axes: true minus estimated (1)
``estimate/attitude_error/bounds_3sigma_B_rad``  rad  [x_plus, x_minus, y_plus, y_minus, z_plus, z_minus]:
                                                      the filter's +-3 sigma (1), slow
``estimate/gyro_bias/error_B_rad_s``          rad/s   [x, y, z] true minus estimated gyro bias (1)
``estimate/gyro_bias/bounds_3sigma_B_rad_s``  rad/s   [x_plus, x_minus, ...] +-3 sigma (1), slow
``estimate/gyro_bias/true_B_rad_s``           rad/s   [x, y, z] the true bias (estimate + error) (1), slow
``estimate/misalignment_error/error_B_rad``   rad     [x, y, z] the attitude sensor's misalignment error (1)
``estimate/misalignment_error/bounds_3sigma_B_rad``  rad  [x_plus, x_minus, ...] +-3 sigma (1), slow
``estimate/nees``                             --      [nees] (1)
``estimate/<key>``                            as given  any other estimate key (if given); f32
``sensors/gyro/omega_B_rad_s``                rad/s   [x, y, z] the raw gyro samples, every tick (1)
``sensors/attitude/q_EB``                     --      [q0, q1, q2, q3] the raw attitude measurements (1)
``sensors/attitude/euler_rad``                rad     [psi, theta, phi] their Euler angles (1)
``sensors/<key>``                             as given  one entity per sensor key (if given); f32
``world``                                     --      static view coordinates: right-handed, Z up
``world/trajectory``                          m       static ``LineStrips3D``: one strip, the path
``world/vehicle``                             m       ``Transform3D``: translation r_E and rotation q_EB
``world/vehicle/body``                        m       ``Boxes3D`` in body axes: the vehicle (L x D), centre
                                                      moving with the CG; static ``TransformAxes3D``
``world/vectors/velocity``                    m       ``Arrows3D``: direction of v_E, ``arrow_length_m`` long
``world/vectors/body_axis``                   m       ``Arrows3D``: body z (the nose), ``arrow_length_m`` long
``world/vectors/lift``                        m       ``Arrows3D``: lift, ``arrow_length_m`` x |L| / max |L|
``meta``                                      --      static ``TextDocument`` (markdown): run metadata
============================================  ======  ================================================

The 3D scene is in metres in the local launch frame (earth frame ``E``: origin at the
pad, X cross-range, Y downrange, Z up), stored as float32 by Rerun (about 1 cm
resolution at 100 km). The rotation of ``world/vehicle`` is ``q_EB`` (body to earth)
converted to Rerun's scalar-last ``xyzw``; the arrows start at the vehicle position
and are drawn in earth axes.

(1) from the flight computer's diagnostics in the ``estimate``
(:meth:`~launchctl.flight.flight_computer.EstimatingFlightComputer.estimate_history` with
``diagnostics=True``: ``errors``, ``sigmas``, ``nees``, ``gyro``, ``att_meas``), on the
filter's time axis (the attitude measurements at their own ticks only), in the units
recorded (rad, rad/s), f32.

With an ``estimate``, the third series ``est`` of ``attitude/<angle>_deg`` is the
estimate held (zero-order hold, as the flight computer sees it) onto the simulator's
time axis: exact when both time axes coincide, NaN before the filter's first sample
and after its last. The raw estimate is in ``estimate/...`` on its own time axis.
Without an estimate the attitude entities have two series only.

In ``nozzles/deflection_deg``, ``<nozzle>_demand`` is the servo input after the command
mixing (``zeta_L = zeta_cmd + zeta_diff / 2``, ``zeta_R = zeta_cmd - zeta_diff / 2``) and
the deflection limit; ``<nozzle>_servo`` is the servo state (before vibration) and
``<nozzle>_actual`` the deflection that acts on the vehicle (with vibration). The stored
viewer layout shows each nozzle, and the commands, in a view of its own (the other series
hidden with ``SeriesLines:visible_series``), and the filter's error and bounds per group
and body axis likewise.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import json
import math
import os
import platform
import re
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from launchctl.errors import ConfigError
from launchctl.io import atomic_write_bytes, inf_as_text, json_walk

if TYPE_CHECKING:  # pragma: no cover
    from launchctl.flight.sim import SimResult
    from launchctl.vehicle.config import Vehicle
    from launchctl.verify.verification import VerificationRun

TIMELINE = "flight_time"
SCENE_RATE_HZ = 10.0
#: slowly varying series (the filter's 3-sigma bounds, the true gyro bias, the mass properties, ...)
#: are logged at this rate, and at every sample where the line between those misses (:func:`slow_indices`)
SLOW_RATE_HZ = 10.0
#: ... by more than this share of the bound (3-sigma bounds, true gyro bias: of the 3-sigma bound)
SLOW_SIGMA_TOL = 0.01
#: ... by more than this share of the series' range (the simulator's slowly varying aux signals)
SLOW_RANGE_TOL = 1e-4
ANGLES = ("psi", "theta", "phi")
_KEY_RE = re.compile(r"^[A-Za-z0-9_]+$")
_ESTIMATE_KEYS = ("t", "euler", "rates", "bias")
#: the flight computer's diagnostics (:meth:`EstimatingFlightComputer.estimate_history`) and
#: their widths: logged under named entities with units (:func:`_fc_series`), not as given
_FC_KEYS = {"nees": 1, "errors": 9, "sigmas": 9, "gyro": 3, "att_meas": 4}
AXES = ("x", "y", "z")
NOZZLES = ("xi", "zeta_L", "zeta_R")
_NOZZLE_SERIES = ("demand", "servo", "actual")
_COMMANDS = ("xi_cmd", "zeta_cmd", "zeta_diff_cmd")
#: the series of ``nozzles/deflection_deg``: the held commands, then per nozzle demand, servo, actual
NOZZLE_SERIES = _COMMANDS + tuple(f"{nz}_{k}" for nz in NOZZLES for k in _NOZZLE_SERIES)
#: the filter's error-state groups: (entity name, unit suffix, first column in errors/sigmas)
_FILTER_GROUPS = (("attitude_error", "rad", 0), ("gyro_bias", "rad_s", 3), ("misalignment_error", "rad", 6))

# series colours (RGB): true, reference, estimate; and a palette for other series
_C_TRUE, _C_REF, _C_EST = (31, 119, 180), (150, 150, 150), (255, 127, 14)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75))
_AXIS_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # body x, y, z: red, green, blue


# ----------------------------------------------------------------------- target checks
def check_rrd_target(path: str | os.PathLike[str]) -> Path:
    """The ``.rrd`` target made absolute; :class:`ConfigError` (naming the path) if its
    folder does not exist, is not a folder or is not writable, or if it is a directory.

    :func:`write_rrd` calls this first; callers may call it before a long run.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file to be written.

    Returns
    -------
    pathlib.Path
        The absolute path.

    Raises
    ------
    ConfigError
        Not a path, a directory, or a missing, non-folder or non-writable parent folder.
    """
    try:
        p = Path(os.fspath(path))
    except TypeError:
        raise ConfigError(f"rerun output path must be a str or path, got {path!r}") from None
    p = p.absolute()
    folder = p.parent
    if p.is_dir():
        raise ConfigError(f"rerun output {p}: is a directory")
    if not folder.exists():
        raise ConfigError(f"rerun output {p}: folder {folder} does not exist")
    if not folder.is_dir():
        raise ConfigError(f"rerun output {p}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"rerun output {p}: folder {folder} is not writable")
    return p


# ----------------------------------------------------------------------- input checks
def _as_1d(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ConfigError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    return a


def _check_times(name: str, t: np.ndarray) -> None:
    if not np.all(np.isfinite(t)):
        raise ConfigError(f"{name} must be finite")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ConfigError(f"{name} must be strictly increasing")


def _as_2d(name: str, v: Any, n: int, k: int | None = None) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != n or (k is not None and a.shape[1] != k):
        want = f"({n}, {k})" if k is not None else f"({n},) or ({n}, k)"
        raise ConfigError(f"{name} must have shape {want}, got {np.shape(v)}")
    return np.ascontiguousarray(a)


def _check_result(result: SimResult) -> None:
    for attr in ("t", "x", "euler", "ref", "cmd", "aux"):
        if not hasattr(result, attr):
            raise ConfigError(f"result must be a launchctl.flight.sim.SimResult (missing .{attr})")
    t = _as_1d("result.t", result.t)
    _check_times("result.t", t)
    n = t.size
    x = _as_2d("result.x", result.x, n)
    if x.shape[1] not in (16, 36):
        raise ConfigError(f"result.x must have 16 columns (rigid) or 36 (slosh and bending), got {x.shape[1]}")
    _as_2d("result.euler", result.euler, n, 3)
    _as_2d("result.ref", result.ref, n, 6)
    _as_2d("result.cmd", result.cmd, n, 3)


def _check_estimate(estimate: Mapping[str, Any] | None) -> dict[str, np.ndarray] | None:
    if estimate is None:
        return None
    if not isinstance(estimate, Mapping):
        raise ConfigError(f"estimate must be a dict, got {type(estimate).__name__}")
    if "t" not in estimate:
        raise ConfigError("estimate: key 't' (the filter's times, s) is required")
    t = _as_1d("estimate['t']", estimate["t"])
    _check_times("estimate['t']", t)
    out = {"t": t}
    for k in _ESTIMATE_KEYS[1:]:
        if estimate.get(k) is not None:
            out[k] = _as_2d(f"estimate[{k!r}]", estimate[k], t.size, 3)
    # the flight computer's diagnostics: fixed widths (empty: diagnostics off, skipped)
    for k, width in _FC_KEYS.items():
        v = estimate.get(k)
        if v is not None and np.size(v) > 0:
            out[k] = _as_2d(f"estimate[{k!r}]", v, t.size, width)
    # other keys (e.g. the flight computer's nees, errors, sigmas): logged as given when
    # they have one row per estimate time; empty arrays (diagnostics off) are skipped
    for k, v in estimate.items():
        if k in _ESTIMATE_KEYS or k in _FC_KEYS or v is None:
            continue
        if not isinstance(k, str) or not _KEY_RE.match(k):
            raise ConfigError(f"estimate: key {k!r} must be letters, digits and '_'")
        if np.size(v) == 0:
            continue
        out[k] = _as_2d(f"estimate[{k!r}]", v, t.size)
    return out


def _check_sensors(sensors: Mapping[str, Any] | None) -> list[tuple[str, np.ndarray, np.ndarray, list[str]]]:
    """[(key, t, values (m, k), names)] from the ``sensors`` argument."""
    if sensors is None:
        return []
    if not isinstance(sensors, Mapping):
        raise ConfigError(f"sensors must be a dict, got {type(sensors).__name__}")
    shared_t = None
    if sensors.get("t") is not None:
        shared_t = _as_1d("sensors['t']", sensors["t"])
        _check_times("sensors['t']", shared_t)
    out = []
    for key, val in sensors.items():
        if key == "t":
            continue
        if not isinstance(key, str) or not _KEY_RE.match(key):
            raise ConfigError(f"sensors: key {key!r} must be letters, digits and '_'")
        if isinstance(val, Mapping):
            if "t" not in val or "values" not in val:
                raise ConfigError(f"sensors[{key!r}] must hold 't' and 'values'")
            t = _as_1d(f"sensors[{key!r}]['t']", val["t"])
            _check_times(f"sensors[{key!r}]['t']", t)
            v = _as_2d(f"sensors[{key!r}]['values']", val["values"], t.size)
            names = list(val.get("names") or [str(i) for i in range(v.shape[1])])
        else:
            if shared_t is None:
                raise ConfigError(f"sensors[{key!r}]: no time axis (give sensors['t'] or a dict "
                                  "with 't' and 'values')")
            t = shared_t
            v = _as_2d(f"sensors[{key!r}]", val, t.size)
            names = [key] if v.shape[1] == 1 else [str(i) for i in range(v.shape[1])]
        if len(names) != v.shape[1]:
            raise ConfigError(f"sensors[{key!r}]: {len(names)} names for {v.shape[1]} columns")
        out.append((key, t, v, [str(s) for s in names]))
    return out


# ----------------------------------------------------------------------- helpers
def _ns(t: np.ndarray) -> np.ndarray:
    """Seconds -> int64 nanoseconds as numpy timedelta64 (rounded, not truncated)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def scene_indices(t: np.ndarray, rate_hz: float | None = SCENE_RATE_HZ) -> np.ndarray:
    """Indices of the samples kept for the 3D scene: the first sample of every
    ``1 / rate_hz`` interval, plus the last sample. ``rate_hz`` None or <= 0: all.

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Sample times, s, increasing.
    rate_hz : float or None, default SCENE_RATE_HZ
        Rate of the kept samples, Hz.

    Returns
    -------
    numpy.ndarray of int
        Increasing indices into ``t``.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if rate_hz is None or rate_hz <= 0 or n < 2:
        return np.arange(n)
    k = np.floor(t * rate_hz + 1e-6)
    idx = np.flatnonzero(np.r_[True, np.diff(k) > 0])
    if idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    return idx


def _hold(t_src: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples ``v`` at ``t_src`` onto ``t`` (NaN outside the span)."""
    idx = np.searchsorted(t_src, t + 1e-9, side="right") - 1
    step = float(np.median(np.diff(t_src))) if t_src.size > 1 else 0.0
    ok = (idx >= 0) & (t <= t_src[-1] + step + 1e-9)
    out = np.full((t.size,) + v.shape[1:], np.nan)
    out[ok] = v[idx[ok]]
    return out


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _versions() -> dict[str, str]:
    from launchctl import __version__

    out = {"launchctl": __version__, "python": platform.python_version()}
    for dist in ("rerun-sdk", "numpy", "numba", "scipy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:  # pragma: no cover
            out[dist] = "not installed"
    return out


def _meta_leaf(v: Any) -> Any:
    """A scalar of the metadata: JSON scalars kept (+-inf as text, NaN as None), others as text."""
    if v is None or isinstance(v, bool | int | float | str):
        return inf_as_text(v)
    return str(v)


def _jsonable(v: Any) -> Any:
    """The metadata as JSON data (numpy arrays and other objects as their text)."""
    return json_walk(v, _meta_leaf, mappings=Mapping, arrays=False)


def run_metadata(result: SimResult, extra_meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The metadata written at ``meta``: status, message, seed, config hash, versions, ...

    Parameters
    ----------
    result : SimResult
        The run (an attribute it lacks is None, or empty for ``events`` and ``sim``).
    extra_meta : mapping, optional
        More key/values, stored under ``extra``.

    Returns
    -------
    dict of str to object
        JSON data: ``status``, ``success``, ``message``, ``seed``, ``config_hash``,
        ``disturbances``, ``until``, ``t_final_s``, ``n_samples``, ``events``, ``sim`` (the
        result's ``meta``), ``versions``, ``command`` and ``extra``; arrays and other
        objects as their text, NaN as None, infinities as ``"inf"``/``"-inf"``.
    """
    meta = {
        "status": getattr(result, "status", None),
        "success": getattr(result, "success", None),
        "message": getattr(result, "message", None),
        "seed": getattr(result, "seed", None),
        "config_hash": getattr(result, "config_hash", None),
        "disturbances": getattr(result, "disturbances", None),
        "until": getattr(result, "until", None),
        "t_final_s": getattr(result, "t_final_s", None),
        "n_samples": int(np.asarray(result.t).size),
        "events": getattr(result, "events", {}),
        "sim": getattr(result, "meta", {}),
        "versions": _versions(),
        "command": __import__("launchctl.provenance", fromlist=["command"]).command(),
    }
    if extra_meta:
        meta["extra"] = dict(extra_meta)
    return _jsonable(meta)


def _meta_markdown(meta: dict[str, Any]) -> str:
    lines = ["# launchctl run", "", "| key | value |", "|---|---|"]
    for k in ("status", "message", "seed", "config_hash", "disturbances", "until", "t_final_s",
              "n_samples"):
        lines.append(f"| {k} | {meta.get(k)} |")
    for k, v in (meta.get("versions") or {}).items():
        lines.append(f"| version {k} | {v} |")
    for k, v in (meta.get("extra") or {}).items():
        lines.append(f"| {k} | {v} |")
    lines += ["", "```json", json.dumps(meta, indent=2, sort_keys=True), "```", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------- logging
class _Writer:
    """Thin wrapper over a RecordingStream holding the time columns."""

    def __init__(self, rr: Any, rec: Any) -> None:
        self.rr = rr
        self.rec = rec
        self.entities: list[str] = []

    def time_column(self, t: np.ndarray) -> Any:
        return self.rr.TimeColumn(TIMELINE, duration=_ns(t))

    def series(self, entity: str, tc: Any, values: np.ndarray, names: list[str],
               colors: list[tuple[int, int, int]] | None = None, *, f32: bool = False) -> None:
        """One entity of ``k`` series: a static ``SeriesLines`` and one ``send_columns`` of
        the (n, k) batch. ``f32``: the values rounded to float32 precision (see the module
        docstring)."""
        rr = self.rr
        v = np.ascontiguousarray(values, dtype=np.float32 if f32 else np.float64).astype(np.float64, copy=False)
        if v.ndim == 1:
            v = v[:, None]
        if colors is None:
            colors = [_PALETTE[i % len(_PALETTE)] for i in range(v.shape[1])]
        self.rec.log(entity, rr.SeriesLines(names=names, colors=colors), static=True, strict=True)
        self.rec.send_columns(entity, indexes=[tc], columns=rr.Scalars.columns(scalars=v), strict=True)
        self.entities.append(entity)

    def columns(self, entity: str, tc: Any, cols: Any) -> None:
        self.rec.send_columns(entity, indexes=[tc], columns=cols, strict=True)
        if entity not in self.entities:
            self.entities.append(entity)

    def static(self, entity: str, *archetypes: Any) -> None:
        self.rec.log(entity, *archetypes, static=True, strict=True)
        if entity not in self.entities:
            self.entities.append(entity)


class _Series(NamedTuple):
    """One scalar entity of the flight computer's diagnostics (see :func:`_fc_series`)."""

    entity: str
    t: np.ndarray
    values: np.ndarray
    names: list[str]
    colors: list[tuple[int, int, int]]


def slow_indices(t: np.ndarray, values: np.ndarray, tol: Any, *, rate_hz: float = SLOW_RATE_HZ) -> np.ndarray:
    """The samples kept of a slowly varying series: ``rate_hz`` and, where needed, all.

    The samples of :func:`scene_indices` at ``rate_hz`` (the first of every ``1 / rate_hz``
    interval, and the last), plus every sample of an interval between two of them where
    the straight line between them (what the viewer draws) misses a sample of ``values``
    (n,) or (n, k) by more than ``tol`` (a scalar, per column (k,), or per sample (n, k);
    a NaN counts as a miss). So every sample is kept or within ``tol`` of the line drawn.

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Sample times, s, increasing.
    values : numpy.ndarray (n,) or (n, k)
        The series.
    tol : float or numpy.ndarray
        Largest miss of the drawn line, in the unit of ``values``: scalar, (k,) or (n, k).
    rate_hz : float, default SLOW_RATE_HZ
        Rate of the base samples, Hz.

    Returns
    -------
    numpy.ndarray of int
        Increasing indices of the kept samples.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    v = np.asarray(values, dtype=float).reshape(n, -1)
    base = scene_indices(t, rate_hz)
    if base.size == n:
        return base
    line = np.column_stack([np.interp(t, t[base], v[base, j]) for j in range(v.shape[1])])
    miss = ~np.all(np.abs(line - v) <= np.broadcast_to(np.asarray(tol, dtype=float), v.shape), axis=1)
    seg = np.repeat(np.arange(base.size), np.diff(np.r_[base, n]))  # the interval of each sample
    redo = np.zeros(base.size, dtype=bool)
    redo[seg[miss]] = True
    keep = redo[seg]
    keep[base] = True
    return np.flatnonzero(keep)


def _axis_colors(k: int) -> list[tuple[int, int, int]]:
    """Colours of ``[x..., y..., z...]`` series, ``k`` per axis: one hue per axis."""
    return [_AXIS_COLORS[i] for i in range(3) for _ in range(k)]


def _fc_series(est: dict[str, np.ndarray] | None) -> list[_Series]:
    """The flight computer's diagnostics in ``est`` as scalar entities (SI units, as recorded).

    One entity per quantity, the body axes as its series: per filter error-state group
    (``attitude_error`` rad, ``gyro_bias`` rad/s, ``misalignment_error`` rad):
    ``estimate/<group>/error_B_<unit>``: [x, y, z], the true error (true minus estimated)
    at every tick; ``estimate/<group>/bounds_3sigma_B_<unit>``: [x_plus, x_minus, y_plus,
    y_minus, z_plus, z_minus] = +-3 sigma, at the ticks of :func:`slow_indices` (to
    ``SLOW_SIGMA_TOL`` of the bound). Also ``estimate/gyro_bias/true_B_rad_s``: [x, y, z]
    the true bias (the estimate plus the error; slow, to ``SLOW_SIGMA_TOL`` of its 3-sigma
    bound), ``estimate/nees``: [nees]. The raw sensor samples:
    ``sensors/gyro/omega_B_rad_s``: [x, y, z] at every tick; ``sensors/attitude/q_EB``:
    [q0, q1, q2, q3] and ``sensors/attitude/euler_rad``: [psi, theta, phi] (its Euler
    angles) at the measurement ticks. Series missing from ``est`` are left out.
    """
    if est is None:
        return []
    t = est["t"]
    err, sig, bias = est.get("errors"), est.get("sigmas"), est.get("bias")
    out: list[_Series] = []
    for group, unit, j0 in _FILTER_GROUPS:
        cols = slice(j0, j0 + 3)
        if err is not None:
            out.append(_Series(f"estimate/{group}/error_B_{unit}", t, err[:, cols], list(AXES), _axis_colors(1)))
        if sig is not None:
            s3 = 3.0 * sig[:, cols]
            idx = slow_indices(t, s3, SLOW_SIGMA_TOL * np.abs(s3))
            s3 = s3[idx]
            out.append(_Series(f"estimate/{group}/bounds_3sigma_B_{unit}", t[idx],
                               np.column_stack([s3[:, 0], -s3[:, 0], s3[:, 1], -s3[:, 1], s3[:, 2], -s3[:, 2]]),
                               [f"{ax}_{b}" for ax in AXES for b in ("plus", "minus")], _axis_colors(2)))
        if group == "gyro_bias" and err is not None and bias is not None:
            true = bias + err[:, cols]
            idx = (slow_indices(t, true, SLOW_SIGMA_TOL * 3.0 * sig[:, cols]) if sig is not None
                   else np.arange(t.size))
            out.append(_Series("estimate/gyro_bias/true_B_rad_s", t[idx], true[idx], list(AXES), _axis_colors(1)))
    if "nees" in est:
        out.append(_Series("estimate/nees", t, est["nees"], ["nees"], [_PALETTE[0]]))
    if "gyro" in est:
        out.append(_Series("sensors/gyro/omega_B_rad_s", t, est["gyro"], list(AXES), _axis_colors(1)))
    if "att_meas" in est:
        q = est["att_meas"]
        ok = np.all(np.isfinite(q), axis=1)
        if np.any(ok):
            from launchctl.core.frames import euler_from_quat_array

            tq, qq = t[ok], np.ascontiguousarray(q[ok])
            out.append(_Series("sensors/attitude/q_EB", tq, qq, ["q0", "q1", "q2", "q3"], list(_PALETTE[:4])))
            out.append(_Series("sensors/attitude/euler_rad", tq, euler_from_quat_array(qq), list(ANGLES),
                               _axis_colors(1)))
    return out


def _log_series(w: _Writer, r: SimResult, est: dict[str, np.ndarray] | None,
                sensors: list[tuple[str, np.ndarray, np.ndarray, list[str]]],
                fc: list[_Series] | None = None) -> None:
    """Every time series of a run (attitude, errors, nozzles, aero, forces, mass, position,
    structure), then the estimate and the sensor samples."""
    from launchctl.flight.metrics import angle_errors_rad, error_index_history

    t = np.asarray(r.t, dtype=float)
    tc = w.time_column(t)
    euler = np.degrees(r.euler)
    ref = np.degrees(np.asarray(r.ref, dtype=float))
    x = np.asarray(r.x, dtype=float)

    def slow(entity: str, values: Any, names: list[str]) -> None:
        """A slowly varying aux signal: at :func:`slow_indices` (to ``SLOW_RANGE_TOL`` of its range)."""
        v = np.asarray(values, dtype=float).reshape(t.size, -1)
        fin = np.isfinite(v)
        hi, lo = np.where(fin, v, -np.inf).max(axis=0), np.where(fin, v, np.inf).min(axis=0)
        idx = slow_indices(t, v, SLOW_RANGE_TOL * np.where(hi >= lo, hi - lo, 0.0))
        w.series(entity, tc if idx.size == t.size else w.time_column(t[idx]), v[idx], names, f32=True)

    est_held = None
    if est is not None and "euler" in est:
        est_held = np.degrees(_hold(est["t"], est["euler"], t))
    for i, a in enumerate(ANGLES):
        cols = [euler[:, i], ref[:, i]]
        names, colors = ["true", "ref"], [_C_TRUE, _C_REF]
        if est_held is not None:
            cols.append(est_held[:, i].astype(np.float32))  # float32 precision, as every estimate series
            names.append("est")
            colors.append(_C_EST)
        w.series(f"attitude/{a}_deg", tc, np.column_stack(cols), names, colors)
    w.series("errors/angle_deg", tc, np.degrees(angle_errors_rad(r)), list(ANGLES), f32=True)
    slow("errors/error_index_deg_s", error_index_history(r), ["error_index"])
    w.series("rates/body_degps", tc, np.degrees(x[:, 10:13]), ["p", "q", "r"])

    cmd = np.asarray(r.cmd, dtype=float)
    dmax = float((getattr(r, "meta", None) or {}).get("max_deflection_rad", np.inf))
    demand = np.column_stack([cmd[:, 0], cmd[:, 1] + 0.5 * cmd[:, 2], cmd[:, 1] - 0.5 * cmd[:, 2]])
    demand = np.clip(demand, -dmax, dmax)
    defl = np.column_stack([cmd] + [c for j, nz in enumerate(NOZZLES)
                                    for c in (demand[:, j], x[:, 13 + j], r[f"{nz}_act_rad"])])
    w.series("nozzles/deflection_deg", tc, np.degrees(defl), list(NOZZLE_SERIES),
             [_PALETTE[j] for j in range(3)] * 4, f32=True)

    w.series("aero/alpha_deg", tc, np.degrees(r["alpha_rad"]), ["alpha"], f32=True)
    slow("aero/mach", r["mach"], ["mach"])
    slow("aero/dynamic_pressure_kPa", r["dynamic_pressure_Pa"] / 1e3, ["q"])
    w.series("forces/aero_kN", tc, np.column_stack([r["lift_N"], r["drag_N"]]) / 1e3,
             ["lift", "drag"], f32=True)
    w.series("forces/thrust_kN", tc,
             np.column_stack([r["thrust_N"], r["thrust_L_N"], r["thrust_R_N"]]) / 1e3,
             ["total", "left", "right"], f32=True)
    w.series("mass/mass_kg", tc, r["mass_kg"], ["mass"])
    slow("mass/cg_m", r["cg_m"], ["cg"])
    slow("mass/inertia_kgm2", np.column_stack([r["J_s_kgm2"], r["J_zz_kgm2"]]), ["J_s", "J_zz"])
    w.series("trajectory/position_km", tc, x[:, 0:3] / 1e3, ["x_E", "y_E", "z_E"])
    if x.shape[1] >= 36:  # slosh and bending (issue 17)
        w.series("structure/slosh_deg", tc, np.degrees(x[:, 16:20]), ["ox_x", "ox_y", "fu_x", "fu_y"], f32=True)
        w.series("structure/modal", tc, x[:, 24:30], ["eta_x1", "eta_x2", "eta_x3", "eta_y1", "eta_y2", "eta_y3"],
                 f32=True)

    if est is not None:
        _log_estimate(w, est, t, euler, fc)

    for key, ts, v, names in sensors:
        w.series(f"sensors/{key}", w.time_column(ts), v, names, f32=True)


def _log_estimate(w: _Writer, est: dict[str, np.ndarray], t: np.ndarray, euler_deg: np.ndarray,
                  fc: list[_Series] | None) -> None:
    """The filter's estimate at its own times: the Euler angles and their error against the
    truth ``euler_deg`` (at the run's times ``t``), the rates, the bias, any other key, and
    the flight computer's diagnostics ``fc``."""
    te = est["t"]
    tce = w.time_column(te)
    if "euler" in est:
        e_deg = np.degrees(est["euler"])
        w.series("estimate/euler_deg", tce, e_deg, list(ANGLES), f32=True)
        true_at = np.column_stack([np.interp(te, t, np.unwrap(euler_deg[:, i], period=360.0))
                                   for i in range(3)])
        w.series("estimate/error_deg", tce, _wrap_deg(e_deg - true_at), list(ANGLES), f32=True)
    if "rates" in est:
        w.series("estimate/rates_degps", tce, np.degrees(est["rates"]), ["p", "q", "r"], f32=True)
    if "bias" in est:
        w.series("estimate/bias_degps", tce, np.degrees(est["bias"]), ["bx", "by", "bz"], f32=True)
    for key, v in est.items():
        if key not in _ESTIMATE_KEYS and key not in _FC_KEYS:
            w.series(f"estimate/{key}", tce, v,
                     [key] if v.shape[1] == 1 else [str(i) for i in range(v.shape[1])], f32=True)
    for f in fc or []:
        w.series(f.entity, tce if f.t is te else w.time_column(f.t), f.values, f.names, f.colors, f32=True)


def _log_scene(w: _Writer, r: SimResult, idx: np.ndarray, body_length_m: float,
               body_diameter_m: float, arrow_length_m: float) -> None:
    rr = w.rr
    t = np.asarray(r.t, dtype=float)[idx]
    x = np.asarray(r.x, dtype=float)[idx]
    tc = w.time_column(t)
    pos = x[:, 0:3]
    q = x[:, 6:10]  # q_EB scalar first
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q0, q1, q2, q3 = q.T

    w.static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    w.static("world/trajectory", rr.LineStrips3D([pos.astype(np.float32)], colors=[(200, 200, 200)],
                                                 radii=rr.components.Radius.ui_points(1.5)))
    w.columns("world/vehicle", tc,
              rr.Transform3D.columns(translation=pos, quaternion=np.column_stack([q1, q2, q3, q0])))
    w.static("world/vehicle/body",
             rr.Boxes3D(half_sizes=[(body_diameter_m / 2, body_diameter_m / 2, body_length_m / 2)],
                        colors=[(230, 230, 240)], fill_mode="solid"),
             rr.TransformAxes3D(body_length_m / 2))
    cg = np.asarray(r["cg_m"], dtype=float)[idx]
    centers = np.column_stack([np.zeros_like(cg), np.zeros_like(cg), body_length_m / 2 - cg])
    w.columns("world/vehicle/body", tc, rr.Boxes3D.columns(centers=centers))

    v = x[:, 3:6]
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    v_dir = np.divide(v, speed, out=np.zeros_like(v), where=speed > 0)
    ez = np.column_stack([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1),
                          q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3])
    lift = np.column_stack([r["lift_x_E"], r["lift_y_E"], r["lift_z_E"]])[idx]
    lmax = float(np.max(np.linalg.norm(lift, axis=1))) if lift.size else 0.0
    lift_v = lift / lmax if lmax > 0 else np.zeros_like(lift)
    for name, vec, color in (("velocity", v_dir, (44, 160, 44)), ("body_axis", ez, (31, 119, 180)),
                             ("lift", lift_v, (214, 39, 40))):
        ent = f"world/vectors/{name}"
        w.static(ent, rr.Arrows3D.from_fields(colors=[color], labels=[name]))
        w.columns(ent, tc, rr.Arrows3D.columns(origins=pos, vectors=arrow_length_m * vec))


def _blueprint(rr: Any, rrb: Any, est: bool, sensors: list[str], fc: list[_Series] | None = None) -> Any:
    def ts(origin: str, name: str | None = None) -> Any:
        return rrb.TimeSeriesView(origin=origin, name=name or origin)

    def only(name: str, shown: Mapping[str, list[str]], all_names: Mapping[str, list[str]]) -> Any:
        """A view of some series of multi-series entities (the others hidden, still in the legend)."""
        ents = list(shown)
        return rrb.TimeSeriesView(
            origin=ents[0] if len(ents) == 1 else "/".join(ents[0].split("/")[:-1]), name=name,
            contents=ents,
            overrides={e: rr.SeriesLines.from_fields(visible_series=[n in shown[e] for n in all_names[e]])
                       for e in ents})

    attitude = [ts(f"attitude/{a}_deg") for a in ANGLES] + [
        ts("errors/angle_deg"), ts("errors/error_index_deg_s"), ts("rates/body_degps")]
    defl = {"nozzles/deflection_deg": list(NOZZLE_SERIES)}
    nozzles = [only(f"{nz}_deg", {"nozzles/deflection_deg": [f"{nz}_{k}" for k in _NOZZLE_SERIES]}, defl)
               for nz in NOZZLES] + [only("commands_deg", {"nozzles/deflection_deg": list(_COMMANDS)}, defl)]
    flight = [ts("aero/alpha_deg"), ts("aero/mach"), ts("aero/dynamic_pressure_kPa"),
              ts("forces/aero_kN"), ts("forces/thrust_kN")]
    mass = [ts("mass/mass_kg"), ts("mass/cg_m"), ts("mass/inertia_kgm2"),
            ts("trajectory/position_km")]
    tabs = [rrb.Grid(*attitude, name="Attitude"), rrb.Grid(*nozzles, name="Nozzles"),
            rrb.Grid(*flight, name="Aero and forces"), rrb.Grid(*mass, name="Mass and position")]
    fc = fc or []
    names = {f.entity: f.names for f in fc}
    fc_est = [f.entity for f in fc if f.entity.startswith("estimate/")]
    fc_sens = [f.entity for f in fc if f.entity.startswith("sensors/")]
    if est:  # the estimate itself; the filter's diagnostics have their own tab
        hide = sorted({"/".join(e.split("/")[:2]) for e in fc_est})
        tabs.append(rrb.Grid(rrb.TimeSeriesView(origin="estimate", name="estimate",
                                                contents=["+ $origin/**", *[f"- {e}/**" for e in hide]]),
                             name="Estimate"))
    if fc_est:  # the filter's errors and 3-sigma bounds: one view per group and axis
        views = []
        for group, unit, _ in _FILTER_GROUPS:
            e_err, e_b = f"estimate/{group}/error_B_{unit}", f"estimate/{group}/bounds_3sigma_B_{unit}"
            for ax in AXES:
                shown = {e: [n for n in names[e] if n == ax or n.startswith(f"{ax}_")]
                         for e in (e_err, e_b) if e in names}
                if shown:
                    views.append(only(f"{group} {ax}_B_{unit}", shown, names))
        views += [ts(e) for e in fc_est if e.endswith(("/true_B_rad_s", "/nees"))]
        tabs.append(rrb.Grid(*views, name="Filter 3-sigma"))
    if sensors or fc_sens:
        tabs.append(rrb.Grid(*[ts(e) for e in fc_sens], *[ts(f"sensors/{k}") for k in sensors],
                             name="Sensors"))
    left = rrb.Vertical(rrb.Spatial3DView(origin="world", name="Flight"),
                        rrb.TextDocumentView(origin="meta", name="Run"), row_shares=[3, 1])
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs), column_shares=[2, 3]),
                         collapse_panels=False)


# ----------------------------------------------------------------------- public API
def write_verification_rrd(path: str | os.PathLike[str], run: VerificationRun) -> VerificationRun:
    """Write a verification run (:func:`launchctl.verify.verification.verify_run`) as a Rerun
    recording, with its estimate (sensor samples and filter errors when it was flown with
    ``diagnostics=True``); the run with ``rrd`` set to the file written.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file (see :func:`write_rrd`).
    run : VerificationRun
        The run; its law and feedback go into the metadata and the recording's name.

    Returns
    -------
    VerificationRun
        A copy of ``run`` with ``rrd = str(path)``.
    """
    write_rrd(path, run.result, estimate=run.estimate,
              recording_name=f"verify-{run.law}-{run.feedback}-seed{run.seed}",
              extra_meta={"law": run.law, "feedback": run.feedback})
    return dataclasses.replace(run, rrd=str(path))


def write_rrd(path: str | os.PathLike[str], result: SimResult, *,
              estimate: dict | None = None, sensors: dict | None = None,
              app_id: str = "launchctl", recording_name: str | None = None,
              extra_meta: dict | None = None, scene_rate_hz: float | None = SCENE_RATE_HZ,
              vehicle: Vehicle | None = None, arrow_length_m: float | None = None,
              blueprint: bool = True) -> dict[str, Any]:
    """Write a flight as a Rerun ``.rrd`` file, atomically.

    Parameters
    ----------
    path : str or path
        The ``.rrd`` file to write (replaced if it exists). Its folder must exist and be
        writable, or :class:`~launchctl.errors.ConfigError` is raised before any work.
    result : launchctl.flight.sim.SimResult
        The run.
    estimate : dict, optional
        A filter's estimate: ``t`` (m,) s, and any of ``euler`` (m, 3) rad (psi, theta,
        phi), ``rates`` (m, 3) rad/s, ``bias`` (m, 3) rad/s. Its time axis may differ
        from the result's. The flight computer's diagnostics of
        :meth:`EstimatingFlightComputer.estimate_history` (``nees`` (m,), ``errors`` and
        ``sigmas`` (m, 9), ``gyro`` (m, 3), ``att_meas`` (m, 4)) go to the named entities
        of the module docstring: the filter's errors and 3-sigma bounds (one entity per
        quantity, the body axes as series) under ``estimate/``, the raw sensor samples
        under ``sensors/``. Other keys with m rows go to ``estimate/<key>`` as given
        (float32 precision); empty ones are skipped.
    sensors : dict, optional
        Sensor samples: ``t`` (m,) s and arrays (m,) or (m, k) per key, logged as given
        (float32 precision) at ``sensors/<key>`` (name keys with their units, e.g.
        ``gyro_rad_s``); or per
        key a dict ``{"t": (m,), "values": (m, k), "names": [...]}`` with its own times.
    app_id : str
        Rerun application id.
    recording_name : str, optional
        Display name of the recording (default: status, seed and config hash).
    extra_meta : dict, optional
        More key/values for the ``meta`` document.
    scene_rate_hz : float or None
        Rate of the 3D scene samples (None or <= 0: every sample).
    vehicle : launchctl.vehicle.config.Vehicle, optional
        For the body drawing (length, diameter); default: the built-in vehicle.
    arrow_length_m : float, optional
        Display length of the velocity and body-axis arrows (and of the largest lift
        arrow), m; default twice the vehicle length.
    blueprint : bool
        Store a default viewer layout in the file.

    Returns
    -------
    dict
        ``path``, ``bytes``, ``mb``, ``wall_s``, ``n_samples``, ``n_scene``,
        ``scene_rate_hz``, ``recording_id``, ``app_id``, ``entities``.
    """
    t_start = time.perf_counter()
    target, est, sens, fc, body = _rrd_inputs(path, result, estimate, sensors, vehicle, arrow_length_m)
    if recording_name is None:
        recording_name = (f"launchctl {getattr(result, 'status', '?')} seed={getattr(result, 'seed', None)} "
                          f"config={str(getattr(result, 'config_hash', ''))[:12]}")
    meta = run_metadata(result, extra_meta)
    idx = scene_indices(result.t, scene_rate_hz)
    recording_id = uuid.uuid4().hex
    data, entities = _recording_bytes(app_id, recording_id, recording_name, blueprint, meta, result, est, sens, fc,
                                      idx, body)
    atomic_write_bytes(target, data)
    size = target.stat().st_size
    return {
        "path": str(target),
        "bytes": size,
        "mb": size / 1e6,
        "wall_s": time.perf_counter() - t_start,
        "n_samples": int(np.asarray(result.t).size),
        "n_scene": int(idx.size),
        "scene_rate_hz": scene_rate_hz,
        "recording_id": recording_id,
        "app_id": app_id,
        "entities": entities,
    }


def _rrd_inputs(path: str | os.PathLike[str], result: SimResult, estimate: dict | None, sensors: dict | None,
                vehicle: Vehicle | None, arrow_length_m: float | None) -> tuple[Path, dict[str, np.ndarray] | None,
                                                                          list[Any], list[_Series],
                                                                          tuple[float, float, float]]:
    """The checked inputs of :func:`write_rrd`: ``(target, estimate, sensors, flight-computer
    series, (body length, body diameter, arrow length))``; a bad one raises ConfigError
    before any work."""
    target = check_rrd_target(path)
    _check_result(result)
    est = _check_estimate(estimate)
    sens = _check_sensors(sensors)
    fc = _fc_series(est)
    if vehicle is None:
        from launchctl.vehicle.config import load_vehicle

        vehicle = load_vehicle()
    body_l, body_d = float(vehicle.geometry.length_m), float(vehicle.geometry.diameter_m)
    arrow = float(arrow_length_m) if arrow_length_m is not None else 2.0 * body_l
    if not (math.isfinite(arrow) and arrow > 0):
        raise ConfigError(f"arrow_length_m must be > 0, got {arrow_length_m!r}")
    return target, est, sens, fc, (body_l, body_d, arrow)


def _recording_bytes(app_id: str, recording_id: str, recording_name: str, blueprint: bool, meta: dict[str, Any],
                     result: SimResult, est: dict[str, np.ndarray] | None, sens: list[Any], fc: list[_Series],
                     idx: np.ndarray, body: tuple[float, float, float]) -> tuple[bytes, list[str]]:
    """The recording of a run, built in memory: ``(the .rrd bytes, the entities logged, sorted)``."""
    import rerun as rr
    import rerun.blueprint as rrb

    # the recording is built in memory and written by launchctl (atomically, as every output):
    # Rerun's own file sink can deadlock in save() when the disk is full (seen with
    # rerun-sdk 0.41 on a full tmpfs, issue 18), and a file-system error then comes back as
    # the usual OSError naming the file
    rec = None
    try:
        rec = rr.RecordingStream(app_id, recording_id=recording_id)
        mem = rec.memory_recording()
        if blueprint:
            rec.send_blueprint(_blueprint(rr, rrb, est is not None, [k for k, *_ in sens], fc))
        rec.send_recording_name(recording_name)
        w = _Writer(rr, rec)
        w.static("meta", rr.TextDocument(_meta_markdown(meta), media_type=rr.MediaType.MARKDOWN))
        _log_series(w, result, est, sens, fc)
        _log_scene(w, result, idx, *body)
        rec.flush()
        data = mem.drain_as_bytes()
        rec.disconnect()
        rec = None
    except BaseException:
        if rec is not None:
            with contextlib.suppress(Exception):
                rec.disconnect()
        raise
    return data, sorted(w.entities)


# ----------------------------------------------------------------------- reading back
def _reader_stream(path: str | os.PathLike[str]) -> Any:
    p = Path(os.fspath(path))
    if not p.is_file():
        raise ConfigError(f"rerun file {p}: not found")
    from rerun.chunk import RrdReader

    return RrdReader(p).stream()


def _time_s(rb: Any, timeline: str) -> np.ndarray:
    import pyarrow as pa

    col = rb.column(timeline)
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def _list_column(col: Any) -> np.ndarray | list[Any]:
    """A list<...> column as numpy: (rows, per_row, *inner) when uniform, else a list."""
    import pyarrow as pa

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    if pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
        lengths = col.value_lengths().fill_null(0).to_numpy(zero_copy_only=False)
        inner = _list_column(col.flatten())
        if isinstance(inner, np.ndarray) and lengths.size and np.all(lengths == lengths[0]):
            return inner.reshape((lengths.size, int(lengths[0])) + inner.shape[1:])
        starts = np.r_[0, np.cumsum(lengths)]
        return [inner[starts[i]:starts[i + 1]] for i in range(lengths.size)]
    if pa.types.is_fixed_size_list(col.type):
        inner = _list_column(col.flatten())
        k = col.type.list_size
        if isinstance(inner, np.ndarray):
            return inner.reshape((len(col), k) + inner.shape[1:])
        return [inner[i * k:(i + 1) * k] for i in range(len(col))]
    if pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_boolean(col.type):
        return col.to_numpy(zero_copy_only=False)
    return col.to_pylist()


def read_rrd_scalars(path: str | os.PathLike[str], *, timeline: str = TIMELINE) -> dict[str, dict[str, Any]]:
    """Every scalar entity of an ``.rrd`` file, read with Rerun's reader.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file.
    timeline : str, default TIMELINE
        The timeline whose times are read (s).

    Returns
    -------
    dict
        ``{entity: {"t": (n,) s, "values": (n, k) float64, "names": [k series names]}}``,
        entity paths without the leading ``/`` (e.g. ``attitude/phi_deg``), rows sorted
        by time.
    """
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    names: dict[str, list[str]] = {}
    for chunk in _reader_stream(path):
        rb = chunk.to_record_batch()
        ent = chunk.entity_path.lstrip("/")
        cols = rb.schema.names
        if chunk.is_static:
            if "SeriesLines:names" in cols:
                vals = rb.column("SeriesLines:names").to_pylist()
                if vals and vals[-1] is not None:
                    names[ent] = list(vals[-1])
            continue
        if "Scalars:scalars" not in cols or timeline not in cols:
            continue
        v = _list_column(rb.column("Scalars:scalars"))
        if not isinstance(v, np.ndarray):
            k = max((len(a) for a in v), default=0)
            v = np.array([np.r_[a, np.full(k - len(a), np.nan)] for a in v], dtype=float).reshape(-1, k)
        parts.setdefault(ent, []).append((_time_s(rb, timeline), v.astype(float)))
    out: dict[str, dict[str, Any]] = {}
    for ent, ps in sorted(parts.items()):
        t = np.concatenate([p[0] for p in ps])
        v = np.concatenate([p[1] for p in ps])
        order = np.argsort(t, kind="stable")
        out[ent] = {"t": t[order], "values": v[order], "names": names.get(ent, [])}
    return out


def read_rrd_components(path: str | os.PathLike[str], entity: str, *,
                        timeline: str = TIMELINE) -> dict[str, dict[str, Any]]:
    """All components of one entity (e.g. ``world/vehicle``), read with Rerun's reader.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file.
    entity : str
        The entity path (with or without the leading ``/``).
    timeline : str, default TIMELINE
        The timeline whose times are read (s).

    Returns
    -------
    dict
        ``{component: {"t": (n,) s or None if static, "values": array (n, per_row, ...)
        or list}}``, e.g. ``"Transform3D:translation"`` -> values (n, 1, 3) float32.
    """
    want = "/" + entity.strip("/")
    out: dict[str, dict[str, Any]] = {}
    for chunk in _reader_stream(path):
        if chunk.entity_path != want:
            continue
        rb = chunk.to_record_batch()
        t = None if chunk.is_static or timeline not in rb.schema.names else _time_s(rb, timeline)
        for name in rb.schema.names:
            if name.startswith("rerun.") or name in chunk.timeline_names:
                continue
            vals = _list_column(rb.column(name))
            if name in out and out[name]["t"] is not None and t is not None:
                prev = out[name]
                if isinstance(vals, np.ndarray) and isinstance(prev["values"], np.ndarray):
                    prev["values"] = np.concatenate([prev["values"], vals])
                else:
                    prev["values"] = list(prev["values"]) + list(vals)
                prev["t"] = np.concatenate([prev["t"], t])
            else:
                out[name] = {"t": t, "values": vals}
    return out


def read_rrd_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run metadata stored at ``meta`` (the JSON block of the text document).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file.

    Returns
    -------
    dict of str to object
        The metadata (:func:`run_metadata`).

    Raises
    ------
    ConfigError
        The file has no ``meta`` document, or it has no JSON block.
    """
    comps = read_rrd_components(path, "meta")
    if "TextDocument:text" not in comps:
        raise ConfigError(f"rerun file {path}: no meta document")
    text = comps["TextDocument:text"]["values"]
    text = text[-1][0] if not isinstance(text, str) else text
    m = re.search(r"```json\n(.*?)\n```", str(text), re.S)
    if not m:
        raise ConfigError(f"rerun file {path}: meta document has no JSON block")
    return json.loads(m.group(1))
