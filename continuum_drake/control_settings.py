"""Settings of the model-based controllers (``continuum_drake.control``; docs/control.md):
``AdaptiveParams``, ``MpcParams`` and the pressure or tension laws a slave can run (``LAWS``).
Their own module, so that the slaves' configurations (OctArm and Tendril) can hold them
without importing the controllers."""

from dataclasses import dataclass
from typing import Optional

from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
    require_time,
)


@dataclass
class AdaptiveParams:
    """Settings of ``AdaptiveFeedforward``: the estimator's memory, its filter and its bounds."""

    memory: float = 10.0
    """Forgetting time of the recursive least squares [s]: a sample's weight falls by e in it."""
    filter_time: float = 0.02
    """Time constant of the first-order low-pass on both sides of the regression [s] (the
    acceleration is the derivative of the filtered rate: no differentiated noise)."""
    initial_variance: float = 1.0
    """Prior variance of every scale estimate (1: the model's value)."""
    min_scale: float = 0.25
    """An estimated mass or stiffness below this times the model's has diverged."""
    max_scale: float = 4.0
    """An estimated mass or stiffness above this times the model's has diverged."""
    max_step_fraction: float = 0.02
    """The correction changes by at most this fraction of the inputs' range (p_max for a
    muscle) per update."""
    force_scale: float = 1.0
    """The generalized force [N m] the regression is measured in: about the largest spring
    force of the robot's sections (1 for the OctArm; 0.01 for the Tendril,
    ``tendons.TendrilConfig``'s default), so that ``initial_variance`` means the same on
    both."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_time("memory", self.memory)
        require_time("filter_time", self.filter_time)
        names = ("initial_variance", "min_scale", "max_scale", "max_step_fraction", "force_scale")
        for name in names:
            require_positive(name, getattr(self, name))
        if not self.min_scale < 1.0 < self.max_scale:
            raise ValueError(
                f"min_scale < 1 < max_scale is needed, got {self.min_scale!r} and "
                f"{self.max_scale!r}"
            )
        if self.max_step_fraction > 1.0:
            raise ValueError(f"max_step_fraction must be at most 1, got {self.max_step_fraction!r}")


@dataclass
class MpcParams:
    """Settings of ``control.PredictiveController``: horizon, weights, limits and solver."""

    horizon: int = 10
    """Prediction steps."""
    step: float = 0.005
    """Prediction step [s] (the horizon is horizon x step ahead)."""
    moves: int = 4
    """Distinct pressure vectors over the horizon (move blocking): held for 1, 2, 4, ... steps,
    the last to the horizon's end. Fewer moves, a smaller QP."""
    target: str = "section"
    """What it tracks: "section" (each section's U, V, s of the command) or "tip" (the tip
    position of the command's constant-curvature shape)."""
    bend_weight: float = 1.0
    """Weight of a bend error [1/rad^2] (target "section")."""
    axial_weight: float = 1.0
    """Weight of an arc-length error, relative to the section's length [1] (target "section")."""
    tip_weight: float = 100.0
    """Weight of a tip position error [1/m^2] (target "tip")."""
    effort_weight: float = 1e-4
    """Weight of a pressure's departure from the pressures holding the command, over p_max."""
    terminal_weight: float = 5.0
    """The last step's tracking weight, times the others'."""
    max_pressure_rate: float = 2.0e7
    """The OctArm's pressures change by at most this [Pa/s] (the regulators' slew: 0 to p_max in
    27 ms)."""
    max_tension_rate: float = 1000.0
    """A Tendril's tensions change by at most this [N/s] (0 to 40 N in 40 ms)."""
    solver: str = "osqp"
    """The QP solver: "osqp" or "clarabel" (both shipped with Drake)."""
    max_iterations: int = 4000
    """The solver's iteration limit; a solve that reaches it has failed."""
    deadline: Optional[float] = None
    """An update (linearisation, condensing and solve) slower than this [s] (wall clock) is
    late, and its result is not used; None: no deadline (simulations, whose solves take what
    they take). Real-time runs set it to the controller period."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_int("horizon", self.horizon, 1, 100)
        require_int("moves", self.moves, 1, self.horizon)
        require_time("step", self.step)
        require_choice("target", self.target, ("section", "tip"))
        require_choice("solver", self.solver, MPC_SOLVERS)
        for name in ("bend_weight", "axial_weight", "tip_weight"):
            require_nonnegative(name, getattr(self, name))
        require_positive("effort_weight", self.effort_weight)  # keeps the QP strictly convex
        require_positive("terminal_weight", self.terminal_weight)
        require_positive("max_pressure_rate", self.max_pressure_rate)
        require_positive("max_tension_rate", self.max_tension_rate)
        require_int("max_iterations", self.max_iterations, 1, 1_000_000)
        if self.deadline is not None:
            require_time("deadline", self.deadline)


MPC_SOLVERS = ("osqp", "clarabel")
"""``MpcParams.solver``'s choices."""

LAWS = ("pd", "mpc")
"""``SlaveControllerParams.law``'s choices."""


__all__ = ["LAWS", "MPC_SOLVERS", "AdaptiveParams", "MpcParams"]
