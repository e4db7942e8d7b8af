"""Figures of simulation results: the one module of the project that draws.

Everything here uses matplotlib's object API on the Agg canvas
(:class:`matplotlib.figure.Figure` + :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`);
nothing touches ``pyplot``, so no global figure state is created or leaked and the
functions are safe in scripts, tests and worker processes. Each plotting function
takes :class:`~launchctl.flight.sim.SimResult` objects and returns a ``Figure``;
:func:`save_figure` writes it as a PNG atomically (temporary file in the same folder,
then rename; see :func:`launchctl.io.atomic_write_bytes`).

Signals are given as ``(name, scale, unit_label)`` or ``(name, scale, unit_label,
quantity_label)`` tuples: ``name`` is any :meth:`SimResult.signals` name (or a
callable ``f(result) -> array``, which then needs the quantity label), the values
are multiplied by ``scale`` and the axis reads ``"<quantity> [<unit_label>]"``.
Angles in radians are plotted in degrees by passing ``scale=RAD2DEG``.
"""

from __future__ import annotations

import dataclasses
import io
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from launchctl.flight.sim import SimResult
from launchctl.io import atomic_write_bytes

RAD2DEG = 180.0 / math.pi

#: Human-readable quantity names of the signals most figures use.
QUANTITY_LABELS: dict[str, str] = {
    "x_E": "cross-range X", "y_E": "downrange Y", "z_E": "altitude Z",
    "vx_E": "velocity V_X", "vy_E": "velocity V_Y", "vz_E": "velocity V_Z",
    "p_B": "body rate p", "q_B": "body rate q", "r_B": "body rate r",
    "xi": "nozzle angle xi", "zeta_L": "nozzle angle zeta_L", "zeta_R": "nozzle angle zeta_R",
    "xi_act_rad": "nozzle angle xi", "zeta_L_act_rad": "nozzle angle zeta_L",
    "zeta_R_act_rad": "nozzle angle zeta_R",
    "psi_rad": "Psi (roll)", "theta_rad": "Theta", "phi_rad": "Phi",
    "psi_ref_rad": "Psi reference", "theta_ref_rad": "Theta reference",
    "phi_ref_rad": "Phi reference",
    "alpha_rad": "angle of attack alpha", "mach": "Mach number",
    "dynamic_pressure_Pa": "dynamic pressure", "airspeed_mps": "airspeed",
    "lift_N": "lift", "drag_N": "drag", "thrust_N": "thrust (total)",
    "thrust_L_N": "thrust T_L", "thrust_R_N": "thrust T_R",
    "mass_kg": "mass", "cg_m": "CG station from the base", "J_s_kgm2": "J_s (transverse inertia)",
    "J_zz_kgm2": "J_zz (axial inertia)", "cop_station_m": "CoP station from the base",
    "CL": "lift coefficient C_L", "CD": "drag coefficient C_D",
}

SignalSpec = tuple  # (name | callable, scale, unit_label[, quantity_label])

# a fixed colour cycle so the same case keeps its colour across figures
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


# ---------------------------------------------------------------------- basics
def new_figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None,
               sharex: bool | str = False, title: str | None = None,
               projection: str | None = None) -> tuple[Figure, np.ndarray]:
    """A pyplot-free figure on an Agg canvas and its axes as a 2-D array.

    Parameters
    ----------
    nrows, ncols : int, default 1
        Grid of axes.
    figsize : (float, float), optional
        Figure size, inches; default 5.2 per column + 0.8 wide, 2.6 per row + 1.0 high.
    sharex : bool or str, default False
        As :meth:`matplotlib.figure.Figure.subplots`.
    title : str, optional
        Figure title (``suptitle``).
    projection : str, optional
        Projection of every axes (``"3d"``, ``"polar"``).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure (constrained layout).
    axes : numpy.ndarray (nrows, ncols)
        Its axes.
    """
    if figsize is None:
        figsize = (5.2 * ncols + 0.8, 2.6 * nrows + 1.0)
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    kw: dict[str, Any] = {"squeeze": False, "sharex": sharex}
    if projection is not None:
        kw["subplot_kw"] = {"projection": projection}
    axes = fig.subplots(nrows, ncols, **kw)
    if title:
        fig.suptitle(title)
    return fig, axes


def figure_png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """The figure rendered as PNG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (given an Agg canvas if it has none).
    dpi : int, default 110
        Resolution, dots per inch.

    Returns
    -------
    bytes
        The PNG file's content.
    """
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (creating the folder); returns the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or pathlib.Path
        The file; another suffix is replaced by ``.png``.
    dpi : int, default 110
        Resolution, dots per inch.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    p = Path(path)
    if p.suffix.lower() != ".png":
        p = p.with_suffix(".png")
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(p, figure_png_bytes(fig, dpi=dpi))
    return p


def _spec(spec: Sequence[Any]) -> tuple[str | Callable[[SimResult], np.ndarray], float, str, str]:
    if len(spec) == 3:
        name, scale, unit = spec
        if callable(name):
            raise ValueError("a callable signal needs a quantity label: (f, scale, unit, label)")
        label = QUANTITY_LABELS.get(name) or readable(name)
    elif len(spec) == 4:
        name, scale, unit, label = spec
    else:
        raise ValueError(f"signal spec must be (name, scale, unit[, label]), got {spec!r}")
    return name, float(scale), str(unit), str(label)


def _values(r: SimResult, name: str | Callable[[SimResult], np.ndarray]) -> np.ndarray:
    return np.asarray(name(r) if callable(name) else r[name], dtype=float)


def time_window(r: SimResult, t_start_s: float = -math.inf, t_end_s: float = math.inf) -> SimResult:
    """A copy of ``r`` holding only the samples with ``t_start_s <= t <= t_end_s``.

    Parameters
    ----------
    r : SimResult
        The run.
    t_start_s, t_end_s : float
        The window, s (default: unbounded).

    Returns
    -------
    SimResult
        The run restricted to the window (time, states, auxiliaries, commands, reference).
    """
    k = (r.t >= t_start_s) & (r.t <= t_end_s)
    return dataclasses.replace(r, t=r.t[k], x=r.x[k], aux=r.aux[k], cmd=r.cmd[k], ref=r.ref[k])


def axis_label(quantity: str, unit: str) -> str:
    """``"quantity [unit]"`` (``[-]`` for dimensionless).

    Parameters
    ----------
    quantity : str
        The quantity's name.
    unit : str
        Its unit; ``""`` for dimensionless.

    Returns
    -------
    str
        The axis label.
    """
    return f"{quantity} [{unit or '-'}]"


#: Engineering names of the operating points the step tests and reports use (code keys).
OPERATING_POINT_LABELS: dict[str, str] = {"liftoff": "Liftoff", "mach1": "Ma = 1", "max_q": "Max q",
                                          "burnout": "Burnout"}

#: Words for code identifiers (snake_case keys) a figure may show; any other snake_case
#: word is shown with its underscores as spaces (:func:`readable`).
READABLE_NAMES: dict[str, str] = {
    **OPERATING_POINT_LABELS,
    # requirement keys of the verification and the Monte Carlo campaigns
    "attitude_error_max": "attitude error, max", "attitude_error_rms": "attitude error, RMS",
    "qalpha": "q alpha", "nozzle_saturation": "nozzle angle", "out_of_plane": "out-of-plane drift |X|",
    "burnout_target": "burnout state", "completed": "flight completed",
    "aero_table_covers_flight": "aero table coverage",
    # dispersion parameters that read badly with spaces alone
    "cd0": "drag coefficient C_D0", "cl_alpha": "lift slope C_L_alpha", "cg_station": "CG station",
    "cop_station": "CoP station", "imu_station": "IMU station",
    # break points of the flown loop (launchctl.design.flown)
    "xi_cmd": "nozzle command xi", "zeta_cmd": "nozzle command zeta",
    "zeta_diff": "differential nozzle command zeta_L - zeta_R",
    "psi_meas": "sensed Psi", "theta_meas": "sensed Theta", "phi_meas": "sensed Phi",
    "p_meas": "sensed rate p", "q_meas": "sensed rate q", "r_meas": "sensed rate r",
    "psi_ref": "guidance Psi reference", "theta_ref": "guidance Theta reference",
    "phi_ref": "guidance Phi reference",
}

# a code identifier: lowercase words joined by underscores, the first of two letters or more
# (symbols with a subscript such as v_c, k_p or zeta_L are not code names)
# the slosh and bending states (launchctl.core.model.EXT_STATE_NAMES)
READABLE_NAMES.update({f"slosh_{k}_{a}{r}": f"slosh {'rate' if r else 'angle'}, {tank} tank ({a} plane)"
                       for k, tank in (("ox", "oxidizer"), ("fu", "fuel")) for a in "xy" for r in ("", "_rate")})
READABLE_NAMES.update({f"eta_{a}{i}{r}": f"bending mode {i}{' rate' if r else ''} ({a} plane)"
                       for a in "xy" for i in range(1, 4) for r in ("", "_rate")})
_CODE_WORDS = re.compile(r"(?<![A-Za-z0-9_])(?:cd0|mach1)(?![A-Za-z0-9_])")
_SNAKE = re.compile(r"(?<![A-Za-z0-9_])[a-z]{2,}[a-z0-9]*(?:_[a-z0-9]+)+(?![A-Za-z0-9_])")


def readable(text: str) -> str:
    """``text`` with every snake_case code identifier in words (:data:`READABLE_NAMES`,
    else the underscores as spaces): ``"max_q"`` -> ``"Max q"``,
    ``"|wind_peak|"`` -> ``"|wind peak|"``. Symbols such as ``zeta_L`` are kept.

    Parameters
    ----------
    text : str
        Any text (its ``str``).

    Returns
    -------
    str
        The text for a figure.
    """
    text = str(text)
    if text in READABLE_NAMES:
        return READABLE_NAMES[text]
    text = _SNAKE.sub(lambda m: READABLE_NAMES.get(m.group(0), m.group(0).replace("_", " ")), text)
    return _CODE_WORDS.sub(lambda m: READABLE_NAMES[m.group(0)], text)


class _MarkLabelLayout(Artist):
    """Stacks the labels of the time markers of one axes at draw time.

    The labels' places are only known once the axis limits and the layout are final, so
    this (invisible, zero-size) artist is drawn first among the axes' children and then
    places each label: right of its line (left of it where it would leave the axes),
    in the top row where it overlaps no other label, else in a new row below.
    """

    _PAD_PT = 2.0  # gap between a line and its label, and between labels in a row

    def __init__(self) -> None:
        super().__init__()
        self.labels: list[tuple[Any, int]] = []  # (annotation, lowest row allowed)
        self.set_in_layout(False)
        self.set_zorder(-1e9)

    def layout(self, renderer: Any) -> None:
        ax = self.axes
        if ax is None:
            return
        box = ax.bbox
        pt = renderer.points_to_pixels(1.0)
        placed: list[tuple[float, float, Any, int, float, float]] = []
        for ann, row0 in self.labels:
            x = float(ax.transData.transform((ann.xy[0], 0.0))[0])
            inside = box.x0 - 0.5 <= x <= box.x1 + 0.5
            ann.set_visible(inside)
            if not inside:
                continue
            ann.set_horizontalalignment("left")
            ann.xyann = (self._PAD_PT, -self._PAD_PT)
            bb = ann.get_window_extent(renderer)
            w, h = bb.width, bb.height
            left = x + self._PAD_PT * pt
            if left + w > box.x1 and x - self._PAD_PT * pt - w >= box.x0:
                left = x - self._PAD_PT * pt - w  # flip to the left of its line
                ann.set_horizontalalignment("right")
                ann.xyann = (-self._PAD_PT, -self._PAD_PT)
            placed.append((left, left + w, ann, row0, h, float(ann.xyann[0])))
        rows: list[float] = []  # right edge of the last label in each row (pixels)
        for left, right, ann, row0, h, dx in sorted(placed, key=lambda p: p[0]):
            r = row0
            while r < len(rows) and rows[r] + self._PAD_PT * pt > left:
                r += 1
            while len(rows) <= r:
                rows.append(-math.inf)
            rows[r] = right
            ann.xyann = (dx, -self._PAD_PT - r * (h / pt + 1.0))

    def draw(self, renderer: Any) -> None:
        self.layout(renderer)
        self.stale = False


def _mark_layout(ax: Any) -> _MarkLabelLayout:
    lay = getattr(ax, "_launchctl_mark_layout", None)
    if lay is None:
        lay = _MarkLabelLayout()
        ax.add_artist(lay)
        ax._launchctl_mark_layout = lay
    return lay


