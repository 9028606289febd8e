"""The action budget of a demonstration, by a named rule (``[budget] rule``).

The participant is told: *go to the preferred goal if it can be reached within the budget,
otherwise go to the non-preferred goal.* The budget (number of key presses) is computed
from the start cell's shortest noise-free distances, in moves, ``d_P`` to the preferred goal
and ``d_N`` to the non-preferred goal (a path may not pass through the other goal). A start
is **near** the preferred goal when ``d_P <= preferred_reach``; near starts get
``moves = ceil(slack * d_P) + extra`` (room for the slips on the way) under both rules.

``preferred_distance`` (the paper's wording: "a variable action budget based on the robot's
distance to the preferred goal"): the budget depends on ``d_P`` only. A start farther away
gets ``moves = d_P - 1``: the preferred goal is out of reach for real, even without a single
slip, and every move short of it is left for the way to the non-preferred goal. So the
preferred goal is within budget exactly for the near starts.

``target_distance`` (lfdtui's first rule): a far start gets a budget for the non-preferred
goal, ``moves = ceil(slack * d_N) + extra``. When that would include the preferred goal
(``d_P <= moves``) it is capped at ``d_P - 1`` if the capped budget still gives a driver the
chance ``min_chance`` of reaching the non-preferred goal; otherwise the start is treated as
near (the preferred goal is the target, with its near budget). ``min_chance = 0`` always caps
(the rule as logs of schema 1 ran it, where three starts of the default map had 1-41%).

Under both rules the preferred goal is **within budget** iff ``d_P <= moves``, and then it
is the target; otherwise the target is the non-preferred goal. A map without a
non-preferred goal (or a start from which it cannot be reached) always targets the preferred
goal with the near budget; a map without a preferred goal always targets the non-preferred
one with ``ceil(slack * d_N) + extra``.

`BudgetTable.chance` is the probability that a participant who drives optimally under the
slip reaches the target within the budget: ``V_k(s)``, the best chance with k moves left, is
1 on the target goal, 0 on the other goal, ``V_0 = 0`` elsewhere, and
``V_k(s) = max_a sum_s' P(s' | s, a) V_{k-1}(s')``; each start reads ``V_moves(start)``.

With rule ``target_distance`` (preferred_reach 7, slack 1.5, extra 2) a start 4 moves from
the preferred goal gets ``ceil(6.0) + 2 = 8`` moves; one 11 from the preferred and 5 from the
non-preferred goal ``min(ceil(7.5) + 2, 10) = 10`` moves towards the non-preferred goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from lfdtui.study.config import BudgetRule
from lfdtui.world.dynamics import GridWorld

PREFERRED, NON_PREFERRED = "preferred", "non_preferred"


@dataclass(frozen=True)
class Budget:
    """The budget of one demonstration start.

    `moves` the number of key presses allowed; `target` "preferred" or "non_preferred";
    `preferred_within` whether the preferred goal is within the budget (then it is the target);
    `distance_preferred` / `distance_non_preferred` the shortest distances in moves (-1 if
    that goal does not exist or cannot be reached from the start).

    """

    moves: int
    target: str
    preferred_within: bool
    distance_preferred: int
    distance_non_preferred: int


def _moves(rule: BudgetRule, distance: int) -> int:
    # round() first so that e.g. 1.1 * 10 = 11.000000000000002 does not become 12
    return int(math.ceil(round(rule.slack * distance, 9))) + rule.extra


def chance_within(world: GridWorld, target: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """(S,) probability of ending in a `target` (S,) bool state within `moves` (S,) moves,
    driving optimally under the world's slip; reaching another goal first is a failure."""
    value = target.astype(float)  # V_0 (goals are absorbing)
    out = np.where(moves <= 0, value, 0.0)
    for k in range(1, int(moves.max(initial=0)) + 1):
        q = (world.probabilities * value[world.successors]).sum(axis=2)  # (S, A)
        value = np.where(world.is_goal, target.astype(float), q.max(axis=1))
        out[moves == k] = value[moves == k]
    return out


