"""The study's vocabulary, in one place: conditions, assignment modes, the name rule, the steps,
event types, end reasons, prediction phases, performance definitions, goal answers, the
rating scale and the hash chain's algorithms.

Plain data with no numpy, so that the CLI, the ledger, the log checks and the analysis can all
import it cheaply. Every other module takes these names from here.
"""

from __future__ import annotations

import re
from enum import StrEnum

from lfdtui.glyphs import role_text


class Word(StrEnum):
    """A word of the vocabulary: a str (equal to, hashed and logged as its value) that reads
    as its value in messages too (``repr`` is the value's)."""

    def __repr__(self) -> str:
        return repr(self.value)


class Condition(Word):
    """The two experimental conditions: explanatory feedback (EF) and no feedback (NF)."""

    EF = "ef"
    NF = "nf"

    @property
    def label(self) -> str:
        """The condition as tables and reports show it: "EF" or "NF"."""
        return self.value.upper()


def condition_label(condition: str, labels: dict[str, str] | None = None) -> str:
    """The display label of a condition name: its study's label when `labels` (name -> label)
    has it, else "ef" -> "EF"; other names (e.g. "all") as given."""
    if labels and condition in labels:
        return labels[condition]
    return Condition(condition).label if condition in CONDITIONS else condition


class ExplainWhen(Word):
    """When a condition shows explanatory trajectories: after every demonstration set (the
    paper's EF), once at the end after the final predictions (the paper's NF), or never."""

    EVERY_SET = "every_set"
    END = "end"
    NEVER = "never"


class AssignmentMode(Word):
    """How a session gets its condition: forced to one, or balanced by the ledger (`auto`)."""

    EF = "ef"
    NF = "nf"
    AUTO = "auto"


CONDITIONS: tuple[str, ...] = tuple(c.value for c in Condition)
"""The condition names in their fixed order, ("ef", "nf")."""

ASSIGNMENT_MODES: tuple[str, ...] = tuple(m.value for m in AssignmentMode)
"""The assignment modes of the default study, ("ef", "nf", "auto"): a study's own are "auto"
and its condition names."""
AUTO = AssignmentMode.AUTO.value
"""The assignment mode that balances the study's conditions."""
POOLED = "all"
"""The group name of a table's pooled column; no condition may be named so (nor `AUTO`)."""
MIN_CONDITIONS, MAX_CONDITIONS = 2, 6
"""How many conditions (arms) a study may define."""


def one_of(values: list[str] | tuple[str, ...]) -> str:
    """``"ef, nf or auto"``: `values` for a message."""
    values = [str(v) for v in values]
    return ", ".join(values[:-1]) + " or " + values[-1] if len(values) > 1 else values[0]


def assignment_choices(conditions: tuple[str, ...]) -> tuple[str, ...]:
    """The assignment modes of a study whose conditions are `conditions`: each of them, then
    `AUTO` (("ef", "nf", "auto") in the default study)."""
    return (*conditions, AUTO)


ASSIGNMENT_RULES: tuple[str, ...] = ("permuted_blocks", "alternation")
"""How ``auto`` balances the conditions: permuted blocks (each block of `DEFAULT_BLOCK_SIZE`
sessions holds each condition equally often, in an order drawn from the sessions folder's
secret) or strict alternation (the condition with fewer sessions so far; predictable). The
first is the default study's rule; a header or study record without a rule ran alternation."""
LEGACY_ASSIGNMENT_RULE = "alternation"
"""The rule of every session logged before the rule was named."""
DEFAULT_BLOCK_SIZE = 4


