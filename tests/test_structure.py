"""Slosh and bending in the nonlinear plant (issue 17) against hand-derived models.

References, each derived here independently of ``launchctl.core.model.structure_rates``:

* **Slosh, coupled to the free vehicle.** In a vacuum with a constant thrust ``T`` along
  the body axis and the nozzles held at zero, the planar small-motion equations of the
  rigid part (mass ``m_r``, inertia ``J_r`` about its own CG; lateral position ``X``,
  tilt ``theta``) carrying two pendulums (mass ``m_k``, length ``L_k``, hinge ``r_k``
  above the rigid CG; angle ``phi_k`` from the body axis), with the axial specific force
  ``f = T / m``, are (inertial lateral axis; the rod pulls the hinge with ``m_k f`` along
  itself):

      m_r X''                                  = T theta + sum_k m_k f (phi_k - theta)
      J_r theta''                              = sum_k r_k m_k f phi_k
      X'' + r_k theta'' + L_k (phi_k'' - theta'') = -f (phi_k - theta)

  a linear system ``M q'' = K q`` solved exactly (matrix exponential).
* **Bending.** Mass-normalized modes of frequency ``w_i``, displacement ``phi_i`` and
  slope ``sigma_i`` at the gimbal, with the thrust following the bent mount:
  ``eta_i'' + w_i^2 eta_i = phi_i T sum_j sigma_j eta_j`` (nozzles at zero).
* **Sensing.** The IMU sees the rigid attitude plus ``sigma_imu . eta``: a deflection along
  +x is a rotation about +y, along +y a rotation about -x.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from launchctl.core import model as M
from launchctl.core.beam import uniform_mesh
from launchctl.core.frames import quat_from_euler, quat_rotation_error
from launchctl.core.integrator import measurement_from_state
from launchctl.flight.sim import initial_state, simulate
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params
from launchctl.vehicle.structure import (
    bending_along_flight,
    element_mass_per_length,
    extend_params,
    liquid_columns,
    structural_table,
    structure_line_density,
)

#: Vacuum, constant thrust: no aerodynamic force, ``T_vac = T_SL`` (Eq. 18 then gives a
#: thrust independent of the altitude).
VACUUM = ["adjust.cl_alpha_scale=0", "adjust.cd0_scale=0", "engine.thrust_vac_N=1922000.0"]


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def vacuum():
    return load_vehicle(overrides=VACUUM)


def test_rigid_results_unchanged_when_off(vehicle):
    """Both off: the rigid 16-state run, bit for bit the default; a 36-state run with the
    structural parts switched off by their switches flies the same rigid derivative."""
    r0 = simulate(vehicle, until=30.0)
    r1 = simulate(vehicle, until=30.0, slosh=False, flex=False)
    assert r1.x.shape[1] == M.N_STATE
    np.testing.assert_array_equal(r0.x, r1.x)
    p = pack_params(vehicle)
    q = extend_params(p, vehicle, slosh=False, flex=False)
    x16 = r0.x[-1]
    x36 = np.concatenate([x16, np.zeros(M.N_STATE_EXT - M.N_STATE)])
    br, co = aero_spline(vehicle)
    d16, d36 = np.empty(16), np.empty(36)
    a16, a36 = np.empty(M.N_AUX), np.empty(M.N_AUX)
    u = np.zeros(9)
    nz = np.zeros(M.N_NOISE)
    M.eom(30.0, x16, u, p, br, co, nz, d16, a16)
    M.eom(30.0, x36, u, q, br, co, nz, d36, a36)
    np.testing.assert_array_equal(d16, d36[:16])
    np.testing.assert_array_equal(a16, a36)


def test_switched_on_but_at_rest_is_the_rigid_flight(vehicle):
    """Slosh at rest on the vertical, undisturbed flight: no lateral force ever appears,
    so the trajectory is the rigid one at the same step (the slosh forces vanish at
    ``phi = 0``, the rigid part's rotation has no moment)."""
    h = vehicle.flex.step_s
    r0 = simulate(vehicle, until=60.0, step_s=h)
    r1 = simulate(vehicle, until=60.0, step_s=h, slosh=True, flex=True)
    assert r1.x.shape[1] == M.N_STATE_EXT
    np.testing.assert_allclose(r1.x[:, :16], r0.x, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(r1.x[:, 16:])) == 0.0


def test_mass_distribution_reproduces_the_mass_table(vehicle):
    """The beam's mass per length integrates to the mass table's mass and CG (paper Eqs.
    21-23) at four times, and the structure's line density is positive with its CG."""
    a, b = structure_line_density(vehicle)
    L = vehicle.geometry.length_m
    assert a > 0 and a + b * L > 0
    assert (a * L + b * L * L / 2) == pytest.approx(vehicle.mass.structure_mass_kg, rel=1e-12)
    p = pack_params(vehicle)
    nodes = uniform_mesh(L, 400)
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    for t in (0.0, 60.0, 150.0, 230.0):
        lam = element_mass_per_length(vehicle, nodes, t, (a, b))
        m, zcg, *_ = M.mass_properties(t, p)
        dm = lam * np.diff(nodes)
        assert dm.sum() == pytest.approx(m, rel=1e-9)
        assert (dm * mid).sum() / dm.sum() == pytest.approx(zcg, abs=2e-3)  # midpoint rule, 400 elements


def test_first_bending_mode_at_liftoff(vehicle):
    """The vehicle file's stiffness puts the first mode at 2-4 Hz at lift-off (its
    provenance comment: 3.0 Hz), rising as the propellant burns (lighter beam)."""
    b = bending_along_flight(vehicle, [0.0, 120.0, vehicle.burn_time_s])
    f1 = b["omega_rad_s"][:, 0] / (2 * math.pi)
    assert 2.0 <= f1[0] <= 4.0
    assert f1[0] == pytest.approx(2.99, abs=0.01)
    assert f1[0] < f1[1] < f1[2]
    assert np.all(np.diff(b["omega_rad_s"], axis=1) > 0)


def test_slosh_table_matches_the_liquid(vehicle):
    """Each tank's slosh mass is below its liquid, the deep oxidizer tank's slosh mass is
    constant while it is deep (m_1 ~ rho A R for h >> R), and an empty tank has none."""
    tab = structural_table(vehicle)
    for i in (0, 30, 60):
        cols = liquid_columns(vehicle, float(tab.t_s[i]))
        for k in range(2):
            assert 0 < tab.slosh_mass_kg[i, k] < cols[k][0]
    assert tab.slosh_mass_kg[0, 0] == pytest.approx(tab.slosh_mass_kg[40, 0], rel=1e-3)
    assert np.all(tab.slosh_mass_kg[-1] == 0.0)


def _slosh_hand_model(veh, t, p):
    """``M, K`` of the module docstring's slosh model, q = (X, theta, phi_ox, phi_fu)."""
    m, zcg, js, jzz, *_ = M.mass_properties(t, p)
    tab = structural_table(veh)
    i = int(round(t / (tab.t_s[1] - tab.t_s[0])))
    mk, lk, hk = tab.slosh_mass_kg[i], tab.slosh_length_m[i], tab.slosh_hinge_station_m[i]
    m_r = m - mk.sum()
    z_r = (m * zcg - (mk * (hk - lk)).sum()) / m_r
    j_r = js - m_r * (z_r - zcg) ** 2 - (mk * (hk - lk - zcg) ** 2).sum()
    r = hk - z_r
    T = veh.engine.thrust_sl_N
    f = T / m
    Mm = np.zeros((4, 4))
    K = np.zeros((4, 4))
    Mm[0, 0] = m_r
    K[0, 1] = T - mk.sum() * f
    K[0, 2:] = mk * f
    Mm[1, 1] = j_r
    K[1, 2:] = r * mk * f
    for k in range(2):
        Mm[2 + k, 0] = 1.0
        Mm[2 + k, 1] = r[k] - lk[k]
        Mm[2 + k, 2 + k] = lk[k]
        K[2 + k, 2 + k] = -f
        K[2 + k, 1] = f
    return Mm, K


def test_slosh_coupled_to_the_free_vehicle_against_the_hand_model(vacuum):
    """Frozen mass at lift-off, vacuum, constant thrust, nozzles held, slosh damping
    zero: the fuel pendulum started at 0.01 rad. The plant's pendulum angles and tilt
    follow the hand-derived linear model within 1 % of their peaks over 12 s (about
    seven periods)."""
    veh = load_vehicle(overrides=[*VACUUM, "slosh.damping_ratio=0"])
    p = pack_params(veh, frozen_mass_time_s=0.0)
    Mm, K = _slosh_hand_model(veh, 0.0, p)
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, :4] = np.linalg.solve(Mm, K)
    x0 = np.concatenate([initial_state(), np.zeros(20)])
    x0[M.X_SLOSH + 2] = 0.01  # fuel tank, along body x
    r = simulate(veh, x0=x0, until=12.0, frozen_mass_time_s=0.0, slosh=True, flex=False,
                 step_s=0.0025, output_rate_hz=100.0)
    assert r.success
    q0 = np.zeros(8)
    q0[3] = 0.01
    hand = np.array([expm(A * t) @ q0 for t in r.t])
    theta_plant = 2.0 * r.q_EB[:, 2]  # tilt about body y (small rotation from the identity)
    for name, y, yh in (("fuel", r["slosh_fu_x"], hand[:, 3]), ("oxidizer", r["slosh_ox_x"], hand[:, 2]),
                        ("tilt", theta_plant, hand[:, 1])):
        peak = np.max(np.abs(yh))
        err = np.max(np.abs(y - yh)) / peak
        assert err < 0.01, (name, err, peak)
    w = np.sqrt(-np.linalg.eigvals(np.linalg.solve(Mm, K)).real.clip(None, 0))
    assert np.sort(w)[-1] > math.sqrt(veh.engine.thrust_sl_N / float(M.mass_properties(0.0, p)[0]) / 0.788)


