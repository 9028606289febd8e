"""The study and session commands: `study show|check`, `log check`, `replay --verify`,
`simulate`, `resume`; bad inputs give one clear line, never a traceback."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from helpers import follow_in_ledger, rechain_log
from lfdtui.cli.main import app
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import replay
from lfdtui.study.config import default_study_text, load_study
from lfdtui.study.engine import INPUT_EVENTS

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *fragments: str) -> str:
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- study


def test_study_show_prints_the_effective_configuration():
    result = invoke("study", "show")
    assert result.exit_code == 0, result.output
    for line in (
        "demos_per_set: 5",
        "max_sets: 10",
        "performance_threshold: 0.95",
        "budget.preferred_reach: 23",
        "texts.survey[3].reverse: True",
    ):
        assert line in result.stdout.splitlines()
    assert "sha256: " in result.stdout
    assert "# lfdtui default study" not in result.stdout  # the TOML text itself is left out
    # for people, clearly not JSON (--json is); one line per setting, no wrapping or padding
    with pytest.raises(json.JSONDecodeError):
        json.loads(result.stdout)
    assert all(line == line.rstrip() for line in result.stdout.splitlines())


DEFAULT_SETTINGS = {
    "name": "default",
    "map": "default",
    "slip": 0.2,
    "discount": 0.9,
    "learner": "maxent",
    "learner_settings": {},
    "demos_per_set": 5,
    "explanations_shown": 5,
    "action_predictions": 5,
    "goal_predictions": 5,
    "performance_threshold": 0.95,
    "max_sets": 10,
    "min_sets": 4,
    "allow_continue_after_max": True,
    "performance": "t_u",
    "prediction_cells": "independent",
    "budget": {
        "preferred_reach": 23,
        "slack": 1.5,
        "extra": 2,
        "rule": "preferred_distance",
        "min_chance": 0.5,
    },
    "practice": {"map": "open", "policy": "shortest_path"},
    "condition": "auto",
    "animation": "full",
    "completion_code": "",
    "completion_url": "",
    "platform_parameters": [],
    "show_target_hint": False,
    "show_chance": False,
    "assignment": "permuted_blocks",
    "block_size": 4,
}
"""The shipped default study's settings, as the study description states them."""
TEXTS = [
    "explanatory_statement",
    "consent",
    "instructions",
    "demographics",
    "survey",
    "debrief",
    "feedback",
    "practice_notice",
    "to_task",
    "after_predictions",
]


def _settings(shown: dict) -> dict:
    return {k: v for k, v in shown.items() if k not in ("texts", "source", "sha256")}


def test_study_show_json_is_the_default_study():
    result = invoke("study", "show", "--json")
    assert result.exit_code == 0, result.output
    shown = json.loads(result.stdout)
    assert _settings(shown) == DEFAULT_SETTINGS
    assert (shown["source"], list(shown["texts"]), len(shown["texts"]["instructions"])) == (
        "<default>",
        TEXTS,
        6,
    )
    assert shown["texts"]["consent"].startswith("I have read and understood the explanatory")
    assert shown["sha256"] == hashlib.sha256(default_study_text().encode()).hexdigest()


def test_study_show_of_a_file_merges_it_over_the_default(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[protocol]\nmax_sets = 4\n", encoding="utf-8")
    shown = json.loads(invoke("study", "show", path, "--json").stdout)
    assert _settings(shown) == {**DEFAULT_SETTINGS, "max_sets": 4}
    assert shown["source"] == str(path)
    assert shown["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("[protocol]\nmax_set = 3\n", ["protocol.max_set", "unknown"]),
        ('[protocol]\nmax_sets = "ten"\n', ["protocol.max_sets", "whole number"]),
        (
            "[protocol]\nperformance_threshold = 1.5\n",
            ["protocol.performance_threshold", "out of range"],
        ),
        ("[protocol\nmax_sets = 3\n", ["TOML syntax error", "s.toml:1:"]),
        ('[learner]\nname = "svm"\n', ["learner.name", "maxent"]),
    ],
)
def test_study_check_bad_files_name_the_key(tmp_path, text, fragments):
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    assert_one_line_error(invoke("study", "check", path), str(path), *fragments)


def test_study_check_good_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[demonstrations]\nper_set = 3\n", encoding="utf-8")
    result = invoke("study", "check", path)
    assert result.exit_code == 0
    assert "3 demonstrations per set" in result.stdout
    assert load_study(path).sha256[:12] in result.stdout


# --------------------------------------------------------------------------- logs


@pytest.fixture(scope="module")
def session_log(tmp_path_factory) -> Path:
    """One complete simulated session on a small study (3 sets of 2)."""
    folder = tmp_path_factory.mktemp("cli")
    study = folder / "small.toml"
    study.write_text(
        "[demonstrations]\nper_set = 2\n[protocol]\nmax_sets = 3\nmin_sets = 2\n"
        "performance_threshold = 1.0\n",
        encoding="utf-8",
    )
    return run_simulated_session(load_study(study), folder / "sessions", "C01", "nf", seed=17)


