"""`lfdtui links`: personal and general participant links, and the experimenter secret."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from lfdtui.cli.common import (
    GENERAL_PATH,
    PERSONAL_PATH,
    SESSIONS_DEFAULT_TEXT,
    check_public_url,
    sessions_folder,
)
from lfdtui.errors import LfdError
from lfdtui.safetext import rich_text

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode="markdown",
    help="Participant links for remote studies (lfdtui serve, the SSH recipe).\n\n"
    "Example: lfdtui links create --count 30 --public-url "
    "https://study.example.org --out links.csv",
)


def _folder(sessions: Path | None) -> Path:
    folder = sessions_folder(sessions)
    if folder.exists() and not folder.is_dir():
        raise LfdError("the sessions folder is not a folder", where=str(folder))
    return folder


def _public(url: str | None) -> str:
    return check_public_url(url) if url else ""


def personal_url(public_url: str, token: str) -> str:
    return f"{public_url}{PERSONAL_PATH}{token}" if public_url else ""


SESSIONS_OPTION = typer.Option(
    None,
    "--sessions",
    help=f"Folder of session logs; the links are stored there (default: {SESSIONS_DEFAULT_TEXT}).",
)
PUBLIC_URL_OPTION = typer.Option(
    None,
    "--public-url",
    help="The address participants open, as "
    "given to lfdtui serve --public-url (e.g. "
    "https://study.example.org).",
)


@app.command("create")
def create(
    count: int = typer.Option(..., "--count", "-n", min=1, max=10000, help="How many links."),
    prefix: str = typer.Option(
        "P",
        "--prefix",
        help="Participant ids are PREFIX01, PREFIX02, "
        "... (continuing after the highest one already made).",
    ),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="CSV file to write (mode 0600; an existing file is not overwritten). Default: stdout.",
    ),
    public_url: str | None = PUBLIC_URL_OPTION,
    sessions: Path | None = SESSIONS_OPTION,
) -> None:
    """Make personal links: one unguessable token per new participant id.

    The CSV (participant, code, url) is the only place the tokens are in clear: the sessions
    folder keeps only their SHA-256. A link starts its participant's session, later resumes
    it, and shows the end screen once it has finished. Over SSH the participant types the
    code instead.

    Example: lfdtui links create --count 30 --public-url https://study.example.org --out links.csv
    """
    from lfdtui.store.links import LinkStore, display_code

    base = _public(public_url)
    if out is not None and out.exists():
        raise LfdError(
            "the file exists; it is not overwritten", where=str(out), hint="choose another --out"
        )
    made = LinkStore(_folder(sessions)).create(count, prefix)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["participant", "code", "url"])
    for pid, token in made:
        writer.writerow([pid, display_code(token), personal_url(base, token)])
    if out is None:
        typer.echo(buffer.getvalue(), nl=False)
        return
    try:
        fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(buffer.getvalue())
    except OSError as exc:
        raise LfdError(
            f"cannot write the links ({exc.strerror or exc}); the links were made: "
            f"revoke them with lfdtui links revoke",
            where=str(out),
        ) from None
    typer.echo(f"wrote {len(made)} links ({made[0][0]} to {made[-1][0]}) to {out}")


@app.command("general")
def general(
    param: str = typer.Option(
        ...,
        "--param",
        help="The URL parameter that carries the participant id (e.g. PROLIFIC_PID).",
    ),
    public_url: str | None = PUBLIC_URL_OPTION,
    study: Path | None = typer.Option(
        None, "--study", help="The study file: its [platform] parameters are added to the URL."
    ),
    sessions: Path | None = SESSIONS_OPTION,
) -> None:
    """Make one general link for a recruitment platform (e.g. Prolific's study URL).

    Everyone opens the same URL; the value of `--param` becomes the participant id (one
    session per id, the same id resumes). The printed URL has Prolific's placeholders
    ({{%NAME%}}) for the platform to fill in.

    Example: lfdtui links general --param PROLIFIC_PID --study study.toml --public-url https://study.example.org
    """
    from lfdtui.store.links import LinkStore, check_param_name
    from lfdtui.study.config import load_study

    check_param_name(param)
    base = _public(public_url)
    names = [param] + [n for n in load_study(study).platform_parameters if n != param]
    token = LinkStore(_folder(sessions)).create_general(param)
    query = "&".join(f"{name}={{{{%{name}%}}}}" for name in names)
    typer.echo(f"{base or '<public url>'}{GENERAL_PATH}{token}?{query}")


@app.command("list")
def list_links(sessions: Path | None = SESSIONS_OPTION) -> None:
    """List the links (never their tokens) and where each participant's session stands.

    Example: lfdtui links list --sessions sessions/
    """
    from lfdtui.store.links import LinkStore
    from lfdtui.store.session import session_state

    folder = _folder(sessions)
    data = LinkStore(folder).records()
    table = Table("participant", "link", "created (UTC)", "session")
    for link in data["links"]:
        state = session_state(folder, link["participant"])[0] if folder.is_dir() else "new"
        table.add_row(
            rich_text(link["participant"]),
            rich_text(_status(link)),
            rich_text(link["created_utc"][:19]),
            rich_text(state),
        )
    for link in data["general"]:
        table.add_row(
            rich_text(f"({link['param']})"),
            rich_text("general, " + _status(link)),
            rich_text(link["created_utc"][:19]),
            "",
        )
    Console().print(table)
    secret = "set" if data["experimenter_sha256"] else "not set (menu off in remote sessions)"
    typer.echo(f"experimenter secret: {secret}")


def _status(link: dict) -> str:
    return f"revoked {link['revoked_utc'][:19]}" if link["revoked_utc"] else "live"


@app.command("revoke")
def revoke(
    participant: str | None = typer.Argument(None, help="The participant whose link to revoke."),
    general_links: bool = typer.Option(False, "--general", help="Revoke every general link."),
    sessions: Path | None = SESSIONS_OPTION,
) -> None:
    """Revoke a participant's link (or every general link): it then opens nothing.

    Their session log stays as it is.

    Example: lfdtui links revoke P07
    """
    from lfdtui.store.links import LinkStore

    store = LinkStore(_folder(sessions))
    if general_links == (participant is not None):
        raise LfdError("name a participant or give --general (not both)", where="links revoke")
    if general_links:
        typer.echo(f"revoked {store.revoke_general()} general link(s)")
        return
    assert participant is not None  # (named: not --general)
    count = store.revoke(participant)
    if not count:
        raise LfdError(
            f"participant {participant!r} has no live link",
            where="links revoke",
            hint="see them with: lfdtui links list",
        )
    typer.echo(f"revoked the link of {participant}")


@app.command("secret")
def secret(sessions: Path | None = SESSIONS_OPTION) -> None:
    """Make a new experimenter secret (printed once; replaces the old one).

    In served and SSH sessions ctrl+e asks for it before the experimenter menu (pause,
    abort) opens; without one the menu is off there. A local keyboard needs none.

    Example: lfdtui links secret --sessions sessions/
    """
    from lfdtui.store.links import LinkStore, display_code

    typer.echo(display_code(LinkStore(_folder(sessions)).new_experimenter_secret()))
