"""PID loop shaping and UIR sliding-surface design on the frozen-time linear models.

Design rule (PID), per slice and channel:

* crossover ``w_c = clip(f * p_a, w_min, w_max)`` with ``p_a`` the unstable
  aerodynamic pole of the slice (0 above the atmosphere), ``f = 4`` (a crossover well
  above the instability keeps the lower, "aero", gain margin large), ``w_min = 2 rad/s``
  (attitude bandwidth floor for guidance tracking and disturbance rejection) and
  ``w_max = w_servo / 8`` (below the servo bandwidth, where its lag stays < 8 deg);
* integral corner ``w_i = 0.07 w_c`` (ki = kp w_i), derivative (rate) filter ``tf``.
  The factor 4 and the corner 0.07 are set for the loop that flies
  (:mod:`launchctl.design.system`): with every loop and the guidance closed, the
  margins at the sensed-angle break points are the tightest (the integral's phase lag
  at the angle loop's crossover, about half the nozzle-command crossover, costs phase
  there). The earlier rule (``f = 3``, ``w_c / 6``) met every requirement on the
  attitude loop alone but left 23-30 deg of phase margin at ``theta_meas`` and
  ``phi_meas`` in the flown loop. A sweep on the shipped path (cross-range steering
  0.1 rad/s) of (f, corner, PM target) over (3, 4) x (0.1, 0.07) x (40, 45, 50 deg), plus
  (3, 1/8, 50), (3, 1/8, 55), (3, 1/10, 60), (3, 1/6, 60) and (2.5, 1/10, 55), chose this one:
  every flown requirement met with the largest worst-case disk margin (0.66);
* kp and kd solve ``L(j w_c) = exp(j(PM_t - 180 deg))`` exactly (|L| = 1 and phase
  margin PM_t at the chosen crossover), a 2 x 2 real linear system since L is linear
  in (kp, kd) for fixed w_i and tf;
* if the margins miss a requirement, a small search over (f, PM_t) picks the passing
  design with the largest disk margin.

The per-slice gains are smoothed along the flight (a 3-slice moving average in time,
applied to log-gains) and the smoothed schedule is what is analysed and flown.

UIR: the boundary layer law is the PID ``(k/mu)[(k0 + k1) e + k0 k1 int e + de]``
(no rate filter), so ``k1 > k0`` are the roots of ``z^2 - (kp/kd) z + ki/kd`` of a
loop-shaped design without filter (the reduced-order sliding dynamics on s = 0 are
``de/dt = -k1 e`` and ``dsigma/dt = -k0 sigma``), and ``k/mu = kd``. The gain k comes
from a bound on the model mismatch (see :func:`uir_gain_bound`), ``mu = k / kd``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from launchctl.design.loops import LoopConfig, delay_block, open_loop
from launchctl.design.margins import loop_margins
from launchctl.design.requirements import MarginRequirements
from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule
from launchctl.linear.linearize import LIN_STATE_INDEX
from launchctl.linear.pcontrol import channel_plant

LOOPS = ("x", "y", "z")
OMEGA_GRID = np.logspace(-3, 3, 600)


@dataclass(frozen=True)
class PIDDesignRule:
    """Parameters of the PID loop-shaping rule (see module docstring)."""

    crossover_factor: float = 4.0
    omega_min_rad_s: float = 2.0
    servo_fraction: float = 1.0 / 8.0
    phase_margin_target_deg: float = 50.0
    integral_ratio: float = 0.07
    rate_filter_s: float = 0.02


def _freq(sys, w: float) -> complex:
    return complex(np.asarray(sys(1j * w)).reshape(-1)[0])


def _solve_kp_kd(G, w_c: float, pm_deg: float, w_i: float, tf: float, D) -> tuple[float, float]:
    gth = _freq(G[0, 0], w_c)
    gom = _freq(G[1, 0], w_c)
    d = _freq(D, w_c)
    a = (1.0 + w_i / (1j * w_c)) * gth * d
    b = gom * d / (1j * w_c * tf + 1.0)
    target = np.exp(1j * math.radians(pm_deg - 180.0))
    m = np.array([[a.real, b.real], [a.imag, b.imag]])
    kp, kd = np.linalg.solve(m, [target.real, target.imag])
    return float(kp), float(kd)


def unstable_pole(G) -> float:
    """Largest real part of the channel plant's poles (0 if stable), rad/s.

    Parameters
    ----------
    G : control.StateSpace
        The channel plant (:func:`launchctl.linear.pcontrol.channel_plant`).

    Returns
    -------
    float
        ``max(0, max Re(eig(A)))``, rad/s.
    """
    p = np.linalg.eigvals(G.A)
    return float(max(0.0, p.real.max()))


def design_pid_slice(sl, loop: str, rule: PIDDesignRule, req: MarginRequirements,
                     cfg: LoopConfig, servo_bw: float) -> tuple[np.ndarray, Any]:
    """PID gains (kp, ki, kd, tf) for one channel of one slice, and their margins.

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice.
    loop : str
        ``x`` (Phi), ``y`` (Theta) or ``z`` (Psi); the z loop has no aerodynamic pole.
    rule : PIDDesignRule
        The loop-shaping rule (crossover factor, PM target, integral corner, rate filter).
    req : MarginRequirements
        Requirements a design must meet to be accepted at once.
    cfg : LoopConfig
        The loop delay.
    servo_bw : float
        Servo bandwidth, rad/s; the crossover is capped at ``rule.servo_fraction * servo_bw``.

    Returns
    -------
    g : numpy.ndarray (4,)
        ``kp, ki, kd, tf`` (units :data:`launchctl.flight.control.PID_UNITS`): the rule's
        design when it passes, else the passing (or most stable) design of the search over
        crossover factor and PM target with the largest disk margin.
    margins : LoopMargins
        The margins of that design's open loop.

    Raises
    ------
    RuntimeError
        When no candidate gives positive kp and kd.
    """
    G = channel_plant(sl, loop)
    D = delay_block(cfg)
    p_a = unstable_pole(G) if loop != "z" else 0.0
    w_max = servo_bw * rule.servo_fraction
    best = None
    for f in (rule.crossover_factor, 2.5, 3.5, 4.0, 2.0):
        for pm_t in (rule.phase_margin_target_deg, 45.0, 55.0, 60.0):
            w_c = min(max(f * p_a, rule.omega_min_rad_s), w_max)
            w_i = w_c * rule.integral_ratio
            try:
                kp, kd = _solve_kp_kd(G, w_c, pm_t, w_i, rule.rate_filter_s, D)
            except np.linalg.LinAlgError:
                continue
            if kp <= 0 or kd <= 0:
                continue
            g = np.array([kp, kp * w_i, kd, rule.rate_filter_s])
            m = loop_margins(open_loop(sl, loop, "pid", g, cfg, plant=G), OMEGA_GRID)
            ok = all(req.check(m).values())
            score = (ok, m.disk_margin_alpha if m.closed_loop_stable else -1.0)
            if best is None or score > best[0]:
                best = (score, g, m)
            if ok and f == rule.crossover_factor and pm_t == rule.phase_margin_target_deg:
                return g, m
    if best is None:
        raise RuntimeError(f"PID design failed at t = {sl.data['t_s']} s, loop {loop}")
    return best[1], best[2]


def smooth_schedule(t: np.ndarray, g: np.ndarray, keep: tuple[int, ...] = ()) -> np.ndarray:
    """3-slice moving average in time of the log-gains (per loop and parameter); the
    parameters ``keep`` (indices) and any with a non-positive value are left as they are.

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Slice times, s (fewer than 3: nothing is smoothed).
    g : numpy.ndarray (L, P, n)
        Gains per loop, parameter and slice.
    keep : tuple of int, optional
        Parameter indices not to smooth (default none).

    Returns
    -------
    numpy.ndarray (L, P, n)
        The smoothed gains (a copy; the end slices keep their values).
    """
    out = g.copy()
    if len(t) < 3:
        return out
    for lp in range(g.shape[0]):
        for k in range(g.shape[1]):
            v = g[lp, k]
            if np.all(v > 0) and k not in keep:
                lv = np.log(v)
                sm = lv.copy()
                sm[1:-1] = (lv[:-2] + lv[1:-1] + lv[2:]) / 3.0
                out[lp, k] = np.exp(sm)
    return out


@dataclass
class DesignResult:
    """A designed gain schedule with its per-slice, per-channel margins."""

    schedule: GainSchedule
    margins: dict[tuple[int, str], Any]
    passes: dict[tuple[int, str], dict[str, bool]]
    requirements: MarginRequirements
    loop_config: LoopConfig
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def all_pass(self) -> bool:
        return all(all(v.values()) for v in self.passes.values())


def analyse(path, schedule: GainSchedule, req: MarginRequirements | None = None,
            cfg: LoopConfig | None = None, progress: Any = None) -> DesignResult:
    """Margins of a schedule at every slice and channel (gains taken at the slice time).

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear models along the flight.
    schedule : GainSchedule
        The gain schedule to analyse.
    req : MarginRequirements, optional
        Requirements checked at each slice and channel (default :class:`MarginRequirements`).
    cfg : LoopConfig, optional
        The loop delay (default 20 ms, second-order Pade).
    progress : callable, optional
        Called as ``progress(done, total)`` after each slice (a progress bar,
        :class:`launchctl.progress.Steps`).

    Returns
    -------
    DesignResult
        The schedule with its margins and pass/fail keyed by ``(slice index, loop)``.
    """
    req = req or MarginRequirements()
    cfg = cfg or LoopConfig()
    margins: dict[tuple[int, str], Any] = {}
    passes: dict[tuple[int, str], dict[str, bool]] = {}
    for i, sl in enumerate(path.slices):
        g_all = schedule.at(sl.data["t_s"])
        for lp_i, lp in enumerate(LOOPS):
            L = open_loop(sl, lp, schedule.law, g_all[lp_i], cfg)
            m = loop_margins(L, OMEGA_GRID)
            margins[i, lp] = m
            passes[i, lp] = req.check(m)
        if progress is not None:
            progress(i + 1, len(path.slices))
    return DesignResult(schedule, margins, passes, req, cfg)


def _nozzle_value(path: Any, key: str, given: float | None) -> float:
    """``given``, else the vehicle's value recorded in the linear path (``meta["nozzle"]``)."""
    if given is None:
        rec = (getattr(path, "meta", None) or {}).get("nozzle") or {}
        given = rec.get(key)
        if given is None:
            raise ConfigError(f"{key}: not given, and the linear path does not record the vehicle's nozzle "
                              f"(a path from an older launchctl): pass {key}=vehicle.nozzle.<value>, "
                              f"or linearize again")
    v = float(given)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{key} must be a finite number > 0, got {given!r}")
    return v