def mark_labels(ax: Any) -> list[Any]:
    """The label annotations of the time markers of ``ax`` (:func:`mark_time`).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.

    Returns
    -------
    list of matplotlib.text.Annotation
        In the order they were added; empty without markers.
    """
    lay = getattr(ax, "_launchctl_mark_layout", None)
    return [] if lay is None else [a for a, _ in lay.labels]


def mark_time(ax: Any, t_s: float | None, label: str, color: str = "0.4", row: int = 0) -> Any:
    """A labelled dotted vertical line at ``x = t_s`` (nothing if None/nan); returns the
    label (an ``Annotation``) or None.

    The labels of every marker of ``ax`` are placed when the figure is drawn: in the top
    row unless that would overlap another marker's label, else in the first row below
    where it fits (``row`` is the lowest row it may take). Markers close in time (Ma = 1
    and max q) thus never write over each other, whatever the axis limits.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.
    t_s : float or None
        The marker's x value (a time, s, on time axes).
    label : str
        The marker's label.
    color : str, default "0.4"
        Colour of the line and label.
    row : int, default 0
        Lowest label row allowed (0: the top row).

    Returns
    -------
    matplotlib.text.Annotation or None
        The label, None when nothing was drawn.
    """
    if t_s is None or not math.isfinite(t_s):
        return None
    ax.axvline(t_s, color=color, ls=":", lw=1.0)
    ann = ax.annotate(label, xy=(t_s, 1.0), xycoords=("data", "axes fraction"),
                      xytext=(2, -2), textcoords="offset points", ha="left", va="top",
                      fontsize=7, color=color,
                      bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.6})
    ann.set_in_layout(False)  # placed inside the axes at draw time (a marker off the axis is hidden)
    _mark_layout(ax).labels.append((ann, max(0, int(row))))
    return ann


def mark_times(ax: Any, marks: Mapping[str, float | None] | None) -> None:
    """:func:`mark_time` for each ``label: time``; labels that would collide go to
    different rows (see :func:`mark_time`).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.
    marks : mapping of str to float or None, optional
        Label to x value (a time, s); None or NaN values are skipped.
    """
    for lab, te in (marks or {}).items():
        mark_time(ax, te, lab)


# ------------------------------------------------------------- time histories
def plot_time_histories(results: Mapping[str, SimResult], signals: Sequence[SignalSpec], *,
                        title: str = "", ncols: int = 1, events: Mapping[str, float] | None = None,
                        styles: Mapping[str, Mapping[str, Any]] | None = None,
                        figsize: tuple[float, float] | None = None) -> Figure:
    """One panel per signal against time, one line per result (legend: the dict keys).

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, by legend label.
    signals : sequence of SignalSpec
        ``(name, scale, unit_label[, quantity_label])`` per panel (see the module docstring).
    title : str, default ""
        Figure title.
    ncols : int, default 1
        Columns of panels.
    events : mapping of str to float, optional
        Maps a label to a time (s) marked on every panel (e.g. burnout).
    styles : mapping of str to mapping, optional
        Maps a result key to extra ``Axes.plot`` keyword arguments.
    figsize : (float, float), optional
        Figure size, inches (default: :func:`new_figure`'s).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    n = len(signals)
    nrows = int(math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, sharex=True, title=title, figsize=figsize)
    flat = axes.ravel()
    for k, spec in enumerate(signals):
        name, scale, unit, label = _spec(spec)
        ax = flat[k]
        for j, (case, r) in enumerate(results.items()):
            kw = {"color": COLORS[j % len(COLORS)], "lw": 1.2}
            kw.update((styles or {}).get(case, {}))
            ax.plot(r.t, scale * _values(r, name), label=case, **kw)
        ax.set_ylabel(axis_label(label, unit))
        ax.set_title(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        mark_times(ax, events)
        if len(results) > 1 or k == 0:
            ax.legend(fontsize=7, loc="best")
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1, :]:
        ax.set_xlabel(axis_label("time t", "s"))
    # the last visible row may not be the bottom row when n % ncols != 0
    for k in range(max(0, n - ncols), n):
        flat[k].set_xlabel(axis_label("time t", "s"))
        flat[k].xaxis.set_tick_params(labelbottom=True)
    return fig


def plot_xy(results: Mapping[str, SimResult], x: SignalSpec, ys: Sequence[SignalSpec], *,
            title: str = "", figsize: tuple[float, float] | None = None,
            xlim: tuple[float, float] | None = None,
            xmarks: Mapping[str, float] | None = None) -> Figure:
    """One panel per ``ys`` signal against the ``x`` signal (e.g. drag vs Mach).

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, by legend label.
    x : SignalSpec
        The abscissa signal.
    ys : sequence of SignalSpec
        One ordinate signal per panel.
    title : str, default ""
        Figure title.
    figsize : (float, float), optional
        Figure size, inches.
    xlim : (float, float), optional
        Abscissa limits, in the scaled unit of ``x``.
    xmarks : mapping of str to float, optional
        Maps labels to x values marked with dotted vertical lines.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    xname, xscale, xunit, xlabel = _spec(x)
    fig, axes = new_figure(len(ys), 1, title=title, figsize=figsize)
    for ax, spec in zip(axes[:, 0], ys, strict=True):
        name, scale, unit, label = _spec(spec)
        for j, (case, r) in enumerate(results.items()):
            ax.plot(xscale * _values(r, xname), scale * _values(r, name), label=case,
                    color=COLORS[j % len(COLORS)], lw=1.2)
        ax.set_xlabel(axis_label(xlabel, xunit))
        ax.set_ylabel(axis_label(label, unit))
        ax.set_title(f"{label} vs {xlabel}", fontsize=9)
        ax.grid(True, alpha=0.3)
        mark_times(ax, xmarks)
        if xlim is not None:
            ax.set_xlim(*xlim)
        ax.legend(fontsize=7)
    return fig


def unwrapped_euler_deg(r: SimResult) -> np.ndarray:
    """Euler angles (psi, theta, phi), deg, unwrapped in time (a tumbling body keeps counting).

    Parameters
    ----------
    r : SimResult
        The run.

    Returns
    -------
    numpy.ndarray (n, 3)
        The angles at each record, deg.
    """
    return np.degrees(np.unwrap(r.euler, axis=0))


def euler_rates_degps(r: SimResult) -> np.ndarray:
    """Time derivatives of the unwrapped Euler angles, deg/s (finite differences).

    Parameters
    ----------
    r : SimResult
        The run.

    Returns
    -------
    numpy.ndarray (n, 3)
        d(psi, theta, phi)/dt at each record (``numpy.gradient``), deg/s; zeros for fewer
        than 2 records.
    """
    e = unwrapped_euler_deg(r)
    if len(r.t) < 2:
        return np.zeros_like(e)
    return np.gradient(e, r.t, axis=0)


