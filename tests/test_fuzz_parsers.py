"""Hostile and malformed input: property-based fuzzing of every parser, ids and file modes.

Parsers fuzzed (hypothesis): map files (`parse_map`, `load_map`), study files (`load_study` on
random TOML-ish text and on random structured mutations of the default study), demonstration
files (`load_demonstrations`), session logs (`read_log` / `check_log` on truncations, byte
flips, inserted, deleted, swapped and duplicated lines and changed values). For every input:

- it is accepted, or refused with an `LfdError` subclass whose location names the file (and
  the line and column, or the TOML key, or the demonstration) -- never any other exception;
- where a location is a line and column, it points at the fault (checked against the text);
- nothing is written: every file in the sandbox folder (the input itself, and a valid map,
  study, demonstrations file, session log and ledger next to it) has the same SHA-256 after
  the parse, and no file appears or disappears.

Also: participant ids and study names cannot make a log name leave the sessions folder, and
logs are created readable by the study account only (file 0600, folder 0700), whatever the
umask. Hypothesis counts the inputs tried: `pytest --hypothesis-show-statistics` prints them.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lfdtui.errors import DemoError, LfdError, MapError
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store.ledger import Ledger
from lfdtui.store.log import LogError, make_header, parse_utc, session_file_name
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.store.log_writer import SessionWriter
from lfdtui.store.session import Session, replay
from lfdtui.study.config import StudyConfig, default_study_text, load_study
from lfdtui.study.config_check import StudyError
from lfdtui.study.engine import check_protocol
from lfdtui.study.ids import check_participant_id
from lfdtui.world import GridWorld, load_map
from lfdtui.world.demos import load_demonstrations
from lfdtui.world.grid import parse_map

SCALE = float(os.environ.get("LFDTUI_FUZZ_SCALE", "1"))
"""``LFDTUI_FUZZ_SCALE=10`` tries ten times as many inputs, freshly random each run; by default
the inputs are derandomized (the same every run, so CI is reproducible)."""


def fuzz(examples: int) -> settings:
    return settings(
        max_examples=max(1, int(examples * SCALE)),
        deadline=None,
        database=None,
        derandomize=SCALE == 1,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
    )


FUZZ = fuzz(200)
SMALL_STUDY = "[demonstrations]\nper_set = 2\n[protocol]\nmax_sets = 2\nmin_sets = 2\n"


# --------------------------------------------------------------------------- the sandbox


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    """A folder with one valid file of every kind; fuzz inputs are written next to them."""
    root = tmp_path_factory.mktemp("sandbox")
    (root / "map.txt").write_text(load_map("default").text, encoding="utf-8")
    (root / "study.toml").write_text(SMALL_STUDY, encoding="utf-8")
    config = load_study(root / "study.toml")
    sessions = root / "sessions"
    session = Session.start(config, sessions, "P01", "ef", seed=3)
    drive_session(session, BasicTeacher(np.random.default_rng(3)))
    session.close()
    world = GridWorld(load_map("default"), slip=0.2)
    demos = [
        e
        for e in read_log(session.path).events
        if e["type"] == "demo_end" and e["valid"] and not e["practice"]
    ]
    demo_json = {
        "demonstrations": [{"states": d["states"], "actions": d["actions"]} for d in demos]
    }
    (root / "demos.json").write_text(json.dumps(demo_json), encoding="utf-8")
    assert len(load_demonstrations(root / "demos.json", world)) == len(demos) >= 2
    return Sandbox(root=root, log=session.path, world=world, demos=demo_json, config=config)


class Sandbox(dict):
    """The sandbox's parts by name (a short repr keeps hypothesis' reports readable)."""

    def __init__(self, **parts):
        super().__init__(parts)

    def __repr__(self) -> str:
        return f"<sandbox {self['root']}>"


class Untouched:
    """Write one input file, then check that the parse changed nothing in the sandbox."""

    def __init__(self, root: Path, name: str, content: bytes):
        self.root = root
        self.path = root / "input" / name
        self.path.parent.mkdir(exist_ok=True)
        for old in self.path.parent.iterdir():
            old.unlink()
        self.path.write_bytes(content)
        self.before = _digest(root)

    def check(self) -> None:
        assert _digest(self.root) == self.before, "a parser wrote, changed or removed a file"


def refused_clearly(error: BaseException, path: Path | str) -> LfdError:
    """An LfdError (never another exception) whose text names the file."""
    assert isinstance(error, LfdError), f"{type(error).__name__}: {error}"
    assert error.where, f"no location in {error!r}"
    assert str(path) in str(error), f"{error} does not name {path}"
    assert "\n" not in error.message or error.message.count("\n") < 3
    return error


def attempt(fn, *args):
    """(result, None) or (None, the exception)."""
    try:
        return fn(*args), None
    except Exception as exc:  # noqa: BLE001 - the caller insists it is an LfdError
        return None, exc


# --------------------------------------------------------------------------- maps

MAP_CHARS = st.sampled_from(list("#.PN") * 6 + list("\n\n\n\r \tx0é\x00\x0b\x0c\x1c\u2028\u00a0"))
map_texts = st.one_of(
    st.text(MAP_CHARS, max_size=160),
    st.text(max_size=80),
    st.lists(st.text(st.sampled_from("#.PN"), min_size=1, max_size=9), min_size=1, max_size=8).map(
        "\n".join
    ),
)


@st.composite
def mutated_maps(draw):
    lines = load_map("default").text.split("\n")
    text = "\n".join(lines)
    for _ in range(draw(st.integers(1, 4))):
        if not text:
            break
        i = draw(st.integers(0, len(text) - 1))
        op = draw(st.sampled_from(["replace", "delete", "insert", "truncate"]))
        ch = draw(MAP_CHARS)
        text = {
            "replace": text[:i] + ch + text[i + 1 :],
            "delete": text[:i] + text[i + 1 :],
            "insert": text[:i] + ch + text[i:],
            "truncate": text[:i],
        }[op]
    return text


def check_map_error(error: MapError, text: str, source: str) -> None:
    """Line:column locations point at the fault, counting lines as an editor does (\\n)."""
    m = re.fullmatch(re.escape(source) + r":(\d+)(?::(\d+))?", error.where)
    if m is None:
        assert error.where == source, error.where
        return
    lines = [line.rstrip("\r") for line in text.split("\n")]
    row = int(m.group(1))
    assert 1 <= row <= len(lines), (error.where, len(lines))
    line = lines[row - 1]
    if m.group(2) is None:
        return
    col = int(m.group(2))
    unknown = re.match(r"unknown character (.+)$", error.message)
    if unknown:
        assert col <= len(line) and repr(line[col - 1]) == unknown.group(1), (error, line)
    elif "cells but the first row has" in error.message:
        assert len(line) != len(lines[0]) and col == min(len(line), len(lines[0])) + 1, error
    else:  # a goal or free cell that cannot reach / be reached
        assert col <= len(line) and line[col - 1] in "PN.", (error, line)


@FUZZ
@given(text=st.one_of(map_texts, mutated_maps()))
def test_fuzz_parse_map(sandbox, text):
    result, error = attempt(parse_map, text, "fuzz.txt")
    if error is not None:
        refused_clearly(error, "fuzz.txt")
        assert isinstance(error, MapError)
        check_map_error(error, text, "fuzz.txt")
    else:
        assert result.n_states >= 2 and result.goals


@FUZZ
@given(content=st.one_of(st.binary(max_size=200), mutated_maps().map(lambda t: t.encode("utf-8"))))
def test_fuzz_load_map_files(sandbox, content):
    guard = Untouched(sandbox["root"], "fuzz.txt", content)
    result, error = attempt(load_map, str(guard.path))
    guard.check()
    if error is not None:
        refused_clearly(error, guard.path)


HOSTILE_NAMES = [
    "",
    " ",
    "~nosuchuser/map.txt",
    "a\x00b",
    "x" * 300,
    "/" + "y" * 5000,
    "/dev/zero",
    "/dev/null",
    "/proc/self/mem",
    ".",
    "..",
    "/",
    "map.txt/..",
    "\udcff",
    "nul\x00.txt",
    "../" * 50 + "etc/passwd",
    "default.txt",
]


@fuzz(60)
@given(name=st.one_of(st.sampled_from(HOSTILE_NAMES), st.text(max_size=40)))
def test_fuzz_load_map_names(sandbox, name):
    before = _digest(sandbox["root"])
    result, error = attempt(load_map, name)
    assert _digest(sandbox["root"]) == before
    if error is not None:
        assert isinstance(error, MapError), f"{type(error).__name__}: {error}"
        assert error.where.startswith(name), (error.where, name)


# --------------------------------------------------------------------------- studies


def toml_string(text: str) -> str:
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return "".join(out) + '"'


def toml_value(value) -> str:
    """One TOML value on one line (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        pairs = (f"{toml_string(k)} = {toml_value(v)}" for k, v in value.items())
        return "{" + ", ".join(pairs) + "}"
    raise TypeError(type(value))


def toml_document(data: dict) -> str:
    return "".join(f"{toml_string(k)} = {toml_value(v)}\n" for k, v in data.items())


def test_toml_writer_round_trips():
    data = tomllib.loads(default_study_text())
    assert tomllib.loads(toml_document(data)) == data


HOSTILE_STRINGS = [
    "",
    " ",
    "{unknown}",
    "{demos_per_set}",
    "{",
    "}",
    "../../etc/passwd",
    "~nosuchuser/x.txt",
    "/dev/zero",
    "/dev/null",
    "x" * 3000,
    "a\x00b",
    "bc",
    "maxent",
    "ef",
    "nf",
    "auto",
    "full",
    "none",
    "shortest_path",
    "default",
    "corridor",
    "-rf",
    "q1",
    "\u202e",
    "P\nN",
]
scalars = st.one_of(
    st.booleans(),
    st.integers(-3, 12),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 0.5, 0.999, 1.0, 1e308]),
    st.text(max_size=20),
    st.sampled_from(HOSTILE_STRINGS),
    st.datetimes(timezones=st.just(UTC)),
)
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(
            st.sampled_from(["id", "text", "low", "high", "x", "name", "l2"]), inner, max_size=3
        ),
    ),
    max_leaves=6,
)


