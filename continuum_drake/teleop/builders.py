"""Builders of the Fig. 2.7 teleoperation loop, in the style of RussTedrake/manipulation's
``MakeHardwareStation``: ``AddHaptOctMaster`` and ``AddOctArmSlave`` add one side each to a
caller's ``DiagramBuilder``; ``AddDirectChannel``, ``AddWaveChannel`` or
``AddModelMediatedChannel`` joins them;
``MakeTeleoperation`` builds the whole loop as a ``Diagram`` with exported, named ports.

Each ``Add...`` returns a frozen dataclass of handles whose field names equal the names of the
systems it added (``master.impedance`` is the system named "impedance"). What a side leaves
unconnected is what a channel connects:

* master: ``impedance.slave_error`` (3N, master cable-length error [m]) and
  ``haptoct_device.cable_forces`` (3N [N]: what the device displays);
* slave: ``slave_controller.command`` (3N section coordinates), ``slave_controller.command_age``
  (1, [s]) and the output ``slave_controller.error`` (3N slave tendon-length error [m]).

The slave lies on a frictionless table that carries its weight (2.2.9), so it is simulated
without gravity. It is a discrete ``PccPlant`` (``slave_time_step``, 2 ms: the 2.5 kHz haptic
events would otherwise restart a continuous integrator every 0.4 ms); ``slave_time_step=0``
makes it continuous, integrated as ``TeleopConfig.simulator_config`` says.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.systems.primitives import Adder, AffineSystem, ConstantVectorSource, Demultiplexer, MatrixGain, Multiplexer

from continuum_drake._scalar import SYSTEM_SCALARS
from continuum_drake.haptoct import (
    HaptOctDevice,
    HaptOctImpedance,
    MasterKinematics,
    Operator,
    default_scaling,
    error_to_master_matrix,
)
from continuum_drake.kinematics import block_tendon_jacobian, tendon_lengths
from continuum_drake.network import EnvironmentEstimator, ModelRenderer, NetworkLink, WaveVariableLink
from continuum_drake.network.model_mediated import MODEL_SIZE
from continuum_drake.params import HAPTOCT, NO_GRAVITY, OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.slave import PlanarSurface, SlaveController, make_muscle_actuation, make_pressure_saturation
from continuum_drake.teleop.config import TeleopConfig
from continuum_drake.validation import validate_config


def slave_model(config):
    """The slave's ``PccModel``: the extensible 3-section OctArm, gravity-free (on its table)."""
    return PccModel(OCTARM, config.segments_per_section, extensible=True, gravity=NO_GRAVITY,
                    joint_placement=config.joint_placement)


def rest_command(model):
    """Section coordinates (3N: U, V [rad], s [m]) of the slave straight at its rest lengths."""
    return np.concatenate([[0.0, 0.0, s.length] for s in model.sections])


