"""The flight control system as flown: one linear model per slice, every loop closed.

The attitude-loop-alone view (:mod:`launchctl.design.loops`) breaks one channel at its
nozzle command with the attitude reference held as an outside input. The vehicle does
not fly that loop: the guidance feeds the state back into the reference (the gravity
turn's path feedback on the path angle, the cross-range steering, the load relief, the
reference rate from the specific force), and the three channels are coupled through the
attitude error in body axes. This module assembles, per slice, the whole loop that
flies, from these blocks (signal names in brackets):

``plant``
    the full frozen-time linearization (:class:`launchctl.linearize.LinearSlice`): all 15
    states, translational ones included, servos included; inputs the nozzle commands
    [``xi_cmd``, ``zeta_cmd``, ``zeta_diff``], the wind [``wind_*_E``] and a body torque
    [``torque_*_B``]; outputs the sensed attitude and rates and the navigation states.
``guidance``
    the compiled guidance step differenced about the nominal
    (:func:`launchctl.linearize.linearize_flight_computer`): every feedback term it has,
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
    the loop-output-to-nozzle signs (:data:`launchctl.linearize.CMD_SIGN`)
    [``xi_fc``, ``zeta_fc``, ``zeta_diff_fc``].
``hold``
    the zero-order hold and latencies of the flight computer as a Pade delay of
    ``hold_s + latency_s`` per channel (:class:`FlownLoopConfig`), feeding the plant's
    nozzle commands.

Break points (:data:`BREAK_POINTS`): each nozzle command (plant input) and each sensed
angle and rate (plant output). At a break point the loop transfer function is
``L = -H`` with ``H`` the response from the signal injected downstream of the cut to the
same signal computed upstream, every other loop closed (negative-feedback convention of
:mod:`launchctl.design.margins`). The guidance reads the navigation states (exact
navigation, as in the simulator), so an output break cuts only the attitude sensing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from ..errors import ConfigError
from ..linearize import (
    CMD_SIGN,
    ERR_NAMES,
    LIN_INPUTS,
    LIN_OUTPUTS,
    LIN_STATES,
    MEAS_NAMES,
    REF_NAMES,
)
from .margins import LoopMargins, MimoDiskMargin, loop_margins, mimo_disk_margin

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
#: The nozzle-command break point of each channel.
CHANNEL_BREAK = dict(zip(LOOPS, NOZZLE_CMDS, strict=True))
#: Frequency grid of the flown-loop margins (rad/s).
FLOWN_OMEGA = np.logspace(-3, 3, 600)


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
    """

    hold_s: float = 0.005
    latency_s: float = 0.0
    pade_order: int = 2

    def __post_init__(self) -> None:
        for k in ("hold_s", "latency_s"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 1.0):
                raise ConfigError(f"flown loop: {k} must be in [0, 1] s, got {v!r}")
        if not (isinstance(self.pade_order, int) and 1 <= self.pade_order <= 6):
            raise ConfigError(f"flown loop: pade_order must be an integer in [1, 6], got {self.pade_order!r}")

    @property
    def delay_s(self) -> float:
        return float(self.hold_s + self.latency_s)

    @classmethod
    def from_vehicle(cls, vehicle: Any) -> FlownLoopConfig:
        """The timing of ``vehicle``'s flight computer and sensors."""
        return cls(hold_s=0.5 / vehicle.simulation.controller_rate_hz,
                   latency_s=float(vehicle.sensors.gyro_latency_s))


# ----------------------------------------------------------------------------- blocks
def law_matrices(law: str, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """State space of one channel's law as flown, inputs (e, de), output u.

    Returns ``(A, B, C, D, state_names)``; PID states ``integral`` (rad s) and ``rate_filter``
    (rad/s; absent when ``tf = 0``), UIR state ``sigma`` (rad).
    """
    g = np.asarray(g, dtype=float)
    if law == "pid":
        kp, ki, kd, tf = (float(v) for v in g)
        if tf > 0:
            return (np.array([[0.0, 0.0], [0.0, -1.0 / tf]]), np.array([[1.0, 0.0], [0.0, 1.0 / tf]]),
                    np.array([[ki, kd]]), np.array([[kp, 0.0]]), ["integral", "rate_filter"])
        return (np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[ki]]), np.array([[kp, kd]]), ["integral"])
    if law == "uir":
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return (np.zeros((1, 1)), np.array([[k1, 1.0]]), np.array([[kk * k0]]), np.array([[kk * k1, kk]]),
                ["sigma"])
    raise ConfigError(f"law must be pid or uir, got {law!r}")


