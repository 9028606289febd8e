"""Participant ids and the session log: durable, exclusive, checkable, resumable."""

from __future__ import annotations

import json
import os
import stat
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lfdtui.errors import LfdError
from lfdtui.store import log_check, log_writer
from lfdtui.store.log import LogError, make_header, session_file_name
from lfdtui.store.log_check import check_log, log_schema
from lfdtui.store.log_reader import find_sessions, latest_session, read_log
from lfdtui.store.log_writer import SessionWriter
from lfdtui.study.config import default_study
from lfdtui.study.ids import check_participant_id
from lfdtui.study.schema import LOG_SCHEMA_VERSION
from lfdtui.world import load_map

START = datetime(2026, 12, 12, 23, 15, 0, tzinfo=UTC)


# --------------------------------------------------------------------------- ids


@pytest.mark.parametrize("pid", ["ok_ID-1", "P01", "a", "_x", "9", "a" * 64])
def test_valid_ids(pid):
    assert check_participant_id(pid) == pid


@pytest.mark.parametrize(
    "pid", ["../x", "", "a/b", "a" * 65, ".hidden", "-rf", "a b", "P01\n", "é", "a\\b", "x.jsonl"]
)
def test_invalid_ids(pid):
    with pytest.raises(LfdError) as info:
        check_participant_id(pid)
    assert "letters, digits" in info.value.hint


# --------------------------------------------------------------------------- helpers


def header(pid: str = "P01", started: datetime = START, **extra) -> dict:
    study = default_study()
    return make_header(
        pid,
        study,
        condition="ef",
        seed=1234,
        map_text=load_map(study.map).text,
        terminal_size=(80, 24),
        started_utc=started,
        **extra,
    )


def new_writer(tmp_path: Path, pid: str = "P01", started: datetime = START) -> SessionWriter:
    return SessionWriter.create(tmp_path / "sessions", header(pid, started))


