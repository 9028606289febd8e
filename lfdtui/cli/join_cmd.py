"""`lfdtui join`: a participant enters their own session with their link's code.

Over SSH (the ForceCommand recipe of docs/guide/deployment.md) it asks for the code; `lfdtui serve`
runs it for a tab whose link it has already checked (hidden options). Either way the participant's
session is started if new, resumed if interrupted, and shown finished (with the completion code) if
it ended. What it prints names no path and does not tell which ids or sessions exist: every
refusal is the same sentence.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import typer

from lfdtui.cli.common import (
    ConditionOption,
    PilotOption,
    SessionsAndLinksOption,
    StudyOption,
    assignment_mode,
    check_statement_filled,
    check_terminal,
    sessions_folder,
    warn_of_lab_wording,
)
from lfdtui.errors import LfdError
from lfdtui.safetext import plain
from lfdtui.store.locations import served

CODE_PROMPT = "Please type your participant code (from your invitation) and press Enter: "
REFUSED = (
    "That code or link does not open a study session. Check it and try again, or "
    "contact the researcher."
)
UNAVAILABLE = (
    "Your session cannot be opened right now. Please contact the researcher "
    "(nothing you did was lost)."
)
NOT_OPEN = (
    "This study is not open yet (its information sheet is not finished). Please "
    "contact the researcher."
)
"""What a participant is told when the study's statement still has template parts (the
researcher's `lfdtui study check` names them)."""
COME_BACK_BY_LINK = "To continue it later, open your link again."
COME_BACK_BY_CODE = "To continue it later, connect again and type your participant code."
"""How a participant comes back, as the quit dialog tells them (never a path or a command)."""
TRIES = 3
ENTRIES = ("link", "general_link")
"""How a participant came in: a personal link or code, or a platform's general link."""


class Refused(Exception):
    """The participant may not enter: shown as `REFUSED`, exit status 1."""


def join(
    sessions: SessionsAndLinksOption = None,
    study: StudyOption = None,
    condition: ConditionOption = None,
    participant: str | None = typer.Option(None, "--participant", hidden=True),
    entry: str = typer.Option("link", "--entry", hidden=True),
    params: list[str] = typer.Option([], "--param", hidden=True),
    pilot: PilotOption = False,
) -> None:
    """Enter your own study session with your participant code (the SSH recipe's command).

    Asks for the code from `lfdtui links create`, then starts the session, continues it
    where it stopped, or shows that it has finished. Any code that opens nothing (mistyped,
    revoked, someone else's id) gets the same answer.

    Example: lfdtui join --sessions /srv/lfdtui/sessions --study /srv/lfdtui/study.toml
    """
    from lfdtui.study.config import load_study

    config = load_study(study)
    mode = assignment_mode(condition, config)  # one of the study's conditions, or auto
    try:
        check_statement_filled(config, study, pilot)
    except LfdError:
        _tell(NOT_OPEN)
    if not served() and not os.environ.get("SSH_CONNECTION"):
        warn_of_lab_wording(config, study)  # the researcher trying it: over SSH, a participant
    folder = sessions_folder(sessions)
    check_terminal()
    if served():
        from lfdtui.cli.serve_cmd import exit_with_server

        exit_with_server()
    try:
        if participant is None:
            participant, entry = _ask_for_code(folder), "link"
        enter(config, folder, participant, mode, entry, _parameters(params))
    except Refused:
        _tell(REFUSED)
    except LfdError as error:
        if served():  # the details go to the server's log, never to the participant
            typer.echo(plain(f"lfdtui join {participant}: {error}"), err=True)
        _tell(UNAVAILABLE)


def _tell(message: str) -> None:
    """Say why the session does not open (in the page of a served tab), exit status 1."""
    if served():
        from lfdtui.tui.screens.remote import MessageApp

        MessageApp(message).run(mouse=False)
    typer.echo(message, err=True)
    raise typer.Exit(1)


def _parameters(params: list[str]) -> dict[str, str]:
    """``NAME=VALUE`` options (from `lfdtui serve`, already checked) as a dict."""
    from lfdtui.store.links import valid_param_value

    pairs = [p.split("=", 1) for p in params]
    if any(len(pair) != 2 or not valid_param_value(pair[1]) for pair in pairs):
        raise Refused()
    return dict(pairs)


def _ask_for_code(folder: Path) -> str:
    """Read a code from the terminal; the participant id of its personal link."""
    from lfdtui.store.links import LinkStore

    store = LinkStore(folder)
    for attempt in range(TRIES):
        try:
            typed = input(CODE_PROMPT)
        except (EOFError, KeyboardInterrupt):
            raise Refused() from None
        access = store.resolve(typed) if folder.is_dir() else None
        if access is not None and access.kind == "personal":
            assert access.participant is not None, "a personal link names its participant"
            return access.participant
        if attempt < TRIES - 1:
            print(REFUSED, file=sys.stderr, flush=True)
            time.sleep(1.0)
    raise Refused()


def enter(
    config, folder: Path, participant: str, condition: str, entry: str, parameters: dict[str, str]
) -> None:
    """Start, resume, or show the ended session of `participant` in the terminal app.

    A session started another way (another entry: `lfdtui run`, a kiosk, a general link for a
    personal link's id) is refused, so a platform id cannot open a personal link's session.
    """
    from lfdtui.learn.maxent import INTERACTIVE_KERNEL
    from lfdtui.store.log_reader import read_log
    from lfdtui.store.session import Session, ended_session, session_state
    from lfdtui.study.ids import check_participant_id
    from lfdtui.tui.app import run_app, run_new, run_read_only, wants_ascii

    come_back = COME_BACK_BY_LINK if served() else COME_BACK_BY_CODE
    if entry not in ENTRIES:
        raise Refused()
    check_participant_id(participant)
    state, path = session_state(folder, participant) if Path(folder).is_dir() else ("new", None)
    if path is not None and read_log(path).header.get("entry") != entry:
        raise Refused()
    if state == "new":
        if entry == "general_link" and _has_personal_link(folder, participant):
            raise Refused()
        extra: dict[str, object] = {"entry": entry}
        if parameters:
            extra["platform_parameters"] = parameters
        run_new(
            config,
            folder,
            participant,
            condition,
            None,
            wants_ascii(),
            header_extra=extra,
            come_back=come_back,
        )
    elif state == "resumable":
        session, notes = Session.resume(folder, participant, config, kernel=INTERACTIVE_KERNEL)
        run_app(session, notes=[n for n in notes if str(folder) not in n], come_back=come_back)
    else:
        assert path is not None, "(an ended session has its log)"
        run_read_only(ended_session(path))


def _has_personal_link(folder: Path, participant: str) -> bool:
    from lfdtui.store.links import LinkStore

    return any(link["participant"] == participant for link in LinkStore(folder).records()["links"])