def leaf_paths(node, prefix=()):
    """Every (path, value) under `node`: table keys and array indices."""
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            out.append((prefix + (key,), value))
            out.extend(leaf_paths(value, prefix + (key,)))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            out.append((prefix + (index,), value))
            out.extend(leaf_paths(value, prefix + (index,)))
    return out


def dotted(path) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def set_path(data, path, value, delete=False):
    node = data
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value


DEFAULT_PATHS = [p for p, _ in leaf_paths(tomllib.loads(default_study_text()))]


@st.composite
def mutated_studies(draw):
    data = tomllib.loads(default_study_text())
    changed = []
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in leaf_paths(data)]
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["set", "set", "set", "delete", "unknown"]))
        if op == "delete":
            set_path(data, path, None, delete=True)
        elif op == "unknown":
            parent = path[:-1]
            node = data
            for part in parent:
                node = node[part]
            if isinstance(node, dict):
                node[draw(st.sampled_from(["colour", "per_sets", "extra_key", "Name"]))] = 1
        else:
            set_path(data, path, draw(toml_values))
        changed.append((op, path))
    keep = draw(st.sets(st.sampled_from(sorted(data)), max_size=len(data)))
    return {k: v for k, v in data.items() if k in keep or not keep}, changed


study_lines = st.one_of(
    st.sampled_from(
        [
            "[study]",
            "[world]",
            "[learner]",
            "[learner.settings]",
            "[demonstrations]",
            "[protocol]",
            "[budget]",
            "[practice]",
            "[texts]",
            "[[texts.survey]]",
            "[[texts.demographics]]",
            "[nonsense]",
            "[study",
            "[[texts]]",
            "",
        ]
    ),
    st.builds(
        lambda k, v: f"{k} = {v}",
        st.sampled_from(
            [
                "name",
                "map",
                "slip",
                "discount",
                "per_set",
                "max_sets",
                "condition",
                "animation",
                "preferred_reach",
                "slack",
                "extra",
                "id",
                "text",
                "low",
                "high",
                "reverse",
                "l2",
                "policy",
                "x y",
                "instructions",
                "consent",
                "a.b",
            ]
        ),
        st.one_of(toml_values.map(toml_value), st.text(max_size=12)),
    ),
    st.text(max_size=30),
    st.integers(1, 3000).map(lambda n: "x = " + "[" * n + "]" * n),
    st.integers(1, 3000).map(lambda n: "x = " + "{a = " * n + "1" + "}" * n),
)


