"""`lfdtui serve` with participant links, for real (a server process, websockets speaking
textual-serve's protocol): a link starts, resumes and re-shows its session; the probes a
stranger can try (cross-site page, foreign Host, a flood of tabs, guessing ids or links, an
abandoned tab) are refused or ended; a general link takes a platform's parameters."""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lfdtui.store.links import LinkStore, display_code
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.study.schema import LOG_SCHEMA_VERSION
from test_serve import Tab, free_port, wait_for_port
from test_ssh import STUDY as SSH_STUDY

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

aiohttp = pytest.importorskip("aiohttp")

STUDY = (
    SSH_STUDY
    + """\
[completion]
code = "WEBDONE7"
redirect_url = "https://platform.example/complete?cc=WEBDONE7"
[platform]
parameters = ["STUDY_ID"]
"""
)
RIGHT, LEFT, UP, ENTER = "\x1b[C", "\x1b[D", "\x1b[A", "\r"
WEBSOCKET = re.compile(r'data-session-websocket-url="([^"]*)"')


def app_processes(marker: str) -> list[int]:
    """Pids of tab apps (`lfdtui join` or `run`) whose command line has `marker`."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0") if entry.name.isdigit() else []
        except OSError:
            continue
        if b"lfdtui" in argv and marker.encode() in argv and ({b"run", b"join"} & set(argv)):
            pids.append(int(entry.name))
    return pids


class Rig:
    def __init__(
        self, tmp: Path, port: int, proc: subprocess.Popen, log: Path, tokens: dict[str, str]
    ):
        self.tmp, self.port, self.proc, self.log, self.tokens = tmp, port, proc, log, tokens
        self.url = f"http://127.0.0.1:{port}"
        self.sessions = tmp / "sessions"

    def link(self, pid: str) -> str:
        return f"{self.url}/p/{self.tokens[pid]}"


def write_study(folder: Path) -> Path:
    (folder / "world.txt").write_text("P.N\n")
    (folder / "practice.txt").write_text(".P\n")
    (folder / "study.toml").write_text(STUDY)
    return folder / "study.toml"


def start_server(
    tmp: Path, *options: str, port: int | None = None, public_url: str | None = None
) -> tuple[subprocess.Popen, int, Path]:
    port = port or free_port()
    log = tmp / f"serve-{port}.log"
    argv = [
        sys.executable,
        "-m",
        "lfdtui",
        "serve",
        "--port",
        str(port),
        "--sessions",
        str(tmp / "sessions"),
        "--study",
        str(tmp / "study.toml"),
        *options,
    ]
    if public_url:
        argv += ["--public-url", public_url]
    if shutil.which("timeout"):
        argv = ["timeout", "-k", "5", "150", *argv]
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            argv,
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=tmp,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    wait_for_port(port, proc, log)
    return proc, port, log


def stop_server(proc: subprocess.Popen) -> None:
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def rig_factory(tmp_path):
    write_study(tmp_path)
    made = dict(LinkStore(tmp_path / "sessions").create(3))
    procs = []

    def start(*options: str) -> Rig:
        proc, port, log = start_server(tmp_path, *options)
        procs.append(proc)
        return Rig(tmp_path, port, proc, log, made)

    yield start
    for proc in procs:
        stop_server(proc)


async def open_page(client, url: str) -> str:
    """The websocket address of a link's page (textual.js adds the size to it)."""
    async with client.get(url) as response:
        assert response.status == 200, (response.status, await response.text())
        return WEBSOCKET.search(await response.text()).group(1)


async def connect(client, rig: Rig, url: str):
    ws_url = await open_page(client, url)
    return await client.ws_connect(ws_url + "?width=80&height=24", origin=rig.url)


async def step(tab: Tab, keys: str, then: str) -> None:
    await tab.keys(keys)
    await tab.wait_for(then, 30)


