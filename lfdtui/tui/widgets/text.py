"""Text widgets that never parse markup (a participant text or a glyph like ``[R]`` stays as it
is)."""

from __future__ import annotations

import re
import textwrap

from rich.measure import Measurement
from rich.text import Text
from textual.containers import VerticalScroll
from textual.message import Message
from textual.scrollbar import ScrollBarRender
from textual.widgets import Static

from lfdtui.glyphs import PALETTE, Glyphs, legend


class Plain(Static):
    """A Static whose string content is shown literally (markup off)."""

    def __init__(self, content="", **kwargs):
        kwargs.setdefault("markup", False)
        super().__init__(content, **kwargs)


class AsciiScrollBarRender(ScrollBarRender):
    """A scroll bar without the Unicode eighth blocks (--ascii): whole cells only."""

    VERTICAL_BARS = [" "] * 8
    HORIZONTAL_BARS = [" "] * 8


class Scroll(VerticalScroll, can_focus=False):
    """A scrolling column that never takes the focus (the step view keeps it and scrolls it).

    It remembers which of its rows have been on screen, so a view can tell whether the whole
    text was shown (`fully_shown`) and show the first row not yet seen (`show_unseen`).
    """

    def on_mount(self) -> None:
        if getattr(self.app, "ascii_only", False):
            # This view's scrollbars only (`ScrollBar.renderer` is a class variable: everyone's)
            vars(self.vertical_scrollbar)["renderer"] = AsciiScrollBarRender
            vars(self.horizontal_scrollbar)["renderer"] = AsciiScrollBarRender

    class Moved(Message):
        """The rows in view (or the content) changed: the key bar may need updating."""

    def __init__(self, *children, **kwargs):
        super().__init__(*children, **kwargs)
        self._seen: set[int] = set()

    def _note_rows(self) -> None:
        # After the refresh: a layout pass in between may give a size never drawn.
        self.call_after_refresh(self._noted)

    def _noted(self) -> None:
        self._note_in_view()
        self.post_message(self.Moved())

    def _note_in_view(self) -> None:
        """The rows in view now are on screen: remember them."""
        height = self.container_size.height
        if height > 0 and self.virtual_size.height > 0:
            top = round(self.scroll_y)
            self._seen.update(range(top, top + height))

    def watch_scroll_y(self, old_value: float, new_value: float) -> None:
        super().watch_scroll_y(old_value, new_value)
        self._note_rows()

    def watch_virtual_size(self) -> None:
        self._note_rows()

    def on_resize(self) -> None:
        self._note_rows()

    def reset_seen(self) -> None:
        """The content was replaced: nothing of it has been seen yet (then the top is)."""
        self._seen.clear()
        # At once: a deferred scroll would let the rows in view before it count as seen.
        self.scroll_home(animate=False, immediate=True)
        self._note_rows()

    def first_unseen(self) -> int | None:
        """The first row never shown, None when every row was on screen (0 before layout)."""
        self._note_in_view()
        total = self.virtual_size.height
        if total == 0 or self.container_size.height == 0:
            return 0
        return next((row for row in range(total) if row not in self._seen), None)

    @property
    def fully_shown(self) -> bool:
        return self.first_unseen() is None

    def show_unseen(self) -> None:
        """Scroll so that the first row not yet seen is at the top (or the end is in view)."""
        row = self.first_unseen()
        if row is not None:
            self.scroll_to(y=row, animate=False, immediate=True)
            self._note_rows()

    def unseen_screens(self) -> int:
        """How many `show_unseen` calls it takes until every row was on screen."""
        total, height = self.virtual_size.height, self.container_size.height
        row = self.first_unseen()
        if row is None or height == 0:
            return 0
        seen, count = set(self._seen), 0
        while row is not None:
            top = min(row, max(0, total - height))
            seen.update(range(top, top + height))
            count += 1
            row = next((r for r in range(total) if r not in seen), None)
        return count


LIST_ITEM = re.compile(r"(\s*(?:[-*]|\d+[.)])\s+|\s+)")
"""The start of a list item: indentation and a bullet ('-', '*', '1.'), or indentation alone."""


class Hanging:
    """A text wrapped to the width it is drawn at, each list item's continuation lines
    indented under the item's first word (a hanging indent), every other line as it is."""

    def __init__(self, text: str, style: str = ""):
        self.text, self.style = text, style

    def __str__(self) -> str:
        return self.text

    def __rich_console__(self, console, options):
        width = max(8, options.max_width)
        lines = []
        for line in self.text.split("\n"):
            start = LIST_ITEM.match(line)
            indent = " " * len(start.group(1)) if start else ""
            lines += textwrap.wrap(
                line, width, subsequent_indent=indent, break_on_hyphens=False, break_long_words=True
            ) or [""]
        yield Text("\n".join(lines), style=self.style)

    def __rich_measure__(self, console, options):
        longest = max((len(line) for line in self.text.split("\n")), default=0)
        return Measurement(min(8, options.max_width), min(longest, options.max_width))


def styled(*parts: tuple[str, str] | str) -> Text:
    """A Text from plain strings and (string, style) pairs; strings are never markup."""
    text = Text()
    for part in parts:
        if isinstance(part, tuple):
            text.append(part[0], style=part[1])
        else:
            text.append(part)
    return text


def legend_text(glyphs: Glyphs, roles: tuple[str, ...] | None = None) -> Text:
    """The legend: one line per glyph the grid may show (optionally only some roles)."""
    text = Text()
    for glyph, role, meaning in legend(glyphs):
        if roles is not None and role not in roles:
            continue
        if text:
            text.append("\n")
        text.append(f"{glyph:<4}" if len(glyph) == 1 else f"{glyph} ", style=PALETTE[role])
        text.append(meaning)
    return text


def progress_bar(done: float, total: float, width: int, glyphs: Glyphs, style: str) -> Text:
    """A bar of `width` cells, filled in `style` for `done` out of `total` (the rest dim)."""
    filled = round(width * done / max(1, total))
    full, empty = glyphs.bar
    text = Text()
    text.append(full * filled, style=style)
    text.append(empty * (width - filled), style=PALETTE["free"])
    return text


def fitting_hints(
    hints: list[tuple[str, str]], always: list[tuple[str, str]], width: int
) -> list[tuple[str, str]]:
    """`hints` then `always`, leaving out hints from the end of `hints` until the key bar
    fits `width` columns (the help key lists them all); `always` is never left out."""
    hints = list(hints)
    while hints and len(key_hints(hints + always).plain) > width:
        hints.pop()
    return hints + always


def key_hints(hints: list[tuple[str, str]]) -> Text:
    """The key bar: 'key what  key what ...'."""
    text = Text(no_wrap=True, overflow="ellipsis")
    for i, (keys, what) in enumerate(hints):
        if i:
            text.append("  ")
        text.append(keys, style="bold reverse")
        text.append(" " + what)
    return text
