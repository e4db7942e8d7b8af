"""A flight computer flying on its sensors: gyros + attitude measurement -> MEKF -> law.

:class:`EstimatingFlightComputer` is a Python flight-computer hook
(:class:`launchctl.flight.sim.PythonController`): at each tick it samples the seeded sensors
from the (delayed) true state, runs the estimator and calls the compiled control
law (:class:`launchctl.flight.control.PIDController` or ``UIRController``) on the
*estimated* attitude and rates. It records the estimates and, with ``diagnostics``, the
filter statistics and the raw sensor samples (:meth:`estimate_history`).

Random streams: the plant's noise comes from ``default_rng(seed)``; the sensors' from
``default_rng([seed, 1])`` (a different stream of the same seed, see numpy's
SeedSequence), so a truth-feedback run and an estimated-feedback run with the same
seed see the same plant disturbances.

Compiled flight: :func:`launchctl.flight.sim.simulate` flies this flight computer inside the
compiled loop (:mod:`launchctl.core.sensed`: the same sensors, delay lines, MEKF
arithmetic and law, one compiled call per flight) whenever :meth:`compiled_flight_computer`
offers it, which is the default; it then hands the end state and the records back
(:meth:`absorb_compiled`), so that the object, its :meth:`estimate_history` and a
continuation from it are as after the Python flight. ``compiled=False`` keeps the
Python hook on filterpy (the reference the compiled one is tested against, equal to
about 1e-12). The sensors' normals are drawn in advance from this object's generator
(the continuation of ``default_rng([seed, 1])`` after the construction draws of the
gyro bias and misalignment), and the generator is then advanced by the number used.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from launchctl.core import sensed as S
from launchctl.core.frames import euler_from_quat, quat_from_euler
from launchctl.flight.estimation import AttitudeEstimator, history_length, mekf_matrices
from launchctl.flight.sensors import SensorSuite, qmul, small_rotation_quat
from launchctl.vehicle.config import Vehicle


@dataclass
class CompiledFlightComputer:
    """The arrays of :func:`launchctl.core.integrator.run_sensed` for one flight (see that
    module's docstring): the law's parameters and state, the flight computer's state,
    the sensors' normals and the per-tick records. Built by
    :meth:`EstimatingFlightComputer.compiled_flight_computer`, flown by
    :func:`launchctl.flight.sim.simulate`, handed back with :meth:`EstimatingFlightComputer.absorb_compiled`."""

    cparams: np.ndarray
    cstate: np.ndarray
    fi: np.ndarray
    fp: np.ndarray
    fs: np.ndarray
    P: np.ndarray
    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    truth_q: np.ndarray
    truth_w: np.ndarray
    dq_buf: np.ndarray
    rn: np.ndarray
    log_t: np.ndarray
    log_euler: np.ndarray
    log_rates: np.ndarray
    log_bias: np.ndarray
    log_nees: np.ndarray
    log_err: np.ndarray
    log_sig: np.ndarray
    log_gyro: np.ndarray
    log_att: np.ndarray
    rng_state: dict
    gen: Any = None  # the generator copy that drew ``rn`` (it draws more when a flight grows)

    def ensure_ticks(self, n_ticks: int) -> None:
        """Room for ``n_ticks`` more ticks: the sensors' normals drawn on from ``gen`` (so
        they are the ones a single draw would give) and the records grown, the recorded
        rows kept. A flight flown in chunks (``launchctl.flight.sim``) calls it before each one.

        Parameters
        ----------
        n_ticks : int
            Flight-computer ticks of the next chunk.
        """
        need = int(self.fi[S.FI_IR]) + S.normals_needed(n_ticks, False) + 3
        if self.rn.shape[0] < need and self.gen is not None:
            self.rn = np.concatenate([self.rn, self.gen.standard_normal(need - self.rn.shape[0])])
        rows = int(self.fi[S.FI_NLOG]) + int(n_ticks)
        names = (("log_t", "log_euler", "log_rates", "log_bias") if self.fi[S.FI_RECORD] else ()) + \
                (("log_nees", "log_err", "log_sig", "log_gyro", "log_att") if self.fi[S.FI_DIAG] else ())
        for name in names:
            old = getattr(self, name)
            if old.shape[0] < rows:
                new = np.empty((max(rows, int(old.shape[0] * 1.5)),) + old.shape[1:])
                new[:old.shape[0]] = old
                setattr(self, name, new)

    def arrays(self) -> S.SensedFC:
        """The flight-computer argument of :func:`~launchctl.core.integrator.run_sensed`.

        Returns
        -------
        launchctl.core.sensed.SensedFC
            ``cparams, cstate, fi, fp, fs, P, F, Q, H, R, truth_q, truth_w, dq_buf, rn``, the
            nine ``log_*`` records (the arrays themselves: the compiled call updates them) and
            a fresh scratch ``wk`` (:func:`launchctl.core.sensed.workspace`).
        """
        return S.SensedFC(self.cparams, self.cstate, self.fi, self.fp, self.fs, self.P, self.F, self.Q, self.H,
                          self.R, self.truth_q, self.truth_w, self.dq_buf, self.rn, self.log_t, self.log_euler,
                          self.log_rates, self.log_bias, self.log_nees, self.log_err, self.log_sig,
                          self.log_gyro, self.log_att, np.zeros((S.N_WK, 9, 9)))


_LOG_KEYS = ("t", "euler", "rates", "bias", "nees", "errors", "sigmas", "gyro", "att_meas")


def _compilable_law(law: Any) -> bool:
    """A compiled law whose Python ``step`` is the plain :func:`~launchctl.core.fcs.fcs_step` call."""
    from launchctl.laws.base import CompiledLawController

    return isinstance(law, CompiledLawController) and type(law).step is CompiledLawController.step


class EstimatingFlightComputer:
    """Sensors, estimator and a control law at the gyro rate (= the flight-computer rate)."""

    def __init__(self, vehicle: Vehicle, law: Any, seed: int, *, record: bool = True,
                 diagnostics: bool = False, compiled: bool = True) -> None:
        self.vehicle = vehicle
        self.compiled = bool(compiled)
        self.law = law
        self.rng = np.random.default_rng([int(seed), 1])
        self.sensors = SensorSuite(vehicle.sensors, self.rng)
        si = self.sensors.si
        self.dt = si.gyro_period
        self.att_every = int(round(si.att_period / si.gyro_period))
        self.gyro_lag = int(round(si.gyro_latency / si.gyro_period))
        self.att_lag = int(round(si.att_latency / si.gyro_period))
        self._truth: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=max(self.gyro_lag, self.att_lag) + 1)
        self.est: AttitudeEstimator | None = None
        self.k = 0
        self.record = record
        self.diagnostics = diagnostics
        # the records: rows of the Python flight in lists, then the blocks of compiled
        # flights (arrays); a Python tick first turns the blocks into rows, so the rows
        # always come first (see the log_* properties)
        self._rows: dict[str, list[Any]] = {k: [] for k in _LOG_KEYS}
        self._blocks: list[dict[str, np.ndarray]] = []

    def _flush_blocks(self) -> None:
        """Turn the recorded blocks of compiled flights into rows (the Python format)."""
        for b in self._blocks:
            rows = self._rows
            rows["t"].extend(b["t"].tolist())
            rows["euler"].extend(map(tuple, b["euler"].tolist()))
            for k in ("rates", "bias", "errors", "sigmas", "gyro", "att_meas"):
                rows[k].extend(b[k].copy())
            rows["nees"].extend(b["nees"].tolist())
        self._blocks = []

    def _log(self, key: str) -> list[Any]:
        if self._blocks:
            self._flush_blocks()
        return self._rows[key]

    @property
    def log_t(self) -> list[float]:
        """Recorded tick times (s), one per tick."""
        return self._log("t")

    @property
    def log_euler(self) -> list[tuple[float, float, float]]:
        """Estimated (psi, theta, phi) per tick, rad."""
        return self._log("euler")

    @property
    def log_rates(self) -> list[np.ndarray]:
        """Estimated body rates per tick, rad/s."""
        return self._log("rates")

    @property
    def log_bias(self) -> list[np.ndarray]:
        """Estimated gyro biases per tick, rad/s."""
        return self._log("bias")

    @property
    def log_nees(self) -> list[float]:
        """NEES per tick (with ``diagnostics``)."""
        return self._log("nees")

    @property
    def log_err(self) -> list[np.ndarray]:
        """True estimation errors (9) per tick (with ``diagnostics``)."""
        return self._log("errors")

    @property
    def log_sig(self) -> list[np.ndarray]:
        """Filter standard deviations (9) per tick (with ``diagnostics``)."""
        return self._log("sigmas")

    @property
    def log_gyro(self) -> list[np.ndarray]:
        """Raw gyro samples (rad/s, body axes, before the bias correction) per tick (with ``diagnostics``)."""
        return self._log("gyro")

    @property
    def log_att_meas(self) -> list[np.ndarray]:
        """Raw attitude measurements ``q_EB`` (scalar first) per tick, NaN on the ticks
        without one (with ``diagnostics``)."""
        return self._log("att_meas")

    def estimate(self, t: float, q_true: np.ndarray, w_true: np.ndarray) -> np.ndarray:
        """One tick of sensors and estimator on the truth; returns (psi, theta, phi, p, q, r).

        The first tick initialises the estimator at the true attitude rotated by a drawn
        alignment error; later ticks propagate it with the gyro sample, and the ticks of
        the attitude rate fuse a measurement. Records the tick when ``record`` is on.

        Parameters
        ----------
        t : float
            Flight time, s.
        q_true : numpy.ndarray (4,)
            True attitude quaternion q_EB, scalar first.
        w_true : numpy.ndarray (3,)
            True body rates omega_B, rad/s.

        Returns
        -------
        numpy.ndarray (6,)
            Estimated Euler angles (rad) and body rates (gyro minus estimated bias, rad/s).
        """
        self._truth.append((q_true, w_true.copy()))
        n = len(self._truth)
        _, w_g = self._truth[max(0, n - 1 - self.gyro_lag)]
        gyro = self.sensors.gyro(w_g)
        if self.est is None:
            e0 = self.rng.standard_normal(3) * self.sensors.si.init_sigma
            self.est = AttitudeEstimator(self.sensors.si, qmul(q_true, small_rotation_quat(e0)))
        else:
            self.est.predict(gyro)
        est = self.est
        q_meas = None
        if self.k % self.att_every == 0:
            q_a, _ = self._truth[max(0, n - 1 - self.att_lag)]
            q_meas = self.sensors.attitude(q_a)
            est.update(q_meas, min(self.att_lag, self.k))
        rates = gyro - est.bias
        psi, theta, phi = euler_from_quat(est.q)
        if self.record:
            rows = self._rows
            if self._blocks:
                self._flush_blocks()
            rows["t"].append(t)
            rows["euler"].append((psi, theta, phi))
            rows["rates"].append(rates)
            rows["bias"].append(est.bias.copy())
            if self.diagnostics:  # estimation errors against the truth, and the NEES
                e = est.errors(q_true, self.sensors.bias, self.sensors.misalignment)
                rows["errors"].append(e)
                rows["nees"].append(float(e @ np.linalg.solve(est.kf.P, e)))
                rows["sigmas"].append(np.sqrt(np.diag(est.kf.P)))
                rows["gyro"].append(np.array(gyro, dtype=float))  # the raw samples, as the filter saw them
                rows["att_meas"].append(np.full(4, np.nan) if q_meas is None else np.array(q_meas, dtype=float))
        self.k += 1
        return np.array([psi, theta, phi, rates[0], rates[1], rates[2]])

    def update(self, t: float, meas: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The flight-computer hook: estimate from the sensors, then the law on the estimate.

        Parameters
        ----------
        t : float
            Flight time, s.
        meas : numpy.ndarray (6,)
            True ``(psi, theta, phi, p, q, r)`` from the simulator, rad and rad/s (the
            sensors' truth).
        ref : numpy.ndarray (6,)
            Guidance reference (psi, theta, phi and their rates), rad and rad/s.

        Returns
        -------
        numpy.ndarray (3,)
            The law's nozzle commands ``(xi_cmd, zeta_cmd, zeta_diff)``, rad.
        """
        q_true = quat_from_euler(meas[0], meas[1], meas[2])
        m = self.estimate(t, q_true, meas[3:6])
        return self.law.step(t, m, ref, self.dt)

    # ------------------------------------------------------------------ compiled flight
    def compiled_flight_computer(self, max_ticks: int) -> CompiledFlightComputer | None:
        """This flight computer's state as the arrays of the compiled flight
        (:func:`launchctl.core.integrator.run_sensed`), for at most ``max_ticks`` ticks; None
        when it flies in Python (``compiled=False``, or a law that is not a compiled one).

        Parameters
        ----------
        max_ticks : int
            Flight-computer ticks the arrays are sized for (sensor normals and records;
            :meth:`CompiledFlightComputer.ensure_ticks` grows them).

        Returns
        -------
        CompiledFlightComputer or None
            The arrays, drawn from a copy of this object's generator.
        """
        if not self.compiled or not _compilable_law(self.law):
            return None
        return self._compiled_arrays(max_ticks)

    def _compiled_arrays(self, max_ticks: int) -> CompiledFlightComputer:
        """:meth:`compiled_flight_computer` without the checks (no law: the hold code)."""
        si = self.sensors.si
        est = self.est
        fresh = est is None
        fi = np.zeros(S.N_FI, dtype=np.int64)
        fi[S.FI_K] = self.k
        fi[S.FI_INIT] = 0 if fresh else 1
        fi[S.FI_NTRUTH] = len(self._truth)
        fi[S.FI_ATT_EVERY] = self.att_every
        fi[S.FI_GYRO_LAG] = self.gyro_lag
        fi[S.FI_ATT_LAG] = self.att_lag
        fi[S.FI_LAW] = int(self.law.code) if self.law is not None else 0
        fi[S.FI_RECORD] = int(self.record)
        fi[S.FI_DIAG] = int(self.diagnostics)
        fp = np.zeros(S.N_FP)
        fp[S.FP_DT] = self.dt
        fp[S.FP_S_ARW] = self.sensors._s_arw
        fp[S.FP_S_BRW] = self.sensors._s_brw
        fp[S.FP_ATT_SIGMA] = si.att_sigma
        fp[S.FP_INIT_SIGMA] = si.init_sigma
        fs = np.zeros(S.N_FS)
        fs[S.FS_BIAS:S.FS_BIAS + 3] = self.sensors.bias
        fs[S.FS_MIS:S.FS_MIS + 3] = self.sensors.misalignment
        n_dq = history_length(si)
        dq_buf = np.zeros((n_dq, 4))
        if est is None:
            P, H, R, Q, F = mekf_matrices(si)
        else:
            fi[S.FI_NDQ] = len(est._hist)
            fs[S.FS_Q:S.FS_Q + 4] = est.q
            fs[S.FS_BIAS_E:S.FS_BIAS_E + 3] = est.bias
            fs[S.FS_MIS_E:S.FS_MIS_E + 3] = est.mis
            fs[S.FS_OMEGA:S.FS_OMEGA + 3] = est.omega
            fs[S.FS_X:S.FS_X + 9] = est.kf.x[:, 0]
            P = np.array(est.kf.P, dtype=float)
            H = np.array(est.kf.H, dtype=float)
            R = np.array(est.kf.R, dtype=float)
            Q = np.array(est._Q, dtype=float)
            F = np.array(est._F, dtype=float)
            for i, dq in enumerate(est._hist):
                dq_buf[i] = dq
        n_truth = max(self.gyro_lag, self.att_lag) + 1  # the maxlen of self._truth
        truth_q = np.zeros((n_truth, 4))
        truth_w = np.zeros((n_truth, 3))
        for i, (q, w) in enumerate(self._truth):
            truth_q[i] = q
            truth_w[i] = w
        # the sensors' normals, in the order the Python objects draw them, from a copy of the generator
        rng_state = dict(self.rng.bit_generator.state)
        gen = np.random.Generator(type(self.rng.bit_generator)())
        gen.bit_generator.state = rng_state
        rn = gen.standard_normal(S.normals_needed(max_ticks, fresh))
        n_log = int(max_ticks) if self.record else 0
        n_diag = n_log if self.diagnostics else 0
        law = self.law
        return CompiledFlightComputer(
            cparams=law._cparams if law is not None else np.zeros(1),
            cstate=law.state if law is not None else np.zeros(1),
            fi=fi, fp=fp, fs=fs, P=np.ascontiguousarray(P), F=np.ascontiguousarray(F),
            Q=np.ascontiguousarray(Q), H=np.ascontiguousarray(H), R=np.ascontiguousarray(R),
            truth_q=truth_q, truth_w=truth_w, dq_buf=dq_buf, rn=rn,
            log_t=np.empty(n_log), log_euler=np.empty((n_log, 3)), log_rates=np.empty((n_log, 3)),
            log_bias=np.empty((n_log, 3)), log_nees=np.empty(n_diag), log_err=np.empty((n_diag, 9)),
            log_sig=np.empty((n_diag, 9)), log_gyro=np.empty((n_diag, 3)), log_att=np.empty((n_diag, 4)),
            rng_state=rng_state, gen=gen)

    def absorb_compiled(self, c: CompiledFlightComputer) -> None:
        """Take back the end state and the records of a compiled flight of
        :meth:`compiled_flight_computer`: afterwards the object is as after the same
        flight on the Python hook (sensors, generator, delay line, estimator, law
        state, records; filterpy's scratch attributes such as ``kf.K`` or ``kf.y``
        are not refreshed).

        Parameters
        ----------
        c : CompiledFlightComputer
            The arrays after the compiled flight.
        """
        fi, fs = c.fi, c.fs
        si = self.sensors.si
        self.k = int(fi[S.FI_K])
        self.sensors.bias = fs[S.FS_BIAS:S.FS_BIAS + 3].copy()
        # the generator: back to where it was, then past the normals used
        self.rng.bit_generator.state = c.rng_state
        used = int(fi[S.FI_IR])
        if used:
            self.rng.standard_normal(used)
        self._truth.clear()
        for i in range(int(fi[S.FI_NTRUTH])):
            self._truth.append((c.truth_q[i].copy(), c.truth_w[i].copy()))
        if fi[S.FI_INIT]:
            if self.est is None:
                self.est = AttitudeEstimator(si, fs[S.FS_Q:S.FS_Q + 4])
            est = self.est
            est.q = fs[S.FS_Q:S.FS_Q + 4].copy()
            est.bias = fs[S.FS_BIAS_E:S.FS_BIAS_E + 3].copy()
            est.mis = fs[S.FS_MIS_E:S.FS_MIS_E + 3].copy()
            est.omega = fs[S.FS_OMEGA:S.FS_OMEGA + 3].copy()
            est.kf.x = fs[S.FS_X:S.FS_X + 9].reshape(9, 1).copy()
            est.kf.P = c.P.copy()
            est._F = c.F.copy()
            est._hist.clear()
            for i in range(int(fi[S.FI_NDQ])):
                est._hist.append(c.dq_buf[i].copy())
        if self.record:
            n = int(fi[S.FI_NLOG])
            nd = n if self.diagnostics else 0
            self._blocks.append({"t": c.log_t[:n], "euler": c.log_euler[:n], "rates": c.log_rates[:n],
                                 "bias": c.log_bias[:n], "nees": c.log_nees[:nd], "errors": c.log_err[:nd],
                                 "sigmas": c.log_sig[:nd], "gyro": c.log_gyro[:nd], "att_meas": c.log_att[:nd]})

    def estimate_history(self) -> dict[str, np.ndarray]:
        """Recorded estimates and, with ``diagnostics``, the filter statistics and the raw sensor samples.

        ``t`` (m,) s; ``euler`` (m, 3) rad (psi, theta, phi); ``rates`` (m, 3) rad/s (gyro
        minus the estimated bias); ``bias`` (m, 3) rad/s, the estimated gyro bias. With
        ``diagnostics`` (else empty): ``nees`` (m,); ``errors`` (m, 9), true minus estimated
        (attitude rotation error rad, gyro bias rad/s, misalignment rad, body axes x, y, z);
        ``sigmas`` (m, 9), the filter's standard deviations of the same nine states;
        ``gyro`` (m, 3) rad/s, the raw gyro samples (body x, y, z, the bias not removed);
        ``att_meas`` (m, 4), the raw attitude measurement ``q_EB`` (scalar first), NaN on
        the ticks without one.

        Returns
        -------
        dict of str to numpy.ndarray
            The arrays above, by key, Python-flight rows first, then the compiled flights'.
        """
        rows = self._rows
        out = {"t": np.array(rows["t"]), "euler": np.array(rows["euler"]).reshape(-1, 3),
               "rates": np.array(rows["rates"]).reshape(-1, 3), "bias": np.array(rows["bias"]).reshape(-1, 3),
               "nees": np.array(rows["nees"]), "errors": np.array(rows["errors"]).reshape(-1, 9),
               "sigmas": np.array(rows["sigmas"]).reshape(-1, 9), "gyro": np.array(rows["gyro"]).reshape(-1, 3),
               "att_meas": np.array(rows["att_meas"]).reshape(-1, 4)}
        if self._blocks:  # the compiled flights' records come after the rows
            for k in _LOG_KEYS:
                out[k] = np.concatenate([out[k]] + [np.asarray(b[k], dtype=float) for b in self._blocks])
        return out


