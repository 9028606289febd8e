"""The Textual app: a view over the study engine.

It renders the engine's current step (one step view at a time inside `StudyScreen`) and turns
keys into engine events through `LfdApp.submit` -> `Session.submit`; it adds no study logic.
An event that may make the robot learn (a move in the last demonstration of a set) runs in a
worker thread, so the screen never freezes; nothing else is submitted while it runs.

Entry points: `LfdApp` (used by ``lfdtui run``), `run_app(session)` (``lfdtui resume``) and
`replay_in_app(log, speed)` (``lfdtui replay LOG``), which runs the `ReplayApp`: the same
app, fed a log's events at their pace, writing nothing.
"""

from __future__ import annotations

import asyncio
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from textual import events, work
from textual.app import App
from textual.binding import Binding
from textual.timer import Timer
from textual.widgets import Input
from textual.worker import Worker, WorkerState

from lfdtui.errors import LfdError
from lfdtui.glyphs import glyphs_for
from lfdtui.learn.maxent import INTERACTIVE_KERNEL, warm_up_fits_in_background
from lfdtui.safetext import plain
from lfdtui.store.blocks import block_state, start_next_block, state_problem
from lfdtui.store.locations import served
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import (
    ReplaySession,
    Session,
    StudySession,
    default_sessions_dir,
    existing_session_problem,
    resume_command,
    strip_meta,
)
from lfdtui.study.config import StudyConfig, load_study
from lfdtui.study.design import block_of
from lfdtui.study.engine import StudyEngine
from lfdtui.study.steps import EndedInfo
from lfdtui.study.vocab import INPUT_EVENTS, DemoEndReason, EventType, SessionEnd, StepName
from lfdtui.tui.keys import EXPERIMENTER_KEY, HELP_KEY, QUIT_KEYS, key_text
from lfdtui.tui.screens.base import Scene, StepView
from lfdtui.tui.screens.demo import DemoView
from lfdtui.tui.screens.forms import ScaleFormView
from lfdtui.tui.screens.modals import (
    AbortReasonScreen,
    ConfirmScreen,
    ExperimenterScreen,
    HelpScreen,
    PausedScreen,
)
from lfdtui.tui.screens.predict import PredictionView
from lfdtui.tui.screens.steps import (
    AfterTaskView,
    ConsentView,
    EndedView,
    InstructionsView,
    ParticipantView,
    PerformanceView,
    TextView,
)
from lfdtui.tui.screens.study import StudyScreen
from lfdtui.tui.screens.trajectories import TrajectoryView

VIEWS: tuple[type[StepView], ...] = (
    TextView,
    ConsentView,
    ScaleFormView,
    InstructionsView,
    DemoView,
    TrajectoryView,
    PerformanceView,
    PredictionView,
    AfterTaskView,
    EndedView,
)
VIEW_FOR_STEP: dict[str, type[StepView]] = {name: view for view in VIEWS for name in view.STEPS}
BUSY_DELAY = 0.25
"""Seconds a learning step may take before the 'robot is learning' panel shows."""
FINAL_HOLD = 1.5
"""Seconds the end of a demonstration (the robot's last move and the outcome) stays on screen
before the next screen (practice feedback, robot performance) replaces it."""
REPLAY_MAX_GAP = 10.0
"""In an in-app replay, no wait between two events is longer than this (seconds)."""
COME_BACK = "To continue it later, open your link again (or connect and type your code again)."
"""How a remote participant comes back, as the quit dialog says it (an entry point may say it
more exactly: `LfdApp`'s `come_back`)."""
PAUSE_NOTE, RESUME_NOTE = "experimenter paused", "experimenter resumed"
REDIRECT_NOTE = "completion: the browser was sent to"


def error_text(error: LfdError) -> str:
    """An LfdError for the participant: the message and the hint, without file locations."""
    return error.message + (f" ({error.hint})" if error.hint else "")


def remote_session() -> bool:
    """True in a browser tab of `lfdtui serve` and over SSH: the keyboard may be a
    participant's, so the experimenter menu needs the experimenter secret, and nothing shown
    names a path or a command."""
    return served() or bool(os.environ.get("SSH_CONNECTION"))


