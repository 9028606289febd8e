"""Faults: sessions SIGKILLed at random events; a sessions folder that is read-only or full.

Fault injection (`run_batch`). Each run is one headless, scripted session (`lfdtui simulate -n 1
--seed S --pace 0.005`) in a real process of its own, killed with SIGKILL at a random event:

1. a dry run of the same command (no pace, a scratch folder) gives the session's length, N
   lines; the kill target is a line drawn uniformly from 1 (the header only) to N - 1 (all but
   the ``end`` record) with a seeded generator;
2. the live run is polled every millisecond; once its log holds the target number of complete
   lines the log is snapshot ("before") and the process gets SIGKILL; once it is dead the log
   is snapshot again ("after": exactly what was on disk at the kill);
3. in one run in five a torn write is added after the kill (a prefix of the line the session
   would have written next, without its newline);
4. the killed log must pass `check_log` + `check_protocol` (no problems; incomplete is a note);
5. `lfdtui resume sim-S-000 --sessions DIR --teacher basic` must finish the session, and
   `lfdtui replay LOG --headless --verify` must reproduce every logged event;
6. nothing shown on screen as done is lost. What a view shows as done is what `Session.submit`
   has returned, and it returns only after the record is written and fsynced; so every record
   shown is on the complete lines of the "after" snapshot. Precisely: every complete line of
   the "after" snapshot (and so of "before") must still be in the final log, byte for byte, at
   the same place; "events lost" counts those that are not. The final log must also pass
   `check_log` + `check_protocol`, end ``completed``, and the ledger must say completed.

Processes: by default each CLI invocation runs in a process forked from a fork server that has
lfdtui already imported (`multiprocessing` "forkserver"), running exactly the code of the
`lfdtui` command (`lfdtui.cli.main.main(args)`), so the kill hits a real, separate process
without paying an interpreter start-up per run. ``--exec`` starts every invocation as a fresh
``python -m lfdtui`` instead.

A bigger batch, standalone (prints the figures; exit status 1 on any failure):

    python tests/test_faults.py --runs 200 --jobs 3            # forked CLI processes
    python tests/test_faults.py --runs 200 --jobs 3 --exec     # python -m lfdtui processes

The second half of this file makes the sessions folder read-only or full, at the start of a
session (refused with a message naming the folder, nothing written) and in the middle of one
(the session stops safely, keeping every complete line, and resumes once space is back): with
a monkeypatched ``os`` always, and with a real read-only bind mount and a real tiny tmpfs when
the tests run as root and may mount (skipped otherwise).
"""

from __future__ import annotations

import argparse
import errno
import json
import multiprocessing
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from lfdtui.errors import LfdError
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store.ledger import Ledger
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import default_study
from lfdtui.study.engine import check_protocol

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

ENV = {**os.environ, "COLUMNS": "400", "PYTHONDONTWRITEBYTECODE": "1", "NO_COLOR": "1"}
PACE = 0.005
TORN_SHARE = 0.2
KILL_TIMEOUT = 60.0
"""Seconds a single child may take before the batch gives up on it (a failure)."""


# --------------------------------------------------------------------------- processes

_CONTEXT = None


def _context():
    """The fork-server context, with lfdtui preloaded in the server (started once)."""
    global _CONTEXT
    if _CONTEXT is None:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(
            [
                __name__,
                "lfdtui.cli.main",
                "lfdtui.sim.teachers",
                "lfdtui.store.session",
                "lfdtui.learn.maxent",
                "lfdtui.explain.sampling",
                "lfdtui.analysis.metrics",
            ]
        )
        _CONTEXT = ctx
    return _CONTEXT


def _cli_child(args: list[str], out: str) -> None:
    """Body of a forked child: the `lfdtui` command with `args`, output into `out`."""
    fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = open(1, "w", closefd=False, buffering=1)
    sys.stderr = open(2, "w", closefd=False, buffering=1)
    os.environ.update(COLUMNS="400", NO_COLOR="1")
    from lfdtui.cli.main import main

    main(args)  # raises SystemExit(status): the child's exit code


