"""Flight computer kernels: guidance references and control laws, compiled for the loop.

The simulator's loop calls :func:`guidance_ref` and then :func:`fcs_step` at the
flight-computer rate. The Python-facing objects (explicit state, docs, unit tests)
are in :mod:`launchctl.flight.control` and :mod:`launchctl.flight.guidance`; they pack themselves into
the arrays used here.

Attitude errors
---------------
The loops act on the small-angle attitude error in body axes, ``e_B = 2 sgn(q_e0)
vec(q_e)`` with ``q_e = conj(q) (x) q_ref`` (the rotation from the actual to the
reference body frame), and on the body-rate error ``omega_ref_B - omega_B``. At zero
tilt these are the paper's Euler errors (x: Phi, y: Theta, z: Psi); unlike Euler
errors they stay decoupled when the vehicle is pitched over 60 deg. The paper's wiring
is kept: x-error -> xi, y-error -> zeta (common), z-error -> zeta_diff, with the signs
that make a positive loop output a positive body moment::

    xi_cmd = +u_x,   zeta_cmd = -u_y,   zeta_diff = -u_z

Control codes (``fcs_code``)
----------------------------
``0`` hold: the commands keep their initial value (open loop).
``1`` PID with rate feedback (filtered) and clamping anti-windup.
``2`` UIR: the conditional-integrator sliding-mode regulator of Seshagiri & Khalil (2005).

Parameter array ``cparams`` (both laws)::

    [n, u_max, t_0 .. t_{n-1}, g[loop 0..2][param 0..3][n]]

PID params per loop: kp (rad/rad), ki (rad/(rad s)), kd (rad/(rad/s)), tf (s).
UIR params per loop: k0 (1/s), k1 (1/s), k (rad), mu (rad/s).
State ``cstate``: PID ``[I_x, I_y, I_z, D_x, D_y, D_z, initialised]``;
UIR ``[sigma_x, sigma_y, sigma_z]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launchctl.core.codes import FCS_FILTERED, FCS_HOLD, FCS_PID, FCS_UIR
from launchctl.core.frames import body_rates_from_euler_rates, quat_from_euler
from launchctl.core.model import (
    A_DYNAMIC_PRESSURE_PA,
    A_FUEL_MASS_KG,
    A_GRAVITY_MPS2,
    A_OXIDIZER_MASS_KG,
    A_SPECIFIC_FORCE_X_B,
    A_SPECIFIC_FORCE_Y_B,
    A_SPECIFIC_FORCE_Z_B,
    A_WIND_X_E,
    A_WIND_Y_E,
    A_WIND_Z_E,
)

GUID_ZERO = 0
GUID_GRAVITY_TURN = 1
GUID_TABLE = 2
#: Code-2 layout: ``[n, t (n), psi (n), theta (n), phi (n)]`` (s, rad), then an optional step.
GTAB_N = 0
GTAB_T = 1
#: Code-1 layout: the fixed prefix ``[0:17]`` (see :func:`guidance_ref`), then the cross-range
#: integral ``[17]`` gain ``k_i`` (rad of tilt per m s; 0: off), ``[18]`` its state (the time
#: integral of the cross-range position, m s) and ``[19]`` the time of its last update (s,
#: nan at first), then the cross-range steering schedule: ``[20]`` its row count ``n``
#: (0: the constant frequency of ``[9]``; at most :data:`GT_XR_MAX`), ``[21:29]`` its times
#: (s) and ``[29:37]`` its frequencies (rad/s), linear in time, end values held,
#: then the path table from :data:`GT_PATH` on: ``[k_path, n, t[n], gamma[n]]``.
#: The fixed prefix of code 1, by name (the ``GT_S_`` entries are the guidance's own state,
#: advanced by :func:`guidance_ref`; :meth:`launchctl.flight.guidance.GravityTurn.kernel`
#: writes them at their start values).
GT_T_KICK_S = 0             # start of the pitch kick, s
GT_KICK_RAD = 1             # kick angle, rad
GT_PITCHOVER_S = 2          # end of the kick, s
GT_BLEND_S = 3              # blend into the gravity turn, s
GT_Q_EXO_PA = 4             # dynamic pressure below which the exo-atmospheric bias starts, Pa
GT_BIAS_RAD = 5             # exo-atmospheric pitch bias, rad
GT_BIAS_RAMP_S = 6          # its ramp time, s
GT_S_BIAS_START_S = 7       # state: time the bias started, s (nan until then)
GT_S_QBAR_MAX_PA = 8        # state: largest dynamic pressure so far, Pa
GT_XR_OMEGA_RAD_S = 9       # constant cross-range steering frequency, rad/s
GT_XR_TILT_LIMIT_RAD = 10   # limit of the cross-range tilt, rad
GT_STEP_T_S = 11            # optional reference step: its time, s (inf: none), then psi, theta, phi (rad)
GT_XR_LOAD_RELIEF = 15      # cross-range load relief (rad per rad of sideslip)
GT_PITCH_LOAD_RELIEF = 16   # pitch load relief fraction
GT_XI_GAIN = 17             # cross-range integral gain, rad of tilt per m s
GT_XI = 18                  # state: the cross-range integral, m s
GT_XI_T = 19                # state: the time of its last update, s (nan at first)
GT_XR_N = 20
GT_XR_MAX = 8
GT_XR_T = 21
GT_XR_W = GT_XR_T + GT_XR_MAX
GT_PATH = GT_XR_W + GT_XR_MAX
GT_PATH_N = GT_PATH + 1
GT_PREFIX = GT_PATH

CMD_SIGN = (1.0, -1.0, -1.0)  # loop output -> (xi_cmd, zeta_cmd, zeta_diff)


@njit(cache=True)
def attitude_error_body(meas: np.ndarray, ref: np.ndarray, err: np.ndarray) -> None:
    """Body-axis attitude error (rad) and rate error (rad/s) of ``meas`` toward ``ref``.

    ``err[0:3]`` = small-angle rotation from the actual to the reference body frame,
    in body axes; ``err[3:6]`` = ``omega_ref_B - omega_B`` where ``omega_ref_B`` comes
    from the reference Euler rates.

    Parameters
    ----------
    meas : numpy.ndarray
        Measurement, shape (6,): Euler angles (psi, theta, phi), rad, and body rates
        (p, q, r), rad/s.
    ref : numpy.ndarray
        Reference, shape (6,): Euler angles (psi, theta, phi), rad, and Euler-angle rates
        (dpsi, dtheta, dphi), rad/s (as written by :func:`guidance_ref`).
    err : numpy.ndarray
        Output, shape (6,), written in place: attitude error (rad) then rate error
        (rad/s), body axes.
    """
    q = quat_from_euler(meas[0], meas[1], meas[2])
    r = quat_from_euler(ref[0], ref[1], ref[2])
    # q_e = conj(q) (x) r
    e0 = q[0] * r[0] + q[1] * r[1] + q[2] * r[2] + q[3] * r[3]
    e1 = q[0] * r[1] - q[1] * r[0] - q[2] * r[3] + q[3] * r[2]
    e2 = q[0] * r[2] + q[1] * r[3] - q[2] * r[0] - q[3] * r[1]
    e3 = q[0] * r[3] - q[1] * r[2] + q[2] * r[1] - q[3] * r[0]
    s = 2.0 if e0 >= 0.0 else -2.0
    err[0] = s * e1
    err[1] = s * e2
    err[2] = s * e3
    w = body_rates_from_euler_rates(ref[1], ref[2], ref[3], ref[4], ref[5])
    err[3] = w[0] - meas[3]
    err[4] = w[1] - meas[4]
    err[5] = w[2] - meas[5]


@njit(cache=True)
def interval(g: np.ndarray, t0: int, n: int, t: float) -> tuple[int, float]:
    """Interval ``j`` and fraction ``f`` of ``t`` in the increasing times ``g[t0:t0+n]``
    (clamped: ``(0, 0)`` before, ``(n - 2, 1)`` after; ``(0, 0)`` for a single time).

    Parameters
    ----------
    g : numpy.ndarray
        Flat parameter array holding the times.
    t0 : int
        Index in ``g`` of the first time.
    n : int
        Number of times.
    t : float
        Time to locate, s.

    Returns
    -------
    j : int
        Interval index, in ``[0, n - 2]``.
    f : float
        Fraction of ``t`` in the interval ``[g[t0 + j], g[t0 + j + 1]]``, in [0, 1].
    """
    if n < 2 or t <= g[t0]:
        return 0, 0.0
    if t >= g[t0 + n - 1]:
        return n - 2, 1.0
    lo = 0
    hi = n - 2
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if g[t0 + mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo, (t - g[t0 + lo]) / (g[t0 + lo + 1] - g[t0 + lo])


@njit(cache=True)
def schedule_value(cparams: np.ndarray, loop: int, k: int, t: float) -> float:
    """Gain ``k`` of ``loop`` at time ``t``, linear in time, end values held.

    Parameters
    ----------
    cparams : numpy.ndarray
        Law parameters ``[n, u_max, t_0 .. t_{n-1}, g[loop][param][n]]`` (module docstring).
    loop : int
        Loop 0, 1, 2 (body x, y, z).
    k : int
        Gain index 0-3 (PID: kp, ki, kd, tf; UIR: k0, k1, k, mu).
    t : float
        Time since liftoff, s.

    Returns
    -------
    float
        The scheduled gain, in that gain's unit.
    """
    n = int(cparams[0])
    base = 2 + n + (loop * 4 + k) * n
    if n == 1:
        return cparams[base]
    j, f = interval(cparams, 2, n, t)
    return cparams[base + j] * (1.0 - f) + cparams[base + j + 1] * f


@njit(cache=True)
def pid_update(kp: float, ki: float, kd: float, tf: float, u_max: float, dt: float,
               e: float, de: float, state: np.ndarray, loop: int) -> float:
    """One PID update with filtered rate feedback and clamping anti-windup.

    ``u = kp e + ki I + kd D`` where ``D`` is ``de`` through a first-order filter of time
    constant ``tf`` (exact discretisation; ``tf = 0``: no filter), and ``I`` integrates
    ``e`` (forward Euler) only while the output is not saturated in the direction of
    ``e``. The output is limited to ``+-u_max``.

    Parameters
    ----------
    kp : float
        Proportional gain, rad/rad.
    ki : float
        Integral gain, rad/(rad s).
    kd : float
        Derivative (rate) gain, rad/(rad/s).
    tf : float
        Time constant of the rate filter, s (0: no filter).
    u_max : float
        Output limit, rad.
    dt : float
        Flight-computer period, s.
    e : float
        Attitude error of this loop, rad.
    de : float
        Rate error of this loop, rad/s.
    state : numpy.ndarray
        PID state ``[I_x, I_y, I_z, D_x, D_y, D_z, initialised]``, updated in place; the
        filter starts at ``de`` while ``initialised`` is 0.
    loop : int
        Loop 0, 1, 2 (body x, y, z).

    Returns
    -------
    float
        Loop output, rad, within ``+-u_max``.
    """
    if tf > 0.0:
        if state[6] == 0.0:
            state[3 + loop] = de
        a = math.exp(-dt / tf)
        state[3 + loop] = a * state[3 + loop] + (1.0 - a) * de
        d = state[3 + loop]
    else:
        d = de
    u = kp * e + ki * state[loop] + kd * d
    sat = abs(u) >= u_max
    if not (sat and e * u > 0.0):
        state[loop] += e * dt
        u = kp * e + ki * state[loop] + kd * d
    if u > u_max:
        u = u_max
    elif u < -u_max:
        u = -u_max
    return u


@njit(cache=True)
def uir_update(k0: float, k1: float, k: float, mu: float, dt: float, e: float, de: float,
               state: np.ndarray, loop: int) -> float:
    """One UIR update (Seshagiri & Khalil 2005, conditional integrator).

    ``s = k0 sigma + k1 e + de``;  ``u = k sat(s / mu)``;
    ``dsigma/dt = -k0 sigma + mu sat(s / mu)`` (forward Euler). Here ``e`` is
    reference minus measurement, so ``u = k sat(s/mu)`` is Khalil's ``-k sat(s/mu)``
    written for ``e_K = -e``. Inside the boundary layer it is the PID
    ``(k/mu)[(k0 + k1) e + k0 k1 int(e) + de]``.

    Parameters
    ----------
    k0 : float
        Integrator gain, 1/s.
    k1 : float
        Sliding-surface gain on the error, 1/s.
    k : float
        Output amplitude, rad.
    mu : float
        Boundary-layer width, rad/s.
    dt, e, de
        As in :func:`pid_update`.
    state : numpy.ndarray
        UIR state ``[sigma_x, sigma_y, sigma_z]``, updated in place.
    loop : int
        Loop 0, 1, 2 (body x, y, z).

    Returns
    -------
    float
        Loop output, rad, within ``+-k``.
    """
    sig = state[loop]
    s = k0 * sig + k1 * e + de
    r = s / mu
    if r > 1.0:
        r = 1.0
    elif r < -1.0:
        r = -1.0
    u = k * r
    state[loop] = sig + dt * (-k0 * sig + mu * r)
    return u


@njit(cache=True)
def fcs_step(code: int, cparams: np.ndarray, cstate: np.ndarray, t: float, dt: float,
             meas: np.ndarray, ref: np.ndarray, cmd: np.ndarray) -> None:
    """One flight-computer update: writes the nozzle commands ``cmd`` (3, rad).

    :data:`FCS_FILTERED` wraps a law: ``cparams = [law code, n_p, n_s, the law's n_p
    parameters, the filter table]``, ``cstate = [the law's n_s states, the filter's
    states]``; the law runs, then :func:`bending_filter_step` on its commands.

    Parameters
    ----------
    code : int
        Control code (:data:`FCS_HOLD`, :data:`FCS_PID`, :data:`FCS_UIR`,
        :data:`FCS_FILTERED`).
    cparams : numpy.ndarray
        Law parameters (module docstring), or the filtered layout above.
    cstate : numpy.ndarray
        Law state (and filter states), updated in place.
    t : float
        Time since liftoff, s.
    dt : float
        Flight-computer period, s.
    meas : numpy.ndarray
        Measurement, shape (6,): Euler angles, rad, and body rates, rad/s.
    ref : numpy.ndarray
        Reference, shape (6,): Euler angles, rad, and their rates, rad/s.
    cmd : numpy.ndarray
        Nozzle commands ``(xi_cmd, zeta_cmd, zeta_diff)``, shape (3,), rad, updated in place
        (left unchanged by the hold law).
    """
    if code == FCS_FILTERED:
        inner = int(cparams[0])
        n_p = int(cparams[1])
        n_s = int(cparams[2])
        law_step(inner, cparams[3:3 + n_p], cstate[0:n_s], t, dt, meas, ref, cmd)
        bending_filter_step(cparams[3 + n_p:], cstate[n_s:], t, dt, cmd)
        return
    law_step(code, cparams, cstate, t, dt, meas, ref, cmd)


#: Values per row of a bending-filter table: the time, then per channel and section
#: ``(w_z, zeta_z, w_p, zeta_p)`` (rad/s; ``w_z = 0``: a low-pass section).
BF_SECTION = 4


@njit(cache=True)
def biquad_coefficients(wz: float, zz: float, wp: float, zp: float, dt: float) -> tuple[
        float, float, float, float, float]:
    """Tustin coefficients ``(n0, n1, n2, d1, d2)`` (``d0 = 1``) of the unit-DC-gain section
    ``(wp^2 / wz^2) (s^2 + 2 zz wz s + wz^2) / (s^2 + 2 zp wp s + wp^2)`` (a notch for
    ``wz = wp``), or of the low-pass ``wp^2 / (s^2 + 2 zp wp s + wp^2)`` for ``wz = 0``,
    prewarped at ``wp`` (exact there) for the period ``dt`` (s).

    Parameters
    ----------
    wz : float
        Zero frequency, rad/s (0: low-pass section).
    zz : float
        Zero damping ratio.
    wp : float
        Pole frequency, rad/s (> 0).
    zp : float
        Pole damping ratio.
    dt : float
        Sample period, s.

    Returns
    -------
    n0, n1, n2, d1, d2 : float
        Numerator and denominator coefficients of the discrete section, ``d0 = 1``.
    """
    c = wp / math.tan(0.5 * wp * dt)
    if wz > 0.0:
        k = wp * wp / (wz * wz)
        a2, a1, a0 = k, k * 2.0 * zz * wz, wp * wp
    else:
        a2, a1, a0 = 0.0, 0.0, wp * wp
    b1, b0 = 2.0 * zp * wp, wp * wp
    c2 = c * c
    d0 = c2 + b1 * c + b0
    return ((a2 * c2 + a1 * c + a0) / d0, (2.0 * a0 - 2.0 * a2 * c2) / d0, (a2 * c2 - a1 * c + a0) / d0,
            (2.0 * b0 - 2.0 * c2) / d0, (c2 - b1 * c + b0) / d0)


@njit(cache=True)
def bending_filter_step(fp: np.ndarray, fs: np.ndarray, t: float, dt: float, cmd: np.ndarray) -> None:
    """Filter the three commands ``cmd`` (rad) in place with the scheduled bending filters.

    ``fp = [n_rows, n_sect, rows...]``: each row the time (s) and, per channel (x, y, z)
    and section, ``(w_z, zeta_z, w_p, zeta_p)`` (:func:`biquad_coefficients`), the values
    linear in time between rows (end rows held); ``fs`` the two states per channel and
    section (direct form II transposed).

    Parameters
    ----------
    fp : numpy.ndarray
        Filter table ``[n_rows, n_sect, rows...]``, each row ``1 + 3 n_sect`` x
        :data:`BF_SECTION` values; a section with ``w_p <= 0`` is skipped.
    fs : numpy.ndarray
        Filter states, shape (``6 n_sect``,), updated in place.
    t : float
        Time since liftoff, s (selects the row).
    dt : float
        Flight-computer period, s.
    cmd : numpy.ndarray
        Commands, shape (3,), rad, filtered in place.
    """
    n_rows = int(fp[0])
    n_sect = int(fp[1])
    width = 1 + 3 * n_sect * BF_SECTION
    j = 0
    w = 0.0
    if n_rows > 1:
        if t >= fp[2 + (n_rows - 1) * width]:
            j = n_rows - 2
            w = 1.0
        elif t > fp[2]:
            while j < n_rows - 2 and fp[2 + (j + 1) * width] <= t:
                j += 1
            t0 = fp[2 + j * width]
            t1 = fp[2 + (j + 1) * width]
            w = (t - t0) / (t1 - t0)
    b0 = 2 + j * width + 1
    b1 = b0 + width if n_rows > 1 else b0
    for ch in range(3):
        u = cmd[ch]
        for k in range(n_sect):
            o = (ch * n_sect + k) * BF_SECTION
            wz = (1.0 - w) * fp[b0 + o] + w * fp[b1 + o]
            zz = (1.0 - w) * fp[b0 + o + 1] + w * fp[b1 + o + 1]
            wp = (1.0 - w) * fp[b0 + o + 2] + w * fp[b1 + o + 2]
            zp = (1.0 - w) * fp[b0 + o + 3] + w * fp[b1 + o + 3]
            if wp <= 0.0:
                continue  # an empty section
            n0, n1, n2, d1, d2 = biquad_coefficients(wz, zz, wp, zp, dt)
            i = 2 * (ch * n_sect + k)
            y = n0 * u + fs[i]
            fs[i] = n1 * u - d1 * y + fs[i + 1]
            fs[i + 1] = n2 * u - d2 * y
            u = y
        cmd[ch] = u


@njit(cache=True)
def law_step(code: int, cparams: np.ndarray, cstate: np.ndarray, t: float, dt: float,
             meas: np.ndarray, ref: np.ndarray, cmd: np.ndarray) -> None:
    """One update of the compiled law ``code`` (:data:`FCS_PID`, :data:`FCS_UIR`; hold
    otherwise): writes the nozzle commands ``cmd`` (3, rad).

    The loop outputs go to ``cmd`` with the signs :data:`CMD_SIGN`.

    Parameters
    ----------
    code : int
        Law code (:data:`FCS_PID` or :data:`FCS_UIR`; any other code holds ``cmd``).
    cparams : numpy.ndarray
        Law parameters ``[n, u_max, t_0 .. t_{n-1}, g[loop][param][n]]``.
    cstate : numpy.ndarray
        Law state (PID: 7 values, UIR: 3), updated in place.
    t, dt
        As in :func:`fcs_step`.
    meas, ref
        As in :func:`fcs_step`.
    cmd : numpy.ndarray
        Nozzle commands, shape (3,), rad, written in place.
    """
    if code == FCS_HOLD:
        return
    err = np.empty(6)
    attitude_error_body(meas, ref, err)
    u_max = cparams[1]
    for loop in range(3):
        g0 = schedule_value(cparams, loop, 0, t)
        g1 = schedule_value(cparams, loop, 1, t)
        g2 = schedule_value(cparams, loop, 2, t)
        g3 = schedule_value(cparams, loop, 3, t)
        if code == FCS_PID:
            u = pid_update(g0, g1, g2, g3, u_max, dt, err[loop], err[3 + loop], cstate, loop)
        elif code == FCS_UIR:
            u = uir_update(g0, g1, g2, g3, dt, err[loop], err[3 + loop], cstate, loop)
        else:  # no compiled law of that code: hold (a Python law flies through the hook path)
            return
        sgn = 1.0 if loop == 0 else -1.0
        cmd[loop] = sgn * u
    if code == FCS_PID:
        cstate[6] = 1.0


@njit(cache=True)
def _smooth(tau: float) -> tuple[float, float]:
    """Cosine blend 0 -> 1 on tau in [0, 1] and its derivative d/dtau."""
    if tau <= 0.0:
        return 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0
    return 0.5 * (1.0 - math.cos(math.pi * tau)), 0.5 * math.pi * math.sin(math.pi * tau)


@njit(cache=True)
def crossrange_omega(gparams: np.ndarray, t: float) -> float:
    """Cross-range steering frequency (rad/s) of a code-1 ``gparams`` at time ``t``.

    The schedule ``[GT_XR_N:GT_PATH]`` when it has rows (linear in time, end values held),
    otherwise the constant ``gparams[GT_XR_OMEGA_RAD_S]``.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters (:func:`guidance_ref`).
    t : float
        Time since liftoff, s.

    Returns
    -------
    float
        Steering frequency, rad/s (0: cross-range steering off).
    """
    if gparams.shape[0] >= GT_PREFIX:
        n = int(gparams[GT_XR_N])
        if n >= 1:
            # one row: interval gives (0, 0), so that row's value
            j, f = interval(gparams, GT_XR_T, n, t)
            w0 = gparams[GT_XR_W + j]
            return w0 + f * (gparams[GT_XR_W + j + 1] - w0)  # exact where the rows are equal
    return gparams[GT_XR_OMEGA_RAD_S]


@njit(cache=True)
def _table_lookup(g: np.ndarray, at: int, t: float) -> float:
    """Linear interpolation in a table stored in ``g`` from index ``at``: [n, t[n], y[n]]."""
    n = int(g[at])
    y0 = at + 1 + n
    j, f = interval(g, at + 1, n, t)
    return g[y0 + j] * (1.0 - f) + g[y0 + j + 1] * f


# ------------------------------------------------------------------ terminal guidance
#: Length of the terminal-guidance block appended after the path table (code 1).
TERM_LEN = 23
#: Offsets inside the terminal block (``T0 = GT_PATH_N + 1 + 2 n`` after the path table of n rows).
T_GAIN, T_ALT, T_FPA, T_MS, T_MP0, T_RE, T_RAMP, T_FREEZE, T_MAXC, T_NSTEP, T_QS, T_TB, T_FILT, T_QL = range(14)
#: State kept by the loop: start time, freeze time (nan until), frozen a, b, the filtered
#: thrust estimate (N), its sample count and the time of its last update; then telemetry:
#: the last uncorrected predicted burnout errors (m, rad, after the calibration).
T_TS, T_TF, T_AF, T_BF, T_FF, T_FN, T_FT, T_EH, T_EG = range(14, 23)
#: After the fixed block: the calibration table ``[m, t[m], e_alt[m], e_fpa[m]]`` (the
#: nominal flight's own predicted errors; m = 0: none).


@njit(cache=True)
def terminal_offset(gparams: np.ndarray) -> int:
    """Index of the terminal-guidance block in a code-1 ``gparams``, or -1 if absent/off.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters (:func:`guidance_ref`).

    Returns
    -------
    int
        Index ``T0`` of the block (after the path table), or -1 when ``gparams`` is too
        short or the block's gain is not positive.
    """
    if gparams.shape[0] < GT_PATH_N + 1:
        return -1
    n = int(gparams[GT_PATH_N])
    t0 = GT_PATH_N + 1 + 2 * n
    if gparams.shape[0] < t0 + TERM_LEN or not gparams[t0 + T_GAIN] > 0.0:
        return -1
    return t0


@njit(cache=True)
def nominal_pitch(gparams: np.ndarray, t0: int, tt: float) -> tuple[float, float]:
    """Pitch of the targeted nominal flight at time ``tt`` and its slope (rad, rad/s).

    On the nominal flight the body follows the recorded inertial path angle plus the
    exo-atmospheric bias, ``P(t) = gamma_nom(t) + bias c((t - t_bias0)/t_bias)`` with
    ``t_bias0`` the *nominal* flight's bias start (terminal block), so that ``P`` is a
    function of time alone. The slope is the table's (piecewise constant) plus the bias
    ramp's.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters with the path table and the terminal block.
    t0 : int
        Index of the terminal block (:func:`terminal_offset`).
    tt : float
        Time since liftoff, s.

    Returns
    -------
    pitch : float
        Nominal pitch from the vertical, rad.
    rate : float
        Its time derivative, rad/s.
    """
    n = int(gparams[GT_PATH_N])
    p = _table_lookup(gparams, GT_PATH_N, tt)
    t1 = GT_PATH_N + 1
    j, f = interval(gparams, t1, n, tt)
    dp = 0.0
    if n >= 2 and tt > gparams[t1] and tt < gparams[t1 + n - 1]:
        dp = (gparams[t1 + n + j + 1] - gparams[t1 + n + j]) / (gparams[t1 + j + 1] - gparams[t1 + j])
    c, dc = _smooth((tt - gparams[t0 + T_TB]) / gparams[GT_BIAS_RAMP_S])
    p += gparams[GT_BIAS_RAD] * c
    dp += gparams[GT_BIAS_RAD] * dc / gparams[GT_BIAS_RAMP_S]
    return p, dp


@njit(cache=True)
def terminal_time_to_go(gparams: np.ndarray, t0: int, t: float, aux: np.ndarray) -> tuple[float, float, float]:
    """Time to go to propellant depletion (s), the mass time constant ``m / mdot`` (s)
    and the estimated mass (kg).

    From the propellant gauge only (``aux`` fuel + oxidizer mass) and the loaded
    propellant ``m_p0`` known on the pad: the flow is ``(m_p0 - m_p)/t`` (constant-flow
    engine), so ``t_go = m_p / mdot``; the mass is ``m = m_s + m_p`` with the nominal
    structural (burnout) mass ``m_s`` and ``tau = m / mdot``. nan when the flow cannot be
    estimated.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters with the terminal block.
    t0 : int
        Index of the terminal block (:func:`terminal_offset`).
    t : float
        Time since liftoff, s.
    aux : numpy.ndarray
        Derived quantities of :func:`launchctl.core.model.eom` (the fuel and oxidizer
        masses are read), shape (N_AUX,).

    Returns
    -------
    t_go : float
        Time to propellant depletion, s.
    tau : float
        Mass time constant ``m / mdot``, s.
    m : float
        Estimated vehicle mass, kg.
    """
    mp = aux[A_FUEL_MASS_KG] + aux[A_OXIDIZER_MASS_KG]
    burned = gparams[t0 + T_MP0] - mp
    if t <= 0.0 or burned <= 0.0:
        return math.nan, math.nan, math.nan
    mdot = burned / t
    m = gparams[t0 + T_MS] + mp
    return mp / mdot, m / mdot, m


@njit(cache=True)
def terminal_predict(gparams: np.ndarray, t0: int, t: float, x: np.ndarray, aux: np.ndarray,
                     tgo: float, tau: float, a0: float, a: float, b: float, out: np.ndarray) -> None:
    """Predicted burnout state of the corrected nominal pitch program and its sensitivities.

    Point mass in the vertical Y-Z plane (flat earth, as the simulator), gravity
    ``g(z) = g_now ((R + z_now)/(R + z))^2`` (``g_now`` = ``aux`` gravity), no aerodynamic
    force (thin air), thrust acceleration ``a_T(s) = a0 tau / (tau - s)`` from the present
    thrust acceleration ``a0`` (the filtered accelerometer estimate) and the mass time
    constant ``tau``, thrust along the pitch ``chi(s) = P(t + s) + a + b s`` (s the time
    from now), up to ``t_go``. Fixed-step RK4 with ``n`` steps (smooth in the state).
    ``out = [z, v_y, v_z, dz/da, dv_y/da, dv_z/da, dz/db, dv_y/db, dv_z/db]`` at burnout.

    Parameters
    ----------
    gparams, t0, t
        As in :func:`terminal_time_to_go`.
    x : numpy.ndarray
        State (altitude ``x[2]``, m, and earth velocity ``x[4:6]``, m/s, are read).
    aux : numpy.ndarray
        Derived quantities of :func:`launchctl.core.model.eom` (gravity is read).
    tgo : float
        Time to go to burnout, s.
    tau : float
        Mass time constant, s.
    a0 : float
        Present thrust acceleration, m/s^2.
    a : float
        Constant pitch correction, rad.
    b : float
        Pitch-rate correction, rad/s.
    out : numpy.ndarray
        Output, shape (9,), written in place (m, m/s and their derivatives by a, b).
    """
    n = int(gparams[t0 + T_NSTEP])
    re = gparams[t0 + T_RE]
    g0 = aux[A_GRAVITY_MPS2] * (re + x[2]) ** 2
    h = tgo / n
    s = np.empty(9)
    k = np.empty((4, 9))
    s[0] = x[2]
    s[1] = x[4]
    s[2] = x[5]
    for i in range(3, 9):
        s[i] = 0.0
    y = np.empty(9)
    for i in range(n):
        si = i * h
        for st in range(4):
            if st == 0:
                ss = si
                for m in range(9):
                    y[m] = s[m]
            else:
                ss = si + (h if st == 3 else 0.5 * h)
                f = h if st == 3 else 0.5 * h
                for m in range(9):
                    y[m] = s[m] + f * k[st - 1, m]
            p, _ = nominal_pitch(gparams, t0, t + ss)
            chi = p + a + b * ss
            at = a0 * tau / (tau - ss)
            sc = math.sin(chi)
            cc = math.cos(chi)
            rz = re + y[0]
            g = g0 / (rz * rz)
            dg = -2.0 * g / rz
            k[st, 0] = y[2]
            k[st, 1] = at * sc
            k[st, 2] = at * cc - g
            k[st, 3] = y[5]
            k[st, 4] = at * cc
            k[st, 5] = -at * sc - dg * y[3]
            k[st, 6] = y[8]
            k[st, 7] = at * cc * ss
            k[st, 8] = -at * sc * ss - dg * y[6]
        for m in range(9):
            s[m] += h / 6.0 * (k[0, m] + 2.0 * k[1, m] + 2.0 * k[2, m] + k[3, m])
    for m in range(9):
        out[m] = s[m]


@njit(cache=True)
def terminal_solve(gparams: np.ndarray, t0: int, t: float, x: np.ndarray, aux: np.ndarray,
                   tgo: float, tau: float, a0: float, diag: np.ndarray) -> tuple[float, float]:
    """The correction (a, b) of the nominal pitch program that zeroes the predicted
    burnout altitude and flight-path angle errors: two Newton steps from (0, 0) (a fixed
    iteration count, so the result is a smooth, memoryless function of the state).
    ``diag = [e_alt_m, e_fpa_rad]`` of the uncorrected (a = b = 0) prediction.

    The errors are taken relative to the calibration table (the same predictor's errors
    along the targeted nominal flight, a function of time): on the nominal vehicle the
    predictor's model errors (drag, lift, the thrust's pressure term) cancel and the
    term has nothing to correct.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters with the terminal block and its calibration table.
    t0, t
        As in :func:`terminal_time_to_go`.
    x : numpy.ndarray
        State vector.
    aux : numpy.ndarray
        Derived quantities of :func:`launchctl.core.model.eom`.
    tgo, tau, a0
        As in :func:`terminal_predict`.
    diag : numpy.ndarray
        Output, shape (2,), written in place: ``[e_alt_m, e_fpa_rad]``.

    Returns
    -------
    a : float
        Constant pitch correction, rad.
    b : float
        Pitch-rate correction, rad/s.
        Both are 0 when the Jacobian is singular or not finite.
    """
    cal_h = 0.0
    cal_g = 0.0
    c0 = t0 + TERM_LEN
    if gparams.shape[0] > c0 and gparams[c0] >= 2.0:
        mc = int(gparams[c0])
        j, f = interval(gparams, c0 + 1, mc, t)
        cal_h = gparams[c0 + 1 + mc + j] * (1.0 - f) + gparams[c0 + 1 + mc + j + 1] * f
        cal_g = gparams[c0 + 1 + 2 * mc + j] * (1.0 - f) + gparams[c0 + 1 + 2 * mc + j + 1] * f
    out = np.empty(9)
    a = 0.0
    b = 0.0
    for it in range(2):
        terminal_predict(gparams, t0, t, x, aux, tgo, tau, a0, a, b, out)
        z, vy, vz = out[0], out[1], out[2]
        v2 = vy * vy + vz * vz
        e0 = z - gparams[t0 + T_ALT] - cal_h
        e1 = math.atan2(vz, vy) - gparams[t0 + T_FPA] - cal_g
        if it == 0:
            diag[0] = e0
            diag[1] = e1
        j00 = out[3]
        j01 = out[6]
        j10 = (vy * out[5] - vz * out[4]) / v2
        j11 = (vy * out[8] - vz * out[7]) / v2
        det = j00 * j11 - j01 * j10
        if det == 0.0 or not math.isfinite(det):
            return 0.0, 0.0
        a -= (j11 * e0 - j01 * e1) / det
        b -= (-j10 * e0 + j00 * e1) / det
    return a, b


@njit(cache=True)
def terminal_term(gparams: np.ndarray, t0: int, t: float, x: np.ndarray, aux: np.ndarray,
                  pitch: float, rate: float) -> tuple[float, float]:
    """Blend the closed-loop terminal law into the exo-atmospheric pitch (rad, rad/s).

    ``pitch_T = P(t) + A``, ``rate_T = dP/dt + B`` with ``(A, B)`` the smoothly limited
    correction (``A = L tanh(a / L)``, ``L = max_correction / sqrt(1 + (q / q_L)^2)``: less
    authority in denser air, none of that reduction when ``q_L = 0``; B its derivative times b),
    blended in from the terminal start ``t_s`` (stored) with ``w = gain c((t - t_s)/ramp)``.
    Once ``t_go <= freeze`` the last solution is frozen (stored in ``gparams``) and flown
    open loop: ``a + b (t - t_freeze)``.

    The thrust is estimated as ``F = f_axial m`` (accelerometer axial specific force times
    the gauge mass) through a fading-memory average from the terminal start (gain
    ``max(1/k, dt/t_filter)``, stored in ``gparams``): the engine's thrust fluctuation
    (0.5 % per sample) would otherwise move the predicted burnout by hundreds of metres
    from one tick to the next.

    Parameters
    ----------
    gparams : numpy.ndarray
        Code-1 guidance parameters with the terminal block; its state values (filtered
        thrust, freeze, telemetry) are updated in place.
    t0, t, x
        As in :func:`terminal_solve`.
    aux : numpy.ndarray
        Derived quantities of :func:`launchctl.core.model.eom` (masses, axial specific
        force, dynamic pressure, gravity are read).
    pitch : float
        Pitch of the open-loop program, rad from the vertical.
    rate : float
        Its rate, rad/s.

    Returns
    -------
    pitch : float
        Blended pitch, rad (the input unchanged when ``t_go`` cannot be estimated).
    rate : float
        Blended pitch rate, rad/s.
    """
    tgo, tau, m = terminal_time_to_go(gparams, t0, t, aux)
    if not math.isfinite(tgo):
        return pitch, rate
    f_meas = aux[A_SPECIFIC_FORCE_Z_B] * m
    k = gparams[t0 + T_FN]
    if k <= 0.0:
        gparams[t0 + T_FF] = f_meas
    else:
        gk = (t - gparams[t0 + T_FT]) / gparams[t0 + T_FILT]
        if gk < 1.0 / (k + 1.0):
            gk = 1.0 / (k + 1.0)
        if gk > 1.0:
            gk = 1.0
        gparams[t0 + T_FF] += gk * (f_meas - gparams[t0 + T_FF])
    gparams[t0 + T_FN] = k + 1.0
    gparams[t0 + T_FT] = t
    a0 = gparams[t0 + T_FF] / m
    tf = gparams[t0 + T_TF]
    if math.isnan(tf):
        if tgo > 0.0:
            diag = np.empty(2)
            a, b = terminal_solve(gparams, t0, t, x, aux, tgo, tau, a0, diag)
            gparams[t0 + T_EH] = diag[0]
            gparams[t0 + T_EG] = diag[1]
        else:
            a, b = 0.0, 0.0
        if tgo <= gparams[t0 + T_FREEZE]:
            gparams[t0 + T_TF] = t
            gparams[t0 + T_AF] = a
            gparams[t0 + T_BF] = b
    else:
        a = gparams[t0 + T_AF] + gparams[t0 + T_BF] * (t - tf)
        b = gparams[t0 + T_BF]
    lim = gparams[t0 + T_MAXC]
    if gparams[t0 + T_QL] > 0.0:
        # less authority in denser air: L / sqrt(1 + (q / q_L)^2)
        r_q = aux[A_DYNAMIC_PRESSURE_PA] / gparams[t0 + T_QL]
        lim = lim / math.sqrt(1.0 + r_q * r_q)
    th = math.tanh(a / lim)
    ca = lim * th
    cb = (1.0 - th * th) * b
    p, dp = nominal_pitch(gparams, t0, t)
    p_t = p + ca
    r_t = dp + cb
    w, dw = _smooth((t - gparams[t0 + T_TS]) / gparams[t0 + T_RAMP])
    kg = gparams[t0 + T_GAIN]
    w *= kg
    dw *= kg / gparams[t0 + T_RAMP]
    return (1.0 - w) * pitch + w * p_t, (1.0 - w) * rate + w * r_t + dw * (p_t - pitch)


@njit(cache=True, inline="always")
def _turn_pitch(gparams: np.ndarray, t: float, x: np.ndarray, aux: np.ndarray, kick: float,
                t_end: float, t_bl: float, pitch: float, rate: float) -> tuple[float, float]:
    """Code-1 pitch from the vertical and its rate after the pitch-over (``t > t_end``): the
    blend onto the (load-relieved, path-corrected) velocity direction, the exo-atmospheric
    bias and the terminal term of :func:`guidance_ref`; ``(pitch, rate)`` unchanged while
    the speed in the Y-Z plane is below 1 m/s. Advances the bias and terminal state."""
    q_exo, bias, t_bias = gparams[GT_Q_EXO_PA], gparams[GT_BIAS_RAD], gparams[GT_BIAS_RAMP_S]
    # air-relative velocity direction in the Y-Z plane, and its rate
    # inertial velocity direction (the gravity turn), plus the load-relief fraction
    # k_lr of the air-relative direction's offset from it (k_lr = 1: alpha -> 0)
    vy = x[4]
    vz = x[5]
    v2 = vy * vy + vz * vz
    k_lr = gparams[GT_PITCH_LOAD_RELIEF] if gparams.shape[0] > GT_PITCH_LOAD_RELIEF else 0.0
    if v2 > 1.0:
        gam = math.atan2(vy, vz)
        vay_, vaz_ = x[4] - aux[A_WIND_Y_E], x[5] - aux[A_WIND_Z_E]
        if vay_ * vay_ + vaz_ * vaz_ > 1.0:
            d_air = math.atan2(vay_, vaz_) - gam
            d_air = (d_air + math.pi) % (2.0 * math.pi) - math.pi
            gam = gam + k_lr * d_air
        # d(gamma)/dt from the acceleration: a_E = C_EB f_B + g
        q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
        fbx, fby, fbz = aux[A_SPECIFIC_FORCE_X_B], aux[A_SPECIFIC_FORCE_Y_B], aux[A_SPECIFIC_FORCE_Z_B]
        ay = (2.0 * (q1 * q2 + q0 * q3) * fbx + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * fby
              + 2.0 * (q2 * q3 - q0 * q1) * fbz)
        az = (2.0 * (q1 * q3 - q0 * q2) * fbx + 2.0 * (q2 * q3 + q0 * q1) * fby
              + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * fbz) - aux[A_GRAVITY_MPS2]
        dgam = (vz * ay - vy * az) / v2
        # path feedback: steer the inertial path angle onto the nominal one
        if gparams.shape[0] >= GT_PATH_N + 1 and gparams[GT_PATH] > 0.0:
            g_nom = _table_lookup(gparams, GT_PATH_N, t)
            g_in = math.atan2(vy, vz)
            gam = gam + gparams[GT_PATH] * (g_nom - g_in)
        b, db = _smooth((t - t_end) / t_bl)
        pitch = (1.0 - b) * kick + b * gam
        rate = b * dgam + db / t_bl * (gam - kick)
        # exo-atmospheric pitch bias
        if math.isnan(gparams[GT_S_BIAS_START_S]) and aux[A_DYNAMIC_PRESSURE_PA] < q_exo and t > t_end + t_bl \
                and vz > 0.0 and gparams[GT_S_QBAR_MAX_PA] > q_exo:
            gparams[GT_S_BIAS_START_S] = t
        if aux[A_DYNAMIC_PRESSURE_PA] > gparams[GT_S_QBAR_MAX_PA]:
            gparams[GT_S_QBAR_MAX_PA] = aux[A_DYNAMIC_PRESSURE_PA]
        if not math.isnan(gparams[GT_S_BIAS_START_S]):
            c, dc = _smooth((t - gparams[GT_S_BIAS_START_S]) / t_bias)
            pitch += bias * c
            rate += bias * dc / t_bias
        # closed-loop terminal guidance (optional block after the path table), from
        # the dynamic pressure falling below its start value after max q on
        t0 = terminal_offset(gparams)
        if t0 >= 0:
            if (math.isnan(gparams[t0 + T_TS]) and aux[A_DYNAMIC_PRESSURE_PA] < gparams[t0 + T_QS] and t > t_end + t_bl
                    and vz > 0.0 and gparams[GT_S_QBAR_MAX_PA] > gparams[t0 + T_QS]):
                gparams[t0 + T_TS] = t
            if not math.isnan(gparams[t0 + T_TS]):
                pitch, rate = terminal_term(gparams, t0, t, x, aux, pitch, rate)
    return pitch, rate


@njit(cache=True, inline="always")
def _crossrange_tilt(gparams: np.ndarray, t: float, x: np.ndarray, aux: np.ndarray, w_xr: float) -> float:
    """Code-1 cross-range steering tilt (rad) of :func:`guidance_ref` at the steering
    frequency ``w_xr`` (rad/s), limited to ``gparams[GT_XR_TILT_LIMIT_RAD]``; advances the cross-range integral."""
    lim = gparams[GT_XR_TILT_LIMIT_RAD]
    # PD on the cross-range position and velocity, plus (k_i > 0) a tilt proportional
    # to the integral of the position: a type-2 loop that holds X at zero against a
    # constant tilt error (the attitude sensor's misalignment) whatever the thrust
    # acceleration (the integral holds the tilt, not an acceleration); the integral
    # stops while the tilt is limited
    k_i = gparams[GT_XI_GAIN] if gparams.shape[0] >= GT_PREFIX else 0.0
    xi = gparams[GT_XI] if k_i > 0.0 else 0.0
    acc = -(2.0 * w_xr * x[3] + w_xr * w_xr * x[0])
    d = acc / aux[A_SPECIFIC_FORCE_Z_B] - k_i * xi
    limited = False
    if d > lim:
        d = lim
        limited = True
    elif d < -lim:
        d = -lim
        limited = True
    if k_i > 0.0:
        t_last = gparams[GT_XI_T]
        if not limited and not math.isnan(t_last) and t > t_last:
            gparams[GT_XI] = xi + x[0] * (t - t_last)
        gparams[GT_XI_T] = t
    return d


@njit(cache=True, inline="always")
def _add_reference_step(gparams: np.ndarray, at: int, t: float, ref: np.ndarray) -> None:
    """Add the optional reference step ``gparams[at:at + 4]`` = ``[t_step, psi, theta, phi]``
    (rad) to the reference angles from ``t_step`` on (nothing when ``gparams`` ends before)."""
    if gparams.shape[0] >= at + 4 and t >= gparams[at]:
        ref[0] += gparams[at + 1]
        ref[1] += gparams[at + 2]
        ref[2] += gparams[at + 3]


@njit(cache=True, inline="always")
def _gravity_turn_ref(gparams: np.ndarray, t: float, x: np.ndarray, aux: np.ndarray, ref: np.ndarray) -> None:
    """The code-1 reference of :func:`guidance_ref` (the gravity turn) into ``ref``."""
    t_kick, kick, t_po, t_bl = gparams[GT_T_KICK_S], gparams[GT_KICK_RAD], gparams[GT_PITCHOVER_S], gparams[GT_BLEND_S]
    w, dw = _smooth((t - t_kick) / t_po)
    pitch = kick * w
    rate = kick * dw / t_po
    t_end = t_kick + t_po
    if t > t_end:
        pitch, rate = _turn_pitch(gparams, t, x, aux, kick, t_end, t_bl, pitch, rate)
    ref[2] = -pitch
    ref[5] = -rate
    # out of the Y-Z plane: after the pitch-over, follow the air-relative velocity's
    # out-of-plane angle; from liftoff, steer the cross-range position and velocity
    # back to zero (navigation is assumed exact for the guidance)
    vx = x[3] - aux[A_WIND_X_E]
    vyz = math.sqrt((x[4] - aux[A_WIND_Y_E]) ** 2 + (x[5] - aux[A_WIND_Z_E]) ** 2)
    out = 0.0
    if t > t_end and vyz > 1.0 and gparams.shape[0] >= 16:
        b, _ = _smooth((t - t_end) / t_bl)
        vyz_in = math.sqrt(x[4] ** 2 + x[5] ** 2)
        out = b * (math.atan2(x[3], vyz_in)
                   + gparams[GT_XR_LOAD_RELIEF] * (math.atan2(vx, vyz) - math.atan2(x[3], vyz_in)))
    w_xr = crossrange_omega(gparams, t)
    if w_xr > 0.0 and aux[A_SPECIFIC_FORCE_Z_B] > 1.0:
        out += _crossrange_tilt(gparams, t, x, aux, w_xr)
    s_th = math.sin(out) / math.cos(pitch)
    if s_th > 1.0:
        s_th = 1.0
    elif s_th < -1.0:
        s_th = -1.0
    ref[1] = math.asin(s_th)
    # an optional reference step (psi, theta, phi) from gparams[GT_STEP_T_S] on
    _add_reference_step(gparams, GT_STEP_T_S, t, ref)


@njit(cache=True, inline="always")
def _table_ref(gparams: np.ndarray, t: float, ref: np.ndarray) -> None:
    """The code-2 reference of :func:`guidance_ref` (a table linear in time) into ``ref``."""
    n = int(gparams[GTAB_N])
    j, f = interval(gparams, GTAB_T, n, t)
    dtj = gparams[GTAB_T + j + 1] - gparams[GTAB_T + j]
    inside = t > gparams[GTAB_T] and t < gparams[GTAB_T + n - 1]
    for a in range(3):
        base = GTAB_T + n * (a + 1)  # the psi, theta, phi columns after the times
        ref[a] = gparams[base + j] * (1.0 - f) + gparams[base + j + 1] * f
        ref[3 + a] = (gparams[base + j + 1] - gparams[base + j]) / dtj if inside else 0.0
    # an optional reference step (psi, theta, phi) appended after the table
    _add_reference_step(gparams, GTAB_T + 4 * n, t, ref)


@njit(cache=True)
def guidance_ref(code: int, gparams: np.ndarray, t: float, x: np.ndarray, aux: np.ndarray,
                 u: np.ndarray, ref: np.ndarray) -> None:
    """Attitude reference ``ref`` = (psi, theta, phi, dpsi, dtheta, dphi), rad and rad/s.

    Code 0: vertical, no roll. Code 1: gravity turn in the Y-Z plane with parameters
    ``gparams = [t_kick, kick, t_pitchover, t_blend, q_exo, bias, t_bias, (state), (state),
    w_xr, lim_xr, t_step, step_psi, step_theta, step_phi, k_lr_out, k_lr_pitch, k_i, (state),
    (state), n_xr, t_xr[8], w_xr[8]]`` (s, rad, s, s, Pa, rad, s, -, -, rad/s, rad, s, rad, rad, rad, -, -,
    rad/(m s), m s, s, -, s, rad/s; :data:`GT_PREFIX` values: with ``n_xr`` > 0 the cross-range
    frequency follows the schedule instead of ``w_xr``, :func:`crossrange_omega`) then ``[k_path, n, t[n], gamma[n]]``
    (the nominal inertial path angle from the vertical versus time, rad): vertical rise until ``t_kick``; cosine pitch-over to ``kick`` in
    ``t_pitchover``; then a cosine blend over ``t_blend`` onto the air-relative velocity
    direction (alpha -> 0, a gravity turn), corrected by ``k_path`` times the error of the
    inertial path angle against the nominal table (so that a disturbed turn comes back
    onto the targeted path); once the dynamic pressure has fallen below
    ``q_exo`` after its maximum (above the sensible atmosphere) a pitch bias ``bias``
    (positive: flatter) is ramped in over ``t_bias``. The pitch angle from the vertical
    toward +Y is ``-phi`` (psi = 0). Out of the plane, theta follows the fraction
    ``k_lr`` (partial load relief) of the air-relative velocity's out-of-plane angle
    plus a cross-range correction that steers X and V_X
    to zero (critically damped at ``w_xr``, tilt limited to ``lim_xr``). From ``t_step`` on,
    the step is added to the reference angles (for step-response tests). Code 2: a table
    ``[n, t_0..t_{n-1}, psi[n], theta[n], phi[n] (, t_step, step_psi, step_theta, step_phi)]``,
    linear in time, rates by the slope, with an optional reference step.
    ``gparams[GT_S_BIAS_START_S]`` (code 1) carries the bias start time, set by the loop (nan until then).

    Optional closed-loop terminal guidance (code 1): a block of :data:`TERM_LEN` values
    after the path table (the table is then always present, ``k_path`` possibly 0), then
    its calibration table; see :func:`terminal_term` and docs/guidance_and_control.md,
    Sec. 2b. From the dynamic pressure falling below its start value after max q, the
    pitch is blended toward the targeted nominal pitch plus a predictor-corrector
    correction that nulls the predicted burnout altitude and flight-path-angle errors.
    Programs without the block fly exactly as before.

    Parameters
    ----------
    code : int
        Guidance code (:data:`GUID_ZERO`, :data:`GUID_GRAVITY_TURN`, :data:`GUID_TABLE`).
    gparams : numpy.ndarray
        Guidance parameters as above; code 1's state values are advanced in place.
    t : float
        Time since liftoff, s.
    x : numpy.ndarray
        State vector (position, earth velocity and attitude are read).
    aux : numpy.ndarray
        Derived quantities of :func:`launchctl.core.model.eom` at ``(t, x)`` (wind,
        dynamic pressure, specific force, gravity, masses).
    u : numpy.ndarray
        Input vector, shape (9,); not read by the present codes.
    ref : numpy.ndarray
        Output, shape (6,), written in place.
    """
    for i in range(6):
        ref[i] = 0.0
    if code == GUID_GRAVITY_TURN:
        _gravity_turn_ref(gparams, t, x, aux, ref)
    elif code == GUID_TABLE:
        _table_ref(gparams, t, ref)


@njit(cache=True)
def replay_guidance(code: int, gparams: np.ndarray, t: np.ndarray, x: np.ndarray, aux: np.ndarray,
                    want_t: np.ndarray, out: np.ndarray) -> None:
    """Replay :func:`guidance_ref` over recorded ticks; ``out[k]`` = ``gparams`` before the
    first tick at or after ``want_t[k]`` (``want_t`` sorted ascending).

    ``gparams`` (the guidance's parameters and internal state) is advanced in place, as the
    flight loop advances it; ``t``, ``x``, ``aux`` are the records of a flight made at the
    flight-computer rate. Ticks after the last wanted time are not replayed; wanted times
    after the last record get the final state.

    Parameters
    ----------
    code : int
        Guidance code (see :func:`guidance_ref`).
    gparams : numpy.ndarray
        Guidance parameters and state at the first record, advanced in place.
    t : numpy.ndarray
        Recorded tick times, shape (n,), s.
    x : numpy.ndarray
        Recorded states, shape (n, n_state).
    aux : numpy.ndarray
        Recorded derived quantities, shape (n, N_AUX).
    want_t : numpy.ndarray
        Wanted times, shape (m,), s, ascending. As the loop is written, a tick within
        1e-9 s of a wanted time is replayed before that time's row is taken.
    out : numpy.ndarray
        Output, shape (m, gparams.size), written in place.
    """
    ref = np.zeros(6)
    u = np.zeros(9)
    j = 0
    nw = want_t.shape[0]
    for i in range(t.shape[0]):
        while j < nw and want_t[j] < t[i] - 1e-9:
            out[j, :] = gparams
            j += 1
        if j >= nw:
            return
        guidance_ref(code, gparams, t[i], x[i], aux[i], u, ref)
    while j < nw:
        out[j, :] = gparams
        j += 1
