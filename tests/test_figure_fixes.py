"""The figure fixes of the review (issue 15, item 8 "Figures"), on small synthetic inputs:

1. no code identifier (``mach1``, ``max_q``, snake_case keys) in a title or label;
2. time-marker labels close in time do not overlap;
3. a gain-schedule entry constant along the flight gets no panel (its value is in a note);
4. every slice's poles are plotted in the pole map, early ones not covered by later ones;
5. the velocity arrows of the trajectory figure are drawn above the body-axis arrows;
6. Monte Carlo histograms: notes above the axes (no bar covers them), integer count ticks;
7. Monte Carlo HTML: a "not shown" cell is grey (no failure class), the verdict box agrees,
   and the pass-fraction table names its requirements in words;
8. the bandwidth-separation figure without guidance break points is a note, not empty axes.
"""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from launchctl.core import model as M
from launchctl.flight.sim import SimResult
from launchctl.outputs import plots

#: A code identifier: lowercase words joined by underscores (the first of >= 2 letters, so
#: that symbols such as v_c, k_p or zeta_L pass), or one of the step tests' point keys.
CODE_NAME = re.compile(r"(?<![A-Za-z0-9_])[a-z]{2,}[a-z0-9]*(?:_[a-z0-9]+)+(?![A-Za-z0-9_])|\bmach1\b")


def _texts(fig) -> list[str]:
    """Every visible text of a figure: suptitle, titles, axis labels, legends, notes (tick
    labels, numbers made at draw time, left out)."""
    from matplotlib.text import Text

    return [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text()]


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _sim_result(n: int = 241, t_end: float = 240.0, alpha_deg: float = 0.5) -> SimResult:
    """A synthetic gravity turn: position, velocity and an attitude a small angle of attack
    off the velocity (the body and velocity arrows nearly coincide)."""
    t = np.linspace(0.0, t_end, n)
    gamma = np.radians(90.0 - 70.0 * t / t_end)  # flight-path angle from the horizontal
    speed = 10.0 + 12.0 * t
    v = np.column_stack([np.zeros(n), speed * np.cos(gamma), speed * np.sin(gamma)])
    dt = np.diff(t, prepend=t[0])
    r = np.cumsum(v * dt[:, None], axis=0)
    # body axis (body z in earth components) = (0, sin(th), cos(th)) from a rotation about earth x
    th = np.pi / 2 - gamma + np.radians(alpha_deg)
    q = np.column_stack([np.cos(th / 2), -np.sin(th / 2), np.zeros(n), np.zeros(n)])
    x = np.zeros((n, M.N_STATE))
    x[:, M.STATE_SLICES["r_E"]] = r
    x[:, M.STATE_SLICES["v_E"]] = v
    x[:, M.STATE_SLICES["q_EB"]] = q
    x[:, M.STATE_SLICES["nozzle"]] = 1e-3 * np.sin(t)[:, None]
    aux = np.zeros((n, M.N_AUX))
    aux[:, M.AUX_NAMES.index("lift_y_E")] = 100.0 * np.sin(gamma)
    aux[:, M.AUX_NAMES.index("lift_z_E")] = -100.0 * np.cos(gamma)
    res = SimResult(status="done", success=True, message="synthetic", t=t, x=x, aux=aux, cmd=np.zeros((n, 3)),
                    ref=np.zeros((n, 6)), events={}, seed=0, disturbances="none", config_hash="0" * 16,
                    until="burnout", t_final_s=t_end, meta={"closed_loop": True})
    res.ref[:, :3] = res.euler + 1e-3
    return res


# ----------------------------------------------------------------------- 1. names
def test_readable_names():
    assert plots.readable("max_q") == "Max q"
    assert plots.readable("mach1") == "Ma = 1"
    assert plots.readable("liftoff") == "Liftoff" and plots.readable("burnout") == "Burnout"
    assert plots.readable("|wind_peak|") == "|wind peak|"
    assert plots.readable("xi_cmd") == "nozzle command xi"
    for keep in ("nozzle angle zeta_L", "body vector v_c", "k_p"):
        assert plots.readable(keep) == keep
    assert not CODE_NAME.search(plots.readable("attitude_error_max: nozzle_misalignment[0] vs max_q"))


