"""Reading the files of a sessions folder, which someone else may have replaced.

Every file lfdtui reads from a sessions folder (session logs, the ledger, the links file,
lock files) is opened here: never through a symbolic link (it could point anywhere), never
blocking (a FIFO would hang the command for ever), only when it is a regular file (checked on
the open file, so it cannot be swapped in between), and never beyond a size cap of its kind
(``/dev/zero`` or a 10 GB file must not fill the memory). JSON read from these files is parsed
strictly: ``NaN``, ``Infinity``, a number out of the float range (``1e400``) and a key given
twice in one object are errors, not silently a NaN, an infinity or the last value.
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
from pathlib import Path
from typing import Any, BinaryIO

from lfdtui.errors import LfdError

MAX_LOG_BYTES = 256 << 20
"""A session log is at most 256 MiB (a session on the default map is about 100 KiB)."""
MAX_LEDGER_BYTES = 32 << 20
"""The condition-assignment ledger is at most 32 MiB (a record is about 250 bytes: over
100 000 sessions)."""
MAX_LINKS_BYTES = 32 << 20
"""The links file is at most 32 MiB (a link is about 200 bytes: over 100 000 links)."""
MAX_LOCK_BYTES = 4096
"""A session lock file's holder line is at most 4 KiB (lfdtui writes about 200 bytes)."""

_OPEN_FLAGS = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)


def open_regular(
    path: str | Path, max_bytes: int, what: str, error: type[LfdError] = LfdError
) -> BinaryIO:
    """A binary file object of the regular file `path` (no link followed, no blocking), if it
    is at most `max_bytes` long; else `error` naming the path and, for size, the cap.
    `what` names the kind of file ("a session log"). A missing file is FileNotFoundError."""
    where = str(path)
    try:
        fd = os.open(path, _OPEN_FLAGS)
    except FileNotFoundError:
        raise
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise error(
                f"is a symbolic link; {what} is never read through a link",
                where=where,
                hint="copy the file itself into the folder",
            ) from None
        raise error(f"cannot read {what}: {exc.strerror or exc}", where=where) from None
    except ValueError as exc:  # a NUL in the name
        raise error(f"cannot read {what}: {exc}", where=where) from None
    info = os.fstat(fd)
    problem = None
    if not stat.S_ISREG(info.st_mode):
        problem = f"is not a regular file (a pipe, device or folder is never {what})"
    elif info.st_size > max_bytes:
        problem = f"is {info.st_size} bytes; {what} is at most {max_bytes} bytes"
    if problem:
        os.close(fd)
        raise error(problem, where=where)
    return os.fdopen(fd, "rb")


def read_regular(
    path: str | Path, max_bytes: int, what: str, error: type[LfdError] = LfdError
) -> bytes | None:
    """The bytes of `path` as `open_regular` allows them, or None when it does not exist. A
    file that grows past `max_bytes` while it is read is refused too."""
    try:
        handle = open_regular(path, max_bytes, what, error)
    except FileNotFoundError:
        return None
    with handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"cannot read {what}: {exc.strerror or exc}", where=str(path)) from None
    if len(data) > max_bytes:
        raise error(
            f"grew past {max_bytes} bytes while it was read; {what} is at most {max_bytes} bytes",
            where=str(path),
        )
    return data


class StrictJsonError(ValueError):
    """JSON that `loads_strict` refuses (a non-finite number, a repeated key)."""


def _constant(name: str) -> Any:
    raise StrictJsonError(f"{name} is not a JSON number")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise StrictJsonError(f"the number {text[:40]} is out of range")
    return value


def _object(pairs: list[tuple[str, Any]]) -> dict:
    record = dict(pairs)
    if len(record) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise StrictJsonError(f"the key {key[:40]!r} appears twice in one object")
            seen.add(key)
    return record


def loads_strict(text: str | bytes) -> Any:
    """`json.loads` that refuses ``NaN``, ``Infinity``, ``-Infinity``, numbers beyond the
    float range and repeated keys (`StrictJsonError`, a ValueError)."""
    return json.loads(
        text, parse_constant=_constant, parse_float=_finite, object_pairs_hook=_object
    )