def wants_ascii() -> bool:
    """True when the terminal is unlikely to show Unicode (non-UTF-8 locale, TERM=linux/dumb)."""
    encoding = (getattr(sys.stdout, "encoding", None) or "").lower().replace("-", "")
    return "utf8" not in encoding or os.environ.get("TERM") in ("dumb", "linux", "vt100")


NEXT_PART_FAILED = "The next part could not be started. Please ask the researcher."
"""What a participant is told when a within design's next block cannot start (the reason,
which may name a command or a file, is for the researcher's console)."""


class LfdApp(App):
    """One participant's session in the terminal."""

    CSS_PATH = "app.tcss"
    TITLE = "lfdtui"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = [
        *(Binding(key, "request_quit", "Quit", show=False, priority=True) for key in QUIT_KEYS),
        Binding(EXPERIMENTER_KEY, "experimenter", "Experimenter", show=False, priority=True),
        Binding(HELP_KEY, "help", "Help", show=False),
    ]
    GLOBAL_HELP = [
        ("?", "this help"),
        ("ctrl+q or ctrl+c", "quit (asks first; the session is saved and can be resumed)"),
        ("ctrl+e", "experimenter controls (pause, abort)"),
    ]
    """The help's keys that work everywhere; the key bar has the first two."""

    def __init__(
        self,
        session: StudySession | None = None,
        *,
        config: StudyConfig | None = None,
        sessions_dir: Path | None = None,
        participant: str | None = None,
        condition: str | None = None,
        seed: int | None = None,
        ascii_only: bool = False,
        animation: str | None = None,
        notes: list[str] | None = None,
        header_extra: dict | None = None,
        remote: bool | None = None,
        final_hold: float = FINAL_HOLD,
        driver_class: type | None = None,
        come_back: str | None = None,
        kernel: str = INTERACTIVE_KERNEL,
    ):
        super().__init__(driver_class=driver_class)
        self.kernel = kernel  # the learner's, when the study leaves it to auto
        self.header_extra = header_extra
        # `come_back`: the participant's way back (their link or code); the session is remote
        self.remote = come_back is not None or (remote_session() if remote is None else remote)
        self.come_back = come_back or COME_BACK
        self.experimenter_unlocked = False
        self.session = session
        self.config = config or (session.engine.config if session is not None else load_study(None))
        self.sessions_dir = Path(sessions_dir) if sessions_dir is not None else None
        self.participant = participant
        self.condition = condition or self.config.condition
        self.seed = seed
        self.ascii_only = ascii_only
        self.glyphs = glyphs_for(ascii_only)
        self.animation_override = animation
        self.notes = list(notes or [])
        self.busy = False
        self.final_hold = final_hold
        self._hold_worker: Worker | None = None
        self._finished_shown_at: float | None = None  # monotonic time the end was drawn
        self._learning = False  # the engine's worker is learning
        self._kept_keys: list[events.Key] = []  # typed while a move was processed
        self.quit_done = False
        self._busy_timer: Timer | None = None
        self._engine_worker: Worker | None = None
        if ascii_only:
            self.add_class("-ascii")

    # ------------------------------------------------------------------ basics
    @property
    def engine(self) -> StudyEngine:
        assert self.session is not None, "no session yet"
        return self.session.engine

    @property
    def animation(self) -> str:
        return self.animation_override or self.config.animation

    @property
    def study_screen(self) -> StudyScreen:
        return self._study_screen

    @property
    def current_view(self) -> StepView | None:
        return self.study_screen.view

    @property
    def study_on_top(self) -> bool:
        return self.screen is self.study_screen

    @property
    def drawing(self) -> str:
        """The drawing mode, logged in the header (schema 2): 'ascii' or 'unicode'."""
        return "ascii" if self.ascii_only else "unicode"

    @property
    def sep(self) -> str:
        """What separates the parts of a title or status line (ASCII under --ascii)."""
        return f" {self.glyphs.separator} "

    def shown_text(self, text: str) -> str:
        """A study text with the goals' looks filled in as this app draws them."""
        colour = not self.no_color
        return text.replace("{preferred_look}", self.glyphs.look("preferred", colour)).replace(
            "{non_preferred_look}", self.glyphs.look("non_preferred", colour)
        )

    def get_default_screen(self) -> StudyScreen:
        self._study_screen = StudyScreen()
        return self._study_screen

    def begin(self) -> None:
        """Show the first view (called by StudyScreen once it is mounted)."""
        if self.session is not None:
            self._show_step([])
            if self.notes:
                self.say(" ".join(self.notes))
        elif self.participant is not None:
            problem = self.start_session(self.participant)
            if problem:
                self._show_participant_view(problem)
        else:
            self._show_participant_view()

    def _show_participant_view(self, problem: str | None = None) -> None:
        self.study_screen.set_view(ParticipantView(None, problem=problem))

    def start_session(self, participant: str) -> str | None:
        """Start the session of `participant`; None on success, else what went wrong."""
        sessions_dir = self.sessions_dir or default_sessions_dir()
        within = self.config.design is not None
        problem = (
            state_problem(
                block_state(sessions_dir, participant, self.config),
                participant,
                resume_command(participant, sessions_dir, self.config.source),
            )
            if within
            else existing_session_problem(sessions_dir, participant)
        )
        if problem and self.remote:  # names no command, and says no more than "not this id"
            return "This id cannot be used here. Please ask the researcher."
        if problem:
            return problem[0].upper() + problem[1:] + "."
        options: dict[str, Any] = {
            "seed": self.seed,
            "terminal_size": (self.size.width, self.size.height),
            "header_extra": self.header_extra,
            "drawing": self.drawing,
            "kernel": self.kernel,
        }
        try:
            self.session = (
                start_next_block(self.config, sessions_dir, participant, **options)
                if within
                else Session.start(
                    self.config, sessions_dir, participant, self.condition, **options
                )
            )
        except LfdError as exc:
            return error_text(exc)
        self.participant = participant
        self._show_step([])
        return None

    def say(self, text: str, kind: str = "info") -> None:
        self.study_screen.say(text, kind)

    def refresh_bars(self) -> None:
        self.study_screen.refresh_bars()

    @property
    def typing(self) -> bool:
        """A text box has the focus: ? is typed into it, it does not open the help."""
        return isinstance(self.focused, Input)

    def top_right(self) -> str:
        pid = self.session.participant if self.session is not None else ""
        help_key = "" if self.typing else "   ? help"
        return (f"participant {pid}{help_key}" if pid else help_key).strip()

    def global_hints(self) -> list[tuple[str, str]]:
        return ([] if self.typing else [("?", "help")]) + [("ctrl+q", "quit")]

    def bar_status(self) -> str | None:
        """A status the key bar shows instead of the view's keys (None: the view's keys)."""
        return None

    def accepts_participant_keys(self, view: StepView) -> bool:
        """Keys reach a step view only when it is current, nothing runs, and it is visible."""
        screen = self.study_screen
        return (
            not self.busy and view is screen.view and self.screen is screen and not screen.too_small
        )

    def confirm(
        self,
        message: str,
        callback: Callable[[bool | None], None],
        yes: str = "yes",
        no: str = "no",
        title: str = "",
    ) -> None:
        self.push_screen(ConfirmScreen(message, yes=yes, no=no, title=title), callback)

    # -------------------------------------------------------------- the engine
    def submit(self, event_type: str, data: dict | None = None) -> bool:
        """Send one participant event to the session. False when refused (nothing logged).

        Refused: while a previous event is still being processed, or when the engine does not
        expect this event now; an event the engine rejects shows the engine's message.
        """
        session = self.session
        if session is None or self.busy:
            return False
        if event_type not in session.engine.expects:
            self.bell()
            return False
        data = dict(data or {})
        if (
            event_type == EventType.CONTINUE
            and session.step.name == StepName.DEBRIEF
            and self.redirects()
        ):
            session.submit(
                EventType.NOTE, {"text": f"{REDIRECT_NOTE} {self.config.completion_url}"}
            )
        if self._may_learn(event_type):
            self._start_busy()
            self._engine_worker = self._submit_in_thread(event_type, data)
            return True
        try:
            records = session.submit(event_type, data)
        except LfdError as exc:
            self.say(error_text(exc), "error")
            return False
        self._after_submit(records)
        return True

    def _may_learn(self, event_type: str) -> bool:
        """Whether this event may make the robot learn (then it runs in a worker thread)."""
        assert self.session is not None, "no session yet"
        return self.session.engine.may_learn(event_type)

    @work(thread=True, exclusive=True, group="engine", exit_on_error=False)
    def _submit_in_thread(self, event_type: str, data: dict) -> list[dict]:
        assert self.session is not None, "no session yet"
        return self.session.submit(event_type, data, before_learning=self._before_learning)

    def _before_learning(self, records: list[dict]) -> None:
        """(In the engine's thread.) The event is logged and the robot starts learning: draw
        what the event did first (the move that ended the set), and wait until it is drawn."""
        self.call_from_thread(self._show_finished_demo, records)

    def _show_finished_demo(self, records: list[dict]) -> None:
        self._learning = True
        view = self.study_screen.view
        if isinstance(view, DemoView) and any(r["type"] == EventType.DEMO_END for r in records):
            view.show_finished(records)
            self._finished_shown_at = time.monotonic()

    def _start_busy(self) -> None:
        self.busy = True
        self._busy_timer = self.set_timer(
            BUSY_DELAY,
            lambda: self.study_screen.set_busy("The robot is learning from your demonstrations..."),
        )

    def _stop_busy(self) -> None:
        self.busy = False
        if self._busy_timer is not None:
            self._busy_timer.stop()
            self._busy_timer = None
        self.study_screen.set_busy(None)

    def on_worker_state_changed(self, event: Worker.StateChanged) -> None:
        worker = event.worker
        if worker.group != "engine" or worker.state not in (
            WorkerState.SUCCESS,
            WorkerState.ERROR,
            WorkerState.CANCELLED,
        ):
            return
        self._engine_worker = None
        self._stop_busy()
        kept, self._kept_keys = self._kept_keys, []
        learned, self._learning = self._learning, False
        if worker.state == WorkerState.SUCCESS:
            self._after_submit(cast("list[dict]", worker.result))  # _submit_in_thread's
        elif isinstance(worker.error, LfdError):
            self.say(error_text(worker.error), "error")
        elif worker.error is not None:
            raise worker.error
        if not learned and self.current_view is not None:
            for key in kept:
                self.current_view.post_message(key)

    @property
    def keeps_keys(self) -> bool:
        """A move is being processed off the UI thread and the robot has not started learning:
        keys typed now are handed on, in order, once it is done (keys typed while the robot
        learns are not: they were typed at the 'robot is learning' panel)."""
        return self._engine_worker is not None and not self._learning

    def keep_key(self, key: events.Key) -> None:
        self._kept_keys.append(key)

    async def wait_idle(self) -> None:
        """Wait until no engine event is being processed (and no demonstration's end is held)."""
        for worker in (self._engine_worker, self._hold_worker):
            if worker is not None:
                try:
                    await worker.wait()
                except Exception:  # noqa: BLE001 - reported by on_worker_state_changed
                    pass

    def _when_idle(self, callback: Callable[[], object]) -> None:
        """Run `callback` once no engine event is being processed (never two at once)."""

        async def later() -> None:
            await self.wait_idle()
            callback()

        if self.busy:
            self.run_worker(later(), group="wait-idle")
        else:
            callback()

    def _after_submit(self, records: list[dict]) -> None:
        assert self.session is not None, "no session yet"
        view = self.study_screen.view
        ended = [r for r in records if r["type"] == EventType.DEMO_END]
        shown_at, self._finished_shown_at = self._finished_shown_at, None
        if (
            ended
            and isinstance(view, DemoView)
            and self.final_hold > 0
            and (
                VIEW_FOR_STEP[self.session.step.name] is not DemoView
                or ended[-1].get("reason") == DemoEndReason.BUDGET
            )
        ):
            # The last move ended the demonstration, and the next screen is another one or
            # the budget ran out: show the robot where it ended and the outcome for a moment
            # first (keys wait; the time it was on screen while the robot learnt counts).
            view.show_finished(records)
            shown = 0.0 if shown_at is None else (time.monotonic() - shown_at) * self.pace
            self.busy = True
            self._hold_worker = self.run_worker(
                self._hold_then_show(records, max(0.0, self.final_hold - shown)), group="hold"
            )
            return
        self._show_then_go_on(records)

    @property
    def pace(self) -> float:
        """How many times faster than the participant's time the app goes (a replay's speed)."""
        return 1.0

    async def _hold_then_show(self, records: list[dict], hold: float) -> None:
        """Show the step `records` lead to after `hold` seconds of the participant's time."""
        await asyncio.sleep(hold / self.pace)
        self.busy = False
        self._hold_worker = None
        self._show_then_go_on(records)

    def _show_then_go_on(self, records: list[dict]) -> None:
        """Show the step `records` lead to; a completed served session goes to the completion
        address."""
        self._show_step(records)
        if (
            any(
                r["type"] == EventType.END and r.get("how") == SessionEnd.COMPLETED for r in records
            )
            and self.redirects()
        ):
            self.open_url(self.config.completion_url, new_tab=False)

    def redirects(self) -> bool:
        """Whether the end of the session sends the browser to the study's completion address
        (a served tab of a study with ``[completion] redirect_url``)."""
        return bool(self.config.completion_url and served())

    def next_block(self) -> int | None:
        """The block of a within design that starts when this one's end screen is left: the
        next after a completed block that is not the last (None: none, or not a live session)."""
        session = self.session
        block = block_of(session.header) if isinstance(session, Session) else None
        info = session.step.info if session is not None else None
        if (
            block is None
            or block.last
            or not isinstance(info, EndedInfo)
            or info.how != SessionEnd.COMPLETED
        ):
            return None
        return block.index + 1

    def _start_next_block(self) -> None:
        """Close the completed block's session and start the next block's (same participant,
        folder, header extras and drawing; a fresh seed)."""
        done = self.session
        if not isinstance(done, Session):
            return
        done.close()
        try:
            session = start_next_block(
                self.config,
                done.path.parent,
                done.participant,
                terminal_size=(self.size.width, self.size.height),
                header_extra=self.header_extra,
                drawing=self.drawing,
                kernel=self.kernel,
            )
        except LfdError as exc:  # a remote participant is told no command, no path
            self.say(NEXT_PART_FAILED if self.remote else error_text(exc), "error")
            return
        if session is None:  # next_block said there is one: another process started it
            self.say(NEXT_PART_FAILED, "error")
            return
        self.session = session
        self._show_step([])

    def leave(self) -> None:
        """Enter on the end screen: the next block of a within design, to the completion
        address (a served tab), else exit."""
        if self.next_block() is not None:
            self._start_next_block()
            return
        info = self.session.step.info if self.session is not None else None
        how = info.how if isinstance(info, EndedInfo) else None
        if how == SessionEnd.COMPLETED and self.redirects():
            self.open_url(self.config.completion_url, new_tab=False)
        else:
            self.exit()

    def _show_step(self, records: list[dict]) -> None:
        """Update the current view, or swap in the view of the engine's new step."""
        assert self.session is not None, "no session yet"
        engine = self.session.engine
        step = engine.step
        scene = Scene(*engine.demo_world(), engine.demo)
        screen = self.study_screen
        view = screen.view
        cls = VIEW_FOR_STEP[step.name]
        if (
            view is not None
            and type(view) is cls
            and view.step is not None
            and view.step.name == step.name
        ):
            view.show_step(step, records, scene)
        else:
            screen.set_view(cls(step, records, scene))
        screen.refresh_bars()

    # ------------------------------------------------------------------ quitting
    def action_request_quit(self) -> None:
        """ctrl+q / ctrl+c: confirm, then log the quit (the session stays resumable) and exit."""
        if any(isinstance(s, ConfirmScreen) and s.title_text == "Quit?" for s in self.screen_stack):
            return
        if self.session is None or self.session.step.name == StepName.ENDED:
            self.exit()
            return
        message = (
            f"The session is saved and can be resumed with:\n\n    {self.resume_command()}"
            if not self.remote
            else f"The session is saved. {self.come_back}"
        )

        def answered(yes: bool | None) -> None:
            if yes:
                self._when_idle(self._quit)

        self.confirm(message, answered, yes="quit", no="keep going", title="Quit?")

    def resume_command(self) -> str:
        """The command that resumes this session (with its sessions folder and study file)."""
        assert self.session is not None, "no session yet"
        return resume_command(
            self.session.participant,
            self.session.path.parent if self.session.path else self.sessions_dir,
            self.config.source,
        )

    def _quit(self) -> None:
        assert self.session is not None, "no session yet"
        if self.session.step.name != StepName.ENDED:
            self.session.submit(EventType.QUIT, {})
        self.quit_done = True
        self.exit("quit")

    async def action_quit(self) -> None:
        self.action_request_quit()

    # -------------------------------------------------------------- experimenter
    def action_experimenter(self) -> None:
        """ctrl+e: pause / resume, or abort with a reason (each confirmed, each logged)."""
        session = self.session
        if session is None or session.step.name == StepName.ENDED:
            return
        if isinstance(self.screen, PausedScreen):
            self.pop_screen()
            self._when_idle(lambda: session.submit(EventType.NOTE, {"text": RESUME_NOTE}))
            return
        if self.screen is not self.study_screen:
            return
        if self.remote and not self.experimenter_unlocked:
            self._ask_experimenter_secret()
            return

        def chosen(choice: str | None) -> None:
            if choice == "pause":

                def pause() -> None:
                    session.submit(EventType.NOTE, {"text": PAUSE_NOTE})
                    self.push_screen(PausedScreen())

                def sure(yes: bool | None) -> None:
                    if yes:
                        self._when_idle(pause)

                self.confirm(
                    "Pause the session? The participant sees a waiting screen until you "
                    "press ctrl+e again.",
                    sure,
                    yes="pause",
                    no="back",
                    title="Pause?",
                )
            elif choice == EventType.ABORT:
                self.push_screen(AbortReasonScreen(), reason_given)

        def reason_given(reason: str | None) -> None:
            if not reason:
                return

            def sure(yes: bool | None) -> None:
                if yes:
                    self._when_idle(lambda: self._abort(reason))

            self.confirm(
                f"Abort this session? This cannot be undone.\n\nReason: {reason}",
                sure,
                yes="abort the session",
                no="back",
                title="Abort?",
            )

        self.push_screen(ExperimenterScreen(), chosen)

    def _ask_experimenter_secret(self) -> None:
        """In a remote session the menu opens only after the experimenter secret (and is off
        without one); a wrong secret is only a bell."""
        from lfdtui.store.links import LinkStore
        from lfdtui.tui.screens.remote import SecretScreen

        assert self.session is not None, "no session yet"
        folder = self.sessions_dir or (self.session.path.parent if self.session.path else None)
        store = LinkStore(folder) if folder is not None else None
        if store is None or not store.has_experimenter_secret():
            self.bell()
            return

        def typed(secret: str | None) -> None:
            if secret and store.is_experimenter_secret(secret):
                self.experimenter_unlocked = True
                self.action_experimenter()
            elif secret:
                self.bell()

        self.push_screen(SecretScreen(), typed)

    def _abort(self, reason: str) -> None:
        assert self.session is not None, "no session yet"
        records = self.session.submit(EventType.ABORT, {"reason": reason})
        self._show_step(records)

    # ---------------------------------------------------------------------- help
    def action_help(self) -> None:
        if self.screen is not self.study_screen:
            return
        view = self.study_screen.view
        general = [(key_text(keys, self.ascii_only), what) for keys, what in self.GLOBAL_HELP]
        self.push_screen(
            HelpScreen(view.title() if view else "", view.help_lines() if view else [], general)
        )


