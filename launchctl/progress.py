"""Progress of the long steps on stderr, drawn by tqdm.

:func:`progress_bar` gives a :class:`tqdm.tqdm` set up the same way for every long step
(a Monte Carlo campaign, the flights of ``lvctl target``): on a terminal, tqdm's bar
(redrawn at most every 0.1 s) with the count, the rate and the time left; on anything
else (a file, a pipe, a CI log), one plain line every ``line_interval_s`` seconds (and at
the end), e.g.::

    campaign campaign_pid: 2/20 runs (10%), 0.52 runs/s, 00:04 elapsed, 00:35 left
    target: 41 flights, 8.13 flights/s, 00:05 elapsed

(a step whose length is not known in advance, such as an iterative solve, has no time left).
:class:`Steps` makes the bar of a step that reports ``(done, total)``; :class:`Phases` one bar
per named phase of a step made of several (the joint design: its rounds' attitude laws,
guidance search and final check).

Nothing is drawn during the first :data:`DELAY_S` seconds of a step (a short step
prints nothing). ``enabled=False`` (the commands' ``--quiet``) draws nothing. The bar writes to
``sys.stderr`` as it is when the bar is made, so that a caller's redirection applies.
"""

from __future__ import annotations

import os
import sys
from typing import IO, Any

#: seconds between two progress lines when stderr is not a terminal
LINE_INTERVAL_S = 5.0
#: a step shorter than this (s) draws nothing: progress is for the long steps (issue 15:
#: "every step longer than about 2 s"), and a command that fails at once prints its one
#: error line alone
#: (the environment variable ``LAUNCHCTL_PROGRESS_DELAY_S`` sets another, e.g. 0 in tests)
DELAY_S = 2.0

# the rate always as items per second (tqdm's rate_fmt turns into s/item below 1 item/s)
# (``{postfix}``: ", " and the bar's note, e.g. the design's candidate; empty without one)
_LINE_FORMAT = ("{desc}: {n_fmt}/{total_fmt}{unit} ({percentage:.0f}%), {rate_noinv_fmt}, {elapsed} elapsed, "
                "{remaining} left{postfix}")
#: the same without a known total (an iterative solve): no fraction, no time left
_LINE_FORMAT_OPEN = "{desc}: {n_fmt}{unit}, {rate_noinv_fmt}, {elapsed} elapsed{postfix}"
#: tqdm's bar with the rate as items per second
_BAR_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_noinv_fmt}{postfix}]"
_BAR_FORMAT_OPEN = "{desc}: {n_fmt}{unit} [{elapsed}, {rate_noinv_fmt}{postfix}]"


