"""A study session: the engine plus its crash-safe log. Start, submit events, resume.

Every record the engine returns is written, flushed and fsynced (by SessionWriter) before
`submit` returns, so whatever a view shows as done is already on disk.
"""

from __future__ import annotations

import os
import secrets
import shlex
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from lfdtui.errors import LfdError
from lfdtui.explain.registry import check_explainer
from lfdtui.learn.base import MAXENT_KERNELS
from lfdtui.store.folder_trust import check_folder_writable
from lfdtui.store.integrity import require_valid_header, verify_log
from lfdtui.store.ledger import Ledger
from lfdtui.store.locations import default_sessions_dir
from lfdtui.store.lock import SessionLock
from lfdtui.store.log import (
    RESERVED_KEYS,
    log_file_name,
    make_header,
    session_file_name,
    utc_now,
)
from lfdtui.store.log_reader import (
    MAX_HEADER_BYTES,
    find_sessions,
    latest_session,
    read_header,
    read_log,
)
from lfdtui.store.log_writer import SessionWriter
from lfdtui.study.config import DEFAULT_SOURCE, StudyConfig
from lfdtui.study.design import block_config, block_header, block_index, design_of
from lfdtui.study.engine import StudyEngine
from lfdtui.study.header import LogHeader
from lfdtui.study.ids import check_participant_id
from lfdtui.study.schema import schema_of, upgrade
from lfdtui.study.steps import Step
from lfdtui.study.vocab import (
    AUTO,
    INPUT_EVENTS,
    LEGACY_ASSIGNMENT_RULE,
    EventType,
    SessionEnd,
    StepName,
    assignment_choices,
    one_of,
)

RESUMABLE_ENDS = (SessionEnd.QUIT,)
"""A session that ended this way may be resumed; completed, declined and aborted ones not."""


def resume_command(
    participant: str, sessions_dir: Path | None = None, study_source: str | None = None
) -> str:
    """The `lfdtui resume` command line that finds this session: with --sessions when the
    folder is not the default one, and --study when the study is not the packaged one."""
    parts = ["lfdtui", "resume"]
    if (
        sessions_dir is not None
        and Path(sessions_dir).resolve() != default_sessions_dir().resolve()
    ):
        parts += ["--sessions", str(sessions_dir)]
    if study_source and study_source != DEFAULT_SOURCE and not study_source.startswith("<"):
        parts += ["--study", study_source]
    return " ".join(shlex.quote(part) for part in parts + [participant])


def existing_session_problem(sessions_dir: Path, participant: str) -> str | None:
    """None when `participant` has no session in the folder; else what to do: resume it (the
    command), or, when it has ended for good, use another id."""
    path = latest_session(sessions_dir, participant) if Path(sessions_dir).is_dir() else None
    if path is None:
        return None
    try:
        log = read_log(path)
    except LfdError:
        return f"participant {participant} already has a session log ({path}) that cannot be read"
    ends = [e for e in log.events if e["type"] == EventType.END]
    how = ends[-1].get("how") if ends else None
    study = log.header.get("study")
    source = study.get("source") if isinstance(study, dict) else None
    if how is None or how in RESUMABLE_ENDS:
        return (
            f"participant {participant} already has a session; continue it with: "
            + resume_command(participant, sessions_dir, source if isinstance(source, str) else None)
        )
    return (
        f"participant {participant} already took part (that session {how}); "
        "give this participant a new id"
    )


VOLATILE_KEYS = ("fit_seconds",)
"""Fields of derived records that depend on the machine, not on the events (ignored by replay)."""
ROUNDED_KEYS = ("reward", "objective", "gradient_norm")
"""A fit's floating-point figures: replay compares them to `ROUNDING_TOLERANCE`, not exactly.
Their last digits follow the CPU's rounding of exp and log (NumPy picks SIMD code by CPU):
a log written on one machine reproduces on another with rewards apart by 1e-10. What the
fit decides (policy, outcomes, performance, iterations, explanations) is compared exactly."""
ROUNDING_TOLERANCE = 1e-6
"""Relative (for magnitudes above 1, else absolute) tolerance of `ROUNDED_KEYS`."""


