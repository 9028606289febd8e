"""Every check of a session log short of replaying it: `verify_log`.

`lfdtui log check`, `replay --verify`, `resume` and `analyze` all run this: the schema,
sequence and clock (`check_log`), the protocol order (`check_protocol`), the hash chain and
the ledger's copy of its head (schema 2), the header's values through the study validation,
and each event's values against their allowed ranges (`EVENT_RULES`, one table).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from lfdtui.errors import LfdError
from lfdtui.explain.registry import EXPLAINER_NAMES
from lfdtui.study.chain import chain_of_header, chain_problems
from lfdtui.study.engine import CERTAINTY, GOAL_ANSWERS, check_protocol
from lfdtui.study.fields import is_int, is_number
from lfdtui.study.ids import check_participant_id
from lfdtui.study.log import LogCheck, SessionLog, check_log, sha256_text
from lfdtui.study.vocab import CONDITIONS
from lfdtui.world import ACTIONS

SCHEMA_1_NOTE = "schema 1: no tamper evidence (written before logs had a hash chain)"


def _rating(value: Any) -> bool:
    return is_int(value) and value in CERTAINTY


def _ratings(value: Any) -> bool:
    return isinstance(value, dict) and all(_rating(v) for v in value.values())


Rule = tuple[str, Callable[[Any], bool], str]
EVENT_RULES: dict[str, list[Rule]] = {
    "consent": [("agree", lambda v: isinstance(v, bool), "true or false")],
    "demographics": [("answers", _ratings, "an integer rating 1-7 per item")],
    "survey": [("answers", _ratings, "an integer rating 1-7 per item"),
               ("feedback", lambda v: isinstance(v, str), "text")],
    "move": [("action", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
             ("actual", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
             ("u", lambda v: isinstance(v, float) and 0.0 <= v < 1.0, "a number in [0, 1)")],
    "predict_action": [("certainty", _rating, "an integer 1-7"),
                       ("action", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
                       ("correct", lambda v: isinstance(v, bool), "true or false")],
    "predict_goal": [("certainty", _rating, "an integer 1-7"),
                     ("goal", lambda v: v in GOAL_ANSWERS, "one of " + ", ".join(GOAL_ANSWERS)),
                     ("correct", lambda v: isinstance(v, bool), "true or false")],
    "after_task": [("choice", lambda v: v in ("continue", "finish"), "continue or finish")],
    "learned": [("performance", lambda v: is_number(v) and 0 <= v <= 1, "a fraction 0-1"),
                ("set", lambda v: is_int(v) and v >= 1, "a positive integer"),
                ("iterations", lambda v: is_int(v) and v >= 0, "a non-negative integer"),
                ("converged", lambda v: v is None or isinstance(v, bool), "true, false or null"),
                ("gradient_norm", lambda v: v is None or (is_number(v) and v >= 0),
                 "a non-negative number or null"),
                ("objective", lambda v: v is None or is_number(v), "a number or null")],
}
"""Per event type: (field, allowed, what is allowed). A new field gets one row here."""

REQUIRED_FIELDS: dict[str, tuple[str, ...]] = {"learned": ("set", "performance")}
"""Fields every event of the type must have (what `log check` and the analysis read)."""

DERIVED_RULES: dict[str, Callable[[dict], bool]] = {
    "predict_action": lambda e: e.get("correct") == (e.get("action") == e.get("correct_answer")),
    "predict_goal": lambda e: e.get("correct") == (e.get("goal") == e.get("correct_answer")),
}
"""Fields derived from others in the same record (replay re-derives the rest, e.g. a move's
outcome from the seed)."""


def value_problems(log: SessionLog) -> list[str]:
    """Every event value outside its allowed range (`EVENT_RULES`, `DERIVED_RULES`)."""
    problems = []
    for index, event in enumerate(log.events):
        kind = event.get("type")
        problems += [f"line {log.line_of(index)}: {kind}.{key} is missing"
                     for key in REQUIRED_FIELDS.get(kind, ()) if key not in event]
        for key, allowed, what in EVENT_RULES.get(kind, ()):
            if key in event and not allowed(event[key]):
                problems.append(f"line {log.line_of(index)}: {kind}.{key} is "
                                f"{_short(event[key])}; allowed: {what}")
        derived = DERIVED_RULES.get(kind)
        if derived is not None and not derived(event):
            problems.append(f"line {log.line_of(index)}: {kind}.correct does not follow "
                            "from the answer and correct_answer")
    return problems


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


HEADER_RULES: list[Rule] = [
    ("condition", lambda v: v in CONDITIONS, " or ".join(CONDITIONS)),
    ("seed", lambda v: is_int(v) and v >= 0, "a non-negative integer"),
    ("explainer", lambda v: v is None or v in EXPLAINER_NAMES,
     "absent (adaptive) or " + " or ".join(EXPLAINER_NAMES)),
]
"""Header fields checked on their own (the study is checked by `study_problems`)."""


def header_problems(header: dict) -> list[str]:
    """Problems of the header's values, each naming its field (``line 1 (header): ...``)."""
    problems = []
    for key, allowed, what in HEADER_RULES:
        if not allowed(header.get(key)):
            problems.append(f"line 1 (header): {key} is {_short(header.get(key))}; allowed: {what}")
    try:
        check_participant_id(header.get("participant"))
    except LfdError as exc:
        problems.append(f"line 1 (header): participant: {exc.message}")
    for text_key, hash_key in (("map_text", "map_sha256"),):
        text = header.get(text_key)
        if not isinstance(text, str) or sha256_text(text) != header.get(hash_key):
            problems.append(f"line 1 (header): {hash_key} does not match {text_key}")
    problems += [f"line 1 (header): {p}" for p in study_problems(header)]
    return problems


