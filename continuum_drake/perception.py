"""End-effector tracking in the camera frame (4.2.5).

``IdealCamera`` projects the true tip into the camera frame (with optional seeded noise and a
field of view outside which it reports no measurement, NaN). The camera pose used by the KMF
experiments is ``KMF_CAMERA``: it puts the dissertation's paths (given in the Kinect's frame) in
the hanging OctArm's workspace.
"""

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem, LeafSystem_, OutputPort
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, ScalarVector, numeric_value, sqrt

if TYPE_CHECKING:
    from continuum_drake.pcc.model import PccModel

# Camera frame C in the arm's base frame B: base x = camera x, base y = camera z + 0.85 m,
# base z (down, along the hanging arm) = 1.45 m - camera y. The 4.2.5 line
# (-0.2..0.2, 0.95, -0.85) then lies 0.50 m below the base, in the base x-z plane.
KMF_CAMERA = RigidTransform(
    RotationMatrix(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])),
    [0.0, 0.85, 1.45],
)
"""X_BC: pose of the camera in the arm's base frame."""


@TemplateSystem.define("IdealCamera_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def IdealCamera_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Tip position in the camera frame, from the plant's ``tip_position`` (base frame).

        .. pydrake_system::

            name: IdealCamera
            input_ports:
            - tip_position
            output_ports:
            - measured_position

        ``measured_position`` (3) [m] = X_CB p_tip (+ noise, standard deviation ``noise`` [m]),
        or NaN when the tip is farther than ``max_range`` [m] from the camera (out of view).
        Sampled every 1/rate s (seeded noise per sample).
        """

        def _construct(
            self, X_BC=KMF_CAMERA, noise=0.0, max_range=5.0, rate=30.0, seed=0, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(
                X_BC=X_BC, noise=noise, max_range=max_range, rate=rate, seed=seed
            )
            if noise < 0 or max_range <= 0 or rate <= 0:
                raise ValueError("need noise >= 0, max_range > 0 and rate > 0")
            self.X_CB = X_BC.inverse()
            self._R_CB, self._p_CB = self.X_CB.rotation().matrix(), self.X_CB.translation()
            self.noise, self.max_range, self.seed = float(noise), float(max_range), int(seed)
            self._tip = self.DeclareVectorInputPort("tip_position", 3)
            self.measured_state = self.DeclareDiscreteState(np.full(3, np.nan))
            """Discrete-state group: the last measured position [m] (``measured_position``)."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort("measured_position", self.measured_state)

        def measure(self, p_base: ScalarVector, sample: int = 0) -> np.ndarray:
            """The camera-frame position [m] of a base-frame point (any scalar type), with noise;
            NaN beyond ``max_range``."""
            p = self._R_CB @ np.asarray(p_base) + self._p_CB
            if sqrt(p @ p) > self.max_range:
                return np.full(3, np.nan)
            if self.noise > 0:
                p = p + np.random.default_rng([self.seed, sample]).normal(0.0, self.noise, 3)
            return p

        def _update(self, context, discrete_state):
            sample = int(round(numeric_value(context.get_time()) * 1e3))
            discrete_state.get_mutable_vector(self.measured_state).SetFromVector(
                self.measure(self._tip.Eval(context), sample)
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


IdealCamera = IdealCamera_[None]


# ---------------------------------------------------------------- rendered camera (4.2.5)
def kmf_sensor_pose(
    X_BC: RigidTransform = KMF_CAMERA, target_C: Sequence[float] = (0.0, 0.93, -0.85)
) -> RigidTransform:
    """X_BS of a Drake camera body S (z forward, x right, y down in the image) at the origin of
    the KMF camera frame C, looking at ``target_C`` (the middle of the 4.2.5 paths)."""
    target = np.asarray(target_C, dtype=float)
    z = target / np.linalg.norm(target)
    x = np.array([-1.0, 0.0, 0.0])  # C's x reversed: the camera faces the arm from +y_C
    x = x - (x @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_CS = RotationMatrix(np.column_stack([x, y, z]))
    return X_BC @ RigidTransform(R_CS, np.zeros(3))


class PccGeometry(LeafSystem):
    """Registers a PCC robot with a SceneGraph for rendering: one cylinder per segment and a
    coloured sphere marker on the tip (the hue-filtered marker of 4.2.5).

    .. pydrake_system::

        name: PccGeometry
        input_ports:
        - state
        output_ports:
        - geometry_pose

    ``state`` is the PccPlant's [q; qd]; connect ``geometry_pose`` to the SceneGraph's source
    pose port (``source_id``).
    """

    def __init__(self, model, scene_graph, marker_radius=0.025, marker_rgba=(1.0, 0.1, 0.1, 1.0)):
        from pydrake.common.value import AbstractValue
        from pydrake.geometry import (
            Cylinder,
            FramePoseVector,
            GeometryFrame,
            GeometryInstance,
            PerceptionProperties,
            RenderLabel,
            Rgba,
            Sphere,
        )

        super().__init__()
        self.model = model
        self.source_id = scene_graph.RegisterSource("pcc_robot")
        self._frames = []
        for b in range(
            model.num_bodies
        ):  # the segments (two halves each at the midpoint placement)
            frame = scene_graph.RegisterFrame(self.source_id, GeometryFrame(f"body{b}"))
            length = model.body_length[b]
            geometry = scene_graph.RegisterGeometry(
                self.source_id,
                frame,
                GeometryInstance(
                    RigidTransform([0.0, 0.0, -length / 2]),
                    Cylinder(model.body_radius[b], length),
                    f"body{b}",
                ),
            )
            self._assign(
                scene_graph,
                geometry,
                Rgba(0.35, 0.35, 0.4, 1.0),
                RenderLabel(10 + b),
                PerceptionProperties,
            )
            self._frames.append(frame)
        marker = scene_graph.RegisterGeometry(
            self.source_id,
            self._frames[-1],
            GeometryInstance(RigidTransform(), Sphere(marker_radius), "marker"),
        )  # centred on the tip
        self._assign(scene_graph, marker, Rgba(*marker_rgba), RenderLabel(1), PerceptionProperties)
        self.marker_radius = marker_radius
        self._state = self.DeclareVectorInputPort("state", 2 * model.nq)
        self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc
        )

    def _assign(self, scene_graph, geometry, rgba, label, properties_type):
        properties = properties_type()
        properties.AddProperty("phong", "diffuse", rgba)
        properties.AddProperty("label", "id", label)
        scene_graph.AssignRole(self.source_id, geometry, properties)

    def _calc(self, context, output):
        q = self._state.Eval(context)[: self.model.nq]
        poses = output.get_mutable_value()
        for frame, H in zip(self._frames, self.model.body_transforms(q)):
            poses.set_value(frame, RigidTransform(RotationMatrix(H[:3, :3]), H[:3, 3]))


class MarkerTracker(LeafSystem):
    """Hue filtering, centroid, depth lookup and back-projection of the tip marker (4.2.5).

    .. pydrake_system::

        name: MarkerTracker
        input_ports:
        - color_image
        - depth_image
        output_ports:
        - measured_position

    Pixels whose red channel exceeds ``red_min`` and whose green and blue stay below
    ``other_max`` are the marker; their centroid and median depth (plus the marker radius: the
    camera sees the front of the sphere) are back-projected through the pinhole intrinsics to
    the sensor frame S and expressed in the KMF camera frame C (``X_CS``), with optional seeded
    noise [m]. Fewer than ``min_pixels`` marker pixels (occluded, out of view): NaN. Updated
    every 1/rate s.
    """

    def __init__(
        self,
        camera_info,
        X_CS,
        marker_radius=0.025,
        rate=30.0,
        noise=0.0,
        seed=0,
        red_min=150,
        other_max=90,
        min_pixels=5,
    ):
        from pydrake.common.value import AbstractValue
        from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

        super().__init__()
        self.info, self.X_CS = camera_info, X_CS
        self.marker_radius, self.noise, self.seed = float(marker_radius), float(noise), int(seed)
        self.red_min, self.other_max, self.min_pixels = red_min, other_max, min_pixels
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U())
        )
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F())
        )
        self.measured_state = self.DeclareDiscreteState(np.full(3, np.nan))
        """Discrete-state group: the last measured position [m] (``measured_position``)."""
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
        self.DeclareStateOutputPort("measured_position", self.measured_state)

    def locate(self, rgba: np.ndarray, depth: np.ndarray, sample: int = 0) -> np.ndarray:
        """Marker position in C from an (H, W, 4) RGBA and an (H, W) depth image [m], or NaN."""
        mask = (
            (rgba[:, :, 0] > self.red_min)
            & (rgba[:, :, 1] < self.other_max)
            & (rgba[:, :, 2] < self.other_max)
        )
        rows, cols = np.nonzero(mask)
        if rows.size < self.min_pixels:
            return np.full(3, np.nan)
        d = depth[rows, cols]
        d = d[np.isfinite(d)]
        if d.size == 0:
            return np.full(3, np.nan)
        z = float(np.median(d)) + self.marker_radius
        info = self.info
        p_S = np.array(
            [
                (cols.mean() - info.center_x()) * z / info.focal_x(),
                (rows.mean() - info.center_y()) * z / info.focal_y(),
                z,
            ]
        )
        p_C = self.X_CS.multiply(p_S)
        if self.noise > 0:
            p_C = p_C + np.random.default_rng([self.seed, sample]).normal(0.0, self.noise, 3)
        return p_C

    def _update(self, context, discrete_state):
        rgba = np.array(self._color.Eval(context).data, copy=False)
        depth = np.array(self._depth.Eval(context).data, copy=False)[:, :, 0]
        sample = int(round(context.get_time() * 1e3))
        discrete_state.get_mutable_vector(self.measured_state).SetFromVector(
            self.locate(rgba, depth, sample)
        )


