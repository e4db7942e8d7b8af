"""Loop stability margins for SISO (and multiloop MIMO) attitude-control loops.

The loops of a launcher are often *open-loop unstable* (aerodynamically unstable rigid
body). The closed loop of ``k * L`` is then stable only for loop-gain factors ``k`` in an
interval ``(k_lo, k_hi)`` that contains 1, so there is a **lower** gain margin below 1 and
an **upper** one above 1. This module computes both without relying on the single
"nearest to 1" gain margin of :func:`control.stability_margins`, and it checks each result
against the closed-loop poles and against the Nyquist criterion.

Conventions (used throughout)
-----------------------------
* ``L`` is the loop transfer function at the break point, with *negative* unity feedback:
  the closed loop is ``feedback(L, 1)``, sensitivity ``S = 1 / (1 + L)``.
* Frequencies are in rad/s, times in s, angles in degrees unless the name says ``_rad``.
* Gain margins are multiplicative ratios on ``L``; the ``_dB`` variants are positive numbers
  of dB of gain *reduction* (lower) or *increase* (upper).
* Encirclements follow python-control (:func:`control.nyquist_response`): the count is the
  net number of **clockwise** encirclements of -1 by ``L(jw)``, ``w`` from -inf to +inf, on
  a contour indented to the *right* of imaginary-axis poles, so the Nyquist criterion reads
  ``Z = N + P`` with ``P`` the open-loop poles with ``Re p > 0``. A stable closed loop of an
  open loop with one unstable pole therefore has ``N = -1`` (one counter-clockwise turn).
  Open-loop poles with ``|Re p| <= 1e-5 max(1, |p|)`` rad/s count as imaginary-axis poles
  (integrators computed as +-1e-15, or a double integrator split to +-5e-5 by the
  eigenvalue solver, must not be counted as unstable).
* The realization should be minimal (run :func:`control.minreal` on a full linearization
  first): hidden modes are counted in the poles but never seen by the frequency response.
"""

from __future__ import annotations

import cmath
import math
import warnings
from dataclasses import dataclass
from typing import Any, TypeAlias

import control as ct
import numpy as np
from numba import njit
from scipy.linalg import hessenberg
from scipy.optimize import brentq, minimize_scalar

__all__ = [
    "LoopMargins",
    "MimoDiskMargin",
    "loop_margins",
    "mimo_disk_margin",
    "nyquist_encirclements",
    "pade_delay",
    "unstructured_disk_margin",
]

#: Default frequency grid (rad/s); extended automatically to cover the poles and zeros.
DEFAULT_OMEGA_LIMITS = (1e-4, 1e4)
#: Points per decade of the default grid (4000 points over 8 decades).
_POINTS_PER_DECADE = 500

System: TypeAlias = ct.StateSpace | ct.TransferFunction


