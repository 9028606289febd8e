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

Optimiser: scipy's L-BFGS-B, from r = 0, stopping when the largest gradient component falls
below `gradient_tolerance` or after `max_iterations` iterations.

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

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse

from lfdtui.learn.base import MAXENT_PRESETS, LearnResult
from lfdtui.learn.planning import greedy_policy, transition_matrix, value_iteration
from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld

if TYPE_CHECKING:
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


class MaxEntObjective:
    """The regularised MCE dual objective and its gradient, over sparse P."""

    def __init__(self, world: GridWorld, steps: DemoSteps, l2: float, smoothness: float = 0.0,
                 matrix: sparse.csr_matrix | None = None):
        self.world = world
        self.steps = steps
        self.l2 = l2
        self.smoothness = smoothness
        self.pairs = neighbour_pairs(world)
        self.matrix = transition_matrix(world) if matrix is None else matrix
        self.matrix_t = self.matrix.T.tocsr()
        self.goals = np.flatnonzero(world.is_goal)
        # Work buffers reused by every evaluation (fresh (T, A, S) arrays each time cost
        # more in page faults than the arithmetic on large maps).
        self._values = np.zeros((steps.horizon + 1, world.n_states))
        self._policy = np.empty((steps.horizon, world.n_actions, world.n_states))

    def soft_backward(self, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Soft values V_t (T+1, S), t = 0..T, and the soft policy pi_t (T, A, S).

        The arrays returned are the objective's work buffers, overwritten by the next call.
        """
        n_states, n_actions = self.world.n_states, self.world.n_actions
        horizon = self.steps.horizon
        values, policy = self._values, self._policy
        values[horizon] = 0.0
        goal_reward = reward[self.goals]
        values[:, self.goals] = goal_reward
        top = np.empty(n_states)
        total = np.empty(n_states)
        for t in range(horizon - 1, -1, -1):
            q = (self.matrix @ values[t + 1]).reshape(n_actions, n_states)
            np.maximum.reduce(q, axis=0, out=top)
            pi = policy[t]
            np.subtract(q, top, out=pi)
            np.exp(pi, out=pi)
            np.add.reduce(pi, axis=0, out=total)
            pi /= total
            v = values[t]
            np.log(total, out=v)
            v += top
            v += reward
            v[self.goals] = goal_reward
        return values, policy

    def expected_visits(self, policy: np.ndarray) -> np.ndarray:
        """(S,) expected visits under the soft policy (T, A, S) from the demonstrations' starts."""
        mass = self.steps.starts.copy()
        visits = np.zeros(self.world.n_states)
        flow = np.empty_like(policy[0])
        for t in range(self.steps.horizon):
            visits += mass
            np.multiply(policy[t], mass, out=flow)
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
            np.bincount(self.pairs[:, 0], diff, n) - np.bincount(self.pairs[:, 1], diff, n))
        return value, gradient

    def __call__(self, reward: np.ndarray) -> tuple[float, np.ndarray]:
        values, policy = self.soft_backward(reward)
        prior_value, prior_gradient = self.prior(reward)
        value = float(self.steps.starts @ values[0]) - float(self.steps.visits @ reward) + prior_value
        gradient = self.expected_visits(policy) - self.steps.visits + prior_gradient
        return value, gradient


def plain_gradient_steps(objective: MaxEntObjective, n_states: int, steps: int, step_size: float,
                         gradient_tolerance: float):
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
        x=reward, fun=value, jac=gradient, nit=steps, nfev=steps + 1, success=success,
        message=f"{steps} fixed gradient steps" + ("" if success else " (gradient above tolerance)"))


class MaxEntIRL:
    """MaxEnt IRL + value iteration.

    `l2` and `smoothness` weight the prior (see the module docstring); `discount` and
    `vi_tolerance` are value iteration's; `gradient_tolerance` and `max_iterations` stop L-BFGS.
    `preset` "paper": no prior, `steps` plain gradient steps of `learning_rate` instead.
    """

    name = "maxent"

    def __init__(self, l2: float = 0.3, smoothness: float = 10.0, discount: float = 0.9,
                 gradient_tolerance: float = 1e-3, max_iterations: int = 300,
                 vi_tolerance: float = 1e-8, preset: str = "regularised", steps: int = 100,
                 learning_rate: float = 0.5):
        if preset not in MAXENT_PRESETS:
            raise ValueError(f"unknown MaxEnt preset {preset!r}; one of {', '.join(MAXENT_PRESETS)}")
        self.preset = preset
        self.steps = steps
        self.learning_rate = learning_rate
        self.l2 = 0.0 if preset == "paper" else l2
        self.smoothness = 0.0 if preset == "paper" else smoothness
        self.discount = discount
        self.gradient_tolerance = gradient_tolerance
        self.max_iterations = max_iterations
        self.vi_tolerance = vi_tolerance

    def fit_reward(self, world: GridWorld, demos: list[Demonstration],
                   matrix: sparse.csr_matrix | None = None,
                   initial_reward: np.ndarray | None = None) -> tuple[np.ndarray, OptimizeResult]:
        """(S,) reward maximising the regularised log-likelihood, and the optimiser's result.

        `initial_reward` (S,) starts L-BFGS there instead of at 0 (a warm start from the
        previous fit: the objective is convex, so only the iterations change)."""
        from scipy import optimize  # imported on first use: it costs ~0.2 s of start-up

        if not demos:
            raise ValueError("MaxEnt IRL needs at least one demonstration")
        steps = flatten_demonstrations(demos, world.n_states)
        objective = MaxEntObjective(world, steps, self.l2, self.smoothness, matrix)
        if self.preset == "paper":
            return plain_gradient_steps(objective, world.n_states, self.steps,
                                        self.learning_rate / len(demos), self.gradient_tolerance)
        result = optimize.minimize(
            objective, np.zeros(world.n_states) if initial_reward is None else
            np.asarray(initial_reward, dtype=float), jac=True, method="L-BFGS-B",
            options={"maxiter": self.max_iterations, "gtol": self.gradient_tolerance,
                     "ftol": 0.0, "maxcor": 20},
        )
        return result.x, result

    def settings(self) -> dict:
        """The effective settings (what a fit uses, after the preset)."""
        out = {"preset": self.preset, "l2": self.l2, "smoothness": self.smoothness,
               "discount": self.discount, "vi_tolerance": self.vi_tolerance,
               "gradient_tolerance": self.gradient_tolerance}
        if self.preset == "paper":
            return {**out, "steps": self.steps, "learning_rate": self.learning_rate}
        return {**out, "max_iterations": self.max_iterations}

    def fit(self, world: GridWorld, demos: list[Demonstration],
            initial_reward: np.ndarray | None = None) -> LearnResult:
        start = time.perf_counter()
        matrix = transition_matrix(world)
        reward, result = self.fit_reward(world, demos, matrix, initial_reward)
        fitted = time.perf_counter()
        _, q, vi_iterations = value_iteration(world, reward, self.discount, self.vi_tolerance, matrix)
        policy = greedy_policy(q)
        planned = time.perf_counter()
        return LearnResult(
            learner=self.name, reward=reward, policy=policy, iterations=int(result.nit),
            fit_seconds=fitted - start, plan_seconds=planned - fitted,
            info={"objective": float(result.fun), "evaluations": int(result.nfev),
                  "converged": bool(result.success), "stop": str(result.message),
                  "gradient_norm": float(np.abs(result.jac).max()),
                  "horizon": max(len(d.actions) for d in demos),
                  "vi_iterations": vi_iterations, "l2": self.l2,
                  "smoothness": self.smoothness, "settings": self.settings()},
        )
