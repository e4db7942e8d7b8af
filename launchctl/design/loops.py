"""Open loops L(s) = C(s) G(s) D(s) per channel and slice (python-control adapter side).

``G``: the channel plant of :func:`launchctl.pcontrol.channel_plant` (servo included,
outputs attitude and body rate). ``C``: the flight-computer law acting on those two
outputs, as the simulator flies it (:mod:`launchctl.core.fcs`):

* PID: ``u = (kp + ki/s) e + kd/(tf s + 1) (omega_ref - omega)``;
* UIR inside its boundary layer: ``u = (k/mu)[(k0 + k1) e + k0 k1 e/s + (omega_ref - omega)]``.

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
    """(C_theta, C_omega): the law's transfer functions from attitude error and rate error."""
    if law == "pid":
        kp, ki, kd, tf = (float(v) for v in g)
        c_th = ct.tf([kp, ki], [1.0, 0.0]) if ki > 0 else ct.tf([kp], [1.0])
        c_om = ct.tf([kd], [tf, 1.0]) if tf > 0 else ct.tf([kd], [1.0])
        return c_th, c_om
    if law == "uir":
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return ct.tf([kk * (k0 + k1), kk * k0 * k1], [1.0, 0.0]), ct.tf([kk], [1.0])
    raise ValueError(f"law must be pid or uir, got {law!r}")


def law_row(law: str, g: np.ndarray) -> ct.StateSpace:
    """The law as one 1 x 2 state space acting on (attitude error, rate error).

    Built from its matrices (the transfer functions of :func:`law_blocks`, one state per
    integrator or filter): PID ``kp e + ki int(e) + kd x_f`` with
    ``tf dx_f/dt = de - x_f``; UIR ``(k/mu)((k0 + k1) e + k0 k1 int(e) + de)``.
    """
    if law == "pid":
        kp, ki, kd, tf = (float(v) for v in g)
        a, b, c = [], [], []
        d = [kp, 0.0]
        if ki > 0:
            a.append([0.0])
            b.append([1.0, 0.0])
            c.append(ki)
        if tf > 0:
            b.append([0.0, 1.0 / tf])
            c.append(kd)
        else:
            d[1] = kd
        n = len(b)
        A = np.zeros((n, n))
        if tf > 0:
            A[n - 1, n - 1] = -1.0 / tf
        B = np.array(b, dtype=float).reshape(n, 2)
        C = np.array(c, dtype=float).reshape(1, n)
        return ct.ss(A, B, C, np.array([d]))
    if law == "uir":
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return ct.ss(np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[kk * k0 * k1]]),
                     np.array([[kk * (k0 + k1), kk]]))
    raise ValueError(f"law must be pid or uir, got {law!r}")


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

    PID: through ``kp + ki/s``, as the error. UIR: the conditional integrator
    integrates ``k1 e + (omega_ref - omega)``, so in its boundary layer the reference
    enters through ``(k/mu)(k1 + k0 k1/s)`` only, while the feedback sees the full
    ``(k/mu)(k0 + k1 + k0 k1/s + s)``: a setpoint-weighted PID (same loop, same margins,
    less overshoot to a reference step).
    """
    if law == "uir":
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return ct.tf([kk * k1, kk * k0 * k1], [1.0, 0.0])
    return law_blocks(law, g)[0]


def closed_loop_attitude(sl, loop: str, law: str, g: np.ndarray, cfg: LoopConfig | None = None) -> ct.StateSpace:
    """Closed loop from the attitude reference (rad) to the attitude (rad) of one channel."""
    cfg = cfg or LoopConfig()
    G = channel_plant(sl, loop)
    D = delay_block(cfg)
    L = D * law_row(law, g) * G
    # u = D [C_r r - K y]  ->  u = (1 + L)^-1 D C_r r,  theta = G_theta u
    T = G[0, :] * ct.feedback(ct.ss([], [], [], [[1.0]]), L) * D * ct.ss(reference_block(law, g))
    return ct.minreal(T, verbose=False, tol=1e-9)
