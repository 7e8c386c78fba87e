"""The 4.1 search problem as a ``gymnasium`` environment (the ``rl`` extra).

``TendrilSearchEnv`` steps the same deterministic MDP as ``search.SearchProblem`` (eq. 4.1
rewards, invalid actions stay), so any standard RL library can be run on it; importing this
module registers it as ``ENV_ID`` ("continuum_drake/TendrilSearch-v0") for ``gymnasium.make``.
The default observation, "action_features", is what the actor-critic of eq. 4.4 / 4.9 sees: every
action's Phi(s, a), the valid-action mask, the state's own features and a one-hot of the state.
The older modes remain: the camera features [I_avg, S_obj] alone ("features": 12 of the 15
planar states map to about (0, 0), so a learner cannot tell them apart), the state index or the
endoscope image, rendered by the problem's one ``TendrilScene`` diagram (resets only change the
context). An episode never terminates on its own; it is truncated after ``max_steps``.

``linear_q_learning`` is a small learner of the project's own on the default observation, and
``goal_reach_steps`` measures any policy: how many steps it needs to see the goal from each start.

``pydrake.gym.DrakeGymEnv`` is built for a simulator advanced by a fixed time step; here a
transition is a jump between discrete configurations, so there is nothing to integrate.
"""

from collections.abc import Callable
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from continuum_drake.search.problem import SearchProblem
from continuum_drake.validation import require_between, require_int

MAX_STEPS = 1_000_000
"""Most steps an episode may last (``max_steps``, ``steps``)."""

MAX_EPISODES = 10_000_000
"""Most episodes (or repeats per start) a learner or an evaluation runs."""

ENV_ID = "continuum_drake/TendrilSearch-v0"
"""The ``gymnasium.make`` id of ``TendrilSearchEnv`` (keyword arguments pass through)."""

OBSERVATIONS = ("action_features", "features", "state", "image")


