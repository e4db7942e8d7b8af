"""The loop that flies: the whole flight control system, linear, every loop closed.

Numbers and where they come from:

* the independent check of the margins issue (the shipped schedules and guidance,
  ``make demo``): out-of-plane (y) PID lower gain margin near max q 0.73 dB flown against
  7.71 dB in the single-channel report, UIR 3.0 dB against 8.89 dB, pitch plane PID
  6.5 dB flown against 7.7 dB, a lightly damped out-of-plane mode at 1.2 rad/s with a
  damping of about 0.05;
* the single-channel ("attitude loop alone") margins of the previous release (closing
  note of the design issue): PID 7.71 / 21.67 dB, 49.82 deg, 0.383 s, alpha 0.712; UIR
  8.89 / 26.65 dB, 49.81 deg, 0.382 s, alpha 0.757;
* tolerances of the issue: linear against nonlinear steps within 10 % of the peak over
  10 s; the continuous hold model within 0.3 dB and 2 deg of a discrete
  ``control.sample_system`` analysis at 100 Hz.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path

import control as ct
import numpy as np
import pytest

from launchctl.apps.cli import main
from launchctl.design import flown as F
from launchctl.design.synthesis import analyse, worst_margins
from launchctl.errors import ConfigError
from launchctl.flight.control import make_controller
from launchctl.flight.sim import LoopInsertion, simulate
from launchctl.linear.linearize import CMD_SIGN, LIN_STATES, linearize_path
from launchctl.vehicle.config import load_vehicle

DATA = "launchctl/data"
# the design the margins issue diagnosed (tests/data/margins_issue): what these tests pin
sys.path.insert(0, str(Path(__file__).parent / "_helpers"))
import margins_issue as MI  # noqa: E402


@pytest.fixture(scope="module")
def path():
    return linearize_path(load_vehicle(), program=MI.program())


@pytest.fixture(scope="module")
def gains():
    return {law: MI.gains(law) for law in ("pid", "uir")}


def _i(path, t):
    return F.slice_index(path, t_s=t)


@pytest.fixture(scope="module")
def maxq(path):
    q = [s.data["dynamic_pressure_Pa"] for s in path.slices]
    return int(np.argmax(q))


@pytest.fixture(scope="module")
def flown_maxq(path, gains, maxq):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {law: F.flown_slice_margins(path.slices[maxq], law, gains[law].at(path.slices[maxq].data["t_s"]))
                for law in ("pid", "uir")}


# ----------------------------------------------------------------------- what the issue saw
def test_flown_loop_finds_the_out_of_plane_margin_the_report_missed(path, gains, maxq, flown_maxq):
    """The shipped PID schedule: 7.71 dB alone, under 1 dB as flown near max q (0.73 dB in the
    independent check); UIR 8.89 dB alone, about 3 dB as flown."""
    assert path.slices[maxq].data["t_s"] == pytest.approx(86.31, abs=0.01)
    pid, uir = flown_maxq["pid"].siso["zeta_cmd"], flown_maxq["uir"].siso["zeta_cmd"]
    assert pid.closed_loop_stable and uir.closed_loop_stable
    assert pid.gain_margin_lower_dB < 6.0 and uir.gain_margin_lower_dB < 6.0
    assert pid.gain_margin_lower_dB == pytest.approx(0.73, abs=0.25)
    assert uir.gain_margin_lower_dB == pytest.approx(3.0, abs=0.3)
    # phase margin 15 deg and disk alpha 0.08 in the independent check
    assert pid.phase_margin_deg == pytest.approx(15.0, abs=3.0)
    assert pid.disk_margin_alpha == pytest.approx(0.08, abs=0.02)
    # the pitch plane loses about 1 to 2 dB to the path feedback (6.5 dB flown, 7.7 alone)
    x = flown_maxq["pid"].siso["xi_cmd"]
    assert x.gain_margin_lower_dB == pytest.approx(6.5, abs=0.3)
    # the lightly damped out-of-plane mode of the whole closed loop: 1.2 rad/s, damping ~0.05
    ld = F.least_damped(flown_maxq["pid"].poles)
    assert ld["freq_rad_s"] == pytest.approx(1.2, abs=0.1)
    assert ld["damping"] == pytest.approx(0.05, abs=0.02)


def test_attitude_loop_alone_is_unchanged(path, gains):
    """Regression: the single-channel view keeps the previous release's numbers."""
    want = {"pid": (7.71, 21.67, 49.82, 0.383, 0.712), "uir": (8.89, 26.65, 49.81, 0.382, 0.757)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law, (gl, gu, pm, dm, dk) in want.items():
            w = worst_margins(path, analyse(path, gains[law]))
            assert w["gain_margin_lower_dB"]["value"] == pytest.approx(gl, abs=0.006)
            assert w["gain_margin_upper_dB"]["value"] == pytest.approx(gu, abs=0.006)
            assert w["phase_margin_deg"]["value"] == pytest.approx(pm, abs=0.006)
            assert w["delay_margin_s"]["value"] == pytest.approx(dm, abs=0.0006)
            assert w["disk_margin_alpha"]["value"] == pytest.approx(dk, abs=0.0006)


def test_every_break_point_margin_is_a_stability_boundary(flown_maxq):
    """Each gain and delay margin is checked by eigenvalues (2 % inside stable, outside not)."""
    for law, fm in flown_maxq.items():
        assert set(fm.siso) == set(F.BREAK_POINTS)
        for p, v in fm.verified.items():
            assert all(v.values()), (law, p, v)
        assert fm.pole_info["n_unstable"] == 0


def test_slow_path_mode_is_reported_from_the_unfrozen_model(flown_maxq):
    """With the altitude free, one slow real unstable mode (altitude -> density -> thrust and
    drag -> climb) remains; no loop acts on it. Its doubling time is far beyond the
    attitude loops' (minutes, not seconds)."""
    uf = flown_maxq["pid"].pole_info["unfrozen"]["unstable"]
    assert len(uf) == 1
    assert 0.002 < uf[0]["real_rad_s"] < 0.02 and uf[0]["path_mode"]
    assert any(s in uf[0]["dominant_states"] for s in ("dz_E", "dvz_E"))


# ----------------------------------------------------------------- the named interconnect
def test_interconnect_matches_the_matrix_assembly(path, gains, maxq):
    sl = path.slices[maxq]
    g = gains["pid"].at(sl.data["t_s"])
    sys = F.flown_interconnect(sl, "pid", g)
    assert "theta_meas" in sys.output_labels and "torque_y_B" in sys.input_labels
    fl = F.build_flown_loop(sl, "pid", g, freeze_altitude=False)
    w = np.array([0.05, 0.3, 1.2, 5.0, 30.0])
    A = fl.a_closed
    for out, inp in (("theta_meas", "torque_y_B"), ("phi_meas", "torque_x_B"), ("psi_meas", "theta_ref_offset")):
        o = F.MEAS_NAMES.index(out)
        j = fl.ext_names.index(inp)
        ref = np.array([fl.Cm[o] @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, fl.Bext[:, j]) for wi in w])
        got = np.asarray(sys[out, inp](1j * w)).reshape(-1)
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-14 * np.max(np.abs(ref)))


