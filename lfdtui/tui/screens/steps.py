"""The text steps: participant id, explanatory statement, consent, instructions, robot
performance, the after-task choice, debrief, and the end."""

from __future__ import annotations

from collections.abc import Sequence

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Input

from lfdtui.errors import LfdError
from lfdtui.glyphs import PALETTE, glyphs_for
from lfdtui.study.budget import BudgetTable
from lfdtui.study.design import design_of
from lfdtui.study.ids import check_participant_id
from lfdtui.study.steps import (
    AfterTaskInfo,
    DebriefInfo,
    EndedInfo,
    InfoT,
    InstructionsInfo,
    PerformanceInfo,
    TextInfo,
)
from lfdtui.study.templating import SUCCESS_MEANINGS
from lfdtui.study.vocab import AfterTaskChoice, EventType, SessionEnd, StepName
from lfdtui.tui.keys import SCROLL_KEYS
from lfdtui.tui.screens.base import StepView, ViewKey
from lfdtui.tui.screens.remote import completion_text
from lfdtui.tui.widgets.grid import GridView, trail_marks
from lfdtui.tui.widgets.text import Hanging, Plain, Scroll, legend_text, progress_bar, styled
from lfdtui.world import GridWorld, parse_map


class ReadingView(StepView[InfoT]):
    """A view with a text that scrolls (its `Scroll`): the keys of SCROLL scroll it."""

    def do_scroll(self, key: str) -> None:
        scroll = self.query_one(Scroll)
        rows = SCROLL_KEYS[key]
        if key == "home":
            scroll.scroll_home(animate=False, immediate=True)
        elif key == "end":
            scroll.scroll_end(animate=False, immediate=True)
        else:
            scroll.scroll_relative(y=rows, animate=False, immediate=True)

    @property
    def scrollable(self) -> bool:
        """Some text of this view is longer than its room (there is something to scroll)."""
        return self.is_mounted and any(scroll.max_scroll_y > 0 for scroll in self.query(Scroll))

    @property
    def read(self) -> bool:
        """Every line of the text has been on screen (or the view is not shown yet)."""
        return not self.is_mounted or all(scroll.fully_shown for scroll in self.query(Scroll))


def read_on(view: StepView) -> bool:
    """Enter on a text: True once every line of it has been on screen; otherwise scroll to
    the first part not yet shown (and say so) and return False."""
    scroll = view.query_one(Scroll)
    if scroll.fully_shown:
        return True
    scroll.show_unseen()
    view.say("" if scroll.fully_shown else "There is more below: Enter shows the next part.")
    return False


def enter_text(view: ReadingView, then: str) -> str:
    """The key bar's Enter: 'more below' until the whole text was shown, then `then`
    ("" before the text is laid out: whether it fits is not known yet)."""
    if not view.is_mounted or view._text_not_laid_out():
        return ""
    return then if view.read else "more below"


SCROLL = ViewKey(
    "scroll",
    tuple(SCROLL_KEYS),
    "{updown}",
    "scroll",
    "scroll the text",
    help_label="up/down, PgUp/PgDn, Home/End",
    bar_when="scrollable",
)


# ------------------------------------------------------------------ participant id
class ParticipantView(StepView):
    """Before a session exists: ask for the participant id."""

    def __init__(self, step=None, records=None, problem: str | None = None):
        super().__init__(step, records)
        self.problem = problem

    def compose(self) -> ComposeResult:
        with Vertical(id="participant-box"):
            yield Plain(Text("Welcome", style="bold"), id="participant-title")
            yield Plain("Please type the participant ID the researcher gave you, then press Enter.")
            yield Input(placeholder="participant ID, e.g. P01", id="participant-id", max_length=64)
            yield Plain(Text(self.problem or "", style="bold"), id="participant-error")

    KEYS = (ViewKey("start", (), "Enter", "start"),)  # the Input's Enter

    def title(self) -> str:
        return f"lfdtui{self.host.sep}Welcome"

    def focus_default(self) -> None:
        if self.is_attached:
            self.screen.set_focus(self.query_one(Input), scroll_visible=False)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        pid = event.value.strip()
        error = self.query_one("#participant-error", Plain)
        try:
            check_participant_id(pid)
        except LfdError as exc:
            error.update(Text(f"{exc.message}. {exc.hint}", style="bold"))
            return
        problem = self.host.start_session(pid)
        if problem:
            error.update(Text(problem, style="bold"))