class Session:
    """One participant's session: `step` to render, `submit` to act."""

    def __init__(
        self,
        engine: StudyEngine,
        writer: SessionWriter,
        header: dict,
        lock: SessionLock | None = None,
    ):
        self.engine = engine
        self.writer = writer
        self.header = header
        self.lock = lock

    @property
    def step(self) -> Step:
        return self.engine.step

    @property
    def path(self) -> Path:
        return self.writer.path

    @property
    def participant(self) -> str:
        return self.header["participant"]

    @classmethod
    def start(
        cls,
        config: StudyConfig,
        sessions_dir: Path,
        participant: str,
        condition: str = "auto",
        seed: int | None = None,
        terminal_size: tuple[int, int] | None = None,
        clock=None,
        header_extra: dict | None = None,
        assigned: str | None = None,
        warm_start: bool = False,
        drawing: str | None = None,
        kernel: str | None = None,
        write_once: bool = False,
        explainer: str | None = None,
        block: int | None = None,
    ) -> Session:
        """Start a new session; refuses an id that already has a session (resume it instead).

        The participant's session lock (`lfdtui.store.lock`) is taken first and held until
        `close`, so two processes never start or write the same participant's session.
        `clock` (seconds since the start) replaces the real clock of ``t_mono`` (a simulated
        participant's response times); `header_extra` adds header keys (``simulated``,
        ``teacher``; and for a served or SSH session ``entry``,
        ``platform_parameters``); `assigned` is a condition the ledger already gave this participant
        (the ledger is not asked again, only told the log's name); `warm_start` starts each
        fit from the last reward (logged as ``learner_warm_start``, so a replay fits the same way);
        `drawing` ("unicode" or "ascii", schema 2) is the app's drawing mode, logged in the
        header so that a resume draws the same way; `kernel` runs the learner so when the study
        leaves its kernel to ``auto`` (each fit logs the one it ran); `write_once` writes the
        log once, at `close` (a simulated session: see `SessionWriter.create`), and the ledger
        learns its chain head and completion then. `explainer`
        (`lfdtui.explain.registry`) replaces the condition's explainer (None: the condition's);
        a simulation-only one is refused unless `header_extra` says the session is simulated.
        The header names the explainer that ran (``explainer``) when the session is simulated or
        it is not the condition's own. `block` (1-based; a within design's study only, where it
        defaults to 1) is the block this session is: its order assigned by the ledger at block 1
        (`Ledger.assign_block`), its map the block's, its header's ``block`` record naming it
        (`lfdtui.study.design`); the earlier blocks' logs may exist, a log of this block or a
        later one may not.
        """
        participant = check_participant_id(participant)
        block = _check_block(config, block, condition, assigned)
        simulated = (header_extra or {}).get("simulated") is True
        try:
            if explainer is not None:
                check_explainer(explainer, simulated)
        except ValueError as exc:
            raise LfdError(str(exc)) from None
        sessions_dir = Path(sessions_dir)
        if condition not in assignment_choices(config.condition_names):
            raise LfdError(
                f"unknown condition {condition!r}",
                hint="use " + one_of(assignment_choices(config.condition_names)),
            )
        _refuse_existing(sessions_dir, participant, block, config.sha256)
        seed = secrets.randbits(63) if seed is None else int(seed)
        map_text = config.load_map().text  # a block's map replaces it once the order is known
        practice_text = config.load_practice_map().text
        check_folder_writable(sessions_dir)  # a read-only or full folder assigns nobody
        lock = SessionLock.acquire(sessions_dir, participant)
        try:
            _refuse_existing(sessions_dir, participant, block, config.sha256)  # again, locked
            started = utc_now()
            ledger = Ledger(sessions_dir)
            log_name = session_file_name(participant, config.name, started, block)
            study = config
            if block is None:
                given = _assign(ledger, participant, log_name, condition, assigned, config)
            else:
                order, given = _assign_block(ledger, participant, log_name, block, config)
            try:  # the engine and the log, with the condition the ledger gave
                if block is not None:  # the block's map, from the order just assigned
                    study = block_config(config, order, block)
                    map_text = study.load_map().text
                    header_extra = {
                        **(header_extra or {}),
                        "block": block_header(design_of(config), order, block),
                    }
                engine = StudyEngine(
                    study,
                    given,
                    seed,
                    map_text,
                    practice_text,
                    warm_start=warm_start,
                    kernel=kernel,
                    explainer=explainer,
                )
                extra = {
                    "simulated": False,
                    "learner_warm_start": warm_start,
                    **logged_explainer(config, given, explainer, simulated),
                    "assignment": _assignment_of(ledger.latest(participant), config),
                    **(header_extra or {}),
                    **({"drawing": drawing} if drawing is not None else {}),
                }
                header = make_header(
                    participant,
                    study,
                    given,
                    seed,
                    map_text,
                    terminal_size=terminal_size,
                    started_utc=started,
                    condition_mode=condition,
                    practice_map_text=practice_text,
                    **extra,
                )
                writer = SessionWriter.create(
                    sessions_dir, header, clock=clock, write_once=write_once
                )
            except Exception:  # no session was started: take the assignment back (balance)
                _withdraw(ledger, participant)
                raise
        except BaseException:
            lock.release()
            raise
        session = cls(engine, writer, writer.header, lock)
        session._write([("step", {"name": engine.step.name})])
        return session

    def submit(
        self,
        event_type: str,
        data: dict | None = None,
        before_learning: Callable[[list[dict]], None] | None = None,
    ) -> list[dict]:
        """Apply one event and log what it produced; returns the logged records.
        `before_learning`, when the event makes the robot learn, is called with the input's
        records (logged) before the learning starts, e.g. to draw the move that ended the set."""
        # The input and what it ends (a demonstration) are on disk before any learning starts.
        logged = self._write(self.engine.handle_input(event_type, data))
        if before_learning is not None and self.engine.learning_pending:
            before_learning(list(logged))
        logged += self._write(self.engine.finish_learning())
        if self._completed() and not self.writer.write_once:
            Ledger(self.path.parent).mark_completed(self.participant)
        return logged

    def _completed(self) -> bool:
        return (
            self.engine.step.name == StepName.ENDED
            and self.engine.end_reason == SessionEnd.COMPLETED
        )

    def _write(self, records: list[tuple[str, dict]]) -> list[dict]:
        written = []
        for kind, data in records:
            written.append(self.writer.append(kind, data))
            self._keep_head()
        return written

    def _keep_head(self, now: bool = False) -> None:
        """Copy the chain head (line count, last digest) into the ledger, outside the log (a
        write-once log's only when `now`: once, as it closes)."""
        if self.writer.last_digest is None or (self.writer.write_once and not now):
            return
        try:
            Ledger(self.path.parent).record_head(
                self.participant, self.path.name, self.writer.lines, self.writer.last_digest
            )
        except LfdError as exc:  # e.g. the disk filled up between the log line and the ledger
            reason = exc.message.removeprefix("cannot write the ledger: ").split(";")[0]
            message = (
                f"the session stopped safely: the ledger could not be written ({reason}); "
                f"everything up to event {self.writer.seq} is kept"
            )
            self.writer.fail(message)
            raise LfdError(
                message,
                where=str(self.path),
                hint="fix the problem (e.g. free disk space), then resume the session",
            ) from None

    def close(self) -> None:
        """Close the log and release the session lock. A write-once log: the ledger is told
        its chain head, then the log is written, then the ledger is told it completed (if it
        did), so a kill in between leaves no log, and a record that is a ghost, rather than a
        whole log the ledger cannot vouch for."""
        try:
            write_once = self.writer.write_once
            if write_once:
                self._keep_head(now=True)
            self.writer.close()
            if write_once:
                if self._completed():
                    Ledger(self.path.parent).mark_completed(self.participant)
        finally:
            if self.lock is not None:
                self.lock.release()

    @classmethod
    def resume(
        cls,
        sessions_dir: Path,
        participant: str,
        config: StudyConfig | None = None,
        teacher: dict | None = None,
        kernel: str | None = None,
    ) -> tuple[Session, list[str]]:
        """Rebuild a session from its log and continue it. Returns (session, notes).

        `teacher` (name, population, its SHA-256, parameters) is logged in the ``resumed``
        record when a simulated teacher plays the rest, so analysis knows that part is simulated.
        `kernel` is as `start`'s, for a session that has no fit logged yet (else the fits go
        on with the logged kernel).

        Refuses when the session has finished, or when the study configuration's hash differs
        from the one logged. A demonstration cut off mid-way is logged as interrupted and
        restarted.
        """
        participant = check_participant_id(participant)
        sessions_dir = Path(sessions_dir)
        if latest_session(sessions_dir, participant) is None:
            raise LfdError(
                f"no session for participant {participant!r} in {sessions_dir}",
                hint="check the id and the folder (--sessions, $LFDTUI_SESSIONS); "
                "lfdtui log check FOLDER/*.jsonl lists its sessions",
            )
        check_folder_writable(sessions_dir, refused="the session was not resumed")
        lock = SessionLock.acquire(sessions_dir, participant)
        try:
            return cls._resume_locked(sessions_dir, participant, config, lock, teacher, kernel)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def _resume_locked(
        cls,
        sessions_dir: Path,
        participant: str,
        config: StudyConfig | None,
        lock: SessionLock,
        teacher: dict | None,
        kernel: str | None = None,
    ) -> tuple[Session, list[str]]:
        """`resume`'s work, once the participant's session lock is held."""
        path, notes = pick_session_log(sessions_dir, participant)
        if path is None:
            raise LfdError(
                f"no session for participant {participant!r} in {sessions_dir} "
                f"whose file name, header and ledger record agree",
                hint=notes[-1] if notes else None,
            )
        checked = verify_log(path)
        if checked.problems:  # never append to a damaged log
            raise LfdError(
                f"the session log is damaged ({checked.problems[0]}); it was not resumed",
                where=str(path),
                hint=f"see every problem with: lfdtui log check {path}",
            )
        log = checked.log
        if log.truncated_tail is not None:
            notes.append(
                f"{path}: ignored a half-written last line ({len(log.truncated_tail)} bytes)"
            )
        ends = [e for e in log.events if e["type"] == EventType.END]
        if ends and ends[-1].get("how") not in RESUMABLE_ENDS:
            if ends[-1].get("how") == SessionEnd.COMPLETED:
                # The end was logged but the ledger may have missed it (e.g. the disk filled
                # up, or the process was killed, in between): mark it now (idempotent).
                try:
                    Ledger(path.parent).mark_completed(participant)
                except LfdError:
                    pass
            raise LfdError(
                f"the session ended ({ends[-1].get('how')}) and cannot be resumed", where=str(path)
            )
        header = log.header
        if config is not None and config.sha256 != header["study_sha256"]:
            raise LfdError(
                "the study configuration changed since this session started",
                where=str(path),
                hint="resume with the same study file (its SHA-256 is in the log header)",
            )
        check_folder_writable(path.parent, refused="the session was not resumed")
        engine = rebuild_engine(header, log.events, kernel)
        unlogged: list[tuple[str, dict]] = []
        diffs = feed(engine, log.events, unlogged)
        if diffs:
            raise LfdError(
                "the log does not match what the engine reproduces: " + diffs[0],
                where=str(path),
                hint="check it with: lfdtui replay --headless --verify",
            )
        writer = SessionWriter.reopen(path, log.events[-1]["seq"] if log.events else 0)
        session = cls(engine, writer, header, lock)
        if unlogged:
            # The process died between the records of one event (each record is its own
            # fsynced line): write the rest of that event's records, reproduced by the engine,
            # so the log is whole again before the resume marker.
            session._write(unlogged)
            notes.append(
                f"restored {len(unlogged)} record(s) of the last event that the "
                f"interruption cut off: {', '.join(kind for kind, _ in unlogged)}"
            )
        if engine.step.name == StepName.ENDED and engine.end_reason not in RESUMABLE_ENDS:
            how = engine.end_reason
            if how == SessionEnd.COMPLETED:
                Ledger(path.parent).mark_completed(participant)
            session.close()
            raise LfdError(
                f"the session ended ({how}) and cannot be resumed",
                where=str(path),
                hint="its last records, cut off by the interruption, were restored",
            )
        marker = {"after_seq": session.writer.seq, **({"teacher": teacher} if teacher else {})}
        session._write(engine.handle(EventType.RESUMED, marker))
        if (
            engine.step.name in (StepName.DEMONSTRATION, StepName.PRACTICE)
            and engine.demo
            and engine.demo.start is not None
        ):
            session.submit(EventType.INTERRUPT_DEMO, {})
            notes.append("the demonstration in progress was interrupted and restarts")
        return session, notes


