"""The base of every step view: renders one engine step and turns keys into engine events.

A view holds the focus while it is shown, so every key reaches its `on_key` (keys pressed in
an inner Input reach the Input first). A view adds no study logic: whatever it submits goes
through its host's `submit` (the app's), which refuses events the engine does not expect now.
A view sees its host only as a `ViewHost`, and what it draws as its `Step` and `Scene`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Protocol

from textual import events
from textual.containers import Vertical

from lfdtui.glyphs import Glyphs
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import StudyConfig
from lfdtui.study.engine import DemoState
from lfdtui.study.steps import InfoT, Step
from lfdtui.tui.keys import key_text
from lfdtui.tui.widgets.text import Scroll
from lfdtui.world import GridWorld

MAX_DEFERRALS = 20
"""At most this many refreshes in a row a key waits for a text to be laid out."""


class ViewHost(Protocol):
    """What a step view may use of the app that shows it."""

    glyphs: Glyphs
    ascii_only: bool
    config: StudyConfig

    @property
    def animation(self) -> str: ...  # 'full', 'reduced' or 'none'

    @property
    def sep(self) -> str: ...  # between the parts of a title

    @property
    def current_view(self) -> Any: ...  # the step view shown now (or None)

    @property
    def study_on_top(self) -> bool: ...  # no dialog covers the step views

    def submit(self, event_type: str, data: dict | None = None) -> bool: ...

    def confirm(
        self,
        message: str,
        callback: Callable[[bool | None], None],
        yes: str = "yes",
        no: str = "no",
        title: str = "",
    ) -> None: ...

    def say(self, text: str, kind: str = "info") -> None: ...

    def refresh_bars(self) -> None: ...

    def accepts_participant_keys(self, view: Any) -> bool: ...

    @property
    def keeps_keys(self) -> bool: ...  # keys wait for an event in progress

    def keep_key(self, key: events.Key) -> None: ...  # hand it on once that event is done

    def shown_text(self, text: str) -> str: ...  # a study text with the goals' looks

    def redirects(self) -> bool: ...  # the end sends the browser on

    def leave(self) -> None: ...  # Enter on the end screen

    def next_block(self) -> int | None: ...  # the within design's block after this

    def start_session(self, participant: str) -> str | None: ...


@dataclass(frozen=True)
class Scene:
    """What a step is drawn on: the world of its map (practice or study), that map's budget
    table, and the demonstration in progress (the engine's, read only; None outside one)."""

    world: GridWorld
    budgets: BudgetTable
    demo: DemoState | None = None


ViewText = str | Callable[[Any], str]
"""A text, or the function of a view that writes it now (called with the view whose key table
holds the row: its own class, which a row of the table cannot name)."""


@dataclass(frozen=True)
class ViewKey:
    """One row of a view's key table: the keys, what they do, and how the key bar and the
    help screen write them. The view's dispatch (`press`), key bar (`hints`), help
    (`help_lines`) and the pilot's keys for an event (`key_for`) all come from the table.

    `label`'s "{arrows}" (and the other fields of `lfdtui.tui.keys.KEY_TEXTS`) are written as
    the drawing writes them. `hint` is the key bar's text ("": not on the bar), `help` the help
    screen's (default: the hint); either may be a function of the view. `when` names a view
    property the row needs (a leading "!" negates it): the row does nothing, and is neither
    on the bar nor in the help, while it is false; `bar_when` only hides it from the bar.
    A row without keys only documents keys an inner widget handles (an Input's Enter). The
    row's keys call the view's method ``do_<id>(key)``; it returns False if the key was not
    used after all (anything else: used).
    """

    id: str
    keys: tuple[str, ...]
    label: str
    hint: ViewText = ""
    help: ViewText = ""
    help_label: str = ""
    when: str = ""
    bar_when: str = ""


class StepView(Vertical, Generic[InfoT], can_focus=True):
    """One step of the study on screen; a view of one kind of step is a ``StepView[ItsInfo]``
    (the app picks the view for a step by its name, `STEPS`, so the info is of that kind)."""

    STEPS: tuple[str, ...] = ()
    """The engine step names this view renders."""
    KEYS: tuple[ViewKey, ...] = ()
    """The view's keys (see ViewKey), in the order the key bar and the help list them."""

    def __init__(
        self,
        step: Step[InfoT] | None,
        records: list[dict] | None = None,
        scene: Scene | None = None,
    ):
        super().__init__(classes="step-view")
        self._step = step
        self.records = list(records or [])
        self.scene = scene
        self._deferred = 0  # keys put off in a row until the text was laid out

    @property
    def step(self) -> Step[InfoT]:
        """The step shown (only the participant-id view, before any session, has none)."""
        if self._step is None:
            raise AttributeError(f"{type(self).__name__} shows no step")
        return self._step

    @property
    def host(self) -> ViewHost:
        """The app, as far as a view may use it."""
        return self.app  # type: ignore[return-value]

    # ----------------------------------------------------------- to override
    def title(self) -> str:
        """The top bar's text for this step."""
        return ""

    def hints(self) -> list[tuple[str, str]]:
        """(keys, what they do) for the key bar."""
        rows = [
            (self._key_text(row.label), self._text(row.hint))
            for row in self.KEYS
            if row.hint and self._holds(row.when) and self._holds(row.bar_when)
        ]
        return [(keys, what) for keys, what in rows if what]  # "": not now

    def help_lines(self) -> list[tuple[str, str]]:
        """(keys, what they do) for the help screen."""
        return [
            (self._key_text(row.help_label or row.label), self._text(row.help or row.hint))
            for row in self.KEYS
            if (row.help or row.hint) and self._holds(row.when)
        ]

    def key_for(self, row_id: str) -> str:
        """The (first) key of the row `row_id`: what the pilot presses to do that."""
        return next(row.keys[0] for row in self.KEYS if row.id == row_id)

    def _holds(self, condition: str) -> bool:
        if not condition:
            return True
        return (
            not getattr(self, condition[1:])
            if condition.startswith("!")
            else bool(getattr(self, condition))
        )

    def _text(self, text: ViewText) -> str:
        return text(self) if callable(text) else text

    def _key_text(self, label: str) -> str:
        return key_text(label, self.host.ascii_only)

    def show_step(self, step: Step[InfoT], records: list[dict], scene: Scene | None) -> None:
        """The host's call: the engine moved on within this view's step (see update_step)."""
        self.scene = scene
        self.update_step(step, records)

    def update_step(self, step: Step[InfoT], records: list[dict]) -> None:
        """The engine moved to another step of the same name (a new page, attempt, state)."""
        self._step = step
        self.records = list(records)
        self.refresh_view()

    def refresh_view(self) -> None:
        """Redraw from `self.step` (called after mounting and after every update)."""

    def press(self, key: str, character: str | None) -> bool:
        """React to a key through the key table; True when the key was used."""
        for row in self.KEYS:
            if key in row.keys and self._holds(row.when):
                return getattr(self, f"do_{row.id}")(key) is not False
        return False

    def focus_default(self) -> None:
        """Give this view the focus now (not later: keys already queued must reach it)."""
        if self.is_attached:  # (a call scheduled before the view was replaced: nothing)
            self.screen.set_focus(self, scroll_visible=False)

    # ------------------------------------------------------------------ shared
    def on_mount(self) -> None:
        self.refresh_view()

    def say(self, text: str, kind: str = "info") -> None:
        self.host.say(text, kind)

    def _text_not_laid_out(self) -> bool:
        return any(
            scroll.container_size.height == 0 or scroll.virtual_size.height == 0
            for scroll in self.query(Scroll)
        )

    def on_scroll_moved(self, event) -> None:
        """A text of this view scrolled or was laid out: the key bar may change ('more below')."""
        event.stop()
        if self.is_mounted and self.host.current_view is self:
            self.host.refresh_bars()

    def submit(self, event_type: str, data: dict | None = None) -> bool:
        return self.host.submit(event_type, data or {})

    def _repost(self, event: events.Key, post: Callable[[events.Key], object]) -> None:
        """Take `event` from here and `post` a copy of it (from the app, as the driver does)."""
        event.stop()
        event.prevent_default()
        key = events.Key(event.key, event.character)
        key.set_sender(self.app)
        post(key)

    async def on_key(self, event: events.Key) -> None:
        current = self.host.current_view
        if current is not self and current is not None and self.host.study_on_top:
            # Typed ahead of a step change (keys are queued on the view that had the focus
            # when they arrived): it belongs to the view shown now, in the order typed.
            self._repost(event, current.post_message)
            return
        if self.host.keeps_keys and self.host.study_on_top:
            self._repost(event, self.host.keep_key)  # typed while a move is processed
            return
        if not self.host.accepts_participant_keys(self):
            return
        if self._text_not_laid_out() and self._deferred < MAX_DEFERRALS:
            # Typed ahead onto a screen whose text is not laid out yet: whether the text fits
            # (and so whether Enter goes on) is not known. Handle the key after the next
            # refresh, as if it had been typed once the screen was there (order is kept).
            self._deferred += 1
            self._repost(event, lambda key: self.call_after_refresh(self.post_message, key))
            return
        self._deferred = 0
        if self.press(event.key, event.character):
            event.stop()
            event.prevent_default()
