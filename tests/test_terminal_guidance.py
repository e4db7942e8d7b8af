"""Closed-loop terminal guidance (``GravityTurn.terminal_*``, compiled in ``fcs.guidance_ref``).

Where the reference numbers come from:

* the burnout target and its tolerances (120 km, 20 deg; 1 km, 0.2 deg): ``BurnoutTarget``
  defaults, the requirement of the terminal-guidance issue (99 % of dispersed runs);
* the dispersion sizes (thrust 3 %, flow 2 %, structure 2 %, cd0 10 %, 3-sigma): the
  ``[dispersions]`` table of ``launchctl/data/angara12.toml``, applied as
  ``launchctl.vehicle.dispersions.apply`` does (a fraction multiplies by ``1 + d``);
* the open-loop misses the term must remove: the sensitivities measured with the shipped
  program and quoted in the issue (thrust +1 % -> +4.17 km, +0.31 deg; flow +1 % -> -1.2 km,
  +0.26 deg; structure +1 % -> -1.4 km, -0.12 deg), checked here to within 25 % on the
  term-off flights so that the test proves the feedback does the work;
* the attitude-tracking requirements: ``launchctl.verify.verification.VerificationRequirements``
  defaults (max 0.5 deg, RMS 0.1 deg, lift 5 kN above 1 kPa, |X| 0.3 m);
* the combined corners "rss": all three mass/thrust parameters at once on the 3-sigma
  ellipsoid (each 3-sigma / sqrt(3)), in the worst directions; "corner_hi" is every one at
  its full 3-sigma (beyond 3-sigma in combination). The full-3-sigma low-thrust corner with
  +10 % drag is out of the term's authority (see docs/guidance_and_control.md, Sec. 2b)
  and is not claimed here.
"""

from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from launchctl.core import fcs
from launchctl.errors import ConfigError
from launchctl.flight.guidance import (
    BurnoutTarget,
    GravityTurn,
    burnout_state,
    default_program,
    fly_nominal,
    target_gravity_turn,
)
from launchctl.vehicle.config import load_vehicle

TGT = BurnoutTarget()
ALT_TOL = TGT.altitude_tol_m          # 1 km
FPA_TOL = TGT.fpa_tol_deg             # 0.2 deg
R3 = 1.0 / math.sqrt(3.0)


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


# a version-1 program file, written before the terminal guidance (the design the margins
# issue diagnosed)
V1_PROGRAM = Path(__file__).parent / "data" / "margins_issue" / "pitch_program.json"


@pytest.fixture(scope="module")
def prog_off():
    """The shipped program (the joint design's guidance gains) with the term switched off."""
    return replace(default_program(), terminal_gain=0.0)


@pytest.fixture(scope="module")
def prog_on(veh, prog_off):
    """The shipped program: the term is on in it (``lvctl design``, regenerate_defaults)."""
    p = default_program()
    assert p.terminal_guidance
    return p


def dispersed(v, thrust=0.0, flow=0.0, structure=0.0, cd0=0.0):
    """The vehicle with the fractions applied as launchctl.vehicle.dispersions.apply does."""
    e, m, a = v.engine, v.mass, v.adjust
    v = replace(v, engine=replace(e, thrust_sl_N=e.thrust_sl_N * (1 + thrust), thrust_vac_N=e.thrust_vac_N * (1 + thrust)))
    v = replace(v, mass=replace(m, propellant_flow_kgps=m.propellant_flow_kgps * (1 + flow),
                                structure_mass_kg=m.structure_mass_kg * (1 + structure)))
    return replace(v, adjust=replace(a, cd0_scale=a.cd0_scale * (1 + cd0)))


def miss(r):
    b = burnout_state(r)
    return b["altitude_m"] - TGT.altitude_m, b["flight_path_angle_deg"] - TGT.flight_path_angle_deg


