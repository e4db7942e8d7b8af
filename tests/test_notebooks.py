"""The notebooks under ``notebooks/`` are committed with their outputs, and run top to
bottom without an error.

The committed notebooks carry the outputs of one clean run from the top (``make notebooks``
executes them in place: every code cell numbered 1 to n in order, no error, no
execution-timing metadata, at most :data:`MAX_BYTES` each). Each notebook is also executed
here with nbclient on the Jupyter kernel ``python3`` of this interpreter (registered into
the venv with ``ipykernel install --sys-prefix`` when it is missing, as on a fresh CI venv),
with a timeout of 120 s per cell; that executed copy is kept in memory only, and a run must
leave no new files beside the notebooks.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from nbclient import NotebookClient

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = ("01_model_tour.ipynb", "02_linearization_and_loop_shaping.ipynb",
             "03_verification_and_robustness.ipynb")
KERNEL = "python3"
CELL_TIMEOUT_S = 120
#: the largest committed notebook, outputs (figures) included
MAX_BYTES = 3_000_000


@pytest.fixture(scope="module")
def kernel_name() -> str:
    """The ``python3`` kernel of this interpreter, registered into its prefix if missing."""
    if KERNEL not in KernelSpecManager().find_kernel_specs():
        subprocess.run([sys.executable, "-m", "ipykernel", "install", "--sys-prefix", "--name", KERNEL],
                       check=True, capture_output=True, text=True)
    assert KERNEL in KernelSpecManager().find_kernel_specs(), "could not register the python3 kernel"
    return KERNEL


def test_the_notebooks_exist():
    for name in NOTEBOOKS:
        assert (NB_DIR / name).is_file(), name


def _figures(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_notebook_carries_the_outputs_of_one_clean_run(name):
    """Every code cell executed, in order from the top (execution counts 1..n), none with an
    error output; the figures are there; no execution-timing metadata (a re-run by
    ``make notebooks`` changes only what the code changed); not too large."""
    path = NB_DIR / name
    assert path.stat().st_size < MAX_BYTES, f"{name}: {path.stat().st_size / 1e6:.2f} MB"
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "a notebook without code"
    counts = [c.get("execution_count") for c in code]
    assert counts == list(range(1, len(code) + 1)), f"{name}: execution counts {counts} (run `make notebooks`)"
    for i, c in enumerate(code):
        errors = [o for o in c.get("outputs", []) if o.get("output_type") == "error"]
        assert not errors, f"{name}: code cell {i} has an error output: {errors[0].get('ename')}"
        streams = [o for o in c.get("outputs", []) if o.get("output_type") == "stream" and o.get("name") == "stderr"]
        assert not any("Traceback" in "".join(o.get("text", "")) for o in streams), f"{name}: code cell {i}"
        assert "execution" not in c.metadata, f"{name}: code cell {i} has execution-timing metadata"
    assert _figures(nb) >= 5, f"{name}: only {_figures(nb)} figures in the committed outputs"
    assert nb.metadata.get("kernelspec", {}).get("name") == KERNEL


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_without_error(name, kernel_name, record_property):
    path = NB_DIR / name
    nb = nbformat.read(path, as_version=4)
    before = sorted(p.name for p in NB_DIR.iterdir())
    client = NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name=kernel_name,
                            resources={"metadata": {"path": str(NB_DIR)}})
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError (with the traceback) on the first failing cell
    wall = time.perf_counter() - t0
    record_property("wall_s", round(wall, 1))
    print(f"{name}: {wall:.1f} s")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, errors
    figures = _figures(nb)
    assert figures >= 5, f"{name}: only {figures} figures were drawn"
    assert sorted(p.name for p in NB_DIR.iterdir()) == before, "the notebook wrote files beside itself"
