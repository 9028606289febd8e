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

from lfdtui.errors import LfdError
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.study.config import study_from_text
from lfdtui.study.log import MAX_LINE_BYTES, check_log, read_log
from lfdtui.study.session import Session
from helpers import SMALL_STUDY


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
