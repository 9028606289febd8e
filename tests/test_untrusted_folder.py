"""An untrusted sessions folder stays untrusted (issue: symlinked logs were appended to outside
the folder, a FIFO hung every command, /dev/zero raised MemoryError, a 777 folder of another
user was used, a planted log won `resume`, a 200 MB line was read whole)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.errors import LfdError
from lfdtui.store.log import LogError, parse_utc, session_file_name
from lfdtui.store.log_reader import MAX_LINE_BYTES, read_log
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text


def lfdtui(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "COLUMNS": "400"},
    )


def _quit_session(folder: Path, participant: str = "P07") -> Path:
    session = Session.start(study_from_text(SMALL_STUDY), folder, participant, "ef", seed=3)
    session.submit("continue", {})
    session.submit("quit", {})
    session.close()
    return session.path


def test_resume_never_appends_through_a_symlinked_log(tmp_path):
    folder, outside = tmp_path / "sessions", tmp_path / "outside"
    folder.mkdir(mode=0o700)
    outside.mkdir()
    real = _quit_session(outside)  # a valid log elsewhere, linked in under its name
    (folder / real.name).symlink_to(real)
    before = real.read_bytes()
    with pytest.raises(LfdError, match="no session for participant 'P07'"):
        Session.resume(folder, "P07", study_from_text(SMALL_STUDY))
    assert real.read_bytes() == before
    with pytest.raises(LogError, match="symbolic link"):
        read_log(folder / real.name)


def test_resume_says_which_file_it_resumes(tmp_path):
    real = _quit_session(tmp_path)
    study = tmp_path / "small.toml"
    study.write_text(SMALL_STUDY)
    result = lfdtui(
        "resume",
        "P07",
        "--sessions",
        str(tmp_path),
        "--study",
        str(study),
        "--teacher",
        "basic",
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines()[0] == f"resuming {real}"


@pytest.mark.parametrize("command", ["check", "replay", "resume", "run", "simulate"])
def test_a_fifo_named_like_a_log_hangs_nothing(tmp_path, command):
    folder = tmp_path / "sessions"
    folder.mkdir(mode=0o700)
    fifo = folder / "P07_default_20261212T101500Z.jsonl"
    os.mkfifo(fifo)
    args = {
        "check": ["log", "check", str(fifo)],
        "replay": ["replay", str(fifo), "--headless", "--verify"],
        "resume": ["resume", "P07", "--sessions", str(folder), "--teacher", "basic"],
        "run": ["run", "-p", "P07", "--sessions", str(folder)],
        "simulate": ["simulate", "-n", "1", "--out", str(folder)],
    }[command]
    result = lfdtui(*args, timeout=120)  # a hang is a TimeoutExpired here
    if command in ("check", "replay"):
        assert result.returncode == 2
        assert "is not a regular file" in result.stderr
    if command == "resume":
        assert "no session for participant 'P07'" in result.stderr
    assert "Traceback" not in result.stderr


def test_a_symlink_to_dev_zero_is_an_error_not_memory_error(tmp_path):
    link = tmp_path / "P07_default_20261212T101500Z.jsonl"
    link.symlink_to("/dev/zero")
    result = lfdtui("log", "check", str(link))
    assert result.returncode == 2 and "symbolic link" in result.stderr
    assert "MemoryError" not in result.stderr and "Traceback" not in result.stderr


def test_a_huge_line_is_refused_without_reading_it_whole(tmp_path):
    path = _quit_session(tmp_path)
    lines = len(path.read_bytes().splitlines())
    with open(path, "ab") as handle:
        handle.write(b'{"type":"note","x":"')
        for _ in range(200):  # 200 MB, written in pieces (small memory here)
            handle.write(b"a" * (1 << 20))
        handle.write(b'"}\n')
    # The peak RSS of this process's own memory (VmHWM, kB): ru_maxrss would also count the
    # forking test process's size, which exec carries over.
    probe = (
        "import sys\nfrom lfdtui.store.log import LogError\n"
        "from lfdtui.store.log_reader import read_log\n"
        "try:\n    read_log(sys.argv[1])\nexcept LogError as e:\n    print(e)\n"
        "print(next(l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')))"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe, str(path)], capture_output=True, text=True, timeout=120
    )
    message, rss_kib = result.stdout.strip().splitlines()
    assert f"{path}:{lines + 1}: line longer than {MAX_LINE_BYTES} bytes" in message
    assert int(rss_kib) < 150 * 1024  # far below the 200 MB line (880 MB before)


def test_a_group_or_other_writable_folder_is_refused_with_the_reason(tmp_path):
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o777)
    with pytest.raises(LfdError, match=r"can be written by other users \(mode 777\)"):
        Session.start(study_from_text(SMALL_STUDY), folder, "P01", "ef", seed=1)
    assert os.listdir(folder) == []
    result = lfdtui("simulate", "-n", "1", "--out", str(folder))
    assert result.returncode == 2 and "chmod 700" in result.stderr


def test_a_folder_owned_by_another_user_is_refused(tmp_path, monkeypatch):
    folder = tmp_path / "theirs"
    folder.mkdir(mode=0o700)
    monkeypatch.setattr(os, "geteuid", lambda: os.stat(folder).st_uid + 1)
    with pytest.raises(LfdError, match="is owned by another user"):
        Session.start(study_from_text(SMALL_STUDY), folder, "P01", "ef", seed=1)


def test_a_planted_newer_log_does_not_win_resume_and_resume_says_which_file(tmp_path):
    real = _quit_session(tmp_path)
    header = read_log(real).header
    planted = dict(header, started_utc="2099-01-01T00:00:00.000Z")
    for name in (
        session_file_name("P07", header["study_name"], parse_utc("2099-01-01T00:00:00Z")),
        "P07_default_zzz.jsonl",
    ):
        (tmp_path / name).write_text(json.dumps(planted) + "\n")
    session, notes = Session.resume(tmp_path, "P07", study_from_text(SMALL_STUDY))
    session.close()
    assert session.path == real
    assert any("the ledger does not name this log" in n for n in notes)
    assert any("its file name does not match its header" in n for n in notes)