# -------------------------------------------------------- linear against the nonlinear 6DoF
@pytest.mark.parametrize("t_s", [60.0, 86.31, 115.0])
def test_linear_flown_loop_reproduces_the_nonlinear_closed_loop(path, gains, t_s):
    """Torque steps in both tilt channels (20 kN m, guidance active): the flown loop's
    attitude response within 10 % of the 6DoF's peak over 10 s."""
    i = _i(path, t_s)
    for inp, out in (("torque_y_B", "theta_meas"), ("torque_x_B", "phi_meas")):
        c = F.step_comparison(path, i, gains["pid"], input=inp, amplitude=2e4, outputs=(out,), program=MI.program())
        assert c.status == "done"
        assert np.max(np.abs(c.nonlinear[out])) > 3e-4  # a real response, not noise
        assert c.error_of_peak[out] < 0.10, (t_s, inp, c.error_of_peak)


def test_reference_step_linear_against_nonlinear_uir(path, gains, maxq):
    """A 0.002 rad out-of-plane reference step, UIR (moving-reference form of the law)."""
    c = F.step_comparison(path, maxq, gains["uir"], input="theta_ref_offset", amplitude=0.002, program=MI.program(),
                          outputs=("theta_meas", "q_meas"))
    assert c.error_of_peak["theta_meas"] < 0.10
    assert c.error_of_peak["q_meas"] < 0.10


