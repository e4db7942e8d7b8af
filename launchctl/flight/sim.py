"""The simulator: set-up, the compiled run loop, and the result object.

:func:`simulate` returns a :class:`SimResult` (status, message, named time histories
with units); nothing about a run is stored on the vehicle or on any model object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, overload

import numpy as np

from launchctl.core import integrator as itg
from launchctl.core import model as M
from launchctl.core import sensed
from launchctl.core.frames import euler_from_quat_array, quat_from_euler
from launchctl.errors import ConfigError
from launchctl.vehicle.config import Vehicle, load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params

#: The flight-computer argument of ``run_loop`` for a flight without the compiled estimating
#: flight computer (empty arrays; read only).
_NO_FC = sensed.no_flight_computer()

DISTURBANCE_KINDS = ("aero", "thrust", "nozzle", "wind")

STATUS_TEXT = {
    itg.RUNNING: "running",
    itg.DONE: "done",
    itg.APOGEE: "apogee",
    itg.IMPACT: "impact",
    itg.NONFINITE: "diverged",
    itg.QUAT_DRIFT: "diverged",
    itg.TUMBLING: "tumbling",
    itg.T_MAX: "t_max",
    itg.LOST_CONTROL: "lost_control",
}

#: Loss-of-control limit (deg): a closed-loop run whose body-axis attitude error (the
#: angle between the reference and the actual body frame) exceeds it stops with status
#: ``lost_control``. 30 deg is far outside any controlled flight of this vehicle (the
#: verification requirement is 0.5 deg) and well before the aerodynamic loads or the
#: tumbling-rate stop would end the run.
LOSS_OF_CONTROL_DEG = 30.0


@dataclass(frozen=True)
class LoopInsertion:
    """A loop-gain factor and an extra delay at the nozzle-command break point.

    From ``t_on_s`` on, the flight computer's output of loop x, y and z (the nozzle
    command ``xi_cmd``, ``zeta_cmd``, ``zeta_diff``) is multiplied by ``gain[i]`` and
    delayed by ``delay_s[i]`` seconds (a delayed zero-order hold, resolved to the
    integration step). Used by the nonlinear confirmation of the linear margins
    (:mod:`launchctl.design.confirm`).
    """

    t_on_s: float
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    delay_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.t_on_s, int | float) and math.isfinite(self.t_on_s) and self.t_on_s >= 0):
            raise ConfigError(f"insertion.t_on_s must be a finite time >= 0 s, got {self.t_on_s!r}")
        g = tuple(float(v) for v in self.gain)
        d = tuple(float(v) for v in self.delay_s)
        if len(g) != 3 or len(d) != 3:
            raise ConfigError("insertion.gain and insertion.delay_s need 3 values (loops x, y, z)")
        for i, v in enumerate(g):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"insertion.gain[{'xyz'[i]}] must be a finite loop-gain factor > 0, got {v!r}")
        for i, v in enumerate(d):
            if not (math.isfinite(v) and 0 <= v <= 5.0):
                raise ConfigError(f"insertion.delay_s[{'xyz'[i]}] must be in [0, 5] s, got {v!r}")
        object.__setattr__(self, "gain", g)
        object.__setattr__(self, "delay_s", d)

    def arrays(self, ctrl_period_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The ``brk`` and ``hist`` arrays of :func:`launchctl.core.integrator.run_loop`.

        Parameters
        ----------
        ctrl_period_s : float
            Flight-computer period, s (sizes the command history of the delay).

        Returns
        -------
        brk : numpy.ndarray (7,)
            ``[t_on_s, gain x, y, z, delay_s x, y, z]``.
        hist : numpy.ndarray (n + 1, 4)
            Zeroed history of the delayed commands, ``n = ceil(max(delay_s) / ctrl_period_s) + 3``.
        """
        n = int(math.ceil(max(self.delay_s) / ctrl_period_s)) + 3
        return (np.array([self.t_on_s, *self.gain, *self.delay_s], dtype=float),
                np.zeros((n + 1, 4)))


@dataclass(frozen=True)
class Disturbances:
    """Which disturbances are on (each switches on its own)."""

    aero: bool = False
    thrust: bool = False
    nozzle: bool = False
    wind: bool = False

    @classmethod
    def parse(cls, spec: str | Sequence[str] | Disturbances | None) -> Disturbances:
        """``"none"``, ``"all"`` or a comma list of ``aero``, ``thrust``, ``nozzle``, ``wind``.

        ``wind`` switches on the vehicle file's ``[wind]`` section (zero in the built-in
        vehicle, so ``all`` changes nothing there).

        Parameters
        ----------
        spec : str, sequence of str, Disturbances or None
            The text (or its items); a :class:`Disturbances` is returned as it is; None,
            ``"none"`` and an empty list: all off.

        Returns
        -------
        Disturbances
            The switches.

        Raises
        ------
        ConfigError
            An unknown kind.
        """
        if spec is None:
            return cls()
        if isinstance(spec, Disturbances):
            return spec
        items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
        if items in (["none"], []):
            return cls()
        if items == ["all"]:
            return cls(True, True, True, True)
        for it in items:
            if it not in DISTURBANCE_KINDS:
                raise ConfigError(
                    f"disturbances: unknown kind {it!r} (use none, all, or a comma list of "
                    f"{', '.join(DISTURBANCE_KINDS)})")
        return cls(*(k in items for k in DISTURBANCE_KINDS))

    @property
    def any(self) -> bool:
        return self.aero or self.thrust or self.nozzle or self.wind

    def __str__(self) -> str:
        on = [k for k in DISTURBANCE_KINDS if getattr(self, k)]
        return ",".join(on) if on else "none"


class PythonController(Protocol):
    """A flight-computer hook written in Python.

    ``update(t, meas, ref)`` is called at the flight-computer rate with the time (s),
    the measured attitude and rates ``meas = (psi, theta, phi, p, q, r)`` (rad, rad/s),
    and the guidance reference ``ref`` (psi, theta, phi, and their rates); it returns
    the commands ``(xi_cmd, zeta_cmd, zeta_diff)`` in rad, held until the next call.
    """

    def update(self, t: float, meas: np.ndarray, ref: np.ndarray) -> Sequence[float]:
        """One flight-computer tick.

        Parameters
        ----------
        t : float
            Flight time, s.
        meas : numpy.ndarray (6,)
            Measured ``(psi, theta, phi, p, q, r)``, rad and rad/s (body rates omega_B).
        ref : numpy.ndarray (6,)
            Guidance reference ``(psi, theta, phi)`` and their rates, rad and rad/s.

        Returns
        -------
        sequence of float
            The 3 finite commands ``(xi_cmd, zeta_cmd, zeta_diff)``, rad, held until the next tick.
        """
        ...


@dataclass(frozen=True)
class Kernel:
    """A compiled flight-computer law: its code and parameter/initial-state arrays."""

    fcs_code: int
    cparams: np.ndarray
    cstate: np.ndarray
    law: str = ""


