"""Gain schedules of the attitude control laws, their files, and the laws' flight objects.

The laws themselves are plug-ins (:mod:`launchctl.laws`: PID, UIR, and any law a user
registers); this module holds what every law shares: the :class:`GainSchedule` (gains per
loop versus flight time, checked against the law's parameter rules), its JSON file
(:func:`save_gains`, :func:`load_gains`), and :func:`make_controller`, which asks the
law for its flight object (compiled laws pack themselves for the simulator loop,
:mod:`launchctl.core.fcs`, which holds their arithmetic: one implementation).

Loops (the paper's wiring, on body-axis errors, see :mod:`launchctl.core.fcs`):
loop 0 (x, Phi) -> xi, loop 1 (y, Theta) -> zeta, loop 2 (z, Psi) -> zeta_diff.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from launchctl.errors import ConfigError
from launchctl.laws import PID, UIR, get_law
from launchctl.laws import law_names as _law_names
from launchctl.laws.base import (
    LOOPS as LOOPS,  # x: Phi -> xi, y: Theta -> zeta, z: Psi -> zeta_diff
)
from launchctl.laws.base import CompiledLawController, LawController
from launchctl.laws.pid import PIDController
from launchctl.laws.uir import UIRController

#: The built-in laws' parameter names and units (the laws' own declarations).
PID_PARAMS = PID.param_names
PID_UNITS = PID.param_units
UIR_PARAMS = UIR.param_names
UIR_UNITS = UIR.param_units

__all__ = ["GainSchedule", "LawController", "CompiledLawController", "PIDController", "UIRController",
           "make_controller", "compiled_kernel", "save_gains", "load_gains", "gains_from_dict", "uir_from_pid", "LOOPS"]


@dataclass(frozen=True, eq=False)
class GainSchedule:
    """Gains per loop versus flight time, interpolated linearly (end values held).

    Attributes
    ----------
    t_s : numpy.ndarray (n,)
        Strictly increasing times, s.
    gains : numpy.ndarray (3, P, n)
        ``gains[loop, param, i]``, the law's ``P`` parameters per loop (PID: kp, ki, kd,
        tf; UIR: k0, k1, k, mu; a plug-in law: its ``param_names``).
    law : str
        The law's registered name (:func:`launchctl.laws.law_names`).
    """

    t_s: np.ndarray
    gains: np.ndarray
    law: str = "pid"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.law, str):
            raise ConfigError(f"gains.law must be a control law's name, got {self.law!r}")
        try:
            law = get_law(self.law)
        except ConfigError:
            raise ConfigError(f"gains.law must be one of {', '.join(repr(n) for n in _law_names())}, "
                              f"got {self.law!r}") from None
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        g = np.asarray(self.gains, dtype=float)
        if t.size < 1 or not np.all(np.isfinite(t)):
            raise ConfigError("gains.t_s must hold at least one finite time")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            i = int(np.argmin(np.diff(t)))
            raise ConfigError(f"gains.t_s must be strictly increasing in time, t[{i + 1}] = {t[i + 1]} <= t[{i}] = {t[i]}")
        if g.shape != (3, law.n_params, t.size):
            raise ConfigError(f"gains.gains must have shape (3 loops, {law.n_params} params, {t.size} times), "
                              f"got {g.shape}")
        law.check_gains(g)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "gains", g)

    @classmethod
    def constant(cls, per_loop: Sequence[Sequence[float]], law: str = "pid") -> GainSchedule:
        """Fixed gains: ``per_loop[loop] = (p0, p1, ...)``, the law's parameters.

        Parameters
        ----------
        per_loop : sequence of sequence of float, shape (3, P)
            The law's ``P`` parameters for loops x, y, z, in the law's units.
        law : str, default "pid"
            The law's registered name.

        Returns
        -------
        GainSchedule
            A one-row schedule at t = 0 s (held for the whole flight).

        Raises
        ------
        ConfigError
            ``per_loop`` is not 3 x P, or the gains break the law's rules.
        """
        g = np.asarray(per_loop, dtype=float)
        n = get_law(law).n_params
        if g.shape != (3, n):
            raise ConfigError(f"gains must be 3 loops x {n} params, got shape {g.shape}")
        return cls(np.array([0.0]), g[:, :, None].copy(), law)

    def at(self, t: float) -> np.ndarray:
        """Gains (3, P) at time t.

        Parameters
        ----------
        t : float
            Flight time, s.

        Returns
        -------
        numpy.ndarray (3, P)
            ``gains[loop, param]``, interpolated linearly (end values held).
        """
        out = np.empty(self.gains.shape[:2])
        for lp in range(3):
            for k in range(self.gains.shape[1]):
                out[lp, k] = np.interp(t, self.t_s, self.gains[lp, k])
        return out

    def pack(self, u_max: float) -> np.ndarray:
        """The ``cparams`` array of :mod:`launchctl.core.fcs`.

        Parameters
        ----------
        u_max : float
            Nozzle deflection limit, rad.

        Returns
        -------
        numpy.ndarray (2 + n + 3 P n,)
            ``[n, u_max]``, the ``n`` times (s), then ``gains`` flattened in the order
            (loop, param, time).
        """
        n = self.t_s.size
        return np.concatenate(([float(n), float(u_max)], self.t_s, self.gains.reshape(-1)))


def uir_from_pid(kp: float, ki: float, kd: float, k: float) -> tuple[float, float, float, float]:
    """UIR parameters whose boundary-layer law equals a PID (no derivative filter).

    Inside ``|s| < mu`` the UIR is ``(k/mu)[(k0 + k1) e + k0 k1 int(e) + de]``, so
    ``k/mu = kd``, ``k0 + k1 = kp/kd``, ``k0 k1 = ki/kd``: k0 and k1 are the roots of
    ``z^2 - (kp/kd) z + ki/kd``. They must be real: ``kp^2 >= 4 ki kd``.

    Parameters
    ----------
    kp : float
        Proportional gain, rad/rad.
    ki : float
        Integral gain, rad/(rad s).
    kd : float
        Derivative gain, rad/(rad/s).
    k : float
        The UIR's switching gain, rad (kept as given).

    Returns
    -------
    (k0, k1, k, mu) : tuple of float
        Surface roots k0 <= k1 (1/s), ``k`` (rad) and the boundary layer ``mu = k / kd`` (rad/s).

    Raises
    ------
    ConfigError
        A gain is not > 0, or ``kp^2 < 4 ki kd`` (complex roots).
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