class _Lines:
    """The file tqdm writes to off a terminal: each redraw (``\\r`` + status) becomes one line."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.encoding = getattr(stream, "encoding", None) or "utf-8"
        self._last = ""

    def write(self, s: str) -> int:
        line = " ".join(s.split())  # no carriage return, no padding
        if line and line != self._last:  # the closing redraw repeats the last line
            self.stream.write(line + "\n")
            self._last = line
        return len(s)

    def flush(self) -> None:
        self.stream.flush()


def progress_bar(total: int | None, desc: str, unit: str, *, initial: int = 0, enabled: bool = True,
                 stream: IO[str] | None = None, line_interval_s: float = LINE_INTERVAL_S,
                 delay_s: float | None = None) -> Any:
    """A tqdm progress bar of ``total`` items (``unit``, plural: "runs"), ``initial`` done already.

    Parameters
    ----------
    total, initial : int or None, int
        Items in all, and already done (a resumed campaign): the rate and the time left
        count only the items done here. ``total=None``: not known in advance (the
        flights of an iterative solve): the count and the rate, without a time left.
    desc, unit : str
        The label and the unit of the items.
    enabled : bool, default True
        False: nothing is drawn (``tqdm(disable=True)``; ``update`` and ``close`` still work).
    stream : file-like or None
        Where to draw (default ``sys.stderr``). A terminal gets the bar, anything else
        a line every ``line_interval_s`` seconds.
    line_interval_s : float, default LINE_INTERVAL_S
        Least time between two plain lines when ``stream`` is not a terminal, s.
    delay_s : float or None
        Nothing is drawn before this many seconds (default :data:`DELAY_S`, or
        ``LAUNCHCTL_PROGRESS_DELAY_S``); 0: at once.

    Returns
    -------
    tqdm.tqdm
        The bar; the caller calls ``update`` and ``close`` (or uses it as a context manager).
    """
    from tqdm import tqdm

    if delay_s is None:
        try:
            delay_s = float(os.environ.get("LAUNCHCTL_PROGRESS_DELAY_S", DELAY_S))
        except ValueError:
            delay_s = DELAY_S

    out = sys.stderr if stream is None else stream
    isatty = getattr(out, "isatty", None)
    tty = bool(isatty()) if callable(isatty) else False
    common: dict[str, Any] = {"total": total, "initial": initial, "desc": desc, "unit": " " + unit,
                              "disable": not enabled, "leave": True, "delay": float(delay_s)}
    if tty:
        try:
            cols = os.get_terminal_size(out.fileno()).columns
        except (AttributeError, OSError, ValueError):
            cols = 0
        # a terminal that reports no width (a bare pty) gets 80 columns, not an empty bar
        width: dict[str, Any] = {"dynamic_ncols": True} if cols > 0 else {"ncols": 80, "nrows": 24}
        return tqdm(file=out, mininterval=0.1, bar_format=_BAR_FORMAT if total is not None else _BAR_FORMAT_OPEN,
                    **width, **common)
    fmt = _LINE_FORMAT if total is not None else _LINE_FORMAT_OPEN
    return tqdm(file=_Lines(out), mininterval=float(line_interval_s), ascii=True, bar_format=fmt, **common)


class Steps:
    """Progress of work that knows its own size: ``steps(done, total)`` after each item.

    The bar (:func:`progress_bar`) is made at the first call, when the total is known
    (the slices of a linearization, the flights of a margin confirmation); use it as a
    context manager, or call :meth:`close`.
    """

    def __init__(self, desc: str, unit: str, *, enabled: bool = True) -> None:
        self.desc, self.unit, self.enabled = desc, unit, enabled
        self.bar: Any = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = progress_bar(int(total), self.desc, self.unit, enabled=self.enabled)
        self.bar.update(int(done) - self.bar.n)

    def close(self) -> None:
        """Close the bar, if one was made (a later call makes a new one)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Steps:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Phases:
    """Progress of work in named phases, one bar each: ``phases(phase, unit, done, total)``.

    The joint design (:func:`launchctl.design.system.design_to_fixed_point`) reports its
    phases through one callable: ``phase`` names the phase (``"round 1 guidance search"``;
    the bar reads ``"<prefix>: <phase>"``), ``unit`` its items (plural), ``done`` the items
    done so far and ``total`` their number (None: not known in advance, the count and the
    rate without a time left); ``note`` (optional) is shown after the rate (the candidate
    under test). A new phase closes the previous one's bar; a phase with a total closes its
    bar when ``done`` reaches it (later calls of that phase are ignored). Each bar is a
    :func:`progress_bar`: nothing for a phase shorter than its delay, nothing at all with
    ``enabled=False``. Use it as a context manager, or call :meth:`close`.
    """

    def __init__(self, prefix: str = "", *, enabled: bool = True) -> None:
        self.prefix, self.enabled = prefix, enabled
        self.bar: Any = None
        self.phase: str | None = None
        self._finished: str | None = None

    def __call__(self, phase: str, unit: str, done: int, total: int | None = None, note: str = "") -> None:
        if phase == self._finished:
            return
        if self.bar is None or phase != self.phase:
            self.close()
            self.phase, self._finished = phase, None
            desc = f"{self.prefix}: {phase}" if self.prefix else phase
            self.bar = progress_bar(None if total is None else int(total), desc, unit, enabled=self.enabled)
        if note:
            self.bar.set_postfix_str(note, refresh=False)
        self.bar.update(int(done) - self.bar.n)
        if total is not None and int(done) >= int(total):
            self.close()
            self._finished = phase

    def close(self) -> None:
        """Close the current phase's bar, if any, and forget the phase."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        self.phase = None

    def __enter__(self) -> Phases:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
