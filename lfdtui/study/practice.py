"""Pre-defined policies for the practice session (feedback that is not the participant's robot)."""

from __future__ import annotations

import numpy as np

from lfdtui.world.dynamics import GridWorld

PRACTICE_POLICIES = ("shortest_path",)
"""Pre-defined practice policies (``[practice] policy``). ``shortest_path``: every state moves
along a shortest noise-free path to the nearest goal (ties by the action order up, down,
left, right)."""


def practice_policy(world: GridWorld, name: str) -> np.ndarray:
    """(S,) action per state. 'shortest_path': move along a shortest path to the nearest goal
    (ties: the first action in the order up, down, left, right)."""
    if name != "shortest_path":
        raise ValueError(
            f"unknown practice policy {name!r}; choose one of {', '.join(PRACTICE_POLICIES)}"
        )
    distance = world.distances_to(list(world.map.goals)).astype(float)
    distance[distance < 0] = np.inf
    policy: np.ndarray = np.argmin(distance[world.next_state], axis=1)
    return policy
