"""Unit tests of the PID and UIR laws against hand-computed outputs (issue 3)."""

import math

import numpy as np
import pytest

from launchctl.errors import ConfigError
from launchctl.flight.control import (
    GainSchedule,
    PIDController,
    UIRController,
    gains_from_dict,
    load_gains,
    make_controller,
    save_gains,
    uir_from_pid,
)

DT = 0.01


def _pid(kp=2.0, ki=0.5, kd=0.3, tf=0.0, u_max=0.14):
    return PIDController(GainSchedule.constant([(kp, ki, kd, tf)] * 3), u_max)


def test_body_error_of_a_phi_step_is_2_sin_half_angle():
    # meas = level, ref phi = 0.01 rad: q_e = q_ref = (cos 0.005, sin 0.005, 0, 0),
    # so e_x = 2 sin(0.005) by hand; with kp only, xi_cmd = kp e_x.
    c = _pid(kp=1.0, ki=0.0, kd=0.0)
    cmd = c.step(0.0, np.zeros(6), [0, 0, 0.01, 0, 0, 0], DT)
    assert cmd[0] == pytest.approx(2 * math.sin(0.005), rel=1e-12)
    assert cmd[1] == pytest.approx(0.0, abs=1e-15) and cmd[2] == pytest.approx(0.0, abs=1e-15)


def test_pid_two_steps_hand_values():
    # e = 2 sin(0.005); step 1: I = e dt, u = kp e + ki e dt = 2.005 e
    # step 2: I = 2 e dt, u = 2 e + 0.5 * 2 e * 0.01 = 2.01 e   (kd term 0: ref rate 0, meas rate 0)
    e = 2 * math.sin(0.005)
    c = _pid()
    ref = [0, 0, 0.01, 0, 0, 0]
    u1 = c.step(0.0, np.zeros(6), ref, DT)[0]
    u2 = c.step(DT, np.zeros(6), ref, DT)[0]
    assert u1 == pytest.approx(2.005 * e, rel=1e-12)
    assert u2 == pytest.approx(2.01 * e, rel=1e-12)
    assert c.state[0] == pytest.approx(2 * e * DT, rel=1e-12)


def test_pid_rate_feedback_and_signs():
    # meas rates (p, q, r) = (0.1, 0.2, 0.3) rad/s, no angle error: u = -kd * rate per loop
    # then the command signs: xi = +u_x, zeta = -u_y, zeta_diff = -u_z (fcs docstring)
    c = _pid(kp=0.0, ki=0.0, kd=0.3)
    cmd = c.step(0.0, [0, 0, 0, 0.1, 0.2, 0.3], np.zeros(6), DT)
    assert cmd == pytest.approx([-0.03, +0.06, +0.09], rel=1e-12)


def test_pid_derivative_filter_first_order():
    # tf = 0.1 s: D_k = a D_{k-1} + (1 - a) de, a = exp(-dt/tf), initialised to de at the first call
    c = _pid(kp=0.0, ki=0.0, kd=1.0, tf=0.1, u_max=10.0)
    meas0 = [0, 0, 0, 0.0, 0, 0]
    c.step(0.0, meas0, np.zeros(6), DT)
    u = c.step(DT, [0, 0, 0, 0.5, 0, 0], np.zeros(6), DT)[0]
    a = math.exp(-DT / 0.1)
    assert u == pytest.approx((1 - a) * -0.5, rel=1e-12)


def test_pid_anti_windup_keeps_integrator_bounded_at_the_limit():
    c = _pid(kp=2.0, ki=1.0, kd=0.0, u_max=0.14)
    ref = [0, 0, 0.5, 0, 0, 0]  # e ~ 0.5 rad, kp e = 1 rad >> 0.14: saturated
    for k in range(1000):
        u = c.step(k * DT, np.zeros(6), ref, DT)
        assert abs(u[0]) <= 0.14 + 1e-15
    assert c.state[0] == 0.0  # clamped: never integrated while pushing into the limit
    # an error of the other sign integrates again
    c.step(10.0, np.zeros(6), [0, 0, -0.001, 0, 0, 0], DT)
    assert c.state[0] == pytest.approx(-2 * math.sin(0.0005) * DT, rel=1e-9)


def test_uir_first_step_hand_values():
    # k0 = 1, k1 = 2, k = 0.14, mu = 0.5; e = 2 sin(0.005), de = 0, sigma = 0:
    # s = k1 e = 2e; u = k s/mu = 0.56 e; sigma_1 = dt * mu * (s/mu) = dt * 2e
    e = 2 * math.sin(0.005)
    c = UIRController(GainSchedule.constant([(1.0, 2.0, 0.14, 0.5)] * 3, "uir"), 0.14)
    u = c.step(0.0, np.zeros(6), [0, 0, 0.01, 0, 0, 0], DT)[0]
    assert u == pytest.approx(0.56 * e, rel=1e-12)
    assert c.state[0] == pytest.approx(DT * 2 * e, rel=1e-12)


def test_uir_saturates_outside_the_boundary_layer_and_sigma_stays_bounded():
    # |s| >> mu: u = k sign(s); dsigma/dt = -k0 sigma + mu -> sigma -> mu/k0 (conditional integrator)
    c = UIRController(GainSchedule.constant([(2.0, 2.0, 0.14, 0.05)] * 3, "uir"), 0.14)
    for k in range(2000):
        u = c.step(k * DT, np.zeros(6), [0, 0, 0.3, 0, 0, 0], DT)
        assert u[0] == pytest.approx(0.14)
    assert c.state[0] == pytest.approx(0.05 / 2.0, rel=1e-6)


