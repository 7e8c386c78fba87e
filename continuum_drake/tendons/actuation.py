"""``TendonActuation``: the tendons of a ``TendonRouting`` pulling on a PCC robot, as a Drake
system (docs/tendons.md)."""

import math
import sys

from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite
from continuum_drake.errors import system_error
from continuum_drake.pcc.model import PccModel
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting
from continuum_drake.validation import require_choice

COMMAND_PORTS = {"tension": "tensions", "displacement": "motor_positions"}
"""The command input port of each control mode."""


@TemplateSystem.define("TendonActuation_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def TendonActuation_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Tendons routed through the spacer disks of a PCC robot, driven by their motors.

        .. pydrake_system::

            name: TendonActuation
            input_ports:
            - state
            - tensions (or motor_positions)
            output_ports:
            - generalized_force
            - tensions
            - motor_positions
            - path_lengths
            - anchor_tensions

        From the robot's state [q; qd] (2 nq) and the motors' command, per tendon (section 0's
        first, ``TendonGeometry`` order): with ``control="tension"`` the input ``tensions``
        [N] (a negative one is slack: 0); with ``control="displacement"`` the input
        ``motor_positions`` [m], the tendon taken up by its motor from just taut at rest, the
        tension then k e + b dL/dt (dL/dt the path's rate; the motor's own speed is not an
        input) while the stretch e = L(q) - L_rest + x > 0, and 0 when slack
        (``routing.stiffness``, ``routing.damping``). Outputs: ``generalized_force`` (nq) [N m,
        N] for the plant's ``tau``, after capstan friction hole by hole; the motor-side
        ``tensions`` [N] (load cells) and ``motor_positions`` [m] (encoders; under tension
        control where the motor has gone, x = L_rest - L + t / k); the routed
        ``path_lengths`` [m]; the ``anchor_tensions`` [N] at each tendon's last disk. A
        non-finite input raises ``SimulationError`` naming the port."""

        def _construct(
            self,
            model: PccModel,
            routing: TendonRouting = TendonRouting(),
            control: str = "tension",
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            require_choice("control", control, CONTROL_MODES)
            self.model, self.control = model, control
            self.geometry = TendonGeometry(model, routing)
            self.routing = self.geometry.routing  # the geometry's own copy
            n, nt = model.nq, self.geometry.num_tendons
            self._state = self.DeclareVectorInputPort("state", 2 * n)
            self._command = self.DeclareVectorInputPort(COMMAND_PORTS[control], nt)
            self._memo = None
            self._mode = CONTROL_MODES.index(control)
            for name, size in (
                ("generalized_force", n),
                ("tensions", nt),
                ("motor_positions", nt),
                ("path_lengths", nt),
                ("anchor_tensions", nt),
            ):
                self.DeclareVectorOutputPort(
                    name, size, lambda c, o, name=name: o.SetFromVector(self._evaluate(c)[name])
                )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.routing, other.control, converter=converter)

        def _evaluate(self, context):
            x = self._state.Eval(context)
            command = self._command.Eval(context)
            if T != float or not math.isfinite(x.sum() + command.sum()):
                for port, value in ((self._state, x), (self._command, command)):
                    if not all_finite(value):
                        raise system_error(
                            self, f"input '{port.get_name()}' is not finite", context
                        )
            if T == float:
                key = (x.tobytes(), command.tobytes())
                if self._memo is not None and self._memo[0] == key:
                    return self._memo[1]
                force, lengths, tensions, anchors = self.geometry.forces(x, command, self._mode)
                out = {"generalized_force": force, "tensions": tensions}
                out["anchor_tensions"], out["path_lengths"] = anchors, lengths
            else:
                n = self.model.nq
                out = self.geometry.evaluate(x[:n], x[n:], command, self.control)
                out["path_lengths"] = out["lengths"]
            if self.control == "displacement":
                out["motor_positions"] = command
            else:
                out["motor_positions"] = (
                    self.geometry.rest_lengths
                    - out["path_lengths"]
                    + out["tensions"] / self.routing.stiffness
                )
            if T == float:
                self._memo = (key, out)
            return out

    return Impl


TendonActuation = TendonActuation_[None]

__all__ = ["COMMAND_PORTS", "TendonActuation", "TendonActuation_"]
