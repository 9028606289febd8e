"""The protocol's words and the log's schema versions each have one home: no step, event,
end-reason, phase or condition literal in a comparison, a dispatch or an event sent outside
`lfdtui.study.vocab`; the schema number read only in `lfdtui.study.schema`; the shipped JSON
Schema equal to the one generated from the types."""

from __future__ import annotations

import ast
import json
from importlib import resources
from pathlib import Path

import pytest

from lfdtui.explain import OUTCOMES
from lfdtui.explain.registry import DEFAULT_EXPLAINER
from lfdtui.study import schema as schema_module
from lfdtui.study.vocab import (
    AfterTaskChoice,
    Condition,
    DemoEndReason,
    EventType,
    GoalAnswer,
    PredictionPhase,
    SessionEnd,
    StepName,
    condition_label,
)

PACKAGE = Path(__file__).resolve().parent.parent / "lfdtui"
WORDS = {
    str(word)
    for vocabulary in (
        StepName,
        EventType,
        DemoEndReason,
        SessionEnd,
        PredictionPhase,
        Condition,
        AfterTaskChoice,
    )
    for word in vocabulary
}
SENDERS = ("handle", "handle_input", "submit", "send", "may_learn")
ALLOWED = {
    # the same spelling, another vocabulary: a prediction's kind, a rollout's end, keys of a
    # benchmark row or of the study's dataclass fields, the End key, a log's state
    "study/engine.py": {"goal"},
    "tui/screens/trajectories.py": {"goal"},
    "cli/bench.py": {"performance", "note"},
    "study/config.py": {"budget", "practice"},
    "tui/screens/steps.py": {"end"},
    "store/session.py": {"ended"},
    # the simulated teachers' choices, rewritten on their own
    "sim/models.py": {"predict_action", "predict_goal", "survey", "goal"},
}


def _strings(node):
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node
    elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        for element in node.elts:
            yield from _strings(element)


def protocol_literals(source: str) -> list[tuple[int, str]]:
    """(line, word) of each vocabulary word spelled as a string where the protocol is decided:
    a comparison's operands, a match case, the event type handed to an engine or a session,
    the event type a teacher returns first in its tuple."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
        elif isinstance(node, ast.MatchValue):
            operands = [node.value]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in SENDERS
            and node.args
        ):
            operands = [node.args[0]]
        elif isinstance(node, ast.Return) and isinstance(node.value, ast.Tuple) and node.value.elts:
            operands = [node.value.elts[0]]
        else:
            continue
        found += [(s.lineno, s.value) for o in operands for s in _strings(o) if s.value in WORDS]
    return sorted(set(found))


def test_the_scan_finds_each_kind_of_protocol_literal():
    source = (
        'if e["type"] == "demo_end": pass\n'
        'match how:\n    case "quit": pass\n'
        'session.submit("continue", {})\n'
        'def act():\n    return "move", {}\n'
        'x = {"set": 1}["set"]\n'
    )
    assert protocol_literals(source) == [(1, "demo_end"), (3, "quit"), (4, "continue"), (6, "move")]


def test_no_protocol_literal_outside_the_vocabulary():
    offending = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative == "study/vocab.py":
            continue
        for line, word in protocol_literals(path.read_text(encoding="utf-8")):
            if word not in ALLOWED.get(relative, set()):
                offending.append(f"lfdtui/{relative}:{line}: {word!r}")
    assert offending == []


def schema_reads(source: str) -> list[int]:
    """Lines that read a record's ``schema``: ``x["schema"]`` loaded, ``x.get("schema", ...)``."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Subscript)
            and isinstance(node.ctx, ast.Load)
            and isinstance(node.slice, ast.Constant)
            and node.slice.value == "schema"
        ):
            lines.append(node.lineno)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and node.args[0].value == "schema"
        ):
            lines.append(node.lineno)
    return lines


def test_the_schema_number_is_read_in_exactly_one_module():
    assert schema_reads('a = h["schema"]\nb = h.get("schema", 1)\nh["schema"] = 3\n') == [1, 2]
    readers = {
        path.relative_to(PACKAGE).as_posix()
        for path in PACKAGE.rglob("*.py")
        if schema_reads(path.read_text(encoding="utf-8"))
    }
    assert readers == {"study/schema.py"}


