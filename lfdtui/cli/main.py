"""The root `lfdtui` command.

Add a command group here: write it in its own module (a `typer.Typer()` or a plain function
with a docstring that ends with an "Example: ..." paragraph) and register it below with
`app.add_typer(module.app, name="...")` or `app.command()(module.function)`.

A user error is an `lfdtui.errors.LfdError`: it is printed as one line ``error: <message>``
on stderr with exit status 2, never as a traceback (see `LfdGroup`).
"""

from __future__ import annotations

import sys

import typer
from typer.core import TyperGroup

from lfdtui import __version__
from lfdtui.cli import analyze_cmd, bench, learn_cmd, maps_cmd, run_cmd, session_cmd, study_cmd
from lfdtui.cli import population_cmd, power_cmd, serve_cmd
from lfdtui.cli import join_cmd, links_cmd, monitor_cmd, serve_cmd
from lfdtui.errors import LfdError

ERROR_EXIT = 2


def report_error(error: LfdError) -> None:
    """Print `error` as one line on stderr."""
    message = " ".join(str(error).split())
    typer.echo(f"error: {message}", err=True)


class LfdGroup(TyperGroup):
    """The root group: any LfdError raised by a command (or a sub-group's command) becomes
    one `error:` line and exit status 2. Other exceptions are bugs and keep their traceback."""

    def invoke(self, ctx):  # type: ignore[no-untyped-def]
        try:
            return super().invoke(ctx)
        except LfdError as error:
            report_error(error)
            raise typer.Exit(ERROR_EXIT) from None


app = typer.Typer(
    cls=LfdGroup,
    name="lfdtui",
    no_args_is_help=True,
    rich_markup_mode=None,
    add_completion=False,
    pretty_exceptions_show_locals=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"lfdtui {__version__}")
        raise typer.Exit()


@app.callback()
def root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """lfdtui: a terminal study runner for explainable learning from demonstration.

    A grid-world robot learns from demonstrations (MaxEnt IRL + value iteration) and shows
    explanatory trajectories of what it learnt.

    Example: lfdtui maps show default
    """


app.add_typer(maps_cmd.app, name="maps")
app.command("learn")(learn_cmd.learn)
app.command("bench")(bench.bench)
app.add_typer(study_cmd.app, name="study")
app.add_typer(session_cmd.log_app, name="log")
app.command("run")(run_cmd.run)
app.command("resume")(session_cmd.resume)
app.command("replay")(session_cmd.replay)
app.command("simulate")(session_cmd.simulate)
app.command("analyze")(analyze_cmd.analyze)
app.command("serve")(serve_cmd.serve)
app.command("power")(power_cmd.power)
app.add_typer(population_cmd.app, name="population")
app.add_typer(links_cmd.app, name="links")
app.command("join")(join_cmd.join)
app.command("monitor")(monitor_cmd.monitor)


def main(argv: list[str] | None = None) -> None:
    """Run the CLI (the `lfdtui` console script and `python -m lfdtui`)."""
    try:
        app(args=argv, prog_name="lfdtui")
    except LfdError as error:  # raised outside a command, e.g. while importing a plug-in
        report_error(error)
        sys.exit(ERROR_EXIT)
