"""docs/api.md runs as written, and its numbers are the toolkit's own.

Every ```python block of the page is executed in order in one namespace (the page is one
script), in a fresh folder where the page's own ``lvctl linearize`` command has been run
first, so a renamed function, a changed signal name or a wrong claim in an example
fails here. The numbers the examples compute with python-control are then checked
against launchctl's independent results on the same slice:

* gain and phase margins (``ct.stability_margins``) against the flown-loop margins of
  :func:`launchctl.design.flown.flown_slice_margins` (what ``lvctl design`` and
  ``lvctl margins`` report): within 0.01 dB and 0.01 deg. Both find the same crossings of
  the same ``L(jw)``; python-control by the roots of the transfer function's polynomials
  (converted from a 26-state realization, which costs digits), launchctl by a frequency
  grid refined with brentq on the state space. Over every third slice of the path, both
  laws and four break points the largest difference is 3e-4 dB (lower margin) and 1.4e-5
  deg; 0.01 dB (0.1 % of gain) is 30 times that and 100 times finer than anything a
  requirement (6 dB) can resolve;
* the closed loop ``ct.feedback(L, 1)`` against the eigenvalues of the flown loop's state
  matrix (:attr:`launchctl.design.flown.FlownLoop.a_closed`), to 1e-8 relative (the same
  matrix up to the sign convention, assembled twice);
* the minimal closed loop: DC gain 1 (the integral action tracks a constant reference),
  to 1e-9 (the solve of a well-conditioned 8-state system).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
from pathlib import Path

import control as ct
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "api.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(encoding="utf-8"), re.S | re.M)


@pytest.fixture(scope="module")
def doc(tmp_path_factory) -> tuple[Path, dict]:
    """Run the page: its ``lvctl linearize`` command(s), then every python block in order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from launchctl.apps.cli import main

    work = tmp_path_factory.mktemp("api_docs")
    cmds = [ln.strip() for b in _blocks("bash") for ln in b.splitlines() if ln.strip().startswith("lvctl linearize")]
    assert cmds, "docs/api.md has no `lvctl linearize` command"
    blocks = _blocks("python")
    assert len(blocks) >= 10, len(blocks)
    ns: dict = {"__name__": "docs_api_md"}
    cwd = os.getcwd()
    os.chdir(work)
    try:
        for c in cmds:
            with contextlib.redirect_stdout(io.StringIO()):
                assert main(shlex.split(c)[1:]) == 0, c
        for i, code in enumerate(blocks, start=1):
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    exec(compile(code, f"docs/api.md python block {i}", "exec"), ns)
            except Exception as exc:  # name the block: the traceback points into it
                raise AssertionError(f"docs/api.md python block {i} ({code.splitlines()[0]!r}) raised "
                                     f"{type(exc).__name__}: {exc}") from exc
    finally:
        os.chdir(cwd)
        plt.close("all")
    return work, ns


def test_every_example_runs_and_writes_its_files(doc):
    work, ns = doc
    for name in ("path", "sl", "G", "Gy", "sched", "K", "flown", "L", "cl", "m", "T", "T_hand", "info", "S"):
        assert name in ns, name
    for f in ("path.npz", "path.mat", "bode_zeta_cmd.png"):
        assert (work / f).stat().st_size > 1000, f
    # the slice the page talks about is Ma = 1
    assert ns["sl"].data["mach"] == pytest.approx(1.0, abs=0.05)


def test_python_control_margins_are_launchctls(doc):
    from launchctl.design.flown import FlownLoopConfig, flown_slice_margins
    from launchctl.vehicle.config import load_vehicle
    from launchctl.verify.verification import default_schedule

    _, ns = doc
    sl = ns["sl"]
    t = sl.data["t_s"]
    ref = flown_slice_margins(sl, "pid", default_schedule("pid").at(t), FlownLoopConfig.from_vehicle(load_vehicle()),
                              points=("zeta_cmd",), mimo=False, mode_study=False).siso["zeta_cmd"]
    assert ref.closed_loop_stable
    assert 3.0 < ref.gain_margin_lower_dB < ref.gain_margin_upper_dB < 60.0  # both margins exist here
    assert ns["gm_lower_dB"] == pytest.approx(ref.gain_margin_lower_dB, abs=0.01)
    assert ns["gm_upper_dB"] == pytest.approx(ref.gain_margin_upper_dB, abs=0.01)
    assert ns["pm_deg"] == pytest.approx(ref.phase_margin_deg, abs=0.01)
    # the page's own launchctl call (default grid) gives the same margins
    m = ns["m"]
    assert m.gain_margin_lower_dB == pytest.approx(ref.gain_margin_lower_dB, abs=1e-3)
    assert m.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=1e-3)
    # python-control's default answer is the crossing nearest unit gain: the lower one here
    with np.errstate(over="ignore", divide="ignore"):
        gm = ct.stability_margins(ns["L"])[0]
    assert -20 * np.log10(gm) == pytest.approx(ref.gain_margin_lower_dB, abs=0.01)


