"""The session log: one JSON-lines file per session, and the truth about it.

Line 1 is the header ``{"type": "header", "schema": 3, ...}`` (its version's home is
`lfdtui.study.schema`; then versions, the effective study configuration and its SHA-256, the
map text and its SHA-256, seed, participant, condition, terminal size, start time). Every later line is an event::

    {"type": "...", "seq": 1, "t_utc": "2026-12-12T23:15:00.123Z", "t_mono": 0.532, ...}

``seq`` counts events from 1 (the header has none) and continues across a resume;
``t_mono`` is seconds on a monotonic clock since the session started (a resumed session
continues from the last logged value, so the pause is not counted).

Durability: files are created exclusively (never overwritten) with mode 0600; every line is
written with a single ``os.write`` and then ``os.fsync``-ed before `SessionWriter.append`
returns, so a killed process loses at most the line being written. Such a half-written last
line (no trailing newline, not valid JSON) is reported by `read_log` as ``truncated_tail``
and ignored; `SessionWriter.reopen` removes it before appending.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import re
import stat
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.study.chain import Chain, chain_of_header
from lfdtui.study.header import LogHeader
from lfdtui.study.ids import check_participant_id
from lfdtui.study.oslock import lock_log, still_names
from lfdtui.study.safefile import MAX_LOG_BYTES, StrictJsonError, loads_strict, open_regular
from lfdtui.study.schema import (
    LOG_SCHEMA_VERSION,  # noqa: F401 - read from here too
    SchemaVersionError,
    check_version,
    current_header,
    is_chained,
)
from lfdtui.study.vocab import HEADER_TYPE, NAME_PATTERN, EventType
from lfdtui.textfile import write_all

RESERVED_KEYS = ("type", "seq", "t_utc", "t_mono", "prev")
END_EVENT = EventType.END


class LogError(LfdError):
    """A session log is unreadable or malformed."""


# --------------------------------------------------------------------------- time and names


def utc_now() -> datetime:
    return datetime.now(UTC)


def format_utc(moment: datetime) -> str:
    """ISO-8601 UTC with milliseconds and ``Z``: ``2026-12-12T23:15:00.123Z``.

    A naive datetime is taken to be UTC already.
    """
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def parse_utc(text: str) -> datetime:
    """Inverse of `format_utc` (accepts any ISO-8601 time; naive means UTC)."""
    moment = datetime.fromisoformat(text.replace("Z", "+00:00"))
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return moment.astimezone(UTC)


def session_file_name(participant_id: str, study_name: str, started_utc: datetime) -> str:
    """``P01_default_20261212T231500Z.jsonl`` (PsychoPy-style participant_study_time)."""
    check_participant_id(participant_id)
    if not isinstance(study_name, str) or not NAME_PATTERN.fullmatch(study_name):
        raise LfdError(f"study name {study_name!r} cannot be used in a file name",
                       hint="use 1-64 letters, digits, '-' or '_', not starting with '-'")
    if started_utc.tzinfo is None:
        started_utc = started_utc.replace(tzinfo=UTC)
    stamp = started_utc.astimezone(UTC).strftime("%Y%m%dT%H%M%SZ")
    return f"{participant_id}_{study_name}_{stamp}.jsonl"


# --------------------------------------------------------------------------- header


def versions() -> dict[str, str]:
    """lfdtui, Python, NumPy and SciPy versions."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str], ...]:
    """`versions()` read once per process. SciPy's top-level package loads none of its
    subpackages (about 10 ms here, where `importlib.metadata.version` took 20 ms on the app's
    start path); the fit imports scipy.sparse and scipy.optimize when it first runs."""
    import numpy
    import scipy

    import lfdtui
    return (("lfdtui", lfdtui.__version__), ("python", platform.python_version()),
            ("numpy", numpy.__version__), ("scipy", scipy.__version__))


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def make_header(participant: str, study: Any, condition: str, seed: int, map_text: str,
                terminal_size: tuple[int, int] | None = None,
                started_utc: datetime | None = None, study_sha256: str | None = None,
                map_sha256: str | None = None, **extra: Any) -> dict:
    """The header fields for `SessionWriter.create` (without ``type``/``schema``).

    `study` is a `StudyConfig` (its ``to_dict()`` and ``sha256`` are used) or a dict as
    produced by ``StudyConfig.to_dict()`` (its ``sha256``, or `study_sha256`, is used).
    Fills in ``versions`` (lfdtui, python, numpy, scipy), ``started_utc`` (now, unless given),
    ``map_sha256`` (computed; a given `map_sha256` must match) and ``study_name``.
    `terminal_size` is ``(columns, rows)``. `extra` keys (e.g. ``study_text``,
    ``practice_map_text``) are added as they are.
    """
    check_participant_id(participant)
    if isinstance(study, dict):
        study_dict = study
        study_sha = study_sha256 or study.get("sha256")
        if not study_sha:
            raise ValueError("a study dict needs its sha256 (use StudyConfig.to_dict())")
    else:
        study_dict = study.to_dict()
        study_sha = study_sha256 or study.sha256
    if map_sha256 is not None and map_sha256 != sha256_text(map_text):
        raise ValueError("map_sha256 does not match map_text")
    return LogHeader(
        participant=participant, study_name=study_dict["name"], study=study_dict,
        study_sha256=study_sha, map_text=map_text, map_sha256=sha256_text(map_text),
        seed=int(seed), condition=condition,
        terminal_size=list(terminal_size) if terminal_size is not None else None,
        started_utc=format_utc(started_utc or utc_now()), versions=versions(),
        extra=extra).fields()


