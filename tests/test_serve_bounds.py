"""What a tab of `lfdtui serve` may ask for is bounded, for real (a server process, websockets
speaking textual-serve's protocol as no browser would): a 20000 x 20000 window and a 30000 x
30000 resize leave the app at the size bound and its memory small; a closed tab's app is gone
within seconds even when it does not answer; `--max-sessions` counts running apps, not tabs;
sizes that are not whole numbers and messages no page sends are refused. And `lfdtui run` in
a terminal larger than the bound lays out for the bound."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import test_serve_access
from helpers import Tmux
from lfdtui.store.log_reader import find_sessions, read_log
from test_serve import Tab
from test_serve_access import app_processes, open_page
from test_tui_terminal import TMUX_STUDY, need_program, run_command

rig_factory = test_serve_access.rig_factory
"""The served study rig (test_serve_access's fixture, shared)."""

pytestmark = pytest.mark.slow

aiohttp = pytest.importorskip("aiohttp")

DEFAULT_MAX_SIZE = (300, 100)
"""(columns, rows): `lfdtui serve --max-size`'s default, the app's own bound too."""
MEMORY_BOUND = 256 * 2**20
"""Bytes of resident memory a tab's app stays below: its peak on the statement screen measured
60 MiB at 80 x 24, 61 MiB at the 300 x 100 bound (67 MiB clamped to 1000 x 400), so this leaves
four times that for a loaded machine; unbounded, a 20000 x 20000 window grew the app to 1.5 GiB
in 12 s."""
FOOTER_ROW = re.compile(rb"\x1b\[(\d+);\d+H(?:(?!\x1b\[\d+;\d+H).){0,400}?ctrl\+q", re.DOTALL)
"""The row the key bar (always the screen's last row, with "ctrl+q") is drawn on: Textual
starts each line it draws with a cursor move (row first, 1-based)."""
IN_BAND_RESIZE = "\x1b[48;30000;30000;0;0t"
"""The terminal's own report of a 30000 x 30000 window, typed as keys."""


def resident_bytes(pid: int) -> int:
    """The process's resident memory (VmRSS); 0 once it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    match = re.search(r"VmRSS:\s+(\d+) kB", status)
    return int(match[1]) * 1024 if match else 0


def running(pid: int) -> bool:
    """Whether `pid` is a process that has not ended (a zombie has)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


async def wait_until(condition, timeout: float, what: str) -> None:
    """Poll `condition` until it holds; fail naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        await asyncio.sleep(0.1)


async def the_app(marker: str) -> int:
    """The one tab app's pid."""
    await wait_until(lambda: len(app_processes(marker)) == 1, 30, "one app process")
    return app_processes(marker)[0]


class MemoryWatch:
    """Samples an app's resident memory; kills the app (and records it) once it passes
    `MEMORY_BOUND`, so an unbounded app cannot take the machine down with the test."""

    def __init__(self, pid: int):
        self.pid, self.peak, self.exceeded = pid, 0, False
        self.task = asyncio.create_task(self.watch())

    async def watch(self) -> None:
        while running(self.pid):
            self.peak = max(self.peak, resident_bytes(self.pid))
            if self.peak > MEMORY_BOUND:
                self.exceeded = True
                os.kill(self.pid, signal.SIGKILL)
                return
            await asyncio.sleep(0.05)

    async def within(self, awaitable) -> None:
        """Await `awaitable`; fail as soon as the app passed the bound."""
        job = asyncio.ensure_future(awaitable)
        await asyncio.wait({job, self.task}, return_when=asyncio.FIRST_COMPLETED)
        if self.exceeded:
            job.cancel()
            raise AssertionError(f"the app grew past {MEMORY_BOUND >> 20} MiB")
        await job


async def footer_on(tab: Tab, row: int, watch: MemoryWatch, nowhere_lower: bool) -> None:
    """Wait until the key bar is drawn on `row` (the app laid out `row` rows); with
    `nowhere_lower`, fail if it is drawn lower meanwhile."""

    def rows() -> set[int]:
        return {int(n) for n in FOOTER_ROW.findall(tab.screen)}

    async def reach() -> None:
        while row not in rows():
            assert not nowhere_lower or max(rows(), default=0) <= row, sorted(rows())
            msg = await asyncio.wait_for(tab.ws.receive(), 30)
            assert msg.type == aiohttp.WSMsgType.BINARY, msg
            tab.screen += msg.data

    await watch.within(reach())


async def resize(tab: Tab, width: int, height: int) -> None:
    tab.screen = b""
    await tab.ws.send_str(json.dumps(["resize", {"width": width, "height": height}]))


async def _huge_window(rig) -> tuple[int, list[int]]:
    rows = DEFAULT_MAX_SIZE[1]
    async with aiohttp.ClientSession() as client:
        ws_url = await open_page(client, rig.link("P01"))
        async with client.ws_connect(ws_url + "?width=20000&height=20000", origin=rig.url) as ws:
            tab = Tab(ws)
            watch = MemoryWatch(await the_app(str(rig.sessions)))
            await watch.within(tab.wait_for("Explanatory statement", 60))
            await footer_on(tab, rows, watch, nowhere_lower=True)
            [path] = find_sessions(rig.sessions, "P01")
            logged_size = read_log(path).header["terminal_size"]
            await resize(tab, 200, 50)
            await footer_on(tab, 50, watch, nowhere_lower=False)
            await resize(tab, 30000, 30000)
            await footer_on(tab, rows, watch, nowhere_lower=True)
            await resize(tab, 200, 50)
            await footer_on(tab, 50, watch, nowhere_lower=False)
            tab.screen = b""  # the size as the terminal reports it, in band
            await ws.send_str(json.dumps(["stdin", IN_BAND_RESIZE]))
            await footer_on(tab, rows, watch, nowhere_lower=True)
            assert running(watch.pid)
            watch.task.cancel()
            return watch.peak, logged_size


async def test_a_huge_window_is_clamped_and_the_app_stays_small(rig_factory):
    rig = rig_factory()
    peak, logged_size = await _huge_window(rig)
    assert logged_size == list(DEFAULT_MAX_SIZE)
    assert 0 < peak < MEMORY_BOUND


async def _closed_while_hung(rig, second: str | None) -> tuple[int, int | None]:
    """Open P01, stop its app (it answers nothing), close the tab; the app must end. With
    `second`, that link's tab is tried while the stopped app still runs (its handshake
    status returned), and again once the app is gone (it must be admitted)."""
    marker = str(rig.sessions)
    async with aiohttp.ClientSession() as client:
        ws_url = await open_page(client, rig.link("P01"))
        ws = await client.ws_connect(ws_url + "?width=80&height=24", origin=rig.url)
        await Tab(ws).wait_for("Explanatory statement", 30)
        pid = await the_app(marker)
        os.kill(pid, signal.SIGSTOP)  # a hung app: it reads no "quit"
        await ws.close()
        status = None
        if second is not None:
            url = f"ws://127.0.0.1:{rig.port}/p/{rig.tokens[second]}/ws?width=80&height=24"
            try:
                async with client.ws_connect(url, origin=rig.url):
                    status = 101
            except aiohttp.WSServerHandshakeError as error:
                status = error.status
            assert running(pid)  # it was refused while the first app still ran
        await wait_until(lambda: not running(pid), 15, "the closed tab's app ended")
        if second is not None:
            async with await client.ws_connect(url, origin=rig.url) as ws:
                await Tab(ws).wait_for("Explanatory statement", 30)
    return pid, status


async def test_a_closed_tabs_app_ends_within_seconds_even_if_it_hangs(rig_factory):
    rig = rig_factory()
    await _closed_while_hung(rig, None)
    [path] = find_sessions(rig.sessions, "P01")
    assert read_log(path).header["participant"] == "P01"  # its log stays readable


async def test_max_sessions_counts_running_apps_not_tabs(rig_factory):
    rig = rig_factory("--max-sessions", "1")
    _, status = await _closed_while_hung(rig, "P02")
    assert status == 503
    await wait_until(lambda: app_processes(str(rig.sessions)) == [], 15, "every app ended")


async def _handshake(client, rig, url: str) -> int:
    try:
        async with client.ws_connect(url, origin=rig.url):
            return 101
    except aiohttp.WSServerHandshakeError as error:
        return error.status


async def _bad_sizes(rig) -> dict[str, int]:
    statuses = {}
    async with aiohttp.ClientSession() as client:
        ws_url = await open_page(client, rig.link("P01"))
        unknown = f"ws://127.0.0.1:{rig.port}/p/{'a' * 26}/ws"
        for query in (
            "width=abc&height=24",
            "width=-5&height=24",
            "width=80&height=0",
            "width=1e5&height=24",
            "width=80&height=9999999999",
            "width=8_0",
            "width=%EF%BC%98%EF%BC%90",
        ):  # fullwidth digits "８０"
            statuses[query] = await _handshake(client, rig, f"{ws_url}?{query}")
            statuses["unknown link, " + query] = await _handshake(client, rig, f"{unknown}?{query}")
    return statuses


async def test_a_size_that_is_not_a_whole_number_is_refused(rig_factory):
    rig = rig_factory()
    statuses = await _bad_sizes(rig)
    assert set(statuses.values()) == {400}, statuses  # the same for any link: no oracle
    assert app_processes(str(rig.sessions)) == []
    assert find_sessions(rig.sessions, "P01") == []


async def _protocol_violation(rig, send) -> int | None:
    """Open P01, let it draw, `send(ws)` something no page sends; the close code."""
    async with aiohttp.ClientSession() as client:
        ws_url = await open_page(client, rig.link("P01"))
        async with client.ws_connect(ws_url + "?width=80&height=24", origin=rig.url) as ws:
            await Tab(ws).wait_for("Explanatory statement", 30)
            await send(ws)
            await asyncio.wait_for(drain(ws), 30)  # until the server closes it
            return ws.close_code


async def drain(ws) -> None:
    async for msg in ws:
        assert msg.type in (aiohttp.WSMsgType.BINARY, aiohttp.WSMsgType.TEXT), msg


VIOLATIONS = {
    "binary": lambda ws: ws.send_bytes(b"\x00" * 10),
    "not JSON": lambda ws: ws.send_str("stdin,x"),
    "not a list": lambda ws: ws.send_str('{"stdin": "x"}'),
    "a size as text": lambda ws: ws.send_str('["resize", {"width": "300", "height": 100}]'),
    "a negative size": lambda ws: ws.send_str('["resize", {"width": -1, "height": 100}]'),
    "a fractional size": lambda ws: ws.send_str('["resize", {"width": 80.5, "height": 24}]'),
    "keys as a number": lambda ws: ws.send_str('["stdin", 27]'),
    "nested too deep": lambda ws: ws.send_str("[" * 30000 + "]" * 30000),
}


@pytest.mark.parametrize("what", sorted(VIOLATIONS))
async def test_a_message_no_page_sends_closes_the_tab(rig_factory, what):
    rig = rig_factory()
    code = await _protocol_violation(rig, VIOLATIONS[what])
    assert code == aiohttp.WSCloseCode.POLICY_VIOLATION
    await wait_until(lambda: app_processes(str(rig.sessions)) == [], 15, "the app ended")
    assert "Traceback" not in rig.log.read_text()


async def test_a_message_too_big_closes_the_tab(rig_factory):
    rig = rig_factory()
    code = await _protocol_violation(
        rig, lambda ws: ws.send_str(json.dumps(["stdin", "x" * 100_000]))
    )
    assert code == aiohttp.WSCloseCode.MESSAGE_TOO_BIG
    await wait_until(lambda: app_processes(str(rig.sessions)) == [], 15, "the app ended")


def test_a_terminal_larger_than_the_bound_gets_the_bound(tmp_path):
    """Over SSH the participant's window sets the size: a 400 x 120 pane lays out 300 x 100."""
    tmux = Tmux(need_program("tmux"), f"lfdtui-bound-{os.getpid()}")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    (tmp_path / "study.toml").write_text(TMUX_STUDY, encoding="utf-8")
    sessions = tmp_path / "sessions"
    command = f"{run_command('BIG1', sessions, tmp_path / 'study.toml')}; sleep 30"
    tmux.start(command, size=(400, 120))
    try:
        tmux.wait_for("Explanatory statement", 60)
        header = read_log(find_sessions(sessions, "BIG1")[-1]).header
    finally:
        tmux("kill-server")
    assert header["terminal_size"] == list(DEFAULT_MAX_SIZE)


async def _too_long(rig) -> int:
    async with aiohttp.ClientSession() as client:
        async with client.get(rig.link("P01") + "x" * 9000) as response:  # over aiohttp's 8190
            return response.status


async def test_a_malformed_request_is_one_line_in_the_log_without_its_token(rig_factory):
    rig = rig_factory()
    assert await _too_long(rig) == 400
    await wait_until(lambda: "malformed" in rig.log.read_text(), 10, "the refusal logged")
    text = rig.log.read_text()
    assert "Traceback" not in text and rig.tokens["P01"] not in text, text


def test_a_bad_max_size_is_one_error_line(tmp_path):
    for value in ("5000x3", "0x24", "300", "300x100x2", "-300x100"):
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "serve",
                "--max-size",
                value,
                "--sessions",
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2 and done.stderr.startswith("error: --max-size: "), value
        assert "within 1000x400" in done.stderr and "Traceback" not in done.stderr, value


async def test_the_throttle_lets_a_burst_through_then_paces():
    """`MESSAGES_PER_SECOND` at once pass without waiting; the next waits its share of a
    second; a second later a whole burst passes again (a fake clock: no real waiting)."""
    from lfdtui.cli.study_server import Throttle

    clock, waits = [100.0], []

    async def sleep(seconds: float) -> None:
        waits.append(round(seconds, 9))
        clock[0] += seconds

    throttle = Throttle(200, clock=lambda: clock[0], sleep=sleep)
    for _ in range(200):
        await throttle.take()
    assert waits == []
    await throttle.take()
    assert waits == [0.005]
    clock[0] += 1.0
    for _ in range(200):
        await throttle.take()
    assert waits == [0.005]
    await throttle.take()
    assert waits == [0.005, 0.005]