# ------------------------------------------------------------------------- replay
class ReplayApp(LfdApp):
    """The app playing a recorded session (`player` feeds it the log's input events); the
    participant's keys, quitting's question, the experimenter menu and redirects are off."""

    BINDINGS = [
        Binding("space", "replay_pause", show=False, priority=True),
        Binding("n,right", "replay_step", show=False, priority=True),
        Binding("q", "replay_quit", show=False, priority=True),
    ]
    GLOBAL_HELP = [
        ("space", "pause or resume the replay"),
        ("n or {right}", "next event now"),
        ("q", "quit the replay"),
    ]

    def __init__(self, session: ReplaySession, player: ReplayPlayer, **app_options: Any):
        super().__init__(session, **app_options)
        self.replay = player

    def begin(self) -> None:
        self.replay.attach(self)
        super().begin()
        self.replay.schedule()

    def top_right(self) -> str:
        assert self.session is not None, "no session yet"
        return f"REPLAY {self.session.participant}"

    def global_hints(self) -> list[tuple[str, str]]:
        return [("space", "pause"), ("n", "step"), ("q", "quit replay")]

    def bar_status(self) -> str | None:
        return self.replay.status()

    def accepts_participant_keys(self, view: StepView) -> bool:
        return False

    @property
    def pace(self) -> float:
        return self.replay.speed

    def _show_then_go_on(self, records: list[dict]) -> None:
        super()._show_then_go_on(records)
        self.replay.schedule()

    def redirects(self) -> bool:
        return False

    def action_request_quit(self) -> None:
        self.exit()

    def action_experimenter(self) -> None:
        """No experimenter menu in a replay."""

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        return not action.startswith("replay_") or self.screen is self.study_screen

    def action_replay_pause(self) -> None:
        self.replay.toggle_pause()

    def action_replay_step(self) -> None:
        self.replay.step()

    def action_replay_quit(self) -> None:
        self.exit()