def lines_of(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").split("\n")


# --------------------------------------------------------------------------- names and header


def test_session_file_name():
    assert session_file_name("P01", "default", START) == "P01_default_20261212T231500Z.jsonl"
    local = datetime(2026, 12, 13, 10, 15, tzinfo=UTC).astimezone()
    assert session_file_name("P01", "s", local) == "P01_s_20261213T101500Z.jsonl"
    with pytest.raises(LfdError):
        session_file_name("../P01", "default", START)


def test_make_header_fills_versions_time_and_hashes():
    import hashlib
    import platform

    import numpy
    import scipy

    import lfdtui

    h = header()
    assert h["versions"] == {
        "lfdtui": lfdtui.__version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
    }
    assert h["started_utc"] == "2026-12-12T23:15:00.000Z"
    assert h["study_sha256"] == default_study().sha256
    assert h["map_sha256"] == hashlib.sha256(h["map_text"].encode()).hexdigest()
    assert h["terminal_size"] == [80, 24] and h["seed"] == 1234 and h["participant"] == "P01"
    # a dict study with explicit hashes (and extra keys) is accepted too
    study = default_study()
    h2 = make_header(
        "P01",
        study.to_dict(),
        "nf",
        1,
        h["map_text"],
        study_sha256=study.sha256,
        map_sha256=h["map_sha256"],
        study_text=study.text,
    )
    assert h2["study_sha256"] == study.sha256 and h2["study_text"] == study.text
    with pytest.raises(ValueError):
        make_header("P01", study, "nf", 1, h["map_text"], map_sha256="0" * 64)


# --------------------------------------------------------------------------- writing


def test_round_trip_header_and_events(tmp_path):
    w = new_writer(tmp_path)
    assert w.path.name == "P01_default_20261212T231500Z.jsonl"
    e1 = w.append("consent", {"answer": True})
    e2 = w.append("key", {"key": "up", "state": [3, 4]})
    e3 = w.append("end", {})
    w.close()
    assert [e["seq"] for e in (e1, e2, e3)] == [1, 2, 3]
    assert list(e1)[:4] == ["type", "seq", "t_utc", "t_mono"]
    assert e1["t_utc"].endswith("Z") and len(e1["t_utc"]) == len("2026-12-12T23:15:00.123Z")
    assert 0 <= e1["t_mono"] <= e2["t_mono"] <= e3["t_mono"]
    log = read_log(w.path)
    assert log.header["type"] == "header" and log.header["schema"] == LOG_SCHEMA_VERSION
    assert log.header["participant"] == "P01"
    assert log.header["study"] == default_study().to_dict()
    assert log.events == [e1, e2, e3]
    assert log.truncated_tail is None
    assert check_log(w.path).problems == []
    assert stat.S_IMODE(os.stat(w.path).st_mode) == 0o600


def test_each_event_is_one_line_and_numpy_values_are_logged(tmp_path):
    import numpy as np

    w = new_writer(tmp_path)
    w.append(
        "learned",
        {"policy": np.array([0, 1, 2]), "performance": np.float64(0.5), "text": "two\nlines"},
    )
    w.close()
    lines = lines_of(w.path)
    assert len(lines) == 3 and lines[-1] == ""
    event = json.loads(lines[1])
    assert event["policy"] == [0, 1, 2] and event["performance"] == 0.5
    assert event["text"] == "two\nlines"


def test_reserved_keys_and_nan_are_refused(tmp_path):
    w = new_writer(tmp_path)
    with pytest.raises(ValueError):
        w.append("x", {"seq": 7})
    with pytest.raises(ValueError):
        w.append("x", {"value": float("nan")})
    assert w.append("x", {})["seq"] == 1  # nothing was consumed by the refused events
    w.close()
    assert len(read_log(w.path).events) == 1


def test_exclusive_create_refuses_an_existing_name(tmp_path):
    w = new_writer(tmp_path)
    w.append("consent", {"answer": True})
    w.close()
    before = w.path.read_bytes()
    with pytest.raises(LfdError) as info:
        new_writer(tmp_path)
    assert "never overwritten" in info.value.message
    assert info.value.where == str(w.path)
    assert w.path.read_bytes() == before


def test_create_makes_the_folder(tmp_path):
    w = SessionWriter.create(tmp_path / "a" / "b", header())
    w.close()
    assert w.path.parent == tmp_path / "a" / "b"


def test_invalid_header_is_refused(tmp_path):
    h = header()
    del h["seed"]
    with pytest.raises(ValueError, match="seed"):
        SessionWriter.create(tmp_path, h)
    assert list(tmp_path.iterdir()) == []


def test_fsync_on_every_write(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(log_writer.os, "fsync", lambda fd: (calls.append(fd), real(fd)))
    w = new_writer(tmp_path)
    after_create = len(calls)
    assert after_create >= 2  # the file and its directory
    w.append("a", {})
    w.append("b", {})
    assert len(calls) == after_create + 2
    w.close()


def test_write_failure_stops_safely_without_a_partial_line(tmp_path, monkeypatch):
    w = new_writer(tmp_path)
    w.append("a", {})
    real_write = os.write

    def half_then_fail(fd, data):
        if fd == w._fd and len(data) > 10:
            real_write(fd, bytes(data[:10]))  # a short write ...
            raise OSError(28, "No space left on device")  # ... then the disk is full
        return real_write(fd, data)

    monkeypatch.setattr(log_writer.os, "write", half_then_fail)
    with pytest.raises(LfdError) as info:
        w.append("b", {"payload": "x" * 100})
    message = str(info.value)
    assert "stopped safely" in message and "event 1 is kept" in message
    assert "No space left on device" in message
    with pytest.raises(LfdError):
        w.append("c", {})
    monkeypatch.setattr(log_writer.os, "write", real_write)
    w.close()
    log = read_log(w.path)
    assert [e["type"] for e in log.events] == ["a"] and log.truncated_tail is None


# --------------------------------------------------------------------------- reading


def write_log(tmp_path: Path, n_events: int, end: bool = True) -> Path:
    w = new_writer(tmp_path)
    for i in range(n_events):
        w.append("step", {"i": i})
    if end:
        w.append("end", {})
    w.close()
    return w.path


def test_half_written_last_line_is_ignored(tmp_path):
    path = write_log(tmp_path, 3, end=False)
    intact = read_log(path)
    with open(path, "ab") as f:
        f.write(b'{"type":"step","seq":4,"t_utc":"2026-12-12T23:15:00.1')
    log = read_log(path)
    assert log.truncated_tail == '{"type":"step","seq":4,"t_utc":"2026-12-12T23:15:00.1'
    assert log.events == intact.events and log.header == intact.header
    check = check_log(path)
    assert any("half-written" in n for n in check.notes)
    assert check.ok  # a crash mid-write does not make the log invalid


def test_garbled_middle_line_names_the_line(tmp_path):
    path = write_log(tmp_path, 3)
    lines = lines_of(path)
    lines[2] = lines[2][:-5] + "#garbage"  # line 3 (the second event)
    path.write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(LogError) as info:
        read_log(path)
    assert info.value.where == f"{path}:3"
    assert "not valid JSON" in info.value.message


def test_garbled_last_line_with_newline_is_an_error(tmp_path):
    path = write_log(tmp_path, 2)
    with open(path, "ab") as f:
        f.write(b"{not json}\n")
    with pytest.raises(LogError) as info:
        read_log(path)
    assert info.value.where == f"{path}:5"


@pytest.mark.parametrize(
    "content, problem",
    [
        (b"", "empty"),
        (b'{"type":"head', "no complete header"),
        (b'{"type":"step","seq":1}\n', "not a header"),
        (b"[1, 2]\n", "not a JSON object"),
        (b'{"type":"header","schema":99}\n', "upgrade"),
    ],
)
def test_bad_or_missing_header(tmp_path, content, problem):
    path = tmp_path / "x.jsonl"
    path.write_bytes(content)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert problem in str(info.value)


def test_check_log_flags_a_seq_gap_and_a_missing_end(tmp_path):
    path = write_log(tmp_path, 4, end=False)
    lines = lines_of(path)
    del lines[3]  # drop the event with seq 3
    path.write_text("\n".join(lines), encoding="utf-8")
    check = check_log(path)
    assert check.problems == ["line 4: seq 4 where 3 was expected (gap)"]
    assert check.notes == ["incomplete (no end event)"]


def test_check_log_flags_schema_violations_and_clock(tmp_path):
    path = write_log(tmp_path, 2)
    lines = lines_of(path)
    e = json.loads(lines[2])
    e["t_mono"] = -1.0
    del e["t_utc"]
    lines[2] = json.dumps(e)
    path.write_text("\n".join(lines), encoding="utf-8")
    check = check_log(path)
    assert not check.ok
    text = "\n".join(check.problems)
    assert "line 3: (line): 't_utc' is a required property" in text
    assert "line 3: t_mono: -1.0 is less than the minimum of 0" in text
    assert "clock went backwards" in text


def test_check_log_runs_extra_checks(tmp_path):
    path = write_log(tmp_path, 1)
    seen = []

    def protocol(log):
        seen.append(log)
        return [f"{len(log.events)} events"]

    check = check_log(path, extra_checks=[protocol])
    assert check.problems == ["2 events"] and seen[0] is check.log


def test_schema_is_draft_2020_12():
    import jsonschema

    schema = log_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    v = jsonschema.Draft202012Validator(schema)
    assert v.is_valid(
        {"type": "key", "seq": 1, "t_utc": "2026-01-01T00:00:00.000Z", "t_mono": 0, "anything": [1]}
    )
    assert not v.is_valid({"type": "key", "seq": 0, "t_utc": "x", "t_mono": 0})
    assert not v.is_valid({"type": "header", "schema": 1})


# --------------------------------------------------------------------------- resume


def test_reopen_continues_seq_and_removes_a_partial_tail(tmp_path):
    path = write_log(tmp_path, 3, end=False)
    last = read_log(path).events[-1]
    with open(path, "ab") as f:
        f.write(b'{"type":"step","seq":4,"t_u')
    log = read_log(path)
    w = SessionWriter.reopen(path, log.last_seq)
    assert w.seq == 3
    event = w.append("resumed", {})
    w.append("end", {})
    w.close()
    assert event["seq"] == 4 and event["t_mono"] >= last["t_mono"]
    log = read_log(path)
    assert log.truncated_tail is None
    assert [e["seq"] for e in log.events] == [1, 2, 3, 4, 5]
    assert check_log(path).problems == []


def test_reopen_header_only_and_wrong_last_seq(tmp_path):
    w = new_writer(tmp_path)
    w.close()
    with pytest.raises(LfdError, match="seq 0, not 2"):
        SessionWriter.reopen(w.path, 2)
    w2 = SessionWriter.reopen(w.path, 0)
    assert w2.append("x", {})["seq"] == 1
    w2.close()


def test_reopen_repairs_a_missing_final_newline(tmp_path):
    path = write_log(tmp_path, 2, end=False)
    path.write_bytes(path.read_bytes()[:-1])  # a complete line that lost only its newline
    log = read_log(path)
    assert log.truncated_tail is None and log.last_seq == 2
    w = SessionWriter.reopen(path, 2)
    w.append("end", {})
    w.close()
    assert [e["seq"] for e in read_log(path).events] == [1, 2, 3]


# --------------------------------------------------------------------------- finding


def test_find_and_latest_session(tmp_path):
    sessions = tmp_path / "sessions"
    later = datetime(2026, 12, 13, 9, 0, tzinfo=UTC)
    paths = []
    for pid, started in (("P01", later), ("P01", START), ("P02", START), ("P01_x", START)):
        w = SessionWriter.create(sessions, header(pid, started))
        w.close()
        paths.append(w.path)
    (sessions / "junk.jsonl").write_text("not json\n")
    (sessions / "P01_fake.jsonl").write_text('{"type":"header","participant":"P02"}\n')
    assert find_sessions(sessions, "P01") == [paths[1], paths[0]]
    assert latest_session(sessions, "P01") == paths[0]
    assert latest_session(sessions, "P02") == paths[2]
    assert latest_session(sessions, "P03") is None
    assert find_sessions(tmp_path / "missing", "P01") == []


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=False)
    | st.text(max_size=70)
    | st.sampled_from(["2026-01-01T00:00:00Z", "a" * 64, "0" * 64, "P01"]),
    lambda children: (
        st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=8), children, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["header", "event"]), st.data())
