"""Frames, quaternions and Euler angles.

Conventions (see ``docs/frames.md`` and the project's model notes):

* Earth frame ``E`` (OXYZ): flat, fixed at the pad, Z up, Y downrange, X cross-range.
* Body frame ``B`` (oxyz): origin at the CG, z along the long axis toward the nose.
* Euler angles (Psi, Theta, Phi) are the Z-Y-X sequence of Diebel (2006):
  ``dcm_BE = Rx(Phi) @ Ry(Theta) @ Rz(Psi)`` maps earth components to body
  components, ``v_B = dcm_BE @ v_E`` (paper Eq. 1a and Eq. 2 with its (2,1) typo
  corrected). Psi is the roll about the long axis, Theta and Phi the two tilts.
* Quaternions are scalar-first Hamilton quaternions ``q_EB = [q0, q1, q2, q3]`` that
  rotate body vectors into the earth frame: ``v_E = C(q_EB) @ v_B`` with
  ``C(q_EB) = dcm_BE.T``. Their kinematics is paper Eq. 35,
  ``dq/dt = 1/2 q (x) [0, omega_B]``.

All functions are numba-compiled scalar code so that the equations of motion can
call them; they also work from Python on float64 arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def dcm_be_from_euler(psi: float, theta: float, phi: float) -> np.ndarray:
    """Earth-to-body rotation matrix, paper Eq. 2 (corrected element (2,1)).

    Parameters
    ----------
    psi, theta, phi : float
        Euler angles of the Z-Y-X sequence, rad.

    Returns
    -------
    numpy.ndarray
        ``dcm_BE`` (3, 3) with ``v_B = dcm_BE @ v_E``.
    """
    cps, sps = math.cos(psi), math.sin(psi)
    cth, sth = math.cos(theta), math.sin(theta)
    cph, sph = math.cos(phi), math.sin(phi)
    r = np.empty((3, 3))
    r[0, 0] = cps * cth
    r[0, 1] = cth * sps
    r[0, 2] = -sth
    r[1, 0] = cps * sph * sth - cph * sps
    r[1, 1] = cph * cps + sph * sps * sth
    r[1, 2] = cth * sph
    r[2, 0] = sph * sps + cph * cps * sth
    r[2, 1] = cph * sps * sth - cps * sph
    r[2, 2] = cph * cth
    return r


@njit(cache=True)
def dcm_eb_from_quat(q: np.ndarray) -> np.ndarray:
    """Body-to-earth rotation matrix ``C(q_EB)`` of a unit scalar-first quaternion.

    Parameters
    ----------
    q : numpy.ndarray
        ``[q0, q1, q2, q3]``, scalar first, rotating body vectors into the earth frame.

    Returns
    -------
    numpy.ndarray
        ``dcm_EB`` (3, 3) with ``v_E = dcm_EB @ v_B``; ``dcm_BE = dcm_EB.T``.
    """
    e = dcm_eb_elements(q[0], q[1], q[2], q[3])
    c = np.empty((3, 3))
    for k in range(9):
        c[k // 3, k % 3] = e[k]
    return c


@njit(cache=True, inline="always")
def dcm_eb_elements(q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float, float, float,
                                                                      float, float, float, float]:
    """The nine elements of ``dcm_EB`` (row by row) of the unit quaternion ``q_EB``
    (scalar first): the one implementation of the body-to-earth matrix, for scalar code
    (:func:`launchctl.core.model.eom`) and for :func:`dcm_eb_from_quat`.

    Parameters
    ----------
    q0, q1, q2, q3 : float
        Components of the unit quaternion ``q_EB``, scalar ``q0`` first.

    Returns
    -------
    tuple of float
        ``(c00, c01, c02, c10, c11, c12, c20, c21, c22)``, the elements of ``dcm_EB``
        (``v_E = dcm_EB @ v_B``) in row-major order.
    """
    return (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2.0 * (q2 * q3 - q0 * q1),
            2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


@njit(cache=True)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` of scalar-first quaternions.

    Parameters
    ----------
    a, b : numpy.ndarray
        Quaternions ``[q0, q1, q2, q3]``, shape (4,), scalar first.

    Returns
    -------
    numpy.ndarray
        The product ``a (x) b``, shape (4,); not renormalised.
    """
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@njit(cache=True)
def quat_from_euler(psi: float, theta: float, phi: float) -> np.ndarray:
    """Quaternion ``q_EB`` whose matrix is ``dcm_BE(psi, theta, phi).T``.

    Replaces the garbled paper Eq. 33: ``q_EB = qz(psi) (x) qy(theta) (x) qx(phi)``,
    each factor an active rotation about the named earth/intermediate axis.

    Parameters
    ----------
    psi, theta, phi : float
        Euler angles, rad.

    Returns
    -------
    numpy.ndarray
        Unit quaternion ``[q0, q1, q2, q3]``.
    """
    cps, sps = math.cos(0.5 * psi), math.sin(0.5 * psi)
    cth, sth = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cph, sph = math.cos(0.5 * phi), math.sin(0.5 * phi)
    q = np.empty(4)
    q[0] = cps * cth * cph + sps * sth * sph
    q[1] = cps * cth * sph - sps * sth * cph
    q[2] = cps * sth * cph + sps * cth * sph
    q[3] = sps * cth * cph - cps * sth * sph
    return q


