"""The action budget on the `walls10` map (the first default map), with values worked by hand.

Default map (rows 0-9, cols 0-9), P at (3, 8), N at (7, 1); rule reach 7, slack 1.5, extra 2.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfdtui.study.budget import Budget, BudgetTable, action_budget
from lfdtui.study.config import BudgetRule, default_study
from lfdtui.world import GridWorld, load_map, parse_map

RULE = BudgetRule(preferred_reach=7, slack=1.5, extra=2, rule="target_distance", min_chance=0.0)
"""lfdtui's first rule, always capped (as schema-1 logs ran it)."""


@pytest.fixture(scope="module")
def world() -> GridWorld:
    return GridWorld(load_map("walls10"), slip=0.2)


def budget_at(world, cell, rule=RULE) -> Budget:
    return action_budget(world, world.map.state(cell), rule)


def test_default_rule_is_the_papers_with_the_smallest_reach_meeting_the_chance_floor():
    budget = default_study().budget
    assert budget == BudgetRule(
        preferred_reach=23, slack=1.5, extra=2, rule="preferred_distance", min_chance=0.5
    )
    world = GridWorld(load_map("default"), slip=0.2)
    assert BudgetTable(world, budget).below_floor().size == 0
    one_less = dataclasses.replace(budget, preferred_reach=22)
    assert [world.map.cell(int(s)) for s in BudgetTable(world, one_less).below_floor()] == [(0, 12)]


def test_schema1_defaults_are_the_always_capped_target_distance_rule():
    assert BudgetRule(preferred_reach=7, slack=1.5, extra=2) == RULE


def test_next_to_the_preferred_goal(world):
    # (3, 7) is one move left of P: ceil(1.5 * 1) + 2 = 4
    assert budget_at(world, (3, 7)) == Budget(
        moves=4,
        target="preferred",
        preferred_within=True,
        distance_preferred=1,
        distance_non_preferred=10,
    )


def test_preferred_exactly_at_reach(world):
    # (0, 4): 4 right then 3 down = 7 = preferred_reach -> within; ceil(10.5) + 2 = 13
    b = budget_at(world, (0, 4))
    assert (b.target, b.preferred_within, b.distance_preferred, b.moves) == (
        "preferred",
        True,
        7,
        13,
    )


def test_far_from_both_goals_keeps_the_preferred_goal_within_budget(world):
    # (0, 3): d_P = 8 > 7, d_N = 2 left + 7 down = 9; ceil(13.5) + 2 = 16; a cap at d_P - 1 = 7
    # would leave N out of reach too, so there is none: 16 moves include P (8), the target.
    b = budget_at(world, (0, 3))
    assert (b.target, b.preferred_within) == ("preferred", True)
    assert (b.distance_preferred, b.distance_non_preferred, b.moves) == (8, 9, 16)


def test_far_start_gets_a_budget_below_the_preferred_distance(world):
    # (0, 0): d_P = 11 (8 right, 3 down), d_N = 1 right + 7 down = 8 -> min(ceil(12) + 2, 10) = 10
    b = budget_at(world, (0, 0))
    assert (b.target, b.distance_preferred, b.distance_non_preferred, b.moves) == (
        "non_preferred",
        11,
        8,
        10,
    )


@pytest.mark.parametrize("name", ["walls10", "default", "maze", "open", "large48"])
def test_every_start_can_reach_its_target_within_its_budget(name):
    w = GridWorld(load_map(name), slip=0.2)
    table = BudgetTable(w, RULE)
    starts = w.start_states
    target_distance = np.where(
        table.targets_preferred[starts],
        table.distance_preferred[starts],
        table.distance_non_preferred[starts],
    )
    assert (target_distance >= 1).all() and (target_distance <= table.moves[starts]).all()


def test_next_to_the_non_preferred_goal(world):
    # (6, 1) is just above N: d_N = 1 -> ceil(1.5) + 2 = 4; d_P = 10
    b = budget_at(world, (6, 1))
    assert b == Budget(4, "non_preferred", False, 10, 1)


def test_around_walls(world):
    # (5, 3): right, right, up, right, right, up, right = 7 moves to P (walls at (3,3),(4,3),(5,6))
    b = budget_at(world, (5, 3))
    assert (b.target, b.distance_preferred, b.distance_non_preferred, b.moves) == (
        "preferred",
        7,
        4,
        13,
    )


def test_some_starts_within_and_some_not(world):
    table = BudgetTable(world, RULE)
    starts = world.start_states
    within = table.preferred_within[starts]
    assert within.any() and (~within).any()
    # counted by hand from the d_P table: 6+7+5+4+6+5+6+3+4+3 cells at 1..7 moves, plus (0, 3)
    assert int(within.sum()) == 50 and len(starts) == 86


def test_goal_start_is_refused(world):
    with pytest.raises(ValueError):
        action_budget(world, world.map.preferred[0], RULE)


def test_no_non_preferred_goal_always_targets_preferred():
    w = GridWorld(parse_map("P.........\n"))
    far = action_budget(w, w.map.state((0, 9)), RULE)  # 9 moves > reach
    assert far == Budget(
        moves=math.ceil(13.5) + 2,
        target="preferred",
        preferred_within=True,
        distance_preferred=9,
        distance_non_preferred=-1,
    )


def test_no_preferred_goal_always_targets_non_preferred():
    w = GridWorld(parse_map("N...\n"))
    b = action_budget(w, w.map.state((0, 2)), RULE)
    assert (b.target, b.preferred_within, b.distance_preferred, b.moves) == (
        "non_preferred",
        False,
        -1,
        5,
    )


def test_slack_rounding_is_exact():
    w = GridWorld(parse_map("P" + "." * 10 + "\n"))
    b = action_budget(w, w.map.state((0, 10)), BudgetRule(preferred_reach=20, slack=1.1, extra=0))
    assert b.moves == 11  # 1.1 * 10 is 11.000000000000002 in floating point


@settings(max_examples=60, deadline=None)
@given(
    reach=st.integers(0, 20),
    slack=st.floats(1.0, 3.0),
    extra=st.integers(0, 5),
    index=st.integers(0, 85),
)
def test_budget_always_covers_the_targets_shortest_path(reach, slack, extra, index):
    world = GridWorld(load_map("walls10"))
    start = int(world.start_states[index])
    b = action_budget(world, start, BudgetRule(reach, slack, extra))
    distance = b.distance_preferred if b.target == "preferred" else b.distance_non_preferred
    assert distance >= 1 and b.moves >= distance
    assert b.preferred_within == (0 <= b.distance_preferred <= b.moves)
    assert (b.target == "preferred") == b.preferred_within
    if b.distance_preferred <= reach:
        assert b.target == "preferred" and b.moves >= distance + extra
    if b.target == "non_preferred":
        # Out of reach for real: fewer moves than the preferred goal's distance.
        assert b.moves < b.distance_preferred


def test_table_matches_distances(world):
    table = BudgetTable(world, RULE)
    d_p = world.distances_to(world.map.preferred)
    assert np.array_equal(table.distance_preferred, d_p)
    starts = world.start_states
    pref = table.targets_preferred[starts]
    d_n = table.distance_non_preferred[starts]
    near = d_p[starts] <= 7
    towards_n = np.ceil(1.5 * d_n) + 2
    towards_n = np.where(d_n <= d_p[starts] - 1, np.minimum(towards_n, d_p[starts] - 1), towards_n)
    expected = np.where(near, np.ceil(1.5 * d_p[starts]) + 2, towards_n)
    assert np.array_equal(pref, d_p[starts] <= expected)
    assert np.array_equal(table.moves[starts], expected.astype(int))
