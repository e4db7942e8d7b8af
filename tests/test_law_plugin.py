"""A control law added from a test file alone (issue 16): the plug-in protocol end to end.

The recipe of ``docs/architecture.md`` ("how to add a control law"), followed here:

1. ``PDLead``: a PD law with a lead filter on the attitude error, flown from Python (no
   compiled code), with its own design rule. It is designed on a linear path, analysed as
   the attitude loop alone and as the loop that flies, verified in the nonlinear 6DoF on
   its sensors and Kalman filter, and flown in a small Monte Carlo campaign, without
   touching a package file.
2. ``PyPID``: the PID law written again in Python, as a plug-in. It must fly the same
   flight as the compiled PID (``launchctl.core.fcs.pid_update``): the check that a
   plug-in's update is called with the right errors, period and signs.

Where the reference numbers come from: the single-channel margins of the toy law are
checked against python-control's ``stability_margins`` on a loop the test builds from
the law's transfer function written out by hand (``kp (T s + 1)/(a T s + 1)`` on the
attitude error, ``kd`` on the rate error); the flown loop of the toy law against the
named python-control interconnect (the package's second implementation of the flown
loop).
"""

from __future__ import annotations

import math
import warnings

import control as ct
import numpy as np
import pytest

from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule, load_gains, make_controller, save_gains
from launchctl.flight.guidance import default_program
from launchctl.laws import ControlLaw, get_law, law_names, register, unregister
from launchctl.laws.base import PythonLawController
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import default_schedule

LEAD_T_S = 0.4
LEAD_A = 0.4


class PDLead(ControlLaw):
    """``u = kp (T s + 1)/(a T s + 1) e + kd de``, limited to the nozzle authority.

    The lead is realised as ``e/a + (1 - 1/a) x`` with ``a T dx/dt = e - x`` (forward Euler
    after use: the default state-path delay of a whole period).
    """

    name = "pdlead"
    title = "PD-lead"
    param_names = ("kp", "kd", "T", "a")
    param_units = ("rad/rad", "rad/(rad/s)", "s", "-")
    param_rules = (">= 0", ">= 0", "> 0", "> 0")
    n_state = 3

    def update(self, gains, u_max_rad, dt_s, err, state):
        u = np.empty(3)
        for k in range(3):
            kp, kd, T, a = gains[k]
            e, de = err[k], err[3 + k]
            lead = e / a + (1.0 - 1.0 / a) * state[k]
            u[k] = min(max(kp * lead + kd * de, -u_max_rad), u_max_rad)
            state[k] += dt_s / (a * T) * (e - state[k])
        return u

    def flown_matrices(self, g):
        kp, kd, T, a = (float(v) for v in g)
        return (np.array([[-1.0 / (a * T)]]), np.array([[1.0 / (a * T), 0.0]]),
                np.array([[kp * (1.0 - 1.0 / a)]]), np.array([[kp / a, kd]]), ["lead"])

    def design(self, path, req=None, loop_config=None, rule=None, *, servo_bandwidth_rad_s=None,
               max_deflection_rad=None):
        """The PID rule's kp and kd at each slice, with a fixed lead (T, a): a toy rule."""
        from launchctl.design.synthesis import analyse

        pid = get_law("pid").design(path, req, loop_config, servo_bandwidth_rad_s=servo_bandwidth_rad_s)
        g = pid.schedule.gains
        gl = np.empty_like(g)
        gl[:, 0], gl[:, 1] = g[:, 0], g[:, 2]
        gl[:, 2], gl[:, 3] = LEAD_T_S, LEAD_A
        return analyse(path, GainSchedule(pid.schedule.t_s, gl, self.name), req, loop_config)


class PyPID(ControlLaw):
    """The PID of :func:`launchctl.core.fcs.pid_update`, written again in Python."""

    name = "pypid"
    title = "PID (Python)"
    param_names = ("kp", "ki", "kd", "tf")
    param_units = ("rad/rad", "rad/(rad s)", "rad/(rad/s)", "s")
    param_rules = (">= 0", ">= 0", ">= 0", ">= 0")
    n_state = 7

    def update(self, gains, u_max_rad, dt_s, err, state):
        """The rate filter discretised exactly (``exp(-dt/tf)``), the integral by forward
        Euler while the output is not saturated in the error's direction, the output
        limited to the nozzle authority (the law of ``launchctl.laws.pid``'s docstring)."""
        u = np.empty(3)
        for k in range(3):
            kp, ki, kd, tf = gains[k]
            e, de = err[k], err[3 + k]
            if tf > 0.0:
                if state[6] == 0.0:
                    state[3 + k] = de
                f = math.exp(-dt_s / tf)
                state[3 + k] = f * state[3 + k] + (1.0 - f) * de
                d = state[3 + k]
            else:
                d = de
            v = kp * e + ki * state[k] + kd * d
            if not (abs(v) >= u_max_rad and e * v > 0.0):
                state[k] += e * dt_s
                v = kp * e + ki * state[k] + kd * d
            u[k] = min(max(v, -u_max_rad), u_max_rad)
        state[6] = 1.0
        return u

    def flown_matrices(self, g):
        return get_law("pid").flown_matrices(g)


