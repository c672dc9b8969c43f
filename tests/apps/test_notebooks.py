"""Every notebook runs top to bottom (so they cannot rot); times are printed."""

from __future__ import annotations

import time

import pytest

from ..conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    t0 = time.perf_counter()
    client.execute()
    print(f"\n{path.name}: {time.perf_counter() - t0:.1f} s")


def test_all_five_notebooks_exist():
    names = {p.stem for p in NOTEBOOKS}
    assert {
        "01_envelope",
        "02_sine_tracking",
        "03_confined_space",
        "04_scanning",
        "05_geometric_vs_optimised",
    } <= names