class TendrilSearchEnv(gym.Env):
    """Gymnasium environment of the search MDP.

    ``problem`` defaults to ``SearchProblem.planar()``. ``observation`` is one of

    * "action_features" (default): a flat float32 Box, laid out in ``observation_blocks``
      (name -> slice; A actions, F = ``problem.num_features``, S states; planar: 18 + 6 + 2 +
      15 = 41 entries):

      - "phi" [0, A F): Phi(s, a) of eq. 4.8 for a = 0..A-1, action-major (entry a F + f is
        feature ``problem.feature_names[f]`` of action a): dI_avg, dS_obj (and dC) in [-1, 1],
        changes of shares of full intensity / of the saturated goal size; B in {0, 1}, 1 when
        the action is invalid (the robot stays, reward -100). Stays have Phi = 0.
      - "valid" [A F, A F + A): 1 where the action is valid, else 0 (the same as 1 - B).
      - "state_features": I_avg, S_obj (and C) of the current state in [0, 1] (eq. 4.9 weighs
        the stay actions by S_obj; S_obj > 0 means the goal is seen).
      - "state": the one-hot of the state index, S entries.
    * "features": Box [0, 1]^2 (float64) of I_avg, S_obj of the current state;
    * "state": Discrete(num_states);
    * "image": the (H, W, 3) uint8 endoscope image, re-rendered through the scene's diagram.

    ``reset(options={"state": s})`` starts in state s; otherwise the start is drawn from the
    unblocked states with the env's seeded generator. ``info`` carries ``state``, ``valid`` and
    ``sees_goal``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self, problem=None, observation="action_features", max_steps=200, render_mode=None
    ):
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        require_int("max_steps", max_steps, 1, MAX_STEPS)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.problem = p = SearchProblem.planar() if problem is None else problem
        self.observation, self.max_steps, self.render_mode = (
            observation,
            int(max_steps),
            render_mode,
        )
        self.action_space = spaces.Discrete(p.num_actions)
        self.observation_blocks = {}
        if observation == "action_features":
            own = p.state_features[:, [0, 1, 2] if p.centre_feature else [0, 1]]
            blocks = {
                "phi": (p.phi.reshape(p.num_states, -1), -1.0),
                "valid": (p.valid.astype(float), 0.0),
                "state_features": (own, 0.0),
                "state": (np.eye(p.num_states), 0.0),
            }
            start = 0
            for name, (table, _) in blocks.items():
                self.observation_blocks[name] = slice(start, start + table.shape[1])
                start += table.shape[1]
            self._table = np.concatenate([t for t, _ in blocks.values()], axis=1).astype(np.float32)
            low = np.concatenate([np.full(t.shape[1], lo) for t, lo in blocks.values()]).astype(
                np.float32
            )
            self.observation_space = spaces.Box(low, np.ones_like(low), dtype=np.float32)
        elif observation == "features":
            self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float64)
        elif observation == "state":
            self.observation_space = spaces.Discrete(p.num_states)
        else:
            camera = p.scene.camera
            self.observation_space = spaces.Box(
                0, 255, shape=(camera.height, camera.width, 3), dtype=np.uint8
            )
        self._state, self._steps = None, 0

    def _observe(self):
        s = self._state
        if self.observation == "action_features":
            return self._table[s].copy()
        if self.observation == "features":
            return np.array(self.problem.features(s), dtype=np.float64)
        if self.observation == "state":
            return int(s)
        return self.problem.images[s].copy()

    def _info(self, valid=True):
        return {
            "state": int(self._state),
            "valid": bool(valid),
            "sees_goal": self.problem.sees_goal(self._state),
        }

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[Union[np.ndarray, int], dict[str, Any]]:
        super().reset(seed=seed)
        starts = self.problem.start_states()
        if options and "state" in options:
            s = int(options["state"])
            if s not in set(starts.tolist()):
                raise ValueError(
                    f"options['state'] must be an unblocked state index, got {options['state']!r}"
                )
        else:
            s = int(self.np_random.choice(starts))
        self._state, self._steps = s, 0
        return self._observe(), self._info()

    def step(self, action: int) -> tuple[Union[np.ndarray, int], float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in [0, {self.problem.num_actions}), got {action!r}")
        a = int(action)
        reward = float(self.problem.reward[self._state, a])
        self._state, valid = self.problem.transition(self._state, a)
        self._steps += 1
        return self._observe(), reward, False, self._steps >= self.max_steps, self._info(valid)

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode == "rgb_array" and self._state is not None:
            return self.problem.images[self._state].copy()
        return None


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="continuum_drake.search.env:TendrilSearchEnv")


def goal_reach_steps(
    env: gym.Env,
    policy: Callable[[Any], int],
    steps: int = 30,
    repeats: int = 1,
) -> np.ndarray:
    """Steps ``policy`` (obs -> action) needs to reach a goal-seeing state from each start state
    of ``env`` (a ``TendrilSearchEnv``, wrapped or not), ``repeats`` episodes per start: an
    array (starts, repeats), 0 where the start sees the goal and inf where ``steps`` did not do.
    ``steps`` is at most ``MAX_STEPS``; ``repeats`` at most 100 000."""
    require_int("steps", steps, 1, MAX_STEPS)
    require_int("repeats", repeats, 1, 100_000)
    starts = env.unwrapped.problem.start_states()
    out = np.full((len(starts), repeats), np.inf)
    for i, s in enumerate(starts):
        for k in range(repeats):
            obs, info = env.reset(options={"state": int(s)})
            for t in range(steps + 1):
                if info["sees_goal"]:
                    out[i, k] = t
                    break
                if t == steps:
                    break
                obs, _, terminated, truncated, info = env.step(policy(obs))
                if (terminated or truncated) and not info["sees_goal"]:
                    break
    return out


class LinearQPolicy:
    """Greedy policy of ``linear_q_learning``: argmax over the valid actions of W @ obs."""

    def __init__(self, weights, valid):
        self.weights, self.valid = weights, valid

    def q(self, obs: np.ndarray) -> np.ndarray:
        q = self.weights @ np.asarray(obs, dtype=float)
        return np.where(np.asarray(obs)[self.valid] > 0.5, q, -np.inf)

    def __call__(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.q(obs)))


def linear_q_learning(
    env: gym.Env,
    episodes: int = 400,
    steps: int = 30,
    alpha: float = 0.5,
    gamma: float = 0.9,
    epsilon: float = 0.3,
    seed: Optional[int] = 0,
) -> LinearQPolicy:
    """Q-learning with a linear Q(obs, a) = W[a] @ obs on the "action_features" observation.

    ``episodes`` epsilon-greedy episodes of at most ``steps`` steps from the env's seeded random
    starts; both the greedy and the exploring choice are among the actions the observation's
    "valid" block allows, so the learner never pays -100. Each step is the normalised
    semi-gradient step W[a] += alpha (r + gamma max_a' Q(obs', a') - Q(obs, a)) obs / |obs|^2.
    Returns the greedy ``LinearQPolicy``; the same seed gives the same policy. ``episodes`` is
    at most ``MAX_EPISODES``, ``steps`` at most ``MAX_STEPS``; ``alpha`` in (0, 1], ``gamma`` in
    [0, 1] (episodes end within ``steps``) and ``epsilon`` in [0, 1] (ValueError naming the
    argument).
    """
    require_int("episodes", episodes, 1, MAX_EPISODES)
    require_int("steps", steps, 1, MAX_STEPS)
    require_between("alpha", alpha, 1e-9, 1.0)
    require_between("gamma", gamma, 0.0, 1.0)
    require_between("epsilon", epsilon, 0.0, 1.0)
    if seed is not None:
        require_int("seed", seed, 0)
    base = env.unwrapped
    if getattr(base, "observation", None) != "action_features":
        raise ValueError(
            "linear_q_learning needs a TendrilSearchEnv with observation='action_features'"
        )
    policy = LinearQPolicy(
        np.zeros((env.action_space.n, env.observation_space.shape[0])),
        base.observation_blocks["valid"],
    )
    rng = np.random.default_rng(seed)
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        for _ in range(steps):
            o = obs.astype(float)
            q = policy.q(o)
            a = (
                int(rng.choice(np.flatnonzero(np.isfinite(q))))
                if rng.random() < epsilon
                else int(np.argmax(q))
            )
            obs, r, terminated, truncated, _ = env.step(a)
            target = r if terminated else r + gamma * policy.q(obs).max()
            policy.weights[a] += alpha * (target - q[a]) * o / (o @ o)
            if terminated or truncated:
                break
    return policy


__all__ = [
    "ENV_ID",
    "OBSERVATIONS",
    "TendrilSearchEnv",
    "goal_reach_steps",
    "LinearQPolicy",
    "linear_q_learning",
]
