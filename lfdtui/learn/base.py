"""The learner protocol: fit on a world and demonstrations, return a reward and a policy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld

MAXENT_PRESETS = ("regularised", "paper")
"""MaxEnt IRL variants (``learner.settings.preset``): ``regularised`` (Gaussian prior,
L-BFGS to convergence; the default) and ``paper`` (no prior, fixed plain gradient steps)."""

MAXENT_KERNELS = ("auto", "compiled", "numpy")
"""How the MaxEnt objective's time loops run (``learner.settings.kernel``): ``compiled``
(numba loops, `lfdtui.learn.kernels`), ``numpy`` (whole-array NumPy steps), or ``auto`` (the
faster of the two for the map: compiled up to `lfdtui.learn.maxent.COMPILED_MAX_STATES`
states). The results agree to rounding (1e-12); the learned record logs the kernel used."""


@dataclass(frozen=True)
class LearnResult:
    """What a learner produced.

    `reward` (S,) over states; `policy` (S,) action index per state (goals: 0, unused);
    `iterations` the optimiser's iterations (0 when there is no optimisation);
    `info` learner-specific figures (objective value, stopping reason, ...).
    """

    learner: str
    reward: np.ndarray
    policy: np.ndarray
    iterations: int = 0
    fit_seconds: float = 0.0
    plan_seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)


class Learner(Protocol):
    """Anything that turns demonstrations into a policy (its name: `LearnerName`)."""

    name: str

    def fit(
        self, world: GridWorld, demos: list[Demonstration], initial_reward: np.ndarray | None = None
    ) -> LearnResult:
        """Learn from `demos` (at least one; each a walk in `world`) a reward and a policy.

        `initial_reward` (S,) finite numbers, one per state: where a learner that optimises a
        reward starts (a warm start, e.g. from the previous set's reward in a study; the
        optimum is the same, the iterations fewer). Only a learner whose `LearnerSpec` says
        `warm_starts` uses it; the others ignore it. Raises ValueError on no demonstrations
        or an `initial_reward` of the wrong shape."""
        ...
