"""Tamper-evident logs (issue: 18 of 24 kinds of hand edit passed `log check` and
`replay --verify`, and `analyze` used them): each kind is detected, and so is every random
single edit (hypothesis)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.chain import KEY_ENV, Chain
from lfdtui.store.integrity import SCHEMA_1_NOTE, verify_log
from lfdtui.store.log import LogError, sha256_text
from lfdtui.store.log_writer import encode_line
from lfdtui.study.config import study_from_text


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Path:
    """A folder with one complete simulated session (and its ledger)."""
    folder = tmp_path_factory.mktemp("original")
    os.chmod(folder, 0o700)
    run_simulated_session(study_from_text(SMALL_STUDY), folder, "P01", "ef", 5)
    return folder


@pytest.fixture
def copy(original, tmp_path) -> Path:
    """A copy of the original folder; returns its log's path."""
    folder = tmp_path / "sessions"
    shutil.copytree(original, folder)
    (log,) = folder.glob("*.jsonl")
    return log


def lines_of(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_bytes().splitlines()]


def write(path: Path, records: list[dict]) -> None:
    path.write_bytes(b"".join(encode_line(r) for r in records))


def first(records: list[dict], kind: str) -> dict:
    return next(r for r in records if r.get("type") == kind)


def _survey(r):
    answers = first(r, "survey")["answers"]
    key = next(iter(answers))
    answers[key] = answers[key] % 7 + 1  # another rating, still in 1-7


def _survey_1000(r):
    first(r, "survey")["answers"][next(iter(first(r, "survey")["answers"]))] = 1000


def _prediction(r, kind, key):
    event = first(r, kind)
    other = {
        "action": "up"
        if event["action" if kind == "predict_action" else "goal"] != "up"
        else "down",
        "goal": "none" if event.get("goal") != "none" else "preferred",
    }[key]
    event[key] = other
    event["correct"] = other == event["correct_answer"]


def _insert(r, records):
    at = len(r) // 2
    r[at:at] = records


def _renumber(r):
    for seq, event in enumerate(r[1:], start=1):
        event["seq"] = seq


