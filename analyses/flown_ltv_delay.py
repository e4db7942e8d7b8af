"""Why the 6DoF's transonic critical delay is below the frozen-time prediction.

The flown-loop analysis (``launchctl.design.flown``) predicts the critical extra delay at
the out-of-plane nozzle command from the frozen-time model of one slice; the nonlinear
confirmation (``launchctl.design.confirm``) flies a 12 s window around the slice. At max q
(PID, channel y) they differ by 20 % (0.197 s predicted, 0.157 s flown), everywhere else by
less than 15 %. This script separates the time variation from the rest: it linearizes the
flight every ``step_s`` over the same window, builds the flown loop broken at the channel's
nozzle command with an extra delay (6th-order Pade) at each instant, and finds the critical
delay three ways:

* **frozen at the slice**: the largest real part of the closed-loop eigenvalues of the
  slice's model crosses zero (what the margin report predicts);
* **worst frozen model over the window**: the smallest such delay over the instants;
* **linear time-varying**: the window is simulated with the models interpolated in time
  (matrix exponentials over 5 ms), from a 1e-3 rad/s body-rate pulse, and the growth rate
  of the response (``confirm.growth_rate``, as the nonlinear confirmation uses) crosses zero.

The case is the design the margins issue diagnosed (``tests/data/margins_issue``, the
default here: its y-channel loop was lightly damped, where the delay is most sensitive);
``gains_file`` and ``program_file`` choose another. Measured on the built-in vehicle
(``python analyses/flown_ltv_delay.py``): frozen 0.197 s,
worst frozen model in the window 0.187 s (at 87.3 s), linear time-varying 0.179 s, against
0.157 s flown: about half of the gap is the time variation of the frozen models, the rest
remains (nonlinear effects of the transonic passage, not identified).
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared helpers beside this script
import _common  # noqa: E402

from launchctl.design import flown as F  # noqa: E402
from launchctl.design.confirm import growth_rate  # noqa: E402
from launchctl.flight.control import load_gains  # noqa: E402
from launchctl.linear.linearize import linearize_path  # noqa: E402
from launchctl.vehicle.config import load_vehicle  # noqa: E402

#: The design the margins issue diagnosed (its schedules and pitch program).
ISSUE = Path(__file__).resolve().parents[1] / "tests" / "data" / "margins_issue"


def _closed(loop: tuple[np.ndarray, np.ndarray, np.ndarray], tau: float) -> np.ndarray:
    """Closed loop with an extra delay ``tau`` (Pade 6) at the break (``v = H v``)."""
    a, b, c = loop
    ad, bd, cd, dd = F._pade_ss(tau, 6)
    return np.block([[a + dd * np.outer(b, c), b[:, None] @ cd[None, :]], [np.outer(bd, c), ad]])


def _bisect(f: Any, lo: float, hi: float, tol: float) -> float:
    """Zero of an increasing ``f`` between ``lo`` (f < 0) and ``hi`` (f > 0)."""
    flo, fhi = f(lo), f(hi)
    if not (flo < 0 < fhi):
        return math.nan
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def run(out_dir: str | Path, *, small: bool = False, seed: int = 0, t_s: float = 86.31, law: str = "pid",
        channel: str = "y", window_s: float = 12.0, gains_file: str | Path | None = None,
        program_file: str | Path | None = None) -> dict[str, Any]:
    """Critical extra delay at one slice: frozen, worst frozen in the window, time-varying.

    ``small`` linearizes every 1 s instead of every 0.5 s. ``seed`` is unused (the
    analysis is deterministic). Returns the three delays (s) and the growth rates.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    step_s = 1.0 if small else 0.5
    veh = load_vehicle()
    from launchctl.flight.guidance import GravityTurn

    sched = load_gains(gains_file if gains_file is not None else ISSUE / f"gains_{law}.json")
    prog = GravityTurn.load(program_file if program_file is not None else ISSUE / "pitch_program.json")
    t0 = t_s - window_s / 2
    ts = np.round(np.arange(t0, t0 + window_s + 1e-6, step_s), 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = linearize_path(veh, times=list(ts), program=prog)
    point = F.CHANNEL_BREAK[channel]
    i = F.BREAK_POINTS[point][1]
    loops = []
    for sl in path.slices:
        fl = F.build_flown_loop(sl, law, sched.at(sl.data["t_s"]))
        a, b, c = fl.broken(point)
        others = [j for j in range(b.shape[1]) if j != i]
        loops.append((a + b[:, others] @ c[others, :], b[:, i], c[i, :]))
        names = fl.state_names
    if len({lp[0].shape for lp in loops}) != 1:
        raise RuntimeError("the flown loops of the window differ in size; shorten the window")
    k_s = int(np.argmin(np.abs(ts - t_s)))
    iq, ith = names.index("dq_B" if channel == "y" else "dp_B"), names.index("dth_y" if channel == "y" else "dth_x")

    def max_real(k: int, tau: float) -> float:
        return float(np.max(np.linalg.eigvals(_closed(loops[k], tau)).real))

    def ltv_growth(tau: float, dt: float = 0.005) -> float:
        es = [expm(_closed(lp, tau) * dt) for lp in loops]
        x = np.zeros(es[0].shape[0])
        x[iq] = 1e-3
        t = np.arange(0.0, window_s, dt)
        y = np.empty((t.size, 2))
        for j, tj in enumerate(t):
            y[j] = (x[ith], x[iq])
            u = (tj + dt / 2) / step_s
            k = min(int(u), len(es) - 2)
            f = u - k
            x = (es[k] * (1 - f) + es[k + 1] * f) @ x
        return growth_rate(t[::4] + t0, y[::4]).rate_per_s

    frozen = _bisect(lambda tau: max_real(k_s, tau), 0.05, 0.6, 1e-3)
    per_instant = [_bisect(lambda tau, k=k: max_real(k, tau), 0.05, 0.6, 2e-3) for k in range(len(ts))]
    kw = int(np.nanargmin(per_instant))
    ltv = _bisect(ltv_growth, 0.10, 0.30, 2e-3)
    res: dict[str, Any] = {"t_s": t_s, "law": law, "channel": channel, "window_s": window_s, "step_s": step_s,
                           "critical_delay_frozen_s": frozen, "critical_delay_worst_frozen_s": per_instant[kw],
                           "worst_frozen_at_s": float(ts[kw]), "critical_delay_ltv_s": ltv,
                           "critical_delay_per_instant_s": dict(zip([float(t) for t in ts], per_instant,
                                                                    strict=True))}
    _common.write_summary(out, res)
    return res


if __name__ == "__main__":
    _common.main(run, "flown_ltv_delay", __doc__)