# name -> (dispersion, issue's sensitivity prediction of the term-off miss (km, deg) or None)
CASES = {
    "thrust+3%": (dict(thrust=0.03), (3 * 4.17, 3 * 0.31)),
    "thrust-3%": (dict(thrust=-0.03), (-3 * 4.17, -3 * 0.31)),
    "flow+2%": (dict(flow=0.02), (-2 * 1.2, 2 * 0.26)),
    "flow-2%": (dict(flow=-0.02), (2 * 1.2, -2 * 0.26)),
    "structure+2%": (dict(structure=0.02), (-2 * 1.4, -2 * 0.12)),
    "structure-2%": (dict(structure=-0.02), (2 * 1.4, 2 * 0.12)),
    "cd0+10%": (dict(cd0=0.10), None),
    "rss_high_energy": (dict(thrust=0.03 * R3, flow=-0.02 * R3, structure=-0.02 * R3), None),
    "rss_low_energy": (dict(thrust=-0.03 * R3, flow=0.02 * R3, structure=0.02 * R3), None),
    "rss_low_energy_drag": (dict(thrust=-0.015, flow=0.01, structure=0.01, cd0=0.05), None),
    "thrust+3%_flow+2%": (dict(thrust=0.03, flow=0.02), None),
    "thrust-3%_flow-2%": (dict(thrust=-0.03, flow=-0.02), None),
    "corner_hi": (dict(thrust=0.03, flow=-0.02, structure=-0.02), None),
}


# ------------------------------------------------------------------ nominal
def test_nominal_with_term_on_meets_target(veh, prog_on):
    r = fly_nominal(prog_on, veh)
    assert r.success
    dh, dg = miss(r)
    assert abs(dh) <= ALT_TOL and abs(dg) <= FPA_TOL, (dh, dg)
    # on the nominal vehicle the predictor has (almost) nothing to correct: the term moves
    # the burnout by far less than the tolerance from the targeted program's
    dh0, dg0 = miss(fly_nominal(default_program(), veh))
    assert abs(dh - dh0) < 0.05 * ALT_TOL and abs(dg - dg0) < 0.05 * FPA_TOL


def test_nominal_term_has_nothing_to_correct(veh, prog_on, prog_off):
    """With the calibration (the predictor's own errors along the targeted flight), the
    term-on nominal flight flies the targeted pitch program: its reference stays within
    0.02 deg of the term-off flight's, and the uncorrected predicted errors it reports
    (telemetry in gparams) are far below the tolerance at the freeze."""
    r_on = fly_nominal(prog_on, veh)
    r_off = fly_nominal(prog_off, veh)
    assert r_on.t.shape == r_off.t.shape
    assert np.max(np.abs(np.degrees(r_on.ref[:, 2] - r_off.ref[:, 2]))) < 0.02
    g = r_on.meta["gparams_end"]
    t0 = fcs.terminal_offset(g)
    assert t0 > 0 and math.isfinite(g[t0 + fcs.T_TS]) and math.isfinite(g[t0 + fcs.T_TF])
    assert abs(g[t0 + fcs.T_EH]) < 0.02 * ALT_TOL and abs(math.degrees(g[t0 + fcs.T_EG])) < 0.02 * FPA_TOL
    # the terminal start (q below terminal_q_Pa after max q) and the freeze (t_go <= freeze_s)
    assert 110.0 < g[t0 + fcs.T_TS] < 140.0
    assert g[t0 + fcs.T_TF] == pytest.approx(veh.burn_time_s - prog_on.terminal_freeze_s, abs=0.02)
    # time to go from the gauge: the burn ends at depletion
    for tt in (130.0, 180.0, 230.0):
        i = int(np.searchsorted(r_on.t, tt))
        tgo, _, _ = fcs.terminal_time_to_go(g, t0, float(r_on.t[i]), r_on.aux[i])
        assert tgo == pytest.approx(veh.burn_time_s - r_on.t[i], abs=0.05)