def test_steps_figure_is_titled_with_engineering_names(monkeypatch, tmp_path):
    """The step-comparison panels of `lvctl study` (study._verification_plots)."""
    from launchctl.apps import study

    figs: dict[str, object] = {}
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, **kw: figs.setdefault(str(path), fig))
    res = _sim_result(n=61)
    runs = [SimpleNamespace(law=law, feedback="estimated", result=res) for law in ("pid", "uir")]
    tt = np.linspace(0.0, 8.0, 50)
    steps = [{"point": pt, "law": law, "t_step_s": ts, "t": tt, "y_nonlinear": 1 - np.exp(-tt),
              "y_linear": 1 - np.exp(-1.02 * tt)}
             for pt, ts in (("liftoff", 5.0), ("mach1", 82.8), ("max_q", 86.3), ("burnout", 230.0))
             for law in ("pid", "uir")]
    study._verification_plots(tmp_path, SimpleNamespace(runs=runs, steps=steps), None)
    fig = figs[str(tmp_path / "steps.png")]
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["Liftoff (step at t = 5.0 s)", "Ma = 1 (step at t = 82.8 s)", "Max q (step at t = 86.3 s)",
                      "Burnout (step at t = 230.0 s)"]
    for name, f in figs.items():
        bad = [s for s in _texts(f) if CODE_NAME.search(s)]
        assert not bad, f"{name}: code names in {bad}"


def test_gain_schedule_and_driver_titles_have_no_code_names():
    t = np.linspace(5.0, 240.0, 12)
    g = np.stack([np.stack([1 + 0.1 * np.sin(t / 40), 0.1 + 0 * t, 0.5 + 0.001 * t, 0.02 + 0 * t])] * 3)
    fig = plots.plot_gain_schedule(t, g, ("kp", "ki", "kd", "tf"), ("rad/rad", "rad/(rad s)", "rad/(rad/s)", "s"),
                                   title="PID gain schedule", marks={"Ma = 1": 82.8, "Max q": 86.3})
    texts = _texts(fig)
    assert not [s for s in texts if CODE_NAME.search(s)]
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert "proportional gain k_p [rad/rad]" in titles
    assert not any(re.fullmatch(r"(kp|ki|kd|tf) \[.*\]", s) for s in titles)
    fig = plots.plot_driver_bars({"attitude_error_max": [("nozzle_misalignment[0]", 0.4), ("|wind_peak|", -0.2)]},
                                 quantity="correlation r", unit="-")
    assert not [s for s in _texts(fig) if CODE_NAME.search(s)]
    fig = plots.plot_tornado(10.0, [("thrust_level (+-0.03 fraction)", 9.0, 11.0)], quantity="worst phase margin",
                             unit="deg", requirement=6.0)
    assert not [s for s in _texts(fig) if CODE_NAME.search(s)]


# ----------------------------------------------------------------------- 2. time markers
@pytest.mark.parametrize("xlim", [None, (0.0, 240.0), (50.0, 120.0), (80.0, 90.0)])
def test_marker_labels_do_not_overlap(xlim):
    fig, axes = plots.new_figure(1, 1, figsize=(6.0, 3.0))
    ax = axes[0, 0]
    ax.plot([0.0, 240.0], [0.0, 1.0])
    marks = {"Ma = 1": 82.8, "Max q": 86.3, "end of transient": 88.0, "Burnout": 238.0, "staging": 239.0}
    plots.mark_times(ax, marks)
    plots.mark_time(ax, 84.0, "another marker")
    if xlim is not None:
        ax.set_xlim(*xlim)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    labels = [a for a in plots.mark_labels(ax) if a.get_visible()]
    assert len(plots.mark_labels(ax)) == 6 and len(labels) >= 2
    boxes = [a.get_window_extent(r) for a in labels]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not _overlap(boxes[i], boxes[j]), (labels[i].get_text(), labels[j].get_text())
    box = ax.bbox
    for b in boxes:  # every label inside the axes
        assert box.x0 - 1 <= b.x0 and b.x1 <= box.x1 + 1


