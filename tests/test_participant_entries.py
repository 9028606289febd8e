"""Every command that starts or continues a participant's session (`run`, `resume`, `join`,
`serve`) refuses a study whose explanatory statement is still the template, unless --pilot;
and `join` shows a participant only how to come back, never a path or a command."""

from __future__ import annotations

import csv
import os
import sys

import pytest
from typer.testing import CliRunner

from helpers import Tmux, need_program
from lfdtui.cli.main import app
from lfdtui.store.locations import SERVED_ENV
from lfdtui.store.session import Session
from lfdtui.study.config import load_study

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def template_study(tmp_path):
    """The default study written out as a file: its statement has [name, email]."""
    path = tmp_path / "study.toml"
    path.write_text(invoke("study", "show", "--toml").stdout, encoding="utf-8")
    return path


ENTRY_POINTS = {
    "run": ["run", "--participant", "P01"],
    "resume": ["resume", "P01"],
    "serve": ["serve", "--port", "8765"],
}


@pytest.mark.parametrize("command", sorted(ENTRY_POINTS))
def test_each_entry_point_refuses_the_template_statement_unless_pilot(
    tmp_path, template_study, command, monkeypatch
):
    monkeypatch.delenv(SERVED_ENV, raising=False)
    sessions = tmp_path / "s"
    if command == "resume":  # a pilot session to continue
        Session.start(load_study(template_study), sessions, "P01", "ef", seed=1).close()
    args = [*ENTRY_POINTS[command], "--study", template_study, "--sessions", sessions]
    before = sorted(p.name for p in sessions.iterdir()) if sessions.exists() else None
    refused = invoke(*args)
    assert refused.exit_code == 2, refused.output
    line = refused.stderr.strip()
    assert line.startswith("error: ") and "\n" not in line
    assert "template parts: [name, email]" in line and "--pilot" in line
    assert f"{template_study}: texts.explanatory_statement" in line
    assert (sorted(p.name for p in sessions.iterdir()) if sessions.exists() else None) == before
    # --pilot goes past the rule to the command's next check
    if command != "resume":
        sessions.write_text("not a folder", encoding="utf-8")
    piloted = invoke(*args, "--pilot")
    assert piloted.exit_code == 2 and "template parts" not in piloted.stderr, piloted.output


def test_join_refuses_the_template_statement_without_naming_a_file(
    tmp_path, template_study, monkeypatch
):
    """Over SSH the participant reads what join prints: no path, no command, no template."""
    monkeypatch.delenv(SERVED_ENV, raising=False)
    result = runner.invoke(
        app,
        ["join", "--study", str(template_study), "--sessions", str(tmp_path / "s")],
        input="ABC\n",
    )
    assert result.exit_code == 1
    assert result.stderr.strip() == (
        "This study is not open yet (its information sheet is not "
        "finished). Please contact the researcher."
    )
    assert "code" not in result.stdout  # refused before asking for a code
    piloted = runner.invoke(
        app, ["join", "--pilot", "--study", str(template_study), "--sessions", str(tmp_path / "s")]
    )
    assert piloted.exit_code == 2 and "needs a terminal" in piloted.stderr


def test_a_tab_of_serve_is_not_checked_again(tmp_path, template_study, monkeypatch):
    """serve checked the study at its start (with or without --pilot)."""
    monkeypatch.setenv(SERVED_ENV, "1")
    result = invoke(
        "run", "--participant", "P01", "--study", template_study, "--sessions", tmp_path / "s"
    )
    assert "template parts" not in result.stderr and "needs a terminal" in result.stderr


FILLED_STUDY = """
[study]
animation = "none"
[world]
slip = 0.0
[practice]
map = "practice.txt"
[demonstrations]
per_set = 2
[texts]
explanatory_statement = "A study by Ann Lee (ann@example.org), approved as project 42."
debrief = "Thank you! To withdraw your data, write to ann@example.org."
instructions = ["The only page of instructions."]
"""


def test_join_shows_the_participant_no_path_and_no_resume_command(tmp_path):
    """In a real terminal: join with a code, quit from the statement; neither the quit
    dialog nor what is left after it names the sessions folder, a log or `lfdtui resume`."""
    tmux_program = need_program("tmux")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    (tmp_path / "study.toml").write_text(FILLED_STUDY, encoding="utf-8")
    sessions = tmp_path / "sessions"
    links = tmp_path / "links.csv"
    made = invoke("links", "create", "-n", "1", "--out", links, "--sessions", sessions)
    assert made.exit_code == 0, made.output
    code = next(csv.DictReader(links.open(encoding="utf-8")))["code"]
    tmux = Tmux(tmux_program, f"lfdtui-join-{os.getpid()}")
    command = (
        f"cd {tmp_path} && {sys.executable} -m lfdtui join --sessions {sessions} "
        f"--study study.toml; echo EXITED $?; sleep 30"
    )
    tmux.start(command)
    try:
        tmux.wait_for("participant code")
        tmux.keys(code, "Enter")
        tmux.wait_for("Explanatory statement")
        tmux.keys("C-q")
        tmux.wait_for("keep going")
        dialog = tmux.wait_for("participant code")  # the dialog's text drawn in full
        tmux.keys("y")
        after = tmux.wait_for("EXITED 0")
    finally:
        tmux("kill-server")
    assert "connect again and type your participant code" in " ".join(
        dialog.replace("█", " ").split()
    )
    for screen in (dialog, after):
        flat = screen.replace("\n", "")
        for shown in ("lfdtui resume", str(tmp_path)[:20], ".jsonl", "Session log", "Resume it"):
            assert shown not in flat, screen