def edited(tmp_path: Path, source: Path, edit) -> Path:
    """A copy of `source` with `edit(events)` applied to its parsed events."""
    lines = source.read_text(encoding="utf-8").splitlines()
    events = [json.loads(line) for line in lines[1:]]
    edit(events)
    path = tmp_path / source.name
    path.write_text(
        "\n".join([lines[0]] + [json.dumps(e) for e in events]) + "\n", encoding="utf-8"
    )
    rechain_log(path)  # as a forger would: what replay finds beyond the chain
    follow_in_ledger(path, ledger_from=source.parent)  # and the ledger's head, unkeyed
    return path


def test_log_check_summarises_a_good_log(session_log):
    result = invoke("log", "check", session_log)
    assert result.exit_code == 0, result.output
    out = " ".join(result.stdout.split())
    assert "participant C01 condition nf" in out
    assert "6 valid" in out and "3 sets" in out and "ended: completed" in out
    assert out.endswith("ok")


def test_log_check_garbled_line_is_named(tmp_path, session_log):
    lines = session_log.read_bytes().split(b"\n")
    lines[4] = lines[4][:20] + b"#garbled"
    path = tmp_path / "garbled.jsonl"
    path.write_bytes(b"\n".join(lines))
    assert_one_line_error(invoke("log", "check", path), f"{path}:5", "not valid JSON")


def test_log_check_of_several_files_goes_on_after_an_unreadable_one(tmp_path, session_log):
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(b'{"type":"step","seq":1}\n')
    result = invoke("log", "check", bad, session_log)
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert result.stderr.strip() == (
        f"error: {bad}:1: the first line is not a header "
        "(type 'step') (this is not an lfdtui session log, or its "
        "start is lost)"
    )
    assert "ended: completed" in result.stdout and result.stdout.rstrip().endswith("ok")


def test_log_check_reports_protocol_and_sequence_problems(tmp_path, session_log):
    def swap(events):
        events[5]["seq"] = 99  # a seq out of order
        i = next(k for k, e in enumerate(events) if e["type"] == "consent")
        events[i]["type"] = "survey"  # an answer in the wrong step

    path = edited(tmp_path, session_log, swap)
    result = invoke("log", "check", path)
    assert result.exit_code == 1 and "Traceback" not in result.output
    out = result.stdout
    assert "problem: line 7: seq 99 where 6 was expected (gap)" in out
    assert "'survey' is not valid during step 'consent'" in out


def test_log_check_half_written_line_is_a_note(tmp_path, session_log):
    path = tmp_path / session_log.name
    shutil.copy(session_log.parent / "assignments.json", tmp_path)
    data = session_log.read_bytes()
    path.write_bytes(data + b'{"type":"no')
    result = invoke("log", "check", path)
    assert result.exit_code == 0, result.output
    n = len(data.split(b"\n")) - 1
    assert f"note: line {n + 1}: half-written last line ignored (11 bytes)" in result.stdout


# --------------------------------------------------------------------------- replay


def test_replay_verify_passes_on_an_untouched_log(session_log):
    result = invoke("replay", session_log, "--headless", "--verify")
    assert result.exit_code == 0, result.output
    events = read_log(session_log).events
    inputs = sum(e["type"] in INPUT_EVENTS for e in events)
    assert 0 < inputs < len(events)
    assert result.stdout.splitlines()[0] == (
        f"{session_log}: {len(events)} events, {inputs} inputs replayed"
    )
    assert "verified" in result.stdout


def test_replay_verify_fails_on_an_altered_policy(tmp_path, session_log):
    found = {}

    def alter(events):
        learned = [e for e in events if e["type"] == "learned"][1]
        row, col = next(
            (r, c)
            for r, row in enumerate(learned["policy"])
            for c, v in enumerate(row)
            if v is not None
        )
        old = learned["policy"][row][col]
        learned["policy"][row][col] = "up" if old != "up" else "down"
        found.update(seq=learned["seq"], old=old)

    path = edited(tmp_path, session_log, alter)
    result = invoke("replay", path, "--headless", "--verify")
    assert result.exit_code == 1, result.output
    lines = result.stdout.splitlines()
    assert lines[1] == "1 difference(s) between the log and the engine:"
    assert lines[2].startswith(f"  seq {found['seq']} learned.policy: logged [[")
    assert "reproduced [[" in lines[2]