def check_study_error(error: LfdError, path: Path) -> None:
    refused_clearly(error, path)
    assert isinstance(error, (StudyError, MapError)), type(error)
    where = error.where
    if isinstance(error, MapError):  # the map a key names: the hint says which key
        assert f"{path}: world.map" in error.hint or f"{path}: practice.map" in error.hint, error
        return
    m = re.fullmatch(re.escape(str(path)) + r"(?::(\d+):(\d+)|:end|: (\S+))?", where)
    assert m is not None, where
    if m.group(1):
        assert int(m.group(1)) <= path.read_text(encoding="utf-8").count("\n") + 1


@FUZZ
@given(lines=st.lists(study_lines, max_size=12))
def test_fuzz_load_study_text(sandbox, lines):
    guard = Untouched(sandbox["root"], "fuzz.toml", "\n".join(lines).encode("utf-8"))
    result, error = attempt(load_study, guard.path)
    guard.check()
    if error is not None:
        check_study_error(error, guard.path)
    else:
        assert isinstance(result, StudyConfig)


@FUZZ
@given(study=mutated_studies())
def test_fuzz_load_study_mutations(sandbox, study):
    data, changed = study
    guard = Untouched(sandbox["root"], "fuzz.toml", toml_document(data).encode("utf-8"))
    result, error = attempt(load_study, guard.path)
    guard.check()
    if error is None:
        assert isinstance(result, StudyConfig)
        return
    check_study_error(error, guard.path)


