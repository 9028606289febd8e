"""Hostile text is contained (issue: formulas and escape sequences reached the CSVs, the report
and the terminal; `<iframe>` reached report.md; `[/]` crashed `log check` and `analyze`)."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import SMALL_STUDY, follow_in_ledger, rechain_log
from lfdtui.safetext import csv_cell, markdown_text, plain, rich_text
from lfdtui.sim.teachers import BasicTeacher
from lfdtui.store.log_writer import encode_line
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text
from lfdtui.study.vocab import StepName

FORMULA = '=HYPERLINK("https://evil.example/?leak="&A1,"x")'
ESCAPES = "\x1b]8;;https://evil.example\x07click\x1b]8;;\x07\x1b[2J\x9b31m"
MARKUP = "[/] [link=https://evil.example]here[/link] [bold red]"
IFRAME = '<iframe src="https://evil.example"></iframe>'


def test_the_functions():
    assert csv_cell(FORMULA) == "'" + FORMULA
    for start in ("=1", "+1", "-1", "@SUM(A1)", "\tx", "\rx"):
        assert csv_cell(start).startswith("'")
    assert csv_cell("fine") == "fine"
    assert plain(ESCAPES) == (
        "\\x1b]8;;https://evil.example\\x07click\\x1b]8;;\\x07\\x1b[2J\\x9b31m"
    )
    assert plain("a\u202eb") == "a\\u202eb"  # no right-to-left override
    assert markdown_text(IFRAME).startswith("&lt;iframe src=")
    assert "<" not in markdown_text(IFRAME) and "\\|" in markdown_text("a|b")
    assert rich_text(MARKUP) == "\\[/] \\[link=https://evil.example]here\\[/link] \\[bold red]"


def _drive(session: Session, feedback: str) -> None:
    teacher = BasicTeacher(np.random.default_rng(4))
    session.submit("note", {"text": ESCAPES + MARKUP})
    while session.step.name != StepName.ENDED:
        if session.step.name == StepName.SURVEY:
            items = session.step.info.items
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
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "400"},
    )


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
    assert not re.search(r"(?<!\\)\[link=", report)  # every [ escaped: no live link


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
    assert "[link=https://evil.example]" in result.stdout  # shown, not a live link


def test_an_error_line_shows_a_hostile_file_name_escaped(tmp_path):
    """A file name from an untrusted folder is part of an error message: its ESC and BEL must
    reach the terminal as visible escapes, not as an OSC title change or a screen clear."""
    name = f"evil{ESCAPES.replace('/', '')}.toml"  # a file name has no slashes
    study = tmp_path / name
    done = subprocess.run(
        [sys.executable, "-m", "lfdtui", "run", "--pilot", "--study", str(study)],
        capture_output=True,
        text=True,
        env={**os.environ, "FORCE_COLOR": "1"},
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
    assert not re.search("[\x00-\x09\x0b-\x1f\x7f-\x9f]", done.stderr), repr(done.stderr)
    assert plain(name) in done.stderr


# ------------------------------------------- hostile file names and fields at the terminal
OSC = "\x1b]0;pwned\x07"
NAMED = f"n{OSC}[link=https:evil.example]y[blink]"
"""A file or folder name a hostile folder may hold: an OSC title change, a live link and
blink (one path component; a path through a folder named ``x[`` holds ``[/]``, which rich
refused with a MarkupError)."""
RAW_CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")


def assert_shown_escaped(result: subprocess.CompletedProcess, *expected: str) -> None:
    """No traceback, no raw control character, and each `expected` text (escaped) shown."""
    both = result.stdout + result.stderr
    assert "Traceback" not in both and "MarkupError" not in both, both
    assert not RAW_CONTROL.search(both), repr(both)
    for text in expected:
        assert text in both, (text, both)


def test_log_check_names_unstarted_and_unreadable_logs_escaped(hostile, tmp_path):
    never, broken = tmp_path / f"e{NAMED}.jsonl", tmp_path / f"u{NAMED}.jsonl"
    never.write_bytes(b"")
    broken.write_bytes(b"{not json\n")
    alone = lfdtui("log", "check", str(never))
    assert alone.returncode == 0
    assert_shown_escaped(alone, plain(never.name), "never started")
    (log,) = hostile.glob("P01_*.jsonl")
    several = lfdtui("log", "check", str(broken), str(never), str(log))
    assert several.returncode == 2
    assert_shown_escaped(several, plain(broken.name), plain(never.name))


def test_log_check_reports_hostile_learned_fields_as_problems_escaped(hostile, tmp_path):
    """A forged `learned` record (the chain recomputed): text where numbers belong is a
    problem naming the field, shown escaped (it raised MarkupError or ValueError)."""
    (log,) = hostile.glob("P01_*.jsonl")
    forged = tmp_path / log.name
    forged.write_bytes(log.read_bytes())
    records = [json.loads(line) for line in forged.read_bytes().splitlines()]
    learned = next(r for r in records if r["type"] == "learned")
    learned.update(converged=False, iterations=OSC + MARKUP, gradient_norm="big")
    forged.write_bytes(b"".join(encode_line(r) for r in records))
    rechain_log(forged)
    follow_in_ledger(forged)
    result = lfdtui("log", "check", str(forged))
    assert result.returncode == 1
    assert_shown_escaped(
        result,
        "learned.iterations is '\\x1b]0;pwned\\x07[/] [link=https://",
        "allowed: a non-negative integer",
        "learned.gradient_norm is 'big'; allowed: a non-negative number or null",
    )
    assert "performance by set" not in result.stdout


def test_replay_and_simulate_name_hostile_paths_escaped(hostile, tmp_path):
    (log,) = hostile.glob("P01_*.jsonl")
    copy = tmp_path / f"r{NAMED}" / log.name  # in a hostile folder, with its ledger
    copy.parent.mkdir(mode=0o700)
    copy.write_bytes(log.read_bytes())
    follow_in_ledger(copy, ledger_from=hostile)
    replayed = lfdtui("replay", "--headless", "--verify", str(copy))
    assert replayed.returncode == 0, replayed.stdout + replayed.stderr
    assert_shown_escaped(replayed, plain(str(copy)) + ": ", "verified: ")
    out = tmp_path / f"o{NAMED}[" / "]z"
    simulated = lfdtui("simulate", "--participants", "1", "--seed", "1", "--out", str(out))
    assert simulated.returncode == 0, simulated.stdout + simulated.stderr
    assert_shown_escaped(simulated, "wrote ", plain(str(out)))


def hostile_study(folder: Path) -> tuple[Path, Path]:
    """A study file and its map file, both named hostile (a text with a control character
    is refused when the study loads: see test_study_config)."""
    from lfdtui.world import load_map

    grid = folder / f"m{NAMED}.txt"
    grid.write_text(load_map("default").text, encoding="utf-8")
    study = folder / f"s{NAMED}.toml"
    study.write_text(
        f'[world]\nmap = {json.dumps(grid.name)}\n[texts]\ndebrief = "Thanks [your name]"\n',
        encoding="utf-8",
    )
    return study, grid


@pytest.mark.parametrize("command", ["check", "show", "budget"])
def test_study_commands_show_hostile_names_and_texts_escaped(tmp_path, command):
    study, grid = hostile_study(tmp_path)
    result = lfdtui("study", command, str(study))
    assert result.returncode == 0, result.stdout + result.stderr
    assert_shown_escaped(
        result,
        *{
            "check": [plain(study.name), plain(grid.name), "[your name]"],
            "show": [plain(grid.name)],
            "budget": [plain(grid.name)],
        }[command],
    )


def test_maps_and_learn_show_a_hostile_map_name_escaped(tmp_path):
    _, grid = hostile_study(tmp_path)
    for args in (["maps", "check", str(grid)], ["maps", "show", str(grid)]):
        result = lfdtui(*args)
        assert result.returncode == 0, result.stdout + result.stderr
        assert_shown_escaped(result, plain(grid.stem))
    from lfdtui.world import load_map

    grid.write_text(load_map("open").text, encoding="utf-8")
    demos = tmp_path / "d.json"
    demos.write_text(
        json.dumps(
            {
                "demonstrations": [
                    {
                        "states": [[3, 3], [3, 4], [3, 5], [3, 6]],
                        "actions": ["right", "right", "right"],
                    }
                ]
            }
        ),
        encoding="utf-8",
    )
    learned = lfdtui("learn", "--map", str(grid), "--demos", str(demos))
    assert learned.returncode == 0, learned.stdout + learned.stderr
    assert_shown_escaped(learned, plain(grid.stem))


def test_the_goodbye_lines_show_a_hostile_sessions_path_escaped(tmp_path, capsys):
    from types import SimpleNamespace

    from lfdtui.tui.app import _goodbye

    path = tmp_path / NAMED / "P01_default_20261222T000000Z.jsonl"
    app = SimpleNamespace(
        session=SimpleNamespace(path=path),
        remote=False,
        quit_done=True,
        resume_command=lambda: f"lfdtui resume --sessions '{path.parent}' P01",
    )
    _goodbye(app)
    shown = capsys.readouterr().out
    assert not RAW_CONTROL.search(shown.replace("\n", "")), repr(shown)
    assert shown.count(plain(NAMED)) == 2


def test_noncharacters_and_lone_surrogates_are_escaped_too():
    """U+FFFE, U+FFFF and a lone surrogate (JSON "\\ud800" in a hand-edited log) are not
    text: XML (the SVG figures) refuses the first two, a UTF-8 file the third."""
    assert plain("a\ufffe\uffff\ud800\udfffb") == "a\\ufffe\\uffff\\ud800\\udfffb"
    assert csv_cell("\ud800=") == "\\ud800="


def test_analyze_survives_a_lone_surrogate_in_a_logged_answer(hostile, tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir(mode=0o700)
    for log in hostile.glob("*.jsonl"):
        (folder / log.name).write_bytes(log.read_bytes())
    (log,) = folder.glob("P01_*.jsonl")
    from lfdtui.store.chain import Chain

    records = [json.loads(line) for line in log.read_bytes().splitlines()]
    next(r for r in records if r["type"] == "survey")["feedback"] = "broken \ud800 text"
    chain, lines = Chain(None), []
    for record in records:  # lfdtui writes no surrogate: rechained by hand, "\ud800" in ASCII
        if lines and "prev" in record:
            record["prev"] = chain.digest(lines[-1])
        lines.append(json.dumps(record, separators=(",", ":")).encode())
    log.write_bytes(b"\n".join(lines) + b"\n")
    follow_in_ledger(log, ledger_from=hostile)  # the ledger rewritten too, as a forger would
    out = tmp_path / "analysis"
    result = lfdtui("analyze", str(folder), "--out", str(out), "--no-figures")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    assert "broken \\ud800 text" in (out / "tables" / "participants.csv").read_text(
        encoding="utf-8"
    )


DELETE = object()


@pytest.mark.parametrize(
    "key, value, shown, status",
    [
        ("gradient_norm", None, "(gradient norm n/a after", 0),  # allowed, as BC logs it
        ("set", DELETE, "learned.set is missing", 1),
        ("performance", DELETE, "learned.performance is missing", 1),
    ],
)
def test_log_check_of_a_learned_record_with_a_null_or_missing_field(
    hostile, tmp_path, key, value, shown, status
):
    """An unconverged fit's null gradient norm, or a forged record without `set` or
    `performance`: shown or reported as a problem, never a TypeError or KeyError."""
    shutil.copytree(hostile, tmp_path / "copy")  # the folder: its logs and their ledger
    (forged,) = (tmp_path / "copy").glob("P01_*.jsonl")
    records = [json.loads(line) for line in forged.read_bytes().splitlines()]
    learned = next(r for r in records if r["type"] == "learned")
    learned["converged"] = False
    if value is DELETE:
        del learned[key]
    else:
        learned[key] = value
    forged.write_bytes(b"".join(encode_line(r) for r in records))
    rechain_log(forged)
    follow_in_ledger(forged)
    result = lfdtui("log", "check", str(forged))
    assert_shown_escaped(result, shown)
    assert result.returncode == status, result.stdout
