"""Whether a sessions folder can hold session logs and be trusted with them: only this user
can change it (`check_folder_trusted`), logs can be written there (`check_folder_writable`),
and notes when other users could have changed a log already there (`trust_notes`).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from lfdtui.errors import LfdError
from lfdtui.textfile import write_all

WRITE_CHECK_BYTES = 128 * 1024
"""`check_folder_writable` writes (and syncs) this much: about one and a half complete logs
of the default study, so a folder that cannot hold a session is refused before it starts."""


def check_folder_writable(
    folder: Path, refused: str = "no session was started", reserve: int = WRITE_CHECK_BYTES
) -> None:
    """Raise LfdError (naming `folder`) unless session logs can be written in it.

    Creates the folder (mode 0700) if needed, then writes `reserve` bytes to a hidden
    temporary file there, syncs and removes it: a read-only folder, a full disk or a quota
    is found here, before a session starts (or resumes) and before the ledger records it.
    `refused` says what was not done, for the message.
    """
    folder = Path(folder)
    hint = (
        f"make {folder} writable and free disk space there, or use another sessions "
        "folder (--sessions)"
    )
    if folder.exists() and not folder.is_dir():
        raise LfdError(
            f"the sessions folder is not a folder; {refused}",
            where=str(folder),
            hint="give a folder (or a path that does not exist yet) to --sessions",
        )
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as exc:
        raise LfdError(
            f"cannot create the sessions folder ({exc.strerror}); {refused}",
            where=str(folder),
            hint=hint,
        ) from None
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
        raise LfdError(
            f"cannot write session logs in this folder ({exc.strerror or exc}); {refused}",
            where=str(folder),
            hint=hint,
        ) from None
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
        raise LfdError(
            f"cannot inspect the sessions folder ({exc.strerror}); {refused}", where=str(folder)
        ) from None
    problem = None
    if info.st_uid != os.geteuid():
        problem = f"is owned by another user (uid {info.st_uid}, not {os.geteuid()})"
    elif info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        problem = (
            f"can be written by other users (mode {stat.S_IMODE(info.st_mode):o}), "
            "who could plant or replace session logs"
        )
    if problem:
        raise LfdError(
            f"the sessions folder {problem}; {refused}",
            where=str(folder),
            hint=f"use a folder of your own: chmod 700 {folder}, or another --sessions folder",
        )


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
        notes.append(
            f"the folder {path.parent} can be written by any user (mode "
            f"{stat.S_IMODE(folder.st_mode):o}): anyone could have planted, replaced "
            "or removed logs there"
        )
    elif folder.st_mode & stat.S_IWOTH:
        notes.append(
            f"the folder {path.parent} is shared with every user (mode "
            f"{stat.S_IMODE(folder.st_mode):o}): anyone could have planted logs there"
        )
    if info.st_uid != os.geteuid() and info.st_mode & stat.S_IWOTH:
        notes.append(
            f"the log belongs to another user (uid {info.st_uid}) and any user can "
            f"write it (mode {stat.S_IMODE(info.st_mode):o})"
        )
    return notes
