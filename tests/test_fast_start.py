"""A simulation process loads only what a simulation needs (the performance issue, item 2).

Measured in a fresh interpreter: ``lvctl simulate --json`` must not import python-control,
matplotlib, scipy.signal, scipy.stats, Rerun, Dask or filterpy (each is imported where it
is used: the linear tools, the plots, the turbulence filter, the campaign statistics, the
recordings, the cluster, the estimator)."""

from __future__ import annotations

import json
import subprocess
import sys

FORBIDDEN = ("control", "matplotlib", "scipy.signal", "scipy.stats", "rerun", "dask", "distributed", "filterpy")

CODE = """
import io, contextlib, json, sys
from launchctl.apps.cli import main
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    rc = main(["simulate", "--json"])
print(json.dumps({"rc": rc, "modules": sorted(sys.modules), "out": buf.getvalue()}))
"""


def test_simulate_process_imports_no_heavy_package():
    res = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300, check=True)
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 0
    out = json.loads(doc["out"])
    assert out["status"] == "done"  # the vertical ascent flew
    loaded = [m for m in doc["modules"] if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)]
    assert loaded == [], loaded


def _simulate_modules(env: dict[str, str]) -> list[str]:
    res = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300, check=True,
                         env=env)
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 0 and json.loads(doc["out"])["status"] == "done"
    return doc["modules"]


def test_a_warm_simulate_process_does_not_fit_the_aero_splines(tmp_path):
    """The modified-Akima fit of the Mach tables (scipy.interpolate, about 0.3 s to import) is
    kept in the cache folder: the first process fits and stores it, the next one reads it."""
    import os

    env = {**os.environ, "LAUNCHCTL_CACHE_DIR": str(tmp_path / "cache")}
    first = _simulate_modules(env)
    assert "scipy.interpolate" in first
    assert len(list((tmp_path / "cache").glob("aero_spline_*.npy"))) == 1
    second = _simulate_modules(env)
    assert not any(m == "scipy.interpolate" or m.startswith("scipy.interpolate.") for m in second)


def test_the_cached_splines_are_the_fitted_ones_and_a_bad_file_is_refitted(tmp_path, monkeypatch):
    import numpy as np
    from scipy.interpolate import Akima1DInterpolator

    from launchctl.vehicle import packing
    from launchctl.vehicle.config import load_vehicle

    monkeypatch.setenv("LAUNCHCTL_CACHE_DIR", str(tmp_path))
    veh = load_vehicle()
    t = veh.aero.table
    ref = np.stack([Akima1DInterpolator(t.mach, y, method="makima").c
                    for y in (t.cl_alpha_per_rad, t.cd0, t.cop_station_m, t.cop_shape_b)])
    b1, c1 = packing.aero_spline(veh)  # fitted and stored
    (f,) = tmp_path.glob("aero_spline_*.npy")
    b2, c2 = packing.aero_spline(veh)  # read back
    assert c1.tobytes() == c2.tobytes() == ref.tobytes() and b1.tobytes() == b2.tobytes()
    f.write_bytes(b"not an array")  # a damaged file is ignored and replaced
    _, c3 = packing.aero_spline(veh)
    assert c3.tobytes() == ref.tobytes() and np.load(f).tobytes() == ref.tobytes()
    np.save(f, np.zeros((4, 4, 3)))  # an array of the wrong shape too
    assert packing.aero_spline(veh)[1].tobytes() == ref.tobytes()
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setenv("LAUNCHCTL_CACHE_DIR", str(blocker / "sub"))  # cannot be created, even by root
    # an unusable cache folder only costs the fit
    assert packing.aero_spline(veh)[1].tobytes() == ref.tobytes()
    assert not (blocker / "sub").exists()
