"""python-control adapter: the project's one place that builds ``control`` systems.

The compiled core (:mod:`launchctl.core`) never imports ``control``; this module sits at
the edge and wraps the single equations-of-motion function
:func:`launchctl.core.model.eom` (no second copy of the physics) as a
:class:`control.NonlinearIOSystem`, so that the python-control toolbox
(``ct.linearize``, ``ct.find_operating_point``, ``ct.input_output_response``,
``ct.interconnect``) can be used on the nonlinear 6DoF plant.

The linear side, every system with named signals (units in :data:`SIGNAL_UNITS`; the
guide with one example per task is ``docs/api.md``): :func:`slice_at` picks a slice of a
linear path by time or Mach; :func:`slice_statespace` and :func:`channel_plant` are the
plant; :func:`law_statespace` and :func:`controller_statespace` the attitude laws of a
gain schedule; :func:`flown_statespace` the loop that flies, every loop closed, and
:func:`loop_statespace` the same loop broken at a named point.

The nonlinear plant (:func:`plant_nlsys`) takes the usual python-control tools, for
example (at t = 60 s, 8 km, climbing at 300 m/s into a 20 m/s wind along x_E)::

    import numpy as np
    import control as ct
    from launchctl.linear.pcontrol import plant_nlsys
    from launchctl.flight.sim import initial_state

    plant = plant_nlsys(frozen_mass_time_s=60.0)
    x0 = initial_state()
    x0[2], x0[5] = 8000.0, 300.0                         # z_E (m), vz_E (m/s)
    u0 = np.zeros(9)
    u0[3] = 20.0                                         # wind_x_E, m/s
    lin = ct.linearize(plant, x0, u0, t=60.0, copy_names=True)
    g = lin["theta", "zeta_cmd"]                         # subsystem by signal name
    # partial trim: the zeta command and nozzle positions that zero the pitch
    # acceleration and the servo rates, every other state and input held
    free = [plant.find_state(n) for n in ("zeta_L", "zeta_R")]
    op = ct.find_operating_point(
        plant, x0, u0, t=60.0,
        state_indices=[i for i in range(16) if i not in free],
        input_indices=[i for i in range(9) if i != plant.find_input("zeta_cmd")],
        deriv_indices=[plant.find_state(n) for n in ("q_B", "zeta_L", "zeta_R")],
        return_result=True)

``ct.linearize`` uses forward differences (eps = 1e-6). ``ct.find_operating_point``
returns ``states=None`` when it finds no solution and can report success with a
large residual: check ``plant.dynamics(t, op.states, op.inputs)`` yourself. With the
outputs unconstrained it warns that the number of constraints does not match the
degrees of freedom; that warning is spurious for a partial trim.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from launchctl.core import model as M
from launchctl.core.frames import euler_from_quat
from launchctl.vehicle.config import Vehicle, load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params

#: Extra outputs after the states: Euler angles (rad) and three aerodynamic quantities.
EULER_OUTPUT_NAMES = ("psi", "theta", "phi")
AUX_OUTPUT_NAMES = ("alpha_rad", "mach", "dynamic_pressure_Pa")
OUTPUT_NAMES = (*M.STATE_NAMES, *EULER_OUTPUT_NAMES, *AUX_OUTPUT_NAMES)
OUTPUT_UNITS = (*M.STATE_UNITS, "rad", "rad", "rad", "rad", "-", "Pa")
_AUX_INDEX = tuple(M.AUX_NAMES.index(n) for n in AUX_OUTPUT_NAMES)


def _disturbance_switches(disturbances: bool | str | Sequence[str]) -> tuple[bool, bool, bool]:
    """(aero, thrust, nozzle) switches from a bool or a :class:`~launchctl.flight.sim.Disturbances` spec."""
    if isinstance(disturbances, bool):
        return disturbances, disturbances, disturbances
    from launchctl.flight.sim import (
        Disturbances,  # local: sim is heavier and not needed for the bool case
    )

    d = Disturbances.parse(disturbances)
    return d.aero, d.thrust, d.nozzle


def plant_nlsys(vehicle: Vehicle | None = None, *, disturbances: bool | str = False,
                frozen_mass_time_s: float = -1.0, name: str = "launcher") -> ct.NonlinearIOSystem:
    """The nonlinear 6DoF first stage as a python-control ``NonlinearIOSystem``.

    The update function calls :func:`launchctl.core.model.eom` (the same compiled
    equations as :func:`launchctl.flight.sim.simulate`); the output function evaluates the same
    function for its derived quantities.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle, optional
        Vehicle data; default: the built-in vehicle (:func:`launchctl.vehicle.config.load_vehicle`).
    disturbances : bool or str, optional
        Switches of the aerodynamic, thrust and nozzle fluctuations (``True``/``False``
        or a :class:`launchctl.flight.sim.Disturbances` spec such as ``"aero,thrust"``).
        The fluctuations are random processes, not part of a deterministic ODE: the
        noise samples are held at zero here, so the switches do not change the
        dynamics (the system is the mean, undisturbed plant either way). Random
        disturbances are flown with :func:`launchctl.flight.sim.simulate`.
    frozen_mass_time_s : float, optional
        If >= 0, mass, CG, inertia and thrust are evaluated at this flight time instead
        of the time ``t`` of the integration (frozen-time linearization), s.
        Default -1 (mass properties follow ``t``).
    name : str, optional
        System name (used by ``ct.interconnect``).

    Returns
    -------
    control.NonlinearIOSystem
        Continuous-time system with

        - **states** (16, :data:`launchctl.core.model.STATE_NAMES`): ``x_E, y_E, z_E``
          (m, earth frame, z up), ``vx_E, vy_E, vz_E`` (m/s), ``q0..q3`` (quaternion
          ``q_EB``, scalar first, unit norm), ``p_B, q_B, r_B`` (rad/s, body rates),
          ``xi, zeta_L, zeta_R`` (rad, nozzle servo positions);
        - **inputs** (9, :data:`launchctl.core.model.INPUT_NAMES`): ``xi_cmd,
          zeta_cmd, zeta_diff`` (rad, nozzle commands), ``wind_x_E, wind_y_E,
          wind_z_E`` (m/s, earth-frame wind), ``torque_x_B, torque_y_B, torque_z_B``
          (N m, external body torque);
        - **outputs** (22, :data:`OUTPUT_NAMES`): all 16 states (same names and units),
          then ``psi, theta, phi`` (rad, Euler angles of ``q_EB``), ``alpha_rad``
          (rad, total angle of attack), ``mach`` (-), ``dynamic_pressure_Pa`` (Pa).

        ``params`` is empty: the vehicle is bound when the system is built.

    Notes
    -----
    The time ``t`` passed to the update function is the **absolute flight time since
    liftoff**, s: the mass properties and the thrust depend on it (propellant burns
    until ``vehicle.burn_time_s``, after which thrust is zero). Simulate from ``t = 0``
    for a flight from the pad, or pass ``frozen_mass_time_s`` to study a fixed flight
    instant.

    The quaternion is normalised inside the equations but is not renormalised by the
    integrator; its norm drifts only at the integration tolerance.

    An example (a linearization and a partial trim at a flight instant with
    ``ct.linearize`` and ``ct.find_operating_point``) is in the module docstring.
    """
    veh = vehicle if vehicle is not None else load_vehicle()
    aero, thrust, nozzle = _disturbance_switches(disturbances)
    p = pack_params(veh, aero=aero, thrust=thrust, nozzle=nozzle,
                      frozen_mass_time_s=float(frozen_mass_time_s))
    updfcn, outfcn = _plant_functions(veh, p)
    return ct.nlsys(updfcn, outfcn, states=list(M.STATE_NAMES), inputs=list(M.INPUT_NAMES),
                    outputs=list(OUTPUT_NAMES), params={}, name=name)


def _vector(v: np.ndarray, n: int) -> np.ndarray:
    """``v`` as a C-contiguous float64 vector of ``n`` values (ValueError otherwise)."""
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape[0] != n:
        raise ValueError(f"expected {n} values, got {a.shape[0]}")
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)


def _plant_functions(veh: Vehicle, p: np.ndarray) -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]:
    """The update and output functions of :func:`plant_nlsys`: :func:`launchctl.core.model.eom`
    on the packed parameters ``p`` of ``veh``, the fluctuation samples held at zero."""
    breaks, coefs = aero_spline(veh)
    noise = np.zeros(M.N_NOISE)
    aux = np.empty(M.N_AUX)          # scratch for the update function
    eom = M.eom
    n_state, n_input = M.N_STATE, M.N_INPUT

    def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict | None = None) -> np.ndarray:
        xdot = np.empty(n_state)  # fresh array: solvers may keep the returned derivative
        eom(float(t), _vector(x, n_state), _vector(u, n_input), p, breaks, coefs, noise, xdot, aux)
        return xdot

    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict | None = None) -> np.ndarray:
        xv = _vector(x, n_state)
        xd = np.empty(n_state)
        ax = np.empty(M.N_AUX)
        eom(float(t), xv, _vector(u, n_input), p, breaks, coefs, noise, xd, ax)
        psi, theta, phi = euler_from_quat(xv[6:10])
        y = np.empty(len(OUTPUT_NAMES))
        y[:n_state] = xv
        y[n_state] = psi
        y[n_state + 1] = theta
        y[n_state + 2] = phi
        for k, i in enumerate(_AUX_INDEX):
            y[n_state + 3 + k] = ax[i]
        return y

    return updfcn, outfcn


# --------------------------------------------------------------------------- linear models
def slice_statespace(sl: Any, name: str | None = None) -> ct.StateSpace:
    """A :class:`launchctl.linear.linearize.LinearSlice` as a named ``ct.StateSpace``.

    States the slice's ``state_names`` (:data:`launchctl.linear.linearize.LIN_STATES`, then any
    slosh and bending states), inputs ``LIN_INPUTS``, outputs ``LIN_OUTPUTS`` (units in the
    ``*_UNITS`` tuples of that module). The operating-point data is attached as the
    attribute ``op`` (a dict).

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice.
    name : str, optional
        System name (default ``slice_t<t_s>`` with the time's dot replaced by ``_``).

    Returns
    -------
    control.StateSpace
        The slice's ``A, B, C, D`` with named signals and the attribute ``op``.
    """
    from launchctl.linear.linearize import LIN_INPUTS, LIN_OUTPUTS, LIN_STATES

    nm = name or f"slice_t{sl.data['t_s']:.2f}".replace(".", "_")
    states = list(getattr(sl, "state_names", LIN_STATES))
    ss = ct.ss(sl.A, sl.B, sl.C, sl.D, states=states, inputs=list(LIN_INPUTS),
               outputs=list(LIN_OUTPUTS), name=nm)
    ss.op = dict(sl.data)  # type: ignore[attr-defined]
    return ss


def path_statespaces(path: Any) -> list[ct.StateSpace]:
    """All slices of a :class:`launchctl.linear.linearize.LinearPath` as named state spaces.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The path.

    Returns
    -------
    list of control.StateSpace
        :func:`slice_statespace` of each slice, in time order.
    """
    return [slice_statespace(s) for s in path.slices]


def channel_plant(sl: Any, loop: str, *, rigid_only: bool = False) -> ct.StateSpace:
    """SISO plant of one loop: loop output u (rad) -> body-axis attitude error (rad).

    ``x``: Phi channel (u -> xi_cmd = +u), ``y``: Theta (zeta_cmd = -u), ``z``: Psi
    (zeta_diff = -u), the sign making a positive u a positive body moment. The model
    keeps the three velocity states and the channel's attitude, rate and servo states
    (6 states for x, 7 for y; roll, z, has no aerodynamic coupling: 4) and drops the
    position states (their coupling through altitude into density and gravity is far
    slower than the attitude loops) and the other channels' states (decoupled at zero
    roll, see the tests). ``rigid_only=True`` keeps only the channel's angle, rate and servo
    states (no normal-force path term). Outputs: attitude (rad) and body rate (rad/s).

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice.
    loop : {"x", "y", "z"}
        The channel.
    rigid_only : bool
        Keep only the channel's angle, rate and servo states (default False).

    Returns
    -------
    control.StateSpace
        Named system ``plant_<loop>_t<t_s>``: input ``u_<loop>`` (rad), outputs the
        body-axis attitude error state (rad) and the body rate (rad/s).

    Raises
    ------
    ValueError
        ``loop`` is not x, y or z.
    """
    from launchctl.linear.linearize import CHANNELS, CMD_SIGN, LIN_STATE_INDEX, LIN_STATES

    if loop not in CHANNELS:
        raise ValueError(f"loop must be x, y or z, got {loop!r}")
    if rigid_only:
        a, b, c, d = sl.rigid_body(loop)
        ang = {"x": "dth_x", "y": "dth_y", "z": "dth_z"}[loop]
        rate = {"x": "dp_B", "y": "dq_B", "z": "dr_B"}[loop]
        servo_names = ["dxi"] if loop == "x" else ["dzeta_L", "dzeta_R"]
        return ct.ss(a, b, c, d, states=[ang, rate, *servo_names], inputs=[f"u_{loop}"],
                     outputs=[ang, rate], name=f"plant_{loop}_t{sl.data['t_s']:.2f}".replace(".", "_"))
    _, cmd, _, th = CHANNELS[loop]
    ix = LIN_STATE_INDEX
    i_ang = ix[{"x": "dth_x", "y": "dth_y", "z": "dth_z"}[loop]]
    i_rate = ix[{"x": "dp_B", "y": "dq_B", "z": "dr_B"}[loop]]
    servo: list[int] = [ix["dxi"]] if loop == "x" else [ix["dzeta_L"], ix["dzeta_R"]]
    # roll has no aerodynamic coupling: no velocity states in the z loop
    vel = [ix["dvx_E"], ix["dvy_E"], ix["dvz_E"]]
    keep: list[int] = (vel if loop != "z" else []) + [i_ang, i_rate, *servo]
    a = sl.A[np.ix_(keep, keep)]
    b = sl.B[keep, sl.index("input", cmd)][:, None] * CMD_SIGN[loop]
    c = np.zeros((2, len(keep)))
    c[0, keep.index(i_ang)] = 1.0
    c[1, keep.index(i_rate)] = 1.0
    sys = ct.ss(a, b, c, np.zeros((2, 1)), states=[LIN_STATES[i] for i in keep], inputs=[f"u_{loop}"],
                outputs=[th, LIN_STATES[i_rate]],
                name=f"plant_{loop}_t{sl.data['t_s']:.2f}".replace(".", "_"))
    return sys


def siso(sl: Any, output: str, input: str) -> ct.StateSpace:
    """One input-output pair of the full slice model, e.g. ``siso(sl, "phi", "xi_cmd")``.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice.
    output : str
        An output name of :data:`launchctl.linear.linearize.LIN_OUTPUTS`.
    input : str
        An input name of :data:`launchctl.linear.linearize.LIN_INPUTS`.

    Returns
    -------
    control.StateSpace
        The single-input, single-output subsystem (all the slice's states).
    """
    full = slice_statespace(sl)
    return full[output, input]


# ------------------------------------------------------------------ named public API
def _signal_units() -> dict[str, str]:
    """Unit of every signal name used by the named systems of this module."""
    from launchctl.design import flown as F
    from launchctl.linear.linearize import (
        ERR_NAMES,
        ERR_UNITS,
        EXT_LIN_STATE_UNITS,
        EXT_LIN_STATES,
        GUIDANCE_STATE_UNITS,
        GUIDANCE_STATES,
        LIN_INPUT_UNITS,
        LIN_INPUTS,
        LIN_OUTPUT_UNITS,
        LIN_OUTPUTS,
        LIN_STATE_UNITS,
        LIN_STATES,
        MEAS_NAMES,
        MEAS_UNITS,
        REF_NAMES,
        REF_UNITS,
    )

    units: dict[str, str] = dict(zip(OUTPUT_NAMES, OUTPUT_UNITS, strict=True))
    units.update(zip(M.INPUT_NAMES, M.INPUT_UNITS, strict=True))
    for names, us in ((LIN_STATES, LIN_STATE_UNITS), (LIN_INPUTS, LIN_INPUT_UNITS), (LIN_OUTPUTS, LIN_OUTPUT_UNITS),
                      (MEAS_NAMES, MEAS_UNITS), (ERR_NAMES, ERR_UNITS), (REF_NAMES, REF_UNITS),
                      (GUIDANCE_STATES, GUIDANCE_STATE_UNITS), (EXT_LIN_STATES, EXT_LIN_STATE_UNITS)):
        units.update(zip(names, us, strict=True))
    units.update({f"nav_{s}": u for s, u in zip(LIN_STATES, LIN_STATE_UNITS, strict=True)})
    rad = [*F.REF_OFFSETS, *F.FC_CMDS, *F.U_NAMES, *(f"{s}_ref" for s in LIN_STATES[6:9])]
    rad += [f"{u}_{part}" for u in (*F.U_NAMES, *F.FC_CMDS) for part in ("direct", "state")]
    rad += [f"{c}_{part}_held" for c in F.NOZZLE_CMDS for part in ("direct", "state")]
    units.update({n: "rad" for n in rad})
    for p, (side, i) in F.ALL_POINTS.items():
        u = {"input": "rad", "output": MEAS_UNITS[i], "guidance": REF_UNITS[i]}[side]
        units[f"{p}_injected"] = units[f"{p}_returned"] = u
    return units


class _SignalUnits(Mapping[str, str]):
    """A read-only mapping filled on first use (its names come from modules that import this one)."""

    def __init__(self) -> None:
        self._units: dict[str, str] = {}

    def _get(self) -> dict[str, str]:
        if not self._units:
            self._units = _signal_units()
        return self._units

    def __getitem__(self, name: str) -> str:
        return self._get()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


#: Unit of every input and output name of the named systems built here (and of the
#: state names of the linear plant): ``SIGNAL_UNITS["theta_meas"] == "rad"``.
SIGNAL_UNITS: Mapping[str, str] = _SignalUnits()


def signal_units(sys: ct.InputOutputSystem) -> dict[str, dict[str, str]]:
    """Units of the inputs and outputs of a named system of this module.

    Parameters
    ----------
    sys : control.InputOutputSystem
        A system built by this module (or by :func:`launchctl.design.flown.flown_interconnect`
        or :func:`launchctl.design.loops.closed_loop_attitude`), or any system whose
        signal names are launchctl's.

    Returns
    -------
    dict
        ``{"inputs": {name: unit}, "outputs": {name: unit}}``, units as in
        :data:`SIGNAL_UNITS` (SI; ``rad``, ``rad/s``, ``m/s``, ``N m``, ``-``...).

    Raises
    ------
    launchctl.errors.ConfigError
        A signal whose name is not one of launchctl's (it has no known unit).
    """
    from launchctl.errors import ConfigError

    out: dict[str, dict[str, str]] = {}
    for kind, names in (("inputs", sys.input_labels), ("outputs", sys.output_labels)):
        unknown = [n for n in names if n not in SIGNAL_UNITS]
        if unknown:
            raise ConfigError(f"signal {unknown[0]!r} of system {sys.name!r} is not a launchctl signal: it has no "
                              "known unit")
        out[kind] = {n: SIGNAL_UNITS[n] for n in names}
    return out


def slice_at(path: Any, *, t_s: float | None = None, mach: float | None = None) -> Any:
    """The slice of a linear path nearest a flight time or a Mach number.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The path (:meth:`launchctl.linear.linearize.LinearPath.load`).
    t_s : float, optional
        Flight time since liftoff, s (within 1 s of the path's first and last slices).
    mach : float, optional
        Mach number (-), within the path's range. Give exactly one of ``t_s`` and ``mach``.

    Returns
    -------
    launchctl.linear.linearize.LinearSlice
        The nearest slice (its operating point in ``.data``: ``t_s``, ``mach``,
        ``dynamic_pressure_Pa``...).

    Raises
    ------
    launchctl.errors.ConfigError
        Neither or both given, or a value outside the path.
    """
    from launchctl.design.flown import slice_index

    return path.slices[slice_index(path, t_s=t_s, mach=mach)]


def _check_schedule(schedule: Any, t_s: Any) -> float:
    from launchctl.errors import ConfigError

    if not (hasattr(schedule, "law") and hasattr(schedule, "at")):
        raise ConfigError(f"schedule must be a launchctl.flight.control.GainSchedule, got {type(schedule).__name__}")
    if isinstance(t_s, bool) or not isinstance(t_s, int | float | np.floating) or not np.isfinite(t_s):
        raise ConfigError(f"t_s must be a finite flight time in s, got {t_s!r}")
    return float(t_s)


def law_statespace(law: str, g: Any, loop: str, *, name: str | None = None) -> ct.StateSpace:
    """One channel's attitude law, as the flight computer runs it, as a named state space.

    Parameters
    ----------
    law : str
        A registered law (:func:`launchctl.laws.law_names`: ``pid``, ``uir``, ...).
    g : array_like (P,)
        The loop's gains, the law's ``param_names``: PID ``kp`` (rad/rad), ``ki``
        (rad/(rad s)), ``kd`` (rad/(rad/s)), ``tf`` (s); UIR ``k0`` (1/s), ``k1`` (1/s),
        ``k`` (rad), ``mu`` (rad/s).
    loop : str
        ``x`` (Phi, drives ``xi_cmd``), ``y`` (Theta, ``zeta_cmd``) or ``z`` (Psi, ``zeta_diff``).
    name : str, optional
        System name; default ``law_<loop>``.

    Returns
    -------
    control.StateSpace
        Inputs ``e_<loop>`` (rad, body-axis attitude error) and ``de_<loop>`` (rad/s, rate
        error); output ``u_<loop>`` (rad, loop output; the nozzle command is
        ``launchctl.linear.linearize.CMD_SIGN[loop] * u``). States ``law_<loop>_integral`` (rad s)
        and ``law_<loop>_rate_filter`` (rad/s; absent when ``tf = 0``) for PID,
        ``law_<loop>_sigma`` (rad) for UIR inside its boundary layer; a plug-in law's own
        (:func:`launchctl.design.flown.law_matrices`).

    Raises
    ------
    launchctl.errors.ConfigError
        An unknown law or loop, or gains that are not 4 finite numbers.
    """
    from launchctl.design.flown import law_matrices
    from launchctl.errors import ConfigError
    from launchctl.laws import get_law

    if loop not in ("x", "y", "z"):
        raise ConfigError(f"loop must be x, y or z, got {loop!r}")
    n = get_law(law).n_params
    try:
        gv = np.asarray(g, dtype=float)
    except (TypeError, ValueError):
        gv = np.full(0, np.nan)
    if gv.shape != (n,) or not np.all(np.isfinite(gv)):
        raise ConfigError(f"gains of loop {loop} must be {n} finite numbers (the {law} law's parameters), got {g!r}")
    a, b, c, d, states = law_matrices(law, gv)
    return ct.ss(a, b, c, d, states=[f"law_{loop}_{s}" for s in states], inputs=[f"e_{loop}", f"de_{loop}"],
                 outputs=[f"u_{loop}"], name=name or f"law_{loop}")


def controller_statespace(schedule: Any, t_s: float, *, name: str | None = None) -> ct.StateSpace:
    """The three attitude laws of a gain schedule at one flight time, as one named system.

    Parameters
    ----------
    schedule : launchctl.flight.control.GainSchedule
        The schedule (:func:`launchctl.flight.control.load_gains`, or
        :func:`launchctl.verify.verification.default_schedule` for the shipped design).
    t_s : float
        Flight time, s: the gains are interpolated there (``schedule.at(t_s)``; the end
        values are held outside the schedule).
    name : str, optional
        System name; default ``controller_<law>_t<t_s>``.

    Returns
    -------
    control.StateSpace
        Inputs ``e_x, e_y, e_z`` (rad) and ``de_x, de_y, de_z`` (rad/s), the body-axis
        errors; outputs ``u_x, u_y, u_z`` (rad); the states of :func:`law_statespace` per
        channel. Block diagonal: each channel acts only on its own errors.

    Raises
    ------
    launchctl.errors.ConfigError
        Not a gain schedule, or a non-finite time.
    """
    from scipy.linalg import block_diag

    from launchctl.design.flown import ERR_NAMES, U_NAMES

    t = _check_schedule(schedule, t_s)
    g = schedule.at(t)
    blocks = [law_statespace(schedule.law, g[k], lp) for k, lp in enumerate(("x", "y", "z"))]
    n = [b.nstates for b in blocks]
    B = np.zeros((sum(n), 6))
    D = np.zeros((3, 6))
    for k, b in enumerate(blocks):  # channel k reads e_k and de_k
        o = sum(n[:k])
        B[o:o + n[k], [k, 3 + k]] = b.B
        D[k, [k, 3 + k]] = b.D[0]
    nm = name or f"controller_{schedule.law}_t{t:.2f}".replace(".", "_")
    return ct.ss(block_diag(*(b.A for b in blocks)), B, block_diag(*(b.C for b in blocks)), D,
                 states=[s for b in blocks for s in b.state_labels], inputs=list(ERR_NAMES),
                 outputs=list(U_NAMES), name=nm)


def flown_statespace(sl: Any, schedule: Any, cfg: Any = None, *, name: str | None = None) -> ct.StateSpace:
    """The loop that flies at one slice, every loop closed, as a named system.

    A thin wrapper of :func:`launchctl.design.flown.flown_interconnect` with the gains of
    ``schedule`` at the slice time.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice (with its flight-computer linearization: any path written by
        ``lvctl linearize``).
    schedule : launchctl.flight.control.GainSchedule
        The gain schedule flown.
    cfg : launchctl.design.flown.FlownLoopConfig, optional
        Hold and latency of the flight computer; default 5 ms hold, no latency
        (``FlownLoopConfig.from_vehicle(vehicle)`` is the vehicle's own).
    name : str, optional
        System name.

    Returns
    -------
    control.StateSpace
        Inputs ``wind_x_E, wind_y_E, wind_z_E`` (m/s), ``torque_x_B .. torque_z_B`` (N m),
        ``psi_ref_offset, theta_ref_offset, phi_ref_offset`` (rad); outputs the sensed
        attitude and rates (``psi_meas`` .. ``r_meas``, rad and rad/s), the errors
        (``e_x`` .. ``de_z``), the flight computer's commands (``xi_fc``, ``zeta_fc``,
        ``zeta_diff_fc``, rad), the nozzle commands (``xi_cmd``, ``zeta_cmd``,
        ``zeta_diff``, rad), the guidance reference (``psi_ref`` .. ``phi_ref_rate``) and
        ``alpha`` (rad), ``a_x_B``, ``a_y_B`` (m/s^2), ``airspeed`` (m/s).
    """
    t = _check_schedule(schedule, sl.data["t_s"])
    from launchctl.design.flown import flown_interconnect

    return flown_interconnect(sl, schedule.law, schedule.at(t), cfg, name=name)


def loop_statespace(sl: Any, schedule: Any, point: str, cfg: Any = None, *,
                    name: str | None = None) -> ct.StateSpace:
    """The flown loop broken at one named point, every other loop closed, as a named system.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice (with its flight-computer linearization).
    schedule : launchctl.flight.control.GainSchedule
        The gain schedule flown (gains at the slice time).
    point : str
        A break point of :data:`launchctl.design.flown.ALL_POINTS`: a nozzle command
        (``xi_cmd``, ``zeta_cmd``, ``zeta_diff``; rad), a sensed angle or rate
        (``psi_meas`` .. ``r_meas``; rad, rad/s) or a guidance angle (``psi_ref``,
        ``theta_ref``, ``phi_ref``; rad).
    cfg : launchctl.design.flown.FlownLoopConfig, optional
        Hold and latency; default 5 ms hold, no latency.
    name : str, optional
        System name; default ``loop_<point>_t<t_s>``.

    Returns
    -------
    control.StateSpace
        SISO loop transfer function ``L = -H`` (negative unity feedback, the convention of
        :mod:`launchctl.design.margins` and of ``ct.stability_margins``): input
        ``<point>_injected`` (the signal injected downstream of the cut), output
        ``<point>_returned`` (minus the same signal computed upstream), both in the unit of
        the point. ``ct.feedback(L, 1)`` closes the loop again: its poles are those of the
        flown loop. States named as :attr:`launchctl.design.flown.FlownLoop.state_names`
        with ``_`` for ``.`` (python-control refuses ``.`` in names): plant states,
        ``guidance_xr_integral``, ``law_<loop>_<state>``, ``hold_<loop>_<path>_x<i>``. Not reduced:
        :func:`launchctl.design.flown.prepare_loop` gives the minimal loop
        :func:`launchctl.design.margins.loop_margins` works on.

    Raises
    ------
    launchctl.errors.ConfigError
        An unknown break point, or a slice without its flight-computer linearization.
    """
    from launchctl.design.flown import ALL_POINTS, build_flown_loop
    from launchctl.errors import ConfigError

    if point not in ALL_POINTS:
        raise ConfigError(f"point must be a break point ({', '.join(ALL_POINTS)}), got {point!r}")
    t = _check_schedule(schedule, sl.data["t_s"])
    fl = build_flown_loop(sl, schedule.law, schedule.at(t), cfg)
    L = fl.loop(point)
    nm = name or f"loop_{point}_t{t:.2f}".replace(".", "_")
    return ct.ss(L.A, L.B, L.C, L.D, states=[n.replace(".", "_") for n in fl.state_names],
                 inputs=[f"{point}_injected"],
                 outputs=[f"{point}_returned"], name=nm)
