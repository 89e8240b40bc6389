"""Execute every notebook in notebooks/ (kernel python3) so the examples cannot rot; their
assert cells check the key outputs."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_notebooks_are_found():
    names = {p.name for p in NOTEBOOKS}
    assert {"01_rheology_and_scratch.ipynb", "02_mesoscale_contact_calibration.ipynb"} <= names


# Executing a notebook starts a kernel that compiles again what the tests compile in-process
# (20 s a notebook on 2 cores; the wear notebook's slurry transients and calibration about
# 80 s, the numerical scratch's runs and fits about 3 min): every notebook runs in CI's slow
# suite, at every CI run; the default run checks that they are found.
_SLOW_NOTEBOOKS = {
    "01_rheology_and_scratch.ipynb",
    "02_mesoscale_contact_calibration.ipynb",
    "03_core_drill_wear.ipynb",
    "04_numerical_scratch_calibration.ipynb",
}


@pytest.mark.parametrize(
    "path",
    [
        pytest.param(p, marks=pytest.mark.slow) if p.name in _SLOW_NOTEBOOKS else p
        for p in NOTEBOOKS
    ],
    ids=lambda p: p.name,
)
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    # A notebook that runs is not one that is right: each asserts its key outputs (recovered
    # parameters within their stated tolerance, the gradient checks) in its own cells.
    asserts = sum(
        line.lstrip().startswith("assert ")
        for cell in nb.cells
        if cell.cell_type == "code"
        for line in cell.source.splitlines()
    )
    assert asserts >= 3, f"{path.name}: {asserts} assert statements"
    client = NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()  # raises CellExecutionError on the first failing cell
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors
