"""Explanatory trajectories: noise-free rollouts, categorisation, adaptive sampling, performance.

Works from a policy alone; it never needs to know which learner produced it.
"""

from lfdtui.explain.rollout import (
    END_REASONS,
    OUTCOMES,
    RolloutSummary,
    Trajectory,
    rollout,
    summarise_rollouts,
)
from lfdtui.explain.sampling import category_counts, sample_explanations, sample_from_summary

__all__ = [
    "END_REASONS",
    "OUTCOMES",
    "RolloutSummary",
    "Trajectory",
    "rollout",
    "summarise_rollouts",
    "category_counts",
    "sample_explanations",
    "sample_from_summary",
]
