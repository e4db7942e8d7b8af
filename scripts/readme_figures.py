"""Copy the README's figures from a study folder (``make demo`` writes ``study/``).

The README shows figures of the study on the built-in vehicle; they are copied, not
redrawn, so that they are exactly what the study produced:

* ``margins/flown_requirements_pid.png`` -> ``docs/images/flown_requirements_pid.png``
  (every requirement at every break point of the loop that flies, PID);
* ``margins/flown_separation.png`` -> ``docs/images/flown_separation.png``;
* ``margins/bode_pid.png`` -> ``docs/images/bode_maxq.png``;
* ``verification/trajectory_3d.png`` -> ``docs/images/trajectory_3d.png``;
* ``verification/attitude_and_nozzles.png`` -> ``docs/images/attitude_pid_uir.png``.

Run: ``python scripts/readme_figures.py [STUDY_DIR]`` (default ``study``).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = {
    "margins/flown_requirements_pid.png": "flown_requirements_pid.png",
    "margins/flown_separation.png": "flown_separation.png",
    "margins/bode_pid.png": "bode_maxq.png",
    "verification/trajectory_3d.png": "trajectory_3d.png",
    "verification/attitude_and_nozzles.png": "attitude_pid_uir.png",
}


def main(argv: list[str] | None = None) -> int:
    from launchctl.io import atomic_write_bytes

    args = sys.argv[1:] if argv is None else argv
    study = Path(args[0]) if args else ROOT / "study"
    missing = [src for src in FIGURES if not (study / src).is_file()]
    if missing:
        print(f"readme_figures: {study} lacks {', '.join(missing)} (run `make demo` first)", file=sys.stderr)
        return 2
    for src, dst in FIGURES.items():
        atomic_write_bytes(ROOT / "docs" / "images" / dst, (study / src).read_bytes())
        print(f"{study / src} -> docs/images/{dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
