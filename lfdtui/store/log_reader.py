"""Reading a session log back (the format: `lfdtui.store.log`): every line parsed strictly,
a half-written last line set aside as the ``truncated_tail``, sizes capped; and finding a
participant's logs in a sessions folder by their headers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from lfdtui.store.log import END_EVENT, LogError
from lfdtui.store.safefile import MAX_LOG_BYTES, StrictJsonError, loads_strict, open_regular
from lfdtui.study.schema import SchemaVersionError, check_version
from lfdtui.study.vocab import HEADER_TYPE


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
    (`lfdtui.store.safefile.open_regular`: a symlink, a FIFO or device, a file over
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
                raise LogError(
                    f"line longer than {MAX_LINE_BYTES} bytes; not read",
                    where=f"{path}:{len(lines) + 1}",
                )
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
        raise NeverStarted(
            "never started: the session log has no complete header line (half-written)",
            where=f"{path}:1",
            hint="nothing was logged; lfdtui run removes it when the participant starts again",
        )
    records: list[dict] = []
    for number, raw in enumerate(raw_lines, start=1):
        where = f"{path}:{number}"
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise LogError(
                f"not UTF-8 text (byte {exc.start + 1} of the line)", where=where
            ) from None
        if not text.strip():
            raise LogError("empty line", where=where)
        try:
            record = loads_strict(text)
        except json.JSONDecodeError as exc:
            raise LogError(
                f"not valid JSON: {exc.msg} at column {exc.colno}", where=where
            ) from None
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
                raise LogError(
                    f"the first line is not a header (type {kind!r})",
                    where=where,
                    hint="this is not an lfdtui session log, or its start is lost",
                )
            try:
                check_version(record)
            except SchemaVersionError as exc:
                raise LogError(exc.message, where=where, hint=exc.hint) from None
        elif kind == HEADER_TYPE:
            raise LogError(
                "a second header line", where=where, hint="two sessions were written into one file"
            )
        records.append(record)
    tail_text = tail.decode("utf-8", errors="replace") if tail is not None else None
    return SessionLog(
        path, records[0], records[1:], tail_text, tail or b"", missing_newline, raw_lines
    )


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