# --------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of a SISO loop ``L`` (negative unity feedback).

    All margins assume the *nominal* closed loop is stable. If it is not
    (``closed_loop_stable`` is False), the gain, phase and delay margins are ``nan`` and the
    disk margin ``alpha`` is 0: a margin of an unstable loop has no meaning. Frequencies and
    crossover data are still reported.

    Attributes
    ----------
    gain_margin_lower : float
        Smallest gain reduction ratio ``k_lo < 1`` such that ``k * L`` is stable for all
        ``k`` in ``(k_lo, 1]``. 0.0 if the loop stays stable for any gain reduction.
    gain_margin_upper : float
        Largest ratio ``k_hi > 1`` such that ``k * L`` is stable for all ``k`` in
        ``[1, k_hi)``; ``math.inf`` if there is none.
    gain_margin_lower_dB : float
        ``-20 log10(gain_margin_lower)`` in dB (positive: dB of gain reduction);
        ``inf`` when ``gain_margin_lower`` is 0.
    gain_margin_upper_dB : float
        ``20 log10(gain_margin_upper)`` in dB; ``inf`` when there is no upper margin.
    phase_margin_deg : float
        Minimum over all gain crossovers (``|L(jw)| = 1``) of the distance, in degrees
        (0 to 180), of ``angle L(jw)`` from -180 deg modulo 360, i.e. the smallest phase
        lag *or lead* that puts ``L(jw)`` on -1. ``inf`` if there is no gain crossover.
    crossover_rad_s : float
        Gain-crossover frequency (rad/s) giving ``phase_margin_deg``; ``nan`` if none.
    phase_crossovers_rad_s : tuple of float
        All frequencies (rad/s) where ``L(jw)`` is real and negative (phase = 180 deg
        mod 360), including ``0.0`` when ``L(0)`` is real negative and ``inf`` when the
        feedthrough ``L(inf) = D`` is negative.
    delay_margin_s : float
        Smallest pure time delay (s) that destabilises the loop:
        ``min_c lag_c / w_c`` over the gain crossovers ``w_c``, with ``lag_c`` (rad, in
        ``[0, 2 pi)``) the phase *lag* that brings ``L(j w_c)`` to -180 deg. For the usual
        stable loop ``lag_c`` is the phase margin in radians. ``inf`` if no crossover.
    disk_margin_alpha : float
        Balanced (skew ``sigma = 0``) disk margin
        ``alpha = 1 / max_w |S(jw) + (sigma - 1)/2| = 1 / max_w |S(jw) - 1/2|``,
        maximum taken over ``0 <= w <= inf``. 0 if the closed loop is unstable.
    disk_gain_margin_lower, disk_gain_margin_upper : float
        Gain ratios ``(1 - a/2)/(1 + a/2)`` and ``(1 + a/2)/(1 - a/2)`` of the balanced disk
        (``a = disk_margin_alpha``); 0 and ``inf`` when ``a >= 2``.
    disk_phase_margin_deg : float
        Disk-based phase margin ``2 atan(a/2)`` in degrees.
    nyquist_encirclements : int
        Net **clockwise** encirclements ``N`` of -1 by the full Nyquist curve
        (python-control convention, ``Z = N + P``), computed by this module on an indented
        contour.
    open_loop_unstable_poles : int
        ``P``: number of poles of ``L`` with ``Re p > 0`` (imaginary-axis poles excluded).
    closed_loop_stable : bool
        True when every pole of ``feedback(L, 1)`` has a strictly negative real part.
    nyquist_consistent : bool
        True when the Nyquist prediction ``Z = N + P`` equals the number of right-half-plane
        closed-loop poles found by eigenvalue computation (so ``Z == 0`` iff
        ``closed_loop_stable``). False flags a numerical problem (grid too coarse,
        non-minimal realization, closed-loop pole on the imaginary axis).
    closed_loop_poles : tuple of complex
        Poles of ``feedback(L, 1)`` (rad/s).
    gain_crossovers_rad_s : tuple of float
        All gain-crossover frequencies (rad/s), ``|L(jw)| = 1``.
    gain_margin_lower_freq_rad_s, gain_margin_upper_freq_rad_s : float
        Phase-crossover frequency (rad/s) where the lower / upper margin is attained;
        ``nan`` if that margin does not exist.
    disk_margin_freq_rad_s : float
        Frequency (rad/s) of the worst case ``max |S - 1/2|`` (may be 0 or ``inf``).
    """

    gain_margin_lower: float
    gain_margin_upper: float
    gain_margin_lower_dB: float
    gain_margin_upper_dB: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossovers_rad_s: tuple[float, ...]
    delay_margin_s: float
    disk_margin_alpha: float
    disk_gain_margin_lower: float
    disk_gain_margin_upper: float
    disk_phase_margin_deg: float
    nyquist_encirclements: int
    open_loop_unstable_poles: int
    closed_loop_stable: bool
    nyquist_consistent: bool
    closed_loop_poles: tuple[complex, ...]
    gain_crossovers_rad_s: tuple[float, ...] = ()
    gain_margin_lower_freq_rad_s: float = math.nan
    gain_margin_upper_freq_rad_s: float = math.nan
    disk_margin_freq_rad_s: float = math.nan


@dataclass(frozen=True)
class MimoDiskMargin:
    """Multiloop (simultaneous, balanced) disk margin of a square MIMO loop.

    Attributes
    ----------
    alpha : float
        Balanced multiloop disk margin: the loop tolerates independent, simultaneous
        complex gain perturbations ``f_i`` in the disk ``D(alpha)`` in every channel.
        From :func:`control.disk_margins` (structured singular value upper bound, slycot
        ``ab13md``, diagonal complex uncertainty), minimised over the frequency grid.
        0 if the nominal closed loop is unstable.
    gain_margin_lower, gain_margin_upper : float
        Simultaneous gain ratios ``(1 - a/2)/(1 + a/2)`` and ``(1 + a/2)/(1 - a/2)``.
    phase_margin_deg : float
        Simultaneous phase margin ``2 atan(a/2)`` in degrees.
    worst_freq_rad_s : float
        Grid frequency (rad/s) of the worst case.
    alpha_unstructured : float
        ``1 / max_w sigma_max(S(jw) - I/2)`` computed independently with a numpy SVD.
        It is the margin against a *full* (coupled) complex perturbation, hence never larger
        than ``alpha``; both agree when the optimal D-scaling is the identity (diagonal
        loops, or loops ``g(s) M`` with ``M`` real symmetric).
    closed_loop_stable : bool
        Stability of ``feedback(L, I)`` from its poles.
    """

    alpha: float
    gain_margin_lower: float
    gain_margin_upper: float
    phase_margin_deg: float
    worst_freq_rad_s: float
    alpha_unstructured: float
    closed_loop_stable: bool


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------
def _check_system(L: object, *, siso: bool) -> None:
    if not isinstance(L, ct.StateSpace | ct.TransferFunction):
        raise TypeError("L must be a control.StateSpace or control.TransferFunction")
    if not L.isctime():
        raise ValueError("only continuous-time loops are supported")
    if siso and not L.issiso():
        raise ValueError("loop_margins needs a SISO loop; use mimo_disk_margin for MIMO")
    if not siso and L.ninputs != L.noutputs:
        raise ValueError("the MIMO loop must be square")


def _stability_tol(poles: np.ndarray) -> float:
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    return 1e-10 * scale


def _is_stable(poles: np.ndarray) -> bool:
    poles = np.asarray(poles, dtype=np.complex128)
    return bool(np.all(poles.real < -_stability_tol(poles)))


#: Poles with |Re p| <= _AXIS_REL_TOL * max(1, |p|) (rad/s) are treated as lying on the
#: imaginary axis: eigenvalues of a repeated pole (double integrator) are only accurate to
#: about sqrt(machine eps) * |p|, so a tighter test would misclassify them as unstable.
_AXIS_REL_TOL = 1e-5


def _open_loop_poles(L: System) -> np.ndarray:
    """Poles of ``L`` with numerically split repeated poles merged.

    A repeated pole (double integrator) is returned by an eigenvalue solver as a cluster
    of size ~ (eps ||A||)^(1/m), e.g. +-5e-5 instead of 0, 0 -- which would count as one
    unstable pole. Poles closer than ``1e-4 max(1, |p|)`` are replaced by their cluster
    mean, which is accurate to machine precision. Used to count ``P`` and to find
    imaginary-axis poles, never to decide closed-loop stability.
    """
    hit = _POLE_CACHE.get(id(L))
    if hit is not None and hit[0] is L:
        return hit[1].copy()
    poles = _raw_poles(L)
    n = poles.size
    label = list(range(n))

    def find(i: int) -> int:
        while label[i] != i:
            i = label[i]
        return i

    # the close pairs (i < j), found at once; merged in the same (i, j) order as a double loop
    close = np.abs(poles[:, None] - poles[None, :]) <= 1e-4 * np.maximum(1.0, np.abs(poles))[:, None]
    for i, j in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        label[find(int(j))] = find(int(i))
    roots = np.array([find(i) for i in range(n)])
    out = poles.copy()
    for r in set(roots.tolist()):
        members = roots == r
        out[members] = poles[members].mean()
    if len(_POLE_CACHE) > 256:
        _POLE_CACHE.clear()
    _POLE_CACHE[id(L)] = (L, out.copy())
    return out


_POLE_CACHE: dict[int, tuple[object, np.ndarray]] = {}
_RAW_POLE_CACHE: dict[int, tuple[object, np.ndarray]] = {}


def _raw_poles(L: System) -> np.ndarray:
    """``L.poles()`` as a flat complex array, computed once per system object."""
    hit = _RAW_POLE_CACHE.get(id(L))
    if hit is not None and hit[0] is L:
        return hit[1]
    poles = np.asarray(L.poles(), dtype=np.complex128).ravel()
    if len(_RAW_POLE_CACHE) > 256:
        _RAW_POLE_CACHE.clear()
    _RAW_POLE_CACHE[id(L)] = (L, poles)
    return poles


def _unity_feedback_poles(L: System) -> np.ndarray:
    """Poles of ``feedback(L, 1)``: for a SISO state space the eigenvalues of
    ``A - B C / (1 + D)`` (python-control's ``feedback`` builds that matrix through
    system objects); other systems go through python-control."""
    if isinstance(L, ct.StateSpace) and L.ninputs == 1 and L.noutputs == 1:
        A, B, C = (np.asarray(M, dtype=float) for M in (L.A, L.B, L.C))
        den = 1.0 + float(np.asarray(L.D)[0, 0])
        if A.size == 0:
            return np.zeros(0, dtype=np.complex128)
        if den != 0.0:
            return np.asarray(np.linalg.eigvals(A - (B @ C) / den), dtype=np.complex128)
    return np.asarray(ct.feedback(ct.ss(L), 1).poles(), dtype=np.complex128)


def _on_axis(poles: np.ndarray) -> np.ndarray:
    poles = np.asarray(poles, dtype=np.complex128)
    return np.abs(poles.real) <= _AXIS_REL_TOL * np.maximum(1.0, np.abs(poles))


def _n_open_loop_rhp(poles: np.ndarray) -> int:
    """``P`` of the Nyquist criterion: poles right of the axis, axis poles excluded."""
    poles = np.asarray(poles, dtype=np.complex128)
    return int(np.sum((poles.real > 0) & ~_on_axis(poles)))


def _n_rhp(poles: np.ndarray) -> int:
    poles = np.asarray(poles, dtype=np.complex128)
    return int(np.sum(poles.real > _stability_tol(poles)))


def _gain_margin_ratios(alpha: float) -> tuple[float, float, float]:
    """Balanced disk -> (lower gain ratio, upper gain ratio, phase margin deg)."""
    half = 0.5 * alpha
    if half >= 1.0:
        return 0.0, math.inf, math.degrees(2.0 * math.atan(half))
    return (
        (1.0 - half) / (1.0 + half),
        (1.0 + half) / (1.0 - half),
        math.degrees(2.0 * math.atan(half)),
    )


def _frequency_grid(
    L: System, omega: np.ndarray | None, extra_features: np.ndarray | None = None
) -> np.ndarray:
    """Strictly positive, increasing grid (rad/s).

    The default grid spans ``DEFAULT_OMEGA_LIMITS`` at 500 points/decade, extended to two
    decades beyond the smallest and largest nonzero pole/zero magnitude. A user grid keeps
    its range (non-positive entries dropped; ``w = 0`` and ``w = inf`` are always handled
    analytically). Both are augmented, inside their range, with points resolving lightly
    damped poles and zeros of ``L`` and ``extra_features`` (e.g. closed-loop poles).
    """
    feats = [_raw_poles(L)]
    try:
        feats.append(np.asarray(L.zeros(), dtype=np.complex128))
    except Exception:  # MIMO zeros need slycot; poles are enough for the range
        pass
    if extra_features is not None:
        feats.append(np.asarray(extra_features, dtype=np.complex128).ravel())
    allf = np.concatenate(feats)
    if omega is not None:
        w = np.unique(np.asarray(omega, dtype=float).ravel())
        w = w[np.isfinite(w) & (w > 0)]
        if w.size < 2:
            raise ValueError("omega needs at least two positive frequencies")
    else:
        lo, hi = DEFAULT_OMEGA_LIMITS
        mags = np.abs(allf)
        mags = mags[np.isfinite(mags) & (mags > 0)]
        if mags.size:
            lo = min(lo, 0.01 * float(mags.min()))
            hi = max(hi, 100.0 * float(mags.max()))
        n = max(4000, int(math.ceil(_POINTS_PER_DECADE * math.log10(hi / lo))))
        w = np.logspace(math.log10(lo), math.log10(hi), n)
    res = _resonance_points(allf)
    res = res[(res > w[0]) & (res < w[-1])]
    return np.unique(np.concatenate((w, res))) if res.size else w


_MODAL_CACHE: dict[int, tuple[object, np.ndarray | None, np.ndarray, np.ndarray, complex]] = {}


def _modal(L: System) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, complex]:
    """Cached modal form of a SISO state space: ``L(s) = D + sum r_i / (s - lambda_i)``.

    ``None`` for the poles when the eigenvectors are ill-conditioned (condition number
    above 1e8 and the modal form off the library's Horner evaluation by more than 1e-5
    relative at nine test frequencies from max(the smallest pole, 0.01 rad/s) to ten times the
    largest pole, or above 1e13): then Horner is used.
    """
    hit = _MODAL_CACHE.get(id(L))
    if hit is not None and hit[0] is L:
        return hit[1], hit[2], hit[3], hit[4]
    lam = None
    res = np.zeros(0, dtype=np.complex128)
    d = 0j
    if isinstance(L, ct.StateSpace) and L.nstates > 0:
        A, B, C = np.asarray(L.A), np.asarray(L.B), np.asarray(L.C)
        d = complex(np.asarray(L.D)[0, 0])
        ev, V = np.linalg.eig(A)
        cond = np.linalg.cond(V)
        if cond < 1e8:
            lam = ev.astype(np.complex128)
            res = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
        elif cond < 1e13:
            # poorly conditioned eigenvectors (repeated poles, integrator chains): accept the
            # modal form only where it matches the library's Horner evaluation to 1e-5 at
            # test frequencies spanning the poles
            lam_t = ev.astype(np.complex128)
            res_t = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
            mags = np.abs(ev[np.abs(ev) > 0])
            lo = float(mags.min()) if mags.size else 1e-2
            hi = float(mags.max()) if mags.size else 1e2
            wt = np.logspace(max(math.log10(lo), -2.0), min(math.log10(hi) + 1.0, 3.5), 9)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = np.asarray(L(1j * wt, warn_infinite=False), dtype=np.complex128).reshape(-1)
                mod = d + np.sum(res_t[:, None] / (1j * wt[None, :] - lam_t[:, None]), axis=0)
                err = np.abs(mod - ref) / np.maximum(np.abs(ref), 1e-300)
            if np.all(np.isfinite(err)) and float(err.max()) < 1e-5:
                lam, res = lam_t, res_t
    if len(_MODAL_CACHE) > 256:
        _MODAL_CACHE.clear()
    _MODAL_CACHE[id(L)] = (L, lam, res, np.zeros(0), d)
    return lam, res, np.zeros(0), d


def _eval(L: System, s: complex | np.ndarray) -> np.ndarray:
    """``L(s)`` as a complex array (SISO), inf at poles, without warnings.

    State-space loops with well-conditioned eigenvectors are evaluated in modal form
    (vectorised, ~50x faster than python-control's per-point Horner evaluation).
    """
    lam, res, _, d = _modal(L)
    if lam is not None:
        if isinstance(s, complex | float | int):
            # one frequency (the root and peak refinements): the same sum, compiled
            # (:func:`_modal_at`: numpy's complex division, summed in order as the array
            # path sums its (n, 1) terms, so both give the same bits)
            sc = complex(s)
            v = _modal_at(res, lam, d, sc.real, sc.imag)
            return np.asarray(v if cmath.isfinite(v) else complex(np.inf))
        sa = np.asarray(s, dtype=np.complex128)
        with np.errstate(all="ignore"):
            val = d + np.sum(res[:, None] / (sa.reshape(-1)[None, :] - lam[:, None]), axis=0)
        val = np.where(np.isfinite(val), val, np.inf)
        return val.reshape(sa.shape) if sa.ndim else np.asarray(val[0])
    if isinstance(L, ct.StateSpace) and L.nstates > 0 and L.ninputs == 1 and L.noutputs == 1:
        return _resolvent(L, s)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        val = L(s, warn_infinite=False)
    return np.asarray(val, dtype=np.complex128)


@njit(cache=True, error_model="numpy")
def _modal_at(res: np.ndarray, lam: np.ndarray, d: complex, s_re: float, s_im: float) -> complex:
    """``d + sum_i res_i / (s - lam_i)`` at one point ``s = s_re + j s_im``, the terms added in
    order, each quotient by numpy's complex division (Smith's method with the reciprocal
    scale, as numpy's ``complex128`` divide loop), so the value equals the array path of
    :func:`_eval` (and the former ``d + sum((res / (s - lam)).tolist())``) bit for bit;
    inf or nan at a pole.

    Parameters
    ----------
    res, lam : numpy.ndarray
        Residues and poles of the modal form, complex, shape (n,).
    d : complex
        Feedthrough.
    s_re, s_im : float
        Real and imaginary parts of the point, rad/s.

    Returns
    -------
    complex
        The value of the loop transfer function there.
    """
    acc_re = 0.0
    acc_im = 0.0
    for i in range(res.shape[0]):
        a_re, a_im = res[i].real, res[i].imag
        b_re, b_im = s_re - lam[i].real, s_im - lam[i].imag
        if abs(b_re) >= abs(b_im):
            if b_re == 0.0 and b_im == 0.0:
                q_re, q_im = a_re / abs(b_re), a_im / abs(b_re)
            else:
                rat = b_im / b_re
                scl = 1.0 / (b_re + b_im * rat)
                q_re, q_im = (a_re + a_im * rat) * scl, (a_im - a_re * rat) * scl
        else:
            rat = b_re / b_im
            scl = 1.0 / (b_im + b_re * rat)
            q_re, q_im = (a_re * rat + a_im) * scl, (a_im * rat - a_re) * scl
        acc_re += q_re
        acc_im += q_im
    return complex(d.real + acc_re, d.imag + acc_im)


_RESOLVENT_CACHE: dict[int, tuple[object, tuple[Any, ...]]] = {}


def _resolvent_data(L: ct.StateSpace) -> tuple[Any, ...]:
    """``(A, B, C, d, I, B as complex, (H, b_h, c_h))`` of a SISO state space, built once per
    system object; ``H = Q^T A Q`` is the upper Hessenberg form of ``A`` (``b_h = Q^T B``,
    ``c_h = C Q``), for the grid evaluation of :func:`_resolvent`."""
    hit = _RESOLVENT_CACHE.get(id(L))
    if hit is not None and hit[0] is L:
        return hit[1]
    A = np.asarray(L.A, dtype=float)
    B = np.asarray(L.B, dtype=float)[:, 0]
    C = np.asarray(L.C, dtype=float)[0]
    H, Q = hessenberg(A, calc_q=True)
    data = (A, B, C, complex(np.asarray(L.D)[0, 0]), np.eye(A.shape[0]), B.astype(np.complex128),
            (np.triu(H, -1), Q.T @ B, C @ Q))
    if len(_RESOLVENT_CACHE) > 256:
        _RESOLVENT_CACHE.clear()
    _RESOLVENT_CACHE[id(L)] = (L, data)
    return data


@njit(cache=True)
def _hessenberg_solve(H: np.ndarray, b: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``c (s I - H)^-1 b`` at every ``s`` for an upper Hessenberg ``H``: Gaussian
    elimination with partial pivoting between adjacent rows (the Hessenberg solve of
    slycot's ``tb05ad``, behind python-control's evaluation), O(n^2) per frequency
    instead of an O(n^3) LU; compiled. Inf or nan at a pole."""
    n = H.shape[0]
    out = np.empty(s.size, dtype=np.complex128)
    M = np.empty((n, n), dtype=np.complex128)
    r = np.empty(n, dtype=np.complex128)
    for f in range(s.size):
        for i in range(n):
            for j in range(n):
                M[i, j] = -H[i, j]
            M[i, i] += s[f]
            r[i] = b[i]
        singular = False
        for k in range(n - 1):
            if abs(M[k + 1, k]) > abs(M[k, k]):
                for j in range(k, n):
                    t = M[k, j]
                    M[k, j] = M[k + 1, j]
                    M[k + 1, j] = t
                t = r[k]
                r[k] = r[k + 1]
                r[k + 1] = t
            if M[k, k] == 0:  # the whole column is zero: singular (a pole)
                singular = True
                break
            m = M[k + 1, k] / M[k, k]
            for j in range(k, n):
                M[k + 1, j] -= m * M[k, j]
            r[k + 1] -= m * r[k]
        if not singular:
            for i in range(n):
                if M[i, i] == 0:
                    singular = True
        if singular:
            out[f] = complex(np.inf, 0.0)
            continue
        acc = 0j
        for i in range(n - 1, -1, -1):
            v = r[i]
            for j in range(i + 1, n):
                v -= M[i, j] * r[j]
            r[i] = v / M[i, i]
            acc += c[i] * r[i]
        out[f] = acc
    return out


def siso_frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float,
                            omega: np.ndarray) -> np.ndarray:
    """``D + C (j w I - A)^-1 B`` of a SISO state space at the frequencies ``omega`` (rad/s),
    robust to an ill-conditioned (or defective) eigenvector basis: one Hessenberg reduction,
    then :func:`_hessenberg_solve` (O(n^2) per frequency, compiled); inf at a pole.

    Parameters
    ----------
    A : numpy.ndarray (n, n)
        State matrix.
    B : numpy.ndarray (n,) or (n, 1)
        Input matrix.
    C : numpy.ndarray (n,) or (1, n)
        Output matrix.
    D : float
        Feedthrough.
    omega : numpy.ndarray
        Frequencies, rad/s (any shape; flattened).

    Returns
    -------
    numpy.ndarray (m,) of complex
        The frequency response at each of the ``m`` frequencies of ``omega`` (flattened);
        ``inf`` where it is not finite (at a pole).
    """
    A = np.asarray(A, dtype=float)
    H, Q = hessenberg(A, calc_q=True)
    b = Q.T @ np.asarray(B, dtype=float).reshape(-1)
    c = np.asarray(C, dtype=float).reshape(-1) @ Q
    s = 1j * np.ascontiguousarray(np.asarray(omega, dtype=float).reshape(-1))
    with np.errstate(all="ignore"):
        out = float(D) + _hessenberg_solve(np.triu(H, -1), b, c,
                                           s.astype(np.complex128))
    return np.where(np.isfinite(out), out, np.inf)