def completed_blocks(sessions_dir: Path, participant: str) -> set[int]:
    """The block numbers of `participant`'s within-design logs that ended completed."""
    done = set()
    for path in find_sessions(sessions_dir, participant):
        index = block_index(read_header(path) or {})
        if index is not None and _ended_how(path) == SessionEnd.COMPLETED:
            done.add(index)
    return done


def _ended_how(path: Path) -> str | None:
    """How a log's last ``end`` record says it ended (None: no end, or unreadable)."""
    try:
        ends = [e for e in read_log(path).events if e["type"] == EventType.END]
    except LfdError:
        return None
    return ends[-1].get("how") if ends else None


def pick_session_log(sessions_dir: Path, participant: str) -> tuple[Path | None, list[str]]:
    """The log of `participant` to resume, and notes on logs passed over.

    A log qualifies only if its file name is the one its header gives
    (`session_file_name`) and, when the ledger names the participant's logs, the ledger
    names it: a planted or renamed file never wins. The latest qualifying one is chosen.
    """
    named = [
        r["log"]
        for r in Ledger(sessions_dir).records()
        if r["participant"] == participant and r.get("log")
    ]
    chosen: list[Path] = []
    notes = []
    for path in find_sessions(sessions_dir, participant):
        header = read_header(path) or {}
        try:
            expected = log_file_name({**header, "participant": participant})
        except (LfdError, KeyError, TypeError, ValueError):
            expected = None
        if path.name != expected:
            notes.append(f"{path}: passed over (its file name does not match its header)")
        elif named and path.name not in named:
            notes.append(f"{path}: passed over (the ledger does not name this log)")
        else:
            chosen.append(path)
    if named:
        chosen.sort(key=lambda p: named.index(p.name))
    return (chosen[-1] if chosen else None), notes


