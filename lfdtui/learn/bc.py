"""Tabular behavioural cloning: a learner with no reward model at all.

Policy: in a demonstrated state, the intended action pressed there most often (ties: the
first in the order up, down, left, right). In a state never demonstrated, the action of the
nearest demonstrated state (Manhattan distance between cells; ties: the lowest state index).
Reward: the demonstrated visit frequency of each state, for display only.
"""

from __future__ import annotations

import time

import numpy as np

from lfdtui.learn.base import LearnResult
from lfdtui.world.demos import Demonstration, visit_counts
from lfdtui.world.dynamics import GridWorld


class BehaviouralCloning:
    name = "bc"

    def fit(
        self, world: GridWorld, demos: list[Demonstration], initial_reward: np.ndarray | None = None
    ) -> LearnResult:
        """The protocol's `fit`; with no reward model there is nothing to warm-start, so
        `initial_reward` is not used."""
        if not demos:
            raise ValueError("behavioural cloning needs at least one demonstration")
        start = time.perf_counter()
        counts = np.zeros((world.n_states, world.n_actions))
        for d in demos:
            np.add.at(counts, (np.asarray(d.states[:-1]), np.asarray(d.actions)), 1.0)
        demonstrated = np.flatnonzero(counts.sum(axis=1) > 0)
        policy = np.argmax(counts, axis=1)
        cells = world.map.cells
        undemonstrated = np.setdiff1d(np.arange(world.n_states), demonstrated)
        for chunk in np.array_split(undemonstrated, max(1, len(undemonstrated) // 2048)):
            if len(chunk) == 0:
                continue
            dist = np.abs(cells[chunk, None, :] - cells[None, demonstrated, :]).sum(axis=2)
            policy[chunk] = policy[demonstrated[np.argmin(dist, axis=1)]]
        policy[world.is_goal] = 0
        elapsed = time.perf_counter() - start
        return LearnResult(
            self.name,
            visit_counts(demos, world.n_states),
            policy,
            iterations=0,
            fit_seconds=elapsed,
            plan_seconds=0.0,
            info={"demonstrated_states": int(len(demonstrated))},
        )