def _get(node, path):
    for part in path:
        node = node[part]
    return node


DEFAULT_LEAF_PATHS = [
    p for p in DEFAULT_PATHS if not isinstance(_get(tomllib.loads(default_study_text()), p), dict)
]


@FUZZ
@given(
    path=st.sampled_from(DEFAULT_LEAF_PATHS),
    value=st.one_of(
        st.dictionaries(st.sampled_from(["x", "id", "name"]), scalars, max_size=2),
        st.sampled_from([[], [{}], [[1]]]),
    ),
)
def test_fuzz_a_wrong_kind_of_value_is_refused_at_its_key(sandbox, path, value):
    """One plain value replaced by a table (or an array where a string belongs): refused, and
    the error names exactly that key."""
    data = tomllib.loads(default_study_text())
    original = _get(data, path)
    assume(isinstance(value, dict) or isinstance(original, (str, int, float, bool)))
    set_path(data, path, value)
    guard = Untouched(sandbox["root"], "fuzz.toml", toml_document(data).encode("utf-8"))
    result, error = attempt(load_study, guard.path)
    guard.check()
    assert error is not None, f"{dotted(path)} = {value!r} was accepted"
    check_study_error(error, guard.path)
    assert isinstance(error, StudyError)
    assert error.where == f"{guard.path}: {dotted(path)}", (error.where, dotted(path))


# --------------------------------------------------------------------------- demonstrations

json_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(),
        st.floats(),
        st.text(max_size=8),
        st.sampled_from(["up", "down", "left", "right"]),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(
            st.sampled_from(["demonstrations", "states", "actions", "x"]), inner, max_size=3
        ),
    ),
    max_leaves=12,
)


@st.composite
def mutated_demos(draw, demos):
    data = json.loads(json.dumps(demos))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in leaf_paths(data)]
        path = draw(st.sampled_from(paths))
        if draw(st.booleans()) and isinstance(path[-1], int):
            set_path(data, path, None, delete=True)
        else:
            set_path(
                data,
                path,
                draw(
                    st.one_of(
                        json_values, st.integers(-2, 14), st.lists(st.integers(-1, 13), max_size=3)
                    )
                ),
            )
    return json.dumps(data).encode("utf-8")