def test_uir_inside_boundary_layer_equals_linear_equivalent():
    # inside |s| < mu the UIR is linear: u = (k/mu)(k0 sigma + k1 e + de), sigma' = k1 e + de.
    k0, k1, k, mu = 0.8, 2.5, 0.14, 5.0
    c = UIRController(GainSchedule.constant([(k0, k1, k, mu)] * 3, "uir"), 0.14)
    rng = np.random.default_rng(0)
    sig = 0.0
    for n in range(500):
        phi = 1e-3 * math.sin(0.05 * n)
        rate = 1e-3 * rng.standard_normal()
        u = c.step(n * DT, [0, 0, 0, rate, 0, 0], [0, 0, phi, 0, 0, 0], DT)[0]
        e = 2 * math.sin(phi / 2)
        s = k0 * sig + k1 * e - rate
        assert abs(s) < mu
        assert u == pytest.approx(k / mu * s, rel=1e-9, abs=1e-15)
        sig += DT * (k1 * e - rate)


def test_uir_boundary_layer_law_is_the_pid_of_uir_from_pid():
    # continuous time, e(0) = 0: sigma = k1 int(e) + e, so u = (k/mu)[(k0+k1) e + k0 k1 int e + de]
    kp, ki, kd = 3.0, 1.2, 0.9
    k0, k1, k, mu = uir_from_pid(kp, ki, kd, 0.14)
    assert k / mu == pytest.approx(kd) and k0 + k1 == pytest.approx(kp / kd) and k0 * k1 == pytest.approx(ki / kd)
    with pytest.raises(ConfigError, match="kp\\^2 must be >= 4 ki kd"):
        uir_from_pid(1.0, 10.0, 1.0, 0.14)


def test_schedule_interpolates_in_time_and_holds_ends():
    g = np.zeros((3, 4, 2))
    g[:, 0, :] = [[1.0, 3.0]] * 3
    s = GainSchedule(np.array([10.0, 20.0]), g)
    c = PIDController(s, 10.0)
    # kp(15 s) = 2 by linear interpolation; kp(0) = 1 and kp(30) = 3 (held)
    for t, kp in ((15.0, 2.0), (0.0, 1.0), (30.0, 3.0)):
        c.reset()
        assert c.step(t, np.zeros(6), [0, 0, 0.01, 0, 0, 0], DT)[0] == pytest.approx(kp * 2 * math.sin(0.005))


def test_gains_roundtrip(tmp_path):
    from launchctl.flight.guidance import default_gains

    for law in ("pid", "uir"):
        s = default_gains(law=law)
        p = tmp_path / f"{law}.json"
        save_gains(s, p)
        s2 = load_gains(p)
        assert s2.law == law and np.array_equal(s2.t_s, s.t_s) and np.array_equal(s2.gains, s.gains)


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(law="lqr"), "gains.law must be one of 'pid', 'uir', got 'lqr'"),
    (lambda d: d["loops"]["x"].update(kp=[-1.0] * len(d["t_s"])), "gains.x.kp must be >= 0"),
    (lambda d: d.update(t_s=d["t_s"][::-1]), "strictly increasing in time"),
    (lambda d: d["loops"].pop("y"), "gains.loops.y is missing"),
    (lambda d: d["loops"]["z"].pop("kd"), "gains.z.kd is missing"),
    (lambda d: d["loops"]["x"].update(kp=[1.0]), "must be a list of"),
    (lambda d: d["loops"]["x"].update(kq=[1.0]), "not a known pid gain"),
    (lambda d: d.update(units={"kp": "deg/deg", "ki": "x", "kd": "y", "tf": "ms"}), "gains.units must be"),
    (lambda d: d.update(kind="other"), "kind must be"),
    (lambda d: d["loops"]["x"]["kp"].__setitem__(0, "big"), "must be a number"),
])
def test_bad_gains_files(tmp_path, mutate, match):
    import json

    from launchctl.flight.guidance import default_gains

    p = tmp_path / "g.json"
    save_gains(default_gains(law="pid", n=3), p)
    d = json.loads(p.read_text())
    mutate(d)
    with pytest.raises(ConfigError, match=match):
        gains_from_dict(d)


def test_bad_controller_inputs():
    with pytest.raises(ConfigError, match="controller must be one of 'pid', 'uir', got 'lqr'"):
        make_controller("lqr", GainSchedule.constant([(1, 1, 1, 0)] * 3), 0.14)
    with pytest.raises(ConfigError, match="must be > 0"):
        GainSchedule.constant([(1, 1, 0, 1)] * 3, "uir")
    with pytest.raises(ConfigError, match=">= 0"):
        GainSchedule.constant([(-1, 1, 1, 0)] * 3)
    with pytest.raises(ConfigError, match="u_max_rad must be > 0"):
        PIDController(GainSchedule.constant([(1, 1, 1, 0)] * 3), -0.1)
    with pytest.raises(ConfigError, match="needs a 'uir' gain schedule"):
        UIRController(GainSchedule.constant([(1, 1, 1, 0)] * 3), 0.14)
