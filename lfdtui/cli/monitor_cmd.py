"""`lfdtui monitor`: watch the sessions of a folder live (a Textual screen, or JSON)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lfdtui.cli.common import SESSIONS_DEFAULT_TEXT, check_terminal, sessions_folder
from lfdtui.errors import LfdError


def monitor(
    sessions: Path | None = typer.Argument(
        None, metavar="[SESSIONS]", help=f"The sessions folder (default: {SESSIONS_DEFAULT_TEXT})."
    ),
    as_json: bool = typer.Option(
        False,
        "--json",
        help="Print every session's state once as "
        "JSON (for scripts) instead of the live screen: an object "
        "with 'sessions' (one object per log) and 'unreadable'.",
    ),
    stalled_after: float = typer.Option(
        10.0,
        "--stalled-after",
        min=0.0,
        help="Minutes without an event before a running session is flagged stalled.",
    ),
) -> None:
    """Watch the sessions in progress live: who, condition, step, set, performance,
    demonstrations, last activity, whether their process is alive, stalled or dropped.

    Enter on a session follows its log as it grows (like tail -f); Escape goes back, q quits.
    Works at 80x24 over SSH. Reads the logs only, never writes them.

    Example: lfdtui monitor sessions/ --stalled-after 5
    """
    from lfdtui.store.progress import folder_progress

    folder = sessions_folder(sessions)
    if not folder.is_dir():
        raise LfdError("no such sessions folder", where=str(folder))
    if as_json:
        rows, problems = folder_progress(folder, stalled_after=stalled_after * 60)
        typer.echo(
            json.dumps({"sessions": [r.as_dict() for r in rows], "unreadable": problems}, indent=1)
        )
        return
    from lfdtui.tui.monitor import MonitorApp

    check_terminal()
    MonitorApp(folder, stalled_after * 60).run(mouse=False)
