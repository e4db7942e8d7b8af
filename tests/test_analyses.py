"""The paper-figure scripts under ``analyses/`` run, draw, and reproduce the paper's claims.

Each script's ``run(out_dir, small=True)`` is executed once (module-scoped) into a
temporary folder; the tests check that its PNGs exist and are not trivial, and that
the numbers it measured support the qualitative result the paper reports
(docs: /work/shared/spec/model-notes.md, "What the paper reports").
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

ANALYSES = Path(__file__).resolve().parents[1] / "analyses"
MIN_PNG_BYTES = 10_000


def _load(name: str) -> ModuleType:
    path = ANALYSES / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"analyses_{name}", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(name: str, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp(name)
    res = _load(name).run(out, small=True, seed=0)
    res["_out"] = out
    return res


@pytest.fixture(scope="module")
def fig03(tmp_path_factory):
    return _run("fig03_vertical_ascent", tmp_path_factory)


@pytest.fixture(scope="module")
def fig04(tmp_path_factory):
    return _run("fig04_mass_properties", tmp_path_factory)


@pytest.fixture(scope="module")
def fig05(tmp_path_factory):
    return _run("fig05_06_tilted_divergence", tmp_path_factory)


@pytest.fixture(scope="module")
def fig07(tmp_path_factory):
    return _run("fig07_09_disturbed_uncontrolled", tmp_path_factory)


@pytest.fixture(scope="module")
def fig10(tmp_path_factory):
    return _run("fig10_14_pid_vs_uir", tmp_path_factory)


ALL = ("fig03", "fig04", "fig05", "fig07", "fig10")


@pytest.mark.parametrize("which", ALL)
def test_pngs_written_and_not_trivial(which, request):
    res = request.getfixturevalue(which)
    out = res["_out"]
    assert res["pngs"], "no figure written"
    for p in map(Path, res["pngs"]):
        assert p.parent == out and p.suffix == ".png", p
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
        assert p.stat().st_size > MIN_PNG_BYTES, (p, p.stat().st_size)
    # atomic writes leave no temporary files behind
    assert not [f for f in out.iterdir() if f.name.endswith(".tmp")]
    # the summary is valid JSON holding the same PNG list
    doc = json.loads(Path(res["summary_json"]).read_text())
    assert doc["pngs"] == res["pngs"]


def test_fig03_vertical_apogee_drag_rise_shutdown(fig03):
    assert 760e3 <= fig03["apogee_m"] <= 840e3, fig03["apogee_m"]
    assert fig03["burnout_time_s"] == pytest.approx(240.0, abs=0.5)
    assert fig03["thrust_before_burnout_N"] > 1e6 and fig03["thrust_after_burnout_N"] == 0.0
    assert fig03["time_of_max_speed_s"] == pytest.approx(240.0, abs=1.0)
    assert 0.9 <= fig03["mach_at_max_drag"] <= 1.3  # drag rise near Ma = 1
    assert fig03["cd_peak"] > 1.5 * fig03["cd_at_mach_0p5"] and 0.9 <= fig03["mach_at_cd_peak"] <= 1.5
    assert fig03["max_abs_x_m"] < 1e-6 and fig03["max_abs_y_m"] < 1e-6


def test_fig04_mass_linear_cg_not(fig04):
    assert fig04["mass_kg_nonlinearity_percent"] < 0.1
    assert fig04["J_zz_kgm2_nonlinearity_percent"] < 0.1
    assert fig04["cg_m_nonlinearity_percent"] > 1.0
    assert fig04["J_s_kgm2_nonlinearity_percent"] > 1.0
    for k in ("mass_kg", "J_zz_kgm2", "J_s_kgm2", "cg_m"):
        assert fig04[f"{k}_change_after_burnout"] == 0.0  # constant once the propellant is over


def test_fig05_06_tilt_diverges_in_plane(fig05):
    assert fig05["main_case"] == "Phi0 = 1 deg"
    assert fig05["max_alpha_deg"] > 30.0
    assert fig05["max_abs_x_m"] < 1e-3
    assert fig05["time_body_past_horizontal_s"] is not None  # the body vector spins around
    assert len(fig05["cases"]) >= 3 and fig05["all_cases_diverge"]
    assert fig05["max_abs_x_m_all_cases"] < 1e-3


def test_fig07_09_disturbed_vertical_diverges(fig07):
    assert fig07["max_alpha_deg"] > 10.0
    assert fig07["max_tilt_from_vertical_deg"] > 10.0
    assert fig07["apogee_m"] < 0.1 * fig07["undisturbed_apogee_m"]  # a dramatic change


def test_fig10_14_pid_and_uir_indistinguishable(fig10):
    cmp = fig10["pid_vs_uir"]
    assert cmp["max_abs_diff_attitude_deg"] < 0.05
    for law in ("pid", "uir"):
        m = fig10[law]
        assert m["success"], m
        assert m["max_angle_error_deg"] < 0.5
        assert m["max_abs_x_m"] < 0.30  # out-of-plane deviation under 30 cm
        assert m["max_lift_N"] < 5000.0


def test_plots_leave_no_pyplot_figures(fig03, fig10):
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        assert plt.get_fignums() == []


def test_script_main_writes_into_out(tmp_path, capsys):
    mod = _load("fig04_mass_properties")
    out = tmp_path / "nested" / "fig04"
    mod.main(["--out", str(out), "--small"])
    printed = json.loads(capsys.readouterr().out)
    assert (out / "fig04_mass_properties.png").is_file()
    assert printed["pngs"] == [str(out / "fig04_mass_properties.png")]


def test_flown_ltv_delay_splits_the_transonic_gap(tmp_path):
    """The one prediction the nonlinear confirmation misses (PID out of plane at max q:
    0.197 s predicted, 0.157 s flown). The frozen model of the slice gives 0.197 s (the
    flown-loop delay margin); the same loop simulated time-varying over the confirmation's
    12 s window gives less (about 0.18 s): part of the gap is the time variation of the
    frozen models, the rest is not explained by them (still above the 0.157 s flown)."""
    res = _load("flown_ltv_delay").run(tmp_path, small=True)
    assert res["critical_delay_frozen_s"] == pytest.approx(0.197, abs=0.003)
    assert res["critical_delay_worst_frozen_s"] <= res["critical_delay_frozen_s"]
    assert res["critical_delay_ltv_s"] < res["critical_delay_frozen_s"] - 0.01
    assert 0.16 < res["critical_delay_ltv_s"] < 0.19
    assert (tmp_path / "summary.json").exists()
