"""The block diagrams committed in diagrams/ show today's diagrams (regenerate with
``python diagrams/block_diagrams.py``)."""

import os

import pytest
from scripts import ROOT, load_script

block_diagrams = load_script("block_diagrams")


@pytest.mark.parametrize("name", ["teleoperation.svg", "pcc_step_response.svg", "search_scene.svg"])
def test_committed_block_diagram_is_current(name):
    diagram = block_diagrams.committed_diagrams()[name]
    text = open(os.path.join(ROOT, "diagrams", name)).read()
    assert text.startswith("<?xml") and "<svg" in text
    assert block_diagrams.missing_labels(diagram, text) == [], (
        "run: python diagrams/block_diagrams.py"
    )


def test_a_stale_diagram_is_detected():
    diagram = block_diagrams.committed_diagrams()["teleoperation.svg"]
    assert "octarm" in block_diagrams.missing_labels(diagram, "<svg></svg>")
