"""A linear path file is validated on load before anything is computed or allocated.

Each damaged file must give a ConfigError naming the slice and the matrix (never a hang in
the margin computations, never a huge allocation, never a KeyError)."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from launchctl.errors import ConfigError
from launchctl.linear.linearize import LinearPath, linearize_path


@pytest.fixture(scope="module")
def small_path():
    return linearize_path(times=[60.0, 86.31])


def _rewrite(src, dst, *, drop=(), replace=None, meta=None):
    """Copy the npz ``src`` to ``dst`` with members dropped or replaced (name -> array)."""
    replace = replace or {}
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in drop}
    arrays.update(replace)
    if meta is not None:
        arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    dst.write_bytes(buf.getvalue())


def _meta(src):
    with np.load(src, allow_pickle=False) as z:
        return json.loads(bytes(z["meta_json"]).decode())


def test_nan_or_inf_in_a_matrix(small_path, tmp_path):
    f = tmp_path / "p.npz"
    small_path.save(f)
    A = np.array(small_path.slices[1].A)
    A[3, 4] = np.nan
    bad = tmp_path / "nan.npz"
    _rewrite(f, bad, replace={"s1_A": A})
    with pytest.raises(ConfigError, match="slice 1: matrix A must be finite"):
        LinearPath.load(bad)
    B = np.array(small_path.slices[0].B)
    B[0, 0] = np.inf
    _rewrite(f, bad, replace={"s0_B": B})
    with pytest.raises(ConfigError, match="slice 0: matrix B must be finite"):
        LinearPath.load(bad)


def test_wrong_shapes_and_missing_keys(small_path, tmp_path):
    f = tmp_path / "p.npz"
    small_path.save(f)
    bad = tmp_path / "bad.npz"
    _rewrite(f, bad, replace={"s0_C": np.zeros((9, 15))})
    with pytest.raises(ConfigError, match=r"slice 0: s0_C must have shape \(10, 15\), has \(9, 15\)"):
        LinearPath.load(bad)
    meta = _meta(f)
    del meta["data"][1]["t_s"]
    _rewrite(f, bad, meta=meta)
    with pytest.raises(ConfigError, match="slice 1: data.t_s must be a finite number, got None"):
        LinearPath.load(bad)
    meta = _meta(f)
    meta["n"] = 3
    _rewrite(f, bad, meta=meta)
    with pytest.raises(ConfigError, match="n must be the number of slices"):
        LinearPath.load(bad)
    _rewrite(f, bad, replace={"s1_fc_guid_x": np.zeros((5, 15))})
    with pytest.raises(ConfigError, match="slice 1: flight-computer linearization damaged"):
        LinearPath.load(bad)


def test_a_header_claiming_a_huge_array_is_refused_before_allocation(small_path, tmp_path):
    f = tmp_path / "p.npz"
    small_path.save(f)
    bad = tmp_path / "huge.npz"
    with zipfile.ZipFile(f) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "s0_A.npy":
                hdr = io.BytesIO()
                np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False,
                                                           "shape": (10**6, 10**6)})
                data = hdr.getvalue() + b"\0" * 64  # the header (with its magic), then almost no data
            zout.writestr(item, data)
    with pytest.raises(ConfigError, match=r"s0_A must have shape \(15, 15\), has \(1000000, 1000000\)"):
        LinearPath.load(bad)


def test_not_a_regular_file(tmp_path):
    with pytest.raises(ConfigError, match="is not a regular file"):
        LinearPath.load(tmp_path)


# ------------------------------------------------------------------ bounded input files
def test_special_and_oversized_input_files_are_refused(tmp_path, monkeypatch):
    """/dev/zero as the vehicle, its aero table or a gains file used to be read without bound
    (MemoryError); a folder or an oversized file is refused the same way, by name."""
    from launchctl import io as lio
    from launchctl.flight.control import load_gains
    from launchctl.vehicle.config import load_vehicle

    with pytest.raises(ConfigError, match=r"vehicle file '/dev/zero' is not a regular file"):
        load_vehicle("/dev/zero")
    with pytest.raises(ConfigError, match=r"gains file '/dev/zero' is not a regular file"):
        load_gains("/dev/zero")
    src = open(lio.__file__.replace("io.py", "data/angara12.toml")).read()
    veh = tmp_path / "v.toml"
    veh.write_text(src.replace('table = "aero_angara12.csv"', 'table = "/dev/zero"'))
    assert "/dev/zero" in veh.read_text()
    # a table outside the vehicle file's folder is refused first; allowed (--allow-outside-paths),
    # /dev/zero is still refused as a file that is not a regular one
    with pytest.raises(ConfigError, match=r"outside the folder of that file"):
        load_vehicle(veh)
    monkeypatch.setenv("LAUNCHCTL_ALLOW_OUTSIDE_PATHS", "1")
    with pytest.raises(ConfigError, match=r"aero.table: file '/dev/zero' is not a regular file"):
        load_vehicle(veh)
    monkeypatch.delenv("LAUNCHCTL_ALLOW_OUTSIDE_PATHS")
    with pytest.raises(ConfigError, match="is not a regular file"):
        load_vehicle(tmp_path)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 2048)
    with pytest.raises(ConfigError, match=r"gains file '.*big.json' is larger than the 0 MiB limit"):
        lio.read_input_bytes(big, "gains file", max_bytes=1024)
    assert lio.read_input_bytes(big, "gains file", max_bytes=4096) == b" " * 2048


def test_campaign_sizes_are_bounded(tmp_path, capsys):
    """--runs 10^12 used to try to allocate 931 GiB and leave a store behind."""
    from launchctl.apps.cli import main

    store = tmp_path / "mc.sqlite"
    for args, msg in ((["--runs", "1000000000000"], "--runs must be in [1, 1000000]"),
                      (["--runs", "4", "--workers", "100000"], "--workers must be in [1, 256]")):
        rc = main(["montecarlo", "run", "--store", str(store), *args])
        err = capsys.readouterr().err
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1
        assert not store.exists()


def test_rrd_files_get_the_usual_mode(tmp_path):
    """Recordings were written 0600 while every other output is 0644 (umask 022)."""
    import os

    from launchctl.flight.sim import simulate
    from launchctl.outputs.rerun_log import write_rrd

    r = simulate(until=2.0)
    old = os.umask(0o022)
    try:
        write_rrd(tmp_path / "r.rrd", r)
    finally:
        os.umask(old)
    assert (os.stat(tmp_path / "r.rrd").st_mode & 0o777) == 0o644


def test_ctrl_c_exits_130_with_one_line_and_the_store_resumes(tmp_path):
    """Ctrl-C during a campaign printed a KeyboardInterrupt traceback. Now: exit 130, one
    line saying what was kept, and the store resumes to the full campaign."""
    import signal
    import subprocess
    import sys
    import time

    store = tmp_path / "mc.sqlite"
    cmd = [sys.executable, "-m", "launchctl", "montecarlo", "run", "--runs", "12", "--store", str(store),
           "--workers", "1"]
    # SIGINT at its default in the child, as under a terminal (a background test run inherits
    # it ignored, and Python then installs no KeyboardInterrupt handler)
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while not store.exists() and time.time() - t0 < 60:
        time.sleep(0.2)
    time.sleep(2.0)
    assert p.poll() is None, "the campaign ended before the interrupt"
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("lvctl:") or "Traceback" in ln]
    assert lines == [lines[-1]] and "interrupted (Ctrl-C)" in lines[-1] and "--resume" in lines[-1], err
    assert "Traceback" not in err
    res = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True, timeout=600)
    assert res.returncode in (0, 1), res.stderr
