"""The study engine: whole sessions in the protocol's order, the logged metrics, event validation.

Sessions are driven through `Session` (so they write real logs) by scripted participants
built on `lfdtui.sim.teachers.BasicTeacher`; every log produced here is also replayed with
verification.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lfdtui.explain import OUTCOMES, summarise_rollouts
from lfdtui.explain.sampling import category_counts
from lfdtui.learn import make_learner
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store.ledger import Ledger
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import StudyConfig, default_study, load_study
from lfdtui.study.engine import InvalidEvent, StudyEngine, check_protocol
from lfdtui.study.vocab import StepName
from lfdtui.world import ACTIONS, GridWorld, parse_map
from lfdtui.world.demos import Demonstration

SMALL_STUDY = """
[study]
name = "small"

[demonstrations]
per_set = 2

[protocol]
max_sets = {max_sets}
min_sets = 2
performance_threshold = {threshold}

[texts]
instructions = ["Page one.", "Page two: sets of {{demos_per_set}} demonstrations."]
"""

BUMBLE_START = (0, 0)
"""On both the default map and the practice map ('open') pressing 'up' from (0, 0) can only
slide along the top row, where there is no goal: the budget runs out (an invalid demo)."""


def write_study(tmp_path: Path, threshold: float, extra: str = "", max_sets: int = 3) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(
        SMALL_STUDY.format(threshold=threshold, max_sets=max_sets) + extra, encoding="utf-8"
    )
    return path


class ScriptedTeacher(BasicTeacher):
    """BasicTeacher plus a script: demonstrations to spoil on purpose, after_task answers.

    `bumble`: demonstration keys (``("practice", attempt)`` or ``(set, attempt)``) driven into the
    top border until the budget runs out; `abandon`: keys whose demonstration is restarted after
    one move; `after_task`: the answers given, in order (the last one repeats).
    """

    def __init__(self, rng, bumble=(), abandon=(), after_task=("finish",)):
        super().__init__(rng)
        self.bumble, self.abandon = set(bumble), set(abandon)
        self.after_task_answers = list(after_task)
        self.after_task_given = 0

    def act(self, engine):
        step = engine.step
        if step.name == StepName.AFTER_TASK:
            answers = self.after_task_answers
            choice = answers[min(self.after_task_given, len(answers) - 1)]
            self.after_task_given += 1
            return "after_task", {"choice": choice}
        if step.name in (StepName.PRACTICE, StepName.DEMONSTRATION):
            key = (
                ("practice" if step.name == StepName.PRACTICE else step.info.set),
                step.info.attempt,
            )
            demo = engine.demo
            if key in self.bumble or key in self.abandon:
                if demo.start is None:
                    return "choose_start", {"cell": list(BUMBLE_START)}
                if key in self.bumble:
                    return "move", {"action": "up"}
                if demo.moves_used >= 1:
                    return "restart_demo", {}
        return super().act(engine)


def run_session(
    tmp_path: Path, config, condition: str, teacher, seed: int = 11, participant: str = "P01"
) -> Path:
    session = Session.start(config, tmp_path / "sessions", participant, condition, seed=seed)
    try:
        drive_session(session, teacher)
    finally:
        session.close()
    return session.path


def expected_steps(
    condition: str,
    pages: int,
    practice_attempts: int,
    attempts_per_set: list[int],
    after_task_after: set[int],
) -> list[str]:
    """The protocol's order of steps for a session with the given shape."""
    steps = ["statement", "consent", "demographics"] + ["instructions"] * pages
    steps += ["practice"] * practice_attempts + ["practice_feedback"]
    for number, attempts in enumerate(attempts_per_set, start=1):
        steps += ["demonstration"] * attempts + ["performance"]
        if condition == "ef":
            steps.append("explanation")
        if number == 1:
            steps += ["action_prediction"] * 5 + ["goal_prediction"] * 5
        if number in after_task_after:
            steps.append("after_task")
    steps += ["action_prediction"] * 5 + ["goal_prediction"] * 5
    if condition == "nf":
        steps.append("explanation")
    return steps + ["survey", "debrief"]


