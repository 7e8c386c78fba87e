"""Actor-critic search for a goal with the Tendril's tip camera (4.1).

The MDP (4.1.1): states are discrete configurations, one value per degree of freedom (a
section's bend angle, and in the spatial problem its bending plane); an action moves one DoF
one step up (+1) or down (-1) or keeps it (0), so there are 3 x (number of DoF) actions.
Transitions are deterministic. A step past a DoF's last value, into a forbidden (virtual
obstacle) state, or through a physical obstacle is invalid: the robot stays and B = 1.

Features (4.1.4) come from the rendered endoscope image of each configuration, computed once
and cached: I_avg, the mean intensity, and S_obj, the goal's share of the image saturated at
1/10 of the frame, both in [0, 1]; Phi(s, a) = [dI_avg, dS_obj, B] (eq. 4.8), the change of
the features from s to the state the action reaches. The optional centring feature (the
dissertation's proposal in 4.1.9 / 5.1.3: the goal's distance from the image centre) adds
dC, with C = 1 - (distance of the goal centroid from the centre) / (half the image diagonal)
when the goal is seen and 0 otherwise.

Rewards (eq. 4.1): -100 for an invalid action, +5 when s' sees the goal and s does not, -5
when s sees it and s' does not, -0.05 for any other move, 0 for staying.

Policy (eq. 4.4, 4.9): pi(a | s) proportional to exp(Phi(s, a)^T theta) for moves and to
S_obj(s) (times C(s) with the centring feature) for the stay actions, whose Phi is 0. Critic
(eq. 4.6): Q_w(s, a) = Phi(s, a)^T w, learned by TD. Learner: Algorithm 2, run for many
independent seeded runs at once (the runs are the leading array axis).
"""

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from continuum_drake.params import TENDRIL, TendrilParams
from continuum_drake.validation import (
    is_integer,
    require,
    require_bool,
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_vector,
)

MAX_STATES = 10000
"""Most states a ``SearchProblem`` may have (each is rendered once when it is built)."""

MAX_STEPS = 1_000_000
"""Most ``actor_critic`` iterations and ``occupancy`` steps (10 x this: iterations x runs)."""

GOAL_SIZE_SATURATION = 0.1
"""S_obj saturates when the goal covers this share of the image (4.1.4)."""

REWARD_INVALID, REWARD_SEE, REWARD_LEAVE, REWARD_MOVE, REWARD_STAY = -100.0, 5.0, -5.0, -0.05, 0.0
"""Eq. 4.1 (staying, which the dissertation does not price, costs nothing)."""


@dataclass(frozen=True)
class Dof:
    """One degree of freedom of the search: a section's ``bend`` angle or bending ``plane``.

    ``values_deg`` are its discrete values [deg] in order; a ``periodic`` DoF wraps from its
    last value to its first (a bending plane), a bounded one does not (a bend).
    """

    name: str
    section: int
    kind: str
    values_deg: tuple
    periodic: bool = False

    def __post_init__(self):
        require_fields(self, skip=("values_deg",))
        if self.kind not in ("bend", "plane"):
            raise ValueError(f"Dof.kind must be 'bend' or 'plane', got {self.kind!r}")
        require_int("Dof.section", self.section, 0)
        try:
            values = require_vector("values_deg", self.values_deg, min_size=2)
        except ValueError:
            raise ValueError(
                f"Dof {self.name!r}: values_deg must hold at least 2 finite angles [deg], "
                f"got {self.values_deg!r:.100}"
            ) from None
        if len(set(values.tolist())) != len(values):
            raise ValueError(
                f"Dof {self.name!r}: values_deg must be distinct, got {self.values_deg!r}"
            )