class Child:
    """One `lfdtui ARGS` invocation in a process of its own (forked, or a fresh interpreter)."""

    def __init__(self, args: list[str], out: Path, mode: str = "fork"):
        self.args = [str(a) for a in args]
        self.out = Path(out)
        self.mode = mode
        self.started = time.monotonic()
        if mode == "exec":
            with open(self.out, "wb") as handle:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "lfdtui", *self.args],
                    stdin=subprocess.DEVNULL,
                    stdout=handle,
                    stderr=subprocess.STDOUT,
                    env=ENV,
                )
        else:
            self.proc = _context().Process(target=_cli_child, args=(self.args, str(self.out)))
            self.proc.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        """The exit status (negative: killed by that signal), None while running."""
        return self.proc.poll() if self.mode == "exec" else self.proc.exitcode

    def kill(self) -> None:
        os.kill(self.pid, signal.SIGKILL)

    def wait(self, timeout: float = KILL_TIMEOUT) -> int | None:
        if self.mode == "exec":
            try:
                return self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                return None
        self.proc.join(timeout)
        return self.proc.exitcode

    def overdue(self) -> bool:
        return time.monotonic() - self.started > KILL_TIMEOUT

    def output(self) -> str:
        try:
            return self.out.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""


def complete_part(data: bytes) -> bytes:
    """The bytes up to and including the last newline (the complete lines)."""
    return data[: data.rfind(b"\n") + 1]


# --------------------------------------------------------------------------- one run


@dataclass
class Run:
    index: int
    seed: int
    condition: str
    fraction: float  # where the kill lands, as a fraction of the session's lines
    torn: bool  # add a torn write after the kill
    torn_fraction: float
    folder: Path
    scratch: Path
    phase: str = "dry"
    child: Child | None = None
    n_lines: int = 0
    target: int = 0
    log: Path | None = None
    before: bytes = b""
    after: bytes = b""
    kill_status: int | None = None
    killed: bool = False
    kill_line: int = 0
    kill_step: str = ""
    torn_bytes: bytes = b""
    dry_lines: list = field(default_factory=list)
    resume_output: str = ""
    end_restored: bool = False
    lost: int = 0
    failures: list = field(default_factory=list)

    @property
    def participant(self) -> str:
        return f"sim-{self.seed}-000"

    def fail(self, message: str) -> None:
        self.failures.append(
            f"run {self.index} (seed {self.seed}, kill at line "
            f"{self.kill_line or self.target}): {message}"
        )
        self.phase = "done"


def _simulate_args(run: Run, folder: Path, pace: float | None) -> list[str]:
    args = [
        "simulate",
        "-n",
        "1",
        "--seed",
        str(run.seed),
        "--out",
        str(folder),
        "--condition",
        run.condition,
    ]
    return args + (["--pace", str(pace)] if pace else [])


def _only_log(folder: Path) -> Path | None:
    logs = list(folder.glob("*.jsonl")) if folder.exists() else []
    return logs[0] if len(logs) == 1 else None


def _last_step(events: list[dict]) -> str:
    steps = [e.get("name") for e in events if e.get("type") == "step"]
    return steps[-1] if steps else "(none)"


