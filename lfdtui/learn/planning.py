"""Value iteration on a state reward, over sparse stochastic dynamics."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lfdtui.world.dynamics import GridWorld

if TYPE_CHECKING:  # imported when first needed: scipy costs the app's start-up ~0.4-0.8 s
    from scipy import sparse

TIE_TOLERANCE = 1e-10
"""Actions whose Q-values are within this of the best are tied; ties go to the first action in
the order up, down, left, right."""


def transition_matrix(world: GridWorld) -> sparse.csr_matrix:
    """(A*S, S) sparse matrix: row a*S + s holds P(. | s, a); at most 3 non-zeros per row.

    Action-major, so `(matrix @ v).reshape(A, S)` gives per-action rows and reductions over
    actions are element-wise operations on 4 contiguous rows (much faster than axis=1).
    """
    from scipy import sparse

    n_sa = world.n_states * world.n_actions
    rows = np.repeat(np.arange(n_sa), 3)
    matrix = sparse.csr_matrix(
        (
            world.probabilities.transpose(1, 0, 2).ravel(),
            (rows, world.successors.transpose(1, 0, 2).ravel()),
        ),
        shape=(n_sa, world.n_states),
    )
    matrix.sum_duplicates()
    return matrix


def value_iteration(
    world: GridWorld,
    reward: np.ndarray,
    discount: float = 0.9,
    tolerance: float = 1e-8,
    matrix: sparse.csr_matrix | None = None,
    max_iterations: int = 100_000,
    compiled: bool = False,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Infinite-horizon discounted value iteration with absorbing goals.

    Q(s, a) = reward[s] + discount * sum_s' P(s'|s, a) V(s'); a goal's only successor is
    itself, so it keeps collecting its reward. Stops when the sup-norm change falls below
    tolerance * (1 - discount) / discount, which bounds the error of V by `tolerance`.
    Returns (V (S,), Q (A, S), iterations). `compiled`: run the iterations as a compiled loop
    (`lfdtui.learn.kernels.value_iteration_loop`, the same sums); Q is computed alike.
    """
    matrix = transition_matrix(world) if matrix is None else matrix
    n_states, n_actions = world.n_states, world.n_actions
    threshold = tolerance * (1.0 - discount) / discount
    values = np.zeros(n_states)
    if compiled:
        from lfdtui.learn.kernels import csr_arrays, value_iteration_loop

        iteration = value_iteration_loop(
            *csr_arrays(matrix),
            np.ascontiguousarray(reward, dtype=float),
            discount,
            threshold,
            max_iterations,
            values,
            np.empty(n_states),
        )
    else:
        values, iteration = _iterate(matrix, reward, discount, threshold, max_iterations, values)
    q = reward + discount * (matrix @ values).reshape(n_actions, n_states)
    return values, q, iteration


def _iterate(
    matrix: sparse.csr_matrix,
    reward: np.ndarray,
    discount: float,
    threshold: float,
    max_iterations: int,
    values: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Value iteration's NumPy steps from `values` (S,): (V (S,), iterations run)."""
    n_states = values.shape[0]
    for iteration in range(1, max_iterations + 1):
        q = reward + discount * (matrix @ values).reshape(-1, n_states)
        new_values = q.max(axis=0)
        change = np.abs(new_values - values).max()
        values = new_values
        if change <= threshold:
            return values, iteration
    return values, max_iterations


def greedy_policy(q: np.ndarray) -> np.ndarray:
    """(S,) action index maximising Q (A, S), ties within TIE_TOLERANCE to the lowest index."""
    best = q.max(axis=0)
    policy: np.ndarray = np.argmax(q >= best - TIE_TOLERANCE, axis=0)
    return policy