# ------------------------------------------------------------ continuous hold against discrete
def _discrete_input_loop(sl, law, g, channel, dt=0.01):
    """Independent discrete model of the loop broken at one nozzle command (others closed):
    the plant sampled with a zero-order hold (``control.sample_system``), the laws in the
    difference equations of ``launchctl.core.fcs`` (PID: forward-Euler integral used in the
    same tick, exact first-order rate filter; UIR: forward-Euler conditional integrator),
    the command applied in the tick it is computed (no extra delay)."""
    keep = [j for j in range(15) if LIN_STATES[j] not in ("dy_E", "dz_E")]
    A = np.array(sl.A)[np.ix_(keep, keep)]
    Bu = np.array(sl.B)[keep, 0:3]
    Cm = np.array(sl.C)[0:6][:, keep]
    Gx = np.array(sl.fc["guid_x"])[:, keep]
    K = sl.fc["err_meas"] @ Cm + sl.fc["err_ref"] @ Gx  # errors from the plant state
    pd = ct.sample_system(ct.ss(A, Bu, K, np.zeros((6, 3))), dt, method="zoh")
    Ad, Bd, Kd = pd.A, pd.B, pd.C
    blocks = []
    for k in range(3):
        if law == "pid":
            kp, ki, kd, tf = g[k]
            a = math.exp(-dt / tf)
            blocks.append((np.diag([1.0, a]), np.array([[dt, 0.0], [0.0, 1 - a]]), np.array([ki, kd * a]),
                           np.array([kp + ki * dt, kd * (1 - a)])))
        else:
            k0, k1, kk, mu = g[k]
            r = kk / mu
            blocks.append((np.eye(1), np.array([[dt * k1, dt]]), np.array([r * k0]), np.array([r * k1, r])))
    n = Ad.shape[0]
    nl = sum(b[0].shape[0] for b in blocks)
    N = n + nl
    Atot = np.zeros((N, N))
    Btot = np.zeros((N, 3))
    Ctot = np.zeros((3, N))
    Atot[:n, :n] = Ad
    Btot[:n] = Bd
    o = n
    for k, (al, bl, cl, dl) in enumerate(blocks):
        m = al.shape[0]
        sel = np.zeros((2, 6))
        sel[0, k] = sel[1, 3 + k] = 1.0
        Atot[o:o + m, o:o + m] = al
        Atot[o:o + m, :n] = bl @ sel @ Kd
        Ctot[k, o:o + m] = CMD_SIGN["xyz"[k]] * cl
        Ctot[k, :n] = CMD_SIGN["xyz"[k]] * (dl @ sel @ Kd)
        o += m
    c = "xyz".index(channel)
    others = [j for j in range(3) if j != c]
    Ac = Atot + Btot[:, others] @ Ctot[others, :]
    return Ac, Btot[:, c], Ctot[c, :], dt


def _discrete_k_lo(Ac, b, c):
    def stable(k):
        return np.max(np.abs(np.linalg.eigvals(Ac + k * np.outer(b, c)))) < 1.0

    assert stable(1.0)
    lo, hi = 0.05, 1.0
    assert not stable(lo)
    for _ in range(50):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi


