"""The flight control system as flown: one linear model per slice, every loop closed.

The attitude-loop-alone view (:mod:`launchctl.design.loops`) breaks one channel at its
nozzle command with the attitude reference held as an outside input. The vehicle does
not fly that loop: the guidance feeds the state back into the reference (the gravity
turn's path feedback on the path angle, the cross-range steering, the load relief, the
reference rate from the specific force), and the three channels are coupled through the
attitude error in body axes. This module assembles, per slice, the whole loop that
flies, from these blocks (signal names in brackets):

``plant``
    the full frozen-time linearization (:class:`launchctl.linear.linearize.LinearSlice`): all 15
    states, translational ones included, servos included; inputs the nozzle commands
    [``xi_cmd``, ``zeta_cmd``, ``zeta_diff``], the wind [``wind_*_E``] and a body torque
    [``torque_*_B``]; outputs the sensed attitude and rates and the navigation states.
``guidance``
    the compiled guidance step differenced about the nominal
    (:func:`launchctl.linear.linearize.linearize_flight_computer`): every feedback term it has,
    from the states and the wind to the reference [``psi_ref`` .. ``phi_ref_rate``]; a
    reference offset input [``*_ref_offset``] is added to the reference angles.
``sensors``
    the measured attitude and rates [``psi_meas`` .. ``r_meas``]; truth (the Kalman
    filter's effect is below 0.5 dB, see the tests), identity here.
``error``
    the body-axis attitude and rate errors the laws act on [``e_x`` .. ``de_z``],
    differenced from :func:`launchctl.core.fcs.attitude_error_body`.
``law_x``, ``law_y``, ``law_z``
    the attitude laws in the form the flight computer runs them: PID
    ``kp e + ki int(e) + kd D`` with ``D`` the rate error through ``1/(tf s + 1)``;
    UIR inside its boundary layer ``(k/mu)(k0 sigma + k1 e + de)``,
    ``dsigma/dt = k1 e + de`` (the reference moves: ``de`` is the measured rate error,
    not the derivative of ``e``); outputs [``u_x``, ``u_y``, ``u_z``].
``wiring``
    the loop-output-to-nozzle signs (:data:`launchctl.linear.linearize.CMD_SIGN`)
    [``xi_fc``, ``zeta_fc``, ``zeta_diff_fc``].
``hold_direct``, ``hold_state``, ``hold``
    the zero-order hold and latencies of the flight computer as Pade delays per channel
    (:class:`FlownLoopConfig`): ``hold_s + latency_s`` on the laws' direct path, and on the
    path through the laws' states the same corrected for how the flight computer
    discretizes them (0 for PID, whose integral and rate filter use the current sample;
    a whole period for UIR's forward-Euler integrator); ``hold`` sums them into the
    plant's nozzle commands.

Break points (:data:`BREAK_POINTS`): each nozzle command (plant input) and each sensed
angle and rate (plant output). At a break point the loop transfer function is
``L = -H`` with ``H`` the response from the signal injected downstream of the cut to the
same signal computed upstream, every other loop closed (negative-feedback convention of
:mod:`launchctl.design.margins`). The guidance reads the navigation states (exact
navigation, as in the simulator), so an output break cuts only the attitude sensing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import control as ct
import numpy as np

from launchctl.design.margins import LoopMargins, MimoDiskMargin, loop_margins
from launchctl.errors import ConfigError
from launchctl.laws import get_law
from launchctl.linear.linearize import (
    CMD_SIGN,
    ERR_NAMES,
    GUIDANCE_STATES,
    LIN_INPUTS,
    LIN_OUTPUTS,
    LIN_STATES,
    MEAS_NAMES,
    REF_NAMES,
)

LOOPS = ("x", "y", "z")
NOZZLE_CMDS = ("xi_cmd", "zeta_cmd", "zeta_diff")
FC_CMDS = ("xi_fc", "zeta_fc", "zeta_diff_fc")
U_NAMES = ("u_x", "u_y", "u_z")
REF_OFFSETS = ("psi_ref_offset", "theta_ref_offset", "phi_ref_offset")
WIND_INPUTS = LIN_INPUTS[3:6]
TORQUE_INPUTS = LIN_INPUTS[6:9]
#: Break points: name -> (side, index). ``input``: the nozzle commands at the plant input;
#: ``output``: the sensed Euler angles and body rates at the plant output.
BREAK_POINTS: dict[str, tuple[str, int]] = {
    **{n: ("input", i) for i, n in enumerate(NOZZLE_CMDS)},
    **{n: ("output", i) for i, n in enumerate(MEAS_NAMES)},
}
#: Break points at the guidance's angle outputs (the outer loops: the guidance's feedback
#: through the attitude loop, with every other loop closed); opt-in (``points=``).
GUIDANCE_POINTS: dict[str, tuple[str, int]] = {n: ("guidance", i) for i, n in enumerate(REF_NAMES[:3])}
ALL_POINTS: dict[str, tuple[str, int]] = {**BREAK_POINTS, **GUIDANCE_POINTS}
#: The nozzle-command break point of each channel.
CHANNEL_BREAK = dict(zip(LOOPS, NOZZLE_CMDS, strict=True))
#: The guidance (outer-loop) break point of each tilt channel: x (pitch plane) is steered
#: through phi_ref, y (out of plane) through theta_ref.
CHANNEL_GUIDANCE = {"x": "phi_ref", "y": "theta_ref"}
#: Bandwidth separation required between the attitude loop and the guidance loop through it:
#: guidance crossover at most 1/5 of the attitude crossover of the same channel.
BANDWIDTH_SEPARATION = 5.0
#: Frequency grid of the flown-loop margins (rad/s).
FLOWN_OMEGA = np.logspace(-3, 3, 300)


@dataclass(frozen=True)
class FlownLoopConfig:
    """Timing of the flight computer in the flown loop.

    Attributes
    ----------
    hold_s : float
        Equivalent delay of the zero-order hold of the commands, s: half the
        flight-computer period (5 ms at 100 Hz).
    latency_s : float
        Sensing and computation latency, s: the gyro latency of the vehicle file (the
        estimator propagates on the gyros; the attitude sensor's latency is compensated
        in the filter). The simulator applies a command in the step it is computed in,
        so there is no computation delay.
    pade_order : int
        Order of the Pade approximation of the delay.
    bending_filter : launchctl.flight.bending_filter.BendingFilter, optional
        Bending filters on the three commands, in the loop before the break point at the
        nozzle command (continuous sections at the slice time).
    """

    hold_s: float = 0.005
    latency_s: float = 0.0
    pade_order: int = 2
    #: The flight computer's bending filters on the commands
    #: (:class:`launchctl.flight.bending_filter.BendingFilter`, issue 17), or None.
    bending_filter: Any = None

    def __post_init__(self) -> None:
        for k in ("hold_s", "latency_s"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 1.0):
                raise ConfigError(f"flown loop: {k} must be in [0, 1] s, got {v!r}")
        if not (isinstance(self.pade_order, int) and 1 <= self.pade_order <= 6):
            raise ConfigError(f"flown loop: pade_order must be an integer in [1, 6], got {self.pade_order!r}")

    @property
    def delay_s(self) -> float:
        """Delay of the laws' direct (proportional) path: hold plus latency, s."""
        return float(self.hold_s + self.latency_s)

    def state_path_delay_s(self, law: str) -> float:
        """Delay of the path through the law's own states (integrator, rate filter), s.

        The flight computer updates those states before it uses them (PID: the integral
        with the current error, the rate filter with the current sample: ``z/(z - 1)``
        and ``z/(z - a)`` forms, a half-period *lead* against the continuous law) or after
        (UIR: forward Euler, ``1/(z - 1)``, a half-period lag). Added to the hold: 0 for
        PID, a whole period for UIR (plus the latency).

        Parameters
        ----------
        law : str
            A registered law (:meth:`launchctl.laws.ControlLaw.state_path_delay_s`).

        Returns
        -------
        float
            The delay of the path through the law's states, s.
        """
        return get_law(law).state_path_delay_s(self.hold_s, self.latency_s)

    @classmethod
    def from_vehicle(cls, vehicle: Any) -> FlownLoopConfig:
        """The timing of ``vehicle``'s flight computer and sensors.

        Parameters
        ----------
        vehicle : launchctl.vehicle.config.Vehicle
            The vehicle (``simulation.controller_rate_hz``, ``sensors.gyro_latency_s``).

        Returns
        -------
        FlownLoopConfig
            ``hold_s`` half the flight-computer period, ``latency_s`` the gyro latency,
            default Pade order and no bending filter.
        """
        return cls(hold_s=0.5 / vehicle.simulation.controller_rate_hz,
                   latency_s=float(vehicle.sensors.gyro_latency_s))