def test_bending_modes_with_the_follower_thrust_against_the_hand_model(vacuum):
    """Frozen mass at 60 s, vacuum, nozzles held, modal damping zero, mode 1 along body x
    started at eta = 1: the three modal coordinates follow ``eta'' = -(W - phi T sigma^T)
    eta`` within 0.5 % of the peak over 3 s; the y-plane and slosh stay at rest."""
    veh = load_vehicle(overrides=[*VACUUM, "flex.damping_ratio=0"])
    t = 60.0
    q = extend_params(pack_params(veh, frozen_mass_time_s=t), veh, slosh=False, flex=True)
    b, w = M.ext_row(t, q)
    om = np.array([M.ext_at(q, b, w, M.E_MODE_OMEGA + j) for j in range(3)])
    phg = np.array([M.ext_at(q, b, w, M.E_MODE_PHI_G + j) for j in range(3)])
    sg = np.array([M.ext_at(q, b, w, M.E_MODE_SIG_G + j) for j in range(3)])
    T = veh.engine.thrust_sl_N
    Kf = -np.diag(om ** 2) + T * np.outer(phg, sg)
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = Kf
    x0 = np.concatenate([initial_state(), np.zeros(20)])
    x0[M.X_FLEX] = 1.0
    r = simulate(veh, x0=x0, t0=t, until=t + 3.0, frozen_mass_time_s=t, slosh=False, flex=True,
                 step_s=0.0005, output_rate_hz=1000.0)
    assert r.success
    q0 = np.zeros(6)
    q0[0] = 1.0
    hand = np.array([expm(A * (tt - t)) @ q0 for tt in r.t])
    for j in range(3):
        err = np.max(np.abs(r[f"eta_x{j + 1}"] - hand[:, j]))
        assert err < 5e-3 * np.max(np.abs(hand[:, 0])), (j, err)
    assert np.max(np.abs(r.x[:, M.X_FLEX + 3:M.X_FLEX + 6])) < 1e-6


