"""Trust that holds against someone with the files but not the key: no downgrade of a keyed
study to unchained logs, an authenticated ledger (a rolled-back head shows), and a log the
ledger names must be there with its record."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.chain import KEY_ENV
from lfdtui.store.integrity import verify_log
from lfdtui.store.log_writer import encode_line
from lfdtui.study.config import study_from_text

KEY = "a lab secret of 32 characters.."
SCHEMA1 = Path(__file__).parent / "data" / "schema1"
OLD_LOG = sorted(SCHEMA1.glob("*.jsonl"))[0]


@pytest.fixture(scope="module")
def keyed(tmp_path_factory) -> Path:
    """A keyed sessions folder with one complete simulated session (log and ledger)."""
    folder = tmp_path_factory.mktemp("keyed")
    os.chmod(folder, 0o700)
    os.environ[KEY_ENV] = KEY
    try:
        run_simulated_session(study_from_text(SMALL_STUDY), folder, "P01", "ef", 5)
    finally:
        del os.environ[KEY_ENV]
    return folder


@pytest.fixture
def folder(keyed, tmp_path, monkeypatch) -> Path:
    """A copy of the keyed folder, with the key set."""
    monkeypatch.setenv(KEY_ENV, KEY)
    copy = tmp_path / "sessions"
    shutil.copytree(keyed, copy)
    return copy


def lfdtui(*args: str, key: str | None = KEY) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != KEY_ENV}
    env.update({KEY_ENV: key} if key else {}, COLUMNS="200")
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def lines_of(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_bytes().splitlines()]


def forge_old_log(folder: Path, participant: str = "P77") -> Path:
    """A schema-1 log (no chain) for a new, human participant, as a forger without the key
    writes it: a valid old log with its header changed (schema 1 covers nothing)."""
    records = lines_of(OLD_LOG)
    records[0].update(participant=participant, simulated=False)
    path = folder / OLD_LOG.name.replace("sim-5-000", participant)
    path.write_bytes(b"".join(encode_line(r) for r in records))
    return path


def the_log(folder: Path) -> Path:
    (log,) = folder.glob("P01_*.jsonl")
    return log


def test_a_forged_schema_1_log_in_a_keyed_folder_is_refused(folder, tmp_path):
    forged = forge_old_log(folder)
    assert verify_log(forged).problems
    checked = lfdtui("log", "check", str(forged))
    assert checked.returncode == 1 and "schema 1" in checked.stdout, checked.stdout
    replayed = lfdtui("replay", str(forged), "--headless", "--verify")
    assert replayed.returncode == 1 and "verified" not in replayed.stdout, replayed.stdout
    analysed = lfdtui(
        "analyze",
        str(folder),
        "--verify",
        "--strict",
        "--no-figures",
        "--out",
        str(tmp_path / "out"),
    )
    assert analysed.returncode == 1, analysed.stdout
    report = (tmp_path / "out" / "report.md").read_text()
    assert "P77" not in report.split("Left out")[0]  # not analysed as a participant


def test_the_allow_flag_does_not_admit_a_forgery_the_folder_contradicts(folder):
    forged = forge_old_log(folder)
    checked = lfdtui("log", "check", "--allow-unkeyed-old-logs", str(forged))
    assert checked.returncode == 1 and "rewritten as an old one is refused" in checked.stdout


def test_a_keyed_log_rewritten_as_schema_1_is_refused_even_when_old_logs_are_allowed(folder):
    log = the_log(folder)
    records = lines_of(log)
    records[0]["schema"] = 1
    del records[0]["chain"]
    for record in records[1:]:
        del record["prev"]
    log.write_bytes(b"".join(encode_line(r) for r in records))
    for args in ((), ("--allow-unkeyed-old-logs",)):
        checked = lfdtui("log", "check", *args, str(log))
        assert checked.returncode == 1, checked.stdout
        assert "the ledger holds a chain head for this file" in checked.stdout


def test_the_schema_1_fixtures_check_without_a_key_and_with_one_only_when_allowed(tmp_path):
    shutil.copytree(SCHEMA1, tmp_path / "old")
    logs = [str(p) for p in sorted((tmp_path / "old").glob("*.jsonl"))]
    plain = lfdtui("log", "check", *logs, key=None)
    assert plain.returncode == 0 and plain.stdout.count("ok") == 2, plain.stdout
    keyed = lfdtui("log", "check", *logs)
    assert keyed.returncode == 1 and "--allow-unkeyed-old-logs" in keyed.stdout
    allowed = lfdtui("log", "check", "--allow-unkeyed-old-logs", *logs)
    assert allowed.returncode == 0 and allowed.stdout.count("ok") == 2, allowed.stdout
    replayed = lfdtui("replay", logs[0], "--headless", "--verify", "--allow-unkeyed-old-logs")
    assert replayed.returncode == 0 and "verified" in replayed.stdout, replayed.stdout


def _roll_back(folder: Path) -> Path:
    """Cut the log's last line and move the ledger's head back to the line before, as a
    forger without the key can."""
    log = the_log(folder)
    lines = log.read_bytes().splitlines(keepends=True)
    removed = json.loads(lines[-1])
    log.write_bytes(b"".join(lines[:-1]))
    ledger_path = folder / "assignments.json"
    ledger = json.loads(ledger_path.read_text())
    record = ledger["records"][-1]
    record.update(lines=len(lines) - 1, last_hash=removed["prev"], completed_utc=None)
    ledger_path.write_text(json.dumps(ledger))
    return log


def test_a_rolled_back_ledger_head_is_detected(folder, tmp_path):
    log = _roll_back(folder)
    problems = verify_log(log).problems
    assert any("authentication code does not match" in p for p in problems), problems
    checked = lfdtui("log", "check", str(log))
    assert checked.returncode == 1 and "authentication code" in checked.stdout
    analysed = lfdtui(
        "analyze", str(folder), "--verify", "--no-figures", "--out", str(tmp_path / "out")
    )
    assert analysed.returncode == 1 and "authentication code" in analysed.stdout


def test_a_ledger_stripped_of_its_authentication_is_refused(folder):
    log = _roll_back(folder)
    ledger_path = folder / "assignments.json"
    ledger = json.loads(ledger_path.read_text())
    del ledger["auth"]
    ledger_path.write_text(json.dumps(ledger))
    for args in ((), ("--allow-unkeyed-old-logs",)):  # this log's lfdtui keyed its ledger
        checked = lfdtui("log", "check", *args, str(log))
        assert checked.returncode == 1 and "not authenticated under the key" in checked.stdout


def test_a_changed_keyed_ledger_stops_new_sessions_and_is_never_rewritten(folder):
    from lfdtui.errors import LfdError
    from lfdtui.store.ledger import Ledger

    _roll_back(folder)
    before = (folder / "assignments.json").read_bytes()
    with pytest.raises(LfdError, match="authentication code does not match"):
        Ledger(folder).assign("P02", "auto")
    assert (folder / "assignments.json").read_bytes() == before


def test_a_keyed_ledger_is_not_rewritten_without_its_key(folder, monkeypatch):
    from lfdtui.errors import LfdError
    from lfdtui.store.ledger import Ledger

    monkeypatch.delenv(KEY_ENV)
    with pytest.raises(LfdError, match="ledger is keyed"):
        Ledger(folder).assign("P02", "auto")


def test_a_missing_ledger_or_record_is_a_problem(folder):
    log = the_log(folder)
    ledger_path = folder / "assignments.json"
    (folder / "kept.json").write_bytes(ledger_path.read_bytes())
    ledger_path.unlink()
    problems = verify_log(log).problems
    assert problems and "no ledger" in problems[0]
    assert lfdtui("log", "check", str(log)).returncode == 1
    os.environ.pop(KEY_ENV)
    ledger = json.loads((folder / "kept.json").read_text())
    ledger["records"] = []
    del ledger["auth"]
    ledger_path.write_text(json.dumps(ledger))
    os.environ[KEY_ENV] = KEY
    problems = verify_log(log).problems
    assert any("has no record of it" in p for p in problems), problems


def test_without_a_key_log_check_says_what_a_key_would_add(tmp_path):
    folder = tmp_path / "plain"
    log = run_simulated_session(study_from_text(SMALL_STUDY), folder, "P03", "nf", 6)
    checked = lfdtui("log", "check", str(log), key=None)
    assert checked.returncode == 0
    assert f"note: no ${KEY_ENV}" in checked.stdout


def test_the_schema_1_fixtures_check_with_the_old_note_without_a_key():
    from lfdtui.store.integrity import SCHEMA_1_NOTE

    check = verify_log(OLD_LOG)
    assert check.problems == [] and SCHEMA_1_NOTE in check.notes