def make_controller(name: str, schedule: GainSchedule, u_max_rad: float) -> LawController:
    """The flight object of the registered law ``name`` for ``schedule`` (nozzle limit
    ``u_max_rad``, rad): compiled for PID and UIR, Python for a law without compiled code.

    Parameters
    ----------
    name : str
        The law's registered name.
    schedule : GainSchedule
        Its gains.
    u_max_rad : float
        Nozzle deflection limit, rad.

    Returns
    -------
    LawController
        The law's flight object (a :class:`CompiledLawController` for a compiled law).
    """
    return get_law(name).controller(schedule, u_max_rad)


def compiled_kernel(name: str, schedule: GainSchedule, u_max_rad: float) -> Any:
    """The compiled simulator kernel (:class:`launchctl.flight.sim.Kernel`) of law ``name``; a
    :class:`ConfigError` for a law without compiled code (the studies that continue a
    compiled flight from its saved state, or insert a loop change in the compiled loop).

    Parameters
    ----------
    name, schedule, u_max_rad
        As in :func:`make_controller`.

    Returns
    -------
    launchctl.flight.sim.Kernel
        The law's code with copies of its parameter and initial-state arrays.

    Raises
    ------
    ConfigError
        The law has no compiled code.
    """
    ctrl = make_controller(name, schedule, u_max_rad)
    if not isinstance(ctrl, CompiledLawController):
        raise ConfigError(f"this study flies compiled laws only; the {name} law has no compiled code "
                          "(fly it with simulate(controller=make_controller(...)) instead)")
    return ctrl.kernel()


GAINS_KIND = "launchctl.gains"


