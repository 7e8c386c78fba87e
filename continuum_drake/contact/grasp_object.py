"""``GraspObject``: a rigid object that slides along a fixed axis (its own), pushed by the
robot's contact (``BodyContact``'s ``obstacle_forces``), its weight and a pull: what a whole-arm
grasp holds (docs/contact.md)."""

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from continuum_drake.errors import system_error
from continuum_drake.validation import require_positive, require_vector


class GraspObject(LeafSystem):
    """An object of ``mass`` [kg] that translates along the unit ``axis`` (base frame) only.

    .. pydrake_system::

        name: GraspObject
        input_ports:
        - contact_force
        - friction_slope
        - pull
        output_ports:
        - obstacle_state
        - axial_state

    Discrete state [s, sdot]: its displacement along ``axis`` [m] and rate [m/s], updated every
    ``time_step`` [s] by a linearly implicit Euler step of m sdd = a . (f_c + m g) + pull,
    with f_c ``contact_force`` (3, [N], the robot's force on it), g ``gravity`` (3 [m/s^2]) and
    ``pull`` (1 [N] along ``axis``): sdot+ = sdot + h F / (m + h c), c the contact's
    ``friction_slope`` [N s/m] (the regularised friction's slope: the step stays stable however
    stiff the friction), s+ = s + h sdot+. ``obstacle_state`` (6) is [s a; sdot a] for
    ``BodyContact``'s ``obstacle_state``; ``axial_state`` (2) is [s, sdot]. A non-finite input
    raises ``SimulationError`` naming the port."""

    def __init__(
        self,
        axis: np.ndarray,
        mass: float,
        gravity: np.ndarray = np.zeros(3),
        time_step: float = 0.002,
    ) -> None:
        LeafSystem.__init__(self)
        axis = np.asarray(require_vector("axis", axis, 3), dtype=float)
        if not np.isclose(np.linalg.norm(axis), 1.0):
            raise ValueError(f"axis must be a unit 3-vector, got {axis.tolist()}")
        require_positive("mass", mass)
        require_positive("time_step", time_step)
        self.axis, self.mass, self.time_step = axis, float(mass), float(time_step)
        self.gravity = np.asarray(require_vector("gravity", gravity, 3), dtype=float)
        self._inputs = {
            name: self.DeclareVectorInputPort(name, size)
            for name, size in (("contact_force", 3), ("friction_slope", 1), ("pull", 1))
        }
        self._x = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "obstacle_state", 6, self._calc_obstacle_state, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "axial_state",
            2,
            lambda context, out: out.SetFromVector(context.get_discrete_state(self._x).value()),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _calc_obstacle_state(self, context: Context, out: BasicVector) -> None:
        s, sdot = context.get_discrete_state(self._x).value()
        out.SetFromVector(np.concatenate([s * self.axis, sdot * self.axis]))

    def _input(self, context: Context, name: str) -> np.ndarray:
        value = self._inputs[name].Eval(context)
        if not np.all(np.isfinite(value)):
            raise system_error(self, f"input {name!r} is not finite", context, str(value))
        return value

    def _update(self, context: Context, state: DiscreteValues) -> None:
        s, sdot = context.get_discrete_state(self._x).value()
        contact = self._input(context, "contact_force")
        slope = max(0.0, float(self._input(context, "friction_slope")[0]))
        pull = float(self._input(context, "pull")[0])
        force = self.axis @ (contact + self.mass * self.gravity) + pull
        h = self.time_step
        sdot = sdot + h * force / (self.mass + h * slope)
        state.get_mutable_vector(self._x).SetFromVector([s + h * sdot, sdot])


__all__ = ["GraspObject"]
