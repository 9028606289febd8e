"""What several commands share: their common options (as `Annotated` aliases), the
conditions and learners as choices, and the checks made before a session opens.

Import-light: `lfdtui run` imports this before its app starts (no numpy, no textual).
"""

from __future__ import annotations

import os
import sys
import urllib.parse
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from lfdtui.errors import LfdError
from lfdtui.store.locations import SESSIONS_DEFAULT_TEXT, default_sessions_dir, served
from lfdtui.study.vocab import AssignmentMode, assignment_choices, one_of

PERSONAL_PATH, GENERAL_PATH = "/p/", "/g/"
"""Where `lfdtui serve` answers a personal and a general link (`lfdtui links` makes them)."""

E = TypeVar("E", bound=Enum)


def choice(enum: type[E], what: str, option: str) -> Callable[[str], E]:
    """A typer ``parser`` for a choice of `enum`: a bad value is one ``error:`` line naming
    `option` (``--condition: unknown condition 'xx' (use ef, nf or auto)``), not a usage
    screen; `--help` still lists the choices from `enum`."""
    values = [str(member.value) for member in enum]

    def parse(value: str) -> E:
        if isinstance(value, enum):
            return value
        try:
            return enum(value)
        except ValueError:
            raise LfdError(
                f"unknown {what} {value!r}", where=option, hint=f"use {one_of(values)}"
            ) from None

    return parse


def choice_metavar(enum: type[Enum]) -> str:
    """How `--help` shows a choice of `enum`: ``<ef|nf|auto>``."""
    return "<" + "|".join(str(member.value) for member in enum) + ">"


def assignment_mode(condition: str | None, config) -> str:
    """The mode of a ``--condition`` option: "auto" or one of the study `config`'s conditions
    (LfdError naming the option and the study's choices otherwise); without one, the study's
    ``[study] condition``."""
    if condition is None:
        return config.condition
    choices = assignment_choices(config.condition_names)
    if condition not in choices:
        raise LfdError(
            f"unknown condition {condition!r}", where="--condition", hint=f"use {one_of(choices)}"
        )
    return condition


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
        raise LfdError(
            "the study app needs a terminal (its input and output are not one)",
            hint="over SSH connect with ssh -t; for a session without a screen use lfdtui simulate",
        )


JOBS_PER_CPU = 4
"""A --jobs option asks for at most this many worker processes per CPU of this machine."""


def check_jobs(jobs: int, option: str = "--jobs") -> int:
    """`jobs` if it is at most `JOBS_PER_CPU` per CPU (100 000 worker processes hung the
    machine), else LfdError naming `option` and the cap."""
    cpus = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )
    cap = JOBS_PER_CPU * cpus
    if jobs > cap:
        raise LfdError(
            f"{jobs} worker processes; at most {cap} on this machine ({JOBS_PER_CPU} per CPU)",
            where=option,
        )
    return jobs


PilotOption = Annotated[
    bool,
    typer.Option(
        "--pilot",
        help="A pilot session: start even though the explanatory statement or the "
        "debrief still has template parts such as [name, email].",
    ),
]
"""``--pilot`` of every command that starts or continues a participant's session."""


MUST_BE_FILLED = {
    "texts.explanatory_statement": "the explanatory statement",
    "texts.debrief": "the debrief",
}
"""The texts a participant must not see with template parts: the statement they consent to
(the researchers' contacts, the ethics approval) and the debrief (whom to write to for a
withdrawal of their data)."""


def check_statement_filled(config, study: Path | None, pilot: bool) -> None:
    """Refuse to start or continue a session whose study's explanatory statement or debrief
    still has template parts ([name, email]) unless `pilot` (`MUST_BE_FILLED`). The rule of
    `run`, `resume`, `join` and `serve`; a browser tab of `lfdtui serve` is not checked again
    (serve checked at its start).
    """
    from lfdtui.study.wording import unfilled_parts

    if pilot or served():
        return
    for text_key, text_name in MUST_BE_FILLED.items():
        parts = [part for key, part in unfilled_parts(config) if key == text_key]
        if parts:
            raise LfdError(
                f"{text_name} still has template parts: {', '.join(parts)}",
                where=f"{study or 'the default study'}: {text_key}",
                hint="fill them in a study file (lfdtui study show --toml > "
                "study.toml), or add --pilot for a pilot session",
            )