def image_features(rgb: np.ndarray, goal_min: float = 30) -> tuple[float, float, float]:
    """(I_avg, S_obj, C) of an (H, W, 3) uint8 image.

    Goal pixels are the goal's yellow-white: red above ``goal_min`` with green at least 0.75 of
    red and blue below 0.85 of green, at any shading (the Tendril's cyan spacers have no red,
    the brown obstacles half as much green as red, grey has blue equal to green).
    ``rgb`` is a non-empty (H, W, 3) array of values in [0, 255] (uint8, or any real dtype);
    ``goal_min`` a number in [0, 255]. The three features are in [0, 1].
    """
    try:
        rgb = np.asarray(rgb)
    except ValueError:  # ragged nesting
        raise ValueError(f"rgb must be an (H, W, 3) image, got {rgb!r:.100}") from None
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        raise ValueError(f"rgb must be a non-empty (H, W, 3) image, got shape {rgb.shape}")
    if (
        rgb.dtype.kind not in "uif"
        or not np.all(np.isfinite(rgb))
        or rgb.min() < 0
        or rgb.max() > 255
    ):
        raise ValueError(f"rgb must hold finite values in [0, 255], got dtype {rgb.dtype}")
    require("goal_min", goal_min, lambda x: 0 <= x <= 255, "a finite number in [0, 255]")
    intensity = float(rgb.mean()) / 255.0
    r, g, b = (rgb[:, :, k].astype(float) for k in range(3))
    mask = (r > goal_min) & (g >= 0.75 * r) & (b < 0.85 * g)
    share = float(mask.mean())
    size = min(1.0, share / GOAL_SIZE_SATURATION)
    if not mask.any():
        return intensity, size, 0.0
    h, w = mask.shape
    rows, cols = np.nonzero(mask)
    offset = np.hypot(rows.mean() - (h - 1) / 2, cols.mean() - (w - 1) / 2)
    return intensity, size, float(1.0 - offset / np.hypot(h / 2, w / 2))


