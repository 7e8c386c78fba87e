"""Learners reach a goal-seeing state on the default observation of ``TendrilSearchEnv``.

The project's own linear Q-learner runs in every ``make test``; stable-baselines3's PPO runs when
the ``train`` extra (torch, gigabytes) is installed. Both are compared with random actions (which
see the goal from every planar start within 30 steps) and with staying (the starts that already
see it): the issue's PPO on the old "features" observation only reached the latter.
"""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from continuum_drake.search import SearchProblem  # noqa: E402
from continuum_drake.search.env import TendrilSearchEnv, goal_reach_steps, linear_q_learning  # noqa: E402

STEPS = 30
"""Steps a policy gets to see the goal from each start."""


@pytest.fixture(scope="module")
def problem():
    return SearchProblem.planar()


def baselines(problem, seed=0, repeats=20):
    """(random actions' share of starts x repeats that see the goal within STEPS, their mean
    steps when they do, staying's share)."""
    env = TendrilSearchEnv(problem)
    env.action_space.seed(seed)
    steps = goal_reach_steps(env, lambda obs: env.action_space.sample(), STEPS, repeats)
    stay_rate = problem.sees_goal_mask[problem.start_states()].mean()
    return np.isfinite(steps).mean(), steps[np.isfinite(steps)].mean(), stay_rate


def check_greedy(problem, policy, name, env=None):
    return judge(
        problem, goal_reach_steps(env or TendrilSearchEnv(problem), policy, STEPS)[:, 0], name
    )


def judge(problem, steps, name):
    """Assert that greedy ``steps`` (per start) see the goal from most starts, more than staying
    does; returns (rate, mean steps, random actions' mean steps, message)."""
    rate, mean = np.isfinite(steps).mean(), steps[np.isfinite(steps)].mean()
    random_rate, random_mean, stay_rate = baselines(problem)
    message = (
        f"{name} (greedy) sees the goal from {rate:.0%} of {len(steps)} starts within {STEPS} "
        f"steps ({mean:.1f} steps on average); random actions {random_rate:.0%} "
        f"({random_mean:.1f} steps), "
        f"staying {stay_rate:.0%}"
    )
    assert rate >= 0.8 and rate > stay_rate, message
    return rate, mean, random_mean, message


def test_project_linear_q_learner_reaches_the_goal_from_most_starts(problem):
    env = TendrilSearchEnv(problem)
    policy = linear_q_learning(env, seed=0)
    rate, mean, random_mean, message = check_greedy(problem, policy, "linear Q-learning")
    assert mean < random_mean, message  # it goes to the goal, not about at random
    again = linear_q_learning(TendrilSearchEnv(problem), seed=0)
    np.testing.assert_array_equal(again.weights, policy.weights)  # seeded: the same policy


def test_linear_q_learner_needs_the_action_features_observation(problem):
    with pytest.raises(ValueError, match="action_features"):
        linear_q_learning(TendrilSearchEnv(problem, observation="features"))


PPO_SCRIPT = """
import json, sys
import gymnasium
import stable_baselines3 as sb3
from stable_baselines3.common.env_checker import check_env
from continuum_drake.search import SearchProblem
from continuum_drake.search.env import ENV_ID, TendrilSearchEnv, goal_reach_steps

steps = int(sys.argv[1])
problem = SearchProblem.planar()
env = gymnasium.make(ENV_ID, problem=problem, max_steps=steps)
check_env(env.unwrapped)
model = sb3.PPO("MlpPolicy", env, n_steps=512, gamma=0.9, ent_coef=0.01, seed=0, device="cpu")
model.learn(total_timesteps=50_000)
policy = lambda obs: int(model.predict(obs, deterministic=True)[0])
reached = goal_reach_steps(TendrilSearchEnv(problem), policy, steps)[:, 0]
print(json.dumps([float(x) for x in reached]))
"""
"""PPO on the planar problem, in a process of its own: another test of this session may have
rendered in process, and Mesa's LLVM beside triton's crashes a process (docs/search.md)."""


@pytest.mark.slow
def test_stable_baselines3_ppo_reaches_the_goal(problem):
    import importlib.util
    import json
    import subprocess
    import sys

    if importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip("stable_baselines3 is not installed (the train extra)")
    # Short episodes restart from many states; gamma 0.9 (as the project's learner) makes a step
    # towards the goal worth clearly more than staying far from it (0.25 rather than 0.05 with
    # 0.99), and a little entropy keeps PPO exploring past the "stay" actions, which cost
    # nothing while an exploring move costs 0.05 (or 100 when invalid).
    done = subprocess.run(
        [sys.executable, "-c", PPO_SCRIPT, str(STEPS)], capture_output=True, text=True, timeout=1800
    )
    assert done.returncode == 0, done.stderr[-2000:]
    judge(problem, np.array(json.loads(done.stdout.strip().splitlines()[-1])), "PPO")


def test_ppo_beside_the_rendered_problem_does_not_crash_where_triton_is_installed():
    """With torch's triton installed, a problem built the documented way and PPO in the same
    process used to die with a segmentation fault (Mesa's EGL loads the system's LLVM, triton its
    own). The problem now renders in a worker there; a short PPO run in a fresh process (so a
    crash fails this test rather than ending the session) exits cleanly. (On this project's
    headless machine the same script with ``render_in="here"`` still dies with SIGSEGV.)"""
    import importlib.util
    import subprocess
    import sys

    # Found, never imported here: this process may have rendered (importing triton would crash).
    for name in ("stable_baselines3", "triton"):
        if importlib.util.find_spec(name) is None:
            pytest.skip(f"{name} is not installed (the train extra)")
    script = (
        "import sys\n"
        "from continuum_drake.search import SearchProblem\n"
        "from continuum_drake.search.env import TendrilSearchEnv\n"
        "problem = SearchProblem.planar(render_in=sys.argv[1])\n"
        "import stable_baselines3 as sb3\n"
        "env = TendrilSearchEnv(problem)\n"
        "model = sb3.PPO('MlpPolicy', env, n_steps=64, seed=0, device='cpu')\n"
        "model.learn(total_timesteps=128)\n"
        "print('renders here:', problem.scene.renders)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, "auto"], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "renders here: False" in done.stdout