@njit(cache=True)
def euler_from_dcm_be(r: np.ndarray) -> tuple[float, float, float]:
    """Euler angles (psi, theta, phi), rad, from ``dcm_BE`` (inverse of Eq. 2).

    ``theta = -asin(r[0, 2])`` in [-pi/2, pi/2]; psi and phi in (-pi, pi].

    Parameters
    ----------
    r : numpy.ndarray
        Earth-to-body matrix ``dcm_BE``, shape (3, 3), ``v_B = dcm_BE @ v_E``.

    Returns
    -------
    psi, theta, phi : float
        Z-Y-X Euler angles, rad.
    """
    s = -r[0, 2]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    theta = math.asin(s)
    psi = math.atan2(r[0, 1], r[0, 0])
    phi = math.atan2(r[1, 2], r[2, 2])
    return psi, theta, phi


@njit(cache=True)
def euler_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """Euler angles (psi, theta, phi), rad, of a quaternion ``q_EB``.

    Replaces the garbled paper Eq. 34; the quaternion is normalised first.

    Parameters
    ----------
    q : numpy.ndarray
        Quaternion ``q_EB`` ``[q0, q1, q2, q3]``, shape (4,), scalar first; need not be unit.

    Returns
    -------
    psi, theta, phi : float
        Z-Y-X Euler angles, rad (see :func:`euler_from_dcm_be` for the ranges).
    """
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qn = q / n
    return euler_from_dcm_be(dcm_eb_from_quat(qn).T)


@njit(cache=True)
def quat_derivative(q: np.ndarray, omega_b: np.ndarray) -> np.ndarray:
    """Paper Eq. 35: ``dq/dt = 1/2 q (x) [0, omega_B]``, 1/s.

    Parameters
    ----------
    q : numpy.ndarray
        Quaternion ``q_EB``, shape (4,), scalar first.
    omega_b : numpy.ndarray
        Body angular rate ``omega_B`` about the body x, y, z axes, shape (3,), rad/s.

    Returns
    -------
    numpy.ndarray
        ``dq/dt``, shape (4,), 1/s.
    """
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    p, r_, s = omega_b[0], omega_b[1], omega_b[2]
    out = np.empty(4)
    out[0] = 0.5 * (-q1 * p - q2 * r_ - q3 * s)
    out[1] = 0.5 * (q0 * p + q2 * s - q3 * r_)
    out[2] = 0.5 * (q0 * r_ - q1 * s + q3 * p)
    out[3] = 0.5 * (q0 * s + q1 * r_ - q2 * p)
    return out


@njit(cache=True)
def euler_rates(psi: float, theta: float, phi: float, omega_b: np.ndarray) -> tuple[float, float, float]:
    """Euler-angle rates (dpsi, dtheta, dphi), rad/s, from body rates (Z-Y-X sequence).

    ``omega_B = [dphi - sin(theta) dpsi,
                 cos(phi) dtheta + sin(phi) cos(theta) dpsi,
                 -sin(phi) dtheta + cos(phi) cos(theta) dpsi]`` (Diebel 2006, Eq. 2.47 form),
    inverted; singular at theta = +-pi/2.

    Parameters
    ----------
    psi, theta, phi : float
        Z-Y-X Euler angles, rad (``psi`` does not enter the result).
    omega_b : numpy.ndarray
        Body angular rate ``omega_B``, shape (3,), rad/s.

    Returns
    -------
    dpsi, dtheta, dphi : float
        Euler-angle rates, rad/s.
    """
    p, q, r = omega_b[0], omega_b[1], omega_b[2]
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    dpsi = (sph * q + cph * r) / cth
    dtheta = cph * q - sph * r
    dphi = p + sth * dpsi
    return dpsi, dtheta, dphi


@njit(cache=True)
def body_rates_from_euler_rates(
    theta: float, phi: float, dpsi: float, dtheta: float, dphi: float
) -> np.ndarray:
    """Body rates ``omega_B``, rad/s, from Z-Y-X Euler-angle rates.

    Inverse of :func:`euler_rates`.

    Parameters
    ----------
    theta, phi : float
        Euler tilt angles, rad (the roll angle psi does not enter).
    dpsi, dtheta, dphi : float
        Euler-angle rates, rad/s.

    Returns
    -------
    numpy.ndarray
        ``omega_B``, shape (3,), rad/s.
    """
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    w = np.empty(3)
    w[0] = dphi - sth * dpsi
    w[1] = cph * dtheta + sph * cth * dpsi
    w[2] = -sph * dtheta + cph * cth * dpsi
    return w