def delay_matrices(cfg: FlownLoopConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """SISO Pade delay of ``cfg.delay_s`` as (A, B, C, D) (a unit gain for no delay)."""
    if cfg.delay_s <= 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    num, den = ct.pade(cfg.delay_s, cfg.pade_order)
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

    @property
    def a_closed(self) -> np.ndarray:
        """State matrix with every loop closed."""
        return self.A0 + self.Bm @ self.Cm + self.Bv @ (self.Cv + self.Dvm @ self.Cm)

    def broken(self, point: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_rest, B_s, C_s)`` of the loop broken at every signal of ``point``'s side.

        ``H = (A_rest, B_s, C_s, 0)`` maps the injected signal to the computed one; the
        closed loop is ``A_rest + B_s C_s``.
        """
        if point not in BREAK_POINTS and point not in ("input", "output"):
            raise ConfigError(f"unknown break point {point!r} (known: {', '.join(BREAK_POINTS)})")
        side = point if point in ("input", "output") else BREAK_POINTS[point][0]
        if side == "input":
            return self.A0 + self.Bm @ self.Cm, self.Bv, self.Cv + self.Dvm @ self.Cm
        return self.A0 + self.Bv @ self.Cv, self.Bm + self.Bv @ self.Dvm, self.Cm

    def loop(self, point: str) -> ct.StateSpace:
        """SISO loop ``L`` at one break point with every other loop closed."""
        if point not in BREAK_POINTS:
            raise ConfigError(f"unknown break point {point!r} (known: {', '.join(BREAK_POINTS)})")
        a, b, c = self.broken(point)
        i = BREAK_POINTS[point][1]
        others = [j for j in range(b.shape[1]) if j != i]
        ai = a + b[:, others] @ c[others, :]
        return ct.ss(ai, -b[:, [i]], c[[i], :], np.zeros((1, 1)))

    def loop_mimo(self, side: str) -> ct.StateSpace:
        """MIMO loop ``L`` at the plant input (3 x 3) or output (6 x 6), loops all broken there."""
        if side not in ("input", "output"):
            raise ConfigError(f"side must be input or output, got {side!r}")
        a, b, c = self.broken(side)
        return ct.ss(a, -b, c, np.zeros((c.shape[0], b.shape[1])))


#: The altitude state, frozen in the margin analysis (see :func:`build_flown_loop`).
FROZEN_STATES = ("dz_E",)


def build_flown_loop(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None, *,
                     freeze_altitude: bool = True) -> FlownLoop:
    """Assemble the flown loop of one slice from its matrices (fast path, numpy only).

    Parameters
    ----------
    sl : launchctl.linearize.LinearSlice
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
    """
    _check_slice(sl)
    cfg = cfg or FlownLoopConfig()
    g = np.asarray(g, dtype=float)
    if g.shape != (3, 4):
        raise ConfigError(f"gains at a slice must have shape (3, 4), got {g.shape}")
    fc = sl.fc
    A, B = np.array(sl.A, dtype=float), np.asarray(sl.B)
    n = A.shape[0]
    Gx = np.array(sl.fc["guid_x"], dtype=float)
    if freeze_altitude:
        for s_name in FROZEN_STATES:
            j = LIN_STATES.index(s_name)
            A[:, j] = 0.0
            Gx[:, j] = 0.0
    Bu, Bw, Bt = B[:, 0:3], B[:, 3:6], B[:, 6:9]
    Cm_p = np.asarray(sl.C)[0:6, :]  # psi, theta, phi, p, q, r
    Em, Er, Gw = fc["err_meas"], fc["err_ref"], fc["guid_w"]
    # drop the plant states nothing reads (downrange position, frozen altitude): pure
    # integrators on the imaginary axis that no break point can excite or see
    keep = [j for j in range(n) if np.any(A[:, j] != 0) or np.any(Gx[:, j] != 0) or np.any(Cm_p[:, j] != 0)]
    A = A[np.ix_(keep, keep)]
    Bu, Bw, Bt = Bu[keep], Bw[keep], Bt[keep]
    Cm_p, Gx = Cm_p[:, keep], Gx[:, keep]
    n = len(keep)
    # laws, block diagonal over the channels, inputs the six errors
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
    S = np.diag([CMD_SIGN[lp] for lp in LOOPS])
    ad, bd, cd, dd = delay_matrices(cfg)
    m1 = ad.shape[0]
    nd = 3 * m1
    Ad = np.kron(np.eye(3), ad) if m1 else np.zeros((0, 0))
    Bd = np.kron(np.eye(3), bd) if m1 else np.zeros((0, 3))
    Cd = np.kron(np.eye(3), cd) if m1 else np.zeros((3, 0))
    Dd = np.eye(3) * float(dd[0, 0])
    N = n + nl + nd
    iL, iD = slice(n, n + nl), slice(n + nl, N)
    A0 = np.zeros((N, N))
    A0[:n, :n] = A
    A0[iL, :n] = Bl @ Er @ Gx
    A0[iL, iL] = Al
    A0[iD, :n] = Bd @ S @ Dl @ Er @ Gx
    A0[iD, iL] = Bd @ S @ Cl
    A0[iD, iD] = Ad
    Bm = np.zeros((N, 6))
    Bm[iL] = Bl @ Em
    Bm[iD] = Bd @ S @ Dl @ Em
    Bv = np.zeros((N, 3))
    Bv[:n] = Bu
    Cm = np.zeros((6, N))
    Cm[:, :n] = Cm_p
    Cv = np.zeros((3, N))
    Cv[:, :n] = Dd @ S @ Dl @ Er @ Gx
    Cv[:, iL] = Dd @ S @ Cl
    Cv[:, iD] = Cd
    Dvm = Dd @ S @ Dl @ Em
    # external inputs: wind (3), body torque (3), reference angle offsets (3)
    E_ext = np.hstack([Er @ Gw, np.zeros((6, 3)), Er[:, 0:3]])  # their effect on the errors
    Bext = np.zeros((N, 9))
    Bext[:n, 0:3] = Bw
    Bext[:n, 3:6] = Bt
    Bext[:n] += Bu @ Dd @ S @ Dl @ E_ext
    Bext[iL] = Bl @ E_ext
    Bext[iD] = Bd @ S @ Dl @ E_ext
    names = (*(LIN_STATES[j] for j in keep), *lnames, *(f"hold_{LOOPS[k]}.x{j}" for k in range(3) for j in range(m1)))
    return FlownLoop(float(sl.data["t_s"]), law, A0, Bm, Bv, Cm, Cv, Dvm, Bext,
                     (*WIND_INPUTS, *TORQUE_INPUTS, *REF_OFFSETS), tuple(names), n,
                     data={"mach": sl.data.get("mach"), "dynamic_pressure_Pa": sl.data.get("dynamic_pressure_Pa"),
                           "delay_s": cfg.delay_s})


# ------------------------------------------------------------------ named interconnect
def flown_interconnect(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None,
                       *, name: str | None = None) -> ct.InterconnectedSystem:
    """The flown loop of one slice as a python-control ``interconnect`` of named blocks.

    Blocks and signals are those of the module docstring. External inputs: the wind
    ``wind_x_E, wind_y_E, wind_z_E`` (m/s), the body torque ``torque_x_B .. torque_z_B``
    (N m) and the reference offsets ``psi_ref_offset, theta_ref_offset, phi_ref_offset``
    (rad). Outputs: the sensed attitude and rates, the errors, the loop outputs, the
    nozzle commands, the guidance reference and the plant's other outputs (``alpha``,
    ``a_x_B``, ``a_y_B``, ``airspeed``). Any transfer function can be pulled out by name,
    e.g. ``sys["theta_meas", "torque_y_B"]``; to break a loop, rebuild with
    :func:`build_flown_loop` and :meth:`FlownLoop.loop`.
    """
    _check_slice(sl)
    cfg = cfg or FlownLoopConfig()
    g = np.asarray(g, dtype=float)
    fc = sl.fc
    t = float(sl.data["t_s"])
    plant_out = [*LIN_OUTPUTS, *(f"nav_{s}" for s in LIN_STATES)]
    C = np.vstack([np.asarray(sl.C), np.eye(len(LIN_STATES))])
    D = np.vstack([np.asarray(sl.D), np.zeros((len(LIN_STATES), len(LIN_INPUTS)))])
    plant = ct.ss(sl.A, sl.B, C, D, states=list(LIN_STATES), inputs=list(LIN_INPUTS), outputs=plant_out,
                  name="plant")
    guid_in = [*(f"nav_{s}" for s in LIN_STATES), *WIND_INPUTS, *REF_OFFSETS]
    Dg = np.hstack([fc["guid_x"], fc["guid_w"], np.vstack([np.eye(3), np.zeros((3, 3))])])
    guidance = ct.ss(np.zeros((0, 0)), np.zeros((0, len(guid_in))), np.zeros((6, 0)), Dg,
                     inputs=guid_in, outputs=list(REF_NAMES), name="guidance")
    sensors = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((6, 0)), np.eye(6),
                    inputs=list(LIN_OUTPUTS[0:6]), outputs=list(MEAS_NAMES), name="sensors")
    error = ct.ss(np.zeros((0, 0)), np.zeros((0, 12)), np.zeros((6, 0)), np.hstack([fc["err_meas"], fc["err_ref"]]),
                  inputs=[*MEAS_NAMES, *REF_NAMES], outputs=list(ERR_NAMES), name="error")
    laws = []
    for k, lp in enumerate(LOOPS):
        a, b, c, d, sn = law_matrices(law, g[k])
        laws.append(ct.ss(a, b, c, d, states=sn, inputs=[f"e_{lp}", f"de_{lp}"], outputs=[U_NAMES[k]],
                          name=f"law_{lp}"))
    S = np.diag([CMD_SIGN[lp] for lp in LOOPS])
    wiring = ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), S, inputs=list(U_NAMES),
                   outputs=list(FC_CMDS), name="wiring")
    ad, bd, cd, dd = delay_matrices(cfg)
    m1 = ad.shape[0]
    hold = ct.ss(np.kron(np.eye(3), ad) if m1 else np.zeros((0, 0)),
                 np.kron(np.eye(3), bd) if m1 else np.zeros((0, 3)),
                 np.kron(np.eye(3), cd) if m1 else np.zeros((3, 0)), np.eye(3) * float(dd[0, 0]),
                 states=[f"{lp}.x{j}" for lp in LOOPS for j in range(m1)], inputs=list(FC_CMDS),
                 outputs=list(NOZZLE_CMDS), name="hold")
    ext = [*WIND_INPUTS, *TORQUE_INPUTS, *REF_OFFSETS]
    outs = [*MEAS_NAMES, *ERR_NAMES, *U_NAMES, *NOZZLE_CMDS, *REF_NAMES, *LIN_OUTPUTS[6:]]
    return ct.interconnect([plant, guidance, sensors, error, *laws, wiring, hold], inputs=ext, outputs=outs,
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
    data: dict[str, Any] = field(default_factory=dict)


def classify_poles(fl: FlownLoop, *, slow_rad_s: float = 0.1) -> dict[str, Any]:
    """Closed-loop eigenvalues of the whole system, with the unstable ones explained.

    Each unstable eigenvalue is attributed to the states that dominate its eigenvector
    (largest share of the right eigenvector, normalized per unit of each state). The
    *path* (translational) modes are slower than ``slow_rad_s``; the guidance holds such
    a mode when it is stable with the guidance and unstable with the guidance's feedback
    removed (the frozen reference), and "does not hold" it when it stays unstable.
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
    return {"n": int(ev.size), "max_real_rad_s": float(ev.real.max()), "unstable": unstable,
            "n_unstable": len(unstable)}