async def finish_from_demographics(tab: Tab) -> None:
    """The small study from 'About you' to its debrief (as the SSH test drives it)."""
    await step(tab, "4", "About you")
    await step(tab, "2" + ENTER, "The only page of instructions")
    await step(tab, ENTER, "Choose a start cell")
    await step(tab, ENTER, "Moves used: 0 /")
    await step(tab, RIGHT, "PRACTICE FEEDBACK")
    await step(tab, ENTER, "Demonstration 1 of 1")
    await tab.wait_for("Choose a start cell", 30)
    await step(tab, ENTER, "Moves used: 0 /")
    await step(tab, LEFT, "Robot performance")
    await step(tab, ENTER, "What the robot learnt")
    await step(tab, ENTER, "Action prediction")
    await step(tab, LEFT + "2", "Goal prediction")
    await step(tab, "p1", "Choose a start cell")  # set 2 of min_sets = 2
    await step(tab, ENTER, "Moves used: 0 /")
    await step(tab, LEFT, "Robot performance")
    await step(tab, ENTER, "What the robot learnt")
    await step(tab, ENTER, "Action prediction")  # the final predictions
    await step(tab, UP + "1", "Goal prediction")
    await step(tab, "p6", "Questionnaire")
    await step(tab, "5745", "type here")
    await step(tab, ENTER, "Thank you")


