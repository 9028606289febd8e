"""Property tests over random valid maps (hypothesis)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dense_reference import dense_transitions
from lfdtui.errors import MapError
from lfdtui.explain import END_REASONS, category_counts, rollout, summarise_rollouts
from lfdtui.world import GridWorld, parse_map

SETTINGS = settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def neighbours(rows, cols, r, c):
    for dr, dc in STEPS:
        if 0 <= r + dr < rows and 0 <= c + dc < cols:
            yield r + dr, c + dc


def reachable_free(grid):
    """Free cells connected (through free cells) to a goal."""
    rows, cols = len(grid), len(grid[0])
    queue = deque((r, c) for r in range(rows) for c in range(cols) if grid[r][c] in "PN")
    seen = set()
    while queue:
        r, c = queue.popleft()
        for nr, nc in neighbours(rows, cols, r, c):
            if grid[nr][nc] == "." and (nr, nc) not in seen:
                seen.add((nr, nc))
                queue.append((nr, nc))
    return seen


def is_valid(grid) -> bool:
    """Independent statement of map validity."""
    rows, cols = len(grid), len(grid[0])
    cells = [(r, c) for r in range(rows) for c in range(cols)]
    goals = [(r, c) for r, c in cells if grid[r][c] in "PN"]
    free = [(r, c) for r, c in cells if grid[r][c] == "."]
    if not goals or not free:
        return False
    if any(all(grid[nr][nc] != "." for nr, nc in neighbours(rows, cols, r, c)) for r, c in goals):
        return False
    return set(free) <= reachable_free(grid)


@st.composite
def raw_grids(draw, max_rows=5, max_cols=6):
    rows = draw(st.integers(1, max_rows))
    cols = draw(st.integers(1, max_cols))
    chars = st.sampled_from("....##PN") if draw(st.booleans()) else st.sampled_from("...#")
    grid = [[draw(chars) for _ in range(cols)] for _ in range(rows)]
    return grid


@st.composite
def valid_maps(draw, max_rows=5, max_cols=6):
    """Random walls, a P and maybe an N; then stranded free cells walled up and walled-in goals
    given a free neighbour, so the map is valid by construction."""
    rows = draw(st.integers(1, max_rows))
    cols = draw(st.integers(2 if rows == 1 else 1, max_cols))
    grid = [[draw(st.sampled_from("...#")) for _ in range(cols)] for _ in range(rows)]
    cells = [(r, c) for r in range(rows) for c in range(cols)]
    p = draw(st.sampled_from(cells))
    grid[p[0]][p[1]] = "P"
    if draw(st.booleans()) and len(cells) > 2:
        n = draw(st.sampled_from([cell for cell in cells if cell != p]))
        grid[n[0]][n[1]] = "N"
    for r, c in cells:
        if grid[r][c] in "PN" and all(
            grid[nr][nc] != "." for nr, nc in neighbours(rows, cols, r, c)
        ):
            options = [(nr, nc) for nr, nc in neighbours(rows, cols, r, c) if grid[nr][nc] == "#"]
            assume(options)
            nr, nc = draw(st.sampled_from(options))
            grid[nr][nc] = "."
    keep = reachable_free(grid)
    for r, c in cells:
        if grid[r][c] == "." and (r, c) not in keep:
            grid[r][c] = "#"
    assume(is_valid(grid))
    return "\n".join("".join(row) for row in grid) + "\n"


@SETTINGS
@given(raw_grids())
def test_parse_map_accepts_exactly_the_valid_maps(grid):
    text = "\n".join("".join(row) for row in grid) + "\n"
    try:
        m = parse_map(text, source="h.txt")
    except MapError as err:
        assert not is_valid(grid), str(err)
        assert err.where.startswith("h.txt")
    else:
        assert is_valid(grid)
        assert m.n_states == sum(ch != "#" for row in grid for ch in row)


@SETTINGS
@given(valid_maps(), st.sampled_from([0.0, 0.2, 0.5]))
def test_transition_probabilities_sum_to_one(text, slip):
    world = GridWorld(parse_map(text), slip=slip)
    S = world.n_states
    assert world.successors.shape == (S, 4, 3)
    assert ((0 <= world.successors) & (world.successors < S)).all()
    assert (world.probabilities >= 0).all()
    np.testing.assert_allclose(world.probabilities.sum(axis=2), 1.0, atol=1e-12)
    P = dense_transitions(world.map, slip)
    for s in range(S):
        for a in range(4):
            for s2 in set(world.successors[s, a].tolist()):
                assert world.transition_probability(s, a, s2) == pytest.approx(
                    P[s, a, s2], abs=1e-12
                )


@SETTINGS
@given(valid_maps(), st.randoms(use_true_random=False))
def test_distances_decrease_by_one_along_some_move(text, rnd):
    world = GridWorld(parse_map(text))
    targets = list(world.map.goals) if rnd.random() < 0.5 else [rnd.choice(world.map.goals)]
    d = world.distances_to(targets)
    assert (d[list(targets)] == 0).all()
    for s in range(world.n_states):
        if d[s] > 0:
            assert not world.is_goal[s]
            steps = [d[n] for n in world.next_state[s] if d[n] >= 0]
            assert min(steps) == d[s] - 1
    if len(targets) == len(world.map.goals):
        assert (d >= 0).all()  # a valid map: every free cell reaches a goal


@SETTINGS
@given(valid_maps(), st.integers(0, 2**32 - 1), st.one_of(st.none(), st.integers(0, 12)))
def test_every_rollout_terminates_with_a_known_reason(text, seed, step_bound):
    world = GridWorld(parse_map(text))
    rng = np.random.default_rng(seed)
    policy = rng.integers(0, 4, world.n_states)
    terminals = {g for g in world.map.goals if rng.random() < 0.7}
    bound = world.n_states if step_bound is None else step_bound
    summary = summarise_rollouts(world, policy, terminals, step_bound)
    for i, s in enumerate(world.start_states):
        t = rollout(world, policy, int(s), terminals, step_bound)
        assert t.end_reason in END_REASONS
        assert len(t.states) - 1 <= bound
        for a, b in zip(t.states, t.states[1:], strict=False):
            assert world.next_state[a, policy[a]] == b
        assert t.successful == (t.end_reason == "goal" and t.states[-1] in terminals)
        assert END_REASONS[summary.reason[i]] == t.end_reason
        assert summary.successful[i] == t.successful
        if step_bound is None:
            assert t.end_reason != "step_limit"
    assert 0.0 <= summary.performance <= summary.goal_reach_rate <= 1.0


@SETTINGS
@given(st.integers(0, 200), st.integers(0, 200), st.integers(0, 12))
def test_category_counts_properties(n_good, n_bad, k):
    good, bad = category_counts(n_good, n_bad, k)
    total = n_good + n_bad
    assert good >= 0 and bad >= 0
    assert good + bad == min(k, total)
    assert good <= n_good and bad <= n_bad
    if 0 < k <= total:
        # both categories always have enough candidates for their share when k <= total
        assert bad == math.ceil(k * n_bad / total)
        assert (bad >= 1) == (n_bad >= 1)  # any unsuccessful share shows at least one
