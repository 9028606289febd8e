"""Explanatory trajectories: rollouts, categorisation, adaptive sampling, performance."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from helpers import make_world
from lfdtui.explain import (
    END_REASONS,
    OUTCOMES,
    category_counts,
    rollout,
    sample_explanations,
    summarise_rollouts,
)
from lfdtui.sim.driving import greedy_action
from lfdtui.world import GridWorld, load_map

UP, DOWN, LEFT, RIGHT = range(4)

# ..N    states 0 1 2(N)
# ...           3 4 5
# ..P           6 7 8(P)
HAND = "..N\n...\n..P"
HAND_POLICY = np.array([RIGHT, LEFT, UP, LEFT, UP, UP, RIGHT, RIGHT, UP])
#  0 -> 1 -> 0 (2-cycle); 3 bumps the border; 4 -> 1 -> 0 -> 1; 5 -> N; 6 -> 7 -> P


def hand():
    return make_world(HAND)


@pytest.mark.parametrize(
    "start, states, reason",
    [
        (0, (0, 1, 0), "loop"),
        (1, (1, 0, 1), "loop"),
        (3, (3,), "stuck"),
        (4, (4, 1, 0, 1), "loop"),
        (5, (5, 2), "goal"),
        (6, (6, 7, 8), "goal"),
        (7, (7, 8), "goal"),
    ],
)
def test_rollouts_by_hand(start, states, reason):
    t = rollout(hand(), HAND_POLICY, start, {8})
    assert t.start == start
    assert t.states == states
    assert t.end_reason == reason
    assert t.successful == (states[-1] == 8 and reason == "goal")


def test_success_means_ending_in_the_demonstrated_terminals():
    w = hand()
    assert not rollout(w, HAND_POLICY, 5, {8}).successful  # reached N, never demonstrated
    assert rollout(w, HAND_POLICY, 5, {2, 8}).successful
    assert not rollout(w, HAND_POLICY, 6, {2}).successful
    assert not rollout(w, HAND_POLICY, 6, set()).successful
    assert not rollout(w, HAND_POLICY, 0, {0, 1, 8}).successful  # a loop never succeeds


def test_a_four_cycle_is_a_loop():
    w = hand()
    policy = HAND_POLICY.copy()
    policy[[0, 3, 4, 1, 6]] = [DOWN, RIGHT, UP, LEFT, UP]  # 0 -> 3 -> 4 -> 1 -> 0
    assert rollout(w, policy, 0, {8}).states == (0, 3, 4, 1, 0)
    t = rollout(w, policy, 6, {8})
    assert t.states == (6, 3, 4, 1, 0, 3) and t.end_reason == "loop"


def test_bumping_a_wall_is_stuck():
    w = make_world(".#.\n..P")  # state 0 is (0,0), wall to its right
    policy = np.array([RIGHT, DOWN, RIGHT, RIGHT, UP])
    t = rollout(w, policy, 0, {4})
    assert t.states == (0,) and t.end_reason == "stuck" and not t.successful
    t = rollout(w, policy, 2, {4})
    assert t.states == (2, 3, 4) and t.end_reason == "goal" and t.successful


def test_step_bound():
    w = make_world("....P")
    policy = np.full(5, RIGHT)
    assert rollout(w, policy, 0, {4}, step_bound=4).end_reason == "goal"
    t = rollout(w, policy, 0, {4}, step_bound=3)
    assert t.states == (0, 1, 2, 3) and t.end_reason == "step_limit" and not t.successful
    t = rollout(w, policy, 0, {4}, step_bound=0)
    assert t.states == (0,) and t.end_reason == "step_limit"
    assert rollout(w, policy, 0, {4}).end_reason == "goal"  # default bound: the state count


def test_a_rollout_stuck_at_the_step_bound_is_stuck():
    # One move, then the policy bumps the border: it never needs a move beyond a bound of 1.
    w = make_world("...P")
    policy = np.array([RIGHT, UP, RIGHT, UP])
    t = rollout(w, policy, 0, {3}, step_bound=1)
    assert t.states == (0, 1) and t.end_reason == "stuck"
    # and a loop closed by the bound-th move is a loop
    policy = np.array([RIGHT, LEFT, RIGHT, UP])
    t = rollout(w, policy, 0, {3}, step_bound=2)
    assert t.states == (0, 1, 0) and t.end_reason == "loop"


def test_summary_performance_and_goal_reach_rate_by_hand():
    w = hand()
    summary = summarise_rollouts(w, HAND_POLICY, {8})
    assert summary.starts.tolist() == [0, 1, 3, 4, 5, 6, 7]
    assert [END_REASONS[i] for i in summary.reason] == [
        "loop",
        "loop",
        "stuck",
        "loop",
        "goal",
        "goal",
        "goal",
    ]
    assert [OUTCOMES[i] for i in summary.outcome] == [
        "none",
        "none",
        "none",
        "none",
        "non_preferred",
        "preferred",
        "preferred",
    ]
    assert summary.successful.tolist() == [False] * 5 + [True, True]
    assert summary.performance == pytest.approx(2 / 7)
    assert summary.goal_reach_rate == pytest.approx(3 / 7)
    both = summarise_rollouts(w, HAND_POLICY, {2, 8})
    assert both.performance == pytest.approx(3 / 7)
    assert both.goal_reach_rate == pytest.approx(3 / 7)
    assert summarise_rollouts(w, HAND_POLICY, set()).performance == 0.0


def mixed_policy(world: GridWorld, rng: np.random.Generator, greedy_share: float) -> np.ndarray:
    """Greedy toward the nearest goal with probability greedy_share, else a random action."""
    d = world.distances_to(world.map.goals)
    policy = rng.integers(0, 4, world.n_states)
    for s in range(world.n_states):
        if not world.is_goal[s] and rng.random() < greedy_share:
            policy[s] = greedy_action(world, s, d)
    return policy


def per_state(world, policy, terminals, step_bound=None):
    kinds = {s: 0 for s in world.map.preferred} | {s: 1 for s in world.map.non_preferred}
    out = []
    for s in world.start_states:
        t = rollout(world, policy, int(s), terminals, step_bound)
        outcome = kinds[t.states[-1]] if t.end_reason == "goal" else 2
        out.append((END_REASONS.index(t.end_reason), outcome, t.successful))
    return out


def summary_rows(summary):
    return list(
        zip(
            summary.reason.tolist(),
            summary.outcome.tolist(),
            summary.successful.tolist(),
            strict=True,
        )
    )


@pytest.mark.parametrize("seed", range(6))
def test_summarise_rollouts_agrees_with_per_state_rollouts(default_world, seed):
    w = default_world
    rng = np.random.default_rng(seed)
    policy = mixed_policy(w, rng, greedy_share=[0.0, 0.5, 0.8, 0.9, 0.95, 1.0][seed])
    for terminals in ({w.map.preferred[0]}, set(w.map.goals)):
        summary = summarise_rollouts(w, policy, terminals)
        np.testing.assert_array_equal(summary.starts, w.start_states)
        assert summary_rows(summary) == per_state(w, policy, terminals)
        for bound in (0, 1, 3, 10, w.n_states - 1):
            bounded = summarise_rollouts(w, policy, terminals, step_bound=bound)
            assert summary_rows(bounded) == per_state(w, policy, terminals, bound)
        assert summary_rows(
            summarise_rollouts(w, policy, terminals, w.n_states + 7)
        ) == summary_rows(summary)


@pytest.mark.parametrize("seed", range(4))
def test_a_bounded_rollout_is_the_unbounded_one_cut_at_the_bound(default_world, seed):
    w = default_world
    policy = mixed_policy(w, np.random.default_rng(seed), greedy_share=0.9)
    for s in w.start_states:
        full = rollout(w, policy, int(s), {w.map.preferred[0]})
        moves = len(full.states) - 1
        for bound in (0, 1, 2, 5, 12):
            cut = rollout(w, policy, int(s), {w.map.preferred[0]}, step_bound=bound)
            if moves <= bound:
                assert cut == full
            else:
                assert cut.states == full.states[: bound + 1]
                assert cut.end_reason == "step_limit" and not cut.successful


@pytest.mark.parametrize(
    "n_good, n_bad, k, expected",
    [
        (87, 13, 5, (4, 1)),  # 0.65 unsuccessful rounds up to 1
        (100, 0, 5, (5, 0)),
        (0, 100, 5, (0, 5)),
        (50, 50, 5, (2, 3)),  # 2.5 -> 3
        (99, 1, 5, (4, 1)),
        (1, 9, 5, (0, 5)),  # 4.5 -> 5
        (80, 20, 5, (4, 1)),  # exactly 1
        (2, 1, 5, (2, 1)),  # fewer candidates than k: all of them
        (1, 0, 5, (1, 0)),
        (0, 3, 5, (0, 3)),
        (3, 1, 5, (3, 1)),
        (0, 0, 5, (0, 0)),
        (10, 10, 0, (0, 0)),
    ],
)
def test_category_counts(n_good, n_bad, k, expected):
    assert category_counts(n_good, n_bad, k) == expected


def test_sample_explanations_keeps_the_ratio_successful_first():
    w = hand()  # 2 successful (6, 7), 5 unsuccessful
    sample = sample_explanations(w, HAND_POLICY, {8}, k=5, seed=0)
    assert [t.successful for t in sample] == [True, False, False, False, False]  # ceil(25/7)=4
    assert sample[0].start in (6, 7)
    assert {t.start for t in sample[1:]} <= {0, 1, 3, 4, 5}
    assert len({t.start for t in sample}) == 5
    for t in sample:
        assert t == rollout(w, HAND_POLICY, t.start, {8})
    everything = sample_explanations(w, HAND_POLICY, {8}, k=10, seed=0)
    assert [t.successful for t in everything] == [True] * 2 + [False] * 5
    assert sorted(t.start for t in everything) == [0, 1, 3, 4, 5, 6, 7]


def open_world_all_successful():
    w = GridWorld(load_map("open"))
    d = w.distances_to(w.map.goals)
    policy = np.array([0 if w.is_goal[s] else greedy_action(w, s, d) for s in range(w.n_states)])
    terminals = set(w.map.goals)
    assert summarise_rollouts(w, policy, terminals).performance == 1.0
    return w, policy, terminals


def test_sample_explanations_is_seeded():
    w, policy, terminals = open_world_all_successful()
    samples = [
        tuple(t.start for t in sample_explanations(w, policy, terminals, 5, seed))
        for seed in range(10)
    ]
    again = [
        tuple(t.start for t in sample_explanations(w, policy, terminals, 5, seed))
        for seed in range(10)
    ]
    assert samples == again
    assert len(set(samples)) >= 5  # the seed matters
    assert all(len(set(s)) == 5 for s in samples)  # distinct starts
    assert sample_explanations(w, policy, terminals, 5, 3) == sample_explanations(
        w, policy, terminals, 5, 3
    )


def min_pairwise_distance(cells: np.ndarray) -> int:
    return min(int(np.abs(a - b).sum()) for a, b in itertools.combinations(cells, 2))


def test_sample_explanations_spreads_over_the_map():
    w, policy, terminals = open_world_all_successful()
    cells = w.map.cells
    sampled = [
        min_pairwise_distance(
            cells[[t.start for t in sample_explanations(w, policy, terminals, 5, seed)]]
        )
        for seed in range(30)
    ]
    rng = np.random.default_rng(0)
    random = [
        min_pairwise_distance(cells[rng.choice(w.start_states, 5, replace=False)])
        for _ in range(300)
    ]
    # A random (or clustered) choice often has two starts side by side; the spread sample never.
    assert np.mean(random) < 2.0 and min(random) == 1
    assert min(sampled) >= 2
    assert np.mean(sampled) >= 3.0


def test_each_next_start_is_the_farthest_from_the_trajectories_shown():
    w, policy, terminals = open_world_all_successful()
    cells = w.map.cells
    for seed in range(10):
        sample = sample_explanations(w, policy, terminals, 5, seed)
        for i in range(1, len(sample)):
            shown = cells[[s for t in sample[:i] for s in t.states]]
            chosen = {t.start for t in sample[:i]}

            def gap(s, shown=shown):
                return int(np.abs(shown - cells[s]).sum(axis=1).min())

            best = max(gap(s) for s in w.start_states if s not in chosen)
            assert gap(sample[i].start) == best > 0


def test_a_trajectory_as_json_names_cells_by_row_and_column():
    # 4 -> 1 -> 0 -> 1 on the hand map, as the study logs it and `learn --json` prints it
    t = rollout(hand(), HAND_POLICY, 4, {8})
    assert t.to_json(hand()) == {
        "start": [1, 1],
        "states": [[1, 1], [0, 1], [0, 0], [0, 1]],
        "successful": False,
        "end_reason": "loop",
    }
    assert rollout(hand(), HAND_POLICY, 6, {8}).to_json(hand()) == {
        "start": [2, 0],
        "states": [[2, 0], [2, 1], [2, 2]],
        "successful": True,
        "end_reason": "goal",
    }