def plot_attitude(results: Mapping[str, SimResult], *, title: str = "Attitude",
                  reference: bool = True, unwrap: bool = True) -> Figure:
    """Psi, Theta, Phi vs time for each result, with the guidance reference dashed.

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, by legend label.
    title : str, default "Attitude"
        Figure title.
    reference : bool, default True
        Draw the reference of the closed-loop runs.
    unwrap : bool, default True
        Unwrap the angles in time (:func:`unwrapped_euler_deg`).

    Returns
    -------
    matplotlib.figure.Figure
        Three panels (deg against s).
    """
    fig, axes = new_figure(3, 1, sharex=True, title=title)
    names = ("Psi (roll)", "Theta", "Phi")
    for j, (case, r) in enumerate(results.items()):
        e = unwrapped_euler_deg(r) if unwrap else np.degrees(r.euler)
        c = COLORS[j % len(COLORS)]
        for i in range(3):
            axes[i, 0].plot(r.t, e[:, i], color=c, lw=1.2, label=f"{case}: actual")
            if reference and r.meta.get("closed_loop"):
                axes[i, 0].plot(r.t, np.degrees(r.ref[:, i]), color="k", lw=0.9, ls="--",
                                label=f"{case}: reference")
    for i in range(3):
        ax = axes[i, 0]
        ax.set_ylabel(axis_label(names[i], "deg"))
        ax.set_title(names[i], fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel(axis_label("time t", "s"))
    return fig


def plot_attitude_and_nozzles(results: Mapping[str, SimResult], *,
                              title: str = "Attitude and thrust vectoring",
                              marks: Mapping[str, float] | None = None,
                              vibration: bool = False) -> Figure:
    """The paper's Fig. 10: one row per result; left the Euler angles (actual solid,
    guidance reference dashed), right the nozzle angles: the servo positions, or with
    ``vibration`` the actual angles including the nozzle-vibration disturbance.

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, one row each.
    title : str, default "Attitude and thrust vectoring"
        Figure title.
    marks : mapping of str to float, optional
        Label to time (s) marked on every panel.
    vibration : bool, default False
        Plot the actual nozzle angles (``*_act_rad``) instead of the servo positions.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (deg against s).
    """
    fig, axes = new_figure(len(results), 2, sharex=True, title=title,
                           figsize=(12.5, 3.4 * len(results) + 0.8))
    names = ("Psi", "Theta", "Phi")
    noz = ((("xi_act_rad", "xi"), ("zeta_L_act_rad", "zeta_L"), ("zeta_R_act_rad", "zeta_R"))
           if vibration else (("xi", "xi"), ("zeta_L", "zeta_L"), ("zeta_R", "zeta_R")))
    what = "actual nozzle angles (with vibration)" if vibration else "nozzle servo positions"
    for row, (case, r) in enumerate(results.items()):
        e = unwrapped_euler_deg(r)
        axa, axn = axes[row, 0], axes[row, 1]
        for i in range(3):
            axa.plot(r.t, e[:, i], color=COLORS[i], lw=1.4, label=f"{names[i]} actual")
            axa.plot(r.t, np.degrees(r.ref[:, i]), color="k", lw=0.9, ls="--",
                     label="references" if i == 0 else None)
        for i, (sig, lab) in enumerate(noz):
            axn.plot(r.t, np.degrees(r[sig]), color=COLORS[i], lw=0.8, label=lab)
        axa.set_ylabel(axis_label("attitude angle", "deg"))
        axa.set_title(f"{case}: attitude (reference dashed black)", fontsize=9)
        axn.set_ylabel(axis_label("nozzle angle", "deg"))
        axn.set_title(f"{case}: {what}", fontsize=9)
        for ax in (axa, axn):
            ax.grid(True, alpha=0.3)
            mark_times(ax, marks)
            ax.legend(fontsize=7, loc="best", ncols=2)
    for ax in axes[-1]:
        ax.set_xlabel(axis_label("time t", "s"))
    return fig


def plot_phase_portraits(results: Mapping[str, SimResult], *, angles: Sequence[str] = ("phi",),
                         title: str = "Phase portraits",
                         until_abs_deg: float | None = None) -> Figure:
    """Angle vs angle rate (unwrapped Euler angles, deg and deg/s), one panel per angle.

    Each trajectory starts at a circle and ends at a cross; with ``until_abs_deg`` it
    ends where the angle first leaves ``[-until_abs_deg, until_abs_deg]``.

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, by legend label.
    angles : sequence of str, default ("phi",)
        ``"psi"``, ``"theta"`` and/or ``"phi"``, one panel each.
    title : str, default "Phase portraits"
        Figure title.
    until_abs_deg : float, optional
        Cut each trajectory where ``|angle|`` first exceeds it, deg.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    idx = {"psi": 0, "theta": 1, "phi": 2}
    names = {"psi": "Psi", "theta": "Theta", "phi": "Phi"}
    fig, axes = new_figure(1, len(angles), title=title, figsize=(7.0 * len(angles), 5.0))
    for ax, a in zip(axes[0], angles, strict=True):
        i = idx[a]
        for j, (case, r) in enumerate(results.items()):
            e, de = unwrapped_euler_deg(r)[:, i], euler_rates_degps(r)[:, i]
            if until_abs_deg is not None:
                out = np.flatnonzero(np.abs(e) > until_abs_deg)
                if out.size:
                    e, de = e[: out[0] + 1], de[: out[0] + 1]
            c = COLORS[j % len(COLORS)]
            ax.plot(e, de, color=c, lw=1.2, label=case)
            ax.plot(e[:1], de[:1], "o", color=c, ms=5)
            ax.plot(e[-1:], de[-1:], "x", color=c, ms=6)
        ax.set_xlabel(axis_label(f"{names[a]}", "deg"))
        ax.set_ylabel(axis_label(f"d{names[a]}/dt", "deg/s"))
        lim = "" if until_abs_deg is None else f", until |{names[a]}| > {until_abs_deg:g} deg"
        ax.set_title(f"{names[a]} vs d{names[a]}/dt (o start, x end{lim})", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return fig


# --------------------------------------------------------------- trajectory
def body_axis_E(r: SimResult) -> np.ndarray:
    """Unit body vector (the long axis, body z) in earth components, (n, 3).

    Parameters
    ----------
    r : SimResult
        The run (its quaternions q_EB).

    Returns
    -------
    numpy.ndarray (n, 3)
        The body z axis in the earth frame E at each record.
    """
    q0, q1, q2, q3 = r.q_EB.T
    return np.column_stack([2.0 * (q1 * q3 + q0 * q2), 2.0 * (q2 * q3 - q0 * q1),
                            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def velocity_dir_E(r: SimResult) -> np.ndarray:
    """Unit inertial velocity in earth components (zero when at rest), (n, 3).

    Parameters
    ----------
    r : SimResult
        The run.

    Returns
    -------
    numpy.ndarray (n, 3)
        Direction of v_E at each record (earth frame E).
    """
    return _unit(r.v_E)


def lift_dir_E(r: SimResult) -> np.ndarray:
    """Unit lift direction in earth components (zero when the lift is zero), (n, 3).

    Parameters
    ----------
    r : SimResult
        The run (its ``lift_x_E``, ``lift_y_E``, ``lift_z_E`` signals).

    Returns
    -------
    numpy.ndarray (n, 3)
        Direction of the lift at each record (earth frame E).
    """
    return _unit(np.column_stack([r["lift_x_E"], r["lift_y_E"], r["lift_z_E"]]))


def sample_indices(t: np.ndarray, every_s: float) -> np.ndarray:
    """Indices of the first sample at or after each multiple of ``every_s``.

    Parameters
    ----------
    t : numpy.ndarray (n,)
        Sample times, s, increasing.
    every_s : float
        Spacing, s (the multiples counted from ``t[0]``).

    Returns
    -------
    numpy.ndarray of int
        Unique increasing indices (the last sample for a multiple past the end).
    """
    if len(t) == 0:
        return np.zeros(0, dtype=int)
    marks = np.arange(t[0], t[-1] + 1e-9, every_s)
    return np.unique(np.clip(np.searchsorted(t, marks - 1e-9), 0, len(t) - 1))


_AX = {"x": 0, "y": 1, "z": 2}
#: Length of the 3-D velocity arrows relative to the body and lift arrows.
VELOCITY_LENGTH_3D = 1.4
_AXNAME = {"x": "cross-range X", "y": "downrange Y", "z": "altitude Z"}


def plot_trajectory_vectors(result: SimResult, every_s: float, *, plane: str = "yz",
                            title: str = "Trajectory with velocity, body and lift vectors",
                            arrow_fraction: float = 0.07, scale: float = 1e-3,
                            unit: str = "km", ax: Any = None) -> Figure:
    """The paper's Fig. 5/9: trajectory with unit velocity, body-axis and lift arrows.

    ``plane`` is ``"yz"``, ``"xz"``, ``"xy"`` (equal axes, so arrow directions are
    true) or ``"3d"``. Arrows are drawn every ``every_s`` seconds with a common length
    ``arrow_fraction`` of the trajectory's extent; lift arrows are omitted where the
    lift is zero. Positions are multiplied by ``scale`` and labelled in ``unit``.

    Parameters
    ----------
    result : SimResult
        The run.
    every_s : float
        Time between two sets of arrows, s.
    plane : str, default "yz"
        ``"yz"``, ``"xz"``, ``"xy"`` or ``"3d"``.
    title : str
        Figure title (when the figure is made here).
    arrow_fraction : float, default 0.07
        Arrow length as a fraction of the trajectory's largest extent.
    scale : float, default 1e-3
        Factor from m to the plotted unit.
    unit : str, default "km"
        Label of the plotted unit.
    ax : matplotlib.axes.Axes, optional
        Draw on these axes (3-D ones for ``"3d"``) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s figure when given).

    Raises
    ------
    ValueError
        An unknown ``plane``.
    """
    r = result
    pos = r.r_E * scale
    idx = sample_indices(r.t, every_s)
    # body first and widest, the velocity last and on top: at a small angle of attack the
    # two coincide, so the velocity arrow is drawn above the body arrow (and, in 3-D, longer
    # and thicker, since 3-D arrows have no width of their own)
    vecs = (("body vector v_c (wide, underneath)", body_axis_E(r), "tab:green", 0.0045),
            ("lift L (direction)", lift_dir_E(r), "tab:red", 0.003),
            ("velocity V (narrow, drawn on top)", velocity_dir_E(r), "tab:blue", 0.0022))
    if plane == "3d":
        if ax is None:
            fig, axes = new_figure(1, 1, title=title, figsize=(7.5, 7.0), projection="3d")
            ax = axes[0, 0]
        else:
            fig = ax.figure
        _trajectory_3d(ax, pos, idx, vecs, every_s, arrow_fraction, unit)
        return fig
    if len(plane) != 2 or any(c not in _AX for c in plane):
        raise ValueError(f"plane must be 'yz', 'xz', 'xy' or '3d', got {plane!r}")
    if ax is None:
        fig, axes = new_figure(1, 1, title=title, figsize=(9.5, 7.0))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    _trajectory_plane(ax, pos, idx, vecs, plane, every_s, arrow_fraction, unit)
    return fig


#: Drawing order of the arrows of :func:`plot_trajectory_vectors` (by colour): the body
#: axis underneath, the lift, the velocity on top.
_TRAJECTORY_ZORDERS = {"tab:green": 3.0, "tab:red": 3.5, "tab:blue": 4.0}


def _trajectory_3d(ax: Any, pos: np.ndarray, idx: np.ndarray, vecs: Sequence[tuple[str, np.ndarray, str, float]],
                   every_s: float, arrow_fraction: float, unit: str) -> None:
    """The 3-D view of :func:`plot_trajectory_vectors` on the axes ``ax``."""
    zorders = _TRAJECTORY_ZORDERS
    span = float(np.max(np.ptp(pos, axis=0))) or 1.0
    L = arrow_fraction * span
    # draw in the order given (zorder), not by depth: the velocity stays above the body axis
    ax.computed_zorder = False
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="k", lw=1.2, label="trajectory", zorder=2.0)
    P = pos[idx]
    # the body axis wide underneath, the velocity thin on top and longer: where they
    # coincide the velocity runs inside the body arrow and its tip sticks out beyond it
    style3d = {"tab:green": (1.0, 3.2, "body vector v_c (wide, underneath)"),
               "tab:red": (1.0, 1.0, "lift L (direction)"),
               "tab:blue": (VELOCITY_LENGTH_3D, 1.1,
                            f"velocity V (thin, on top, {VELOCITY_LENGTH_3D:g}x longer)")}
    for _, v, c, _ in vecs:
        V = v[idx]
        keep = np.linalg.norm(V, axis=1) > 0
        fac, lw, lab = style3d[c]
        ax.quiver(P[keep, 0], P[keep, 1], P[keep, 2], V[keep, 0], V[keep, 1], V[keep, 2],
                  length=fac * L, color=c, label=lab, linewidth=lw,
                  arrow_length_ratio=0.25 / fac, zorder=zorders[c], alpha=0.75 if c == "tab:green" else 1.0)
    ax.set_xlabel(axis_label(_AXNAME["x"], unit))
    ax.set_ylabel(axis_label(_AXNAME["y"], unit))
    ax.set_zlabel(axis_label(_AXNAME["z"], unit))
    mid = 0.5 * (pos.max(axis=0) + pos.min(axis=0))
    half = 0.5 * span + VELOCITY_LENGTH_3D * L
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(max(mid[2] - half, pos[:, 2].min() - VELOCITY_LENGTH_3D * L), mid[2] + half)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"3-D trajectory, arrows every {every_s:g} s", fontsize=9)


def _trajectory_plane(ax: Any, pos: np.ndarray, idx: np.ndarray, vecs: Sequence[tuple[str, np.ndarray, str, float]],
                      plane: str, every_s: float, arrow_fraction: float, unit: str) -> None:
    """The view of :func:`plot_trajectory_vectors` in one coordinate plane (equal axes)."""
    zorders = _TRAJECTORY_ZORDERS
    a, b = _AX[plane[0]], _AX[plane[1]]
    span = float(max(np.ptp(pos[:, a]), np.ptp(pos[:, b]))) or 1.0
    L = arrow_fraction * span
    ax.plot(pos[:, a], pos[:, b], color="k", lw=1.2, label="trajectory")
    ax.plot(pos[idx, a], pos[idx, b], ".", color="k", ms=3)
    for name, v, c, w in vecs:
        V = v[idx][:, [a, b]]
        keep = np.linalg.norm(v[idx], axis=1) > 0
        P = pos[idx][keep]
        ax.quiver(P[:, a], P[:, b], L * V[keep, 0], L * V[keep, 1], angles="xy",
                  scale_units="xy", scale=1.0, color=c, width=w, label=name, zorder=zorders[c])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(axis_label(_AXNAME[plane[0]], unit))
    ax.set_ylabel(axis_label(_AXNAME[plane[1]], unit))
    ax.set_title(f"{plane.upper()} plane, unit arrows every {every_s:g} s "
                 f"(projected; length {L:.3g} {unit})", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))


# ----------------------------------------------------------- closed loop
def plot_angle_errors(results: Mapping[str, SimResult], *, title: str = "Attitude errors",
                      after_s: float | None = None) -> Figure:
    """Reference-minus-actual Euler-angle errors (deg), one row per result.

    Parameters
    ----------
    results : mapping of str to SimResult
        The closed-loop runs, one row each.
    title : str, default "Attitude errors"
        Figure title.
    after_s : float, optional
        End of the pitch-over transient, s, marked on each panel.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from launchctl.flight.metrics import angle_errors_rad

    fig, axes = new_figure(len(results), 1, sharex=True, title=title)
    for ax, (case, r) in zip(axes[:, 0], results.items(), strict=True):
        e = np.degrees(angle_errors_rad(r))
        for i, n in enumerate(("Psi", "Theta", "Phi")):
            ax.plot(r.t, e[:, i], lw=1.0, color=COLORS[i], label=f"{n} error")
        if after_s is not None:
            mark_time(ax, after_s, "end of pitch-over transient")
        ax.set_ylabel(axis_label("angle error", "deg"))
        ax.set_title(f"{case}: angle errors (reference - actual)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncols=3)
    axes[-1, 0].set_xlabel(axis_label("time t", "s"))
    return fig


def plot_error_index(results: Mapping[str, SimResult], *, title: str = "Error index",
                     ax: Any = None, marks: Mapping[str, float] | None = None) -> Figure:
    """The paper's error index (cumulative integral of the angle-error norm) vs time.

    With two or more results (and no ``ax`` given) a second panel shows each one minus
    the first (on the first one's time grid), where the curves themselves overlap.

    Parameters
    ----------
    results : mapping of str to SimResult
        The closed-loop runs, by legend label (the first is the reference of the differences).
    title : str, default "Error index"
        Figure title (when the figure is made here).
    ax : matplotlib.axes.Axes, optional
        Draw the index on these axes (no difference panel).
    marks : mapping of str to float, optional
        Label to time (s) marked on the panels.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (deg s against s).
    """
    from launchctl.flight.metrics import error_index_history

    items = list(results.items())
    diff_panel = ax is None and len(items) >= 2
    if ax is None:
        fig, axes = new_figure(2 if diff_panel else 1, 1, sharex=True, title=title,
                               figsize=(8.0, 6.4 if diff_panel else 4.2))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    hist = {case: error_index_history(r) for case, r in items}
    for j, (case, r) in enumerate(items):
        ax.plot(r.t, hist[case], color=COLORS[j % len(COLORS)], lw=1.3,
                ls="-" if j == 0 else "--", label=f"{case}: {hist[case][-1]:.4g} deg s at end")
    mark_times(ax, marks)
    ax.set_ylabel(axis_label("error index", "deg s"))
    ax.set_title("integral of sqrt(sum of squared angle errors)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if diff_panel:
        ax2 = axes[1, 0]
        c0, r0 = items[0]
        for j, (case, r) in enumerate(items[1:], start=1):
            ax2.plot(r0.t, np.interp(r0.t, r.t, hist[case]) - hist[c0],
                     color=COLORS[j % len(COLORS)], lw=1.2, label=f"{case} - {c0}")
        ax2.axhline(0.0, color="k", lw=0.7)
        mark_times(ax2, marks)
        ax2.set_ylabel(axis_label("error index difference", "deg s"))
        ax2.set_title(f"difference to {c0} (> 0: {c0} better)", fontsize=9)
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8)
        ax2.set_xlabel(axis_label("time t", "s"))
    else:
        ax.set_xlabel(axis_label("time t", "s"))
    return fig


def plot_burnout_vs_target(results: Mapping[str, SimResult], target: Any, *,
                           title: str = "Burnout state vs target", zoom_s: float = 20.0) -> Figure:
    """Altitude, horizontal speed and flight-path angle vs time, with the burnout target.

    Left column: the whole flight; right column: the last ``zoom_s`` seconds, where the
    ``target`` (a :class:`launchctl.flight.guidance.BurnoutTarget`: altitude and flight-path
    angle with tolerances) is drawn as error bars at burnout and each result's burnout
    value is written in the legend.

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs, by legend label.
    target : BurnoutTarget
        The burnout target.
    title : str, default "Burnout state vs target"
        Figure title.
    zoom_s : float, default 20.0
        Length of the right column's window before the last burnout, s.

    Returns
    -------
    matplotlib.figure.Figure
        The 3 x 2 figure.
    """
    fig, axes = new_figure(3, 2, title=title, figsize=(12.0, 9.0))
    t_bo = max(float(r.t[-1]) for r in results.values()) if results else 0.0
    units = (("altitude Z", "km"), ("horizontal speed", "m/s"), ("flight-path angle", "deg"))
    fmt = ("{:.3f} km", "{:.1f} m/s", "{:.3f} deg")
    for j, (case, r) in enumerate(results.items()):
        c = COLORS[j % len(COLORS)]
        v = r.v_E
        vh = np.hypot(v[:, 0], v[:, 1])
        fpa = np.degrees(np.arctan2(v[:, 2], vh))
        fpa[np.linalg.norm(v, axis=1) < 1.0] = np.nan
        ls = "-" if j == 0 else "--"
        for i, y in enumerate((r.r_E[:, 2] / 1e3, vh, fpa)):
            axes[i, 0].plot(r.t, y, color=c, lw=1.2, ls=ls, label=case)
            z = r.t >= r.t[-1] - zoom_s
            axes[i, 1].plot(r.t[z], y[z], color=c, lw=1.2, ls=ls,
                            label=f"{case}: {fmt[i].format(y[-1])} at burnout")
    if target is not None:
        for i, (val, tol) in ((0, (target.altitude_m / 1e3, target.altitude_tol_m / 1e3)),
                              (2, (target.flight_path_angle_deg, target.fpa_tol_deg))):
            for col in (0, 1):
                axes[i, col].errorbar([t_bo], [val], yerr=[tol], fmt="s", color="k", ms=5,
                                      capsize=4, label=f"target {val:g} +- {tol:g}" if col else "target")
    for i, (q, u) in enumerate(units):
        for col in (0, 1):
            ax = axes[i, col]
            ax.set_ylabel(axis_label(q, u))
            ax.set_title(q + ("" if col == 0 else f" (last {zoom_s:g} s)"), fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel(axis_label("time t", "s"))
    return fig


# ------------------------------------------------------- frequency-domain design
# Figures of the margin report (:mod:`launchctl.outputs.margin_report`). They take plain arrays
# (time series, complex frequency responses, poles) so they stay independent of the
# design code; every axis carries its unit and every requirement is drawn as a line.

#: Colour per control channel (x: Phi, y: Theta, z: Psi/roll) in the design figures.
CHANNEL_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}
REQUIREMENT_COLOR = "tab:red"


@dataclasses.dataclass
class LoopCurve:
    """One loop's frequency response ``L(j w)`` for :func:`plot_bode` / :func:`plot_nyquist`.

    ``gain_crossovers`` and ``phase_crossovers`` are ``(w, L(j w))`` pairs (rad/s,
    complex) where ``|L| = 1`` and where ``L`` is real negative; ``highlight`` marks the
    crossovers that set the reported margins (a subset of both lists). ``style`` is
    passed to ``Axes.plot``.
    """

    label: str
    omega_rad_s: np.ndarray
    response: np.ndarray
    gain_crossovers: Sequence[tuple[float, complex]] = ()
    phase_crossovers: Sequence[tuple[float, complex]] = ()
    style: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    origin_poles: int = 0  # poles at s = 0 (integrators): the contour's arc at infinity


@dataclasses.dataclass
class LoopPanel:
    """A panel of :func:`plot_bode` (one column) or :func:`plot_nyquist` (one axes)."""

    title: str
    curves: Sequence[LoopCurve]
    note: str = ""


def _finite_or_marks(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(finite values with nan elsewhere, mask of +inf, mask of nan)."""
    v = np.asarray(v, dtype=float)
    fin = np.where(np.isfinite(v), v, np.nan)
    return fin, np.isposinf(v), np.isnan(v)


def plot_margins_vs_time(series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, quantity: str,
                         unit: str, requirement: float | None = None, title: str = "",
                         styles: Mapping[str, Mapping[str, Any]] | None = None,
                         marks: Mapping[str, float | None] | None = None,
                         ylim: tuple[float | None, float | None] | None = None,
                         figsize: tuple[float, float] = (10.0, 4.6)) -> Figure:
    """A stability margin against flight time, one line per ``series`` (label -> (t, v)).

    ``requirement`` (a lower bound, in ``unit``) is drawn as a red dashed line with the
    region below it shaded; points below it are circled in red. ``+inf`` values (no
    limit on that side) are drawn as triangles at the top edge and ``nan`` values
    (closed loop unstable: no margin) as red crosses at the bottom edge. ``marks`` maps
    labels to times drawn as dotted vertical lines (e.g. Ma = 1, max q).

    Parameters
    ----------
    series : mapping of str to (numpy.ndarray, numpy.ndarray)
        Label to (flight times, s; margin values, in ``unit``).
    quantity, unit : str
        The margin's name and unit (the y-axis label).
    requirement : float, optional
        The lower bound, in ``unit``.
    title : str, default ""
        Figure title (none when empty).
    styles : mapping of str to mapping, optional
        Label to extra ``Axes.plot`` keyword arguments.
    marks : mapping of str to float or None, optional
        Label to time, s.
    ylim : (float or None, float or None), optional
        y-axis limits (None: automatic on that side).
    figsize : (float, float), default (10.0, 4.6)
        Figure size, inches.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, legend outside right.
    """
    fig, axes = new_figure(1, 1, title=title or None, figsize=figsize)
    _margin_axis(axes[0, 0], series, quantity=quantity, unit=unit, requirement=requirement, styles=styles,
                 marks=marks, ylim=ylim)
    axes[0, 0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


@dataclasses.dataclass(frozen=True)
class MarginPanel:
    """One panel of :func:`plot_margin_grid`: a margin against time, one line per series."""

    quantity: str
    unit: str
    series: Mapping[str, tuple[np.ndarray, np.ndarray]]
    requirement: float | None = None
    ylim: tuple[float | None, float | None] | None = None


def plot_margin_grid(panels: Sequence[MarginPanel], *, title: str = "", ncols: int = 2,
                     styles: Mapping[str, Mapping[str, Any]] | None = None,
                     marks: Mapping[str, float | None] | None = None) -> Figure:
    """Several margins against flight time (one panel each, as :func:`plot_margins_vs_time`),
    one shared legend (the series labels are the same in every panel).

    Parameters
    ----------
    panels : sequence of MarginPanel
        One panel each.
    title : str, default ""
        Figure title (none when empty).
    ncols : int, default 2
        Columns of panels.
    styles : mapping of str to mapping, optional
        Series label to extra ``Axes.plot`` keyword arguments.
    marks : mapping of str to float or None, optional
        Label to time (s) marked on every panel.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (legend in a spare panel, else below).
    """
    n = len(panels)
    nrows = (n + ncols - 1) // ncols
    fig, axes = new_figure(nrows, ncols, title=title or None, figsize=(6.2 * ncols, 3.4 * nrows))
    for k in range(nrows * ncols):
        ax = axes[k // ncols, k % ncols]
        if k >= n:
            ax.axis("off")
            continue
        pn = panels[k]
        _margin_axis(ax, pn.series, quantity=pn.quantity, unit=pn.unit, requirement=pn.requirement,
                     styles=styles, marks=marks, ylim=pn.ylim)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if n < nrows * ncols:
        axes[nrows - 1, ncols - 1].legend(handles, labels, fontsize=7, loc="center")
    else:
        fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=4)
    return fig


def _margin_axis(ax: Any, series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, quantity: str, unit: str,
                 requirement: float | None, styles: Mapping[str, Mapping[str, Any]] | None,
                 marks: Mapping[str, float | None] | None,
                 ylim: tuple[float | None, float | None] | None) -> None:
    finite_all: list[np.ndarray] = []
    for j, (lab, (t, v)) in enumerate(series.items()):
        fin, pinf, unst = _finite_or_marks(v)
        kw: dict[str, Any] = {"color": COLORS[j % len(COLORS)], "lw": 1.3, "marker": ".", "ms": 4}
        kw.update((styles or {}).get(lab, {}))
        ax.plot(t, fin, label=lab, **kw)
        finite_all.append(fin[np.isfinite(fin)])
    vals = np.concatenate(finite_all) if finite_all else np.zeros(0)
    lo = float(vals.min()) if vals.size else 0.0
    hi = float(vals.max()) if vals.size else 1.0
    if requirement is not None:
        lo, hi = min(lo, requirement), max(hi, requirement)
    pad = 0.08 * (hi - lo if hi > lo else max(abs(hi), 1.0))
    y0 = min(0.0, lo - pad) if lo >= 0 else lo - pad
    y1 = hi + pad
    if ylim is not None:
        y0 = ylim[0] if ylim[0] is not None else y0
        y1 = ylim[1] if ylim[1] is not None else y1
    labelled = {"inf": False, "nan": False, "fail": False}
    for j, (lab, (t, v)) in enumerate(series.items()):
        t = np.asarray(t, dtype=float)
        fin, pinf, unst = _finite_or_marks(v)
        c = (styles or {}).get(lab, {}).get("color", COLORS[j % len(COLORS)])
        if pinf.any():
            ax.plot(t[pinf], np.full(int(pinf.sum()), y1), "^", color=c, ms=6, clip_on=False,
                    label=None if labelled["inf"] else "infinite (no limit on this side)")
            labelled["inf"] = True
        if unst.any():
            ax.plot(t[unst], np.full(int(unst.sum()), y0), "X", color=REQUIREMENT_COLOR, ms=7,
                    clip_on=False, label=None if labelled["nan"] else "closed loop unstable (no margin)")
            labelled["nan"] = True
        if requirement is not None:
            bad = np.isfinite(fin) & (fin < requirement)
            if bad.any():
                ax.plot(t[bad], fin[bad], "o", mfc="none", mec=REQUIREMENT_COLOR, ms=9, mew=1.5,
                        label=None if labelled["fail"] else "fails the requirement")
                labelled["fail"] = True
    if requirement is not None:
        ax.axhline(requirement, color=REQUIREMENT_COLOR, ls="--", lw=1.6,
                   label=f"requirement >= {requirement:g}" + (f" {unit}" if unit not in ("", "-") else ""))
        ax.axhspan(y0, requirement, color=REQUIREMENT_COLOR, alpha=0.07, lw=0)
    ax.set_ylim(y0, y1)
    mark_times(ax, marks)
    ax.set_xlabel(axis_label("flight time t", "s"))
    ax.set_ylabel(axis_label(quantity, unit))
    ax.grid(True, alpha=0.3)


def _unwrapped_phase_deg(L: np.ndarray, w: np.ndarray, w_ref: float | None) -> np.ndarray:
    """Continuous phase in deg, on the branch where the phase at ``w_ref`` is in (-360, 0]."""
    ph = np.degrees(np.unwrap(np.angle(L)))
    if w_ref is not None and math.isfinite(w_ref) and w[0] <= w_ref <= w[-1]:
        p_ref = float(np.interp(math.log10(w_ref), np.log10(w), ph))
    else:
        p_ref = float(ph[len(ph) // 2])
    k = math.floor(-p_ref / 360.0)  # shift by 360 k so that p_ref + 360 k is in (-360, 0]
    return ph + 360.0 * k


def plot_bode(panels: Sequence[LoopPanel], *, title: str = "",
              omega_lim: tuple[float, float] | None = None,
              figsize: tuple[float, float] | None = None) -> Figure:
    """Bode diagrams of loop transfer functions, one column per :class:`LoopPanel`.

    Top: ``|L(j w)|`` in dB with the 0 dB line; bottom: the phase in deg (continuous,
    on the branch where the gain-crossover phase lies in (-360, 0]) with the
    -180 deg (+- 360 k) lines. Gain crossovers are marked with circles and phase
    crossovers with crosses on both rows.

    Parameters
    ----------
    panels : sequence of LoopPanel
        One column each.
    title : str, default ""
        Figure title (none when empty).
    omega_lim : (float, float), optional
        Frequency limits, rad/s.
    figsize : (float, float), optional
        Figure size, inches (default 4.4 per column + 1.0 wide, 7.0 high).

    Returns
    -------
    matplotlib.figure.Figure
        The 2 x n figure.
    """
    n = len(panels)
    fig, axes = new_figure(2, n, title=title or None, sharex="col",
                           figsize=figsize or (4.4 * n + 1.0, 7.0))
    for col, pan in enumerate(panels):
        am, ap = axes[0, col], axes[1, col]
        ph_lo, ph_hi = math.inf, -math.inf
        for j, cv in enumerate(pan.curves):
            w = np.asarray(cv.omega_rad_s, dtype=float)
            L = np.asarray(cv.response, dtype=complex)
            kw: dict[str, Any] = {"color": COLORS[j % len(COLORS)], "lw": 1.2}
            kw.update(cv.style)
            mag = 20.0 * np.log10(np.maximum(np.abs(L), 1e-300))
            w_ref = cv.gain_crossovers[0][0] if cv.gain_crossovers else None
            ph = _unwrapped_phase_deg(L, w, w_ref)
            am.semilogx(w, mag, label=cv.label, **kw)
            ap.semilogx(w, ph, **kw)
            ph_lo, ph_hi = min(ph_lo, float(ph.min())), max(ph_hi, float(ph.max()))
            c = kw["color"]
            for pts, mk in ((cv.gain_crossovers, "o"), (cv.phase_crossovers, "x")):
                for wc, Lc in pts:
                    if not (math.isfinite(wc) and w[0] <= wc <= w[-1]):
                        continue
                    pc = float(np.interp(math.log10(wc), np.log10(w), ph))
                    am.plot([wc], [20.0 * math.log10(max(abs(Lc), 1e-300))], mk, color=c, ms=7,
                            mfc="none" if mk == "o" else c, mew=1.5)
                    ap.plot([wc], [pc], mk, color=c, ms=7, mfc="none" if mk == "o" else c, mew=1.5)
        am.axhline(0.0, color="k", lw=0.8)
        kmin = math.ceil((ph_lo + 180.0) / 360.0) if math.isfinite(ph_lo) else 0
        kmax = math.floor((ph_hi + 180.0) / 360.0) if math.isfinite(ph_hi) else 0
        for k in range(kmin, kmax + 1):
            ap.axhline(-180.0 + 360.0 * k, color="k", lw=0.8, ls="--")
        am.plot([], [], "ko", mfc="none", label="gain crossover |L| = 1")
        ap.plot([], [], "kx", label="phase crossover (phase = -180 deg)")
        am.set_title(pan.title, fontsize=9)
        am.set_ylabel(axis_label("loop gain |L(jw)|", "dB"))
        ap.set_ylabel(axis_label("loop phase arg L(jw)", "deg"))
        ap.set_xlabel(axis_label("frequency w", "rad/s"))
        ap.yaxis.set_major_locator(_multiple_locator(90.0))
        for ax in (am, ap):
            ax.grid(True, which="major", alpha=0.3)
            if omega_lim is not None:
                ax.set_xlim(*omega_lim)
        am.legend(fontsize=6.5, loc="upper right")
        ap.legend(fontsize=6.5, loc="lower left")
        if pan.note:
            am.text(0.02, 0.03, pan.note, transform=am.transAxes, fontsize=6.5, va="bottom",
                    bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85, "lw": 0.5})
    return fig


def _multiple_locator(step: float) -> Any:
    from matplotlib.ticker import MultipleLocator

    return MultipleLocator(step)


def _nyquist_window(curves: Sequence[LoopCurve], half_min: float = 1.6,
                    half_max: float = 12.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """A square window around -1 wide enough for the phase crossovers near it."""
    xs = [-1.0, 0.0]
    for cv in curves:
        for _, Lc in cv.phase_crossovers:
            if math.isfinite(Lc.real) and abs(Lc) < half_max:
                xs.append(Lc.real)
    x0, x1 = min(xs), max(xs)
    half = min(max(half_min, 0.5 * (x1 - x0) * 1.25), half_max)
    cx = 0.5 * (x0 + x1)
    return (cx - half, cx + half), (-half, half)


def compress_magnitude(z: np.ndarray | complex) -> np.ndarray:
    """``z |z|^-1 log2(1 + |z|)``: a radial map that keeps the angle, the unit circle and
    the point -1 (so encirclements of -1 are unchanged) and shrinks large magnitudes
    logarithmically -- the whole Nyquist curve of a loop with integrators fits on a page.

    Parameters
    ----------
    z : numpy.ndarray or complex
        Loop response values (any shape).

    Returns
    -------
    numpy.ndarray
        The mapped complex values, shape of ``z`` (0 maps to 0).
    """
    z = np.asarray(z, dtype=complex)
    r = np.abs(z)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(r > 0, z / np.where(r > 0, r, 1.0) * np.log2(1.0 + r), 0.0)


def _nyquist_limits(pan: LoopPanel, win: tuple[tuple[float, float], tuple[float, float]] | None,
                    compressed: bool,
                    fmap: Callable[[Any], np.ndarray]) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(xlim, ylim)`` of a Nyquist panel: the given window, the whole compressed curve,
    or the zoom around -1."""
    if win is not None:
        (xl, yl) = win
    elif compressed:
        rmax = max([float(np.abs(fmap(cv.response)).max()) for cv in pan.curves] + [1.5]) * 1.05
        (xl, yl) = (-rmax, rmax), (-rmax, rmax)
    else:
        (xl, yl) = _nyquist_window(pan.curves)
    return xl, yl


def _nyquist_arrows(ax: Any, L: np.ndarray, xl: tuple[float, float], yl: tuple[float, float], arrows: int,
                    color: Any) -> None:
    """Direction arrows, spaced by arc length along the w > 0 branch inside the window."""
    inside = np.flatnonzero((L.real > xl[0]) & (L.real < xl[1]) & (L.imag > yl[0]) & (L.imag < yl[1])
                            & np.isfinite(L))
    if inside.size > 4 and arrows > 0:
        seg = np.abs(np.diff(L[inside]))
        seg[np.diff(inside) != 1] = 0.0
        arc = np.concatenate(([0.0], np.cumsum(seg)))
        for q in np.linspace(0.15, 0.85, arrows):
            i = int(inside[int(np.searchsorted(arc, q * arc[-1]))]) if arc[-1] > 0 else int(inside[0])
            if i + 1 < L.size:
                ax.annotate("", xy=(L[i + 1].real, L[i + 1].imag), xytext=(L[i].real, L[i].imag),
                            arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.0,
                                        "mutation_scale": 12})


def _nyquist_curve(ax: Any, cv: LoopCurve, j: int, fmap: Callable[[Any], np.ndarray], xl: tuple[float, float],
                   yl: tuple[float, float], arrows: int, compressed: bool) -> Any:
    """One curve of a Nyquist panel (w > 0, its mirror image, the arc at infinity when
    compressed, the direction arrows and the crossovers); returns its legend handle."""
    L = fmap(cv.response)
    kw: dict[str, Any] = {"color": COLORS[j % len(COLORS)], "lw": 1.3}
    kw.update(cv.style)
    kw.pop("ls", None)
    kw.pop("linestyle", None)
    (h,) = ax.plot(L.real, L.imag, label=cv.label, ls="-", **kw)
    ax.plot(L.real, -L.imag, ls="--", **{**kw, "lw": 0.9, "alpha": 0.75})
    if compressed and cv.origin_poles > 0 and L.size and np.isfinite(L[0]):
        a0, a1 = -float(np.angle(L[0])), float(np.angle(L[0]))
        sweep = (a0 - a1) % (2.0 * math.pi)
        sweep += 2.0 * math.pi * round((cv.origin_poles * math.pi - sweep) / (2.0 * math.pi))
        ang = a0 - np.linspace(0.0, 1.0, 200) * sweep
        ax.plot(abs(L[0]) * np.cos(ang), abs(L[0]) * np.sin(ang), ls=":",
                **{**kw, "lw": 1.0, "alpha": 0.8})
    _nyquist_arrows(ax, L, xl, yl, arrows, kw["color"])
    c = kw["color"]
    for pts, mk in ((cv.gain_crossovers, "o"), (cv.phase_crossovers, "x")):
        for _, Lc0 in pts:
            Lc = complex(fmap(Lc0))
            if math.isfinite(Lc.real) and math.isfinite(Lc.imag):
                ax.plot([Lc.real], [Lc.imag], mk, color=c, ms=7, mew=1.5,
                        mfc="none" if mk == "o" else c)
    return h


def _nyquist_frame(ax: Any, pan: LoopPanel, xl: tuple[float, float], yl: tuple[float, float],
                   compressed: bool) -> None:
    """The -1 point, the axes, limits, labels, title and note of a Nyquist panel."""
    ax.plot([-1.0], [0.0], "+", color=REQUIREMENT_COLOR, ms=14, mew=2.2)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal", adjustable="box")
    if compressed:
        ax.set_xlabel("Re, radius log2(1 + |L|) [-]")
        ax.set_ylabel("Im, radius log2(1 + |L|) [-]")
    else:
        ax.set_xlabel(axis_label("Re L(jw)", "-"))
        ax.set_ylabel(axis_label("Im L(jw)", "-"))
    ax.set_title(pan.title, fontsize=9)
    ax.grid(True, alpha=0.3)
    if pan.note:
        ax.text(0.02, 0.02, pan.note, transform=ax.transAxes, fontsize=6.5, va="bottom",
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85, "lw": 0.5})


