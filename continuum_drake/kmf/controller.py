"""Kinematic-Model-Free control (Ch. 4.2; Kormushev et al.), adapted to the OctArm.

Primitives (eq. 4.10) are held for d_p = 1 s. The memory stores each executed primitive with
the tip position where it started and the displacement it produced; a new primitive is the
weighted affine combination of the k nearest remembered primitives (by start position) whose
displacements combine to the desired one (eq. 4.12-4.17). Erratum (docs/errata.md): eq.
4.13-4.14 print the ones as a first *column* of A_1 and A_2; they are read here as a first
*row* of A_2 with a leading 1 in b_2, so the weights sum to one and the prediction is exact for
a plant that is locally affine in its primitives.
"""

import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, Context, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem
from scipy.spatial import cKDTree

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.params import P_MAX, P_REST
from continuum_drake.validation import (
    LENGTH_RANGE,
    require,
    require_between,
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
    require_time,
)

MAX_COORDINATE = 1e6
"""Largest |entry| [m] of a position or displacement ``KmfMemory`` accepts (far beyond any
workspace; it keeps every prediction finite)."""


def _vector(name, value, size, limit=None):
    """``value`` as a finite float vector of ``size`` entries (each within +-``limit``);
    ``ValueError`` naming ``name`` otherwise."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r:.100}") from None
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {array.shape}")
    if np.asarray(value).dtype.kind == "b" or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {size} finite numbers, got {array}")
    if limit is not None and np.any(np.abs(array) > limit):
        raise ValueError(f"{name} must have entries within +-{limit:g}, got {array}")
    return array


class KmfMemory:
    """Executed primitives: start position (3), primitive (n), measured displacement (3).

    ``predict`` uses a KD-tree over the start positions (rebuilt lazily after additions), so a
    prediction stays fast as the memory grows. ``forget_mispredicting`` implements memory
    management (5.1.4): primitives whose neighbourhood keeps mispredicting lose weight.

    The data are read-only arrays that are never changed in place: ``add`` and
    ``forget_mispredicting`` bind new arrays, so ``copy()`` is a cheap snapshot (it shares the
    arrays and the KD-tree) that later changes of either object do not reach. This is what
    lets ``KmfController`` keep its memory in the Context at the cost of one O(size) append
    per primitive instead of a deep copy of the whole memory at every update.

    Arguments are validated (``ValueError`` naming the argument): ``num_primitives`` an integer
    in [1, 10000], ``weight_scale`` [m] a finite number > 0; positions and displacements are
    finite 3-vectors within +-``MAX_COORDINATE`` m, primitives finite n-vectors, ``k`` an
    integer >= 1 (more than the memory holds uses all of it). A prediction is always finite.
    """

    def __init__(self, num_primitives, weight_scale=0.02, dimension=3):
        require_int("num_primitives", num_primitives, 1, 10000)
        require_positive("weight_scale [m]", weight_scale)
        require_int("dimension", dimension, 1, 100)
        self.n = int(num_primitives)
        self.weight_scale = float(weight_scale)
        self.dimension = m = int(dimension)
        """Size of a task position (3: the tip; more for tasks that add, e.g., a view)."""
        self._starts = _frozen(np.empty((0, m)))
        self._primitives = _frozen(np.empty((0, self.n)))
        self._displacements = _frozen(np.empty((0, m)))
        self._trust = _frozen(np.empty(0))
        self._tree = None

    def __len__(self):
        return len(self._trust)

    def copy(self) -> "KmfMemory":
        """An independent snapshot sharing the (immutable) arrays: O(1)."""
        other = object.__new__(KmfMemory)
        other.__dict__.update(self.__dict__)
        return other

    @property
    def starts(self) -> np.ndarray:
        """(size, 3) start positions [m] (read-only)."""
        return self._starts

    @property
    def primitives(self) -> np.ndarray:
        """(size, n) primitives [Pa/s] (read-only)."""
        return self._primitives

    @property
    def displacements(self) -> np.ndarray:
        """(size, 3) measured displacements [m] (read-only)."""
        return self._displacements

    @property
    def trust(self) -> np.ndarray:
        """(size,) weights in (0, 1] lowered by ``forget_mispredicting`` (read-only)."""
        return self._trust

    def add(
        self, start: Sequence[float], primitive: Sequence[float], displacement: Sequence[float]
    ) -> None:
        """Remember that ``primitive`` (n) [Pa/s], started at ``start`` (3) [m], moved the tip by
        ``displacement`` (3) [m]."""
        start = _vector("add: start", start, self.dimension, MAX_COORDINATE)
        primitive = _vector("add: primitive", primitive, self.n)
        displacement = _vector("add: displacement", displacement, self.dimension, MAX_COORDINATE)
        self._starts = _frozen(np.vstack([self._starts, start]))
        self._primitives = _frozen(np.vstack([self._primitives, primitive]))
        self._displacements = _frozen(np.vstack([self._displacements, displacement]))
        self._trust = _frozen(np.append(self._trust, 1.0))
        self._tree = None

    def _neighbours(self, position, k):
        require_int("k", k, 1)
        if self._tree is None:
            self._tree = cKDTree(self._starts)
        k = min(int(k), len(self))
        distances, index = self._tree.query(position, k=k)
        return np.atleast_1d(distances), np.atleast_1d(index)

    def predict(
        self, position: Sequence[float], desired_displacement: Sequence[float], k: int = 10
    ) -> np.ndarray:
        """Primitive expected to move the tip from ``position`` by ``desired_displacement``.

        Weighted least squares over the k nearest primitives (eq. 4.12-4.17, first-row reading):
        minimise |x| subject to [1 ... 1; D] W x = [1; b_2] in the least-squares sense, with
        W = diag(w_i), w_i = trust_i exp(-(r_i / weight_scale)^2); the primitive is P W x.
        ``position`` and ``desired_displacement`` are finite 3-vectors [m], ``k`` an integer >= 1.
        """
        position = _vector("position", position, self.dimension, MAX_COORDINATE)
        desired = _vector(
            "desired_displacement", desired_displacement, self.dimension, MAX_COORDINATE
        )
        require_int("k", k, 1)
        if len(self) == 0:
            raise ValueError("the memory is empty: explore first")
        distances, index = self._neighbours(position, k)
        trust = self._trust[index]
        w = trust * np.exp(-((distances / self.weight_scale) ** 2)) + 1e-12
        A2 = np.vstack([np.ones(len(index)), self._displacements[index].T]) * w
        b2 = np.concatenate([[1.0], desired])
        x, *_ = np.linalg.lstsq(A2, b2, rcond=None)
        primitive = (self._primitives[index].T * w) @ x
        if not np.all(np.isfinite(primitive)):  # cannot happen for in-range data; never return NaN
            raise ValueError(
                f"predict: no finite primitive moves the tip by desired_displacement={desired} "
                f"from position={position} with this memory"
            )
        return primitive

    def forget_mispredicting(self, position: Sequence[float], k: int, factor: float = 0.5) -> None:
        """Scale by ``factor`` in (0, 1] (default: halve) the trust of the k primitives nearest
        ``position``."""
        position = _vector("position", position, self.dimension, MAX_COORDINATE)
        require_int("k", k, 1)
        require("factor", factor, lambda x: 0 < x <= 1, "a finite number in (0, 1]")
        if len(self):
            _, index = self._neighbours(position, k)
            trust = self._trust.copy()
            trust[index] *= factor  # the k nearest are distinct
            self._trust = _frozen(trust)


def _frozen(array):
    array.setflags(write=False)
    return array


# ------------------------------------------------------------------ mappings (4.2.4)
MAPPINGS = ("3dof", "4dof", "6dof", "9dof")


def mapping_matrix(mapping: str, num_sections: int = 3) -> np.ndarray:
    """(3N, n) matrix from the KMF primitive to per-section (tau_u, tau_v, tau_s).

    3dof: all sections the same (eq. 4.24); 4dof: base and middle joined, no extension
    (eq. 4.25); 6dof: every section, no extension (eq. 4.26); 9dof: every section's u, v, s.
    ``num_sections`` is an integer in [1, 1000] (at least 2 for 4dof, which joins the sections
    before the last).
    """
    require_choice("mapping", mapping, MAPPINGS)
    require_int("num_sections", num_sections, 2 if mapping == "4dof" else 1, 1000)
    N = int(num_sections)
    if mapping == "3dof":
        return np.tile(np.eye(3), (N, 1))
    if mapping == "4dof":
        M = np.zeros((3 * N, 4))
        for i in range(N):
            j = 0 if i < N - 1 else 2
            M[3 * i, j], M[3 * i + 1, j + 1] = 1.0, 1.0
        return M
    if mapping == "6dof":
        M = np.zeros((3 * N, 2 * N))
        for i in range(N):
            M[3 * i, 2 * i], M[3 * i + 1, 2 * i + 1] = 1.0, 1.0
        return M
    if mapping == "9dof":
        return np.eye(3 * N)
    raise ValueError(f"mapping must be one of {MAPPINGS}, got {mapping!r}")


@dataclass
class IntegratorParams:
    """Primitive integration into muscle pressures (eq. 4.21-4.23)."""

    p_min: float = 0.0
    """Lowest pressure [Pa]."""
    p_max: float = P_MAX
    """Highest pressure [Pa]."""
    p_start: float = P_REST
    """Initial pressure of every muscle [Pa] (mid range: the sections at mid length, 4.2.4.2)."""
    max_pair_difference: float = 0.3e6
    """Dynamic saturation (4.3.1): muscles 2 and 3 of a section differ by at most this [Pa]."""

    def __post_init__(self):
        require_fields(self)
        require_nonnegative("p_min", self.p_min)
        require(
            "p_start",
            self.p_start,
            lambda x: x > self.p_min,
            f"a finite number > p_min ({self.p_min}) [Pa]",
        )
        require(
            "p_max",
            self.p_max,
            lambda x: x > self.p_start,
            f"a finite number > p_start ({self.p_start}) [Pa]",
        )
        require_positive("max_pair_difference", self.max_pair_difference)


def saturate_pressures(p: np.ndarray, params: IntegratorParams = IntegratorParams()) -> np.ndarray:
    """(3N,) pressures [Pa] limited to [p_min, p_max], then muscles 2 and 3 of each section kept
    within ``max_pair_difference`` of each other about their mean (dynamic saturation, 4.3.1)."""
    p = np.clip(p, params.p_min, params.p_max).reshape(-1, 3)
    gap = params.max_pair_difference
    mid = 0.5 * (p[:, 1] + p[:, 2])
    diff = np.clip(p[:, 1] - p[:, 2], -gap, gap)
    p[:, 1], p[:, 2] = mid + diff / 2, mid - diff / 2
    return p.ravel()


@TemplateSystem.define("PrimitiveIntegrator_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def PrimitiveIntegrator_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Integrates the KMF primitive into the 3N muscle pressures (eq. 4.21-4.23).

        .. pydrake_system::

            name: PrimitiveIntegrator
            input_ports:
            - primitive
            output_ports:
            - pressures

        ``primitive`` (n) is mapped to per-section (tau_u, tau_v, tau_s) by ``mapping_matrix``;
        every 1/rate s each section's pressures grow by dt (tau_s - d tau_v, tau_s + d tau_v / 2 +
        sqrt(3) d tau_u / 2, tau_s + d tau_v / 2 - sqrt(3) d tau_u / 2) [Pa/s] with d the section's
        muscle radius, are limited to [p_min, p_max], and muscles 2 and 3 are kept within
        ``max_pair_difference`` of each other (dynamic saturation, 4.3.1). The pressures are the
        system's one discrete-state group, ``pressures_state`` (its index).

        Scalar-templated (float, AutoDiffXd) so that a diagram holding it supports ``Clone()``
        (Drake clones a double system through AutoDiffXd and back).
        """

        def _construct(
            self, sections, mapping, params=IntegratorParams(), rate=100.0, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            require_positive("rate", rate)
            self.sections, self.mapping, self.rate = list(sections), mapping, float(rate)
            self.M = mapping_matrix(mapping, len(sections))
            self.params = params
            self.dt = 1.0 / rate
            N = len(sections)
            self.N = N
            # Eq. 4.21-4.23 is the tendon Jacobian applied to (tau_u, tau_v, tau_s).
            self._rate_map = block_tendon_jacobian([sec.d for sec in sections]) @ self.M
            self._primitive = self.DeclareVectorInputPort("primitive", self.M.shape[1])
            self.pressures_state = self.DeclareDiscreteState(
                BasicVector_[T](np.full(3 * N, params.p_start))
            )
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
            self.DeclareStateOutputPort("pressures", self.pressures_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.sections, other.mapping, other.params, other.rate, converter=converter
            )

        def _update(self, context, discrete_state):
            tau = self._primitive.Eval(context)
            if not all_finite(tau):
                raise ValueError("PrimitiveIntegrator input port 'primitive' is not finite")
            p = context.get_discrete_state(self.pressures_state).CopyToVector() + self.dt * (
                self._rate_map @ tau
            )
            discrete_state.get_mutable_vector(self.pressures_state).SetFromVector(
                saturate_pressures(p, self.params)
            )

    return Impl


PrimitiveIntegrator = PrimitiveIntegrator_[None]
"""``PrimitiveIntegrator_[float]``: ``PrimitiveIntegrator(sections, mapping, params, rate)``."""


@dataclass
class KmfParams:
    """KMF controller settings (4.2, 4.2.5)."""

    primitive_duration: float = 1.0
    """d_p [s] (eq. 4.10)."""
    k: int = 12
    """Nearest primitives used by a prediction."""
    step: float = 0.04
    """Largest desired displacement per primitive [m] (a bounded step towards the goal)."""
    reach_radius: float = 0.02
    """A goal is reached within this distance [m] (4.2.5)."""
    explore_primitives: int = 12
    """Random primitives at the start."""
    explore_magnitude: float = 0.02e6
    """Size of an exploratory primitive [Pa/s per unit] (uniform in +-magnitude)."""
    max_primitive: float = 0.05e6
    """Largest primitive component [Pa/s]."""
    mispredict_threshold: float = 0.03
    """Re-explore when the displacement misses its prediction by more than this [m]."""
    settle_time: float = 1.0
    """Pause after reaching a goal, to settle [s] (4.2.5)."""
    next_goal_pause: float = 2.0
    """Pause before the next goal [s] (4.2.5)."""
    seed: int = 0
    """Seed of the exploratory primitives' random generator, an integer >= 0."""

    def __post_init__(self):
        require_fields(self)
        for name in ("explore_magnitude", "max_primitive", "mispredict_threshold"):
            require_positive(name, getattr(self, name))
        require_time("primitive_duration", self.primitive_duration)
        require_between("step", self.step, *LENGTH_RANGE, "m")
        require_between("reach_radius", self.reach_radius, *LENGTH_RANGE, "m")
        require_int("k", self.k, 1)
        require_int("explore_primitives", self.explore_primitives, 0)
        require_time("settle_time", self.settle_time, zero=True)
        require_time("next_goal_pause", self.next_goal_pause, zero=True)
        require_int("seed", self.seed, 0)


@dataclass(frozen=True)
class KmfState:
    """Everything ``KmfController`` remembers: one abstract-state value of its Context.

    Immutable: an update builds a new record (``dataclasses.replace``) that shares the
    unchanged arrays, memory data and log entries with the previous one, so ``copy.deepcopy``,
    which Drake applies whenever it copies abstract state (new contexts, ``Clone``, every
    unrestricted update), returns the record itself: O(1) however large the memory grows.
    Its arrays are read-only; do not modify ``memory`` or ``rng_state`` in place
    (``KmfController.memory`` hands out a copy).
    """

    primitive: np.ndarray
    """Primitive being executed (n) [Pa/s]."""
    start: np.ndarray | None
    """Tip [m] where it started; None when it will not be recorded."""
    predicted: np.ndarray | None
    """Displacement [m] the memory predicted for it; None for an exploration."""
    goal: int
    """Index of the goal being approached (G when done)."""
    explore_left: int
    """Exploratory primitives still to execute."""
    pause_until: float
    """No new primitive before this time [s] (settling at a reached goal)."""
    memory: KmfMemory
    """Executed primitives."""
    rng_state: dict
    """``bit_generator.state`` of the numpy Generator that draws the exploratory primitives."""
    explorations: int = 0
    """Exploratory primitives executed so far."""
    log: tuple = ()
    """(time [s], tip [m], goal index, primitive [Pa/s], explored) per primitive started."""

    def __deepcopy__(self, memo):
        return self


@TemplateSystem.define("KmfController_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def KmfController_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The KMF controller: every d_p seconds reads the tip and outputs the next primitive.

        .. pydrake_system::

            name: KmfController
            input_ports:
            - tip_position
            output_ports:
            - primitive
            - goal_index

        ``tip_position`` (3) [m] in the camera frame (NaN or missing marks no measurement: the
        controller then holds still). ``goals`` is the path (G, 3). A task of m coordinates
        (``goals`` (G, m); ``tip_position`` then m, e.g. the tip and where a target sits in its
        view) runs the same way in m dimensions. ``primitive`` (n) [Pa/s];
        ``goal_index`` the goal being approached (G when done).

        All of the controller's state, including its memory, the state of the random
        generator of the exploratory primitives (seeded by ``params.seed``) and its log, is one
        abstract-state value of the Context (a ``KmfState``, group ``state_index``): two
        simulators of one diagram, or of its ``Clone()``, run the same and do not interfere.
        Read it with ``state``, ``memory``, ``explorations`` and ``log``, each given the
        controller's own context (``controller.GetMyContextFromRoot(root_context)``).

        Scalar-templated (float, AutoDiffXd) so that a diagram holding it supports ``Clone()``
        (Drake clones a double system through AutoDiffXd and back); it runs in float.
        """

        def _construct(self, num_primitives, goals, params=KmfParams(), scale=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.params = params
            # Per-component size of a primitive (bending components need 1/d more pressure rate
            # than extension ones for a comparable motion, eq. 4.21-4.23).
            self.scale = (
                np.ones(int(num_primitives)) if scale is None else np.asarray(scale, dtype=float)
            )
            self.goals = np.asarray(goals, dtype=float)
            if self.goals.ndim != 2 or self.goals.shape[1] < 1:
                raise ValueError("goals must be a (G, m) array [m] (m = 3: tip positions)")
            self.n = int(num_primitives)
            self.dimension = self.goals.shape[1]
            self._tip = self.DeclareVectorInputPort("tip_position", self.dimension)
            self._rest = _frozen(np.zeros(self.n))
            self.state_index = self.DeclareAbstractState(
                AbstractValue.Make(
                    KmfState(
                        primitive=self._rest,
                        start=None,
                        predicted=None,
                        goal=0,
                        explore_left=params.explore_primitives,
                        pause_until=0.0,
                        memory=KmfMemory(self.n, dimension=self.dimension),
                        rng_state=np.random.default_rng(params.seed).bit_generator.state,
                    )
                )
            )
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                params.primitive_duration, 0.0, self._update
            )
            state_only = {self.abstract_state_ticket(self.state_index)}
            self.DeclareVectorOutputPort(
                "primitive", self.n, self._calc_primitive, prerequisites_of_calc=state_only
            )
            self.DeclareVectorOutputPort(
                "goal_index", 1, self._calc_goal, prerequisites_of_calc=state_only
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.n, other.goals, other.params, other.scale, converter=converter
            )

        # ---------------------------------------------------------------- state accessors
        def state(self, context: Context) -> KmfState:
            """The ``KmfState`` in the controller's ``context`` (read-only)."""
            return context.get_abstract_state(self.state_index).get_value()

        def memory(self, context: Context) -> KmfMemory:
            """A copy of the ``KmfMemory`` in the controller's ``context`` (cheap, O(1))."""
            return self.state(context).memory.copy()

        def explorations(self, context: Context) -> int:
            """Number of exploratory primitives executed in ``context``'s run."""
            return self.state(context).explorations

        def log(self, context: Context) -> list[tuple[float, np.ndarray, int, np.ndarray, bool]]:
            """[(time [s], tip [m], goal index, primitive [Pa/s], explored)], one per primitive
            started in ``context``'s run, oldest first."""
            return list(self.state(context).log)

        # ---------------------------------------------------------------- Drake callbacks
        def _calc_primitive(self, context, output):
            output.SetFromVector(self.state(context).primitive)

        def _calc_goal(self, context, output):
            output.SetFromVector([self.state(context).goal])

        def _random_primitive(self, rng_state):
            """(primitive, next rng_state): the next draw of the generator in ``rng_state``."""
            rng = np.random.default_rng(0)  # any seed: the state is replaced next
            rng.bit_generator.state = rng_state
            primitive = rng.uniform(-1.0, 1.0, self.n) * self.params.explore_magnitude * self.scale
            return primitive, rng.bit_generator.state

        def _update(self, context, state):
            p = self.params
            t = context.get_time()
            s = self.state(context)
            tip = _frozen(values(self._tip.Eval(context)))
            seen = bool(np.all(np.isfinite(tip)))
            memory, explore_left = s.memory, s.explore_left
            # Record the primitive that just ended.
            if s.start is not None and seen:
                displacement = tip - s.start
                memory = memory.copy()
                memory.add(s.start, s.primitive, displacement)
                if (
                    s.predicted is not None
                    and np.linalg.norm(displacement - s.predicted) > p.mispredict_threshold
                ):
                    memory.forget_mispredicting(s.start, p.k)
                    explore_left += 1  # prediction failed here: explore locally again
            s = replace(
                s,
                primitive=self._rest,
                start=None,
                predicted=None,
                memory=memory,
                explore_left=explore_left,
            )
            mutable = state.get_mutable_abstract_state(self.state_index)
            if not seen or s.goal >= len(self.goals) or t < s.pause_until:
                mutable.set_value(s)
                return
            to_goal = self.goals[s.goal] - tip
            distance = np.linalg.norm(to_goal)
            if distance <= p.reach_radius and s.explore_left == 0:
                mutable.set_value(
                    replace(s, goal=s.goal + 1, pause_until=t + p.settle_time + p.next_goal_pause)
                )
                return
            explored = s.explore_left > 0 or len(memory) < self.n + 1
            rng_state, explorations, predicted = s.rng_state, s.explorations, None
            if explored:
                primitive, rng_state = self._random_primitive(rng_state)
                explore_left = max(0, s.explore_left - 1)
                explorations += 1
            else:
                desired = to_goal if distance <= p.step else to_goal * (p.step / distance)
                primitive = memory.predict(tip, desired, p.k)
                predicted = _frozen(desired)
            primitive = _frozen(
                np.clip(primitive, -p.max_primitive * self.scale, p.max_primitive * self.scale)
            )
            mutable.set_value(
                replace(
                    s,
                    primitive=primitive,
                    start=tip,
                    predicted=predicted,
                    explore_left=explore_left,
                    rng_state=rng_state,
                    explorations=explorations,
                    log=s.log + ((t, tip, s.goal, primitive, explored),),
                )
            )

    return Impl


KmfController = KmfController_[None]
"""``KmfController_[float]``: ``KmfController(num_primitives, goals, params, scale)``."""
