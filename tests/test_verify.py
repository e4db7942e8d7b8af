"""Issue 6: estimator consistency, verification on estimated feedback, linear prediction
of reference steps against the nonlinear vehicle, and bad sensor/recording inputs."""

import json
import math

import numpy as np
import pytest
from scipy.stats import chi2

from launchctl.errors import ConfigError
from launchctl.flight.control import make_controller
from launchctl.flight.flight_computer import nees_campaign
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import simulate
from launchctl.vehicle.config import load_vehicle, replace
from launchctl.verify.verification import (
    VerificationRequirements,
    default_schedule,
    step_comparison,
    step_times,
    verify_run,
)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def truth_flight(vehicle):
    law = make_controller("pid", default_schedule("pid"), 0.14)
    return simulate(vehicle, controller=law, guidance=default_program(), disturbances="all", seed=1)


def _campaign_part(args):
    vehicle, t, q, w, seeds = args
    return nees_campaign(vehicle, t, q, w, seeds)


def _consistency(vehicle, r, duration_s, n_runs=50, workers=2):
    from concurrent.futures import ProcessPoolExecutor

    n = min(len(r.t), int(round(duration_s * 100)) + 1)
    parts = [list(range(k, n_runs, workers)) for k in range(workers)]
    args = [(vehicle, r.t[:n], r.x[:n, 6:10], r.x[:n, 10:13], p) for p in parts]
    with ProcessPoolExecutor(workers) as ex:
        res = list(ex.map(_campaign_part, args))
    nees = np.vstack([x["nees"] for x in res])
    errors = np.concatenate([x["errors"] for x in res])
    avg = nees.mean(axis=0)
    # Bar-Shalom, Li & Kirubarajan (2001), sec. 5.4: with N runs the average NEES of a
    # consistent filter is chi-square with N * 9 dof, divided by N: the 95 % two-sided bounds
    lo = chi2.ppf(0.025, 9 * n_runs) / n_runs
    hi = chi2.ppf(0.975, 9 * n_runs) / n_runs
    inside = float(np.mean((avg >= lo) & (avg <= hi)))
    rms = np.degrees(np.sqrt(np.mean(errors[:, :, 0:3] ** 2, axis=(0, 1))))
    print(f"NEES: {inside:.1%} of {n} steps inside [{lo:.2f}, {hi:.2f}], mean {avg.mean():.2f} (9 expected); "
          f"attitude estimation error RMS {np.round(rms, 4)} deg")
    return inside, avg, rms


@pytest.mark.slow  # the filterpy reference path, 65 s; the compiled filter that flies is
# checked the same way in the default run (test_sensed_compiled.py), equal to it within 1e-14
def test_estimator_is_consistent_over_50_seeded_runs(vehicle, truth_flight):
    # 50 runs of the whole 240 s flight (the misalignment and biases persist over a run,
    # so a short window would test only the 50 draws of those constants)
    inside, avg, rms = _consistency(vehicle, truth_flight, 240.0)
    assert inside >= 0.90
    assert np.all(rms < 0.05)  # well below the 0.1 deg RMS attitude requirement


@pytest.mark.parametrize("law", ["pid", "uir"])
@pytest.mark.parametrize("seed", [1, 2])
def test_verification_passes_on_estimated_feedback(law, seed):
    run = verify_run(law, seed=seed, feedback="estimated")
    assert run.all_pass, {k: v for k, v in run.passes.items() if not v}
    truth = verify_run(law, seed=seed, feedback="truth")
    assert truth.all_pass
    s = run.summary()
    assert set(s["estimator"]) >= {"rms_error_phi_deg", "rms_error_theta_deg", "rms_error_psi_deg"}
    json.dumps(s, allow_nan=False)  # the JSON summary is valid


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_out_of_plane_drift_on_estimated_feedback(law):
    """The out-of-plane drift |X| <= 0.3 m on the sensed flight computer (seed 1).

    Before the scheduled cross-range steering the constant 0.1 rad/s that the separation
    rule allows left 0.34 m (the attitude sensor's unobservable 0.01 deg misalignment and
    the late nozzle noise); with the schedule (0.1 -> 0.14 rad/s from 140 s) and the
    integral the rule then allows (3e-5), measured 0.185 m (PID) and 0.183 m (UIR)."""
    run = verify_run(law, seed=1, feedback="estimated")
    assert run.metrics["max_abs_x_m"] <= VerificationRequirements().max_abs_x_m, run.metrics["max_abs_x_m"]