@dataclass(frozen=True)
class HaptOctMaster:
    """Handles of ``AddHaptOctMaster``. With a real device (``hardware.HaptOctSerial``),
    ``haptoct_device`` is the driver, the impedance runs on the device and ``operator`` and
    ``impedance`` are None."""

    haptoct_device: LeafSystem
    operator: Optional[Operator]
    impedance: Optional[HaptOctImpedance]
    master_kinematics: MasterKinematics

    @property
    def simulated(self):
        return self.impedance is not None

    def slave_error_input(self):
        """The input port of the slave error the display renders (3N [m] of master cable length)."""
        return (self.impedance if self.simulated else self.haptoct_device).GetInputPort("slave_error")

    def display_forces(self, builder, extra=None):
        """Connect what the device displays: the impedance's forces, plus the output port
        ``extra`` (3N [N], None: nothing) summed by an ``Adder`` named "cable_force_sum"
        (returned; None without ``extra``). On a real device the impedance runs on board and
        ``extra`` (or zeros, "no_force_command") goes to its ``cable_forces`` input."""
        device = self.haptoct_device
        if not self.simulated:
            if extra is None:
                extra = builder.AddNamedSystem("no_force_command", ConstantVectorSource(
                    np.zeros(device.GetInputPort("cable_forces").size()))).get_output_port(0)
            builder.Connect(extra, device.GetInputPort("cable_forces"))
            return None
        if extra is None:
            builder.Connect(self.impedance.GetOutputPort("cable_forces"), device.GetInputPort("cable_forces"))
            return None
        total = builder.AddNamedSystem("cable_force_sum", Adder(2, device.GetInputPort("cable_forces").size()))
        builder.Connect(self.impedance.GetOutputPort("cable_forces"), total.get_input_port(0))
        builder.Connect(extra, total.get_input_port(1))
        builder.Connect(total.get_output_port(0), device.GetInputPort("cable_forces"))
        return total

    def displayed_forces(self, channel_sum=None):
        """The output port of the cable tensions the device displays [N] (3N)."""
        if not self.simulated:
            return self.haptoct_device.GetOutputPort("displayed_forces")
        if channel_sum is not None:
            return channel_sum.get_output_port(0)
        return self.impedance.GetOutputPort("cable_forces")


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

    def tendon_lengths(self):
        """The output port of the measured muscle lengths [m] (3N)."""
        return (self.octarm if self.valves is None else self.valves).GetOutputPort("tendon_lengths")


@dataclass(frozen=True)
class DirectChannel:
    """Handles of ``AddDirectChannel``: position forward, error back (2.2.6)."""

    link_master_to_slave: NetworkLink
    link_slave_to_master: NetworkLink
    error_to_master: MatrixGain


@dataclass(frozen=True)
class WaveChannel:
    """Handles of ``AddWaveChannel``."""

    wave_variable_link: LeafSystem
    cable_velocity: MatrixGain
    wave_command: AffineSystem
    slave_position: AffineSystem
    no_error: ConstantVectorSource
    cable_force_sum: Adder


@dataclass(frozen=True)
class ModelMediatedChannel:
    """Handles of ``AddModelMediatedChannel``."""

    link_master_to_slave: NetworkLink
    link_slave_to_master: NetworkLink
    environment_estimator: EnvironmentEstimator
    slave_error_inputs: Multiplexer
    slave_error: MatrixGain
    model_message: Multiplexer
    model_unpack: Demultiplexer
    model_renderer: ModelRenderer
    no_error: ConstantVectorSource
    cable_force_sum: Optional[Adder]


def _intent(config):
    if config.channel != "wave":
        return config.intent
    # The hand also balances the wave scheme's constant cable pretension (3 cables each).
    offset = np.tile([0.0, 0.0, 3 * config.wave_pretension / config.operator.axial_stiffness], HAPTOCT.num_sections)

    def intent(t, base=config.intent):
        q, qd = base(t)
        return q + offset, qd

    return intent


def AddHaptOctDevice(builder, config):
    """Add the simulated HaptOct and the operator's hand holding it (``config.intent``),
    connected to each other; returns (device, operator). The device's ``cable_forces`` input is
    left open."""
    device = builder.AddNamedSystem("haptoct_device", HaptOctDevice(
        dynamics=config.device, rate=config.haptic_rate, initial=config.intent(0.0)[0],
        quantize_encoder=config.quantize_encoder))
    operator = builder.AddNamedSystem("operator", Operator(_intent(config), HAPTOCT.num_sections, config.operator))
    builder.Connect(device.GetOutputPort("configuration"), operator.GetInputPort("device_configuration"))
    builder.Connect(device.GetOutputPort("velocity"), operator.GetInputPort("device_velocity"))
    builder.Connect(operator.GetOutputPort("force"), device.GetInputPort("operator_force"))
    return device, operator


