"""Issue 14, item 1: the sensed flight computer compiled (launchctl.core.sensed).

The compiled flight computer (sensors, delay lines, MEKF, law, flown inside the compiled
loop) against the Python hook on filterpy (``EstimatingFlightComputer(compiled=False)``),
both flown with the same seed on the verification flight (the targeted gravity turn,
every disturbance on, as :func:`launchctl.verify.verification.verify_run` flies it).

Measured agreement over the whole 240 s flight (PID seed 1 and UIR seed 2, on this
code): estimates (euler, rates, bias, errors) <= 1.4e-14 absolute, sigmas <= 3.4e-14
relative, final covariance <= 1.3e-21 (of 3e-8), NEES <= 4.4e-10 absolute (6e-11
relative: e P^-1 e with a covariance whose misalignment block is 1e-12 of the attitude
one amplifies the rounding); trajectory: every state within 2.4e-12 of its column's
largest magnitude (the worst: the nozzle deflection xi; positions 3e-11 m). The
element-wise relative difference reaches 1.4e-8 only on components passing through
zero, which is why the bounds below are relative to the column's scale. The differences
are rounding only: the compiled filter writes out the 9x9 products and the 3x3 inverse
that numpy hands to BLAS/LAPACK.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.stats import chi2

from launchctl.core import sensed as S
from launchctl.flight.control import PIDController, make_controller
from launchctl.flight.flight_computer import EstimatingFlightComputer, nees_campaign
from launchctl.flight.guidance import default_program
from launchctl.flight.sim import LoopInsertion, simulate
from launchctl.vehicle.config import load_vehicle, replace
from launchctl.verify.verification import default_schedule, verify_run

EST_KEYS = ("euler", "rates", "bias", "errors")
TOL_STATE = 1e-9       # filter state (rad, rad/s), absolute
TOL_SIGMA_REL = 1e-9   # filter standard deviations, relative
TOL_TRAJ = 1e-10       # trajectory, relative to each state's largest magnitude (measured <= 1.4e-12)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def program():
    return default_program()


def _fc(vehicle, law: str, seed: int, compiled: bool, **kw) -> EstimatingFlightComputer:
    ctrl = make_controller(law, default_schedule(law), vehicle.nozzle.max_deflection_rad)
    return EstimatingFlightComputer(vehicle, ctrl, seed, compiled=compiled, **kw)


def _fly(vehicle, program, fc, seed, **kw):
    return simulate(vehicle, controller=fc, guidance=program, disturbances="all", seed=seed, **kw)


@pytest.fixture(scope="module", params=[("pid", 1), ("uir", 2)], ids=["pid-seed1", "uir-seed2"])
def flights(request, vehicle, program):
    """The verification flight on both paths (240 s, diagnostics on)."""
    law, seed = request.param
    out = {}
    for compiled in (True, False):
        fc = _fc(vehicle, law, seed, compiled, diagnostics=True)
        out[compiled] = (_fly(vehicle, program, fc, seed), fc)
    return law, seed, out


def _traj_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference of each column relative to the column's largest magnitude."""
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def test_compiled_filter_equals_filterpy(flights):
    law, seed, f = flights
    fcc, fcp = f[True][1], f[False][1]
    hc, hp = fcc.estimate_history(), fcp.estimate_history()
    assert hc.keys() == hp.keys()
    n = len(hp["t"])
    assert n >= 24000 and np.array_equal(hc["t"], hp["t"])
    for k in EST_KEYS:
        assert hc[k].shape == hp[k].shape == (n, 9 if k == "errors" else 3)
        d = float(np.max(np.abs(hc[k] - hp[k])))
        print(f"{law}: {k} max |diff| {d:.3g}")
        assert d <= TOL_STATE, k
    ds = float(np.max(np.abs(hc["sigmas"] - hp["sigmas"]) / hp["sigmas"]))
    print(f"{law}: sigmas max rel diff {ds:.3g}")
    assert ds <= TOL_SIGMA_REL
    assert np.allclose(hc["nees"], hp["nees"], rtol=1e-8, atol=0.0)
    # the raw sensor samples (diagnostics): the same gyro rates and attitude measurements,
    # the latter on the same ticks (NaN between)
    assert hc["gyro"].shape == hp["gyro"].shape == (n, 3) and hc["att_meas"].shape == hp["att_meas"].shape == (n, 4)
    assert np.array_equal(np.isnan(hc["att_meas"]), np.isnan(hp["att_meas"]))
    assert 0 < int(np.isfinite(hp["att_meas"][:, 0]).sum()) < n
    for k in ("gyro", "att_meas"):
        d = float(np.nanmax(np.abs(hc[k] - hp[k])))
        print(f"{law}: {k} max |diff| {d:.3g}")
        assert d <= TOL_STATE, k
    # the end state of the objects: estimator, covariance, sensors, generator, law, delay line
    ec, ep = fcc.est, fcp.est
    assert np.max(np.abs(ec.q - ep.q)) <= TOL_STATE
    assert np.max(np.abs(ec.bias - ep.bias)) <= TOL_STATE
    assert np.max(np.abs(ec.mis - ep.mis)) <= TOL_STATE
    assert np.max(np.abs(ec.kf.P - ep.kf.P)) <= TOL_SIGMA_REL * np.max(np.abs(ep.kf.P))
    assert np.array_equal(fcc.sensors.bias, fcp.sensors.bias)  # the same normals, the same walk
    assert fcc.rng.bit_generator.state == fcp.rng.bit_generator.state
    assert fcc.k == fcp.k == n
    assert np.allclose(fcc.law.state, fcp.law.state, rtol=1e-9, atol=1e-12)
    assert len(fcc._truth) == len(fcp._truth) and len(ec._hist) == len(ep._hist)


