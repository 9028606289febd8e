"""One writer per log: the session lock (issue: two `lfdtui resume P07` interleaved one log)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import BasicTeacher
from lfdtui.store.ledger import Ledger
from lfdtui.store.lock import SessionLock, SessionLocked, lock_holder, lock_path, log_lock_holder
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text

HOLD = textwrap.dedent("""
    import sys, time
    from lfdtui.study.config import study_from_text
    from lfdtui.store.session import Session
    from helpers import SMALL_STUDY
    session, _ = Session.resume(sys.argv[1], "P07", study_from_text(SMALL_STUDY))
    print("holding", flush=True)
    time.sleep(120)
""")


def _quit_session(folder: Path, events: int = 6) -> Path:
    """A started session of P07, `events` teacher events in, then quit (resumable)."""
    session = Session.start(study_from_text(SMALL_STUDY), folder, "P07", "ef", seed=3)
    teacher = BasicTeacher(np.random.default_rng(1))
    for _ in range(events):
        session.submit(*teacher.act(session.engine))
    session.submit("quit", {})
    session.close()
    return session.path


@pytest.fixture
def holder(tmp_path):
    """A second process that resumed P07's session and keeps it open."""
    path = _quit_session(tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=Path(__file__).parent.parent,
    )
    assert proc.stdout.readline().strip() == "holding"
    yield tmp_path, path, proc
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def test_a_second_resume_is_refused_naming_the_holder_and_the_log_stays_intact(holder):
    folder, path, proc = holder
    before = path.read_bytes()
    with pytest.raises(SessionLocked) as refused:
        Session.resume(folder, "P07", study_from_text(SMALL_STUDY))
    message = str(refused.value)
    assert f"pid {proc.pid} on {socket.gethostname()} since 20" in message
    assert f"kill {proc.pid}" in message and "nothing was written" in message
    assert path.read_bytes() == before
    assert check_log(path).ok


def test_a_start_while_another_process_starts_the_same_participant_is_refused(tmp_path):
    (tmp_path / "x").mkdir()
    folder = tmp_path / "x"
    with SessionLock.acquire(folder, "P08", command="lfdtui run -p P08"):
        with pytest.raises(SessionLocked, match="lfdtui run -p P08"):
            Session.start(study_from_text(SMALL_STUDY), folder, "P08", "auto", seed=1)
    assert Ledger(folder).records() == []
    assert list(folder.glob("*.jsonl")) == []


def test_the_lock_dies_with_its_process_so_a_resume_after_a_kill_works(holder):
    folder, path, proc = holder
    held = lock_holder(folder, "P07")
    assert held.held and held.pid == proc.pid and held.process_alive
    assert log_lock_holder(path) == held
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    gone = lock_holder(folder, "P07")
    assert gone is not None and not gone.held and gone.pid == proc.pid
    assert gone.process_alive is False
    session, _ = Session.resume(folder, "P07", study_from_text(SMALL_STUDY))
    try:
        assert lock_holder(folder, "P07").pid == os.getpid()
    finally:
        session.close()
    assert lock_holder(folder, "P07") is None  # a clean release removes the lock file
    assert [e["type"] for e in read_log(path).events].count("resumed") == 2


def test_two_cli_resumes_at_once_one_refused_with_one_error_line(holder):
    folder, path, proc = holder
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "lfdtui",
            "resume",
            "P07",
            "--sessions",
            str(folder),
            "--teacher",
            "basic",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "COLUMNS": "400"},
    )
    assert result.returncode == 2  # every LfdError exits 2
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith("error: ") and f"pid {proc.pid}" in lines[0]
    assert "Traceback" not in result.stderr
    assert check_log(path).ok


def test_a_deleted_lock_file_lets_no_second_writer_in(holder):
    folder, path, proc = holder
    lock_path(folder, "P07").unlink()  # the participant lock no longer names the holder
    before = path.read_bytes()
    with pytest.raises(SessionLocked) as refused:
        Session.resume(folder, "P07", study_from_text(SMALL_STUDY))
    assert f"pid {proc.pid}" in str(refused.value) and str(path) in str(refused.value)
    assert path.read_bytes() == before
    assert check_log(path).ok
    held = log_lock_holder(path)  # the log's own lock still answers who writes it
    assert held is not None and held.held and held.pid == proc.pid


def test_lock_holder_is_read_only(tmp_path):
    assert lock_holder(tmp_path, "P01") is None
    assert not lock_path(tmp_path, "P01").exists()
    with SessionLock.acquire(tmp_path, "P01", command="test") as lock:
        before = lock.path.read_bytes()
        holder = lock_holder(tmp_path, "P01")
        assert (holder.held, holder.pid, holder.command) == (True, os.getpid(), "test")
        assert lock.path.read_bytes() == before
        with pytest.raises(SessionLocked):  # in one process, too (flock is per open file)
            SessionLock.acquire(tmp_path, "P01")
    assert not lock.path.exists()


def test_a_symlinked_lock_file_is_refused(tmp_path):
    target = tmp_path / "elsewhere"
    target.write_text("keep\n")
    lock_path(tmp_path, "P01").symlink_to(target)
    with pytest.raises(Exception) as refused:
        SessionLock.acquire(tmp_path, "P01")
    assert "symlink" in str(refused.value)
    assert target.read_text() == "keep\n"


def test_a_release_while_another_waits_never_gives_two_holders(tmp_path):
    """The releasing holder unlinks the file; a waiter that opened the old file must not
    think it holds the lock of the new one."""
    first = SessionLock.acquire(tmp_path, "P01")
    stale_fd = os.open(first.path, os.O_RDWR)
    first.release()
    second = SessionLock.acquire(tmp_path, "P01")
    try:
        import fcntl

        fcntl.flock(stale_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the old inode: lockable
        with pytest.raises(SessionLocked):
            SessionLock.acquire(tmp_path, "P01")  # but the live path is still held
    finally:
        os.close(stale_fd)
        second.release()
