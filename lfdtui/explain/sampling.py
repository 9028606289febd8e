"""Adaptive sampling of explanatory trajectories.

The sample keeps the population's successful:unsuccessful ratio, rounding the number of
unsuccessful trajectories up: u = ceil(k * unsuccessful / total). Within a category the
trajectories are spread over the map by greedy farthest-point selection: the first is drawn at
random (seeded); each next one is the candidate whose start cell is farthest (Manhattan
distance) from every cell of the trajectories already chosen, ties drawn at random. So shown
trajectories start in different regions and do not retrace each other.
"""

from __future__ import annotations

import numpy as np

from lfdtui.explain.rollout import RolloutSummary, Trajectory, rollout, summarise_rollouts
from lfdtui.world.dynamics import GridWorld


def category_counts(n_successful: int, n_unsuccessful: int, k: int) -> tuple[int, int]:
    """(successful, unsuccessful) counts to show out of k, in exact integer arithmetic.

    When a category has fewer trajectories than its share, the other fills the sample.
    """
    total = n_successful + n_unsuccessful
    k = min(k, total)
    if total == 0:
        return 0, 0
    unsuccessful = -(-k * n_unsuccessful // total)  # ceil
    successful = k - unsuccessful
    if successful > n_successful:
        successful, unsuccessful = n_successful, k - n_successful
    return successful, unsuccessful


def spread_sample(
    world: GridWorld,
    policy: np.ndarray,
    starts: np.ndarray,
    count: int,
    terminals: set[int] | frozenset[int],
    rng: np.random.Generator,
    step_bound: int | None = None,
) -> list[Trajectory]:
    """Roll out `count` of `starts` (M,), chosen by greedy farthest-point selection.

    Only the chosen trajectories are rolled out, so the cost is O(count * M * L).
    """
    if count <= 0 or len(starts) == 0:
        return []
    cells = world.map.cells
    start_cells = cells[starts]  # (M, 2)
    nearest = np.full(len(starts), np.iinfo(np.int64).max)  # (M,) distance to shown cells
    chosen: list[Trajectory] = []
    for _ in range(min(count, len(starts))):
        candidates = np.flatnonzero(nearest == nearest.max())
        pick = int(candidates[rng.integers(len(candidates))])
        trajectory = rollout(world, policy, int(starts[pick]), terminals, step_bound)
        chosen.append(trajectory)
        shown = cells[list(trajectory.states)]  # (L, 2)
        dist = np.abs(start_cells[:, None, :] - shown[None, :, :]).sum(axis=2).min(axis=1)
        nearest = np.minimum(nearest, dist)
        nearest[pick] = -1
    return chosen


def sample_explanations(
    world: GridWorld,
    policy: np.ndarray,
    terminals: set[int] | frozenset[int],
    k: int,
    seed: int,
    step_bound: int | None = None,
) -> list[Trajectory]:
    """k explanatory trajectories (successful ones first), seeded by `seed`."""
    summary = summarise_rollouts(world, policy, terminals, step_bound)
    return sample_from_summary(world, policy, summary, terminals, k, seed, step_bound)


def sample_from_summary(
    world: GridWorld,
    policy: np.ndarray,
    summary: RolloutSummary,
    terminals: set[int] | frozenset[int],
    k: int,
    seed: int,
    step_bound: int | None = None,
) -> list[Trajectory]:
    """As `sample_explanations`, reusing an already computed rollout summary."""
    rng = np.random.default_rng(seed)
    good = summary.starts[summary.successful]
    bad = summary.starts[~summary.successful]
    n_good, n_bad = category_counts(len(good), len(bad), k)
    return spread_sample(world, policy, good, n_good, terminals, rng, step_bound) + spread_sample(
        world, policy, bad, n_bad, terminals, rng, step_bound
    )