# --------------------------------------------------------------------- plain texts
class TextView(ReadingView[TextInfo | DebriefInfo]):
    """A text to read, Enter to go on: the explanatory statement and the debrief."""

    STEPS = (StepName.STATEMENT, StepName.DEBRIEF)
    TITLES = {StepName.STATEMENT: "Explanatory statement", StepName.DEBRIEF: "Thank you"}
    KEYS = (
        ViewKey("continue", ("enter",), "Enter", lambda view: enter_text(view, "continue")),
        SCROLL,
    )

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading"):
            yield Plain(Hanging(self.host.shown_text(self.step.info.text)), classes="reading-text")
            info = self.step.info
            if isinstance(info, DebriefInfo) and (info.code or info.redirect_url):
                yield Plain(
                    completion_text(info.code, info.redirect_url, self.host.redirects()),
                    classes="completion",
                )

    def title(self) -> str:
        return self.TITLES.get(self.step.name, "")

    def do_continue(self, key: str) -> None:
        if read_on(self):
            self.submit(EventType.CONTINUE, {"shown_in_full": True})


class ConsentView(ReadingView[TextInfo]):
    STEPS = (StepName.CONSENT,)
    KEYS = (
        ViewKey("agree", ("y",), "y", "I agree", bar_when="read"),
        ViewKey("decline", ("n",), "n", "I do not agree", bar_when="read"),
        ViewKey(
            "more",
            ("enter",),
            "Enter",
            lambda view: enter_text(view, ""),
            "show the rest of the text",
            bar_when="!read",
        ),
        SCROLL,
    )

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading"):
            yield Plain(Hanging(self.host.shown_text(self.step.info.text)), classes="reading-text")
            yield Plain(
                styled(
                    "\nPress ",
                    ("y", "bold reverse"),
                    " if you agree to take part, or ",
                    ("n", "bold reverse"),
                    " if you do not.",
                ),
                classes="question",
            )

    def title(self) -> str:
        return "Consent"

    def do_more(self, key: str) -> None:
        read_on(self)

    def do_agree(self, key: str) -> None:
        if read_on(self):
            self.submit(EventType.CONSENT, {"agree": True, "shown_in_full": True})

    def do_decline(self, key: str) -> None:
        def declined(sure: bool | None) -> None:
            if sure:
                self.submit(
                    EventType.CONSENT,
                    {"agree": False, "shown_in_full": self.query_one(Scroll).fully_shown},
                )

        self.host.confirm(
            "You chose not to take part. The session will end now.\n\nIs that right?",
            declined,
            yes="yes, end the session",
            no="no, go back",
        )


# -------------------------------------------------------------------- instructions
EXAMPLE_MAP = """\
.......
.....P.
.##....
.......
N......
"""
EXAMPLE_PATH = [(3, 1), (3, 2), (3, 3), (3, 4), (2, 4), (1, 4), (1, 5)]
EXAMPLE_PRESSES = ["right", "right", "up", "up", "up", "right"]  # the 3rd 'up' slipped right


