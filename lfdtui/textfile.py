"""Reading a user's text file (map, study, demonstrations) with errors that name it."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from lfdtui.errors import LfdError


def read_text_file(
    path: str | Path,
    max_bytes: int,
    error: type[LfdError],
    what: str,
    missing: str = "no such file",
    missing_hint: str | None = None,
) -> str:
    """The UTF-8 text of a regular file of at most `max_bytes` bytes.

    Any problem raises `error` located at the path: missing (`missing`, `missing_hint`), a
    folder, not a regular file (/dev/zero, a pipe: reading could block or never end), too
    large, unreadable or not UTF-8. `what` names the kind of file ("a map").
    """
    where = str(path)
    try:
        info = Path(path).stat()
    except (FileNotFoundError, NotADirectoryError):
        raise error(missing, where=where, hint=missing_hint) from None
    except (OSError, ValueError) as exc:  # a name too long, a symlink loop, a NUL in the name
        raise error(
            f"cannot read the file: {getattr(exc, 'strerror', None) or exc}", where=where
        ) from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"is a folder, not {what}", where=where)
    if not stat.S_ISREG(info.st_mode):
        raise error("is not a regular file", where=where, hint=f"give the path of {what}")
    if info.st_size > max_bytes:
        raise error(
            f"the file is {info.st_size} bytes; {what} is at most {max_bytes} bytes", where=where
        )
    try:
        return Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"not a UTF-8 text file (byte {exc.start})", where=where) from None
    except OSError as exc:
        raise error(f"cannot read the file: {exc.strerror}", where=where) from None


def write_all(fd: int, data: bytes) -> None:
    """os.write until all of `data` is written; a zero-length write is a full disk (ENOSPC)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        if written <= 0:
            raise OSError(28, "no space left on device (short write)")
        view = view[written:]