def default_block_size(arms: int) -> int:
    """The permuted blocks' size of a study that does not set one: the smallest multiple of the
    number of conditions `arms` that is at least `DEFAULT_BLOCK_SIZE` (4 for two or four arms,
    6 for three, 5 for five)."""
    return arms * -(-DEFAULT_BLOCK_SIZE // arms)


MAX_NAME_LENGTH = 64
NAME_CHARACTERS = "A-Za-z0-9_-"
"""The characters of a name, as a regular-expression character set."""
NAME_REGEX = rf"[A-Za-z0-9_][{NAME_CHARACTERS}]{{0,{MAX_NAME_LENGTH - 1}}}"
"""Participant ids, study names and file-name parts: 1-64 ASCII letters, digits, '-' or '_',
not starting with '-'. The log schema's `pattern` for these fields is ``^NAME_REGEX$``."""
NAME_PATTERN = re.compile(NAME_REGEX)


class StepName(Word):
    """The protocol's steps, in protocol order (`lfdtui.study.engine.FLOW` orders them)."""

    STATEMENT = "statement"
    CONSENT = "consent"
    DEMOGRAPHICS = "demographics"
    INSTRUCTIONS = "instructions"
    PRACTICE = "practice"
    PRACTICE_FEEDBACK = "practice_feedback"
    DEMONSTRATION = "demonstration"
    PERFORMANCE = "performance"
    EXPLANATION = "explanation"
    ACTION_PREDICTION = "action_prediction"
    GOAL_PREDICTION = "goal_prediction"
    AFTER_TASK = "after_task"
    SURVEY = "survey"
    DEBRIEF = "debrief"
    ENDED = "ended"


class EventType(Word):
    """The ``type`` of every logged record: the inputs a participant or an experimenter sends,
    then the records the engine derives (a step, a demonstration's end, a learning result,
    the session's end, the completion code)."""

    CONTINUE = "continue"
    CONSENT = "consent"
    DEMOGRAPHICS = "demographics"
    CHOOSE_START = "choose_start"
    MOVE = "move"
    RESTART_DEMO = "restart_demo"
    INTERRUPT_DEMO = "interrupt_demo"
    PREDICT_ACTION = "predict_action"
    PREDICT_GOAL = "predict_goal"
    AFTER_TASK = "after_task"
    SURVEY = "survey"
    ABORT = "abort"
    QUIT = "quit"
    RESUMED = "resumed"
    NOTE = "note"
    STEP = "step"
    DEMO_END = "demo_end"
    LEARNED = "learned"
    END = "end"
    COMPLETION = "completion"


ANYTIME_EVENTS: frozenset[EventType] = frozenset(
    {EventType.ABORT, EventType.QUIT, EventType.RESUMED, EventType.NOTE}
)
"""Events valid in every step but the end: an experimenter's abort, the participant quitting
(the session stays resumable), a resume marker, and a free-text experimenter note."""
DERIVED_EVENTS: frozenset[EventType] = frozenset(
    {EventType.STEP, EventType.DEMO_END, EventType.LEARNED, EventType.END, EventType.COMPLETION}
)
"""The records the engine writes itself; every other type is an input."""
INPUT_EVENTS: frozenset[EventType] = frozenset(EventType) - DERIVED_EVENTS
"""Every event type that comes from outside the engine."""
HEADER_TYPE = "header"
"""The ``type`` of a log's first line."""


class DemoEndReason(Word):
    """Why a demonstration ended (``demo_end.reason``): only ``goal`` makes it valid."""

    GOAL = "goal"
    BUDGET = "budget"
    ABANDONED = "abandoned"
    INTERRUPTED = "interrupted"


class SessionEnd(Word):
    """How a session ended (``end.how``); only a ``quit`` session may be resumed."""

    COMPLETED = "completed"
    DECLINED = "declined"
    ABORTED = "aborted"
    QUIT = "quit"


class PredictionPhase(Word):
    """The prediction sub-tasks: ``initial`` (after set 1) and ``final`` (after the task), as
    logged; ``initial_done`` and ``final_done`` are the engine's state once each is over."""

    INITIAL = "initial"
    FINAL = "final"
    INITIAL_DONE = "initial_done"
    FINAL_DONE = "final_done"


LOGGED_PHASES: tuple[PredictionPhase, ...] = (PredictionPhase.INITIAL, PredictionPhase.FINAL)
"""The phases a prediction record may name."""


class PerformanceDefinition(Word):
    """What counts as a successful start of the robot (`lfdtui.study.performance`)."""

    T_U = "t_u"
    ANY_GOAL = "any_goal"
    RULE_TARGET = "rule_target"


class GoalAnswer(Word):
    """Where the robot's rollout from a cell ends, a goal prediction's answer and a goal's
    role: the preferred goal, the non-preferred goal, or no goal."""

    PREFERRED = "preferred"
    NON_PREFERRED = "non_preferred"
    NONE = "none"

    @property
    def text(self) -> str:
        """The words a participant reads ("non-preferred"), as `lfdtui.glyphs.role_text`
        writes a goal's role."""
        return role_text(self.value)


class AfterTaskChoice(Word):
    """The participant's choice once the task has ended: keep teaching, or finish."""

    CONTINUE = "continue"
    FINISH = "finish"


SCALE = range(1, 8)
"""The rating scale of certainty, demographics and survey answers: whole numbers 1-7."""
SCALE_TEXT = f"{SCALE.start}-{SCALE.stop - 1}"
"""The scale as a participant reads it, "1-7"."""
SCALE_WORDS = f"{SCALE.start} to {SCALE.stop - 1}"
"""The scale in a sentence, "1 to 7"."""


class ChainAlgorithm(Word):
    """How a log's hash chain (and the ledger's ``auth``) digests a line, as a header's
    ``chain.alg`` names it: plain SHA-256, or HMAC-SHA256 under the key of ``$LFDTUI_LOG_KEY``
    (`lfdtui.store.chain` computes them)."""

    PLAIN = "sha256"
    KEYED = "hmac-sha256"
