"""Hostile argument values and outputs: one `error:` line, never a traceback or a runaway
(power --teacher '' or --n 99999999999999999999 traced back, --studies 1000000000 grew memory
without end, --jobs 100000 hung; analyze --out on a full disk traced back; `| head -1` made
analyze and log check exit 1 and lose their files)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.study.config import study_from_text
from test_maps import _open_map


def lfdtui(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "COLUMNS": "400"},
    )


def _one_error_line(result: subprocess.CompletedProcess, *fragments: str) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


SMALL_RUN = ["--n", "3", "--studies", "1", "--jobs", "1", "--teacher", "adaptive"]


@pytest.mark.parametrize(
    "args, fragments",
    [
        (["--teacher", ""], ["--teacher: no teacher given"]),
        (["--teacher", " , "], ["--teacher: no teacher given"]),
        (
            ["--n", "99999999999999999999"],
            ["--n: 99999999999999999999 participants per group; at most 1000"],
        ),
        (["--studies", "1000000000"], ["--studies: 1000000000 studies per group size; at most"]),
        (["--studies", "50000"], ["--studies: the run would simulate 22600000 sessions; at most"]),
        (["--jobs", "100000"], ["--jobs: 100000 worker processes; at most"]),
        (["--out", "/dev/null"], ["/dev/null: is not a folder"]),
        (["--alpha", "nan"], ["--alpha: nan is not a number"]),
        (["--target", "nan"], ["--target: nan is not a number"]),
        (["--out", "/proc/1/x"], ["/proc/1/x", "cannot write the power run's files"]),
    ],
)
def test_power_refuses_hostile_arguments_with_one_error_line(args, fragments, tmp_path):
    given = dict(zip(SMALL_RUN[::2], SMALL_RUN[1::2], strict=True))
    given.update(dict(zip(args[::2], args[1::2], strict=False)))
    given.setdefault("--out", str(tmp_path / "power"))
    if "--n" not in args and "--studies" in args:
        given["--n"] = "10,13,20,30,40"  # the default sizes: 226 sessions a study
    if "--teacher" not in args and "--studies" in args:
        given["--teacher"] = "adaptive,null"
    result = lfdtui("power", *[x for pair in given.items() for x in pair], timeout=60)
    _one_error_line(result, *fragments)


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("logs")
    config = study_from_text(SMALL_STUDY)
    for participant, condition in (("P01", "ef"), ("P02", "nf")):
        run_simulated_session(config, folder, participant, condition, 1)
    return folder


def test_analyze_out_under_a_file_is_one_error_line(sessions, tmp_path):
    (tmp_path / "file").write_text("")
    result = lfdtui("analyze", str(sessions), "--out", str(tmp_path / "file" / "x"), "--no-figures")
    _one_error_line(
        result, str(tmp_path / "file"), "cannot write the analysis", "the logs are unchanged"
    )


def test_analyze_on_a_full_disk_is_one_error_line(sessions, tmp_path, monkeypatch):
    from lfdtui.analysis import report
    from lfdtui.cli.main import build_app

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(report, "write_report", full)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        build_app("analyze"), ["analyze", str(sessions), "--out", str(out), "--no-figures"]
    )
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert (
        f"error: {out / 'report.md'}: cannot write the analysis (No space left on device)"
        in result.output + getattr(result, "stderr", "")
    )


def test_analyze_refuses_a_runaway_jobs_count(sessions, tmp_path):
    _one_error_line(
        lfdtui("analyze", str(sessions), "--out", str(tmp_path / "out"), "--jobs", "100000"),
        "--jobs: 100000 worker processes; at most",
    )


def _with_closed_stdout(*args: str) -> subprocess.CompletedProcess:
    """The command with its stdout a pipe whose reader is gone (``| head -0``)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "lfdtui", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "COLUMNS": "400"},
    )
    proc.stdout.close()
    _, stderr = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(args, proc.returncode, "", stderr)


def test_analyze_into_a_closed_pipe_writes_its_files_and_exits_as_usual(sessions, tmp_path):
    out = tmp_path / "out"
    result = _with_closed_stdout("analyze", str(sessions), "--out", str(out), "--no-figures")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert (out / "report.md").read_text().startswith("#")
    assert (out / "tables" / "participants.csv").exists()


def test_log_check_into_a_closed_pipe_exits_as_usual(sessions):
    logs = sorted(map(str, sessions.glob("*.jsonl")))
    result = _with_closed_stdout("log", "check", *logs)
    assert (result.returncode, result.stderr) == (0, "")
    bad = sessions.parent / "bad.jsonl"
    bad.write_text("{}\n")
    result = _with_closed_stdout("log", "check", *logs, str(bad))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith("error: ")


@pytest.mark.parametrize(
    "args, fragments",
    [
        (["--participants", "100000000"], ["--participants: 100000000 sessions; at most 10000"]),
        (["--participants", "2", "--jobs", "100000"], ["--jobs: 100000 worker processes; at most"]),
    ],
)
def test_simulate_refuses_a_runaway_run_in_one_line(tmp_path, args, fragments):
    result = lfdtui("simulate", *args, "--out", str(tmp_path / "out"), timeout=60)
    _one_error_line(result, *fragments)
    assert not (tmp_path / "out").exists()  # refused before the ledger was written


def test_study_check_refuses_a_huge_map_at_once_with_one_error_line(tmp_path):
    (tmp_path / "big.txt").write_text(_open_map(1000))
    study = tmp_path / "big.toml"
    study.write_text('[study]\nname = "big"\n[world]\nmap = "big.txt"\n')
    result = subprocess.run(
        [sys.executable, "-m", "lfdtui", "study", "check", str(study)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.startswith("error: ") and len(result.stderr.splitlines()) == 1
    assert "big.txt" in result.stderr and "at most" in result.stderr