def byte_mutations(content: bytes):
    return st.lists(
        st.tuples(st.integers(0, max(len(content) - 1, 0)), st.integers(0, 255)),
        min_size=1,
        max_size=4,
    ).map(lambda flips: _flip(content, flips))


def _flip(content: bytes, flips) -> bytes:
    data = bytearray(content)
    for index, value in flips:
        if index < len(data):
            data[index] = value
    return bytes(data)


@FUZZ
@given(data=st.data())
def test_fuzz_load_demonstrations(sandbox, data):
    valid = json.dumps(sandbox["demos"]).encode("utf-8")
    content = data.draw(
        st.one_of(
            json_values.map(lambda v: json.dumps(v).encode()),
            mutated_demos(sandbox["demos"]),
            byte_mutations(valid),
            st.integers(0, len(valid)).map(lambda n: valid[:n]),
            st.integers(1, 5000).map(lambda n: b"[" * n + b"]" * n),
            st.just(
                b'{"demonstrations": [{"states": [[' + b"9" * 5000 + b', 1]], "actions": []}]}'
            ),
            st.binary(max_size=64),
        )
    )
    guard = Untouched(sandbox["root"], "fuzz.json", content)
    result, error = attempt(load_demonstrations, guard.path, sandbox["world"])
    guard.check()
    if error is not None:
        refused_clearly(error, guard.path)
        assert isinstance(error, DemoError)
        assert re.fullmatch(
            re.escape(str(guard.path)) + r"(:\d+:\d+|: demonstration \d+)?", error.where
        ), error.where
    else:
        assert result and all(sandbox["world"].is_goal[d.terminal] for d in result)


# --------------------------------------------------------------------------- session logs

LOG_MUTATIONS = [
    "truncate",
    "flip",
    "insert_junk",
    "insert_json",
    "duplicate",
    "delete",
    "swap",
    "change_value",
]


@st.composite
def mutated_logs(draw, content: bytes):
    lines = content.split(b"\n")[:-1]
    kinds = []
    for _ in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(LOG_MUTATIONS))
        kinds.append(kind)
        n = len(lines)
        i = draw(st.integers(0, n - 1))
        j = draw(st.integers(0, n - 1))
        if kind == "truncate":
            blob = b"\n".join(lines) + b"\n"
            cut = draw(st.integers(0, len(blob)))
            lines = blob[:cut].split(b"\n")
            if lines and lines[-1] == b"":
                lines.pop()
                return b"\n".join(lines) + (b"\n" if lines else b""), kinds
            return b"\n".join(lines), kinds  # a torn last line
        if kind == "flip":
            lines[i] = _flip(
                lines[i],
                draw(
                    st.lists(
                        st.tuples(st.integers(0, max(len(lines[i]) - 1, 0)), st.integers(0, 255)),
                        min_size=1,
                        max_size=3,
                    )
                ),
            )
        elif kind == "insert_junk":
            lines.insert(i, draw(st.binary(max_size=40)))
        elif kind == "insert_json":
            lines.insert(i, json.dumps(draw(json_values)).encode())
        elif kind == "duplicate":
            lines.insert(i + 1, lines[i])
        elif kind == "delete" and n > 1:
            del lines[i]
        elif kind == "swap":
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "change_value" and i > 0:
            try:
                event = json.loads(lines[i])
            except ValueError:
                continue
            if not isinstance(event, dict) or not event:
                continue
            key = draw(st.sampled_from(sorted(event)))
            event[key] = draw(json_values)
            lines[i] = json.dumps(event).encode()
    return b"\n".join(lines) + b"\n", kinds


def check_log_outcome(path: Path, content: bytes, kinds: list[str]) -> None:
    n_lines = content.count(b"\n") + (0 if content.endswith(b"\n") else 1)
    result, error = attempt(check_log, path, [check_protocol])
    if error is not None:
        refused_clearly(error, path)
        assert isinstance(error, LogError)
        m = re.fullmatch(re.escape(str(path)) + r"(?::(\d+))?", error.where)
        assert m is not None, error.where
        assert m.group(1) is None or 1 <= int(m.group(1)) <= n_lines, (error.where, n_lines)
        return
    for problem in result.problems:
        if re.match(r"line \?: the \w+ check could not run on this log", problem):
            continue
        m = re.match(r"line (\d+)( \(header\))?: ", problem)
        assert m and 1 <= int(m.group(1)) <= n_lines, problem
    if kinds == ["duplicate"]:
        assert result.problems, "a duplicated line went unnoticed"


