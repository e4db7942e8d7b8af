"""Margin-floor flights: the full disturbed 6DoF with the loop gain or the delay changed.

The requirement checked (docs/guidance_and_control.md, margins): *the 6DoF with every
disturbance on stays controlled -- attitude error below 1 deg after the pitch-over --
with the loop gain cut by 6 dB, raised by 6 dB, or with 100 ms of extra delay, in each
tilt channel (loops x and y), for both laws (PID and UIR).*

This script flies exactly that. Each flight is a verification flight
(:func:`launchctl.verify.verification.verify_run`): the targeted gravity turn to burnout, every
disturbance on (``disturbances="all"``), the sensed flight computer (gyros, attitude
sensor, Kalman filter: ``feedback="estimated"``), the shipped gain schedules and pitch
program unless others are given, sensor/disturbance seed ``seed``. On top of it a
:class:`launchctl.flight.sim.LoopInsertion` changes **one** channel at its nozzle-command break
point (the one :mod:`launchctl.design.confirm` uses; loop x: ``xi_cmd``, loop y:
``zeta_cmd``, loop z: ``zeta_diff``):

* ``gain_-6dB``: loop-gain factor ``10**(-6/20) = 0.501``;
* ``gain_+6dB``: loop-gain factor ``10**(+6/20) = 1.995``;
* ``delay_100ms``: 0.100 s of extra delay (resolved to the 10 ms integration step,
  so exactly 10 steps on the built-in vehicle).

**The insertion is on from lift-off** (``t_on_s = 0``, ``insertion_from="liftoff"``).
Why: a loop-gain or delay error of the real vehicle (actuator gain, control
effectiveness, computing latency) is there for the whole flight, not switched on after
the pitch-over; flying the kick and the pitch-over with the changed loop is the more
demanding case (the state entering the measured window is the changed loop's); and an
insertion switched on at the end of the pitch-over would put a step of the nozzle
command (the gain jumping from 1 to 0.5 or 2, or the command held for 0.1 s) at the
start of the measured window: a switching transient that the requirement is not about.
``insertion_from="pitch_over_end"`` (``t_on_s`` = the program's ``transient_end_s``)
is available for comparison.

Recorded per flight (one row): the status, the max and RMS attitude error per Euler
angle (reference minus true, deg) **after the pitch-over transient** -- the window the
verification requirements use (:func:`launchctl.flight.metrics.closed_loop_metrics`: from the
program's ``transient_end_s`` = kick + pitch-over + blend, 55 s on the built-in
program) --, the max alpha while q > 1 kPa, the largest nozzle angle as a fraction of
the nozzle limit, the burnout altitude and flight-path-angle errors against the
:class:`~launchctl.flight.guidance.BurnoutTarget` (None if the flight stopped early), and
``pass``: status ``done`` (reached burnout; not ``lost_control``, ``tumbling``, ...)
and every max attitude error < 1 deg. The nominal flight (no insertion) of each law is
flown too, as a reference row (case ``nominal``, channel None), and checked the same
way; ``all_pass`` covers every row.

Run: ``python analyses/margin_floor_flights.py [--laws pid,uir] [--channels x,y]
[--cases gain_-6dB,gain_+6dB,delay_100ms] [--seed 1] [--workers 2] [--json]
[--out FILE]``; prints the table (or the JSON with ``--json``), writes the JSON to
``FILE`` atomically; exit status 0 if every flight passes, 1 if one does not, 2 on bad
input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

from launchctl.design.confirm import CHANNELS, LAWS, _check_gain_delay, _worker_init
from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule
from launchctl.flight.guidance import BurnoutTarget, GravityTurn, default_program
from launchctl.flight.sim import LoopInsertion
from launchctl.io import atomic_write_text, json_safe
from launchctl.vehicle.config import Vehicle, load_vehicle
from launchctl.verify.verification import VerificationRun, default_schedule, verify_run

NAME = "margin_floor_flights"

#: The requirement's cases: (loop-gain factor, extra delay in s) at the break point.
CASES: dict[str, tuple[float, float]] = {
    "gain_-6dB": (10.0 ** (-6.0 / 20.0), 0.0),
    "gain_+6dB": (10.0 ** (6.0 / 20.0), 0.0),
    "delay_100ms": (1.0, 0.100),
}
#: Requirement: max attitude error per Euler angle after the pitch-over, deg (strict <).
MAX_ATTITUDE_ERROR_DEG = 1.0
#: Where the insertion starts.
INSERTION_FROM = ("liftoff", "pitch_over_end")
ANGLES = ("psi", "theta", "phi")


# --------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------
def _names(arg: str, value: Any, allowed: Sequence[str]) -> tuple[str, ...]:
    """Checked, de-duplicated names (a sequence, or one comma-separated string)."""
    allow = ", ".join(allowed)
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    try:
        items = list(value)
    except TypeError:
        raise ConfigError(f"{arg} must be a list of names out of {allow}, got {value!r}") from None
    if not items:
        raise ConfigError(f"{arg} must name at least one of {allow}, got none")
    out: list[str] = []
    for v in items:
        if not isinstance(v, str) or v not in allowed:
            raise ConfigError(f"{arg}: unknown name {v!r}; allowed: {allow}")
        if v not in out:
            out.append(v)
    return tuple(out)


def _schedules(gains: Any, laws: Sequence[str]) -> dict[str, tuple[GainSchedule, str]]:
    """``law -> (schedule, source)``; source ``shipped`` or ``given``."""
    given: dict[str, GainSchedule] = {}
    if gains is None:
        pass
    elif isinstance(gains, GainSchedule):
        given[gains.law] = gains
    elif isinstance(gains, Mapping):
        for k, s in gains.items():
            if k not in LAWS:
                raise ConfigError(f"gains: unknown law {k!r}; allowed: {', '.join(LAWS)}")
            if not isinstance(s, GainSchedule):
                raise ConfigError(f"gains[{k!r}] must be a GainSchedule, got {type(s).__name__}")
            if s.law != k:
                raise ConfigError(f"gains[{k!r}] is a schedule of law {s.law!r}, not {k!r}")
            given[k] = s
    else:
        raise ConfigError("gains must be None (the shipped schedules), a GainSchedule or a mapping "
                          f"law -> GainSchedule, got {type(gains).__name__}")
    return {lw: ((given[lw], "given") if lw in given else (default_schedule(lw), "shipped")) for lw in laws}


def _t_on(insertion_from: str, program: GravityTurn) -> float:
    if insertion_from not in INSERTION_FROM:
        raise ConfigError(f"insertion_from: unknown name {insertion_from!r}; allowed: {', '.join(INSERTION_FROM)}")
    return 0.0 if insertion_from == "liftoff" else float(program.transient_end_s)


def make_insertion(channel: str, gain: float = 1.0, delay_s: float = 0.0, t_on_s: float = 0.0) -> LoopInsertion:
    """A :class:`~launchctl.flight.sim.LoopInsertion` of one channel (the others untouched).

    Parameters
    ----------
    channel : str
        ``x``, ``y`` or ``z`` (the loop of body axis x, y or z).
    gain : float
        Loop-gain factor at the channel's nozzle-command break point (> 0).
    delay_s : float
        Extra delay there, s (0 to 5).
    t_on_s : float
        Time from which the insertion acts, s.

    Returns
    -------
    LoopInsertion
    """
    (ch,) = _names("channel", [channel], CHANNELS)
    g, d = _check_gain_delay(gain, delay_s)
    i = CHANNELS.index(ch)
    gains = [1.0, 1.0, 1.0]
    delays = [0.0, 0.0, 0.0]
    gains[i], delays[i] = g, d
    return LoopInsertion(float(t_on_s), (gains[0], gains[1], gains[2]), (delays[0], delays[1], delays[2]))


# --------------------------------------------------------------------------------------
# One flight
# --------------------------------------------------------------------------------------
def _row(run: VerificationRun, *, law: str, channel: str | None, case: str, gain: float, delay_s: float,
         t_on_s: float | None, gains_source: str, vehicle: Vehicle, target: BurnoutTarget) -> dict[str, Any]:
    """The row of one flight (angles deg, lengths m, times s)."""
    m = run.metrics
    status = str(m["status"])
    reached = status == "done"
    lim_deg = math.degrees(vehicle.nozzle.max_deflection_rad)
    row: dict[str, Any] = {"law": law, "channel": channel, "case": case, "gain": float(gain),
                           "gain_dB": 20.0 * math.log10(gain), "extra_delay_s": float(delay_s),
                           "t_on_s": t_on_s, "gains_source": gains_source, "seed": m.get("seed"),
                           "status": status, "message": m.get("message"), "t_final_s": m.get("t_final_s"),
                           "errors_after_s": m.get("errors_after_s")}
    for a in ANGLES:
        row[f"max_attitude_error_{a}_deg"] = m.get(f"max_angle_error_{a}_deg")
    row["max_attitude_error_deg"] = m.get("max_angle_error_deg")
    for a in ANGLES:
        row[f"rms_attitude_error_{a}_deg"] = m.get(f"rms_angle_error_{a}_deg")
    row["rms_attitude_error_deg"] = m.get("rms_angle_error_deg")
    row["max_alpha_deg"] = m.get("max_alpha_deg")  # while q > 1 kPa
    noz = m.get("max_nozzle_angle_deg")
    row["max_nozzle_angle_deg"] = noz
    row["max_nozzle_fraction"] = noz / lim_deg if noz is not None else None
    row["saturation_fraction"] = m.get("saturation_fraction")
    alt, fpa = m.get("burnout_altitude_m"), m.get("burnout_flight_path_angle_deg")
    row["burnout_altitude_m"] = alt if reached else None
    row["burnout_flight_path_angle_deg"] = fpa if reached else None
    row["burnout_altitude_error_m"] = alt - target.altitude_m if reached and alt is not None else None
    row["burnout_fpa_error_deg"] = fpa - target.flight_path_angle_deg if reached and fpa is not None else None
    errs = [row[f"max_attitude_error_{a}_deg"] for a in ANGLES]
    row["controlled"] = reached
    row["attitude_ok"] = all(e is not None and math.isfinite(e) and e < MAX_ATTITUDE_ERROR_DEG for e in errs)
    row["pass"] = bool(row["controlled"] and row["attitude_ok"])
    row["wall_s"] = run.wall_s
    return row


def fly_one(law: str, channel: str | None = None, *, gain: float = 1.0, delay_s: float = 0.0, t_on_s: float = 0.0,
            seed: int = 1, schedule: GainSchedule | None = None, program: GravityTurn | None = None,
            vehicle: Vehicle | None = None, case: str = "custom") -> dict[str, Any]:
    """One verification flight with ``gain`` / ``delay_s`` inserted in ``channel``.

    Parameters
    ----------
    law : str
        ``pid`` or ``uir``.
    channel : str or None
        ``x``, ``y`` or ``z``; None: no insertion (the nominal flight).
    gain, delay_s : float
        Loop-gain factor (> 0) and extra delay (s) at the channel's break point.
    t_on_s : float
        Insertion on from this time, s.
    seed : int
        Sensor and disturbance seed.
    schedule, program, vehicle
        Default: the law's shipped schedule, the shipped program, the built-in vehicle.
    case : str
        Label of the row.

    Returns
    -------
    dict
        The row (see the module docstring).
    """
    (lw,) = _names("law", [law], LAWS)
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    if schedule is not None and (not isinstance(schedule, GainSchedule) or schedule.law != lw):
        raise ConfigError(f"schedule must be a GainSchedule of law {lw!r}")
    ins = make_insertion(channel, gain, delay_s, t_on_s) if channel is not None else None
    target = BurnoutTarget()
    run = verify_run(lw, vehicle=veh, schedule=schedule if schedule is not None else default_schedule(lw),
                     program=prog, seed=seed, feedback="estimated", disturbances="all", target=target,
                     insertion=ins)
    return _row(run, law=lw, channel=channel, case=case, gain=gain if ins else 1.0,
                delay_s=delay_s if ins else 0.0, t_on_s=float(t_on_s) if ins else None,
                gains_source="given" if schedule is not None else "shipped", vehicle=veh, target=target)


# --------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MarginFloorResult:
    """The flights of :func:`run`.

    Attributes
    ----------
    rows : list of dict
        One per flight: the nominal flight of each law first (case ``nominal``, channel
        None), then law x channel x case. Keys: see the module docstring.
    meta : dict
        Settings, requirement, vehicle, wall time.
    """

    rows: list[dict[str, Any]]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def all_pass(self) -> bool:
        """Every flight (the nominal ones included) passes."""
        return bool(self.rows) and all(r["pass"] for r in self.rows)

    @property
    def failures(self) -> list[dict[str, Any]]:
        """The rows that do not pass."""
        return [r for r in self.rows if not r["pass"]]

    def row(self, law: str, channel: str | None, case: str) -> dict[str, Any]:
        """The row of ``law``, ``channel`` (None for the nominal) and ``case``."""
        for r in self.rows:
            if r["law"] == law and r["channel"] == channel and r["case"] == case:
                return r
        raise ConfigError(f"no row for law {law!r}, channel {channel!r}, case {case!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite floats as None)."""
        return json_safe({"kind": "launchctl.margin_floor_flights", "version": 1, "meta": self.meta,
                          "all_pass": self.all_pass, "rows": self.rows})

    def table(self) -> str:
        """A plain-text table, one line per flight (angles deg, burnout errors km / deg)."""
        def f(v: Any, fmt: str) -> str:
            return format(v, fmt) if isinstance(v, int | float) and math.isfinite(v) else "-"

        lines = [f"{'law':>4} {'ch':>2} {'case':>11} {'gain':>6} {'delay_s':>7} {'status':>12} "
                 f"{'max_psi':>7} {'max_th':>7} {'max_phi':>7} {'rms':>6} {'alpha':>5} {'noz':>5} "
                 f"{'dh_km':>6} {'dfpa':>6}  result"]
        for r in self.rows:
            lines.append(f"{r['law']:>4} {r['channel'] or '-':>2} {r['case']:>11} {f(r['gain'], '6.3f'):>6} "
                         f"{f(r['extra_delay_s'], '7.3f'):>7} {r['status']:>12} "
                         f"{f(r['max_attitude_error_psi_deg'], '7.3f'):>7} "
                         f"{f(r['max_attitude_error_theta_deg'], '7.3f'):>7} "
                         f"{f(r['max_attitude_error_phi_deg'], '7.3f'):>7} "
                         f"{f(r['rms_attitude_error_deg'], '6.3f'):>6} {f(r['max_alpha_deg'], '5.2f'):>5} "
                         f"{f(r['max_nozzle_fraction'], '5.2f'):>5} "
                         f"{f(r['burnout_altitude_error_m'] / 1e3 if r['burnout_altitude_error_m'] is not None else None, '6.2f'):>6} "
                         f"{f(r['burnout_fpa_error_deg'], '6.2f'):>6}  {'pass' if r['pass'] else 'FAIL'}")
        n_fail = len(self.failures)
        lines.append(f"requirement: status done and max attitude error < {MAX_ATTITUDE_ERROR_DEG:g} deg after "
                     f"t = {self.meta.get('errors_after_s', '?')} s; "
                     + ("all flights pass" if self.all_pass else f"{n_fail} of {len(self.rows)} flights FAIL"))
        return "\n".join(lines)


