"""`lfdtui serve`: the study app in web browsers, served with textual-serve.

Every browser tab that opens a participant link gets its own app process (`lfdtui join` for
that participant: it starts, resumes, or shows the finished session's end screen); the
sessions all go to one sessions folder (the condition ledger there keeps them balanced).
Closing the tab ends that process as a crash would: the log stays valid and the same link
resumes it. With ``--open`` (a lab kiosk) the page itself starts sessions and asks for an id.
The access checks are in `lfdtui.cli.study_server`.
"""

from __future__ import annotations

import ipaddress
import os
import re
import signal
import tempfile
import threading
import time
from pathlib import Path

import typer

from lfdtui.cli.common import (
    ConditionOption,
    PilotOption,
    SessionsAndLinksOption,
    StudyOption,
    assignment_mode,
    check_public_url,
    check_statement_filled,
    sessions_folder,
    warn_of_lab_wording,
)
from lfdtui.errors import LfdError
from lfdtui.store.locations import SERVED_ENV
from lfdtui.tui.size_bound import DEFAULT_MAX_SIZE, SIZE_CEILING, parse_size

TITLE = "lfdtui study"
KIOSK_WARNING = (
    "--open: anyone who can open {url} can start a session under any id. Only "
    "on a lab computer or a trusted network."
)
SESSION_MEMORY = 96 * 2**20
"""Bytes one tab's app process may need (about 63 MB measured, with headroom)."""
CLOSED_MESSAGE = (
    '<div class="message">This window was disconnected (the connection was lost, '
    "the link was opened in another window, or it was left idle). Your progress "
    "is saved: press Restart, or open your link again.</div>"
)
"""What the page shows when its tab's app has ended (textual-serve's says "Session ended.")."""
_FONT_LINK = re.compile(
    r'\s*<link\s+rel="stylesheet"\s+href="https://fonts\.googleapis\.com[^"]*"'
    r"\s*/?>",
    re.IGNORECASE,
)


def exit_with_server(interval: float = 1.0, grace: float = 5.0) -> None:
    """In a tab's app: end the app (SIGTERM, which Textual's web driver turns into a normal
    exit) once its parent, the server, is gone; after `grace` seconds more, kill the app's
    process group (the server starts each app as the leader of its own).

    textual-serve stops its apps when a tab closes or the server shuts down, but a server that
    is killed or crashes leaves them running for ever: the web driver ignores the end of its
    input. The session log stays resumable either way.
    """
    parent = os.getppid()
    if parent == 1:
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(grace)
        if os.getpgrp() == os.getpid():
            os.killpg(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="lfdtui-exit-with-server", daemon=True).start()