def test_marker_labels_in_the_margin_figures_do_not_overlap():
    t = np.linspace(0.0, 240.0, 50)
    fig = plots.plot_margins_vs_time({"x": (t, 10 + 0 * t)}, quantity="phase margin", unit="deg", requirement=6.0,
                                     marks={"Ma = 1": 82.8, "Max q": 86.3})
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    a, b = (x.get_window_extent(r) for x in plots.mark_labels(fig.axes[0]))
    assert not _overlap(a, b)


# ----------------------------------------------------------------------- 3. constant entries
def test_constant_schedule_entry_gets_no_panel():
    t = np.linspace(5.0, 240.0, 20)
    g = np.stack([np.stack([1 + 0.1 * np.sin(t / 40), 0.1 + 0.01 * t, 0.5 + 0.001 * t, 0.02 + 0 * t])] * 3)
    raw = g.copy()
    fig = plots.plot_gain_schedule(t, g, ("kp", "ki", "kd", "tf"), ("rad/rad", "rad/(rad s)", "rad/(rad/s)", "s"),
                                   raw=raw, title="PID gain schedule")
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 3
    assert not any("T_f" in ax.get_title() or "tf" in ax.get_title() for ax in panels)
    note = fig.get_suptitle()
    assert "constant along the flight" in note and "T_f = 0.02 s" in note and "every channel" in note
    assert fig.launchctl_constant_parameters == ["tf"]
    # different constants per channel: each stated
    g2 = g.copy()
    g2[2, 3] = 0.03
    note = plots.plot_gain_schedule(t, g2, ("kp", "ki", "kd", "tf"), ("a", "b", "c", "s")).get_suptitle()
    assert "0.02 (x)" in note and "0.03 (z)" in note
    # a constant entry with extra lines (a bound) keeps its panel
    fig = plots.plot_gain_schedule(t, g, ("kp", "ki", "kd", "tf"), ("a", "b", "c", "s"),
                                   extras={3: [("bound", t, 0.03 + 0 * t, {})]})
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 4


# ----------------------------------------------------------------------- 4. pole map
def test_every_slice_of_the_pole_map_is_plotted_and_visible():
    n_slice = 12
    ts, ps = [], []
    for i in range(n_slice):
        ti = 5.0 + 20.0 * i
        # a pole pair that does not move along the flight, one that does, one outside the window
        p = np.array([-0.9 + 1.1j, -0.9 - 1.1j, -0.2 - 0.01 * i, -50.0])
        ps.append(p)
        ts.append(np.full(p.size, ti))
    groups = [("PID, channel x (Phi)", np.concatenate(ts), np.concatenate(ps))] * 2
    fig = plots.plot_pole_map(groups, ncols=2, xlim=(-3.0, 0.5), ylim=(-2.0, 2.0))
    fig.canvas.draw()
    for ax in fig.axes[:2]:
        cols = [c for c in ax.collections if len(c.get_offsets())]
        pts = np.concatenate([np.asarray(c.get_offsets()) for c in cols])
        assert len(pts) == 3 * n_slice  # every in-window pole of every slice
        sc = cols[0]
        times = np.asarray(sc.launchctl_times)
        assert set(np.round(times, 6)) == {5.0 + 20.0 * i for i in range(n_slice)}
        sizes = np.asarray(sc.get_sizes())
        assert np.all(np.diff(times) >= 0)  # drawn earliest first ...
        assert np.all(np.diff(sizes) <= 0) and sizes[0] > 3 * sizes[-1]  # ... as the largest rings
        assert np.all(np.asarray(sc.get_facecolors())[:, 3] == 0)  # open: a later ring never covers one
        assert "40 poles outside" not in ax.texts[0].get_text() and "12 poles outside" in ax.texts[0].get_text()


