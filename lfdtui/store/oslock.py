"""OS file locks as lfdtui uses them: ``flock`` without waiting, who holds one (from Linux's
``/proc/locks``, else a shared-lock probe), and the lock a session log's writer holds on the
log itself. Import-light, and below both the session lock (`lfdtui.store.lock`) and the log
writer (`lfdtui.store.log_writer`)."""

from __future__ import annotations

import errno
import fcntl
import os
import time
from pathlib import Path

from lfdtui.errors import LfdError

RETRY_SECONDS = 0.5
"""How long `SessionLock.acquire` retries before refusing (a `lock_holder` probe elsewhere
may hold a shared lock for a moment)."""


class SessionLocked(LfdError):
    """Another live process holds the session's lock."""


def proc_locks_holder(fd: int) -> tuple[bool, int | None] | None:
    """(held, pid) from Linux's /proc/locks for the file of `fd`; None if not available."""
    info = os.fstat(fd)
    key = f"{os.major(info.st_dev):02x}:{os.minor(info.st_dev):02x}:{info.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as handle:
            lines = handle.read().splitlines()
    except OSError:
        return None
    for line in lines:
        fields = line.split()
        if "->" in fields:  # a waiter, not a holder
            continue
        if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == key:
            return True, int(fields[4]) if fields[4].isdigit() else None
    return False, None


def flock_nb(fd: int, operation: int) -> bool:
    """flock without waiting: True if taken, False if another open file holds a conflicting
    lock (any other failure raises OSError)."""
    try:
        fcntl.flock(fd, operation | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        raise
    return True


def probe_exclusive(fd: int) -> bool:
    """Whether another open file holds an exclusive lock (takes a shared one for a moment)."""
    try:
        if not flock_nb(fd, fcntl.LOCK_SH):
            return True
    except OSError:
        return False
    fcntl.flock(fd, fcntl.LOCK_UN)
    return False


def lock_log(fd: int, path: Path) -> None:
    """Take the exclusive lock of the session log open as `fd` (`path`), kept until it is
    closed: beside the participant's lock file, so that deleting that file lets no second
    writer in. Raises `SessionLocked` naming the holder when another open file has it."""
    deadline = time.monotonic() + RETRY_SECONDS
    while True:
        try:
            if flock_nb(fd, fcntl.LOCK_EX):
                return
        except OSError as exc:
            raise LfdError(
                f"cannot lock the session log ({exc.strerror or exc})", where=str(path)
            ) from None
        if time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    found = proc_locks_holder(fd)
    pid = found[1] if found is not None else None
    raise SessionLocked(
        f"the session log is being written by another lfdtui process "
        f"(pid {pid if pid is not None else '?'}); nothing was written",
        where=str(path),
        hint="end that session first, or wait for it to end"
        + (f"; to end it now: kill {pid}" if pid is not None else ""),
    )


def still_names(path: Path, fd: int) -> bool:
    """Whether `path` (not followed) still names the file open as `fd` (a releasing holder
    unlinks a lock file; a log could be replaced while it is opened)."""
    try:
        named = os.stat(path, follow_symlinks=False)
    except OSError:
        return False
    mine = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (mine.st_dev, mine.st_ino)
