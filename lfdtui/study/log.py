"""The session log: one JSON-lines file per session, and the truth about it.

Line 1 is the header ``{"type": "header", "schema": 1, ...}`` (versions, the effective study
configuration and its SHA-256, the map text and its SHA-256, seed, participant, condition,
terminal size, start time). Every later line is an event::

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
import os
import platform
import re
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterable

from lfdtui.errors import LfdError
from lfdtui.textfile import write_all
from lfdtui.study.ids import check_participant_id

LOG_SCHEMA_VERSION = 2
RESERVED_KEYS = ("type", "seq", "t_utc", "t_mono")
END_EVENT = "end"
FILE_NAME_PART = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")
"""What a study name must look like to be part of a log's file name (as a participant id)."""


class LogError(LfdError):
    """A session log is unreadable or malformed."""


# --------------------------------------------------------------------------- time and names


def utc_now() -> datetime:
    return datetime.now(timezone.utc)


def format_utc(moment: datetime) -> str:
    """ISO-8601 UTC with milliseconds and ``Z``: ``2026-12-12T23:15:00.123Z``.

    A naive datetime is taken to be UTC already.
    """
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=timezone.utc)
    return moment.astimezone(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def parse_utc(text: str) -> datetime:
    """Inverse of `format_utc` (accepts any ISO-8601 time; naive means UTC)."""
    moment = datetime.fromisoformat(text.replace("Z", "+00:00"))
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=timezone.utc)
    return moment.astimezone(timezone.utc)


