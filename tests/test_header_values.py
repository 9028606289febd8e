"""Bad header values are one `error:` line naming the field (issue: `log check` said ok while
`replay --verify` and `resume` threw tracebacks on slip "x", an unknown learner, ...)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.store.log_writer import encode_line
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text

BAD = {
    "slip text": (("study", "slip"), "x", "world.slip"),
    "slip 2.0": (("study", "slip"), 2.0, "world.slip"),
    "unknown learner": (("study", "learner"), "nosuch", "learner.name"),
    "bad learner settings": (("study", "learner_settings"), {"nosuch": 1}, "learner.settings"),
    "demos_per_set 0": (("study", "demos_per_set"), 0, "demonstrations.per_set"),
    "negative seed": (("seed",), -1, "seed"),
    "condition xx": (("condition",), "xx", "condition"),
    "threshold as text": (
        ("study", "performance_threshold"),
        "0.8",
        "protocol.performance_threshold",
    ),
    "negative max_sets": (("study", "max_sets"), -2, "protocol.max_sets"),
}


@pytest.fixture(scope="module")
def quit_log(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("quit")
    os.chmod(folder, 0o700)
    session = Session.start(study_from_text(SMALL_STUDY), folder, "P03", "ef", seed=8)
    session.submit("continue", {})
    session.submit("quit", {})
    session.close()
    return session.path


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "400"},
    )


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_header_value_is_one_error_line_naming_it(quit_log, tmp_path, case):
    keys, value, named = BAD[case]
    records = [json.loads(line) for line in quit_log.read_bytes().splitlines()]
    target = records[0]
    for key in keys[:-1]:
        target = target[key]
    target[keys[-1]] = value
    folder = tmp_path / "s"
    folder.mkdir(mode=0o700)
    path = folder / quit_log.name
    path.write_bytes(b"".join(encode_line(r) for r in records))
    study = tmp_path / "small.toml"
    study.write_text(SMALL_STUDY)

    checked = lfdtui("log", "check", str(path))
    assert checked.returncode == 1 and named in checked.stdout, checked.stdout
    for args in (
        ["replay", str(path), "--headless"],
        ["replay", str(path), "--headless", "--verify"],
        ["resume", "P03", "--sessions", str(folder), "--study", str(study), "--teacher", "basic"],
    ):
        result = lfdtui(*args)
        assert "Traceback" not in result.stderr + result.stdout, (args, result.stderr)
        assert result.returncode in (1, 2), args
        text = result.stderr if result.returncode == 2 else result.stdout
        assert named in text, (args, text)
        if result.returncode == 2:
            assert len(result.stderr.strip().splitlines()) == 1
            assert result.stderr.startswith("error: ")
