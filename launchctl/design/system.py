"""Guidance and attitude designed as one system, on the loop that flies.

:func:`design_flight_control` designs the PID and UIR schedules and the guidance gains
together, from the vehicle and the linear path, in this order:

1. **Attitude laws** on the frozen-time models (:func:`launchctl.design.synthesis.design_pid`,
   :func:`~launchctl.design.synthesis.design_uir`): loop shaping at the nozzle command.
2. **Bandwidth separation of the guidance loops** (the rule, :class:`GuidanceDesignRule`):
   each guidance loop that closes through an attitude loop gets the largest gain of its
   ladder for which, at every slice and for both laws,

   * the guidance loop's crossover (the flown loop broken at the guidance's angle output,
     every other loop closed) is at most ``1/separation_ratio`` of the attitude crossover
     of the same channel (the loop broken at its nozzle command), and
   * every flown-loop margin requirement holds at that channel's break points (nozzle
     command, sensed angle, sensed rate, guidance output).

   The cross-range steering (``crossrange_omega_rad_s``) closes through the out-of-plane
   channel y, the path feedback (``path_gain``) and the terminal guidance through the
   pitch channel x. Gains are tried from the largest down (the terminal guidance's freeze
   time-to-go from the shortest up), and the slices in order of decreasing dynamic
   pressure (the terminal search: from burnout back), so a candidate that fails is
   usually rejected at its first slice. The cross-range steering is then scheduled
   (:func:`_schedule_crossrange`): each larger rung flies from the first slice after which
   it passes the same checks to burnout, ramped in over the rule's blend time; the
   cross-range integral is searched on the scheduled loop.
3. **Pitch-plane load relief** (``pitch_load_relief``, the fraction of the air-relative
   velocity direction the pitch reference follows): chosen on the models, as the ladder
   value that minimizes the largest RMS of ``q alpha`` under Dryden lateral turbulence
   (MIL-F-8785C, :func:`launchctl.core.wind.dryden_shaping_filter`) over the slices of high
   dynamic pressure, both laws, computed from the closed flown loop's steady-state
   covariance (a Lyapunov equation). In the linear models the load relief enters only
   through the wind (on the nominal, air-relative and inertial directions move together
   with the velocity), so it leaves every margin unchanged: the final analysis checks it.
4. **The final check**: the flown-loop margins of both laws at every slice and at every
   break point (:data:`launchctl.design.flown.ALL_POINTS`), and the separation per slice.

The result (:class:`FlightControlDesign`) holds both schedules, the program with the
designed guidance gains, the flown analyses, and every candidate tried (the search table).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import control as ct
import numpy as np

from launchctl.design.flown import (
    ALL_POINTS,
    BANDWIDTH_SEPARATION,
    CHANNEL_BREAK,
    CHANNEL_GUIDANCE,
    FROZEN_STATES,
    FlownAnalysis,
    FlownLoopConfig,
    analyse_flown,
    build_flown_loop,
    flown_interconnect,
    flown_slice_margins,
    flown_slices,
    prepare_loop,
)
from launchctl.design.loops import LoopConfig
from launchctl.design.requirements import MarginRequirements
from launchctl.design.synthesis import DesignResult, PIDDesignRule
from launchctl.errors import ConfigError
from launchctl.laws import get_law
from launchctl.linear.linearize import LIN_INPUTS, LIN_OUTPUTS, LIN_STATES

#: The break points of each tilt channel checked during the guidance search.
CHANNEL_POINTS: dict[str, tuple[str, ...]] = {
    "x": ("xi_cmd", "phi_meas", "p_meas", "phi_ref"),
    "y": ("zeta_cmd", "theta_meas", "q_meas", "theta_ref"),
}
#: The guidance gain (a :class:`launchctl.flight.guidance.GravityTurn` field) each search sets, and
#: the channel whose break points it is checked at: the cross-range steering (y), the
#: terminal guidance's freeze time-to-go (x: its gains grow as the time-to-go falls, so it
#: flies its last correction open loop from the freeze on) and the path feedback (x).
CHANNEL_GAIN = {"y": "crossrange_omega_rad_s", "y_integral": "crossrange_integral_rad_per_m_s",
                "terminal": "terminal_freeze_s", "x": "path_gain"}
SEARCH_CHANNEL = {"y": "y", "y_integral": "y", "terminal": "x", "x": "x"}


@dataclass(frozen=True)
class GuidanceDesignRule:
    """The rule that sets the guidance gains (see the module docstring).

    Attributes
    ----------
    separation_ratio : float
        Attitude crossover / guidance crossover, at least (default 5).
    crossrange_ladder_rad_s : tuple of float
        Candidate cross-range steering frequencies, rad/s, tried from the largest down.
    path_gain_ladder : tuple of float
        Candidate path-feedback gains (rad of reference per rad of path-angle error),
        tried from the largest down. Below about 1 the path mode is unstable (the gravity
        turn's own instability is not held), which the eigenvalue check catches.
    crossrange_integral_ladder : tuple of float
        Candidate gains of the cross-range integral (rad of tilt per m s of integrated
        cross-range position), tried from the largest down after the steering frequency:
        the integral holds the out-of-plane drift at zero against a constant tilt error
        (the attitude sensor's misalignment); its equivalent integral frequency
        ``k_i a_T / w^2`` grows with the thrust acceleration, so the late, thin-air slices
        limit it through the guidance loop's own margins at ``theta_ref``.
    terminal_freeze_ladder_s : tuple of float
        Candidate freeze times-to-go of the terminal guidance (s), tried from the
        shortest up (only when the program has it on): the terminal law's gains grow as
        the time-to-go falls, so from the freeze on it flies its last correction open
        loop; the shortest freeze whose loop keeps the separation and the margins wins.
    load_relief_ladder : tuple of float
        Candidate pitch-plane load-relief fractions in [0, 1].
    load_relief_qbar_fraction : float
        The load relief is scored on the slices whose dynamic pressure is at least this
        fraction of the flight's maximum.
    turbulence_sigma_mps, turbulence_length_m : float
        Dryden lateral turbulence of the load-relief score (intensity, m/s; scale length,
        m: MIL-F-8785C's 1750 ft above 2000 ft).
    allowance_gain_dB, allowance_phase_deg, allowance_disk_alpha : float
        What the search asks above the requirements (gain margins, phase margin, disk
        alpha), so that the dispersed vehicles keep them too: without it the largest path
        gain that passed (3) left the nominal PID loop 30.1 deg of phase margin at
        ``phi_meas`` and 15 of 100 dispersed linear models below 30 deg. The final check
        uses the requirements themselves.
    crossrange_schedule : bool
        Schedule the cross-range steering along the flight (default True): after the
        constant frequency ``w0`` (the largest rung passing at every slice), each larger
        rung of ``crossrange_ladder_rad_s`` is flown from the earliest slice after which it
        passes the same checks at every later slice, ramped in linearly over
        ``crossrange_schedule_blend_s`` (s, default 30: three time constants ``1/w0`` of
        the cross-range loop; a 10 s ramp made the nonlinear pulse response inside the
        ramp grow, +0.045 1/s at 0.27 rad/s for PID at 145 s, where the frozen models are
        stable) from there. The attitude loops get faster relative to the guidance toward
        burnout, so the late flight affords a stiffer cross-range loop: it holds the
        out-of-plane drift that the attitude sensor's unobservable misalignment and the
        late nozzle noise cause.
    """

    separation_ratio: float = BANDWIDTH_SEPARATION
    crossrange_ladder_rad_s: tuple[float, ...] = (0.2, 0.14, 0.1, 0.07, 0.05, 0.035)
    path_gain_ladder: tuple[float, ...] = (3.0, 2.0, 1.5, 1.0)
    terminal_freeze_ladder_s: tuple[float, ...] = (8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0)
    crossrange_integral_ladder: tuple[float, ...] = (6e-5, 4e-5, 3e-5, 2e-5, 1.5e-5, 1e-5, 5e-6, 0.0)
    load_relief_ladder: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    load_relief_qbar_fraction: float = 0.5
    turbulence_sigma_mps: float = 2.0
    turbulence_length_m: float = 533.4
    allowance_gain_dB: float = 1.0
    allowance_phase_deg: float = 3.0
    allowance_disk_alpha: float = 0.05
    crossrange_schedule: bool = True
    crossrange_schedule_blend_s: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.separation_ratio) and self.separation_ratio >= 1.0):
            raise ConfigError(f"guidance_rule.separation_ratio must be >= 1, got {self.separation_ratio!r}")
        for name in ("crossrange_ladder_rad_s", "path_gain_ladder", "load_relief_ladder", "terminal_freeze_ladder_s",
                     "crossrange_integral_ladder"):
            lad = getattr(self, name)
            if not lad or not all(isinstance(v, int | float) and math.isfinite(v) and v >= 0 for v in lad):
                raise ConfigError(f"guidance_rule.{name} must be a non-empty list of finite numbers >= 0, got {lad!r}")
        if any(v > 1.0 for v in self.load_relief_ladder):
            raise ConfigError(f"guidance_rule.load_relief_ladder values must be in [0, 1], got {self.load_relief_ladder}")
        for name in ("allowance_gain_dB", "allowance_phase_deg", "allowance_disk_alpha"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"guidance_rule.{name} must be a finite number >= 0, got {v!r}")
        if not 0.0 < self.load_relief_qbar_fraction <= 1.0:
            raise ConfigError("guidance_rule.load_relief_qbar_fraction must be in (0, 1], got "
                              f"{self.load_relief_qbar_fraction!r}")
        if not isinstance(self.crossrange_schedule, bool):
            raise ConfigError(f"guidance_rule.crossrange_schedule must be true or false, got {self.crossrange_schedule!r}")
        for name in ("turbulence_sigma_mps", "turbulence_length_m", "crossrange_schedule_blend_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"guidance_rule.{name} must be > 0, got {v!r}")


@dataclass
class FlightControlDesign:
    """Both attitude schedules and the guidance gains, designed together.

    ``flown[law]`` is the final flown-loop analysis (every slice, every break point);
    ``search`` the candidates the guidance rule tried (channel, gain, law, whether it
    passed, the first failing slice and check); ``load_relief`` the turbulence score of
    each load-relief candidate; ``timings_s`` where the time went; ``reused_margins`` the
    number of (law, slice, break point) margins of the final check taken from the last
    guidance search instead of computed again (the same loops, see :func:`_reusable`).
    """

    attitude: dict[str, DesignResult]
    program: Any
    path: Any
    flown: dict[str, FlownAnalysis]
    rule: GuidanceDesignRule
    search: list[dict[str, Any]] = field(default_factory=list)
    load_relief: list[dict[str, Any]] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    reused_margins: int = 0

    @property
    def laws(self) -> tuple[str, ...]:
        """The designed laws' names (:mod:`launchctl.laws`), in design order."""
        return tuple(self.attitude)

    @property
    def pid(self) -> DesignResult:
        """The PID design (``attitude["pid"]``)."""
        return self.attitude["pid"]

    @property
    def uir(self) -> DesignResult:
        """The UIR design (``attitude["uir"]``)."""
        return self.attitude["uir"]

    @property
    def schedules(self) -> dict[str, Any]:
        return {law: res.schedule for law, res in self.attitude.items()}

    def separation_ok(self) -> bool:
        """The bandwidth-separation rule at every slice, both tilt channels, both laws.

        Returns
        -------
        bool
            True when every attitude / guidance crossover ratio of the flown analyses is at
            least ``rule.separation_ratio`` (a guidance loop without crossover passes).
        """
        for fa in self.flown.values():
            for ch in fa.separation()["channels"].values():
                if not all(r["ratio"] is None or r["ratio"] >= self.rule.separation_ratio for r in ch["rows"]):
                    return False
        return True

    @property
    def all_pass(self) -> bool:
        """Every flown-loop requirement of both laws, and the separation rule."""
        return all(fa.all_pass for fa in self.flown.values()) and self.separation_ok()

    def guidance_gains(self) -> dict[str, Any]:
        """The designed guidance gains of the program (plain data).

        Returns
        -------
        dict
            ``crossrange_omega_rad_s`` (rad/s), ``crossrange_integral_rad_per_m_s``,
            ``path_gain``, ``pitch_load_relief``, ``crossrange_load_relief``; with the terminal
            guidance on, ``terminal_freeze_s`` (s); with a cross-range schedule,
            ``crossrange_schedule`` as ``[t_s, omega_rad_s]`` rows.
        """
        p = self.program
        out: dict[str, Any] = {"crossrange_omega_rad_s": p.crossrange_omega_rad_s,
               "crossrange_integral_rad_per_m_s": p.crossrange_integral_rad_per_m_s, "path_gain": p.path_gain,
               "pitch_load_relief": p.pitch_load_relief, "crossrange_load_relief": p.crossrange_load_relief}
        if getattr(p, "terminal_gain", 0.0) > 0:
            out["terminal_freeze_s"] = p.terminal_freeze_s
        if getattr(p, "crossrange_schedule_t_s", ()):
            out["crossrange_schedule"] = [[float(t), float(w)] for t, w in
                                          zip(p.crossrange_schedule_t_s, p.crossrange_schedule_omega_rad_s,
                                              strict=True)]
        return out

    def summary(self) -> dict[str, Any]:
        """Plain data: the guidance gains, the verdicts, the worst margins, the search.

        Returns
        -------
        dict
            ``all_pass``, ``separation_ok``, ``guidance_gains`` (:meth:`guidance_gains`),
            ``rule``, ``search``, ``load_relief``, ``timings_s``, and ``laws``: per law
            ``flown_all_pass``, ``flown_failures`` (count), ``alone_all_pass`` (the attitude
            loop alone), ``worst`` (per break point, the worst value of each margin) and
            ``separation_worst_ratio`` (per tilt channel).
        """
        out: dict[str, Any] = {"all_pass": self.all_pass, "separation_ok": self.separation_ok(),
                               "guidance_gains": self.guidance_gains(), "rule": asdict(self.rule),
                               "search": self.search, "load_relief": self.load_relief,
                               "timings_s": self.timings_s, "laws": {}}
        for law, fa in self.flown.items():
            sep = fa.separation()["channels"]
            out["laws"][law] = {
                "flown_all_pass": fa.all_pass, "flown_failures": len(fa.failures()),
                "alone_all_pass": self.attitude[law].all_pass,
                "worst": {p: {k: v["value"] for k, v in fa.worst()[p].items()} for p in fa.points},
                "separation_worst_ratio": {c: v["worst"]["ratio"] for c, v in sep.items()}}
        return out


def _slice_order(path: Any) -> list[int]:
    q = np.array([s.data["dynamic_pressure_Pa"] for s in path.slices], dtype=float)
    return [int(i) for i in np.argsort(-q, kind="stable")]


def _check_slice(sm: Any, req: MarginRequirements, points: tuple[str, ...], ch: str,
                 ratio_min: float) -> list[str]:
    """The failed checks of one slice's margins at ``points`` (empty: it passes)."""
    bad = []
    for p in points:
        c = req.check(sm.siso[p])
        c.pop("nyquist_consistent", None)
        c["margins_verified"] = bool(all(sm.verified[p].values()))
        bad += [f"{p}:{k}" for k, v in c.items() if not v]
    wg = float(sm.siso[CHANNEL_GUIDANCE[ch]].crossover_rad_s)
    wa = float(sm.siso[CHANNEL_BREAK[ch]].crossover_rad_s)
    if math.isfinite(wg) and wg > 0 and wa / wg < ratio_min:
        bad.append(f"separation {wa / wg:.2f} < {ratio_min:g}")
    return bad


def _check_law(p2: Any, law: str, sched: Any, req: MarginRequirements, cfg: FlownLoopConfig, ch: str,
               value: float, order: list[int], ratio_min: float, keep: bool = False) -> dict[str, Any]:
    """One law's check of one guidance candidate: the channel's break points slice by slice
    in ``order``, stopping at the first failing slice (a worker process's job). ``keep``
    returns the margins too (``row["margins"][i][point] = (LoopMargins, verified)``)."""
    lc = SEARCH_CHANNEL[ch]
    row: dict[str, Any] = {"channel": ch, "gain": CHANNEL_GAIN[ch], "value": float(value), "law": law,
                           "pass": True, "slices_checked": 0, "first_failure": None}
    if keep:
        row["margins"] = {}
    for i in order:
        sl = p2.slices[i]
        sm = flown_slice_margins(sl, law, sched.at(sl.data["t_s"]), cfg, points=CHANNEL_POINTS[lc],
                                 mimo=False, mode_study=False)
        if keep:
            row["margins"][i] = {p: (sm.siso[p], sm.verified[p]) for p in CHANNEL_POINTS[lc]}
        row["slices_checked"] += 1
        bad = _check_slice(sm, req, CHANNEL_POINTS[lc], lc, ratio_min)
        if bad:
            row["pass"] = False
            row["first_failure"] = {"t_s": float(sl.data["t_s"]), "failed": bad}
            break
    return row


#: Slices per job of a candidate's parallel check (:func:`_check_candidate`).
CHECK_CHUNK = 5


def _check_candidate(p2: Any, schedules: dict[str, Any], req: MarginRequirements, cfg: FlownLoopConfig,
                     ch: str, value: float, order: list[int], ratio_min: float,
                     pool: Any = None, serial_all_laws: bool = False, keep: bool = False,
                     tail: Callable[[], None] | None = None,
                     on_checked: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Every law's check of one guidance candidate, slice by slice in ``order``; one row per law.

    Serial (``pool`` None): law after law, each stopping at its first failing slice, and
    no further law once one has failed (unless ``serial_all_laws``). In parallel: the slices are cut into chunks of
    :data:`CHECK_CHUNK` (in ``order``), and the (chunk, law) jobs go to the pool in that
    order, one per worker; once a chunk fails for any law, no later chunk is
    started, and every law's chunks up to it are completed. So a failure is found about as
    soon as in the serial order while both workers keep busy, and the outcome does not
    depend on the scheduling: the candidate passes when every chunk passes for every law.
    A law whose slices were not all checked (the candidate failed on the other law first)
    gets ``"pass": None`` and ``"complete": False``. ``tail`` (parallel only) is called once,
    when a worker is free, every check job has been handed out and none has failed: it may
    give the pool a speculative job (the next search's first candidate, which is needed
    when this candidate passes: :func:`design_flight_control`). ``on_checked(k)`` (the
    progress) is called with the number of slices checked by each law's check, or each
    job, as it ends.
    """
    laws = list(schedules)
    if pool is None:
        rows = []
        for law in laws:
            rows.append(_check_law(p2, law, schedules[law], req, cfg, ch, value, order, ratio_min, keep))
            rows[-1]["complete"] = True
            if on_checked is not None:
                on_checked(rows[-1]["slices_checked"])
            if not rows[-1]["pass"] and not serial_all_laws:
                break
        return rows
    chunks = [order[i:i + CHECK_CHUNK] for i in range(0, len(order), CHECK_CHUNK)]
    done = _check_chunks_parallel(pool, p2, schedules, req, cfg, ch, value, chunks, ratio_min, keep, tail, on_checked)
    return [_law_row_from_chunks(done, law, len(chunks), ch, value, keep) for law in laws]


def _check_chunks_parallel(pool: Any, p2: Any, schedules: dict[str, Any], req: MarginRequirements,
                           cfg: FlownLoopConfig, ch: str, value: float, chunks: list[list[int]], ratio_min: float,
                           keep: bool, tail: Callable[[], None] | None,
                           on_checked: Callable[[int], None] | None) -> dict[tuple[int, str], dict[str, Any]]:
    """The (chunk, law) jobs of :func:`_check_candidate` in parallel, up to the first failing
    chunk: each finished job's row by (chunk index, law)."""
    from concurrent.futures import FIRST_COMPLETED, wait

    laws = list(schedules)
    jobs = [(ci, law) for ci in range(len(chunks)) for law in laws]
    # one job per worker: a job already handed to a worker cannot be cancelled, and a
    # deeper queue makes a failing candidate wait for chunks it no longer needs
    depth = int(getattr(pool, "_max_workers", 2))
    done: dict[tuple[int, str], dict[str, Any]] = {}
    running: dict[Any, tuple[int, str]] = {}
    stop = len(chunks)  # index of the first failing chunk (all chunks until one fails)
    nxt = 0
    while True:
        while nxt < len(jobs) and len(running) < depth and jobs[nxt][0] <= stop:
            ci, law = jobs[nxt]
            fut = pool.submit(_check_law, p2, law, schedules[law], req, cfg, ch, value, chunks[ci], ratio_min, keep)
            running[fut] = (ci, law)
            nxt += 1
        if tail is not None and nxt == len(jobs) and len(running) < depth and stop == len(chunks):
            tail()
            tail = None
        if not running:
            break
        fin, _ = wait(list(running), return_when=FIRST_COMPLETED)
        for fut in fin:
            ci, law = running.pop(fut)
            done[ci, law] = fut.result()
            if on_checked is not None:
                on_checked(done[ci, law]["slices_checked"])
            if not done[ci, law]["pass"]:
                stop = min(stop, ci)
        for fut in [f for f, (ci, _) in running.items() if ci > stop]:
            if fut.cancel():
                running.pop(fut)
    return done


def _law_row_from_chunks(done: dict[tuple[int, str], dict[str, Any]], law: str, n_chunks: int, ch: str,
                         value: float, keep: bool) -> dict[str, Any]:
    """One law's row of :func:`_check_candidate` from its chunks' rows, in order, up to the
    first failing or missing chunk (missing: ``"pass": None``, ``"complete": False``)."""
    row: dict[str, Any] = {"channel": ch, "gain": CHANNEL_GAIN.get(ch), "value": float(value), "law": law,
                           "pass": True, "slices_checked": 0, "first_failure": None, "complete": True}
    if keep:
        row["margins"] = {}
    for ci in range(n_chunks):
        r = done.get((ci, law))
        if r is None:
            row["pass"], row["complete"] = None, False
            break
        row["slices_checked"] += r["slices_checked"]
        if keep:
            row["margins"].update(r["margins"])
        if not r["pass"]:
            row["pass"], row["first_failure"] = False, r["first_failure"]
            break
    return row


def _reusable(final_path: Any, p2: Any) -> bool:
    """True when every flown loop of ``final_path`` is the one of ``p2``: the same plant
    matrices and the same flight-computer linearization except the wind feedback
    (``guid_w``: the load relief enters the loop only through the wind input)."""
    if len(final_path.slices) != len(p2.slices):
        return False
    for a, b in zip(final_path.slices, p2.slices, strict=True):
        for k in ("A", "B", "C", "D"):
            if not np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k))):
                return False
        if a.fc is None or b.fc is None or set(a.fc) != set(b.fc):
            return False
        for k in a.fc:
            if k != "guid_w" and not np.array_equal(np.asarray(a.fc[k]), np.asarray(b.fc[k])):
                return False
    return True


#: The searches whose gains move the nominal flight (in plane: the relinearization flies it
#: again); the other searches' candidates share one nominal flight.
NEW_NOMINAL_SEARCHES = ("terminal", "x")


def _relinearize_job(path: Any, vehicle: Any, program: Any) -> Any:
    """:func:`launchctl.linear.linearize.relinearize_guidance` in a worker (a speculative job)."""
    from launchctl.linear.linearize import relinearize_guidance

    return relinearize_guidance(path, vehicle, program)


def _with_allowance(req: MarginRequirements, rule: GuidanceDesignRule) -> MarginRequirements:
    """The requirements the guidance search checks: the rule's allowance above them."""
    return replace(req, gain_margin_min_dB=req.gain_margin_min_dB + rule.allowance_gain_dB,
                   phase_margin_min_deg=req.phase_margin_min_deg + rule.allowance_phase_deg,
                   disk_alpha_min=req.disk_alpha_min + rule.allowance_disk_alpha)


def _try_gain(path: Any, vehicle: Any, program: Any, ch: str, value: float, schedules: dict[str, Any],
              req: MarginRequirements, cfg: FlownLoopConfig, rule: GuidanceDesignRule,
              pool: Any = None, keep: bool = False,
              relinearized: dict[Any, Any] | None = None,
              tail: Callable[[], None] | None = None,
              on_checked: Callable[[int], None] | None = None) -> tuple[Any, list[dict[str, Any]], Any]:
    """Check one candidate value of a guidance gain: ``(program or None, search rows, kept)``;
    ``kept`` (with ``keep``, for a passing candidate) is ``(path, {law: margins})``, the
    relinearized path and the margins computed on it (:func:`_check_law`). ``relinearized``
    maps programs to their relinearized paths already computed (a pure function of the
    program: :func:`launchctl.linear.linearize.relinearize_guidance`); a value may also be a
    future of it (a worker's speculative relinearization). ``tail``, ``on_checked``: see
    :func:`_check_candidate`."""
    from launchctl.linear.linearize import relinearize_guidance

    prog = replace(program, **{CHANNEL_GAIN[ch]: float(value)})
    p2 = (relinearized or {}).pop(prog, None)
    if p2 is not None and hasattr(p2, "result"):
        p2 = p2.result()
    if p2 is None:
        p2 = relinearize_guidance(path, vehicle, prog)
    req = _with_allowance(req, rule)
    # high dynamic pressure first (the attitude loops' tightest slices); the terminal
    # guidance's gains and the cross-range integral's grow toward burnout: last slices first
    order = _slice_order(p2) if ch not in ("terminal", "y_integral") else list(range(len(p2.slices)))[::-1]
    rows = _check_candidate(p2, schedules, req, cfg, ch, value, order, rule.separation_ratio, pool, keep=keep,
                            tail=tail, on_checked=on_checked)
    ok_all = all(r["pass"] is True for r in rows) and len(rows) == len(schedules)
    kept = None
    if keep:  # the margins leave the rows (the search table); a passing candidate keeps them
        margins = {r["law"]: r.pop("margins") for r in rows}
        if ok_all:
            kept = (p2, margins)
    return (prog if ok_all else None), rows, kept


def _schedule_crossrange(path: Any, vehicle: Any, program: Any, schedules: dict[str, Any],
                         req: MarginRequirements, cfg: FlownLoopConfig, rule: GuidanceDesignRule,
                         pool: Any = None, on_checked: Callable[[int], None] | None = None,
                         on_candidate: Callable[[str], None] | None = None) -> tuple[Any, list[dict[str, Any]]]:
    """The cross-range steering scheduled along the flight (``rule.crossrange_schedule``).

    Each rung of the ladder above the program's constant frequency ``w0`` is checked with
    the channel-y break points from burnout back (every law, the allowance of the search),
    stopping at the first failing slice: the rung may fly from the next slice on. The
    schedule holds ``w0`` up to the first such time, then ramps to each rung over
    ``rule.crossrange_schedule_blend_s`` from its time (never earlier than the end of the
    previous ramp), in at most :data:`launchctl.core.fcs.GT_XR_MAX` rows. ``on_checked``
    and ``on_candidate`` (the progress): see :func:`_check_candidate`, and called with each
    rung's name before it is checked.
    """
    from launchctl.core import fcs
    from launchctl.linear.linearize import relinearize_guidance

    w0 = float(program.crossrange_omega_rad_s)
    times = [float(s.data["t_s"]) for s in path.slices]
    order = list(range(len(times)))[::-1]
    reqa = _with_allowance(req, rule)
    rows_t: list[float] = []
    rows_w: list[float] = []
    search: list[dict[str, Any]] = []
    t_ready = -math.inf
    for w in sorted(set(float(v) for v in rule.crossrange_ladder_rad_s if v > w0)):
        if on_candidate is not None:
            on_candidate(f"crossrange schedule {w:g} rad/s")
        p2 = relinearize_guidance(path, vehicle, replace(program, crossrange_omega_rad_s=w))
        # the latest failing slice over the laws: in parallel it lies in the first failing chunk
        rows = _check_candidate(p2, schedules, reqa, cfg, "y", w, order, rule.separation_ratio, pool,
                                serial_all_laws=True, on_checked=on_checked)
        t_fail = -math.inf
        for r in rows:
            r["channel"] = "y_schedule"
            if r["first_failure"] is not None:
                t_fail = max(t_fail, float(r["first_failure"]["t_s"]))
        later = [t for t in times if t > t_fail]
        if not later:
            for r in rows:
                r["from_t_s"] = None
            search += rows
            break  # fails at the last slice: the larger rungs too
        t_on = max(later[0], t_ready)
        for r in rows:
            r["from_t_s"] = t_on
        search += rows
        if len(rows_t) + 2 > fcs.GT_XR_MAX or t_on >= times[-1]:
            break
        if not rows_t:
            rows_t, rows_w = [t_on], [w0]
        elif t_on > rows_t[-1]:
            rows_t.append(t_on)
            rows_w.append(rows_w[-1])
        t_ready = t_on + rule.crossrange_schedule_blend_s
        rows_t.append(t_ready)
        rows_w.append(w)
    prog = replace(program, crossrange_schedule_t_s=tuple(rows_t), crossrange_schedule_omega_rad_s=tuple(rows_w))
    return prog, search


def design_law(law: str, path: Any, req: MarginRequirements | None = None, loop_config: LoopConfig | None = None,
               rule: Any = None, *, servo_bandwidth_rad_s: float | None = None,
               max_deflection_rad: float | None = None, progress: Any = None) -> DesignResult:
    """The registered law ``law``'s own design rule (:meth:`launchctl.laws.ControlLaw.design`),
    with its progress: ``progress(done, total)`` in steps (the built-in laws: ``2 n`` for
    ``n`` slices, each slice designed, then analysed). A law whose ``design`` takes no
    ``progress`` (a plug-in) is designed without it, and its steps (``2 n``) are reported
    when it is done. The progress changes nothing in the design.

    Parameters
    ----------
    law : str
        A registered law (:func:`launchctl.laws.law_names`).
    path : launchctl.linear.linearize.LinearPath
        The linear models along the flight.
    req : MarginRequirements, optional
        Requirements (default: the law's, usually :class:`MarginRequirements`).
    loop_config : LoopConfig, optional
        The loop delay of the attitude-loop design (default: the law's, 20 ms).
    rule : Any, optional
        The law's design rule (the built-in laws: a :class:`PIDDesignRule`); None: its
        default rule.
    servo_bandwidth_rad_s : float, optional
        Servo bandwidth, rad/s (default: recorded in the path).
    max_deflection_rad : float, optional
        Nozzle deflection limit, rad (the UIR's switching-gain cap; default: recorded in the
        path).
    progress : callable, optional
        ``progress(done, total)``, as above.

    Returns
    -------
    DesignResult
        The law's designed schedule with its margins.
    """
    import inspect

    obj = get_law(law)
    kw: dict[str, Any] = {"servo_bandwidth_rad_s": servo_bandwidth_rad_s, "max_deflection_rad": max_deflection_rad}
    if progress is None:
        return obj.design(path, req, loop_config, rule, **kw)
    try:
        params = list(inspect.signature(obj.design).parameters.values())
    except (TypeError, ValueError):
        params = []
    takes = any(p.name == "progress" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)
    if takes:
        return obj.design(path, req, loop_config, rule, progress=progress, **kw)
    res = obj.design(path, req, loop_config, rule, **kw)
    progress(2 * len(path.slices), 2 * len(path.slices))
    return res


#: In a worker of a pool made with a step counter (:func:`_law_pool`): the shared counter
#: the attitude-law designs add their steps to (the parent reads it for the progress).
_WORKER_STEPS: Any = None


def _pool_worker_init(counter: Any = None) -> None:
    """A design worker's initializer: :func:`launchctl.design.blas.worker_init`, and the
    shared step counter of the progress (None: no progress)."""
    global _WORKER_STEPS
    from launchctl.design.blas import worker_init

    worker_init()
    _WORKER_STEPS = counter


def _shared_steps(counter: Any) -> Callable[[int, int], None]:
    """A law design's ``progress(done, total)`` that adds its new steps to ``counter``."""
    last = [0]

    def add(done: int, total: int) -> None:
        with counter.get_lock():
            counter.value += int(done) - last[0]
        last[0] = int(done)

    return add


def _step_counter() -> Any:
    """A step counter the forked design workers share (None where there is no fork)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    return multiprocessing.get_context("fork").Value("q", 0)


def _watch_steps(futs: list[Any], counter: Any, report: Callable[[int], None], every_s: float = 0.25) -> None:
    """Until the futures ``futs`` are done: ``report(counter's value)`` every ``every_s``."""
    from concurrent.futures import wait

    pending = set(futs)
    while pending:
        _, pending = wait(pending, timeout=every_s)
        if counter is not None:
            report(int(counter.value))


def _design_law(law: str, path: Any, req: MarginRequirements, lcfg: LoopConfig, rule: Any,
                bw: float, k_max: float, progress: Any = None) -> DesignResult:
    """The registered law's own design rule (:func:`design_law`); in a worker of a pool with
    a step counter, its steps are added to the counter."""
    if progress is None and _WORKER_STEPS is not None:
        progress = _shared_steps(_WORKER_STEPS)
    return design_law(law, path, req, lcfg, rule, servo_bandwidth_rad_s=bw, max_deflection_rad=k_max,
                      progress=progress)


def _relief_responses(p0: Any, p1: Any, law: str, sched: Any, cfg: FlownLoopConfig,
                      idx: list[int]) -> list[tuple[Any, Any]]:
    out = []
    for i in idx:
        g = sched.at(p0.slices[i].data["t_s"])
        out.append((wind_alpha_response(p0.slices[i], law, g, cfg), wind_alpha_response(p1.slices[i], law, g, cfg)))
    return out


def _final_check(path: Any, sched: Any, req: MarginRequirements, cfg: FlownLoopConfig,
                 precomputed: dict[int, dict[str, Any]] | None = None,
                 on_slice: Callable[[], None] | None = None) -> FlownAnalysis:
    """:func:`launchctl.design.flown.analyse_flown` of every break point (single-loop margins);
    ``on_slice`` (the progress): called after each slice, the slices then analysed one by one
    (:func:`launchctl.design.flown.flown_slices`, the same per-slice results)."""
    if on_slice is None:
        return analyse_flown(path, sched, req, cfg, mimo=False, points=tuple(ALL_POINTS), precomputed=precomputed)
    rows = []
    for i in range(len(path.slices)):
        rows += _final_chunk(path, sched, cfg, [i], precomputed)
        on_slice()
    return FlownAnalysis(sched.law, rows, req, cfg, dict(path.meta or {}))


def _final_chunk(path: Any, sched: Any, cfg: FlownLoopConfig, idx: list[int],
                 precomputed: dict[int, dict[str, Any]] | None) -> list[Any]:
    """A part of :func:`_final_check` (the slices ``idx``): a worker's job."""
    pre = {i: precomputed[i] for i in idx if i in precomputed} if precomputed else None
    return flown_slices(path, sched, cfg, idx, mimo=False, points=tuple(ALL_POINTS), precomputed=pre)


#: Slices per job of the final check in parallel (the laws' checks share the workers).
FINAL_CHUNK = 10


def _final_check_parallel(pool: Any, path: Any, schedules: dict[str, Any], req: MarginRequirements,
                          cfg: FlownLoopConfig, pre: dict[str, Any],
                          on_slices: Callable[[int], None] | None = None) -> dict[str, FlownAnalysis]:
    """:func:`_final_check` of every law, cut into chunks of :data:`FINAL_CHUNK` slices that
    the workers share (the laws take unequal times: one job per law left a worker idle);
    the same per-slice results, assembled in slice order. ``on_slices(k)`` (the progress):
    called with each chunk's number of slices as it ends."""
    n = len(path.slices)
    chunks = [list(range(i, min(n, i + FINAL_CHUNK))) for i in range(0, n, FINAL_CHUNK)]
    futs = {(law, k): pool.submit(_final_chunk, path, sched, cfg, c, pre[law])
            for law, sched in schedules.items() for k, c in enumerate(chunks)}
    if on_slices is not None:
        from concurrent.futures import as_completed

        size = {f: len(chunks[k]) for (_, k), f in futs.items()}
        for f in as_completed(list(futs.values())):
            on_slices(size[f])
    out = {}
    for law, sched in schedules.items():
        rows = [sm for k in range(len(chunks)) for sm in futs[law, k].result()]
        out[law] = FlownAnalysis(sched.law, rows, req, cfg, dict(path.meta or {}))
    return out


def _law_pool(workers: int, counter: Any = None) -> Any:
    """A process pool for the per-law work (fork: the workers inherit the compiled code and
    the imports, so they start in milliseconds), or None to run serially. ``counter`` (a
    shared integer, the progress): the workers' attitude-law designs add their steps to it."""
    import multiprocessing

    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return None
    from concurrent.futures import ProcessPoolExecutor

    # one OpenBLAS thread per worker (launchctl.design.blas: 18.5 s against 15.1 s measured)
    return ProcessPoolExecutor(min(int(workers), 2), mp_context=multiprocessing.get_context("fork"),
                               initializer=_pool_worker_init, initargs=(counter,))


def _frozen_altitude(sl: Any) -> Any:
    """A copy of the slice with the atmosphere and gravity frozen at its altitude (as the
    margins are computed: :func:`launchctl.design.flown.build_flown_loop`)."""
    A = np.array(sl.A, dtype=float)
    fc = dict(sl.fc)
    gx = np.array(fc["guid_x"], dtype=float)
    for name in FROZEN_STATES:
        j = LIN_STATES.index(name)
        A[:, j] = 0.0
        gx[:, j] = 0.0
    fc["guid_x"] = gx
    return replace(sl, A=A, fc=fc)


#: Frequency grid of the turbulence response (rad/s).
TURBULENCE_OMEGA = np.logspace(-3, 2.5, 400)


def wind_alpha_system(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig) -> ct.StateSpace:
    """alpha / wind_y_E (rad per m/s) of the flown loop, every loop closed, altitude frozen,
    from the matrices of :func:`launchctl.design.flown.build_flown_loop` (numpy only).

    ``dX/dt = A_cl X + b_w w``, ``alpha = c_a X + d_aw w``: ``A_cl`` the closed flown loop,
    ``b_w`` its wind input (the plant's and the guidance's, through the law and the holds),
    ``c_a``, ``d_aw`` the slice's alpha output row. :func:`wind_alpha_interconnect` builds the
    same transfer from python-control's named interconnect (the tests compare the two); it
    is used instead when alpha reads a state the flown loop drops (the altitude, when the
    vehicle file's steady wind varies with it at the operating point).

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice, with its linearized flight computer (``sl.fc``).
    law : str
        A registered law.
    g : numpy.ndarray (3, 4)
        The law's gains per loop at the slice time.
    cfg : FlownLoopConfig
        Timing of the flown loop.

    Returns
    -------
    control.StateSpace
        SISO, input the cross-range wind ``wind_y_E`` (m/s), output the angle of attack
        alpha (rad).
    """
    fl = build_flown_loop(sl, law, g, cfg)
    i_a = LIN_OUTPUTS.index("alpha")
    i_w = LIN_INPUTS.index("wind_y_E")
    row = np.asarray(sl.C, dtype=float)[i_a]
    names = list(getattr(sl, "state_names", LIN_STATES))
    kept = [names.index(nm) for nm in fl.state_names[:fl.n_plant] if nm in names]
    dropped = [j for j in range(len(names)) if j not in kept]
    if np.any(row[dropped] != 0):
        # alpha reads a state no loop reads (the altitude, through a wind that varies with
        # it): the flown loop's matrices have dropped it, the named interconnect keeps it
        return wind_alpha_interconnect(sl, law, g, cfg)
    c = np.zeros((1, fl.A0.shape[0]))
    for k, nm in enumerate(fl.state_names[:fl.n_plant]):
        if nm in names:
            c[0, k] = row[names.index(nm)]
    d = np.array([[float(np.asarray(sl.D, dtype=float)[i_a, i_w])]])
    b = fl.Bext[:, [fl.ext_names.index("wind_y_E")]]
    return ct.ss(fl.a_closed, b, c, d)


def wind_alpha_interconnect(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig) -> ct.StateSpace:
    """alpha / wind_y_E from the named python-control interconnect of the flown loop
    (:func:`launchctl.design.flown.flown_interconnect`), altitude frozen: the second
    implementation of :func:`wind_alpha_system`.

    Parameters
    ----------
    sl, law
        As in :func:`wind_alpha_system`.
    g : numpy.ndarray (3, P)
        The law's gains per loop at the slice time.
    cfg : FlownLoopConfig
        Timing of the flown loop.

    Returns
    -------
    control.StateSpace
        SISO, ``wind_y_E`` (m/s) to alpha (rad), not reduced.
    """
    sys = flown_interconnect(_frozen_altitude(sl), law, g, cfg)
    return ct.ss(sys[["alpha"], ["wind_y_E"]])


def wind_alpha_response(sl: Any, law: str, g: np.ndarray, cfg: FlownLoopConfig) -> np.ndarray | None:
    """Frequency response alpha / wind_y_E (rad per m/s) of the flown loop on
    :data:`TURBULENCE_OMEGA`, altitude frozen; None when that transfer is unstable.

    Parameters
    ----------
    sl, law, g, cfg
        As in :func:`wind_alpha_system`.

    Returns
    -------
    numpy.ndarray (400,) of complex or None
        ``H(j w)`` at each frequency of :data:`TURBULENCE_OMEGA`, rad per m/s; None when the
        minimal realization has a pole with real part above 1e-8 rad/s.
    """
    # minimal realization with the neutral modes the wind cannot move deflated (as the margins)
    G = prepare_loop(wind_alpha_system(sl, law, g, cfg))
    # unstable: a pole in the right half-plane (a neutral mode left by the deflation, e.g.
    # at 1e-10 rad/s, is not excited by the wind: its residue vanishes)
    if G.nstates and np.max(np.linalg.eigvals(G.A).real) > 1e-8:
        return None
    return np.asarray(G(1j * TURBULENCE_OMEGA)).reshape(-1)


def turbulence_qalpha_rms(resp: np.ndarray | None, sl: Any, *, sigma_mps: float, length_m: float) -> float:
    """RMS of ``q alpha`` (Pa rad) in Dryden lateral turbulence from the response ``resp``.

    ``RMS^2 = q^2 integral |H(j w)|^2 Phi(w) dw`` with ``Phi`` the MIL-F-8785C lateral
    spectrum at the slice's airspeed (:func:`launchctl.core.wind.dryden_psd`), trapezoid
    rule on :data:`TURBULENCE_OMEGA`; an unstable response scores infinity.

    Parameters
    ----------
    resp : numpy.ndarray (400,) of complex or None
        alpha / wind_y_E on :data:`TURBULENCE_OMEGA`, rad per m/s
        (:func:`wind_alpha_response`); None: unstable.
    sl : launchctl.linear.linearize.LinearSlice
        The slice (its ``airspeed_mps`` and ``dynamic_pressure_Pa``).
    sigma_mps : float
        Turbulence intensity, m/s.
    length_m : float
        Turbulence scale length, m.

    Returns
    -------
    float
        RMS of ``q alpha``, Pa rad; ``inf`` when ``resp`` is None.
    """
    from launchctl.core.wind import dryden_psd

    if resp is None:
        return math.inf
    phi = dryden_psd(TURBULENCE_OMEGA, sigma_mps, length_m, float(sl.data["airspeed_mps"]), "lateral")
    var = float(np.trapezoid(np.abs(resp) ** 2 * phi, TURBULENCE_OMEGA))
    return float(sl.data["dynamic_pressure_Pa"]) * math.sqrt(max(var, 0.0))


def design_flight_control(vehicle: Any, path: Any, program: Any, *, req: MarginRequirements | None = None,
                          loop_config: LoopConfig | None = None, pid_rule: PIDDesignRule | None = None,
                          uir_rule: PIDDesignRule | None = None, rule: GuidanceDesignRule | None = None,
                          flown_config: FlownLoopConfig | None = None, workers: int = 2,
                          laws: Sequence[str] = ("pid", "uir"),
                          law_rules: dict[str, Any] | None = None, progress: Any = None) -> FlightControlDesign:
    """Design the attitude schedules of ``laws`` and the guidance gains together (module
    docstring).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle: its nozzle's servo bandwidth and deflection limit set the attitude
        designs, its timing the default flown loop.
    path : launchctl.linear.linearize.LinearPath
        The linear path of ``program``'s nominal flight (``lvctl linearize``).
    program : launchctl.flight.guidance.GravityTurn
        The targeted pitch program; its guidance gains are replaced by the designed ones
        (its kick, bias and nominal path are kept: the gains do not move the nominal).
    req : MarginRequirements, optional
        The flown-loop requirements (default: 6 dB, 30 deg, 100 ms, disk 0.5).
    loop_config : LoopConfig, optional
        The loop delay of the attitude-loop-alone designs (default :class:`LoopConfig`,
        20 ms).
    pid_rule, uir_rule : PIDDesignRule, optional
        The PID and UIR loop-shaping rules (default: each law's own).
    rule : GuidanceDesignRule, optional
        The guidance rule: ladders, separation ratio, allowances, load-relief score
        (default :class:`GuidanceDesignRule`).
    flown_config : FlownLoopConfig, optional
        Timing of the flown loop (default :meth:`FlownLoopConfig.from_vehicle`).
    laws : sequence of str
        The registered control laws to design (:mod:`launchctl.laws`; default PID and
        UIR); the guidance gains must hold for every one of them.
    law_rules : dict, optional
        ``{law: design rule}`` for any law (``pid_rule`` and ``uir_rule`` are the built-in
        laws' shorthands); a law without one uses its own default rule.
    workers : int
        Processes for the per-law work (the laws side by side; 1: serial, in this
        process). The schedules, the guidance gains and the final check do not depend on it;
        the search table does a little (in parallel the second law's check of a candidate the
        first law already rejected is recorded too).
    progress : callable, optional
        ``progress(phase, unit, done, total, note)`` as the design goes
        (:class:`launchctl.progress.Phases`; ``total`` None: not known in advance), in three
        phases: ``"attitude laws PID+UIR"`` (the laws' designs, in slices: a slice counts
        half when designed, whole when analysed on the smoothed schedule), ``"guidance
        search"`` (the slices checked over the candidates, not known in advance; ``note``
        names the candidate under test; it ends with a call with ``done == total``) and
        ``"final check"`` (the slices analysed, every law). The design does not depend on it.

    Returns
    -------
    FlightControlDesign
        The attitude designs, the program with the designed guidance gains, the path of
        the final check (the guidance relinearized on that program), the flown analyses,
        the search table, the load-relief scores and the timings.

    Raises
    ------
    ConfigError
        For a path without slices, a program without a nominal path table, or no (or an
        unknown) law.
    """
    req = req or MarginRequirements()
    rule = rule or GuidanceDesignRule()
    cfg = flown_config or FlownLoopConfig.from_vehicle(vehicle)
    lcfg = loop_config or LoopConfig()
    names = tuple(laws)
    _check_design_inputs(path, program, names)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rules: dict[str, Any] = {"pid": pid_rule, "uir": uir_rule, **(law_rules or {})}
    # the progress of the attitude laws designed in the workers: a shared step counter
    counter = _step_counter() if progress is not None and workers > 1 else None
    run = _DesignRun(vehicle, path, req, cfg, rule, _law_pool(workers, counter), progress)
    # the cross-range loop is the design's own: the steering frequency is searched with
    # the integral off and no schedule (whatever the given program holds), then the
    # schedule, then the integral on the scheduled loop
    prog = replace(program, crossrange_schedule_t_s=(), crossrange_schedule_omega_rad_s=(),
                   crossrange_integral_rad_per_m_s=0.0)
    try:
        attitude = _design_attitude(run, names, lcfg, rules, prog, counter)
        timings["attitude_laws"] = time.perf_counter() - t0
        schedules = {law: res.schedule for law, res in attitude.items()}

        t1 = time.perf_counter()
        prog, search, reuse = _search_guidance(run, prog, getattr(program, "terminal_gain", 0.0) > 0, schedules)
        timings["guidance_gains"] = time.perf_counter() - t1

        t2 = time.perf_counter()
        prog, relief = _choose_load_relief(run, prog, schedules)
        timings["load_relief"] = time.perf_counter() - t2

        t3 = time.perf_counter()
        final_path, flown, n_reused = _final_phase(run, prog, schedules, reuse)
        timings["final_check"] = time.perf_counter() - t3
    finally:
        if run.pool is not None:
            run.pool.shutdown(wait=True, cancel_futures=True)
    timings["total"] = time.perf_counter() - t0
    return FlightControlDesign(attitude, prog, final_path, flown, rule, search, relief, timings, n_reused)


def _check_design_inputs(path: Any, program: Any, names: tuple[str, ...]) -> None:
    """ConfigError for a path without slices, a program without a nominal path table, or no
    (or an unknown) law in ``names`` (:func:`design_flight_control`)."""
    if not path.slices:
        raise ConfigError("the linear path has no slices")
    if program.path_gain <= 0 or len(program.nominal_path_t_s) < 2:
        raise ConfigError("the program has no nominal path table (path feedback): target it first (`lvctl target`)")
    if not names:
        raise ConfigError("laws must name at least one control law")
    for name in names:
        get_law(name)  # an unknown law is a ConfigError naming the registered ones


@dataclass
class _DesignRun:
    """What the phases of :func:`design_flight_control` share: its inputs, the process pool
    (None: serial), the progress, and the relinearized paths already computed or under way
    (programs to paths or futures, :func:`_try_gain`)."""

    vehicle: Any
    path: Any
    req: MarginRequirements
    cfg: FlownLoopConfig
    rule: GuidanceDesignRule
    pool: Any
    progress: Any
    relinearized: dict[Any, Any] = field(default_factory=dict)


def _design_attitude(run: _DesignRun, names: tuple[str, ...], lcfg: LoopConfig, rules: dict[str, Any], prog: Any,
                     counter: Any) -> dict[str, DesignResult]:
    """Phase 1 of :func:`design_flight_control`: the attitude laws ``names``, side by side in
    the pool (which meanwhile relinearizes the guidance search's first candidate ``prog``)
    or one after the other."""
    from launchctl.linear.linearize import relinearize_guidance

    path, progress, pool = run.path, run.progress, run.pool
    bw = run.vehicle.nozzle.servo_bandwidth_rad_s
    kmax = run.vehicle.nozzle.max_deflection_rad
    n_sl = len(path.slices)
    att_phase = "attitude laws " + "+".join(get_law(n).title or n for n in names)
    att_total = len(names) * n_sl
    if progress is not None:
        progress(att_phase, "slices", 0, att_total)
    if pool is not None:
        futs = {law: pool.submit(_design_law, law, path, run.req, lcfg, rules.get(law), bw, kmax) for law in names}
        # while the workers design the attitude laws: the guidance search's first
        # candidate (it does not depend on them), flown and relinearized here
        first = replace(prog, **{CHANNEL_GAIN["y"]: max(float(x) for x in run.rule.crossrange_ladder_rad_s)})
        run.relinearized[first] = relinearize_guidance(path, run.vehicle, first)
        if progress is not None:
            _watch_steps(list(futs.values()), counter,
                         lambda k: progress(att_phase, "slices", min(k // 2, att_total), att_total))
        attitude = {law: f.result() for law, f in futs.items()}
    else:
        attitude = {}
        for j, law in enumerate(names):
            steps = None
            if progress is not None:
                def steps(done: int, total: int, base: int = 2 * j * n_sl) -> None:
                    progress(att_phase, "slices", min((base + int(done)) // 2, att_total), att_total)
            attitude[law] = _design_law(law, path, run.req, lcfg, rules.get(law), bw, kmax, progress=steps)
    if progress is not None:
        progress(att_phase, "slices", att_total, att_total)
    return attitude


def _search_guidance(run: _DesignRun, prog: Any, terminal: bool,
                     schedules: dict[str, Any]) -> tuple[Any, list[dict[str, Any]], Any]:
    """Phase 2 of :func:`design_flight_control`: each guidance gain in turn, by the rule's
    ladders (``terminal``: the terminal guidance's freeze time too), and the cross-range
    schedule. Returns the program, the search table and the last search's passing candidate
    ``(its path, margins per law)`` (None: none passed)."""
    rule, progress = run.rule, run.progress
    search: list[dict[str, Any]] = []
    searches: list[tuple[str, tuple[float, ...], bool]] = [("y", rule.crossrange_ladder_rad_s, True),
                                                           ("y_integral", rule.crossrange_integral_ladder, True)]
    if terminal:
        searches.append(("terminal", rule.terminal_freeze_ladder_s, False))
    searches.append(("x", rule.path_gain_ladder, True))
    reuse = None  # the last search's passing candidate: (its path, margins per law)
    on_checked = on_candidate = None
    checks, note = [0], [""]  # slices checked so far, the candidate under test
    if progress is not None:
        def on_checked(k: int) -> None:
            checks[0] += int(k)
            progress("guidance search", "slice checks", checks[0], None, note[0])

        def on_candidate(text: str) -> None:
            note[0] = text
            progress("guidance search", "slice checks", checks[0], None, text)
    for k_s, (ch, ladder, largest_first) in enumerate(searches):
        nxt_search = searches[k_s + 1] if k_s + 1 < len(searches) else None
        # the last search's passing candidate's margins serve the final check
        prog, kept = _search_ladder(run, prog, ch, ladder, largest_first, k_s == len(searches) - 1, nxt_search,
                                    schedules, search, on_checked, on_candidate)
        if kept is not None:
            reuse = kept
        if ch == "y" and rule.crossrange_schedule:
            prog, rows = _schedule_crossrange(run.path, run.vehicle, prog, schedules, run.req, run.cfg, rule,
                                              run.pool, on_checked=on_checked, on_candidate=on_candidate)
            search += rows
    if progress is not None:  # the search's end: its last line, with its own time
        progress("guidance search", "slice checks", checks[0], checks[0], note[0])
    return prog, search, reuse


def _search_ladder(run: _DesignRun, prog: Any, ch: str, ladder: tuple[float, ...], largest_first: bool, last: bool,
                   nxt_search: tuple[str, tuple[float, ...], bool] | None, schedules: dict[str, Any],
                   search: list[dict[str, Any]], on_checked: Callable[[int], None] | None,
                   on_candidate: Callable[[str], None] | None) -> tuple[Any, Any]:
    """One search of :func:`_search_guidance`: the first value of ``ladder`` (in its order)
    that passes, or the most conservative one (the final check then fails and says where).
    Its rows are added to ``search``. Returns the program with that gain and, with ``last``,
    the passing candidate ``(its path, margins per law)`` (or None)."""
    kept_pass = None
    for v in sorted(set(float(x) for x in ladder), reverse=largest_first):
        tail = _speculative_tail(run, prog, ch, v, nxt_search)
        if on_candidate is not None:
            on_candidate(f"{CHANNEL_GAIN[ch]} {v:g}")
        cand, rows, kept = _try_gain(run.path, run.vehicle, prog, ch, v, schedules, run.req, run.cfg, run.rule,
                                     run.pool, keep=last, relinearized=run.relinearized, tail=tail,
                                     on_checked=on_checked)
        if kept is not None:
            kept_pass = kept
        search += rows
        if cand is not None:
            return cand, kept_pass
    # nothing on the ladder passes: keep the most conservative value (the final
    # check fails and says where)
    return replace(prog, **{CHANNEL_GAIN[ch]: float(min(ladder) if largest_first else max(ladder))}), kept_pass


def _speculative_tail(run: _DesignRun, prog: Any, ch: str, v: float,
                      nxt_search: tuple[str, tuple[float, ...], bool] | None) -> Callable[[], None] | None:
    """The ``tail`` of a candidate's parallel check (:func:`_check_candidate`): when the next
    search starts from this candidate with a gain that moves the nominal flight, a free
    worker relinearizes it (None: serial, or no such next search)."""
    pool = run.pool
    if pool is None or nxt_search is None or nxt_search[0] not in NEW_NOMINAL_SEARCHES:
        return None
    # should this candidate pass, the next search starts from it with a gain
    # that moves the nominal flight (flown again, 0.3 s): a free worker flies it
    n_ch, n_lad, n_first = nxt_search
    spec = replace(replace(prog, **{CHANNEL_GAIN[ch]: v}),
                   **{CHANNEL_GAIN[n_ch]: (max if n_first else min)(float(x) for x in n_lad)})

    def tail(spec: Any = spec) -> None:
        run.relinearized[spec] = pool.submit(_relinearize_job, run.path, run.vehicle, spec)

    return tail


def _choose_load_relief(run: _DesignRun, prog: Any, schedules: dict[str, Any]) -> tuple[Any, list[dict[str, Any]]]:
    """Phase 3 of :func:`design_flight_control`: the pitch load relief of the rule's ladder
    with the smallest turbulence score over the slices of high dynamic pressure. Returns
    the program with it and the score of each candidate."""
    from launchctl.linear.linearize import relinearize_guidance

    path, rule, pool, cfg = run.path, run.rule, run.pool, run.cfg
    q = np.array([s.data["dynamic_pressure_Pa"] for s in path.slices], dtype=float)
    high_q = [i for i in range(len(q)) if q[i] >= rule.load_relief_qbar_fraction * q.max()]
    relief = []
    best = None
    # the load relief enters the linear loop only through the wind input, affinely in the
    # fraction k: the response is (1 - k) H(0) + k H(1), two interconnects per slice
    p0 = relinearize_guidance(path, run.vehicle, replace(prog, pitch_load_relief=0.0))
    p1 = relinearize_guidance(path, run.vehicle, replace(prog, pitch_load_relief=1.0))
    if pool is not None:
        futs = {law: pool.submit(_relief_responses, p0, p1, law, sched, cfg, high_q)
                for law, sched in schedules.items()}
        by_law = {law: f.result() for law, f in futs.items()}
    else:
        by_law = {law: _relief_responses(p0, p1, law, sched, cfg, high_q) for law, sched in schedules.items()}
    resp = {(law, i): by_law[law][j] for law in schedules for j, i in enumerate(high_q)}
    for k in sorted(set(float(x) for x in rule.load_relief_ladder)):
        row, worst = _relief_score(k, resp, p0, list(schedules), high_q, rule)
        relief.append(row)
        if best is None or worst < best[0] - 1e-12:
            best = (worst, k)
    assert best is not None
    return replace(prog, pitch_load_relief=best[1]), relief


def _relief_score(k: float, resp: dict[tuple[str, int], tuple[Any, Any]], p0: Any, laws: list[str],
                  high_q: list[int], rule: GuidanceDesignRule) -> tuple[dict[str, Any], float]:
    """The turbulence score of the load relief ``k`` (:func:`_choose_load_relief`): its row of
    the design's table and the largest RMS of ``q alpha`` over the laws and slices."""
    worst = 0.0
    row: dict[str, Any] = {"pitch_load_relief": k, "qalpha_rms_Pa_deg": {}}
    for law in laws:
        vals = []
        for i in high_q:
            h0, h1 = resp[law, i]
            h = None if h0 is None or h1 is None else (1.0 - k) * h0 + k * h1
            vals.append(turbulence_qalpha_rms(h, p0.slices[i], sigma_mps=rule.turbulence_sigma_mps,
                                              length_m=rule.turbulence_length_m))
        j = int(np.argmax(vals))
        row["qalpha_rms_Pa_deg"][law] = {"max": math.degrees(vals[j]),
                                         "t_s": float(p0.slices[high_q[j]].data["t_s"])}
        worst = max(worst, vals[j])
    row["score_Pa_deg"] = math.degrees(worst)
    return row, worst


def _final_phase(run: _DesignRun, prog: Any, schedules: dict[str, Any],
                 reuse: Any) -> tuple[Any, dict[str, FlownAnalysis], int]:
    """Phase 4 of :func:`design_flight_control`: the flown-loop check of every law at every
    slice and break point of the designed program's path. Returns the path, the analyses
    and the number of margins taken from the guidance search (``reuse``)."""
    from launchctl.linear.linearize import relinearize_guidance

    progress, pool = run.progress, run.pool
    final_path = relinearize_guidance(run.path, run.vehicle, prog)
    # the last search's passing candidate flies the same loops (the load relief chosen
    # since enters only through the wind): its break points are not computed again
    pre: dict[str, Any] = {law: None for law in schedules}
    if reuse is not None and _reusable(final_path, reuse[0]):
        pre = {law: reuse[1].get(law) for law in schedules}
    n_reused = sum(len(m) for v in pre.values() if v for m in v.values())
    on_slices = None
    if progress is not None:
        f_total = len(schedules) * len(final_path.slices)
        f_done = [0]

        def on_slices(k: int) -> None:
            f_done[0] += int(k)
            progress("final check", "slices", f_done[0], f_total)
        progress("final check", "slices", 0, f_total)
    if pool is not None:
        flown = _final_check_parallel(pool, final_path, schedules, run.req, run.cfg, pre, on_slices=on_slices)
    else:
        flown = {law: _final_check(final_path, sched, run.req, run.cfg, pre[law],
                                   on_slice=None if on_slices is None else (lambda: on_slices(1)))
                 for law, sched in schedules.items()}
    return final_path, flown, n_reused


def save_design(design: FlightControlDesign, out: Any, *, vehicle: Any, command: str = "") -> None:
    """Write the design into the folder ``out`` all at once (:func:`launchctl.io.publish_folder`):
    ``gains_pid.json``, ``gains_uir.json`` (gain schedules, with the flown verdict and worst
    margins), ``program.json`` (the pitch program with the designed guidance gains),
    ``linear_path.npz`` (the path the final check used: the program's slices with its
    guidance linearized) and ``design.json`` (:meth:`FlightControlDesign.summary`).

    Parameters
    ----------
    design : FlightControlDesign
        The design to write (one ``gains_<law>.json`` per designed law).
    out : str or pathlib.Path
        The output folder; it is replaced as a whole.
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle designed for: its hashes are stamped into every file.
    command : str, optional
        The command line that made the design, recorded in the files (default empty).
    """
    import json
    from pathlib import Path

    from launchctl.design.synthesis import worst_margins
    from launchctl.flight.control import save_gains
    from launchctl.io import atomic_write_text, json_safe, publish_folder

    ch = vehicle.config_hash()
    hashes = vehicle.hashes()
    summ = design.summary()

    def build(tmp: Path) -> None:
        for law, res in design.attitude.items():
            fa = design.flown[law]
            save_gains(res.schedule, tmp / f"gains_{law}.json",
                       extra={**hashes, "requirements": res.requirements.to_dict(),
                              "delay_s": res.loop_config.delay_s, "all_pass": fa.all_pass,
                              "verdict_from": "flown", "alone_all_pass": res.all_pass,
                              "worst_margins": worst_margins(design.path, res),
                              "flown_worst": summ["laws"][law]["worst"],
                              "guidance_gains": design.guidance_gains(), "command": command})
        design.program.save(tmp / "program.json",
                            extra={**hashes, "designed_by": "launchctl.design.system.design_flight_control",
                                   "guidance_gains": design.guidance_gains(),
                                   "separation_ratio": design.rule.separation_ratio, "command": command})
        design.path.save(tmp / "linear_path.npz", extra=hashes)
        atomic_write_text(tmp / "design.json",
                          json.dumps(json_safe({"kind": "launchctl.design", "version": 1, "config_hash": ch,
                                                "command": command, **summ}), indent=2, allow_nan=False) + "\n")

    publish_folder(build, out)


def design_to_fixed_point(vehicle: Any, program: Any, *, path: Any = None, rounds: int = 4,
                          progress: Any = None, **kw: Any) -> FlightControlDesign:
    """:func:`design_flight_control` repeated on the designed program's own linear path.

    The designed guidance gains move the nominal flight slightly when the terminal
    guidance is on (its small corrections on the nominal pass through them), so the path
    is linearized again on the designed program and the design repeated until the program
    no longer changes (the ladders are discrete: usually the second round). The result's
    schedules are then exactly what the design gives on its own program's path.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle.
    program : launchctl.flight.guidance.GravityTurn
        The targeted pitch program of the first round.
    path : launchctl.linear.linearize.LinearPath, optional
        The linear path of ``program`` if already computed (default: linearized here).
    rounds : int, optional
        Most design rounds (default 4).
    progress : callable, optional
        As :func:`design_flight_control`'s, each phase named after its round (``"round 1
        guidance search"``), with the rounds' linearizations (``"round 2 linearize"``, in
        slices); e.g. :class:`launchctl.progress.Phases`. The design does not depend on it.
    **kw
        Further keywords of :func:`design_flight_control` (``req``, ``rule``, ``workers``,
        ``laws``, ...).

    Returns
    -------
    FlightControlDesign
        The design of the last round, whose program equals the one it was designed on.

    Raises
    ------
    ConfigError
        When no fixed point is reached in ``rounds`` rounds.
    """
    import warnings

    from launchctl.linear.linearize import linearize_path

    prog = program
    p = path
    for k in range(rounds):
        tag = f"round {k + 1} "
        rp = None
        if progress is not None:
            def rp(phase: str, unit: str, done: int, total: int | None = None, note: str = "",
                   tag: str = tag) -> None:
                progress(tag + phase, unit, done, total, note)
        if p is None:
            p = linearize_path(vehicle, program=prog,
                               progress=None if rp is None else (lambda d, n, rp=rp: rp("linearize", "slices", d, n)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = design_flight_control(vehicle, p, prog, progress=rp, **kw)
        if d.program == prog:
            return d
        prog, p = d.program, None
    raise ConfigError(f"the joint design did not reach a fixed point in {rounds} rounds (the guidance gains keep "
                      "changing the nominal flight)")
