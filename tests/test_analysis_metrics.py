"""Per-participant metrics on small hand-built session logs, with values worked out by hand.

The logs are written line by line here (a minimal, schema-valid header and protocol-valid
events with chosen ``t_mono`` values), so every expected number below can be checked with
pencil and paper.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import pytest

from lfdtui.analysis.metrics import (
    COMPLETE,
    DECLINED,
    DUPLICATE,
    INCOMPLETE,
    INVALID,
    load_session,
    load_sessions,
    participant_metrics,
    select_sessions,
)
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.study.engine import check_protocol

MAP = "P...\n....\n...N\n"
OUTCOME = [
    [None, "preferred", "preferred", "preferred"],
    ["preferred", "preferred", "preferred", "non_preferred"],
    ["preferred", "none", "non_preferred", None],
]
"""The robot's rollout outcome per cell of MAP: 7 of 10 starts end where the rule targets."""
SURVEY = [
    {
        "id": "q1",
        "text": "Satisfied?",
        "low": "no",
        "high": "yes",
        "reverse": False,
        "label": "Robot Satisfaction",
    },
    {
        "id": "q2",
        "text": "Understand?",
        "low": "no",
        "high": "yes",
        "reverse": False,
        "label": "Understanding Perception",
    },
    {
        "id": "q3",
        "text": "Teaching?",
        "low": "poor",
        "high": "excellent",
        "reverse": False,
        "label": "Teaching Perception",
    },
    {
        "id": "q4",
        "text": "Demanding?",
        "low": "low",
        "high": "high",
        "reverse": True,
        "label": "Mental Demand",
    },
]