@pytest.mark.parametrize("law", ["pid", "uir"])
@pytest.mark.parametrize("channel", ["x", "y"])
def test_continuous_hold_model_within_the_discrete_analysis(path, gains, maxq, law, channel):
    sl = path.slices[maxq]
    g = gains[law].at(sl.data["t_s"])
    Lc = F.prepare_loop(F.build_flown_loop(sl, law, g).loop(F.CHANNEL_BREAK[channel]))
    m = F.loop_margins(Lc, F.FLOWN_OMEGA)
    Ac, b, c, dt = _discrete_input_loop(sl, law, g, channel)
    k_lo_d = _discrete_k_lo(Ac, b, c)
    assert 20 * math.log10(m.gain_margin_lower / k_lo_d) == pytest.approx(0.0, abs=0.3)
    # the loop at the continuous crossover: L_d(e^{jwT}) = -c (zI - Ac)^-1 b (channel open)
    w = m.crossover_rad_s
    z = np.exp(1j * w * dt)
    Ld = -(c @ np.linalg.solve(z * np.eye(Ac.shape[0]) - Ac, b))
    Lcw = complex(np.asarray(Lc(1j * w)).reshape(-1)[0])
    assert 20 * math.log10(abs(Ld) / abs(Lcw)) == pytest.approx(0.0, abs=0.3)
    assert math.degrees(abs(np.angle(Ld / Lcw))) < 2.0


# ------------------------------------------------------------------------- MIMO disk margin
def test_multiloop_disk_margin_equals_python_control(path, gains, maxq):
    """At the plant input (3 loops), against ``control.disk_margins`` (slycot mu, exact for 3
    loops) around the worst frequency; at the output (6 loops) bracketed by the unstructured
    bound below and the loop-at-a-time disk margins above."""
    sl = path.slices[maxq]
    fl = F.build_flown_loop(sl, "pid", gains["pid"].at(sl.data["t_s"]))
    L = F.prepare_loop(fl.loop_mimo("input"))
    m = F.multiloop_disk_margin(L)
    w = np.logspace(math.log10(m.worst_freq_rad_s) - 0.05, math.log10(m.worst_freq_rad_s) + 0.05, 21)
    dm = ct.disk_margins(L, w, skew=0.0, returnall=True)[0]
    assert m.alpha == pytest.approx(float(np.min(dm)), rel=2e-3)
    fm = F.flown_slice_margins(sl, "pid", gains["pid"].at(sl.data["t_s"]))
    mo = fm.mimo_output
    assert mo.alpha_unstructured <= mo.alpha * (1 + 1e-6)
    assert mo.alpha <= min(fm.siso[p].disk_margin_alpha for p in F.MEAS_NAMES) * (1 + 1e-6)


# ---------------------------------------------------------------------------- lost control
def test_out_of_plane_gain_cut_loses_control_and_says_so():
    """The issue: UIR with the y-channel gain cut to 0.5 (inside the 6 dB the old report
    promised) loses out-of-plane control, yet the run ended 'done'. Now it stops."""
    veh = load_vehicle()
    ctrl = make_controller("uir", MI.gains("uir"), veh.nozzle.max_deflection_rad)
    r = simulate(veh, controller=ctrl, guidance=MI.program(), disturbances="all", seed=1,
                 insertion=LoopInsertion(0.0, gain=(1.0, 0.5, 1.0)))
    assert r.status == "lost_control" and not r.success
    assert "lost control at t = " in r.message and "30 deg" in r.message
    assert 30.0 < r.t_final_s < 240.0