@pytest.mark.parametrize("change, differences", [(3e-10, 0), (5e-7, 0), (2e-6, 1), (1e-4, 1)])
def test_replay_verify_allows_rounding_in_a_fits_floats_only(
    tmp_path, session_log, change, differences
):
    # A log written on another CPU reproduces with rewards apart in the 10th decimal (NumPy's
    # exp and log round by CPU); a changed reward beyond 1e-6 is still a difference.
    def alter(events):
        learned = [e for e in events if e["type"] == "learned"][0]
        learned["reward"][0] += change
        learned["objective"] *= 1 + 1e-9

    result = invoke("replay", edited(tmp_path, session_log, alter), "--headless", "--verify")
    if differences:
        assert result.exit_code == 1, result.output
        assert result.stdout.splitlines()[1] == "1 difference(s) between the log and the engine:"
        assert " learned.reward: logged [" in result.stdout.splitlines()[2]
    else:
        assert result.exit_code == 0, result.output
        assert "verified: the engine reproduces every logged event" in result.stdout


def test_replay_verify_fails_on_an_altered_move_outcome(tmp_path, session_log):
    found = {}

    def alter(events):
        move = [e for e in events if e["type"] == "move"][3]
        found.update(seq=move["seq"], actual=move["actual"])
        move["actual"] = "left" if move["actual"] != "left" else "right"
        found["new"] = move["actual"]

    path = edited(tmp_path, session_log, alter)
    result = invoke("replay", path, "--headless", "--verify")
    assert result.exit_code == 1
    assert result.stdout.splitlines()[1:] == [
        "1 difference(s) between the log and the engine:",
        f"  seq {found['seq']} move.actual: logged {found['new']!r}, "
        f"reproduced {found['actual']!r}",
    ]


def test_replay_verify_fails_on_an_altered_prediction_state(tmp_path, session_log):
    def alter(events):
        step = next(e for e in events if e["type"] == "step" and e["name"] == "goal_prediction")
        step["cell"] = [-1, -1]

    path = edited(tmp_path, session_log, alter)
    result = invoke("replay", path, "--headless", "--verify")
    assert result.exit_code == 1
    assert "step.cell: logged [-1, -1], reproduced [" in result.stdout


def test_replay_of_a_log_cut_inside_an_event_notes_the_missing_records(tmp_path, session_log):
    lines = session_log.read_bytes().split(b"\n")
    k = next(i for i, line in enumerate(lines) if b'"type":"learned"' in line)
    path = tmp_path / session_log.name
    path.write_bytes(b"\n".join(lines[: k - 1]) + b"\n")  # ends with the set's last move
    follow_in_ledger(path, ledger_from=session_log.parent)  # as the kill left it
    result = invoke("replay", path, "--headless", "--verify")
    assert result.exit_code == 0, result.output
    assert (
        "note: the log ends part-way through its last event (interrupted); missing: "
        "demo_end, learned, step (lfdtui resume writes them)"
    ) in result.stdout


# --------------------------------------------------------------------------- simulate, resume


def test_simulate_writes_checkable_logs(tmp_path, tmp_path_factory):
    pairs = tmp_path_factory.mktemp("study") / "pairs.toml"  # blocks of 2: one EF, one NF
    pairs.write_text("[study]\nblock_size = 2\n", encoding="utf-8")
    result = invoke(
        "simulate", "-n", 2, "--seed", 5, "--out", tmp_path, "--condition", "auto", "--study", pairs
    )
    assert result.exit_code == 0, result.output
    logs = sorted(tmp_path.glob("*.jsonl"))
    assert [read_log(p).header["participant"] for p in logs] == ["sim-5-000", "sim-5-001"]
    assert sorted(read_log(p).header["condition"] for p in logs) == ["ef", "nf"]
    check = invoke("log", "check", *logs)
    assert check.exit_code == 0 and check.stdout.count("ended: completed") == 2
    assert all(replay(p).differences == [] for p in logs)
    # a summary line after the "wrote" lines, counted from the logs themselves
    summary = result.stdout.strip().splitlines()[-1]
    reached = {
        read_log(p).header["condition"]: any(
            e["type"] == "learned" and e["threshold_reached"] for e in read_log(p).events
        )
        for p in logs
    }
    assert summary.startswith("simulated 2 sessions (basic) in ")
    assert f"EF {int(reached['ef'])}/1 reached the threshold" in summary
    assert f"NF {int(reached['nf'])}/1 reached the threshold" in summary
    # piped, the log check is whole lines: a long path is never wrapped at 80 columns
    assert str(logs[0]) in check.stdout.splitlines()
    assert all(line == line.rstrip() for line in check.stdout.splitlines())


