"""Participant texts written for a lab, found in a study that strangers take at home.

A study served by link (`lfdtui serve`, `lfdtui join` over SSH, a recruitment platform) is
read by someone with no researcher beside them: "just tell the researcher" or "done entirely
on this computer" would mislead them. `in_room_wording` finds such phrases; `study check`,
`serve` and `join` warn about them. The packaged ``online`` study is worded for remote use.

A text may also still hold a part the default study left for the researcher to fill in
(``[name, email]``): `unfilled_parts` finds them.
"""

from __future__ import annotations

import re

from lfdtui.study.config import StudyConfig

IN_ROOM = re.compile(
    r"\b(?:(?:tell|ask|call|inform|let)\s+the\s+(?:researcher|experimenter)(?:\s+know)?"
    r"(?:\s+now)?|(?:researcher|experimenter)\s+(?:here|in\s+the\s+room|beside\s+you)"
    r"|in\s+the\s+room|on\s+this\s+computer)\b",
    re.IGNORECASE,
)
"""Phrases that assume a researcher in the room, or the lab's computer."""


def participant_texts(config: StudyConfig) -> list[tuple[str, str]]:
    """(text key, text) of every participant-facing text of the study, questionnaire items
    included (their question and end labels)."""
    texts = config.texts
    named = [
        (f"texts.{key}", getattr(texts, key))
        for key in (
            "explanatory_statement",
            "consent",
            "debrief",
            "feedback",
            "practice_notice",
            "to_task",
            "after_predictions",
        )
    ]
    named += [(f"texts.instructions[{i}]", page) for i, page in enumerate(texts.instructions)]
    for table in ("demographics", "survey"):
        for i, item in enumerate(getattr(texts, table)):
            named += [
                (f"texts.{table}[{i}]", str(value))
                for value in vars(item).values()
                if isinstance(value, str)
            ]
    return named


def in_room_wording(config: StudyConfig) -> list[tuple[str, str]]:
    """(text key, phrase) for every phrase of a participant text that assumes a researcher in
    the room, in text order."""
    return [
        (key, " ".join(match.group(0).split()))
        for key, text in participant_texts(config)
        for match in IN_ROOM.finditer(text)
    ]


def served_by_link(config: StudyConfig) -> bool:
    """Whether the study itself says it is taken at home: it has a recruitment platform's
    URL parameters or a completion redirect."""
    return bool(config.platform_parameters or config.completion_url)


def in_room_warnings(config: StudyConfig, where: str) -> list[str]:
    """One ``warning:`` line per lab phrase, naming `where` (the study file) and the key."""
    return [
        f"warning: {where}: {key}: {phrase!r} is written for a lab (a researcher in the "
        f"room, the lab's computer); a study served by link is read at home (see the "
        f"packaged online study: lfdtui study show online --toml)"
        for key, phrase in in_room_wording(config)
    ]


TEMPLATE_PART = re.compile(r"\[[^\[\]\n]{1,80}\]")
"""A part of a text left for the researcher to fill in, as the default study writes them:
``[name, email]``, ``[committee and project number]``."""


def unfilled_parts(config: StudyConfig) -> list[tuple[str, str]]:
    """(text key, bracketed part) for every template part still in a participant text."""
    texts = config.texts
    named = [
        ("texts.explanatory_statement", texts.explanatory_statement),
        ("texts.consent", texts.consent),
        ("texts.debrief", texts.debrief),
    ]
    named += [(f"texts.instructions[{i}]", page) for i, page in enumerate(texts.instructions)]
    return [(key, part) for key, text in named for part in TEMPLATE_PART.findall(text)]
