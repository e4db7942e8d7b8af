"""Statistics of a Monte Carlo campaign: pass-probability bounds and time-history envelopes.

Pass probabilities
------------------
A campaign of ``n`` independent runs of which ``k`` meet a requirement is a binomial
sample. The *exact* (Clopper-Pearson) bounds on the pass probability ``p`` invert the
binomial tail: the one-sided lower bound ``p_L`` at confidence ``c`` is the ``p`` at which
``P(X >= k | n, p_L) = 1 - c``, which is the beta quantile

    p_L = B^-1(1 - c; k, n - k + 1)        (p_L = 0 for k = 0)

and for ``k = n`` reduces to ``p_L = (1 - c)^(1/n)``. The number of runs, all passing,
that shows reliability ``R`` at confidence ``c`` (the *success-run theorem*) is then
``n = ceil(ln(1 - c) / ln R)`` (59 runs for 95 %, 299 for 99 %, 2995 for 99.9 %, all at
95 % confidence).

Envelopes
---------
:func:`percentile_envelopes` interpolates each run's history onto a common time grid and
takes percentiles across the runs at every grid time (runs that do not cover a grid time
are left out there; ``count`` says how many runs made each point).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from launchctl.errors import ConfigError

__all__ = [
    "Envelopes",
    "clopper_pearson_interval",
    "clopper_pearson_lower",
    "percentile_envelopes",
    "zero_failure_runs",
]


def check_count(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int (an integer, not a bool, >= ``minimum``), else a ConfigError naming ``name``.

    Parameters
    ----------
    name : str
        The value's name in the message.
    value : Any
        The value to check (any :class:`numbers.Integral` but bool).
    minimum : int
        Smallest value allowed.

    Returns
    -------
    int
        ``value`` as an int.

    Raises
    ------
    ConfigError
        When ``value`` is not an integer or is below ``minimum``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    v = operator.index(value)
    if v < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {v}")
    return v


def _open_unit(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not (0.0 < v < 1.0):
        raise ConfigError(f"{name} must be in (0, 1), got {v}")
    return v


def _k_n(successes: Any, n: Any) -> tuple[int, int]:
    n_ = check_count("n", n, 1)
    k_ = check_count("successes", successes, 0)
    if k_ > n_:
        raise ConfigError(f"successes must be <= n, got {k_} > {n_}")
    return k_, n_


def clopper_pearson_lower(successes: int, n: int, confidence: float = 0.95) -> float:
    """One-sided exact lower confidence bound on the pass probability.

    ``B^-1(1 - confidence; k, n - k + 1)``; 0 for ``k = 0`` and exactly
    ``(1 - confidence) ** (1 / n)`` for ``k = n``.

    Parameters
    ----------
    successes : int
        Passing runs ``k``, in [0, n].
    n : int
        Runs, >= 1.
    confidence : float, optional
        Confidence level, in (0, 1) (default 0.95).

    Returns
    -------
    float
        The lower bound ``p_L`` on the pass probability, in [0, 1).

    Raises
    ------
    ConfigError
        For counts that are not integers in range or a confidence outside (0, 1).
    """
    k, n_ = _k_n(successes, n)
    c = _open_unit("confidence", confidence)
    if k == 0:
        return 0.0
    if k == n_:
        return float((1.0 - c) ** (1.0 / n_))
    from scipy.stats import beta

    return float(beta.ppf(1.0 - c, k, n_ - k + 1))


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided exact (Clopper-Pearson) interval ``(lower, upper)`` on the pass probability.

    ``lower = B^-1(a/2; k, n - k + 1)`` (0 for ``k = 0``) and
    ``upper = B^-1(1 - a/2; k + 1, n - k)`` (1 for ``k = n``), ``a = 1 - confidence``.

    Parameters
    ----------
    k : int
        Passing runs, in [0, n].
    n : int
        Runs, >= 1.
    confidence : float, optional
        Two-sided confidence level, in (0, 1) (default 0.95).

    Returns
    -------
    lower, upper : float
        The interval on the pass probability, ``0 <= lower <= upper <= 1``.

    Raises
    ------
    ConfigError
        For counts that are not integers in range or a confidence outside (0, 1).
    """
    k_, n_ = _k_n(k, n)
    c = _open_unit("confidence", confidence)
    a = 1.0 - c
    from scipy.stats import beta

    lo = 0.0 if k_ == 0 else float(beta.ppf(a / 2.0, k_, n_ - k_ + 1))
    hi = 1.0 if k_ == n_ else float(beta.ppf(1.0 - a / 2.0, k_ + 1, n_ - k_))
    return lo, hi


def zero_failure_runs(reliability: float, confidence: float = 0.95) -> int:
    """Runs, all passing, needed to show ``reliability`` at ``confidence`` (success-run theorem).

    ``ceil(ln(1 - confidence) / ln(reliability))``, guarded against rounding: the result is
    the smallest ``n`` with ``reliability ** n <= 1 - confidence``.

    Parameters
    ----------
    reliability : float
        Pass probability to show, in (0, 1).
    confidence : float, optional
        Confidence level, in (0, 1) (default 0.95).

    Returns
    -------
    int
        The number of runs, >= 1 (59 for 0.95 at 95 %).

    Raises
    ------
    ConfigError
        For a reliability or confidence outside (0, 1).
    """
    r = _open_unit("reliability", reliability)
    c = _open_unit("confidence", confidence)
    n = max(1, math.ceil(math.log(1.0 - c) / math.log(r)))
    # a ratio that is an integer up to rounding (e.g. 0.5, 0.75 -> 2.0000000000000004)
    while n > 1 and r ** (n - 1) <= (1.0 - c) * (1.0 + 1e-12):
        n -= 1
    return n


