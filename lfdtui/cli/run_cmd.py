"""`lfdtui run`: a new session in the terminal app."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer

from lfdtui.errors import LfdError


def check_terminal() -> None:
    """Refuse to start without a terminal (e.g. `ssh -T`, or input from a pipe): the app would
    draw escape codes into a pipe and wait for keys that never come.

    The app reads keys from stdin and draws on stdout (lfdtui.tui.driver), so stderr may go
    to a file (``2>errors.log``). A web driver (``lfdtui serve`` sets TEXTUAL_DRIVER for each
    browser tab's process) needs neither to be a terminal.
    """
    if os.environ.get("TEXTUAL_DRIVER"):
        return
    streams = (sys.__stdin__, sys.__stdout__)
    if not all(stream is not None and stream.isatty() for stream in streams):
        raise LfdError("the study app needs a terminal (its input and output are not one)",
                       hint="over SSH connect with ssh -t; for a session without a screen "
                            "use lfdtui simulate")


def check_statement_filled(config, study: Optional[Path]) -> None:
    """Refuse a study whose explanatory statement still has template parts ([name, email]):
    participants must not consent to a statement without the researchers' contacts."""
    from lfdtui.study.config import unfilled_parts

    parts = [part for key, part in unfilled_parts(config) if key == "texts.explanatory_statement"]
    if parts:
        raise LfdError(f"the explanatory statement still has template parts: {', '.join(parts)}",
                       where=f"{study or 'the default study'}: texts.explanatory_statement",
                       hint="fill them in a study file (lfdtui study show --toml > study.toml), "
                            "or add --pilot for a pilot session")


def run(
    participant: Optional[str] = typer.Option(None, "--participant", "-p", help="The participant "
                                              "id (asked on the first screen when omitted)."),
    condition: Optional[str] = typer.Option(None, "--condition", help="ef, nf, or auto (balanced "
                                            "by the sessions folder's ledger); default: the "
                                            "study file's [study] condition."),
    study: Optional[Path] = typer.Option(None, "--study", help="Study file (default: the packaged "
                                         "default study)."),
    sessions: Optional[Path] = typer.Option(None, "--sessions", help="Folder of session logs "
                                            "(default: $LFDTUI_SESSIONS or ./sessions)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="The session's random seed "
                                       "(default: a fresh random one, logged in the header)."),
    ascii_only: bool = typer.Option(False, "--ascii", help="Plain ASCII characters only, for "
                                    "terminals without Unicode."),
    pilot: bool = typer.Option(False, "--pilot", help="A pilot session: run even though the "
                               "explanatory statement still has template parts such as "
                               "[name, email]."),
) -> None:
    """Run a study session for one participant in the terminal app (keyboard only).

    The session is logged event by event (every line fsynced) in the sessions folder; quitting
    (ctrl+q, confirmed) keeps it resumable with `lfdtui resume ID`. Needs a terminal of at
    least 80 x 24.

    Example: lfdtui run --participant P01 --condition ef --sessions sessions/
    """
    from lfdtui.cli.session_cmd import default_sessions_dir
    from lfdtui.study.config import load_study
    from lfdtui.study.ids import check_participant_id
    from lfdtui.study.log import check_folder_writable
    from lfdtui.study.session import existing_session_problem

    config = load_study(study)
    if not pilot and not os.environ.get("LFDTUI_SERVED"):
        check_statement_filled(config, study)
    if condition is not None and condition not in ("ef", "nf", "auto"):
        raise LfdError(f"unknown condition {condition!r}", where="--condition",
                       hint="use ef, nf or auto")
    folder = sessions or default_sessions_dir()
    if participant is not None:
        check_participant_id(participant)
        problem = existing_session_problem(folder, participant)
        if problem:
            raise LfdError(problem, where=str(folder))
    check_folder_writable(folder)  # refuse a read-only or full folder before the app opens
    check_terminal()
    if os.environ.get("LFDTUI_SERVED"):     # a browser tab of `lfdtui serve`
        from lfdtui.cli.serve_cmd import exit_with_server
        exit_with_server()
    from lfdtui.tui.app import run_new, wants_ascii

    served = bool(os.environ.get("LFDTUI_SERVED"))     # a kiosk tab of `lfdtui serve --open`
    run_new(config, folder, participant, condition or config.condition, seed,
            ascii_only or wants_ascii(), header_extra={"entry": "kiosk"} if served else None)
