"""The 4.1 search MDP, Algorithm 2 against a plain reference loop, and the studies' findings."""

import numpy as np
import pytest

from continuum_drake.experiments.search_studies import (
    learning_rate_study,
    planar_study,
    spatial_study,
)
from continuum_drake.search.problem import (
    REWARD_INVALID,
    REWARD_LEAVE,
    REWARD_SEE,
    SearchProblem,
    action_probabilities,
    actor_critic,
    occupancy,
)
from continuum_drake.tendril import Box


@pytest.fixture(scope="module")
def planar():
    return SearchProblem.planar()


@pytest.fixture(scope="module")
def spatial():
    return SearchProblem.spatial()


@pytest.fixture(scope="module")
def planar_result(planar):
    return planar_study(problem=planar)


def test_problem_sizes_and_action_names(planar, spatial):
    assert (planar.num_states, planar.num_actions) == (15, 6)
    assert (spatial.num_states, spatial.num_actions) == (135, 12)
    assert planar.action_names == [
        "proximal +",
        "proximal -",
        "proximal stay",
        "distal +",
        "distal -",
        "distal stay",
    ]
    assert len(spatial.action_names) == 12


def test_transitions_are_deterministic_one_dof_steps_and_limits_are_invalid(planar):
    # State 0 is (proximal -90, distal -180): both "-" actions run past a limit.
    assert planar.transition(0, 1) == (0, False)
    assert planar.transition(0, 4) == (0, False)
    assert planar.transition(0, 0) == (5, True)  # proximal -90 -> 0
    assert planar.transition(0, 3) == (1, True)  # distal -180 -> -90
    assert planar.transition(7, 2) == (7, True)  # stay
    for s in range(planar.num_states):
        for a in range(planar.num_actions):
            s_next, valid = planar.transition(s, a)
            changed = np.count_nonzero(
                np.array(planar.states[s]) != np.array(planar.states[s_next])
            )
            assert changed == (1 if valid and not planar.is_stay[a] else 0)
    with pytest.raises(ValueError, match="action a"):
        planar.transition(0, 6)
    with pytest.raises(ValueError, match="state s"):
        planar.features(15)


def test_bending_planes_wrap(spatial):
    s = next(i for i, st in enumerate(spatial.states) if st == (1, 2, 2, 0))  # phi_prox = 240
    s_next, valid = spatial.transition(s, 3)  # proximal plane +
    assert valid and spatial.states[s_next] == (1, 0, 2, 0)


def test_three_planar_states_see_the_goal_at_different_sizes(planar):
    sizes = np.array([planar.features(s)[1] for s in range(planar.num_states)])
    intensities = np.array([planar.features(s)[0] for s in range(planar.num_states)])
    assert np.all((0 <= sizes) & (sizes <= 1)) and np.all((0 <= intensities) & (intensities <= 1))
    seen = np.nonzero(sizes > 0)[0]
    assert seen.tolist() == [3, 6, 10]  # S4, S7, S11
    assert len(set(np.round(sizes[seen], 2))) == 3
    assert np.all(intensities[seen] > 0)


def test_features_rewards_and_policy_follow_eq_4_1_4_8_4_9(planar):
    assert np.all(planar.phi[~planar.valid][:, -1] == 1.0)
    assert np.all(planar.phi[planar.valid][:, -1] == 0.0)
    assert np.all(planar.phi[:, planar.is_stay] == 0.0)
    assert np.all(planar.reward[~planar.valid] == REWARD_INVALID)
    s = 2  # S3 (proximal -90, distal 0): distal + enters S4, which sees the goal
    assert planar.transition(s, 3) == (3, True) and planar.reward[s, 3] == REWARD_SEE
    assert planar.reward[3, 4] == REWARD_LEAVE
    assert planar.phi[s, 3, 1] == pytest.approx(planar.features(3)[1])
    p = action_probabilities(planar, np.array([0.3, 2.0, -5.0]))
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    stays = p[:, planar.is_stay].sum(axis=1)
    assert np.all(stays[~planar.sees_goal_mask] == 0) and np.all(stays[planar.sees_goal_mask] > 0)
    with pytest.raises(ValueError, match="theta"):
        action_probabilities(planar, np.zeros(2))


def _reference_qac(problem, start, uniforms, alpha, beta, gamma):
    """Algorithm 2 for one run, written as plainly as the dissertation prints it."""

    def policy(s, theta):
        weights = []
        for a in range(problem.num_actions):
            if problem.is_stay[a]:
                weights.append(problem.features(s)[1])
            else:
                weights.append(np.exp(problem.phi[s, a] @ theta))
        weights = np.array(weights)
        return weights / weights.sum()

    def sample(p, u):
        return int(np.searchsorted(np.cumsum(p) / np.sum(p), u, side="right"))

    theta, w = np.zeros(problem.num_features), np.zeros(problem.num_features)
    s = start
    a = sample(policy(s, theta), uniforms[0])
    for t in range(len(uniforms) - 1):
        r = problem.reward[s, a]
        s_next, _ = problem.transition(s, a)
        a_next = sample(policy(s_next, theta), uniforms[t + 1])
        delta = r + gamma * problem.phi[s_next, a_next] @ w - problem.phi[s, a] @ w
        p = policy(s, theta)
        expected = sum(p[b] * problem.phi[s, b] for b in range(problem.num_actions))
        theta = theta + alpha * (problem.phi[s, a] - expected) * (problem.phi[s, a] @ w)
        w = w + beta * delta * problem.phi[s, a]
        s, a = s_next, a_next
    return theta, w