def AddHaptOctMaster(builder, config, device=None):
    """Add the HaptOct side: the operator's hand, the device, the impedance display
    (eq. 2.4-2.10) and the master kinematics scaled to the slave (2.2.7). With ``device``, a
    real HaptOct's driver (``hardware.HaptOctSerial``, not yet added), the person, the device
    and the impedance are real and only the driver and the kinematics are added. Returns
    ``HaptOctMaster``."""
    model = slave_model(config)
    kinematics = builder.AddNamedSystem("master_kinematics", MasterKinematics(default_scaling(model.sections)))
    if device is not None:
        builder.AddNamedSystem("haptoct_device", device)
        builder.Connect(device.GetOutputPort("cable_lengths"), kinematics.GetInputPort("cable_lengths"))
        return HaptOctMaster(device, None, None, kinematics)
    device, operator = AddHaptOctDevice(builder, config)
    impedance = builder.AddNamedSystem("impedance", HaptOctImpedance(config.impedance, rate=config.haptic_rate))
    builder.Connect(device.GetOutputPort("cable_lengths"), impedance.GetInputPort("cable_lengths"))
    builder.Connect(device.GetOutputPort("cable_lengths"), kinematics.GetInputPort("cable_lengths"))
    return HaptOctMaster(device, operator, impedance, kinematics)


