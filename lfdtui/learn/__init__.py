"""Learners behind one protocol (MaxEnt IRL, behavioural cloning) and value iteration."""

from typing import Any

from lfdtui.learn.base import Learner, LearnResult
from lfdtui.learn.bc import BehaviouralCloning
from lfdtui.learn.maxent import MaxEntIRL
from lfdtui.learn.registry import LEARNER_NAMES, LEARNER_SPECS, LearnerName, LearnerSpec

LEARNERS = {cls.name: cls for cls in (MaxEntIRL, BehaviouralCloning)}
"""Learner name -> its class (the names and what they take: `lfdtui.learn.registry`)."""


def make_learner(name: str, **settings: Any) -> Learner:
    """A learner by name ('maxent' or 'bc') with its settings."""
    if name not in LEARNER_SPECS:
        raise ValueError(f"unknown learner {name!r}; choose one of {', '.join(LEARNER_NAMES)}")
    return LEARNERS[name](**settings)


__all__ = [
    "Learner",
    "LearnResult",
    "MaxEntIRL",
    "BehaviouralCloning",
    "LEARNERS",
    "LEARNER_NAMES",
    "LEARNER_SPECS",
    "LearnerName",
    "LearnerSpec",
    "make_learner",
]
