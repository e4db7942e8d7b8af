"""Open loops L(s) = C(s) G(s) D(s) per channel and slice (python-control adapter side).

``G``: the channel plant of :func:`launchctl.pcontrol.channel_plant` (servo included,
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

from ..laws import get_law
from ..pcontrol import channel_plant


@dataclass(frozen=True)
class LoopConfig:
    """Elements of the loop other than plant and law."""

    delay_s: float = 0.020
    pade_order: int = 2


def delay_block(cfg: LoopConfig) -> ct.StateSpace:
    """Pade model of the loop delay (a shared, cached system: do not modify it)."""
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
    gives none)."""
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
    ``(k/mu)((k0 + k1) e + k0 k1 int(e) + de)``)."""
    return ct.ss(*get_law(law).attitude_matrices(g))


def open_loop(sl, loop: str, law: str, g: np.ndarray, cfg: LoopConfig | None = None,
              plant: ct.StateSpace | None = None) -> ct.StateSpace:
    """Minimal SISO open loop at the plant input of one channel of one slice."""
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
    :func:`launchctl.pcontrol.channel_plant`. The reference therefore passes through the
    law's own integrator (PID: ``kp + ki/s``; UIR: the setpoint weighting
    ``(k/mu)(k1 + k0 k1/s)`` of :func:`reference_block`) and no mode of the plant or of the
    law appears twice: the closed loop has no pole of the open loop (an earlier series
    realization kept the plant's unstable poles and the integrator as cancelling pole-zero
    pairs, one of them at +1e-14 rad/s, which broke ``ct.dcgain`` and ``ct.step_info``).

    Parameters
    ----------
    sl : launchctl.linearize.LinearSlice
        The slice.
    loop : str
        ``x`` (Phi), ``y`` (Theta) or ``z`` (Psi).
    law : str
        ``pid`` or ``uir``.
    g : numpy.ndarray (4,)
        The law's gains of this loop at the slice time (PID ``kp, ki, kd, tf``; UIR
        ``k0, k1, k, mu``; units in :data:`launchctl.control.PID_UNITS` / ``UIR_UNITS``).
    cfg : LoopConfig, optional
        The loop delay (default 20 ms, second-order Pade).

    Returns
    -------
    control.StateSpace
        SISO, input ``<angle>_ref`` (rad, e.g. ``dth_y_ref``), output the body-axis angle
        ``<angle>`` (rad, e.g. ``dth_y``), minimal (:func:`control.minreal`, tolerance 1e-9).
        With integral action it tracks a constant reference: ``ct.dcgain`` is 1 whenever
        the loop is stable.
    """
    from .flown import law_matrices

    cfg = cfg or LoopConfig()
    G = channel_plant(sl, loop)
    D = delay_block(cfg)
    a, b, c, d, _ = law_matrices(law, g)
    K = ct.ss(a, b, c, d)
    # y = (theta, omega);  u = D K ([r, 0] - y):  y = (I + G D K)^-1 G D K [r, 0]
    T = ct.feedback(G * D * K, np.eye(2))[0, 0]
    T = ct.minreal(T, verbose=False, tol=1e-9)
    ang = G.output_labels[0]
    return ct.ss(T.A, T.B, T.C, T.D, inputs=[f"{ang}_ref"], outputs=[ang],
                 name=f"attitude_{loop}_{law}_t{sl.data['t_s']:.2f}".replace(".", "_"))
