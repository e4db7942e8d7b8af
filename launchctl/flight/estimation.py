"""Attitude estimator: a multiplicative (error-state) Kalman filter on filterpy.

Why filterpy's linear ``KalmanFilter`` on an error state, not the EKF or UKF: the
attitude kinematics are linear in the small rotation error about a propagated
quaternion, the measurement (navigation attitude) is a direct observation of that
error, and the filter then runs in ~20 us per step (a 16-state UKF costs 0.5-0.8 ms,
which would exceed the 1.5 s budget of a 240 s run at 100 Hz by itself). The
nominal quaternion and biases live outside the filter and absorb each update
("reset"), the standard MEKF (Markley & Crassidis 2014, ch. 6).

Error state (9): ``[dtheta (3) rad, dbias (3) rad/s, dmisalignment (3) rad]``.
Propagation with the bias-corrected gyro ``w = omega_g - b``::

    q <- q (x) exp(w dt);   F = [[I - [w x] dt, -I dt, 0], [0, I, 0], [0, 0, I]]
    Q = diag(ARW^2 dt I, BRW^2 dt I, 0)

Measurement: ``z = 2 vec(conj(q) (x) q_meas) = dtheta + dmis + v``, R = sigma_att^2 I.
A latency is compensated by rotating the delayed measurement forward with the gyro
increments since its time of validity. The misalignment is unobservable: its
states keep their prior, which keeps the covariance honest about it.
Body rates are estimated as ``omega_g - b``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from filterpy.kalman import KalmanFilter

from launchctl.core.frames import quat_apply_small, quat_propagate, quat_rotation_error
from launchctl.flight.sensors import SensorSI, qconj, qmul, rotation_error, small_rotation_quat


def _exp_quat(w: np.ndarray, dt: float) -> np.ndarray:
    a = w * dt
    th = math.sqrt(a @ a)
    if th < 1e-12:
        return small_rotation_quat(a)
    s = math.sin(0.5 * th) / th
    return np.array([math.cos(0.5 * th), a[0] * s, a[1] * s, a[2] * s])


def mekf_matrices(si: SensorSI) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The filter's initial covariance ``P0`` (9, 9), measurement matrix ``H`` (3, 9),
    measurement noise ``R`` (3, 3), process noise ``Q`` (9, 9) and the constant part of
    the transition matrix ``F`` (9, 9): shared by :class:`AttitudeEstimator` and the
    compiled flight computer (:mod:`launchctl.core.sensed`), so both start from the same bits.

    Parameters
    ----------
    si : SensorSI
        The sensor magnitudes (SI); the gyro period is the filter's step.

    Returns
    -------
    P0, H, R, Q, F : numpy.ndarray
        Shapes (9, 9), (3, 9), (3, 3), (9, 9), (9, 9): ``F`` holds the identity and the
        bias block ``-I dt``; its attitude block is set from the rate at each step.
    """
    P0 = np.diag([si.init_sigma**2] * 3 + [max(si.bias_sigma, 1e-12) ** 2] * 3
                 + [max(si.mis_sigma, 1e-12) ** 2] * 3)
    H = np.hstack([np.eye(3), np.zeros((3, 3)), np.eye(3)])
    R = np.eye(3) * max(si.att_sigma, 1e-9) ** 2
    dt = si.gyro_period
    Q = np.diag([si.arw**2 * dt] * 3 + [si.brw**2 * dt] * 3 + [0.0] * 3)
    F = np.eye(9)
    F[0:3, 3:6] = -np.eye(3) * dt
    return P0, H, R, Q, F


def history_length(si: SensorSI) -> int:
    """Length of the gyro-increment history that compensates the attitude latency.

    Parameters
    ----------
    si : SensorSI
        The sensor magnitudes (attitude latency and gyro period, s).

    Returns
    -------
    int
        ``round(att_latency / gyro_period) + 1`` gyro increments, at least 1.
    """
    return max(1, int(round(si.att_latency / si.gyro_period)) + 1)