def session_file_name(participant_id: str, study_name: str, started_utc: datetime) -> str:
    """``P01_default_20261212T231500Z.jsonl`` (PsychoPy-style participant_study_time)."""
    check_participant_id(participant_id)
    if not isinstance(study_name, str) or not FILE_NAME_PART.fullmatch(study_name):
        raise LfdError(f"study name {study_name!r} cannot be used in a file name",
                       hint="use 1-64 letters, digits, '-' or '_', not starting with '-'")
    if started_utc.tzinfo is None:
        started_utc = started_utc.replace(tzinfo=timezone.utc)
    stamp = started_utc.astimezone(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return f"{participant_id}_{study_name}_{stamp}.jsonl"


# --------------------------------------------------------------------------- header


def versions() -> dict[str, str]:
    import numpy

    import lfdtui
    return {"lfdtui": lfdtui.__version__, "python": platform.python_version(),
            "numpy": numpy.__version__}


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def make_header(participant: str, study: Any, condition: str, seed: int, map_text: str,
                terminal_size: tuple[int, int] | None = None,
                started_utc: datetime | None = None, study_sha256: str | None = None,
                map_sha256: str | None = None, **extra: Any) -> dict:
    """The header fields for `SessionWriter.create` (without ``type``/``schema``).

    `study` is a `StudyConfig` (its ``to_dict()`` and ``sha256`` are used) or a dict as
    produced by ``StudyConfig.to_dict()`` (its ``sha256``, or `study_sha256`, is used).
    Fills in ``versions`` (lfdtui, python, numpy), ``started_utc`` (now, unless given),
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
    header = {
        "participant": participant,
        "study_name": study_dict["name"],
        "study": study_dict,
        "study_sha256": study_sha,
        "map_text": map_text,
        "map_sha256": sha256_text(map_text),
        "seed": int(seed),
        "condition": condition,
        "terminal_size": list(terminal_size) if terminal_size is not None else None,
        "started_utc": format_utc(started_utc or utc_now()),
        "versions": versions(),
    }
    for key in extra:
        if key in header or key in ("type", "schema"):
            raise ValueError(f"extra header key {key!r} clashes with a standard header field")
    header.update(extra)
    return header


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


class SessionWriter:
    """Appends events to one session log, durably (see the module docstring).

    Use `create` for a new session and `reopen` to resume one; `append` returns the event
    exactly as written. After a failed write the writer refuses further appends.
    """

    def __init__(self, path: Path, fd: int, header: dict, last_seq: int, t_offset: float,
                 size: int):
        self.path = Path(path)
        self.header = header
        self._fd: int | None = fd
        self._seq = last_seq
        self._t_offset = t_offset
        self._t_origin = time.monotonic()
        self._last_t_mono = t_offset
        self._size = size
        self._failed: str | None = None

    # -- construction

    @classmethod
    def create(cls, sessions_dir: Path, header: dict) -> "SessionWriter":
        """Create a new session file in `sessions_dir` (created if needed) and write the header.

        The file name comes from the header's ``participant``, ``study_name`` and
        ``started_utc`` (see `session_file_name`); an existing file is never overwritten
        (LfdError). The header is checked against the log schema (ValueError if invalid).
        """
        sessions_dir = Path(sessions_dir)
        record = {"type": "header", "schema": LOG_SCHEMA_VERSION, **header}
        record["type"], record["schema"] = "header", LOG_SCHEMA_VERSION
        if isinstance(record.get("participant"), str):
            check_participant_id(record["participant"])
        problems = _schema_problems(record, "header")
        if problems:
            raise ValueError("invalid session header: " + "; ".join(problems))
        name = session_file_name(record["participant"], record["study_name"],
                                 parse_utc(record["started_utc"]))
        line = encode_line(record)
        try:
            sessions_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise LfdError(f"cannot create the sessions folder: {exc.strerror}",
                           where=str(sessions_dir)) from None
        path = sessions_dir / name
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
            write_all(fd, line)
            os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            try:
                path.unlink()
            except OSError:
                pass
            raise LfdError(f"cannot write the session log: {exc.strerror}; no session was started",
                           where=str(path), hint="check the free disk space and permissions") from None
        _fsync_dir(sessions_dir)
        return cls(path, fd, record, last_seq=0, t_offset=0.0, size=len(line))

    @classmethod
    def reopen(cls, path: Path, last_seq: int) -> "SessionWriter":
        """Reopen a session log to append to it (resume).

        `last_seq` must be the seq of the log's last complete event (0 if it has only the
        header); a half-written last line is cut off first. ``t_mono`` continues from the
        last event's value.
        """
        path = Path(path)
        log = read_log(path)
        actual = log.events[-1]["seq"] if log.events else 0
        if actual != last_seq:
            raise LfdError(f"the log's last event has seq {actual}, not {last_seq}",
                           where=str(path), hint="read the log again before resuming")
        t_offset = 0.0
        if log.events and isinstance(log.events[-1].get("t_mono"), (int, float)):
            t_offset = float(log.events[-1]["t_mono"])
        try:
            fd = os.open(path, os.O_RDWR | os.O_APPEND)
        except OSError as exc:
            raise LfdError(f"cannot open the session log for writing: {exc.strerror}",
                           where=str(path)) from None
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
        return cls(path, fd, log.header, last_seq=actual, t_offset=t_offset, size=size)

    # -- writing

    @property
    def seq(self) -> int:
        """The seq of the last event written (0: header only)."""
        return self._seq

    def t_mono(self) -> float:
        """Seconds since the session started, as the next event would be stamped."""
        return self._t_offset + (time.monotonic() - self._t_origin)

    def append(self, event_type: str, data: dict | None = None) -> dict:
        """Write one event durably and return it."""
        if self._fd is None:
            raise LfdError("the session log is closed", where=str(self.path))
        if self._failed:
            raise LfdError(self._failed, where=str(self.path))
        if not isinstance(event_type, str) or not event_type or event_type == "header":
            raise ValueError(f"invalid event type {event_type!r}")
        data = data or {}
        clash = [k for k in RESERVED_KEYS if k in data]
        if clash:
            raise ValueError(f"event data may not set {', '.join(clash)}")
        t_mono = max(self.t_mono(), self._last_t_mono)
        event = {"type": event_type, "seq": self._seq + 1, "t_utc": format_utc(utc_now()),
                 "t_mono": round(t_mono, 6), **data}
        line = encode_line(event)
        try:
            write_all(self._fd, line)
            os.fsync(self._fd)
        except OSError as exc:
            kept = (f"everything up to event {self._seq} is kept" if self._seq
                    else "the header is kept")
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
        self._last_t_mono = event["t_mono"]
        return event

    def close(self) -> None:
        if self._fd is not None:
            try:
                os.close(self._fd)
            finally:
                self._fd = None

    def __enter__(self) -> "SessionWriter":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - safety net only
        try:
            self.close()
        except Exception:
            pass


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


def read_log(path: str | Path) -> SessionLog:
    """Parse a session log; raise LogError naming ``file:line`` for any bad line.

    A last line without a trailing newline that is not valid JSON is a half-written line:
    it is returned as ``truncated_tail`` and otherwise ignored.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise LogError("no such session log", where=str(path)) from None
    except OSError as exc:
        raise LogError(f"cannot read the session log: {exc.strerror}", where=str(path)) from None
    if not data:
        raise LogError("the session log is empty (no header)", where=str(path))
    raw_lines = data.split(b"\n")
    tail: bytes | None = None
    missing_newline = False
    if raw_lines[-1] == b"":
        raw_lines.pop()
    else:
        last = raw_lines[-1]
        try:
            json.loads(last.decode("utf-8"))
            missing_newline = True
        except (ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
            tail = raw_lines.pop()
    if not raw_lines:
        raise LogError("the session log has no complete header line (half-written)",
                       where=f"{path}:1", hint="the session never started; delete the file")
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
            record = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LogError(f"not valid JSON: {exc.msg} at column {exc.colno}", where=where) from None
        except (ValueError, RecursionError) as exc:  # e.g. a 5000-digit number, deep nesting
            raise LogError(f"not valid JSON: {_json_problem(exc)}", where=where) from None
        if not isinstance(record, dict):
            raise LogError(f"not a JSON object (got {type(record).__name__})", where=where)
        kind = record.get("type")
        if not isinstance(kind, str):
            raise LogError('the line has no "type" string', where=where)
        if number == 1:
            if kind != "header":
                raise LogError(f'the first line is not a header (type {kind!r})', where=where,
                               hint="this is not an lfdtui session log, or its start is lost")
            schema = record.get("schema")
            if not isinstance(schema, int) or isinstance(schema, bool):
                raise LogError('the header has no integer "schema" version', where=where)
            if schema > LOG_SCHEMA_VERSION:
                raise LogError(f"written with log schema {schema}; this lfdtui reads up to "
                               f"{LOG_SCHEMA_VERSION}", where=where, hint="upgrade lfdtui")
        elif kind == "header":
            raise LogError("a second header line", where=where,
                           hint="two sessions were written into one file")
        records.append(record)
    tail_text = tail.decode("utf-8", errors="replace") if tail is not None else None
    return SessionLog(path, records[0], records[1:], tail_text, tail or b"", missing_newline)


# --------------------------------------------------------------------------- checking


@lru_cache(maxsize=1)
def log_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a log line (``$defs``: header, event)."""
    text = (resources.files("lfdtui.study") / "log_schema.json").read_text(encoding="utf-8")
    return json.loads(text)


@lru_cache(maxsize=2)
def _validator(part: str):
    import jsonschema

    schema = dict(log_schema())
    if part != "line":
        schema = {**{k: v for k, v in schema.items() if k not in ("if", "then", "else")},
                  "$ref": f"#/$defs/{part}"}
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _schema_problems(record: dict, part: str) -> list[str]:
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
    notes = []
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


# --------------------------------------------------------------------------- finding


def _read_header(path: Path) -> dict | None:
    try:
        with open(path, "rb") as handle:
            first = handle.readline()
        record = json.loads(first.decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if isinstance(record, dict) and record.get("type") == "header":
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
        header = _read_header(path)
        if header is not None and header.get("participant") == participant_id:
            found.append((str(header.get("started_utc", "")), path.name, path))
    return [path for _, _, path in sorted(found)]


def latest_session(sessions_dir: str | Path, participant_id: str) -> Path | None:
    """The most recently started session log of `participant_id`, or None."""
    sessions = find_sessions(sessions_dir, participant_id)
    return sessions[-1] if sessions else None
