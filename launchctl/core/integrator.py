"""Fixed-step RK4 integration loop with the flight-computer hook and stop events.

The whole run loop is one compiled function, :func:`run_loop`; the Python simulator
(:mod:`launchctl.flight.sim`) sets it up and wraps its outputs. For a controller written in
Python the loop is called one flight-computer period at a time (``n_steps_max`` =
one period), which keeps the noise sequence and the events identical.

Integration: classical 4th-order Runge-Kutta with the inputs (commands, held noise,
wind) constant over each step; the step is split at the burnout time so the thrust
cut-off falls on a step boundary; the quaternion is renormalised after every step.

Break-point insertion (for the nonlinear confirmation of the linear margins): the
array ``brk`` = ``[t_on, k_x, k_y, k_z, d_x, d_y, d_z]`` multiplies, from ``t_on`` (s)
on, the flight computer's output of loop x, y, z (the nozzle command of that channel)
by the loop-gain factor ``k_*`` and delays it by ``d_*`` seconds (the command applied
at time t is the one the flight computer computed at the last tick at or before
``t - d``: a delayed zero-order hold, resolved to the integration step). An empty
``brk`` leaves the loop as flown.

Loss of control: when a control law is active (``max_att_err`` finite), the run stops
with status :data:`LOST_CONTROL` as soon as the angle of the body-axis attitude error
(reference against attitude, the quantity the law acts on) exceeds ``max_att_err``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launchctl.core.fcs import FCS_HOLD, attitude_error_body, fcs_step, guidance_ref
from launchctl.core.frames import euler_from_quat, quat_multiply, quat_small
from launchctl.core.model import (
    N_AUX,
    N_TURB,
    NZ_TURB_VEL,
    P_BURN_TIME_S,
    P_TURBULENCE_SIGMA_MPS,
    eom,
    imu_flex_rotation,
    turbulence_update,
)
from launchctl.core.sensed import FI_BAD, SensedFC, fc_update

# status codes
RUNNING = 0
DONE = 1
APOGEE = 2
IMPACT = 3
NONFINITE = 4
QUAT_DRIFT = 5
TUMBLING = 6
T_MAX = 7
LOST_CONTROL = 8

# until codes
UNTIL_BURNOUT = 0
UNTIL_APOGEE = 1
UNTIL_IMPACT = 2
UNTIL_TIME = 3


@njit(cache=True)
def rk4_step(t: float, x: np.ndarray, u: np.ndarray, h: float, p: np.ndarray, breaks: np.ndarray,
             coefs: np.ndarray, noise: np.ndarray, aux: np.ndarray, xout: np.ndarray,
             work: np.ndarray, work_aux: np.ndarray) -> None:
    """One classical RK4 step of :func:`launchctl.core.model.eom`; ``aux`` gets stage-1 values.

    The inputs ``u`` and the noise row are held over the step.

    Parameters
    ----------
    t : float
        Time at the start of the step, s.
    x : numpy.ndarray
        State at ``t``, shape (n_state,) (16 or 36); not modified.
    u : numpy.ndarray
        Input vector, shape (9,) (see :mod:`launchctl.core.model`).
    h : float
        Step, s.
    p : numpy.ndarray
        Parameters from :func:`~launchctl.vehicle.packing.pack_params`.
    breaks, coefs : numpy.ndarray
        Aerodynamic splines from :func:`~launchctl.vehicle.packing.aero_spline`.
    noise : numpy.ndarray
        Held noise row, shape (N_NOISE,).
    aux : numpy.ndarray
        Output, shape (N_AUX,): the derived quantities at ``(t, x)``.
    xout : numpy.ndarray
        Output, shape (n_state,): the state at ``t + h``.
    work : numpy.ndarray
        Scratch, shape (5, n_state).
    work_aux : numpy.ndarray
        Scratch, shape (N_AUX,).
    """
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    scratch = work_aux
    eom(t, x, u, p, breaks, coefs, noise, k1, aux)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    eom(t + 0.5 * h, xt, u, p, breaks, coefs, noise, k2, scratch)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    eom(t + 0.5 * h, xt, u, p, breaks, coefs, noise, k3, scratch)
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    eom(t + h, xt, u, p, breaks, coefs, noise, k4, scratch)
    for i in range(n):
        xout[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def measurement_from_state(t: float, x: np.ndarray, p: np.ndarray, meas: np.ndarray) -> None:
    """What the flight computer senses of the true state ``x`` at time ``t`` (s): ``meas`` =
    (psi, theta, phi, p, q, r), the Euler angles of ``q_EB`` (rad) and the body rates
    (rad/s), as seen at the IMU station: with bending on, the local rotation of the bent
    structure there and its rate are added (:func:`~launchctl.core.model.imu_flex_rotation`).

    Parameters
    ----------
    t : float
        Time since liftoff, s.
    x : numpy.ndarray
        True state, shape (16,) or (36,).
    p : numpy.ndarray
        Parameters (possibly extended with the structural table).
    meas : numpy.ndarray
        Output, shape (6,), written in place.
    """
    ax, ay, rx, ry = imu_flex_rotation(t, x, p)
    if ax == 0.0 and ay == 0.0 and rx == 0.0 and ry == 0.0:
        psi, theta, phi = euler_from_quat(x[6:10])
    else:
        e = np.empty(3)
        e[0] = ax
        e[1] = ay
        e[2] = 0.0
        psi, theta, phi = euler_from_quat(quat_multiply(x[6:10], quat_small(e)))
    meas[0] = psi
    meas[1] = theta
    meas[2] = phi
    meas[3] = x[10] + rx
    meas[4] = x[11] + ry
    meas[5] = x[12]


@njit(cache=True)
def hook_view(t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray, breaks: np.ndarray, coefs: np.ndarray,
              nz: np.ndarray, xd: np.ndarray, aux: np.ndarray, guid_code: int, gparams: np.ndarray,
              meas: np.ndarray, ref: np.ndarray) -> None:
    """What a flight-computer hook sees at ``(t, x)`` with the inputs ``u`` and the noise row
    ``nz``: the measurement ``meas`` and the guidance reference ``ref`` (``xd``, ``aux``:
    scratch). The reference comes from a scratch copy of the guidance state: the tick that
    follows calls the guidance again at this same time and state, and a stateful guidance
    (the terminal guidance's thrust average) must advance once per tick, as in one run.

    Parameters
    ----------
    t, x
        As in :func:`measurement_from_state`.
    u : numpy.ndarray
        Input vector, shape (9,).
    p, breaks, coefs
        As in :func:`rk4_step`.
    nz : numpy.ndarray
        Held noise row, shape (N_NOISE,), the turbulence velocities already added.
    xd : numpy.ndarray
        Scratch for the state derivative, shape (n_state,).
    aux : numpy.ndarray
        Scratch for the derived quantities, shape (N_AUX,).
    guid_code : int
        Guidance code (:func:`~launchctl.core.fcs.guidance_ref`).
    gparams : numpy.ndarray
        Guidance parameters and state; not modified (a copy is advanced).
    meas : numpy.ndarray
        Output, shape (6,): Euler angles, rad, and body rates, rad/s, at the IMU.
    ref : numpy.ndarray
        Output, shape (6,): reference Euler angles, rad, and their rates, rad/s.
    """
    eom(t, x, u, p, breaks, coefs, nz, xd, aux)
    guidance_ref(guid_code, gparams.copy(), t, x, aux, u, ref)
    measurement_from_state(t, x, p, meas)


@njit(cache=True)
def hook_start(t: float, x: np.ndarray, step: int, dt: float, p: np.ndarray, breaks: np.ndarray,
               coefs: np.ndarray, nz: np.ndarray, noise_every: int, wind: np.ndarray, wind_every: int,
               cmd: np.ndarray, turb: np.ndarray, guid_code: int, gparams: np.ndarray,
               meas: np.ndarray, ref: np.ndarray) -> None:
    """The measurement ``meas`` and reference ``ref`` the first tick of a flight driven one
    flight-computer period at a time (a hook) sees at ``(t, x)``, global step ``step``
    (later ones come back from :func:`run_loop`): the held command ``cmd``, the wind
    sample and the noise row with the Dryden filter advanced (``turb``) to this step, then
    :func:`hook_view`.

    Parameters
    ----------
    t, x
        As in :func:`measurement_from_state`.
    step : int
        Global integration-step index of ``t``.
    dt : float
        Integration step, s.
    p, breaks, coefs
        As in :func:`rk4_step`.
    nz : numpy.ndarray
        Noise array, shape (n_rows, N_NOISE), one row held for ``noise_every`` steps.
    noise_every : int
        Integration steps per noise row.
    wind : numpy.ndarray
        Wind-input samples, shape (n_w, 3), m/s, earth frame (may be empty).
    wind_every : int
        Integration steps per wind sample.
    cmd : numpy.ndarray
        Held nozzle command, shape (3,), rad.
    turb : numpy.ndarray
        Dryden filter state (N_TURB, or empty), advanced in place to this step.
    guid_code : int
        Guidance code.
    gparams : numpy.ndarray
        Guidance parameters and state; not modified.
    meas, ref : numpy.ndarray
        Outputs, shape (6,) each, as in :func:`hook_view`.
    """
    aux = np.empty(N_AUX)
    xd = np.empty(x.shape[0])
    u = np.zeros(9)
    u[0], u[1], u[2] = cmd[0], cmd[1], cmd[2]
    if wind.shape[0] > 0:
        jw = min(step // wind_every, wind.shape[0] - 1)
        u[3], u[4], u[5] = wind[jw, 0], wind[jw, 1], wind[jw, 2]
    j = min(step // noise_every, nz.shape[0] - 1)
    turbulence_update(turb, j, nz, x, u, p, noise_every * dt)
    row = nz[j].copy()
    if turb[0] >= 0:
        row[NZ_TURB_VEL] += turb[6]
        row[NZ_TURB_VEL + 1] += turb[7]
        row[NZ_TURB_VEL + 2] += turb[8]
    hook_view(t, x, u, p, breaks, coefs, row, xd, aux, guid_code, gparams, meas, ref)


@njit(cache=True)
def run_loop(t0: float, x0: np.ndarray, step0: int, n_steps_max: int, dt: float,
             p: np.ndarray, breaks: np.ndarray, coefs: np.ndarray,
             noise: np.ndarray, noise_every: int, wind: np.ndarray, wind_every: int,
             torque_b: np.ndarray, ctrl_every: int, fcs_code: int, cparams: np.ndarray,
             cstate: np.ndarray, guid_code: int, gparams: np.ndarray, cmd: np.ndarray,
             out_every: int, out_start: int, out_t: np.ndarray, out_x: np.ndarray,
             out_aux: np.ndarray, out_cmd: np.ndarray, out_ref: np.ndarray,
             until_code: int, t_until: float, t_max: float, max_rate: float,
             events: np.ndarray, x_end: np.ndarray, meas_out: np.ndarray,
             ref_out: np.ndarray, brk: np.ndarray, hist: np.ndarray,
             max_att_err: float, turb: np.ndarray, fc: SensedFC) -> tuple[int, int, float, int]:
    """Integrate from ``(t0, x0)`` for at most ``n_steps_max`` steps.

    ``step0`` is the global step index of ``t0`` (it selects the held noise sample and
    the flight-computer and output ticks). ``events`` (4) carries, in and out:
    burnout time, apogee time, apogee altitude, impact time (nan until they happen).
    ``cmd`` (3) is the held nozzle command, updated in place by the flight computer.
    ``meas_out`` and ``ref_out`` (6 each) receive the measured attitude and rates and the
    guidance reference at the final state, as the tick of the next step evaluates them (its
    noise row, wind and Dryden filter: for a flight-computer hook).
    ``brk`` (0 or 7) is the break-point insertion of the module docstring; ``hist``
    (n, 4) is its command history (rows ``t, cmd_x, cmd_y, cmd_z``, a ring buffer
    filled at the flight-computer ticks; ``hist[0, 0]`` counts the rows written, and
    ``n - 1`` ticks must cover the largest delay). ``max_att_err`` (rad) is the
    loss-of-control limit (``inf``: none). ``turb`` (:data:`~launchctl.core.model.N_TURB`,
    or empty when the turbulence is off) is the Dryden filter state, carried in and out
    so that a run split into segments filters each noise row once; at every step its
    velocities are added to the held turbulence columns
    (:func:`~launchctl.core.model.turbulence_update`).

    ``fc`` is the compiled estimating flight computer (a :class:`launchctl.core.sensed.SensedFC`
    of its arrays; :func:`launchctl.core.sensed.no_flight_computer` when there is none, ``fi``
    empty). With one, it takes the law's place at every flight-computer tick, on the tick's
    measurement and reference, and writes ``cmd`` (a call that starts inside a period runs
    it first on ``meas_out`` and ``ref_out``). Each tick's time is the previous tick's plus
    its steps (``t0 + k dt`` restarted at every tick), as when a hook drives the loop one
    period per call, so that this one call equals that driver bit for bit
    (:func:`run_sensed`; the hook is handed, in ``meas_out`` and ``ref_out``, what the next
    tick evaluates). A non-finite command stops the call before its step, with
    ``fi[FI_BAD]`` set and ``x_end`` the state then.

    Parameters
    ----------
    t0 : float
        Start time, s.
    x0 : numpy.ndarray
        State at ``t0``, shape (16,) or (36,); not modified.
    step0 : int
        Global step index of ``t0``.
    n_steps_max : int
        Largest number of steps of this call.
    dt, p, breaks, coefs
        As in :func:`hook_start`.
    noise : numpy.ndarray
        Noise array, shape (n_rows, N_NOISE) (may have no rows); the last row is held
        past the end.
    noise_every : int
        Integration steps per noise row.
    wind : numpy.ndarray
        Wind-input samples, shape (n_w, 3), m/s, earth frame (may be empty); the last is
        held past the end.
    wind_every : int
        Integration steps per wind sample.
    torque_b : numpy.ndarray
        Constant external torque, shape (3,), N m, body axes.
    ctrl_every : int
        Integration steps per flight-computer tick.
    fcs_code : int
        Control code (:func:`~launchctl.core.fcs.fcs_step`).
    cparams : numpy.ndarray
        Control-law parameters.
    cstate : numpy.ndarray
        Control-law state, updated in place.
    guid_code : int
        Guidance code (:func:`~launchctl.core.fcs.guidance_ref`).
    gparams : numpy.ndarray
        Guidance parameters and state, advanced in place.
    cmd : numpy.ndarray
        Held nozzle command, shape (3,), rad, updated in place.
    out_every : int
        Integration steps per recorded row.
    out_start : int
        First row of the records to write.
    out_t, out_x, out_aux, out_cmd, out_ref : numpy.ndarray
        Records, written in place: time (n_rec,), s; state (n_rec, n_state); derived
        quantities (n_rec, N_AUX); command (n_rec, 3), rad; reference (n_rec, 6).
        Recording stops when they are full.
    until_code : int
        Stop condition, an ``UNTIL_*`` code (burnout, apogee, impact, time).
    t_until : float
        Stop time for :data:`UNTIL_TIME`, s.
    t_max : float
        Time limit, s (status :data:`T_MAX`).
    max_rate : float
        Body-rate limit, rad/s (status :data:`TUMBLING`).
    events : numpy.ndarray
        Event times and apogee altitude, shape (4,), s and m, updated in place.
    x_end : numpy.ndarray
        Output, shape (n_state,): the state at the end.
    meas_out, ref_out : numpy.ndarray
        Outputs, shape (6,) each: measurement and reference at the end.
    brk : numpy.ndarray
        Break-point insertion, shape (0,) or (7,).
    hist : numpy.ndarray
        Command history of the break-point insertion, shape (n, 4), updated in place.
    max_att_err : float
        Loss-of-control limit on the attitude-error angle, rad (``inf``: none).
    turb : numpy.ndarray
        Dryden filter state, shape (N_TURB,) or empty, updated in place.
    fc : SensedFC
        The compiled flight computer's arrays (:class:`launchctl.core.sensed.SensedFC`),
        updated in place; ``fi`` empty: none.

    Returns
    -------
    n_out : int
        Index after the last record row written (``out_start`` plus the rows written).
    status : int
        Status code (:data:`RUNNING` when ``n_steps_max`` steps ran without an event).
    t_end : float
        Time at the end, s.
    steps_done : int
        Index of the last step reached plus one (a step stopped by the loss-of-control
        check, before its integration, is counted).
    """
    x = x0.copy()
    n_state = x0.shape[0]
    xn = np.empty(n_state)
    aux = np.empty(N_AUX)
    u = np.zeros(9)
    meas = np.empty(6)
    ref = np.zeros(6)
    nz = np.zeros(noise.shape[1])
    work = np.empty((5, n_state))
    work_aux = np.empty(N_AUX)
    errv = np.empty(6)
    use_brk = brk.shape[0] >= 7
    use_turb = turb.shape[0] >= N_TURB and p[P_TURBULENCE_SIGMA_MPS] > 0.0
    n_hist = hist.shape[0] - 1
    n_out = out_start
    n_out_max = out_t.shape[0]
    status = RUNNING
    t = t0
    t_burn = p[P_BURN_TIME_S]
    # the compiled estimating flight computer (fc) and the tick time base
    sensed = fc.fi.shape[0] > 0
    tb = t0
    kb = 0
    t_next = t0
    k = 0
    for k in range(n_steps_max):
        step = step0 + k
        if sensed and k > 0 and step % ctrl_every == 0:
            tb = t_next  # a new period starts from the last one's end time
            kb = k
        t = tb + (k - kb) * dt
        if sensed and k == 0 and step % ctrl_every != 0:
            # a call that starts inside a period: the flight computer runs first, on the
            # measurement and reference it is handed (as a hook driver's would)
            if not _fc_tick(t, meas_out, ref_out, cmd, fc):
                for i in range(n_state):
                    x_end[i] = x[i]
                return n_out, status, t, k
        # held noise and wind samples
        if noise.shape[0] > 0:
            j = step // noise_every
            if j >= noise.shape[0]:
                j = noise.shape[0] - 1
            for i in range(nz.shape[0]):
                nz[i] = noise[j, i]
        if wind.shape[0] > 0:
            j = step // wind_every
            if j >= wind.shape[0]:
                j = wind.shape[0] - 1
            u[3] = wind[j, 0]
            u[4] = wind[j, 1]
            u[5] = wind[j, 2]
        u[6] = torque_b[0]
        u[7] = torque_b[1]
        u[8] = torque_b[2]
        # Dryden turbulence at this step's airspeed, on top of the held velocity columns
        if use_turb and noise.shape[0] > 0:
            turbulence_update(turb, min(step // noise_every, noise.shape[0] - 1), noise, x, u, p,
                              noise_every * dt)
            nz[NZ_TURB_VEL] += turb[6]
            nz[NZ_TURB_VEL + 1] += turb[7]
            nz[NZ_TURB_VEL + 2] += turb[8]
        # flight computer
        if step % ctrl_every == 0:
            eom(t, x, u, p, breaks, coefs, nz, xn, aux)
            guidance_ref(guid_code, gparams, t, x, aux, u, ref)
            measurement_from_state(t, x, p, meas)
            if sensed:
                if not _fc_tick(t, meas, ref, cmd, fc):
                    for i in range(n_state):
                        x_end[i] = x[i]
                    return n_out, status, t, k
            else:
                fcs_step(fcs_code, cparams, cstate, t, ctrl_every * dt, meas, ref, cmd)
            if max_att_err < math.inf:
                attitude_error_body(meas, ref, errv)
                ang = math.sqrt(errv[0] ** 2 + errv[1] ** 2 + errv[2] ** 2)
                if not ang <= max_att_err:
                    status = LOST_CONTROL
                    break
            if use_brk:
                w = int(hist[0, 0])
                row = 1 + w % n_hist
                hist[row, 0] = t
                hist[row, 1] = cmd[0]
                hist[row, 2] = cmd[1]
                hist[row, 3] = cmd[2]
                hist[0, 0] = w + 1
        u[0] = cmd[0]
        u[1] = cmd[1]
        u[2] = cmd[2]
        if use_brk and t >= brk[0] - 1e-9:
            w = int(hist[0, 0])
            for c in range(3):
                d = brk[4 + c]
                v = cmd[c]
                if d > 0.0:
                    # newest tick at or before t - d (ZOH of the delayed command)
                    v = hist[1 + (w - 1) % n_hist, 1 + c]
                    for back in range(min(w, n_hist)):
                        rr = 1 + (w - 1 - back) % n_hist
                        v = hist[rr, 1 + c]
                        if hist[rr, 0] <= t - d + 1e-9:
                            break
                u[c] = brk[1 + c] * v
        # one step, split at burnout
        t_next = tb + (k + 1 - kb) * dt
        if t < t_burn and t_next > t_burn:
            # thrust stays on through every stage of the sub-step that ends at burnout
            p_on = p.copy()
            p_on[P_BURN_TIME_S] = t_next + dt
            rk4_step(t, x, u, t_burn - t, p_on, breaks, coefs, nz, aux, xn, work, work_aux)
            if until_code == UNTIL_BURNOUT:
                t_next = t_burn
            else:
                aux_rec = aux.copy()
                xb = xn.copy()
                rk4_step(t_burn, xb, u, t_next - t_burn, p, breaks, coefs, nz, aux, xn, work, work_aux)
                aux[:] = aux_rec
        else:
            rk4_step(t, x, u, dt, p, breaks, coefs, nz, aux, xn, work, work_aux)
        # record the state at the start of this step (aux is consistent with it)
        if step % out_every == 0 and n_out < n_out_max:
            out_t[n_out] = t
            out_x[n_out, :] = x
            out_aux[n_out, :] = aux
            out_cmd[n_out, :] = cmd
            out_ref[n_out, :] = ref
            n_out += 1
        # renormalise the quaternion
        qn = math.sqrt(xn[6] ** 2 + xn[7] ** 2 + xn[8] ** 2 + xn[9] ** 2)
        finite = True
        for i in range(n_state):
            if not math.isfinite(xn[i]):
                finite = False
        if not finite:
            status = NONFINITE
            break
        if abs(qn - 1.0) > 1e-6:
            status = QUAT_DRIFT
            break
        for i in range(6, 10):
            xn[i] /= qn
        # events
        if t < t_burn and t_next >= t_burn and math.isnan(events[0]):
            events[0] = t_burn
        if x[5] > 0.0 and xn[5] <= 0.0 and t > 1.0 and math.isnan(events[1]):
            tau = x[5] / (x[5] - xn[5]) * dt
            acc = (xn[5] - x[5]) / dt
            events[1] = t + tau
            events[2] = x[2] + x[5] * tau + 0.5 * acc * tau * tau
        if xn[2] < 0.0 and (t > 1.0 or x[2] >= 0.0) and math.isnan(events[3]):
            events[3] = t + x[2] / (x[2] - xn[2]) * dt
        rate = math.sqrt(xn[10] ** 2 + xn[11] ** 2 + xn[12] ** 2)
        for i in range(n_state):
            x[i] = xn[i]
        t = t_next
        if rate > max_rate:
            status = TUMBLING
            break
        if not math.isnan(events[3]):
            status = IMPACT if until_code != UNTIL_IMPACT else DONE
            break
        if until_code == UNTIL_BURNOUT and not math.isnan(events[0]):
            status = DONE
            break
        if until_code == UNTIL_APOGEE and not math.isnan(events[1]):
            status = DONE
            break
        if until_code == UNTIL_TIME and t >= t_until - 1e-9:
            status = DONE
            break
        if t >= t_max - 1e-9:
            status = T_MAX
            break
    for i in range(n_state):
        x_end[i] = x[i]
    # what a flight-computer hook needs at the end of the segment: the measurement and
    # reference of the next step's tick, with that step's noise row, wind and Dryden filter
    # (the filter advanced now filters that row once: the next step skips it), i.e. what the
    # tick evaluates in one run (the nozzle commands and torques do not enter aux). The
    # reference comes from a scratch copy of the guidance state: the next segment's first
    # tick calls the guidance again at this same time and state, and a stateful guidance
    # (the terminal guidance's thrust average) must advance once per tick, as in one run
    if status != NONFINITE:
        sn = step0 + k + 1
        if noise.shape[0] > 0:
            j = min(sn // noise_every, noise.shape[0] - 1)
            for i in range(nz.shape[0]):
                nz[i] = noise[j, i]
            if use_turb:
                turbulence_update(turb, j, noise, x, u, p, noise_every * dt)
                nz[NZ_TURB_VEL] += turb[6]
                nz[NZ_TURB_VEL + 1] += turb[7]
                nz[NZ_TURB_VEL + 2] += turb[8]
        if wind.shape[0] > 0:
            jw = min(sn // wind_every, wind.shape[0] - 1)
            u[3] = wind[jw, 0]
            u[4] = wind[jw, 1]
            u[5] = wind[jw, 2]
        eom(t, x, u, p, breaks, coefs, nz, xn, aux)
        guidance_ref(guid_code, gparams.copy(), t, x, aux, u, ref_out)
        measurement_from_state(t, x, p, meas_out)
    return n_out, status, t, k + 1


@njit(cache=True)
def _fc_tick(t: float, meas: np.ndarray, ref: np.ndarray, cmd: np.ndarray, fc: SensedFC) -> bool:
    """One tick of the compiled estimating flight computer (:func:`launchctl.core.sensed.fc_update`)
    on the measurement and reference of the tick, writing ``cmd``; False (and ``fc.fi[FI_BAD]``
    set) when the law's commands are not finite."""
    ok = fc_update(t, meas, ref, fc.cparams, fc.cstate, fc.fi, fc.fp, fc.fs, fc.P, fc.F, fc.Q, fc.H, fc.R,
                   fc.truth_q, fc.truth_w, fc.dq_buf, fc.rn, fc.log_t, fc.log_euler, fc.log_rates, fc.log_bias,
                   fc.log_nees, fc.log_err, fc.log_sig, fc.log_gyro, fc.log_att, cmd, fc.wk)
    if not ok:
        fc.fi[FI_BAD] = 1
    return ok


@njit(cache=True)
def run_sensed(t0: float, xs: np.ndarray, step0: int, n_steps: int, dt: float, p: np.ndarray,
               breaks: np.ndarray, coefs: np.ndarray, nz: np.ndarray, noise_every: int,
               wind: np.ndarray, wind_every: int, torque: np.ndarray, ctrl_every: int,
               cmd: np.ndarray, out_every: int, out_t: np.ndarray, out_x: np.ndarray,
               out_aux: np.ndarray, out_cmd: np.ndarray, out_ref: np.ndarray, code: int,
               t_until: float, t_max: float, max_rate: float, events: np.ndarray,
               x_end: np.ndarray, guid_code: int, gparams: np.ndarray, brk: np.ndarray,
               hist: np.ndarray, att_lim: float, turb: np.ndarray, resume: bool, meas_ref: np.ndarray,
               fc: SensedFC) -> tuple[int, int, float]:
    """A whole flight (or one chunk of it) on the compiled estimating flight computer, in one
    call of :func:`run_loop`.

    The arguments up to ``turb`` are those of :func:`run_loop` (the flight). ``meas_ref``
    (12) holds the measurement and the guidance reference that the next flight-computer
    tick sees; with ``resume`` the flight starts from the ones it holds (a later chunk:
    ``launchctl.flight.sim`` grows its histories by chunks, each ending on a tick), else
    they are those of ``t0`` (:func:`hook_start`). At the end it holds those of the end
    state. ``fc`` is the flight computer (:class:`launchctl.core.sensed.SensedFC`), updated
    in place. When the law returns a non-finite command the flight stops there with
    ``fc.fi[FI_BAD]`` set (the caller raises, as the Python driver does).

    Parameters
    ----------
    t0 : float
        Start time, s.
    xs : numpy.ndarray
        Start state (not modified).
    step0 : int
        Global step index of ``t0``.
    n_steps : int
        Steps to fly at most.
    dt : float
        Integration step, s.
    p, breaks, coefs, nz, noise_every, wind, wind_every, torque, ctrl_every, cmd, out_every : object
        As in :func:`run_loop` (``nz``: the noise rows; ``torque``: the body torque, N m).
    out_t, out_x, out_aux, out_cmd, out_ref : numpy.ndarray
        Record arrays, filled from row 0.
    code : int
        Until code.
    t_until, t_max, max_rate : float
        As in :func:`run_loop` (s, s, rad/s).
    events, x_end : numpy.ndarray
        As in :func:`run_loop`.
    guid_code : int
        Guidance code.
    gparams, brk, hist : numpy.ndarray
        As in :func:`run_loop`.
    att_lim : float
        Loss-of-control limit, rad.
    turb : numpy.ndarray
        Dryden filter state.
    resume : bool
        Start from the measurement and reference in ``meas_ref``.
    meas_ref : numpy.ndarray
        Measurement and reference (12), in (with ``resume``) and out.
    fc : SensedFC
        The flight computer's arrays, updated in place.

    Returns
    -------
    n_out : int
        Rows of the records written.
    status : int
        Status code.
    t_end : float
        Time at the end, s.
    """
    meas = np.empty(6)
    ref = np.zeros(6)
    # only a call that starts inside a period hands the flight computer these; at a tick the
    # loop evaluates the tick's own measurement and reference
    if resume:  # a later chunk: the tick sees what the end of the previous one left
        for i in range(6):
            meas[i] = meas_ref[i]
            ref[i] = meas_ref[6 + i]
    elif step0 % ctrl_every != 0:
        hook_start(t0, xs, step0, dt, p, breaks, coefs, nz, noise_every, wind, wind_every, cmd, turb,
                   guid_code, gparams, meas, ref)
    dummy_p = np.zeros(1)
    n_out, status, t, k = run_loop(
        t0, xs, step0, n_steps, dt, p, breaks, coefs, nz, noise_every, wind, wind_every, torque,
        ctrl_every, FCS_HOLD, dummy_p, dummy_p, guid_code, gparams, cmd, out_every, 0, out_t, out_x,
        out_aux, out_cmd, out_ref, code, t_until, t_max, max_rate, events, x_end, meas, ref,
        brk, hist, att_lim, turb, fc)
    for i in range(6):
        meas_ref[i] = meas[i]
        meas_ref[6 + i] = ref[i]
    return n_out, status, t
