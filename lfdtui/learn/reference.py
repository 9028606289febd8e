"""The plain sparse NumPy MaxEnt IRL reference: the bench's baseline for the fast learner.

The same model as `lfdtui.learn.maxent` (finite horizon = the longest demonstration, soft
time-varying policy, goals collect their reward once) written the textbook way: an L2 prior
only (l2 = 0.1), fresh arrays every evaluation, the whole (T, A, S) policy kept for the forward
pass, and Adam (learning rate 0.1, betas 0.9 / 0.999) for a fixed 200 iterations from r = 0.
Nothing here is used by a study session; `lfdtui bench` times it against `MaxEntIRL` in the
same run.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import sparse

from lfdtui.learn.base import LearnResult
from lfdtui.learn.planning import greedy_policy, transition_matrix, value_iteration
from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld


def reference_gradient(
    matrix: sparse.csr_matrix,
    reward: np.ndarray,
    goals: np.ndarray,
    starts: np.ndarray,
    visits: np.ndarray,
    horizon: int,
    l2: float,
) -> np.ndarray:
    """(S,) gradient of the L2-regularised MCE dual: expected minus demonstrated visits + l2 r."""
    n_states = len(reward)
    n_actions = matrix.shape[0] // n_states
    values = np.zeros(n_states)
    values[goals] = reward[goals]
    policy = np.zeros((horizon, n_actions, n_states))
    for t in range(horizon - 1, -1, -1):
        q = (matrix @ values).reshape(n_actions, n_states)
        top = q.max(axis=0)
        policy[t] = np.exp(q - top)
        total = policy[t].sum(axis=0)
        policy[t] /= total
        values = reward + top + np.log(total)
        values[goals] = reward[goals]
    mass, expected = starts.copy(), np.zeros(n_states)
    matrix_t = matrix.T.tocsr()
    for t in range(horizon):
        expected += mass
        mass = matrix_t @ (policy[t] * mass).ravel()
        expected[goals] += mass[goals]
        mass[goals] = 0.0
    gradient: np.ndarray = expected - visits + l2 * reward
    return gradient


class ReferenceMaxEnt:
    """Plain MaxEnt IRL (L2 prior, Adam, fixed iterations) + value iteration: a baseline."""

    name = "maxent-reference"

    def __init__(
        self,
        l2: float = 0.1,
        iterations: int = 200,
        learning_rate: float = 0.1,
        discount: float = 0.9,
    ):
        self.l2 = l2
        self.iterations = iterations
        self.learning_rate = learning_rate
        self.discount = discount

    def fit(self, world: GridWorld, demos: list[Demonstration]) -> LearnResult:
        if not demos:
            raise ValueError("MaxEnt IRL needs at least one demonstration")
        start = time.perf_counter()
        matrix = transition_matrix(world)
        goals = np.flatnonzero(world.is_goal)
        starts = np.bincount([d.start for d in demos], minlength=world.n_states).astype(float)
        visits = np.bincount(
            np.concatenate([d.states for d in demos]), minlength=world.n_states
        ).astype(float)
        horizon = max(len(d.actions) for d in demos)
        reward = np.zeros(world.n_states)
        first, second = np.zeros_like(reward), np.zeros_like(reward)
        for step in range(1, self.iterations + 1):
            gradient = reference_gradient(matrix, reward, goals, starts, visits, horizon, self.l2)
            first = 0.9 * first + 0.1 * gradient
            second = 0.999 * second + 0.001 * gradient**2
            reward -= (
                self.learning_rate
                * (first / (1 - 0.9**step))
                / (np.sqrt(second / (1 - 0.999**step)) + 1e-8)
            )
        fitted = time.perf_counter()
        _, q, vi_iterations = value_iteration(world, reward, self.discount, 1e-8, matrix)
        return LearnResult(
            learner=self.name,
            reward=reward,
            policy=greedy_policy(q),
            iterations=self.iterations,
            fit_seconds=fitted - start,
            plan_seconds=time.perf_counter() - fitted,
            info={"horizon": horizon, "vi_iterations": vi_iterations, "l2": self.l2},
        )