def cell_state(world: GridWorld, cell) -> int:
    return world.map.state(tuple(cell))


def policy_from_grid(world: GridWorld, grid) -> np.ndarray:
    policy = np.zeros(world.n_states, dtype=np.int64)
    for s in world.start_states:
        r, c = world.map.cell(int(s))
        policy[s] = ACTIONS.index(grid[r][c])
    return policy


def demo_from_record(world: GridWorld, record: dict) -> Demonstration:
    return Demonstration(
        tuple(cell_state(world, c) for c in record["states"]),
        tuple(ACTIONS.index(a) for a in record["actions"]),
    )


def check_metrics(path: Path, per_set: int, explanations_shown: int) -> dict:
    """Recompute every logged metric of a session from its logged inputs; return a summary."""
    log = read_log(path)
    header, events = log.header, log.events
    config = StudyConfig.from_dict(header["study"])
    world = GridWorld(parse_map(header["map_text"]), config.slip)
    valid: list[Demonstration] = []
    policy_grid = outcome_grid = None
    learned_seen = 0
    for event in events:
        kind = event["type"]
        if kind == "demo_end" and not event["practice"]:
            assert event["valid"] == (event["reason"] == "goal")
            if event["valid"]:
                assert event["goal"] == world.map.kind(cell_state(world, event["states"][-1]))
                valid.append(demo_from_record(world, event))
            else:
                assert event["goal"] is None
                if event["reason"] == "budget":  # the budget was spent, no goal reached
                    assert len(event["actions"]) == event["budget"]
                    assert not world.is_goal[cell_state(world, event["states"][-1])]
        elif kind == "learned":
            learned_seen += 1
            assert event["set"] == learned_seen
            assert event["demonstrations"] == len(valid) == per_set * learned_seen
            terminals = frozenset(d.terminal for d in valid)
            assert event["terminals"] == [list(world.map.cell(s)) for s in sorted(terminals)]
            policy = policy_from_grid(world, event["policy"])
            summary = summarise_rollouts(world, policy, terminals)
            assert event["performance"] == summary.performance
            assert event["goal_reach_rate"] == summary.goal_reach_rate
            for s, o in zip(summary.starts, summary.outcome, strict=True):
                r, c = world.map.cell(int(s))
                assert event["outcome"][r][c] == OUTCOMES[int(o)]
            # walls and goals carry no policy or outcome
            for s in np.flatnonzero(world.is_goal):
                r, c = world.map.cell(int(s))
                assert event["policy"][r][c] is None and event["outcome"][r][c] is None
            # the learner, refit on the logged valid demonstrations, gives the logged policy
            learner = make_learner(
                config.learner, discount=config.discount, **dict(config.learner_settings)
            )
            refit = learner.fit(world, valid)
            assert np.array_equal(refit.policy[world.start_states], policy[world.start_states])
            # explanations: noise-free rollouts of the logged policy, ratio kept
            shown = event["explanations"]
            assert len(shown) == explanations_shown
            n_good = int(summary.successful.sum())
            expected_counts = category_counts(
                n_good, len(summary.starts) - n_good, explanations_shown
            )
            assert (
                sum(t["successful"] for t in shown),
                sum(not t["successful"] for t in shown),
            ) == expected_counts
            starts = [tuple(t["start"]) for t in shown]
            assert len(set(starts)) == len(starts)
            for t in shown:
                states = [cell_state(world, c) for c in t["states"]]
                assert states[0] == cell_state(world, t["start"])
                for a, b in zip(states, states[1:], strict=False):
                    assert world.next_state[a, policy[a]] == b
                assert t["successful"] == (t["end_reason"] == "goal" and states[-1] in terminals)
            policy_grid, outcome_grid = event["policy"], event["outcome"]
            assert event["threshold_reached"] == (
                summary.performance > config.performance_threshold
            )
        elif kind in ("predict_action", "predict_goal"):
            r, c = event["cell"]
            state = world.map.state((r, c))
            assert not world.is_goal[state]
            field_name = "action" if kind == "predict_action" else "goal"
            truth = (policy_grid if kind == "predict_action" else outcome_grid)[r][c]
            assert event["correct_answer"] == truth
            assert event["correct"] == (event[field_name] == truth)
            assert event["certainty"] in range(1, 8)
    # the prediction states of each sub-task are distinct
    for phase in ("initial", "final"):
        for kind in ("predict_action", "predict_goal"):
            cells = [tuple(e["cell"]) for e in events if e["type"] == kind and e["phase"] == phase]
            assert len(cells) == 5 and len(set(cells)) == 5, (phase, kind, cells)
    return {"valid": len(valid), "sets": learned_seen}


