"""Condition assignment across a study: ``sessions_dir/assignments.json``.

The ledger lists every assigned session::

    {"format": "lfdtui-assignments", "version": 1,
     "records": [{"participant": "P01", "condition": "ef", "mode": "auto",
                  "assigned_utc": "2026-12-12T23:15:00.123Z", "completed_utc": null}, ...]}

Balancing (mode ``"auto"``), by the study's rule (`lfdtui.study.vocab.ASSIGNMENT_RULES`):
``permuted_blocks`` (the default) fills blocks of `block_size` sessions, each holding every
condition equally often, in an order drawn from the folder's study secret (`SECRET_NAME`,
created on first use, mode 0600, never written to the ledger or a log), so the next condition
cannot be told from the ledger; ``alternation`` takes the condition with fewer assigned
sessions so far, on a tie the one with fewer completed, on a further tie the first in study
order (``"ef"`` in the default study). Both balance all of the study's conditions (2 to 6;
the default study's are ``"ef"`` and ``"nf"``). A record names the rule that gave it
(``"rule"``; absent in older ledgers: alternation). A participant already in the ledger
keeps the condition of their latest record (the design is between participants, so a
restarted participant must not switch condition). A mode that names a condition forces it.

With ``$LFDTUI_LOG_KEY`` set, every write adds ``"auth"``: an HMAC-SHA256 under that key of
all records (``{"alg", "key_id", "mac"}``), so an edit, removal, rollback or splice of any
record by someone without the key is refused when the ledger is read under the key. Records
that were already there when a ledger was first keyed are marked ``"before_key": true`` (what
they said before was never authenticated). A keyed ledger is never rewritten without its key.

Every read-modify-write holds ``filelock.FileLock(assignments.json.lock)``, so concurrent
sessions (several terminals, several SSH logins) never double-assign; the file is replaced
atomically (temporary file in the same folder, fsync, ``os.replace``), so reading it needs no
lock. A corrupt ledger (also one record without a key the code reads, or with a value of the
wrong type: see `REQUIRED`) is an error naming the file and the record; it is never reset. A
folder where the lock cannot be taken (read-only, full) is an error naming the folder.

A within design's sessions (`lfdtui.study.design`) have a record per block: ``"block"`` (its
1-based number) and ``"order"`` (the participant's order number, balanced over the design's
orders when block 1 is assigned, `assign_block`, and kept for every later block).

Optional record keys (read as absent in older ledgers): ``"log"``, the file name of the
session's log, written in the same step as the assignment (before the log exists), and
``"lines"`` / ``"last_hash"``, the number of lines of that log and the chain hash of its
last line (see `lfdtui.store.chain`), updated after each write. A record whose log does not
exist or has no complete header, and whose participant's session lock nobody holds, is a
*ghost* (the process died between the assignment and the header): `assign` drops ghosts
and `counts` ignores them, so a restart is not counted twice. A batch's reservation made
before its session starts has ``"batch"`` instead of ``"log"`` (`BatchReservation`) and is a
ghost once that batch's process has ended without starting the session.
"""

from __future__ import annotations

import fcntl
import hashlib
import hmac
import json
import os
import re
import secrets
import stat
import tempfile
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from lfdtui.errors import LfdError
from lfdtui.store.chain import KEY_ENV, key_id, log_key
from lfdtui.store.fields import (
    PARTICIPANT_ID,
    Field,
    field_problem,
    is_count,
    is_text,
    is_text_or_null,
)
from lfdtui.store.log import format_utc, utc_now
from lfdtui.store.oslock import flock_nb, probe_exclusive
from lfdtui.store.safefile import MAX_LEDGER_BYTES, StrictJsonError, loads_strict, read_regular
from lfdtui.study.ids import check_participant_id
from lfdtui.study.vocab import (
    ASSIGNMENT_RULES,
    AUTO,
    CONDITIONS,
    DEFAULT_BLOCK_SIZE,
    MAX_CONDITIONS,
    MIN_CONDITIONS,
    NAME_PATTERN,
    ChainAlgorithm,
    assignment_choices,
    one_of,
)
from lfdtui.textfile import write_all

LEDGER_NAME = "assignments.json"
LEDGER_FORMAT = "lfdtui-assignments"
LEDGER_VERSION = 1
SECRET_NAME = "assignment_secret"
"""The study secret that orders the permuted blocks, beside the ledger (hex text, 0600)."""
MAX_SECRET_BYTES = 4096


