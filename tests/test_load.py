"""Load: ten sessions at once, each its own process, in one sessions folder.

Every process imports lfdtui, says it is ready, and waits for a "go" file; then all of them
start a session with condition ``auto`` (the ledger balances them, as `lfdtui run` does) at the
same moment, say so, and wait for a "drive" file, made once every session has started: so all
ten are open at once, by construction rather than by timing, when they drive to the end with
the scripted teacher. Proved: no log is clobbered (ten files, one participant each, each valid
and replayable), and the ledger is consistent (ten records, 5 ef / 5 nf, all completed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lfdtui.store.ledger import Ledger
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import replay
from lfdtui.study.engine import check_protocol

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

ENV = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NO_COLOR": "1"}
HANG = 600
"""Seconds a driver may take before the test calls it hung: ten whole sessions share the
cores with the other xdist workers (40 s in a serial run at load 2-5, 130 s at load 20)."""

DRIVER = r"""
import json, sys, time
from pathlib import Path
import numpy as np
from lfdtui.errors import LfdError
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.study.config import study_from_text
from lfdtui.store.session import Session

folder, participant, seed = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
go, drive = Path(sys.argv[4]), Path(sys.argv[5])
config = study_from_text("[study]\nblock_size = 10\n")  # ten sessions: one balanced block
print("ready", flush=True)
while not go.exists():
    time.sleep(0.0005)
try:
    session = Session.start(config, folder, participant, "auto", seed=seed)
except LfdError as exc:
    print(json.dumps({"refused": str(exc)}), flush=True)
    sys.exit(2)
print("started", flush=True)
while not drive.exists():
    time.sleep(0.0005)
try:
    drive_session(session, BasicTeacher(np.random.default_rng(seed)), pace=0.002)
finally:
    session.close()
print(json.dumps({"path": str(session.path), "condition": session.header["condition"]}), flush=True)
"""


def run_at_once(folder: Path, participants: list[str], seeds: list[int]) -> list[tuple[int, dict]]:
    """Start one driver process per participant and release them together; once every one has
    started its session (or been refused), let them drive; wait for all. One (exit code, last
    line's JSON) per participant."""
    go, drive = folder.parent / f"go-{folder.name}", folder.parent / f"drive-{folder.name}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", DRIVER, str(folder), pid, str(seed), str(go), str(drive)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        for pid, seed in zip(participants, seeds, strict=True)
    ]
    for proc in procs:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
    go.touch()
    opened = [proc.stdout.readline().strip() for proc in procs]  # "started", or a refusal
    drive.touch()
    results = []
    for proc, first in zip(procs, opened, strict=True):
        out, err = proc.communicate(timeout=HANG)
        assert "Traceback" not in err, err
        last = (out.strip().splitlines() or [first])[-1]  # a refusal is its first line
        results.append((proc.returncode, json.loads(last)))
    return results


def test_ten_concurrent_sessions_in_one_folder(tmp_path):
    folder = tmp_path / "sessions"
    participants = [f"P{i:02d}" for i in range(10)]
    seeds = [100 + i for i in range(10)]
    results = run_at_once(folder, participants, seeds)
    assert [code for code, _ in results] == [0] * 10, results

    logs = sorted(folder.glob("*.jsonl"))
    assert len(logs) == 10  # one file per session: none clobbered, none merged
    for pid, seed, (_, result) in zip(participants, seeds, results, strict=True):
        path = Path(result["path"])
        assert path.parent == folder and path.name.startswith(f"{pid}_default_")
        log = read_log(path)
        assert log.header["participant"] == pid and log.header["seed"] == seed
        assert log.header["condition"] == result["condition"]
        check = check_log(path, [check_protocol])
        assert check.problems == [] and check.notes == [] and log.complete
        assert log.events[-1]["how"] == "completed"
        assert replay(path).differences == []

    records = Ledger(folder).records()
    assert sorted(r["participant"] for r in records) == participants  # 10 records, no double
    by_pid = {r["participant"]: r["condition"] for r in records}
    assert all(
        by_pid[pid] == result["condition"]
        for pid, (_, result) in zip(participants, results, strict=True)
    )
    assert Ledger(folder).counts() == {
        "ef": {"assigned": 5, "completed": 5},
        "nf": {"assigned": 5, "completed": 5},
    }
    leftovers = sorted(p.name for p in folder.iterdir() if p.suffix != ".jsonl")
    assert leftovers == [
        "assignment_secret",
        "assignments.json",
        "assignments.json.lock",
    ]  # no temporary files


def test_the_same_participant_started_four_times_at_once_never_clobbers(tmp_path):
    """A hostile race: four logins with one id at the same moment. The participant's session
    lock lets exactly one start; the others are refused with a clear message (naming the
    holder) before they touch the ledger."""
    folder = tmp_path / "sessions"
    results = run_at_once(folder, ["Psame"] * 4, [1, 2, 3, 4])
    started = [r for code, r in results if code == 0]
    refused = [r for code, r in results if code != 0]
    assert len(started) == 1 and len(refused) == 3
    for result in refused:
        assert (
            "is in use by another lfdtui process: pid" in result["refused"]
            or "already has a session" in result["refused"]
        ), result
    logs = sorted(folder.glob("*.jsonl"))
    assert sorted(str(p) for p in logs) == sorted(r["path"] for r in started)
    for path in logs:
        check = check_log(path, [check_protocol])
        assert check.problems == [] and check.log.complete
        assert replay(path).differences == []
    records = Ledger(folder).records()
    assert len(records) == len(logs)  # every refused start withdrew its assignment
    assert len({r["condition"] for r in records}) == 1  # one participant, one condition
