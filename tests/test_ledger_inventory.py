"""A deleted log is noticed: checks start from the ledger; a log it does not name is left out."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.study.config import study_from_text


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """A sessions folder with two complete simulated sessions, one per condition."""
    folder = tmp_path_factory.mktemp("two")
    os.chmod(folder, 0o700)
    config = study_from_text(SMALL_STUDY)
    run_simulated_session(config, folder, "P01", "ef", 5)
    run_simulated_session(config, folder, "P02", "nf", 6)
    return folder


@pytest.fixture
def folder(study, tmp_path) -> Path:
    shutil.copytree(study, tmp_path / "sessions")
    return tmp_path / "sessions"


def lfdtui(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "COLUMNS": "250"},
    )


def test_a_deleted_log_is_a_problem_of_log_check_and_analyze(folder, tmp_path):
    (gone,) = folder.glob("P02_*.jsonl")
    gone.unlink()
    checked = lfdtui("log", "check", *folder.glob("*.jsonl"))
    assert checked.returncode == 1, checked.stdout
    assert (
        f"{gone.name}: the ledger names this log (participant P02, NF, completed" in checked.stdout
    )
    plain = lfdtui("analyze", folder, "--no-figures", "--out", tmp_path / "a")
    assert plain.returncode == 0 and gone.name in plain.stdout
    strict = lfdtui("analyze", folder, "--strict", "--no-figures", "--out", tmp_path / "b")
    assert strict.returncode == 1
    report = (tmp_path / "b" / "report.md").read_text()
    row = next(
        line
        for line in report.splitlines()
        if gone.name.replace("_", "\\_") in line or gone.name in line
    )
    assert "missing" in row and "P02" in row
    verified = lfdtui("analyze", folder, "--verify", "--no-figures", "--out", tmp_path / "c")
    assert verified.returncode == 1


def test_a_log_the_ledger_does_not_name_is_listed_and_left_out(folder, tmp_path):
    (real,) = folder.glob("P02_*.jsonl")
    planted = folder / real.name.replace("P02", "P09")
    shutil.copy(real, planted)
    result = lfdtui("analyze", folder, "--no-figures", "--out", tmp_path / "a")
    assert "unlisted" in result.stdout and planted.name in result.stdout
    assert "1 left out" in result.stdout
    kept = lfdtui("analyze", folder, "--include-unlisted", "--no-figures", "--out", tmp_path / "b")
    assert "(use --include-unlisted)" not in kept.stdout
    assert "does not name are included (--include-unlisted)" in kept.stdout
