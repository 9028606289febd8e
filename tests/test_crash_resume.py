"""Crash safety with real processes, and resume.

A `lfdtui simulate` process is killed (SIGKILL, or SIGHUP as when an SSH link drops) at
several points of a session; the log it leaves must pass `lfdtui log check`, `lfdtui resume
--teacher basic` must complete the session, and the completed log must pass `log check` and
`replay --headless --verify`. All scenarios run in parallel (one module-scoped fixture) to
keep the suite fast; each is asserted by its own test.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from helpers import cut_log_as_killed
from lfdtui.errors import LfdError
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store.ledger import Ledger
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import default_study, load_study
from lfdtui.study.engine import check_protocol

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

ENV = {**os.environ, "COLUMNS": "400", "PYTHONDONTWRITEBYTECODE": "1", "NO_COLOR": "1"}
GARBAGE = b'{"type":"move","seq":999,"t_utc":"2026-12-1'


def lfdtui(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """`lfdtui ARGS`; `timeout` only tells a hang from a machine busy with the other xdist
    workers (a resume, the rest of a session, took more than 120 s at load 30)."""
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout,
    )


def complete_events(data: bytes) -> list[dict]:
    """The events on the complete lines of a log being written (header skipped)."""
    lines = data.split(b"\n")[:-1]
    return [json.loads(line) for line in lines[1:]]


def open_demo(events: list[dict]) -> dict | None:
    """The choose_start of a demonstration still in progress at the end of `events`."""
    current = None
    for e in events:
        if e["type"] == "choose_start":
            current = e
        elif e["type"] == "demo_end":
            current = None
    return current


def last_step(events: list[dict]) -> str | None:
    steps = [e["name"] for e in events if e["type"] == "step"]
    return steps[-1] if steps else None


def far_start(events: list[dict], step: str) -> bool:
    """The last event starts a demonstration (in `step`) at least 5 moves from its target, so
    the demonstration is still open a few events later, when the signal lands."""
    e = events[-1] if events else None
    if not e or e["type"] != "choose_start" or last_step(events) != step:
        return False
    distance = (
        e["distance_preferred"] if e["target"] == "preferred" else e["distance_non_preferred"]
    )
    return distance >= 5


@dataclass
class Scenario:
    name: str
    signal: int
    trigger: object  # fn(events) -> bool: send the signal now
    seed: int
    half_line: bool = False  # append a half-written line after the kill
    condition: str = "auto"
    mid_demo: bool = False  # the trigger lands inside a demonstration
    # filled in by the fixture
    folder: Path | None = None
    proc: subprocess.Popen | None = None
    returncode: int | None = None
    killed: bytes = b""
    killed_events: list = field(default_factory=list)
    resume: subprocess.CompletedProcess | None = None
    replay: subprocess.CompletedProcess | None = None

    @property
    def participant(self) -> str:
        return f"sim-{self.seed}-000"

    @property
    def log(self) -> Path:
        (path,) = self.folder.glob("*.jsonl")
        return path


SCENARIOS = [
    Scenario("kill_early", signal.SIGKILL, lambda ev: len(ev) >= 3, seed=40),
    Scenario(
        "kill_mid_demonstration",
        signal.SIGKILL,
        lambda ev: len(ev) > 40 and far_start(ev, "demonstration"),
        seed=41,
        mid_demo=True,
    ),
    Scenario("kill_late", signal.SIGKILL, lambda ev: len(ev) >= 100, seed=42, condition="nf"),
    Scenario(
        "hup_mid_practice",
        signal.SIGHUP,
        lambda ev: far_start(ev, "practice"),
        seed=43,
        mid_demo=True,
    ),
    Scenario("hup_late", signal.SIGHUP, lambda ev: len(ev) >= 90, seed=44, condition="nf"),
    Scenario(
        "kill_then_half_line", signal.SIGKILL, lambda ev: len(ev) >= 60, seed=45, half_line=True
    ),
]
BY_NAME = {s.name: s for s in SCENARIOS}


def section(output: str, path: Path) -> str:
    """The part of a multi-file `log check` output about `path`."""
    lines = output.splitlines()
    start = lines.index(str(path))
    end = next((i for i in range(start + 1, len(lines)) if lines[i].endswith(".jsonl")), len(lines))
    return "\n".join(lines[start:end])


@pytest.fixture(scope="module")
def crashed(tmp_path_factory):
    root = tmp_path_factory.mktemp("crash")
    for s in SCENARIOS:
        s.folder = root / s.name
        s.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "simulate",
                "-n",
                "1",
                "--seed",
                str(s.seed),
                "--out",
                str(s.folder),
                "--pace",
                "0.02",
                "--condition",
                s.condition,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=ENV,
        )
    pending = list(SCENARIOS)
    deadline = time.monotonic() + 60
    try:
        while pending and time.monotonic() < deadline:
            for s in list(pending):
                logs = list(s.folder.glob("*.jsonl")) if s.folder.exists() else []
                if not logs:
                    continue
                events = complete_events(logs[0].read_bytes())
                if s.trigger(events):
                    s.proc.send_signal(s.signal)
                    pending.remove(s)
                elif s.proc.poll() is not None:
                    pending.remove(s)  # ended before the trigger: the tests will say so
            time.sleep(0.002)
    finally:
        for s in SCENARIOS:
            if s.proc.poll() is None and s in pending:
                s.proc.kill()
            s.returncode = s.proc.wait(timeout=30)
            s.proc.stderr.close()
    for s in SCENARIOS:
        s.killed = s.log.read_bytes()
        s.killed_events = complete_events(s.killed)
        if s.half_line:
            with open(s.log, "ab") as f:
                f.write(GARBAGE)
    # `log check` takes several files: one process checks every killed log
    before = lfdtui("log", "check", *[s.log for s in SCENARIOS])

    def finish(s: Scenario) -> None:
        s.resume = lfdtui("resume", s.participant, "--sessions", s.folder, "--teacher", "basic")
        s.replay = lfdtui("replay", s.log, "--headless", "--verify")

    with ThreadPoolExecutor(max_workers=3) as pool:
        list(pool.map(finish, SCENARIOS))
    after = lfdtui("log", "check", *[s.log for s in SCENARIOS])
    return {"before": before, "after": after}


@pytest.mark.parametrize("name", BY_NAME)
def test_the_process_died_mid_session(crashed, name):
    s = BY_NAME[name]
    assert s.returncode == -s.signal, s.returncode
    assigned = [r["condition"] for r in Ledger(s.folder).records()]  # auto: the study's blocks
    assert read_log(s.log).header["condition"] == (
        assigned[0] if s.condition == "auto" else s.condition
    )
    assert len(assigned) == 1
    assert s.killed_events and s.killed_events[-1]["type"] != "end"
    assert s.killed.endswith(b"\n")
    if s.mid_demo:
        assert open_demo(s.killed_events) is not None


@pytest.mark.parametrize("name", BY_NAME)
def test_the_killed_log_is_valid_and_resumable(crashed, name):
    s = BY_NAME[name]
    before = crashed["before"]
    assert before.returncode == 0, before.stdout + before.stderr
    assert "Traceback" not in before.stderr
    text = section(before.stdout, s.log)
    assert "ended: no (resumable)" in text and "note: incomplete (no end event)" in text
    assert text.rstrip().endswith("ok")
    half_line_note = (
        f"line {len(s.killed_events) + 2}: half-written last line ignored ({len(GARBAGE)} bytes)"
    )
    assert (half_line_note in text) == s.half_line


@pytest.mark.parametrize("name", BY_NAME)
def test_resume_completes_the_session(crashed, name):
    s = BY_NAME[name]
    assert s.resume.returncode == 0, s.resume.stderr
    assert s.resume.stdout.strip() == f"resumed and finished: {s.log}"
    assert ("ignored a half-written last line" in s.resume.stderr) == s.half_line
    data = s.log.read_bytes()
    assert data.startswith(s.killed)  # nothing written before the crash changed ...
    assert GARBAGE not in data  # ... and a half-written line is cut off
    log = read_log(s.log)
    assert log.truncated_tail is None
    events = log.events
    n = len(s.killed_events)
    assert events[:n] == s.killed_events
    # A kill between the lines of one event's records leaves the rest of them unlogged: resume
    # writes them back (and says so) before its `resumed` record.
    r = next(i for i in range(n, len(events)) if events[i]["type"] == "resumed")
    restored = re.search(r"restored (\d+) record", s.resume.stderr)
    assert r - n == (int(restored.group(1)) if restored else 0)
    assert events[r]["after_seq"] == events[r - 1]["seq"]
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    assert events[-1]["type"] == "end" and events[-1]["how"] == "completed"
    assert sum(e["type"] == "resumed" for e in events) == 1
    demo = open_demo(s.killed_events)
    if demo is not None:  # the demonstration cut off is logged as interrupted, then restarts
        assert "interrupted and restarts" in s.resume.stderr
        assert [e["type"] for e in events[n + 1 : n + 3]] == ["interrupt_demo", "demo_end"]
        end = events[n + 2]
        assert (end["valid"], end["reason"]) == (False, "interrupted")
        assert end["states"][0] == demo["cell"]
        nxt = events[n + 3]
        assert nxt["type"] == "step" and nxt["name"] == last_step(s.killed_events)
        assert nxt["attempt"] == end["attempt"] + 1
    ledger = Ledger(s.folder).records()
    assert [(r["participant"], r["completed_utc"] is not None) for r in ledger] == [
        (s.participant, True)
    ]


@pytest.mark.parametrize("name", BY_NAME)
def test_the_resumed_log_checks_and_replays(crashed, name):
    s = BY_NAME[name]
    after = crashed["after"]
    assert after.returncode == 0, after.stdout + after.stderr
    text = section(after.stdout, s.log)
    assert "ended: completed" in text and "1 resumes" in text and "problem" not in text
    assert s.replay.returncode == 0, s.replay.stdout
    assert s.replay.stdout.strip().endswith(
        f"verified: the engine reproduces every logged event of {s.log}"
    )


# --------------------------------------------------------------------------- resume, in process


def small_study(tmp_path: Path, text: str = "") -> Path:
    path = tmp_path / "study.toml"
    path.write_text(
        "[demonstrations]\nper_set = 2\n[protocol]\nmax_sets = 2\nmin_sets = 2\n" + text,
        encoding="utf-8",
    )
    return path


def start_and_stop(config, folder: Path, pid: str, until, seed: int = 3) -> Session:
    """Start a session and drive it until `until(session)`; then stop as a crash would (the
    log simply ends; the process would have died)."""
    session = Session.start(config, folder, pid, "ef", seed=seed)
    teacher = BasicTeacher(np.random.default_rng(seed))
    while not until(session):
        session.submit(*teacher.act(session.engine))
    session.close()
    return session


def test_resume_refuses_a_changed_study_file(tmp_path):
    path = small_study(tmp_path)
    config = load_study(path)
    session = start_and_stop(config, tmp_path / "s", "P1", lambda s: s.step.name == "practice")
    size = session.path.stat().st_size
    path.write_text(path.read_text() + "# edited after the session started\n", encoding="utf-8")
    result = lfdtui(
        "resume", "P1", "--sessions", tmp_path / "s", "--study", path, "--teacher", "basic"
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"error: {session.path}: the study configuration changed")
    assert "SHA-256" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    # the default study is not the one it ran with either
    with pytest.raises(LfdError, match="configuration changed"):
        Session.resume(tmp_path / "s", "P1", default_study())
    assert session.path.stat().st_size == size  # a refused resume writes nothing
    # the unchanged file resumes
    path.write_text(config.text, encoding="utf-8")
    resumed, _ = Session.resume(tmp_path / "s", "P1", load_study(path))
    drive_session(resumed, BasicTeacher(np.random.default_rng(0)))
    resumed.close()
    assert read_log(resumed.path).events[-1]["how"] == "completed"
    assert replay(resumed.path).differences == []


def test_resume_refuses_a_completed_session(tmp_path):
    config = load_study(small_study(tmp_path))
    session = start_and_stop(config, tmp_path, "P2", lambda s: s.step.name == "ended")
    content = session.path.read_bytes()
    result = lfdtui("resume", "P2", "--sessions", tmp_path, "--study", tmp_path / "study.toml")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == (
        f"error: {session.path}: the session ended (completed) and cannot be resumed"
    )
    assert session.path.read_bytes() == content
    missing = lfdtui("resume", "nobody", "--sessions", tmp_path)
    assert missing.returncode == 2 and "no session for participant 'nobody'" in missing.stderr


def test_a_demonstration_cut_mid_way_is_interrupted_and_restarted(tmp_path):
    config = load_study(small_study(tmp_path))

    def in_demo(s):
        return (
            s.step.name == "demonstration"
            and s.engine.demo.moves_used == 2
            and s.engine.sets_done == 0
        )

    session = start_and_stop(config, tmp_path, "P3", in_demo)
    cut = read_log(session.path).events
    resumed, notes = Session.resume(tmp_path, "P3", config)
    assert notes == ["the demonstration in progress was interrupted and restarts"]
    assert resumed.step.name == "demonstration" and resumed.engine.demo.start is None
    drive_session(resumed, BasicTeacher(np.random.default_rng(1)))
    resumed.close()
    events = read_log(resumed.path).events
    n = len(cut)
    assert [e["type"] for e in events[n : n + 4]] == [
        "resumed",
        "interrupt_demo",
        "demo_end",
        "step",
    ]
    end = events[n + 2]
    assert (end["valid"], end["reason"], end["practice"]) == (False, "interrupted", False)
    assert len(end["actions"]) == 2 and end["goal"] is None
    moves = [e for e in cut if e["type"] == "move"][-2:]
    assert end["actions"] == [m["action"] for m in moves]
    assert events[n + 3]["attempt"] == end["attempt"] + 1
    learned = [e for e in events if e["type"] == "learned"]
    assert learned[0]["demonstrations"] == 2  # the interrupted one does not count
    assert replay(resumed.path).differences == []
    assert check_log(resumed.path, [check_protocol]).ok


def test_a_log_cut_between_the_records_of_one_event_is_completed(tmp_path):
    """Each record is its own fsynced line: a kill can land after an event's first record
    and before the rest (here: the move that completes set 1, before its demo_end, learned
    and step records). Replay accepts such a log; resume writes the missing records."""
    config = load_study(small_study(tmp_path))
    whole = start_and_stop(config, tmp_path / "whole", "P4", lambda s: s.step.name == "ended")
    lines = whole.path.read_bytes().split(b"\n")
    events = [json.loads(line) for line in lines[1:-1]]
    k = next(i for i, e in enumerate(events) if e["type"] == "learned")
    assert [e["type"] for e in events[k - 2 : k + 2]] == ["move", "demo_end", "learned", "step"]
    folder = tmp_path / "cut"
    folder.mkdir()
    cut = folder / whole.path.name
    Ledger(folder).assign("P4", "ef", log_name=cut.name)
    cut_log_as_killed(cut, b"\n".join(lines[:k]) + b"\n")  # header + events[:k-1]: ends at the move
    result = replay(cut)
    assert result.differences == [] and result.unlogged == ("demo_end", "learned", "step")
    assert check_log(cut, [check_protocol]).ok
    resumed, notes = Session.resume(folder, "P4", config)
    assert notes == [
        "restored 3 record(s) of the last event that the interruption cut off: "
        "demo_end, learned, step"
    ]
    resumed.close()
    restored = read_log(cut).events

    def strip(e):  # prev: a digest of the times
        return {k: v for k, v in e.items() if k not in ("t_utc", "t_mono", "fit_seconds", "prev")}

    assert [strip(e) for e in restored[: k + 2]] == [strip(e) for e in events[: k + 2]]
    assert (
        restored[k + 2]["type"] == "resumed"
        and restored[k + 2]["after_seq"] == events[k + 1]["seq"]
    )
    assert resumed.step.name == "performance"
    assert replay(cut).differences == [] and check_log(cut, [check_protocol]).ok


def test_a_log_with_only_its_header_resumes_from_the_start(tmp_path):
    config = load_study(small_study(tmp_path))
    session = start_and_stop(config, tmp_path, "P5", lambda s: True)
    lines = session.path.read_bytes().split(b"\n")
    cut_log_as_killed(session.path, lines[0] + b"\n")  # killed right after the header
    assert replay(session.path).unlogged == ("step",)
    resumed, notes = Session.resume(tmp_path, "P5", config)
    resumed.close()
    assert notes == ["restored 1 record(s) of the last event that the interruption cut off: step"]
    events = read_log(session.path).events
    assert [(e["type"], e.get("name")) for e in events] == [
        ("step", "statement"),
        ("resumed", None),
    ]
    assert check_log(session.path, [check_protocol]).ok


def test_a_declined_session_cut_before_its_end_record_is_closed_not_resumed(tmp_path):
    config = load_study(small_study(tmp_path))
    session = Session.start(config, tmp_path, "P6", "nf", seed=1)
    session.submit("continue", {})
    session.submit("consent", {"agree": False})
    session.close()
    data = session.path.read_bytes()
    cut_log_as_killed(session.path, data[: data.rindex(b'{"type":"end"')])  # lost the end record
    with pytest.raises(LfdError, match=r"ended \(declined\) and cannot be resumed"):
        Session.resume(tmp_path, "P6", config)
    log = read_log(session.path)
    assert [e["type"] for e in log.events][-2:] == ["consent", "end"]
    assert log.events[-1]["how"] == "declined"
    with pytest.raises(LfdError, match=r"ended \(declined\)"):
        Session.resume(tmp_path, "P6", config)