def _offset(progress: Any, n: int) -> Any:
    """``progress`` of the second half of a design (the analysis after the ``n`` slices
    designed): ``(done, total)`` of the analysis reported as ``(n + done, n + total)``."""
    if progress is None:
        return None
    return lambda done, total: progress(n + done, n + total)


def design_pid(path, req: MarginRequirements | None = None, cfg: LoopConfig | None = None,
               rule: PIDDesignRule | None = None, servo_bandwidth_rad_s: float | None = None,
               progress: Any = None) -> DesignResult:
    """Loop-shaped PID schedule over the path, smoothed, then analysed.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear models along the flight.
    req : MarginRequirements, optional
        Requirements (default :class:`MarginRequirements`).
    cfg : LoopConfig, optional
        The loop delay (default 20 ms, second-order Pade).
    rule : PIDDesignRule, optional
        The loop-shaping rule (default :class:`PIDDesignRule`).
    servo_bandwidth_rad_s : float, optional
        Servo bandwidth, rad/s; defaults to the vehicle's, as recorded in the path by
        :func:`launchctl.linear.linearize.linearize_path`.
    progress : callable, optional
        Called as ``progress(done, total)`` with ``total = 2 n`` for ``n`` slices: after each
        slice designed (1 to n), then after each slice of the smoothed schedule analysed
        (n + 1 to 2 n).

    Returns
    -------
    DesignResult
        The smoothed ``pid`` schedule (the rate filter ``tf`` is not smoothed) and its
        margins; ``info["raw_gains"]`` holds the per-slice gains before smoothing,
        shape (3, 4, n).

    Raises
    ------
    ConfigError
        When the servo bandwidth is neither given nor recorded in the path, or not > 0.
    """
    servo_bandwidth_rad_s = _nozzle_value(path, "servo_bandwidth_rad_s", servo_bandwidth_rad_s)
    req = req or MarginRequirements()
    cfg = cfg or LoopConfig()
    rule = rule or PIDDesignRule()
    t = np.array([s.data["t_s"] for s in path.slices])
    g = np.empty((3, 4, len(t)))
    n = len(t)
    for i, sl in enumerate(path.slices):
        for lp_i, lp in enumerate(LOOPS):
            g[lp_i, :, i], _ = design_pid_slice(sl, lp, rule, req, cfg, servo_bandwidth_rad_s)
        if progress is not None:
            progress(i + 1, 2 * n)
    gs = smooth_schedule(t, g, keep=(3,))  # the rate filter's time constant is not smoothed
    sched = GainSchedule(t, gs, "pid", meta={"rule": rule.__dict__, "loop": cfg.__dict__,
                                             "config_hash": path.meta.get("config_hash")})
    res = analyse(path, sched, req, cfg, progress=_offset(progress, n))
    res.info["raw_gains"] = g
    return res


