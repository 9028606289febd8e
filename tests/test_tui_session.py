"""Whole sessions through the app, driven by keys; replay in the app and through it."""

from __future__ import annotations

import numpy as np
import pytest

from lfdtui.sim.teachers import BasicTeacher
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.engine import check_protocol
from lfdtui.study.vocab import StepName
from lfdtui.tui import pilot as P
from lfdtui.tui.app import LfdApp, make_replay_app

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first


class ContinueOnceTeacher(BasicTeacher):
    """Teaches on once after the task has ended, restarts one demonstration, then finishes."""

    def __init__(self, rng):
        super().__init__(rng)
        self.continued = False
        self.restarted = False

    def act(self, engine):
        if engine.step.name == StepName.AFTER_TASK and not self.continued:
            self.continued = True
            return "after_task", {"choice": "continue"}
        if (
            engine.step.name == StepName.DEMONSTRATION
            and engine.demo.start is not None
            and engine.demo.moves_used == 1
            and not self.restarted
        ):
            self.restarted = True
            return "restart_demo", {}
        return super().act(engine)


def step_names(path) -> list[str]:
    return [e["name"] for e in read_log(path).events if e["type"] == "step"]


def collapse(names: list[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        if not out or out[-1] != name:
            out.append(name)
    return out


async def play(app, teacher) -> None:
    async with app.run_test(size=(80, 24)) as pilot:
        await P.settle(pilot, app)
        await P.drive_with_teacher(pilot, app, teacher)
        assert app.session.step.name == StepName.ENDED
    app.session.close()


@pytest.mark.parametrize("condition", ["ef", "nf"])
async def test_whole_session_by_keys_matches_the_engine(small_config, tmp_path, condition):
    app = LfdApp(
        config=small_config,
        sessions_dir=tmp_path,
        participant=f"W{condition}",
        condition=condition,
        seed=21,
    )
    await play(app, ContinueOnceTeacher(np.random.default_rng(2)))
    path = app.session.path
    result = replay(path)  # the engine alone, same events
    assert result.differences == []
    assert check_protocol(read_log(path)) == []
    events = read_log(path).events
    assert events[-1]["type"] == "end" and events[-1]["how"] == "completed"
    assert any(e["type"] == "restart_demo" for e in events)
    steps = collapse(step_names(path))
    head = [
        StepName.STATEMENT,
        StepName.CONSENT,
        StepName.DEMOGRAPHICS,
        StepName.INSTRUCTIONS,
        StepName.PRACTICE,
        StepName.PRACTICE_FEEDBACK,
        StepName.DEMONSTRATION,
        StepName.PERFORMANCE,
    ]
    assert steps[: len(head)] == head
    assert steps[-2:] == [StepName.SURVEY, StepName.DEBRIEF]
    learned = [e for e in events if e["type"] == "learned"]
    assert len(learned) == 3  # max_sets 2, then one more set chosen by key
    assert [(e["choice"], e["set"]) for e in events if e["type"] == "after_task"] == [
        ("continue", 2),
        ("finish", 3),
    ]
    explanations = steps.count(StepName.EXPLANATION)
    if condition == "ef":
        assert explanations == 3  # after every set
        assert steps[steps.index(StepName.PERFORMANCE) + 1] == StepName.EXPLANATION
    else:
        assert explanations == 1  # once, after the final predictions
        assert steps[-3] == StepName.EXPLANATION and steps[-4] == StepName.GOAL_PREDICTION
    phases = [e["phase"] for e in events if e["type"] == "predict_action"]
    assert phases == ["initial"] * 5 + ["final"] * 5


def test_replay_through_app_reproduces_a_session_with_quit_resume_pause_and_abort(
    small_config, tmp_path
):
    sessions = tmp_path / "sessions"
    teacher = BasicTeacher(np.random.default_rng(4))
    session = P.prepare_session(
        small_config, sessions, "R1", "ef", 8, StepName.DEMONSTRATION, teacher=teacher
    )
    session.submit(*teacher.act(session.engine))  # a start, then one move
    session.submit(*teacher.act(session.engine))
    session.submit("quit", {})
    session.close()
    session, _ = Session.resume(sessions, "R1", small_config)  # interrupts the demonstration
    session.submit("note", {"text": "experimenter paused"})
    session.submit("note", {"text": "experimenter resumed"})
    while session.step.name != StepName.ACTION_PREDICTION:
        session.submit(*teacher.act(session.engine))
    session.submit("abort", {"reason": "fire alarm, 10:15"})
    session.close()
    path = session.path
    assert replay(path).differences == []
    assert P.replay_through_app(path) == []


def test_replay_through_app_reports_differences(small_config, tmp_path):
    sessions = tmp_path / "sessions"
    session = P.prepare_session(small_config, sessions, "R2", "nf", 3, StepName.DEMONSTRATION)
    session.submit("note", {"text": "a note no key can make"})
    session.close()
    diffs = P.replay_through_app(session.path)
    assert diffs and "no key" in diffs[0].replace("not made by any key", "no key")


async def test_replay_in_app_plays_the_log_and_writes_nothing(small_config, tmp_path):
    sessions = tmp_path / "sessions"
    session = P.prepare_session(small_config, sessions, "R3", "ef", 6, StepName.ACTION_PREDICTION)
    session.close()
    before = sorted(p.name for p in sessions.iterdir())

    app = make_replay_app(session.path, speed=1000.0, animation="none")
    player = app.replay
    async with app.run_test(size=(80, 24)) as pilot:
        await P.settle(pilot, app)
        await P.press_key(pilot, app, "space")  # pause
        assert player.paused
        index = player.index
        await P.press_key(pilot, app, "n")  # one event
        assert player.index == index + 1
        await P.press_key(pilot, app, "space")  # play on to the end
        for _ in range(400):
            if player.done and not app.busy:
                break
            await pilot.pause(0.02)
        assert player.done
        assert app.session.step.name == StepName.ACTION_PREDICTION
        topbar = str(app.screen.query_one("#topbar").render())
        assert "REPLAY" in topbar and app.study_screen.view.title() in topbar
        # The counter counts the log's events (seq), not only the inputs fed.
        keybar = str(app.screen.query_one("#keybar").render())
        last_input = player.inputs[-1]["seq"]
        assert (
            f"event {last_input} of {player.last_seq} (input {len(player.inputs)} of "
            f"{len(player.inputs)})"
            in keybar
            and player.last_seq > len(player.inputs)
        )
        await P.press_key(pilot, app, "q")
    assert player.index == len(player.inputs)
    assert sorted(p.name for p in sessions.iterdir()) == before
