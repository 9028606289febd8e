"""What a view is told about the current step: `Step`, its name and one frozen info record per
kind of step, each with the fields its ``step`` log record keeps (`Step.logged`).

Cells are ``[row, col]`` lists as logged; trajectories are `lfdtui.explain` trajectories'
JSON; a history holds one learning summary per set (``set``, ``demonstrations``,
``performance``, ``goal_reach_rate``); items are a survey's or demographics' questions
(``id``, ``text``, ``low``, ``high``, ``reverse``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic

from typing_extensions import TypeVar

from lfdtui.study.vocab import PredictionPhase, SessionEnd, StepName


@dataclass(frozen=True)
class TextInfo:
    """The explanatory statement or the consent form: one text to read."""

    text: str

    def logged(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class ItemsInfo:
    """Demographics or the survey: the items answered on the rating scale."""

    items: tuple[dict[str, Any], ...]

    def logged(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class InstructionsInfo:
    """Instruction page `page` (1-based) of `pages`."""

    page: int
    pages: int
    text: str

    def logged(self) -> dict[str, Any]:
        return {"page": self.page}


@dataclass(frozen=True)
class DemoInfo:
    """A demonstration attempt: in the practice (no set) or of a set, demonstration `demo` of
    `per_set`, with `valid_total` valid ones so far; `transition` is a line to show first."""

    practice: bool
    attempt: int
    set: int | None = None
    demo: int | None = None
    per_set: int | None = None
    valid_total: int | None = None
    transition: str = ""

    def logged(self) -> dict[str, Any]:
        out: dict[str, Any] = {"practice": self.practice, "attempt": self.attempt}
        if not self.practice:
            out.update({"set": self.set, "demo": self.demo})
        return out


@dataclass(frozen=True)
class PracticeFeedbackInfo:
    """The pre-defined robot's trajectories on the practice map, under the notice `label`."""

    label: str
    trajectories: tuple[dict[str, Any], ...]
    performance: float

    def logged(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class PerformanceInfo:
    """The robot's performance after set `set` (fractions in `history`) against `threshold`."""

    set: int
    history: tuple[dict[str, Any], ...]
    threshold: float
    task_ended: bool
    threshold_reached: bool
    min_sets: int
    performance_definition: str

    def logged(self) -> dict[str, Any]:
        return {"set": self.set}


@dataclass(frozen=True)
class ExplanationInfo:
    """The explanatory trajectories of the robot learnt after set `set`; `final`: shown after
    the final predictions (the NF condition's only explanation)."""

    set: int
    trajectories: tuple[dict[str, Any], ...]
    final: bool

    def logged(self) -> dict[str, Any]:
        return {"set": self.set}


@dataclass(frozen=True)
class AfterTaskInfo:
    """The choice to keep teaching or finish, after set `set` of at most `max_sets`."""

    set: int
    history: tuple[dict[str, Any], ...]
    max_sets: int

    def logged(self) -> dict[str, Any]:
        return {"set": self.set}


@dataclass(frozen=True)
class PredictionInfo:
    """Prediction `index` (1-based) of `count` in `phase`, about `cell`, of the cells `states`."""

    phase: PredictionPhase
    index: int
    count: int
    cell: list[int]
    states: tuple[list[int], ...]

    def logged(self) -> dict[str, Any]:
        return {"phase": self.phase, "index": self.index, "cell": self.cell}


@dataclass(frozen=True)
class DebriefInfo:
    """The debriefing text, and the study's completion code and redirect address ("" unset)."""

    text: str
    code: str = ""
    redirect_url: str = ""

    def logged(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class EndedInfo:
    """The session has ended, `how`."""

    how: SessionEnd

    def logged(self) -> dict[str, Any]:
        return {"how": self.how}


StepInfo = (
    TextInfo
    | ItemsInfo
    | InstructionsInfo
    | DemoInfo
    | PracticeFeedbackInfo
    | PerformanceInfo
    | ExplanationInfo
    | AfterTaskInfo
    | PredictionInfo
    | DebriefInfo
    | EndedInfo
)

InfoT = TypeVar("InfoT", bound=StepInfo, default=StepInfo, covariant=True)
"""The kind of a step's info; a plain `Step` may hold any (a view of one kind of step reads a
`Step[DemoInfo]`, say)."""


@dataclass(frozen=True)
class Step(Generic[InfoT]):
    """The current step, as plain data for a view: its name and its typed `info`."""

    name: StepName
    info: InfoT

    def logged(self) -> dict[str, Any]:
        """The ``step`` record of this step: its name and the fields that check the order and
        time the sub-tasks."""
        return {"name": self.name, **self.info.logged()}