def uir_gain_bound(sl, loop: str, k0: float, k1: float, kd: float, *, alpha_max_rad: float = math.radians(1.0),
                   rate_err_max_rad_s: float = math.radians(0.5), m_alpha_dispersion: float = 0.3,
                   m_delta_dispersion: float = 0.05, disturbance_accel_rad_s2: float | None = None) -> float:
    """Smallest UIR gain k whose reaching condition dominates the model mismatch.

    Outside the boundary layer ``s ds/dt < 0`` needs
    ``M_delta_min k > M_alpha_max alpha_max + k1 de_max + 2 k0 mu + d_max + eta``
    with ``M_alpha_max = (1 + m_alpha_dispersion) M_alpha`` (3-sigma C_N_alpha and CoP
    dispersions), ``M_delta_min = (1 - m_delta_dispersion) M_delta``, the boundary
    layer ``mu = k / kd`` (so the 2 k0 mu term bounds the conditional integrator's drift),
    ``d_max`` the 3-sigma disturbance acceleration (nozzle vibration and thrust
    imbalance: ``3 (0.001 M_delta + 0.005 T d_T/(2 J))`` by default) and a reaching
    margin eta = 10 % of the sum. Solved for k (it appears on both sides through mu).

    Parameters
    ----------
    sl : launchctl.linear.linearize.LinearSlice
        The slice (``M_alpha_per_s2``, ``thrust_N``, ``J_s_kgm2`` from its data, M_delta
        from its ``A``; the z loop has no aerodynamic term).
    loop : str
        ``x``, ``y`` or ``z``.
    k0, k1 : float
        Sliding-surface roots, 1/s.
    kd : float
        The equivalent PID's derivative gain ``k/mu``, rad/(rad/s).
    alpha_max_rad : float, optional
        Largest angle of attack to dominate, rad (default 1 deg).
    rate_err_max_rad_s : float, optional
        Largest rate error, rad/s (default 0.5 deg/s).
    m_alpha_dispersion, m_delta_dispersion : float, optional
        Relative 3-sigma dispersions of M_alpha (default 0.3) and M_delta (default 0.05).
    disturbance_accel_rad_s2 : float, optional
        3-sigma disturbance angular acceleration, rad/s^2 (default: from M_delta and the
        thrust, as above).

    Returns
    -------
    float
        The gain bound k, rad; ``inf`` when no k satisfies the condition
        (``(1 - m_delta_dispersion) M_delta <= 2.2 k0 / kd``).
    """
    d = sl.data
    ix = LIN_STATE_INDEX
    rate = ix[{"x": "dp_B", "y": "dq_B", "z": "dr_B"}[loop]]
    servo = ix["dxi" if loop == "x" else "dzeta_L"]  # zeta: each of the two nozzles gives half
    m_delta = abs(float(sl.A[rate, servo])) * (2.0 if loop != "x" else 1.0)
    m_alpha = max(0.0, d["M_alpha_per_s2"]) if loop != "z" else 0.0
    if disturbance_accel_rad_s2 is None:
        disturbance_accel_rad_s2 = 3.0 * (0.001 * m_delta + 0.005 * d["thrust_N"] * 1.0 / d["J_s_kgm2"])
    rho = (1 + m_alpha_dispersion) * m_alpha * alpha_max_rad + k1 * rate_err_max_rad_s + disturbance_accel_rad_s2
    md = (1 - m_delta_dispersion) * m_delta
    # md k > 1.1 (rho + 2 k0 k / kd)  ->  k (md - 2.2 k0 / kd) > 1.1 rho
    den = md - 2.2 * k0 / kd
    if den <= 0:
        return math.inf
    return 1.1 * rho / den


