"""The participant texts' templating: placeholders filled from the study configuration, and
hard-wrapped lines joined.

Participant-facing texts may contain placeholders that are filled from the configuration
when the study is loaded, so the instructions follow the numbers (see `PLACEHOLDERS`):
``{demos_per_set}``, ``{threshold_percent}`` ... Only ``{name}`` with a known name is replaced
(`fill`); an unknown ``{name}`` is an error. The words some placeholders stand for
(`SUCCESS_MEANINGS`, `BUDGET_DEPENDS_ON`, `AFTER_TASK_CHOICE`, `screen_shows`) are here too.

Texts are reflowed (`reflow`): paragraphs are separated by blank lines; inside a paragraph a
line break becomes a space, except before a line starting with a space (list items), which
keeps its own line. The result has one line per paragraph or list item, for the view to wrap
to the terminal's width.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from lfdtui.study.vocab import PerformanceDefinition

PLACEHOLDER_PATTERN = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


PLACEHOLDERS = (
    "demos_per_set",
    "explanations_shown",
    "action_predictions",
    "goal_predictions",
    "threshold_percent",
    "max_sets",
    "intended_percent",
    "slip_percent",
    "slip_side_percent",
    "preferred_reach",
    "min_sets",
    "success_meaning",
    "budget_depends_on",
    "screen_shows",
    "after_task_choice",
)
"""Names usable as ``{name}`` in texts."""


VIEW_PLACEHOLDERS = ("preferred_look", "non_preferred_look")
"""Names left in the texts for the app to fill from its drawing mode (Unicode or ASCII,
colour or not): how the goals look, e.g. "a blue pentagon (⬟)" or "the letter P"."""


SUCCESS_MEANINGS: dict[str, str] = {
    PerformanceDefinition.T_U: (
        "it ends in a goal that at least one of your demonstrations ended in (which of the "
        "two goals the rule asks for from that cell does not count here)"
    ),
    PerformanceDefinition.ANY_GOAL: (
        "it ends in either goal (which of the two goals the rule asks for from that cell does "
        "not count here)"
    ),
    PerformanceDefinition.RULE_TARGET: (
        "it ends in the goal the rule asks for from that cell: the preferred goal if it is "
        "within that cell's budget, the non-preferred goal otherwise"
    ),
}
"""What "successful" means, for a participant, under each performance definition (the
``{success_meaning}`` placeholder; also shown on the performance and explanation screens)."""


BUDGET_DEPENDS_ON = {
    "preferred_distance": "how far the start cell is from the preferred goal",
    "target_distance": "how far the start cell is from the goal to aim for",
}
"""What the budget depends on, in a participant's words (``{budget_depends_on}``)."""


AFTER_TASK_CHOICE = {
    True: "Either way, you may then choose to keep teaching or to finish.",
    False: "If it ends because of the robot's performance, you may then choose to keep "
    "teaching or to finish; after {max_sets} sets teaching is over.",
}
"""When the participant may keep teaching, by ``allow_continue_after_max``
(``{after_task_choice}``)."""


def screen_shows(display: dict[str, bool]) -> str:
    """What the demonstration screen tells about a start cell, in a participant's words
    (``{screen_shows}``)."""
    parts = [
        "the action budget for the cell you picked",
        "whether the preferred goal is within that budget",
    ]
    if display["show_target_hint"]:
        parts.append("which goal to aim for")
    if display["show_chance"]:
        parts.append("your chance of reaching the right goal in time if you drive well")
    return ", ".join(parts[:-1]) + " and " + parts[-1]


def percent_text(fraction: float) -> str:
    return f"{round(fraction * 100, 6):g}"


def reflow(text: str) -> str:
    """Join hard-wrapped lines: see the module docstring. Paragraphs stay separated by a
    blank line; lines starting with a space (list items) keep their own line."""
    paragraphs = re.split(r"\n[ \t]*\n", text.replace("\r\n", "\n").strip("\n"))
    out = []
    for paragraph in paragraphs:
        lines: list[str] = []
        for line in paragraph.split("\n"):
            line = line.rstrip()
            if lines and line and not line[0].isspace():
                lines[-1] = f"{lines[-1]} {line}" if lines[-1] else line
            else:
                lines.append(line)
        text_block = "\n".join(lines).strip("\n")
        if text_block.strip():
            out.append(text_block)
    return "\n\n".join(out)


class UnknownPlaceholder(ValueError):
    """A text names a ``{name}`` that is not a placeholder (`name`)."""

    def __init__(self, name: str):
        super().__init__(f"unknown placeholder {{{name}}}")
        self.name = name


PLACEHOLDER_HINT = "placeholders: " + ", ".join(
    f"{{{p}}}" for p in PLACEHOLDERS + VIEW_PLACEHOLDERS
)
"""Every placeholder, for a message about an unknown one."""


def fill(text: str, values: Mapping[str, object]) -> str:
    """`text` with every ``{name}`` replaced by ``values[name]``; the `VIEW_PLACEHOLDERS` are
    left for the app to fill. `UnknownPlaceholder` for any other name not in `values`."""

    def replace(m: re.Match) -> str:
        name = m.group(1)
        if name in VIEW_PLACEHOLDERS:
            return m.group(0)
        if name not in values:
            raise UnknownPlaceholder(name)
        return str(values[name])

    return PLACEHOLDER_PATTERN.sub(replace, text)