def test_insertion_gain_and_delay_act_on_one_channel_only():
    """Gain 1 and no delay leave the flight bit-identical; a delay in y changes the zeta
    nozzles (the out-of-plane channel, driven by the disturbances) and not xi."""
    veh = load_vehicle()
    ctrl = make_controller("pid", MI.gains("pid"), veh.nozzle.max_deflection_rad)
    kw = dict(controller=ctrl, guidance=MI.program(), until=100.0, disturbances="thrust,nozzle", seed=3)
    r0 = simulate(veh, **kw)
    r1 = simulate(veh, insertion=LoopInsertion(50.0), **kw)
    assert np.array_equal(r0.x, r1.x)
    r2 = simulate(veh, insertion=LoopInsertion(50.0, delay_s=(0.0, 0.05, 0.0)), **kw)
    j = int(np.searchsorted(r0.t, 50.0))
    assert np.array_equal(r0.x[:j], r2.x[:j])
    assert not np.array_equal(r0.x[j + 10:, 14], r2.x[j + 10:, 14])
    # the loop gain factor scales the command of its channel from t_on
    r3 = simulate(veh, insertion=LoopInsertion(50.0, gain=(1.0, 1.0, 2.0)), **kw)
    assert np.array_equal(r0.x[:j], r3.x[:j]) and not np.array_equal(r0.x[j + 10:], r3.x[j + 10:])


# ------------------------------------------------------------------------------- bad input
def test_bad_break_points_slices_and_insertions(path, gains):
    sl = path.slices[0]
    g = gains["pid"].at(sl.data["t_s"])
    with pytest.raises(ConfigError, match="unknown break point 'nozzle_q'"):
        F.flown_slice_margins(sl, "pid", g, points=("nozzle_q",))
    with pytest.raises(ConfigError, match="controller must be one of 'pid', 'uir', got 'pd'"):
        F.build_flown_loop(sl, "pd", g)
    with pytest.raises(ConfigError, match="outside the linear path"):
        F.slice_index(path, t_s=500.0)
    with pytest.raises(ConfigError, match="Mach 20"):
        F.slice_index(path, mach=20.0)
    with pytest.raises(ConfigError, match=r"insertion.gain\[y\] must be a finite loop-gain factor > 0"):
        LoopInsertion(10.0, gain=(1.0, 0.0, 1.0))
    with pytest.raises(ConfigError, match=r"insertion.delay_s\[x\] must be in \[0, 5\] s"):
        LoopInsertion(10.0, delay_s=(-0.01, 0.0, 0.0))
    old = type(sl)(sl.A, sl.B, sl.C, sl.D, sl.x0, sl.u0, dict(sl.data))
    with pytest.raises(ConfigError, match="re-run `lvctl linearize`"):
        F.build_flown_loop(old, "pid", g)


