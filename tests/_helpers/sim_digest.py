"""Print the SHA-256 of every array of one seeded, disturbed simulation (for the
cross-process reproducibility test): ``python sim_digest.py SEED UNTIL``."""

from __future__ import annotations

import hashlib
import json
import sys


def digest(seed: int, until: float) -> dict[str, str]:
    from launchctl.flight.sim import simulate

    r = simulate(disturbances="all", seed=seed, until=until)
    out = {k: hashlib.sha256(getattr(r, k).tobytes()).hexdigest() for k in ("t", "x", "aux", "cmd", "ref")}
    out["events"] = json.dumps(r.events, sort_keys=True)
    out["message"] = r.message
    return out


if __name__ == "__main__":
    print(json.dumps(digest(int(sys.argv[1]), float(sys.argv[2])), sort_keys=True))
