"""A real deployment: the deployment guide's nginx recipe (docs/guide/deployment.md) (TLS, websocket
upgrades) in front of `lfdtui serve`, on 127.0.0.1 with a throwaway self-signed certificate, and
headless chromium as the participant: a personal link opens the study, consent, a demonstration, the
tab is closed, the same link in a new tab is back where it left off, the study is finished and the
completion code shows (and the browser is sent to the completion address); a second link in
parallel is a second session; a page of another site cannot open a session.

Needs nginx, chromium and openssl (or the cryptography package): skipped without them, except
in CI (LFDTUI_CI set), where .ci/run installs them and a missing one fails the test.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lfdtui.store.links import LinkStore
from lfdtui.store.log_reader import find_sessions, read_log
from test_serve import ANSI, free_port, wait_for_port
from test_serve_access import STUDY, start_server, stop_server, write_study
from test_ssh import need

aiohttp = pytest.importorskip("aiohttp")
REPO = Path(__file__).resolve().parents[1]
REDIRECT = "https://platform.invalid/complete?cc=WEBDONE7"

# The guide's recipe, verbatim (names, paths and ports replaced by `recipe_for`).
NGINX_RECIPE = """\
# /etc/nginx/conf.d/lfdtui.conf: HTTPS for lfdtui serve --port 8000 --public-url https://study.example.org
map $http_upgrade $connection_upgrade {
    default upgrade;
    ""      close;
}
server {
    listen 443 ssl;
    server_name study.example.org;
    ssl_certificate     /etc/letsencrypt/live/study.example.org/fullchain.pem;
    ssl_certificate_key /etc/letsencrypt/live/study.example.org/privkey.pem;
    ssl_protocols TLSv1.2 TLSv1.3;
    access_log off;        # its lines would hold every participant's link
    client_max_body_size 4k;
    location / {
        proxy_pass http://127.0.0.1:8000;
        proxy_http_version 1.1;
        proxy_set_header Host $http_host;
        proxy_set_header Upgrade $http_upgrade;
        proxy_set_header Connection $connection_upgrade;
        proxy_read_timeout 1h;
        proxy_buffering off;
    }
}
"""


def recipe_for(port: int, upstream: int, cert: Path, key: Path) -> str:
    text = NGINX_RECIPE
    for old, new in (
        ("listen 443 ssl", f"listen 127.0.0.1:{port} ssl"),
        ("server_name study.example.org", "server_name 127.0.0.1"),
        ("/etc/letsencrypt/live/study.example.org/fullchain.pem", str(cert)),
        ("/etc/letsencrypt/live/study.example.org/privkey.pem", str(key)),
        ("http://127.0.0.1:8000", f"http://127.0.0.1:{upstream}"),
    ):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def self_signed(folder: Path) -> tuple[Path, Path, str]:
    """A throwaway certificate for 127.0.0.1 (openssl); returns cert, key and its SPKI hash."""
    openssl = need(shutil.which("openssl"), "openssl", "openssl")
    cert, key = folder / "cert.pem", folder / "key.pem"
    subprocess.run(
        [
            openssl,
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=127.0.0.1",
            "-addext",
            "subjectAltName=IP:127.0.0.1",
            "-keyout",
            str(key),
            "-out",
            str(cert),
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    der = subprocess.run(
        f"{openssl} x509 -in {cert} -pubkey -noout | {openssl} pkey -pubin -outform der",
        shell=True,
        check=True,
        capture_output=True,
        timeout=60,
    ).stdout
    return cert, key, base64.b64encode(hashlib.sha256(der).digest()).decode()


def test_the_documented_recipe_is_the_tested_one():
    readme = (REPO / "docs" / "guide" / "deployment.md").read_text(encoding="utf-8")
    assert (
        "".join(f"    {line}\n" if line else "\n" for line in NGINX_RECIPE.splitlines()) in readme
    )


def test_ci_installs_nginx():
    script = (REPO / ".ci" / "run").read_text()
    install = script[script.index("apt-get install") :]
    assert "command -v nginx" in script and "nginx" in install[: install.index(">/dev/null")]


class Browser:
    """Headless chromium driven over the DevTools protocol; collects what each tab's
    websockets receive (the app's terminal output, textual-serve's messages)."""

    def __init__(self, port: int):
        self.port = port
        self.client = None

    async def targets(self) -> list[dict]:
        async with self.client.get(f"http://127.0.0.1:{self.port}/json/list") as response:
            return [t for t in await response.json() if t.get("type") == "page"]

    async def new_tab(self, url: str) -> Page:
        async with self.client.put(f"http://127.0.0.1:{self.port}/json/new?about:blank") as r:
            target = await r.json()
        page = Page(
            self,
            target["id"],
            await self.client.ws_connect(target["webSocketDebuggerUrl"], max_msg_size=0),
        )
        page.listener = asyncio.create_task(page.listen())
        await page.call("Network.enable")
        await page.call("Page.enable")
        await page.call("Emulation.setFocusEmulationEnabled", enabled=True)  # every tab focused
        await page.call("Page.navigate", url=url)
        return page


class Page:
    def __init__(self, browser: Browser, target: str, ws):
        self.browser, self.target, self.ws = browser, target, ws
        self.next_id, self.waiting, self.output, self.texts = 0, {}, b"", []
        self.requests: list[str] = []
        self.listener = None

    async def listen(self) -> None:
        async for msg in self.ws:
            data = json.loads(msg.data)
            if "id" in data and data["id"] in self.waiting:
                self.waiting.pop(data["id"]).set_result(data)
                continue
            method, params = data.get("method"), data.get("params", {})
            if method == "Network.webSocketFrameReceived":
                frame = params["response"]
                if frame["opcode"] == 2:
                    self.output += base64.b64decode(frame["payloadData"])
                else:
                    self.texts.append(frame["payloadData"])
            elif method == "Network.requestWillBeSent":
                self.requests.append(params["request"]["url"])

    async def call(self, method: str, **params):
        self.next_id += 1
        future = asyncio.get_running_loop().create_future()
        self.waiting[self.next_id] = future
        await self.ws.send_str(json.dumps({"id": self.next_id, "method": method, "params": params}))
        reply = await asyncio.wait_for(future, 30)
        assert "error" not in reply, (method, reply)
        return reply.get("result", {})

    def text(self) -> str:
        return ANSI.sub(b"", self.output).decode("utf-8", "replace")

    async def wait_for(self, text: str, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.text():
            assert time.monotonic() < deadline, f"{text!r} did not arrive:\n{self.text()[-1500:]}"
            await asyncio.sleep(0.1)

    async def press(self, *keys: str) -> None:
        """Keys as a person presses them, into the terminal (Enter, ArrowLeft, 'y', ...)."""
        await self.call("Page.bringToFront")
        await self.call(
            "Runtime.evaluate",
            expression="document.querySelector('.xterm-helper-textarea').focus()",
        )
        for key in keys:
            codes = {
                "Enter": ("Enter", 13, "\r"),
                "ArrowLeft": ("ArrowLeft", 37, ""),
                "ArrowUp": ("ArrowUp", 38, ""),
                "ArrowRight": ("ArrowRight", 39, ""),
            }
            if key in codes:
                code, vk, text = codes[key]
            else:
                code = f"Key{key.upper()}" if key.isalpha() else f"Digit{key}"
                vk, text = ord(key.upper()), key
            extra = {"text": text} if text else {}
            await self.call(
                "Input.dispatchKeyEvent",
                type="keyDown",
                key=key,
                code=code,
                windowsVirtualKeyCode=vk,
                **extra,
            )
            await self.call(
                "Input.dispatchKeyEvent", type="keyUp", key=key, code=code, windowsVirtualKeyCode=vk
            )
            await asyncio.sleep(0.1)

    async def close(self) -> None:
        async with self.browser.client.get(
            f"http://127.0.0.1:{self.browser.port}/json/close/{self.target}"
        ):
            pass
        self.listener.cancel()
        await self.ws.close()


EVIL_PAGE = """<!DOCTYPE html><html><body><script>
const ws = new WebSocket("{target}");
ws.onopen = () => {{ document.title = "opened"; }};
ws.onclose = () => {{ if (document.title !== "opened") document.title = "refused"; }};
</script></body></html>"""


def logged(sessions: Path, pid: str) -> list[dict]:
    paths = find_sessions(sessions, pid)
    return read_log(paths[-1]).events if paths else []


async def step(page: Page, sessions: Path, pid: str, *keys: str, then: str) -> None:
    """Press `keys`; wait until the log (the truth) has a new `then` record (a step name or
    an event type)."""
    before = len(logged(sessions, pid))
    await page.press(*keys)
    deadline = time.monotonic() + 45
    again = time.monotonic() + 5
    while not any(
        e.get("name") == then or e["type"] == then for e in logged(sessions, pid)[before:]
    ):
        assert time.monotonic() < deadline, (then, logged(sessions, pid)[before:])
        if keys == ("Enter",) and time.monotonic() > again:
            await page.press("Enter")  # a text longer than the page first shows its rest
            again = time.monotonic() + 5
        await asyncio.sleep(0.1)


async def _participants(
    browser: Browser, site: str, tokens: dict[str, str], evil: str, sessions: Path
) -> None:
    async with aiohttp.ClientSession() as client:
        browser.client = client
        first = await browser.new_tab(f"{site}/p/{tokens['P01']}")
        await first.wait_for("Explanatory statement")
        second = await browser.new_tab(f"{site}/p/{tokens['P02']}")  # in parallel
        await second.wait_for("Explanatory statement")
        await step(second, sessions, "P02", "Enter", then="consent")
        for keys, then in (
            (("Enter",), "consent"),
            (("y",), "demographics"),
            (("4", "2", "Enter"), "instructions"),
            (("Enter",), "practice"),
            (("Enter",), "choose_start"),
            (("ArrowRight",), "practice_feedback"),
            (("Enter",), "demonstration"),
        ):  # consent, a demonstration
            await step(first, sessions, "P01", *keys, then=then)
        await first.close()  # the tab is closed
        await second.close()
        again = await browser.new_tab(f"{site}/p/{tokens['P01']}")  # the same link again
        await again.wait_for("Demonstration 1 of 1")  # where it left off
        await again.wait_for("Choose a start cell")
        for keys, then in (
            (("Enter",), "choose_start"),
            (("ArrowLeft",), "performance"),
            (("Enter",), "explanation"),
            (("Enter",), "action_prediction"),
            (("ArrowLeft", "2"), "goal_prediction"),
            (("p", "1"), "demonstration"),  # set 2 of min_sets = 2
            (("Enter",), "choose_start"),
            (("ArrowLeft",), "performance"),
            (("Enter",), "explanation"),
            (("Enter",), "action_prediction"),
            (("ArrowUp", "1"), "goal_prediction"),
            (("p", "6"), "survey"),
            (("5", "7", "4", "5", "Enter"), "debrief"),
        ):
            await step(again, sessions, "P01", *keys, then=then)
        await again.wait_for("Your completion code:")
        await again.wait_for("WEBDONE7")
        deadline = time.monotonic() + 30
        while REDIRECT not in again.requests:  # the browser goes there
            assert time.monotonic() < deadline, again.requests
            await again.press("Enter")  # Enter first shows any part not yet on the page
            await asyncio.sleep(5)
        await again.close()
        stranger = await browser.new_tab(evil)  # another site's page
        deadline = time.monotonic() + 30
        while True:
            title = (
                await stranger.call(
                    "Runtime.evaluate", expression="document.title", returnByValue=True
                )
            )["result"].get("value")
            if title in ("opened", "refused"):
                break
            assert time.monotonic() < deadline, "the cross-site page never finished"
            await asyncio.sleep(0.2)
        assert title == "refused"
        await stranger.close()
        ws_url = f"wss://{site.split('://')[1]}/p/{tokens['P03']}/ws"
        try:  # what that page got, through nginx
            async with client.ws_connect(ws_url, ssl=False, origin=evil.rstrip("/")):
                raise AssertionError("a cross-site websocket was accepted")
        except aiohttp.WSServerHandshakeError as error:
            assert error.status == 403


async def test_a_participant_link_through_nginx_with_tls_in_chromium(tmp_path):
    nginx = need(shutil.which("nginx") or "/usr/sbin/nginx", "nginx", "nginx")
    chromium = need(
        shutil.which("chromium") or shutil.which("chromium-browser"), "chromium", "chromium"
    )
    cert, key, spki = self_signed(tmp_path)
    write_study(tmp_path)
    (tmp_path / "study.toml").write_text(
        STUDY.replace("https://platform.example/complete?cc=WEBDONE7", REDIRECT)
    )
    tokens = dict(LinkStore(tmp_path / "sessions").create(3))
    site_port, upstream = free_port(), free_port()
    site = f"https://127.0.0.1:{site_port}"
    conf = tmp_path / "nginx.conf"
    conf.write_text(f"""daemon off;