# ------------------------------------------------------------------ dispersions
@pytest.mark.parametrize("name", list(CASES))
def test_dispersion_met_by_feedback(name, veh, prog_on):
    kw, predicted = CASES[name]
    v = dispersed(veh, **kw)
    # term off: the program on which the issue measured the sensitivities (shipped before the
    # joint design: path gain 1.5; the designed path gain 3 alone already halves the angle
    # misses, so the open-loop numbers are those of the program they were measured on)
    r_off = fly_nominal(GravityTurn.load(V1_PROGRAM), v)
    r_on = fly_nominal(prog_on, v)
    assert r_off.success and r_on.success
    dh_off, dg_off = miss(r_off)
    dh_on, dg_on = miss(r_on)
    e_off = max(abs(dh_off) / ALT_TOL, abs(dg_off) / FPA_TOL)
    e_on = max(abs(dh_on) / ALT_TOL, abs(dg_on) / FPA_TOL)
    # term on: within 1 km and 0.2 deg
    assert abs(dh_on) <= ALT_TOL and abs(dg_on) <= FPA_TOL, (name, dh_on, dg_on)
    # term off: the same vehicle misses by more (cd0 +10 % alone is within tolerance even
    # open loop: 0.75 km, 0.06 deg; every other case is outside it)
    assert e_off > 3.0 * e_on, (name, e_off, e_on)
    if name != "cd0+10%":
        assert e_off > 1.0, (name, dh_off, dg_off)
    if predicted is not None:
        assert dh_off / 1000.0 == pytest.approx(predicted[0], rel=0.25), name
        assert dg_off == pytest.approx(predicted[1], rel=0.25), name


def test_reference_rates_stay_gentle(veh, prog_on):
    """An outer loop: on the hardest single case (thrust -3 %) the commanded pitch rate stays
    below 1 deg/s (the attitude loops close at 2-5 rad/s) and the alpha above 1 kPa below
    the dispersed requirement's 10 deg."""
    r = fly_nominal(prog_on, dispersed(veh, thrust=-0.03))
    i = r.t > 100.0
    assert np.max(np.abs(np.degrees(r.ref[i, 5]))) < 1.0
    assert np.max(np.abs(np.degrees(np.gradient(r.ref[i, 2], r.t[i])))) < 1.0
    dense = r.aux[:, 2] > 1000.0
    assert np.degrees(np.max(np.abs(r.aux[dense, 0]))) < 10.0


# ------------------------------------------------------------------ attitude tracking
@pytest.mark.parametrize("law", ["pid", "uir"])
def test_verification_with_every_disturbance_passes(law, prog_on):
    from launchctl.verify.verification import verify_run

    run = verify_run(law, program=prog_on)
    # every requirement, the out-of-plane drift included (the scheduled cross-range steering)
    assert run.all_pass, {k: v for k, v in run.passes.items() if not v}
    m = run.metrics
    assert m["max_angle_error_deg"] < 0.5 and m["rms_angle_error_deg"] < 0.1
    assert m["max_lift_N"] < 5000.0
    dh = m["burnout_altitude_m"] - TGT.altitude_m
    dg = m["burnout_flight_path_angle_deg"] - TGT.flight_path_angle_deg
    assert abs(dh) <= ALT_TOL and abs(dg) <= FPA_TOL