def test_fast_validator_agrees_with_jsonschema(part, data):
    # The compiled validator decides whether a line is valid; jsonschema only explains the
    # invalid ones. So the two must agree on every line, valid or not.
    record = (
        header()
        if part == "header"
        else {"type": "key", "seq": 3, "t_mono": 1.5, "t_utc": "2026-01-01T00:00:00.000Z"}
    )
    for _ in range(data.draw(st.integers(0, 3))):
        key = data.draw(st.sampled_from(sorted(record) + ["extra"]))
        if data.draw(st.booleans()) and key in record:
            del record[key]
        else:
            record[key] = data.draw(json_values)
    fast = log_check._fast_validator(part).is_valid(record)
    assert fast == log_check._validator(part).is_valid(record)
    assert (log_check.schema_problems(record, part) == []) == fast


def test_the_log_schema_spells_the_name_rule_as_the_study_vocabulary_does():
    """The schema file stays a plain JSON Schema that outside validators read, so
    its name patterns (participant ids, platform parameter values) are checked against
    `lfdtui.study.vocab.NAME_REGEX`, the one home of the rule, rather than generated."""
    from importlib import resources

    from lfdtui.study.vocab import NAME_REGEX

    schema = json.loads(resources.files("lfdtui.study").joinpath("log_schema.json").read_text())
    found: dict[str, str] = {}

    def walk(node, key=None):
        if isinstance(node, dict):
            if "pattern" in node and key is not None:
                found[key] = node["pattern"]
            for name, child in node.items():
                walk(child, key=name if name not in ("additionalProperties",) else key)
        elif isinstance(node, list):
            for child in node:
                walk(child, key)

    walk(schema)
    assert found["participant"] == found["platform_parameters"] == f"^{NAME_REGEX}$"
    assert all(
        pattern != f"^{NAME_REGEX}$"
        for key, pattern in found.items()
        if key not in ("participant", "platform_parameters")
    )


