"""Closed-loop gravity turn with PID and UIR, every disturbance on (issue 3 requirements).

Requirements (issue 3, paper section 3.2): max angle error < 0.5 deg and RMS < 0.1 deg per
angle after the pitch-over transient; |X| < 0.3 m at burnout; lift < 5 kN while q > 1 kPa;
nozzles inside their limits; the targeted nominal flight meets the burnout target
(altitude within 1 km, flight-path angle within 0.2 deg).
"""

import math

import numpy as np
import pytest

from launchctl.errors import ConfigError, TargetingError
from launchctl.flight.control import make_controller
from launchctl.flight.guidance import (
    BurnoutTarget,
    GravityTurn,
    burnout_state,
    default_gains,
    default_program,
    fly_nominal,
    target_gravity_turn,
)
from launchctl.flight.metrics import ANGLES, angle_errors_rad, closed_loop_metrics, flight_metrics
from launchctl.flight.sim import simulate

SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def runs():
    out = {}
    prog = default_program()
    for law in ("pid", "uir"):
        for s in SEEDS:
            ctrl = make_controller(law, default_gains(law=law), 0.14)
            out[law, s] = simulate(controller=ctrl, guidance=prog, disturbances="all", seed=s)
    return out


@pytest.mark.parametrize("law", ["pid", "uir"])
@pytest.mark.parametrize("seed", SEEDS)
def test_requirements_with_every_disturbance(runs, law, seed):
    r = runs[law, seed]
    assert r.success, r.message
    m = flight_metrics(r)
    for a in ANGLES:
        assert m[f"max_angle_error_{a}_deg"] < 0.5
        assert m[f"rms_angle_error_{a}_deg"] < 0.1
    assert abs(r.x[-1, 0]) < 0.3 and m["max_abs_x_m"] < 0.3
    assert m["max_lift_N"] < 5000.0
    assert m["max_nozzle_angle_deg"] <= math.degrees(0.14) + 1e-9
    assert m["saturation_fraction"] == 0.0


def test_pid_and_uir_are_indistinguishable_on_the_attitude_plot(runs):
    # paper Fig. 10: same seed, same disturbances -> attitude histories within 0.02 deg
    # (a line width on a plot of the 0-75 deg pitch-over)
    for s in SEEDS:
        d = np.degrees(np.abs(runs["pid", s].euler - runs["uir", s].euler)).max()
        assert d < 0.02


def test_transonic_bump_in_the_angle_errors(runs):
    # the paper's error index "jumps a little just before t = 90 s" (Ma = 1 at ~83 s here).
    # Over the seeds, the RMS error in the transonic window (Ma 0.8-1.2) exceeds the
    # subsonic one after the pitch-over transient (Ma < 0.8); and the aero-induced error
    # (same seed and noise, aero fluctuations off vs on) peaks near Ma = 1.
    trans = [closed_loop_metrics(runs["pid", s])["rms_error_transonic_deg"] for s in SEEDS]
    sub = [closed_loop_metrics(runs["pid", s])["rms_error_subsonic_deg"] for s in SEEDS]
    assert np.sqrt(np.mean(np.square(trans))) > 1.15 * np.sqrt(np.mean(np.square(sub)))
    prog = default_program()
    ctrl = make_controller("pid", default_gains(law="pid"), 0.14)
    on = simulate(controller=ctrl, guidance=prog, disturbances="aero,thrust,nozzle", seed=1)
    off = simulate(controller=ctrl, guidance=prog, disturbances="thrust,nozzle", seed=1)
    d = np.linalg.norm(angle_errors_rad(on) - angle_errors_rad(off), axis=1)
    win = 5.0
    t = on.t
    centers = np.arange(prog.transient_end_s + win, 200.0, 1.0)
    rms = [np.sqrt(np.mean(d[(t > c - win / 2) & (t < c + win / 2)] ** 2)) for c in centers]
    t_peak = centers[int(np.argmax(rms))]
    mach_at_peak = np.interp(t_peak, t, on["mach"])
    print(f"transonic bump: aero-induced error peaks at t = {t_peak:.1f} s, Ma = {mach_at_peak:.2f}")
    assert 0.8 <= mach_at_peak <= 1.3


def test_no_controller_diverges_on_the_same_scenario():
    r = simulate(guidance=default_program(), disturbances="all", seed=1)
    m = flight_metrics(r)
    assert (not r.success) or m["max_alpha_any_deg"] > 30.0
    assert m["max_alpha_any_deg"] > 30.0


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_default_program_meets_the_burnout_target(law):
    tgt = BurnoutTarget()
    b = burnout_state(fly_nominal(default_program(), controller=law))
    assert abs(b["altitude_m"] - tgt.altitude_m) <= tgt.altitude_tol_m
    assert abs(b["flight_path_angle_deg"] - tgt.flight_path_angle_deg) <= tgt.fpa_tol_deg


def test_targeting_from_scratch_meets_another_target():
    # a different target than the default, from the untuned start program
    tgt = BurnoutTarget(altitude_m=135_000.0, flight_path_angle_deg=24.0)
    res = target_gravity_turn(tgt, controller="uir")
    assert res.converged
    assert abs(res.achieved["altitude_m"] - 135_000.0) <= 1000.0
    assert abs(res.achieved["flight_path_angle_deg"] - 24.0) <= 0.2
    assert len(res.iterations) >= 3  # it reports what it tried


def test_target_out_of_reach_raises_with_the_tries():
    with pytest.raises(TargetingError, match="out of reach") as ei:
        target_gravity_turn(BurnoutTarget(altitude_m=400_000.0, flight_path_angle_deg=60.0), max_iter=8)
    assert ei.value.tried


def test_bad_guidance_inputs():
    with pytest.raises(ConfigError, match="guidance.t_kick_s must be > 0"):
        GravityTurn(t_kick_s=-1.0)
    with pytest.raises(ConfigError, match="target.flight_path_angle_deg"):
        BurnoutTarget(flight_path_angle_deg=95.0)
    with pytest.raises(ConfigError, match="target.altitude_m must be > 0"):
        BurnoutTarget(altitude_m=-5.0)
