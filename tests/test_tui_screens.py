"""Pilot tests of every screen of the app at 80 x 24: what it shows, and which keys do what.

Sessions are brought to the screen under test by a simulated teacher through the engine
(`prepare_session`); the screen itself is then driven by keys only.
"""

from __future__ import annotations

import asyncio
import dataclasses
import io
from contextlib import asynccontextmanager

import pytest
from rich.console import Console
from rich.text import Text

from helpers import SMALL_STUDY
from lfdtui.store.log import RESERVED_KEYS
from lfdtui.store.log_reader import read_log
from lfdtui.study.config import study_from_text
from lfdtui.study.vocab import INPUT_EVENTS, StepName
from lfdtui.tui.app import PAUSE_NOTE, RESUME_NOTE, LfdApp
from lfdtui.tui.pilot import key_event, prepare_session, press_event, press_key, settle
from lfdtui.tui.screens.demo import DemoView
from lfdtui.tui.screens.modals import (
    AbortReasonScreen,
    ConfirmScreen,
    ExperimenterScreen,
    HelpScreen,
    PausedScreen,
)
from lfdtui.tui.widgets.text import Scroll


def screen_text(app) -> str:
    """Everything on the screen as plain text (the top bar, the view, the message, the keys)."""
    screen = app.screen
    lines = []
    for widget in screen.query("Static"):
        if widget.display and widget.region.height:
            content = widget.content
            if isinstance(content, (str, Text)):
                lines.append(str(widget.render()))
            else:  # a renderable (a wrapped text, a table), unwrapped: one line per line
                console = Console(width=400, file=io.StringIO(), record=True, color_system=None)
                console.print(content)
                lines.append(console.export_text().rstrip("\n"))
    return "\n".join(lines)


def events_of(session) -> list[dict]:
    return read_log(session.path).events


def inputs_of(session) -> list[tuple[str, dict]]:
    keep = INPUT_EVENTS
    return [
        (e["type"], {k: v for k, v in e.items() if k not in RESERVED_KEYS})
        for e in events_of(session)
        if e["type"] in keep
    ]


def app_at(config, tmp_path, step, occurrence=1, condition="ef", seed=3, **kwargs):
    session = prepare_session(config, tmp_path, "S1", condition, seed, step, occurrence)
    return LfdApp(session, **kwargs), session


@asynccontextmanager
async def screen_at(config, tmp_path, step, occurrence=1, condition="ef", seed=3, **kwargs):
    """(app, session, pilot) with the app at 80 x 24 on `step` and settled; the session is
    closed when the app has stopped."""
    app, session = app_at(config, tmp_path, step, occurrence, condition, seed, **kwargs)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        yield app, session, pilot
    session.close()


# ------------------------------------------------------------------ start of a session
async def test_participant_screen_validates_and_refuses_existing_ids(small_config, tmp_path):
    prepare_session(small_config, tmp_path, "P07", "ef", 1, StepName.CONSENT).close()
    app = LfdApp(config=small_config, sessions_dir=tmp_path, condition="nf", seed=4)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        assert "participant ID" in screen_text(app)
        for key in "bad/id":
            await press_key(pilot, app, key)
        await press_key(pilot, app, "enter")
        assert app.session is None
        assert "contains '/'" in screen_text(app)
        for _ in range(6):
            await press_key(pilot, app, "backspace")
        for key in "P07":
            await press_key(pilot, app, key)
        await press_key(pilot, app, "enter")
        assert app.session is None
        assert f"lfdtui resume --sessions {tmp_path} P07" in screen_text(app)
        for _ in range(3):
            await press_key(pilot, app, "backspace")
        for key in "P08":
            await press_key(pilot, app, key)
        await press_key(pilot, app, "enter")
        assert app.session is not None and app.session.participant == "P08"
        assert app.session.header["terminal_size"] == [80, 24]
        assert app.session.header["condition"] == "nf"
        assert app.session.step.name == StepName.STATEMENT
        app.session.close()


