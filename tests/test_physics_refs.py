"""The simulator against independent references: hand-computed mass properties, the
torque-free axisymmetric rigid body, the rocket equation, the paper's reported
behaviour (model-notes "What the paper reports"), and RK4 step-halving convergence.

Every asserted number has its source in a comment. Measured values (for the record,
launchctl as of this test's writing, default step 0.01 s) are marked "measured".
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from launchctl.core import model as M
from launchctl.core.atmosphere import gravity
from launchctl.core.frames import dcm_eb_from_quat, quat_multiply
from launchctl.core.model import mass_properties
from launchctl.errors import ConfigError
from launchctl.flight.sim import initial_state, simulate
from launchctl.vehicle.config import load_vehicle, replace
from launchctl.vehicle.packing import aero_spline, pack_params

# Paper Table 1 (model-notes "Vehicle data"), the independent inputs of the hand values.
M_S = 39812.0          # kg, structure
M_O0 = 92738.0         # kg, oxidizer
M_F0 = 35262.0         # kg, fuel
MDOT = 533.33          # kg/s
L_REF = 41.0           # m
D_REF = 3.0            # m
T_SL = 1922e3          # N
T_VAC = 2085e3         # N
T_BURN = (M_O0 + M_F0) / MDOT  # 240.0015 s (model-notes: "empty together at t = 240.0 s")


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def params(vehicle):
    return pack_params(vehicle)


# ===================================================================== mass properties
# model-notes "Mass properties", hand table: t -> (m kg, z_CG m from base, J_zz, J_s kg m^2)
HAND_TABLE = {
    0.0: (167812.0, 17.656, 188.8e3, 13.61e6),
    120.0: (103812.0, 16.915, 116.8e3, 10.62e6),
    240.0: (39812.0, 24.73, 44.8e3, 5.58e6),
}


@pytest.mark.parametrize("t", sorted(HAND_TABLE))
def test_mass_properties_hand_table(params, t):
    m, zcg, js, jzz, _, _ = mass_properties(t, params)
    m_ref, z_ref, jzz_ref, js_ref = HAND_TABLE[t]
    # 0.1 %: the hand table is printed to 4-5 significant figures
    assert m == pytest.approx(m_ref, rel=1e-3)
    assert zcg == pytest.approx(z_ref, rel=1e-3)
    assert jzz == pytest.approx(jzz_ref, rel=1e-3)
    assert js == pytest.approx(js_ref, rel=1e-3)


def test_mass_properties_hand_values_exact(params):
    # Hand: at t = 0, J_zz = m D^2 / 8 = 167812 * 9 / 8 = 188788.5 kg m^2 (Eq. 25), and
    # z_CG = (24.73*39812 + 7.45*35262 + 18.5*92738) / 167812 = 17.65610 m.
    m, zcg, js, jzz, mf, mo = mass_properties(0.0, params)
    assert m == 167812.0 and mf == M_F0 and mo == M_O0
    assert jzz == pytest.approx(188788.5, rel=1e-14)
    assert zcg == pytest.approx((24.73 * M_S + 7.45 * M_F0 + 18.5 * M_O0) / 167812.0, rel=1e-14)
    # Hand: after burnout only the structure remains, a rod of L_ref about its own CG
    # (d_s = 0): J_s = m_s L^2 / 12 = 39812 * 1681 / 12 = 5,577,031.67 kg m^2.
    m, zcg, js, jzz, mf, mo = mass_properties(300.0, params)
    assert (m, mf, mo) == (M_S, 0.0, 0.0)
    assert zcg == pytest.approx(24.73, rel=1e-14)
    assert js == pytest.approx(M_S * L_REF**2 / 12.0, rel=1e-14)
    assert jzz == pytest.approx(M_S * D_REF**2 / 8.0, rel=1e-14)


def test_mass_and_jzz_linear_js_and_cg_not(params):
    # Paper (Sec. 4, Fig. 4): "mass and moment of inertia about oz diminish linearly...
    # moment of inertia about ox and oy axes cannot be linear... the same is obviously
    # true for the instantaneous CG position."
    t = np.linspace(0.0, 239.0, 12)
    props = np.array([mass_properties(ti, params) for ti in t])
    m, zcg, js, jzz = props[:, 0], props[:, 1], props[:, 2], props[:, 3]
    # slopes from Table 1: dm/dt = -533.33 kg/s, dJ_zz/dt = -533.33 * 3^2 / 8 kg m^2/s
    assert np.allclose(np.diff(m) / np.diff(t), -MDOT, rtol=1e-9)
    assert np.allclose(np.diff(jzz) / np.diff(t), -MDOT * D_REF**2 / 8.0, rtol=1e-9)
    # J_s and z_CG: the midpoint value is far (> 1 %) from the chord of the end values.
    for y in (js, zcg):
        ym = np.interp(119.5, t, y)
        chord = 0.5 * (y[0] + y[-1])
        assert abs(ym - chord) > 0.01 * abs(chord)
    # model-notes: "the CG first moves aft, then forward"
    assert zcg[1] < zcg[0] and zcg[-1] > zcg[0]
    # after burnout nothing changes any more
    assert mass_properties(241.0, params)[:4] == mass_properties(400.0, params)[:4]


# ======================================================= torque-free axisymmetric body
W0 = np.array([0.2, -0.1, 0.8])  # rad/s, |W0| = 0.83 rad/s: below the 10 rad/s tumbling stop


@pytest.fixture(scope="module")
def torque_free(vehicle):
    # Above 85 km the density is 0 (model-notes), after burnout the thrust is 0 and the
    # mass properties are constant; gravity acts at the CG: no external moment at all.
    x0 = initial_state(euler0_rad=(0.3, 0.2, -0.4), omega0_B_rad_s=W0,
                       r0_E_m=(0.0, 0.0, 200e3), v0_E_mps=(0.0, 0.0, 1000.0))
    r = simulate(vehicle, x0=x0, t0=300.0, until=400.0)
    assert r.status == "done" and r.t[0] == 300.0 and r.t[-1] == pytest.approx(400.0)
    assert r.x[:, 2].min() > 85e3 and np.all(r["density_kgpm3"] == 0.0) and np.all(r["thrust_N"] == 0.0)
    return r


def test_torque_free_angular_momentum_conserved(torque_free):
    r = torque_free
    js, jzz = M_S * L_REF**2 / 12.0, M_S * D_REF**2 / 8.0  # hand values after burnout
    assert r["J_s_kgm2"] == pytest.approx(js, rel=1e-12)
    assert r["J_zz_kgm2"] == pytest.approx(jzz, rel=1e-12)
    J = np.diag([js, js, jzz])
    h_e = np.array([dcm_eb_from_quat(q) @ (J @ w) for q, w in zip(r.x[:, 6:10], r.x[:, 10:13], strict=True)])
    drift = np.max(np.linalg.norm(h_e - h_e[0], axis=1)) / np.linalg.norm(h_e[0])
    assert drift < 1e-9  # measured 2.7e-10 over 100 s (10,000 RK4 steps)
    hz = jzz * r.x[:, 12]
    assert np.max(np.abs(hz - hz[0])) <= 1e-9 * abs(hz[0])  # measured 0 (M_z = 0 exactly)


def test_torque_free_quaternion_stays_unit(torque_free):
    qn = np.linalg.norm(torque_free.x[:, 6:10], axis=1)
    assert np.max(np.abs(qn - 1.0)) < 1e-12  # measured 2.2e-16 (renormalised every step)


def test_torque_free_body_nutation(torque_free):
    # Eq. 6 with M = 0 and J = diag(J_s, J_s, J_zz):
    #   dwx/dt = -wy wz (J_zz - J_s) / J_s = -lam wy,   dwy/dt = -wx wz (J_s - J_zz) / J_s = +lam wx,
    # with lam = (J_zz - J_s) / J_s * wz (constant, since dwz/dt = 0). Hence
    # wx + i wy = (wx0 + i wy0) exp(i lam t):
    #   wx(t) = wx0 cos(lam t) - wy0 sin(lam t),   wy(t) = wy0 cos(lam t) + wx0 sin(lam t).
    # Here J_zz << J_s, so lam ~ -0.7936 rad/s: the transverse rate turns clockwise about +z.
    r = torque_free
    js, jzz = M_S * L_REF**2 / 12.0, M_S * D_REF**2 / 8.0
    lam = (jzz - js) / js * W0[2]
    assert lam == pytest.approx(-0.79357525, rel=1e-7)
    tau = r.t - r.t[0]
    wx = W0[0] * np.cos(lam * tau) - W0[1] * np.sin(lam * tau)
    wy = W0[1] * np.cos(lam * tau) + W0[0] * np.sin(lam * tau)
    assert np.max(np.abs(r.x[:, 10] - wx)) < 1e-6  # measured 5.7e-10 rad/s
    assert np.max(np.abs(r.x[:, 11] - wy)) < 1e-6  # measured 5.8e-10 rad/s
    assert np.all(r.x[:, 12] == W0[2])
    # the transverse rate keeps its magnitude sqrt(0.2^2 + 0.1^2)
    assert np.allclose(np.hypot(r.x[:, 10], r.x[:, 11]), math.hypot(0.2, 0.1), atol=1e-9)


# ========================================================== rocket equation in vacuum
@pytest.fixture(scope="module")
def vacuum_burn(vehicle):
    # From rest at 150 km, vertical: density 0 above 85 km, so thrust = T_vac, no aero.
    x0 = initial_state(r0_E_m=(0.0, 0.0, 150e3))
    r = simulate(vehicle, x0=x0, t0=0.0, until="burnout", disturbances="none", output_rate_hz=100)
    assert r.status == "done"
    assert r.t[-1] == pytest.approx(T_BURN, abs=1e-9)
    assert np.all(r["density_kgpm3"] == 0.0)
    assert np.all(r["thrust_N"][:-1] == T_VAC)
    return r


def _rocket_equation(r):
    """(ideal delta-v, gravity loss) for the vacuum burn, from Table 1 and Eq. 29."""
    v_e = T_VAC / MDOT                           # 3909.40 m/s
    dv = v_e * math.log((M_S + M_O0 + M_F0) / M_S)  # Tsiolkovsky, m_f = m_s: 5624.36 m/s
    g = np.array([gravity(z, 9.80665, 6378137.0) for z in r.x[:, 2]])  # Eq. 29 on the flown z(t)
    return dv, float(np.trapezoid(g, r.t))       # gravity loss, measured 2203.68 m/s


def test_vacuum_burn_matches_rocket_equation(vacuum_burn):
    r = vacuum_burn
    dv, g_loss = _rocket_equation(r)
    assert dv == pytest.approx(5624.3589, abs=1e-3)
    vz = r.x[-1, 5]
    # Tolerance 1e-5 * dv = 0.056 m/s. Error budget:
    # * trapezoid on g(z(t)) at h = 0.01 s: |E| <= T h^2 / 12 max|d2g/dt2|, with
    #   d2g/dt2 = g'(z) a + g''(z) v^2 <= 2.9e-6 * 44 + 1.4e-12 * 3421^2 = 1.4e-4 m/s^4,
    #   so |E| <= 240 * 1e-4 / 12 * 1.4e-4 = 3e-8 m/s (5e-12 relative);
    # * RK4 on the smooth powered phase: O(h^4), below 1e-8 m/s;
    # * the step split at burnout keeps the thrust on through every stage of the
    #   sub-step that ends at t_b (a bug found by this test, fixed: it used to lose
    #   h_b / 6 * T_vac / m_s = 0.0131 m/s).
    err = vz - (dv - g_loss)
    print(f"rocket equation error {err:.3e} m/s ({err / dv:.2e} relative)")
    assert abs(err) < 1e-6 * dv
    # straight up: no horizontal motion
    assert np.max(np.abs(r.x[:, [0, 1, 3, 4]])) == 0.0


def test_paper_exhaust_velocity_is_documented(vehicle):
    # The paper (Sec. 4) quotes Tsiolkovsky with V_e = 3757 m/s. From Table 1:
    # T_vac / mdot = 3909.40 m/s and T_SL / mdot = 3603.77 m/s; their mean is 3756.6 m/s,
    # so the paper's 3757 m/s is (very likely) the average of the SL and vacuum values.
    # Documented only; our vacuum burn uses T_vac / mdot.
    ve_vac = vehicle.engine.thrust_vac_N / vehicle.mass.propellant_flow_kgps
    ve_sl = vehicle.engine.thrust_sl_N / vehicle.mass.propellant_flow_kgps
    assert ve_vac == pytest.approx(3909.40, abs=0.01)
    assert ve_sl == pytest.approx(3603.77, abs=0.01)
    assert 0.5 * (ve_vac + ve_sl) == pytest.approx(3757.0, abs=1.0)


def test_burnout_step_keeps_the_thrust(vacuum_burn):
    dv, g_loss = _rocket_equation(vacuum_burn)
    # with the thrust kept on up to t_b, the error budget above is < 1e-7 m/s;
    # 1e-7 relative (5.6e-4 m/s) is far above it and far below the 0.0131 m/s defect.
    assert abs(vacuum_burn.x[-1, 5] - (dv - g_loss)) < 1e-7 * dv


# ================================================ paper scenario 1: vertical, no disturbance
@pytest.fixture(scope="module")
def vertical(vehicle):
    r = simulate(vehicle, until="apogee", disturbances="none")
    assert r.status == "done"
    return r


def test_vertical_stays_vertical(vertical):
    assert np.max(np.abs(vertical.x[:, 0])) < 1e-3  # measured 0.0 m
    assert np.max(np.abs(vertical.x[:, 1])) < 1e-3  # measured 0.0 m


def test_vertical_burnout_and_apogee(vertical):
    ev = vertical.events
    # model-notes / paper: "engine shutdown at t = 240 s when the propellant is over"
    assert ev["burnout_time_s"] == pytest.approx(240.0, abs=0.1)  # measured 240.0015 s
    # paper Fig. 3: "an altitude of about 800 km was reached"
    assert ev["apogee_m"] == pytest.approx(800e3, abs=40e3)  # measured 813.96 km at 628.7 s
    # the recorded trajectory peaks where the event says
    assert vertical.x[:, 2].max() == pytest.approx(ev["apogee_m"], rel=1e-6)


def test_vertical_drag_rise_through_mach_one(vertical, vehicle):
    r = vertical
    mach, cd, drag, t = r["mach"], r["CD"], r["drag_N"], r.t
    # Table (and model-notes "C_D0 about 0.3 subsonic, peak about 0.7-0.8 near Ma 1.1-1.2"):
    tab = vehicle.aero.table
    cd_05 = np.interp(0.5, tab.mach, tab.cd0)  # 0.3025
    assert np.all(tab.cd0[(tab.mach >= 1.1) & (tab.mach <= 1.2)] >= 2.0 * cd_05)
    # Flown signal (alpha = 0, so CD = C_D0(Ma) of the spline):
    up = t < 200.0
    sub = up & (np.abs(mach - 0.5) < 0.02)
    trans = up & (mach >= 1.1) & (mach <= 1.2)
    assert sub.any() and trans.any()
    assert cd[trans].min() >= 2.0 * cd[sub].max()  # measured ~0.74-0.76 vs ~0.30
    # Drag history: its maximum over the powered flight is a local maximum (10 % above the
    # drag 15 s earlier and later) and sits in the transonic region 0.9 <= Ma <= 1.5.
    pw = t < 240.0
    i = int(np.argmax(np.where(pw, drag, -np.inf)))
    assert 0.9 <= mach[i] <= 1.5  # measured Ma 1.097 at t = 87.6 s
    j0, j1 = np.searchsorted(t, t[i] - 15.0), np.searchsorted(t, t[i] + 15.0)
    assert drag[i] > 1.1 * drag[j0] and drag[i] > 1.1 * drag[j1]


# ==================================================== paper scenario 3: Phi0 = 1 deg
def test_phi_one_degree_diverges_in_the_tilt_plane(vehicle):
    r = simulate(vehicle, euler0_rad=(0.0, 0.0, math.radians(1.0)), until="burnout", disturbances="none")
    # Paper: "since CoP position is ahead of CG position, a divergent behavior is expected".
    # The run ends by ground impact before burnout (measured: status "impact" near 86.5 s);
    # ground impact counts as the end of the run.
    assert r.status in ("impact", "done")
    alpha = r["alpha_rad"]
    assert alpha.max() > math.radians(30.0)  # measured: 30 deg first exceeded at t = 47.5 s
    i30 = int(np.argmax(alpha > math.radians(30.0)))
    assert r.t[i30] < r.t_final_s
    # Paper: "no motion in OX": Phi tilts about X, so the motion stays in the Y-Z plane.
    assert np.max(np.abs(r.x[:, 0])) < 1e-3  # measured 0.0 m
    assert np.max(np.abs(r.x[:, 3])) < 1e-3
    assert np.max(np.abs(r.euler[:, :2])) < 1e-9  # psi = theta = 0 throughout


# ============================================ paper scenario 4: vertical with disturbances
def test_vertical_with_disturbances_is_unstable(vehicle):
    r = simulate(vehicle, until="burnout", disturbances="all", seed=20240611)
    # Paper: "unstable even from vertical". Measured: ground impact before burnout.
    assert r.status in ("impact", "done", "tumbling")
    assert r["alpha_rad"].max() > math.radians(10.0)


def test_same_seed_same_run_bit_for_bit(vehicle):
    a = simulate(vehicle, until=80.0, disturbances="all", seed=7)
    b = simulate(vehicle, until=80.0, disturbances="all", seed=7)
    c = simulate(vehicle, until=80.0, disturbances="all", seed=8)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.aux, b.aux)
    assert a.x.tobytes() == b.x.tobytes() and a.aux.tobytes() == b.aux.tobytes()
    assert a.status == b.status and a.t_final_s == b.t_final_s
    n = min(len(a.t), len(c.t))
    assert not np.array_equal(a.x[:n], c.x[:n])


# ==================================================== RK4 step-halving convergence
T_CONV = 50.0
# Phi0 = 0.2 deg, no disturbances, no control. By t = 50 s the unstable vehicle has turned
# phi from 0.2 deg to 23.3 deg (alpha 28 deg): a non-trivial attitude motion.
# Not 60 s: at t = 56.79 s the tumbling vehicle passes alpha = 180 deg; the lift there
# used to jump (fixed: Eq. 11a now uses pi - alpha beyond 90 deg, see
# test_aero_force_continuous_through_alpha_180), and the window was kept at 50 s.


@pytest.fixture(scope="module")
def convergence_runs(vehicle):
    # simulate checks that the output, flight-computer and noise periods are whole numbers
    # of steps (even with the disturbances off), so the 100 Hz noise rate of the vehicle
    # must be lowered to 10 Hz for h = 0.02 s (5 steps), 0.01 s (10) and 0.005 s (20).
    v10 = replace(vehicle, disturbances=replace(vehicle.disturbances, sample_rate_hz=10.0))
    runs = {h: simulate(v10, euler0_rad=(0.0, 0.0, math.radians(0.2)), until=T_CONV, step_s=h,
                        output_rate_hz=10, controller_rate_hz=10, disturbances="none")
            for h in (0.02, 0.01, 0.005)}
    for r in runs.values():
        assert r.status == "done" and r.t_final_s == pytest.approx(T_CONV)
    return runs


def test_rates_must_be_whole_steps(vehicle):
    with pytest.raises(ConfigError, match=r"disturbances\.sample_rate_hz"):
        simulate(vehicle, until=1.0, step_s=0.02, output_rate_hz=10, controller_rate_hz=10)
    with pytest.raises(ConfigError, match=r"output_rate_hz"):
        simulate(vehicle, until=1.0, step_s=0.02)


def _attitude_error(q1, q2):
    """Rotation angle between two unit quaternions, rad (2 asin |vec(q1* (x) q2)|)."""
    d = quat_multiply(np.array([q1[0], -q1[1], -q1[2], -q1[3]]), q2)
    return 2.0 * math.asin(min(1.0, float(np.linalg.norm(d[1:]))))


def test_rk4_fourth_order(convergence_runs):
    runs = convergence_runs
    ref = runs[0.005].x[-1]
    assert abs(math.degrees(runs[0.005].euler[-1, 2])) > 10.0  # phi moved 0.2 -> 23.3 deg
    assert runs[0.005]["alpha_rad"].max() < math.radians(170.0)  # clear of alpha = 180 deg
    e_pos = {h: float(np.linalg.norm(runs[h].x[-1, :3] - ref[:3])) for h in (0.02, 0.01)}
    e_att = {h: _attitude_error(runs[h].x[-1, 6:10], ref[6:10]) for h in (0.02, 0.01)}
    e_rate = {h: float(np.linalg.norm(runs[h].x[-1, 10:13] - ref[10:13])) for h in (0.02, 0.01)}
    # 4th order: e(2h)/e(h) -> 2^4 = 16 (the reference at h/2 has 1/16 of e(h), which
    # moves the ratio by a few percent only): accept 10..24.
    # measured ratios: position 15.9, attitude 15.0, body rate 15.2
    for e in (e_pos, e_att, e_rate):
        assert 10.0 < e[0.02] / e[0.01] < 24.0
    # measured at h = 0.01 s: 2.1e-10 m, 8.3e-13 rad (round-off floor ~1e-11 m, ~1e-14 rad);
    # tolerances with a 50-100x margin, still 1e5 below the brief's 1e-3 m / 1e-6 rad.
    assert e_pos[0.01] < 1e-8
    assert e_att[0.01] < 1e-10


# ============================================= aero force continuity (alpha -> 0, 180 deg)
def _aero_accel(vehicle, v_e):
    """Earth-frame acceleration + g from eom at 3 km, body axis = earth Z, after burnout."""
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False)
    breaks, coefs = aero_spline(vehicle)
    x = np.zeros(M.N_STATE)
    x[2] = 3000.0
    x[3:6] = v_e
    x[6] = 1.0  # identity quaternion
    xd = np.empty(M.N_STATE)
    aux = np.empty(M.N_AUX)
    M.eom(300.0, x, np.zeros(M.N_INPUT), p, breaks, coefs, np.zeros(M.N_NOISE), xd, aux)
    return xd[3:6] + np.array([0.0, 0.0, aux[M.A_GRAVITY_MPS2]]), xd[10:13], aux


@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-9])
def test_aero_force_continuous_through_alpha_zero(vehicle, eps):
    # model-notes: at alpha = 0 the lift is zero, not NaN; the force is continuous there.
    ap, wp, _ = _aero_accel(vehicle, np.array([0.0, eps * 100.0, 100.0]))
    am, wm, _ = _aero_accel(vehicle, np.array([0.0, -eps * 100.0, 100.0]))
    a0, w0, aux0 = _aero_accel(vehicle, np.array([0.0, 0.0, 100.0]))
    assert aux0[M.A_ALPHA_RAD] == 0.0 and aux0[M.A_LIFT_N] == 0.0
    assert np.all(np.isfinite(a0)) and np.all(np.isfinite(w0))
    # the lift is linear in alpha ~ eps: the jump between +eps and -eps is O(eps)
    assert np.max(np.abs(ap - am)) < 50.0 * eps
    assert np.max(np.abs(wp - wm)) < 50.0 * eps


def test_aero_force_continuous_through_alpha_180(vehicle):
    eps = 1e-7
    ap, wp, auxp = _aero_accel(vehicle, np.array([0.0, eps * 100.0, -100.0]))
    am, wm, _ = _aero_accel(vehicle, np.array([0.0, -eps * 100.0, -100.0]))
    assert auxp[M.A_ALPHA_RAD] == pytest.approx(math.pi, abs=1e-6)
    assert np.max(np.abs(ap - am)) < 1e-3


def test_eom_is_its_small_models_in_the_documented_order():
    """``eom`` (issue 16: small compiled models, one implementation of each) against the
    same derivative assembled here from the models it calls, in the order of
    ``launchctl.core.model``'s docstring: bit for bit, at random states, inputs and noise."""
    from launchctl.core import model as M
    from launchctl.core.atmosphere import gravity, us76
    from launchctl.core.frames import dcm_eb_elements, dcm_eb_from_quat

    veh = load_vehicle()
    p = pack_params(veh)
    br, co = aero_spline(veh)
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = np.zeros(16)
        x[0:3] = (rng.normal() * 100, rng.normal() * 100, abs(rng.normal()) * 30000)
        x[3:6] = rng.normal(size=3) * 400
        q = rng.normal(size=4)
        x[6:10] = q / np.linalg.norm(q)
        x[10:13] = rng.normal(size=3) * 0.1
        x[13:16] = rng.normal(size=3) * 0.05
        u = rng.normal(size=9) * [0.05, 0.05, 0.01, 10, 10, 10, 1e4, 1e4, 1e4]
        noise = rng.normal(size=M.N_NOISE)
        t = float(rng.uniform(0, 150))
        xd = np.empty(16)
        aux = np.empty(M.N_AUX)
        M.eom(t, x, u, p, br, co, noise, xd, aux)
        # 1. atmosphere, 2. mass, attitude, 3. propulsion, 4. wind and aerodynamics, 5. accelerations
        _, _, rho, a = us76(x[2])
        g = gravity(x[2], p[M.P_G_SL_MPS2], p[M.P_EARTH_RADIUS_M])
        m, zcg, js, jzz, _, _ = M.mass_properties(t, p)
        qq = M.unit_quaternion(x)
        c = dcm_eb_elements(*qq)
        assert np.array_equal(np.array(c).reshape(3, 3), dcm_eb_from_quat(np.array(qq)))
        prop = M.propulsion(t, rho, zcg, x, noise, p)
        w = M.wind_E(x[2], u, noise, p)
        vb = M.air_velocity_B(x, *w, c)
        vair = math.sqrt(vb[0] ** 2 + vb[1] ** 2 + vb[2] ** 2)
        aero = M.aerodynamics(*vb, vair, vair / a, 0.5 * rho * vair * vair, zcg, noise, p, br, co)
        f = (prop[5] + aero[10], prop[6] + aero[11], prop[7] + aero[12])
        want = np.concatenate((x[3:6], M.translational_accel_E(c, *f, m, g), M.quaternion_rates(*qq, *x[10:13]),
                               M.body_rate_rates(*x[10:13], prop[8] + aero[13] + u[6], prop[9] + aero[14] + u[7],
                                                 prop[10] + aero[15] + u[8], js, jzz),
                               M.servo_rates(x, u, p)))
        assert np.array_equal(xd, want)
        assert aux[M.A_ALPHA_RAD] == aero[0] and aux[M.A_MACH] == vair / a and aux[M.A_THRUST_L_N] == prop[0]