def test_the_engine_does_not_import_the_log_module():
    tree = ast.parse((PACKAGE / "study" / "engine.py").read_text(encoding="utf-8"))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert "lfdtui.study.schema" in imported and "lfdtui.store.log" not in imported


def shipped_schema_text() -> str:
    return (
        resources.files("lfdtui.study")
        .joinpath(schema_module.LOG_JSON_SCHEMA)
        .read_text(encoding="utf-8")
    )


def test_the_shipped_json_schema_is_the_generated_one():
    text = shipped_schema_text()
    generated = schema_module.generated_json_schema(json.loads(text))
    assert schema_module.render_json_schema(generated) == text
    header = generated["$defs"]["header"]["properties"]
    assert header["schema"]["enum"] == [1, 2, 3, 4] == list(schema_module.SCHEMA_VERSIONS)


def test_a_stale_version_list_is_regenerated(tmp_path):
    stale = json.loads(shipped_schema_text())
    stale["$defs"]["header"]["properties"]["schema"]["enum"] = [1, 2]
    path = tmp_path / "log_schema.json"
    path.write_text(schema_module.render_json_schema(stale), encoding="utf-8")
    assert schema_module.regenerate_json_schema(path) is True
    assert path.read_text(encoding="utf-8") == shipped_schema_text()
    assert schema_module.regenerate_json_schema(path) is False


@pytest.mark.parametrize(
    "schema, learner, expected",
    [
        (1, "maxent", {"precondition": False, "kernel": "numpy"}),
        (2, "maxent", {"precondition": False, "kernel": "numpy"}),
        (3, "maxent", {}),
        (2, "bc", {}),
    ],
)
def test_old_logs_fit_with_the_learner_settings_of_their_schema(schema, learner, expected):
    assert schema_module.learner_defaults(learner, schema) == expected


def test_upgrading_a_schema_1_header_gives_its_study_the_schema_1_protocol():
    header = {"type": "header", "schema": 1, "study": {"name": "old", "min_sets": 2}}
    upgraded = schema_module.upgrade(header, 1)
    assert upgraded["study"] == {
        "min_sets": 2,
        "allow_continue_after_max": False,
        "performance": "t_u",
        "prediction_cells": "independent",
        "name": "old",
    }
    assert header["study"] == {"name": "old", "min_sets": 2}  # the record read is kept
    current = {"type": "header", "schema": 4, "study": {"name": "new"}}
    assert schema_module.upgrade(current, 4) is current


def test_words_log_and_read_as_their_values():
    assert (
        json.dumps([StepName.PRACTICE, EventType.DEMO_END, Condition.NF])
        == '["practice", "demo_end", "nf"]'
    )
    assert f"{StepName.CONSENT!r} {PredictionPhase.INITIAL}" == "'consent' initial"
    assert {EventType.MOVE: 1}["move"] == 1


def test_condition_labels_and_goal_words_are_derived_in_one_place():
    assert [c.label for c in Condition] == ["EF", "NF"]
    assert [condition_label(c) for c in ("ef", "nf", "all")] == ["EF", "NF", "all"]
    assert tuple(GoalAnswer) == OUTCOMES
    assert [g.text for g in GoalAnswer] == ["preferred", "non-preferred", "none"]


def test_the_header_record_keeps_the_logged_order_and_reads_back():
    from lfdtui.study.header import LogHeader

    header = LogHeader(
        "P01",
        "s",
        {"name": "s"},
        "a" * 64,
        "#",
        "b" * 64,
        7,
        "ef",
        None,
        "2026-12-24T00:00:00Z",
        {"lfdtui": "0"},
        extra={"practice_map_text": "P", "learner_warm_start": True},
    )
    assert list(header.fields()) == [
        "participant",
        "study_name",
        "study",
        "study_sha256",
        "map_text",
        "map_sha256",
        "seed",
        "condition",
        "terminal_size",
        "started_utc",
        "versions",
        "practice_map_text",
        "learner_warm_start",
    ]
    line = schema_module.current_header(header.fields()) | {"chain": {"alg": "sha256"}}
    assert list(line)[:2] == ["type", "schema"]
    read = LogHeader.of(line)
    assert read == header and read.practice_map_text == "P" and read.learner_warm_start
    assert read.explainer == DEFAULT_EXPLAINER
    with pytest.raises(ValueError, match="'seed' clashes"):
        LogHeader("P01", "s", {}, "", "#", "", 7, "ef", None, "", {}, extra={"seed": 1}).fields()