def study_problems(header: dict) -> list[str]:
    """The logged study's text against its SHA-256, and its values through the study
    validation (`lfdtui.study.config`), naming the study key at fault."""
    from lfdtui.study.config import validate_logged_study

    study = header.get("study")
    if not isinstance(study, dict):
        return ["study: not a study configuration"]
    text = study.get("text")
    if isinstance(text, str):
        digest = sha256_text(text)
        if digest != header.get("study_sha256") or digest != study.get("sha256"):
            return ["study_sha256 does not match the logged study text"]
    try:
        validate_logged_study(study)
    except LfdError as exc:
        return [f"study: {exc}"]
    return []


def chain_and_ledger(log: SessionLog, check: LogCheck) -> None:
    """Add the hash chain's problems (schema 2) and the ledger head's to `check`."""
    if log.header.get("schema", 1) < 2:
        check.notes.append(SCHEMA_1_NOTE)
        return
    chain, why = chain_of_header(log.header)
    if chain is None:
        check.problems.append(f"line 1 (header): {why}")
        return
    check.problems.extend(chain_problems(chain, log.raw_lines, log.events))
    if log.missing_final_newline:  # every line is written whole, newline included
        check.problems.append(f"line {len(log.raw_lines)}: has no newline at its end: the "
                              "file was cut after its last byte")
    check.problems.extend(_ledger_problems(log, chain, check.notes))


def _ledger_problems(log: SessionLog, chain, notes: list[str]) -> list[str]:
    from lfdtui.study.ledger import Ledger

    try:
        head = Ledger(log.path.parent).head_of(log.path.name)
    except LfdError as exc:
        return [f"the ledger beside the log cannot be read: {exc}"]
    if head is None:
        notes.append("no ledger record of this log's last line here: a cut tail cannot be "
                     "told from an interruption")
        return []
    lines, kept = head.get("lines"), head["last_hash"]
    have = len(log.raw_lines)
    if not isinstance(lines, int) or lines < 1:
        return ["the ledger's record of this log is malformed"]
    if have < lines:
        return [f"the log has {have} lines but the ledger confirms {lines}: its tail was cut"]
    if chain.digest(log.raw_lines[lines - 1]) != kept:
        return [f"line {lines}: differs from the digest the ledger kept for it"]
    if have > lines + 1:
        return [f"lines {lines + 2}-{have}: not confirmed by the ledger (appended later?)"]
    if have == lines + 1:
        notes.append(f"line {have}: written just before an interruption, before the ledger "
                     "confirmed it")
    return []


def verify_log(path: str | Path) -> LogCheck:
    """All checks of one log short of replay (LogError if it cannot be parsed)."""
    check = check_log(path, extra_checks=[check_protocol, value_problems])
    log = check.log
    check.problems[:0] = [p for p in header_problems(log.header) if p not in check.problems]
    chain_and_ledger(log, check)
    return check


def require_valid_header(path: str | Path, header: dict) -> None:
    """Raise LfdError naming the first bad header field (before an engine is rebuilt)."""
    from lfdtui.study.config import StudyConfig

    problems = header_problems(header)
    if not problems:
        try:
            StudyConfig.from_dict(header.get("study") or {})
        except LfdError as exc:
            problems = [f"study: {exc.message}"]
    if problems:
        raise LfdError(problems[0].removeprefix("line 1 (header): "), where=f"{path}:1",
                       hint=f"see every problem with: lfdtui log check {path}")
