"""Sessions: the log header, durable and contiguous records, file names, refusals, and
condition balancing when many sessions start at the same moment."""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import platform
import re
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy
import pytest
import scipy

import lfdtui
from lfdtui.errors import LfdError
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store import log_writer
from lfdtui.store.ledger import Ledger
from lfdtui.store.log import parse_utc
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import default_study, load_study, study_from_text
from lfdtui.study.engine import check_protocol
from lfdtui.study.schema import LOG_SCHEMA_VERSION
from lfdtui.world import load_map

STUDY = """
[study]
name = "pilot-2"

[demonstrations]
per_set = 2

[protocol]
max_sets = 2
min_sets = 2
"""


def study_file(tmp_path: Path) -> Path:
    path = tmp_path / "pilot.toml"
    path.write_text(STUDY, encoding="utf-8")
    return path


def test_header_fields(tmp_path):
    path = study_file(tmp_path)
    config = load_study(path)
    before = datetime.now(UTC)
    session = Session.start(
        config, tmp_path / "s", "P01", "nf", seed=987654321, terminal_size=(100, 30)
    )
    session.close()
    header = read_log(session.path).header
    assert header["type"] == "header" and header["schema"] == LOG_SCHEMA_VERSION == 4
    assert header["versions"] == {
        "lfdtui": lfdtui.__version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
    }
    assert header["study"] == config.to_dict()
    assert header["study"]["text"] == STUDY
    assert header["study_sha256"] == hashlib.sha256(STUDY.encode()).hexdigest() == config.sha256
    assert header["study_name"] == "pilot-2"
    map_text = load_map(config.map).text
    assert header["map_text"] == map_text
    assert header["map_sha256"] == hashlib.sha256(map_text.encode()).hexdigest()
    assert header["practice_map_text"] == load_map(config.practice.map).text
    assert header["seed"] == 987654321
    assert header["participant"] == "P01"
    assert header["condition"] == "nf" and header["condition_mode"] == "nf"
    assert header["terminal_size"] == [100, 30]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", header["started_utc"])
    started = parse_utc(header["started_utc"])
    assert before - timedelta(seconds=1) <= started <= datetime.now(UTC)
    # file name: participant_study_time, from the header's start time
    stamp = started.strftime("%Y%m%dT%H%M%SZ")
    assert session.path.name == f"P01_pilot-2_{stamp}.jsonl"
    assert session.path.parent == tmp_path / "s"


