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
`max_sessions` apps run at once (a clear page when full; an app counts until its process has
ended); one tab per participant (a newer tab of the same link takes over, the older one is
closed); a tab without a key for `idle_seconds` is closed (the session stays resumable through
the same link).

What a tab may ask for is bounded: the terminal size (the websocket's ``width`` / ``height``
and every ``resize`` message) is clamped to `max_size` (the app clamps again, for sizes typed
into its input); a message is at most `MAX_MESSAGE_BYTES`; at most `MESSAGES_PER_SECOND` are
relayed (more wait); one pending websocket per link; at most `MAX_TICKETS` general-link pages
waiting for their websocket. A size that is not a whole number from 1 is refused (400); a
message no page sends (not JSON, binary, a bad size) closes the tab (1008). When a tab closes,
its app has `QUIT_SECONDS` to quit, then its process group is killed (the log stays resumable).
"""

from __future__ import annotations

import asyncio
import html
import json
import logging
import re
import secrets
import shlex
import sys
import time
import urllib.parse
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path

import aiohttp_jinja2
import jinja2
from aiohttp import WSCloseCode, WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError
from textual_serve.server import to_int

from lfdtui.cli.common import GENERAL_PATH, PERSONAL_PATH
from lfdtui.cli.serve_private import AppProcess, RoutedServer
from lfdtui.store.links import LinkStore, valid_param_value
from lfdtui.study.config import StudyConfig
from lfdtui.tui.size_bound import MAX_SIZE_ENV, bounded

TICKET_SECONDS = 600.0
"""How long a general link's page may take to open its websocket."""
MAX_TICKETS = 1000
"""General-link pages at most waiting for their websocket (more get the 'busy' page)."""
MAX_MESSAGE_BYTES = 64 * 1024
"""The largest message a tab may send (a paste; a key is a few bytes); larger closes it."""
MESSAGES_PER_SECOND = 200
"""Messages relayed a second at most (keys, mouse moves); a faster tab's wait."""
QUIT_SECONDS = 2.0
"""How long a closed tab's app may take to quit before its process group is killed."""
DEFAULT_SIZE = (80, 24)
"""(columns, rows) of a websocket that names no size (textual-serve's default)."""
APP_DRIVER = "lfdtui.tui.driver:BoundedWebDriver"
_WHOLE_NUMBER = re.compile(r"[0-9]{1,9}")
PAGES = {
    "invalid": (
        404,
        "This link is not valid",
        "Please open the link exactly as you were given it. If it still does not work, "
        "contact the researcher.",
    ),
    "full": (
        503,
        "The study is busy",
        "All places are taken right now. Please try again in a few minutes: your link stays valid.",
    ),
    "refused": (403, "Refused", "This page may only be opened from the study's own address."),
    "bad": (
        400,
        "Bad request",
        "This request was not made by the study's page. Please open your link again.",
    ),
    "opening": (
        429,
        "Already opening",
        "This link is opening in another window right now. Please wait a moment.",
    ),
}


@dataclass
class Tab:
    """One browser tab: its websocket and its app process."""

    key: str
    websocket: web.WebSocketResponse
    service: AppProcess | None = None
    done: asyncio.Event = field(default_factory=asyncio.Event)
    first_output: float | None = None
    """When the app first drew (monotonic seconds): the idle clock starts then."""

    async def to_browser(self, data: bytes) -> None:
        """The app's output to the browser (see `send`)."""
        if self.first_output is None:
            self.first_output = time.monotonic()
        await self.send(data)

    async def send(self, data: bytes | str) -> None:
        """`data` to the browser; dropped once the tab is closed, so the app is never blocked
        writing while it is asked to quit."""
        if self.websocket.closed:
            return
        try:
            await (
                self.websocket.send_bytes(data)
                if isinstance(data, bytes)
                else self.websocket.send_str(data)
            )
        except ConnectionError:
            pass


