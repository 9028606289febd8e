"""Hand-edited links.json and assignments.json: every record is checked when the file is read
(one `error:` line naming the file and the record at fault, never a traceback), and what
`lfdtui links list` prints from it shows hostile text as visible escapes."""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

from helpers import SMALL_STUDY
from lfdtui.cli.join_cmd import UNAVAILABLE
from lfdtui.cli.main import app
from lfdtui.errors import LfdError
from lfdtui.safetext import plain
from lfdtui.store.ledger import Ledger
from lfdtui.store.links import LinkStore, display_code

runner = CliRunner()
HOSTILE = "\x1b]0;pwned\x07[/][link=https://evil.example]x[/link]"
CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")


def assert_one_line_error(result, *fragments: str) -> str:
    """Exit status 2, exactly one `error:` line on stderr naming every fragment, no traceback."""
    assert result.exit_code == 2, (result.output, result.exception)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    assert not CONTROL.search(lines[0]), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


# --------------------------------------------------------------------------- links.json


def links_file(folder, **changes) -> dict:
    """A real links file of one personal and one general link, then `changes`: "links.0.key"
    (or "general.0.key", or a top-level key) set to a value, or removed when it is None."""
    store = LinkStore(folder)
    store.create(1, prefix="P")
    store.create_general("PROLIFIC_PID")
    data = json.loads(store.path.read_text())
    for dotted, value in changes.items():
        *parents, key = dotted.split(".")
        target = data
        for part in parents:
            target = target[int(part)] if part.isdigit() else target[part]
        if value is None:
            del target[key]
        else:
            target[key] = value
    store.path.write_text(json.dumps(data))
    return data


BAD_LINKS = [
    ({"links.0.participant": None}, "links[0]", "'participant'"),
    ({"links.0.participant": "P[/]"}, "links[0]", "'participant'"),
    ({"links.0.participant": HOSTILE}, "links[0]", "'participant'"),
    ({"links.0.participant": 7}, "links[0]", "'participant'"),
    ({"links.0.sha256": 5}, "links[0]", "'sha256'"),
    ({"links.0.sha256": "\u00e9" * 64}, "links[0]", "'sha256'"),
    ({"links.0.created_utc": None}, "links[0]", "'created_utc'"),
    ({"links.0.revoked_utc": 5}, "links[0]", "'revoked_utc'"),
    ({"general.0.param": "bad name"}, "general[0]", "'param'"),
    ({"general.0.sha256": None}, "general[0]", "'sha256'"),
    ({"experimenter_sha256": 5}, "experimenter_sha256", "experimenter_sha256"),
]


@pytest.mark.parametrize("changes, record, key", BAD_LINKS)
def test_links_list_names_the_bad_record_of_a_hand_edited_links_file(
    tmp_path, changes, record, key
):
    links_file(tmp_path, **changes)
    before = (tmp_path / "links.json").read_bytes()
    result = runner.invoke(app, ["links", "list", "--sessions", str(tmp_path)])
    assert_one_line_error(
        result, str(tmp_path / "links.json"), "links file is corrupt", record, key
    )
    assert (tmp_path / "links.json").read_bytes() == before  # never reset


def test_the_store_refuses_a_bad_record_before_using_it(tmp_path):
    links_file(tmp_path, **{"links.0.sha256": 5})
    with pytest.raises(LfdError, match=r"links\[0\]: 'sha256'") as info:
        LinkStore(tmp_path).resolve("0123456789abcdefghjkmnpqrs")
    assert info.value.where == str(tmp_path / "links.json")


def test_links_list_shows_hostile_text_as_escapes(tmp_path):
    links_file(
        tmp_path,
        **{
            "links.0.created_utc": "\x1b]0;pwned\x07[/]",
            "general.0.revoked_utc": "[/]\x1b]0;pwned\x07",
        },
    )
    result = runner.invoke(
        app, ["links", "list", "--sessions", str(tmp_path)], env={"COLUMNS": "200"}
    )  # no cell wraps
    assert result.exit_code == 0, (result.output, result.exception)
    assert not CONTROL.search(result.stdout.replace("\n", "")), result.stdout
    rows = [line for line in result.stdout.splitlines() if "P01" in line or "PROLIFIC" in line]
    assert plain("\x1b]0;pwned\x07[/]") in rows[0], rows
    assert "revoked " + plain("[/]\x1b]0;pwned\x07") in rows[1], rows


