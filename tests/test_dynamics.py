"""Grid-world dynamics (lfdtui.world.dynamics), worked by hand, and demonstrations."""

from __future__ import annotations

import numpy as np
import pytest

from dense_reference import dense_transitions
from helpers import make_demo, make_world
from lfdtui.errors import DemoError
from lfdtui.world import GridWorld, load_map, parse_demonstrations

UP, DOWN, LEFT, RIGHT = range(4)


def next_state_distribution(world: GridWorld, s: int, a: int) -> dict[int, float]:
    """{s': P(s'|s,a)} for the s' with non-zero probability, via transition_probability."""
    out = {s2: world.transition_probability(s, a, s2) for s2 in range(world.n_states)}
    return {s2: p for s2, p in out.items() if p > 0}


def assert_distribution(actual: dict[int, float], expected: dict[int, float]):
    assert set(actual) == set(expected), (actual, expected)
    for s2, p in expected.items():
        assert actual[s2] == pytest.approx(p, abs=1e-12), (s2, actual, expected)


# 1x3 corridor: state 0 (0,0), 1 (0,1), 2 = P (0,2)
@pytest.mark.parametrize(
    "action, expected",
    [
        (UP, {0: 0.9, 1: 0.1}),  # up bumps the border (0.8), slips left (stays, 0.1), right (0.1)
        (DOWN, {0: 0.9, 1: 0.1}),
        (LEFT, {0: 1.0}),  # left bumps; both slips (up, down) bump too
        (RIGHT, {0: 0.2, 1: 0.8}),  # right moves; both slips bump
    ],
)
def test_corridor_left_cell(action, expected):
    world = make_world("..P")
    assert_distribution(next_state_distribution(world, 0, action), expected)


@pytest.mark.parametrize(
    "action, expected",
    [
        (UP, {1: 0.8, 0: 0.1, 2: 0.1}),
        (DOWN, {1: 0.8, 0: 0.1, 2: 0.1}),
        (LEFT, {0: 0.8, 1: 0.2}),
        (RIGHT, {2: 0.8, 1: 0.2}),
    ],
)
def test_corridor_middle_cell(action, expected):
    world = make_world("..P")
    assert_distribution(next_state_distribution(world, 1, action), expected)


# .#.     states 0 (0,0), 1 (0,2)
# ..P     states 2 (1,0), 3 (1,1), 4 = P (1,2)
WALLED = ".#.\n..P"


@pytest.mark.parametrize(
    "state, action, expected",
    [
        (3, UP, {3: 0.8, 2: 0.1, 4: 0.1}),  # wall above: stays; slips left/right
        (3, DOWN, {3: 0.8, 2: 0.1, 4: 0.1}),  # border below
        (3, RIGHT, {4: 0.8, 3: 0.2}),  # slips up (wall) and down (border) both stay
        (3, LEFT, {2: 0.8, 3: 0.2}),
        (0, RIGHT, {0: 0.9, 2: 0.1}),  # wall to the right (0.8), slip up = border (0.1)
        (0, DOWN, {2: 0.8, 0: 0.2}),  # slips left = border, right = wall
        (1, LEFT, {1: 0.9, 4: 0.1}),  # wall to the left, slip down onto the goal
        (1, DOWN, {4: 0.8, 1: 0.2}),
    ],
)
def test_next_to_a_wall(state, action, expected):
    world = make_world(WALLED)
    assert_distribution(next_state_distribution(world, state, action), expected)


def test_goals_absorb():
    world = make_world(WALLED)
    for a in range(4):
        assert_distribution(next_state_distribution(world, 4, a), {4: 1.0})
        assert world.next_state[4, a] == 4
        assert world.outcome(4, a, 0.95)[1] == 4


def test_deterministic_moves():
    world = make_world(WALLED)
    # rows: states, columns: up, down, left, right
    expected = [[0, 2, 0, 0], [1, 4, 1, 1], [0, 2, 2, 3], [3, 3, 2, 4], [4, 4, 4, 4]]
    np.testing.assert_array_equal(world.next_state, expected)


@pytest.mark.parametrize("name", ["default", "open", "maze"])
@pytest.mark.parametrize("slip", [0.0, 0.2, 0.5])
def test_sparse_transitions_equal_dense_reference(name, slip):
    world = GridWorld(load_map(name), slip=slip)
    S = world.n_states
    assert world.successors.shape == (S, 4, 3)
    assert world.probabilities.shape == (S, 4, 3)
    dense = np.zeros((S, 4, S))
    rows, acts = np.meshgrid(np.arange(S), np.arange(4), indexing="ij")
    for k in range(3):
        np.add.at(dense, (rows, acts, world.successors[:, :, k]), world.probabilities[:, :, k])
    np.testing.assert_allclose(dense, dense_transitions(world.map, slip), atol=1e-15)
    np.testing.assert_allclose(world.probabilities.sum(axis=2), 1.0, atol=1e-15)
    assert (world.probabilities >= 0).all()
    # transition_probability sums duplicate successors (spot-check every state, one action each)
    for s in range(S):
        a = s % 4
        total = sum(world.transition_probability(s, a, s2) for s2 in set(world.successors[s, a]))
        assert total == pytest.approx(1.0, abs=1e-12)
        for s2 in set(world.successors[s, a]):
            assert world.transition_probability(s, a, s2) == pytest.approx(
                dense[s, a, s2], abs=1e-15
            )


