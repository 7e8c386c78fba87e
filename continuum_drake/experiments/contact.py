"""Contact along the whole body, demonstrated (docs/contact.md): the Tendril pressed into a wall
and curled round a cylinder by constant base-side torques, with ``contact.BodyContact`` on its
external forces; ``ContactDemo`` holds the settings of ``diagrams/contact.py``."""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.contact import (
    AddBodyContact,
    BodyContact,
    ContactParams,
    ContactScene,
    ObstacleConfig,
    surface_scene,
)
from continuum_drake.contact.grasp import (
    GraspController,
    GraspParams,
    curl_circle,
    grip_pressures,
)
from continuum_drake.contact.grasp_object import GraspObject
from continuum_drake.contact.mujoco_twin import to_mjcf_with_contact
from continuum_drake.contact.statics import static_contact_equilibrium
from continuum_drake.control.actuator_inputs import MuscleInputs
from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.experiments.proximal_contact import ProximalContactStudy
from continuum_drake.params import NO_GRAVITY
from continuum_drake.pcc import PccPlant
from continuum_drake.pcc.model import PccModel
from continuum_drake.robot import RobotConfig
from continuum_drake.simulation import run_diagram
from continuum_drake.slave import make_muscle_actuation, section_force_map
from continuum_drake.teleop import TeleopConfig
from continuum_drake.teleop.octarm_slave import slave_model
from continuum_drake.tendons import TendrilConfig
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_instance,
    require_positive,
)

DEMO_SCENES = ("wall", "wrap")
"""``contact_demo``'s scenes."""

CONTACT_STUDIES = ("wrap_vs_mujoco", "grasp", "proximal_contact")
"""``ContactDemo.studies``' choices."""


def demo_scene(name: str) -> ContactScene:
    """The Tendril's demonstration scenes: "wall", a box face 0.1 m beside the straight robot
    (x = 0.1 m); "wrap", a cylinder of 8 cm radius along y whose surface passes 1 cm beside the
    straight robot's middle section (its axis at x = 0.098 m, z = 0.75 m)."""
    require_choice("scene", name, DEMO_SCENES)
    if name == "wall":
        return ContactScene(
            [ObstacleConfig("wall", "box", [0.1, 0.4, 1.4], position=[0.15, 0.0, 0.7])]
        )
    cylinder = ObstacleConfig(
        "cylinder",
        "cylinder",
        [0.08, 0.3],
        position=[0.098, 0.0, 0.75],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.5,
    )
    return ContactScene([cylinder])


@dataclass
class GraspStudy:
    """Settings of ``run_grasp``: the OctArm (3 x 4, on its table) grasping a cylinder whose
    axis is vertical, released from its support once the grasp has closed, then pulled down
    ever harder until it slips."""

    grasp: GraspParams = field(default_factory=GraspParams)
    mass: float = 0.05
    """The object's mass [kg]."""
    friction: float = 0.8
    """Coulomb friction between the arm and the object [-]."""
    friction_velocity: float = 0.005
    """The friction's regularisation [m/s] (``ContactParams.friction_velocity``)."""
    squeeze: float = 0.01
    """The object's radius beyond the gripping distal section's free curl (the circle inside
    its surface at the grip pressures) [m]: how far the object keeps the arm from its curl."""
    release_time: float = 3.0
    """The support is taken away then [s] (after the grasp's ``close_time``)."""
    pull_start: float = 4.0
    """The pull starts then [s]."""
    pull_rate: float = 0.2
    """Its growth [N/s], downwards (along the weight)."""
    duration: float = 20.0
    """Simulated time [s]: the run stops at the slip, or then."""
    time_step: float = 0.0005
    """The plant's and the object's step [s]: the contact's friction is explicit in the plant's
    step, and its slope (mu f_n / v_s at rest) needs a short one."""

    def __post_init__(self) -> None:
        require_fields(self)
        for name in (
            "mass",
            "friction",
            "friction_velocity",
            "squeeze",
            "pull_rate",
            "duration",
            "time_step",
        ):
            require_positive(name, getattr(self, name))
        if not (
            self.grasp.close_time <= self.release_time < self.pull_start - 1e-3
            and self.pull_start < self.duration
        ):
            raise ValueError(
                "the phases must be in order: grasp.close_time <= release_time < pull_start "
                f"- 1 ms, pull_start < duration; got {self.grasp.close_time}, "
                f"{self.release_time}, {self.pull_start}, {self.duration}"
            )

    @classmethod
    def quick_study(cls) -> "GraspStudy":
        """A pull that grows 0.5 N/s: the slip within a second of it."""
        return cls(pull_rate=0.5, duration=8.0)


