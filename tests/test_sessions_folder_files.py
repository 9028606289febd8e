"""Every file read from a sessions folder is a regular file, not a link, of bounded size, and
strict JSON (a FIFO ledger hung log check, analyze, simulate and links; /dev/zero as the ledger
grew log check to gigabytes; NaN, 1e400 and repeated keys were read as if valid)."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.errors import LfdError
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.ledger import Ledger
from lfdtui.store.links import LinkStore
from lfdtui.store.log import LogError
from lfdtui.store.log_reader import read_log
from lfdtui.store.safefile import MAX_LEDGER_BYTES, MAX_LINKS_BYTES
from lfdtui.study.config import study_from_text


def lfdtui(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI as a subprocess; a hang is a TimeoutExpired."""
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "COLUMNS": "400"},
    )


@pytest.fixture(scope="module")
def one_session(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("one") / "sessions"
    folder.mkdir(mode=0o700)
    run_simulated_session(study_from_text(SMALL_STUDY), folder, "P01", "ef", 1)
    return folder


@pytest.fixture
def folder(one_session, tmp_path) -> Path:
    copy = tmp_path / "sessions"
    shutil.copytree(one_session, copy)
    copy.chmod(0o700)
    return copy


def _log(folder: Path) -> Path:
    return next(folder.glob("*.jsonl"))


def _one_error_line(result: subprocess.CompletedProcess, *fragments: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


COMMANDS = {
    "log check": lambda f: ["log", "check", str(_log(f))],
    "analyze": lambda f: ["analyze", str(f), "--out", str(f.parent / "out"), "--no-figures"],
    "simulate": lambda f: ["simulate", "-n", "1", "--out", str(f)],
    "links list": lambda f: ["links", "list", "--sessions", str(f)],
    "links create": lambda f: ["links", "create", "-n", "1", "--sessions", str(f)],
}


def _named_problem(result: subprocess.CompletedProcess, *fragments: str) -> None:
    """`log check` and `analyze` report an unreadable ledger as a problem of each log."""
    assert "Traceback" not in result.stderr
    assert result.returncode == 1, result.stdout + result.stderr
    text = " ".join(result.stdout.split())
    for fragment in fragments:
        assert fragment in text, text


def test_a_fifo_ledger_hangs_no_command_and_is_named(folder):
    (folder / "assignments.json").unlink()
    os.mkfifo(folder / "assignments.json")
    for command in ("log check", "analyze"):
        _named_problem(
            lfdtui(*COMMANDS[command](folder)), "assignments.json", "is not a regular file"
        )
    _one_error_line(
        lfdtui(*COMMANDS["simulate"](folder)), "assignments.json", "is not a regular file"
    )


@pytest.mark.parametrize("command", ["links list", "links create"])
def test_a_fifo_links_file_hangs_no_command_and_is_named(folder, command):
    os.mkfifo(folder / "links.json")
    result = lfdtui(*COMMANDS[command](folder))
    _one_error_line(result, "links.json", "is not a regular file")


def test_a_fifo_log_hangs_no_analysis(folder):
    os.mkfifo(folder / "P02_default_20261212T101500Z.jsonl")
    result = lfdtui(*COMMANDS["analyze"](folder))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 analysed" in result.stdout


def test_dev_zero_as_the_ledger_is_refused_at_once(folder):
    (folder / "assignments.json").unlink()
    (folder / "assignments.json").symlink_to("/dev/zero")
    _named_problem(
        lfdtui(*COMMANDS["log check"](folder), timeout=60), "assignments.json", "is a symbolic link"
    )
    with pytest.raises(LfdError, match="is a symbolic link"):
        Ledger(folder).records()


def test_a_ledger_over_its_cap_is_refused_naming_the_cap(folder):
    ledger = folder / "assignments.json"
    with open(ledger, "r+b") as handle:  # sparse: nothing of it is read
        handle.truncate(MAX_LEDGER_BYTES + 1)
    _named_problem(
        lfdtui(*COMMANDS["log check"](folder), timeout=60),
        "assignments.json",
        f"at most {MAX_LEDGER_BYTES} bytes",
    )


def test_a_links_file_over_its_cap_is_refused_naming_the_cap(folder):
    with open(folder / "links.json", "wb") as handle:
        handle.truncate(MAX_LINKS_BYTES + 1)
    with pytest.raises(LfdError, match=f"at most {MAX_LINKS_BYTES} bytes"):
        LinkStore(folder).records()


def test_a_symlinked_ledger_is_refused_even_when_it_is_valid(folder, tmp_path):
    real = tmp_path / "elsewhere.json"
    (folder / "assignments.json").rename(real)
    (folder / "assignments.json").symlink_to(real)
    with pytest.raises(LfdError, match="symbolic link") as raised:
        Ledger(folder).records()
    assert raised.value.where == str(folder / "assignments.json")


def test_a_symlinked_links_file_is_refused(folder, tmp_path):
    LinkStore(tmp_path).create(1)
    (folder / "links.json").symlink_to(tmp_path / "links.json")
    with pytest.raises(LfdError, match="symbolic link"):
        LinkStore(folder).records()


def _rewrite_line(path: Path, number: int, edit) -> None:
    lines = path.read_bytes().split(b"\n")
    lines[number - 1] = edit(lines[number - 1].decode()).encode()
    path.write_bytes(b"\n".join(lines))


@pytest.mark.parametrize(
    "edit, problem",
    [
        (
            lambda line: line.replace('"t_mono":', '"t_mono":NaN,"x":', 1),
            "NaN is not a JSON number",
        ),
        (
            lambda line: line.replace('"t_mono":', '"t_mono":Infinity,"x":', 1),
            "Infinity is not a JSON number",
        ),
        (
            lambda line: line.replace('"t_mono":', '"t_mono":1e400,"x":', 1),
            "the number 1e400 is out of range",
        ),
        (lambda line: line.replace('"seq":', '"seq":5,"seq":', 1), "the key 'seq' appears twice"),
    ],
)
def test_the_log_reader_refuses_non_numbers_and_repeated_keys_naming_file_and_line(
    folder, edit, problem
):
    log = _log(folder)
    _rewrite_line(log, 3, edit)
    with pytest.raises(LogError, match=problem) as raised:
        read_log(log)
    assert raised.value.where == f"{log}:3"


def test_a_repeated_key_in_the_ledger_is_refused(folder):
    ledger = folder / "assignments.json"
    text = ledger.read_text()
    ledger.write_text(text.replace('"condition":', '"condition": "nf", "condition":', 1))
    with pytest.raises(LfdError, match="appears twice"):
        Ledger(folder).records()
    assert json.loads(ledger.read_text())  # the lenient reader would have taken it


def test_a_device_node_as_the_ledger_is_refused_without_reading_it(folder):
    ledger = folder / "assignments.json"
    ledger.unlink()
    try:  # the device /dev/zero is, in place of the ledger (a bind mount looks the same)
        os.mknod(ledger, 0o600 | stat.S_IFCHR, os.makedev(1, 5))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    with pytest.raises(LfdError, match="is not a regular file") as raised:
        Ledger(folder).records()
    assert raised.value.where == str(ledger)
