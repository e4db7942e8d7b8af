"""The thread count of the OpenBLAS that NumPy loaded, for worker processes.

The design's and the confirmation's worker processes do many small dense factorizations
(eigenvalues of 20-40 state loops, the growth-rate fits). Multithreaded OpenBLAS in two
processes side by side on a 2-core machine spends most of its time in spinning threads:
measured, 25 ms single-threaded against 1.2 s with two threads beside a busy process per
SVD of the confirmation's fit, and the joint design 18.5 s on 2 workers against 15.1 s with
one BLAS thread per worker. Each pool's initializer calls :func:`worker_init`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_BLAS_SYMBOLS = (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                 ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                 ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
                 ("openblas_get_num_threads", "openblas_set_num_threads"))
_BLAS_FUNCS: list[tuple[Any, Any]] | None = None


def _blas_funcs() -> list[tuple[Any, Any]]:
    """(get, set) thread-count functions of the OpenBLAS libraries loaded in this process."""
    global _BLAS_FUNCS
    if _BLAS_FUNCS is None:
        import ctypes

        import numpy  # noqa: F401  (loads NumPy's OpenBLAS: a fresh spawned worker has not yet)

        funcs: list[tuple[Any, Any]] = []
        try:
            with open("/proc/self/maps") as fh:
                libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and "/" in ln})
        except OSError:
            libs = []
        for path in libs:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for get, set_ in _BLAS_SYMBOLS:
                fg, fs = getattr(lib, get, None), getattr(lib, set_, None)
                if fg is not None and fs is not None:
                    funcs.append((fg, fs))
                    break
        _BLAS_FUNCS = funcs
    return _BLAS_FUNCS


def blas_threads(n: int | None) -> int | None:
    """Set the thread count of the OpenBLAS that NumPy loaded; returns the previous one.

    The growth-rate fit is a few small dense factorizations per trial; multithreaded
    OpenBLAS on a loaded machine (worker processes side by side) spends most of its time
    in spinning threads (measured: 25 ms single-threaded, 1.2 s with two threads beside
    a busy process, per SVD). ``n = None`` only reads the count. Without an OpenBLAS
    (another BLAS, or no ``/proc``) nothing is changed and None is returned.

    Parameters
    ----------
    n : int or None
        Thread count to set in every OpenBLAS library loaded in this process; None only
        reads the current count.

    Returns
    -------
    int or None
        The thread count before the call (of the first OpenBLAS found), or None when no
        OpenBLAS is loaded.
    """
    prev = None
    for fg, fs in _blas_funcs():
        if prev is None:
            prev = int(fg())
        if n is not None:
            fs(int(n))
    return prev


@contextmanager
def single_thread_blas() -> Iterator[None]:
    """OpenBLAS held to one thread inside the block, restored after.

    Yields
    ------
    None
        Control to the ``with`` block; on exit the previous thread count is restored
        (when an OpenBLAS was found and it was not already one).
    """
    prev = blas_threads(1)
    try:
        yield
    finally:
        if prev is not None and prev != 1:
            blas_threads(prev)


def worker_init() -> None:
    """Initializer of a worker process: it dies with its parent
    (:func:`launchctl.lifeline.die_with_parent`), with one OpenBLAS thread."""
    from launchctl.lifeline import die_with_parent

    die_with_parent()
    blas_threads(1)
