"""The root `lfdtui` command.

Add a command group here: write it in its own module (a `typer.Typer()` or a plain function
with a docstring that ends with an "Example: ..." paragraph) and add it to `COMMANDS` below.
`main` imports only the module of the command it runs (`lfdtui run` must not wait for the
analysis and bench modules); `app`, the root app with every command, is built on first use.

A user error is an `lfdtui.errors.LfdError`: it is printed as one line ``error: <message>``
on stderr with exit status 2, never as a traceback (see `LfdGroup`).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

import typer
from typer.core import TyperGroup

from lfdtui import __version__
from lfdtui.errors import LfdError
from lfdtui.safetext import one_line

ERROR_EXIT = 2


def report_error(error: LfdError) -> None:
    """Print `error` as one line on stderr, control characters escaped (`safetext.one_line`)."""
    typer.echo(f"error: {one_line(error)}", err=True)


class LfdGroup(TyperGroup):
    """The root group: any LfdError raised by a command (or a sub-group's command) becomes
    one `error:` line and exit status 2. Other exceptions are bugs and keep their traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except LfdError as error:
            report_error(error)
            raise typer.Exit(ERROR_EXIT) from None


COMMANDS = {
    "maps": ("maps_cmd", "app", "group"),
    "learn": ("learn_cmd", "learn", "command"),
    "bench": ("bench", "bench", "command"),
    "study": ("study_cmd", "app", "group"),
    "log": ("session_cmd", "log_app", "group"),
    "run": ("run_cmd", "run", "command"),
    "resume": ("session_cmd", "resume", "command"),
    "replay": ("session_cmd", "replay", "command"),
    "simulate": ("session_cmd", "simulate", "command"),
    "analyze": ("analyze_cmd", "analyze", "command"),
    "serve": ("serve_cmd", "serve", "command"),
    "power": ("power_cmd", "power", "command"),
    "population": ("population_cmd", "app", "group"),
    "links": ("links_cmd", "app", "group"),
    "join": ("join_cmd", "join", "command"),
    "monitor": ("monitor_cmd", "monitor", "command"),
}
"""Command name -> (module in lfdtui.cli, attribute, a command group or one command), in the
order `lfdtui --help` lists them."""


def build_app(only: str | None = None) -> typer.Typer:
    """The root app with every command, or with the command `only` alone (same behaviour)."""
    root_app = typer.Typer(
        cls=LfdGroup,
        name="lfdtui",
        no_args_is_help=True,
        rich_markup_mode=None,
        add_completion=False,
        pretty_exceptions_show_locals=False,
        context_settings={"help_option_names": ["-h", "--help"]},
    )
    root_app.callback()(root)
    for name, (module, attribute, kind) in COMMANDS.items():
        if only is None or name == only:
            target = getattr(importlib.import_module(f"lfdtui.cli.{module}"), attribute)
            if kind == "group":
                root_app.add_typer(target, name=name)
            else:
                root_app.command(name)(target)
    return root_app


def _version(value: bool) -> None:
    if value:
        typer.echo(f"lfdtui {__version__}")
        raise typer.Exit()


def root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """lfdtui: a terminal study runner for explainable learning from demonstration.

    A grid-world robot learns from demonstrations (MaxEnt IRL + value iteration) and shows
    explanatory trajectories of what it learnt.

    Example: lfdtui maps show default
    """


def __getattr__(name: str) -> Any:
    if name == "app":
        globals()["app"] = built = build_app()
        return built
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class QuietWhenClosed:
    """A stdout that, once its reader has gone (``lfdtui analyze ... | head -1``), drops what
    is written instead of failing: the command still writes its files and ends with its own
    exit status. Every other attribute is the wrapped stream's."""

    def __init__(self, stream: Any):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._reader_gone()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._reader_gone()

    def _reader_gone(self) -> None:
        """Point the stream's file descriptor at /dev/null, so that what it still buffers
        (and Python's flush at exit) goes nowhere without an error."""
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, self._stream.fileno())
        finally:
            os.close(devnull)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> None:
    """Run the CLI (the `lfdtui` console script and `python -m lfdtui`)."""
    if sys.stdout is not None and not sys.stdout.isatty():  # a pipe its reader may close
        sys.stdout = QuietWhenClosed(sys.stdout)
    args = sys.argv[1:] if argv is None else argv
    command = args[0] if args and args[0] in COMMANDS else None
    try:
        build_app(command)(args=args, prog_name="lfdtui")
    except LfdError as error:  # raised outside a command, e.g. while importing a plug-in
        report_error(error)
        sys.exit(ERROR_EXIT)
