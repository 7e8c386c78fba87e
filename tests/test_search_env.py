"""The gymnasium environment of the search problem (``rl`` extra)."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from continuum_drake.search import SearchProblem  # noqa: E402
from continuum_drake.search_env import TendrilSearchEnv  # noqa: E402


@pytest.fixture(scope="module")
def problem():
    return SearchProblem.planar()


def test_env_passes_gymnasium_checks(problem):
    for observation in ("features", "state", "image"):
        check_env(TendrilSearchEnv(problem, observation=observation), skip_render_check=True)


def test_env_steps_the_same_mdp_and_reuses_one_diagram(problem):
    env = TendrilSearchEnv(problem, max_steps=3)
    diagram = problem.scene.diagram
    obs, info = env.reset(options={"state": 2})
    assert info["state"] == 2 and np.allclose(obs, problem.features(2))
    obs, reward, terminated, truncated, info = env.step(3)  # into S4, which sees the goal
    assert (info["state"], info["valid"], info["sees_goal"]) == (3, True, True)
    assert reward == problem.reward[2, 3] == 5.0 and not terminated and not truncated
    obs, reward, _, _, info = env.step(0)  # proximal + from -90: valid
    _, reward, _, truncated, info = env.step(4)
    assert truncated
    env.reset(seed=1)
    assert problem.scene.diagram is diagram
    image_env = TendrilSearchEnv(problem, observation="image")
    obs, _ = image_env.reset(options={"state": 3})
    np.testing.assert_array_equal(obs, problem.images[3])


def test_env_rejects_bad_arguments(problem):
    with pytest.raises(ValueError, match="observation"):
        TendrilSearchEnv(problem, observation="pixels")
    env = TendrilSearchEnv(problem)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(6)
