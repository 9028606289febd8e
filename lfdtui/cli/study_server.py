"""The web server of `lfdtui serve`: textual-serve's page and terminal protocol, with access
control for a study with strangers.

Routes (`lfdtui.cli.common.PERSONAL_PATH`, `GENERAL_PATH`):

- ``/p/TOKEN`` a personal link's page, ``/p/TOKEN/ws`` its websocket: the tab runs
  ``lfdtui join`` for the link's participant (start, resume, or the end screen again);
- ``/g/TOKEN?PARAM=...`` a general link: the named parameter is the participant id, the study's
  ``[platform] parameters`` are required; the page gets a short-lived ticket for its websocket
  ``/g/TOKEN/ws/TICKET`` (textual.js appends its own query string to the websocket URL);
- ``/`` and ``/ws`` only with ``--open`` (kiosk: the app asks for an id); otherwise ``/`` gives
  the same "not valid" page as an unknown, revoked or malformed link (no oracle);
- ``/static/...`` textual-serve's script and styles.

Every request must carry the public URL's Host, and any Origin must be the public URL's (a
websocket must have one): a cross-site page or a rebound DNS name is refused. At most
`max_sessions` apps run at once (a clear page when full); one tab per participant (a newer tab
of the same link takes over, the older one is closed); a tab without a key for `idle_seconds`
is closed (the session stays resumable through the same link).
"""

from __future__ import annotations

import asyncio
import html
import logging
import secrets
import shlex
import sys
import time
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

import aiohttp_jinja2
import jinja2
from aiohttp import WSMsgType, web
from textual_serve.app_service import AppService
from textual_serve.server import Server, to_int

from lfdtui.cli.common import GENERAL_PATH, PERSONAL_PATH
from lfdtui.study.config import StudyConfig
from lfdtui.study.links import LinkStore, valid_param_value

TICKET_SECONDS = 600.0
"""How long a general link's page may take to open its websocket."""
PAGES = {
    "invalid": (404, "This link is not valid",
                "Please open the link exactly as you were given it. If it still does not work, "
                "contact the researcher."),
    "full": (503, "The study is busy",
             "All places are taken right now. Please try again in a few minutes: your link "
             "stays valid."),
    "refused": (403, "Refused",
                "This page may only be opened from the study's own address."),
}


@dataclass
class Tab:
    """One browser tab: its websocket and its app process."""

    key: str
    websocket: web.WebSocketResponse
    service: AppService | None = None
    done: asyncio.Event = field(default_factory=asyncio.Event)
    first_output: float | None = None
    """When the app first drew (monotonic seconds): the idle clock starts then."""

    async def to_browser(self, data: bytes) -> None:
        if self.first_output is None:
            self.first_output = time.monotonic()
        await self.websocket.send_bytes(data)


@dataclass(frozen=True)
class Entry:
    """Who a websocket's tab is for: a participant (and how they came), or a kiosk tab."""

    kind: str
    participant: str | None = None
    parameters: tuple[tuple[str, str], ...] = ()


def message_page(kind: str, detail: str = "") -> web.Response:
    status, title, text = PAGES[kind]
    body = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title></head><body style='font-family: sans-serif; max-width: 40em; "
            f"margin: 3em auto'><h1>{html.escape(title)}</h1><p>{html.escape(text)}</p>"
            f"{'<p>' + html.escape(detail) + '</p>' if detail else ''}</body></html>")
    headers = {"Retry-After": "120"} if kind == "full" else {}
    return web.Response(status=status, text=body, content_type="text/html", headers=headers)


def host_of(public_url: str) -> str:
    """The Host header browsers send for `public_url` (lower case, default port left out)."""
    parts = urllib.parse.urlsplit(public_url)
    default = {"http": 80, "https": 443}[parts.scheme]
    host = (parts.hostname or "").lower()
    if ":" in host:
        host = f"[{host}]"
    return host if parts.port in (None, default) else f"{host}:{parts.port}"


def origin_of(public_url: str) -> str:
    return f"{urllib.parse.urlsplit(public_url).scheme}://{host_of(public_url)}"


