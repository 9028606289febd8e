"""7-point scale questionnaires: the demographic items and the post-task survey (Q1-Q4 and the
optional free text)."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.widgets import Input

from lfdtui.glyphs import glyphs_for
from lfdtui.study.steps import ItemsInfo
from lfdtui.study.vocab import SCALE, SCALE_TEXT, SCALE_WORDS, StepName
from lfdtui.tui.keys import CERTAINTY_KEYS
from lfdtui.tui.screens.base import StepView, ViewKey
from lfdtui.tui.widgets.text import Plain, Scroll


def scale_text(
    item: dict, value: int | None, selected: bool, number: int, ascii_only: bool
) -> Text:
    """One item: its question, the 1-7 scale with the answer marked, and the end labels."""
    text = Text()
    pointer = glyphs_for(ascii_only).pointer
    text.append(f"{pointer if selected else ' '} {number}. ", style="bold" if selected else "")
    text.append(item["text"], style="bold" if selected else "")
    text.append("\n     ")
    for n in SCALE:
        if n == value:
            text.append(f"[{n}]", style="bold reverse")
        else:
            text.append(f" {n} ")
        text.append(" ")
    text.append(
        "   " + ("answered" if value else "not answered yet"), style="italic" if value else "bold"
    )
    style = "dim" if not selected else ""
    if len(item["low"]) + len(item["high"]) > 56:
        text.append(f"\n     1 = {item['low']}\n     7 = {item['high']}", style=style)
    else:
        text.append(f"\n     1 = {item['low']}   7 = {item['high']}", style=style)
    return text


class ScaleFormView(StepView[ItemsInfo]):
    """Items answered 1-7 (digits, or left/right), up/down to move, Enter to send."""

    STEPS = (StepName.DEMOGRAPHICS, StepName.SURVEY)
    KEYS = (
        ViewKey("type", (), "type", "your comments (optional)", when="in_feedback"),
        ViewKey("send_text", (), "Enter", "send", when="in_feedback"),  # the Input's Enter
        ViewKey("back", ("up",), "up", "back to the questions", when="in_feedback"),
        ViewKey(
            "answer",
            tuple(CERTAINTY_KEYS),
            f"{SCALE_TEXT} or {{leftright}}",
            "answer",
            "answer the marked question",
            help_label=SCALE_TEXT,
            when="!in_feedback",
        ),
        ViewKey("send", ("enter",), "Enter", "send", when="!in_feedback"),
        ViewKey("question", ("up", "down"), "{updown}", "question", when="!in_feedback"),
        ViewKey(
            "change",
            ("left", "right"),
            "{leftright}",
            help="change the marked answer by one",
            when="!in_feedback",
        ),
        ViewKey(
            "free_text",
            (),
            "down",
            help="after the last question: the free-text box (optional)",
            when="asks_feedback",
        ),
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.items = step.info.items
        self.answers: dict[str, int] = {}
        self.selected = 0
        self.missing_asked: int | None = None  # the unanswered item a message asks for
        self.feedback_prompt = (
            self.host.config.texts.feedback if step.name == StepName.SURVEY else ""
        )

    def compose(self) -> ComposeResult:
        with Scroll(classes="reading", id="form-scroll"):
            yield Plain(self._intro(), id="form-intro")
            for index in range(len(self.items)):
                yield Plain("", id=f"item-{index}", classes="scale-item")
            if self.feedback_prompt:
                yield Plain(self.feedback_prompt, id="feedback-prompt")
                yield Input(
                    placeholder="type here (optional), Enter to finish",
                    id="feedback",
                    max_length=2000,
                )

    def _intro(self) -> str:
        if self.step.name == StepName.DEMOGRAPHICS:
            return f"A few questions about you. Answer each on the scale from {SCALE_WORDS}."
        return f"A few questions about the task. Answer each on the scale from {SCALE_WORDS}."

    def title(self) -> str:
        return "About you" if self.step.name == StepName.DEMOGRAPHICS else "Questionnaire"

    @property
    def asks_feedback(self) -> bool:
        """The form ends with a free-text box (the survey's optional feedback)."""
        return bool(self.feedback_prompt)

    @property
    def in_feedback(self) -> bool:
        """The free-text box has the focus (its keys are its own, but for up)."""
        return self.is_mounted and self._in_feedback()

    def refresh_view(self) -> None:
        in_text = self._in_feedback()
        for index, item in enumerate(self.items):
            self.query_one(f"#item-{index}", Plain).update(
                scale_text(
                    item,
                    self.answers.get(item["id"]),
                    index == self.selected and not in_text,
                    index + 1,
                    self.host.ascii_only,
                )
            )

    def _in_feedback(self) -> bool:
        # The screen's focus, not the Input's `has_focus`: that changes only once the blur
        # event is handled, after a focus moved back to the questions was drawn.
        return bool(self.feedback_prompt) and self.screen.focused is self.query_one("#feedback")

    def _select(self, index: int) -> None:
        if index >= len(self.items) and self.feedback_prompt:
            self.screen.set_focus(self.query_one("#feedback", Input), scroll_visible=False)
            self.query_one("#feedback", Input).scroll_visible(animate=False)
        else:
            self.selected = max(0, min(index, len(self.items) - 1))
            if self.screen.focused is not self:
                self.screen.set_focus(self, scroll_visible=False)
            self.query_one(f"#item-{self.selected}", Plain).scroll_visible(animate=False)
        self.refresh_view()

    def do_back(self, key: str) -> None:
        self._select(len(self.items) - 1)

    def do_answer(self, key: str) -> None:
        self._answer(self.selected, CERTAINTY_KEYS[key])
        self._select(self.selected + 1)

    def do_change(self, key: str) -> None:
        item = self.items[self.selected]
        current = self.answers.get(item["id"], 4 if key == "left" else 3)
        self._answer(self.selected, max(1, min(7, current + (1 if key == "right" else -1))))
        self.refresh_view()

    def do_question(self, key: str) -> None:
        self._select(self.selected + (1 if key == "down" else -1))

    def do_send(self, key: str) -> None:
        self._send()

    def _answer(self, index: int, value: int) -> None:
        self.answers[self.items[index]["id"]] = value
        if self.missing_asked == index:  # the "please answer" message is answered
            self.missing_asked = None
            self.say("")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._send()

    def _send(self) -> None:
        missing = [i for i, item in enumerate(self.items) if item["id"] not in self.answers]
        if missing:
            self.say(
                f"Please answer question {missing[0] + 1} first (a digit from {SCALE_WORDS}).",
                "warn",
            )
            self.missing_asked = missing[0]
            self._select(missing[0])
            return
        data: dict[str, object] = {
            "answers": {item["id"]: self.answers[item["id"]] for item in self.items}
        }
        if self.step.name == StepName.SURVEY:
            data["feedback"] = (
                self.query_one("#feedback", Input).value if self.feedback_prompt else ""
            )
        self.submit(self.step.name, data)

    def on_descendant_focus(self) -> None:
        self.refresh_view()
        self.host.refresh_bars()

    def on_descendant_blur(self) -> None:
        self.refresh_view()
        self.call_after_refresh(self.host.refresh_bars)
