"""Imported by multiprocessing's fork server only (its preload list, set by
:func:`launchctl.lifeline.pool_context`): arms the fork server's parent-death signal, so
that it, and through their own signal its workers, exit when the process that started it
dies. Importing it anywhere else does nothing."""

from __future__ import annotations

import signal
import sys


def _in_fork_server() -> bool:
    fs = sys.modules.get("multiprocessing.forkserver")
    main = sys.modules.get("__main__")
    # the fork server runs ``python -c "from multiprocessing.forkserver import main; main(...)"``
    return fs is not None and getattr(main, "__file__", None) is None and sys.argv[:1] == ["-c"] \
        and getattr(fs._forkserver, "_forkserver_pid", None) is None


if _in_fork_server():
    from launchctl.lifeline import arm_parent_death_signal

    arm_parent_death_signal(signal.SIGTERM)
