"""UIR: the conditional-integrator sliding-mode regulator (Seshagiri & Khalil 2005).

``s = k0 sigma + k1 e + de``, ``u = k sat(s/mu)``, ``dsigma/dt = -k0 sigma + mu sat(s/mu)``
(compiled: ``fcs.FCS_UIR``, :func:`launchctl.core.fcs.uir_update`). Parameters per
loop: k0 (1/s), k1 (1/s), k (rad), mu (rad/s). Inside its boundary layer it is the
linear law ``(k/mu)[(k0 + k1) e + k0 k1 int(e) + de]``, the one the loop analysis uses.
Design rule: the sliding surface from loop shaping, k from the mismatch bound
(:func:`launchctl.design.synthesis.design_uir`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from launchctl.core.codes import FCS_UIR
from launchctl.laws.base import CompiledLawController, ControlLaw, Matrices, Polynomial, register


class UIRLaw(ControlLaw):
    """The UIR law (see the module docstring)."""

    name = "uir"
    title = "UIR"
    param_names = ("k0", "k1", "k", "mu")
    param_units = ("1/s", "1/s", "rad", "rad/s")
    param_rules = ("> 0", "> 0", "> 0", "> 0")
    fcs_code = FCS_UIR
    #: ``[sigma_x, sigma_y, sigma_z]``
    n_state = 3
    plot_style = {"ls": "--", "marker": ""}

    def controller(self, schedule: Any, u_max_rad: float) -> UIRController:
        return UIRController(schedule, u_max_rad)

    def flown_matrices(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """The conditional integrator as flown: state ``sigma`` (rad) integrating
        ``k1 e + de``; output ``(k/mu)(k0 sigma + k1 e + de)``."""
        k0, k1, k, mu = (float(v) for v in np.asarray(g, dtype=float))
        kk = k / mu
        return (np.zeros((1, 1)), np.array([[k1, 1.0]]), np.array([[kk * k0]]), np.array([[kk * k1, kk]]),
                ["sigma"])

    def state_path_delay_s(self, hold_s: float, latency_s: float) -> float:
        """sigma is integrated by forward Euler after use (``1/(z - 1)``): a half-period lag
        on top of the hold."""
        return float(max(0.0, hold_s + hold_s) + latency_s)

    def attitude_matrices(self, g: np.ndarray) -> Matrices:
        """``(k/mu)((k0 + k1) e + k0 k1 int(e) + de)`` with the integral of ``e`` as state."""
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return (np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[kk * k0 * k1]]),
                np.array([[kk * (k0 + k1), kk]]))

    def transfer_functions(self, g: np.ndarray) -> tuple[Polynomial, Polynomial]:
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return ([kk * (k0 + k1), kk * k0 * k1], [1.0, 0.0]), ([kk], [1.0])

    def reference_tf(self, g: np.ndarray) -> Polynomial:
        """The conditional integrator integrates ``k1 e + (omega_ref - omega)``: the
        reference enters through ``(k/mu)(k1 + k0 k1/s)`` only (a setpoint-weighted PID)."""
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return [kk * k1, kk * k0 * k1], [1.0, 0.0]

    def default_rule(self) -> Any:
        from launchctl.design.synthesis import PIDDesignRule

        return PIDDesignRule(rate_filter_s=0.0)

    def design(self, path: Any, req: Any = None, loop_config: Any = None, rule: Any = None, *,
               servo_bandwidth_rad_s: float | None = None, max_deflection_rad: float | None = None,
               progress: Any = None) -> Any:
        """Sliding surface and switching gain (:func:`launchctl.design.synthesis.design_uir`)."""
        from launchctl.design.synthesis import design_uir

        return design_uir(path, req, loop_config, rule, servo_bandwidth_rad_s=servo_bandwidth_rad_s,
                          k_max=max_deflection_rad, progress=progress)


UIR = register(UIRLaw())


class UIRController(CompiledLawController):
    """The UIR law flying a ``uir`` schedule (``UIRController(schedule, u_max_rad)``)."""

    def __init__(self, schedule: Any, u_max_rad: float) -> None:
        super().__init__(UIR, schedule, u_max_rad)