def _resolvent(L: ct.StateSpace, s: complex | np.ndarray) -> np.ndarray:
    """``D + C (s I - A)^-1 B``, inf at a pole, for systems whose modal form is
    ill-conditioned: at one frequency (the root and peak refinements) by an LU solve, on a
    grid by the Hessenberg solve of :func:`_hessenberg_solve` (the algorithm of
    python-control's Horner evaluation, slycot ``tb05ad``, without its per-point Python
    overhead). The two agree to round-off (``tests/test_margins.py``)."""
    A, B, C, d, eye, Bc, (H, bh, ch) = _resolvent_data(L)
    sa = np.asarray(s, dtype=np.complex128)
    if sa.ndim == 0:
        with np.errstate(all="ignore"):
            try:
                x1 = np.linalg.solve(sa * eye - A, Bc[:, None])[:, 0]
                v = (d + x1[None, :] @ C)[0]
            except np.linalg.LinAlgError:
                return np.asarray(complex(np.inf))
        return np.asarray(v if cmath.isfinite(v) else complex(np.inf))
    flat = sa.reshape(-1)
    with np.errstate(all="ignore"):
        out = d + _hessenberg_solve(H, bh, ch, np.ascontiguousarray(flat))
    out = np.where(np.isfinite(out), out, np.inf)
    return out.reshape(sa.shape)