def save_gains(schedule: GainSchedule, path, extra: dict | None = None) -> None:
    """Write a gain schedule as JSON (atomically); ``extra`` adds provenance keys.

    Parameters
    ----------
    schedule : GainSchedule
        The schedule written (its ``meta`` too; the configuration and design hashes at the
        top level).
    path : str or pathlib.Path
        The file written (replaced if it exists).
    extra : dict or None
        Top-level keys added to the document (they override the written ones).
    """
    import json

    from launchctl.io import atomic_write_text

    law = get_law(schedule.law)
    names, units = law.param_names, law.param_units
    from launchctl.provenance import record

    doc = {"kind": GAINS_KIND, "version": 1, "law": schedule.law, **record(),
           "t_s": schedule.t_s.tolist(),
           "units": dict(zip(names, units, strict=True)),
           "loops": {LOOPS[lp]: {names[k]: schedule.gains[lp, k].tolist() for k in range(4)}
                     for lp in range(3)}}
    if schedule.meta:
        # the configuration hash is written once, at the top level (where load_gains reads it)
        doc["meta"] = {k: v for k, v in schedule.meta.items() if k not in ("config_hash", "design_hash")}
        for key in ("config_hash", "design_hash"):
            if schedule.meta.get(key):
                doc[key] = schedule.meta[key]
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

    Parameters
    ----------
    path : str or pathlib.Path
        The gains file.

    Returns
    -------
    GainSchedule
        The checked schedule (``meta`` with the file's configuration and design hashes).
    """
    from launchctl.io import MAX_JSON_ARTIFACT_BYTES, read_json

    doc = read_json(path, "gains file", MAX_JSON_ARTIFACT_BYTES)
    try:
        return gains_from_dict(doc, str(path))
    except ConfigError as exc:
        if str(path) in exc.message:
            raise
        raise ConfigError(f"gains file {str(path)!r}: {exc.message}") from None


def gains_from_dict(doc: dict, where: str = "gains") -> GainSchedule:
    """Validate and build a :class:`GainSchedule` from its JSON form.

    Parameters
    ----------
    doc : dict
        The parsed document (``kind`` :data:`GAINS_KIND`, ``law``, ``t_s``, ``loops``, and
        optionally ``units``, ``meta``, ``config_hash``, ``design_hash``).
    where : str, default "gains"
        Name of the source in an error message.

    Returns
    -------
    GainSchedule
        The checked schedule.

    Raises
    ------
    ConfigError
        Any missing, unknown or invalid key.
    """
    import json

    if doc.get("kind") != GAINS_KIND:
        raise ConfigError(f"{where}: kind must be {GAINS_KIND!r}, got {doc.get('kind')!r}")
    law = doc.get("law")
    if not isinstance(law, str) or law not in _law_names():
        raise ConfigError(f"gains.law must be one of {', '.join(repr(n) for n in _law_names())}, got {law!r}")
    plugin = get_law(law)
    t = doc.get("t_s")
    if not isinstance(t, list) or not t:
        raise ConfigError("gains.t_s must be a non-empty list of times in s")
    if len(t) > MAX_GAIN_TIMES:
        raise ConfigError(f"gains.t_s must hold at most {MAX_GAIN_TIMES} times, got {len(t)}")
    from launchctl.vehicle.config import check_number

    for i, v in enumerate(t):
        check_number(f"gains.t_s[{i}]", v, "any")
    loops = doc.get("loops")
    if not isinstance(loops, dict):
        raise ConfigError("gains.loops is missing (it must map x, y, z to their gains)")
    names = plugin.param_names
    units = doc.get("units")
    if units is not None:
        want = plugin.units
        if not isinstance(units, dict) or units != want:
            raise ConfigError(f"gains.units must be {want} (SI), got {units!r}")
    for k in loops:
        if k not in LOOPS:
            raise ConfigError(f"gains.loops.{k} is not a known loop (known: x, y, z)")
    g = np.empty((3, len(names), len(t)))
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
    for key in ("config_hash", "design_hash"):  # the vehicle configuration it was designed for
        if isinstance(doc.get(key), str):
            meta[key] = doc[key]
    try:
        json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError):
        raise ConfigError("gains.meta must be plain JSON data without NaN or infinity") from None
    return GainSchedule(np.asarray(t, dtype=float), g, law, meta=meta if isinstance(meta, dict) else {"meta": meta})
