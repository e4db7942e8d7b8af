"""The Dryden turbulence of the flight loop follows the airspeed actually flown.

References, each independent of the compiled code it checks:

* the exact discretization ``Q = P - F P^T F`` from ``scipy.linalg.expm`` and
  ``scipy.linalg.solve_continuous_lyapunov`` on the normalized lateral filter;
* the analytic Dryden autocorrelations of MIL-F-8785C (the forms of ``core/wind.py``):
  ``R_u(tau) = sigma^2 exp(-V tau / L)``, ``R_v(tau) = sigma^2 exp(-x) (1 - x / 2)`` with
  ``x = V tau / L`` (the inverse Fourier transform of ``Phi_u``, ``Phi_v``);
* a second implementation of the filter, written here in numpy from those matrices,
  fed the white noise and the airspeed of a 6DoF flight, against the turbulence the
  flight's equations of motion saw.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import scipy.linalg

import launchctl.core.model as M
from launchctl.flight import sim
from launchctl.flight.control import make_controller
from launchctl.flight.guidance import default_gains, default_program
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.packing import pack_params

A_LAT = np.array([[-1.0, 0.0], [1.0, -1.0]])
B_LAT = np.array([[1.0], [0.0]])
C_LAT = np.array([math.sqrt(3.0), 1.0 - math.sqrt(3.0)])
P_LAT = scipy.linalg.solve_continuous_lyapunov(A_LAT, -B_LAT @ B_LAT.T)


def test_stationary_covariance_and_unit_output_variance():
    # the Lyapunov solution is the documented constant, and C P C^T = 1 (variance sigma^2)
    np.testing.assert_allclose(P_LAT, np.array(M.DRYDEN_P_LAT), rtol=0, atol=1e-15)
    assert C_LAT @ P_LAT @ C_LAT == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 0.0187, 0.3, 1.0, 4.0])
def test_lateral_process_noise_is_the_exact_discretization(h):
    F = scipy.linalg.expm(A_LAT * h)
    Q = P_LAT - F @ P_LAT @ F.T
    q11, q12, q22 = M.dryden_lateral_qd(h)
    # absolute tolerance at round-off of the O(1) terms; relative where Q is not tiny
    np.testing.assert_allclose([q11, q12, q22], [Q[0, 0], Q[0, 1], Q[1, 1]], rtol=1e-9, atol=1e-16)
    # and the small-h series of Q22 (h^3/3 - h^4/2), hand-derived in dryden_lateral_qd
    if h <= 1e-3:
        assert q22 == pytest.approx(h ** 3 / 3 - h ** 4 / 2, rel=1e-3)


def _ensemble(h_seq, n_real, seed, sigma=1.0):
    """Velocities (n_steps, n_real, 3) of the compiled filter over a sequence of steps h."""
    rng = np.random.default_rng(seed)
    out = np.empty((len(h_seq), n_real, 3))
    row = np.zeros(M.N_NOISE)
    k = M.NZ_TURB_WHITE
    for r in range(n_real):
        turb = np.zeros(M.N_TURB)
        white = rng.standard_normal((len(h_seq), 5))
        for i, h in enumerate(h_seq):
            row[k:k + 5] = white[i]
            M.dryden_tick(turb, float(h), sigma, row, i == 0)
            out[i, r] = turb[6:9]
    return out


def test_autocorrelation_at_constant_airspeed_is_dryden():
    # V = 300 m/s, T = 0.01 s, L = 533.4 m: h = 5.62e-3; lags up to 4 L/V
    V, T, L, sigma = 300.0, 0.01, 533.4, 2.0
    h = V * T / L
    n_steps, n_real = 800, 400
    v = _ensemble(np.full(n_steps, h), n_real, seed=5, sigma=sigma)
    for lag_s in (0.0, 0.5, 1.78, 4.0, 7.0):
        lag = int(round(lag_s / T))
        x = V * lag * T / L
        r_lat = sigma ** 2 * math.exp(-x) * (1 - x / 2)
        r_lon = sigma ** 2 * math.exp(-x)
        # ensemble estimate over realizations and start times (the process is stationary)
        a = v[: n_steps - lag]
        b = v[lag:]
        est = (a * b).mean(axis=(0, 1))
        # standard error of a product of two N(0, sigma^2) variables over about
        # n_real * (n_steps - lag) / (2 L / (V T)) independent pairs
        n_ind = n_real * (n_steps - lag) / (2 * L / (V * T))
        se = sigma ** 2 * math.sqrt(2.0 / n_ind)
        assert est[0] == pytest.approx(r_lat, abs=5 * se), f"v at lag {lag_s} s"
        assert est[1] == pytest.approx(r_lat, abs=5 * se), f"w at lag {lag_s} s"
        assert est[2] == pytest.approx(r_lon, abs=5 * se), f"u at lag {lag_s} s"


def test_variance_is_sigma_squared_however_the_airspeed_varies():
    # h from 0 (the pad) through 0.05 and back, in jumps: the stationary covariance is kept
    h_seq = np.concatenate([np.zeros(50), np.linspace(0, 0.05, 100), np.full(50, 0.002),
                            np.full(50, 0.04)])
    v = _ensemble(h_seq, 3000, seed=11, sigma=3.0)
    var_end = (v[-1] ** 2).mean(axis=0)
    se = 9.0 * math.sqrt(2.0 / 3000)
    np.testing.assert_allclose(var_end, 9.0, atol=5 * se)


def test_frozen_at_zero_airspeed():
    v = _ensemble(np.zeros(20), 3, seed=2)
    np.testing.assert_array_equal(v[0], v[-1])


def _numpy_filter(white, h_seq, sigma):
    """Second implementation: transition from scipy's expm, lower Cholesky factors from numpy.

    ``Q = P - F P F^T`` from scipy loses its digits to cancellation when ``h`` is small
    (``Q22 = h^3/3`` against O(1) terms), so below ``h = 0.01`` this takes ``Q`` from
    :func:`launchctl.core.model.dryden_lateral_qd`, which the test above checks against
    scipy down to ``h = 1e-4``.
    """
    lp = np.linalg.cholesky(P_LAT)
    out = np.empty((len(h_seq), 3))
    zu, zv, zw = 0.0, np.zeros(2), np.zeros(2)
    for i, h in enumerate(h_seq):
        nu, va, vb, wa, wb = white[i]
        if i == 0:
            zu, zv, zw = nu, lp @ [va, vb], lp @ [wa, wb]
        else:
            a = math.exp(-h)
            zu = a * zu + math.sqrt(1 - a * a) * nu
            F = scipy.linalg.expm(A_LAT * h)
            if h > 1e-2:
                Q = P_LAT - F @ P_LAT @ F.T
            else:
                q11, q12, q22 = M.dryden_lateral_qd(h)
                Q = np.array([[q11, q12], [q12, q22]])
            l11 = math.sqrt(Q[0, 0])
            l21 = Q[0, 1] / l11 if l11 > 0 else 0.0
            lq = np.array([[l11, 0.0], [l21, math.sqrt(max(Q[1, 1] - l21 * l21, 0.0))]])
            zv = F @ zv + lq @ [va, vb]
            zw = F @ zw + lq @ [wa, wb]
        out[i] = sigma * (C_LAT @ zv), sigma * (C_LAT @ zw), sigma * zu
    return out


@pytest.mark.parametrize("law", ["pid", "uir"])
def test_flight_turbulence_equals_a_second_implementation_at_the_flown_airspeed(law):
    """A 40 s flight of each compiled law with turbulence on: the velocities the equations
    of motion added to the wind are the second implementation's, fed the run's white
    noise and the airspeed relative to the mean wind at each tick."""
    veh = load_vehicle()
    sigma = 2.5
    veh = dc.replace(veh, wind=dc.replace(veh.wind, turbulence_sigma_mps=sigma))
    ctrl = make_controller(law, default_gains(law=law), veh.nozzle.max_deflection_rad)
    r = sim.simulate(veh, disturbances="wind", seed=4, until=40.0, output_rate_hz=100.0,
                     controller=ctrl, guidance=default_program())
    assert r.success, r.message
    dt = 0.01
    n = len(r.t) - 1  # the last record is the appended final state
    noise = sim.draw_noise(veh, n + 10, 4)
    p = pack_params(veh, aero=False, thrust=False, nozzle=False, wind=True)
    prof = np.array([M.wind_model_E(float(z), p) for z in r.x[:n, 2]])
    v_air = np.linalg.norm(r.x[:n, 3:6] - prof, axis=1)
    h = v_air * dt / veh.wind.turbulence_length_m
    ref = _numpy_filter(noise[:n, M.NZ_TURB_WHITE:M.NZ_TURB_WHITE + 5], h, sigma)
    iw = M.AUX_NAMES.index("wind_x_E")
    seen = r.aux[:n, iw:iw + 3] - prof
    assert np.all(r.x[:n, 2] < veh.wind.turbulence_top_altitude_m)  # no fade in this window
    np.testing.assert_allclose(seen, ref, rtol=0, atol=1e-9)
    # the window spans airspeeds from the pad (a frozen field) to about 99 m/s, where the
    # correlation time L/V is 5.4 s (the model before this one took 300 m/s: 1.8 s)
    assert v_air[0] < 1.0 and v_air[-1] > 90.0
    # and the turbulence is really there: RMS of the order of sigma
    assert 0.3 * sigma < np.sqrt(np.mean(seen ** 2)) < 2.0 * sigma


def test_a_python_flight_computer_sees_the_same_turbulence_as_the_compiled_loop():
    """The sensed flight computer drives the loop one 10 ms period at a time (a Python
    ``update`` hook): the filter state is carried across those segments, so a hook that
    holds the nozzles flies the compiled run without a law. The two paths differ by
    round-off (1.4e-13 in the state with the turbulence off, the summation order of the
    segment loop); a filter that lost or repeated a tick would differ by about
    ``sigma sqrt(2 V T / L)`` = 0.01 m/s at once."""

    class Hold:
        def update(self, t, meas, ref):
            return np.zeros(3)

    veh = load_vehicle()
    veh = dc.replace(veh, wind=dc.replace(veh.wind, turbulence_sigma_mps=2.0))
    kw = dict(disturbances="all", seed=9, until=12.0, output_rate_hz=100.0)
    a = sim.simulate(veh, **kw)
    b = sim.simulate(veh, controller=Hold(), **kw)
    assert a.success and b.success
    iw = M.AUX_NAMES.index("wind_x_E")
    assert np.abs(a.aux[:, iw:iw + 3]).max() > 0.1
    np.testing.assert_allclose(a.aux[:, iw:iw + 3], b.aux[:, iw:iw + 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
