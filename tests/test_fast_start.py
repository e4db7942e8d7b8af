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