class Ledger:
    """The condition-assignment ledger of one sessions folder."""

    def __init__(self, sessions_dir: str | Path, timeout: float = 30.0):
        self.sessions_dir = Path(sessions_dir)
        self.path = self.sessions_dir / LEDGER_NAME
        self.lock_path = self.sessions_dir / (LEDGER_NAME + ".lock")
        self.timeout = timeout
        self.keyed: str | None = None
        """After a read: the key id the ledger is authenticated under (verified when
        ``$LFDTUI_LOG_KEY`` is set), or None for a ledger without ``"auth"``."""
        self.conditions: tuple[str, ...] = CONDITIONS
        """After a read: the conditions the ledger balances (its ``"conditions"``: those of
        its study; absent, as in every ledger of an EF/NF study: ef and nf). Every record's
        condition is one of them."""

    # -- public API

    def assign(
        self,
        participant_id: str,
        mode: str,
        log_name: str | None = None,
        rule: str = ASSIGNMENT_RULES[0],
        block_size: int = DEFAULT_BLOCK_SIZE,
        batch: str | None = None,
        conditions: tuple[str, ...] = CONDITIONS,
    ) -> str:
        """Record a new session of `participant_id` (its log to be `log_name`) and return its
        condition, one of the study's `conditions`; mode auto balances them by `rule` (blocks
        of `block_size`), a mode naming one forces it. `batch` names the `BatchReservation` a
        reservation without a log belongs to. Ghost records (see the module docstring) are
        dropped first.
        """
        check_participant_id(participant_id)
        if mode != AUTO and mode not in conditions:
            raise LfdError(
                f"unknown condition {mode!r}",
                where="condition",
                hint="use " + one_of(assignment_choices(conditions)),
            )
        with self._locked():
            loaded = self._load()
            self._adopt(loaded, conditions)
            own = participant_id if log_name is not None else None
            records = [r for r in loaded if not self.is_ghost(r, own)]
            previous = [r for r in loaded if r["participant"] == participant_id]
            record: dict[str, Any] = {"participant": participant_id, "mode": mode}
            if mode != AUTO:
                record["condition"] = mode
            elif previous:  # a ghost's condition too: a restarted participant never switches
                record["condition"] = previous[-1]["condition"]
                if previous[-1] not in records:  # it takes the ghost's place in the blocks
                    record.update(
                        {
                            k: previous[-1][k]
                            for k in ("rule", "block_size", "slot")
                            if k in previous[-1]
                        }
                    )
            else:
                record["rule"] = rule
                record["condition"] = self._balanced(records, rule, block_size, conditions)
                if rule == "permuted_blocks":
                    record.update(block_size=block_size, slot=next_slot(records))
            record.update(assigned_utc=format_utc(utc_now()), completed_utc=None)
            if log_name is not None:
                record["log"] = log_name
            elif batch is not None:
                record["batch"] = batch
            records.append(record)
            self._save(records)
        return record["condition"]

    def _adopt(self, loaded: list[dict], conditions: tuple[str, ...]) -> None:
        """Balance `conditions` from now on; LfdError when the folder's ledger already holds
        records of other conditions (another study's folder)."""
        if loaded and self.conditions != tuple(conditions):
            raise LfdError(
                f"this sessions folder's ledger balances the conditions "
                f"{one_of(self.conditions)}, not the study's {one_of(conditions)}",
                where=str(self.path),
                hint="give each study a sessions folder of its own",
            )
        self.conditions = tuple(conditions)

    def assign_block(
        self,
        participant_id: str,
        design,
        block: int,
        conditions: tuple[str, ...] = CONDITIONS,
        log_name: str | None = None,
        rule: str = ASSIGNMENT_RULES[0],
        block_size: int = DEFAULT_BLOCK_SIZE,
        batch: str | None = None,
    ) -> tuple[int, str]:
        """Record block `block` (1-based) of `participant_id` in a within `design`
        (`lfdtui.study.design.WithinDesign`); returns (order number, the block's condition).
        The participant's first record gets the order, balanced over the design's orders by
        `rule` (`lfdtui.study.design`); every later record keeps it. Ghosts are dropped first.
        `conditions` are the study's (its arms, those the design's blocks name)."""
        from lfdtui.study.design import alternation_order, permuted_block_order

        check_participant_id(participant_id)
        with self._locked():
            loaded = self._load()
            self._adopt(loaded, conditions)
            own = participant_id if log_name is not None else None
            records = [r for r in loaded if not self.is_ghost(r, own)]
            ordered = [r for r in loaded if r["participant"] == participant_id and "order" in r]
            record: dict = {"participant": participant_id, "mode": "auto", "block": block}
            if ordered:  # a ghost's order too: a restarted participant keeps the order
                record["order"] = ordered[-1]["order"]
                if ordered[-1] not in records:
                    record.update(
                        {
                            k: ordered[-1][k]
                            for k in ("rule", "block_size", "slot")
                            if k in ordered[-1]
                        }
                    )
            elif rule == "permuted_blocks":
                slot = next_slot(records)
                record.update(
                    rule=rule,
                    block_size=block_size,
                    slot=slot,
                    order=permuted_block_order(
                        self._secret(), block_size, slot, len(design.orders)
                    ),
                )
            else:
                record.update(
                    rule=rule,
                    order=alternation_order(
                        [r for r in records if r.get("block") == 1], len(design.orders)
                    ),
                )
            if not 0 <= record["order"] < len(design.orders):
                raise LfdError(
                    f"participant {participant_id}'s order {record['order']} is not one of the "
                    f"design's {len(design.orders)} orders",
                    where=str(self.path),
                    hint="the study's [design] changed after the participant's first block; "
                    "run the rest of the study with the study file it started with",
                )
            record["condition"] = design.block_at(record["order"], block).condition
            record.update(assigned_utc=format_utc(utc_now()), completed_utc=None)
            if log_name is not None:
                record["log"] = log_name
            elif batch is not None:
                record["batch"] = batch
            records.append(record)
            self._save(records)
        return record["order"], record["condition"]

    def attach_log(self, participant_id: str, condition: str, log_name: str) -> str:
        """Name `log_name` in the latest record of `participant_id`, a reservation made by
        `assign` before the session starts (a simulated batch); returns its condition, which
        must be `condition`."""
        with self._locked():
            records = self._load()
            mine = [r for r in records if r["participant"] == participant_id]
            if not mine or mine[-1]["condition"] != condition:
                raise LfdError(
                    f"participant {participant_id!r} has no reservation for "
                    f"condition {condition!r}",
                    where=str(self.path),
                    hint="reserve the condition with assign first",
                )
            mine[-1]["log"] = log_name
            self._save(records)
        return condition

    def is_ghost(self, record: dict, own: str | None = None) -> bool:
        """Whether `record` is an assignment whose session never started (see the module
        docstring). A reservation without a ``"log"`` is a ghost once its batch has ended
        (`BatchReservation`); one without a batch either (older ledgers) never is. `own` is
        a participant whose session lock the caller holds (its lock is not asked)."""
        from lfdtui.store.lock import lock_holder
        from lfdtui.store.log_reader import read_header

        name = record.get("log")
        if record.get("completed_utc") is not None:
            return False
        if not isinstance(name, str):
            batch = record.get("batch")
            return isinstance(batch, str) and not batch_running(self.sessions_dir, batch)
        if read_header(self.sessions_dir / name) is not None:
            return False
        if record["participant"] == own:
            return True
        holder = lock_holder(self.sessions_dir, record["participant"])
        return holder is None or not holder.held

    def record_head(self, participant_id: str, log_name: str, lines: int, last_hash: str) -> None:
        """Keep the chain head of `log_name` (its line count and last line's hash) in the
        participant's latest record for that log (no-op if there is none)."""
        with self._locked():
            records = self._load()
            for record in reversed(records):
                if record["participant"] == participant_id and record.get("log") == log_name:
                    record["lines"], record["last_hash"] = lines, last_hash
                    self._save(records)
                    return

    def mark_completed(self, participant_id: str) -> None:
        """Mark the latest session of `participant_id` completed (idempotent)."""
        with self._locked():
            records = self._load()
            mine = [r for r in records if r["participant"] == participant_id]
            if not mine:
                raise LfdError(
                    f"participant {participant_id!r} has no assignment",
                    where=str(self.path),
                    hint="assign a condition before marking a session completed",
                )
            if mine[-1]["completed_utc"] is None:
                mine[-1]["completed_utc"] = format_utc(utc_now())
                self._save(records)

    def withdraw(self, participant_id: str) -> bool:
        """Remove the latest record of `participant_id` if it is not completed: undoes an
        `assign` whose session could not be started. True if a record was removed."""
        with self._locked():
            records = self._load()
            for index in range(len(records) - 1, -1, -1):
                if records[index]["participant"] == participant_id:
                    if records[index]["completed_utc"] is not None:
                        return False
                    del records[index]
                    self._save(records)
                    return True
        return False

    def latest(self, participant_id: str) -> dict | None:
        """The latest record of `participant_id`, or None."""
        mine = [r for r in self._load() if r["participant"] == participant_id]
        return mine[-1] if mine else None

    def counts(self, conditions: tuple[str, ...] = CONDITIONS) -> dict[str, dict[str, int]]:
        """``{"ef": {"assigned": n, "completed": m}, "nf": {...}}``: each of the study's
        `conditions`, in study order, then any other condition a record names (ghosts not
        counted)."""
        return _count([r for r in self._load() if not self.is_ghost(r)], conditions)

    def records(self) -> list[dict]:
        """A copy of every record, in assignment order.

        Reading needs no lock (the file is only ever replaced whole), so it also works in a
        read-only sessions folder, e.g. an archived study.
        """
        return self._load()

    # -- internals

    def _balanced(
        self, records: list[dict], rule: str, block_size: int, conditions: tuple[str, ...]
    ) -> str:
        """The condition of `conditions` that `rule` gives the next session after `records`
        (ghosts dropped)."""
        if rule not in ASSIGNMENT_RULES:
            raise LfdError(
                f"unknown assignment rule {rule!r}",
                where="study.assignment",
                hint="one of " + ", ".join(ASSIGNMENT_RULES),
            )
        if rule == "alternation":
            return next_condition(_count(records, conditions), conditions)
        if block_size % len(conditions):
            raise LfdError(
                f"a block of {block_size} cannot hold each of {len(conditions)} "
                "conditions equally often",
                where="study.block_size",
                hint=f"use a multiple of {len(conditions)}",
            )
        return permuted_block_condition(self._secret(), block_size, next_slot(records), conditions)

    def _secret(self) -> bytes:
        """The study secret (`SECRET_NAME`), created on first use; the caller holds the lock."""
        path = self.sessions_dir / SECRET_NAME
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        except FileExistsError:
            return _read_secret(path)
        except OSError as exc:
            raise LfdError(
                f"cannot create the study secret: {exc.strerror}", where=str(path)
            ) from None
        try:
            write_all(fd, (secrets.token_hex(32) + "\n").encode("ascii"))
            os.fsync(fd)
        finally:
            os.close(fd)
        return _read_secret(path)

    def _locked(self):
        try:
            self.sessions_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise LfdError(
                f"cannot create the sessions folder: {exc.strerror}", where=str(self.sessions_dir)
            ) from None
        return _Lock(FileLock(str(self.lock_path), timeout=self.timeout, mode=0o600), self.path)

    def _corrupt(self, problem: str) -> LfdError:
        return LfdError(
            f"the condition-assignment ledger is corrupt: {problem}",
            where=str(self.path),
            hint="repair the file by hand or restore it from a backup; it is never "
            "reset automatically, since it keeps the study balanced",
        )

    def _load(self) -> list[dict]:
        raw = read_regular(self.path, MAX_LEDGER_BYTES, "the condition-assignment ledger")
        if raw is None:
            return []
        try:
            data = loads_strict(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise self._corrupt("not UTF-8 text") from None
        except StrictJsonError as exc:
            raise self._corrupt(f"not valid JSON ({exc})") from None
        except json.JSONDecodeError as exc:
            raise self._corrupt(
                f"not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
            ) from None
        except (ValueError, RecursionError) as exc:  # a 5000-digit number, deep nesting
            raise self._corrupt(f"not valid JSON ({type(exc).__name__})") from None
        if not isinstance(data, dict) or data.get("format") != LEDGER_FORMAT:
            raise self._corrupt(f'not an lfdtui ledger (no "format": "{LEDGER_FORMAT}")')
        if data.get("version") != LEDGER_VERSION:
            raise self._corrupt(f"unsupported version {data.get('version')!r}")
        records = data.get("records")
        if not isinstance(records, list):
            raise self._corrupt('"records" is not a list')
        self.conditions = self._declared(data.get("conditions", list(CONDITIONS)))
        for index, record in enumerate(records):
            problem = _record_problem(record)
            if problem is None and record["condition"] not in self.conditions:
                problem = (
                    f"'condition' is {record['condition']!r}, not {' or '.join(self.conditions)}"
                )
                who = record.get("participant")
                problem += f" (participant {who!r})" if isinstance(who, str) else ""
            if problem:
                raise self._corrupt(f"record {index}: {problem}")
        self._authenticate(data)
        return records

    def _declared(self, conditions: object) -> tuple[str, ...]:
        """The ledger's ``"conditions"``, checked: `MIN_CONDITIONS` to `MAX_CONDITIONS`
        distinct condition names."""
        if (
            not isinstance(conditions, list)
            or not MIN_CONDITIONS <= len(conditions) <= MAX_CONDITIONS
            or len(set(map(str, conditions))) != len(conditions)
            or not all(isinstance(c, str) and NAME_PATTERN.fullmatch(c) for c in conditions)
        ):
            raise self._corrupt(
                f'"conditions" is not a list of {MIN_CONDITIONS} to {MAX_CONDITIONS} '
                "condition names"
            )
        return tuple(conditions)

    def _authenticate(self, data: dict) -> None:
        """Check ``"auth"`` under ``$LFDTUI_LOG_KEY`` (unchecked without a key); set `keyed`."""
        auth = data.get("auth")
        self.keyed = None
        if auth is None:
            if _key() is not None:  # read under a key: nothing here was authenticated
                for record in data["records"]:
                    record["before_key"] = True
            return
        if not (
            isinstance(auth, dict)
            and auth.get("alg") == ChainAlgorithm.KEYED
            and isinstance(auth.get("key_id"), str)
            and isinstance(auth.get("mac"), str)
        ):
            raise self._corrupt('"auth" is not {"alg": "hmac-sha256", "key_id": ..., "mac": ...}')
        self.keyed = auth["key_id"]
        key = _key()
        if key is None:
            return
        if auth["key_id"] != key_id(key):
            raise self._corrupt(
                f"it is keyed with key id {auth['key_id']!r}, not the "
                f"${KEY_ENV} given (id {key_id(key)})"
            )
        if not hmac.compare_digest(auth["mac"], _ledger_mac(key, data["records"], self.conditions)):
            raise self._corrupt(
                "its authentication code does not match its records: they were "
                "changed without the key (edited, removed, added or rolled back)"
            )

    def _save(self, records: list[dict]) -> None:
        payload = {"format": LEDGER_FORMAT, "version": LEDGER_VERSION, "records": records}
        if self.conditions != CONDITIONS:  # a study of its own conditions
            payload = {
                "format": LEDGER_FORMAT,
                "version": LEDGER_VERSION,
                "conditions": list(self.conditions),
                "records": records,
            }
        key = _key()
        if key is None and self.keyed is not None:
            raise LfdError(
                f"the ledger is keyed (key id {self.keyed}); set ${KEY_ENV} to write it",
                where=str(self.path),
                hint="it is never rewritten without its key",
            )
        if key is not None:  # records read before the ledger was keyed are marked (`_authenticate`)
            payload["auth"] = {
                "alg": ChainAlgorithm.KEYED,
                "key_id": key_id(key),
                "mac": _ledger_mac(key, records, self.conditions),
            }
        data = (json.dumps(payload, indent=1, ensure_ascii=False) + "\n").encode("utf-8")
        try:
            fd, tmp = tempfile.mkstemp(dir=self.sessions_dir, prefix=".assignments.", suffix=".tmp")
        except OSError as exc:
            raise LfdError(
                f"cannot write the ledger: {exc.strerror}", where=str(self.path)
            ) from None
        try:
            try:
                write_all(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
        except OSError as exc:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise LfdError(
                f"cannot write the ledger: {exc.strerror}; it is unchanged", where=str(self.path)
            ) from None
        try:
            dir_fd = os.open(self.sessions_dir, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError:
            pass


class _Lock:
    """FileLock as a context manager whose timeout is an LfdError."""

    def __init__(self, lock: FileLock, path: Path):
        self.lock = lock
        self.path = path

    def __enter__(self):
        try:
            self.lock.acquire()
        except Timeout:
            raise LfdError(
                "the condition-assignment ledger is locked by another process",
                where=str(self.path),
                hint=f"try again; if no other lfdtui is running, remove {self.lock.lock_file}",
            ) from None
        except OSError as exc:  # a read-only or full sessions folder
            folder = self.path.parent
            raise LfdError(
                f"cannot lock the condition-assignment ledger ({exc.strerror or exc})",
                where=str(folder),
                hint=f"make {folder} writable and free disk space there, or use "
                "another sessions folder (--sessions)",
            ) from None
        return self

    def __exit__(self, *exc_info):
        self.lock.release()


LOG_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,200}\.jsonl")
"""What a record's ``"log"`` must look like: a file name in the sessions folder, no path."""


BATCH_NAME = re.compile(r"[0-9a-f]{32}")
"""A `BatchReservation`'s name: its lock file is ``.batch-NAME.lock`` in the sessions folder."""


def _batch_lock_path(sessions_dir: Path, batch: str) -> Path:
    return Path(sessions_dir) / f".batch-{batch}.lock"


def batch_running(sessions_dir: Path, batch: str) -> bool:
    """Whether the process that made `batch`'s reservations still holds its lock."""
    try:
        fd = os.open(
            _batch_lock_path(sessions_dir, batch),
            os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC,
        )
    except OSError:
        return False
    try:
        return stat.S_ISREG(os.fstat(fd).st_mode) and probe_exclusive(fd)
    finally:
        os.close(fd)


class BatchReservation:
    """Held while a batch (a `simulate` run) reserves conditions before its sessions start:
    its name goes into each reservation (`Ledger.assign(batch=...)`), and a reservation of a
    batch whose process has died before its session started is a ghost (a `simulate` killed
    before its first log counted its reservations in every later run)."""

    def __init__(self, sessions_dir: str | Path):
        self.sessions_dir = Path(sessions_dir)
        self.name = secrets.token_hex(16)
        self._fd: int | None = None

    def __enter__(self) -> str:
        """Create and lock this batch's lock file, and remove those of ended batches (under
        the ledger's lock, so no batch is seen between creating and locking its file). A
        read-only or full folder is refused first, leaving nothing behind."""
        from lfdtui.store.folder_trust import check_folder_writable

        check_folder_writable(self.sessions_dir)
        path = _batch_lock_path(self.sessions_dir, self.name)
        with Ledger(self.sessions_dir)._locked():
            for stale in self.sessions_dir.glob(".batch-*.lock"):
                if not batch_running(self.sessions_dir, stale.name[len(".batch-") : -len(".lock")]):
                    stale.unlink(missing_ok=True)
            try:
                fd = os.open(
                    path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600
                )
            except OSError as exc:
                raise LfdError(
                    f"cannot create the batch lock: {exc.strerror or exc}",
                    where=str(path),
                    hint="make the folder writable",
                ) from None
            flock_nb(fd, fcntl.LOCK_EX)  # a new file: nobody else has it
        self._fd = fd
        return self.name

    def __exit__(self, *exc_info) -> None:
        if self._fd is not None:
            _batch_lock_path(self.sessions_dir, self.name).unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None


def next_slot(records: list[dict]) -> int:
    """The first place in the permuted blocks that no record of `records` (ghosts dropped)
    holds: a ghost's place goes to the next session, so no place is held twice. A
    permuted-blocks record without ``"slot"`` holds the place of its order among them."""
    permuted = [r for r in records if r.get("rule") == "permuted_blocks"]
    taken = {r.get("slot", i) for i, r in enumerate(permuted)}
    return next(i for i in range(len(taken) + 1) if i not in taken)


REQUIRED: dict[str, Field] = {
    "participant": PARTICIPANT_ID,
    "condition": (
        lambda v: isinstance(v, str) and bool(NAME_PATTERN.fullmatch(v)),
        "a condition name",
    ),
    "assigned_utc": (is_text, "text"),
    "completed_utc": (is_text_or_null, "text or null"),
}
OPTIONAL: dict[str, Field] = {
    "log": (
        lambda v: isinstance(v, str) and bool(LOG_NAME.fullmatch(v)),
        "a .jsonl file name in the sessions folder",
    ),
    "lines": (is_count, "a line count"),
    "last_hash": (is_text, "text"),
    "rule": (lambda v: v in ASSIGNMENT_RULES, " or ".join(ASSIGNMENT_RULES)),
    "block_size": (lambda v: is_count(v) and v >= 2, "a whole number, at least 2"),
    "before_key": (lambda v: isinstance(v, bool), "true or false"),
    "slot": (is_count, "a slot number"),
    "batch": (
        lambda v: isinstance(v, str) and bool(BATCH_NAME.fullmatch(v)),
        "a batch name (32 hexadecimal digits)",
    ),
    "order": (is_count, "an order number (within designs)"),
    "block": (lambda v: is_count(v) and v >= 1, "a block number from 1 (within designs)"),
}
"""A record's keys: the required ones are read from every record; an optional one may be
absent or null."""


def _record_problem(record: object) -> str | None:
    """What is wrong with a ledger record (`REQUIRED`, `OPTIONAL`), naming its participant
    when it has one, or None."""
    if not isinstance(record, dict):
        return f"not an object: {record!r}"
    problem = field_problem(record, REQUIRED, OPTIONAL)
    who = record.get("participant")
    return problem and problem + (f" (participant {who!r})" if isinstance(who, str) else "")


def _count(records: list[dict], conditions: tuple[str, ...]) -> dict[str, dict[str, int]]:
    """Assigned and completed sessions of each of `conditions`, then of any other a record
    names."""
    out = {c: {"assigned": 0, "completed": 0} for c in conditions}
    for record in records:
        out.setdefault(record["condition"], {"assigned": 0, "completed": 0})
        out[record["condition"]]["assigned"] += 1
        if record.get("completed_utc") is not None:
            out[record["condition"]]["completed"] += 1
    return out


def _key() -> bytes | None:
    """``$LFDTUI_LOG_KEY`` (None when unset); a too-short key is an LfdError."""
    try:
        return log_key()
    except ValueError as exc:
        raise LfdError(str(exc), where=KEY_ENV) from None


def _ledger_mac(key: bytes, records: list[dict], conditions: tuple[str, ...] = CONDITIONS) -> str:
    """HMAC-SHA256 under `key` of the canonical JSON (sorted keys, no spaces) of the records,
    and of the conditions they balance when those are a study's own (a ledger of EF and NF
    authenticates its records alone, as every ledger did before studies had arms)."""
    covered: object = records
    if conditions != CONDITIONS:
        covered = {"conditions": list(conditions), "records": records}
    text = json.dumps(covered, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hmac.new(key, b"lfdtui ledger\0" + text.encode("utf-8"), hashlib.sha256).hexdigest()


def _read_secret(path: Path) -> bytes:
    """The study secret's bytes: a regular file (not a link or FIFO) of 32-2048 hex digits."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise LfdError("the study secret is not a regular file", where=str(path))
            data = os.read(fd, MAX_SECRET_BYTES + 1)
        finally:
            os.close(fd)
    except OSError as exc:
        raise LfdError(f"cannot read the study secret: {exc.strerror}", where=str(path)) from None
    text = data.decode("ascii", "replace").strip()
    if len(data) > MAX_SECRET_BYTES or not re.fullmatch(r"[0-9a-f]{32,2048}", text):
        raise LfdError(
            "the study secret is not 32 or more hex digits",
            where=str(path),
            hint="restore it from a backup: it orders the permuted blocks",
        )
    return text.encode("ascii")


def permuted_block_condition(
    secret: bytes, block_size: int, position: int, conditions: tuple[str, ...] = CONDITIONS
) -> str:
    """The condition of the `position`-th (0-based) permuted-block assignment: block
    ``position // block_size`` holds each of the k `conditions` ``block_size / k`` times, in
    the order of the slots' HMAC-SHA256 under `secret` (a uniformly random permutation to
    anyone without the secret)."""
    block, slot = divmod(position, block_size)
    per_condition = block_size // len(conditions)
    slots = [c for c in conditions for _ in range(per_condition)]
    order = sorted(
        range(block_size),
        key=lambda s: hmac.new(
            secret, f"lfdtui permuted block {block_size}:{block}:{s}".encode(), hashlib.sha256
        ).digest(),
    )
    return slots[order.index(slot)]


def next_condition(
    counts: dict[str, dict[str, int]], conditions: tuple[str, ...] = CONDITIONS
) -> str:
    """The alternation rule: the condition of `conditions` with the fewest assigned sessions;
    on a tie the one with fewer completed; then the first in study order ("ef"). `counts` is
    shaped like `Ledger.counts()`."""
    return min(
        conditions,
        key=lambda c: (counts[c]["assigned"], counts[c]["completed"], conditions.index(c)),
    )