# ----------------------------------------------------------------- as_logged


def _typed(value):
    """A value with every type spelled out (a float by its hex: -0.0 and 0.0 differ)."""
    if isinstance(value, dict):
        return ("dict", [(k, _typed(v)) for k, v in value.items()])
    if isinstance(value, list):
        return ("list", [_typed(v) for v in value])
    return (type(value).__name__, value.hex() if isinstance(value, float) else value)


_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=2**62, max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.sampled_from(["\ud800", "é", "up", ""]),
    st.builds(np.float64, st.floats(allow_nan=False)),
    st.builds(np.int64, st.integers(-5, 5)),
)
_values = st.one_of(
    _scalars,
    st.lists(_scalars, max_size=4),
    st.tuples(_scalars, _scalars),
    st.lists(st.lists(_scalars, max_size=2), max_size=2),
    st.dictionaries(st.text(max_size=3), _scalars, max_size=2),
)


def _round_trip(record):
    try:
        return _typed(json.loads(log_writer.encode_line(record)))
    except Exception as error:  # noqa: BLE001 - the type is what is compared
        return type(error)


def _fast(record):
    try:
        return _typed(log_writer.as_logged(record))
    except Exception as error:  # noqa: BLE001
        return type(error)


@settings(max_examples=400, deadline=None)
@example({"u": float("nan")})
@example({"path": [1.0, float("-inf")]})
@example({"text": "\ud800"})
@example({"seed": 2**64, "digits": 10**5000})
@example({"é": 1})
@example({"u": np.float64(0.5), "moves": np.int64(3)})
@example({"cells": ((1, 2), (3, 4))})
@example({"zero": -0.0, "flag": True, "none": None, "one": 1, "half": 0.5})
@given(
    st.dictionaries(
        st.one_of(st.text(max_size=4), st.sampled_from(["é", "u"])), _values, max_size=6
    )
)
def test_as_logged_is_the_json_round_trip_value_for_value_and_type_for_type(record):
    assert _fast(record) == _round_trip(record)


