"""Participant identifiers: safe to use in file names and logs."""

from __future__ import annotations

import re

from lfdtui.errors import LfdError
from lfdtui.study.vocab import MAX_NAME_LENGTH, NAME_CHARACTERS, NAME_PATTERN

ID_RULE = (
    f"use 1-{MAX_NAME_LENGTH} ASCII letters, digits, '-' or '_', "
    "not starting with '-' (for example P01 or pilot_3)"
)


def check_participant_id(pid: object) -> str:
    """Return `pid` unchanged if it is a valid participant id, else raise LfdError.

    Valid: 1-64 characters from ``A-Z a-z 0-9 - _``, not starting with ``-``. This keeps ids
    usable as file-name parts (no ``/``, ``..``, hidden files or option-like names).
    """
    if not isinstance(pid, str):
        raise LfdError(f"participant id must be text, got {type(pid).__name__}", hint=ID_RULE)
    if NAME_PATTERN.fullmatch(pid):
        return pid
    if not pid:
        problem = "the participant id is empty"
    elif len(pid) > MAX_NAME_LENGTH:
        problem = f"participant id is {len(pid)} characters long (at most {MAX_NAME_LENGTH})"
    elif pid.startswith("-"):
        problem = f"participant id {pid!r} starts with '-'"
    else:
        bad = next(ch for ch in pid if not re.fullmatch(f"[{NAME_CHARACTERS}]", ch))
        problem = f"participant id {pid!r} contains {bad!r}"
    raise LfdError(problem, hint=ID_RULE)