class LogBuilder:
    """Writes a session log by hand: `rec` appends one event at the running clock `t`."""

    def __init__(
        self,
        participant: str,
        condition: str,
        max_sets: int = 10,
        started: str = "2026-01-05T10:00:00.000Z",
    ):
        study = {
            "name": "hand",
            "demos_per_set": 5,
            "action_predictions": 5,
            "goal_predictions": 5,
            "performance_threshold": 0.95,
            "max_sets": max_sets,
            "slip": 0.2,
            "budget": {"preferred_reach": 7, "slack": 1.5, "extra": 2},
            "texts": {
                "survey": SURVEY,
                "demographics": [
                    {
                        "id": "robotics_experience",
                        "text": "Robotics?",
                        "low": "none",
                        "high": "expert",
                        "reverse": False,
                    }
                ],
            },
        }
        self.header = {
            "type": "header",
            "schema": 1,
            "participant": participant,
            "study_name": "hand",
            "study": study,
            "study_sha256": hashlib.sha256(b"hand").hexdigest(),
            "map_text": MAP,
            "map_sha256": hashlib.sha256(MAP.encode()).hexdigest(),
            "seed": 7,
            "condition": condition,
            "terminal_size": [80, 24],
            "started_utc": started,
            "versions": {"lfdtui": "0.1.0", "python": "3.11", "numpy": "2.0"},
        }
        self.events: list[dict] = []
        self.t = 0.0
        self.condition = condition
        self.sets = 0
        self.valid = 0

    def rec(self, kind: str, dt: float = 1.0, **data) -> dict:
        self.t += dt
        event = {
            "type": kind,
            "seq": len(self.events) + 1,
            "t_utc": "2026-01-05T10:00:00.000Z",
            "t_mono": round(self.t, 6),
            **data,
        }
        self.events.append(event)
        return event

    def step(self, name: str, dt: float = 1.0, **info) -> dict:
        return self.rec("step", dt, name=name, **info)

    # -- pieces of a session
    def preamble(self, consent: bool = True) -> None:
        self.step("statement")
        self.rec("continue", step="statement")
        self.step("consent")
        self.rec("consent", agree=consent)
        if not consent:
            self.rec("end", how="declined", sets=0, valid_demonstrations=0)
            return
        self.step("demographics")
        self.rec("demographics", answers={"robotics_experience": 4})
        self.step("practice", practice=True, attempt=1)
        self.rec("choose_start", cell=[0, 1], budget=4, target="preferred")
        self.rec("move", action="left", actual="left", slipped=False)
        self.rec(
            "demo_end",
            practice=True,
            valid=True,
            reason="goal",
            attempt=1,
            states=[[0, 1], [0, 0]],
            actions=["left"],
            target="preferred",
            budget=4,
            goal="preferred",
        )
        self.step("practice_feedback")
        self.rec("continue", step="practice_feedback")

    def demo(self, valid: bool = True, slips: int = 0, moves: int = 2) -> None:
        self.step(
            "demonstration", practice=False, attempt=1, set=self.sets + 1, demo=self.valid % 5 + 1
        )
        self.rec("choose_start", cell=[1, 1], budget=6, target="preferred")
        for i in range(moves):
            self.rec("move", action="up", actual="left" if i < slips else "up", slipped=i < slips)
        states = [[1, 1]] + [[0, 0]] * moves
        self.rec(
            "demo_end",
            practice=False,
            valid=valid,
            reason="goal" if valid else "budget",
            attempt=1,
            states=states,
            actions=["up"] * moves,
            target="preferred",
            budget=6,
            goal="preferred" if valid else None,
            set=self.sets + 1,
        )
        self.valid += valid

    def demo_set(self, performance: float, invalid: int = 0, last: bool = False) -> None:
        for _ in range(invalid):
            self.demo(valid=False, moves=6)
        for _ in range(5):
            self.demo(slips=1)
        self.sets += 1
        reached = performance > 0.95
        self.rec(
            "learned",
            set=self.sets,
            demonstrations=self.valid,
            performance=performance,
            goal_reach_rate=min(1.0, performance + 0.1),
            learner="maxent",
            iterations=10,
            threshold_reached=reached,
            task_ended=last,
            outcome=OUTCOME,
        )
        self.step("performance", set=self.sets)
        self.rec("continue", step="performance")
        if self.condition == "ef":
            self.step("explanation", set=self.sets)
            self.rec("continue", step="explanation")

    def predictions(
        self, kind: str, phase: str, answers: list[tuple[bool, int, float]], first: int = 1
    ) -> None:
        """answers: (correct, certainty, seconds the window was open) per prediction."""
        for index, (correct, certainty, seconds) in enumerate(answers, start=first):
            self.step(f"{kind}_prediction", phase=phase, index=index, cell=[1, index % 4])
            self.answer(kind, phase, index, correct, certainty, seconds)

    def answer(
        self, kind: str, phase: str, index: int, correct: bool, certainty: int, seconds: float
    ) -> None:
        answer = "up" if kind == "action" else "preferred"
        self.rec(
            f"predict_{kind}",
            dt=seconds,
            phase=phase,
            index=index,
            cell=[1, index % 4],
            **{kind: answer},
            certainty=certainty,
            correct_answer=answer if correct else ("down" if kind == "action" else "none"),
            correct=correct,
        )

    def ending(self, survey: dict) -> None:
        if self.condition == "nf":
            self.step("explanation", set=self.sets)
            self.rec("continue", step="explanation")
        self.step("survey")
        self.rec("survey", answers=survey, feedback="it was fun, really")
        self.step("debrief")
        self.rec("continue", step="debrief")
        self.rec("end", how="completed", sets=self.sets, valid_demonstrations=self.valid)

    def write(self, folder: Path, name: str | None = None) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / (name or f"{self.header['participant']}_hand_20260105T100000Z.jsonl")
        lines = [json.dumps(self.header)] + [json.dumps(e) for e in self.events]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return path


# Participant A (EF): 3 sets (60%, 100%, then a voluntary set at 100%), one invalid demonstration.
A_INITIAL_ACTION = [
    (True, 7, 2.0),
    (False, 5, 3.5),
    (True, 6, 1.25),
    (True, 4, 4.0),
    (False, 3, 0.25),
]
A_INITIAL_GOAL = [
    (False, 1, 2.0),
    (False, 2, 2.0),
    (True, 3, 2.0),
    (False, 4, 2.0),
    (False, 5, 2.0),
]
A_FINAL_ACTION = [(True, 7, 1.0)] * 5
A_FINAL_GOAL = [(True, 6, 0.5)] * 4 + [(False, 1, 0.5)]


def build_a(participant: str = "A01", started: str = "2026-01-05T10:00:00.000Z") -> LogBuilder:
    b = LogBuilder(participant, "ef", started=started)
    b.preamble()
    b.demo_set(0.6, invalid=1)
    b.predictions("action", "initial", A_INITIAL_ACTION)
    b.predictions("goal", "initial", A_INITIAL_GOAL)
    b.demo_set(1.0, last=True)
    b.step("after_task", set=2)
    b.rec("after_task", choice="continue", set=2)
    b.demo_set(1.0, last=True)
    b.step("after_task", set=3)
    b.rec("after_task", choice="finish", set=3)
    b.predictions("action", "final", A_FINAL_ACTION)
    b.predictions("goal", "final", A_FINAL_GOAL)
    b.ending({"q1": 6, "q2": 5, "q3": 4, "q4": 2})
    return b


