"""MATLAB export (``lvctl linearize --mat``, ``lvctl design --mat``, :mod:`launchctl.linear.matlab`).

Each file is read back with plain :func:`scipy.io.loadmat` (what a MATLAB user's
``load`` sees, bar the struct wrapping): the same matrices bit for bit, the same names
and units in cell arrays of char, the slice data and the gain schedules.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from cli_run import run_cli as _cli

from launchctl.apps.cli import main
from launchctl.errors import ConfigError
from launchctl.flight.control import load_gains
from launchctl.laws import get_law
from launchctl.linear.linearize import (
    LIN_INPUT_UNITS,
    LIN_INPUTS,
    LIN_OUTPUT_UNITS,
    LIN_OUTPUTS,
    LIN_STATE_UNITS,
    LIN_STATES,
    LinearPath,
    linearize_path,
)
from launchctl.linear.matlab import check_mat_file, mat_variables, write_mat
from launchctl.vehicle.config import load_vehicle
from launchctl.verify.verification import default_schedule


@pytest.fixture(scope="module")
def path():
    return linearize_path(load_vehicle(), times=[60.0, 86.31])


def _names(cell: np.ndarray) -> list[str]:
    """A MATLAB cell array of char, as scipy reads it: an (n, 1) object array of 1-element str arrays."""
    assert cell.dtype == object and cell.shape[1] == 1, (cell.dtype, cell.shape)
    return [str(c[0]) for c in cell[:, 0]]


def _check_path(S: dict, path: LinearPath) -> None:
    n = len(path.slices)
    for key, shape in (("A", (15, 15)), ("B", (15, 9)), ("C", (10, 15)), ("D", (10, 9))):
        assert S[key].dtype == np.float64 and S[key].shape == (*shape, n), (key, S[key].shape)
        for k, s in enumerate(path.slices):
            want = np.asarray(getattr(s, key), dtype=np.float64)
            assert S[key][:, :, k].tobytes() == np.ascontiguousarray(want).tobytes(), (key, k)  # bit for bit
    assert _names(S["StateName"]) == list(LIN_STATES)
    assert _names(S["InputName"]) == list(LIN_INPUTS)
    assert _names(S["OutputName"]) == list(LIN_OUTPUTS)
    assert _names(S["StateUnit"]) == list(LIN_STATE_UNITS)
    assert _names(S["InputUnit"]) == list(LIN_INPUT_UNITS)
    assert _names(S["OutputUnit"]) == list(LIN_OUTPUT_UNITS)
    for key in ("t_s", "mach", "dynamic_pressure_Pa", "airspeed_mps"):
        assert S[key].shape == (n, 1), key
        assert [float(v) for v in S[key][:, 0]] == [float(s.data[key]) for s in path.slices], key
    assert str(S["config_hash"][0]) == path.meta["config_hash"]
    assert str(S["vehicle"][0]) == path.meta["vehicle"]


def test_path_reads_back_bit_for_bit(path, tmp_path):
    f = tmp_path / "path.mat"
    write_mat(f, path)
    S = scipy.io.loadmat(f)
    _check_path(S, path)
    assert str(S["kind"][0]) == "launchctl.linear_path" and "laws" not in S
    # the file mode is the usual one (umask applied), not mkstemp's 0600
    umask = os.umask(0)
    os.umask(umask)
    assert f.stat().st_mode & 0o777 == 0o666 & ~umask


def test_design_schedules_read_back(path, tmp_path):
    f = tmp_path / "design.mat"
    sched = {"pid": default_schedule("pid"), "uir": default_schedule("uir")}
    write_mat(f, path, sched)
    S = scipy.io.loadmat(f)
    _check_path(S, path)
    assert str(S["kind"][0]) == "launchctl.design"
    assert _names(S["laws"]) == ["pid", "uir"]
    for law, sc in sched.items():
        st = S[f"gains_{law}"][0, 0]
        assert str(st["law"][0]) == law
        assert _names(st["loops"]) == ["x", "y", "z"]
        assert _names(st["param_names"]) == list(get_law(law).param_names)
        assert _names(st["param_units"]) == list(get_law(law).param_units)
        assert st["t_s"].shape == (sc.t_s.size, 1) and np.array_equal(st["t_s"][:, 0], sc.t_s)
        assert st["gains"].shape == sc.gains.shape and np.array_equal(st["gains"], sc.gains)
        for k, s in enumerate(path.slices):
            assert np.array_equal(st["gains_at_slices"][:, :, k], sc.at(s.data["t_s"]))


def test_one_slice_keeps_its_third_dimension(path, tmp_path):
    one = LinearPath(path.slices[:1], meta=dict(path.meta))
    f = tmp_path / "one.mat"
    write_mat(f, one)
    S = scipy.io.loadmat(f)
    _check_path(S, one)


def test_a_failed_write_leaves_the_old_file(path, tmp_path):
    f = tmp_path / "keep.mat"
    write_mat(f, path)
    before = f.read_bytes()
    with pytest.raises(ConfigError, match="schedule given for law 'uir' is a 'pid' schedule"):
        write_mat(f, path, {"uir": default_schedule("pid")})
    with pytest.raises(ConfigError, match="law name 'no good' must be a MATLAB identifier"):
        write_mat(f, path, {"no good": default_schedule("pid")})
    assert f.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mat"]  # no temporary file left


@pytest.mark.parametrize("name, match", [
    ("path.txt", "--mat 'path.txt': a MATLAB file name must end in .mat"),
    ("path", "a MATLAB file name must end in .mat"),
    (".mat", "a MATLAB file name must end in .mat"),
    ("missing/path.mat", "output folder 'missing' does not exist"),
])
def test_bad_file_names(tmp_path, monkeypatch, name, match):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=match):
        check_mat_file(name, "--mat")


def test_empty_path_is_refused():
    with pytest.raises(ConfigError, match="has no slices"):
        mat_variables(LinearPath([], meta={}))


# ------------------------------------------------------------------ the command line


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory) -> Path:
    """``lvctl linearize --mat`` then ``lvctl design --mat`` on its path (two slices)."""
    d = tmp_path_factory.mktemp("matlab_cli")
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["linearize", "--times", "60,86.31", "--out", str(d / "p.npz"), "--mat", str(d / "p.mat")]) == 0
        assert main(["design", "--controller", "pid", "--path", str(d / "p.npz"), "--out", str(d / "g.json"),
                     "--mat", str(d / "d.mat")]) in (0, 1)
    return d


def test_linearize_mat_is_the_npz(cli_files):
    S = scipy.io.loadmat(cli_files / "p.mat")
    _check_path(S, LinearPath.load(cli_files / "p.npz"))


def test_design_mat_is_the_path_and_the_gains_file(cli_files):
    S = scipy.io.loadmat(cli_files / "d.mat")
    path = LinearPath.load(cli_files / "p.npz")
    _check_path(S, path)
    g = load_gains(cli_files / "g.json")
    st = S["gains_pid"][0, 0]
    assert _names(S["laws"]) == ["pid"]
    assert np.array_equal(st["gains"], g.gains) and np.array_equal(st["t_s"][:, 0], g.t_s)
    assert json.loads((cli_files / "g.json").read_text())["law"] == "pid"


def test_linearize_json_names_the_mat(capsys, tmp_path):
    rc, out, _ = _cli(capsys, ["linearize", "--times", "60", "--mat", str(tmp_path / "a.mat"), "--json"])
    assert rc == 0 and json.loads(out)["mat"] == str(tmp_path / "a.mat")
    rc, out, _ = _cli(capsys, ["linearize", "--times", "60", "--mat", str(tmp_path / "b.mat")])
    assert rc == 0 and f"wrote {tmp_path / 'b.mat'}" in out


@pytest.mark.parametrize("argv, match", [
    (["linearize", "--times", "60", "--mat", "{d}/x.txt"], "--mat '{d}/x.txt': a MATLAB file name must end in .mat"),
    (["linearize", "--times", "60", "--mat", "{d}/exists.mat"], "exists; pass --force to overwrite it"),
    (["linearize", "--times", "60", "--out", "{d}/same.mat", "--mat", "{d}/same.mat"], "is the --out file"),
    (["design", "--out", "{d}/folder", "--mat", "{d}/folder/design.mat"],
     "is inside the --out folder {d}/folder, which the design replaces whole"),
    (["design", "--controller", "pid", "--out", "{d}/g.json", "--mat", "{d}/nowhere/d.mat"],
     "output folder '{d}/nowhere' does not exist"),
])
def test_bad_mat_option_is_refused_before_computing(capsys, tmp_path, monkeypatch, argv, match):
    """Exit 2, one line naming --mat and the rule, and nothing computed (the linearization
    and the design are replaced by a failure here)."""
    import launchctl.linear.linearize as lin

    def boom(*a, **k):
        raise AssertionError("computed before checking --mat")

    monkeypatch.setattr(lin, "linearize_path", boom)
    (tmp_path / "exists.mat").write_bytes(b"old")
    d = str(tmp_path)
    rc, out, err = _cli(capsys, [a.format(d=d) for a in argv])
    assert rc == 2, (rc, out, err)
    assert match.format(d=d) in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert (tmp_path / "exists.mat").read_bytes() == b"old"