@pytest.fixture(scope="module")
def laws():
    register(PDLead(), replace=True)
    register(PyPID(), replace=True)
    yield
    unregister("pdlead")
    unregister("pypid")


@pytest.fixture(scope="module")
def path():
    from launchctl.linear.linearize import linearize_path

    return linearize_path(load_vehicle(), [40.0, 86.31, 115.0], program=default_program())


@pytest.fixture(scope="module")
def design(laws, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return get_law("pdlead").design(path)


def test_registry_knows_the_plugins_and_refuses_bad_ones(laws):
    assert law_names()[:2] == ("pid", "uir") and {"pdlead", "pypid"} <= set(law_names())
    with pytest.raises(ConfigError, match="already registered"):
        register(PDLead())
    with pytest.raises(ConfigError, match="controller must be one of .*got 'lqr'"):
        get_law("lqr")

    class Bad(PDLead):
        name = "bad"
        param_rules = (">= 0",)

    with pytest.raises(ConfigError, match="same length"):
        register(Bad())
    assert "bad" not in law_names()


def test_schedule_files_carry_the_plugins_parameters(laws, design, tmp_path):
    s = design.schedule
    assert s.law == "pdlead" and s.gains.shape == (3, 4, 3)
    p = tmp_path / "g.json"
    save_gains(s, p)
    s2 = load_gains(p)
    assert s2.law == "pdlead" and np.array_equal(s2.gains, s.gains)
    import json

    doc = json.loads(p.read_text())
    assert doc["units"] == {"kp": "rad/rad", "kd": "rad/(rad/s)", "T": "s", "a": "-"}
    assert set(doc["loops"]["x"]) == {"kp", "kd", "T", "a"}
    bad = s.gains.copy()
    bad[1, 2, 0] = 0.0
    with pytest.raises(ConfigError, match=r"gains\.y\.T must be > 0, got 0"):
        GainSchedule(s.t_s, bad, "pdlead")


def test_single_channel_margins_match_python_control_on_the_hand_written_law(laws, path, design):
    """The toy law's attitude-loop-alone gain and phase margins, launchctl against
    python-control's ``stability_margins`` on a loop built from the written-out transfer
    function (the reference: the law as its docstring defines it)."""
    from launchctl.design.loops import LoopConfig, delay_block
    from launchctl.linear.pcontrol import channel_plant

    cfg = LoopConfig()
    checked = 0
    for i, sl in enumerate(path.slices):
        g = design.schedule.at(sl.data["t_s"])
        for lp_i, lp in enumerate(("x", "y")):
            kp, kd, T, a = g[lp_i]
            c_th = ct.tf([kp * T, kp], [a * T, 1.0])
            C = ct.ss(ct.tf([[c_th.num[0][0], [kd]]], [[c_th.den[0][0], [1.0]]]))
            L = ct.minreal(delay_block(cfg) * C * channel_plant(sl, lp), verbose=False, tol=1e-9)
            gm, pm, _, _, wpc, wgc = ct.stability_margins(L, returnall=False)
            m = design.margins[i, lp]
            assert math.isclose(m.phase_margin_deg, pm, abs_tol=0.05), (i, lp, m.phase_margin_deg, pm)
            # the reported crossover is a gain crossover of the hand-built loop (with several,
            # python-control and launchctl may report different ones)
            mag = abs(complex(np.asarray(L(1j * m.crossover_rad_s)).reshape(-1)[0]))
            assert math.isclose(mag, 1.0, rel_tol=1e-6), (i, lp, mag)
            if math.isfinite(gm) and gm > 1.0:  # python-control's GM: the upper margin
                assert math.isclose(m.gain_margin_upper_dB, 20 * math.log10(gm), abs_tol=0.05), (i, lp)
            checked += 1
    assert checked == 6


def test_flown_loop_of_the_plugin_equals_the_named_interconnect(laws, path, design):
    from launchctl.design import flown as F

    sl = path.slices[1]
    g = design.schedule.at(sl.data["t_s"])
    fl = F.build_flown_loop(sl, "pdlead", g, freeze_altitude=False)
    assert "lead" in " ".join(fl.state_names)
    sys = F.flown_interconnect(sl, "pdlead", g)
    w = np.array([0.05, 0.3, 1.2, 5.0, 30.0])
    A = fl.a_closed
    for out, inp in (("theta_meas", "torque_y_B"), ("phi_meas", "torque_x_B"), ("psi_meas", "theta_ref_offset")):
        o = F.MEAS_NAMES.index(out)
        j = fl.ext_names.index(inp)
        ref = np.array([fl.Cm[o] @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, fl.Bext[:, j]) for wi in w])
        got = np.asarray(sys[out, inp](1j * w)).reshape(-1)
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-14 * np.max(np.abs(ref)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fa = F.analyse_flown(path, design.schedule, mimo=False)
    w = fa.worst()
    for pt in ("xi_cmd", "zeta_cmd", "theta_meas"):
        v = w[pt]["gain_margin_lower_dB"]["value"]
        assert v is not None and math.isfinite(v) and v > 0, (pt, v)


def test_python_pid_plugin_flies_the_compiled_pid_flight(laws):
    """The plug-in path (simulator hook, the toolkit's attitude errors and loop signs)
    against the compiled PID: the same law, written twice."""
    from launchctl.flight.sim import simulate

    veh = load_vehicle()
    s = default_schedule("pid")
    s_py = GainSchedule(s.t_s, s.gains, "pypid")
    prog = default_program()
    r_c = simulate(veh, controller=make_controller("pid", s, veh.nozzle.max_deflection_rad), guidance=prog,
                   until=60.0, disturbances="none")
    ctrl = make_controller("pypid", s_py, veh.nozzle.max_deflection_rad)
    assert isinstance(ctrl, PythonLawController)
    r_p = simulate(veh, controller=ctrl, guidance=prog, until=60.0, disturbances="none")
    assert r_c.success and r_p.success
    n = min(len(r_c.t), len(r_p.t))
    assert np.allclose(r_c.t[:n], r_p.t[:n])
    # position within 1 mm and attitude within 1e-6 rad over 60 s (the same arithmetic in
    # another order; the hook path holds the command for the same period)
    assert np.max(np.abs(r_c.x[:n, 0:3] - r_p.x[:n, 0:3])) < 1e-3
    assert np.max(np.abs(r_c.euler[:n] - r_p.euler[:n])) < 1e-6


def test_verification_and_campaign_fly_the_plugin(laws, design, tmp_path):
    from launchctl.campaign.runner import run_campaign
    from launchctl.verify.montecarlo import campaign_config, run_one
    from launchctl.verify.verification import verify_run

    sched = design.schedule
    run = verify_run("pdlead", schedule=sched, seed=3, feedback="estimated", until=60.0)
    assert run.result.status == "done", run.result.message
    assert run.law == "pdlead" and run.metrics["max_angle_error_deg"] is not None
    assert math.isfinite(run.metrics["max_angle_error_deg"]) and run.metrics["max_angle_error_deg"] < 30.0
    gp = tmp_path / "gains_pdlead.json"
    save_gains(sched, gp)
    cfg = campaign_config("pdlead", gains_path=str(gp))
    summ = run_campaign(run_one, cfg, n_runs=2, campaign_seed=5, store_path=tmp_path / "c.sqlite", workers=1,
                        quiet=True)
    assert summ.n_done == 2
    assert sum(summ.status_counts.values()) == 2


def test_joint_design_takes_the_plugin(laws, path):
    """The guidance search and the final flown-loop check with the plug-in law alone
    (3 slices, in this process): the designed program's gains come from the ladders, and
    every flown margin of the final check is computed for the plug-in."""
    from launchctl.design.system import GuidanceDesignRule, design_flight_control

    rule = GuidanceDesignRule(crossrange_schedule=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = design_flight_control(load_vehicle(), path, default_program(), laws=("pdlead",), rule=rule,
                                  workers=1)
    assert d.laws == ("pdlead",) and set(d.flown) == {"pdlead"}
    assert d.schedules["pdlead"].law == "pdlead"
    assert d.program.path_gain in rule.path_gain_ladder
    assert d.program.crossrange_omega_rad_s in rule.crossrange_ladder_rad_s
    assert {r["law"] for r in d.search} == {"pdlead"}
    fa = d.flown["pdlead"]
    assert len(fa.slices) == 3 and all(set(s.siso) >= {"xi_cmd", "zeta_cmd", "theta_ref"} for s in fa.slices)
    with pytest.raises(ConfigError, match="controller must be one of"):
        design_flight_control(load_vehicle(), path, default_program(), laws=("nope",), workers=1)


def test_hand_tuned_defaults_come_from_the_law_or_a_clear_error(laws):
    """``default_gains`` asks the law (``ControlLaw.from_pid``): the built-in laws turn the
    rigid-body PID into their parameters (UIR: the same boundary-layer law, checked against
    ``uir_from_pid``); a plug-in without the hook gets one line saying what to do."""
    from launchctl.flight.control import uir_from_pid
    from launchctl.flight.guidance import default_gains
    from launchctl.vehicle.config import load_vehicle

    u_max = load_vehicle().nozzle.max_deflection_rad
    pid, uir = default_gains(law="pid", n=3), default_gains(law="uir", n=3)
    for lp in range(3):
        kp, ki, kd, tf = pid.gains[lp, :, 1]
        assert tf == 0.02  # the default derivative filter
        assert tuple(uir.gains[lp, :, 1]) == uir_from_pid(kp, ki, kd, u_max)
    with pytest.raises(ConfigError, match="control law 'pdlead' has no hand-tuned default schedule"):
        default_gains(law="pdlead", n=3)
