"""Helpers the tests share: tiny maps and demonstrations from text, a quick study, logs cut or
re-chained as a kill or a forger leaves them, and a private tmux server.

Imported as ``from helpers import ...``: pytest puts this folder on sys.path (its default
"prepend" import mode, as there is no tests/__init__.py), and so does running a test file as a
script; ``tests.helpers`` would only resolve with the checkout itself on sys.path."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

import pytest

from lfdtui.world import ACTIONS, Demonstration, GridWorld, parse_map
from lfdtui.world.demos import check_demonstration


def make_world(text: str, slip: float = 0.2, source: str = "test.txt") -> GridWorld:
    """A GridWorld from map text (leading/trailing blank lines and indentation removed)."""
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    return GridWorld(parse_map("\n".join(lines) + "\n", source=source), slip=slip)


def make_demo(
    world: GridWorld, cells: list[tuple[int, int]], actions: str | list[str]
) -> Demonstration:
    """A checked demonstration from its (row, col) cells and action names (or initials u/d/l/r)."""
    if isinstance(actions, str):
        initials = {name[0]: name for name in ACTIONS}
        actions = [initials[ch] for ch in actions]
    demo = Demonstration(
        tuple(world.map.state(c) for c in cells), tuple(ACTIONS.index(a) for a in actions)
    )
    check_demonstration(world, demo, "test demo")
    return demo


SMALL_STUDY = """
[study]
animation = "none"
[demonstrations]
per_set = 2
[protocol]
max_sets = 2
min_sets = 2
"""
"""A quick study for app tests: two demonstrations per set, two sets, no animation."""


def cut_log_as_killed(path, data: bytes) -> None:
    """Replace the log at `path` by `data`, a prefix of it, as a kill at that point leaves it:
    the ledger's copy of the chain head follows the log (the ledger is updated after each
    line, so a kill never leaves it ahead of the log). Without this a cut is a cut tail."""
    path.write_bytes(data)
    follow_in_ledger(path)


def follow_in_ledger(path, ledger_from=None) -> None:
    """Move the ledger's head of the log at `path` to its last line, as a kill leaves it or
    as a forger without a key rewrites it after an edit; `ledger_from`: a folder whose ledger
    is first copied beside `path` (a log copied elsewhere for a test)."""
    import shutil
    from pathlib import Path

    from lfdtui.store.chain import chain_of_header
    from lfdtui.store.ledger import LEDGER_NAME, Ledger
    from lfdtui.store.log_reader import read_log

    if ledger_from is not None:
        shutil.copy(Path(ledger_from) / LEDGER_NAME, Path(path).parent / LEDGER_NAME)
    log = read_log(path)
    chain, _ = chain_of_header(log.header)
    Ledger(Path(path).parent).record_head(
        log.header["participant"],
        Path(path).name,
        len(log.raw_lines),
        chain.digest(log.raw_lines[-1]),
    )


def rechain_log(path) -> None:
    """Recompute the (unkeyed) hash chain of the log at `path` after a hand edit, as a forger
    without a key could: for tests of what the checks beyond the chain find."""
    import json

    from lfdtui.store.chain import Chain
    from lfdtui.store.log_writer import encode_line

    records = [json.loads(line) for line in path.read_bytes().splitlines()]
    chain, previous, out = Chain(None), None, []
    for record in records:
        if previous is not None and "prev" in record:
            record["prev"] = chain.digest(previous)
        line = encode_line(record)
        out.append(line)
        previous = line[:-1]
    path.write_bytes(b"".join(out))


# ------------------------------------------------------------------ a real terminal
OUTER_TERMINAL = ("TMUX", "TMUX_PANE", "COLUMNS", "LINES", "STY", "WINDOW")
"""Variables of the terminal the tests run in (a tmux pane, screen, a shell's size): the
private tmux server must not inherit them, or it attaches to the outer one, or the app inside
sizes itself from the outer terminal."""


def clean_env() -> dict:
    return {k: v for k, v in os.environ.items() if k not in OUTER_TERMINAL}


class Tmux:
    """A private tmux server (its own socket, a clean environment) with one 80 x 24 window."""

    def __init__(self, tmux: str, name: str):
        self.tmux, self.socket = tmux, name

    def __call__(self, *args: str) -> str:
        out = subprocess.run(
            [self.tmux, "-L", self.socket, *args],
            capture_output=True,
            text=True,
            timeout=20,
            env=clean_env(),
        )
        return out.stdout

    def start(self, command: str, size: tuple[int, int] = (80, 24), env: tuple = ()) -> None:
        """Open the window ``study`` of `size` (columns, rows) running `command` in a UTF-8
        xterm-256color terminal, with the extra `env` settings ("NAME=value")."""
        settings = ("TERM=xterm-256color", "LANG=C.UTF-8", *env)
        options = [part for setting in settings for part in ("-e", setting)]
        columns, rows = size
        self(
            "new-session",
            "-d",
            "-s",
            "study",
            "-x",
            str(columns),
            "-y",
            str(rows),
            *options,
            command,
        )

    def screen(self) -> str:
        return self("capture-pane", "-p", "-t", "study")

    def wait_for(self, text: str, timeout: float = 20.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            screen = self.screen()
            if text in screen:
                return screen
            time.sleep(0.1)
        raise AssertionError(f"{text!r} did not appear; the screen shows:\n{self.screen()}")

    def wait_until(self, shown, what: str, timeout: float = 20.0) -> str:
        """The screen once `shown(screen)` is true (`what` it waits for names a timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            screen = self.screen()
            if shown(screen):
                return screen
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {what}; the screen shows:\n{self.screen()}")

    def pane_pid(self) -> int:
        return int(self("display-message", "-p", "-t", "study", "#{pane_pid}").strip())

    def wait_gone(self, text: str, timeout: float = 20.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            screen = self.screen()
            if text not in screen:
                return screen
            time.sleep(0.1)
        raise AssertionError(f"{text!r} is still there; the screen shows:\n{self.screen()}")

    def keys(self, *keys: str) -> None:
        for key in keys:
            self("send-keys", "-t", "study", key)
            time.sleep(0.15)

    def consent_to_practice(self) -> None:
        """From the consent question to the practice: agree, answer the demographics (4 and 2)
        and leave the test studies' one page of instructions."""
        self.wait_for("Do you consent")
        self.keys("y")
        self.wait_for("About you")
        self.keys("4", "2", "Enter")
        self.wait_for("The only page of instructions")
        self.keys("Enter")


# ------------------------------------------------------------------ child processes


def _ignore(signum, frame) -> None:
    """Ignore the signal in the test process itself (as it was asked to)."""


def children_start_with_default_signals() -> None:
    """The test process may be started with SIGHUP ignored (``nohup pytest``) or SIGINT
    ignored (a background job): an ignored signal stays ignored across exec, so every child
    would inherit it, and the crash tests, which hang up on a child or close its terminal,
    would find it still running. A caught signal is reset to its default by exec: catching
    and dropping it here keeps this process as deaf to it as asked, while every program the
    tests start (lfdtui, tmux, sshd, a browser) begins with the default action."""
    for signum in (signal.SIGHUP, signal.SIGINT):
        if signal.getsignal(signum) == signal.SIG_IGN:
            signal.signal(signum, _ignore)


IN_CI = bool(os.environ.get("LFDTUI_CI"))
"""Set by .ci/run: a missing program is then a failure, not a skip."""


def need_program(name: str) -> str:
    """The program's path; skip (fail in CI, where .ci/run installs it) when it is missing."""
    path = shutil.which(name)
    if path is None:
        message = f"{name} is not installed (apt-get install {name})"
        if IN_CI:
            pytest.fail(message + "; CI must install it")
        pytest.skip(message)
    return path