def session_state(sessions_dir: Path, participant: str) -> tuple[str, Path | None]:
    """Where `participant`'s latest session stands: ``("new", None)`` (none yet),
    ``("resumable", path)`` or ``("ended", path)`` (completed, declined or aborted).

    The log is the one `resume` would take (`pick_session_log`: name, header and ledger
    agree), so a planted file cannot show a link an end it did not reach. Raises LogError
    when the log cannot be read."""
    sessions_dir = Path(sessions_dir)
    path = pick_session_log(sessions_dir, participant)[0] or latest_session(
        sessions_dir, participant
    )
    if path is None:
        return "new", None
    ends = [e for e in read_log(path).events if e["type"] in (EventType.END, EventType.RESUMED)]
    if ends and ends[-1]["type"] == EventType.END and ends[-1].get("how") not in RESUMABLE_ENDS:
        return "ended", path
    return "resumable", path


def ended_session(path: Path) -> ReadOnlySession:
    """A finished session rebuilt from its log, to show its end screen again (writes nothing)."""
    log = read_log(path)
    engine = rebuild_engine(log.header, log.events)
    feed(engine, log.events)
    return ReadOnlySession(log.header, engine)


@dataclass
class ReadOnlySession:
    """Session-like view of a logged session: `step` and `participant`, no writer."""

    header: dict
    engine: StudyEngine
    path: Path | None = None

    @property
    def step(self) -> Step:
        return self.engine.step

    @property
    def participant(self) -> str:
        return self.header["participant"]

    def submit(
        self,
        event_type: str,
        data: dict | None = None,
        before_learning: Callable[[list[dict]], None] | None = None,
    ) -> list[dict]:
        raise LfdError("this session has ended; nothing more is recorded")

    def close(self) -> None:
        pass