def nees_campaign(vehicle: Vehicle, t: np.ndarray, q_true: np.ndarray, w_true: np.ndarray,
                  seeds: range | list[int], *, compiled: bool = False) -> dict[str, np.ndarray]:
    """Run the sensors and the estimator on one recorded truth for many seeds.

    The flight is the same; only the sensor noise, biases, misalignment and alignment
    error change with the seed (Bar-Shalom's Monte-Carlo consistency test).

    Parameters
    ----------
    vehicle : Vehicle
        Its sensor section.
    t : numpy.ndarray (n,)
        Tick times of the recorded truth, s (one per gyro period).
    q_true : numpy.ndarray (n, 4)
        True attitude quaternions q_EB, scalar first.
    w_true : numpy.ndarray (n, 3)
        True body rates omega_B, rad/s.
    seeds : range or list of int
        One run per seed (sensor stream ``default_rng([seed, 1])``).
    compiled : bool, default False
        The compiled estimator (:func:`launchctl.core.sensed.estimate_series`) instead of the
        Python one on filterpy.

    Returns
    -------
    dict of str to numpy.ndarray
        ``nees`` (runs, n), the NEES per run and step, and ``errors`` (runs, n, 9), the
        estimation errors (true minus estimated, :meth:`AttitudeEstimator.errors`).
    """
    nees = np.empty((len(seeds), len(t)))
    errs = np.empty((len(seeds), len(t), 9))
    if compiled:
        tt = np.ascontiguousarray(t, dtype=float)
        qq = np.ascontiguousarray(q_true, dtype=float)
        ww = np.ascontiguousarray(w_true, dtype=float)
    for i, s in enumerate(seeds):
        fc = EstimatingFlightComputer(vehicle, None, int(s), record=True, diagnostics=True, compiled=compiled)
        if compiled:
            c = fc._compiled_arrays(len(tt))
            a = c.arrays()
            S.estimate_series(tt, qq, ww, *(getattr(a, f) for f in S.SensedFC._fields if f not in ("cparams", "cstate", "wk")))
            fc.absorb_compiled(c)
            h = fc.estimate_history()
            nees[i] = h["nees"]
            errs[i] = h["errors"]
            continue
        for k in range(len(t)):
            fc.estimate(float(t[k]), q_true[k], w_true[k])
        nees[i] = fc.log_nees
        errs[i] = fc.log_err
    return {"nees": nees, "errors": errs}
