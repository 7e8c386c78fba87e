"""Drawing: Meshcat replay HTML, matplotlib figure, and the kinematics demo script."""

import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from continuum_drake.kinematics import section_transforms  # noqa: E402
from continuum_drake.visualization import MeshcatRobotDrawer, plot_robot_3d, save_static_html  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
Q = np.array([[0.3, 0.0, 0.2], [0.0, -0.6, 0.2], [0.2, 0.2, 0.15]])


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()


def test_meshcat_drawer_places_section_tips(meshcat, tmp_path):
    drawer = MeshcatRobotDrawer(
        meshcat, [0.04, 0.03, 0.02], points_per_section=6, prefix="t1", frames=True
    )
    drawer.draw(Q)
    for i in range(3):
        assert meshcat.HasPath(f"t1/section{i}/ball4")
        assert meshcat.HasPath(f"t1/section{i}/tip_disk/triad/z")
    from pydrake.geometry import Meshcat

    empty, drawn = tmp_path / "empty.html", tmp_path / "robot.html"
    save_static_html(Meshcat(), str(empty))
    save_static_html(meshcat, str(drawn))
    assert drawn.read_text().startswith("<!DOCTYPE html>")
    # The scene (3 x 5 spheres, disks, triads) is embedded in the page.
    assert os.path.getsize(drawn) > os.path.getsize(empty) + 5000
    with pytest.raises(ValueError, match="sections"):
        drawer.draw(Q[:2])
    with pytest.raises(ValueError, match="radii"):
        MeshcatRobotDrawer(meshcat, [])


def test_plot_robot_3d_ends_at_tip():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    points = plot_robot_3d(ax, Q, points_per_section=11)
    np.testing.assert_allclose(points[-1], section_transforms(Q)[-1][:3, 3], atol=1e-14)
    assert len(ax.lines) == 3
    plt.close(fig)
    with pytest.raises(ValueError, match="finite"):
        plot_robot_3d(ax, [[np.nan, 0, 0.1]])


def test_kinematics_demo_writes_png_and_html(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "diagrams", "kinematics_demo.py"),
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    png = tmp_path / "kinematics_demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(tmp_path / "kinematics_demo.html") > 10000
    assert "straight" in result.stdout and "0.5700" in result.stdout  # 3 x 0.19 m straight


def test_plot_robot_3d_draws_a_plant_state_through_its_segment_tips():
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel

    model = PccModel(OCTARM, 3, extensible=True)
    rng = np.random.default_rng(2)
    q = model.default_q() + np.where(
        np.isin(np.arange(model.nq), model.s_index), 0.0, rng.normal(0, 0.2, model.nq)
    )
    ax = plt.figure().add_subplot(projection="3d")
    points = plot_robot_3d(
        ax, np.concatenate([q, np.zeros(model.nq)]), model=model
    )  # the plant's state
    np.testing.assert_allclose(points[-1], model.tip_position(q), atol=1e-12)
    assert len(ax.lines) == model.num_sections and points.shape == (model.num_segments + 1, 3)
    with pytest.raises(ValueError, match="coordinates"):
        plot_robot_3d(ax, q[:-1], model=model)
    plt.close("all")