def test_cli_flown_margins_verdict_and_errors(path, gains, tmp_path, capsys):
    pf = tmp_path / "path.npz"
    path.save(pf)
    rc = main(["margins", "--gains", MI.gains_path("pid"), "--path", str(pf), "--points",
               "zeta_cmd,xi_cmd", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1 and out["all_pass"] is False and out["verdict_from"] == "flown"
    assert out["flown"]["worst"]["zeta_cmd"]["gain_margin_lower_dB"]["value"] < 6.0
    assert out["alone"]["all_pass"] is True  # the old view passes: the point of the issue
    for args, msg in ((["--points", "zeta_cmd,bogus"], "unknown break point 'bogus'"),
                      (["--confirm", "--confirm-times", "500"], "outside the flight"),
                      (["--confirm", "--confirm-channels", "w"], "unknown channel 'w'")):
        rc = main(["margins", "--gains", MI.gains_path("pid"), "--path", str(pf), *args])
        err = capsys.readouterr().err
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


# ------------------------------------------------------- predicted against flown (nonlinear)
CONFIRM_TIMES = (60.0, 82.82, 86.31, 115.0)  # Ma 1, max q and two more (default_confirmation_times)


@pytest.fixture(scope="module")
def predicted_vs_flown(path, gains):
    """The default confirmation (both laws, 4 slices, channels x and y, k_lo, k_hi, delay)
    against the flown-loop prediction at the same slices and nozzle-command break points."""
    from launchctl.design.confirm import confirm_margins, default_confirmation_times
    from launchctl.linear.linearize import LinearPath

    assert tuple(default_confirmation_times(path)) == CONFIRM_TIMES
    conf = confirm_margins(list(CONFIRM_TIMES), laws=["pid", "uir"], channels=["x", "y"], gains=gains, program=MI.program(), workers=2)
    sub = LinearPath([path.slices[_i(path, t)] for t in CONFIRM_TIMES], meta=path.meta)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law in ("pid", "uir"):
            fa = F.analyse_flown(sub, gains[law], points=("xi_cmd", "zeta_cmd"), mimo=False)
            rows += F.prediction_table(fa, conf)
    assert len(rows) == 16
    return rows


@pytest.mark.slow  # the previous design's confirmation: 938 flights, 126 s (`make test-slow`)
def test_predicted_critical_gains_within_1_dB(predicted_vs_flown):
    """Critical gain below 1 everywhere within 1 dB; above 1 within 1 dB where the flights
    found it (the search ends at k = 100, 40 dB: beyond it the prediction must be too)."""
    for r in predicted_vs_flown:
        assert r["k_lo_flown"] is not None, r
        assert abs(r["k_lo_error_dB"]) <= 1.0, r
        if r["k_hi_flown"] is None:
            assert r["k_hi_predicted"] is None or r["k_hi_predicted"] > 100.0, r
        else:
            assert abs(r["k_hi_error_dB"]) <= 1.0, r


KNOWN_DELAY_MISS = {(86.31, "pid", "y")}


@pytest.mark.slow  # the previous design's confirmation: 938 flights, 126 s (`make test-slow`)
def test_predicted_critical_delay_within_15_percent(predicted_vs_flown):
    for r in predicted_vs_flown:
        if (r["t_s"], r["law"], r["channel"]) in KNOWN_DELAY_MISS:
            continue
        assert r["d_crit_flown_s"] is not None, r
        assert abs(r["d_crit_error_rel"]) <= 0.15, r


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "PID out of plane at max q: the 6DoF's critical extra delay in the 12 s window around "
    "86.31 s is about 20 % below the frozen-time prediction (0.157 s flown, 0.197 s predicted). "
    "The window crosses Mach 0.9 to 1.3, where the aerodynamics change fastest; windows at "
    "75, 90, 95 and 100 s agree within 9 %. Open: the frozen-time model misses it."))
def test_predicted_critical_delay_pid_out_of_plane_at_max_q(predicted_vs_flown):
    r = next(r for r in predicted_vs_flown if (r["t_s"], r["law"], r["channel"]) == (86.31, "pid", "y"))
    assert abs(r["d_crit_error_rel"]) <= 0.15, r


def test_margin_report_shows_the_flown_loop_first(path, gains, tmp_path):
    """The report's verdict comes from the flown loop; the old view is labelled; the
    confirmation table and figure are there; the JSON carries rows, worst values,
    eigenvalues and the prediction table."""
    from launchctl.design.confirm import confirm_margins
    from launchctl.linear.linearize import LinearPath
    from launchctl.outputs.margin_report import write_margin_report

    sub = LinearPath([path.slices[_i(path, t)] for t in (60.0, 86.31, 115.0)], meta=path.meta)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyse(sub, gains["uir"])
        fa = F.analyse_flown(sub, gains["uir"])
    conf = confirm_margins([86.31], laws=["uir"], channels=["y"], kinds=["k_lo"], gains=gains, program=MI.program(), workers=1)
    files = write_margin_report(tmp_path / "rep", sub, {"uir": res}, flown={"uir": fa}, confirmation=conf)
    html = (tmp_path / "rep" / "margin_report.html").read_text(encoding="utf-8")
    i_flown = html.index("UIR, the loop that flies: requirements NOT met")
    i_alone = html.index("Attitude loop alone (each channel broken alone, reference held): UIR")
    assert i_flown < i_alone
    for heading in ("The loop that flies", "Closed-loop eigenvalues of the whole system", "Nonlinear confirmation"):
        assert f">{heading}</h2>" in html
    for fig in ("flown_gain_margin_lower_dB", "flown_disk_margin_alpha", "flown_delay_margin_s", "confirmation",
                "flown_requirements_uir", "flown_separation"):
        assert f"png:{fig}" in files and (tmp_path / "rep" / f"{fig}.png").stat().st_size > 10_000, fig
    doc = json.loads((tmp_path / "rep" / "margin_report.json").read_text())
    assert doc["verdict_from"] == "flown"
    fl = doc["flown"]["uir"]
    assert len(fl["rows"]) == 3 * 9 and fl["all_pass"] is False
    assert fl["worst"]["zeta_cmd"]["gain_margin_lower_dB"]["value"] == pytest.approx(3.0, abs=0.3)
    assert len(fl["slices"][1]["poles_real"]) == len(fl["slices"][1]["poles_imag"]) > 20
    (row,) = doc["confirmation_vs_prediction"]
    assert row["law"] == "uir" and row["channel"] == "y" and abs(row["k_lo_error_dB"]) <= 1.0


