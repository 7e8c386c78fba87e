"""The OctArm side of the Fig. 2.7 loop: ``AddOctArm`` (the ``PccPlant``, its McKibben muscles
and the planes it touches) and ``AddOctArmSlave`` (with the slave controller and the pressure
saturation), returning ``OctArmSlave`` handles that carry the robot's one ``PccModel``.

What the slave leaves unconnected is what a channel connects: ``slave_controller.command`` (3N
section coordinates), ``slave_controller.command_age`` (1, [s]) and the output
``slave_controller.error`` (3N slave tendon-length error [m]).

The slave lies on a frictionless table that carries its weight (2.2.9), so it is simulated
without gravity. It is a discrete ``PccPlant`` (``slave_time_step``, 2 ms: the 2.5 kHz haptic
events would otherwise restart a continuous integrator every 0.4 ms); ``slave_time_step=0``
makes it continuous, integrated as ``TeleopConfig.simulator_config`` says.
"""

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, LeafSystem_, OutputPort
from pydrake.systems.primitives import Adder
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS
from continuum_drake.contact import AddBodyContact
from continuum_drake.control import AdaptiveFeedforward, PredictiveController, ReactionCancelling
from continuum_drake.control.actuator_inputs import MuscleInputs
from continuum_drake.params import SectionParams
from continuum_drake.pcc import PccModel, PccPlant, scaled_model
from continuum_drake.sensing import (
    AddEstimatedSensing,
    AddEstimators,
    EstimatedSensing,
    Sensors,
    SensorSuiteConfig,
)
from continuum_drake.slave import (
    PlanarSurface,
    SlaveController,
    make_muscle_actuation,
    make_pressure_saturation,
)

if TYPE_CHECKING:
    from continuum_drake.teleop.config import TeleopConfig


def slave_model(config: "TeleopConfig") -> PccModel:
    """The slave's ``PccModel`` from ``config.robot`` under ``config.slave_gravity`` (none: on
    its table), extensible for the OctArm (inextensible for ``slave: tendril``).
    ``AddOctArmSlave`` builds it once and keeps it on its handle (``OctArmSlave.model``)."""
    return config.robot.model(gravity=config.slave_gravity, extensible=config.slave == "octarm")


def rest_command(sections: "PccModel | tuple[SectionParams, ...]") -> np.ndarray:
    """Section coordinates (3N: U, V [rad], s [m]) of the slave straight at its rest lengths
    (``sections``: a ``PccModel`` or its sections)."""
    sections = sections.sections if isinstance(sections, PccModel) else sections
    return np.concatenate([[0.0, 0.0, s.length] for s in sections])


