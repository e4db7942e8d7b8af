"""Bending filters of the flight computer (issue 17): scheduled second-order sections on the
three nozzle commands.

Each channel (loop x, y, z: the commands ``xi_cmd``, ``zeta_cmd``, ``zeta_diff``) carries
``n_sect`` sections in cascade, each a unit-DC-gain

    (w_p^2 / w_z^2) (s^2 + 2 zeta_z w_z s + w_z^2) / (s^2 + 2 zeta_p w_p s + w_p^2)

(a notch when ``w_z = w_p`` and ``zeta_z < zeta_p``), or for ``w_z = 0`` the low-pass
``w_p^2 / (s^2 + 2 zeta_p w_p s + w_p^2)``; a section with ``w_p = 0`` is empty. The
values are scheduled in time (rows, linear between them, end rows held). The flight
computer runs them discretized by Tustin's rule prewarped at ``w_p``
(:func:`launchctl.core.fcs.bending_filter_step`, after the law); the flown loop uses the
continuous sections (:meth:`BendingFilter.matrices`), and a test checks the two against
each other.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.errors import ConfigError

__all__ = ["BendingFilter", "section_response"]

#: ``kind`` of a bending-filter file.
FILTER_KIND = "launchctl.bending_filter"  # the file format's name (kept when the module moved)


def section_response(s: np.ndarray, wz: float, zz: float, wp: float, zp: float) -> np.ndarray:
    """The continuous section's response at the complex frequencies ``s`` (1 for an empty one).

    Parameters
    ----------
    s : numpy.ndarray
        Complex frequencies (any shape), rad/s.
    wz, zz : float
        Zero frequency (rad/s; 0: the low-pass) and damping ratio.
    wp, zp : float
        Pole frequency (rad/s; 0: an empty section) and damping ratio.

    Returns
    -------
    numpy.ndarray
        The complex response, shape of ``s`` (unit DC gain).
    """
    s = np.asarray(s, dtype=complex)
    if wp <= 0:
        return np.ones_like(s)
    den = s * s + 2.0 * zp * wp * s + wp * wp
    num = (wp * wp / (wz * wz)) * (s * s + 2.0 * zz * wz * s + wz * wz) if wz > 0 else np.full_like(s, wp * wp)
    return num / den


def _section_ss(wz: float, zz: float, wp: float, zp: float) -> tuple[np.ndarray, ...]:
    """Controllable canonical (A, B, C, D) of one section (empty: 0 states, gain 1)."""
    if wp <= 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    b1, b0 = 2.0 * zp * wp, wp * wp
    if wz > 0:
        k = wp * wp / (wz * wz)
        a2, a1, a0 = k, k * 2.0 * zz * wz, k * wz * wz
    else:
        a2, a1, a0 = 0.0, 0.0, wp * wp
    A = np.array([[0.0, 1.0], [-b0, -b1]])
    B = np.array([[0.0], [1.0]])
    # y = a2 x'' + a1 x' + a0 x with x'' = -b0 x - b1 x' + u
    C = np.array([[a0 - a2 * b0, a1 - a2 * b1]])
    D = np.array([[a2]])
    return A, B, C, D


@dataclass(frozen=True, eq=False)
class BendingFilter:
    """A bending-filter schedule: ``sections[i, ch, k] = (w_z, zeta_z, w_p, zeta_p)`` at ``t_s[i]``.

    Attributes
    ----------
    t_s : numpy.ndarray (n,)
        Row times, s, increasing.
    sections : numpy.ndarray (n, 3, n_sect, 4)
        Per row, channel (x, y, z) and section: rad/s, -, rad/s, -.
    meta : dict
        Free provenance (the design rule, the criterion, the vehicle's hash).
    """

    t_s: np.ndarray
    sections: np.ndarray
    meta: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        sec = np.asarray(self.sections, dtype=float)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ConfigError("bending filter: t_s must be one or more finite, increasing times")
        if sec.ndim != 4 or sec.shape[0] != t.size or sec.shape[1] != 3 or sec.shape[3] != 4 or sec.shape[2] < 1:
            raise ConfigError(f"bending filter: sections must have shape (rows, 3, n_sect, 4), got {sec.shape}")
        if not np.all(np.isfinite(sec)) or np.any(sec < 0):
            raise ConfigError("bending filter: every w_z, zeta_z, w_p, zeta_p must be finite and >= 0")
        bad = (sec[..., 2] > 0) & (sec[..., 3] <= 0)
        if np.any(bad):
            raise ConfigError("bending filter: a section with w_p > 0 needs zeta_p > 0 (a stable filter)")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "sections", sec)

    @property
    def n_sect(self) -> int:
        """Sections per channel."""
        return int(self.sections.shape[2])

    @property
    def n_state(self) -> int:
        """States of the compiled filter (two per channel and section)."""
        return 3 * self.n_sect * 2

    def at(self, t: float) -> np.ndarray:
        """The sections (3, n_sect, 4) at time ``t`` (s): linear between rows, end rows held.

        Parameters
        ----------
        t : float
            Flight time, s.

        Returns
        -------
        numpy.ndarray (3, n_sect, 4)
            ``(w_z, zeta_z, w_p, zeta_p)`` per channel and section (a copy).
        """
        if self.t_s.size == 1 or t <= self.t_s[0]:
            return self.sections[0].copy()
        if t >= self.t_s[-1]:
            return self.sections[-1].copy()
        j = int(np.searchsorted(self.t_s, t, side="right")) - 1
        w = (t - self.t_s[j]) / (self.t_s[j + 1] - self.t_s[j])
        return (1.0 - w) * self.sections[j] + w * self.sections[j + 1]

    def response(self, t: float, channel: int, omega_rad_s: np.ndarray) -> np.ndarray:
        """The continuous filter of ``channel`` (0, 1, 2) at ``t`` at the frequencies ``omega``.

        Parameters
        ----------
        t : float
            Flight time of the schedule, s.
        channel : int
            0, 1, 2: the x, y, z loop's command.
        omega_rad_s : numpy.ndarray
            Angular frequencies (any shape), rad/s.

        Returns
        -------
        numpy.ndarray
            Complex frequency response of the channel's cascade, shape of ``omega_rad_s``.
        """
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        h = np.ones_like(s)
        for sec in self.at(t)[channel]:
            h = h * section_response(s, *sec)
        return h

    def matrices(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The three channels' continuous filters at ``t`` as one block-diagonal (A, B, C, D),
        3 inputs, 3 outputs (numpy only).

        Parameters
        ----------
        t : float
            Flight time of the schedule, s.

        Returns
        -------
        A, B, C, D : numpy.ndarray
            Shapes (n, n), (n, 3), (3, n), (3, 3), with n two states per non-empty section.
        """
        blocks = []
        for ch in range(3):
            A = np.zeros((0, 0))
            B = np.zeros((0, 1))
            C = np.zeros((1, 0))
            D = np.ones((1, 1))
            for sec in self.at(t)[ch]:
                a2, b2, c2, d2 = _section_ss(*sec)
                # series: first (A, B, C, D), then the section
                n1, n2 = A.shape[0], a2.shape[0]
                An = np.zeros((n1 + n2, n1 + n2))
                An[:n1, :n1] = A
                An[n1:, :n1] = b2 @ C
                An[n1:, n1:] = a2
                Bn = np.vstack([B, b2 @ D])
                Cn = np.hstack([d2 @ C, c2])
                D = d2 @ D
                A, B, C = An, Bn, Cn
            blocks.append((A, B, C, D))
        n = sum(b[0].shape[0] for b in blocks)
        Af, Bf, Cf, Df = np.zeros((n, n)), np.zeros((n, 3)), np.zeros((3, n)), np.zeros((3, 3))
        o = 0
        for ch, (A, B, C, D) in enumerate(blocks):
            m = A.shape[0]
            Af[o:o + m, o:o + m] = A
            Bf[o:o + m, ch] = B[:, 0]
            Cf[ch, o:o + m] = C[0]
            Df[ch, ch] = D[0, 0]
            o += m
        return Af, Bf, Cf, Df

    def pack(self) -> np.ndarray:
        """The flat table of :func:`launchctl.core.fcs.bending_filter_step`.

        Returns
        -------
        numpy.ndarray (2 + n * (1 + 12 n_sect),)
            ``[n, n_sect]`` then per row its time (s) and its sections flattened in the order
            (channel, section, field).
        """
        rows = np.hstack([self.t_s[:, None], self.sections.reshape(self.t_s.size, -1)])
        return np.concatenate([[float(self.t_s.size), float(self.n_sect)], rows.ravel()])

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON).

        Returns
        -------
        dict
            ``kind``, ``version``, ``t_s``, ``section_fields``, ``channels``, ``sections``
            (nested lists) and ``meta``.
        """
        return {"kind": FILTER_KIND, "version": 1, "t_s": self.t_s.tolist(),
                "section_fields": ["w_z_rad_s", "zeta_z", "w_p_rad_s", "zeta_p"],
                "channels": ["x", "y", "z"], "sections": self.sections.tolist(), "meta": self.meta or {}}

    @classmethod
    def from_dict(cls, doc: Any, where: str = "bending filter") -> BendingFilter:
        """The filter of plain data (the inverse of :meth:`to_dict`).

        Parameters
        ----------
        doc : object
            The parsed JSON: a dict of ``kind`` :data:`FILTER_KIND`.
        where : str, default "bending filter"
            Name of the source in an error message.

        Returns
        -------
        BendingFilter
            The checked filter.

        Raises
        ------
        ConfigError
            Wrong kind, missing or non-numeric ``t_s``/``sections``, or a check failed.
        """
        if not isinstance(doc, dict) or doc.get("kind") != FILTER_KIND:
            raise ConfigError(f"{where}: kind must be {FILTER_KIND}")
        try:
            return cls(np.asarray(doc["t_s"], dtype=float), np.asarray(doc["sections"], dtype=float),
                       dict(doc.get("meta") or {}))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: t_s and sections must be numbers ({exc.__class__.__name__})") from None

    def save(self, path: str | Path) -> None:
        """Write the JSON file atomically.

        Parameters
        ----------
        path : str or pathlib.Path
            The file written (replaced if it exists).
        """
        from launchctl.io import atomic_write_text, json_safe

        atomic_write_text(path, json.dumps(json_safe(self.to_dict()), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> BendingFilter:
        """Read a filter file written by :meth:`save`.

        Parameters
        ----------
        path : str or pathlib.Path
            The JSON file (at most 64 MiB).

        Returns
        -------
        BendingFilter
            The checked filter.

        Raises
        ------
        ConfigError
            The file cannot be read, is not JSON, or is not a valid filter.
        """
        from launchctl.io import read_input_bytes

        where = f"bending filter file {str(path)!r}"
        raw = read_input_bytes(path, "bending filter file", 64 << 20)
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            raise ConfigError(f"{where} is not JSON") from None
        return cls.from_dict(doc, where)

