"""The log writer writes only what the reader reads back (a 700 x 700 map wrote 10 MB lines
that log check, resume and analyze refused), and log check says what a log's name, folder and
owner do not promise."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.errors import LfdError
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import MAX_LINE_BYTES, read_log
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text


def test_a_line_longer_than_the_reader_takes_is_never_written(tmp_path):
    session = Session.start(study_from_text(SMALL_STUDY), tmp_path, "P01", "ef", seed=1)
    try:
        before = session.path.read_bytes()
        with pytest.raises(LfdError) as refused:
            session.writer.append("note", {"text": "x" * MAX_LINE_BYTES})
        message = str(refused.value)
        assert f"the log reader takes at most {MAX_LINE_BYTES}" in message
        assert "not written" in message and str(session.path) in message
        assert session.path.read_bytes() == before
        with pytest.raises(LfdError, match="the session stopped safely"):
            session.writer.append("note", {"text": "short"})
        assert session.path.read_bytes() == before
    finally:
        session.close()
    assert check_log(session.path).ok


def test_a_line_just_within_the_bound_is_written_and_read_back(tmp_path):
    session = Session.start(study_from_text(SMALL_STUDY), tmp_path, "P01", "ef", seed=1)
    try:
        session.writer.append("note", {"text": "x" * (MAX_LINE_BYTES - 200)})
    finally:
        session.close()
    assert len(read_log(session.path).events[-1]["text"]) == MAX_LINE_BYTES - 200


@pytest.fixture(scope="module")
def one_log(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("one")
    return run_simulated_session(study_from_text(SMALL_STUDY), folder, "P01", "ef", 1)


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "400"},
    )


def test_log_check_refuses_a_log_whose_name_disagrees_with_its_header(one_log, tmp_path):
    renamed = tmp_path / f"P02{one_log.name[3:]}"
    shutil.copy(one_log, renamed)
    checked = check_log(renamed)
    assert checked.problems == [
        f"the file name {renamed.name!r} is not the one its header "
        f"gives ({one_log.name!r}): a renamed or copied log"
    ]
    result = lfdtui("log", "check", str(renamed))
    assert result.returncode == 1 and "is not the one its header gives" in result.stdout


def test_a_world_writable_folder_and_a_foreign_world_writable_log_get_notes(one_log, tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    log = shared / one_log.name
    shutil.copy(one_log, log)
    assert check_log(one_log).notes == []
    notes = check_log(log).notes
    assert notes == [
        f"the folder {shared} can be written by any user (mode 777): anyone "
        "could have planted, replaced or removed logs there"
    ]
    if os.geteuid() != 0:
        return  # only root can give the log to another user
    os.chown(log, 12345, 12345)
    log.chmod(0o666)
    checked = check_log(log)
    assert checked.ok and checked.notes[1] == (
        "the log belongs to another user (uid 12345) and any user can write it (mode 666)"
    )
    result = lfdtui("analyze", str(shared), "--out", str(tmp_path / "out"), "--no-figures")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "can be written by any user" in result.stdout + report, result.stdout


def test_a_log_copied_under_a_name_of_another_shape_is_noted(one_log, tmp_path):
    copy = tmp_path / "pilot-3.jsonl"
    shutil.copy(one_log, copy)
    checked = check_log(copy)
    assert checked.ok
    assert checked.notes == [
        f"the file name 'pilot-3.jsonl' is not the one its header gives ({one_log.name!r})"
    ]
