"""Sensor models: rate gyros and an attitude measurement (pure numpy, seeded).

Gyro (per axis, sampled at ``gyro_rate_hz``, latency ``gyro_latency_s``)::

    omega_meas_k = omega_true(t_k - latency) + b_k + n_k,    n_k ~ N(0, ARW^2 / T_s)
    b_0 ~ N(0, bias^2),  b_{k+1} = b_k + BRW sqrt(T_s) w_k

with ARW in rad/sqrt(s) (angle random walk: the white rate noise's intensity), BRW in
rad/s/sqrt(s). Attitude (navigation output, at ``attitude_rate_hz``, latency
``attitude_latency_s``): the true attitude rotated by a constant misalignment ``m``
(drawn per run) and white noise ``v``, both small body-axis rotations::

    q_meas = q_true(t - latency) (x) dq(m + v),   dq(e) = [1, e/2] normalised

Unit conversions: deg/sqrt(h) -> rad/sqrt(s): x pi/180 / 60; deg/h -> rad/s:
x pi/180 / 3600; deg/h/sqrt(h) -> rad/s/sqrt(s): x pi/180 / 3600 / 60.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from launchctl.core.frames import quat_apply_small, quat_multiply, quat_rotation_error, quat_small
from launchctl.vehicle.config import SensorConfig

DEG = math.pi / 180.0


@dataclass(frozen=True)
class SensorSI:
    """Sensor magnitudes in SI (rad, s)."""

    arw: float           # rad/sqrt(s)
    bias_sigma: float    # rad/s
    brw: float           # rad/s/sqrt(s)
    gyro_period: float   # s
    gyro_latency: float  # s
    att_sigma: float     # rad
    mis_sigma: float     # rad
    att_period: float    # s
    att_latency: float   # s
    init_sigma: float    # rad

    @classmethod
    def from_config(cls, s: SensorConfig) -> SensorSI:
        """The SI magnitudes of a vehicle file's sensor section (the module's conversions).

        Parameters
        ----------
        s : SensorConfig
            The sensor configuration (deg, deg/h, deg/sqrt(h), Hz, s).

        Returns
        -------
        SensorSI
            The same magnitudes in rad and s (rates as periods).
        """
        return cls(arw=s.gyro_arw_deg_per_rt_h * DEG / 60.0,
                   bias_sigma=s.gyro_bias_deg_per_h * DEG / 3600.0,
                   brw=s.gyro_bias_rw_deg_per_h_per_rt_h * DEG / 3600.0 / 60.0,
                   gyro_period=1.0 / s.gyro_rate_hz, gyro_latency=s.gyro_latency_s,
                   att_sigma=s.attitude_noise_deg * DEG, mis_sigma=s.attitude_misalignment_deg * DEG,
                   att_period=1.0 / s.attitude_rate_hz, att_latency=s.attitude_latency_s,
                   init_sigma=s.initial_attitude_error_deg * DEG)


def small_rotation_quat(e: np.ndarray) -> np.ndarray:
    """Unit quaternion of a small body-axis rotation vector ``e`` (rad): [1, e/2] normalised.

    Parameters
    ----------
    e : numpy.ndarray (3,)
        Small rotation vector, body axes, rad.

    Returns
    -------
    numpy.ndarray (4,)
        Unit quaternion, scalar first.
    """
    return quat_small(np.asarray(e, dtype=float))


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of scalar-first quaternions (the core's compiled one).

    Parameters
    ----------
    a, b : numpy.ndarray (4,)
        Quaternions, scalar first.

    Returns
    -------
    numpy.ndarray (4,)
        ``a (x) b``.
    """
    return quat_multiply(a, b)


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate of a scalar-first quaternion (the inverse of a unit one).

    Parameters
    ----------
    q : numpy.ndarray (4,)
        Quaternion, scalar first.

    Returns
    -------
    numpy.ndarray (4,)
        ``[q0, -q1, -q2, -q3]``.
    """
    return np.array([q[0], -q[1], -q[2], -q[3]])


def rotation_error(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """Small body-axis rotation (rad) taking attitude ``q_from`` to ``q_to``: 2 sgn vec(conj(q_from) q_to).

    Parameters
    ----------
    q_from, q_to : numpy.ndarray (4,)
        Attitude quaternions q_EB, scalar first.

    Returns
    -------
    numpy.ndarray (3,)
        The rotation vector in body axes of ``q_from``, rad.
    """
    return quat_rotation_error(q_from, q_to)


class SensorSuite:
    """Seeded gyro and attitude sensors. Call :meth:`gyro` and :meth:`attitude` with the
    (delayed) truth; the random state lives here, one generator per suite."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator) -> None:
        self.si = SensorSI.from_config(cfg)
        self.rng = rng
        si = self.si
        self.bias = rng.standard_normal(3) * si.bias_sigma
        self.misalignment = rng.standard_normal(3) * si.mis_sigma
        self.q_mis = small_rotation_quat(self.misalignment)
        self._s_arw = si.arw / math.sqrt(si.gyro_period)
        self._s_brw = si.brw * math.sqrt(si.gyro_period)

    def gyro(self, omega_true: np.ndarray) -> np.ndarray:
        """One gyro sample (rad/s); advances the bias random walk by one gyro period.

        Parameters
        ----------
        omega_true : numpy.ndarray (3,)
            True (delayed) body rate omega_B, rad/s.

        Returns
        -------
        numpy.ndarray (3,)
            Measured body rate: truth + bias + white noise, rad/s.
        """
        w = self.rng.standard_normal(6)
        meas = omega_true + self.bias + w[0:3] * self._s_arw
        self.bias = self.bias + w[3:6] * self._s_brw
        return meas

    def attitude(self, q_true: np.ndarray) -> np.ndarray:
        """One attitude sample: a unit quaternion q_EB.

        Parameters
        ----------
        q_true : numpy.ndarray (4,)
            True (delayed) attitude quaternion q_EB, scalar first.

        Returns
        -------
        numpy.ndarray (4,)
            ``q_true`` rotated by the misalignment plus white noise (body axes).
        """
        v = self.rng.standard_normal(3) * self.si.att_sigma
        return quat_apply_small(q_true, self.misalignment + v)