def _eval_at_zero(L: System) -> complex:
    """``L(0)``; infinite when ``L`` has a pole at the origin (within ``_AXIS_REL_TOL``).

    A state-space integrator is often computed as a pole at ~1e-15 instead of 0, which
    would otherwise give a huge finite ``L(0)`` and a spurious gain margin near 0.
    """
    poles = _open_loop_poles(L)
    if poles.size and np.any(np.abs(poles) <= _AXIS_REL_TOL):
        return complex(math.inf)
    val = complex(_eval(L, 0.0))
    return val if np.isfinite(val) else complex(math.inf)


def _feedthrough(Lss: ct.StateSpace) -> float:
    return float(np.real(Lss.D[0, 0]))


def _closed_loop_poles_gain(Lss: ct.StateSpace, k: float) -> np.ndarray:
    """Poles of ``feedback(k L, 1)`` from the state-space data of ``L``."""
    A, B, C = Lss.A, Lss.B, Lss.C
    d = _feedthrough(Lss)
    den = 1.0 + k * d
    if den == 0.0:
        return np.array([complex(math.inf)])
    if A.size == 0:
        return np.zeros(0, dtype=np.complex128)
    return np.linalg.eigvals(A - (k / den) * (B @ C))


def _sign_roots(v: np.ndarray, x: np.ndarray, f) -> list[float]:
    """Roots of ``f`` (in ``x``) bracketed by strict sign changes of the samples ``v``.

    An exact zero sample counts only when its two neighbours have opposite signs, so a
    function that vanishes identically (e.g. ``|L| = 1`` for ``L = 1``) gives no root.
    """
    fin = np.isfinite(v)
    roots: list[float] = []
    strict = np.nonzero(fin[:-1] & fin[1:] & (v[:-1] * v[1:] < 0.0))[0]
    for i in strict:
        xr = _brentq_log(f, float(x[i]), float(x[i + 1]))
        if xr is not None:
            roots.append(xr)
    if v.size >= 3:
        zero = np.nonzero((v[1:-1] == 0.0) & fin[:-2] & fin[2:] & (v[:-2] * v[2:] < 0.0))[0]
        roots.extend(float(x[i + 1]) for i in zero)
    return sorted(roots)


def _brentq_log(f, x0: float, x1: float) -> float | None:
    try:
        return float(brentq(f, x0, x1, xtol=1e-14, rtol=1e-13, maxiter=200))
    except (ValueError, RuntimeError):
        return None


