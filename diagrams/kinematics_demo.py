"""Kinematics demo: the 3-section OctArm drawn in a few constant-curvature shapes.

The shapes are ``continuum_drake.experiments.kinematics_shapes.KinematicsShapes`` (straight, C
bend, S bend, spatial extended; ``--config`` may give others). Writes <out>/kinematics_demo.png
(matplotlib, one panel per shape), <out>/kinematics_demo.html (a self-contained Meshcat replay
stepping through the shapes, one per second) and <out>/run.json.

    python diagrams/kinematics_demo.py [--out out] [--config FILE.yaml] [--print-config] [--quick]
"""

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from continuum_drake.experiments.kinematics_shapes import KinematicsShapes, allen_configurations  # noqa: E402
from continuum_drake.experiments.scripting import add_run_arguments, finish_run, settings_from  # noqa: E402
from continuum_drake.kinematics import section_transforms, tendon_lengths  # noqa: E402
from continuum_drake.outputs import save_figure_atomic  # noqa: E402
from continuum_drake.params import OCTARM  # noqa: E402
from continuum_drake.visualization import (  # noqa: E402
    SECTION_COLORS,
    MeshcatRobotDrawer,
    offline_meshcat,
    plot_robot_3d,
    save_static_html,
    set_axes_equal,
)


def plot_shapes(shapes, path):
    fig = plt.figure(figsize=(4.3 * len(shapes), 4.6))
    all_points = []
    for k, (name, q) in enumerate(shapes.items()):
        ax = fig.add_subplot(1, len(shapes), k + 1, projection="3d")
        all_points.append(plot_robot_3d(ax, q))
        ax.set_title(name)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    for ax in fig.axes:
        set_axes_equal(ax, np.vstack(all_points))
    names = (
        ("proximal", "middle", "distal")
        if len(OCTARM) == 3
        else [f"section {i + 1}" for i in range(len(OCTARM))]
    )
    handles = [
        Line2D([], [], color=SECTION_COLORS[i % len(SECTION_COLORS)], lw=3, label=f"{name} section")
        for i, name in enumerate(names)
    ]
    handles.append(Line2D([], [], color="k", marker="o", ls="", ms=4, label="section tip"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def save_replay(shapes, path):
    meshcat = offline_meshcat()
    drawer = MeshcatRobotDrawer(meshcat, [sec.radius for sec in OCTARM], frames=True)
    meshcat.StartRecording(set_visualizations_while_recording=False)
    for k, q in enumerate(shapes.values()):
        drawer.draw(q, time=1.0 * k)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    save_static_html(meshcat, path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, "out", bag=False)  # shapes, nothing simulated in time
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, KinematicsShapes, KinematicsShapes.quick_study)
    except ValueError as error:
        parser.error(str(error))

    shapes = allen_configurations(settings)
    png = os.path.join(args.out, "kinematics_demo.png")
    plot_shapes(shapes, png)
    html = os.path.join(args.out, "kinematics_demo.html")
    save_replay(shapes, html)
    finish_run(args.out, settings.quick, argv if argv is not None else sys.argv[1:], settings)

    width = max(20, max(len(name) for name in shapes) + 1)
    print(
        f"{'shape':<{width}} {'tip x [m]':>9} {'tip y [m]':>9} {'tip z [m]':>9}   "
        "tendon lengths of the tip section [m]"
    )
    for name, q in shapes.items():
        tip = section_transforms(q)[-1][:3, 3]
        tip = np.where(np.abs(tip) < 5e-5, 0.0, tip)  # no "-0.0000"
        lengths = tendon_lengths(*q[-1], OCTARM[-1].d)
        print(f"{name:<{width}} {tip[0]:9.4f} {tip[1]:9.4f} {tip[2]:9.4f}   {np.round(lengths, 4)}")
    print(f"wrote {png}\nwrote {html}")


if __name__ == "__main__":
    main()