def _advance(run: Run, mode: str) -> None:
    """Move `run` on by at most one phase; never blocks for long (the caller polls)."""
    child = run.child
    if run.phase == "dry":
        status = child.poll()
        if status is None:
            if child.overdue():
                child.kill()
                run.fail("the dry run did not finish")
            return
        dry_log = _only_log(run.scratch)
        if status != 0 or dry_log is None:
            return run.fail(f"the dry run failed ({status}): {child.output()[-500:]}")
        run.dry_lines = dry_log.read_bytes().split(b"\n")[:-1]
        run.n_lines = len(run.dry_lines)
        run.target = 1 + int(run.fraction * (run.n_lines - 1))  # 1 .. N-1
        run.child = Child(_simulate_args(run, run.folder, PACE), run.folder / "simulate.out", mode)
        run.phase = "live"
        return

    if run.phase == "live":
        run.log = run.log or _only_log(run.folder)
        data = run.log.read_bytes() if run.log is not None else b""
        if data.count(b"\n") >= run.target:
            run.before = data
            try:
                child.kill()
            except ProcessLookupError:
                pass  # it had just finished (the target was one of its last lines)
            run.kill_status = child.wait()
            run.after = run.log.read_bytes()
            kept = complete_part(run.after)
            run.kill_line = kept.count(b"\n")
            if kept.endswith(b"\n") and b'"type":"end"' in kept.rsplit(b"\n", 2)[-2]:
                # the session wrote its end record before the signal landed: not a kill
                if run.kill_status not in (0, -signal.SIGKILL):
                    return run.fail(f"the live run failed ({run.kill_status})")
                run.phase = "done"
                return
            run.killed = run.kill_status == -signal.SIGKILL
            if not run.killed:
                return run.fail(f"the kill did not land (status {run.kill_status})")
            if not kept.startswith(complete_part(run.before)):
                return run.fail("a line seen before the kill changed afterwards")
            if run.torn:
                nxt = (
                    run.dry_lines[run.kill_line]
                    if run.kill_line < len(run.dry_lines)
                    else b'{"type":"end","seq":1,"t_utc":"2026-'
                )
                cut = 1 + int(run.torn_fraction * (len(nxt) - 2))
                run.torn_bytes = nxt[:cut]
                with open(run.log, "ab") as handle:
                    handle.write(run.torn_bytes)
            check = check_log(run.log, [check_protocol])
            if check.problems:
                return run.fail(f"the killed log has problems: {check.problems[:3]}")
            if "incomplete (no end event)" not in check.notes:
                return run.fail(f"the killed log is not noted incomplete: {check.notes}")
            if run.torn and not any("half-written" in n for n in check.notes):
                return run.fail(f"the torn write is not noted: {check.notes}")
            run.kill_step = _last_step(check.log.events)
            run.child = Child(
                ["resume", run.participant, "--sessions", str(run.folder), "--teacher", "basic"],
                run.folder / "resume.out",
                mode,
            )
            run.phase = "resume"
        elif child.poll() is not None:
            status = child.poll()
            if status != 0:
                return run.fail(f"the live run failed ({status}): {child.output()[-500:]}")
            run.phase = "done"  # finished before the kill landed (the target was its last lines)
        elif child.overdue():
            child.kill()
            run.fail("the live run never reached its target line")
        return

    if run.phase == "resume":
        status = child.poll()
        if status is None:
            if child.overdue():
                child.kill()
                run.fail("resume did not finish")
            return
        run.resume_output = child.output()
        # Killed after the last input's first record, before its `end` record: resume writes
        # the records the kill cut off, and so completes the session, then refuses to go on
        # (a completed session cannot be resumed) -- exit 2 with this message.
        run.end_restored = status == 2 and run.resume_output.startswith(
            f"error: {run.log}: the session ended (completed) and cannot be resumed (its last "
            "records, cut off by the interruption, were restored)"
        )
        if (status != 0 and not run.end_restored) or "Traceback" in run.resume_output:
            return run.fail(f"resume failed ({status}): {run.resume_output[-800:]}")
        if not run.end_restored and f"resumed and finished: {run.log}" not in run.resume_output:
            return run.fail(f"resume did not say it finished: {run.resume_output[-300:]}")
        run.child = Child(
            ["replay", str(run.log), "--headless", "--verify"], run.folder / "replay.out", mode
        )
        run.phase = "replay"
        return

    if run.phase == "replay":
        status = child.poll()
        if status is None:
            if child.overdue():
                child.kill()
                run.fail("replay did not finish")
            return
        output = child.output()
        if status != 0 or "verified: the engine reproduces every logged event" not in output:
            return run.fail(f"replay --verify failed ({status}): {output[-800:]}")
        final = run.log.read_bytes()
        kept = complete_part(run.after).split(b"\n")[:-1]
        lines = final.split(b"\n")
        run.lost = sum(1 for i, line in enumerate(kept) if i >= len(lines) or lines[i] != line)
        if run.lost:
            return run.fail(f"{run.lost} line(s) on disk at the kill are not in the final log")
        check = check_log(run.log, [check_protocol])
        log = check.log
        if check.problems or not log.complete or log.truncated_tail is not None:
            return run.fail(f"the final log does not check: {check.problems[:3]} {check.notes}")
        if log.events[-1].get("how") != "completed":
            return run.fail(f"the session ended {log.events[-1].get('how')!r}")
        resumed = [e for e in log.events if e["type"] == "resumed"]
        if run.end_restored:
            if resumed or log.events[run.kill_line - 1]["type"] != "end":
                return run.fail("the restored end record is not right after the kill point")
        elif len(resumed) != 1 or resumed[0]["after_seq"] < run.kill_line - 1:
            return run.fail(f"expected one resume after seq {run.kill_line - 1}: {resumed}")
        if read_log(run.log).header["condition"] != run.condition:
            return run.fail("the logged condition is not the one asked for")
        records = Ledger(run.folder).records()
        if [
            (r["participant"], r["condition"], r["completed_utc"] is not None) for r in records
        ] != [(run.participant, run.condition, True)]:
            return run.fail(f"the ledger is not consistent: {records}")
        run.phase = "done"


