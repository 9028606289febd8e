"""One writer per session: an exclusive OS lock held for the whole life of a session.

Every process that writes a participant's session log (``lfdtui run``, ``resume``,
``simulate``, each browser tab of ``lfdtui serve``) first takes ``sessions/<ID>.lock`` with
``flock(LOCK_EX | LOCK_NB)`` and keeps it until the session is closed; its log writer also
locks the log file itself (`lock_log`), so a deleted lock file lets no second writer in. A
lock belongs to the open file, so it dies with its process: a crashed app or one whose SSH
link dropped (once sshd has ended it) blocks nobody. The lock file holds a JSON line naming the
holder (pid, host, since when, command), for the refusal message and for monitors; it is removed on
a clean release and left (naming the last holder) after a crash.

`lock_holder` / `log_lock_holder` answer "is this session being written now, and by whom?"
without taking or creating anything (on Linux from ``/proc/locks``; elsewhere with a
shared-lock probe).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import stat
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from lfdtui.errors import LfdError
from lfdtui.store.oslock import (
    RETRY_SECONDS,
    SessionLocked,
    flock_nb,
    probe_exclusive,
    proc_locks_holder,
    still_names,
)
from lfdtui.store.safefile import MAX_LOCK_BYTES, loads_strict
from lfdtui.study.ids import check_participant_id
from lfdtui.textfile import write_all

LOCK_SUFFIX = ".lock"


def lock_path(sessions_dir: str | Path, participant: str) -> Path:
    """``sessions_dir/<participant>.lock``: the lock of every session log of `participant`."""
    return Path(sessions_dir) / f"{check_participant_id(participant)}{LOCK_SUFFIX}"


@dataclass(frozen=True)
class LockHolder:
    """Who holds (or last held) a session lock.

    `held` is the OS's answer (True: a live process holds the lock now). `pid`, `host`,
    `since_utc` and `command` come from the lock file (None when unknown); after a crash
    they name the last holder while `held` is False.
    """

    path: Path
    held: bool
    pid: int | None = None
    host: str | None = None
    since_utc: str | None = None
    command: str | None = None

    @property
    def on_this_host(self) -> bool:
        return self.host == socket.gethostname()

    @property
    def process_alive(self) -> bool | None:
        """Whether the named holder process exists (None when it runs on another host or
        the pid is unknown)."""
        if self.held:
            return True
        if self.pid is None or not self.on_this_host:
            return None
        return _pid_exists(self.pid)

    def describe(self) -> str:
        """``pid 1234 on lab-pc since 2026-12-16T17:40:00.000Z (lfdtui resume P07)``."""
        text = f"pid {self.pid if self.pid is not None else '?'} on {self.host or '?'}"
        if self.since_utc:
            text += f" since {self.since_utc}"
        if self.command:
            text += f" ({self.command})"
        return text


def _pid_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OSError, OverflowError):
        return False
    return True


def _read_info(fd: int) -> dict:
    try:
        data = os.pread(fd, MAX_LOCK_BYTES + 1, 0)  # a longer holder line is read as unknown
        info = loads_strict(data.decode("utf-8")) if len(data) <= MAX_LOCK_BYTES else {}
    except (OSError, ValueError, RecursionError):
        return {}
    return info if isinstance(info, dict) else {}


def _holder(path: Path, held: bool, info: dict, pid: int | None = None) -> LockHolder:
    def text(key: str) -> str | None:
        value = info.get(key)
        return value if isinstance(value, str) else None

    named = info.get("pid")
    if not isinstance(named, int) or isinstance(named, bool):
        named = None
    return LockHolder(
        path,
        held,
        pid if pid is not None else named,
        text("host"),
        text("since_utc"),
        text("command"),
    )


def _open_existing(path: Path) -> int | None:
    """A read-only fd of the regular file `path` (no symlinks, no FIFOs), or None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    return fd


def lock_holder(sessions_dir: str | Path, participant: str) -> LockHolder | None:
    """Who holds the session lock of `participant` in `sessions_dir`; None when there is no
    lock file (never locked, or released cleanly). Read-only: creates and takes nothing."""
    path = lock_path(sessions_dir, participant)
    fd = _open_existing(path)
    if fd is None:
        return None
    try:
        info = _read_info(fd)
        found = proc_locks_holder(fd)
        if found is not None:
            held, pid = found
            return _holder(path, held, info, pid if held else None)
        return _holder(path, probe_exclusive(fd), info)
    finally:
        os.close(fd)


