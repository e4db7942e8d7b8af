"""The named python-control API of :mod:`launchctl.linear.pcontrol` and the attitude closed loop.

``closed_loop_attitude`` used to be a series realization ``G_theta (1 + L)^-1 D C_r`` that
kept the plant's unstable poles and the law's integrator as cancelling pole-zero pairs
(one at +1e-14 rad/s: ``ct.dcgain`` 26,688 and ``ct.step_info`` IndexError on the PID roll
loop at 55 s). Its DC gain is derived here: with integral action (PID ``ki > 0``, UIR
``k0 k1 > 0``) the law's gain from the attitude error grows without bound as ``s -> 0``
while the plant's attitude gain ``G_theta(0)`` stays finite and non-zero, so
``T(0) = lim C_r G_theta / (1 + C_theta G_theta + C_omega G_omega) = 1`` (UIR: its
reference weighting ``(k/mu)(k1 + k0 k1/s)`` has the same integral term as the feedback).
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest

from launchctl.design.flown import FlownLoopConfig, build_flown_loop, law_matrices
from launchctl.design.loops import (
    LoopConfig,
    closed_loop_attitude,
    delay_block,
    law_row,
    reference_block,
)
from launchctl.errors import ConfigError
from launchctl.flight.guidance import default_program
from launchctl.linear import pcontrol as pc
from launchctl.linear.linearize import CMD_SIGN, linearize_path
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import default_schedule


@pytest.fixture(scope="module")
def path():
    return linearize_path(load_vehicle(), program=default_program())


@pytest.fixture(scope="module")
def schedules():
    return {law: default_schedule(law) for law in ("pid", "uir")}


def _old_closed_loop(sl, loop, law, g, cfg):
    """The former realization, kept here to show what was wrong with it."""
    G = pc.channel_plant(sl, loop)
    D = delay_block(cfg)
    L = D * law_row(law, g) * G
    T = G[0, :] * ct.feedback(ct.ss([], [], [], [[1.0]]), L) * D * ct.ss(reference_block(law, g))
    return ct.minreal(T, verbose=False, tol=1e-9)


def test_the_reported_case_dc_gain_is_one_and_step_info_works(path, schedules):
    """PID, roll (x) loop, the slice at 55 s: the former realization's pole at +1e-14."""
    sl = pc.slice_at(path, t_s=55.0)
    g = schedules["pid"].at(sl.data["t_s"])[0]
    cfg = LoopConfig()
    old = _old_closed_loop(sl, "x", "pid", g, cfg)
    assert np.min(np.abs(old.poles())) < 1e-9          # the hidden neutral mode was there
    T = closed_loop_attitude(sl, "x", "pid", g, cfg)
    assert np.min(np.abs(T.poles())) > 1e-3
    assert T.poles().real.max() < 0
    assert ct.dcgain(T) == pytest.approx(1.0, abs=1e-9)
    info = ct.step_info(T, T=np.linspace(0.0, 200.0, 20001))
    assert info["SteadyStateValue"] == pytest.approx(1.0, abs=1e-9)
    assert 0.0 < info["RiseTime"] < 5.0 and np.isfinite(info["SettlingTime"])
    ct.step_info(T)  # python-control's own time vector: no IndexError
    assert T.input_labels == ["dth_x_ref"] and T.output_labels == ["dth_x"]


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_every_slice_and_channel_tracks_with_dc_gain_one(path, schedules, law):
    """Over the whole path, both laws, three channels, the loop's own 20 ms and the 5 ms hold.

    The slowest closed-loop modes are the speeds, damped by drag only: down to -1.4e-6 rad/s
    near burnout, real modes of the frozen-time model (kept: removing them with a tolerance
    moved the DC gain by 7e-5), not cancelling pairs (those were 1e-14 from the origin). In
    vacuum the velocities no longer act on the attitude and drop out exactly.
    """
    for cfg in (LoopConfig(), LoopConfig(delay_s=0.005)):
        for sl in path.slices:
            g = schedules[law].at(sl.data["t_s"])
            for k, loop in enumerate("xyz"):
                T = closed_loop_attitude(sl, loop, law, g[k], cfg)
                p = T.poles()
                where = (law, sl.data["t_s"], loop, cfg.delay_s)
                assert p.real.max() < 0, where                 # stable: no hidden unstable mode
                assert np.min(np.abs(p)) > 1e-7, where         # no cancelling neutral mode
                # 1 to the solve's accuracy: cond(A) reaches 1e8 (the slowest speed mode,
                # 1.4e-6 rad/s, against the 150 rad/s delay poles); 1e-8 is 20 times the
                # largest error seen (4.3e-10)
                assert ct.dcgain(T) == pytest.approx(1.0, abs=1e-8), where


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_same_transfer_function_as_before(path, schedules, law):
    """The fix removes hidden modes only: the frequency response is the former one."""
    w = np.logspace(-2, 2.5, 60)
    for t in (5.0, 55.0, 82.82, 150.0, 230.0):
        sl = pc.slice_at(path, t_s=t)
        g = schedules[law].at(sl.data["t_s"])
        for k, loop in enumerate("xyz"):
            new = closed_loop_attitude(sl, loop, law, g[k], LoopConfig())(1j * w)
            old = _old_closed_loop(sl, loop, law, g[k], LoopConfig())(1j * w)
            # to 1e-5: the former realization's near-cancelling pole-zero pairs cost it digits
            # at the lowest frequencies (3e-6 at 0.01 rad/s at burnout)
            np.testing.assert_allclose(new, old, rtol=0, atol=1e-5, err_msg=str((t, loop)))


