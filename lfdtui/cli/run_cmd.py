"""`lfdtui run`: a new session in the terminal app."""

from __future__ import annotations

import typer

from lfdtui.cli.common import (
    AsciiOption,
    ConditionOption,
    PilotOption,
    SessionsOption,
    StudyOption,
    assignment_mode,
    check_statement_filled,
    check_terminal,
    sessions_folder,
)
from lfdtui.errors import LfdError
from lfdtui.store.locations import served


def run(
    participant: str | None = typer.Option(None, "--participant", "-p", help="The participant "
                                              "id (asked on the first screen when omitted)."),
    condition: ConditionOption = None,
    study: StudyOption = None,
    sessions: SessionsOption = None,
    seed: int | None = typer.Option(None, "--seed", help="The session's random seed "
                                       "(default: a fresh random one, logged in the header)."),
    ascii_only: AsciiOption = False,
    pilot: PilotOption = False,
) -> None:
    """Run a study session for one participant in the terminal app (keyboard only).

    The session is logged event by event (every line fsynced) in the sessions folder; quitting
    (ctrl+q, confirmed) keeps it resumable with `lfdtui resume ID`. Needs a terminal of at
    least 80 x 24.

    Example: lfdtui run --participant P01 --condition ef --sessions sessions/
    """
    from lfdtui.store.folder_trust import check_folder_writable
    from lfdtui.store.session import existing_session_problem
    from lfdtui.study.config import load_study
    from lfdtui.study.ids import check_participant_id

    config = load_study(study)
    mode = assignment_mode(condition, config)   # one of the study's conditions, or auto
    check_statement_filled(config, study, pilot)
    folder = sessions_folder(sessions)
    if participant is not None:
        check_participant_id(participant)
        problem = existing_session_problem(folder, participant)
        if problem:
            raise LfdError(problem, where=str(folder))
    check_folder_writable(folder)  # refuse a read-only or full folder before the app opens
    check_terminal()
    if served():     # a browser tab of `lfdtui serve`
        from lfdtui.cli.serve_cmd import exit_with_server
        exit_with_server()
    from lfdtui.tui.app import run_new, wants_ascii

    run_new(config, folder, participant, mode, seed,
            ascii_only or wants_ascii(),   # a kiosk tab of `lfdtui serve --open`: entry kiosk
            header_extra={"entry": "kiosk"} if served() else None)