def _check_block(
    config: StudyConfig, block: int | None, condition: str, assigned: str | None
) -> int | None:
    """The block a new session is: None between participants, `block` (default 1) of a
    within design. LfdError for a block the study does not have."""
    if config.design is None:
        if block is not None:
            raise LfdError(f"study {config.name!r} has no blocks (it is between participants)")
        return None
    block = 1 if block is None else block
    count = design_of(config).count
    if not 1 <= block <= count:
        raise LfdError(f"study {config.name!r} has blocks 1 to {count}, not {block}")
    if condition != AUTO or assigned is not None:
        raise LfdError(
            f"a within design's blocks take their conditions from the order, not "
            f"{condition if assigned is None else assigned!r}",
            hint="use condition auto",
        )
    return block


def _refuse_existing(
    sessions_dir: Path, participant: str, block: int | None = None, study_sha256: str = ""
) -> None:
    """LfdError when `participant` has a session already (for block `block` of a within
    design: a log of this block or a later one), and, for a later block, when the block
    before it ran another version of the study (`study_sha256`: its design, and so the
    participant's order, may differ)."""
    existing = find_sessions(sessions_dir, participant) if sessions_dir.exists() else []
    if block is not None and block > 1:
        if block - 1 not in completed_blocks(sessions_dir, participant):
            raise LfdError(
                f"participant {participant!r} has not completed block {block - 1}",
                hint=f"block {block} starts once block {block - 1} is completed",
            )
        _refuse_another_study(existing, participant, block - 1, study_sha256)
        existing = [p for p in existing if (block_index(read_header(p) or {}) or 1) >= block]
    if existing:
        raise LfdError(
            f"participant {participant!r} already has a session",
            where=str(existing[-1]),
            hint=f"resume it with: lfdtui resume {participant}",
        )


