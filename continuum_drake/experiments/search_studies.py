"""The actor-critic search studies of 4.1.5-4.1.7 on ``continuum_drake.search``'s MDP: the
planar study (Table 4.1, Fig. 4.2), the spatial theta convergence (Fig. 4.4) and the learning
rates (Figs. 4.5, 4.6); and the whole study of ``diagrams/search_study.py`` (``SearchStudy``,
``run_search_study``): those three, a virtual and a physical obstacle, and the centring feature."""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional, Union

import numpy as np

from continuum_drake.search import SearchProblem, action_probabilities, actor_critic, occupancy
from continuum_drake.tendril import Box
from continuum_drake.validation import (
    require,
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_vector,
    validate_config,
)

if TYPE_CHECKING:
    from continuum_drake.executors import DaskExecutor, InProcessExecutor, ProcessExecutor


@dataclass
class StudyResult:
    """A study: the problem, every run's final theta (runs, F), the (S, A) action
    probabilities averaged over the runs, and per-run theta histories when recorded."""

    problem: SearchProblem
    theta: np.ndarray
    policy: np.ndarray
    starts: np.ndarray
    theta_history: np.ndarray | None = None
    settings: dict = field(default_factory=dict)


def _study(problem, starts, iterations, alpha, beta, gamma, seed, record):
    run = actor_critic(
        problem, starts, iterations, alpha, beta, gamma, np.random.default_rng(seed), record
    )
    policy = action_probabilities(problem, run.theta).mean(axis=0)
    settings = dict(iterations=iterations, alpha=alpha, beta=beta, gamma=gamma, seed=seed)
    return StudyResult(problem, run.theta, policy, np.asarray(starts), run.theta_history, settings)


def planar_study(
    runs_per_state: int = 10,
    iterations: int = 1500,
    alpha: float = 0.1,
    beta: float = 0.3,
    gamma: float = 0.95,
    seed: int = 0,
    problem: Optional[SearchProblem] = None,
    record: bool = False,
) -> StudyResult:
    """4.1.5: ``runs_per_state`` runs from each start state of the planar problem."""
    problem = SearchProblem.planar() if problem is None else problem
    starts = np.repeat(problem.start_states(), runs_per_state)
    return _study(problem, starts, iterations, alpha, beta, gamma, seed, record)


def spatial_study(
    runs: int = 5,
    iterations: int = 2000,
    alpha: float = 0.1,
    beta: float = 0.2,
    gamma: float = 0.95,
    seed: int = 0,
    problem: Optional[SearchProblem] = None,
) -> StudyResult:
    """4.1.6: ``runs`` runs from random start states of the spatial problem, theta recorded."""
    problem = SearchProblem.spatial() if problem is None else problem
    starts = np.random.default_rng([seed, 1]).choice(problem.start_states(), runs)
    return _study(problem, starts, iterations, alpha, beta, gamma, seed, True)


def learning_rate_run(
    problem: SearchProblem,
    key: str,
    index: int,
    value: float,
    samples: int = 10,
    iterations: int = 2000,
    alpha: float = 0.1,
    beta: float = 0.2,
    gamma: float = 0.95,
    seed: int = 0,
) -> np.ndarray:
    """One curve of 4.1.7: the mean theta history (iterations + 1, F) over ``samples``
    random-start runs with ``key`` ("alpha" or "beta") set to ``value`` (the ``index``-th of its
    list; it seeds the runs) and the other rate at ``beta`` or ``alpha``."""
    a, b = (value, beta) if key == "alpha" else (alpha, value)
    rng = np.random.default_rng([seed, index, key == "beta"])
    starts = rng.choice(problem.start_states(), samples)
    return actor_critic(
        problem, starts, iterations, a, b, gamma, rng, record=True
    ).theta_history.mean(axis=0)


