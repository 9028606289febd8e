"""Noise-free rollouts of a policy from every start state, and robot performance.

Works from a policy alone (an action index per state): it does not know which learner made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lfdtui.world.dynamics import GridWorld

GOAL, LOOP, STUCK, STEP_LIMIT = "goal", "loop", "stuck", "step_limit"
END_REASONS = (GOAL, LOOP, STUCK, STEP_LIMIT)
"""Why a rollout ended: it reached a goal; it came back to a state it had visited (a cycle of
two or more states); the policy's move leaves it where it is (a wall bump); or it passed the
step bound."""
OUTCOMES = ("preferred", "non_preferred", "none")


@dataclass(frozen=True)
class Trajectory:
    """A noise-free rollout: `states` from the start, ending state included."""

    start: int
    states: tuple[int, ...]
    successful: bool
    end_reason: str

    def to_json(self, world: GridWorld) -> dict[str, Any]:
        """``{"start": [r, c], "states": [[r, c], ...], "successful", "end_reason"}`` (as the
        study logs it and `lfdtui learn --json` prints it)."""
        return {
            "start": list(world.map.cell(self.start)),
            "states": [list(world.map.cell(s)) for s in self.states],
            "successful": bool(self.successful),
            "end_reason": self.end_reason,
        }


@dataclass(frozen=True)
class RolloutSummary:
    """Per start state (indexed like `starts`): end reason, outcome, success.

    `starts` (M,) the free non-goal states; `reason` (M,) index into END_REASONS;
    `outcome` (M,) index into OUTCOMES; `successful` (M,) bool: ended in a state of T_u.
    """

    starts: np.ndarray
    reason: np.ndarray
    outcome: np.ndarray
    successful: np.ndarray

    @property
    def performance(self) -> float:
        """Share of start states whose rollout is successful (ends in T_u)."""
        return float(self.successful.mean()) if len(self.starts) else 0.0

    @property
    def goal_reach_rate(self) -> float:
        """Share of start states whose rollout reaches any goal."""
        return float((self.reason == END_REASONS.index(GOAL)).mean()) if len(self.starts) else 0.0


def _power(step: np.ndarray, n: int) -> np.ndarray:
    """The map `step` applied n times, by repeated squaring: O(S log n)."""
    result = np.arange(len(step))
    base = step
    while n:
        if n & 1:
            result = base[result]
        base = base[base]
        n >>= 1
    return result


def default_step_bound(world: GridWorld) -> int:
    """A noise-free rollout that has not revisited a state has at most one move per state."""
    return world.n_states


def policy_step(world: GridWorld, policy: np.ndarray) -> np.ndarray:
    """(S,) the state each state moves to under `policy` without noise; goals stay put."""
    step: np.ndarray = world.next_state[np.arange(world.n_states), policy]
    step[world.is_goal] = np.flatnonzero(world.is_goal)
    return step


def summarise_rollouts(
    world: GridWorld,
    policy: np.ndarray,
    terminals: set[int] | frozenset[int],
    step_bound: int | None = None,
) -> RolloutSummary:
    """Roll `policy` (S,) out noise-free from every free non-goal state.

    `terminals` is T_u, the terminal states of the demonstrations. With the default step
    bound (the number of states, which a loop-free rollout cannot exceed) all rollouts are
    resolved at once by repeated squaring of the policy's step map, O(S log S); a smaller
    bound falls back to one `rollout` per state.
    """
    starts = world.start_states
    terminal_mask = np.zeros(world.n_states, dtype=bool)
    terminal_mask[list(terminals)] = True
    kinds = np.full(world.n_states, 2)
    kinds[list(world.map.preferred)] = 0
    kinds[list(world.map.non_preferred)] = 1
    if step_bound is not None and step_bound < world.n_states:
        trajectories = [rollout(world, policy, int(s), terminals, step_bound) for s in starts]
        reason = np.array([END_REASONS.index(t.end_reason) for t in trajectories], dtype=np.int64)
        final = np.array([t.states[-1] for t in trajectories], dtype=np.int64)
    else:
        step = policy_step(world, policy)
        # After n_states moves every rollout is inside its cycle (a goal is a cycle of one).
        final = _power(step, world.n_states)[starts]
        reached_goal = world.is_goal[final]
        stuck = ~reached_goal & (step[final] == final)
        reason = np.where(reached_goal, 0, np.where(stuck, 2, 1))
    outcome = np.where(reason == 0, kinds[final], 2)
    successful = (reason == 0) & terminal_mask[final]
    return RolloutSummary(starts, reason, outcome, successful)


def rollout(
    world: GridWorld,
    policy: np.ndarray,
    start: int,
    terminals: set[int] | frozenset[int],
    step_bound: int | None = None,
) -> Trajectory:
    """One noise-free rollout from `start`, with the states it visits (the repeated one last)."""
    bound = default_step_bound(world) if step_bound is None else step_bound
    states = [start]
    seen = {start}
    s = start
    while True:
        if world.is_goal[s]:
            reason = GOAL
            break
        nxt = int(world.next_state[s, policy[s]])
        if nxt == s:
            reason = STUCK
            break
        # Only a rollout that needs a move beyond the bound has passed it (a wall bump is
        # not a move), so a bounded rollout is the unbounded one cut after `bound` moves.
        if len(states) - 1 >= bound:
            reason = STEP_LIMIT
            break
        states.append(nxt)
        if nxt in seen:
            reason = LOOP
            break
        seen.add(nxt)
        s = nxt
    successful = reason == GOAL and states[-1] in terminals
    return Trajectory(start, tuple(states), successful, reason)
