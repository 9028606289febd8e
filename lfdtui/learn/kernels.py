"""Compiled (numba) loops of the MaxEnt objective: the soft backward pass and the forward
visit propagation over one block of time steps, and value iteration; on the CSR arrays of the
(A*S, S) transition matrix (`lfdtui.learn.planning.transition_matrix`: row a*S + s holds
P(. | s, a)).

One pass over the states per time step instead of about ten whole-array NumPy operations:
on the default 130-state map the per-step cost is numba's, not NumPy's call overhead, and on
large maps each state's few successors are read once. The forward pass skips states without
mass, so early steps from a few starts on a large map touch only the cells already reached.
Every array is allocated by the caller (NumPy), so `tracemalloc` sees the memory used.
Compiled on first use and cached next to this file (`cache=True`), so later processes load
the machine code instead of compiling again.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:  # scipy is imported on first fit (its start-up cost)
    from scipy import sparse


def csr_arrays(matrix: sparse.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indptr, indices, data) of a scipy CSR matrix in the dtypes the loops are compiled for
    (int64, int64, float64)."""
    return matrix.indptr.astype(np.int64), matrix.indices.astype(np.int64), matrix.data


@numba.njit(cache=True, nogil=True)
def backward_block(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    reward: np.ndarray,
    is_goal: np.ndarray,
    end_values: np.ndarray,
    steps: int,
    policy: np.ndarray,
    values: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """`steps` soft Bellman steps back from V_end = `end_values` (S,): policy[k] (S, A) is
    pi at the block's step k (k = steps-1 .. 0), and `values` (S,) ends holding V at step 0.
    `scratch` (S,) is work space; goals' values are their reward (the episode ends there)."""
    n_states, n_actions = policy.shape[1], policy.shape[2]
    values[:] = end_values
    for k in range(steps - 1, -1, -1):
        for s in range(n_states):
            best, top = 0, -math.inf
            for a in range(n_actions):
                row = a * n_states + s
                acc = 0.0
                for j in range(indptr[row], indptr[row + 1]):
                    acc += data[j] * values[indices[j]]
                policy[k, s, a] = acc
                if acc > top:
                    best, top = a, acc
            total = 0.0
            for a in range(n_actions):
                e = 1.0 if a == best else math.exp(policy[k, s, a] - top)
                policy[k, s, a] = e
                total += e
            for a in range(n_actions):
                policy[k, s, a] /= total
            scratch[s] = reward[s] if is_goal[s] else math.log(total) + top + reward[s]
        values[:] = scratch


@numba.njit(cache=True, nogil=True)
def forward_block(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    policy: np.ndarray,
    steps: int,
    is_goal: np.ndarray,
    mass: np.ndarray,
    visits: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """Propagate the state mass (S,) through policy[0:steps] (each (S, A)), adding each step's
    mass to `visits` (S,); mass reaching a goal is counted there once and leaves. Both arrays
    are updated in place; `scratch` (S,) is work space."""
    n_states, n_actions = policy.shape[1], policy.shape[2]
    for k in range(steps):
        scratch[:] = 0.0
        for s in range(n_states):
            m = mass[s]
            if m == 0.0:
                continue
            visits[s] += m
            for a in range(n_actions):
                w = policy[k, s, a] * m
                row = a * n_states + s
                for j in range(indptr[row], indptr[row + 1]):
                    scratch[indices[j]] += w * data[j]
        for s in range(n_states):
            if is_goal[s]:
                visits[s] += scratch[s]
                scratch[s] = 0.0
        mass[:] = scratch


@numba.njit(cache=True, nogil=True)
def value_iteration_loop(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    reward: np.ndarray,
    discount: float,
    threshold: float,
    max_iterations: int,
    values: np.ndarray,
    scratch: np.ndarray,
) -> int:
    """Discounted value iteration from `values` (S,), updated in place: V(s) = max_a
    reward[s] + discount * sum_s' P(s'|s, a) V(s'), until the largest change is at most
    `threshold` or after `max_iterations`; returns the iterations run. The same sums in the
    same order as `lfdtui.learn.planning.value_iteration`'s NumPy steps."""
    n_states = values.shape[0]
    n_actions = (indptr.shape[0] - 1) // n_states
    for iteration in range(1, max_iterations + 1):
        change = 0.0
        for s in range(n_states):
            best = -math.inf
            for a in range(n_actions):
                row = a * n_states + s
                acc = 0.0
                for j in range(indptr[row], indptr[row + 1]):
                    acc += data[j] * values[indices[j]]
                best = max(best, reward[s] + discount * acc)
            scratch[s] = best
            change = max(change, abs(best - values[s]))
        values[:] = scratch
        if change <= threshold:
            return iteration
    return max_iterations


def compile_kernels() -> None:
    """Compile (or load from the cache) both loops for the argument types the objective
    passes, on a one-state world: a process that will fit calls this ahead, so its first fit
    does not wait for the compiler (several seconds, once per installation)."""
    indptr, indices, data = np.array([0, 1], np.int64), np.zeros(1, np.int64), np.ones(1)
    reward, is_goal, one = np.zeros(1), np.zeros(1, np.bool_), np.zeros(1)
    policy = np.empty((1, 1, 1))
    backward_block(indptr, indices, data, reward, is_goal, one, 1, policy, np.empty(1), np.empty(1))
    forward_block(indptr, indices, data, policy, 1, is_goal, np.ones(1), np.zeros(1), np.empty(1))
    value_iteration_loop(indptr, indices, data, reward, 0.9, 1.0, 1, np.zeros(1), np.empty(1))