class BudgetTable:
    """Budgets of every state of `world` under `rule`, precomputed once.

    `distance_preferred` and `distance_non_preferred` are (S,) arrays (-1: unreachable or
    no such goal); `moves` (S,) int, `preferred_within` and `targets_preferred` (S,) bool;
    `chance` (S,) the optimal driver's probability of reaching the target within the budget
    (computed on first use). Goal states get 0 moves.
    """

    def __init__(self, world: GridWorld, rule: BudgetRule):
        self.world = world
        self.rule = rule
        n = world.n_states
        none = np.full(n, -1, dtype=np.int64)
        gm = world.map
        self.distance_preferred = world.distances_to(gm.preferred) if gm.preferred else none
        self.distance_non_preferred = (
            world.distances_to(gm.non_preferred) if gm.non_preferred else none.copy()
        )
        self.goal_masks = {
            kind: np.isin(np.arange(n), list(cells))
            for kind, cells in ((PREFERRED, gm.preferred), (NON_PREFERRED, gm.non_preferred))
        }
        self.moves = np.zeros(n, dtype=np.int64)
        self.targets_preferred = np.zeros(n, dtype=bool)
        {"preferred_distance": self._preferred_distance, "target_distance": self._target_distance}[
            rule.rule
        ]()
        self.moves[world.is_goal] = 0
        self.targets_preferred &= ~world.is_goal
        self.preferred_within = self.targets_preferred.copy()

    def _near(self) -> np.ndarray:
        d_p, d_n = self.distance_preferred, self.distance_non_preferred
        return (d_p >= 0) & ((d_p <= self.rule.preferred_reach) | (d_n < 0))

    def _set(self, states: np.ndarray | np.integer[Any], moves: int, preferred: bool) -> None:
        self.moves[states] = moves
        self.targets_preferred[states] = preferred

    def _preferred_distance(self) -> None:
        near, d_p = self._near(), self.distance_preferred
        for s in np.flatnonzero(~self.world.is_goal):
            if near[s]:
                self._set(s, _moves(self.rule, int(d_p[s])), True)
            elif d_p[s] >= 0:
                self._set(s, int(d_p[s]) - 1, False)
            else:
                self._set(s, _moves(self.rule, int(self.distance_non_preferred[s])), False)

    def _target_distance(self) -> None:
        near, d_p, d_n = self._near(), self.distance_preferred, self.distance_non_preferred
        capped: list[np.integer[Any]] = []
        for s in np.flatnonzero(~self.world.is_goal):
            if near[s]:
                self._set(s, _moves(self.rule, int(d_p[s])), True)
                continue
            moves = _moves(self.rule, int(d_n[s]))
            if 0 <= d_n[s] <= d_p[s] - 1 < moves:
                moves = int(d_p[s]) - 1
                capped.append(s)
            self._set(s, moves, 0 <= d_p[s] <= moves)
        if capped and self.rule.min_chance > 0:
            states = np.array(capped)
            chance = chance_within(self.world, self.goal_masks[NON_PREFERRED], self._only(states))
            too_tight = states[chance[states] < self.rule.min_chance]
            for s in too_tight:
                self._set(s, _moves(self.rule, int(d_p[s])), True)

    def _only(self, states: np.ndarray) -> np.ndarray:
        moves = np.zeros_like(self.moves)
        moves[states] = self.moves[states]
        return moves

    @cached_property
    def chance(self) -> np.ndarray:
        """(S,) the optimal driver's chance of reaching the target within the budget (0 on
        goals); computed on first use."""
        chance = np.zeros(self.world.n_states)
        for kind, preferred in ((PREFERRED, True), (NON_PREFERRED, False)):
            states = np.flatnonzero((self.targets_preferred == preferred) & ~self.world.is_goal)
            if len(states):
                values = chance_within(self.world, self.goal_masks[kind], self._only(states))
                chance[states] = values[states]
        return chance

    def below_floor(self) -> np.ndarray:
        """Start states whose chance is below the rule's ``min_chance``."""
        starts = self.world.start_states
        below: np.ndarray = starts[self.chance[starts] < self.rule.min_chance]
        return below

    def for_start(self, start: int) -> Budget:
        """The budget of a demonstration starting in state `start` (not a goal)."""
        start = int(start)
        if not 0 <= start < self.world.n_states:
            raise ValueError(f"state {start} is not a state of map {self.world.map.name!r}")
        if self.world.is_goal[start]:
            raise ValueError(f"state {start} is a goal; a demonstration cannot start there")
        return Budget(
            moves=int(self.moves[start]),
            target=PREFERRED if self.targets_preferred[start] else NON_PREFERRED,
            preferred_within=bool(self.preferred_within[start]),
            distance_preferred=int(self.distance_preferred[start]),
            distance_non_preferred=int(self.distance_non_preferred[start]),
        )


_TABLES: dict[tuple[int, BudgetRule], tuple[GridWorld, BudgetTable]] = {}


def action_budget(world: GridWorld, start: int, rule: BudgetRule) -> Budget:
    """The budget of a demonstration from `start` (cached per world and rule)."""
    key = (id(world), rule)
    cached = _TABLES.get(key)
    if cached is None or cached[0] is not world:
        if len(_TABLES) > 16:
            _TABLES.clear()
        cached = (world, BudgetTable(world, rule))
        _TABLES[key] = cached
    return cached[1].for_start(start)