def _refuse_another_study(logs: list[Path], participant: str, block: int, sha256: str) -> None:
    """LfdError when the log of `participant`'s block `block` among `logs` names a study
    other than the one of SHA-256 `sha256`."""
    headers = [read_header(p) or {} for p in logs]
    logged = [h.get("study_sha256") for h in headers if block_index(h) == block]
    if logged and sha256 and logged[-1] != sha256:
        raise LfdError(
            f"participant {participant!r}'s block {block} ran another version of the study "
            f"(SHA-256 {str(logged[-1])[:12]}, not {sha256[:12]})",
            hint="run every block of a participant with the study file its first block ran",
        )


def _assign(
    ledger: Ledger,
    participant: str,
    log_name: str,
    mode: str,
    assigned: str | None,
    config: StudyConfig,
) -> str:
    """The condition of `participant`'s new session, its log to be `log_name`: assigned in the
    ledger by `mode`, or, with `assigned` (a condition the ledger already reserved, which
    must match), the reservation given the log's name. The caller holds the participant's
    lock. Ghosts of this participant (a previous start killed before its header) are
    reconciled first: their assignment is replaced, not counted again, and a log file
    without one complete line is removed."""
    _reconcile_ghosts(ledger, participant)
    if assigned is None:
        return ledger.assign(
            participant,
            mode,
            log_name=log_name,
            rule=config.assignment,
            block_size=config.block_size,
            conditions=config.condition_names,
        )
    return ledger.attach_log(participant, assigned, log_name)


def _reconcile_ghosts(ledger: Ledger, participant: str) -> None:
    """Remove the never-started log files of `participant`'s ghost records."""
    for record in ledger.records():
        if record["participant"] == participant and ledger.is_ghost(record, own=participant):
            _remove_never_started(ledger.sessions_dir / record["log"])


def _assign_block(
    ledger: Ledger, participant: str, log_name: str, block: int, config: StudyConfig
) -> tuple[int, str]:
    """(order number, condition) of block `block` of `participant`'s within design, its log
    to be `log_name` (`Ledger.assign_block`; ghosts reconciled as `_assign` does)."""
    _reconcile_ghosts(ledger, participant)
    return ledger.assign_block(
        participant,
        config.design,
        block,
        config.condition_names,
        log_name=log_name,
        rule=config.assignment,
        block_size=config.block_size,
    )


def _assignment_of(record: dict | None, config: StudyConfig) -> dict:
    """The header's ``assignment``: the balancing rule in force (the one the ledger record
    names, else the study's) and, for permuted blocks, the block size."""
    record = record or {}
    rule = record.get("rule", config.assignment)
    if rule != "permuted_blocks":
        return {"rule": rule}
    return {"rule": rule, "block_size": record.get("block_size", config.block_size)}


def assignment_rule(header: dict) -> str:
    """The balancing rule a logged session names; a header without one ran alternation."""
    assignment = header.get("assignment")
    return (
        assignment.get("rule", LEGACY_ASSIGNMENT_RULE)
        if isinstance(assignment, dict)
        else LEGACY_ASSIGNMENT_RULE
    )


