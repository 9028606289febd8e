"""Drive the real app headless with Textual's Pilot, pressing the keys a participant would.

`keys_for_event(app, event)` is the inverse of the views: the keys that make the app submit
a given input event from the state it is in now (a start cell -> cursor arrows and Enter, a
prediction -> arrow or letter and a digit, ...). `replay_through_app(log)` uses it to re-enact
a recorded (or simulated) session through the whole stack, in a temporary sessions folder
with the same participant, condition and seed, and compares the new log with the original
event for event (times aside). `drive_with_teacher` lets a simulated teacher play the app by
keys (the tests use it for whole sessions), and `bench_app` times the app.
"""

from __future__ import annotations

import asyncio
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.learn.maxent import INTERACTIVE_KERNEL
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.store.session import Session, compare, logged_kernel, strip_meta
from lfdtui.study.config import StudyConfig, study_from_text
from lfdtui.study.steps import ItemsInfo
from lfdtui.study.vocab import INPUT_EVENTS, EventType, StepName
from lfdtui.tui.app import PAUSE_NOTE, RESUME_NOTE, LfdApp
from lfdtui.tui.keys import (
    ACTION_KEY,
    CERTAINTY_KEY,
    ENTER,
    EXPERIMENTER_CHOICES,
    EXPERIMENTER_KEY,
    GOAL_KEY,
    QUIT_KEYS,
    YES,
)
from lfdtui.tui.screens.base import StepView
from lfdtui.tui.screens.demo import DemoView
from lfdtui.tui.screens.forms import ScaleFormView
from lfdtui.tui.screens.predict import PredictionView
from lfdtui.tui.screens.steps import AfterTaskView, ConsentView, InstructionsView
from lfdtui.tui.screens.trajectories import TrajectoryView
from lfdtui.tui.textual_private import key_event
from lfdtui.tui.widgets.text import Scroll

AUTOMATIC = ("resumed",)
VIEW_REPORT = "shown_in_full"
"""The field the app adds to a text screen's event (every line was on screen); a log made
without the app (a simulated teacher) has none, so a replay through the app ignores it."""
"""Input events the app's code path submits by itself (a resume logs them)."""


class CannotPress(LfdError):
    """No key sequence of the app produces this event."""


def text_keys(text: str) -> list[str]:
    """Keys that type `text` into an input field (Pilot maps punctuation to key names)."""
    return [ch if ch != " " else "space" for ch in text]


def keys_for_event(app: LfdApp, event_type: str, data: dict) -> list[str]:
    """The keys that make `app`, as it is now, submit (event_type, data).

    A step view's keys come from its key table (`StepView.key_for`); the keys that work
    everywhere and those of the dialogs from `lfdtui.tui.keys`.
    """
    view = app.study_screen.view
    if event_type in VIEW_EVENTS:
        if not isinstance(view, VIEW_EVENTS[event_type]):
            raise CannotPress(f"{event_type} outside the {VIEW_EVENTS[event_type].__name__}")
        return VIEW_KEYS[event_type](view, data)
    if event_type == EventType.QUIT:
        return [QUIT_KEYS[0], YES]
    if event_type == EventType.ABORT:
        return [
            EXPERIMENTER_KEY,
            EXPERIMENTER_CHOICES["abort"],
            *text_keys(data["reason"]),
            ENTER,
            YES,
        ]
    if event_type == EventType.NOTE:
        if data.get("text") == PAUSE_NOTE:
            return [EXPERIMENTER_KEY, EXPERIMENTER_CHOICES["pause"], YES]
        if data.get("text") == RESUME_NOTE:
            return [EXPERIMENTER_KEY]
        raise CannotPress(f"the note {data.get('text')!r} is not made by any key of the app")
    raise CannotPress(f"no key produces the event {event_type!r}")


def _continue_keys(view: StepView, data: dict) -> list[str]:
    if isinstance(view, TrajectoryView):
        return [view.key_for("next")] * max(0, len(view.trajectories) - 1) + [
            view.key_for("continue")
        ]
    if isinstance(view, InstructionsView):
        return [view.key_for("continue")] * (view.step.info.page - view.shown_page + 1)
    return [view.key_for("continue")]