@dataclass(frozen=True)
class OctArmSlave:
    """Handles of ``AddOctArmSlave`` (``surface`` None without a plane; with ``extra_surfaces``,
    the system "surfaces" that sums every plane's outputs). With real regulators
    (``hardware.OctArmValves``) ``valves`` is the driver and ``octarm``, ``muscles`` and
    ``surface`` are None: the arm and what it touches are real."""

    model: PccModel
    octarm: Optional[PccPlant]
    slave_controller: SlaveController
    pressure_saturation: LeafSystem
    muscles: Optional[LeafSystem]
    surface: Optional[LeafSystem]
    valves: Optional[LeafSystem] = None
    sensing: Optional[EstimatedSensing] = None
    """The sensors and estimators the loops read with ``sensing: estimated`` (else None)."""
    model_based: Optional[LeafSystem] = None
    """The model-based controller: the feed-forward of ``slave_controller.feedforward``
    (``ReactionCancelling`` or ``AdaptiveFeedforward``), or with ``law: mpc`` the
    ``PredictiveController`` (None for the PD alone)."""

    def tendon_lengths(self) -> OutputPort:
        """The output port of the muscle lengths [m] (3N) the encoders would read, exactly."""
        return (self.octarm if self.valves is None else self.valves).GetOutputPort("tendon_lengths")

    def section_bends(self) -> OutputPort:
        """The section bends (3N: U, V [rad], s [m]) the loops read: the estimator's with
        ``sensing: estimated``, else the plant's (ValueError on a real OctArm without)."""
        if self.sensing is not None:
            return self.sensing.ports["section_bends"]
        if self.octarm is None:
            raise ValueError(
                "a real OctArm's regulators (OctArmValves) do not measure section bends: "
                "use sensing: estimated"
            )
        return self.octarm.GetOutputPort("section_bends")

    def ports(self) -> dict[str, OutputPort]:
        """The slave's ports ``MakeTeleoperation`` exports (``teleop.loop.SLAVE_PORTS`` and,
        as the arm has them, its contact, estimate and link ports)."""
        ports = {
            "slave_tendon_lengths": self.tendon_lengths(),
            "pressures": self.pressure_saturation.get_output_port(0),
            "watchdog": self.slave_controller.GetOutputPort("watchdog"),
        }
        if self.octarm is not None:
            ports["slave_state"] = self.octarm.GetOutputPort("state")
            ports["slave_section_bends"] = self.octarm.GetOutputPort("section_bends")
        else:
            ports["slave_link_status"] = self.valves.GetOutputPort("link_status")
            ports["measured_pressures"] = self.valves.GetOutputPort("measured_pressures")
        if self.surface is not None:
            ports["contact_force"] = self.surface.GetOutputPort("contact_force")
            ports["slave_contact_forces"] = self.surface.GetOutputPort("generalized_force")
            if self.surface.HasOutputPort("contact_points"):  # a BodyContact alone
                for name in ("contact_points", "contact_forces", "contact_count"):
                    ports[name] = self.surface.GetOutputPort(name)
        if isinstance(self.model_based, PredictiveController):
            ports["mpc_solve_time"] = self.model_based.GetOutputPort("solve_time")
            ports["mpc_fallback"] = self.model_based.GetOutputPort("fallback")
        elif self.model_based is not None:
            ports["feedforward_correction"] = self.model_based.GetOutputPort("pressure_correction")
        if isinstance(self.model_based, AdaptiveFeedforward):
            ports["adaptive_estimates"] = self.model_based.GetOutputPort("estimates")
            ports["adaptive_fallback"] = self.model_based.GetOutputPort("fallback")
        if self.sensing is not None:
            ports["estimated_state"] = self.sensing.ports["state"]
            ports["estimated_contact_forces"] = self.sensing.ports["contact_forces"]
        return ports

    def contact_forces(self) -> Optional[OutputPort]:
        """The generalized contact force (nq) the loops read: the contact estimator's with
        ``sensing: estimated``; else the simulated surfaces' (None without a surface;
        ValueError on a real OctArm)."""
        if self.sensing is not None:
            return self.sensing.ports["contact_forces"]
        if self.octarm is None:
            raise ValueError(
                "a real OctArm's regulators (OctArmValves) do not measure contact forces: "
                "use sensing: estimated"
            )
        return None if self.surface is None else self.surface.GetOutputPort("generalized_force")


def AddOctArm(
    builder: DiagramBuilder, config: "TeleopConfig", model: Optional[PccModel] = None
) -> tuple[PccModel, PccPlant, LeafSystem, Optional[LeafSystem]]:
    """Add the simulated OctArm: the ``PccPlant`` of ``model`` (default ``slave_model(config)``),
    the McKibben muscles driving it (input: pressures) and the ``PlanarSurface`` of
    ``config.surface`` (and ``extra_surfaces``). Returns (model, plant, muscles, surface or
    None)."""
    model = slave_model(config) if model is None else model
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=config.slave_time_step))
    muscles = builder.AddNamedSystem("muscles", make_muscle_actuation(model, config.muscles))
    builder.Connect(muscles.get_output_port(0), plant.GetInputPort("tau"))
    return model, plant, muscles, AddSlaveSurfaces(builder, config, model, plant)


def AddSlaveSurfaces(
    builder: DiagramBuilder, config: "TeleopConfig", model: PccModel, plant: PccPlant
) -> Optional[LeafSystem]:
    """The slave's contact on ``plant``'s state, into its ``external_forces``: the
    ``PlanarSurface`` "surface" of ``config.surface`` (and its ``extra_surfaces``) and the
    ``contact.BodyContact`` "body_contact" of ``config.body_contact``, summed when more than one
    ("surfaces"). Returns the system whose ``generalized_force`` and ``contact_force`` are the
    contact's, or None without any."""
    sources = []
    planes = ([config.surface] if config.surface is not None else []) + list(config.extra_surfaces)
    for k, params in enumerate(planes):
        name = "surface" if k == 0 else f"surface_{k}"
        sources.append(builder.AddNamedSystem(name, PlanarSurface(model, params)))
        builder.Connect(plant.GetOutputPort("state"), sources[-1].GetInputPort("state"))
    if config.body_contact is not None:
        sources.append(AddBodyContact(builder, plant, config.body_contact, model=model))
    if not sources:
        return None
    contact = sources[0] if len(sources) == 1 else _AddSum(builder, model, sources)
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    return contact


