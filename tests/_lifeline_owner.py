"""The pool owner of tests/test_worker_lifeline.py (run as ``python tests/_lifeline_owner.py
METHOD PRCTL``): a process pool of two workers whose initializer is launchctl's own
(:func:`launchctl.design.blas.worker_init`), optionally with the kernel's parent-death
signal disabled so that only the portable watchdog thread is left. It prints one JSON line
with the worker pids, then keeps the workers busy until it is killed."""

from __future__ import annotations

import json
import os
import sys
import time


def init(prctl: bool) -> None:
    from launchctl import lifeline
    from launchctl.design.blas import worker_init

    if not prctl:  # the portable fallback alone
        lifeline.arm_parent_death_signal = lambda sig=15: False  # type: ignore[assignment]
    worker_init()


def busy(seconds: float) -> int:
    t_end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < t_end:  # pure Python: holds the GIL between switch intervals
        x += 1
    return os.getpid()


def main(method: str, prctl: bool) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from launchctl.lifeline import pool_context

    ctx = pool_context(method) if prctl else multiprocessing.get_context(method)
    ex = ProcessPoolExecutor(2, mp_context=ctx, initializer=init, initargs=(prctl,))
    # until both workers have answered (on a loaded machine one worker may take the first
    # jobs before the other has started): both then run their initializer (the lifeline)
    seen: set[int] = set()
    for _ in range(40):
        seen |= {f.result() for f in [ex.submit(busy, 0.3) for _ in range(2)]}
        if len(seen) >= 2:
            break
    pids = sorted(seen)
    procs = [p.pid for p in getattr(ex, "_processes", {}).values()]
    print(json.dumps({"owner": os.getpid(), "workers": procs, "answered": pids}), flush=True)
    for _ in range(4):
        ex.submit(busy, 600.0)
    time.sleep(600.0)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] == "1")