def build_b(participant: str = "B01", quit_in_final: bool = True) -> LogBuilder:
    """Participant B (NF): max_sets 5 reached at 20, 40, 50, 80, 90% (never above 95%); quits with
    the second final action prediction open and resumes."""
    b = LogBuilder(participant, "nf", max_sets=5)
    b.preamble()
    b.demo_set(0.2)
    b.predictions("action", "initial", [(False, 2, 10.0)] * 5)
    b.predictions("goal", "initial", [(True, 4, 3.0)] * 2 + [(False, 4, 3.0)] * 3)
    for perf in (0.4, 0.5, 0.8):
        b.demo_set(perf)
    b.demo_set(0.9, last=True)
    b.predictions("action", "final", [(True, 5, 2.0)])
    if quit_in_final:
        b.step("action_prediction", phase="final", index=2, cell=[1, 2])  # opened
        b.rec("quit", dt=1.0)  # open 1.0 s, closes
        b.rec("end", dt=0.0, how="quit", sets=5, valid_demonstrations=25)
        b.rec("resumed", dt=0.0, after_seq=len(b.events))
        b.step("action_prediction", dt=0.5, phase="final", index=2, cell=[1, 2])  # reopened
        b.answer("action", "final", 2, True, 5, 1.5)  # open 1.5 s more
    else:
        b.predictions("action", "final", [(True, 5, 2.0)], first=2)
    b.predictions("action", "final", [(True, 5, 2.0)] * 3, first=3)
    b.predictions("goal", "final", [(True, 7, 1.0)] * 5)
    b.ending({"q1": 3, "q2": 3, "q3": 3, "q4": 7})
    return b


def metrics_of(builder: LogBuilder, tmp_path: Path) -> dict:
    path = builder.write(tmp_path)
    checked = check_log(path, extra_checks=[check_protocol])
    assert checked.ok, checked.problems
    return participant_metrics(read_log(path))


def test_hand_built_logs_are_schema_and_protocol_valid(tmp_path):
    for builder in (build_a(), build_b()):
        path = builder.write(tmp_path)
        checked = check_log(path, extra_checks=[check_protocol])
        assert checked.ok, checked.problems
        assert checked.notes == []


def test_teaching_metrics_participant_a(tmp_path):
    m = metrics_of(build_a(), tmp_path)
    assert m["participant"] == "A01" and m["condition"] == "ef"
    assert m["sets"] == 3
    assert m["n_demonstrations"] == 15 and m["valid_demonstrations"] == 15
    assert m["invalid_demonstrations"] == 1 and m["invalid_budget"] == 1
    assert m["practice_attempts"] == 1
    assert m["slips"] == 15  # one slip in each valid demonstration
    assert m["final_performance"] == pytest.approx(100.0)
    assert m["final_goal_reach"] == pytest.approx(100.0)
    # schema 1: t_u is the logged performance, any_goal the goal-reach rate, rule_target
    # recomputed from the outcome grid and the logged budget rule (every start targets P)
    assert (
        m["final_performance_t_u"],
        m["final_performance_any_goal"],
        m["final_performance_rule_target"],
    ) == (100.0, 100.0, pytest.approx(70.0))
    assert m["performance_definition"] == "t_u"
    assert m["teaching_efficiency"] == pytest.approx(100.0 / 15)  # 6.667 %/demo
    # stopped before 4 sets: early efficiency at the last set (3: 100% / 15 demos)
    assert m["early_teaching_efficiency"] == pytest.approx(100.0 / 15)
    assert m["early_set_used"] == 3 and m["early_truncated"] is True
    assert m["early_teaching_efficiency_20"] == pytest.approx(100.0 / 20)
    assert (
        m["reached_threshold"] is True
        and m["sets_to_threshold"] == 2
        and m["demos_to_threshold"] == 10
    )
    assert m["reached_100"] is True
    assert m["task_end"] == "threshold" and m["stopped_at_max_sets"] is False
    assert m["voluntary_continuation"] is True and m["voluntary_sets"] == 1
    assert m["demographic_robotics_experience"] == 4