class AttitudeEstimator:
    """MEKF estimating attitude, body rates and gyro biases (see module docstring)."""

    def __init__(self, si: SensorSI, q0: np.ndarray, *, bias0: np.ndarray | None = None) -> None:
        self.si = si
        self.q = np.array(q0, dtype=float) / np.linalg.norm(q0)
        self.bias = np.zeros(3) if bias0 is None else np.array(bias0, dtype=float)
        self.mis = np.zeros(3)
        self.omega = np.zeros(3)
        kf = KalmanFilter(dim_x=9, dim_z=3)
        kf.x = np.zeros((9, 1))
        kf.P, kf.H, kf.R, self._Q, self._F = mekf_matrices(si)
        self.kf = kf
        self._hist: deque[np.ndarray] = deque(maxlen=history_length(si))

    def predict(self, omega_gyro: np.ndarray) -> None:
        """Propagate one gyro period with a gyro sample (rad/s).

        Parameters
        ----------
        omega_gyro : numpy.ndarray (3,)
            Measured body rate omega_B, rad/s (the bias estimate is subtracted).
        """
        dt = self.si.gyro_period
        w = omega_gyro - self.bias
        self.omega = w
        self.q, dq = quat_propagate(self.q, w, dt)
        self._hist.append(dq)
        F = self._F
        F[0, 0], F[0, 1], F[0, 2] = 1.0, w[2] * dt, -w[1] * dt
        F[1, 0], F[1, 1], F[1, 2] = -w[2] * dt, 1.0, w[0] * dt
        F[2, 0], F[2, 1], F[2, 2] = w[1] * dt, -w[0] * dt, 1.0
        self.kf.predict(F=F, Q=self._Q)

    def update(self, q_meas: np.ndarray, latency_steps: int = 0) -> None:
        """Fuse one attitude measurement valid ``latency_steps`` gyro periods ago.

        Parameters
        ----------
        q_meas : numpy.ndarray (4,)
            Measured attitude quaternion q_EB, scalar first.
        latency_steps : int, default 0
            Gyro periods since the measurement's time of validity: it is rotated forward
            by the last that many gyro increments.
        """
        qm = np.array(q_meas, dtype=float)
        if latency_steps > 0:
            hist = list(self._hist)[-latency_steps:]
            for dq in hist:
                qm = qmul(qm, dq)
        # predicted measurement: the estimate seen through the estimated misalignment
        z = quat_rotation_error(quat_apply_small(self.q, self.mis), qm)
        self.kf.update(z.reshape(3, 1))
        dx = self.kf.x[:, 0]
        self.q = quat_apply_small(self.q, dx[0:3])
        self.bias = self.bias + dx[3:6]
        self.mis = self.mis + dx[6:9]
        self.kf.x[:] = 0.0

    def errors(self, q_true: np.ndarray, bias_true: np.ndarray, mis_true: np.ndarray) -> np.ndarray:
        """True estimation error in the filter's error coordinates (9,).

        Parameters
        ----------
        q_true : numpy.ndarray (4,)
            True attitude quaternion q_EB, scalar first.
        bias_true : numpy.ndarray (3,)
            True gyro bias, rad/s.
        mis_true : numpy.ndarray (3,)
            True attitude-measurement misalignment (small body-axis rotation), rad.

        Returns
        -------
        numpy.ndarray (9,)
            ``[dtheta (rad, estimate to truth), dbias (rad/s), dmisalignment (rad)]``, truth minus estimate.
        """
        return np.concatenate([rotation_error(self.q, q_true), bias_true - self.bias, mis_true - self.mis])

    def nees(self, q_true: np.ndarray, bias_true: np.ndarray, mis_true: np.ndarray) -> float:
        """Normalised estimation error squared e^T P^-1 e (chi-square with 9 dof if consistent).

        Parameters
        ----------
        q_true, bias_true
            As in :meth:`AttitudeEstimator.errors`.
        mis_true : numpy.ndarray (3,)
            True attitude-measurement misalignment, rad.

        Returns
        -------
        float
            The NEES of the error :meth:`errors` against the filter's covariance.
        """
        e = self.errors(q_true, bias_true, mis_true)
        return float(e @ np.linalg.solve(self.kf.P, e))

    def euler(self) -> tuple[float, float, float]:
        """The estimated attitude as Euler angles.

        Returns
        -------
        (psi, theta, phi) : tuple of float
            Z-Y-X Euler angles of the estimated q_EB, rad.
        """
        from launchctl.core.frames import euler_from_quat

        return euler_from_quat(self.q)


__all__ = ["AttitudeEstimator", "history_length", "mekf_matrices", "qconj"]
