"""The KMF loop on the pneumatic OctArm (4.2.5): ``KmfConfig`` and ``MakeKmfDiagram``.

The plant is the extensible 3-section OctArm hanging (gravity along +z of its base), as a
discrete ``PccPlant``; muscle pressures come from the ``PrimitiveIntegrator`` through pressure
regulators (first-order lag) and the [0, p_max] limits; the tip is tracked by a rendered camera
(``perception.add_rendered_camera``: RgbdSensor, RenderEngineVtk, a red marker on the tip found
by hue filtering) or an ``IdealCamera``; the camera frame ``KMF_CAMERA`` puts the paths, given in
the camera frame, into the arm's workspace.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    AffineSystem,
    ConstantVectorSource,
    FirstOrderLowPassFilter,
)

from continuum_drake.kmf.controller import (
    MAPPINGS,
    IntegratorParams,
    KmfController,
    KmfParams,
    PrimitiveIntegrator,
    mapping_matrix,
)
from continuum_drake.params import HANGING, OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.perception import KMF_CAMERA, IdealCamera, add_rendered_camera
from continuum_drake.robot import RobotConfig
from continuum_drake.sensing import SENSING, AddEstimatedSensing, EstimationConfig
from continuum_drake.slave import MuscleParams, make_muscle_actuation, make_pressure_saturation
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_instance,
    require_nonnegative,
    require_time,
    require_vector,
)

REGULATOR_TIME_CONSTANT = 0.1
"""First-order lag of the pressure regulators [s] (chosen)."""

CAMERAS = ("rendered", "ideal")


def kmf_model(robot: Optional[RobotConfig] = None) -> PccModel:
    """The hanging, extensible robot of ``robot`` (default ``RobotConfig()``: the 3-section
    OctArm with 2 segments per section)."""
    return (RobotConfig() if robot is None else robot).model(gravity=HANGING, extensible=True)


def primitive_scale(mapping: str, sections: tuple = OCTARM) -> np.ndarray:
    """Per-component primitive size: 1 for extension, 1/d (mean muscle radius) for bending."""
    M = mapping_matrix(mapping, len(sections))
    d = np.mean([s.d for s in sections])
    kind = np.tile([1.0 / d, 1.0 / d, 1.0], len(sections))
    return np.array([kind[np.flatnonzero(M[:, j])[0]] for j in range(M.shape[1])])


@dataclass
class KmfConfig:
    """One KMF run: the mapping, the goals and the loop's parts."""

    mapping: str = "3dof"
    """One of ``kmf.MAPPINGS``."""
    goals: list[list[float]] = field(default_factory=list)
    """The path: goals (G x 3) [m] in the camera frame, in order."""
    params: KmfParams = field(default_factory=KmfParams)
    leak: float = 0.0
    """Pressure lost by the distal section's muscle 1 [Pa] (4.3.1)."""
    time_step: float = 0.002
    """Update period of the discrete PccPlant [s]."""
    camera: str = "rendered"
    """"rendered" (RgbdSensor + RenderEngineVtk + marker tracking) or "ideal" (true tip)."""
    camera_noise: float = 0.0
    """Standard deviation of the measured tip position [m]."""
    duration: float = 300.0
    """Longest run [s]; a run ends earlier when every goal is reached."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot KMF drives, hanging: its preset, sections (at least 2 for "4dof"), segments per
    section and joint placement; ``MakeKmfDiagram`` builds its ``PccModel`` once."""
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    """Drake's integrator settings (the loop is discrete: they matter only for extensions)."""
    sensing: str = "ground_truth"
    """What KMF reads as the tip (``sensing.SENSING``): ``ground_truth`` the ``camera``'s
    measurement, ``estimated`` the state estimator's tip (from the encoders, pressures and IMUs
    of ``estimation``; no camera is simulated, and ``camera``, ``camera_noise`` are unused)."""
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    """The sensors and estimators ``sensing: estimated`` runs."""

    def __post_init__(self):
        require_fields(self)  # types: goals' entries numbers, params a KmfParams, ...
        require_choice("mapping", self.mapping, MAPPINGS)
        for i, goal in enumerate(self.goals):
            require_vector(f"goals[{i}]", goal, 3, accepted="(x, y, z) finite numbers [m]")
        require_nonnegative("leak", self.leak)
        require_time("time_step", self.time_step)
        require_choice("camera", self.camera, CAMERAS)
        require_nonnegative("camera_noise", self.camera_noise)
        require_time("duration", self.duration)
        require_instance("params", self.params, KmfParams)
        require_instance("simulator_config", self.simulator_config, SimulatorConfig)
        require_instance("robot", self.robot, RobotConfig)
        self.robot.require_extensible("robot")
        require_choice("sensing", self.sensing, SENSING)
        require_instance("estimation", self.estimation, EstimationConfig)
        mapping_matrix(
            self.mapping, len(self.robot.sections())
        )  # the mapping fits the robot's sections