class ReplayPlayer:
    """Feeds a log's input events to the app at the logged pace divided by `speed`."""

    def __init__(self, events: list[dict], speed: float = 1.0, max_gap: float = REPLAY_MAX_GAP):
        self.inputs = [e for e in events if e["type"] in INPUT_EVENTS]
        self.last_seq = events[-1]["seq"] if events else 0
        self.speed = max(speed, 1e-6)
        self.max_gap = max_gap
        self.index = 0
        self.paused = False
        self.app: ReplayApp | None = None
        self._timer: Timer | None = None

    def attach(self, app: ReplayApp) -> None:
        self.app = app

    @property
    def done(self) -> bool:
        return self.index >= len(self.inputs)

    def status(self) -> str:
        state = "paused" if self.paused else ("finished" if self.done else "playing")
        sep = self.app.sep if self.app else " - "
        seq = self.inputs[self.index - 1]["seq"] if self.index else 0
        return (
            f"event {seq} of {self.last_seq} (input {self.index} of {len(self.inputs)})"
            f"{sep}x{self.speed:g}{sep}{state}"
        )

    def _delay(self) -> float:
        if self.index == 0:
            return 0.5
        before = self.inputs[self.index - 1].get("t_mono", 0.0)
        after = self.inputs[self.index].get("t_mono", before)
        # At least 10 ms: a Textual timer with a far shorter delay can be skipped entirely
        # (its first tick is already "late", and a one-shot timer then never fires).
        return min(max(0.01, (after - before) / self.speed), self.max_gap)

    def schedule(self) -> None:
        """Arm the timer for the next event (unless paused, finished, or the app is busy)."""
        if self._timer is not None:
            self._timer.stop()
            self._timer = None
        app = self.app
        if app is not None:
            app.refresh_bars()
        if app is None or self.paused or self.done or app.busy:
            return
        self._timer = app.set_timer(self._delay(), self._feed)

    def _feed(self) -> None:
        self._timer = None
        app = self.app
        assert app is not None, "the replay runs in its app"  # (the app armed the timer)
        if self.done or app.busy:
            return
        event = self.inputs[self.index]
        self.index += 1
        if not app.submit(event["type"], strip_meta(event)):
            app.say(
                f"replay: the engine refused event seq {event.get('seq')} ({event['type']})",
                "error",
            )
            self.paused = True
        app.refresh_bars()

    def toggle_pause(self) -> None:
        self.paused = not self.paused
        self.schedule()

    def step(self) -> None:
        self.paused = True
        self.schedule()
        assert self.app is not None, "the replay runs in its app"
        if not self.done and not self.app.busy:
            self._feed()