@FUZZ
@given(data=st.data())
def test_fuzz_session_logs(sandbox, data):
    valid = sandbox["log"].read_bytes()
    content, kinds = data.draw(mutated_logs(valid))
    guard = Untouched(sandbox["root"], "fuzz.jsonl", content)
    _, read_error = attempt(read_log, guard.path)
    if read_error is not None:
        refused_clearly(read_error, guard.path)
        assert isinstance(read_error, LogError)
    check_log_outcome(guard.path, content, kinds)
    guard.check()


@fuzz(60)
@given(data=st.data())
def test_fuzz_replaying_session_logs(sandbox, data):
    """`lfdtui replay` reads logs too: a damaged one gives differences or an LfdError."""
    content, kinds = data.draw(mutated_logs(sandbox["log"].read_bytes()))
    guard = Untouched(sandbox["root"], "fuzz.jsonl", content)
    result, error = attempt(replay, guard.path)
    guard.check()
    if error is not None:
        refused_clearly(error, guard.path)
    else:
        assert all(isinstance(d, str) for d in result.differences)


# --------------------------------------------------------------------------- ids and paths

START = datetime(2026, 12, 12, 23, 15, tzinfo=UTC)
HOSTILE_IDS = [
    "..",
    "../x",
    "a/b",
    "/etc/passwd",
    "a\x00b",
    "\x00",
    "P01\n",
    "é",
    "Ｐ０１",
    "P" * 65,
    "x" * 10_000,
    "-rf",
    ".hidden",
    "a\\b",
    "P01 ",
    "",
    "١٢٣",
    "ǅ",
    "P\u200b01",
    "P01.jsonl",
    "P01/",
    "./P01",
    "P01\x7f",
]


@fuzz(300)
@given(
    pid=st.one_of(
        st.sampled_from(HOSTILE_IDS),
        st.text(max_size=80),
        st.from_regex(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,70}", fullmatch=True),
        st.binary(max_size=8),
        st.integers(),
        st.none(),
    )
)
def test_participant_ids_cannot_escape_the_sessions_folder(pid):
    folder = Path("/srv/study/sessions")
    try:
        checked = check_participant_id(pid)
    except LfdError as error:
        assert "letters, digits" in error.hint
        with pytest.raises(LfdError):
            session_file_name(pid, "default", START)
        return
    assert checked == pid and re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}", pid)
    assert pid.isascii() and not pid.startswith("-")
    name = session_file_name(pid, "default", START)
    assert "/" not in name and "\x00" not in name and len(name.encode()) < 255
    assert (folder / name).parent == folder
    assert os.path.normpath(folder / name) == str(folder / name)


@fuzz(150)
@given(study_name=st.one_of(st.sampled_from(HOSTILE_IDS), st.text(max_size=70)))
def test_study_names_cannot_escape_the_sessions_folder(study_name):
    result, error = attempt(session_file_name, "P01", study_name, START)
    if error is not None:
        assert isinstance(error, LfdError), f"{type(error).__name__}: {error}"
        return
    assert re.fullmatch(r"P01_[A-Za-z0-9_][A-Za-z0-9_-]{0,63}_20261212T231500Z\.jsonl", result)


def test_hostile_ids_are_refused_at_every_entry_and_write_nothing(tmp_path, sandbox):
    config = sandbox["config"]
    folder = tmp_path / "sessions"
    folder.mkdir()
    Ledger(folder).assign("P01", "ef")
    before = _digest(tmp_path)
    header = make_header("P01", config, "ef", 1, load_map(config.map).text)
    for pid in HOSTILE_IDS:
        with pytest.raises(LfdError):
            Session.start(config, folder, pid, "auto", seed=1)
        with pytest.raises(LfdError):
            Session.resume(folder, pid, config)
        with pytest.raises(LfdError):
            Ledger(folder).assign(pid, "auto")
        with pytest.raises((LfdError, ValueError)):
            SessionWriter.create(folder, {**header, "participant": pid})
        with pytest.raises((LfdError, ValueError)):
            SessionWriter.create(folder, {**header, "study_name": pid or "."})
    assert _digest(tmp_path) == before
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(
        ["sessions", "assignments.json", "assignments.json.lock"]
    )


