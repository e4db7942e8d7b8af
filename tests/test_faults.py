"""Numerical faults end a run with a status, a message with the time, and the recorded data
up to that point: no hang, no exception, no silent garbage.

Cases (see each test): a state that goes NaN (an overflowing wind sample at 5 s; an
overflowing initial speed), a quaternion blow-up (an enormous body torque), tumbling
(initial body rate 9 rad/s plus a torque, above ``simulation.max_body_rate_rad_s``),
ground impact (the uncontrolled, disturbed vertical flight), the ``t_max`` hard stop,
nozzles saturated for a whole run (a PID with enormous gains and a 0.5 rad reference
during the unpowered coast after burnout: no authority, the nozzles stay at the limit),
a trim that cannot be met (TrimError with the residuals), the linearization at liftoff
(zero airspeed: finite matrices), and a Monte Carlo draw ten sigma out in the tail
flown through :func:`launchctl.verify.verification.verify_run` (a result with a status, not an
exception, even though the requirements fail).
"""

from __future__ import annotations

import json
import math
import re
import time

import numpy as np
import pytest

from launchctl.errors import TrimError
from launchctl.flight.control import GainSchedule, PIDController
from launchctl.flight.guidance import TableGuidance
from launchctl.flight.metrics import flight_metrics
from launchctl.flight.sim import initial_state, simulate
from launchctl.linear.linearize import linearize_at, trim
from launchctl.vehicle.config import load_vehicle, replace
from launchctl.vehicle.dispersions import PARAMETERS, apply

STATUSES = {"done", "impact", "diverged", "tumbling", "t_max", "lost_control"}


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


def _message_time(msg: str) -> float:
    m = re.search(r"\bt(?:_max)? = (-?\d+\.\d+) s", msg)
    assert m, f"message without the time: {msg!r}"
    return float(m.group(1))


def _check_common(r, status: str) -> None:
    assert r.status == status, r.message
    assert r.status in STATUSES
    assert r.success == (status == "done")
    assert _message_time(r.message) == pytest.approx(r.t_final_s, abs=5e-4)
    n = r.t.size
    assert n >= 1 and r.x.shape == (n, 16) and r.aux.shape[0] == n and r.cmd.shape == (n, 3)
    assert np.all(np.diff(r.t) > 0), "recorded times are not increasing"
    assert r.t[-1] == pytest.approx(r.t_final_s, abs=1e-9), "the data do not reach the stop"
    assert np.all(np.isfinite(r.x)), "non-finite state recorded"
    assert np.all(np.isfinite(r.cmd)) and np.all(np.isfinite(r.ref))
    m = flight_metrics(r)  # metrics of a faulty run must not raise
    assert m["status"] == status and m["message"] == r.message


def _timed(fn):
    t0 = time.perf_counter()
    r = fn()
    assert time.perf_counter() - t0 < 30.0, "a faulty run took too long"
    return r


# ------------------------------------------------------------------ NaN / divergence
def test_overflowing_wind_goes_nan_and_stops_with_data_before(veh):
    wind = np.zeros((20, 3))
    wind[5:, 1] = 1e200  # from 5 s on: airspeed^2 overflows
    r = _timed(lambda: simulate(veh, until=10.0, wind_E_mps=wind, wind_rate_hz=1.0))
    _check_common(r, "diverged")
    assert "NaN or infinite" in r.message
    assert r.t_final_s == pytest.approx(5.0)
    assert r.t.size == 501  # 0 to 5 s at 100 Hz: everything up to the fault is kept
    assert np.all(np.isfinite(r.aux[:-1])), "non-finite derived data recorded before the fault"


def test_diverged_run_metrics_are_json_clean(veh):
    wind = np.zeros((20, 3))
    wind[5:, 1] = 1e200
    m = flight_metrics(simulate(veh, until=10.0, wind_E_mps=wind, wind_rate_hz=1.0))
    json.dumps(m, allow_nan=False)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_overflowing_initial_speed_diverges_at_once(veh):
    x0 = initial_state()
    x0[5] = 1e200
    r = _timed(lambda: simulate(veh, until=10.0, x0=x0))
    _check_common(r, "diverged")
    assert r.t_final_s == 0.0 and r.t.size == 1