def euler_from_quat_array(q: np.ndarray) -> np.ndarray:
    """Vectorised :func:`euler_from_quat` for an (n, 4) array; returns (n, 3) (psi, theta, phi), rad.

    Parameters
    ----------
    q : numpy.ndarray
        Quaternions ``q_EB``, scalar first, shape (n, 4) or anything reshapeable to it
        (e.g. a single (4,) quaternion); each row is normalised first.

    Returns
    -------
    numpy.ndarray
        Euler angles ``(psi, theta, phi)`` per row, shape (n, 3), rad.
    """
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q0, q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # dcm_BE = C(q)^T: r[0,1] = c[1,0], r[0,0] = c[0,0], r[0,2] = c[2,0], r[1,2] = c[2,1], r[2,2] = c[2,2]
    r00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    r01 = 2.0 * (q1 * q2 + q0 * q3)
    r02 = 2.0 * (q1 * q3 - q0 * q2)
    r12 = 2.0 * (q2 * q3 + q0 * q1)
    r22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    out = np.empty((q.shape[0], 3))
    out[:, 0] = np.arctan2(r01, r00)
    out[:, 1] = np.arcsin(np.clip(-r02, -1.0, 1.0))
    out[:, 2] = np.arctan2(r12, r22)
    return out


@njit(cache=True)
def quat_small(e: np.ndarray) -> np.ndarray:
    """Unit quaternion of a small body-axis rotation ``e`` (rad): [1, e/2] normalised.

    Parameters
    ----------
    e : numpy.ndarray
        Small rotation vector about the body axes, shape (3,), rad.

    Returns
    -------
    numpy.ndarray
        Unit quaternion, shape (4,), scalar first.
    """
    q = np.empty(4)
    q[0] = 1.0
    q[1] = 0.5 * e[0]
    q[2] = 0.5 * e[1]
    q[3] = 0.5 * e[2]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q / n


@njit(cache=True)
def quat_apply_small(q: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``q (x) quat_small(e)``, renormalised.

    Parameters
    ----------
    q : numpy.ndarray
        Quaternion ``q_EB``, shape (4,), scalar first.
    e : numpy.ndarray
        Small body-axis rotation to apply, shape (3,), rad.

    Returns
    -------
    numpy.ndarray
        Corrected unit quaternion, shape (4,).
    """
    r = quat_multiply(q, quat_small(e))
    n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
    return r / n


@njit(cache=True)
def quat_propagate(q: np.ndarray, w: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Propagate ``q`` by the body rate ``w`` (rad/s) held over ``dt``: (q (x) dq, dq).

    Parameters
    ----------
    q : numpy.ndarray
        Quaternion ``q_EB``, shape (4,), scalar first.
    w : numpy.ndarray
        Body angular rate ``omega_B``, shape (3,), rad/s, held constant over the step.
    dt : float
        Step, s.

    Returns
    -------
    q_new : numpy.ndarray
        ``q (x) dq``, shape (4,) (not renormalised).
    dq : numpy.ndarray
        Exact increment quaternion of the rotation ``w * dt``, shape (4,); below a
        1e-12 rad angle the first-order ``[1, w dt / 2]``.
    """
    ax, ay, az = w[0] * dt, w[1] * dt, w[2] * dt
    th = math.sqrt(ax * ax + ay * ay + az * az)
    dq = np.empty(4)
    if th < 1e-12:
        dq[0], dq[1], dq[2], dq[3] = 1.0, 0.5 * ax, 0.5 * ay, 0.5 * az
    else:
        s = math.sin(0.5 * th) / th
        dq[0], dq[1], dq[2], dq[3] = math.cos(0.5 * th), ax * s, ay * s, az * s
    return quat_multiply(q, dq), dq


@njit(cache=True)
def quat_rotation_error(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """Small body-axis rotation (rad) from ``q_from`` to ``q_to``: 2 sgn vec(conj(q_from) (x) q_to).

    The sign ``sgn`` is that of the scalar part, so the shorter rotation is returned.

    Parameters
    ----------
    q_from, q_to : numpy.ndarray
        Unit quaternions ``q_EB``, shape (4,), scalar first.

    Returns
    -------
    numpy.ndarray
        Rotation vector about the body axes of ``q_from``, shape (3,), rad (small-angle).
    """
    a = q_from
    b = q_to
    d0 = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    d1 = a[0] * b[1] - a[1] * b[0] - a[2] * b[3] + a[3] * b[2]
    d2 = a[0] * b[2] + a[1] * b[3] - a[2] * b[0] - a[3] * b[1]
    d3 = a[0] * b[3] - a[1] * b[2] + a[2] * b[1] - a[3] * b[0]
    s = 2.0 if d0 >= 0.0 else -2.0
    out = np.empty(3)
    out[0] = s * d1
    out[1] = s * d2
    out[2] = s * d3
    return out