def test_the_sessions_folder_is_used_as_given(tmp_path, sandbox):
    given_path = tmp_path / "a" / ".." / "b"
    session = Session.start(sandbox["config"], given_path, "P01", "ef", seed=1)
    session.close()
    assert session.path.parent == given_path
    assert session.path.resolve().parent == (tmp_path / "b").resolve()
    assert (tmp_path / "b" / "assignments.json").exists()


# --------------------------------------------------------------------------- file modes


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("umask", [0o000, 0o022, 0o077])
def test_logs_are_readable_by_the_study_account_only(tmp_path, sandbox, umask):
    config = sandbox["config"]
    folder = tmp_path / "sessions"
    old = os.umask(umask)
    try:
        session = Session.start(config, folder, "P01", "ef", seed=2)
        teacher = BasicTeacher(np.random.default_rng(2))
        for _ in range(10):
            session.submit(*teacher.act(session.engine))
        session.close()
        resumed, _ = Session.resume(folder, "P01", config)
        drive_session(resumed, BasicTeacher(np.random.default_rng(3)))
        resumed.close()
    finally:
        os.umask(old)
    assert _mode(folder) == 0o700
    for path in folder.iterdir():
        assert _mode(path) == 0o600, (path.name, oct(_mode(path)))
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [session.path.name, "assignments.json", "assignments.json.lock"]
    )


def test_an_existing_open_folder_is_kept_but_its_logs_are_private(tmp_path, sandbox):
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o755)
    session = Session.start(sandbox["config"], folder, "P02", "nf", seed=2)
    session.close()
    assert _mode(folder) == 0o755  # used as given
    assert _mode(session.path) == 0o600 and _mode(folder / "assignments.json") == 0o600


# --------------------------------------------------------------------------- found by fuzzing
# Each of these raised something other than an LfdError (or named the wrong place) before
# the fix noted beside it; they are kept as plain regression tests.

DEEP = 5000
BIG = "9" * 5000


def _study_with(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "text, key",
    [
        ("x = " + "[" * DEEP + "]" * DEEP, None),  # RecursionError (tomllib)
        ("x = " + "{a = " * DEEP + "1" + "}" * DEEP, None),  # RecursionError
        ("[protocol]\nmax_sets = " + BIG, None),  # ValueError: 4300 digits
        ("[world]\nslip = 1" + "0" * 400, "world.slip"),  # OverflowError: float(int)
        ("[protocol]\nmax_sets = 0x" + "f" * 5000, "protocol.max_sets"),  # ValueError: str(int)
        ('[world]\nmap = "~nosuchuser/map.txt"', "world.map"),  # RuntimeError: expanduser
        ('[world]\nmap = "a\\u0000b"', "world.map"),  # ValueError: NUL byte
    ],
    ids=[
        "deep-array",
        "deep-table",
        "5000-digits",
        "huge-float-int",
        "huge-hex-int",
        "unknown-home",
        "nul-byte",
    ],
)
def test_found_by_fuzzing_study_files(tmp_path, text, key):
    path = _study_with(tmp_path, text)
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert info.value.where == (f"{path}: {key}" if key else str(path))


def test_found_by_fuzzing_special_files(tmp_path):
    for fn, args, kind in (
        (load_map, ("/dev/zero",), MapError),
        (load_study, (Path("/dev/zero"),), StudyError),
        (load_map, ("x" * 300,), MapError),
    ):  # OSError: name too long
        with pytest.raises(kind) as info:
            fn(*args)
        assert str(args[0]) in str(info.value)
    path = _study_with(tmp_path, '[world]\nmap = "/dev/zero"\n')
    with pytest.raises(MapError, match="not a regular file") as info:
        load_study(path)
    assert f"{path}: world.map" in info.value.hint


