"""Worker processes that exit when the process that started them dies.

A process-pool worker waits for its next task on a pipe that it (and its siblings) also
hold open, so it never reads an end of file when the pool's owner is killed (SIGKILL, the
OOM killer): without help it runs, or waits, forever. With the ``forkserver`` start method
the worker's parent is the fork server, and the fork server itself lives as long as any
worker does (every worker holds the write end of the pipe whose end of file stops it).

Every pool of launchctl (the campaign engine's, the joint design's and the margin
confirmation's) is made with :func:`pool_context` and its initializer calls
:func:`die_with_parent` first. Then, when the owner dies:

* Linux: the kernel sends the fork server and every worker ``SIGTERM`` at once
  (``prctl(PR_SET_PDEATHSIG)``, armed in the fork server by preloading
  :mod:`launchctl._forkserver_lifeline`, and in each worker by :func:`die_with_parent`:
  a worker's parent is the owner (``fork``, ``spawn``) or the fork server);
* everywhere (the portable fallback, and a second line on Linux): a daemon thread of the
  worker waits on the owner's sentinel (a pipe the owner holds open: it reads end of file
  when the owner dies, whatever the start method) and every :data:`POLL_S` seconds checks
  that its parent is unchanged, then ends the worker with ``os._exit``. This thread needs
  the GIL, so it acts at the end of the compiled call the worker is in (one flight at
  most).

Measured (tests/test_worker_lifeline.py): after a SIGKILL of ``lvctl montecarlo run
--workers 2`` with both workers flying, the fork server, both workers and the resource
tracker are gone 0.02 to 0.2 s after it; before, all four were still running 15 s later.
With the watchdog thread alone (no ``prctl``), pool workers busy in Python code are gone
0.04 s after their owner's SIGKILL (fork, forkserver and spawn).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from typing import Any

__all__ = ["POLL_S", "arm_parent_death_signal", "die_with_parent", "pool_context"]

#: Seconds between two checks of the parent by the watchdog thread of a worker.
POLL_S = 1.0

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_FORKSERVER_PRELOAD = "launchctl._forkserver_lifeline"
_armed = False


def arm_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Linux: have the kernel send ``sig`` to this process when its parent exits.

    The parent is the thread that created this process: every launchctl pool is created
    and used by one thread for its whole life.

    Parameters
    ----------
    sig : int, default signal.SIGTERM
        Signal number the kernel sends when the parent exits.

    Returns
    -------
    bool
        True when ``prctl(PR_SET_PDEATHSIG)`` succeeded; False (nothing armed) where
        ``prctl`` is not available (not Linux, no libc) or the call failed.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)) == 0
    except (OSError, AttributeError, TypeError):
        return False


def die_with_parent(poll_s: float = POLL_S) -> None:
    """Make this (worker) process exit when its parent or the process that started it dies.

    Call it first in a pool initializer; a second call does nothing. See the module
    docstring for the two mechanisms.

    Parameters
    ----------
    poll_s : float, default POLL_S
        Period of the watchdog thread's checks of the owner and of the parent, s.
    """
    global _armed
    if _armed:
        return
    _armed = True
    ppid = os.getppid()
    arm_parent_death_signal(signal.SIGTERM)
    owner = multiprocessing.parent_process()
    if os.getppid() != ppid or (owner is not None and not owner.is_alive()):
        os._exit(1)  # the parent died before the signal was armed

    def watch() -> None:
        while True:
            if owner is not None:
                owner.join(poll_s)  # returns at once when the owner's sentinel reads end of file
                if not owner.is_alive():
                    os._exit(1)
            else:
                time.sleep(poll_s)
            if os.getppid() != ppid:
                os._exit(1)

    threading.Thread(target=watch, name="launchctl-lifeline", daemon=True).start()


def pool_context(method: str) -> Any:
    """``multiprocessing.get_context(method)``; for ``forkserver`` the fork server, when this
    call starts it, also dies with this process (Linux; see the module docstring).

    The fork server is shared by every pool of the process and started by the first one
    that needs it: its parent-death signal is armed only when that happens in the main
    thread (a signal tied to another thread would fire when that thread ends).

    Parameters
    ----------
    method : str
        Start method: ``"fork"``, ``"spawn"`` or ``"forkserver"``.

    Returns
    -------
    multiprocessing.context.BaseContext
        The context of that start method (for ``forkserver`` with
        :mod:`launchctl._forkserver_lifeline` added to the fork server's preload list).
    """
    ctx = multiprocessing.get_context(method)
    if method == "forkserver" and threading.current_thread() is threading.main_thread():
        from multiprocessing import forkserver

        mods = list(getattr(forkserver._forkserver, "_preload_modules", None) or [])
        if _FORKSERVER_PRELOAD not in mods:
            ctx.set_forkserver_preload([*mods, _FORKSERVER_PRELOAD])
    return ctx