@dataclass
class ContactDemo:
    """Settings of ``diagrams/contact.py``."""

    scenes: list[str] = field(default_factory=lambda: list(DEMO_SCENES))
    """``DEMO_SCENES`` to run."""
    torque: float = 0.04
    """The torque about y on every joint of the pressing sections [N m] (towards +x)."""
    duration: float = 10.0
    """Simulated time [s]."""
    time_step: float = 0.002
    """The plant's step [s]."""
    studies: list[str] = field(default_factory=lambda: list(CONTACT_STUDIES))
    """``CONTACT_STUDIES`` to run beside the scenes: "wrap_vs_mujoco" (the OctArm's static wrap
    against MuJoCo), "grasp" (``run_grasp`` of ``grasp``), "proximal_contact" (2.4's unfelt
    proximal contact, ``experiments.proximal_contact`` of ``proximal``)."""
    grasp: GraspStudy = field(default_factory=GraspStudy)
    proximal: ProximalContactStudy = field(default_factory=ProximalContactStudy)
    quick: bool = False

    def __post_init__(self) -> None:
        require_fields(self)
        for name in self.studies:
            require_choice("studies", name, CONTACT_STUDIES)
        require_instance("grasp", self.grasp, GraspStudy)
        require_instance("proximal", self.proximal, ProximalContactStudy)
        if not self.scenes:
            raise ValueError(f"scenes must name at least one of {DEMO_SCENES}")
        for name in self.scenes:
            require_choice("scenes", name, DEMO_SCENES)
        for name in ("torque", "duration", "time_step"):
            require_positive(name, getattr(self, name))

    @classmethod
    def quick_demo(cls) -> "ContactDemo":
        """Both scenes for 2 s, the wrap, and the grasp's and proximal contact's quick studies."""
        return cls(
            duration=2.0,
            grasp=GraspStudy.quick_study(),
            proximal=ProximalContactStudy.quick_study(),
            quick=True,
        )


def contact_demo(scene_name: str, demo: ContactDemo = ContactDemo()) -> dict[str, Any]:
    """The Tendril (no gravity) with ``BodyContact`` in ``demo_scene(scene_name)``, every v
    joint of the sections that press ("wall": the proximal; "wrap": the two distal) pushed by
    ``demo.torque`` [N m] towards +x, from straight and still, for ``demo.duration`` [s].
    Returns {"times" [s], "backbone" (S + 1, 3) [m] at the end, "contacts" (the final
    ``contact.Contact`` list), "total_force" (T) [N], "contact_count" (T), "max_force_N",
    "final_speed" (the largest joint rate at the end) and "static_residual" (the largest entry
    of the final static balance of springs, torques and contact [N m]), "real_time_factor"}."""
    config = TendrilConfig()
    model = config.model()
    scene = demo_scene(scene_name)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("tendril", PccPlant(model, time_step=demo.time_step))
    contact = AddBodyContact(builder, plant, scene)
    pressing = [0] if scene_name == "wall" else list(range(1, model.num_sections))
    torque = v_torques(model, pressing, demo.torque)
    source = builder.AddNamedSystem("torque", ConstantVectorSource(torque))
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    AddRunRecorder(
        builder,
        f"contact_{scene_name}",
        model,
        plant.GetOutputPort("state"),
        {
            "contact_points": contact.GetOutputPort("contact_points"),
            "contact_forces": contact.GetOutputPort("contact_forces"),
        },
    )
    logs = {
        name: LogVectorOutput(contact.GetOutputPort(name), builder, 0.01)
        for name in ("contact_force", "contact_count")
    }
    run = run_diagram(builder.Build(), demo.duration)
    root = run.simulator.get_context()
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(root))
    c = contact.GetMyContextFromRoot(root)
    contacts = contact.contacts(c)
    tau_contact = contact.GetOutputPort("generalized_force").Eval(c)
    q = x[: model.nq]
    data = {name: log.FindLog(root).data()[0] for name, log in logs.items()}
    return {
        "times": logs["contact_force"].FindLog(root).sample_times(),
        "backbone": model.backbone_points(q),
        "radius": float(model.segment_radius[0]),
        "scene": scene,
        "contacts": contacts,
        "total_force": data["contact_force"],
        "contact_count": data["contact_count"],
        "max_force_N": float(max((np.linalg.norm(k.force) for k in contacts), default=0.0)),
        "final_speed": float(np.abs(x[model.nq :]).max()),
        "static_residual": float(np.abs(model.static_residual(q, torque + tau_contact)).max()),
        "real_time_factor": run.real_time_factor,
    }


