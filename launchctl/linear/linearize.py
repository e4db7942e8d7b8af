"""Trim and numerical linearization along the gravity-turn path (frozen time).

A launcher accelerating along its path has no equilibrium: the translational
acceleration stays. The frozen-time models here are taken about the nominal flight's
state at time t with the mass properties and the thrust frozen at t; *trim* means
nozzle commands that zero the **angular** accelerations (paper Eq. 6) with the
servos at rest on them. The translational derivatives are left as they are and the
linear model describes perturbations about that moving point.

States of the linear model (15; attitude as three small angles, not four quaternion
components)::

    dx_E, dy_E, dz_E (m), dvx_E, dvy_E, dvz_E (m/s), dth_x, dth_y, dth_z (rad, body-axis
    rotation of the body from its nominal attitude: q = q0 (x) [1, dth/2]),
    dp, dq, dr (rad/s), dxi, dzeta_L, dzeta_R (rad)

Inputs (9): the three nozzle commands (rad), wind in the earth frame (m/s), body
torque (N m). Outputs (10): psi, theta, phi (rad), p, q, r (rad/s), alpha (rad),
the transverse specific forces a_x_B, a_y_B (m/s^2), and the airspeed (m/s).

Derivatives are central differences of the one equations-of-motion function
(:func:`launchctl.core.model.eom`), with a step scaled to each variable
(:data:`STEP_SCALE` times ``rel_step``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.core import fcs
from launchctl.core import model as M
from launchctl.core.frames import euler_from_quat, quat_multiply
from launchctl.core.integrator import measurement_from_state
from launchctl.core.jacobians import guidance_jacobians
from launchctl.errors import ConfigError, TrimError
from launchctl.vehicle.config import Vehicle, load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params

LIN_STATES = ("dx_E", "dy_E", "dz_E", "dvx_E", "dvy_E", "dvz_E", "dth_x", "dth_y", "dth_z",
              "dp_B", "dq_B", "dr_B", "dxi", "dzeta_L", "dzeta_R")
#: Index of each linear state by name (no magic index in the package).
LIN_STATE_INDEX = {n: i for i, n in enumerate(LIN_STATES)}
LIN_STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad",
                   "rad/s", "rad/s", "rad/s", "rad", "rad", "rad")
#: The structural states a slice may carry after the rigid ones (issue 17), in this order:
#: the slosh pendulum angles and rates (rad, rad/s) when the vehicle's slosh is on, the
#: modal coordinates and rates of the bending modes (m kg^0.5, per second) when its bending
#: is on (``flex.n_modes`` per plane). The names are those of the nonlinear state
#: (:data:`launchctl.core.model.EXT_STATE_NAMES`).
EXT_LIN_STATES = M.EXT_STATE_NAMES
EXT_LIN_STATE_UNITS = M.EXT_STATE_UNITS
LIN_INPUTS = M.INPUT_NAMES
LIN_INPUT_UNITS = M.INPUT_UNITS
LIN_OUTPUTS = ("psi", "theta", "phi", "p_B", "q_B", "r_B", "alpha", "a_x_B", "a_y_B", "airspeed")
LIN_OUTPUT_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s", "rad", "m/s^2", "m/s^2", "m/s")
# characteristic size of each variable; the finite-difference step is rel_step times it
STEP_SCALE = np.array([100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3,
                       1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3])
#: Characteristic size of the structural states (rad, rad/s; m kg^0.5 and per second):
#: the structure's equations are linear in them except the pendulums' sin, so the
#: difference step matters little.
EXT_STEP_SCALE = 1e-3
INPUT_SCALE = np.array([1e-3, 1e-3, 1e-3, 1.0, 1.0, 1.0, 1e4, 1e4, 1e4])
DEFAULT_REL_STEP = 1e-3

CHANNELS = {  # loop -> (attitude output, command input, rate output, body-error state)
    "x": ("phi", "xi_cmd", "p_B", "dth_x"),
    "y": ("theta", "zeta_cmd", "q_B", "dth_y"),
    "z": ("psi", "zeta_diff", "r_B", "dth_z"),
}
CMD_SIGN = {"x": 1.0, "y": -1.0, "z": -1.0}  # loop output -> nozzle command (core.fcs)

#: The guidance reference (outputs of :func:`launchctl.core.fcs.guidance_ref`), rad and rad/s.
REF_NAMES = ("psi_ref", "theta_ref", "phi_ref", "psi_ref_rate", "theta_ref_rate", "phi_ref_rate")
REF_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
#: What the flight computer senses (:func:`launchctl.core.integrator.measurement_from_state`), rad and rad/s.
MEAS_NAMES = ("psi_meas", "theta_meas", "phi_meas", "p_meas", "q_meas", "r_meas")
MEAS_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
#: The errors the laws act on (:func:`launchctl.core.fcs.attitude_error_body`): body-axis
#: attitude error (rad) and rate error (rad/s) of loops x, y, z.
ERR_NAMES = ("e_x", "e_y", "e_z", "de_x", "de_y", "de_z")
ERR_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
#: Keys of the flight-computer linearization stored with each slice (see
#: :func:`linearize_flight_computer`): guidance from the 15 states and the wind, attitude
#: error from the measurement and the reference.
FC_KEYS = ("guid_x", "guid_w", "err_meas", "err_ref")
#: The guidance's internal states seen by the linear model (:func:`linearize_flight_computer`,
#: ``guid_s``): the time integral of the cross-range position (m s), whose derivative is
#: ``dx_E``. Zero columns when the program has no such term.
GUIDANCE_STATES = ("guidance.xr_integral",)
GUIDANCE_STATE_UNITS = ("m s",)


#: The aerodynamic spline of the last vehicles linearized (the same vehicle object: no rebuild
#: per slice); bounded.
_SPLINE_CACHE: dict[int, tuple[Vehicle, np.ndarray, np.ndarray]] = {}


def _vehicle_ops(vehicle: Vehicle, t: float):
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=t)
    hit = _SPLINE_CACHE.get(id(vehicle))
    if hit is not None and hit[0] is vehicle:
        return p, hit[1], hit[2]
    breaks, coefs = aero_spline(vehicle)
    if len(_SPLINE_CACHE) > 8:
        _SPLINE_CACHE.clear()
    _SPLINE_CACHE[id(vehicle)] = (vehicle, breaks, coefs)
    return p, breaks, coefs


def structural_lin_states(vehicle: Vehicle) -> tuple[str, ...]:
    """The structural states of the vehicle's linear models (:data:`EXT_LIN_STATES` that
    its ``[slosh]`` and ``[flex]`` switch on); empty for a rigid vehicle.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (its ``slosh.enabled``, ``flex.enabled`` and ``flex.n_modes``).

    Returns
    -------
    tuple of str
        The slosh angles and rates (all four tanks-and-planes) when slosh is on, then the
        modal coordinates and their rates of ``flex.n_modes`` modes per plane when bending
        is on.
    """
    out: list[str] = []
    if vehicle.slosh.enabled:
        out += [n for n in EXT_LIN_STATES if n.startswith("slosh_")]
    if vehicle.flex.enabled:
        k = vehicle.flex.n_modes
        out += [f"eta_{a}{i + 1}" for a in "xy" for i in range(k)]
        out += [f"eta_{a}{i + 1}_rate" for a in "xy" for i in range(k)]
    return tuple(out)


def _ext_index(names: Sequence[str]) -> np.ndarray:
    """Positions in the nonlinear state of the structural linear states ``names``."""
    return np.array([M.N_STATE + EXT_LIN_STATES.index(n) for n in names], dtype=int)


def _full_state(x0: np.ndarray, dz: np.ndarray, ext: np.ndarray | None = None) -> np.ndarray:
    x = x0.copy()
    x[0:6] += dz[0:6]
    dq = np.array([1.0, 0.5 * dz[6], 0.5 * dz[7], 0.5 * dz[8]])
    dq /= np.linalg.norm(dq)
    x[6:10] = quat_multiply(x0[6:10], dq)
    x[10:16] += dz[9:15]
    if ext is not None and ext.size:
        x[ext] += dz[15:]
    return x


def _reduced_rates(x0: np.ndarray, xd0: np.ndarray, x: np.ndarray, xd: np.ndarray,
                   ext: np.ndarray | None = None) -> np.ndarray:
    """Derivative of the 15 linear states (and the structural ones at the positions
    ``ext`` of the nonlinear state) from the full-state derivative at ``x``.

    Attitude: ``q = q0 (x) dq`` with the nominal attitude moving as ``dq0/dt`` (its own
    rate); then ``d(dq)/dt = conj(q0) (x) (dq/dt - dq0/dt (x) dq)`` and ``dth' = 2 vec``.
    """
    n_ext = x.shape[0] - M.N_STATE if ext is not None else 0
    out = np.empty(15 + (ext.size if ext is not None else 0))
    out[0:6] = xd[0:6]
    q0c = x0[6:10] * np.array([1.0, -1.0, -1.0, -1.0])
    dq = quat_multiply(q0c, x[6:10])
    rhs = xd[6:10] - quat_multiply(xd0[6:10], dq)
    ddq = quat_multiply(q0c, rhs)
    out[6:9] = 2.0 * ddq[1:4]
    out[9:15] = xd[10:16]
    if ext is not None and n_ext > 0:
        out[15:] = xd[ext]
    return out


def _outputs(x: np.ndarray, aux: np.ndarray, t_s: float = 0.0, p: np.ndarray | None = None) -> np.ndarray:
    """The linear outputs at ``x``: the attitude and rates as the IMU senses them
    (:func:`launchctl.core.integrator.measurement_from_state`: with bending on, the local
    rotation at the IMU station), then alpha, the specific force and the airspeed."""
    if p is None or x.shape[0] == M.N_STATE:
        psi, theta, phi = euler_from_quat(x[6:10])
        rates = (x[10], x[11], x[12])
    else:
        meas = np.empty(6)
        measurement_from_state(t_s, x, p, meas)
        psi, theta, phi = meas[0], meas[1], meas[2]
        rates = (meas[3], meas[4], meas[5])
    return np.array([psi, theta, phi, rates[0], rates[1], rates[2], aux[M.A_ALPHA_RAD],
                     aux[M.A_SPECIFIC_FORCE_X_B], aux[M.A_SPECIFIC_FORCE_Y_B], aux[M.A_AIRSPEED_MPS]])


@dataclass
class TrimResult:
    """Trimmed operating point."""

    t_s: float
    x: np.ndarray
    u: np.ndarray
    residual: float
    residual_vector: np.ndarray
    iterations: int


def trim(vehicle: Vehicle, t_s: float, x: np.ndarray, *, torque_B_Nm: Sequence[float] = (0.0, 0.0, 0.0),
         wind_E_mps: Sequence[float] = (0.0, 0.0, 0.0), tol: float = 1e-9, max_iter: int = 30) -> TrimResult:
    """Nozzle commands that zero the angular accelerations at state ``x`` (frozen time).

    The servo states are set equal to the commands (the servos at rest). Residual: the
    angular accelerations scaled by the nozzles' full authority ``M_delta * delta_max``
    (dimensionless); success needs it below ``tol`` AND the commands inside the
    nozzle limits.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (no disturbances; mass and thrust frozen at ``t_s``).
    t_s : float
        Frozen time, s.
    x : numpy.ndarray
        State, shape (16,) or more (only the 16 rigid states are used; their servo angles
        are replaced).
    torque_B_Nm : sequence of 3 floats
        External body torque, N m (default zero).
    wind_E_mps : sequence of 3 floats
        Wind in the earth frame, m/s (default zero).
    tol : float
        Tolerance on the largest scaled residual (default 1e-9).
    max_iter : int
        Most Newton iterations (default 30).

    Returns
    -------
    TrimResult
        The trimmed rigid state (16,) with the servos on the commands, the input (9,) with
        the commands ``(xi_cmd, zeta_cmd, zeta_diff)`` (rad), the largest scaled residual
        and the residual vector (3,), and the iterations used.

    Raises
    ------
    TrimError
        When no command inside the limits balances the moment (carries the residuals),
        there is no thrust (after burnout) or the control Jacobian is singular.
    """
    p, br, co = _vehicle_ops(vehicle, t_s)
    dmax = vehicle.nozzle.max_deflection_rad
    u = np.zeros(9)
    u[3:6] = wind_E_mps
    u[6:9] = torque_B_Nm
    xs = np.array(x, dtype=float)[:M.N_STATE]  # the rigid state (any structural states at rest)
    xd = np.empty(M.N_STATE)
    aux = np.empty(M.N_AUX)
    noise = np.zeros(M.N_NOISE)

    def res(cmd: np.ndarray) -> np.ndarray:
        uu = u.copy()
        uu[0:3] = cmd
        xx = xs.copy()
        xx[13] = cmd[0]
        xx[14] = cmd[1] + 0.5 * cmd[2]
        xx[15] = cmd[1] - 0.5 * cmd[2]
        M.eom(t_s, xx, uu, p, br, co, noise, xd, aux)
        return xd[10:13].copy()

    # authority scale: angular acceleration of a full deflection
    m, zcg, js, jzz, _, _ = M.mass_properties(t_s, p)
    _, _, rho, _ = __import__("launchctl.core.atmosphere", fromlist=["us76"]).us76(xs[2])
    thrust = M.thrust_total(t_s, rho, p)
    if thrust <= 0.0:
        raise TrimError(f"trim at t = {t_s:g} s: no thrust (after burnout), the nozzles have no authority",
                        residuals=res(np.zeros(3)))
    scale = np.array([thrust * zcg / js, thrust * zcg / js,
                      thrust * vehicle.geometry.nozzle_separation_m / (4 * jzz)]) * dmax
    cmd = np.zeros(3)
    r = res(cmd) / scale
    it = 0
    h = 1e-6
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        jac = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            jac[:, j] = (res(cmd + e) - res(cmd - e)) / (2 * h) / scale
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            raise TrimError(f"trim at t = {t_s:g} s: singular control Jacobian", residuals=r) from None
        cmd = cmd + step
        if np.max(np.abs(cmd)) > 3 * dmax:  # far outside: stop iterating
            break
        r = res(cmd) / scale
        if np.max(np.abs(r)) < tol:
            break
    rmax = float(np.max(np.abs(r)))
    if not rmax < tol or np.any(np.abs(cmd) > dmax) or np.any(np.abs(cmd[1] + np.array([0.5, -0.5]) * cmd[2]) > dmax):
        raise TrimError(
            f"trim at t = {t_s:g} s: the nozzles cannot balance the moment "
            f"(commands {np.round(cmd, 6).tolist()} rad, limit {dmax:g} rad, scaled residual {rmax:.3g})",
            residuals=r)
    xt = xs.copy()
    xt[13] = cmd[0]
    xt[14] = cmd[1] + 0.5 * cmd[2]
    xt[15] = cmd[1] - 0.5 * cmd[2]
    ut = u.copy()
    ut[0:3] = cmd
    return TrimResult(float(t_s), xt, ut, rmax, r, it)


@dataclass
class LinearSlice:
    """One frozen-time linear model with its operating-point data.

    ``A, B, C, D`` use :data:`LIN_STATES`, :data:`LIN_INPUTS`, :data:`LIN_OUTPUTS`.
    ``data`` holds t_s, altitude_m, airspeed_mps, mach, dynamic_pressure_Pa, mass_kg,
    cg_m, J_s_kgm2, J_zz_kgm2, cop_arm_m, M_alpha_per_s2, M_delta_per_s2 (pitch-plane x
    axis, from A and B), trim commands and residual, and the open-loop poles.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    data: dict[str, Any] = field(default_factory=dict)
    #: The flight computer linearized at this slice (:func:`linearize_flight_computer`:
    #: ``guid_x``, ``guid_w``, ``err_meas``, ``err_ref``, ``ref0``); ``None`` for a slice
    #: linearized without a guidance law.
    fc: dict[str, np.ndarray] | None = None
    #: The names of the states of ``A``: :data:`LIN_STATES`, then the structural states
    #: (:data:`EXT_LIN_STATES`) the vehicle's slosh and bending switch on.
    state_names: tuple[str, ...] = LIN_STATES

    @property
    def state_units(self) -> tuple[str, ...]:
        """Units of :attr:`state_names`."""
        ext = dict(zip(EXT_LIN_STATES, EXT_LIN_STATE_UNITS, strict=True))
        return (*LIN_STATE_UNITS, *(ext[n] for n in self.state_names[len(LIN_STATES):]))

    def index(self, kind: str, name: str) -> int:
        """Position of a named state, input or output of the slice's matrices.

        Parameters
        ----------
        kind : {"state", "input", "output"}
            Which signals: :attr:`state_names`, :data:`LIN_INPUTS` or :data:`LIN_OUTPUTS`.
        name : str
            The signal's name (e.g. ``"dth_x"``, ``"xi_cmd"``, ``"phi"``).

        Returns
        -------
        int
            Its index.

        Raises
        ------
        ConfigError
            An unknown name (the message lists the known ones).
        """
        names = {"state": self.state_names, "input": LIN_INPUTS, "output": LIN_OUTPUTS}[kind]
        if name not in names:
            raise ConfigError(f"unknown {kind} {name!r} (known: {', '.join(names)})")
        return names.index(name)

    def rigid_body(self, loop: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Single-loop model (attitude angle, rate, servo) of one channel.

        Returns (A, B, C, D) with states (dth, rate, servo states of the channel), input
        the channel's loop output u (rad; the nozzle command is ``CMD_SIGN[loop] * u``)
        and outputs (body-axis angle, body rate). The translational states are dropped:
        their coupling into the attitude is the slow path-angle dynamics (see docs).

        Parameters
        ----------
        loop : {"x", "y", "z"}
            The channel (:data:`CHANNELS`).

        Returns
        -------
        A, B, C, D : numpy.ndarray
            Shapes (k, k), (k, 1), (2, k), (2, 1) with k = 3 (x: servo ``dxi``) or 4
            (y, z: servos ``dzeta_L``, ``dzeta_R``); outputs in rad and rad/s.

        Raises
        ------
        ConfigError
            ``loop`` is not x, y or z.
        """
        if loop not in CHANNELS:
            raise ConfigError(f"loop must be x, y or z, got {loop!r}")
        ang, cmd, rate, th = CHANNELS[loop]
        k = "xyz".index(loop)
        si = [self.index("state", th), self.index("state", ("dp_B", "dq_B", "dr_B")[k])]
        si += [12] if loop == "x" else [13, 14]
        a = self.A[np.ix_(si, si)]
        b = self.B[si, self.index("input", cmd)][:, None] * CMD_SIGN[loop]
        if loop == "z":
            # zeta_diff drives the two zeta servos with -/+ 1/2; their sum is the zeta channel
            pass
        c = np.zeros((2, len(si)))
        c[0, 0] = 1.0
        c[1, 1] = 1.0
        return a, b, c, np.zeros((2, 1))


def guidance_states(program: Any, r: Any, times: Sequence[float]) -> list[np.ndarray]:
    """The compiled guidance's parameter array (with its internal state) at ``times``.

    The guidance keeps state between ticks (the start time of the exo-atmospheric bias
    and the largest dynamic pressure so far, ``gparams[GT_S_BIAS_START_S]`` and ``gparams[GT_S_QBAR_MAX_PA]``). It is rebuilt by
    replaying :func:`launchctl.core.fcs.guidance_ref` over the nominal flight ``r``'s
    records, which are the flight-computer ticks (same states and ``aux`` as the loop
    saw), so the linearization uses exactly the state the flight had at each time.

    Parameters
    ----------
    program : launchctl.flight.guidance.GravityTurn or TableGuidance
        The guidance program (anything with a ``kernel()`` giving a
        :class:`~launchctl.flight.sim.GuidanceKernel`).
    r : launchctl.flight.sim.SimResult
        The nominal flight of ``program``, recorded at the flight-computer rate.
    times : sequence of float
        Times, s, in any order.

    Returns
    -------
    list of numpy.ndarray
        The guidance parameter array at each time (from
        :func:`launchctl.core.fcs.replay_guidance`), in the order of ``times``.

    Raises
    ------
    ConfigError
        The flight was not recorded at the flight-computer rate.
    """
    gk = program.kernel()
    g = np.array(gk.gparams, dtype=float)
    if r.meta.get("output_every_steps") != r.meta.get("controller_every_steps"):
        raise ConfigError("guidance_states needs a nominal flight recorded at the flight-computer rate")
    order = sorted(range(len(times)), key=lambda k: float(times[k]))  # stable: ties keep their order
    want_t = np.array([float(times[k]) for k in order], dtype=float)
    snap = np.empty((len(order), g.shape[0]))
    # one compiled call (fcs.replay_guidance) instead of a Python loop over 24,000 ticks
    fcs.replay_guidance(gk.guid_code, g, np.ascontiguousarray(r.t, dtype=float),
                        np.ascontiguousarray(r.x, dtype=float), np.ascontiguousarray(r.aux, dtype=float),
                        want_t, snap)
    out: list[np.ndarray] = [np.empty(0)] * len(times)
    for j, k in enumerate(order):
        out[k] = snap[j].copy()
    return out


def linearize_flight_computer(vehicle: Vehicle, t_s: float, x0: np.ndarray, u0: np.ndarray,
                              guid_code: int, gparams: np.ndarray, *,
                              rel_step: float = DEFAULT_REL_STEP) -> dict[str, np.ndarray]:
    """Central-difference Jacobians of the compiled guidance and attitude-error steps.

    The same compiled functions that fly (:func:`launchctl.core.fcs.guidance_ref` and
    :func:`launchctl.core.fcs.attitude_error_body`) are differenced, so the linear flight
    computer cannot drift from the flown one. The guidance sees the true state
    (navigation is exact for the guidance, as in the simulator) and the auxiliary
    quantities :func:`launchctl.core.model.eom` computes from it (specific force,
    gravity, air-relative velocity, dynamic pressure).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (no disturbances, mass and thrust frozen at ``t_s``).
    t_s : float
        Time of the operating point, s.
    x0 : numpy.ndarray
        Full (trimmed) state at the operating point, shape (16,).
    u0 : numpy.ndarray
        Input at the operating point, shape (9,).
    guid_code : int
        Guidance code (:func:`launchctl.core.fcs.guidance_ref`).
    gparams : numpy.ndarray
        Guidance parameters with the state at ``t_s`` (:func:`guidance_states`).
    rel_step : float
        Relative difference step (times :data:`STEP_SCALE` for the states and
        :data:`INPUT_SCALE` for the wind).

    Returns
    -------
    dict
        ``guid_x`` (6 x 15): d(reference :data:`REF_NAMES`)/d(linear states
        :data:`LIN_STATES`); ``guid_w`` (6 x 3): d(reference)/d(wind_E, m/s);
        ``err_meas`` (6 x 6) and ``err_ref`` (6 x 6): d(errors :data:`ERR_NAMES`)/d(
        measurement :data:`MEAS_NAMES`) and /d(reference), taken where the attitude equals
        its reference (the integrators of the laws trim the steady tracking error to 0);
        ``ref0`` (6): the reference at the operating point; ``guid_s`` (6 x 1):
        d(reference)/d(the guidance's states :data:`GUIDANCE_STATES`).
    """
    p, br, co = _vehicle_ops(vehicle, t_s)
    n = len(LIN_STATES)
    # the cross-range position integral (code 1 with w_i > 0) is the guidance's own state:
    # d(reference)/d(integral), per m s; its derivative is the cross-range position dx_E
    with_xi = bool(guid_code == fcs.GUID_GRAVITY_TURN and gparams.shape[0] >= fcs.GT_PREFIX
                   and gparams[fcs.GT_XI_GAIN] > 0.0)
    # one compiled call: the reference and its central differences by the linear states,
    # the wind and the integral (launchctl.core.jacobians)
    ref0, gx, gw, gs = guidance_jacobians(float(t_s), np.asarray(x0, dtype=float), np.asarray(u0, dtype=float),
                                          p, br, co, int(guid_code), np.asarray(gparams, dtype=float),
                                          rel_step * STEP_SCALE[:n], rel_step * INPUT_SCALE[3:6], with_xi)
    gs = gs[:, :len(GUIDANCE_STATES)]
    psi, theta, phi = euler_from_quat(x0[6:10])
    meas0 = np.array([psi, theta, phi, x0[10], x0[11], x0[12]])
    r0 = np.concatenate((meas0[:3], ref0[3:6]))
    err = np.empty(6)

    def error(m: np.ndarray, r: np.ndarray) -> np.ndarray:
        fcs.attitude_error_body(m, r, err)
        return err.copy()

    em = np.empty((6, 6))
    er = np.empty((6, 6))
    h = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        em[:, j] = (error(meas0 + e, r0) - error(meas0 - e, r0)) / (2 * h)
        er[:, j] = (error(meas0, r0 + e) - error(meas0, r0 - e)) / (2 * h)
    return {"guid_x": gx, "guid_w": gw, "err_meas": em, "err_ref": er, "ref0": ref0, "guid_s": gs}


def linearize_at(vehicle: Vehicle, t_s: float, x: np.ndarray, *, rel_step: float = DEFAULT_REL_STEP,
                 trim_first: bool = True) -> LinearSlice:
    """Trim at ``x`` then linearize by central differences (frozen time ``t_s``).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle; its slosh and bending, when on, add the structural states about rest.
    t_s : float
        Frozen time, s.
    x : numpy.ndarray
        State of the nominal flight at ``t_s``, shape (16,) or (36,) (the structural
        states are ignored).
    rel_step : float
        Relative difference step (times :data:`STEP_SCALE`, :data:`EXT_STEP_SCALE` and
        :data:`INPUT_SCALE`).
    trim_first : bool
        Trim (:func:`trim`) before linearizing (default); otherwise about ``x`` as given
        with zero inputs (``trim_residual`` NaN).

    Returns
    -------
    LinearSlice
        ``A`` (n, n), ``B`` (n, 9), ``C`` (10, n), ``D`` (10, 9) with n = 15 plus the
        structural states, the operating point and its ``data``; ``fc`` is None.

    Raises
    ------
    TrimError
        When ``trim_first`` and the trim fails.
    """
    x = np.asarray(x, dtype=float)[:M.N_STATE]  # the structural states (issue 17) about rest
    if trim_first:
        tr = trim(vehicle, t_s, x)
        x0, u0, resid = tr.x, tr.u, tr.residual
    else:
        x0, u0, resid = np.array(x, dtype=float), np.zeros(9), math.nan
    p, br, co = _vehicle_ops(vehicle, t_s)
    ext_names = structural_lin_states(vehicle)
    ext = None
    xe = x0
    if ext_names:  # slosh and bending about rest (the structural states zero)
        from launchctl.vehicle.structure import extend_params

        p = extend_params(p, vehicle, slosh=vehicle.slosh.enabled, flex=vehicle.flex.enabled)
        ext = _ext_index(ext_names)
        xe = np.concatenate([x0[:M.N_STATE], np.zeros(M.N_STATE_EXT - M.N_STATE)])
    noise = np.zeros(M.N_NOISE)
    xd0 = np.empty(xe.shape[0])
    aux0 = np.empty(M.N_AUX)
    M.eom(t_s, xe, u0, p, br, co, noise, xd0, aux0)
    xd = np.empty(xe.shape[0])
    aux = np.empty(M.N_AUX)

    def f(dz: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xx = _full_state(xe, dz, ext)
        M.eom(t_s, xx, u0 + du, p, br, co, noise, xd, aux)
        return _reduced_rates(xe, xd0, xx, xd, ext), _outputs(xx, aux, t_s, p)

    n, m, ny = 15 + len(ext_names), 9, len(LIN_OUTPUTS)
    scale = np.concatenate([STEP_SCALE, np.full(len(ext_names), EXT_STEP_SCALE)])
    A = np.empty((n, n))
    C = np.empty((ny, n))
    B = np.empty((n, m))
    D = np.empty((ny, m))
    zero_u = np.zeros(m)
    zero_z = np.zeros(n)
    for j in range(n):
        h = rel_step * scale[j]
        e = np.zeros(n)
        e[j] = h
        fp, yp = f(e, zero_u)
        fm, ym = f(-e, zero_u)
        A[:, j] = (fp - fm) / (2 * h)
        C[:, j] = _angle_diff(yp, ym) / (2 * h)
    for j in range(m):
        h = rel_step * INPUT_SCALE[j]
        e = np.zeros(m)
        e[j] = h
        fp, yp = f(zero_z, e)
        fm, ym = f(zero_z, -e)
        B[:, j] = (fp - fm) / (2 * h)
        D[:, j] = _angle_diff(yp, ym) / (2 * h)
    m_, zcg, js, jzz, _, _ = M.mass_properties(t_s, p)
    poles = np.linalg.eigvals(A)
    ix = LIN_STATE_INDEX
    mal = float(A[ix["dp_B"], ix["dth_x"]])
    # the aerodynamic (short-period-like) pole of the pitch plane: the largest real part of
    # the velocity / attitude / rate block (it includes the normal-force Z_alpha/V term)
    sub = [ix[n] for n in ("dvx_E", "dvy_E", "dvz_E", "dth_x", "dp_B")]
    p_aero = float(max(0.0, np.linalg.eigvals(A[np.ix_(sub, sub)]).real.max()))
    data = {
        "t_s": float(t_s), "altitude_m": float(x0[2]), "airspeed_mps": float(aux0[M.A_AIRSPEED_MPS]),
        "mach": float(aux0[M.A_MACH]), "dynamic_pressure_Pa": float(aux0[M.A_DYNAMIC_PRESSURE_PA]),
        "mass_kg": float(m_), "cg_m": float(zcg), "J_s_kgm2": float(js), "J_zz_kgm2": float(jzz),
        "cop_arm_m": float(aux0[M.A_COP_ARM_M]), "thrust_N": float(aux0[M.A_THRUST_N]),
        "alpha_rad": float(aux0[M.A_ALPHA_RAD]),
        "M_alpha_per_s2": mal, "M_delta_per_s2": float(A[ix["dp_B"], ix["dxi"]]),
        "unstable_aero_pole_rad_s": p_aero,
        "sqrt_M_alpha_rad_s": math.sqrt(mal) if mal > 0 else 0.0,
        "trim_u_rad": u0[0:3].tolist(), "trim_residual": float(resid),
        "poles_real": poles.real.tolist(), "poles_imag": poles.imag.tolist(),
        "rel_step": rel_step,
    }
    return LinearSlice(A, B, C, D, x0, u0, data, state_names=(*LIN_STATES, *ext_names))


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    d[0:3] = (d[0:3] + np.pi) % (2 * np.pi) - np.pi
    return d


@dataclass
class LinearPath:
    """The slices along the flight, with interpolation and plain-file save/load."""

    slices: list[LinearSlice]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        return np.array([s.data["t_s"] for s in self.slices])

    def data(self, key: str, t: float | np.ndarray) -> float | np.ndarray:
        """Operating-point datum ``key`` interpolated linearly in time.

        Parameters
        ----------
        key : str
            A key of the slices' ``data`` (e.g. ``"dynamic_pressure_Pa"``).
        t : float or numpy.ndarray
            Time(s), s; the end values are held outside the slices.

        Returns
        -------
        float or numpy.ndarray
            The datum, in its own unit, shaped as ``t``.
        """
        vals = np.array([s.data[key] for s in self.slices], dtype=float)
        return np.interp(t, self.times, vals)

    def nearest(self, t: float) -> LinearSlice:
        """The slice whose time is nearest ``t``.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        LinearSlice
            That slice (the first of two equally near).
        """
        return self.slices[int(np.argmin(np.abs(self.times - t)))]

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write an ``.npz`` (no pickle: arrays plus a JSON string of the metadata).

        The path is checked first with the rules of :meth:`load` (every array's shape
        against the named signals, finite values, the operating-point data and the
        metadata): a path :meth:`load` would refuse is a ConfigError, and nothing is written.

        Parameters
        ----------
        path : str or pathlib.Path
            The file to write (atomically).
        extra : dict, optional
            Entries added to the metadata (after the provenance record).

        Raises
        ------
        ConfigError
            The path breaks a rule of :meth:`load`, its data is not plain JSON, or the file
            would exceed :data:`MAX_PATH_FILE_BYTES`.
        """
        import io as _io

        from launchctl.io import atomic_write_bytes

        where = f"linear path file {str(path)!r}"
        if not 1 <= len(self.slices) <= MAX_SLICES:
            raise ConfigError(f"{where}: a linear path holds 1 to {MAX_SLICES} slices, got {len(self.slices)}")
        arrays: dict[str, np.ndarray] = {}
        prev_t = None
        names = check_state_names(where, self.slices[0].state_names)
        if any(tuple(s.state_names) != names for s in self.slices):
            raise ConfigError(f"{where}: every slice of a path must have the same states")
        shapes = path_shapes(len(names))
        for i, s in enumerate(self.slices):
            for k in ("A", "B", "C", "D", "x0", "u0"):
                arrays[f"s{i}_{k}"] = _check_array(where, i, k, getattr(s, k), shapes)
            if s.fc is not None:
                if not isinstance(s.fc, dict):
                    raise ConfigError(f"{where}: slice {i}: fc must be a dict of arrays")
                for k in (*FC_KEYS, "ref0", "guid_s"):
                    fv = s.fc.get(k)
                    if fv is None and k == "guid_s":
                        fv = np.zeros(PATH_SHAPES["fc_guid_s"])
                    if fv is None:
                        raise ConfigError(f"{where}: slice {i}: flight-computer linearization lacks {k}")
                    arrays[f"s{i}_fc_{k}"] = _check_array(where, i, f"fc_{k}", fv, shapes)
            prev_t = _check_data(where, i, s.data, prev_t, len(names))
        from launchctl.provenance import record

        if not isinstance(self.meta, dict):
            raise ConfigError(f"{where}: meta must be a dict, got {type(self.meta).__name__}")
        meta = dict(self.meta)
        for k, v in record().items():
            meta.setdefault(k, v)
        if extra:
            meta.update(extra)
        _check_meta(where, meta)
        doc = {"kind": "launchctl.linear_path", "version": 1, "n": len(self.slices),
               "states": list(names), "inputs": LIN_INPUTS, "outputs": LIN_OUTPUTS,
               "state_units": list(self.slices[0].state_units), "input_units": LIN_INPUT_UNITS,
               "output_units": LIN_OUTPUT_UNITS,
               "data": [s.data for s in self.slices], "meta": meta}
        try:
            text = json.dumps(doc, allow_nan=True)
        except (TypeError, ValueError, RecursionError) as exc:
            raise ConfigError(f"{where}: the slice data and meta must be plain JSON data ({exc})") from None
        arrays["meta_json"] = np.frombuffer(text.encode(), dtype=np.uint8)
        buf = _io.BytesIO()
        np.savez(buf, **arrays)  # type: ignore[arg-type]
        if buf.tell() > MAX_PATH_FILE_BYTES:
            raise ConfigError(f"{where}: the path would be larger than the {MAX_PATH_FILE_BYTES >> 20} MiB "
                              "limit of LinearPath.load")
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> LinearPath:
        """Read a path written by :meth:`save` (``allow_pickle=False``); any damage is a ConfigError.

        Rules (each violation is a ConfigError naming the file, and the slice, matrix or key):
        a regular file of at most :data:`MAX_PATH_FILE_BYTES` (64 MiB); every array member's
        ``.npy`` header is read first and its shape checked against the named signals
        (:data:`PATH_SHAPES`: :data:`LIN_STATES`, :data:`LIN_INPUTS`, :data:`LIN_OUTPUTS`,
        the flight-computer keys :data:`FC_KEYS`) and its dtype (real numbers) before
        anything is allocated; every value finite; 1 to :data:`MAX_SLICES` slices; each
        slice's data record holds :data:`REQUIRED_DATA` (finite numbers, ``t_s``
        increasing) and the other documented keys, when present, are valid too.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.npz`` file.

        Returns
        -------
        LinearPath
            The slices (with their flight-computer linearization when stored) and metadata.

        Raises
        ------
        ConfigError
            The file is missing, too large, damaged or breaks a rule above.
        """
        import io as _io
        import zipfile

        from launchctl.io import read_input_bytes

        where = f"linear path file {str(path)!r}"
        raw = read_input_bytes(path, "linear path file", MAX_PATH_FILE_BYTES)
        try:
            with np.load(_io.BytesIO(raw), allow_pickle=False) as z:
                doc, names = _path_header(z, where)
                shapes = path_shapes(len(names))
                meta = doc.get("meta", {})
                _check_meta(where, meta)
                sl: list[LinearSlice] = []
                prev_t = None
                for i in range(doc["n"]):
                    arrs = _slice_arrays(z, where, i, shapes)
                    fc = _slice_fc(z, where, i)
                    data = doc["data"][i]
                    prev_t = _check_data(where, i, data, prev_t, len(names))
                    sl.append(LinearSlice(arrs[0], arrs[1], arrs[2], arrs[3], arrs[4], arrs[5],
                                          data=dict(data), fc=fc, state_names=names))
        except ConfigError:
            raise
        except (OSError, ValueError, EOFError, KeyError, TypeError, AttributeError, IndexError, RecursionError,
                zipfile.BadZipFile, UnicodeDecodeError, _BadShape) as exc:
            raise ConfigError(f"{where} is damaged or not a launchctl .npz "
                              f"({exc.__class__.__name__})") from None
        return cls(sl, meta=meta)


def _path_header(z: Any, where: str) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The JSON document (``meta_json``) of an open path file and its state names, checked:
    the kind, one data record per slice, the states and the input and output signals."""
    if "meta_json" not in z.files:
        raise ConfigError(f"{where}: not a launchctl linear path (meta_json missing)")
    try:
        text = bytes(_member(z, "meta_json", None)).decode()
    except _BadShape as exc:
        raise ConfigError(f"{where}: meta_json damaged ({exc})") from None
    try:
        doc = json.loads(text)
    except RecursionError:
        raise ConfigError(f"{where}: meta_json is nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("kind") != "launchctl.linear_path":
        raise ConfigError(f"{where}: kind must be launchctl.linear_path")
    n = doc.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_SLICES \
            or not isinstance(doc.get("data"), list) or len(doc["data"]) != n:
        raise ConfigError(f"{where}: n must be the number of slices (1 to {MAX_SLICES}) with one "
                          "data record each")
    names = check_state_names(where, doc.get("states", list(LIN_STATES)))
    for key, want in (("inputs", LIN_INPUTS), ("outputs", LIN_OUTPUTS)):
        got = doc.get(key)
        if got is not None and got != list(want):
            raise ConfigError(f"{where}: {key} must be {', '.join(want)} (the signals of this "
                              f"launchctl), got {str(got)[:200]}")
    return doc, names


def _slice_arrays(z: Any, where: str, i: int, shapes: dict[str, tuple[int, ...]]) -> list[np.ndarray]:
    """Slice ``i``'s matrices ``A, B, C, D, x0, u0`` from an open path file, checked
    (headers against ``shapes`` before reading, then finite values)."""
    keys = ("A", "B", "C", "D", "x0", "u0")
    try:
        arrs = [_member(z, f"s{i}_{k}", shapes[k]) for k in keys]
    except KeyError as exc:
        raise ConfigError(f"{where}: slice {i} is incomplete ({exc.args[0]} missing)") from None
    except _BadShape as exc:
        raise ConfigError(f"{where}: slice {i}: {exc}") from None
    for k, a in zip(keys, arrs, strict=True):
        _check_array(where, i, k, a, shapes)
    return arrs


def _slice_fc(z: Any, where: str, i: int) -> dict[str, np.ndarray] | None:
    """Slice ``i``'s flight-computer linearization from an open path file (None: the slice
    has none), checked; a path written before the guidance had states gets zero ``guid_s``."""
    if not any(f"s{i}_fc_{k}" in z.files for k in (*FC_KEYS, "ref0", "guid_s")):
        return None
    try:
        fc = {k: _member(z, f"s{i}_fc_{k}", PATH_SHAPES[f"fc_{k}"]) for k in (*FC_KEYS, "ref0")}
        # paths written before the guidance had states: none
        fc["guid_s"] = (_member(z, f"s{i}_fc_guid_s", PATH_SHAPES["fc_guid_s"])
                        if f"s{i}_fc_guid_s" in z.files else np.zeros(PATH_SHAPES["fc_guid_s"]))
    except KeyError as exc:
        raise ConfigError(f"{where}: slice {i}: flight-computer linearization damaged "
                          f"({exc.args[0]} missing)") from None
    except _BadShape as exc:
        raise ConfigError(f"{where}: slice {i}: flight-computer linearization damaged "
                          f"({exc})") from None
    for k, a in fc.items():
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{where}: slice {i}: flight-computer matrix {k} must be finite "
                              "(holds NaN or inf)")
    return fc


#: Size limit of a linear path file read by :meth:`LinearPath.load` (a 50-slice path is
#: ~0.4 MB); also the limit of its ``meta_json`` member and of any array it holds.
MAX_PATH_FILE_BYTES = 64 << 20
#: Most slices a linear path file may hold.
MAX_SLICES = 10_000
def path_shapes(n_states: int = len(LIN_STATES)) -> dict[str, tuple[int, ...]]:
    """The shape of every array of a slice with ``n_states`` states (the rigid
    :data:`LIN_STATES` and any structural ones; the guidance reads the rigid states only).

    Parameters
    ----------
    n_states : int
        Number of states of the slice (default 15, a rigid slice).

    Returns
    -------
    dict of str to tuple of int
        Shapes of ``A``, ``B``, ``C``, ``D``, ``x0``, ``u0`` and of the flight-computer
        arrays ``fc_guid_x``, ``fc_guid_w``, ``fc_err_meas``, ``fc_err_ref``, ``fc_ref0``,
        ``fc_guid_s``.
    """
    return {
        "A": (n_states, n_states), "B": (n_states, len(LIN_INPUTS)),
        "C": (len(LIN_OUTPUTS), n_states), "D": (len(LIN_OUTPUTS), len(LIN_INPUTS)),
        "x0": (M.N_STATE,), "u0": (len(LIN_INPUTS),),
        "fc_guid_x": (len(REF_NAMES), len(LIN_STATES)), "fc_guid_w": (len(REF_NAMES), 3),
        "fc_err_meas": (len(ERR_NAMES), len(MEAS_NAMES)), "fc_err_ref": (len(ERR_NAMES), len(REF_NAMES)),
        "fc_ref0": (len(REF_NAMES),), "fc_guid_s": (len(REF_NAMES), len(GUIDANCE_STATES)),
    }


#: The shape of every array of a rigid slice in a linear path file, from the named signals.
PATH_SHAPES: dict[str, tuple[int, ...]] = path_shapes()


def check_state_names(where: str, names: Any) -> tuple[str, ...]:
    """A slice's state names: :data:`LIN_STATES`, then structural states of
    :data:`EXT_LIN_STATES` in their order, each at most once.

    Parameters
    ----------
    where : str
        What is checked, for the error message (e.g. ``"linear path file 'p.npz'"``).
    names : object
        The state names to check (a list or tuple of str).

    Returns
    -------
    tuple of str
        The names.

    Raises
    ------
    ConfigError
        ``names`` is not a list of strings or breaks the rule above.
    """
    if not isinstance(names, list | tuple) or any(not isinstance(n, str) for n in names):
        raise ConfigError(f"{where}: states must be a list of names")
    names = tuple(names)
    rigid, ext = names[:len(LIN_STATES)], names[len(LIN_STATES):]
    pos = [EXT_LIN_STATES.index(n) if n in EXT_LIN_STATES else -1 for n in ext]
    if rigid != LIN_STATES or -1 in pos or pos != sorted(set(pos)):
        raise ConfigError(f"{where}: states must be {', '.join(LIN_STATES)}, then structural states of "
                          f"{', '.join(EXT_LIN_STATES)} in that order (the signals of this launchctl), got "
                          f"{str(list(names))[:200]}")
    return names


def _signals(label: str, names: Sequence[str]) -> str:
    return f"{len(names)} {label} {names[0]}..{names[-1]}"


_SHAPE_TEXT = {
    "A": f"{_signals('states', LIN_STATES)} x the same", "B": f"{_signals('states', LIN_STATES)} x "
    f"{_signals('inputs', LIN_INPUTS)}", "C": f"{_signals('outputs', LIN_OUTPUTS)} x {_signals('states', LIN_STATES)}",
    "D": f"{_signals('outputs', LIN_OUTPUTS)} x {_signals('inputs', LIN_INPUTS)}",
    "x0": f"the {M.N_STATE} full nominal states", "u0": _signals("inputs", LIN_INPUTS),
    "fc_guid_x": f"{_signals('references', REF_NAMES)} x {_signals('states', LIN_STATES)}",
    "fc_guid_w": f"{_signals('references', REF_NAMES)} x 3 wind components",
    "fc_err_meas": f"{_signals('errors', ERR_NAMES)} x {_signals('measurements', MEAS_NAMES)}",
    "fc_err_ref": f"{_signals('errors', ERR_NAMES)} x {_signals('references', REF_NAMES)}",
    "fc_ref0": _signals("references", REF_NAMES),
    "fc_guid_s": f"{_signals('references', REF_NAMES)} x {_signals('guidance states', GUIDANCE_STATES)}",
}
#: The operating-point data every slice must carry: what the tools read from a loaded path
#: (the schedules, the margins and the reports: time, Mach, dynamic pressure; the system
#: design's turbulence: airspeed; the UIR gain bound: M_alpha, thrust, J_s), with its
#: rule: ``any`` finite, ``nonneg`` finite >= 0, ``pos`` finite > 0.
REQUIRED_DATA: dict[str, str] = {"t_s": "nonneg", "mach": "nonneg", "dynamic_pressure_Pa": "nonneg",
                                 "airspeed_mps": "nonneg", "M_alpha_per_s2": "any", "thrust_N": "nonneg",
                                 "J_s_kgm2": "pos"}
#: The other operating-point data :func:`linearize_at` writes; checked when present (a
#: number: its rule; ``nan_ok``: >= 0 or NaN, the residual of an untrimmed slice; an
#: integer: a list of that many finite numbers).
OPTIONAL_DATA: dict[str, str | int] = {
    "altitude_m": "any", "mass_kg": "pos", "cg_m": "any", "J_zz_kgm2": "pos", "cop_arm_m": "any",
    "alpha_rad": "any", "M_delta_per_s2": "any", "unstable_aero_pole_rad_s": "nonneg",
    "sqrt_M_alpha_rad_s": "nonneg", "trim_residual": "nan_ok", "rel_step": "pos",
    "trim_u_rad": 3, "poles_real": len(LIN_STATES), "poles_imag": len(LIN_STATES),
}


class _BadShape(Exception):
    pass


def _member(z: Any, name: str, shape: tuple[int, ...] | None) -> np.ndarray:
    """One array of an open ``.npz``, its header checked before anything is allocated.

    ``shape`` None: a 1-D uint8 array of at most :data:`MAX_PATH_FILE_BYTES` bytes (the
    metadata JSON); else an array of real numbers of exactly ``shape``, returned as float.
    Raises KeyError (missing) or :class:`_BadShape` (another shape or dtype).
    """
    if name not in z.files:
        raise KeyError(name)
    with z.zip.open(name + ".npy") as f:
        version = np.lib.format.read_magic(f)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        hdr_shape, _, dtype = read(f)
    hdr_shape = tuple(int(d) for d in hdr_shape)
    if dtype.hasobject:
        raise _BadShape(f"{name} holds Python objects")
    if shape is None:
        if len(hdr_shape) != 1 or dtype != np.uint8 or hdr_shape[0] > MAX_PATH_FILE_BYTES:
            raise _BadShape(f"{name} must be at most {MAX_PATH_FILE_BYTES >> 20} MiB of uint8 text, has shape "
                            f"{hdr_shape} of {dtype.str}")
    elif hdr_shape != shape:
        key = name.split("_", 1)[1]
        raise _BadShape(f"{name} must have shape {shape}, has {hdr_shape} ({key}: {_SHAPE_TEXT.get(key, '')})")
    elif dtype.kind not in "fiu" or dtype.itemsize > 16:
        raise _BadShape(f"{name} must hold real numbers, has dtype {dtype.str}")
    a = z[name]
    return a if shape is None else np.array(a, dtype=float)


def _check_array(where: str, i: int, key: str, value: Any,
                 shapes: dict[str, tuple[int, ...]] = PATH_SHAPES) -> np.ndarray:
    """A slice's array checked against ``shapes`` (:func:`path_shapes`) and for finite
    values (as given)."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: slice {i}: matrix {key} must be an array of numbers ({exc})") from None
    shape = shapes[key]
    if a.shape != shape:
        raise ConfigError(f"{where}: slice {i}: matrix {key} must have shape {shape}, has {a.shape} "
                          f"({_SHAPE_TEXT[key]})")
    if a.dtype.kind not in "fiu":
        raise ConfigError(f"{where}: slice {i}: matrix {key} must hold real numbers, has dtype {a.dtype.str}")
    if not np.all(np.isfinite(a)):
        what = "flight-computer matrix " + key[3:] if key.startswith("fc_") else "matrix " + key
        raise ConfigError(f"{where}: slice {i}: {what} must be finite (holds NaN or inf)")
    return a