def test_every_record_is_fsynced_and_seq_is_contiguous(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    # log_writer.os is the os module: this counts every fsync in the process (ledger too)
    monkeypatch.setattr(log_writer.os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    config = load_study(study_file(tmp_path))
    session = Session.start(config, tmp_path / "s", "P02", "ef", seed=4)
    log_fd = session.writer._fd  # open for the whole session, so no other file shares it
    synced = lambda: sum(1 for fd in calls if fd == log_fd)  # noqa: E731
    assert synced() == 2  # the header line and the first step record
    teacher = BasicTeacher(numpy.random.default_rng(4))
    while session.step.name != "ended":
        n = synced()
        logged = session.submit(*teacher.act(session.engine))
        assert synced() - n >= len(logged), logged  # each record synced before submit returns
    total = synced()
    session.close()
    lines = session.path.read_bytes().split(b"\n")
    assert lines[-1] == b""
    assert total >= len(lines) - 1  # the header and every event line
    events = [json.loads(line) for line in lines[1:-1]]
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    assert events[-1]["type"] == "end" and events[-1]["how"] == "completed"
    assert replay(session.path).differences == []


def test_second_session_for_the_same_id_is_refused(tmp_path):
    config = default_study()
    first = Session.start(config, tmp_path, "P03", "ef", seed=1)
    first.submit("continue", {})
    first.close()
    content = first.path.read_bytes()
    with pytest.raises(LfdError) as info:
        Session.start(config, tmp_path, "P03", "auto", seed=2)
    assert "already has a session" in info.value.message
    assert info.value.hint == "resume it with: lfdtui resume P03"
    assert info.value.where == str(first.path)
    assert first.path.read_bytes() == content
    assert [p.name for p in tmp_path.glob("*.jsonl")] == [first.path.name]
    assert len(Ledger(tmp_path).records()) == 1  # nobody was assigned for the refused start


@pytest.mark.parametrize("pid", ["../x", "", "a" * 65, "a/b", ".hidden", "-x", "P 1"])
def test_unsafe_participant_ids_are_refused(tmp_path, pid):
    folder = tmp_path / "s"
    with pytest.raises(LfdError) as info:
        Session.start(default_study(), folder, pid, "ef", seed=1)
    assert "letters, digits" in info.value.hint
    assert not folder.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(LfdError):
        Session.resume(folder, pid)


def test_unknown_condition_is_refused(tmp_path):
    with pytest.raises(LfdError, match="unknown condition 'xf'"):
        Session.start(default_study(), tmp_path, "P04", "xf")
    assert list(tmp_path.iterdir()) == []


def test_the_engine_is_built_with_the_condition_the_ledger_assigns(tmp_path, monkeypatch):
    """The engine is made once the ledger has assigned (no placeholder condition);
    an engine that cannot be built takes the assignment back and leaves no log."""
    import lfdtui.store.session as session_module

    built = []

    class Recording(session_module.StudyEngine):
        def __init__(self, config, condition, *args, **kwargs):
            built.append((condition, [r["condition"] for r in Ledger(tmp_path).records()]))
            super().__init__(config, condition, *args, **kwargs)

    monkeypatch.setattr(session_module, "StudyEngine", Recording)
    config = study_from_text('[study]\nassignment = "alternation"\n')  # nf follows a forced ef
    Session.start(config, tmp_path, "P05", "ef", seed=1).close()
    second = Session.start(config, tmp_path, "P06", "auto", seed=2)
    second.close()
    assert built == [("ef", ["ef"]), ("nf", ["ef", "nf"])]
    assert second.engine.condition == second.header["condition"] == "nf"

    def broken(*args, **kwargs):
        raise ValueError("no engine")

    monkeypatch.setattr(session_module, "StudyEngine", broken)
    with pytest.raises(ValueError, match="no engine"):
        Session.start(config, tmp_path, "P07", "auto", seed=3)
    assert [r["participant"] for r in Ledger(tmp_path).records()] == ["P05", "P06"]
    assert not list(tmp_path.glob("P07_*"))
    monkeypatch.setattr(session_module, "StudyEngine", Recording)
    Session.start(config, tmp_path, "P07", "auto", seed=3).close()  # its lock was released


def test_quit_then_resume_continues_where_it_stopped(tmp_path):
    config = load_study(study_file(tmp_path))
    session = Session.start(config, tmp_path, "P05", "ef", seed=8)
    teacher = BasicTeacher(numpy.random.default_rng(8))
    while session.step.name != "practice_feedback":
        session.submit(*teacher.act(session.engine))
    logged = session.submit("quit", {})
    session.close()
    assert [(e["type"], e.get("how")) for e in logged] == [("quit", None), ("end", "quit")]
    resumed, notes = Session.resume(tmp_path, "P05", config)
    assert notes == []
    assert resumed.step.name == "practice_feedback"
    drive_session(resumed, teacher)
    resumed.close()
    log = read_log(resumed.path)
    kinds = [e["type"] for e in log.events]
    i = kinds.index("quit")
    assert kinds[i : i + 4] == ["quit", "end", "resumed", "step"]
    assert log.events[i + 2]["after_seq"] == log.events[i + 1]["seq"]
    assert log.events[i + 3]["name"] == "practice_feedback"
    assert log.events[-1]["how"] == "completed"
    assert check_protocol(log) == [] and replay(resumed.path).differences == []
    assert Ledger(tmp_path).counts()["ef"] == {"assigned": 1, "completed": 1}


# --------------------------------------------------------------------------- concurrency


def _start_one(folder: str, index: int, barrier) -> None:
    """Runs in its own process: wait for all, then start a session with condition 'auto'."""
    barrier.wait(timeout=60)
    session = Session.start(default_study(), Path(folder), f"p{index}", "auto", seed=index)
    session.close()


def test_twenty_simultaneous_auto_sessions_split_ten_ten(tmp_path):
    """20 separate processes start an 'auto' session at the same moment (a barrier).

    The forkserver context preloads lfdtui once, so the children start fast but are still
    separate processes sharing nothing but the sessions folder (like 20 SSH logins).
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["lfdtui.store.session", "lfdtui.study.config"])
    barrier = context.Barrier(20)
    folder = tmp_path / "sessions"
    processes = [
        context.Process(target=_start_one, args=(str(folder), i, barrier)) for i in range(20)
    ]
    for p in processes:
        p.start()
    deadline = time.monotonic() + 90
    for p in processes:
        p.join(timeout=max(1.0, deadline - time.monotonic()))
    assert [p.exitcode for p in processes] == [0] * 20
    ledger = Ledger(folder)
    assert ledger.counts() == {
        "ef": {"assigned": 10, "completed": 0},
        "nf": {"assigned": 10, "completed": 0},
    }
    records = ledger.records()
    assert sorted(r["participant"] for r in records) == sorted(f"p{i}" for i in range(20))
    logs = sorted(folder.glob("*.jsonl"))
    assert len(logs) == 20
    headers = [read_log(p).header for p in logs]
    assert sorted(h["condition"] for h in headers) == ["ef"] * 10 + ["nf"] * 10
    by_pid = {r["participant"]: r["condition"] for r in records}
    assert all(
        h["condition"] == by_pid[h["participant"]] and h["condition_mode"] == "auto"
        for h in headers
    )
