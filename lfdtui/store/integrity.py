"""Every check of a session log short of replaying it: `verify_log`.

`lfdtui log check`, `replay --verify`, `resume` and `analyze` all run this: the schema,
sequence and clock (`check_log`), the protocol order (`check_protocol`), the hash chain and
the ledger's record of the log (schema 2 and later: it must exist, keep the log's head and,
under a key, be authenticated), a log without a chain only where it can be old
(`unchained_problems`), the header's values through the study validation, and each event's
values against their allowed ranges (`EVENT_RULES`, one table). `folder_inventory` compares a
folder's logs with its ledger (logs named but gone, logs not named).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.explain.registry import EXPLAINER_NAMES
from lfdtui.store.chain import KEY_ENV, chain_of_header, chain_problems, log_key
from lfdtui.store.fields import is_int, is_number
from lfdtui.store.log import sha256_text
from lfdtui.store.log_check import LogCheck, check_log
from lfdtui.store.log_reader import SessionLog
from lfdtui.study.design import block_problems
from lfdtui.study.engine import CERTAINTY, GOAL_ANSWERS, check_protocol
from lfdtui.study.ids import check_participant_id
from lfdtui.study.schema import is_chained
from lfdtui.study.vocab import CONDITIONS, SCALE_TEXT, AfterTaskChoice, condition_label
from lfdtui.world import ACTIONS

SCHEMA_1_NOTE = "schema 1: no tamper evidence (written before logs had a hash chain)"


def _rating(value: Any) -> bool:
    return is_int(value) and value in CERTAINTY


def _ratings(value: Any) -> bool:
    return isinstance(value, dict) and all(_rating(v) for v in value.values())


Rule = tuple[str, Callable[[Any], bool], str]
EVENT_RULES: dict[str, list[Rule]] = {
    "consent": [("agree", lambda v: isinstance(v, bool), "true or false")],
    "demographics": [("answers", _ratings, f"an integer rating {SCALE_TEXT} per item")],
    "survey": [
        ("answers", _ratings, f"an integer rating {SCALE_TEXT} per item"),
        ("feedback", lambda v: isinstance(v, str), "text"),
    ],
    "move": [
        ("action", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
        ("actual", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
        ("u", lambda v: isinstance(v, float) and 0.0 <= v < 1.0, "a number in [0, 1)"),
    ],
    "predict_action": [
        ("certainty", _rating, f"an integer {SCALE_TEXT}"),
        ("action", lambda v: v in ACTIONS, "one of " + ", ".join(ACTIONS)),
        ("correct", lambda v: isinstance(v, bool), "true or false"),
    ],
    "predict_goal": [
        ("certainty", _rating, f"an integer {SCALE_TEXT}"),
        ("goal", lambda v: v in GOAL_ANSWERS, "one of " + ", ".join(GOAL_ANSWERS)),
        ("correct", lambda v: isinstance(v, bool), "true or false"),
    ],
    "after_task": [("choice", lambda v: v in tuple(AfterTaskChoice), " or ".join(AfterTaskChoice))],
    "learned": [
        ("performance", lambda v: is_number(v) and 0 <= v <= 1, "a fraction 0-1"),
        ("set", lambda v: is_int(v) and v >= 1, "a positive integer"),
        ("iterations", lambda v: is_int(v) and v >= 0, "a non-negative integer"),
        ("converged", lambda v: v is None or isinstance(v, bool), "true, false or null"),
        (
            "gradient_norm",
            lambda v: v is None or (is_number(v) and v >= 0),
            "a non-negative number or null",
        ),
        ("objective", lambda v: v is None or is_number(v), "a number or null"),
    ],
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
        kind = str(event.get("type"))  # (written as read: "None" when there is none)
        problems += [
            f"line {log.line_of(index)}: {kind}.{key} is missing"
            for key in REQUIRED_FIELDS.get(kind, ())
            if key not in event
        ]
        for key, allowed, what in EVENT_RULES.get(kind, ()):
            if key in event and not allowed(event[key]):
                problems.append(
                    f"line {log.line_of(index)}: {kind}.{key} is "
                    f"{_short(event[key])}; allowed: {what}"
                )
        derived = DERIVED_RULES.get(kind)
        if derived is not None and not derived(event):
            problems.append(
                f"line {log.line_of(index)}: {kind}.correct does not follow "
                "from the answer and correct_answer"
            )
    return problems


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def header_conditions(header: dict) -> tuple[str, ...]:
    """The condition names of a logged study (("ef", "nf") for a study record without
    ``conditions``, as every log written before a study defined its own)."""
    study = header.get("study")
    logged = study.get("conditions") if isinstance(study, dict) else None
    if not isinstance(logged, list):
        return CONDITIONS
    return tuple(str(c.get("name")) for c in logged if isinstance(c, dict))


HEADER_RULES: list[Rule] = [
    ("seed", lambda v: is_int(v) and v >= 0, "a non-negative integer"),
    (
        "explainer",
        lambda v: v is None or v in EXPLAINER_NAMES,
        "absent (adaptive) or " + " or ".join(EXPLAINER_NAMES),
    ),
]
"""Header fields checked on their own (the study is checked by `study_problems`)."""


def header_problems(header: dict) -> list[str]:
    """Problems of the header's values, each naming its field (``line 1 (header): ...``)."""
    problems = []
    conditions = header_conditions(header)
    if header.get("condition") not in conditions:
        problems.append(
            f"line 1 (header): condition is {_short(header.get('condition'))}; "
            f"allowed: {' or '.join(map(str, conditions))} (the study's conditions)"
        )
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
    problems += [f"line 1 (header): {p}" for p in block_problems(header)]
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