def test_trajectories_agree(flights):
    law, seed, f = flights
    (rc, _), (rp, _) = f[True], f[False]
    assert rc.status == rp.status == "done"
    assert rc.t_final_s == rp.t_final_s and np.array_equal(rc.t, rp.t)
    dx = _traj_diff(rc.x, rp.x)
    print(f"{law}: state max diff relative to its column's scale {dx:.3g}")
    assert dx <= TOL_TRAJ
    assert _traj_diff(rc.cmd, rp.cmd) <= 1e-10
    assert _traj_diff(rc.ref, rp.ref) <= 1e-10
    for k, v in rp.events.items():
        assert (math.isnan(v) and math.isnan(rc.events[k])) or abs(rc.events[k] - v) <= 1e-9 * max(1.0, abs(v)), k


def test_verify_run_flies_the_compiled_path(flights):
    """verify_run (and so the Monte Carlo) builds EstimatingFlightComputer with no option:
    it flies the compiled path, bit for bit the compiled flight above."""
    law, seed, f = flights
    rc, fcc = f[True]
    run = verify_run(law, seed=seed, feedback="estimated", diagnostics=True)
    assert np.array_equal(run.result.x, rc.x)
    for k, v in fcc.estimate_history().items():
        assert np.array_equal(run.estimate[k], v, equal_nan=True), k  # att_meas: NaN between measurements


def test_nees_consistency_of_the_compiled_filter(vehicle, program):
    """tests/test_verify.py::test_estimator_is_consistent_over_50_seeded_runs on the compiled filter."""
    law = make_controller("pid", default_schedule("pid"), 0.14)
    r = simulate(vehicle, controller=law, guidance=program, disturbances="all", seed=1)
    n_runs = 50
    res = nees_campaign(vehicle, r.t, r.x[:, 6:10], r.x[:, 10:13], range(n_runs), compiled=True)
    avg = res["nees"].mean(axis=0)
    lo = chi2.ppf(0.025, 9 * n_runs) / n_runs
    hi = chi2.ppf(0.975, 9 * n_runs) / n_runs
    inside = float(np.mean((avg >= lo) & (avg <= hi)))
    rms = np.degrees(np.sqrt(np.mean(res["errors"][:, :, 0:3] ** 2, axis=(0, 1))))
    print(f"compiled NEES: {inside:.1%} of {len(r.t)} steps inside [{lo:.2f}, {hi:.2f}], mean {avg.mean():.2f}; "
          f"attitude error RMS {np.round(rms, 4)} deg")
    assert inside >= 0.90
    assert np.all(rms < 0.05)
    # the compiled campaign is the Python one (two seeds, the first 20 s)
    m = 2001
    ref = nees_campaign(vehicle, r.t[:m], r.x[:m, 6:10], r.x[:m, 10:13], [3, 4])
    np.testing.assert_allclose(res["nees"][3:5, :m], ref["nees"], rtol=1e-8, atol=0.0)
    np.testing.assert_allclose(res["errors"][3:5, :m], ref["errors"], rtol=0.0, atol=TOL_STATE)