def test_imu_sees_the_mode_slope(vehicle):
    """measurement_from_state: eta along x tilts the sensed attitude about +y by
    ``sigma_imu eta``; eta along y about -x; the rates the same with eta'."""
    t = 50.0
    q = extend_params(pack_params(vehicle), vehicle, slosh=False, flex=True)
    b, w = M.ext_row(t, q)
    s1 = M.ext_at(q, b, w, M.E_MODE_SIG_IMU)
    x = np.concatenate([initial_state(), np.zeros(20)])
    rigid = np.empty(6)
    measurement_from_state(t, x, q, rigid)
    for idx, axis, sign in ((M.X_FLEX, 1, +1.0), (M.X_FLEX + 3, 0, -1.0)):
        xx = x.copy()
        xx[idx] = 1e-3
        xx[idx + 6] = 2e-3  # its rate
        meas = np.empty(6)
        measurement_from_state(t, xx, q, meas)
        err = quat_rotation_error(quat_from_euler(*rigid[:3]), quat_from_euler(*meas[:3]))
        expect = np.zeros(3)
        expect[axis] = sign * s1 * 1e-3
        np.testing.assert_allclose(err, expect, atol=1e-12)
        assert meas[3 + axis] - rigid[3 + axis] == pytest.approx(sign * s1 * 2e-3, abs=1e-15)


