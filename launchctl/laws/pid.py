"""PID with a filtered rate path and clamping anti-windup (compiled: ``fcs.FCS_PID``).

``u = kp e + ki int(e) + kd LPF_tf(omega_ref - omega)``, limited to the nozzle authority;
the integrator is clamped (not updated) while the output is saturated in the direction
of the error (:func:`launchctl.core.fcs.pid_update`). Parameters per loop: kp (rad/rad),
ki (rad/(rad s)), kd (rad/(rad/s)), tf (s). Design rule: loop shaping on the frozen-time
models (:func:`launchctl.design.synthesis.design_pid`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from launchctl.core.codes import FCS_PID
from launchctl.laws.base import CompiledLawController, ControlLaw, Matrices, Polynomial, register


class PIDLaw(ControlLaw):
    """The PID law (see the module docstring)."""

    name = "pid"
    title = "PID"
    param_names = ("kp", "ki", "kd", "tf")
    param_units = ("rad/rad", "rad/(rad s)", "rad/(rad/s)", "s")
    param_rules = (">= 0", ">= 0", ">= 0", ">= 0")
    fcs_code = FCS_PID
    #: ``[I_x, I_y, I_z, D_x, D_y, D_z, initialised]``
    n_state = 7
    plot_style = {"ls": "-", "marker": "."}
    plot_ls_alt = ":"

    def controller(self, schedule: Any, u_max_rad: float) -> PIDController:
        """The compiled PID flight object for ``schedule``.

        Parameters
        ----------
        schedule : launchctl.flight.control.GainSchedule
            A ``pid`` gain schedule.
        u_max_rad : float
            Nozzle deflection limit, rad (> 0).

        Returns
        -------
        PIDController
            The controller.
        """
        return PIDController(schedule, u_max_rad)

    def flown_matrices(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """States ``integral`` (rad s) and ``rate_filter`` (rad/s; absent when ``tf = 0``).

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``kp, ki, kd, tf`` of the loop.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            State space from (attitude error rad, rate error rad/s) to the loop output
            (rad): ``u = kp e + ki integral + kd rate_filter`` (``kd de`` directly when
            ``tf = 0``).
        state_names : list of str
            ``["integral", "rate_filter"]`` or ``["integral"]``.
        """
        kp, ki, kd, tf = (float(v) for v in np.asarray(g, dtype=float))
        if tf > 0:
            return (np.array([[0.0, 0.0], [0.0, -1.0 / tf]]), np.array([[1.0, 0.0], [0.0, 1.0 / tf]]),
                    np.array([[ki, kd]]), np.array([[kp, 0.0]]), ["integral", "rate_filter"])
        return (np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[ki]]), np.array([[kp, kd]]), ["integral"])

    def state_path_delay_s(self, hold_s: float, latency_s: float) -> float:
        """The integral and the rate filter are updated with the current sample before use
        (``z/(z - 1)``, ``z/(z - a)``): a half-period lead that cancels the hold.

        Parameters
        ----------
        hold_s : float
            Delay of the zero-order hold, s (half the flight-computer period).
        latency_s : float
            Sensor latency, s.

        Returns
        -------
        float
            ``latency_s``, s.
        """
        return float(max(0.0, hold_s + -hold_s) + latency_s)

    def attitude_matrices(self, g: np.ndarray) -> Matrices:
        """``kp e + ki int(e) + kd x_f`` with ``tf dx_f/dt = de - x_f``; the integral only
        when ``ki > 0``, the filter only when ``tf > 0``.

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``kp, ki, kd, tf`` of the loop.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            State space from (attitude error rad, rate error rad/s) to the loop output
            (rad), shapes (n, n), (n, 2), (1, n), (1, 2) with n = 0, 1 or 2.
        """
        kp, ki, kd, tf = (float(v) for v in g)
        b: list[list[float]] = []
        c: list[float] = []
        d = [kp, 0.0]
        if ki > 0:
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
        return A, np.array(b, dtype=float).reshape(n, 2), np.array(c, dtype=float).reshape(1, n), np.array([d])

    def transfer_functions(self, g: np.ndarray) -> tuple[Polynomial, Polynomial]:
        """``kp + ki/s`` on the attitude error, ``kd/(tf s + 1)`` on the rate error.

        Parameters
        ----------
        g : numpy.ndarray (4,)
            ``kp, ki, kd, tf`` of the loop.

        Returns
        -------
        c_theta, c_omega : tuple of (list of float, list of float)
            ``(num, den)`` (highest power first) from the attitude error and from the rate
            error to the loop output; the integral only when ``ki > 0``, the filter only
            when ``tf > 0``.
        """
        kp, ki, kd, tf = (float(v) for v in g)
        c_th = ([kp, ki], [1.0, 0.0]) if ki > 0 else ([kp], [1.0])
        c_om = ([kd], [tf, 1.0]) if tf > 0 else ([kd], [1.0])
        return c_th, c_om

    def from_pid(self, kp: float, ki: float, kd: float, tf_s: float, max_deflection_rad: float) -> tuple[float, ...]:
        """The PID itself: ``(kp, ki, kd, tf)``.

        Parameters
        ----------
        kp, ki, kd : float
            PID gains (rad/rad, 1/s per rad, s).
        tf_s : float
            Derivative filter time constant, s.
        max_deflection_rad : float
            Nozzle limit, rad (not used).

        Returns
        -------
        tuple of float
            ``(kp, ki, kd, tf_s)``.
        """
        return (kp, ki, kd, tf_s)

    def default_rule(self) -> Any:
        """The default loop-shaping rule.

        Returns
        -------
        launchctl.design.synthesis.PIDDesignRule
            ``PIDDesignRule()`` with its defaults.
        """
        from launchctl.design.synthesis import PIDDesignRule

        return PIDDesignRule()

    def design(self, path: Any, req: Any = None, loop_config: Any = None, rule: Any = None, *,
               servo_bandwidth_rad_s: float | None = None, max_deflection_rad: float | None = None,
               progress: Any = None) -> Any:
        """Loop shaping (:func:`launchctl.design.synthesis.design_pid`).

        Parameters
        ----------
        path : launchctl.linear.linearize.LinearPath
            The linear models along the flight.
        req : launchctl.design.requirements.MarginRequirements, optional
            Margin requirements (default: ``MarginRequirements()``).
        loop_config : launchctl.design.loops.LoopConfig, optional
            The loop delay (default 20 ms, second-order Pade).
        rule : launchctl.design.synthesis.PIDDesignRule, optional
            The loop-shaping rule (default ``PIDDesignRule()``).
        servo_bandwidth_rad_s : float, optional
            Servo bandwidth, rad/s (default: the one recorded in the path).
        max_deflection_rad : float, optional
            Not used by the PID rule.
        progress : callable, optional
            Called as ``progress(done, total)``, ``total = 2 n`` for ``n`` slices.

        Returns
        -------
        launchctl.design.synthesis.DesignResult
            The smoothed ``pid`` schedule and its margins.
        """
        from launchctl.design.synthesis import design_pid

        return design_pid(path, req, loop_config, rule, servo_bandwidth_rad_s=servo_bandwidth_rad_s, progress=progress)


PID = register(PIDLaw())


class PIDController(CompiledLawController):
    """The PID law flying a ``pid`` schedule (``PIDController(schedule, u_max_rad)``)."""

    def __init__(self, schedule: Any, u_max_rad: float) -> None:
        super().__init__(PID, schedule, u_max_rad)
