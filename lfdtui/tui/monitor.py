"""`lfdtui monitor`: the experimenter's live view of a sessions folder (read-only).

The table (one row per session, refreshed every second) shows who, condition, step, set,
performance, valid demonstrations, time since the last event, whether a live process holds the
session, and a flag (active, stalled, dropped, quit, completed, ...). Enter on a row watches
that session: its events as they are written, like ``tail -f``. Escape goes back, q quits.
Fits 80x24 (over SSH too); nothing is ever written.
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Log, Static

from lfdtui.store.log import RESERVED_KEYS, LogError
from lfdtui.store.progress import (
    STALLED_AFTER,
    SessionProgress,
    entry_of,
    folder_progress,
    session_progress,
)
from lfdtui.study.design import block_text

REFRESH_SECONDS = 1.0
COLUMNS = ("participant", "cond", "step", "set", "perf", "demos", "last", "holder", "flag")
FLAG_STYLES = {
    "active": "green",
    "stalled": "bold yellow",
    "dropped": "bold red",
    "completed": "cyan",
    "quit": "magenta",
    "aborted": "red",
    "declined": "dim",
}


def ago(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    seconds = max(0, int(seconds))
    if seconds < 120:
        return f"{seconds}s"
    return f"{seconds // 60}m" if seconds < 7200 else f"{seconds // 3600}h"


def row_cells(row: SessionProgress) -> tuple:
    perf = "-" if row.performance is None else f"{row.performance:.0%}"
    condition = f"{row.condition} {row.block}" if row.block else row.condition  # "ef 1/2"
    return (
        row.participant[:16],
        condition,
        row.step[:16],
        str(row.set or "-"),
        perf,
        str(row.demonstrations),
        ago(row.idle_seconds),
        "alive" if row.holder_alive else "-",
        Text(row.flag, style=FLAG_STYLES.get(row.flag, "")),
    )


def header_line(header: dict) -> str:
    """The follow view's line for a log's header: who, condition, how opened, when, and a
    within design's block."""
    block = block_text(header)
    return (
        f"header: participant={header.get('participant')} "
        f"condition={header.get('condition')} entry={entry_of(header)} "
        f"started_utc={header.get('started_utc')}" + (f" block={block}" if block else "")
    )


def event_line(event: dict) -> str:
    """One logged event as a line: time, type and its fields (long lists shortened)."""
    fields = []
    for key, value in event.items():
        if key in RESERVED_KEYS:
            continue
        text = json.dumps(value, separators=(",", ":"))
        fields.append(f"{key}={text if len(text) <= 30 else text[:27] + '...'}")
    return (
        f"{str(event.get('t_utc', ''))[11:19]} #{event.get('seq')} {event.get('type')} "
        + " ".join(fields)
    )


class WatchScreen(Screen):
    """One session's events as they are appended (complete lines only)."""

    BINDINGS = [Binding("escape,b", "app.pop_screen", "back to the list")]

    def __init__(self, path: Path):
        super().__init__()
        self.path, self.read_to, self.partial_line = path, 0, b""

    def compose(self) -> ComposeResult:
        yield Static(id="watch-title")
        yield Log(id="watch-log", auto_scroll=True)
        yield Footer()

    def on_mount(self) -> None:
        self.follow()
        self.set_interval(REFRESH_SECONDS / 2, self.follow)

    def follow(self) -> None:
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self.read_to)
                data = handle.read()
        except OSError as exc:
            self.query_one(Log).write_line(f"cannot read the log: {exc.strerror}")
            return
        self.read_to += len(data)
        if data or not self.read_to:
            self.show_state()
        *lines, self.partial_line = (self.partial_line + data).split(b"\n")
        for raw in lines:
            try:
                record = json.loads(raw.decode("utf-8"))
            except ValueError:
                continue
            if isinstance(record, dict):
                self.query_one(Log).write_line(
                    header_line(record) if record.get("type") == "header" else event_line(record)
                )

    def show_state(self) -> None:
        """The title line: the file, then where the session stands now."""
        try:
            row = session_progress(self.path)
        except (LogError, OSError):
            state = ""
        else:
            perf = "-" if row.performance is None else f"{row.performance:.0%}"
            state = (
                f"  {row.step}, set {row.set or '-'}, perf {perf}, "
                f"{row.demonstrations} demos, {row.flag}"
            )
        self.query_one("#watch-title", Static).update(
            Text(f"watching {self.path.name}", style="bold") + Text(state)
        )


class MonitorApp(App):
    """The sessions of one folder, live."""

    TITLE = "lfdtui monitor"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = [
        Binding("q", "quit", "quit"),
        # priority: before the table's own Enter, so the key bar shows it
        Binding("enter", "watch", "follow the session live", priority=True),
    ]
    CSS = "DataTable { height: 1fr; } #status { height: 1; } #watch-title { height: 1; }"

    def __init__(self, folder: Path, stalled_after: float = STALLED_AFTER):
        super().__init__()
        self.folder, self.stalled_after = folder, stalled_after
        self.rows: list[SessionProgress] = []

    def compose(self) -> ComposeResult:
        yield Static(id="status")
        yield DataTable(id="sessions", cursor_type="row", zebra_stripes=True)
        yield Footer()

    def on_mount(self) -> None:
        self.query_one(DataTable).add_columns(*COLUMNS)
        self.refresh_rows()
        self.set_interval(REFRESH_SECONDS, self.refresh_rows)

    def refresh_rows(self) -> None:
        rows, problems = folder_progress(self.folder, stalled_after=self.stalled_after)
        rows.sort(key=lambda r: r.file)
        table = self.query_one(DataTable)
        cursor = table.cursor_row
        table.clear()
        for row in rows:
            table.add_row(*row_cells(row), key=row.file)
        if rows:
            table.move_cursor(row=min(cursor, len(rows) - 1))
        self.rows = rows
        counts = {
            flag: sum(r.flag == flag for r in rows) for flag in ("active", "stalled", "dropped")
        }
        note = f"  ({len(problems)} unreadable)" if problems else ""
        self.query_one("#status", Static).update(
            f"{self.folder}  {len(rows)} sessions: "
            + ", ".join(f"{n} {k}" for k, n in counts.items())
            + note
        )

    def check_action(self, action: str, parameters: tuple) -> bool:
        """Enter follows a session from the list only (the key bar shows it there only)."""
        return action != "watch" or self.screen is self.screen_stack[0]

    def action_watch(self) -> None:
        table = self.query_one(DataTable)
        if self.rows and isinstance(self.screen, Screen) and self.screen is self.screen_stack[0]:
            self.push_screen(WatchScreen(self.folder / self.rows[table.cursor_row].file))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        self.action_watch()
