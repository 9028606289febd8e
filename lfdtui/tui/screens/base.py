"""The base of every step view: renders one engine step and turns keys into engine events.

A view holds the focus while it is shown, so every key reaches its `on_key` (keys pressed in
an inner Input reach the Input first). A view adds no study logic: whatever it submits goes
through `LfdApp.submit`, which refuses events the engine does not expect now.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events
from textual.containers import Vertical

from lfdtui.study.engine import Step
from lfdtui.tui.widgets.text import Scroll

MAX_DEFERRALS = 20
"""At most this many refreshes in a row a key waits for a text to be laid out."""

if TYPE_CHECKING:  # pragma: no cover
    from lfdtui.tui.app import LfdApp


class StepView(Vertical, can_focus=True):
    """One step of the study on screen."""

    STEPS: tuple[str, ...] = ()
    """The engine step names this view renders."""

    def __init__(self, step: Step | None, records: list[dict] | None = None):
        super().__init__(classes="step-view")
        self.step = step
        self.records = list(records or [])
        self._deferred = 0   # keys put off in a row until the text was laid out

    @property
    def lfd(self) -> "LfdApp":
        return self.app  # type: ignore[return-value]

    # ----------------------------------------------------------- to override
    def title(self) -> str:
        """The top bar's text for this step."""
        return ""

    def hints(self) -> list[tuple[str, str]]:
        """(keys, what they do) for the key bar."""
        return []

    def help_lines(self) -> list[tuple[str, str]]:
        """(keys, what they do) for the help screen; defaults to the key bar's hints."""
        return self.hints()

    def update_step(self, step: Step, records: list[dict]) -> None:
        """The engine moved to another step of the same name (a new page, attempt, state)."""
        self.step = step
        self.records = list(records)
        self.refresh_view()

    def refresh_view(self) -> None:
        """Redraw from `self.step` (called after mounting and after every update)."""

    def press(self, key: str, character: str | None) -> bool:
        """React to a key; True when the key was used."""
        return False

    def focus_default(self) -> None:
        """Give this view the focus now (not later: keys already queued must reach it)."""
        if self.is_attached:       # (a call scheduled before the view was replaced: nothing)
            self.screen.set_focus(self, scroll_visible=False)

    # ------------------------------------------------------------------ shared
    def on_mount(self) -> None:
        self.refresh_view()

    def say(self, text: str, kind: str = "info") -> None:
        self.lfd.say(text, kind)

    def _text_not_laid_out(self) -> bool:
        return any(scroll.container_size.height == 0 or scroll.virtual_size.height == 0
                   for scroll in self.query(Scroll))

    def on_scroll_moved(self, event) -> None:
        """A text of this view scrolled or was laid out: the key bar may change ('more below')."""
        event.stop()
        if self.is_mounted and self.lfd.study_screen.view is self:
            self.lfd.refresh_bars()

    def submit(self, event_type: str, data: dict | None = None) -> bool:
        return self.lfd.submit(event_type, data or {})

    async def on_key(self, event: events.Key) -> None:
        current = self.lfd.study_screen.view
        if current is not self and current is not None and self.lfd.screen is self.lfd.study_screen:
            # Typed ahead of a step change (keys are queued on the view that had the focus
            # when they arrived): it belongs to the view shown now, in the order typed.
            event.stop()
            event.prevent_default()
            key = events.Key(event.key, event.character)
            key.set_sender(self.lfd)
            current.post_message(key)
            return
        if not self.lfd.accepts_participant_keys(self):
            return
        if self._text_not_laid_out() and self._deferred < MAX_DEFERRALS:
            # Typed ahead onto a screen whose text is not laid out yet: whether the text fits
            # (and so whether Enter goes on) is not known. Handle the key after the next
            # refresh, as if it had been typed once the screen was there (order is kept).
            self._deferred += 1
            event.stop()
            event.prevent_default()
            key = events.Key(event.key, event.character)
            key.set_sender(self.lfd)
            self.call_after_refresh(self.post_message, key)
            return
        self._deferred = 0
        if self.press(event.key, event.character):
            event.stop()
            event.prevent_default()
