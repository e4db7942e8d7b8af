"""Campaign semantics (issue 18, "Campaign semantics").

* A dispersion draw outside the vehicle's valid range (the CG beyond the vehicle, an initial
  pitch beyond 90 deg) is stored as a failed run with status ``invalid_draw`` and a message
  naming the drawn parameter and the rule; the campaign goes on, a resume skips it, a replay
  reproduces it. Before, the first such draw aborted the campaign (exit 2) with no record.
* A diverged run's null (non-finite) metrics never raise inside the requirement checks:
  ``VerificationRequirements.check`` fails the requirement instead (before: TypeError in
  ``verify`` and inside a campaign run, with a wind peak of 1e300 m/s).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from cli_run import run_cli as _cli

from launchctl.campaign import CampaignStore
from launchctl.flight.guidance import BurnoutTarget
from launchctl.verify.verification import VerificationRequirements


def _records(path):
    with CampaignStore.open(path) as st:
        return list(st.runs())


# ------------------------------------------------------------------ the requirement checks
def _good_metrics() -> dict:
    m = {f"{k}_angle_error_{a}_deg": 0.1 for k in ("max", "rms") for a in ("psi", "theta", "phi")}
    m.update(max_alpha_deg=1.0, max_qalpha_Pa_deg=1.0e4, max_lift_N=1.0e3, saturation_fraction=0.0,
             max_nozzle_angle_deg=1.0, max_abs_x_m=10.0, burnout_altitude_m=120_000.0,
             burnout_flight_path_angle_deg=20.0, success=True, min_mach=0.0, max_mach=13.8,
             aero_table_mach_min=0.0, aero_table_mach_max=30.0)
    return m


#: which requirement each metric decides
_DECIDES = {"max_angle_error_theta_deg": "attitude_error_max", "rms_angle_error_phi_deg": "attitude_error_rms",
            "max_alpha_deg": "alpha", "max_qalpha_Pa_deg": "qalpha", "max_lift_N": "lift",
            "saturation_fraction": "nozzle_saturation", "max_nozzle_angle_deg": "nozzle_saturation",
            "max_abs_x_m": "out_of_plane", "burnout_altitude_m": "burnout_target",
            "burnout_flight_path_angle_deg": "burnout_target", "success": "completed",
            "max_mach": "aero_table_covers_flight", "aero_table_mach_max": "aero_table_covers_flight"}


@pytest.mark.parametrize("bad", [None, math.nan, math.inf, "n/a", "missing"])
@pytest.mark.parametrize("key", sorted(_DECIDES))
def test_check_fails_a_null_metric_instead_of_raising(key, bad):
    req = VerificationRequirements.dispersed()
    tgt = BurnoutTarget()
    dmax = math.radians(8.0)
    good = req.check(_good_metrics(), tgt, dmax)
    assert all(good.values()), good
    m = _good_metrics()
    if bad == "missing":
        del m[key]
    else:
        m[key] = bad
    got = req.check(m, tgt, dmax)
    assert set(got) == set(good)
    assert got[_DECIDES[key]] is False
    assert all(v for k, v in got.items() if k != _DECIDES[key]), got


def test_check_of_no_metrics_fails_everything():
    got = VerificationRequirements().check({}, BurnoutTarget(), 0.1)
    assert len(got) == 10 and not any(got.values())


def test_verify_of_a_diverging_flight_exits_1_with_fail_lines(capsys, monkeypatch):
    import launchctl.vehicle.config

    # the range rule refuses a 1e300 m/s wind at load (exit 2); lifted here, it diverges the flight
    import launchctl.vehicle.dispersions

    monkeypatch.delitem(launchctl.vehicle.config.RANGES, "wind.peak_speed_mps")
    monkeypatch.delitem(launchctl.vehicle.dispersions.MAX_WIDTH, "wind_peak")  # and of its width
    rc, out, err = _cli(capsys, ["verify", "--controller", "pid", "--set", "wind.peak_speed_mps=1e300"])
    assert rc == 1, (rc, err[-2000:])
    assert "Traceback" not in err and "internal error" not in err, err
    assert "FAIL completed: status diverged" in out
    assert "FAIL lift: n/a kN > 5 kN" in out
    assert "VERIFICATION FAILED: 2 of 2 runs" in out


def test_campaign_of_diverging_runs_records_them(tmp_path, capsys, monkeypatch):
    import launchctl.vehicle.config

    # without the range rules of wind.peak_speed_mps and of the wind_peak width the 1e300 m/s
    # draws are flown (and diverge); with them the width is refused, and a draw beyond the
    # range is an invalid draw (tests below)
    import launchctl.vehicle.dispersions

    monkeypatch.delitem(launchctl.vehicle.config.RANGES, "wind.peak_speed_mps")
    monkeypatch.delitem(launchctl.vehicle.dispersions.MAX_WIDTH, "wind_peak")  # and of its width
    store = tmp_path / "div.db"
    rc, out, err = _cli(capsys, ["montecarlo", "run", "--runs", "2", "--store", str(store), "--quiet", "--json",
                                 "--set", "dispersions.wind_peak.sigma3=1e300"])
    assert rc == 1, (rc, err[-2000:])
    assert json.loads(out)["summary"]["status_counts"] == {"diverged": 2}
    for rec in _records(store):
        assert rec.status == "diverged"
        assert rec.metrics["draw.wind_peak"] > 1e290
        assert rec.metrics["max_lift_N"] is None  # non-finite: null, not NaN
        assert rec.passes["lift"] is False and rec.passes["completed"] is False


# ------------------------------------------------------------------ invalid draws
def test_cg_beyond_the_vehicle_is_an_invalid_draw_and_the_campaign_goes_on(tmp_path, capsys):
    store = tmp_path / "cg.db"
    argv = ["montecarlo", "run", "--runs", "3", "--store", str(store), "--quiet", "--json",
            "--set", "dispersions.cg_station.sigma3=100"]  # 3-sigma 100 m (the largest) on a 41 m vehicle
    rc, out, err = _cli(capsys, argv)
    assert rc == 1, (rc, err[-2000:])  # the invalid runs fail every requirement; no abort (exit 2)
    s = json.loads(out)["summary"]
    assert s["n_done"] == 3
    recs = _records(store)
    assert [r.index for r in recs] == [0, 1, 2]
    from launchctl.vehicle.config import load_vehicle

    veh = load_vehicle()
    L, cg0 = veh.geometry.length_m, veh.mass.structure_cg_m
    invalid = [r for r in recs if r.status == "invalid_draw"]
    assert invalid, [r.status for r in recs]  # seed 1: runs 1 and 2
    for r in recs:
        cg = cg0 + r.metrics["draw.cg_station"]
        if r.status == "invalid_draw":
            assert not 0 < cg <= L, cg  # the rule the draw broke
            msg = r.metrics["message"]
            assert msg.startswith(f"invalid draw: draw.cg_station = {r.metrics['draw.cg_station']:.6g} m gives "
                                  "mass.structure_cg_m must be "), msg
            assert ("<= geometry.length_m" in msg) if cg > L else ("> 0" in msg), msg
            assert not any(r.passes.values()) and len(r.passes) == 10
            assert all(r.metrics[k] is None for k in ("max_alpha_deg", "max_lift_N", "burnout_altitude_m"))
            assert not r.histories
        else:
            assert 0 < cg <= L and r.status != "invalid_draw"
    assert s["status_counts"]["invalid_draw"] == len(invalid)
    # a resume finds nothing pending: the invalid draws are not run again
    rc, out, err = _cli(capsys, [*argv, "--resume"])
    assert rc == 1, err
    s2 = json.loads(out)["summary"]
    assert s2["n_new"] == 0 and s2["n_skipped"] == 3 and s2["status_counts"] == s["status_counts"]
    # a replay of an invalid draw reproduces it bit for bit (and fails its requirements: exit 1)
    rc, out, err = _cli(capsys, ["montecarlo", "replay", str(store), "--run", str(invalid[0].index), "--json"])
    assert rc == 1, err
    doc = json.loads(out)
    assert doc["identical"] is True and doc["status"] == "invalid_draw"


def test_initial_attitude_beyond_90_deg_is_an_invalid_draw(tmp_path):
    from launchctl.campaign import run_campaign
    from launchctl.verify.montecarlo import INVALID_DRAW, campaign_config, run_one

    cfg = campaign_config("pid", vehicle_set=["dispersions.initial_attitude.sigma3=6"])  # rad: sigma 115 deg
    store = tmp_path / "att.db"
    s = run_campaign(run_one, cfg, n_runs=2, campaign_seed=1, store_path=store, quiet=True)
    assert s.n_done == 2  # run 1 draws theta0 = 133 deg; the campaign did not stop there
    recs = {r.index: r for r in _records(store)}
    for r in recs.values():
        theta = math.degrees(r.metrics["draw.initial_attitude[1]"])
        assert (r.status == INVALID_DRAW) == (abs(theta) >= 90.0), (r.status, theta)
    bad = [r for r in recs.values() if r.status == INVALID_DRAW]
    assert [r.index for r in bad] == [1]
    msg = bad[0].metrics["message"]
    assert msg.startswith("invalid draw: draw.initial_attitude = [") and " rad gives euler0 theta must be inside " \
        "(-90, 90) deg, got 132.7" in msg, msg
    # the valid run was flown (it has a real status and histories)
    assert recs[0].status != INVALID_DRAW and np.isfinite(recs[0].wall_s)


def test_frequency_domain_study_records_an_invalid_draw_and_goes_on():
    """The frequency-domain Monte Carlo meets the same draws as a campaign: an invalid one
    (here the CG beyond the vehicle) is a failed model with its message, the others are
    analysed, and the worst margins are over the analysed models."""
    from launchctl.vehicle.config import load_vehicle
    from launchctl.verify.montecarlo import INVALID_DRAW, frequency_mc

    veh = load_vehicle(overrides=["dispersions.cg_station.sigma3=100"])
    res = frequency_mc("pid", 3, 1, vehicle=veh, times=[86.31])
    st = [r["status"] for r in res["runs"]]
    assert INVALID_DRAW in st and "ok" in st, st  # seed 1: the same draws as the campaign above
    assert res["status_counts"][INVALID_DRAW] == st.count(INVALID_DRAW)
    for r in res["runs"]:
        if r["status"] == INVALID_DRAW:
            assert r["worst"] is None and r["all_pass"] is False
            assert r["message"].startswith("invalid draw: mass.structure_cg_m must be "), r["message"]
        else:
            assert math.isfinite(r["worst"]["gain_margin_lower_dB"]["value"])
    ok = [r for r in res["runs"] if r["status"] == "ok"]
    w = res["worst"]["gain_margin_lower_dB"]
    assert w["value"] == min(r["worst"]["gain_margin_lower_dB"]["value"] for r in ok)
    assert w["run"] in [r["index"] for r in ok]
    assert res["pass_fraction"] <= len(ok) / 3
