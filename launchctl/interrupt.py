"""Ctrl-C that is not lost in compiled code.

Python raises :class:`KeyboardInterrupt` at the next bytecode its main thread runs after
SIGINT. When that bytecode is a ctypes callback (llvmlite calls back into Python while
numba compiles, which happens on the first flight of a fresh install), the exception is
printed as "Exception ignored on calling ctypes callback function" and dropped: the
command then runs on as if Ctrl-C had not been pressed (a campaign of 12 runs finished
and exited 0), or fails on the half-compiled function (exit 2). Seen in the CI's clean
clone, where every compile is a first one.

:func:`watching` installs a SIGINT handler that raises as Python's does and also records
the request. The command line checks the record at the end and when an error ends the
command (:mod:`launchctl.apps.cli`), and long loops call :func:`check` at safe points
(after each stored run of a campaign), so a swallowed Ctrl-C still stops the command with
exit 130 at the next such point.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

_requested = threading.Event()


def requested() -> bool:
    """True when Ctrl-C was pressed under :func:`watching` (even if its exception was lost).

    Returns
    -------
    bool
        Whether SIGINT was recorded inside the current :func:`watching` block.
    """
    return _requested.is_set()


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if Ctrl-C was pressed under :func:`watching`; a safe
    point of a long loop calls it."""
    if _requested.is_set():
        raise KeyboardInterrupt


def _handler(signum: int, frame: object) -> None:
    _requested.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def watching() -> Iterator[threading.Event]:
    """Record Ctrl-C while the block runs (the event is set on SIGINT), and raise it as
    Python does. Only in the main thread, and only where SIGINT has Python's default
    handler (a program that set its own keeps it); the previous handler is restored on exit.
    The record ends with the block (read it inside). The KeyboardInterrupt a ctypes callback
    drops is not printed (it is recorded instead); any other exception such a callback drops
    is printed as before.

    Yields
    ------
    threading.Event
        The record of the request: set when SIGINT arrives inside the block, cleared on exit.
    """
    _requested.clear()
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield _requested
        return
    previous = signal.signal(signal.SIGINT, _handler)
    hook = sys.unraisablehook

    def quiet(unraisable: Any) -> None:  # the dropped interrupt is recorded: no traceback for it
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            hook(unraisable)

    sys.unraisablehook = quiet
    try:
        yield _requested
    finally:
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = hook
        _requested.clear()  # a later campaign flown from Python, outside any watch, is not stopped by it
