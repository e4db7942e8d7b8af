"""Attitude control laws as plug-ins: one :class:`ControlLaw` per law, found by name.

A law is a small object that says everything the toolkit needs to design it, analyse
it and fly it; nothing else in the package branches on a law's name. The built-in laws
are :mod:`launchctl.laws.pid` (PID with a filtered rate path) and
:mod:`launchctl.laws.uir` (Seshagiri and Khalil's conditional-integrator sliding mode).
A new law is a subclass of :class:`ControlLaw` registered with :func:`register` (in a
user's module or a test: no package file changes); ``docs/architecture.md`` has the
recipe and ``tests/test_law_plugin.py`` follows it with a PD law with a lead filter.

What a law declares (class attributes):

* ``name`` (registry key, e.g. ``"pid"``), ``title`` (for reports, e.g. ``"PID"``);
* ``param_names`` and ``param_units``: its per-loop parameters, SI; ``param_rules``
  (``">= 0"`` or ``"> 0"`` per parameter) checked on every schedule;
* ``fcs_code``: the compiled law of :mod:`launchctl.core.fcs` that flies it, or None
  (then :meth:`ControlLaw.update` flies it from Python, through the simulator's hook
  path: slower, the same loop);
* ``n_state``: the length of its flight state.

What it provides (methods):

* :meth:`ControlLaw.update`: one flight-computer update of the three loops from the
  body-axis attitude and rate errors (the loop signs and the nozzle wiring are the
  toolkit's, :func:`launchctl.core.fcs.fcs_step`);
* :meth:`ControlLaw.flown_matrices`: the law of one loop as flown, a state space from
  (attitude error, rate error) to the loop output (the flown-loop analysis,
  :mod:`launchctl.design.flown`), and :meth:`ControlLaw.state_path_delay_s`;
* :meth:`ControlLaw.attitude_matrices`, :meth:`ControlLaw.transfer_functions` and
  :meth:`ControlLaw.reference_tf`: the same law for the single-channel "attitude loop
  alone" view (:mod:`launchctl.design.loops`);
* :meth:`ControlLaw.design`: its design rule on a linear path, returning a
  :class:`launchctl.design.synthesis.DesignResult`.

The registry holds instances; :func:`get_law` raises a :class:`~launchctl.errors.ConfigError`
naming the known laws for an unknown name.
"""

from __future__ import annotations

from launchctl.laws.base import ControlLaw, get_law, law_names, register, unregister
from launchctl.laws.pid import PID
from launchctl.laws.uir import UIR

__all__ = ["ControlLaw", "PID", "UIR", "get_law", "law_names", "register", "unregister"]
