"""Hostile text is contained (issue: formulas and escape sequences reached the CSVs, the report
and the terminal; `<iframe>` reached report.md; `[/]` crashed `log check` and `analyze`)."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfdtui.safetext import csv_cell, markdown_text, plain, rich_text
from lfdtui.sim.teachers import BasicTeacher
from lfdtui.study import engine as E
from lfdtui.study.config import study_from_text
from lfdtui.study.log import encode_line
from lfdtui.study.session import Session
from helpers import SMALL_STUDY

FORMULA = '=HYPERLINK("https://evil.example/?leak="&A1,"x")'
ESCAPES = "\x1b]8;;https://evil.example\x07click\x1b]8;;\x07\x1b[2J\x9b31m"
MARKUP = "[/] [link=https://evil.example]here[/link] [bold red]"
IFRAME = '<iframe src="https://evil.example"></iframe>'


def test_the_functions():
    assert csv_cell(FORMULA) == "'" + FORMULA
    for start in ("=1", "+1", "-1", "@SUM(A1)", "\tx", "\rx"):
        assert csv_cell(start).startswith("'")
    assert csv_cell("fine") == "fine"
    assert plain(ESCAPES) == ("\\x1b]8;;https://evil.example\\x07click\\x1b]8;;\\x07"
                              "\\x1b[2J\\x9b31m")
    assert plain("a\u202eb") == "a\\u202eb"            # no right-to-left override
    assert markdown_text(IFRAME).startswith("&lt;iframe src=")
    assert "<" not in markdown_text(IFRAME) and "\\|" in markdown_text("a|b")
    assert rich_text(MARKUP) == "\\[/] \\[link=https://evil.example]here\\[/link] \\[bold red]"


def _drive(session: Session, feedback: str) -> None:
    teacher = BasicTeacher(np.random.default_rng(4))
    session.submit("note", {"text": ESCAPES + MARKUP})
    while session.step.name != E.ENDED:
        if session.step.name == E.SURVEY:
            items = session.step.info["items"]
            session.submit("survey", {"answers": {i["id"]: 4 for i in items}, "feedback": feedback})
        else:
            session.submit(*teacher.act(session.engine))


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    os.chmod(folder, 0o700)
    config = study_from_text(SMALL_STUDY)
    for pid, condition in (("P01", "ef"), ("P02", "nf")):
        session = Session.start(config, folder, pid, condition, seed=7)
        _drive(session, FORMULA + ESCAPES + MARKUP)
        session.close()
    aborted = Session.start(config, folder, "P03", "ef", seed=8)
    aborted.submit("abort", {"reason": IFRAME + MARKUP + ESCAPES})
    aborted.close()
    return folder


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lfdtui", *args], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "COLUMNS": "400"})


def test_analyze_neutralises_formulas_escapes_html_and_markup(hostile, tmp_path):
    out = tmp_path / "analysis"
    result = lfdtui("analyze", str(hostile), "--out", str(out), "--no-figures")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and "MarkupError" not in result.stderr
    assert "\x1b" not in result.stdout and "\x9b" not in result.stdout
    for name in ("participants.csv", "events.csv"):
        text = (out / "tables" / name).read_text(encoding="utf-8")
        assert "\x1b" not in text and "\x07" not in text and "\x9b" not in text
        cells = [c for row in csv.reader(text.splitlines()) for c in row]
        assert any("HYPERLINK" in c for c in cells), name
        assert not any(c.startswith(("=", "+", "@", "\t", "\r")) for c in cells), name
    participants = (out / "tables" / "participants.csv").read_text(encoding="utf-8")
    assert "'=HYPERLINK" in participants
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "<iframe" not in report and "&lt;iframe" in report
    assert "\x1b" not in report and "\\[link=" in report
    assert not re.search(r"(?<!\\)\[link=", report)          # every [ escaped: no live link


def test_log_check_prints_hostile_fields_escaped(hostile, tmp_path):
    (log,) = hostile.glob("P03_*.jsonl")
    records = [json.loads(line) for line in log.read_bytes().splitlines()]
    records[0]["participant"] = "\x1b]8;;https://evil.example\x07P03" + MARKUP
    edited = tmp_path / log.name
    edited.write_bytes(b"".join(encode_line(r) for r in records))
    result = lfdtui("log", "check", str(edited), str(log))
    assert result.returncode == 1
    assert "Traceback" not in result.stderr and "MarkupError" not in result.stderr
    assert "\x1b" not in result.stdout and "\\x1b]8;;https://evil.example\\x07P03" in result.stdout
    assert "[link=https://evil.example]" in result.stdout          # shown, not a live link


def test_an_error_line_shows_a_hostile_file_name_escaped(tmp_path):
    """A file name from an untrusted folder is part of an error message: its ESC and BEL must
    reach the terminal as visible escapes, not as an OSC title change or a screen clear."""
    name = f"evil{ESCAPES.replace('/', '')}.toml"     # a file name has no slashes
    study = tmp_path / name
    done = subprocess.run([sys.executable, "-m", "lfdtui", "run", "--pilot", "--study", str(study)],
                          capture_output=True, text=True, env={**os.environ, "FORCE_COLOR": "1"})
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
    assert not re.search("[\x00-\x09\x0b-\x1f\x7f-\x9f]", done.stderr), repr(done.stderr)
    assert plain(name) in done.stderr