def _withdraw(ledger: Ledger, participant: str) -> None:
    """Take back the assignment of a session that could not be started (keeps the study
    balanced); a ledger that cannot be written now leaves a ghost, reconciled later."""
    try:
        ledger.withdraw(participant)
    except LfdError:
        pass


def _remove_never_started(path: Path) -> None:
    """Remove `path` if it is a regular file without one complete line (nothing was logged)."""
    try:
        info = os.lstat(path)
        if stat.S_ISREG(info.st_mode) and info.st_size <= MAX_HEADER_BYTES:
            if b"\n" not in path.read_bytes():
                path.unlink()
    except OSError:
        pass


def rebuild_engine(
    header: dict, events: list[dict] | tuple = (), kernel: str | None = None
) -> StudyEngine:
    """A fresh engine exactly as the logged session's was at its start: its fits run with the
    kernel its logged `events` name (else `kernel`, else the study's), and its records are
    written as the log's schema has them."""
    schema = schema_of(header)
    logged = LogHeader.of(upgrade(header, schema))
    return StudyEngine(
        StudyConfig.from_dict(logged.study),
        logged.condition,
        logged.seed,
        logged.map_text,
        logged.practice_map_text,
        schema=schema,
        warm_start=logged.learner_warm_start,
        kernel=logged_kernel(events) or kernel,
        explainer=logged.explainer,
    )


def logged_explainer(
    config: StudyConfig, condition: str, explainer: str | None, simulated: bool
) -> dict:
    """The header's ``explainer`` of a session of `condition` whose explainer `explainer`
    replaces the condition's (None: it does not): named when the session is simulated or the
    explainer is not the condition's own, else {} (a log without it ran the condition's, as
    every log written before a study defined its conditions: adaptive)."""
    own = config.condition_spec(condition).explainer
    shown = explainer or own
    return {"explainer": shown} if simulated or shown != own else {}


def logged_kernel(events: list[dict] | tuple) -> str | None:
    """The kernel the first logged fit ran (its ``learner_settings.kernel``), if any."""
    for event in events:
        if event.get("type") == EventType.LEARNED:
            settings = event.get("learner_settings")
            kernel = settings.get("kernel") if isinstance(settings, dict) else None
            return kernel if kernel in MAXENT_KERNELS and kernel != "auto" else None
    return None


def strip_meta(record: dict) -> dict:
    """A logged record without its line fields (type, seq, times, chain link)."""
    return {k: v for k, v in record.items() if k not in RESERVED_KEYS}


def compare(expected: tuple[str, dict], logged: dict | None, position: str) -> list[str]:
    """Differences between a record the engine produced and the one logged (times aside)."""
    kind, data = expected
    if logged is None:
        return [f"{position}: the engine produced {kind!r} but the log ends"]
    if logged["type"] != kind:
        return [f"{position}: logged {logged['type']!r}, the engine produced {kind!r}"]
    logged_data = strip_meta(logged)
    diffs = []
    for key in sorted(set(data) | set(logged_data)):
        if key in VOLATILE_KEYS:
            continue
        mine, theirs = _normalise(data.get(key, "<absent>")), logged_data.get(key, "<absent>")
        if mine != theirs and not (key in ROUNDED_KEYS and _close(mine, theirs)):
            diffs.append(
                f"{position} {kind}.{key}: logged {_short(theirs)}, reproduced {_short(mine)}"
            )
    return diffs