def test_bad_structure_input_is_named():
    from launchctl.errors import ConfigError

    for sets, msg in ((["flex.n_modes=4"], "flex.n_modes must be in"),
                      (["flex.stiffness_EI_Nm2=[1e9, -1]"], r"flex.stiffness_EI_Nm2\[1\] must be > 0"),
                      (["flex.stiffness_station_m=[0, 20]"], "must run from 0 to geometry.length_m"),
                      (["flex.stiffness_station_m=[0, 30, 20, 41]", "flex.stiffness_EI_Nm2=[1,1,1,1]"],
                       "strictly increasing"),
                      (["flex.imu_station_m=50"], "flex.imu_station_m must be <="),
                      (["flex.step_s=0.003", "flex.enabled=true"], "flex.step_s must divide"),
                      (["flex.enabled=1"], "flex.enabled must be true or false"),
                      (["slosh.tank_radius_m=2"], "slosh.tank_radius_m must be <="),
                      (["mass.structure_cg_m=5"], None)):
        if msg is None:
            veh = load_vehicle(overrides=sets)
            with pytest.raises(ConfigError, match="middle third"):
                structure_line_density(veh)
            continue
        with pytest.raises(ConfigError, match=msg):
            load_vehicle(overrides=sets)


def test_config_hash_ignores_switched_off_sections():
    """A rigid vehicle keeps the hash its files were made with; switching a part on
    changes it (the shipped gains and program name the rigid vehicle's hash)."""
    base = load_vehicle()
    assert load_vehicle(overrides=["flex.damping_ratio=0.02"]).config_hash() == base.config_hash()
    assert load_vehicle(overrides=["flex.enabled=true"]).config_hash() != base.config_hash()
    assert load_vehicle(overrides=["slosh.enabled=true"]).config_hash() != base.config_hash()