def _finite(where: str, key: str, v: Any, rule: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        text = repr(v)
        raise ConfigError(f"{where}: {key} must be a finite number, got "
                          f"{text if len(text) <= 60 else text[:57] + '...'}")
    try:
        x = float(v)
    except OverflowError:
        raise ConfigError(f"{where}: {key} must be a finite number, got an integer of {len(str(v))} digits") from None
    if math.isnan(x) and rule == "nan_ok":
        return x
    if not math.isfinite(x):
        raise ConfigError(f"{where}: {key} must be a finite number, got {v!r}")
    if rule in ("nonneg", "nan_ok") and not x >= 0:
        raise ConfigError(f"{where}: {key} must be >= 0, got {v!r}")
    if rule == "pos" and not x > 0:
        raise ConfigError(f"{where}: {key} must be > 0, got {v!r}")
    return x


def _check_data(where: str, i: int, data: Any, prev_t: float | None, n_states: int = len(LIN_STATES)) -> float:
    """Validate one slice's data record; return its time (``t_s`` must increase)."""
    w = f"{where}: slice {i}"
    if not isinstance(data, dict):
        raise ConfigError(f"{w}: its data record must be a table")
    for key, rule in REQUIRED_DATA.items():
        _finite(w, f"data.{key}", data.get(key), rule)
    for key, opt in OPTIONAL_DATA.items():
        if key not in data:
            continue
        v = data[key]
        if key in ("poles_real", "poles_imag"):
            opt = n_states
        if isinstance(opt, int):
            if not isinstance(v, list) or len(v) != opt:
                raise ConfigError(f"{w}: data.{key} must be a list of {opt} numbers")
            for j, x in enumerate(v):
                _finite(w, f"data.{key}[{j}]", x, "any")
        else:
            _finite(w, f"data.{key}", v, opt)
    t = float(data["t_s"])
    if prev_t is not None and not t > prev_t:
        raise ConfigError(f"{w}: t_s must increase from slice to slice")
    return t


def _check_meta(where: str, meta: Any) -> None:
    """The path's metadata: a table; the keys the tools read, when present, of the right type."""
    if not isinstance(meta, dict):
        raise ConfigError(f"{where}: meta must be a table, got {type(meta).__name__}")
    for key in ("config_hash", "design_hash", "controller", "vehicle"):
        v = meta.get(key)
        if v is not None and not isinstance(v, str):
            raise ConfigError(f"{where}: meta.{key} must be a string, got {type(v).__name__}")
    if meta.get("program") is not None and not isinstance(meta["program"], dict):
        raise ConfigError(f"{where}: meta.program must be a table, got {type(meta['program']).__name__}")
    noz = meta.get("nozzle")
    if noz is not None:
        if not isinstance(noz, dict):
            raise ConfigError(f"{where}: meta.nozzle must be a table, got {type(noz).__name__}")
        for key in ("servo_bandwidth_rad_s", "max_deflection_rad"):
            if noz.get(key) is not None:
                _finite(where, f"meta.nozzle.{key}", noz[key], "pos")


def default_times(r_nominal, step_s: float = 5.0, start_s: float = 5.0) -> list[float]:
    """Every ``step_s`` from ``start_s`` to burnout, plus the times of Ma = 1 and max q.

    Also 0.01 s before the end when the last time is more than 1 s before it.

    Parameters
    ----------
    r_nominal : launchctl.flight.sim.SimResult
        The nominal flight (its times and its ``mach`` and ``dynamic_pressure_Pa`` signals).
    step_s : float
        Spacing, s (default 5).
    start_s : float
        First time, s (default 5).

    Returns
    -------
    list of float
        Sorted, distinct times, s, rounded to 0.01 s.
    """
    t_end = float(r_nominal.t[-1])
    times = list(np.arange(start_s, t_end - 1e-6, step_s))
    mach = r_nominal["mach"]
    k = np.nonzero((mach[:-1] < 1) & (mach[1:] >= 1))[0]
    if len(k):
        times.append(float(r_nominal.t[k[0] + 1]))
    times.append(float(r_nominal.t[int(np.argmax(r_nominal["dynamic_pressure_Pa"]))]))
    if t_end - 0.01 - max(times) > 1.0:
        times.append(round(t_end - 0.01, 2))
    return sorted(set(round(t, 2) for t in times))


def linearize_path(vehicle: Vehicle | None = None, times: Sequence[float] | None = None, *,
                   program: Any = None, controller: str = "pid", gains: Any = None,
                   rel_step: float = DEFAULT_REL_STEP, progress: Any = None) -> LinearPath:
    """Trim and linearize at ``times`` on the nominal closed-loop gravity turn.

    ``progress``: called as ``progress(done, total)`` after each slice (the command line's
    progress bar, :class:`launchctl.progress.Steps`).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle, optional
        The vehicle (default: the built-in one).
    times : sequence of float, optional
        Times, s, within the nominal flight (default :func:`default_times`); each slice is
        taken at the nearest recorded tick.
    program : launchctl.flight.guidance.GravityTurn, optional
        The pitch program (default :func:`launchctl.flight.guidance.default_program`).
    controller : str
        The attitude law of the nominal flight (default ``"pid"``).
    gains : launchctl.flight.control.GainSchedule, optional
        Its gains (default: the law's default gains).
    rel_step : float
        Relative difference step.
    progress : callable, optional
        Called as ``progress(done, total)``.

    Returns
    -------
    LinearPath
        One slice per time, each with its flight-computer linearization ``fc``; the
        metadata holds the vehicle's hashes and name, the program, the controller and
        the nozzle's servo bandwidth (rad/s) and deflection limit (rad).

    Raises
    ------
    ConfigError
        The nominal flight fails or a time is outside it.
    TrimError
        A slice cannot be trimmed.
    """
    from launchctl.flight.guidance import default_program, fly_nominal

    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    r = fly_nominal(prog, veh, controller, gains)
    if not r.success:
        raise ConfigError(f"the nominal flight failed: {r.message}")
    ts = default_times(r) if times is None else [float(t) for t in times]
    slices = []
    for t in ts:
        if not (r.t[0] <= t <= r.t[-1]):
            raise ConfigError(f"times: {t:g} s is outside the nominal flight (0 to {r.t[-1]:.2f} s)")
    idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    gstates = guidance_states(prog, r, [float(r.t[i]) for i in idx])
    gcode = prog.kernel().guid_code
    for i, gs in zip(idx, gstates, strict=True):
        sl = linearize_at(veh, float(r.t[i]), r.x[i], rel_step=rel_step)
        sl.fc = linearize_flight_computer(veh, sl.data["t_s"], sl.x0, sl.u0, gcode, gs, rel_step=rel_step)
        slices.append(sl)
        if progress is not None:
            progress(len(slices), len(idx))
    return LinearPath(slices, meta={**veh.hashes(), "program": prog.to_dict(),
                                    "controller": controller, "vehicle": veh.name,
                                    "nozzle": {"servo_bandwidth_rad_s": veh.nozzle.servo_bandwidth_rad_s,
                                               "max_deflection_rad": veh.nozzle.max_deflection_rad}})


#: Kernel slots of the gravity turn that act only out of plane or through the wind
#: (cross-range steering frequency and its schedule, cross-range and pitch load relief,
#: cross-range integral gain): on the nominal flight (no wind, X = 0) they change nothing.
_OUT_OF_PLANE_SLOTS = (9, 15, 16, fcs.GT_XI_GAIN, *range(fcs.GT_XR_N, fcs.GT_PATH))
_NOMINAL_FIELDS = ("crossrange_omega_rad_s", "crossrange_load_relief", "pitch_load_relief",
                   "crossrange_integral_rad_per_m_s")
#: The cross-range steering schedule (tables): out of plane too, emptied in the key.
_NOMINAL_TABLES = ("crossrange_schedule_t_s", "crossrange_schedule_omega_rad_s")
_NOMINAL_CACHE: dict[tuple[Any, ...], tuple[Any, Any, list[np.ndarray]]] = {}


def _nominal_key(prog: Any) -> Any:
    """The program with its out-of-plane and wind-only gains zeroed (hashable), or None."""
    if not all(hasattr(prog, f) for f in _NOMINAL_FIELDS):
        return None
    try:
        key = replace(prog, **{f: 0.0 for f in _NOMINAL_FIELDS},
                      **{f: () for f in _NOMINAL_TABLES if hasattr(prog, f)})
        hash(key)
    except (TypeError, ConfigError):
        return None
    return key


def relinearize_guidance(path: LinearPath, vehicle: Vehicle | None = None, program: Any = None, *,
                         controller: str = "pid", gains: Any = None,
                         rel_step: float = DEFAULT_REL_STEP) -> LinearPath:
    """The same plant slices with the flight computer re-differenced for another program.

    The guidance's feedback gains (path feedback, cross-range steering, load relief) do
    not move the nominal flight (on the nominal flight their errors are zero), so the
    plant linearization stays valid and only :func:`linearize_flight_computer` is
    repeated, at each slice's operating point with the guidance state of the new
    program's nominal flight. Used by the guidance design to try outer-loop gains
    without re-trimming (a few hundredths of a second per slice instead of the whole
    linearization).

    Parameters
    ----------
    path : LinearPath
        The linearized path (its plant slices are kept).
    vehicle : launchctl.vehicle.config.Vehicle, optional
        The vehicle of the path (default: the built-in one).
    program : launchctl.flight.guidance.GravityTurn, optional
        The new pitch program (default :func:`launchctl.flight.guidance.default_program`).
    controller, gains, rel_step
        As in :func:`linearize_path`.

    Returns
    -------
    LinearPath
        The same slices with ``fc`` recomputed; metadata ``program`` replaced.

    Raises
    ------
    ConfigError
        When the new program's nominal flight leaves any slice's operating point
        (its kick, bias or pitch-over differ: then linearize again), the nominal flight
        fails, or the path has no slices.
    """
    from launchctl.flight.guidance import default_program, fly_nominal

    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    if not path.slices:
        raise ConfigError("the linear path has no slices")
    times = [float(s.data["t_s"]) for s in path.slices]
    # the out-of-plane gains and the load reliefs act only on cross-range states and the wind,
    # both exactly zero on the nominal flight: programs that differ only in them fly the same
    # nominal, bit for bit, and keep the same guidance state; it is flown and replayed once
    key = _nominal_key(prog)
    ck = (id(veh), key, controller, id(gains), tuple(times))
    hit = _NOMINAL_CACHE.get(ck) if key is not None else None
    if hit is not None and hit[0] is veh:
        r, gkey = hit[1], hit[2]
    else:
        r = fly_nominal(key if key is not None else prog, veh, controller, gains)
        if not r.success:
            raise ConfigError(f"the nominal flight failed: {r.message}")
        gkey = guidance_states(key if key is not None else prog, r, times)
        if key is not None:
            if len(_NOMINAL_CACHE) > 16:
                _NOMINAL_CACHE.clear()
            _NOMINAL_CACHE[ck] = (veh, r, gkey)
    kern = prog.kernel()
    gstates = []
    for g in gkey:
        g2 = g.copy()
        for slot in _OUT_OF_PLANE_SLOTS:
            g2[slot] = kern.gparams[slot]
        gstates.append(g2)
    gcode = kern.guid_code
    out = []
    for sl, gs in zip(path.slices, gstates, strict=True):
        i = int(np.argmin(np.abs(r.t - sl.data["t_s"])))
        dx = np.abs(r.x[i, :6] - sl.x0[:6])
        if not np.all(dx <= 1e-4 * (1.0 + np.abs(sl.x0[:6])) + 1e-2):
            raise ConfigError(f"the program's nominal flight leaves the slice at t = {sl.data['t_s']:g} s "
                              f"(position/velocity differ by up to {float(dx.max()):.3g}): linearize again")
        new = replace(sl, fc=linearize_flight_computer(veh, sl.data["t_s"], sl.x0, sl.u0, gcode, gs,
                                                       rel_step=rel_step))
        out.append(new)
    meta = dict(path.meta or {})
    meta["program"] = prog.to_dict()
    return LinearPath(out, meta=meta)
