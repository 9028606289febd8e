"""The one screen of a session: a top bar, the current step's view, a message line, the keys.

Step views are swapped inside it as the engine moves on, so dialogs opened on top of it
(help, quit, experimenter) never get in the way of a step change. Below 80 x 24 the view is
hidden behind a panel asking for a larger terminal.
"""

from __future__ import annotations

from typing import Protocol, cast

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Container
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.timer import Timer

from lfdtui.glyphs import glyphs_for
from lfdtui.tui.screens.base import StepView
from lfdtui.tui.widgets.text import Plain, fitting_hints, key_hints

MIN_SIZE = (80, 24)


class ScreenHost(Protocol):
    """What the study screen uses of its app (besides Textual's own: size, focus)."""

    ascii_only: bool

    def begin(self) -> None: ...  # show the first view

    def top_right(self) -> str: ...  # the top bar's right end

    def global_hints(self) -> list[tuple[str, str]]: ...  # keys that work everywhere

    def bar_status(self) -> str | None: ...  # instead of the view's keys


class StudyScreen(Screen):
    """Hosts the step views."""

    AUTO_FOCUS = None

    @property
    def host(self) -> ScreenHost:
        return cast(ScreenHost, self.app)

    def __init__(self) -> None:
        super().__init__()
        self.view: StepView | None = None
        self._spin = 0
        self._spin_timer: Timer | None = None
        self._busy_text = ""

    def compose(self) -> ComposeResult:
        yield Plain("", id="topbar")
        yield Container(id="view-host")
        yield Plain("", id="message")
        yield Plain("", id="keybar")
        yield Plain("", id="too-small")
        yield Plain("", id="busy")

    def on_mount(self) -> None:
        self._check_size()
        self.host.begin()

    def on_resize(self) -> None:
        self._check_size()
        if self.is_mounted:
            self.refresh_bars()

    def on_screen_suspend(self) -> None:
        """A dialog opened on top: its keys are in the dialog, not those of the screen below."""
        self.query_one("#keybar", Plain).update(Text("keys: see the dialog", style="italic"))

    def on_screen_resume(self) -> None:
        if self.is_mounted:
            self.refresh_bars()

    # -------------------------------------------------------------------- size
    @property
    def too_small(self) -> bool:
        width, height = self.app.size
        return width < MIN_SIZE[0] or height < MIN_SIZE[1]

    def _check_size(self) -> None:
        small = self.too_small
        width, height = self.app.size
        self.set_class(small, "-too-small")
        if small:
            self.query_one("#too-small", Plain).update(
                Text(
                    f"Please enlarge the terminal to at least {MIN_SIZE[0]} x {MIN_SIZE[1]}.\n\n"
                    f"It is {width} x {height} now.\n\n"
                    "The study continues where it was as soon as the window is large enough.",
                    justify="center",
                )
            )
        elif self.view is not None and self.app.focused is None:
            self.call_after_refresh(self.view.focus_default)

    # -------------------------------------------------------------------- views
    def set_view(self, view: StepView) -> None:
        """Replace the current step view by `view` and give it the focus."""
        host = self.query_one("#view-host", Container)
        old, self.view = self.view, view
        self.say("")
        if old is not None:
            old.remove()
        host.mount(view)
        self.refresh_bars()
        try:
            view.focus_default()
        except NoMatches:  # its focus target is not composed yet
            self.call_after_refresh(view.focus_default)
        self.call_after_refresh(self.refresh_bars)  # the keys may depend on the focus

    def refresh_bars(self) -> None:
        """Redraw the top bar and the key bar from the current view."""
        view = self.view
        host = self.host
        left = view.title() if view is not None else ""
        right = host.top_right()
        width = max(0, self.app.size.width - 2)
        room = max(1, width - len(right) - 1)
        bar = Text(no_wrap=True, overflow="ellipsis")
        bar.append(left[:room].ljust(room), style="bold")
        bar.append(" " + right)
        self.query_one("#topbar", Plain).update(bar)
        status = host.bar_status()
        hints = list(view.hints()) if view is not None and status is None else []
        keys = key_hints(fitting_hints(hints, host.global_hints(), width))
        if status is not None:  # e.g. a replay's position; the title keeps its room
            keys = Text(status + "  ", no_wrap=True, overflow="ellipsis", style="bold").append_text(
                keys
            )
        self.query_one("#keybar", Plain).update(keys)

    def say(self, text: str, kind: str = "info") -> None:
        """Show a one-line message under the view (kind: info, warn or error)."""
        message = self.query_one("#message", Plain)
        for name in ("info", "warn", "error"):
            message.set_class(name == kind, f"-{name}")
        message.update(Text(text))

    # --------------------------------------------------------------------- busy
    def set_busy(self, text: str | None) -> None:
        """Show (text) or hide (None) the 'robot is learning' panel with a spinner."""
        busy = self.query_one("#busy", Plain)
        if text is None:
            busy.display = False
            if self._spin_timer is not None:
                self._spin_timer.stop()
                self._spin_timer = None
            return
        self._busy_text = text
        busy.display = True
        self._spin_tick()
        if self._spin_timer is None:
            self._spin_timer = self.set_interval(0.1, self._spin_tick)

    def _spin_tick(self) -> None:
        frames = glyphs_for(self.host.ascii_only).spinner
        self._spin = (self._spin + 1) % len(frames)
        self.query_one("#busy", Plain).update(
            Text(f"{frames[self._spin]}  {self._busy_text}", justify="center")
        )
