"""MATLAB export: linear paths and gain schedules as ``.mat`` files (``scipy.io.savemat``).

``lvctl linearize --mat FILE`` and ``lvctl design --mat FILE`` write one file each, in the
MATLAB 5 format (zlib-compressed), atomically (:func:`launchctl.io.atomic_write_bytes`).
Every slice's matrices are stacked along the third dimension, the layout of a MATLAB
model array, so one call builds the whole path with its signal names and units::

    S = load('path.mat');
    sys = ss(S.A, S.B, S.C, S.D, 'StateName', S.StateName, 'InputName', S.InputName, ...
             'OutputName', S.OutputName, 'StateUnit', S.StateUnit, 'InputUnit', S.InputUnit, ...
             'OutputUnit', S.OutputUnit);
    sys.SamplingGrid = struct('t_s', S.t_s, 'mach', S.mach);

Variables (N slices; ``docs/api.md`` has the table):

``kind`` (char), ``version`` (1); ``A`` (15 x 15 x N), ``B`` (15 x 9 x N), ``C``
(10 x 15 x N), ``D`` (10 x 9 x N), double, exactly the matrices of the
:class:`launchctl.linear.linearize.LinearPath`; ``StateName``, ``InputName``, ``OutputName`` and
``StateUnit``, ``InputUnit``, ``OutputUnit`` (column cell arrays of char); per slice
(N x 1, double) ``t_s`` (s), ``mach`` (-), ``dynamic_pressure_Pa`` (Pa), ``airspeed_mps``
(m/s); ``config_hash``, ``vehicle``, ``launchctl_version`` (char). A design adds, per law,
a struct ``gains_<law>`` (``law``, ``t_s`` (n x 1, s), ``loops`` {x; y; z},
``param_names``, ``param_units`` (P x 1 cell), ``gains`` (3 x P x n, ``gains(loop, param,
time)``), ``gains_at_slices`` (3 x P x N, the schedule interpolated at the slice times)),
and ``laws``, the cell of the laws written.
"""

from __future__ import annotations

import io
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.errors import ConfigError

__all__ = ["MAT_KIND_DESIGN", "MAT_KIND_PATH", "check_mat_file", "mat_variables", "write_mat"]

MAT_KIND_PATH = "launchctl.linear_path"
MAT_KIND_DESIGN = "launchctl.design"
#: Operating-point data written per slice (N x 1), with their units.
SLICE_DATA = (("t_s", "s"), ("mach", "-"), ("dynamic_pressure_Pa", "Pa"), ("airspeed_mps", "m/s"))
_LAW_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,50}")


def check_mat_file(file: str | Path, option: str = "--mat") -> Path:
    """The path of a ``.mat`` file to write, checked before anything is computed.

    Parameters
    ----------
    file : str or pathlib.Path
        The file to write; its name must end in ``.mat`` (MATLAB's ``load`` reads any
        other name as text) and its folder must exist.
    option : str
        The option or argument that gave it, for the error message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    launchctl.errors.ConfigError
        One line naming ``option`` and the rule.
    """
    p = Path(file)
    if p.suffix.lower() != ".mat" or not p.stem:
        raise ConfigError(f"{option} {str(file)!r}: a MATLAB file name must end in .mat")
    if p.is_dir():
        raise ConfigError(f"{option} {str(file)!r} is a folder, not a .mat file")
    if str(p.parent) not in ("", ".") and not p.parent.is_dir():
        raise ConfigError(f"{option} {str(file)!r}: output folder {str(p.parent)!r} does not exist")
    return p


def _cell(names: Any) -> np.ndarray:
    """A column cell array of char (savemat writes an object array of str as a cell)."""
    out = np.empty((len(names), 1), dtype=object)
    for i, n in enumerate(names):
        out[i, 0] = str(n)
    return out


def _stack(mats: list[np.ndarray]) -> np.ndarray:
    """Matrices (r x c) stacked along a third dimension (r x c x N), float64, values unchanged."""
    return np.ascontiguousarray(np.stack([np.asarray(m, dtype=np.float64) for m in mats], axis=2))