def step_names(events) -> list[str]:
    return [e["name"] for e in events if e["type"] == "step"]


def attempts_by_set(events) -> tuple[int, list[int]]:
    ends = [e for e in events if e["type"] == "demo_end"]
    practice = sum(1 for e in ends if e["practice"])
    sets = max(e["set"] for e in ends if not e["practice"])
    return practice, [
        sum(1 for e in ends if not e["practice"] and e["set"] == k) for k in range(1, sets + 1)
    ]


# --------------------------------------------------------------------------- whole sessions


@pytest.mark.parametrize("condition", ["ef", "nf"])
def test_max_sets_session_follows_the_spec_order_and_logs_right_metrics(tmp_path, condition):
    """Threshold 1.0 is never exceeded: the task ends after max_sets (3) sets and, as after
    the threshold, the participant chooses to continue or finish (finishes); spoilt
    demonstrations are logged and not counted."""
    config = load_study(write_study(tmp_path, threshold=1.0))
    teacher = ScriptedTeacher(
        np.random.default_rng(5), bumble={("practice", 1), (1, 1)}, abandon={(2, 1)}
    )
    path = run_session(tmp_path, config, condition, teacher)
    log = read_log(path)
    events = log.events
    assert log.header["condition"] == condition

    practice_attempts, attempts = attempts_by_set(events)
    assert practice_attempts >= 2 and len(attempts) == 3
    assert step_names(events) == expected_steps(condition, 2, practice_attempts, attempts, {3})
    assert [(e["choice"], e["set"]) for e in events if e["type"] == "after_task"] == [("finish", 3)]

    # the spoilt demonstrations: logged, invalid, with their reason, not counted
    ends = [e for e in events if e["type"] == "demo_end"]
    first_practice = next(e for e in ends if e["practice"])
    assert (first_practice["valid"], first_practice["reason"]) == (False, "budget")
    first_of = {(e["set"], e["attempt"]): e for e in ends if not e["practice"]}
    assert (first_of[(1, 1)]["valid"], first_of[(1, 1)]["reason"]) == (False, "budget")
    assert first_of[(1, 1)]["states"][0] == list(BUMBLE_START)
    assert (first_of[(2, 1)]["valid"], first_of[(2, 1)]["reason"]) == (False, "abandoned")
    assert len(first_of[(2, 1)]["actions"]) == 1
    assert all(
        sum(e["valid"] for e in ends if not e["practice"] and e["set"] == k) == 2 for k in (1, 2, 3)
    )

    # each demonstration attempt has exactly one step record, numbered within its set
    demo_steps = [e for e in events if e["type"] == "step" and e["name"] == "demonstration"]
    for k, n in enumerate(attempts, start=1):
        assert [e["attempt"] for e in demo_steps if e["set"] == k] == list(range(1, n + 1))
    assert [e["page"] for e in events if e["type"] == "step" and e["name"] == "instructions"] == [
        1,
        2,
    ]

    summary = check_metrics(path, per_set=2, explanations_shown=config.explanations_shown)
    assert summary == {"valid": 6, "sets": 3}
    learned = [e for e in events if e["type"] == "learned"]
    assert [e["task_ended"] for e in learned] == [False, False, True]
    assert not any(e["threshold_reached"] for e in learned)

    end = events[-1]
    assert (end["type"], end["how"], end["sets"], end["valid_demonstrations"]) == (
        "end",
        "completed",
        3,
        6,
    )
    assert check_protocol(log) == [] and check_log(path).ok
    assert replay(path).differences == []
    assert Ledger(path.parent).counts()[condition] == {"assigned": 1, "completed": 1}