def test_enormous_torque_quaternion_blowup(veh):
    r = _timed(lambda: simulate(veh, until=30.0, torque_B_Nm=(1e30, 0.0, 0.0)))
    _check_common(r, "diverged")
    assert "quaternion" in r.message


# ------------------------------------------------------------------ tumbling, impact, t_max
def test_tumbling_stops_above_the_rate_limit(veh):
    r = _timed(lambda: simulate(veh, until=30.0, omega0_B_rad_s=(9.0, 0.0, 0.0), torque_B_Nm=(1e8, 0.0, 0.0)))
    _check_common(r, "tumbling")
    lim = veh.simulation.max_body_rate_rad_s
    assert f"above the {lim:g} rad/s limit" in r.message
    w = np.linalg.norm(r.x[:, 10:13], axis=1)
    assert w[-1] > lim and np.all(w[:-1] <= lim)
    assert float(re.search(r"body rate (\d+\.\d+)", r.message).group(1)) == pytest.approx(w[-1], abs=0.01)


def test_uncontrolled_disturbed_vertical_flight_impacts(veh):
    # the uncontrolled vehicle tips over; asked to fly to burnout it hits the ground first
    r = _timed(lambda: simulate(veh, until="burnout", disturbances="all", seed=1))
    _check_common(r, "impact")
    ti = r.events["impact_time_s"]
    assert r.message.startswith("ground impact at t = ")
    assert r.t_final_s - veh.simulation.step_s <= ti <= r.t_final_s
    assert r.x[-1, 2] <= 0.0 <= r.x[-2, 2]
    assert r.events["apogee_time_s"] < ti and math.isnan(r.events["burnout_time_s"])
    m = flight_metrics(r)
    assert m["impact_time_s"] == pytest.approx(ti)


def test_until_apogee_on_the_same_flight_stops_at_apogee(veh):
    r = simulate(veh, until="apogee", disturbances="all", seed=1)
    _check_common(r, "done")
    assert r.events["apogee_time_s"] == pytest.approx(r.t_final_s, abs=veh.simulation.step_s)
    assert math.isnan(r.events["impact_time_s"])


def test_t_max_hard_stop(veh):
    v = replace(veh, simulation=replace(veh.simulation, t_max_s=50.0))
    r = _timed(lambda: simulate(v, until="impact"))
    _check_common(r, "t_max")
    assert r.t_final_s == pytest.approx(50.0) and r.t.size == 5001
    assert "before reaching impact" in r.message


def test_thrust_below_weight_reports_the_real_impact_time(veh):
    v = replace(veh, engine=replace(veh.engine, thrust_sl_N=1.0e6, thrust_vac_N=1.08e6))
    r = simulate(v, until=30.0)
    assert r.status == "impact"
    ti = r.events["impact_time_s"]
    assert abs(np.interp(ti, r.t, r.x[:, 2])) < 0.05, "altitude at the reported impact time is not ~0"


# ------------------------------------------------------------------ saturation
def test_nozzles_saturated_for_the_whole_run_still_complete(veh):
    """PID with enormous gains and a 0.5 rad reference after burnout (no thrust, no
    authority): the nozzles go to the limit and stay there. With the loss-of-control stop
    switched off the run completes and the metrics report saturation_fraction ~ 1; with
    it on (the default) the 40 deg attitude error ends the run at once as lost_control."""
    r0 = simulate(veh, until="burnout")
    sched = GainSchedule.constant([[1e6, 1e3, 1e6, 0.02]] * 3)
    ctrl = PIDController(sched, veh.nozzle.max_deflection_rad)
    ref = TableGuidance(np.array([0.0, 1000.0]), np.array([(0.0, 0.5, 0.5)] * 2))
    lost = simulate(veh, controller=ctrl, guidance=ref, x0=r0.x[-1], t0=r0.t_final_s, until=r0.t_final_s + 30.0)
    _check_common(lost, "lost_control")
    assert lost.t_final_s == pytest.approx(r0.t_final_s, abs=0.011)  # the first tick sees the 40 deg error
    assert "30 deg" in lost.message
    r = _timed(lambda: simulate(veh, controller=ctrl, guidance=ref, x0=r0.x[-1], t0=r0.t_final_s,
                                until=r0.t_final_s + 30.0, max_attitude_error_rad=None))
    _check_common(r, "done")
    assert np.all(np.isfinite(r.aux))
    m = flight_metrics(r)
    assert m["saturation_fraction"] > 0.95
    assert m["max_nozzle_angle_deg"] == pytest.approx(math.degrees(veh.nozzle.max_deflection_rad), rel=1e-9)
    assert np.all(np.abs(r.cmd) <= veh.nozzle.max_deflection_rad + 1e-12)


