"""The python-control adapter wraps the one EOM function and agrees with the simulator."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from launchctl.core import model as M
from launchctl.core.frames import euler_from_quat
from launchctl.flight.sim import initial_state, simulate
from launchctl.linear.pcontrol import OUTPUT_NAMES, plant_nlsys
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def plant(vehicle):
    return plant_nlsys(vehicle)


def _states(rng: np.random.Generator) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """A few (t, x, u) points: pad, climbing with attitude, rates, nozzles and wind."""
    pts = [(0.0, initial_state(), np.zeros(M.N_INPUT))]
    for t in (15.0, 70.0, 150.0, 239.0):
        x = initial_state(euler0_rad=rng.uniform(-0.3, 0.3, 3),
                          omega0_B_rad_s=rng.uniform(-0.05, 0.05, 3),
                          r0_E_m=(rng.uniform(-500, 500), rng.uniform(-500, 500), 60.0 * t ** 1.6),
                          v0_E_mps=(rng.uniform(-50, 50), rng.uniform(-50, 50), 14.0 * t),
                          nozzle0_rad=rng.uniform(-0.1, 0.1, 3))
        u = np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-20, 20, 3),
                            rng.uniform(-1e4, 1e4, 3)])
        pts.append((t, x, u))
    return pts


def test_signal_names(plant):
    assert plant.state_labels == list(M.STATE_NAMES)
    assert plant.input_labels == list(M.INPUT_NAMES)
    assert plant.output_labels == [*M.STATE_NAMES, "psi", "theta", "phi",
                                   "alpha_rad", "mach", "dynamic_pressure_Pa"]
    assert list(OUTPUT_NAMES) == plant.output_labels
    assert (plant.nstates, plant.ninputs, plant.noutputs) == (16, 9, 22)
    assert plant.params == {}
    assert plant.name == "launcher"
    assert plant_nlsys(name="stage1").name == "stage1"
    assert plant.isctime()


def test_updfcn_equals_eom(vehicle, plant):
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False)
    breaks, coefs = aero_spline(vehicle)
    noise = np.zeros(M.N_NOISE)
    for t, x, u in _states(np.random.default_rng(7)):
        xd = np.empty(M.N_STATE)
        aux = np.empty(M.N_AUX)
        M.eom(t, x, u, p, breaks, coefs, noise, xd, aux)
        got = plant.dynamics(t, x, u)
        np.testing.assert_array_equal(got, xd)
        # the wrapper's own updfcn, as python-control calls it
        np.testing.assert_array_equal(plant.updfcn(t, x, u, {}), xd)
        y = plant.output(t, x, u)
        np.testing.assert_array_equal(y[:16], x)
        np.testing.assert_allclose(y[16:19], euler_from_quat(x[6:10]), rtol=0, atol=1e-15)
        for name in ("alpha_rad", "mach", "dynamic_pressure_Pa"):
            assert y[plant.find_output(name)] == aux[M.AUX_NAMES.index(name)]


def test_time_is_absolute_flight_time(plant, vehicle):
    """Mass (so the acceleration) follows t; after burnout the thrust is gone."""
    x = initial_state()
    u = np.zeros(9)
    a0 = plant.dynamics(0.0, x, u)[5]
    a100 = plant.dynamics(100.0, x, u)[5]
    assert a100 > a0 > 0.0
    assert plant.dynamics(vehicle.burn_time_s + 1.0, x, u)[5] < 0.0
    frozen = plant_nlsys(vehicle, frozen_mass_time_s=100.0)
    assert frozen.dynamics(0.0, x, u)[5] == pytest.approx(a100, rel=1e-14)


def test_disturbance_switches_do_not_change_the_deterministic_plant(plant):
    dist = plant_nlsys(disturbances=True)
    for t, x, u in _states(np.random.default_rng(3)):
        np.testing.assert_array_equal(dist.dynamics(t, x, u), plant.dynamics(t, x, u))


def test_linearize_keeps_names(plant):
    x0 = initial_state()
    x0[2], x0[5] = 8000.0, 300.0
    lin = ct.linearize(plant, x0, np.zeros(9), t=60.0, copy_names=True)
    assert lin.state_labels == list(M.STATE_NAMES)
    assert lin.output_labels == plant.output_labels
    g = lin["theta", "zeta_cmd"]
    assert g.ninputs == 1 and g.noutputs == 1


def test_input_output_response_matches_simulate(plant):
    """20 s from liftoff, vertical, no disturbances, zero nozzle command."""
    T = 20.0
    timepts = np.linspace(0.0, T, 201)
    resp = ct.input_output_response(plant, timepts, 0.0, initial_state(),
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-9})
    assert resp.success, resp.message
    r = simulate(until=T, disturbances="none")
    assert r.success and r.t[-1] == pytest.approx(T)
    x_ct = resp.states[:, -1]
    x_sim = r.x[-1]
    pos_ct, pos_sim = x_ct[0:3], x_sim[0:3]
    vel_ct, vel_sim = x_ct[3:6], x_sim[3:6]
    assert np.linalg.norm(pos_ct - pos_sim) <= 1e-4 * np.linalg.norm(pos_sim)
    assert np.linalg.norm(vel_ct - vel_sim) <= 1e-4 * np.linalg.norm(vel_sim)
    assert pos_sim[2] > 100.0 and vel_sim[2] > 10.0  # it really flew
    # outputs by name
    assert resp.outputs[plant.find_output("z_E"), -1] == x_ct[2]
    assert abs(resp.outputs[plant.find_output("theta"), -1]) < 1e-12
    mach = resp.outputs[plant.find_output("mach"), -1]
    assert mach == pytest.approx(vel_sim[2] / 340.0, rel=0.02)
    assert math.isfinite(resp.outputs[plant.find_output("dynamic_pressure_Pa"), -1])
