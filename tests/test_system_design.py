"""Guidance and attitude designed as one system (:mod:`launchctl.design.system`).

Where the numbers come from:

* the requirements are the issue's floors (:class:`MarginRequirements`: 6 dB, 30 deg,
  100 ms, disk 0.5) and the bandwidth-separation rule (guidance crossover at most 1/5 of
  the attitude crossover), checked here on the flown analyses the design returns and on
  an independent re-analysis of the written files;
* the rejected cross-range candidates: the margins issue measured the shipped 0.2 rad/s
  out-of-plane guidance loop at a separation of 1.19 (PID, old schedule) and a y-channel
  lower gain margin below 1 dB at max q; the redesigned schedules still cannot hold it;
* the turbulence score: checked against a second implementation (the steady-state
  covariance of the closed loop with the Dryden shaping filter in series, a Lyapunov
  equation) to 2 %;
* the shipped defaults: ``scripts/regenerate_defaults.py`` wrote them with this design,
  so a re-run must give the same gains (to 1e-9) and the same guidance gains.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace

import control as ct
import numpy as np
import pytest
import scipy.linalg as sla

from launchctl.apps.cli import main
from launchctl.core.wind import WHITE_NOISE_INTENSITY, dryden_shaping_filter
from launchctl.design import system as S
from launchctl.design.flown import (
    BANDWIDTH_SEPARATION,
    FlownLoopConfig,
    analyse_flown,
    flown_interconnect,
)
from launchctl.design.requirements import MarginRequirements
from launchctl.errors import ConfigError
from launchctl.flight.control import load_gains
from launchctl.flight.guidance import GravityTurn, default_program
from launchctl.linear.linearize import LinearPath, linearize_path, relinearize_guidance
from launchctl.vehicle.config import load_vehicle

DATA = "launchctl/data"


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


@pytest.fixture(scope="module")
def path(veh):
    return linearize_path(veh, program=default_program())


@pytest.fixture(scope="module")
def design(veh, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return S.design_flight_control(veh, path, default_program())


def test_design_meets_every_flown_requirement_and_the_separation(design):
    req = MarginRequirements()
    assert design.all_pass and design.separation_ok()
    for law, fa in design.flown.items():
        assert fa.all_pass, (law, fa.failures()[:5])
        w = fa.worst()
        for p in ("xi_cmd", "zeta_cmd", "zeta_diff", "psi_meas", "theta_meas", "phi_meas", "p_meas", "q_meas",
                  "r_meas"):
            assert w[p]["gain_margin_lower_dB"]["value"] >= req.gain_margin_min_dB, (law, p)
            assert w[p]["phase_margin_deg"]["value"] >= req.phase_margin_min_deg, (law, p)
            assert w[p]["delay_margin_s"]["value"] >= req.delay_margin_min_s, (law, p)
            assert w[p]["disk_margin_alpha"]["value"] >= req.disk_alpha_min, (law, p)
        sep = fa.separation()["channels"]
        for ch in ("x", "y"):
            assert sep[ch]["all_ok"], (law, ch, sep[ch]["worst"])
            assert all(r["ratio"] is None or r["ratio"] >= BANDWIDTH_SEPARATION for r in sep[ch]["rows"])


def test_the_rule_picks_the_largest_passing_ladder_gain(design):
    rule = design.rule
    for ch, gain, ladder in (("y", "crossrange_omega_rad_s", rule.crossrange_ladder_rad_s),
                             ("x", "path_gain", rule.path_gain_ladder)):
        chosen = getattr(design.program, gain)
        assert chosen in ladder
        rows = [r for r in design.search if r["channel"] == ch]
        # every larger candidate was tried and failed; the chosen one passed for both laws
        larger = sorted({r["value"] for r in rows if r["value"] > chosen})
        assert larger == sorted(v for v in ladder if v > chosen)
        for v in larger:
            assert any(not r["pass"] for r in rows if r["value"] == v)
        assert {r["law"] for r in rows if r["value"] == chosen and r["pass"]} == {"pid", "uir"}
    # the shipped 0.2 rad/s cross-range steering is rejected at max q on the margins
    r02 = next(r for r in design.search if r["channel"] == "y" and r["value"] == 0.2)
    assert r02["first_failure"]["t_s"] == pytest.approx(86.31, abs=0.01)
    assert any(f.startswith("separation") for f in r02["first_failure"]["failed"])
    assert design.program.crossrange_omega_rad_s < 0.2


def test_load_relief_lowers_turbulent_qalpha(design):
    rows = {r["pitch_load_relief"]: r["score_Pa_deg"] for r in design.load_relief}
    best = design.program.pitch_load_relief
    assert rows[best] == min(rows.values())
    # the design's own scores: the chosen relief cuts the worst turbulent q*alpha RMS by at
    # least 15 % against no relief (measured: 8795 -> 7010 Pa deg, -20 %)
    assert rows[best] <= 0.85 * rows[0.0]
    assert 0.0 < best < 1.0


def test_turbulence_rms_against_a_lyapunov_covariance(design, veh):
    """Second implementation: the closed loop and the Dryden filter in series, covariance
    from ``A P + P A' + W B B' = 0`` (W the filter's white-noise intensity; on the
    frozen-altitude loop, minimal realization)."""
    cfg = FlownLoopConfig.from_vehicle(veh)
    path = design.path
    i = int(np.argmax([s.data["dynamic_pressure_Pa"] for s in path.slices]))
    sl = path.slices[i]
    g = design.pid.schedule.at(sl.data["t_s"])
    resp = S.wind_alpha_response(sl, "pid", g, cfg)
    rms = S.turbulence_qalpha_rms(resp, sl, sigma_mps=2.0, length_m=533.4)
    sys = flown_interconnect(S._frozen_altitude(sl), "pid", g, cfg)
    G = ct.minreal(ct.ss(sys[["alpha"], ["wind_y_E"]]), tol=1e-7, verbose=False)
    # drop a residual neutral mode (not excited by the wind) by a modal truncation
    Af, Bf, Cf = dryden_shaping_filter(2.0, 533.4, float(sl.data["airspeed_mps"]), "lateral")
    H = ct.series(ct.ss(Af, Bf, Cf, np.zeros((Cf.shape[0], Bf.shape[1]))), G)
    ev, V = np.linalg.eig(H.A)
    keep = ev.real < -1e-6
    Vi = np.linalg.inv(V)
    A = np.diag(ev[keep])
    B = (Vi @ H.B)[keep]
    C = (H.C @ V)[:, keep]
    # the shaping filter is driven by white noise of intensity WHITE_NOISE_INTENSITY (pi:
    # its output then has the one-sided PSD dryden_psd)
    P = sla.solve_continuous_lyapunov(A, -WHITE_NOISE_INTENSITY * B @ B.conj().T)
    var = float(np.real(C @ P @ C.conj().T)[0, 0])
    ref = float(sl.data["dynamic_pressure_Pa"]) * math.sqrt(var)
    assert rms == pytest.approx(ref, rel=0.02)


def test_shipped_defaults_are_this_design(design):
    for law in ("pid", "uir"):
        shipped = load_gains(f"{DATA}/gains_{law}_default.json")
        mine = design.schedules[law]
        assert np.allclose(shipped.t_s, mine.t_s, atol=1e-9)
        assert np.allclose(shipped.gains, mine.gains, rtol=1e-9, atol=1e-12), law
    prog = default_program()
    gg = design.guidance_gains()
    sched = gg.pop("crossrange_schedule")
    for k, v in gg.items():
        assert getattr(prog, k) == pytest.approx(v, abs=1e-12), k
    assert [list(r) for r in zip(prog.crossrange_schedule_t_s, prog.crossrange_schedule_omega_rad_s,
                                 strict=True)] == sched


def test_crossrange_schedule_follows_the_rule(design, veh):
    """The scheduled cross-range steering: it starts at the constant frequency w0, rises
    only to ladder rungs, each from the first slice after the last slice where the rung
    failed (searched from burnout back, both laws), ramped over the rule's blend time; the
    final flown analysis (every slice at its own scheduled frequency) passes."""
    rule, prog = design.rule, design.program
    ts, ws = prog.crossrange_schedule_t_s, prog.crossrange_schedule_omega_rad_s
    assert len(ts) >= 2 and ws[0] == prog.crossrange_omega_rad_s
    assert all(b >= a for a, b in zip(ws, ws[1:], strict=False))
    assert set(ws) <= set(rule.crossrange_ladder_rad_s)
    times = [float(sl.data["t_s"]) for sl in design.path.slices]
    rows = [r for r in design.search if r["channel"] == "y_schedule"]
    for w in sorted(set(ws[1:])):
        rr = [r for r in rows if r["value"] == w]
        assert {r["law"] for r in rr} == {"pid", "uir"}
        t_on = rr[0]["from_t_s"]
        t_fail = max(r["first_failure"]["t_s"] for r in rr if r["first_failure"] is not None)
        assert t_on == min(t for t in times if t > t_fail)  # the next slice after the failure
        i = ws.index(w)
        assert ts[i] == pytest.approx(t_on + rule.crossrange_schedule_blend_s)
        assert ws[i - 1] < w and ts[i - 1] == pytest.approx(t_on)
        # the scheduled frequency, as the flight computer computes it
        assert prog.crossrange_omega_at(t_on - 1.0) < w
        assert prog.crossrange_omega_at(t_on + rule.crossrange_schedule_blend_s + 1.0) == pytest.approx(w)
    # rungs above the last one fail at burnout itself
    top = max(ws)
    for r in rows:
        if r["value"] > top:
            assert r["from_t_s"] is None
    assert design.all_pass
    # turned off: the constant frequency alone
    off = replace(rule, crossrange_schedule=False)
    assert not off.crossrange_schedule and S.GuidanceDesignRule().crossrange_schedule


def test_scheduled_program_relinearizes_like_a_full_linearization(veh, path):
    """The schedule acts out of plane only: relinearizing the plant slices for it equals a
    full linearization; at each slice the guidance's cross-range feedback is that of the
    frozen frequency w(t) (a constant-w program differenced at the same slice)."""
    prog = replace(default_program(), crossrange_schedule_t_s=(100.0, 120.0),
                   crossrange_schedule_omega_rad_s=(default_program().crossrange_omega_rad_s, 0.2))
    p2 = relinearize_guidance(path, veh, prog)
    full = linearize_path(veh, [90.0, 110.0, 130.0], program=prog)
    for sl_full in full.slices:
        t = float(sl_full.data["t_s"])
        i = int(np.argmin(np.abs(p2.times - t)))
        for k in ("guid_x", "guid_w", "guid_s"):
            assert np.allclose(p2.slices[i].fc[k], sl_full.fc[k], rtol=1e-6, atol=1e-9), k
        const = replace(prog, crossrange_schedule_t_s=(), crossrange_schedule_omega_rad_s=(),
                        crossrange_omega_rad_s=prog.crossrange_omega_at(t))
        pc = linearize_path(veh, [t], program=const)
        assert np.allclose(pc.slices[0].fc["guid_x"], sl_full.fc["guid_x"], rtol=1e-6, atol=1e-9)
    assert prog.crossrange_omega_at(110.0) == pytest.approx(0.5 * (prog.crossrange_omega_rad_s + 0.2))


def test_written_design_reanalysed_independently(design, veh, path, tmp_path):
    out = tmp_path / "design"
    S.save_design(design, out, vehicle=veh, command="test")
    assert sorted(p.name for p in out.iterdir()) == sorted(("gains_pid.json", "gains_uir.json", "program.json",
                                                            "linear_path.npz", "design.json"))
    prog = GravityTurn.load(out / "program.json")
    p2 = relinearize_guidance(path, veh, prog)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law in ("pid", "uir"):
            fa = analyse_flown(p2, load_gains(out / f"gains_{law}.json"), None, FlownLoopConfig.from_vehicle(veh),
                               mimo=False)
            assert fa.all_pass, law
    doc = json.loads((out / "design.json").read_text())
    assert doc["all_pass"] is True and doc["guidance_gains"]["crossrange_omega_rad_s"] == prog.crossrange_omega_rad_s
    # a second save over the folder replaces it whole (no mix of old and new files)
    (out / "stray.txt").write_text("old")
    S.save_design(design, out, vehicle=veh, command="test")
    assert not (out / "stray.txt").exists()


def test_relinearize_guidance_equals_a_full_linearization(veh, path):
    # out-of-plane gains only: they leave the nominal flight exactly as it was (X = 0 on it),
    # so a full linearization sees the same operating points
    prog = replace(default_program(), crossrange_omega_rad_s=0.07, crossrange_integral_rad_per_m_s=5e-6,
                   crossrange_schedule_t_s=(), crossrange_schedule_omega_rad_s=())
    p2 = relinearize_guidance(path, veh, prog)
    times = [60.0, 86.31]
    full = linearize_path(veh, times, program=prog)
    for sl_full in full.slices:
        i = int(np.argmin(np.abs(p2.times - sl_full.data["t_s"])))
        for k in ("guid_x", "guid_w", "err_meas", "err_ref"):
            assert np.allclose(p2.slices[i].fc[k], sl_full.fc[k], rtol=1e-6, atol=1e-9), k
    with pytest.raises(ConfigError, match="leaves the slice"):
        relinearize_guidance(path, veh, replace(default_program(), kick_rad=default_program().kick_rad * 1.5))


def test_rule_bad_input():
    with pytest.raises(ConfigError, match="guidance_rule.separation_ratio must be >= 1"):
        S.GuidanceDesignRule(separation_ratio=0.5)
    with pytest.raises(ConfigError, match="guidance_rule.crossrange_ladder_rad_s must be a non-empty list"):
        S.GuidanceDesignRule(crossrange_ladder_rad_s=())
    with pytest.raises(ConfigError, match="guidance_rule.load_relief_ladder values must be in"):
        S.GuidanceDesignRule(load_relief_ladder=(0.0, 1.5))
    with pytest.raises(ConfigError, match="guidance_rule.turbulence_sigma_mps must be > 0"):
        S.GuidanceDesignRule(turbulence_sigma_mps=-1.0)
    with pytest.raises(ConfigError, match="guidance_rule.crossrange_schedule_blend_s must be > 0"):
        S.GuidanceDesignRule(crossrange_schedule_blend_s=0.0)
    with pytest.raises(ConfigError, match="guidance_rule.crossrange_schedule must be true or false"):
        S.GuidanceDesignRule(crossrange_schedule="yes")  # type: ignore[arg-type]


def test_design_needs_a_targeted_program(veh, path):
    with pytest.raises(ConfigError, match="no nominal path table"):
        S.design_flight_control(veh, path, replace(default_program(), terminal_gain=0.0, path_gain=0.0,
                                                   nominal_path_t_s=(), nominal_path_angle_rad=()))
    with pytest.raises(ConfigError, match="no slices"):
        S.design_flight_control(veh, LinearPath([], {}), default_program())


def test_cli_design_both_writes_the_folder_and_checks_inputs(path, tmp_path, capsys):
    pf = tmp_path / "path.npz"
    path.save(pf)
    out = tmp_path / "d"
    rc = main(["design", "--path", str(pf), "--out", str(out), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["all_pass"] is True and doc["separation_ok"] is True
    assert (out / "gains_pid.json").is_file() and (out / "program.json").is_file()
    # refuses to overwrite without --force, and a file where a folder is wanted
    rc = main(["design", "--path", str(pf), "--out", str(out)])
    assert rc == 2 and "pass --force" in capsys.readouterr().err
    f = tmp_path / "file.json"
    f.write_text("{}")
    rc = main(["design", "--path", str(pf), "--out", str(f)])
    assert rc == 2 and "writes a folder" in capsys.readouterr().err
    # a folder with anything else in it is refused (the design replaces the folder whole)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    rc = main(["design", "--path", str(pf), "--out", str(mine), "--force"])
    assert rc == 2 and "holds other files (notes.txt)" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "keep me"
    # a path linearized on another program is refused
    other = replace(default_program(), kick_rad=0.05)
    other.save(tmp_path / "other.json")
    rc = main(["design", "--path", str(pf), "--program", str(tmp_path / "other.json"), "--out",
               str(tmp_path / "d2")])
    err = capsys.readouterr().err
    assert rc == 2 and "kick_rad" in err and "Traceback" not in err


def test_margin_report_shows_the_design_against_every_requirement(design, veh, tmp_path):
    """The design's figures: every requirement at every break point per law, and the
    separation per slice (on three slices, to keep it short)."""
    from launchctl.design.synthesis import analyse
    from launchctl.outputs.margin_report import write_margin_report

    path = design.path
    idx = [int(np.argmin(np.abs(path.times - t))) for t in (60.0, 86.31, 230.0)]
    sub = LinearPath([path.slices[i] for i in idx], meta=path.meta)
    cfg = FlownLoopConfig.from_vehicle(veh)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = {law: analyse(sub, design.schedules[law]) for law in ("pid", "uir")}
        fl = {law: analyse_flown(sub, design.schedules[law], None, cfg, mimo=False, points=tuple(S.ALL_POINTS))
              for law in ("pid", "uir")}
    files = write_margin_report(tmp_path / "rep", sub, res, veh, flown=fl)
    for fig in ("flown_requirements_pid", "flown_requirements_uir", "flown_separation"):
        assert (tmp_path / "rep" / f"{fig}.png").stat().st_size > 30_000, fig
        assert f"png:{fig}" in files
    doc = json.loads((tmp_path / "rep" / "margin_report.json").read_text())
    for law in ("pid", "uir"):
        assert doc["flown"][law]["all_pass"] is True
        sep = doc["flown"][law]["bandwidth_separation"]["channels"]
        assert sep["x"]["all_ok"] and sep["y"]["all_ok"]
    html = (tmp_path / "rep" / "margin_report.html").read_text(encoding="utf-8")
    assert "PID, the loop that flies: every requirement met at every slice and break point" in html


def test_study_names_the_crossrange_schedule():
    from launchctl.apps.study import crossrange_text

    assert crossrange_text({"crossrange_omega_rad_s": 0.1}) == "0.1 rad/s"
    gg = {"crossrange_omega_rad_s": 0.1, "crossrange_schedule": [[140.0, 0.1], [170.0, 0.14], [180.0, 0.14],
                                                                  [190.0, 0.2]]}
    assert crossrange_text(gg) == "0.1 rad/s, 0.14 from 140-170 s, 0.2 from 180-190 s"


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_wind_alpha_matrices_equal_the_named_interconnect(path, veh, law):
    """The load-relief score's wind -> alpha transfer, assembled from the flown loop's
    matrices (the design's fast path), against python-control's named interconnect of the
    same loop (a second implementation, linearized numerically by python-control): the
    frequency responses agree to 1e-7 relative at four slices around max q (measured
    2e-10 to 2e-8, the interconnect's numerical linearization)."""
    from launchctl.verify.verification import default_schedule

    cfg = FlownLoopConfig.from_vehicle(veh)
    sched = default_schedule(law)
    w = 1j * S.TURBULENCE_OMEGA
    for i in (10, 15, 20, 25):
        sl = path.slices[i]
        g = sched.at(sl.data["t_s"])
        fast = np.asarray(S.wind_alpha_system(sl, law, g, cfg)(w)).ravel()
        ref = np.asarray(S.wind_alpha_interconnect(sl, law, g, cfg)(w)).ravel()
        err = np.abs(fast - ref) / np.maximum(np.abs(ref), 1e-12)
        assert float(err.max()) < 1e-7, (law, i, float(err.max()))


def test_wind_alpha_with_a_steady_wind_that_varies_with_altitude(veh):
    """With the vehicle file's steady wind on, alpha at the operating point depends on the
    altitude (the wind profile's gradient), a state the flown loop's matrices drop: the
    transfer then comes from the named interconnect, which keeps it (found by ``lvctl study``
    on a windy vehicle, which stopped with an error before)."""
    from launchctl.verify.verification import default_schedule

    windy = replace(veh, wind=replace(veh.wind, peak_speed_mps=30.0))
    p = linearize_path(windy, [55.0, 80.0], program=default_program())
    from launchctl.linear.linearize import LIN_OUTPUTS, LIN_STATES

    # the case: alpha reads the altitude (measured 2.0e-5 and 7.2e-6 rad/m)
    assert all(abs(np.asarray(sl.C)[LIN_OUTPUTS.index("alpha"), LIN_STATES.index("dz_E")]) > 1e-6 for sl in p.slices)
    cfg = FlownLoopConfig.from_vehicle(windy)
    sched = default_schedule("pid")
    w = 1j * S.TURBULENCE_OMEGA
    for sl in p.slices:
        g = sched.at(sl.data["t_s"])
        got = np.asarray(S.wind_alpha_system(sl, "pid", g, cfg)(w)).ravel()
        ref = np.asarray(S.wind_alpha_interconnect(sl, "pid", g, cfg)(w)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=0)
        assert S.wind_alpha_response(sl, "pid", g, cfg) is not None


def test_final_check_reusing_the_search_equals_a_fresh_analysis(design, veh):
    """The final check takes the pitch-plane break points from the path-gain search's
    passing candidate (the same loops: the load relief chosen after it enters only through
    the wind input). Every margin of every slice and break point must be what a fresh
    analysis of the final path gives, bit for bit (compared by repr, NaN included)."""
    from launchctl.design.flown import ALL_POINTS

    n_slices = len(design.path.slices)
    # 2 laws x every slice x the 4 pitch-plane points of the search (xi_cmd, phi_meas, p_meas, phi_ref)
    assert design.reused_margins == 2 * n_slices * len(S.CHANNEL_POINTS["x"])
    cfg = FlownLoopConfig.from_vehicle(veh)
    for law, fa in design.flown.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fresh = analyse_flown(design.path, design.schedules[law], MarginRequirements(), cfg,
                                  mimo=False, points=tuple(ALL_POINTS))
        for a, b in zip(fa.slices, fresh.slices, strict=True):
            for p in ALL_POINTS:
                assert repr(a.siso[p]) == repr(b.siso[p]), (law, a.t_s, p)
                assert a.verified[p] == b.verified[p], (law, a.t_s, p)
