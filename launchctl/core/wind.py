"""Wind models: steady profile, discrete gust, shear and Dryden turbulence.

Pure numerical core (numpy/scipy/math only).

Frames and sign conventions
---------------------------
Earth frame ``E``: flat, origin at the pad, Z up (geometric altitude), Y downrange,
X cross-range. Every wind here is the velocity of the air with respect to the earth
(the direction the air moves *toward*, not the meteorological "from" direction).
The horizontal direction is an azimuth ``az`` measured in the X-Y plane from +Y
toward +X::

    w_E = speed * (sin(az), cos(az), 0)

so ``az = 0`` blows toward +Y (a tailwind for a vehicle pitching over downrange)
and ``az = pi/2`` blows toward +X (a crosswind).

Steady profile
--------------
``speed(h) = peak_speed_mps * wind_profile_shape(h)``. The shape is modelled on the
scalar wind-speed envelopes of NASA/MSFC launch-vehicle design practice (the
"synthetic wind profile" of the MSFC terrestrial-environment criteria handbooks,
e.g. NASA-HDBK-1001 / NASA TM-4511, whose 95th-percentile scalar wind envelope for
Cape Canaveral/KSC peaks at roughly 60-75 m/s near 11-12 km): a modest surface wind,
a steady build-up through the troposphere to the jet-stream maximum at 10-12 km,
then a fall-off through the lower stratosphere. It is a smooth analytic stand-in, not
a reproduction of any tabulated envelope::

    s(h) = s0 + (1 - s0) * sin^2(pi h / (2 h_peak))     0 <= h <= h_peak
    s(h) = exp(-((h - h_peak) / w)^2)                   h > h_peak

with ``s0 = 0.15`` (ground), ``h_peak = 11 km`` (default), ``w = 7.5 km``
(s = 0.03 at 25 km, 0.002 at 30 km). ``s`` is C1 (zero slope at the ground and at the
peak) and equals 1 only at ``h_peak``. Below ground the ground value is held. The
default peak speed is ``DEFAULT_PEAK_WIND_MPS = 50 m/s`` -- a moderate design value,
below the ~60-75 m/s 95th-percentile envelope; pass the envelope value for design
cases.

Discrete gust and shear
-----------------------
``one_minus_cos_gust``: the MIL-F-8785C discrete gust ``v = (V_m/2)(1 - cos(pi x/d_m))``
for ``0 <= x <= 2 d_m`` (zero outside), with ``x`` the distance travelled into the gust.
For a vehicle climbing through a gust layer ``x = alt - start_alt`` and
``length_m = d_m`` (gust half-length: the gust peaks at ``start + d_m`` and the layer
is ``2 d_m`` thick). ``linear_shear``: a speed increment ramping linearly from 0 at
``base_alt_m`` to ``delta_speed_mps`` at ``base_alt_m + depth_m`` and held above.
Both return scalar speeds (apply a direction with :func:`horizontal_direction_E`).

Dryden turbulence
-----------------
MIL-F-8785C forms (the ones also used by MIL-HDBK-1797's Dryden model with the
``L_v``/``L_w`` of this form), as functions of the temporal frequency ``omega = V Omega``
(rad/s) for a vehicle flying at airspeed ``V`` through frozen turbulence::

    Phi_u(w) = sigma^2 (2 L / (pi V)) / (1 + (L w / V)^2)                    longitudinal
    Phi_v(w) = sigma^2 (L / (pi V)) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2  lateral

**PSD convention: one-sided in angular frequency**, i.e. ``integral_0^inf Phi dw =
sigma^2`` (checked in the tests). A one-sided PSD in Hz is ``2 pi Phi``; the two-sided
density in rad/s is ``Phi / 2``.

Shaping filters (driven by unit-intensity white noise, see below)::

    H_u(s) = sigma sqrt(2 L / (pi V)) / (1 + L s / V)
    H_v(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) L s / V) / (1 + L s / V)^2

give ``Phi(w) = |H(j w)|^2`` exactly when the driving white noise ``n(t)`` has a
one-sided PSD of 1 in rad/s, i.e. autocorrelation ``E[n(t) n(t+tau)] = pi delta(tau)``
(intensity ``q = pi``; "unit" refers to the one-sided PSD level, not the intensity).
In discrete time such noise held over a step ``dt`` has variance ``q / dt = pi / dt``.

:class:`DrydenTurbulence` discretises the filters in one of two ways:

* ``method="exact"`` (default): the exact sampled-data equivalent of the continuous
  stochastic system, ``x_{k+1} = F x_k + w_k``, ``F = expm(A dt)``,
  ``Cov(w_k) = Q_d = integral_0^dt e^{As} B q B^T e^{A^T s} ds = P - F P F^T`` where
  ``P`` is the continuous stationary covariance (``A P + P A^T + q B B^T = 0``). The
  samples then have exactly the continuous autocorrelation (variance exactly
  ``sigma^2``); their spectrum is the continuous one plus aliasing (a few percent at a
  fifth of Nyquist, growing toward Nyquist).
* ``method="zoh"``: zero-order hold of a white sequence of variance ``q / dt = pi / dt``
  through the ZOH-discretised filter (``Gamma = integral_0^dt e^{As} ds B``). Its
  variance differs from ``sigma^2`` by ``O((V dt / L)^2)``.

Each realisation starts in the stationary distribution (no start-up transient).

The 6DoF does not use :class:`DrydenTurbulence`: it filters the turbulence inside the
flight loop at the airspeed actually flown (:func:`launchctl.core.model.turbulence_update`,
the exact discretisation with a time-varying step ``V T / L``), so that the correlation
time follows the flight. :class:`DrydenTurbulence` (a fixed airspeed) remains the tool for
studies at one flight condition and the reference of the spectral tests.

Parameters: constant sigma and L per realisation. Defaults (medium/high altitude,
above 2000 ft, MIL-F-8785C form): ``L_u = L_v = L_w = 1750 ft = 533.4 m`` and
``sigma = 2 m/s`` on every axis (a "moderate" level; for design cases take sigma from
the MIL-HDBK-1797 probability-of-exceedance chart). :func:`mil_f_8785c_turbulence_params`
gives the altitude-dependent low-altitude (< 1000 ft) scales and intensities and
blends linearly to the medium/high-altitude values between 1000 and 2000 ft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.signal

FT = 0.3048
"""One foot, m."""
KNOT = 1852.0 / 3600.0
"""One knot, m/s."""

DEFAULT_PEAK_WIND_MPS = 50.0
"""Default peak (jet-stream) wind speed, m/s."""
DEFAULT_PEAK_ALT_M = 11000.0
"""Default altitude of the jet-stream maximum, m."""
PROFILE_GROUND_FRACTION = 0.15
"""Ground wind as a fraction of the peak wind."""
PROFILE_DECAY_WIDTH_M = 7500.0
"""Gaussian width of the fall-off above the peak, m."""

DRYDEN_L_HIGH_M = 1750.0 * FT
"""MIL-F-8785C medium/high-altitude scale length (all axes, this PSD form), m."""
DRYDEN_SIGMA_DEFAULT_MPS = 2.0
"""Default turbulence intensity (all axes), m/s ("moderate")."""
W20_LIGHT_MPS = 15.0 * KNOT
W20_MODERATE_MPS = 30.0 * KNOT
W20_SEVERE_MPS = 45.0 * KNOT
"""MIL-F-8785C low-altitude wind speed at 20 ft for light/moderate/severe turbulence."""

WHITE_NOISE_INTENSITY = math.pi
"""Intensity q of the continuous white noise driving the shaping filters
(``E[n(t) n(t+tau)] = q delta(tau)``), so that its one-sided PSD in rad/s is 1."""

_KINDS = ("longitudinal", "lateral")


# --------------------------------------------------------------------------- profile
def wind_profile_shape(alt_m, peak_alt_m: float = DEFAULT_PEAK_ALT_M):
    """Normalised steady wind-speed profile ``s(h)`` (1 at ``peak_alt_m``).

    Parameters
    ----------
    alt_m : float or array_like
        Geometric altitude, m (values below 0 are treated as 0).
    peak_alt_m : float
        Altitude of the maximum, m (> 0).

    Returns
    -------
    float or numpy.ndarray
        Same shape as ``alt_m``.
    """
    _require_positive("peak_alt_m", peak_alt_m)
    h = np.maximum(np.asarray(alt_m, dtype=float), 0.0)
    s0 = PROFILE_GROUND_FRACTION
    below = s0 + (1.0 - s0) * np.sin(0.5 * np.pi * np.minimum(h, peak_alt_m) / peak_alt_m) ** 2
    above = np.exp(-(((h - peak_alt_m) / PROFILE_DECAY_WIDTH_M) ** 2))
    return _float_or_array(np.where(h <= peak_alt_m, below, above))


def steady_wind_speed(alt_m, peak_speed_mps: float = DEFAULT_PEAK_WIND_MPS,
                      peak_alt_m: float = DEFAULT_PEAK_ALT_M):
    """Steady horizontal wind speed ``peak_speed_mps * wind_profile_shape(h)``, m/s.

    Parameters
    ----------
    alt_m : float or array_like
        Geometric altitude, m (negative values are taken as 0).
    peak_speed_mps : float
        Peak (jet-stream) speed, m/s (default 50 m/s).
    peak_alt_m : float
        Altitude of the maximum, m (> 0; default 11 km).

    Returns
    -------
    float or numpy.ndarray
        Wind speed, m/s, same shape as ``alt_m``.
    """
    return peak_speed_mps * wind_profile_shape(alt_m, peak_alt_m)


def horizontal_direction_E(azimuth_rad: float) -> np.ndarray:
    """Unit earth-frame vector of a horizontal wind blowing toward ``azimuth_rad``.

    ``(sin az, cos az, 0)``: 0 -> +Y (downrange, tailwind), pi/2 -> +X (crosswind).

    Parameters
    ----------
    azimuth_rad : float
        Direction the wind blows toward, rad, from +Y toward +X.

    Returns
    -------
    numpy.ndarray
        Unit vector, shape (3,), earth frame.
    """
    return np.array([math.sin(azimuth_rad), math.cos(azimuth_rad), 0.0])


def steady_wind_E(alt_m, peak_speed_mps: float = DEFAULT_PEAK_WIND_MPS,
                  azimuth_rad: float = 0.0,
                  peak_alt_m: float = DEFAULT_PEAK_ALT_M) -> np.ndarray:
    """Earth-frame steady wind velocity (air velocity w.r.t. earth), m/s.

    Parameters
    ----------
    alt_m : float or array_like
        Geometric altitude, m.
    peak_speed_mps : float
        Peak (jet-stream) speed, m/s; the profile scales linearly with it.
        Default 50 m/s.
    azimuth_rad : float
        Direction the wind blows *toward*, from +Y toward +X: 0 = +Y (tailwind),
        pi/2 = +X (crosswind).
    peak_alt_m : float
        Altitude of the maximum, m (default 11 km).

    Returns
    -------
    numpy.ndarray
        ``(3,)`` for a scalar altitude, ``alt_m.shape + (3,)`` otherwise; Z component 0.
    """
    speed = np.asarray(steady_wind_speed(alt_m, peak_speed_mps, peak_alt_m))
    return speed[..., None] * horizontal_direction_E(azimuth_rad)


# ------------------------------------------------------------------ gust and shear
def one_minus_cos_gust(alt_m, start_alt_m: float, length_m: float, amplitude_mps: float):
    """MIL-F-8785C 1-cosine discrete gust crossed while climbing through a layer.

    ``v = (V_m / 2) (1 - cos(pi x / d_m))`` for ``0 <= x <= 2 d_m`` and 0 outside, with
    ``x = alt_m - start_alt_m``, ``d_m = length_m`` (gust half-length) and
    ``V_m = amplitude_mps``: 0 at ``start_alt_m``, ``V_m`` at ``start_alt_m + d_m``,
    back to 0 at ``start_alt_m + 2 d_m``. The same function of the distance travelled
    along the path applies to a non-vertical path (pass the path coordinate).

    Parameters
    ----------
    alt_m : float or array_like
        Altitude (or path coordinate), m.
    start_alt_m : float
        Altitude where the gust layer starts, m.
    length_m : float
        Gust half-length ``d_m``, m (> 0).
    amplitude_mps : float
        Gust amplitude ``V_m``, m/s.

    Returns
    -------
    float or numpy.ndarray
        Gust speed, m/s, same shape as ``alt_m``.

    Raises
    ------
    ValueError
        ``length_m`` not positive.
    """
    _require_positive("length_m", length_m)
    x = np.asarray(alt_m, dtype=float) - start_alt_m
    inside = (x >= 0.0) & (x <= 2.0 * length_m)
    return _float_or_array(np.where(inside, 0.5 * amplitude_mps * (1.0 - np.cos(np.pi * x / length_m)), 0.0))


def linear_shear(alt_m, base_alt_m: float, depth_m: float, delta_speed_mps: float):
    """Linear wind-shear layer: speed increment vs altitude.

    0 below ``base_alt_m``, rising linearly to ``delta_speed_mps`` at
    ``base_alt_m + depth_m`` (shear ``delta_speed_mps / depth_m`` 1/s) and held above.

    Parameters
    ----------
    alt_m : float or array_like
        Altitude, m.
    base_alt_m : float
        Altitude of the layer's base, m.
    depth_m : float
        Depth of the layer, m (> 0).
    delta_speed_mps : float
        Speed increment across the layer, m/s.

    Returns
    -------
    float or numpy.ndarray
        Speed increment, m/s, same shape as ``alt_m``.

    Raises
    ------
    ValueError
        ``depth_m`` not positive.
    """
    _require_positive("depth_m", depth_m)
    frac = np.clip((np.asarray(alt_m, dtype=float) - base_alt_m) / depth_m, 0.0, 1.0)
    return _float_or_array(delta_speed_mps * frac)


def _require_positive(name: str, value: float) -> None:
    """ValueError naming ``name`` unless ``value > 0``."""
    if value <= 0.0:
        raise ValueError(f"{name} must be positive")


def _float_or_array(v: np.ndarray) -> float | np.ndarray:
    """A 0-d result as a float, any other unchanged (the profiles' scalar-in, scalar-out rule)."""
    return float(v) if v.ndim == 0 else v


# ------------------------------------------------------------------ Dryden spectra
def dryden_psd(omega_rad_s, sigma_mps: float, L_m: float, V_mps: float,
               kind: str = "longitudinal"):
    """Dryden PSD (MIL-F-8785C form), one-sided in rad/s.

    ``integral_0^inf dryden_psd(w) dw = sigma_mps**2``. Units (m/s)^2 / (rad/s).

    Parameters
    ----------
    omega_rad_s : float or array_like
        Temporal angular frequency ``V * Omega``, rad/s.
    sigma_mps, L_m, V_mps : float
        Intensity (m/s), scale length (m), airspeed (m/s).
    kind : {"longitudinal", "lateral"}
        ``Phi_u`` or ``Phi_v`` (= ``Phi_w``).

    Returns
    -------
    float or numpy.ndarray
        PSD, (m/s)^2 / (rad/s), same shape as ``omega_rad_s``.

    Raises
    ------
    ValueError
        Unknown ``kind``, or ``L_m`` or ``V_mps`` not positive.
    """
    _check_dryden_args(L_m, V_mps, kind)
    tau = L_m / V_mps
    x2 = (tau * np.asarray(omega_rad_s, dtype=float)) ** 2
    if kind == "longitudinal":
        phi = sigma_mps**2 * (2.0 * tau / np.pi) / (1.0 + x2)
    else:
        phi = sigma_mps**2 * (tau / np.pi) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
    return float(phi) if phi.ndim == 0 else phi


def dryden_shaping_filter(sigma_mps: float, L_m: float, V_mps: float,
                          kind: str = "longitudinal"):
    """Continuous state-space ``(A, B, C)`` of the Dryden shaping filter ``H(s)``.

    Driven by white noise of intensity ``WHITE_NOISE_INTENSITY`` (= pi, one-sided PSD 1
    in rad/s), the output has PSD :func:`dryden_psd`. Longitudinal: 1 state;
    lateral: 2 states (controllable canonical form).

    Parameters
    ----------
    sigma_mps : float
        RMS intensity, m/s.
    L_m : float
        Scale length, m (> 0).
    V_mps : float
        Airspeed, m/s (> 0).
    kind : {"longitudinal", "lateral"}
        ``H_u`` or ``H_v`` (= ``H_w``).

    Returns
    -------
    A, B, C : numpy.ndarray
        State-space matrices, shapes (n, n), (n, 1), (1, n) with n = 1 (longitudinal) or
        2 (lateral); the output is in m/s, time in s.

    Raises
    ------
    ValueError
        Unknown ``kind``, or ``L_m`` or ``V_mps`` not positive.
    """
    _check_dryden_args(L_m, V_mps, kind)
    tau = L_m / V_mps
    if kind == "longitudinal":
        k = sigma_mps * math.sqrt(2.0 * tau / math.pi)
        return (np.array([[-1.0 / tau]]), np.array([[k / tau]]), np.array([[1.0]]))
    k = sigma_mps * math.sqrt(tau / math.pi)
    # H = k (sqrt(3) tau s + 1) / (tau s + 1)^2 = (b1 s + b0) / (s^2 + a1 s + a0)
    a0, a1 = 1.0 / tau**2, 2.0 / tau
    b0, b1 = k / tau**2, k * math.sqrt(3.0) / tau
    return (np.array([[0.0, 1.0], [-a0, -a1]]), np.array([[0.0], [1.0]]),
            np.array([[b0, b1]]))


def _check_dryden_args(L_m: float, V_mps: float, kind: str) -> None:
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    if not (L_m > 0.0 and V_mps > 0.0):
        raise ValueError("L_m and V_mps must be positive")


def mil_f_8785c_turbulence_params(alt_m: float, w20_mps: float = W20_MODERATE_MPS,
                                  sigma_high_mps: float = DRYDEN_SIGMA_DEFAULT_MPS):
    """MIL-F-8785C Dryden intensities and scale lengths vs altitude (this PSD form).

    * low altitude, h < 1000 ft (h in ft, held >= 10 ft):
      ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``,
      ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``;
    * medium/high altitude, h > 2000 ft: ``L_u = L_v = L_w = 1750 ft``,
      ``sigma_u = sigma_v = sigma_w = sigma_high_mps`` (from the probability-of-
      exceedance chart; default 2 m/s);
    * 1000-2000 ft: linear interpolation in altitude of each sigma and L.

    ``W20`` is the wind speed at 20 ft: 15/30/45 kt for light/moderate/severe
    (``W20_LIGHT_MPS`` ...).

    Parameters
    ----------
    alt_m : float
        Altitude, m.
    w20_mps : float
        Wind speed at 20 ft, m/s (default 30 kt, moderate).
    sigma_high_mps : float
        Intensity above 2000 ft, m/s (default 2 m/s).

    Returns
    -------
    sigma_mps, L_m : tuple of 3 floats each, for the (u, v, w) axes.
        Intensities, m/s, and scale lengths, m.
    """
    h_ft = max(alt_m / FT, 10.0)
    lo_ft, hi_ft = 1000.0, 2000.0

    def low(h):
        d = 0.177 + 0.000823 * h
        s_w = 0.1 * w20_mps
        s_uv = s_w / d**0.4
        l_uv = h / d**1.2 * FT
        return np.array([s_uv, s_uv, s_w]), np.array([l_uv, l_uv, h * FT])

    high_s = np.full(3, float(sigma_high_mps))
    high_l = np.full(3, DRYDEN_L_HIGH_M)
    if h_ft <= lo_ft:
        s, lm = low(h_ft)
    elif h_ft >= hi_ft:
        s, lm = high_s, high_l
    else:
        f = (h_ft - lo_ft) / (hi_ft - lo_ft)
        s_lo, l_lo = low(lo_ft)
        s, lm = (1 - f) * s_lo + f * high_s, (1 - f) * l_lo + f * high_l
    return tuple(float(v) for v in s), tuple(float(v) for v in lm)


# ------------------------------------------------------------ discrete realisation
def _sym_sqrt(m: np.ndarray) -> np.ndarray:
    """Square-root factor ``S`` with ``S S^T = m`` of a symmetric PSD matrix."""
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return v * np.sqrt(np.clip(w, 0.0, None))


@dataclass(frozen=True)
class _AxisModel:
    F: np.ndarray          # (n, n) transition
    Bd: np.ndarray         # (n, m) unit-variance-noise input matrix
    C: np.ndarray          # (1, n)
    P: np.ndarray          # (n, n) stationary state covariance
    num: np.ndarray        # (m, n+1) transfer numerators, one per noise input
    den: np.ndarray        # (n+1,) common denominator
    n_pre: int             # prefix noise samples used to place the initial state
    reach: np.ndarray      # (n, n_pre*m) [F^(n_pre-1) Bd, ..., F Bd, Bd]


@dataclass(frozen=True)
class DrydenTurbulence:
    """Discrete-time Dryden turbulence, frozen parameters (see the module notes).

    Axes ``(u, v, w)``: ``u`` along the flight path (the vertical for a vehicle
    climbing vertically), longitudinal form; ``v`` and ``w`` transverse to it, lateral
    form. The caller maps them to earth or body axes.

    Parameters
    ----------
    V_mps : float
        Airspeed, m/s (> 0). The frozen-field hypothesis needs it to be large
        compared with sigma.
    dt_s : float
        Sample time, s.
    sigma_mps : float or 3 floats
        RMS intensity per axis, m/s (default 2 m/s, "moderate").
    L_m : float or 3 floats
        Scale length per axis, m (default 1750 ft = 533.4 m, MIL-F-8785C medium/high
        altitude in this PSD form).
    method : {"exact", "zoh"}
        Discretisation (see the module notes); "exact" reproduces the continuous
        autocorrelation at the samples and the variance sigma^2 exactly.
    """

    V_mps: float
    dt_s: float
    sigma_mps: float | tuple[float, float, float] = DRYDEN_SIGMA_DEFAULT_MPS
    L_m: float | tuple[float, float, float] = DRYDEN_L_HIGH_M
    method: str = "exact"
    kinds: tuple[str, str, str] = field(default=("longitudinal", "lateral", "lateral"),
                                        init=False)

    def __post_init__(self) -> None:
        for name in ("sigma_mps", "L_m"):
            val = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (3,))
            object.__setattr__(self, name, tuple(float(v) for v in val))
        if not self.V_mps > 0.0 or not self.dt_s > 0.0:
            raise ValueError("V_mps and dt_s must be positive")
        if any(s < 0.0 for s in self.sigma_mps) or any(not lv > 0.0 for lv in self.L_m):  # type: ignore[union-attr, arg-type, return-value, index]
            raise ValueError("sigma_mps must be >= 0 and L_m > 0")
        if self.method not in ("exact", "zoh"):
            raise ValueError("method must be 'exact' or 'zoh'")

    @classmethod
    def from_altitude(cls, alt_m: float, V_mps: float, dt_s: float,
                      w20_mps: float = W20_MODERATE_MPS,
                      sigma_high_mps: float = DRYDEN_SIGMA_DEFAULT_MPS,
                      method: str = "exact") -> DrydenTurbulence:
        """Parameters frozen at ``alt_m`` by :func:`mil_f_8785c_turbulence_params`.

        Parameters
        ----------
        alt_m : float
            Altitude where intensities and scale lengths are taken, m.
        V_mps : float
            Airspeed, m/s (> 0).
        dt_s : float
            Sample time, s (> 0).
        w20_mps, sigma_high_mps
            As in :func:`mil_f_8785c_turbulence_params`.
        method : {"exact", "zoh"}
            Discretisation.

        Returns
        -------
        DrydenTurbulence
            The turbulence model with those frozen parameters.
        """
        sigma, L = mil_f_8785c_turbulence_params(alt_m, w20_mps, sigma_high_mps)
        return cls(V_mps=V_mps, dt_s=dt_s, sigma_mps=sigma, L_m=L, method=method)

    def psd(self, omega_rad_s) -> np.ndarray:
        """Continuous one-sided PSDs of the three axes, shape ``omega.shape + (3,)``.

        Parameters
        ----------
        omega_rad_s : float or array_like
            Temporal angular frequency, rad/s.

        Returns
        -------
        numpy.ndarray
            PSDs of the (u, v, w) axes (:func:`dryden_psd`), (m/s)^2 / (rad/s), shape
            ``omega.shape + (3,)``.
        """
        return np.stack([dryden_psd(np.asarray(omega_rad_s, dtype=float), s, L,
                                    self.V_mps, k)
                         for s, L, k in zip(self.sigma_mps, self.L_m, self.kinds,  # type: ignore[union-attr, arg-type, return-value, index]
                                            strict=True)], axis=-1)

    @cached_property
    def axis_models(self) -> tuple[_AxisModel, _AxisModel, _AxisModel]:
        """Discrete models of the three axes (unit-variance white inputs)."""
        return tuple(self._axis_model(s, L, k)  # type: ignore[union-attr, arg-type, return-value, index]
                     for s, L, k in zip(self.sigma_mps, self.L_m, self.kinds, strict=True))  # type: ignore[union-attr, arg-type, return-value, index]

    def _axis_model(self, sigma: float, L: float, kind: str) -> _AxisModel:
        q, dt = WHITE_NOISE_INTENSITY, self.dt_s
        A, B, C = dryden_shaping_filter(sigma, L, self.V_mps, kind)
        n = A.shape[0]
        # P: continuous stationary covariance, A P + P A^T + q B B^T = 0
        P = scipy.linalg.solve_continuous_lyapunov(A, -q * (B @ B.T))
        if self.method == "exact":
            F = scipy.linalg.expm(A * dt)
            Bd = _sym_sqrt(P - F @ P @ F.T)
        else:
            M = np.zeros((n + 1, n + 1))
            M[:n, :n], M[:n, n:] = A * dt, B * dt
            E = scipy.linalg.expm(M)
            F, gamma = E[:n, :n], E[:n, n:]
            Bd = gamma * math.sqrt(q / dt)       # ZOH noise of variance q/dt
            P = scipy.linalg.solve_discrete_lyapunov(F, Bd @ Bd.T)
        P = 0.5 * (P + P.T)
        m = Bd.shape[1]
        n_pre = -(-n // m)
        blocks: list[np.ndarray] = []
        blk = Bd
        for _ in range(n_pre):
            blocks.insert(0, blk)
            blk = F @ blk
        reach = np.hstack(blocks)
        nums = []
        for j in range(m):
            num, den = scipy.signal.ss2tf(F, Bd, C, np.zeros((1, m)), input=j)
            nums.append(num[0])
        return _AxisModel(F=F, Bd=Bd, C=C, P=P, num=np.array(nums), den=np.asarray(den),
                          n_pre=n_pre, reach=reach)

    def stationary_variance(self) -> np.ndarray:
        """Variance of the discrete output per axis, (m/s)^2 (= sigma^2 for "exact").

        Returns
        -------
        numpy.ndarray
            Variances of the (u, v, w) axes, shape (3,), (m/s)^2.
        """
        return np.array([(am.C @ am.P @ am.C.T)[0, 0] for am in self.axis_models])

    def generate(self, n_steps: int, rng: np.random.Generator) -> np.ndarray:
        """A stationary realisation ``(n_steps, 3)`` of the (u, v, w) turbulence, m/s.

        Sample ``k`` is at time ``k * dt_s``; the state starts in its stationary
        distribution. All randomness comes from ``rng`` (same generator state ->
        bit-identical output); each call draws a new independent realisation.

        Parameters
        ----------
        n_steps : int
            Number of samples (>= 0).
        rng : numpy.random.Generator
            Source of the random numbers.

        Returns
        -------
        numpy.ndarray
            Turbulence velocities of the (u, v, w) axes, shape (n_steps, 3), m/s.

        Raises
        ------
        TypeError
            ``rng`` is not a ``numpy.random.Generator``.
        ValueError
            ``n_steps`` negative.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        n_steps = int(n_steps)
        if n_steps < 0:
            raise ValueError("n_steps must be >= 0")
        out = np.zeros((n_steps, 3))
        for axis, am in enumerate(self.axis_models):
            n, m = am.F.shape[0], am.Bd.shape[1]
            z0 = rng.standard_normal(n)
            e = rng.standard_normal((n_steps, m))
            if n_steps == 0 or self.sigma_mps[axis] == 0.0:  # type: ignore[union-attr, arg-type, return-value, index]
                continue
            # Initial state x0 ~ N(0, P), produced from zero by n_pre prefix inputs.
            x0 = _sym_sqrt(am.P) @ z0
            pre = np.linalg.lstsq(am.reach, x0, rcond=None)[0].reshape(am.n_pre, m)
            u = np.vstack([pre, e])
            y = np.zeros(u.shape[0])
            for j in range(m):
                y += scipy.signal.lfilter(am.num[j], am.den, u[:, j])
            out[:, axis] = y[am.n_pre:am.n_pre + n_steps]
        return out