async def test_statement_consent_and_declining_asks_first(small_config, tmp_path):
    app = LfdApp(
        config=small_config, sessions_dir=tmp_path, participant="C1", condition="ef", seed=1
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        assert "Explanatory statement" in screen_text(app)
        await press_key(pilot, app, "down")  # scrolls, does not continue
        assert app.session.step.name == StepName.STATEMENT
        await press_key(pilot, app, "home")  # Home scrolls back to the top
        assert app.study_screen.view.query_one(Scroll).scroll_y == 0
        assert "Enter more below" in screen_text(app)
        # The statement does not fit 80 x 24: Enter shows the next part until every
        # line was on screen ("What we record" and the contacts are at the end).
        presses, screens = 0, []
        while app.session.step.name == StepName.STATEMENT and presses < 10:
            await press_key(pilot, app, "enter")
            presses += 1
            screens.append(screen_text(app))
        assert presses >= 2 and app.session.step.name == StepName.CONSENT
        assert "Enter continue" in screens[-2]  # the last part: now Enter goes on
        assert any(
            "What we record" in text and "Concerns about the conduct" in text
            for text in screens[:-1]
        )
        await press_key(pilot, app, "n")
        assert isinstance(app.screen, ConfirmScreen)
        await press_key(pilot, app, "escape")  # Escape only closes the dialog
        assert app.session.step.name == StepName.CONSENT and not isinstance(
            app.screen, ConfirmScreen
        )
        await press_key(pilot, app, "n")
        await press_key(pilot, app, "y")
        assert app.session.step.name == StepName.ENDED
        assert "chose not to take part" in screen_text(app)
    app.session.close()
    assert [t for t, _ in inputs_of(app.session)] == ["continue", "consent"]
    assert inputs_of(app.session)[0][1] == {"step": "statement", "shown_in_full": True}
    assert inputs_of(app.session)[1][1] == {"agree": False, "shown_in_full": True}


async def test_demographics_need_every_answer(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMOGRAPHICS) as (app, session, pilot):
        text = screen_text(app)
        assert "robotics" in text and "None at all" in text and "Expert" in text
        await press_key(pilot, app, "6")
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.DEMOGRAPHICS
        assert "answer question 2" in screen_text(app)
        await press_key(pilot, app, "right")  # no answer yet: right starts at 4
        await press_key(pilot, app, "right")
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.INSTRUCTIONS
    assert inputs_of(session)[-1] == (
        "demographics",
        {"answers": {"robotics_experience": 6, "ml_experience": 5}},
    )


async def test_instructions_page_back_and_forward_legend_and_example(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.INSTRUCTIONS) as (app, session, pilot):
        text = screen_text(app)
        assert "page 1 of 6" in text and "Legend" in text and "Worked example" in text
        for meaning in ("preferred goal", "non-preferred goal", "wall", "the robot", "cursor"):
            assert meaning in text
        await press_key(pilot, app, "enter")
        await press_key(pilot, app, "enter")
        assert session.step.info.page == 3
        await press_key(pilot, app, "left")
        await press_key(pilot, app, "left")
        assert "page 1 of 6" in screen_text(app) and session.step.info.page == 3
        await press_key(pilot, app, "enter")  # view only: back to page 2
        assert session.step.info.page == 3
        await press_key(pilot, app, "enter")
        await press_key(pilot, app, "enter")  # the engine's page 3 -> 4
        assert session.step.info.page == 4


# ---------------------------------------------------------------------- demonstrations
async def test_practice_is_labelled_and_refuses_goal_start(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.PRACTICE) as (app, session, pilot):
        assert "PRACTICE" in screen_text(app)
        view = app.study_screen.view
        practice_map = session.engine.practice_world.map
        goal = practice_map.cell(practice_map.preferred[0])
        await press_event(pilot, app, "choose_start", {"cell": list(goal)})
        assert session.engine.demo.start is None
        assert "is a goal" in screen_text(app)
        assert view.cursor == goal


async def test_demonstration_shows_budget_progress_slips_and_restart(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION, seed=11) as (
        app,
        session,
        pilot,
    ):
        engine = session.engine
        text = screen_text(app)
        assert "Demonstration 1 of 2" in text and "set 1" in text
        assert "Choose a start cell" in text and "If you start here" in text
        view = app.study_screen.view
        slipped = None
        for i in range(200):  # until a slip shows (the draws are seeded)
            if engine.demo.start is None:
                await press_key(pilot, app, "enter")
                budget = engine.demo.budget
                text = screen_text(app)
                assert f"Moves used: 0 / {budget.moves}" in text
                assert "within budget: " + ("yes" if budget.target == "preferred" else "no") in text
                continue
            await press_key(pilot, app, "left" if i % 2 else "right")
            move = [e for e in events_of(session) if e["type"] == "move"][-1]
            if move["slipped"]:
                slipped = move
                break
        assert slipped is not None
        assert f"slipped {slipped['actual']} (you pressed {slipped['action']})" in screen_text(app)
        if engine.demo.start is None:  # the slip ended it: start another one
            await press_key(pilot, app, "enter")
            await press_key(pilot, app, "left")
        start = engine.world.map.cell(engine.demo.start)
        assert f"Moves used: {engine.demo.moves_used} / " in screen_text(app)
        await press_key(pilot, app, "r")
        assert isinstance(app.screen, ConfirmScreen)
        await press_key(pilot, app, "y")
        assert engine.demo.start is None
        assert "does not count" in screen_text(app)
        assert tuple(view.cursor) == start
    ends = [e for e in events_of(session) if e["type"] == "demo_end"]
    assert ends[-1]["reason"] == "abandoned" and not ends[-1]["valid"]


async def test_budget_running_out_is_explained(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION, seed=5) as (
        app,
        session,
        pilot,
    ):
        engine = session.engine
        for i in range(300):  # back and forth, until a demonstration runs out of moves
            if engine.demo.start is None:
                ends = [e for e in events_of(session) if e["type"] == "demo_end"]
                if ends and ends[-1]["reason"] == "budget":
                    break
                await press_key(pilot, app, "enter")
                continue
            await press_key(pilot, app, "left" if i % 2 == 0 else "right")
        ends = [e for e in events_of(session) if e["type"] == "demo_end"]
        assert ends[-1]["reason"] == "budget"
        text = screen_text(app)
        assert f"budget of {ends[-1]['budget']} moves ran out" in text
        assert "does not count" in text and "Choose a start cell" in text


async def test_learning_runs_in_a_worker_and_shows_performance(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION, occurrence=2, seed=3) as (
        app,
        session,
        pilot,
    ):
        engine = session.engine
        assert session.step.info.demo == 2
        import numpy as np

        from lfdtui.sim.teachers import BasicTeacher

        teacher = BasicTeacher(np.random.default_rng(0))
        saw_busy = False
        while session.step.name == StepName.DEMONSTRATION:
            event_type, data = teacher.act(engine)
            await press_event(pilot, app, event_type, data)
            saw_busy = saw_busy or app._may_learn("move")
        assert session.step.name == StepName.PERFORMANCE
        assert not app.busy
        text = screen_text(app)
        assert "Robot performance after set 1" in text and "%" in text
        learned = [e for e in events_of(session) if e["type"] == "learned"]
        assert len(learned) == 1


async def test_performance_history_over_sets(small_config, tmp_path):
    """min_sets 2, max_sets 3: the choice comes after set 2; continuing starts set 3."""
    config = dataclasses.replace(small_config, max_sets=3)

    async with screen_at(config, tmp_path, StepName.AFTER_TASK) as (app, session, pilot):
        text = screen_text(app)
        assert "teaching task has ended" in text and "set  demonstrations" in text
        await press_key(pilot, app, "enter")
        assert (
            session.step.name == StepName.AFTER_TASK
            and "Press c to keep teaching" in screen_text(app)
        )
        await press_key(pilot, app, "c")
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.DEMONSTRATION and session.step.info.set == 3


# ------------------------------------------------------------------------ explanation
async def test_explanation_keys_and_all_must_be_seen(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.EXPLANATION) as (app, session, pilot):
        view = app.study_screen.view
        count = len(view.trajectories)
        assert count >= 1
        assert f"Trajectory 1 of {count}" in screen_text(app)
        assert "SUCCESSFUL" in screen_text(app)  # or UNSUCCESSFUL; both contain it
        if count > 1:
            await press_key(pilot, app, "enter")
            assert session.step.name == StepName.EXPLANATION
            assert "watch every trajectory to its end first" in screen_text(app)
            await press_key(pilot, app, "n")
            assert view.index == 1 and f"Trajectory 2 of {count}" in screen_text(app)
            await press_key(pilot, app, "p")
            assert view.index == 0
        await press_key(pilot, app, "r")
        await press_key(pilot, app, "space")
        assert view.paused
        await press_key(pilot, app, "s")
        for _ in range(count):
            await press_key(pilot, app, "n")
        await press_key(pilot, app, "enter")
        assert session.step.name != StepName.EXPLANATION


async def test_a_trajectory_is_never_skipped_unseen(small_config, tmp_path):
    """With the animation on, pressing n past trajectories (or the automatic
    advance) never counts one as seen; only one drawn to its end (played or stepped) does."""
    app, session = app_at(
        small_config, tmp_path, StepName.EXPLANATION, animation="full", occurrence=1, seed=5
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        view = app.study_screen.view
        count = len(view.trajectories)
        assert count >= 3
        assert all(len(t["states"]) > 2 for t in view.trajectories)
        for _ in range(count - 1):  # n four times within a moment
            await press_key(pilot, app, "n")
        assert view.index == count - 1 and view.seen == set()
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.EXPLANATION
        assert "not yet: 1, 2, 3" in screen_text(app)
        assert f"{count} not seen to the end yet" in screen_text(app)
        # Stepping through the current one (s pauses) makes it seen, and only it.
        for _ in range(view.moves):
            await press_key(pilot, app, "s")
        assert view.seen == {count - 1}
        # Played to its end, the automatic advance goes to one NOT yet seen (the first).
        await press_key(pilot, app, "space")  # resume the animation
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 30
        while view.index == count - 1 and loop.time() < deadline:
            await pilot.pause(0.1)
        assert view.index == 0 and 0 not in view.seen
        while view.seen != set(range(count)):  # step through the rest
            await press_key(pilot, app, "s")
            if view.frame == view.moves:
                await press_key(pilot, app, "n")
        assert "not yet" not in screen_text(app)  # the stale warning is gone
        await press_key(pilot, app, "enter")
        assert session.step.name != StepName.EXPLANATION
    session.close()


async def test_explanation_animates_when_animation_is_full(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.EXPLANATION, animation="full") as (
        app,
        session,
        pilot,
    ):
        view = app.study_screen.view
        longest = max(
            range(len(view.trajectories)), key=lambda i: len(view.trajectories[i]["states"])
        )
        view._show(longest)
        assert view.frame == 0 and view.moves > 0
        for _ in range(200):  # the first frame, within 10 s
            if view.frame >= 1:
                break
            await pilot.pause(0.05)
        assert view.frame >= 1
        await press_key(pilot, app, "space")
        assert view.paused and view._timer is None  # paused: no next frame is scheduled


async def test_practice_feedback_is_not_your_robot(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.PRACTICE_FEEDBACK) as (
        app,
        session,
        pilot,
    ):
        text = screen_text(app)
        assert "not your robot" in text and "PRACTICE FEEDBACK" in text


# ------------------------------------------------------------------------ predictions
async def test_action_prediction(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.ACTION_PREDICTION) as (
        app,
        session,
        pilot,
    ):
        info = session.step.info
        assert f"Action prediction 1 of {info.count}" in screen_text(app)
        grid = app.screen.query_one("#grid")
        cell = tuple(info.cell)
        assert grid.cell_at(cell) == (app.glyphs.target, "target")
        await press_key(pilot, app, "5")  # no direction yet
        assert session.step.info.index == 1 and "First answer" in screen_text(app)
        await press_key(pilot, app, "a")  # WASD alias: left
        assert grid.cell_at(cell)[0] == app.glyphs.arrow("left")
        await press_key(pilot, app, "down")  # changed mind
        await press_key(pilot, app, "6")
        assert session.step.info.index == 2
    answer = [e for e in events_of(session) if e["type"] == "predict_action"][-1]
    assert (answer["action"], answer["certainty"], answer["index"]) == ("down", 6, 1)


async def test_goal_prediction(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.GOAL_PREDICTION) as (app, session, pilot):
        assert "Goal prediction 1 of" in screen_text(app)
        await press_key(pilot, app, "x")
        assert "no goal" in screen_text(app)
        await press_key(pilot, app, "n")
        await press_key(pilot, app, "3")
        assert session.step.info.index == 2
        await press_key(pilot, app, "p")
        await press_key(pilot, app, "7")
    answers = [
        (e["goal"], e["certainty"]) for e in events_of(session) if e["type"] == "predict_goal"
    ]
    assert answers == [("non_preferred", 3), ("preferred", 7)]


# ------------------------------------------------------------------- survey and the end
async def test_survey_hides_the_reverse_scale_and_takes_free_text(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.SURVEY) as (app, session, pilot):
        text = screen_text(app)
        # Q4 is reverse-scored in the analysis; the participant only sees its own labels.
        assert "reverse" not in text and "Very high: extremely demanding" in text
        for key in "5672":
            await press_key(pilot, app, key)
        for key in "ok [R] ":
            await press_key(pilot, app, key)
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.DEBRIEF
        assert "Thank you" in screen_text(app)
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.ENDED and "complete" in screen_text(app)
        await press_key(pilot, app, "enter")
    survey = [e for e in events_of(session) if e["type"] == "survey"][0]
    assert survey["answers"] == {"q1": 5, "q2": 6, "q3": 7, "q4": 2}
    assert survey["feedback"] == "ok [R] "


# ---------------------------------------------------------- help, quitting, experimenter
async def test_help_lists_the_keys_of_the_screen(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        await press_key(pilot, app, "question_mark")
        assert isinstance(app.screen, HelpScreen)
        text = screen_text(app)
        assert "start again" in text and "ctrl+q" in text and "ctrl+e" in text
        await press_key(pilot, app, "enter")  # closes help, nothing else
        assert app.screen is app.study_screen and session.engine.demo.start is None


@pytest.mark.parametrize("key", ["ctrl+q", "ctrl+c"])
async def test_quit_asks_and_keeps_the_session_resumable(small_config, tmp_path, key):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        await press_key(pilot, app, key)
        assert isinstance(app.screen, ConfirmScreen)
        assert f"lfdtui resume --sessions {tmp_path} S1" in screen_text(app)
        await press_key(pilot, app, "n")
        assert app.is_running and app.screen is app.study_screen
        await press_key(pilot, app, key)
        await press_key(pilot, app, "y")
    assert app.quit_done
    session.close()
    events = events_of(session)
    assert [e["type"] for e in events[-2:]] == ["quit", "end"] and events[-1]["how"] == "quit"


async def test_experimenter_pause_resume_and_abort(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.PRACTICE) as (app, session, pilot):
        await press_key(pilot, app, "ctrl+e")
        assert isinstance(app.screen, ExperimenterScreen)
        await press_key(pilot, app, "escape")  # back, nothing logged
        assert app.screen is app.study_screen
        await press_key(pilot, app, "ctrl+e")
        await press_key(pilot, app, "p")
        assert isinstance(app.screen, ConfirmScreen)  # confirmed, as the abort is
        assert "Pause the session?" in screen_text(app)
        await press_key(pilot, app, "n")  # back: nothing logged
        assert app.screen is app.study_screen
        assert not any(e.get("text") == "experimenter paused" for e in events_of(session))
        await press_key(pilot, app, "ctrl+e")
        await press_key(pilot, app, "p")
        await press_key(pilot, app, "y")
        assert isinstance(app.screen, PausedScreen)
        assert "Paused by the experimenter" in screen_text(app)
        await press_key(pilot, app, "enter")  # the participant cannot leave it
        await press_key(pilot, app, "y")
        assert isinstance(app.screen, PausedScreen)
        await press_key(pilot, app, "ctrl+e")
        assert app.screen is app.study_screen
        await press_key(pilot, app, "ctrl+e")
        await press_key(pilot, app, "a")
        assert isinstance(app.screen, AbortReasonScreen)
        await press_key(pilot, app, "enter")  # a reason is needed
        assert isinstance(app.screen, AbortReasonScreen)
        for key in "fire alarm":
            await press_key(pilot, app, key)
        await press_key(pilot, app, "enter")
        assert isinstance(app.screen, ConfirmScreen)
        await press_key(pilot, app, "y")
        assert session.step.name == StepName.ENDED
        assert "ended by the experimenter" in screen_text(app)
    tail = [
        (e["type"], e.get("text") or e.get("reason") or e.get("how"))
        for e in events_of(session)[-5:]
    ]
    assert tail[-4:] == [
        ("note", PAUSE_NOTE),
        ("note", RESUME_NOTE),
        ("abort", "fire alarm"),
        ("end", "aborted"),
    ]


# ---------------------------------------------------------------------- terminal size
async def test_small_terminal_shows_enlarge_panel(small_config, tmp_path):
    app, session = app_at(small_config, tmp_path, StepName.DEMONSTRATION)
    async with app.run_test(size=(60, 20)) as pilot:
        await settle(pilot, app)
        text = screen_text(app)
        assert "Please enlarge the terminal to at least 80 x 24" in text
        assert "It is 60 x 20 now" in text
        assert (
            not app.screen.query_one("#view-host").display
            or app.screen.query_one("#view-host").region.height == 0
        )
        await press_key(pilot, app, "enter")  # ignored while too small
        assert session.engine.demo.start is None
        await pilot.resize_terminal(80, 24)
        await settle(pilot, app)
        assert "Please enlarge" not in screen_text(app)
        await press_key(pilot, app, "enter")
        assert session.engine.demo.start is not None
    session.close()


async def test_large_map_scrolls_to_keep_the_cursor_and_robot_in_view(tmp_path):
    config = study_from_text(SMALL_STUDY + '\n[world]\nmap = "large48"\n')

    async with screen_at(config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        grid = app.screen.query_one("#grid")
        view = app.study_screen.view
        for key in ["down"] * 30 + ["right"] * 30:
            await press_key(pilot, app, key)
            row0, col0, rows, cols = grid.window
            r, c = view.cursor
            assert row0 <= r < row0 + rows and col0 <= c < col0 + cols
        assert rows < 48 and grid.window[0] > 0
        shown = [grid.render_line(y).text for y in range(grid.size.height)]
        assert any(app.glyphs.cursor in line for line in shown)


async def test_a_slow_move_shows_the_spinner_and_keeps_the_keys_typed_meanwhile(
    small_config, tmp_path, monkeypatch
):
    """A move of a set's last demonstration runs off the UI thread: while it takes its time
    the spinner shows, and a key typed meanwhile is not lost: it is handled after the move."""
    import time as _time

    import lfdtui.tui.app as app_module

    monkeypatch.setattr(app_module, "BUSY_DELAY", 0.05)

    app, session = app_at(small_config, tmp_path, StepName.DEMONSTRATION, occurrence=2, seed=3)
    real_submit = session.submit

    def slow_submit(event_type, data=None, before_learning=None):
        if event_type == "move":
            _time.sleep(0.6)  # a move that takes its time, in the worker thread
        return real_submit(event_type, data, before_learning)

    session.submit = slow_submit
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "enter")
        event = key_event("up")  # posted, not awaited to the end
        event.set_sender(app)
        app.post_message(event)
        for _ in range(3):
            await pilot.pause(0)
        assert app.busy
        busy = app.screen.query_one("#busy")
        for _ in range(200):  # shown after BUSY_DELAY, within 10 s
            if busy.display:
                break
            await pilot.pause(0.05)
        assert busy.display and "learning" in str(busy.render())
        extra = key_event("down")
        extra.set_sender(app)
        app.post_message(extra)  # kept while the move is processed
        await pilot.pause(0)
        for _ in range(100):
            await app.wait_idle()
            await settle(pilot, app)
            if not app.busy:
                break
        assert not app.busy and not app.screen.query_one("#busy").display
        moved = [e["action"] for e in events_of(session) if e["type"] == "move"]
        assert moved[-2:] == ["up", "down"]
    session.close()


async def _step_into_the_preferred_goal(pilot, app, session) -> tuple[int, int]:
    """Start next to the preferred goal and press the one key into it (the set's last move);
    returns the goal's cell."""
    world = session.engine.world
    goal = world.map.cell(int(world.map.preferred[0]))
    start = next(
        world.map.cell(int(s))
        for s in world.start_states
        if abs(world.map.cell(int(s))[0] - goal[0]) + abs(world.map.cell(int(s))[1] - goal[1]) == 1
    )
    await press_event(pilot, app, "choose_start", {"cell": list(start)})
    way = {(-1, 0): "up", (1, 0): "down", (0, -1): "left", (0, 1): "right"}[
        (goal[0] - start[0], goal[1] - start[1])
    ]
    key = key_event(way)
    key.set_sender(app)
    app.post_message(key)
    return goal


async def test_the_move_that_completes_a_set_is_drawn_while_the_robot_learns(
    small_config, tmp_path, monkeypatch
):
    """The robot learns slowly: the move that completed the set, and that it counts, are on
    screen while the spinner shows; a key typed while the robot learns is dropped."""
    import time as _time

    import lfdtui.tui.app as app_module
    from lfdtui.learn import maxent

    monkeypatch.setattr(app_module, "BUSY_DELAY", 0.05)
    fit = maxent.MaxEntIRL.fit

    def slow_fit(self, world, demos):
        _time.sleep(1.0)
        return fit(self, world, demos)

    monkeypatch.setattr(maxent.MaxEntIRL, "fit", slow_fit)

    app, session = app_at(
        small_config, tmp_path, StepName.DEMONSTRATION, occurrence=2, seed=3, final_hold=0.0
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        goal = await _step_into_the_preferred_goal(pilot, app, session)
        for _ in range(100):  # until the end is drawn (or learnt)
            await pilot.pause(0.05)
            text = screen_text(app)
            if "counts" in text or not app.busy:
                break
        assert app.busy and app._learning  # the robot is learning now
        assert "this demonstration counts (2 of 2 in this set)" in text, text
        assert "Moves used: 1 /" in text
        assert "Set 1 · demonstration 2 of 2" in text and "Valid demonstrations so far: 2" in text
        grid = app.study_screen.view.query_one("#grid")
        assert grid.cell_at(tuple(goal))[1] == "robot"
        extra = key_event("enter")  # typed at the spinner: dropped
        extra.set_sender(app)
        app.post_message(extra)
        await pilot.pause(0)
        await app.wait_idle()
        await settle(pilot, app)
        assert session.step.name == StepName.PERFORMANCE
        assert [e["type"] for e in events_of(session)][-3:] == ["demo_end", "learned", "step"]
    session.close()


async def test_no_command_palette_and_escape_does_nothing(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        assert LfdApp.ENABLE_COMMAND_PALETTE is False
        await press_key(pilot, app, "enter")
        seq = session.writer.seq
        for key in ("ctrl+p", "escape", "escape"):
            await press_key(pilot, app, key)
        assert app.screen is app.study_screen and session.writer.seq == seq
        assert session.engine.demo.start is not None


async def test_keys_typed_ahead_of_a_step_change_apply_in_order(small_config, tmp_path):
    """A burst of keys (a slow SSH link delivers them at once) acts like the same keys typed
    slowly: each goes to the screen that is current when its turn comes."""
    app = LfdApp(
        config=small_config, sessions_dir=tmp_path, participant="B1", condition="ef", seed=1
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        # The statement does not fit 80 x 24: its first Enter shows the rest of it.
        for key in ["enter", "enter", "y", "3", "5", "enter", "enter", "enter", "enter"]:
            event = key_event(key)
            event.set_sender(app)
            app.post_message(event)
        for _ in range(10):
            await settle(pilot, app)
        assert app.session.step.name == StepName.INSTRUCTIONS
        assert app.session.step.info.page == 4
        assert app.study_screen.view.has_focus
    app.session.close()
    kinds = [t for t, _ in inputs_of(app.session)]
    assert kinds == ["continue", "consent", "demographics", "continue", "continue", "continue"]
    assert inputs_of(app.session)[2][1]["answers"] == {"robotics_experience": 3, "ml_experience": 5}


async def test_participant_texts_are_never_markup(tmp_path):
    config = study_from_text(
        SMALL_STUDY + '\n[texts]\nconsent = "Agree? [b]not bold[/b] [R] [/]"\n'
    )

    async with screen_at(config, tmp_path, StepName.CONSENT) as (app, session, pilot):
        assert "Agree? [b]not bold[/b] [R] [/]" in screen_text(app)


# ------------------------------------------------------------------ what is shown
async def test_the_last_move_of_a_set_and_its_outcome_stay_visible(small_config, tmp_path):
    """The move that completes a set (and the practice) is drawn, with 'counts 2
    of 2', before the performance screen replaces the demonstration screen."""
    app, session = app_at(
        small_config, tmp_path, StepName.DEMONSTRATION, occurrence=2, seed=3, final_hold=3.0
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        goal = await _step_into_the_preferred_goal(pilot, app, session)
        for _ in range(200):  # until learning is done
            await pilot.pause(0.05)
            if app._hold_worker is not None:
                break
        assert session.step.name == StepName.PERFORMANCE and app.busy  # held, not yet shown
        assert not app.study_screen.query_one("#busy").display  # the spinner is gone
        text = screen_text(app)
        assert "this demonstration counts (2 of 2 in this set)" in text, text
        assert "Moves used: 1 /" in text
        grid = app.study_screen.view.query_one("#grid")
        assert grid.cell_at(tuple(goal))[1] == "robot"  # drawn where it ended
        enter = key_event("enter")  # ignored while held
        enter.set_sender(app)
        app.post_message(enter)
        await pilot.pause(0.1)
        assert isinstance(app.study_screen.view, DemoView)
        await app.wait_idle()
        await settle(pilot, app)
        assert type(app.study_screen.view).__name__ == "PerformanceView"
        assert session.step.name == StepName.PERFORMANCE
    session.close()


async def test_transition_lines_into_set_1_and_back_to_teaching(small_config, tmp_path):
    """One line from the study's texts as the real task starts after the practice,
    and as teaching goes on after the first predictions."""
    async with screen_at(small_config, tmp_path, StepName.PRACTICE_FEEDBACK) as (
        app,
        session,
        pilot,
    ):
        await press_event(pilot, app, "continue", {})
        assert session.step.name == StepName.DEMONSTRATION
        assert "Now the real task" in str(app.study_screen.query_one("#message").render())
    app2, session2 = app_at(small_config, tmp_path / "b", StepName.GOAL_PREDICTION, seed=4)
    async with app2.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app2)
        while session2.step.name == StepName.GOAL_PREDICTION:
            await press_event(pilot, app2, "predict_goal", {"goal": "none", "certainty": 4})
        assert session2.step.name == StepName.DEMONSTRATION and session2.step.info.set == 2
        assert "Back to teaching" in str(app2.study_screen.query_one("#message").render())
    session2.close()


async def test_no_stale_messages_internal_wording_or_foreign_keys(small_config, tmp_path):
    """A 'please answer' warning goes once answered; a wall start is said in the
    participant's words; a dialog's footer does not show the keys of the screen below."""
    async with screen_at(small_config, tmp_path, StepName.DEMOGRAPHICS) as (app, session, pilot):
        await press_key(pilot, app, "6")
        await press_key(pilot, app, "enter")
        assert "answer question 2" in screen_text(app)
        await press_key(pilot, app, "3")
        assert "answer question 2" not in screen_text(app)
        await press_key(pilot, app, "question_mark")
        assert "keys: see the dialog" in str(app.study_screen.query_one("#keybar").render())
        await press_key(pilot, app, "x")
        assert "1-7 or ←→ answer" in str(app.study_screen.query_one("#keybar").render())
    app2, session2 = app_at(small_config, tmp_path / "w", StepName.DEMONSTRATION)
    async with app2.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app2)
        view = app2.study_screen.view
        wall = next(
            (r, c)
            for r in range(view.world.map.shape[0])
            for c in range(view.world.map.shape[1])
            if view.world.map.text.splitlines()[r][c] == "#"
        )
        view.cursor = wall
        seq = session2.writer.seq
        await press_key(pilot, app2, "enter")
        text = screen_text(app2)
        assert "That cell is a wall" in text and "not a free cell of map" not in text
        assert session2.writer.seq == seq and session2.engine.demo.start is None
    session2.close()


# ------------------------------------------------------------------- what the hints say
def bar_text(app) -> str:
    return str(app.study_screen.query_one("#keybar").render())


def top_text(app) -> str:
    return str(app.study_screen.query_one("#topbar").render())


async def test_welcome_offers_no_help_key_while_question_mark_types_into_the_id(
    small_config, tmp_path
):
    app = LfdApp(config=small_config, sessions_dir=tmp_path, condition="ef", seed=1)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        assert "? help" not in bar_text(app) and "? help" not in top_text(app)
        assert "Enter start" in bar_text(app) and "ctrl+q quit" in bar_text(app)
        await press_key(pilot, app, "question_mark")
        assert app.screen is app.study_screen  # no help: the ? went into the id
        assert app.study_screen.query_one("#participant-id").value == "?"


async def test_the_scroll_key_is_offered_only_when_there_is_something_to_scroll(
    small_config, tmp_path
):
    async with screen_at(small_config, tmp_path, StepName.CONSENT) as (app, session, pilot):
        assert "y I agree" in bar_text(app) and "scroll" not in bar_text(app)
    async with screen_at(small_config, tmp_path / "s", StepName.STATEMENT) as (app, session, pilot):
        assert "↑↓ scroll" in bar_text(app) and "Enter more below" in bar_text(app)


async def test_the_enter_key_is_not_offered_before_the_text_is_laid_out(small_config, tmp_path):
    """A text screen just mounted has no size yet: its key bar must not say 'more below'
    over a text that fits (nor 'continue' over one that may not)."""
    from lfdtui.tui.screens.base import Scene
    from lfdtui.tui.screens.steps import PerformanceView

    async with screen_at(small_config, tmp_path, StepName.PERFORMANCE) as (app, session, pilot):
        assert "Enter continue" in bar_text(app)
        engine = session.engine
        app.study_screen.set_view(PerformanceView(session.step, [], Scene(*engine.demo_world())))
        assert "more below" not in bar_text(app) and "continue" not in bar_text(app)
        await settle(pilot, app)
        assert "Enter continue" in bar_text(app)


async def test_replay_while_paused_plays_the_trajectory_again(small_config, tmp_path):
    config = dataclasses.replace(small_config, animation="full")
    async with screen_at(config, tmp_path, StepName.EXPLANATION) as (app, session, pilot):
        view = app.study_screen.view
        await press_key(pilot, app, "space")
        assert view.paused
        await press_key(pilot, app, "r")
        assert not view.paused and view.frame == 0
        for _ in range(40):
            await pilot.pause(0.1)
            if view.frame > 0:
                break
        assert view.frame > 0 and "playing" in screen_text(app)


@pytest.mark.parametrize(
    "step,wanted",
    [
        (StepName.DEMOGRAPHICS, ("1-7 or left/right answer", "up/down question")),
        (StepName.AFTER_TASK, ("up/down choose", "c keep teaching", "f finish")),
    ],
)
async def test_ascii_key_bars_keep_every_key(small_config, tmp_path, step, wanted):
    config = dataclasses.replace(small_config, max_sets=3)  # the choice after set 2
    async with screen_at(config, tmp_path, step, ascii_only=True) as (app, session, pilot):
        bar = bar_text(app)
        for hint in wanted:
            assert hint in bar, bar
        assert bar.endswith("ctrl+q quit")


async def test_the_after_task_choice_says_what_each_choice_does(small_config, tmp_path):
    config = dataclasses.replace(small_config, max_sets=3)  # the choice after set 2
    async with screen_at(config, tmp_path, StepName.AFTER_TASK) as (app, session, pilot):
        text = screen_text(app)
        per_set = small_config.demos_per_set
        assert (
            f"Continue teaching: {per_set} more demonstrations, then the robot learns again" in text
        )
        assert "Finish teaching: the robot stays as it is now, and you go on to the final" in text


async def test_a_text_scroll_bar_has_a_visible_track(small_config, tmp_path):
    async with screen_at(small_config, tmp_path, StepName.STATEMENT) as (app, session, pilot):
        scroll = app.study_screen.view.query_one(Scroll)
        assert scroll.max_scroll_y > 0
        track = scroll.styles.scrollbar_background
        background = app.study_screen.styles.background
        assert track.brightness - background.brightness >= 0.1  # black on near-black was not


# ------------------------------------------------------------- larger terminals, browsers
@pytest.mark.parametrize(
    "size,cell", [((80, 24), (1, 2)), ((137, 38), (3, 6)), ((200, 50), (4, 8))]
)
async def test_the_map_grows_with_the_terminal(small_config, tmp_path, size, cell):
    """The default map (13 x 10) at 80 x 24 keeps its one-row, two-column cells; at a
    browser's 137 x 38 and at 200 x 50 each cell is a block of several rows and columns,
    and the whole map is in view."""
    app, session = app_at(small_config, tmp_path, StepName.DEMONSTRATION)
    async with app.run_test(size=size) as pilot:
        await settle(pilot, app)
        grid = app.study_screen.view.query_one("#grid")
        assert grid.cell_size == cell
        rows, cols = session.engine.world.map.shape
        assert grid.window == (0, 0, rows, cols)
        lines = [grid.render_line(y).text for y in range(grid.size.height)]
        cursor = app.glyphs.cursor
        assert sum(cursor in line for line in lines) == 1  # one glyph per cell
        assert sum(line.count(app.glyphs.free) for line in lines) == sum(
            app.glyphs.free == grid.cell_at((r, c))[0] for r in range(rows) for c in range(cols)
        )
    session.close()


@pytest.mark.parametrize("size", [(137, 38), (200, 50)])
async def test_text_keeps_a_readable_measure_on_a_wide_screen(small_config, tmp_path, size):
    app, session = app_at(small_config, tmp_path, StepName.STATEMENT)
    async with app.run_test(size=size) as pilot:
        await settle(pilot, app)
        text = app.study_screen.view.query_one(".reading-text")
        assert 70 <= text.size.width <= 78
        left = text.region.x
        assert left > 10 and abs(left - (size[0] - text.size.width - left)) <= 4  # centred
    session.close()