def _close(mine, theirs) -> bool:
    """Numbers (or equally long lists of numbers) within ROUNDING_TOLERANCE of each other."""
    mine, theirs = (v if isinstance(v, list) else [v] for v in (mine, theirs))
    if len(mine) != len(theirs):
        return False
    return all(
        _is_number(a) and _is_number(b) and abs(a - b) <= ROUNDING_TOLERANCE * max(1.0, abs(b))
        for a, b in zip(mine, theirs, strict=True)
    )


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _normalise(value):
    """JSON round-trip view of a value (tuples become lists)."""
    if isinstance(value, dict):
        return {k: _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    return value


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def feed(
    engine: StudyEngine, events: list[dict], unlogged: list[tuple[str, dict]] | None = None
) -> list[str]:
    """Feed a log's input events to `engine`, checking each derived record against the log.

    Returns the differences found (empty when the engine reproduces the log exactly).

    A process killed between the lines of one event's records leaves a log that ends part-way
    through them (or, killed right after the header, without the initial step record). When
    `unlogged` is a list, the records the engine produces beyond the end of the log are
    appended to it instead of being reported as differences (resume writes them).
    """
    diffs: list[str] = []
    i = 0
    # The first record of a session is the initial step; it is not caused by an input.
    initial = ("step", {"name": engine.step.name})
    if not events:
        if unlogged is not None:
            unlogged.append(initial)
        else:
            diffs.append("the log has no events (not even the initial step record)")
        return diffs
    if events[0]["type"] == EventType.STEP:
        diffs += compare(initial, events[0], _at(events, 0))
        i = 1
    else:
        diffs.append(
            f"{_at(events, 0)}: logged {events[0]['type']!r} where the initial "
            f"step record {engine.step.name!r} was expected"
        )
    while i < len(events):
        event = events[i]
        if event["type"] not in INPUT_EVENTS:
            diffs.append(
                f"{_at(events, i)}: {event['type']!r} was logged where an input was expected"
            )
            i += 1
            continue
        try:
            records = engine.handle(event["type"], strip_meta(event))
        except LfdError as exc:
            diffs.append(f"{_at(events, i)}: the engine rejects {event['type']!r}: {exc}")
            break
        for k, record in enumerate(records):
            if i + k >= len(events) and unlogged is not None:
                unlogged.extend(records[k:])
                break
            logged = events[i + k] if i + k < len(events) else None
            diffs += compare(record, logged, _at(events, i, k))
        i += len(records)
    return diffs


def _at(events: list[dict], index: int, offset: int = 0) -> str:
    """``seq N`` of ``events[index]`` (+ offset); a damaged seq does not stop a replay."""
    seq = events[index].get("seq")
    if isinstance(seq, int) and not isinstance(seq, bool):
        return f"seq {seq + offset}"
    return f"line {index + offset + 2}"


@dataclass(frozen=True)
class ReplayResult:
    path: Path
    events: int
    inputs: int
    differences: list[str]
    truncated_tail: bool
    unlogged: tuple[str, ...] = ()
    """Types of the records of the last event that an interrupted log ends without (they are
    not differences: an incomplete log is resumable, and `Session.resume` writes them)."""


def replay(path: Path) -> ReplayResult:
    """Feed a log's events back through a fresh engine from its seed and compare everything."""
    log = read_log(path)
    require_valid_header(path, log.header)
    engine = rebuild_engine(log.header, log.events)
    unlogged: list[tuple[str, dict]] = []
    diffs = feed(engine, log.events, unlogged)
    inputs = sum(1 for e in log.events if e["type"] in INPUT_EVENTS)
    return ReplayResult(
        Path(path),
        len(log.events),
        inputs,
        diffs,
        log.truncated_tail is not None,
        tuple(kind for kind, _ in unlogged),
    )


class StudySession(Protocol):
    """What the app needs of a session: a live `Session`, a `ReadOnlySession` (an ended one
    shown again) or a `ReplaySession` (a log played back)."""

    header: dict
    engine: StudyEngine

    @property
    def path(self) -> Path | None: ...  # the log written (None: nothing is written)

    @property
    def step(self) -> Step: ...

    @property
    def participant(self) -> str: ...

    def submit(
        self,
        event_type: str,
        data: dict | None = None,
        before_learning: Callable[[list[dict]], None] | None = None,
    ) -> list[dict]: ...

    def close(self) -> None: ...


class ReplaySession(ReadOnlySession):
    """A logged session played back: a rebuilt engine fed the logged events; writes nothing."""

    @classmethod
    def of(cls, header: dict, events: list[dict] | tuple = ()) -> ReplaySession:
        """The session of a log's `header`, fitting as its logged `events` did."""
        return cls(header, rebuild_engine(header, events))

    def submit(
        self,
        event_type: str,
        data: dict | None = None,
        before_learning: Callable[[list[dict]], None] | None = None,
    ) -> list[dict]:
        records = [
            {"type": kind, **record} for kind, record in self.engine.handle_input(event_type, data)
        ]
        if before_learning is not None and self.engine.learning_pending:
            before_learning(list(records))
        return records + [
            {"type": kind, **record} for kind, record in self.engine.finish_learning()
        ]