def test_no_state_by_state_arrays_on_the_huge_map():
    world = GridWorld(load_map("huge128"))
    S = world.n_states
    assert S > 10_000
    assert world.successors.shape == (S, 4, 3)
    assert world.probabilities.shape == (S, 4, 3)
    assert world.next_state.shape == (S, 4)
    for value in vars(world).values():
        if isinstance(value, np.ndarray):
            assert value.size <= 12 * S


@pytest.mark.parametrize(
    "u, actual",
    [
        (0.0, UP),
        (0.5, UP),
        (0.7999, UP),
        (0.8, LEFT),
        (0.85, LEFT),
        (0.8999, LEFT),
        (0.9, RIGHT),
        (0.95, RIGHT),
        (0.99999, RIGHT),
    ],
)
def test_outcome_thresholds_for_up(u, actual):
    world = make_world("..P")
    expected_next = {UP: 1, LEFT: 0, RIGHT: 2}[actual]
    assert world.outcome(1, UP, u) == (actual, expected_next)


@pytest.mark.parametrize("u, actual", [(0.79, LEFT), (0.8, UP), (0.89, UP), (0.9, DOWN)])
def test_outcome_thresholds_for_left(u, actual):
    world = make_world("...\n...\n..P")
    centre = world.map.state((1, 1))
    expected_next = {LEFT: (1, 0), UP: (0, 1), DOWN: (2, 1)}[actual]
    assert world.outcome(centre, LEFT, u) == (actual, world.map.state(expected_next))


def test_outcome_thresholds_follow_slip():
    world = make_world("...\n...\n..P", slip=0.4)
    assert world.outcome(4, UP, 0.59)[0] == UP
    assert world.outcome(4, UP, 0.6)[0] == LEFT
    assert world.outcome(4, UP, 0.79)[0] == LEFT
    assert world.outcome(4, UP, 0.8)[0] == RIGHT
    noiseless = make_world("...\n...\n..P", slip=0.0)
    assert all(noiseless.outcome(4, a, 0.999999)[0] == a for a in range(4))


def test_outcome_lands_on_the_listed_successors(default_world):
    w = default_world
    for s in w.start_states:
        for a in range(4):
            for k, u in enumerate((0.4, 0.85, 0.95)):
                assert w.outcome(int(s), a, u)[1] == w.successors[s, a, k]


@pytest.mark.parametrize("slip", [-0.1, 1.0, 1.5])
def test_slip_must_be_a_probability_below_one(slip):
    with pytest.raises(ValueError):
        make_world("..P", slip=slip)


DIST_MAP = """
....
.##.
..#P
N...
"""
_ = None
# Paths may not pass through the other goal; -1 where unreachable.
TO_P = [[5, 4, 3, 2], [6, _, _, 1], [5, 4, _, 0], [-1, 3, 2, 1]]
TO_N = [[3, 4, 5, 6], [2, _, _, 7], [1, 2, _, -1], [0, 1, 2, 3]]
TO_BOTH = [[3, 4, 3, 2], [2, _, _, 1], [1, 2, _, 0], [0, 1, 2, 1]]


def distance_grid(world, dist):
    rows, cols = world.map.shape
    return [
        [
            None if world.map.state_of[r, c] < 0 else int(dist[world.map.state_of[r, c]])
            for c in range(cols)
        ]
        for r in range(rows)
    ]


def test_distances_to_by_hand():
    world = make_world(DIST_MAP)
    assert distance_grid(world, world.distances_to(world.map.preferred)) == TO_P
    assert distance_grid(world, world.distances_to(world.map.non_preferred)) == TO_N
    assert distance_grid(world, world.distances_to(world.map.goals)) == TO_BOTH


def test_distances_to_a_free_cell():
    world = make_world(DIST_MAP)
    d = world.distances_to([world.map.state((0, 0))])
    assert distance_grid(world, d) == [[0, 1, 2, 3], [1, _, _, 4], [2, 3, _, -1], [-1, 4, 5, 6]]


# --- demonstrations -----------------------------------------------------------------------


def test_parse_demonstrations_accepts_slips_and_rejects_impossible_steps():
    world = make_world(WALLED)
    good = {
        "demonstrations": [
            {"states": [[1, 0], [1, 1], [1, 1], [1, 2]], "actions": ["right", "up", "right"]}
        ]
    }
    demos = parse_demonstrations(good, world, "d.json")
    assert demos[0].states == (2, 3, 3, 4) and demos[0].actions == (RIGHT, UP, RIGHT)
    assert demos[0] == make_demo(world, [(1, 0), (1, 1), (1, 1), (1, 2)], "rur")
    jump = {"demonstrations": [{"states": [[1, 0], [1, 2]], "actions": ["right"]}]}
    with pytest.raises(DemoError, match="step 0"):
        parse_demonstrations(jump, world, "d.json")
    backwards = {
        "demonstrations": [
            {"states": [[1, 1], [1, 0], [1, 1], [1, 2]], "actions": ["right", "right", "right"]}
        ]
    }
    with pytest.raises(DemoError, match="step 0"):  # right cannot move left
        parse_demonstrations(backwards, world, "d.json")
    not_at_goal = {"demonstrations": [{"states": [[1, 0], [1, 1]], "actions": ["right"]}]}
    with pytest.raises(DemoError, match="not a goal"):
        parse_demonstrations(not_at_goal, world, "d.json")
