"""A study's conditions (its arms, assigned between participants): each a name, the label
tables and reports show, the explainer that picks its explanatory trajectories and when it
shows them (`lfdtui.study.vocab.ExplainWhen`).

A study file defines them as ``[conditions.NAME]`` tables, 2 to 6, in file order (the order
of ties in balancing and of columns in reports). A study without them, and every log written
before conditions were defined in study files, has the paper's two: EF (adaptive
explanations after every set) and NF (the same explanations once, after the final
predictions).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lfdtui.study.vocab import Condition, ExplainWhen


@dataclass(frozen=True)
class ConditionSpec:
    """One condition: `name` (the vocabulary's name rule; logged as the session's condition),
    `label` (display), `explainer` (`lfdtui.explain.registry`), `explain` (an `ExplainWhen`)
    and `ethics_approval`: the approval a study states for showing people a simulation-only
    explainer (sham: another robot's trajectories, a deception), None for any other."""

    name: str
    label: str
    explainer: str
    explain: str
    ethics_approval: str | None = None

    @property
    def explains_every_set(self) -> bool:
        """Whether an explanation step follows every set's performance."""
        return self.explain == ExplainWhen.EVERY_SET

    @property
    def explains_at_end(self) -> bool:
        """Whether one explanation step follows the final predictions."""
        return self.explain == ExplainWhen.END


DEFAULT_CONDITIONS: tuple[ConditionSpec, ...] = (
    ConditionSpec(Condition.EF.value, Condition.EF.label, "adaptive", ExplainWhen.EVERY_SET.value),
    ConditionSpec(Condition.NF.value, Condition.NF.label, "adaptive", ExplainWhen.END.value),
)
"""The default study's arms, and those of every study record logged without ``conditions``."""


def conditions_of_record(logged: list | None) -> tuple[ConditionSpec, ...]:
    """The conditions of a logged study record's ``conditions`` (a list of ConditionSpec
    fields); a record without them ran `DEFAULT_CONDITIONS`."""
    if not logged:
        return DEFAULT_CONDITIONS
    return tuple(ConditionSpec(**item) for item in logged)


def conditions_record(conditions: tuple[ConditionSpec, ...]) -> list[dict] | None:
    """The study record's ``conditions``: a list of each condition's fields (an absent
    ``ethics_approval`` left out), or None for `DEFAULT_CONDITIONS`, which a record leaves out
    (so the default study's record is the one logged before studies defined conditions)."""
    if conditions == DEFAULT_CONDITIONS:
        return None
    return [{k: v for k, v in dataclasses.asdict(c).items() if v is not None} for c in conditions]


def condition_names(conditions: tuple[ConditionSpec, ...]) -> tuple[str, ...]:
    """The names of `conditions`, in study order."""
    return tuple(c.name for c in conditions)


def condition_labels(conditions: tuple[ConditionSpec, ...]) -> dict[str, str]:
    """name -> label of `conditions`, in study order."""
    return {c.name: c.label for c in conditions}