def test_at_ten_sets_the_participant_may_continue_and_is_asked_again(tmp_path):
    """The default study's max_sets (10), never reaching the threshold: the choice comes
    after set 10; the participant continues, teaches set 11, is asked again and finishes."""
    config = load_study(write_study(tmp_path, threshold=1.0, max_sets=10))
    assert config.allow_continue_after_max and default_study().max_sets == 10
    teacher = ScriptedTeacher(np.random.default_rng(5), after_task=("continue", "finish"))
    path = run_session(tmp_path, config, "nf", teacher)
    events = read_log(path).events
    learned = [e for e in events if e["type"] == "learned"]
    assert [e["task_ended"] for e in learned] == [False] * 9 + [True, True]
    assert not any(e["threshold_reached"] for e in learned)
    assert [(e["choice"], e["set"]) for e in events if e["type"] == "after_task"] == [
        ("continue", 10),
        ("finish", 11),
    ]
    practice_attempts, attempts = attempts_by_set(events)
    assert step_names(events) == expected_steps("nf", 2, practice_attempts, attempts, {10, 11})
    assert events[-1]["sets"] == 11
    assert check_protocol(read_log(path)) == [] and replay(path).differences == []


def test_without_continue_after_max_the_task_ends_at_max_sets(tmp_path):
    """The named alternative: at max_sets there is no choice, the final predictions follow."""
    path = write_study(tmp_path, threshold=1.0)
    path.write_text(
        path.read_text(encoding="utf-8").replace(
            "min_sets = 2", "min_sets = 2\nallow_continue_after_max = false"
        ),
        encoding="utf-8",
    )
    config = load_study(path)
    assert not config.allow_continue_after_max
    path = run_session(tmp_path, config, "ef", ScriptedTeacher(np.random.default_rng(5)))
    events = read_log(path).events
    practice_attempts, attempts = attempts_by_set(events)
    assert len(attempts) == 3 and not any(e["type"] == "after_task" for e in events)
    assert step_names(events) == expected_steps("ef", 2, practice_attempts, attempts, set())
    assert check_protocol(read_log(path)) == [] and replay(path).differences == []


@pytest.mark.parametrize("condition", ["ef", "nf"])
def test_voluntary_continue_then_finish(tmp_path, condition):
    """A low threshold is passed after set 1, but min_sets is 2: set 2 follows, then the
    choice; the participant continues once, is asked again after set 3, finishes; the final
    predictions follow."""
    config = load_study(write_study(tmp_path, threshold=0.05, max_sets=4))
    teacher = ScriptedTeacher(np.random.default_rng(6), after_task=("continue", "finish"))
    path = run_session(tmp_path, config, condition, teacher, seed=3)
    events = read_log(path).events
    learned = [e for e in events if e["type"] == "learned"]
    assert len(learned) == 3 and learned[0]["threshold_reached"]
    assert [e["task_ended"] for e in learned] == [False, True, True]
    practice_attempts, attempts = attempts_by_set(events)
    assert step_names(events) == expected_steps(condition, 2, practice_attempts, attempts, {2, 3})
    choices = [(e["choice"], e["set"]) for e in events if e["type"] == "after_task"]
    assert choices == [("continue", 2), ("finish", 3)]
    # the final predictions are drawn after the finish, from the set-3 policy
    finish = next(
        i for i, e in enumerate(events) if e["type"] == "after_task" and e["choice"] == "finish"
    )
    assert all(e["phase"] == "final" for e in events[finish:] if e["type"].startswith("predict_"))
    assert check_metrics(path, 2, config.explanations_shown) == {"valid": 6, "sets": 3}
    explanation_steps = [
        i for i, e in enumerate(events) if e["type"] == "step" and e["name"] == "explanation"
    ]
    if condition == "nf":  # once, after the final predictions
        last_prediction = max(i for i, e in enumerate(events) if e["type"] == "predict_goal")
        assert len(explanation_steps) == 1 and explanation_steps[0] > last_prediction
    else:
        assert len(explanation_steps) == 3
    assert events[-1]["how"] == "completed"
    assert replay(path).differences == []