class Throttle:
    """At most `rate` events a second on average (`rate` at once): `take` waits for a turn
    (`clock` in seconds and `sleep` are the event loop's unless given)."""

    def __init__(
        self,
        rate: float,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
    ):
        self.rate, self.clock, self.sleep = rate, clock, sleep
        self.tokens, self.last = rate, clock()

    async def take(self) -> None:
        now = self.clock()
        self.tokens = min(self.rate, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1:
            await self.sleep((1 - self.tokens) / self.rate)
            self.tokens, self.last = 1.0, self.clock()
        self.tokens -= 1


@dataclass(frozen=True)
class Entry:
    """Who a websocket's tab is for: a participant (and how they came), or a kiosk tab."""

    kind: str
    participant: str | None = None
    parameters: tuple[tuple[str, str], ...] = ()


def message_page(kind: str, detail: str = "") -> web.Response:
    status, title, text = PAGES[kind]
    body = (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title></head><body style='font-family: sans-serif; max-width: 40em; "
        f"margin: 3em auto'><h1>{html.escape(title)}</h1><p>{html.escape(text)}</p>"
        f"{'<p>' + html.escape(detail) + '</p>' if detail else ''}</body></html>"
    )
    headers = {"Retry-After": "120"} if kind == "full" else {}
    return web.Response(status=status, text=body, content_type="text/html", headers=headers)


def requested_size(query) -> tuple[int, int] | None:
    """The (columns, rows) a websocket's query asks for (`DEFAULT_SIZE` where not named);
    None unless each named one is a whole number from 1."""
    size = []
    for name, default in zip(("width", "height"), DEFAULT_SIZE, strict=True):
        text = query.get(name)
        if text is None:
            size.append(default)
        elif _WHOLE_NUMBER.fullmatch(text) and int(text) >= 1:
            size.append(int(text))
        else:
            return None
    return size[0], size[1]


def message_size(payload: object) -> tuple[int, int] | None:
    """The (columns, rows) of a ``resize`` message's payload; None unless it holds whole
    numbers from 1 as ``width`` and ``height``."""
    if not isinstance(payload, dict):
        return None
    width, height = payload.get("width"), payload.get("height")
    if type(width) is int and type(height) is int and width >= 1 and height >= 1:
        return width, height
    return None


def parse_message(message) -> tuple[str | None, object]:
    """A page's message ``[kind, payload]`` (textual.js: ["stdin", text], ["resize", {...}],
    ["ping", text], ["focus"], ...) as (kind, payload or None); (None, None) when it is not
    one (binary, not JSON, not a list starting with a name)."""
    if message.type != WSMsgType.TEXT:
        return None, None
    try:
        value = json.loads(message.data)
    except (ValueError, RecursionError):  # RecursionError: nested too deep
        return None, None
    if not isinstance(value, list) or not value or not isinstance(value[0], str):
        return None, None
    return value[0], value[1] if len(value) > 1 else None


def one_line_client_errors(record: logging.LogRecord) -> bool:
    """A log filter: a request aiohttp could not parse is logged as one line, without its
    text (a too long line there may hold a link's token)."""
    error = record.exc_info[1] if record.exc_info else None
    if isinstance(error, HttpProcessingError):
        record.msg, record.args, record.exc_info = (
            "refused a malformed request (%s)",
            (error.code,),
            None,
        )
    return True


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


class StudyServer(RoutedServer):
    """textual-serve's Server with lfdtui's routes and access checks."""

    def __init__(
        self,
        *,
        config: StudyConfig,
        study: Path | None,
        sessions: Path,
        condition: str,
        open_mode: bool,
        max_sessions: int,
        idle_seconds: float,
        max_size: tuple[int, int],
        templates: Path,
        host: str,
        port: int,
        public_url: str,
        title: str,
    ):
        super().__init__(
            "", host=host, port=port, title=title, public_url=public_url, templates_path=templates
        )
        self.config, self.study, self.sessions = config, study, sessions
        self.condition, self.open_mode = condition, open_mode
        self.max_sessions, self.idle_seconds = max_sessions, idle_seconds
        self.max_size = max_size
        self.links = LinkStore(sessions)
        self.expected_host, self.expected_origin = host_of(public_url), origin_of(public_url)
        self.tabs: dict[str, Tab] = {}
        self.opening: set[str] = set()
        self.tickets: dict[str, tuple[float, Entry]] = {}
        self.handlers: set[asyncio.Task] = set()
        self.admission = asyncio.Lock()

    def initialize_logging(self) -> None:
        """textual-serve's logging without aiohttp's access log (its lines would hold every
        link's token: the URL path), without the variables of a traceback (a request's, a
        token's), and a malformed request (a client's fault) as one line."""
        super().initialize_logging()
        logging.getLogger("aiohttp.access").setLevel(logging.WARNING)
        logging.getLogger("aiohttp.server").addFilter(one_line_client_errors)
        for handler in logging.getLogger().handlers:
            if hasattr(handler, "tracebacks_show_locals"):
                handler.tracebacks_show_locals = False

    # ---------------------------------------------------------------- the web app
    async def make_web_app(self) -> web.Application:
        app = web.Application(middlewares=[self.guard])
        aiohttp_jinja2.setup(app, loader=jinja2.FileSystemLoader(self.templates_path))
        app.add_routes(
            [
                web.get("/", self.handle_root),
                web.get("/ws", self.handle_kiosk_websocket),
                web.get(PERSONAL_PATH + "{token}", self.handle_personal),
                web.get(PERSONAL_PATH + "{token}/ws", self.handle_personal_websocket),
                web.get(GENERAL_PATH + "{token}", self.handle_general),
                web.get(GENERAL_PATH + "{token}/ws/{ticket}", self.handle_general_websocket),
                web.static("/static", self.statics_path, name="static"),
            ]
        )
        app.on_startup.append(self.on_startup)
        app.on_shutdown.append(self.on_shutdown)
        return app

    @web.middleware
    async def guard(self, request: web.Request, handler):
        """Refuse a foreign Host or Origin; no caching, framing or Referer for any answer."""
        origin = request.headers.get("Origin")
        websocket = request.headers.get("Upgrade", "").lower() == "websocket"
        if (request.host or "").lower() != self.expected_host:
            response = message_page("refused")
        elif (origin is not None or websocket) and origin != self.expected_origin:
            response = message_page("refused")
        elif websocket and requested_size(request.query) is None:
            response = message_page("bad")  # before any link is looked at: no oracle
        else:
            try:
                response = await handler(request)
            except web.HTTPNotFound:  # any other path: the same page as a bad link
                response = message_page("invalid")
        if not getattr(response, "prepared", False):
            response.headers.update(
                {
                    "Cache-Control": "no-store",
                    "Referrer-Policy": "no-referrer",
                    "X-Frame-Options": "DENY",
                    "X-Content-Type-Options": "nosniff",
                    "Content-Security-Policy": "frame-ancestors 'none'",
                }
            )
        return response

    async def on_startup(self, app) -> None:
        where = "/ (kiosk: the app asks for an id)" if self.open_mode else "participant links only"
        print(
            f"Serving the study on {self.public_url} ({where}; at most {self.max_sessions} "
            f"sessions at once; logs in {self.sessions}). Press ctrl+c to stop.",
            flush=True,
        )

    async def on_shutdown(self, app) -> None:
        # Stop at once, not after aiohttp's 60 s grace for open websockets: each tab's
        # handler, cancelled, tells its app to quit (its log stays resumable).
        for task in list(self.handlers):
            task.cancel()

    # --------------------------------------------------------------------- pages
    def page(self, request: web.Request, websocket_path: str) -> web.Response:
        url = f"{self.public_url}{websocket_path}"
        scheme = "wss:" if self.public_url.startswith("https:") else "ws:"
        context = {
            "font_size": to_int(request.query.get("fontsize", "16"), 16),
            "app_websocket_url": scheme + url.split(":", 1)[1],
            "config": {"static": {"url": f"{self.public_url}/static/"}},
            "application": {"name": self.title},
        }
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
        assert access.param is not None, "a general link names its id parameter"
        names = [access.param] + [n for n in self.config.platform_parameters if n != access.param]
        wrong = [n for n in names if not valid_param_value(request.query.get(n))]
        if wrong:
            return message_page(
                "invalid",
                "The link lacks a valid "
                + ", ".join(wrong)
                + ": please start the study again from the recruitment platform.",
            )
        entry = Entry(
            "general_link", request.query[access.param], tuple((n, request.query[n]) for n in names)
        )
        if any(link["participant"] == entry.participant for link in self.links.records()["links"]):
            return message_page("invalid")  # a platform id never opens a personal link's session
        self._forget_old_tickets()
        if self.busy(entry.participant) or len(self.tickets) >= MAX_TICKETS:
            return message_page("full")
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
        if key in self.opening:
            return message_page("opening")  # one pending websocket per link
        self.opening.add(key)
        try:
            tab = await self.admit(key)
        finally:
            self.opening.discard(key)
        if tab is None:
            return message_page("full")
        websocket = tab.websocket
        task = asyncio.current_task()
        assert task is not None, "(a request's handler runs in a task)"
        self.handlers.add(task)
        try:
            await websocket.prepare(request)
            tab.service = AppProcess(
                self.tab_command(entry),
                quit_seconds=QUIT_SECONDS,
                environment={
                    "TEXTUAL_DRIVER": APP_DRIVER,
                    MAX_SIZE_ENV: "{}x{}".format(*self.max_size),
                },
                write_bytes=tab.to_browser,
                write_str=tab.send,
                close=websocket.close,
                download_manager=self.download_manager,
            )
            size = requested_size(request.query)
            assert size is not None, "(the guard refuses a websocket asking for a bad size)"
            await tab.service.start(*bounded(*size, self.max_size))
            await self.relay(tab)
        except asyncio.CancelledError:
            await websocket.close()
        finally:
            if tab.service is not None:
                await tab.service.end()  # counted until its process is gone
            self.handlers.discard(task)
            if self.tabs.get(key) is tab:
                del self.tabs[key]
            tab.done.set()
        return websocket

    async def admit(self, key: str) -> Tab | None:
        """A new tab for `key` (its older tab closed and its app ended first); None when
        `max_sessions` apps still run."""
        async with self.admission:
            old = self.tabs.get(key)
            if old is not None:
                await old.websocket.close()  # its handler ends its app
                await old.done.wait()
            if len(self.tabs) >= self.max_sessions:
                return None
            websocket = web.WebSocketResponse(heartbeat=15, max_msg_size=MAX_MESSAGE_BYTES)
            tab = self.tabs[key] = Tab(key, websocket)
            return tab

    async def relay(self, tab: Tab) -> None:
        """The browser's messages to the app until the tab closes or sends no key for
        `idle_seconds` after the app first drew (textual.js: ["stdin", text], ["resize",
        {...}], ["ping", x], ...)."""
        websocket, service = tab.websocket, tab.service
        assert service is not None, "(run_tab started the tab's app)"
        last_key, throttle = 0.0, Throttle(MESSAGES_PER_SECOND)
        while True:
            since = max(last_key, tab.first_output or time.monotonic())
            left = since + self.idle_seconds - time.monotonic()
            try:
                message = await websocket.receive(timeout=max(left, 0.01))
            except TimeoutError:
                if (
                    tab.first_output is None
                    or max(last_key, tab.first_output) + self.idle_seconds > time.monotonic()
                ):
                    continue
                await websocket.close()  # idle: the session stays resumable
                return
            if message.type in (
                WSMsgType.CLOSE,
                WSMsgType.CLOSING,
                WSMsgType.CLOSED,
                WSMsgType.ERROR,
            ):
                return
            await throttle.take()
            kind, payload = parse_message(message)
            if kind == "stdin" and isinstance(payload, str):
                last_key = time.monotonic()
                await service.send_bytes(payload.encode("utf-8", "replace"))
            elif kind == "resize" and (size := message_size(payload)) is not None:
                await service.set_terminal_size(*bounded(*size, self.max_size))
            elif kind == "ping" and isinstance(payload, str):
                await websocket.send_json(["pong", payload])
            elif kind in ("stdin", "resize", "ping", None):
                await websocket.close(
                    code=WSCloseCode.POLICY_VIOLATION, message=b"not a message of the study's page"
                )
                return

    def tab_command(self, entry: Entry) -> str:
        """The shell command of a tab's app (``exec``: the app's parent is the server)."""
        argv = [
            sys.executable,
            "-m",
            "lfdtui",
            "run" if entry.kind == "kiosk" else "join",
            "--sessions",
            str(self.sessions),
            "--condition",
            self.condition,
        ]
        if self.study is not None:
            argv += ["--study", str(self.study)]
        if entry.kind != "kiosk":
            assert entry.participant is not None, "(a link's tab is a participant's)"
            argv += ["--participant", entry.participant, "--entry", entry.kind]
            for name, value in entry.parameters:
                argv += ["--param", f"{name}={value}"]
        return "exec " + shlex.join(argv)