# ------------------------------------------------------------------ named blocks
def test_law_block_is_the_flown_law_with_names(schedules):
    for law, sched in schedules.items():
        g = sched.at(80.0)
        for k, loop in enumerate("xyz"):
            K = pc.law_statespace(law, g[k], loop)
            a, b, c, d, states = law_matrices(law, g[k])
            for got, want in zip((K.A, K.B, K.C, K.D), (a, b, c, d), strict=True):
                assert np.array_equal(got, want)
            assert K.input_labels == [f"e_{loop}", f"de_{loop}"] and K.output_labels == [f"u_{loop}"]
            assert K.state_labels == [f"law_{loop}_{s}" for s in states]
            assert pc.signal_units(K) == {"inputs": {f"e_{loop}": "rad", f"de_{loop}": "rad/s"},
                                          "outputs": {f"u_{loop}": "rad"}}


def test_controller_block_is_block_diagonal(schedules):
    sched = schedules["pid"]
    t = 86.31
    K = pc.controller_statespace(sched, t)
    assert K.input_labels == ["e_x", "e_y", "e_z", "de_x", "de_y", "de_z"]
    assert K.output_labels == ["u_x", "u_y", "u_z"]
    w = 1j * np.array([0.1, 1.0, 10.0])
    g = sched.at(t)
    for k, loop in enumerate("xyz"):
        single = pc.law_statespace("pid", g[k], loop)
        for inp in K.input_labels:
            resp = K[f"u_{loop}", inp](w)
            if inp in (f"e_{loop}", f"de_{loop}"):
                np.testing.assert_allclose(resp, single[f"u_{loop}", inp](w), rtol=1e-12)
            else:
                assert np.all(resp == 0), (loop, inp)       # a channel reads only its own errors


def test_loop_block_recloses_to_the_flown_loop(path, schedules):
    cfg = FlownLoopConfig.from_vehicle(load_vehicle())
    sl = pc.slice_at(path, mach=2.0)
    for law, sched in schedules.items():
        fl = build_flown_loop(sl, law, sched.at(sl.data["t_s"]), cfg)
        want = np.sort_complex(np.linalg.eigvals(fl.a_closed))
        for point in ("xi_cmd", "zeta_diff", "q_meas", "phi_ref"):
            L = pc.loop_statespace(sl, sched, point, cfg)
            assert L.input_labels == [f"{point}_injected"] and L.output_labels == [f"{point}_returned"]
            assert len(set(L.state_labels)) == L.nstates and not any("." in s for s in L.state_labels)
            np.testing.assert_allclose(np.sort_complex(ct.feedback(L, 1).poles()), want, rtol=1e-8, atol=1e-8)
            unit = pc.signal_units(L)["inputs"][f"{point}_injected"]
            assert unit == ("rad/s" if point == "q_meas" else "rad")


def test_flown_block_and_slice_by_mach(path, schedules):
    sl = pc.slice_at(path, mach=1.0)
    assert sl is path.slices[int(np.argmin([abs(s.data["mach"] - 1.0) for s in path.slices]))]
    assert pc.slice_at(path, t_s=60.0).data["t_s"] == 60.0
    F = pc.flown_statespace(sl, schedules["uir"])
    u = pc.signal_units(F)
    assert u["inputs"]["torque_y_B"] == "N m" and u["outputs"]["airspeed"] == "m/s"
    # the nozzle command is the flight computer's command held: same DC response to a torque
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = ct.dcgain(F["zeta_cmd", "torque_y_B"])
        b = ct.dcgain(F["zeta_fc", "torque_y_B"])
    assert np.isfinite(a) and a == pytest.approx(b, rel=1e-9)
    assert CMD_SIGN["y"] == -1.0


