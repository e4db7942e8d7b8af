"""The estimating flight computer compiled: sensors, latency buffers, MEKF and the law.

The compiled twin of :class:`launchctl.flight.flight_computer.EstimatingFlightComputer` (its
sensor models :mod:`launchctl.flight.sensors`, its filter :mod:`launchctl.flight.estimation` on
filterpy): the same operations in the same order, so that a flight flown here equals
the Python reference to rounding (the filter's matrix products and the 3x3 inverse
are written out here; numpy calls BLAS/LAPACK for them). :func:`launchctl.core.integrator.run_sensed` flies a
whole flight in one call: :func:`launchctl.core.integrator.run_loop` runs :func:`fc_update`
at every flight-computer tick (the arrays as one :class:`SensedFC`), exactly as the Python
hook driver (``launchctl.flight.sim._run_python_hook``) runs the Python flight computer
between its one-period calls: the same integration step and tick times, the same
measurement and guidance reference handed to the flight computer, the same break-point
insertion, loss-of-control check and events.

Random numbers: the sensors' standard normals come in one array ``rn``, drawn in
advance from the flight computer's generator (``default_rng([seed, 1])`` after the
construction draws of the true gyro bias and misalignment, which the state ``fs``
carries) in the order the Python objects consume them: per tick 6 for the gyros
(rate noise, bias random-walk increment), at the first tick 3 for the initial
alignment error, and 3 for the attitude measurement on its ticks. ``fi[FI_IR]``
counts the normals used (the caller advances its generator by that many).

State arrays (all updated in place):

``fi`` (int64, :data:`N_FI`)
    tick count, estimator initialised, normals used, entries in the truth delay line
    and in the gyro-increment history, rows recorded, then the configuration:
    attitude every n ticks, gyro and attitude latencies (ticks), the law's code,
    record, diagnostics, and a flag set when the law returned a non-finite command.
``fp`` (float, :data:`N_FP`)
    flight-computer period (s), gyro noise and bias-walk scales per sample, attitude
    noise sigma (rad), initial alignment sigma (rad).
``fs`` (float, :data:`N_FS`)
    true gyro bias and misalignment (the sensors'), estimated quaternion, bias and
    misalignment, the last bias-corrected rate, and the filter's error state ``x``.
``P, F, Q, H, R``
    the filter's covariance, transition matrix (its rate block rewritten at each
    prediction), process noise, measurement matrix and noise.
``truth_q`` (L, 4), ``truth_w`` (L, 3)
    the delay line of true attitude and rates, oldest first (``L`` = the longer
    latency + 1).
``dq_buf`` (M, 4)
    the filter's last gyro increments, oldest first (latency compensation).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from launchctl.core.fcs import FCS_HOLD, fcs_step
from launchctl.core.frames import (
    euler_from_quat,
    quat_apply_small,
    quat_from_euler,
    quat_multiply,
    quat_propagate,
    quat_rotation_error,
    quat_small,
)

# integer state and configuration ``fi``
FI_K = 0
FI_INIT = 1
FI_IR = 2
FI_NTRUTH = 3
FI_NDQ = 4
FI_NLOG = 5
FI_ATT_EVERY = 6
FI_GYRO_LAG = 7
FI_ATT_LAG = 8
FI_LAW = 9
FI_RECORD = 10
FI_DIAG = 11
FI_BAD = 12
N_FI = 13

# float parameters ``fp``
FP_DT = 0
FP_S_ARW = 1
FP_S_BRW = 2
FP_ATT_SIGMA = 3
FP_INIT_SIGMA = 4
N_FP = 5

# float state ``fs``
FS_BIAS = 0      # true gyro bias (rad/s), random walk
FS_MIS = 3       # true misalignment (rad), constant
FS_Q = 6         # estimated attitude q_EB
FS_BIAS_E = 10   # estimated gyro bias (rad/s)
FS_MIS_E = 13    # estimated misalignment (rad)
FS_OMEGA = 16    # last bias-corrected gyro rate (rad/s)
FS_X = 19        # the filter's error state (9)
N_FS = 28


N_WK = 6  # scratch matrices of the filter (see :func:`workspace`)

#: The compiled estimating flight computer as :func:`launchctl.core.integrator.run_loop` takes
#: it: the law's parameters and state (its code in ``fi[FI_LAW]``), the state arrays of the
#: module docstring, the sensors' normals ``rn``, the per-tick records (``log_*``, as in
#: :func:`fc_estimate`) and the scratch ``wk`` (:func:`workspace`). A numba-compatible
#: named tuple: the loop reads each array by its name.
SensedFC = namedtuple("SensedFC", (
    "cparams", "cstate", "fi", "fp", "fs", "P", "F", "Q", "H", "R", "truth_q", "truth_w", "dq_buf", "rn",
    "log_t", "log_euler", "log_rates", "log_bias", "log_nees", "log_err", "log_sig", "log_gyro", "log_att",
    "wk"))


def no_flight_computer() -> SensedFC:
    """The :class:`SensedFC` of a flight without the compiled estimating flight computer:
    empty arrays of the same kinds (``fi`` empty), so that :func:`~launchctl.core.integrator.run_loop`
    is compiled once for both.

    Returns
    -------
    SensedFC
        Empty arrays (1-D, 2-D and 3-D as the flight computer's).
    """
    v, m = np.zeros(0), np.zeros((0, 0))
    return SensedFC(v, v, np.zeros(0, dtype=np.int64), v, v, m, m, m, m, m, m, m, m, v,
                    v, m, m, m, v, m, m, m, m, np.zeros((0, 0, 0)))


@njit(cache=True)
def workspace() -> np.ndarray:
    """Scratch of the flight computer (:data:`N_WK`, 9, 9), allocated once per flight.

    Returns
    -------
    numpy.ndarray
        Zeros, shape (:data:`N_WK`, 9, 9).
    """
    return np.zeros((N_WK, 9, 9))


def normals_needed(n_ticks: int, fresh: bool) -> int:
    """An upper bound of the normals ``n_ticks`` ticks draw (6 + at most 3 per tick, 3 at the first).

    Parameters
    ----------
    n_ticks : int
        Number of flight-computer ticks.
    fresh : bool
        The estimator is not initialised yet (its first tick draws the 3 normals of the
        initial alignment error).

    Returns
    -------
    int
        ``9 n_ticks`` plus 3 when ``fresh``.
    """
    return 9 * int(n_ticks) + (3 if fresh else 0)


@njit(cache=True)
def delay_push(buf: np.ndarray, n: int, row: np.ndarray) -> int:
    """Append ``row`` to the delay line ``buf`` (oldest first) holding ``n`` rows; the
    oldest row drops out when it is full (a ``deque(maxlen)``). Returns the new count.

    Parameters
    ----------
    buf : numpy.ndarray
        Delay line, shape (L, k), updated in place.
    n : int
        Rows it holds now (at most L).
    row : numpy.ndarray
        Row to append, shape (k,).

    Returns
    -------
    int
        Rows it holds afterwards, ``min(n + 1, L)``.
    """
    m = buf.shape[0]
    if n < m:
        for i in range(buf.shape[1]):
            buf[n, i] = row[i]
        return n + 1
    for r in range(m - 1):
        for i in range(buf.shape[1]):
            buf[r, i] = buf[r + 1, i]
    for i in range(buf.shape[1]):
        buf[m - 1, i] = row[i]
    return n


@njit(cache=True)
def gyro_sample(omega_true: np.ndarray, bias: np.ndarray, rn: np.ndarray, ir: int,
                s_arw: float, s_brw: float, out: np.ndarray) -> int:
    """One gyro sample into ``out`` (rad/s) and one step of the bias random walk
    (:meth:`launchctl.flight.sensors.SensorSuite.gyro`); uses ``rn[ir:ir + 6]``, returns ``ir + 6``.

    Parameters
    ----------
    omega_true : numpy.ndarray
        True body rate, shape (3,), rad/s.
    bias : numpy.ndarray
        True gyro bias, shape (3,), rad/s; stepped in place by its random walk after use.
    rn : numpy.ndarray
        Standard normals of the flight, shape (n,).
    ir : int
        Index of the next unused normal.
    s_arw : float
        Rate-noise standard deviation per sample, rad/s.
    s_brw : float
        Bias random-walk increment standard deviation per sample, rad/s.
    out : numpy.ndarray
        Output, shape (3,): the measured rate, rad/s.

    Returns
    -------
    int
        Index of the next unused normal, ``ir + 6``.
    """
    for i in range(3):
        out[i] = omega_true[i] + bias[i] + rn[ir + i] * s_arw
    for i in range(3):
        bias[i] = bias[i] + rn[ir + 3 + i] * s_brw
    return ir + 6


@njit(cache=True)
def attitude_sample(q_true: np.ndarray, mis: np.ndarray, rn: np.ndarray, ir: int,
                    att_sigma: float) -> np.ndarray:
    """One attitude sample ``q_true (x) dq(m + v)`` (:meth:`launchctl.flight.sensors.SensorSuite.attitude`);
    uses ``rn[ir:ir + 3]``.

    Parameters
    ----------
    q_true : numpy.ndarray
        True attitude ``q_EB``, shape (4,), scalar first.
    mis : numpy.ndarray
        Sensor misalignment ``m``, shape (3,), rad, body axes.
    rn : numpy.ndarray
        Standard normals of the flight, shape (n,).
    ir : int
        Index of the next unused normal (the caller advances it by 3).
    att_sigma : float
        Attitude noise standard deviation ``v``, rad, per axis.

    Returns
    -------
    numpy.ndarray
        Measured attitude ``q_EB``, shape (4,), unit.
    """
    e = np.empty(3)
    for i in range(3):
        e[i] = mis[i] + rn[ir + i] * att_sigma
    return quat_apply_small(q_true, e)


@njit(cache=True)
def _matmul(a: np.ndarray, b: np.ndarray, out: np.ndarray, bt: bool = False) -> None:
    """``out = a @ b`` (``bt``: ``a @ b.T``), summed in index order."""
    n, m = a.shape
    p = b.shape[0] if bt else b.shape[1]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += a[i, k] * (b[j, k] if bt else b[k, j])
            out[i, j] = s


@njit(cache=True)
def inv3(s: np.ndarray, out: np.ndarray, scratch: np.ndarray) -> None:
    """Inverse of a 3x3 matrix by LU with partial pivoting (as LAPACK's gesv on the
    identity, which numpy's ``inv`` calls). ``scratch`` (5, >= 3): work space.

    Parameters
    ----------
    s : numpy.ndarray
        Matrix to invert, shape (3, 3); not modified.
    out : numpy.ndarray
        Output, shape (3, 3): the inverse.
    scratch : numpy.ndarray
        Work space, shape (5, >= 3).
    """
    a = scratch[0:3, 0:3]
    y = scratch[3, 0:3]
    piv = scratch[4, 0:3]
    for r in range(3):
        piv[r] = r
        for j in range(3):
            a[r, j] = s[r, j]
    for c in range(3):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, 3):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                p = r
        if p != c:
            for j in range(3):
                tmp = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = tmp
            tmp = piv[c]
            piv[c] = piv[p]
            piv[p] = tmp
        for r in range(c + 1, 3):
            a[r, c] = a[r, c] / a[c, c]
            for j in range(c + 1, 3):
                a[r, j] -= a[r, c] * a[c, j]
    # solve L U X = (the rows of I permuted) column by column
    for col in range(3):
        for r in range(3):
            v = 1.0 if int(piv[r]) == col else 0.0
            for j in range(r):
                v -= a[r, j] * y[j]
            y[r] = v
        for r in range(2, -1, -1):
            v = y[r]
            for j in range(r + 1, 3):
                v -= a[r, j] * y[j]
            y[r] = v / a[r, r]
        for r in range(3):
            out[r, col] = y[r]


@njit(cache=True)
def _congruence(a: np.ndarray, b: np.ndarray, ab: np.ndarray, out: np.ndarray) -> None:
    """``out = (a b) a^T``, the product ``a b`` in the scratch ``ab`` (``out`` may be ``b``)."""
    _matmul(a, b, ab)
    _matmul(ab, a, out, True)


@njit(cache=True)
def _add_into(a: np.ndarray, b: np.ndarray) -> None:
    """``a += b`` in place (square matrices of ``a``'s size)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            a[i, j] = a[i, j] + b[i, j]


@njit(cache=True)
def kf_predict(x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray, wk: np.ndarray) -> None:
    """filterpy ``KalmanFilter.predict(F=F, Q=Q)``: ``x = F x``, ``P = (F P) F^T + Q``.
    ``wk`` (:data:`N_WK`, n, n): scratch.

    Parameters
    ----------
    x : numpy.ndarray
        State, shape (n,), updated in place.
    P : numpy.ndarray
        Covariance, shape (n, n), updated in place.
    F : numpy.ndarray
        Transition matrix, shape (n, n).
    Q : numpy.ndarray
        Process noise covariance, shape (n, n).
    wk : numpy.ndarray
        Scratch, shape (:data:`N_WK`, n, n).
    """
    n = x.shape[0]
    xn = wk[0, 0]
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += F[i, k] * x[k]
        xn[i] = s
    for i in range(n):
        x[i] = xn[i]
    _congruence(F, P, wk[1], P)
    _add_into(P, Q)


@njit(cache=True)
def kf_update(x: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray, z: np.ndarray,
              wk: np.ndarray) -> None:
    """filterpy ``KalmanFilter.update(z)``: ``y = z - H x``, ``S = H P H^T + R``,
    ``K = P H^T S^-1``, ``x = x + K y``, Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T``
    (the measurement of dimension 3). ``wk`` (:data:`N_WK`, n, n): scratch.

    Parameters
    ----------
    x, P
        As in :func:`kf_predict`.
    H : numpy.ndarray
        Measurement matrix, shape (3, n).
    R : numpy.ndarray
        Measurement noise covariance, shape (3, 3).
    z : numpy.ndarray
        Measurement, shape (3,).
    wk : numpy.ndarray
        Scratch, shape (:data:`N_WK`, n, n), n >= 5.
    """
    n = x.shape[0]
    m = z.shape[0]
    y = wk[0, 0, :m]
    for i in range(m):
        s = 0.0
        for k in range(n):
            s += H[i, k] * x[k]
        y[i] = z[i] - s
    pht = wk[1, :, :m]
    _matmul(P, H, pht, True)
    S = wk[0, 1:1 + m, :m]
    _matmul(H, pht, S)
    _add_into(S, R)
    si = wk[0, 4:4 + m, :m]
    inv3(S, si, wk[5])
    K = wk[2, :, :m]
    _matmul(pht, si, K)
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += K[i, k] * y[k]
        x[i] = x[i] + s
    ikh = wk[3]
    _matmul(K, H, ikh)
    for i in range(n):
        for j in range(n):
            ikh[i, j] = (1.0 if i == j else 0.0) - ikh[i, j]
    _congruence(ikh, P, wk[4], P)
    krk = wk[4]
    _congruence(K, R, wk[1, :, :m], krk)
    _add_into(P, krk)


@njit(cache=True)
def mekf_predict(fs: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray, dq_buf: np.ndarray,
                 n_dq: int, gyro: np.ndarray, dt: float, wk: np.ndarray) -> int:
    """:meth:`launchctl.flight.estimation.AttitudeEstimator.predict`; returns the new history count.

    Propagates the estimated attitude with the bias-corrected gyro rate, stores that rate
    and the increment, rewrites the rate block ``F[0:3, 0:3]`` and predicts the filter.

    Parameters
    ----------
    fs : numpy.ndarray
        Float state (:data:`N_FS`), updated in place (estimated quaternion, last rate,
        error state).
    P : numpy.ndarray
        Filter covariance, shape (9, 9), updated in place.
    F : numpy.ndarray
        Transition matrix, shape (9, 9); its rate block is rewritten.
    Q : numpy.ndarray
        Process noise covariance, shape (9, 9).
    dq_buf : numpy.ndarray
        History of gyro increment quaternions, shape (M, 4), oldest first, updated in place.
    n_dq : int
        Rows it holds now.
    gyro : numpy.ndarray
        Gyro sample, shape (3,), rad/s.
    dt : float
        Flight-computer period, s.
    wk : numpy.ndarray
        Scratch (:func:`workspace`).

    Returns
    -------
    int
        Rows of ``dq_buf`` held afterwards.
    """
    w = np.empty(3)
    for i in range(3):
        w[i] = gyro[i] - fs[FS_BIAS_E + i]
        fs[FS_OMEGA + i] = w[i]
    q, dq = quat_propagate(fs[FS_Q:FS_Q + 4], w, dt)
    fs[FS_Q:FS_Q + 4] = q
    n_dq = delay_push(dq_buf, n_dq, dq)
    F[0, 0], F[0, 1], F[0, 2] = 1.0, w[2] * dt, -w[1] * dt
    F[1, 0], F[1, 1], F[1, 2] = -w[2] * dt, 1.0, w[0] * dt
    F[2, 0], F[2, 1], F[2, 2] = w[1] * dt, -w[0] * dt, 1.0
    kf_predict(fs[FS_X:FS_X + 9], P, F, Q, wk)
    return n_dq


@njit(cache=True)
def mekf_update(fs: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray, dq_buf: np.ndarray,
                n_dq: int, q_meas: np.ndarray, latency_steps: int, wk: np.ndarray) -> None:
    """:meth:`launchctl.flight.estimation.AttitudeEstimator.update` (latency compensation, the
    filter update, the reset of the error state into the nominal one).

    Parameters
    ----------
    fs : numpy.ndarray
        Float state (:data:`N_FS`), updated in place (estimated quaternion, bias and
        misalignment; the error state is reset to zero).
    P : numpy.ndarray
        Filter covariance, shape (9, 9), updated in place.
    H : numpy.ndarray
        Measurement matrix, shape (3, 9).
    R : numpy.ndarray
        Measurement noise covariance, shape (3, 3), rad^2.
    dq_buf : numpy.ndarray
        History of gyro increment quaternions, shape (M, 4), oldest first.
    n_dq : int
        Rows it holds.
    q_meas : numpy.ndarray
        Attitude measurement ``q_EB``, shape (4,), taken ``latency_steps`` ticks ago.
    latency_steps : int
        Its latency, ticks: the last that many increments are applied to it.
    wk : numpy.ndarray
        Scratch (:func:`workspace`).
    """
    qm = q_meas.copy()
    if latency_steps > 0:
        for r in range(max(0, n_dq - latency_steps), n_dq):
            qm = quat_multiply(qm, dq_buf[r])
    z = quat_rotation_error(quat_apply_small(fs[FS_Q:FS_Q + 4], fs[FS_MIS_E:FS_MIS_E + 3]), qm)
    x = fs[FS_X:FS_X + 9]
    kf_update(x, P, H, R, z, wk)
    fs[FS_Q:FS_Q + 4] = quat_apply_small(fs[FS_Q:FS_Q + 4], x[0:3])
    for i in range(3):
        fs[FS_BIAS_E + i] = fs[FS_BIAS_E + i] + x[3 + i]
    for i in range(3):
        fs[FS_MIS_E + i] = fs[FS_MIS_E + i] + x[6 + i]
    x[:] = 0.0


@njit(cache=True)
def fc_estimate(t: float, q_true: np.ndarray, w_true: np.ndarray, fi: np.ndarray, fp: np.ndarray,
                fs: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: np.ndarray,
                truth_q: np.ndarray, truth_w: np.ndarray, dq_buf: np.ndarray, rn: np.ndarray,
                log_t: np.ndarray, log_euler: np.ndarray, log_rates: np.ndarray, log_bias: np.ndarray,
                log_nees: np.ndarray, log_err: np.ndarray, log_sig: np.ndarray, log_gyro: np.ndarray,
                log_att: np.ndarray, m_out: np.ndarray, wk: np.ndarray) -> None:
    """One tick of sensors and estimator on the true attitude ``q_true`` and rates ``w_true``:
    :meth:`launchctl.flight.flight_computer.EstimatingFlightComputer.estimate`. Writes the estimated
    (psi, theta, phi, p, q, r) into ``m_out`` and records the tick (with diagnostics also
    the raw samples: the gyro's rates into ``log_gyro`` and the attitude measurement
    ``q_EB`` into ``log_att``, NaN on the ticks without one). ``wk``: scratch
    (:func:`workspace`).

    Parameters
    ----------
    t : float
        Time of the tick, s.
    q_true : numpy.ndarray
        True attitude ``q_EB``, shape (4,), scalar first.
    w_true : numpy.ndarray
        True body rate, shape (3,), rad/s.
    fi, fp, fs : numpy.ndarray
        Integer state and configuration (:data:`N_FI`), float parameters
        (:data:`N_FP`) and float state (:data:`N_FS`) of the module docstring.
    P, F, Q : numpy.ndarray
        Filter covariance, transition matrix and process noise, shape (9, 9).
    H : numpy.ndarray
        Measurement matrix, shape (3, 9).
    R : numpy.ndarray
        Measurement noise covariance, shape (3, 3).
    truth_q, truth_w : numpy.ndarray
        Delay lines of the true attitude (L, 4) and rates (L, 3), rad/s.
    dq_buf : numpy.ndarray
        History of gyro increments, shape (M, 4).
    rn : numpy.ndarray
        Standard normals of the flight; ``fi[FI_IR]`` is advanced past those used.
    log_t, log_euler, log_rates, log_bias : numpy.ndarray
        Per-tick records (when ``fi[FI_RECORD]``): time (n,), s; estimated Euler angles
        (n, 3), rad; estimated rates (n, 3), rad/s; estimated bias (n, 3), rad/s.
    log_nees, log_err, log_sig, log_gyro, log_att : numpy.ndarray
        Diagnostics records (when ``fi[FI_DIAG]``): NEES (n,); true error state (n, 9);
        filter standard deviations (n, 9); gyro samples (n, 3), rad/s; attitude
        measurements (n, 4).
    m_out : numpy.ndarray
        Output, shape (6,): estimated (psi, theta, phi), rad, and (p, q, r), rad/s.
    wk : numpy.ndarray
        Scratch (:func:`workspace`).
    """
    k = fi[FI_K]
    n = delay_push(truth_q, fi[FI_NTRUTH], q_true)
    delay_push(truth_w, fi[FI_NTRUTH], w_true)
    fi[FI_NTRUTH] = n
    ig = max(0, n - 1 - fi[FI_GYRO_LAG])
    gyro = np.empty(3)
    ir = gyro_sample(truth_w[ig], fs[FS_BIAS:FS_BIAS + 3], rn, fi[FI_IR], fp[FP_S_ARW], fp[FP_S_BRW], gyro)
    if fi[FI_INIT] == 0:
        e0 = np.empty(3)
        for i in range(3):
            e0[i] = rn[ir + i] * fp[FP_INIT_SIGMA]
        ir += 3
        q0 = quat_multiply(q_true, quat_small(e0))
        nq = math.sqrt(q0[0] * q0[0] + q0[1] * q0[1] + q0[2] * q0[2] + q0[3] * q0[3])
        for i in range(4):
            fs[FS_Q + i] = q0[i] / nq
        for i in range(FS_BIAS_E, N_FS):
            fs[i] = 0.0
        fi[FI_INIT] = 1
        fi[FI_NDQ] = 0
    else:
        fi[FI_NDQ] = mekf_predict(fs, P, F, Q, dq_buf, fi[FI_NDQ], gyro, fp[FP_DT], wk)
    measured = k % fi[FI_ATT_EVERY] == 0
    qm = np.full(4, np.nan)
    if measured:
        ia = max(0, n - 1 - fi[FI_ATT_LAG])
        qm = attitude_sample(truth_q[ia], fs[FS_MIS:FS_MIS + 3], rn, ir, fp[FP_ATT_SIGMA])
        ir += 3
        mekf_update(fs, P, H, R, dq_buf, fi[FI_NDQ], qm, min(fi[FI_ATT_LAG], k), wk)
    fi[FI_IR] = ir
    psi, theta, phi = euler_from_quat(fs[FS_Q:FS_Q + 4])
    m_out[0] = psi
    m_out[1] = theta
    m_out[2] = phi
    for i in range(3):
        m_out[3 + i] = gyro[i] - fs[FS_BIAS_E + i]
    if fi[FI_RECORD] != 0:
        j = fi[FI_NLOG]
        if j < log_t.shape[0]:
            log_t[j] = t
            log_euler[j, 0] = psi
            log_euler[j, 1] = theta
            log_euler[j, 2] = phi
            for i in range(3):
                log_rates[j, i] = m_out[3 + i]
                log_bias[j, i] = fs[FS_BIAS_E + i]
            if fi[FI_DIAG] != 0:
                e = np.empty(9)
                e[0:3] = quat_rotation_error(fs[FS_Q:FS_Q + 4], q_true)
                for i in range(3):
                    e[3 + i] = fs[FS_BIAS + i] - fs[FS_BIAS_E + i]
                    e[6 + i] = fs[FS_MIS + i] - fs[FS_MIS_E + i]
                log_err[j, :] = e
                log_nees[j] = np.dot(e, np.linalg.solve(P, e))
                for i in range(9):
                    log_sig[j, i] = math.sqrt(P[i, i])
                for i in range(3):
                    log_gyro[j, i] = gyro[i]
                for i in range(4):
                    log_att[j, i] = qm[i]
            fi[FI_NLOG] = j + 1
    fi[FI_K] = k + 1


@njit(cache=True)
def fc_update(t: float, meas: np.ndarray, ref: np.ndarray, cparams: np.ndarray, cstate: np.ndarray,
              fi: np.ndarray, fp: np.ndarray, fs: np.ndarray, P: np.ndarray, F: np.ndarray,
              Q: np.ndarray, H: np.ndarray, R: np.ndarray, truth_q: np.ndarray, truth_w: np.ndarray,
              dq_buf: np.ndarray, rn: np.ndarray, log_t: np.ndarray, log_euler: np.ndarray,
              log_rates: np.ndarray, log_bias: np.ndarray, log_nees: np.ndarray, log_err: np.ndarray,
              log_sig: np.ndarray, log_gyro: np.ndarray, log_att: np.ndarray, cmd: np.ndarray,
              wk: np.ndarray) -> bool:
    """The flight-computer hook (:meth:`~launchctl.flight.flight_computer.EstimatingFlightComputer.update`):
    estimate, then the law (:func:`~launchctl.core.fcs.fcs_step`, from zero commands like
    ``CompiledLawController.step``) on the estimate. Writes ``cmd``; returns False when the law's commands
    are not finite.

    Parameters
    ----------
    t : float
        Time of the tick, s.
    meas : numpy.ndarray
        True measurement of the tick, shape (6,): Euler angles, rad, and body rates, rad/s
        (the sensors sample it).
    ref : numpy.ndarray
        Guidance reference, shape (6,): Euler angles, rad, and their rates, rad/s.
    cparams, cstate : numpy.ndarray
        Law parameters and state (:func:`~launchctl.core.fcs.fcs_step`); the state is
        updated in place. The law's code is ``fi[FI_LAW]``.
    fi, fp, fs : numpy.ndarray
        Integer, float-parameter and float-state arrays of the module docstring.
    P, F, Q, H, R : numpy.ndarray
        Filter matrices, as in :func:`fc_estimate`.
    truth_q, truth_w, dq_buf : numpy.ndarray
        Delay lines and gyro-increment history, as in :func:`fc_estimate`.
    rn : numpy.ndarray
        Standard normals of the flight.
    log_t, log_euler, log_rates, log_bias : numpy.ndarray
        Per-tick records, as in :func:`fc_estimate`.
    log_nees, log_err, log_sig, log_gyro, log_att : numpy.ndarray
        Diagnostics records, as in :func:`fc_estimate`.
    cmd : numpy.ndarray
        Output, shape (3,): the nozzle commands, rad (zero with the hold law).
    wk : numpy.ndarray
        Scratch (:func:`workspace`).

    Returns
    -------
    bool
        False when a command is not finite.
    """
    m = wk[0, 8, 0:6]
    q_true = quat_from_euler(meas[0], meas[1], meas[2])
    fc_estimate(t, q_true, meas[3:6], fi, fp, fs, P, F, Q, H, R, truth_q, truth_w, dq_buf, rn,
                log_t, log_euler, log_rates, log_bias, log_nees, log_err, log_sig, log_gyro, log_att, m, wk)
    c = wk[0, 7, 0:3]
    c[:] = 0.0
    code = fi[FI_LAW]
    if code != FCS_HOLD:
        fcs_step(code, cparams, cstate, t, fp[FP_DT], m, ref, c)
    ok = math.isfinite(c[0]) and math.isfinite(c[1]) and math.isfinite(c[2])
    cmd[0], cmd[1], cmd[2] = c[0], c[1], c[2]
    return ok


@njit(cache=True)
def estimate_series(t: np.ndarray, q_true: np.ndarray, w_true: np.ndarray, fi: np.ndarray, fp: np.ndarray,
                    fs: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray,
                    R: np.ndarray, truth_q: np.ndarray, truth_w: np.ndarray, dq_buf: np.ndarray,
                    rn: np.ndarray, log_t: np.ndarray, log_euler: np.ndarray, log_rates: np.ndarray,
                    log_bias: np.ndarray, log_nees: np.ndarray, log_err: np.ndarray,
                    log_sig: np.ndarray, log_gyro: np.ndarray, log_att: np.ndarray) -> None:
    """:func:`fc_estimate` at every record of a recorded truth (``t`` (n), ``q_true`` (n, 4),
    ``w_true`` (n, 3)): the estimator alone, as :func:`launchctl.flight.flight_computer.nees_campaign`
    runs it. ``cparams`` and ``cstate`` are not needed (no law); the rest as in :func:`run_sensed`.

    Parameters
    ----------
    t : numpy.ndarray
        Record times, shape (n,), s.
    q_true : numpy.ndarray
        True attitudes ``q_EB``, shape (n, 4).
    w_true : numpy.ndarray
        True body rates, shape (n, 3), rad/s.
    fi, fp, fs : numpy.ndarray
        Integer, float-parameter and float-state arrays of the module docstring,
        updated in place.
    P, F, Q, H, R, truth_q, truth_w, dq_buf
        As in :func:`fc_update`.
    rn : numpy.ndarray
        Standard normals.
    log_t, log_euler, log_rates, log_bias, log_nees, log_err, log_sig, log_gyro, log_att
        As in :func:`fc_update`.
    """
    m = np.empty(6)
    wk = workspace()
    for k in range(t.shape[0]):
        fc_estimate(t[k], q_true[k], w_true[k], fi, fp, fs, P, F, Q, H, R, truth_q, truth_w, dq_buf, rn,
                    log_t, log_euler, log_rates, log_bias, log_nees, log_err, log_sig, log_gyro, log_att,
                    m, wk)
