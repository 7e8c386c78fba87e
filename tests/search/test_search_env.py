"""The gymnasium environment of the search problem (``rl`` extra)."""

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from continuum_drake.search import SearchProblem  # noqa: E402
from continuum_drake.search.env import ENV_ID, OBSERVATIONS, TendrilSearchEnv  # noqa: E402


@pytest.fixture(scope="module")
def problem():
    return SearchProblem.planar()


def test_env_passes_gymnasium_checks_in_every_observation_mode(problem):
    assert OBSERVATIONS[0] == "action_features" and set(OBSERVATIONS) >= {
        "features",
        "state",
        "image",
    }
    for observation in OBSERVATIONS:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(TendrilSearchEnv(problem, observation=observation), skip_render_check=True)
        gym_warnings = [str(w.message) for w in caught if "WARN:" in str(w.message)]
        assert not gym_warnings, f"{observation}: {gym_warnings}"


def test_default_observation_lays_out_every_action_the_mask_and_the_state(problem):
    env = TendrilSearchEnv(problem)
    A, F, S = problem.num_actions, problem.num_features, problem.num_states
    blocks = env.observation_blocks
    assert list(blocks) == ["phi", "valid", "state_features", "state"]
    edges = np.cumsum([0, A * F, A, 2, S])
    assert [(b.start, b.stop) for b in blocks.values()] == list(zip(edges[:-1], edges[1:]))
    assert env.observation_space.shape == (A * F + A + 2 + S,) == (41,)
    assert env.observation_space.dtype == np.float32
    rows = []
    for s in problem.start_states():
        obs, info = env.reset(options={"state": int(s)})
        assert env.observation_space.contains(obs) and info["state"] == s
        np.testing.assert_allclose(obs[blocks["phi"]].reshape(A, F), problem.phi[s], atol=1e-6)
        np.testing.assert_array_equal(obs[blocks["valid"]], problem.valid[s])
        np.testing.assert_allclose(obs[blocks["state_features"]], problem.features(s), atol=1e-6)
        np.testing.assert_array_equal(obs[blocks["state"]], np.eye(S)[s])
        rows.append(obs)
    # Every state looks different (the "features" mode maps most planar states to about (0, 0)).
    assert len({r.tobytes() for r in rows}) == len(rows)


def test_env_steps_the_same_mdp_and_reuses_one_diagram(problem):
    env = TendrilSearchEnv(problem, observation="features", max_steps=3)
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


def test_env_is_deterministic_per_seed(problem):
    def rollout(seed):
        env = TendrilSearchEnv(problem, max_steps=50)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(40):
            obs, reward, _, truncated, info = env.step(env.action_space.sample())
            out.append(np.append(obs, [reward, info["state"]]))
            if truncated:
                out.append(env.reset()[0])
        return np.concatenate(out)

    np.testing.assert_array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_gymnasium_make_builds_the_registered_env(problem):
    assert ENV_ID in gymnasium.registry
    env = gymnasium.make(ENV_ID, problem=problem, max_steps=7)
    base = env.unwrapped
    assert (
        isinstance(base, TendrilSearchEnv)
        and base.problem is problem
        and base.observation == "action_features"
    )
    assert env.metadata["render_fps"] > 0 and env.metadata["render_modes"] == ["rgb_array"]
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    state_env = gymnasium.make(
        ENV_ID, problem=problem, observation="state", render_mode="rgb_array"
    )
    state_env.reset(options={"state": 3})
    np.testing.assert_array_equal(state_env.render(), problem.images[3])


def test_env_rejects_bad_arguments(problem):
    with pytest.raises(ValueError, match="observation"):
        TendrilSearchEnv(problem, observation="pixels")
    env = TendrilSearchEnv(problem)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(6)
