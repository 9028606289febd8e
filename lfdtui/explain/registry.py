"""The explainers a session may use, as plain data: one home for their names and rules.

An explainer picks the explanatory trajectories shown after a set. It is given the robot's
policy (S,), its rollout summary with ``successful`` as the study's performance definition
says, T_u, how many to show, a per-set seed, the participant's seed, and `success_of` (that
definition applied to any rollout summary); it returns trajectories labelled by `success_of`.
Like the rest of `lfdtui.explain` it never needs to know which learner made the policy.
How many it shows (k) is the study's ``explanations_shown``; an explainer's `settings` are the
other fixed values that decide what it shows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType

import numpy as np

from lfdtui.explain.rollout import RolloutSummary, Trajectory, rollout
from lfdtui.explain.sampling import sample_from_summary
from lfdtui.explain.sham import DECOY_DRIFT, DECOY_REGIONS, MAX_DECOYS, sham_sample
from lfdtui.world.dynamics import GridWorld


class ExplainerName(StrEnum):
    """The paper's adaptive sampler, its ablation (uniform random starts), showing nothing, and
    the sham control of simulated pilots."""

    ADAPTIVE = "adaptive"
    RANDOM = "random"
    NONE = "none"
    SHAM = "sham"


def adaptive_sample(
    world: GridWorld,
    policy: np.ndarray,
    summary: RolloutSummary,
    terminals: frozenset[int],
    k: int,
    seed: int,
    participant_seed: int,
    success_of: Callable[[RolloutSummary], np.ndarray],
) -> list[Trajectory]:
    """The paper's explainer (`lfdtui.explain.sampling`): k of the robot's own trajectories,
    labelled as `summary.successful` says."""
    sample = sample_from_summary(world, policy, summary, terminals, k, seed)
    by_start = dict(zip(summary.starts.tolist(), summary.successful.tolist(), strict=True))
    return [dataclasses.replace(t, successful=bool(by_start[t.start])) for t in sample]


def random_sample(
    world: GridWorld,
    policy: np.ndarray,
    summary: RolloutSummary,
    terminals: frozenset[int],
    k: int,
    seed: int,
    participant_seed: int,
    success_of: Callable[[RolloutSummary], np.ndarray],
) -> list[Trajectory]:
    """The ablation of adaptive sampling: k of the robot's own trajectories from start cells
    drawn uniformly without replacement (seeded by `seed`), in the order drawn, labelled as
    `summary.successful` says: neither the success ratio nor the spread is kept."""
    rng = np.random.default_rng(seed)
    starts = rng.choice(summary.starts, size=min(k, len(summary.starts)), replace=False)
    by_start = dict(zip(summary.starts.tolist(), summary.successful.tolist(), strict=True))
    return [
        dataclasses.replace(t, successful=bool(by_start[t.start]))
        for t in (rollout(world, policy, int(s), terminals) for s in starts)
    ]


def no_explanations(
    world: GridWorld,
    policy: np.ndarray,
    summary: RolloutSummary,
    terminals: frozenset[int],
    k: int,
    seed: int,
    participant_seed: int,
    success_of: Callable[[RolloutSummary], np.ndarray],
) -> list[Trajectory]:
    """Shows nothing (an explanation step without trajectories): []."""
    return []


@dataclass(frozen=True)
class ExplainerSpec:
    """One explainer: its `sample` function (module docstring) and whether it is
    `simulation_only` (shows a participant something other than their robot: a person's
    session refuses it)."""

    sample: Callable[..., list[Trajectory]]
    simulation_only: bool
    description: str
    settings: Mapping[str, float] = dataclasses.field(default_factory=dict)
    """The fixed values that decide what it shows, logged in a simulated session's header."""


EXPLAINERS: Mapping[str, ExplainerSpec] = MappingProxyType(
    {
        ExplainerName.ADAPTIVE: ExplainerSpec(
            adaptive_sample, False, "the robot's own trajectories, adaptively sampled (the paper)"
        ),
        ExplainerName.RANDOM: ExplainerSpec(
            random_sample,
            False,
            "the robot's own trajectories from uniformly random start cells "
            "(the ablation of adaptive sampling)",
        ),
        ExplainerName.NONE: ExplainerSpec(no_explanations, False, "no trajectories at all"),
        ExplainerName.SHAM: ExplainerSpec(
            sham_sample,
            True,
            "a decoy robot's trajectories with the same counts and labels "
            "(a control for simulated pilots)",
            MappingProxyType(
                {"regions": DECOY_REGIONS, "drift": DECOY_DRIFT, "max_decoys": MAX_DECOYS}
            ),
        ),
    }
)
"""Explainer name -> its `ExplainerSpec`, in `ExplainerName` order."""

EXPLAINER_NAMES: tuple[str, ...] = tuple(name.value for name in ExplainerName)
DEFAULT_EXPLAINER = ExplainerName.ADAPTIVE.value


def check_explainer(name: str, simulated: bool) -> str:
    """`name` if a session may use it (ValueError naming the choices, or saying that a
    simulation-only explainer is refused for a person's session)."""
    if name not in EXPLAINERS:
        raise ValueError(f"unknown explainer {name!r}; choose one of {', '.join(EXPLAINER_NAMES)}")
    if EXPLAINERS[name].simulation_only and not simulated:
        raise ValueError(
            f"the {name!r} explainer is for simulated participants only: it shows "
            "trajectories of a robot that is not the participant's"
        )
    return name