@pytest.mark.parametrize("ins", [
    LoopInsertion(20.0, gain=(1.0, 1.6, 1.0), delay_s=(0.0, 0.04, 0.0)),
    LoopInsertion(20.0, gain=(0.8, 1.0, 1.3), delay_s=(0.02, 0.0, 0.1)),
], ids=["y-gain-delay", "all-loops"])
def test_break_point_insertion_same_on_both_paths(vehicle, program, ins):
    ra = _fly(vehicle, program, _fc(vehicle, "pid", 1, True), 1, until=60.0, insertion=ins)
    rb = _fly(vehicle, program, _fc(vehicle, "pid", 1, False), 1, until=60.0, insertion=ins)
    assert ra.status == rb.status == "done"
    assert np.array_equal(ra.t, rb.t)
    assert _traj_diff(ra.x, rb.x) <= TOL_TRAJ
    assert _traj_diff(ra.cmd, rb.cmd) <= 1e-10
    # the insertion acted: the nozzles moved otherwise than in the flight without it
    r0 = _fly(vehicle, program, _fc(vehicle, "pid", 1, True), 1, until=60.0)
    d = _traj_diff(ra.x[:, 13:16], r0.x[:, 13:16])
    print(f"{ins}: nozzle deflections moved by {d:.3g} of their largest value")
    assert d > 1e-2


@pytest.mark.parametrize("case", ["delay-2s", "tight-limit"])
def test_loss_of_control_same_on_both_paths(vehicle, program, case):
    kw = ({"insertion": LoopInsertion(40.0, delay_s=(0.0, 2.0, 0.0)), "until": 100.0} if case == "delay-2s"
          else {"max_attitude_error_rad": math.radians(0.05), "until": 100.0})
    ra = _fly(vehicle, program, _fc(vehicle, "pid", 1, True), 1, **kw)
    rb = _fly(vehicle, program, _fc(vehicle, "pid", 1, False), 1, **kw)
    assert ra.status == rb.status == "lost_control"
    assert ra.t_final_s == rb.t_final_s and ra.message == rb.message
    assert np.array_equal(ra.t, rb.t)
    assert _traj_diff(ra.x, rb.x) <= 1e-11


@pytest.mark.parametrize("variant", ["latencies", "turbulence"])
def test_other_sensors_and_turbulence_same_on_both_paths(vehicle, program, variant):
    """Gyro latency, a longer attitude latency at a lower rate (the delay lines and the
    latency compensation), and Dryden turbulence (its filter state carried across ticks)."""
    if variant == "latencies":
        veh = replace(vehicle, sensors=replace(vehicle.sensors, gyro_latency_s=0.02, attitude_latency_s=0.05,
                                               attitude_rate_hz=25.0))
    else:
        veh = replace(vehicle, wind=replace(vehicle.wind, turbulence_sigma_mps=3.0))
    fcs = {c: _fc(veh, "uir", 3, c, diagnostics=True) for c in (True, False)}
    if variant == "latencies":
        assert (fcs[True].gyro_lag, fcs[True].att_lag, fcs[True].att_every) == (2, 5, 4)
    r = {c: _fly(veh, program, fc, 3, until=40.0) for c, fc in fcs.items()}
    assert r[True].status == r[False].status == "done"
    assert _traj_diff(r[True].x, r[False].x) <= TOL_TRAJ
    hc, hp = fcs[True].estimate_history(), fcs[False].estimate_history()
    for k in EST_KEYS:
        assert np.max(np.abs(hc[k] - hp[k])) <= TOL_STATE, k
    assert np.max(np.abs(hc["sigmas"] - hp["sigmas"]) / hp["sigmas"]) <= TOL_SIGMA_REL
    _hook_state_equal(fcs[True], fcs[False])