def test_linearization_of_the_term_is_smooth(veh, prog_on):
    """linearize_flight_computer differences guidance_ref with gparams held: in the
    terminal phase the pitch-reference Jacobian does not depend on the difference step."""
    from launchctl.linear.linearize import guidance_states, linearize_flight_computer

    v = dispersed(veh, thrust=-0.03)
    r = fly_nominal(prog_on, v)
    for tt in (150.0, 200.0):
        g = guidance_states(prog_on, r, [tt])[0]
        k = int(np.searchsorted(r.t, tt))
        u0 = np.zeros(9)
        u0[:3] = r.cmd[k]
        j1 = linearize_flight_computer(v, tt, r.x[k], u0, fcs.GUID_GRAVITY_TURN, g)["guid_x"][2]
        j2 = linearize_flight_computer(v, tt, r.x[k], u0, fcs.GUID_GRAVITY_TURN, g, rel_step=2e-4)["guid_x"][2]
        assert np.all(np.isfinite(j1))
        assert np.allclose(j1, j2, rtol=1e-2, atol=1e-7), (tt, j1, j2)


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("field,value", [
    ("terminal_gain", 1.5), ("terminal_gain", -0.1), ("terminal_gain", math.nan),
    ("terminal_altitude_m", -1.0), ("terminal_fpa_rad", 2.0), ("terminal_fpa_rad", -0.1),
    ("terminal_earth_radius_m", 10.0), ("terminal_ramp_s", 0.0), ("terminal_freeze_s", -1.0),
    ("terminal_max_correction_rad", 0.9), ("terminal_max_correction_rad", 0.0),
    ("terminal_predictor_steps", 3.5), ("terminal_predictor_steps", 1.0), ("terminal_q_Pa", 0.0),
    ("terminal_filter_s", 0.0), ("terminal_q_limit_Pa", -1.0), ("terminal_bias_start_s", math.inf),
    ("terminal_structure_mass_kg", -5.0),
])
def test_bad_terminal_values_name_the_field(field, value, prog_on):
    with pytest.raises(ConfigError, match=f"guidance.{field}"):
        replace(prog_on, **{field: value})


def test_term_on_needs_flight_computer_constants_and_table(prog_off):
    with pytest.raises(ConfigError, match="guidance.terminal_structure_mass_kg"):
        replace(GravityTurn.load(V1_PROGRAM), terminal_gain=1.0)
    with pytest.raises(ConfigError, match="nominal_path_t_s"):
        GravityTurn(terminal_gain=1.0, terminal_structure_mass_kg=1.0, terminal_propellant_kg=1.0)
    with pytest.raises(ConfigError, match="guidance.terminal_bogus"):
        prog_off.with_terminal_guidance(bogus=1.0, bias_start_s=170.0)


def test_bad_value_in_a_program_file_names_the_field(prog_on, tmp_path):
    prog_on.save(tmp_path / "p.json")
    doc = json.loads((tmp_path / "p.json").read_text())
    doc["gravity_turn"]["terminal_freeze_s"] = "eight"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="guidance.terminal_freeze_s"):
        GravityTurn.load(tmp_path / "bad.json")


def test_term_on_round_trips(prog_on, tmp_path):
    assert prog_on.terminal_guidance and prog_on.terminal_gain == 1.0
    prog_on.save(tmp_path / "p.json")
    g = GravityTurn.load(tmp_path / "p.json")
    assert g == prog_on
    assert g.kernel().gparams.tobytes() == prog_on.kernel().gparams.tobytes()
    assert g.to_dict() == prog_on.to_dict()


# ------------------------------------------------------------------ backward compatibility
def _v1_kernel(doc: dict) -> np.ndarray:
    """A version-1 file's fields in the code-1 layout: the 17 values of the fixed prefix,
    the cross-range integral slots (gain 0: off), the cross-range schedule slots (no rows:
    the constant frequency), then the path table (fcs.GT_PATH on)."""
    g = doc["gravity_turn"]
    base = [g["t_kick_s"], g["kick_rad"], g["pitchover_s"], g["blend_s"], g["q_exo_Pa"], g["bias_rad"],
            g["bias_ramp_s"], math.nan, 0.0, g["crossrange_omega_rad_s"], g["crossrange_tilt_limit_rad"],
            math.inf, 0.0, 0.0, 0.0, g["crossrange_load_relief"], g["pitch_load_relief"], 0.0, 0.0, math.nan]
    base += [0.0] * (1 + 2 * fcs.GT_XR_MAX)
    assert len(base) == fcs.GT_PATH
    t, a = g["nominal_path_t_s"], g["nominal_path_angle_rad"]
    return np.array(base + [g["path_gain"], float(len(t))] + t + a)


