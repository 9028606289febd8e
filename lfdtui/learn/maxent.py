"""Maximum-causal-entropy IRL (Ziebart 2008/2010) with one-hot state features.

Model. A finite horizon T equal to the longest demonstration (in moves); the soft policy is
time-varying. An episode ends when it reaches a goal, collecting the goal's reward once
(goals are *not* absorbing inside the fit: a robot that could keep collecting goal reward
learns very poor policies). All demonstrations start the clock at t = 0.

    V_T(s) = 0,  V_t(g) = r(g) for goals g,
    Q_t(s, a) = r(s) + sum_s' P(s'|s, a) V_{t+1}(s'),   V_t(s) = logsumexp_a Q_t(s, a),
    pi_t(a|s) = exp(Q_t(s, a) - V_t(s)).

Objective (minimised, convex in r): the maximum-causal-entropy dual with a Gaussian prior
    f(r) = sum_demos [V_0(start) - r . visits(demo)]
           + (l2 / 2) * ||r||^2 + (smoothness / 2) * sum_{neighbours i~j} (r_i - r_j)^2
where visits(demo) counts the demonstration's non-goal states per step and its goal once.
It equals the negative causal log-likelihood sum_t -log pi_t(a_t | s_t) up to terms that
average to zero under the dynamics, and its exact gradient is the expected state visits
under pi from the demonstrations' starts minus the demonstrated visits, plus the prior's
gradient. Without a prior the optimum does not exist (rewards diverge along the demonstrated
paths). The L2 term makes it unique; the smoothness term (over pairs of adjacent non-goal
cells) keeps unvisited regions free of isolated reward maxima, so a discount-0.9 planner far
from every demonstration still heads for the demonstrated region instead of circling. With
20 demonstrations on a 48x48 open grid (the `lfdtui bench` scenario, seeds 0-2) the plain L2
prior (l2 = 0.3) gave performance 0.84-1.0; smoothness 3 gave 0.96-1.0; the default
l2 = 0.3, smoothness = 10 gave 1.0 on every seed, and 0.94-1.0 on 64x64. Centring the L2
prior on the mean reward, or on a negative "living cost", was tried and was worse (loops).

Optimiser: scipy's L-BFGS-B, from r = 0 (or a given initial reward: a warm start), stopping
when the largest gradient component falls below `gradient_tolerance` or after
`max_iterations` iterations. With `precondition` (the default) it runs
in the prior's whitened coordinates u = R r instead, with R^T R the prior's Hessian
H = l2 I + smoothness * (graph Laplacian of the neighbour pairs) (a sparse Cholesky factor, see
`PriorWhitening`): there the prior is ||u||^2 / 2 and the smoothness term no longer makes the
problem ill-conditioned. The optimum and the stopping rule (on the reward's gradient) are the
same; on the bench scenario it takes 36 L-BFGS iterations instead of 59 at 48 x 48 and 61
instead of 94 at 128 x 128. The iterates differ from the plain run's (the result by less than
the tolerance allows, max |r difference| 8e-4 at 48 x 48), so a replay must know which ran:
every learned record logs ``precondition`` in its settings, and logs of schema 2 and older,
which were fitted without it, replay without it.

Preset ``paper``: Ziebart et al. (2008)'s plain algorithm as papers usually run it: no prior
(l2 = smoothness = 0) and a fixed number `steps` of gradient steps
``r <- r - learning_rate * gradient / n_demonstrations`` from r = 0 (the gradient of the mean
negative log-likelihood per demonstration). It is the unregularised variant, with its known
failure: the optimum does not exist, so the result depends on when it stops, and unvisited
cells keep reward 0, where the planner may circle instead of heading for a goal.
`converged` then says whether the largest gradient component fell below
`gradient_tolerance` by the last step (it rarely does).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from lfdtui.learn.base import MAXENT_KERNELS, MAXENT_PRESETS, LearnResult
from lfdtui.learn.planning import greedy_policy, transition_matrix, value_iteration
from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import ACTIONS, parse_map

if TYPE_CHECKING:  # scipy is imported on first fit: it costs ~0.4-0.8 s of the app's start-up
    from scipy import sparse
    from scipy.optimize import OptimizeResult


@dataclass(frozen=True)
class DemoSteps:
    """All demonstration steps flattened: time `t`, state `s`, intended action `a` (each (K,)).

    `starts` (S,) is the number of demonstrations starting in each state and `visits` (S,)
    the demonstrated visit counts (non-goal states per step, the final goal once).
    """

    t: np.ndarray
    s: np.ndarray
    a: np.ndarray
    starts: np.ndarray
    visits: np.ndarray
    horizon: int


def flatten_demonstrations(demos: list[Demonstration], n_states: int) -> DemoSteps:
    t = np.concatenate([np.arange(len(d.actions)) for d in demos])
    s = np.concatenate([np.asarray(d.states[:-1]) for d in demos])
    a = np.concatenate([np.asarray(d.actions) for d in demos])
    starts = np.bincount([d.start for d in demos], minlength=n_states).astype(float)
    all_states = np.concatenate([np.asarray(d.states) for d in demos])
    visits = np.bincount(all_states, minlength=n_states).astype(float)
    return DemoSteps(t, s, a, starts, visits, max(len(d.actions) for d in demos))


def neighbour_pairs(world: GridWorld) -> np.ndarray:
    """(E, 2) state pairs of adjacent non-goal cells, each pair once."""
    open_cells = ~world.is_goal
    pairs = []
    for action in (1, 3):  # down, right
        nxt = world.next_state[:, action]
        ok = (nxt != np.arange(world.n_states)) & open_cells & open_cells[nxt]
        pairs.append(np.stack([np.flatnonzero(ok), nxt[ok]], axis=1))
    return np.concatenate(pairs)


POLICY_MEMORY = 8 * 1024 * 1024
"""Bytes of soft policy an evaluation may keep at once (default 8 MiB); longer horizons on
larger maps switch to checkpointed backward values (see `MaxEntObjective.__call__`)."""


class PriorWhitening:
    """r = R^-1 u with R^T R = H = l2 I + smoothness * L (L: graph Laplacian of `pairs`), from a
    sparse LDL^T factor of H in a fill-reducing order (SuperLU, symmetric mode): L-BFGS on u
    sees the prior as ||u||^2 / 2. Needs l2 > 0 (H positive definite). Vectors are (S,)."""

    def __init__(self, n_states: int, pairs: np.ndarray, l2: float, smoothness: float):
        from scipy import sparse
        from scipy.sparse import linalg

        adjacency = sparse.coo_matrix(
            (np.full(len(pairs), smoothness), (pairs[:, 0], pairs[:, 1])),
            shape=(n_states, n_states),
        )
        adjacency = (adjacency + adjacency.T).tocsr()
        hessian = sparse.diags(l2 + np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency
        factor = linalg.splu(
            hessian.tocsc(),
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
        if not np.array_equal(factor.perm_r, factor.perm_c):
            raise ArithmeticError("the prior's factorisation pivoted: not a symmetric LDL^T")
        self.order = np.argsort(factor.perm_c)  # H[order][:, order] = L D L^T
        self.upper = factor.L.T.tocsr()
        self.root = np.sqrt(factor.U.diagonal())
        # L's own LU (no pivoting, no fill: L itself) gives SuperLU's triangular solves in C
        self._lower = linalg.splu(
            factor.L.tocsc(),
            permc_spec="NATURAL",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )

    def reward(self, u: np.ndarray) -> np.ndarray:
        """r = R^-1 u."""
        r = np.empty_like(u)
        r[self.order] = self._lower.solve(u / self.root, trans="T")
        return r

    def gradient(self, reward_gradient: np.ndarray) -> np.ndarray:
        """df/du = R^-T df/dr."""
        gradient: np.ndarray = self._lower.solve(reward_gradient[self.order]) / self.root
        return gradient

    def coordinates(self, reward: np.ndarray) -> np.ndarray:
        """u = R r."""
        whitened: np.ndarray = self.root * (self.upper @ reward[self.order])
        return whitened


COMPILED_MAX_STATES = 1024
"""``kernel = "auto"`` runs the compiled loops on maps of up to this many states (32 x 32) and
the NumPy steps above: per time step the compiled loops cost little beyond the work, where
NumPy's ten whole-array operations cost about 15 microseconds of calls on a small map; but
NumPy's vectorised exp (most of the work on a large map) beats the compiled scalar exp.
Measured per objective evaluation on the bench scenario (NumPy / compiled): 4.9x on the
default map, 2.0x at 16 x 16, 1.3x at 24 x 24, 1.0x at 32 x 32, 0.8x at 40 x 40 and 48 x 48,
0.7x at 128 x 128."""


INTERACTIVE_KERNEL = "numpy"
"""The kernel of a session a participant waits on (the study app), when the study leaves it to
``auto``: the compiled loops cost a compile (seconds, at the first fit of an installation, and
of every session where the cache folder is not writable) or a cache load (about 30 fits'
time), while a NumPy fit on the default map with 5-20 demonstrations takes a few hundredths
of a second. Batches (simulate, power) fit hundreds of times per process: ``auto`` there."""


def resolve_kernel(kernel: str, n_states: int) -> str:
    """``compiled`` or ``numpy``: `kernel` itself, or for ``auto`` the one for `n_states`."""
    if kernel not in MAXENT_KERNELS:
        raise ValueError(f"unknown MaxEnt kernel {kernel!r}; one of {', '.join(MAXENT_KERNELS)}")
    if kernel == "auto":
        return "compiled" if n_states <= COMPILED_MAX_STATES else "numpy"
    return kernel


class MaxEntObjective:
    """The regularised MCE dual objective and its gradient, over sparse P.

    `compiled`: run the time loops as compiled loops (`lfdtui.learn.kernels`; the policy
    buffer is then (block, S, A)) instead of NumPy steps ((block, A, S))."""

    def __init__(
        self,
        world: GridWorld,
        steps: DemoSteps,
        l2: float,
        smoothness: float = 0.0,
        matrix: sparse.csr_matrix | None = None,
        policy_memory: int = POLICY_MEMORY,
        compiled: bool = False,
    ):
        self.world = world
        self.compiled = compiled
        self.steps = steps
        self.l2 = l2
        self.smoothness = smoothness
        self.pairs = neighbour_pairs(world)
        self.matrix = transition_matrix(world) if matrix is None else matrix
        self.matrix_t = self.matrix.T.tocsr()
        self.goals = np.flatnonzero(world.is_goal)
        n_states, n_actions, horizon = world.n_states, world.n_actions, steps.horizon
        per_step = n_actions * n_states * 8
        self.block = min(horizon, max(math.isqrt(horizon - 1) + 1, policy_memory // per_step))
        """Steps per checkpoint block: the whole horizon when its policy fits `policy_memory`."""
        # Work buffers reused by every evaluation (fresh arrays each time cost more in page
        # faults than the arithmetic on large maps): one block of policy, the checkpoints.
        layout = (n_states, n_actions) if compiled else (n_actions, n_states)
        self._policy = np.empty((self.block, *layout))
        self._checkpoints = np.empty((-(-horizon // self.block) + 1, n_states))
        self._top = np.empty(n_states)
        self._total = np.empty(n_states)
        if compiled:
            from lfdtui.learn.kernels import backward_block, csr_arrays, forward_block  # numba

            self._backward_block, self._forward_block = backward_block, forward_block
            self._csr = csr_arrays(self.matrix)
            self._is_goal = np.ascontiguousarray(world.is_goal, dtype=np.bool_)

    def _backward_step(
        self,
        reward: np.ndarray,
        goal_reward: np.ndarray,
        next_values: np.ndarray,
        pi: np.ndarray,
        values: np.ndarray,
    ) -> None:
        """One soft Bellman step: V_t (S,) into `values` and pi_t (A, S) into `pi`, from V_t+1."""
        q = (self.matrix @ next_values).reshape(pi.shape)
        top, total = self._top, self._total
        np.maximum.reduce(q, axis=0, out=top)
        np.subtract(q, top, out=pi)
        np.exp(pi, out=pi)
        np.add.reduce(pi, axis=0, out=total)
        pi /= total
        np.log(total, out=values)
        values += top
        values += reward
        values[self.goals] = goal_reward

    def _final_values(self, reward: np.ndarray) -> np.ndarray:
        """V_T (S,): zero, goals their reward."""
        values = np.zeros(self.world.n_states)
        values[self.goals] = reward[self.goals]
        return values

    def soft_backward(self, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Soft values V_t (T+1, S), t = 0..T, and the soft policy pi_t (T, A, S), all kept
        (T x A x S floats: for tests and small maps; `__call__` keeps a block at a time)."""
        horizon, goal_reward = self.steps.horizon, reward[self.goals]
        values = np.empty((horizon + 1, self.world.n_states))
        policy = np.empty((horizon, self.world.n_actions, self.world.n_states))
        values[horizon] = self._final_values(reward)
        step = np.empty((1, self.world.n_states, self.world.n_actions))  # compiled layout
        for t in range(horizon - 1, -1, -1):
            if self.compiled:
                self._backward_block(
                    *self._csr,
                    reward,
                    self._is_goal,
                    values[t + 1],
                    1,
                    step,
                    values[t],
                    self._total,
                )
                policy[t] = step[0].T
            else:
                self._backward_step(reward, goal_reward, values[t + 1], policy[t], values[t])
        return values, policy

    def _block_policy(self, reward: np.ndarray, start: int, end_values: np.ndarray) -> np.ndarray:
        """pi_t for t in [start, start + block) ∩ [0, T) (block, A, S), from V_start+block;
        returns V_start."""
        end = min(start + self.block, self.steps.horizon)
        if self.compiled:
            values = np.empty_like(end_values)
            self._backward_block(
                *self._csr,
                reward,
                self._is_goal,
                end_values,
                end - start,
                self._policy,
                values,
                self._total,
            )
            return values
        goal_reward = reward[self.goals]
        values, scratch = end_values.copy(), np.empty_like(end_values)
        for t in range(end - 1, start - 1, -1):
            self._backward_step(reward, goal_reward, values, self._policy[t - start], scratch)
            values, scratch = scratch, values
        return values

    def backward_checkpoints(self, reward: np.ndarray) -> np.ndarray:
        """V_t at t = 0, block, 2 block, ..., and V_T last ((ceil(T / block) + 1, S)); the
        policy buffer is left holding the block that starts at 0."""
        horizon, checkpoints = self.steps.horizon, self._checkpoints
        starts = list(range(0, horizon, self.block))
        checkpoints[-1] = self._final_values(reward)
        for j in range(len(starts) - 1, -1, -1):
            checkpoints[j] = self._block_policy(reward, starts[j], checkpoints[j + 1])
        return checkpoints

    def expected_visits(self, reward: np.ndarray, checkpoints: np.ndarray) -> np.ndarray:
        """(S,) expected visits under the soft policy from the demonstrations' starts, block by
        block; every block but the first is recomputed from its checkpoint."""
        mass = self.steps.starts.copy()
        visits = np.zeros(self.world.n_states)
        flow = np.empty_like(self._policy[0])
        for j, start in enumerate(range(0, self.steps.horizon, self.block)):
            if j:
                self._block_policy(reward, start, checkpoints[j + 1])
            if self.compiled:
                self._forward_block(
                    *self._csr,
                    self._policy,
                    min(self.block, self.steps.horizon - start),
                    self._is_goal,
                    mass,
                    visits,
                    self._total,
                )
                continue
            for t in range(start, min(start + self.block, self.steps.horizon)):
                visits += mass
                np.multiply(self._policy[t - start], mass, out=flow)
                mass = self.matrix_t @ flow.ravel()
                visits[self.goals] += mass[self.goals]
                mass[self.goals] = 0.0
        return visits

    def prior(self, reward: np.ndarray) -> tuple[float, np.ndarray]:
        """The regulariser's value and gradient (S,)."""
        diff = reward[self.pairs[:, 0]] - reward[self.pairs[:, 1]]
        n = self.world.n_states
        value = 0.5 * self.l2 * float(reward @ reward) + 0.5 * self.smoothness * float(diff @ diff)
        gradient = self.l2 * reward + self.smoothness * (
            np.bincount(self.pairs[:, 0], diff, n) - np.bincount(self.pairs[:, 1], diff, n)
        )
        return value, gradient

    def __call__(self, reward: np.ndarray) -> tuple[float, np.ndarray]:
        """Value and gradient (S,). Memory: one block of policy (block x A x S) and the
        checkpointed values (T / block x S); with block ~ sqrt(T) that is O(S sqrt(T)), at the
        price of a second backward pass over every block but the first."""
        checkpoints = self.backward_checkpoints(reward)
        prior_value, prior_gradient = self.prior(reward)
        value = (
            float(self.steps.starts @ checkpoints[0])
            - float(self.steps.visits @ reward)
            + prior_value
        )
        gradient = self.expected_visits(reward, checkpoints) - self.steps.visits + prior_gradient
        return value, gradient


