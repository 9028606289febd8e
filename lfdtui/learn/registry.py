"""The learners a study may name, as plain data: one home for their names and settings.

`lfdtui.learn.make_learner` builds them, the study file's ``[learner]`` is checked against
them, and the study engine reads here whether a learner plans with the study's discount and
can start a fit from a given reward, instead of inspecting the classes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType

from lfdtui.learn.base import MAXENT_KERNELS, MAXENT_PRESETS


class LearnerName(StrEnum):
    """The learners: MaxEnt IRL with value iteration, and behavioural cloning."""

    MAXENT = "maxent"
    BC = "bc"


@dataclass(frozen=True)
class LearnerSpec:
    """What a study needs to know of one learner.

    `settings`: the allowed ``[learner.settings]`` keys and their type: int or float (a number
    > 0), bool, or a tuple of the allowed strings; `plans_with_discount`: it takes
    the study's ``world.discount`` as its ``discount``; `warm_starts`: its ``fit`` starts from
    the ``initial_reward`` (S,) it is given (every learner takes one; the others ignore it).
    """

    settings: Mapping[str, type | tuple[str, ...]]
    plans_with_discount: bool
    warm_starts: bool


LEARNER_SPECS: Mapping[str, LearnerSpec] = MappingProxyType(
    {
        LearnerName.MAXENT: LearnerSpec(
            settings=MappingProxyType(
                {
                    "l2": float,
                    "smoothness": float,
                    "gradient_tolerance": float,
                    "max_iterations": int,
                    "vi_tolerance": float,
                    "preset": MAXENT_PRESETS,
                    "steps": int,
                    "learning_rate": float,
                    "precondition": bool,
                    "kernel": MAXENT_KERNELS,
                }
            ),
            plans_with_discount=True,
            warm_starts=True,
        ),
        LearnerName.BC: LearnerSpec(
            settings=MappingProxyType({}), plans_with_discount=False, warm_starts=False
        ),
    }
)
"""Learner name -> its `LearnerSpec`, in `LearnerName` order."""

LEARNER_NAMES: tuple[str, ...] = tuple(name.value for name in LearnerName)
"""The learner names in order, ("maxent", "bc")."""