def _hook_state_equal(a: EstimatingFlightComputer, b: EstimatingFlightComputer) -> None:
    assert a.k == b.k
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert np.array_equal(a.sensors.bias, b.sensors.bias)
    assert len(a._truth) == len(b._truth)
    for (qa, wa), (qb, wb) in zip(a._truth, b._truth, strict=True):
        assert np.max(np.abs(qa - qb)) <= 1e-12 and np.max(np.abs(wa - wb)) <= 1e-12
    assert np.max(np.abs(a.est.q - b.est.q)) <= TOL_STATE
    assert np.max(np.abs(a.est.bias - b.est.bias)) <= TOL_STATE
    assert np.max(np.abs(a.est.omega - b.est.omega)) <= TOL_STATE
    assert np.max(np.abs(a.est.kf.P - b.est.kf.P)) <= TOL_SIGMA_REL * np.max(np.abs(b.est.kf.P))
    assert np.array_equal(a.est.kf.x, b.est.kf.x)
    assert len(a.est._hist) == len(b.est._hist)
    for da, db in zip(a.est._hist, b.est._hist, strict=True):
        assert np.max(np.abs(da - db)) <= 1e-12
    assert np.allclose(a.law.state, b.law.state, rtol=1e-9, atol=1e-12)


def test_continuation_from_a_flown_hook(vehicle, program):
    """As the margin confirmation flies it (launchctl.design.confirm): a prefix to t_on
    on the flight computer (record off), then continuations of deep copies from (x0, t_on)
    at a finer step with an insertion. Compiled, Python and mixed (Python prefix, compiled
    continuation) agree; the compiled prefix leaves the object as the Python one."""
    t_on = 15.0
    hooks = {c: _fc(vehicle, "pid", 1, c, record=False) for c in (True, False)}
    pre = {c: simulate(vehicle, controller=h, guidance=program, until=t_on) for c, h in hooks.items()}
    assert _traj_diff(pre[True].x, pre[False].x) <= TOL_TRAJ
    _hook_state_equal(hooks[True], hooks[False])
    gk = program.kernel()
    from launchctl.flight.sim import GuidanceKernel

    def cont(hook, compiled):
        h = copy.deepcopy(hook)
        h.compiled = compiled
        r0 = pre[hook.compiled]
        x0 = r0.x[-1].copy()
        x0[11] += 1e-3
        r = simulate(vehicle, x0=x0, t0=t_on, controller=h, guidance=GuidanceKernel(gk.guid_code, r0.meta["gparams_end"]),
                     cmd0_rad=tuple(r0.meta["cmd_end"]), until=t_on + 4.0, step_s=0.001,
                     controller_rate_hz=100.0, output_rate_hz=50.0, frozen_mass_time_s=t_on,
                     insertion=LoopInsertion(t_on, gain=(1.0, 0.9, 1.0), delay_s=(0.0, 0.03, 0.0)))
        return r, h

    k_on = hooks[True].k
    (rc, hc), (rp, hp), (rm, hm) = cont(hooks[True], True), cont(hooks[False], False), cont(hooks[False], True)
    assert rc.status == rp.status == rm.status == "done"
    assert _traj_diff(rc.x, rp.x) <= TOL_TRAJ and _traj_diff(rm.x, rp.x) <= TOL_TRAJ
    _hook_state_equal(hc, hp)
    _hook_state_equal(hm, hp)
    assert hc.k == k_on + 400 and hooks[True].k == k_on  # the copies flew, not the prefix's object


def test_sensor_normals_are_the_python_stream(vehicle):
    """The array handed to the compiled flight is default_rng([seed, 1]) after the six
    construction draws (bias, misalignment), in the order the Python objects draw it."""
    seed = 7
    fc = _fc(vehicle, "pid", seed, True)
    c = fc.compiled_flight_computer(100)
    full = np.random.default_rng([seed, 1]).standard_normal(6 + c.rn.size)
    si = fc.sensors.si
    assert np.array_equal(fc.sensors.bias, full[0:3] * si.bias_sigma)
    assert np.array_equal(fc.sensors.misalignment, full[3:6] * si.mis_sigma)
    assert np.array_equal(c.rn, full[6:])
    assert c.rn.size == S.normals_needed(100, True)
    # Python ticks consume them in that order: 6 (gyro) + 3 (alignment) + 3 (attitude) at
    # the first tick, then 6 per tick and 3 more every att_every ticks
    fp = _fc(vehicle, "pid", seed, False)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(5):
        fp.estimate(0.01 * k, q, np.zeros(3))
    used = 6 * 5 + 3 + 3 * len(range(0, 5, fp.att_every))
    g = np.random.default_rng([seed, 1])
    g.standard_normal(6 + used)
    assert g.bit_generator.state == fp.rng.bit_generator.state


