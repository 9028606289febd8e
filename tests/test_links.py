"""Participant links: tokens, their hashed store, the `lfdtui links` commands, and the study
file's [completion] and [platform] sections."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from helpers import SMALL_STUDY
from lfdtui.errors import LfdError
from lfdtui.store.links import (
    ALPHABET,
    TOKEN_CHARS,
    LinkStore,
    display_code,
    new_token,
    normalise_code,
    token_hash,
)
from lfdtui.study.config import StudyConfig, default_study, study_from_text
from lfdtui.study.engine import completion_of
from lfdtui.study.schema import LOG_SCHEMA_VERSION


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )


def test_tokens_have_at_least_128_random_bits():
    assert TOKEN_CHARS * math.log2(len(ALPHABET)) >= 128
    tokens = {new_token() for _ in range(2000)}
    assert len(tokens) == 2000  # no repeats
    assert all(len(t) == TOKEN_CHARS and set(t) <= set(ALPHABET) for t in tokens)
    # every character position takes (nearly) every symbol: not a counter or a timestamp
    assert all(len({t[i] for t in tokens}) == len(ALPHABET) for i in range(TOKEN_CHARS))


def test_codes_are_read_as_people_type_them():
    token = new_token()
    code = display_code(token)
    assert code.count("-") == 6 and code.replace("-", "") == token
    assert normalise_code(code.upper()) == token
    assert normalise_code("  " + code.replace("-", " ") + "\n") == token
    looks = token.replace("1", "l").replace("0", "O")
    assert normalise_code(looks) == token  # Crockford's look-alikes
    for bad in ("", "P01", token[:-1], token + "x", "u" * TOKEN_CHARS, "x" * 1000):
        assert normalise_code(bad) is None


def test_store_keeps_only_hashes_mode_0600(tmp_path):
    store = LinkStore(tmp_path / "s")
    made = store.create(3, prefix="P")
    assert [pid for pid, _ in made] == ["P01", "P02", "P03"]
    text = store.path.read_text()
    for pid, token in made:
        assert token not in text and token_hash(token) in text
        assert store.resolve(token).participant == pid
        assert store.resolve(display_code(token).upper()).participant == pid
    assert (store.path.stat().st_mode & 0o777) == 0o600
    assert ((tmp_path / "s").stat().st_mode & 0o777) == 0o700
    more = store.create(2, prefix="P")  # numbering continues
    assert [pid for pid, _ in more] == ["P04", "P05"]
    assert store.resolve(new_token()) is None and store.resolve("P01") is None
    assert store.revoke("P02") == 1 and store.resolve(made[1][1]) is None
    assert store.revoke("P02") == 0
    assert store.resolve(made[0][1]).participant == "P01"  # the others still open


def test_general_links_and_the_experimenter_secret(tmp_path):
    store = LinkStore(tmp_path)
    token = store.create_general("PROLIFIC_PID")
    access = store.resolve(token)
    assert access.kind == "general" and access.param == "PROLIFIC_PID"
    assert not store.has_experimenter_secret()
    secret = store.new_experimenter_secret()
    assert store.is_experimenter_secret(display_code(secret))
    assert not store.is_experimenter_secret(token) and not store.is_experimenter_secret("")
    assert store.resolve(secret) is None  # the secret opens no session
    assert store.revoke_general() == 1 and store.resolve(token) is None
    with pytest.raises(LfdError, match="not a URL parameter name"):
        store.create_general("bad name")


def test_a_corrupt_links_file_is_an_error_and_stays(tmp_path):
    (tmp_path / "links.json").write_text("{not json")
    with pytest.raises(LfdError, match="links file is corrupt") as info:
        LinkStore(tmp_path).create(1)
    assert str(tmp_path / "links.json") in str(info.value)
    assert (tmp_path / "links.json").read_text() == "{not json"


def test_links_commands(tmp_path):
    sessions, out = tmp_path / "s", tmp_path / "links.csv"
    made = lfdtui(
        "links",
        "create",
        "--count",
        "2",
        "--prefix",
        "W",
        "--out",
        str(out),
        "--public-url",
        "https://study.example.org/",
        "--sessions",
        str(sessions),
    )
    assert made.returncode == 0, made.stderr
    rows = list(csv.DictReader(out.open()))
    assert [r["participant"] for r in rows] == ["W01", "W02"]
    assert (out.stat().st_mode & 0o777) == 0o600
    for row in rows:
        token = normalise_code(row["code"])
        assert row["url"] == f"https://study.example.org/p/{token}"
        assert token not in (sessions / "links.json").read_text()
    again = lfdtui("links", "create", "-n", "1", "--out", str(out), "--sessions", str(sessions))
    assert again.returncode == 2 and "is not overwritten" in again.stderr
    assert len(list(csv.DictReader(out.open()))) == 2
    listed = lfdtui("links", "list", "--sessions", str(sessions))
    assert "W01" in listed.stdout and "live" in listed.stdout
    assert all(normalise_code(r["code"]) not in listed.stdout for r in rows)
    assert lfdtui("links", "revoke", "W01", "--sessions", str(sessions)).returncode == 0
    assert "revoked" in lfdtui("links", "list", "--sessions", str(sessions)).stdout
    none = lfdtui("links", "revoke", "W01", "--sessions", str(sessions))
    assert none.returncode == 2 and "no live link" in none.stderr
    study = tmp_path / "study.toml"
    study.write_text('[platform]\nparameters = ["STUDY_ID", "SESSION_ID"]\n')
    general = lfdtui(
        "links",
        "general",
        "--param",
        "PROLIFIC_PID",
        "--study",
        str(study),
        "--public-url",
        "https://study.example.org",
        "--sessions",
        str(sessions),
    )
    assert general.returncode == 0, general.stderr
    url = general.stdout.strip()
    assert url.startswith("https://study.example.org/g/")
    assert url.endswith(
        "?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
    )
    bad = lfdtui(
        "links", "create", "-n", "1", "--public-url", "ftp://x", "--sessions", str(sessions)
    )
    assert bad.returncode == 2 and "--public-url" in bad.stderr


def test_completion_and_platform_sections():
    config = study_from_text(
        '[completion]\ncode = "C0DE42"\nredirect_url = '
        '"https://app.prolific.com/submissions/complete?cc=C0DE42"\n'
        '[platform]\nparameters = ["STUDY_ID"]\n'
    )
    assert completion_of(config) == {
        "code": "C0DE42",
        "redirect_url": "https://app.prolific.com/submissions/complete?cc=C0DE42",
    }
    assert config.platform_parameters == ("STUDY_ID",)
    assert completion_of(default_study()) == {} and default_study().platform_parameters == ()
    old = default_study().to_dict()  # a schema-1 log's study record
    for key in ("completion_code", "completion_url", "platform_parameters"):
        del old[key]
    assert completion_of(StudyConfig.from_dict(old)) == {}
    for text, key in (
        ('[completion]\ncode = "has space"', "completion.code"),
        ('[completion]\nredirect_url = "javascript:alert(1)"', "completion.redirect_url"),
        ('[platform]\nparameters = ["A", "A"]', "platform.parameters"),
        ('[platform]\nparameters = "STUDY_ID"', "platform.parameters"),
    ):
        with pytest.raises(LfdError) as info:
            study_from_text(text)
        assert key in str(info.value)


def test_completion_is_logged_at_the_debrief_and_replays(tmp_path):
    from lfdtui.sim.teachers import run_simulated_session
    from lfdtui.store.log_reader import read_log
    from lfdtui.store.session import replay

    config = study_from_text('[completion]\ncode = "DONE1"\n' + SMALL_STUDY)
    path = run_simulated_session(config, tmp_path, "C1", "ef", seed=3)
    log = read_log(path)
    assert (
        log.header["schema"] == LOG_SCHEMA_VERSION and "entry" not in log.header
    )  # lfdtui run: no entry
    kinds = [e["type"] for e in log.events]
    [completion] = [e for e in log.events if e["type"] == "completion"]
    assert completion["code"] == "DONE1" and "redirect_url" not in completion
    assert kinds.index("survey") < kinds.index("completion") < kinds.index("end")
    assert log.events[-1]["how"] == "completed"
    assert replay(path).differences == []