def _nyquist_legend(compressed: bool) -> list[Any]:
    """The legend entries of the line styles and markers of :func:`plot_nyquist`."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="k", ls="-", label="w > 0"),
               Line2D([], [], color="k", ls="--", lw=0.9, label="w < 0 (mirror image)"),
               Line2D([], [], color=REQUIREMENT_COLOR, marker="+", ls="none", ms=12, mew=2, label="critical point -1"),
               Line2D([], [], color="0.55", ls=":", label="unit circle |L| = 1"),
               Line2D([], [], color="k", marker="o", mfc="none", ls="none", label="gain crossover |L| = 1"),
               Line2D([], [], color="k", marker="x", ls="none", label="phase crossover (at -1/k)")]
    if compressed:
        handles.append(Line2D([], [], color="k", ls=":", label="arc at |L| = inf (around the poles at s = 0)"))
    return handles


def plot_nyquist(panels: Sequence[LoopPanel], *, title: str = "", ncols: int = 2,
                 windows: Sequence[tuple[tuple[float, float], tuple[float, float]] | None] | None = None,
                 arrows: int = 3, compressed: bool = False) -> Figure:
    """Nyquist diagrams zoomed around -1, one axes per :class:`LoopPanel`.

    Each curve is drawn for ``w > 0`` (solid, with arrows in the direction of
    increasing ``w``) and its mirror image for ``w < 0`` (dashed), so the full Nyquist
    contour is shown apart from the arcs at infinity (indentations around poles on the
    imaginary axis). The -1 point is a red plus, the unit circle is dotted; gain
    crossovers (on the unit circle) are circles, phase crossovers (on the negative real
    axis, at ``-1/GM``) crosses. ``windows[i]`` optionally gives ``(xlim, ylim)``.
    One legend (from the first panel) serves the whole figure.

    ``compressed=True`` draws the whole curve through :func:`compress_magnitude`
    (radius ``log2(1 + |L|)``, circles of constant ``|L|`` labelled), where the
    encirclements of -1 can be counted; the default is the linear zoom around -1. There
    the contour is closed, for a curve with ``origin_poles = m > 0``, by a dotted arc
    turning clockwise by ``m x 180 deg`` from the ``w < 0`` end to the ``w > 0`` end (the
    image of the indentation around s = 0; its radius stands for infinity).

    Parameters
    ----------
    panels : sequence of LoopPanel
        One axes each.
    title : str, default ""
        Figure title (none when empty).
    ncols : int, default 2
        Columns of axes.
    windows : sequence of ((float, float), (float, float)) or None, optional
        Per panel ``(xlim, ylim)``, or None for the automatic window.
    arrows : int, default 3
        Direction arrows per curve.
    compressed : bool, default False
        Draw the whole curve through :func:`compress_magnitude`.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    n = len(panels)
    nrows = int(math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, title=title or None, figsize=(5.6 * ncols, 5.0 * nrows + 1.4))
    flat = axes.ravel()
    th = np.linspace(0.0, 2.0 * math.pi, 361)
    handles: list[Any] = []
    for k, pan in enumerate(panels):
        ax = flat[k]
        win = windows[k] if windows is not None and k < len(windows) else None
        fmap = compress_magnitude if compressed else (lambda z: np.asarray(z, dtype=complex))
        (xl, yl) = _nyquist_limits(pan, win, compressed, fmap)
        ax.plot(np.cos(th), np.sin(th), color="0.55", lw=0.8, ls=":")
        if compressed:
            for mag in (10.0, 100.0, 1e3, 1e4, 1e5, 1e6):
                rr = math.log2(1.0 + mag)
                if rr < xl[1]:
                    ax.plot(rr * np.cos(th), rr * np.sin(th), color="0.75", lw=0.6, ls=":")
                    ax.annotate(f"|L| = {mag:g}", xy=(rr * math.cos(0.9), rr * math.sin(0.9)), fontsize=6,
                                color="0.45")
        for j, cv in enumerate(pan.curves):
            h = _nyquist_curve(ax, cv, j, fmap, xl, yl, arrows, compressed)
            if k == 0:
                handles.append(h)
        _nyquist_frame(ax, pan, xl, yl, compressed)
    for ax in flat[n:]:
        ax.set_visible(False)
    handles += _nyquist_legend(compressed)
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 5), fontsize=7.5)
    return fig