def test_plant_blocks_have_units(path):
    sl = path.slices[10]
    for sys in (pc.slice_statespace(sl), pc.channel_plant(sl, "x"), pc.channel_plant(sl, "z", rigid_only=True),
                pc.plant_nlsys()):
        u = pc.signal_units(sys)
        assert len(u["inputs"]) == sys.ninputs and len(u["outputs"]) == sys.noutputs


# ------------------------------------------------------------------ bad input: one line, names the rule
@pytest.mark.parametrize("call, match", [
    (lambda p, s: pc.slice_at(p, mach=40.0), "Mach 40.0 is outside the linear path"),
    (lambda p, s: pc.slice_at(p, t_s=60.0, mach=1.0), "give exactly one of t_s and mach"),
    (lambda p, s: pc.slice_at(p), "give exactly one of t_s and mach"),
    (lambda p, s: pc.law_statespace("pid", [1.0, 2.0], "y"), "gains of loop y must be 4 finite numbers"),
    (lambda p, s: pc.law_statespace("pid", [1.0, np.nan, 0.1, 0.02], "y"), "gains of loop y must be 4 finite"),
    (lambda p, s: pc.law_statespace("pid", [1.0, 0.1, 0.1, 0.02], "w"), "loop must be x, y or z"),
    (lambda p, s: pc.law_statespace("lqr", [1.0, 0.1, 0.1, 0.02], "x"), "lqr"),
    (lambda p, s: pc.controller_statespace(s, float("nan")), "t_s must be a finite flight time in s"),
    (lambda p, s: pc.controller_statespace({"law": "pid"}, 10.0), "schedule must be a launchctl.flight.control"),
    (lambda p, s: pc.loop_statespace(p.slices[0], s, "theta"), "point must be a break point"),
])
def test_bad_input_is_a_one_line_config_error(path, schedules, call, match):
    with pytest.raises(ConfigError, match=match) as e:
        call(path, schedules["pid"])
    assert "\n" not in str(e.value)


def test_an_unknown_signal_has_no_unit():
    sys = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["volts"], outputs=["dth_y"], name="motor")
    with pytest.raises(ConfigError, match="signal 'volts' of system 'motor' is not a launchctl signal"):
        pc.signal_units(sys)


def test_closed_loop_states_are_named_and_vacuum_velocities_drop_out(path, schedules):
    g = schedules["pid"]
    sl = pc.slice_at(path, t_s=55.0)                     # in the atmosphere: the path couples in
    T = closed_loop_attitude(sl, "y", "pid", g.at(sl.data["t_s"])[1])
    assert T.state_labels == ["law_y_integral", "law_y_rate_filter", "delay_x0", "delay_x1",
                              *pc.channel_plant(sl, "y").state_labels]
    sl = pc.slice_at(path, t_s=230.0)                    # vacuum: the velocities no longer act on the attitude
    assert not np.any(sl.A[6:12, 3:6])
    T = closed_loop_attitude(sl, "y", "pid", g.at(sl.data["t_s"])[1])
    assert not any(s.startswith("dv") for s in T.state_labels)
    assert {"law_y_integral", "dth_y", "dq_B", "dzeta_L", "dzeta_R"} <= set(T.state_labels)
    assert ct.dcgain(T) == pytest.approx(1.0, abs=1e-9)


def test_signal_units_table_is_the_linear_models_own():
    from launchctl.linear.linearize import (
        LIN_INPUT_UNITS,
        LIN_INPUTS,
        LIN_OUTPUT_UNITS,
        LIN_OUTPUTS,
        LIN_STATE_UNITS,
        LIN_STATES,
        MEAS_NAMES,
        MEAS_UNITS,
    )

    for names, units in ((LIN_STATES, LIN_STATE_UNITS), (LIN_INPUTS, LIN_INPUT_UNITS),
                         (LIN_OUTPUTS, LIN_OUTPUT_UNITS), (MEAS_NAMES, MEAS_UNITS)):
        assert [pc.SIGNAL_UNITS[n] for n in names] == list(units)
    assert len(pc.SIGNAL_UNITS) == len(set(pc.SIGNAL_UNITS)) > 100
    assert pc.SIGNAL_UNITS["r_meas_returned"] == "rad/s" and pc.SIGNAL_UNITS["dth_z_ref"] == "rad"
