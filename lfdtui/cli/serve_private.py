"""The textual-serve classes `lfdtui serve` builds on, reached through their private methods:
this module is the only one that names them.

- `Server.serve` runs the aiohttp application that `Server._make_app` returns: `RoutedServer`
  has `make_web_app` build it instead (a subclass's routes and middleware).
- `AppService.start` opens the app's process with `_open_app_process`, in the environment of
  `_build_environment`, and keeps it in `_process`, its stdin in `_stdin` and its reader in
  `_task`: `AppProcess` adds variables to that environment, makes the process the leader of
  its own process group and ends it for sure (`end`).

Checked against textual-serve 1.1.3, the exact pin of pyproject.toml
(`TEXTUAL_SERVE_CHECKED`); tests/test_private_apis.py fails when the installed textual-serve is
another version or these methods change shape: re-check this module against the new
`server.py` and `app_service.py` before moving the pin.
"""

from __future__ import annotations

import asyncio
import os
import signal
from collections.abc import Mapping
from typing import Any

from aiohttp import web
from textual_serve.app_service import AppService
from textual_serve.server import Server

TEXTUAL_SERVE_CHECKED = "1.1.3"


class RoutedServer(Server):
    """textual-serve's Server serving the application `make_web_app` builds."""

    async def _make_app(self) -> web.Application:
        return await self.make_web_app()

    async def make_web_app(self) -> web.Application:
        """The aiohttp application to serve: textual-serve's own unless a subclass says."""
        return await super()._make_app()


class AppProcess(AppService):
    """textual-serve's app process with `environment` added to its variables, in its own
    process group, given `quit_seconds` (seconds) to quit when ended before its group is
    killed."""

    def __init__(
        self, command: str, *, environment: Mapping[str, str], quit_seconds: float, **kwargs: Any
    ):
        super().__init__(command, **kwargs)
        self.environment = dict(environment)
        self.quit_seconds = quit_seconds

    def _build_environment(self, width: int = 80, height: int = 24) -> dict[str, str]:
        return {**super()._build_environment(width, height), **self.environment}

    async def _open_app_process(
        self, width: int = 80, height: int = 24
    ) -> asyncio.subprocess.Process:
        """textual-serve's, with the app as the leader of a new process group."""
        self._process = process = await asyncio.create_subprocess_shell(
            self.command,
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
            env=self._build_environment(width, height),
            process_group=0,
        )
        self._stdin = process.stdin
        return process

    async def end(self) -> None:
        """Ask the app to quit; after `quit_seconds` kill its process group; return once the
        process has ended and its output is read to the end."""
        process = self._process
        if process is None:
            return
        await self._download_manager.cancel_app_downloads(app_service_id=self.app_service_id)
        try:
            await asyncio.wait_for(self._quit(process), self.quit_seconds)
        except TimeoutError:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        await process.wait()
        if self._task is not None:
            await self._task
            self._task = None

    async def _quit(self, process: asyncio.subprocess.Process) -> None:
        await self.send_meta({"type": "quit"})
        await process.wait()