def v_torques(model: PccModel, sections: Sequence[int], torque: float) -> np.ndarray:
    """The generalized force (nq) of ``torque`` [N m] on every v joint of ``sections``
    (``slave.section_force_map``)."""
    moments = np.zeros((model.num_sections, 3))
    moments[list(sections), 1] = torque
    return section_force_map(model) @ moments.ravel()


def octarm_wrap_model() -> PccModel:
    """The OctArm of ``wrap_equilibrium_vs_mujoco``: 3 sections x 4 segments, inextensible
    (MuJoCo's twin then has the PCC's coordinates), no gravity."""
    return RobotConfig(segments_per_section=4).model(list(NO_GRAVITY), extensible=False)


def wrap_equilibrium_vs_mujoco(
    torque: float = 2.0,
    radius: float = 0.03,
    height: float = 0.30,
    stiffness: float = 2.0e5,
    settle: float = 60.0,
) -> dict[str, Any]:
    """The OctArm (``octarm_wrap_model``) wrapped round a frictionless horizontal cylinder of
    ``radius`` [m] (along y, its surface 1 cm beside the straight distal section, its axis at
    z = ``height`` [m]) by ``torque`` [N m] on every v joint of the middle and distal sections,
    at rest: ``static_contact_equilibrium`` with ``BodyContact`` (``stiffness`` [N/m]) against
    MuJoCo's twin (``to_mjcf_with_contact``, stiff contacts, implicit integration at 1 ms with 5x
    joint damping) run from straight until its joints are still (|qd| < 1e-6 rad/s) or
    ``settle`` [s]. Returns {"q_drake", "q_mujoco" (nq) [rad], "error_rad" (the largest
    difference), "residual" [N m], "contacts_drake", "contacts_mujoco" (the touching link
    names), "forces_drake" [N], "mujoco_speed" [rad/s] at the end, "backbone_drake",
    "backbone_mujoco" (S + 1, 3) [m], "scene"}."""
    import mujoco

    for name, value in (("torque", torque), ("radius", radius), ("stiffness", stiffness)):
        require_positive(name, value)
    require_positive("settle", settle)
    model = octarm_wrap_model()
    cylinder = ObstacleConfig(
        "cylinder",
        "cylinder",
        [radius, 0.4],
        position=[radius + float(model.segment_radius[-1]) + 0.01, 0.0, height],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.0,
    )
    scene = ContactScene([cylinder], ContactParams(stiffness=stiffness, self_contact=False))
    contact = BodyContact(model, scene)
    tau = v_torques(model, range(1, model.num_sections), torque)
    q_drake, residual = static_contact_equilibrium(contact, tau)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(context, np.concatenate([q_drake, 0 * q_drake]))
    ours = contact.contacts(context)

    mj = mujoco.MjModel.from_xml_string(to_mjcf_with_contact(model, scene, damping_scale=5.0))
    mj.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    mj.opt.timestep = 1e-3
    data = mujoco.MjData(mj)
    data.qfrc_applied[:] = tau
    for _ in range(int(settle / mj.opt.timestep)):
        mujoco.mj_step(mj, data)
        if data.time > 1.0 and np.abs(data.qvel).max() < 1e-6:
            break
    q_mujoco = data.qpos.copy()
    theirs = sorted(
        {
            mj.geom(data.contact[k].geom1).name.removeprefix("capsule_")
            for k in range(data.ncon)
            if data.contact[k].dist < 0
        }
    )
    return {
        "q_drake": q_drake,
        "q_mujoco": q_mujoco,
        "error_rad": float(np.abs(q_drake - q_mujoco).max()),
        "residual": residual,
        "contacts_drake": sorted(c.body for c in ours),
        "contacts_mujoco": theirs,
        "forces_drake": [float(np.linalg.norm(c.force)) for c in ours],
        "mujoco_speed": float(np.abs(data.qvel).max()),
        "backbone_drake": model.backbone_points(q_drake),
        "backbone_mujoco": model.backbone_points(q_mujoco),
        "scene": scene,
        "model": model,
    }