# ---------------------------------------------------------------------- entry points
def _goodbye(app: LfdApp) -> None:
    session = app.session
    if session is None or session.path is None or app.remote:
        return
    print(f"Session log: {plain(session.path)}")
    if app.quit_done:
        print(f"The session is saved. Resume it with: {plain(app.resume_command())}")


def session_ascii(header: dict, ascii_only: bool = False) -> bool:
    """Whether to draw a logged session in ASCII: when asked to, when the session was drawn
    so (its header's ``drawing``, schema 2), or when this terminal cannot show Unicode."""
    return ascii_only or header.get("drawing") == "ascii" or wants_ascii()


def _in_terminal() -> dict:
    """LfdApp arguments for a run in this process's terminal (see lfdtui.tui.driver)."""
    from lfdtui.tui.driver import driver_class, forget_size_variables, restore_hangup

    driver = driver_class()
    if driver is None:  # a served browser tab: its driver sizes itself from $COLUMNS/$LINES
        return {}
    restore_hangup()
    forget_size_variables()
    return {"driver_class": driver}


def run_app(
    session: Session,
    *,
    ascii_only: bool = False,
    notes: list[str] | None = None,
    sessions_dir: Path | None = None,
    come_back: str | None = None,
) -> None:
    """Run the app on an existing session (``lfdtui resume``); closes the session at the end."""
    warm_up_fits_in_background()
    app = LfdApp(
        session,
        ascii_only=session_ascii(session.header, ascii_only),
        notes=notes,
        sessions_dir=sessions_dir,
        come_back=come_back,
        **_in_terminal(),
    )
    try:
        app.run(mouse=False)
    finally:
        session.close()
    _goodbye(app)