# ----------------------------------------------------------------------- 5. trajectory arrows
@pytest.mark.parametrize("plane", ["3d", "yz"])
def test_velocity_arrows_are_drawn_above_the_body_arrows(plane):
    fig = plots.plot_trajectory_vectors(_sim_result(), 20.0, plane=plane)
    ax = fig.axes[0]
    by = {c.get_label(): c for c in ax.collections if c.get_label() and not c.get_label().startswith("_")}
    vel = next(c for lab, c in by.items() if lab.startswith("velocity"))
    body = next(c for lab, c in by.items() if lab.startswith("body"))
    assert vel.get_zorder() > body.get_zorder()
    assert ax.collections.index(vel) > ax.collections.index(body)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("velocity" in s and "on top" in s for s in legend)
    if plane == "3d":
        assert ax.computed_zorder is False  # the depth sort would undo the zorder
        # the body arrow wide underneath, the velocity thin inside it and longer (its tip shows)
        assert np.max(vel.get_linewidths()) < np.max(body.get_linewidths())
        assert "longer" in vel.get_label()

        def shaft(c):
            return max(np.linalg.norm(np.subtract(seg[-1], seg[0])) for seg in c._segments3d)

        assert shaft(vel) > 1.2 * shaft(body)
    else:
        assert np.max(vel.width) < np.max(body.width)
    fig.canvas.draw()


# ----------------------------------------------------------------------- 6. histograms
def _hist_figure():
    rng = np.random.default_rng(1)
    v = rng.normal(0.3, 0.05, 7)
    return plots.plot_metric_histograms([
        plots.HistogramPanel("max attitude error", "max attitude error", "deg", v,
                             lines=[(2.0, "requirement 2 deg")], fail=np.zeros(7, bool)),
        plots.HistogramPanel("max alpha", "max alpha", "deg", np.array([1.8, 3.6, 4.4, 4.5, 9.9, np.nan]),
                             lines=[(4.0, "requirement 4 deg")], fail=np.array([0, 0, 1, 1, 1, 1], bool)),
        plots.HistogramPanel("burnout altitude", "burnout altitude", "km", 120.0 + 1e-3 * np.arange(4),
                             lines=[(119.0, "target 120 +- 1 km"), (121.0, "_")]),
        plots.HistogramPanel("many runs", "x", "-", rng.normal(0.0, 1.0, 300), lines=[(0.5, "limit")]),
    ], ncols=2)


def test_histogram_notes_are_not_covered_by_bars_and_counts_are_integers():
    fig = _hist_figure()
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    from matplotlib.patches import Rectangle

    for ax in fig.axes:
        if not ax.get_visible():
            continue
        bars = [p.get_window_extent(r) for p in ax.patches if isinstance(p, Rectangle) and p.get_height() > 0]
        assert bars
        notes = [t for t in (ax.title, *ax.texts) if t.get_text()]
        leg = ax.get_legend()
        if leg is not None:
            notes.append(leg)
        for t in notes:
            bb = t.get_window_extent(r)
            assert not any(_overlap(bb, b) for b in bars), t
        lo, hi = ax.get_ylim()
        ticks = [y for y in ax.get_yticks() if lo <= y <= hi]
        assert ticks and all(float(y).is_integer() for y in ticks), ticks
    titles = [ax.get_title() for ax in fig.axes]
    assert "off the scale" in titles[0] and "requirement 2 deg" in titles[0]
    assert "1 run(s) without a value" in titles[1] and "failed (3)" in titles[1]
    assert "target 120 +- 1 km (at 119, 121)" in titles[2] and "line at" not in titles[2]


