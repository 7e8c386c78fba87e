"""The tendon-driven Tendril as the slave of the Fig. 2.7 loop (``TeleopConfig.slave =
"tendril"``): ``AddTendrilTeleopSlave`` and the ``TendrilCommandInterface`` that gives the
channel what the OctArm's ``SlaveController`` gives it (docs/tendons.md).

The mapping from the master: a master section's (U, V), scaled one to one (2.2.7), is the slave
section's commanded bend, held and slew-limited by the interface; the master's extension has no
counterpart on the inextensible Tendril (``haptoct.default_scaling`` maps it to the section's
own length). The slave's error, fed back, is the commanded bends less the bends its tendons'
sensors give, as per-cable lengths by eq. 2.6-2.8 with the section's d, so the direct channel
scales it to the HaptOct's cables as it does the OctArm's.
"""

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.systems.framework import (
    BasicVector_,
    DiagramBuilder,
    LeafSystem,
    LeafSystem_,
    OutputPort,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.kinematics import MAX_BEND, block_tendon_jacobian
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.tendons import (
    AddTendrilSlave,
    TendonActuation,
    TendonController,
    TendrilConfig,
)
from continuum_drake.validation import require_positive

if TYPE_CHECKING:
    from continuum_drake.teleop.config import TeleopConfig


@TemplateSystem.define(
    "TendrilCommandInterface_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS
)
def TendrilCommandInterface_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The channel's side of the Tendril slave: commands in, error and watchdog out.

        .. pydrake_system::

            name: TendrilCommandInterface
            input_ports:
            - command
            - command_age
            - estimated_bends
            output_ports:
            - bends
            - error
            - watchdog
            - held_command

        Every 1/rate s: a command (3N: U, V [rad], s [m] per section) is fresh when its age is
        finite and within [0, ``watchdog_timeout``] and every entry is finite; the held bends
        (2N) then move towards its (U, V), each section's bend hypot(U, V) within
        ``kinematics.MAX_BEND``, by at most ``max_bend_rate`` [rad/s]. A stale command is never
        applied: the held bends stay and ``watchdog`` is 1.0 (the same fail-safe rule as the
        OctArm's ``SlaveController``; the slew limit doubles as its re-engagement). Outputs,
        held between updates: ``bends`` (2N) for the ``TendonController``; ``error`` (3N) [m],
        the per-cable errors J(d) [U_c - U_s, V_c - V_s, 0] of each section (eq. 2.6-2.8, U_s,
        V_s the ``estimated_bends`` of the tendons' sensors); ``watchdog`` (1);
        ``held_command`` (3N, with each section's length as s). Non-finite
        ``estimated_bends`` (the slave's own measurement) raise ``SimulationError``."""

        def _construct(
            self,
            model: PccModel,
            rate: float = 250.0,
            watchdog_timeout: float = 0.05,
            max_bend_rate: float = 2.0,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            require_positive("rate", rate)
            require_positive("watchdog_timeout", watchdog_timeout)
            require_positive("max_bend_rate", max_bend_rate)
            self.model, self.rate = model, float(rate)
            self.watchdog_timeout, self.max_bend_rate = (
                float(watchdog_timeout),
                float(max_bend_rate),
            )
            N = model.num_sections
            self._J = block_tendon_jacobian([s.d for s in model.sections])
            self._lengths = np.array([s.length for s in model.sections])
            self._command = self.DeclareVectorInputPort("command", 3 * N)
            self._age = self.DeclareVectorInputPort("command_age", 1)
            self._estimate = self.DeclareVectorInputPort("estimated_bends", 2 * N)
            self.held_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(2 * N)))
            self.error_state = self.DeclareDiscreteState(3 * N)
            self.watchdog_state = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort("bends", self.held_state)
            self.DeclareStateOutputPort("error", self.error_state)
            self.DeclareStateOutputPort("watchdog", self.watchdog_state)
            self.DeclareVectorOutputPort(
                "held_command",
                3 * N,
                self._calc_held_command,
                prerequisites_of_calc={self.discrete_state_ticket(self.held_state)},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.rate,
                other.watchdog_timeout,
                other.max_bend_rate,
                converter=converter,
            )

        def _calc_held_command(self, context, output):
            held = context.get_discrete_state(self.held_state).CopyToVector().reshape(-1, 2)
            output.SetFromVector(np.column_stack([held, self._lengths]).reshape(-1))

        def _update(self, context, discrete_state):
            estimate = self._estimate.Eval(context)
            if not all_finite(estimate):
                raise system_error(self, "input 'estimated_bends' is not finite", context)
            command = values(self._command.Eval(context))
            age = values(self._age.Eval(context))[0]
            held = context.get_discrete_state(self.held_state).CopyToVector()
            fresh = (
                np.isfinite(age)
                and 0.0 <= age <= self.watchdog_timeout
                and bool(np.all(np.isfinite(command)))
            )
            if fresh:
                target = command.reshape(-1, 3)[:, :2].copy()
                bend = np.hypot(target[:, 0], target[:, 1])
                over = bend > MAX_BEND
                target[over] *= (MAX_BEND / bend[over])[:, None]
                step = self.max_bend_rate / self.rate
                held = held + np.clip(target.reshape(-1) - held, -step, step)
            difference = (held - np.asarray(estimate)).reshape(-1, 2)
            error = self._J @ np.column_stack([difference, np.zeros(len(difference))]).reshape(-1)
            discrete_state.get_mutable_vector(self.held_state).SetFromVector(held)
            discrete_state.get_mutable_vector(self.error_state).SetFromVector(error)
            discrete_state.get_mutable_vector(self.watchdog_state).SetFromVector(
                [0.0 if fresh else 1.0]
            )

    return Impl


TendrilCommandInterface = TendrilCommandInterface_[None]


@dataclass(frozen=True)
class TendrilTeleopSlave:
    """Handles of ``AddTendrilTeleopSlave`` (``surface`` None without a plane).
    ``tendril_controller`` reads only the tendons' load cells and encoders; ``slave_controller``
    is the channel's ``TendrilCommandInterface``."""

    model: PccModel
    tendril: PccPlant
    tendons: TendonActuation
    tendril_controller: TendonController
    slave_controller: LeafSystem
    surface: Optional[LeafSystem]
    model_based: Optional[LeafSystem] = None
    """The model-based controller ``config.tendons`` selects (``tendons.TendrilRobot``)."""

    def tendon_lengths(self) -> OutputPort:
        """The routed tendons' path lengths [m]."""
        return self.tendons.GetOutputPort("path_lengths")

    def ports(self) -> dict[str, OutputPort]:
        """The slave's ports ``MakeTeleoperation`` exports (``teleop.loop.SLAVE_PORTS`` less
        ``pressures``, with the tendons' ``tensions`` and ``motor_positions``)."""
        ports = {
            "slave_tendon_lengths": self.tendon_lengths(),
            "watchdog": self.slave_controller.GetOutputPort("watchdog"),
            "slave_state": self.tendril.GetOutputPort("state"),
            "slave_section_bends": self.tendril.GetOutputPort("section_bends"),
            "tensions": self.tendons.GetOutputPort("tensions"),
            "motor_positions": self.tendons.GetOutputPort("motor_positions"),
        }
        if self.surface is not None:
            ports["contact_force"] = self.surface.GetOutputPort("contact_force")
            ports["slave_contact_forces"] = self.surface.GetOutputPort("generalized_force")
            if self.surface.HasOutputPort("contact_points"):  # a BodyContact alone
                for name in ("contact_points", "contact_forces", "contact_count"):
                    ports[name] = self.surface.GetOutputPort(name)
        return ports


def tendril_slave_config(config: "TeleopConfig") -> TendrilConfig:
    """The ``TendrilConfig`` of the loop's Tendril slave: ``config.robot``, ``config.tendons``'
    routing, control, controller and law, the plant at ``slave_time_step`` under
    ``slave_gravity`` (none by default: it floats, as aboard the ISS)."""
    drive = config.tendons
    return TendrilConfig(
        robot=config.robot,
        routing=drive.routing,
        control=drive.control,
        controller=drive.controller,
        time_step=config.slave_time_step,
        gravity=list(config.slave_gravity),
        law=drive.law,
        feedforward=drive.feedforward,
        mpc=drive.mpc,
        adaptive=drive.adaptive,
        sensing=drive.sensing,
    )


def AddTendrilTeleopSlave(builder: DiagramBuilder, config: "TeleopConfig") -> TendrilTeleopSlave:
    """Add the Tendril side of the loop: ``tendons.AddTendrilSlave`` (the plant "tendril", its
    tendons and the ``TendonController``), the ``TendrilCommandInterface`` "slave_controller" in
    front of it (rate, slew limit and watchdog of ``config.slave_controller``) and the
    ``PlanarSurface`` of ``config.surface`` (and ``extra_surfaces``, summed). What a channel
    connects: ``slave_controller.command``, ``command_age`` and ``error``, as for the OctArm."""
    from continuum_drake.teleop.octarm_slave import AddSlaveSurfaces

    robot = AddTendrilSlave(builder, tendril_slave_config(config))
    model = robot.model
    params = config.slave_controller
    interface = builder.AddNamedSystem(
        "slave_controller",
        TendrilCommandInterface(
            model, params.rate, config.slave_watchdog_timeout(), params.max_bend_rate
        ),
    )
    builder.Connect(interface.GetOutputPort("bends"), robot.command_input())
    builder.Connect(
        robot.controller.GetOutputPort("estimated_bends"), interface.GetInputPort("estimated_bends")
    )
    surface = AddSlaveSurfaces(builder, config, model, robot.plant)
    return TendrilTeleopSlave(
        model, robot.plant, robot.actuation, robot.controller, interface, surface, robot.model_based
    )


__all__ = [
    "AddTendrilTeleopSlave",
    "TendrilCommandInterface",
    "TendrilCommandInterface_",
    "TendrilTeleopSlave",
    "tendril_slave_config",
]