def test_found_by_fuzzing_map_locations():
    # str.splitlines() also breaks lines at \x1c, \x0b, \x0c, \u2028 ...: the error named a
    # line the file does not have
    for text in ("\x1c0", "#.P\x0b\n#.N\n", "..P\u2028..N\n"):
        with pytest.raises(MapError) as info:
            parse_map(text, "m.txt")
        check_map_error(info.value, text, "m.txt")
        assert info.value.where.startswith("m.txt:1:")


@pytest.mark.parametrize(
    "content",
    [
        b"[" * DEEP + b"]" * DEEP,  # RecursionError
        b'{"demonstrations": [' + BIG.encode() + b"]}",
    ],  # ValueError
    ids=["deep", "5000-digits"],
)
def test_found_by_fuzzing_demonstration_files(tmp_path, sandbox, content):
    path = tmp_path / "demos.json"
    path.write_bytes(content)
    with pytest.raises(DemoError) as info:
        load_demonstrations(path, sandbox["world"])
    assert info.value.where == str(path)


def test_found_by_fuzzing_session_logs(tmp_path, sandbox):
    lines = sandbox["log"].read_bytes().split(b"\n")[:-1]
    step = next(i for i, line in enumerate(lines) if b'"type":"step"' in line)
    for bad, where in (
        (b"[" * DEEP + b"]" * DEEP, 3),  # RecursionError
        (b'{"type":"x","seq":' + BIG.encode() + b"}", 3),
    ):  # ValueError
        path = tmp_path / "deep.jsonl"
        path.write_bytes(b"\n".join(lines[:2] + [bad] + lines[2:]) + b"\n")
        with pytest.raises(LogError) as info:
            check_log(path, [check_protocol])
        assert info.value.where == f"{path}:{where}"
    hostile = tmp_path / "folder"
    hostile.mkdir()
    (hostile / "x.jsonl").write_bytes(b"[" * DEEP + b"]" * DEEP + b"\n")
    assert find_sessions(hostile, "P01") == []  # RecursionError in _read_header
    # a step record whose name is not a known step: check_protocol raised TypeError/KeyError
    for name in ([1], {"a": 1}, 3, "nonsense"):
        event = json.loads(lines[step])
        event["name"] = name
        path = tmp_path / "step.jsonl"
        path.write_bytes(
            b"\n".join(lines[:step] + [json.dumps(event).encode()] + lines[step + 1 :]) + b"\n"
        )
        check = check_log(path, [check_protocol])
        assert check.problems and all(p.startswith("line ") for p in check.problems)
    # a seq that is not a number: replay raised TypeError / KeyError
    event = json.loads(lines[step + 1])
    event["seq"] = "7"
    path = tmp_path / "seq.jsonl"
    path.write_bytes(
        b"\n".join(lines[: step + 1] + [json.dumps(event).encode()] + lines[step + 2 :]) + b"\n"
    )
    assert not check_log(path).ok
    assert isinstance(replay(path).differences, list)
    del event["seq"]
    path.write_bytes(b"\n".join(lines[:1] + [json.dumps(event).encode()] + lines[2:]) + b"\n")
    assert not check_log(path).ok
    assert isinstance(replay(path).differences, list)
    alone = tmp_path / "alone"
    alone.mkdir()
    header = json.loads(lines[0])  # resume only takes a log named as its header says
    named = alone / session_file_name(
        header["participant"], header["study_name"], parse_utc(header["started_utc"])
    )
    named.write_bytes(path.read_bytes())
    with pytest.raises(LfdError, match="the session log is damaged") as info:
        Session.resume(alone, "P01")  # a damaged log is never appended to
    assert "line 2: (line): 'seq' is a required property" in str(info.value)
    assert named.read_bytes() == path.read_bytes()


def test_found_by_fuzzing_the_ledger(tmp_path):
    (tmp_path / "assignments.json").write_bytes(b"[" * DEEP + b"]" * DEEP)  # RecursionError
    with pytest.raises(LfdError, match="ledger is corrupt") as info:
        Ledger(tmp_path).counts()
    assert str(tmp_path / "assignments.json") in str(info.value)
