"""Stability-margin requirements as data (defaults, overridable from a JSON file)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from launchctl.errors import ConfigError
from launchctl.vehicle.config import check_number


@dataclass(frozen=True)
class MarginRequirements:
    """Rigid-body margin requirements, per slice and per channel.

    Defaults: gain margins >= 6 dB on both sides (the open loop is unstable, so the
    lower, "aero", margin matters as much as the upper one), phase margin >= 30 deg,
    delay margin >= 100 ms, and a balanced disk margin alpha >= 0.5.

    The disk requirement: alpha = 0.5 guarantees stability for *simultaneous* gain
    changes in [0.60, 1.67] (-4.4/+4.4 dB) together with phase changes up to +-28 deg
    (Seiler, Packard & Gahinet, "An introduction to disk margins", IEEE CSM 2020). It is
    the largest disk that fits inside the loop-at-a-time 6 dB / 30 deg box's phase
    corner, so a design meeting it cannot pass the loop-at-a-time margins by a lucky
    phase or gain alone; a TVC rigid-body loop whose lower margin comes from the
    aerodynamic instability typically reaches 0.6-0.8 at max q.
    """

    gain_margin_min_dB: float = 6.0
    phase_margin_min_deg: float = 30.0
    delay_margin_min_s: float = 0.100
    disk_alpha_min: float = 0.5

    def __post_init__(self) -> None:
        check_number("requirements.gain_margin_min_dB", self.gain_margin_min_dB, "pos")
        check_number("requirements.phase_margin_min_deg", self.phase_margin_min_deg, "pos")
        check_number("requirements.delay_margin_min_s", self.delay_margin_min_s, "pos")
        check_number("requirements.disk_alpha_min", self.disk_alpha_min, "pos")
        if self.gain_margin_min_dB > 40:
            raise ConfigError(f"requirements.gain_margin_min_dB must be in dB (<= 40), got {self.gain_margin_min_dB} "
                              "(a ratio? 6 dB = 2.0)")
        if self.phase_margin_min_deg >= 90:
            raise ConfigError(f"requirements.phase_margin_min_deg must be in deg and < 90, got {self.phase_margin_min_deg}")
        if self.phase_margin_min_deg < 2 * math.pi / 3:
            raise ConfigError(f"requirements.phase_margin_min_deg must be in deg, got {self.phase_margin_min_deg} "
                              "(that looks like radians)")
        if self.delay_margin_min_s > 5:
            raise ConfigError(f"requirements.delay_margin_min_s must be in s (<= 5), got {self.delay_margin_min_s} "
                              "(milliseconds? 100 ms = 0.1)")
        if self.disk_alpha_min >= 2:
            raise ConfigError(f"requirements.disk_alpha_min must be < 2 (alpha is dimensionless), got {self.disk_alpha_min}")

    def to_dict(self) -> dict[str, float]:
        """The requirements as a plain dictionary (JSON-ready).

        Returns
        -------
        dict of str to float
            Field name (unit in the name: ``_dB``, ``_deg``, ``_s``) to its value.
        """
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MarginRequirements:
        """Requirements from a dictionary; missing keys take the defaults.

        Parameters
        ----------
        d : dict of str to Any
            Field name to value, e.g. ``{"gain_margin_min_dB": 6.0}``; each value must be a
            positive finite number in the unit its name carries.

        Returns
        -------
        MarginRequirements
            The requirements, validated.

        Raises
        ------
        ConfigError
            On an unknown key or a value that is not a positive number in range.
        """
        known = {f.name for f in fields(cls)}
        for k in d:
            if k not in known:
                raise ConfigError(f"requirements.{k} is not a known key (known, with units in the name: "
                                  f"{', '.join(sorted(known))})")
        return cls(**{k: check_number(f"requirements.{k}", v, "pos") for k, v in d.items()})

    @classmethod
    def load(cls, path: str | Path) -> MarginRequirements:
        """Requirements read from a JSON file.

        Parameters
        ----------
        path : str or Path
            JSON file holding the table of requirements, either at the top level or under a
            ``"requirements"`` key.

        Returns
        -------
        MarginRequirements
            The requirements, validated by :meth:`from_dict`.

        Raises
        ------
        ConfigError
            When the file cannot be read, is not a JSON object, or holds a bad table.
        """
        from launchctl.io import read_json

        doc = read_json(path, "requirements file")
        req = doc.get("requirements", doc)
        if not isinstance(req, dict):
            raise ConfigError(f"{path}: requirements must be a table of "
                              f"{', '.join(f.name for f in fields(cls))}")
        return cls.from_dict(req)

    def check(self, m: Any) -> dict[str, bool]:
        """Pass/fail of a :class:`~launchctl.design.margins.LoopMargins` per requirement.

        Parameters
        ----------
        m : LoopMargins
            Margins of one loop (one slice, one channel).

        Returns
        -------
        dict of str to bool
            ``closed_loop_stable``, ``gain_margin_lower``, ``gain_margin_upper``,
            ``phase_margin``, ``delay_margin``, ``disk_margin`` and ``nyquist_consistent``;
            every margin check fails when the closed loop is unstable.
        """
        ok_cl = bool(m.closed_loop_stable)
        return {
            "closed_loop_stable": ok_cl,
            "gain_margin_lower": ok_cl and m.gain_margin_lower_dB >= self.gain_margin_min_dB,
            "gain_margin_upper": ok_cl and m.gain_margin_upper_dB >= self.gain_margin_min_dB,
            "phase_margin": ok_cl and m.phase_margin_deg >= self.phase_margin_min_deg,
            "delay_margin": ok_cl and m.delay_margin_s >= self.delay_margin_min_s,
            "disk_margin": ok_cl and m.disk_margin_alpha >= self.disk_alpha_min,
            "nyquist_consistent": bool(m.nyquist_consistent),
        }