def plain_gradient_steps(
    objective: MaxEntObjective,
    n_states: int,
    steps: int,
    step_size: float,
    gradient_tolerance: float,
) -> tuple[np.ndarray, OptimizeResult]:
    """`steps` fixed gradient steps ``r <- r - step_size * gradient`` from r = 0 (the
    ``paper`` preset). Returns (S,) reward and an OptimizeResult-like record (x, fun, jac,
    nit, nfev, success: the largest gradient component is below `gradient_tolerance`)."""
    from scipy.optimize import OptimizeResult

    reward = np.zeros(n_states)
    for _ in range(steps):
        _, gradient = objective(reward)
        reward = reward - step_size * gradient
    value, gradient = objective(reward)
    success = bool(np.abs(gradient).max() < gradient_tolerance)
    return reward, OptimizeResult(
        x=reward,
        fun=value,
        jac=gradient,
        nit=steps,
        nfev=steps + 1,
        success=success,
        message=f"{steps} fixed gradient steps"
        + ("" if success else " (gradient above tolerance)"),
    )


def whitened_lbfgs(
    objective: MaxEntObjective,
    start: np.ndarray,
    whitening: PriorWhitening,
    gradient_tolerance: float,
    max_iterations: int,
) -> tuple[np.ndarray, OptimizeResult]:
    """L-BFGS-B on u = R r (see `PriorWhitening`) from `start` (S,) rewards, stopping when the
    reward's largest gradient component falls below `gradient_tolerance` (checked after each
    iteration, as L-BFGS-B's own test would be on u). Returns (S,) reward and an
    OptimizeResult (x and jac in reward coordinates, fun, nit, nfev, success, message)."""
    from scipy import optimize

    last: dict[str, Any] = {"u": None}  # the evaluation at the last u: u, reward, fun, jac
    evaluations = 0

    def whitened(u: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal evaluations
        if last["u"] is None or not np.array_equal(u, last["u"]):
            reward = whitening.reward(u)
            value, gradient = objective(reward)
            evaluations += 1
            last.update(u=u.copy(), reward=reward, fun=value, jac=gradient)
        return last["fun"], whitening.gradient(last["jac"])

    def converged() -> bool:
        return bool(np.abs(last["jac"]).max() < gradient_tolerance)

    def stop_when_converged(intermediate_result: optimize.OptimizeResult) -> None:
        whitened(intermediate_result.x)
        if converged():
            raise StopIteration

    whitened(whitening.coordinates(start))
    iterations, message = 0, "the largest gradient component is below gradient_tolerance"
    if not converged():
        result = optimize.minimize(
            whitened,
            last["u"],
            jac=True,
            method="L-BFGS-B",
            callback=stop_when_converged,
            options={"maxiter": max_iterations, "gtol": 0.0, "ftol": 0.0, "maxcor": 20},
        )
        whitened(result.x)
        iterations = int(result.nit)
        if not converged():
            message = str(result.message)
    return last["reward"], optimize.OptimizeResult(
        x=last["reward"],
        fun=last["fun"],
        jac=last["jac"],
        nit=iterations,
        nfev=evaluations,
        success=converged(),
        message=message,
    )


class MaxEntIRL:
    """MaxEnt IRL + value iteration.

    `l2` and `smoothness` weight the prior (see the module docstring); `discount` and
    `vi_tolerance` are value iteration's; `gradient_tolerance` and `max_iterations` stop L-BFGS.
    `preset` "paper": no prior, `steps` plain gradient steps of `learning_rate` instead.
    `precondition` runs L-BFGS in the prior's whitened coordinates (`whitened_lbfgs`; needs
    l2 > 0, else it has no effect): the same optimum and stopping rule in fewer iterations.
    `kernel` (one of MAXENT_KERNELS) says how the objective's time loops run.
    Logs of schema 2 and older were fitted with ``precondition=False, kernel="numpy"`` (the
    study engine replays them so).
    """

    name = "maxent"

    def __init__(
        self,
        l2: float = 0.3,
        smoothness: float = 10.0,
        discount: float = 0.9,
        gradient_tolerance: float = 1e-3,
        max_iterations: int = 300,
        vi_tolerance: float = 1e-8,
        preset: str = "regularised",
        steps: int = 100,
        learning_rate: float = 0.5,
        precondition: bool = True,
        kernel: str = "auto",
    ):
        if preset not in MAXENT_PRESETS:
            raise ValueError(
                f"unknown MaxEnt preset {preset!r}; one of {', '.join(MAXENT_PRESETS)}"
            )
        self.preset = preset
        self.steps = steps
        self.learning_rate = learning_rate
        self.l2 = 0.0 if preset == "paper" else l2
        self.smoothness = 0.0 if preset == "paper" else smoothness
        self.discount = discount
        self.gradient_tolerance = gradient_tolerance
        self.max_iterations = max_iterations
        self.vi_tolerance = vi_tolerance
        self.precondition = precondition
        resolve_kernel(kernel, 0)  # checked now, resolved per map
        self.kernel = kernel

    def fit_reward(
        self,
        world: GridWorld,
        demos: list[Demonstration],
        matrix: sparse.csr_matrix | None = None,
        initial_reward: np.ndarray | None = None,
    ) -> tuple[np.ndarray, OptimizeResult]:
        """(S,) reward maximising the regularised log-likelihood, and the optimiser's result.

        `initial_reward` (S,) starts L-BFGS there instead of at 0 (a warm start, e.g. from the
        previous set's reward in a study: the optimum is the same, the iterations fewer).
        """
        from scipy import optimize  # imported on first use: it costs ~0.2 s of start-up

        if not demos:
            raise ValueError("MaxEnt IRL needs at least one demonstration")
        start = (
            np.zeros(world.n_states) if initial_reward is None else np.array(initial_reward, float)
        )
        if start.shape != (world.n_states,) or not np.isfinite(start).all():
            raise ValueError(
                f"initial_reward must be {world.n_states} finite numbers, one per state"
            )
        steps = flatten_demonstrations(demos, world.n_states)
        compiled = resolve_kernel(self.kernel, world.n_states) == "compiled"
        objective = MaxEntObjective(
            world, steps, self.l2, self.smoothness, matrix, compiled=compiled
        )
        if self.preset == "paper":
            return plain_gradient_steps(
                objective,
                world.n_states,
                self.steps,
                self.learning_rate / len(demos),
                self.gradient_tolerance,
            )
        if self.precondition and self.l2 > 0:
            whitening = PriorWhitening(world.n_states, objective.pairs, self.l2, self.smoothness)
            return whitened_lbfgs(
                objective, start, whitening, self.gradient_tolerance, self.max_iterations
            )
        result = optimize.minimize(
            objective,
            start,
            jac=True,
            method="L-BFGS-B",
            options={
                "maxiter": self.max_iterations,
                "gtol": self.gradient_tolerance,
                "ftol": 0.0,
                "maxcor": 20,
            },
        )
        return result.x, result

    def settings(self, n_states: int | None = None) -> dict[str, Any]:
        """The effective settings (what a fit uses, after the preset; with `n_states`, the
        kernel ``auto`` resolves to the one a fit on that many states uses)."""
        kernel = self.kernel if n_states is None else resolve_kernel(self.kernel, n_states)
        out = {
            "preset": self.preset,
            "l2": self.l2,
            "smoothness": self.smoothness,
            "discount": self.discount,
            "vi_tolerance": self.vi_tolerance,
            "gradient_tolerance": self.gradient_tolerance,
            "kernel": kernel,
        }
        if self.preset == "paper":
            return {**out, "steps": self.steps, "learning_rate": self.learning_rate}
        return {
            **out,
            "max_iterations": self.max_iterations,
            "precondition": self.precondition and self.l2 > 0,
        }

    def fit(
        self, world: GridWorld, demos: list[Demonstration], initial_reward: np.ndarray | None = None
    ) -> LearnResult:
        """Fit the reward (from `initial_reward` when given, see `fit_reward`), then plan."""
        start = time.perf_counter()
        matrix = transition_matrix(world)
        reward, result = self.fit_reward(world, demos, matrix, initial_reward)
        fitted = time.perf_counter()
        _, q, vi_iterations = value_iteration(
            world,
            reward,
            self.discount,
            self.vi_tolerance,
            matrix,
            compiled=resolve_kernel(self.kernel, world.n_states) == "compiled",
        )
        policy = greedy_policy(q)
        planned = time.perf_counter()
        return LearnResult(
            learner=self.name,
            reward=reward,
            policy=policy,
            iterations=int(result.nit),
            fit_seconds=fitted - start,
            plan_seconds=planned - fitted,
            info={
                "objective": float(result.fun),
                "evaluations": int(result.nfev),
                "converged": bool(result.success),
                "stop": str(result.message),
                "gradient_norm": float(np.abs(result.jac).max()),
                "horizon": max(len(d.actions) for d in demos),
                "vi_iterations": vi_iterations,
                "l2": self.l2,
                "smoothness": self.smoothness,
                "settings": self.settings(world.n_states),
                "warm_start": initial_reward is not None,
            },
        )


WARM_UP_MAP = "P..\n"
"""A three-cell corridor: a fit on it runs every first-use path of a fit in milliseconds."""
WARM_UP_DELAY = 1.0
"""Seconds before the warm-up starts: after the app's first screen (which it would slow down,
both wanting the interpreter), long before set 1 (the pages and the practice take minutes)."""


def warm_up_fits_in_background(delay: float = WARM_UP_DELAY) -> threading.Thread:
    """Import the modules a fit needs on first use (scipy's optimiser and sparse solvers: 0.2 s
    on a quiet machine, over 1.5 s under load) and run one fit on `WARM_UP_MAP` (the optimiser's
    and solvers' first calls) in a daemon thread starting after `delay` seconds; returns it.
    The study app starts it while the participant reads the first pages, so that the first
    set's learning wait is the fit alone, as every later set's is."""

    def warm_up() -> None:
        world = GridWorld(parse_map(WARM_UP_MAP, source="warm-up"), slip=0.2)
        demo = Demonstration(states=(1, 0), actions=(ACTIONS.index("left"),))
        MaxEntIRL(kernel=INTERACTIVE_KERNEL).fit(world, [demo])

    thread = threading.Timer(delay, warm_up)
    thread.name, thread.daemon = "lfdtui-warm-up-fit", True
    thread.start()
    return thread
