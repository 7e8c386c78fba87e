"""The 4.1 search problem as a ``gymnasium`` environment (the ``rl`` extra).

``TendrilSearchEnv`` steps the same deterministic MDP as ``search.SearchProblem`` (eq. 4.1
rewards, invalid actions stay), so any standard RL library can be run on it. Observations are
the camera features [I_avg, S_obj] (default), the state index, or the endoscope image, which
is rendered by the problem's one ``TendrilScene`` diagram: resets only change the context.
An episode never terminates on its own; it is truncated after ``max_steps``.

``pydrake.gym.DrakeGymEnv`` is built for a simulator advanced by a fixed time step; here a
transition is a jump between discrete configurations, so there is nothing to integrate.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from continuum_drake.search import SearchProblem


class TendrilSearchEnv(gym.Env):
    """Gymnasium environment of the search MDP.

    ``problem`` defaults to ``SearchProblem.planar()``. ``observation`` is "features"
    (Box [0, 1]^2: I_avg, S_obj), "state" (Discrete(num_states)) or "image" (the (H, W, 3)
    uint8 endoscope image, re-rendered through the scene's diagram). ``reset(options=
    {"state": s})`` starts in state s; otherwise the start is drawn from the unblocked states.
    ``info`` carries ``state``, ``valid`` and ``sees_goal``.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, problem=None, observation="features", max_steps=200, render_mode=None):
        if observation not in ("features", "state", "image"):
            raise ValueError(f"observation must be 'features', 'state' or 'image', got {observation!r}")
        if int(max_steps) != max_steps or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.problem = SearchProblem.planar() if problem is None else problem
        self.observation, self.max_steps, self.render_mode = observation, int(max_steps), render_mode
        self.action_space = spaces.Discrete(self.problem.num_actions)
        if observation == "features":
            self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float64)
        elif observation == "state":
            self.observation_space = spaces.Discrete(self.problem.num_states)
        else:
            camera = self.problem.scene.camera
            self.observation_space = spaces.Box(0, 255, shape=(camera.height, camera.width, 3), dtype=np.uint8)
        self._state, self._steps = None, 0

    def _observe(self):
        s = self._state
        if self.observation == "features":
            return np.array(self.problem.features(s), dtype=np.float64)
        if self.observation == "state":
            return int(s)
        return self.problem.scene.render(self.problem.joint_positions(s))[0]

    def _info(self, valid=True):
        return {"state": int(self._state), "valid": bool(valid), "sees_goal": self.problem.sees_goal(self._state)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        starts = self.problem.start_states()
        if options and "state" in options:
            s = int(options["state"])
            if s not in set(starts.tolist()):
                raise ValueError(f"options['state'] must be an unblocked state index, got {options['state']!r}")
        else:
            s = int(self.np_random.choice(starts))
        self._state, self._steps = s, 0
        return self._observe(), self._info()

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in [0, {self.problem.num_actions}), got {action!r}")
        a = int(action)
        reward = float(self.problem.reward[self._state, a])
        self._state, valid = self.problem.transition(self._state, a)
        self._steps += 1
        return self._observe(), reward, False, self._steps >= self.max_steps, self._info(valid)

    def render(self):
        if self.render_mode == "rgb_array" and self._state is not None:
            return self.problem.scene.render(self.problem.joint_positions(self._state))[0]
        return None


__all__ = ["TendrilSearchEnv"]