def _form_keys(view: ScaleFormView, data: dict) -> list[str]:
    keys = [view.key_for("question")] * view.selected  # up to the first question
    answers = data.get("answers", {})
    keys += [CERTAINTY_KEY[answers[item["id"]]] for item in view.items]
    feedback = data.get("feedback", "")
    if feedback and not view.feedback_prompt:
        raise CannotPress("the survey has feedback text but the study asks no free-text question")
    if view.feedback_prompt:
        keys += text_keys(feedback)
    return keys + [view.key_for("send")]


def _start_keys(view: DemoView, data: dict) -> list[str]:
    (r0, c0), (r1, c1) = view.cursor, tuple(data["cell"])
    keys = [ACTION_KEY["down" if r1 > r0 else "up"]] * abs(r1 - r0)
    keys += [ACTION_KEY["right" if c1 > c0 else "left"]] * abs(c1 - c0)
    return keys + [view.key_for("start")]


VIEW_EVENTS: dict[str, type[StepView]] = {
    "continue": StepView,
    "consent": ConsentView,
    "demographics": ScaleFormView,
    "survey": ScaleFormView,
    "choose_start": DemoView,
    "move": DemoView,
    "restart_demo": DemoView,
    "predict_action": PredictionView,
    "predict_goal": PredictionView,
    "after_task": AfterTaskView,
}
"""The view each participant event is pressed on."""
VIEW_KEYS: dict[str, Callable[[Any, dict], list[str]]] = {
    "continue": _continue_keys,
    "consent": lambda view, data: (
        [view.key_for("agree")] if data.get("agree") else [view.key_for("decline"), YES]
    ),
    "demographics": _form_keys,
    "survey": _form_keys,
    "choose_start": _start_keys,
    "move": lambda view, data: [ACTION_KEY[data["action"]]],
    "restart_demo": lambda view, data: [view.key_for("restart")] + ([] if view.choosing else [YES]),
    "predict_action": lambda view, data: [
        ACTION_KEY[data["action"]],
        CERTAINTY_KEY[data["certainty"]],
    ],
    "predict_goal": lambda view, data: [GOAL_KEY[data["goal"]], CERTAINTY_KEY[data["certainty"]]],
    "after_task": lambda view, data: [
        view.key_for(f"choose_{data['choice']}"),
        view.key_for("confirm"),
    ],
}
"""The keys of each participant event, from the view's key table."""


async def settle(pilot, app: LfdApp, rounds: int = 3) -> None:
    """Wait until the app has processed everything the last key caused, learning included."""
    for _ in range(rounds):
        await pilot.pause(0)
    while app.busy:
        await app.wait_idle()
        for _ in range(rounds):
            await pilot.pause(0)


async def press_key(pilot, app: LfdApp, key: str) -> None:
    """Press one key the way the terminal driver delivers it, and wait for its effects.

    Like `Pilot.press` without its wait for the CPU to go idle (20 ms or more per key).
    """
    event = key_event(key)
    event.set_sender(app)
    app.post_message(event)
    await settle(pilot, app)


async def press_event(pilot, app: LfdApp, event_type: str, data: dict) -> None:
    """Press the keys of one event and wait until the app has handled them.

    On a text screen that goes on only once the whole text was on screen, Enter is pressed
    first until it was (each press shows the next part), as a reader would.
    """
    if event_type in (EventType.CONTINUE, EventType.CONSENT):
        await read_to_end(pilot, app)
    for key in keys_for_event(app, event_type, data):
        if not app.is_running:
            return
        await press_key(pilot, app, key)
        if isinstance(app.study_screen.view, InstructionsView) and event_type == EventType.CONTINUE:
            await read_to_end(pilot, app)


async def read_to_end(pilot, app: LfdApp) -> None:
    """Press Enter on the current text screen until every line of its text was on screen."""
    view = app.study_screen.view
    if view is None or not view.is_mounted:
        return
    for scroll in view.query(Scroll):
        for _ in range(scroll.unseen_screens()):
            await press_key(pilot, app, "enter")