def learning_rate_study(
    problem: SearchProblem,
    alphas: Sequence[float] = (0.001, 0.01, 0.1, 0.5, 1.0),
    betas: Sequence[float] = (0.002, 0.02, 0.2, 0.3, 0.6, 1.0),
    samples: int = 10,
    iterations: int = 2000,
    alpha: float = 0.1,
    beta: float = 0.2,
    gamma: float = 0.95,
    seed: int = 0,
) -> dict[tuple[str, float], np.ndarray]:
    """4.1.7: mean theta history (iterations + 1, F) over ``samples`` random-start runs for
    each alpha (at ``beta``) and each beta (at ``alpha``). Returns {("alpha", value): mean,
    ("beta", value): mean}."""
    return {
        (key, value): learning_rate_run(
            problem, key, i, value, samples, iterations, alpha, beta, gamma, seed
        )
        for key, values in (("alpha", alphas), ("beta", betas))
        for i, value in enumerate(values)
    }


# ----- the whole study of diagrams/search_study.py ----------------------------------------------

SLAB = Box(size=(0.05, 0.4, 0.3), center=(-0.2, 0.0, 0.3))
"""A physical obstacle just left of the straight proximal section."""

THETA_NAMES = ("theta_1 (dI_avg)", "theta_2 (dS_obj)", "theta_3 (B)")
"""The policy weights, in feature order."""

PLANAR_STATES = 15
"""States of ``SearchProblem.planar()`` (3 proximal x 5 distal bends)."""

CENTRING_CASES = (("S_obj only (4.1.4)", False), ("with centring feature and reward", True))
"""(label, centre_feature) of the centring comparison on ``SearchProblem.planar_fine``."""


def table_4_1(problem: SearchProblem, policy: np.ndarray) -> tuple[str, str]:
    """Table 4.1's form: rows actions, columns states S1..S15, entries percent. Returns (csv,
    markdown)."""
    header = ["action"] + [f"S{s + 1}" for s in range(problem.num_states)]
    rows = [
        [name] + [f"{100 * p:.1f}" for p in policy[:, a]]
        for a, name in enumerate(problem.action_names)
    ]
    csv = "\n".join(",".join(r) for r in [header] + rows) + "\n"
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    return csv, "\n".join(md) + "\n"


def into_goal_probability(problem: SearchProblem, policy: np.ndarray) -> dict[str, float]:
    """For each non-seeing start state next to a seeing one: the probability of stepping into a
    seeing state."""
    sees = problem.sees_goal_mask
    out = {}
    for s in problem.start_states():
        into = [
            a
            for a in range(problem.num_actions)
            if problem.valid[s, a] and not problem.is_stay[a] and sees[problem.next_state[s, a]]
        ]
        if not sees[s] and into:
            out[f"S{s + 1}"] = float(policy[s, into].sum())
    return out


def _positive_list(name, values):
    if len(values) == 0:
        raise ValueError(f"{name} must list at least one value")
    for i, value in enumerate(values):
        require_positive(f"{name}[{i}]", value)


@dataclass
class SlabSettings:
    """The physical obstacle (a ``tendril.Box``): full side lengths ``size`` and centre
    ``center`` [m]."""

    size: list[float] = field(default_factory=lambda: list(SLAB.size))
    center: list[float] = field(default_factory=lambda: list(SLAB.center))

    def __post_init__(self):
        require_fields(self)
        require_vector("slab.size", self.size, 3, lambda x: x > 0, "3 finite numbers > 0")
        require_vector("slab.center", self.center, 3)

    def box(self) -> Box:
        return Box(size=tuple(self.size), center=tuple(self.center))