# ------------------------------------------------------------------- the guidance loops
def test_guidance_break_points_close_the_same_loop(path, gains, maxq):
    """Breaking at the guidance's angle outputs and closing again gives the same closed loop."""
    sl = path.slices[maxq]
    fl = F.build_flown_loop(sl, "pid", gains["pid"].at(sl.data["t_s"]))
    a, b, c = fl.broken("guidance")
    np.testing.assert_allclose(a + b @ c, fl.a_closed, rtol=0, atol=1e-9 * np.abs(fl.a_closed).max())
    a2, b2, c2 = fl.broken("input")
    np.testing.assert_allclose(a2 + b2 @ c2, fl.a_closed, rtol=0, atol=1e-9 * np.abs(fl.a_closed).max())


def test_bandwidth_separation_shows_the_out_of_plane_cause(path, gains):
    """The shipped cross-range steering (0.2 rad/s) puts the out-of-plane guidance loop's
    crossover next to the attitude crossover (ratio about 1.2 near max q, required 5); the
    pitch plane is separated (ratio above 30). With the steering at 0.05 rad/s the
    separation holds (about 16) and the out-of-plane lower gain margin is back above 6 dB
    (6.45 dB, the head start measured for the design issue)."""
    from dataclasses import replace

    pts = ("xi_cmd", "zeta_cmd", "phi_ref", "theta_ref")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fa = F.analyse_flown(path, gains["pid"], points=pts, mimo=False)
        sep = fa.separation()["channels"]
        assert sep["y"]["worst"]["ratio"] == pytest.approx(1.19, abs=0.1) and not sep["y"]["all_ok"]
        assert sep["x"]["all_ok"] and sep["x"]["worst"]["ratio"] > 30.0
        slow = linearize_path(load_vehicle(), program=replace(MI.program(), crossrange_omega_rad_s=0.05))
        fb = F.analyse_flown(slow, gains["pid"], points=pts, mimo=False)
    sb = fb.separation()["channels"]
    assert sb["y"]["all_ok"] and sb["y"]["worst"]["ratio"] == pytest.approx(16.3, abs=1.0)
    assert fb.worst()["zeta_cmd"]["gain_margin_lower_dB"]["value"] == pytest.approx(6.45, abs=0.1)
    assert all(all(v.values()) for s in fb.slices for v in s.verified.values())


def test_cli_version_and_help_defaults(capsys):
    """`lvctl --version`; help lines say each default once, and never "(default: None)"."""
    import io
    from contextlib import redirect_stdout

    from launchctl import __version__
    from launchctl.apps.cli import build_parser

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"lvctl (launchctl) {__version__}"
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command")
    for name, p in sub.choices.items():
        buf = io.StringIO()
        with redirect_stdout(buf):
            p.print_help()
        text = " ".join(buf.getvalue().split())
        assert "(default: None)" not in text, name
        import re

        assert not re.search(r"\(default:[^()]*\)\s*\(default:", text), name
