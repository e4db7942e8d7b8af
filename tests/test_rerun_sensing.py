"""Issue 15: the verification recordings carry the sensing, and one naming scheme.

A verification run written with ``launchctl.apps.recordings.record_verification(path, ...)`` is read back with Rerun's own
reader (``rerun.chunk.RrdReader``, through :func:`launchctl.outputs.rerun_log.read_rrd_scalars`):
the raw sensor samples (gyro rates at every flight-computer tick, the attitude
measurement at its own ticks) and the Kalman filter's errors with their 3-sigma bounds
per axis are there, one entity per quantity (the body axes as its series), with one
sample per recorded tick (the slowly varying 3-sigma bounds and true gyro bias at 10 Hz
and finer where they move faster), and equal to the flight computer's history rounded to
float32 precision (exactly). ``lvctl verify --rrd DIR`` names its recordings as
``lvctl study`` does (:func:`launchctl.verify.verification.rrd_name`) and writes them with the usual
mode; a 240 s verification recording stays under the 20 MB budget.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from launchctl.apps import cli
from launchctl.apps.recordings import record_verification
from launchctl.core.frames import euler_from_quat_array
from launchctl.flight.flight_computer import EstimatingFlightComputer
from launchctl.outputs import rerun_log as RL
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import rrd_name

UNTIL_S = 20.0  # 2,000 ticks at 100 Hz: enough for the filter to settle, short to fly
MB = 1e6


def _r32(a):
    """The history's values rounded to float32 precision, as the recording stores them."""
    return np.asarray(a, dtype=float).astype(np.float32).astype(float)


def _at_ticks(d, t):
    """The indices of a read-back entity's times in the history's time axis (checked)."""
    idx = np.searchsorted(t, d["t"] - 1e-9)
    np.testing.assert_allclose(d["t"], t[idx], rtol=0, atol=1e-9)
    return idx


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("rrd")
    old = os.umask(0o022)
    try:
        run = record_verification(d / rrd_name("pid", "estimated", 1), "pid", seed=1, until=UNTIL_S)
        truth = record_verification(d / rrd_name("pid", "truth", 1), "pid", seed=1, feedback="truth",
                                    until=UNTIL_S)
    finally:
        os.umask(old)
    return run, RL.read_rrd_scalars(run.rrd), truth, RL.read_rrd_scalars(truth.rrd)


def test_names_and_mode(recorded):
    run, _, truth, _ = recorded
    assert os.path.basename(run.rrd) == "verify_pid_estimated_seed1.rrd"
    assert os.path.basename(truth.rrd) == "verify_pid_truth_seed1.rrd"
    for p in (run.rrd, truth.rrd):
        assert os.stat(p).st_mode & 0o777 == 0o644


def test_gyro_samples(recorded):
    run, s, _, _ = recorded
    h = run.estimate
    m = h["t"].size
    assert m == int(round(UNTIL_S * 100)) and h["gyro"].shape == (m, 3)
    d = s["sensors/gyro/omega_B_rad_s"]  # one entity, the body axes as its series
    assert d["names"] == ["x", "y", "z"] and d["values"].shape == (m, 3)
    np.testing.assert_allclose(d["t"], h["t"], rtol=0, atol=1e-9)
    assert np.array_equal(d["values"], _r32(h["gyro"]))
    np.testing.assert_allclose(d["values"], h["gyro"], rtol=6e-8, atol=0)
    # raw: the measured rate minus the estimated bias is the rate the law was given
    assert np.max(np.abs(h["gyro"] - h["bias"] - h["rates"])) < 1e-15
    # and it is the body rate plus noise and bias, not the estimate (the sensors differ from truth)
    r = run.result
    idx = np.searchsorted(r.t, h["t"] - 1e-9)
    dw = h["gyro"] - r.x[idx, 10:13]
    assert 1e-6 < float(np.std(dw)) < 1e-2


def test_attitude_measurements(recorded):
    run, s, _, _ = recorded
    h = run.estimate
    m = h["t"].size
    att_every = EstimatingFlightComputer(load_vehicle(), None, 1).att_every
    ok = np.all(np.isfinite(h["att_meas"]), axis=1)
    assert att_every > 1 and np.array_equal(np.flatnonzero(ok), np.arange(0, m, att_every))
    assert np.all(np.isnan(h["att_meas"][~ok]))
    q = s["sensors/attitude/q_EB"]
    assert q["names"] == ["q0", "q1", "q2", "q3"] and q["values"].shape == (ok.sum(), 4)
    np.testing.assert_allclose(q["t"], h["t"][ok], rtol=0, atol=1e-9)
    assert np.array_equal(q["values"], _r32(h["att_meas"][ok]))
    np.testing.assert_allclose(np.linalg.norm(q["values"], axis=1), 1.0, atol=1e-6)
    eu = euler_from_quat_array(np.ascontiguousarray(h["att_meas"][ok]))
    d = s["sensors/attitude/euler_rad"]
    assert d["names"] == ["psi", "theta", "phi"] and d["values"].shape == (ok.sum(), 3)
    np.testing.assert_allclose(d["t"], h["t"][ok], rtol=0, atol=1e-9)
    assert np.array_equal(d["values"], _r32(eu))


