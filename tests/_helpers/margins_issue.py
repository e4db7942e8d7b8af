"""The design the margins issue diagnosed (``tests/data/margins_issue/README.md``).

The flown-loop and confirmation tests pin what the independent check measured on it,
so they load these files rather than the shipped defaults (which were redesigned).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

DIR = Path(__file__).resolve().parents[1] / "data" / "margins_issue"


def program() -> Any:
    from launchctl.flight.guidance import GravityTurn

    return GravityTurn.load(DIR / "pitch_program.json")


def gains(law: str) -> Any:
    from launchctl.flight.control import load_gains

    return load_gains(DIR / f"gains_{law}.json")


def gains_path(law: str) -> str:
    return str(DIR / f"gains_{law}.json")
