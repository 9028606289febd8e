"""`summarise_log` pinned on the schema-1 fixtures: every metric and every row, exactly.

The expected values in data/summaries/schema1.json were written by the single-loop
`summarise_log` before it was split into an event walker and per-family metric functions; the
split must not change one value, one column or the column order."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from lfdtui.analysis.metrics import (
    EventWalker,
    perception_metrics,
    prediction_metrics,
    summarise_log,
)
from lfdtui.store.log_reader import read_log

DATA = Path(__file__).parent / "data"
EXPECTED = json.loads((DATA / "summaries" / "schema1.json").read_text())


def _text(value) -> str:
    """JSON text keeping key order (NaN written as NaN, so equal NaNs compare equal)."""
    return json.dumps(value)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_summary_of_a_schema1_log_is_unchanged(name):
    summary = summarise_log(read_log(DATA / "schema1" / name), name)
    expected = EXPECTED[name]
    for part in ("metrics", "sets", "predictions", "demonstrations"):
        assert _text(getattr(summary, part)) == _text(expected[part]), part
    assert len(summary.events) == expected["events_n"]
    assert hashlib.sha256(_text(summary.events).encode()).hexdigest() == expected["events_sha256"]


def test_known_values_of_the_first_fixture():
    m = summarise_log(
        read_log(DATA / "schema1" / "sim-5-000_default_20261216T173222Z.jsonl")
    ).metrics
    assert (m["condition"], m["status"], m["provenance"]) == ("ef", "complete", "simulated")
    assert (m["sets"], m["n_demonstrations"], m["valid_demonstrations"]) == (2, 10, 10)
    assert (
        m["final_performance"]
        == EXPECTED["sim-5-000_default_20261216T173222Z.jsonl"]["metrics"]["final_performance"]
    )
    assert m["teaching_efficiency"] == pytest.approx(m["final_performance"] / 10)


def test_without_events_the_metrics_are_the_same():
    log = read_log(DATA / "schema1" / "sim-5-001_default_20261216T173226Z.jsonl")
    assert _text(summarise_log(log, with_events=False).metrics) == _text(summarise_log(log).metrics)
    assert summarise_log(log, with_events=False).events == []


def test_a_prediction_window_closed_by_a_quit_reopens_at_the_resume_step():
    base = {"participant": "p", "condition": "nf"}
    events = [
        {
            "type": "step",
            "seq": 1,
            "t_mono": 10.0,
            "name": "action_prediction",
            "phase": "initial",
            "index": 0,
        },
        {"type": "quit", "seq": 2, "t_mono": 12.5},
        {"type": "resumed", "seq": 3, "t_mono": 12.5},
        {
            "type": "step",
            "seq": 4,
            "t_mono": 12.5,
            "name": "action_prediction",
            "phase": "initial",
            "index": 0,
        },
        {
            "type": "predict_action",
            "seq": 5,
            "t_mono": 14.0,
            "phase": "initial",
            "index": 0,
            "cell": [1, 2],
            "action": "up",
            "correct_answer": "up",
            "correct": True,
            "certainty": 6,
        },
    ]
    walk = EventWalker({}, base).walk(events)
    (row,) = walk.predictions
    assert (row["time_s"], row["t_open"], row["t_answer"]) == (4.0, 10.0, 14.0)
    assert (walk.quits, walk.resumes, len(walk.events)) == (1, 1, 5)
    m = prediction_metrics(walk.predictions, {"study": {"action_predictions": 1}})
    assert (m["action_initial_accuracy"], m["action_initial_time_s"], m["action_initial_n"]) == (
        1,
        4.0,
        1,
    )
    assert (
        m["action_final_n"] == 0 and m["action_time_s"] != m["action_time_s"]
    )  # NaN: no final phase


def test_perception_mean_uses_the_reversed_item():
    items = [{"id": "q1", "reverse": False}, {"id": "q4", "reverse": True}]
    m = perception_metrics({"q1": 6, "q4": 2}, items)
    assert (m["q1"], m["q4"], m["q4_reversed"], m["perception_mean"]) == (6, 2, 6, 6.0)
    assert (
        perception_metrics(None, items)["perception_mean"]
        != perception_metrics(None, items)["perception_mean"]
    )
