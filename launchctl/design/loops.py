"""Open loops L(s) = C(s) G(s) D(s) per channel and slice (python-control adapter side).

``G``: the channel plant of :func:`launchctl.linear.pcontrol.channel_plant` (servo included,
outputs attitude and body rate). ``C``: the flight-computer law acting on those two
outputs, as the simulator flies it (:mod:`launchctl.core.fcs`):

* PID: ``u = (kp + ki/s) e + kd/(tf s + 1) (omega_ref - omega)``;
* UIR inside its boundary layer: ``u = (k/mu)[(k0 + k1) e + k0 k1 e/s + (omega_ref - omega)]``;
* any registered law: its own blocks (:mod:`launchctl.laws`).

``D``: the flight-computer delay, a Pade approximation of order ``pade_order`` of
``delay_s``. Default 20 ms: the zero-order hold of the 100 Hz flight computer (half a
period, 5 ms), one period of computation and actuator-command latency (10 ms) and
5 ms of sensor latency. The loop is broken at the plant input (the nozzle command).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import control as ct
import numpy as np

from launchctl.laws import get_law
from launchctl.linear.pcontrol import channel_plant


@dataclass(frozen=True)
class LoopConfig:
    """Elements of the loop other than plant and law."""

    delay_s: float = 0.020
    pade_order: int = 2


def delay_block(cfg: LoopConfig) -> ct.StateSpace:
    """Pade model of the loop delay (a shared, cached system: do not modify it).

    Parameters
    ----------
    cfg : LoopConfig
        The loop delay ``delay_s`` (s) and the Pade order ``pade_order``.

    Returns
    -------
    control.StateSpace
        SISO Pade approximation of ``exp(-delay_s s)`` (``pade_order`` states); a static
        unit gain when ``delay_s <= 0``.
    """
    return _delay_block(float(cfg.delay_s), int(cfg.pade_order))


@functools.lru_cache(maxsize=64)
def _delay_block(delay_s: float, order: int) -> ct.StateSpace:
    if delay_s <= 0:
        return ct.ss([], [], [], [[1.0]])
    num, den = ct.pade(delay_s, order)
    return ct.ss(ct.tf(num, den))


def law_blocks(law: str, g: np.ndarray) -> tuple[ct.TransferFunction, ct.TransferFunction]:
    """(C_theta, C_omega): the law's transfer functions from attitude error and rate error
    (:meth:`launchctl.laws.ControlLaw.transfer_functions`; from its matrices when the law
    gives none).

    Parameters
    ----------
    law : str
        A registered law (``pid``, ``uir``, ...; :func:`launchctl.laws.law_names`).
    g : numpy.ndarray (P,)
        The law's gains of this loop (PID ``kp, ki, kd, tf``; UIR ``k0, k1, k, mu``).

    Returns
    -------
    C_theta, C_omega : control.TransferFunction
        SISO transfer functions from the attitude error (rad) and from the rate error
        (rad/s) to the loop output u (rad).
    """
    tfs = get_law(law).transfer_functions(g)
    if tfs is None:
        row = law_row(law, g)
        return ct.tf(row[0, 0]), ct.tf(row[0, 1])
    (n_th, d_th), (n_om, d_om) = tfs
    return ct.tf(n_th, d_th), ct.tf(n_om, d_om)


def law_row(law: str, g: np.ndarray) -> ct.StateSpace:
    """The law as one 1 x 2 state space acting on (attitude error, rate error), from the
    law's matrices (:meth:`launchctl.laws.ControlLaw.attitude_matrices`; PID
    ``kp e + ki int(e) + kd x_f`` with ``tf dx_f/dt = de - x_f``, UIR
    ``(k/mu)((k0 + k1) e + k0 k1 int(e) + de)``).

    Parameters
    ----------
    law, g
        As in :func:`law_blocks`.

    Returns
    -------
    control.StateSpace
        Two inputs (attitude error e, rad; rate error de, rad/s), one output (u, rad).
    """
    return ct.ss(*get_law(law).attitude_matrices(g))


def open_loop(sl, loop: str, law: str, g: np.ndarray, cfg: LoopConfig | None = None,
              plant: ct.StateSpace | None = None) -> ct.StateSpace:
    """Minimal SISO open loop at the plant input of one channel of one slice.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice.
    loop : str
        ``x`` (Phi), ``y`` (Theta) or ``z`` (Psi).
    law : str
        A registered law (``pid``, ``uir``, ...; :func:`launchctl.laws.law_names`).
    g : numpy.ndarray (P,)
        The law's gains of this loop at the slice time (PID ``kp, ki, kd, tf``; UIR
        ``k0, k1, k, mu``).
    cfg : LoopConfig, optional
        The loop delay (default 20 ms, second-order Pade).
    plant : control.StateSpace, optional
        The channel plant to use (outputs attitude and body rate); default
        :func:`launchctl.linear.pcontrol.channel_plant` of ``sl`` and ``loop``.

    Returns
    -------
    control.StateSpace
        ``L = D K G`` from the plant input u (rad) round the loop back to the law's delayed
        output (rad), reduced by :func:`control.minreal` (tolerance 1e-9).
    """
    cfg = cfg or LoopConfig()
    G = plant if plant is not None else channel_plant(sl, loop)
    # one realization of the plant (the two outputs share its states): L = D K G
    L = delay_block(cfg) * law_row(law, g) * G
    return ct.minreal(L, verbose=False, tol=1e-9)


def reference_block(law: str, g: np.ndarray) -> ct.TransferFunction:
    """How the attitude reference enters the law (the rate reference is zero for a step).

    As the error by default (PID: through ``kp + ki/s``); a law may weight it
    (:meth:`launchctl.laws.ControlLaw.reference_tf`). UIR: the conditional integrator
    integrates ``k1 e + (omega_ref - omega)``, so in its boundary layer the reference
    enters through ``(k/mu)(k1 + k0 k1/s)`` only, while the feedback sees the full
    ``(k/mu)(k0 + k1 + k0 k1/s + s)``: a setpoint-weighted PID (same loop, same margins,
    less overshoot to a reference step).

    Parameters
    ----------
    law, g
        As in :func:`law_blocks`.

    Returns
    -------
    control.TransferFunction
        SISO, from the attitude reference (rad) to the law output u (rad).
    """
    ref = get_law(law).reference_tf(g)
    if ref is not None:
        return ct.tf(*ref)
    return law_blocks(law, g)[0]


def closed_loop_attitude(sl, loop: str, law: str, g: np.ndarray, cfg: LoopConfig | None = None) -> ct.StateSpace:
    """Closed loop from the attitude reference (rad) to the attitude (rad) of one channel.

    One realization, every state inside the loop: the law in the form the flight computer
    runs it (:func:`launchctl.design.flown.law_matrices`, inputs the attitude error
    ``e = r - theta`` and the rate error ``de = -omega``, the rate reference being zero for
    an attitude step), the delay :func:`delay_block` on its output and the channel plant
    :func:`launchctl.linear.pcontrol.channel_plant`. The reference therefore passes through the
    law's own integrator (PID: ``kp + ki/s``; UIR: the setpoint weighting
    ``(k/mu)(k1 + k0 k1/s)`` of :func:`reference_block`) and no mode of the plant or of the
    law appears twice, so the closed loop has no pole of the open loop. (An earlier series
    realization ``G_theta (1 + L)^-1 D C_r`` kept the plant's unstable poles and the
    integrator as cancelling pole-zero pairs, one of them at +1e-14 rad/s, which broke
    ``ct.dcgain`` and ``ct.step_info``.)

    The states the attitude cannot see or the reference cannot reach are then removed
    *exactly*, by the structure of the matrices (no tolerance): in vacuum the velocity
    states, which the attitude drives through the thrust direction but which no longer act
    on it, are pure integrators of that kind. No :func:`control.minreal`: near burnout the
    speed modes are real but slow (1e-6 to 1e-4 rad/s) and weakly coupled, and a tolerance
    that removes them changes the DC gain (by 7e-5 at 200 s).

    Parameters
    ----------
    sl, loop
        As in :func:`open_loop`.
    law : str
        A registered law (``pid``, ``uir``, ...; :func:`launchctl.laws.law_names`).
    g : numpy.ndarray (P,)
        The law's gains of this loop at the slice time (PID ``kp, ki, kd, tf``; UIR
        ``k0, k1, k, mu``; units in :data:`launchctl.flight.control.PID_UNITS` / ``UIR_UNITS``).
    cfg : LoopConfig, optional
        The loop delay (default 20 ms, second-order Pade).

    Returns
    -------
    control.StateSpace
        SISO, input ``<angle>_ref`` (rad, e.g. ``dth_y_ref``), output the body-axis angle
        ``<angle>`` (rad, e.g. ``dth_y``); states ``law_<loop>_<state>``, ``delay_x<i>`` and
        the plant's (:func:`launchctl.linear.pcontrol.channel_plant`). With integral action it
        tracks a constant reference: ``ct.dcgain`` is 1 whenever the loop is stable.
    """
    from launchctl.design.flown import law_matrices

    cfg = cfg or LoopConfig()
    G = channel_plant(sl, loop)
    Dl = delay_block(cfg)
    *k_mats, k_names = law_matrices(law, g)
    Ak, Bk, Ck, Dk = (np.asarray(m, dtype=float) for m in k_mats)
    Ad, Bd, Cd, Dd = (np.asarray(m, dtype=float).reshape(shape) for m, shape in
                      ((Dl.A, (Dl.nstates, Dl.nstates)), (Dl.B, (Dl.nstates, 1)), (Dl.C, (1, Dl.nstates)),
                       (Dl.D, (1, 1))))
    Ag, Bg, Cg = (np.asarray(m, dtype=float) for m in (G.A, G.B, G.C))
    assert not np.any(np.asarray(G.D)), "the channel plant has no feedthrough"
    # law (e, de) -> u_k; delay u_k -> u; plant u -> y = (theta, omega); (e, de) = E r - y
    E = np.array([[1.0], [0.0]])
    A = np.block([[Ak, np.zeros((Ak.shape[0], Ad.shape[0])), -Bk @ Cg],
                  [Bd @ Ck, Ad, -Bd @ Dk @ Cg],
                  [Bg @ Dd @ Ck, Bg @ Cd, Ag - Bg @ Dd @ Dk @ Cg]])
    B = np.vstack([Bk @ E, Bd @ Dk @ E, Bg @ Dd @ Dk @ E])
    C = np.hstack([np.zeros((1, Ak.shape[0] + Ad.shape[0])), Cg[[0], :]])
    names = [*(f"law_{loop}_{n}" for n in k_names), *(f"delay_x{i}" for i in range(Ad.shape[0])),
             *G.state_labels]
    keep = _structural_keep(A, B, C)
    ang = G.output_labels[0]
    return ct.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], np.zeros((1, 1)), states=[names[i] for i in keep],
                 inputs=[f"{ang}_ref"], outputs=[ang],
                 name=f"attitude_{loop}_{law}_t{sl.data['t_s']:.2f}".replace(".", "_"))


def _structural_keep(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> list[int]:
    """The states both reached (from the input, through other kept states) and seen (by the
    output, through other kept states), by the zero pattern of the matrices: exact, no
    tolerance. A state that acts only on itself is unobservable; one that only itself
    drives is uncontrollable; removing it leaves the transfer function unchanged."""
    keep = list(range(A.shape[0]))
    while True:
        new = []
        for j in keep:
            others = [i for i in keep if i != j]
            seen = bool(np.any(C[:, j] != 0) or np.any(A[others, j] != 0))
            reached = bool(np.any(B[j] != 0) or np.any(A[j, others] != 0))
            if seen and reached:
                new.append(j)
        if len(new) == len(keep):
            return keep
        keep = new