def test_python_path_stays_available(vehicle, program):
    fc = _fc(vehicle, "pid", 1, False)
    assert fc.compiled_flight_computer(10) is None
    r = _fly(vehicle, program, fc, 1, until=2.0)
    assert r.success and fc.k == len(fc.estimate_history()["t"]) == 200

    class PythonPID(PIDController):  # a law whose step is Python: flown through update
        def step(self, t, meas, ref, dt):
            return super().step(t, meas, ref, dt)

    law = PythonPID(default_schedule("pid"), vehicle.nozzle.max_deflection_rad)
    assert EstimatingFlightComputer(vehicle, law, 1).compiled_flight_computer(10) is None


def test_records_mix_python_and_compiled_ticks(vehicle, program):
    """A compiled flight's records come after the Python ticks before it and before the ones after it."""
    fc = _fc(vehicle, "pid", 1, True, diagnostics=True)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    fc.compiled = False
    r1 = _fly(vehicle, program, fc, 1, until=1.0)
    fc.compiled = True
    x0 = r1.x[-1].copy()
    _ = simulate(vehicle, x0=x0, t0=r1.t_final_s, controller=fc, guidance=program, until=2.0,
                 cmd0_rad=tuple(r1.meta["cmd_end"]))
    fc.estimate(5.0, q, np.zeros(3))
    h = fc.estimate_history()
    assert len(fc.log_t) == len(h["t"]) == fc.k
    assert h["t"][-1] == 5.0 and np.all(np.diff(h["t"][:-1]) > 0)
    assert h["errors"].shape == (fc.k, 9) and h["nees"].shape == (fc.k,)


def test_non_finite_command_is_the_same_error_on_both_paths(vehicle):
    from launchctl.errors import ConfigError

    for compiled in (True, False):
        fc = _fc(vehicle, "pid", 1, compiled)
        fc.law._cparams[2 + int(fc.law._cparams[0]):] = np.nan  # every gain nan
        with pytest.raises(ConfigError, match="must return 3 finite commands"):
            simulate(vehicle, controller=fc, until=1.0)
        assert fc.k == 1


def test_chunked_sensed_flight_is_bit_identical(vehicle, program, monkeypatch):
    """The sensed compiled flight records into histories that grow by chunks (issue 18);
    each chunk ends on a flight-computer tick, so the flight to apogee in 997-step chunks
    is the flight in one chunk bit for bit: trajectory, commands, estimator records. (Here
    a 100 s flight: a first chunk of 40 s, then 997-step chunks, each cut back to a tick.)"""
    import launchctl.flight.sim as sim_mod

    runs = []
    for first_max, chunk in ((1 << 20, 1 << 16), (0, 997)):
        monkeypatch.setattr(sim_mod, "FIRST_CHUNK_MAX_STEPS", first_max)
        monkeypatch.setattr(sim_mod, "FIRST_CHUNK_AFTER_BURNOUT_S", -200.0)
        monkeypatch.setattr(sim_mod, "CHUNK_STEPS", chunk)
        fc = _fc(vehicle, "pid", 3, True, diagnostics=True)
        runs.append((_fly(vehicle, program, fc, 3, until=100.0), fc))
    (a, fa), (b, fb) = runs
    assert a.status == b.status == "done" and a.t.shape == b.t.shape
    for k in ("t", "x", "aux", "cmd", "ref"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    for k in ("log_t", "log_euler", "log_rates", "log_bias", "log_nees", "log_err", "log_sig"):
        assert len(getattr(fa, k)) == len(getattr(fb, k)) >= 10000, k  # 100 Hz for 100 s
        assert np.array_equal(np.asarray(getattr(fa, k)), np.asarray(getattr(fb, k))), k