def test_prediction_metrics_participant_a(tmp_path):
    m = metrics_of(build_a(), tmp_path)
    assert m["action_initial_accuracy"] == 3  # T F T T F
    assert m["action_initial_certainty"] == pytest.approx(5.0)  # (7+5+6+4+3)/5
    assert m["action_initial_time_s"] == pytest.approx(11.0)  # 2 + 3.5 + 1.25 + 4 + 0.25
    assert m["goal_initial_accuracy"] == 1
    assert m["goal_initial_certainty"] == pytest.approx(3.0)  # (1+2+3+4+5)/5
    assert m["goal_initial_time_s"] == pytest.approx(10.0)
    assert m["action_final_accuracy"] == 5
    assert m["action_final_certainty"] == pytest.approx(7.0)
    assert m["action_final_time_s"] == pytest.approx(5.0)
    assert m["goal_final_accuracy"] == 4
    assert m["goal_final_certainty"] == pytest.approx(5.0)  # (6*4 + 1)/5
    assert m["goal_final_time_s"] == pytest.approx(2.5)
    assert m["action_time_s"] == pytest.approx(16.0) and m["goal_time_s"] == pytest.approx(12.5)
    assert all(m[f"{k}_{p}_n"] == 5 for k in ("action", "goal") for p in ("initial", "final"))


def test_survey_and_reverse_scoring_participant_a(tmp_path):
    m = metrics_of(build_a(), tmp_path)
    assert (m["q1"], m["q2"], m["q3"], m["q4"]) == (6, 5, 4, 2)
    assert m["q4_reversed"] == 6  # 8 - 2
    assert "q1_reversed" not in m
    assert m["perception_mean"] == pytest.approx((6 + 5 + 4 + 6) / 4)
    assert m["feedback"] == "it was fun, really"


def test_participant_b_max_sets_early_efficiency_and_resumed_prediction_time(tmp_path):
    m = metrics_of(build_b(), tmp_path)
    assert m["condition"] == "nf" and m["sets"] == 5 and m["n_demonstrations"] == 25
    assert m["final_performance"] == pytest.approx(90.0)
    assert m["teaching_efficiency"] == pytest.approx(90.0 / 25)  # 3.6
    assert m["early_teaching_efficiency"] == pytest.approx(80.0 / 20)  # set 4: 80% / 20 = 4.0
    assert m["early_teaching_efficiency_20"] == pytest.approx(4.0)
    assert m["early_set_used"] == 4 and m["early_truncated"] is False
    assert m["reached_threshold"] is False and m["sets_to_threshold"] == ""
    assert m["stopped_at_max_sets"] is True and m["task_end"] == "max_sets"
    assert m["voluntary_continuation"] is False
    assert m["action_initial_accuracy"] == 0 and m["action_initial_time_s"] == pytest.approx(50.0)
    assert m["goal_initial_accuracy"] == 2 and m["goal_initial_certainty"] == pytest.approx(4.0)
    # final action: 2.0 + (1.0 before the quit + 1.5 after the resume) + 3 * 2.0 = 10.5
    assert m["action_final_accuracy"] == 5
    assert m["action_final_time_s"] == pytest.approx(10.5)
    assert m["action_time_s"] == pytest.approx(60.5)
    assert m["resumes"] == 1 and m["quits"] == 1
    assert m["q4"] == 7 and m["q4_reversed"] == 1
    assert m["perception_mean"] == pytest.approx((3 + 3 + 3 + 1) / 4)


def test_prediction_rows_and_demonstration_rows(tmp_path):
    loaded = load_session(build_a().write(tmp_path))
    assert loaded.status == COMPLETE
    rows = loaded.summary.predictions
    assert len(rows) == 20
    first = rows[0]
    assert (
        first["kind"],
        first["phase"],
        first["index"],
        first["certainty"],
        first["correct"],
    ) == ("action", "initial", 1, 7, True)
    assert first["time_s"] == pytest.approx(2.0)
    demos = loaded.summary.demonstrations
    assert len(demos) == 1 + 1 + 15  # practice, one invalid, 15 valid
    assert demos[0]["practice"] is True
    invalid = [d for d in demos if d["valid"] is False]
    assert len(invalid) == 1 and invalid[0]["reason"] == "budget" and invalid[0]["length"] == 6
    assert [d["valid_index"] for d in demos if d["valid"] and not d["practice"]] == list(
        range(1, 16)
    )
    assert [s["performance"] for s in loaded.summary.sets] == pytest.approx([60.0, 100.0, 100.0])
    assert [s["voluntary"] for s in loaded.summary.sets] == [False, False, True]
    assert len(loaded.summary.events) == len(build_a().events)


