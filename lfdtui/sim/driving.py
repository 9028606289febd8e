"""Driving the robot toward a goal as a person would: shortest path, re-planning after slips."""

from __future__ import annotations

import numpy as np

from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld


def greedy_action(world: GridWorld, state: int, distance: np.ndarray) -> int:
    """The action whose noise-free move most reduces `distance` (S,); ties: action order."""
    moves = world.next_state[state]
    d = np.where(distance[moves] < 0, np.iinfo(np.int64).max, distance[moves])
    return int(np.argmin(d))


def drive(
    world: GridWorld, start: int, distance: np.ndarray, rng: np.random.Generator, max_moves: int
) -> Demonstration | None:
    """Drive greedily along `distance` under the slip; None if no goal within `max_moves`."""
    states: list[int] = [start]
    actions: list[int] = []
    s = start
    while not world.is_goal[s]:
        if len(actions) >= max_moves:
            return None
        a = greedy_action(world, s, distance)
        _, s = world.outcome(s, a, float(rng.random()))
        states.append(s)
        actions.append(a)
    return Demonstration(tuple(states), tuple(actions))
