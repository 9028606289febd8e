"""`lfdtui run`: a new session in the terminal app."""

from __future__ import annotations

from pathlib import Path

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
from lfdtui.study.vocab import AUTO


def run(
    participant: str | None = typer.Option(
        None,
        "--participant",
        "-p",
        help="The participant id (asked on the first screen when omitted).",
    ),
    condition: ConditionOption = None,
    study: StudyOption = None,
    sessions: SessionsOption = None,
    seed: int | None = typer.Option(
        None,
        "--seed",
        help="The session's random seed (default: a fresh random one, logged in the header).",
    ),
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
    mode = assignment_mode(condition, config)  # one of the study's conditions, or auto
    check_statement_filled(config, study, pilot)
    if config.design is not None and condition is not None and condition != AUTO:
        raise LfdError(
            f"{condition!r} is not for a within design: its blocks take "
            "their conditions from the order the ledger assigns",
            where="--condition",
            hint="leave --condition out (auto)",
        )
    folder = sessions_folder(sessions)
    if participant is not None:
        check_participant_id(participant)
        problem = (
            within_problem(folder, participant, config)
            if config.design is not None
            else existing_session_problem(folder, participant)
        )
        if problem:
            raise LfdError(problem, where=str(folder))
    check_folder_writable(folder)  # refuse a read-only or full folder before the app opens
    check_terminal()
    if served():  # a browser tab of `lfdtui serve`
        from lfdtui.cli.serve_cmd import exit_with_server

        exit_with_server()
    from lfdtui.tui.app import run_new, wants_ascii

    run_new(
        config,
        folder,
        participant,
        mode,
        seed,
        ascii_only or wants_ascii(),  # a kiosk tab of `lfdtui serve --open`: entry kiosk
        header_extra={"entry": "kiosk"} if served() else None,
    )


def within_problem(folder: Path, participant: str, config) -> str | None:
    """Why `lfdtui run` does not start `participant`'s next block of a within design (a block
    to resume, or their part is over), or None."""
    from lfdtui.store.blocks import block_state, state_problem
    from lfdtui.store.session import resume_command

    return state_problem(
        block_state(folder, participant, config),
        participant,
        resume_command(participant, folder, config.source),
    )