# ------------------------------------------------------------------------ teachers
async def drive_with_teacher(pilot, app: LfdApp, teacher, max_events: int = 20_000) -> None:
    """Let a simulated teacher (lfdtui.sim.teachers) play the running app by keys to the end."""
    for _ in range(max_events):
        if app.session is None or app.session.step.name == StepName.ENDED:
            return
        session = app.session
        assert isinstance(session, Session), "a teacher drives a live session"
        event_type, data = teacher.act(session.engine)
        seq = session.writer.seq
        await press_event(pilot, app, event_type, data)
        if session.writer.seq == seq:
            raise AssertionError(
                f"pressing the keys for {event_type} {data} logged nothing "
                f"(step {app.session.step.name})"
            )
    raise AssertionError(f"the session did not end within {max_events} events")


def prepare_session(
    config: StudyConfig,
    sessions_dir: Path,
    participant: str,
    condition: str,
    seed: int,
    until: str,
    occurrence: int = 1,
    teacher=None,
    block: int | None = None,
) -> Session:
    """A new session driven by a simulated teacher (events, no app) up to the `occurrence`-th
    time the engine enters step `until`; for tests and screenshots of a given screen. `block`:
    that block of a within design (`condition` then ``auto``)."""
    import numpy as np

    from lfdtui.sim.teachers import BasicTeacher

    teacher = teacher or BasicTeacher(np.random.default_rng([seed, 1]))
    session = Session.start(config, sessions_dir, participant, condition, seed=seed, block=block)
    seen, last = 0, None
    for _ in range(100_000):
        step = session.step
        if step is not last and step.name == until:
            seen += 1
            if seen >= occurrence:
                return session
        last = step
        if step.name == StepName.ENDED:
            break
        session.submit(*teacher.act(session.engine))
    session.close()
    raise LfdError(f"the session never reached step {until!r} (occurrence {occurrence})")


# --------------------------------------------------------------------- replay
def _segments(events: list[dict]) -> list[list[dict]]:
    """The input events of each run of the app: a new run starts at every 'resumed'."""
    runs: list[list[dict]] = [[]]
    previous = None
    for event in events:
        if event["type"] not in INPUT_EVENTS:
            continue
        if event["type"] == EventType.RESUMED:
            runs.append([])
        elif event["type"] == EventType.INTERRUPT_DEMO and previous == EventType.RESUMED:
            pass  # logged by Session.resume itself
        else:
            runs[-1].append(event)
        previous = event["type"]
    return runs


def replay_through_app(log_path: Path, size: tuple[int, int] = (80, 24)) -> list[str]:
    """Re-enact a session log by keys in the real app (headless); return the differences.

    The app runs in a temporary sessions folder with the log's participant, condition and
    seed; a 'resumed' in the log is re-enacted by quitting and resuming like `lfdtui resume`.
    The new log is compared with the original event for event, times aside.
    """
    return asyncio.run(_replay_through_app(Path(log_path), size))


async def _replay_through_app(path: Path, size: tuple[int, int]) -> list[str]:
    log = read_log(path)
    header = log.header
    config = StudyConfig.from_dict(header["study"])
    participant = header["participant"]
    kernel = logged_kernel(log.events)  # fit as the log did (a simulated one: compiled)
    with tempfile.TemporaryDirectory(prefix="lfdtui-replay-") as folder:
        sessions = Path(folder)
        for index, run in enumerate(_segments(log.events)):
            notes: list[str] = []
            if index == 0:
                app = LfdApp(
                    config=config,
                    sessions_dir=sessions,
                    participant=participant,
                    condition=header["condition"],
                    seed=header["seed"],
                    animation="none",
                    final_hold=0.0,
                    kernel=kernel or INTERACTIVE_KERNEL,
                )
            else:
                try:
                    session, notes = Session.resume(sessions, participant, config, kernel=kernel)
                except LfdError as exc:
                    return [f"run {index + 1}: the session cannot be resumed: {exc}"]
                app = LfdApp(session, animation="none", notes=notes, final_hold=0.0)
            problem = None
            async with app.run_test(size=size) as pilot:
                await settle(pilot, app)
                for event in run:
                    if app.session is None:
                        problem = "the app did not start the session"
                        break
                    try:
                        await press_event(pilot, app, event["type"], strip_meta(event))
                    except (CannotPress, KeyError) as exc:
                        problem = f"seq {event['seq']}: {exc}"
                        break
                    if app.return_code is not None or not app.is_running:
                        break
            if app.session is not None:
                app.session.close()
            if problem:
                return [problem]
        files = find_sessions(sessions, participant)
        if not files:
            return ["the app wrote no session log"]
        new_events = read_log(files[-1]).events
    diffs: list[str] = []
    for original, new in zip(log.events, new_events, strict=False):
        if VIEW_REPORT not in original:  # logged without the app (a simulated teacher)
            new = {k: v for k, v in new.items() if k != VIEW_REPORT}
        diffs += compare((original["type"], strip_meta(original)), new, f"seq {original['seq']}")
    if len(new_events) < len(log.events):
        diffs.append(
            f"the app's log ends after {len(new_events)} events; the original has "
            f"{len(log.events)} (next: seq {log.events[len(new_events)]['seq']} "
            f"{log.events[len(new_events)]['type']})"
        )
    elif len(new_events) > len(log.events):
        extra = new_events[len(log.events)]
        diffs.append(
            f"the app's log has {len(new_events) - len(log.events)} more events than "
            f"the original (first: {extra['type']})"
        )
    return diffs


