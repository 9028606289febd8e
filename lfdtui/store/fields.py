"""Checks of values read back from JSON files lfdtui wrote (ledger, links, session logs): the
tests of one value, and one record's keys against a table of them. A hand-edited file may hold
anything; what fails is named, never used."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from lfdtui.study.vocab import NAME_PATTERN

Field = tuple[Callable[[Any], bool], str]
"""A value's test and what it asks for (``(is_count, "a line count")``)."""


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_count(value: Any) -> bool:
    return is_int(value) and value >= 0


def is_number(value: Any) -> bool:
    """A finite JSON number (not a bool; any int, however large)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, int) or math.isfinite(value)


def is_text(value: Any) -> bool:
    return isinstance(value, str)


def is_text_or_null(value: Any) -> bool:
    return value is None or isinstance(value, str)


def is_participant_id(value: Any) -> bool:
    """The participant id rule (`lfdtui.study.ids`): 1-64 of A-Za-z0-9_-, no leading '-'."""
    return isinstance(value, str) and NAME_PATTERN.fullmatch(value) is not None


PARTICIPANT_ID: Field = (
    is_participant_id,
    "a participant id (1-64 ASCII letters, digits, '-' or '_', not starting with '-')",
)


def field_problem(
    record: dict, required: Mapping[str, Field], optional: Mapping[str, Field] = {}
) -> str | None:
    """The first key of `record` that fails its table, or None: every `required` key present
    and passing, every `optional` one absent, null or passing (``'lines' is '3', not a line
    count``, ``'completed_utc' is missing``)."""
    for key, (valid, wanted) in required.items():
        if key not in record:
            return f"{key!r} is missing"
        if not valid(record[key]):
            return f"{key!r} is {record[key]!r}, not {wanted}"
    for key, (valid, wanted) in optional.items():
        if record.get(key) is not None and not valid(record[key]):
            return f"{key!r} is {record[key]!r}, not {wanted}"
    return None