# ----------------------------------------------------------------------------- blocks
def law_matrices(law: str, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """State space of one channel's law as flown, inputs (e, de), output u
    (:meth:`launchctl.laws.ControlLaw.flown_matrices`).

    Parameters
    ----------
    law : str
        A registered law (``pid``, ``uir``, ...).
    g : numpy.ndarray (P,)
        The law's gains of one loop (PID ``kp, ki, kd, tf``; UIR ``k0, k1, k, mu``).

    Returns
    -------
    A, B, C, D : numpy.ndarray
        The law's state space: ``A`` (m, m), ``B`` (m, 2) from (e rad, de rad/s), ``C``
        (1, m), ``D`` (1, 2) to u (rad).
    state_names : list of str
        PID states ``integral`` (rad s) and ``rate_filter`` (rad/s; absent when ``tf = 0``),
        UIR state ``sigma`` (rad).
    """
    return get_law(law).flown_matrices(np.asarray(g, dtype=float))


def delay_matrices(cfg: FlownLoopConfig, delay_s: float | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                                np.ndarray, np.ndarray]:
    """SISO Pade delay of ``delay_s`` (default ``cfg.delay_s``) as (A, B, C, D) (unit gain for 0).

    Parameters
    ----------
    cfg : FlownLoopConfig
        Its ``pade_order``, and its ``delay_s`` (hold plus latency) when ``delay_s`` is None.
    delay_s : float, optional
        The delay, s.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        (n, n), (n, 1), (1, n), (1, 1) with ``n = pade_order``; ``n = 0`` and ``D = 1`` for a
        delay <= 0. Copies: the caller may modify them.
    """
    tau = cfg.delay_s if delay_s is None else float(delay_s)
    if tau <= 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    return tuple(m.copy() for m in _pade_block(tau, int(cfg.pade_order)))  # type: ignore[return-value]


@lru_cache(maxsize=64)
def _pade_block(tau: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The state-space Pade block of :func:`delay_matrices` (a pure function of the delay
    and the order: cached, since every slice and break point rebuilds the same holds)."""
    num, den = ct.pade(tau, order)
    d = ct.ss(ct.tf(num, den))
    return np.asarray(d.A), np.asarray(d.B), np.asarray(d.C), np.asarray(d.D)


def _check_slice(sl: Any) -> None:
    if getattr(sl, "fc", None) is None:
        raise ConfigError(
            f"slice t = {sl.data.get('t_s', float('nan')):g} s has no flight-computer linearization "
            "(a linear path from an older launchctl): re-run `lvctl linearize`")


@dataclass
class FlownLoop:
    """The matrices of one slice's flown loop (see the module docstring).

    The closed loop is ``dX/dt = A0 X + Bm m + Bv v`` with the sources
    ``m = Cm X`` (sensed attitude and rates) and ``v = Cv X + Dvm m`` (nozzle commands):
    closing both gives :attr:`a_closed`; breaking one gives the loop transfer functions.
    ``X`` = plant states, law states, hold states (:attr:`state_names`).
    """

    t_s: float
    law: str
    A0: np.ndarray
    Bm: np.ndarray
    Bv: np.ndarray
    Cm: np.ndarray
    Cv: np.ndarray
    Dvm: np.ndarray
    Bext: np.ndarray
    ext_names: tuple[str, ...]
    state_names: tuple[str, ...]
    n_plant: int
    data: dict[str, Any] = field(default_factory=dict)
    #: Closed loop with the guidance's angle feedback removed, and the guidance's angle
    #: outputs from X (for the guidance break points).
    A_ref_rest: np.ndarray | None = None
    C_ref: np.ndarray | None = None

    @property
    def a_closed(self) -> np.ndarray:
        """State matrix with every loop closed."""
        return self.A0 + self.Bm @ self.Cm + self.Bv @ (self.Cv + self.Dvm @ self.Cm)

    def broken(self, point: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_rest, B_s, C_s)`` of the loop broken at every signal of ``point``'s side.

        ``H = (A_rest, B_s, C_s, 0)`` maps the injected signal to the computed one; the
        closed loop is ``A_rest + B_s C_s``.

        Parameters
        ----------
        point : str
            A break point of :data:`ALL_POINTS` (its side is broken), or a side: ``input``
            (the three nozzle commands), ``output`` (the six sensed angles and rates) or
            ``guidance`` (the three guidance angle outputs).

        Returns
        -------
        A_rest : numpy.ndarray (N, N)
            State matrix with the signals of that side cut (every other loop closed).
        B_s : numpy.ndarray (N, k)
            Input matrix of the injected signals (k = 3, 6 or 3).
        C_s : numpy.ndarray (k, N)
            Output matrix of the same signals computed upstream of the cut.

        Raises
        ------
        ConfigError
            For an unknown break point.
        """
        if point not in ALL_POINTS and point not in ("input", "output", "guidance"):
            raise ConfigError(f"unknown break point {point!r} (known: {', '.join(ALL_POINTS)})")
        side = point if point in ("input", "output", "guidance") else ALL_POINTS[point][0]
        if side == "input":
            return self.A0 + self.Bm @ self.Cm, self.Bv, self.Cv + self.Dvm @ self.Cm
        if side == "guidance":
            assert self.A_ref_rest is not None and self.C_ref is not None
            return self.A_ref_rest, self.Bext[:, 6:9], self.C_ref
        return self.A0 + self.Bv @ self.Cv, self.Bm + self.Bv @ self.Dvm, self.Cm

    def loop(self, point: str) -> ct.StateSpace:
        """SISO loop ``L`` at one break point with every other loop closed.

        Parameters
        ----------
        point : str
            A break point of :data:`ALL_POINTS` (e.g. ``zeta_cmd``, ``theta_meas``,
            ``theta_ref``).

        Returns
        -------
        control.StateSpace
            ``L = -H`` (negative-feedback convention), not reduced; signal in the unit of
            the break point (rad or rad/s).

        Raises
        ------
        ConfigError
            For an unknown break point.
        """
        if point not in ALL_POINTS:
            raise ConfigError(f"unknown break point {point!r} (known: {', '.join(ALL_POINTS)})")
        a, b, c = self.broken(point)
        i = ALL_POINTS[point][1]
        others = [j for j in range(b.shape[1]) if j != i]
        ai = a + b[:, others] @ c[others, :]
        return ct.ss(ai, -b[:, [i]], c[[i], :], np.zeros((1, 1)))

    def loop_mimo(self, side: str) -> ct.StateSpace:
        """MIMO loop ``L`` at the plant input (3 x 3) or output (6 x 6), loops all broken there.

        Parameters
        ----------
        side : str
            ``input`` (the nozzle commands) or ``output`` (the sensed angles and rates).

        Returns
        -------
        control.StateSpace
            ``L = -H``, 3 x 3 or 6 x 6, no feedthrough.

        Raises
        ------
        ConfigError
            For another side.
        """
        if side not in ("input", "output"):
            raise ConfigError(f"side must be input or output, got {side!r}")
        a, b, c = self.broken(side)
        return ct.ss(a, -b, c, np.zeros((c.shape[0], b.shape[1])))


#: The altitude state, frozen in the margin analysis (see :func:`build_flown_loop`).
FROZEN_STATES = ("dz_E",)


def build_flown_loop(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None, *,
                     freeze_altitude: bool = True, guidance_feedback: bool = True) -> FlownLoop:
    """Assemble the flown loop of one slice from its matrices (fast path, numpy only).

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice, with its flight-computer linearization (``sl.fc``).
    law : str
        ``pid`` or ``uir``.
    g : numpy.ndarray (3, 4)
        The law's gains per loop at the slice time (``GainSchedule.at``).
    cfg : FlownLoopConfig, optional
        Hold and latency; default 5 ms hold, no latency (100 Hz flight computer).
    freeze_altitude : bool
        Freeze the atmosphere and gravity at the slice altitude (zero the coupling of
        ``dz_E`` into the other states), as the frozen-time model freezes mass and thrust.
        With it unfrozen the closed loop keeps one slow, real, unstable path mode
        (altitude -> density -> thrust and drag -> climb rate; doubling time 75-130 s),
        which no attitude or guidance loop acts on and which would make every margin
        undefined; :func:`classify_poles` reports it from the unfrozen model.
    guidance_feedback : bool
        False removes the guidance's state feedback (the reference frozen at its nominal,
        as the attitude-loop-alone view assumes), to show which modes the guidance holds.

    Returns
    -------
    FlownLoop
        The loop's matrices: plant states something reads, law states, hold states (and
        the bending filter's, if any), external inputs wind (m/s), body torque (N m) and
        reference offsets (rad).

    Raises
    ------
    ConfigError
        When the slice has no flight-computer linearization or ``g`` is not (3, 4).
    """
    _check_slice(sl)
    cfg = cfg or FlownLoopConfig()
    g = np.asarray(g, dtype=float)
    if g.shape != (3, 4):
        raise ConfigError(f"gains at a slice must have shape (3, 4), got {g.shape}")
    fc = sl.fc
    A, B, Gx, Cm_full, pnames, n = _loop_plant(sl, freeze_altitude, guidance_feedback)
    Bu, Bw, Bt = B[:, 0:3], B[:, 3:6], B[:, 6:9]
    Cm_p = Cm_full
    Em, Er, Gw = fc["err_meas"], fc["err_ref"], fc["guid_w"]
    keep = _read_states(A, Gx, Cm_p, n)
    A = A[np.ix_(keep, keep)]
    Bu, Bw, Bt = Bu[keep], Bw[keep], Bt[keep]
    Cm_p, Gx = Cm_p[:, keep], Gx[:, keep]
    n = len(keep)
    Al, Bl, Cl, Dl, lnames = _law_block_diagonal(law, g)
    parts = _LoopParts(A, Bu, Bw, Bt, Cm_p, Em, Er, Gw, Al, Bl, Cl, Dl, n, Al.shape[0])
    t_s = float(sl.data["t_s"])
    A0, Bm, Bv, Cm, Cv, Dvm, Bext, n1, n2 = _assemble_flown(parts, Gx, cfg, law, t_s)
    # the same loop without the guidance's angle feedback (the reference angles frozen), and
    # the guidance's angle outputs: the guidance break points
    g_noang = Gx.copy()
    g_noang[0:3] = 0.0
    A0r, Bmr, Bvr, Cmr, Cvr, Dvmr, _, _, _ = _assemble_flown(parts, g_noang, cfg, law, t_s)
    A_ref_rest = A0r + Bmr @ Cmr + Bvr @ (Cvr + Dvmr @ Cmr)
    C_ref = np.zeros((3, A0.shape[0]))
    C_ref[:, :n] = Gx[0:3]
    m1, m2 = n1 // 3, n2 // 3
    state_names = (*(pnames[j] for j in keep), *lnames,
                   *(f"hold_{LOOPS[k]}.direct_x{j}" for k in range(3) for j in range(m1)),
                   *(f"hold_{LOOPS[k]}.state_x{j}" for k in range(3) for j in range(m2)))
    state_names += tuple(f"bending_filter.x{j}" for j in range(A0.shape[0] - len(state_names)))
    return FlownLoop(float(sl.data["t_s"]), law, A0, Bm, Bv, Cm, Cv, Dvm, Bext,
                     (*WIND_INPUTS, *TORQUE_INPUTS, *REF_OFFSETS), tuple(state_names), n,
                     data={"mach": sl.data.get("mach"), "dynamic_pressure_Pa": sl.data.get("dynamic_pressure_Pa"),
                           "delay_s": cfg.delay_s, "state_path_delay_s": cfg.state_path_delay_s(law)},
                     A_ref_rest=A_ref_rest, C_ref=C_ref)


def _loop_plant(sl: Any, freeze_altitude: bool,
                guidance_feedback: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str], int]:
    """The plant of :func:`build_flown_loop`: ``(A, B, Gx, Cm, state names, n)`` with the
    guidance's own states appended, its feedback removed unless ``guidance_feedback`` and
    the altitude frozen if ``freeze_altitude``."""
    A, B = np.array(sl.A, dtype=float), np.asarray(sl.B)
    n = A.shape[0]
    Gx = np.array(sl.fc["guid_x"], dtype=float)
    if Gx.shape[1] < n:  # the structural states (issue 17): the guidance reads the rigid ones only
        Gx = np.hstack([Gx, np.zeros((Gx.shape[0], n - Gx.shape[1]))])
    Cm_full = np.asarray(sl.C)[0:6, :]  # psi, theta, phi, p, q, r (as the IMU senses them)
    pnames = list(getattr(sl, "state_names", LIN_STATES))
    gs = np.asarray(sl.fc.get("guid_s", np.zeros((6, 0))), dtype=float)
    if gs.size and np.any(gs != 0):
        # the guidance's own states join the plant's: the cross-range integral, d/dt = dx_E
        k = gs.shape[1]
        A2 = np.zeros((n + k, n + k))
        A2[:n, :n] = A
        A2[n, LIN_STATES.index("dx_E")] = 1.0
        A, B = A2, np.vstack([B, np.zeros((k, B.shape[1]))])
        Gx = np.hstack([Gx, gs])
        Cm_full = np.hstack([Cm_full, np.zeros((6, k))])
        pnames += list(GUIDANCE_STATES)
        n += k
    if not guidance_feedback:
        Gx[:] = 0.0
    if freeze_altitude:
        for s_name in FROZEN_STATES:
            j = LIN_STATES.index(s_name)
            A[:, j] = 0.0
            Gx[:, j] = 0.0
    return A, B, Gx, Cm_full, pnames, n


def _read_states(A: np.ndarray, Gx: np.ndarray, Cm_p: np.ndarray, n: int) -> list[int]:
    """The plant states of :func:`build_flown_loop` that something reads."""
    # drop the plant states nothing reads (downrange position, frozen altitude): pure
    # integrators on the imaginary axis that no break point can excite or see; repeated
    # until every kept state is read by a kept state, the guidance or the sensors (a
    # velocity whose only reader was a dropped position is dropped too, e.g. in vacuum
    # once the terminal guidance has frozen its correction)
    keep = list(range(n))
    while True:
        new_keep = [j for j in keep if np.any(A[keep, j] != 0) or np.any(Gx[:, j] != 0) or np.any(Cm_p[:, j] != 0)]
        if len(new_keep) == len(keep):
            break
        keep = new_keep
    return keep


def _law_block_diagonal(law: str, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The laws of the three channels, block diagonal, inputs the six errors:
    ``(Al, Bl, Cl, Dl, state names)``."""
    blocks = [law_matrices(law, g[k]) for k in range(3)]
    nl = sum(b[0].shape[0] for b in blocks)
    Al = np.zeros((nl, nl))
    Bl = np.zeros((nl, 6))
    Cl = np.zeros((3, nl))
    Dl = np.zeros((3, 6))
    lnames: list[str] = []
    o = 0
    for k, (a, b, c, d, names) in enumerate(blocks):
        m = a.shape[0]
        Al[o:o + m, o:o + m] = a
        Bl[o:o + m, [k, 3 + k]] = b
        Cl[k, o:o + m] = c[0]
        Dl[k, [k, 3 + k]] = d[0]
        lnames += [f"law_{LOOPS[k]}.{nm}" for nm in names]
        o += m
    return Al, Bl, Cl, Dl, lnames


@dataclass(frozen=True)
class _LoopParts:
    """The blocks :func:`build_flown_loop` assembles: the kept plant states (``A``, the
    nozzle, wind and torque inputs, the sensed outputs), the flight computer's error maps
    (``Em``, ``Er``, ``Gw``: :attr:`launchctl.linear.linearize.LinearSlice.fc`) and the laws."""

    A: np.ndarray
    Bu: np.ndarray
    Bw: np.ndarray
    Bt: np.ndarray
    Cm_p: np.ndarray
    Em: np.ndarray
    Er: np.ndarray
    Gw: np.ndarray
    Al: np.ndarray
    Bl: np.ndarray
    Cl: np.ndarray
    Dl: np.ndarray
    n: int
    nl: int


def _assemble_flown(p: _LoopParts, Gx: np.ndarray, cfg: FlownLoopConfig, law: str,
                    t_s: float) -> tuple[Any, ...]:
    """The flown loop's matrices with the guidance feedback ``Gx``: ``(A0, Bm, Bv, Cm, Cv,
    Dvm, Bext, n1, n2)`` (``n1``, ``n2``: the two holds' state counts)."""
    A, Bu, Bw, Bt, Cm_p, Em, Er, Gw = p.A, p.Bu, p.Bw, p.Bt, p.Cm_p, p.Em, p.Er, p.Gw
    Al, Bl, Cl, Dl, n, nl = p.Al, p.Bl, p.Cl, p.Dl, p.n, p.nl
    S = np.diag([CMD_SIGN[lp] for lp in LOOPS])
    # two holds per channel: the law's direct (proportional) path and the path through
    # its states (see FlownLoopConfig.state_path_delay_s)
    d1 = _kron_delay(cfg, cfg.delay_s)
    d2 = _kron_delay(cfg, cfg.state_path_delay_s(law))
    (Ad1, Bd1, Cd1, Dd1), (Ad2, Bd2, Cd2, Dd2) = d1, d2
    n1, n2 = Ad1.shape[0], Ad2.shape[0]
    N = n + nl + n1 + n2
    iL, iD1, iD2 = slice(n, n + nl), slice(n + nl, n + nl + n1), slice(n + nl + n1, N)
    A0 = np.zeros((N, N))
    A0[:n, :n] = A
    A0[iL, :n] = Bl @ Er @ Gx
    A0[iL, iL] = Al
    A0[iD1, :n] = Bd1 @ S @ Dl @ Er @ Gx
    A0[iD1, iD1] = Ad1
    A0[iD2, iL] = Bd2 @ S @ Cl
    A0[iD2, iD2] = Ad2
    Bm = np.zeros((N, 6))
    Bm[iL] = Bl @ Em
    Bm[iD1] = Bd1 @ S @ Dl @ Em
    Bv = np.zeros((N, 3))
    Bv[:n] = Bu
    Cm = np.zeros((6, N))
    Cm[:, :n] = Cm_p
    Cv = np.zeros((3, N))
    Cv[:, :n] = Dd1 @ S @ Dl @ Er @ Gx
    Cv[:, iL] = Dd2 @ S @ Cl
    Cv[:, iD1] = Cd1
    Cv[:, iD2] = Cd2
    Dvm = Dd1 @ S @ Dl @ Em
    # external inputs: wind (3), body torque (3), reference angle offsets (3)
    E_ext = np.hstack([Er @ Gw, np.zeros((6, 3)), Er[:, 0:3]])  # their effect on the errors
    Bext = np.zeros((N, 9))
    Bext[:n, 0:3] = Bw
    Bext[:n, 3:6] = Bt
    Dext = Dd1 @ S @ Dl @ E_ext  # the externals' direct path to the commands
    Bext[iL] = Bl @ E_ext
    Bext[iD1] = Bd1 @ S @ Dl @ E_ext
    if cfg.bending_filter is not None:
        A0, Bm, Bv, Cm, Bext, Cv, Dvm, Dext = _with_bending_filter(cfg.bending_filter, t_s, A0, Bm, Bv, Cm, Bext,
                                                                   Cv, Dvm, Dext)
    Bext[:n] += Bu @ Dext
    return A0, Bm, Bv, Cm, Cv, Dvm, Bext, n1, n2


def _with_bending_filter(bf: Any, t_s: float, A0: np.ndarray, Bm: np.ndarray, Bv: np.ndarray, Cm: np.ndarray,
                         Bext: np.ndarray, Cv: np.ndarray, Dvm: np.ndarray,
                         Dext: np.ndarray) -> tuple[np.ndarray, ...]:
    """The loop of :func:`_assemble_flown` with the bending filters ``bf`` on the held
    commands u (``X_f' = Af X_f + Bf u``, ``v = Cf X_f + Df u``): ``(A0, Bm, Bv, Cm, Bext,
    Cv, Dvm, Dext)``."""
    Af, Bf, Cf, Df = bf.matrices(t_s)
    N = A0.shape[0]
    nf = Af.shape[0]
    A1 = np.zeros((N + nf, N + nf))
    A1[:N, :N] = A0
    A1[N:, :N] = Bf @ Cv
    A1[N:, N:] = Af
    Bm = np.vstack([Bm, Bf @ Dvm])
    Bv = np.vstack([Bv, np.zeros((nf, 3))])
    Cm = np.hstack([Cm, np.zeros((6, nf))])
    Bext = np.vstack([Bext, Bf @ Dext])
    Cv, Dvm, Dext = np.hstack([Df @ Cv, Cf]), Df @ Dvm, Df @ Dext
    return A1, Bm, Bv, Cm, Bext, Cv, Dvm, Dext


def _kron_delay(cfg: FlownLoopConfig, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Three identical SISO delays (one per channel) as block-diagonal matrices."""
    ad, bd, cd, dd = delay_matrices(cfg, tau)
    m = ad.shape[0]
    if m == 0:
        return np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), np.eye(3) * float(dd[0, 0])
    return np.kron(np.eye(3), ad), np.kron(np.eye(3), bd), np.kron(np.eye(3), cd), np.eye(3) * float(dd[0, 0])


# ------------------------------------------------------------------ named interconnect
def flown_interconnect(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None,
                       *, name: str | None = None) -> ct.InterconnectedSystem:
    """The flown loop of one slice as a python-control ``interconnect`` of named blocks.

    Blocks and signals are those of the module docstring. External inputs: the wind
    ``wind_x_E, wind_y_E, wind_z_E`` (m/s), the body torque ``torque_x_B .. torque_z_B``
    (N m) and the reference offsets ``psi_ref_offset, theta_ref_offset, phi_ref_offset``
    (rad). Outputs: the sensed attitude and rates, the errors, the flight computer's
    commands before the hold (``xi_fc``, ``zeta_fc``, ``zeta_diff_fc``), the nozzle commands, the guidance reference and the plant's other outputs (``alpha``,
    ``a_x_B``, ``a_y_B``, ``airspeed``). Any transfer function can be pulled out by name,
    e.g. ``sys["theta_meas", "torque_y_B"]``; to break a loop, rebuild with
    :func:`build_flown_loop` and :meth:`FlownLoop.loop`.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice, with its flight-computer linearization (``sl.fc``).
    law : str
        A registered law (``pid``, ``uir``, ...).
    g : numpy.ndarray (3, P)
        The law's gains per loop at the slice time (``GainSchedule.at``).
    cfg : FlownLoopConfig, optional
        Hold, latency and bending filter; default 5 ms hold, no latency.
    name : str, optional
        Name of the system (default ``flown_<law>_t<time>``).

    Returns
    -------
    control.InterconnectedSystem
        The closed flown loop, inputs and outputs as above. Unlike
        :func:`build_flown_loop`, the altitude is not frozen and no state is dropped.
    """
    _check_slice(sl)
    cfg = cfg or FlownLoopConfig()
    g = np.asarray(g, dtype=float)
    fc = sl.fc
    t = float(sl.data["t_s"])
    names = list(getattr(sl, "state_names", LIN_STATES))
    plant_out = [*LIN_OUTPUTS, *(f"nav_{s}" for s in LIN_STATES)]
    # the navigation outputs: the rigid states (the guidance reads no structural state)
    C = np.vstack([np.asarray(sl.C), np.eye(len(LIN_STATES), len(names))])
    D = np.vstack([np.asarray(sl.D), np.zeros((len(LIN_STATES), len(LIN_INPUTS)))])
    plant = ct.ss(sl.A, sl.B, C, D, states=names, inputs=list(LIN_INPUTS), outputs=plant_out,
                  name="plant")
    guid_in = [*(f"nav_{s}" for s in LIN_STATES), *WIND_INPUTS, *REF_OFFSETS]
    Dg = np.hstack([fc["guid_x"], fc["guid_w"], np.vstack([np.eye(3), np.zeros((3, 3))])])
    gs = np.asarray(fc.get("guid_s", np.zeros((6, 0))), dtype=float)
    if gs.size and np.any(gs != 0):
        # the guidance's own state: the cross-range integral, d/dt = nav_dx_E
        Bg = np.zeros((gs.shape[1], len(guid_in)))
        Bg[0, 0] = 1.0
        guidance = ct.ss(np.zeros((gs.shape[1], gs.shape[1])), Bg, gs, Dg, inputs=guid_in,
                         outputs=list(REF_NAMES), states=list(GUIDANCE_STATES), name="guidance")
    else:
        guidance = ct.ss(np.zeros((0, 0)), np.zeros((0, len(guid_in))), np.zeros((6, 0)), Dg,
                         inputs=guid_in, outputs=list(REF_NAMES), name="guidance")
    sensors = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((6, 0)), np.eye(6),
                    inputs=list(LIN_OUTPUTS[0:6]), outputs=list(MEAS_NAMES), name="sensors")
    error = ct.ss(np.zeros((0, 0)), np.zeros((0, 12)), np.zeros((6, 0)), np.hstack([fc["err_meas"], fc["err_ref"]]),
                  inputs=[*MEAS_NAMES, *REF_NAMES], outputs=list(ERR_NAMES), name="error")
    laws = []
    for k, lp in enumerate(LOOPS):
        a, b, c, d, sn = law_matrices(law, g[k])
        # two outputs: the direct (proportional) part and the part through the law's states
        laws.append(ct.ss(a, b, np.vstack([np.zeros_like(c), c]), np.vstack([d, np.zeros_like(d)]), states=sn,
                          inputs=[f"e_{lp}", f"de_{lp}"], outputs=[f"{U_NAMES[k]}_direct", f"{U_NAMES[k]}_state"],
                          name=f"law_{lp}"))
    S = np.diag([CMD_SIGN[lp] for lp in LOOPS])
    u_in = [f"{u}_{part}" for u in U_NAMES for part in ("direct", "state")]
    fc_parts = [f"{c}_{part}" for c in FC_CMDS for part in ("direct", "state")]
    Dw = np.zeros((9, 6))
    for k in range(3):
        Dw[k, 2 * k] = Dw[k, 2 * k + 1] = S[k, k]          # the command the flight computer computes
        Dw[3 + 2 * k, 2 * k] = Dw[4 + 2 * k, 2 * k + 1] = S[k, k]
    wiring = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((9, 0)), Dw, inputs=u_in,
                   outputs=[*FC_CMDS, *fc_parts], name="wiring")
    blocks_hold = []
    for part, tau in (("direct", cfg.delay_s), ("state", cfg.state_path_delay_s(law))):
        ad, bd, cd, dd = _kron_delay(cfg, tau)
        m = ad.shape[0] // 3
        blocks_hold.append(ct.ss(ad, bd, cd, dd, states=[f"{part}_{lp}.x{j}" for lp in LOOPS for j in range(m)],
                                 inputs=[f"{c}_{part}" for c in FC_CMDS],
                                 outputs=[f"{c}_{part}_held" for c in NOZZLE_CMDS], name=f"hold_{part}"))
    bf = cfg.bending_filter
    held = [f"{c}_unfiltered" for c in NOZZLE_CMDS] if bf is not None else list(NOZZLE_CMDS)
    summing = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((3, 0)), np.hstack([np.eye(3), np.eye(3)]),
                    inputs=[*(f"{c}_direct_held" for c in NOZZLE_CMDS), *(f"{c}_state_held" for c in NOZZLE_CMDS)],
                    outputs=held, name="hold")
    extra = []
    if bf is not None:  # the bending filters on the held commands (issue 17)
        Af, Bf, Cf, Df = bf.matrices(t)
        extra.append(ct.ss(Af, Bf, Cf, Df, inputs=held, outputs=list(NOZZLE_CMDS),
                           states=[f"x{j}" for j in range(Af.shape[0])], name="bending_filter"))
    ext = [*WIND_INPUTS, *TORQUE_INPUTS, *REF_OFFSETS]
    outs = [*MEAS_NAMES, *ERR_NAMES, *FC_CMDS, *NOZZLE_CMDS, *REF_NAMES, *LIN_OUTPUTS[6:]]
    return ct.interconnect([plant, guidance, sensors, error, *laws, wiring, *blocks_hold, summing, *extra], inputs=ext,
                           outputs=outs,
                           name=name or f"flown_{law}_t{t:.2f}".replace(".", "_"), check_unused=False)


# ----------------------------------------------------------------------------- margins
@dataclass
class FlownSliceMargins:
    """Margins of one slice's flown loop for one law.

    ``siso[point]`` are the loop-at-a-time margins at each break point with every other
    loop closed; ``mimo_input`` / ``mimo_output`` the simultaneous disk margins at the plant
    input (3 loops) and output (6 loops); ``poles`` the closed-loop eigenvalues of the
    whole system with their classification.
    """

    t_s: float
    law: str
    siso: dict[str, LoopMargins]
    mimo_input: MimoDiskMargin | None
    mimo_output: MimoDiskMargin | None
    poles: np.ndarray
    pole_info: dict[str, Any]
    verified: dict[str, dict[str, bool]] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)


def classify_poles(fl: FlownLoop, *, slow_rad_s: float = 0.1) -> dict[str, Any]:
    """Closed-loop eigenvalues of the whole system, with the unstable ones explained.

    Each unstable eigenvalue is attributed to the states that dominate its eigenvector
    (largest share of the right eigenvector, normalized per unit of each state). The
    *path* (translational) modes are slower than ``slow_rad_s``; the guidance holds such
    a mode when it is stable with the guidance and unstable with the guidance's feedback
    removed (the frozen reference), and "does not hold" it when it stays unstable.

    Parameters
    ----------
    fl : FlownLoop
        The flown loop of one slice (:func:`build_flown_loop`).
    slow_rad_s : float, optional
        Modulus below which an unstable eigenvalue is a path mode, rad/s (default 0.1).

    Returns
    -------
    dict
        ``n`` (number of eigenvalues), ``max_real_rad_s``, ``unstable`` (per unstable
        eigenvalue: ``real_rad_s``, ``imag_rad_s``, ``time_to_double_s``, the three
        ``dominant_states``, ``path_mode``), ``n_unstable`` and ``neutral`` (eigenvalues
        of modulus below 1e-6 rad/s with their dominant states).
    """
    a = fl.a_closed
    ev, vec = np.linalg.eig(a)
    unstable = []
    for i in np.nonzero(ev.real > 1e-9 * max(1.0, float(np.max(np.abs(ev)))))[0]:
        v = np.abs(vec[:, i])
        v = v / (v.max() or 1.0)
        dom = [fl.state_names[j] for j in np.argsort(-v)[:3]]
        unstable.append({"real_rad_s": float(ev[i].real), "imag_rad_s": float(ev[i].imag),
                         "time_to_double_s": float(math.log(2) / ev[i].real), "dominant_states": dom,
                         "path_mode": bool(abs(ev[i]) < slow_rad_s)})
    neutral = []
    for i in np.nonzero(np.abs(ev) < 1e-6)[0]:
        v = np.abs(vec[:, i])
        v = v / (v.max() or 1.0)
        neutral.append({"real_rad_s": float(ev[i].real), "imag_rad_s": float(ev[i].imag),
                        "dominant_states": [fl.state_names[j] for j in np.argsort(-v)[:3]]})
    return {"n": int(ev.size), "max_real_rad_s": float(ev.real.max()), "unstable": unstable,
            "n_unstable": len(unstable), "neutral": neutral}


def flown_slice_margins(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None, *,
                        points: tuple[str, ...] | None = None, mimo: bool = True,
                        omega: np.ndarray | None = None, nyquist: bool = False,
                        mode_study: bool = True,
                        precomputed: dict[str, tuple[LoopMargins, dict[str, bool]]] | None = None) -> FlownSliceMargins:
    """Every margin of the flown loop of one slice (see :class:`FlownSliceMargins`).

    The margins are checked against closed-loop eigenvalues (:func:`verify_margins`);
    ``nyquist=True`` also counts the Nyquist encirclements (informative: chains of
    integrators in vacuum and out of plane make the count fragile, and it costs about
    half of the time). ``mode_study`` adds the eigenvalues with the altitude free and with
    the guidance's feedback removed (``pole_info["unfrozen"]``, ``"unstable_without_guidance"``,
    ``"neutral_without_guidance"``, ``"n_held_by_guidance"``). ``precomputed`` maps break
    points to their ``(LoopMargins, verified)`` already computed on this very loop (the
    guidance search's, see :func:`launchctl.design.system.design_flight_control`): those
    points are taken as given (only with the default grid and ``nyquist=False``).

    Parameters
    ----------
    sl, law
        As in :func:`flown_interconnect`.
    g : numpy.ndarray (3, 4)
        The law's gains per loop at the slice time (``GainSchedule.at``).
    cfg : FlownLoopConfig, optional
        Hold, latency and bending filter; default 5 ms hold, no latency.
    points : tuple of str, optional
        Break points to analyse (default every one of :data:`BREAK_POINTS`; the guidance
        points of :data:`GUIDANCE_POINTS` only when named).
    mimo : bool, optional
        Also the simultaneous disk margins at the plant input and output (default True).
    omega : numpy.ndarray, optional
        Frequency grid, rad/s (default :data:`FLOWN_OMEGA`).
    nyquist : bool, optional
        Also count the Nyquist encirclements (default False).
    mode_study : bool, optional
        Add the eigenvalues with the altitude free and without the guidance's feedback
        (default True).
    precomputed : dict, optional
        Break point to ``(LoopMargins, verified)`` already computed on this loop.

    Returns
    -------
    FlownSliceMargins
        Per break point the margins and their eigenvalue check, the MIMO disk margins
        (None without ``mimo``), the closed-loop eigenvalues and their classification.

    Raises
    ------
    ConfigError
        For an unknown break point, or ``precomputed`` with ``omega`` or ``nyquist``.
    """
    if precomputed and (omega is not None or nyquist):
        raise ConfigError("precomputed margins hold only for the default grid without the Nyquist count")
    fl = build_flown_loop(sl, law, g, cfg)
    pts = tuple(BREAK_POINTS) if points is None else points
    for p in pts:
        if p not in ALL_POINTS:
            raise ConfigError(f"unknown break point {p!r} (known: {', '.join(ALL_POINTS)})")
    w = FLOWN_OMEGA if omega is None else omega
    siso: dict[str, LoopMargins] = {}
    verified: dict[str, dict[str, bool]] = {}
    for p in pts:
        if precomputed and p in precomputed:
            siso[p], verified[p] = precomputed[p]
            continue
        L = prepare_loop(fl.loop(p))
        siso[p] = loop_margins(L, w, nyquist=nyquist)
        verified[p] = verify_margins(L, siso[p])
    mi = mo = None
    if mimo:
        mi = multiloop_disk_margin(prepare_loop(fl.loop_mimo("input")))
        mo = multiloop_disk_margin(prepare_loop(fl.loop_mimo("output")))
    info = classify_poles(fl)
    if mode_study:
        _mode_study(info, sl, law, g, cfg)
    return FlownSliceMargins(fl.t_s, law, siso, mi, mo, np.linalg.eigvals(fl.a_closed), info, verified,
                             dict(fl.data))


def _mode_study(info: dict[str, Any], sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None) -> None:
    info["unfrozen"] = classify_poles(build_flown_loop(sl, law, g, cfg, freeze_altitude=False))
    # the modes the guidance holds: unstable with the reference frozen, stable with it
    open_ref = classify_poles(build_flown_loop(sl, law, g, cfg, guidance_feedback=False))
    info["unstable_without_guidance"] = open_ref["unstable"]
    info["neutral_without_guidance"] = open_ref["neutral"]
    # held by the guidance: how many modes are unstable or drifting (pole at 0) with the
    # reference frozen at its nominal but not with the guidance's feedback
    info["n_held_by_guidance"] = max(0, len(open_ref["unstable"]) + len(open_ref["neutral"])
                                     - info["n_unstable"] - len(info["neutral"]))


def _stable(a: np.ndarray) -> bool:
    if a.size == 0:
        return True
    ev = np.linalg.eigvals(a)
    return bool(np.all(ev.real < -1e-10 * max(1.0, float(np.max(np.abs(ev))))))


def _pade_ss(tau: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Controllable canonical form of the Pade approximation of ``exp(-s tau)`` (numpy only)."""
    num, den = ct.pade(tau, order)
    num = np.asarray(num, dtype=float) / den[0]
    den = np.asarray(den, dtype=float) / den[0]
    n = den.size - 1
    num = np.concatenate((np.zeros(n + 1 - num.size), num))
    d = float(num[0])
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    c = num[1:] - d * den[1:]
    return a, b, c, d


def verify_margins(L: ct.StateSpace, m: LoopMargins, *, rel: float = 0.02) -> dict[str, bool]:
    """Check the gain and delay margins of ``m`` against closed-loop eigenvalues.

    Independent of the frequency-domain crossing search: each margin boundary must be a
    stability boundary, with the closed loop stable ``rel`` inside it and unstable
    ``rel`` outside it (gains ``k_lo (1 +- rel)``, ``k_hi (1 -+ rel)``; the delay margin with a
    6th-order Pade delay of ``(1 -+ rel)`` times it). A margin that does not exist (no
    lower boundary, infinite margin) is checked as stable at 1e-3 / 1e3 times the gain or
    at 10 s of delay. This replaces the Nyquist encirclement count as the consistency
    check of the flown loops, where chains of integrators (vacuum, cross-range) split
    numerically around the origin and make the count fragile.

    Parameters
    ----------
    L : control.StateSpace
        The SISO loop the margins were computed on (strictly proper: its ``D`` is not used).
    m : LoopMargins
        Its margins (:func:`launchctl.design.margins.loop_margins`).
    rel : float, optional
        Relative distance from each boundary at which stability is tested (default 0.02).

    Returns
    -------
    dict of str to bool
        ``gain_margin_lower``, ``gain_margin_upper`` and ``delay_margin``: whether each
        boundary checks out; all False when the nominal closed loop is unstable.
    """
    if not m.closed_loop_stable:
        return {"gain_margin_lower": False, "gain_margin_upper": False, "delay_margin": False}
    A, B, C = (np.asarray(M, dtype=float) for M in (L.A, L.B, L.C))

    def st(k: float) -> bool:
        return _stable(A - k * B @ C)

    out = {}
    klo = m.gain_margin_lower
    # a lower boundary below 1e-6 is the open loop's own neutral limit: no lower margin
    out["gain_margin_lower"] = (st(klo * (1 + rel)) and not st(klo * (1 - rel))) if klo > 1e-6 else st(1e-3)
    khi = m.gain_margin_upper
    out["gain_margin_upper"] = (st(khi * (1 - rel)) and not st(khi * (1 + rel))) if math.isfinite(khi) else st(1e3)

    def st_delay(tau: float) -> bool:
        ad, bd, cd, dd = _pade_ss(tau, 6)
        # u = -(delayed y): x' = A x - B (Cd xd + Dd C x), xd' = Ad xd + Bd C x
        acl = np.block([[A - dd * (B @ C), -B @ cd[None, :]], [np.outer(bd, C[0]), ad]])
        return _stable(acl)

    dm = m.delay_margin_s
    out["delay_margin"] = (st_delay(dm * (1 - rel)) and not st_delay(dm * (1 + rel))) if math.isfinite(dm) \
        else st_delay(10.0)
    return out


#: Grid of the MIMO disk margins (rad/s): structured singular values are costly per point.
MIMO_OMEGA = np.logspace(-2, 2.5, 100)


#: Closed-loop modes slower than this (rad/s; a time constant above 2.8 h, 40 times the
#: burn) that the break point cannot move are *neutral*: the speed along the path in
#: vacuum, where no loop acts on the speed and the frozen-time model has no drag.
NEUTRAL_RAD_S = 1e-4


def prepare_loop(L: ct.StateSpace) -> ct.StateSpace:
    """A loop ready for :func:`launchctl.design.margins.loop_margins`.

    1. :func:`control.minreal` (tolerance 1e-8) removes exactly cancelling modes;
    2. every remaining closed-loop mode within :data:`NEUTRAL_RAD_S` of the origin that is
       *fixed* (the same eigenvalue, to 1e-7 rad/s, for the loop gain scaled by 0.25 and
       by 4) is moved to ``-NEUTRAL_RAD_S`` by a rank-one deflation
       ``A - (lam + sigma) v w^H`` (``v``, ``w`` its right and left eigenvectors). Such a
       mode sits on the imaginary axis for every gain and would leave the margins
       undefined; the deflation changes ``L(jw)`` by at most ``|C v| |w^H B| / |jw - lam|``,
       which is below 1e-6 of ``|L|`` for these weakly coupled modes.

    Parameters
    ----------
    L : control.StateSpace
        A loop (SISO or square MIMO, negative-feedback convention).

    Returns
    -------
    control.StateSpace
        The reduced loop, its fixed neutral modes deflated (step 2 only for a loop
        without feedthrough).
    """
    L = ct.minreal(L, tol=1e-8, verbose=False)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (L.A, L.B, L.C, L.D))
    if A.shape[0] == 0 or np.any(D != 0):
        return L
    acl = A - B @ C
    ev, V = np.linalg.eig(acl)
    slow = [i for i in range(ev.size) if abs(ev[i]) < NEUTRAL_RAD_S and ev[i].real > -NEUTRAL_RAD_S]
    if not slow:
        return L
    e_lo = np.linalg.eigvals(A - 0.25 * B @ C)
    e_hi = np.linalg.eigvals(A - 4.0 * B @ C)
    W = np.linalg.inv(V)
    changed = False
    for i in slow:
        lam = ev[i]
        if abs(lam.imag) > 1e-12:
            continue
        if np.min(np.abs(e_lo - lam)) > 1e-7 or np.min(np.abs(e_hi - lam)) > 1e-7:
            continue
        v = V[:, i].real
        w = W[i, :].real
        A = A - (lam.real + NEUTRAL_RAD_S) * np.outer(v, w) / float(w @ v)
        changed = True
    if not changed:
        return L
    return ct.ss(A, B, C, D)


def _osborne_mu(M: np.ndarray, iters: int = 3, d0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Upper bound of the structured singular value (diagonal complex blocks) per frequency.

    ``M`` is (n_w, n, n). ``mu <= min_D sigma_max(D M D^-1)``; the diagonal scaling ``D`` is
    Osborne's (balancing the row and column norms of ``|M|``, which minimizes the
    Frobenius norm of ``D M D^-1``), followed by ``sigma_max``. The bound is never below
    ``mu`` (so the margin it gives is never optimistic) and equals it for ``n <= 3`` up to
    the gap between the Frobenius-optimal and the 2-norm-optimal scaling.
    """
    a = np.abs(M)
    n = a.shape[1]
    d = np.ones(a.shape[:2]) if d0 is None else np.broadcast_to(d0, a.shape[:2]).copy()
    for _ in range(iters):
        for i in range(n):
            # scaled entries |M_ij| d_j / d_i: row i scales as 1/d_i, column i as d_i
            r = np.sqrt(np.maximum(np.sum((a[:, i, :] * d / d[:, [i]]) ** 2, axis=1) - a[:, i, i] ** 2, 0.0))
            c = np.sqrt(np.maximum(np.sum((a[:, :, i] * d[:, [i]] / d) ** 2, axis=1) - a[:, i, i] ** 2, 0.0))
            ok = (r > 1e-300) & (c > 1e-300)
            d[ok, i] *= np.sqrt(r[ok] / c[ok])
        # keep the scaling finite: loops that do not couple at all would drive it apart
        d /= d.max(axis=1, keepdims=True)
        np.clip(d, 1e-8, 1.0, out=d)
    Ms = M * d[:, None, :] / d[:, :, None]
    with np.errstate(all="ignore"):
        sd = np.linalg.svd(Ms, compute_uv=False)[:, 0]
        s1 = np.linalg.svd(M, compute_uv=False)[:, 0]
    return np.minimum(np.where(np.isfinite(sd), sd, np.inf), s1), d


def multiloop_disk_margin(L: ct.StateSpace, omega: np.ndarray | None = None) -> MimoDiskMargin:
    """Simultaneous (multiloop, balanced) disk margin of a square MIMO loop, fast.

    ``alpha = 1 / max_w mu(S(jw) - I/2)`` with ``S = (I + L)^-1`` and ``mu`` for independent
    complex perturbations in every loop, bounded above by :func:`_osborne_mu` (so
    ``alpha`` is a guaranteed lower bound); the grid maximum is refined by two zooms of 25
    points between its neighbours. ``alpha_unstructured`` is ``1 / max sigma_max(S - I/2)``
    (a full coupled perturbation). The tests compare it with python-control's
    :func:`control.disk_margins` (slycot ``ab13md``), which is exact for up to three loops
    but costs about 0.3 s per frequency for six loops.

    Parameters
    ----------
    L : control.StateSpace
        Square MIMO loop (n x n), negative-feedback convention.
    omega : numpy.ndarray, optional
        Frequency grid, rad/s (default :data:`MIMO_OMEGA`), refined around lightly damped
        closed-loop modes.

    Returns
    -------
    MimoDiskMargin
        ``alpha``, the disk's gain and phase margins, the frequency of the worst point
        (rad/s), ``alpha_unstructured`` and whether the closed loop is stable (if not,
        alpha is 0).
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in (L.A, L.B, L.C, L.D))
    n = C.shape[0]
    eye = np.eye(n)
    acl = A - B @ np.linalg.solve(eye + D, C)
    if not _stable(acl):
        lo, hi, pm = _disk_ratios(0.0)
        return MimoDiskMargin(0.0, lo, hi, pm, math.nan, 0.0, False)
    w = MIMO_OMEGA if omega is None else np.asarray(omega, dtype=float)
    # resolve lightly damped closed-loop modes (a resonance narrower than the grid step)
    cl = np.linalg.eigvals(acl)
    cl = cl[(cl.imag > 0) & (np.abs(cl.real) < 0.3 * np.abs(cl))]
    if cl.size:
        u = np.linspace(-4.0, 4.0, 9)
        extra = (cl.imag[:, None] + np.abs(cl.real)[:, None] * u[None, :]).ravel()
        w = np.unique(np.concatenate((w, extra[(extra > w[0]) & (extra < w[-1])])))
    ev, V = np.linalg.eig(A)
    use_modal = np.linalg.cond(V) < 1e10
    if use_modal:
        Vi = np.linalg.solve(V, B)
        CV = C @ V

    def resp(ws: np.ndarray) -> np.ndarray:
        if use_modal:
            g = 1.0 / (1j * ws[:, None] - ev[None, :])
            return np.einsum("ik,wk,kj->wij", CV, g, Vi) + D[None]
        s = 1j * ws[:, None, None] * np.eye(A.shape[0])[None] - A[None]
        return C[None] @ np.linalg.solve(s, np.broadcast_to(B, (ws.size, *B.shape))) + D[None]

    def mu_of(ws: np.ndarray, d0: np.ndarray | None = None, iters: int = 10) -> tuple[np.ndarray, np.ndarray,
                                                                                        np.ndarray]:
        Lw = resp(ws)
        Mw = np.linalg.inv(eye[None] + Lw) - 0.5 * eye[None]
        mu_w, d_w = _osborne_mu(Mw, iters, d0)
        return mu_w, d_w, np.linalg.svd(Mw, compute_uv=False)[:, 0]

    mu, dsc, sv = mu_of(w)
    i = int(np.argmax(mu))
    best, w_best = float(mu[i]), float(w[i])
    a, b = math.log10(w[max(i - 1, 0)]), math.log10(w[min(i + 1, w.size - 1)])
    for _ in range(2):  # two zooms of 25 points between the neighbours of the maximum
        ws = 10.0 ** np.linspace(a, b, 25)
        m2 = mu_of(ws, dsc[i], 3)[0]
        j = int(np.argmax(m2))
        if m2[j] > best:
            best, w_best = float(m2[j]), float(ws[j])
        a, b = math.log10(ws[max(j - 1, 0)]), math.log10(ws[min(j + 1, ws.size - 1)])
    alpha = 1.0 / best if best > 0 else math.inf
    lo, hi, pm = _disk_ratios(alpha)
    return MimoDiskMargin(alpha, lo, hi, pm, w_best, float(1.0 / np.max(sv)), True)


