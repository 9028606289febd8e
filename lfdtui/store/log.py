"""The session log: one JSON-lines file per session, what is in it, what it is named.

Line 1 is the header ``{"type": "header", "schema": 3, ...}`` (its version's home is
`lfdtui.study.schema`; then versions, the effective study configuration and its SHA-256, the
map text and its SHA-256, seed, participant, condition, terminal size, start time;
`make_header` makes it). Every later line is an event::

    {"type": "...", "seq": 1, "t_utc": "2026-12-12T23:15:00.123Z", "t_mono": 0.532, ...}

``seq`` counts events from 1 (the header has none) and continues across a resume;
``t_mono`` is seconds on a monotonic clock since the session started (a resumed session
continues from the last logged value, so the pause is not counted).

A log is written by `lfdtui.store.log_writer`, read back by `lfdtui.store.log_reader` and
checked by `lfdtui.store.log_check`; whether its folder can be trusted is
`lfdtui.store.folder_trust`.
"""

from __future__ import annotations

import hashlib
import platform
import re
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.study.header import LogHeader
from lfdtui.study.ids import check_participant_id
from lfdtui.study.vocab import NAME_PATTERN, EventType

RESERVED_KEYS = ("type", "seq", "t_utc", "t_mono", "prev")


END_EVENT = EventType.END


class LogError(LfdError):
    """A session log is unreadable or malformed."""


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


def session_file_name(
    participant_id: str, study_name: str, started_utc: datetime, block: int | None = None
) -> str:
    """``P01_default_20261212T231500Z.jsonl`` (PsychoPy-style participant_study_time); block 2
    of a within design: ``P01_default_b2_20261212T231500Z.jsonl``."""
    check_participant_id(participant_id)
    if not isinstance(study_name, str) or not NAME_PATTERN.fullmatch(study_name):
        raise LfdError(
            f"study name {study_name!r} cannot be used in a file name",
            hint="use 1-64 letters, digits, '-' or '_', not starting with '-'",
        )
    if started_utc.tzinfo is None:
        started_utc = started_utc.replace(tzinfo=UTC)
    stamp = started_utc.astimezone(UTC).strftime("%Y%m%dT%H%M%SZ")
    part = "" if block is None else f"b{int(block)}_"
    return f"{participant_id}_{study_name}_{part}{stamp}.jsonl"


def log_file_name(header: dict) -> str:
    """The file name a log `header` gives (`session_file_name`, with its block's number);
    raises LfdError, KeyError, TypeError or ValueError for a header without those fields."""
    from lfdtui.study.design import block_index

    return session_file_name(
        header["participant"],
        header["study_name"],
        parse_utc(header["started_utc"]),
        block_index(header),
    )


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

    return (
        ("lfdtui", lfdtui.__version__),
        ("python", platform.python_version()),
        ("numpy", numpy.__version__),
        ("scipy", scipy.__version__),
    )


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def make_header(
    participant: str,
    study: Any,
    condition: str,
    seed: int,
    map_text: str,
    terminal_size: tuple[int, int] | None = None,
    started_utc: datetime | None = None,
    study_sha256: str | None = None,
    map_sha256: str | None = None,
    **extra: Any,
) -> dict:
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
        participant=participant,
        study_name=study_dict["name"],
        study=study_dict,
        study_sha256=study_sha,
        map_text=map_text,
        map_sha256=sha256_text(map_text),
        seed=int(seed),
        condition=condition,
        terminal_size=list(terminal_size) if terminal_size is not None else None,
        started_utc=format_utc(started_utc or utc_now()),
        versions=versions(),
        extra=extra,
    ).fields()


def partial_log_name(path: Path) -> Path:
    """Where `write_whole_log` writes `path` first: a hidden ``.NAME.part`` beside it (not a
    ``*.jsonl``, so no reader takes it for a log)."""
    return path.with_name(f".{path.name}.part")


SESSION_NAME_SHAPE = re.compile(r".+_\d{8}T\d{6}Z\.jsonl")
"""A file named like a session log (`session_file_name`): ``..._20261212T231500Z.jsonl``."""