EDITS = {
    "survey answer": _survey,
    "survey answer 1000": _survey_1000,
    "survey feedback": lambda r: first(r, "survey").update(feedback="edited"),
    "demographic answer": lambda r: first(r, "demographics")["answers"].update(
        {next(iter(first(r, "demographics")["answers"])): 7}
    ),
    "action prediction and its correct flag": lambda r: _prediction(r, "predict_action", "action"),
    "goal prediction and its correct flag": lambda r: _prediction(r, "predict_goal", "goal"),
    "certainty": lambda r: first(r, "predict_action").update(
        certainty=1 if first(r, "predict_action")["certainty"] != 1 else 2
    ),
    "certainty 9": lambda r: first(r, "predict_goal").update(certainty=9),
    "t_utc": lambda r: first(r, "survey").update(t_utc="2020-01-01T00:00:00.000Z"),
    "t_mono": lambda r: first(r, "survey").update(t_mono=first(r, "survey")["t_mono"] + 0.5),
    "header participant": lambda r: r[0].update(participant="P99"),
    "header start time": lambda r: r[0].update(started_utc="2020-01-01T00:00:00.000Z"),
    "study text with its hash kept": lambda r: r[0]["study"].update(
        text=r[0]["study"]["text"] + "\n# edited\n"
    ),
    "map text with its hash kept": lambda r: r[0].update(
        map_text=r[0]["map_text"].replace(".", "#", 1)
    ),
    "map_sha256 not matching the map": lambda r: r[0].update(map_sha256=sha256_text("x")),
    "header condition": lambda r: r[0].update(condition="nf"),
    "header seed": lambda r: r[0].update(seed=r[0]["seed"] + 1),
    "move outcome": lambda r: first(r, "move").update(slipped=not first(r, "move")["slipped"]),
    "learned performance": lambda r: first(r, "learned").update(performance=0.99),
    "consent": lambda r: first(r, "consent").update(agree=False),
    "inserted note": lambda r: (
        _insert(r, [dict(first(r, "continue"), type="note", text="inserted")]),
        _renumber(r),
    ),
    "inserted quit/resume pair": lambda r: (
        _insert(
            r, [dict(first(r, "continue"), type="quit"), dict(first(r, "continue"), type="resumed")]
        ),
        _renumber(r),
    ),
    "deleted line": lambda r: (r.pop(len(r) // 2), _renumber(r)),
    "deleted tail": lambda r: r.__delitem__(slice(len(r) - 10, None)),
}


def test_there_are_24_kinds_of_edit():
    assert len(EDITS) == 24


@pytest.mark.parametrize("kind", sorted(EDITS))
def test_each_kind_of_hand_edit_is_detected(copy, kind):
    records = lines_of(copy)
    EDITS[kind](records)
    write(copy, records)
    check = verify_log(copy)
    assert check.problems, kind


def test_an_edit_with_the_chain_recomputed_is_caught_by_the_ledger_head(copy):
    records = lines_of(copy)
    _survey(records)
    _rechain(records, Chain(None))
    write(copy, records)
    assert verify_log(copy).problems == [
        f"line {len(records)}: differs from the digest the ledger kept for it"
    ]


def test_an_out_of_range_value_with_chain_and_ledger_rewritten_is_still_caught(copy):
    records = lines_of(copy)
    _survey_1000(records)
    _rechain(records, Chain(None))
    write(copy, records)
    (copy.parent / "assignments.json").unlink()  # no ledger to compare with
    problems = verify_log(copy).problems
    assert len(problems) == 2 and "survey.answers is" in problems[0] and "1-7" in problems[0]
    assert problems[1].startswith("no ledger (assignments.json) beside this log")


def _rechain(records: list[dict], chain: Chain) -> None:
    previous = encode_line(records[0])[:-1]
    for record in records[1:]:
        record["prev"] = chain.digest(previous)
        previous = encode_line(record)[:-1]


def test_with_a_key_a_chain_recomputed_without_it_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv(KEY_ENV, "a lab secret of 32 characters..")
    folder = tmp_path / "keyed"
    folder.mkdir(mode=0o700)
    path = run_simulated_session(study_from_text(SMALL_STUDY), folder, "P02", "nf", 6)
    assert lines_of(path)[0]["chain"]["alg"] == "hmac-sha256"
    assert verify_log(path).problems == []
    records = lines_of(path)
    _survey(records)
    _rechain(records, Chain(b"a guessed key, not the lab's one"))
    write(path, records)
    assert any("chain link does not match" in p for p in verify_log(path).problems)
    records[0]["chain"] = {"alg": "sha256"}  # a downgrade to an unkeyed chain
    _rechain(records, Chain(None))
    write(path, records)
    assert any("the log is not keyed, but" in p for p in verify_log(path).problems)
    monkeypatch.delenv(KEY_ENV)
    write(path, lines_of(path))
    keyed = lines_of(path)
    keyed[0]["chain"] = {"alg": "hmac-sha256", "key_id": "0" * 16}
    write(path, keyed)
    assert any("set $LFDTUI_LOG_KEY to verify it" in p for p in verify_log(path).problems)


def test_a_chained_log_rewritten_as_schema_1_is_refused_not_noted(copy):
    """A schema-1 log whose ledger keeps a chain head was written with a chain: a downgrade
    (the schema-1 fixtures, with no ledger, still check with a note: test_keyed_trust)."""
    records = lines_of(copy)
    records[0]["schema"] = 1
    del records[0]["chain"]
    for record in records[1:]:
        del record["prev"]
    write(copy, records)
    check = verify_log(copy)
    assert len(check.problems) == 1 and SCHEMA_1_NOTE not in check.notes
    assert "the ledger holds a chain head for this file" in check.problems[0]


def test_replay_verify_runs_the_log_checks_first(copy):
    records = lines_of(copy)
    first(records, "survey")["seq"] += 1  # replay alone would not mind
    write(copy, records)
    result = subprocess.run(
        [sys.executable, "-m", "lfdtui", "replay", str(copy), "--headless", "--verify"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 1
    assert "problem(s) found by the log checks" in result.stdout
    assert "verified" not in result.stdout


def test_analyze_leaves_out_a_failing_log_and_says_why(copy, tmp_path):
    records = lines_of(copy)
    _survey_1000(records)
    write(copy, records)
    args = [sys.executable, "-m", "lfdtui", "analyze", str(copy.parent), "--no-figures"]
    left_out = subprocess.run(
        args + ["--out", str(tmp_path / "a")],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "200"},
    )
    assert "chain link does not match" in left_out.stdout
    assert "no participant could be analysed" in left_out.stdout
    kept = subprocess.run(
        args + ["--out", str(tmp_path / "b"), "--include-unverified"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "200"},
    )
    report = (tmp_path / "b" / "report.md").read_text()
    assert "\\[unverified\\]" in report and "failed verification are included" in report
    assert kept.returncode == 0, kept.stdout


EDIT_KINDS = ("change", "insert", "delete", "reorder", "truncate")


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kind=st.sampled_from(EDIT_KINDS),
    where=st.floats(0, 1, exclude_max=True),
    other=st.floats(0, 1, exclude_max=True),
    byte=st.integers(1, 255),
)
def test_every_random_single_edit_is_detected(original, tmp_path_factory, kind, where, other, byte):
    folder = tmp_path_factory.mktemp("edit")
    shutil.copytree(original, folder, dirs_exist_ok=True)
    (path,) = folder.glob("*.jsonl")
    data = path.read_bytes()
    lines = data.splitlines(keepends=True)
    i, j = int(where * len(lines)), int(other * len(lines))
    if kind == "change":
        k = int(where * len(data))
        if data[k] == byte:
            byte = (byte % 255) + 1
        data = data[:k] + bytes([byte]) + data[k + 1 :]
    elif kind == "insert":
        data = b"".join(lines[:i] + [lines[j]] + lines[i:])
    elif kind == "delete":
        data = b"".join(lines[:i] + lines[i + 1 :])
    elif kind == "reorder":
        if i == j:
            j = (i + 1) % len(lines)
        lines[i], lines[j] = lines[j], lines[i]
        data = b"".join(lines)
    else:
        data = data[: int(where * len(data))]
    path.write_bytes(data)
    try:
        check = verify_log(path)
    except LogError:
        return  # unreadable: detected
    assert check.problems, (kind, i, j)


def test_a_log_cut_at_its_final_newline_is_detected(copy):
    """Found by the random edits: only the last byte (the newline) cut off."""
    copy.write_bytes(copy.read_bytes()[:-1])
    lines = len(copy.read_bytes().splitlines())
    assert verify_log(copy).problems == [
        f"line {lines}: has no newline at its end: the file was cut after its last byte"
    ]
