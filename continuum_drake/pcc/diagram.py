"""A torque source driving a PCC robot: ``StepTorques``, ``MakePccDiagram`` and the project's
default integrator for the stiff plant (``default_simulator_config``).

The plant is stiff (at the straight pose of Table 3.1's model the linearisation has eigenvalues
down to about -3100 1/s from the heavy damping of the light segments, against slow modes near
-6 +- 8j 1/s), so explicit Runge-Kutta methods are stability-limited to sub-millisecond steps.
The default is Drake's L-stable, error-controlled ``radau3`` at accuracy 3e-4 with steps of at
most 50 ms; ``make bench`` checks it against runge_kutta3 at accuracy 1e-8
(``pcc_rtf_2section_max_error_rad``). Sample a run from its dense output
(``simulation.run_diagram(..., dense_output=True)``) rather than with a periodic logger, whose
publish events would end a step every period.
"""

import sys

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_, System
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, Scalar
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.plant import PccPlant
from continuum_drake.validation import require, require_choice, require_vector

PLANTS = ("pcc", "multibody")
"""``MakePccDiagram``'s plants: ``PccPlant`` or Drake's MultibodyPlant of the same robot."""


def default_simulator_config() -> SimulatorConfig:
    """radau3, error-controlled at accuracy 3e-4, steps of at most 50 ms (see the module
    docstring)."""
    return SimulatorConfig(
        integration_scheme="radau3", accuracy=3e-4, max_step_size=0.05, use_error_control=True
    )


@TemplateSystem.define("StepTorques_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def StepTorques_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Generalized forces that switch on at ``step_time``: gain + amplitude sin(omega t
        + phase), per coordinate (the u_5(t) inputs of Table 3.2).

        .. pydrake_system::

            name: StepTorques
            output_ports:
            - tau

        ``tau`` (nq) [N m on joints, N on arc lengths]; zero before ``step_time`` [s].
        """

        def _construct(
            self, gain, amplitude=None, omega=None, phase=None, step_time=5.0, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(
                gain=gain, amplitude=amplitude, omega=omega, phase=phase, step_time=step_time
            )
            gain = np.asarray(gain, dtype=float)
            fill = lambda x: np.zeros_like(gain) if x is None else np.asarray(x, dtype=float)  # noqa: E731
            amplitude, omega, phase = fill(amplitude), fill(omega), fill(phase)
            for name, x in (
                ("gain", gain),
                ("amplitude", amplitude),
                ("omega", omega),
                ("phase", phase),
            ):
                if gain.ndim != 1 or x.shape != gain.shape:
                    raise ValueError(f"{name} must be a vector of length {gain.size}")
                require_vector(name, x)
            require("step_time", step_time)
            self._gain, self._amplitude, self._omega, self._phase = gain, amplitude, omega, phase
            self.step_time = float(step_time)
            self._sinusoidal = bool(np.any(amplitude))
            self.DeclareVectorOutputPort("tau", BasicVector_[T](gain.size), self._calc)

        def value(self, t: Scalar) -> np.ndarray:
            """tau(t) (t [s])."""
            if t < self.step_time:
                return np.zeros_like(self._gain)
            if not self._sinusoidal:
                return self._gain
            return self._gain + self._amplitude * np.sin(self._omega * t + self._phase)

        def _calc(self, context, output):
            output.SetFromVector(self.value(context.get_time()))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


StepTorques = StepTorques_[None]


def MakePccDiagram(
    model: PccModel, torques: System, plant: str = "pcc", dynamics: str = "compiled"
) -> Diagram:
    """Diagram "pcc_step_response": ``torques`` (a system with one nq output, e.g.
    ``StepTorques``, named "input") -> the robot (named "plant": ``PccPlant(model, dynamics)``, or
    with ``plant="multibody"`` ``multibody_chain.make_multibody_diagram(model)``). Exported output
    ports: ``tau`` (nq) and ``state`` ([q, qd], 2 nq)."""
    require_choice("plant", plant, PLANTS)
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("input", torques)
    if plant == "pcc":
        system = builder.AddNamedSystem("plant", PccPlant(model, dynamics))
    else:
        from continuum_drake.pcc.multibody_chain import make_multibody_diagram

        system = builder.AddNamedSystem("plant", make_multibody_diagram(model)[0])
    builder.Connect(source.get_output_port(0), system.GetInputPort("tau"))
    builder.ExportOutput(source.get_output_port(0), "tau")
    builder.ExportOutput(system.GetOutputPort("state"), "state")
    diagram = builder.Build()
    diagram.set_name("pcc_step_response")
    return diagram