class StudyServer(Server):
    """textual-serve's Server with lfdtui's routes and access checks."""

    def __init__(self, *, config: StudyConfig, study: Path | None, sessions: Path,
                 condition: str, open_mode: bool, max_sessions: int, idle_seconds: float,
                 templates: Path, host: str, port: int, public_url: str, title: str):
        super().__init__("", host=host, port=port, title=title, public_url=public_url,
                         templates_path=templates)
        self.config, self.study, self.sessions = config, study, sessions
        self.condition, self.open_mode = condition, open_mode
        self.max_sessions, self.idle_seconds = max_sessions, idle_seconds
        self.links = LinkStore(sessions)
        self.expected_host, self.expected_origin = host_of(public_url), origin_of(public_url)
        self.tabs: dict[str, Tab] = {}
        self.tickets: dict[str, tuple[float, Entry]] = {}
        self.handlers: set[asyncio.Task] = set()
        self.admission = asyncio.Lock()

    def initialize_logging(self) -> None:
        """textual-serve's logging without aiohttp's access log: its lines would hold every
        link's token (the URL path)."""
        super().initialize_logging()
        logging.getLogger("aiohttp.access").setLevel(logging.WARNING)

    # ---------------------------------------------------------------- the web app
    async def _make_app(self) -> web.Application:
        app = web.Application(middlewares=[self.guard])
        aiohttp_jinja2.setup(app, loader=jinja2.FileSystemLoader(self.templates_path))
        app.add_routes([
            web.get("/", self.handle_root),
            web.get("/ws", self.handle_kiosk_websocket),
            web.get(PERSONAL_PATH + "{token}", self.handle_personal),
            web.get(PERSONAL_PATH + "{token}/ws", self.handle_personal_websocket),
            web.get(GENERAL_PATH + "{token}", self.handle_general),
            web.get(GENERAL_PATH + "{token}/ws/{ticket}", self.handle_general_websocket),
            web.static("/static", self.statics_path, name="static"),
        ])
        app.on_startup.append(self.on_startup)
        app.on_shutdown.append(self.on_shutdown)
        return app

    @web.middleware
    async def guard(self, request: web.Request, handler):  # type: ignore[no-untyped-def]
        """Refuse a foreign Host or Origin; no caching, framing or Referer for any answer."""
        origin = request.headers.get("Origin")
        websocket = request.headers.get("Upgrade", "").lower() == "websocket"
        if (request.host or "").lower() != self.expected_host:
            response = message_page("refused")
        elif (origin is not None or websocket) and origin != self.expected_origin:
            response = message_page("refused")
        else:
            try:
                response = await handler(request)
            except web.HTTPNotFound:      # any other path: the same page as a bad link
                response = message_page("invalid")
        if not getattr(response, "prepared", False):
            response.headers.update({"Cache-Control": "no-store", "Referrer-Policy": "no-referrer",
                                     "X-Frame-Options": "DENY", "X-Content-Type-Options": "nosniff",
                                     "Content-Security-Policy": "frame-ancestors 'none'"})
        return response

    async def on_startup(self, app) -> None:  # type: ignore[no-untyped-def]
        where = "/ (kiosk: the app asks for an id)" if self.open_mode else "participant links only"
        print(f"Serving the study on {self.public_url} ({where}; at most {self.max_sessions} "
              f"sessions at once; logs in {self.sessions}). Press ctrl+c to stop.", flush=True)

    async def on_shutdown(self, app) -> None:  # type: ignore[no-untyped-def]
        # Stop at once, not after aiohttp's 60 s grace for open websockets: each tab's
        # handler, cancelled, tells its app to quit (its log stays resumable).
        for task in list(self.handlers):
            task.cancel()

    # --------------------------------------------------------------------- pages
    def page(self, request: web.Request, websocket_path: str) -> web.Response:
        url = f"{self.public_url}{websocket_path}"
        scheme = "wss:" if self.public_url.startswith("https:") else "ws:"
        context = {"font_size": to_int(request.query.get("fontsize", "16"), 16),
                   "app_websocket_url": scheme + url.split(":", 1)[1],
                   "config": {"static": {"url": f"{self.public_url}/static/"}},
                   "application": {"name": self.title}}
        return aiohttp_jinja2.render_template("app_index.html", request, context)

    def busy(self, key: str | None) -> bool:
        return key not in self.tabs and len(self.tabs) >= self.max_sessions

    async def handle_root(self, request: web.Request) -> web.StreamResponse:
        if not self.open_mode:
            return message_page("invalid")
        return message_page("full") if self.busy(None) else self.page(request, "/ws")

    async def handle_personal(self, request: web.Request) -> web.StreamResponse:
        entry = self.personal_entry(request.match_info["token"])
        if entry is None:
            return message_page("invalid")
        if self.busy(entry.participant):
            return message_page("full")
        return self.page(request, f"{PERSONAL_PATH}{request.match_info['token']}/ws")

    async def handle_general(self, request: web.Request) -> web.StreamResponse:
        token = request.match_info["token"]
        access = self.links.resolve(token)
        if access is None or access.kind != "general":
            return message_page("invalid")
        names = [access.param] + [n for n in self.config.platform_parameters if n != access.param]
        wrong = [n for n in names if not valid_param_value(request.query.get(n))]
        if wrong:
            return message_page("invalid", "The link lacks a valid " + ", ".join(wrong) +
                                ": please start the study again from the recruitment platform.")
        entry = Entry("general_link", request.query[access.param],
                      tuple((n, request.query[n]) for n in names))
        if any(link["participant"] == entry.participant for link in self.links.records()["links"]):
            return message_page("invalid")      # a platform id never opens a personal link's session
        if self.busy(entry.participant):
            return message_page("full")
        self._forget_old_tickets()
        ticket = secrets.token_urlsafe(24)
        self.tickets[ticket] = (time.monotonic() + TICKET_SECONDS, entry)
        return self.page(request, f"{GENERAL_PATH}{token}/ws/{ticket}")

    def personal_entry(self, token: str) -> Entry | None:
        access = self.links.resolve(token)
        if access is None or access.kind != "personal":
            return None
        return Entry("link", access.participant)

    def _forget_old_tickets(self) -> None:
        now = time.monotonic()
        for ticket in [t for t, (until, _) in self.tickets.items() if until < now]:
            del self.tickets[ticket]

    # ---------------------------------------------------------------- websockets
    async def handle_kiosk_websocket(self, request: web.Request) -> web.StreamResponse:
        if not self.open_mode:
            return message_page("invalid")
        return await self.run_tab(request, Entry("kiosk"))

    async def handle_personal_websocket(self, request: web.Request) -> web.StreamResponse:
        entry = self.personal_entry(request.match_info["token"])
        return message_page("invalid") if entry is None else await self.run_tab(request, entry)

    async def handle_general_websocket(self, request: web.Request) -> web.StreamResponse:
        self._forget_old_tickets()
        access = self.links.resolve(request.match_info["token"])
        held = self.tickets.get(request.match_info["ticket"])
        if access is None or access.kind != "general" or held is None:
            return message_page("invalid")
        return await self.run_tab(request, held[1])

    async def run_tab(self, request: web.Request, entry: Entry) -> web.StreamResponse:
        """Admit the tab (capacity; a newer tab of the same participant replaces the older),
        run its app until the tab closes, goes idle, or the server stops."""
        key = entry.participant or f"kiosk-{secrets.token_hex(8)}"
        async with self.admission:
            old = self.tabs.get(key)
            if old is not None:
                await old.websocket.close()          # its handler stops its app
                await old.done.wait()
            if len(self.tabs) >= self.max_sessions:
                return message_page("full")
            websocket = web.WebSocketResponse(heartbeat=15)
            tab = self.tabs[key] = Tab(key, websocket)
        task = asyncio.current_task()
        self.handlers.add(task)
        try:
            await websocket.prepare(request)
            tab.service = AppService(self.tab_command(entry), write_bytes=tab.to_browser,
                                     write_str=websocket.send_str, close=websocket.close,
                                     download_manager=self.download_manager)
            await tab.service.start(to_int(request.query.get("width", "80"), 80),
                                    to_int(request.query.get("height", "24"), 24))
            await self.relay(tab)
        except asyncio.CancelledError:
            await websocket.close()
        finally:
            if tab.service is not None:
                await tab.service.stop()
            self.handlers.discard(task)
            if self.tabs.get(key) is tab:
                del self.tabs[key]
            tab.done.set()
        return websocket

    async def relay(self, tab: Tab) -> None:
        """The browser's messages to the app until the tab closes or sends no key for
        `idle_seconds` after the app first drew (textual.js: ["stdin", text], ["resize",
        {...}], ["ping", x], ...)."""
        websocket, service = tab.websocket, tab.service
        last_key = 0.0
        while True:
            since = max(last_key, tab.first_output or time.monotonic())
            left = since + self.idle_seconds - time.monotonic()
            try:
                message = await websocket.receive(timeout=max(left, 0.01))
            except asyncio.TimeoutError:
                if tab.first_output is None or \
                        max(last_key, tab.first_output) + self.idle_seconds > time.monotonic():
                    continue
                await websocket.close()              # idle: the session stays resumable
                return
            if message.type != WSMsgType.TEXT:
                if message.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED,
                                    WSMsgType.ERROR):
                    return
                continue
            try:
                kind, *rest = message.json()
            except (ValueError, TypeError):
                continue
            if kind == "stdin" and rest and isinstance(rest[0], str):
                last_key = time.monotonic()
                await service.send_bytes(rest[0].encode("utf-8"))
            elif kind == "resize" and rest and isinstance(rest[0], dict):
                await service.set_terminal_size(to_int(str(rest[0].get("width")), 80),
                                                to_int(str(rest[0].get("height")), 24))
            elif kind == "ping" and rest:
                await websocket.send_json(["pong", rest[0]])

    def tab_command(self, entry: Entry) -> str:
        """The shell command of a tab's app (``exec``: the app's parent is the server)."""
        argv = [sys.executable, "-m", "lfdtui", "run" if entry.kind == "kiosk" else "join",
                "--sessions", str(self.sessions), "--condition", self.condition]
        if self.study is not None:
            argv += ["--study", str(self.study)]
        if entry.kind != "kiosk":
            argv += ["--participant", entry.participant, "--entry", entry.kind]
            for name, value in entry.parameters:
                argv += ["--param", f"{name}={value}"]
        return "exec " + shlex.join(argv)
