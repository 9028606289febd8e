"""Slow, obviously correct DENSE reference implementations, for tests on tiny maps only.

Everything is built from the map characters with plain loops, independently of
lfdtui.world.dynamics and lfdtui.learn: P is a dense (S, A, S) array.
"""

from __future__ import annotations

import numpy as np

from lfdtui.world import Demonstration, GridMap

# up, down, left, right
DELTAS = [(-1, 0), (1, 0), (0, -1), (0, 1)]
SLIPS = {0: (2, 3), 1: (2, 3), 2: (0, 1), 3: (0, 1)}


def dense_transitions(grid_map: GridMap, slip: float) -> np.ndarray:
    """(S, A, S): P[s, a, s'] under the slip dynamics; walls/border bounce, goals absorb."""
    grid = grid_map.grid
    rows, cols = grid.shape
    index = {}
    for r in range(rows):
        for c in range(cols):
            if grid[r, c] != "#":
                index[(r, c)] = len(index)
    n = len(index)
    P = np.zeros((n, 4, n))
    for (r, c), s in index.items():
        if grid[r, c] in "PN":
            P[s, :, s] = 1.0
            continue
        for a in range(4):
            outcomes = [(a, 1.0 - slip), (SLIPS[a][0], slip / 2), (SLIPS[a][1], slip / 2)]
            for moved, p in outcomes:
                target = (r + DELTAS[moved][0], c + DELTAS[moved][1])
                P[s, a, index.get(target, s)] += p
    return P


def goal_mask(grid_map: GridMap) -> np.ndarray:
    return np.array([grid_map.grid[r, c] in "PN" for r, c in grid_map.cells])


def adjacent_non_goal_pairs(grid_map: GridMap) -> list[tuple[int, int]]:
    """Unordered pairs of 4-adjacent non-wall, non-goal cells."""
    free = {
        tuple(cell): s
        for s, cell in enumerate(grid_map.cells.tolist())
        if grid_map.grid[cell[0], cell[1]] == "."
    }
    pairs = []
    for (r, c), s in free.items():
        for nb in ((r + 1, c), (r, c + 1)):
            if nb in free:
                pairs.append((s, free[nb]))
    return pairs


def soft_backward(P: np.ndarray, reward: np.ndarray, is_goal: np.ndarray, horizon: int):
    """Finite-horizon soft value iteration; episodes end at goals, collecting their reward once.

    Returns V (T+1, S) and the time-varying policy pi (T, S, A).
    """
    n, n_actions, _ = P.shape
    V = np.zeros((horizon + 1, n))
    V[horizon, is_goal] = reward[is_goal]
    pi = np.zeros((horizon, n, n_actions))
    for t in range(horizon - 1, -1, -1):
        for s in range(n):
            if is_goal[s]:
                V[t, s] = reward[s]
                pi[t, s] = 1.0 / n_actions
                continue
            q = np.array([reward[s] + P[s, a] @ V[t + 1] for a in range(n_actions)])
            top = q.max()
            V[t, s] = top + np.log(np.exp(q - top).sum())
            pi[t, s] = np.exp(q - V[t, s])
    return V, pi


def expected_visits(
    P: np.ndarray, pi: np.ndarray, starts: np.ndarray, is_goal: np.ndarray
) -> np.ndarray:
    """Forward propagation: non-goal states counted at every step t < T, a goal once on arrival."""
    horizon, n, _ = pi.shape
    mass = starts.astype(float).copy()
    visits = np.zeros(n)
    for t in range(horizon):
        visits += mass
        nxt = np.einsum("s,sa,sax->x", mass, pi[t], P)
        visits[is_goal] += nxt[is_goal]
        nxt[is_goal] = 0.0
        mass = nxt
    return visits


def demo_visits(demos: list[Demonstration], n: int) -> np.ndarray:
    visits = np.zeros(n)
    for d in demos:
        for s in d.states:  # non-goal states per step; the final goal once
            visits[s] += 1.0
    return visits


def objective(
    P: np.ndarray,
    grid_map: GridMap,
    demos: list[Demonstration],
    reward: np.ndarray,
    l2: float,
    smoothness: float,
) -> tuple[float, np.ndarray]:
    """f(r) = sum_demos [V_0(start) - r.visits(demo)] + l2/2 |r|^2
    + smoothness/2 sum (r_i-r_j)^2."""
    n = P.shape[0]
    is_goal = goal_mask(grid_map)
    horizon = max(len(d.actions) for d in demos)
    V, pi = soft_backward(P, reward, is_goal, horizon)
    starts = np.zeros(n)
    for d in demos:
        starts[d.start] += 1.0
    seen = demo_visits(demos, n)
    value = sum(V[0, d.start] for d in demos) - reward @ seen + 0.5 * l2 * reward @ reward
    gradient = expected_visits(P, pi, starts, is_goal) - seen + l2 * reward
    for i, j in adjacent_non_goal_pairs(grid_map):
        diff = reward[i] - reward[j]
        value += 0.5 * smoothness * diff * diff
        gradient[i] += smoothness * diff
        gradient[j] -= smoothness * diff
    return float(value), gradient


def policy_values(
    P: np.ndarray, reward: np.ndarray, policy: np.ndarray, discount: float
) -> np.ndarray:
    """Exact discounted value of a deterministic policy: solve (I - discount P_pi) V = reward."""
    n = P.shape[0]
    P_pi = P[np.arange(n), policy]
    return np.linalg.solve(np.eye(n) - discount * P_pi, reward)
