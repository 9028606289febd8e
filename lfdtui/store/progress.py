"""Where each session in a sessions folder stands now, for `lfdtui monitor` (read-only).

`session_progress(path)` reads one log (and, without taking it, its session lock) and says who,
which condition, which step and set, the last performance, how many valid demonstrations, when
the last event was written, whether a live process holds the session, and a flag:

- ``active``: a live process holds it and its last event is recent;
- ``stalled``: a live process holds it but no event for `stalled_after` seconds;
- ``dropped``: not ended, and no live process holds it (a closed tab, a cut SSH link, a kill);
- ``quit``: quit on purpose (resumable); ``completed`` / ``declined`` / ``aborted``: ended.

Nothing here writes: logs are opened for reading, the lock is probed (`lock.log_lock_holder`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

from lfdtui.store.lock import log_lock_holder
from lfdtui.store.log import LogError, parse_utc, utc_now
from lfdtui.store.log_reader import read_log
from lfdtui.study.design import block_text
from lfdtui.study.vocab import EventType

STALLED_AFTER = 600.0
"""Seconds without an event before a held session is flagged stalled (`--stalled-after`)."""


@dataclass(frozen=True)
class SessionProgress:
    """One session's state now (JSON-able with `as_dict`)."""

    file: str
    participant: str
    condition: str
    entry: str
    step: str
    set: int
    performance: float | None
    demonstrations: int
    events: int
    last_event_utc: str | None
    idle_seconds: float | None
    holder_alive: bool
    flag: str
    block: str = ""
    """A within design's block as "1/2" (block 1 of 2); "" between participants."""

    def as_dict(self) -> dict:
        return asdict(self)


DEFAULT_ENTRY = "terminal"
"""How a session whose header names no `entry` was opened: at a terminal (`run`/`resume`)."""


def entry_of(header: dict) -> str:
    """How the session of `header` was opened: its ``entry`` (``link``, ``general``, ...), or
    `DEFAULT_ENTRY`."""
    return str(header.get("entry", DEFAULT_ENTRY))


def session_progress(
    path: Path, now: datetime | None = None, stalled_after: float = STALLED_AFTER
) -> SessionProgress:
    """The progress of the session logged at `path` (LogError when it cannot be read)."""
    log = read_log(path)
    header, events = log.header, log.events
    steps = [e for e in events if e["type"] == EventType.STEP]
    learned = [e for e in events if e["type"] == EventType.LEARNED]
    valid = sum(
        1
        for e in events
        if e["type"] == EventType.DEMO_END and e.get("valid") and not e.get("practice")
    )
    last = events[-1]["t_utc"] if events else header.get("started_utc")
    idle = ((now or utc_now()) - parse_utc(last)).total_seconds() if last else None
    holder = log_lock_holder(path)
    alive = bool(holder is not None and holder.held)
    return SessionProgress(
        file=Path(path).name,
        participant=str(header.get("participant")),
        condition=str(header.get("condition")),
        entry=entry_of(header),
        step=steps[-1].get("name", "?") if steps else "-",
        set=max([e.get("set", 0) for e in steps if isinstance(e.get("set"), int)] + [0]),
        performance=learned[-1].get("performance") if learned else None,
        demonstrations=valid,
        events=len(events),
        last_event_utc=last,
        idle_seconds=idle,
        holder_alive=alive,
        flag=_flag(events, alive, idle, stalled_after),
        block=block_text(header),
    )


def _flag(events: list[dict], alive: bool, idle: float | None, stalled_after: float) -> str:
    how = None
    for event in events:
        if event["type"] == EventType.END:
            how = event.get("how")
        elif event["type"] == EventType.RESUMED:
            how = None
    if how is not None:
        return how
    if not alive:
        return "dropped"
    return "stalled" if idle is not None and idle > stalled_after else "active"


def folder_progress(
    folder: Path, now: datetime | None = None, stalled_after: float = STALLED_AFTER
) -> tuple[list[SessionProgress], list[str]]:
    """Every session log in `folder`, newest first, and the files that could not be read."""
    rows, problems = [], []
    paths = (
        sorted(Path(folder).glob("*.jsonl"), key=lambda p: p.stat().st_mtime, reverse=True)
        if Path(folder).is_dir()
        else []
    )
    for path in paths:
        try:
            rows.append(session_progress(path, now, stalled_after))
        except (LogError, OSError, KeyError, TypeError, ValueError) as exc:
            problems.append(f"{path.name}: {exc}")
    return rows, problems