@dataclass
class SearchStudy:
    """The studies of ``diagrams/search_study.py`` (defaults: the full run of 4.1.5-4.1.7)."""

    planar_runs_per_state: int = 10
    """4.1.5: runs from each of the 15 planar states."""
    planar_iterations: int = 1500
    planar_alpha: float = 0.1
    planar_beta: float = 0.3
    spatial_runs: int = 5
    """4.1.6: runs from random start states of the 135 spatial states."""
    spatial_iterations: int = 2000
    spatial_alpha: float = 0.1
    """Also the learning-rate study's alpha while beta varies."""
    spatial_beta: float = 0.2
    """Also the learning-rate study's beta while alpha varies."""
    gamma: float = 0.95
    rate_alphas: list[float] = field(default_factory=lambda: [0.001, 0.01, 0.1, 0.5, 1.0])
    """4.1.7 (Fig. 4.5): the alphas compared."""
    rate_betas: list[float] = field(default_factory=lambda: [0.002, 0.02, 0.2, 0.3, 0.6, 1.0])
    """4.1.7 (Fig. 4.6): the betas compared."""
    rate_samples: int = 10
    rate_iterations: int = 2000
    obstacle_runs_per_state: int = 10
    """Planar runs per state with each obstacle."""
    forbidden_state: int = 4
    """The virtual obstacle: the planar state S<n> the robot may not enter (1-15)."""
    slab: SlabSettings = field(default_factory=SlabSettings)
    centring_runs_per_state: int = 10
    """Planar runs per state of the finer grid, with and without the centring feature."""
    centring_steps: int = 200
    """Steps of the learned policy after which the occupancy is measured."""
    seed: int = 0
    quick: bool = False
    """A short check run: results are marked quick and get no verdict in the report."""

    def __post_init__(self):
        require_fields(self)
        for name in (
            "planar_runs_per_state",
            "planar_iterations",
            "spatial_runs",
            "spatial_iterations",
            "rate_samples",
            "rate_iterations",
            "obstacle_runs_per_state",
            "centring_runs_per_state",
            "centring_steps",
        ):
            require_int(name, getattr(self, name), 1)
        for name in ("planar_alpha", "planar_beta", "spatial_alpha", "spatial_beta"):
            require_positive(name, getattr(self, name))
        require("gamma", self.gamma, lambda x: 0 < x < 1, "in (0, 1)")
        _positive_list("rate_alphas", self.rate_alphas)
        _positive_list("rate_betas", self.rate_betas)
        require_int("forbidden_state", self.forbidden_state, 1)
        if self.forbidden_state > PLANAR_STATES:
            raise ValueError(
                f"forbidden_state must be a planar state 1-{PLANAR_STATES}, "
                f"got {self.forbidden_state}"
            )
        require_instance("slab", self.slab, SlabSettings)
        require_int("seed", self.seed, 0)

    @classmethod
    def quick_study(cls) -> "SearchStudy":
        """The ``--quick`` sizes: 2 runs per planar state, shorter spatial and learning-rate
        runs."""
        return cls(
            planar_runs_per_state=2,
            spatial_iterations=500,
            rate_samples=2,
            rate_iterations=300,
            obstacle_runs_per_state=2,
            centring_runs_per_state=3,
            quick=True,
        )

    @property
    def virtual_obstacle_name(self) -> str:
        """The virtual obstacle case's name in results.json and the figure names."""
        return f"virtual_forbid_S{self.forbidden_state}"


@dataclass
class SearchStudyRun:
    """What ``run_search_study`` returns: ``results`` (results.json's dict) and what the figures
    need."""

    settings: SearchStudy
    results: dict
    planar: StudyResult
    spatial: StudyResult
    rates: dict
    """{("alpha" | "beta", value): mean theta history (iterations + 1, F)}."""
    obstacles: dict
    """{name: (problem, averaged policy)} of the virtual and physical obstacle cases."""
    centring_problem: SearchProblem
    occupancy: dict
    """{label: (S,) occupancy after ``centring_steps``} for each of ``CENTRING_CASES``."""


_PROBLEMS = {}
"""The problems this process has built, by ``_problem_key`` (a ``SearchProblem`` holds Drake
objects: it does not pickle, so each worker builds its own)."""


def _problem_key(kind, settings, extra=None):
    if kind == "virtual":
        return ("virtual", settings.forbidden_state)
    if kind == "slab":
        return ("slab", tuple(settings.slab.size), tuple(settings.slab.center))
    if kind == "fine":
        return ("fine", bool(extra))
    return (kind,)


def _problem(key):
    if key not in _PROBLEMS:
        kind = key[0]
        if kind == "planar":
            problem = SearchProblem.planar()
        elif kind == "spatial":
            problem = SearchProblem.spatial()
        elif kind == "virtual":
            problem = SearchProblem.planar(forbidden_states=[key[1] - 1])
        elif kind == "slab":
            problem = SearchProblem.planar(obstacles=[Box(size=key[1], center=key[2])])
        else:
            problem = SearchProblem.planar_fine(centre_feature=key[1])
        _PROBLEMS[key] = problem
    return _PROBLEMS[key]