# --------------------------------------------------------------------------------------
# Crossovers
# --------------------------------------------------------------------------------------
def _phase_crossovers(
    L: System, Lss: ct.StateSpace, w: np.ndarray, Lw: np.ndarray
) -> list[tuple[float, float]]:
    """Negative-real-axis crossings ``(w_pc, k_pc)`` with ``k_pc = -1/L(j w_pc) > 0``.

    Detected as sign changes of ``sin(angle L) = Im L / |L|`` on the grid with
    ``Re L < 0``, refined by Brent's method in ``log10 w``; ``w = 0`` and ``w = inf`` are
    checked analytically (``L(0)`` and ``D`` are real for a real system).
    """
    out: list[tuple[float, float]] = []
    L0 = _eval_at_zero(L)
    if np.isfinite(L0) and L0.real < 0 and abs(L0.imag) <= 1e-12 * abs(L0):
        out.append((0.0, -1.0 / L0.real))

    def g_of(x: float) -> float:
        v = complex(_eval(L, 1j * 10.0**x))
        return v.imag / abs(v) if np.isfinite(v) and v != 0 else math.nan

    with np.errstate(all="ignore"):
        g = Lw.imag / np.abs(Lw)
    seen: list[float] = []
    for xr in _sign_roots(g, np.log10(w), g_of):
        v = complex(_eval(L, 1j * 10.0**xr))
        if not np.isfinite(v) or v == 0 or v.real >= 0 or abs(v.imag) > 1e-6 * abs(v):
            continue
        # reject the jump of sin(angle) across an undamped pole/zero pair (L passes through
        # infinity or zero, not through the negative real axis): there sin(angle) stays
        # away from 0 on both sides of the "root"
        g_left, g_right = g_of(xr - 1e-10), g_of(xr + 1e-10)
        if not (abs(g_left) < 1e-3 or abs(g_right) < 1e-3):
            continue
        wr = 10.0**xr
        if any(abs(wr - s) <= 1e-10 * wr for s in seen):
            continue
        seen.append(wr)
        out.append((wr, -1.0 / v.real))
    d = _feedthrough(Lss)
    if d < 0:
        out.append((math.inf, -1.0 / d))
    return out


def _gain_crossovers(L: System, w: np.ndarray, Lw: np.ndarray) -> list[tuple[float, complex]]:
    """Frequencies where ``|L(jw)| = 1``, refined by Brent's method on ``log|L|``."""

    def h_of(x: float) -> float:
        return float(np.log(np.abs(_eval(L, 1j * 10.0**x))))

    with np.errstate(all="ignore"):
        h = np.log(np.abs(Lw))
    out: list[tuple[float, complex]] = []
    for xr in _sign_roots(h, np.log10(w), h_of):
        wr = 10.0**xr
        out.append((wr, complex(_eval(L, 1j * wr))))
    return out


def _gain_interval(
    Lss: ct.StateSpace, cands: list[tuple[float, float]]
) -> tuple[float, float, float, float]:
    """Stability interval ``(k_lo, k_hi)`` of ``k L`` around ``k = 1``.

    The closed-loop poles of ``k L`` can reach the imaginary axis only at a candidate gain
    ``k_pc`` (a negative-real-axis crossing of ``L``), so stability is constant between
    consecutive candidates. Each such interval is tested by an eigenvalue computation at
    an interior gain (geometric mean), walking outward from the interval containing 1;
    candidates across which stability does not change (tangencies) are skipped.

    Returns ``(k_lo, k_hi, w_lo, w_hi)``; ``k_lo = 0`` / ``k_hi = inf`` (frequency nan) when
    there is no boundary.
    """
    ks = sorted({k for _, k in cands if np.isfinite(k) and k > 0})
    freq_of: dict[float, float] = {}
    for wpc, k in cands:
        freq_of.setdefault(k, wpc)

    def stable_at(k: float) -> bool:
        return _is_stable(_closed_loop_poles_gain(Lss, k))

    below = [k for k in ks if k < 1.0]
    above = [k for k in ks if k > 1.0]

    k_lo, w_lo = 0.0, math.nan
    for j in range(len(below) - 1, -1, -1):
        k_b = below[j]
        k_test = math.sqrt(k_b * below[j - 1]) if j > 0 else 0.1 * k_b
        if not stable_at(k_test):
            k_lo, w_lo = k_b, freq_of[k_b]
            break
    k_hi, w_hi = math.inf, math.nan
    for j, k_b in enumerate(above):
        k_test = math.sqrt(k_b * above[j + 1]) if j + 1 < len(above) else 10.0 * k_b
        if not stable_at(k_test):
            k_hi, w_hi = k_b, freq_of[k_b]
            break

    # Consistency: just inside each boundary (1 % of the way to k = 1 in log scale) must be
    # stable, otherwise a crossing between the boundary and 1 was missed
    for k_b in (k_lo, k_hi):
        if k_b == 0.0 or not np.isfinite(k_b):
            continue
        k_in = k_b**0.99
        if not stable_at(k_in):
            warnings.warn(
                f"gain-margin check failed: k = {k_in:.6g} inside the stability interval is "
                "unstable (a phase crossover was probably missed; refine omega)",
                RuntimeWarning,
                stacklevel=3,
            )
    return k_lo, k_hi, w_lo, w_hi


# --------------------------------------------------------------------------------------
# Disk margin (SISO)
# --------------------------------------------------------------------------------------
def _siso_disk_margin(
    L: System, Lss: ct.StateSpace, w: np.ndarray, Lw: np.ndarray
) -> tuple[float, float]:
    """Balanced disk margin ``1 / max |S - 1/2|`` and its frequency (closed loop stable).

    The grid maximum (and every local maximum within 1 % of it) is refined with a bounded
    scalar maximiser in ``log10 w``; ``w = 0`` and ``w = inf`` are evaluated exactly.
    """
    with np.errstate(all="ignore"):
        m = np.abs(1.0 / (1.0 + Lw) - 0.5)
    m = np.where(np.isnan(m), 0.0, m)  # 0/0 at a grid point on a pole-zero pair: skip
    L0 = _eval_at_zero(L)
    m0 = 0.5 if not np.isfinite(L0) else abs(1.0 / (1.0 + L0) - 0.5)
    d = _feedthrough(Lss)
    minf = abs(1.0 / (1.0 + d) - 0.5) if d != -1.0 else math.inf
    best, w_best = m0, 0.0
    if minf > best:
        best, w_best = minf, math.inf
    x = np.log10(w)

    def neg_m(xx: float) -> float:
        v = complex(_eval(L, 1j * 10.0**xx))
        return -abs(1.0 / (1.0 + v) - 0.5)

    gmax = float(np.max(m))
    n = m.size
    peaks = [
        i
        for i in range(n)
        if m[i] >= 0.99 * gmax and (i == 0 or m[i] >= m[i - 1]) and (i == n - 1 or m[i] >= m[i + 1])
    ]
    # a flat |S - 1/2| (e.g. L = K/s) makes every point a "peak": refine the 5 highest
    peaks = sorted(peaks, key=lambda i: -float(m[i]))[:5]
    for i in peaks:
        if float(m[i]) > best:
            best, w_best = float(m[i]), float(w[i])
        if not np.isfinite(m[i]):
            continue
        a, b = float(x[max(i - 1, 0)]), float(x[min(i + 1, n - 1)])
        if b <= a:
            continue
        res = minimize_scalar(neg_m, bounds=(a, b), method="bounded", options={"xatol": 1e-10})
        if -res.fun > best:
            best, w_best = float(-res.fun), float(10.0**res.x)
    if not np.isfinite(best):
        alpha = 0.0
    elif best <= 0.0:
        alpha = math.inf
    else:
        alpha = 1.0 / best
    if abs(alpha - 2.0) <= 2e-10:
        alpha = 2.0  # e.g. L = K/s, where |S - 1/2| = 1/2 at every w: remove round-off
    return alpha, w_best


