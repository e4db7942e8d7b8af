"""The control-law protocol, its registry and the two flight objects (compiled, Python).

See :mod:`launchctl.laws` for what a law declares and provides.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from launchctl.errors import ConfigError

if TYPE_CHECKING:  # annotations only: the schedule and the design layer sit above the laws
    from launchctl.flight.control import GainSchedule
    from launchctl.flight.sim import Kernel

#: The loops of every law: x (Phi) -> xi, y (Theta) -> zeta, z (Psi) -> zeta_diff.
LOOPS = ("x", "y", "z")
#: The sign of each loop's output on its nozzle command (:func:`launchctl.core.fcs.fcs_step`:
#: a positive loop output makes a positive body moment).
LOOP_SIGNS = (1.0, -1.0, -1.0)
#: Rules a law's parameter may declare (``param_rules``).
PARAM_RULES = (">= 0", "> 0", "any")

Matrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Polynomial = tuple[list[float], list[float]]


class ControlLaw:
    """An attitude control law (subclass it; see :mod:`launchctl.laws`).

    Subclasses set the class attributes and implement :meth:`flown_matrices` (and
    :meth:`update` when ``fcs_code`` is None); the single-channel view's blocks default
    to the flown realization, the design rule to "none" (a law without a rule is flown
    and analysed with schedules given to it).
    """

    name: ClassVar[str] = ""
    title: ClassVar[str] = ""
    param_names: ClassVar[tuple[str, ...]] = ()
    param_units: ClassVar[tuple[str, ...]] = ()
    param_rules: ClassVar[tuple[str, ...]] = ()
    fcs_code: ClassVar[int | None] = None
    n_state: ClassVar[int] = 0
    #: Line style of the law in the reports' plots (matplotlib keywords).
    plot_style: ClassVar[dict[str, Any]] = {"ls": "-", "marker": ""}
    #: Second line style of the law (the y channel where the x channel uses ``plot_style``).
    plot_ls_alt: ClassVar[str] = "-."

    # ------------------------------------------------------------------ parameters
    @property
    def n_params(self) -> int:
        """Parameters per loop."""
        return len(self.param_names)

    @property
    def units(self) -> dict[str, str]:
        """``{parameter: SI unit}``."""
        return dict(zip(self.param_names, self.param_units, strict=True))

    def check_gains(self, gains: np.ndarray) -> None:
        """Raise :class:`ConfigError` naming ``gains.<loop>.<param>`` and its rule when a
        value of ``gains[loop, param, i]`` breaks the parameter's rule or is not finite.

        Parameters
        ----------
        gains : numpy.ndarray (3, n_params, n)
            A schedule's parameters per loop (x, y, z), parameter and time, in the units
            of ``param_units``.

        Raises
        ------
        ConfigError
            A value is not finite or breaks its parameter's rule (``param_rules``).
        """
        for lp, ln in enumerate(LOOPS):
            for k, (nm, rule) in enumerate(zip(self.param_names, self.param_rules, strict=True)):
                v = gains[lp, k]
                key = f"gains.{ln}.{nm}"
                if not np.all(np.isfinite(v)):
                    raise ConfigError(f"{key} must be finite")
                if rule == ">= 0" and np.any(v < 0):
                    raise ConfigError(f"{key} must be >= 0, got {v.min():g}")
                if rule == "> 0" and np.any(v <= 0):
                    raise ConfigError(f"{key} must be > 0, got {v.min():g}")

    # ------------------------------------------------------------------ flight
    def controller(self, schedule: GainSchedule, u_max_rad: float) -> LawController:
        """The flight object of this law for ``schedule``, limited to ``u_max_rad`` (rad).

        Parameters
        ----------
        schedule : launchctl.flight.control.GainSchedule
            A gain schedule of this law.
        u_max_rad : float
            Nozzle deflection limit, rad (> 0).

        Returns
        -------
        LawController
            A :class:`CompiledLawController` when the law has an ``fcs_code``, else a
            :class:`PythonLawController`.

        Raises
        ------
        ConfigError
            The schedule is of another law, or ``u_max_rad`` is not a positive number.
        """
        if self.fcs_code is not None:
            return CompiledLawController(self, schedule, u_max_rad)
        return PythonLawController(self, schedule, u_max_rad)

    def update(self, gains: np.ndarray, u_max_rad: float, dt_s: float, err: np.ndarray,
               state: np.ndarray) -> np.ndarray:
        """One update of the three loops (the Python flight of a law with no ``fcs_code``).

        Parameters
        ----------
        gains : numpy.ndarray (3, n_params)
            The parameters of each loop at this time.
        u_max_rad : float
            The nozzle limit, rad.
        dt_s : float
            The flight-computer period, s.
        err : numpy.ndarray (6,)
            Body-axis attitude errors (x, y, z; rad) then rate errors (rad/s), as
            :func:`launchctl.core.fcs.attitude_error_body` computes them.
        state : numpy.ndarray (n_state,)
            The law's state, updated in place.

        Returns
        -------
        numpy.ndarray (3,)
            The loop outputs ``u_x, u_y, u_z`` (rad); the toolkit applies the loop signs.
        """
        raise NotImplementedError(f"the {self.name} law has no compiled code and no Python update")

    # ------------------------------------------------------------------ linear blocks
    def flown_matrices(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """One loop's law as flown: ``(A, B, C, D, state_names)`` from (attitude error rad,
        rate error rad/s) to the loop output (rad); ``g`` the loop's parameters.

        Parameters
        ----------
        g : numpy.ndarray (n_params,)
            The loop's parameters, in the units of ``param_units``.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            The state space, shapes (n, n), (n, 2), (1, n), (1, 2), inputs (attitude error,
            rate error), output the loop output.
        state_names : list of str
            The names of its n states.
        """
        raise NotImplementedError

    def state_path_delay_s(self, hold_s: float, latency_s: float) -> float:
        """Delay of the path through the law's own states (integrators, filters), s.

        Default: a law whose states are updated after use (forward Euler), a whole period
        (twice the hold) plus the latency. See
        :meth:`launchctl.design.flown.FlownLoopConfig.state_path_delay_s`.

        Parameters
        ----------
        hold_s : float
            Delay of the zero-order hold, s (half the flight-computer period).
        latency_s : float
            Sensor latency, s.

        Returns
        -------
        float
            The delay of the path through the law's states, s.
        """
        return float(2.0 * hold_s + latency_s)

    def attitude_matrices(self, g: np.ndarray) -> Matrices:
        """The 1 x 2 law of the attitude-loop-alone view (default: the flown realization).

        Parameters
        ----------
        g : numpy.ndarray (n_params,)
            The loop's parameters.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            State space from (attitude error rad, rate error rad/s) to the loop output
            (rad), shapes (n, n), (n, 2), (1, n), (1, 2).
        """
        a, b, c, d, _ = self.flown_matrices(g)
        return a, b, c, d

    def transfer_functions(self, g: np.ndarray) -> tuple[Polynomial, Polynomial] | None:
        """``((num, den) from the attitude error, (num, den) from the rate error)``, or None
        (then built from :meth:`attitude_matrices`).

        Parameters
        ----------
        g : numpy.ndarray (n_params,)
            The loop's parameters.

        Returns
        -------
        tuple of two (num, den) or None
            Polynomial coefficients (highest power first, lists of float) of the law's
            transfer functions from the attitude error and from the rate error to the loop
            output; the default is None.
        """
        return None

    def reference_tf(self, g: np.ndarray) -> Polynomial | None:
        """How the attitude reference enters the law, ``(num, den)``; None: as the error.

        Parameters
        ----------
        g : numpy.ndarray (n_params,)
            The loop's parameters.

        Returns
        -------
        (num, den) or None
            Transfer function from the attitude reference to the loop output (polynomial
            coefficients, highest power first); the default is None.
        """
        return None

    # ------------------------------------------------------------------ design
    def from_pid(self, kp: float, ki: float, kd: float, tf_s: float, max_deflection_rad: float) -> tuple[float, ...]:
        """This law's parameters for one loop of the hand-tuned default schedule
        (:func:`launchctl.flight.guidance.default_gains`), from the PID that places that loop's
        rigid-body poles.

        Parameters
        ----------
        kp : float
            Proportional gain, rad of nozzle per rad of attitude error.
        ki : float
            Integral gain, 1/s per rad.
        kd : float
            Derivative gain, s.
        tf_s : float
            Time constant of the derivative filter, s.
        max_deflection_rad : float
            The nozzle's deflection limit, rad.

        Returns
        -------
        tuple of float
            The law's parameters, in :attr:`param_names` order.

        Raises
        ------
        ConfigError
            By default: the law has no hand-tuned default (design it, or give a gains file).
        """
        raise ConfigError(f"control law {self.name!r} has no hand-tuned default schedule: design one "
                          f"(lvctl design) or give a gains file")

    def default_rule(self) -> Any:
        """The design rule used when none is given (None: the law has no rule).

        Returns
        -------
        object or None
            The law's default rule (e.g. a :class:`launchctl.design.synthesis.PIDDesignRule`);
            the default is None.
        """
        return None

    def design(self, path: Any, req: Any = None, loop_config: Any = None, rule: Any = None, *,
               servo_bandwidth_rad_s: float | None = None, max_deflection_rad: float | None = None,
               progress: Any = None) -> Any:
        """Design a schedule on ``path``: a :class:`launchctl.design.synthesis.DesignResult`.

        ``progress`` (optional): called as ``progress(done, total)`` as the design goes (the
        built-in laws: ``2 n`` steps for ``n`` slices, each slice designed then analysed);
        a law may leave it out of its signature (:func:`launchctl.design.system.design_law`
        then reports the law's steps when it is done).

        Parameters
        ----------
        path : launchctl.linear.linearize.LinearPath
            The linear models along the flight.
        req : launchctl.design.requirements.MarginRequirements, optional
            Margin requirements (the rule's default when None).
        loop_config : launchctl.design.loops.LoopConfig, optional
            The loop delay model (the rule's default when None).
        rule : object, optional
            The design rule (:meth:`default_rule` when None).
        servo_bandwidth_rad_s : float, optional
            Servo bandwidth, rad/s (default: the one recorded in the path).
        max_deflection_rad : float, optional
            Nozzle deflection limit, rad (default: the one recorded in the path).
        progress : callable, optional
            Called as ``progress(done, total)``.

        Returns
        -------
        launchctl.design.synthesis.DesignResult
            The designed schedule and its margins.

        Raises
        ------
        ConfigError
            Always, in the base class: the law has no design rule.
        """
        raise ConfigError(f"the {self.name} law has no design rule: give it a gain schedule")

    def __repr__(self) -> str:
        return f"<control law {self.name!r}: {', '.join(self.param_names)}>"


# ---------------------------------------------------------------------- flight objects
class LawController:
    """A law flying a schedule: explicit ``state`` and a Python :meth:`step`."""

    def __init__(self, law: ControlLaw, schedule: GainSchedule, u_max_rad: float) -> None:
        if schedule.law != law.name:
            raise ConfigError(f"a {law.title or law.name} controller needs a '{law.name}' gain schedule, "
                              f"got '{schedule.law}'")
        if not (isinstance(u_max_rad, int | float) and math.isfinite(u_max_rad) and u_max_rad > 0):
            raise ConfigError(f"u_max_rad must be > 0, got {u_max_rad!r}")
        self.law_plugin = law
        self.law = law.name
        self.schedule = schedule
        self.u_max_rad = float(u_max_rad)
        self.state = np.zeros(max(1, law.n_state))

    def reset(self) -> None:
        """Zero the internal state."""
        self.state[:] = 0.0

    def step(self, t: float, meas: Sequence[float], ref: Sequence[float], dt: float) -> np.ndarray:
        """One update: nozzle commands (xi_cmd, zeta_cmd, zeta_diff), rad.

        Parameters
        ----------
        t : float
            Time, s.
        meas, ref : 6 floats
            (psi, theta, phi, p, q, r) measured and (psi, theta, phi, dpsi, dtheta, dphi)
            reference, rad and rad/s.
        dt : float
            Flight-computer period, s.

        Returns
        -------
        numpy.ndarray (3,)
            Nozzle commands ``(xi_cmd, zeta_cmd, zeta_diff)``, rad.
        """
        raise NotImplementedError


class CompiledLawController(LawController):
    """A law with compiled code (``fcs_code``): flown inside the compiled loop."""

    def __init__(self, law: ControlLaw, schedule: GainSchedule, u_max_rad: float) -> None:
        super().__init__(law, schedule, u_max_rad)
        assert law.fcs_code is not None
        self.code = int(law.fcs_code)
        self._cparams = schedule.pack(self.u_max_rad)

    def step(self, t: float, meas: Sequence[float], ref: Sequence[float], dt: float) -> np.ndarray:
        """One update by the compiled law (:func:`launchctl.core.fcs.fcs_step`), from zero commands.

        Parameters
        ----------
        t, meas, ref, dt
            As in :meth:`LawController.step`.

        Returns
        -------
        numpy.ndarray (3,)
            Nozzle commands ``(xi_cmd, zeta_cmd, zeta_diff)``, rad; ``state`` is updated.
        """
        # the compiled code is imported when a law flies (a fast command-line start)
        from launchctl.core import fcs

        cmd = np.zeros(3)
        fcs.fcs_step(self.code, self._cparams, self.state, float(t), float(dt),
                     np.asarray(meas, dtype=float), np.asarray(ref, dtype=float), cmd)
        return cmd

    def kernel(self) -> Kernel:
        """Pack for the simulator (its state starts from a copy of ``state``).

        Returns
        -------
        launchctl.flight.sim.Kernel
            The law's code, a copy of its parameter array ``cparams`` and of its state.
        """
        from launchctl.flight.sim import Kernel

        return Kernel(self.code, self._cparams.copy(), self.state.copy(), self.law)

    def add_bending_filter(self, bending_filter: Any) -> None:
        """Run the scheduled bending filters (:class:`launchctl.flight.bending_filter.BendingFilter`)
        on this law's commands, in the compiled flight computer (issue 17): the law's code
        becomes :data:`launchctl.core.codes.FCS_FILTERED` around its own.

        Parameters
        ----------
        bending_filter : launchctl.flight.bending_filter.BendingFilter
            The filter schedule; its packed table is appended to the parameters and its
            ``n_state`` zero states to ``state``.

        Raises
        ------
        ConfigError
            The controller already has bending filters.
        """
        from launchctl.core.codes import FCS_FILTERED

        if self.code == FCS_FILTERED:
            raise ConfigError("this controller already has bending filters")
        fp = bending_filter.pack()
        self._cparams = np.concatenate([[float(self.code), float(self._cparams.size), float(self.state.size)],
                                        self._cparams, fp])
        self.state = np.concatenate([self.state, np.zeros(bending_filter.n_state)])
        self.code = FCS_FILTERED
        self.bending_filter = bending_filter


class PythonLawController(LawController):
    """A law without compiled code: :meth:`ControlLaw.update` at each flight-computer step.

    The simulator flies it through its hook path (:meth:`update`, with the period taken
    from the times it is called at); the estimating flight computer calls :meth:`step`.
    """

    def __init__(self, law: ControlLaw, schedule: GainSchedule, u_max_rad: float) -> None:
        super().__init__(law, schedule, u_max_rad)
        self._t_last: float | None = None

    def reset(self) -> None:
        """Zero the internal state and forget the time of the last call."""
        super().reset()
        self._t_last = None

    def step(self, t: float, meas: Sequence[float], ref: Sequence[float], dt: float) -> np.ndarray:
        """One update by :meth:`ControlLaw.update` on the body-axis errors, gains at ``t``.

        Parameters
        ----------
        t : float
            Time, s (the schedule is evaluated there).
        meas, ref, dt
            As in :meth:`LawController.step`.

        Returns
        -------
        numpy.ndarray (3,)
            Nozzle commands ``(xi_cmd, zeta_cmd, zeta_diff)``, rad: the loop outputs times
            :data:`LOOP_SIGNS`.
        """
        from launchctl.core import fcs

        err = np.empty(6)
        fcs.attitude_error_body(np.asarray(meas, dtype=float), np.asarray(ref, dtype=float), err)
        u = np.asarray(self.law_plugin.update(self.schedule.at(float(t)), self.u_max_rad, float(dt), err,
                                              self.state), dtype=float)
        return np.array([LOOP_SIGNS[k] * float(u[k]) for k in range(3)])

    def update(self, t: float, meas: Sequence[float], ref: Sequence[float]) -> np.ndarray:
        """The simulator's hook: :meth:`step` with the period since the previous call.

        Parameters
        ----------
        t : float
            Time, s.
        meas, ref : 6 floats
            Measurement and reference, as in :meth:`step`.

        Returns
        -------
        numpy.ndarray (3,)
            Nozzle commands, rad (the first call uses a period of 0).
        """
        dt = 0.0 if self._t_last is None else float(t) - self._t_last
        self._t_last = float(t)
        return self.step(t, meas, ref, dt)


# ---------------------------------------------------------------------- registry
_REGISTRY: dict[str, ControlLaw] = {}


def register(law: ControlLaw, *, replace: bool = False) -> ControlLaw:
    """Add ``law`` to the registry under ``law.name`` (``replace`` an existing one).

    Parameters
    ----------
    law : ControlLaw
        The law instance.
    replace : bool
        Replace a law already registered under that name (default False: an error).

    Returns
    -------
    ControlLaw
        ``law`` itself.

    Raises
    ------
    ConfigError
        ``law`` is not a :class:`ControlLaw`; its name is not a lower-case identifier or
        is a command-line keyword (``both``, ``none``, ``all``); its parameter names,
        units and rules differ in length or are empty; a rule is not in
        :data:`PARAM_RULES`; or the name is taken and ``replace`` is False.
    """
    if not isinstance(law, ControlLaw):
        raise ConfigError(f"register() needs a ControlLaw instance, got {type(law).__name__}")
    name = law.name
    if not (isinstance(name, str) and name.isidentifier() and name.islower()):
        raise ConfigError(f"a control law's name must be a lower-case identifier, got {name!r}")
    if name in ("both", "none", "all"):
        raise ConfigError(f"a control law cannot be named {name!r} (a command-line keyword)")
    n = len(law.param_names)
    if n < 1 or len(law.param_units) != n or len(law.param_rules) != n:
        raise ConfigError(f"law {name}: param_names, param_units and param_rules must have the same "
                          f"length >= 1, got {n}, {len(law.param_units)}, {len(law.param_rules)}")
    bad = [r for r in law.param_rules if r not in PARAM_RULES]
    if bad:
        raise ConfigError(f"law {name}: param_rules must be among {PARAM_RULES}, got {bad[0]!r}")
    if name in _REGISTRY and not replace:
        raise ConfigError(f"a control law named {name!r} is already registered (pass replace=True)")
    _REGISTRY[name] = law
    return law


def unregister(name: str) -> None:
    """Remove a law from the registry (a test's plug-in).

    Parameters
    ----------
    name : str
        The law's name; an unknown name is ignored.
    """
    _REGISTRY.pop(name, None)


def get_law(name: str) -> ControlLaw:
    """The registered law called ``name``; :class:`ConfigError` naming the known ones.

    Parameters
    ----------
    name : str
        The law's name (e.g. ``"pid"``).

    Returns
    -------
    ControlLaw
        The registered instance.

    Raises
    ------
    ConfigError
        No law of that name (or ``name`` is not a string).
    """
    law = _REGISTRY.get(name) if isinstance(name, str) else None
    if law is None:
        raise ConfigError(f"controller must be one of {', '.join(repr(n) for n in _REGISTRY)}, got {name!r}")
    return law


def law_names() -> tuple[str, ...]:
    """The registered laws' names, in registration order (the built-ins first).

    Returns
    -------
    tuple of str
        The names.
    """
    return tuple(_REGISTRY)