#: Marker areas (pt^2) of the pole map: the first slice's rings, the last slice's.
POLE_SIZE_MAX = 70.0
POLE_SIZE_MIN = 9.0


def plot_pole_map(groups: Sequence[tuple[str, np.ndarray, np.ndarray]], *, title: str = "",
                  ncols: int = 3, xlim: tuple[float, float] | None = None,
                  ylim: tuple[float, float] | None = None,
                  color_label: str = "flight time t [s]") -> Figure:
    """Closed-loop poles in the complex plane, one panel per ``(title, times, poles)`` group.

    ``times[i]`` (s) colours pole ``poles[i]`` (rad/s); one colour bar serves every panel.
    Every pole is an open ring whose size shrinks with its time, drawn earliest first:
    a pole that barely moves along the flight shows as concentric rings (every slice
    visible, none covered by a later one). Poles outside ``xlim``/``ylim`` are counted
    in the panel's note, not drawn.

    Parameters
    ----------
    groups : sequence of (str, numpy.ndarray, numpy.ndarray)
        Per panel its title, the times (s) and the poles (complex, rad/s), same length.
    title : str, default ""
        Figure title (none when empty).
    ncols : int, default 3
        Columns of panels.
    xlim, ylim : (float, float), optional
        Real and imaginary axis limits, rad/s (the right half-plane shaded with ``xlim``).
    color_label : str, default "flight time t [s]"
        Label of the colour bar.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    n = len(groups)
    nrows = int(math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, title=title or None, figsize=(4.6 * ncols + 1.2, 3.9 * nrows + 0.8))
    tall = np.concatenate([np.asarray(t, dtype=float) for _, t, _ in groups]) if groups else np.zeros(1)
    t_lo, t_hi = float(np.min(tall)), float(np.max(tall))
    norm = Normalize(vmin=t_lo, vmax=t_hi)
    cmap = colormaps["viridis"]
    sc = None
    for k, (lab, t, p) in enumerate(groups):
        ax = axes.ravel()[k]
        p = np.asarray(p, dtype=complex)
        t = np.asarray(t, dtype=float)
        keep = np.ones(p.size, dtype=bool)
        if xlim is not None:
            keep &= (p.real >= xlim[0]) & (p.real <= xlim[1])
        if ylim is not None:
            keep &= (p.imag >= ylim[0]) & (p.imag <= ylim[1])
        if xlim is not None:
            ax.axvspan(0.0, max(xlim[1], 0.0), color=REQUIREMENT_COLOR, alpha=0.08, lw=0)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axhline(0.0, color="k", lw=0.5)
        # earliest slices first as the largest open rings, later ones smaller on top: poles
        # that stay put along the flight nest as concentric rings, so no slice hides another
        order = np.argsort(t[keep], kind="stable")
        pk, tk = p[keep][order], t[keep][order]
        size = POLE_SIZE_MAX - (POLE_SIZE_MAX - POLE_SIZE_MIN) * (tk - t_lo) / ((t_hi - t_lo) or 1.0)
        sc = ax.scatter(pk.real, pk.imag, s=size, marker="o", facecolors="none",
                        edgecolors=cmap(norm(tk)), linewidths=0.9, zorder=3)
        sc.launchctl_times = tk  # type: ignore[attr-defined]
        n_out = int((~keep).sum())
        most_right = float(p.real.max()) if p.size else math.nan
        note = f"rightmost pole: Re = {most_right:.4g} rad/s"
        if n_out:
            note += f"\n{n_out} poles outside the window not drawn"
        ax.text(0.02, 0.03, note, transform=ax.transAxes, fontsize=6.5, va="bottom",
                  bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85, "lw": 0.5})
        if xlim is not None:
            ax.set_xlim(*xlim)
        if ylim is not None:
            ax.set_ylim(*ylim)
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel(axis_label("real part", "rad/s"))
        ax.set_ylabel(axis_label("imaginary part", "rad/s"))
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    if sc is not None:
        from matplotlib.cm import ScalarMappable

        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes.ravel()[:n].tolist(),
                     label=f"{color_label} (ring size: earliest largest)", shrink=0.9)
    return fig


def plot_gain_schedule(t_s: np.ndarray, gains: np.ndarray, names: Sequence[str], units: Sequence[str], *,
                       title: str = "", channels: Sequence[str] = ("x", "y", "z"),
                       raw: np.ndarray | None = None,
                       extras: Mapping[int, Sequence[tuple[str, np.ndarray, np.ndarray, Mapping[str, Any]]]] | None = None,
                       marks: Mapping[str, float | None] | None = None) -> Figure:
    """Scheduled gains ``gains[channel, param, i]`` vs time, one panel per parameter.

    ``raw`` (same shape) is drawn dotted (e.g. the per-slice design before smoothing);
    ``extras[param]`` adds ``(label, t, values, style)`` lines to that panel (bounds).
    A parameter that is constant along the flight in every channel (e.g. a fixed filter
    time constant) and has no extra lines gets no panel: its value is stated in a note
    under the title instead (unless every parameter is constant). Panels are titled with
    the parameter's name in words (:data:`PARAMETER_LABELS`) and its unit.

    Parameters
    ----------
    t_s : numpy.ndarray (n,)
        Schedule times, s.
    gains : numpy.ndarray (channels, P, n)
        The scheduled gains.
    names, units : sequence of str
        The ``P`` parameters' names (the law's ``param_names``) and units.
    title : str, default ""
        Figure title.
    channels : sequence of str, default ("x", "y", "z")
        Channel names, one per first index of ``gains``.
    raw : numpy.ndarray, optional
        Gains of the same shape drawn dotted.
    extras : mapping of int to sequence of (str, numpy.ndarray, numpy.ndarray, mapping), optional
        Per parameter index, extra ``(label, t, values, style)`` lines.
    marks : mapping of str to float or None, optional
        Label to time (s) marked on every panel.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; its attribute ``launchctl_constant_parameters`` lists the parameters
        without a panel.
    """
    g = np.asarray(gains, dtype=float)
    npar = g.shape[1]
    const = [k for k in range(npar) if not (extras or {}).get(k)
             and _constant_along(g[:, k, :]) and (raw is None or _constant_along(np.asarray(raw)[:, k, :]))]
    if len(const) == npar:
        const = []
    shown = [k for k in range(npar) if k not in const]
    note = ""
    if const:
        parts = []
        for k in const:
            vals = g[:, k, 0]
            unit = "" if units[k] in ("", "-") else f" {units[k]}"
            if np.allclose(vals, vals[0], rtol=1e-9, atol=0.0):
                val = f"{vals[0]:.4g}{unit} in every channel"
            else:
                val = ", ".join(f"{v:.4g} ({ch})" for v, ch in zip(vals, channels, strict=False)) + unit
            parts.append(f"{parameter_label(names[k])} = {val}")
        note = "constant along the flight (no panel): " + "; ".join(parts)
    ncols = 2 if len(shown) > 1 else 1
    nrows = int(math.ceil(len(shown) / ncols))
    full = "\n".join(s for s in (title, note) if s)
    fig, axes = new_figure(nrows, ncols, sharex=True,
                           figsize=(11.5 if ncols == 2 else 7.0, 3.0 * nrows + 1.0 + 0.25 * bool(note)))
    if full:
        fig.suptitle(full, **({"fontsize": 11} if note else {}))
    flat = axes.ravel()
    fig.launchctl_constant_parameters = [names[k] for k in const]  # type: ignore[attr-defined]
    for j, k in enumerate(shown):
        ax = flat[j]
        for c, ch in enumerate(channels):
            col = CHANNEL_COLORS.get(ch, COLORS[c % len(COLORS)])
            ax.plot(t_s, g[c, k], color=col, lw=1.3, marker=".", ms=3, label=f"channel {ch} (scheduled)")
            if raw is not None:
                ax.plot(t_s, np.asarray(raw)[c, k], color=col, lw=0.9, ls=":",
                        label=f"channel {ch} (per slice, before smoothing)")
        for lab, tt, vv, st in (extras or {}).get(k, ()):
            ax.plot(tt, vv, label=lab, **{"lw": 1.2, **dict(st)})
        mark_times(ax, marks)
        ax.set_ylabel(axis_label(parameter_symbol(names[k]), units[k]))
        ax.set_title(axis_label(parameter_label(names[k]), units[k]), fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6.5, loc="best")
    for ax in flat[len(shown):]:
        ax.set_visible(False)
    for j in range(max(0, len(shown) - ncols), len(shown)):
        flat[j].set_xlabel(axis_label("flight time t", "s"))
        flat[j].xaxis.set_tick_params(labelbottom=True)
    return fig


#: Gain-schedule parameters in words, and their symbols (the laws' ``param_names``).
PARAMETER_LABELS: dict[str, tuple[str, str]] = {
    "kp": ("proportional gain k_p", "k_p"),
    "ki": ("integral gain k_i", "k_i"),
    "kd": ("rate gain k_d", "k_d"),
    "tf": ("rate-filter time constant T_f", "T_f"),
    "k0": ("integrator gain k_0", "k_0"),
    "k1": ("sliding-surface gain k_1", "k_1"),
    "k": ("switching gain k", "k"),
    "mu": ("boundary-layer width mu", "mu"),
}


def parameter_label(name: str) -> str:
    """A gain-schedule parameter in words (``"kp"`` -> ``"proportional gain k_p"``).

    Parameters
    ----------
    name : str
        The parameter's name (a law's ``param_names`` entry).

    Returns
    -------
    str
        Its label (:data:`PARAMETER_LABELS`, else :func:`readable`).
    """
    return PARAMETER_LABELS[name][0] if name in PARAMETER_LABELS else readable(name)


def parameter_symbol(name: str) -> str:
    """A gain-schedule parameter's symbol (``"kp"`` -> ``"k_p"``).

    Parameters
    ----------
    name : str
        The parameter's name (a law's ``param_names`` entry).

    Returns
    -------
    str
        Its symbol (:data:`PARAMETER_LABELS`, else :func:`readable`).
    """
    return PARAMETER_LABELS[name][1] if name in PARAMETER_LABELS else readable(name)


def _constant_along(v: np.ndarray, rtol: float = 1e-6) -> bool:
    """True when every row of ``v`` is constant along its last axis (NaNs ignored)."""
    v = np.asarray(v, dtype=float)
    if v.shape[-1] < 2:
        return False
    with np.errstate(all="ignore"):
        span = np.nanmax(v, axis=-1) - np.nanmin(v, axis=-1)
        size = np.nanmax(np.abs(v), axis=-1)
    return bool(np.all(np.isfinite(span)) and np.all(span <= rtol * np.maximum(size, 1e-300)))


# ------------------------------------------------------- Monte Carlo campaigns
# Figures of the Monte Carlo report (:mod:`launchctl.outputs.montecarlo_report`). Plain arrays
# in (envelopes, metric samples, draws); every axis carries its unit and every
# requirement is a red dashed line.

#: Line styles of the percentile envelopes (outer bands light, median dark).
ENVELOPE_BANDS = ((1.0, 99.0, 0.18, "1-99 %"), (5.0, 95.0, 0.35, "5-95 %"))


@dataclasses.dataclass
class EnvelopePanel:
    """One panel of :func:`plot_percentile_envelopes`.

    ``values[i]`` is the ``percentiles[i]`` envelope on the grid ``t`` (NaN where no run
    covers the time); ``count`` the number of runs behind each point. ``requirement``
    (an upper bound, in ``unit``) is drawn from ``requirement_from_s`` on.
    """

    title: str
    quantity: str
    unit: str
    t: np.ndarray
    percentiles: Sequence[float]
    values: np.ndarray
    count: np.ndarray | None = None
    requirement: float | None = None
    requirement_label: str = "requirement"
    requirement_from_s: float | None = None
    extra_lines: Sequence[tuple[float, str]] = ()
    note: str = ""
    ylim: tuple[float | None, float | None] | None = None
    log: bool = False


def plot_percentile_envelopes(panels: Sequence[EnvelopePanel], *, title: str = "", ncols: int = 2,
                              n_runs: int | None = None) -> Figure:
    """Percentile envelopes (1/5/50/95/99 %) of time histories across the runs.

    Shaded bands: 1-99 % and 5-95 %; the median as a line; the 99 % envelope as a thin
    line (the worst 1 % lies above it). Requirements are red dashed lines; ``log``
    panels have a logarithmic value axis (for a requirement far above the data).

    Parameters
    ----------
    panels : sequence of EnvelopePanel
        One panel each.
    title, ncols
        As in :func:`plot_margin_grid`.
    n_runs : int, optional
        Number of runs, written in the figure's lower right corner.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    n = len(panels)
    nrows = int(math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, title=title or None, figsize=(6.2 * ncols, 3.4 * nrows + 0.8))
    flat = axes.ravel()
    for k, p in enumerate(panels):
        ax = flat[k]
        ps = [float(v) for v in p.percentiles]
        vals = np.asarray(p.values, dtype=float)

        def env(q: float, ps: list[float] = ps, vals: np.ndarray = vals) -> np.ndarray | None:
            return vals[ps.index(q)] if q in ps else None

        for lo, hi, alpha, lab in ENVELOPE_BANDS:
            a, b = env(lo), env(hi)
            if a is not None and b is not None:
                ax.fill_between(p.t, a, b, color="tab:blue", alpha=alpha, lw=0, label=f"{lab} of the runs")
        med = env(50.0)
        if med is not None:
            ax.plot(p.t, med, color="tab:blue", lw=1.5, label="median")
        top = env(99.0)
        if top is not None:
            ax.plot(p.t, top, color="navy", lw=0.7, label="99 % envelope")
        if p.requirement is not None:
            t0 = p.requirement_from_s if p.requirement_from_s is not None else float(np.nanmin(p.t))
            t1 = float(np.nanmax(p.t))
            ax.plot([t0, t1], [p.requirement, p.requirement], color=REQUIREMENT_COLOR, ls="--", lw=1.5,
                    label=p.requirement_label)
            if p.requirement_from_s is not None:
                ax.axvline(p.requirement_from_s, color="0.5", ls=":", lw=0.9)
        for val, lab in p.extra_lines:
            ax.axhline(val, color="tab:red", ls=":", lw=1.2, label=lab)
        if p.log:
            ax.set_yscale("log")
        if p.ylim is not None:
            ax.set_ylim(*p.ylim)
        ax.set_title(p.title + (f"\n({p.note})" if p.note else ""), fontsize=9)
        ax.set_ylabel(axis_label(p.quantity, p.unit))
        ax.set_xlabel(axis_label("flight time t", "s"))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6.5, loc="best")
    for ax in flat[n:]:
        ax.set_visible(False)
    if n_runs is not None:
        fig.text(0.995, 0.003, f"{n_runs} runs", ha="right", va="bottom", fontsize=7, color="0.3")
    return fig