def search_stage(case: tuple[str, SearchStudy, Any]) -> dict[str, Any] | np.ndarray:
    """One independent part of ``run_search_study``, run by an executor: ``case`` is (kind,
    settings, detail) with kind "planar", "spatial", "rate" (detail (key, index, value)),
    "obstacle" (detail "virtual" or "slab") or "centring" (detail: the centre feature, bool).
    Builds its problem where it runs and returns arrays only."""
    kind, s, detail = case
    if kind == "planar":
        problem = _problem(("planar",))
        start = time.perf_counter()
        run = planar_study(
            s.planar_runs_per_state,
            s.planar_iterations,
            s.planar_alpha,
            s.planar_beta,
            s.gamma,
            s.seed,
            problem,
        )
        return {
            "theta": run.theta,
            "policy": run.policy,
            "starts": run.starts,
            "wall_s": time.perf_counter() - start,
        }
    if kind == "spatial":
        run = spatial_study(
            s.spatial_runs,
            s.spatial_iterations,
            s.spatial_alpha,
            s.spatial_beta,
            s.gamma,
            s.seed,
            _problem(("spatial",)),
        )
        return {
            "theta": run.theta,
            "policy": run.policy,
            "starts": run.starts,
            "theta_history": run.theta_history,
        }
    if kind == "rate":
        key, index, value = detail
        return learning_rate_run(
            _problem(("spatial",)),
            key,
            index,
            value,
            s.rate_samples,
            s.rate_iterations,
            s.spatial_alpha,
            s.spatial_beta,
            s.gamma,
            s.seed,
        )
    if kind == "obstacle":
        problem = _problem(_problem_key(detail, s))
        return planar_study(
            s.obstacle_runs_per_state,
            s.planar_iterations,
            s.planar_alpha,
            s.planar_beta,
            s.gamma,
            s.seed,
            problem,
        ).policy
    if kind == "centring":
        problem = _problem(_problem_key("fine", s, detail))
        policy = planar_study(
            s.centring_runs_per_state,
            s.planar_iterations,
            s.planar_alpha,
            s.planar_beta,
            s.gamma,
            s.seed,
            problem,
        ).policy
        return occupancy(problem, policy, steps=s.centring_steps)
    raise ValueError(f"search_stage: unknown kind {kind!r}")


def search_cases(settings: SearchStudy) -> list[tuple[str, SearchStudy, Any]]:
    """The ``search_stage`` cases of ``settings``, in ``run_search_study``'s order."""
    s = settings
    rates = [
        ("rate", s, (key, i, value))
        for key, values in (("alpha", s.rate_alphas), ("beta", s.rate_betas))
        for i, value in enumerate(values)
    ]
    return (
        [("planar", s, None), ("spatial", s, None)]
        + rates
        + [("obstacle", s, "virtual"), ("obstacle", s, "slab")]
        + [("centring", s, centre) for _, centre in CENTRING_CASES]
    )