def add_rendered_camera(
    builder: DiagramBuilder,
    model: "PccModel",
    plant_state_port: OutputPort,
    X_BS: Optional[RigidTransform] = None,
    width: int = 320,
    height: int = 240,
    fov_y: float = np.pi / 4,
    rate: float = 10.0,
    noise: float = 0.0,
    seed: int = 0,
) -> MarkerTracker:
    """SceneGraph + RenderEngineVtk + PccGeometry + RgbdSensor + MarkerTracker in ``builder``.

    Frames are rendered at ``rate`` [Hz] (10 Hz by default: KMF reads the tip once per 1 s
    primitive; the Kinect's 30 Hz would only cost rendering time).

    Returns the tracker (its ``measured_position`` is the tip in the KMF camera frame C).
    """
    from pydrake.geometry import (
        ClippingRange,
        DepthRange,
        DepthRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
        SceneGraph,
    )
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    X_BS = kmf_sensor_pose() if X_BS is None else X_BS
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    geometry = builder.AddNamedSystem("arm_geometry", PccGeometry(model, scene_graph))
    builder.Connect(plant_state_port, geometry.GetInputPort("state"))
    builder.Connect(
        geometry.GetOutputPort("geometry_pose"),
        scene_graph.get_source_pose_port(geometry.source_id),
    )
    info = CameraInfo(width, height, fov_y)
    core = RenderCameraCore("vtk", info, ClippingRange(0.05, 5.0), RigidTransform())
    sensor = builder.AddNamedSystem(
        "rgbd_sensor",
        RgbdSensor(
            scene_graph.world_frame_id(), X_BS, DepthRenderCamera(core, DepthRange(0.06, 4.9))
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    tracker = builder.AddNamedSystem(
        "marker_tracker",
        MarkerTracker(info, KMF_CAMERA.inverse() @ X_BS, geometry.marker_radius, rate, noise, seed),
    )
    builder.Connect(sensor.color_image_output_port(), tracker.GetInputPort("color_image"))
    builder.Connect(sensor.depth_image_32F_output_port(), tracker.GetInputPort("depth_image"))
    return tracker