def test_default_study_sessions_replay_and_recompute(tmp_path):
    """The shipped default study (5 per set, threshold 0.95, 6 instruction pages), both
    conditions, plain BasicTeacher."""
    config = default_study()
    for condition, pid in (("ef", "D1"), ("nf", "D2")):
        path = run_session(
            tmp_path,
            config,
            condition,
            BasicTeacher(np.random.default_rng(1)),
            seed=21,
            participant=pid,
        )
        events = read_log(path).events
        practice_attempts, attempts = attempts_by_set(events)
        learned = [e for e in events if e["type"] == "learned"]
        after = {e["set"] for e in learned if e["task_ended"] and e["set"] < config.max_sets}
        after = {min(after)} if after else set()  # BasicTeacher finishes at the first chance
        assert step_names(events) == expected_steps(
            condition, 6, practice_attempts, attempts, after
        )
        check_metrics(path, 5, 5)
        assert replay(path).differences == []


def test_practice_feedback_is_labelled_with_the_configured_notice(tmp_path):
    path = tmp_path / "n.toml"
    path.write_text(
        '[texts]\npractice_notice = "Trial run: a scripted robot, not yours."\n', encoding="utf-8"
    )
    for config, label in (
        (load_study(path), "Trial run: a scripted robot, not yours."),
        (default_study(), default_study().texts.practice_notice),
    ):
        engine = StudyEngine(config, "ef", 2)
        teacher = BasicTeacher(np.random.default_rng(2))
        while engine.step.name != StepName.PRACTICE_FEEDBACK:
            engine.handle(*teacher.act(engine))
        info = engine.step.info
        assert info.label == label
        assert len(info.trajectories) == config.explanations_shown
        # the pre-defined policy reaches a goal from every cell of the practice map
        assert info.performance == 1.0