@dataclass(frozen=True)
class GuidanceKernel:
    """A compiled guidance law: its code and parameter array (copied for each run)."""

    guid_code: int
    gparams: np.ndarray


class _StatePart:
    """A read-only attribute of :class:`SimResult`: the columns of its state histories ``x``
    of one part of the state (a key of :data:`launchctl.core.model.STATE_SLICES`)."""

    def __init__(self, part: str, doc: str) -> None:
        self._slice = M.STATE_SLICES[part]
        self.__doc__ = doc

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _StatePart: ...

    @overload
    def __get__(self, obj: SimResult, owner: type | None = None) -> np.ndarray: ...

    def __get__(self, obj: SimResult | None, owner: type | None = None) -> np.ndarray | _StatePart:
        return self if obj is None else obj.x[:, self._slice]

    def __set__(self, obj: SimResult, value: object) -> None:
        raise AttributeError("a part of the state histories is read-only (set SimResult.x)")


@dataclass
class SimResult:
    """Outcome of one run (like scipy's ``OdeResult``).

    Attributes
    ----------
    status : str
        ``done`` (the requested stop was reached), ``impact``, ``diverged``,
        ``tumbling`` or ``t_max``.
    success : bool
        True when the requested stop was reached.
    message : str
        What happened, with the time.
    t : numpy.ndarray (n,)
        Output times, s.
    x : numpy.ndarray (n, 16) or (n, 36)
        States (names :data:`launchctl.core.model.STATE_NAMES`, then with slosh or bending
        on :data:`launchctl.core.model.EXT_STATE_NAMES`).
    aux : numpy.ndarray (n, N_AUX)
        Derived quantities (names :data:`launchctl.core.model.AUX_NAMES`).
    cmd : numpy.ndarray (n, 3)
        Held nozzle commands, rad.
    ref : numpy.ndarray (n, 6)
        Guidance reference (psi, theta, phi, rates), rad and rad/s.
    events : dict
        ``burnout_time_s``, ``apogee_time_s``, ``apogee_m``, ``impact_time_s`` (nan if none);
        ``aero_extrapolated`` (only when the flight left the aerodynamic table's Mach range,
        where the table's end values are held): :func:`aero_extrapolation`'s dict.
    """

    status: str
    success: bool
    message: str
    t: np.ndarray
    x: np.ndarray
    aux: np.ndarray
    cmd: np.ndarray
    ref: np.ndarray
    events: dict[str, Any]
    seed: int | None
    disturbances: str
    config_hash: str
    until: str
    t_final_s: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.euler = euler_from_quat_array(self.x[:, M.STATE_SLICES["q_EB"]])

    # ------------------------------------------------------------------ signals
    r_E = _StatePart("r_E", "Position in the earth frame (n, 3), m.")
    v_E = _StatePart("v_E", "Velocity in the earth frame (n, 3), m/s.")
    q_EB = _StatePart("q_EB", "Body-to-earth attitude quaternion, scalar first (n, 4).")
    omega_B = _StatePart("omega_B", "Body rates (n, 3), rad/s.")
    nozzle_rad = _StatePart("nozzle", "Nozzle servo angles xi, zeta_L, zeta_R (n, 3), rad.")

    def signal(self, name: str) -> np.ndarray:
        """Time history of a named signal (see :meth:`signals`).

        Parameters
        ----------
        name : str
            A state, auxiliary, structural-state, Euler-angle (``psi_rad``, ...), command
            (:data:`CMD_NAMES`) or reference (:data:`REF_NAMES`) name.

        Returns
        -------
        numpy.ndarray (n,)
            The signal at each output time, in the unit :meth:`signals` gives.

        Raises
        ------
        KeyError
            An unknown name, or a structural state of a rigid-vehicle run.
        """
        if name in M.STATE_NAMES:
            return self.x[:, M.STATE_NAMES.index(name)]
        if name in M.AUX_NAMES:
            return self.aux[:, M.AUX_NAMES.index(name)]
        if name in M.EXT_STATE_NAMES:
            if self.x.shape[1] < M.N_STATE_EXT:
                raise KeyError(f"signal {name!r} is a slosh or bending state: this run flew the rigid vehicle "
                               f"(simulate(..., slosh=True) or flex=True)")
            return self.x[:, M.N_STATE + M.EXT_STATE_NAMES.index(name)]
        if name in ("psi_rad", "theta_rad", "phi_rad"):
            return self.euler[:, ("psi_rad", "theta_rad", "phi_rad").index(name)]
        if name in CMD_NAMES:
            return self.cmd[:, CMD_NAMES.index(name)]
        if name in REF_NAMES:
            return self.ref[:, REF_NAMES.index(name)]
        raise KeyError(f"unknown signal {name!r}; see SimResult.signals()")

    @staticmethod
    def signals() -> dict[str, str]:
        """All signal names with their units.

        Returns
        -------
        dict of str to str
            Unit of each name :meth:`signal` accepts (states, structural states, auxiliary
            signals, Euler angles, commands, reference).
        """
        out = dict(zip(M.STATE_NAMES, M.STATE_UNITS, strict=True))
        out.update(dict(zip(M.EXT_STATE_NAMES, M.EXT_STATE_UNITS, strict=True)))
        out.update(dict(M.AUX_SIGNALS))
        out.update({"psi_rad": "rad", "theta_rad": "rad", "phi_rad": "rad"})
        out.update(dict.fromkeys(CMD_NAMES, "rad"))
        out.update(dict(zip(REF_NAMES, ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s"), strict=True)))
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signal(name)


CMD_NAMES = ("xi_cmd_rad", "zeta_cmd_rad", "zeta_diff_cmd_rad")
REF_NAMES = ("psi_ref_rad", "theta_ref_rad", "phi_ref_rad",
             "psi_ref_rate_rad_s", "theta_ref_rate_rad_s", "phi_ref_rate_rad_s")

_UNTIL = {"burnout": itg.UNTIL_BURNOUT, "apogee": itg.UNTIL_APOGEE, "impact": itg.UNTIL_IMPACT}


def aero_extrapolation(t: np.ndarray, mach: np.ndarray, table_mach: np.ndarray) -> dict[str, Any] | None:
    """Where a flight left the Mach range of its aerodynamic table (None: it did not).

    The compiled model holds the table's end values outside its range (constant
    coefficients); this finds it afterwards, from the recorded Mach history.

    Parameters
    ----------
    t, mach : numpy.ndarray (n,)
        The recorded times (s) and Mach numbers of the flight.
    table_mach : numpy.ndarray
        The table's Mach column (increasing).

    Returns
    -------
    dict or None
        ``mach_min``, ``mach_max`` (the flight's), ``table_mach_min``, ``table_mach_max``,
        ``outside_mach_ranges`` (``[[a, b], ...]``: the Mach ranges flown outside the table),
        ``first_time_s`` (the first recorded time outside) and ``time_outside_s``.
    """
    lo, hi = float(table_mach[0]), float(table_mach[-1])
    m = np.asarray(mach, dtype=float)
    ok = np.isfinite(m)
    if not ok.any():
        return None
    tol = 1e-9 * max(1.0, hi)
    outside = ok & ((m < lo - tol) | (m > hi + tol))
    if not outside.any():
        return None
    fmin, fmax = float(m[ok].min()), float(m[ok].max())
    ranges = ([[fmin, lo]] if fmin < lo - tol else []) + ([[hi, fmax]] if fmax > hi + tol else [])
    dt = np.diff(np.asarray(t, dtype=float))
    return {"mach_min": fmin, "mach_max": fmax, "table_mach_min": lo, "table_mach_max": hi,
            "outside_mach_ranges": ranges, "first_time_s": float(t[int(np.argmax(outside))]),
            "time_outside_s": float(dt[outside[:-1]].sum()) if dt.size else 0.0}


def parse_until(until: str | float) -> tuple[int, float, str]:
    """``burnout``, ``apogee``, ``impact`` or a time in seconds.

    Parameters
    ----------
    until : str or float
        An event name, or a stop time > 0 s (a number or its text).

    Returns
    -------
    code : int
        The integrator's stop code (:mod:`launchctl.core.integrator` ``UNTIL_*``).
    t_until : float
        The stop time, s (NaN for an event).
    text : str
        The stop as written in results (``"burnout"``, ``"60"``).

    Raises
    ------
    ConfigError
        Neither an event nor a finite time > 0.
    """
    if isinstance(until, str) and until in _UNTIL:
        return _UNTIL[until], math.nan, until
    try:
        tu = float(until)
    except (TypeError, ValueError):
        raise ConfigError(f"until must be burnout, apogee, impact or a time in s, got {until!r}") from None
    if not math.isfinite(tu) or tu <= 0:
        raise ConfigError(f"until must be a time > 0 s, got {until!r}")
    return itg.UNTIL_TIME, tu, f"{tu:g}"


def _vec3(name: str, v: Sequence[float]) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be 3 numbers, got {v!r}") from None
    if a.shape != (3,):
        raise ConfigError(f"{name} must be 3 numbers, got {len(a)}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite, got {v!r}")
    return a


def initial_state(euler0_rad: Sequence[float] = (0.0, 0.0, 0.0),
                  omega0_B_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
                  r0_E_m: Sequence[float] = (0.0, 0.0, 0.0),
                  v0_E_mps: Sequence[float] = (0.0, 0.0, 0.0),
                  nozzle0_rad: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """State vector from an initial attitude (psi, theta, phi) and rates.

    Parameters
    ----------
    euler0_rad : 3 floats
        Attitude (psi, theta, phi), rad; theta inside (-pi/2, pi/2).
    omega0_B_rad_s : 3 floats
        Body rates omega_B, rad/s.
    r0_E_m : 3 floats
        Position in the earth frame E, m.
    v0_E_mps : 3 floats
        Velocity in the earth frame E, m/s.
    nozzle0_rad : 3 floats
        Nozzle servo angles (xi, zeta_L, zeta_R), rad.

    Returns
    -------
    numpy.ndarray (16,)
        The rigid state ``[r_E, v_E, q_EB, omega_B, nozzle]``.

    Raises
    ------
    ConfigError
        A value is not 3 finite numbers, or theta is outside (-90, 90) deg.
    """
    e = _vec3("euler0_rad", euler0_rad)
    if abs(e[1]) >= math.pi / 2:
        raise ConfigError(f"euler0 theta must be inside (-90, 90) deg, got {math.degrees(e[1]):g}")
    x = np.zeros(M.N_STATE)
    x[0:3] = _vec3("r0_E_m", r0_E_m)
    x[3:6] = _vec3("v0_E_mps", v0_E_mps)
    x[6:10] = quat_from_euler(e[0], e[1], e[2])
    x[10:13] = _vec3("omega0_B_rad_s", omega0_B_rad_s)
    x[13:16] = _vec3("nozzle0_rad", nozzle0_rad)
    return x


AERO_NOISE_COLUMNS = (0, 1, 2, 8, 9)


def draw_noise(vehicle: Vehicle, n: int, seed: int | None) -> np.ndarray:
    """The (n, N_NOISE) standard-normal noise samples of a run, from one seeded PCG64.

    The ten fluctuation columns are drawn as white N(0, 1) in one call (so a longer
    run extends a shorter one: the first rows are the same). When the vehicle's turbulence
    is on, the five inputs of the Dryden filter (columns 13-17) are white N(0, 1) on the
    stream ``[seed, 2]``; the flight loop filters them at the airspeed actually flown
    (:func:`launchctl.core.model.turbulence_update`), so the three turbulence-velocity
    columns (10-12) stay zero here. The aerodynamic columns (C_L, C_D, CoP,
    buffet) are then made first-order Gauss-Markov with the vehicle's
    ``disturbances.aero_correlation_time_s`` (still unit variance):
    ``n_k = a n_{k-1} + sqrt(1 - a^2) w_k``, ``a = exp(-T_s / tau)``.
    A flight draws them as it goes (:class:`NoiseStream`), the same rows bit for bit.

    Parameters
    ----------
    vehicle : Vehicle
        Its turbulence, disturbance sample rate and aerodynamic correlation time.
    n : int
        Rows (noise samples, one per ``disturbances.sample_rate_hz`` period).
    seed : int or None
        Seed of the white columns (None: fresh entropy).

    Returns
    -------
    numpy.ndarray (n, N_NOISE)
        The noise rows (:data:`launchctl.core.model.N_NOISE` columns: unit variance, the
        turbulence-velocity columns zero).
    """
    return NoiseStream(vehicle, seed, n).rows[:n]


class NoiseStream:
    """The noise rows of :func:`draw_noise`, drawn as a flight needs them: ``ensure(n)``
    extends :attr:`rows` (by at least half its length) with the rows a single draw of
    more rows would give, the generators and the Gauss-Markov filter carried on."""

    def __init__(self, vehicle: Vehicle, seed: int | None, n: int) -> None:
        self._white = np.random.default_rng(seed)
        self._turb = (np.random.default_rng([0 if seed is None else int(seed), 2])
                      if vehicle.wind.turbulence_sigma_mps > 0 else None)
        tau = vehicle.disturbances.aero_correlation_time_s
        self._a = math.exp(-1.0 / (vehicle.disturbances.sample_rate_hz * tau)) if tau > 0 else None
        self._zf: np.ndarray | None = None
        self.rows = np.zeros((0, M.N_NOISE))
        self._draw(n)

    def ensure(self, n: int) -> np.ndarray:
        """At least ``n`` rows; returns :attr:`rows`.

        Parameters
        ----------
        n : int
            Rows needed.

        Returns
        -------
        numpy.ndarray (m, N_NOISE)
            All the rows drawn so far, ``m >= n``.
        """
        have = self.rows.shape[0]
        if n > have:
            self._draw(max(n, int(have * 1.5) + 1) - have)
        return self.rows

    def _draw(self, n: int) -> None:
        w = np.zeros((n, M.N_NOISE))
        w[:, :10] = self._white.standard_normal((n, 10))
        if self._turb is not None:
            k = M.NZ_TURB_WHITE
            w[:, k:k + 5] = self._turb.standard_normal((n, 5))
        if self._a is not None and n > 0:
            from scipy.signal import lfilter

            a = self._a
            cols = list(AERO_NOISE_COLUMNS)
            zi = w[0, cols] * a if self._zf is None else self._zf  # start stationary: n_0 = w_0
            y, zf = lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], w[:, cols], axis=0, zi=zi[None, :])
            w[:, cols] = y
            self._zf = zf[0]
        self.rows = np.concatenate([self.rows, w]) if self.rows.shape[0] else w


def _steps(period_s: float, dt: float, name: str) -> int:
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"{name}: the rate must be a finite number > 0")
    n = period_s / dt
    if n < 1 - 1e-9 or abs(n - round(n)) > 1e-6:
        raise ConfigError(f"{name}: period {period_s:g} s must be a whole number (>= 1) of steps of {dt:g} s")
    return int(round(n))


def simulate(vehicle: Vehicle | None = None, *, euler0_rad: Sequence[float] = (0.0, 0.0, 0.0),
             omega0_B_rad_s: Sequence[float] = (0.0, 0.0, 0.0), x0: np.ndarray | None = None,
             t0: float = 0.0, disturbances: str | Disturbances | None = "none", seed: int | None = 0,
             until: str | float = "burnout", controller: Any = None, guidance: Any = None, step_s: float | None = None,
             output_rate_hz: float | None = None, controller_rate_hz: float | None = None,
             wind_E_mps: np.ndarray | None = None, wind_rate_hz: float | None = None,
             torque_B_Nm: Sequence[float] = (0.0, 0.0, 0.0), cmd0_rad: Sequence[float] = (0.0, 0.0, 0.0),
             frozen_mass_time_s: float = -1.0, noise: np.ndarray | None = None,
             insertion: LoopInsertion | None = None,
             max_attitude_error_rad: float | None = math.radians(LOSS_OF_CONTROL_DEG),
             slosh: bool | None = None, flex: bool | None = None) -> SimResult:
    """Fly the first stage from the pad (or from ``x0`` at ``t0``).

    Parameters
    ----------
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    euler0_rad : (psi, theta, phi)
        Initial attitude, rad (ignored when ``x0`` is given).
    omega0_B_rad_s : 3 floats
        Initial body rates omega_B, rad/s (ignored when ``x0`` is given).
    x0 : numpy.ndarray, optional
        Initial state (:func:`initial_state`'s layout, unit quaternion; 16 values or
        :data:`launchctl.core.model.N_STATE_EXT`), to continue a flight.
    t0 : float
        Start time, s (the flight time of ``x0``).
    disturbances : str or Disturbances
        ``none``, ``all`` or a comma list of ``aero``, ``thrust``, ``nozzle``, ``wind``.
    seed : int
        Seed of the ``numpy.random.Generator`` (PCG64) drawing all noise.
    until : str or float
        ``burnout``, ``apogee``, ``impact``, or a time in s.
    controller : Kernel, PythonController or None
        None holds the nozzles at ``cmd0_rad`` (open loop). Objects with a ``kernel()``
        method (:class:`launchctl.flight.control.PIDController`, ...) are compiled laws. A hook
        that offers a compiled twin (``compiled_flight_computer``/``absorb_compiled``:
        :class:`launchctl.flight.flight_computer.EstimatingFlightComputer`) flies it in one
        compiled call (:func:`launchctl.core.integrator.run_sensed`), other hooks through
        ``update`` once per flight-computer period.
    guidance : object with ``kernel() -> GuidanceKernel``, GuidanceKernel or None
        Attitude reference; None: vertical, zero roll.
    step_s : float, optional
        Integration (RK4) step, s; default the vehicle's ``simulation.step_s`` (``flex.step_s``
        with bending on).
    output_rate_hz, controller_rate_hz : float, optional
        Rates of the records and of the flight computer, Hz (each period a whole number of
        steps); default the vehicle's ``simulation`` values.
    wind_E_mps : numpy.ndarray (n, 3), optional
        Earth-frame wind samples at ``wind_rate_hz``, held between samples.
    wind_rate_hz : float, optional
        Rate of the wind samples, Hz; default one sample per step.
    torque_B_Nm : 3 floats
        Constant external body torque, N m.
    cmd0_rad : 3 floats
        Initial held nozzle command ``(xi_cmd, zeta_cmd, zeta_diff)``, rad (the whole
        flight's command in open loop).
    frozen_mass_time_s : float
        If >= 0, mass properties and thrust are frozen at that time (for linear studies).
    noise : numpy.ndarray (n, N_NOISE), optional
        Standard-normal samples to use instead of drawing them from ``seed``.
    insertion : LoopInsertion, optional
        A loop-gain factor and extra delay at the nozzle-command break point (for the
        nonlinear confirmation of margins).
    max_attitude_error_rad : float or None
        Loss-of-control limit of a closed-loop run, rad (default
        :data:`LOSS_OF_CONTROL_DEG`); ``None`` disables it. Open-loop runs have none.
    slosh, flex : bool, optional
        Propellant slosh and bending modes in the plant (issue 17,
        :mod:`launchctl.vehicle.structure`); None: as the vehicle file's ``slosh.enabled`` and
        ``flex.enabled`` say. With either on the state has
        :data:`launchctl.core.model.N_STATE_EXT` values (the structural states after the
        rigid ones; an ``x0`` of the rigid 16 is padded with zeros), and with bending on
        the step is ``flex.step_s`` unless ``step_s`` is given.

    Returns
    -------
    SimResult
    """
    veh = vehicle if vehicle is not None else load_vehicle()
    fl = _set_up(veh, euler0_rad=euler0_rad, omega0_B_rad_s=omega0_B_rad_s, x0=x0, t0=t0,
                 disturbances=disturbances, seed=seed, until=until, step_s=step_s,
                 output_rate_hz=output_rate_hz, controller_rate_hz=controller_rate_hz,
                 wind_E_mps=wind_E_mps, wind_rate_hz=wind_rate_hz, torque_B_Nm=torque_B_Nm,
                 frozen_mass_time_s=frozen_mass_time_s, noise=noise, slosh=slosh, flex=flex)
    _set_up_loop(fl, cmd0_rad, guidance, insertion, max_attitude_error_rad, controller)
    controller, cstate, (n_out, status, t_end, nz) = _fly(fl, controller)
    n_out = _append_final_state(fl, n_out, t_end, nz)
    return _result(fl, n_out, status, t_end, controller=controller, guidance=guidance, cstate=cstate)


def _set_up(veh: Vehicle, *, euler0_rad: Sequence[float], omega0_B_rad_s: Sequence[float],
            x0: np.ndarray | None, t0: float, disturbances: str | Disturbances | None, seed: int | None,
            until: str | float, step_s: float | None, output_rate_hz: float | None,
            controller_rate_hz: float | None, wind_E_mps: np.ndarray | None, wind_rate_hz: float | None,
            torque_B_Nm: Sequence[float], frozen_mass_time_s: float, noise: np.ndarray | None,
            slosh: bool | None, flex: bool | None) -> _Flight:
    """The plant, inputs, steps and initial state of a :func:`simulate` flight, checked
    (the arguments of :func:`simulate`), with the histories sized for its first chunk."""
    dist = Disturbances.parse(disturbances)
    code, t_until, until_s = parse_until(until)
    sim = veh.simulation
    use_slosh = veh.slosh.enabled if slosh is None else bool(slosh)
    use_flex = veh.flex.enabled if flex is None else bool(flex)
    dt = float(step_s) if step_s is not None else (veh.flex.step_s if use_flex else sim.step_s)
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"step_s must be > 0, got {step_s!r}")
    out_every, ctrl_every, noise_every = _tick_steps(veh, dt, output_rate_hz, controller_rate_hz, wind_rate_hz)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    n_steps, step0 = _horizon(veh, code, t_until, t0, dt)
    p = pack_params(veh, aero=dist.aero, thrust=dist.thrust, nozzle=dist.nozzle,
                      frozen_mass_time_s=frozen_mass_time_s, wind=dist.wind)
    n_state = M.N_STATE
    if use_slosh or use_flex:
        from launchctl.vehicle.structure import extend_params

        p = extend_params(p, veh, slosh=use_slosh, flex=use_flex)
        n_state = M.N_STATE_EXT
    breaks, coefs = aero_spline(veh)
    nz, noise_to = _noise_feed(veh, dist, noise, seed, step0 + n_steps, noise_every)
    turb = np.zeros(M.N_TURB)
    turb[0] = -1.0  # no noise row filtered yet
    wind, wind_every = _wind_samples(wind_E_mps, wind_rate_hz, dt)
    torque = _vec3("torque_B_Nm", torque_B_Nm)
    xs = _start_state(x0, euler0_rad, omega0_B_rad_s, n_state)

    # the recorded histories grow by chunks (issue 18): sized for the first chunk (the whole
    # burn and two minutes after it, or the horizon if shorter), never for t_max up front
    first = n_steps if code in (itg.UNTIL_BURNOUT, itg.UNTIL_TIME) and n_steps <= FIRST_CHUNK_MAX_STEPS else \
        min(n_steps, max(1, int(math.ceil((max(veh.burn_time_s - t0, 0.0) + FIRST_CHUNK_AFTER_BURNOUT_S) / dt))))
    events = np.full(4, np.nan)
    if t0 > veh.burn_time_s:
        events[0] = veh.burn_time_s
    return _Flight(veh=veh, dist=dist, seed=seed, until_s=until_s, slosh=use_slosh, flex=use_flex, t0=t0, xs=xs,
                   step0=step0, n_steps=n_steps, dt=dt, p=p, breaks=breaks, coefs=coefs, nz=nz, noise_to=noise_to,
                   noise_every=noise_every, wind=wind, wind_every=wind_every, torque=torque, ctrl_every=ctrl_every,
                   out_every=out_every, rec=_Records(first // out_every + 2, n_state), code=code, t_until=t_until,
                   t_max=sim.t_max_s, max_rate=sim.max_body_rate_rad_s, events=events, x_end=np.empty(n_state),
                   turb=turb, first=first)


def _set_up_loop(fl: _Flight, cmd0_rad: Sequence[float], guidance: Any, insertion: LoopInsertion | None,
                 max_attitude_error_rad: float | None, controller: Any) -> None:
    """The held command, guidance, break-point insertion and loss-of-control limit of a
    :func:`simulate` flight into ``fl``, checked."""
    fl.cmd = _vec3("cmd0_rad", cmd0_rad).copy()
    fl.gk = _guidance_kernel(guidance)
    fl.gparams = np.array(fl.gk.gparams, dtype=float)  # the loop keeps guidance state in it: copy
    if insertion is not None and not isinstance(insertion, LoopInsertion):
        raise ConfigError(f"insertion must be a LoopInsertion, got {type(insertion).__name__}")
    if insertion is not None:
        fl.brk, fl.hist = insertion.arrays(fl.ctrl_every * fl.dt)
    if max_attitude_error_rad is not None and not (isinstance(max_attitude_error_rad, int | float)
                                                   and max_attitude_error_rad > 0):
        raise ConfigError(f"max_attitude_error_rad must be > 0 rad or None, got {max_attitude_error_rad!r}")
    fl.att_lim = (math.inf if controller is None or max_attitude_error_rad is None
                  else float(max_attitude_error_rad))


def _fly(fl: _Flight, controller: Any) -> tuple[Any, np.ndarray | None, tuple[int, int, float, np.ndarray]]:
    """Fly ``fl`` with the flight computer of :func:`simulate`: a compiled law (or none), a
    hook with a compiled twin, or a Python hook. Returns the controller (a law's
    :class:`Kernel`), the law's end state (None for a hook) and ``(n_out, status, t_end,
    the noise rows last held)``."""
    if controller is not None and not isinstance(controller, Kernel) and hasattr(controller, "kernel"):
        controller = controller.kernel()
    if controller is None or isinstance(controller, Kernel):
        k = controller if controller is not None else Kernel(0, np.zeros(1), np.zeros(1))
        cstate = np.array(k.cstate, dtype=float)
        return controller, cstate, _fly_kernel(fl, k, cstate)
    cfc = _compiled_hook(controller, _on_tick(fl.step0, fl.first, fl.n_steps, fl.ctrl_every), fl.ctrl_every)
    if cfc is not None:
        return controller, None, _fly_compiled_hook(fl, controller, cfc)
    if hasattr(controller, "update"):
        n_out, status, t_end = _run_python_hook(
            controller, fl.t0, fl.xs, fl.step0, fl.n_steps, fl.dt, fl.p, fl.breaks, fl.coefs, fl.noise_to,
            fl.noise_every, fl.wind, fl.wind_every, fl.torque, fl.ctrl_every, fl.cmd, fl.out_every, fl.rec,
            fl.code, fl.t_until, fl.t_max, fl.max_rate, fl.events, fl.x_end, fl.gk.guid_code, fl.gparams,
            fl.brk, fl.hist, fl.att_lim, fl.turb)
        return controller, None, (n_out, status, t_end, fl.nz)
    raise ConfigError(f"controller must be None, a Kernel or an object with update(t, meas, ref), got {type(controller).__name__}")


def _tick_steps(veh: Vehicle, dt: float, output_rate_hz: float | None, controller_rate_hz: float | None,
                wind_rate_hz: float | None) -> tuple[int, int, int]:
    """The rates of :func:`simulate` checked, and the steps of ``dt`` between the records,
    the flight-computer ticks and the noise samples."""
    sim = veh.simulation
    for nm, val in (("output_rate_hz", output_rate_hz), ("controller_rate_hz", controller_rate_hz),
                    ("wind_rate_hz", wind_rate_hz)):
        if val is not None and not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
            raise ConfigError(f"{nm} must be a finite number > 0 Hz, got {val!r}")
    out_every = _steps(1.0 / (output_rate_hz if output_rate_hz is not None else sim.output_rate_hz), dt,
                       "output_rate_hz")
    ctrl_every = _steps(1.0 / (controller_rate_hz if controller_rate_hz is not None else sim.controller_rate_hz),
                        dt, "controller_rate_hz")
    noise_every = _steps(1.0 / veh.disturbances.sample_rate_hz, dt, "disturbances.sample_rate_hz")
    return out_every, ctrl_every, noise_every


def _horizon(veh: Vehicle, code: int, t_until: float, t0: float, dt: float) -> tuple[int, int]:
    """The steps of a flight from ``t0`` to its horizon (the stop asked for, at most
    ``t_max``) and the global step index of ``t0``."""
    t_max = veh.simulation.t_max_s
    if code == itg.UNTIL_BURNOUT:
        horizon = veh.burn_time_s
        if t0 >= horizon:
            raise ConfigError(f"until=burnout but t0 = {t0:g} s is after burnout ({horizon:.3f} s)")
    elif code == itg.UNTIL_TIME:
        horizon = t_until
    else:
        horizon = t_max
    horizon = min(horizon, t_max)
    return int(math.ceil((horizon - t0) / dt - 1e-9)) + 1, int(round(t0 / dt))


def _noise_feed(veh: Vehicle, dist: Disturbances, noise: np.ndarray | None, seed: int | None, step_end: int,
                noise_every: int) -> tuple[np.ndarray, Callable[[int], np.ndarray]]:
    """The noise rows of a flight: the rows held at first, and ``noise_to(step)``, the rows
    through global step ``step`` (and the next sample; at most through ``step_end``, the
    horizon). Given (``noise``), drawn as the flight goes (the rows of :func:`draw_noise`
    for the whole horizon, when a disturbance is on) or one zero row."""
    noise_src: NoiseStream | None = None
    if noise is not None:
        nz = np.ascontiguousarray(noise, dtype=float)
        if nz.ndim != 2 or nz.shape[1] != M.N_NOISE:
            raise ConfigError(f"noise must be an (n, {M.N_NOISE}) array")
    elif dist.any:  # drawn as the flight goes (the rows of draw_noise for the whole horizon)
        noise_src = NoiseStream(veh, seed, 0)
        nz = noise_src.rows
    else:
        nz = np.zeros((1, M.N_NOISE))

    def noise_to(step: int) -> np.ndarray:
        """The noise rows through global step ``step`` (and the next sample)."""
        if noise_src is None:
            return nz
        return noise_src.ensure(min(step, step_end) // noise_every + 2)
    return nz, noise_to


def _wind_samples(wind_E_mps: np.ndarray | None, wind_rate_hz: float | None, dt: float) -> tuple[np.ndarray, int]:
    """The wind samples of :func:`simulate` checked (none: an empty array) and the steps
    between them."""
    if wind_E_mps is None:
        return np.zeros((0, 3)), 1
    wind = np.ascontiguousarray(wind_E_mps, dtype=float)
    if wind.ndim != 2 or wind.shape[1] != 3 or not np.all(np.isfinite(wind)):
        raise ConfigError("wind_E_mps must be a finite (n, 3) array")
    return wind, _steps(1.0 / (wind_rate_hz if wind_rate_hz is not None else 1.0 / dt), dt, "wind_rate_hz")


def _start_state(x0: np.ndarray | None, euler0_rad: Sequence[float], omega0_B_rad_s: Sequence[float],
                 n_state: int) -> np.ndarray:
    """The initial state of :func:`simulate` (from ``x0`` or the attitude and rates),
    checked, a rigid ``x0`` padded with zero structural states."""
    xs = initial_state(euler0_rad, omega0_B_rad_s) if x0 is None else np.array(x0, dtype=float)
    if xs.shape not in ((M.N_STATE,), (n_state,)) or not np.all(np.isfinite(xs)):
        raise ConfigError(f"x0 must be a finite state vector of {n_state} values"
                          + (f" (or the rigid {M.N_STATE})" if n_state != M.N_STATE else ""))
    if xs.shape[0] != n_state:
        xs = np.concatenate([xs, np.zeros(n_state - xs.shape[0])])
    qn = float(np.linalg.norm(xs[6:10]))
    if abs(qn - 1.0) > 1e-9:
        raise ConfigError(f"x0 quaternion must be unit, got norm {qn:.12g}")
    return xs


def _guidance_kernel(guidance: Any) -> GuidanceKernel:
    """The compiled guidance of :func:`simulate`'s ``guidance`` (None: vertical, zero roll)."""
    if guidance is None:
        return GuidanceKernel(0, np.zeros(1))
    if isinstance(guidance, GuidanceKernel):
        return guidance
    if hasattr(guidance, "kernel"):
        return guidance.kernel()
    raise ConfigError(f"guidance must be None or a guidance object, got {type(guidance).__name__}")


@dataclass
class _Flight:
    """The set-up of one flight of :func:`simulate`, shared by the ways to fly it: the
    arguments of :func:`launchctl.core.integrator.run_loop` that do not change from
    chunk to chunk (the arrays among them updated in place), the recorded histories and
    the steps of the first chunk."""

    veh: Vehicle
    dist: Disturbances
    seed: int | None
    until_s: str
    slosh: bool
    flex: bool
    t0: float
    xs: np.ndarray
    step0: int
    n_steps: int
    dt: float
    p: np.ndarray
    breaks: np.ndarray
    coefs: np.ndarray
    nz: np.ndarray
    noise_to: Callable[[int], np.ndarray]
    noise_every: int
    wind: np.ndarray
    wind_every: int
    torque: np.ndarray
    ctrl_every: int
    out_every: int
    rec: _Records
    code: int
    t_until: float
    t_max: float
    max_rate: float
    events: np.ndarray
    x_end: np.ndarray
    turb: np.ndarray
    first: int
    # the loop (_set_up_loop): held command, guidance, break-point insertion, loss-of-control limit
    cmd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gk: GuidanceKernel = field(default_factory=lambda: GuidanceKernel(0, np.zeros(1)))
    gparams: np.ndarray = field(default_factory=lambda: np.zeros(1))
    brk: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist: np.ndarray = field(default_factory=lambda: np.zeros((2, 4)))
    att_lim: float = math.inf


def _fly_kernel(fl: _Flight, k: Kernel, cstate: np.ndarray) -> tuple[int, int, float, np.ndarray]:
    """Fly a compiled law (or none), one compiled call per chunk: the loop carries every
    state in and out (plant, law ``cstate``, guidance, held command, turbulence filter,
    command history, events). Returns ``(n_out, status, t_end, noise rows)``."""
    rec = fl.rec
    n_out, done, t_end, x_seg, seg = 0, 0, fl.t0, fl.xs, fl.first
    while True:
        rec.ensure(n_out + seg // fl.out_every + 2)
        nz = fl.noise_to(fl.step0 + done + seg)
        n_out, status, t_end, k_done = itg.run_loop(
            t_end, x_seg, fl.step0 + done, seg, fl.dt, fl.p, fl.breaks, fl.coefs, nz, fl.noise_every, fl.wind,
            fl.wind_every, fl.torque, fl.ctrl_every, k.fcs_code, k.cparams, cstate, fl.gk.guid_code, fl.gparams,
            fl.cmd, fl.out_every, n_out, rec.t, rec.x, rec.aux, rec.cmd, rec.ref, fl.code, fl.t_until, fl.t_max,
            fl.max_rate, fl.events, fl.x_end, np.empty(6), np.empty(6), fl.brk, fl.hist, fl.att_lim, fl.turb,
            _NO_FC)
        done += k_done
        if status != itg.RUNNING or done >= fl.n_steps:
            return n_out, status, t_end, nz
        x_seg, seg = fl.x_end.copy(), min(fl.n_steps - done, CHUNK_STEPS)


def _fly_compiled_hook(fl: _Flight, controller: Any, cfc: Any) -> tuple[int, int, float, np.ndarray]:
    """Fly a flight computer that offers its compiled twin (EstimatingFlightComputer).

    One compiled call per chunk, each ending on a flight-computer tick and handing the
    next one the measurement and reference that tick sees (bit for bit the flight in one
    call), then the end state back to the object. The flight computer's sensor normals and
    per-tick records grow with the chunks too (ensure_ticks). Returns ``(n_out, status,
    t_end, noise rows)``.
    """
    rec = fl.rec
    n_out, done, t_end, x_seg, meas_ref = 0, 0, fl.t0, fl.xs, np.zeros(12)
    seg = _on_tick(fl.step0, fl.first, fl.n_steps, fl.ctrl_every)
    try:
        while True:
            rec.ensure(n_out + seg // fl.out_every + 2)
            cfc.ensure_ticks(-(-seg // fl.ctrl_every) + 1)
            nz = fl.noise_to(fl.step0 + done + seg)
            n_new, status, t_end = itg.run_sensed(
                t_end, x_seg, fl.step0 + done, seg, fl.dt, fl.p, fl.breaks, fl.coefs, nz, fl.noise_every, fl.wind,
                fl.wind_every, fl.torque, fl.ctrl_every, fl.cmd, fl.out_every, rec.t[n_out:], rec.x[n_out:],
                rec.aux[n_out:], rec.cmd[n_out:], rec.ref[n_out:], fl.code, fl.t_until, fl.t_max, fl.max_rate,
                fl.events, fl.x_end, fl.gk.guid_code, fl.gparams, fl.brk, fl.hist, fl.att_lim, fl.turb, done > 0,
                meas_ref, cfc.arrays())
            n_out += n_new  # (its records start at row n_out of the histories)
            done += seg
            if status != itg.RUNNING or done >= fl.n_steps or cfc.fi[sensed.FI_BAD]:
                break
            x_seg = fl.x_end.copy()
            seg = _on_tick(fl.step0 + done, CHUNK_STEPS, fl.n_steps - done, fl.ctrl_every)
    finally:
        controller.absorb_compiled(cfc)
    if cfc.fi[sensed.FI_BAD]:
        raise ConfigError(f"controller.update must return 3 finite commands, got {fl.cmd.copy()!r}")
    return n_out, status, t_end, nz


def _append_final_state(fl: _Flight, n_out: int, t_end: float, nz: np.ndarray) -> int:
    """Append the final state to the histories unless it is already the last record;
    returns the record count. ``nz``: the noise rows the flight last held."""
    rec = fl.rec
    rec.ensure(n_out + 1)  # room for the final state
    if n_out == 0 or rec.t[n_out - 1] < t_end - 1e-9:
        aux = np.empty(M.N_AUX)
        xd = np.empty(fl.x_end.shape[0])
        u = np.zeros(9)
        u[:3] = fl.cmd
        # the noise row of the final record: the horizon's last (as when the rows were drawn for
        # the whole horizon) if it has been drawn, else (a flight that ended at an event long
        # before its horizon) the row held at the final state
        j = (fl.step0 + fl.n_steps) // fl.noise_every
        if j >= nz.shape[0]:
            step_end = int(round(t_end / fl.dt))
            nz = fl.noise_to(step_end)
            j = min(step_end // fl.noise_every, nz.shape[0] - 1)
        M.eom(t_end, fl.x_end, u, fl.p, fl.breaks, fl.coefs, _noise_row(nz, j, fl.turb), xd, aux)
        rec.t[n_out], rec.x[n_out], rec.aux[n_out], rec.cmd[n_out] = t_end, fl.x_end, aux, fl.cmd
        rec.ref[n_out] = rec.ref[n_out - 1] if n_out > 0 else 0.0
        n_out += 1
    return n_out


def _result(fl: _Flight, n_out: int, status: int, t_end: float, *, controller: Any, guidance: Any,
            cstate: np.ndarray | None) -> SimResult:
    """The :class:`SimResult` of a flown flight (its first ``n_out`` records)."""
    rec, veh, until_s = fl.rec, fl.veh, fl.until_s
    msg = _message(status, t_end, until_s, fl.x_end, fl.max_rate, fl.att_lim)
    ev: dict[str, Any] = {"burnout_time_s": float(fl.events[0]), "apogee_time_s": float(fl.events[1]),
                          "apogee_m": float(fl.events[2]), "impact_time_s": float(fl.events[3])}
    tab_mach = veh.aero.table.mach
    ex = aero_extrapolation(rec.t[:n_out], rec.aux[:n_out, M.A_MACH], tab_mach)
    if ex is not None:
        ev["aero_extrapolated"] = ex
    return SimResult(status=STATUS_TEXT[status], success=status == itg.DONE, message=msg, t=rec.t[:n_out].copy(),
                     x=rec.x[:n_out].copy(), aux=rec.aux[:n_out].copy(), cmd=rec.cmd[:n_out].copy(),
                     ref=rec.ref[:n_out].copy(), events=ev, seed=fl.seed, disturbances=str(fl.dist),
                     config_hash=veh.config_hash(), until=until_s, t_final_s=float(t_end),
                     meta={"step_s": fl.dt, "output_every_steps": fl.out_every,
                           "controller_every_steps": fl.ctrl_every, "vehicle": veh.name,
                           "closed_loop": controller is not None,
                           # the end of the run, to continue it (flight-computer state,
                           # guidance state, held command)
                           "cstate_end": cstate.copy() if cstate is not None else None,
                           "gparams_end": fl.gparams.copy(), "cmd_end": fl.cmd.copy(),
                           "max_deflection_rad": veh.nozzle.max_deflection_rad,
                           "slosh": fl.slosh, "flex": fl.flex,
                           "aero_table_mach_range": (float(tab_mach[0]), float(tab_mach[-1])),
                           "transient_end_s": float(getattr(guidance, "transient_end_s", 0.0)),
                           "controller": (controller.law or "kernel") if isinstance(controller, Kernel)
                           else ("none" if controller is None else type(controller).__name__)})


def _compiled_hook(controller: Any, n_steps: int, ctrl_every: int) -> Any:
    """The compiled twin of a Python flight-computer hook, or None.

    A hook may offer one with ``compiled_flight_computer(max_ticks)`` (returning the
    arrays of :func:`launchctl.core.integrator.run_sensed`, or None to fly in Python) and
    ``absorb_compiled(arrays)`` (taking the end state back);
    :class:`launchctl.flight.flight_computer.EstimatingFlightComputer` does.
    """
    make = getattr(controller, "compiled_flight_computer", None)
    if make is None or not hasattr(controller, "absorb_compiled"):
        return None
    return make(-(-n_steps // ctrl_every) + 1)


def _noise_row(nz: np.ndarray, j: int, turb: np.ndarray) -> np.ndarray:
    """Noise row ``j`` as :func:`~launchctl.core.model.eom` sees it in the flight loop: the
    Dryden filter's last velocities (``turb``) added to the turbulence columns."""
    row = nz[j].copy()
    if turb[0] >= 0:
        row[M.NZ_TURB_VEL:M.NZ_TURB_VEL + 3] += turb[6:9]
    return row


def _message(status: int, t: float, until: str, x: np.ndarray, max_rate: float,
             max_att_err: float = math.inf) -> str:
    if status == itg.DONE:
        return f"reached {until} at t = {t:.3f} s"
    if status == itg.IMPACT:
        return f"ground impact at t = {t:.3f} s"
    if status == itg.NONFINITE:
        return f"diverged at t = {t:.3f} s: the state became NaN or infinite"
    if status == itg.QUAT_DRIFT:
        return f"diverged at t = {t:.3f} s: quaternion norm drifted by more than 1e-6 in one step"
    if status == itg.TUMBLING:
        w = float(np.linalg.norm(x[10:13]))
        return f"tumbling at t = {t:.3f} s: body rate {w:.2f} rad/s above the {max_rate:g} rad/s limit"
    if status == itg.LOST_CONTROL:
        return (f"lost control at t = {t:.3f} s: attitude error above the "
                f"{math.degrees(max_att_err):g} deg limit")
    if status == itg.T_MAX:
        return f"stopped at t_max = {t:.3f} s before reaching {until}"
    return f"stopped at t = {t:.3f} s"


#: Upper bound of the first chunk of a flight to a time or to burnout, in steps (the
#: whole flight in one compiled call up to it; beyond, chunks of :data:`CHUNK_STEPS`).
FIRST_CHUNK_MAX_STEPS = 1 << 20
#: A flight to an event (apogee, impact) first covers the burn and this long after it, s.
FIRST_CHUNK_AFTER_BURNOUT_S = 120.0
#: Steps of each later chunk; the recorded histories grow by at least this much at a time.
CHUNK_STEPS = 1 << 16


def _on_tick(step: int, want: int, left: int, ctrl_every: int) -> int:
    """Steps of a chunk from global step ``step``: about ``want``, ending on a
    flight-computer tick (a multiple of ``ctrl_every``) unless it is the last (``left``)."""
    if want >= left:
        return left
    end = (step + want) - (step + want) % ctrl_every
    return max(end - step, min(left, ctrl_every - step % ctrl_every))


class _Records:
    """The recorded histories of a flight, grown by chunks (copying what is recorded)."""

    def __init__(self, rows: int, n_state: int) -> None:
        self.t = np.empty(rows)
        self.x = np.empty((rows, n_state))
        self.aux = np.empty((rows, M.N_AUX))
        self.cmd = np.empty((rows, 3))
        self.ref = np.empty((rows, 6))

    def ensure(self, rows: int) -> None:
        """At least ``rows`` rows: grown geometrically (x 1.5), the recorded rows kept."""
        have = self.t.shape[0]
        if rows <= have:
            return
        new = max(rows, int(have * 1.5) + 1)
        for name in ("t", "x", "aux", "cmd", "ref"):
            old = getattr(self, name)
            a = np.empty((new,) + old.shape[1:])
            a[:have] = old
            setattr(self, name, a)


def _run_python_hook(ctrl: Any, t0: float, xs: np.ndarray, step0: int, n_steps: int, dt: float,
                     p: np.ndarray, breaks: np.ndarray, coefs: np.ndarray, noise_to: Any,
                     noise_every: int, wind: np.ndarray, wind_every: int, torque: np.ndarray,
                     ctrl_every: int, cmd: np.ndarray, out_every: int, rec: _Records,
                     code: int, t_until: float, t_max: float,
                     max_rate: float, events: np.ndarray, x_end: np.ndarray,
                     guid_code: int, gparams: np.ndarray, brk: np.ndarray, hist: np.ndarray,
                     att_lim: float, turb: np.ndarray) -> tuple[int, int, float]:
    """Drive :func:`run_loop` one flight-computer period at a time around a Python law."""
    x = xs.copy()
    t = t0
    step = step0
    n_out = 0
    done = 0
    status = itg.RUNNING
    dummy_p = np.zeros(1)
    meas = np.empty(6)
    ref = np.zeros(6)
    # the first measurement and reference; later ones come back from run_loop
    itg.hook_start(t, x, step, dt, p, breaks, coefs, noise_to(step), noise_every, wind, wind_every, cmd, turb,
                   guid_code, gparams, meas, ref)
    while done < n_steps:
        c = np.asarray(ctrl.update(t, meas.copy(), ref.copy()), dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ConfigError(f"controller.update must return 3 finite commands, got {c!r}")
        cmd[:] = c
        n = min(ctrl_every - (step % ctrl_every), n_steps - done)
        rec.ensure(n_out + n // out_every + 2)
        nz = noise_to(step + n)
        n_out, status, t, k = itg.run_loop(
            t, x, step, n, dt, p, breaks, coefs, nz, noise_every, wind, wind_every, torque,
            ctrl_every, 0, dummy_p, dummy_p, guid_code, gparams, cmd, out_every, n_out, rec.t, rec.x,
            rec.aux, rec.cmd, rec.ref, code, t_until, t_max, max_rate, events, x_end, meas, ref,
            brk, hist, att_lim, turb, _NO_FC)
        x[:] = x_end
        step += k
        done += k
        if status != itg.RUNNING:
            break
    return n_out, status, t