@dataclasses.dataclass
class HistogramPanel:
    """One panel of :func:`plot_metric_histograms`: the samples of one metric.

    ``lines`` are ``(value, label)`` requirement lines (red dashed); ``fail`` (same length
    as ``values``) splits the histogram into passing (blue) and failing (red) runs of
    that panel's requirement.
    """

    title: str
    quantity: str
    unit: str
    values: np.ndarray
    lines: Sequence[tuple[float, str]] = ()
    fail: np.ndarray | None = None
    bins: int = 30
    log: bool = False


def _wrap_notes(lines: Sequence[str]) -> str:
    """Notes of a histogram panel wrapped at 62 characters, one line each."""
    import textwrap

    return "\n".join(w for ln in lines for w in textwrap.wrap(ln, 62, break_on_hyphens=False))


def _requirement_lines(lines: Sequence[tuple[float, str]], lo: float, hi: float,
                       span: float) -> tuple[list[tuple[float, str]], list[tuple[float, str]]]:
    """The requirement lines of a histogram panel, named, split into those drawn to scale
    and those more than 2.5 data spans off the data."""
    shown: list[tuple[float, str]] = []
    off: list[tuple[float, str]] = []
    last = ""
    for val, lab in lines:
        # an unnamed line ("" or "_...") belongs to the named one before it (a box edge)
        name = lab if lab and not lab.startswith("_") else last
        last = name
        # a line far outside the data would squeeze the histogram: name it in the notes
        (shown if lo - 2.5 * span <= val <= hi + 2.5 * span else off).append((val, name))
    return shown, off