def run(laws: Sequence[str] = ("pid", "uir"), channels: Sequence[str] = ("x", "y"),
        cases: Sequence[str] = ("gain_-6dB", "gain_+6dB", "delay_100ms"), seed: int = 1,
        gains: GainSchedule | Mapping[str, GainSchedule] | None = None, program: GravityTurn | None = None,
        vehicle: Vehicle | None = None, workers: int = 1, *, insertion_from: str = "liftoff",
        nominal: bool = True) -> MarginFloorResult:
    """Fly the margin-floor flights: every law x channel x case, plus each law's nominal.

    Parameters
    ----------
    laws : sequence of str
        Out of ``pid``, ``uir``.
    channels : sequence of str
        Out of ``x``, ``y``, ``z`` (the requirement: ``x`` and ``y``, the tilt loops).
    cases : sequence of str
        Out of :data:`CASES`: ``gain_-6dB``, ``gain_+6dB``, ``delay_100ms``.
    seed : int
        Sensor and disturbance seed (the same for every flight).
    gains : GainSchedule or mapping law -> GainSchedule, optional
        Schedules to fly; laws without one fly the shipped schedule.
    program : GravityTurn, optional
        Pitch program (default: the shipped one).
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    workers : int
        Processes (1: in this process; > 1: a ProcessPoolExecutor). The flights are
        deterministic, so the rows do not depend on it.
    insertion_from : str
        ``liftoff`` (default, ``t_on_s = 0``) or ``pitch_over_end`` (``t_on_s`` = the
        program's ``transient_end_s``).
    nominal : bool
        Also fly each law without insertion (reference rows).

    Returns
    -------
    MarginFloorResult
    """
    t_start = time.perf_counter()
    lws = _names("laws", laws, LAWS)
    chs = _names("channels", channels, CHANNELS)
    cs = _names("cases", cases, tuple(CASES))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if program is not None and not isinstance(program, GravityTurn):
        raise ConfigError(f"program must be a GravityTurn, got {type(program).__name__}")
    if vehicle is not None and not isinstance(vehicle, Vehicle):
        raise ConfigError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    scheds = _schedules(gains, lws)
    t_on = _t_on(insertion_from, prog)
    target = BurnoutTarget()

    # (row labels, verify_run call): launchctl functions only, so that they pickle to workers
    jobs: list[tuple[dict[str, Any], Any]] = []
    for lw in lws:
        sched, src = scheds[lw]
        base: dict[str, Any] = dict(vehicle=veh, schedule=sched, program=prog, seed=seed, feedback="estimated",
                    disturbances="all", target=target)
        labels: dict[str, Any] = dict(law=lw, gains_source=src, vehicle=veh, target=target)
        if nominal:
            jobs.append(({**labels, "channel": None, "case": "nominal", "gain": 1.0, "delay_s": 0.0,
                          "t_on_s": None}, partial(verify_run, lw, **base)))
        for ch in chs:
            for c in cs:
                g, d = CASES[c]
                ins = make_insertion(ch, g, d, t_on)
                jobs.append(({**labels, "channel": ch, "case": c, "gain": g, "delay_s": d, "t_on_s": t_on},
                             partial(verify_run, lw, insertion=ins, **base)))
    rows: list[dict[str, Any]] = []
    if workers == 1:
        for lab, call in jobs:
            rows.append(_row(call(), **lab))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx, initializer=_worker_init) as ex:
            futs = [ex.submit(call) for _, call in jobs]
            for (lab, _), fu in zip(jobs, futs, strict=True):
                rows.append(_row(fu.result(), **lab))  # the SimResult is dropped after the row
    errors_after = next((r["errors_after_s"] for r in rows if r.get("errors_after_s") is not None), None)
    meta = {"laws": list(lws), "channels": list(chs), "cases": list(cs), "seed": seed,
            "case_values": {c: {"gain": CASES[c][0], "extra_delay_s": CASES[c][1]} for c in cs},
            "insertion_from": insertion_from, "t_on_s": t_on, "errors_after_s": errors_after,
            "requirement": {"max_attitude_error_deg": MAX_ATTITUDE_ERROR_DEG, "status": "done",
                            "window": "after the pitch-over transient (program transient_end_s)"},
            "feedback": "estimated", "disturbances": "all",
            "gains_source": {lw: scheds[lw][1] for lw in lws},
            "program": "given" if program is not None else "shipped",
            "vehicle": veh.name, "config_hash": veh.config_hash(),
            "burnout_target": {"altitude_m": target.altitude_m, "flight_path_angle_deg": target.flight_path_angle_deg},
            "workers": workers, "n_flights": len(rows), "wall_time_s": time.perf_counter() - t_start,
            "flight_time_s": sum(r["wall_s"] for r in rows)}
    return MarginFloorResult(rows, meta)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring); returns the exit status."""
    ap = argparse.ArgumentParser(description=(__doc__ or NAME).splitlines()[0])
    ap.add_argument("--laws", default="pid,uir", help="comma list out of pid, uir (default: both)")
    ap.add_argument("--channels", default="x,y", help="comma list out of x, y, z (default: x,y)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma list out of {', '.join(CASES)}")
    ap.add_argument("--seed", type=int, default=1, help="sensor and disturbance seed (default 1)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--insertion-from", default="liftoff", choices=INSERTION_FROM,
                    help="insertion on from lift-off (default) or from the end of the pitch-over")
    ap.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    ap.add_argument("--out", default=None, help="write the JSON to this file (atomically)")
    a = ap.parse_args(argv)
    try:
        res = run(laws=a.laws, channels=a.channels, cases=a.cases, seed=a.seed, workers=a.workers,
                  insertion_from=a.insertion_from)
        doc = json.dumps(res.to_dict(), indent=2, allow_nan=False) + "\n"
        if a.out:
            atomic_write_text(a.out, doc)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(doc if a.json else res.table() + f"\nwall time {res.meta['wall_time_s']:.1f} s")
    return 0 if res.all_pass else 1


if __name__ == "__main__":
    sys.exit(main())