def test_as_logged_copies_a_move_directly_and_shares_no_list_with_the_engine(monkeypatch):
    cell = [4, 0]
    move = {
        "type": "move",
        "seq": 3,
        "t_mono": 1.25,
        "action": "up",
        "slipped": False,
        "u": 0.8897387912781343,
        "from": cell,
        "to": (3, 0),
        "budget": 13,
    }
    monkeypatch.setattr(log_writer, "encode_line", lambda record: pytest.fail("round trip"))
    logged = log_writer.as_logged(move)
    assert logged == {**move, "to": [3, 0]} and type(logged["to"]) is list
    cell.append(9)
    assert logged["from"] == [4, 0]


def test_as_logged_leaves_a_record_that_is_not_a_dict_to_the_round_trip():
    from types import MappingProxyType

    proxy = MappingProxyType({"a": 1})
    assert _fast(proxy) is TypeError and _round_trip(proxy) is TypeError
    assert log_writer.as_logged([["a", 1]]) == [["a", 1]]


@pytest.mark.parametrize("tail", [b'{"type": "move", "t": NaN}', b'{"type": "move", "type": 1}'])
def test_a_half_written_last_line_the_strict_reader_refuses_is_a_cut_tail(tmp_path, tail):
    """A last line without its newline that plain JSON takes but the log's strict JSON
    refuses (NaN, a repeated key) was taken as a whole line and failed the log; it is a
    half-written tail like any other."""
    import shutil
    from pathlib import Path

    from lfdtui.store.log_reader import read_log

    source = Path(__file__).parent / "data" / "schema2" / "sim-5-000_default_20261218T161532Z.jsonl"
    path = tmp_path / source.name
    shutil.copy(source, path)
    whole = read_log(path)
    with open(path, "ab") as handle:
        handle.write(tail)
    cut = read_log(path)
    assert cut.truncated_tail == tail.decode()
    assert len(cut.events) == len(whole.events)
