"""A Ctrl-C whose KeyboardInterrupt is dropped by a ctypes callback still stops the command
(:mod:`launchctl.interrupt`).

The failure it fixes was seen in the CI's clean clone: SIGINT landed while numba compiled
(llvmlite calls back into Python through ctypes), Python printed "Exception ignored on
calling ctypes callback function" and dropped the KeyboardInterrupt, and ``lvctl
montecarlo run`` went on to exit 0 (or 2 on the half-compiled function) instead of 130.
Here the same mechanism is reproduced without numba: libc's ``qsort`` calls a Python
comparator through ctypes, and the comparator sends SIGINT to its own process.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

import pytest

from launchctl import interrupt
from launchctl.apps import cli

#: the expected "Exception ignored on calling ctypes callback function" of the dropped interrupt
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

_CMP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))


@pytest.fixture(autouse=True)
def python_sigint():
    """Python's own SIGINT handler for each test, as in a terminal: a test run started in the
    background of a non-interactive shell inherits SIGINT ignored (POSIX), and then neither
    Python nor :func:`launchctl.interrupt.watching` installs a handler."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_an_ignored_sigint_is_left_ignored():
    """A process started with SIGINT ignored (nohup, a background job) keeps it so: the
    watch installs nothing."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with interrupt.watching():
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def _sigint_inside_a_ctypes_callback() -> None:
    """SIGINT delivered while Python runs a ctypes callback: its exception is dropped."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    sent = []

    def cmp(a, b):
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs at one of these bytecodes
                pass
        return a[0] - b[0]

    arr = (ctypes.c_int * 4)(3, 1, 2, 0)
    libc.qsort(arr, 4, ctypes.sizeof(ctypes.c_int), _CMP(cmp))
    assert sent  # (the comparator whose exception was dropped returned 0: the order is not asserted)


def test_the_mechanism_drops_the_interrupt_without_the_watch():
    """The premise: with Python's own handler the KeyboardInterrupt is lost (no exception
    leaves the call), so nothing would stop the command."""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    _sigint_inside_a_ctypes_callback()  # returns normally: the Ctrl-C is gone
    assert not interrupt.requested()


def test_a_dropped_interrupt_is_recorded_and_raised_at_the_next_check():
    with interrupt.watching() as ev:
        _sigint_inside_a_ctypes_callback()  # dropped again...
        assert ev.is_set() and interrupt.requested()  # ...but recorded
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    # the record ends with the watch: a campaign flown later from Python is not stopped by it
    assert not interrupt.requested()
    interrupt.check()


def test_an_ordinary_interrupt_still_raises_at_once():
    with interrupt.watching(), pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10**6):
            pass


def test_a_program_with_its_own_handler_keeps_it():
    seen = []
    old = signal.signal(signal.SIGINT, lambda s, f: seen.append(s))
    try:
        with interrupt.watching():
            assert signal.getsignal(signal.SIGINT) is not interrupt._handler
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
        assert seen == [signal.SIGINT] and not interrupt.requested()
    finally:
        signal.signal(signal.SIGINT, old)


def test_the_command_line_exits_130_when_the_interrupt_was_dropped(monkeypatch, capsys):
    """A command during which the Ctrl-C was dropped ends with exit 130 and the one
    interrupt line, not with its own exit status 0."""
    def fake_simulate(a):
        _sigint_inside_a_ctypes_callback()
        return 0

    monkeypatch.setattr(cli, "_cmd_simulate", fake_simulate)
    assert cli.main(["simulate"]) == cli.EXIT_INTERRUPTED == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lvctl: interrupted (Ctrl-C)"), err


def test_a_failure_after_a_dropped_interrupt_is_reported_as_the_interrupt(monkeypatch, capsys):
    """The half-compiled function fails after the dropped Ctrl-C: exit 130 (the user's
    Ctrl-C), not 2 (bad input)."""
    def fake_simulate(a):
        _sigint_inside_a_ctypes_callback()
        raise RuntimeError("the compiled function is broken")

    monkeypatch.setattr(cli, "_cmd_simulate", fake_simulate)
    assert cli.main(["simulate"]) == 130
    assert "interrupted (Ctrl-C)" in capsys.readouterr().err


def test_the_dropped_interrupt_prints_no_traceback_but_other_dropped_errors_do(capsys):
    """Under the watch the dropped KeyboardInterrupt is recorded, not printed (the command's
    one interrupt line is its only word); another exception a callback drops still is."""
    import sys

    seen = []
    hook, sys.unraisablehook = sys.unraisablehook, lambda u: seen.append(type(u.exc_value).__name__)
    try:
        with interrupt.watching():
            _sigint_inside_a_ctypes_callback()
            libc = ctypes.CDLL(ctypes.util.find_library("c"))

            def bad(a, b):
                raise ValueError("a real bug in a callback")

            arr = (ctypes.c_int * 2)(1, 0)
            libc.qsort(arr, 2, ctypes.sizeof(ctypes.c_int), _CMP(bad))
    finally:
        sys.unraisablehook = hook
    assert seen == ["ValueError"]