def design_uir(path, req: MarginRequirements | None = None, cfg: LoopConfig | None = None,
               rule: PIDDesignRule | None = None, servo_bandwidth_rad_s: float | None = None,
               k_max: float | None = None, progress: Any = None) -> DesignResult:
    """UIR schedule: sliding surface from loop shaping, k from the mismatch bound.

    Parameters
    ----------
    path, req, cfg
        As in :func:`design_pid`.
    rule : PIDDesignRule, optional
        The loop-shaping rule of the surface; must have ``rate_filter_s = 0`` (default
        :class:`PIDDesignRule` with ``rate_filter_s = 0``). The integral corner is lowered
        (by 1.5, then 2.5) when the surface's roots would be complex.
    servo_bandwidth_rad_s : float, optional
        Servo bandwidth, rad/s; defaults to the vehicle's, as recorded in the path by
        :func:`launchctl.linear.linearize.linearize_path`.
    k_max : float, optional
        Switching-gain cap, rad (the nozzle limit); defaults to the vehicle's, as recorded
        in the path. The gain is ``min(k_max, 1.5 k_bound)``.
    progress : callable, optional
        As :func:`design_pid`'s (``2 n`` steps: the slices designed, then analysed).

    Returns
    -------
    DesignResult
        The ``uir`` schedule (surface k0, k1 and ``k/mu`` smoothed, k kept from the bound)
        and its margins; ``info["k_bound"]`` (3, n) holds the bounds of
        :func:`uir_gain_bound`, rad, and ``info["k_bound_exceeds_authority"]`` whether any
        exceeds ``k_max``.

    Raises
    ------
    ValueError
        When ``rule.rate_filter_s`` is not 0.
    ConfigError
        When the servo bandwidth or ``k_max`` is neither given nor recorded, or not > 0.
    """
    from launchctl.flight.control import uir_from_pid

    servo_bandwidth_rad_s = _nozzle_value(path, "servo_bandwidth_rad_s", servo_bandwidth_rad_s)
    k_max = _nozzle_value(path, "max_deflection_rad", k_max)

    req = req or MarginRequirements()
    cfg = cfg or LoopConfig()
    # the PID rule without the rate filter (the corner 0.07 also suits the UIR surface in the
    # flown loop: worst lower gain margin 8.3 dB against 6.1 dB with the earlier 1/8 and f = 3)
    rule = rule or PIDDesignRule(rate_filter_s=0.0)
    if rule.rate_filter_s != 0.0:
        raise ValueError("the UIR boundary-layer law has no rate filter: use rate_filter_s = 0")
    t = np.array([s.data["t_s"] for s in path.slices])
    g = np.empty((3, 4, len(t)))
    bounds = np.empty((3, len(t)))
    for i, sl in enumerate(path.slices):
        for lp_i, lp in enumerate(LOOPS):
            for ratio in (rule.integral_ratio, rule.integral_ratio / 1.5, rule.integral_ratio / 2.5):
                r_i = PIDDesignRule(**{**rule.__dict__, "integral_ratio": ratio})
                pid, _ = design_pid_slice(sl, lp, r_i, req, cfg, servo_bandwidth_rad_s)
                kp, ki, kd, _ = pid
                if kp * kp >= 4.0 * ki * kd:  # real sliding-surface roots
                    break
            k0, k1, _, _ = uir_from_pid(kp, ki, kd, 1.0)
            kb = uir_gain_bound(sl, lp, k0, k1, kd)
            bounds[lp_i, i] = kb
            k = min(k_max, 1.5 * kb)
            g[lp_i, :, i] = (k0, k1, k, k / kd)
        if progress is not None:
            progress(i + 1, 2 * len(t))
    # smooth the surface and kd = k/mu; keep k from the bound
    gs = g.copy()
    kd_s = smooth_schedule(t, (g[:, 2, :] / g[:, 3, :])[:, None, :])[:, 0, :]
    gs[:, 0:2, :] = smooth_schedule(t, g[:, 0:2, :])
    gs[:, 3, :] = gs[:, 2, :] / kd_s
    sched = GainSchedule(t, gs, "uir", meta={"rule": rule.__dict__, "loop": cfg.__dict__,
                                              "k_bound": bounds.tolist(), "k_max": k_max,
                                              "config_hash": path.meta.get("config_hash")})
    res = analyse(path, sched, req, cfg, progress=_offset(progress, len(t)))
    res.info["k_bound"] = bounds
    res.info["k_bound_exceeds_authority"] = bool(np.any(bounds > k_max))
    return res