master_process on;
worker_processes 1;
user root;
pid {tmp_path}/nginx.pid;
error_log {tmp_path}/nginx-error.log;
events {{ worker_connections 64; }}
http {{
    client_body_temp_path {tmp_path}/body;
    proxy_temp_path {tmp_path}/proxy;
    fastcgi_temp_path {tmp_path}/fastcgi;
    uwsgi_temp_path {tmp_path}/uwsgi;
    scgi_temp_path {tmp_path}/scgi;
{recipe_for(site_port, upstream, cert, key)}}}
""")
    check = subprocess.run(
        [nginx, "-t", "-c", str(conf), "-p", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert check.returncode == 0, check.stderr
    (tmp_path / "evil").mkdir()
    (tmp_path / "evil" / "index.html").write_text(
        EVIL_PAGE.format(
            target=f"wss://127.0.0.1:{site_port}/p/{tokens['P03']}/ws?width=80&height=24"
        )
    )
    evil_port = free_port()
    procs = []
    try:
        server, _, _ = start_server(tmp_path, port=upstream, public_url=site)
        procs.append(server)
        procs.append(
            subprocess.Popen(
                ["timeout", "-k", "5", "600", nginx, "-c", str(conf), "-p", str(tmp_path)],
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        procs.append(
            subprocess.Popen(
                [
                    "timeout",
                    "-k",
                    "5",
                    "600",
                    sys.executable,
                    "-m",
                    "http.server",
                    "--bind",
                    "127.0.0.1",
                    str(evil_port),
                ],
                cwd=tmp_path / "evil",
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        wait_for_port(site_port, procs[1], tmp_path / "nginx-error.log")
        profile = tmp_path / "profile"
        procs.append(
            subprocess.Popen(
                [
                    "timeout",
                    "-k",
                    "5",
                    "600",
                    chromium,
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    f"--user-data-dir={profile}",
                    f"--ignore-certificate-errors-spki-list={spki}",
                    "--window-size=1280,800",
                    "--remote-debugging-address=127.0.0.1",
                    "--remote-debugging-port=0",
                    "about:blank",
                ],
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            assert procs[-1].poll() is None and time.monotonic() < deadline, "no chromium"
            time.sleep(0.1)
        browser = Browser(int(port_file.read_text().split()[0]))
        await _participants(
            browser, site, tokens, f"http://127.0.0.1:{evil_port}/", tmp_path / "sessions"
        )
    finally:
        for proc in reversed(procs):
            stop_server(proc)
    [p01] = find_sessions(tmp_path / "sessions", "P01")
    log = read_log(p01)
    kinds = [e["type"] for e in log.events]
    assert log.header["entry"] == "link" and kinds.count("resumed") == 1
    assert [e["valid"] for e in log.events if e["type"] == "demo_end"] == [
        True,
        True,
        True,
    ]  # practice, set 1, set 2
    assert log.events[-1]["how"] == "completed"
    assert [e["code"] for e in log.events if e["type"] == "completion"] == ["WEBDONE7"]
    [p02] = find_sessions(tmp_path / "sessions", "P02")  # a second session
    assert p02 != p01 and "consent" not in [e["type"] for e in read_log(p02).events]
    assert find_sessions(tmp_path / "sessions", "P03") == []  # the stranger's: none
    assert not (tmp_path / "access.log").exists()
