"""`lfdtui monitor`: the progress of each session (read-only), `--json`, and the live screen
at 80x24 in tmux with two sessions running, one of them killed, and the live watch of one."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.progress import folder_progress, session_progress
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text
from test_ssh import Tmux

IN_CI = bool(os.environ.get("LFDTUI_CI"))


def snapshot(folder: Path) -> dict:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_progress_flags_active_stalled_dropped_and_ended(tmp_path):
    config = study_from_text(SMALL_STUDY)
    session = Session.start(config, tmp_path, "M1", "ef", seed=1)
    session.submit("continue", {})
    session.submit("consent", {"agree": True})
    live = session_progress(session.path)
    assert (live.participant, live.condition, live.step, live.flag) == (
        "M1",
        "ef",
        "demographics",
        "active",
    )
    assert live.holder_alive and live.events == 5 and live.entry == "terminal"
    assert session_progress(session.path, stalled_after=0.0).flag == "stalled"
    session.close()  # no end event, nobody holds it: dropped
    dropped = session_progress(session.path)
    assert not dropped.holder_alive and dropped.flag == "dropped"
    done = session_progress(run_simulated_session(config, tmp_path, "M2", "nf", seed=2))
    assert done.flag == "completed" and done.demonstrations >= 2 and done.set >= 1
    assert 0.0 <= done.performance <= 1.0
    before = snapshot(tmp_path)
    rows, problems = folder_progress(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "lfdtui", "monitor", str(tmp_path), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert snapshot(tmp_path) == before  # read-only: not a byte, not a time
    data = json.loads(out.stdout)
    assert {r["participant"]: r["flag"] for r in data["sessions"]} == {
        "M1": "dropped",
        "M2": "completed",
    }
    assert data["unreadable"] == [] and problems == [] and len(rows) == 2


def wait_for_screen(tmux: Tmux, predicate, what: str, timeout: float = 40.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        screen = tmux.screen()
        if predicate(screen):
            return screen
        time.sleep(0.2)
    raise AssertionError(f"{what} did not appear; the screen shows:\n{tmux.screen()}")


def row_of(screen: str, pid: str) -> str:
    return next((line for line in screen.splitlines() if pid in line), "")


def test_monitor_in_tmux_follows_two_sessions_one_killed(tmp_path):
    tmux_path = shutil.which("tmux")
    if tmux_path is None:
        if IN_CI:
            pytest.fail("tmux is not installed; CI must install it")
        pytest.skip("tmux is not installed")
    sessions = tmp_path / "sessions"
    sims = [
        subprocess.Popen(
            [
                "timeout",
                "-k",
                "5",
                "150",
                sys.executable,
                "-m",
                "lfdtui",
                "simulate",
                "-n",
                "1",
                "--pace",
                "0.4",
                "--seed",
                str(seed),
                "--out",
                str(sessions),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        for seed in (1, 2)
    ]
    tmux = Tmux(tmux_path, f"lfdtui-monitor-{os.getpid()}")
    try:
        deadline = time.monotonic() + 60
        while len(list(sessions.glob("*.jsonl"))) < 2:
            assert time.monotonic() < deadline, "the simulated sessions did not start"
            time.sleep(0.2)
        tmux.start(f"exec {sys.executable} -m lfdtui monitor {sessions}")
        first = wait_for_screen(
            tmux,
            lambda s: "sim-1-000" in s and "sim-2-000" in s and s.count("active") >= 2,
            "two active sessions",
        )
        assert all(len(line) <= 80 for line in first.splitlines())
        later = wait_for_screen(
            tmux,
            lambda s: (
                row_of(s, "sim-1-000") != row_of(first, "sim-1-000")
                and row_of(s, "sim-2-000") != row_of(first, "sim-2-000")
            ),
            "both rows changing",
        )
        assert "alive" in row_of(later, "sim-1-000") and "alive" in row_of(later, "sim-2-000")
        os.killpg(sims[1].pid, signal.SIGKILL)  # one session's process dies
        sims[1].wait(10)
        dropped = wait_for_screen(tmux, lambda s: "dropped" in row_of(s, "sim-2-000"), "dropped")
        assert "alive" not in row_of(dropped, "sim-2-000")
        assert "active" in row_of(dropped, "sim-1-000")
        tmux("send-keys", "-t", "study", "Home")  # the first row: sim-1-000
        tmux("send-keys", "-t", "study", "Enter")
        watch = wait_for_screen(tmux, lambda s: "watching sim-1-000" in s and "#" in s, "the watch")
        last_seq = max(int(w[1:]) for w in watch.split() if w.startswith("#") and w[1:].isdigit())
        wait_for_screen(
            tmux,
            lambda s: any(
                w.startswith("#") and w[1:].isdigit() and int(w[1:]) > last_seq for w in s.split()
            ),
            "new events in the watch",
        )
        tmux("send-keys", "-t", "study", "Escape")
        wait_for_screen(tmux, lambda s: "participant" in s and "sim-2-000" in s, "the list again")
    finally:
        tmux("kill-server")
        for sim in sims:
            try:
                os.killpg(sim.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            sim.wait(10)


def test_the_follow_view_names_a_terminal_session_as_the_table_does():
    from lfdtui.tui.monitor import header_line

    header = {"participant": "P01", "condition": "ef", "started_utc": "2026-12-24T10:00:00Z"}
    assert header_line(header) == (
        "header: participant=P01 condition=ef entry=terminal started_utc=2026-12-24T10:00:00Z"
    )
    assert "entry=link " in header_line(header | {"entry": "link"})