GRAVITY_DOWN = np.array([0.0, -9.81, 0.0])
"""The grasp's gravity in the base frame [m/s^2]: the arm lies on its table (its bending plane
x-z horizontal), the object's axis (y) vertical."""


def grasp_setup(study: GraspStudy = GraspStudy()) -> tuple[PccModel, ContactScene, np.ndarray]:
    """The grasp's OctArm (3 x 4, extensible, no gravity on the arm), its scene (a movable
    cylinder along y, centred on the free curl of the most distal gripping section at the grip
    pressures, of the curl's inner radius plus ``study.squeeze``) and the grip pressures [Pa].
    ValueError when the object would overlap the straight arm at the start."""
    model = RobotConfig(segments_per_section=4).model(list(NO_GRAVITY), extensible=True)
    pressures = grip_pressures(model, study.grasp)
    free = model.rest_q + MuscleInputs(model).force(None, pressures) / model.stiffness
    centre, radius = curl_circle(model, free, max(study.grasp.sections))
    radius = radius - float(model.segment_radius[-1]) + study.squeeze
    cylinder = ObstacleConfig(
        "object",
        "cylinder",
        [radius, 0.3],
        position=centre.tolist(),
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=study.friction,
        movable=True,
    )
    params = ContactParams(friction_velocity=study.friction_velocity, self_contact=False)
    scene = ContactScene([cylinder], params)
    check = BodyContact(model, ContactScene([replace(cylinder, movable=False)], params))
    context = check.CreateDefaultContext()
    check.GetInputPort("state").FixValue(context, np.concatenate([model.rest_q, 0 * model.rest_q]))
    if check.contacts(context):
        raise ValueError(
            f"squeeze: a {study.squeeze} m squeeze makes the object overlap the straight arm; "
            "give a smaller one"
        )
    return model, scene, pressures