@pytest.mark.parametrize(
    "args, fragments",
    [
        (["simulate", "-n", "1", "--condition", "xf"], ["--condition", "unknown condition 'xf'"]),
        (["simulate", "-n", "1", "--teacher", "genius"], ["--teacher", "unknown teacher 'genius'"]),
        (["resume", "../x"], ["participant id '../x' contains '.'"]),
        (["resume", "a" * 65], ["65 characters long"]),
        (["resume", "P01", "--teacher", "genius"], ["unknown teacher 'genius'"]),
    ],
)
def test_bad_session_arguments_are_one_line_errors(tmp_path, args, fragments):
    assert_one_line_error(
        invoke(*args, "--sessions" if args[0] == "resume" else "--out", tmp_path), *fragments
    )


# ------------------------------------------------------------ hints that point the right way
def test_study_check_warns_about_template_parts_and_run_refuses_them(tmp_path):
    """The default statement's [name, email] parts are kept, but named."""
    path = tmp_path / "study.toml"
    path.write_text(invoke("study", "show", "--toml").stdout, encoding="utf-8")
    check = invoke("study", "check", path)
    assert check.exit_code == 0 and check.stdout.startswith("ok: ")
    warnings = check.stderr.strip().splitlines()
    assert (
        f"warning: {path}: texts.explanatory_statement: [name, email] is still to be "
        "filled in" in warnings[0]
    )
    assert any("[ethics office contact]" in w for w in warnings)
    assert any("texts.debrief" in w for w in warnings)
    refused = assert_one_line_error(
        invoke("run", "--study", path, "--sessions", tmp_path / "s"),
        "texts.explanatory_statement",
        "[name, email]",
        "--pilot",
    )
    assert "template parts" in refused and not (tmp_path / "s").exists()
    # --pilot goes past it (and then needs a terminal, which the test runner is not)
    piloted = invoke("run", "--pilot", "--study", path, "--sessions", tmp_path / "s")
    assert_one_line_error(piloted, "needs a terminal")
    path.write_text(
        '[texts]\nexplanatory_statement = "A study by Ann Lee, ann@example.org."\n',
        encoding="utf-8",
    )
    assert "explanatory_statement" not in invoke("study", "check", path).stderr
    refused = assert_one_line_error(
        invoke("run", "--study", path, "--sessions", tmp_path / "s"),
        "texts.debrief",
        "[name, email]",
        "--pilot",
    )
    assert "the debrief still has template parts" in refused  # whom to ask for a withdrawal
    path.write_text(
        '[texts]\nexplanatory_statement = "A study by Ann Lee, ann@example.org."\n'
        'debrief = "Thank you! To withdraw your data, write to ann@example.org."\n',
        encoding="utf-8",
    )
    assert_one_line_error(
        invoke("run", "--study", path, "--sessions", tmp_path / "s"), "needs a terminal"
    )


def _session_that_ended(folder: Path, how: str, participant: str) -> Path:
    config = load_study(None)
    from lfdtui.store.session import Session

    session = Session.start(config, folder, participant, "ef", seed=1)
    session.submit("continue", {})
    if how == "declined":
        session.submit("consent", {"agree": False})
    else:
        session.submit("quit", {})
    session.close()
    return session.path


def test_run_of_an_existing_id_says_resume_only_when_it_can_be_resumed(tmp_path):
    """A finished session is never told to resume; an unfinished one gets the
    command with its own sessions folder."""
    folder = tmp_path / "lab sessions"
    _session_that_ended(folder, "declined", "D01")
    _session_that_ended(folder, "quit", "Q01")
    done = assert_one_line_error(
        invoke("run", "--pilot", "--participant", "D01", "--sessions", folder),
        "D01 already took part",
    )
    assert "resume" not in done and "new id" in done
    assert_one_line_error(
        invoke("run", "--pilot", "--participant", "Q01", "--sessions", folder),
        f"lfdtui resume --sessions '{folder}' Q01",
    )
    missing = assert_one_line_error(invoke("resume", "X01", "--sessions", folder), "X01")
    assert "lfdtui run" not in missing and "--sessions" in missing


def test_run_with_a_file_as_sessions_folder_says_so(tmp_path):
    path = tmp_path / "a-file"
    path.write_text("x", encoding="utf-8")
    line = assert_one_line_error(
        invoke("run", "--pilot", "--participant", "F01", "--sessions", path), "not a folder"
    )
    assert "free disk space" not in line


def test_the_resume_hint_of_run_names_the_study_the_session_ran(tmp_path):
    """The hint is the command that continues the session: with the study file it started
    with (resume refuses another study's configuration)."""
    from lfdtui.store.session import Session

    study = tmp_path / "my_study.toml"
    study.write_text('[study]\nname = "mine"\n', encoding="utf-8")
    folder = tmp_path / "sessions"
    session = Session.start(load_study(study), folder, "S01", "ef", seed=1)
    session.submit("continue", {})
    session.submit("quit", {})
    session.close()
    assert_one_line_error(
        invoke("run", "--pilot", "--participant", "S01", "--study", study, "--sessions", folder),
        f"lfdtui resume --sessions {folder} --study {study} S01",
    )