def _off_scale_notes(off: Sequence[tuple[float, str]], vf: np.ndarray, lo: float, hi: float) -> list[str]:
    """One note per requirement off the scale: where it is and the values it is beyond."""
    notes: list[str] = []
    groups: dict[str, list[float]] = {}
    for val, name in off:
        groups.setdefault(name, []).append(val)
    vmin, vmax = float(vf.min()), float(vf.max())
    for name, vals in groups.items():
        at = ", ".join(f"{x:.4g}" for x in vals)
        what = (f"{name} (at {at})" if len(vals) > 1 else name) if name else f"line at {at}"
        right, left = any(x > hi for x in vals), any(x < lo for x in vals)
        where = ("either side of the values" if right and left else
                 "right of the largest value" if right else "left of the smallest value")
        vals_txt = f"{vmin:.6g}-{vmax:.6g}" if right and left else f"{vmax if right else vmin:.4g}"
        notes.append(f"{what}: off the scale, {where} {vals_txt}")
    return notes


def _histogram_panel(ax: Any, p: HistogramPanel) -> None:
    """One panel of :func:`plot_metric_histograms`: the bars, the lines and the notes."""
    from matplotlib.ticker import MaxNLocator

    v = np.asarray(p.values, dtype=float)
    ok = np.isfinite(v)
    vf = v[ok]
    ax.set_xlabel(axis_label(p.quantity, p.unit))
    ax.set_ylabel(axis_label("runs", "count"))
    ax.grid(True, alpha=0.3)
    if not p.log:
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    if not vf.size:
        ax.set_title(p.title + "\n" + _wrap_notes([f"no finite values ({v.size} run(s) without a value)"]),
                     fontsize=8.5)
        return
    lo = float(vf.min())
    hi = float(vf.max())
    span = hi - lo if hi > lo else (abs(hi) or 1.0)
    shown, off = _requirement_lines(p.lines, lo, hi, span)
    for val, _ in shown:
        lo, hi = min(lo, val), max(hi, val)
    if hi <= lo:
        hi = lo + (abs(lo) * 0.01 if lo else 1.0)
    pad = 0.03 * (hi - lo)
    edges = np.linspace(lo - pad, hi + pad, p.bins + 1)
    notes: list[str] = []
    if p.fail is not None:
        f = np.asarray(p.fail, dtype=bool)[ok]
        ax.hist([vf[~f], vf[f]], bins=edges, stacked=True, color=["tab:blue", "tab:red"], log=p.log)
        notes.append(f"blue: requirement met ({int((~f).sum())} runs), red: failed ({int(f.sum())})")
    else:
        ax.hist(vf, bins=edges, color="tab:blue", log=p.log)
        notes.append(f"{vf.size} runs")
    for val, _ in shown:
        ax.axvline(val, color=REQUIREMENT_COLOR, ls="--", lw=1.5)
    names = list(dict.fromkeys(name for _, name in shown if name))
    if names:
        notes.append("red dashed: " + "; ".join(names))
    notes += _off_scale_notes(off, vf, lo, hi)
    if (~ok).any():
        notes.append(f"{int((~ok).sum())} run(s) without a value")
    ax.set_title(p.title + "\n" + _wrap_notes(notes), fontsize=8.5)
    if ax.get_xscale() == "linear":  # the values themselves (no offset), few enough to read
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        ax.tick_params(axis="x", labelsize=8)