def test_version1_program_file_loads_with_the_terms_off(veh):
    doc = json.loads(V1_PROGRAM.read_text())
    assert not any(k.startswith("terminal_") for k in doc["gravity_turn"])  # a version-1 file
    assert "crossrange_integral_rad_per_m_s" not in doc["gravity_turn"]
    assert not any(k.startswith("crossrange_schedule_") for k in doc["gravity_turn"])
    g = GravityTurn.load(V1_PROGRAM)
    assert not g.terminal_guidance and g.crossrange_integral_rad_per_m_s == 0.0
    assert g.crossrange_schedule_t_s == ()
    assert g.kernel().gparams.tobytes() == _v1_kernel(doc).tobytes()
    # off means off, whatever the other terminal fields hold
    g2 = replace(g, terminal_structure_mass_kg=1.0, terminal_propellant_kg=2.0, terminal_q_Pa=123.0)
    assert g2.kernel().gparams.tobytes() == g.kernel().gparams.tobytes()
    # and with the integral's gain at 0 its state slot is inert: a flight with garbage in
    # it is bit-identical
    from launchctl.flight.sim import GuidanceKernel

    k = g.kernel()
    gp = k.gparams.copy()
    gp[fcs.GT_XI] = 5.0
    r_new = fly_nominal(g, veh)
    r_junk = fly_nominal(GuidanceKernel(k.guid_code, gp), veh)
    assert r_new.x[-1].tobytes() == r_junk.x[-1].tobytes()


# ------------------------------------------------------------------ targeting with the term on
def test_targeting_with_term_on(veh, prog_off):
    res = target_gravity_turn(vehicle=veh, start=prog_off, terminal_gain=1.0, max_iter=10)
    assert res.converged and res.program.terminal_guidance
    assert res.program.terminal_propellant_kg == pytest.approx(veh.mass.fuel_mass_kg + veh.mass.oxidizer_mass_kg)
    assert abs(res.achieved["altitude_m"] - TGT.altitude_m) <= ALT_TOL
    assert abs(res.achieved["flight_path_angle_deg"] - TGT.flight_path_angle_deg) <= FPA_TOL
    # the iterations themselves fly with the term off (they define the nominal program)
    assert not replace(res.program, terminal_gain=0.0).terminal_guidance