def MakeKmfDiagram(config: KmfConfig) -> Diagram:
    """The KMF loop of ``config`` as a Diagram named "kmf_loop". Subsystems "octarm",
    "primitive_integrator", "regulators", "pressure_saturation", "muscles", "camera" (or the
    rendered camera's parts; with ``sensing: estimated`` the sensors and estimators of
    ``sensing.AddEstimatedSensing`` instead), "kmf" (the ``KmfController``). Exported output ports:
    ``tip_position`` (3, what KMF reads: the camera's measurement, or with ``sensing:
    estimated`` the state estimator's tip; camera frame [m]), ``true_tip_position`` (3, the
    plant's, camera frame [m]), ``goal_index`` (1), ``primitive`` (n [Pa/s]), ``pressures`` (3N,
    saturated [Pa]), ``state`` (the plant's [q, qd]) and with ``sensing: estimated``
    ``estimated_state``. The robot's
    model is ``config.robot``'s, built here once
    (``diagram.GetSubsystemByName("octarm").model``)."""
    if not len(config.goals):
        raise ValueError("KmfConfig.goals is empty: give the path to track")
    model = kmf_model(config.robot)
    sections, muscles = model.sections, MuscleParams()
    n = 3 * model.num_sections
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=config.time_step))
    integrator = builder.AddNamedSystem(
        "primitive_integrator",
        PrimitiveIntegrator(
            sections, config.mapping, IntegratorParams(p_max=muscles.p_max, p_start=muscles.p_rest)
        ),
    )
    regulators = builder.AddNamedSystem(
        "regulators", FirstOrderLowPassFilter(REGULATOR_TIME_CONSTANT, n)
    )
    saturation = builder.AddNamedSystem(
        "pressure_saturation", make_pressure_saturation(model, muscles)
    )
    actuation = builder.AddNamedSystem("muscles", make_muscle_actuation(model, muscles))
    camera_frame = _camera_frame(builder, "true_tip_in_camera")
    builder.Connect(plant.GetOutputPort("tip_position"), camera_frame.get_input_port(0))
    if config.sensing == "estimated":
        sensing = AddEstimatedSensing(
            builder,
            plant,
            model,
            config.estimation,
            saturation.get_output_port(0),
            make_muscle_actuation(model, muscles),
        )
        estimated_tip = _camera_frame(builder, "estimated_tip_in_camera")
        builder.Connect(
            sensing.state_estimator.GetOutputPort("tip_position"), estimated_tip.get_input_port(0)
        )
        measured = estimated_tip.get_output_port(0)
        builder.ExportOutput(sensing.ports["state"], "estimated_state")
    elif config.camera == "ideal":
        camera = builder.AddNamedSystem(
            "camera", IdealCamera(KMF_CAMERA, noise=config.camera_noise, seed=config.params.seed)
        )
        builder.Connect(plant.GetOutputPort("tip_position"), camera.GetInputPort("tip_position"))
        measured = camera.GetOutputPort("measured_position")
    else:
        camera = add_rendered_camera(
            builder,
            model,
            plant.GetOutputPort("state"),
            noise=config.camera_noise,
            seed=config.params.seed,
        )
        measured = camera.GetOutputPort("measured_position")
    controller = builder.AddNamedSystem(
        "kmf",
        KmfController(
            mapping_matrix(config.mapping, len(sections)).shape[1],
            np.asarray(config.goals, dtype=float),
            config.params,
            scale=primitive_scale(config.mapping, sections),
        ),
    )
    builder.Connect(controller.GetOutputPort("primitive"), integrator.GetInputPort("primitive"))
    builder.Connect(integrator.GetOutputPort("pressures"), regulators.get_input_port(0))
    if config.leak:
        loss = np.zeros(n)
        loss[n - 3] = -config.leak  # muscle 1 of the distal section (4.3.1)
        leak = builder.AddNamedSystem("leak", ConstantVectorSource(loss))
        add = builder.AddNamedSystem("leaky_muscle", Adder(2, n))
        builder.Connect(regulators.get_output_port(0), add.get_input_port(0))
        builder.Connect(leak.get_output_port(0), add.get_input_port(1))
        builder.Connect(add.get_output_port(0), saturation.get_input_port(0))
    else:
        builder.Connect(regulators.get_output_port(0), saturation.get_input_port(0))
    builder.Connect(saturation.get_output_port(0), actuation.get_input_port(0))
    builder.Connect(actuation.get_output_port(0), plant.GetInputPort("tau"))
    builder.Connect(measured, controller.GetInputPort("tip_position"))
    builder.ExportOutput(measured, "tip_position")
    builder.ExportOutput(camera_frame.get_output_port(0), "true_tip_position")
    builder.ExportOutput(controller.GetOutputPort("goal_index"), "goal_index")
    builder.ExportOutput(controller.GetOutputPort("primitive"), "primitive")
    builder.ExportOutput(saturation.get_output_port(0), "pressures")
    builder.ExportOutput(plant.GetOutputPort("state"), "state")
    diagram = builder.Build()
    diagram.set_name("kmf_loop")
    return diagram


def _camera_frame(builder: DiagramBuilder, name: str) -> AffineSystem:
    """An ``AffineSystem`` (Drake's, no state) from a base-frame point to ``KMF_CAMERA``'s
    frame [m]: p_C = R_CB p_B + p_CB."""
    X_CB = KMF_CAMERA.inverse()
    R, p = X_CB.rotation().matrix(), X_CB.translation()
    empty = np.zeros((0, 0))
    return builder.AddNamedSystem(
        name, AffineSystem(empty, np.zeros((0, 3)), np.zeros(0), np.zeros((3, 0)), R, p)
    )


def set_regulators_at_rest(diagram: Diagram, context: Context) -> None:
    """Start the pressure regulators of a ``MakeKmfDiagram`` (in ``diagram``'s ``context``) at
    the muscles' rest pressure, as the integrator's initial output."""
    regulators = diagram.GetSubsystemByName("regulators")
    regulators.set_initial_output_value(
        regulators.GetMyMutableContextFromRoot(context),
        np.full(regulators.get_input_port(0).size(), MuscleParams().p_rest),
    )
