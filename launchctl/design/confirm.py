"""Nonlinear confirmation of the linear stability margins.

The linear margins (:mod:`launchctl.design.margins`, :mod:`launchctl.design.flown`) are
computed on frozen-time linear models. This module checks them on the nonlinear 6DoF:
it flies the closed loop with a loop-gain factor ``k`` or an extra delay ``d`` inserted
at the nozzle-command break point of one channel (:class:`launchctl.flight.sim.LoopInsertion`),
excites it with a small pulse and measures whether the response grows; a bracketing
search then finds the critical gains below 1 (``k_lo``) and above 1 (``k_hi``) and the
critical extra delay (``d_crit``).

Method
------
For a slice time ``t_s``, a law and a channel ``c`` (``x``, ``y`` or ``z``: the loop of
body axis x, y or z, nozzle command ``xi_cmd``, ``zeta_cmd`` or ``zeta_diff``; on the
built-in gravity turn ``x`` is the pitch-plane channel and ``y`` the out-of-plane one):

1. **Prefix** (:func:`prepare_slice`): the nominal closed loop (guidance active, no
   disturbances) is flown once from lift-off to ``t_on = t_s - W/2`` (``W``: the
   observation window, default 12 s, at least :data:`MIN_WINDOW_S`; ``t_on`` rounded to a
   flight-computer tick). Its end state, flight-computer state, guidance state and held
   command are kept; continuing from them reproduces the uninterrupted flight (to
   1e-14).
2. **Trial** (:func:`fly_trial`): two continuations from ``t_on`` to ``t_on + W`` with
   the mass and thrust frozen at ``t_s`` (``frozen_mass_time_s = t_s``, like the
   frozen-time linear model), the insertion active from ``t_on``, integration step
   1 ms (:data:`TRIAL_STEP_S`: the delay resolution) with the flight computer at its own
   100 Hz: one unperturbed, one with the body rate of channel ``c`` kicked by
   ``pulse_rad_s`` (default 1e-3 rad/s, divided by ``k`` for ``k > 1`` so that the
   nozzle motion stays as small as at ``k = 1``, far below the servo rate limit) at
   ``t_on``. Their difference is the pulse response about the (gain- or delay-changed)
   flight; it removes the transient that the insertion itself causes. The signals are
   the small-angle body-axis attitude difference ``2 vec(conj(q_a) (x) q_b)`` (rad) and
   the body-rate difference (rad/s), three axes each, every 0.02 s.
3. **Growth rate** (:func:`growth_rate`): a multichannel matrix-pencil fit (Hua & Sarkar
   1990) of the response after its first 0.2 s as a sum of damped exponentials, on the
   signal weighted by ``exp(-alpha t)`` (``alpha`` the mean decay of its energy: evens
   out the dynamic range so the late window constrains the fit; it shifts every pole by
   ``-alpha`` exactly, which is added back). The flight is slowly time varying (the
   trajectory and the aerodynamics keep changing during the window: Mach 0.9 to 1.3
   around max q), and a pencil fits one mode with a drifting frequency by a spray of
   close poles, some growing, some decaying. So poles closer in frequency than the
   window resolves (``2 pi / W``) are merged into clusters, and a cluster's growth rate
   is the slope of the logarithm of its envelope (its analytic component, summed over
   the channels) over the middle half of the window, which centres the estimate on
   ``t_s`` (a single-pole cluster: that pole's real part, exact for a time-invariant
   response). Clusters count when their envelope holds at least ``min_energy``
   (default 1e-3) of the signal energy over that middle half (this drops the fitting
   artefacts and the fast modes that have died out); poles with ``|lambda| < 0.2`` 1/s
   (the slow path/trajectory modes, which a 12 s window cannot resolve and which no
   attitude margin is about) do not count. The growth rate is the largest among the
   counted clusters. A trial is **unstable** when it is > 0, when a flight stops
   early (``lost_control``: attitude error above 30 deg, ``tumbling``, ``diverged``), or
   when the pulse response over the last sixth of the window has an RMS above
   :data:`GROWTH_LIMIT` (10) times the pulse (status ``grown``): at a high loop gain a
   fast mode can grow from the pulse to the servo's rate limit within the first second
   and then oscillate at a bounded amplitude, which the fit sees as neutral (measured:
   PID, out of plane, max q, 40 times the gain: growth rate 0.018 1/s, the response 1000
   times the pulse; without the rule the search put ``k_hi`` at 39.9 against 22.2
   predicted and 22.0 flown once the rule is on). Stable trials end far below the pulse
   (0.001-0.06 times it), neutral ones near the boundary at 0.4-0.9 times it.
4. **Search** (:func:`find_crossing`): from the nominal loop (``k = 1``, ``d = 0``; it
   must be stable) outward on a coarse grid (:data:`GAIN_GRID_DB`: 1, 2, 4, 8, 16, 24,
   32, 40 dB of gain reduction or increase; :data:`DELAY_GRID_S`: 0.02, 0.04, ..., 0.64,
   1.0 s) to the first unstable trial, then Brent's method
   (:func:`scipy.optimize.brentq`: bisection safeguarded interpolation) on the growth
   rate as a function of the gain in dB (log space) or of the delay (on the 1 ms grid),
   until the stable/unstable bracket is narrower than 0.1 dB or 2 ms. The critical value
   is the middle of the final bracket (the geometric mean for gains); the bracket ends,
   their growth rates and the frequency of the growing mode are kept.
5. **Parallel** (:func:`confirm_margins`): the (slice, law, channel, kind) jobs run in a
   :class:`concurrent.futures.ProcessPoolExecutor` (``workers``; 1 runs in this
   process), with OpenBLAS held to one thread per process (:func:`_blas_threads`:
   the fits are small factorizations, and spinning BLAS threads of two workers beside
   each other made each SVD 50 times slower). The jobs are deterministic (no noise,
   fixed grids), so the results do not depend on the worker count: the default
   confirmation gives identical JSON with 1 and 2 workers.

Conventions: gains are multiplicative factors on the loop at the break point; the
``_dB`` values are positive dB of gain reduction (``k_lo_dB = -20 log10 k_lo``) or
increase (``k_hi_dB = 20 log10 k_hi``), as in :mod:`launchctl.design.margins`. Delays
are *extra* delays (s) on top of what the loop already has (the flight computer's
sample-and-hold): the nonlinear counterpart of the delay margin. Growth rates are in
1/s (positive: growing), frequencies in rad/s.

Measured
--------
Built-in vehicle, shipped schedules (``gains_pid_default.json``,
``gains_uir_default.json``), default pitch program, W = 12 s, the four
:func:`default_confirmation_times` (60 s, Ma 1 at 82.82 s, max q at 86.31 s, 115 s);
``python -m launchctl.design.confirm``. "-": stable up to the end of the grid (k = 100,
40 dB). In brackets the flown-loop linear margins at the same nozzle-command break
point (:mod:`launchctl.design.flown`, work in progress when this was measured)::

    t_s    law ch   k_lo (lin)      k_lo_dB  k_hi (lin)     d_crit_s (lin)
    60.00  pid  x   0.416 (0.421)   7.62     -    (113)     0.517 (0.512)
    60.00  pid  y   0.744 (0.741)   2.57     33.1 (25.0)    0.394 (0.390)
    60.00  uir  x   0.334 (0.335)   9.53     -    (221)     0.509 (0.509)
    60.00  uir  y   0.576 (0.570)   4.78     -    (109)     0.432 (0.432)
    82.82  pid  x   0.480 (0.474)   6.38     -    (77.9)    0.467 (0.457)
    82.82  pid  y   0.933 (0.904)   0.60     27.3 (21.8)    0.192 (0.235)
    82.82  uir  x   0.399 (0.395)   7.97     -    (291)     0.460 (0.454)
    82.82  uir  y   0.745 (0.702)   2.56     93.0 (96.1)    0.389 (0.386)
    86.31  pid  x   0.476 (0.471)   6.45     -    (69.6)    0.444 (0.435)
    86.31  pid  y   0.957 (0.913)   0.38     27.6 (20.7)    0.157 (0.208)
    86.31  uir  x   0.393 (0.391)   8.11     -    (291)     0.439 (0.432)
    86.31  uir  y   0.729 (0.704)   2.74     95.2 (91.8)    0.369 (0.369)
    115.00 pid  x   0.381 (0.378)   8.39     -    (50.3)    0.479 (0.475)
    115.00 pid  y   0.845 (0.812)   1.46     32.7 (24.7)    0.330 (0.341)
    115.00 uir  x   0.319 (0.315)   9.92     -    (480)     0.472 (0.473)
    115.00 uir  y   0.645 (0.627)   3.80     -    (108)     0.420 (0.422)

Wall time of this default confirmation (2 laws x 4 slices x channels x, y x k_lo,
k_hi, delay: 48 jobs, 938 flights of 12 s): 27 to 30 s with 2 workers on a 2-core
machine that was also running another job at 100 % of one core (40 s with
``workers=1``; identical results).

Reading: subsonic (60 s) the nonlinear and linear lower margins and delay margins agree
within 1.5 %. Around Ma 1 and max q the out-of-plane PID channel ``y`` is nonlinearly
less stable than any frozen-time linear model in its window predicts (the linear
``k_lo`` from 78 to 94 s stays below 0.918; measured 0.94 to 0.96 with W = 8, 12 and
16 s, mass frozen or not): its 1.2 rad/s mode is damped by only 0.03 to 0.05 1/s
there, so a damping difference of 0.02 1/s (the suspect: the rate of change of the
transonic aerodynamics, which a frozen-time model leaves out) moves ``k_lo`` by 0.4 dB
and the delay margin from 0.21 to 0.16 s. The upper gain margins are 2 to 2.5 dB
higher nonlinearly for PID (above 40 dB in ``x`` against 34 to 41 dB linearly); a
likely cause: near 30 to 60 rad/s the flown loop's continuous rate filter
``1/(tf s + 1)`` lags 7 to 14 deg more than the flight computer's discrete update
``D_k = a D_{k-1} + (1 - a) de_k`` (``a = exp(-T/tf)``), which takes in the current
sample. The growth-rate boundary is local (the window); a flight that keeps the
insertion to burnout sees the transonic stretch pass: from 80.31 s with the PID ``y``
loop changed, the out-of-plane rate response exceeds its initial 1e-3 rad/s for
``k <= 0.88`` or ``d >= 0.20`` s, and it does not reach loss of control even at
``k = 0.84`` or ``d = 0.26`` s.

Limitations: only the mass and thrust are frozen; the trajectory keeps evolving
during the window, so a result belongs to ``t_s +- W/2`` rather than to the instant
``t_s``. The growth-rate estimate of a time-varying response scatters by about
+-0.005 1/s with the fit settings, i.e. +-0.1 dB on ``k_lo`` in the transonic ``y``
channel. Gains above 40 dB are not searched, and modes above the 157 rad/s Nyquist
frequency of the 0.02 s fit are seen aliased (their growth rate is kept).

Flown on the sensors
--------------------
:func:`critical_gain_estimated` runs the same search with the flight computer of the real
flight, :class:`launchctl.flight.flight_computer.EstimatingFlightComputer`, in place of the
compiled law on the true state. What differs from the truth-feedback search:

* **Prefix** (:func:`prepare_slice_estimated`): lift-off to ``t_on = t_s - W/2``
  flown on the sensors (no plant disturbances; sensor noise, gyro biases and the
  attitude misalignment of ``seed``), so the state at ``t_on`` is that of the
  estimated-feedback flight (its attitude differs from the truth-feedback one by the
  estimation error, hundredths of a degree), and the flight computer's state there
  includes the filter (estimate, covariance, bias estimate), the sensors' random
  state and the law's state.
* **Continuations**: each of the two (unpulsed, pulsed) flies a ``copy.deepcopy`` of
  that flight computer, so both see the same sensor-noise sequence and start from
  the same filter state; their difference is then the pulse response of the loop
  *through the sensors and the filter* (the filter's Kalman gain, its 20 ms
  latency compensation of the 50 Hz attitude, the gyro-bias estimate), with the
  noise cancelled to first order (what is left: the filter's slight nonlinearity
  in the body rate and in its resets). A repeated continuation is bit-identical.
* The insertion acts on the hook's commands exactly as on the compiled law's; the
  law itself is the same compiled code, stepped from Python.
* One seed per search: the seed sets the noise, the gyro biases, the misalignment
  and the alignment error, hence the filter's state; the pulse response changes
  little with it (PID ``y`` at max q, k = 0.955: 0.17 % between seeds 1 and 2,
  against 1.8 % between either and truth feedback), but the growth-rate fit can
  change more (below).
* Cost: the flight computer runs in Python (a 12 s continuation about 0.08 s at
  the 1 ms trial step, the prefix to 80 s under 1 s; a ``k_lo`` search 1 to 3 s,
  about 3 times the truth-feedback one).

Measured (built-in vehicle, shipped schedules, max q ``t_s = 86.31`` s, W = 12 s,
the default search settings; truth: :func:`confirm_margins` with the same
settings)::

    law ch  seed  k_lo truth  k_lo estimated  difference
    pid y   1     0.9574      0.9525          -0.045 dB
    pid y   2                 0.9303          -0.249 dB
    pid y   3                 0.9430          -0.131 dB
    pid y   7                 0.9300          -0.252 dB
    uir y   1     0.7293      0.7260          -0.040 dB
    uir y   2, 3, 7           0.7243 .. 0.7276  -0.06 .. -0.02 dB
    pid x   1     0.4759      0.4801          +0.077 dB

(A negative difference: the loop on the estimate tolerates slightly more gain
reduction.) The truth-feedback search from the *estimated* prefix state (compiled
law, the hook's law state) gives 0.9573 to 0.9575 for all four seeds: the change
comes from the sensors and the filter in the loop, not from the slightly different
trajectory. The -0.25 dB of seeds 2 and 7 is mostly the growth-rate fit: there a
0.60 rad/s pole lies within ``2 pi / W`` of the 1.1 rad/s cluster and is merged
into it, which moves that cluster's growth rate by about -0.013 1/s; with clusters
half as wide (``resolution`` 0.5 or 0.75 of :func:`growth_rate`, truth search
unchanged at 0.9574) seeds 2 and 7 give +0.028 and +0.019 dB (seeds 1 and 3 are
unchanged). All below the 0.5 dB that allows the linear flown-loop analysis to
leave the estimator out.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from launchctl.design.blas import single_thread_blas as _single_thread_blas
from launchctl.design.blas import worker_init as _worker_init
from launchctl.errors import ConfigError
from launchctl.io import json_safe
from launchctl.laws import get_law
from launchctl.vehicle.config import Vehicle, load_vehicle

__all__ = [
    "CHANNELS",
    "KINDS",
    "LAWS",
    "ConfirmationResult",
    "ConfirmationRow",
    "Crossing",
    "GrowthEstimate",
    "SearchResult",
    "SliceSetup",
    "Trial",
    "EstimatedSliceSetup",
    "confirm_margins",
    "critical_gain_estimated",
    "default_confirmation_times",
    "find_crossing",
    "fly_trial",
    "fly_trial_estimated",
    "growth_rate",
    "prepare_slice",
    "prepare_slice_estimated",
]

CHANNELS = ("x", "y", "z")
LAWS = ("pid", "uir")
KINDS = ("k_lo", "k_hi", "delay")

#: Coarse search grids: gain change in dB (reduction for k_lo, increase for k_hi) and
#: extra delay in s. The search stops at the first unstable point.
GAIN_GRID_DB = (1.0, 2.0, 4.0, 8.0, 16.0, 24.0, 32.0, 40.0)
DELAY_GRID_S = (0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.0)
#: Statuses of a flight that count as unstable.
UNSTABLE_STATUS = ("lost_control", "tumbling", "diverged")
#: Integration step of the trial flights, s (the delay resolution).
TRIAL_STEP_S = 0.001
#: Sample interval of the recorded trial signals, s (= the growth-rate fit interval).
TRIAL_OUTPUT_S = 0.02

#: Shortest observation window, s.
MIN_WINDOW_S = 4.0


# --------------------------------------------------------------------------------------
# Growth-rate estimate
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GrowthEstimate:
    """Dominant growth rate of a signal fitted as a sum of damped exponentials.

    Attributes
    ----------
    rate_per_s : float
        Growth rate (1/s, positive: growing) of the fastest-growing significant
        cluster of poles (see :func:`growth_rate`).
    frequency_rad_s : float
        Frequency of that cluster (energy-weighted mean of its poles' ``|Im|``), rad/s.
    modes : numpy.ndarray (n, 4)
        All fitted poles: real part (1/s), imaginary part (rad/s), share of the residue
        energy (of the weighted signal), cluster index (-1: a slow pole, not counted);
        sorted by decreasing share.
    clusters : numpy.ndarray (c, 3)
        Per cluster: growth rate (1/s), frequency (rad/s), share of the signal energy
        over the span.
    order : int
        Model order of the fit (number of exponentials).
    residual : float
        Relative RMS of the fit residual (0: exact).
    """

    rate_per_s: float
    frequency_rad_s: float
    modes: np.ndarray
    clusters: np.ndarray
    order: int
    residual: float


def growth_rate(t: np.ndarray, y: np.ndarray, *, skip_s: float = 0.2, dt_fit_s: float = 0.02,
                max_order: int = 30, sv_tol: float = 1e-7, min_energy: float = 1e-3,
                resolution: float = 1.0, span: tuple[float, float] = (0.25, 0.75),
                slow_rad_s: float = 0.2, weighting: bool = True) -> GrowthEstimate:
    """Growth rate of a (multichannel) response by a matrix-pencil fit.

    1. The response after ``skip_s``, resampled every ``dt_fit_s``, is weighted by
       ``exp(-alpha t)`` (``alpha``: half the least-squares slope of the log of its
       energy; ``weighting=False``: none), which evens out the dynamic range of a
       decaying or growing response and shifts every pole by exactly ``-alpha``.
    2. Matrix pencil (Hua & Sarkar 1990) on the block-Hankel matrix of all channels
       (pencil parameter ``n/2``, singular values above ``sv_tol`` of the largest, at most
       ``max_order`` poles); residues by least squares; ``alpha`` added back to the poles.
    3. Clusters: oscillatory poles closer in frequency than ``resolution`` times the
       Rayleigh resolution ``2 pi / T`` of the window ``T`` form one cluster (a window
       cannot tell them apart; in a slowly time-varying response, one mode with a
       drifting frequency is fitted by a spray of close poles, some growing and some
       decaying); every non-oscillatory pole (with its conjugate) is its own cluster;
       poles with ``|lambda| < slow_rad_s`` (slow path modes) belong to none and do not
       count.
    4. Each cluster's analytic (positive-frequency) component, summed over the
       channels, gives its envelope. Its growth rate is the pole's real part for a
       single pole (exact for a time-invariant response), else the least-squares slope
       of the log-envelope over ``span`` of the window (plus ``alpha``). Its share is its
       envelope energy over ``span`` divided by the data's (analytic) energy there.
    5. The growth rate is the largest among the clusters with a share of at least
       ``min_energy`` (if none has, the cluster of the largest share).

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Uniformly spaced times, s.
    y : numpy.ndarray (n,) or (n, m)
        The response (any units; channels of different units should have comparable
        magnitudes, e.g. rad and rad/s for modes near 1 rad/s).
    skip_s : float
        Time skipped at the start, s (fast transients of the pulse).
    dt_fit_s : float
        Resample interval of the fit, s (rounded to a whole number of samples; modes
        above its Nyquist frequency ``pi / dt_fit_s`` are seen aliased, with their
        growth rate).
    max_order : int
        Largest number of exponentials.
    sv_tol : float
        Singular values below ``sv_tol`` times the largest are dropped.
    min_energy : float
        Smallest share of the signal energy over ``span`` for a cluster to count.
    resolution : float
        Cluster width as a fraction of ``2 pi / T``.
    span : (float, float)
        Part of the fitted window (fractions of its length) over which the envelopes
        are compared; the default, the middle half, centres the estimate on the middle
        of the window.
    slow_rad_s : float
        Poles slower than this (``|lambda|``, 1/s) do not count.
    weighting : bool
        Exponential weighting of step 1.

    Returns
    -------
    GrowthEstimate

    Raises
    ------
    ConfigError
        On non-uniform or too short data, a signal that is zero everywhere, or one with
        slow modes only.

    Notes
    -----
    The linear algebra runs with OpenBLAS held to one thread (restored afterwards).
    """
    with _single_thread_blas():
        return _growth_rate(t, y, skip_s=skip_s, dt_fit_s=dt_fit_s, max_order=max_order, sv_tol=sv_tol,
                            min_energy=min_energy, resolution=resolution, span=span, slow_rad_s=slow_rad_s,
                            weighting=weighting)


def _growth_rate(t: np.ndarray, y: np.ndarray, *, skip_s: float, dt_fit_s: float, max_order: int,
                 sv_tol: float, min_energy: float, resolution: float, span: tuple[float, float],
                 slow_rad_s: float, weighting: bool) -> GrowthEstimate:
    """:func:`growth_rate` (its arguments checked by the steps below)."""
    Ys, h = _fit_samples(t, y, skip_s=skip_s, dt_fit_s=dt_fit_s)
    n = Ys.shape[0]
    # exponential weighting e^{-alpha t} (alpha: the mean decay of the signal energy)
    # evens out the dynamic range over the window, so the late part of a decaying
    # response constrains the fit as much as the early part; it shifts every pole by
    # -alpha exactly (alpha is added back below)
    tt = np.arange(n) * h
    e_t = np.log(np.sum(Ys ** 2, axis=1) + 1e-300)
    alpha = float(0.5 * np.polyfit(tt, e_t, 1)[0]) if weighting else 0.0
    Ys = Ys * np.exp(-alpha * tt)[:, None]
    Ys = Ys / float(np.max(np.abs(Ys)))
    order, lam, Zn, R, resid = _matrix_pencil(Ys, h, alpha, max_order=max_order, sv_tol=sv_tol)
    energy = np.sum(np.abs(R) ** 2, axis=1)
    energy = energy / max(float(np.sum(energy)), 1e-300)
    # clusters: oscillatory poles closer in frequency than the window resolves are one
    # cluster; every non-oscillatory pole is its own; slow poles (|lambda| < slow_rad_s)
    # are cluster -1 and do not count
    width = resolution * 2.0 * math.pi / (n * h)
    cl, c = _pole_clusters(lam, width, slow_rad_s)
    clusters = _cluster_rates(lam, cl, c, energy, Zn, R, Ys, tt, alpha, span)
    o = np.argsort(-energy)
    modes = np.column_stack([lam.real[o], lam.imag[o], energy[o], cl[o].astype(float)])
    sig = clusters[clusters[:, 2] >= min_energy]
    if sig.shape[0] == 0:
        if clusters.shape[0] == 0:
            raise ConfigError("growth_rate: the signal has only slow modes (|lambda| < slow_rad_s)")
        sig = clusters[np.argmax(clusters[:, 2])][None, :]
    j = int(np.argmax(sig[:, 0]))
    return GrowthEstimate(float(sig[j, 0]), float(sig[j, 1]), modes, clusters, order, resid)


def _fit_samples(t: np.ndarray, y: np.ndarray, *, skip_s: float, dt_fit_s: float) -> tuple[np.ndarray, float]:
    """The samples :func:`growth_rate` fits (after ``skip_s``, every ``dt_fit_s``, scaled to a
    peak of 1, the channels that are zero left out) and their interval, s; ConfigError for
    bad data."""
    t = np.asarray(t, dtype=float).reshape(-1)
    Y = np.asarray(y, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape[0] != t.shape[0]:
        raise ConfigError(f"growth_rate: y must have one row per time ({t.shape[0]}), got shape {Y.shape}")
    if t.shape[0] < 8:
        raise ConfigError(f"growth_rate: need at least 8 samples, got {t.shape[0]}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Y))):
        raise ConfigError("growth_rate: t and y must be finite")
    dt = float(np.median(np.diff(t)))
    if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise ConfigError("growth_rate: t must be uniformly spaced and increasing")
    every = max(1, int(round(dt_fit_s / dt)))
    i0 = int(math.ceil(skip_s / dt - 1e-9))
    Ys = Y[i0::every]
    h = dt * every
    n = Ys.shape[0]
    if n < 8:
        raise ConfigError(f"growth_rate: only {n} samples left after skip_s and resampling (need 8)")
    scale = float(np.max(np.abs(Ys)))
    if not scale > 0:
        raise ConfigError("growth_rate: the signal is zero everywhere")
    Ys = Ys / scale
    return Ys[:, np.any(Ys != 0.0, axis=0)], h


def _matrix_pencil(Ys: np.ndarray, h: float, alpha: float, *, max_order: int,
                   sv_tol: float) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, float]:
    """The multichannel matrix-pencil fit of :func:`growth_rate`: ``(order, poles lambda
    (1/s, alpha added back), unit-norm pole columns Zn, residues R, relative residual)``."""
    n = Ys.shape[0]
    L = n // 2
    H = np.vstack([np.lib.stride_tricks.sliding_window_view(Ys[:, j], L + 1) for j in range(Ys.shape[1])])
    _, s, vt = np.linalg.svd(H, full_matrices=False)
    order = int(max(1, min(max_order, L - 1, int(np.sum(s > sv_tol * s[0])))))
    V = vt[:order].T
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:]).astype(complex)
    z[z == 0] = 1e-300
    logz = np.log(z)
    lam = logz / h + alpha
    # residues, with each pole's column scaled to unit norm (growing poles stay conditioned)
    kk = np.arange(n)[:, None]
    Z = np.exp(np.clip(logz.real[None, :] * kk, -700.0, 700.0) + 1j * logz.imag[None, :] * kk)
    norms = np.linalg.norm(Z, axis=0)
    norms[~(norms > 0)] = 1.0
    Zn = Z / norms
    R, *_ = np.linalg.lstsq(Zn, Ys.astype(complex), rcond=None)
    resid = float(np.linalg.norm((Zn @ R).real - Ys) / max(float(np.linalg.norm(Ys)), 1e-300))
    return order, lam, Zn, R, resid


def _pole_clusters(lam: np.ndarray, width: float, slow_rad_s: float) -> tuple[np.ndarray, int]:
    """The cluster of each pole of :func:`growth_rate` (-1: slow, not counted) and the
    number of clusters: oscillatory poles closer than ``width`` in frequency share one, a
    non-oscillatory pole is its own (with its conjugate partner when there is one)."""
    w_abs = np.abs(lam.imag)
    osc = w_abs >= max(slow_rad_s, 0.5 * width)
    cl = np.full(lam.shape[0], -1, dtype=int)
    c = 0
    idx = [i for i in np.argsort(w_abs, kind="stable") if osc[i]]
    for a, i in enumerate(idx):
        if a > 0 and w_abs[i] - w_abs[idx[a - 1]] > width:
            c += 1
        cl[i] = c
    if idx:
        c += 1
    non = [i for i in np.nonzero(~osc)[0] if abs(lam[i]) >= slow_rad_s]
    for i in non:
        if lam[i].imag >= 0.0:
            cl[i] = c
            c += 1
    for i in non:
        if lam[i].imag < 0.0:
            # with its conjugate partner when there is one
            part = [j for j in non if lam[j].imag > 0.0]
            if part:
                jp = min(part, key=lambda q: abs(lam[q] - np.conj(lam[i])))
                if abs(lam[jp] - np.conj(lam[i])) <= 1e-6 * max(1.0, abs(lam[i])):
                    cl[i] = cl[jp]
                    continue
            cl[i] = c
            c += 1
    return cl, c


def _cluster_rates(lam: np.ndarray, cl: np.ndarray, c: int, energy: np.ndarray, Zn: np.ndarray, R: np.ndarray,
                   Ys: np.ndarray, tt: np.ndarray, alpha: float, span: tuple[float, float]) -> np.ndarray:
    """``(growth rate, frequency, energy share over the span)`` of each of the ``c``
    clusters of :func:`growth_rate`, shape (c, 3)."""
    n = Ys.shape[0]
    w_abs = np.abs(lam.imag)
    rows = []
    m = (tt >= span[0] * tt[-1]) & (tt <= span[1] * tt[-1])
    if np.count_nonzero(m) < 4:
        m = np.ones(n, dtype=bool)
    # the data's energy over the span (x2: the analytic signal of an oscillation)
    e_span = 2.0 * max(float(np.sum(Ys[m] ** 2)), 1e-300)
    for ci in range(c):
        mem = np.nonzero(cl == ci)[0]
        e_c = float(np.sum(energy[mem]))
        w_c = float(np.sum(energy[mem] * w_abs[mem]) / e_c) if e_c > 0 else float(np.mean(w_abs[mem]))
        pos = mem[lam.imag[mem] >= 0.0]
        if len(pos) == 0:
            pos = mem
        # the analytic (positive-frequency) part of the cluster and its envelope
        yc = Zn[:, pos] @ (R[pos] * np.where(lam.imag[pos] > 0, 2.0, 1.0)[:, None])
        env = np.maximum(np.sqrt(np.sum(np.abs(yc) ** 2, axis=1)), 1e-300)
        share = float(np.sum(env[m] ** 2)) / e_span
        if len(pos) == 1:
            g = float(lam[pos[0]].real)
        else:
            # the envelope's slope over the span (in the weighted signal: plus alpha)
            g = float(np.polyfit(tt[m], np.log(env[m]), 1)[0]) + alpha
        rows.append((g, w_c, share))
    return np.array(rows, dtype=float).reshape(-1, 3)


# --------------------------------------------------------------------------------------
# Bracketing search
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`find_crossing` in the search variable ``u``.

    ``u_stable`` / ``u_unstable`` are the ends of the final bracket (None if the search
    did not find the crossing); ``f_*`` the growth rates there (1/s; stops count as a
    positive value, see :func:`confirm_margins`); ``evaluations`` all (u, f) pairs in the
    order evaluated.
    """

    u_crit: float | None
    u_stable: float | None
    u_unstable: float | None
    f_stable: float | None
    f_unstable: float | None
    n_evals: int
    evaluations: tuple[tuple[float, float], ...]
    note: str = ""


def find_crossing(fn: Callable[[float], float], grid: Sequence[float], tol: float, *,
                  u0: float = 0.0) -> SearchResult:
    """The first sign change of ``fn`` from ``u0`` along ``grid``, refined to ``tol``.

    Parameters
    ----------
    fn : callable
        ``fn(u)``: growth rate (1/s) at the search variable ``u``; > 0 is unstable.
    grid : sequence of float
        Increasing coarse points after ``u0``, searched in order for the first ``fn > 0``.
    tol : float
        Width of the final bracket (units of ``u``).
    u0 : float
        The nominal point (must be stable).

    Returns
    -------
    SearchResult
        ``u_crit`` is the middle of the final stable/unstable bracket.
    """
    from scipy.optimize import brentq

    if not tol > 0:
        raise ConfigError(f"find_crossing: tol must be > 0, got {tol!r}")
    evals: list[tuple[float, float]] = []
    seen: dict[float, float] = {}

    def f(u: float) -> float:
        u = float(u)
        if u not in seen:  # (brentq evaluates the bracket ends again)
            seen[u] = float(fn(u))
            evals.append((u, seen[u]))
        return seen[u]

    fa = f(u0)
    if not fa < 0:
        return SearchResult(None, None, None, None, None, len(evals), tuple(evals),
                            f"unstable at the nominal point (growth rate {fa:.4g} 1/s)")
    a = u0
    b = None
    fb = math.nan
    for u in grid:
        if u <= a:
            continue
        fu = f(u)
        if fu >= 0:
            b, fb = u, fu
            break
        a, fa = u, fu
    if b is None:
        return SearchResult(None, a, None, fa, None, len(evals), tuple(evals),
                            f"stable up to the end of the search grid (u = {a:g})")
    if fb == 0.0:
        return SearchResult(b, a, b, fa, fb, len(evals), tuple(evals))
    if b - a > tol:
        brentq(f, a, b, xtol=tol, rtol=4 * np.finfo(float).eps, maxiter=60, full_output=True, disp=False)

    def bracket() -> tuple[float, float, float, float]:
        # the crossing nearest the nominal among the evaluated points in [a, b]: the
        # smallest unstable point, and the largest stable point below it (a growth rate
        # that is not monotone, e.g. an instability that saturates the servo rate at
        # high gain and looks bounded, must not move the result to a farther crossing)
        uu, vu = min(((u, v) for u, v in seen.items() if v >= 0 and a < u <= b), key=lambda p: p[0])
        us, vs = max(((u, v) for u, v in seen.items() if v < 0 and a <= u < uu), key=lambda p: p[0])
        return us, vs, uu, vu

    us, vs, uu, vu = bracket()
    for _ in range(64):  # bisection where Brent stopped short (e.g. it hit f = 0 exactly)
        if uu - us <= tol * (1 + 1e-9):
            break
        f(0.5 * (us + uu))
        us, vs, uu, vu = bracket()
    note = "" if uu - us <= tol * (1 + 1e-9) else f"bracket {uu - us:.3g} wider than tol {tol:g}"
    return SearchResult(0.5 * (us + uu), us, uu, vs, vu, len(evals), tuple(evals), note)


# --------------------------------------------------------------------------------------
# Slices and trials
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SliceSetup:
    """The nominal flight up to the start of a confirmation window (the prefix).

    Attributes
    ----------
    t_s : float
        Slice time, s (mass and thrust are frozen at it).
    law : str
        ``pid`` or ``uir``.
    t_on_s : float
        Start of the window, s (a flight-computer tick).
    window_s : float
        Length of the window, s.
    x0, cstate, gparams, cmd0 : numpy.ndarray
        State, flight-computer state, guidance state and held command (rad) at ``t_on_s``.
    fcs_code, guid_code : int
        Compiled law and guidance codes; ``cparams`` the law's parameters.
    mach, dynamic_pressure_Pa : float
        Operating point at ``t_s`` on the nominal flight of the law.
    burnout_s : float
        Burnout time of the vehicle, s.
    """

    t_s: float
    law: str
    t_on_s: float
    window_s: float
    x0: np.ndarray
    cstate: np.ndarray
    gparams: np.ndarray
    cmd0: np.ndarray
    fcs_code: int
    cparams: np.ndarray
    guid_code: int
    mach: float
    dynamic_pressure_Pa: float
    burnout_s: float
    vehicle: Vehicle = field(repr=False)


def _check_law(law: str) -> None:
    """A registered law with compiled code (the loop insertion of the confirmation is compiled)."""
    if get_law(law).fcs_code is None:
        raise ConfigError(f"the nonlinear confirmation flies compiled laws (its loop insertion is in the compiled "
                          f"loop); the {law} law has no compiled code")


def _check_channel(channel: str) -> int:
    if channel not in CHANNELS:
        raise ConfigError(f"channel must be one of {', '.join(CHANNELS)} (the loop of body axis x, y or z), "
                          f"got {channel!r}")
    return CHANNELS.index(channel)


def _default_gains(law: str) -> Any:
    from pathlib import Path

    from launchctl.flight.control import load_gains

    return load_gains(Path(__file__).resolve().parents[1] / "data" / f"gains_{law}_default.json")


def _check_window(t_s: Any, window_s: Any, burnout_s: float) -> tuple[float, float]:
    try:
        ts = float(t_s)
        w = float(window_s)
    except (TypeError, ValueError):
        raise ConfigError(f"slice time and window must be numbers in s, got {t_s!r}, {window_s!r}") from None
    if not (math.isfinite(w) and w >= MIN_WINDOW_S):
        raise ConfigError(f"window_s must be a finite time >= {MIN_WINDOW_S:g} s (about one period of the "
                          f"slowest attitude mode), got {window_s!r}")
    if not (math.isfinite(ts) and 0 < ts < burnout_s):
        raise ConfigError(f"slice time {t_s!r} s is outside the flight (0, {burnout_s:.2f}) s (lift-off to burnout)")
    if ts - w / 2 <= 0 or ts + w / 2 >= burnout_s:
        raise ConfigError(f"the window {ts:g} +- {w / 2:g} s of the slice at {ts:g} s does not fit inside the "
                          f"flight (0, {burnout_s:.2f}) s; use a shorter window_s")
    return ts, w


def _slice_inputs(t_s: float, law: str, vehicle: Vehicle | None, program: Any, gains: Any,
                  window_s: float) -> tuple[Vehicle, float, float, Any, Any]:
    """The vehicle, the checked slice time and window, the program and the law's schedule of a
    prefix (:func:`prepare_slice`, :func:`prepare_slice_estimated`; the defaults for None)."""
    from launchctl.flight.guidance import default_program

    veh = vehicle if vehicle is not None else load_vehicle()
    ts, w = _check_window(t_s, window_s, veh.burn_time_s)
    prog = program if program is not None else default_program()
    sched = gains if gains is not None else _default_gains(law)
    if getattr(sched, "law", law) != law:
        raise ConfigError(f"the gain schedule is for law {sched.law!r}, not {law!r}")
    return veh, ts, w, prog, sched


def prepare_slice(t_s: float, law: str = "pid", *, vehicle: Vehicle | None = None, program: Any = None,
                  gains: Any = None, window_s: float = 12.0, nominal: Any = None) -> SliceSetup:
    """Fly the nominal closed loop from lift-off to the start of a confirmation window.

    Parameters
    ----------
    t_s : float
        Slice time, s; the window ``t_s +- window_s / 2`` must lie inside (0, burnout).
    law : str
        ``pid`` or ``uir``.
    vehicle : Vehicle, optional
        Default: the built-in vehicle.
    program : guidance object, optional
        Default: :func:`launchctl.flight.guidance.default_program`.
    gains : GainSchedule, optional
        Default: the shipped schedule of the law (``launchctl/data/gains_<law>_default.json``).
    window_s : float
        Observation window, s.
    nominal : SimResult, optional
        The law's nominal flight (for the Mach number and dynamic pressure at ``t_s``);
        flown when not given.

    Returns
    -------
    SliceSetup
    """
    from launchctl.flight.control import compiled_kernel
    from launchctl.flight.sim import simulate

    _check_law(law)
    veh, ts, w, prog, sched = _slice_inputs(t_s, law, vehicle, program, gains, window_s)
    kern = compiled_kernel(law, sched, veh.nozzle.max_deflection_rad)
    period = 1.0 / veh.simulation.controller_rate_hz
    t_on = round(round((ts - w / 2) / period) * period, 9)
    r0 = simulate(veh, controller=kern, guidance=prog, until=t_on)
    if not r0.success or abs(r0.t[-1] - t_on) > 1e-6:
        raise ConfigError(f"the nominal {law} flight did not reach t = {t_on:g} s: {r0.message}")
    if nominal is None:
        nominal = simulate(veh, controller=kern, guidance=prog, until="burnout")
    mach = float(np.interp(ts, nominal.t, nominal["mach"]))
    qbar = float(np.interp(ts, nominal.t, nominal["dynamic_pressure_Pa"]))
    gk = prog.kernel()
    return SliceSetup(ts, law, float(t_on), w, r0.x[-1].copy(), np.asarray(r0.meta["cstate_end"]).copy(),
                      np.asarray(r0.meta["gparams_end"]).copy(), np.asarray(r0.meta["cmd_end"]).copy(),
                      int(kern.fcs_code), np.asarray(kern.cparams).copy(), int(gk.guid_code), mach, qbar,
                      float(veh.burn_time_s), veh)


@dataclass(frozen=True)
class Trial:
    """One trial (two flights) of :func:`fly_trial`.

    Attributes
    ----------
    gain, delay_s : float
        Loop-gain factor and extra delay (s) of the channel.
    stable : bool
        Growth rate < 0 and both flights reached the end of the window.
    rate_per_s : float or None
        Growth rate of the pulse response, 1/s (None if a flight stopped too early).
    frequency_rad_s : float or None
        Frequency of that mode, rad/s.
    status : str
        ``done``, the stop status of the first flight that stopped, or ``grown`` (both
        flights reached the end but the pulse response grew by more than
        :data:`GROWTH_LIMIT`: unstable, bounded by the servo's rate limit).
    t_stop_s : float
        End time of the shorter flight, s.
    search_value : float
        The value the search uses: the growth rate, or for a stopped flight a positive
        value (``max(rate, 0) + 1 / (t_stop - t_on)``).
    """

    gain: float
    delay_s: float
    stable: bool
    rate_per_s: float | None
    frequency_rad_s: float | None
    status: str
    t_stop_s: float
    search_value: float


def _small_angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Body-axis small-angle rotation (rad) from attitude ``qa`` to ``qb`` (rows, scalar first)."""
    a0, a1, a2, a3 = qa.T
    b0, b1, b2, b3 = qb.T
    e0 = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
    e1 = a0 * b1 - a1 * b0 - a2 * b3 + a3 * b2
    e2 = a0 * b2 + a1 * b3 - a2 * b0 - a3 * b1
    e3 = a0 * b3 - a1 * b2 + a2 * b1 - a3 * b0
    s = np.where(e0 >= 0, 2.0, -2.0)
    return s[:, None] * np.column_stack([e1, e2, e3])


def _check_gain_delay(gain: Any, delay_s: Any) -> tuple[float, float]:
    try:
        g = float(gain)
        d = float(delay_s)
    except (TypeError, ValueError):
        raise ConfigError(f"gain and delay_s must be numbers, got {gain!r}, {delay_s!r}") from None
    if not (math.isfinite(g) and g > 0):
        raise ConfigError(f"gain must be a finite loop-gain factor > 0, got {gain!r}")
    if not (math.isfinite(d) and d >= 0):
        raise ConfigError(f"delay_s must be a finite extra delay >= 0 s, got {delay_s!r}")
    if d > 5.0:
        raise ConfigError(f"delay_s must be at most 5 s, got {delay_s!r}")
    return g, d


def fly_trial(setup: SliceSetup, channel: str, *, gain: float = 1.0, delay_s: float = 0.0,
              pulse_rad_s: float = 1e-3, min_energy: float = 1e-3, freeze_mass: bool = True) -> Trial:
    """Fly one trial: the unperturbed and the pulsed continuation over the window.

    Parameters
    ----------
    setup : SliceSetup
        From :func:`prepare_slice`.
    channel : str
        ``x``, ``y`` or ``z``.
    gain : float
        Loop-gain factor at the channel's break point (> 0).
    delay_s : float
        Extra delay at the channel's break point, s (>= 0; resolved to 1 ms).
    pulse_rad_s : float
        Initial body-rate kick of the channel, rad/s (the search of
        :func:`confirm_margins` passes its pulse divided by ``gain`` when ``gain > 1``).
    min_energy : float
        See :func:`growth_rate`.
    freeze_mass : bool
        Freeze the mass properties and thrust at the slice time (default, like the
        frozen-time linear model); False flies them as they evolve.

    Returns
    -------
    Trial
    """
    from launchctl.flight.sim import GuidanceKernel, Kernel, simulate

    loop, g, d, ins = _trial_insertion(setup.t_on_s, channel, gain, delay_s, pulse_rad_s)
    t_end = setup.t_on_s + setup.window_s
    runs = []
    for kick in (0.0, float(pulse_rad_s)):
        x0 = setup.x0.copy()
        x0[10 + loop] += kick
        runs.append(simulate(setup.vehicle, x0=x0, t0=setup.t_on_s,
                             controller=Kernel(setup.fcs_code, setup.cparams, setup.cstate, setup.law),
                             guidance=GuidanceKernel(setup.guid_code, setup.gparams), cmd0_rad=tuple(float(v) for v in setup.cmd0),
                             until=t_end, step_s=TRIAL_STEP_S,
                             controller_rate_hz=setup.vehicle.simulation.controller_rate_hz,
                             output_rate_hz=1.0 / TRIAL_OUTPUT_S,
                             frozen_mass_time_s=setup.t_s if freeze_mass else -1.0,
                             insertion=ins))
    return _trial_from_runs(runs, g, d, setup.t_on_s, setup.window_s, setup.t_s, min_energy, pulse_rad_s)


def _trial_insertion(t_on_s: float, channel: str, gain: Any, delay_s: Any,
                     pulse_rad_s: Any) -> tuple[int, float, float, Any]:
    """Checked (loop, gain, delay, LoopInsertion) of one trial at one channel."""
    from launchctl.flight.sim import LoopInsertion

    loop = _check_channel(channel)
    g, d = _check_gain_delay(gain, delay_s)
    if not (isinstance(pulse_rad_s, int | float) and math.isfinite(pulse_rad_s) and pulse_rad_s != 0):
        raise ConfigError(f"pulse_rad_s must be a finite non-zero body rate in rad/s, got {pulse_rad_s!r}")
    gains = [1.0, 1.0, 1.0]
    gains[loop] = g
    delays = [0.0, 0.0, 0.0]
    delays[loop] = d
    return loop, g, d, LoopInsertion(t_on_s, tuple(gains), tuple(delays))  # type: ignore[arg-type]


def _trial_from_runs(runs: Sequence[Any], g: float, d: float, t_on_s: float, window_s: float, t_s: float,
                     min_energy: float, pulse: float) -> Trial:
    """The :class:`Trial` of an unpulsed and a pulsed continuation."""
    ra, rb = runs
    n = min(len(ra.t), len(rb.t))
    t_stop = float(min(ra.t_final_s, rb.t_final_s))
    status = next((r.status for r in runs if r.status != "done"), "done")
    dq = _small_angle(ra.x[:n, 6:10], rb.x[:n, 6:10])
    dw = rb.x[:n, 10:13] - ra.x[:n, 10:13]
    # the appended final record of a stopped run is off the output grid: use the grid only
    tt = ra.t[:n]
    on_grid = np.abs((tt - tt[0]) / TRIAL_OUTPUT_S - np.round((tt - tt[0]) / TRIAL_OUTPUT_S)) < 1e-6
    sel = np.nonzero(on_grid)[0]
    rate: float | None = None
    freq: float | None = None
    if len(sel) >= 60:
        est = growth_rate(tt[sel], np.hstack([dq, dw])[sel], min_energy=min_energy)
        rate, freq = est.rate_per_s, est.frequency_rad_s
    if status == "done":
        if rate is None:
            raise ConfigError(f"window {window_s:g} s is too short for a growth-rate estimate")
        grown = _amplification(tt[sel], np.hstack([dq, dw])[sel], t_on_s, window_s, pulse)
        if grown > GROWTH_LIMIT:
            # the response grew by more than GROWTH_LIMIT over the window and then stopped
            # growing: an instability that reached the servo's rate limit (a bounded limit
            # cycle the growth-rate fit sees as neutral), not a stable loop
            value = max(rate, math.log(grown) / window_s)
            return Trial(g, d, False, rate, freq, "grown", t_stop, value)
        return Trial(g, d, rate < 0, rate, freq, status, t_stop, rate)
    if status not in UNSTABLE_STATUS:
        raise ConfigError(f"trial flight stopped with status {status!r} at {t_stop:.3f} s "
                          f"(slice {t_s:g} s): {next(r.message for r in runs if r.status != 'done')}")
    value = max(rate if rate is not None else 0.0, 0.0) + 1.0 / max(t_stop - t_on_s, 1e-3)
    return Trial(g, d, False, rate, freq, status, t_stop, value)


#: A pulse response whose RMS over the last part of the window is this many times the
#: pulse is unstable whatever its fitted growth rate (see :func:`_amplification`).
GROWTH_LIMIT = 10.0
#: Fraction of the window (its end) over which :func:`_amplification` takes the RMS.
_AMP_SPAN = 1.0 / 6.0


def _amplification(t: np.ndarray, y: np.ndarray, t_on_s: float, window_s: float, pulse: float) -> float:
    """RMS of the pulse response over the last sixth of the window, over the pulse.

    ``y``: the attitude (rad) and body-rate (rad/s) differences. A loop that is unstable
    at small signal grows from the pulse until the servo's rate limit bounds it, often
    within the first second at a high loop gain; the fitted growth rate of the bounded
    oscillation is then about 0, but the response is orders of magnitude above the pulse
    that started it. A stable loop's pulse response decays below the pulse.
    """
    late = t >= t_on_s + (1.0 - _AMP_SPAN) * window_s
    if not late.any() or pulse == 0:
        return 0.0
    return float(np.sqrt(np.mean(y[late] ** 2))) / abs(pulse)


# --------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Crossing:
    """Critical value of one kind (``k_lo``, ``k_hi`` or ``delay``) of one channel.

    Attributes
    ----------
    kind : str
        ``k_lo``, ``k_hi`` or ``delay``.
    value : float or None
        Critical gain factor (geometric middle of the bracket) or extra delay (s); None
        if not found (see ``note``).
    stable_end, unstable_end : float or None
        Final bracket: the last stable and the first unstable gain (or delay).
    rate_stable, rate_unstable : float or None
        Growth rates (1/s) at the bracket ends (None for a stopped flight).
    frequency_unstable_rad_s : float or None
        Frequency (rad/s) of the growing mode at the unstable end.
    status_unstable : str
        Status of the unstable-end trial (``done`` or a stop status).
    n_flights : int
        Nonlinear flights spent (two per trial).
    trials : tuple
        (gain, delay_s, search value, status) of every trial, in order.
    note : str
        Why ``value`` is None, or a remark.
    """

    kind: str
    value: float | None
    stable_end: float | None
    unstable_end: float | None
    rate_stable: float | None
    rate_unstable: float | None
    frequency_unstable_rad_s: float | None
    status_unstable: str
    n_flights: int
    trials: tuple[tuple[float, float, float, str], ...]
    note: str = ""


def _search(setup: SliceSetup, channel: str, kind: str, *, pulse_rad_s: float, gain_tol_dB: float,
            delay_tol_s: float, gain_grid_dB: Sequence[float], delay_grid_s: Sequence[float],
            min_energy: float, freeze_mass: bool = True) -> Crossing:
    """The search of one kind at one channel with truth-feedback trials (:func:`fly_trial`)."""
    def fly(g: float, d: float, pulse: float) -> Trial:
        return fly_trial(setup, channel, gain=g, delay_s=d, pulse_rad_s=pulse, min_energy=min_energy,
                         freeze_mass=freeze_mass)

    return _search_trials(fly, kind, pulse_rad_s=pulse_rad_s, gain_tol_dB=gain_tol_dB, delay_tol_s=delay_tol_s,
                          gain_grid_dB=gain_grid_dB, delay_grid_s=delay_grid_s)




def _job(args: tuple[Any, ...]) -> tuple[tuple[float, str, str, str], Crossing, float]:
    setup, channel, kind, opts = args
    t0 = time.perf_counter()
    c = _search(setup, channel, kind, **opts)
    return (setup.t_s, setup.law, channel, kind), c, time.perf_counter() - t0


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------
def _db(k: float | None, sign: float) -> float | None:
    return None if k is None else sign * 20.0 * math.log10(k)



@dataclass(frozen=True)
class ConfirmationRow:
    """Nonlinear critical gains and delay of one slice, law and channel.

    Attributes
    ----------
    t_s : float
        Slice time, s (window ``t_on_s`` to ``t_on_s + window_s``).
    law, channel : str
        Control law and channel.
    mach, dynamic_pressure_Pa : float
        Operating point at ``t_s`` (nominal flight of the law).
    k_lo, k_hi : float or None
        Critical loop-gain factors below and above 1 (None: not found or not searched).
    k_lo_dB, k_hi_dB : float or None
        The same as positive dB of gain reduction / increase.
    d_crit_s : float or None
        Critical extra delay, s.
    k_lo_search, k_hi_search, delay_search : Crossing or None
        The searches (brackets, growth rates at the bracket ends, flights, notes).
    """

    t_s: float
    t_on_s: float
    window_s: float
    law: str
    channel: str
    mach: float
    dynamic_pressure_Pa: float
    k_lo_search: Crossing | None
    k_hi_search: Crossing | None
    delay_search: Crossing | None

    @property
    def k_lo(self) -> float | None:
        return self.k_lo_search.value if self.k_lo_search else None

    @property
    def k_hi(self) -> float | None:
        return self.k_hi_search.value if self.k_hi_search else None

    @property
    def d_crit_s(self) -> float | None:
        return self.delay_search.value if self.delay_search else None

    @property
    def k_lo_dB(self) -> float | None:
        return _db(self.k_lo, -1.0)

    @property
    def k_hi_dB(self) -> float | None:
        return _db(self.k_hi, 1.0)

    @property
    def n_flights(self) -> int:
        return sum(c.n_flights for c in (self.k_lo_search, self.k_hi_search, self.delay_search) if c)

    @property
    def notes(self) -> list[str]:
        return [f"{c.kind}: {c.note}" for c in (self.k_lo_search, self.k_hi_search, self.delay_search)
                if c and c.note]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no NaN: None).

        Returns
        -------
        dict
            The row's fields and derived values (``k_lo``, ``k_lo_dB``, ``k_hi``, ``k_hi_dB``,
            ``d_crit_s``, ``n_flights``, ``notes``), and each search as ``<kind>_search``
            (the :class:`Crossing`'s fields, its trials as dicts of ``gain``, ``delay_s``,
            ``value``, ``status``; None when not searched).
        """
        d: dict[str, Any] = {"t_s": self.t_s, "t_on_s": self.t_on_s, "window_s": self.window_s, "law": self.law,
                             "channel": self.channel, "mach": self.mach,
                             "dynamic_pressure_Pa": self.dynamic_pressure_Pa,
                             "k_lo": self.k_lo, "k_lo_dB": self.k_lo_dB, "k_hi": self.k_hi,
                             "k_hi_dB": self.k_hi_dB, "d_crit_s": self.d_crit_s,
                             "n_flights": self.n_flights, "notes": self.notes}
        for nm, c in (("k_lo", self.k_lo_search), ("k_hi", self.k_hi_search), ("delay", self.delay_search)):
            if c is None:
                d[f"{nm}_search"] = None
                continue
            cd = asdict(c)
            cd["trials"] = [{"gain": g, "delay_s": dl, "value": v, "status": s} for g, dl, v, s in c.trials]
            d[f"{nm}_search"] = cd
        return json_safe(d)


@dataclass
class ConfirmationResult:
    """All rows of a confirmation, with the settings and timing in ``meta``."""

    rows: list[ConfirmationRow]
    meta: dict[str, Any] = field(default_factory=dict)

    def row(self, t_s: float, law: str, channel: str) -> ConfirmationRow:
        """The row of a slice (nearest time), law and channel.

        Parameters
        ----------
        t_s : float
            Slice time, s (the row nearest in time is returned).
        law : str
            Control law.
        channel : str
            ``x``, ``y`` or ``z``.

        Returns
        -------
        ConfirmationRow
            The row of that law and channel whose ``t_s`` is nearest.

        Raises
        ------
        ConfigError
            When there is no row for the law and channel.
        """
        cand = [r for r in self.rows if r.law == law and r.channel == channel]
        if not cand:
            raise ConfigError(f"no row for law {law!r}, channel {channel!r}")
        return min(cand, key=lambda r: abs(r.t_s - t_s))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no NaN: None).

        Returns
        -------
        dict
            ``kind`` (``launchctl.margin_confirmation``), ``version`` (1), ``meta`` and
            ``rows`` (:meth:`ConfirmationRow.to_dict` each).
        """
        return json_safe({"kind": "launchctl.margin_confirmation", "version": 1, "meta": self.meta,
                       "rows": [r.to_dict() for r in self.rows]})

    def table(self) -> str:
        """A plain-text table (one line per row).

        Returns
        -------
        str
            A header line, then per row: time (s), Mach, dynamic pressure (kPa), law,
            channel, ``k_lo`` and its dB, ``k_hi`` and its dB, ``d_crit_s`` (s), flights and
            the notes (``-`` for a value not found).
        """
        def f(v: float | None, fmt: str) -> str:
            return format(v, fmt) if v is not None else "-"

        lines = [f"{'t_s':>7} {'Mach':>5} {'q_kPa':>6} {'law':>4} {'ch':>2} {'k_lo':>6} {'dB':>5} "
                 f"{'k_hi':>7} {'dB':>5} {'d_crit_s':>8} {'flights':>7}"]
        for r in self.rows:
            lines.append(f"{r.t_s:7.2f} {r.mach:5.2f} {r.dynamic_pressure_Pa / 1e3:6.1f} {r.law:>4} {r.channel:>2} "
                         f"{f(r.k_lo, '6.3f'):>6} {f(r.k_lo_dB, '5.2f'):>5} {f(r.k_hi, '7.2f'):>7} "
                         f"{f(r.k_hi_dB, '5.1f'):>5} {f(r.d_crit_s, '8.3f'):>8} {r.n_flights:7d}"
                         + ("  " + "; ".join(r.notes) if r.notes else ""))
        return "\n".join(lines)


# --------------------------------------------------------------------------------------
# Slice times
# --------------------------------------------------------------------------------------
def default_confirmation_times(path_or_nominal: Any = None, extra_s: Sequence[float] = (60.0, 115.0)) -> list[float]:
    """Ma 1, max q and two more slices (default near 60 s and 115 s).

    Parameters
    ----------
    path_or_nominal : LinearPath, SimResult or None
        A :class:`launchctl.linear.linearize.LinearPath`: its slice with the Mach number nearest
        to 1, its slice of the largest dynamic pressure, and its slices nearest to
        ``extra_s``. A nominal flight (:class:`launchctl.flight.sim.SimResult`): the first
        output time with Mach >= 1, the time of the largest dynamic pressure and
        ``extra_s``. None: the nominal PID flight of the built-in vehicle.
    extra_s : sequence of float
        The other slice times, s.

    Returns
    -------
    list of float
        Sorted slice times, s (duplicates removed).
    """
    from launchctl.flight.sim import SimResult
    from launchctl.linear.linearize import LinearPath

    if path_or_nominal is None:
        from launchctl.flight.guidance import default_program, fly_nominal

        path_or_nominal = fly_nominal(default_program(), load_vehicle(), "pid", _default_gains("pid"))
    if isinstance(path_or_nominal, LinearPath):
        if not path_or_nominal.slices:
            raise ConfigError("default_confirmation_times: the linear path has no slices")
        ts = np.array([float(s.data["t_s"]) for s in path_or_nominal.slices])
        mach = np.array([float(s.data["mach"]) for s in path_or_nominal.slices])
        q = np.array([float(s.data["dynamic_pressure_Pa"]) for s in path_or_nominal.slices])
        times = [ts[int(np.argmin(np.abs(mach - 1.0)))], ts[int(np.argmax(q))]]
        times += [ts[int(np.argmin(np.abs(ts - float(e))))] for e in extra_s]
    elif isinstance(path_or_nominal, SimResult):
        r = path_or_nominal
        m = r["mach"]
        k = np.nonzero((m[:-1] < 1) & (m[1:] >= 1))[0]
        if not len(k):
            raise ConfigError("default_confirmation_times: the flight never reaches Mach 1")
        times = [float(r.t[k[0] + 1]), float(r.t[int(np.argmax(r["dynamic_pressure_Pa"]))])]
        times += [float(e) for e in extra_s]
    else:
        raise ConfigError("default_confirmation_times needs a LinearPath, a SimResult or None, "
                          f"got {type(path_or_nominal).__name__}")
    return sorted({round(float(t), 6) for t in times})


# --------------------------------------------------------------------------------------
# The confirmation
# --------------------------------------------------------------------------------------
def _check_search_settings(pulse_rad_s: Any, gain_tol_dB: Any, delay_tol_s: Any, gain_grid_dB: Sequence[float],
                           delay_grid_s: Sequence[float]) -> None:
    """ConfigError for a non-positive pulse or tolerance, or a bad search grid."""
    for nm, v in (("pulse_rad_s", pulse_rad_s), ("gain_tol_dB", gain_tol_dB), ("delay_tol_s", delay_tol_s)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{nm} must be a finite number > 0, got {v!r}")
    for nm, grid in (("gain_grid_dB", gain_grid_dB), ("delay_grid_s", delay_grid_s)):
        g = np.asarray(grid, dtype=float)
        if g.ndim != 1 or not len(g) or not np.all(np.isfinite(g)) or np.any(g <= 0) or np.any(np.diff(g) <= 0):
            raise ConfigError(f"{nm} must be increasing positive numbers, got {list(grid)!r}")
    if max(delay_grid_s) > 5.0:
        raise ConfigError("delay_grid_s must stay at or below 5 s")


def confirm_margins(times: Sequence[float] | None = None, *, laws: Sequence[str] = LAWS,
                    channels: Sequence[str] = ("x", "y"), kinds: Sequence[str] = KINDS,
                    vehicle: Vehicle | None = None, program: Any = None,
                    gains: dict[str, Any] | None = None, window_s: float = 12.0,
                    pulse_rad_s: float = 1e-3, gain_tol_dB: float = 0.1, delay_tol_s: float = 0.002,
                    gain_grid_dB: Sequence[float] = GAIN_GRID_DB, delay_grid_s: Sequence[float] = DELAY_GRID_S,
                    min_energy: float = 1e-3, freeze_mass: bool = True, workers: int = 2,
                    path: Any = None, progress: Any = None) -> ConfirmationResult:
    """Critical loop gains and extra delay of the nonlinear 6DoF (see the module docstring).

    Parameters
    ----------
    times : sequence of float, optional
        Slice times, s. Default: :func:`default_confirmation_times` of ``path`` (or of the
        nominal PID flight).
    laws : sequence of str
        ``pid`` and/or ``uir``.
    channels : sequence of str
        ``x``, ``y`` and/or ``z``.
    kinds : sequence of str
        ``k_lo``, ``k_hi`` and/or ``delay``.
    vehicle, program
        As in :func:`prepare_slice`.
    gains : dict, optional
        Gain schedule per law; default: the shipped schedules.
    window_s : float
        Observation window, s.
    pulse_rad_s : float
        Body-rate pulse, rad/s.
    gain_tol_dB, delay_tol_s : float
        Widths of the final brackets, dB and s.
    gain_grid_dB, delay_grid_s : sequence of float
        Coarse search grids (dB of gain change, s of delay).
    min_energy : float
        See :func:`growth_rate`.
    freeze_mass : bool
        See :func:`fly_trial`.
    workers : int
        Worker processes (1: this process).
    path : LinearPath, optional
        For the default slice times.
    progress : callable, optional
        ``progress(done, total)`` after each search (the command line's progress bar,
        :class:`launchctl.progress.Steps`).

    Returns
    -------
    ConfirmationResult
        One row per slice, law and channel (in that order).
    """
    from launchctl.flight.guidance import default_program

    t_start = time.perf_counter()
    laws = list(laws)
    channels = list(channels)
    kinds = list(kinds)
    _check_confirm_settings(laws, channels, kinds, workers)
    _check_search_settings(pulse_rad_s, gain_tol_dB, delay_tol_s, gain_grid_dB, delay_grid_s)
    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    if times is None:
        times = default_confirmation_times(path) if path is not None else None
    if gains is not None and not isinstance(gains, dict):
        raise ConfigError(f"gains must map a law (pid, uir) to its GainSchedule, got {type(gains).__name__}")
    scheds = {lw: gains[lw] if gains is not None and gains.get(lw) is not None else _default_gains(lw)
              for lw in laws}
    ts_list, setups = _slice_setups(times, laws, scheds, veh, prog, window_s)
    opts = {"pulse_rad_s": float(pulse_rad_s), "gain_tol_dB": float(gain_tol_dB), "delay_tol_s": float(delay_tol_s),
            "gain_grid_dB": tuple(float(v) for v in gain_grid_dB), "delay_grid_s": tuple(float(v) for v in delay_grid_s),
            "min_energy": float(min_energy), "freeze_mass": bool(freeze_mass)}
    # the longest searches first (k_hi walks the furthest on its grid)
    order = {"k_hi": 0, "delay": 1, "k_lo": 2}
    jobs = [(setups[(t, lw)], c, k, opts) for k in sorted(kinds, key=order.__getitem__)
            for t in ts_list for lw in laws for c in channels]
    out, busy = _run_jobs(jobs, workers, progress)
    return _confirmation_result(setups, out, ts_list, laws, channels, kinds, opts, float(window_s), veh, int(workers),
                                time.perf_counter() - t_start, busy)


def _confirmation_result(setups: dict[tuple[float, str], SliceSetup], out: dict[tuple[float, str, str, str], Crossing],
                         ts_list: list[float], laws: list[str], channels: list[str], kinds: list[str],
                         opts: dict[str, Any], window_s: float, veh: Vehicle, workers: int, wall_time_s: float,
                         busy: float) -> ConfirmationResult:
    """The rows (per slice, law and channel, in that order) and the settings of
    :func:`confirm_margins` from its crossings ``out``."""
    rows = []
    for t in ts_list:
        for lw in laws:
            s = setups[(t, lw)]
            for c in channels:
                rows.append(ConfirmationRow(t, s.t_on_s, s.window_s, lw, c, s.mach, s.dynamic_pressure_Pa,
                                            out.get((t, lw, c, "k_lo")), out.get((t, lw, c, "k_hi")),
                                            out.get((t, lw, c, "delay"))))
    meta = {"window_s": window_s, "pulse_rad_s": opts["pulse_rad_s"], "gain_tol_dB": opts["gain_tol_dB"],
            "delay_tol_s": opts["delay_tol_s"], "gain_grid_dB": list(opts["gain_grid_dB"]),
            "delay_grid_s": list(opts["delay_grid_s"]), "min_energy": opts["min_energy"],
            "freeze_mass": opts["freeze_mass"],
            "trial_step_s": TRIAL_STEP_S, "controller_rate_hz": float(veh.simulation.controller_rate_hz),
            "workers": workers, "wall_time_s": wall_time_s, "job_time_s": busy,
            "n_flights": sum(r.n_flights for r in rows), "vehicle": veh.name, "config_hash": veh.config_hash(),
            "laws": laws, "channels": channels, "kinds": kinds, "times_s": ts_list,
            "method": "difference of a pulsed and an unpulsed continuation; matrix-pencil growth rate; "
                      "coarse grid then Brent on the growth rate"}
    return ConfirmationResult(rows, meta)


def _check_confirm_settings(laws: list[str], channels: list[str], kinds: list[str], workers: Any) -> None:
    """ConfigError for an unknown law, channel or kind, an empty list of them, or a bad
    worker count (:func:`confirm_margins`)."""
    for lw in laws:
        _check_law(lw)
    for c in channels:
        _check_channel(c)
    for k in kinds:
        if k not in KINDS:
            raise ConfigError(f"kind must be one of {', '.join(KINDS)}, got {k!r}")
    if not laws or not channels or not kinds:
        raise ConfigError("laws, channels and kinds must not be empty")
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")


def _nominal_flights(veh: Vehicle, prog: Any, scheds: dict[str, Any]) -> dict[str, Any]:
    """The nominal flight to burnout of each law's schedule in ``scheds`` (ConfigError when
    one fails)."""
    from launchctl.flight.control import compiled_kernel
    from launchctl.flight.sim import simulate

    nominals = {}
    for lw, sched in scheds.items():
        kern = compiled_kernel(lw, sched, veh.nozzle.max_deflection_rad)
        nominals[lw] = simulate(veh, controller=kern, guidance=prog, until="burnout")
        if not nominals[lw].success:
            raise ConfigError(f"the nominal {lw} flight failed: {nominals[lw].message}")
    return nominals


def _slice_setups(times: Sequence[float] | None, laws: list[str], scheds: dict[str, Any], veh: Vehicle, prog: Any,
                  window_s: float) -> tuple[list[float], dict[tuple[float, str], SliceSetup]]:
    """The slice times of :func:`confirm_margins` (default: of the first law's nominal flight)
    and the prefix of every (slice, law), flown from the laws' nominal flights."""
    nominals = _nominal_flights(veh, prog, scheds)
    if times is None:
        times = default_confirmation_times(nominals[laws[0]])
    ts_list = [float(t) for t in times]
    for t in ts_list:
        _check_window(t, window_s, veh.burn_time_s)
    setups = {(t, lw): prepare_slice(t, lw, vehicle=veh, program=prog, gains=scheds[lw], window_s=window_s,
                                     nominal=nominals[lw]) for t in ts_list for lw in laws}
    return ts_list, setups


def _run_jobs(jobs: list[tuple[Any, ...]], workers: int,
              progress: Any) -> tuple[dict[tuple[float, str, str, str], Crossing], float]:
    """Every search job of :func:`confirm_margins` (in this process, or in ``workers``
    processes): the crossings by (t_s, law, channel, kind) and the summed job time, s;
    ``progress(done, total)`` after each."""
    out: dict[tuple[float, str, str, str], Crossing] = {}
    busy = 0.0
    def done_one() -> None:
        if progress is not None:
            progress(len(out), len(jobs))

    if workers == 1:
        for j in jobs:
            key, cr, el = _job(j)
            out[key] = cr
            busy += el
            done_one()
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        methods = multiprocessing.get_all_start_methods()
        from launchctl.lifeline import pool_context

        ctx = pool_context("forkserver" if "forkserver" in methods else "spawn")  # dies with this process
        with ProcessPoolExecutor(int(workers), mp_context=ctx, initializer=_worker_init) as ex:
            for key, cr, el in ex.map(_job, jobs):
                out[key] = cr
                busy += el
                done_one()
    return out, busy


def main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - measurement helper
    """Run the default confirmation and print the table and the wall time.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``): ``--workers`` (default 2),
        ``--window`` (trial window, s; default 12) and ``--json`` (a file to write the
        result to).

    Returns
    -------
    int
        The exit status, 0.
    """
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--window", type=float, default=12.0)
    ap.add_argument("--json", default="")
    a = ap.parse_args(argv)
    res = confirm_margins(workers=a.workers, window_s=a.window)
    print(res.table())
    print(f"wall time {res.meta['wall_time_s']:.1f} s, {res.meta['n_flights']} flights, "
          f"job time {res.meta['job_time_s']:.1f} s, workers {a.workers}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res.to_dict(), fh, indent=1, allow_nan=False)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())


# --------------------------------------------------------------------------------------
# The same search flown on the sensors (estimating flight computer)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EstimatedSliceSetup:
    """The prefix of :func:`prepare_slice_estimated`: flown on the estimating flight computer.

    Attributes
    ----------
    t_s, law, t_on_s, window_s : float, str, float, float
        As in :class:`SliceSetup`.
    seed : int
        Seed of the sensors (:class:`launchctl.flight.flight_computer.EstimatingFlightComputer`).
    x0, gparams, cmd0 : numpy.ndarray
        State, guidance state and held command (rad) at ``t_on_s``.
    guid_code : int
        Compiled guidance code.
    hook : EstimatingFlightComputer
        The flight computer at ``t_on_s`` (sensor random state, bias random walk, filter
        state and covariance, the law's state, the truth delay line). Never flown
        itself: every continuation flies a deep copy.
    attitude_error_deg : numpy.ndarray (3,)
        Estimated minus true attitude (body-axis small angles, deg) at the last
        flight-computer tick of the prefix.
    rate_error_degps : numpy.ndarray (3,)
        Estimated minus true body rates (deg/s) at that tick.
    """

    t_s: float
    law: str
    t_on_s: float
    window_s: float
    seed: int
    x0: np.ndarray
    gparams: np.ndarray
    cmd0: np.ndarray
    guid_code: int
    hook: Any = field(repr=False)
    attitude_error_deg: np.ndarray = field(repr=False)
    rate_error_degps: np.ndarray = field(repr=False)
    vehicle: Vehicle = field(repr=False)

    def copy_hook(self) -> Any:
        """A deep copy of the flight computer at ``t_on_s`` (the vehicle is shared, not copied).

        Returns
        -------
        EstimatingFlightComputer
            A copy of ``hook`` to fly one continuation.
        """
        import copy

        return copy.deepcopy(self.hook, memo={id(self.vehicle): self.vehicle})


def prepare_slice_estimated(t_s: float, law: str = "pid", *, seed: int = 1, vehicle: Vehicle | None = None,
                            program: Any = None, gains: Any = None,
                            window_s: float = 12.0) -> EstimatedSliceSetup:
    """Fly the nominal loop on the estimating flight computer from lift-off to ``t_on``.

    Like :func:`prepare_slice` (same ``t_on = t_s - window_s / 2`` on a flight-computer
    tick, guidance active, no plant disturbances), but the flight computer is
    :class:`launchctl.flight.flight_computer.EstimatingFlightComputer` (seeded gyros and
    attitude sensor, MEKF, the law on the estimate) instead of the compiled law on the
    true state.

    Parameters
    ----------
    t_s : float
        Slice time, s.
    law : str
        ``pid`` or ``uir``.
    seed : int
        Sensor seed (>= 0).
    vehicle, program, gains, window_s
        As in :func:`prepare_slice`.

    Returns
    -------
    EstimatedSliceSetup
    """
    from launchctl.flight.control import make_controller
    from launchctl.flight.flight_computer import EstimatingFlightComputer
    from launchctl.flight.sensors import rotation_error
    from launchctl.flight.sim import simulate

    _check_law(law)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    veh, ts, w, prog, sched = _slice_inputs(t_s, law, vehicle, program, gains, window_s)
    rate_hz = veh.simulation.controller_rate_hz
    if abs(veh.sensors.gyro_rate_hz - rate_hz) > 1e-9 * rate_hz:
        raise ConfigError(f"the estimating flight computer runs at the gyro rate ({veh.sensors.gyro_rate_hz:g} Hz), "
                          f"which must equal the flight-computer rate ({rate_hz:g} Hz)")
    period = 1.0 / rate_hz
    t_on = round(round((ts - w / 2) / period) * period, 9)
    ctrl = make_controller(law, sched, veh.nozzle.max_deflection_rad)
    hook = EstimatingFlightComputer(veh, ctrl, int(seed), record=False)
    r0 = simulate(veh, controller=hook, guidance=prog, until=t_on)
    if not r0.success or abs(r0.t[-1] - t_on) > 1e-6:
        raise ConfigError(f"the {law} flight on the estimating flight computer did not reach t = {t_on:g} s: "
                          f"{r0.message}")
    est = hook.est
    if est is None or not hook._truth:  # (the hook has run at least once)
        raise ConfigError("the estimating flight computer did not run before t_on")
    q_true, w_true = hook._truth[-1]
    att = np.degrees(rotation_error(q_true, est.q))
    rate = np.degrees(est.omega - w_true)
    gk = prog.kernel()
    return EstimatedSliceSetup(ts, law, float(t_on), w, int(seed), r0.x[-1].copy(),
                               np.asarray(r0.meta["gparams_end"]).copy(), np.asarray(r0.meta["cmd_end"]).copy(),
                               int(gk.guid_code), hook, np.asarray(att, dtype=float), np.asarray(rate, dtype=float),
                               veh)


def _continue_estimated(setup: EstimatedSliceSetup, x0: np.ndarray, insertion: Any, *,
                        freeze_mass: bool = True) -> Any:
    """One continuation from ``t_on`` over the window, on a deep copy of the flight computer."""
    from launchctl.flight.sim import GuidanceKernel, simulate

    return simulate(setup.vehicle, x0=x0, t0=setup.t_on_s, controller=setup.copy_hook(),
                    guidance=GuidanceKernel(setup.guid_code, setup.gparams),
                    cmd0_rad=tuple(float(v) for v in setup.cmd0), until=setup.t_on_s + setup.window_s,
                    step_s=TRIAL_STEP_S, controller_rate_hz=setup.vehicle.simulation.controller_rate_hz,
                    output_rate_hz=1.0 / TRIAL_OUTPUT_S, frozen_mass_time_s=setup.t_s if freeze_mass else -1.0,
                    insertion=insertion)


def fly_trial_estimated(setup: EstimatedSliceSetup, channel: str, *, gain: float = 1.0, delay_s: float = 0.0,
                        pulse_rad_s: float = 1e-3, min_energy: float = 1e-3, freeze_mass: bool = True) -> Trial:
    """:func:`fly_trial` on the estimating flight computer.

    The two continuations (unpulsed and pulsed) each fly a deep copy of
    ``setup.hook``: both start from the same filter state and draw the same sensor
    noise sequence, so their difference is the pulse response of the loop through
    the sensors and the filter, without the noise (to first order). The insertion acts
    on the hook's commands like on the compiled law's.

    Parameters
    ----------
    setup : EstimatedSliceSetup
        From :func:`prepare_slice_estimated`.
    channel, gain, delay_s
        As in :func:`fly_trial`.
    pulse_rad_s : float
        Initial body-rate kick of the channel, rad/s.
    min_energy : float
        See :func:`growth_rate`.
    freeze_mass : bool
        Freeze the mass properties and thrust at the slice time (default); False flies
        them as they evolve.

    Returns
    -------
    Trial
        The two continuations' growth rate, frequency, status and search value.
    """
    loop, g, d, ins = _trial_insertion(setup.t_on_s, channel, gain, delay_s, pulse_rad_s)
    runs = []
    for kick in (0.0, float(pulse_rad_s)):
        x0 = setup.x0.copy()
        x0[10 + loop] += kick
        runs.append(_continue_estimated(setup, x0, ins, freeze_mass=freeze_mass))
    return _trial_from_runs(runs, g, d, setup.t_on_s, setup.window_s, setup.t_s, min_energy, pulse_rad_s)


def _search_trials(fly: Callable[[float, float, float], Trial], kind: str, *, pulse_rad_s: float,
                   gain_tol_dB: float, delay_tol_s: float, gain_grid_dB: Sequence[float],
                   delay_grid_s: Sequence[float]) -> Crossing:
    """Bracket and refine the critical value of ``kind`` with any trial flyer ``fly(gain, delay_s, pulse)``.

    The pulse is scaled by 1/k above k = 1 (the nozzle motion stays as small as at k = 1,
    far from the servo rate limit, so the trial sees the small-signal loop); delays are
    searched on the 1 ms integration grid.
    """
    if kind not in KINDS:
        raise ConfigError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    trials: dict[float, Trial] = {}
    flown: dict[tuple[float, float], Trial] = {}

    def to_gd(u: float) -> tuple[float, float]:
        if kind == "k_lo":
            return 10.0 ** (-u / 20.0), 0.0
        if kind == "k_hi":
            return 10.0 ** (u / 20.0), 0.0
        return 1.0, round(u / TRIAL_STEP_S) * TRIAL_STEP_S

    def fn(u: float) -> float:
        g, d = to_gd(u)
        if (g, d) not in flown:
            flown[(g, d)] = fly(g, d, pulse_rad_s / max(g, 1.0))
        trials[u] = flown[(g, d)]
        return trials[u].search_value

    grid = gain_grid_dB if kind != "delay" else delay_grid_s
    tol = gain_tol_dB if kind != "delay" else delay_tol_s
    res = find_crossing(fn, grid, tol)
    log = tuple((tr.gain, tr.delay_s, tr.search_value, tr.status) for tr in flown.values())

    def val(u: float | None) -> float | None:
        if u is None:
            return None
        g, d = to_gd(u)
        return g if kind != "delay" else d

    def rate(u: float | None) -> float | None:
        return None if u is None else trials[u].rate_per_s

    note = res.note
    if res.u_crit is None and res.u_stable is not None and res.u_unstable is None:
        lim = val(res.u_stable)
        note = {"k_lo": f"stable down to k = {lim:.4g}", "k_hi": f"stable up to k = {lim:.4g}",
                "delay": f"stable up to an extra delay of {lim:.4g} s"}[kind]
    un = trials[res.u_unstable] if res.u_unstable is not None else None
    return Crossing(kind, val(res.u_crit), val(res.u_stable), val(res.u_unstable), rate(res.u_stable),
                    rate(res.u_unstable), un.frequency_rad_s if un is not None else None,
                    un.status if un is not None else "", 2 * len(flown), log, note)


def critical_gain_estimated(t_s: float, law: str, channel: str, kind: str = "k_lo", *, seed: int = 1,
                            vehicle: Vehicle | None = None, program: Any = None, gains: Any = None,
                            window_s: float = 12.0, pulse_rad_s: float = 1e-3, gain_tol_dB: float = 0.1,
                            delay_tol_s: float = 0.002, gain_grid_dB: Sequence[float] = GAIN_GRID_DB,
                            delay_grid_s: Sequence[float] = DELAY_GRID_S, min_energy: float = 1e-3,
                            freeze_mass: bool = True, setup: EstimatedSliceSetup | None = None) -> Crossing:
    """Critical loop gain (or extra delay) of one channel flown on the estimating flight computer.

    The search of :func:`confirm_margins` (coarse grid, then Brent on the growth rate of
    the pulse response, same defaults), with the flight computer of the real flight,
    :class:`launchctl.flight.flight_computer.EstimatingFlightComputer` (gyros, attitude sensor,
    MEKF, the law on the estimate), in place of the compiled law on the true state.
    What differs from the truth-feedback search, and how much it moves the critical gain
    (measured at max q for several seeds): the module docstring, section *Flown on the
    sensors*.

    Parameters
    ----------
    t_s, law, seed, vehicle, program, gains, window_s
        As in :func:`prepare_slice_estimated` (``gains``: the law's schedule).
    channel : str
        ``x``, ``y`` or ``z``.
    kind : str
        ``k_lo`` (default), ``k_hi`` or ``delay``.
    pulse_rad_s, gain_tol_dB, delay_tol_s, gain_grid_dB, delay_grid_s, min_energy, freeze_mass
        As in :func:`confirm_margins`.
    setup : EstimatedSliceSetup, optional
        A prefix from :func:`prepare_slice_estimated` to reuse (then ``t_s``, ``law``,
        ``seed``, ``vehicle``, ``program``, ``gains`` and ``window_s`` must match it;
        ``t_s``, ``law``, ``seed`` and ``window_s`` are checked).

    Returns
    -------
    Crossing
        As the truth-feedback search's (``value``: the critical gain factor or extra
        delay; the bracket, growth rates and flights).
    """
    _check_law(law)
    _check_channel(channel)
    if kind not in KINDS:
        raise ConfigError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    _check_search_settings(pulse_rad_s, gain_tol_dB, delay_tol_s, gain_grid_dB, delay_grid_s)
    if setup is None:
        setup = prepare_slice_estimated(t_s, law, seed=seed, vehicle=vehicle, program=program, gains=gains,
                                        window_s=window_s)
    elif not isinstance(setup, EstimatedSliceSetup):
        raise ConfigError(f"setup must be an EstimatedSliceSetup, got {type(setup).__name__}")
    elif (setup.law != law or setup.seed != seed or abs(setup.t_s - float(t_s)) > 1e-9
          or abs(setup.window_s - float(window_s)) > 1e-9):
        raise ConfigError(f"setup is for t_s = {setup.t_s:g} s, law {setup.law}, seed {setup.seed}, window "
                          f"{setup.window_s:g} s; asked for {t_s!r}, {law!r}, {seed!r}, {window_s!r}")
    su = setup

    def fly(g: float, d: float, pulse: float) -> Trial:
        return fly_trial_estimated(su, channel, gain=g, delay_s=d, pulse_rad_s=pulse, min_energy=min_energy,
                                   freeze_mass=freeze_mass)

    with _single_thread_blas():
        return _search_trials(fly, kind, pulse_rad_s=float(pulse_rad_s), gain_tol_dB=float(gain_tol_dB),
                              delay_tol_s=float(delay_tol_s), gain_grid_dB=[float(v) for v in gain_grid_dB],
                              delay_grid_s=[float(v) for v in delay_grid_s])
