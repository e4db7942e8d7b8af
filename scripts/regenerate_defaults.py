"""Regenerate the shipped design data, in dependency order (no cycle):

1. the pitch program: targeting flown with the hand-tuned default gains
   (``launchctl.flight.guidance.default_gains``), then the closed-loop terminal guidance switched on
   with the flight computer's nominal constants (``GravityTurn.with_terminal_guidance``);
2. the linear path of that program's nominal flight (flown with the same hand gains);
3. the PID and UIR schedules and the guidance gains designed together on it
   (:func:`launchctl.design.system.design_flight_control`, the same call as
   ``lvctl design --controller both``) -> ``launchctl/data/gains_{pid,uir}_default.json`` and
   ``launchctl/data/pitch_program_default.json`` (the targeted program with the designed
   cross-range steering, path gain and pitch load relief).

The guidance gains do not move the nominal flight (their errors are zero on it), so the
targeted burnout still holds with the designed gains; the tests fly it and re-run the
design to check the shipped files against it.
Run: ``python scripts/regenerate_defaults.py``
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from launchctl.design.system import design_to_fixed_point, save_design
from launchctl.flight.guidance import BurnoutTarget, burnout_state, fly_nominal, target_gravity_turn
from launchctl.io import atomic_write_text
from launchctl.vehicle.config import load_vehicle

DATA = Path(__file__).resolve().parents[1] / "launchctl" / "data"
COMMAND = "python scripts/regenerate_defaults.py"


def main() -> None:
    veh = load_vehicle()
    tgt = BurnoutTarget()
    res = target_gravity_turn(tgt, veh)
    prog = res.program.with_terminal_guidance(veh, tgt)
    print("targeted:", res.achieved)
    # linearize on the designed program and design again until the gains stop changing, so
    # that the shipped schedules are exactly what `lvctl design` gives on the shipped program
    d = design_to_fixed_point(veh, prog)
    print("design: all requirements met (flown, both laws, separation):", d.all_pass, d.guidance_gains(),
          {k: round(v, 2) for k, v in d.timings_s.items()})
    achieved = burnout_state(fly_nominal(d.program, veh))
    print("designed program, nominal burnout:", achieved)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "design"
        save_design(d, out, vehicle=veh, command=COMMAND)
        for law in ("pid", "uir"):
            atomic_write_text(DATA / f"gains_{law}_default.json", (out / f"gains_{law}.json").read_text())
        doc = json.loads((out / "program.json").read_text())
        doc.update({"target": {"altitude_m": tgt.altitude_m, "flight_path_angle_deg": tgt.flight_path_angle_deg,
                               "altitude_tol_m": tgt.altitude_tol_m, "fpa_tol_deg": tgt.fpa_tol_deg},
                    "achieved": achieved, "controller": "pid",
                    "gains": "hand-tuned defaults (launchctl.flight.guidance.default_gains)",
                    "flights": len(res.iterations)})
        atomic_write_text(DATA / "pitch_program_default.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")


if __name__ == "__main__":
    main()
