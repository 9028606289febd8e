"""The payloads of the input events whose checks are more than a lookup, each a frozen record
read from an event's data (`of`), which raises `InvalidEvent` naming the field at fault.

The engine reads every input through these, so what an event may carry is written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeGuard

from lfdtui.errors import LfdError
from lfdtui.study.vocab import SCALE, SCALE_WORDS, AfterTaskChoice, GoalAnswer
from lfdtui.world import ACTIONS


class InvalidEvent(LfdError):
    """An event that is not valid in the current step, or malformed for it."""


def _is_whole(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _action(value: Any) -> str:
    if value not in ACTIONS:
        raise InvalidEvent(f"unknown action {value!r}", hint="one of " + ", ".join(ACTIONS))
    return str(value)


def _certainty(data: dict[str, Any]) -> int:
    certainty = data.get("certainty")
    if not _is_whole(certainty) or certainty not in SCALE:
        raise InvalidEvent(f"certainty must be an integer from {SCALE_WORDS}")
    return certainty


@dataclass(frozen=True)
class Abort:
    """An experimenter's abort: `reason`, a non-empty text."""

    reason: str

    @classmethod
    def of(cls, data: dict[str, Any]) -> Abort:
        reason = str(data.get("reason", "")).strip()
        if not reason:
            raise InvalidEvent("an abort needs a reason", hint='{"reason": "..."}')
        return cls(reason)


@dataclass(frozen=True)
class Resumed:
    """A resume marker: the last `after_seq` logged before, and the simulated `teacher` that
    plays the rest (an object with a ``name``; None: the participant goes on)."""

    after_seq: Any
    teacher: dict[str, Any] | None = None

    @classmethod
    def of(cls, data: dict[str, Any]) -> Resumed:
        teacher = data.get("teacher")
        if "teacher" in data and (
            not isinstance(teacher, dict) or not isinstance(teacher.get("name"), str)
        ):
            raise InvalidEvent("'teacher' must be an object with a 'name'")
        return cls(data.get("after_seq"), teacher if "teacher" in data else None)

    def logged(self) -> dict[str, Any]:
        return {
            "after_seq": self.after_seq,
            **({"teacher": self.teacher} if self.teacher is not None else {}),
        }


@dataclass(frozen=True)
class Consent:
    """The consent answer."""

    agree: bool

    @classmethod
    def of(cls, data: dict[str, Any]) -> Consent:
        agree = data.get("agree")
        if not isinstance(agree, bool):
            raise InvalidEvent("consent needs 'agree': true or false")
        return cls(agree)


@dataclass(frozen=True)
class Move:
    """One arrow key of a demonstration: the intended `action` (one of ACTIONS)."""

    action: str

    @classmethod
    def of(cls, data: dict[str, Any]) -> Move:
        return cls(_action(data.get("action")))


@dataclass(frozen=True)
class PredictAction:
    """An action prediction: the move the robot makes (one of ACTIONS), certainty on SCALE."""

    action: str
    certainty: int

    @classmethod
    def of(cls, data: dict[str, Any]) -> PredictAction:
        certainty = _certainty(data)
        return cls(_action(data.get("action")), certainty)


@dataclass(frozen=True)
class PredictGoal:
    """A goal prediction: where the robot's rollout ends (a GoalAnswer), certainty on SCALE."""

    goal: GoalAnswer
    certainty: int

    @classmethod
    def of(cls, data: dict[str, Any]) -> PredictGoal:
        certainty = _certainty(data)
        goal = data.get("goal")
        if goal not in tuple(GoalAnswer):
            raise InvalidEvent(
                f"unknown goal answer {goal!r}", hint="one of " + ", ".join(GoalAnswer)
            )
        return cls(GoalAnswer(goal), certainty)


@dataclass(frozen=True)
class AfterTask:
    """The choice once the task has ended."""

    choice: AfterTaskChoice

    @classmethod
    def of(cls, data: dict[str, Any]) -> AfterTask:
        choice = data.get("choice")
        if choice not in tuple(AfterTaskChoice):
            raise InvalidEvent("after_task needs 'choice': 'continue' or 'finish'")
        return cls(AfterTaskChoice(choice))