# ----------------------------------------------------------------------- envelopes
@dataclass(frozen=True)
class Envelopes:
    """Percentile envelopes of a time history across runs.

    Attributes
    ----------
    t : ndarray (G,)
        The time grid.
    percentiles : tuple of float
        The percentiles, in the order of ``values``' first axis.
    values : ndarray (P, G) or (P, G, K)
        ``values[i]`` is the ``percentiles[i]`` envelope (NaN where no run covers the time).
    count : ndarray (G,) of int
        Number of runs that cover each grid time.
    n_runs : int
        Number of histories given.
    """

    t: np.ndarray
    percentiles: tuple[float, ...]
    values: np.ndarray
    count: np.ndarray
    n_runs: int

    def __getitem__(self, percentile: float) -> np.ndarray:
        """The envelope of one percentile, e.g. ``env[95]``."""
        for i, p in enumerate(self.percentiles):
            if p == float(percentile):
                return self.values[i]
        raise KeyError(f"percentile {percentile} not computed (have {list(self.percentiles)})")


def percentile_envelopes(t_grid: Any, histories: Iterable[tuple[Any, Any]],
                         percentiles: Sequence[float] = (1, 5, 50, 95, 99), *,
                         outside: str = "nan") -> Envelopes:
    """Percentile envelopes of time histories on a common grid.

    Parameters
    ----------
    t_grid : array (G,)
        Increasing grid times.
    histories : iterable of ``(t, y)``
        One pair per run: ``t`` (N,) non-decreasing, ``y`` (N,) or (N, K). May be a
        generator (e.g. :meth:`CampaignStore.histories`): only the interpolated grid values
        (G floats per run) are kept.
    percentiles : sequence of float in [0, 100]
        The percentiles to compute (default 1, 5, 50, 95, 99).
    outside : ``"nan"`` or ``"hold"``
        A grid time outside a run's time span: ``"nan"`` leaves the run out there (a run
        that ended early does not vote after its end); ``"hold"`` holds its first/last
        value.

    Returns
    -------
    Envelopes
        The grid, the percentiles, their values (P, G) or (P, G, K), the count of runs
        covering each grid time and the number of histories.

    Raises
    ------
    ConfigError
        For a bad grid, percentile, ``outside`` or history, or no history at all.
    """
    grid = np.asarray(t_grid, dtype=np.float64)
    if grid.ndim != 1 or grid.size < 1:
        raise ConfigError(f"t_grid must be a 1-D array with at least one point, got shape {grid.shape}")
    if not np.all(np.isfinite(grid)) or np.any(np.diff(grid) <= 0):
        raise ConfigError("t_grid must be finite and strictly increasing")
    if outside not in ("nan", "hold"):
        raise ConfigError(f"outside must be 'nan' or 'hold', got {outside!r}")
    ps = tuple(float(p) for p in percentiles)
    if not ps or any(not (0.0 <= p <= 100.0) for p in ps):
        raise ConfigError(f"percentiles must be a non-empty list of numbers in [0, 100], got {list(percentiles)}")

    rows: list[np.ndarray] = []
    width: int | None = None
    for i, (t, y) in enumerate(histories):
        tt = np.asarray(t, dtype=np.float64)
        yy = np.asarray(y, dtype=np.float64)
        if tt.ndim != 1 or tt.size < 1:
            raise ConfigError(f"history {i}: t must be 1-D and non-empty, got shape {tt.shape}")
        if yy.ndim not in (1, 2) or yy.shape[0] != tt.size:
            raise ConfigError(f"history {i}: y must have shape ({tt.size},) or ({tt.size}, K), got {yy.shape}")
        if np.any(np.diff(tt) < 0) or not np.all(np.isfinite(tt)):
            raise ConfigError(f"history {i}: t must be finite and non-decreasing")
        y2 = yy.reshape(tt.size, -1)
        w = y2.shape[1] if yy.ndim == 2 else 0
        if width is None:
            width = w
        elif w != width:
            raise ConfigError(f"history {i}: y has {w or 1} column(s), the first history had {width or 1}")
        out = np.empty((grid.size, y2.shape[1]))
        for j in range(y2.shape[1]):
            out[:, j] = np.interp(grid, tt, y2[:, j])
        if outside == "nan":
            out[(grid < tt[0]) | (grid > tt[-1])] = np.nan
        rows.append(out if yy.ndim == 2 else out[:, 0])
    if not rows:
        raise ConfigError("percentile_envelopes needs at least one history")
    stack = np.stack(rows)  # (R, G) or (R, G, K)
    covered = np.isfinite(stack) if stack.ndim == 2 else np.isfinite(stack).all(axis=2)
    count = covered.sum(axis=0)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns -> NaN
            values = np.nanpercentile(stack, ps, axis=0)
    return Envelopes(t=grid, percentiles=ps, values=np.asarray(values), count=count,
                     n_runs=len(rows))