def test_study_discount_reaches_the_learner(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("[world]\ndiscount = 0.5\n", encoding="utf-8")
    engine = StudyEngine(load_study(path), "ef", 1)
    assert engine.learner.discount == 0.5
    assert StudyEngine(default_study(), "ef", 1).learner.discount == 0.9
    bc = tmp_path / "bc.toml"
    bc.write_text('[learner]\nname = "bc"\n', encoding="utf-8")
    assert StudyEngine(load_study(bc), "nf", 1).learner.name == "bc"


# --------------------------------------------------------------------------- validation


def snapshot(engine: StudyEngine) -> str:
    """Everything an event can change, as comparable text."""
    return repr(
        (
            engine.step,
            dataclasses.asdict(engine.demo) if engine.demo else None,
            engine.moves_drawn,
            engine.valid_demos,
            engine.sets_done,
            engine.history,
            engine.predictions,
            engine.prediction_index,
            engine.prediction_phase,
            engine.instruction_page,
            engine.task_ended,
            engine.end_reason,
            None if engine.policy is None else engine.policy.tolist(),
            engine.explanations,
        )
    )


def bad_events(engine: StudyEngine) -> list[tuple[tuple[str, dict], list[str]]]:
    """Invalid events for the engine's current step, each with fragments its error must name."""
    step = engine.step.name
    wrong_step = (("survey", {"answers": {}}), [f"'survey' is not valid during step {step!r}"])
    if step == "survey":
        wrong_step = (("continue", {}), ["'continue' is not valid during step 'survey'"])
    out: list[tuple[tuple[str, dict], list[str]]] = [
        wrong_step,
        (("abort", {"reason": "  "}), ["an abort needs a reason"]),
        (("bogus", {}), [f"'bogus' is not valid during step {step!r}"]),
    ]
    if step == "consent":
        out += [
            (("move", {"action": "up"}), ["'move' is not valid during step 'consent'"]),
            (("consent", {"agree": "yes"}), ["agree"]),
        ]
    elif step == "demographics":
        out += [
            (("demographics", {"answers": {"robotics_experience": 3}}), ["ml_experience"]),
            (
                ("demographics", {"answers": {"robotics_experience": 3, "ml_experience": 9}}),
                ["ml_experience", "1 to 7"],
            ),
        ]
    elif step in ("practice", "demonstration"):
        world, budgets = engine.demo_world()
        if engine.demo.start is None:
            wall = (
                next((int(r), int(c)) for r, c in np.argwhere(world.map.state_of < 0))
                if (world.map.state_of < 0).any()
                else None
            )
            goal = world.map.cell(next(iter(world.map.goals)))
            out += [
                (("move", {"action": "up"}), ["choose a start cell first"]),
                (("choose_start", {"cell": list(goal)}), ["is a goal"]),
                (("choose_start", {"cell": [99, 0]}), ["not a free cell"]),
                (("choose_start", {"cell": "3,4"}), ["[row, col]"]),
            ]
            if wall is not None:
                out.append((("choose_start", {"cell": list(wall)}), ["not a free cell"]))
        else:
            out += [
                (("move", {"action": "north"}), ["unknown action 'north'"]),
                (("choose_start", {"cell": [0, 0]}), ["already chosen"]),
            ]
    elif step == "action_prediction":
        for certainty in (0, 8, "3", True, 3.5, None):
            out.append((("predict_action", {"action": "up", "certainty": certainty}), ["1 to 7"]))
        out.append((("predict_action", {"action": "north", "certainty": 3}), ["north"]))
        out.append(
            (
                ("predict_goal", {"goal": "preferred", "certainty": 3}),
                [
                    "'predict_goal' is not valid during step 'action_prediction'",
                    "expected: predict_action",
                ],
            )
        )
    elif step == "goal_prediction":
        out += [
            (("predict_goal", {"goal": "left", "certainty": 3}), ["'left'"]),
            (("predict_goal", {"goal": "preferred", "certainty": 0}), ["1 to 7"]),
        ]
    elif step == "after_task":
        out.append((("after_task", {"choice": "maybe"}), ["continue", "finish"]))
    elif step == "survey":
        items = [i["id"] for i in engine.step.info.items]
        wrong = {**{i: 4 for i in items[:-1]}, "q9": 4}
        out += [
            (("survey", {"answers": wrong}), ["'q9'", repr(items[-1])]),
            (("survey", {"answers": {i: 4 for i in items}, "feedback": 7}), ["feedback"]),
            (("survey", {"answers": {i: 0 for i in items}}), ["1 to 7"]),
        ]
    return out


def without_timing(records):
    return [(kind, {k: v for k, v in data.items() if k != "fit_seconds"}) for kind, data in records]


def test_invalid_events_are_rejected_and_change_nothing():
    """At every step of a whole session, invalid events raise InvalidEvent naming the problem,
    leave the engine exactly as it was, and the session then continues exactly as a twin
    engine that never saw them."""
    config = default_study()
    engine, twin = StudyEngine(config, "ef", 7), StudyEngine(config, "ef", 7)
    teacher = BasicTeacher(np.random.default_rng(3))
    seen_steps = set()
    for _ in range(5000):
        if engine.step.name == StepName.ENDED:
            break
        seen_steps.add(engine.step.name)
        for (kind, data), fragments in bad_events(engine):
            before = snapshot(engine)
            with pytest.raises(InvalidEvent) as info:
                engine.handle(kind, data)
            text = str(info.value)
            for fragment in fragments:
                assert fragment in text, (engine.step.name, kind, data, text)
            assert snapshot(engine) == before, (kind, data)
        event = teacher.act(engine)
        assert without_timing(engine.handle(*event)) == without_timing(twin.handle(*event))
    assert engine.step.name == StepName.ENDED and engine.end_reason == "completed"
    assert {
        "consent",
        "demographics",
        "practice",
        "demonstration",
        "action_prediction",
        "goal_prediction",
        "after_task",
        "survey",
    } <= seen_steps
    with pytest.raises(InvalidEvent, match="nothing"):
        engine.handle("continue", {})


def test_invalid_event_message_names_step_and_expected():
    engine = StudyEngine(default_study(), "nf", 1)
    engine.handle("continue", {})
    with pytest.raises(InvalidEvent) as info:
        engine.handle("move", {"action": "up"})
    assert info.value.message == "'move' is not valid during step 'consent'"
    assert info.value.hint == "expected: consent"


def test_declining_consent_ends_the_session_cleanly(tmp_path):
    session = Session.start(default_study(), tmp_path, "P09", "nf", seed=2)
    session.submit("continue", {})
    logged = session.submit("consent", {"agree": False})
    session.close()
    assert [(e["type"], e.get("how")) for e in logged] == [("consent", None), ("end", "declined")]
    assert logged[-1]["valid_demonstrations"] == 0 and logged[-1]["sets"] == 0
    assert session.step.name == StepName.ENDED and session.engine.expects == set()
    with pytest.raises(InvalidEvent):
        session.engine.handle("continue", {})
    log = read_log(session.path)
    assert [e["type"] for e in log.events] == ["step", "continue", "step", "consent", "end"]
    assert log.complete and check_log(session.path, [check_protocol]).ok
    assert replay(session.path).differences == []
    # declining is not completing
    assert Ledger(tmp_path).counts()["nf"] == {"assigned": 1, "completed": 0}


def test_log_lines_are_json_objects_with_meta(tmp_path):
    """Every logged record carries type, seq, t_utc and t_mono, seq from 1 without gaps."""
    path = run_session(
        tmp_path,
        load_study(write_study(tmp_path, 1.0)),
        "nf",
        BasicTeacher(np.random.default_rng(2)),
        seed=5,
    )
    lines = path.read_text(encoding="utf-8").splitlines()
    events = [json.loads(line) for line in lines[1:]]
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    assert all(list(e)[:4] == ["type", "seq", "t_utc", "t_mono"] for e in events)
    monos = [e["t_mono"] for e in events]
    assert monos == sorted(monos)


def test_stream_uniform_is_the_streams_first_random_draw_bit_for_bit():
    from lfdtui.study.engine import SEED_STREAMS, stream_rng, stream_uniform

    for seed in (0, 1, 987654321, 2**32, 2**63 - 1, 2**64 + 5):
        for stream, number in SEED_STREAMS.items():
            for index in (0, 1, 7, 12345, 2**32 + 1):
                numpy_seed = np.random.SeedSequence([seed, number, index])
                first = float(np.random.default_rng(numpy_seed).random())
                assert stream_uniform(seed, stream, index) == first
                assert float(stream_rng(seed, stream, index).random()) == first
                assert stream_rng(seed, stream, index).integers(2**63 - 1) == np.random.default_rng(
                    numpy_seed
                ).integers(2**63 - 1)
    for kind in (np.int8, np.int16, np.int32, np.uint8, np.uint16, np.uint32, np.int64, np.uint64):
        numpy_seed = np.random.SeedSequence([kind(100), SEED_STREAMS["move"], kind(7)])
        assert stream_uniform(kind(100), "move", kind(7)) == float(
            np.random.default_rng(numpy_seed).random()
        )


def test_a_negative_stream_seed_is_refused_as_numpy_refuses_it():
    from lfdtui.study.engine import stream_uniform

    with pytest.raises(ValueError):
        np.random.SeedSequence([-1, 1, 0])
    with pytest.raises(ValueError, match="non-negative"):
        stream_uniform(-1, "move", 0)
