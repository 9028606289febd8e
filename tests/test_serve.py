"""`lfdtui serve --open` (kiosk mode) for real: a served page over HTTP, the websocket
textual-serve's page opens (one `lfdtui run` process per tab), and, where Debian's chromium is
installed, a headless browser that opens the page and starts a session by typing into it.
Participant links and the access checks are in test_serve_access.py.

Everything listens on 127.0.0.1 on a free high port; the server runs under `timeout`, in its
own process group, which the fixture's teardown ends (first SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from lfdtui.store.log_reader import NeverStarted, find_sessions, read_log

aiohttp = pytest.importorskip("aiohttp")  # textual-serve's own dependency

ANSI = re.compile(rb"\x1b(\[[0-?]*[ -/]*[@-~]|\][^\x07\x1b]*(\x07|\x1b\\)|[PX^_][^\x1b]*\x1b\\|.)")
FIELD_HAS_FOCUS = re.compile(rb"p(\x1b\[[0-9;]*m)+articipant ID")
"""The id field's placeholder with the cursor (a differently styled first letter) on it."""
SERVER_LIFETIME = 120  # seconds: the server stops by itself after this


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for_port(port: int, proc: subprocess.Popen, log: Path, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"lfdtui serve exited ({proc.returncode}):\n{log.read_text()}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"lfdtui serve did not listen on {port}:\n{log.read_text()}")


def app_processes(marker: str) -> list[int]:
    """Pids of `lfdtui run` processes whose command line has `marker` (our sessions folder)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"run" in argv and marker.encode() in argv and b"lfdtui" in argv:
            pids.append(int(entry.name))
    return pids


class Served:
    def __init__(self, port: int, sessions: Path, proc: subprocess.Popen, log: Path):
        self.port, self.sessions, self.proc, self.log = port, sessions, proc, log
        self.url = f"http://127.0.0.1:{port}"


@pytest.fixture
def served(tmp_path):
    port = free_port()
    sessions = tmp_path / "sessions"
    log = tmp_path / "serve.log"
    study = tmp_path / "study.toml"  # the default study, blocks of 2: any two tabs are balanced
    study.write_text("[study]\nblock_size = 2\n", encoding="utf-8")
    argv = [
        sys.executable,
        "-m",
        "lfdtui",
        "serve",
        "--port",
        str(port),
        "--sessions",
        str(sessions),
        "--open",
        "--study",
        str(study),
        "--pilot",
    ]  # the default study's statement
    if shutil.which("timeout"):
        argv = ["timeout", "-k", "5", str(SERVER_LIFETIME), *argv]
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            argv,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=tmp_path,
            start_new_session=True,
        )
    try:
        wait_for_port(port, proc, log)
        yield Served(port, sessions, proc, log)
    finally:
        for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
            try:
                os.killpg(proc.pid, sig)  # the server, `timeout` and every tab's app
            except ProcessLookupError:
                break
            try:
                proc.wait(wait)
                break
            except subprocess.TimeoutExpired:
                continue


def get(url: str) -> tuple[int, str, str]:
    with urllib.request.urlopen(url, timeout=10) as response:
        return response.status, response.headers.get("Content-Type", ""), response.read().decode()


def test_served_page_loads(served):
    status, content_type, page = get(served.url + "/")
    assert status == 200 and content_type.startswith("text/html")
    assert f'data-session-websocket-url="ws://127.0.0.1:{served.port}/ws"' in page
    assert f'src="{served.url}/static/js/textual.js"' in page
    assert "lfdtui study" in page
    assert "fonts.googleapis.com" not in page  # no third-party request from the page
    status, _, script = get(served.url + "/static/js/textual.js")
    assert status == 200 and len(script) > 10_000
    output = served.log.read_text()
    assert "--open: anyone who can open" in output and "trusted network" in output


class Tab:
    """What a browser tab does with the page's websocket: textual-serve's protocol (JSON text
    frames ["stdin", keys], ["resize", ...] in; the app's terminal output as binary frames)."""

    def __init__(self, ws):
        self.ws = ws
        self.screen = b""

    def text(self) -> str:
        return ANSI.sub(b"", self.screen).decode("utf-8", "replace")

    async def wait_for(self, text: str | re.Pattern, timeout: float = 20.0) -> None:
        """Wait until `text` is on the screen (a regex is searched in the raw output)."""

        def there() -> bool:
            if isinstance(text, re.Pattern):
                return text.search(self.screen) is not None
            return text in self.text()

        deadline = time.monotonic() + timeout
        while not there():
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{text!r} did not arrive; got:\n{self.text()[-2000:]}")
            try:
                msg = await asyncio.wait_for(self.ws.receive(), left)
            except TimeoutError:
                continue
            if msg.type == aiohttp.WSMsgType.BINARY:
                self.screen += msg.data
            elif msg.type in (
                aiohttp.WSMsgType.CLOSE,
                aiohttp.WSMsgType.CLOSED,
                aiohttp.WSMsgType.ERROR,
            ):
                raise AssertionError(
                    f"the websocket closed before {text!r}:\n{self.text()[-2000:]}"
                )

    async def keys(self, data: str) -> None:
        """Send keys one frame each, as the page's terminal does (a key press, a frame)."""
        self.screen = b""  # from now on, only what the keys bring
        for key in data:
            await self.ws.send_str(json.dumps(["stdin", key]))

    async def type_id(self, pid: str, then: str) -> None:
        """Type a participant id the way a person does: once the field shows its cursor
        (keys pressed before the field has focus go nowhere), check the echo, press Enter."""
        await self.wait_for(FIELD_HAS_FOCUS)
        await self.keys(pid)
        await self.wait_for(pid)
        await self.keys("\r")
        await self.wait_for(then)


async def _two_tabs(served: Served) -> None:
    url = f"ws://127.0.0.1:{served.port}/ws?width=80&height=24"
    async with aiohttp.ClientSession() as client:
        async with (
            client.ws_connect(url, origin=served.url) as ws1,
            client.ws_connect(url, origin=served.url) as ws2,
        ):
            tab1, tab2 = Tab(ws1), Tab(ws2)
            await asyncio.gather(tab1.wait_for("Welcome"), tab2.wait_for("Welcome"))
            await asyncio.gather(
                tab1.type_id("WEB1", "Explanatory statement"),
                tab2.type_id("WEB2", "Explanatory statement"),
            )
            assert len(app_processes(str(served.sessions))) == 2  # one app per tab
            await tab1.keys("\r")  # the statement does not fit: the rest first
            await tab1.wait_for("Enter continue")
            await tab1.keys("\r")
            await tab1.wait_for("Do you consent")
            await tab1.keys("y")
            await tab1.wait_for("About you")


async def test_each_browser_tab_is_its_own_session(served):
    await _two_tabs(served)
    # Closing a tab ends its app (textual-serve sends it "quit"); nothing is left running.
    wait_for_no_apps(served, 15)
    logs = {pid: find_sessions(served.sessions, pid) for pid in ("WEB1", "WEB2")}
    assert all(len(paths) == 1 for paths in logs.values()), logs
    first = read_log(logs["WEB1"][0])
    assert first.header["terminal_size"] == [80, 24]
    assert first.header["entry"] == "kiosk"
    assert [e for e in first.events if e["type"] == "consent"][0]["agree"] is True
    assert {e["type"] for e in read_log(logs["WEB2"][0]).events} <= {"step"}
    assert (served.sessions.stat().st_mode & 0o777) == 0o700
    for paths in logs.values():
        assert (paths[0].stat().st_mode & 0o777) == 0o600
        check = subprocess.run(
            [sys.executable, "-m", "lfdtui", "log", "check", str(paths[0])],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert check.returncode == 0, check.stdout + check.stderr  # a closed tab: resumable
        assert "resumable" in check.stdout
    records = json.loads((served.sessions / "assignments.json").read_text())["records"]
    assert sorted(r["condition"] for r in records) == ["ef", "nf"]  # auto: balanced


def server_pid(served: Served) -> int:
    """The pid of the server itself (the fixture may run it under `timeout`)."""
    pid = served.proc.pid
    children = Path(f"/proc/{pid}/task/{pid}/children")
    if Path(f"/proc/{pid}/comm").read_text().strip() == "timeout" and children.exists():
        return int(children.read_text().split()[0])
    return pid


def wait_for_no_apps(served: Served, timeout: float = 10.0) -> float:
    start = time.monotonic()
    while app_processes(str(served.sessions)) and time.monotonic() - start < timeout:
        time.sleep(0.1)
    assert app_processes(str(served.sessions)) == []
    return time.monotonic() - start


async def _stop_with_a_tab_open(served: Served, sig: int) -> float:
    url = f"ws://127.0.0.1:{served.port}/ws?width=80&height=24"
    async with aiohttp.ClientSession() as client:
        async with client.ws_connect(url, origin=served.url) as ws:
            tab = Tab(ws)
            await tab.wait_for("Welcome")
            await tab.type_id("STOP1", "Explanatory statement")
            assert len(app_processes(str(served.sessions))) == 1
            start = time.monotonic()
            os.kill(server_pid(served), sig)
            async for _ in ws:  # a browser answers the close at once
                pass
            while served.proc.poll() is None and time.monotonic() - start < 20:
                await asyncio.sleep(0.05)
            return time.monotonic() - start


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["stopped", "killed"])
async def test_an_open_tab_ends_with_the_server(served, sig):
    # Stopped: without lfdtui's shutdown hook aiohttp waits up to 60 s for open websockets.
    # Killed: textual-serve's apps would run on for ever; each follows its server instead.
    took = await _stop_with_a_tab_open(served, sig)
    assert served.proc.returncode is not None and took < 10, took
    wait_for_no_apps(served)
    [path] = find_sessions(served.sessions, "STOP1")
    check = subprocess.run(
        [sys.executable, "-m", "lfdtui", "log", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert check.returncode == 0 and "resumable" in check.stdout, check.stdout + check.stderr


def test_serve_refuses_a_port_in_use_and_a_bad_condition(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "serve",
                "--port",
                str(port),
                "--sessions",
                str(tmp_path / "s"),
                "--pilot",
            ],
            capture_output=True,
            text=True,
            timeout=60,
            stdin=subprocess.DEVNULL,
        )
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"error: cannot listen on 127.0.0.1:{port}" in out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "lfdtui", "serve", "--condition", "xx"],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 2 and "unknown condition 'xx'" in out.stderr


# ------------------------------------------------------------- a real (headless) browser
class DevTools:
    """A minimal Chrome DevTools Protocol client over aiohttp's websocket."""

    def __init__(self, ws):
        self.ws, self.next_id = ws, 0

    async def call(self, method: str, **params):
        self.next_id += 1
        await self.ws.send_str(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads((await asyncio.wait_for(self.ws.receive(), 20)).data)
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise AssertionError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    async def evaluate(self, expression: str):
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    async def wait_js(self, expression: str, timeout: float = 20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = await self.evaluate(expression)
            if value:
                return value
            await asyncio.sleep(0.2)
        raise AssertionError(f"{expression} stayed false")


async def _first_event(sessions: Path, participant: str, timeout: float = 30.0) -> None:
    """Until the session of `participant` has logged its first event: its log holds the
    header alone for a moment, and the test reads that event once the browser is gone."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if any(read_log(path).events for path in find_sessions(sessions, participant)):
                return
        except NeverStarted:
            pass  # the header is being written
        assert time.monotonic() < deadline, "the session logged no event"
        await asyncio.sleep(0.2)


async def _browse(served: Served, devtools_port: int) -> None:
    async with aiohttp.ClientSession() as client:
        async with client.get(f"http://127.0.0.1:{devtools_port}/json/list") as response:
            pages = [p for p in await response.json() if p.get("type") == "page"]
        async with client.ws_connect(pages[0]["webSocketDebuggerUrl"], max_msg_size=0) as ws:
            tools = DevTools(ws)
            await tools.call("Page.navigate", url=served.url + "/")
            # The page's script opens the websocket; the first byte of the app's output
            # marks the body, and the terminal element gets a size.
            await tools.wait_js("document.body.classList.contains('-first-byte')")
            await tools.wait_js("document.querySelector('.xterm-screen') !== null")
            sessions = served.sessions

            async def press(key: str, code: str, vk: int, text: str = "") -> None:
                extra = {"text": text} if text else {}
                await tools.call(
                    "Input.dispatchKeyEvent",
                    type="keyDown",
                    key=key,
                    code=code,
                    windowsVirtualKeyCode=vk,
                    **extra,
                )
                await tools.call(
                    "Input.dispatchKeyEvent",
                    type="keyUp",
                    key=key,
                    code=code,
                    windowsVirtualKeyCode=vk,
                )
                await asyncio.sleep(0.05)  # a person's pace, one key at a time

            await asyncio.sleep(1.0)  # the id field takes focus after the paint
            for attempt in range(4):  # keys before it has focus go nowhere
                await tools.evaluate("document.querySelector('.xterm-helper-textarea').focus()")
                if attempt:
                    for _ in range(6):
                        await press("Backspace", "Backspace", 8)
                for ch in "BRW1":
                    await press(ch, f"Key{ch}" if ch.isalpha() else f"Digit{ch}", ord(ch), ch)
                await asyncio.sleep(0.3)
                await press("Enter", "Enter", 13, "\r")
                deadline = time.monotonic() + 4.0 + 2 * attempt
                while time.monotonic() < deadline:
                    if sessions.exists() and find_sessions(sessions, "BRW1"):
                        return await _first_event(sessions, "BRW1")
                    await asyncio.sleep(0.2)
            raise AssertionError("typing a participant id in the browser started no session")


async def test_headless_browser_starts_a_session(served, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        message = "chromium is not installed (apt-get install chromium)"
        if os.environ.get("LFDTUI_CI"):
            pytest.fail(message + ": .ci/run installs it, so CI must not skip this test")
        pytest.skip(message)
    profile = tmp_path / "chromium-profile"
    argv = [
        chromium,
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--remote-debugging-address=127.0.0.1",
        "--remote-debugging-port=0",
        f"--user-data-dir={profile}",
        "--window-size=1280,800",
        "about:blank",
    ]
    if shutil.which("timeout"):
        argv = ["timeout", "-k", "5", "90", *argv]
    with open(tmp_path / "chromium.log", "wb") as out:
        browser = subprocess.Popen(
            argv,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            assert browser.poll() is None, (tmp_path / "chromium.log").read_text()[-2000:]
            assert time.monotonic() < deadline, "chromium did not open its DevTools port"
            time.sleep(0.1)
        devtools_port = int(port_file.read_text().split()[0])
        await _browse(served, devtools_port)
    finally:
        try:
            os.killpg(browser.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        browser.wait(10)
    log = read_log(find_sessions(served.sessions, "BRW1")[0])
    assert log.header["participant"] == "BRW1"
    assert log.events[0] == {**log.events[0], "type": "step", "name": "statement"}