def test_unfinished_prediction_subtask_gives_no_partial_score(tmp_path):
    b = LogBuilder("C01", "ef")
    b.preamble()
    b.demo_set(0.5)
    b.predictions("action", "initial", [(True, 4, 1.0)] * 3)  # 3 of 5, then cut off
    loaded = load_session(b.write(tmp_path))
    assert loaded.status == INCOMPLETE and "resumable" in loaded.reason
    m = loaded.summary.metrics
    assert m["action_initial_n"] == 3
    assert math.isnan(m["action_initial_accuracy"]) and math.isnan(m["action_initial_time_s"])
    assert math.isnan(m["goal_initial_accuracy"]) and math.isnan(m["q1"])
    assert m["early_teaching_efficiency"] == pytest.approx(50.0 / 5)


def test_selection_incomplete_declined_invalid_and_duplicates(tmp_path):
    folder = tmp_path / "logs"
    build_a().write(folder)
    build_b().write(folder)
    # incomplete: cut off after set 1
    c = LogBuilder("C01", "nf")
    c.preamble()
    c.demo_set(0.5)
    c.write(folder)
    # declined consent
    d = LogBuilder("D01", "ef")
    d.preamble(consent=False)
    d.write(folder)
    # garbled: a broken line in the middle
    garbled = build_a("E01").write(folder)
    lines = garbled.read_text().splitlines()
    lines[5] = lines[5][:20]
    garbled.write_text("\n".join(lines) + "\n")
    # protocol violation: a prediction answered during a demonstration
    f = LogBuilder("F01", "ef")
    f.preamble()
    f.step("demonstration", practice=False, attempt=1, set=1, demo=1)
    f.rec(
        "predict_action",
        phase="initial",
        index=1,
        action="up",
        certainty=3,
        correct_answer="up",
        correct=True,
    )
    f.write(folder)
    # duplicate of A01, started later
    build_a("A01", started="2026-01-06T10:00:00.000Z").write(folder, "A01_copy.jsonl")
    # not a session log at all
    (folder / "notes.jsonl").write_text('{"hello": 1}\n')

    paths = sorted(folder.glob("*.jsonl"))
    loaded = load_sessions(paths)
    by_file = {i.file: i for i in loaded}
    assert by_file[garbled.name].status == INVALID
    assert "line 6" in by_file[garbled.name].reason and "JSON" in by_file[garbled.name].reason
    assert by_file["notes.jsonl"].status == INVALID
    violation = next(i for i in loaded if i.participant == "F01")
    assert (
        violation.status == INVALID and "not valid during step 'demonstration'" in violation.reason
    )

    strict = select_sessions(loaded, include_incomplete=False)
    assert sorted(i.participant for i in strict.included) == ["A01", "B01"]
    assert [i.participant for i in strict.declined] == ["D01"]
    excluded = {i.file: i for i in strict.excluded}
    c_item = next(i for i in strict.excluded if i.participant == "C01")
    assert c_item.status == INCOMPLETE and "--include-incomplete" in c_item.reason
    dup = excluded["A01_copy.jsonl"]
    assert dup.status == DUPLICATE and "A01" in dup.reason
    kept_a = next(i for i in strict.included if i.participant == "A01")
    assert kept_a.file != "A01_copy.jsonl"  # the earlier session is kept
    assert len(strict.all) == len(paths)  # nothing silently dropped

    loose = select_sessions(load_sessions(paths), include_incomplete=True)
    assert sorted(i.participant for i in loose.included) == ["A01", "B01", "C01"]
    assert any("incomplete" in n for n in loose.notes)


def test_parallel_loading_matches_serial(tmp_path):
    paths = [build_a(f"A{i:02d}").write(tmp_path) for i in range(6)]
    serial = load_sessions(paths, jobs=1)
    parallel = load_sessions(paths, jobs=2)
    assert [s.summary.metrics for s in serial] == [p.summary.metrics for p in parallel]


def test_declined_status(tmp_path):
    d = LogBuilder("D01", "ef")
    d.preamble(consent=False)
    loaded = load_session(d.write(tmp_path))
    assert loaded.status == DECLINED and loaded.reason == "declined consent"