class InstructionsView(ReadingView[InstructionsInfo]):
    """Paged instructions, with the legend of every glyph and a worked example beside them.

    Left shows an earlier page again (the view only; the engine only ever goes forward).
    """

    STEPS = (StepName.INSTRUCTIONS,)
    KEYS = (
        ViewKey(
            "continue",
            ("enter", "right", "space"),
            "Enter",
            lambda view: enter_text(view, view.forward_text()),
        ),
        ViewKey("back", ("left",), "{left}", "previous page"),
        SCROLL,
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.shown_page = step.info.page

    def compose(self) -> ComposeResult:
        glyphs = self.host.glyphs
        with Horizontal():
            with Scroll(classes="reading", id="instructions-text"):
                yield Plain("", id="page-text", classes="reading-text")
            with Vertical(id="instructions-side"):
                yield Plain(Text("Legend", style="bold"))
                yield Plain(legend_text(glyphs), id="legend")
                yield Plain(Text("Worked example", style="bold"), id="example-title")
                yield GridView(parse_map(EXAMPLE_MAP, "example"), glyphs, id="example-grid")
                yield Plain(self._example_caption(), id="example-caption")

    def _example_caption(self) -> Text:
        glyphs = self.host.glyphs
        world = GridWorld(parse_map(EXAMPLE_MAP, "example"), self.host.config.slip)
        budget = BudgetTable(world, self.host.config.budget).for_start(
            world.map.state(EXAMPLE_PATH[0])
        )
        return styled(
            "Start ",
            (glyphs.start, PALETTE["start"]),
            f": budget {budget.moves} moves, ",
            (glyphs.preferred, PALETTE["preferred"]),
            f" is within it. {len(EXAMPLE_PRESSES)} "
            "presses, one slip (an up went right); it reached ",
            (glyphs.preferred, PALETTE["preferred"]),
            ": a valid demonstration.",
        )

    def on_mount(self) -> None:
        glyphs = self.host.glyphs
        marks = trail_marks(EXAMPLE_PATH, glyphs, "trail")
        marks[EXAMPLE_PATH[0]] = (glyphs.start, "start")
        self.query_one("#example-grid", GridView).show(marks)
        super().on_mount()

    def update_step(self, step, records):
        self.shown_page = step.info.page
        super().update_step(step, records)

    def refresh_view(self) -> None:
        pages = self.host.config.texts.instructions
        page = self.shown_page
        text = pages[page - 1] if 0 < page <= len(pages) else self.step.info.text
        self.query_one("#page-text", Plain).update(Hanging(self.host.shown_text(text)))
        self.query_one("#instructions-text", Scroll).reset_seen()
        self.host.refresh_bars()

    def title(self) -> str:
        return f"Instructions{self.host.sep}page {self.shown_page} of {self.step.info.pages}"

    def forward_text(self) -> str:
        last = self.step.info.page == self.step.info.pages
        return (
            "start the practice" if last and self.shown_page == self.step.info.page else "next page"
        )

    def do_continue(self, key: str) -> None:
        if not read_on(self):
            return
        if self.shown_page < self.step.info.page:
            self.shown_page += 1
            self.refresh_view()
        else:
            self.submit(EventType.CONTINUE)

    def do_back(self, key: str) -> None:
        if self.shown_page > 1:
            self.shown_page -= 1
            self.refresh_view()


# --------------------------------------------------------------------- performance
def performance_table(history: Sequence[dict], threshold: float, ascii_only: bool) -> Text:
    """The robot's performance after each set so far, with a bar per set."""
    text = Text()
    text.append(" set  demonstrations  performance\n", style="bold")
    for entry in history[-12:]:
        share = float(entry["performance"])
        text.append(f" {entry['set']:>3}  {entry['demonstrations']:>14}  ")
        text.append_text(progress_bar(share, 1, 30, glyphs_for(ascii_only), PALETTE["preferred"]))
        text.append(f" {share:6.1%}\n")
    if len(history) > 12:
        text.append(f" (the first {len(history) - 12} sets are not shown)\n", style="italic")
    text.append(f"\n The teaching task ends when the performance is above {threshold:.0%}.\n")
    return text


class PerformanceView(ReadingView[PerformanceInfo]):
    STEPS = (StepName.PERFORMANCE,)
    KEYS = TextView.KEYS

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading"):
            yield Plain("", id="performance-head", classes="headline")
            yield Plain("", id="performance-table")
            yield Plain("", id="performance-note")

    def refresh_view(self) -> None:
        info = self.step.info
        history = info.history
        latest = history[-1]["performance"] if history else 0.0
        self.query_one("#performance-head", Plain).update(
            Text(f"Robot performance after set {info.set}: {latest:.0%}", style="bold")
        )
        self.query_one("#performance-table", Plain).update(
            performance_table(history, info.threshold, self.host.ascii_only)
        )
        meaning = SUCCESS_MEANINGS[self.host.config.performance]
        note = (
            "The performance is the share of cells from which the robot, moving without "
            f"slipping, is successful: {meaning}."
        )
        if not info.task_ended and info.set < self.host.config.min_sets:
            note += (
                f"\n\nTeaching goes on for at least {self.host.config.min_sets} sets, "
                "whatever the performance."
            )
        if info.threshold_reached and info.task_ended:
            note += (
                f"\n\nThe robot's performance is above {info.threshold:.0%}: "
                "the teaching task is done."
            )
        elif info.task_ended:
            note += "\n\nThat was the last demonstration set: the teaching task is done."
        self.query_one("#performance-note", Plain).update(note)

    def title(self) -> str:
        return f"Robot performance{self.host.sep}set {self.step.info.set}"

    def do_continue(self, key: str) -> None:
        if read_on(self):
            self.submit(EventType.CONTINUE)


AFTER_TASK_HEAD = "The teaching task has ended. Choose what happens next:\n"


class AfterTaskView(ReadingView[AfterTaskInfo]):
    """The teaching task has ended: continue teaching voluntarily, or finish."""

    STEPS = (StepName.AFTER_TASK,)
    CHOICES = (
        (
            "continue",
            "Continue teaching: {per_set} more demonstrations, then the robot "
            "learns again and you choose again",
        ),
        (
            "finish",
            "Finish teaching: the robot stays as it is now, and you go on to the final predictions",
        ),
    )
    KEYS = (
        ViewKey("choose_continue", ("c",), "c", "keep teaching"),
        ViewKey("choose_finish", ("f",), "f", "finish"),
        ViewKey("confirm", ("enter",), "Enter", "confirm"),
        ViewKey("toggle", ("up", "down", "left", "right"), "{updown}", "choose"),
        ViewKey("scroll", tuple(SCROLL_KEYS), "", ""),
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.choice: str | None = None

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading"):
            yield Plain("", id="after-head")
            yield Plain("", id="after-table")
            yield Plain("", id="after-choices")

    def refresh_view(self) -> None:
        info = self.step.info
        self.query_one("#after-head", Plain).update(Text(AFTER_TASK_HEAD, style="bold"))
        self.query_one("#after-table", Plain).update(
            performance_table(
                info.history, self.host.config.performance_threshold, self.host.ascii_only
            )
        )
        text = Text("\n")
        for value, label in self.CHOICES:
            key = self.key_for(f"choose_{value}")
            chosen = self.choice == value
            text.append(" > " if chosen else "   ", style="bold")
            text.append(f"{key}", style="bold reverse")
            label = label.format(per_set=self.host.config.demos_per_set)
            text.append(f"  {label}\n", style="bold" if chosen else "")
        text.append("\nPress c or f to choose, then Enter to confirm.")
        self.query_one("#after-choices", Plain).update(text)

    def title(self) -> str:
        return "Teaching task ended"

    def _choose(self, choice: str) -> None:
        self.choice = choice
        self.refresh_view()

    def do_choose_continue(self, key: str) -> None:
        self._choose("continue")

    def do_choose_finish(self, key: str) -> None:
        self._choose("finish")

    def do_toggle(self, key: str) -> None:
        self._choose("finish" if self.choice == AfterTaskChoice.CONTINUE else "continue")

    def do_confirm(self, key: str) -> None:
        if self.choice is None:
            self.say("Press c to keep teaching or f to finish first.", "warn")
        else:
            self.submit(EventType.AFTER_TASK, {"choice": self.choice})


class EndedView(StepView[EndedInfo]):
    """The end of a session; of a within design's block that is not the last, the screen
    between the blocks (Enter begins the next block, on its new map)."""

    STEPS = (StepName.ENDED,)
    KEYS = (
        ViewKey(
            "close",
            ("enter", "q"),
            "Enter",
            lambda view: (
                f"begin part {view.next_block}" if view.next_block else "close the program"
            ),
        ),
    )
    TEXTS = {
        "completed": "The session is complete. Thank you for taking part!\n\n"
        "Please let the researcher know that you have finished.",
        "declined": "You chose not to take part. Thank you for your time.\n\n"
        "Please let the researcher know.",
        "aborted": "The session was ended by the experimenter.",
        "quit": "The session is saved and can be resumed.",
    }

    @property
    def next_block(self) -> int | None:
        """The block that starts when this screen is left (`LfdApp.next_block`), or None."""
        return self.host.next_block()

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading"):
            if self.next_block:
                yield Plain(
                    between_blocks_text(self.next_block - 1, design_of(self.host.config).count),
                    classes="headline",
                )
                return
            yield Plain(
                self.TEXTS.get(self.step.info.how, "The session has ended."), classes="headline"
            )
            config = self.host.config
            if self.step.info.how == SessionEnd.COMPLETED and (
                config.completion_code or config.completion_url
            ):
                yield Plain(
                    completion_text(
                        config.completion_code, config.completion_url, self.host.redirects()
                    ),
                    classes="completion",
                )

    def title(self) -> str:
        return f"Part {self.next_block - 1} done" if self.next_block else "Session ended"

    def do_close(self, key: str) -> None:
        self.host.leave()


def between_blocks_text(done: int, count: int) -> str:
    """What a participant reads between the blocks of a within design, after part `done`."""
    return (
        f"Part {done} of {count} is complete. Thank you!\n\n"
        f"Next, part {done + 1}: the same kind of task on a new map, with a new robot that "
        "has learnt nothing yet. It learns only from the demonstrations you give it from "
        "now on.\n\nTake a short break if you like. Press Enter when you are ready to "
        f"begin part {done + 1}."
    )