def run_grasp(study: GraspStudy = GraspStudy()) -> dict[str, Any]:
    """The whole-arm grasp and its slip: ``GraspController`` -> muscles -> ``PccPlant`` (step
    ``study.time_step``) with ``BodyContact`` against the ``GraspObject`` of ``grasp_setup``
    (sliding along its vertical axis). A support carries the object's weight until
    ``release_time``; from ``pull_start`` a pull grows at ``pull_rate`` [N/s]. It slips when its
    speed first exceeds 10 ``friction_velocity`` (regularised friction creeps below the limit:
    at 10 v_s the friction is within 0.5 % of mu f_n). Returns {"times" [s], "displacement"
    [m], "speed" [m/s], "pull" [N] (the pull beyond the weight), "normal_force" [N] (the sum of
    the normal forces), "contact_count", "slip_time" [s] (None: held), "holding_force_N" (the
    weight plus the pull at the slip), "normal_force_held" [N] (at the pull's start),
    "closed_form_N" (mu times the frictionless static wrap's normal force,
    ``closed_form_normal_force``),
    "static_normal_force" [N], "weight_N", "radius" [m], "held_against_gravity" (it came to
    rest, under ``friction_velocity``, in the 0.2 s before the pull), "hold_displacement" [m]
    (its largest displacement between release and pull: the arm's compliance and creep),
    "backbone" (S + 1, 3) at the pull's start, "radii" (S) [m], "release_time", "scene",
    "real_time_factor"}."""
    model, scene, pressures = grasp_setup(study)
    h = study.time_step
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=h))
    controller = builder.AddNamedSystem("grasp", GraspController(model, study.grasp))
    muscles = builder.AddNamedSystem("muscles", make_muscle_actuation(model))
    builder.Connect(controller.GetOutputPort("pressures"), muscles.get_input_port())
    builder.Connect(muscles.get_output_port(), plant.GetInputPort("tau"))
    contact = AddBodyContact(builder, plant, scene)
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    axis = np.array([0.0, 1.0, 0.0])
    body = builder.AddNamedSystem(
        "object", GraspObject(axis, study.mass, GRAVITY_DOWN, time_step=h)
    )
    builder.Connect(contact.GetOutputPort("obstacle_forces"), body.GetInputPort("contact_force"))
    builder.Connect(
        contact.GetOutputPort("obstacle_friction_slope"), body.GetInputPort("friction_slope")
    )
    builder.Connect(body.GetOutputPort("obstacle_state"), contact.GetInputPort("obstacle_state"))
    weight = study.mass * 9.81
    pull = PiecewisePolynomial.FirstOrderHold(
        [0.0, study.release_time, study.release_time + 1e-3, study.pull_start, study.duration],
        np.array(
            [[weight, weight, 0.0, 0.0, -study.pull_rate * (study.duration - study.pull_start)]]
        ),
    )
    source = builder.AddNamedSystem("pull", TrajectorySource(pull))
    builder.Connect(source.get_output_port(), body.GetInputPort("pull"))
    period = 0.01
    logs = {
        "axial": LogVectorOutput(body.GetOutputPort("axial_state"), builder, period),
        "normal": LogVectorOutput(contact.GetOutputPort("contact_force"), builder, period),
        "count": LogVectorOutput(contact.GetOutputPort("contact_count"), builder, period),
        "state": LogVectorOutput(plant.GetOutputPort("state"), builder, period),
    }
    slip_speed = 10 * study.friction_velocity
    axial = body.GetOutputPort("axial_state")

    def slipping(simulator: Simulator) -> bool:
        context = simulator.get_context()
        speed = axial.Eval(body.GetMyContextFromRoot(context))[1]
        return context.get_time() > study.pull_start and abs(speed) > slip_speed

    run = run_diagram(builder.Build(), study.duration, interval=0.05, stop=slipping)
    context = run.simulator.get_context()
    data = {name: log.FindLog(context) for name, log in logs.items()}
    times = data["axial"].sample_times()
    displacement, speed = data["axial"].data()
    normal = data["normal"].data()[0]
    pulls = np.array([-min(0.0, pull.value(x)[0, 0]) for x in times])
    moving = np.flatnonzero((times > study.pull_start) & (np.abs(speed) > slip_speed))
    slip_time = float(times[moving[0]]) if moving.size else None
    at_pull = int(np.searchsorted(times, study.pull_start))
    hold = (times >= study.release_time) & (times <= study.pull_start)
    settled = (times >= study.pull_start - 0.2) & (times <= study.pull_start)
    static_normal = closed_form_normal_force(model, scene, pressures)
    q_pull = data["state"].data()[: model.nq, at_pull]
    return {
        "times": times,
        "displacement": displacement,
        "speed": speed,
        "pull": pulls,
        "normal_force": normal,
        "contact_count": data["count"].data()[0],
        "slip_time": slip_time,
        "holding_force_N": None if slip_time is None else weight + float(pulls[moving[0]]),
        "normal_force_held": float(normal[at_pull]),
        "closed_form_N": study.friction * static_normal,
        "static_normal_force": static_normal,
        "weight_N": weight,
        "radius": float(scene.obstacles[0].size[0]),
        "held_against_gravity": bool(np.abs(speed[settled]).max() < study.friction_velocity),
        "hold_displacement": float(np.abs(displacement[hold]).max()),
        "backbone": model.backbone_points(q_pull),
        "radii": model.segment_radius.tolist(),
        "release_time": study.release_time,
        "scene": scene,
        "real_time_factor": run.real_time_factor,
    }