ALLOW_OLD_FLAG = "--allow-unkeyed-old-logs"
"""The option of `log check`, `replay --verify` and `analyze` that accepts, under a key, logs
and ledger records written before the key could cover them (`verify_log`'s `allow_old`)."""


@dataclass
class LedgerView:
    """What the ledger beside a log says about it: its records (None: there is no ledger),
    why it cannot be read (`error`), and whether it is keyed (`keyed`, a key id)."""

    records: list[dict] | None
    error: str | None = None
    keyed: str | None = None

    @classmethod
    def of(cls, folder: Path) -> LedgerView:
        from lfdtui.store.ledger import Ledger

        ledger = Ledger(folder)
        try:
            records = ledger.records()
        except LfdError as exc:
            return cls([], error=exc.message)
        exists = os.path.lexists(ledger.path)
        return cls(records if exists else None, keyed=ledger.keyed)

    def record_of(self, log_name: str) -> tuple[int, dict] | None:
        """The latest record naming `log_name`, with its index."""
        records = self.records or []
        for index in range(len(records) - 1, -1, -1):
            if records[index].get("log") == log_name:
                return index, records[index]
        return None

    def first_chained(self) -> int | None:
        """The index of the first record an lfdtui with hash chains wrote (it keeps a chain
        head, names a rule, or is authenticated), or None."""
        for index, record in enumerate(self.records or ()):
            if (
                "last_hash" in record
                or "rule" in record
                or (self.keyed is not None and not record.get("before_key"))
            ):
                return index
        return None


def chain_and_ledger(log: SessionLog, check: LogCheck, allow_old: bool = False) -> None:
    """Add the hash chain's problems and the ledger's (its record of this log, the head it
    keeps, its authentication under the key) to `check`; a log without a chain (schema 1)
    only where it can be old (`unchained_problems`)."""
    from lfdtui.store.ledger import LEDGER_NAME

    view = LedgerView.of(log.path.parent)
    if view.error is not None:
        check.problems.append(
            f"the ledger beside the log ({LEDGER_NAME}) cannot be read: {view.error}"
        )
    if not is_chained(log.header):
        check.problems.extend(unchained_problems(log, view, check.notes, allow_old))
        return
    chain, why = chain_of_header(log.header)
    if chain is None:
        check.problems.append(f"line 1 (header): {why}")
        return
    check.problems.extend(chain_problems(chain, log.raw_lines, log.events))
    if log.missing_final_newline:  # every line is written whole, newline included
        check.problems.append(
            f"line {len(log.raw_lines)}: has no newline at its end: the "
            "file was cut after its last byte"
        )
    if view.error is None:
        check.problems.extend(_ledger_problems(log, chain, view, check.notes, allow_old))


def unchained_problems(
    log: SessionLog, view: LedgerView, notes: list[str], allow_old: bool
) -> list[str]:
    """Why a log without a hash chain (schema 1) cannot be taken as old here: its ledger
    record is one an lfdtui with chains wrote, or comes after one, or it has none where such
    records exist; and under a key, any unchained log unless `allow_old`."""
    found, first = view.record_of(log.path.name), view.first_chained()
    if first is not None and (found is None or found[0] >= first):
        where = (
            "the ledger holds a chain head for this file"
            if found and "last_hash" in found[1]
            else "the ledger here was written by an lfdtui that writes hash-chained logs, "
            + ("after" if found else "and does not name this log")
        )
        return [
            f"line 1 (header): schema 1 (no hash chain), but {where}: a newer log "
            "rewritten as an old one is refused"
        ]
    if key_is_set() and not allow_old:
        return [
            f"line 1 (header): schema 1 has no hash chain, so ${KEY_ENV} cannot vouch for "
            f"this log (anyone could have written it); if it predates the key, check it "
            f"with {ALLOW_OLD_FLAG}"
        ]
    notes.append(SCHEMA_1_NOTE + (f" (accepted by {ALLOW_OLD_FLAG})" if key_is_set() else ""))
    return []