def test_batched_learner_equals_the_plain_algorithm_2(planar):
    starts = np.array([0, 7, 12])
    run = actor_critic(planar, starts, 300, 0.1, 0.3, 0.95, np.random.default_rng(5), record=True)
    uniforms = np.random.default_rng(5).random((301, 3))
    for i, start in enumerate(starts):
        theta, w = _reference_qac(planar, start, uniforms[:, i], 0.1, 0.3, 0.95)
        np.testing.assert_allclose(run.theta[i], theta, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(run.w[i], w, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(run.theta_history[:, -1], run.theta)
    with pytest.raises(ValueError, match="alpha"):
        actor_critic(planar, starts, 10, -0.1, 0.3, 0.95, np.random.default_rng(0))
    with pytest.raises(ValueError, match="starts"):
        actor_critic(planar, [15], 10, 0.1, 0.3, 0.95, np.random.default_rng(0))


def test_planar_study_reproduces_the_findings_of_table_4_1(planar, planar_result):
    policy = planar_result.policy
    assert policy.shape == (15, 6)
    np.testing.assert_allclose(policy.sum(axis=1), 1.0)
    sees = planar.sees_goal_mask
    for s in range(15):
        into_goal = [
            a
            for a in range(6)
            if planar.valid[s, a] and not planar.is_stay[a] and sees[planar.next_state[s, a]]
        ]
        if not sees[s] and into_goal:
            assert policy[s, into_goal].sum() > 0.75, planar.state_name(s)
    assert policy[~planar.valid].max() < 0.005  # actions across a boundary
    stay = policy[:, planar.is_stay].sum(axis=1)
    assert np.all(stay[~sees] == 0) and np.all(stay[sees] > 0)
    best = np.argmax([planar.features(s)[1] for s in range(15)])
    assert np.argmax(stay) == best
    assert planar_result.theta.shape == (150, 3)


def test_spatial_theta_signs_and_order_match_4_1_6(spatial):
    result = spatial_study(problem=spatial)
    theta = result.theta.mean(axis=0)
    assert result.theta_history.shape == (5, 2001, 3)
    assert theta[2] < -5  # boundary strongly negative
    assert theta[1] > theta[0] > 0  # goal size above intensity, both positive
    assert abs(theta[2]) > theta[1]  # the boundary outweighs the goal


def test_virtual_and_physical_obstacles_restrict_the_policy(planar):
    # Virtual: forbid S4 (the best view); its neighbours must turn elsewhere.
    virtual = SearchProblem.planar(forbidden_states=[3])
    assert virtual.transition(2, 3) == (2, False)
    policy = planar_study(problem=virtual, runs_per_state=4, iterations=1500).policy
    assert policy[2, 3] < 0.005 and 3 not in virtual.start_states()
    # Physical: a slab just left of the straight backbone blocks the proximal section bending left.
    slab = Box(size=(0.05, 0.4, 0.3), center=(-0.2, 0.0, 0.3))
    physical = SearchProblem.planar(obstacles=[slab])
    blocked = {s for s in range(15) if s in physical.blocked}
    assert blocked and all(physical.configuration(s)[0][0] == -90 for s in blocked)
    seen_without = planar.state_features[:, 1]
    free = physical.start_states()
    assert np.all(
        physical.state_features[free, 1] <= seen_without[free] + 0.01
    )  # obstacles only hide the goal
    assert physical.sees_goal(6)  # S7 still sees it
    s_straight = 7  # proximal 0, distal 0
    assert physical.transition(s_straight, 1) == (s_straight, False)
    policy = planar_study(problem=physical, runs_per_state=4).policy
    reachable = physical.start_states()
    assert policy[reachable][~physical.valid[reachable]].max() < 0.005


def test_centre_feature_moves_the_policy_to_the_best_view():
    plain = SearchProblem.planar_fine()
    centred = SearchProblem.planar_fine(centre_feature=True)
    seen = np.nonzero(plain.sees_goal_mask)[0]
    assert len(seen) >= 5
    quality = plain.view_quality()
    expected_view = {}
    for name, problem in (("plain", plain), ("centred", centred)):
        policy = planar_study(problem=problem, runs_per_state=3).policy
        occupied = occupancy(problem, policy, steps=200)
        assert np.argmax(occupied) == np.argmax(quality)
        expected_view[name] = occupied @ quality
    assert expected_view["centred"] > expected_view["plain"] + 0.03


def test_learning_rate_study_shapes(spatial):
    out = learning_rate_study(spatial, alphas=(0.01, 0.1), betas=(0.2,), samples=2, iterations=50)
    assert set(out) == {("alpha", 0.01), ("alpha", 0.1), ("beta", 0.2)}
    assert out[("alpha", 0.1)].shape == (51, 3)


def test_images_rendered_in_a_worker_process_equal_those_rendered_here():
    """``render_in="process"`` (the default where torch's triton is installed: Mesa's EGL and
    triton's LLVM crash in one process) renders in a worker and never makes an OpenGL context
    here; the images and so the whole problem are the same."""
    here = SearchProblem.planar(render_in="here")
    worker = SearchProblem.planar(render_in="process")
    assert not worker.scene.renders and here.scene.renders
    for a, b in zip(here.images, worker.images):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(here.state_features, worker.state_features)
    np.testing.assert_array_equal(here.next_state, worker.next_state)
    with pytest.raises(RuntimeError, match="render=False"):
        worker.scene.render(worker.joint_positions(0))
    with pytest.raises(ValueError, match="render_in"):
        SearchProblem.planar(render_in="gpu")
