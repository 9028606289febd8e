"""The benchmark scenario: open N x N grids and seeded demonstrations on them.

Recipe per map: `count` demonstrations from independent, uniformly random non-goal starts
(a numpy Generator seeded with `seed`, fresh for each map), each driven greedily toward the
nearer goal by noise-free shortest-path distance (ties: the preferred goal) under the slip
(0.8 intended / 0.1 / 0.1), re-planning after every slip (`lfdtui.sim.driving.drive`).
Used by `lfdtui bench` and its `--targets` rows.
"""

from __future__ import annotations

import numpy as np

from lfdtui.errors import LfdError
from lfdtui.sim.driving import drive
from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import GridMap, parse_map

DEMONSTRATIONS = 20
"""Demonstrations per benchmark map."""


def open_grid_text(n: int) -> str:
    """An n x n map with no walls, preferred goal at (n-2, n-2), non-preferred at (1, n//2)."""
    if n < 4:
        raise LfdError(f"map size {n} is too small", where="--sizes", hint="use sizes of 4 or more")
    rows = [["."] * n for _ in range(n)]
    rows[n - 2][n - 2] = "P"
    rows[1][n // 2] = "N"
    return "".join("".join(row) + "\n" for row in rows)


def open_grid(n: int) -> GridMap:
    return parse_map(open_grid_text(n), source=f"open{n}")


def bench_demonstrations(
    world: GridWorld, count: int, rng: np.random.Generator
) -> list[Demonstration]:
    """`count` demonstrations by the recipe in the module docstring.

    A drive that has not reached a goal after 10 * S moves is dropped and a new start drawn.
    """
    to_preferred = world.distances_to(world.map.preferred)
    to_non_preferred = world.distances_to(world.map.non_preferred)
    starts = world.start_states
    demos: list[Demonstration] = []
    attempts = 0
    while len(demos) < count:
        attempts += 1
        if attempts > 100 * count:
            raise LfdError(
                f"could not drive {count} demonstrations to a goal", where=f"map {world.map.name}"
            )
        start = int(starts[rng.integers(len(starts))])
        dp, dn = int(to_preferred[start]), int(to_non_preferred[start])
        prefer = dn < 0 or (0 <= dp <= dn)
        distance = to_preferred if prefer else to_non_preferred
        demo = drive(world, start, distance, rng, max_moves=10 * world.n_states)
        if demo is not None:
            demos.append(demo)
    return demos