# --------------------------------------------------------------------------- writing


def _json_default(value: Any) -> Any:
    """Let numpy scalars and arrays (and tuples of them) be logged."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot log a value of type {type(value).__name__}")


def encode_line(record: dict) -> bytes:
    """One log line: compact JSON (NaN/Infinity refused), UTF-8, ending in a newline."""
    text = json.dumps(record, ensure_ascii=False, separators=(",", ":"), allow_nan=False,
                      default=_json_default)
    return (text + "\n").encode("utf-8")


class _NotFlat(Exception):
    """A value `as_logged` leaves to the JSON round trip."""


LOGGED_INT_LIMIT = 1 << 63
"""Ints copied directly are below this in magnitude (far from the digit limit of int -> str)."""


def _logged_scalar(value: Any) -> Any:
    kind = type(value)
    if kind is str:
        if value.isascii():
            return value
    elif kind is float:
        if math.isfinite(value):
            return value
    elif kind is int:
        if -LOGGED_INT_LIMIT < value < LOGGED_INT_LIMIT:
            return value
    elif kind is bool or value is None:
        return value
    raise _NotFlat


def _logged_value(value: Any) -> Any:
    if type(value) is list or type(value) is tuple:
        return [_logged_scalar(item) for item in value]
    return _logged_scalar(value)


def as_logged(record: dict) -> dict:
    """``json.loads(encode_line(record))``: the record as a log line holds it, read back. A
    flat record (ASCII keys; values ASCII strings, finite floats, ints, bools, None, or lists
    and tuples of them: a move, most of a session's records) is copied without JSON, to the
    same values and types; any other goes through the round trip (and its errors)."""
    try:
        if type(record) is not dict:
            raise _NotFlat
        copy = {}
        for key, value in record.items():
            if type(key) is not str or not key.isascii():
                raise _NotFlat
            copy[key] = _logged_value(value)
        return copy
    except _NotFlat:
        return json.loads(encode_line(record))


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; the file itself is synced
    finally:
        os.close(fd)


WRITE_CHECK_BYTES = 128 * 1024
"""`check_folder_writable` writes (and syncs) this much: about one and a half complete logs
of the default study, so a folder that cannot hold a session is refused before it starts."""


def check_folder_writable(folder: Path, refused: str = "no session was started",
                          reserve: int = WRITE_CHECK_BYTES) -> None:
    """Raise LfdError (naming `folder`) unless session logs can be written in it.

    Creates the folder (mode 0700) if needed, then writes `reserve` bytes to a hidden
    temporary file there, syncs and removes it: a read-only folder, a full disk or a quota
    is found here, before a session starts (or resumes) and before the ledger records it.
    `refused` says what was not done, for the message.
    """
    folder = Path(folder)
    hint = (f"make {folder} writable and free disk space there, or use another sessions "
            "folder (--sessions)")
    if folder.exists() and not folder.is_dir():
        raise LfdError(f"the sessions folder is not a folder; {refused}", where=str(folder),
                       hint="give a folder (or a path that does not exist yet) to --sessions")
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as exc:
        raise LfdError(f"cannot create the sessions folder ({exc.strerror}); {refused}",
                       where=str(folder), hint=hint) from None
    check_folder_trusted(folder, refused)
    probe = folder / f".lfdtui-write-check-{os.getpid()}-{os.urandom(4).hex()}.tmp"
    fd = None
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        write_all(fd, os.urandom(reserve))
        # the data must really get space (some file systems only say so when it is synced);
        # its metadata does not matter, so fdatasync where there is one
        getattr(os, "fdatasync", os.fsync)(fd)
    except OSError as exc:
        raise LfdError(f"cannot write session logs in this folder ({exc.strerror or exc}); "
                       f"{refused}", where=str(folder), hint=hint) from None
    finally:
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass
            try:
                probe.unlink()
            except OSError:
                pass


def check_folder_trusted(folder: Path, refused: str = "no session was started") -> None:
    """Raise LfdError (naming `folder` and why) unless only this user can change it.

    A sessions folder that other users may write to (group- or other-writable), or that
    another user owns, lets them plant, swap or link logs under a running study; it is
    refused before anything is written (there is no override: give the study account a
    folder of its own, mode 0700, as in the SSH recipe of docs/guide/deployment.md).
    """
    try:
        info = os.stat(folder)
    except OSError as exc:
        raise LfdError(f"cannot inspect the sessions folder ({exc.strerror}); {refused}",
                       where=str(folder)) from None
    problem = None
    if info.st_uid != os.geteuid():
        problem = f"is owned by another user (uid {info.st_uid}, not {os.geteuid()})"
    elif info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        problem = (f"can be written by other users (mode {stat.S_IMODE(info.st_mode):o}), "
                   "who could plant or replace session logs")
    if problem:
        raise LfdError(f"the sessions folder {problem}; {refused}", where=str(folder),
                       hint=f"use a folder of your own: chmod 700 {folder}, or another "
                            "--sessions folder")


class SessionWriter:
    """Appends events to one session log, durably (see the module docstring).

    Use `create` for a new session and `reopen` to resume one; `append` returns the event
    exactly as written. After a failed write the writer refuses further appends.
    """

    def __init__(self, path: Path, fd: int | None, header: dict, last_seq: int, t_offset: float,
                 size: int, chain: Chain | None = None, lines: int = 1,
                 last_digest: str | None = None, clock: Callable[[], float] | None = None):
        self.path = Path(path)
        self.chain = chain
        self.lines = lines
        self.last_digest = last_digest
        self.header = header
        self._fd: int | None = fd
        self._seq = last_seq
        self._t_offset = t_offset
        self._t_origin = time.monotonic()
        self._clock = clock  # seconds since the start instead of the monotonic clock
        self._last_t_mono = t_offset
        self._size = size
        self._failed: str | None = None
        self._pending: list[bytes] | None = None  # write-once: the lines, written at close

    @property
    def write_once(self) -> bool:
        """Whether the log is written once, at `close` (`create`'s `write_once`)."""
        return self._pending is not None

    # -- construction

    @classmethod
    def create(cls, sessions_dir: Path, header: dict,
               clock: Callable[[], float] | None = None,
               write_once: bool = False) -> SessionWriter:
        """Create a new session file in `sessions_dir` (created if needed) and write the header.

        The file name comes from the header's ``participant``, ``study_name`` and
        ``started_utc`` (see `session_file_name`); an existing file is never overwritten
        (LfdError). The header is checked against the log schema (ValueError if invalid).
        `write_once` (a simulated session, which its seed rebuilds): the lines are kept in
        memory and `close` writes the whole log at once (`write_whole_log`); no file exists
        before, so a killed run leaves no partial log.
        """
        sessions_dir = Path(sessions_dir)
        chain = Chain.for_new_log()
        record = current_header(header)
        record["chain"] = chain.describe()
        if isinstance(record.get("participant"), str):
            check_participant_id(record["participant"])
        problems = _schema_problems(record, "header")
        if problems:
            raise ValueError("invalid session header: " + "; ".join(problems))
        name = session_file_name(record["participant"], record["study_name"],
                                 parse_utc(record["started_utc"]))
        line = encode_line(record)
        too_long = _unreadable(line, 0)
        if too_long:
            raise LfdError(f"the session header would be {too_long}; no session was started",
                           where=str(Path(sessions_dir) / name),
                           hint="use a smaller map and study file")
        try:
            sessions_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise LfdError(f"cannot create the sessions folder: {exc.strerror}",
                           where=str(sessions_dir)) from None
        path = sessions_dir / name
        if write_once:
            writer = cls(path, None, record, last_seq=0, t_offset=0.0, size=len(line), chain=chain,
                         last_digest=chain.digest(line[:-1]), clock=clock)
            writer._pending = [line]
            return writer
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o600)
        except FileExistsError:
            raise LfdError("a session log with this name already exists; it is never overwritten",
                           where=str(path),
                           hint="start again in a second (the name has the start time), "
                                "or resume that session") from None
        except OSError as exc:
            raise LfdError(f"cannot create the session log: {exc.strerror}",
                           where=str(path)) from None
        try:
            lock_log(fd, path)
            write_all(fd, line)
            os.fsync(fd)
        except (OSError, LfdError) as exc:
            os.close(fd)
            try:
                path.unlink()
            except OSError:
                pass
            raise LfdError(f"cannot write the session log: {getattr(exc, 'strerror', exc)}; "
                           "no session was started",
                           where=str(path), hint="check the free disk space and permissions") from None
        _fsync_dir(sessions_dir)
        return cls(path, fd, record, last_seq=0, t_offset=0.0, size=len(line), chain=chain,
                   last_digest=chain.digest(line[:-1]), clock=clock)

    @classmethod
    def reopen(cls, path: Path, last_seq: int) -> SessionWriter:
        """Reopen a session log to append to it (resume).

        `last_seq` must be the seq of the log's last complete event (0 if it has only the
        header); a half-written last line is cut off first. ``t_mono`` continues from the
        last event's value.
        """
        path = Path(path)
        fd = _open_to_append(path)
        try:
            log = read_log(path)  # under the log's lock: nobody appends while it is read
            if not still_names(path, fd):
                raise LfdError("the session log was replaced while it was opened",
                               where=str(path), hint="resume again")
        except LfdError:
            os.close(fd)
            raise
        actual = log.events[-1]["seq"] if log.events else 0
        if actual != last_seq:
            os.close(fd)
            raise LfdError(f"the log's last event has seq {actual}, not {last_seq}",
                           where=str(path), hint="read the log again before resuming")
        t_offset = 0.0
        if log.events and isinstance(log.events[-1].get("t_mono"), (int, float)):
            t_offset = float(log.events[-1]["t_mono"])
        try:
            size = os.fstat(fd).st_size
            if log.truncated_tail is not None:
                size -= len(log.truncated_tail_bytes)
                os.ftruncate(fd, size)
                os.fsync(fd)
            elif size and log.missing_final_newline:
                write_all(fd, b"\n")
                size += 1
                os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            raise LfdError(f"cannot repair the end of the session log: {exc.strerror}",
                           where=str(path)) from None
        chain, digest = _chain_to_continue(log)
        return cls(path, fd, log.header, last_seq=actual, t_offset=t_offset, size=size,
                   chain=chain, lines=len(log.raw_lines),
                   last_digest=chain.digest(log.raw_lines[-1]) if chain else digest)

    # -- writing

    @property
    def seq(self) -> int:
        """The seq of the last event written (0: header only)."""
        return self._seq

    def t_mono(self) -> float:
        """Seconds since the session started, as the next event would be stamped."""
        if self._clock is not None:
            return self._t_offset + self._clock()
        return self._t_offset + (time.monotonic() - self._t_origin)

    def append(self, event_type: str, data: dict | None = None) -> dict:
        """Write one event durably and return it."""
        if self._fd is None and self._pending is None:
            raise LfdError("the session log is closed", where=str(self.path))
        if self._failed:
            raise LfdError(self._failed, where=str(self.path))
        if not isinstance(event_type, str) or not event_type or event_type == HEADER_TYPE:
            raise ValueError(f"invalid event type {event_type!r}")
        data = data or {}
        clash = [k for k in RESERVED_KEYS if k in data]
        if clash:
            raise ValueError(f"event data may not set {', '.join(clash)}")
        t_mono = max(self.t_mono(), self._last_t_mono)
        event = {"type": event_type, "seq": self._seq + 1, "t_utc": format_utc(utc_now()),
                 "t_mono": round(t_mono, 6), **data}
        if self.chain is not None:
            event["prev"] = self.last_digest
        line = encode_line(event)
        too_long = _unreadable(line, self._size)
        if too_long:
            kept = f"everything up to event {self._seq} is kept" if self._seq else "the header is kept"
            self._failed = (f"the session stopped safely: its {event_type} record would be "
                            f"{too_long}, so it was not written; {kept}")
            raise LfdError(self._failed, where=str(self.path),
                           hint="use a smaller map (lfdtui study check shows the bound)")
        try:
            if self._pending is not None:
                self._pending.append(line)
            else:
                assert self._fd is not None, "(a writer without pending lines writes its file)"
                write_all(self._fd, line)
                os.fsync(self._fd)
        except OSError as exc:
            kept = (f"everything up to event {self._seq} is kept" if self._seq
                    else "the header is kept")
            assert self._fd is not None        # (only writing to the file fails)
            try:  # never leave a partial line behind
                os.ftruncate(self._fd, self._size)
                os.fsync(self._fd)
            except OSError:
                kept += " (the last line may be half-written; it will be ignored)"
            self._failed = (f"the session stopped safely: the log could not be written "
                            f"({exc.strerror or exc}); {kept}")
            raise LfdError(self._failed, where=str(self.path),
                           hint="fix the problem (e.g. free disk space), then resume the session"
                           ) from None
        self._seq += 1
        self._size += len(line)
        self.lines += 1
        if self.chain is not None:
            self.last_digest = self.chain.digest(line[:-1])
        self._last_t_mono = event["t_mono"]
        return event

    def fail(self, message: str) -> None:
        """Refuse every further append with `message` (something beside the log failed)."""
        self._failed = message

    def close(self) -> None:
        """Close the log (a write-once log is written now)."""
        if self._pending is not None:
            lines, self._pending = self._pending, None
            write_whole_log(self.path, b"".join(lines))
        if self._fd is not None:
            try:
                os.close(self._fd)
            finally:
                self._fd = None

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - safety net only
        try:
            self.close()
        except Exception:
            pass


def _open_to_append(path: Path) -> int:
    """An fd appending to the regular file `path` (no link followed), holding its lock."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise LfdError(f"cannot open the session log for writing: {exc.strerror}",
                       where=str(path)) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise LfdError("is not a regular file; it is never appended to", where=str(path))
        lock_log(fd, path)
    except LfdError:
        os.close(fd)
        raise
    return fd


def _unreadable(line: bytes, size: int) -> str | None:
    """Why `line` (with its newline), appended to a log of `size` bytes, would make a log the
    reader refuses (`MAX_LINE_BYTES`, `MAX_LOG_BYTES`), or None."""
    if len(line) > MAX_LINE_BYTES:
        return f"a line of {len(line)} bytes; the log reader takes at most {MAX_LINE_BYTES}"
    if size + len(line) > MAX_LOG_BYTES:
        return (f"past {MAX_LOG_BYTES} bytes of log ({size} written); the log reader takes "
                f"at most {MAX_LOG_BYTES}")
    return None


def partial_log_name(path: Path) -> Path:
    """Where `write_whole_log` writes `path` first: a hidden ``.NAME.part`` beside it (not a
    ``*.jsonl``, so no reader takes it for a log)."""
    return path.with_name(f".{path.name}.part")


def write_whole_log(path: Path, data: bytes) -> None:
    """Write a whole log at once, atomically: into `partial_log_name`, one fsync, renamed to
    `path` (never over an existing file), the folder fsynced. LfdError if it cannot be."""
    partial = partial_log_name(path)
    try:
        partial.unlink(missing_ok=True)   # a killed run's; never written through
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        try:
            write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.link(partial, path)      # fails if `path` exists: a log is never overwritten
        os.unlink(partial)
    except OSError as exc:
        raise LfdError(f"cannot write the session log: {exc.strerror or exc}",
                       where=str(path), hint="check the free disk space and permissions") from None
    _fsync_dir(path.parent)


def _chain_to_continue(log: SessionLog) -> tuple[Chain | None, str | None]:
    """The chain to append to `log` with (None for a schema-1 log: no chain, and no digest);
    LfdError when a schema-2 log's chain cannot be continued here (e.g. the key is missing)."""
    if not is_chained(log.header):
        return None, None
    chain, why = chain_of_header(log.header)
    if chain is None:
        raise LfdError(f"cannot continue the log's hash chain: {why}", where=str(log.path),
                       hint="resume with the same LFDTUI_LOG_KEY the session started with")
    return chain, None


# --------------------------------------------------------------------------- reading


@dataclass
class SessionLog:
    """A parsed session log. ``events[i]`` is on line ``i + 2`` of the file."""

    path: Path
    header: dict
    events: list[dict]
    truncated_tail: str | None = None
    truncated_tail_bytes: bytes = field(default=b"", repr=False)
    missing_final_newline: bool = field(default=False, repr=False)
    raw_lines: list[bytes] = field(default_factory=list, repr=False)
    """Every complete line's bytes (without the newline), the header's first."""

    def line_of(self, index: int) -> int:
        """File line number of ``events[index]``."""
        return index + 2

    @property
    def last_seq(self) -> int:
        return self.events[-1]["seq"] if self.events else 0

    @property
    def complete(self) -> bool:
        return bool(self.events) and self.events[-1].get("type") == END_EVENT


def _json_problem(exc: BaseException) -> str:
    if isinstance(exc, RecursionError):
        return "nested too deeply"
    return str(exc).split(":")[0] or type(exc).__name__


MAX_LINE_BYTES = 8 << 20
"""A log line is at most 8 MiB (a header with a 1 MiB map, a ``learned`` record of a
128x128 world is about 1 MiB); a longer line is refused without being read whole."""
MAX_HEADER_BYTES = MAX_LINE_BYTES


class NeverStarted(LogError):
    """The log has no complete header line (empty, or cut off while the header was written):
    the session never started and nothing the participant did is in it."""


def open_log_file(path: str | Path, max_bytes: int = MAX_LOG_BYTES):
    """A binary file object of the session log at `path`, refusing what a log never is
    (`lfdtui.study.safefile.open_regular`: a symlink, a FIFO or device, a file over
    `max_bytes`). Errors are LogError naming the path."""
    try:
        return open_regular(path, max_bytes, "a session log", LogError)
    except FileNotFoundError:
        raise LogError("no such session log", where=str(path)) from None


def _raw_lines(path: Path) -> tuple[list[bytes], bytes | None]:
    """The log's lines without their newlines, and the last line if it has none."""
    lines: list[bytes] = []
    with open_log_file(path) as handle:
        while True:
            raw = handle.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return lines, None
            if len(raw) > MAX_LINE_BYTES:
                raise LogError(f"line longer than {MAX_LINE_BYTES} bytes; not read",
                               where=f"{path}:{len(lines) + 1}")
            if not raw.endswith(b"\n"):
                return lines, raw
            lines.append(raw[:-1])


def read_log(path: str | Path) -> SessionLog:
    """Parse a session log; raise LogError naming ``file:line`` for any bad line
    (`NeverStarted` when it has no complete header line).

    A last line without a trailing newline that is not valid JSON is a half-written line:
    it is returned as ``truncated_tail`` and otherwise ignored.
    """
    path = Path(path)
    raw_lines, last = _raw_lines(path)
    if not raw_lines and not last:
        raise NeverStarted("never started: the session log is empty (no header)", where=str(path))
    tail: bytes | None = None
    missing_newline = False
    if last is not None:
        try:
            loads_strict(last.decode("utf-8"))
            missing_newline = True
            raw_lines.append(last)
        except (ValueError, RecursionError, StrictJsonError):  # UnicodeDecodeError: ValueError
            tail = last
    if not raw_lines:
        raise NeverStarted("never started: the session log has no complete header line "
                           "(half-written)", where=f"{path}:1",
                           hint="nothing was logged; lfdtui run removes it when the "
                                "participant starts again")
    records: list[dict] = []
    for number, raw in enumerate(raw_lines, start=1):
        where = f"{path}:{number}"
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise LogError(f"not UTF-8 text (byte {exc.start + 1} of the line)", where=where) from None
        if not text.strip():
            raise LogError("empty line", where=where)
        try:
            record = loads_strict(text)
        except json.JSONDecodeError as exc:
            raise LogError(f"not valid JSON: {exc.msg} at column {exc.colno}", where=where) from None
        except StrictJsonError as exc:
            raise LogError(f"not valid JSON for a log: {exc}", where=where) from None
        except (ValueError, RecursionError) as exc:  # e.g. a 5000-digit number, deep nesting
            raise LogError(f"not valid JSON: {_json_problem(exc)}", where=where) from None
        if not isinstance(record, dict):
            raise LogError(f"not a JSON object (got {type(record).__name__})", where=where)
        kind = record.get("type")
        if not isinstance(kind, str):
            raise LogError('the line has no "type" string', where=where)
        if number == 1:
            if kind != HEADER_TYPE:
                raise LogError(f'the first line is not a header (type {kind!r})', where=where,
                               hint="this is not an lfdtui session log, or its start is lost")
            try:
                check_version(record)
            except SchemaVersionError as exc:
                raise LogError(exc.message, where=where, hint=exc.hint) from None
        elif kind == HEADER_TYPE:
            raise LogError("a second header line", where=where,
                           hint="two sessions were written into one file")
        records.append(record)
    tail_text = tail.decode("utf-8", errors="replace") if tail is not None else None
    return SessionLog(path, records[0], records[1:], tail_text, tail or b"", missing_newline,
                      raw_lines)


# --------------------------------------------------------------------------- checking


@lru_cache(maxsize=1)
def log_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a log line (``$defs``: header, event)."""
    text = (resources.files("lfdtui.study") / "log_schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def _part_schema(part: str) -> dict:
    schema = dict(log_schema())
    if part != "line":
        schema = {**{k: v for k, v in schema.items() if k not in ("if", "then", "else")},
                  "$ref": f"#/$defs/{part}"}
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


def _schema_problems(record: dict, part: str) -> list[str]:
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
    problems = [f"line 1 (header): {p}" for p in _schema_problems(log.header, "header")]
    problems.extend(_name_problems(log))
    expected = 1
    previous_t: float | None = None
    for index, event in enumerate(log.events):
        line = log.line_of(index)
        problems.extend(f"line {line}: {p}" for p in _schema_problems(event, "event"))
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
                problems.append(f"line {line}: t_mono {t} is before the previous event's "
                                f"{previous_t} (the clock went backwards)")
            previous_t = t
    notes = trust_notes(log.path) + _name_notes(log)
    if log.truncated_tail is not None:
        notes.append(f"line {len(log.events) + 2}: half-written last line ignored "
                     f"({len(log.truncated_tail_bytes)} bytes)")
    if not log.complete:
        notes.append("incomplete (no end event)")
    for fn in extra_checks:
        try:
            problems.extend(fn(log))
        except Exception as exc:  # noqa: BLE001 - a hostile line must not become a traceback
            problems.append(f"line ?: the {getattr(fn, '__name__', 'extra')} check could not "
                            f"run on this log ({type(exc).__name__}: {exc}): some line is "
                            f"malformed in a way the check does not expect")
    return LogCheck(log, problems, notes)


SESSION_NAME_SHAPE = re.compile(r".+_\d{8}T\d{6}Z\.jsonl")
"""A file named like a session log (`session_file_name`): ``..._20261212T231500Z.jsonl``."""


def _misnamed(log: SessionLog) -> str | None:
    """Why the file name is not the one its header gives (`session_file_name`), or None."""
    header = log.header
    try:
        expected = session_file_name(header["participant"], header["study_name"],
                                     parse_utc(header["started_utc"]))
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


def trust_notes(path: str | Path) -> list[str]:
    """Notes when other users could have changed the log: its folder is world-writable, or it
    is another user's and world-writable (the checks still pass; the files promise less)."""
    path = Path(path)
    notes: list[str] = []
    try:
        folder, info = os.stat(path.parent), os.stat(path, follow_symlinks=False)
    except OSError:
        return notes
    if folder.st_mode & stat.S_IWOTH and not folder.st_mode & stat.S_ISVTX:
        notes.append(f"the folder {path.parent} can be written by any user (mode "
                     f"{stat.S_IMODE(folder.st_mode):o}): anyone could have planted, replaced "
                     "or removed logs there")
    elif folder.st_mode & stat.S_IWOTH:
        notes.append(f"the folder {path.parent} is shared with every user (mode "
                     f"{stat.S_IMODE(folder.st_mode):o}): anyone could have planted logs there")
    if info.st_uid != os.geteuid() and info.st_mode & stat.S_IWOTH:
        notes.append(f"the log belongs to another user (uid {info.st_uid}) and any user can "
                     f"write it (mode {stat.S_IMODE(info.st_mode):o})")
    return notes


# --------------------------------------------------------------------------- finding


def read_header(path: str | Path) -> dict | None:
    """The header record of the log at `path` (its first line), or None if it has none
    (also for a symlink, a FIFO or device, a first line over `MAX_HEADER_BYTES`)."""
    try:
        with open_log_file(path) as handle:
            first = handle.readline(MAX_HEADER_BYTES + 1)
        if not first.endswith(b"\n"):
            return None
        record = loads_strict(first.decode("utf-8"))
    except (LogError, OSError, ValueError, RecursionError):
        return None
    if isinstance(record, dict) and record.get("type") == HEADER_TYPE:
        return record
    return None


def find_sessions(sessions_dir: str | Path, participant_id: str) -> list[Path]:
    """Session logs in `sessions_dir` whose header names `participant_id`, oldest first.

    Reads only each file's first line; files that are not session logs are skipped.
    """
    folder = Path(sessions_dir)
    if not folder.is_dir():
        return []
    found = []
    for path in folder.glob("*.jsonl"):
        header = read_header(path)
        if header is not None and header.get("participant") == participant_id:
            found.append((str(header.get("started_utc", "")), path.name, path))
    return [path for _, _, path in sorted(found)]


def latest_session(sessions_dir: str | Path, participant_id: str) -> Path | None:
    """The most recently started session log of `participant_id`, or None."""
    sessions = find_sessions(sessions_dir, participant_id)
    return sessions[-1] if sessions else None