# ---------------------------------------------------------------------- benchmark
BENCH_STUDY = """
[world]
map = "open"
[demonstrations]
per_set = 1000
"""


async def timed_press(pilot, app: LfdApp, key: str) -> float:
    """Seconds from a key event arriving to the screen being updated.

    The key is posted as the terminal driver posts it; then every message it causes is
    processed and the screen's pending update is drawn (`Pilot.pause(0)`, twice: the second
    round catches what the first one queued). Textual's idle waits in `Pilot.press` are not
    counted.
    """
    started = time.perf_counter()
    event = key_event(key)
    event.set_sender(app)
    app.post_message(event)
    await pilot.pause(0)
    await pilot.pause(0)
    return time.perf_counter() - started


def bench_app(moves: int = 200, size: tuple[int, int] = (80, 24)) -> dict[str, Any]:
    """Time the app through Pilot: start to first screen, and key press to screen updated
    on the demonstration screen (median and 95th percentile over `moves` moves)."""
    return asyncio.run(_bench_app(moves, size))


async def _bench_app(moves: int, size: tuple[int, int]) -> dict[str, Any]:
    config = study_from_text(BENCH_STUDY)
    with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as folder:
        started = time.perf_counter()
        app = LfdApp(
            config=config,
            sessions_dir=Path(folder),
            participant="bench",
            condition="ef",
            seed=0,
            animation="none",
            final_hold=0.0,
        )
        async with app.run_test(size=size) as pilot:
            await pilot.pause()
            first_screen = time.perf_counter() - started
            assert app.session is not None, "the app started its session"
            engine = app.session.engine
            # Into the first demonstration the quickest way (events, not timed).
            while app.session.step.name != StepName.DEMONSTRATION:
                step = engine.step.name
                if step in (StepName.PRACTICE,):
                    demo = engine.demo
                    view = app.study_screen.view
                    assert demo is not None and isinstance(view, DemoView)
                    if demo.start is None:
                        await press_event(pilot, app, "choose_start", {"cell": list(view.cursor)})
                    else:
                        await press_event(pilot, app, "move", {"action": "right"})
                elif step == StepName.CONSENT:
                    await press_event(pilot, app, "consent", {"agree": True})
                elif step == StepName.DEMOGRAPHICS:
                    info = engine.step.info
                    assert isinstance(info, ItemsInfo)
                    items = info.items
                    await press_event(
                        pilot, app, "demographics", {"answers": {i["id"]: 4 for i in items}}
                    )
                else:
                    await press_event(pilot, app, "continue", {})
            times: list[float] = []
            way = "left"
            while len(times) < moves:
                assert engine.demo is not None, "in a demonstration"
                if engine.demo.start is None:
                    await press_key(pilot, app, "enter")
                    continue
                way = "right" if way == "left" else "left"  # back and forth: never a goal
                times.append(await timed_press(pilot, app, way))
            app.exit()
        if app.session is not None:
            app.session.close()
    times.sort()
    return {
        "first_screen_seconds": first_screen,
        "key_to_screen_median_ms": 1000 * statistics.median(times),
        "key_to_screen_p95_ms": 1000 * times[int(0.95 * (len(times) - 1))],
        "moves": len(times),
    }