def test_reclosed_loop_is_the_flown_loop(doc):
    from launchctl.design.flown import FlownLoopConfig, build_flown_loop
    from launchctl.vehicle.config import load_vehicle
    from launchctl.verify.verification import default_schedule

    _, ns = doc
    sl = ns["sl"]
    fl = build_flown_loop(sl, "pid", default_schedule("pid").at(sl.data["t_s"]),
                          FlownLoopConfig.from_vehicle(load_vehicle()))
    want = np.sort_complex(np.linalg.eigvals(fl.a_closed))
    got = np.sort_complex(ns["cl"].poles())
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8)
    assert want.real.max() < 0


def test_minimal_closed_loop_tracks_its_reference(doc):
    _, ns = doc
    T, T_hand = ns["T"], ns["T_hand"]
    assert ct.dcgain(T) == pytest.approx(1.0, abs=1e-9)
    assert ct.dcgain(T_hand) == pytest.approx(1.0, abs=1e-9)
    info = ns["info"]
    assert info["SteadyStateValue"] == pytest.approx(1.0, abs=1e-9)
    assert 0.0 < info["RiseTime"] < 5.0 and 0.0 < info["Overshoot"] < 60.0 and np.isfinite(info["SettlingTime"])
    # the hand-built loop (11 states) holds the library's minimal one: every pole of T is one of T_hand's
    ph = T_hand.poles()
    for p in T.poles():
        assert np.min(np.abs(ph - p)) <= 1e-6 * max(1.0, abs(p)), p
    assert T.poles().real.max() < 0


def test_every_documented_system_has_names_and_units(doc):
    from launchctl.linear.pcontrol import signal_units

    _, ns = doc
    for name in ("G", "G_theta", "Gy", "K", "Ky", "flown", "L", "cl", "T", "T_hand"):
        sys = ns[name]
        u = signal_units(sys)
        assert list(u["inputs"]) == sys.input_labels and list(u["outputs"]) == sys.output_labels, name
        assert all(u["inputs"].values()) and all(u["outputs"].values()), name


def test_the_matlab_block_uses_the_files_variables(doc):
    """The MATLAB example cannot run here; every variable it reads must be in the files."""
    import scipy.io

    from launchctl.linear.matlab import mat_variables

    work, ns = doc
    (matlab,) = _blocks("matlab")
    path_vars = set(scipy.io.loadmat(work / "path.mat"))
    used = set(re.findall(r"\bS\.(\w+)", matlab))
    assert used and used <= path_vars, used - path_vars
    design = mat_variables(ns["path"], {"pid": ns["sched"]})
    for law, field in re.findall(r"\bD\.gains_(\w+)\.(\w+)", matlab):
        assert field in design[f"gains_{law}"], field
    # the file holds the path bit for bit
    S = scipy.io.loadmat(work / "path.mat")
    for k, s in enumerate(ns["path"].slices):
        for key in ("A", "B", "C", "D"):
            assert np.array_equal(S[key][:, :, k], getattr(s, key)), (k, key)


def test_the_public_api_is_documented():
    text = DOC.read_text(encoding="utf-8")
    for name in ("LinearPath.load", "linearize_path", "slice_at", "slice_statespace", "channel_plant",
                 "controller_statespace", "law_statespace", "flown_statespace", "loop_statespace",
                 "closed_loop_attitude", "signal_units", "SIGNAL_UNITS", "prepare_loop", "loop_margins",
                 "ct.stability_margins", "ct.bode_plot", "ct.step_response", "ct.feedback", "ct.step_info",
                 "write_mat", "lvctl linearize --out path.npz --mat path.mat", "lvctl design", "--mat"):
        assert name in text, name