def valve_readings(valves: LeafSystem, suite: SensorSuiteConfig) -> Sensors:
    """A real OctArm's readings (``hardware.OctArmValves``: its encoders, pressure sensors and
    IMUs) as ``sensing.Sensors`` for the estimators, ``suite`` saying how noisy they are (the
    marker is no part of the OctArm: ValueError when it is on)."""
    if suite.marker.enabled:
        raise ValueError(
            "estimation.sensors.marker: a real OctArm's regulators serve no tip marker; turn it off"
        )
    status, imu = valves.GetOutputPort("status_sequence"), valves.GetOutputPort("imu_sequence")
    return Sensors(
        suite,
        ports={
            "encoders": (valves.GetOutputPort("tendon_lengths"), status),
            "pressures": (valves.GetOutputPort("measured_pressures"), status),
            "gyros": (valves.GetOutputPort("angular_velocity"), imu),
            "accelerometers": (valves.GetOutputPort("specific_force"), imu),
        },
    )


def AddOctArmSlave(
    builder: DiagramBuilder, config: "TeleopConfig", valves: Optional[LeafSystem] = None
) -> OctArmSlave:
    """Add the OctArm side: ``SlaveController`` -> pressure saturation -> McKibben muscles ->
    ``PccPlant`` (and the ``PlanarSurface`` of ``config.surface``). With ``valves``, a real
    OctArm's regulator driver (``hardware.OctArmValves``, not yet added), the saturated
    pressures go to it and the controller reads its muscle lengths. With ``config.sensing``
    "estimated" the arm is sensed (the simulated one by ``sensing.AddEstimatedSensing``, a real
    one's readings by ``valve_readings``), the estimators run on those readings and the
    controller reads the state estimator's muscle lengths. Returns ``OctArmSlave``. A
    configuration whose ``slave`` is "tendril" is ``teleop.AddTendrilTeleopSlave``'s."""
    if config.slave != "octarm":
        raise ValueError(
            f"slave {config.slave!r}: AddOctArmSlave adds the OctArm; a 'tendril' slave is "
            f"AddTendrilTeleopSlave's (AddTeleoperation picks it; the distributed programs and "
            f"the hardware run the OctArm only)"
        )
    model = slave_model(config)
    gains = config.slave_controller
    # The controller's model: the plant's, or that far from it for model-error studies.
    controller_model = scaled_model(model, gains.model_mass_scale, gains.model_stiffness_scale)
    controller = builder.AddNamedSystem(
        "slave_controller",
        SlaveController(controller_model, config.muscles, gains, config.slave_watchdog_timeout()),
    )
    saturation = builder.AddNamedSystem(
        "pressure_saturation", make_pressure_saturation(model, config.muscles)
    )
    if valves is not None:
        builder.AddNamedSystem("octarm_valves", valves)
    # Model feed-forward at the plant's step (the state it reads changes every step, the PD
    # only at 250 Hz); controller + correction -> saturation.
    step_rate = 1.0 / config.slave_time_step if config.slave_time_step > 0 else 1000.0
    model_based = None
    if gains.feedforward == "reaction_cancelling":
        # It predicts the motion from the controller's own pressures (not its sum with the
        # correction: that loop would feed back).
        model_based = builder.AddNamedSystem(
            "reaction_cancelling", ReactionCancelling(controller_model, config.muscles, step_rate)
        )
        builder.Connect(
            controller.GetOutputPort("pressures"), model_based.GetInputPort("pressures")
        )
    elif gains.feedforward == "adaptive":
        # It regresses on the pressures applied: a real OctArm's measured ones, the simulated
        # one's saturated command (its correction's output is held: no loop).
        model_based = builder.AddNamedSystem(
            "adaptive_feedforward",
            AdaptiveFeedforward(controller_model, config.muscles, step_rate, gains.adaptive),
        )
        applied = (
            saturation.get_output_port(0)
            if valves is None
            else valves.GetOutputPort("measured_pressures")
        )
        builder.Connect(applied, model_based.GetInputPort("pressures"))
        builder.Connect(
            controller.GetOutputPort("held_command"), model_based.GetInputPort("command")
        )
    elif gains.law == "mpc":
        # The predictive controller sets the pressures; the PD's are its fallback.
        model_based = builder.AddNamedSystem(
            "predictive_controller",
            PredictiveController(
                controller_model,
                MuscleInputs(controller_model, config.muscles),
                gains.rate,
                gains.mpc,
            ),
        )
        builder.Connect(
            controller.GetOutputPort("pressures"), model_based.GetInputPort("fallback_pressures")
        )
        builder.Connect(
            controller.GetOutputPort("held_command"), model_based.GetInputPort("command")
        )
        builder.Connect(model_based.GetOutputPort("pressures"), saturation.get_input_port(0))
    if model_based is not None and gains.law == "pd":
        total = builder.AddNamedSystem("feedforward_sum", Adder(2, 3 * model.num_sections))
        builder.Connect(controller.GetOutputPort("pressures"), total.get_input_port(0))
        builder.Connect(model_based.GetOutputPort("pressure_correction"), total.get_input_port(1))
        builder.Connect(total.get_output_port(0), saturation.get_input_port(0))
    elif model_based is None:
        builder.Connect(controller.GetOutputPort("pressures"), saturation.get_input_port(0))
    if valves is not None:
        builder.Connect(saturation.get_output_port(0), valves.GetInputPort("pressures"))
        sensing, lengths = None, valves.GetOutputPort("tendon_lengths")
        if config.sensing == "estimated":
            sensing = AddEstimators(
                builder,
                model,
                config.estimation,
                valve_readings(valves, config.estimation.sensors),
                make_muscle_actuation(model, config.muscles),
            )
            lengths = sensing.ports["tendon_lengths"]
        builder.Connect(lengths, controller.GetInputPort("muscle_lengths"))
        if model_based is not None:
            if sensing is None:
                raise ValueError(
                    f"slave_controller {gains.law!r} with feedforward {gains.feedforward!r} on a "
                    "real OctArm needs sensing: estimated (its state is not measured)"
                )
            builder.Connect(sensing.ports["state"], model_based.GetInputPort("state"))
        return OctArmSlave(
            model, None, controller, saturation, None, None, valves, sensing, model_based
        )
    model, plant, muscles, surface = AddOctArm(builder, config, model)
    builder.Connect(saturation.get_output_port(0), muscles.get_input_port(0))
    sensing = None
    if config.sensing == "estimated":
        sensing = AddEstimatedSensing(
            builder,
            plant,
            model,
            config.estimation,
            saturation.get_output_port(0),
            make_muscle_actuation(model, config.muscles),
        )
        lengths = sensing.ports["tendon_lengths"]
    else:
        lengths = plant.GetOutputPort("tendon_lengths")
    builder.Connect(lengths, controller.GetInputPort("muscle_lengths"))
    if model_based is not None:  # the estimate, or the plant's state by the name ground_truth
        state = sensing.ports["state"] if sensing is not None else plant.GetOutputPort("state")
        builder.Connect(state, model_based.GetInputPort("state"))
    return OctArmSlave(
        model,
        plant,
        controller,
        saturation,
        muscles,
        surface,
        sensing=sensing,
        model_based=model_based,
    )