def closed_form_normal_force(model: PccModel, scene: ContactScene, pressures: np.ndarray) -> float:
    """The normal force [N] of the static wrap's Coulomb bound (docs/contact.md): the sum of the
    normal forces of ``static_contact_equilibrium`` of the muscles' force at ``pressures``
    against the scene made fixed and frictionless (at rest, before any pull, friction does no
    work). An axial pull then slips at mu times it (a belt of tension T over an angle theta
    presses with T theta in all: mu T theta)."""
    fixed = ContactScene(
        [replace(o, movable=False, friction=0.0) for o in scene.obstacles], scene.params
    )
    contact = BodyContact(model, fixed)
    q, _ = static_contact_equilibrium(contact, MuscleInputs(model).force(None, pressures))
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
    return float(contact.GetOutputPort("contact_force").Eval(context)[0])


def rod_against_wall_vs_pyelastica(
    moment: float = 0.5, gap: float = 0.06, segments: int = 10, elements: int = 40
) -> dict[str, Any]:
    """The soft rod of the rod studies (``rod_validation.SOFT_ROD``: 1 m, 4 cm across, 16 MPa)
    bent by an end moment [N m] onto a frictionless wall ``gap`` [m] beyond its straight
    surface, at rest: its ``segments``-segment PCC model (``Rod.model``, base placement; an end
    moment is ``moment`` on every v joint) with ``BodyContact`` (``static_contact_equilibrium``)
    against PyElastica's Cosserat rod of ``elements`` elements with ``RodPlaneContact``
    (``pyelastica_rod_against_wall``). PyElastica touches with its element centres, ours with the
    capsules' surfaces (the tip's rounded end). Returns {"tip_drake", "tip_pyelastica" (3) [m],
    "deflection_error" (the tips' x difference over PyElastica's deflection), "contacts_drake"
    (the touching links), "contact_elements_pyelastica" (the touching element indices),
    "force_drake" [N], "residual" [N m], "speed_pyelastica" [m/s]}."""
    from continuum_drake.experiments.rod_validation import SOFT_ROD, pyelastica_rod_against_wall

    require_positive("moment", moment)
    require_positive("gap", gap)
    rod = SOFT_ROD
    wall = rod.radius + gap
    model = rod.model(segments, "base")
    box = ObstacleConfig(
        "wall", "box", [0.2, 0.5, 1.5], position=[wall + 0.1, 0.0, 0.6], friction=0.0
    )
    contact = BodyContact(
        model, ContactScene([box], ContactParams(stiffness=1.0e4, self_contact=False))
    )
    tau = np.zeros(model.nq)
    tau[model.v_index] = moment
    q, residual = static_contact_equilibrium(contact, tau)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
    ours = contact.contacts(context)
    theirs = pyelastica_rod_against_wall(rod, elements, moment, wall)
    tip = model.tip_position(q)
    touching = np.flatnonzero(theirs["centres"][0] + rod.radius > wall - 1e-4)
    return {
        "tip_drake": tip,
        "tip_pyelastica": theirs["tip"],
        "deflection_error": float(abs(tip[0] - theirs["tip"][0]) / theirs["tip"][0]),
        "contacts_drake": [c.body for c in ours],
        "contact_elements_pyelastica": touching.tolist(),
        "force_drake": float(sum(np.linalg.norm(c.force) for c in ours)),
        "residual": residual,
        "speed_pyelastica": theirs["speed"],
    }


def plane_as_box(config: TeleopConfig) -> TeleopConfig:
    """``config`` with its plane (``surface``, e.g. experiment 3's) given instead as a Drake box
    touched by the whole body (``body_contact``, ``contact.surface_scene``): the box's face lies
    the slave's largest segment radius behind the plane, so the straight robot touches both
    alike."""
    if config.surface is None or config.extra_surfaces:
        raise ValueError("config: plane_as_box needs exactly one surface")
    # A plane with backbone radii (SurfaceParams.radius) already keeps the surface off it.
    radius = 0.0 if config.surface.radius else float(slave_model(config).segment_radius.max())
    scene = surface_scene(config.surface, offset=radius)
    return replace(config, surface=None, body_contact=scene)


__all__ = [
    "CONTACT_STUDIES",
    "DEMO_SCENES",
    "GRAVITY_DOWN",
    "ContactDemo",
    "GraspStudy",
    "closed_form_normal_force",
    "grasp_setup",
    "run_grasp",
    "contact_demo",
    "demo_scene",
    "octarm_wrap_model",
    "plane_as_box",
    "rod_against_wall_vs_pyelastica",
    "wrap_equilibrium_vs_mujoco",
]