def run_new(
    config: StudyConfig,
    sessions_dir: Path,
    participant: str | None,
    condition: str,
    seed: int | None,
    ascii_only: bool,
    header_extra: dict | None = None,
    come_back: str | None = None,
) -> None:
    """Run the app for a new session (``lfdtui run``; `header_extra`, `come_back`: ``lfdtui
    join``'s)."""
    warm_up_fits_in_background()
    app = LfdApp(
        config=config,
        sessions_dir=sessions_dir,
        participant=participant,
        condition=condition,
        seed=seed,
        ascii_only=ascii_only,
        header_extra=header_extra,
        come_back=come_back,
        **_in_terminal(),
    )
    try:
        app.run(mouse=False)
    finally:
        if app.session is not None:
            app.session.close()
    _goodbye(app)


def run_read_only(session: StudySession) -> None:
    """Show a finished session's end screen again (``lfdtui join`` on an ended session)."""
    LfdApp(session, ascii_only=wants_ascii()).run(mouse=False)


def make_replay_app(
    log_path: Path,
    speed: float = 1.0,
    ascii_only: bool = False,
    animation: str | None = None,
    **app_options: Any,
) -> ReplayApp:
    """The app playing a recorded session (nothing is written)."""
    log = read_log(log_path)
    start = 1 if log.events and log.events[0]["type"] == EventType.STEP else 0
    player = ReplayPlayer(log.events[start:], speed=speed)
    return ReplayApp(
        ReplaySession.of(log.header, log.events),
        player,
        ascii_only=ascii_only,
        animation=animation,
        **app_options,
    )


def replay_in_app(log_path: Path, speed: float = 1.0, ascii_only: bool = False) -> None:
    """Play a recorded session in the app at `speed` (space pauses, n steps, q quits), drawn
    as the session was (or in ASCII when asked or when the terminal needs it)."""
    header = read_log(Path(log_path)).header
    app = make_replay_app(
        Path(log_path), speed, ascii_only=session_ascii(header, ascii_only), **_in_terminal()
    )
    app.run(mouse=False)