# --------------------------------------------------------------------------------------
# Nyquist encirclements on an indented contour
# --------------------------------------------------------------------------------------
#: Budget of evaluation points of one contour segment of the Nyquist count; beyond it the
#: count is reported as not well defined instead of refining without end.
_MAX_CONTOUR_POINTS = 20000


def _arg_change(
    L: System, s_of_t, t0: np.ndarray, max_passes: int = 40, dmax: float = 0.3
) -> float:
    """Continuous change of ``arg(1 + L(s(t)))`` along ``t`` from ``t0[0]`` to ``t0[-1]`` (rad).

    ``t0`` are the initial (sorted) parameter samples; intervals whose wrapped angle step
    exceeds ``dmax`` rad are bisected until none does (or ``max_passes`` is reached).
    """
    t = np.unique(np.asarray(t0, dtype=float))
    z = 1.0 + _eval(L, s_of_t(t))
    for _ in range(max_passes):
        with np.errstate(all="ignore"):
            step = np.angle(z[1:] / z[:-1])
        bad = np.nonzero(~(np.abs(step) <= dmax))[0]
        if bad.size == 0:
            break
        if t.size + bad.size > _MAX_CONTOUR_POINTS:
            # the curve keeps jumping however finely it is sampled (1 + L passes through
            # or next to 0, or a pole cluster sits on the contour): the count is undefined
            return math.nan
        tm = 0.5 * (t[bad] + t[bad + 1])
        zm = 1.0 + _eval(L, s_of_t(tm))
        t = np.insert(t, bad + 1, tm)
        z = np.insert(z, bad + 1, zm)
    if not np.all(np.isfinite(z)):
        return math.nan
    with np.errstate(all="ignore"):
        return float(np.sum(np.angle(z[1:] / z[:-1])))


def _resonance_points(features: np.ndarray) -> np.ndarray:
    """Frequencies (rad/s) resolving lightly damped poles/zeros ``p`` (damping < 0.3).

    A resonance of half-width ``|Re p|`` can fall between two points of a log grid (a
    flexible mode with damping 0.001 is 0.2 % wide); 121 points over ``Im p +- 30 |Re p|``
    resolve it.
    """
    f = np.asarray(features, dtype=np.complex128)
    f = f[np.isfinite(f) & (f.imag > 0)]
    f = f[np.abs(f.real) < 0.3 * np.abs(f)]
    if f.size == 0:
        return np.zeros(0)
    u = np.linspace(-30.0, 30.0, 121)
    pts = (f.imag[:, None] + np.abs(f.real)[:, None] * u[None, :]).ravel()
    return pts[pts > 0]


def nyquist_encirclements(L: System, omega: np.ndarray | None = None) -> int:
    """Net **clockwise** encirclements of -1 by the Nyquist curve of a SISO loop.

    The upper half of the Nyquist contour (``s = j w``, ``w`` from 0 to ``inf``) is
    followed with quarter/half circles to the *right* of imaginary-axis poles (as
    python-control does by default), the change of ``arg(1 + L)`` is tracked with adaptive
    bisection, and conjugate symmetry gives the lower half. With this convention the
    Nyquist criterion is ``Z = N + P``, ``P`` = open-loop poles with ``Re p > 0``.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Continuous-time SISO loop.
    omega : numpy.ndarray, optional
        Frequency grid (rad/s) whose range bounds the contour segments; default grid as in
        :func:`loop_margins`. The part above ``omega.max()`` is closed to ``L(inf) = D``.

    Returns
    -------
    int
        ``N`` (clockwise positive). A warning is issued if the count is not close to an
        integer (e.g. a closed-loop pole on the imaginary axis).
    """
    _check_system(L, siso=True)
    Lss = ct.ss(L)
    w = _frequency_grid(L, omega)
    count, well_defined = _nyquist_count(L, Lss, w)
    if not well_defined:
        warnings.warn(
            "Nyquist encirclement count is not well defined (closed-loop pole on the "
            "imaginary axis or inside an indentation)",
            RuntimeWarning,
            stacklevel=2,
        )
    return count


def _axis_clusters(poles: np.ndarray) -> list[tuple[float, float, np.ndarray]]:
    """Imaginary-axis poles with ``Im p >= 0`` grouped into clusters.

    Returns ``(w0, extent, members)``: the axis point ``j w0`` the contour is indented
    around, the largest distance of a member pole from it, and the member poles.
    """
    poles = np.asarray(poles, dtype=np.complex128)
    ax = poles[_on_axis(poles)]
    ax = ax[ax.imag >= -_AXIS_REL_TOL * np.maximum(1.0, np.abs(ax))]
    ax = ax[np.argsort(ax.imag)]
    groups: list[list[complex]] = []
    for p in ax:
        if groups and p.imag - groups[-1][-1].imag <= _AXIS_REL_TOL * max(1.0, abs(p)):
            groups[-1].append(complex(p))
        else:
            groups.append([complex(p)])
    out = []
    for g in groups:
        w0 = float(np.mean([p.imag for p in g]))
        if abs(w0) <= _AXIS_REL_TOL:
            w0 = 0.0
        w0 = max(w0, 0.0)
        members = np.array(g, dtype=np.complex128)
        out.append((w0, float(np.max(np.abs(members - 1j * w0))), members))
    return out


def _indent_radius(w0: float, extent: float, members: np.ndarray, poles: np.ndarray, cl: np.ndarray,
                   zer: np.ndarray) -> tuple[float, bool]:
    """Radius of the contour's indentation around the axis cluster at ``j w0``, and whether
    it is clear of every other pole, zero and closed-loop pole (False: the count is not
    well defined)."""
    # the indentation must enclose the cluster (a repeated pole is split ~1e-8 by the
    # eigenvalue solver) and stay clear of every other pole, zero and closed-loop pole
    own = max(10.0 * extent, 1e-9 * max(1.0, w0))
    is_member = np.isin(poles, members)
    others = np.concatenate([poles[~is_member], cl[np.isfinite(cl)], zer])
    dist = np.abs(others - 1j * w0)
    d_min = float(dist.min()) if dist.size else math.inf
    clear = not d_min <= own  # a closed-loop pole/zero sits inside the cluster
    r = 1e-3 * min(1.0, d_min, max(w0, 1.0))
    return max(r, 2.0 * own), clear


def _contour_samples(w: np.ndarray, others_all: np.ndarray) -> tuple[float, np.ndarray]:
    """The top of the contour's axis run ``w_top`` and the base samples of the axis."""
    feats = np.abs(others_all[np.isfinite(others_all)])
    w_top = max(float(w.max()), 1e4 * max(1.0, float(feats.max()) if feats.size else 1.0))
    w_bot = float(w.min())
    base = np.concatenate(
        [
            np.logspace(math.log10(w_bot) - 3.0, math.log10(w_top), 2000),
            w,
            _resonance_points(others_all),
        ]
    )
    return w_top, base


