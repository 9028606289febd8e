"""Checking a session log: every line against the shipped JSON Schema, ``seq`` 1, 2, 3, ...
in order, ``t_mono`` never going back, the file named as its header says; notes for what
does not make it invalid (incomplete, a half-written tail, a folder others can write).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lfdtui.errors import LfdError
from lfdtui.store.folder_trust import trust_notes
from lfdtui.store.log import SESSION_NAME_SHAPE, log_file_name
from lfdtui.store.log_reader import SessionLog, read_log


@lru_cache(maxsize=1)
def log_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a log line (``$defs``: header, event)."""
    text = (resources.files("lfdtui.study") / "log_schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def _part_schema(part: str) -> dict:
    schema = dict(log_schema())
    if part != "line":
        schema = {
            **{k: v for k, v in schema.items() if k not in ("if", "then", "else")},
            "$ref": f"#/$defs/{part}",
        }
    return schema


@lru_cache(maxsize=2)
def _validator(part: str):
    """jsonschema's validator of `part`: slow, but its messages name the field at fault."""
    import jsonschema

    schema = _part_schema(part)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@lru_cache(maxsize=2)
def _fast_validator(part: str):
    """jsonschema-rs's validator of `part`, compiled once: about 100x faster per line."""
    import jsonschema_rs

    return jsonschema_rs.Draft202012Validator(_part_schema(part))


def schema_problems(record: dict, part: str) -> list[str]:
    """The schema problems of one line; valid lines (nearly all) pass the fast validator, only
    the others are explained by jsonschema (a value the fast one cannot take goes there too)."""
    try:
        if _fast_validator(part).is_valid(record):
            return []
    except Exception:  # noqa: BLE001 - e.g. nesting too deep for it: jsonschema decides
        pass
    out = []
    for error in sorted(_validator(part).iter_errors(record), key=lambda e: list(e.path)):
        location = "/".join(str(p) for p in error.absolute_path)
        out.append(f"{location or '(line)'}: {error.message}")
    return out


@dataclass
class LogCheck:
    """The outcome of `check_log`: the parsed log, every problem found (empty = fine), and
    notes that do not make the log invalid (incomplete: resumable; a half-written tail)."""

    log: SessionLog
    problems: list[str]
    notes: list[str]

    @property
    def ok(self) -> bool:
        return not self.problems


LogCheckFn = Callable[[SessionLog], Iterable[str]]


def check_log(path: str | Path, extra_checks: Iterable[LogCheckFn] = ()) -> LogCheck:
    """Check a session log: every line against the schema, seq 1, 2, 3, ... in order,
    t_mono non-decreasing; note a half-written tail and a missing final ``end`` event.

    `extra_checks` are functions ``fn(log) -> list[str]`` whose problems are appended
    (e.g. protocol-order checks). Unparseable logs raise LogError (from `read_log`).
    """
    log = read_log(path)
    problems = [f"line 1 (header): {p}" for p in schema_problems(log.header, "header")]
    problems.extend(_name_problems(log))
    expected = 1
    previous_t: float | None = None
    for index, event in enumerate(log.events):
        line = log.line_of(index)
        problems.extend(f"line {line}: {p}" for p in schema_problems(event, "event"))
        seq = event.get("seq")
        if isinstance(seq, int) and not isinstance(seq, bool):
            if seq != expected:
                what = "gap" if seq > expected else "repeated or out of order"
                problems.append(f"line {line}: seq {seq} where {expected} was expected ({what})")
            expected = seq + 1
        else:
            expected += 1
        t = event.get("t_mono")
        if isinstance(t, (int, float)) and not isinstance(t, bool):
            if previous_t is not None and t < previous_t:
                problems.append(
                    f"line {line}: t_mono {t} is before the previous event's "
                    f"{previous_t} (the clock went backwards)"
                )
            previous_t = t
    notes = trust_notes(log.path) + _name_notes(log)
    if log.truncated_tail is not None:
        notes.append(
            f"line {len(log.events) + 2}: half-written last line ignored "
            f"({len(log.truncated_tail_bytes)} bytes)"
        )
    if not log.complete:
        notes.append("incomplete (no end event)")
    for fn in extra_checks:
        try:
            problems.extend(fn(log))
        except Exception as exc:  # noqa: BLE001 - a hostile line must not become a traceback
            problems.append(
                f"line ?: the {getattr(fn, '__name__', 'extra')} check could not "
                f"run on this log ({type(exc).__name__}: {exc}): some line is "
                f"malformed in a way the check does not expect"
            )
    return LogCheck(log, problems, notes)


def _misnamed(log: SessionLog) -> str | None:
    """Why the file name is not the one its header gives (`session_file_name`), or None."""
    header = log.header
    try:
        expected = log_file_name(header)
    except (LfdError, KeyError, TypeError, ValueError, AttributeError):
        return None  # the header's own problems are reported by the schema check
    if log.path.name == expected:
        return None
    return f"the file name {log.path.name!r} is not the one its header gives ({expected!r})"


def _name_problems(log: SessionLog) -> list[str]:
    """A file named like another session than its header's (a renamed or copied log, which
    would be read as that session, and the real one as its duplicate) is a problem."""
    why = _misnamed(log)
    if why and SESSION_NAME_SHAPE.fullmatch(log.path.name):
        return [f"{why}: a renamed or copied log"]
    return []


def _name_notes(log: SessionLog) -> list[str]:
    """A file given a name of another shape (``pilot-3.jsonl``) is only noted."""
    why = _misnamed(log)
    if why and not SESSION_NAME_SHAPE.fullmatch(log.path.name):
        return [why]
    return []