def test_verification_requirement_fails_where_it_should():
    # a requirement tighter than what the vehicle achieves must be reported as failed
    tight = VerificationRequirements(max_angle_error_deg=0.001)
    run = verify_run("pid", seed=1, requirements=tight)
    assert run.passes["attitude_error_max"] is False
    assert run.passes["lift"] is True


@pytest.fixture(scope="module")
def steps():
    times = step_times()
    return {(law, name): step_comparison(law, t) for law in ("pid", "uir") for name, t in times.items()}


@pytest.mark.parametrize("law", ["pid", "uir"])
@pytest.mark.parametrize("point", ["liftoff", "mach1", "max_q", "burnout"])
def test_linear_prediction_of_a_reference_step(steps, law, point):
    c = steps[law, point]
    print(f"{law} {point}: overshoot {c['nonlinear']['overshoot_pct']:.1f} % vs {c['linear']['overshoot_pct']:.1f} %, "
          f"settling {c['nonlinear']['settling_time_s']:.2f} s vs {c['linear']['settling_time_s']:.2f} s")
    assert c["overshoot_rel_diff"] <= 0.20
    assert c["settling_rel_diff"] <= 0.20


def test_same_seed_same_verification_bits():
    a = verify_run("uir", seed=5)
    b = verify_run("uir", seed=5)
    assert np.array_equal(a.result.x, b.result.x)
    assert np.array_equal(a.estimate["euler"], b.estimate["euler"])


@pytest.mark.parametrize("field, value, match", [
    ("gyro_arw_deg_per_rt_h", -0.1, "sensors.gyro_arw_deg_per_rt_h must be >= 0"),
    ("attitude_noise_deg", -1.0, "sensors.attitude_noise_deg must be >= 0"),
    ("attitude_rate_hz", 200.0, "must be <= the simulation rate"),
    ("gyro_rate_hz", 50.0, "must equal simulation.controller_rate_hz"),
    ("attitude_latency_s", 0.015, "whole number of simulation.step_s steps"),
])
def test_bad_sensor_inputs(vehicle, field, value, match):
    with pytest.raises(ConfigError, match=match):
        replace(vehicle, sensors=replace(vehicle.sensors, **{field: value}))


def test_bad_feedback_name():
    with pytest.raises(ConfigError, match="feedback must be"):
        verify_run("pid", feedback="oracle")


def test_shipped_schedules_are_the_current_design():
    # the shipped gains files must be what `lvctl design` produces now (not stale data)
    import warnings

    from launchctl.design.synthesis import design_pid, design_uir
    from launchctl.linear.linearize import linearize_path

    path = linearize_path()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law, fn in (("pid", design_pid), ("uir", design_uir)):
            fresh = fn(path).schedule
            shipped = default_schedule(law)
            assert np.allclose(shipped.t_s, fresh.t_s)
            assert np.allclose(shipped.gains, fresh.gains, rtol=1e-9, atol=1e-12), law


def test_nees_bounds_reference_values():
    # chi-square quantiles used above, against tabulated values (NIST/SEMATECH table):
    # chi2(9): 2.5 % = 2.700, 97.5 % = 19.023
    assert chi2.ppf(0.025, 9) == pytest.approx(2.700, abs=1e-3)
    assert chi2.ppf(0.975, 9) == pytest.approx(19.023, abs=1e-3)
    assert math.isfinite(chi2.ppf(0.975, 450))
