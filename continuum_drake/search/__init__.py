"""The actor-critic search of Ch. 4.1: ``problem`` holds the MDP on the Tendril's camera views
and Algorithm 2; ``env`` (needs the ``rl`` extra, so it is imported by name:
``continuum_drake.search.env``) wraps it as a gymnasium environment."""

from continuum_drake.search.problem import (
    Dof,
    LearningRun,
    SearchProblem,
    action_probabilities,
    actor_critic,
    image_features,
    occupancy,
)

__all__ = [
    "Dof",
    "LearningRun",
    "SearchProblem",
    "action_probabilities",
    "actor_critic",
    "image_features",
    "occupancy",
]