def plot_metric_histograms(panels: Sequence[HistogramPanel], *, title: str = "", ncols: int = 3) -> Figure:
    """Histograms of metric samples with their requirement lines (counts of runs).

    Every note of a panel (the run counts, what the red dashed lines are, a requirement
    off the scale, runs without a value) is written in the panel's title, above the
    axes, where no bar can cover it; the count axis has integer ticks. A line further
    than 2.5 data spans from the data is not drawn to scale (it would squeeze the
    histogram into one bar) but named in the notes, with the largest (smallest) value.

    Parameters
    ----------
    panels : sequence of HistogramPanel
        One panel each.
    title, ncols
        As in :func:`plot_pole_map`.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    n = len(panels)
    nrows = int(math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, title=title or None, figsize=(4.6 * ncols, 3.6 * nrows + 0.8))
    flat = axes.ravel()
    for k, p in enumerate(panels):
        _histogram_panel(flat[k], p)
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig


def plot_burnout_dispersion(altitude_km: np.ndarray, fpa_deg: np.ndarray, ok: np.ndarray, *,
                            target_altitude_km: float, target_fpa_deg: float, tol_altitude_km: float,
                            tol_fpa_deg: float, inner_box: tuple[float, float] | None = None,
                            labels: tuple[str, str] = ("all requirements met", "some requirement failed"),
                            title: str = "Burnout dispersion") -> Figure:
    """Burnout altitude against flight-path angle, one point per run, with the target box.

    ``ok`` colours the points (blue: met, red crosses: failed); the red dashed box is the
    requirement (target +- tolerances), ``inner_box`` (altitude km, fpa deg half-widths)
    an optional tighter box (e.g. the guidance's own targeting tolerance).

    Parameters
    ----------
    altitude_km, fpa_deg : numpy.ndarray (n,)
        Burnout altitude (km) and flight-path angle above the horizontal (deg) per run
        (NaN: no burnout state).
    ok : numpy.ndarray of bool (n,)
        Per run, whether it met the requirements.
    target_altitude_km, target_fpa_deg : float
        The target, km and deg.
    tol_altitude_km, tol_fpa_deg : float
        Its half-widths, km and deg.
    inner_box : (float, float), optional
        Half-widths (km, deg) of the tighter box.
    labels : (str, str)
        Legend labels of the met and failed runs.
    title : str, default "Burnout dispersion"
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.patches import Rectangle

    fig, axes = new_figure(1, 1, title=title, figsize=(7.6, 5.6))
    ax = axes[0, 0]
    a = np.asarray(altitude_km, dtype=float)
    g = np.asarray(fpa_deg, dtype=float)
    k = np.asarray(ok, dtype=bool)
    fin = np.isfinite(a) & np.isfinite(g)
    ax.plot(g[fin & k], a[fin & k], ".", color="tab:blue", ms=4, alpha=0.7, label=f"{labels[0]} ({int((fin & k).sum())})")
    ax.plot(g[fin & ~k], a[fin & ~k], "x", color="tab:red", ms=5, label=f"{labels[1]} ({int((fin & ~k).sum())})")
    ax.add_patch(Rectangle((target_fpa_deg - tol_fpa_deg, target_altitude_km - tol_altitude_km), 2 * tol_fpa_deg,
                           2 * tol_altitude_km, fill=False, ec=REQUIREMENT_COLOR, ls="--", lw=1.6,
                           label=f"requirement: {target_altitude_km:g} +- {tol_altitude_km:g} km, "
                                 f"{target_fpa_deg:g} +- {tol_fpa_deg:g} deg"))
    if inner_box is not None:
        ax.add_patch(Rectangle((target_fpa_deg - inner_box[1], target_altitude_km - inner_box[0]), 2 * inner_box[1],
                               2 * inner_box[0], fill=False, ec="0.3", ls=":", lw=1.2,
                               label=f"guidance targeting tolerance +- {inner_box[0]:g} km, +- {inner_box[1]:g} deg"))
    ax.plot([target_fpa_deg], [target_altitude_km], "k+", ms=12, mew=2, label="target")
    if fin.any():
        ax.plot([float(np.mean(g[fin]))], [float(np.mean(a[fin]))], "D", color="tab:green", ms=6,
                label="mean of the runs")
    if (~fin).any():
        ax.text(0.01, 0.01, f"{int((~fin).sum())} run(s) without a burnout state", transform=ax.transAxes,
                fontsize=7, color=REQUIREMENT_COLOR)
    xs = np.concatenate((g[fin], [target_fpa_deg - tol_fpa_deg, target_fpa_deg + tol_fpa_deg]))
    ys = np.concatenate((a[fin], [target_altitude_km - tol_altitude_km, target_altitude_km + tol_altitude_km]))
    px = 0.08 * (xs.max() - xs.min() or 1.0)
    py = 0.08 * (ys.max() - ys.min() or 1.0)
    ax.set_xlim(xs.min() - px, xs.max() + px)
    ax.set_ylim(ys.min() - py, ys.max() + py)
    ax.set_xlabel(axis_label("burnout flight-path angle (above the local horizontal)", "deg"))
    ax.set_ylabel(axis_label("burnout altitude", "km"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return fig


def plot_driver_bars(groups: Mapping[str, Sequence[tuple[str, float]]], *, quantity: str, unit: str,
                     title: str = "") -> Figure:
    """Horizontal bars of an association score per parameter, one panel per requirement.

    ``groups[requirement]`` is a list of ``(parameter label, score)``, drawn top-down in
    the given order (e.g. the point-biserial correlation of each draw with failure).

    Parameters
    ----------
    groups : mapping of str to sequence of (str, float)
        Requirement to its ``(parameter label, score)`` rows.
    quantity, unit : str
        The score's name and unit (the x-axis label).
    title : str, default ""
        Figure title (none when empty).

    Returns
    -------
    matplotlib.figure.Figure
        One panel per requirement (a note when ``groups`` is empty).
    """
    n = max(1, len(groups))
    rows = max((len(v) for v in groups.values()), default=1)
    fig, axes = new_figure(n, 1, title=title or None, figsize=(8.5, (0.32 * rows + 1.1) * n + 0.6))
    for k, (req, items) in enumerate(groups.items()):
        ax = axes[k, 0]
        labs = [a for a, _ in items][::-1]
        vals = np.array([b for _, b in items][::-1], dtype=float)
        cols = ["tab:red" if v > 0 else "tab:blue" for v in vals]
        ax.barh(np.arange(len(vals)), vals, color=cols)
        ax.set_yticks(np.arange(len(vals)), [readable(a) for a in labs], fontsize=7.5)
        ax.axvline(0.0, color="k", lw=0.8)
        lim = max(0.05, float(np.nanmax(np.abs(vals))) * 1.15) if vals.size else 1.0
        ax.set_xlim(-lim, lim)
        ax.set_title(f"{readable(req)}: red = a larger draw goes with failure, blue = a smaller one", fontsize=8.5)
        ax.set_xlabel(axis_label(quantity, unit))
        ax.grid(True, axis="x", alpha=0.3)
    if not groups:
        axes[0, 0].text(0.5, 0.5, "no requirement failed in any run", ha="center", va="center",
                        transform=axes[0, 0].transAxes)
        axes[0, 0].set_axis_off()
    return fig


def plot_tornado(nominal: float, rows: Sequence[tuple[str, float, float]], *, quantity: str, unit: str,
                 requirement: float | None = None, title: str = "",
                 labels: tuple[str, str] = ("-3 sigma", "+3 sigma")) -> Figure:
    """A tornado chart: per parameter, a bar from its ``-3 sigma`` to its ``+3 sigma`` value.

    ``rows`` are ``(parameter label, value at -3 sigma, value at +3 sigma)``, sorted here by
    the bar length (largest on top). Bars are drawn from the nominal to each value (the
    -3 sigma side blue, the +3 sigma side orange); infinite values (no limit on that
    side, or an unstable loop: -inf) are drawn to the edge with an arrow mark.

    Parameters
    ----------
    nominal : float
        The nominal value, in ``unit``.
    rows : sequence of (str, float, float)
        Per parameter its label and the values at -3 and +3 sigma.
    quantity, unit : str
        The value's name and unit (the x-axis label).
    requirement : float, optional
        A lower bound, drawn as a red dashed line.
    title : str, default ""
        Figure title (none when empty).
    labels : (str, str), default ("-3 sigma", "+3 sigma")
        Legend labels of the two sides.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    def span(r: tuple[str, float, float]) -> float:
        d = [abs(v - nominal) for v in r[1:] if math.isfinite(v)]
        if any(not math.isfinite(v) for v in r[1:]):
            return math.inf
        return max(d) if d else 0.0

    srt = sorted(rows, key=span)
    fin = [v for r in srt for v in r[1:] if math.isfinite(v)] + [nominal]
    if requirement is not None:
        fin.append(requirement)
    lo, hi = min(fin), max(fin)
    pad = 0.1 * (hi - lo if hi > lo else max(abs(hi), 1.0))
    lo, hi = lo - pad, hi + pad
    fig, axes = new_figure(1, 1, title=title or None, figsize=(8.8, 0.34 * len(srt) + 1.8))
    ax = axes[0, 0]
    for k, (_lab, vm, vp) in enumerate(srt):
        for v, c, lab2 in ((vm, "tab:blue", labels[0]), (vp, "tab:orange", labels[1])):
            vv = v if math.isfinite(v) else (hi if v > 0 else lo)
            ax.barh(k, vv - nominal, left=nominal, color=c, height=0.6,
                    label=lab2 if k == len(srt) - 1 else None)
            if not math.isfinite(v):
                ax.plot([vv], [k], ">" if v > 0 else "<", color=c, ms=6)
    ax.set_yticks(np.arange(len(srt)), [readable(r[0]) for r in srt], fontsize=7.5)
    ax.axvline(nominal, color="k", lw=1.0, label=f"nominal {nominal:.4g}")
    if requirement is not None:
        ax.axvline(requirement, color=REQUIREMENT_COLOR, ls="--", lw=1.5,
                   label=f"requirement >= {requirement:g}" + (f" {unit}" if unit not in ("", "-") else ""))
    ax.set_xlim(lo, hi)
    ax.set_xlabel(axis_label(quantity, unit))
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_predicted_vs_flown(rows: Sequence[Mapping[str, Any]], *, gain_tol_dB: float = 1.0,
                            delay_tol: float = 0.15, title: str = "") -> Figure:
    """Linear prediction against nonlinear confirmation of the critical gains and delay.

    ``rows`` are :func:`launchctl.design.flown.prediction_table` rows. Left: the critical
    loop-gain factors (below and above 1) in dB, predicted (x) against flown (y), with the
    identity line and a +-``gain_tol_dB`` band. Right: the critical extra delay in ms with
    a +-``delay_tol`` relative band. Colour: channel; marker: law (circle PID, square UIR);
    filled: the lower gain / the delay, open: the upper gain.

    Parameters
    ----------
    rows : sequence of mapping
        The prediction table's rows (``law``, ``channel``, ``k_lo_predicted``, ``k_lo_flown``,
        ``k_hi_predicted``, ``k_hi_flown``, ``d_crit_predicted_s``, ``d_crit_flown_s``; a
        missing or non-positive value is skipped).
    gain_tol_dB : float, default 1.0
        Half-width of the gain band, dB.
    delay_tol : float, default 0.15
        Relative half-width of the delay band.
    title : str, default ""
        Figure title (a default one when empty).

    Returns
    -------
    matplotlib.figure.Figure
        The 1 x 2 figure.
    """
    fig, axes = new_figure(1, 2, figsize=(11.0, 4.8),
                           title=title or "Critical loop gain and delay: flown-loop prediction vs nonlinear 6DoF")
    ax, bx = axes[0, 0], axes[0, 1]
    markers = {"pid": "o", "uir": "s"}  # other laws: "^"
    g_all: list[float] = []
    d_all: list[float] = []
    seen: set[str] = set()
    for r in rows:
        c = CHANNEL_COLORS.get(str(r["channel"]), "k")
        mk = markers.get(str(r["law"]), "^")
        lab = f"{str(r['law']).upper()} {r['channel']}"
        for k, filled in (("k_lo", True), ("k_hi", False)):
            p, f = r.get(f"{k}_predicted"), r.get(f"{k}_flown")
            if p is None or f is None or p <= 0 or f <= 0:
                continue
            x, y = 20 * math.log10(p), 20 * math.log10(f)
            g_all += [x, y]
            ax.plot(x, y, mk, color=c, mfc=c if filled else "none", ms=7,
                    label=lab if (lab not in seen and filled) else None)
            if filled:
                seen.add(lab)
        p, f = r.get("d_crit_predicted_s"), r.get("d_crit_flown_s")
        if p is not None and f is not None:
            d_all += [1e3 * p, 1e3 * f]
            bx.plot(1e3 * p, 1e3 * f, mk, color=c, ms=7)
    if g_all:
        lo, hi = min(g_all) - 2.0, max(g_all) + 2.0
        xx = np.array([lo, hi])
        ax.plot(xx, xx, "k-", lw=0.8, label="flown = predicted")
        ax.fill_between(xx, xx - gain_tol_dB, xx + gain_tol_dB, color="0.5", alpha=0.2,
                        label=f"+-{gain_tol_dB:g} dB")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
    ax.set_xlabel(axis_label("predicted critical loop gain 20 log10(k)", "dB"))
    ax.set_ylabel(axis_label("flown critical loop gain 20 log10(k)", "dB"))
    ax.set_title("filled: critical gain factor below 1 (lower margin), open: above 1 (upper margin)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    if d_all:
        hi = max(d_all) * 1.15
        xx = np.array([0.0, hi])
        bx.plot(xx, xx, "k-", lw=0.8)
        bx.fill_between(xx, xx * (1 - delay_tol), xx * (1 + delay_tol), color="0.5", alpha=0.2,
                        label=f"+-{100 * delay_tol:g} %")
        bx.set_xlim(0.0, hi)
        bx.set_ylim(0.0, hi)
        bx.legend(fontsize=7, loc="upper left")
    bx.set_xlabel(axis_label("predicted critical extra delay", "ms"))
    bx.set_ylabel(axis_label("flown critical extra delay", "ms"))
    bx.grid(True, alpha=0.3)
    return fig


def plot_step_study(errors: Mapping[str, Mapping[str, float]], *, title: str = "Step study") -> Figure:
    """Error against the integration step, log-log, one line per signal.

    Parameters
    ----------
    errors : mapping
        ``{step_s as text: {signal: error relative to the reference's peak}}``.
    title : str, default "Step study"
        Title of the axes.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, with a slope-4 (RK4) reference line for two steps or more.
    """
    fig, axes = new_figure(figsize=(7.0, 4.6))
    ax = axes[0, 0]
    steps = sorted(errors, key=float)
    h = np.array([float(s) for s in steps])
    names = list(next(iter(errors.values()))) if errors else []
    for nm in names:
        e = np.array([errors[s][nm] for s in steps])
        ax.loglog(h, np.where(e > 0, e, np.nan), "o-", label=QUANTITY_LABELS.get(nm) or readable(nm))
    if len(h) > 1:
        ref = h ** 4 / h[-1] ** 4 * 1e-2
        ax.loglog(h, ref, "k:", label="slope 4 (RK4)")
    ax.set_xlabel(axis_label("integration step", "s"))
    ax.set_ylabel(axis_label("max error / peak", "-"))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(title, fontsize=10)
    return fig