def warn_of_lab_wording(config, study: Path | None) -> None:
    """Print a ``warning:`` line (stderr) for every participant text of a study served by link
    that assumes a researcher in the room (`lfdtui.study.wording`)."""
    from lfdtui.safetext import plain
    from lfdtui.study.wording import in_room_warnings

    for line in in_room_warnings(config, str(study or "the default study")):
        typer.echo(plain(line), err=True)


def sessions_folder(sessions: Path | None) -> Path:
    """The ``--sessions`` folder given, else the default (`lfdtui.store.locations`)."""
    return sessions if sessions is not None else default_sessions_dir()


def check_public_url(url: str, where: str = "--public-url") -> str:
    """`url` without a trailing slash, if it is an absolute http(s) address with no query."""
    parts = urllib.parse.urlsplit(url.strip())
    if (
        parts.scheme not in ("http", "https")
        or not parts.hostname
        or parts.query
        or parts.fragment
        or parts.username
    ):
        raise LfdError(
            f"{url!r} is not an http(s) address of this server",
            where=where,
            hint="e.g. https://study.example.org or http://127.0.0.1:8000",
        )
    try:
        _ = parts.port  # (reading it checks it)
    except ValueError:
        raise LfdError(f"{url!r} has a bad port", where=where) from None
    return url.strip().rstrip("/")


def flag(option: str, help_text: str) -> Any:
    """An on/off option (``"--verify"``, or ``"--figures/--no-figures"``), for an alias
    ``Annotated[bool, flag(...)]`` (a type mypy can read); its default is the parameter's."""
    return typer.Option(option, help=help_text)


SESSIONS_HELP = f"Folder of session logs (default: {SESSIONS_DEFAULT_TEXT})."
SessionsOption = Annotated[Path | None, typer.Option("--sessions", help=SESSIONS_HELP)]
"""``--sessions``: the folder of session logs."""
SessionsAndLinksOption = Annotated[
    Path | None,
    typer.Option(
        "--sessions", help=f"Folder of session logs and links (default: {SESSIONS_DEFAULT_TEXT})."
    ),
]
"""``--sessions`` for the commands that also read the participant links kept there."""
StudyOption = Annotated[
    Path | None, typer.Option("--study", help="Study file (default: the packaged default study).")
]
"""``--study``: the study file."""
CONDITION_METAVAR = choice_metavar(AssignmentMode)
"""``<ef|nf|auto>``: the default study's choices (a study file's own conditions replace ef
and nf, as the option's help says)."""
ConditionOption = Annotated[
    str | None,
    typer.Option(
        "--condition",
        metavar=CONDITION_METAVAR,
        help="ef, nf, or auto (balanced by the sessions folder's ledger); a study file with its "
        "own [conditions.NAME] takes their names instead of ef and nf; default: the study "
        "file's [study] condition (auto in the default study).",
    ),
]
"""``--condition`` for a new session; None: the study file's ``[study] condition``."""
AsciiOption = Annotated[
    bool, flag("--ascii", "Plain ASCII characters only, for terminals without Unicode.")
]
"""``--ascii``: draw with plain ASCII characters."""


def explainer_name(name: str) -> str:
    """`name` if simulated participants may be shown it (`lfdtui.explain.registry`); LfdError
    naming ``--explainer`` and the choices otherwise."""
    from lfdtui.explain.registry import check_explainer

    try:
        return check_explainer(name, simulated=True)
    except ValueError as exc:
        raise LfdError(str(exc), where="--explainer") from None
