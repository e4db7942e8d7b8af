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
        """The compiled UIR flight object for ``schedule``.

        Parameters
        ----------
        schedule : launchctl.flight.control.GainSchedule
            A ``uir`` gain schedule.
        u_max_rad : float
            Nozzle deflection limit, rad (> 0).

        Returns
        -------
        UIRController
            The controller.
        """
        return UIRController(schedule, u_max_rad)

    def flown_matrices(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """The conditional integrator as flown: state ``sigma`` (rad) integrating
        ``k1 e + de``; output ``(k/mu)(k0 sigma + k1 e + de)``.

        The linear law inside the boundary layer (``-k0 sigma + mu sat(s/mu)`` reduces to
        ``k1 e + de`` there).

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``k0, k1, k, mu`` of the loop.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            State space from (attitude error rad, rate error rad/s) to the loop output
            (rad), shapes (1, 1), (1, 2), (1, 1), (1, 2).
        state_names : list of str
            ``["sigma"]``.
        """
        k0, k1, k, mu = (float(v) for v in np.asarray(g, dtype=float))
        kk = k / mu
        return (np.zeros((1, 1)), np.array([[k1, 1.0]]), np.array([[kk * k0]]), np.array([[kk * k1, kk]]),
                ["sigma"])

    def state_path_delay_s(self, hold_s: float, latency_s: float) -> float:
        """sigma is integrated by forward Euler after use (``1/(z - 1)``): a half-period lag
        on top of the hold.

        Parameters
        ----------
        hold_s : float
            Delay of the zero-order hold, s (half the flight-computer period).
        latency_s : float
            Sensor latency, s.

        Returns
        -------
        float
            ``2 hold_s + latency_s``, s.
        """
        return float(max(0.0, hold_s + hold_s) + latency_s)

    def attitude_matrices(self, g: np.ndarray) -> Matrices:
        """``(k/mu)((k0 + k1) e + k0 k1 int(e) + de)`` with the integral of ``e`` as state.

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``k0, k1, k, mu`` of the loop.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            State space from (attitude error rad, rate error rad/s) to the loop output
            (rad), shapes (1, 1), (1, 2), (1, 1), (1, 2).
        """
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return (np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[kk * k0 * k1]]),
                np.array([[kk * (k0 + k1), kk]]))

    def transfer_functions(self, g: np.ndarray) -> tuple[Polynomial, Polynomial]:
        """``(k/mu)(k0 + k1 + k0 k1/s)`` on the attitude error, ``k/mu`` on the rate error.

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``k0, k1, k, mu`` of the loop.

        Returns
        -------
        c_theta, c_omega : tuple of (list of float, list of float)
            ``(num, den)`` (highest power first) from the attitude error and from the rate
            error to the loop output (the boundary-layer linear law).
        """
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return ([kk * (k0 + k1), kk * k0 * k1], [1.0, 0.0]), ([kk], [1.0])

    def reference_tf(self, g: np.ndarray) -> Polynomial:
        """The conditional integrator integrates ``k1 e + (omega_ref - omega)``: the
        reference enters through ``(k/mu)(k1 + k0 k1/s)`` only (a setpoint-weighted PID).

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``k0, k1, k, mu`` of the loop.

        Returns
        -------
        num, den : list of float
            Transfer function from the attitude reference to the loop output (highest
            power first).
        """
        k0, k1, k, mu = (float(v) for v in g)
        kk = k / mu
        return [kk * k1, kk * k0 * k1], [1.0, 0.0]

    def from_pid(self, kp: float, ki: float, kd: float, tf_s: float, max_deflection_rad: float) -> tuple[float, ...]:
        """The UIR whose boundary-layer law is the PID (:func:`launchctl.flight.control.uir_from_pid`),
        with ``k`` the nozzle limit.

        Parameters
        ----------
        kp, ki, kd : float
            PID gains (rad/rad, 1/s per rad, s).
        tf_s : float
            Derivative filter time constant, s (the UIR has none: not used).
        max_deflection_rad : float
            Nozzle limit, rad: the UIR's ``k``.

        Returns
        -------
        tuple of float
            ``(k0, k1, k, mu)``.
        """
        from launchctl.flight.control import uir_from_pid

        return uir_from_pid(kp, ki, kd, max_deflection_rad)

    def default_rule(self) -> Any:
        """The default rule of the sliding surface: loop shaping without a rate filter.

        Returns
        -------
        launchctl.design.synthesis.PIDDesignRule
            ``PIDDesignRule(rate_filter_s=0.0)``.
        """
        from launchctl.design.synthesis import PIDDesignRule

        return PIDDesignRule(rate_filter_s=0.0)

    def design(self, path: Any, req: Any = None, loop_config: Any = None, rule: Any = None, *,
               servo_bandwidth_rad_s: float | None = None, max_deflection_rad: float | None = None,
               progress: Any = None) -> Any:
        """Sliding surface and switching gain (:func:`launchctl.design.synthesis.design_uir`).

        Parameters
        ----------
        path : launchctl.linear.linearize.LinearPath
            The linear models along the flight.
        req : launchctl.design.requirements.MarginRequirements, optional
            Margin requirements (default: ``MarginRequirements()``).
        loop_config : launchctl.design.loops.LoopConfig, optional
            The loop delay (default 20 ms, second-order Pade).
        rule : launchctl.design.synthesis.PIDDesignRule, optional
            The loop-shaping rule of the surface, with ``rate_filter_s = 0`` (default
            :meth:`default_rule`).
        servo_bandwidth_rad_s : float, optional
            Servo bandwidth, rad/s (default: the one recorded in the path).
        max_deflection_rad : float, optional
            Cap of the switching gain k, rad (default: the nozzle limit recorded in the path).
        progress : callable, optional
            Called as ``progress(done, total)``, ``total = 2 n`` for ``n`` slices.

        Returns
        -------
        launchctl.design.synthesis.DesignResult
            The ``uir`` schedule and its margins.
        """
        from launchctl.design.synthesis import design_uir

        return design_uir(path, req, loop_config, rule, servo_bandwidth_rad_s=servo_bandwidth_rad_s,
                          k_max=max_deflection_rad, progress=progress)


UIR = register(UIRLaw())


class UIRController(CompiledLawController):
    """The UIR law flying a ``uir`` schedule (``UIRController(schedule, u_max_rad)``)."""

    def __init__(self, schedule: Any, u_max_rad: float) -> None:
        super().__init__(UIR, schedule, u_max_rad)