def log_lock_holder(log_path: str | Path) -> LockHolder | None:
    """`lock_holder` for the session a log belongs to (its header's participant, else the
    part of the file name before the first ``_``); when that lock file is gone or not held,
    the log's own lock (`lock_log`) is asked. None when neither exists or the log is
    unreadable."""
    log_path = Path(log_path)
    from lfdtui.store.log_reader import read_header

    header = read_header(log_path)
    participant = header.get("participant") if header else None
    if not isinstance(participant, str):
        participant = log_path.name.split("_", 1)[0]
    try:
        holder = lock_holder(log_path.parent, participant)
    except LfdError:
        holder = None
    if holder is not None and holder.held:
        return holder
    return _log_writer(log_path) or holder


def _log_writer(log_path: Path) -> LockHolder | None:
    """The process holding the lock of the log itself, or None."""
    fd = _open_existing(log_path)
    if fd is None:
        return None
    try:
        found = proc_locks_holder(fd)
        held, pid = found if found is not None else (probe_exclusive(fd), None)
    finally:
        os.close(fd)
    return LockHolder(log_path, True, pid) if held else None


class SessionLock:
    """The exclusive lock of one participant's sessions, held until `release`."""

    def __init__(self, path: Path, fd: int):
        self.path = path
        self._fd: int | None = fd

    @classmethod
    def acquire(
        cls, sessions_dir: str | Path, participant: str, command: str | None = None
    ) -> SessionLock:
        """Take the lock of `participant`'s sessions in `sessions_dir` (which must exist).

        Raises `SessionLocked` naming the holder (pid, host, since when) when another live
        process has it, LfdError when the lock file cannot be created (naming it).
        """
        path = lock_path(sessions_dir, participant)
        deadline = time.monotonic() + RETRY_SECONDS
        while True:
            fd = _open_for_lock(path)
            if _try_lock(fd):
                if still_names(path, fd):
                    _write_info(fd, participant, command)
                    return cls(path, fd)
                os.close(fd)  # a releasing holder removed the file: lock the new one
                continue
            if time.monotonic() >= deadline:
                holder = _holder(path, True, _read_info(fd))
                os.close(fd)
                raise _refusal(participant, holder)
            os.close(fd)
            time.sleep(0.05)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Remove the lock file (it still names this process) and drop the lock."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if still_names(self.path, fd):
                self.path.unlink()
        except OSError:
            pass  # a read-only folder: the file stays, the lock itself goes with the fd
        finally:
            os.close(fd)

    def __enter__(self) -> SessionLock:
        return self

    def __exit__(self, *exc_info) -> None:
        self.release()


def _open_for_lock(path: Path) -> int:
    try:
        fd = os.open(
            path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o600
        )
    except OSError as exc:
        raise LfdError(
            f"cannot create the session lock ({exc.strerror or exc})",
            where=str(path),
            hint="the lock file must be a regular file in a writable sessions "
            "folder (a symlink is refused)",
        ) from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise LfdError(
            "the session lock is not a regular file",
            where=str(path),
            hint="remove it; only lfdtui should create files in the sessions folder",
        )
    return fd


def _try_lock(fd: int) -> bool:
    try:
        return flock_nb(fd, fcntl.LOCK_EX)
    except OSError as exc:
        os.close(fd)
        raise LfdError(f"cannot lock the session ({exc.strerror or exc})") from None


def _write_info(fd: int, participant: str, command: str | None) -> None:
    from lfdtui.store.log import format_utc, utc_now

    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "since_utc": format_utc(utc_now()),
        "command": command or " ".join(["lfdtui", *sys.argv[1:]])[:200],
        "participant": participant,
    }
    try:
        os.ftruncate(fd, 0)
        write_all(fd, (json.dumps(info) + "\n").encode("utf-8"))
    except OSError:
        pass  # the lock holds without its description (e.g. a full disk)


def _refusal(participant: str, holder: LockHolder) -> SessionLocked:
    hint = (
        "end that session first (it keeps its log resumable), or wait for it to end. "
        "A process that is gone holds no lock: after a dropped SSH link the app ends as "
        "soon as sshd notices (ClientAliveInterval), then resume again"
    )
    if holder.on_this_host and holder.pid is not None:
        hint += f"; to end it now: kill {holder.pid}"
    return SessionLocked(
        f"participant {participant}'s session is in use by another lfdtui "
        f"process: {holder.describe()}; nothing was written",
        where=str(holder.path),
        hint=hint,
    )