def key_is_set() -> bool:
    """Whether ``$LFDTUI_LOG_KEY`` is set (a too-short one counts: it is refused elsewhere)."""
    try:
        return log_key() is not None
    except ValueError:
        return True


def _ledger_problems(
    log: SessionLog, chain, view: LedgerView, notes: list[str], allow_old: bool
) -> list[str]:
    if view.records is None:
        return [
            "no ledger (assignments.json) beside this log: a cut tail, a rolled-back "
            "head or a deleted log cannot be detected"
        ]
    found = view.record_of(log.path.name)
    if found is None:
        return [
            "the ledger beside the log has no record of it: a cut tail cannot be detected "
            "(a log planted or renamed, or its record removed?)"
        ]
    record = found[1]
    problems = _authentication_problems(log, chain, view, record, allow_old)
    have = len(log.raw_lines)
    if not isinstance(record.get("last_hash"), str):
        if have > 2:  # the header and the first record are written before the ledger knows
            problems.append(f"the ledger keeps no chain head for this log, which has {have} lines")
        else:
            notes.append(
                "the ledger has not confirmed a line of this log yet (interrupted as it started)"
            )
        return problems
    lines, kept = record.get("lines"), record["last_hash"]
    if not isinstance(lines, int) or lines < 1:
        return problems + ["the ledger's record of this log is malformed"]
    if have < lines:
        return problems + [
            f"the log has {have} lines but the ledger confirms {lines}: its tail was cut"
        ]
    if chain.digest(log.raw_lines[lines - 1]) != kept:
        return problems + [f"line {lines}: differs from the digest the ledger kept for it"]
    if have > lines + 1:
        return problems + [
            f"lines {lines + 2}-{have}: not confirmed by the ledger (appended later?)"
        ]
    if have == lines + 1:
        notes.append(
            f"line {have}: written just before an interruption, before the ledger confirmed it"
        )
    return problems


def _authentication_problems(
    log: SessionLog, chain, view: LedgerView, record: dict, allow_old: bool
) -> list[str]:
    """Under a key, a keyed log's ledger record must be authenticated (`Ledger`'s ``auth``):
    always when its header names its assignment rule (an lfdtui that keys the ledger wrote
    it), else unless `allow_old`."""
    if chain.key is None or not record.get("before_key"):
        return []
    why = (
        "the ledger's record of this log is not authenticated under the key (the ledger "
        "was written without it, or replaced)"
    )
    if "assignment" in log.header:
        return [why + ": this log's lfdtui keys its ledger, so the record was rewritten"]
    if allow_old:
        return []
    return [why + f"; if the record predates keyed ledgers, check it with {ALLOW_OLD_FLAG}"]


def verify_log(path: str | Path, allow_old: bool = False) -> LogCheck:
    """All checks of one log short of replay (LogError if it cannot be parsed). `allow_old`
    accepts, under a key, logs and ledger records older than keyed chains and ledgers."""
    check = check_log(path, extra_checks=[check_protocol, value_problems])
    log = check.log
    check.problems[:0] = [p for p in header_problems(log.header) if p not in check.problems]
    chain_and_ledger(log, check, allow_old)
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
        raise LfdError(
            problems[0].removeprefix("line 1 (header): "),
            where=f"{path}:1",
            hint=f"see every problem with: lfdtui log check {path}",
        )


@dataclass
class Inventory:
    """A sessions folder's logs against its ledger: records whose log is gone (`missing`: it
    was written, since the ledger kept its head or its completion), log names the ledger does
    not name (`unnamed`), and assignments whose session never wrote a line (`never_started`)."""

    missing: list[dict]
    unnamed: list[str]
    never_started: int


def folder_inventory(folder: Path, log_names: list[str]) -> Inventory | None:
    """The `Inventory` of `folder` given the log file names found there; None when it has
    no readable ledger or one that names no logs (older ledgers): nothing to compare."""
    view = LedgerView.of(Path(folder))
    named = {r["log"]: r for r in view.records or () if r.get("log")}
    if view.error is not None or not named:
        return None
    missing, never_started = [], 0
    for name, record in named.items():
        if os.path.lexists(Path(folder) / name):
            continue
        if isinstance(record.get("last_hash"), str) or record.get("completed_utc") is not None:
            missing.append(record)
        else:
            never_started += 1
    return Inventory(missing, sorted(n for n in log_names if n not in named), never_started)


def missing_log_problem(record: dict) -> str:
    """One line naming a ledger record whose log is gone."""
    state = (
        "completed " + record["completed_utc"]
        if record.get("completed_utc")
        else f"{record.get('lines')} lines confirmed"
    )
    return (
        f"{record['log']}: the ledger names this log (participant {record['participant']}, "
        f"{condition_label(record['condition'])}, {state}) but it is missing: deleted or moved?"
    )
