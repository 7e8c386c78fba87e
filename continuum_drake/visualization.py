"""Drawing multi-section constant-curvature robots: Meshcat (the RViz model of 2.3.2),
self-contained HTML replays, and matplotlib figures.
"""

from collections.abc import Iterable
from typing import TYPE_CHECKING, Optional

import numpy as np
from numpy.typing import ArrayLike

from continuum_drake.kinematics import robot_backbone_points, section_transforms
from continuum_drake.outputs import PathLike, write_text_atomic

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d import Axes3D
    from pydrake.geometry import Meshcat
    from pydrake.systems.framework import Diagram

    from continuum_drake.contact.scene import ContactScene
    from continuum_drake.pcc.model import PccModel

SECTION_COLORS = [
    (0.85, 0.33, 0.10),
    (0.00, 0.45, 0.74),
    (0.47, 0.67, 0.19),
    (0.49, 0.18, 0.56),
    (0.93, 0.69, 0.13),
]


def _check_q(q):
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"q must be an (N, 3) array of (u, v, s) per section, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q must be finite")
    return q


class MeshcatRobotDrawer:
    """Draws a multi-section constant-curvature robot in Meshcat.

    The backbone of each section is a row of spheres (radius = that section's radius [m])
    and each section tip carries a thin disk; optional triads show the section frames.
    Create once, then call ``draw(q)`` as often as needed (e.g. once per recorded frame).
    """

    def __init__(self, meshcat, radii, points_per_section=15, prefix="robot", frames=False):
        from pydrake.geometry import Cylinder, Rgba, Sphere

        if points_per_section < 2:
            raise ValueError(f"points_per_section must be >= 2, got {points_per_section}")
        self.meshcat = meshcat
        self.radii = [float(r) for r in radii]
        if not self.radii or min(self.radii) <= 0:
            raise ValueError(f"radii must be a non-empty list of positive radii [m], got {radii}")
        self.points_per_section = int(points_per_section)
        self.prefix = prefix
        self.frames = frames
        for i, r in enumerate(self.radii):
            rgba = Rgba(*SECTION_COLORS[i % len(SECTION_COLORS)], 1.0)
            for j in range(self.points_per_section - 1):
                meshcat.SetObject(f"{prefix}/section{i}/ball{j}", Sphere(r), rgba)
            meshcat.SetObject(
                f"{prefix}/section{i}/tip_disk", Cylinder(1.3 * r, 0.004), Rgba(0.2, 0.2, 0.2, 1.0)
            )
            if frames:
                self._add_triad(f"{prefix}/section{i}/tip_disk/triad", 4 * r)
        meshcat.SetObject(
            f"{prefix}/base", Cylinder(1.5 * self.radii[0], 0.01), Rgba(0.3, 0.3, 0.3, 1.0)
        )

    def draw(self, q: ArrayLike, time: Optional[float] = None) -> None:
        """Place the robot at q, an (N, 3) array of (u, v, s) per section [rad, rad, m].

        With ``time`` given, the poses are written into the Meshcat recording at that time.
        """
        from pydrake.math import RigidTransform, RotationMatrix

        q = _check_q(q)
        if q.shape[0] != len(self.radii):
            raise ValueError(f"q has {q.shape[0]} sections, the drawer {len(self.radii)}")
        points = robot_backbone_points(q, self.points_per_section)
        tips = section_transforms(q)
        kwargs = {} if time is None else {"time_in_recording": time}
        per = self.points_per_section - 1
        for i in range(q.shape[0]):
            for j in range(per):
                self.meshcat.SetTransform(
                    f"{self.prefix}/section{i}/ball{j}",
                    RigidTransform(points[1 + i * per + j]),
                    **kwargs,
                )
            pose = RigidTransform(RotationMatrix(tips[i][:3, :3]), tips[i][:3, 3])
            self.meshcat.SetTransform(f"{self.prefix}/section{i}/tip_disk", pose, **kwargs)

    def _add_triad(self, path, length):
        """x, y, z axes (red, green, blue) of a frame as thin cylinders, each ``length`` [m]."""
        from pydrake.geometry import Cylinder, Rgba
        from pydrake.math import RigidTransform, RollPitchYaw

        half = length / 2
        axes = {
            "x": (RollPitchYaw(0, np.pi / 2, 0), [half, 0, 0], Rgba(1, 0, 0, 1)),
            "y": (RollPitchYaw(np.pi / 2, 0, 0), [0, half, 0], Rgba(0, 1, 0, 1)),
            "z": (RollPitchYaw(0, 0, 0), [0, 0, half], Rgba(0, 0, 1, 1)),
        }
        for name, (rpy, offset, rgba) in axes.items():
            self.meshcat.SetObject(f"{path}/{name}", Cylinder(length / 20, length), rgba)
            self.meshcat.SetTransform(f"{path}/{name}", RigidTransform(rpy, offset))