def flown_slice_margins(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig | None = None, *,
                        points: tuple[str, ...] | None = None, mimo: bool = True,
                        omega: np.ndarray | None = None) -> FlownSliceMargins:
    """Every margin of the flown loop of one slice (see :class:`FlownSliceMargins`)."""
    fl = build_flown_loop(sl, law, g, cfg)
    pts = tuple(BREAK_POINTS) if points is None else points
    for p in pts:
        if p not in BREAK_POINTS:
            raise ConfigError(f"unknown break point {p!r} (known: {', '.join(BREAK_POINTS)})")
    w = FLOWN_OMEGA if omega is None else omega
    siso = {p: loop_margins(prepare_loop(fl.loop(p)), w) for p in pts}
    mi = mo = None
    if mimo:
        mi = mimo_disk_margin(prepare_loop(fl.loop_mimo("input")), MIMO_OMEGA)
        mo = mimo_disk_margin(prepare_loop(fl.loop_mimo("output")), MIMO_OMEGA)
    info = classify_poles(fl)
    info["unfrozen"] = classify_poles(build_flown_loop(sl, law, g, cfg, freeze_altitude=False))
    return FlownSliceMargins(fl.t_s, law, siso, mi, mo, np.linalg.eigvals(fl.a_closed), info, dict(fl.data))


#: Grid of the MIMO disk margins (rad/s): structured singular values are costly per point.
MIMO_OMEGA = np.logspace(-2, 2.5, 160)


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