def page_templates(folder: Path) -> Path:
    """textual-serve's page template without its Google Fonts link, written into `folder`.

    The stock page loads a web font from fonts.googleapis.com, which would tell a third party
    the participant's address (and stalls on a lab network without internet); the terminal
    falls back to the browser's monospace font.
    """
    import textual_serve

    original = Path(textual_serve.__file__).parent / "templates" / "app_index.html"
    text = _FONT_LINK.sub("", original.read_text(encoding="utf-8"))
    text = text.replace('<div class="message">Session ended.</div>', CLOSED_MESSAGE)
    (folder / "app_index.html").write_text(text, encoding="utf-8")
    return folder


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def default_max_sessions() -> int:
    """Half the memory available now, at `SESSION_MEMORY` per session (1 to 64)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            info = dict(line.split(":", 1) for line in handle)
        available = int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return 8
    return max(1, min(64, available // 2 // SESSION_MEMORY))


def serve(
    host: str = typer.Option(
        "127.0.0.1",
        "--host",
        help="Address to listen on. 127.0.0.1 "
        "(the default) is this computer only, e.g. behind a reverse "
        "proxy; 0.0.0.0 is every network interface.",
    ),
    port: int = typer.Option(8000, "--port", help="TCP port to listen on."),
    study: StudyOption = None,
    sessions: SessionsAndLinksOption = None,
    condition: ConditionOption = None,
    public_url: str | None = typer.Option(
        None,
        "--public-url",
        help="The address browsers "
        "use, e.g. https://study.example.org behind a "
        "proxy (default: http://HOST:PORT). Requests for "
        "another Host, or from another site's page, are "
        "refused.",
    ),
    open_mode: bool = typer.Option(
        False,
        "--open",
        help="Kiosk mode: the page at / starts a "
        "session and asks for an id, no link needed. Off by default; "
        "only on a lab computer.",
    ),
    max_sessions: int | None = typer.Option(
        None,
        "--max-sessions",
        min=1,
        help="At most this "
        "many sessions (app processes) at once; more get "
        "a 'busy, try again' page (default: half the "
        "free memory at about 100 MB each).",
    ),
    idle_minutes: float = typer.Option(
        30.0,
        "--idle-timeout",
        min=0.05,
        help="Minutes "
        "without a key before a tab is closed (its session "
        "stays resumable with the same link).",
    ),
    max_size: str = typer.Option(
        "{}x{}".format(*DEFAULT_MAX_SIZE),
        "--max-size",
        help="The largest terminal a tab's app lays out for, "
        "COLUMNSxROWS (at most {}x{}); a bigger browser window "
        "shows the app in its top-left corner.".format(*SIZE_CEILING),
    ),
    pilot: PilotOption = False,
) -> None:
    """Serve the study to web browsers; each participant opens their own link.

    Make the links with `lfdtui links create` (personal) or `lfdtui links general` (a
    recruitment platform). A link starts its participant's session, the same link resumes it
    (after a closed tab, on another computer), and once finished it shows the end screen
    (with the completion code) again. Put it behind a TLS reverse proxy for the internet
    (the deployment guide: docs/guide/deployment.md). Stop it with ctrl+c.

    Example: lfdtui serve --port 8000 --public-url https://study.example.org --sessions sessions/
    """
    from lfdtui.study.config import load_study

    if not 1 <= port <= 65535:
        raise LfdError(f"port {port} is out of range", where="--port", hint="use 1-65535")
    size_bound = parse_size(max_size)
    if size_bound is None:
        raise LfdError(
            f"{max_size!r} is not COLUMNSxROWS within {{}}x{{}}".format(*SIZE_CEILING),
            where="--max-size",
            hint="e.g. 300x100",
        )
    config = load_study(study)  # a bad study file fails now, not in every tab
    mode = assignment_mode(condition, config)  # a usage error before the study's texts
    check_statement_filled(config, study, pilot)  # and the tabs do not check again
    if not open_mode:  # links: read at home, not in the lab
        warn_of_lab_wording(config, study)
    folder = sessions_folder(sessions).resolve()
    if folder.exists() and not folder.is_dir():
        raise LfdError("the sessions folder is not a folder", where=str(folder))
    try:
        from lfdtui.cli.study_server import StudyServer
    except ImportError:
        raise LfdError(
            "textual-serve is not installed", hint="pip install textual-serve==1.1.3"
        ) from None
    url = check_public_url(public_url) if public_url else f"http://{host}:{port}"
    if open_mode:
        typer.echo("warning: " + KIOSK_WARNING.format(url=url), err=True)
    if not _is_loopback(host):
        typer.echo(
            f"warning: listening on {host}, reachable from other computers; without "
            f"TLS (a reverse proxy) links and keys travel in clear",
            err=True,
        )
    os.environ[SERVED_ENV] = "1"  # inherited by every tab's app
    with tempfile.TemporaryDirectory(prefix="lfdtui-serve-") as templates:
        server = StudyServer(
            config=config,
            study=study.resolve() if study else None,
            sessions=folder,
            condition=mode,
            open_mode=open_mode,
            max_sessions=max_sessions or default_max_sessions(),
            idle_seconds=idle_minutes * 60,
            max_size=size_bound,
            templates=page_templates(Path(templates)),
            host=host,
            port=port,
            public_url=url,
            title=TITLE,
        )
        try:
            server.serve()
        except OSError as exc:
            raise LfdError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}",
                hint="choose another --port, or stop what uses it",
            ) from None