def _upper_contour_angle(L: System, axis: list[tuple[float, float, np.ndarray]], poles: np.ndarray,
                         cl: np.ndarray, zer: np.ndarray, w_top: float, base: np.ndarray) -> tuple[float, bool]:
    """Argument change of ``1 + L`` along the upper half of the indented imaginary axis, from
    ``j 0`` to ``j w_top``, and whether every indentation was clear of the other features."""
    well_defined = True
    total = 0.0
    cursor = 0.0  # current position on the imaginary axis (rad/s)

    def axis_samples(a: float, b: float) -> np.ndarray:
        inner = base[(base > a) & (base < b)]
        return np.concatenate(([a, b], inner))

    def s_axis(t: np.ndarray) -> np.ndarray:
        return 1j * np.asarray(t, dtype=float)

    arc = np.linspace(0.0, 1.0, 50)
    for item in [*axis, None]:
        w0 = None if item is None else item[0]
        r = 0.0
        if item is not None:
            r, clear = _indent_radius(item[0], item[1], item[2], poles, cl, zer)
            well_defined = well_defined and clear
        if w0 is not None and w0 == 0.0:
            total += _arg_change(L, lambda t, r=r: r * np.exp(0.5j * np.pi * t), arc)
            cursor = r
            continue
        stop = w_top if w0 is None else max(w0 - r, cursor)
        if stop > cursor:
            pts = axis_samples(cursor, stop)
            if cursor == 0.0:  # start exactly at w = 0: add a linear run to the log grid
                first = float(np.min(pts[pts > 0])) if np.any(pts > 0) else stop
                pts = np.concatenate((pts, np.linspace(0.0, first, 20)))
            total += _arg_change(L, s_axis, pts)
        if w0 is None:
            break
        total += _arg_change(
            L, lambda t, w0=w0, r=r: 1j * w0 + r * np.exp(1j * np.pi * (np.asarray(t) - 0.5)), arc
        )
        cursor = w0 + r
    return total, well_defined


def _nyquist_count(L: System, Lss: ct.StateSpace, w: np.ndarray) -> tuple[int, bool]:
    """Clockwise encirclement count and whether it is well defined (see the public API)."""
    poles = _open_loop_poles(L)
    cl = np.asarray(_closed_loop_poles_gain(Lss, 1.0), dtype=np.complex128)
    try:
        zer = np.asarray(L.zeros(), dtype=np.complex128)
    except Exception:
        zer = np.zeros(0, dtype=np.complex128)
    axis = _axis_clusters(poles)
    others_all = np.concatenate([poles, cl[np.isfinite(cl)], zer])
    w_top, base = _contour_samples(w, others_all)
    total, well_defined = _upper_contour_angle(L, axis, poles, cl, zer, w_top, base)
    # close from j*w_top to j*inf, where L -> D
    z_top = 1.0 + complex(_eval(L, 1j * w_top))
    z_inf = 1.0 + _feedthrough(Lss)
    if z_inf != 0 and np.isfinite(z_top) and z_top != 0:
        total += float(np.angle(z_inf / z_top))
    n_cw = -total / math.pi  # full contour = 2 x upper half; / (2 pi)
    cl_on_axis = bool(np.any(np.abs(cl.real) <= _stability_tol(cl))) if cl.size else False
    if not math.isfinite(n_cw):
        return 0, False
    count = int(round(n_cw))
    if abs(n_cw - count) > 0.05 or cl_on_axis:
        well_defined = False
    if abs(n_cw - count) > 0.05 and not cl_on_axis:
        warnings.warn(
            f"Nyquist encirclement count {n_cw:.3f} is not an integer (refine omega?)",
            RuntimeWarning,
            stacklevel=3,
        )
    return count, well_defined


def _gain_margins(L: System, Lss: ct.StateSpace, w: np.ndarray, Lw: np.ndarray, cl_stable: bool) -> dict[str, Any]:
    """The lower and upper gain margins of :func:`loop_margins` (nan when the closed loop is
    unstable) and the phase crossovers, as :class:`LoopMargins` fields."""
    pcs = _phase_crossovers(L, Lss, w, Lw)
    phase_freqs = tuple(sorted(float(wp) for wp, _ in pcs))
    if cl_stable:
        k_lo, k_hi, w_lo, w_hi = _gain_interval(Lss, pcs)
        gm_lo_db = math.inf if k_lo == 0.0 else -20.0 * math.log10(k_lo)
        gm_hi_db = math.inf if math.isinf(k_hi) else 20.0 * math.log10(k_hi)
    else:
        k_lo = k_hi = w_lo = w_hi = gm_lo_db = gm_hi_db = math.nan
    return {"gain_margin_lower": float(k_lo), "gain_margin_upper": float(k_hi),
            "gain_margin_lower_dB": float(gm_lo_db), "gain_margin_upper_dB": float(gm_hi_db),
            "phase_crossovers_rad_s": phase_freqs, "gain_margin_lower_freq_rad_s": float(w_lo),
            "gain_margin_upper_freq_rad_s": float(w_hi)}


def _phase_delay_margins(L: System, w: np.ndarray, Lw: np.ndarray, cl_stable: bool) -> dict[str, Any]:
    """The phase and delay margins of :func:`loop_margins` (nan when the closed loop is
    unstable) and the gain crossovers, as :class:`LoopMargins` fields."""
    gcs = _gain_crossovers(L, w, Lw)
    gain_freqs = tuple(float(wc) for wc, _ in gcs)
    if not gcs:
        pm, w_pm, dm = math.inf, math.nan, math.inf
    else:
        dist, lags = [], []
        for wc, v in gcs:
            rel = math.degrees(math.atan2(v.imag, v.real)) + 180.0  # phase above -180
            wrapped = (rel + 180.0) % 360.0 - 180.0  # (-180, 180]
            dist.append(abs(wrapped))
            lags.append(math.radians(rel % 360.0) / wc)  # lag needed to reach -180
        j = int(np.argmin(dist))
        pm, w_pm, dm = float(dist[j]), float(gcs[j][0]), float(min(lags))
    if not cl_stable:
        pm, dm = math.nan, math.nan
    return {"phase_margin_deg": pm, "crossover_rad_s": w_pm, "delay_margin_s": dm,
            "gain_crossovers_rad_s": gain_freqs}