def _schedule_struct(law: str, schedule: Any, slice_t_s: np.ndarray) -> dict[str, Any]:
    from launchctl.laws import get_law

    if getattr(schedule, "law", None) != law:
        raise ConfigError(f"schedule given for law {law!r} is a {getattr(schedule, 'law', None)!r} schedule")
    plugin = get_law(law)
    g = np.asarray(schedule.gains, dtype=np.float64)
    return {"law": law, "t_s": np.asarray(schedule.t_s, dtype=np.float64).reshape(-1, 1),
            "loops": _cell(("x", "y", "z")), "param_names": _cell(plugin.param_names),
            "param_units": _cell(plugin.param_units), "gains": g,
            "gains_at_slices": _stack([schedule.at(float(t)) for t in slice_t_s])}


def mat_variables(path: Any, schedules: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The variables of the ``.mat`` file of a linear path (and a design's schedules).

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The path: 1 or more slices with the matrices of :data:`launchctl.linear.linearize.LIN_STATES`,
        ``LIN_INPUTS``, ``LIN_OUTPUTS``.
    schedules : mapping of str to launchctl.flight.control.GainSchedule, optional
        The designed schedules by law name (``{"pid": ..., "uir": ...}``); given, the file
        is a design (``kind = 'launchctl.design'``) with one ``gains_<law>`` struct each.

    Returns
    -------
    dict
        Variable name to value, ready for :func:`scipy.io.savemat` (layout in the module
        docstring).

    Raises
    ------
    launchctl.errors.ConfigError
        A path without slices, a law name that is not a MATLAB identifier, or a schedule
        of another law than its key.
    """
    from launchctl import __version__
    from launchctl.linear.linearize import (
        LIN_INPUT_UNITS,
        LIN_INPUTS,
        LIN_OUTPUT_UNITS,
        LIN_OUTPUTS,
        LIN_STATE_UNITS,
        LIN_STATES,
    )

    slices = list(getattr(path, "slices", []) or [])
    if not slices:
        raise ConfigError("the linear path to export to MATLAB has no slices")
    meta = getattr(path, "meta", None) or {}
    out: dict[str, Any] = {
        "kind": MAT_KIND_DESIGN if schedules else MAT_KIND_PATH, "version": 1.0,
        "A": _stack([s.A for s in slices]), "B": _stack([s.B for s in slices]),
        "C": _stack([s.C for s in slices]), "D": _stack([s.D for s in slices]),
        "StateName": _cell(list(getattr(slices[0], "state_names", LIN_STATES))), "InputName": _cell(LIN_INPUTS),
        "OutputName": _cell(LIN_OUTPUTS),
        "StateUnit": _cell(list(getattr(slices[0], "state_units", LIN_STATE_UNITS))),
        "InputUnit": _cell(LIN_INPUT_UNITS),
        "OutputUnit": _cell(LIN_OUTPUT_UNITS),
        "config_hash": str(meta.get("config_hash") or ""), "vehicle": str(meta.get("vehicle") or ""),
        "launchctl_version": __version__,
    }
    for key, _unit in SLICE_DATA:
        out[key] = np.array([float(s.data[key]) for s in slices], dtype=np.float64).reshape(-1, 1)
    if schedules:
        laws = list(schedules)
        for law in laws:
            if not isinstance(law, str) or not _LAW_NAME.fullmatch(law):
                raise ConfigError(f"law name {law!r} must be a MATLAB identifier (a letter, then letters, digits "
                                  "or _, at most 51 characters)")
            out[f"gains_{law}"] = _schedule_struct(law, schedules[law], out["t_s"][:, 0])
        out["laws"] = _cell(laws)
    return out


def write_mat(file: str | Path, path: Any, schedules: Mapping[str, Any] | None = None, *,
              option: str = "--mat") -> None:
    """Write a linear path (and a design's gain schedules) as a MATLAB ``.mat`` file.

    Parameters
    ----------
    file : str or pathlib.Path
        Target file, ending in ``.mat``; replaced atomically (temporary file in the same
        folder, fsync, ``os.replace``), so a reader sees the old file or the new one.
    path : launchctl.linear.linearize.LinearPath
        The linear path.
    schedules : mapping of str to launchctl.flight.control.GainSchedule, optional
        The designed schedules by law name (see :func:`mat_variables`).
    option : str
        The option that named ``file``, for error messages.

    Raises
    ------
    launchctl.errors.ConfigError
        A bad file name (see :func:`check_mat_file`) or bad content (see :func:`mat_variables`).
    """
    import scipy.io

    from launchctl.io import atomic_write_bytes

    target = check_mat_file(file, option)
    buf = io.BytesIO()
    scipy.io.savemat(buf, mat_variables(path, schedules), format="5", do_compression=True, oned_as="column")
    atomic_write_bytes(target, buf.getvalue())