async def redirect_sent(ws, timeout: float = 20.0, required: bool = True) -> str | None:
    """The address of the ["open_url", ...] message the app sends the page (None when none
    came within `timeout` and it is not `required`)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            msg = await asyncio.wait_for(ws.receive(), deadline - time.monotonic())
        except TimeoutError:
            break
        if msg.type == aiohttp.WSMsgType.TEXT and msg.json()[0] == "open_url":
            assert msg.json()[1]["new_tab"] is False
            return msg.json()[1]["url"]
        assert msg.type in (aiohttp.WSMsgType.BINARY, aiohttp.WSMsgType.TEXT), msg
    if not required:
        return None
    raise AssertionError("no open_url message")


async def _link_lifecycle(rig: Rig) -> None:
    async with aiohttp.ClientSession() as client:
        async with await connect(client, rig, rig.link("P01")) as ws:  # no id to type
            tab = Tab(ws)
            await tab.wait_for("Explanatory statement", 30)
            await step(tab, ENTER, "Do you consent")
            await step(tab, "y", "About you")
        # the tab is closed; the same link, in a "new tab", is back at the same step
        async with await connect(client, rig, rig.link("P01")) as ws:
            tab = Tab(ws)
            await tab.wait_for("About you", 30)
            await finish_from_demographics(tab)
            await tab.wait_for("Your completion code:")
            await tab.wait_for("WEBDONE7")
            await tab.wait_for("Press Enter to return to the recruitment platform")
            url = None
            for _ in range(4):  # Enter first shows any part of the debrief not yet on screen
                await tab.keys(ENTER)
                url = await redirect_sent(ws, timeout=5, required=False)
                if url:
                    break
            assert url == "https://platform.example/complete?cc=WEBDONE7"
        [path] = find_sessions(rig.sessions, "P01")
        logged = read_log(path).events
        async with await connect(client, rig, rig.link("P01")) as ws:  # finished: the end again
            tab = Tab(ws)
            await tab.wait_for("The session is complete", 30)
            await tab.wait_for("WEBDONE7")
        assert read_log(path).events == logged  # and nothing new logged


async def test_a_link_starts_resumes_and_shows_its_end_again(rig_factory):
    rig = rig_factory()
    await _link_lifecycle(rig)
    [path] = find_sessions(rig.sessions, "P01")
    log = read_log(path)
    assert log.header["entry"] == "link" and log.header["schema"] == LOG_SCHEMA_VERSION
    assert "platform_parameters" not in log.header
    kinds = [e["type"] for e in log.events]
    assert kinds.count("resumed") == 1 and log.events[-1]["how"] == "completed"
    assert [e["code"] for e in log.events if e["type"] == "completion"] == ["WEBDONE7"]
    notes = [e["text"] for e in log.events if e["type"] == "note"]
    assert notes == [
        "completion: the browser was sent to https://platform.example/complete?cc=WEBDONE7"
    ]
    assert find_sessions(rig.sessions, "P02") == []
    replay = subprocess.run(
        [sys.executable, "-m", "lfdtui", "replay", str(path), "--headless", "--verify"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert rig.tokens["P01"] not in rig.log.read_text()  # no token in the server's log


async def _handshake_status(client, url: str, **headers) -> int:
    try:
        async with client.ws_connect(url, headers=headers):
            return 101
    except aiohttp.WSServerHandshakeError as error:
        return error.status


async def _cross_site(rig: Rig) -> None:
    async with aiohttp.ClientSession() as client:
        ws_url = await open_page(client, rig.link("P01")) + "?width=80&height=24"
        for origin in ("http://evil.example", f"http://localhost:{rig.port}", "null"):
            assert await _handshake_status(client, ws_url, Origin=origin) == 403
        assert await _handshake_status(client, ws_url) == 403  # no Origin at all
        async with client.get(rig.link("P01"), headers={"Origin": "http://evil.example"}) as r:
            assert r.status == 403 and "Refused" in await r.text()


async def test_a_cross_site_page_is_refused(rig_factory):
    rig = rig_factory()
    await _cross_site(rig)
    assert app_processes(str(rig.sessions)) == []
    assert find_sessions(rig.sessions, "P01") == []


async def _foreign_host(rig: Rig) -> None:
    async with aiohttp.ClientSession() as client:
        for host in ("evil.example", f"localhost:{rig.port}", f"127.0.0.1:{rig.port + 1}"):
            async with client.get(rig.link("P01"), headers={"Host": host}) as response:
                assert response.status == 403, host
                assert "data-session-websocket-url" not in await response.text()
            ws_url = f"ws://127.0.0.1:{rig.port}/p/{rig.tokens['P01']}/ws"
            assert (
                await _handshake_status(client, ws_url, Host=host, Origin=f"http://{host}") == 403
            )


async def test_a_foreign_host_is_refused(rig_factory):
    rig = rig_factory()
    await _foreign_host(rig)  # e.g. DNS rebinding: another name for this server
    assert app_processes(str(rig.sessions)) == []


async def _flood(rig: Rig) -> None:
    async with aiohttp.ClientSession() as client:
        first = await connect(client, rig, rig.link("P01"))
        second = await connect(client, rig, rig.link("P02"))
        await asyncio.gather(
            Tab(first).wait_for("Explanatory statement", 30),
            Tab(second).wait_for("Explanatory statement", 30),
        )
        # keep reading, as a browser does (an unread socket misses the server's heartbeat)
        readers = [asyncio.create_task(drain(ws)) for ws in (first, second)]
        async with client.get(rig.link("P03")) as response:  # full: a clear page
            assert response.status == 503 and "The study is busy" in await response.text()
        ws_url = f"ws://127.0.0.1:{rig.port}/p/{rig.tokens['P03']}/ws"
        assert await _handshake_status(client, ws_url, Origin=rig.url) == 503
        tabs = []
        for _ in range(6):  # more tabs of one link: each replaces the last, no new process
            tabs.append(await connect(client, rig, rig.link("P01")))
            await Tab(tabs[-1]).wait_for("Explanatory statement", 30)
            readers.append(asyncio.create_task(drain(tabs[-1])))
            assert len(app_processes(str(rig.sessions))) <= 2
        assert len(app_processes(str(rig.sessions))) == 2
        await asyncio.wait_for(readers[0], 20)  # P01's first tab was closed by the server
        assert first.closed is True and second.closed is False
        for ws in tabs + [first, second]:
            await ws.close()
        for reader in readers:
            reader.cancel()


async def drain(ws) -> None:
    async for _ in ws:
        pass


async def test_the_process_cap_holds_against_a_flood(rig_factory):
    rig = rig_factory("--max-sessions", "2")
    await _flood(rig)
    deadline = time.monotonic() + 15
    while app_processes(str(rig.sessions)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert app_processes(str(rig.sessions)) == []
    assert find_sessions(rig.sessions, "P03") == []
    assert len(find_sessions(rig.sessions, "P01")) == 1  # one session however many tabs


async def _oracle(rig: Rig) -> None:
    store = LinkStore(rig.sessions)
    store.revoke("P02")
    general = store.create_general("PROLIFIC_PID")
    code = display_code(rig.tokens["P03"])
    wrong_code = code[:-1] + ("y" if code.endswith("x") else "x")  # one character off
    probes = {
        "unknown": f"/p/{'a' * 26}",
        "revoked": f"/p/{rig.tokens['P02']}",
        "an id": "/p/P01",
        "an id's code": f"/p/{wrong_code}",
        "malformed": "/p/..%2f..%2fetc",
        "root": "/",
        "a general link as personal": f"/p/{general}",
        "a personal link as general": f"/g/{rig.tokens['P01']}?PROLIFIC_PID=abc&STUDY_ID=s",
        "a kiosk websocket": "/ws",
    }
    answers = {}
    async with aiohttp.ClientSession() as client:
        for what, path in probes.items():
            async with client.get(rig.url + path) as response:
                answers[what] = (response.status, await response.text())
        for what in ("unknown", "revoked", "an id"):
            ws_url = f"ws://127.0.0.1:{rig.port}{probes[what]}/ws"
            assert await _handshake_status(client, ws_url, Origin=rig.url) == 404
    assert {answer for answer in answers.values()} == {answers["unknown"]}, answers
    assert answers["unknown"][0] == 404 and "This link is not valid" in answers["unknown"][1]


async def test_no_oracle_for_ids_or_links(rig_factory):
    rig = rig_factory()
    LinkStore(rig.sessions)
    await _oracle(rig)
    assert app_processes(str(rig.sessions)) == []
    assert not list(rig.sessions.glob("*.jsonl"))


async def _idle(rig: Rig) -> float:
    async with aiohttp.ClientSession() as client:
        async with await connect(client, rig, rig.link("P01")) as ws:
            tab = Tab(ws)
            await tab.wait_for("Explanatory statement", 30)
            await step(tab, ENTER, "Do you consent")
            start = time.monotonic()
            async for msg in ws:  # no key: the server closes the tab
                assert msg.type in (aiohttp.WSMsgType.BINARY, aiohttp.WSMsgType.TEXT)
            took = time.monotonic() - start
        async with await connect(client, rig, rig.link("P01")) as ws:  # and it resumes
            await Tab(ws).wait_for("Do you consent", 30)
    return took


async def test_an_abandoned_tab_is_closed_and_its_session_resumes(rig_factory):
    rig = rig_factory("--idle-timeout", "0.05")  # 3 seconds
    took = await _idle(rig)
    assert 2.5 < took < 20, took
    [path] = find_sessions(rig.sessions, "P01")
    kinds = [e["type"] for e in read_log(path).events]
    assert kinds.count("resumed") == 1 and "end" not in kinds[kinds.index("resumed") :]


async def _general(rig: Rig, token: str) -> None:
    base = f"{rig.url}/g/{token}"
    async with aiohttp.ClientSession() as client:
        for query in (
            "",
            "?PROLIFIC_PID=5f1e2d",
            "?STUDY_ID=s1",
            "?PROLIFIC_PID=../x&STUDY_ID=s1",
            "?PROLIFIC_PID=P01&STUDY_ID=s1",
        ):  # P01 has a personal link
            async with client.get(base + query) as response:
                assert response.status == 404, query
        async with client.get(base) as response:
            assert "PROLIFIC_PID, STUDY_ID" in await response.text()
        url = base + "?PROLIFIC_PID=5f1e2d3c4b5a&STUDY_ID=st77&SESSION_ID=se9"
        for expect in ("Explanatory statement", "Do you consent"):
            async with await connect(client, rig, url) as ws:
                tab = Tab(ws)
                await tab.wait_for(expect, 30)
                if expect == "Explanatory statement":
                    await step(tab, ENTER, "Do you consent")


async def test_a_general_link_takes_the_platforms_parameters(rig_factory):
    rig = rig_factory()
    token = LinkStore(rig.sessions).create_general("PROLIFIC_PID")
    await _general(rig, token)
    [path] = find_sessions(rig.sessions, "5f1e2d3c4b5a")
    log = read_log(path)
    assert log.header["entry"] == "general_link"
    assert log.header["platform_parameters"] == {"PROLIFIC_PID": "5f1e2d3c4b5a", "STUDY_ID": "st77"}
    assert [e["type"] for e in log.events].count("resumed") == 1  # the same id resumed
    assert find_sessions(rig.sessions, "P01") == []


async def _not_its_session(rig: Rig) -> None:
    async with aiohttp.ClientSession() as client:
        async with await connect(client, rig, rig.link("P03")) as ws:
            tab = Tab(ws)
            await tab.wait_for("does not open a study session", 30)
            await tab.keys(ENTER)  # any key closes it


async def test_a_link_does_not_open_a_session_started_another_way(rig_factory):
    from lfdtui.store.session import Session
    from lfdtui.study.config import load_study

    rig = rig_factory()
    session = Session.start(load_study(rig.tmp / "study.toml"), rig.sessions, "P03", "ef")
    session.close()  # e.g. a lab session under that id
    before = session.path.read_bytes()
    await _not_its_session(rig)
    assert session.path.read_bytes() == before