def join_on_a_terminal(sessions, typed: str) -> tuple[int, str]:
    """`lfdtui join --sessions SESSIONS` on a pseudo-terminal, `typed` entered at each of its
    three prompts: its exit status and everything it printed."""
    master, slave = os.openpty()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LFDTUI", "TEXTUAL"))}
    process = subprocess.Popen(
        [sys.executable, "-m", "lfdtui", "join", "--pilot", "--sessions", str(sessions)],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        env={**env, "TERM": "dumb"},
        close_fds=True,
    )
    os.close(slave)
    os.write(master, ((typed + "\n") * 3).encode())
    output, deadline = b"", time.monotonic() + 60
    while time.monotonic() < deadline:
        if not select.select([master], [], [], 1.0)[0]:
            continue
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the process has ended
            break
        if not chunk:
            break
        output += chunk
    os.close(master)
    return process.wait(timeout=10), output.decode("utf-8", "replace")


def test_join_with_a_corrupt_links_file_says_unavailable_without_a_traceback(tmp_path):
    links_file(tmp_path, **{"links.0.sha256": 5})
    status, output = join_on_a_terminal(tmp_path, display_code("0123456789abcdefghjkmnpqrs"))
    assert "Traceback" not in output and "Error" not in output, output
    assert status == 1
    assert " ".join(UNAVAILABLE.split()) in " ".join(output.split())
    assert str(tmp_path) not in output  # names no path to a participant


# --------------------------------------------------------------------------- assignments.json


def ledger_file(folder, **changes) -> None:
    """A ledger of two real records, then `changes` to its first record (None removes)."""
    ledger = Ledger(folder)
    ledger.assign("P01", "auto")
    ledger.assign("P02", "auto")
    data = json.loads(ledger.path.read_text())
    for key, value in changes.items():
        if value is None:
            del data["records"][0][key]
        else:
            data["records"][0][key] = value
    ledger.path.write_text(json.dumps(data))


BAD_RECORDS = [
    ("completed_utc", None),
    ("completed_utc", 5),
    ("assigned_utc", None),
    ("condition", "xx"),
    ("participant", "../P01"),
    ("participant", HOSTILE),
    ("log", "../x.jsonl"),
    ("lines", "3"),
    ("lines", -1),
    ("last_hash", 5),
]


@pytest.mark.parametrize("key, value", BAD_RECORDS)
def test_the_ledger_names_the_bad_key_of_a_hand_edited_record(tmp_path, key, value):
    ledger_file(tmp_path, **{key: value})
    before = (tmp_path / "assignments.json").read_bytes()
    ledger = Ledger(tmp_path)
    for call in (
        ledger.records,
        ledger.counts,
        lambda: ledger.mark_completed("P02"),
        lambda: ledger.withdraw("P02"),
        lambda: ledger.assign("P03", "auto"),
    ):
        with pytest.raises(LfdError) as info:
            call()
        assert info.value.where == str(tmp_path / "assignments.json")
        assert f"record 0: {key!r}" in info.value.message, info.value.message
    assert (tmp_path / "assignments.json").read_bytes() == before  # never reset


def test_a_record_names_its_participant(tmp_path):
    ledger_file(tmp_path, completed_utc=None)
    with pytest.raises(
        LfdError,
        match=r"record 0: 'completed_utc' is missing \(participant "
        r"'P01'\)",
    ):
        Ledger(tmp_path).records()


def test_resume_with_a_record_without_completed_utc_is_one_error_line(tmp_path):
    from lfdtui.store.session import Session
    from lfdtui.study.config import load_study

    study = tmp_path / "study.toml"
    study.write_text(SMALL_STUDY)
    sessions = tmp_path / "s"
    Session.start(load_study(study), sessions, "P01", "ef").close()
    ledger = json.loads((sessions / "assignments.json").read_text())
    del ledger["records"][0]["completed_utc"]
    (sessions / "assignments.json").write_text(json.dumps(ledger))
    result = runner.invoke(
        app,
        ["resume", "P01", "--sessions", str(sessions), "--study", str(study), "--teacher", "basic"],
    )
    assert_one_line_error(
        result, str(sessions / "assignments.json"), "record 0", "'completed_utc' is missing", "P01"
    )


def test_links_create_refuses_a_prefix_too_long_for_the_ids_it_would_make(tmp_path):
    """``P`` x 63 passed the check of ``prefix + "1"`` but made ``P...P01`` (65 characters),
    which the links file's own check then refused, taking every link of the folder with it."""
    store = LinkStore(tmp_path)
    store.create(1, "P")
    before = store.path.read_bytes()
    with pytest.raises(LfdError, match="65"):
        store.create(1, "P" * 63)
    assert store.path.read_bytes() == before
    assert [pid for pid, _ in store.create(1, "P" * 62)] == ["P" * 62 + "01"]
    assert len(LinkStore(tmp_path)._load()["links"]) == 2
