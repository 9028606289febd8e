"""Writing a session log (the format: `lfdtui.store.log`), durably.

Files are created exclusively (never overwritten) with mode 0600; every line is written with
a single ``os.write`` and then ``os.fsync``-ed before `SessionWriter.append` returns, so a
killed process loses at most the line being written. Such a half-written last line (no
trailing newline, not valid JSON) is reported by `lfdtui.store.log_reader.read_log` as
``truncated_tail`` and ignored; `SessionWriter.reopen` removes it before appending. A log
written in one go (a simulated session) is written whole and renamed into place
(`write_whole_log`).
"""

from __future__ import annotations

import json
import math
import os
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.store.chain import Chain, chain_of_header
from lfdtui.store.log import (
    RESERVED_KEYS,
    format_utc,
    log_file_name,
    partial_log_name,
    utc_now,
)
from lfdtui.store.log_check import schema_problems
from lfdtui.store.log_reader import MAX_LINE_BYTES, SessionLog, read_log
from lfdtui.store.oslock import lock_log, still_names
from lfdtui.store.safefile import MAX_LOG_BYTES
from lfdtui.study.ids import check_participant_id
from lfdtui.study.schema import current_header, is_chained
from lfdtui.study.vocab import HEADER_TYPE
from lfdtui.textfile import write_all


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
    text = json.dumps(
        record, ensure_ascii=False, separators=(",", ":"), allow_nan=False, default=_json_default
    )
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


