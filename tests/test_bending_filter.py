"""Bending filters (issue 17): the compiled sections against the continuous ones, the flown
loop with the filters, and the design confirmed in the nonlinear 6DoF.

References: the Tustin map ``s = c (z - 1)/(z + 1)``, ``c = w_p / tan(w_p T / 2)``, is exact
at ``w_p`` (the prewarp frequency) and maps ``s = 0`` to ``z = 1`` (unit DC gain kept); the
discrete response is evaluated here from the section's own coefficients at
``z = exp(j w T)``, independently of the time-domain filter, which is checked against it
with a sinusoid.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from launchctl.core import fcs
from launchctl.errors import ConfigError
from launchctl.flight.bending_filter import BendingFilter, section_response
from launchctl.vehicle.config import load_vehicle

T = 0.01  # the flight computer's period, s


def _discrete(n0, n1, n2, d1, d2, w):
    z = np.exp(1j * w * T)
    return (n0 + n1 / z + n2 / z ** 2) / (1 + d1 / z + d2 / z ** 2)


@pytest.mark.parametrize("sec", [(20.0, 0.05, 20.0, 0.5), (0.0, 0.0, 15.0, 0.7), (60.0, 0.02, 60.0, 0.3)])
def test_tustin_section_matches_the_continuous_one(sec):
    co = fcs.biquad_coefficients(*sec, T)
    wp = sec[2]
    # exact at the prewarp frequency and at DC
    assert _discrete(*co, wp) == pytest.approx(complex(section_response(np.array([1j * wp]), *sec)[0]), abs=1e-12)
    assert abs(_discrete(*co, 1e-9) - 1.0) < 1e-9
    # below a third of w_p the frequency warping is within 1 % in gain and 1 deg in phase
    w = np.linspace(0.05, wp / 3, 40)
    hd, hc = _discrete(*co, w), section_response(1j * w, *sec)
    assert np.max(np.abs(np.abs(hd) / np.abs(hc) - 1)) < 0.01
    assert np.degrees(np.max(np.abs(np.angle(hd / hc)))) < 1.0


def test_time_domain_filter_is_its_transfer_function():
    """A sinusoid through ``bending_filter_step`` (channel y, a notch at 20 rad/s): its steady
    amplitude and phase are those of the discrete transfer function, within 1e-6."""
    sec = np.zeros((1, 3, 1, 4))
    sec[0, 1, 0] = (20.0, 0.05, 20.0, 0.5)
    bf = BendingFilter(np.array([0.0]), sec)
    fp, fs = bf.pack(), np.zeros(bf.n_state)
    for w in (3.0, 17.0, 45.0):
        t = np.arange(0, 40.0, T)
        y = np.empty_like(t)
        fs[:] = 0.0
        for k, tk in enumerate(t):
            c = np.array([0.0, math.sin(w * tk), 0.0])
            fcs.bending_filter_step(fp, fs, tk, T, c)
            y[k] = c[1]
        h = _discrete(*fcs.biquad_coefficients(20.0, 0.05, 20.0, 0.5, T), w)
        late = t > 30.0
        ref = np.abs(h) * np.sin(w * t[late] + np.angle(h))
        assert np.max(np.abs(y[late] - ref)) < 1e-6, w


def test_state_space_of_the_filter_is_the_product_of_its_sections():
    sec = np.zeros((2, 3, 2, 4))
    sec[:, 0, 0] = (0.0, 0.0, 18.0, 0.7)
    sec[:, 0, 1] = (55.0, 0.05, 55.0, 0.5)
    sec[1, 0, 0, 2] = 24.0  # the low-pass moves with time
    sec[:, 1] = sec[:, 0]
    bf = BendingFilter(np.array([0.0, 100.0]), sec)
    A, B, C, D = bf.matrices(50.0)
    assert A.shape == (8, 8)
    w = np.logspace(-1, 2.5, 50)
    for ch in (0, 1):
        h = np.array([(C[ch] @ np.linalg.solve(1j * x * np.eye(8) - A, B[:, ch]) + D[ch, ch]) for x in w])
        np.testing.assert_allclose(h, bf.response(50.0, ch, w), rtol=1e-10)
    assert np.all(bf.at(50.0)[0, 0] == [0.0, 0.0, 21.0, 0.7])
    h_z = np.array([(C[2] @ np.linalg.solve(1j * x * np.eye(8) - A, B[:, 2]) + D[2, 2]) for x in w])
    np.testing.assert_allclose(h_z, 1.0)  # the roll channel: no section


def test_empty_filter_flies_the_unfiltered_flight_bit_for_bit():
    from launchctl.flight.control import make_controller
    from launchctl.flight.guidance import default_program
    from launchctl.flight.sim import simulate
    from launchctl.verify.verification import default_schedule

    veh = load_vehicle()
    a = make_controller("pid", default_schedule("pid"), veh.nozzle.max_deflection_rad)
    b = make_controller("pid", default_schedule("pid"), veh.nozzle.max_deflection_rad)
    b.add_bending_filter(BendingFilter(np.array([0.0]), np.zeros((1, 3, 2, 4))))
    with pytest.raises(ConfigError, match="already has bending filters"):
        b.add_bending_filter(BendingFilter(np.array([0.0]), np.zeros((1, 3, 1, 4))))
    ra = simulate(veh, controller=a, guidance=default_program(), until=80.0, disturbances="all", seed=2)
    rb = simulate(veh, controller=b, guidance=default_program(), until=80.0, disturbances="all", seed=2)
    np.testing.assert_array_equal(ra.x, rb.x)


def test_flown_loop_with_the_filter_fast_path_equals_the_interconnect():
    from launchctl.design import flown as F
    from launchctl.flight.guidance import default_program
    from launchctl.linear.linearize import linearize_path
    from launchctl.verify.verification import default_schedule

    veh = load_vehicle(overrides=["flex.enabled=true"])
    sl = linearize_path(veh, times=[60.0], program=default_program()).slices[0]
    sec = np.zeros((1, 3, 2, 4))
    sec[0, :2, 0] = (0.0, 0.0, 15.0, 0.7)
    sec[0, :2, 1] = (60.0, 0.05, 60.0, 0.5)
    cfg = replace(F.FlownLoopConfig.from_vehicle(veh), bending_filter=BendingFilter(np.array([0.0]), sec))
    g = default_schedule("pid").at(60.0)
    fl = F.build_flown_loop(sl, "pid", g, cfg, freeze_altitude=False)
    ic = F.flown_interconnect(sl, "pid", g, cfg)
    assert any(n.startswith("bending_filter.") for n in fl.state_names)
    w = np.array([0.3, 5.0, 19.0, 21.0, 60.0])  # the first bending mode near 20 rad/s, the second at 60
    A = fl.a_closed
    for out, inp in (("theta_meas", "torque_y_B"), ("phi_meas", "torque_x_B")):
        o = F.MEAS_NAMES.index(out)
        j = fl.ext_names.index(inp)
        ref = np.array([fl.Cm[o] @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, fl.Bext[:, j]) for wi in w])
        got = np.asarray(ic[out, inp](1j * w)).reshape(-1)
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-14 * np.max(np.abs(ref)))


def test_bad_filter_input():
    with pytest.raises(ConfigError, match="shape"):
        BendingFilter(np.array([0.0]), np.zeros((1, 2, 1, 4)))
    with pytest.raises(ConfigError, match="increasing"):
        BendingFilter(np.array([1.0, 1.0]), np.zeros((2, 3, 1, 4)))
    bad = np.zeros((1, 3, 1, 4))
    bad[0, 0, 0] = (0.0, 0.0, 10.0, 0.0)
    with pytest.raises(ConfigError, match="zeta_p > 0"):
        BendingFilter(np.array([0.0]), bad)
    bad[0, 0, 0] = (-1.0, 0.0, 10.0, 0.5)
    with pytest.raises(ConfigError, match=">= 0"):
        BendingFilter(np.array([0.0]), bad)
    from launchctl.design.bending import BendingFilterRule

    with pytest.raises(ConfigError, match="notch_zeta_zero must be < notch_zeta_pole"):
        BendingFilterRule(notch_zeta_zero=0.6)
    with pytest.raises(ConfigError, match="kind must be"):
        BendingFilter.from_dict({"kind": "x"})


def test_filter_file_round_trip(tmp_path):
    sec = np.zeros((2, 3, 2, 4))
    sec[:, :2, 0] = (0.0, 0.0, 15.0, 0.7)
    bf = BendingFilter(np.array([0.0, 10.0]), sec, {"law": "pid"})
    bf.save(tmp_path / "f.json")
    back = BendingFilter.load(tmp_path / "f.json")
    np.testing.assert_array_equal(back.sections, bf.sections)
    assert back.meta == {"law": "pid"}


# ----------------------------------------------------------- the design, confirmed in the 6DoF
def _design_module():
    path = Path(__file__).resolve().parents[1] / "analyses" / "bending_filter_design.py"
    spec = importlib.util.spec_from_file_location("analyses_bending_filter_design", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    """``analyses/bending_filter_design.py`` on every fifth slice (11 slices), PID."""
    return _design_module().run(tmp_path_factory.mktemp("bending"), small=True, laws=("pid",))


@pytest.fixture(scope="module")
def design_uir(tmp_path_factory):
    """The same for UIR (in the slow set: 18 s more)."""
    return _design_module().run(tmp_path_factory.mktemp("bending_uir"), small=True, laws=("uir",))


LAW_DESIGNS = [pytest.param("pid", id="pid"), pytest.param("uir", id="uir", marks=pytest.mark.slow)]


def _of(request, law):
    return request.getfixturevalue("design" if law == "pid" else "design_uir")["laws"][law]


@pytest.mark.parametrize("law", LAW_DESIGNS)
def test_without_filters_the_rigid_loops_destabilize_the_bending(request, law):
    d = _of(request, law)
    assert min(d["unfiltered_max_real_part_1_s"][:-1]) > 0.0  # every slice before burnout unstable
    f = d["flights"]["without"]
    assert f["status"] == "lost_control" or f["max_modal_amplitude"] > 10.0, f


@pytest.mark.parametrize("law", LAW_DESIGNS)
def test_designed_filters_meet_the_criterion_and_the_rigid_requirements(request, law):
    """Every one of the 11 slices meets every criterion (measured on all 50 slices: 50 of 50
    for both laws); the rigid-body requirements hold at every slice with the filters in."""
    d = _of(request, law)
    assert d["slices_total"] == 11 and d["slices_passing"] == 11, d["failed"]
    assert all(all("rigid" not in f for f in row["failed"]) for row in d["failed"])
    r = d["rigid_worst"]
    assert r["gain_margin_lower_dB"] >= 6 and r["gain_margin_upper_dB"] >= 6 and r["phase_margin_deg"] >= 30
    assert r["delay_margin_s"] >= 0.1 and r["disk_margin_alpha"] >= 0.5
    assert d["worst_mode_gain_dB"]["mode3"] <= -6.0


@pytest.mark.parametrize("law", LAW_DESIGNS)
def test_filtered_flexible_flight_tracks(request, law):
    """With the designed filters, the flexible vehicle (slosh and three modes per plane)
    with every disturbance on flies to burnout with the attitude error below 0.5 deg after
    20 s and the modes small (measured: 0.14 deg, modal amplitude 0.14 against 21 or a
    loss of control without the filters)."""
    f = _of(request, law)["flights"]["with"]
    assert f["status"] == "done", f
    assert f["max_attitude_error_after_20s_deg"] < 0.5 and f["max_modal_amplitude"] < 1.0, f


def test_sensed_flexible_flight_with_filters_and_its_recording(design, tmp_path):
    """The estimating flight computer (gyros, attitude sensor and MEKF, compiled) on the
    flexible vehicle with the designed PID filters: the sensors see the bending at 36 m,
    and the flight still tracks (measured 0.10 deg after 20 s); the Rerun recording carries
    the slosh angles and the modal coordinates."""
    from launchctl.flight.control import make_controller
    from launchctl.flight.flight_computer import EstimatingFlightComputer
    from launchctl.flight.guidance import default_program
    from launchctl.flight.sim import simulate
    from launchctl.outputs import rerun_log as RL
    from launchctl.verify.verification import default_schedule

    veh = load_vehicle(overrides=["flex.enabled=true", "slosh.enabled=true"])
    ctrl = make_controller("pid", default_schedule("pid"), veh.nozzle.max_deflection_rad)
    ctrl.add_bending_filter(BendingFilter.load(design["laws"]["pid"]["filter_file"]))
    fc = EstimatingFlightComputer(veh, ctrl, 1, diagnostics=True)
    r = simulate(veh, controller=fc, guidance=default_program(), disturbances="all", seed=1)
    assert r.status == "done"
    err = np.degrees(np.max(np.abs(r.euler[r.t > 20, 1:] - r.ref[r.t > 20, 1:3])))
    assert err < 0.5 and np.max(np.abs(r.x[:, 24:30])) < 1.0
    RL.write_rrd(tmp_path / "flex.rrd", r, estimate=fc.estimate_history())
    s = RL.read_rrd_scalars(tmp_path / "flex.rrd")
    assert s["structure/modal"]["names"][0] == "eta_x1"
    np.testing.assert_allclose(s["structure/modal"]["values"][:, 3], r["eta_y1"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s["structure/slosh_deg"]["values"][:, 0], np.degrees(r["slosh_ox_x"]),
                               rtol=1e-6, atol=1e-5)


def test_cli_flies_the_flexible_vehicle_with_filters(design, capsys):
    import json

    from cli_run import run_cli

    f = design["laws"]["pid"]["filter_file"]
    rc, out, err = run_cli(capsys, ["simulate", "--scenario", "gravity-turn", "--flex", "--slosh",
                                    "--bending-filter", f, "--disturbances", "all", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["max_modal_amplitude_m_kg05"] < 1.0 and d["max_slosh_angle_deg"] < 2.0
    rc, out, err = run_cli(capsys, ["simulate", "--controller", "none", "--bending-filter", f])
    assert rc == 2 and err.startswith("lvctl: ConfigError: --bending-filter needs a compiled control law")


@pytest.mark.slow  # 70 s: two margin runs with the flexible linearization (`make test-slow`)
def test_margin_report_shows_the_modes_and_the_criterion(design, tmp_path, capsys):
    """`lvctl margins --structure --bending-filter`: the rigid flown margins with the filters
    in the loop, the slosh and bending criterion per slice (none passes without the
    filters, every one with them), its figures, and the exit code from both."""
    import json

    from cli_run import run_cli

    from launchctl.flight.guidance import default_program
    from launchctl.linear.linearize import linearize_path

    p3 = tmp_path / "p3.npz"
    linearize_path(load_vehicle(), times=[30.0, 86.3, 150.0], program=default_program()).save(p3)
    gains = str(Path(__file__).resolve().parents[1] / "launchctl" / "data" / "gains_pid_default.json")
    f = design["laws"]["pid"]["filter_file"]
    rc, out, err = run_cli(capsys, ["margins", "--gains", gains, "--path", str(p3), "--view", "flown", "--structure",
                                    "--bending-filter", f, "--report", str(tmp_path / "rep"), "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["structure"]["n_pass"] == 3 and d["structure"]["n_pass_unfiltered"] == 0
    doc = json.loads((tmp_path / "rep" / "margin_report.json").read_text())
    rows = doc["bending"]["pid"]["rows"]
    assert [r["filtered"]["ok"] for r in rows] == [True, True, True]
    assert all(not r["unfiltered"]["closed_loop_stable"] for r in rows)
    for fig in ("bending_modes_pid", "bending_bode_pid"):
        assert (tmp_path / "rep" / f"{fig}.png").stat().st_size > 10_000
    html = (tmp_path / "rep" / "margin_report.html").read_text(encoding="utf-8")
    assert ">Slosh and bending</h2>" in html
    # without the filters the criterion fails: exit 1 with the requirement named
    rc, out, err = run_cli(capsys, ["margins", "--gains", gains, "--path", str(p3), "--view", "flown",
                                    "--structure"])
    assert rc == 1 and "FAIL slosh and bending criterion: 0 of 3 slices" in out + err


MC_FLEX = """base = "builtin:angara12"
[flex]
enabled = true
[slosh]
enabled = true
[dispersions]
bending_frequency = { distribution = "normal", sigma3 = 0.20, unit = "fraction" }
bending_damping = { distribution = "normal", sigma3 = 0.50, unit = "fraction" }
imu_station = { distribution = "normal", sigma3 = 1.0, unit = "m" }
slosh_damping = { distribution = "normal", sigma3 = 0.50, unit = "fraction" }
"""


@pytest.mark.slow  # 30 s: a small campaign of flexible sensed flights (`make test-slow`)
def test_dispersed_flexible_campaign_with_filters(design, tmp_path, capsys, monkeypatch):
    """Three dispersed runs of the flexible vehicle (the mode frequencies, damping, IMU
    station and slosh damping dispersed on top of the built-in table) fly the designed
    filters and pass the dispersed requirements; each run's draws hold the structural
    ones; an edited filter file is refused on resume."""
    import json
    import shutil

    from cli_run import run_cli

    from launchctl.campaign.store import CampaignStore

    monkeypatch.chdir(tmp_path)
    (tmp_path / "flex.toml").write_text(MC_FLEX)
    f = tmp_path / "filter.json"
    shutil.copy(design["laws"]["pid"]["filter_file"], f)
    prog = str(Path(__file__).resolve().parents[1] / "launchctl" / "data" / "pitch_program_default.json")
    argv = ["montecarlo", "run", "--runs", "3", "--store", "s.db", "--vehicle", "flex.toml", "--program", prog,
            "--bending-filter", str(f), "--workers", "1", "--quiet", "--json"]
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0, err
    st = CampaignStore.open(tmp_path / "s.db")
    try:
        cfg = st.config
        recs = list(st.runs())
    finally:
        st.close()
    assert cfg["input_sha256"]["bending_filter"] and len(recs) == 3
    assert cfg["inputs"]["bending_filter"] == BendingFilter.load(f).to_dict()  # embedded (issue 18)
    for r in recs:
        assert "draw.bending_frequency" in r.metrics and "draw.imu_station" in r.metrics
        assert r.all_pass, r.failed
    doc = BendingFilter.load(f).to_dict()
    doc["meta"] = {"edited": True}
    f.write_text(json.dumps(doc))
    rc, out, err = run_cli(capsys, [*argv[:3], "4", *argv[4:], "--resume"])
    assert rc == 2 and "belongs to another configuration" in err  # the store's filter is another file
    assert f"bending filter file {str(f)!r} changed since the campaign began" in err, err
    f.unlink()  # a replay flies the copy embedded in the store, not the file at the stored path
    rc, out, err = run_cli(capsys, ["montecarlo", "replay", "s.db", "--run", "1"])
    assert rc == 0 and "IDENTICAL to the stored run" in out, (out, err)


def test_cli_designs_the_filters(tmp_path, capsys):
    """`lvctl bending-filter` on a 3-slice rigid path: the filter file, every slice passing,
    exit 0; a flexible path is refused, naming the option."""
    import json

    from cli_run import run_cli

    from launchctl.flight.guidance import default_program
    from launchctl.linear.linearize import linearize_path

    p3 = tmp_path / "p3.npz"
    linearize_path(load_vehicle(), times=[30.0, 86.3, 150.0], program=default_program()).save(p3)
    gains = str(Path(__file__).resolve().parents[1] / "launchctl" / "data" / "gains_pid_default.json")
    rc, out, err = run_cli(capsys, ["bending-filter", "--gains", gains, "--path", str(p3), "--out",
                                    str(tmp_path / "bf.json"), "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["slices_passing"] == d["slices"] == 3 and not d["failed_requirements"]
    bf = BendingFilter.load(tmp_path / "bf.json")
    assert bf.t_s[0] == 30.0 and bf.t_s[-1] == 150.0 and bf.meta["law"] == "pid"  # every second slice, the ends
    pf = tmp_path / "pf.npz"
    linearize_path(load_vehicle(overrides=["flex.enabled=true"]), times=[30.0], program=None).save(pf)
    rc, out, err = run_cli(capsys, ["bending-filter", "--gains", gains, "--path", str(pf), "--out",
                                    str(tmp_path / "bf2.json")])
    assert rc == 2 and "--path must be the rigid vehicle's path" in err
