"""Operators' commands say exactly what they mean: `study check` without a file, its
warnings, lab wording in a study served by link (and the packaged online study), `analyze`
of a missing path, `power --n` with a bad size, `maps show`'s column labels."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from lfdtui.cli.main import app
from lfdtui.store.locations import SERVED_ENV
from lfdtui.study.config import load_study
from lfdtui.study.wording import in_room_wording, unfilled_parts

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_study_check_without_a_file_checks_the_default_study():
    result = invoke("study", "check")
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("ok: study 'default' (the default study): map default")
    assert "warning: the default study: texts.explanatory_statement: [name, email]" in result.stderr


def test_study_check_says_what_happens_to_each_template_part():
    warnings = invoke("study", "check").stderr.strip().splitlines()
    statement = [w for w in warnings if ": texts.explanatory_statement: " in w]
    debrief = [w for w in warnings if ": texts.debrief: " in w]
    assert statement and all(
        "run, resume, join and serve refuse a statement with such parts unless --pilot" in w
        for w in statement
    )
    assert debrief == [
        "warning: the default study: texts.debrief: [name, email] is still to "
        "be filled in (participants would see it as written)"
    ]


def test_study_budget_takes_a_file_or_none(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[budget]\nextra = 3\n", encoding="utf-8")
    given, default = invoke("study", "budget", path), invoke("study", "budget")
    assert given.exit_code == default.exit_code == 0
    assert "extra 3)" in given.stdout and "extra 2)" in default.stdout


def test_lab_wording_is_found_in_the_default_study_and_absent_from_the_online_one():
    assert in_room_wording(load_study(None)) == [
        ("texts.explanatory_statement", "on this computer"),
        ("texts.explanatory_statement", "tell the researcher"),
        ("texts.explanatory_statement", "ask the researcher now"),
    ]
    online = load_study("online")
    assert online.name == "online" and in_room_wording(online) == []
    # the researcher's contacts are still to fill in: the statement rule applies to it too
    assert ("texts.explanatory_statement", "[name, email]") in unfilled_parts(online)
    assert online.demos_per_set == load_study(None).demos_per_set  # the default protocol


def test_a_file_named_like_an_example_study_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "online").write_text('[study]\nname = "mine"\n', encoding="utf-8")
    assert load_study("online").name == "mine"


def test_study_check_warns_of_lab_wording_when_served_by_link(tmp_path):
    plain = invoke("study", "check").stderr
    assert "written for a lab" not in plain  # a lab study: nothing to say
    online = invoke("study", "check", "--online").stderr.splitlines()
    lab = [line for line in online if "written for a lab" in line]
    assert len(lab) == 3 and lab[1].startswith(
        "warning: the default study: texts.explanatory_statement: 'tell the researcher' is "
        "written for a lab"
    )
    assert "lfdtui study show online --toml" in lab[0]
    # a platform's parameters say the study is served by link: no option needed
    path = tmp_path / "prolific.toml"
    path.write_text('[platform]\nparameters = ["STUDY_ID"]\n', encoding="utf-8")
    assert (
        sum(
            "written for a lab" in line
            for line in invoke("study", "check", path).stderr.splitlines()
        )
        == 3
    )
    assert "written for a lab" not in invoke("study", "check", "online", "--online").stderr


def test_serve_warns_of_lab_wording_at_its_start_but_not_as_a_kiosk(tmp_path, monkeypatch):
    monkeypatch.delenv(SERVED_ENV, raising=False)
    sessions = tmp_path / "s"
    sessions.write_text("not a folder", encoding="utf-8")  # stops serve after its checks
    links = invoke("serve", "--pilot", "--sessions", sessions, "--port", "8765")
    lines = links.stderr.strip().splitlines()
    assert links.exit_code == 2 and lines[-1].startswith("error: ")
    assert sum("written for a lab" in line for line in lines) == 3
    kiosk = invoke("serve", "--pilot", "--open", "--sessions", sessions, "--port", "8765")
    assert "written for a lab" not in kiosk.stderr


def test_join_warns_the_researcher_at_the_console_but_never_a_participant_over_ssh(
    tmp_path, monkeypatch
):
    monkeypatch.delenv(SERVED_ENV, raising=False)
    monkeypatch.delenv("SSH_CONNECTION", raising=False)
    args = ["join", "--pilot", "--sessions", tmp_path / "s"]
    assert "written for a lab" in invoke(*args).stderr
    monkeypatch.setenv("SSH_CONNECTION", "10.0.0.2 5000 10.0.0.1 22")
    assert "written for a lab" not in invoke(*args).stderr


def test_analyze_of_a_missing_path_is_one_line_on_stderr():
    result = invoke("analyze", "/nonexistent/sessions")
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.strip() == (
        "error: /nonexistent/sessions: no such file or folder (give a sessions folder or log files)"
    )


def test_analyze_warns_of_a_missing_path_beside_one_that_holds_no_logs(tmp_path):
    result = invoke("analyze", tmp_path, "/nonexistent/sessions", "--out", tmp_path / "a")
    assert result.exit_code == 2 and result.stdout == ""
    assert "error: " in result.stderr and "no session logs (*.jsonl) found" in result.stderr


@pytest.mark.parametrize("sizes", ["3,x", "10,2.5"])
def test_power_with_a_size_that_is_not_a_number_names_the_option(sizes):
    result = invoke("power", "--n", sizes)
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"error: --n: {sizes!r} is not a list of whole numbers (e.g. 10,13,20)"
    )


def test_maps_show_labels_columns_past_9_with_a_tens_line():
    lines = invoke("maps", "show", "default").stdout.splitlines()  # 13 columns
    tens, units = lines[1], lines[2]
    assert units.split() == [str(c % 10) for c in range(13)]
    assert tens.split() == ["1", "1", "1"]
    for column in (10, 11, 12):  # the tens digit stands right over the units digit
        at = units.index(" ".join(str(c % 10) for c in range(10, column + 1)), 20) + 2 * (
            column - 10
        )
        assert tens[at] == "1" and units[at] == str(column % 10)
    small = invoke("maps", "show", "open").stdout.splitlines()  # 8 columns: one line
    assert small[1].split() == [str(c) for c in range(8)] and small[2].startswith("0 ")


async def test_the_monitor_key_bar_says_that_enter_follows_a_session(small_config, tmp_path):
    from textual.widgets._footer import FooterKey

    from lfdtui.store.session import Session
    from lfdtui.tui.monitor import MonitorApp, WatchScreen

    Session.start(small_config, tmp_path, "M01", "ef", seed=1).close()
    app = MonitorApp(tmp_path)

    def bar() -> list[str]:
        return [key.description for key in app.screen.query(FooterKey)]

    async with app.run_test(size=(100, 20)) as pilot:
        await pilot.pause()
        assert "follow the session live" in bar()
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, WatchScreen)
        assert "follow the session live" not in bar() and "back to the list" in bar()


def test_analyze_names_the_groups_whose_normality_was_rejected(tmp_path):
    import csv
    import re

    logs = tmp_path / "logs"
    assert invoke("simulate", "-n", "8", "--seed", "1", "--jobs", "1", "--out", logs).exit_code == 0
    out = tmp_path / "analysis"
    result = invoke("analyze", logs, "--out", out, "--jobs", "1")
    assert result.exit_code == 0, result.output
    words = " ".join(result.output.split())  # the console wraps at its width
    line = words[words.index("Shapiro-Wilk") : words.index("normality.csv.") + 14]
    with open(next(out.rglob("normality.csv")), newline="") as f:
        rows = list(csv.DictReader(f))
    groups = sorted({r["condition"] for r in rows if r["normal"] == "no"})
    named = ", ".join({"all": "pooled"}.get(g, g.upper()) for g in groups)
    rejected = len({r["metric"] for r in rows if r["normal"] == "no"})
    tested = len({r["metric"] for r in rows if r["normal"]})
    assert re.fullmatch(
        rf"Shapiro-Wilk: normality rejected \(p < 0\.05\) for {rejected} of "
        rf"{tested} metrics in at least one group"
        + (re.escape(f" ({named})") if named else "")
        + r"; per group: normality\.csv\.",
        line,
    ), line
