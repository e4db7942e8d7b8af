"""Compiled central-difference Jacobians of the guidance step (for the linearization).

One compiled call per operating point instead of about forty Python calls of the model
and the guidance (:func:`launchctl.linear.linearize.linearize_flight_computer`, which calls it):
the same arithmetic in the same order as the Python reference it replaced, so the
linear flight computer is bit for bit the same (``tests/test_linearize.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launchctl.core import fcs
from launchctl.core.frames import quat_multiply
from launchctl.core.model import N_AUX, N_NOISE, N_STATE, eom


@njit(cache=True)
def _perturbed_state(x0: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """The full state at the linear-state perturbation ``dz`` (15): position, velocity and
    rates added, the attitude rotated by the small rotation ``dz[6:9]`` (the linearization's
    ``_full_state``)."""
    x = x0.copy()
    for i in range(6):
        x[i] += dz[i]
    dq = np.array([1.0, 0.5 * dz[6], 0.5 * dz[7], 0.5 * dz[8]])
    dq /= math.sqrt(dq[0] * dq[0] + dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3])
    x[6:10] = quat_multiply(x0[6:10], dq)
    for i in range(6):
        x[10 + i] += dz[9 + i]
    return x


@njit(cache=True)
def _guid(t_s: float, x0: np.ndarray, u0: np.ndarray, p: np.ndarray, br: np.ndarray, co: np.ndarray,
          guid_code: int, gparams: np.ndarray, dz: np.ndarray, dw: np.ndarray, dxi: float) -> np.ndarray:
    xx = _perturbed_state(x0, dz)
    uu = u0.copy()
    for i in range(3):
        uu[3 + i] += dw[i]
    noise = np.zeros(N_NOISE)
    xd = np.empty(N_STATE)
    aux = np.zeros(N_AUX)
    eom(t_s, xx, uu, p, br, co, noise, xd, aux)
    g = gparams.copy()
    if guid_code == fcs.GUID_GRAVITY_TURN and g.shape[0] >= fcs.GT_PREFIX:
        # no Euler step of the cross-range integral inside the Jacobian: the linear model
        # carries the integral as its own state
        g[fcs.GT_XI_T] = np.nan
    if dxi != 0.0:
        g[fcs.GT_XI] += dxi
    ref = np.zeros(6)
    fcs.guidance_ref(guid_code, g, t_s, xx, aux, uu, ref)
    return ref


@njit(cache=True)
def _wrapped_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    for i in range(3):
        d[i] = (d[i] + np.pi) % (2 * np.pi) - np.pi
    return d


@njit(cache=True)
def guidance_jacobians(t_s: float, x0: np.ndarray, u0: np.ndarray, p: np.ndarray, br: np.ndarray,
                       co: np.ndarray, guid_code: int, gparams: np.ndarray, steps_x: np.ndarray,
                       steps_w: np.ndarray, with_integral: bool
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ref0, guid_x, guid_w, guid_s)``: the reference at the operating point and its
    central differences by the linear states (steps ``steps_x``), the wind (``steps_w``,
    m/s) and the cross-range integral (step 1 m s, when ``with_integral``); the angle
    differences wrapped to (-pi, pi].

    Parameters
    ----------
    t_s : float
        Time of the operating point, s.
    x0 : numpy.ndarray
        Full state at the operating point, shape (16,) or (36,).
    u0 : numpy.ndarray
        Input vector at the operating point, shape (9,).
    p : numpy.ndarray
        Parameters from :func:`~launchctl.vehicle.packing.pack_params`.
    br, co : numpy.ndarray
        Aerodynamic splines (breaks, coefficients) from
        :func:`~launchctl.vehicle.packing.aero_spline`.
    guid_code : int
        Guidance code (:func:`~launchctl.core.fcs.guidance_ref`).
    gparams : numpy.ndarray
        Guidance parameters and state; not modified (each evaluation uses a copy, with
        the cross-range integral's Euler step disabled).
    steps_x : numpy.ndarray
        Difference steps of the n (15) linear states: position (m), velocity (m/s),
        small body-axis rotation (rad), body rates (rad/s), nozzle angles (rad).
    steps_w : numpy.ndarray
        Difference steps of the earth-frame wind input, shape (3,), m/s.
    with_integral : bool
        Also differentiate by the cross-range integral (code 1 with ``k_i > 0``).

    Returns
    -------
    ref0 : numpy.ndarray
        Reference (psi, theta, phi, dpsi, dtheta, dphi) at the operating point, shape (6,).
    guid_x : numpy.ndarray
        d(reference)/d(linear states), shape (6, n).
    guid_w : numpy.ndarray
        d(reference)/d(wind_E), shape (6, 3), per m/s.
    guid_s : numpy.ndarray
        d(reference)/d(cross-range integral), shape (6, 1), per m s (zero without
        ``with_integral``).
    """
    n = steps_x.size
    z0 = np.zeros(n)
    w0 = np.zeros(3)
    ref0 = _guid(t_s, x0, u0, p, br, co, guid_code, gparams, z0, w0, 0.0)
    gx = np.empty((6, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = steps_x[j]
        d = _wrapped_difference(_guid(t_s, x0, u0, p, br, co, guid_code, gparams, e, w0, 0.0),
                                _guid(t_s, x0, u0, p, br, co, guid_code, gparams, -e, w0, 0.0))
        for i in range(6):
            gx[i, j] = d[i] / (2 * e[j])
    gw = np.empty((6, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = steps_w[j]
        d = _wrapped_difference(_guid(t_s, x0, u0, p, br, co, guid_code, gparams, z0, e, 0.0),
                                _guid(t_s, x0, u0, p, br, co, guid_code, gparams, z0, -e, 0.0))
        for i in range(6):
            gw[i, j] = d[i] / (2 * e[j])
    gs = np.zeros((6, 1))
    if with_integral:
        d = _wrapped_difference(_guid(t_s, x0, u0, p, br, co, guid_code, gparams, z0, w0, 1.0),
                                _guid(t_s, x0, u0, p, br, co, guid_code, gparams, z0, w0, -1.0))
        for i in range(6):
            gs[i, 0] = d[i] / 2.0
    return ref0, gx, gw, gs