def _disk_margins(L: System, Lss: ct.StateSpace, w: np.ndarray, Lw: np.ndarray, cl_stable: bool) -> dict[str, Any]:
    """The disk margin of :func:`loop_margins` (0 when the closed loop is unstable) and the
    gain and phase margins it guarantees, as :class:`LoopMargins` fields."""
    if cl_stable:
        alpha, w_dm = _siso_disk_margin(L, Lss, w, Lw)
    else:
        alpha, w_dm = 0.0, math.nan
    dgm_lo, dgm_hi, dpm = _gain_margin_ratios(alpha)
    return {"disk_margin_alpha": float(alpha), "disk_gain_margin_lower": dgm_lo, "disk_gain_margin_upper": dgm_hi,
            "disk_phase_margin_deg": dpm, "disk_margin_freq_rad_s": float(w_dm)}


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------
def loop_margins(L: System, omega: np.ndarray | None = None, *, nyquist: bool = True) -> LoopMargins:
    """Gain (lower and upper), phase, delay and disk margins of a SISO loop.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Continuous-time SISO loop transfer function (negative unity feedback), possibly
        open-loop unstable. Should be a minimal realization.
    omega : numpy.ndarray, optional
        Frequency grid in rad/s used to bracket the crossovers and the disk-margin peak.
        Default ``np.logspace(-4, 4, 4000)`` extended (at 500 points/decade) to two decades
        beyond the pole/zero magnitudes. A user grid keeps its range; crossovers outside
        it, or two crossings inside one grid cell, are missed. Either grid is augmented
        with 121 points around each lightly damped (damping < 0.3) open-loop pole, zero and
        closed-loop pole, so narrow flexible-mode resonances are not stepped over.
        ``w = 0`` and ``w = inf`` are always examined analytically.
    nyquist : bool, default True
        Count the Nyquist encirclements (the consistency check of the margins). With
        False the count is skipped: ``nyquist_encirclements`` is 0 and
        ``nyquist_consistent`` False (not checked); the caller checks the margins another
        way (:func:`launchctl.design.flown.verify_margins` checks them by eigenvalues).

    Returns
    -------
    LoopMargins
        See :class:`LoopMargins`. With an unstable nominal closed loop the gain, phase and
        delay margins are ``nan`` and ``disk_margin_alpha`` is 0.

    Notes
    -----
    * Phase crossovers: every sign change of ``Im L(jw) / |L(jw)|`` with ``Re L < 0`` on
      the grid, refined with :func:`scipy.optimize.brentq`, plus ``w = 0`` when ``L(0)`` is
      real negative (an unstable rigid body often has this; python-control's
      frequency-response margins miss it) and ``w = inf`` when ``D < 0``.
    * Each crossover gives a candidate gain ``k = 1/|L(j w_pc)|``. Closed-loop stability of
      ``k L`` is constant between candidates; it is checked by eigenvalues at one gain in
      each interval, walking outward from ``k = 1`` until the first unstable interval on
      each side. This classifies every candidate as lower / upper / irrelevant.
    * Gain crossovers ``|L| = 1`` are refined the same way; see
      :class:`LoopMargins` for the phase and delay margin definitions.
    """
    _check_system(L, siso=True)
    Lss = L if isinstance(L, ct.StateSpace) else ct.ss(L)
    cl_poles = _unity_feedback_poles(Lss)
    w = _frequency_grid(L, omega, cl_poles)
    Lw = _eval(L, 1j * w)

    cl_stable = _is_stable(cl_poles)
    p_rhp = _n_open_loop_rhp(_open_loop_poles(L))

    # ---- gain, phase, delay and disk margins ----
    gain = _gain_margins(L, Lss, w, Lw, cl_stable)
    phase = _phase_delay_margins(L, w, Lw, cl_stable)
    disk = _disk_margins(L, Lss, w, Lw, cl_stable)

    # ---- Nyquist ----
    if nyquist:
        n_cw, well_defined = _nyquist_count(L, Lss, w)
        z_nyq = n_cw + p_rhp
        consistent = well_defined and (z_nyq == _n_rhp(cl_poles)) and ((z_nyq == 0) == cl_stable)
    else:
        n_cw, consistent = 0, False

    return LoopMargins(**gain, **phase, **disk, nyquist_encirclements=n_cw, open_loop_unstable_poles=p_rhp,
                       closed_loop_stable=cl_stable, nyquist_consistent=bool(consistent),
                       closed_loop_poles=tuple(complex(p) for p in cl_poles))


def _mimo_response(L: System, w: np.ndarray) -> np.ndarray:
    """``L(jw)`` as an array of shape ``(n_w, p, m)``."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        val = L(1j * w, squeeze=False, warn_infinite=False)
    return np.moveaxis(np.asarray(val, dtype=np.complex128), -1, 0)


def _mimo_grid(L: System, omega: np.ndarray | None) -> np.ndarray:
    """Grid of :func:`_frequency_grid` with ``w = 0`` prepended when ``L(0)`` is finite.

    Grid points that fall on an imaginary-axis pole (``L(jw)`` infinite) are dropped.
    """
    w = _frequency_grid(L, omega)
    poles = _open_loop_poles(L)
    if not np.any(np.abs(poles) <= _AXIS_REL_TOL):
        w = np.concatenate(([0.0], w))
    axis = poles[_on_axis(poles)]
    if axis.size:
        dist = np.min(np.abs(1j * w[:, None] - axis[None, :]), axis=1)
        w = w[dist > 1e-6 * np.maximum(1.0, w)]
    return w


def unstructured_disk_margin(L: System, omega: np.ndarray | None = None) -> float:
    """Balanced disk margin against a full complex perturbation, by SVD.

    ``alpha_u = 1 / max_w sigma_max(S(jw) - I/2)``, ``S = (I + L)^-1``, evaluated with
    numpy on the grid (independent of slycot). For a SISO loop it equals the disk margin.
    For MIMO it is a lower bound of the multiloop (diagonal-perturbation) margin.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Square continuous-time loop.
    omega : numpy.ndarray, optional
        Grid (rad/s); default as in :func:`loop_margins`; ``w = 0`` is added when ``L(0)``
        is finite.

    Returns
    -------
    float
        ``alpha_u`` (dimensionless); 0 if ``feedback(L, I)`` is unstable.
    """
    _check_system(L, siso=False)
    n = L.noutputs
    if not _is_stable(np.asarray(ct.feedback(ct.ss(L), np.eye(n)).poles())):
        return 0.0
    w = _mimo_grid(L, omega)
    Lw = _mimo_response(L, w)
    eye = np.eye(n)
    M = np.linalg.inv(eye + Lw) - 0.5 * eye
    smax = np.linalg.svd(M, compute_uv=False)[:, 0]
    return float(1.0 / np.max(smax))


def mimo_disk_margin(L_mimo: System, omega: np.ndarray | None = None) -> MimoDiskMargin:
    """Multiloop (simultaneous, balanced) disk margin of a square MIMO loop.

    Uses :func:`control.disk_margins` with ``skew = 0`` (needs slycot for MIMO): at each
    grid frequency it returns ``1 / mu(S - I/2)`` for diagonal complex uncertainty
    (``mu`` upper bound from slycot ``ab13md``; exact for up to 3 loops), and the margin is
    the grid minimum. Loop-at-a-time SISO margins are given by :func:`loop_margins`.

    Parameters
    ----------
    L_mimo : control.StateSpace or control.TransferFunction
        Square continuous-time loop (break at the plant input or output, negative unity
        feedback).
    omega : numpy.ndarray, optional
        Grid (rad/s); default as in :func:`loop_margins`; ``w = 0`` is added when ``L(0)``
        is finite. The worst case is not refined between grid points.

    Returns
    -------
    MimoDiskMargin
        See :class:`MimoDiskMargin`. With an unstable nominal closed loop ``alpha`` is 0.
    """
    _check_system(L_mimo, siso=False)
    n = L_mimo.noutputs
    w = _mimo_grid(L_mimo, omega)
    stable = _is_stable(np.asarray(ct.feedback(ct.ss(L_mimo), np.eye(n)).poles()))
    if not stable:
        lo, hi, pm = _gain_margin_ratios(0.0)
        return MimoDiskMargin(0.0, lo, hi, pm, math.nan, 0.0, False)
    dm, _, _ = ct.disk_margins(L_mimo, w, skew=0.0, returnall=True)
    dm = np.asarray(dm, dtype=float)
    i = int(np.argmin(dm))
    alpha = float(dm[i])
    lo, hi, pm = _gain_margin_ratios(alpha)
    return MimoDiskMargin(
        alpha=alpha,
        gain_margin_lower=lo,
        gain_margin_upper=hi,
        phase_margin_deg=pm,
        worst_freq_rad_s=float(w[i]),
        alpha_unstructured=unstructured_disk_margin(L_mimo, omega),
        closed_loop_stable=True,
    )


def pade_delay(T_s: float, order: int = 2) -> ct.TransferFunction:
    """Pade approximation of the pure delay ``exp(-s T_s)``.

    Parameters
    ----------
    T_s : float
        Delay in seconds (>= 0).
    order : int, default 2
        Numerator and denominator degree (>= 1). The approximation is all-pass; its phase
        is accurate to well below 1 deg up to roughly ``w T_s ~ order``.

    Returns
    -------
    control.TransferFunction
        ``num(s)/den(s)`` from :func:`control.pade`.
    """
    if not (math.isfinite(T_s) and T_s >= 0):
        raise ValueError("T_s must be a finite, non-negative delay in seconds")
    if int(order) != order or order < 1:
        raise ValueError("order must be a positive integer")
    num, den = ct.pade(float(T_s), int(order))
    return ct.tf(num, den)
