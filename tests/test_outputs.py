"""Result files are written atomically, and a failed write leaves nothing behind."""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402


def test_a_figure_that_fails_to_save_leaves_no_file(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_title("$\\notacommand{x}$")  # mathtext fails when the figure is drawn
    path = tmp_path / "figure.svg"  # the SVG writer opens its file before it draws
    with pytest.raises(ValueError):
        save_figure_atomic(fig, path)
    plt.close(fig)
    assert os.listdir(tmp_path) == []


def test_a_saved_figure_replaces_the_old_one_and_no_temporary_file_stays(tmp_path):
    path = tmp_path / "figure.svg"
    path.write_text("old")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    save_figure_atomic(fig, path)
    plt.close(fig)
    assert path.read_text().lstrip().startswith("<?xml") and os.listdir(tmp_path) == ["figure.svg"]
    write_text_atomic(tmp_path / "a.txt", "text")
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "figure.svg"]