def run_search_study(
    settings: Optional[SearchStudy] = None,
    progress: Optional[Callable[[str], Any]] = None,
    executor: Optional[Union["InProcessExecutor", "ProcessExecutor", "DaskExecutor"]] = None,
) -> SearchStudyRun:
    """Run every study of ``settings`` (a ``SearchStudy``, default the full run) as
    ``search_stage`` cases on ``executor`` (``continuum_drake.executors``; default in this
    process, one after another); ``progress(message)`` is told as cases finish. Seeded results
    are the same on every executor. Raises ``SweepError`` (with the finished results) if a case
    fails. Returns ``SearchStudyRun``."""
    from continuum_drake.analysis import SweepError
    from continuum_drake.executors import InProcessExecutor, failures

    settings = SearchStudy() if settings is None else validate_config(settings)
    say = progress if progress is not None else (lambda message: None)
    s = settings
    total = time.perf_counter()
    cases = search_cases(s)
    names = [
        kind
        if detail is None
        else f"{kind} {detail[0]}={detail[2]:g}"
        if kind == "rate"
        else f"{kind} {detail}"
        for kind, _, detail in cases
    ]
    say(
        f"{len(cases)} cases: planar (Table 4.1, Fig. 4.2), spatial (Fig. 4.4), "
        f"learning rates (Figs. 4.5, 4.6), "
        f"obstacles, centring"
    )
    executor = InProcessExecutor() if executor is None else executor
    outcomes = executor.map(
        search_stage, cases, progress=lambda done, count: say(f"[{done}/{count}] cases done")
    )
    failed = failures(outcomes)
    if failed:
        raise SweepError(failed, outcomes)
    out = dict(zip(names, outcomes))
    results = {}

    planar_problem = _problem(("planar",))
    planar = StudyResult(
        planar_problem,
        out["planar"]["theta"],
        out["planar"]["policy"],
        out["planar"]["starts"],
        settings=dict(
            iterations=s.planar_iterations,
            alpha=s.planar_alpha,
            beta=s.planar_beta,
            gamma=s.gamma,
            seed=s.seed,
        ),
    )
    results["planar_study_wall_s"] = out["planar"]["wall_s"]
    sees = planar_problem.sees_goal_mask
    stay = planar.policy[:, planar_problem.is_stay].sum(axis=1)
    results["planar"] = {
        "goal_seeing_states": {
            f"S{i + 1}": planar_problem.features(i)[1] for i in np.nonzero(sees)[0]
        },
        "into_goal_probability": into_goal_probability(planar_problem, planar.policy),
        "max_boundary_probability": float(planar.policy[~planar_problem.valid].max()),
        "stay_probability": {f"S{i + 1}": float(stay[i]) for i in np.nonzero(sees)[0]},
        "theta_mean": planar.theta.mean(axis=0).tolist(),
        "theta_std": planar.theta.std(axis=0).tolist(),
    }

    spatial_problem = _problem(("spatial",))
    sp = out["spatial"]
    spatial = StudyResult(
        spatial_problem,
        sp["theta"],
        sp["policy"],
        sp["starts"],
        sp["theta_history"],
        dict(
            iterations=s.spatial_iterations,
            alpha=s.spatial_alpha,
            beta=s.spatial_beta,
            gamma=s.gamma,
            seed=s.seed,
        ),
    )
    results["spatial"] = {
        "goal_seeing_states": int(spatial_problem.sees_goal_mask.sum()),
        "theta_mean": spatial.theta.mean(axis=0).tolist(),
        "theta_std": spatial.theta.std(axis=0).tolist(),
    }

    rates = {
        (detail[0], detail[2]): out[name]
        for (kind, _, detail), name in zip(cases, names)
        if kind == "rate"
    }
    results["learning_rates_final_theta"] = {
        f"{k}={v:g}": m[-1].tolist() for (k, v), m in rates.items()
    }

    obstacles = {}
    for detail, name in (("virtual", s.virtual_obstacle_name), ("slab", "physical_slab")):
        problem, policy = _problem(_problem_key(detail, s)), out[f"obstacle {detail}"]
        obstacles[name] = (problem, policy)
        reachable = problem.start_states()
        results[name] = {
            "blocked_states": [f"S{i + 1}" for i in sorted(problem.blocked)],
            "max_invalid_probability": float(policy[reachable][~problem.valid[reachable]].max()),
            "into_goal_probability": into_goal_probability(problem, policy),
        }

    occupied = {label: out[f"centring {centre}"] for label, centre in CENTRING_CASES}
    problem = _problem(_problem_key("fine", s, CENTRING_CASES[-1][1]))
    quality = problem.view_quality()
    results["centring"] = {
        label: {
            "expected_view_quality": float(occ @ quality),
            "occupancy_of_best_view": float(occ[np.argmax(quality)]),
        }
        for label, occ in occupied.items()
    }
    results["centring"]["best_view"] = problem.state_name(int(np.argmax(quality)))
    results["total_wall_s"] = time.perf_counter() - total
    return SearchStudyRun(settings, results, planar, spatial, rates, obstacles, problem, occupied)


__all__ = [
    "StudyResult",
    "planar_study",
    "spatial_study",
    "learning_rate_run",
    "learning_rate_study",
    "search_stage",
    "search_cases",
    "SLAB",
    "THETA_NAMES",
    "PLANAR_STATES",
    "CENTRING_CASES",
    "table_4_1",
    "into_goal_probability",
    "SlabSettings",
    "SearchStudy",
    "SearchStudyRun",
    "run_search_study",
]
