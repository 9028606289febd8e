"""Checking a study file's TOML data: the allowed keys of every table (`SECTIONS`), and
typed, range-checked access to the merged data by dotted key (`Validator`).

Errors are `StudyError`s whose ``where`` names the file and the dotted TOML key
(``study.toml: demonstrations.per_set``); the ``hint`` lists the allowed values.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.learn.registry import LEARNER_SPECS
from lfdtui.safetext import plain, terminal_control
from lfdtui.study.templating import PLACEHOLDER_HINT, UnknownPlaceholder, fill, reflow

SECTIONS: dict[str, tuple[str, ...]] = {
    "study": (
        "name",
        "condition",
        "animation",
        "show_target_hint",
        "show_chance",
        "assignment",
        "block_size",
    ),
    "world": ("map", "slip", "discount"),
    "learner": ("name", "settings"),
    "demonstrations": ("per_set",),
    "protocol": (
        "explanations_shown",
        "action_predictions",
        "goal_predictions",
        "performance_threshold",
        "max_sets",
        "min_sets",
        "allow_continue_after_max",
        "performance",
        "prediction_cells",
    ),
    "budget": ("rule", "preferred_reach", "slack", "extra", "min_chance"),
    "practice": ("map", "policy"),
    "texts": (
        "explanatory_statement",
        "consent",
        "instructions",
        "demographics",
        "survey",
        "debrief",
        "feedback",
        "practice_notice",
        "to_task",
        "after_predictions",
    ),
    "completion": ("code", "redirect_url"),
    "platform": ("parameters",),
    "design": ("kind", "blocks", "order"),
}
"""Every allowed key, by TOML table."""


OWN_TABLES = ("conditions",)
"""Tables of a study file beyond `SECTIONS`, whose keys their builder checks: the
``[conditions.NAME]`` arms (`lfdtui.study.config`)."""

SURVEY_ITEM_KEYS = ("id", "text", "low", "high", "reverse", "label")


SURVEY_ITEM_REQUIRED = ("id", "text", "low", "high")


ITEM_ID_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


MAX_INTEGER = 2**53 - 1
"""The largest whole number a study may set: every value is logged as JSON, and larger
integers do not survive every JSON reader."""


class StudyError(LfdError):
    """A study file is not a valid study configuration."""


def unknown_key(
    keys: list[str], allowed: tuple[str, ...] | list[str], prefix: str, table: str, where: str
) -> StudyError:
    first = keys[0]
    close = difflib.get_close_matches(first, allowed, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    hint += f"allowed in {table}: {', '.join(allowed) if allowed else '(nothing)'}"
    message = "unknown key"
    if len(keys) > 1:
        message += " (also unknown: " + ", ".join(prefix + k for k in keys[1:]) + ")"
    return StudyError(message, where=f"{where}: {prefix}{first}", hint=hint)


def check_known_keys(data: dict, where: str) -> None:
    tables = (*SECTIONS, *OWN_TABLES)
    unknown = [k for k in data if k not in tables]
    if unknown:
        raise unknown_key(unknown, tables, "", "a study file (tables)", where)
    for section, keys in SECTIONS.items():
        if section not in data:
            continue
        table = data[section]
        if not isinstance(table, dict):
            raise StudyError(
                f"{section} must be a table [{section}], got {value_kind(table)}",
                where=f"{where}: {section}",
            )
        unknown = [k for k in table if k not in keys]
        if unknown:
            raise unknown_key(unknown, keys, f"{section}.", f"[{section}]", where)
    for list_key in ("demographics", "survey"):
        items = data.get("texts", {}).get(list_key)
        if not isinstance(items, list):
            continue  # the type check reports it
        for index, item in enumerate(items):
            if isinstance(item, dict):
                unknown = [k for k in item if k not in SURVEY_ITEM_KEYS]
                if unknown:
                    raise unknown_key(
                        unknown,
                        SURVEY_ITEM_KEYS,
                        f"texts.{list_key}[{index}].",
                        f"[[texts.{list_key}]]",
                        where,
                    )


def _int_text(value: int) -> str:
    """An integer for a message; one too long to print whole (Python refuses to turn more
    than 4300 digits into text) is summarised."""
    if abs(value) < 10**30:
        return str(value)
    return f"{'-' if value < 0 else ''}a {value.bit_length()}-bit integer"


def value_kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"true/false ({str(value).lower()})"
    if isinstance(value, int):
        return f"an integer ({_int_text(value)})"
    if isinstance(value, float):
        return f"a number ({value})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 40 else "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


class Validator:
    """Typed, range-checked access to the merged TOML data by dotted key."""

    def __init__(self, data: dict, where: str):
        self.data = data
        self.where = where

    def at(self, key: str) -> str:
        return f"{self.where}: {key}"

    def get(self, key: str) -> Any:
        node: Any = self.data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise StudyError(
                    "missing key",
                    where=self.at(key),
                    hint="the default study sets every key; add it back",
                )
            node = node[part]
        return node

    def fail(self, key: str, message: str, hint: str | None = None) -> StudyError:
        return StudyError(message, where=self.at(key), hint=hint)

    def string(self, key: str, allow_empty: bool = False) -> str:
        value = self.get(key)
        if not isinstance(value, str):
            raise self.fail(
                key,
                f"must be a string, got {value_kind(value)}",
                hint='write it in quotes, e.g. "..."',
            )
        if not allow_empty and not value.strip():
            raise self.fail(key, "must not be empty")
        return value

    def blocks(self, key: str) -> list[Any]:
        """A within design's blocks (`lfdtui.study.design.parse_design` checks each)."""
        value = self.get(key)
        if not isinstance(value, list):
            raise self.fail(key, "must be an array of tables {condition = ..., map = ...}")
        return value

    def choice(self, key: str, choices: tuple[str, ...]) -> str:
        value = self.get(key)
        allowed = "allowed: " + ", ".join(f'"{c}"' for c in choices)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {value_kind(value)}", hint=allowed)
        if value not in choices:
            raise self.fail(key, f"{value!r} is not one of the allowed values", hint=allowed)
        return value

    def integer(self, key: str, minimum: int | None = None, maximum: int | None = None) -> int:
        value = self.get(key)
        rule = range_text(key.rsplit(".", 1)[-1], minimum, maximum)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(
                key,
                f"must be a whole number, got {value_kind(value)}",
                hint=f"allowed: a whole number, {rule}" if rule else None,
            )
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.fail(key, f"{_int_text(value)} is out of range", hint=f"allowed: {rule}")
        if abs(value) > MAX_INTEGER:
            raise self.fail(
                key,
                f"{_int_text(value)} is out of range",
                hint=f"allowed: {rule + ', ' if rule else ''}at most {MAX_INTEGER}",
            )
        return value

    def number(
        self,
        key: str,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
        exclusive_maximum: bool = False,
        rule: str = "",
    ) -> float:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(
                key,
                f"must be a number, got {value_kind(value)}",
                hint=f"allowed: {rule}" if rule else None,
            )
        try:
            value = float(value)
        except OverflowError:  # an integer too large for a float
            raise self.fail(
                key,
                f"{_int_text(value)} is out of range",
                hint=f"allowed: {rule}" if rule else None,
            ) from None
        bad = not math.isfinite(value)
        if minimum is not None:
            bad |= value <= minimum if exclusive_minimum else value < minimum
        if maximum is not None:
            bad |= value >= maximum if exclusive_maximum else value > maximum
        if bad:
            raise self.fail(key, f"{value:g} is out of range", hint=f"allowed: {rule}")
        return value

    def boolean(self, key: str) -> bool:
        value = self.get(key)
        if not isinstance(value, bool):
            raise self.fail(key, f"must be true or false, got {value_kind(value)}")
        return value

    def learner_settings(self, learner: str) -> dict:
        key = "learner.settings"
        settings = self.get(key)
        if not isinstance(settings, dict):
            raise self.fail(key, f"must be a table [learner.settings], got {value_kind(settings)}")
        allowed = LEARNER_SPECS[learner].settings
        unknown = [k for k in settings if k not in allowed]
        if unknown:
            names = ", ".join(f"learner.settings.{k}" for k in unknown)
            hint = (
                f"learner {learner!r} takes: {', '.join(allowed)}"
                if allowed
                else f"learner {learner!r} takes no settings; remove [learner.settings] keys"
            )
            raise StudyError(
                f"unknown setting {names} for learner {learner!r}",
                where=self.at(f"learner.settings.{unknown[0]}"),
                hint=hint,
            )
        out: dict[str, Any] = {}
        for name, kind in allowed.items():
            if name not in settings:
                continue
            sub = f"{key}.{name}"
            if isinstance(kind, tuple):
                out[name] = self.choice(sub, kind)
            elif kind is bool:
                out[name] = self.boolean(sub)
            else:
                out[name] = (
                    self.integer(sub, minimum=1)
                    if kind is int
                    else self.number(sub, minimum=0.0, exclusive_minimum=True, rule="a number > 0")
                )
        return out

    def fill(self, key: str, text: str, values: dict) -> str:
        """A participant text with its placeholders filled; one holding a character the
        participant's terminal would act on (ESC, BEL, ...) is refused."""
        control = terminal_control(text)
        if control is not None:
            raise self.fail(
                key,
                f"contains the control character {plain(control)}",
                hint="remove it: a participant's terminal would act on it",
            )
        try:
            return fill(text, values)
        except UnknownPlaceholder as exc:
            raise self.fail(key, str(exc), hint=PLACEHOLDER_HINT) from None

    def text(self, key: str, values: dict, allow_empty: bool = False) -> str:
        return self.fill(key, reflow(self.string(key, allow_empty=allow_empty)), values)

    def pages(self, key: str, values: dict) -> tuple[str, ...]:
        pages = self.get(key)
        if not isinstance(pages, list) or not pages:
            raise self.fail(
                key,
                f"must be a non-empty array of strings (one per page), got {value_kind(pages)}",
                hint='e.g. instructions = ["""...""", "..."]',
            )
        out = []
        for index, page in enumerate(pages):
            sub = f"{key}[{index}]"
            if not isinstance(page, str) or not page.strip():
                raise self.fail(
                    sub, f"each page must be a non-empty string, got {value_kind(page)}"
                )
            out.append(self.fill(sub, reflow(page), values))
        return tuple(out)

    def items(self, key: str, values: dict) -> tuple[dict[str, Any], ...]:
        """The checked keys of each item of an array of survey items (`SURVEY_ITEM_KEYS`),
        ``reverse`` given (false unless set), texts filled."""
        items = self.get(key)
        if not isinstance(items, list):
            raise self.fail(key, f"must be an array of tables [[{key}]], got {value_kind(items)}")
        out, seen = [], set()
        for index, item in enumerate(items):
            sub = f"{key}[{index}]"
            if not isinstance(item, dict):
                raise self.fail(sub, f"must be a table [[{key}]], got {value_kind(item)}")
            missing = [k for k in SURVEY_ITEM_REQUIRED if k not in item]
            if missing:
                raise self.fail(
                    f"{sub}.{missing[0]}",
                    "missing key",
                    hint=f"each item needs {', '.join(SURVEY_ITEM_REQUIRED)}",
                )
            fields: dict[str, Any] = {}
            for name in ("id", "text", "low", "high", "label"):
                if name not in item:
                    continue
                value = item[name]
                if not isinstance(value, str) or (name != "label" and not value.strip()):
                    raise self.fail(
                        f"{sub}.{name}", f"must be a non-empty string, got {value_kind(value)}"
                    )
                fields[name] = value if name == "id" else self.fill(f"{sub}.{name}", value, values)
            if not ITEM_ID_PATTERN.fullmatch(fields["id"]):
                raise self.fail(
                    f"{sub}.id",
                    f"item id {fields['id']!r} is not a simple name",
                    hint="use a letter then letters, digits or '_', e.g. q1",
                )
            if fields["id"] in seen:
                raise self.fail(
                    f"{sub}.id",
                    f"duplicate item id {fields['id']!r}",
                    hint="every item in the list needs its own id",
                )
            seen.add(fields["id"])
            reverse = item.get("reverse", False)
            if not isinstance(reverse, bool):
                raise self.fail(
                    f"{sub}.reverse", f"must be true or false, got {value_kind(reverse)}"
                )
            out.append({**fields, "reverse": reverse})
        return tuple(out)


def range_text(name: str, minimum, maximum) -> str:
    if minimum is not None and maximum is not None:
        return f"{minimum} <= {name} <= {maximum}"
    if minimum is not None:
        return f"{name} >= {minimum}"
    if maximum is not None:
        return f"{name} <= {maximum}"
    return ""
