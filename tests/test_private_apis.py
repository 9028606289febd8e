"""The private Textual and textual-serve APIs lfdtui uses, each behind one adapter module, keep
the shape that module was checked against: a new version of either library fails here, loudly,
before a key or a served tab silently behaves differently."""

from __future__ import annotations

import asyncio
import inspect
import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest
from aiohttp import web
from textual.app import App
from textual.keys import _character_to_key, _get_unicode_name_from_key
from textual_serve.app_service import AppService
from textual_serve.download_manager import DownloadManager
from textual_serve.server import Server

from lfdtui.cli.serve_private import TEXTUAL_SERVE_CHECKED, AppProcess, RoutedServer
from lfdtui.tui.textual_private import TEXTUAL_CHECKED, key_event

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def parameters(function) -> list[str]:
    return list(inspect.signature(function).parameters)


@pytest.mark.parametrize(
    ("distribution", "checked", "adapter"),
    [
        ("textual", TEXTUAL_CHECKED, "lfdtui/tui/textual_private.py"),
        ("textual-serve", TEXTUAL_SERVE_CHECKED, "lfdtui/cli/serve_private.py"),
    ],
)
def test_the_installed_and_pinned_version_is_the_one_the_adapter_was_checked_against(
    distribution, checked, adapter
):
    pins = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["project"]["dependencies"]
    assert f"{distribution}=={checked}" in pins, f"re-check {adapter} before moving the pin"
    assert version(distribution) == checked, (
        f"{distribution} {version(distribution)} is "
        f"installed, {adapter} was checked against {checked}: re-check it"
    )


def test_textual_builds_a_pressed_key_with_the_private_functions_the_adapter_uses():
    assert parameters(_character_to_key) == ["character"]
    assert parameters(_get_unicode_name_from_key) == ["key"]
    press = inspect.getsource(App._press_keys)
    assert "_character_to_key(" in press and "_get_unicode_name_from_key(" in press
    assert _character_to_key("?") == "question_mark"
    assert _get_unicode_name_from_key("question_mark") == "QUESTION MARK"


@pytest.mark.parametrize(
    ("key", "name", "character"),
    [
        ("?", "question_mark", "?"),
        (" ", "space", " "),
        ("a", "a", "a"),
        ("A", "A", "A"),
        ("1", "1", "1"),
        ("up", "up", None),
        ("enter", "enter", None),
        ("ctrl+q", "ctrl+q", None),
        ("escape", "escape", "\x1b"),
        ("tab", "tab", "\t"),
    ],
)
def test_a_key_event_has_the_terminal_drivers_name_and_character(key, name, character):
    event = key_event(key)
    assert (event.key, event.character) == (name, character)


def test_textual_serve_serves_the_app_that_make_app_returns():
    assert "self._make_app()" in inspect.getsource(Server.serve)
    assert inspect.iscoroutinefunction(Server._make_app) and parameters(Server._make_app) == [
        "self"
    ]
    marked = web.Application()

    class Marked(RoutedServer):
        async def make_web_app(self) -> web.Application:
            return marked

    assert asyncio.run(Marked("true")._make_app()) is marked
    default = asyncio.run(RoutedServer("true")._make_app())  # textual-serve's own routes
    assert {r.resource.canonical for r in default.router.routes()} >= {"/", "/ws"}


def test_textual_serve_opens_the_app_process_where_the_adapter_overrides_it():
    assert "self._open_app_process(" in inspect.getsource(AppService.start)
    assert "self._build_environment(" in inspect.getsource(AppService._open_app_process)
    for method in (AppService._open_app_process, AppService._build_environment):
        assert parameters(method) == ["self", "width", "height"]
    service = AppProcess(
        "true",
        environment={"TEXTUAL_DRIVER": "x:Y", "EXTRA": "1"},
        quit_seconds=1.0,
        write_bytes=None,
        write_str=None,
        close=None,
        download_manager=DownloadManager(),
    )
    assert {"_process", "_stdin", "_task", "_download_manager"} <= set(vars(service))
    environment = service._build_environment(100, 30)
    assert (environment["TEXTUAL_DRIVER"], environment["EXTRA"]) == ("x:Y", "1")
    assert (environment["COLUMNS"], environment["ROWS"]) == ("100", "30")