# --------------------------------------------------------------------------- a batch


def run_batch(
    root: Path, runs: int = 30, jobs: int = 3, seed: int = 0, mode: str = "fork", progress=None
) -> dict:
    """Run `runs` killed-and-resumed sessions, `jobs` at a time; return the figures."""
    rng = random.Random(seed)
    seeds = rng.sample(range(1_000, 1_000_000), runs)
    plan = []
    for i, session_seed in enumerate(seeds):
        plan.append(
            Run(
                index=i,
                seed=session_seed,
                condition=rng.choice(("ef", "nf")),
                fraction=rng.random(),
                torn=rng.random() < TORN_SHARE,
                torn_fraction=rng.random(),
                folder=root / f"run{i:04d}",
                scratch=root / f"dry{i:04d}",
            )
        )
    pending, active, done = deque(plan), [], []
    started = time.monotonic()
    while pending or active:
        while pending and len(active) < jobs:
            run = pending.popleft()
            run.folder.mkdir(parents=True)
            run.scratch.mkdir(parents=True)
            run.child = Child(_simulate_args(run, run.scratch, None), run.scratch / "dry.out", mode)
            active.append(run)
        for run in list(active):
            try:
                _advance(run, mode)
            except Exception as exc:  # noqa: BLE001 - a harness failure is a run failure
                run.fail(f"{type(exc).__name__}: {exc}")
            if run.phase == "done":
                active.remove(run)
                done.append(run)
                shutil.rmtree(run.scratch, ignore_errors=True)
                if progress:
                    progress(run)
        time.sleep(0.001)
    killed = [r for r in done if r.killed]
    failures = [f for r in done for f in r.failures]
    recovered = [r for r in killed if not r.failures]
    kill_lines = sorted(r.kill_line for r in killed)
    return {
        "mode": mode,
        "runs": len(done),
        "killed": len(killed),
        "finished_before_the_kill": sum(1 for r in done if not r.killed and not r.failures),
        "recovered": len(recovered),
        "events_lost": sum(r.lost for r in done),
        "lines_on_disk_at_kills": sum(r.kill_line for r in killed),
        "torn_writes_added": sum(1 for r in killed if r.torn_bytes),
        "kills_inside_a_demonstration": sum(
            "interrupted and restarts" in r.resume_output for r in recovered
        ),
        "kills_between_the_records_of_one_event": sum(
            "restored" in r.resume_output for r in recovered
        ),
        "of_which_before_the_end_record": sum(r.end_restored for r in recovered),
        "kill_line_min_median_max": (
            kill_lines[0],
            kill_lines[len(kill_lines) // 2],
            kill_lines[-1],
        )
        if kill_lines
        else None,
        "steps_killed_in": dict(Counter(r.kill_step for r in killed).most_common()),
        "seconds": round(time.monotonic() - started, 1),
        "failures": failures,
    }


def format_figures(figures: dict) -> str:
    lines = [
        f"fault injection ({figures['mode']}): {figures['runs']} runs, {figures['killed']} "
        f"killed with SIGKILL, {figures['recovered']} recovered (resume completed, "
        f"replay --verify ok), events lost: {figures['events_lost']}, "
        f"in {figures['seconds']} s"
    ]
    for key in (
        "finished_before_the_kill",
        "lines_on_disk_at_kills",
        "torn_writes_added",
        "kills_inside_a_demonstration",
        "kills_between_the_records_of_one_event",
        "of_which_before_the_end_record",
        "kill_line_min_median_max",
        "steps_killed_in",
    ):
        lines.append(f"  {key.replace('_', ' ')}: {figures[key]}")
    lines.append(f"  failures: {len(figures['failures'])}")
    lines.extend(f"    {f}" for f in figures["failures"])
    return "\n".join(lines)


# --------------------------------------------------------------------------- the test


def test_sessions_killed_at_random_events_lose_nothing_and_resume(tmp_path):
    figures = run_batch(tmp_path, runs=30, jobs=4, seed=2026)
    print("\n" + format_figures(figures))
    assert figures["failures"] == []
    assert figures["runs"] == 30 and figures["killed"] >= 25
    assert figures["recovered"] == figures["killed"] and figures["events_lost"] == 0
    assert figures["torn_writes_added"] >= 1
    low, _, high = figures["kill_line_min_median_max"]
    assert low < 40 and high > 120  # kills spread over the session


# --------------------------------------------------------------------------- read-only / full
# (see the module docstring)


def tree_state(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (relative name -> content)."""
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


class FaultyFolder:
    """Make file operations under one folder fail as on a read-only or full file system.

    ``open_error``: opening a file there for writing fails with that errno (EROFS, EACCES).
    ``write_error`` with ``writes_left``: after that many more ``os.write`` calls on files
    opened there, writes fail with that errno (ENOSPC); ``short``: the failing write first
    writes half of its data, as a write that runs out of space part-way. ``fsync_error``:
    ``os.fsync`` of such files fails with that errno (EIO).
    """

    def __init__(self, monkeypatch, folder: Path):
        self.folder = os.path.realpath(folder)
        self.fds: set[int] = set()
        self.open_error: int | None = None
        self.write_error: int | None = None
        self.writes_left = 0
        self.short = False
        self.fsync_error: int | None = None
        self.failures = 0
        self._open, self._write, self._close, self._fsync = os.open, os.write, os.close, os.fsync
        monkeypatch.setattr(os, "open", self.open)
        monkeypatch.setattr(os, "write", self.write)
        monkeypatch.setattr(os, "close", self.close)
        monkeypatch.setattr(os, "fsync", self.fsync)

    def _inside(self, path) -> bool:
        try:
            real = os.path.realpath(os.fsdecode(path))
        except (TypeError, ValueError):
            return False
        return real == self.folder or real.startswith(self.folder + os.sep)

    def _raise(self, code: int, path=None):
        self.failures += 1
        raise OSError(code, os.strerror(code), *(() if path is None else (os.fsdecode(path),)))

    def open(self, path, flags, mode=0o777, *, dir_fd=None):
        inside = dir_fd is None and self._inside(path)
        writing = flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC)
        if inside and writing and self.open_error is not None:
            self._raise(self.open_error, path)
        fd = self._open(path, flags, mode, dir_fd=dir_fd)
        if inside:
            self.fds.add(fd)
        return fd

    def write(self, fd, data):
        if fd in self.fds and self.write_error is not None:
            if self.writes_left <= 0:
                if self.short and len(data) > 1:
                    self._write(fd, bytes(data[: len(data) // 2]))
                self._raise(self.write_error)
            self.writes_left -= 1
        return self._write(fd, data)

    def fsync(self, fd):
        if fd in self.fds and self.fsync_error is not None:
            self._raise(self.fsync_error)
        return self._fsync(fd)

    def close(self, fd):
        self.fds.discard(fd)
        return self._close(fd)


def _small_ledger(folder: Path) -> bytes:
    ledger = Ledger(folder)
    ledger.assign("OLD1", "ef")
    ledger.assign("OLD2", "nf")
    return (folder / "assignments.json").read_bytes()


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES, errno.ENOSPC])
def test_a_read_only_or_full_folder_refuses_to_start(tmp_path, monkeypatch, code):
    folder = tmp_path / "sessions"
    folder.mkdir()
    ledger_before = _small_ledger(folder)
    state = tree_state(folder)
    faulty = FaultyFolder(monkeypatch, folder)
    if code == errno.ENOSPC:
        faulty.write_error = code  # files open, but nothing can be written
    else:
        faulty.open_error = code
    with pytest.raises(LfdError) as info:
        Session.start(default_study(), folder, "P01", "auto", seed=1)
    error = info.value
    assert error.where == str(folder)
    assert os.strerror(code) in error.message and "no session was started" in error.message
    assert str(folder) in error.hint  # the participant's screen shows message + hint only
    assert faulty.failures >= 1
    monkeypatch.undo()
    assert tree_state(folder) == state  # no log, no ledger record, no probe file left behind
    assert (folder / "assignments.json").read_bytes() == ledger_before
    # the ledger itself refuses clearly too (it is also used on its own)
    faulty = FaultyFolder(monkeypatch, folder)
    faulty.open_error = errno.EROFS
    with pytest.raises(LfdError) as info:
        Ledger(folder / "fresh").assign("P02", "auto")
    assert str(folder / "fresh") in str(info.value)
    assert "Read-only file system" in str(info.value)


def _drive(session: Session, teacher: BasicTeacher, events: int) -> None:
    for _ in range(events):
        session.submit(*teacher.act(session.engine))


@pytest.mark.parametrize(
    "how, after", [("enospc", 37), ("short_write", 90), ("enospc", 118), ("eio_fsync", 61)]
)
def test_the_disk_fills_mid_session_then_it_stops_safely_and_resumes(
    tmp_path, monkeypatch, how, after
):
    """`after` records are logged; then every write (or fsync) fails, as on a full disk."""
    folder = tmp_path / "sessions"
    config = default_study()
    session = Session.start(config, folder, "P01", "nf", seed=after)
    teacher = BasicTeacher(np.random.default_rng(after))
    while session.writer.seq < after:
        session.submit(*teacher.act(session.engine))
    faulty = FaultyFolder(monkeypatch, folder)
    faulty.fds.add(session.writer._fd)  # opened before the fault was installed
    if how == "eio_fsync":
        faulty.fsync_error = errno.EIO
    else:
        faulty.write_error, faulty.short = errno.ENOSPC, how == "short_write"
    written = session.path.read_bytes()
    with pytest.raises(LfdError) as info:
        drive_session(session, teacher)
    monkeypatch.undo()  # space is back
    message = str(info.value)
    assert message.startswith(
        f"{session.path}: the session stopped safely: the log could not be written"
    )
    assert f"everything up to event {session.writer.seq} is kept" in message
    assert "then resume the session" in message
    with pytest.raises(LfdError, match="stopped safely"):  # and it stays stopped
        session.submit(*teacher.act(session.engine))
    session.close()
    kept = session.path.read_bytes()
    assert kept.startswith(written) and kept.endswith(
        b"\n"
    )  # every complete line kept, no half line
    check = check_log(session.path, [check_protocol])
    assert check.problems == [] and check.notes == ["incomplete (no end event)"]
    assert check.log.last_seq == session.writer.seq
    resumed, notes = Session.resume(folder, "P01", config)
    drive_session(resumed, BasicTeacher(np.random.default_rng(7)))
    resumed.close()
    final = resumed.path.read_bytes()
    assert final.startswith(kept)
    check = check_log(resumed.path, [check_protocol])
    assert check.problems == [] and check.log.complete
    assert check.log.events[-1]["how"] == "completed"
    assert replay(resumed.path).differences == []
    assert Ledger(folder).counts()["nf"] == {"assigned": 1, "completed": 1}


# --------------------------------------------------------------------------- real mounts


def _mount(*args: str) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    return subprocess.run(["mount", *args], capture_output=True).returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


@contextmanager
def read_only_bind(source: Path, target: Path):
    target.mkdir(parents=True, exist_ok=True)
    if not _mount("--bind", str(source), str(target)):
        pytest.skip("cannot bind-mount here (needs root and mount permission)")
    try:
        if not _mount("-o", "remount,bind,ro", str(target)):
            pytest.skip("cannot remount read-only here")
        yield target
    finally:
        _umount(target)


@contextmanager
def tiny_tmpfs(target: Path, size: str):
    target.mkdir(parents=True, exist_ok=True)
    if not _mount("-t", "tmpfs", "-o", f"size={size},mode=0700", "tmpfs", str(target)):
        pytest.skip("cannot mount a tmpfs here (needs root and mount permission)")
    try:
        yield target
    finally:
        _umount(target)


def lfdtui(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout,
    )


def test_a_real_read_only_folder_refuses_start_and_resume(tmp_path):
    source = tmp_path / "src"
    config = default_study()
    session = Session.start(config, source, "P01", "ef", seed=5)
    _drive(session, BasicTeacher(np.random.default_rng(5)), 20)
    session.close()
    state = tree_state(source)
    with read_only_bind(source, tmp_path / "ro") as ro:
        started = lfdtui("simulate", "-n", "1", "--seed", "3", "--out", ro)
        resumed = lfdtui("resume", "P01", "--sessions", ro, "--teacher", "basic")
    for result in (started, resumed):
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert result.stderr.startswith(
            f"error: {ro}: cannot write session logs in this folder (Read-only file system)"
        )
        assert len(result.stderr.strip().splitlines()) == 1
    assert tree_state(source) == state


def test_a_real_full_disk_refuses_to_start(tmp_path):
    with tiny_tmpfs(tmp_path / "full", "64k") as full:
        result = lfdtui("simulate", "-n", "1", "--seed", "3", "--out", full)
        left = tree_state(full)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.startswith(
        f"error: {full}: cannot write session logs in this folder (No space left on device)"
    )
    assert left == {}  # no ledger record, no half-made log, no probe file


def test_a_real_disk_filling_up_mid_session_stops_it_safely_then_it_resumes(tmp_path):
    with tiny_tmpfs(tmp_path / "disk", "1m") as disk:
        out = disk / "sessions"
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "simulate",
                "-n",
                "1",
                "--seed",
                "11",
                "--out",
                str(out),
                "--pace",
                "0.01",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        deadline = time.monotonic() + 60
        log = None
        while time.monotonic() < deadline:
            log = _only_log(out)
            if log is not None and log.read_bytes().count(b"\n") >= 40:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.005)
        with open(disk / "filler", "wb") as filler:  # another program fills the disk
            try:
                while True:
                    filler.write(os.urandom(1 << 16))
                    filler.flush()
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 2 and "Traceback" not in stderr, stderr
        kept = log.read_bytes()
        last = json.loads(kept.split(b"\n")[-2])["seq"]
        # the disk fills at the log's line or, just after it, at the ledger's copy of its head
        assert stderr.strip() in [
            f"error: {log}: the session stopped safely: the {what} could not be written (No "
            f"space left on device); everything up to event {last} is kept (fix the problem "
            f"(e.g. free disk space), then resume the session)"
            for what in ("log", "ledger")
        ]
        assert kept.endswith(b"\n")
        check = check_log(log, [check_protocol])
        assert check.problems == [] and check.notes == ["incomplete (no end event)"]
        refused = lfdtui("resume", "sim-11-000", "--sessions", out, "--teacher", "basic")
        assert refused.returncode == 2 and "No space left on device" in refused.stderr
        assert log.read_bytes() == kept  # a refused resume writes nothing
        (disk / "filler").unlink()  # space is back
        resumed = lfdtui("resume", "sim-11-000", "--sessions", out, "--teacher", "basic")
        assert resumed.returncode == 0, resumed.stderr
        final = log.read_bytes()
        verified = lfdtui("replay", log, "--headless", "--verify")
    assert final.startswith(kept)
    assert verified.returncode == 0, verified.stdout


# --------------------------------------------------------------------------- standalone


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Kill simulated sessions at random events, "
        "resume them, and count what was lost."
    )
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--exec",
        action="store_true",
        help="start each command as a fresh `python -m lfdtui` process",
    )
    parser.add_argument("--keep", type=Path, help="keep the logs in this (new) folder")
    args = parser.parse_args(argv)
    root = args.keep or Path(tempfile.mkdtemp(prefix="lfdtui-faults-"))
    root.mkdir(parents=True, exist_ok=True)
    count = [0]

    def progress(run: Run) -> None:
        count[0] += 1
        state = (
            "FAILED"
            if run.failures
            else (
                f"killed at line {run.kill_line:d} ({run.kill_step})"
                if run.killed
                else "finished before the kill"
            )
        )
        print(f"[{count[0]}/{args.runs}] seed {run.seed}: {state}", flush=True)

    figures = run_batch(
        root, args.runs, args.jobs, args.seed, "exec" if args.exec else "fork", progress
    )
    print(format_figures(figures))
    if args.keep is None and not figures["failures"]:
        shutil.rmtree(root, ignore_errors=True)
    else:
        print(f"logs kept in {root}")
    return 1 if figures["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