MARGIN_KEYS = (
    ("gain_margin_lower_dB", "dB"), ("gain_margin_upper_dB", "dB"), ("phase_margin_deg", "deg"),
    ("delay_margin_s", "s"), ("disk_margin_alpha", "-"), ("disk_gain_margin_lower", "-"),
    ("disk_gain_margin_upper", "-"), ("disk_phase_margin_deg", "deg"), ("crossover_rad_s", "rad/s"),
)


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def margin_rows(path, res: DesignResult) -> list[dict[str, Any]]:
    """One row per slice and channel: operating point, margins, and pass/fail.

    Parameters
    ----------
    path : launchctl.linear.linearize.LinearPath
        The linear path the result was analysed on.
    res : DesignResult
        The analysed schedule (:func:`analyse`).

    Returns
    -------
    list of dict
        Per slice and loop: ``slice``, ``t_s`` (s), ``loop``, ``mach``,
        ``dynamic_pressure_Pa``, each margin of :data:`MARGIN_KEYS` (None when not finite),
        ``nyquist_encirclements``, ``open_loop_unstable_poles``, ``closed_loop_stable``,
        ``pass`` (per requirement) and ``all_pass``.
    """
    rows = []
    for i, sl in enumerate(path.slices):
        for lp in LOOPS:
            m = res.margins[i, lp]
            row: dict[str, Any] = {"slice": i, "t_s": sl.data["t_s"], "loop": lp, "mach": sl.data["mach"],
                                   "dynamic_pressure_Pa": sl.data["dynamic_pressure_Pa"]}
            for k, _ in MARGIN_KEYS:
                row[k] = _num(getattr(m, k))
            row["nyquist_encirclements"] = int(m.nyquist_encirclements)
            row["open_loop_unstable_poles"] = int(m.open_loop_unstable_poles)
            row["closed_loop_stable"] = bool(m.closed_loop_stable)
            row["pass"] = res.passes[i, lp]
            row["all_pass"] = all(res.passes[i, lp].values())
            rows.append(row)
    return rows


def worst_margins(path, res: DesignResult) -> dict[str, dict[str, Any]]:
    """The worst value of each margin over the flight with its slice and channel.

    Parameters
    ----------
    path, res
        As in :func:`margin_rows`.

    Returns
    -------
    dict of str to dict
        For each of the first five :data:`MARGIN_KEYS` (gain margins, phase, delay, disk
        alpha): ``value`` (None when not finite; an unstable loop counts as the worst),
        ``unit``, ``t_s`` (s), ``loop`` and ``mach`` of the worst slice.
    """
    out = {}
    for k, unit in MARGIN_KEYS[:5]:
        best = None
        for (i, lp), m in res.margins.items():
            v = float(getattr(m, k))
            if not math.isfinite(v):
                v = -math.inf if not m.closed_loop_stable else math.inf
            if best is None or v < best[0]:
                best = (v, i, lp)
        assert best is not None
        v, i, lp = best
        out[k] = {"value": _num(v), "unit": unit, "t_s": path.slices[i].data["t_s"], "loop": lp,
                  "mach": path.slices[i].data["mach"]}
    return out