class SessionWriter:
    """Appends events to one session log, durably (see the module docstring).

    Use `create` for a new session and `reopen` to resume one; `append` returns the event
    exactly as written. After a failed write the writer refuses further appends.
    """

    def __init__(
        self,
        path: Path,
        fd: int | None,
        header: dict,
        last_seq: int,
        t_offset: float,
        size: int,
        chain: Chain | None = None,
        lines: int = 1,
        last_digest: str | None = None,
        clock: Callable[[], float] | None = None,
    ):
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
    def create(
        cls,
        sessions_dir: Path,
        header: dict,
        clock: Callable[[], float] | None = None,
        write_once: bool = False,
    ) -> SessionWriter:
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
        problems = schema_problems(record, "header")
        if problems:
            raise ValueError("invalid session header: " + "; ".join(problems))
        name = log_file_name(record)
        line = encode_line(record)
        too_long = _unreadable(line, 0)
        if too_long:
            raise LfdError(
                f"the session header would be {too_long}; no session was started",
                where=str(Path(sessions_dir) / name),
                hint="use a smaller map and study file",
            )
        try:
            sessions_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise LfdError(
                f"cannot create the sessions folder: {exc.strerror}", where=str(sessions_dir)
            ) from None
        path = sessions_dir / name
        if write_once:
            writer = cls(
                path,
                None,
                record,
                last_seq=0,
                t_offset=0.0,
                size=len(line),
                chain=chain,
                last_digest=chain.digest(line[:-1]),
                clock=clock,
            )
            writer._pending = [line]
            return writer
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o600)
        except FileExistsError:
            raise LfdError(
                "a session log with this name already exists; it is never overwritten",
                where=str(path),
                hint="start again in a second (the name has the start time), "
                "or resume that session",
            ) from None
        except OSError as exc:
            raise LfdError(
                f"cannot create the session log: {exc.strerror}", where=str(path)
            ) from None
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
            raise LfdError(
                f"cannot write the session log: {getattr(exc, 'strerror', exc)}; "
                "no session was started",
                where=str(path),
                hint="check the free disk space and permissions",
            ) from None
        _fsync_dir(sessions_dir)
        return cls(
            path,
            fd,
            record,
            last_seq=0,
            t_offset=0.0,
            size=len(line),
            chain=chain,
            last_digest=chain.digest(line[:-1]),
            clock=clock,
        )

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
                raise LfdError(
                    "the session log was replaced while it was opened",
                    where=str(path),
                    hint="resume again",
                )
        except LfdError:
            os.close(fd)
            raise
        actual = log.events[-1]["seq"] if log.events else 0
        if actual != last_seq:
            os.close(fd)
            raise LfdError(
                f"the log's last event has seq {actual}, not {last_seq}",
                where=str(path),
                hint="read the log again before resuming",
            )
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
            raise LfdError(
                f"cannot repair the end of the session log: {exc.strerror}", where=str(path)
            ) from None
        chain, digest = _chain_to_continue(log)
        return cls(
            path,
            fd,
            log.header,
            last_seq=actual,
            t_offset=t_offset,
            size=size,
            chain=chain,
            lines=len(log.raw_lines),
            last_digest=chain.digest(log.raw_lines[-1]) if chain else digest,
        )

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
        event = {
            "type": event_type,
            "seq": self._seq + 1,
            "t_utc": format_utc(utc_now()),
            "t_mono": round(t_mono, 6),
            **data,
        }
        if self.chain is not None:
            event["prev"] = self.last_digest
        line = encode_line(event)
        too_long = _unreadable(line, self._size)
        if too_long:
            kept = (
                f"everything up to event {self._seq} is kept" if self._seq else "the header is kept"
            )
            self._failed = (
                f"the session stopped safely: its {event_type} record would be "
                f"{too_long}, so it was not written; {kept}"
            )
            raise LfdError(
                self._failed,
                where=str(self.path),
                hint="use a smaller map (lfdtui study check shows the bound)",
            )
        try:
            if self._pending is not None:
                self._pending.append(line)
            else:
                assert self._fd is not None, "(a writer without pending lines writes its file)"
                write_all(self._fd, line)
                os.fsync(self._fd)
        except OSError as exc:
            kept = (
                f"everything up to event {self._seq} is kept" if self._seq else "the header is kept"
            )
            assert self._fd is not None  # (only writing to the file fails)
            try:  # never leave a partial line behind
                os.ftruncate(self._fd, self._size)
                os.fsync(self._fd)
            except OSError:
                kept += " (the last line may be half-written; it will be ignored)"
            self._failed = (
                f"the session stopped safely: the log could not be written "
                f"({exc.strerror or exc}); {kept}"
            )
            raise LfdError(
                self._failed,
                where=str(self.path),
                hint="fix the problem (e.g. free disk space), then resume the session",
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
        raise LfdError(
            f"cannot open the session log for writing: {exc.strerror}", where=str(path)
        ) from None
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
        return (
            f"past {MAX_LOG_BYTES} bytes of log ({size} written); the log reader takes "
            f"at most {MAX_LOG_BYTES}"
        )
    return None


def write_whole_log(path: Path, data: bytes) -> None:
    """Write a whole log at once, atomically: into `partial_log_name`, one fsync, renamed to
    `path` (never over an existing file), the folder fsynced. LfdError if it cannot be."""
    partial = partial_log_name(path)
    try:
        partial.unlink(missing_ok=True)  # a killed run's; never written through
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        try:
            write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.link(partial, path)  # fails if `path` exists: a log is never overwritten
        os.unlink(partial)
    except OSError as exc:
        raise LfdError(
            f"cannot write the session log: {exc.strerror or exc}",
            where=str(path),
            hint="check the free disk space and permissions",
        ) from None
    _fsync_dir(path.parent)


def _chain_to_continue(log: SessionLog) -> tuple[Chain | None, str | None]:
    """The chain to append to `log` with (None for a schema-1 log: no chain, and no digest);
    LfdError when a schema-2 log's chain cannot be continued here (e.g. the key is missing)."""
    if not is_chained(log.header):
        return None, None
    chain, why = chain_of_header(log.header)
    if chain is None:
        raise LfdError(
            f"cannot continue the log's hash chain: {why}",
            where=str(log.path),
            hint="resume with the same LFDTUI_LOG_KEY the session started with",
        )
    return chain, None