# ----------------------------------------------------------------------- 7. Monte Carlo HTML
def _stats(n: int, fail_alpha: int = 0):
    from launchctl.outputs.montecarlo_report import _requirement_stats, _Runs, requirement_limits
    from launchctl.vehicle.config import load_vehicle

    passes = [{"alpha": i >= fail_alpha, "lift": True} for i in range(n)]
    runs = _Runs(np.arange(n), [{}] * n, ["done"] * n, [{}] * n, passes, np.zeros(n), [""] * n)
    from launchctl.verify.montecarlo import campaign_config

    lims, _ = requirement_limits(campaign_config("pid"), load_vehicle().nozzle.max_deflection_rad, 55.0)
    return _requirement_stats(runs, ["alpha", "lift"], lims)


def test_not_shown_cells_are_grey_and_the_verdict_agrees():
    from launchctl.outputs.montecarlo_report import (
        NOT_SHOWN,
        _html,
        _table,
        pass_fraction_rows,
        verdict_state,
    )

    # 4 runs without a failure: met, but the 99 % goal not shown
    stats = _stats(4)
    rows = pass_fraction_rows(stats, ["alpha", "lift"])
    # the first column reads as words, with the key (requirement_limits' labels)
    assert [r[0][0] for r in rows] == ["angle of attack (alpha)", "lift", "(all requirements)"]
    html = _table(["requirement", "limit", "passed", "failed", "runs", "pass fraction", "lb", "goal"], rows, 2)
    cells = re.findall(r"<td( class=\"([^\"]*)\")?>([^<]*)</td>", html)
    for _, cls, text in cells:
        if text in ("not shown", "n/a") or text.endswith("%") and text != "100.00 %":
            assert "fail" not in cls.split(), (cls, text)
    assert any(text == "not shown" and "na" in cls.split() for _, cls, text in cells)
    state = verdict_state(stats, ["alpha", "lift"])
    assert state == NOT_SHOWN
    page = _html({"title": "t"}, [("Verdict", [("verdict", "met, not shown", state)])], {})
    assert '<div class="verdict na">' in page and "td.na{" in page
    assert 'class="fail"' not in html and 'verdict ok' not in page
    # 400 runs without a failure: shown, green everywhere
    stats = _stats(400)
    assert verdict_state(stats, ["alpha", "lift"]) is True
    assert all(ok is True for _, ok in pass_fraction_rows(stats, ["alpha", "lift"])[0][5:])
    # a failure: red box and red cells (a failure stays a failure)
    stats = _stats(10, fail_alpha=3)
    assert verdict_state(stats, ["alpha", "lift"]) is False
    row = pass_fraction_rows(stats, ["alpha", "lift"])[0]
    assert row[5][1] is False and row[7] == ("not met", False)
    assert 'class="fail"' in _table(["a"] * 8, [row], 2)
    # a cell without a value ("n/a") is never red
    assert 'class="na"' in _table(["a", "b"], [[("x", None), ("n/a", False)]], 1)


def test_separation_figure_without_guidance_points_is_a_note_not_empty_axes():
    """8. Flown margins computed at the nozzle commands only (no guidance break point): the
    separation figure says so in words on hidden axes, instead of an empty frame."""
    import warnings

    from launchctl.design import flown as F
    from launchctl.flight.control import load_gains
    from launchctl.flight.guidance import default_program
    from launchctl.linear.linearize import linearize_path
    from launchctl.outputs.margin_report import _flown_requirement_figures
    from launchctl.vehicle.config import DEFAULT_VEHICLE, load_vehicle

    path = linearize_path(load_vehicle(), [86.31], program=default_program())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fa = F.analyse_flown(path, load_gains(DEFAULT_VEHICLE.parent / "gains_pid_default.json"),
                             points=("xi_cmd", "zeta_cmd"), mimo=False)
    assert fa.separation()["channels"] == {}
    fig = _flown_requirement_figures(path, {"pid": fa})["flown_separation"]
    (ax,) = fig.axes
    assert not ax.axison and not ax.lines
    assert any("not analysed" in t for t in _texts(fig)), _texts(fig)
