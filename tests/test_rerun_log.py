"""Rerun recordings: write a real run, read it back with Rerun's reader, compare."""

from __future__ import annotations

import time

import numpy as np
import pytest

from launchctl.errors import ConfigError
from launchctl.flight.metrics import angle_errors_rad, error_index_history
from launchctl.flight.sim import simulate
from launchctl.outputs import rerun_log as RL

MB = 1e6


@pytest.fixture(scope="module")
def open_loop():
    """Vertical, uncontrolled, every disturbance on, 60 s."""
    return simulate(until=60.0, disturbances="all", seed=1)


@pytest.fixture(scope="module")
def closed_loop():
    """The full 240 s closed-loop flight (PID, default program), every disturbance on."""
    from launchctl.flight.control import make_controller
    from launchctl.flight.guidance import default_gains, default_program

    return simulate(controller=make_controller("pid", default_gains(law="pid"), 0.14),
                    guidance=default_program(), disturbances="all", seed=1)


@pytest.fixture(scope="module")
def open_loop_file(open_loop, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "open_loop.rrd"
    info = RL.write_rrd(path, open_loop, extra_meta={"case": "open loop"})
    return path, info


def _f32(a):
    return np.asarray(a, dtype=np.float32)


def _r32(a):
    """float64 values rounded to float32 precision, as the writer stores its f32 series."""
    return np.asarray(a, dtype=float).astype(np.float32).astype(float)


def _check_slow(d, t, full, range_tol=RL.SLOW_RANGE_TOL):
    """A slow entity: at the samples of slow_indices (10 Hz at least, both ends), its values
    those of the flight (float32 precision), and the line through them within the tolerance."""
    full = np.asarray(full, dtype=float).reshape(t.size, -1)
    idx = np.searchsorted(t, d["t"] - 1e-9)
    np.testing.assert_allclose(d["t"], t[idx], rtol=0, atol=1e-9)
    assert idx[0] == 0 and idx[-1] == t.size - 1 and np.max(np.diff(t[idx])) <= 0.1 + 1e-9
    assert np.array_equal(idx, RL.slow_indices(t, full, range_tol * np.ptp(full, axis=0)))
    assert idx.size < t.size / 2  # slowly varying: mostly 10 Hz
    assert np.array_equal(d["values"], _r32(full[idx]))
    for j in range(full.shape[1]):
        line = np.interp(t, d["t"], d["values"][:, j])
        assert np.max(np.abs(line - full[:, j])) <= range_tol * np.ptp(full[:, j]) * (1 + 1e-6) + 1e-6 * np.max(
            np.abs(full[:, j]))


# ----------------------------------------------------------------------- round trip
def test_scalars_round_trip(open_loop, open_loop_file):
    r = open_loop
    path, info = open_loop_file
    assert path.is_file() and info["bytes"] == path.stat().st_size
    s = RL.read_rrd_scalars(path)
    # same time axis (stored as integer ns)
    for ent in ("attitude/phi_deg", "aero/alpha_deg", "nozzles/deflection_deg", "forces/thrust_kN"):
        assert s[ent]["t"].shape == r.t.shape
        np.testing.assert_allclose(s[ent]["t"], r.t, rtol=0, atol=1e-9)
    # attitude true and reference, per angle
    for i, a in enumerate(("psi", "theta", "phi")):
        d = s[f"attitude/{a}_deg"]
        assert d["names"] == ["true", "ref"]
        np.testing.assert_allclose(d["values"][:, 0], np.degrees(r.euler[:, i]), rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(d["values"][:, 1], np.degrees(r.ref[:, i]), rtol=1e-6, atol=1e-12)
    # the uncontrolled vehicle with disturbances does tilt
    assert np.max(np.abs(s["attitude/theta_deg"]["values"][:, 0])) > 0.01
    assert np.array_equal(s["aero/alpha_deg"]["values"][:, 0], _r32(np.degrees(r["alpha_rad"])))
    # one entity for the nozzles: the held commands, then demand, servo, actual per nozzle
    d = s["nozzles/deflection_deg"]
    assert d["names"] == list(RL.NOZZLE_SERIES) == [
        "xi_cmd", "zeta_cmd", "zeta_diff_cmd", "xi_demand", "xi_servo", "xi_actual", "zeta_L_demand",
        "zeta_L_servo", "zeta_L_actual", "zeta_R_demand", "zeta_R_servo", "zeta_R_actual"]
    assert np.array_equal(d["values"][:, 0:3], _r32(np.degrees(r.cmd)))
    for j, nz in enumerate(("xi", "zeta_L", "zeta_R")):
        assert np.array_equal(d["values"][:, 4 + 3 * j], _r32(np.degrees(r[nz])))
        assert np.array_equal(d["values"][:, 5 + 3 * j], _r32(np.degrees(r[f"{nz}_act_rad"])))
        np.testing.assert_allclose(d["values"][:, 5 + 3 * j], np.degrees(r[f"{nz}_act_rad"]), rtol=1e-7,
                                   atol=1e-12)
    zd = r.cmd[:, 2] / 2
    np.testing.assert_allclose(d["values"][:, [3, 6, 9]],
                               np.degrees(np.column_stack([r.cmd[:, 0], r.cmd[:, 1] + zd, r.cmd[:, 1] - zd])),
                               rtol=1e-7, atol=1e-12)  # no deflection limit reached in this flight
    assert np.array_equal(s["errors/angle_deg"]["values"], _r32(np.degrees(angle_errors_rad(r))))
    assert np.array_equal(s["forces/thrust_kN"]["values"][:, 0], _r32(r["thrust_N"] / 1e3))
    # the state, exact (float64, bit for bit)
    assert s["rates/body_degps"]["values"].tobytes() == np.degrees(r.x[:, 10:13]).tobytes()
    assert s["mass/mass_kg"]["values"][:, 0].tobytes() == np.asarray(r["mass_kg"], dtype=float).tobytes()
    assert s["trajectory/position_km"]["values"].tobytes() == (r.x[:, 0:3] / 1e3).tobytes()
    # the slowly varying signals: 10 Hz, and every sample where the line would miss
    _check_slow(s["aero/mach"], r.t, r["mach"])
    _check_slow(s["aero/dynamic_pressure_kPa"], r.t, r["dynamic_pressure_Pa"] / 1e3)
    _check_slow(s["errors/error_index_deg_s"], r.t, error_index_history(r))
    _check_slow(s["mass/cg_m"], r.t, r["cg_m"])
    _check_slow(s["mass/inertia_kgm2"], r.t, np.column_stack([r["J_s_kgm2"], r["J_zz_kgm2"]]))
    # every scalar entity the writer reports is there, and nothing else
    scalar_ents = {e for e in info["entities"] if not e.startswith(("world", "meta"))}
    assert set(s) == scalar_ents


def test_scene_round_trip(open_loop, open_loop_file):
    r = open_loop
    path, info = open_loop_file
    idx = RL.scene_indices(r.t, RL.SCENE_RATE_HZ)
    assert info["n_scene"] == idx.size == 601  # 60 s at 10 Hz, both ends
    assert idx[0] == 0 and idx[-1] == r.t.size - 1
    traj = RL.read_rrd_components(path, "world/trajectory")
    strip = traj["LineStrips3D:strips"]
    assert strip["t"] is None  # static
    pts = strip["values"][0, 0]
    assert pts.dtype == np.float32 and pts.shape == (idx.size, 3)
    np.testing.assert_array_equal(pts, _f32(r.x[idx, 0:3]))
    assert pts[-1, 2] > 1000.0  # climbed (metres)

    veh = RL.read_rrd_components(path, "world/vehicle")
    np.testing.assert_allclose(veh["Transform3D:translation"]["t"], r.t[idx], atol=1e-9)
    np.testing.assert_array_equal(veh["Transform3D:translation"]["values"][:, 0], _f32(r.x[idx, 0:3]))
    q = r.x[idx, 6:10] / np.linalg.norm(r.x[idx, 6:10], axis=1, keepdims=True)
    np.testing.assert_array_equal(veh["Transform3D:quaternion"]["values"][:, 0],
                                  _f32(np.column_stack([q[:, 1], q[:, 2], q[:, 3], q[:, 0]])))

    # the body axis arrow is body z in earth axes: row 3 of dcm_BE(psi, theta, phi)
    ax = RL.read_rrd_components(path, "world/vectors/body_axis")
    vec = ax["Arrows3D:vectors"]["values"][:, 0].astype(float)
    np.testing.assert_array_equal(ax["Arrows3D:origins"]["values"][:, 0], _f32(r.x[idx, 0:3]))
    np.testing.assert_allclose(np.linalg.norm(vec, axis=1), 82.0, rtol=1e-5)
    psi, th, ph = r.euler[idx].T
    ez = np.column_stack([np.sin(ph) * np.sin(psi) + np.cos(ph) * np.cos(psi) * np.sin(th),
                          np.cos(ph) * np.sin(psi) * np.sin(th) - np.cos(psi) * np.sin(ph),
                          np.cos(ph) * np.cos(th)])
    np.testing.assert_allclose(vec / 82.0, ez, atol=1e-6)
    assert vec[0, 2] == pytest.approx(82.0)  # vertical on the pad
    vel = RL.read_rrd_components(path, "world/vectors/velocity")["Arrows3D:vectors"]["values"][:, 0]
    v = r.x[idx, 3:6]
    np.testing.assert_allclose(vel[1:], 82.0 * v[1:] / np.linalg.norm(v[1:], axis=1, keepdims=True),
                               rtol=1e-5, atol=1e-4)


def test_meta_document(open_loop, open_loop_file):
    path, _ = open_loop_file
    meta = RL.read_rrd_meta(path)
    r = open_loop
    assert meta["status"] == r.status
    assert meta["message"] == r.message
    assert meta["seed"] == 1
    assert meta["config_hash"] == r.config_hash
    assert meta["n_samples"] == r.t.size
    assert meta["versions"]["rerun-sdk"] == "0.41.0"
    assert "launchctl" in meta["versions"] and "numpy" in meta["versions"]
    assert meta["extra"] == {"case": "open loop"}
    text = RL.read_rrd_components(path, "meta")["TextDocument:text"]["values"][0][0]
    assert text.startswith("# launchctl run")


# ----------------------------------------------------------------------- speed / size
def test_closed_loop_speed_and_size(closed_loop, tmp_path):
    r = closed_loop
    assert r.status == "done" and r.t.size >= 24001
    RL.write_rrd(tmp_path / "warm.rrd", r)  # imports rerun, warms the code paths
    path = tmp_path / "flight.rrd"
    t0 = time.perf_counter()
    info = RL.write_rrd(path, r)
    wall = time.perf_counter() - t0
    print(f"\nwrite_rrd: 240 s closed loop, {r.t.size} samples: {wall:.3f} s, "
          f"{info['mb']:.2f} MB, {info['n_scene']} scene samples")
    assert wall < 2.0
    assert path.stat().st_size < 20 * MB
    s = RL.read_rrd_scalars(path)
    np.testing.assert_allclose(s["attitude/phi_deg"]["t"], r.t, atol=1e-9)
    np.testing.assert_allclose(s["attitude/phi_deg"]["values"],
                               np.degrees(np.column_stack([r.euler[:, 2], r.ref[:, 2]])), rtol=1e-6)
    # the pitch program does pitch the vehicle over (in phi)
    assert np.max(np.abs(s["attitude/phi_deg"]["values"][:, 1])) > 10.0
    np.testing.assert_allclose(s["nozzles/deflection_deg"]["values"][:, 8], np.degrees(r["zeta_L_act_rad"]),
                               rtol=1e-6, atol=1e-12)
    assert s["nozzles/deflection_deg"]["names"][8] == "zeta_L_actual"
    np.testing.assert_allclose(s["forces/aero_kN"]["values"][:, 0], r["lift_N"] / 1e3, rtol=1e-6)
    traj = RL.read_rrd_components(path, "world/trajectory")["LineStrips3D:strips"]["values"][0, 0]
    idx = RL.scene_indices(r.t)
    np.testing.assert_array_equal(traj, _f32(r.x[idx, 0:3]))
    assert traj[-1, 1] > 1000.0  # flown downrange


# ----------------------------------------------------------------------- estimate / sensors
def test_estimate_and_sensors(open_loop, tmp_path):
    r = open_loop
    rng = np.random.default_rng(3)
    te = r.t[::2][:-3] + 1e-4  # 50 Hz, slightly offset, stopping before the end
    m = te.size
    # truth at the filter's times (phi wraps through +-180 deg in this flight: unwrap first)
    truth = np.column_stack([np.interp(te, r.t, np.unwrap(r.euler[:, i])) for i in range(3)])
    truth = (truth + np.pi) % (2 * np.pi) - np.pi
    est = {"t": te,
           "euler": truth + 1e-4 * rng.standard_normal((m, 3)),
           "rates": 1e-3 * rng.standard_normal((m, 3)),
           "bias": np.full((m, 3), 1e-4)}
    sensors = {"t": r.t, "gyro_rad_s": r.x[:, 10:13],
               "baro_m": {"t": r.t[::10], "values": r.x[::10, 2], "names": ["altitude"]}}
    path = tmp_path / "est.rrd"
    RL.write_rrd(path, r, estimate=est, sensors=sensors)
    s = RL.read_rrd_scalars(path)
    d = s["attitude/theta_deg"]
    assert d["names"] == ["true", "ref", "est"]
    np.testing.assert_allclose(d["t"], r.t, atol=1e-9)
    held = d["values"][:, 2]
    # zero-order hold: NaN before the first estimate, then the latest estimate
    assert np.isnan(held[0])
    k = 101  # t = 1.01 s -> latest estimate at 1.0001 s (index 50)
    assert abs(r.t[k] - 1.01) < 1e-9
    assert held[k] == _r32(np.degrees(est["euler"][50, 1]))  # float32 precision, as every estimate series
    assert np.isnan(held[-1])  # estimate stopped before the end of the run
    e = s["estimate/euler_deg"]
    np.testing.assert_allclose(e["t"], te, atol=1e-9)
    np.testing.assert_allclose(e["values"], np.degrees(est["euler"]), rtol=1e-6)
    np.testing.assert_allclose(s["estimate/bias_degps"]["values"], np.degrees(est["bias"]), rtol=1e-6)
    err = s["estimate/error_deg"]["values"]
    assert np.max(np.abs(err)) < 0.1  # 1e-4 rad noise
    np.testing.assert_allclose(s["sensors/gyro_rad_s"]["values"], r.x[:, 10:13], rtol=1e-6)
    b = s["sensors/baro_m"]
    assert b["names"] == ["altitude"]
    np.testing.assert_allclose(b["t"], r.t[::10], atol=1e-9)


def test_flight_computer_estimate(tmp_path):
    """The estimate as the estimating flight computer records it (with its diagnostics)."""
    from launchctl.flight.control import make_controller
    from launchctl.flight.flight_computer import EstimatingFlightComputer
    from launchctl.flight.guidance import default_gains, default_program
    from launchctl.vehicle.config import load_vehicle

    veh = load_vehicle()
    fc = EstimatingFlightComputer(veh, make_controller("pid", default_gains(law="pid"), 0.14), 1,
                                  diagnostics=True)
    r = simulate(veh, controller=fc, guidance=default_program(), disturbances="all", seed=1, until=3.0)
    est = fc.estimate_history()
    path = tmp_path / "fc.rrd"
    RL.write_rrd(path, r, estimate=est)
    s = RL.read_rrd_scalars(path)
    m = est["t"].size
    for key, k in (("euler_deg", 3), ("rates_degps", 3), ("bias_degps", 3), ("error_deg", 3)):
        assert s[f"estimate/{key}"]["values"].shape == (m, k)
    np.testing.assert_allclose(s["estimate/nees"]["values"][:, 0], est["nees"], rtol=1e-6)
    # the diagnostics go to named entities, one per quantity (not to unnamed estimate/sigmas columns)
    assert "estimate/sigmas" not in s and "estimate/errors" not in s and "estimate/gyro" not in s
    b = s["estimate/attitude_error/bounds_3sigma_B_rad"]
    idx = np.searchsorted(est["t"], b["t"] - 1e-9)
    np.testing.assert_allclose(b["values"][:, 2], 3 * est["sigmas"][idx, 1], rtol=1e-7)
    assert b["names"][2] == "y_plus"
    np.testing.assert_allclose(s["sensors/gyro/omega_B_rad_s"]["values"][:, 2], est["gyro"][:, 2], rtol=1e-7)
    phi = s["attitude/phi_deg"]
    assert phi["names"] == ["true", "ref", "est"]
    assert np.nanmax(np.abs(phi["values"][:, 2] - phi["values"][:, 0])) < 1.0
    # without diagnostics the flight computer's extra arrays are empty: skipped
    fc2 = EstimatingFlightComputer(veh, make_controller("pid", default_gains(law="pid"), 0.14), 1)
    r2 = simulate(veh, controller=fc2, guidance=default_program(), disturbances="all", seed=1, until=1.0)
    RL.write_rrd(path, r2, estimate=fc2.estimate_history())
    assert "estimate/nees" not in RL.read_rrd_scalars(path)


def test_bad_estimate_and_sensors(open_loop, tmp_path):
    path = tmp_path / "x.rrd"
    with pytest.raises(ConfigError, match="estimate"):
        RL.write_rrd(path, open_loop, estimate={"t": [0.0, 1.0], "euler": np.zeros((3, 3))})
    with pytest.raises(ConfigError, match="nees"):
        RL.write_rrd(path, open_loop, estimate={"t": [0.0, 1.0], "nees": np.zeros(3)})
    with pytest.raises(ConfigError, match="required"):
        RL.write_rrd(path, open_loop, estimate={"euler": np.zeros((2, 3))})
    with pytest.raises(ConfigError, match="increasing"):
        RL.write_rrd(path, open_loop, estimate={"t": [1.0, 0.0]})
    with pytest.raises(ConfigError, match="time axis"):
        RL.write_rrd(path, open_loop, sensors={"gyro": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------- bad paths, atomicity
def test_missing_folder(open_loop, tmp_path):
    target = tmp_path / "nope" / "x.rrd"
    with pytest.raises(ConfigError, match=str(target).replace("\\", "\\\\")):
        RL.write_rrd(target, open_loop)
    assert list(tmp_path.iterdir()) == []


def test_path_inside_a_file(open_loop, tmp_path):
    # tests run as root, so chmod would not stop the write: a folder that is a file does
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    with pytest.raises(ConfigError, match="afile"):
        RL.write_rrd(afile / "x.rrd", open_loop)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    with pytest.raises(ConfigError, match="directory"):
        RL.write_rrd(tmp_path, open_loop)


def test_check_rrd_target(tmp_path):
    assert RL.check_rrd_target(tmp_path / "x.rrd") == (tmp_path / "x.rrd").absolute()
    with pytest.raises(ConfigError, match="does not exist"):
        RL.check_rrd_target(tmp_path / "no" / "x.rrd")
    assert list(tmp_path.iterdir()) == []


def test_path_checked_before_any_work(open_loop, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("work started before the path was checked")

    for name in ("_check_result", "_log_series", "_log_scene", "run_metadata"):
        monkeypatch.setattr(RL, name, boom)
    with pytest.raises(ConfigError):
        RL.write_rrd(tmp_path / "missing" / "x.rrd", open_loop)


@pytest.mark.parametrize("previous", [False, True])
def test_failure_midway_leaves_nothing(open_loop, tmp_path, monkeypatch, previous):
    target = tmp_path / "flight.rrd"
    if previous:
        RL.write_rrd(target, open_loop)
        before = target.read_bytes()
        assert RL.read_rrd_scalars(target)
    started = {}

    def fail(*a, **k):  # called after every time series was sent (to the memory sink)
        started["tmp"] = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(RL, "_log_scene", fail)
    with pytest.raises(RuntimeError, match="disk on fire"):
        RL.write_rrd(target, open_loop)
    assert started["tmp"] == []  # the recording is built in memory: no file until it is complete
    left = sorted(p.name for p in tmp_path.iterdir())
    if previous:
        assert left == ["flight.rrd"]
        assert target.read_bytes() == before  # the previous version is intact
        assert RL.read_rrd_scalars(target)["aero/alpha_deg"]["values"].shape[0] == open_loop.t.size
    else:
        assert left == []


def test_replaces_existing_target(open_loop, tmp_path):
    target = tmp_path / "flight.rrd"
    target.write_bytes(b"old junk")
    RL.write_rrd(target, open_loop, recording_name="second")
    assert RL.read_rrd_scalars(target)["aero/alpha_deg"]["t"].size == open_loop.t.size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.rrd"]


def test_read_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        RL.read_rrd_scalars(tmp_path / "none.rrd")


def test_scene_indices():
    t = np.arange(0, 2401) * 0.01
    idx = RL.scene_indices(t, 10.0)
    assert idx.size == 241 and np.allclose(np.diff(t[idx]), 0.1)
    t2 = np.r_[t, 24.0015]
    idx2 = RL.scene_indices(t2, 10.0)
    assert idx2[-1] == t2.size - 1
    assert np.array_equal(RL.scene_indices(t, None), np.arange(t.size))


def test_slow_indices():
    t = np.arange(0, 2401) * 0.01
    ramp = 3.0 * t + 1.0  # a straight line: 10 Hz is exact
    assert np.array_equal(RL.slow_indices(t, ramp, 1e-9), RL.scene_indices(t, 10.0))
    # a step: the two 0.1 s intervals around it at every sample, the rest at 10 Hz
    step = np.where(t < 10.005, 0.0, 1.0)
    idx = RL.slow_indices(t, step, 1e-3)
    assert np.array_equal(np.setdiff1d(idx, RL.scene_indices(t, 10.0)), np.r_[1001:1010])
    # per column and per sample tolerances; NaN counts as a miss
    v = np.column_stack([np.sin(t), 1e-3 * np.sin(50 * t)])
    for tol in ((1e-4, 1e-7), np.full(v.shape, 1e-4)):
        idx = RL.slow_indices(t, v, tol)
        for j in range(2):
            line = np.interp(t, t[idx], v[idx, j])
            assert np.all(np.abs(line - v[:, j]) <= np.broadcast_to(tol, v.shape)[:, j])
    nan = ramp.copy()
    nan[505] = np.nan
    assert set(range(501, 510)) <= set(RL.slow_indices(t, nan, 1.0))


def test_blueprint_shows_each_nozzle(open_loop_file):
    """The stored layout keeps one plot per nozzle (and one for the commands) of the one
    ``nozzles/deflection_deg`` entity: a per-view ``SeriesLines:visible_series`` override."""
    from rerun.chunk import RrdReader

    path, _ = open_loop_file
    reader = RrdReader(path)
    masks = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        if "/overrides/nozzles/deflection_deg/" in chunk.entity_path and "SeriesLines:visible_series" in rb.schema.names:
            masks += rb.column("SeriesLines:visible_series").to_pylist()
    names = list(RL.NOZZLE_SERIES)
    shown = sorted(tuple(n for n, v in zip(names, m, strict=True) if v) for m in masks)
    assert shown == sorted([("xi_cmd", "zeta_cmd", "zeta_diff_cmd")] + [
        (f"{nz}_demand", f"{nz}_servo", f"{nz}_actual") for nz in ("xi", "zeta_L", "zeta_R")])