# ------------------------------------------------------------------ the sample script
def test_sample_script_runs_small():
    path = Path(__file__).resolve().parents[1] / "analyses" / "terminal_guidance_sample.py"
    spec = importlib.util.spec_from_file_location("terminal_guidance_sample", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.run(n=3)
    assert res["n"] == 3 and len(res["runs"]) == 3
    for row in res["runs"]:
        assert row["on"]["status"] == "done"
        assert abs(row["on"]["d_altitude_m"]) <= ALT_TOL and abs(row["on"]["d_fpa_deg"]) <= FPA_TOL
    assert res["on"]["fraction_within"] == 1.0
    assert res["on"]["fraction_within"] >= res["off"]["fraction_within"]


# ------------------------------------------------------------------ cross-range schedule
def test_crossrange_schedule_in_the_flight_computer():
    """fcs.crossrange_omega: the schedule, linear in time, end values held (hand values),
    the constant when it has no rows; a one-row schedule is that row's constant."""
    base = replace(default_program(), crossrange_omega_rad_s=0.1)
    assert base.crossrange_omega_at(50.0) == 0.1
    p = replace(base, crossrange_schedule_t_s=(100.0, 110.0, 150.0),
                crossrange_schedule_omega_rad_s=(0.1, 0.14, 0.2))
    for t, w in ((0.0, 0.1), (100.0, 0.1), (105.0, 0.12), (110.0, 0.14), (130.0, 0.17), (150.0, 0.2), (999.0, 0.2)):
        assert p.crossrange_omega_at(t) == pytest.approx(w, abs=1e-15), t
    one = replace(base, crossrange_schedule_t_s=(100.0,), crossrange_schedule_omega_rad_s=(0.1,))
    assert one.crossrange_omega_at(200.0) == 0.1
    # and it round-trips through the program file
    doc = p.to_dict()
    assert doc["crossrange_schedule_t_s"] == [100.0, 110.0, 150.0]


def test_crossrange_schedule_equal_rows_fly_like_the_constant(veh):
    """A schedule whose rows all hold the constant frequency flies bit for bit like none."""
    base = replace(default_program(), crossrange_schedule_t_s=(), crossrange_schedule_omega_rad_s=())
    w = base.crossrange_omega_rad_s
    flat = replace(base, crossrange_schedule_t_s=(50.0, 150.0), crossrange_schedule_omega_rad_s=(w, w))
    wind = replace(veh, wind=replace(veh.wind, peak_speed_mps=20.0, azimuth_rad=math.pi / 2))  # toward +X
    a = fly_nominal(base, wind, disturbances="wind")
    b = fly_nominal(flat, wind, disturbances="wind")
    assert a.x[-1].tobytes() == b.x[-1].tobytes()
    # and a rising one changes the out-of-plane flight in the wind, not the pitch plane's
    up = replace(base, crossrange_schedule_t_s=(50.0, 60.0), crossrange_schedule_omega_rad_s=(w, 0.2))
    c = fly_nominal(up, wind, disturbances="wind")
    assert abs(a.x[-1, 0]) > 0.1 and abs(c.x[-1, 0] - a.x[-1, 0]) > 1e-3


@pytest.mark.parametrize("fields, msg", [
    ({"crossrange_schedule_t_s": (1.0, 2.0), "crossrange_schedule_omega_rad_s": (0.1,)}, "must have the same length"),
    ({"crossrange_schedule_t_s": (2.0, 1.0), "crossrange_schedule_omega_rad_s": (0.1, 0.2)}, "strictly increasing"),
    ({"crossrange_schedule_t_s": (1.0, 2.0), "crossrange_schedule_omega_rad_s": (0.3, 0.2)},
     r"omega_rad_s\[0\] must equal guidance.crossrange_omega_rad_s"),
    ({"crossrange_schedule_t_s": (1.0, 2.0), "crossrange_schedule_omega_rad_s": (0.1, -0.2)},
     r"crossrange_schedule_omega_rad_s\[1\] must be >= 0"),
    ({"crossrange_schedule_t_s": tuple(float(i) for i in range(9)), "crossrange_schedule_omega_rad_s": (0.1,) * 9},
     "at most 8 rows"),
])
def test_crossrange_schedule_bad_input(fields, msg):
    with pytest.raises(ConfigError, match=msg):
        replace(default_program(), crossrange_omega_rad_s=0.1, **fields)


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_a_python_flight_computer_advances_the_guidance_once_per_tick(law):
    """The same compiled law flown in one compiled run and through a Python flight-computer
    hook (one 10 ms segment per tick, as the sensed flight computer is flown) must fly the
    same flight: the terminal guidance keeps state (its thrust average), and the hook path
    used to advance it twice per tick (once for the hook's reference at the end of a
    segment, once at the next tick), which moved the burnout by 5.4 m downrange and
    0.040 m/s (measured, seed 3, PID). What remains (measured with every disturbance on:
    PID 1.1e-3 m and 1.0e-5 m/s, UIR 2.5e-3 m and 1.2e-4 m/s) comes from the hook's reference being computed at the end of
    a segment, with that step's held noise in the accelerometer reading, where the
    compiled tick uses the next step's."""
    from launchctl.flight.control import make_controller
    from launchctl.flight.guidance import default_gains
    from launchctl.flight.sim import simulate

    prog = default_program()

    class Hook:
        def __init__(self, c):
            self.c = c

        def update(self, t, meas, ref):
            return self.c.step(t, meas, ref, 0.01)

    kw = dict(guidance=prog, disturbances="all", seed=3)
    a = simulate(controller=make_controller(law, default_gains(law=law), 0.14), **kw)
    b = simulate(controller=Hook(make_controller(law, default_gains(law=law), 0.14)), **kw)
    assert a.success and b.success
    d = a.x[-1] - b.x[-1]
    assert np.max(np.abs(d[0:3])) < 0.01  # m (5.4 m before)
    assert np.max(np.abs(d[3:6])) < 1e-3  # m/s (0.040 m/s before)
