"""Robot performance under each definition of `PERFORMANCE_DEFINITIONS`.

For a policy, every free non-goal start is rolled out noise-free (`lfdtui.explain`); a start
counts as a success under

- ``t_u``: the rollout ends in T_u, a state some valid demonstration ended in;
- ``any_goal``: it ends in any goal;
- ``rule_target``: it ends in a goal of the kind the budget rule targets from that start
  (`BudgetTable.targets_preferred`).

Performance is the share of successful starts. The one named by ``[protocol] performance``
drives the threshold, is shown, and decides which explanatory trajectories are successful.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from lfdtui.explain import OUTCOMES, RolloutSummary, summarise_rollouts
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import PERFORMANCE_DEFINITIONS
from lfdtui.study.vocab import PerformanceDefinition
from lfdtui.world.dynamics import GridWorld


def success_masks(summary: RolloutSummary, budgets: BudgetTable) -> dict[str, np.ndarray]:
    """Per definition, (M,) bool over ``summary.starts``: the start's rollout is a success."""
    target = np.where(
        budgets.targets_preferred[summary.starts],
        OUTCOMES.index("preferred"),
        OUTCOMES.index("non_preferred"),
    )
    return {
        PerformanceDefinition.T_U: summary.successful,
        PerformanceDefinition.ANY_GOAL: summary.outcome != OUTCOMES.index("none"),
        PerformanceDefinition.RULE_TARGET: summary.outcome == target,
    }


def rates(masks: dict[str, np.ndarray]) -> dict[str, float]:
    """The share of successful starts per definition (0.0 when there are no starts)."""
    return {
        name: float(masks[name].mean()) if len(masks[name]) else 0.0
        for name in PERFORMANCE_DEFINITIONS
    }


def policy_performances(
    world: GridWorld, policy: np.ndarray, terminals: Iterable[int], budgets: BudgetTable
) -> dict[str, float]:
    """All three performances of `policy` (S,) with T_u = `terminals` (state indices)."""
    return rates(success_masks(summarise_rollouts(world, policy, frozenset(terminals)), budgets))