def test_saturated_powered_flight_ends_with_a_status(veh):
    sched = GainSchedule.constant([[1e6, 0.0, 0.0, 0.02]] * 3)
    ctrl = PIDController(sched, veh.nozzle.max_deflection_rad)
    ref = TableGuidance(np.array([0.0, 1000.0]), np.array([(0.0, 1.2, 1.2)] * 2))
    # a 69 deg reference step at liftoff: by default the run stops at once as lost_control
    lost = simulate(veh, controller=ctrl, guidance=ref, until=30.0)
    _check_common(lost, "lost_control")
    # with the loss-of-control stop off, the saturated vehicle flies until a stop of its own
    r = _timed(lambda: simulate(veh, controller=ctrl, guidance=ref, until=30.0, max_attitude_error_rad=None))
    assert r.status in STATUSES
    _check_common(r, r.status)
    assert flight_metrics(r)["saturation_fraction"] > 0.5


# ------------------------------------------------------------------ trim and linearization
@pytest.mark.parametrize("torque", [(1e9, 0.0, 0.0), (0.0, 1e9, 0.0), (0.0, 0.0, 1e9)])
def test_trim_at_impossible_point_raises_with_residuals(veh, torque):
    with pytest.raises(TrimError, match=r"t = 10 s: the nozzles cannot balance") as ei:
        trim(veh, 10.0, initial_state(), torque_B_Nm=torque)
    res = np.asarray(ei.value.residuals)
    assert res.shape == (3,) and np.all(np.isfinite(res)) and np.max(np.abs(res)) > 1.0


def test_trim_after_burnout_raises_no_thrust(veh):
    with pytest.raises(TrimError, match="no thrust") as ei:
        trim(veh, veh.burn_time_s + 10.0, initial_state())
    assert np.all(np.isfinite(np.asarray(ei.value.residuals)))


def test_linearization_at_liftoff_is_finite(veh):
    s = linearize_at(veh, 0.0, initial_state())
    for k in ("A", "B", "C", "D", "x0", "u0"):
        assert np.all(np.isfinite(getattr(s, k))), k
    for k, v in s.data.items():
        if isinstance(v, float):
            assert math.isfinite(v), k
    assert s.data["mach"] == 0.0 and s.data["dynamic_pressure_Pa"] == 0.0


# ------------------------------------------------------------------ Monte Carlo tail
def _tail_draw(vehicle, sign: float, n_sigma: float = 10.0) -> dict[str, np.ndarray]:
    d = {}
    for disp in vehicle.dispersions:
        k = PARAMETERS[disp.name][2]
        if disp.distribution == "uniform":
            val = sign * disp.scale  # the edge of the interval
        elif disp.distribution == "halfnormal":
            val = n_sigma * disp.scale / 3.0
        else:
            val = sign * n_sigma * disp.scale / 3.0
        d[disp.name] = np.full(k, val)
    return d


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ten_sigma_draw_flies_and_reports(veh, sign):
    from launchctl.verify.verification import verify_run

    vd, init = apply(veh, _tail_draw(veh, sign))
    run = _timed(lambda: verify_run("pid", vehicle=vd, seed=5, euler0_rad=init["euler0_rad"],
                                    omega0_B_rad_s=init["omega0_B_rad_s"]))
    r = run.result
    assert r.status in STATUSES
    _message_time(r.message)
    assert np.all(np.isfinite(r.x))
    assert set(run.passes) and all(isinstance(v, bool) for v in run.passes.values())
    assert not run.all_pass  # ten sigma out: the requirements are expected to fail
    s = run.summary()
    assert s["status"] == r.status and s["config_hash"] == vd.config_hash()