def test_step_study_converges_at_fourth_order(tmp_path):
    """``analyses/flex_step_study.py`` (small: 20 s, steps 5, 2.5 and 1.25 ms): halving the
    step divides the first mode's and the slosh's error by more than 8 (RK4: 16), and at
    the vehicle's ``flex.step_s`` the first two modes are within 1e-3 of their peaks."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "analyses" / "flex_step_study.py"
    spec = importlib.util.spec_from_file_location("analyses_flex_step_study", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.run(tmp_path, small=True)
    e = res["errors_rel_peak"]
    for nm in ("eta_x1", "eta_y1", "slosh_ox_x"):
        assert e["0.005"][nm] / e["0.0025"][nm] > 8.0, (nm, e)
    assert e["0.0025"]["eta_x1"] < 1e-3 and e["0.0025"]["eta_x2"] < 1e-3
    assert (tmp_path / "flex_step_study.png").stat().st_size > 10_000


# ------------------------------------------------------------------ linear models (issue 17, item 4)
FLEXIBLE = ["flex.enabled=true", "slosh.enabled=true"]


@pytest.fixture(scope="module")
def flex_path():
    """The flexible vehicle linearized at 30 s, max q (86.3 s) and 150 s on the nominal flight."""
    from launchctl.flight.guidance import default_program
    from launchctl.linear.linearize import linearize_path

    veh = load_vehicle(overrides=FLEXIBLE)
    return veh, linearize_path(veh, times=[30.0, 86.3, 150.0], program=default_program())


def test_linear_slices_carry_the_named_structural_states(flex_path):
    from launchctl.linear.linearize import LIN_STATES
    from launchctl.linear.pcontrol import slice_statespace

    veh, path = flex_path
    sl = path.slices[0]
    assert sl.state_names[:15] == LIN_STATES and len(sl.state_names) == 35
    assert sl.state_names[15:19] == ("slosh_ox_x", "slosh_ox_y", "slosh_fu_x", "slosh_fu_y")
    assert "eta_y3_rate" in sl.state_names and sl.A.shape == (35, 35) and sl.C.shape[1] == 35
    assert sl.state_units[sl.state_names.index("eta_x1")] == "m kg^0.5"
    ss = slice_statespace(sl)
    assert ss.nstates == 35 and "eta_x1" in ss.state_labels
    # the modes' open-loop poles: the table's frequencies with the modal damping (0.5 %)
    q = extend_params(pack_params(veh, frozen_mass_time_s=30.0), veh, slosh=True, flex=True)
    b, w = M.ext_row(30.0, q)
    w1 = M.ext_at(q, b, w, M.E_MODE_OMEGA)
    ev = np.linalg.eigvals(sl.A)
    near = ev[np.argmin(np.abs(ev.imag - w1))]
    assert abs(near) == pytest.approx(w1, rel=0.02)  # the follower thrust shifts it a little


def test_linear_model_against_the_nonlinear_plant_with_modes_and_slosh(flex_path):
    """Open loop from each slice's trim, frozen mass: a 1 mrad step of zeta_cmd. The
    difference of two nonlinear flights (stepped, not stepped) against the slice's linear
    response (matrix exponential) over 1.5 s, within 10 % of the peak for the body rate,
    the first two bending modes and both slosh pendulums along body x (measured: at most
    4.5 %, the oxidizer pendulum at max q)."""
    from launchctl.linear.linearize import LIN_INPUTS

    veh, path = flex_path
    for sl in path.slices:
        t = float(sl.data["t_s"])
        u0 = sl.u0[:3].copy()
        du = np.array([0.0, 1e-3, 0.0])
        kw = dict(x0=sl.x0, t0=t, until=t + 1.5, frozen_mass_time_s=t, output_rate_hz=400.0)
        ra = simulate(veh, cmd0_rad=u0, **kw)
        rb = simulate(veh, cmd0_rad=u0 + du, **kw)
        n = sl.A.shape[0]
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = sl.A
        aug[:n, n] = sl.B[:, LIN_INPUTS.index("zeta_cmd")] * du[1]
        z0 = np.zeros(n + 1)
        z0[n] = 1.0
        lin = np.array([expm(aug * (tt - t)) @ z0 for tt in ra.t])[:, :n]
        for nm, nl in (("dq_B", rb.x[:, 11] - ra.x[:, 11]), ("eta_x1", rb["eta_x1"] - ra["eta_x1"]),
                       ("eta_x2", rb["eta_x2"] - ra["eta_x2"]),
                       ("slosh_ox_x", rb["slosh_ox_x"] - ra["slosh_ox_x"]),
                       ("slosh_fu_x", rb["slosh_fu_x"] - ra["slosh_fu_x"])):
            yl = lin[:, sl.state_names.index(nm)]
            peak = np.max(np.abs(yl))
            assert peak > 0 and np.max(np.abs(nl - yl)) <= 0.10 * peak, (t, nm)


def test_flexible_path_saves_and_loads(flex_path, tmp_path):
    from launchctl.errors import ConfigError
    from launchctl.linear.linearize import LinearPath

    _, path = flex_path
    f = tmp_path / "flex_path.npz"
    path.save(f)
    back = LinearPath.load(f)
    assert back.slices[1].state_names == path.slices[1].state_names
    np.testing.assert_array_equal(back.slices[1].A, path.slices[1].A)
    bad = LinearPath([path.slices[0]], meta=path.meta)
    bad.slices[0] = dataclasses_replace(bad.slices[0], state_names=(*bad.slices[0].state_names[:15], "eta_x9"))
    with pytest.raises(ConfigError, match="states must be"):
        bad.save(tmp_path / "bad.npz")


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_rigid_designed_loops_destabilize_the_first_bending_mode(flex_path):
    """The shipped rigid-body schedules (no bending filter) on the flexible flown loop: the
    closed loop has an unstable pole at the first bending mode at 30 s (the linear
    prediction), and the nonlinear flight (flex on, no disturbance) shows that mode
    growing after the pitch kick at the predicted rate, within 15 % (measured: PID 1.20
    against 1.17 1/s, UIR 1.5 against 1.64 1/s)."""
    from launchctl.design import flown as F
    from launchctl.flight.guidance import default_program
    from launchctl.verify.verification import default_schedule

    veh, path = flex_path
    sl = path.slices[0]
    from launchctl.flight.control import make_controller

    for law in ("pid", "uir"):
        sched = default_schedule(law)
        fl = F.build_flown_loop(sl, law, sched.at(30.0))
        ev = np.linalg.eigvals(fl.a_closed)
        k = int(np.argmax(ev.real))
        q = extend_params(pack_params(veh, frozen_mass_time_s=30.0), veh, slosh=True, flex=True)
        b, w = M.ext_row(30.0, q)
        w1 = M.ext_at(q, b, w, M.E_MODE_OMEGA)
        assert ev[k].real > 0.5 and abs(abs(ev[k].imag) - w1) < 0.15 * w1, (law, ev[k])
        ctrl = make_controller(law, sched, veh.nozzle.max_deflection_rad)
        r = simulate(load_vehicle(overrides=["flex.enabled=true"]), controller=ctrl, guidance=default_program(),
                     until=40.0, output_rate_hz=400.0)
        y = np.abs(r["eta_y1"])
        starts = np.arange(30.0, 39.5, 0.5)
        env = np.array([y[(r.t >= a) & (r.t < a + 0.5)].max() for a in starts])
        grow = (env > 0.1) & (env < 3.0)  # above the kick's forced response, below the servo's limits
        assert grow.sum() >= 3, env
        rate = np.polyfit(starts[grow], np.log(env[grow]), 1)[0]
        assert rate == pytest.approx(ev[k].real, rel=0.15), (law, rate, ev[k].real)
