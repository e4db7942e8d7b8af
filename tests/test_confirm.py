"""Nonlinear confirmation of the linear margins (:mod:`launchctl.design.confirm`).

Every expected number says where it comes from: a signal built with known poles, a
closed-form Routh-Hurwitz boundary, or the measured table of the module docstring
(with the independent flown-loop linear margin beside it).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from launchctl.design.confirm import (
    GAIN_GRID_DB,
    confirm_margins,
    default_confirmation_times,
    find_crossing,
    fly_trial,
    growth_rate,
    prepare_slice,
)
from launchctl.errors import ConfigError

# the design the margins issue diagnosed (tests/data/margins_issue): what the measured
# table pins
sys.path.insert(0, str(Path(__file__).parent / "_helpers"))
import margins_issue as MI  # noqa: E402

ISSUE = {"program": MI.program(), "gains": {law: MI.gains(law) for law in ("pid", "uir")}}

T = np.arange(0.0, 12.0, 0.02)


# ----------------------------------------------------------------------------- estimator
def test_growth_rate_growing_sinusoid_beside_decaying_and_slow_modes() -> None:
    # built from known poles: +0.08 +- 2j (growing), -0.3 +- 5j, and a slow real -0.03
    y1 = np.exp(0.08 * T) * np.cos(2.0 * T) + 0.7 * np.exp(-0.3 * T) * np.sin(5.0 * T + 0.3) \
        + 0.5 * np.exp(-0.03 * T)
    y2 = 0.4 * np.exp(0.08 * T) * np.sin(2.0 * T + 1.0) - 0.2 * np.exp(-0.3 * T) * np.cos(5.0 * T)
    e = growth_rate(T, np.column_stack([y1, y2]))
    assert e.rate_per_s == pytest.approx(0.08, rel=0.02)
    assert e.frequency_rad_s == pytest.approx(2.0, rel=0.01)
    # every built-in pole is recovered (the slow one too, listed but not counted)
    for lam in (0.08 + 2j, -0.3 + 5j, -0.03):
        d = np.abs(e.modes[:, 0] + 1j * e.modes[:, 1] - lam)
        assert d.min() < 0.02 * abs(lam) + 1e-3


def test_growth_rate_decaying_sinusoid_not_masked_by_a_slow_mode() -> None:
    # -0.15 +- 1.3j beside a slow real mode -0.02 (decays less, but is a path mode that
    # the estimate leaves out: |lambda| < 0.2 1/s) and a fast real mode -3
    y = np.exp(-0.15 * T) * np.cos(1.3 * T) + 0.8 * np.exp(-0.02 * T) + 0.5 * np.exp(-3.0 * T)
    e = growth_rate(T, y)
    assert e.rate_per_s == pytest.approx(-0.15, rel=0.03)
    assert e.frequency_rad_s == pytest.approx(1.3, rel=0.01)
    slow = e.modes[np.argmin(np.abs(e.modes[:, 0] + 0.02) + np.abs(e.modes[:, 1]))]
    assert slow[0] == pytest.approx(-0.02, rel=0.05) and slow[3] == -1  # listed, cluster -1


@pytest.mark.parametrize("sigma", [-0.05, 0.0, 0.03])
def test_growth_rate_of_a_drifting_frequency(sigma: float) -> None:
    # a slowly time-varying response (frequency 1.1 -> 1.34 rad/s over the window), whose
    # envelope grows as exp(sigma t) by construction
    ph = 1.1 * T + 0.01 * T ** 2
    y = np.exp(sigma * T)[:, None] * np.column_stack([np.cos(ph), 1.1 * np.sin(ph)])
    assert growth_rate(T, y).rate_per_s == pytest.approx(sigma, abs=2e-3)


def test_growth_rate_bad_input() -> None:
    with pytest.raises(ConfigError, match="zero everywhere"):
        growth_rate(T, np.zeros_like(T))
    with pytest.raises(ConfigError, match="uniformly spaced"):
        growth_rate(np.r_[T[:-1], T[-1] + 0.5], np.cos(T))
    with pytest.raises(ConfigError, match="one row per time"):
        growth_rate(T, np.ones(5))


# -------------------------------------------------------------------------------- search
def test_find_crossing_toy_function() -> None:
    # f(u) = 0.05 (u - 5.37): the crossing is 5.37 by construction, between grid points 4 and 8
    res = find_crossing(lambda u: 0.05 * (u - 5.37), GAIN_GRID_DB, 0.1)
    assert res.u_stable is not None and res.u_unstable is not None and res.u_crit is not None
    assert res.u_stable < 5.37 <= res.u_unstable
    assert res.u_unstable - res.u_stable <= 0.1 + 1e-9
    assert res.u_crit == pytest.approx(5.37, abs=0.05)
    assert res.n_evals <= 12  # 5 grid points, then Brent on a linear function


def test_find_crossing_notes() -> None:
    assert "unstable at the nominal" in find_crossing(lambda u: 1.0, GAIN_GRID_DB, 0.1).note
    r = find_crossing(lambda u: -1.0, (1.0, 2.0), 0.1)
    assert r.u_crit is None and r.u_stable == 2.0 and "stable up to" in r.note


def test_search_on_a_linear_pid_loop_finds_the_routh_boundary() -> None:
    """A rigid body ``th'' = a th + b delta`` (a > 0: aerodynamically unstable) under
    ``delta = -k (kp th + ki int th + kd th')``; characteristic polynomial
    ``s^3 + b k kd s^2 + (b k kp - a) s + b k ki``. Routh-Hurwitz: unstable below
    ``k = (a + ki / kd) / (b kp)``, crossing at ``w = sqrt(ki / kd)``."""
    a, b, kp, ki, kd = 0.64, 3.0, 1.2, 1.2, 0.8
    k_exact = (a + ki / kd) / (b * kp)  # 0.5944 (4.52 dB)
    h = 0.02

    def response(k: float) -> np.ndarray:
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                      [-b * k * ki, a - b * k * kp, -b * k * kd]])  # states int th, th, th'
        step = expm(A * h)
        z = np.array([0.0, 0.0, 1e-3])  # a body-rate pulse
        out = np.empty((T.size, 2))
        for i in range(T.size):
            out[i] = z[1:]
            z = step @ z
        return out

    res = find_crossing(lambda u: growth_rate(T, response(10 ** (-u / 20))).rate_per_s, GAIN_GRID_DB, 0.1)
    assert res.u_crit == pytest.approx(-20 * math.log10(k_exact), abs=0.1)
    assert 10 ** (-res.u_unstable / 20) < k_exact < 10 ** (-res.u_stable / 20)
    # at k = 1 the estimate is the closed loop's slowest non-path pole, exactly
    A1 = np.array([[0, 1, 0], [0, 0, 1], [-b * ki, a - b * kp, -b * kd]], dtype=float)
    ev = np.linalg.eigvals(A1)
    assert growth_rate(T, response(1.0)).rate_per_s == pytest.approx(max(ev[np.abs(ev) >= 0.2].real), rel=0.01)
    est = growth_rate(T, response(10 ** (-res.u_unstable / 20)))
    assert est.frequency_rad_s == pytest.approx(math.sqrt(ki / kd), rel=0.02)


# ------------------------------------------------------------------- nonlinear flights
@pytest.fixture(scope="module")
def setup60():
    return prepare_slice(60.0, "pid", window_s=12.0, program=ISSUE["program"], gains=ISSUE["gains"]["pid"])


def test_nonlinear_k_lo_bracket_is_consistent(setup60) -> None:
    res = confirm_margins([60.0], laws=["pid"], channels=["y"], kinds=["k_lo"], workers=1, **ISSUE)
    row = res.row(60.0, "pid", "y")
    # measured table of the module docstring: 0.744 (linear flown-loop margin 0.741)
    assert row.k_lo == pytest.approx(0.744, abs=0.01)
    s = row.k_lo_search
    assert s is not None and s.stable_end is not None and s.unstable_end is not None
    assert 20 * math.log10(s.stable_end / s.unstable_end) <= 0.1 + 1e-9
    assert s.frequency_unstable_rad_s == pytest.approx(0.95, abs=0.1)  # the 1 rad/s mode
    # independent flights 0.25 dB either side: unstable below, stable above
    below = fly_trial(setup60, "y", gain=row.k_lo * 10 ** (-0.25 / 20))
    above = fly_trial(setup60, "y", gain=row.k_lo * 10 ** (0.25 / 20))
    assert not below.stable and below.rate_per_s is not None and below.rate_per_s > 0
    assert above.stable and above.rate_per_s is not None and above.rate_per_s < 0
    assert row.mach == pytest.approx(0.55, abs=0.01) and row.n_flights == s.n_flights


def test_results_do_not_depend_on_the_worker_count() -> None:
    kw = dict(times=[115.0], laws=["uir"], channels=["x"], kinds=["k_lo", "delay"], **ISSUE)
    r1 = confirm_margins(**kw, workers=1)  # type: ignore[arg-type]
    r2 = confirm_margins(**kw, workers=2)  # type: ignore[arg-type]
    assert [r.to_dict() for r in r1.rows] == [r.to_dict() for r in r2.rows]
    row = r1.rows[0]
    # measured table of the module docstring: k_lo 0.319, d_crit 0.472 s (linear 0.315, 0.473 s)
    assert row.k_lo == pytest.approx(0.319, abs=0.01)
    assert row.d_crit_s == pytest.approx(0.472, abs=0.006)


def test_to_dict_is_json_ready_with_none_for_not_found() -> None:
    # a one-point grid (1 dB) cannot reach the upper margin: k_hi is not found
    res = confirm_margins([60.0], laws=["pid"], channels=["y"], kinds=["k_hi"], gain_grid_dB=(1.0,),
                          workers=1, **ISSUE)
    d = res.to_dict()
    text = json.dumps(d, allow_nan=False)
    row = json.loads(text)["rows"][0]
    assert row["k_hi"] is None and row["k_hi_dB"] is None and row["k_lo"] is None
    assert any("stable up to k = 1.122" in n for n in row["notes"])  # 10^(1/20)
    assert row["n_flights"] == 4  # k = 1 and 1 dB, two flights each
    assert d["meta"]["workers"] == 1 and d["kind"] == "launchctl.margin_confirmation"


# ---------------------------------------------------------------------------- slice times
def test_default_confirmation_times_from_nominal_and_path() -> None:
    from launchctl.flight.guidance import fly_nominal
    from launchctl.linear.linearize import LinearPath, LinearSlice

    r = fly_nominal(MI.program())
    # Ma 1 at 82.82 s and max q at 86.31 s on the nominal flight (the task's figures)
    assert default_confirmation_times(r) == pytest.approx([60.0, 82.82, 86.31, 115.0], abs=1e-9)
    z = np.zeros((1, 1))
    data = [(50.0, 0.45, 9e3), (60.0, 0.55, 12.3e3), (82.82, 1.0, 19.3e3), (86.31, 1.09, 19.5e3),
            (90.0, 1.17, 19.2e3), (115.0, 1.9, 10.9e3), (120.0, 2.05, 9e3)]
    path = LinearPath([LinearSlice(z, z, z, z, np.zeros(1), np.zeros(1),
                                   data={"t_s": t, "mach": m, "dynamic_pressure_Pa": q}) for t, m, q in data])
    assert default_confirmation_times(path) == [60.0, 82.82, 86.31, 115.0]
    with pytest.raises(ConfigError, match="LinearPath, a SimResult or None"):
        default_confirmation_times("path.npz")


# ------------------------------------------------------------------------------ bad input
def test_bad_input(setup60) -> None:
    with pytest.raises(ConfigError, match="channel must be one of x, y, z"):
        confirm_margins([60.0], channels=["w"], workers=1)
    with pytest.raises(ConfigError, match="controller must be one of 'pid', 'uir'.*got 'lqr'"):
        confirm_margins([60.0], laws=["lqr"], workers=1)
    with pytest.raises(ConfigError, match="kind must be one of"):
        confirm_margins([60.0], kinds=["phase"], workers=1)
    with pytest.raises(ConfigError, match="workers must be an integer >= 1"):
        confirm_margins([60.0], workers=0)
    for t in (-5.0, 0.0, 240.5, 400.0, math.nan):
        with pytest.raises(ConfigError, match="outside the flight"):
            prepare_slice(t, "pid")
    with pytest.raises(ConfigError, match="does not fit inside the flight"):
        prepare_slice(3.0, "pid", window_s=12.0)
    with pytest.raises(ConfigError, match="window_s must be"):
        prepare_slice(60.0, "pid", window_s=1.0)
    with pytest.raises(ConfigError, match="controller must be one of 'pid', 'uir'.*got 'PID'"):
        prepare_slice(60.0, "PID")
    for g in (0.0, -1.0, math.inf):
        with pytest.raises(ConfigError, match="gain must be a finite loop-gain factor > 0"):
            fly_trial(setup60, "y", gain=g)
    with pytest.raises(ConfigError, match="delay_s must be a finite extra delay >= 0"):
        fly_trial(setup60, "y", delay_s=-0.01)
    with pytest.raises(ConfigError, match="channel must be one of"):
        fly_trial(setup60, "q")


def test_amplification_flags_a_bounded_instability() -> None:
    """The pulse response's late RMS over the pulse: a decaying response is far below 1;
    one that grew to a bounded oscillation (limit cycle) is far above GROWTH_LIMIT."""
    from launchctl.design.confirm import GROWTH_LIMIT, _amplification

    t = np.arange(0.0, 12.0, 0.02)
    p = 1e-3
    decay = p * np.exp(-0.7 * t) * np.cos(3 * t)
    cycle = 0.05 * np.tanh(5 * t) * np.cos(32 * t)  # grows fast, then bounded
    assert _amplification(t, decay[:, None], 0.0, 12.0, p) < 1e-3
    assert _amplification(t, cycle[:, None], 0.0, 12.0, p) > 3 * GROWTH_LIMIT  # 35
    assert _amplification(t, cycle[:, None], 0.0, 12.0, 0.0) == 0.0


def test_high_gain_instability_bounded_by_the_servo_is_unstable() -> None:
    """Shipped design, PID, out of plane, max q: the flown loop predicts the upper critical
    gain at 22.2 (32 rad/s). At 40 times the gain the 32 rad/s mode grows within the first
    second to the servo's rate limit and stays there: the fitted growth rate is about 0
    (0.018 1/s measured), but the response ends about 1000 times above the pulse. The trial
    is unstable ("grown"); just below the prediction it is stable."""
    st = prepare_slice(86.31, "pid")
    hi = fly_trial(st, "y", gain=39.81, pulse_rad_s=1e-3 / 39.81)
    assert not hi.stable and hi.status == "grown" and hi.search_value > 0
    lo = fly_trial(st, "y", gain=21.0, pulse_rad_s=1e-3 / 21.0)
    assert lo.stable and lo.status == "done"


def test_nominal_loop_inside_the_crossrange_ramp_decays() -> None:
    """The shipped cross-range schedule ramps 0.1 -> 0.14 rad/s over 140-170 s. Inside the
    ramp (window 139-151 s) the nominal out-of-plane pulse response of the 6DoF decays
    (measured -0.21 1/s PID, -0.62 1/s UIR); with a 10 s ramp it grew (+0.045 1/s at
    0.27 rad/s, PID), which is why the rule ramps over three loop time constants."""
    for law, worst in (("pid", -0.1), ("uir", -0.1)):
        tr = fly_trial(prepare_slice(145.0, law), "y", gain=1.0)
        assert tr.stable and tr.rate_per_s is not None and tr.rate_per_s < worst, (law, tr)


def _blas_threads_in_worker():
    from launchctl.design.blas import blas_threads

    return blas_threads(None)


def test_a_fresh_spawned_worker_is_held_to_one_blas_thread() -> None:
    """The confirmation's workers are spawned: the initializer must load NumPy's OpenBLAS
    before it looks for it (a blas module that did not found nothing, left the threads at the
    machine's count, and the default confirmation took 140 s instead of 38 s)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from launchctl.design.blas import blas_threads, worker_init

    if blas_threads(None) is None:
        pytest.skip("NumPy is not linked to an OpenBLAS here")
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=worker_init) as ex:
        assert ex.submit(_blas_threads_in_worker).result() == 1