def test_filter_errors_and_3sigma_bounds(recorded):
    run, s, _, _ = recorded
    h = run.estimate
    t = h["t"]
    m = t.size
    err, sig = h["errors"], h["sigmas"]
    assert err.shape == sig.shape == (m, 9)
    bound_names = ["x_plus", "x_minus", "y_plus", "y_minus", "z_plus", "z_minus"]
    for group, unit, j0 in (("attitude_error", "rad", 0), ("gyro_bias", "rad_s", 3),
                            ("misalignment_error", "rad", 6)):
        e = s[f"estimate/{group}/error_B_{unit}"]  # every tick, true minus estimated
        assert e["names"] == ["x", "y", "z"] and e["values"].shape == (m, 3)
        np.testing.assert_allclose(e["t"], t, rtol=0, atol=1e-9)
        assert np.array_equal(e["values"], _r32(err[:, j0:j0 + 3]))
        b = s[f"estimate/{group}/bounds_3sigma_B_{unit}"]  # +-3 sigma, slowly varying: a lower rate
        assert b["names"] == bound_names
        idx = _at_ticks(b, t)
        s3 = 3.0 * sig[:, j0:j0 + 3]
        assert idx[0] == 0 and idx[-1] == m - 1 and np.max(np.diff(t[idx])) <= 0.1 + 1e-9
        assert m / 10 <= idx.size < m / 5  # 10 Hz, and finer while the filter converges
        assert np.array_equal(idx, RL.slow_indices(t, s3, RL.SLOW_SIGMA_TOL * s3))
        for i in range(3):
            assert np.array_equal(b["values"][:, 2 * i], _r32(s3[idx, i]))
            assert np.array_equal(b["values"][:, 2 * i + 1], -_r32(s3[idx, i]))
            # the line the viewer draws is within 1 % of the bound at every tick
            line = np.interp(t, b["t"], b["values"][:, 2 * i])
            assert np.max(np.abs(line / s3[:, i] - 1.0)) <= RL.SLOW_SIGMA_TOL * (1 + 1e-5)
    # the attitude bounds converge in the first second: kept there at (nearly) every tick
    b = s["estimate/attitude_error/bounds_3sigma_B_rad"]
    assert np.sum(b["t"] < 1.0) > 2 * 10
    # the true gyro bias: slowly varying, to 1 % of its 3-sigma bound
    tb = s["estimate/gyro_bias/true_B_rad_s"]
    assert tb["names"] == ["x", "y", "z"]
    idx = _at_ticks(tb, t)
    true = h["bias"] + err[:, 3:6]
    assert idx[-1] == m - 1 and idx.size < m / 5
    assert np.array_equal(tb["values"], _r32(true[idx]))
    for i in range(3):
        line = np.interp(t, tb["t"], tb["values"][:, i])
        assert np.max(np.abs(line - true[:, i]) / (3.0 * sig[:, 3 + i])) <= RL.SLOW_SIGMA_TOL * (1 + 1e-3)
    assert np.array_equal(s["estimate/nees"]["values"][:, 0], _r32(h["nees"]))
    # a consistent filter: the attitude errors stay inside their 3-sigma bounds almost always
    inside = np.abs(err[:, 0:3]) <= 3.0 * sig[:, 0:3]
    assert inside.mean() > 0.97
    assert 0 < float(np.median(sig[:, 0:3])) < 1e-2  # rad: the columns are the attitude sigmas


def test_truth_feedback_has_no_sensing(recorded):
    _, _, truth, st = recorded
    assert truth.estimate is None
    assert not [e for e in st if e.startswith(("sensors/", "estimate/"))]
    assert "attitude/phi_deg" in st


def test_cli_verify_names_its_recordings_as_the_study(tmp_path, capsys):
    d = tmp_path / "rrd"
    argv = ["verify", "--controller", "pid", "--seed", "3", "--rrd", str(d)]
    old = os.umask(0o022)
    try:
        rc = cli.main(argv)
    finally:
        os.umask(old)
    assert rc in (0, 1)  # the verdict; the recordings are written either way
    names = sorted(p.name for p in d.iterdir())
    assert names == sorted(rrd_name("pid", fb, 3) for fb in ("estimated", "truth"))
    assert names == ["verify_pid_estimated_seed3.rrd", "verify_pid_truth_seed3.rrd"]
    for p in d.iterdir():
        assert p.stat().st_mode & 0o777 == 0o644
    s = RL.read_rrd_scalars(d / "verify_pid_estimated_seed3.rrd")
    assert "sensors/gyro/omega_B_rad_s" in s and "estimate/attitude_error/bounds_3sigma_B_rad" in s
    # again without --force: refused before any flight, the files untouched
    before = {p.name: p.stat().st_mtime_ns for p in d.iterdir()}
    capsys.readouterr()
    assert cli.main(argv) == 2
    assert "pass --force" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in d.iterdir()} == before


def test_verification_recording_within_size_budget(tmp_path):
    """The 240 s estimated-feedback verification recording (README's performance table:
    20 MB), with all of the sensing in it. A budget on the file size, not a timing test."""
    run = record_verification(tmp_path / rrd_name("pid", "estimated", 1), "pid", seed=1)
    assert run.result.status == "done" and run.result.t[-1] >= 240.0 - 1e-9
    size = os.stat(run.rrd).st_size
    print(f"\n240 s verification recording: {size / MB:.2f} MB")
    assert size < 20 * MB
    s = RL.read_rrd_scalars(run.rrd)
    m = run.estimate["t"].size
    for ent in ("sensors/gyro/omega_B_rad_s", "estimate/attitude_error/error_B_rad",
                "estimate/gyro_bias/error_B_rad_s", "estimate/misalignment_error/error_B_rad", "estimate/nees"):
        assert s[ent]["values"].shape[0] == m  # every tick
    for ent in ("sensors/attitude/q_EB", "sensors/attitude/euler_rad", "estimate/gyro_bias/true_B_rad_s",
                *[f"estimate/{g}/bounds_3sigma_B_{u}" for g, u in (("attitude_error", "rad"),
                                                                   ("gyro_bias", "rad_s"),
                                                                   ("misalignment_error", "rad"))]):
        assert s[ent]["values"].shape[0] >= 240 * 10  # 10 Hz at least
