"""A sham explainer: trajectories that look like the robot's but come from a decoy robot.

A control for simulated pilots (`lfdtui simulate --explainer sham`): it shows as many
successful and unsuccessful trajectories as the adaptive explainer would for the participant's
robot (the same counts, so the same labels on screen), spread over the map the same way, but
rolled out from a *decoy* policy that knows nothing of the participant's demonstrations. Any
advantage a simulated teacher draws from sham explanations is an advantage of being shown
something, not of being shown its own robot.

The decoy is a plausible robot, not noise: the map's start cells are split into regions (the
cells nearest each of `DECOY_REGIONS` random anchor starts); the robot in a region takes a
shortest path to one goal cell drawn for that region, or, with probability `DECOY_DRIFT`, keeps
moving in one drawn direction until a wall stops it (a robot that misses every goal there).
The decoy depends only on the participant's seed, so one participant sees one decoy robot all
session; when that robot cannot fill the adaptive counts under the participant's T_u (e.g. it
has too few failures), the participant's next decoy is tried, up to `MAX_DECOYS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from lfdtui.explain.rollout import RolloutSummary, Trajectory, summarise_rollouts
from lfdtui.explain.sampling import category_counts, spread_sample
from lfdtui.world.dynamics import GridWorld

DECOY_REGIONS = 4
DECOY_DRIFT = 0.25
MAX_DECOYS = 20


def decoy_policy(world: GridWorld, rng: np.random.Generator) -> np.ndarray:
    """(S,) action per state of a decoy robot drawn by `rng` (see the module docstring)."""
    starts = world.start_states
    cells = world.map.cells
    anchors = rng.choice(starts, size=min(DECOY_REGIONS, len(starts)), replace=False)
    nearest = np.abs(cells[:, None, :] - cells[anchors][None, :, :]).sum(axis=2).argmin(axis=1)
    goals = np.asarray(world.map.goals)
    policy = np.zeros(world.n_states, dtype=np.int64)
    for region in range(len(anchors)):
        members = np.flatnonzero(nearest == region)
        if rng.random() < DECOY_DRIFT:
            policy[members] = int(rng.integers(world.next_state.shape[1]))
            continue
        distance = world.distances_to([int(rng.choice(goals))]).astype(float)
        distance[distance < 0] = np.inf
        moves = distance[world.next_state[members]]  # (R, A)
        policy[members] = moves.argmin(axis=1)
    return policy


def sham_sample(
    world: GridWorld,
    policy: np.ndarray,
    summary: RolloutSummary,
    terminals: frozenset[int],
    k: int,
    seed: int,
    participant_seed: int,
    success_of: Callable[[RolloutSummary], np.ndarray],
) -> list[Trajectory]:
    """k decoy trajectories with the adaptive explainer's counts for `summary` (the
    participant's robot; `policy` is not used), labelled by `success_of` (the study's
    performance definition applied to the decoy's rollouts); successful ones first."""
    n_good, n_bad = category_counts(
        int(summary.successful.sum()), int((~summary.successful).sum()), k
    )
    for attempt in range(MAX_DECOYS):
        decoy = decoy_policy(world, np.random.default_rng([participant_seed, attempt]))
        decoy_summary = summarise_rollouts(world, decoy, terminals)
        successful = success_of(decoy_summary)
        if successful.sum() >= n_good and (~successful).sum() >= n_bad:
            break
    rng = np.random.default_rng(seed)
    good, bad = decoy_summary.starts[successful], decoy_summary.starts[~successful]
    n_good, n_bad = min(n_good, len(good)), min(n_bad, len(bad))
    label = dict(zip(decoy_summary.starts.tolist(), successful.tolist(), strict=True))
    sample = spread_sample(world, decoy, good, n_good, terminals, rng) + spread_sample(
        world, decoy, bad, n_bad, terminals, rng
    )
    return [replace(t, successful=bool(label[t.start])) for t in sample]
