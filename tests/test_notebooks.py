"""Every chapter notebook runs top to bottom (short settings)."""

import glob
import os

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[os.path.basename(p) for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("CD_NOTEBOOK_DURATION", "8")
    monkeypatch.setenv("CD_NOTEBOOK_QUICK", "1")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": ROOT}}
    ).execute()
    outputs = "".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )
    assert "Traceback" not in outputs
    if "ch3_dynamics" in path:
        assert "max |tau_EL - tau_NE|" in outputs and "live view:" in outputs
    if "ch2_teleoperation" in path:
        assert "obstacle_direction_error_deg" in outputs and "live view:" in outputs
    if "ch4_kmf" in path:
        assert "'goals_reached': 4" in outputs and "live view:" in outputs
    if "ch4_search" in path:
        assert "theta mean" in outputs and "live view:" in outputs
    if "ch2_delay_stability" in path:
        assert "largest C_e stable at 0.1 s one-way delay" in outputs and "sigma_linear" in outputs
        assert "largest relative mismatch" in outputs
        assert "live view:" in outputs
    for cell in nb.cells:  # every chapter shows its block diagram
        if cell.cell_type == "code" and "diagram_svg" in cell.source:
            break
    else:
        raise AssertionError(f"{path} shows no block diagram")


def test_chapter_notebooks_exist():
    names = {os.path.basename(p) for p in NOTEBOOKS}
    assert {
        "ch2_teleoperation.ipynb",
        "ch2_delay_stability.ipynb",
        "ch3_dynamics.ipynb",
        "ch4_kmf.ipynb",
        "ch4_search.ipynb",
    } <= names