def offline_meshcat() -> "Meshcat":
    """A ``pydrake.geometry.Meshcat`` for recording replays to save with ``save_static_html``,
    without Drake's "listening at http://localhost:..." line (a URL that dies with the script)."""
    import logging

    from pydrake.geometry import Meshcat

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(logging.WARNING, level))
    try:
        return Meshcat()
    finally:
        logger.setLevel(level)


def save_static_html(meshcat: "Meshcat", path: PathLike) -> None:
    """Write Meshcat's self-contained replay page (``meshcat.StaticHtml()``) atomically."""
    write_text_atomic(path, meshcat.StaticHtml())


def plot_robot_3d(
    ax: "Axes3D",
    q: ArrayLike,
    points_per_section: int = 30,
    label: Optional[str] = None,
    alpha: float = 1.0,
    model: Optional["PccModel"] = None,
) -> np.ndarray:
    """Draw a robot's backbone on a matplotlib 3D axis; returns the drawn points (M, 3) [m].

    Without ``model``, q is (N, 3) Allen parameters (u, v [rad], s [m]) per section, drawn as
    constant-curvature arcs. With a ``PccModel``, q is that model's (or its ``PccPlant``'s)
    coordinate vector (nq; the first nq entries of the plant's ``state`` work too), drawn as the
    rigid-segment chain through the segment tips. Sections are coloured as in Meshcat; section
    tips are marked with dots.
    """
    if model is not None:
        q = np.asarray(q, dtype=float)
        if q.ndim != 1 or q.size not in (model.nq, 2 * model.nq):
            raise ValueError(
                f"q must be the model's {model.nq} coordinates (or its state), got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ValueError("q must be finite")
        points, per, sections = (
            model.backbone_points(q[: model.nq]),
            model.segments_per_section,
            model.num_sections,
        )
    else:
        q = _check_q(q)
        points, per, sections = (
            robot_backbone_points(q, points_per_section),
            points_per_section - 1,
            q.shape[0],
        )
    for i in range(sections):
        seg = points[i * per : (i + 1) * per + 1]
        ax.plot(
            seg[:, 0],
            seg[:, 1],
            seg[:, 2],
            color=SECTION_COLORS[i % len(SECTION_COLORS)],
            lw=3,
            alpha=alpha,
            label=label if i == 0 else None,
        )
    tips = points[per::per]
    ax.scatter(tips[:, 0], tips[:, 1], tips[:, 2], color="k", s=8, alpha=alpha)
    return points


def set_axes_equal(ax: "Axes3D", points: ArrayLike) -> None:
    """Equal scaling on a 3D axis around the given (M, 3) points."""
    points = np.asarray(points)
    centre = 0.5 * (points.max(axis=0) + points.min(axis=0))
    half = 0.5 * max(np.ptp(points, axis=0).max(), 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


class MeshcatSegmentDrawer:
    """Draws a ``PccModel``'s rigid segments as cylinders in Meshcat (one per segment).

    ``draw(q, time=None)`` places them at joint angles q; with ``time`` the poses go into
    the current Meshcat recording (for ``save_static_html`` replays).
    """

    def __init__(self, meshcat, model, prefix="pcc"):
        from pydrake.geometry import Cylinder, Rgba, Sphere
        from pydrake.math import RigidTransform, RollPitchYaw

        self.meshcat = meshcat
        self.model = model
        self.prefix = prefix
        if model.gravity[2] > 0:
            # A hanging robot (gravity along its +z): show it hanging from a base above.
            height = sum(s.length for s in model.sections) * 1.1
            meshcat.SetTransform(prefix, RigidTransform(RollPitchYaw(np.pi, 0, 0), [0, 0, height]))
        for b in range(
            model.num_bodies
        ):  # the segments (two halves each at the midpoint placement)
            color = SECTION_COLORS[
                model.segment_section[model.body_segment[b]] % len(SECTION_COLORS)
            ]
            meshcat.SetObject(
                f"{prefix}/body{b}",
                Cylinder(model.body_radius[b], model.body_length[b]),
                Rgba(*color, 1.0),
            )
        for j in range(model.num_segments):
            meshcat.SetObject(
                f"{prefix}/joint{j}",
                Sphere(0.8 * model.segment_radius[j]),
                Rgba(0.2, 0.2, 0.2, 1.0),
            )

    def draw(self, q: ArrayLike, time: Optional[float] = None) -> None:
        """Place the segments at the model's coordinates q (nq) [rad, m]; with ``time`` [s],
        in the Meshcat recording at that time."""
        from pydrake.math import RigidTransform, RotationMatrix

        kwargs = {} if time is None else {"time_in_recording": time}
        q = np.asarray(q, dtype=float)
        for b, H in enumerate(self.model.body_transforms(q)):
            centre = H[:3, 3] - H[:3, 2] * (self.model.body_length[b] / 2.0)
            self.meshcat.SetTransform(
                f"{self.prefix}/body{b}",
                RigidTransform(RotationMatrix(H[:3, :3]), centre),
                **kwargs,
            )
        for j, position in enumerate(self.model.joint_positions(q)):
            self.meshcat.SetTransform(f"{self.prefix}/joint{j}", RigidTransform(position), **kwargs)


class MeshcatContactDrawer:
    """Draws a ``contact.ContactScene`` in Meshcat: its obstacles (translucent grey) and, per
    contact, an arrow of the force on the robot (red, ``metres_per_newton`` long per newton).

    ``draw(points, forces, count, time=None)`` takes ``BodyContact``'s ``contact_points`` and
    ``contact_forces`` (3 x ``max_contacts``, base frame [m], [N]) and ``contact_count``; with
    ``time`` [s] the arrows go into the current Meshcat recording. Movable obstacles are drawn
    at their configured place."""

    def __init__(
        self,
        meshcat: "Meshcat",
        scene: "ContactScene",
        prefix: str = "contact",
        metres_per_newton: float = 0.02,
    ) -> None:
        from pydrake.geometry import Cylinder, Rgba

        self.meshcat, self.prefix = meshcat, prefix
        self.slots = scene.params.max_contacts
        self.metres_per_newton = float(metres_per_newton)
        for obstacle in scene.obstacles:
            path = f"{prefix}/obstacles/{obstacle.name}"
            meshcat.SetObject(path, obstacle.drake_shape(), Rgba(0.6, 0.6, 0.6, 0.4))
            meshcat.SetTransform(path, obstacle.pose())
        for k in range(self.slots):
            # A unit-length arrow shaft along its z, scaled to the force.
            meshcat.SetObject(f"{prefix}/force{k}", Cylinder(0.003, 1.0), Rgba(0.9, 0.1, 0.1, 1.0))
            meshcat.SetProperty(f"{prefix}/force{k}", "visible", False)

    def draw(
        self, points: ArrayLike, forces: ArrayLike, count: float, time: Optional[float] = None
    ) -> None:
        """Place the arrows of the first ``count`` contacts."""
        from pydrake.math import RigidTransform, RotationMatrix

        kwargs = {} if time is None else {"time_in_recording": time}
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        forces = np.asarray(forces, dtype=float).reshape(-1, 3)
        shown = min(int(round(float(count))), self.slots)
        for k in range(self.slots):
            path = f"{self.prefix}/force{k}"
            size = float(np.linalg.norm(forces[k])) if k < shown else 0.0
            if size <= 0.0:
                self.meshcat.SetProperty(path, "visible", False, **kwargs)
                continue
            direction = forces[k] / size
            length = size * self.metres_per_newton
            # The arrow ends at the contact, pointing along the force on the robot.
            pose = RigidTransform(
                RotationMatrix.MakeFromOneVector(direction, 2),
                points[k] - 0.5 * length * direction,
            )
            self.meshcat.SetTransform(path, pose, **kwargs)
            self.meshcat.SetProperty(path, "scale", [1.0, 1.0, length], **kwargs)
            self.meshcat.SetProperty(path, "visible", True, **kwargs)


def record_pcc_replay(
    meshcat: "Meshcat",
    model: "PccModel",
    times: Iterable[float],
    qs: Iterable[ArrayLike],
    path: PathLike,
    frame_period: float = 0.05,
) -> None:
    """Write a self-contained Meshcat replay of a PCC trajectory (q rows at times) to path."""
    drawer = MeshcatSegmentDrawer(meshcat, model)
    meshcat.StartRecording(
        frames_per_second=1.0 / frame_period, set_visualizations_while_recording=False
    )
    next_time = -np.inf
    for t, q in zip(times, qs):
        if t >= next_time:
            drawer.draw(q, time=float(t))
            next_time = t + frame_period
    meshcat.StopRecording()
    meshcat.PublishRecording()
    save_static_html(meshcat, path)
    meshcat.Delete()
    meshcat.DeleteRecording()


def diagram_svg(diagram: "Diagram", max_depth: int = 1) -> str:
    """SVG text of a Drake Diagram's block diagram (Graphviz via pydot).

    Raises RuntimeError naming the fix when Graphviz's ``dot`` is not installed.
    """
    import shutil

    import pydot

    if shutil.which("dot") is None:
        raise RuntimeError(
            "Graphviz 'dot' is not installed: run 'apt-get install graphviz' "
            "(or 'make test' as root)"
        )
    (graph,) = pydot.graph_from_dot_data(diagram.GetGraphvizString(max_depth=max_depth))
    return graph.create_svg().decode()


def save_diagram_svg(diagram: "Diagram", path: PathLike, max_depth: int = 1) -> None:
    """Write ``diagram_svg(diagram)`` to path atomically."""
    write_text_atomic(path, diagram_svg(diagram, max_depth))