def _disk_ratios(alpha: float) -> tuple[float, float, float]:
    half = 0.5 * alpha
    if half >= 1.0:
        return 0.0, math.inf, math.degrees(2.0 * math.atan(half))
    return (1.0 - half) / (1.0 + half), (1.0 + half) / (1.0 - half), math.degrees(2.0 * math.atan(half))


# ----------------------------------------------------------------------- along the path
#: Margins reported per break point (attribute of LoopMargins, unit).
FLOWN_KEYS = (
    ("gain_margin_lower_dB", "dB"), ("gain_margin_upper_dB", "dB"), ("phase_margin_deg", "deg"),
    ("delay_margin_s", "s"), ("disk_margin_alpha", "-"), ("crossover_rad_s", "rad/s"),
)


def _num(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class FlownAnalysis:
    """Flown-loop margins of one gain schedule at every slice and break point.

    Attributes
    ----------
    law : str
    slices : list of FlownSliceMargins
    requirements : MarginRequirements
    config : FlownLoopConfig
    """

    law: str
    slices: list[FlownSliceMargins]
    requirements: Any
    config: FlownLoopConfig
    path_meta: dict[str, Any] = field(default_factory=dict)

    @property
    def t_s(self) -> np.ndarray:
        return np.array([s.t_s for s in self.slices])

    @property
    def points(self) -> tuple[str, ...]:
        return tuple(self.slices[0].siso) if self.slices else ()

    def check(self, i: int, point: str) -> dict[str, bool]:
        """Pass/fail of each requirement at slice ``i`` and break point ``point``.

        The requirement set of :class:`~launchctl.design.requirements.MarginRequirements`;
        the consistency check is ``margins_verified`` (:func:`verify_margins`, eigenvalues)
        instead of the Nyquist count.

        Parameters
        ----------
        i : int
            Slice index in :attr:`slices`.
        point : str
            An analysed break point (:attr:`points`).

        Returns
        -------
        dict of str to bool
            ``closed_loop_stable``, ``gain_margin_lower``, ``gain_margin_upper``,
            ``phase_margin``, ``delay_margin``, ``disk_margin`` and ``margins_verified``.
        """
        s = self.slices[i]
        c = self.requirements.check(s.siso[point])
        c.pop("nyquist_consistent", None)
        c["margins_verified"] = bool(all(s.verified[point].values()))
        return c

    @property
    def all_pass(self) -> bool:
        return all(all(self.check(i, p).values()) for i in range(len(self.slices)) for p in self.points)

    def failures(self) -> list[dict[str, Any]]:
        """Every (slice, break point) that misses a requirement.

        Returns
        -------
        list of dict
            ``t_s`` (s), ``point`` and ``failed`` (the names of the failed checks of
            :meth:`check`), in slice then break-point order; empty when all pass.
        """
        out = []
        for i, s in enumerate(self.slices):
            for p in self.points:
                bad = [k for k, v in self.check(i, p).items() if not v]
                if bad:
                    out.append({"t_s": s.t_s, "point": p, "failed": bad})
        return out

    def worst(self) -> dict[str, dict[str, Any]]:
        """Per break point, the worst value of each margin over the flight and where.

        Returns
        -------
        dict
            ``worst[point][margin]`` for the first five :data:`FLOWN_KEYS` (gain margins,
            phase, delay, disk alpha): ``value`` (None when not finite: an unstable loop is
            the worst), ``unit``, ``t_s`` (s), ``mach`` and ``infinite`` (the margin is
            infinite at every slice). With MIMO margins, also ``mimo_input`` /
            ``mimo_output``: ``{"disk_margin_alpha": {value, unit, t_s, mach}}``.
        """
        out: dict[str, dict[str, Any]] = {}
        for p in self.points:
            out[p] = {}
            for k, unit in FLOWN_KEYS[:5]:
                best = None
                for s in self.slices:
                    m = s.siso[p]
                    v = float(getattr(m, k))
                    if not math.isfinite(v):
                        v = -math.inf if not m.closed_loop_stable else math.inf
                    if best is None or v < best[0]:
                        best = (v, s)
                assert best is not None
                out[p][k] = {"value": _num(best[0]), "unit": unit, "t_s": best[1].t_s,
                             "mach": _num(best[1].data.get("mach", math.nan)),
                             "infinite": bool(best[0] == math.inf)}
        for side in ("input", "output"):
            vals = [(getattr(s, f"mimo_{side}"), s) for s in self.slices if getattr(s, f"mimo_{side}") is not None]
            if vals:
                m, s = min(vals, key=lambda ms: ms[0].alpha)
                out[f"mimo_{side}"] = {"disk_margin_alpha": {"value": _num(m.alpha), "unit": "-", "t_s": s.t_s,
                                                             "mach": _num(s.data.get("mach", math.nan))}}
        return out

    def rows(self) -> list[dict[str, Any]]:
        """One row per slice and break point (JSON-ready).

        Returns
        -------
        list of dict
            ``t_s`` (s), ``point``, ``side``, ``mach``, ``dynamic_pressure_Pa``, each margin
            of :data:`FLOWN_KEYS` (None when not finite), ``closed_loop_stable``,
            ``nyquist_encirclements``, ``open_loop_unstable_poles``, ``nyquist_consistent``,
            ``verified`` (:func:`verify_margins`), ``pass`` (:meth:`check`) and ``all_pass``.
        """
        rows = []
        for i, s in enumerate(self.slices):
            for p in self.points:
                m = s.siso[p]
                row: dict[str, Any] = {"t_s": s.t_s, "point": p, "side": ALL_POINTS[p][0],
                                       "mach": _num(s.data.get("mach", math.nan)),
                                       "dynamic_pressure_Pa": _num(s.data.get("dynamic_pressure_Pa", math.nan))}
                for k, _ in FLOWN_KEYS:
                    row[k] = _num(getattr(m, k))
                row["closed_loop_stable"] = bool(m.closed_loop_stable)
                row["nyquist_encirclements"] = int(m.nyquist_encirclements)
                row["open_loop_unstable_poles"] = int(m.open_loop_unstable_poles)
                row["nyquist_consistent"] = bool(m.nyquist_consistent)
                row["verified"] = s.verified[p]
                row["pass"] = self.check(i, p)
                row["all_pass"] = all(row["pass"].values())
                rows.append(row)
        return rows

    def separation(self) -> dict[str, Any]:
        """Bandwidth separation of the guidance loops from the attitude loops, per slice.

        For each tilt channel whose guidance and nozzle break points were analysed, the
        ratio of the attitude crossover (nozzle-command loop) to the guidance crossover
        (the loop broken at the guidance's angle output, every other loop closed). The
        rule: at least :data:`BANDWIDTH_SEPARATION` at every slice (a guidance loop with no
        crossover is separated by definition).

        Returns
        -------
        dict
            ``required_ratio`` and ``channels``: per tilt channel (``x``, ``y``) analysed,
            ``guidance_point``, ``attitude_point``, ``rows`` (per slice ``t_s``,
            ``attitude_crossover_rad_s``, ``guidance_crossover_rad_s``, ``ratio`` (None when
            infinite) and ``ok``), ``worst`` (the row of smallest ratio) and ``all_ok``.
        """
        out: dict[str, Any] = {"required_ratio": BANDWIDTH_SEPARATION, "channels": {}}
        for ch, gp in CHANNEL_GUIDANCE.items():
            npnt = CHANNEL_BREAK[ch]
            if gp not in self.points or npnt not in self.points:
                continue
            rows = []
            for s in self.slices:
                wg = float(s.siso[gp].crossover_rad_s)
                wa = float(s.siso[npnt].crossover_rad_s)
                ratio = wa / wg if math.isfinite(wg) and wg > 0 else math.inf
                rows.append({"t_s": s.t_s, "attitude_crossover_rad_s": _num(wa), "guidance_crossover_rad_s": _num(wg),
                             "ratio": _num(ratio), "ok": bool(ratio >= BANDWIDTH_SEPARATION)})
            worst = min(rows, key=lambda r: math.inf if r["ratio"] is None else r["ratio"])
            out["channels"][ch] = {"guidance_point": gp, "attitude_point": npnt, "rows": rows,
                                   "worst": worst, "all_ok": all(r["ok"] for r in rows)}
        return out

    def slice_rows(self) -> list[dict[str, Any]]:
        """One row per slice: MIMO disk margins and the closed-loop eigenvalues.

        Returns
        -------
        list of dict
            ``t_s`` (s), ``mach``, ``mimo_input_alpha``, ``mimo_output_alpha`` and their
            ``_unstructured`` values (None without MIMO margins), ``poles_real``,
            ``poles_imag`` (rad/s), ``least_damped`` (:func:`least_damped`), ``unstable``,
            ``unfrozen_unstable`` (None without the mode study) and ``n_held_by_guidance``.
        """
        out = []
        for s in self.slices:
            out.append({"t_s": s.t_s, "mach": _num(s.data.get("mach", math.nan)),
                        "mimo_input_alpha": None if s.mimo_input is None else _num(s.mimo_input.alpha),
                        "mimo_output_alpha": None if s.mimo_output is None else _num(s.mimo_output.alpha),
                        "mimo_input_alpha_unstructured": None if s.mimo_input is None
                        else _num(s.mimo_input.alpha_unstructured),
                        "mimo_output_alpha_unstructured": None if s.mimo_output is None
                        else _num(s.mimo_output.alpha_unstructured),
                        "poles_real": [float(p.real) for p in s.poles],
                        "poles_imag": [float(p.imag) for p in s.poles],
                        "least_damped": least_damped(s.poles),
                        "unstable": s.pole_info["unstable"],
                        "unfrozen_unstable": s.pole_info["unfrozen"]["unstable"] if "unfrozen" in s.pole_info
                        else None,
                        "n_held_by_guidance": s.pole_info.get("n_held_by_guidance")})
        return out

    def to_dict(self) -> dict[str, Any]:
        """The whole analysis as JSON-ready data.

        Returns
        -------
        dict
            ``law``, ``all_pass``, ``requirements``, ``config`` (``hold_s``, ``latency_s``,
            ``pade_order``), ``break_points`` (point to side), ``bandwidth_separation``
            (:meth:`separation`), ``worst``, ``failures``, ``rows`` and ``slices``
            (:meth:`slice_rows`).
        """
        return {"law": self.law, "all_pass": self.all_pass, "requirements": self.requirements.to_dict(),
                "config": {"hold_s": self.config.hold_s, "latency_s": self.config.latency_s,
                           "pade_order": self.config.pade_order},
                "break_points": {p: ALL_POINTS[p][0] for p in self.points},
                "bandwidth_separation": self.separation(),
                "worst": self.worst(), "failures": self.failures(), "rows": self.rows(),
                "slices": self.slice_rows()}


def least_damped(poles: np.ndarray) -> dict[str, float] | None:
    """The oscillatory closed-loop pole of smallest damping ratio (above 0.05 rad/s).

    Parameters
    ----------
    poles : numpy.ndarray of complex
        Closed-loop eigenvalues, rad/s (only those with imaginary part above 0.05 rad/s
        are considered).

    Returns
    -------
    dict or None
        ``freq_rad_s`` (modulus), ``damping`` (``-Re/|p|``), ``real_rad_s``, ``imag_rad_s``;
        None when no pole qualifies.
    """
    p = np.asarray(poles)
    p = p[(p.imag > 0.05)]
    if p.size == 0:
        return None
    z = -p.real / np.abs(p)
    j = int(np.argmin(z))
    return {"freq_rad_s": float(abs(p[j])), "damping": float(z[j]), "real_rad_s": float(p[j].real),
            "imag_rad_s": float(p[j].imag)}


def analyse_flown(path: Any, schedule: Any, req: Any = None, cfg: FlownLoopConfig | None = None, *,
                  mimo: bool = True, points: tuple[str, ...] | None = None,
                  precomputed: dict[int, dict[str, tuple[LoopMargins, dict[str, bool]]]] | None = None) -> FlownAnalysis:
    """Flown-loop margins of ``schedule`` at every slice of ``path`` (see the module docstring).

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        Linear path with the flight-computer linearization (``lvctl linearize``).
    schedule : launchctl.flight.control.GainSchedule
        The gain schedule (taken at each slice time; its ``law`` names the law).
    req : MarginRequirements, optional
        The requirements (default :class:`~launchctl.design.requirements.MarginRequirements`).
    cfg : FlownLoopConfig, optional
        Default: 5 ms hold, no latency (the 100 Hz flight computer of the built-in
        vehicle); use :meth:`FlownLoopConfig.from_vehicle` for another vehicle.
    mimo : bool
        Also the simultaneous disk margins at the plant input and output.
    points : tuple of str, optional
        Break points (default all of :data:`BREAK_POINTS`).
    precomputed : dict, optional
        Per slice index, margins already computed on the same loops
        (:func:`flown_slice_margins`' ``precomputed``).

    Returns
    -------
    FlownAnalysis
        The margins of every slice (the mode study at :func:`mode_study_slices`), with the
        requirements, the configuration and the path's metadata.

    Raises
    ------
    ConfigError
        When the path has no slices.
    """
    from launchctl.design.requirements import MarginRequirements

    req = req or MarginRequirements()
    cfg = cfg or FlownLoopConfig()
    if not path.slices:
        raise ConfigError("the linear path has no slices")
    out = flown_slices(path, schedule, cfg, range(len(path.slices)), mimo=mimo, points=points,
                       precomputed=precomputed)
    return FlownAnalysis(schedule.law, out, req, cfg, dict(path.meta or {}))


def mode_study_slices(path: Any) -> set[int]:
    """The slices of :func:`analyse_flown`'s mode study (altitude free, guidance feedback
    removed): the operating points the report shows, liftoff, Ma 1, max q and burnout.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path.

    Returns
    -------
    set of int
        Slice indices: the first, the last, the one nearest Mach 1 and the one of largest
        dynamic pressure.
    """
    mach = np.array([s.data["mach"] for s in path.slices])
    q = np.array([s.data["dynamic_pressure_Pa"] for s in path.slices])
    return {0, len(path.slices) - 1, int(np.argmin(np.abs(mach - 1.0))), int(np.argmax(q))}


def flown_slices(path: Any, schedule: Any, cfg: FlownLoopConfig, indices: Sequence[int], *, mimo: bool = True,
                 points: tuple[str, ...] | None = None,
                 precomputed: dict[int, dict[str, tuple[LoopMargins, dict[str, bool]]]] | None = None
                 ) -> list[FlownSliceMargins]:
    """:func:`flown_slice_margins` of the slices ``indices`` of ``path`` as
    :func:`analyse_flown` computes them (its mode study included): a part of the analysis,
    for a pool of workers to share (:func:`launchctl.design.system.design_flight_control`).

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path, with the flight-computer linearization.
    schedule : launchctl.flight.control.GainSchedule
        The gain schedule (its ``law`` names the law).
    cfg : FlownLoopConfig
        Timing of the flown loop.
    indices : sequence of int
        The slices to analyse.
    mimo : bool, optional
        Also the MIMO disk margins (default True).
    points : tuple of str, optional
        Break points (default all of :data:`BREAK_POINTS`).
    precomputed : dict, optional
        Per slice index, margins already computed on the same loops.

    Returns
    -------
    list of FlownSliceMargins
        One per index, in the order of ``indices``.
    """
    study = mode_study_slices(path)
    out = []
    for i in indices:
        sl = path.slices[i]
        out.append(flown_slice_margins(sl, schedule.law, schedule.at(sl.data["t_s"]), cfg, points=points, mimo=mimo,
                                       mode_study=i in study, precomputed=(precomputed or {}).get(i)))
    return out


def slice_index(path: Any, *, t_s: float | None = None, mach: float | None = None) -> int:
    """Index of the slice nearest a flight time or a Mach number; outside the flight: ConfigError.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path.
    t_s : float, optional
        Flight time, s (within 1 s of the path's first and last slices).
    mach : float, optional
        Mach number (within the path's range).

    Returns
    -------
    int
        Index of the nearest slice.

    Raises
    ------
    ConfigError
        When not exactly one of ``t_s`` and ``mach`` is given, or it is outside the path.
    """
    ts = np.array([s.data["t_s"] for s in path.slices])
    if (t_s is None) == (mach is None):
        raise ConfigError("give exactly one of t_s and mach to pick a slice")
    if t_s is not None:
        if not (isinstance(t_s, int | float) and math.isfinite(t_s)) or t_s < ts[0] - 1.0 or t_s > ts[-1] + 1.0:
            raise ConfigError(f"slice time {t_s!r} s is outside the linear path ({ts[0]:g} to {ts[-1]:g} s)")
        return int(np.argmin(np.abs(ts - t_s)))
    ms = np.array([s.data["mach"] for s in path.slices])
    if not (isinstance(mach, int | float) and math.isfinite(mach)) or mach < ms.min() or mach > ms.max():
        raise ConfigError(f"Mach {mach!r} is outside the linear path (Mach {ms.min():.2f} to {ms.max():.2f})")
    return int(np.argmin(np.abs(ms - mach)))


# ------------------------------------------------------------------------- text and tables
_WORST_COLS = (("gain_margin_lower_dB", "GM lo dB", ".2f"), ("gain_margin_upper_dB", "GM up dB", ".1f"),
               ("phase_margin_deg", "PM deg", ".1f"), ("delay_margin_s", "DM s", ".3f"),
               ("disk_margin_alpha", "disk", ".3f"))


def worst_table(fa: FlownAnalysis) -> str:
    """The worst flown-loop margin per break point over the flight, as a text table: per
    margin its worst value (3 significant figures, more where a failing value would look
    equal to its limit; ``!`` below the requirement) and the slice time where it is.

    Parameters
    ----------
    fa : FlownAnalysis
        The analysis (its requirements give the limits).

    Returns
    -------
    str
        The table, then a line per simultaneous disk margin analysed, then a legend.
    """
    from launchctl.tables import Column, Table, pair, sig

    w = fa.worst()
    req = fa.requirements
    lim = {"gain_margin_lower_dB": req.gain_margin_min_dB, "gain_margin_upper_dB": req.gain_margin_min_dB,
           "phase_margin_deg": req.phase_margin_min_deg, "delay_margin_s": req.delay_margin_min_s,
           "disk_margin_alpha": req.disk_alpha_min}
    names = {"gain_margin_lower_dB": ("GM lower", "dB"), "gain_margin_upper_dB": ("GM upper", "dB"),
             "phase_margin_deg": ("PM", "deg"), "delay_margin_s": ("DM", "s"), "disk_margin_alpha": ("disk alpha", "")}
    keys = [k for k, _, _ in _WORST_COLS]
    cols = [Column("break point")]
    for k in keys:
        cols += [Column(*names[k], align=">"), Column("at", "s")]
    t = Table(cols, indent="  ")
    t.add_row(["(required)", *(c for k in keys for c in (f">= {sig(lim[k], trim=True)}  ", ""))])
    for p in fa.points:
        cells: list[Any] = [p]
        for k in keys:
            v = w[p][k]
            if v.get("infinite"):
                val = "inf  "
            elif v["value"] is None:
                val = "unstable !"
            else:
                val = pair(v["value"], lim[k])[0] + ("  " if v["value"] >= lim[k] else " !")
            cells += [val, v["t_s"]]
        t.add_row(cells)
    lines = [t.render()]
    for side in ("input", "output"):
        key = f"mimo_{side}"
        if key in w:
            v = w[key]["disk_margin_alpha"]
            lines.append(f"  simultaneous disk margin at the plant {side}: alpha {sig(v['value'])} at t = "
                         f"{sig(v['t_s'])} s")
    lines.append("  (!: below the requirement; at: the slice time of the worst value)")
    return "\n".join(lines)


def prediction_table(fa: FlownAnalysis, conf: Any, *, gain_tol_dB: float = 1.0,
                     delay_tol: float = 0.15) -> list[dict[str, Any]]:
    """Predicted (flown-loop, nozzle-command break) against flown (nonlinear 6DoF) margins.

    One row per confirmation row of ``fa.law``: the critical loop-gain factors below and
    above 1 and the critical extra delay, the prediction at the nearest slice, the
    difference in dB (gains) and relative (delay), and whether it is within
    ``gain_tol_dB`` and ``delay_tol``.

    Parameters
    ----------
    fa : FlownAnalysis
        The flown-loop analysis of one law (its nozzle-command break points are used).
    conf : launchctl.design.confirm.ConfirmationResult
        The nonlinear confirmation (its rows of other laws are skipped).
    gain_tol_dB : float, optional
        Largest gain difference counted as agreement, dB (default 1).
    delay_tol : float, optional
        Largest relative delay difference counted as agreement (default 0.15).

    Returns
    -------
    list of dict
        Per row: ``t_s``, ``slice_t_s`` (s), ``law``, ``channel``, ``break_point``;
        ``k_lo_predicted``, ``k_lo_flown``, ``k_lo_error_dB``, ``k_lo_ok`` and the same for
        ``k_hi``; ``d_crit_predicted_s``, ``d_crit_flown_s``, ``d_crit_error_rel``,
        ``d_crit_ok`` (None where a value is missing or not finite).
    """
    rows = []
    ts = fa.t_s
    for r in conf.rows:
        if r.law != fa.law:
            continue
        i = int(np.argmin(np.abs(ts - r.t_s)))
        m = fa.slices[i].siso.get(CHANNEL_BREAK[r.channel])
        if m is None:
            continue
        pred = {"k_lo": float(m.gain_margin_lower), "k_hi": float(m.gain_margin_upper),
                "d_crit_s": float(m.delay_margin_s)}
        flown = {"k_lo": r.k_lo, "k_hi": r.k_hi, "d_crit_s": r.d_crit_s}
        row: dict[str, Any] = {"t_s": float(r.t_s), "slice_t_s": float(ts[i]), "law": r.law, "channel": r.channel,
                               "break_point": CHANNEL_BREAK[r.channel]}
        for k in ("k_lo", "k_hi"):
            p, f = pred[k], flown[k]
            row[f"{k}_predicted"] = _num(p)
            row[f"{k}_flown"] = None if f is None else _num(f)
            ok = None
            err = None
            if f is not None and p > 0 and math.isfinite(p) and f > 0:
                err = 20.0 * math.log10(f / p)
                ok = abs(err) <= gain_tol_dB
            row[f"{k}_error_dB"] = err
            row[f"{k}_ok"] = ok
        p, f = pred["d_crit_s"], flown["d_crit_s"]
        row["d_crit_predicted_s"] = _num(p)
        row["d_crit_flown_s"] = None if f is None else _num(f)
        err = (f - p) / p if f is not None and math.isfinite(p) and p > 0 else None
        row["d_crit_error_rel"] = err
        row["d_crit_ok"] = None if err is None else abs(err) <= delay_tol
        rows.append(row)
    return rows


def prediction_text(fa: FlownAnalysis, conf: Any) -> str:
    """:func:`prediction_table` as text: the critical loop-gain factors (predicted, flown,
    difference in dB) and the critical extra delay (predicted, flown, difference in %).

    Parameters
    ----------
    fa : FlownAnalysis
        The flown-loop analysis of one law.
    conf : launchctl.design.confirm.ConfirmationResult
        The nonlinear confirmation.

    Returns
    -------
    str
        The rendered table, one line per row of :func:`prediction_table` (default tolerances).
    """
    from launchctl.tables import Column, Table, signed

    def err(v: Any, scale: float = 1.0) -> Any:
        return None if v is None else signed(scale * v)

    t = Table([Column("t", "s"), Column("law"), Column("ch"),
               Column("k_lo predicted"), Column("k_lo flown"), Column("k_lo error", "dB", align=">"),
               Column("k_hi predicted"), Column("k_hi flown"), Column("k_hi error", "dB", align=">"),
               Column("delay predicted", "s"), Column("delay flown", "s"), Column("delay error", "%", align=">")],
              indent="  ")
    for r in prediction_table(fa, conf):
        t.add_row([r["t_s"], r["law"], r["channel"],
                   r["k_lo_predicted"], r["k_lo_flown"], err(r["k_lo_error_dB"]),
                   r["k_hi_predicted"], r["k_hi_flown"], err(r["k_hi_error_dB"]),
                   r["d_crit_predicted_s"], r["d_crit_flown_s"], err(r["d_crit_error_rel"], 100.0)])
    return t.render()


# ------------------------------------------------------------- linear against nonlinear
@dataclass
class StepComparison:
    """A small step through the flown loop, linear against the nonlinear 6DoF.

    ``t_s`` (n,) time since the step, s; ``linear`` and ``nonlinear`` map each output name
    to its response (n,) (the nonlinear one is the difference between the flight with the
    step and the same flight without it); ``error_of_peak`` the largest difference over
    the window divided by the nonlinear peak, per output.
    """

    slice_t_s: float
    law: str
    input: str
    amplitude: float
    t_s: np.ndarray
    linear: dict[str, np.ndarray]
    nonlinear: dict[str, np.ndarray]
    error_of_peak: dict[str, float]
    status: str


#: Nonlinear signals matching the flown loop's outputs (SimResult signal names).
_NONLINEAR_OF = {"theta_meas": "theta_rad", "phi_meas": "phi_rad", "psi_meas": "psi_rad",
                 "p_meas": "p_B", "q_meas": "q_B", "r_meas": "r_B"}


def step_comparison(path: Any, i: int, schedule: Any, *, vehicle: Any = None, program: Any = None,
                    input: str = "torque_y_B", amplitude: float = 2e4, duration_s: float = 10.0,
                    outputs: tuple[str, ...] = ("theta_meas", "phi_meas", "q_meas", "p_meas"),
                    cfg: FlownLoopConfig | None = None) -> StepComparison:
    """Step ``input`` by ``amplitude`` at slice ``i`` in the linear flown loop and in the 6DoF.

    The nonlinear flight is the nominal closed loop (guidance active, no disturbances)
    flown from liftoff to the slice time, then continued twice for ``duration_s`` with the
    mass frozen at the slice time (as in the linear model): once as it is and once with the
    step (a constant body torque ``torque_*_B``, N m, or a reference offset
    ``*_ref_offset``, rad, added to the guidance's reference). The difference is compared
    with the step response of :func:`flown_interconnect` of the same slice.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path, with the flight-computer linearization.
    i : int
        Slice index.
    schedule : launchctl.flight.control.GainSchedule
        The gain schedule flown (its ``law`` names the law).
    vehicle : launchctl.vehicle.config.Vehicle, optional
        The vehicle (default: the built-in one).
    program : launchctl.flight.guidance.GravityTurn, optional
        The guidance program (default: the built-in one).
    input : str, optional
        ``torque_x_B`` .. ``torque_z_B`` or ``psi_ref_offset`` .. ``phi_ref_offset``
        (default ``torque_y_B``).
    amplitude : float, optional
        Step size, N m or rad (non-zero; default 2e4 N m).
    duration_s : float, optional
        Window after the step, s (in (0, 60]; default 10).
    outputs : tuple of str, optional
        Sensed signals compared (``theta_meas``, ``phi_meas``, ``psi_meas``, ``p_meas``,
        ``q_meas``, ``r_meas``; rad or rad/s).
    cfg : FlownLoopConfig, optional
        Timing of the linear flown loop (default 5 ms hold, no latency).

    Returns
    -------
    StepComparison
        The linear and nonlinear responses on the nonlinear output times, the error of
        each relative to its nonlinear peak, and the flight status.

    Raises
    ------
    ConfigError
        For a bad input, output, amplitude or duration, a failed nominal flight, or a
        reference step with a program that is not a gravity turn.
    """
    from launchctl.flight.control import compiled_kernel
    from launchctl.flight.guidance import default_program
    from launchctl.flight.sim import GuidanceKernel, Kernel, simulate
    from launchctl.vehicle.config import load_vehicle

    ext = (*TORQUE_INPUTS, *REF_OFFSETS)
    if input not in ext:
        raise ConfigError(f"step input must be one of {', '.join(ext)}, got {input!r}")
    for o in outputs:
        if o not in _NONLINEAR_OF:
            raise ConfigError(f"step output must be one of {', '.join(_NONLINEAR_OF)}, got {o!r}")
    if not (isinstance(amplitude, int | float) and math.isfinite(amplitude) and amplitude != 0):
        raise ConfigError(f"step amplitude must be a finite non-zero number, got {amplitude!r}")
    if not (isinstance(duration_s, int | float) and 0 < duration_s <= 60):
        raise ConfigError(f"step duration_s must be in (0, 60] s, got {duration_s!r}")
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    sl = path.slices[i]
    t_s = float(sl.data["t_s"])
    k = compiled_kernel(schedule.law, schedule, veh.nozzle.max_deflection_rad)
    gk = prog.kernel()
    r0 = simulate(veh, controller=k, guidance=gk, until=t_s)
    if not r0.success:
        raise ConfigError(f"the nominal flight to t = {t_s:g} s failed: {r0.message}")
    t0 = float(r0.t[-1])
    gp = np.array(r0.meta["gparams_end"], dtype=float)
    common: dict[str, Any] = dict(x0=r0.x[-1].copy(), t0=t0, until=t0 + duration_s, frozen_mass_time_s=t_s,
                                  cmd0_rad=np.array(r0.meta["cmd_end"]))

    def fly(torque: tuple[float, float, float], g: np.ndarray) -> Any:
        kk = Kernel(k.fcs_code, k.cparams, np.array(r0.meta["cstate_end"]), k.law)
        return simulate(veh, controller=kk, guidance=GuidanceKernel(gk.guid_code, g), torque_B_Nm=torque, **common)

    base = fly((0.0, 0.0, 0.0), gp.copy())
    torque = [0.0, 0.0, 0.0]
    g2 = gp.copy()
    if input in TORQUE_INPUTS:
        torque[TORQUE_INPUTS.index(input)] = float(amplitude)
    else:
        if g2.shape[0] < 15:
            raise ConfigError("reference steps need a gravity-turn program")
        g2[11] = t0
        g2[12 + REF_OFFSETS.index(input)] = float(amplitude)
    pert = fly((torque[0], torque[1], torque[2]), g2)
    n = min(base.t.size, pert.t.size)
    tt = pert.t[:n] - t0
    sys = flown_interconnect(sl, schedule.law, schedule.at(t_s), cfg)
    resp = ct.forced_response(sys[list(outputs), input], T=tt, U=np.full(tt.size, float(amplitude)))
    lin = {o: np.asarray(resp.outputs[j] if len(outputs) > 1 else resp.outputs).reshape(-1)
           for j, o in enumerate(outputs)}
    non: dict[str, np.ndarray] = {}
    err: dict[str, float] = {}
    for o in outputs:
        d = pert[_NONLINEAR_OF[o]][:n] - base[_NONLINEAR_OF[o]][:n]
        if o.endswith("_meas") and not o.startswith(("p_", "q_", "r_")):
            d = (d + np.pi) % (2 * np.pi) - np.pi
        non[o] = d
        peak = float(np.max(np.abs(d)))
        err[o] = float(np.max(np.abs(d - lin[o]))) / peak if peak > 0 else math.inf
    status = pert.status if pert.status != "done" else base.status
    return StepComparison(t_s, schedule.law, input, float(amplitude), tt, lin, non, err, status)