def AddOctArm(builder, config):
    """Add the simulated OctArm: the ``PccPlant``, the McKibben muscles driving it (input:
    pressures) and the ``PlanarSurface`` of ``config.surface`` (and ``extra_surfaces``).
    Returns (model, plant, muscles, surface or None)."""
    model = slave_model(config)
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=config.slave_time_step))
    muscles = builder.AddNamedSystem("muscles", make_muscle_actuation(model, config.muscles))
    builder.Connect(muscles.get_output_port(0), plant.GetInputPort("tau"))
    surface = None
    if config.surface is not None:
        surface = builder.AddNamedSystem("surface", PlanarSurface(model, config.surface))
        builder.Connect(plant.GetOutputPort("state"), surface.GetInputPort("state"))
        if config.extra_surfaces:
            surface = _AddSurfaces(builder, model, plant, surface, config.extra_surfaces)
        builder.Connect(surface.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces"))
    return model, plant, muscles, surface


def AddOctArmSlave(builder, config, valves=None):
    """Add the OctArm side: ``SlaveController`` -> pressure saturation -> McKibben muscles ->
    ``PccPlant`` (and the ``PlanarSurface`` of ``config.surface``). With ``valves``, a real
    OctArm's regulator driver (``hardware.OctArmValves``, not yet added), the saturated
    pressures go to it and the controller reads its muscle lengths. Returns ``OctArmSlave``."""
    model = slave_model(config)
    controller = builder.AddNamedSystem("slave_controller",
                                        SlaveController(model, config.muscles, config.slave_controller))
    saturation = builder.AddNamedSystem("pressure_saturation", make_pressure_saturation(model, config.muscles))
    builder.Connect(controller.GetOutputPort("pressures"), saturation.get_input_port(0))
    if valves is not None:
        builder.AddNamedSystem("octarm_valves", valves)
        builder.Connect(saturation.get_output_port(0), valves.GetInputPort("pressures"))
        builder.Connect(valves.GetOutputPort("tendon_lengths"), controller.GetInputPort("muscle_lengths"))
        return OctArmSlave(model, None, controller, saturation, None, None, valves)
    model, plant, muscles, surface = AddOctArm(builder, config)
    builder.Connect(plant.GetOutputPort("tendon_lengths"), controller.GetInputPort("muscle_lengths"))
    builder.Connect(saturation.get_output_port(0), muscles.get_input_port(0))
    return OctArmSlave(model, plant, controller, saturation, muscles, surface)


@TemplateSystem.define("SurfaceSum_", T_list=SYSTEM_SCALARS)
def SurfaceSum_(T):
    class Impl(LeafSystem_[T]):
        """The sum of ``count`` ``PlanarSurface``s' outputs, under their port names
        (``generalized_force`` (nq), ``contact_force`` (1))."""

        def _construct(self, nq, count, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.nq, self.count = nq, count
            self._forces = [self.DeclareVectorInputPort(f"generalized_force_{k}", nq) for k in range(count)]
            self._totals = [self.DeclareVectorInputPort(f"contact_force_{k}", 1) for k in range(count)]
            self.DeclareVectorOutputPort("generalized_force", nq,
                                         lambda c, o: o.SetFromVector(sum(p.Eval(c) for p in self._forces)))
            self.DeclareVectorOutputPort("contact_force", 1,
                                         lambda c, o: o.SetFromVector(sum(p.Eval(c) for p in self._totals)))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.nq, other.count, converter=converter)

    return Impl


SurfaceSum = SurfaceSum_[None]


def _AddSurfaces(builder, model, plant, first, extra):
    """``first`` and a ``PlanarSurface`` per ``extra`` SurfaceParams, summed (system "surfaces")."""
    planes = [first]
    for k, params in enumerate(extra):
        plane = builder.AddNamedSystem(f"surface_{k + 1}", PlanarSurface(model, params))
        builder.Connect(plant.GetOutputPort("state"), plane.GetInputPort("state"))
        planes.append(plane)
    total = builder.AddNamedSystem("surfaces", SurfaceSum(model.nq, len(planes)))
    for k, plane in enumerate(planes):
        builder.Connect(plane.GetOutputPort("generalized_force"), total.GetInputPort(f"generalized_force_{k}"))
        builder.Connect(plane.GetOutputPort("contact_force"), total.GetInputPort(f"contact_force_{k}"))
    return total


def AddDirectChannel(builder, master, slave, config):
    """Join ``master`` and ``slave`` (None: a slave at rest, zero error) by two
    ``NetworkLink``s: the master's command forward, the slave's error back, scaled to master
    cable lengths (``error_to_master_matrix``); the device displays the impedance's forces.
    Returns ``DirectChannel``."""
    model = slave_model(config)
    n = 3 * HAPTOCT.num_sections
    forward = builder.AddNamedSystem("link_master_to_slave",
                                     NetworkLink(n, config.master_to_slave, initial=rest_command(model)))
    back = builder.AddNamedSystem("link_slave_to_master", NetworkLink(n, config.slave_to_master))
    to_master = builder.AddNamedSystem(
        "error_to_master", MatrixGain(error_to_master_matrix(default_scaling(model.sections), model.sections)))
    builder.Connect(master.master_kinematics.GetOutputPort("command"), forward.GetInputPort("input"))
    builder.Connect(back.GetOutputPort("output"), to_master.get_input_port(0))
    builder.Connect(to_master.get_output_port(0), master.slave_error_input())
    master.display_forces(builder)
    if slave is not None:
        builder.Connect(forward.GetOutputPort("output"), slave.slave_controller.GetInputPort("command"))
        builder.Connect(forward.GetOutputPort("age"), slave.slave_controller.GetInputPort("command_age"))
        builder.Connect(slave.slave_controller.GetOutputPort("error"), back.GetInputPort("input"))
    else:
        zero = builder.AddNamedSystem("no_slave", ConstantVectorSource(np.zeros(n)))
        builder.Connect(zero.get_output_port(0), back.GetInputPort("input"))
    return DirectChannel(forward, back, to_master)


def _affine(matrix, offset):
    """y = matrix u + offset as a stateless AffineSystem."""
    rows, columns = matrix.shape
    return AffineSystem(np.zeros((0, 0)), np.zeros((0, columns)), np.zeros(0), np.zeros((rows, 0)), matrix, offset)


def AddWaveChannel(builder, master, slave, config):
    """Join ``master`` and ``slave`` (None: a slave at rest) by a wave-variable channel per
    cable (``network.WaveVariableLink``, ``config.wave``) over the two links. The slave follows
    the wave command through the master kinematics' affine scaling; the device displays the
    impedance's local terms (max length, bounds) plus the wave force. Returns ``WaveChannel``."""
    model = slave_model(config)
    device, n = master.haptoct_device, 3 * HAPTOCT.num_sections
    J_m = device.cable_jacobian
    wave = builder.AddNamedSystem("wave_variable_link", WaveVariableLink(
        n, config.wave, config.master_to_slave, config.slave_to_master, device.cable_lengths(config.intent(0.0)[0]),
        config.haptic_rate, config.wave_pretension, config.impedance.force_limit, config.impedance.C_e))
    velocity = builder.AddNamedSystem("cable_velocity", MatrixGain(J_m))
    builder.Connect(device.GetOutputPort("velocity"), velocity.get_input_port(0))
    builder.Connect(velocity.get_output_port(0), wave.GetInputPort("master_velocity"))
    builder.Connect(device.GetOutputPort("cable_lengths"), wave.GetInputPort("master_position"))
    # Wave command (cable lengths in master units) -> slave section coordinates (Table 2.1 is linear).
    G, g0 = default_scaling(model.sections).matrices()
    command = builder.AddNamedSystem("wave_command", _affine(G @ np.linalg.inv(J_m), g0))
    builder.Connect(wave.GetOutputPort("command"), command.get_input_port(0))
    # The slave's cable lengths in master units: x_s = J_m G^-1 (J_s^-1 l_s - g0).
    J_s = block_tendon_jacobian([sec.d for sec in model.sections])
    back = J_m @ np.linalg.inv(G)
    position = builder.AddNamedSystem("slave_position", _affine(back @ np.linalg.inv(J_s), -back @ g0))
    builder.Connect(position.get_output_port(0), wave.GetInputPort("slave_position"))
    no_error = builder.AddNamedSystem("no_error", ConstantVectorSource(np.zeros(n)))
    builder.Connect(no_error.get_output_port(0), master.slave_error_input())
    total = master.display_forces(builder, wave.GetOutputPort("master_force"))
    if slave is not None:
        builder.Connect(command.get_output_port(0), slave.slave_controller.GetInputPort("command"))
        builder.Connect(wave.GetOutputPort("command_age"), slave.slave_controller.GetInputPort("command_age"))
        builder.Connect(slave.tendon_lengths(), position.get_input_port(0))
    else:
        still = builder.AddNamedSystem("no_slave", ConstantVectorSource(
            np.concatenate([tendon_lengths(0.0, 0.0, sec.length, sec.d) for sec in model.sections])))
        builder.Connect(still.get_output_port(0), position.get_input_port(0))
    return WaveChannel(wave, velocity, command, position, no_error, total)


@dataclass(frozen=True)
class EnvironmentEstimation:
    """Handles of ``AddEnvironmentEstimation``."""

    environment_estimator: EnvironmentEstimator
    slave_error_inputs: Multiplexer
    slave_error: MatrixGain
    model_message: Multiplexer


def AddEnvironmentEstimation(builder, slave, config, command):
    """The slave's half of model-mediated teleoperation: an ``EnvironmentEstimator`` fed by
    ``command`` (the output port of the command the slave received, 3N) and the surface's
    generalized contact forces, and the estimated section's command minus reached (U, V);
    ``model_message`` outputs both as one vector (``MODEL_FIELDS`` then the 2 errors). With
    ``slave`` None (a slave at rest) there is no contact and no error. Returns
    ``EnvironmentEstimation``."""
    if slave is not None and slave.octarm is None:
        raise ValueError("the model-mediated channel needs the slave's section bends and contact forces, which a real "
                         "OctArm's regulators (OctArmValves) do not measure: use channel 'direct' or 'wave'")
    model = slave_model(config)
    n = 3 * model.num_sections
    section = config.environment_estimator.section
    estimator = builder.AddNamedSystem("environment_estimator", EnvironmentEstimator(model, config.environment_estimator))
    # The section's command minus reached (U, V), from [command (3N), section bends (3N)].
    difference = np.zeros((2, 2 * n))
    difference[0, 3 * section], difference[1, 3 * section + 1] = 1.0, 1.0
    difference[0, n + 3 * section], difference[1, n + 3 * section + 1] = -1.0, -1.0
    error_inputs = builder.AddNamedSystem("slave_error_inputs", Multiplexer([n, n]))
    error_bends = builder.AddNamedSystem("slave_error", MatrixGain(difference))
    message = builder.AddNamedSystem("model_message", Multiplexer([MODEL_SIZE, 2]))
    builder.Connect(error_inputs.get_output_port(0), error_bends.get_input_port(0))
    builder.Connect(estimator.GetOutputPort("model"), message.get_input_port(0))
    builder.Connect(error_bends.get_output_port(0), message.get_input_port(1))
    builder.Connect(command, estimator.GetInputPort("command"))
    builder.Connect(command, error_inputs.get_input_port(0))
    if slave is not None:
        builder.Connect(slave.octarm.GetOutputPort("section_bends"), error_inputs.get_input_port(1))
    else:
        builder.Connect(command, error_inputs.get_input_port(1))
    if slave is not None and slave.surface is not None:
        builder.Connect(slave.surface.GetOutputPort("generalized_force"), estimator.GetInputPort("contact_forces"))
    else:
        free = builder.AddNamedSystem("no_contact", ConstantVectorSource(np.zeros(model.nq)))
        builder.Connect(free.get_output_port(0), estimator.GetInputPort("contact_forces"))
    return EnvironmentEstimation(estimator, error_inputs, error_bends, message)


@dataclass(frozen=True)
class ModelRendering:
    """Handles of ``AddModelRendering`` (``cable_force_sum`` None on a real HaptOct)."""

    model_unpack: Demultiplexer
    model_renderer: ModelRenderer
    no_error: ConstantVectorSource
    cable_force_sum: Optional[Adder]


def AddModelRendering(builder, master, config, message, through=None):
    """The master's half of model-mediated teleoperation: ``message`` (the output port of what
    ``AddEnvironmentEstimation`` sent, received) unpacked into a ``ModelRenderer`` at the haptic
    rate; its cable forces (passed through ``through(port) -> port`` if given, e.g. a feedback
    watchdog) are displayed with the impedance's local terms (max length, bounds), and the
    slave error is not displayed. Returns ``ModelRendering``."""
    n = 3 * HAPTOCT.num_sections
    unpack = builder.AddNamedSystem("model_unpack", Demultiplexer([MODEL_SIZE, 2]))
    renderer = builder.AddNamedSystem("model_renderer", ModelRenderer(config.model_renderer, rate=config.haptic_rate,
                                                                      dynamics=config.device))
    no_error = builder.AddNamedSystem("no_error", ConstantVectorSource(np.zeros(n)))
    builder.Connect(message, unpack.get_input_port(0))
    builder.Connect(unpack.get_output_port(0), renderer.GetInputPort("model"))
    builder.Connect(unpack.get_output_port(1), renderer.GetInputPort("slave_error"))
    builder.Connect(master.haptoct_device.GetOutputPort("cable_lengths"), renderer.GetInputPort("cable_lengths"))
    builder.Connect(no_error.get_output_port(0), master.slave_error_input())
    forces = renderer.GetOutputPort("cable_forces")
    total = master.display_forces(builder, forces if through is None else through(forces))
    return ModelRendering(unpack, renderer, no_error, total)


def AddModelMediatedChannel(builder, master, slave, config):
    """Join ``master`` and ``slave`` (None: a slave at rest, no model) by model-mediated
    teleoperation (``network.model_mediated``): the master's command forward over one
    ``NetworkLink``; back over the other, what ``AddEnvironmentEstimation`` computes on the
    slave (the model, from the surface's generalized contact forces and the command the slave
    received, and its section's command minus reached bends), rendered on the master by
    ``AddModelRendering``. Returns ``ModelMediatedChannel``."""
    model = slave_model(config)
    n = 3 * HAPTOCT.num_sections
    forward = builder.AddNamedSystem("link_master_to_slave",
                                     NetworkLink(n, config.master_to_slave, initial=rest_command(model)))
    back = builder.AddNamedSystem("link_slave_to_master", NetworkLink(MODEL_SIZE + 2, config.slave_to_master))
    builder.Connect(master.master_kinematics.GetOutputPort("command"), forward.GetInputPort("input"))
    estimation = AddEnvironmentEstimation(builder, slave, config, forward.GetOutputPort("output"))
    builder.Connect(estimation.model_message.get_output_port(0), back.GetInputPort("input"))
    rendering = AddModelRendering(builder, master, config, back.GetOutputPort("output"))
    if slave is not None:
        builder.Connect(forward.GetOutputPort("output"), slave.slave_controller.GetInputPort("command"))
        builder.Connect(forward.GetOutputPort("age"), slave.slave_controller.GetInputPort("command_age"))
    return ModelMediatedChannel(forward, back, estimation.environment_estimator, estimation.slave_error_inputs,
                                estimation.slave_error, estimation.model_message, rendering.model_unpack,
                                rendering.model_renderer, rendering.no_error, rendering.cable_force_sum)


CHANNEL_BUILDERS = {"direct": AddDirectChannel, "wave": AddWaveChannel, "model_mediated": AddModelMediatedChannel}
"""``TeleopConfig.channel`` -> the ``Add...Channel`` function that builds it."""

MASTER_PORTS = ("cable_forces", "master_configuration", "master_velocity", "master_cable_lengths", "hand_force",
                "master_command", "felt_slave_error")
"""Ports ``MakeTeleoperation`` always exports (see its docstring)."""

SLAVE_PORTS = ("slave_command", "slave_state", "slave_section_bends", "slave_tendon_lengths", "pressures",
               "watchdog")
"""Ports ``MakeTeleoperation`` exports when ``config.with_slave``."""


@dataclass(frozen=True)
class Teleoperation:
    """Handles of ``AddTeleoperation``: the two sides, the channel, and ``ports``, the named
    output ports ``MakeTeleoperation`` exports (name -> OutputPort)."""

    master: HaptOctMaster
    slave: Optional[OctArmSlave]
    channel: object
    ports: dict


def AddTeleoperation(builder, config, master_device=None, slave_valves=None):
    """Add the whole Fig. 2.7 loop of ``config`` (validated here) to ``builder``: the master, the
    slave (with ``config.with_slave``) and the channel of ``config.channel``. Returns
    ``Teleoperation``; its ``ports`` are those ``MakeTeleoperation`` exports. Loggers added to
    the same builder run faster than on a nested ``MakeTeleoperation`` Diagram (Drake does extra
    work to dispatch the 2.5 kHz events of a nested diagram). ``master_device`` and
    ``slave_valves`` (drivers of ``continuum_drake.hardware``) put real devices in the loop
    (see ``AddHaptOctMaster``, ``AddOctArmSlave``); then the ports that only a simulation has
    (``hand_force``, the slave's state and contact force) are not exported, and
    ``master_link_status`` / ``slave_link_status`` are."""
    config = validate_config(config)
    master = AddHaptOctMaster(builder, config, master_device)
    slave = AddOctArmSlave(builder, config, slave_valves) if config.with_slave else None
    channel = CHANNEL_BUILDERS[config.channel](builder, master, slave, config)
    device = master.haptoct_device
    ports = {}
    if config.channel == "direct":
        ports["cable_forces"] = master.displayed_forces()
        ports["felt_slave_error"] = channel.error_to_master.get_output_port(0)
        slave_command = channel.link_master_to_slave.GetOutputPort("output")
    elif config.channel == "model_mediated":
        ports["cable_forces"] = master.displayed_forces(channel.cable_force_sum)
        ports["felt_slave_error"] = channel.model_renderer.GetOutputPort("cable_forces")
        ports["environment_model"] = channel.environment_estimator.GetOutputPort("model")
        ports["rendered_model"] = channel.model_renderer.GetOutputPort("rendered_model")
        slave_command = channel.link_master_to_slave.GetOutputPort("output")
    else:
        ports["cable_forces"] = master.displayed_forces(channel.cable_force_sum)
        ports["felt_slave_error"] = channel.wave_variable_link.GetOutputPort("master_force")
        ports["observed_energy"] = channel.wave_variable_link.GetOutputPort("observed_energy")
        slave_command = channel.wave_command.get_output_port(0)
    ports["master_configuration"] = device.GetOutputPort("configuration")
    ports["master_velocity"] = device.GetOutputPort("velocity")
    ports["master_cable_lengths"] = device.GetOutputPort("cable_lengths")
    if master.operator is not None:
        ports["hand_force"] = master.operator.GetOutputPort("force")
    else:
        ports["master_link_status"] = device.GetOutputPort("link_status")
    ports["master_command"] = master.master_kinematics.GetOutputPort("command")
    if slave is not None:
        ports["slave_command"] = slave_command
        ports["slave_tendon_lengths"] = slave.tendon_lengths()
        ports["pressures"] = slave.pressure_saturation.get_output_port(0)
        ports["watchdog"] = slave.slave_controller.GetOutputPort("watchdog")
        if slave.octarm is not None:
            ports["slave_state"] = slave.octarm.GetOutputPort("state")
            ports["slave_section_bends"] = slave.octarm.GetOutputPort("section_bends")
        else:
            ports["slave_link_status"] = slave.valves.GetOutputPort("link_status")
            ports["measured_pressures"] = slave.valves.GetOutputPort("measured_pressures")
        if slave.surface is not None:
            ports["contact_force"] = slave.surface.GetOutputPort("contact_force")
    return Teleoperation(master, slave, channel, ports)


def MakeTeleoperation(config=None):
    """The Fig. 2.7 loop of ``config`` (a ``TeleopConfig``, validated here) as a Diagram named
    "teleoperation" with exported output ports:

    * ``cable_forces`` (3N [N]): the tensions the device displays;
    * ``master_configuration``, ``master_velocity`` (3N: u, v [rad], s [m] per section and
      rates); ``master_cable_lengths`` (3N [m], the encoder reading);
    * ``hand_force`` (3N [N m, N m, N]): the interaction force of the operator's hand;
    * ``master_command`` (3N): the master's scaled command before the channel;
    * ``felt_slave_error``: direct channel: the slave error in master cable lengths [m] the
      impedance displays; wave channel: the wave force on the master [N];
    * with the slave: ``slave_command`` (3N, what reaches the slave controller),
      ``slave_state`` (the plant's [q, qd]), ``slave_section_bends`` (3N), ``slave_tendon_lengths``
      (3N [m]), ``pressures`` (3N saturated muscle pressures [Pa]), ``watchdog`` (1);
    * with a surface: ``contact_force`` (1 [N]); wave channel: ``observed_energy`` (1 [J]);
      model-mediated channel: ``environment_model`` (the slave's estimate, ``MODEL_FIELDS``) and
      ``rendered_model`` (the master's rendering: weight, normal, offset), and
      ``felt_slave_error`` is the rendered cable forces [N].

    Add loggers, visualisers or other systems to it by adding the Diagram to your own builder
    (or, for the fastest runs, call ``AddTeleoperation`` on your builder).
    """
    builder = DiagramBuilder()
    loop = AddTeleoperation(builder, TeleopConfig() if config is None else config)
    for name, port in loop.ports.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("teleoperation")
    return diagram