class SearchProblem:
    """The search MDP of 4.1 on the rendered Tendril scene.

    Build with ``SearchProblem.planar()`` (15 states, 6 actions) or ``SearchProblem.spatial()``
    (135 states, 12 actions), or from your own ``dofs``. ``obstacles`` are physical
    (``tendril.Box``: rendered, and transitions whose swept configurations touch them are
    invalid); ``forbidden_states`` are virtual obstacles (state indices the robot may not
    enter). ``centre_feature`` adds the centring feature. ``render_in``: where each state's
    image is rendered, once (``search.views.RENDER_PLACES``; "auto" uses a worker process where
    torch's ``triton`` is installed, whose LLVM crashes beside Mesa's).
    """

    def __init__(
        self,
        dofs,
        goal,
        goal_radius=0.08,
        obstacles=(),
        forbidden_states=(),
        centre_feature=False,
        params=TENDRIL,
        camera=None,
        sweep_steps=6,
        render_in="auto",
    ):
        from continuum_drake.search.views import render_in_worker, render_place
        from continuum_drake.tendril import Box, EndoscopeCamera, TendrilScene

        # Every argument is checked before anything is rendered (ValueError naming it).
        require_instance("params", params, TendrilParams)
        if isinstance(dofs, (Dof, str, bytes, dict)) or not hasattr(dofs, "__iter__"):
            raise ValueError(f"dofs must be a non-empty sequence of Dof, got {dofs!r:.100}")
        self.dofs = tuple(dofs)
        if not self.dofs:
            raise ValueError("dofs must be a non-empty sequence of Dof, got none")
        for i, d in enumerate(self.dofs):
            require_instance(f"dofs[{i}]", d, Dof)
        if len({(d.section, d.kind) for d in self.dofs}) != len(self.dofs):
            raise ValueError("dofs must name each (section, kind) at most once")
        sections = {d.section for d in self.dofs}
        if not sections <= set(range(params.num_sections)):
            raise ValueError(
                f"dofs name sections {sorted(sections)}, the robot has {params.num_sections}"
            )
        size = int(np.prod([float(len(d.values_deg)) for d in self.dofs]))
        if size > MAX_STATES:
            raise ValueError(f"dofs give {size} states, more than MAX_STATES = {MAX_STATES}")
        require_vector("goal", goal, 3, accepted="(x, y, z) finite numbers [m]")
        require_positive("goal_radius", goal_radius)
        if isinstance(obstacles, (Box, str, bytes, dict)) or not hasattr(obstacles, "__iter__"):
            raise ValueError(f"obstacles must be a sequence of tendril.Box, got {obstacles!r:.100}")
        for i, box in enumerate(obstacles):
            require_instance(f"obstacles[{i}]", box, Box)
        if isinstance(forbidden_states, (str, bytes, dict)) or not hasattr(
            forbidden_states, "__iter__"
        ):
            raise ValueError(
                "forbidden_states must be a sequence of state indices, got "
                f"{forbidden_states!r:.100}"
            )
        forbidden_states = list(forbidden_states)
        for i, state in enumerate(forbidden_states):
            require_int(f"forbidden_states[{i}]", state, 0, size - 1)
        require_bool("centre_feature", centre_feature)
        if camera is not None:
            require_instance("camera", camera, EndoscopeCamera)
        require_int("sweep_steps", sweep_steps, 1, 1000)
        place = render_place(render_in)

        self.params = params
        self.centre_feature = bool(centre_feature)
        scene_args = {
            "params": params,
            "goal": tuple(float(x) for x in goal),
            "goal_radius": float(goal_radius),
            "obstacles": tuple(obstacles),
            "camera": camera or EndoscopeCamera(),
        }
        self.scene = TendrilScene(**scene_args, render=place == "here")
        """The scene: kinematics and collisions, and the camera when it renders here."""
        self.states = list(itertools.product(*[range(len(d.values_deg)) for d in self.dofs]))
        self._index = {s: i for i, s in enumerate(self.states)}
        self.forbidden = frozenset(int(s) for s in forbidden_states)
        self.action_names = [f"{d.name} {step}" for d in self.dofs for step in ("+", "-", "stay")]
        self.is_stay = np.array([name.endswith("stay") for name in self.action_names])

        qs = [self.joint_positions(s) for s in range(self.num_states)]
        if place == "here":
            self.images = [self.scene.render(q)[0] for q in qs]
        else:
            self.images = render_in_worker(scene_args, qs)
        """Each state's (H, W, 3) uint8 endoscope image."""
        self.state_features = np.array([image_features(rgb) for rgb in self.images])
        """(num_states, 3): I_avg, S_obj, C of each state's image."""
        blocked = {
            s for s in range(self.num_states) if self.scene.in_collision(self.joint_positions(s))
        }
        self.blocked = frozenset(blocked) | self.forbidden
        """States the robot may not occupy (forbidden, or touching an obstacle)."""

        nxt = np.empty((self.num_states, self.num_actions), dtype=int)
        valid = np.zeros((self.num_states, self.num_actions), dtype=bool)
        for s in range(self.num_states):
            for a in range(self.num_actions):
                target = self._step(s, a)
                ok = target is not None and target not in self.blocked
                if ok and target != s and obstacles:
                    ok = not self._sweep_collides(s, target, sweep_steps)
                nxt[s, a], valid[s, a] = (target, True) if ok else (s, False)
        self.next_state, self.valid = nxt, valid
        self._build_tables()

    # ----- construction helpers -------------------------------------------------------------
    @classmethod
    def planar(cls, goal: Sequence[float] = (-0.8, 0.0, 1.0), **kwargs: Any) -> "SearchProblem":
        """4.1.5: proximal bend in {-90, 0, 90} deg, distal in {-180, -90, 0, 90, 180} deg,
        bending in the x-z plane; goal 0.8 m left of (-x) and 1 m above the base."""
        dofs = (
            Dof("proximal", 0, "bend", (-90, 0, 90)),
            Dof("distal", 1, "bend", (-180, -90, 0, 90, 180)),
        )
        return cls(dofs, goal, **kwargs)

    @classmethod
    def spatial(
        cls, goal: Sequence[float] = (-1.0, 0.5, 1.25), goal_radius: float = 0.15, **kwargs: Any
    ) -> "SearchProblem":
        """4.1.6: the planar bends plus bending planes phi_prox, phi_dis in {0, 120, 240} deg
        (periodic); goal at (-1, 0.5, 1.25) m. The goal is larger than the planar one (0.15 m
        radius; it is 1.7 m from the base): at 0.08 m it covers under 1% of every image
        that sees it and theta_2 stays within noise of 0 over 5 runs."""
        dofs = (
            Dof("proximal", 0, "bend", (-90, 0, 90)),
            Dof("proximal plane", 0, "plane", (0, 120, 240), True),
            Dof("distal", 1, "bend", (-180, -90, 0, 90, 180)),
            Dof("distal plane", 1, "plane", (0, 120, 240), True),
        )
        return cls(dofs, goal, goal_radius=goal_radius, **kwargs)

    @classmethod
    def planar_fine(
        cls, goal: Sequence[float] = (-0.8, 0.0, 1.0), **kwargs: Any
    ) -> "SearchProblem":
        """Beyond 4.1.5: the planar problem on a finer grid (proximal {-90, -60, -30, 0} deg,
        distal -180..180 deg in 30 deg steps, 52 states) where six states, several of them
        neighbours, see the goal: the case for the centring feature."""
        dofs = (
            Dof("proximal", 0, "bend", (-90, -60, -30, 0)),
            Dof("distal", 1, "bend", tuple(range(-180, 181, 30))),
        )
        return cls(dofs, goal, **kwargs)

    def view_quality(self) -> np.ndarray:
        """(num_states,) S_obj * C: how well each state sees the goal (0 when it does not)."""
        return self.state_features[:, 1] * self.state_features[:, 2]

    def _step(self, s, a):
        dof, move = divmod(a, 3)
        if move == 2:
            return s
        index = list(self.states[s])
        n = len(self.dofs[dof].values_deg)
        index[dof] += 1 if move == 0 else -1
        if self.dofs[dof].periodic:
            index[dof] %= n
        elif not 0 <= index[dof] < n:
            return None
        return self._index[tuple(index)]

    def _angles(self, s):
        bends = np.zeros(self.params.num_sections)
        phis = np.zeros(self.params.num_sections)
        for dof, i in zip(self.dofs, self.states[s]):
            (bends if dof.kind == "bend" else phis)[dof.section] = np.radians(dof.values_deg[i])
        return bends, phis

    def _sweep_collides(self, s, target, steps):
        from continuum_drake.tendril import joint_positions

        (b0, p0), (b1, p1) = self._angles(s), self._angles(target)
        dp = (p1 - p0 + np.pi) % (2 * np.pi) - np.pi  # the short way round a periodic plane
        for t in np.linspace(0.0, 1.0, steps + 1)[1:-1]:
            if self.scene.in_collision(
                joint_positions(self.params, b0 + t * (b1 - b0), p0 + t * dp)
            ):
                return True
        return False

    def _build_tables(self):
        used = [0, 1, 2] if self.centre_feature else [0, 1]
        f = self.state_features[:, used]
        phi = f[self.next_state] - f[:, None, :]
        self.phi = np.concatenate([phi, (~self.valid)[..., None].astype(float)], axis=2)
        """(num_states, num_actions, num_features): Phi(s, a) of eq. 4.8."""
        sees = self.sees_goal_mask
        s_next = self.next_state
        reward = np.full(self.phi.shape[:2], REWARD_MOVE)
        reward[sees[s_next] & ~sees[:, None]] = REWARD_SEE
        reward[~sees[s_next] & sees[:, None]] = REWARD_LEAVE
        stay_weight = self.view_quality() if self.centre_feature else self.state_features[:, 1]
        if self.centre_feature:
            # The related reward of 5.1.3: moving between two views of the goal pays for the
            # change of view quality S_obj * C.
            both = sees[s_next] & sees[:, None]
            gain = REWARD_SEE * (stay_weight[s_next] - stay_weight[:, None])
            reward[both] += gain[both]
        reward[:, self.is_stay] = REWARD_STAY
        reward[~self.valid] = REWARD_INVALID
        self.reward = reward
        """(num_states, num_actions): R_s^a of eq. 4.1."""
        log_weight = np.zeros(self.phi.shape[:2])
        with np.errstate(divide="ignore"):
            log_weight[:, self.is_stay] = np.log(stay_weight)[:, None]
        self.log_weight = log_weight
        """(num_states, num_actions): log of eq. 4.9's factor (S_obj on stays, 1 on moves)."""

    # ----- the API other code calls ---------------------------------------------------------
    @property
    def num_states(self) -> int:
        return len(self.states)

    @property
    def num_actions(self) -> int:
        return 3 * len(self.dofs)

    @property
    def num_features(self) -> int:
        return self.phi.shape[2]

    @property
    def feature_names(self) -> list[str]:
        return ["dI_avg", "dS_obj"] + (["dC"] if self.centre_feature else []) + ["B"]

    @property
    def sees_goal_mask(self) -> np.ndarray:
        return self.state_features[:, 1] > 0

    def sees_goal(self, s: int) -> bool:
        return bool(self.sees_goal_mask[s])

    def transition(self, s: int, a: int) -> tuple[int, bool]:
        """(s_next, valid) for action a in state s; an invalid action stays."""
        self._check(s, a)
        return int(self.next_state[s, a]), bool(self.valid[s, a])

    def features(self, s: int) -> tuple[float, float]:
        """(I_avg, S_obj) of state s's rendered image, in [0, 1]."""
        self._check(s)
        return float(self.state_features[s, 0]), float(self.state_features[s, 1])

    def configuration(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """(bends, phis) of state s [deg] per section."""
        self._check(s)
        bends, phis = self._angles(s)
        return np.degrees(bends), np.degrees(phis)

    def joint_positions(self, s: int) -> np.ndarray:
        from continuum_drake.tendril import joint_positions

        self._check(s)
        return joint_positions(self.params, *self._angles(s))

    def state_name(self, s: int) -> str:
        self._check(s)
        return (
            f"S{s + 1} ("
            + ", ".join(f"{d.name} {d.values_deg[i]:g}" for d, i in zip(self.dofs, self.states[s]))
            + ")"
        )

    def start_states(self) -> np.ndarray:
        """States a run may start from: all that are not blocked."""
        return np.array([s for s in range(self.num_states) if s not in self.blocked])

    def backbone(self, s: int) -> np.ndarray:
        """(num_joints + 1, 3) points [m]: each element's joint, then the camera, in the world."""
        return self.scene.joint_origins(self.joint_positions(s))

    def _check(self, s, a=None):
        if not (is_integer(s) and 0 <= s < self.num_states):
            raise ValueError(f"state s must be an index in [0, {self.num_states}), got {s!r}")
        if a is not None and not (is_integer(a) and 0 <= a < self.num_actions):
            raise ValueError(f"action a must be an index in [0, {self.num_actions}), got {a!r}")


# ----- learner -------------------------------------------------------------------------------
def _check_states(problem, name, states, nonempty=True):
    """``states`` as an int array of valid state indices (integers, not floats or bools)."""
    try:
        raw = np.asarray(states)
    except ValueError:
        raise ValueError(f"{name} must be state indices in [0, {problem.num_states})") from None
    if raw.dtype.kind not in "iu" and not (
        raw.dtype == object and all(is_integer(x) for x in raw.ravel())
    ):
        if not (raw.size == 0 and raw.dtype.kind == "f"):
            raise ValueError(
                f"{name} must be integer state indices in [0, {problem.num_states}), got "
                f"{raw!r:.100}"
            )
    s = raw.astype(int)
    if (nonempty and s.size == 0) or np.any((s < 0) | (s >= problem.num_states)):
        raise ValueError(
            f"{name} must be {'a non-empty set of ' if nonempty else ''}state indices in "
            f"[0, {problem.num_states})"
        )
    return s


def action_probabilities(
    problem: SearchProblem, theta: np.ndarray, states: Optional[Sequence[int]] = None
) -> np.ndarray:
    """pi(a | s) of eq. 4.4 / 4.9 for parameters theta (..., F): shape (..., S, A), or
    (..., A) for given ``states`` broadcast against theta's leading axes. ``theta`` is finite;
    ``states`` integer state indices."""
    require_instance("problem", problem, SearchProblem)
    try:
        theta = np.asarray(theta, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"theta must be finite numbers, got {theta!r:.100}") from None
    if theta.ndim == 0 or theta.shape[-1] != problem.num_features:
        raise ValueError(
            f"theta must have {problem.num_features} entries ({problem.feature_names}), "
            f"got shape {theta.shape}"
        )
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be finite, got {theta}")
    if states is not None:
        states = _check_states(problem, "states", states, nonempty=False)
    return _probabilities(problem, theta, states)


def _probabilities(problem, theta, states=None):
    if states is None:
        logits = np.einsum("saf,...f->...sa", problem.phi, theta) + problem.log_weight
    else:
        logits = (
            np.einsum("...af,...f->...a", problem.phi[states], theta) + problem.log_weight[states]
        )
    logits = logits - logits.max(axis=-1, keepdims=True)
    p = np.exp(logits)
    return p / p.sum(axis=-1, keepdims=True)


def _sample(probabilities, uniforms):
    """Inverse-CDF draw of one action per row of probabilities (R, A) with uniforms (R,)."""
    cdf = np.cumsum(probabilities, axis=-1)
    a = (uniforms[:, None] >= cdf[:, :-1] / cdf[:, -1:]).sum(axis=-1)
    return a


@dataclass
class LearningRun:
    """Result of ``actor_critic``: final theta and w (runs, F), theta after every step
    (runs, iterations + 1, F) when recorded, and the visited states (runs, iterations + 1)."""

    theta: np.ndarray
    w: np.ndarray
    theta_history: np.ndarray | None
    states: np.ndarray


def actor_critic(
    problem: SearchProblem,
    starts: Sequence[int],
    iterations: int,
    alpha: float,
    beta: float,
    gamma: float,
    rng: np.random.Generator,
    record: bool = False,
) -> LearningRun:
    """Algorithm 2 (QAC) for len(starts) independent runs at once.

    Per step: r = R_s^a, s' = P(s, a), a' ~ pi_theta(s'),
    delta = r + gamma Q_w(s', a') - Q_w(s, a),
    theta += alpha grad log pi_theta(s, a) Q_w(s, a) (eq. 4.5: Phi(s, a) - E_pi[Phi(s, .)]),
    w += beta delta Phi(s, a). theta and w start at 0. ``rng`` (numpy Generator) draws every
    run's actions: one uniform per run per step, iterations + 1 steps. Arguments are validated
    (``ValueError`` naming them): alpha, beta finite > 0, gamma in [0, 1], iterations an
    integer in [1, ``MAX_STEPS``], starts a non-empty 1-D sequence of unblocked integer state
    indices, rng a ``numpy.random.Generator``, record a bool.
    """
    require_instance("problem", problem, SearchProblem)
    for name, value in (("alpha", alpha), ("beta", beta)):
        require(name, value, lambda x: x > 0, "a learning rate: a finite number > 0")
    require("gamma", gamma, lambda x: 0 <= x <= 1, "a discount factor in [0, 1]")
    require_int("iterations", iterations, 1, MAX_STEPS)
    require_instance("rng", rng, np.random.Generator)
    require_bool("record", record)
    s = _check_states(problem, "starts", starts)
    if s.ndim != 1:
        raise ValueError(f"starts must be a 1-D sequence of state indices, got shape {s.shape}")
    if (iterations + 1) * s.size > MAX_STEPS * 10:
        raise ValueError(
            f"iterations x runs (len(starts)) must be at most {MAX_STEPS * 10:g}, got "
            f"{iterations} x {s.size}"
        )
    bad = [int(x) for x in s if x in problem.blocked]
    if bad:
        raise ValueError(f"starts include blocked states {bad}")
    runs, F = s.size, problem.num_features
    uniforms = rng.random((iterations + 1, runs))
    theta, w = np.zeros((runs, F)), np.zeros((runs, F))
    history = np.zeros((runs, iterations + 1, F)) if record else None
    visited = np.empty((runs, iterations + 1), dtype=int)
    visited[:, 0] = s
    a = _sample(_probabilities(problem, theta, s), uniforms[0])
    for t in range(iterations):
        r = problem.reward[s, a]
        s_next = problem.next_state[s, a]
        probs_next = _probabilities(problem, theta, s_next)
        a_next = _sample(probs_next, uniforms[t + 1])
        phi = problem.phi[s, a]
        q = np.einsum("rf,rf->r", phi, w)
        delta = r + gamma * np.einsum("rf,rf->r", problem.phi[s_next, a_next], w) - q
        probs = _probabilities(problem, theta, s)
        score = phi - np.einsum("ra,raf->rf", probs, problem.phi[s])
        theta = theta + alpha * score * q[:, None]
        w = w + beta * delta[:, None] * phi
        s, a = s_next, a_next
        visited[:, t + 1] = s
        if record:
            history[:, t + 1] = theta
    return LearningRun(theta, w, history, visited)


def occupancy(
    problem: SearchProblem,
    policy: np.ndarray,
    steps: int = 50,
    starts: Optional[Sequence[int]] = None,
) -> np.ndarray:
    """Probability of being in each state after ``steps`` steps of the (S, A) policy, from a
    uniform distribution over ``starts`` (default all start states). ``policy`` holds finite
    probabilities >= 0, ``steps`` is an integer in [0, ``MAX_STEPS``]."""
    require_instance("problem", problem, SearchProblem)
    try:
        policy = np.asarray(policy, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(
            f"policy must be an (S, A) array of probabilities, got {policy!r:.100}"
        ) from None
    if (
        policy.shape != (problem.num_states, problem.num_actions)
        or not np.all(np.isfinite(policy))
        or np.any(policy < 0)
    ):
        raise ValueError(
            f"policy must be a ({problem.num_states}, {problem.num_actions}) array of finite "
            f"probabilities >= 0, got shape {policy.shape}"
        )
    require_int("steps", steps, 0, MAX_STEPS)
    starts = (
        problem.start_states()
        if starts is None
        else _check_states(problem, "starts", starts).ravel()
    )
    P = np.zeros((problem.num_states, problem.num_states))
    for a in range(problem.num_actions):
        np.add.at(P, (np.arange(problem.num_states), problem.next_state[:, a]), policy[:, a])
    p = np.zeros(problem.num_states)
    p[starts] = 1.0 / len(starts)
    for _ in range(steps):
        p = p @ P
    return p


__all__ = [
    "Dof",
    "image_features",
    "SearchProblem",
    "action_probabilities",
    "actor_critic",
    "LearningRun",
    "occupancy",
]
