"""Kinematics demo: the 3-section OctArm drawn in a few constant-curvature shapes.

Writes out/kinematics_demo.png (matplotlib, one panel per shape) and
out/kinematics_demo.html (a self-contained Meshcat replay stepping through the shapes).

    python diagrams/kinematics_demo.py [--out out]
"""

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.kinematics import jones_to_allen, section_transforms, tendon_lengths  # noqa: E402
from continuum_drake.outputs import save_figure_atomic  # noqa: E402
from continuum_drake.params import OCTARM  # noqa: E402
from continuum_drake.visualization import (  # noqa: E402
    MeshcatRobotDrawer,
    plot_robot_3d,
    save_static_html,
    set_axes_equal,
)


def demo_shapes():
    """Named (N, 3) Allen configurations of the OctArm: straight, C, S and a spatial twist."""
    s = [sec.length for sec in OCTARM]
    return {
        "straight": np.array([[0.0, 0.0, si] for si in s]),
        "C bend": np.array([jones_to_allen(si, np.pi / 3 / si, 0.0) for si in s]),
        "S bend": np.array([jones_to_allen(s[0], np.pi / 4 / s[0], 0.0),
                            jones_to_allen(s[1], np.pi / 2 / s[1], np.pi),
                            jones_to_allen(s[2], np.pi / 4 / s[2], 0.0)]),
        "spatial, extended": np.array(
            [jones_to_allen(sec.s_max, np.pi / 4 / sec.s_max, phi)
             for sec, phi in zip(OCTARM, (0.0, 2 * np.pi / 3, 4 * np.pi / 3))]),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output directory")
    args = parser.parse_args()

    shapes = demo_shapes()
    fig = plt.figure(figsize=(4 * len(shapes), 4.5))
    all_points = []
    for k, (name, q) in enumerate(shapes.items()):
        ax = fig.add_subplot(1, len(shapes), k + 1, projection="3d")
        all_points.append(plot_robot_3d(ax, q))
        ax.set_title(name)
    for ax in fig.axes:
        set_axes_equal(ax, np.vstack(all_points))
    fig.tight_layout()
    png = os.path.join(args.out, "kinematics_demo.png")
    save_figure_atomic(fig, png, dpi=110)

    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    drawer = MeshcatRobotDrawer(meshcat, [sec.radius for sec in OCTARM], frames=True)
    meshcat.StartRecording(set_visualizations_while_recording=False)
    for k, q in enumerate(shapes.values()):
        drawer.draw(q, time=1.0 * k)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    html = os.path.join(args.out, "kinematics_demo.html")
    save_static_html(meshcat, html)

    print(f"{'shape':<20} {'tip x':>8} {'tip y':>8} {'tip z':>8}   tendon lengths of the tip section [m]")
    for name, q in shapes.items():
        tip = section_transforms(q)[-1][:3, 3]
        lengths = tendon_lengths(*q[-1], OCTARM[-1].d)
        print(f"{name:<20} {tip[0]:8.4f} {tip[1]:8.4f} {tip[2]:8.4f}   {np.round(lengths, 4)}")
    print(f"wrote {png}\nwrote {html}")


if __name__ == "__main__":
    main()
