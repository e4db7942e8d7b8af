"""Gain-schedule design, margin verification and the margin report (the design issue).

The expensive objects (the linear path of the default vehicle, the PID and UIR designs and
their report) are built once per module. Requirements (defaults of
:class:`~launchctl.design.requirements.MarginRequirements`, per slice and channel): gain
margins >= 6 dB on both sides, phase margin >= 30 deg, delay margin >= 100 ms, disk margin
alpha >= 0.5, nominal closed loop stable with a consistent Nyquist count.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from html import escape as html_escape

import numpy as np
import pytest

from launchctl.apps.cli import main
from launchctl.design.requirements import MarginRequirements
from launchctl.design.synthesis import LOOPS, analyse, design_pid, design_uir, worst_margins
from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule, load_gains, make_controller, save_gains
from launchctl.flight.guidance import default_program
from launchctl.flight.metrics import flight_metrics
from launchctl.flight.sim import simulate
from launchctl.linear.linearize import linearize_path
from launchctl.outputs.margin_report import (
    REPORT_FILES,
    failures,
    verdict_text,
    write_margin_report,
)

GM_REQ_DB = MarginRequirements().gain_margin_min_dB


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def path():
    return linearize_path()


@pytest.fixture(scope="module")
def designs(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"pid": design_pid(path), "uir": design_uir(path)}


@pytest.fixture(scope="module")
def report(path, designs, tmp_path_factory):
    from launchctl.vehicle.config import load_vehicle

    out = tmp_path_factory.mktemp("report")
    files = write_margin_report(out, path, designs, load_vehicle())
    return files


def _slice_index(path, what: str) -> int:
    q = [s.data["dynamic_pressure_Pa"] for s in path.slices]
    mach = np.array([s.data["mach"] for s in path.slices])
    return {"max_q": int(np.argmax(q)), "mach1": int(np.argmin(np.abs(mach - 1.0)))}[what]


def _scaled(sched: GainSchedule, params: tuple[int, ...], factor: float) -> GainSchedule:
    g = sched.gains.copy()
    for k in params:
        g[:, k, :] *= factor
    return GainSchedule(sched.t_s, g, sched.law)


def _analyse(path, sched):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyse(path, sched)


# ----------------------------------------------------------------------------- (a) designs pass
@pytest.mark.parametrize("law", ["pid", "uir"])
def test_design_meets_every_requirement_at_every_slice(path, designs, law):
    res = designs[law]
    n = len(path.slices)
    assert len(res.margins) == n * 3 and len(res.passes) == n * 3
    assert res.all_pass, verdict_text(path, res, law)
    for (i, lp), ps in res.passes.items():
        assert all(ps.values()), (i, lp, ps)
        m = res.margins[i, lp]
        assert m.closed_loop_stable and m.nyquist_consistent
        # Nyquist: Z = N + P = 0 (an aerodynamically unstable slice needs N = -P)
        assert m.nyquist_encirclements + m.open_loop_unstable_poles == 0
    # the worst lower (aero) margin is found in the high-dynamic-pressure window (where the
    # aerodynamic instability is; with the crossover at 4x the aero pole, clipped by the
    # servo, it is flat within 0.2 dB from 60 to 95 s) in a tilt channel, never in roll
    w = worst_margins(path, res)
    assert w["gain_margin_lower_dB"]["loop"] in ("x", "y")
    q = np.array([sl.data["dynamic_pressure_Pa"] for sl in path.slices])
    i_w = int(np.argmin(np.abs(path.times - w["gain_margin_lower_dB"]["t_s"])))
    assert q[i_w] >= 0.7 * q.max()
    for k, v in w.items():
        assert v["value"] is not None and math.isfinite(v["value"]), k


def test_report_says_all_requirements_met(path, designs, report):
    n = len(path.slices)
    assert set(report) >= {"html", "md", "json"}
    doc = json.loads(open(report["json"], encoding="utf-8").read())
    html = open(report["html"], encoding="utf-8").read()
    md = open(report["md"], encoding="utf-8").read()
    for law, name in (("pid", "PID"), ("uir", "UIR")):
        text = f"{name}: all requirements met at all {n} slices x 3 channels"
        assert doc["verdict"][law] == text
        assert doc["laws"][law]["verdict"] == text and doc["laws"][law]["all_pass"] is True
        assert text in html and text in md
        assert doc["laws"][law]["failures"] == {}
        # per slice and channel rows, worst margins as margin_rows / worst_margins give them
        assert len(doc["laws"][law]["rows"]) == 3 * n
        assert doc["laws"][law]["worst_margins"]["gain_margin_lower_dB"]["value"] == pytest.approx(
            worst_margins(path, designs[law])["gain_margin_lower_dB"]["value"])
        req_rows = {r["requirement"]: r for r in doc["laws"][law]["requirement_table"]}
        assert all(r["pass"] for r in req_rows.values())
        assert req_rows["delay_margin"]["unit"] == "ms" and req_rows["delay_margin"]["required_min"] == 100.0
    from launchctl.vehicle.config import load_vehicle

    assert doc["config_hash"] == load_vehicle().config_hash()
    assert doc["loop_config"] == {"delay_s": 0.02, "pade_order": 2}
    assert doc["requirements"] == MarginRequirements().to_dict()
    assert doc["versions"]["control"] and doc["versions"]["numpy"]
    assert [p["label"].split(" ")[0] for p in doc["operating_points"]] == ["lift-off", "Ma", "max", "burnout"]


def test_report_figures_exist_and_are_embedded(report):
    doc = json.loads(open(report["json"], encoding="utf-8").read())
    html = open(report["html"], encoding="utf-8").read()
    from pathlib import Path

    d = Path(report["dir"])
    names = doc["figures"]
    for must in ("margin_gm_lower.png", "margin_gm_upper.png", "margin_pm.png", "margin_dm.png",
                 "margin_disk.png", "bode_pid.png", "nyquist_pid.png", "bode_uir.png", "nyquist_uir.png",
                 "poles.png", "gains_pid.png", "gains_uir.png"):
        assert must in names
    for n in names:
        assert (d / n).stat().st_size > 20_000, n
    assert html.count('src="data:image/png;base64,') == len(names)


# ----------------------------------------------------------------------------- (b) bad gains
def test_uniform_gain_reduction_fails_lower_margin_exactly_around_max_q(path, designs, tmp_path):
    """kp, ki, kd all scaled by r = -6.5 dB: the loop is exactly r L.

    The controller is linear in (kp, ki, kd) (tf unchanged), so every gain margin shifts
    by exactly 6.5 dB: lower GM' = lower GM - 6.5 dB, upper GM' = upper GM + 6.5 dB. The
    lower (aerodynamic) margin is smallest where the destabilising moment M_alpha is
    largest, i.e. around max q (12.2-12.4 dB from 60 to 95 s with the flown-loop rule),
    and only in the tilt channels x and y: roll (z) has no aerodynamic moment and keeps
    its ~21 dB (set by the integrator on the rigid body). So the lower margin must fail
    exactly at the slices where the nominal one is below 6 + 6.5 dB, a contiguous window
    around max q in x and y, and nowhere else. (A cut that large also moves the crossover
    down, which costs phase and disk margin there; the upper margin only grows.)
    """
    nom = designs["pid"]
    r_db = 6.5
    bad = _analyse(path, _scaled(nom.schedule, (0, 1, 2), 10 ** (-r_db / 20)))
    n = len(path.slices)
    for i in range(n):
        for lp in LOOPS:
            a, b = nom.margins[i, lp], bad.margins[i, lp]
            assert b.gain_margin_lower_dB == pytest.approx(a.gain_margin_lower_dB - r_db, abs=1e-6)
            assert b.gain_margin_upper_dB == pytest.approx(a.gain_margin_upper_dB + r_db, abs=1e-6)
    expected = {(i, lp) for i in range(n) for lp in LOOPS
                if nom.margins[i, lp].gain_margin_lower_dB - r_db < GM_REQ_DB}
    got = {(i, lp) for (i, lp), ps in bad.passes.items() if not ps["gain_margin_lower"]}
    assert got == expected
    assert got, "the -2 dB case should fail somewhere"
    fail_slices = sorted({i for i, _ in got})
    assert {lp for _, lp in got} == {"x", "y"}
    assert {i for i, lp in got if lp == "x"} == {i for i, lp in got if lp == "y"}
    assert fail_slices == list(range(fail_slices[0], fail_slices[-1] + 1))  # contiguous
    assert _slice_index(path, "max_q") in fail_slices and _slice_index(path, "mach1") in fail_slices
    assert 0 not in fail_slices and n - 1 not in fail_slices
    # the upper margin and the delay margin still hold everywhere, the loop stays stable
    for ps in bad.passes.values():
        assert ps["gain_margin_upper"] and ps["delay_margin"]
        assert ps["closed_loop_stable"] and ps["nyquist_consistent"]
    assert not bad.all_pass

    # the report says so, and where (written over a stale report: refused, then forced)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "margin_report.json").write_text("{}")
    with pytest.raises(ConfigError, match=r"margin_report.json' exists; pass --force \(force=True in Python\)"):
        write_margin_report(tmp_path / "bad", path, {"pid": bad})
    files = write_margin_report(tmp_path / "bad", path, {"pid": bad}, force=True)
    doc = json.loads(open(files["json"], encoding="utf-8").read())
    assert doc["all_pass"]["pid"] is False
    fl = doc["laws"]["pid"]["failures"]
    assert fl["gain_margin_lower"] == {"x": fail_slices, "y": fail_slices}
    assert set(fl) <= {"gain_margin_lower", "disk_margin", "phase_margin"}
    v = doc["verdict"]["pid"]
    t0, t1 = (path.slices[k].data["t_s"] for k in (fail_slices[0], fail_slices[-1]))
    assert v.startswith("PID: requirements NOT met at ")
    assert (f"lower gain margin >= 6 dB fails in channels x, y at t = {t0:.2f}-{t1:.2f} s "
            f"(slices {fail_slices[0]}-{fail_slices[-1]})") in v
    html = open(files["html"], encoding="utf-8").read()
    assert html_escape(v) in html
    req = {r["requirement"]: r for r in doc["laws"]["pid"]["requirement_table"]}
    assert req["gain_margin_lower"]["pass"] is False
    assert req["gain_margin_lower"]["n_fail"] == len(got)
    assert req["gain_margin_lower"]["worst"] < GM_REQ_DB
    assert req["gain_margin_upper"]["pass"] is True


def test_reduced_kp_fails_lower_margin_around_max_q_only(path, designs):
    """kp x 0.4 (ki, kd unchanged).

    The lower margin is read at the low phase crossover, where the controller's gain is
    dominated by kp (ki/w is small next to kp there and 90 deg out of phase; kd w is small
    next to kp at that frequency): |L| drops there by a little less than
    20 log10(1/0.4) = 8.0 dB. So the lower margin fails where the nominal one is below
    about 12-14 dB, i.e. around max q in x and y; roll (~21 dB nominal) and the thin-air
    slices keep passing.
    """
    nom = designs["pid"]
    bad = _analyse(path, _scaled(nom.schedule, (0,), 0.4))
    n = len(path.slices)
    full = 20 * math.log10(1 / 0.4)
    for i in range(n):
        for lp in LOOPS:
            drop = nom.margins[i, lp].gain_margin_lower_dB - bad.margins[i, lp].gain_margin_lower_dB
            assert 0.8 * full < drop <= full + 1e-9, (i, lp, drop)
    fl = failures(path, bad)
    assert set(fl) == {"gain_margin_lower"}
    assert set(fl["gain_margin_lower"]) == {"x", "y"}
    fx = fl["gain_margin_lower"]["x"]
    assert fx == fl["gain_margin_lower"]["y"] and fx == list(range(fx[0], fx[-1] + 1))
    assert _slice_index(path, "max_q") in fx and _slice_index(path, "mach1") in fx
    for i in range(n):
        g0 = nom.margins[i, "x"].gain_margin_lower_dB
        if g0 < GM_REQ_DB + 0.8 * full:
            assert i in fx
        if g0 >= GM_REQ_DB + full:
            assert i not in fx
    assert 0 not in fx and n - 1 not in fx


def test_reduced_rate_gain_fails_phase_margin_everywhere(path, designs):
    """kd x 0.5: the rate (derivative) gain provides the phase lead at crossover.

    Every slice is designed to a 50 deg phase margin at its crossover (2-3 rad/s), where
    the plant is nearly a double integrator (-180 deg) and the lead comes from the kd omega
    term. Halving kd removes about 20 deg of lead and lowers the crossover, where the
    integrator's lag is larger: the phase margin falls below 30 deg at every slice and in
    every channel. (A 40 % cut is not enough with the flown-loop rule, whose integral
    corner 0.07 w_c costs less phase: it fails 40 of the 150 slice-channels.)
    """
    bad = _analyse(path, _scaled(designs["pid"].schedule, (2,), 0.5))
    assert all(not ps["phase_margin"] for ps in bad.passes.values())
    assert all(ps["closed_loop_stable"] for ps in bad.passes.values())
    v = verdict_text(path, bad, "pid")
    n = len(path.slices)
    assert (f"phase margin >= 30 deg fails in channels x, y, z at t = {path.slices[0].data['t_s']:.2f}-"
            f"{path.slices[-1].data['t_s']:.2f} s (slices 0-{n - 1})") in v


# ----------------------------------------------------------------------------- (c) nonlinear flight
@pytest.mark.parametrize("law", ["pid", "uir"])
def test_designed_schedule_meets_tracking_requirements_in_6dof(designs, law):
    r = simulate(controller=make_controller(law, designs[law].schedule, 0.14), guidance=default_program(),
                 disturbances="all", seed=1)
    assert r.success, r.message
    m = flight_metrics(r)
    assert m["max_angle_error_deg"] < 0.5
    assert m["rms_angle_error_deg"] < 0.1
    assert m["max_abs_x_m"] < 0.3
    assert m["max_lift_N"] < 5000.0
    assert m["saturation_fraction"] == 0.0


# ----------------------------------------------------------------------------- (d) bad input
def _gains_doc(designs, tmp_path) -> dict:
    p = tmp_path / "good.json"
    save_gains(designs["pid"].schedule, p)
    return json.loads(p.read_text())


def _write(tmp_path, name, doc) -> str:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return str(p)


def test_gains_file_missing_channel_slice_or_negative(designs, tmp_path):
    doc = _gains_doc(designs, tmp_path)
    no_y = json.loads(json.dumps(doc))
    del no_y["loops"]["y"]
    with pytest.raises(ConfigError, match=r"gains\.loops\.y is missing"):
        load_gains(_write(tmp_path, "no_y.json", no_y))
    short = json.loads(json.dumps(doc))
    short["loops"]["x"]["kp"] = short["loops"]["x"]["kp"][:-1]  # one slice missing
    with pytest.raises(ConfigError, match=r"gains\.x\.kp must be a list of \d+ values"):
        load_gains(_write(tmp_path, "short.json", short))
    short_t = json.loads(json.dumps(doc))
    short_t["t_s"] = short_t["t_s"][:10]  # slice times missing
    with pytest.raises(ConfigError, match="one per time"):
        load_gains(_write(tmp_path, "short_t.json", short_t))
    no_kd = json.loads(json.dumps(doc))
    del no_kd["loops"]["z"]["kd"]
    with pytest.raises(ConfigError, match=r"gains\.z\.kd is missing"):
        load_gains(_write(tmp_path, "no_kd.json", no_kd))
    neg = json.loads(json.dumps(doc))
    neg["loops"]["x"]["kp"][3] = -0.5
    with pytest.raises(ConfigError, match=r"gains\.x\.kp must be >= 0"):
        load_gains(_write(tmp_path, "neg.json", neg))
    with pytest.raises(ConfigError, match=r"gains\.y\.mu must be > 0"):
        g = designs["uir"].schedule.gains.copy()
        g[1, 3, 0] = -1e-3
        GainSchedule(designs["uir"].schedule.t_s, g, "uir")


@pytest.mark.parametrize("bad, msg", [
    ({"phase_margin_min_deg": 0.5}, "looks like radians"),
    ({"delay_margin_min_s": 100}, r"milliseconds\? 100 ms = 0\.1"),
    ({"delay_margin_min_ms": 100}, r"requirements\.delay_margin_min_ms is not a known key"),
    ({"gain_margin_min_dB": 2.0 ** 10}, "must be in dB"),
    ({"disk_alpha_min": -0.5}, r"requirements\.disk_alpha_min"),
])
def test_requirements_in_wrong_units(tmp_path, bad, msg):
    with pytest.raises(ConfigError, match=msg):
        MarginRequirements.from_dict(bad)
    with pytest.raises(ConfigError, match=msg):
        MarginRequirements.load(_write(tmp_path, "req.json", {"requirements": bad}))


def _one_line_exit_2(capsys, argv, contains):
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("lvctl: ") and contains in lines[0], lines[0]


def test_cli_margins_bad_gains_and_requirements_exit_2(designs, path, tmp_path, capsys):
    doc = _gains_doc(designs, tmp_path)
    del doc["loops"]["y"]
    bad = _write(tmp_path, "bad.json", doc)
    _one_line_exit_2(capsys, ["margins", "--gains", bad, "--path", "/nonexistent.npz"], "gains.loops.y is missing")
    neg = _gains_doc(designs, tmp_path)
    neg["loops"]["z"]["ki"][0] = -1.0
    _one_line_exit_2(capsys, ["margins", "--gains", _write(tmp_path, "neg.json", neg)], "gains.z.ki must be >= 0")
    npz = tmp_path / "p.npz"
    path.save(npz)
    good = str(tmp_path / "good.json")
    req = _write(tmp_path, "req.json", {"delay_margin_min_s": 100})
    _one_line_exit_2(capsys, ["margins", "--gains", good, "--path", str(npz), "--requirements", req],
                     "delay_margin_min_s must be in s")


def test_report_refuses_to_overwrite_and_rejects_bad_results(path, designs, report):
    from pathlib import Path

    d = Path(report["dir"])
    with pytest.raises(ConfigError, match="margin_report.json' exists"):
        write_margin_report(d, path, designs)
    with pytest.raises(ConfigError, match="unknown law 'lqr'"):
        write_margin_report(d / "x", path, {"lqr": designs["pid"]})
    with pytest.raises(ConfigError, match="holds a 'pid' gain schedule"):
        write_margin_report(d / "x", path, {"uir": designs["pid"]})
    with pytest.raises(ConfigError, match="results must map"):
        write_margin_report(d / "x", path, {})
    longer = type(path)([*path.slices, path.slices[-1]], path.meta)  # not the analysed path
    with pytest.raises(ConfigError, match=f"no margins for slice {len(path.slices)} "):
        write_margin_report(d / "x", longer, designs)
    assert not (d / "x").exists()


# ----------------------------------------------------------------------------- (e) CLI end to end
def test_cli_design_then_margins_report(path, designs, tmp_path, capsys):
    npz = tmp_path / "path.npz"
    path.save(npz)
    g = tmp_path / "gains_pid.json"
    # the flown-loop rule (f = 4, corner 0.07) on the shipped guidance meets the requirements
    # on the loop that flies and on the attitude loop alone: exit 0 (the margins issue's
    # design, which met them alone only, is the exit-1 case in tests/test_flown.py)
    assert main(["design", "--controller", "pid", "--out", str(g), "--path", str(npz)]) == 0
    saved = json.loads(g.read_text())
    assert saved["all_pass"] is True and saved["alone_all_pass"] is True and saved["verdict_from"] == "flown"
    sched = load_gains(g)
    assert sched.law == "pid"
    np.testing.assert_allclose(sched.gains, designs["pid"].schedule.gains, rtol=1e-12)
    np.testing.assert_allclose(sched.t_s, designs["pid"].schedule.t_s)
    rep = tmp_path / "report"
    capsys.readouterr()
    # the attitude loop alone (the old view) meets every requirement ...
    assert main(["margins", "--gains", str(g), "--path", str(npz), "--report", str(rep), "--json",
                 "--view", "alone"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["all_pass"] is True and out["verdict_from"] == "alone"
    for k, name in (("json", REPORT_FILES[0]), ("md", REPORT_FILES[1]), ("html", REPORT_FILES[2])):
        assert out["report"][k] == str(rep / name) and (rep / name).stat().st_size > 0
    html = (rep / "margin_report.html").read_text(encoding="utf-8")
    # self-contained: every src is a data: URI, no external stylesheet, script or link
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)["']""", html, flags=re.I)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    hrefs = re.findall(r"""\bhref\s*=\s*["']([^"']*)["']""", html, flags=re.I)
    assert all(h.startswith("#") for h in hrefs)
    assert "<link" not in html.lower() and "<script" not in html.lower() and "url(" not in html.lower()
    assert f"PID: all requirements met at all {len(path.slices)} slices x 3 channels" in html
    md = (rep / "margin_report.md").read_text(encoding="utf-8")
    for png in re.findall(r"\]\(([^)]+\.png)\)", md):
        assert (rep / png).exists()
    # ... and the loop that flies (the default view, guidance closed) too: exit 0, a complete report
    rep2 = tmp_path / "report_flown"
    assert main(["margins", "--gains", str(g), "--path", str(npz), "--report", str(rep2), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["all_pass"] is True and out["verdict_from"] == "flown"
    html2 = (rep2 / "margin_report.html").read_text(encoding="utf-8")
    assert "PID, the loop that flies: every requirement met at every slice and break point" in html2
    assert "Attitude loop alone (each channel broken alone, reference held): PID: all requirements met" in html2
    # a second report into the same folder needs --force (tested with force=True above)
    _one_line_exit_2(capsys, ["margins", "--gains", str(g), "--path", str(npz), "--report", str(rep)],
                     "margin_report.json' exists")


def test_design_takes_the_nozzle_from_the_path_not_from_angara_defaults(path):
    """The servo bandwidth and the UIR gain cap come from the vehicle recorded in the path
    (issue 15: they were Angara's 25 rad/s and 0.14 rad as default arguments)."""
    from launchctl.linear.linearize import LinearPath
    from launchctl.vehicle.config import load_vehicle

    short = path.slices[10:13]
    rec = path.meta["nozzle"]
    veh = load_vehicle()
    assert rec == {"servo_bandwidth_rad_s": veh.nozzle.servo_bandwidth_rad_s,
                   "max_deflection_rad": veh.nozzle.max_deflection_rad}
    other = LinearPath(short, meta={**path.meta, "nozzle": {"servo_bandwidth_rad_s": 6.0,
                                                            "max_deflection_rad": 0.05}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = design_pid(other).schedule.gains
        want = design_pid(LinearPath(short, meta=path.meta), servo_bandwidth_rad_s=6.0).schedule.gains
        np.testing.assert_array_equal(got, want)
        assert not np.allclose(got, design_pid(LinearPath(short, meta=path.meta)).schedule.gains)
        k = design_uir(other).schedule.gains[:, 2, :]
        assert k.max() <= 0.05 + 1e-15  # the switching gain capped at the recorded limit
    bare = LinearPath(short, meta={k: v for k, v in path.meta.items() if k != "nozzle"})
    with pytest.raises(ConfigError, match="servo_bandwidth_rad_s: not given"):
        design_pid(bare)
    with pytest.raises(ConfigError, match="max_deflection_rad: not given"):
        design_uir(bare, servo_bandwidth_rad_s=25.0)
    with pytest.raises(ConfigError, match="servo_bandwidth_rad_s must be a finite number > 0"):
        design_pid(bare, servo_bandwidth_rad_s=-1.0)