@TemplateSystem.define("SurfaceSum_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def SurfaceSum_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The sum of ``count`` contact systems' outputs (``PlanarSurface``, ``BodyContact``),
        under their port names
        (``generalized_force`` (nq), ``contact_force`` (1))."""

        def _construct(self, nq, count, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.nq, self.count = nq, count
            self._forces = [
                self.DeclareVectorInputPort(f"generalized_force_{k}", nq) for k in range(count)
            ]
            self._totals = [
                self.DeclareVectorInputPort(f"contact_force_{k}", 1) for k in range(count)
            ]
            self.DeclareVectorOutputPort(
                "generalized_force",
                nq,
                lambda c, o: o.SetFromVector(sum(p.Eval(c) for p in self._forces)),
            )
            self.DeclareVectorOutputPort(
                "contact_force",
                1,
                lambda c, o: o.SetFromVector(sum(p.Eval(c) for p in self._totals)),
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.nq, other.count, converter=converter)

    return Impl


SurfaceSum = SurfaceSum_[None]


def _AddSum(builder: DiagramBuilder, model: PccModel, sources: list[LeafSystem]) -> LeafSystem:
    """The ``SurfaceSum`` "surfaces" of the ``sources``' contact outputs."""
    total = builder.AddNamedSystem("surfaces", SurfaceSum(model.nq, len(sources)))
    for k, source in enumerate(sources):
        for port in ("generalized_force", "contact_force"):
            builder.Connect(source.GetOutputPort(port), total.GetInputPort(f"{port}_{k}"))
    return total


__all__ = [
    "AddOctArm",
    "AddOctArmSlave",
    "OctArmSlave",
    "SurfaceSum",
    "SurfaceSum_",
    "rest_command",
    "slave_model",
    "valve_readings",
]
