"""What every output records about how it was made: package versions."""

from __future__ import annotations

import platform
from functools import lru_cache


@lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Versions of launchctl, Python and the numerical packages.

    Read from the installed distributions' metadata, so that recording them imports none
    of the packages (python-control alone would pull matplotlib and scipy.signal into a
    plain simulation).

    Returns
    -------
    dict of str to str
        Version of each package by name (``launchctl``, ``python``, ``numpy``, ``scipy``,
        ``numba``, ``control``, ``filterpy``); an optional package not installed is left out.
    """
    from importlib import metadata

    from launchctl import __version__

    out = {"launchctl": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "control", "filterpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # an optional package is just not listed
            pass
    return out


COMMAND: list[str] = []  # the lvctl command line being run (set by launchctl.apps.cli.main)


def command() -> str | None:
    """The command that is writing the output (``lvctl ...``), if any: it regenerates it.

    Returns
    -------
    str or None
        The shell-quoted ``lvctl`` command line, or None outside the command line.
    """
    import shlex

    return "lvctl " + shlex.join(COMMAND) if COMMAND else None


def record() -> dict[str, object]:
    """Provenance keys every written file carries: versions and, from the CLI, the command.

    Returns
    -------
    dict of str to object
        ``software_versions`` (see :func:`versions`) and, when run from the CLI, ``command``
        (see :func:`command`).
    """
    out: dict[str, object] = {"software_versions": versions()}
    c = command()
    if c:
        out["command"] = c
    return out
